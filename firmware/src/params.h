/* params.h - the firmware's tunable parameters: the struct, its defaults and ranges, all made
 * from the one list in params_list.h. This module also owns what became of the stored block
 * (telemetry flags bit0 FLAG_PARAM_REFUSED and bit1 FLAG_PARAM_DEFAULTS).
 *
 * The PIC stores exactly the PARAMS_SIZE_BYTES bytes of params_t (memory order = little
 * endian, no padding) in EEPROM, followed by params_checksum(). */
#ifndef PARAMS_H
#define PARAMS_H

#include <stddef.h>
#include <stdint.h>
#include "params_list.h"

#define PARAM_FIELD_(name, type, def, lo, hi, unit, pow2) type name;
typedef struct {
    PARAMS_LIST(PARAM_FIELD_)
} params_t;
#undef PARAM_FIELD_

/* PARAM_INDEX_<name>: 0-based field index, struct order; PARAMS_FIELD_COUNT after the last. */
#define PARAM_INDEX_(name, type, def, lo, hi, unit, pow2) PARAM_INDEX_##name,
enum { PARAMS_LIST(PARAM_INDEX_) PARAMS_FIELD_COUNT };
#undef PARAM_INDEX_

/* The EEPROM block's parameter bytes: the sum of the field sizes (an enum constant, so that
 * it can be used inside another expansion of the list). */
#define PARAM_SIZE_(name, type, def, lo, hi, unit, pow2) + sizeof(type)
enum { PARAMS_SIZE_SUM_ = 0 PARAMS_LIST(PARAM_SIZE_) };
#undef PARAM_SIZE_
#define PARAMS_SIZE_BYTES ((uint8_t)PARAMS_SIZE_SUM_)

/* No padding between fields: the EEPROM block is the struct's first PARAMS_SIZE_BYTES bytes
 * (an 8-bit field before a 16-bit one would pad on gcc and shift every later field past
 * the sum of the sizes). Padding after the last field (an odd count of 8-bit fields) is not
 * part of the block. */
#define PARAM_PACKED_(name, type, def, lo, hi, unit, pow2) \
    typedef char params_check_packed_##name[                \
        (offsetof(params_t, name) + sizeof(type) <= PARAMS_SIZE_BYTES) ? 1 : -1];
PARAMS_LIST(PARAM_PACKED_)
#undef PARAM_PACKED_

/* The active parameter set. Written only by params.c; read by everyone. */
extern params_t params_active;

void params_defaults(params_t *p);

/* 0 if every field is in range, else the 1-based index of the first bad field
 * (field order as in the struct). */
uint8_t params_validate(const params_t *p);

/* Copy *p into params_active (the caller validated it). Kept apart from params_validate so
 * that neither nests in the other: on SDCC pic14 every access through a generic pointer is a
 * library call two hardware-stack levels deep. */
void params_copy_to_active(const params_t *p);

/* Reset: stored is the block read from EEPROM (checksum already verified by the board), or
 * NULL if it was blank or corrupt. A NULL block gives the defaults and FLAG_PARAM_DEFAULTS;
 * an out-of-range one the defaults, FLAG_PARAM_REFUSED and FLAG_PARAM_DEFAULTS. */
void params_init(const params_t *stored);

/* Live change: 0 = accepted (clears FLAG_PARAM_DEFAULTS), else the 1-based index of the
 * first bad field, the active parameters unchanged and FLAG_PARAM_REFUSED raised. */
uint8_t params_set(const params_t *p);

/* FLAG_PARAM_REFUSED | FLAG_PARAM_DEFAULTS as they stand (telemetry flags bits 0-1). */
uint8_t params_flags(void);

/* CRC-16/CCITT-FALSE over the PARAMS_SIZE_BYTES bytes of *p in memory order. */
uint16_t params_checksum(const params_t *p);

uint8_t params_ram_bytes(void);

#endif
