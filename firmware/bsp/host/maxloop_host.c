/* maxloop_host.c - the host board: inputs and outputs in plain memory, a UART model. */
#include <stddef.h>

#include "maxloop_host.h"
#include "app.h"
#include "controller.h"
#include "encoder.h"
#include "fwconfig.h"
#include "gyro.h"
#include "params.h"
#include "signals.h"
#include "switches.h"
#include "telemetry.h"
#include "uartq.h"
#include "valves.h"

/* UART timing in units where one fast tick is ML_UART_BAUD and one bit is FAST_TICK_HZ:
 * a 10-bit character (start, 8 data, stop) lasts 10 * FAST_TICK_HZ units. */
#define CHAR_UNITS (10u * FAST_TICK_HZ)

static struct {
    uint8_t inputs;
    uint8_t pins;
    uint16_t adc;
    uint32_t fast_ticks;
    /* UART shift register */
    uint8_t tx_hold;
    uint8_t tx_busy;
    uint8_t tx_byte;
    uint32_t tx_units;
    /* host receive buffer */
    uint8_t rx[ML_HOST_RX_BYTES];
    uint32_t rx_head;
    uint32_t rx_tail;
    uint32_t rx_dropped;
} host;

static void uart_tick(void)
{
    if (!host.tx_busy) {
        if (host.tx_hold || uartq_count() == 0u)
            return;
        host.tx_byte = uartq_pop();
        host.tx_busy = 1u;
        host.tx_units = 0u;
    }
    host.tx_units += ML_UART_BAUD;
    if (host.tx_units < CHAR_UNITS)
        return;
    if (host.rx_head - host.rx_tail == ML_HOST_RX_BYTES) {
        host.rx_tail++;
        host.rx_dropped++;
    }
    host.rx[host.rx_head % ML_HOST_RX_BYTES] = host.tx_byte;
    host.rx_head++;
    host.tx_busy = 0u;
    /* back-to-back characters: the next one starts where this one ended */
    if (!host.tx_hold && uartq_count() != 0u) {
        host.tx_byte = uartq_pop();
        host.tx_busy = 1u;
        host.tx_units -= CHAR_UNITS;
    }
}

static void fast_tick(uint8_t pins)
{
    host.pins = pins;
    app_fast_tick(pins);
    host.fast_ticks++;
    while (app_control_due())
        app_control_tick(host.inputs, host.adc);
    uart_tick();
}

uint32_t ml_status(void)
{
    return (uint32_t)valves_byte() | ((uint32_t)controller_state() << 8) |
           ((uint32_t)controller_fault() << 16) | ((uint32_t)telemetry_flags() << 24);
}

uint32_t ml_api_version(void)
{
    return ML_API_VERSION;
}

uint8_t ml_firmware_version(void)
{
    return FW_VERSION_BYTE;
}

uint32_t ml_fast_tick_hz(void)
{
    return FAST_TICK_HZ;
}

uint32_t ml_control_tick_hz(void)
{
    return CONTROL_TICK_HZ;
}

static const uint16_t outputs_offsets[] = {
    offsetof(ml_outputs_t, tick_ms),
    offsetof(ml_outputs_t, fast_ticks),
    offsetof(ml_outputs_t, uart_rx_dropped),
    offsetof(ml_outputs_t, encoder_counts),
    offsetof(ml_outputs_t, step_count),
    offsetof(ml_outputs_t, ram_bytes),
    offsetof(ml_outputs_t, encoder_errors),
    offsetof(ml_outputs_t, valve_switch_ons),
    offsetof(ml_outputs_t, valves),
    offsetof(ml_outputs_t, state),
    offsetof(ml_outputs_t, fault),
    offsetof(ml_outputs_t, flags),
    offsetof(ml_outputs_t, inputs),
    offsetof(ml_outputs_t, uart_queued),
    offsetof(ml_outputs_t, reserved),
};

#define PARAM_OFFSET_(name, type, def, lo, hi, unit, pow2) offsetof(params_t, name),
static const uint16_t params_offsets[] = {PARAMS_LIST(PARAM_OFFSET_)};
#undef PARAM_OFFSET_

static const uint16_t param_info_offsets[] = {
    offsetof(ml_param_info_t, name),
    offsetof(ml_param_info_t, unit),
    offsetof(ml_param_info_t, default_value),
    offsetof(ml_param_info_t, min_value),
    offsetof(ml_param_info_t, max_value),
    offsetof(ml_param_info_t, offset_bytes),
    offsetof(ml_param_info_t, size_bytes),
    offsetof(ml_param_info_t, power_of_two),
};

#define COUNT_OF(a) (sizeof(a) / sizeof((a)[0]))

uint32_t ml_struct_size(uint32_t struct_id)
{
    if (struct_id == ML_STRUCT_OUTPUTS)
        return sizeof(ml_outputs_t);
    if (struct_id == ML_STRUCT_PARAMS)
        return sizeof(params_t);
    if (struct_id == ML_STRUCT_PARAM_INFO)
        return sizeof(ml_param_info_t);
    return 0u;
}

int32_t ml_field_offset(uint32_t struct_id, uint32_t field)
{
    if (struct_id == ML_STRUCT_OUTPUTS && field < COUNT_OF(outputs_offsets))
        return outputs_offsets[field];
    if (struct_id == ML_STRUCT_PARAMS && field < COUNT_OF(params_offsets))
        return params_offsets[field];
    if (struct_id == ML_STRUCT_PARAM_INFO && field < COUNT_OF(param_info_offsets))
        return param_info_offsets[field];
    return -1;
}

static const char *const state_names[STATE_COUNT] = {
    "IDLE", "LAUNCH", "INNER_STANCE", "OUTER_STANCE", "FAULT",
};

static const char *const fault_names[FAULT_COUNT] = {
    "NONE", "NO_HEEL_STRIKE", "SWITCHES_STUCK", "CHATTER",
};

const char *ml_state_name(uint32_t state)
{
    return state < STATE_COUNT ? state_names[state] : "?";
}

const char *ml_fault_name(uint32_t fault)
{
    return fault < FAULT_COUNT ? fault_names[fault] : "?";
}

void ml_reset(const params_t *stored, uint32_t encoder_pins)
{
    host.inputs = 0u;
    host.pins = (uint8_t)encoder_pins;
    host.adc = 512u;
    host.fast_ticks = 0u;
    host.tx_hold = 0u;
    host.tx_busy = 0u;
    host.tx_units = 0u;
    host.rx_head = 0u;
    host.rx_tail = 0u;
    host.rx_dropped = 0u;
    app_init(stored, host.pins);
}

void ml_set_inputs(uint32_t inputs, uint32_t encoder_pins, uint32_t adc_code)
{
    host.inputs = (uint8_t)(inputs & IN_MASK);
    host.pins = (uint8_t)encoder_pins;
    host.adc = (uint16_t)(adc_code > 1023u ? 1023u : adc_code);
}

uint32_t ml_run(uint32_t n)
{
    uint32_t k;
    for (k = 0u; k < n; k++)
        fast_tick(host.pins);
    return ml_status();
}

uint32_t ml_run_pins(const uint8_t *pins, uint32_t n)
{
    uint32_t k;
    for (k = 0u; k < n; k++)
        fast_tick(pins[k]);
    return ml_status();
}

uint32_t ml_step_pins(const uint8_t *pins, uint32_t n, uint32_t inputs, uint32_t adc_code)
{
    ml_set_inputs(inputs, host.pins, adc_code);
    return ml_run_pins(pins, n);
}

void ml_get_outputs(ml_outputs_t *out)
{
    uint8_t i;
    out->tick_ms = app_tick_ms();
    out->fast_ticks = host.fast_ticks;
    out->uart_rx_dropped = host.rx_dropped;
    for (i = 0u; i < ENCODER_COUNT; i++) {
        out->encoder_counts[i] = encoder_count(i);
        out->encoder_errors[i] = encoder_errors(i);
        out->valve_switch_ons[i] = valves_switch_ons(i);
    }
    out->step_count = controller_step_count();
    out->ram_bytes = (uint16_t)(app_ram_bytes() + params_ram_bytes() + encoder_ram_bytes() +
                                switches_ram_bytes() + controller_ram_bytes() +
                                valves_ram_bytes() + gyro_ram_bytes() + uartq_ram_bytes() +
                                telemetry_ram_bytes());
    out->valves = valves_byte();
    out->state = controller_state();
    out->fault = controller_fault();
    out->flags = telemetry_flags();
    out->inputs = switches_inputs_byte();
    out->uart_queued = uartq_count();
    out->reserved[0] = 0u;
    out->reserved[1] = 0u;
}

void ml_uart_hold(uint32_t hold)
{
    host.tx_hold = (uint8_t)(hold != 0u);
}

uint32_t ml_read_uart(uint8_t *buf, uint32_t cap)
{
    uint32_t n = 0u;
    while (n < cap && host.rx_tail != host.rx_head) {
        buf[n] = host.rx[host.rx_tail % ML_HOST_RX_BYTES];
        host.rx_tail++;
        n++;
    }
    return n;
}

void ml_get_params(params_t *p)
{
    *p = params_active;
}

void ml_default_params(params_t *p)
{
    params_defaults(p);
}

void ml_param_limits(params_t *lo, params_t *hi)
{
#define PARAM_LIMITS_(name, type, def, min, max, unit, pow2) \
    lo->name = (min);                                        \
    hi->name = (max);
    PARAMS_LIST(PARAM_LIMITS_)
#undef PARAM_LIMITS_
}

/* The one list (params_list.h) as a table, for the binding to build its parameters from. */
#define PARAM_INFO_(name, type, def, min, max, unit, pow2) \
    {#name, unit, def, min, max, offsetof(params_t, name), sizeof(type), pow2},
static const ml_param_info_t param_table[] = {PARAMS_LIST(PARAM_INFO_)};
#undef PARAM_INFO_

uint32_t ml_param_count(void)
{
    return COUNT_OF(param_table);
}

int32_t ml_param_info(uint32_t i, ml_param_info_t *info)
{
    if (i >= COUNT_OF(param_table))
        return -1;
    *info = param_table[i];
    return 0;
}

#define SIGNAL_ENTRY_(name, bit, meaning) {#name, name},
static const struct {
    const char *name;
    uint8_t mask;
} signal_table[] = {SIGNALS_ALL(SIGNAL_ENTRY_)};
#undef SIGNAL_ENTRY_

uint32_t ml_signal_count(void)
{
    return COUNT_OF(signal_table);
}

const char *ml_signal(uint32_t i, uint32_t *mask)
{
    if (i >= COUNT_OF(signal_table))
        return 0;
    *mask = signal_table[i].mask;
    return signal_table[i].name;
}

uint32_t ml_set_params(const params_t *p)
{
    return params_set(p);
}

uint32_t ml_params_validate(const params_t *p)
{
    return params_validate(p);
}

uint32_t ml_params_checksum(const params_t *p)
{
    return params_checksum(p);
}
