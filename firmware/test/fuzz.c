/* Fuzzing the firmware logic (src/logic/) as the board runs it: bytes into the stream decoder, frames
 * into the controller, the 1 kHz watchdog poll and the 100 Hz control step on a crude motor, built with
 * AddressSanitizer and UBSan (make fuzz). Every input is checked against oracles written here, apart
 * from the code under test:
 *   - every frame the decoder accepts is what its bytes say: the block since the last delimiter,
 *     COBS-decoded and CRC-checked by this file's own table-driven code, has the version, type and
 *     length of the frame, and the frame re-encodes to those header and payload bytes;
 *   - HELLO validation agrees with this file's own reading of docs/protocol.md;
 *   - a COMMAND is applied exactly when it is newer (u16 serial arithmetic) than the last one
 *     applied since the last accepted HELLO;
 *   - the drive never runs at a poll the watchdog timeout (the HELLO's, at most CMD_WATCHDOG_TIMEOUT_MS)
 *     or more after the last COMMAND applied, nor before a HELLO was accepted, and it stops after
 *     the input (the link gone quiet); duties are finite and within [-1, 1];
 *   - every STATE frame the controller builds decodes again (host direction).
 * An input is a list of chunks: [gap byte][length byte][length wire bytes]; the gap (ms) passes before
 * the chunk's bytes arrive (bit 7 set: 8 x the low 7 bits). Generated inputs: random bytes, valid
 * frame sequences mutated (bit flips, byte changes, truncation, insertion, deletion, COBS code bytes,
 * wrong CRC, valid CRC over a wrong length or field), sequence jumps, reordered frames, HELLO storms.
 *
 *   fuzz -n INPUTS [-s SEED] [-o DIR]   generate and run; inputs that found something go to DIR
 *   fuzz FILE...                        replay inputs (the regression corpus test/corpus/)
 * Prints "inputs N seconds S per_second R findings F collisions C" and exits 1 if F > 0. A sanitizer
 * report aborts the run; the input that caused it is first written to DIR/crash-<seed>-<n>.bin. */
#define _POSIX_C_SOURCE 199309L /* clock_gettime */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <sanitizer/common_interface_defs.h>

#include "cmd_watchdog.h"
#include "controller.h"
#include "protocol.h"

#define MAX_INPUT 4096u

/* ---- independent oracles ---------------------------------------------------------------------- */
static uint16_t crc_table[256];

static void crc_init(void)
{
    for (unsigned i = 0; i < 256; i++) {
        uint16_t c = (uint16_t)(i << 8);
        for (int b = 0; b < 8; b++) {
            c = (uint16_t)((c & 0x8000u) ? (unsigned)(c << 1) ^ 0x1021u : (unsigned)(c << 1));
        }
        crc_table[i] = c;
    }
}

static uint16_t crc_ref(const uint8_t *d, size_t n)
{
    uint16_t c = 0xFFFFu;
    for (size_t i = 0; i < n; i++) {
        c = (uint16_t)((c << 8) ^ crc_table[((c >> 8) ^ d[i]) & 0xFFu]);
    }
    return c;
}

/* COBS decode, written apart from protocol.c; -1 if malformed. */
static int cobs_ref(const uint8_t *in, size_t n, uint8_t *out, size_t cap)
{
    size_t o = 0, i = 0;
    while (i < n) {
        unsigned code = in[i++];
        if (code == 0u) return -1;
        for (unsigned k = 1; k < code; k++) {
            if (i >= n || in[i] == 0u || o >= cap) return -1;
            out[o++] = in[i++];
        }
        if (code < 0xFFu && i < n) {
            if (o >= cap) return -1;
            out[o++] = 0u;
        }
    }
    return (int)o;
}

static size_t payload_ref(uint8_t type)
{
    return type == OF_HELLO ? 24u : type == OF_COMMAND ? 8u : type == OF_HELLO_ACK ? 10u : type == OF_STATE ? 32u : 0u;
}

static bool hello_valid_ref(const of_hello_t *h)
{
    const float g[4] = {h->kp, h->ki, h->kd, h->feedforward};
    for (int i = 0; i < 4; i++) {
        if (!isfinite(g[i]) || g[i] < 0.0f || g[i] > 1000.0f) return false;   /* docs/protocol.md */
    }
    return h->max_speed_counts_s > 0.0f && h->max_speed_counts_s <= 32767.0f && h->command_timeout_ms >= 10u
           && h->command_timeout_ms <= 1000u;
}

static bool seq_newer_ref(uint16_t a, uint16_t b)
{
    int d = ((int)a - (int)b + 65536) % 65536;
    return d >= 1 && d <= 32767;
}

/* ---- random numbers (xorshift64*) --------------------------------------------------------------- */
static uint64_t rng_state;
static uint32_t rnd(void)
{
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return (uint32_t)((rng_state * 2685821657736338717ull) >> 32);
}
static uint32_t below(uint32_t n) { return n ? rnd() % n : 0u; }

/* ---- the run ------------------------------------------------------------------------------------ */
static uint8_t input[MAX_INPUT];
static size_t input_len;
static const char *out_dir = NULL;
static uint64_t run_seed, run_index;
static unsigned long findings, collisions;
static bool input_found;    /* this input found something (saved once) */
/* The blocks the generator emitted intact (FNV-1a of their bytes): an accepted block not among them is
 * a mutated frame whose CRC still held (a CRC-16 collision, about 1 in 65536 of multi-bit errors). */
static uint32_t intact[256];
static size_t n_intact;
static bool generating;

static uint32_t fnv(const uint8_t *d, size_t n)
{
    uint32_t h = 2166136261u;
    for (size_t i = 0; i < n; i++) h = (h ^ d[i]) * 16777619u;
    return h;
}

static void save_input(const char *kind)
{
    if (!out_dir) return;
    char path[512];
    snprintf(path, sizeof path, "%s/%s-%llu-%llu.bin", out_dir, kind, (unsigned long long)run_seed,
             (unsigned long long)run_index);
    FILE *f = fopen(path, "wb");
    if (f) {
        fwrite(input, 1, input_len, f);
        fclose(f);
        fprintf(stderr, "saved %s\n", path);
    }
}

static void on_death(void) { save_input("crash"); }

static void finding(const char *what, unsigned long a, unsigned long b)
{
    findings++;
    fprintf(stderr, "FINDING (seed %llu input %llu): %s (%lu, %lu)\n", (unsigned long long)run_seed,
            (unsigned long long)run_index, what, a, b);
    if (!input_found) {
        input_found = true;
        save_input("finding");
    }
}

typedef struct {
    of_controller_t c;
    of_decoder_t dec;
    uint32_t now;               /* MCU clock [us] */
    uint32_t last_tick;
    uint16_t raw[3];
    float speed[3];             /* the crude motors [counts/s] */
    bool configured_ref;
    bool have_applied;          /* a command applied since the last accepted HELLO */
    uint16_t applied_seq;
    uint32_t applied_at;
    uint32_t timeout_us;        /* min(HELLO's timeout, the build's bound) */
    bool have_delivered;        /* a COMMAND frame delivered (the watchdog's clock) */
    uint32_t delivered_at;
    uint8_t block[256];         /* the bytes since the last delimiter, as the oracle frames them */
    size_t block_len;
} sim_t;

static void check_outputs(sim_t *s)
{
    for (int i = 0; i < 3; i++) {
        float d = s->c.out.duty[i];
        if (!(d >= -1.0f && d <= 1.0f)) finding("duty not finite or outside [-1, 1]", (unsigned long)i, 0);
    }
    if (s->c.out.mode == OF_DRIVE_RUN) {
        if (!s->configured_ref) finding("driving before an accepted HELLO", 0, 0);
        uint32_t since = s->now - s->applied_at;
        if (!s->have_applied || since >= s->timeout_us || since >= CMD_WATCHDOG_TIMEOUT_MS * 1000u
            || !s->have_delivered) {
            finding("driving with no COMMAND within the watchdog timeout", since, s->timeout_us);
        }
    }
}

static void check_state_frame(sim_t *s)
{
    of_frame_t st, back;
    uint8_t wire[OF_MAX_WIRE];
    of_ctrl_state(&s->c, s->now, (int16_t)below(65536), below(2), below(2), &st);
    size_t n = of_frame_encode(&st, wire, sizeof wire);
    of_decoder_t host;
    of_decoder_init(&host, OF_ACCEPT_MCU_TO_HOST);
    bool got = false;
    for (size_t i = 0; i < n; i++) got = of_decoder_push(&host, wire[i], &back) || got;
    if (n == 0 || !got || back.u.state.status != st.u.state.status || back.seq != st.seq) {
        finding("STATE frame does not decode", (unsigned long)n, got);
    }
}

/* The board's time passing: watchdog polls (1 to 5 ms apart: the watchdog must stop the motors at
 * the first poll after its timeout, however far apart; the board polls every 1 ms), control steps at
 * 10 ms or more on the crude motors. */
static void advance(sim_t *s, uint32_t dt_us)
{
    uint32_t end = s->now + dt_us;
    while ((int32_t)(end - s->now) > 0) {
        uint32_t room = (uint32_t)(end - s->now), want = 1000u * (1u + below(5)) - below(1000);
        uint32_t step = room < want ? room : want;
        s->now += step;
        of_ctrl_poll(&s->c, s->now);
        if ((uint32_t)(s->now - s->last_tick) >= 10000u) {
            s->last_tick = s->now;
            for (int i = 0; i < 3; i++) {
                float d = s->c.out.mode == OF_DRIVE_RUN ? s->c.out.duty[i] : 0.0f;
                if (!(d >= -1.0f && d <= 1.0f)) d = 0.0f;   /* reported by check_outputs */
                s->speed[i] += (d * 7260.0f - s->speed[i]) * 0.13f;
                s->raw[i] = (uint16_t)(s->raw[i] + (int)lrintf(s->speed[i] * 0.01f));
            }
            of_ctrl_tick(&s->c, s->now, s->raw);
            if (below(8) == 0) check_state_frame(s);
        }
        check_outputs(s);
    }
}

static void on_frame(sim_t *s, const of_frame_t *f)
{
    /* The decoder accepted a frame: it must be exactly what the block's bytes say. */
    uint8_t raw[256], wire[OF_MAX_WIRE];
    int n = cobs_ref(s->block, s->block_len, raw, sizeof raw);
    if (n < 6) {
        finding("accepted a block that does not COBS-decode to a frame", (unsigned long)s->block_len, 0);
        return;
    }
    uint16_t crc = (uint16_t)(raw[n - 2] | (raw[n - 1] << 8));
    if (crc != crc_ref(raw, (size_t)n - 2u)) finding("accepted a frame with a wrong CRC", crc, crc_ref(raw, (size_t)n - 2u));
    if (raw[0] != OF_PROTOCOL_VERSION || raw[1] != f->type || payload_ref(raw[1]) + 6u != (size_t)n
        || (f->type != OF_HELLO && f->type != OF_COMMAND) || s->block_len > OF_MAX_BLOCK) {
        finding("accepted a frame of the wrong version, type, length or direction", raw[1], (unsigned long)n);
    }
    /* The frame re-encodes to the same header and payload (the COMMAND's reserved byte 7 aside:
     * senders write 0, receivers ignore it). */
    size_t m = of_frame_encode(f, wire, sizeof wire);
    uint8_t again[256];
    int k = m > 0u ? cobs_ref(wire, m - 1u, again, sizeof again) : -1;
    if (f->type == OF_COMMAND && n > 11) raw[11] = 0u;
    if (k != n || memcmp(again, raw, (size_t)n - 2u) != 0) {
        finding("accepted frame does not re-encode to its bytes", (unsigned long)k, (unsigned long)n);
    }
    if (generating) {
        uint32_t h = fnv(s->block, s->block_len);
        bool known = false;
        for (size_t i = 0; i < n_intact && !known; i++) known = intact[i] == h;
        if (!known) {
            collisions++;
            if (getenv("FUZZ_SHOW")) {
                fprintf(stderr, "collision input %llu type %u seq %u block", (unsigned long long)run_index, f->type, f->seq);
                for (size_t i = 0; i < s->block_len; i++) fprintf(stderr, " %02x", s->block[i]);
                fprintf(stderr, "\n");
            }
        }
    }
}

static void deliver(sim_t *s, const of_frame_t *f)
{
    on_frame(s, f);
    uint16_t seq_before = s->c.wd.last_seq;
    bool have_before = s->c.wd.have_seq;
    of_frame_t reply;
    bool replied = of_ctrl_on_frame(&s->c, f, s->now, &reply);
    if (f->type == OF_HELLO) {
        bool ok = hello_valid_ref(&f->u.hello);
        if (!replied || reply.type != OF_HELLO_ACK || reply.u.ack.result != (ok ? 0u : 1u)
            || reply.u.ack.acked_seq != f->seq) {
            finding("HELLO answered against the protocol", ok, replied ? reply.u.ack.result : 99u);
        }
        if (ok) {
            s->configured_ref = true;
            s->have_applied = false;
            uint32_t ms = f->u.hello.command_timeout_ms;
            s->timeout_us = (ms < CMD_WATCHDOG_TIMEOUT_MS ? ms : CMD_WATCHDOG_TIMEOUT_MS) * 1000u;
        }
        if (s->c.configured != s->configured_ref) finding("configured differs from the HELLOs", s->c.configured, 0);
    } else if (f->type == OF_COMMAND) {
        s->have_delivered = true;
        s->delivered_at = s->now;
        bool expect = s->configured_ref && (!s->have_applied || seq_newer_ref(f->seq, s->applied_seq));
        bool applied = (s->c.wd.have_seq && !have_before) || s->c.wd.last_seq != seq_before;
        if (applied != expect) finding("COMMAND applied against the sequence rule", f->seq, s->applied_seq);
        if (expect) {
            s->have_applied = true;
            s->applied_seq = f->seq;
            s->applied_at = s->now;
        }
        if (replied) finding("a COMMAND was answered", f->seq, 0);
    }
    check_outputs(s);
}

static void push_byte(sim_t *s, uint8_t b)
{
    of_frame_t f;
    bool got = of_decoder_push(&s->dec, b, &f);
    if (b != 0u) {
        if (s->block_len < sizeof s->block) s->block[s->block_len] = b;
        s->block_len++;
        if (got) finding("a frame accepted on a non-delimiter byte", b, 0);
        return;
    }
    size_t len = s->block_len;
    if (got) {
        if (len > sizeof s->block) finding("accepted an overlong block", (unsigned long)len, 0);
        else deliver(s, &f);
    }
    s->block_len = 0;
    of_ctrl_set_bad_frames(&s->c, s->dec.frames_bad);
}

static void run_input(const uint8_t *data, size_t len)
{
    static sim_t s;
    memset(&s, 0, sizeof s);
    s.now = 0xFFFF0000u + below(0x20000u);     /* near the u32 microsecond wrap */
    s.last_tick = s.now;
    for (int i = 0; i < 3; i++) s.raw[i] = (uint16_t)below(65536);
    of_ctrl_init(&s.c, 0x51000001u, s.raw, below(2));
    of_decoder_init(&s.dec, OF_ACCEPT_HOST_TO_MCU);
    input_found = false;
    size_t i = 0;
    while (i + 2 <= len) {
        uint8_t gap = data[i], n = data[i + 1];
        i += 2;
        advance(&s, (gap & 0x80u ? 8u * (gap & 0x7Fu) : gap) * 1000u + below(1000));
        for (size_t k = 0; k < n && i < len; k++, i++) push_byte(&s, data[i]);
    }
    /* The link goes quiet: the motors must stop within the bound (checked at every poll). */
    advance(&s, (CMD_WATCHDOG_TIMEOUT_MS + 20u) * 1000u);
    if (s.c.out.mode == OF_DRIVE_RUN) finding("still driving after the link went quiet", 0, 0);
}

/* ---- generation --------------------------------------------------------------------------------- */
static size_t put_chunk(uint8_t *out, size_t at, uint8_t gap, const uint8_t *bytes, size_t n)
{
    while (n > 0 && at + 2u < MAX_INPUT) {
        size_t k = n > 255u ? 255u : n;
        if (at + 2u + k > MAX_INPUT) k = MAX_INPUT - at - 2u;
        out[at] = gap;
        out[at + 1] = (uint8_t)k;
        memcpy(out + at + 2, bytes, k);
        at += 2u + k;
        bytes += k;
        n -= k;
        gap = 0;
    }
    return at;
}

static float rnd_float(void)
{
    switch (below(6)) {
    case 0: { uint32_t v = rnd(); float f; memcpy(&f, &v, 4); return f; }   /* any bit pattern */
    case 1: return -1.0f;
    case 2: return 0.0f;
    case 3: return 3.0e38f;
    default: return (float)below(1000000) * 1e-7f;
    }
}

static void make_frame(of_frame_t *f, uint16_t seq)
{
    memset(f, 0, sizeof *f);
    f->seq = seq;
    if (below(6) == 0) {
        f->type = OF_HELLO;
        of_default_params(&f->u.hello);
        if (below(3) == 0) {
            f->u.hello.kp = rnd_float();
            f->u.hello.ki = below(2) ? rnd_float() : f->u.hello.ki;
            f->u.hello.kd = below(4) == 0 ? rnd_float() : 0.0f;
            f->u.hello.feedforward = below(2) ? rnd_float() : f->u.hello.feedforward;
            f->u.hello.max_speed_counts_s = below(2) ? rnd_float() * 1e5f : (float)below(40000);
            f->u.hello.command_timeout_ms = (uint16_t)(below(2) ? below(1200) : rnd());
            f->u.hello.flags = (uint16_t)rnd();
        }
    } else {
        f->type = OF_COMMAND;
        for (int i = 0; i < 3; i++) f->u.command.target[i] = (int16_t)(below(2) ? rnd() : below(12000) - 6000);
        f->u.command.enable = below(8) != 0;
        f->u.command.brake = below(8) == 0;
        f->u.command.latch = (uint8_t)below(3);
    }
}

/* Re-frame a raw (decoded) frame with a recomputed CRC: a valid CRC over a wrong length or field. */
static size_t reframe(uint8_t *raw, size_t n, uint8_t *wire)
{
    uint16_t c = crc_ref(raw, n);
    raw[n] = (uint8_t)c;
    raw[n + 1] = (uint8_t)(c >> 8);
    size_t m = of_cobs_encode(raw, n + 2u, wire);
    wire[m++] = 0u;
    return m;
}

static size_t mutate(uint8_t *w, size_t n, size_t cap)
{
    switch (below(9)) {
    case 0: w[below((uint32_t)n - 1u)] ^= (uint8_t)(1u << below(8)); break;                 /* one bit */
    case 1: for (int k = 0; k < 1 + (int)below(4); k++) w[below((uint32_t)n)] ^= (uint8_t)(1u << below(8)); break;
    case 2: w[below((uint32_t)n - 1u)] = (uint8_t)rnd(); break;                              /* a byte */
    case 3: { size_t t = 1u + below((uint32_t)n - 1u); w[t - 1] = 0u; n = t; break; }      /* truncated */
    case 4: if (n + 1u < cap) { size_t p = below((uint32_t)n); memmove(w + p + 1, w + p, n - p); w[p] = (uint8_t)(1u + below(255)); n++; } break;
    case 5: if (n > 2u) { size_t p = below((uint32_t)n - 1u); memmove(w + p, w + p + 1, n - p - 1u); n--; } break;
    case 6: w[0] = (uint8_t)(below(2) ? w[0] + 1u + below(3) : (uint8_t)(w[0] - 1u)); break;          /* COBS code */
    case 7: if (n > 3u) { w[n - 2] ^= (uint8_t)(1u + below(255)); } break;                      /* CRC byte */
    default: {  /* valid CRC, wrong length / version / type / field */
        uint8_t raw[128];
        int r = cobs_ref(w, n - 1u, raw, sizeof raw);
        if (r < 6) break;
        size_t body = (size_t)r - 2u;
        switch (below(4)) {
        case 0: body = below(2) ? body - 1u - below((uint32_t)body - 4u) : body + 1u + below(8); break;
        case 1: raw[0] = (uint8_t)rnd(); break;
        case 2: raw[1] = (uint8_t)rnd(); break;
        default: raw[4 + below((uint32_t)body - 4u)] = (uint8_t)rnd(); break;
        }
        if (body + 2u > sizeof raw - 8u || cap < body + body / 254u + 4u) break;
        n = reframe(raw, body, w);
        if (n_intact < 256u) intact[n_intact++] = fnv(w, n - 1u);  /* valid by construction */
        break;
    }
    }
    return n;
}

static size_t generate(uint8_t *out)
{
    size_t at = 0;
    n_intact = 0;
    uint8_t wire[160];
    uint16_t seq = (uint16_t)rnd();
    unsigned strategy = below(8);
    if (strategy == 0) {                                    /* random bytes */
        size_t n = 1u + below(300);
        uint8_t buf[300];
        for (size_t i = 0; i < n; i++) buf[i] = below(6) == 0 ? 0u : (uint8_t)rnd();
        return put_chunk(out, at, (uint8_t)below(20), buf, n);
    }
    /* A valid HELLO first most of the time, so that the controller is driven. */
    if (below(4) != 0) {
        of_frame_t h;
        memset(&h, 0, sizeof h);
        h.type = OF_HELLO;
        h.seq = seq++;
        of_default_params(&h.u.hello);
        h.u.hello.command_timeout_ms = (uint16_t)(10u + below(1000));
        size_t n = of_frame_encode(&h, wire, sizeof wire);
        intact[n_intact++] = fnv(wire, n - 1u);
        at = put_chunk(out, at, 0, wire, n);
    }
    unsigned frames = strategy == 7 ? 20u + below(40) : 1u + below(12);
    for (unsigned k = 0; k < frames && at < MAX_INPUT - 80u; k++) {
        of_frame_t f;
        if (strategy == 7 && below(2)) {                    /* HELLO storm */
            make_frame(&f, seq);
            if (f.type != OF_HELLO) {
                f.type = OF_HELLO;
                of_default_params(&f.u.hello);
                f.u.hello.command_timeout_ms = (uint16_t)below(1100);
            }
        } else {
            make_frame(&f, seq);
        }
        if (strategy == 5) f.seq = (uint16_t)rnd();                         /* sequence jumps */
        else if (strategy == 6) f.seq = (uint16_t)(seq - below(8) + below(8)); /* out of order, replays */
        seq = (uint16_t)(seq + 1u + (below(16) == 0 ? below(40000) : 0u));
        size_t n = of_frame_encode(&f, wire, sizeof wire);
        uint32_t before = fnv(wire, n - 1u);
        if ((strategy >= 2 && strategy <= 4) || below(10) == 0) n = mutate(wire, n, sizeof wire);
        if (fnv(wire, n - 1u) == before && n_intact < 256u) intact[n_intact++] = before;   /* unchanged */
        uint8_t gap = below(16) == 0 ? (uint8_t)(0x80u | below(40)) : (uint8_t)below(30);
        if (below(10) == 0) {                               /* split across two reads */
            size_t half = below((uint32_t)n);
            at = put_chunk(out, at, gap, wire, half);
            at = put_chunk(out, at, (uint8_t)below(3), wire + half, n - half);
        } else {
            at = put_chunk(out, at, gap, wire, n);
        }
        if (below(12) == 0) {                               /* a burst of line noise */
            uint8_t junk[24];
            size_t j = 1u + below(24);
            for (size_t q = 0; q < j; q++) junk[q] = (uint8_t)rnd();
            at = put_chunk(out, at, 0, junk, j);
        }
    }
    return at;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

int main(int argc, char **argv)
{
    crc_init();
    __sanitizer_set_death_callback(on_death);
    unsigned long long n = 0;
    run_seed = 1;
    int files = 0;
    for (int a = 1; a < argc; a++) {
        if (!strcmp(argv[a], "-n") && a + 1 < argc) n = strtoull(argv[++a], NULL, 10);
        else if (!strcmp(argv[a], "-s") && a + 1 < argc) run_seed = strtoull(argv[++a], NULL, 10);
        else if (!strcmp(argv[a], "-o") && a + 1 < argc) out_dir = argv[++a];
        else files++;
    }
    double t0 = now_s();
    unsigned long long inputs = 0;
    if (files > 0) {
        for (int a = 1; a < argc; a++) {
            if (!strcmp(argv[a], "-n") || !strcmp(argv[a], "-s") || !strcmp(argv[a], "-o")) { a++; continue; }
            FILE *f = fopen(argv[a], "rb");
            if (!f) { fprintf(stderr, "cannot open %s\n", argv[a]); return 2; }
            input_len = fread(input, 1, sizeof input, f);
            fclose(f);
            rng_state = 0x9E3779B97F4A7C15ull ^ (uint64_t)input_len;
            run_index = inputs++;
            run_input(input, input_len);
        }
    } else {
        rng_state = 0x9E3779B97F4A7C15ull * (run_seed | 1u);
        generating = true;
        for (inputs = 0; inputs < n; inputs++) {
            run_index = inputs;
            input_len = generate(input);
            run_input(input, input_len);
        }
    }
    double dt = now_s() - t0;
    printf("inputs %llu seconds %.2f per_second %.0f findings %lu collisions %lu\n", inputs, dt,
           dt > 0 ? (double)inputs / dt : 0.0, findings, collisions);
    return findings == 0 ? 0 : 1;
}
