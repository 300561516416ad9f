/* Firmware-in-the-loop harness: runs the AVR build of adis_bridge.ino (make avr) in simavr, as an
 * ATmega328P at 16 MHz, wired to a simulated ADIS16354:
 *
 *   - an SPI slave on CS = PB2 (Arduino pin 10) that answers the sensor's 16-bit register
 *     protocol: a transfer's answer is the register the previous transfer asked for (reads
 *     are pipelined by one transfer), bit 15 of a command marks a write. Output register i
 *     (0 = SUPPLY_OUT 0x02 ... 10 = AUX_ADC 0x16) holds, for sample k, the pattern of
 *     pattern_word() below, with ND (bit 15) set until it is read once, and EA (bit 14) plus
 *     DIAG_STAT = DIAG_PATTERN on every ALARM_EVERY-th sample;
 *   - the data-ready output on PD2 (Arduino pin 2, INT0): a rising edge every 1/819.2 s, the
 *     sensor's default sample rate, the first FIRST_EDGE_US after reset (setup() is long done);
 *   - the UART0 transmit line, captured byte by byte with the cycle it left at.
 *
 * simavr 1.6 completes every SPI byte a fixed 100 µs after the write to SPDR, whatever the
 * clock: 24 bytes a sample would then take 2.4 ms, twice the 1.22 ms sample period. The harness
 * replaces that one SPDR write handler with one that completes the byte after 8 SCK periods of
 * the divider set in SPCR/SPSR (ATmega328P datasheet, "Relationship Between SCK and the
 * Oscillator Frequency" table), as the hardware does; the rest of simavr's SPI stays in use.
 *
 *   - the UART0 receive line: each rx@MICROS=HEX argument feeds those bytes (host commands) to
 *     the firmware at that time after reset, paced at the line rate by simavr's input FIFO.
 *     Registers other than the outputs and DIAG_STAT hold what was written to them.
 *
 * usage: adis_sim FIRMWARE.elf SECONDS OUT_PREFIX [LO:HI ...] [rx@MICROS=HEX ...]
 *   writes OUT_PREFIX.uart (the bytes), .uart_cycles (u64 cycle of each byte), .edges (u64 cycle
 *   of each data-ready edge) and .busy (u64 cycles per edge interval with the program counter
 *   outside the LO:HI byte-address ranges, which name the code that only polls), .prof (u64
 *   cycles spent at each flash word, byte address / 2, from the first edge on: the test maps it
 *   to symbols to say where the busy cycles go), and prints one JSON object with the register
 *   settings and SPI timing it saw.
 *
 * The simulated sensor is written from the protocol doc (../shared/docs/adis16354-serial.md);
 * the test (tests/test_firmware_avr.py) computes the same pattern in Python.
 */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "avr_ioport.h"
#include "avr_spi.h"
#include "avr_uart.h"
#include "sim_avr.h"
#include "sim_elf.h"

#define F_CPU_HZ 16000000u
#define SAMPLE_HZ 819.2
#define FIRST_EDGE_US 20000u
#define N_WORDS 11
#define REG_FIRST_OUT 0x02
#define REG_DIAG_STAT 0x3C
#define ND_BIT 0x8000u
#define EA_BIT 0x4000u
#define ALARM_EVERY 64u
#define DIAG_PATTERN 0x0010u /* over-range */
#define MAX_RANGES 16
/* ATmega328P register addresses in data space (datasheet, "Register Summary") */
#define A_SPCR 0x4C
#define A_SPSR 0x4D
#define A_SPDR 0x4E
#define SPCR_SPE 0x40
#define A_UCSR0A 0xC0
#define A_UBRR0L 0xC4
#define A_UBRR0H 0xC5

static avr_t *avr;
static uint32_t spi_divider(void);

/* --- growable u64 logs ------------------------------------------------------------------- */
typedef struct { uint64_t *v; size_t n, cap; } vec_t;
static void push(vec_t *a, uint64_t x) {
    if (a->n == a->cap) {
        a->cap = a->cap ? 2 * a->cap : 4096;
        a->v = realloc(a->v, a->cap * sizeof *a->v);
        if (!a->v) { fprintf(stderr, "adis_sim: out of memory\n"); exit(2); }
    }
    a->v[a->n++] = x;
}
static vec_t uart_cycles, edges, busy;
#define FLASH_WORDS 16384u /* ATmega328P: 32 KB of flash */
static uint64_t prof[FLASH_WORDS];
static uint8_t *uart_bytes;
static size_t uart_n, uart_cap;

/* --- the sensor ------------------------------------------------------------------------- */
static int64_t sample = -1; /* index of the latest data-ready edge */
static int nd_pending[N_WORDS];

/* 12-bit registers: SUPPLY_OUT, the three TEMP_OUT, AUX_ADC; the others 14-bit */
static uint16_t value_mask(int i) { return (i == 0 || i >= 7) ? 0x0FFFu : 0x3FFFu; }
static uint16_t pattern_word(int64_t k, int i) {
    return (uint16_t)(((uint64_t)k * 7u + (uint64_t)i * 1000u + 123u) & value_mask(i));
}
static int alarm_sample(int64_t k) { return k >= 0 && (uint64_t)k % ALARM_EVERY == ALARM_EVERY - 1; }
static uint8_t regfile[64]; /* the bytes written to the other registers */

static uint16_t read_register(uint8_t addr) {
    if (addr == REG_DIAG_STAT) return alarm_sample(sample) ? DIAG_PATTERN : 0;
    if (addr < REG_FIRST_OUT || addr > REG_FIRST_OUT + 2 * (N_WORDS - 1))
        return (uint16_t)(regfile[addr & 0x3E] | (regfile[(addr & 0x3E) + 1] << 8));
    if (sample < 0 || (addr & 1)) return 0;
    int i = (addr - REG_FIRST_OUT) / 2;
    uint16_t w = pattern_word(sample, i);
    if (nd_pending[i]) w |= ND_BIT;
    if (alarm_sample(sample)) w |= EA_BIT;
    nd_pending[i] = 0; /* ND clears once the register is read */
    return w;
}

/* SPI transfer state */
static int cs_low = 0, nbytes = 0;
static uint16_t cmd = 0, answer = 0, next_answer = 0;
static uint64_t cs_fall = 0, cs_rise = 0, min_stall = UINT64_MAX, max_cs_low = 0;
static uint64_t transfers = 0, bad_transfers = 0, stray_bytes = 0, bad_mode = 0, writes = 0;
static uint32_t sclk_hz = 0;

static void on_cs(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq; (void)param;
    if (!value && !cs_low) {
        /* CS goes low once when setup() makes the pin an output, before SPI is on: no transfer */
        if (!(avr->data[A_SPCR] & SPCR_SPE)) return;
        cs_low = 1;
        cs_fall = avr->cycle;
        if (cs_rise && cs_fall - cs_rise < min_stall) min_stall = cs_fall - cs_rise;
        nbytes = 0;
        cmd = 0;
        answer = next_answer;
        /* ADIS16354: SPI mode 3 (CPOL = 1, CPHA = 1), MSB first, the AVR the master */
        uint8_t spcr = avr->data[A_SPCR];
        if ((spcr & 0x7C) != 0x5C) bad_mode++;
        if (F_CPU_HZ / spi_divider() > sclk_hz) sclk_hz = F_CPU_HZ / spi_divider();
    } else if (value && cs_low) {
        cs_low = 0;
        cs_rise = avr->cycle;
        if (cs_rise - cs_fall > max_cs_low) max_cs_low = cs_rise - cs_fall;
        transfers++;
        if (nbytes != 2) { bad_transfers++; return; }
        if (cmd & 0x8000u) { writes++; next_answer = 0; regfile[(cmd >> 8) & 0x3F] = (uint8_t)cmd; }
        else next_answer = read_register((uint8_t)((cmd >> 8) & 0x3F));
    }
}

static void on_spi_byte(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq; (void)param;
    if (!cs_low) { stray_bytes++; return; }
    uint8_t out = nbytes == 0 ? (uint8_t)(answer >> 8) : (uint8_t)(answer & 0xFF);
    cmd = (uint16_t)((cmd << 8) | (value & 0xFF));
    nbytes++;
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_INPUT), out);
}

/* --- SPI byte timing (see the header) ----------------------------------------------------- */
static avr_spi_t *spi;
static uint32_t spi_divider(void) {
    static const uint8_t div[4] = {4, 16, 64, 128};
    return div[avr->data[A_SPCR] & 3] >> ((avr->data[A_SPSR] & 1) ? 1 : 0);
}
static avr_cycle_count_t spi_done(avr_t *a, avr_cycle_count_t when, void *param) {
    (void)when; (void)param;
    if (avr_regbit_get(a, spi->spe) && avr_regbit_get(a, spi->mstr)) {
        avr_raise_interrupt(a, &spi->spi);
        avr_raise_irq(spi->io.irq + SPI_IRQ_OUTPUT, a->data[A_SPDR]);
    }
    return 0;
}
static void spi_write(avr_t *a, avr_io_addr_t addr, uint8_t v, void *param) {
    (void)param;
    avr_regbit_clear(a, spi->spi.raised); /* writing SPDR starts a transfer and clears SPIF */
    avr_core_watch_write(a, addr, v);
    avr_cycle_timer_register(a, 8u * spi_divider(), spi_done, NULL);
}
static int install_spi_timing(void) {
    unsigned io = AVR_DATA_TO_IO(A_SPDR);
    spi = (avr_spi_t *)avr->io[io].w.param;
    if (!spi || !avr->io[io].w.c || spi->r_spdr != A_SPDR) return 0;
    avr->io[io].w.c = spi_write;
    return 1;
}

/* --- data ready -------------------------------------------------------------------------- */
static avr_irq_t *dr_pin;
static uint64_t first_edge, n_edges_max;
static uint64_t edge_at(uint64_t k) { return first_edge + (uint64_t)((double)k * F_CPU_HZ / SAMPLE_HZ); }

static avr_cycle_count_t dr_fall(avr_t *a, avr_cycle_count_t when, void *param) {
    (void)a; (void)param; (void)when;
    avr_raise_irq(dr_pin, 0);
    return 0;
}
static avr_cycle_count_t dr_rise(avr_t *a, avr_cycle_count_t when, void *param) {
    (void)param;
    sample++;
    for (int i = 0; i < N_WORDS; i++) nd_pending[i] = 1;
    push(&edges, when);
    push(&busy, 0);
    avr_raise_irq(dr_pin, 1);
    /* a pulse a quarter period wide: only the rising edge matters to the firmware */
    avr_cycle_timer_register(a, (avr_cycle_count_t)(F_CPU_HZ / SAMPLE_HZ / 4), dr_fall, NULL);
    uint64_t k = (uint64_t)sample + 1;
    return k < n_edges_max ? edge_at(k) : 0;
}

/* --- UART -------------------------------------------------------------------------------- */
static void on_uart_byte(struct avr_irq_t *irq, uint32_t value, void *param) {
    (void)irq; (void)param;
    if (uart_n == uart_cap) {
        uart_cap = uart_cap ? 2 * uart_cap : 65536;
        uart_bytes = realloc(uart_bytes, uart_cap);
        if (!uart_bytes) { fprintf(stderr, "adis_sim: out of memory\n"); exit(2); }
    }
    uart_bytes[uart_n++] = (uint8_t)value;
    push(&uart_cycles, avr->cycle);
}

/* host commands: bytes fed to the UART receiver at a given cycle */
#define MAX_RX 16
typedef struct { uint8_t b[64]; size_t n; } rx_burst_t;
static rx_burst_t rx[MAX_RX];
static avr_cycle_count_t rx_send(avr_t *a, avr_cycle_count_t when, void *param) {
    (void)when;
    rx_burst_t *r = param;
    for (size_t i = 0; i < r->n; i++)
        avr_raise_irq(avr_io_getirq(a, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT), r->b[i]);
    return 0;
}

static int write_file(const char *prefix, const char *ext, const void *data, size_t size) {
    char path[4096];
    snprintf(path, sizeof path, "%s%s", prefix, ext);
    FILE *f = fopen(path, "wb");
    if (!f || (size && fwrite(data, 1, size, f) != size) || fclose(f)) {
        fprintf(stderr, "adis_sim: cannot write %s\n", path);
        return 0;
    }
    return 1;
}

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: adis_sim FIRMWARE.elf SECONDS OUT_PREFIX [LO:HI ...]\n");
        return 2;
    }
    double seconds = atof(argv[2]);
    uint32_t lo[MAX_RANGES], hi[MAX_RANGES], rx_us[MAX_RX];
    int nr = 0, nrx = 0;
    for (int a = 4; a < argc; a++) {
        unsigned pos = 0;
        if (!strncmp(argv[a], "rx@", 3) && nrx < MAX_RX &&
            sscanf(argv[a], "rx@%" SCNu32 "=%n", &rx_us[nrx], &pos) == 1 && pos) {
            const char *h = argv[a] + pos;
            size_t len = strlen(h);
            rx_burst_t *r = &rx[nrx++];
            for (r->n = 0; r->n < sizeof r->b && 2 * r->n + 1 < len; r->n++) {
                unsigned v;
                if (sscanf(h + 2 * r->n, "%2x", &v) != 1) break;
                r->b[r->n] = (uint8_t)v;
            }
            if (r->n == 0 || 2 * r->n != len) {
                fprintf(stderr, "adis_sim: %s: want rx@MICROS=HEX, at most %zu bytes\n", argv[a], sizeof r->b);
                return 2;
            }
        } else if (nr < MAX_RANGES && sscanf(argv[a], "%" SCNx32 ":%" SCNx32, &lo[nr], &hi[nr]) == 2) {
            nr++;
        } else {
            fprintf(stderr, "adis_sim: %s is not a LO:HI address range nor rx@MICROS=HEX\n", argv[a]);
            return 2;
        }
    }
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "adis_sim: cannot read %s\n", argv[1]);
        return 2;
    }
    avr = avr_make_mcu_by_name("atmega328p");
    if (!avr) { fprintf(stderr, "adis_sim: simavr has no atmega328p\n"); return 2; }
    avr_init(avr);
    avr->log = LOG_ERROR;
    avr_load_firmware(avr, &fw);
    avr->frequency = F_CPU_HZ;

    if (!install_spi_timing()) {
        fprintf(stderr, "adis_sim: this simavr's SPI is not the one the harness knows (SPDR handler)\n");
        return 2;
    }
    uint32_t flags = 0; /* no console echo, no sleeping while the firmware polls UCSR0A */
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), on_uart_byte, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_SPI_GETIRQ(0), SPI_IRQ_OUTPUT), on_spi_byte, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), IOPORT_IRQ_PIN2), on_cs, NULL);
    dr_pin = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), IOPORT_IRQ_PIN2);
    avr_raise_irq(dr_pin, 0);

    first_edge = (uint64_t)FIRST_EDGE_US * (F_CPU_HZ / 1000000u);
    n_edges_max = (uint64_t)(seconds * SAMPLE_HZ + 0.5);
    avr_cycle_timer_register(avr, first_edge, dr_rise, NULL);
    for (int i = 0; i < nrx; i++)
        avr_cycle_timer_register(avr, (avr_cycle_count_t)rx_us[i] * (F_CPU_HZ / 1000000u), rx_send, &rx[i]);
    /* run on one frame period past the last edge, so its frame is out */
    uint64_t end = edge_at(n_edges_max) + 2u * (uint64_t)(F_CPU_HZ / SAMPLE_HZ);

    int state = cpu_Running;
    while (avr->cycle < end) {
        uint32_t pc = avr->pc;
        uint64_t c0 = avr->cycle;
        state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) break;
        if (busy.n) {
            int idle = 0;
            for (int r = 0; r < nr; r++) idle |= pc >= lo[r] && pc < hi[r];
            if (!idle) busy.v[busy.n - 1] += avr->cycle - c0;
            if (pc / 2 < FLASH_WORDS) prof[pc / 2] += avr->cycle - c0;
        }
    }
    if (state == cpu_Done || state == cpu_Crashed) {
        fprintf(stderr, "adis_sim: the firmware stopped (%s) at pc 0x%04" PRIx32 ", cycle %" PRIu64 "\n",
                state == cpu_Crashed ? "crashed" : "done", avr->pc, (uint64_t)avr->cycle);
        return 1;
    }
    const char *out = argv[3];
    if (!write_file(out, ".uart", uart_bytes, uart_n) ||
        !write_file(out, ".uart_cycles", uart_cycles.v, uart_cycles.n * sizeof(uint64_t)) ||
        !write_file(out, ".edges", edges.v, edges.n * sizeof(uint64_t)) ||
        !write_file(out, ".busy", busy.v, busy.n * sizeof(uint64_t)) ||
        !write_file(out, ".prof", prof, sizeof prof))
        return 2;
    printf("{\"f_cpu_hz\": %u, \"cycles\": %" PRIu64 ", \"edges\": %zu, \"uart_bytes\": %zu, "
           "\"ubrr0\": %u, \"u2x0\": %u, \"spi_transfers\": %" PRIu64 ", \"spi_bad_transfers\": %" PRIu64 ", "
           "\"spi_stray_bytes\": %" PRIu64 ", \"spi_bad_mode\": %" PRIu64 ", \"spi_writes\": %" PRIu64 ", "
           "\"sclk_hz\": %u, \"min_stall_cycles\": %" PRIu64 ", \"max_cs_low_cycles\": %" PRIu64 ", "
           "\"alarm_every\": %u, \"diag_pattern\": %u, \"first_edge_cycle\": %" PRIu64 "}\n",
           F_CPU_HZ, (uint64_t)avr->cycle, edges.n, uart_n,
           (unsigned)(avr->data[A_UBRR0L] | (avr->data[A_UBRR0H] << 8)), (unsigned)((avr->data[A_UCSR0A] >> 1) & 1),
           transfers, bad_transfers, stray_bytes, bad_mode, writes, sclk_hz,
           min_stall == UINT64_MAX ? 0 : min_stall, max_cs_low, ALARM_EVERY, DIAG_PATTERN, first_edge);
    return 0;
}
