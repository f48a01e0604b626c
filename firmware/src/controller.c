/* controller.c - the gait state machine.
 *
 *   +------+  START   +--------+  after launch_delay_ms: the heel-strike action of the
 *   | IDLE |--------->| LAUNCH |  side on the ground (OUTER if only the outer switch is
 *   +------+<---------+--------+  closed, else INNER); not counted as a step
 *    ^   ^    START       |                                                  |
 *    |   |          INNER |                                            OUTER |
 *    |   |                v                                                  v
 *    |   |  START  +--------------+  OUTER strike: BACK on, FRONT off,  +--------------+
 *    |   +---------| INNER_STANCE |------- pulse LATCH_INNER ---------->| OUTER_STANCE |
 *    |   | (stop)  | FRONT on     |<------ INNER strike: FRONT on, -----| BACK on      |
 *    |   |         +--------------+        BACK off, pulse LATCH_OUTER  +--------------+
 *    |   |                |                                               |     |
 *    |   +----------------|------------------- START (stop) --------------------+
 *    |                    |  no strike for step_timeout_ms, or both       |
 *    |                    |  switches closed for double_support_max_ms    |
 *    |                    |  (or chatter_edges too-soon switch edges)     |
 *    |  START             v                                               |
 *    +---------------+-------+ <--------------------------------------------+
 *                    | FAULT |  all four valves off, pulses cut, fault code kept
 *                    +-------+
 *
 * A "strike" is a rising edge of a debounced switch. Only the foot that is not in stance can
 * strike, and only a plausible strike is a step (docs/firmware.md "Strikes"):
 *   - the stance has lasted min_stance_ms (no real step is shorter); a foot-switch edge of
 *     either foot before that is a bounce, and the chatter_edges-th such edge in one stance
 *     is the CHATTER fault;
 *   - the hip encoder has swung strike_hip_counts the step's way since the last accepted
 *     strike (an OUTER strike: the count up, an INNER strike: down); a foot that touches
 *     without that swing (a scuff of a stumbling or fallen robot, a rocking foot) is ignored
 *     and the step timer runs on, so a fall ends in NO_HEEL_STRIKE.
 * A repeated edge of the stance foot (a rocking foot) is ignored. The launch action is the
 * heel-strike action of the chosen side but is not counted as a step. Nor is it a strike to
 * time a stance or measure a swing from (the robot may be launched at any moment of a
 * stride): until the first accepted strike after it (the launch stance) the stance-time and
 * hip-swing checks are off, so the swing foot's first edge is a step, and the stance foot's
 * edges are ignored.
 *
 * Latch pulses: a pulse starts only with an accepted strike (or the launch) and is on for
 * latch_pulse_ms ticks at most; the strike cuts the other pulse (that leg is now in stance,
 * its knee must stay latched). Strikes alternate and lie min_stance_ms apart, so a running
 * pulse is never restarted or stretched: every pulse is one switch-on. */
#include "controller.h"
#include "encoder.h"
#include "fwconfig.h"
#include "params.h"

static struct {
    uint8_t state;
    uint8_t fault;
    uint8_t muscles;           /* VALVE_FRONT or VALVE_BACK or 0 */
    uint8_t chatter;           /* foot-switch edges within min_stance_ms of the last strike */
    uint8_t launch_stance;     /* 1 from the launch to the first accepted strike: unchecked */
    uint16_t latch_outer_ms;   /* remaining release-pulse ticks */
    uint16_t latch_inner_ms;
    uint16_t timer_ms;         /* LAUNCH: since START; walking: since the last strike */
    uint16_t both_closed_ms;   /* consecutive ticks with both switches closed */
    uint16_t step_count;
    uint16_t hip_at_strike;    /* hip encoder count at the last accepted strike or launch */
} ctl;

static void go_safe(uint8_t state, uint8_t fault)
{
    ctl.state = state;
    ctl.fault = fault;
    ctl.muscles = 0u;
    ctl.latch_outer_ms = 0u;
    ctl.latch_inner_ms = 0u;
    ctl.timer_ms = 0u;
    ctl.both_closed_ms = 0u;
    ctl.chatter = 0u;
    ctl.launch_stance = 0u;
}

void controller_reset(void)
{
    go_safe(STATE_IDLE, FAULT_NONE);
    ctl.step_count = 0u;
}

/* The two valve actions of SPEC "Control". The muscle switch-over is one assignment, so
 * FRONT and BACK are never on in the same tick; the new stance leg's latch pulse is cut, so
 * at most one latch is released, the swing leg's. */
static void inner_strike_action(void)
{
    ctl.muscles = VALVE_FRONT;
    ctl.latch_outer_ms = params_active.latch_pulse_ms;
    ctl.latch_inner_ms = 0u;
    ctl.state = STATE_INNER_STANCE;
    ctl.timer_ms = 0u;
    ctl.chatter = 0u;
    ctl.launch_stance = 0u;
}

static void outer_strike_action(void)
{
    ctl.muscles = VALVE_BACK;
    ctl.latch_inner_ms = params_active.latch_pulse_ms;
    ctl.latch_outer_ms = 0u;
    ctl.state = STATE_OUTER_STANCE;
    ctl.timer_ms = 0u;
    ctl.chatter = 0u;
    ctl.launch_stance = 0u;
}

/* A swing (counts the step's way, wrapping) is enough for a step; strike_hip_counts 0 takes
 * any, even the wrong way, and so does the launch stance (tested last: a walking strike with
 * its swing decides on the second test). */
#define swing_ok(swing) (params_active.strike_hip_counts == 0u || \
                         ((swing) < 0x8000u && (swing) >= params_active.strike_hip_counts) || \
                         ctl.launch_stance != 0u)

void controller_tick(uint8_t level, uint8_t rising)
{
    uint8_t launch_now = 0u;
    uint16_t hip;
    uint16_t swing;

    /* Pulses started on an earlier tick run down first, so a pulse started this tick is
     * on for exactly latch_pulse_ms ticks, this one included. */
    if (ctl.latch_outer_ms != 0u)
        ctl.latch_outer_ms--;
    if (ctl.latch_inner_ms != 0u)
        ctl.latch_inner_ms--;

    switch (ctl.state) {
    case STATE_IDLE:
        if ((rising & IN_START) != 0u) {
            ctl.state = STATE_LAUNCH;
            ctl.timer_ms = 0u;
            launch_now = (uint8_t)(params_active.launch_delay_ms == 0u);
        }
        break;

    case STATE_LAUNCH:
        if ((rising & IN_START) != 0u) {
            go_safe(STATE_IDLE, FAULT_NONE); /* a second press cancels the launch */
            break;
        }
        ctl.timer_ms++;
        launch_now = (uint8_t)(ctl.timer_ms >= params_active.launch_delay_ms);
        break;

    case STATE_INNER_STANCE:
    case STATE_OUTER_STANCE:
        if ((rising & IN_START) != 0u) {
            go_safe(STATE_IDLE, FAULT_NONE); /* operator stop */
            break;
        }
        ctl.timer_ms++;                  /* ticks since the last strike, this one included */
        if ((rising & (IN_OUTER | IN_INNER)) != 0u) {
            /* The rare path: encoder_count (~180 cycles on the PIC) only on a switch edge. */
            if (ctl.timer_ms < params_active.min_stance_ms && ctl.launch_stance == 0u) {
                ctl.chatter++;           /* no step is this short: a bounce, or chatter */
                if (ctl.chatter >= params_active.chatter_edges) {
                    go_safe(STATE_FAULT, FAULT_CHATTER);
                    break;
                }
            } else if (ctl.state == STATE_INNER_STANCE) {
                /* the hip's swing since the last strike, the step's way: up for an OUTER
                 * strike, down for an INNER one; 16-bit wrapping, unsigned (no overflow) */
                if ((rising & IN_OUTER) != 0u) {
                    hip = (uint16_t)encoder_count(0u);
                    swing = (uint16_t)(hip - ctl.hip_at_strike);
                    if (swing_ok(swing)) {
                        ctl.hip_at_strike = hip;
                        outer_strike_action();
                        ctl.step_count++;
                    }
                }
            } else if ((rising & IN_INNER) != 0u) {
                hip = (uint16_t)encoder_count(0u);
                swing = (uint16_t)(ctl.hip_at_strike - hip);
                if (swing_ok(swing)) {
                    ctl.hip_at_strike = hip;
                    inner_strike_action();
                    ctl.step_count++;
                }
            }
        }
        if (ctl.timer_ms >= params_active.step_timeout_ms) {
            go_safe(STATE_FAULT, FAULT_NO_HEEL_STRIKE);
            break;
        }
        if ((level & (IN_OUTER | IN_INNER)) == (IN_OUTER | IN_INNER)) {
            ctl.both_closed_ms++;
            if (ctl.both_closed_ms >= params_active.double_support_max_ms)
                go_safe(STATE_FAULT, FAULT_SWITCHES_STUCK);
        } else {
            ctl.both_closed_ms = 0u;
        }
        break;

    default: /* STATE_FAULT, and any corrupted code: stay safe */
        if (ctl.state != STATE_FAULT)
            go_safe(STATE_FAULT, ctl.fault);
        if ((rising & IN_START) != 0u)
            go_safe(STATE_IDLE, FAULT_NONE);
        break;
    }

    if (launch_now) {
        ctl.hip_at_strike = (uint16_t)encoder_count(0u);
        /* The foot on the ground is the stance foot; standing on both (or neither), the
         * inner leg is taken as stance and the outer legs are swung first. */
        if ((level & (IN_OUTER | IN_INNER)) == IN_OUTER)
            outer_strike_action();
        else
            inner_strike_action();
        ctl.launch_stance = 1u;
        ctl.both_closed_ms = 0u;
    }
}

uint8_t controller_valves(void)
{
    uint8_t v = ctl.muscles;
    if (ctl.latch_outer_ms != 0u)
        v |= VALVE_LATCH_OUTER;
    if (ctl.latch_inner_ms != 0u)
        v |= VALVE_LATCH_INNER;
    return v;
}

uint8_t controller_state(void)
{
    return ctl.state;
}

uint8_t controller_fault(void)
{
    return ctl.fault;
}

uint16_t controller_step_count(void)
{
    return ctl.step_count;
}

uint8_t controller_ram_bytes(void)
{
    return (uint8_t)sizeof ctl;
}
