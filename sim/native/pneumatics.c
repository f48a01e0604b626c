/* pneumatics.c - valves -> muscle pressures and latch cylinders (sim/plant/pneumatics.py's
 * module text gives the model; its oracle: tests/oracle/pneumatics.py, the same bits). Events
 * go to the caller's buffer as (time, kind * 4 + which), kind 0 fill, 1 vent, 2 latch
 * release, 3 latch return; which 0 front, 1 back, 2 outer, 3 inner. */

#include "native.h"
#include "signals.h"

enum { FILL, VENT, LATCH_RELEASE, LATCH_RETURN };
enum { FRONT, BACK, OUTER, INNER };

static void event(ml_pneumatics *pn, double t_s, int kind, int which)
{
    pn->event_t[pn->events] = t_s;
    pn->event_code[pn->events] = kind * 4 + which;
    pn->events++;
}

/* CylinderDelay.valve_edge: the cylinder follows this edge at due_t. The valve changes at most
 * once a step, so sim/loop/native.py walks here only if delay / dt + 1 edges fit. */
static void valve_edge(ml_cylinder_edges *e, int64_t level, double due_t)
{
    if (e->pending < ML_MAX_LATCH_EDGES) {
        e->due_t[e->pending] = due_t;
        e->level[e->pending] = level;
        e->pending++;
    }
}

/* CylinderDelay.step: the oldest edge due by t_end moves the cylinder; 1 if it changed */
static int cylinder_step(ml_cylinder_edges *e, int64_t *on, double t_end)
{
    if (e->pending == 0 || t_end < e->due_t[0]) {
        return 0;
    }
    int64_t level = e->level[0];
    e->pending--;
    for (int64_t i = 0; i < e->pending; i++) {
        e->due_t[i] = e->due_t[i + 1];
        e->level[i] = e->level[i + 1];
    }
    if (level == *on) {
        return 0;
    }
    *on = level;
    return 1;
}

void ml_pneumatics_set_valves(ml_pneumatics *pn, int64_t valves, double t_s)
{
    const int64_t all = VALVE_FRONT | VALVE_BACK | VALVE_LATCH_OUTER | VALVE_LATCH_INNER;
    valves &= all;
    int64_t changed = valves ^ pn->valves;
    if (!changed) {
        return;
    }
    pn->valves = valves;
    if (changed & VALVE_FRONT) {
        int on = (valves & VALVE_FRONT) != 0;
        pn->target_front = on ? pn->supply_mpa : pn->relief_mpa;
        event(pn, t_s, on ? FILL : VENT, FRONT);
        pn->fills_front += on;
    }
    if (changed & VALVE_BACK) {
        int on = (valves & VALVE_BACK) != 0;
        pn->target_back = on ? pn->supply_mpa : pn->relief_mpa;
        event(pn, t_s, on ? FILL : VENT, BACK);
        pn->fills_back += on;
    }
    if (changed & VALVE_LATCH_OUTER) {
        valve_edge(&pn->outer_edges, (valves & VALVE_LATCH_OUTER) != 0, t_s + pn->delay_s);
    }
    if (changed & VALVE_LATCH_INNER) {
        valve_edge(&pn->inner_edges, (valves & VALVE_LATCH_INNER) != 0, t_s + pn->delay_s);
    }
}

/* Pneumatics.set_supply_mpa: open muscle valves fill towards the new pressure from now on */
void ml_pneumatics_set_supply(ml_pneumatics *pn, double supply_mpa)
{
    pn->supply_mpa = supply_mpa;
    if (pn->valves & VALVE_FRONT) {
        pn->target_front = supply_mpa;
    }
    if (pn->valves & VALVE_BACK) {
        pn->target_back = supply_mpa;
    }
}

void ml_pneumatics_step(ml_pneumatics *pn, double dt_s, double t_s)
{
    double g = pn->gain;
    pn->p_front_mpa += (pn->target_front - pn->p_front_mpa) * g;
    pn->p_back_mpa += (pn->target_back - pn->p_back_mpa) * g;
    double t_end = t_s + dt_s;
    if (cylinder_step(&pn->outer_edges, &pn->outer_cylinder_on, t_end)) {
        pn->latch_strokes_outer += pn->outer_cylinder_on;
        event(pn, t_end, pn->outer_cylinder_on ? LATCH_RELEASE : LATCH_RETURN, OUTER);
    }
    if (cylinder_step(&pn->inner_edges, &pn->inner_cylinder_on, t_end)) {
        pn->latch_strokes_inner += pn->inner_cylinder_on;
        event(pn, t_end, pn->inner_cylinder_on ? LATCH_RELEASE : LATCH_RETURN, INNER);
    }
}
