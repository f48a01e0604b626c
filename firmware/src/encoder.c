/* encoder.c - quadrature decoding at the fast tick.
 *
 * Budget (PIC, 10 kHz tick = 500 instruction cycles): the common tick, no pin changed, is one
 * 8-bit XOR and a branch. Only an encoder whose pins changed touches its 16-bit count. The
 * four decoders are unrolled with constant indices so SDCC uses direct addressing (no FSR
 * indexing, no table call, no pointer). */
#include "encoder.h"
#include "fwconfig.h"

static struct {
    /* The count of encoder i is hi[i]:lo[i], two's complement. Kept as bytes so the ISR
     * steps them with 8-bit increments (SDCC's 16-bit ++ on a volatile is ~2x longer). */
    volatile uint8_t lo[ENCODER_COUNT];
    volatile uint8_t hi[ENCODER_COUNT];
    volatile uint8_t errors[ENCODER_COUNT];
    uint8_t prev_pins;                      /* pin byte of the previous fast tick */
} enc;

void encoder_reset(uint8_t pins)
{
    uint8_t i;
    for (i = 0u; i < ENCODER_COUNT; i++) {
        enc.lo[i] = 0u;
        enc.hi[i] = 0u;
        enc.errors[i] = 0u;
    }
    enc.prev_pins = pins;
}

/* One decoder. `both` is the encoder's two pin bits, `a_bit` its A bit. A single-channel
 * change is forward exactly when the old A level equals the new B level (s: 0->1, 1->3,
 * 3->2, 2->0), i.e. when its bit of `back` is clear; both channels changing is a missed
 * edge. All 8-bit but the one 16-bit step. */
#define ENCODER_STEP(i, both, a_bit)                \
    c = (uint8_t)(changed & (both));                \
    if (c != 0u) {                                  \
        if (c == (both)) {                          \
            if (enc.errors[i] != 255u)              \
                enc.errors[i]++;                    \
        } else if ((back & (a_bit)) != 0u) {        \
            if (enc.lo[i] == 0u)                    \
                enc.hi[i]--;                        \
            enc.lo[i]--;                            \
        } else {                                    \
            enc.lo[i]++;                            \
            if (enc.lo[i] == 0u)                    \
                enc.hi[i]++;                        \
        }                                           \
    }

void encoder_fast_tick(uint8_t pins)
{
    uint8_t prev = enc.prev_pins;
    uint8_t changed = (uint8_t)(pins ^ prev);
    uint8_t back;
    uint8_t c;
    if (changed == 0u)
        return; /* nearly every tick: nothing moved */
    /* bit 2i: old A of encoder i differs from its new B, i.e. a step backwards */
    back = (uint8_t)(prev ^ (uint8_t)(pins >> 1));
    ENCODER_STEP(0u, 0x03u, 0x01u)
    ENCODER_STEP(1u, 0x0Cu, 0x04u)
    ENCODER_STEP(2u, 0x30u, 0x10u)
    ENCODER_STEP(3u, 0xC0u, 0x40u)
    enc.prev_pins = pins;
}

/* On the PIC the ISR may update a count between the two byte reads of a 16-bit load. The ISR
 * changes the high byte with every carry or borrow of the low one, so a read whose high byte
 * is the same before and after the low byte's read is not torn: the low byte is of that
 * high byte (edges are >= 100 us apart, so the high byte cannot change and change back in
 * between). Reading the high byte again, not the whole count twice, keeps the common case
 * three byte loads. One case per encoder: a constant index is direct addressing; a variable
 * one costs SDCC ~300 cycles. */
#define READ_COUNT(i)                   \
    do {                                \
        h = enc.hi[i];                  \
        BETWEEN_READS(i, 0u);           \
        l = enc.lo[i];                  \
        BETWEEN_READS(i, 1u);           \
    } while (h != enc.hi[i])

/* Where the board's fast-tick interrupt can land inside a read. Nothing in the firmware; the
 * differential harness's build (tools/pic/harness/harness.c) defines ENCODER_TEAR_HOOK to
 * run a fast tick there, so tests/test_pic_differential.py compares the retry SDCC built. */
#ifdef ENCODER_TEAR_HOOK
void ENCODER_TEAR_HOOK(uint8_t i, uint8_t after_low);
#define BETWEEN_READS(i, after_low) ENCODER_TEAR_HOOK((i), (after_low))
#else
#define BETWEEN_READS(i, after_low) ((void)0)
#endif

int16_t encoder_count(uint8_t i)
{
    uint8_t h;
    uint8_t l;
    switch (i) {
    case 0u:
        READ_COUNT(0u);
        break;
    case 1u:
        READ_COUNT(1u);
        break;
    case 2u:
        READ_COUNT(2u);
        break;
    default:
        READ_COUNT(3u);
        break;
    }
    return (int16_t)(((uint16_t)h << 8) | l);
}

uint8_t encoder_errors(uint8_t i)
{
    return enc.errors[i];
}

uint8_t encoder_ram_bytes(void)
{
    return (uint8_t)sizeof enc;
}
