/* maxloop_host.h - C API of the host board (build/host/libmaxloop.so), driven by
 * binding/firmware.py through ctypes. Every function is prefixed ml_.
 *
 * The host board is plain memory: the caller sets the inputs (switch/button byte, encoder pin
 * byte, ADC code), runs fast ticks, and reads outputs. A fast tick does exactly what the PIC's
 * timer ISR does (app_fast_tick), and every FAST_TICKS_PER_CONTROL-th one is followed by the
 * control tick the PIC's main loop runs. The UART is modelled at 57600 baud 8N1: a queued
 * byte reaches the host's receive buffer 10 bit times after it started, and ml_read_uart
 * returns only bytes that have fully arrived.
 *
 * The library holds one firmware instance (the firmware's state is static, as on the chip). */
#ifndef MAXLOOP_HOST_H
#define MAXLOOP_HOST_H

#include <stdint.h>
#include "params.h"

#define ML_API_VERSION 2u
#define ML_UART_BAUD 57600u
#define ML_HOST_RX_BYTES 65536u   /* host receive buffer; oldest bytes dropped when full */

/* Everything a caller may want after a run. Field order is ABI: the Python mirror checks
 * sizes and offsets against ml_struct_size / ml_field_offset at load. */
typedef struct {
    uint32_t tick_ms;              /* control ticks since reset */
    uint32_t fast_ticks;           /* fast ticks since reset (wraps at 2^32) */
    uint32_t uart_rx_dropped;      /* host receive-buffer overruns (caller did not read) */
    int16_t encoder_counts[4];
    uint16_t step_count;
    uint16_t ram_bytes;            /* sizeof of all firmware/src state */
    uint8_t encoder_errors[4];
    uint8_t valve_switch_ons[4];
    uint8_t valves;                /* VALVE_* bits */
    uint8_t state;                 /* STATE_* */
    uint8_t fault;                 /* FAULT_* */
    uint8_t flags;                 /* FLAG_* */
    uint8_t inputs;                /* as in telemetry: debounced bits 0-2, raw OUTER/INNER 4-5 */
    uint8_t uart_queued;           /* bytes waiting in the firmware's transmit queue */
    uint8_t reserved[2];
} ml_outputs_t;

/* One entry of the parameter list (firmware/src/params_list.h), as ml_param_info gives it. */
typedef struct {
    const char *name;              /* the params_t field */
    const char *unit;              /* "ms", "samples" */
    uint32_t default_value;
    uint32_t min_value;            /* inclusive range */
    uint32_t max_value;
    uint16_t offset_bytes;         /* in params_t = in the EEPROM block */
    uint8_t size_bytes;            /* 1 or 2: uint8_t or uint16_t, little-endian */
    uint8_t power_of_two;          /* 1: the value must also be a power of two */
} ml_param_info_t;

/* Struct ids for ml_struct_size / ml_field_offset. */
#define ML_STRUCT_OUTPUTS 0u
#define ML_STRUCT_PARAMS 1u
#define ML_STRUCT_PARAM_INFO 2u

/* Packed status returned by the run functions: one call gives the plant what it needs. */
#define ML_STATUS_VALVES(s) ((uint8_t)((s) & 0xFFu))
#define ML_STATUS_STATE(s) ((uint8_t)(((s) >> 8) & 0xFFu))
#define ML_STATUS_FAULT(s) ((uint8_t)(((s) >> 16) & 0xFFu))
#define ML_STATUS_FLAGS(s) ((uint8_t)(((s) >> 24) & 0xFFu))

uint32_t ml_api_version(void);
uint8_t ml_firmware_version(void);          /* (major << 4) | minor, as in telemetry */
uint32_t ml_fast_tick_hz(void);
uint32_t ml_control_tick_hz(void);
uint32_t ml_struct_size(uint32_t struct_id);          /* 0 for an unknown id */
int32_t ml_field_offset(uint32_t struct_id, uint32_t field);  /* -1 past the last field */
const char *ml_state_name(uint32_t state);            /* "?" for an unknown code */
const char *ml_fault_name(uint32_t fault);

/* Power-on reset. stored: the "EEPROM" parameter block, or NULL for a blank EEPROM.
 * encoder_pins: the pin levels at power-on (the encoders' zero position). Switches open, ADC
 * 512; the UART and the receive buffer are emptied. */
void ml_reset(const params_t *stored, uint32_t encoder_pins);

/* inputs: IN_OUTER | IN_INNER | IN_START bits; pins: encoder pin byte; adc: 0..1023
 * (larger values are clamped to 1023, as a 10-bit converter would). */
void ml_set_inputs(uint32_t inputs, uint32_t encoder_pins, uint32_t adc_code);

/* n fast ticks with the current inputs; returns the packed status. */
uint32_t ml_run(uint32_t n);

/* n fast ticks, the encoder pin byte of tick k taken from pins[k]; afterwards the current
 * pin byte is pins[n-1]. inputs/adc as ml_set_inputs, applied first. Returns the status. */
uint32_t ml_step_pins(const uint8_t *pins, uint32_t n, uint32_t inputs, uint32_t adc_code);

/* The same with the current switch inputs and ADC code. */
uint32_t ml_run_pins(const uint8_t *pins, uint32_t n);

uint32_t ml_status(void);
void ml_get_outputs(ml_outputs_t *out);

/* Hold the UART transmitter (hold != 0), as a deasserted CTS would: nothing leaves the
 * firmware's queue until released. For tests of the queue-overflow path. */
void ml_uart_hold(uint32_t hold);

/* Copy up to cap received bytes into buf; returns how many. */
uint32_t ml_read_uart(uint8_t *buf, uint32_t cap);

void ml_get_params(params_t *p);
void ml_default_params(params_t *p);
void ml_param_limits(params_t *lo, params_t *hi);
/* Live change; 0 = accepted, else the 1-based index of the first bad field (nothing changed,
 * FLAG_PARAM_REFUSED raised). */
uint32_t ml_set_params(const params_t *p);
uint32_t ml_params_validate(const params_t *p);

/* The parameter list: ml_param_count() entries, index = params_t field order. ml_param_info
 * fills *info and returns 0, or returns -1 past the last entry. */
uint32_t ml_param_count(void);
int32_t ml_param_info(uint32_t i, ml_param_info_t *info);

/* The signal bits (firmware/src/signals.h): ml_signal_count() entries; ml_signal gives the
 * C name ("IN_OUTER", "VALVE_FRONT", "FLAG_UART_OVERFLOW", ...) and writes its mask, or
 * returns NULL past the last entry. */
uint32_t ml_signal_count(void);
const char *ml_signal(uint32_t i, uint32_t *mask);
uint32_t ml_params_checksum(const params_t *p);

#endif
