/* Framing and CRC of the ADIS16354 bridge protocol (see adis_frame.h). The resynchronization
 * rules match drivers/adis16354.py AdisDecoder byte for byte; tests/vectors/adis_frames.json
 * checks both. */
#include "adis_frame.h"

#include <string.h>
#if defined(__AVR__)
#include <util/crc16.h>
#endif

/* A byte at a time instead of a bit at a time: the shift-and-xor form of poly 0x1021 that
 * avr-libc documents for _crc_xmodem_update (<util/crc16.h>; XMODEM is this CRC with init 0).
 * With the bitwise loop the ATmega328P bridge ran out of time and missed samples at 819.2 /s
 * (measured in simavr, figures in docs/drivers.md). On the AVR the C form is still slow,
 * because avr-gcc makes the 16-bit shifts by 4 and 5 into loops; avr-libc's
 * _crc_xmodem_update is the same step in straight-line assembly. The host build checks the C
 * form against the vectors, the simavr test every AVR frame's CRC. */
uint16_t adis_crc16(const uint8_t *data, size_t n)
{
    uint16_t crc = 0xFFFFu;
    for (size_t i = 0; i < n; i++) {
#if defined(__AVR__)
        crc = _crc_xmodem_update(crc, data[i]);
#else
        crc = (uint16_t)((crc >> 8) | (crc << 8));
        crc ^= data[i];
        crc ^= (uint16_t)((crc & 0xFFu) >> 4);
        crc ^= (uint16_t)(crc << 12);
        crc ^= (uint16_t)((crc & 0xFFu) << 5);
#endif
    }
    return crc;
}

int adis_payload_len(uint8_t type, adis_role_t role)
{
    if (role == ADIS_ROLE_HOST) {
        if (type == ADIS_T_DATA) return (int)ADIS_DATA_PAYLOAD;
        if (type == ADIS_T_READ_REPLY) return 3;
        return -1;
    }
    switch (type) {
    case ADIS_T_WRITE: return 3;
    case ADIS_T_READ: return 1;
    case ADIS_T_STOP:
    case ADIS_T_START: return 0;
    default: return -1;
    }
}

static void put16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)(v & 0xFF); p[1] = (uint8_t)(v >> 8); }
static void put32(uint8_t *p, uint32_t v) { put16(p, (uint16_t)(v & 0xFFFF)); put16(p + 2, (uint16_t)(v >> 16)); }
static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | ((uint16_t)p[1] << 8)); }
static uint32_t get32(const uint8_t *p) { return (uint32_t)get16(p) | ((uint32_t)get16(p + 2) << 16); }

size_t adis_encode(uint8_t type, const uint8_t *payload, uint8_t len, uint8_t *out)
{
    out[0] = ADIS_SYNC0;
    out[1] = ADIS_SYNC1;
    out[2] = type;
    out[3] = len;
    if (len) memcpy(out + ADIS_HEADER_LEN, payload, len);
    put16(out + ADIS_HEADER_LEN + len, adis_crc16(out + 2, (size_t)len + 2u));
    return (size_t)len + ADIS_HEADER_LEN + ADIS_CRC_LEN;
}

size_t adis_encode_data(uint16_t seq, uint32_t clock_us, const uint16_t words[ADIS_N_WORDS],
                        uint16_t diag_stat, uint8_t out[ADIS_DATA_FRAME_LEN])
{
    uint8_t pl[ADIS_DATA_PAYLOAD];
    put16(pl, seq);
    put32(pl + 2, clock_us);
    for (unsigned i = 0; i < ADIS_N_WORDS; i++) put16(pl + 6 + 2 * i, words[i]);
    put16(pl + 28, diag_stat);
    return adis_encode(ADIS_T_DATA, pl, ADIS_DATA_PAYLOAD, out);
}

size_t adis_encode_reply(uint8_t address, uint16_t value, uint8_t out[9])
{
    uint8_t pl[3] = {address, (uint8_t)(value & 0xFF), (uint8_t)(value >> 8)};
    return adis_encode(ADIS_T_READ_REPLY, pl, 3, out);
}

void adis_parser_init(adis_parser_t *p, adis_role_t role, adis_frame_cb cb, void *ctx)
{
    memset(p, 0, sizeof *p);
    p->role = role;
    p->on_frame = cb;
    p->ctx = ctx;
}

static void drop(adis_parser_t *p, uint8_t k)
{
    memmove(p->buf, p->buf + k, (size_t)(p->n - k));
    p->n = (uint8_t)(p->n - k);
    p->offset += k;
    p->garbage_bytes += k;
}

static void deliver(adis_parser_t *p, uint8_t total)
{
    adis_frame_t f;
    memset(&f, 0, sizeof f);
    f.type = p->buf[2];
    f.len = p->buf[3];
    f.offset = p->offset;
    memcpy(f.payload, p->buf + ADIS_HEADER_LEN, f.len);
    if (f.type == ADIS_T_DATA) {
        f.seq = get16(f.payload);
        f.clock_us = get32(f.payload + 2);
        for (unsigned i = 0; i < ADIS_N_WORDS; i++) f.words[i] = get16(f.payload + 6 + 2 * i);
        f.diag_stat = get16(f.payload + 28);
    } else if (f.len >= 1) {
        f.address = f.payload[0];
        if (f.len >= 3) f.value = get16(f.payload + 1);
    }
    p->frames_ok++;
    memmove(p->buf, p->buf + total, (size_t)(p->n - total));
    p->n = (uint8_t)(p->n - total);
    p->offset += total;
    if (p->on_frame) p->on_frame(p->ctx, &f);
}

/* One pass of the same loop as AdisDecoder.feed: find sync, check type/length, wait, check CRC. */
static void process(adis_parser_t *p)
{
    for (;;) {
        uint8_t i = 0;
        while (i + 1u < p->n && !(p->buf[i] == ADIS_SYNC0 && p->buf[i + 1] == ADIS_SYNC1)) i++;
        if (i + 1u >= p->n) { /* no complete sync: keep a trailing A5 (first half of one) */
            uint8_t keep = (p->n && p->buf[p->n - 1] == ADIS_SYNC0) ? 1 : 0;
            if (p->n > keep) drop(p, (uint8_t)(p->n - keep));
            return;
        }
        if (i) drop(p, i);
        if (p->n < ADIS_HEADER_LEN) return;
        int plen = adis_payload_len(p->buf[2], p->role);
        if (plen < 0 || plen != p->buf[3]) {
            p->length_errors++;
            drop(p, 1);
            continue;
        }
        uint8_t total = (uint8_t)(plen + ADIS_HEADER_LEN + ADIS_CRC_LEN);
        if (p->n < total) return;
        if (adis_crc16(p->buf + 2, (size_t)plen + 2u) != get16(p->buf + total - 2)) {
            p->crc_errors++;
            drop(p, 1);
            continue;
        }
        deliver(p, total);
    }
}

void adis_parser_feed(adis_parser_t *p, const uint8_t *data, size_t n)
{
    for (size_t k = 0; k < n; k++) {
        p->buf[p->n++] = data[k];
        process(p);
    }
}
