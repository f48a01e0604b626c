/* params.h - the firmware's tunable parameters: one struct, its defaults and valid ranges
 * here and nowhere else (params.c applies them; the host library reports them).
 *
 * Layout: 16-bit fields first, then 8-bit ones, so there is no padding on gcc or SDCC and the
 * struct's bytes, read in memory order, are its little-endian serialisation on both (the PIC
 * stores exactly these PARAMS_SIZE_BYTES bytes in EEPROM, followed by params_checksum()). */
#ifndef PARAMS_H
#define PARAMS_H

#include <stdint.h>

typedef struct {
    uint16_t latch_pulse_ms;        /* knee-latch release pulse length, control ticks */
    uint16_t step_timeout_ms;       /* no accepted heel strike for this long -> fall fault */
    uint16_t double_support_max_ms; /* both switches closed this long while walking -> stuck */
    uint16_t launch_delay_ms;       /* START accepted -> first valve action */
    uint8_t debounce_ms;            /* a switch level must be stable this long to count */
    uint8_t gyro_avg_samples;       /* ADC samples averaged per telemetry frame: 1,2,4,8,16 */
} params_t;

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

#define PARAMS_SIZE_BYTES 10u
#define PARAMS_FIELD_COUNT 6u

/* The active parameter set. Written only by params.c (params_defaults, params_copy_to_active
 * on &params_active, as app.c does); read by everyone. */
extern params_t params_active;

void params_defaults(params_t *p);

/* 0 if every field is in range, else the 1-based index of the first bad field
 * (field order as in the struct). */
uint8_t params_validate(const params_t *p);

/* Copy *p into params_active (the caller validated it). Kept apart from params_validate so
 * that neither nests in the other: on SDCC pic14 every access through a generic pointer is a
 * library call two hardware-stack levels deep. */
void params_copy_to_active(const params_t *p);

/* CRC-16/CCITT-FALSE over the PARAMS_SIZE_BYTES bytes of *p in memory order. */
uint16_t params_checksum(const params_t *p);

uint8_t params_ram_bytes(void);

#endif
