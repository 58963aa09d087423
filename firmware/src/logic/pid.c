#include "pid.h"

void of_pid_init(of_pid_t *pid, float kp, float ki, float kd, float feedforward, float out_limit)
{
    pid->kp = kp;
    pid->ki = ki;
    pid->kd = kd;
    pid->feedforward = feedforward;
    pid->out_limit = out_limit;
    of_pid_reset(pid);
}

void of_pid_reset(of_pid_t *pid)
{
    pid->integral = 0.0f;
    pid->prev_measured = 0.0f;
    pid->has_prev = false;
    pid->output = 0.0f;
}

static float clampf(float v, float lim)
{
    return v > lim ? lim : (v < -lim ? -lim : v);
}

float of_pid_step(of_pid_t *pid, float target, float measured, float dt_s)
{
    float error = target - measured;
    bool dt_ok = dt_s > 0.0f && dt_s <= 0.25f;
    float derivative = 0.0f;
    if (dt_ok && pid->has_prev) {
        derivative = -(measured - pid->prev_measured) / dt_s;
    }
    float base = pid->feedforward * target + pid->kp * error + pid->kd * derivative;
    if (dt_ok && pid->ki != 0.0f) {
        float candidate = pid->integral + error * dt_s;
        float u = base + pid->ki * candidate;
        /* Integrate only while that does not push an already saturated output further out. */
        bool saturating = (u > pid->out_limit && error > 0.0f) || (u < -pid->out_limit && error < 0.0f);
        if (!saturating) {
            pid->integral = candidate;
        }
        /* Never let the integral term alone exceed the output range. */
        float i_lim = pid->out_limit / (pid->ki > 0.0f ? pid->ki : -pid->ki);
        pid->integral = clampf(pid->integral, i_lim);
    }
    pid->prev_measured = measured;
    pid->has_prev = true;
    pid->output = clampf(base + pid->ki * pid->integral, pid->out_limit);
    return pid->output;
}
