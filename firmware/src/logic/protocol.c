/* The omnifleet serial protocol codec; see protocol.h and docs/protocol.md. */
#include "protocol.h"

#include <string.h>

static const char *const REASON_NAMES[OF_BAD_COUNT] = {
    "none", "cobs", "short", "crc", "version", "type", "length", "field", "overflow",
};

const char *of_bad_reason_name(of_bad_reason_t reason)
{
    return (unsigned)reason < OF_BAD_COUNT ? REASON_NAMES[reason] : "?";
}

uint16_t of_crc16(const uint8_t *data, size_t len)
{
    uint16_t crc = 0xFFFFu;
    for (size_t i = 0; i < len; i++) {
        crc ^= (uint16_t)((uint16_t)data[i] << 8);
        for (int bit = 0; bit < 8; bit++) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

size_t of_cobs_encode(const uint8_t *in, size_t len, uint8_t *out)
{
    size_t code_index = 0, o = 1;
    uint8_t code = 1;
    for (size_t i = 0; i < len; i++) {
        if (in[i] == 0u) {
            out[code_index] = code;
            code_index = o++;
            code = 1;
            continue;
        }
        out[o++] = in[i];
        if (++code == 0xFFu) {
            out[code_index] = code;
            code_index = o++;
            code = 1;
        }
    }
    out[code_index] = code;
    return o;
}

int of_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap)
{
    size_t i = 0, o = 0;
    while (i < len) {
        uint8_t code = in[i];
        if (code == 0u || i + code > len) {
            return -1;
        }
        for (size_t k = i + 1; k < i + code; k++) {
            if (in[k] == 0u || o >= cap) {
                return -1;
            }
            out[o++] = in[k];
        }
        i += code;
        if (code != 0xFFu && i < len) {
            if (o >= cap) {
                return -1;
            }
            out[o++] = 0u;
        }
    }
    return (int)o;
}

/* Little-endian field helpers. */
static void put16(uint8_t *p, uint16_t v) { p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); }
static void put32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v; p[1] = (uint8_t)(v >> 8); p[2] = (uint8_t)(v >> 16); p[3] = (uint8_t)(v >> 24);
}
static void putf(uint8_t *p, float f) { uint32_t v; memcpy(&v, &f, 4); put32(p, v); }
static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }
static uint32_t get32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}
static float getf(const uint8_t *p) { uint32_t v = get32(p); float f; memcpy(&f, &v, 4); return f; }

static size_t payload_size(uint8_t type)
{
    switch (type) {
    case OF_HELLO: return OF_HELLO_PAYLOAD;
    case OF_HELLO_ACK: return OF_HELLO_ACK_PAYLOAD;
    case OF_COMMAND: return OF_COMMAND_PAYLOAD;
    case OF_STATE: return OF_STATE_PAYLOAD;
    default: return 0;
    }
}

size_t of_frame_encode(const of_frame_t *f, uint8_t *out, size_t cap)
{
    uint8_t raw[OF_HEADER_SIZE + OF_STATE_PAYLOAD + OF_CRC_SIZE];
    size_t n = payload_size(f->type);
    if (n == 0u) {
        return 0;
    }
    memset(raw, 0, sizeof raw);
    raw[0] = OF_PROTOCOL_VERSION;
    raw[1] = f->type;
    put16(&raw[2], f->seq);
    uint8_t *p = &raw[OF_HEADER_SIZE];
    switch (f->type) {
    case OF_HELLO:
        putf(p + 0, f->u.hello.kp);
        putf(p + 4, f->u.hello.ki);
        putf(p + 8, f->u.hello.kd);
        putf(p + 12, f->u.hello.feedforward);
        putf(p + 16, f->u.hello.max_speed_counts_s);
        put16(p + 20, f->u.hello.command_timeout_ms);
        put16(p + 22, f->u.hello.flags);
        break;
    case OF_HELLO_ACK:
        put16(p + 0, f->u.ack.acked_seq);
        put16(p + 2, f->u.ack.firmware_version);
        put32(p + 4, f->u.ack.device_id);
        p[8] = f->u.ack.result;
        break;
    case OF_COMMAND:
        for (int i = 0; i < 3; i++) {
            put16(p + 2 * i, (uint16_t)f->u.command.target[i]);
        }
        p[6] = (uint8_t)((f->u.command.enable ? OF_CMD_ENABLE : 0u) | (f->u.command.brake ? OF_CMD_BRAKE : 0u)
                         | ((f->u.command.latch & 0x03u) << 2));
        break;
    default: /* OF_STATE */
        put32(p + 0, f->u.state.mcu_time_us);
        for (int i = 0; i < 3; i++) {
            put32(p + 4 + 4 * i, (uint32_t)f->u.state.counts[i]);
            put16(p + 16 + 2 * i, (uint16_t)f->u.state.duty[i]);
        }
        put16(p + 22, (uint16_t)f->u.state.gyro_z_mrad_s);
        put16(p + 24, f->u.state.last_command_seq);
        put16(p + 26, f->u.state.status);
        put16(p + 28, f->u.state.bad_frames);
        p[30] = f->u.state.latch;
        break;
    }
    size_t raw_len = OF_HEADER_SIZE + n;
    put16(&raw[raw_len], of_crc16(raw, raw_len));
    raw_len += OF_CRC_SIZE;
    if (cap < raw_len + raw_len / 254u + 2u) {
        return 0;
    }
    size_t m = of_cobs_encode(raw, raw_len, out);
    out[m++] = 0u;
    return m;
}

of_bad_reason_t of_frame_parse(const uint8_t *raw, size_t len, of_frame_t *f)
{
    if (len < OF_HEADER_SIZE + OF_CRC_SIZE) {
        return OF_BAD_SHORT;
    }
    size_t body = len - OF_CRC_SIZE;
    if (get16(&raw[body]) != of_crc16(raw, body)) {
        return OF_BAD_CRC;
    }
    if (raw[0] != OF_PROTOCOL_VERSION) {
        return OF_BAD_VERSION;
    }
    size_t n = payload_size(raw[1]);
    if (n == 0u) {
        return OF_BAD_TYPE;
    }
    if (body - OF_HEADER_SIZE != n) {
        return OF_BAD_LENGTH;
    }
    const uint8_t *p = &raw[OF_HEADER_SIZE];
    of_frame_t fr;
    memset(&fr, 0, sizeof fr);
    fr.type = raw[1];
    fr.seq = get16(&raw[2]);
    switch (fr.type) {
    case OF_HELLO:
        fr.u.hello.kp = getf(p + 0);
        fr.u.hello.ki = getf(p + 4);
        fr.u.hello.kd = getf(p + 8);
        fr.u.hello.feedforward = getf(p + 12);
        fr.u.hello.max_speed_counts_s = getf(p + 16);
        fr.u.hello.command_timeout_ms = get16(p + 20);
        fr.u.hello.flags = get16(p + 22);
        break;
    case OF_HELLO_ACK:
        fr.u.ack.acked_seq = get16(p + 0);
        fr.u.ack.firmware_version = get16(p + 2);
        fr.u.ack.device_id = get32(p + 4);
        fr.u.ack.result = p[8];
        if (fr.u.ack.result > 1u) {
            return OF_BAD_FIELD;
        }
        break;
    case OF_COMMAND: {
        uint8_t flags = p[6];
        for (int i = 0; i < 3; i++) {
            fr.u.command.target[i] = (int16_t)get16(p + 2 * i);
        }
        if ((flags & 0xF0u) != 0u || ((flags >> 2) & 0x03u) == 3u) {
            return OF_BAD_FIELD;
        }
        fr.u.command.enable = (flags & OF_CMD_ENABLE) != 0u;
        fr.u.command.brake = (flags & OF_CMD_BRAKE) != 0u;
        fr.u.command.latch = (uint8_t)((flags >> 2) & 0x03u);
        break;
    }
    default: /* OF_STATE */
        fr.u.state.mcu_time_us = get32(p + 0);
        for (int i = 0; i < 3; i++) {
            fr.u.state.counts[i] = (int32_t)get32(p + 4 + 4 * i);
            fr.u.state.duty[i] = (int16_t)get16(p + 16 + 2 * i);
        }
        fr.u.state.gyro_z_mrad_s = (int16_t)get16(p + 22);
        fr.u.state.last_command_seq = get16(p + 24);
        fr.u.state.status = get16(p + 26);
        fr.u.state.bad_frames = get16(p + 28);
        fr.u.state.latch = p[30];
        break;
    }
    *f = fr;
    return OF_BAD_NONE;
}

of_bad_reason_t of_block_decode(const uint8_t *block, size_t len, of_frame_t *out)
{
    uint8_t raw[OF_MAX_BLOCK];
    int n = of_cobs_decode(block, len, raw, sizeof raw);
    if (n < 0) {
        return OF_BAD_COBS;
    }
    return of_frame_parse(raw, (size_t)n, out);
}

void of_decoder_init(of_decoder_t *dec, of_accept_t accept)
{
    memset(dec, 0, sizeof *dec);
    dec->accept = accept;
}

static void count_bad(of_decoder_t *dec, of_bad_reason_t reason)
{
    dec->frames_bad++;
    dec->bad_by_reason[reason]++;
}

bool of_decoder_push(of_decoder_t *dec, uint8_t byte, of_frame_t *out)
{
    if (byte != 0u) {
        if (dec->discarding) {
            return false;
        }
        if (dec->len >= OF_MAX_BLOCK) {
            count_bad(dec, OF_BAD_OVERFLOW);
            dec->len = 0;
            dec->discarding = true;
            return false;
        }
        dec->buf[dec->len++] = byte;
        return false;
    }
    /* delimiter */
    size_t len = dec->len;
    dec->len = 0;
    if (dec->discarding) {
        dec->discarding = false;
        return false;
    }
    if (len == 0u) {
        return false;
    }
    of_frame_t frame;
    of_bad_reason_t reason = of_block_decode(dec->buf, len, &frame);
    if (reason == OF_BAD_NONE) {
        bool to_mcu = frame.type < 0x80u;
        if ((dec->accept == OF_ACCEPT_HOST_TO_MCU && !to_mcu) || (dec->accept == OF_ACCEPT_MCU_TO_HOST && to_mcu)) {
            reason = OF_BAD_TYPE;
        }
    }
    if (reason != OF_BAD_NONE) {
        count_bad(dec, reason);
        return false;
    }
    dec->frames_ok++;
    *out = frame;
    return true;
}
