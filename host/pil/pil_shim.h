/* pil_shim.h - the C API of the processor-in-the-loop shim (build/pil/libmaxloop_pil.so).
 *
 * One PIC16F877 in gpsim per process, loaded once from a .cod and reset to reuse:
 *   pil_load(cod)                       0, or -1 with pil_error() saying why
 *   pil_reset(encoder_pins, tick_tcy, ticks_per_control, lead_tcy)
 *                                       power-on reset, then run to lead_tcy cycles before
 *                                       the first control tick: period 1 starts there
 *   pil_eeprom_write(data, n, start)    data EEPROM bytes (read by the firmware at reset)
 *   pil_step_pins(pins, n, inputs, adc) -> status
 *                                       one control period (tick_tcy * ticks_per_control
 *                                       cycles): inputs byte (bit0 OUTER, bit1 INNER, bit2
 *                                       START; 1 = closed), gyro ADC code, n encoder pin
 *                                       bytes, each held for an n-th of the period;
 *                                       status = valve pins | state << 8 | fault << 16 |
 *                                       flags << 24 (RAM bytes at the addresses given by
 *                                       pil_set_status_addresses, 0 = not read)
 *   pil_read_ram(addr)                  one file register (any bank)
 *   pil_read_uart(dst, cap)             bytes decoded from RC6/TX since the last call
 *   pil_profile(...), pil_profile_hist  cycle histograms of the ISR and the control tick
 *   pil_set_overrun_address, pil_overruns
 *                                       control ticks that overran, counted across resets
 */
#ifndef PIL_SHIM_H
#define PIL_SHIM_H

#include <stdint.h>

#define PIL_API_VERSION 2u
#define PIL_MAX_PINS 64u   /* fast ticks per control period, at most */
#define PIL_HIST_BINS 8192u   /* cycle histograms: one bin per cycle, the last one catches more */
#define PIL_HIST_ISR 0u
#define PIL_HIST_TICK 1u
#define PIL_HIST_BUSY 2u
#define PIL_HIST_RESPONSE 3u   /* release (the period's first interrupt) to the PORTC write */

#ifdef __cplusplus
extern "C" {
#endif

uint32_t pil_api_version(void);
const char *pil_gpsim_version(void);   /* the gpsim version the shim was built against */
const char *pil_error(void);
const char *pil_messages(void);        /* gpsim's messages since the last call (watchdog resets...) */
int pil_load(const char *cod_path);
void pil_set_status_addresses(uint32_t state_addr, uint32_t fault_addr, uint32_t flags_addr);
void pil_reset(uint32_t encoder_pins, uint32_t tick_tcy, uint32_t ticks_per_control,
               uint32_t lead_tcy);
int pil_reset_ok(void);                /* the first interrupt came: the tick phase is known */
uint64_t pil_period_start(void);       /* cycle at which the next control period starts */
uint64_t pil_cycles(void);
void pil_eeprom_write(const uint8_t *data, uint32_t n, uint32_t start);
uint32_t pil_read_ram(uint32_t addr);
void pil_write_ram(uint32_t addr, uint32_t value);   /* one file register (the harness's inputs) */
void pil_run(uint32_t cycles);         /* run on (the differential harness: no periods, no pins) */
uint32_t pil_program_word(uint32_t addr);   /* the loaded program memory (14-bit words) */
uint32_t pil_status(void);
/* Overruns: the RAM address of the firmware's count (app.overruns), read after every period;
 * pil_overruns() is their number since the last pil_reset, watchdog resets included. */
void pil_set_overrun_address(uint32_t addr);
uint32_t pil_overruns(void);
uint32_t pil_step_pins(const uint8_t *pins, uint32_t n, uint32_t inputs, uint32_t adc_code);
uint32_t pil_read_uart(uint8_t *dst, uint32_t cap);
uint32_t pil_uart_framing_errors(void);
uint32_t pil_uart_dropped(void);        /* decoded bytes lost: not read for 64 KiB */
/* Timing under the real load (from the call on): program addresses of the ISR's vector and
 * RETFIE, of the control tick's ADC GO and its PORTC write. Histograms of cycles per
 * interrupt, per control tick, busy per control period, per control tick's response (from
 * the interrupt that made it due to its PORTC write); stats = count, worst, mean. */
int pil_profile(uint32_t isr_vector, uint32_t isr_retfie, uint32_t tick_go, uint32_t tick_portc);
void pil_profile_clear(void);
uint32_t pil_profile_hist(uint32_t which, uint32_t *bins, uint32_t n, uint32_t *stats);
/* The coupling's cost (make bench): pil_clock(1) starts counting, pil_clock_read gives calls
 * of pil_step_pins, nanoseconds inside it, nanoseconds of those inside gpsim's run, by the
 * wall clock; pil_clock(2) counts the same by the calling thread's CPU clock (a shared
 * machine's load counts in the first, not in the second); pil_clock(0) stops. */
void pil_clock(int on);
void pil_clock_read(uint64_t *out);

#ifdef __cplusplus
}
#endif

#endif
