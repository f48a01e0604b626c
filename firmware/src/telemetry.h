/* telemetry.h - the format-1 telemetry frame's payload (layout: docs/telemetry.md).
 * The frame is sampled whole at one control tick into uartq_payload, from the accessors of
 * the modules that own the values (encoder, gyro, switches, valves, controller, params);
 * uartq frames and sends it. If the previous frame is still being sent the new one is
 * dropped, its sequence number skipped and FLAG_UART_OVERFLOW raised (this module's flag). */
#ifndef TELEMETRY_H
#define TELEMETRY_H

#include <stdint.h>

#define TELEMETRY_FORMAT 1u

void telemetry_reset(void);
/* Sample everything now and start its frame; tick_ms: the scheduler's control-tick count,
 * scheduler_flags: its own flags (FLAG_CONTROL_OVERRUN), handed down, never called back for. */
void telemetry_send(uint32_t tick_ms);
/* A condition another module found, kept in the frame's flags from now on (the scheduler's
 * FLAG_CONTROL_OVERRUN): the flag byte is this module's; nobody calls back up for one. */
void telemetry_raise(uint8_t flag);
/* The frame's flags byte as it stands: params_flags() | FLAG_UART_OVERFLOW once any frame
 * was dropped | what was raised. */
uint8_t telemetry_flags(void);
uint8_t telemetry_ram_bytes(void);

#endif
