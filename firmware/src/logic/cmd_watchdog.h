/* The command watchdog: no valid command for the timeout -> brake and latch a fault until a command
 * with a newer sequence number arrives. Times are the MCU's u32 microsecond clock (wrap-safe). */
#ifndef OF_CMD_WATCHDOG_H
#define OF_CMD_WATCHDOG_H

#include <stdbool.h>
#include <stdint.h>

/* The longest command-watchdog timeout this build allows [ms]. A HELLO may ask for a shorter one
 * (down to 10 ms), never a longer one: the host can tighten the watchdog, not loosen it. */
#ifndef CMD_WATCHDOG_TIMEOUT_MS
#define CMD_WATCHDOG_TIMEOUT_MS 100u
#endif

typedef enum {
    OF_WD_IDLE = 0,     /* no command since (re)configuration: motors off, no fault */
    OF_WD_ACTIVE,       /* commands arriving in time */
    OF_WD_TIMEOUT       /* latched fault: brake */
} of_wd_state_t;

typedef struct {
    of_wd_state_t state;
    uint32_t timeout_us;
    uint32_t last_command_us;
    uint16_t last_seq;
    bool have_seq;
    uint32_t timeouts;  /* how many times the fault latched */
} of_cmd_watchdog_t;

void of_wd_init(of_cmd_watchdog_t *wd, uint32_t timeout_us);
/* Forget the last sequence (after a HELLO) and go IDLE; clears the fault. */
void of_wd_reset(of_cmd_watchdog_t *wd);
/* A valid COMMAND with sequence seq arrived at now_us: true if it is to be applied (it is newer than
 * the last accepted one, or the first). A newer command clears a latched fault. */
bool of_wd_accept(of_cmd_watchdog_t *wd, uint16_t seq, uint32_t now_us);
/* Advance the state machine to now_us; returns the state. Call at 1 kHz. */
of_wd_state_t of_wd_poll(of_cmd_watchdog_t *wd, uint32_t now_us);

#endif
