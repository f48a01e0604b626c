/* harness.c - the differential harness image: the application (firmware/src, compiled by
 * SDCC exactly as for the board) driven call by call from the host through RAM, as the host
 * library's board (firmware/bsp/host/maxloop_host.c) drives it, so both builds get the same
 * calls with the same inputs and their outputs can be compared (tests/test_pic_differential.py).
 *
 * Not the board: no interrupt (the fast tick is called from here, as the host board calls
 * it), no pins. The host writes a command's arguments into `hx`, then its code into hx.cmd,
 * and runs the processor until hx.cmd is 0 again. The UART model is the host board's: a
 * character takes 10 bit times of ML_UART_BAUD counted in fast ticks; received bytes go to a
 * small ring the host empties after every command. */
#include "app.h"
#include "board.h"
#include "controller.h"
#include "encoder.h"
#include "fwconfig.h"
#include "params.h"
#include "switches.h"
#include "telemetry.h"
#include "uartq.h"
#include "valves.h"
#include "harness.h"

/* the watchdog off: the host decides how long a command may run */
static __code uint16_t __at(0x2007) config_word = 0x3F72;

#define HX_UART_BAUD 57600ul                  /* maxloop_host.h's ML_UART_BAUD */
#define HX_CHAR_UNITS (10ul * FAST_TICK_HZ)    /* maxloop_host.c's CHAR_UNITS */

enum {
    HX_IDLE = 0u,
    HX_INIT_DEFAULTS = 1u,   /* app_init(NULL, pins[0]) */
    HX_INIT_EEPROM = 2u,     /* app_init(eeprom_load_params(&prm), pins[0]) */
    HX_STEP = 3u,            /* inputs, adc, reps x n fast ticks on pins[0..n-1] (ml_step_pins) */
    HX_PARAMS_SET = 4u,      /* result = params_set(&prm) */
    HX_VALIDATE = 5u,        /* result = params_validate(&prm) */
    HX_RAISE = 6u,           /* telemetry_raise(result) */
    HX_HOLD = 7u,            /* the UART held (result != 0) or not */
    HX_TEAR = 8u             /* one fast tick on pins[0], run inside encoder_count(tear_enc)
                                after its high byte's read (tear_after_low 0) or its low
                                byte's (1), as the board's interrupt can; then the rest of
                                HX_STEP's tick. ho.torn = the count that read returned,
                                result = 1 if the tick did not run there */
};

static struct {
    volatile uint8_t cmd;
    uint8_t n;
    uint8_t reps;        /* HX_STEP: the n pin bytes run reps times over */
    uint8_t inputs;
    uint16_t adc;
    uint8_t pins[HX_PINS];
    uint8_t result;
    uint8_t tear_enc;
    uint8_t tear_after_low;
    uint8_t tear_armed;
    params_t prm;
} hx;

static struct {
    int16_t counts[ENCODER_COUNT];
    uint8_t valves;
    uint8_t state;
    uint8_t fault;
    uint8_t flags;
    uint8_t inputs;
    uint8_t queued;
    int16_t torn;
} ho;

static struct {
    uint8_t tx_hold;
    uint8_t tx_busy;
    uint8_t tx_byte;
    uint32_t tx_units;
    uint8_t rx[HX_RX_BYTES];
    uint8_t rx_head;     /* the host moves rx_tail as it reads */
    uint8_t rx_tail;
    uint8_t rx_dropped;
} hu;

static void rx_put(uint8_t b)
{
    if ((uint8_t)(hu.rx_head - hu.rx_tail) == HX_RX_BYTES) {
        hu.rx_tail++;
        if (hu.rx_dropped != 255u)
            hu.rx_dropped++;
    }
    hu.rx[hu.rx_head % HX_RX_BYTES] = b;
    hu.rx_head++;
}

/* maxloop_host.c's uart_tick, line for line */
static void uart_tick(void)
{
    if (!hu.tx_busy) {
        if (hu.tx_hold || uartq_count() == 0u)
            return;
        hu.tx_byte = uartq_pop();
        hu.tx_busy = 1u;
        hu.tx_units = 0u;
    }
    hu.tx_units += HX_UART_BAUD;
    if (hu.tx_units < HX_CHAR_UNITS)
        return;
    rx_put(hu.tx_byte);
    hu.tx_busy = 0u;
    if (!hu.tx_hold && uartq_count() != 0u) {
        hu.tx_byte = uartq_pop();
        hu.tx_busy = 1u;
        hu.tx_units -= HX_CHAR_UNITS;
    }
}

static void init(const params_t *stored)
{
    hx.tear_armed = 0u;
    hu.tx_hold = 0u;
    hu.tx_busy = 0u;
    hu.tx_units = 0u;
    hu.rx_head = 0u;
    hu.rx_tail = 0u;
    hu.rx_dropped = 0u;
    app_init(stored, hx.pins[0]);
}

static void step(void)
{
    uint8_t k;
    uint8_t r;
    for (r = 0u; r < hx.reps; r++) {
        for (k = 0u; k < hx.n; k++) {
            app_fast_tick(hx.pins[k]);      /* maxloop_host.c's fast_tick */
            while (app_control_due())
                app_control_tick(hx.inputs, hx.adc);
            uart_tick();
        }
    }
}

/* encoder.c's ENCODER_TEAR_HOOK (this build's -D): HX_TEAR's fast tick, once, at the point
 * asked for */
void hx_tear(uint8_t i, uint8_t after_low)
{
    if (hx.tear_armed == 0u || i != hx.tear_enc || after_low != hx.tear_after_low)
        return;
    hx.tear_armed = 0u;
    app_fast_tick(hx.pins[0]);
}

static void tear(void)
{
    hx.tear_armed = 1u;
    ho.torn = encoder_count(hx.tear_enc);
    hx.result = hx.tear_armed;
    hx.tear_armed = 0u;
    while (app_control_due())       /* the rest of step()'s fast tick */
        app_control_tick(hx.inputs, hx.adc);
    uart_tick();
}

static void snapshot(void)
{
    ho.counts[0] = encoder_count(0u);
    ho.counts[1] = encoder_count(1u);
    ho.counts[2] = encoder_count(2u);
    ho.counts[3] = encoder_count(3u);
    ho.valves = valves_byte();
    ho.state = controller_state();
    ho.fault = controller_fault();
    ho.flags = telemetry_flags();
    ho.inputs = switches_inputs_byte();
    ho.queued = uartq_count();
}

void main(void)
{
    for (;;) {
        switch (hx.cmd) {
        case HX_INIT_DEFAULTS:
            init(0);
            break;
        case HX_INIT_EEPROM:
            init(eeprom_load_params(&hx.prm));
            break;
        case HX_STEP:
            step();
            break;
        case HX_PARAMS_SET:
            hx.result = params_set(&hx.prm);
            break;
        case HX_VALIDATE:
            hx.result = params_validate(&hx.prm);
            break;
        case HX_RAISE:
            telemetry_raise(hx.result);
            break;
        case HX_HOLD:
            hu.tx_hold = hx.result;
            break;
        case HX_TEAR:
            tear();
            break;
        default:
            continue;
        }
        snapshot();
        hx.cmd = HX_IDLE;
    }
}
