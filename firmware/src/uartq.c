/* uartq.c - 64-byte ring; one frame is 37 bytes and drains in 6.4 ms of a 20 ms period. */
#include "uartq.h"

static struct {
    uint8_t buf[UARTQ_SIZE];
    volatile uint8_t head;   /* written by the producer only */
    volatile uint8_t tail;   /* written by the consumer only */
} q;

void uartq_reset(void)
{
    q.head = 0u;
    q.tail = 0u;
}

uint8_t uartq_count(void)
{
    return (uint8_t)(q.head - q.tail);
}

uint8_t uartq_free(void)
{
    return (uint8_t)(UARTQ_SIZE - (uint8_t)(q.head - q.tail));
}

void uartq_push(uint8_t byte)
{
    q.buf[q.head & (UARTQ_SIZE - 1u)] = byte;
    q.head++;   /* after the store: the consumer never sees an unwritten byte */
}

uint8_t uartq_pop(void)
{
    uint8_t b = q.buf[q.tail & (UARTQ_SIZE - 1u)];
    q.tail++;
    return b;
}

uint8_t uartq_ram_bytes(void)
{
    return (uint8_t)sizeof q;
}
