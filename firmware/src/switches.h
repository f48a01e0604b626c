/* switches.h - debouncing of the two foot switches and the START button, at the control tick.
 *
 * A debounced level changes on the control tick at which the raw level has been sampled at
 * the new value on `debounce_ms` consecutive control ticks (that one included). A bounce of
 * fewer ticks is ignored; a real contact is accepted debounce_ms - 1 ticks after its first
 * sample. The module keeps the last raw byte too, for telemetry. */
#ifndef SWITCHES_H
#define SWITCHES_H

#include <stdint.h>

void switches_reset(void);
/* raw: inputs byte (IN_* bits; others ignored). Returns the rising edges of the debounced
 * levels this tick. */
uint8_t switches_tick(uint8_t raw, uint8_t debounce_ms);
uint8_t switches_debounced(void);
/* Telemetry `inputs` byte: debounced IN_* in bits 0-2, raw OUTER/INNER as IN_*_RAW. */
uint8_t switches_inputs_byte(void);
uint8_t switches_ram_bytes(void);

#endif
