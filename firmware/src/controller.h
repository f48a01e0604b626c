/* controller.h - the gait state machine of SPEC "Control", run once per control tick.
 *
 * Inputs: the debounced switch levels and their rising edges (switches.h), params_active,
 * the hip encoder's count (encoder.h, read only on a foot-switch edge and at the launch).
 * Outputs: the valves byte (VALVE_* bits), a state code, a fault code, the step count.
 * The codes below are telemetry contract (docs/telemetry.md): do not renumber. */
#ifndef CONTROLLER_H
#define CONTROLLER_H

#include <stdint.h>

#define STATE_IDLE 0u          /* power-up: all valves off, waiting for START */
#define STATE_LAUNCH 1u        /* START accepted: valves off for launch_delay_ms */
#define STATE_INNER_STANCE 2u  /* walking, inner leg in stance: FRONT on, expect OUTER strike */
#define STATE_OUTER_STANCE 3u  /* walking, outer leg in stance: BACK on, expect INNER strike */
#define STATE_FAULT 4u         /* safe state (all valves off) until START clears it */
#define STATE_COUNT 5u

#define FAULT_NONE 0u
#define FAULT_NO_HEEL_STRIKE 1u    /* no accepted heel strike for step_timeout_ms: a fall */
#define FAULT_SWITCHES_STUCK 2u    /* both switches closed for double_support_max_ms */
#define FAULT_CHATTER 3u           /* chatter_edges switch edges within min_stance_ms of a strike */
#define FAULT_COUNT 4u

void controller_reset(void);
void controller_tick(uint8_t level, uint8_t rising);
uint8_t controller_valves(void);
uint8_t controller_state(void);
uint8_t controller_fault(void);
uint16_t controller_step_count(void);
uint8_t controller_ram_bytes(void);

#endif
