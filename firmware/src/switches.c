/* switches.c - per-input stability counters. */
#include "switches.h"
#include "fwconfig.h"

static struct {
    uint8_t level;       /* debounced IN_* bits */
    uint8_t differ[3];   /* consecutive ticks the raw level has differed from `level` */
} sw;

void switches_reset(void)
{
    sw.level = 0u;
    sw.differ[0] = 0u;
    sw.differ[1] = 0u;
    sw.differ[2] = 0u;
}

/* One input, unrolled with a constant index (direct addressing on the PIC). */
#define DEBOUNCE_STEP(i, mask)                          \
    if (((raw ^ sw.level) & (mask)) != 0u) {            \
        sw.differ[i]++;                                 \
        if (sw.differ[i] >= debounce_ms) {              \
            sw.level ^= (mask);                         \
            sw.differ[i] = 0u;                          \
        }                                               \
    } else {                                            \
        sw.differ[i] = 0u;                              \
    }

uint8_t switches_tick(uint8_t raw, uint8_t debounce_ms)
{
    uint8_t before = sw.level;
    DEBOUNCE_STEP(0u, IN_OUTER)
    DEBOUNCE_STEP(1u, IN_INNER)
    DEBOUNCE_STEP(2u, IN_START)
    return (uint8_t)(sw.level & (uint8_t)~before);
}

uint8_t switches_debounced(void)
{
    return sw.level;
}

uint8_t switches_ram_bytes(void)
{
    return (uint8_t)sizeof sw;
}
