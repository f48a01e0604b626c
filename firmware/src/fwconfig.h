/* fwconfig.h - timing and version shared by every firmware module and board.
 *
 * Timing: a fast sampling tick at FAST_TICK_HZ samples the encoder pins; every
 * FAST_TICKS_PER_CONTROL fast ticks one 1 kHz control tick runs (switches, gait, gyro,
 * telemetry). docs/firmware.md derives the rate from the fastest joint. */
#ifndef FWCONFIG_H
#define FWCONFIG_H

#include <stdint.h>
#include "signals.h"   /* IN_*, VALVE_*, FLAG_* bits: the one list */

#define FW_VERSION_MAJOR 1u
#define FW_VERSION_MINOR 1u   /* 1.1: strike checks, CHATTER, three parameters (docs/firmware.md "Strikes") */
#define FW_VERSION_BYTE ((uint8_t)((FW_VERSION_MAJOR << 4) | FW_VERSION_MINOR))

#define FAST_TICK_HZ 10000u          /* encoder sampling; PIC: TMR2 period 500 Tcy at 5 MIPS */
#define CONTROL_TICK_HZ 1000u        /* one control tick = 1 ms; all *_ms params count these */
#define FAST_TICKS_PER_CONTROL 10u   /* FAST_TICK_HZ / CONTROL_TICK_HZ */
#define TELEMETRY_PERIOD_MS 20u      /* one frame every 20 control ticks = 50 Hz */

#define ENCODER_COUNT 4u             /* hip, inner knee, left outer knee, right outer knee */

#endif
