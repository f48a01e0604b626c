/* valves.h - the valve outputs: the `valves` byte the board writes to its pins, and a
 * switch-on counter per valve for telemetry (the gas each switch-on costs is the plant's).
 *
 * The control tick hands it the controller's valve byte once per tick (valves_set); the
 * board and telemetry read it back. */
#ifndef VALVES_H
#define VALVES_H

#include <stdint.h>

void valves_reset(void);                        /* all off, counters 0 */
void valves_set(uint8_t valves);                /* VALVE_* bits; counts each 0 -> 1 */
uint8_t valves_byte(void);                      /* the VALVE_* bits now energised */
uint8_t valves_switch_ons(uint8_t valve_bit);   /* wrapping count; valve_bit 0..3 */
uint8_t valves_ram_bytes(void);

#endif
