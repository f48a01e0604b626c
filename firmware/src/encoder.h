/* encoder.h - four quadrature decoders, 4x counting, signed 16-bit counts.
 *
 * Pin byte: bit 2i = channel A, bit 2i+1 = channel B of encoder i. With s = (B<<1)|A the
 * forward sequence is s = 0,1,3,2,0 (A leads B) and counts up. A sample in which both channels
 * of an encoder changed is a missed edge: the count is left alone (direction unknown) and the
 * encoder's error counter rises (saturating at 255). encoder_fast_tick runs in the ISR. */
#ifndef ENCODER_H
#define ENCODER_H

#include <stdint.h>

void encoder_reset(uint8_t pins);       /* counts and errors to 0; pins = current levels */
void encoder_fast_tick(uint8_t pins);   /* once per fast tick */
int16_t encoder_count(uint8_t i);       /* safe to call outside the ISR (torn-read guarded) */
uint8_t encoder_errors(uint8_t i);
uint8_t encoder_ram_bytes(void);

#endif
