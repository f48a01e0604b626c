/* telemetry.h - the format-1 telemetry frame's payload (layout: docs/telemetry.md).
 * The frame is sampled whole at one control tick into uartq_payload; uartq frames and sends
 * it. If the previous frame is still being sent the new one is dropped, its sequence number
 * skipped and FLAG_UART_OVERFLOW raised. */
#ifndef TELEMETRY_H
#define TELEMETRY_H

#include <stdint.h>

#define TELEMETRY_FORMAT 1u

void telemetry_reset(void);
void telemetry_send(void);           /* sample everything now and start its frame */
uint8_t telemetry_overflowed(void);  /* 1 once any frame was dropped */
uint8_t telemetry_ram_bytes(void);

#endif
