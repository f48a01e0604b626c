/* eeprom.c - the parameter block in the 16F877's data EEPROM (256 bytes, bank 2/3 SFRs).
 * Only reads: the block is written by the programmer together with the .hex
 * (host/pic_eeprom.py makes that EEPROM image), so parameters change without a rebuild. */
#include "board.h"
#include "sfr.h"

static uint8_t eeprom_read(uint8_t addr)
{
    EEADR = addr;
    EECON1 &= (uint8_t)~EECON1_EEPGD;   /* data memory, not program flash */
    EECON1 |= EECON1_RD;                /* the data is in EEDATA on the next cycle */
    return EEDATA;
}

const params_t *eeprom_load_params(params_t *buf)
{
    uint8_t *b = (uint8_t *)buf;
    uint8_t i;
    uint16_t stored;
    for (i = 0u; i < PARAMS_SIZE_BYTES; i++)
        b[i] = eeprom_read((uint8_t)(BOARD_EE_PARAMS_ADDR + i));
    stored = eeprom_read(BOARD_EE_CHECKSUM_ADDR);
    stored |= (uint16_t)((uint16_t)eeprom_read((uint8_t)(BOARD_EE_CHECKSUM_ADDR + 1u)) << 8);
    if (stored != params_checksum(buf))
        return 0;
    return buf;
}
