/* app.h - the firmware's entry points. Both boards do only this:
 *
 *   app_init(stored_params_or_NULL, encoder_pins)       once, before the tick starts
 *   ISR at FAST_TICK_HZ:  app_fast_tick(encoder_pins)   (2 calls deep)
 *   main loop:            while (app_control_due()) {
 *                             app_control_tick(inputs, adc_code);
 *                             write app_valves() to the valve pins;
 *                         }
 *                         while (UART free && uartq_count()) TXREG = uartq_pop();
 *
 * app_control_due() counts pending control ticks, so a control tick that overruns its 1 ms
 * (the frame tick does the most work) is caught up, never lost; the overrun is counted and
 * flagged (FLAG_CONTROL_OVERRUN) for the board to react to (the PIC lets its watchdog reset
 * it). On the host board ticks run back to back and never overrun. */
#ifndef APP_H
#define APP_H

#include <stdint.h>
#include "params.h"

/* Telemetry `flags` byte. */
#define FLAG_PARAM_REFUSED 0x01u      /* a parameter block was refused (out of range) */
#define FLAG_PARAM_DEFAULTS 0x02u     /* stored block blank/corrupt/refused: defaults in use */
#define FLAG_UART_OVERFLOW 0x04u      /* a frame was dropped for lack of queue room */
#define FLAG_CONTROL_OVERRUN 0x08u    /* a control tick ended after the next one was due */

/* stored: the parameter block read from EEPROM (checksum already verified by the board), or
 * NULL if it was blank or corrupt. A NULL or out-of-range block gives the defaults. */
void app_init(const params_t *stored, uint8_t encoder_pins);
void app_fast_tick(uint8_t encoder_pins);
uint8_t app_control_due(void);
void app_control_tick(uint8_t inputs, uint16_t adc_code);
/* Live parameter change: 0 = accepted, else 1-based index of the first bad field and the
 * active parameters are kept unchanged. */
uint8_t app_set_params(const params_t *p);

uint32_t app_tick_ms(void);
uint8_t app_valves(void);
uint8_t app_inputs_byte(void);   /* debounced bits 0-2, raw OUTER/INNER bits 4-5 */
uint8_t app_flags(void);
uint8_t app_valve_switch_ons(uint8_t valve_index);
uint8_t app_ram_bytes(void);       /* this module */

#endif
