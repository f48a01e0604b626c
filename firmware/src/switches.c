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

uint8_t switches_tick(uint8_t raw, uint8_t debounce_ms)
{
    uint8_t before = sw.level;
    uint8_t mask = 0x01u;
    uint8_t i;
    for (i = 0u; i < 3u; i++) {
        if (((raw ^ sw.level) & mask) != 0u) {
            sw.differ[i]++;
            if (sw.differ[i] >= debounce_ms) {
                sw.level ^= mask;
                sw.differ[i] = 0u;
            }
        } else {
            sw.differ[i] = 0u;
        }
        mask = (uint8_t)(mask << 1);
    }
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
