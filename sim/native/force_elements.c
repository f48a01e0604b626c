/* force_elements.c - the hip muscles and the bisecting chains as force elements (the module
 * texts of sim/plant/muscle.py and sim/plant/chain.py give the physics). Each expression is
 * its oracle's (tests/oracle/muscle.py, chain.py), in the same order: the same bits. */
#include <math.h>

#include "native.h"

double ml_muscle_force_n(const ml_muscle *m, double stretch_m, double stretch_rate_m_s,
                         double pressure_mpa)
{
    double f = m->stiffness_per_mpa_n_m * (pressure_mpa - m->force_zero_mpa) * stretch_m;
    double over = stretch_m - (m->preload_m + m->arm_m * m->limit_rad);
    if (over > 0.0) {
        f += m->end_stiffness_n_m * over + m->end_damping_n_s_m * stretch_rate_m_s;
    }
    return f > 0.0 ? f : 0.0;
}

double ml_muscle_torque_nm(const ml_muscle *m, double alpha_rad, double alpha_rate_rad_s,
                           double p_front_mpa, double p_back_mpa)
{
    double r = m->arm_m;
    double ff = ml_muscle_force_n(m, m->preload_m - r * alpha_rad, -r * alpha_rate_rad_s, p_front_mpa);
    double fb = ml_muscle_force_n(m, m->preload_m + r * alpha_rad, r * alpha_rate_rad_s, p_back_mpa);
    return r * (ff - fb);
}

double ml_chain_torque_nm(const ml_chain *c, double e_rad, double e_rate_rad_s)
{
    double h = c->half_slack_rad;
    if (e_rad > h) {
        return c->stiffness_nm_rad * (e_rad - h) + c->damping_nms_rad * e_rate_rad_s;
    }
    if (e_rad < -h) {
        return c->stiffness_nm_rad * (e_rad + h) + c->damping_nms_rad * e_rate_rad_s;
    }
    return 0.0;
}

/* ChainLinkage.energy_j: the elastic energy stored in the chains */
double ml_chain_energy_j(const ml_chain *c, double e_rad)
{
    double over = fabs(e_rad) - c->half_slack_rad;
    return over > 0.0 ? 0.5 * c->stiffness_nm_rad * over * over : 0.0;
}
