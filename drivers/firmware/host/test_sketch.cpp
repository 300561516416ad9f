/* Runs adis_bridge.ino on the host against a simulated ADIS16354 SPI slave: data-ready edges
 * produce frames whose words, clock and sequence are what the "sensor" held; register writes
 * arrive as two byte writes; reads are answered; stop/start work; a corrupt command is ignored
 * and the next good one obeyed; a missed data-ready edge shows as a sequence gap. The frames are
 * checked with the host-side parser. */
#include <stdio.h>
#include <string.h>
#include <vector>

#include "Arduino.h"
#include "SPI.h"

extern "C" {
#include "../adis_frame.h"
}

/* ---- the simulated world ---- */
static uint32_t now_us = 0;
static void (*isr)() = nullptr;
static int isr_mode = -1;
static unsigned long serial_baud = 0;
static std::vector<uint8_t> serial_out, serial_in;
static uint8_t cs_level = HIGH;
static int spi_mode = -1;
static uint32_t spi_clock = 0;
static int bad_transfers = 0; /* a transfer with CS high, or outside a transaction */
static bool in_transaction = false;

/* ADIS16354 register file: 64 bytes, 16-bit words at even addresses (little-endian here) */
static uint8_t regs[64];
static uint16_t pending_out = 0; /* what DOUT shifts out on the next transfer */

static uint16_t reg16(uint8_t a) { return (uint16_t)(regs[a & 0x3E] | (regs[(a & 0x3E) + 1] << 8)); }
static void set16(uint8_t a, uint16_t v) { regs[a] = (uint8_t)v; regs[a + 1] = (uint8_t)(v >> 8); }

uint32_t micros() { return now_us; }
void pinMode(uint8_t, uint8_t) {}
void digitalWrite(uint8_t pin, uint8_t v) { if (pin == 10) cs_level = v; }
void delayMicroseconds(unsigned int us) { now_us += us; }
int digitalPinToInterrupt(int pin) { return pin == 2 ? 0 : -1; }
void attachInterrupt(int irq, void (*f)(), int mode) { if (irq == 0) { isr = f; isr_mode = mode; } }
void noInterrupts() {}
void interrupts() {}
void HardwareSerial::begin(unsigned long b) { serial_baud = b; }
int HardwareSerial::available() { return (int)serial_in.size(); }
int HardwareSerial::read() {
    if (serial_in.empty()) return -1;
    int b = serial_in.front();
    serial_in.erase(serial_in.begin());
    return b;
}
size_t HardwareSerial::write(const uint8_t *d, size_t n) { serial_out.insert(serial_out.end(), d, d + n); return n; }
HardwareSerial Serial;

void SPIClass::begin() {}
void SPIClass::beginTransaction(SPISettings s) { in_transaction = true; spi_mode = s.mode; spi_clock = s.clock; }
void SPIClass::endTransaction() { in_transaction = false; }
uint16_t SPIClass::transfer16(uint16_t din) {
    if (cs_level != LOW || !in_transaction) bad_transfers++;
    uint16_t dout = pending_out;
    uint8_t addr = (uint8_t)((din >> 8) & 0x3F);
    if (din & 0x8000) {
        regs[addr] = (uint8_t)(din & 0xFF); /* a write: one byte */
        pending_out = 0;
    } else {
        uint16_t v = reg16(addr);
        pending_out = v;
        if (addr >= 0x02 && addr <= 0x16) set16(addr & 0x3E, (uint16_t)(v & ~0x8000u)); /* reading clears ND */
    }
    return dout;
}
SPIClass SPI;

/* ---- the sketch under test ---- */
#include "../adis_bridge.ino"

/* ---- checks ---- */
static int failures = 0, checks = 0;
#define CHECK(c, ...) do { checks++; if (!(c)) { failures++; fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__); \
    fprintf(stderr, __VA_ARGS__); fputc('\n', stderr); } } while (0)

static std::vector<adis_frame_t> frames;
static void on_frame(void *, const adis_frame_t *f) { frames.push_back(*f); }

static std::vector<adis_frame_t> drain() {
    adis_parser_t p;
    frames.clear();
    adis_parser_init(&p, ADIS_ROLE_HOST, on_frame, nullptr);
    adis_parser_feed(&p, serial_out.data(), serial_out.size());
    CHECK(p.garbage_bytes == 0 && p.crc_errors == 0, "bridge output has %u garbage bytes, %u CRC errors",
          p.garbage_bytes, p.crc_errors);
    serial_out.clear();
    return frames;
}

/* the sensor produces a sample: every output word gets ND (and EA when DIAG_STAT is set) */
static void sample(int k, uint16_t diag) {
    for (uint8_t a = 0x02; a <= 0x16; a += 2) {
        uint16_t v = (uint16_t)((a * 97 + k * 13) & 0x0FFF);
        set16(a, (uint16_t)(0x8000u | (diag ? 0x4000u : 0) | v));
    }
    set16(0x3C, diag);
}

static void edge() { isr(); loop(); }

static void send(const uint8_t *f, size_t n) { serial_in.insert(serial_in.end(), f, f + n); loop(); }

int main() {
    memset(regs, 0, sizeof regs);
    set16(0x36, 0x0001);
    set16(0x38, 0x0402);
    setup();
    /* 500 000: the rate a 16 MHz ATmega328P makes exactly (see the sketch header) */
    CHECK(serial_baud == 500000, "baud %lu", serial_baud);
    CHECK(isr != nullptr && isr_mode == RISING, "data-ready interrupt not attached on a rising edge");

    /* ten samples: seq 0..9, the clock latched at the edge, words as the sensor held them */
    for (int k = 0; k < 10; k++) {
        now_us = 1000000u + (uint32_t)k * 1221u;
        sample(k, k == 7 ? 0x0012 : 0);
        uint32_t edge_t = now_us;
        uint16_t want[ADIS_N_WORDS];
        for (unsigned i = 0; i < ADIS_N_WORDS; i++) want[i] = reg16((uint8_t)(0x02 + 2 * i));
        edge();
        std::vector<adis_frame_t> f = drain();
        CHECK(f.size() == 1, "sample %d: %zu frames", k, f.size());
        if (f.size() != 1) continue;
        CHECK(f[0].seq == k && f[0].clock_us == edge_t, "sample %d: seq %u clock %u", k, f[0].seq, f[0].clock_us);
        CHECK(memcmp(f[0].words, want, sizeof want) == 0, "sample %d: words differ from the sensor's", k);
        CHECK(f[0].diag_stat == (k == 7 ? 0x0012 : 0), "sample %d: DIAG_STAT 0x%04x", k, f[0].diag_stat);
    }
    CHECK(bad_transfers == 0 && spi_mode == SPI_MODE3 && spi_clock <= 2000000u, "SPI use: %d bad transfers, mode %d",
          bad_transfers, spi_mode);

    /* configuration: two byte writes per register, read back through a reply frame */
    uint8_t buf[16], pl[3];
    pl[0] = 0x38; pl[1] = 0x02; pl[2] = 0x01; /* SENS_AVG = 0x0102: ±75 °/s, 4 taps */
    size_t n = adis_encode(ADIS_T_WRITE, pl, 3, buf);
    uint8_t corrupt[16];
    memcpy(corrupt, buf, n);
    corrupt[5] ^= 0x01;                           /* same write, one bit flipped: must be ignored */
    send(corrupt, n);
    CHECK(reg16(0x38) == 0x0402, "a corrupt command was obeyed: SENS_AVG 0x%04x", reg16(0x38));
    send(buf, n);
    CHECK(reg16(0x38) == 0x0102, "SENS_AVG after write 0x%04x", reg16(0x38));
    pl[0] = 0x38;
    n = adis_encode(ADIS_T_READ, pl, 1, buf);
    send(buf, n);
    std::vector<adis_frame_t> r = drain();
    CHECK(r.size() == 1 && r[0].type == ADIS_T_READ_REPLY && r[0].address == 0x38 && r[0].value == 0x0102,
          "read reply wrong (%zu frames)", r.size());

    /* two edges before the loop gets to them (it was busy): one frame, the latest sample, and a
     * sequence gap of one that tells the host a sample was lost */
    now_us += 1221;
    isr();
    sample(40, 0);
    now_us += 1221;
    uint32_t t_second = now_us;
    isr();
    loop();
    std::vector<adis_frame_t> g = drain();
    CHECK(g.size() == 1 && g[0].seq == 11 && g[0].clock_us == t_second, "missed edge: %zu frames, seq %u", g.size(),
          g.empty() ? 0 : g[0].seq);

    /* stop: data-ready edges send nothing; start: the sequence shows the edges that fell meanwhile */
    n = adis_encode(ADIS_T_STOP, nullptr, 0, buf);
    send(buf, n);
    for (int k = 0; k < 3; k++) { sample(20 + k, 0); edge(); }
    CHECK(drain().empty(), "frames sent while stopped");
    n = adis_encode(ADIS_T_START, nullptr, 0, buf);
    send(buf, n);
    sample(30, 0);
    edge();
    std::vector<adis_frame_t> f = drain();
    CHECK(f.size() == 1 && f[0].seq == 15, "after start: %zu frames, seq %u", f.size(), f.empty() ? 0 : f[0].seq);

    printf("adis_bridge sketch: %d checks, %d failures\n", checks, failures);
    return failures ? 1 : 0;
}
