/* The motor controller's main loop: protocol in, 1 kHz watchdog, 100 Hz wheel PID and state frames. */
#include "board.h"
#include "controller.h"
#include "protocol.h"

#define CONTROL_PERIOD_US 10000u    /* 100 Hz: PID and STATE frames */
#define GYRO_RETRY_MS 1000u

static of_controller_t ctrl;
static of_decoder_t dec;

static void send_frame(const of_frame_t *f)
{
    uint8_t wire[OF_MAX_WIRE];
    size_t n = of_frame_encode(f, wire, sizeof wire);
    if (n > 0u) {
        (void)board_uart_write(wire, n);    /* a full queue drops this frame; the next carries the sums */
    }
}

/* No crystal: the timings would be wrong, so never drive. Motors off, LED flickers; no IWDG. */
static void clock_failure(void)
{
    of_outputs_t off = {OF_DRIVE_COAST, {0.0f, 0.0f, 0.0f}, false};
    board_apply_outputs(&off);
    for (uint32_t i = 0;; i++) {
        board_led((i >> 15) & 1u);
    }
}

int main(void)
{
    /* Pins to a safe state first (direction inputs low, PWM off), still on the 8 MHz HSI. */
    board_peripheral_clocks();
    board_gpio_init();
    if (!board_clock_init()) {
        clock_failure();
    }
    board_systick_init();
    board_pwm_init();
    board_encoders_init();
    board_uart_init();
    bool reset_by_iwdg = board_reset_was_iwdg();
    uint16_t raw[3];
    board_encoders_read(raw);
    of_ctrl_init(&ctrl, board_device_id(), raw, reset_by_iwdg);
    of_decoder_init(&dec, OF_ACCEPT_HOST_TO_MCU);
    board_apply_outputs(&ctrl.out);
    bool gyro_ok = board_gyro_init();
    int16_t gyro = 0;
    board_iwdg_start();

    uint32_t last_ms = board_time_ms();
    uint32_t last_tick_us = board_time_us();
    uint32_t last_gyro_try_ms = last_ms;
    for (;;) {
        uint8_t buf[64];
        size_t n = board_uart_read(buf, sizeof buf);
        for (size_t i = 0; i < n; i++) {
            of_frame_t frame, reply;
            if (of_decoder_push(&dec, buf[i], &frame)) {
                if (of_ctrl_on_frame(&ctrl, &frame, board_time_us(), &reply)) {
                    send_frame(&reply);
                }
                board_apply_outputs(&ctrl.out);
            }
        }
        of_ctrl_set_bad_frames(&ctrl, dec.frames_bad);

        uint32_t ms = board_time_ms();
        if (ms != last_ms) {
            last_ms = ms;
            uint32_t now = board_time_us();
            of_ctrl_poll(&ctrl, now);           /* the command watchdog at 1 kHz */
            if ((uint32_t)(now - last_tick_us) >= CONTROL_PERIOD_US) {
                last_tick_us = now;
                board_encoders_read(raw);
                of_ctrl_tick(&ctrl, now, raw);
                if (gyro_ok) {
                    gyro_ok = board_gyro_read_z(&gyro);
                } else if ((uint32_t)(ms - last_gyro_try_ms) >= GYRO_RETRY_MS) {
                    last_gyro_try_ms = ms;
                    gyro_ok = board_gyro_init();
                }
                of_frame_t state;
                of_ctrl_state(&ctrl, now, gyro, gyro_ok, board_latch_sensed(), &state);
                send_frame(&state);
            }
            board_apply_outputs(&ctrl.out);
            /* LED: slow blink when fine, fast blink on a latched command-watchdog fault. */
            uint32_t period = ctrl.wd.state == OF_WD_TIMEOUT ? 100u : 500u;
            board_led((ms / period) % 2u == 0u);
            board_iwdg_kick();      /* only while the 1 kHz tick runs */
        }
    }
}
