/* uartq.h - the UART transmit queue: the application pushes whole frames, the board drains
 * it into the UART (PIC: one byte to TXREG whenever TXIF is set; host: at 57600 baud).
 * Single producer (control tick), single consumer (ISR or board loop): each side writes only
 * its own index, and 8-bit index writes are atomic on the PIC, so no interrupt masking. */
#ifndef UARTQ_H
#define UARTQ_H

#include <stdint.h>

#define UARTQ_SIZE 64u   /* power of two dividing 256: free-running 8-bit indices */

void uartq_reset(void);
uint8_t uartq_count(void);        /* bytes waiting */
uint8_t uartq_free(void);         /* bytes that can be pushed */
void uartq_push(uint8_t byte);    /* caller checked uartq_free() */
uint8_t uartq_pop(void);          /* caller checked uartq_count() */
uint8_t uartq_ram_bytes(void);

#endif
