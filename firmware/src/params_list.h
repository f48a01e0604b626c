/* params_list.h - THE list of the firmware's tunable parameters: the one place each is written.
 *
 *   X(name, type, default, min, max, unit, power_of_two)
 *
 * Everything else comes from this list: the params_t struct and its defaults and range
 * checks (params.h, params.c), the host library's table (ml_param_count, ml_param_info), the
 * Python FirmwareParams (binding/firmware.py reads that table at load), the EEPROM block
 * layout (host/pic_eeprom.py parses this file) and the PIC's EEPROM size. To add a parameter,
 * add its line here and its line in docs/firmware.md "Parameters"; nothing else.
 *
 * Order is struct order is EEPROM order: 16-bit fields first, then 8-bit ones, so there is no
 * padding on gcc or SDCC (params.h checks it) and the struct's bytes in memory order are its
 * little-endian serialisation on both. Ranges are inclusive; power_of_two 1 also refuses a
 * value that is not a power of two (write it as 0 or 1: params.c pastes it). Types: uint16_t or uint8_t. All times are 1 ms control
 * ticks. Keep each entry on one line (host/pic_eeprom.py reads them line by line).
 *
 * Why these numbers: the reference gait's step period is 1/1.2 Hz = 833 ms, so a 2 s timeout
 * is a missed step and a half and anything under 300 ms would fault a walking robot; a latch
 * pulse must outlast the cylinder's fill yet end well before the swing knee extends (~0.5 s);
 * microswitch bounce is typically 1-3 ms, so 5 ms debounce; at most 16 gyro samples fit one
 * 20-tick telemetry period, and a power of two makes the mean a shift on the PIC. A walking
 * stance lasts 700-980 ms (docs/firmware.md "Strikes"), so no real step is shorter than 300 ms;
 * the hip swings 0.4-1.2 rad (131-372 counts) between two heel strikes, a scuff of a falling
 * robot a few counts, so 80 counts (0.25 rad) tells them apart; a chattering switch gives
 * edges every few ms, a rocking foot one or two per stance, so 4 too-soon edges are chatter. */
#ifndef PARAMS_LIST_H
#define PARAMS_LIST_H

#define PARAMS_LIST(X)                                                                      \
    X(latch_pulse_ms,        uint16_t, 60u,   5u,   400u,   "ms",      0) /* knee-latch release pulse */   \
    X(step_timeout_ms,       uint16_t, 2000u, 300u, 10000u, "ms",      0) /* no heel strike: a fall */     \
    X(double_support_max_ms, uint16_t, 400u,  20u,  5000u,  "ms",      0) /* both closed: stuck switch */  \
    X(launch_delay_ms,       uint16_t, 0u,    0u,   5000u,  "ms",      0) /* START -> first valve action */ \
    X(min_stance_ms,         uint16_t, 300u,  50u,  2000u,  "ms",      0) /* shorter stance: no step */    \
    X(strike_hip_counts,     uint16_t, 80u,   0u,   1000u,  "counts",  0) /* hip swing a step needs */     \
    X(debounce_ms,           uint8_t,  5u,    1u,   50u,    "ms",      0) /* switch level stable this long */ \
    X(gyro_avg_samples,      uint8_t,  16u,   1u,   16u,    "samples", 1) /* ADC samples per frame */     \
    X(chatter_edges,         uint8_t,  4u,    2u,   50u,    "edges",   0) /* too-soon edges: chatter */

#endif
