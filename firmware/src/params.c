/* params.c - defaults, range checks and the fate of the stored block, all expanded from
 * params_list.h. */
#include "params.h"
#include "crc16.h"
#include "signals.h"

params_t params_active;

static struct {
    uint8_t flags;   /* FLAG_PARAM_REFUSED | FLAG_PARAM_DEFAULTS */
} prm;           /* a struct, as every module's state, so the PIC-in-the-loop reads it by name */

void params_defaults(params_t *p)
{
#define PARAM_DEFAULT_(name, type, def, lo, hi, unit, pow2) p->name = (def);
    PARAMS_LIST(PARAM_DEFAULT_)
#undef PARAM_DEFAULT_
}

/* One field. (type)(x - lo) > (type)(hi - lo) is lo <= x <= hi in one unsigned compare, so a
 * range starting at 0 needs no always-true comparison (a -Wextra warning) and the field is
 * read once through the pointer (each read is a library call on SDCC pic14). A power of two
 * makes the gyro mean a shift, never a division, on the PIC. */
#define PARAM_CHECK_(name, type, def, lo, hi, unit, pow2)                          \
    if ((type)(p->name - (lo)) > (type)((hi) - (lo)) PARAM_POW2_##pow2(p->name))   \
        return (uint8_t)(PARAM_INDEX_##name + 1u);
/* Pasted on the list's 0/1, so a field without the rule has no dead test (SDCC warns). */
#define PARAM_POW2_0(x)
#define PARAM_POW2_1(x) || ((x) & (uint16_t)((x) - 1u)) != 0u

uint8_t params_validate(const params_t *p)
{
    PARAMS_LIST(PARAM_CHECK_)
    return 0u;
}
#undef PARAM_CHECK_
#undef PARAM_POW2_0
#undef PARAM_POW2_1

void params_copy_to_active(const params_t *p)
{
    const uint8_t *src = (const uint8_t *)p;
    uint8_t *dst = (uint8_t *)&params_active;
    uint8_t i;
    /* Byte copy rather than struct assignment: older SDCC pic14 ports lack the latter. */
    for (i = 0u; i < PARAMS_SIZE_BYTES; i++)
        dst[i] = src[i];
}

void params_init(const params_t *stored)
{
    prm.flags = 0u;
    params_defaults(&params_active);
    if (stored == 0) {
        prm.flags = FLAG_PARAM_DEFAULTS;
    } else if (params_validate(stored) != 0u) {
        prm.flags = (uint8_t)(FLAG_PARAM_REFUSED | FLAG_PARAM_DEFAULTS);
    } else {
        params_copy_to_active(stored);
    }
}

uint8_t params_set(const params_t *p)
{
    uint8_t bad = params_validate(p);
    if (bad != 0u) {
        prm.flags |= FLAG_PARAM_REFUSED;
    } else {
        params_copy_to_active(p);
        prm.flags &= (uint8_t)~FLAG_PARAM_DEFAULTS;
    }
    return bad;
}

uint8_t params_flags(void)
{
    return prm.flags;
}

uint16_t params_checksum(const params_t *p)
{
    const uint8_t *b = (const uint8_t *)p;
    uint16_t crc = CRC16_INIT;
    uint8_t i;
    for (i = 0u; i < PARAMS_SIZE_BYTES; i++)
        crc = crc16_update(crc, b[i]);
    return crc;
}

uint8_t params_ram_bytes(void)
{
    return (uint8_t)(sizeof params_active + sizeof prm);
}
