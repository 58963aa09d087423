/* The motor controller's logic, free of hardware: frames in, drive outputs and state frames out.
 * main.c feeds it the decoded frames, the raw 16-bit encoder counters and the clock, and applies
 * of_outputs_t to the pins. Host tests drive it the same way. */
#ifndef OF_CONTROLLER_H
#define OF_CONTROLLER_H

#include <stdbool.h>
#include <stdint.h>

#include "cmd_watchdog.h"
#include "pid.h"
#include "protocol.h"
#include "wheel_counter.h"

#define OF_FIRMWARE_VERSION 0x0100u    /* 1.0 */
#define OF_MAX_GAIN 1000.0f             /* the largest kp, ki, kd or feedforward a HELLO may set */

typedef enum {
    OF_DRIVE_COAST = 0,     /* PWM off */
    OF_DRIVE_RUN,           /* PWM = duty, direction from its sign */
    OF_DRIVE_BRAKE          /* both bridge inputs high, enable on: motors shorted */
} of_drive_mode_t;

typedef struct {
    of_drive_mode_t mode;
    float duty[3];          /* [-1, 1] */
    bool latch_actuator_on;
} of_outputs_t;

typedef struct {
    of_hello_t params;
    bool configured, param_rejected, reset_by_iwdg;
    uint32_t device_id;
    of_cmd_watchdog_t wd;
    of_pid_t pid[3];
    of_wheel_counter_t counter[3];
    int32_t prev_counts[3];
    uint32_t prev_tick_us;
    bool have_tick;
    float speed_counts_s[3];
    of_command_t cmd;       /* the last accepted command */
    uint16_t tx_seq;
    uint16_t bad_frames;
    of_outputs_t out;
} of_controller_t;

/* Defaults until a HELLO is accepted (motors stay off until then anyway). */
void of_default_params(of_hello_t *p);
/* true if every parameter is in range (see docs/protocol.md, HELLO). */
bool of_params_valid(const of_hello_t *p);

void of_ctrl_init(of_controller_t *c, uint32_t device_id, const uint16_t raw_counts[3], bool reset_by_iwdg);
/* A valid frame from the decoder. Returns true and fills *reply when an answer must be sent. */
bool of_ctrl_on_frame(of_controller_t *c, const of_frame_t *f, uint32_t now_us, of_frame_t *reply);
/* The decoder's running count of bad frames (reported, wrapping at 16 bits). */
void of_ctrl_set_bad_frames(of_controller_t *c, uint32_t total_bad);
/* The command watchdog and drive mode; call at 1 kHz (and it is called by the tick). */
void of_ctrl_poll(of_controller_t *c, uint32_t now_us);
/* The control step (100 Hz): counters, measured speeds, wheel PIDs. */
void of_ctrl_tick(of_controller_t *c, uint32_t now_us, const uint16_t raw_counts[3]);
/* The STATE frame to send now (takes the next sequence number). */
void of_ctrl_state(of_controller_t *c, uint32_t now_us, int16_t gyro_z_mrad_s, bool gyro_ok, bool latch_sensed,
                   of_frame_t *state);

#endif
