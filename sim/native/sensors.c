/* sensors.c - foot switches, quadrature encoders and the gyro with its ADC (the module texts
 * of sim/plant/sensors/ give the models; their oracles: tests/oracle/foot_switch.py,
 * encoder.py, gyro.py, operation for operation). The random draws (switch bounce, gyro
 * noise) come in blocks from the Python streams that own them, used in order. */
#include <math.h>
#include <string.h>

#include "native.h"

int64_t ml_switch_update(ml_switch *s, double force_n, double t_s)
{
    if (s->settled) {
        if (force_n < s->open_force_n) {
            s->settled = 0;
            s->bounce_until_s = t_s + s->bounce_s;
        }
    } else if (force_n > s->close_force_n) {
        s->settled = 1;
        s->bounce_until_s = t_s + s->bounce_s;
    }
    if (t_s < s->bounce_until_s) {
        s->closed = s->levels.values[s->levels.next++] != 0.0;
    } else {
        s->closed = s->settled;
    }
    return s->closed;
}

static int64_t pin_byte(const ml_encoders *e, const int64_t counts[3])
{
    return e->fields[0][counts[0] & 3] | e->fields[1][counts[1] & 3] | e->fields[2][counts[2] & 3];
}

/* The first 0-based tick showing count m on the way from a to b (encoder.py pins_bytes):
 * estimated in closed form, then settled against floor(xa + d (t + 1) / n). */
static int64_t first_tick_up(double xa, double d, int64_t n, int64_t m)
{
    int64_t last = n - 1;
    int64_t t = (int64_t)ceil(((double)m - xa) * (double)n / d) - 1;
    t = t < 0 ? 0 : (t > last ? last : t);
    while (t > 0 && floor(xa + d * (double)t / (double)n) >= (double)m) {
        t--;
    }
    while (t < last && floor(xa + d * (double)(t + 1) / (double)n) < (double)m) {
        t++;
    }
    return t;
}

static int64_t first_tick_down(double xa, double d, int64_t n, int64_t m)
{
    int64_t last = n - 1;
    int64_t t = (int64_t)floor(((double)(m + 1) - xa) * (double)n / d);
    t = t < 0 ? 0 : (t > last ? last : t);
    while (t > 0 && floor(xa + d * (double)t / (double)n) <= (double)m) {
        t--;
    }
    while (t < last && floor(xa + d * (double)(t + 1) / (double)n) > (double)m) {
        t++;
    }
    return t;
}

void ml_encoders_pins(ml_encoders *e, const double angles_rad[3], uint8_t *pins)
{
    int64_t n = e->ticks;
    double k = e->counts_per_rad;
    double x1[3] = {angles_rad[0] * k, angles_rad[1] * k, angles_rad[2] * k};
    int64_t *c0 = e->counts;
    int64_t byte = pin_byte(e, c0);
    int64_t flip_at[ML_MAX_TICKS];       /* XOR of the pin byte at each tick (0: none yet) */
    int changed = 0;
    for (int j = 0; j < 3; j++) {
        int64_t a = c0[j];
        if ((double)a <= x1[j] && x1[j] < (double)(a + 1)) {
            continue;                    /* no count changed: floor(x) == a */
        }
        if (!changed) {
            memset(flip_at, 0, (size_t)n * sizeof flip_at[0]);
            changed = 1;
        }
        int64_t b = (int64_t)floor(x1[j]);
        double xa = e->x[j];
        double d = x1[j] - xa;
        const int64_t *field = e->fields[j];
        if (b > a) {
            for (int64_t m = a + 1; m <= b; m++) {
                flip_at[first_tick_up(xa, d, n, m)] ^= field[(m - 1) & 3] ^ field[m & 3];
            }
        } else {
            for (int64_t m = a - 1; m >= b; m--) {
                flip_at[first_tick_down(xa, d, n, m)] ^= field[(m + 1) & 3] ^ field[m & 3];
            }
        }
        c0[j] = b;
    }
    for (int j = 0; j < 3; j++) {
        e->x[j] = x1[j];
    }
    if (!changed) {                      /* most steps: one byte for every tick */
        memset(pins, (int)byte, (size_t)n);
        return;
    }
    for (int64_t t = 0; t < n; t++) {
        byte ^= flip_at[t];
        pins[t] = (uint8_t)byte;
    }
}

int64_t ml_gyro_update(ml_gyro *g, double rate_rad_s)
{
    double volts = g->null_v + g->sensitivity_v_per_rad_s * rate_rad_s;
    volts = volts < g->lo_v ? g->lo_v : (volts > g->hi_v ? g->hi_v : volts);
    volts += g->noise.values[g->noise.next++];
    g->volts = volts;
    /* int() truncates towards zero, as the C cast does */
    int64_t code = (int64_t)(volts * g->scale);
    g->code = code = code < 0 ? 0 : (code > g->top ? g->top : code);
    return code;
}
