/* app.h - the firmware's entry points: the scheduler. Both boards do only this:
 *
 *   app_init(stored_params_or_NULL, encoder_pins)       once, before the tick starts
 *   ISR at FAST_TICK_HZ:  app_fast_tick(encoder_pins)   (2 calls deep)
 *   main loop:            while (app_control_due()) {
 *                             app_control_tick(inputs, adc_code);
 *                             write valves_byte() to the valve pins;
 *                         }
 *                         while (UART free && uartq_count()) TXREG = uartq_pop();
 *
 * app.c only schedules: it calls every module and owns nothing but the tick counters; no
 * module calls it (only the boards do). The values a board shows come from the modules that
 * own them: valves_byte() (valves.h), controller_state(), telemetry_flags(), ...
 *
 * app_control_due() counts pending control ticks, so a control tick that overruns its 1 ms
 * (the frame tick does the most work) is caught up, never lost; the overrun is counted and
 * flagged (FLAG_CONTROL_OVERRUN, raised in telemetry's flag byte) for the board to react to (the PIC lets its watchdog reset
 * it). On the host board ticks run back to back and never overrun. */
#ifndef APP_H
#define APP_H

#include <stdint.h>
#include "params.h"

/* stored: the parameter block read from EEPROM (checksum already verified by the board), or
 * NULL if it was blank or corrupt. A NULL or out-of-range block gives the defaults
 * (params_init). */
void app_init(const params_t *stored, uint8_t encoder_pins);
void app_fast_tick(uint8_t encoder_pins);
uint8_t app_control_due(void);
void app_control_tick(uint8_t inputs, uint16_t adc_code);

uint32_t app_tick_ms(void);        /* control ticks since reset */
uint8_t app_ram_bytes(void);       /* this module */

#endif
