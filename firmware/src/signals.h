/* signals.h - the one list of the bits the firmware shares with the boards, the plant and the
 * PC (docs/architecture.md "Signals"). Each X(name, bit, meaning) below is the only place that
 * bit is written: the enum makes the masks, the host library exports the list
 * (ml_signal_count, ml_signal), and binding/firmware.py checks binding/signals.py against it
 * when it loads the library. The numbers are board wiring and telemetry contract: do not
 * renumber. */
#ifndef SIGNALS_H
#define SIGNALS_H

#include <stdint.h>

/* `inputs` byte handed to app_control_tick (1 = closed / pressed). */
#define SIGNALS_INPUTS(X)                                               \
    X(IN_OUTER, 0, "OUTER foot switch")                                 \
    X(IN_INNER, 1, "INNER foot switch")                                 \
    X(IN_START, 2, "START button (launch / stop)")

/* Telemetry `inputs` byte only: the raw (undebounced) foot switches, above the debounced
 * IN_* bits 0-2. */
#define SIGNALS_RAW_INPUTS(X)                                           \
    X(IN_OUTER_RAW, 4, "OUTER foot switch, raw")                        \
    X(IN_INNER_RAW, 5, "INNER foot switch, raw")

/* `valves` byte (1 = energised). FRONT and BACK are never set together. */
#define SIGNALS_VALVES(X)                                               \
    X(VALVE_FRONT, 0, "muscles pulling the outer legs forward")        \
    X(VALVE_BACK, 1, "their antagonists")                              \
    X(VALVE_LATCH_OUTER, 2, "outer knee latch released")               \
    X(VALVE_LATCH_INNER, 3, "inner knee latch released")

/* Telemetry `flags` byte. */
#define SIGNALS_FLAGS(X)                                                \
    X(FLAG_PARAM_REFUSED, 0, "a parameter block was refused (out of range)")     \
    X(FLAG_PARAM_DEFAULTS, 1, "stored block blank/corrupt/refused: defaults in use") \
    X(FLAG_UART_OVERFLOW, 2, "a frame was dropped for lack of queue room")          \
    X(FLAG_CONTROL_OVERRUN, 3, "a control tick ended after the next one was due")

/* Every list, for the host library's export. */
#define SIGNALS_ALL(X) SIGNALS_INPUTS(X) SIGNALS_RAW_INPUTS(X) SIGNALS_VALVES(X) SIGNALS_FLAGS(X)

/* The masks: compile-time constants, no storage. */
#define SIGNAL_MASK_(name, bit, meaning) name = 1u << (bit),
enum { SIGNALS_ALL(SIGNAL_MASK_) };
#undef SIGNAL_MASK_

#define SIGNAL_OR_(name, bit, meaning) | (name)
#define SIGNAL_ONE_(name, bit, meaning) + 1u
#define IN_MASK ((uint8_t)(0u SIGNALS_INPUTS(SIGNAL_OR_)))       /* bits app_control_tick uses */
#define VALVE_MASK ((uint8_t)(0u SIGNALS_VALVES(SIGNAL_OR_)))
#define INPUT_COUNT (0u SIGNALS_INPUTS(SIGNAL_ONE_))
#define VALVE_COUNT (0u SIGNALS_VALVES(SIGNAL_ONE_))
#define IN_RAW_SHIFT 4u   /* IN_x_RAW = IN_x << IN_RAW_SHIFT; checked in switches.c */

#endif
