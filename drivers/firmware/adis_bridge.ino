/* ADIS16354 serial bridge firmware, protocol version 1 (docs/drivers.md,
 * ../shared/docs/adis16354-serial.md). Arduino-compatible: `make test` runs it on the host
 * against stand-ins for the Arduino core, `make avr` builds it for an ATmega328P at 16 MHz and
 * tests/test_firmware_avr.py runs that build in simavr against a simulated sensor.
 *
 * On every data-ready edge it reads the 11 output registers SUPPLY_OUT..AUX_ADC (0x02..0x16),
 * each with its own 16-bit SPI transfer (the ADIS16354 has no burst read), reads DIAG_STAT when
 * any word has its EA bit set, and sends one 36-byte data frame with a sequence counter and the
 * microsecond clock latched at the edge. The bridge never scales: every bit, ND and EA included,
 * reaches the host. Commands from the host: 0x81 write a 16-bit register (two byte writes),
 * 0x82 read a register (answered by a 0x02 frame), 0x83 stop streaming, 0x84 start.
 *
 * Wiring (Arduino Uno/Nano style; change the pins for your board): SPI SCK/MOSI/MISO, CS on
 * pin 10, the sensor's data-ready output (DIO1) on pin 2 (interrupt 0). SPI mode 3, MSB first;
 * 1 MHz keeps well inside the sensor's SCLK limit at any SMPL_PRD.
 *
 * UART 500 000 baud, 8N1. A frame is 36 bytes of 10 bits: 819.2 samples/s need 294 912 bit/s,
 * so this rate carries them with 41 % to spare. The rate must be one the AVR makes exactly:
 * its UART divides the clock by an integer (ATmega328P datasheet, "Equations for Calculating
 * Baud Rate Register Setting": BAUD = f_osc / (8 (UBRRn + 1)) with U2Xn = 1), so at 16 MHz
 * 500 000 is UBRRn = 3 with 0.0 % error, as the datasheet's UBRRn-settings table for
 * f_osc = 16.0000 MHz lists it. 460 800 is not reachable: UBRRn = 3 gives 500 000 (+8.5 %),
 * UBRRn = 4 gives 400 000 (-13.2 %), far beyond the receiver tolerance of about ±2 % the
 * datasheet gives ("Asynchronous Operational Range"). 1 000 000 (UBRRn = 1) is exact too, but
 * not every USB-serial adapter makes it, and 500 000 leaves enough margin. Arduino's
 * Serial.begin picks U2X and UBRRn = 3 for this rate by itself; the ATmega328P driver below
 * sets the same registers, and refuses to build for a rate the clock does not divide exactly.
 *
 * The data-ready configuration (MSC_CTRL) is left at the sensor's power-on setting; check the
 * datasheet's MSC_CTRL table for the DIO line and polarity your board needs.
 */
#include <Arduino.h>
#include <SPI.h>

extern "C" {
#include "adis_frame.h"
}

static const uint8_t PIN_CS = 10;
static const uint8_t PIN_DATA_READY = 2;
static const uint32_t BAUD = 500000;
static const uint8_t REG_FIRST_OUT = 0x02, REG_DIAG_STAT = 0x3C;
static const uint16_t EA_BIT = 0x4000;
/* SPI stall time between 16-bit transfers (datasheet timing: t_STALL ≥ 9 µs in normal mode) */
static const uint16_t STALL_US = 10;

static SPISettings spi_cfg(1000000, MSBFIRST, SPI_MODE3);
static volatile bool data_ready = false;
static volatile uint32_t edge_clock_us = 0;
/* Counts every data-ready edge, sent or not: the frame's sequence number is the count at its
 * edge, so a sample the loop could not keep up with (or that fell during a stop) shows up at the
 * host as a sequence gap instead of vanishing. */
static volatile uint16_t edge_count = 0;
static bool streaming = true;
static adis_parser_t parser;

/* The UART. On the ATmega328P (Uno, Nano) the bridge drives USART0 itself instead of through
 * Arduino's HardwareSerial: that class queues a buffer one virtual write(uint8_t) call per
 * byte, and its data-register-empty interrupt saves every call-clobbered register to call an
 * out-of-line handler; for 36 bytes a sample the two were the largest share of the CPU time
 * (simavr profile, docs/drivers.md). Here a frame is copied into a 128-byte ring (three frames
 * and a reply) and the interrupt handler moves one byte into UDR0: the interrupt-driven
 * transmit of the datasheet's USART chapter ("Data Register Empty Interrupt"). uart_write
 * waits only when the ring is full, which at 59 % line use needs the host to send many
 * commands at once. Other boards use Serial. */
#if defined(__AVR_ATmega328P__)
#include <avr/interrupt.h>
#include <avr/io.h>
/* BAUD = f_osc / (8 (UBRR0 + 1)) with U2X0 = 1 (datasheet, "Equations for Calculating Baud Rate
 * Register Setting"): an integer divisor, or the rate is off (see the header) */
static_assert(F_CPU % (8UL * BAUD) == 0, "the UART cannot make BAUD exactly from F_CPU");
static const uint16_t UBRR_VALUE = (uint16_t)(F_CPU / (8UL * BAUD) - 1);
static const uint8_t TX_SIZE = 128, RX_SIZE = 64; /* powers of two: the indices wrap by a mask */
static volatile uint8_t tx_ring[TX_SIZE], rx_ring[RX_SIZE];
static volatile uint8_t tx_head, tx_tail, rx_head, rx_tail;

ISR(USART_UDRE_vect) {
    uint8_t t = tx_tail;
    UDR0 = tx_ring[t];
    t = (uint8_t)((t + 1u) & (TX_SIZE - 1u));
    tx_tail = t;
    if (t == tx_head) UCSR0B &= (uint8_t)~_BV(UDRIE0); /* ring empty: stop asking */
}

ISR(USART_RX_vect) {
    bool parity_error = UCSR0A & _BV(UPE0); /* read before UDR0, as the datasheet requires */
    uint8_t c = UDR0;
    uint8_t h = rx_head, next = (uint8_t)((h + 1u) & (RX_SIZE - 1u));
    if (!parity_error && next != rx_tail) { /* a full ring drops the byte; the parser resyncs */
        rx_ring[h] = c;
        rx_head = next;
    }
}

static void uart_begin() {
    UCSR0A = _BV(U2X0);
    UBRR0H = (uint8_t)(UBRR_VALUE >> 8);
    UBRR0L = (uint8_t)UBRR_VALUE;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

static int uart_read() {
    uint8_t t = rx_tail;
    if (t == rx_head) return -1;
    uint8_t c = rx_ring[t];
    rx_tail = (uint8_t)((t + 1u) & (RX_SIZE - 1u));
    return c;
}

static void uart_write(const uint8_t *data, uint8_t n) {
    uint8_t h = tx_head;
    for (uint8_t i = 0; i < n; i++) {
        uint8_t next = (uint8_t)((h + 1u) & (TX_SIZE - 1u));
        while (next == tx_tail) { /* full: the interrupt frees a byte every 20 µs */
        }
        tx_ring[h] = data[i];
        h = next;
    }
    /* publish the bytes, then enable the interrupt. UCSR0B is beyond the reach of sbi, and the
     * handler clears UDRIE0 in it: without cli the handler could empty the ring between our
     * read and write of UCSR0B, and our stale write would re-enable it on an empty ring. */
    uint8_t sreg = SREG;
    cli();
    tx_head = h;
    UCSR0B |= _BV(UDRIE0);
    SREG = sreg;
}
#else
static void uart_begin() { Serial.begin(BAUD); }
static int uart_read() { return Serial.available() ? Serial.read() : -1; }
static void uart_write(const uint8_t *data, uint8_t n) { Serial.write(data, n); }
#endif

static void on_data_ready() {
    edge_clock_us = micros();
    edge_count++;
    data_ready = true;
}

/* Chip select. digitalWrite looks the pin's port and mask up in flash tables and checks for a
 * PWM timer on every call; the bridge toggles CS 24 times a sample, so on the AVR it writes
 * the port register it looked up once in setup(). The
 * read-modify-write is not atomic, which is safe only because no interrupt handler of this
 * firmware writes CS's port. */
#if defined(__AVR__)
static volatile uint8_t *cs_port;
static uint8_t cs_mask;
static inline void cs_init() {
    cs_port = portOutputRegister(digitalPinToPort(PIN_CS));
    cs_mask = digitalPinToBitMask(PIN_CS);
}
static inline void cs_low() { *cs_port &= (uint8_t)~cs_mask; }
static inline void cs_high() { *cs_port |= cs_mask; }
#else
static inline void cs_init() {}
static inline void cs_low() { digitalWrite(PIN_CS, LOW); }
static inline void cs_high() { digitalWrite(PIN_CS, HIGH); }
#endif

/* One 16-bit transfer, inside a transaction (spi_begin/spi_end around a group of them): sends
 * `out`, returns what the sensor shifted out (the answer to the previous command: reads are
 * pipelined by one transfer). The stall follows every transfer, so the next one, of this group
 * or the next, never starts sooner. */
static void spi_begin() { SPI.beginTransaction(spi_cfg); }
static void spi_end() { SPI.endTransaction(); }
static uint16_t xfer16(uint16_t out) {
    cs_low();
    uint16_t in = SPI.transfer16(out);
    cs_high();
    delayMicroseconds(STALL_US);
    return in;
}

/* A read command is the register address in bits 13:8 with bit 15 clear. */
static uint16_t read_reg(uint8_t addr) {
    xfer16((uint16_t)(addr & 0x3F) << 8);
    return xfer16(0);
}

/* A write command sets bit 15; a 16-bit register takes two byte writes, low address first. */
static void write_reg(uint8_t addr, uint16_t value) {
    xfer16(0x8000u | ((uint16_t)(addr & 0x3F) << 8) | (value & 0xFF));
    xfer16(0x8000u | ((uint16_t)((addr + 1) & 0x3F) << 8) | (value >> 8));
}

static void on_command(void *ctx, const adis_frame_t *f) {
    (void)ctx;
    uint8_t out[16];
    switch (f->type) {
    case ADIS_T_WRITE:
        spi_begin();
        write_reg(f->address, f->value);
        spi_end();
        break;
    case ADIS_T_READ: {
        spi_begin();
        uint16_t value = read_reg(f->address);
        spi_end();
        size_t n = adis_encode_reply(f->address, value, out);
        uart_write(out, (uint8_t)n);
        break;
    }
    case ADIS_T_STOP:
        streaming = false;
        break;
    case ADIS_T_START:
        streaming = true;
        break;
    }
}

void setup() {
    pinMode(PIN_CS, OUTPUT);
    digitalWrite(PIN_CS, HIGH);
    cs_init();
    SPI.begin();
    uart_begin();
    adis_parser_init(&parser, ADIS_ROLE_BRIDGE, on_command, NULL);
    pinMode(PIN_DATA_READY, INPUT);
    attachInterrupt(digitalPinToInterrupt(PIN_DATA_READY), on_data_ready, RISING);
}

/* Kept out of line (it is called once and the compiler would inline it into loop()) so that
 * the simavr test can tell the cycles spent on a sample from the cycles loop() spends polling. */
__attribute__((noinline)) static void send_sample(uint16_t seq, uint32_t clock_us) {
    uint16_t words[ADIS_N_WORDS];
    uint16_t any = 0;
    /* pipelined reads: each transfer sends the next address and returns the previous one */
    spi_begin();
    xfer16((uint16_t)REG_FIRST_OUT << 8);
    for (uint8_t i = 0; i < ADIS_N_WORDS; i++) {
        uint8_t next = (uint8_t)(REG_FIRST_OUT + 2 * (i + 1));
        words[i] = xfer16((unsigned)i + 1u < ADIS_N_WORDS ? (uint16_t)((uint16_t)next << 8) : 0);
        any |= words[i];
    }
    uint16_t diag = (any & EA_BIT) ? read_reg(REG_DIAG_STAT) : 0;
    spi_end();
    uint8_t frame[ADIS_DATA_FRAME_LEN];
    size_t n = adis_encode_data(seq, clock_us, words, diag, frame);
    uart_write(frame, (uint8_t)n);
}

void loop() {
    for (int c; (c = uart_read()) >= 0;) {
        uint8_t b = (uint8_t)c;
        adis_parser_feed(&parser, &b, 1);
    }
    if (data_ready) {
        noInterrupts();
        uint32_t t = edge_clock_us;
        uint16_t seq = (uint16_t)(edge_count - 1u); /* the latest edge: its registers are current */
        data_ready = false;
        interrupts();
        if (streaming) send_sample(seq, t);
    }
}
