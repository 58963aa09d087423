#include "wheel_counter.h"

void of_counter_init(of_wheel_counter_t *c, uint16_t raw)
{
    c->last_raw = raw;
    c->total = 0;
}

int32_t of_counter_update(of_wheel_counter_t *c, uint16_t raw)
{
    int16_t delta = (int16_t)(uint16_t)(raw - c->last_raw);
    c->last_raw = raw;
    c->total += (uint32_t)(int32_t)delta;
    return (int32_t)c->total;
}
