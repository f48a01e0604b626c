/* params.h - the firmware's tunable parameters: one struct, defaults and valid ranges in
 * params.c and nowhere else.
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

#define PARAMS_SIZE_BYTES 10u
#define PARAMS_FIELD_COUNT 6u

/* The active parameter set. Written only by params.c (params_apply); read by everyone. */
extern params_t params_active;

void params_defaults(params_t *p);

/* 0 if every field is in range, else the 1-based index of the first bad field
 * (field order as in the struct). */
uint8_t params_validate(const params_t *p);

/* Copy p into params_active if params_validate(p) == 0; returns params_validate(p). */
uint8_t params_apply(const params_t *p);

/* CRC-16/CCITT-FALSE over the PARAMS_SIZE_BYTES bytes of *p in memory order. */
uint16_t params_checksum(const params_t *p);

/* Inclusive limits of each field (gyro_avg_samples additionally a power of two). */
void params_limits(params_t *lo, params_t *hi);

uint8_t params_ram_bytes(void);

#endif
