/* app.c - the tick structure: fast tick -> encoders; every 10th -> one control tick:
 * switches -> controller -> valves -> gyro -> (every 20th) telemetry. */
#include "app.h"
#include "controller.h"
#include "encoder.h"
#include "fwconfig.h"
#include "gyro.h"
#include "switches.h"
#include "telemetry.h"
#include "uartq.h"

static struct {
    uint32_t tick_ms;               /* control ticks since reset */
    volatile uint8_t fast_div;      /* ISR only */
    volatile uint8_t control_due;   /* ISR increments */
    uint8_t control_done;           /* main loop increments; due - done = pending */
    uint8_t raw_inputs;
    uint8_t valves;
    uint8_t valve_ons[4];           /* switch-on counters, wrapping */
    uint8_t flags;
    uint8_t frame_countdown;        /* control ticks to the next frame, this one included */
    uint8_t overruns;               /* ticks that ended after the next one was due */
} app;

void app_init(const params_t *stored, uint8_t encoder_pins)
{
    uint8_t i;
    app.flags = 0u;
    params_defaults(&params_active);
    if (stored == 0) {
        app.flags = FLAG_PARAM_DEFAULTS;
    } else if (params_validate(stored) != 0u) {
        app.flags = (uint8_t)(FLAG_PARAM_REFUSED | FLAG_PARAM_DEFAULTS);
    } else {
        params_copy_to_active(stored);
    }
    app.tick_ms = 0u;
    app.fast_div = 0u;
    app.control_due = 0u;
    app.control_done = 0u;
    app.raw_inputs = 0u;
    app.valves = 0u;
    for (i = 0u; i < 4u; i++)
        app.valve_ons[i] = 0u;
    app.frame_countdown = TELEMETRY_PERIOD_MS;
    app.overruns = 0u;
    encoder_reset(encoder_pins);
    switches_reset();
    controller_reset();
    gyro_reset();
    uartq_reset();
    telemetry_reset();
}

void app_fast_tick(uint8_t encoder_pins)
{
    encoder_fast_tick(encoder_pins);
    app.fast_div++;
    if (app.fast_div >= FAST_TICKS_PER_CONTROL) {
        app.fast_div = 0u;
        app.control_due++;
    }
}

uint8_t app_control_due(void)
{
    if (app.control_due == app.control_done)
        return 0u;
    app.control_done++;
    return 1u;
}

void app_control_tick(uint8_t inputs, uint16_t adc_code)
{
    uint8_t rising;
    uint8_t v;
    uint8_t on;
    app.tick_ms++;
    app.raw_inputs = (uint8_t)(inputs & IN_MASK);
    rising = switches_tick(app.raw_inputs, params_active.debounce_ms);
    controller_tick(switches_debounced(), rising);
    v = controller_valves();
    on = (uint8_t)(v & (uint8_t)~app.valves);
    if ((on & VALVE_FRONT) != 0u)
        app.valve_ons[0]++;
    if ((on & VALVE_BACK) != 0u)
        app.valve_ons[1]++;
    if ((on & VALVE_LATCH_OUTER) != 0u)
        app.valve_ons[2]++;
    if ((on & VALVE_LATCH_INNER) != 0u)
        app.valve_ons[3]++;
    app.valves = v;
    gyro_tick(adc_code, app.frame_countdown);
    app.frame_countdown--;
    if (app.frame_countdown == 0u) {
        app.frame_countdown = TELEMETRY_PERIOD_MS;
        telemetry_send();
    }
    /* The ISR already made the next tick due: this one (with its period's interrupts) did
     * not fit its 1 ms. An 8-bit read of the ISR's counter is atomic on the PIC. */
    if (app.control_due != app.control_done) {
        app.flags |= FLAG_CONTROL_OVERRUN;
        if (app.overruns != 255u)
            app.overruns++;
    }
}

uint8_t app_set_params(const params_t *p)
{
    uint8_t bad = params_validate(p);
    if (bad != 0u) {
        app.flags |= FLAG_PARAM_REFUSED;
    } else {
        params_copy_to_active(p);
        app.flags &= (uint8_t)~FLAG_PARAM_DEFAULTS;
    }
    return bad;
}

uint32_t app_tick_ms(void)
{
    return app.tick_ms;
}

uint8_t app_valves(void)
{
    return app.valves;
}

uint8_t app_inputs_byte(void)
{
    /* telemetry layout: debounced OUTER/INNER/START in bits 0-2, raw OUTER/INNER in 4-5 */
    return (uint8_t)(switches_debounced() | (uint8_t)((app.raw_inputs & 0x03u) << 4));
}

uint8_t app_flags(void)
{
    uint8_t f = app.flags;
    if (telemetry_overflowed())
        f |= FLAG_UART_OVERFLOW;
    return f;
}

uint8_t app_valve_switch_ons(uint8_t valve_index)
{
    return app.valve_ons[valve_index & 3u];
}

uint8_t app_ram_bytes(void)
{
    return (uint8_t)sizeof app;
}
