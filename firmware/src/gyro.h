/* gyro.h - rate-gyro ADC averaging: one mean per telemetry frame over the last
 * params_active.gyro_avg_samples control ticks of the frame period (the value in force at
 * the period's start). */
#ifndef GYRO_H
#define GYRO_H

#include <stdint.h>

void gyro_reset(void);
/* adc_code: 10-bit ADC code; ticks_left: control ticks until the next frame, this one
 * included (TELEMETRY_PERIOD_MS..1). Samples the last gyro_avg_samples ticks. */
void gyro_tick(uint16_t adc_code, uint8_t ticks_left);
/* Mean ADC code x 16 of the samples since the last call; restarts the average. */
uint16_t gyro_take_mean_x16(void);
uint8_t gyro_ram_bytes(void);

#endif
