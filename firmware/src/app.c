/* app.c - the scheduler: fast tick -> encoders; every 10th -> one control tick:
 * switches -> controller -> valves -> gyro -> (every 20th) telemetry.
 *
 * It owns only the tick counters; every other value lives in the module that computes it,
 * and telemetry reads them there. */
#include "app.h"
#include "controller.h"
#include "encoder.h"
#include "fwconfig.h"
#include "gyro.h"
#include "params.h"
#include "switches.h"
#include "telemetry.h"
#include "uartq.h"
#include "valves.h"

static struct {
    uint32_t tick_ms;               /* control ticks since reset */
    volatile uint8_t fast_div;      /* ISR only */
    volatile uint8_t control_due;   /* ISR increments */
    uint8_t control_done;           /* main loop increments; due - done = pending */
    uint8_t frame_countdown;        /* control ticks to the next frame, this one included */
    uint8_t overruns;               /* ticks that ended after the next one was due */
    uint8_t after_tick;             /* 1: app_control_due is called right after a tick */
} app;

void app_init(const params_t *stored, uint8_t encoder_pins)
{
    params_init(stored);            /* first: gyro_reset reads params_active */
    app.tick_ms = 0u;
    app.fast_div = 0u;
    app.control_due = 0u;
    app.control_done = 0u;
    app.frame_countdown = TELEMETRY_PERIOD_MS;
    app.overruns = 0u;
    app.after_tick = 0u;
    encoder_reset(encoder_pins);
    switches_reset();
    controller_reset();
    valves_reset();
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

/* Called right after a tick (the board's loop asks again once the tick and its valve write
 * are done), a tick already due means that one ended after the next was due: it (with its
 * period's interrupts and the board's valve write) did not fit its 1 ms. An 8-bit read of
 * the ISR's counter is atomic on the PIC. Checked here, not at the end of app_control_tick,
 * so the whole tick counts, the board's part included. */
uint8_t app_control_due(void)
{
    if (app.control_due == app.control_done) {
        app.after_tick = 0u;
        return 0u;
    }
    if (app.after_tick != 0u) {
        telemetry_raise(FLAG_CONTROL_OVERRUN);   /* the frame's flag byte lives there */
        if (app.overruns != 255u)
            app.overruns++;
    }
    app.control_done++;
    app.after_tick = 1u;
    return 1u;
}

void app_control_tick(uint8_t inputs, uint16_t adc_code)
{
    uint8_t rising;
    app.tick_ms++;
    rising = switches_tick(inputs, params_active.debounce_ms);
    controller_tick(switches_debounced(), rising);
    valves_set(controller_valves());
    gyro_tick(adc_code, app.frame_countdown);
    app.frame_countdown--;
    if (app.frame_countdown == 0u) {
        app.frame_countdown = TELEMETRY_PERIOD_MS;
        telemetry_send(app.tick_ms);
    }
}

uint32_t app_tick_ms(void)
{
    return app.tick_ms;
}

uint8_t app_ram_bytes(void)
{
    return (uint8_t)sizeof app;
}
