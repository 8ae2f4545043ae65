/*
 * synth.c - synthetic trips with known truth (see synth.h and docs/synth.md).
 *
 * 1. A speed trace at 1 Hz: stops, then legs at target speeds joined by
 *    raised-cosine transitions (acceleration peaks pi/2 x the mean rate, zero
 *    jerk at both ends), small slow speed fluctuations while cruising, and a
 *    stop at the end.
 * 2. A path: distance by trapezoidal integration, a smoothly wandering
 *    heading, latitude/longitude on the sphere; terrain as a sum of
 *    sinusoids of distance (wavelengths 2.5 km to 20 km).
 * 3. Values rounded as the CSV writer prints them; truth = the simulator on
 *    those values pre-processed with smoothing off, carrying the hidden
 *    effects; battery voltage from an open-circuit-voltage curve and an
 *    internal resistance; current = power / voltage.
 * 4. Noise last: white current noise, AR(1) GPS jitter (correlation 0.95 per
 *    second: GPS error drifts over tens of seconds).
 */
#include "synth.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "preprocess.h"
#include "sim.h"

/* ---- random numbers: splitmix64 seeding a xoshiro256** ---------------- */

typedef struct rng {
    uint64_t s[4];
    int has_spare;
    double spare;
} rng;

static uint64_t splitmix64(uint64_t *x)
{
    uint64_t z = (*x += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

static void rng_seed(rng *r, uint64_t seed)
{
    for (int i = 0; i < 4; i++)
        r->s[i] = splitmix64(&seed);
    r->has_spare = 0;
}

static inline uint64_t rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }

static uint64_t rng_next(rng *r)
{
    uint64_t *s = r->s;
    uint64_t result = rotl(s[1] * 5, 7) * 9, t = s[1] << 17;
    s[2] ^= s[0];
    s[3] ^= s[1];
    s[1] ^= s[2];
    s[0] ^= s[3];
    s[2] ^= t;
    s[3] = rotl(s[3], 45);
    return result;
}

/* uniform in [0, 1) */
static double rng_u(rng *r) { return (double)(rng_next(r) >> 11) * 0x1.0p-53; }
static double rng_range(rng *r, double lo, double hi) { return lo + (hi - lo) * rng_u(r); }

/* standard normal (Marsaglia polar) */
static double rng_gauss(rng *r)
{
    if (r->has_spare) {
        r->has_spare = 0;
        return r->spare;
    }
    double u, v, s;
    do {
        u = 2.0 * rng_u(r) - 1.0;
        v = 2.0 * rng_u(r) - 1.0;
        s = u * u + v * v;
    } while (s >= 1.0 || s == 0.0);
    double f = sqrt(-2.0 * log(s) / s);
    r->spare = v * f;
    r->has_spare = 1;
    return u * f;
}

void synth_options_default(synth_options *o)
{
    memset(o, 0, sizeof *o);
    o->kind = SYNTH_CITY;
    o->minutes = 30.0;
    o->seed = 1;
    o->payload_kg = 85.0;
    vehicle_effects_baseline(&o->effects);
    o->hilliness = 1.0;
}

/* ---- 1. speed trace ---------------------------------------------------- */

typedef struct trace {
    double *v; /* m/s */
    size_t n, len;
} trace;

static void push(trace *t, double v)
{
    if (t->len < t->n)
        t->v[t->len++] = v;
}

#define TRANSITION_MIN_S 8 /* s, shortest speed change */

/* Raised-cosine transition from the last speed to v1 at a mean rate a. */
static void transition(trace *t, double v1, double a_mps2)
{
    double v0 = t->len ? t->v[t->len - 1] : 0.0;
    double dur = fabs(v1 - v0) / a_mps2;
    size_t steps = (size_t)ceil(dur);
    if (steps < TRANSITION_MIN_S)
        steps = TRANSITION_MIN_S; /* bounded jerk: no 3-second stops */
    for (size_t k = 1; k <= steps; k++)
        push(t, v0 + (v1 - v0) * 0.5 * (1.0 - cos(M_PI * (double)k / (double)steps)));
}

static void hold(trace *t, double seconds, double fluct_mps, double period_s, rng *r)
{
    double v0 = t->len ? t->v[t->len - 1] : 0.0;
    double phase = rng_range(r, 0.0, 2.0 * M_PI);
    size_t steps = (size_t)seconds;
    /* fluctuation starts and ends at 0 so the joins stay smooth */
    for (size_t k = 1; k <= steps; k++) {
        double env = sin(M_PI * (double)k / (double)steps);
        double v = v0 + fluct_mps * env * sin(2.0 * M_PI * (double)k / period_s + phase) *
                            (v0 > 0.0);
        push(t, v < 0.0 ? 0.0 : v);
    }
}

static void make_trace(trace *t, synth_kind kind, rng *r)
{
    const int city = kind == SYNTH_CITY;
    hold(t, rng_range(r, 5.0, 15.0), 0.0, 1.0, r); /* at rest before leaving */
    int moved = 0;
    while (t->len < t->n) {
        size_t left = t->n - t->len;
        int legs = city ? 1 + (int)(rng_u(r) * 3.0) : 2 + (int)(rng_u(r) * 4.0);
        for (int l = 0; l < legs; l++) {
            double vt = (city ? rng_range(r, 30.0, 58.0) : rng_range(r, 56.0, 80.0)) / 3.6;
            double v0 = t->v[t->len - 1];
            double a = vt > v0 ? rng_range(r, 0.6, 1.1) : rng_range(r, 0.5, 1.0);
            left = t->n - t->len;
            if (!moved) /* a short ride must still leave: cap the first target */
                vt = fmin(vt, 0.2 * ((double)left - 25.0));
            double need = fabs(vt - v0) / a + vt / 1.0 + 10.0; /* reach, cruise, stop */
            if (vt <= 1.0 || (double)left < need + (moved ? 30.0 : 0.0))
                break;
            moved = 1;
            transition(t, vt, a);
            double cruise = city ? rng_range(r, 20.0, 110.0) : rng_range(r, 60.0, 280.0);
            left = t->n - t->len;
            if (cruise > (double)left - vt / 0.8 - 15.0)
                cruise = (double)left - vt / 0.8 - 15.0;
            if (cruise > 0.0)
                hold(t, cruise, rng_range(r, 0.2, 0.6), rng_range(r, 25.0, 60.0), r);
        }
        /* stop: city always, highway now and then, and always at the end */
        left = t->n - t->len;
        double v0 = t->v[t->len - 1];
        int last = (double)left < 150.0;
        if (v0 > 0.0 && (city || last || rng_u(r) < 0.25)) {
            transition(t, 0.0, rng_range(r, 0.7, 1.3));
            hold(t, city ? rng_range(r, 5.0, 40.0) : rng_range(r, 5.0, 20.0), 0.0, 1.0, r);
        }
        if (last) {
            if (t->v[t->len - 1] > 0.0)
                transition(t, 0.0, 1.2);
            while (t->len < t->n)
                push(t, 0.0);
        }
    }
    t->v[t->n - 1] = 0.0; /* a trip ends at rest */
    if (t->n >= 2 && t->v[t->n - 2] > 1.5)
        t->v[t->n - 2] = 1.5;
}

/* ---- 2./3. path, terrain, battery -------------------------------------- */

#define N_TERRAIN 4
static const double terrain_lambda_m[N_TERRAIN] = {2500.0, 5000.0, 10000.0, 20000.0};
static const double terrain_slope[N_TERRAIN] = {0.016, 0.020, 0.018, 0.014}; /* rad, amplitude */

#define BATTERY_WH 3500.0     /* Wh, pack energy */
#define GPS_JITTER_RHO 0.95   /* per-second correlation of GPS error (~20 s) */
#define BATTERY_R_OHM 0.08    /* Ohm, internal resistance */
#define CELL_SERIES 20        /* 20s Li-ion: 60..84 V */

static double ocv_v(double soc)
{
    /* per-cell open-circuit voltage, 3.0 V empty .. 4.2 V full, with the
     * flat middle of a Li-ion curve */
    double cell = 3.0 + 1.2 * soc - 0.15 * sin(2.0 * M_PI * soc) * 0.5;
    return CELL_SERIES * cell;
}

static double round_to(double x, double scale) { return round(x * scale) / scale; }

tw_status synth_generate(const vehicle *veh_in, const synth_options *opt, trip_raw *out,
                         synth_truth *truth, tw_error *err)
{
    tw_status st = TW_OK;
    vehicle *veh = NULL;
    double *buf = NULL;
    trip_channels ch;
    trip_channels_init(&ch);
    trip_raw_init(out);

    if (!(opt->minutes >= 1.0 && opt->minutes <= 1440.0))
        return tw_error_set(err, TW_EINVAL, 0, "minutes", "minutes must be within 1..1440");
    if (!(opt->payload_kg >= 0.0 && opt->payload_kg <= 1000.0))
        return tw_error_set(err, TW_EINVAL, 0, "payload_kg", "payload must be within 0..1000 kg");
    if (!(opt->noise_a >= 0.0) || !(opt->gps_jitter_m >= 0.0) || !(opt->hilliness >= 0.0))
        return tw_error_set(err, TW_EINVAL, 0, NULL, "noise, jitter and hilliness must be >= 0");

    size_t n = (size_t)(opt->minutes * 60.0) + 1;
    veh = malloc(sizeof *veh);
    buf = calloc(10 * n, sizeof *buf);
    if (!veh || !buf) {
        st = TW_ENOMEM;
        goto out_free;
    }
    double *v = buf, *s = buf + n, *pw = buf + 2 * n, *p_base = buf + 3 * n, *volt = buf + 4 * n;
    double *lat = buf + 5 * n, *lon = buf + 6 * n, *alt = buf + 7 * n, *rpm = buf + 8 * n;
    double *curr = buf + 9 * n;
    rng r;
    rng_seed(&r, opt->seed * 0x2545F4914F6CDD1DULL + (uint64_t)opt->kind);

    trace t = {v, n, 0};
    make_trace(&t, opt->kind, &r);

    /* path and terrain */
    double amp[N_TERRAIN], phase[N_TERRAIN];
    for (int i = 0; i < N_TERRAIN; i++) {
        amp[i] = opt->hilliness * 1.15 * terrain_slope[i] * rng_range(&r, 0.7, 1.3) *
                 terrain_lambda_m[i] / (2.0 * M_PI);
        phase[i] = rng_range(&r, 0.0, 2.0 * M_PI);
    }
    const double d2r = M_PI / 180.0;
    double la = -1.2921 + rng_range(&r, -0.02, 0.02), lo = 36.8219 + rng_range(&r, -0.02, 0.02);
    double alt0 = 1795.0, heading = rng_range(&r, 0.0, 2.0 * M_PI), turn = 0.0;
    const double k_rpm = veh_in->sprocket_ratio / veh_in->wheel_radius_m * 30.0 / M_PI;
    for (size_t k = 0; k < n; k++) {
        double ds = k ? 0.5 * (v[k] + v[k - 1]) : 0.0;
        s[k] = k ? s[k - 1] + ds : 0.0;
        turn = 0.95 * turn + 0.05 * rng_gauss(&r) * 0.05;       /* rad/s, smooth */
        heading += turn * (v[k] > 1.0);
        la += ds * cos(heading) / EARTH_RADIUS_M / d2r;
        lo += ds * sin(heading) / (EARTH_RADIUS_M * cos(la * d2r)) / d2r;
        double h = alt0;
        for (int i = 0; i < N_TERRAIN; i++)
            h += amp[i] * sin(2.0 * M_PI * s[k] / terrain_lambda_m[i] + phase[i]);
        lat[k] = round_to(la, 1e7);
        lon[k] = round_to(lo, 1e7);
        alt[k] = round_to(h, 1e3);
        rpm[k] = round_to(v[k] * k_rpm, 1e4);
    }

    /* the log without its battery channels */
    double t0 = opt->start_epoch_s > 0.0 ? floor(opt->start_epoch_s) : 0.0;
    static const trip_channel chans[] = {TRIP_CH_TIME, TRIP_CH_LAT, TRIP_CH_LON, TRIP_CH_ALT,
                                         TRIP_CH_RPM, TRIP_CH_VOLT, TRIP_CH_CURR};
    for (size_t c = 0; c < sizeof chans / sizeof chans[0]; c++) {
        st = trip_raw_add_channel(out, chans[c]);
        if (st)
            goto out_free;
    }
    st = trip_raw_reserve(out, n);
    if (st)
        goto out_free;
    out->n = n;
    out->time_absolute = t0 > 0.0;
    for (size_t k = 0; k < n; k++) {
        out->ch[TRIP_CH_TIME][k] = t0 + (double)k;
        out->ch[TRIP_CH_LAT][k] = lat[k];
        out->ch[TRIP_CH_LON][k] = lon[k];
        out->ch[TRIP_CH_ALT][k] = alt[k];
        out->ch[TRIP_CH_RPM][k] = rpm[k];
        out->ch[TRIP_CH_VOLT][k] = NAN;
        out->ch[TRIP_CH_CURR][k] = NAN;
    }

    /* truth: the model on exactly these values, smoothing off */
    *veh = *veh_in;
    veh->preprocess.speed_sigma_s = veh->preprocess.distance_sigma_s = 0.0;
    veh->preprocess.elevation_sigma_s = 0.0;
    veh->effects = opt->effects;
    st = preprocess_run(out, veh, NULL, NULL, &ch, err);
    if (st)
        goto out_free;
    if (ch.n != n) {
        st = tw_error_set(err, TW_EINTERNAL, 0, NULL, "synthetic grid has %zu of %zu samples",
                          ch.n, n);
        goto out_free;
    }
    sim_input in = {.n = n, .dt_s = 1.0, .speed_mps = ch.speed_mps, .slope_rad = ch.slope_rad,
                    .seg_start = ch.seg_start, .payload_kg = opt->payload_kg};
    sim_output so = {.p_bat_w = pw};
    st = sim_run(veh, &in, &so, err); /* pass 1: nominal voltage */
    if (st)
        goto out_free;
    double soc = rng_range(&r, 0.85, 1.0);
    for (size_t k = 0; k < n; k++) {
        double ocv = ocv_v(soc);
        double disc = ocv * ocv - 4.0 * BATTERY_R_OHM * pw[k];
        double i = disc > 0.0 ? (ocv - sqrt(disc)) / (2.0 * BATTERY_R_OHM) : ocv / (2.0 * BATTERY_R_OHM);
        volt[k] = round_to(ocv - BATTERY_R_OHM * i, 1e4);
        soc -= ocv * i / 3600.0 / BATTERY_WH;
        if (soc < 0.0)
            soc = 0.0;
    }
    in.voltage_v = volt;
    st = sim_run(veh, &in, &so, err); /* pass 2: with the logged voltage */
    if (st)
        goto out_free;
    vehicle_effects_baseline(&veh->effects);
    sim_output sb = {.p_bat_w = p_base};
    st = sim_run(veh, &in, &sb, err);
    if (st)
        goto out_free;

    double dist_m = 0.0, e_j = 0.0, e_base_j = 0.0;
    for (size_t k = 0; k < n; k++) {
        dist_m += ch.speed_mps[k];
        e_j += pw[k];
        e_base_j += p_base[k];
        curr[k] = round_to(pw[k] / volt[k], 1e4);
    }
    if (truth) {
        truth->duration_s = (double)n;
        truth->distance_km = dist_m / 1000.0;
        truth->wh = e_j / 3600.0;
        truth->wh_per_km = truth->wh / truth->distance_km;
        truth->base_wh_per_km = e_base_j / 3600.0 / truth->distance_km;
        truth->avg_speed_kmh = truth->distance_km / (truth->duration_s / 3600.0);
    }

    /* 4. noise */
    double jn = 0.0, je = 0.0, ju = 0.0;
    const double rho = GPS_JITTER_RHO, innov = sqrt(1.0 - rho * rho);
    for (size_t k = 0; k < n; k++) {
        double i_meas = curr[k] + (opt->noise_a > 0.0 ? opt->noise_a * rng_gauss(&r) : 0.0);
        out->ch[TRIP_CH_VOLT][k] = volt[k];
        out->ch[TRIP_CH_CURR][k] = round_to(i_meas, 1e4);
        if (opt->gps_jitter_m > 0.0) {
            jn = rho * jn + innov * opt->gps_jitter_m * rng_gauss(&r);
            je = rho * je + innov * opt->gps_jitter_m * rng_gauss(&r);
            ju = rho * ju + innov * 1.5 * opt->gps_jitter_m * rng_gauss(&r);
            out->ch[TRIP_CH_LAT][k] = round_to(lat[k] + jn / EARTH_RADIUS_M / d2r, 1e7);
            out->ch[TRIP_CH_LON][k] =
                round_to(lon[k] + je / (EARTH_RADIUS_M * cos(lat[k] * d2r)) / d2r, 1e7);
            out->ch[TRIP_CH_ALT][k] = round_to(alt[k] + ju, 1e3);
        }
    }

out_free:
    trip_channels_free(&ch);
    free(veh);
    free(buf);
    if (st)
        trip_raw_free(out);
    return st;
}
