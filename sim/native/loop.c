/* loop.c - one physics step wired as sim/loop/cosim.py's diagram draws it: plant (force
 * elements, pneumatics, pymunk's own Chipmunk step, the bodies read back, latches), sensors,
 * the firmware's fast ticks, valves, the truth row, the UART, the watch. `ml_loop_run`
 * repeats it until the caller has something to do; `ml_plant_step` is the plant's part alone
 * (sim/plant/robot.py Robot.step). */
#define _POSIX_C_SOURCE 199309L   /* clock_gettime */
#include <time.h>

#include "native.h"
#include "signals.h"

enum {                            /* sim/plant/robot.py STATE_FIELDS */
    BODY_A, BODY_X, BODY_Y, BODY_W, OUTER_THIGH_A, OUTER_THIGH_W, INNER_THIGH_A, INNER_THIGH_W,
    OUTER_SHANK_A, OUTER_SHANK_X, OUTER_SHANK_Y, OUTER_SHANK_W, INNER_SHANK_A, INNER_SHANK_X,
    INNER_SHANK_Y, INNER_SHANK_W
};
enum { BODY, OUTER_THIGH, INNER_THIGH, OUTER_SHANK, INNER_SHANK };

#define UART_ROOM 65536           /* free UART buffer a step needs before it starts */

void ml_loop_post_solve(void *arbiter, void *space, void *sink)
{
    /* Robot._post_solve: a foot's contact impulse, summed over its arbiters in the step */
    const ml_impulse_sink *s = sink;
    ml_vect imp = s->loop->cp.arbiter_total_impulse(arbiter);
    ml_vect n = s->loop->cp.arbiter_normal(arbiter);
    double along = imp.x * n.x + imp.y * n.y;
    s->loop->impulse[s->foot] += along < 0.0 ? -along : along;
    (void)space;
}

/* Robot.sync: every body's angle, rate and (hip, knees) position */
void ml_loop_read_bodies(ml_loop *m)
{
    const ml_chipmunk *cp = &m->cp;
    void *const *b = m->bodies;
    double *st = m->state;
    ml_vect pb = cp->body_position(b[BODY]), pos = cp->body_position(b[OUTER_SHANK]),
            pis = cp->body_position(b[INNER_SHANK]);
    st[BODY_A] = cp->body_angle(b[BODY]);
    st[BODY_X] = pb.x;
    st[BODY_Y] = pb.y;
    st[BODY_W] = cp->body_angular_velocity(b[BODY]);
    st[OUTER_THIGH_A] = cp->body_angle(b[OUTER_THIGH]);
    st[OUTER_THIGH_W] = cp->body_angular_velocity(b[OUTER_THIGH]);
    st[INNER_THIGH_A] = cp->body_angle(b[INNER_THIGH]);
    st[INNER_THIGH_W] = cp->body_angular_velocity(b[INNER_THIGH]);
    st[OUTER_SHANK_A] = cp->body_angle(b[OUTER_SHANK]);
    st[OUTER_SHANK_X] = pos.x;
    st[OUTER_SHANK_Y] = pos.y;
    st[OUTER_SHANK_W] = cp->body_angular_velocity(b[OUTER_SHANK]);
    st[INNER_SHANK_A] = cp->body_angle(b[INNER_SHANK]);
    st[INNER_SHANK_X] = pis.x;
    st[INNER_SHANK_Y] = pis.y;
    st[INNER_SHANK_W] = cp->body_angular_velocity(b[INNER_SHANK]);
}

/* a knee latch: released while its cylinder is pressurised, catches at full extension with
 * its play (sim/plant/knee.py) */
static void latch(ml_loop *m, int64_t *latched, int64_t cylinder_on, double flexion_rad, void *knee)
{
    if (*latched) {
        if (cylinder_on) {
            m->cp.rotary_limit_set_min(knee, -m->max_flexion_rad);
            *latched = 0;
        }
    } else if (!cylinder_on && flexion_rad < m->latch_catches_below_rad) {
        m->cp.rotary_limit_set_min(knee, -m->latch_play_rad);
        *latched = 1;
    }
}

/* the plant's step: force elements, pneumatics, one Chipmunk step, the bodies read back, latches */
void ml_plant_step(ml_loop *m)
{
    double *st = m->state;
    double pa = st[BODY_A], pv = st[BODY_W], oa = st[OUTER_THIGH_A], ov = st[OUTER_THIGH_W],
           ia = st[INNER_THIGH_A], iv = st[INNER_THIGH_W];
    ml_pneumatics_step(&m->pn, m->dt_s, m->t_s);
    double tm = m->muscle.on ? ml_muscle_torque_nm(&m->muscle, oa - pa, ov - pv,
                                                   m->pn.p_front_mpa, m->pn.p_back_mpa) : 0.0;
    double tc = m->chain.on ? ml_chain_torque_nm(&m->chain, oa + ia - 2.0 * pa,
                                                 ov + iv - 2.0 * pv) : 0.0;
    m->cp.body_set_torque(m->bodies[OUTER_THIGH], tm - tc);
    m->cp.body_set_torque(m->bodies[INNER_THIGH], -tc);
    m->cp.body_set_torque(m->bodies[BODY], 2.0 * tc - tm);
    m->muscle_torque_nm = tm;
    m->chain_torque_nm = tc;
    m->impulse[0] = m->impulse[1] = 0.0;
    if (m->time_space_step) {
        struct timespec t0, t1;
        /* the monotonic clock (read without a system call), against the walk's wall clock */
        clock_gettime(CLOCK_MONOTONIC, &t0);
        m->cp.space_step(m->space, m->dt_s);
        clock_gettime(CLOCK_MONOTONIC, &t1);
        m->space_step_s += (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);
    } else {
        m->cp.space_step(m->space, m->dt_s);
    }
    m->t_s += m->dt_s;
    m->forces_n[0] = m->impulse[0] / m->dt_s;
    m->forces_n[1] = m->impulse[1] / m->dt_s;
    ml_loop_read_bodies(m);
    latch(m, &m->outer_latched, m->pn.outer_cylinder_on, st[OUTER_THIGH_A] - st[OUTER_SHANK_A],
          m->knees[0]);
    latch(m, &m->inner_latched, m->pn.inner_cylinder_on, st[INNER_THIGH_A] - st[INNER_SHANK_A],
          m->knees[1]);
}

/* Sensors.read: the switch byte, the step's encoder pin bytes, the gyro's ADC code */
static void read_sensors(ml_loop *m, uint8_t *pins)
{
    const double *st = m->state;
    double t = m->t_s;
    m->inputs = (ml_switch_update(&m->switches[0], m->forces_n[0], t) ? IN_OUTER : 0)
              | (ml_switch_update(&m->switches[1], m->forces_n[1], t) ? IN_INNER : 0)
              | (m->k <= m->start_steps ? IN_START : 0);
    double oa = st[OUTER_THIGH_A], ia = st[INNER_THIGH_A];
    double angles[3] = {oa - ia, ia - st[INNER_SHANK_A], oa - st[OUTER_SHANK_A]};
    ml_encoders_pins(&m->enc, angles, pins);
    m->adc = ml_gyro_update(&m->gyro, -st[BODY_W]);
}

/* the truth row: Robot.truth_row() and the loop's part (sim/loop/trace.py RAW_FIELDS) */
static void record(ml_loop *m)
{
    double *row = m->rows + m->n_rows * ML_RAW_FIELDS;
    int i = 0;
    row[i++] = m->t_s;
    for (int f = 0; f < ML_STATE_FIELDS; f++) {
        row[i++] = m->state[f];
    }
    row[i++] = m->forces_n[0];
    row[i++] = m->forces_n[1];
    row[i++] = m->pn.p_front_mpa;
    row[i++] = m->pn.p_back_mpa;
    row[i++] = (double)m->outer_latched;
    row[i++] = (double)m->inner_latched;
    row[i++] = (double)m->valves.applied;
    row[i++] = (double)(m->status & 0xFF);
    row[i++] = (double)m->inputs;
    row[i++] = (double)m->adc;
    for (int j = 0; j < 3; j++) {
        row[i++] = (double)m->enc.counts[j];
    }
    row[i++] = (double)((m->status >> 8) & 0xFF);
    m->n_rows++;
}

/* StepTracker.watch: whether the tracker could change anything on this row */
static int watch_fires(ml_loop *m)
{
    int fire = m->every_step != 0;
    for (int f = 0; f < 2; f++) {
        int64_t now = m->forces_n[f] > m->contact_force_n;
        fire |= now != m->in_contact[f];
        m->in_contact[f] = now;
    }
    /* the hip above the floor's highest point: never higher than above the floor below it */
    if (m->fall_armed && m->state[BODY_Y] - m->floor_top_m < m->fall_hip_height_m) {
        fire = 1;
    }
    if (m->stall_armed && m->t_s - m->last_event_s > m->stall_timeout_s) {
        fire = 1;
    }
    return fire;
}

/* the gas account's step: meter the plant's last step */
void ml_plant_gas_step(ml_loop *m)
{
    const double *st = m->state;
    ml_gas_after_step(&m->gas, &m->pn, &m->muscle, st[OUTER_THIGH_A] - st[BODY_A],
                      st[OUTER_THIGH_W] - st[BODY_W], m->dt_s);
}

/* the gas account's step, and its row beside the truth row just recorded */
static void account_gas(ml_loop *m)
{
    const ml_gas *g = &m->gas;
    ml_plant_gas_step(m);
    double *row = g->rows + (m->n_rows - 1) * 4;
    row[0] = g->drawn_kg;
    row[1] = g->exergy_j;
    row[2] = g->muscle_work_j;
    row[3] = g->delivered_pa;
}

static int short_of(const ml_draws *d)
{
    return d->n - d->next < d->need;
}

static int needs_refill(const ml_loop *m)
{
    if (short_of(&m->gyro.noise) || short_of(&m->switches[0].levels)
        || short_of(&m->switches[1].levels) || short_of(&m->valves.delays)
        || short_of(&m->faults.levels) || short_of(&m->faults.noise)) {
        return 1;
    }
    return m->pn.event_cap - m->pn.events < ML_EVENTS_PER_STEP || m->n_rows >= m->row_cap
        || m->uart_cap - m->uart_len < UART_ROOM;
}

/* one physics step (the body of Cosim.run's loop); returns why the caller is needed now */
static uint32_t step(ml_loop *m)
{
    uint8_t pins[ML_MAX_TICKS];
    uint32_t why = 0;
    m->k++;
    ml_plant_step(m);                                        /* plant: force elements + pymunk */
    if (m->faults.n) {
        ml_faults_tick(m);                                   /* faults due now act */
    }
    read_sensors(m, pins);                                   /* sensors -> firmware inputs */
    if (m->faults.n) {                                       /* as the faults leave them */
        ml_faults_inputs(&m->faults, m->t_s, &m->inputs, pins, m->enc.ticks, &m->adc);
    }
    m->status = m->fw_step_pins(pins, (uint32_t)m->enc.ticks, (uint32_t)m->inputs,
                                (uint32_t)m->adc);           /* firmware: the step's fast ticks */
    if (ml_valves_apply(&m->valves, &m->pn, m->status, m->k, m->t_s) < 0) {
        return ML_ERROR;                                     /* its valves back to the plant */
    }
    record(m);                                               /* the truth row */
    if (m->gas.on) {
        account_gas(m);                                      /* the gas account (an observer) */
    }
    if (m->dissipation.on) {
        ml_dissipation_after_step(m);                        /* the dissipation account (one too) */
    }
    if (m->k % m->uart_steps == 0) {
        uint32_t n = m->fw_read_uart(m->uart + m->uart_len, (uint32_t)(m->uart_cap - m->uart_len));
        m->uart_len += n;
        if (n && m->uart_each_read) {
            why |= ML_UART;
        }
    }
    if (watch_fires(m)) {
        why |= ML_WATCH;
    }
    return why;
}

uint32_t ml_loop_run(ml_loop *m)
{
    for (int f = 0; f < 2; f++) {        /* the feet's post-solve callbacks' user data */
        m->sinks[f].loop = m;
        m->sinks[f].foot = f;
    }
    while (m->k < m->k_limit) {
        if (needs_refill(m)) {
            return ML_REFILL;
        }
        if (m->faults.n && ml_faults_caller_due(m)) {
            return ML_INSTANT;
        }
        uint32_t why = step(m);
        if (why) {
            return why | (m->k >= m->k_limit ? ML_LIMIT : 0u);
        }
    }
    return ML_LIMIT;
}

uint64_t ml_loop_size(void)
{
    return sizeof(ml_loop);
}
