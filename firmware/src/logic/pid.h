/* Wheel-speed PID with feedforward, derivative on measurement and conditional-integration anti-windup. */
#ifndef OF_PID_H
#define OF_PID_H

#include <stdbool.h>

typedef struct {
    float kp, ki, kd, feedforward;  /* see of_hello_t: per count/s, per count, per count/s^2 */
    float out_limit;                /* |output| <= out_limit (duty) */
    float integral;                 /* counts */
    float prev_measured;            /* counts/s */
    bool has_prev;
    float output;
} of_pid_t;

void of_pid_init(of_pid_t *pid, float kp, float ki, float kd, float feedforward, float out_limit);
void of_pid_reset(of_pid_t *pid);
/* One step with the measured time since the previous step dt_s [s]. A dt outside (0, 0.25] s (first
 * call after a pause, clock trouble) updates neither integral nor derivative. Returns the duty. */
float of_pid_step(of_pid_t *pid, float target, float measured, float dt_s);

#endif
