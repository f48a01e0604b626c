/* uartq.h - the UART transmit path: frames one payload at a time and hands the board its
 * bytes one by one.
 *
 * Frame on the wire: SYNC0 SYNC1 LEN payload[LEN] CRC_lo CRC_hi, the CRC-16/CCITT-FALSE
 * over LEN and the payload (docs/telemetry.md). The CRC is computed byte by byte as the
 * board pops the bytes, so its cost is spread over the frame's 6.4 ms of airtime instead of
 * landing in one control tick (SDCC pic14 needs ~100-150 cycles per CRC byte).
 *
 * Producer (the control tick): when !uartq_busy(), write uartq_payload[], then uartq_send().
 * Consumer (the board: main loop or TX interrupt): uartq_count(), uartq_pop().
 * Each side writes only its own counter and 8-bit writes are atomic on the PIC, so no
 * interrupt masking is needed; call each function from one context only (SDCC pic14
 * functions are not reentrant). */
#ifndef UARTQ_H
#define UARTQ_H

#include <stdint.h>

#define UARTQ_SYNC0 0xA5u
#define UARTQ_SYNC1 0x5Au
#define UARTQ_PAYLOAD_BYTES 32u                         /* LEN: offsets 3..34 */
#define UARTQ_FRAME_BYTES (UARTQ_PAYLOAD_BYTES + 5u)   /* sync 2 + LEN 1 + payload + CRC 2 */

/* Written by the producer only while uartq_busy() is 0. */
extern uint8_t uartq_payload[UARTQ_PAYLOAD_BYTES];

void uartq_reset(void);
uint8_t uartq_busy(void);      /* producer: 1 while a frame is still being sent */
void uartq_send(void);         /* producer: frame uartq_payload and start sending it */
uint8_t uartq_count(void);     /* consumer: bytes of the current frame still to send */
uint8_t uartq_pop(void);       /* consumer: the next byte (0, and no effect, when idle) */
uint8_t uartq_ram_bytes(void);

#endif
