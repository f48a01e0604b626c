/* valves.c - valve byte and switch-on counters (telemetry bytes 21 and 30-33). */
#include "valves.h"
#include "signals.h"

static struct {
    uint8_t byte;                        /* VALVE_* bits now energised */
    uint8_t switch_ons[VALVE_COUNT];     /* index = bit number, wrapping */
} vlv;

typedef char check_valve_counters_are_four[(VALVE_COUNT == 4u) ? 1 : -1];   /* & 3u below */

void valves_reset(void)
{
    vlv.byte = 0u;
#define CLEAR_(name, bit, meaning) vlv.switch_ons[bit] = 0u;
    SIGNALS_VALVES(CLEAR_)
#undef CLEAR_
}

void valves_set(uint8_t valves)
{
    uint8_t on = (uint8_t)(valves & (uint8_t)~vlv.byte);
    /* Unrolled with constant indices: direct addressing on the PIC. */
#define COUNT_ON_(name, bit, meaning)        \
    if ((on & (name)) != 0u)                 \
        vlv.switch_ons[bit]++;
    SIGNALS_VALVES(COUNT_ON_)
#undef COUNT_ON_
    vlv.byte = valves;
}

uint8_t valves_byte(void)
{
    return vlv.byte;
}

uint8_t valves_switch_ons(uint8_t valve_bit)
{
    return vlv.switch_ons[valve_bit & 3u];
}

uint8_t valves_ram_bytes(void)
{
    return (uint8_t)sizeof vlv;
}
