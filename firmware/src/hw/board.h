/* Board support for the blue pill motor controller: clock, pins, timers, UART, I2C gyro, watchdog.
 * Pin map in firmware/README.md. */
#ifndef BOARD_H
#define BOARD_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "controller.h"

void board_peripheral_clocks(void); /* clocks of the GPIO ports and peripherals used */
/* HSE 8 MHz x 9 = 72 MHz; APB1 36 MHz, APB2 72 MHz. false if the crystal does not start. */
bool board_clock_init(void);
void board_systick_init(void);      /* 1 kHz tick */
uint32_t board_time_us(void);       /* microseconds since boot, wraps at 2^32 */
uint32_t board_time_ms(void);
void board_gpio_init(void);
void board_encoders_init(void);
void board_encoders_read(uint16_t raw[3]);
void board_pwm_init(void);
void board_apply_outputs(const of_outputs_t *out);
void board_uart_init(void);         /* USART1 115200 8N1, RX by circular DMA, TX by interrupt */
/* Copies received bytes into buf; returns how many. */
size_t board_uart_read(uint8_t *buf, size_t cap);
/* Queues bytes for sending; returns false (and sends nothing) if they do not fit. */
bool board_uart_write(const uint8_t *data, size_t n);
bool board_gyro_init(void);         /* MPU-6050 on I2C2; false if it does not answer */
bool board_gyro_read_z(int16_t *mrad_s);
bool board_latch_sensed(void);
void board_led(bool on);
bool board_reset_was_iwdg(void);    /* reads and clears the reset flags */
uint32_t board_device_id(void);
void board_iwdg_start(void);        /* about 100 ms */
void board_iwdg_kick(void);

#endif
