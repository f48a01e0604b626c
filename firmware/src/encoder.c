/* encoder.c - quadrature decoding at the fast tick.
 *
 * Budget (PIC, 10 kHz tick = 500 instruction cycles): the common tick, no pin changed, is one
 * 8-bit XOR and a branch. Only an encoder whose pins changed touches its 16-bit count. The
 * four decoders are unrolled with constant indices so SDCC uses direct addressing (no FSR
 * indexing, no table call, no pointer). */
#include "encoder.h"
#include "fwconfig.h"

static struct {
    volatile uint16_t count[ENCODER_COUNT]; /* unsigned: wraps without UB; read as int16 */
    volatile uint8_t errors[ENCODER_COUNT];
    uint8_t prev_pins;                      /* pin byte of the previous fast tick */
} enc;

void encoder_reset(uint8_t pins)
{
    uint8_t i;
    for (i = 0u; i < ENCODER_COUNT; i++) {
        enc.count[i] = 0u;
        enc.errors[i] = 0u;
    }
    enc.prev_pins = pins;
}

/* One decoder. A single-channel change is forward exactly when the old A level equals the
 * new B level (s: 0->1, 1->3, 3->2, 2->0); both channels changing is a missed edge. */
#define ENCODER_STEP(i, a_bit, b_bit)                                                   \
    if ((changed & (uint8_t)((a_bit) | (b_bit))) != 0u) {                               \
        if ((changed & (uint8_t)((a_bit) | (b_bit))) == (uint8_t)((a_bit) | (b_bit))) { \
            if (enc.errors[i] != 255u)                                                  \
                enc.errors[i]++;                                                        \
        } else if (((prev & (a_bit)) == 0u) == ((pins & (b_bit)) == 0u)) {              \
            enc.count[i]++;                                                             \
        } else {                                                                        \
            enc.count[i]--;                                                             \
        }                                                                               \
    }

void encoder_fast_tick(uint8_t pins)
{
    uint8_t prev = enc.prev_pins;
    uint8_t changed = (uint8_t)(pins ^ prev);
    if (changed == 0u)
        return; /* nearly every tick: nothing moved */
    ENCODER_STEP(0u, 0x01u, 0x02u)
    ENCODER_STEP(1u, 0x04u, 0x08u)
    ENCODER_STEP(2u, 0x10u, 0x20u)
    ENCODER_STEP(3u, 0x40u, 0x80u)
    enc.prev_pins = pins;
}

int16_t encoder_count(uint8_t i)
{
    /* On the PIC the ISR may update a count between the two byte reads of a 16-bit load.
     * Two equal consecutive reads cannot both be torn (edges are >= 100 us apart). */
    uint16_t a;
    uint16_t b;
    do {
        a = enc.count[i];
        b = enc.count[i];
    } while (a != b);
    return (int16_t)a;
}

uint8_t encoder_errors(uint8_t i)
{
    return enc.errors[i];
}

uint8_t encoder_ram_bytes(void)
{
    return (uint8_t)sizeof enc;
}
