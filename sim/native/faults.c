/* faults.c - faults injected into a walk, inside the engine: the plant's and the firmware's at
 * their time (`ml_faults_tick`, after the plant's step), the inputs' as a filter between the
 * sensors and the firmware (`ml_faults_inputs`). Its oracle: tests/oracle/faults.py Faults.tick
 * and Faults.inputs, operation for operation (its module text says what each fault does);
 * the UART's act on the byte stream in Python (sim/loop/native.py), the chain's wear at the
 * heel strikes the tracker finds there. */
#include <math.h>

#include "native.h"
#include "signals.h"

static const int64_t FOOT_BIT[2] = {IN_OUTER, IN_INNER};

static void start(ml_loop *m, ml_fault *f)
{
    if (f->caller_starts) {
        return;                   /* done by the caller before this step (ml_faults_caller_due) */
    }
    switch (f->kind) {
    case ML_F_VALVE_STUCK_OPEN:
        m->valves.stuck_on |= f->which;
        break;
    case ML_F_VALVE_STUCK_SHUT:
        m->valves.keep &= ~f->which;
        break;
    case ML_F_PUSH: {
        /* body.apply_impulse_at_world_point((j, 0), body.local_to_world(body.center_of_gravity)) */
        void *body = m->bodies[0];
        ml_vect j = {f->value, 0.0};
        ml_vect at = m->cp.body_local_to_world(body, m->cp.body_center_of_gravity(body));
        m->cp.body_apply_impulse_at_world_point(body, j, at);
        ml_loop_read_bodies(m);
        break;
    }
    case ML_F_BROWNOUT:
        m->faults.fw_reset(m->faults.fw_stored, 0);
        break;
    default:
        break;
    }
}

static void during(ml_loop *m, const ml_fault *f, double t_s)
{
    if (f->kind == ML_F_CANISTER_EMPTY) {
        ml_pneumatics_set_supply(&m->pn, 0.0);
    } else if (f->kind == ML_F_SUPPLY_DRIFT) {
        double mpa = m->faults.supply_mpa + f->value * (t_s - f->at_s);
        ml_pneumatics_set_supply(&m->pn, mpa > 0.0 ? mpa : 0.0);     /* max(0.0, mpa) */
    }
}

/* whether a fault the caller starts is due in the next step: its time is the step's, t + dt */
int ml_faults_caller_due(const ml_loop *m)
{
    const ml_faults *fs = &m->faults;
    for (int64_t i = 0; i < fs->n; i++) {
        const ml_fault *f = &fs->item[i];
        if (f->caller_starts && !f->caller_started && !f->on && m->t_s + m->dt_s >= f->at_s) {
            return 1;
        }
    }
    return 0;
}

void ml_faults_tick(ml_loop *m)
{
    ml_faults *fs = &m->faults;
    double t = m->t_s;
    for (int64_t i = 0; i < fs->n; i++) {
        ml_fault *f = &fs->item[i];
        if (!f->on && t >= f->at_s) {
            f->on = 1;
            start(m, f);
        }
        if (f->on) {
            during(m, f, t);
        }
    }
    if (m->k % fs->poll_steps == 0) {
        /* whether the firmware noticed: a fault code, or its FAULT state */
        uint32_t status = fs->fw_status();
        int64_t code = (status >> 16) & 0xFF, state = (status >> 8) & 0xFF;
        for (int64_t i = 0; i < fs->n; i++) {
            ml_fault *f = &fs->item[i];
            if (f->on && !f->detected && (code != fs->fault_none || state == fs->state_fault)) {
                f->detected = 1;
                f->detected_s = t - f->at_s;
                f->fault_code = code;
                f->state_after = state;
            }
        }
    }
}

static int64_t set_bit(int64_t inputs, int64_t bit, int on)
{
    return on ? (inputs | bit) : (inputs & ~bit);
}

void ml_faults_inputs(ml_faults *fs, double t_s, int64_t *inputs, uint8_t *pins, int64_t n_pins,
                      int64_t *adc)
{
    for (int64_t i = 0; i < fs->n; i++) {
        const ml_fault *f = &fs->item[i];
        if (!f->on) {
            continue;
        }
        int64_t bit = f->kind <= ML_F_SWITCH_BOUNCE ? FOOT_BIT[f->which] : 0;
        switch (f->kind) {
        case ML_F_SWITCH_STUCK_OPEN:
            *inputs &= ~bit;
            break;
        case ML_F_SWITCH_STUCK_CLOSED:
            *inputs |= bit;
            break;
        case ML_F_SWITCH_CHATTER:      /* Python's % of positive floats is fmod */
            *inputs = set_bit(*inputs, bit, fmod((t_s - f->at_s) * 2.0 * f->value, 2.0) < 1.0);
            break;
        case ML_F_SWITCH_BOUNCE: {     /* bounces for `ms` after every change of the level */
            int64_t foot = f->which, level = *inputs & bit;
            if (fs->last_level_set[foot] && level != fs->last_level[foot]) {
                fs->bounce_until_s[foot] = t_s + f->value * 1e-3;
            }
            fs->last_level[foot] = level;
            fs->last_level_set[foot] = 1;
            if (t_s < fs->bounce_until_s[foot]) {
                *inputs = set_bit(*inputs, bit, fs->levels.values[fs->levels.next++] != 0.0);
            }
            break;
        }
        case ML_F_ENCODER_DEAD: {      /* the wire breaks: A and B keep their level */
            int64_t e = f->which;
            uint8_t mask = (uint8_t)(3u << (2 * e));
            if (!fs->enc_frozen[e]) {
                fs->enc_frozen[e] = 1;
                fs->enc_level[e] = pins[0] & mask;
            }
            for (int64_t j = 0; j < n_pins; j++) {
                pins[j] = (uint8_t)((pins[j] & ~mask) | fs->enc_level[e]);
            }
            break;
        }
        case ML_F_ENCODER_NOISE:       /* channel A flipped on a fast tick with probability p */
            for (int64_t j = 0; j < n_pins; j++) {
                if (fs->noise.values[fs->noise.next++] < f->value) {
                    pins[j] ^= (uint8_t)(1u << (2 * f->which));
                }
            }
            break;
        case ML_F_GYRO_STUCK:
            if (!fs->frozen_adc_set) {
                fs->frozen_adc_set = 1;
                fs->frozen_adc = *adc;
            }
            *adc = fs->frozen_adc;
            break;
        case ML_F_GYRO_BIAS: {         /* int(round(adc + offset)): ties to even, as nearbyint */
            int64_t code = (int64_t)nearbyint((double)*adc + f->value);
            code = code > 0 ? code : 0;
            *adc = code < fs->adc_max_code ? code : fs->adc_max_code;
            break;
        }
        case ML_F_GYRO_SATURATE:
            *adc = fs->adc_max_code;
            break;
        default:
            break;
        }
    }
}
