/* dissipation.c - where the walker's mechanical energy goes, booked every physics step (the
 * account of sim/plant/dissipation.py's module text; its oracle: tests/oracle/dissipation.py),
 * and the plant's mechanical energy (Robot.energy_j). */
#include <math.h>

#include "native.h"

enum { MUSCLE_WORK, HEEL_STRIKE_LOSS, KNEE_STOP_LOSS, KNEE_FRICTION_LOSS, CHAIN_DAMPING_LOSS,
       ROLLING_LOSS };
enum {                            /* sim/plant/robot.py STATE_FIELDS */
    BODY_A = 0, OUTER_THIGH_A = 4, INNER_THIGH_A = 6, OUTER_SHANK_A = 8, INNER_SHANK_A = 12
};
static const int THIGH_A[2] = {OUTER_THIGH_A, INNER_THIGH_A}, SHANK_A[2] = {OUTER_SHANK_A, INNER_SHANK_A};

/* Robot.energy_j: kinetic + gravitational energy of the five bodies + the chains' elastic */
static double energy_j(const ml_loop *m, double chain_energy_j)
{
    const ml_dissipation *d = &m->dissipation;
    double e = 0.0;
    for (int b = 0; b < 5; b++) {
        const void *body = m->bodies[b];
        ml_vect v = m->cp.body_velocity(body);
        double w = m->cp.body_angular_velocity(body);
        e += 0.5 * d->mass_kg[b] * (v.x * v.x + v.y * v.y) + 0.5 * d->moment_kg_m2[b] * pow(w, 2.0);
        e += d->mass_kg[b] * d->gravity_m_s2
           * m->cp.body_local_to_world(body, m->cp.body_center_of_gravity(body)).y;
    }
    if (m->chain.on) {
        e += chain_energy_j;
    }
    return e;
}

/* the plant's mechanical energy now (sim/plant/robot.py Robot.energy_j) */
double ml_plant_energy_j(const ml_loop *m)
{
    const double *st = m->state;
    return energy_j(m, m->chain.on
                    ? ml_chain_energy_j(&m->chain, st[OUTER_THIGH_A] + st[INNER_THIGH_A] - 2.0 * st[BODY_A])
                    : 0.0);
}

/* the account's state after a step */
static ml_account_state account_state(const ml_loop *m)
{
    ml_account_state s;
    s.body_rad = m->state[BODY_A];
    s.outer_rad = m->state[OUTER_THIGH_A];
    s.inner_rad = m->state[INNER_THIGH_A];
    s.chain_energy_j = m->chain.on
        ? ml_chain_energy_j(&m->chain, s.outer_rad + s.inner_rad - 2.0 * s.body_rad) : 0.0;
    s.energy_j = energy_j(m, s.chain_energy_j);
    s.foot_forces_n[0] = m->forces_n[0];
    s.foot_forces_n[1] = m->forces_n[1];
    for (int j = 0; j < 2; j++) {
        s.knee_rad[j] = m->state[SHANK_A[j]] - m->state[THIGH_A[j]];
    }
    return s;
}

/* the account from the plant's state now (before the walk's first step) */
void ml_dissipation_start(ml_loop *m)
{
    m->dissipation.prev = account_state(m);
    m->dissipation.strike_left = m->dissipation.knee_left = 0;
    for (int f = 0; f < 2; f++) {
        m->dissipation.away[f] = -m->dissipation.prev.knee_rad[f] > m->dissipation.left_stop_flexion_rad;
    }
}

/* What knee j's friction and damping took in the step (D_knee of sim/plant/dissipation.py's
 * module text): each constraint's impulse of the step (on the shank, minus it on the thigh)
 * times the relative rate the positions moved with in it, d_knee_rad / dt. Paired with the
 * rate after the solve instead, the hung knee's account leaves 0.6 % of the book unexplained
 * against 0.13 % (tests/test_plant_dissipation.py). A motor's accumulated impulse is the one of
 * the step because the step is fixed (Chipmunk starts it from the last step's times the ratio
 * of the steps); the damper's starts from 0 every step. */
static double knee_friction_loss_j(const ml_loop *m, int j, double d_knee_rad)
{
    double loss = 0.0;
    if (m->knee_friction[j]) {
        /* Chipmunk gives a motor's impulse without its sign. The brake's opposes the motion of
         * the step; the rate the solve leaves is no guide when the knee hits its stop in the
         * step (the stop's joint, solved first, leaves it ~0 of either sign). The motion is a
         * wrong guide only where the knee turns back in the step, and then it moves ~0. */
        loss += m->cp.constraint_impulse(m->knee_friction[j]) * fabs(d_knee_rad) / m->dt_s;
    }
    if (m->knee_damping[j]) {
        loss -= m->cp.constraint_impulse(m->knee_damping[j]) * d_knee_rad / m->dt_s;
    }
    return loss;
}

void ml_dissipation_after_step(ml_loop *m)
{
    ml_dissipation *d = &m->dissipation;
    const ml_account_state *prev = &d->prev;
    ml_account_state now = account_state(m);
    /* the torques the plant held over this step, times the angles they turned through */
    double d_p = now.body_rad - prev->body_rad, d_o = now.outer_rad - prev->outer_rad,
           d_i = now.inner_rad - prev->inner_rad;
    double w_muscle = m->muscle_torque_nm * (d_o - d_p);
    double w_chain = -m->chain_torque_nm * (d_o + d_i - 2.0 * d_p);
    double chain_loss = -(w_chain + (now.chain_energy_j - prev->chain_energy_j));
    double knee_loss = knee_friction_loss_j(m, 0, now.knee_rad[0] - prev->knee_rad[0])
                     + knee_friction_loss_j(m, 1, now.knee_rad[1] - prev->knee_rad[1]);
    double loss = w_muscle - chain_loss - knee_loss - (now.energy_j - prev->energy_j);
    int struck = 0, caught = 0;
    for (int f = 0; f < 2; f++) {
        d->struck[f] = prev->foot_forces_n[f] < d->contact_force_n
                    && d->contact_force_n <= now.foot_forces_n[f];
        double flexion_rad = -now.knee_rad[f];
        d->away[f] |= flexion_rad > d->left_stop_flexion_rad;
        d->caught[f] = d->away[f] && flexion_rad < d->stop_flexion_rad;
        d->away[f] &= !d->caught[f];
        struck |= (int)d->struck[f];
        caught |= (int)d->caught[f];
    }
    if (struck) {
        d->strike_left = d->strike_window_steps;
    }
    if (caught) {
        d->knee_left = d->knee_window_steps;
    }
    if (d->strike_left > 0) {
        d->strike_left--;
        d->totals_j[HEEL_STRIKE_LOSS] += loss;
    } else if (d->knee_left > 0) {
        d->knee_left--;
        d->totals_j[KNEE_STOP_LOSS] += loss;
    } else {
        d->totals_j[ROLLING_LOSS] += loss;
    }
    d->totals_j[MUSCLE_WORK] += w_muscle;
    d->totals_j[CHAIN_DAMPING_LOSS] += chain_loss;
    d->totals_j[KNEE_FRICTION_LOSS] += knee_loss;
    d->prev = now;
}
