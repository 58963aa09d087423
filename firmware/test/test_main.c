/* Host unit tests of the firmware logic: codec against the shared vectors, counters, PID, command
 * watchdog, controller. Usage: tests <path to vectors.txt>. Ends with "N passed, M failed". */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cmd_watchdog.h"
#include "controller.h"
#include "pid.h"
#include "protocol.h"
#include "wheel_counter.h"

static int passed, failed;

#define CHECK(cond, ...)                                                   \
    do {                                                                   \
        if (cond) {                                                        \
            passed++;                                                      \
        } else {                                                           \
            failed++;                                                      \
            printf("FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond);         \
            printf(__VA_ARGS__);                                           \
            printf("\n");                                                  \
        }                                                                  \
    } while (0)

static size_t hex_to_bytes(const char *hex, uint8_t *out, size_t cap)
{
    size_t n = strlen(hex);
    while (n > 0 && (hex[n - 1] == '\n' || hex[n - 1] == '\r' || hex[n - 1] == ' ')) {
        n--;
    }
    size_t k = 0;
    for (size_t i = 0; i + 1 < n && k < cap; i += 2) {
        unsigned v;
        sscanf(hex + i, "%2x", &v);
        out[k++] = (uint8_t)v;
    }
    return k;
}

static int type_from_name(const char *s)
{
    if (!strcmp(s, "HELLO")) return OF_HELLO;
    if (!strcmp(s, "HELLO_ACK")) return OF_HELLO_ACK;
    if (!strcmp(s, "COMMAND")) return OF_COMMAND;
    if (!strcmp(s, "STATE")) return OF_STATE;
    return -1;
}

/* Fills a frame from the vector's field tokens (order documented in omnifleet_core/protocol/vectors.py). */
static int frame_from_fields(of_frame_t *f, int type, long seq, char **tok, int ntok)
{
    memset(f, 0, sizeof *f);
    f->type = (uint8_t)type;
    f->seq = (uint16_t)seq;
    switch (type) {
    case OF_HELLO:
        if (ntok != 7) return -1;
        f->u.hello.kp = strtof(tok[0], NULL);
        f->u.hello.ki = strtof(tok[1], NULL);
        f->u.hello.kd = strtof(tok[2], NULL);
        f->u.hello.feedforward = strtof(tok[3], NULL);
        f->u.hello.max_speed_counts_s = strtof(tok[4], NULL);
        f->u.hello.command_timeout_ms = (uint16_t)strtoul(tok[5], NULL, 10);
        f->u.hello.flags = (uint16_t)strtoul(tok[6], NULL, 10);
        return 0;
    case OF_HELLO_ACK:
        if (ntok != 4) return -1;
        f->u.ack.acked_seq = (uint16_t)strtoul(tok[0], NULL, 10);
        f->u.ack.firmware_version = (uint16_t)strtoul(tok[1], NULL, 10);
        f->u.ack.device_id = (uint32_t)strtoul(tok[2], NULL, 10);
        f->u.ack.result = (uint8_t)strtoul(tok[3], NULL, 10);
        return 0;
    case OF_COMMAND:
        if (ntok != 6) return -1;
        for (int i = 0; i < 3; i++) f->u.command.target[i] = (int16_t)strtol(tok[i], NULL, 10);
        f->u.command.enable = strtol(tok[3], NULL, 10) != 0;
        f->u.command.brake = strtol(tok[4], NULL, 10) != 0;
        f->u.command.latch = (uint8_t)strtol(tok[5], NULL, 10);
        return 0;
    case OF_STATE:
        if (ntok != 12) return -1;
        f->u.state.mcu_time_us = (uint32_t)strtoul(tok[0], NULL, 10);
        for (int i = 0; i < 3; i++) {
            f->u.state.counts[i] = (int32_t)strtoll(tok[1 + i], NULL, 10);
            f->u.state.duty[i] = (int16_t)strtol(tok[4 + i], NULL, 10);
        }
        f->u.state.gyro_z_mrad_s = (int16_t)strtol(tok[7], NULL, 10);
        f->u.state.last_command_seq = (uint16_t)strtoul(tok[8], NULL, 10);
        f->u.state.status = (uint16_t)strtoul(tok[9], NULL, 10);
        f->u.state.bad_frames = (uint16_t)strtoul(tok[10], NULL, 10);
        f->u.state.latch = (uint8_t)strtoul(tok[11], NULL, 10);
        return 0;
    default:
        return -1;
    }
}

static bool frames_equal(const of_frame_t *a, const of_frame_t *b)
{
    /* Compare via the encoding: equal fields give equal bytes and vice versa. */
    uint8_t x[OF_MAX_WIRE], y[OF_MAX_WIRE];
    size_t n = of_frame_encode(a, x, sizeof x), m = of_frame_encode(b, y, sizeof y);
    return n > 0 && n == m && memcmp(x, y, n) == 0;
}

static void test_vectors(const char *path)
{
    FILE *fp = fopen(path, "r");
    CHECK(fp != NULL, "cannot open %s", path);
    if (!fp) return;
    char line[4096];
    int frames = 0, bads = 0, streams = 0;
    while (fgets(line, sizeof line, fp)) {
        if (line[0] == '#' || line[0] == '\n') continue;
        char *eq = strstr(line, " = ");
        CHECK(eq != NULL, "vector line without ' = ': %s", line);
        if (!eq) continue;
        *eq = '\0';
        static uint8_t wire[2048];
        size_t wlen = hex_to_bytes(eq + 3, wire, sizeof wire);
        char *tok[32];
        int ntok = 0;
        for (char *t = strtok(line, " "); t && ntok < 32; t = strtok(NULL, " ")) tok[ntok++] = t;
        if (!strcmp(tok[0], "FRAME")) {
            frames++;
            int type = type_from_name(tok[2]);
            of_frame_t f;
            int rc = frame_from_fields(&f, type, strtol(tok[3], NULL, 10), &tok[4], ntok - 4);
            CHECK(rc == 0, "%s: bad field list", tok[1]);
            uint8_t enc[OF_MAX_WIRE];
            size_t n = of_frame_encode(&f, enc, sizeof enc);
            CHECK(n == wlen && memcmp(enc, wire, n) == 0, "%s: C encoding differs from the vector", tok[1]);
            of_decoder_t dec;
            of_decoder_init(&dec, OF_ACCEPT_ANY);
            of_frame_t got;
            int found = 0;
            for (size_t i = 0; i < wlen; i++) {
                if (of_decoder_push(&dec, wire[i], &got)) found++;
            }
            CHECK(found == 1 && frames_equal(&got, &f) && got.type == f.type && got.seq == f.seq,
                  "%s: decoded frame differs", tok[1]);
            if (type == OF_STATE && found == 1) {
                CHECK(got.u.state.counts[1] == f.u.state.counts[1] && got.u.state.gyro_z_mrad_s == f.u.state.gyro_z_mrad_s,
                      "%s: state fields", tok[1]);
            }
        } else if (!strcmp(tok[0], "BAD")) {
            bads++;
            of_decoder_t dec;
            of_decoder_init(&dec, OF_ACCEPT_ANY);
            of_frame_t got;
            int found = 0;
            for (size_t i = 0; i < wlen; i++) {
                if (of_decoder_push(&dec, wire[i], &got)) found++;
            }
            int reason = -1;
            for (int r = 0; r < OF_BAD_COUNT; r++) {
                if (dec.bad_by_reason[r]) reason = r;
            }
            CHECK(found == 0 && dec.frames_bad == 1 && reason >= 0 && !strcmp(of_bad_reason_name(reason), tok[2]),
                  "%s: expected one '%s' rejection, got %u bad (last reason %s)", tok[1], tok[2],
                  (unsigned)dec.frames_bad, reason >= 0 ? of_bad_reason_name(reason) : "-");
        } else if (!strcmp(tok[0], "STREAM")) {
            streams++;
            of_decoder_t dec;
            of_decoder_init(&dec, OF_ACCEPT_ANY);
            of_frame_t got;
            for (size_t i = 0; i < wlen; i++) of_decoder_push(&dec, wire[i], &got);
            long ok = strtol(tok[2], NULL, 10), bad = strtol(tok[3], NULL, 10);
            CHECK((long)dec.frames_ok == ok && (long)dec.frames_bad == bad, "%s: ok %u bad %u, expected %ld %ld",
                  tok[1], (unsigned)dec.frames_ok, (unsigned)dec.frames_bad, ok, bad);
        } else {
            CHECK(0, "unknown vector kind %s", tok[0]);
        }
    }
    fclose(fp);
    CHECK(frames >= 8 && bads >= 8 && streams >= 3, "too few vectors: %d %d %d", frames, bads, streams);
}

static void test_crc_cobs(void)
{
    CHECK(of_crc16((const uint8_t *)"123456789", 9) == 0x29B1u, "crc check value");
    srand(7);
    for (int trial = 0; trial < 2000; trial++) {
        uint8_t in[300], enc[310], dec[300];
        size_t n = (size_t)(rand() % 300);
        for (size_t i = 0; i < n; i++) in[i] = (rand() % 4 == 0) ? 0 : (uint8_t)rand();
        size_t m = of_cobs_encode(in, n, enc);
        bool no_zero = memchr(enc, 0, m) == NULL;
        int k = of_cobs_decode(enc, m, dec, sizeof dec);
        if (!(no_zero && k == (int)n && memcmp(in, dec, n) == 0 && m <= n + n / 254 + 1)) {
            CHECK(0, "cobs round trip failed for length %zu", n);
            return;
        }
    }
    passed++;
}

static void test_single_byte_corruption(void)
{
    of_frame_t f;
    memset(&f, 0, sizeof f);
    f.type = OF_STATE;
    f.seq = 300;
    f.u.state.counts[0] = 123456;
    f.u.state.counts[2] = -5;
    uint8_t wire[OF_MAX_WIRE];
    size_t n = of_frame_encode(&f, wire, sizeof wire);
    int accepted = 0;
    for (size_t pos = 0; pos + 1 < n; pos++) {
        for (int x = 1; x < 256; x++) {
            of_decoder_t dec;
            of_decoder_init(&dec, OF_ACCEPT_ANY);
            of_frame_t got;
            for (size_t i = 0; i < n; i++) {
                uint8_t b = i == pos ? (uint8_t)(wire[i] ^ x) : wire[i];
                if (of_decoder_push(&dec, b, &got)) accepted++;
            }
        }
    }
    CHECK(accepted == 0, "%d corrupted frames accepted", accepted);
}

static void test_wheel_counter(void)
{
    of_wheel_counter_t c;
    uint16_t raw = 65000;
    of_counter_init(&c, raw);
    long long truth = 0;
    srand(3);
    bool ok = true;
    for (int i = 0; i < 100000; i++) {
        int step = (rand() % 2001) - 800;      /* drifts forward, crosses the wrap many times */
        truth += step;
        raw = (uint16_t)(raw + step);
        int32_t v = of_counter_update(&c, raw);
        if ((long long)v != truth) { ok = false; break; }
    }
    CHECK(ok && truth > 65536LL * 100, "16-bit wrap extension lost counts (truth %lld)", truth);
    of_counter_init(&c, 5);
    of_counter_update(&c, 65530);
    CHECK(of_counter_value(&c) == -11, "backward wrap: %d", (int)of_counter_value(&c));
}

/* A first-order motor: speed follows gain * duty * 7260 counts/s with tau = 50 ms. */
static float motor_step(float speed, float duty, float gain, float dt)
{
    float target = gain * duty * 7260.0f;
    return speed + (target - speed) * (1.0f - expf(-dt / 0.05f));
}

static void test_pid(void)
{
    of_hello_t p;
    of_default_params(&p);
    of_pid_t pid;
    of_pid_init(&pid, p.kp, p.ki, p.kd, p.feedforward, 1.0f);
    float speed = 0.0f, dt = 0.01f;
    for (int i = 0; i < 300; i++) {     /* 3 s, with a 20 % weak motor */
        float d = of_pid_step(&pid, 3000.0f, speed, dt);
        speed = motor_step(speed, d, 0.8f, dt);
    }
    CHECK(fabsf(speed - 3000.0f) < 30.0f, "PID did not reach 3000 counts/s: %.1f", speed);

    /* Anti-windup: an unreachable target for 5 s, then a reachable one: out of saturation fast. */
    of_pid_init(&pid, p.kp, p.ki, p.kd, p.feedforward, 1.0f);
    speed = 0.0f;
    for (int i = 0; i < 500; i++) {
        float d = of_pid_step(&pid, 20000.0f, speed, dt);
        speed = motor_step(speed, d, 0.5f, dt);    /* stalls at 3630 counts/s */
    }
    CHECK(pid.output == 1.0f, "saturated output expected, got %.3f", pid.output);
    CHECK(pid.ki * pid.integral <= 1.0f + 1e-6f, "integral term beyond the output range: %.3f", pid.ki * pid.integral);
    int steps_to_unsaturate = -1;
    for (int i = 0; i < 300; i++) {
        float d = of_pid_step(&pid, 1000.0f, speed, dt);
        speed = motor_step(speed, d, 0.5f, dt);
        if (d < 0.99f && steps_to_unsaturate < 0) steps_to_unsaturate = i;
    }
    CHECK(steps_to_unsaturate >= 0 && steps_to_unsaturate < 5, "windup: %d steps to leave saturation", steps_to_unsaturate);
    CHECK(fabsf(speed - 1000.0f) < 20.0f, "after windup test: %.1f", speed);

    /* A bad dt (first step after a pause) neither integrates nor differentiates. */
    float before = pid.integral;
    of_pid_step(&pid, 2000.0f, speed, 0.0f);
    of_pid_step(&pid, 2000.0f, speed, 5.0f);
    CHECK(pid.integral == before, "integral changed on invalid dt");
    /* Proper dt: the same error over twice the dt integrates twice as much. */
    of_pid_t a, b;
    of_pid_init(&a, 0, 1e-4f, 0, 0, 1.0f);
    of_pid_init(&b, 0, 1e-4f, 0, 0, 1.0f);
    of_pid_step(&a, 100.0f, 0.0f, 0.01f);
    of_pid_step(&b, 100.0f, 0.0f, 0.02f);
    CHECK(fabsf(b.integral - 2.0f * a.integral) < 1e-5f, "integral not proportional to dt");
}

static void test_cmd_watchdog(void)
{
    of_cmd_watchdog_t wd;
    of_wd_init(&wd, 100000u);
    CHECK(of_wd_poll(&wd, 0) == OF_WD_IDLE, "starts idle");
    uint32_t t0 = 0xFFFF0000u;      /* start near the u32 wrap of the microsecond clock */
    uint16_t seq = 65530;
    uint32_t last_cmd = 0;
    for (uint32_t ms = 0; ms <= 1000; ms++) {
        uint32_t now = t0 + ms * 1000u;
        if (ms % 20 == 0) {
            CHECK(of_wd_accept(&wd, seq++, now), "fresh command refused at %u ms", (unsigned)ms);
            last_cmd = now;
        }
        if (of_wd_poll(&wd, now) != OF_WD_ACTIVE) {
            CHECK(0, "timed out while commands arrive (%u ms)", (unsigned)ms);
            return;
        }
    }
    /* The link goes quiet: poll at 1 kHz, the fault must latch within the timeout (+1 poll). */
    uint32_t fault_at = 0;
    for (uint32_t ms = 1; ms <= 300; ms++) {
        uint32_t now = last_cmd + ms * 1000u;
        if (of_wd_poll(&wd, now) == OF_WD_TIMEOUT) { fault_at = ms; break; }
    }
    CHECK(fault_at == 100, "fault latched %u ms after the last command, expected 100", (unsigned)fault_at);
    uint32_t now = last_cmd + 500000u;
    CHECK(!of_wd_accept(&wd, (uint16_t)(seq - 1), now), "replayed last sequence accepted");
    CHECK(!of_wd_accept(&wd, (uint16_t)(seq - 40), now), "old sequence accepted");
    CHECK(of_wd_poll(&wd, now) == OF_WD_TIMEOUT, "fault must stay latched");
    CHECK(of_wd_accept(&wd, seq, now) && of_wd_poll(&wd, now) == OF_WD_ACTIVE, "newer sequence must clear");
    CHECK(wd.timeouts == 1, "timeouts %u", (unsigned)wd.timeouts);
}

static void send_bytes(of_controller_t *c, of_decoder_t *dec, const uint8_t *b, size_t n, uint32_t now, of_frame_t *reply,
                       int *replies)
{
    of_frame_t f;
    for (size_t i = 0; i < n; i++) {
        if (of_decoder_push(dec, b[i], &f) && of_ctrl_on_frame(c, &f, now, reply)) (*replies)++;
    }
    of_ctrl_set_bad_frames(c, dec->frames_bad);
}

static void test_controller(void)
{
    of_controller_t c;
    of_decoder_t dec;
    uint16_t raw[3] = {100, 65535, 0};
    of_ctrl_init(&c, 0xABCDu, raw, false);
    of_decoder_init(&dec, OF_ACCEPT_HOST_TO_MCU);
    of_frame_t f, reply, state;
    uint8_t wire[OF_MAX_WIRE];
    int replies = 0;
    uint32_t now = 1000;

    /* A command before any HELLO is ignored: motors stay off. */
    memset(&f, 0, sizeof f);
    f.type = OF_COMMAND;
    f.seq = 1;
    f.u.command.target[0] = 2000;
    f.u.command.enable = true;
    size_t n = of_frame_encode(&f, wire, sizeof wire);
    send_bytes(&c, &dec, wire, n, now, &reply, &replies);
    of_ctrl_tick(&c, now, raw);
    CHECK(c.out.mode == OF_DRIVE_COAST && !c.configured, "command applied before HELLO");

    /* HELLO with bad params: rejected ack, not configured. */
    of_frame_t h;
    memset(&h, 0, sizeof h);
    h.type = OF_HELLO;
    h.seq = 2;
    of_default_params(&h.u.hello);
    h.u.hello.command_timeout_ms = 5000;
    n = of_frame_encode(&h, wire, sizeof wire);
    send_bytes(&c, &dec, wire, n, now, &reply, &replies);
    CHECK(replies == 1 && reply.type == OF_HELLO_ACK && reply.u.ack.result == 1 && !c.configured, "bad HELLO must be rejected");
    h.seq = 3;
    h.u.hello.command_timeout_ms = 100;
    n = of_frame_encode(&h, wire, sizeof wire);
    send_bytes(&c, &dec, wire, n, now, &reply, &replies);
    CHECK(replies == 2 && reply.u.ack.acked_seq == 3 && reply.u.ack.result == 0 && c.configured
          && reply.u.ack.device_id == 0xABCDu, "HELLO ack");

    /* A corrupted command is counted, never applied. */
    f.seq = 10;
    n = of_frame_encode(&f, wire, sizeof wire);
    wire[5] ^= 0x40;
    send_bytes(&c, &dec, wire, n, now, &reply, &replies);
    of_ctrl_tick(&c, now, raw);
    CHECK(c.out.mode == OF_DRIVE_COAST && c.bad_frames == 1, "corrupt command: mode %d bad %u", c.out.mode, c.bad_frames);

    /* Valid commands drive; the wheels (simulated) turn; counts cross the 16-bit wrap. */
    float speed[3] = {0, 0, 0};
    for (int k = 0; k < 100; k++) {     /* 1 s at 100 Hz, a command every 20 ms */
        now += 10000;
        if (k % 2 == 0) {
            f.seq++;
            n = of_frame_encode(&f, wire, sizeof wire);
            send_bytes(&c, &dec, wire, n, now, &reply, &replies);
        }
        of_ctrl_tick(&c, now, raw);
        for (int i = 0; i < 3; i++) {
            speed[i] = motor_step(speed[i], c.out.mode == OF_DRIVE_RUN ? c.out.duty[i] : 0.0f, 0.9f, 0.01f);
            raw[i] = (uint16_t)(raw[i] + (int)lrintf(speed[i] * 0.01f));
        }
    }
    CHECK(c.out.mode == OF_DRIVE_RUN, "not driving");
    CHECK(fabsf(c.speed_counts_s[0] - 2000.0f) < 150.0f, "wheel 1 speed %.0f", c.speed_counts_s[0]);
    of_ctrl_state(&c, now, 12, true, true, &state);
    CHECK(state.u.state.counts[0] > 1000 && (state.u.state.status & OF_ST_ENABLED) && (state.u.state.status & OF_ST_CONFIGURED)
          && state.u.state.last_command_seq == f.seq && state.u.state.bad_frames == 1 && state.u.state.duty[0] > 0
          && state.u.state.latch == OF_LATCH_ST_ENGAGED, "state frame fields (status 0x%x)", state.u.state.status);

    /* Link goes quiet: within 100 ms of the last command the motors brake, the fault is latched. */
    uint32_t last = now;
    for (int ms = 1; ms <= 100; ms++) {
        now = last + (uint32_t)ms * 1000u;
        of_ctrl_poll(&c, now);
        if (ms % 10 == 0) of_ctrl_tick(&c, now, raw);
    }
    of_ctrl_state(&c, now, 0, false, false, &state);
    CHECK(c.out.mode == OF_DRIVE_BRAKE && (state.u.state.status & OF_ST_CMD_TIMEOUT) && state.u.state.duty[0] == 0
          && (state.u.state.status & OF_ST_GYRO_FAULT), "no brake/fault after timeout: status 0x%x", state.u.state.status);
    /* The same (old) command repeated does not clear it; a newer one does. */
    n = of_frame_encode(&f, wire, sizeof wire);
    send_bytes(&c, &dec, wire, n, now, &reply, &replies);
    CHECK(c.out.mode == OF_DRIVE_BRAKE, "replayed command cleared the fault");
    f.seq++;
    f.u.command.latch = OF_LATCH_ENGAGE;
    n = of_frame_encode(&f, wire, sizeof wire);
    send_bytes(&c, &dec, wire, n, now, &reply, &replies);
    CHECK(c.out.mode == OF_DRIVE_RUN && c.out.latch_actuator_on, "newer command must clear the fault and engage the latch");
    /* A STATE frame sent to the MCU (wrong direction) is counted as bad. */
    of_ctrl_state(&c, now, 0, true, false, &state);
    n = of_frame_encode(&state, wire, sizeof wire);
    send_bytes(&c, &dec, wire, n, now, &reply, &replies);
    CHECK(dec.bad_by_reason[OF_BAD_TYPE] == 1, "wrong-direction frame not counted");
}

/* A HELLO may shorten the command watchdog but never lengthen it past the build's bound. */
static void test_watchdog_bound(void)
{
    of_controller_t c;
    uint16_t raw[3] = {0, 0, 0};
    of_ctrl_init(&c, 1u, raw, false);
    of_frame_t h, reply;
    memset(&h, 0, sizeof h);
    h.type = OF_HELLO;
    of_default_params(&h.u.hello);
    CHECK(h.u.hello.command_timeout_ms == CMD_WATCHDOG_TIMEOUT_MS, "default timeout %u", h.u.hello.command_timeout_ms);
    h.u.hello.command_timeout_ms = 1000;
    CHECK(of_ctrl_on_frame(&c, &h, 0, &reply) && reply.u.ack.result == 0, "HELLO of 1000 ms refused");
    CHECK(c.wd.timeout_us == CMD_WATCHDOG_TIMEOUT_MS * 1000u, "1000 ms asked: timeout %u us", (unsigned)c.wd.timeout_us);
    h.u.hello.command_timeout_ms = 50;
    h.seq = 1;
    CHECK(of_ctrl_on_frame(&c, &h, 0, &reply) && c.wd.timeout_us == 50000u, "50 ms asked: timeout %u us",
          (unsigned)c.wd.timeout_us);
}

int main(int argc, char **argv)
{
    const char *vectors = argc > 1 ? argv[1] : "test/vectors.txt";
    test_vectors(vectors);
    test_crc_cobs();
    test_single_byte_corruption();
    test_wheel_counter();
    test_pid();
    test_cmd_watchdog();
    test_controller();
    test_watchdog_bound();
    printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
