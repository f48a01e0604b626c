/* uartq.c - one frame in flight; a new one can be started once the last byte has left. */
#include "uartq.h"
#include "crc16.h"

uint8_t uartq_payload[UARTQ_PAYLOAD_BYTES];

static struct {
    volatile uint8_t queued;   /* frames started: written by the producer only */
    volatile uint8_t sent;     /* frames finished: written by the consumer only */
    uint8_t pos;               /* consumer: index of the next byte in the frame */
    uint8_t crc_hi;            /* consumer: CRC of the bytes popped so far */
    uint8_t crc_lo;
    uint8_t x;                 /* consumer: CRC scratch */
} q;

void uartq_reset(void)
{
    q.queued = 0u;
    q.sent = 0u;
    q.pos = 0u;
    q.crc_hi = 0xFFu;
    q.crc_lo = 0xFFu;
}

uint8_t uartq_busy(void)
{
    return (uint8_t)(q.queued != q.sent);
}

void uartq_send(void)
{
    q.queued++;   /* after the payload writes: the consumer starts reading only now */
}

uint8_t uartq_count(void)
{
    if (q.queued == q.sent)
        return 0u;
    return (uint8_t)(UARTQ_FRAME_BYTES - q.pos);
}

uint8_t uartq_pop(void)
{
    uint8_t pos = q.pos;
    uint8_t b;
    if (q.queued == q.sent)
        return 0u;   /* nothing to send: a stray call must not shift the next frame */
    if (pos == 0u) {
        b = UARTQ_SYNC0;
    } else if (pos == 1u) {
        b = UARTQ_SYNC1;
        q.crc_hi = (uint8_t)(CRC16_INIT >> 8);
        q.crc_lo = (uint8_t)CRC16_INIT;
    } else if (pos < UARTQ_FRAME_BYTES - 2u) {
        b = pos == 2u ? (uint8_t)UARTQ_PAYLOAD_BYTES : uartq_payload[pos - 3u];
        CRC16_STEP(q.crc_hi, q.crc_lo, b, q.x);
    } else if (pos == UARTQ_FRAME_BYTES - 2u) {
        b = q.crc_lo;                /* CRC low byte first */
    } else {
        b = q.crc_hi;
    }
    pos++;
    if (pos == UARTQ_FRAME_BYTES) {
        pos = 0u;
        q.sent++;                    /* the payload buffer is the producer's again */
    }
    q.pos = pos;
    return b;
}

uint8_t uartq_ram_bytes(void)
{
    return (uint8_t)(sizeof q + sizeof uartq_payload);
}
