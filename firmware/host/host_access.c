/* Host-only accessors for the firmware logic (src/logic/), compiled into the host shared library
 * beside the logic's own sources (make host-lib) and never into the STM32 image. The logic's API is
 * called as it is; these functions only spare a foreign caller (the Python simulated MCU, through
 * ctypes) from copying the structures' layouts: sizes to allocate, and the fields it reads. */
#include <stddef.h>
#include <stdint.h>

#include "cmd_watchdog.h"
#include "controller.h"
#include "protocol.h"

size_t ofh_controller_size(void) { return sizeof(of_controller_t); }
size_t ofh_decoder_size(void) { return sizeof(of_decoder_t); }
size_t ofh_frame_size(void) { return sizeof(of_frame_t); }
size_t ofh_max_wire(void) { return OF_MAX_WIRE; }
uint32_t ofh_watchdog_bound_ms(void) { return CMD_WATCHDOG_TIMEOUT_MS; }
uint32_t ofh_firmware_version(void) { return OF_FIRMWARE_VERSION; }

uint8_t ofh_frame_type(const of_frame_t *f) { return f->type; }
uint16_t ofh_frame_seq(const of_frame_t *f) { return f->seq; }
uint8_t ofh_ack_result(const of_frame_t *f) { return f->u.ack.result; }

/* The drive outputs the board applies to its pins: returns the mode, fills duty[3] and *latch_on. */
int ofh_outputs(const of_controller_t *c, float duty[3], int *latch_on)
{
    for (int i = 0; i < 3; i++) {
        duty[i] = c->out.duty[i];
    }
    *latch_on = c->out.latch_actuator_on ? 1 : 0;
    return (int)c->out.mode;
}

int ofh_configured(const of_controller_t *c) { return c->configured ? 1 : 0; }

/* The command watchdog: returns its state; fills what the simulation records about it. */
int ofh_watchdog(const of_controller_t *c, uint32_t *timeouts, uint32_t *timeout_us, uint32_t *last_command_us,
                 int *have_seq, uint16_t *last_seq)
{
    *timeouts = c->wd.timeouts;
    *timeout_us = c->wd.timeout_us;
    *last_command_us = c->wd.last_command_us;
    *have_seq = c->wd.have_seq ? 1 : 0;
    *last_seq = c->wd.last_seq;
    return (int)c->wd.state;
}

uint32_t ofh_decoder_frames_bad(const of_decoder_t *d) { return d->frames_bad; }
uint32_t ofh_decoder_frames_ok(const of_decoder_t *d) { return d->frames_ok; }

/* The last accepted COMMAND: fills targets[3], returns enable | brake << 1 | latch << 2. */
int ofh_command(const of_controller_t *c, int16_t targets[3])
{
    for (int i = 0; i < 3; i++) {
        targets[i] = c->cmd.target[i];
    }
    return (c->cmd.enable ? 1 : 0) | (c->cmd.brake ? 2 : 0) | ((c->cmd.latch & 3) << 2);
}

/* of_ctrl_poll, then what the caller checks after each 1 kHz poll in one call:
 * drive mode | watchdog state << 2 (a change of either is when it reads more). */
int ofh_poll(of_controller_t *c, uint32_t now_us)
{
    of_ctrl_poll(c, now_us);
    return (int)c->out.mode | ((int)c->wd.state << 2);
}

/* The board's 1 kHz SysTick polls between two other events, in one call: of_ctrl_poll at first_us,
 * first_us + 1000, ... while at most n polls, stopping after the first that changes the drive mode
 * or the watchdog state (the caller then reacts). Returns how many polls ran; *bits as ofh_poll's. */
uint32_t ofh_poll_ms(of_controller_t *c, uint32_t first_us, uint32_t n, int *bits)
{
    int before = (int)c->out.mode | ((int)c->wd.state << 2);
    *bits = before;
    for (uint32_t k = 0; k < n; k++) {
        of_ctrl_poll(c, first_us + k * 1000u);
        *bits = (int)c->out.mode | ((int)c->wd.state << 2);
        if (*bits != before) {
            return k + 1u;
        }
    }
    return n;
}
