/* switches.c - per-input stability counters. */
#include "switches.h"
#include "signals.h"

static struct {
    uint8_t level;       /* debounced IN_* bits */
    uint8_t differ[INPUT_COUNT];   /* per IN_* bit number: consecutive ticks the raw level
                                    * has differed from `level` */
    uint8_t raw;         /* IN_* bits of the last tick, undebounced */
} sw;

/* The raw copies in the telemetry byte are the IN_* bits shifted. */
typedef char check_raw_bits[(IN_OUTER_RAW == (IN_OUTER << IN_RAW_SHIFT) &&
                             IN_INNER_RAW == (IN_INNER << IN_RAW_SHIFT)) ? 1 : -1];

void switches_reset(void)
{
    sw.level = 0u;
#define CLEAR_(name, bit, meaning) sw.differ[bit] = 0u;
    SIGNALS_INPUTS(CLEAR_)
#undef CLEAR_
    sw.raw = 0u;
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
    raw = (uint8_t)(raw & IN_MASK);
    sw.raw = raw;
#define DEBOUNCE_(name, bit, meaning) DEBOUNCE_STEP(bit, name)
    SIGNALS_INPUTS(DEBOUNCE_)
#undef DEBOUNCE_
    return (uint8_t)(sw.level & (uint8_t)~before);
}

uint8_t switches_debounced(void)
{
    return sw.level;
}

uint8_t switches_inputs_byte(void)
{
    return (uint8_t)(sw.level | (uint8_t)((sw.raw & (IN_OUTER | IN_INNER)) << IN_RAW_SHIFT));
}

uint8_t switches_ram_bytes(void)
{
    return (uint8_t)sizeof sw;
}
