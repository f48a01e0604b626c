/* gas.c - the gas and energy account of a walk (the model: sim/plant/gas.py's and
 * sim/plant/energy.py's module texts; its oracle: tests/oracle/gas.py, energy.py). */
#include <math.h>

#include "native.h"
#include "signals.h"

enum { BIT_FRONT, BIT_BACK, BIT_LATCH_OUTER, BIT_LATCH_INNER, N_VALVES };

/* the canister's pressure and what the second stage delivers */
void ml_gas_refresh(ml_gas *g)
{
    if (g->saturated && g->co2_left_kg > g->liquid_gone_below_kg) {
        return;                       /* liquid left: every pressure as it was */
    }
    double vapour_pa = g->co2_left_kg * g->rt_j_per_kg / g->canister_volume_m3;
    g->canister_pa = vapour_pa < g->saturation_pa ? vapour_pa : g->saturation_pa;
    double stage1 = g->canister_pa < g->stage1_pa ? g->canister_pa : g->stage1_pa;
    g->delivered_pa = stage1 < g->stage2_pa ? stage1 : g->stage2_pa;
    g->saturated = g->canister_pa >= g->saturation_pa;
}

/* take mass_kg of CO2 (or what is left), booked with the exergy of its expansion from the
 * delivered to the relief pressure; returns the mass taken */
double ml_gas_draw(ml_gas *g, double mass_kg)
{
    if (mass_kg <= 0.0) {
        return 0.0;
    }
    double taken = g->co2_left_kg < mass_kg ? g->co2_left_kg : mass_kg;
    double exergy_j = 0.0;
    if (!(taken <= 0.0 || g->delivered_pa <= g->relief_pa)) {
        exergy_j = taken * g->r_j_per_kg_k * g->temperature_k * log(g->delivered_pa / g->relief_pa);
    }
    g->exergy_j += exergy_j;
    g->co2_left_kg -= taken;
    g->drawn_kg += taken;
    ml_gas_refresh(g);
    return taken;
}

/* one muscle line: while its valve is open it draws the rise of its gas content */
static double line(ml_gas *g, int side, int64_t open, double pressure_pa, double contraction)
{
    double got = 0.0;
    double s = 1.0 - contraction;
    s = s < g->s_min ? g->s_min : (s > 1.0 ? 1.0 : s);
    double gas = pressure_pa * (g->a * s * (1.0 - s * s * g->c2) + g->d);
    if (open && gas > g->line_gas_kg[side]) {
        got = ml_gas_draw(g, gas - g->line_gas_kg[side]);
        g->drawn_by_valve_kg[side == 0 ? BIT_FRONT : BIT_BACK] += got;
    }
    g->line_gas_kg[side] = gas;
    return got;
}

/* one pneumatics step of the account (sim/plant/gas.py GasSystem.update); returns the CO2
 * drawn in it, kg */
double ml_gas_update(ml_gas *g, int64_t valves, double front_pa, double back_pa,
                     double front_contraction, double back_contraction)
{
    double drawn = 0.0;
    int64_t rising = valves & ~g->valves;
    g->valves = valves;
    if (rising) {
        for (int bit = 0; bit < N_VALVES; bit++) {
            if (rising >> bit & 1) {
                g->switch_on_counts[bit] += 1;
            }
        }
        for (int bit = BIT_LATCH_OUTER; bit <= BIT_LATCH_INNER; bit++) {
            if (rising >> bit & 1) {
                double got = ml_gas_draw(g, g->stroke_kg_per_pa * g->delivered_pa);
                g->drawn_by_valve_kg[bit] += got;
                drawn += got;
            }
        }
    }
    drawn += line(g, 0, valves & VALVE_FRONT, front_pa, front_contraction);
    drawn += line(g, 1, valves & VALVE_BACK, back_pa, back_contraction);
    return drawn;
}

/* EnergyLedger.add_muscle_power */
static void book(ml_gas *g, double power_w, double dt_s)
{
    g->muscle_work_j += power_w * dt_s;
    if (power_w > 0.0) {
        g->muscle_positive_work_j += power_w * dt_s;
    }
}

void ml_gas_after_step(ml_gas *g, ml_pneumatics *pn, const ml_muscle *mu, double alpha_rad,
                       double rate_rad_s, double dt_s)
{
    double pf = pn->p_front_mpa, pb = pn->p_back_mpa;
    double r = mu->arm_m, lim = mu->limit_rad, length = g->muscle_extended_length_m;
    double cf = r * (alpha_rad + lim) / length, cb = r * (lim - alpha_rad) / length;
    ml_gas_update(g, pn->valves, pf * g->pa_per_mpa, pb * g->pa_per_mpa, cf, cb);
    /* FRONT shortens at arm x rate, BACK at minus that (sim/plant/muscle.py geometry) */
    double v = r * rate_rad_s;
    double ff = ml_muscle_force_n(mu, mu->preload_m - r * alpha_rad, -v, pf);
    double fb = ml_muscle_force_n(mu, mu->preload_m + r * alpha_rad, v, pb);
    book(g, ff * v, dt_s);
    book(g, -fb * v, dt_s);
    if (g->co2_left_kg < g->fails_below_kg) {
        /* PlantEnergyMeter._feed_supply and Pneumatics.set_supply_mpa */
        double delivered_mpa = g->delivered_pa / g->pa_per_mpa;
        if (delivered_mpa != g->supply_mpa) {
            g->supply_mpa = delivered_mpa;
            ml_pneumatics_set_supply(pn, delivered_mpa);
        }
    }
}
