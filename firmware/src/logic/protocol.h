/* The omnifleet serial protocol (docs/protocol.md): CRC-16/CCITT-FALSE, COBS, frames, stream decoder.
 * Plain C99, no allocation; builds for the STM32 and for the host tests. */
#ifndef OF_PROTOCOL_H
#define OF_PROTOCOL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define OF_PROTOCOL_VERSION 1u
#define OF_HEADER_SIZE 4u
#define OF_CRC_SIZE 2u
#define OF_MAX_BLOCK 64u     /* longest block kept before it counts as an overflow */
#define OF_MAX_WIRE (OF_MAX_BLOCK + 2u)
#define OF_DUTY_SCALE 10000
#define OF_HELLO_PAYLOAD 24u
#define OF_HELLO_ACK_PAYLOAD 10u
#define OF_COMMAND_PAYLOAD 8u
#define OF_STATE_PAYLOAD 32u

typedef enum {
    OF_HELLO = 0x01,
    OF_COMMAND = 0x02,
    OF_HELLO_ACK = 0x81,
    OF_STATE = 0x82
} of_frame_type_t;

typedef enum {
    OF_BAD_NONE = 0,
    OF_BAD_COBS,
    OF_BAD_SHORT,
    OF_BAD_CRC,
    OF_BAD_VERSION,
    OF_BAD_TYPE,
    OF_BAD_LENGTH,
    OF_BAD_FIELD,
    OF_BAD_OVERFLOW,
    OF_BAD_COUNT
} of_bad_reason_t;

/* Command flags byte. */
#define OF_CMD_ENABLE 0x01u
#define OF_CMD_BRAKE 0x02u
#define OF_LATCH_HOLD 0u
#define OF_LATCH_ENGAGE 1u
#define OF_LATCH_RELEASE 2u

/* State status bits. */
#define OF_ST_ENABLED 0x0001u
#define OF_ST_CONFIGURED 0x0002u
#define OF_ST_CMD_TIMEOUT 0x0004u
#define OF_ST_BRAKING 0x0008u
#define OF_ST_GYRO_FAULT 0x0010u
#define OF_ST_RESET_IWDG 0x0020u
#define OF_ST_PARAM_REJECTED 0x0040u

/* State latch bits. */
#define OF_LATCH_ST_ENGAGED 0x01u
#define OF_LATCH_ST_ACTUATOR_ON 0x02u

typedef struct {
    float kp, ki, kd, feedforward, max_speed_counts_s;
    uint16_t command_timeout_ms, flags;
} of_hello_t;

typedef struct {
    uint16_t acked_seq, firmware_version;
    uint32_t device_id;
    uint8_t result;
} of_hello_ack_t;

typedef struct {
    int16_t target[3];      /* counts/s */
    bool enable, brake;
    uint8_t latch;          /* OF_LATCH_HOLD / ENGAGE / RELEASE */
} of_command_t;

typedef struct {
    uint32_t mcu_time_us;
    int32_t counts[3];
    int16_t duty[3];        /* 1/OF_DUTY_SCALE */
    int16_t gyro_z_mrad_s;
    uint16_t last_command_seq, status, bad_frames;
    uint8_t latch;
} of_state_t;

typedef struct {
    uint8_t type;           /* of_frame_type_t */
    uint16_t seq;
    union {
        of_hello_t hello;
        of_hello_ack_t ack;
        of_command_t command;
        of_state_t state;
    } u;
} of_frame_t;

/* Which frame types a decoder accepts; others count as OF_BAD_TYPE. */
typedef enum { OF_ACCEPT_ANY = 0, OF_ACCEPT_HOST_TO_MCU, OF_ACCEPT_MCU_TO_HOST } of_accept_t;

typedef struct {
    uint8_t buf[OF_MAX_BLOCK];
    size_t len;
    bool discarding;
    of_accept_t accept;
    uint32_t frames_ok, frames_bad;
    uint32_t bad_by_reason[OF_BAD_COUNT];
} of_decoder_t;

const char *of_bad_reason_name(of_bad_reason_t reason);
uint16_t of_crc16(const uint8_t *data, size_t len);
/* Encodes len bytes into out (capacity >= len + len / 254 + 1); returns the encoded length. */
size_t of_cobs_encode(const uint8_t *in, size_t len, uint8_t *out);
/* Decodes a block (no delimiter); returns the decoded length, or -1 if malformed or too long. */
int of_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t cap);
/* The wire bytes (COBS + 0x00) of a frame; returns their count, 0 if cap is too small or type unknown. */
size_t of_frame_encode(const of_frame_t *frame, uint8_t *out, size_t cap);
/* Parses a raw (COBS-decoded) frame. */
of_bad_reason_t of_frame_parse(const uint8_t *raw, size_t len, of_frame_t *out);
/* Parses one COBS block (the bytes before a delimiter). */
of_bad_reason_t of_block_decode(const uint8_t *block, size_t len, of_frame_t *out);

void of_decoder_init(of_decoder_t *dec, of_accept_t accept);
/* Feeds one byte; returns true and fills *out when it completes a valid, accepted frame. */
bool of_decoder_push(of_decoder_t *dec, uint8_t byte, of_frame_t *out);

/* u16 serial-number arithmetic: true if a comes after b. */
static inline bool of_seq_newer(uint16_t a, uint16_t b)
{
    uint16_t d = (uint16_t)(a - b);
    return d != 0u && d < 0x8000u;
}

#endif
