/* params.c - defaults and ranges of the tunable parameters (the one place they are written). */
#include "params.h"
#include "crc16.h"

params_t params_active;

/* Defaults. Step period of the reference gait is 1/1.2 Hz = 833 ms, so a 2 s timeout is a
 * missed step and a half; microswitch bounce is typically 1-3 ms, so 5 ms debounce. */
#define DEF_LATCH_PULSE_MS 60u
#define DEF_STEP_TIMEOUT_MS 2000u
#define DEF_DOUBLE_SUPPORT_MAX_MS 400u
#define DEF_LAUNCH_DELAY_MS 0u
#define DEF_DEBOUNCE_MS 5u
#define DEF_GYRO_AVG_SAMPLES 16u

/* Ranges (inclusive). A pulse must outlast the latch cylinder's fill yet end well before the
 * swing knee extends (~0.5 s); timeouts below one step would fault a walking robot. */
#define MIN_LATCH_PULSE_MS 5u
#define MAX_LATCH_PULSE_MS 400u
#define MIN_STEP_TIMEOUT_MS 300u
#define MAX_STEP_TIMEOUT_MS 10000u
#define MIN_DOUBLE_SUPPORT_MAX_MS 20u
#define MAX_DOUBLE_SUPPORT_MAX_MS 5000u
#define MIN_LAUNCH_DELAY_MS 0u
#define MAX_LAUNCH_DELAY_MS 5000u
#define MIN_DEBOUNCE_MS 1u
#define MAX_DEBOUNCE_MS 50u
#define MIN_GYRO_AVG_SAMPLES 1u
#define MAX_GYRO_AVG_SAMPLES 16u   /* must fit in one 20-tick telemetry period */

void params_defaults(params_t *p)
{
    p->latch_pulse_ms = DEF_LATCH_PULSE_MS;
    p->step_timeout_ms = DEF_STEP_TIMEOUT_MS;
    p->double_support_max_ms = DEF_DOUBLE_SUPPORT_MAX_MS;
    p->launch_delay_ms = DEF_LAUNCH_DELAY_MS;
    p->debounce_ms = DEF_DEBOUNCE_MS;
    p->gyro_avg_samples = DEF_GYRO_AVG_SAMPLES;
}

void params_limits(params_t *lo, params_t *hi)
{
    lo->latch_pulse_ms = MIN_LATCH_PULSE_MS;
    hi->latch_pulse_ms = MAX_LATCH_PULSE_MS;
    lo->step_timeout_ms = MIN_STEP_TIMEOUT_MS;
    hi->step_timeout_ms = MAX_STEP_TIMEOUT_MS;
    lo->double_support_max_ms = MIN_DOUBLE_SUPPORT_MAX_MS;
    hi->double_support_max_ms = MAX_DOUBLE_SUPPORT_MAX_MS;
    lo->launch_delay_ms = MIN_LAUNCH_DELAY_MS;
    hi->launch_delay_ms = MAX_LAUNCH_DELAY_MS;
    lo->debounce_ms = MIN_DEBOUNCE_MS;
    hi->debounce_ms = MAX_DEBOUNCE_MS;
    lo->gyro_avg_samples = MIN_GYRO_AVG_SAMPLES;
    hi->gyro_avg_samples = MAX_GYRO_AVG_SAMPLES;
}

uint8_t params_validate(const params_t *p)
{
    uint8_t n;
    /* MIN_LAUNCH_DELAY_MS is 0, so only its upper bound needs a compare (no always-true
     * comparison warning under -Wextra). */
    if (p->latch_pulse_ms < MIN_LATCH_PULSE_MS || p->latch_pulse_ms > MAX_LATCH_PULSE_MS)
        return 1u;
    if (p->step_timeout_ms < MIN_STEP_TIMEOUT_MS || p->step_timeout_ms > MAX_STEP_TIMEOUT_MS)
        return 2u;
    if (p->double_support_max_ms < MIN_DOUBLE_SUPPORT_MAX_MS ||
        p->double_support_max_ms > MAX_DOUBLE_SUPPORT_MAX_MS)
        return 3u;
    if (p->launch_delay_ms > MAX_LAUNCH_DELAY_MS)
        return 4u;
    if (p->debounce_ms < MIN_DEBOUNCE_MS || p->debounce_ms > MAX_DEBOUNCE_MS)
        return 5u;
    n = p->gyro_avg_samples;
    /* Power of two, so the mean is a shift, never a division on the PIC. */
    if (n < MIN_GYRO_AVG_SAMPLES || n > MAX_GYRO_AVG_SAMPLES || (n & (uint8_t)(n - 1u)) != 0u)
        return 6u;
    return 0u;
}

uint8_t params_apply(const params_t *p)
{
    const uint8_t *src = (const uint8_t *)p;
    uint8_t *dst = (uint8_t *)&params_active;
    uint8_t bad = params_validate(p);
    uint8_t i;
    if (bad == 0u) {
        /* Byte copy rather than struct assignment: older SDCC pic14 ports lack the latter. */
        for (i = 0u; i < PARAMS_SIZE_BYTES; i++)
            dst[i] = src[i];
    }
    return bad;
}

uint16_t params_checksum(const params_t *p)
{
    const uint8_t *b = (const uint8_t *)p;
    uint16_t crc = CRC16_INIT;
    uint8_t i;
    for (i = 0u; i < PARAMS_SIZE_BYTES; i++)
        crc = crc16_update(crc, b[i]);
    return crc;
}

uint8_t params_ram_bytes(void)
{
    return (uint8_t)sizeof params_active;
}
