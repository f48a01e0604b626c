/* board.h - the PIC16F877 board: clock, pin map and EEPROM layout (docs/pinout.md draws it).
 *
 *   RB0 OUTER foot switch  RB1 INNER foot switch  RB2 START button   (to ground, weak pull-ups)
 *   RD0..RD7 encoder pins, bit 2i = channel A, bit 2i+1 = channel B of encoder i (fwconfig.h)
 *   RC0 FRONT  RC1 BACK  RC2 LATCH_OUTER  RC3 LATCH_INNER            (high = valve energised)
 *   RA0/AN0 rate gyro      RC6/TX telemetry at 57600 baud 8N1
 */
#ifndef BOARD_H
#define BOARD_H

#include <stdint.h>
#include "fwconfig.h"
#include "params.h"

#define BOARD_FOSC_HZ 20000000ul              /* HS crystal */
#define BOARD_TCY_HZ (BOARD_FOSC_HZ / 4ul)    /* 5 M instruction cycles per second */

/* Fast tick from Timer2: TCY_HZ / FAST_TICK_HZ cycles = prescaler 4 x (PR2 + 1). */
#define BOARD_FAST_TICK_TCY (BOARD_TCY_HZ / FAST_TICK_HZ)
#define BOARD_TMR2_PRESCALE 4ul
#define BOARD_PR2 ((uint8_t)(BOARD_FAST_TICK_TCY / BOARD_TMR2_PRESCALE - 1ul))

/* USART, BRGH = 1: baud = FOSC / (16 (SPBRG + 1)); SPBRG 21 gives 56818 baud, 1.4 % under
 * 57600, inside the 8N1 receiver's tolerance (SPBRG 20 would be 3.3 % over). */
#define BOARD_SPBRG 21u

/* Switches: closed = pin pulled low. */
#define BOARD_SWITCH_MASK 0x07u               /* RB2..RB0 = START, INNER, OUTER = IN_* bits */
#define BOARD_VALVE_MASK 0x0Fu                /* RC3..RC0 = VALVE_* bits */

/* EEPROM: the parameter block (params_t bytes in memory order) at address 0, then
 * params_checksum() of those bytes, low byte first. */
#define BOARD_EE_PARAMS_ADDR 0x00u
#define BOARD_EE_CHECKSUM_ADDR ((uint8_t)(BOARD_EE_PARAMS_ADDR + PARAMS_SIZE_BYTES))
#define BOARD_EE_BLOCK_BYTES ((uint8_t)(PARAMS_SIZE_BYTES + 2u))

/* Reads the block into *buf; returns buf when its checksum matches, else 0 (blank: all
 * 0xFF on a new chip, or corrupt). Range checks are the application's (app_init). */
const params_t *eeprom_load_params(params_t *buf);

#endif
