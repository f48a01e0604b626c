/* telemetry.h - format-1 telemetry frames into the UART queue (layout: docs/telemetry.md).
 * A frame is pushed whole or not at all: if the queue lacks room for TELEMETRY_FRAME_BYTES
 * the frame is dropped, its sequence number skipped and FLAG_UART_OVERFLOW raised. */
#ifndef TELEMETRY_H
#define TELEMETRY_H

#include <stdint.h>

#define TELEMETRY_SYNC0 0xA5u
#define TELEMETRY_SYNC1 0x5Au
#define TELEMETRY_FORMAT 1u
#define TELEMETRY_PAYLOAD_BYTES 32u  /* offsets 3..34 */
#define TELEMETRY_FRAME_BYTES 37u    /* sync 2 + len 1 + payload 32 + crc 2 */

void telemetry_reset(void);
void telemetry_send(void);           /* sample everything now and queue one frame */
uint8_t telemetry_overflowed(void);  /* 1 once any frame was dropped */
uint8_t telemetry_ram_bytes(void);

#endif
