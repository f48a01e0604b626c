/* gyro.c - sum of at most 16 ten-bit samples (<= 16368, fits 16 bits).
 *
 * The sample count is latched at the start of each frame period, so a live change of
 * gyro_avg_samples takes effect from the next period and every mean is over a power-of-two
 * count: mean x 16 is a few shifts, never a division (SDCC's 32-bit division routine alone
 * would take 14 bytes of RAM and two stack levels). */
#include "gyro.h"
#include "params.h"

static struct {
    uint16_t sum;
    uint8_t count;
    uint8_t n;      /* gyro_avg_samples of this period */
} gy;

void gyro_reset(void)
{
    gy.sum = 0u;
    gy.count = 0u;
    gy.n = params_active.gyro_avg_samples;
}

void gyro_tick(uint16_t adc_code, uint8_t ticks_left)
{
    if (ticks_left <= gy.n) {
        gy.sum += adc_code;
        gy.count++;
    }
}

uint16_t gyro_take_mean_x16(void)
{
    uint16_t m = gy.sum;
    uint8_t k;
    /* count is gy.n, a power of two <= 16: mean x 16 = sum x (16 / count) */
    if (gy.count == 0u) {
        m = 0u;
    } else {
        for (k = gy.count; k < 16u; k = (uint8_t)(k << 1))
            m = (uint16_t)(m << 1);
    }
    gy.sum = 0u;
    gy.count = 0u;
    gy.n = params_active.gyro_avg_samples;
    return m;
}

uint8_t gyro_ram_bytes(void)
{
    return (uint8_t)sizeof gy;
}
