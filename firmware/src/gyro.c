/* gyro.c - sum of at most 16 ten-bit samples (<= 16368, fits 16 bits). */
#include "gyro.h"
#include "params.h"

static struct {
    uint16_t sum;
    uint8_t count;
} gy;

void gyro_reset(void)
{
    gy.sum = 0u;
    gy.count = 0u;
}

void gyro_tick(uint16_t adc_code, uint8_t ticks_left)
{
    if (ticks_left <= params_active.gyro_avg_samples && gy.count < 16u) {
        gy.sum += adc_code;
        gy.count++;
    }
}

uint16_t gyro_take_mean_x16(void)
{
    uint16_t m = gy.sum;
    uint8_t k;
    if (gy.count == 0u) {
        m = 0u;
    } else if ((gy.count & (uint8_t)(gy.count - 1u)) == 0u) {
        /* A power-of-two count (always, unless the parameter changed mid-period):
         * mean x 16 = sum x (16 / count), a few shifts, no division on the PIC. */
        for (k = gy.count; k < 16u; k = (uint8_t)(k << 1))
            m = (uint16_t)(m << 1);
    } else {
        m = (uint16_t)(((uint32_t)gy.sum << 4) / gy.count);
    }
    gy.sum = 0u;
    gy.count = 0u;
    return m;
}

uint8_t gyro_ram_bytes(void)
{
    return (uint8_t)sizeof gy;
}
