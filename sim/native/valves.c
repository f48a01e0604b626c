/* valves.c - the valve byte the plant gets: the firmware's, masked, once it has left IDLE or
 * the launch is over, each edge delayed by the solenoids' jitter if there is one. Its oracle:
 * tests/oracle/harness.py Valves.apply and tests/oracle/spread.py ValveJitter.delivered_at. */
#include <math.h>

#include "native.h"

/* ValveJitter.delivered_at; -1 if more edges are in flight than the buffer holds */
static int64_t jitter(ml_valves *v, int64_t commanded, int64_t k)
{
    int64_t changed = commanded ^ v->commanded;
    if (changed) {
        v->commanded = commanded;
        for (int i = 0; (int64_t)1 << i <= changed; i++) {
            int64_t bit = (int64_t)1 << i;
            if (!(changed & bit)) {
                continue;
            }
            /* a draw of rng.uniform(0, jitter_s / dt_s); Python's round() is to nearest, ties
             * to even, as nearbyint in the default rounding mode */
            int64_t due = k + (int64_t)nearbyint(v->delays.values[v->delays.next++]);
            if (v->last_due_set[i] && v->last_due[i] > due) {
                due = v->last_due[i];
            }
            v->last_due[i] = due;
            v->last_due_set[i] = 1;
            if (v->pending >= ML_MAX_PENDING) {
                return -1;
            }
            v->due[v->pending] = due;
            v->bit[v->pending] = bit;
            v->level[v->pending] = commanded & bit;
            v->pending++;
        }
    }
    int64_t kept = 0;
    for (int64_t p = 0; p < v->pending; p++) {
        if (v->due[p] <= k) {
            v->delivered = (v->delivered & ~v->bit[p]) | v->level[p];
        } else {
            v->due[kept] = v->due[p];
            v->bit[kept] = v->bit[p];
            v->level[kept] = v->level[p];
            kept++;
        }
    }
    v->pending = kept;
    return v->delivered;
}

int64_t ml_valves_apply(ml_valves *v, ml_pneumatics *pn, int64_t status, int64_t k, double t_s)
{
    if (((status >> 8) & 0xFF) != v->idle_state || k > v->start_steps) {
        int64_t commanded = status & v->mask;
        if (v->jitter_on) {
            commanded = jitter(v, commanded, k);
            if (commanded < 0) {
                return -1;
            }
        }
        int64_t now = (commanded | v->stuck_on) & v->keep;
        if (now != v->applied) {
            v->applied = now;
            ml_pneumatics_set_valves(pn, now, t_s);
        }
    }
    return v->applied;
}
