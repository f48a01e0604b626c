/* native.h - the engine: the walk's state and its per-step physics, in C (docs/architecture.md,
 * "The native loop").
 *
 * One `ml_loop` holds the walk's whole state, the way MuJoCo's mjData does: Chipmunk's
 * handles (pymunk's own space, bodies and knee joints, and Chipmunk's functions out of
 * pymunk's library), the force elements, the pneumatics, the sensors, the valve path, the
 * firmware's entry points (the host library's or the PIC shim's), the faults, the gas and
 * dissipation accounts when the walk keeps them, the truth rows, and the "watch": the
 * conditions under which the Python side (the gait tracker, the stop rule, the progress bar)
 * has something to do. `ml_loop_run` walks until one of those comes up and says which;
 * `ml_plant_step` steps the plant alone.
 *
 * The struct is the one home of that state: the Python objects (sim/plant/robot.py Robot,
 * Pneumatics, the sensors, Valves, Faults, the accounts) write their parameters and initial
 * state into it once, when the walk is built, and read the state back through views; they
 * hand it blocks of random numbers and drain its event, row and UART buffers. Their per-step
 * oracles are in tests/oracle/ (tests/test_native_parts.py). This header is the one
 * declaration of the struct: sim/plant/engine.py hands it to cffi, which reads the layout
 * from it (so keep it plain C declarations and `#define ML_NAME NUMBER` constants), and
 * checks `ml_loop_size` against it at load.
 */
#ifndef MAXLOOP_NATIVE_H
#define MAXLOOP_NATIVE_H

#include <stdint.h>

#define ML_STATE_FIELDS 16     /* sim/plant/robot.py STATE_FIELDS */
#define ML_RAW_FIELDS 31       /* sim/loop/trace.py RAW_FIELDS: the plant's row + the loop's */
#define ML_MAX_TICKS 64        /* firmware fast ticks per physics step */
#define ML_MAX_PENDING 128     /* valve edges in flight through the solenoids' jitter */
#define ML_EVENTS_PER_STEP 6   /* pneumatics events one step can add (4 edges, 2 strokes) */
#define ML_MAX_FAULTS 16       /* faults injected into one walk */
#define ML_MAX_LATCH_EDGES 64  /* valve edges in flight to one latch cylinder (delay / dt + 1) */

/* why ml_loop_run returned (bits; several at once) */
#define ML_LIMIT 0x01u         /* k reached k_limit */
#define ML_WATCH 0x02u         /* the gait tracker has something to look at in the last row */
#define ML_UART 0x04u          /* UART bytes arrived and the caller wants each read */
#define ML_REFILL 0x08u        /* a random block, the event, row or UART buffer needs the caller */
#define ML_INSTANT 0x10u       /* a fault the caller starts is due in the next step (before it) */
#define ML_ERROR 0x80u         /* more valve edges in flight than ML_MAX_PENDING */

typedef struct { double x, y; } ml_vect;

/* Chipmunk's functions, taken from pymunk's library (sim/plant/robot.py). */
typedef struct {
    void (*space_step)(void *space, double dt);
    double (*body_angle)(const void *body);
    ml_vect (*body_position)(const void *body);
    double (*body_angular_velocity)(const void *body);
    void (*body_set_torque)(void *body, double torque);
    void (*rotary_limit_set_min)(void *joint, double min);
    ml_vect (*arbiter_total_impulse)(const void *arbiter);
    ml_vect (*arbiter_normal)(const void *arbiter);
    void (*body_apply_impulse_at_world_point)(void *body, ml_vect impulse, ml_vect point);
    ml_vect (*body_local_to_world)(const void *body, ml_vect v);
    ml_vect (*body_center_of_gravity)(const void *body);
    ml_vect (*body_velocity)(const void *body);
    double (*constraint_impulse)(const void *constraint);   /* a SimpleMotor's is |impulse| */
} ml_chipmunk;

/* A block of random numbers drawn in Python from the stream that owns them (sim/plant/blocks.py
 * Draws), used in order; a step takes at most `need` of them. */
typedef struct {
    const double *values;
    int64_t n, next, need;
} ml_draws;

typedef struct {                  /* sim/plant/muscle.py MuscleModel */
    double arm_m, limit_rad, stiffness_per_mpa_n_m, end_stiffness_n_m, preload_m,
           end_damping_n_s_m, force_zero_mpa;
    int64_t on;
} ml_muscle;

typedef struct {                  /* sim/plant/chain.py ChainLinkage */
    double stiffness_nm_rad, damping_nms_rad, half_slack_rad;
    int64_t on;
} ml_chain;

typedef struct {                  /* a latch cylinder's valve edges in flight (oracle: tests/oracle/latch_cylinder.py) */
    double due_t[ML_MAX_LATCH_EDGES];
    int64_t level[ML_MAX_LATCH_EDGES];
    int64_t pending;              /* oldest first */
} ml_cylinder_edges;

typedef struct {                  /* sim/plant/pneumatics.py Pneumatics */
    double supply_mpa, relief_mpa, gain, delay_s;
    double target_front, target_back, p_front_mpa, p_back_mpa;
    ml_cylinder_edges outer_edges, inner_edges;
    int64_t valves, outer_cylinder_on, inner_cylinder_on;
    int64_t fills_front, fills_back, latch_strokes_outer, latch_strokes_inner;
    double *event_t;              /* events since the last drain: time, kind * 4 + which */
    int64_t *event_code;
    int64_t events, event_cap;
} ml_pneumatics;

typedef struct {                  /* sim/plant/sensors/foot_switch.py FootSwitch */
    double close_force_n, open_force_n, bounce_s, bounce_until_s;
    int64_t settled, closed;
    ml_draws levels;              /* rng.integers(2) draws, as 0.0 / 1.0 */
} ml_switch;

typedef struct {                  /* sim/plant/sensors/encoder.py QuadratureEncoders */
    double counts_per_rad;
    double x[3];                  /* real-valued counts at the last step */
    int64_t counts[3];            /* their floor */
    int64_t fields[3][4];         /* pin-byte field of each joint by count mod 4 */
    int64_t ticks;
} ml_encoders;

typedef struct {                  /* sim/plant/sensors/gyro.py Gyro */
    double null_v, sensitivity_v_per_rad_s, lo_v, hi_v, scale, volts;
    int64_t top, code;
    ml_draws noise;               /* standard normal * noise_v_rms */
} ml_gyro;

typedef struct {                  /* sim/loop/harness.py Valves and sim/loop/spread.py ValveJitter */
    int64_t mask, applied, stuck_on, keep, start_steps, idle_state;
    int64_t jitter_on, commanded, delivered, pending;
    int64_t due[ML_MAX_PENDING], bit[ML_MAX_PENDING], level[ML_MAX_PENDING];
    int64_t last_due[8], last_due_set[8];
    ml_draws delays;              /* rng.uniform(0, jitter_s / dt_s) draws: an edge's delay, steps */
} ml_valves;

typedef struct {                  /* sim/plant/gas.py Supply, GasSystem; energy.py EnergyLedger, PlantEnergyMeter */
    double r_j_per_kg_k, temperature_k, rt_j_per_kg, canister_volume_m3, saturation_pa,
           stage1_pa, stage2_pa, relief_pa, liquid_gone_below_kg, pa_per_mpa;
    double co2_left_kg, drawn_kg, exergy_j, canister_pa, delivered_pa;
    int64_t saturated;
    double line_gas_kg[2], stroke_kg_per_pa, a, c2, d, s_min, drawn_by_valve_kg[4];
    int64_t valves, switch_on_counts[4];
    double muscle_work_j, muscle_positive_work_j;
    double supply_mpa, fails_below_kg, muscle_extended_length_m;
    int64_t on;
    double *rows;                 /* per truth row: drawn kg, exergy J, muscle work J, delivered Pa */
} ml_gas;

/* the fault kinds, in the order of sim/loop/faults.py FAULT_KINDS (which checks it) */
enum ml_fault_kind {
    ML_F_SWITCH_STUCK_OPEN, ML_F_SWITCH_STUCK_CLOSED, ML_F_SWITCH_CHATTER, ML_F_SWITCH_BOUNCE,
    ML_F_ENCODER_DEAD, ML_F_ENCODER_NOISE, ML_F_GYRO_STUCK, ML_F_GYRO_BIAS, ML_F_GYRO_SATURATE,
    ML_F_VALVE_STUCK_OPEN, ML_F_VALVE_STUCK_SHUT, ML_F_CHAIN_WEAR, ML_F_SUPPLY_DRIFT,
    ML_F_CANISTER_EMPTY, ML_F_UART_CORRUPT, ML_F_UART_CUT, ML_F_BROWNOUT, ML_F_PUSH
};

typedef struct {                  /* one fault (sim/loop/faults.py _Injected) */
    int64_t kind, which;          /* which: the foot (0 outer, 1 inner), encoder index or valve bit */
    double at_s, value;           /* value: hz, ms, p, the gyro's bias in ADC codes, mpa_per_s, j */
    int64_t on, detected, fault_code, state_after;
    double detected_s;            /* after at_s */
    int64_t caller_starts, caller_started;  /* its start is the caller's (the PIC's brown-out) */
} ml_fault;

typedef struct {                  /* sim/loop/faults.py Faults: a filter between the sensors and the firmware */
    int64_t n, poll_steps, fault_none, state_fault, adc_max_code;
    ml_fault item[ML_MAX_FAULTS];
    int64_t frozen_adc, frozen_adc_set, enc_level[4], enc_frozen[4];
    int64_t last_level[2], last_level_set[2];
    double bounce_until_s[2];     /* -1: no bounce yet */
    double supply_mpa;            /* the second stage's pressure before the faults */
    ml_draws levels, noise;       /* switch bounce's levels (0.0 / 1.0), encoder noise's uniforms */
    /* the firmware's reset (a brown-out) and status word, out of the run's host library */
    void (*fw_reset)(const void *stored_params, uint32_t encoder_pins);
    uint32_t (*fw_status)(void);
    const void *fw_stored;        /* the parameter block the firmware resets from */
} ml_faults;

typedef struct {                  /* sim/plant/dissipation.py DissipationObserver's state */
    double body_rad, outer_rad, inner_rad, energy_j, chain_energy_j, foot_forces_n[2];
    double knee_rad[2];           /* (outer, inner) shank angle minus thigh angle */
} ml_account_state;

typedef struct {                  /* sim/plant/dissipation.py DissipationObserver */
    double mass_kg[5], moment_kg_m2[5], gravity_m_s2, contact_force_n;
    /* a knee below stop_flexion_rad is at its stop ([knee] latch_catch_rad); it has left the
     * stop once beyond left_stop_flexion_rad (sim/plant/dissipation.py) */
    double stop_flexion_rad, left_stop_flexion_rad;
    int64_t strike_window_steps, knee_window_steps, on;
    /* totals in the order of its KEYS: muscle work, heel strike, knee stop, knee friction,
     * chain damping, rolling */
    double totals_j[6];
    ml_account_state prev;
    int64_t strike_left, knee_left, struck[2], caught[2], away[2];
} ml_dissipation;

struct ml_loop;
typedef struct {                  /* a foot's post-solve callback's user data */
    struct ml_loop *loop;
    int64_t foot;                 /* 0 outer, 1 inner */
} ml_impulse_sink;

typedef struct ml_loop {
    ml_chipmunk cp;
    void *space, *bodies[5], *knees[2];     /* body, outer/inner thigh, outer/inner shank */
    /* (outer, inner) knee's friction motor and damper (sim/plant/knee.py); NULL: its figure is 0 */
    void *knee_friction[2], *knee_damping[2];
    /* the robot (sim/plant/robot.py Robot) */
    double t_s, dt_s, state[ML_STATE_FIELDS], forces_n[2], impulse[2];
    /* latch_catches_below_rad: a released latch catches below this flexion (sim/plant/knee.py
     * catches_below_rad: the play included) */
    double max_flexion_rad, latch_catches_below_rad, latch_play_rad, muscle_torque_nm, chain_torque_nm;
    ml_impulse_sink sinks[2];
    int64_t outer_latched, inner_latched;
    ml_muscle muscle;
    ml_chain chain;
    ml_pneumatics pn;
    ml_switch switches[2];                  /* outer, inner */
    ml_encoders enc;
    ml_gyro gyro;
    int64_t start_steps;
    ml_valves valves;
    ml_gas gas;                             /* the gas account, when the walk keeps one */
    ml_faults faults;                       /* the walk's faults (n = 0: none) */
    ml_dissipation dissipation;             /* the dissipation account, when the walk keeps one */
    /* the firmware, out of the run's host library */
    uint32_t (*fw_step_pins)(const uint8_t *pins, uint32_t n, uint32_t inputs, uint32_t adc);
    uint32_t (*fw_read_uart)(uint8_t *buf, uint32_t cap);
    int64_t status, inputs, adc;
    /* UART bytes read every uart_steps steps, kept until the caller drains them */
    uint8_t *uart;
    int64_t uart_len, uart_cap, uart_steps, uart_each_read;
    /* truth rows (ML_RAW_FIELDS doubles each) since the caller's last drain */
    double *rows;
    int64_t n_rows, row_cap;
    /* the watch (sim/loop/gait.py StepTracker.watch) */
    double contact_force_n, floor_top_m, fall_hip_height_m, last_event_s, stall_timeout_s;
    int64_t in_contact[2], fall_armed, stall_armed, every_step;
    /* the walk */
    int64_t k, k_limit;
    /* `make bench`: the time spent in Chipmunk's own steps, when asked for */
    int64_t time_space_step;
    double space_step_s;
} ml_loop;

uint32_t ml_loop_run(ml_loop *m);
void ml_loop_post_solve(void *arbiter, void *space, void *impulse_sum);
uint64_t ml_loop_size(void);
void ml_loop_read_bodies(ml_loop *m);
void ml_plant_step(ml_loop *m);
void ml_plant_gas_step(ml_loop *m);
double ml_plant_energy_j(const ml_loop *m);
void ml_dissipation_start(ml_loop *m);
void ml_faults_tick(ml_loop *m);
int ml_faults_caller_due(const ml_loop *m);
void ml_faults_inputs(ml_faults *f, double t_s, int64_t *inputs, uint8_t *pins, int64_t n_pins,
                      int64_t *adc);

/* the parts (their oracles: tests/oracle/) */
double ml_muscle_force_n(const ml_muscle *m, double stretch_m, double stretch_rate_m_s,
                         double pressure_mpa);
double ml_muscle_torque_nm(const ml_muscle *m, double alpha_rad, double alpha_rate_rad_s,
                           double p_front_mpa, double p_back_mpa);
double ml_chain_torque_nm(const ml_chain *c, double e_rad, double e_rate_rad_s);
double ml_chain_energy_j(const ml_chain *c, double e_rad);
void ml_dissipation_after_step(ml_loop *m);
void ml_pneumatics_set_valves(ml_pneumatics *pn, int64_t valves, double t_s);
void ml_pneumatics_step(ml_pneumatics *pn, double dt_s, double t_s);
void ml_pneumatics_set_supply(ml_pneumatics *pn, double supply_mpa);
int64_t ml_switch_update(ml_switch *s, double force_n, double t_s);
void ml_encoders_pins(ml_encoders *e, const double angles_rad[3], uint8_t *pins);
int64_t ml_gyro_update(ml_gyro *g, double rate_rad_s);
void ml_gas_refresh(ml_gas *g);
double ml_gas_draw(ml_gas *g, double mass_kg);
double ml_gas_update(ml_gas *g, int64_t valves, double front_pa, double back_pa,
                     double front_contraction, double back_contraction);
void ml_gas_after_step(ml_gas *g, ml_pneumatics *pn, const ml_muscle *mu, double alpha_rad,
                       double rate_rad_s, double dt_s);
int64_t ml_valves_apply(ml_valves *v, ml_pneumatics *pn, int64_t status, int64_t k, double t_s);

#endif
