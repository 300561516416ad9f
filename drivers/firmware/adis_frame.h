/* ADIS16354 serial bridge protocol, version 1: framing and CRC shared by the bridge firmware
 * and the host tests (see ../../docs/drivers.md and ../shared/docs/adis16354-serial.md).
 *
 * Frame: A5 5A | type | len | payload[len] | CRC-16/CCITT-FALSE (LE) over type..payload.
 * Plain C99, no allocation, no libc beyond <stdint.h>/<stddef.h>/<string.h>: it builds with
 * avr-gcc (Arduino) and with the host gcc for `make test`.
 */
#ifndef ADIS_FRAME_H
#define ADIS_FRAME_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define ADIS_SYNC0 0xA5u
#define ADIS_SYNC1 0x5Au
#define ADIS_HEADER_LEN 4u
#define ADIS_CRC_LEN 2u

/* frame types */
#define ADIS_T_DATA 0x01u       /* bridge -> host, payload 30 */
#define ADIS_T_READ_REPLY 0x02u /* bridge -> host, payload 3: u8 address, u16 value */
#define ADIS_T_WRITE 0x81u      /* host -> bridge, payload 3: u8 address, u16 value */
#define ADIS_T_READ 0x82u       /* host -> bridge, payload 1: u8 address */
#define ADIS_T_STOP 0x83u       /* host -> bridge, no payload */
#define ADIS_T_START 0x84u      /* host -> bridge, no payload */

#define ADIS_DATA_PAYLOAD 30u
#define ADIS_DATA_FRAME_LEN (ADIS_HEADER_LEN + ADIS_DATA_PAYLOAD + ADIS_CRC_LEN) /* 36 */
#define ADIS_N_WORDS 11u
#define ADIS_MAX_FRAME ADIS_DATA_FRAME_LEN

/* Which end is parsing: the host accepts data and read replies, the bridge accepts commands. */
typedef enum { ADIS_ROLE_HOST = 0, ADIS_ROLE_BRIDGE = 1 } adis_role_t;

typedef struct {
    uint8_t type;
    uint8_t len;
    uint8_t payload[ADIS_DATA_PAYLOAD];
    uint32_t offset; /* stream offset of the sync byte */
    /* filled for ADIS_T_DATA */
    uint16_t seq;
    uint32_t clock_us;
    uint16_t words[ADIS_N_WORDS];
    uint16_t diag_stat;
    /* filled for READ_REPLY / WRITE / READ */
    uint8_t address;
    uint16_t value;
} adis_frame_t;

typedef void (*adis_frame_cb)(void *ctx, const adis_frame_t *frame);

typedef struct {
    uint8_t buf[2u * ADIS_MAX_FRAME];
    uint8_t n;
    uint32_t offset; /* stream offset of buf[0] */
    adis_role_t role;
    adis_frame_cb on_frame;
    void *ctx;
    /* counters, the same meaning as the Python AdisDecoder.stats */
    uint32_t frames_ok;
    uint32_t crc_errors;
    uint32_t length_errors;
    uint32_t garbage_bytes;
} adis_parser_t;

/* CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF, no reflection, no final xor. */
uint16_t adis_crc16(const uint8_t *data, size_t n);

/* Payload length a frame type must have, or -1 for a type this role does not accept. */
int adis_payload_len(uint8_t type, adis_role_t role);

/* Build a frame into out (room for len + 6 bytes); returns the frame length. */
size_t adis_encode(uint8_t type, const uint8_t *payload, uint8_t len, uint8_t *out);
size_t adis_encode_data(uint16_t seq, uint32_t clock_us, const uint16_t words[ADIS_N_WORDS],
                        uint16_t diag_stat, uint8_t out[ADIS_DATA_FRAME_LEN]);
size_t adis_encode_reply(uint8_t address, uint16_t value, uint8_t out[9]);

void adis_parser_init(adis_parser_t *p, adis_role_t role, adis_frame_cb cb, void *ctx);
/* Feed bytes; on_frame is called for every complete frame with a good CRC. Resynchronizes on
 * the next sync after a bad CRC, unknown type or wrong length (only the first sync byte is
 * dropped, so a frame starting inside a broken one is still found). */
void adis_parser_feed(adis_parser_t *p, const uint8_t *data, size_t n);

#ifdef __cplusplus
}
#endif
#endif
