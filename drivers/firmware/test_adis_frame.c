/* Host test of adis_frame.c against the shared vectors tests/vectors/adis_frames.json (the same
 * file the Python tests read). The JSON holds one vector per line, so a line scanner suffices.
 * Exit status 0 when every vector passes. Usage: test_adis_frame [path/to/adis_frames.json] */
#include "adis_frame.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int failures = 0, checks = 0;
#define CHECK(cond, ...)                                                                  \
    do {                                                                                  \
        checks++;                                                                         \
        if (!(cond)) {                                                                    \
            failures++;                                                                   \
            fprintf(stderr, "FAIL %s:%d: ", __FILE__, __LINE__);                          \
            fprintf(stderr, __VA_ARGS__);                                                 \
            fputc('\n', stderr);                                                          \
        }                                                                                 \
    } while (0)

/* the text right after `"key": ` + opener on the line (opener "\"" for a string, "[" for an
 * array, "" for a number), or NULL when the key is absent */
static const char *value_of(const char *line, const char *key, const char *opener)
{
    char pat[64];
    snprintf(pat, sizeof pat, "\"%s\": %s", key, opener);
    const char *p = strstr(line, pat);
    return p ? p + strlen(pat) : NULL;
}

/* value of "key": <int> on the line, or def */
static long get_int(const char *line, const char *key, long def)
{
    const char *p = value_of(line, key, "");
    return p ? strtol(p, NULL, 10) : def;
}

/* "key": "hex" → bytes; returns the count or -1 when absent */
static long get_hex(const char *line, const char *key, uint8_t *out, size_t cap)
{
    const char *p = value_of(line, key, "\"");
    if (!p) return -1;
    size_t n = 0;
    while (p[0] && p[0] != '"' && p[1] && n < cap) {
        char b[3] = {p[0], p[1], 0};
        out[n++] = (uint8_t)strtoul(b, NULL, 16);
        p += 2;
    }
    return (long)n;
}

/* "key": [a, b, ...] → ints; returns the count or -1 */
static long get_ints(const char *line, const char *key, long *out, size_t cap)
{
    const char *p = value_of(line, key, "[");
    if (!p) return -1;
    size_t n = 0;
    while (*p && *p != ']' && n < cap) {
        char *end;
        long v = strtol(p, &end, 10);
        if (end == p) break;
        out[n++] = v;
        p = end;
        while (*p == ',' || *p == ' ') p++;
    }
    return (long)n;
}

static void get_name(const char *line, char *name, size_t cap)
{
    const char *p = value_of(line, "name", "\"");
    name[0] = 0;
    if (!p) return;
    size_t i = 0;
    while (*p && *p != '"' && i + 1 < cap) name[i++] = *p++;
    name[i] = 0;
}

typedef struct {
    long ids[64];
    long types[64];
    int n;
} collected_t;

static void collect(void *ctx, const adis_frame_t *f)
{
    collected_t *c = (collected_t *)ctx;
    if (c->n < 64) {
        c->ids[c->n] = (f->type == ADIS_T_DATA) ? f->seq : f->address;
        c->types[c->n] = f->type;
        c->n++;
    }
}

static void test_crc(const char *line)
{
    uint8_t d[256];
    long n = get_hex(line, "data_hex", d, sizeof d);
    long want = get_int(line, "crc", -1);
    CHECK(adis_crc16(d, (size_t)(n < 0 ? 0 : n)) == (uint16_t)want, "crc of %ld bytes: got 0x%04x want 0x%04lx", n,
          adis_crc16(d, (size_t)n), want);
}

static void test_data(const char *line, const char *name)
{
    uint8_t want[64], got[64];
    long n = get_hex(line, "hex", want, sizeof want);
    long words[16];
    long nw = get_ints(line, "words", words, 16);
    CHECK(n == (long)ADIS_DATA_FRAME_LEN && nw == ADIS_N_WORDS, "%s: vector malformed", name);
    uint16_t w[ADIS_N_WORDS];
    for (unsigned i = 0; i < ADIS_N_WORDS; i++) w[i] = (uint16_t)words[i];
    size_t len = adis_encode_data((uint16_t)get_int(line, "seq", 0), (uint32_t)get_int(line, "clock_us", 0), w,
                                  (uint16_t)get_int(line, "diag_stat", 0), got);
    CHECK(len == (size_t)n && memcmp(got, want, len) == 0, "%s: encoded frame differs from the vector", name);
    /* and the host parser gets the same fields back */
    collected_t c = {0};
    adis_parser_t p;
    adis_parser_init(&p, ADIS_ROLE_HOST, collect, &c);
    adis_parser_feed(&p, want, (size_t)n);
    CHECK(c.n == 1 && c.ids[0] == get_int(line, "seq", -1), "%s: parser did not return the frame", name);
}

static void test_command(const char *line, const char *name)
{
    uint8_t want[64], got[64], pl[32];
    long n = get_hex(line, "hex", want, sizeof want);
    long pn = get_hex(line, "payload_hex", pl, sizeof pl);
    uint8_t type = (uint8_t)get_int(line, "type", 0);
    size_t len = adis_encode(type, pl, (uint8_t)(pn < 0 ? 0 : pn), got);
    CHECK(len == (size_t)n && memcmp(got, want, len) == 0, "%s: encoded command differs", name);
    /* commands parse on the bridge side, the read reply on the host side */
    collected_t c = {0};
    adis_parser_t p;
    adis_parser_init(&p, type & 0x80 ? ADIS_ROLE_BRIDGE : ADIS_ROLE_HOST, collect, &c);
    adis_parser_feed(&p, want, (size_t)n);
    CHECK(c.n == 1 && c.types[0] == type, "%s: parser did not accept the command", name);
    /* the other role must reject it (a bridge must never obey its own output) */
    collected_t c2 = {0};
    adis_parser_init(&p, type & 0x80 ? ADIS_ROLE_HOST : ADIS_ROLE_BRIDGE, collect, &c2);
    adis_parser_feed(&p, want, (size_t)n);
    CHECK(c2.n == 0, "%s: the wrong role accepted the frame", name);
}

static void test_stream(const char *line, const char *name)
{
    static uint8_t s[8192];
    long n = get_hex(line, "hex", s, sizeof s);
    long ids[64], types[64];
    long ni = get_ints(line, "frame_ids", ids, 64);
    get_ints(line, "frame_types", types, 64);
    /* feed in uneven pieces: the result must not depend on how the bytes arrive */
    for (size_t piece = 1; piece <= 37; piece += 12) {
        collected_t c = {0};
        adis_parser_t p;
        adis_parser_init(&p, ADIS_ROLE_HOST, collect, &c);
        for (long k = 0; k < n; k += (long)piece)
            adis_parser_feed(&p, s + k, (size_t)((k + (long)piece <= n) ? piece : (size_t)(n - k)));
        int same = (c.n == ni);
        for (int i = 0; same && i < c.n; i++) same = (c.ids[i] == ids[i] && c.types[i] == types[i]);
        CHECK(same, "%s (pieces of %zu): got %d frames, want %ld", name, piece, c.n, ni);
        CHECK(p.crc_errors == (uint32_t)get_int(line, "crc_errors", -1), "%s: crc_errors %u", name, p.crc_errors);
        CHECK(p.length_errors == (uint32_t)get_int(line, "length_errors", -1), "%s: length_errors %u", name,
              p.length_errors);
        CHECK(p.garbage_bytes == (uint32_t)get_int(line, "garbage_bytes", -1), "%s: garbage_bytes %u want %ld", name,
              p.garbage_bytes, get_int(line, "garbage_bytes", -1));
    }
}

int main(int argc, char **argv)
{
    const char *path = argc > 1 ? argv[1] : "../../tests/vectors/adis_frames.json";
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(stderr, "cannot open %s\n", path);
        return 2;
    }
    static char line[65536];
    int vectors = 0;
    while (fgets(line, sizeof line, f)) {
        char name[64];
        get_name(line, name, sizeof name);
        if (strstr(line, "\"kind\": \"crc\"")) test_crc(line);
        else if (strstr(line, "\"kind\": \"data\"")) test_data(line, name);
        else if (strstr(line, "\"kind\": \"command\"")) test_command(line, name);
        else if (strstr(line, "\"kind\": \"stream\"")) test_stream(line, name);
        else continue;
        vectors++;
    }
    fclose(f);
    /* the standard check value of CRC-16/CCITT-FALSE, independent of the file */
    CHECK(adis_crc16((const uint8_t *)"123456789", 9) == 0x29B1, "check value");
    CHECK(vectors >= 20, "only %d vectors read from %s", vectors, path);
    printf("adis_frame: %d vectors, %d checks, %d failures\n", vectors, checks, failures);
    return failures ? 1 : 0;
}
