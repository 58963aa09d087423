#include "controller.h"

#include <math.h>
#include <string.h>

void of_default_params(of_hello_t *p)
{
    /* 110 rpm no-load x 3960 counts/rev = 7260 counts/s. */
    p->feedforward = 1.0f / 7260.0f;
    p->kp = 2.0e-4f;
    p->ki = 2.0e-3f;
    p->kd = 0.0f;
    p->max_speed_counts_s = 6171.0f;
    p->command_timeout_ms = CMD_WATCHDOG_TIMEOUT_MS;
    p->flags = 0;
}

/* A gain in [0, OF_MAX_GAIN]: larger ones overflow the PID's float terms (inf - inf = NaN duty). */
static bool gain_ok(float v)
{
    return isfinite(v) && v >= 0.0f && v <= OF_MAX_GAIN;
}

bool of_params_valid(const of_hello_t *p)
{
    return gain_ok(p->kp) && gain_ok(p->ki) && gain_ok(p->kd) && gain_ok(p->feedforward)
           && isfinite(p->max_speed_counts_s) && p->max_speed_counts_s > 0.0f && p->max_speed_counts_s <= 32767.0f
           && p->command_timeout_ms >= 10u && p->command_timeout_ms <= 1000u;
}

static void apply_params(of_controller_t *c)
{
    for (int i = 0; i < 3; i++) {
        of_pid_init(&c->pid[i], c->params.kp, c->params.ki, c->params.kd, c->params.feedforward, 1.0f);
    }
    uint32_t timeout_ms = c->params.command_timeout_ms;
    if (timeout_ms > CMD_WATCHDOG_TIMEOUT_MS) {
        timeout_ms = CMD_WATCHDOG_TIMEOUT_MS;   /* the build's bound wins over the host's wish */
    }
    of_wd_init(&c->wd, timeout_ms * 1000u);
}

void of_ctrl_init(of_controller_t *c, uint32_t device_id, const uint16_t raw_counts[3], bool reset_by_iwdg)
{
    memset(c, 0, sizeof *c);
    c->device_id = device_id;
    c->reset_by_iwdg = reset_by_iwdg;
    of_default_params(&c->params);
    apply_params(c);
    for (int i = 0; i < 3; i++) {
        of_counter_init(&c->counter[i], raw_counts[i]);
    }
    c->out.mode = OF_DRIVE_COAST;
}

bool of_ctrl_on_frame(of_controller_t *c, const of_frame_t *f, uint32_t now_us, of_frame_t *reply)
{
    if (f->type == OF_HELLO) {
        bool ok = of_params_valid(&f->u.hello);
        if (ok) {
            c->params = f->u.hello;
            c->configured = true;
            c->param_rejected = false;
            apply_params(c);        /* also resets the watchdog: forget the old host's sequence */
            memset(&c->cmd, 0, sizeof c->cmd);
            c->out.mode = OF_DRIVE_COAST;
        } else {
            c->param_rejected = true;
        }
        memset(reply, 0, sizeof *reply);
        reply->type = OF_HELLO_ACK;
        reply->seq = c->tx_seq++;
        reply->u.ack.acked_seq = f->seq;
        reply->u.ack.firmware_version = OF_FIRMWARE_VERSION;
        reply->u.ack.device_id = c->device_id;
        reply->u.ack.result = ok ? 0u : 1u;
        return true;
    }
    if (f->type == OF_COMMAND && c->configured && of_wd_accept(&c->wd, f->seq, now_us)) {
        c->cmd = f->u.command;
        if (c->cmd.latch == OF_LATCH_ENGAGE) {
            c->out.latch_actuator_on = true;
        } else if (c->cmd.latch == OF_LATCH_RELEASE) {
            c->out.latch_actuator_on = false;
        }
        of_ctrl_poll(c, now_us);
    }
    return false;
}

void of_ctrl_set_bad_frames(of_controller_t *c, uint32_t total_bad)
{
    c->bad_frames = (uint16_t)total_bad;
}

static void stop_pids(of_controller_t *c)
{
    for (int i = 0; i < 3; i++) {
        of_pid_reset(&c->pid[i]);
        c->out.duty[i] = 0.0f;
    }
}

void of_ctrl_poll(of_controller_t *c, uint32_t now_us)
{
    of_wd_state_t st = of_wd_poll(&c->wd, now_us);
    of_drive_mode_t mode;
    if (!c->configured || st == OF_WD_IDLE) {
        mode = OF_DRIVE_COAST;
    } else if (st == OF_WD_TIMEOUT || c->cmd.brake) {
        mode = OF_DRIVE_BRAKE;
    } else if (!c->cmd.enable) {
        mode = OF_DRIVE_COAST;
    } else {
        mode = OF_DRIVE_RUN;
    }
    if (mode != OF_DRIVE_RUN) {
        stop_pids(c);
    }
    c->out.mode = mode;
}

static float clamp_target(float t, float lim)
{
    return t > lim ? lim : (t < -lim ? -lim : t);
}

void of_ctrl_tick(of_controller_t *c, uint32_t now_us, const uint16_t raw_counts[3])
{
    int32_t counts[3];
    for (int i = 0; i < 3; i++) {
        counts[i] = of_counter_update(&c->counter[i], raw_counts[i]);
    }
    float dt_s = c->have_tick ? (float)(uint32_t)(now_us - c->prev_tick_us) * 1e-6f : 0.0f;
    if (dt_s > 0.0f) {
        for (int i = 0; i < 3; i++) {
            c->speed_counts_s[i] = (float)(int32_t)((uint32_t)counts[i] - (uint32_t)c->prev_counts[i]) / dt_s;
        }
    }
    memcpy(c->prev_counts, counts, sizeof counts);
    c->prev_tick_us = now_us;
    c->have_tick = true;
    of_ctrl_poll(c, now_us);
    if (c->out.mode == OF_DRIVE_RUN) {
        for (int i = 0; i < 3; i++) {
            float target = clamp_target((float)c->cmd.target[i], c->params.max_speed_counts_s);
            c->out.duty[i] = of_pid_step(&c->pid[i], target, c->speed_counts_s[i], dt_s);
        }
    }
}

void of_ctrl_state(of_controller_t *c, uint32_t now_us, int16_t gyro_z_mrad_s, bool gyro_ok, bool latch_sensed,
                   of_frame_t *f)
{
    memset(f, 0, sizeof *f);
    f->type = OF_STATE;
    f->seq = c->tx_seq++;
    of_state_t *s = &f->u.state;
    s->mcu_time_us = now_us;
    for (int i = 0; i < 3; i++) {
        s->counts[i] = of_counter_value(&c->counter[i]);
        float d = c->out.mode == OF_DRIVE_RUN ? c->out.duty[i] : 0.0f;
        s->duty[i] = (int16_t)lrintf(d * (float)OF_DUTY_SCALE);
    }
    s->gyro_z_mrad_s = gyro_ok ? gyro_z_mrad_s : 0;
    s->last_command_seq = c->wd.last_seq;
    uint16_t st = 0;
    st |= c->out.mode == OF_DRIVE_RUN ? OF_ST_ENABLED : 0u;
    st |= c->configured ? OF_ST_CONFIGURED : 0u;
    st |= c->wd.state == OF_WD_TIMEOUT ? OF_ST_CMD_TIMEOUT : 0u;
    st |= c->out.mode == OF_DRIVE_BRAKE ? OF_ST_BRAKING : 0u;
    st |= gyro_ok ? 0u : OF_ST_GYRO_FAULT;
    st |= c->reset_by_iwdg ? OF_ST_RESET_IWDG : 0u;
    st |= c->param_rejected ? OF_ST_PARAM_REJECTED : 0u;
    s->status = st;
    s->bad_frames = c->bad_frames;
    s->latch = (uint8_t)((latch_sensed ? OF_LATCH_ST_ENGAGED : 0u) | (c->out.latch_actuator_on ? OF_LATCH_ST_ACTUATOR_ON : 0u));
}
