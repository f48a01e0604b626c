/* params.c - defaults and ranges of the tunable parameters (the one place they are written). */
#include "params.h"
#include "crc16.h"

params_t params_active;

void params_defaults(params_t *p)
{
    p->latch_pulse_ms = DEF_LATCH_PULSE_MS;
    p->step_timeout_ms = DEF_STEP_TIMEOUT_MS;
    p->double_support_max_ms = DEF_DOUBLE_SUPPORT_MAX_MS;
    p->launch_delay_ms = DEF_LAUNCH_DELAY_MS;
    p->debounce_ms = DEF_DEBOUNCE_MS;
    p->gyro_avg_samples = DEF_GYRO_AVG_SAMPLES;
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

void params_copy_to_active(const params_t *p)
{
    const uint8_t *src = (const uint8_t *)p;
    uint8_t *dst = (uint8_t *)&params_active;
    uint8_t i;
    /* Byte copy rather than struct assignment: older SDCC pic14 ports lack the latter. */
    for (i = 0u; i < PARAMS_SIZE_BYTES; i++)
        dst[i] = src[i];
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
