/* Extends a 16-bit hardware encoder counter to a cumulative 32-bit count. Call it more often than the
 * counter can move by 32768 counts (8 wheel revolutions: several seconds at full speed). */
#ifndef OF_WHEEL_COUNTER_H
#define OF_WHEEL_COUNTER_H

#include <stdint.h>

typedef struct {
    uint16_t last_raw;
    uint32_t total;     /* two's complement of the signed cumulative count */
} of_wheel_counter_t;

void of_counter_init(of_wheel_counter_t *c, uint16_t raw);
int32_t of_counter_update(of_wheel_counter_t *c, uint16_t raw);
static inline int32_t of_counter_value(const of_wheel_counter_t *c) { return (int32_t)c->total; }

#endif
