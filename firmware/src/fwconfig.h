/* fwconfig.h - timing, signal bits and version shared by every firmware module and board.
 *
 * Timing: a fast sampling tick at FAST_TICK_HZ samples the encoder pins; every
 * FAST_TICKS_PER_CONTROL fast ticks one 1 kHz control tick runs (switches, gait, gyro,
 * telemetry). docs/firmware.md derives the rate from the fastest joint. */
#ifndef FWCONFIG_H
#define FWCONFIG_H

#include <stdint.h>

#define FW_VERSION_MAJOR 1u
#define FW_VERSION_MINOR 0u
#define FW_VERSION_BYTE ((uint8_t)((FW_VERSION_MAJOR << 4) | FW_VERSION_MINOR))

#define FAST_TICK_HZ 10000u          /* encoder sampling; PIC: TMR2 period 500 Tcy at 5 MIPS */
#define CONTROL_TICK_HZ 1000u        /* one control tick = 1 ms; all *_ms params count these */
#define FAST_TICKS_PER_CONTROL 10u   /* FAST_TICK_HZ / CONTROL_TICK_HZ */
#define TELEMETRY_PERIOD_MS 20u      /* one frame every 20 control ticks = 50 Hz */

/* `inputs` byte handed to app_control_tick (1 = closed / pressed). */
#define IN_OUTER 0x01u
#define IN_INNER 0x02u
#define IN_START 0x04u
#define IN_MASK 0x07u

/* `valves` byte (1 = energised). FRONT and BACK are never set together. */
#define VALVE_FRONT 0x01u
#define VALVE_BACK 0x02u
#define VALVE_LATCH_OUTER 0x04u
#define VALVE_LATCH_INNER 0x08u

#define ENCODER_COUNT 4u             /* hip, inner knee, left outer knee, right outer knee */

#endif
