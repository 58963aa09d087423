#include "cmd_watchdog.h"

#include "protocol.h"

void of_wd_init(of_cmd_watchdog_t *wd, uint32_t timeout_us)
{
    wd->timeout_us = timeout_us;
    wd->timeouts = 0;
    of_wd_reset(wd);
}

void of_wd_reset(of_cmd_watchdog_t *wd)
{
    wd->state = OF_WD_IDLE;
    wd->have_seq = false;
    wd->last_seq = 0;
    wd->last_command_us = 0;
}

bool of_wd_accept(of_cmd_watchdog_t *wd, uint16_t seq, uint32_t now_us)
{
    if (wd->have_seq && !of_seq_newer(seq, wd->last_seq)) {
        return false;   /* duplicate, replayed or reordered: never extends the deadline */
    }
    wd->have_seq = true;
    wd->last_seq = seq;
    wd->last_command_us = now_us;
    wd->state = OF_WD_ACTIVE;
    return true;
}

of_wd_state_t of_wd_poll(of_cmd_watchdog_t *wd, uint32_t now_us)
{
    if (wd->state == OF_WD_ACTIVE && (uint32_t)(now_us - wd->last_command_us) >= wd->timeout_us) {
        wd->state = OF_WD_TIMEOUT;
        wd->timeouts++;
    }
    return wd->state;
}
