/*
 * doctor.c - the model doctor (see doctor.h and docs/doctor.md).
 *
 * Data flow. Every trip is pre-processed twice: the "diagnostic" view (speed
 * smoothing off when speed comes from motor rpm, one sigma for distance and
 * elevation) and the profile's own view. Selection runs on one view (the
 * options say which); the other checks that each effect's evidence survives
 * a change of pre-processing.
 *
 * For a set of effect values theta the state of a view is, per trip: the
 * simulated power P(theta), the residual y = P_meas - P(theta) and, per
 * candidate effect j, the signature s_j = (P(theta + h_j e_j) - P(theta)) / h_j,
 * all through the full simulator. Least squares over signatures work on
 * per-fold sufficient statistics (Gram matrix, cross products), so each
 * candidate subset, each leave-one-out fold and each held-out evaluation is a
 * small solve, not a pass over the samples.
 */
#include "doctor.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "metrics.h"
#include "pipeline.h"
#include "preprocess.h"
#include "sim.h"

#define NE_MAX 16  /* effects of model.md section 6 (9 today) */
#define KMAX 10    /* columns of one fit */
#define FOLD_MAX 64
#define SINGLE_TRIP_BLOCKS 3
/* m of travel: 0 (raw grades) and 25 m x 1.5^k up to 427 m */
#define SLOPE_SIGMAS_M {0.0, 25.0, 37.5, 56.25, 84.375, 126.5625, 189.84375, 284.765625, 427.1484375}
#define SLOPE_SIGMA_STEP 1.5
#define SCREEN_TOP 4
#define PAIR_POOL 5 /* candidates whose pairs may stand in for the chosen one */
#define N_VIEWS 3 /* candidates refitted nonlinearly per step */

/* Finite-difference steps, per effect parameter (units of the parameter). */
static double fd_step(const char *param)
{
    static const struct {
        const char *name;
        double h;
    } steps[] = {
        {"aux_power_delta_w", 10.0}, {"dc_resistance_ohm", 0.02}, {"inertial_mass_kg", 5.0},
        {"cda_delta_m2", 0.02},      {"crr_delta", 0.002},         {"payload_delta_kg", 5.0},
        {"headwind_ms", 0.5},        {"regen_torque_scale", -0.1}, {"drag_torque_nm", 0.2},
    };
    for (size_t i = 0; i < sizeof steps / sizeof steps[0]; i++)
        if (strcmp(steps[i].name, param) == 0)
            return steps[i].h;
    return 0.01;
}

void doctor_options_default(doctor_options *o)
{
    o->max_effects = 4;
    o->t_min = 5.0;
    o->min_gain = 0.002;
    o->lr_distinct = 25.0;
    o->hac_lags_s = 30;
    o->refit_iterations = 4;
    o->preprocess = DOCTOR_PP_DIAGNOSTIC;
}

/* ---- per-trip working state of one view --------------------------------- */

typedef struct dview {
    const doctor_trip *src;
    const trip_channels *ch; /* borrowed from the trip's pipeline_result */
    double payload_kg;
    int holdout;             /* explicit holdout */
    int fold;                /* LOTO fold, or -1 for per-sample blocks */
    size_t n;
    double *p;               /* W, P_sim at theta */
    double *y;               /* W, P_meas - P_sim */
    double *sig[NE_MAX];     /* W per unit of each effect parameter */
    double *tmp;             /* W, scratch */
} dview;

typedef struct doctor_ctx {
    const vehicle *veh;
    const doctor_options *opt;
    const vehicle_effect_info *fx;
    size_t ne;
    vehicle *work;           /* scratch vehicle for simulations */
    int has_explicit_holdout;
    int n_folds;             /* CV folds over fitting data */
    double slope_sigma;      /* m, grade sigma of the diagnostic view */
    double alt_sigma;        /* m, of the robustness view */
} doctor_ctx;

static double *theta_ptr(vehicle *v, const vehicle_effect_info *e)
{
    return (double *)((char *)&v->effects + e->offset);
}

static void set_theta(doctor_ctx *c, const double *theta)
{
    *c->work = *c->veh;
    for (size_t j = 0; j < c->ne; j++)
        *theta_ptr(c->work, &c->fx[j]) = theta[j];
}

static tw_status sim_view(doctor_ctx *c, const dview *v, double *p, tw_error *err)
{
    const trip_channels *ch = v->ch;
    sim_input in = {.n = ch->n, .dt_s = ch->dt_s, .speed_mps = ch->speed_mps,
                    .slope_rad = ch->slope_rad, .voltage_v = ch->has_voltage ? ch->voltage_v : NULL,
                    .seg_start = ch->seg_start, .payload_kg = v->payload_kg};
    sim_output out = {.p_bat_w = p};
    return sim_run(c->work, &in, &out, err);
}

/* State at theta: P, y and the signatures of the effects in mask. */
static tw_status compute_state(doctor_ctx *c, dview *views, size_t nv, const double *theta,
                               unsigned mask, tw_error *err)
{
    tw_status st;
    double th[NE_MAX];
    for (size_t i = 0; i < nv; i++) {
        dview *v = &views[i];
        set_theta(c, theta);
        if ((st = sim_view(c, v, v->p, err)))
            return st;
        for (size_t t = 0; t < v->n; t++)
            v->y[t] = v->ch->p_meas_w[t] - v->p[t];
        for (size_t j = 0; j < c->ne; j++) {
            if (!(mask & (1u << j)))
                continue;
            double h = fd_step(c->fx[j].parameter);
            memcpy(th, theta, c->ne * sizeof *th);
            th[j] += h;
            set_theta(c, th);
            if ((st = sim_view(c, v, v->tmp, err)))
                return st;
            for (size_t t = 0; t < v->n; t++)
                v->sig[j][t] = (v->tmp[t] - v->p[t]) / h;
        }
    }
    return TW_OK;
}

/* ---- sufficient statistics --------------------------------------------- */

typedef struct fstats {
    double G[NE_MAX][NE_MAX]; /* sum s_i s_j */
    double b[NE_MAX];         /* sum s_j y */
    double sx[NE_MAX];        /* sum s_j (for energy) */
    double yy;                /* sum y^2 */
    double e_sim, e_meas;     /* W s, sums of P_sim and P_meas */
    double n;                 /* samples */
} fstats;

typedef struct allstats {
    fstats fold[FOLD_MAX]; /* fitting data by fold */
    fstats hold;           /* explicit holdout */
    int n_folds;
} allstats;

static void stats_add(fstats *f, const dview *v, size_t t, size_t ne)
{
    double y = v->y[t];
    for (size_t i = 0; i < ne; i++) {
        double si = v->sig[i][t];
        f->b[i] += si * y;
        f->sx[i] += si;
        for (size_t j = i; j < ne; j++)
            f->G[i][j] += si * v->sig[j][t];
    }
    f->yy += y * y;
    f->e_sim += v->p[t];
    f->e_meas += v->ch->p_meas_w[t];
    f->n += 1.0;
}

static void stats_build(const doctor_ctx *c, const dview *views, size_t nv, allstats *s)
{
    memset(s, 0, sizeof *s);
    s->n_folds = c->n_folds;
    for (size_t i = 0; i < nv; i++) {
        const dview *v = &views[i];
        for (size_t t = 0; t < v->n; t++) {
            fstats *f;
            if (v->holdout)
                f = &s->hold;
            else if (v->fold >= 0)
                f = &s->fold[v->fold];
            else
                f = &s->fold[(int)(t * SINGLE_TRIP_BLOCKS / v->n)];
            stats_add(f, v, t, c->ne);
        }
    }
    for (int f = 0; f < FOLD_MAX; f++)
        for (size_t i = 0; i < c->ne; i++)
            for (size_t j = 0; j < i; j++)
                s->fold[f].G[i][j] = s->fold[f].G[j][i];
    for (size_t i = 0; i < c->ne; i++)
        for (size_t j = 0; j < i; j++)
            s->hold.G[i][j] = s->hold.G[j][i];
}

/* Sum of the fitting folds except `skip` (-1: none). */
static void stats_sum(const doctor_ctx *c, const allstats *s, int skip, fstats *out)
{
    memset(out, 0, sizeof *out);
    for (int f = 0; f < s->n_folds; f++) {
        if (f == skip)
            continue;
        const fstats *a = &s->fold[f];
        for (size_t i = 0; i < c->ne; i++) {
            out->b[i] += a->b[i];
            out->sx[i] += a->sx[i];
            for (size_t j = 0; j < c->ne; j++)
                out->G[i][j] += a->G[i][j];
        }
        out->yy += a->yy;
        out->e_sim += a->e_sim;
        out->e_meas += a->e_meas;
        out->n += a->n;
    }
}

/* Solve the least squares of y on the columns idx[0..k) from stats:
 * OUT beta[k]. Jacobi-scaled Cholesky with a tiny ridge. Returns 0, or -1
 * when singular. */
static int solve_subset(const fstats *f, const int *idx, int k, double *beta)
{
    double A[KMAX][KMAX], r[KMAX], d[KMAX];
    for (int i = 0; i < k; i++) {
        d[i] = f->G[idx[i]][idx[i]] > 0.0 ? 1.0 / sqrt(f->G[idx[i]][idx[i]]) : 0.0;
        if (d[i] == 0.0)
            return -1;
    }
    for (int i = 0; i < k; i++) {
        for (int j = 0; j < k; j++)
            A[i][j] = f->G[idx[i]][idx[j]] * d[i] * d[j];
        A[i][i] += 1e-10;
        r[i] = f->b[idx[i]] * d[i];
    }
    /* Cholesky A = L L^T in place (lower) */
    for (int j = 0; j < k; j++) {
        double s = A[j][j];
        for (int m = 0; m < j; m++)
            s -= A[j][m] * A[j][m];
        if (!(s > 1e-12))
            return -1;
        A[j][j] = sqrt(s);
        for (int i = j + 1; i < k; i++) {
            double t = A[i][j];
            for (int m = 0; m < j; m++)
                t -= A[i][m] * A[j][m];
            A[i][j] = t / A[j][j];
        }
    }
    for (int i = 0; i < k; i++) { /* L z = r */
        double t = r[i];
        for (int m = 0; m < i; m++)
            t -= A[i][m] * r[m];
        r[i] = t / A[i][i];
    }
    for (int i = k - 1; i >= 0; i--) { /* L^T x = z */
        double t = r[i];
        for (int m = i + 1; m < k; m++)
            t -= A[m][i] * r[m];
        r[i] = t / A[i][i];
    }
    for (int i = 0; i < k; i++)
        beta[i] = r[i] * d[i];
    return 0;
}

/* RSS of the linear model beta on stats f. */
static double rss_of(const fstats *f, const int *idx, int k, const double *beta)
{
    double rss = f->yy;
    for (int i = 0; i < k; i++) {
        rss -= 2.0 * beta[i] * f->b[idx[i]];
        for (int j = 0; j < k; j++)
            rss += beta[i] * beta[j] * f->G[idx[i]][idx[j]];
    }
    return rss > 0.0 ? rss : 0.0;
}

/* RSS of the linear model beta over all fitting folds. */
static double rss_of_sum(const doctor_ctx *c, const allstats *s, const int *idx, int k,
                         const double *beta)
{
    fstats all;
    stats_sum(c, s, -1, &all);
    return rss_of(&all, idx, k, beta);
}

/* Energy error (%) of the linear model on stats f. */
static double err_pct_of(const fstats *f, const int *idx, int k, const double *beta)
{
    double e = f->e_sim;
    for (int i = 0; i < k; i++)
        e += beta[i] * f->sx[idx[i]];
    return (e - f->e_meas) / f->e_meas * 100.0;
}

/* Evaluation of one candidate model. */
typedef struct fit_eval {
    int ok;
    double beta[KMAX];
    double rss;        /* fitting data, W^2 s */
    double n;          /* fitting samples */
    double cv_rss;     /* held-out (explicit) or cross-validated */
    double cv_n;
    double err_pct;    /* fitting data, after */
    double cv_err_pct; /* held-out, after */
} fit_eval;

static void evaluate(const doctor_ctx *c, const allstats *s, const int *idx, int k, fit_eval *e)
{
    fstats all;
    stats_sum(c, s, -1, &all);
    memset(e, 0, sizeof *e);
    e->n = all.n;
    if (k > 0 && solve_subset(&all, idx, k, e->beta) != 0)
        return;
    e->ok = 1;
    e->rss = rss_of(&all, idx, k, e->beta);
    e->err_pct = err_pct_of(&all, idx, k, e->beta);
    if (c->has_explicit_holdout) {
        e->cv_rss = rss_of(&s->hold, idx, k, e->beta);
        e->cv_n = s->hold.n;
        e->cv_err_pct = err_pct_of(&s->hold, idx, k, e->beta);
        return;
    }
    double e_sim = 0.0, e_meas = 0.0;
    for (int f = 0; f < s->n_folds; f++) {
        fstats rest;
        double b[KMAX] = {0};
        stats_sum(c, s, f, &rest);
        if (k > 0 && solve_subset(&rest, idx, k, b) != 0) {
            e->ok = 0;
            return;
        }
        e->cv_rss += rss_of(&s->fold[f], idx, k, b);
        e->cv_n += s->fold[f].n;
        e_sim += s->fold[f].e_sim;
        e_meas += s->fold[f].e_meas;
        for (int i = 0; i < k; i++)
            e_sim += b[i] * s->fold[f].sx[idx[i]];
    }
    e->cv_err_pct = (e_sim - e_meas) / e_meas * 100.0;
}

/* compute_state at theta, then the sufficient statistics of that state
 * into *s (OUT). */
static tw_status state_stats(doctor_ctx *c, dview *views, size_t nv, const double *theta,
                             unsigned mask, allstats *s, tw_error *err)
{
    tw_status st = compute_state(c, views, nv, theta, mask, err);
    if (st == TW_OK)
        stats_build(c, views, nv, s);
    return st;
}

/* Lag-1 autocorrelation of the residuals of the model over fitting views,
 * and the effective sample size n (1 - rho) / (1 + rho). */
static double n_effective(const doctor_ctx *c, const dview *views, size_t nv, const int *idx,
                          int k, const double *beta, double *rho_out)
{
    double s0 = 0.0, s1 = 0.0, n = 0.0;
    for (size_t i = 0; i < nv; i++) {
        const dview *v = &views[i];
        if (v->holdout)
            continue;
        double prev = 0.0;
        for (size_t t = 0; t < v->n; t++) {
            double e = v->y[t];
            for (int m = 0; m < k; m++)
                e -= beta[m] * v->sig[idx[m]][t];
            s0 += e * e;
            if (t > 0 && !v->ch->seg_start[t])
                s1 += e * prev;
            prev = e;
            n += 1.0;
        }
    }
    (void)c;
    double rho = s0 > 0.0 ? s1 / s0 : 0.0;
    if (rho < 0.0)
        rho = 0.0;
    if (rho > 0.999)
        rho = 0.999;
    if (rho_out)
        *rho_out = rho;
    double ne = n * (1.0 - rho) / (1.0 + rho);
    return ne < 10.0 ? 10.0 : ne;
}

/* Newey-West (Bartlett) standard errors of beta over the fitting views.
 * OUT se[k]. */
static void hac_se(const doctor_ctx *c, const dview *views, size_t nv, const int *idx, int k,
                   const double *beta, double *se)
{
    double S[KMAX][KMAX] = {{0}}, XtX[KMAX][KMAX] = {{0}};
    const int L = c->opt->hac_lags_s;
    for (size_t i = 0; i < nv; i++) {
        const dview *v = &views[i];
        if (v->holdout)
            continue;
        double *u = v->tmp; /* e_t, reused scratch */
        for (size_t t = 0; t < v->n; t++) {
            double e = v->y[t];
            for (int m = 0; m < k; m++)
                e -= beta[m] * v->sig[idx[m]][t];
            u[t] = e;
            for (int a = 0; a < k; a++)
                for (int b = 0; b < k; b++)
                    XtX[a][b] += v->sig[idx[a]][t] * v->sig[idx[b]][t];
        }
        for (int lag = 0; lag <= L; lag++) {
            double w = lag == 0 ? 1.0 : 1.0 - (double)lag / (L + 1.0);
            for (size_t t = (size_t)lag; t < v->n; t++) {
                for (int a = 0; a < k; a++) {
                    double za = v->sig[idx[a]][t] * u[t];
                    for (int b = 0; b < k; b++) {
                        double zb = v->sig[idx[b]][t - lag] * u[t - lag];
                        double add = w * za * zb;
                        S[a][b] += add;
                        if (lag > 0)
                            S[b][a] += add;
                    }
                }
            }
        }
    }
    /* V = XtX^-1 S XtX^-1: invert XtX by solving k systems */
    double inv[KMAX][KMAX];
    fstats f;
    memset(&f, 0, sizeof f);
    int id[KMAX];
    for (int a = 0; a < k; a++) {
        id[a] = a;
        for (int b = 0; b < k; b++)
            f.G[a][b] = XtX[a][b];
    }
    for (int col = 0; col < k; col++) {
        for (int a = 0; a < k; a++)
            f.b[a] = a == col;
        double x[KMAX];
        if (solve_subset(&f, id, k, x) != 0) {
            for (int a = 0; a < k; a++)
                se[a] = INFINITY;
            return;
        }
        for (int a = 0; a < k; a++)
            inv[a][col] = x[a];
    }
    for (int a = 0; a < k; a++) {
        double v = 0.0;
        for (int p = 0; p < k; p++)
            for (int q = 0; q < k; q++)
                v += inv[a][p] * S[p][q] * inv[q][a];
        se[a] = v > 0.0 ? sqrt(v) : 0.0;
    }
}

/* ---- the workflow ----------------------------------------------------- */

typedef struct dstep {
    int effect;               /* index into fx */
    int ambiguous;            /* 1: reported with alternatives, not named */
    int alt[NE_MAX];          /* alternatives (effect indices) */
    int n_alt;
    int dep;                  /* >= 0: ambiguous because it is needed only alongside this
                                 ambiguous step (effect index; recheck_dependents), else -1 */
    double value, ci_lo, ci_hi, t;
    double rmse_before, rmse_after, holdout_rmse_after, err_pct_after;
    double bic_delta, gain_rel;
    double other_value, other_t; /* with the other pre-processing */
    int other_ok;
    double alt_value, alt_t;     /* with another slope smoothing */
    int fragile;                 /* 1: the evidence does not survive it */
    int weak_alone;              /* 1: not significant without the un-named effects, or
                                    applying the named ones alone does not shrink the gap */
    double t_alone;              /* t of the named effects fitted without the others */
    int implausible;             /* 1: a size this vehicle cannot have (plausible_limit) */
    double limit;                /* the plausible limit it exceeds, in the effect's unit */
} dstep;

/* Named: selected and neither ambiguous, fragile, weak alone nor implausible. */
static int step_named(const dstep *d)
{
    return !d->ambiguous && !d->fragile && !d->weak_alone && !d->implausible;
}

/* The largest departure of an effect this vehicle can plausibly have, in the
 * effect's unit (|value - baseline| above it is implausible; regen_limit:
 * the scale outside [1/limit, limit]). Tighter than the hard bounds of
 * vehicle_effect_infos, and relative to the vehicle where a size is: half
 * its mass as payload, a quarter as rotating mass, Crr doubled or gone,
 * Cd A +-50 %, 500 W of accessories, 1 ohm, an 8 m/s mean wind against the
 * travel direction, 5 Nm of drag at the motor, regen 3x off. A fit beyond
 * it is the residual of something outside model.md section 6 (most often
 * efficiency maps that are wrong for the vehicle) loading a section 6
 * signature: reported, not named. OUT *why: what the limit is. */
static double plausible_limit(const vehicle *v, const char *param, const char **why)
{
    double mass = v->curb_mass_kg + v->payload_kg;
    if (strcmp(param, "payload_delta_kg") == 0)
        return *why = "half the vehicle with its rider", 0.5 * mass;
    if (strcmp(param, "inertial_mass_kg") == 0)
        return *why = "a quarter of the vehicle with its rider", 0.25 * mass;
    if (strcmp(param, "crr_delta") == 0)
        return *why = "the profile's rolling resistance itself", v->rolling_resistance;
    if (strcmp(param, "cda_delta_m2") == 0)
        return *why = "half the profile's Cd A", 0.5 * v->drag_coefficient * v->frontal_area_m2;
    if (strcmp(param, "aux_power_delta_w") == 0)
        return *why = "500 W of accessories", 500.0;
    if (strcmp(param, "dc_resistance_ohm") == 0)
        return *why = "1 ohm", 1.0;
    if (strcmp(param, "headwind_ms") == 0)
        return *why = "an 8 m/s mean wind", 8.0;
    if (strcmp(param, "drag_torque_nm") == 0)
        return *why = "5 Nm at the motor", 5.0;
    if (strcmp(param, "regen_torque_scale") == 0)
        return *why = "a regen limit 3 times off", 3.0;
    return *why = "", INFINITY;
}

static int is_implausible(const vehicle *v, const vehicle_effect_info *e, double value,
                          double *limit, const char **why)
{
    *limit = plausible_limit(v, e->parameter, why);
    if (strcmp(e->parameter, "regen_torque_scale") == 0)
        return !(value >= 1.0 / *limit && value <= *limit);
    return !(fabs(value - e->baseline) <= *limit);
}

typedef struct dresult {
    dstep steps[NE_MAX];
    int n_steps;
    double theta[NE_MAX];
    int rejected;             /* best candidate of the last round, or -1 */
    char reject_reason[160];
    double rejected_t, rejected_gain;
} dresult;

static double rmse(double rss, double n) { return n > 0.0 ? sqrt(rss / n) : NAN; }

/* Gauss-Newton refit of the effects in set (indices) from theta (in/out). */
static tw_status refit(doctor_ctx *c, dview *views, size_t nv, const int *set, int k,
                       double *theta, tw_error *err)
{
    unsigned mask = 0;
    for (int i = 0; i < k; i++)
        mask |= 1u << set[i];
    for (int it = 0; it < c->opt->refit_iterations; it++) {
        tw_status st = compute_state(c, views, nv, theta, mask, err);
        if (st)
            return st;
        allstats *s = malloc(sizeof *s);
        if (!s)
            return TW_ENOMEM;
        stats_build(c, views, nv, s);
        fstats all;
        stats_sum(c, s, -1, &all);
        free(s);
        double beta[KMAX];
        if (solve_subset(&all, set, k, beta) != 0)
            break;
        double change = 0.0;
        for (int i = 0; i < k; i++) {
            const vehicle_effect_info *e = &c->fx[set[i]];
            double nv_ = theta[set[i]] + beta[i];
            if (nv_ < e->fit_min)
                nv_ = e->fit_min;
            if (nv_ > e->max)
                nv_ = e->max;
            change += fabs(nv_ - theta[set[i]]) / fabs(fd_step(e->parameter));
            theta[set[i]] = nv_;
        }
        if (change < 1e-4)
            break;
    }
    return compute_state(c, views, nv, theta, mask, err);
}

/* Can the data tell the best candidate from an alternative? Likelihood
 * ratios n_eff ln(RSS_alt / RSS_best) on the fitting data and on the held-out
 * data: told apart when one is beyond the threshold (plus a penalty for
 * extra parameters) and the other does not favour the alternative. */
static int told_apart(const doctor_ctx *c, const fit_eval *best, const fit_eval *alt,
                      double eff_ratio, double penalty)
{
    double thr = c->opt->lr_distinct + penalty;
    double lr_fit = eff_ratio * best->n * log(alt->rss / best->rss);
    double lr_cv = best->cv_rss > 0.0 && alt->cv_rss > 0.0
                       ? eff_ratio * best->cv_n * log(alt->cv_rss / best->cv_rss)
                       : 0.0;
    return (lr_fit >= thr && lr_cv >= 0.0) || (lr_cv >= thr && lr_fit >= 0.0);
}

/* told_apart for a pair standing in: as told_apart (no penalty: both sides
 * have two parameters), and also when the held-out data alone reject the
 * pair clearly. Two free effects without bj can absorb part of another
 * missing effect on the fitting trips (a negative Cd A soaking up
 * auxiliary power) and lean the fitting data their way; the held-out trips
 * expose that. */
static int pair_told_apart(const doctor_ctx *c, const fit_eval *ref, const fit_eval *pair,
                           double eff_ratio)
{
    double lr_cv = ref->cv_rss > 0.0 && pair->cv_rss > 0.0
                       ? eff_ratio * ref->cv_n * log(pair->cv_rss / ref->cv_rss)
                       : 0.0;
    return told_apart(c, ref, pair, eff_ratio, 0.0) || lr_cv >= c->opt->lr_distinct;
}

/* Refit the effects idx[0..k) jointly (Gauss-Newton from theta, which it
 * updates) and evaluate them at the converged point: OUT *e with the
 * in-sample RSS there. s is scratch statistics (left at that point). */
static tw_status refit_eval(doctor_ctx *c, dview *views, size_t nv, const int *idx, int k,
                            double *theta, allstats *s, fit_eval *e, tw_error *err)
{
    tw_status st = refit(c, views, nv, idx, k, theta, err);
    if (st)
        return st;
    stats_build(c, views, nv, s);
    evaluate(c, s, idx, k, e);
    if (!e->ok)
        return TW_OK;
    /* refit stops at a bound; a linear step past it would score a value the
     * fit may not take: hold those effects at the bound and solve the rest */
    int keep[KMAX], pos[KMAX], nk = 0;
    for (int i = 0; i < k; i++) {
        const vehicle_effect_info *fx = &c->fx[idx[i]];
        double x = theta[idx[i]] + e->beta[i];
        pos[i] = -1;
        if (x >= fx->fit_min && x <= fx->max) {
            pos[i] = nk;
            keep[nk++] = idx[i];
        }
    }
    if (nk < k) {
        fit_eval r;
        evaluate(c, s, keep, nk, &r);
        if (!r.ok)
            return TW_OK;
        r.rss = rss_of_sum(c, s, keep, nk, r.beta);
        double beta[KMAX];
        for (int i = 0; i < k; i++)
            beta[i] = pos[i] >= 0 ? r.beta[pos[i]] : 0.0;
        *e = r;
        memcpy(e->beta, beta, (size_t)k * sizeof *beta);
        return TW_OK;
    }
    e->rss = rss_of_sum(c, s, idx, k, e->beta);
    return TW_OK;
}

/* Could a pair of other effects stand in for bj, the effect just chosen
 * (added to set[0..k))? Pairs from the PAIR_POOL strongest other candidates
 * (by cand[].rss), each refitted jointly: forces that shift across the
 * propulsion / regeneration kink make the linear screen of a pair far too
 * pessimistic. A pair {a, b} is compared with the better of {bj, a} and
 * {bj, b}, the same number of parameters: so a pair that merely adds a
 * second true effect does not count against bj. OUT alt[0..*n_alt) the
 * first pair the data cannot tell from bj (none: *n_alt = 0). s is scratch;
 * the views' state is left moved (the caller rebuilds it). */
static tw_status pair_stand_in(doctor_ctx *c, dview *views, size_t nv, const int *set, int k,
                               int bj, const double *theta, const fit_eval *cand,
                               unsigned excluded, double eff_ratio, allstats *s, int *alt,
                               int *n_alt, tw_error *err)
{
    int pool[PAIR_POOL], np = 0;
    for (int m = 0; m < PAIR_POOL; m++) {
        int pick = -1;
        for (size_t j = 0; j < c->ne; j++) {
            int taken = (int)j == bj || ((excluded >> j) & 1u);
            for (int i = 0; i < k; i++)
                taken |= set[i] == (int)j;
            for (int q = 0; q < np; q++)
                taken |= pool[q] == (int)j;
            if (!taken && cand[j].ok && (pick < 0 || cand[j].rss < cand[pick].rss))
                pick = (int)j;
        }
        if (pick >= 0)
            pool[np++] = pick;
    }
    *n_alt = 0;
    fit_eval with_bj[PAIR_POOL];
    int idx[KMAX];
    double th[NE_MAX];
    memcpy(idx, set, (size_t)k * sizeof *idx);
    for (int q = 0; q < np; q++) {
        idx[k] = bj;
        idx[k + 1] = pool[q];
        memcpy(th, theta, c->ne * sizeof *th);
        tw_status st = refit_eval(c, views, nv, idx, k + 2, th, s, &with_bj[q], err);
        if (st)
            return st;
    }
    for (int a = 0; a < np; a++)
        for (int b = a + 1; b < np; b++) {
            const fit_eval *ref = !with_bj[b].ok || (with_bj[a].ok && with_bj[a].rss <= with_bj[b].rss)
                                      ? &with_bj[a]
                                      : &with_bj[b];
            if (!ref->ok)
                continue;
            fit_eval pe;
            idx[k] = pool[a];
            idx[k + 1] = pool[b];
            memcpy(th, theta, c->ne * sizeof *th);
            tw_status st = refit_eval(c, views, nv, idx, k + 2, th, s, &pe, err);
            if (st)
                return st;
            if (pe.ok && !pair_told_apart(c, ref, &pe, eff_ratio)) {
                alt[(*n_alt)++] = pool[a];
                alt[(*n_alt)++] = pool[b];
                return TW_OK;
            }
        }
    return TW_OK;
}

/* The alternatives the data cannot tell from bj, just chosen (added to
 * set[0..k) from theta, where bj is at its baseline; best is {set, bj}
 * refitted, cand[j] each other candidate j in bj's place). Singles first: j
 * is a substitute when it does about as well alone, unless bj and j
 * together clearly beat bj (then j is a second missing effect, which a
 * later round may add). Then pairs (pair_stand_in). OUT alt[0..*n_alt). */
static tw_status find_alternatives(doctor_ctx *c, dview *views, size_t nv, const int *set, int k,
                                   int bj, const double *theta, const fit_eval *best,
                                   const fit_eval *cand, unsigned excluded, double eff_ratio,
                                   allstats *s, int *alt, int *n_alt, tw_error *err)
{
    *n_alt = 0;
    for (size_t j = 0; j < c->ne; j++) {
        if ((int)j == bj || !cand[j].ok || told_apart(c, best, &cand[j], eff_ratio, 0.0))
            continue;
        int idx[KMAX];
        double th[NE_MAX];
        memcpy(idx, set, (size_t)k * sizeof *idx);
        idx[k] = bj;
        idx[k + 1] = (int)j;
        memcpy(th, theta, c->ne * sizeof *th);
        fit_eval both;
        tw_status st = refit_eval(c, views, nv, idx, k + 2, th, s, &both, err);
        if (st)
            return st;
        if (!(both.ok && told_apart(c, &both, best, eff_ratio, 0.0)))
            alt[(*n_alt)++] = (int)j;
    }
    if (*n_alt)
        return TW_OK;
    return pair_stand_in(c, views, nv, set, k, bj, theta, cand, excluded, eff_ratio, s, alt, n_alt,
                         err);
}

/* Ambiguity judged again at the end, with the other steps in the model: a
 * step found ambiguous while a second missing effect was still in the
 * residual may be told apart once that effect is fitted. Each ambiguous
 * step and every candidate in its place are refitted with the other steps;
 * the step stays ambiguous if find_alternatives still finds one. Only
 * clears ambiguity, never adds it. */
static tw_status recheck_ambiguous(doctor_ctx *c, dview *views, size_t nv, dresult *res,
                                   const double *theta0, tw_error *err)
{
    allstats *s = malloc(sizeof *s);
    if (!s)
        return TW_ENOMEM;
    tw_status st = TW_OK;
    for (int i = 0; i < res->n_steps; i++) {
        dstep *d = &res->steps[i];
        if (!d->ambiguous)
            continue;
        int set[KMAX], k = 0, idx[KMAX];
        for (int m = 0; m < res->n_steps; m++)
            if (m != i)
                set[k++] = res->steps[m].effect;
        double base[NE_MAX], th[NE_MAX];
        memcpy(base, res->theta, c->ne * sizeof *base);
        base[d->effect] = theta0[d->effect];
        fit_eval best, cand[NE_MAX];
        memcpy(idx, set, (size_t)k * sizeof *idx);
        idx[k] = d->effect;
        memcpy(th, base, c->ne * sizeof *th);
        if ((st = refit_eval(c, views, nv, idx, k + 1, th, s, &best, err)))
            goto out_free;
        if (!best.ok)
            continue;
        double eff_ratio = n_effective(c, views, nv, idx, k + 1, best.beta, NULL) / best.n;
        for (size_t j = 0; j < c->ne; j++) {
            cand[j].ok = 0;
            int taken = (int)j == d->effect;
            for (int m = 0; m < k; m++)
                taken |= set[m] == (int)j;
            if (taken)
                continue;
            idx[k] = (int)j;
            memcpy(th, base, c->ne * sizeof *th);
            if ((st = refit_eval(c, views, nv, idx, k + 1, th, s, &cand[j], err)))
                goto out_free;
        }
        int alt[NE_MAX], n_alt = 0;
        if ((st = find_alternatives(c, views, nv, set, k, d->effect, base, &best, cand, 0u,
                                    eff_ratio, s, alt, &n_alt, err)))
            goto out_free;
        /* still ambiguous: report the alternatives of the final context */
        d->ambiguous = n_alt > 0;
        d->n_alt = n_alt;
        memcpy(d->alt, alt, (size_t)n_alt * sizeof *alt);
    }
out_free:
    free(s);
    return st;
}

/* A step that is needed only because of an ambiguous choice is ambiguous
 * too. When step A is ambiguous with alternatives O, another step X may be
 * there only to complete A: aero_drag (v^2) chosen for a hidden headwind
 * (2 k w v + k w^2) needs a constant force beside it, so drivetrain_drag
 * follows, while the headwind alone would have needed nothing. X is
 * tested against the model with A replaced by each alternative (each
 * single one, and all of them together) and X left out: when the data
 * cannot tell that model from the full one, X joins A's group
 * (alternatives: A and that option; dep = A). Options with more parameters
 * than the full model are skipped. Judged on the ambiguity found before
 * this pass (no chains). The views' state is left moved. */
static tw_status recheck_dependents(doctor_ctx *c, dview *views, size_t nv, dresult *res,
                                    const double *theta0, tw_error *err)
{
    int amb0[KMAX], k = res->n_steps, n_amb = 0;
    for (int i = 0; i < k; i++)
        n_amb += amb0[i] = res->steps[i].ambiguous;
    if (n_amb == 0 || n_amb == k)
        return TW_OK;
    allstats *s = malloc(sizeof *s);
    if (!s)
        return TW_ENOMEM;
    tw_status st = TW_OK;
    int all[KMAX];
    for (int i = 0; i < k; i++)
        all[i] = res->steps[i].effect;
    double th[NE_MAX];
    memcpy(th, res->theta, c->ne * sizeof *th);
    fit_eval full;
    if ((st = refit_eval(c, views, nv, all, k, th, s, &full, err)) || !full.ok)
        goto out_free;
    const double eff_ratio = n_effective(c, views, nv, all, k, full.beta, NULL) / full.n;
    for (int a = 0; a < k; a++) {
        if (!amb0[a])
            continue;
        const dstep *da = &res->steps[a];
        for (int x = 0; x < k; x++) {
            dstep *dx = &res->steps[x];
            if (x == a || amb0[x] || dx->ambiguous)
                continue;
            /* options: each alternative alone, then all of them */
            int n_opt = da->n_alt + (da->n_alt > 1);
            for (int o = 0; o < n_opt && !dx->ambiguous; o++) {
                int idx[KMAX], m = 0;
                for (int i = 0; i < k; i++)
                    if (i != a && i != x)
                        idx[m++] = all[i];
                int first = o < da->n_alt ? o : 0, last = o < da->n_alt ? o + 1 : da->n_alt;
                /* an option holding a selected effect (X itself, after an
                 * exchange) says nothing about X: skipped */
                int in_set = 0;
                for (int q = first; q < last; q++)
                    for (int i = 0; i < k; i++)
                        in_set |= da->alt[q] == all[i];
                /* and one with more parameters than the full model is not a
                 * smaller explanation */
                if (in_set || m + (last - first) > k)
                    continue;
                for (int q = first; q < last; q++)
                    idx[m++] = da->alt[q];
                memcpy(th, res->theta, c->ne * sizeof *th);
                th[all[a]] = theta0[all[a]];
                th[all[x]] = theta0[all[x]];
                for (int q = first; q < last; q++)
                    th[da->alt[q]] = theta0[da->alt[q]];
                fit_eval small;
                if ((st = refit_eval(c, views, nv, idx, m, th, s, &small, err)))
                    goto out_free;
                if (small.ok && !told_apart(c, &full, &small, eff_ratio, 0.0)) {
                    dx->ambiguous = 1;
                    dx->dep = all[a];
                    dx->n_alt = 0;
                    dx->alt[dx->n_alt++] = all[a];
                    for (int q = first; q < last && dx->n_alt < NE_MAX; q++)
                        dx->alt[dx->n_alt++] = da->alt[q];
                }
            }
        }
    }
out_free:
    free(s);
    return st;
}

static tw_status select_effects(doctor_ctx *c, dview *views, size_t nv, dresult *res,
                                tw_error *err)
{
    tw_status st = TW_OK;
    allstats *s = malloc(sizeof *s);
    if (!s)
        return TW_ENOMEM;
    const unsigned all_mask = (1u << c->ne) - 1u;
    int set[KMAX], k = 0;
    unsigned excluded = 0;
    res->n_steps = 0;
    res->rejected = -1;
    res->reject_reason[0] = '\0';
    for (size_t j = 0; j < c->ne; j++)
        res->theta[j] = *(const double *)((const char *)&c->veh->effects + c->fx[j].offset);

    while (k < c->opt->max_effects && k < KMAX - 2) {
        if ((st = state_stats(c, views, nv, res->theta, all_mask, s, err)))
            goto out_free;
        /* the current model: residual of the linearisation point itself */
        fit_eval cur;
        evaluate(c, s, set, 0, &cur);
        double n_eff = n_effective(c, views, nv, set, 0, cur.beta, NULL);
        /* screen every candidate added to the current set */
        fit_eval best = {0}, cand[NE_MAX];
        int bj = -1;
        for (size_t j = 0; j < c->ne; j++) {
            cand[j].ok = 0;
            if ((excluded >> j) & 1u)
                continue;
            int in_set = 0;
            for (int i = 0; i < k; i++)
                in_set |= set[i] == (int)j;
            if (in_set)
                continue;
            int idx[KMAX];
            memcpy(idx, set, (size_t)k * sizeof *idx);
            idx[k] = (int)j;
            evaluate(c, s, idx, k + 1, &cand[j]);
            if (cand[j].ok && (bj < 0 || cand[j].rss < best.rss)) {
                best = cand[j];
                bj = (int)j;
            }
        }
        if (bj < 0)
            break;
        /* the best few by the linear screen get a nonlinear (Gauss-Newton)
         * refit: the maps and the regen limit make some signatures bend */
        int top[SCREEN_TOP], n_top = 0;
        for (int m = 0; m < SCREEN_TOP; m++) {
            int pick = -1;
            for (size_t j = 0; j < c->ne; j++) {
                int taken = 0;
                for (int q = 0; q < n_top; q++)
                    taken |= top[q] == (int)j;
                if (!cand[j].ok || taken)
                    continue;
                if (pick < 0 || cand[j].rss < cand[pick].rss)
                    pick = (int)j;
            }
            if (pick >= 0)
                top[n_top++] = pick;
        }
        double best_theta[NE_MAX], t = 0.0, value = 0.0;
        fit_eval nl[NE_MAX];
        bj = -1;
        for (int m = 0; m < n_top; m++) {
            int j = top[m];
            double th[NE_MAX];
            int idx[KMAX];
            memcpy(th, res->theta, c->ne * sizeof *th);
            memcpy(idx, set, (size_t)k * sizeof *idx);
            idx[k] = j;
            /* in-sample RSS at the converged point (beta ~ 0 there) */
            if ((st = refit_eval(c, views, nv, idx, k + 1, th, s, &nl[j], err)))
                goto out_free;
            if (!nl[j].ok)
                continue;
            if (bj < 0 || nl[j].rss < nl[bj].rss) {
                bj = j;
                memcpy(best_theta, th, c->ne * sizeof *th);
                double se[KMAX];
                hac_se(c, views, nv, idx, k + 1, nl[j].beta, se);
                value = th[j] + nl[j].beta[k];
                t = (value - res->theta[j]) / se[k];
                n_eff = n_effective(c, views, nv, idx, k + 1, nl[j].beta, NULL);
            }
        }
        if (bj < 0)
            break;
        best = nl[bj];
        for (int m = 0; m < n_top; m++) /* alternatives compare refitted RSS */
            cand[top[m]] = nl[top[m]];
        double gain = (cur.rss - best.rss) / cur.rss;
        double bic_delta = n_eff * log(best.rss / cur.rss) + log(n_eff);
        const vehicle_effect_info *e = &c->fx[bj];
        const char *why = NULL;
        if (!(fabs(t) >= c->opt->t_min))
            why = "not significant (HAC t below threshold)";
        else if (!(gain >= c->opt->min_gain))
            why = "improves the fit too little";
        else if (!(bic_delta < 0.0))
            why = "BIC does not improve";
        else if (!(best.cv_rss < cur.cv_rss))
            why = "does not improve the held-out data";
        else if (value <= e->fit_min || value >= e->max)
            why = "fitted value outside its physical bounds";
        if (why) {
            res->rejected = bj;
            res->rejected_t = t;
            res->rejected_gain = gain;
            snprintf(res->reject_reason, sizeof res->reject_reason, "%s", why);
            break;
        }
        /* can the data tell bj from an alternative? */
        dstep *step = &res->steps[res->n_steps];
        memset(step, 0, sizeof *step);
        step->dep = -1;
        step->effect = bj;
        const double eff_ratio = n_eff / best.n; /* n_eff per sample */
        if ((st = find_alternatives(c, views, nv, set, k, bj, res->theta, &best, cand, excluded,
                                    eff_ratio, s, step->alt, &step->n_alt, err)))
            goto out_free;
        step->ambiguous = step->n_alt > 0;
        step->rmse_before = rmse(cur.rss, cur.n);
        step->gain_rel = gain;
        step->bic_delta = bic_delta;
        step->t = t;
        set[k++] = bj;
        if (step->ambiguous)
            for (int a = 0; a < step->n_alt; a++)
                excluded |= 1u << step->alt[a];
        /* the joint nonlinear refit of everything selected so far */
        memcpy(res->theta, best_theta, c->ne * sizeof *best_theta);
        if ((st = state_stats(c, views, nv, res->theta, 0, s, err)))
            goto out_free;
        fit_eval after;
        evaluate(c, s, set, 0, &after);
        step->rmse_after = rmse(after.rss, after.n);
        step->holdout_rmse_after = rmse(after.cv_rss, after.cv_n);
        step->err_pct_after = after.err_pct;
        res->n_steps++;
    }
    /* values and intervals of the final set at its linearisation point */
    if (k > 0) {
        if ((st = state_stats(c, views, nv, res->theta, all_mask, s, err)))
            goto out_free;
        fit_eval fin;
        evaluate(c, s, set, k, &fin);
        double se[KMAX];
        hac_se(c, views, nv, set, k, fin.beta, se);
        for (int i = 0; i < res->n_steps; i++) {
            dstep *step = &res->steps[i];
            int pos = -1;
            for (int m = 0; m < k; m++)
                if (set[m] == step->effect)
                    pos = m;
            /* at the converged point fin.beta is ~0: value = theta */
            step->value = res->theta[step->effect] + (pos >= 0 ? fin.beta[pos] : 0.0);
            double sd = pos >= 0 ? se[pos] : INFINITY;
            step->ci_lo = step->value - 1.96 * sd;
            step->ci_hi = step->value + 1.96 * sd;
            step->t = (step->value - c->fx[step->effect].baseline) / sd;
        }
    }
out_free:
    free(s);
    return st;
}

/* ---- residual bins (step 1, "where") ----------------------------------- */

enum { BIN_N = 18, WHERE_MAX = 8 }; /* bins; plain-words lines at most */
static const char *const bin_names[BIN_N] = {
    "standing still",
    "moving below 20 km/h",
    "moving at 20-40 km/h",
    "moving at 40-60 km/h",
    "moving above 60 km/h",
    "accelerating above 30 km/h",
    "accelerating below 30 km/h",
    "braking",
    "cruising",
    "uphill (above 2 %)",
    "downhill (below -2 %)",
    "on the flat (within 2 %)",
    "in propulsion",
    "regenerating",
    "regenerating at the torque limit",
    "in the first 10 % of the trip",
    "in the middle of the trip",
    "in the last 10 % of the trip",
};

typedef struct bin_acc {
    double n, sum, sum2;
} bin_acc;

/* Bins of the residual P_meas - P(theta) over the given views (fitting and
 * held-out alike). Appends {condition, share_of_samples, mean_residual_w,
 * t, significant} objects to all_bins and the significant ones, in plain
 * words, to where. */
static tw_status residual_bins(doctor_ctx *c, dview *views, size_t nv, const double *theta,
                               cJSON *where, cJSON *all_bins, tw_error *err)
{
    bin_acc acc[BIN_N];
    memset(acc, 0, sizeof acc);
    double s0 = 0.0, s1 = 0.0, ntot = 0.0;
    set_theta(c, theta);
    for (size_t i = 0; i < nv; i++) {
        dview *v = &views[i];
        const trip_channels *ch = v->ch;
        double *f = malloc(3 * v->n * sizeof *f);
        if (!f)
            return TW_ENOMEM;
        double *tau = f + v->n, *lim = f + 2 * v->n;
        sim_input in = {.n = ch->n, .dt_s = ch->dt_s, .speed_mps = ch->speed_mps,
                        .slope_rad = ch->slope_rad,
                        .voltage_v = ch->has_voltage ? ch->voltage_v : NULL,
                        .seg_start = ch->seg_start, .payload_kg = v->payload_kg};
        sim_output out = {.p_bat_w = v->p, .f_total_n = f, .motor_torque_nm = tau,
                          .regen_limit_nm = lim};
        tw_status st = sim_run(c->work, &in, &out, err);
        if (st) {
            free(f);
            return st;
        }
        double prev = 0.0;
        for (size_t t = 0; t < v->n; t++) {
            double r = ch->p_meas_w[t] - v->p[t];
            double kmh = ch->speed_mps[t] * 3.6;
            double a = (t > 0 && !ch->seg_start[t]) ? ch->speed_mps[t] - ch->speed_mps[t - 1] : 0.0;
            double grade = tan(ch->slope_rad[t]) * 100.0;
            double frac = (double)t / (double)v->n;
            int moving = ch->speed_mps[t] >= 0.5;
            int in_bin[BIN_N] = {0};
            in_bin[0] = !moving;
            in_bin[1] = moving && kmh < 20.0;
            in_bin[2] = moving && kmh >= 20.0 && kmh < 40.0;
            in_bin[3] = kmh >= 40.0 && kmh < 60.0;
            in_bin[4] = kmh >= 60.0;
            in_bin[5] = a > 0.3 && kmh > 30.0;
            in_bin[6] = a > 0.3 && kmh <= 30.0;
            in_bin[7] = a < -0.3;
            in_bin[8] = moving && fabs(a) <= 0.3;
            in_bin[9] = moving && grade > 2.0;
            in_bin[10] = moving && grade < -2.0;
            in_bin[11] = moving && fabs(grade) <= 2.0;
            in_bin[12] = moving && f[t] >= 0.0;
            in_bin[13] = moving && f[t] < 0.0 && tau[t] > -lim[t] + 1e-9;
            in_bin[14] = moving && f[t] < 0.0 && lim[t] > 0.0 && tau[t] <= -lim[t] + 1e-9;
            in_bin[15] = frac < 0.1;
            in_bin[16] = frac >= 0.1 && frac < 0.9;
            in_bin[17] = frac >= 0.9;
            for (int b = 0; b < BIN_N; b++)
                if (in_bin[b]) {
                    acc[b].n += 1.0;
                    acc[b].sum += r;
                    acc[b].sum2 += r * r;
                }
            s0 += r * r;
            if (t > 0)
                s1 += r * prev;
            prev = r;
            ntot += 1.0;
        }
        free(f);
    }
    double rho = s0 > 0.0 ? s1 / s0 : 0.0;
    rho = rho < 0.0 ? 0.0 : (rho > 0.999 ? 0.999 : rho);
    const double eff = (1.0 - rho) / (1.0 + rho); /* n_eff / n */
    /* the significant bins go to `where` largest mean first */
    int order[BIN_N], n_sig = 0;
    for (int b = 0; b < BIN_N; b++)
        order[b] = b;
    for (int a = 1; a < BIN_N; a++) /* insertion sort by |mean|, descending */
        for (int q = a; q > 0; q--) {
            double ma = acc[order[q]].n > 0 ? fabs(acc[order[q]].sum / acc[order[q]].n) : 0.0;
            double mb = acc[order[q - 1]].n > 0 ? fabs(acc[order[q - 1]].sum / acc[order[q - 1]].n) : 0.0;
            if (ma <= mb)
                break;
            int tmp = order[q];
            order[q] = order[q - 1];
            order[q - 1] = tmp;
        }
    for (int ob = 0; ob < BIN_N; ob++) {
        const int b = order[ob];
        if (acc[b].n < 2.0)
            continue;
        double mean = acc[b].sum / acc[b].n;
        double var = acc[b].sum2 / acc[b].n - mean * mean;
        double neff = acc[b].n * eff;
        double tstat = var > 0.0 ? mean / sqrt(var / (neff > 2.0 ? neff : 2.0)) : 0.0;
        double share = acc[b].n / ntot;
        int sig = fabs(tstat) >= 3.0 && fabs(mean) >= 5.0 && share >= 0.01;
        cJSON *o = cJSON_CreateObject();
        if (!o || !cJSON_AddItemToArray(all_bins, o))
            return TW_ENOMEM;
        if (!cJSON_AddStringToObject(o, "condition", bin_names[b]) ||
            !cJSON_AddNumberToObject(o, "share_of_samples", share) ||
            !cJSON_AddNumberToObject(o, "mean_residual_w", mean) ||
            !cJSON_AddNumberToObject(o, "t", tstat) || !cJSON_AddBoolToObject(o, "significant", sig))
            return TW_ENOMEM;
        if (!sig || !where || n_sig >= WHERE_MAX)
            continue;
        n_sig++;
        char text[200];
        snprintf(text, sizeof text, "%s: the model %s by %.0f W on average", bin_names[b],
                 mean > 0.0 ? "under-predicts" : "over-predicts", fabs(mean));
        cJSON *w = cJSON_CreateObject();
        if (!w || !cJSON_AddItemToArray(where, w))
            return TW_ENOMEM;
        if (!cJSON_AddStringToObject(w, "condition", bin_names[b]) ||
            !cJSON_AddNumberToObject(w, "share_of_samples", share) ||
            !cJSON_AddNumberToObject(w, "mean_residual_w", mean) ||
            !cJSON_AddNumberToObject(w, "t", tstat) || !cJSON_AddStringToObject(w, "text", text))
            return TW_ENOMEM;
    }
    return TW_OK;
}

/* ---- exact metrics at theta -------------------------------------------- */

typedef struct summary {
    double rss, n, e_sim, e_meas;
} summary;

static tw_status summarise(doctor_ctx *c, dview *views, size_t nv, const double *theta,
                           int holdout, summary *out, tw_error *err)
{
    memset(out, 0, sizeof *out);
    set_theta(c, theta);
    for (size_t i = 0; i < nv; i++) {
        dview *v = &views[i];
        if (v->holdout != holdout)
            continue;
        tw_status st = sim_view(c, v, v->tmp, err);
        if (st)
            return st;
        for (size_t t = 0; t < v->n; t++) {
            double r = v->ch->p_meas_w[t] - v->tmp[t];
            out->rss += r * r;
            out->e_sim += v->tmp[t];
            out->e_meas += v->ch->p_meas_w[t];
        }
        out->n += (double)v->n;
    }
    return TW_OK;
}

static int add_metrics(cJSON *o, const char *key, double rmse_w, double err_pct,
                       double h_rmse, double h_err)
{
    cJSON *m = cJSON_AddObjectToObject(o, key);
    return m && cJSON_AddNumberToObject(m, "rmse_w", rmse_w) &&
           cJSON_AddNumberToObject(m, "wh_per_km_error_pct", err_pct) &&
           cJSON_AddNumberToObject(m, "holdout_rmse_w", h_rmse) &&
           cJSON_AddNumberToObject(m, "holdout_wh_per_km_error_pct", h_err);
}

/* Baseline/final block: exact re-simulation on fitting trips; held-out: the
 * explicit held-out trips re-simulated, or the cross-validated linear
 * predictions of ev (leave-one-trip-out). */
static tw_status metrics_block(doctor_ctx *c, dview *views, size_t nv, const double *theta,
                               const fit_eval *ev, cJSON *report, const char *key,
                               tw_error *err)
{
    summary fit, hold;
    tw_status st = summarise(c, views, nv, theta, 0, &fit, err);
    if (st)
        return st;
    double h_rmse, h_err;
    if (c->has_explicit_holdout) {
        if ((st = summarise(c, views, nv, theta, 1, &hold, err)))
            return st;
        h_rmse = rmse(hold.rss, hold.n);
        h_err = (hold.e_sim - hold.e_meas) / hold.e_meas * 100.0;
    } else {
        h_rmse = rmse(ev->cv_rss, ev->cv_n);
        h_err = ev->cv_err_pct;
    }
    if (!add_metrics(report, key, rmse(fit.rss, fit.n),
                     (fit.e_sim - fit.e_meas) / fit.e_meas * 100.0, h_rmse, h_err))
        return TW_ENOMEM;
    return TW_OK;
}

static tw_status build_report(doctor_ctx *c, dview *views, size_t nv, const dresult *r,
                              const double *theta0, cJSON *report, tw_error *err)
{
    tw_status st;
    allstats *s = malloc(sizeof *s);
    if (!s)
        return TW_ENOMEM;
    int set[KMAX], k = 0;
    for (int i = 0; i < r->n_steps; i++)
        set[k++] = r->steps[i].effect;

    /* baseline at theta0 and final at r->theta (linear CV at each point) */
    fit_eval ev0, ev1;
    if ((st = state_stats(c, views, nv, theta0, 0, s, err)))
        goto out_free;
    evaluate(c, s, set, 0, &ev0);
    if ((st = metrics_block(c, views, nv, theta0, &ev0, report, "baseline", err)))
        goto out_free;
    unsigned mask = 0;
    for (int i = 0; i < k; i++)
        mask |= 1u << set[i];
    if ((st = state_stats(c, views, nv, r->theta, mask, s, err)))
        goto out_free;
    evaluate(c, s, set, 0, &ev1);
    /* leave-one-out at the final point: refit the final set per fold */
    fit_eval evk;
    evaluate(c, s, set, k, &evk);
    if (evk.ok) {
        ev1.cv_rss = evk.cv_rss;
        ev1.cv_n = evk.cv_n;
        ev1.cv_err_pct = evk.cv_err_pct;
    }
    /* but with zero change at the final point, only explicit holdouts are exact */

    cJSON *where = cJSON_AddArrayToObject(report, "where");
    cJSON *bins = cJSON_AddArrayToObject(report, "bins");
    if (!where || !bins) {
        st = TW_ENOMEM;
        goto out_free;
    }
    if ((st = residual_bins(c, views, nv, theta0, where, bins, err)))
        goto out_free;

    cJSON *steps = cJSON_AddArrayToObject(report, "steps");
    cJSON *named = cJSON_AddArrayToObject(report, "named");
    cJSON *amb = cJSON_AddArrayToObject(report, "ambiguous");
    cJSON *pe = cJSON_AddObjectToObject(report, "profile_effects");
    if (!steps || !named || !amb || !pe) {
        st = TW_ENOMEM;
        goto out_free;
    }
    for (int i = 0; i < r->n_steps; i++) {
        const dstep *d = &r->steps[i];
        const vehicle_effect_info *e = &c->fx[d->effect];
        cJSON *o = cJSON_CreateObject();
        if (!o || !cJSON_AddItemToArray(steps, o)) {
            st = TW_ENOMEM;
            goto out_free;
        }
        char evidence[1024];
        int len = snprintf(evidence, sizeof evidence,
                           "HAC t = %.1f (%d s lags); fit RSS -%.1f %%; BIC %+.0f; held-out RMSE "
                           "%.1f -> %.1f W",
                           d->t, c->opt->hac_lags_s, 100.0 * d->gain_rel, d->bic_delta,
                           i == 0 ? rmse(ev0.cv_rss, ev0.cv_n) : r->steps[i - 1].holdout_rmse_after,
                           d->holdout_rmse_after);
        if (d->other_ok && len > 0 && (size_t)len < sizeof evidence) {
            int same = d->other_value * (d->value - e->baseline) > 0 ||
                       (d->other_value - e->baseline) * (d->value - e->baseline) > 0;
            len += snprintf(evidence + len, sizeof evidence - (size_t)len,
                            "; with the %s pre-processing: %.4g %s (t = %.1f)%s",
                            c->opt->preprocess == DOCTOR_PP_DIAGNOSTIC ? "profile's" : "diagnostic",
                            d->other_value, e->unit, d->other_t,
                            same && fabs(d->other_t) >= c->opt->t_min / 2.0
                                ? ": the evidence survives"
                                : ": the evidence does NOT survive a change of pre-processing");
        }
        if (c->opt->preprocess != DOCTOR_PP_DIAGNOSTIC && d->fragile && len > 0 &&
            (size_t)len < sizeof evidence)
            len += snprintf(evidence + len, sizeof evidence - (size_t)len,
                            ": FRAGILE, not named");
        if (d->weak_alone && len > 0 && (size_t)len < sizeof evidence)
            len += snprintf(evidence + len, sizeof evidence - (size_t)len,
                            "; without the effects that are not named it is no longer "
                            "significant (t = %.1f) or no longer shrinks the gap: not named",
                            d->t_alone);
        if (c->opt->preprocess == DOCTOR_PP_DIAGNOSTIC && len > 0 && (size_t)len < sizeof evidence)
            len += snprintf(evidence + len, sizeof evidence - (size_t)len,
                            "; with grade sigma %.0f m instead of %.0f m: %.4g %s (t = %.1f)%s",
                            c->alt_sigma, c->slope_sigma, d->alt_value, e->unit, d->alt_t,
                            d->fragile ? ": FRAGILE, the evidence depends on how the slope is "
                                         "estimated; not named"
                                       : ": stable");
        if (d->implausible && len > 0 && (size_t)len < sizeof evidence) {
            const char *why;
            plausible_limit(c->veh, e->parameter, &why);
            len += snprintf(evidence + len, sizeof evidence - (size_t)len,
                            "; IMPLAUSIBLE for this vehicle (beyond %s, %.4g %s): more likely "
                            "something outside the candidates, such as efficiency maps that do "
                            "not fit the vehicle; not named",
                            why, d->limit, e->unit);
        }
        if (d->ambiguous && d->dep >= 0 && len > 0 && (size_t)len < sizeof evidence)
            len += snprintf(evidence + len, sizeof evidence - (size_t)len,
                            "; needed only alongside %s, itself ambiguous: with an "
                            "alternative in its place this effect is not needed",
                            c->fx[d->dep].id);
        if (d->ambiguous && len > 0 && (size_t)len < sizeof evidence) {
            len += snprintf(evidence + len, sizeof evidence - (size_t)len,
                            "; the data cannot tell it from:");
            for (int a = 0; a < d->n_alt && len > 0 && (size_t)len < sizeof evidence; a++)
                len += snprintf(evidence + len, sizeof evidence - (size_t)len, " %s",
                                c->fx[d->alt[a]].id);
        }
        if (!cJSON_AddStringToObject(o, "effect", e->id) ||
            !cJSON_AddStringToObject(o, "parameter", e->parameter) ||
            !cJSON_AddNumberToObject(o, "value", d->value) ||
            !cJSON_AddStringToObject(o, "unit", e->unit)) {
            st = TW_ENOMEM;
            goto out_free;
        }
        cJSON *ci = cJSON_AddArrayToObject(o, "ci95");
        if (!ci || !cJSON_AddItemToArray(ci, cJSON_CreateNumber(d->ci_lo)) ||
            !cJSON_AddItemToArray(ci, cJSON_CreateNumber(d->ci_hi)) ||
            !cJSON_AddNumberToObject(o, "rmse_w_before", d->rmse_before) ||
            !cJSON_AddNumberToObject(o, "rmse_w_after", d->rmse_after) ||
            !cJSON_AddNumberToObject(o, "holdout_rmse_w_after", d->holdout_rmse_after) ||
            !cJSON_AddNumberToObject(o, "wh_per_km_error_pct_after", d->err_pct_after) ||
            !cJSON_AddNumberToObject(o, "t", d->t) ||
            !cJSON_AddBoolToObject(o, "ambiguous", d->ambiguous) ||
            !cJSON_AddBoolToObject(o, "fragile", d->fragile) ||
            !cJSON_AddBoolToObject(o, "weak_alone", d->weak_alone) ||
            !cJSON_AddBoolToObject(o, "implausible", d->implausible) ||
            !cJSON_AddStringToObject(o, "evidence", evidence)) {
            st = TW_ENOMEM;
            goto out_free;
        }
        if (d->ambiguous) {
            cJSON *g = cJSON_CreateObject();
            if (!g || !cJSON_AddItemToArray(amb, g)) {
                cJSON_Delete(g);
                st = TW_ENOMEM;
                goto out_free;
            }
            cJSON *ids = cJSON_AddArrayToObject(g, "effects");
            if (!ids || !cJSON_AddItemToArray(ids, cJSON_CreateString(e->id))) {
                st = TW_ENOMEM;
                goto out_free;
            }
            for (int a = 0; a < d->n_alt; a++)
                if (!cJSON_AddItemToArray(ids, cJSON_CreateString(c->fx[d->alt[a]].id))) {
                    st = TW_ENOMEM;
                    goto out_free;
                }
            if (!cJSON_AddStringToObject(g, "reason",
                                         "these effects change the simulated power in ways the "
                                         "data cannot tell apart; none is named")) {
                st = TW_ENOMEM;
                goto out_free;
            }
        } else if (!step_named(d)) {
            /* reported in steps, not named */
        } else if (!cJSON_AddItemToArray(named, cJSON_CreateString(e->id)) ||
                   !cJSON_AddNumberToObject(pe, e->parameter, d->value)) {
            st = TW_ENOMEM;
            goto out_free;
        }
    }
    if (r->rejected >= 0) {
        cJSON *rj = cJSON_AddObjectToObject(report, "next_candidate");
        if (!rj || !cJSON_AddStringToObject(rj, "effect", c->fx[r->rejected].id) ||
            !cJSON_AddNumberToObject(rj, "t", r->rejected_t) ||
            !cJSON_AddNumberToObject(rj, "gain", r->rejected_gain) ||
            !cJSON_AddStringToObject(rj, "rejected_because", r->reject_reason)) {
            st = TW_ENOMEM;
            goto out_free;
        }
    }
    if (cJSON_GetArraySize(named) == 0 &&
        !cJSON_AddStringToObject(report, "message", "no missing effect found")) {
        st = TW_ENOMEM;
        goto out_free;
    }
    /* final metrics with only the named effects (what apply would give) */
    double theta_named[NE_MAX];
    int named_set[KMAX], kn = 0;
    unsigned named_mask = 0;
    memcpy(theta_named, theta0, c->ne * sizeof *theta_named);
    for (int i = 0; i < r->n_steps; i++)
        if (step_named(&r->steps[i])) {
            theta_named[r->steps[i].effect] = r->steps[i].value;
            named_set[kn++] = r->steps[i].effect;
            named_mask |= 1u << r->steps[i].effect;
        }
    fit_eval *use = &ev1, evn;
    if (kn < k && !c->has_explicit_holdout) {
        /* some steps are not named: the cross-validated held-out figures
         * must be those of the named effects alone, as the fitting ones are
         * (ev1 holds the model with every step, ambiguous ones included) */
        if ((st = state_stats(c, views, nv, theta_named, named_mask, s, err)))
            goto out_free;
        evaluate(c, s, named_set, 0, &evn);
        fit_eval evk_named;
        evaluate(c, s, named_set, kn, &evk_named);
        if (kn > 0 && evk_named.ok) {
            evn.cv_rss = evk_named.cv_rss;
            evn.cv_n = evk_named.cv_n;
            evn.cv_err_pct = evk_named.cv_err_pct;
        }
        use = &evn;
    }
    if ((st = metrics_block(c, views, nv, theta_named, use, report, "final", err)))
        goto out_free;
    cJSON *where_after = cJSON_AddArrayToObject(report, "where_after");
    cJSON *bins_after = cJSON_AddArrayToObject(report, "bins_after");
    if (!where_after || !bins_after) {
        st = TW_ENOMEM;
        goto out_free;
    }
    st = residual_bins(c, views, nv, theta_named, where_after, bins_after, err);
out_free:
    free(s);
    return st;
}

/* ---- entry ------------------------------------------------------------- */

/* The diagnostic pre-processing of one trip into *diag (a copy of veh):
 * speed smoothing off when speed comes from motor rpm; per-second distance
 * unsmoothed; grade from the line of elevation against distance travelled
 * with sigma slope_m metres (preprocess slope_sigma_m), or raw dh / dx
 * when slope_m is 0. Time-domain grade smoothing is what biases payload
 * (model.md section 4), and over distance a window covers the same stretch
 * of road at any speed and averages altitude noise while standing. */
static void diag_view(const vehicle *veh, const trip_raw *raw, double slope_m, vehicle *diag)
{
    *diag = *veh;
    diag->preprocess.speed_sigma_s = raw->ch[TRIP_CH_RPM] ? 0.0 : veh->preprocess.speed_sigma_s;
    diag->preprocess.distance_sigma_s = diag->preprocess.elevation_sigma_s = 0.0;
    diag->preprocess.slope_sigma_m = slope_m;
}

/* The diagnostic view's grade sigma. Among SLOPE_SIGMAS_M, *best_m leaves
 * the smallest baseline residual on the fitting trips: the grade with the
 * least error (0 with exact GPS, more smoothing with more altitude noise).
 * That balance is struck for the residual, where noise and attenuation both
 * cost; in the mass-shaped signatures they pull opposite ways (noise towards
 * less mass, errors-in-variables; attenuation of real hills towards more),
 * and they cancel one step (1.5x) below it: measured at 0.3, 1 and 2 m of
 * altitude noise, docs/doctor.md. OUT *sigma_m = that one step below (*best_m
 * when it is 0 or the smallest), *best_m the residual's best (the robustness
 * view). scratch is a pipeline_result the caller owns (reused). */
static tw_status choose_slope_sigma(const vehicle *veh, const doctor_trip *trips, size_t n,
                                    vehicle *diag, pipeline_result *scratch, double *sigma_m,
                                    double *best_m, tw_error *err)
{
    static const double sigmas[] = SLOPE_SIGMAS_M;
    double best = INFINITY;
    size_t kbest = 0;
    for (size_t k = 0; k < sizeof sigmas / sizeof sigmas[0]; k++) {
        double rss = 0.0;
        for (size_t i = 0; i < n; i++) {
            if (trips[i].holdout)
                continue;
            diag_view(veh, trips[i].raw, sigmas[k], diag);
            tw_status st = pipeline_run(trips[i].raw, diag, trips[i].payload_kg, scratch, err);
            if (st)
                return st;
            if (!scratch->ch.has_p_meas)
                continue;
            for (size_t t = 0; t < scratch->ch.n; t++) {
                double r = scratch->ch.p_meas_w[t] - scratch->p_bat_w[t];
                rss += r * r;
            }
        }
        if (rss < best) {
            best = rss;
            kbest = k;
        }
    }
    *best_m = sigmas[kbest];
    *sigma_m = kbest > 1 ? sigmas[kbest - 1] : sigmas[kbest];
    pipeline_result_free(scratch);
    pipeline_result_init(scratch);
    return TW_OK;
}

static void view_free(dview *v, size_t ne)
{
    free(v->p);
    free(v->y);
    free(v->tmp);
    for (size_t j = 0; j < ne; j++)
        free(v->sig[j]);
}

static tw_status view_alloc(dview *v, size_t ne)
{
    size_t n = v->n;
    v->p = malloc(n * sizeof(double));
    v->y = malloc(n * sizeof(double));
    v->tmp = malloc(n * sizeof(double));
    int ok = v->p && v->y && v->tmp;
    for (size_t j = 0; j < ne; j++) {
        v->sig[j] = malloc(n * sizeof(double));
        ok = ok && v->sig[j];
    }
    return ok ? TW_OK : TW_ENOMEM;
}

/* Statistics of the residual with column col's contribution delta taken
 * back out (linearised): y' = y + delta s_col. OUT *dst. */
static void stats_without(const doctor_ctx *c, const allstats *src, int col, double delta,
                          allstats *dst)
{
    *dst = *src;
    fstats *all[FOLD_MAX + 1];
    const fstats *from[FOLD_MAX + 1];
    int nf = 0;
    for (int f = 0; f < src->n_folds; f++) {
        all[nf] = &dst->fold[f];
        from[nf++] = &src->fold[f];
    }
    all[nf] = &dst->hold;
    from[nf++] = &src->hold;
    for (int f = 0; f < nf; f++) {
        const fstats *a = from[f];
        fstats *d = all[f];
        d->yy = a->yy + 2.0 * delta * a->b[col] + delta * delta * a->G[col][col];
        for (size_t m = 0; m < c->ne; m++)
            d->b[m] = a->b[m] + delta * a->G[m][col];
        d->e_sim = a->e_sim - delta * a->sx[col];
    }
}

/* Exchange pass: could another effect stand in for a selected step? Each
 * step is tried against every unselected effect (linear screen at the
 * current point, then a nonlinear refit); a replacement that fits better
 * takes the step's place (forward selection can pick a single effect that
 * mimics two true ones first), and one the data cannot tell from the step
 * makes the step ambiguous. */
static tw_status exchange_steps(doctor_ctx *c, dview *views, size_t nv, dresult *res,
                                const double *theta0, tw_error *err)
{
    tw_status st = TW_OK;
    allstats *s = malloc(sizeof *s), *s2 = malloc(sizeof *s2);
    if (!s || !s2) {
        free(s);
        free(s2);
        return TW_ENOMEM;
    }
    const unsigned all_mask = (1u << c->ne) - 1u;
    for (int pass = 0; pass < 3 && res->n_steps > 0; pass++) {
        int set[KMAX], k = res->n_steps, changed = 0;
        for (int i = 0; i < k; i++)
            set[i] = res->steps[i].effect;
        if ((st = state_stats(c, views, nv, res->theta, all_mask, s, err)))
            goto out_free;
        fit_eval cur;
        evaluate(c, s, set, k, &cur);
        if (!cur.ok)
            break;
        cur.rss = rss_of_sum(c, s, set, k, cur.beta);
        double n_eff = n_effective(c, views, nv, set, k, cur.beta, NULL);
        for (int i = 0; i < k && !changed; i++) {
            /* the residual as if step i had not been added */
            stats_without(c, s, set[i], res->theta[set[i]] - theta0[set[i]], s2);
            for (size_t j = 0; j < c->ne && !changed; j++) {
                int in_set = 0;
                for (int m = 0; m < k; m++)
                    in_set |= set[m] == (int)j;
                if (in_set)
                    continue;
                int idx[KMAX];
                memcpy(idx, set, (size_t)k * sizeof *idx);
                idx[i] = (int)j;
                fit_eval e;
                evaluate(c, s2, idx, k, &e);
                if (!e.ok)
                    continue;
                /* clearly worse even on the linear screen: no contender */
                if (e.rss >= cur.rss && told_apart(c, &cur, &e, n_eff / cur.n, 0.0))
                    continue;
                /* the linear screen prefers j, or cannot tell: refit for real (a
                 * nonlinear effect such as headwind, 2 k w v + k w^2, is
                 * under-rated by its signature at the baseline) */
                double th[NE_MAX];
                memcpy(th, res->theta, c->ne * sizeof *th);
                th[set[i]] = theta0[set[i]];
                fit_eval ne_;
                if ((st = refit_eval(c, views, nv, idx, k, th, s, &ne_, err)))
                    goto out_free;
                if (!ne_.ok)
                    continue;
                if (told_apart(c, &ne_, &cur, n_eff / cur.n, 0.0)) {
                    /* clearly better: j takes the step's place */
                    memcpy(res->theta, th, c->ne * sizeof *th);
                    res->steps[i].effect = (int)j;
                    res->steps[i].value = th[j];
                    res->steps[i].ambiguous = 0;
                    res->steps[i].n_alt = 0;
                    changed = 1;
                } else if (!told_apart(c, &cur, &ne_, n_eff / cur.n, 0.0) &&
                           res->steps[i].n_alt < NE_MAX) {
                    res->steps[i].ambiguous = 1;
                    res->steps[i].alt[res->steps[i].n_alt++] = (int)j;
                }
                /* the refit moved the views' state: rebuild before going on */
                if (!changed) {
                    if ((st = state_stats(c, views, nv, res->theta, all_mask, s, err)))
                        goto out_free;
                    stats_without(c, s, set[i], res->theta[set[i]] - theta0[set[i]], s2);
                }
            }
        }
        if (!changed)
            break;
    }
out_free:
    free(s);
    free(s2);
    return st;
}

/* Joint refit of the selected set on another view, from theta: OUT the
 * values, t-statistics and HAC standard errors per step (any may be NULL). */
static tw_status values_on(doctor_ctx *c, dview *views, size_t nv, const dresult *r,
                           const double *theta, double *value, double *t, double *se,
                           tw_error *err)
{
    int set[KMAX];
    double th[NE_MAX], sd[KMAX];
    for (int i = 0; i < r->n_steps; i++)
        set[i] = r->steps[i].effect;
    memcpy(th, theta, c->ne * sizeof *th);
    tw_status st = refit(c, views, nv, set, r->n_steps, th, err);
    if (st)
        return st;
    allstats *s = malloc(sizeof *s);
    if (!s)
        return TW_ENOMEM;
    stats_build(c, views, nv, s);
    fit_eval fe;
    evaluate(c, s, set, r->n_steps, &fe);
    free(s);
    hac_se(c, views, nv, set, r->n_steps, fe.beta, sd);
    for (int i = 0; i < r->n_steps; i++) {
        double v = th[set[i]] + (fe.ok ? fe.beta[i] : 0.0);
        if (value)
            value[i] = v;
        if (t)
            t[i] = (v - c->fx[set[i]].baseline) / sd[i];
        if (se)
            se[i] = sd[i];
    }
    return TW_OK;
}

tw_status doctor_run(const vehicle *veh, const doctor_trip *trips, size_t n,
                     const doctor_options *opt_in, cJSON **report_out, vehicle *calibrated,
                     tw_error *err)
{
    doctor_options opt;
    if (opt_in)
        opt = *opt_in;
    else
        doctor_options_default(&opt);
    tw_status st = TW_OK;
    size_t ne;
    doctor_ctx c = {.veh = veh, .opt = &opt, .fx = vehicle_effect_infos(&ne)};
    c.ne = ne;
    pipeline_result *pr = NULL;
    dview *views = NULL;
    vehicle *diag = NULL;
    cJSON *report = NULL;
    dresult *res = NULL, *res_other = NULL;
    if (n == 0)
        return tw_error_set(err, TW_EINVAL, 0, "trips", "the doctor needs at least one trip");
    if (n > FOLD_MAX * 4)
        return tw_error_set(err, TW_ETOOBIG, 0, "trips", "at most %d trips", FOLD_MAX * 4);
    if (ne > NE_MAX)
        return TW_EINTERNAL;
    c.work = malloc(sizeof *c.work);
    diag = malloc(sizeof *diag);
    pr = calloc(N_VIEWS * n, sizeof *pr);
    views = calloc(N_VIEWS * n, sizeof *views);
    res = calloc(1, sizeof *res);
    res_other = calloc(1, sizeof *res_other);
    if (!c.work || !diag || !pr || !views || !res || !res_other) {
        st = TW_ENOMEM;
        goto out_free;
    }
    size_t n_fit = 0;
    for (size_t i = 0; i < n; i++) {
        n_fit += !trips[i].holdout;
        c.has_explicit_holdout |= trips[i].holdout;
    }
    if (n_fit == 0) {
        st = tw_error_set(err, TW_EINVAL, 0, "trips", "every trip is held out: nothing to fit");
        goto out_free;
    }
    if (n_fit > FOLD_MAX) {
        st = tw_error_set(err, TW_ETOOBIG, 0, "trips", "at most %d fitting trips", FOLD_MAX);
        goto out_free;
    }
    c.n_folds = c.has_explicit_holdout ? 1 : (n_fit == 1 ? SINGLE_TRIP_BLOCKS : (int)n_fit);

    double slope_sigma;
    pipeline_result_init(&pr[0]);
    double best_sigma;
    st = choose_slope_sigma(veh, trips, n, diag, &pr[0], &slope_sigma, &best_sigma, err);
    if (st)
        goto out_free;

    /* three views: 0 diagnostic, 1 the profile's, 2 diagnostic with another
     * slope smoothing (does the evidence survive it?) */
    const double alt_sigma = best_sigma > slope_sigma ? best_sigma
                                                      : slope_sigma > 0.0 ? slope_sigma * SLOPE_SIGMA_STEP
                                                                          : 25.0;
    c.slope_sigma = slope_sigma;
    c.alt_sigma = alt_sigma;
    int fold = 0;
    for (size_t i = 0; i < n; i++) {
        for (int w = 0; w < N_VIEWS; w++) {
            pipeline_result *p = &pr[N_VIEWS * i + (size_t)w];
            pipeline_result_init(p);
            if (w == 1)
                *diag = *veh;
            else
                diag_view(veh, trips[i].raw, w == 0 ? slope_sigma : alt_sigma, diag);
            st = pipeline_run(trips[i].raw, diag, trips[i].payload_kg, p, err);
            if (st) {
                char msg[TW_ERROR_MESSAGE_MAX];
                snprintf(msg, sizeof msg, "%s", err ? err->message : "");
                tw_error_set(err, st, err ? err->line : 0, NULL, "trip %s: %s",
                             trips[i].id ? trips[i].id : "?", msg);
                goto out_free;
            }
            if (!p->ch.has_p_meas) {
                st = tw_error_set(err, TW_ENODATA, 0, NULL,
                                  "trip %s has no measured battery power",
                                  trips[i].id ? trips[i].id : "?");
                goto out_free;
            }
            dview *v = &views[(size_t)w * n + i];
            v->src = &trips[i];
            v->ch = &p->ch;
            v->n = p->ch.n;
            v->payload_kg = isnan(trips[i].payload_kg) ? veh->payload_kg : trips[i].payload_kg;
            v->holdout = trips[i].holdout;
            v->fold = trips[i].holdout || c.has_explicit_holdout ? 0 : (n_fit == 1 ? -1 : fold);
            if ((st = view_alloc(v, ne))) {
                goto out_free;
            }
        }
        if (!trips[i].holdout)
            fold++;
    }
    const int diag_sel = opt.preprocess == DOCTOR_PP_DIAGNOSTIC;
    dview *sel = diag_sel ? views : views + n;
    dview *oth = diag_sel ? views + n : views;
    dview *alt = views + 2 * n;

    double theta0[NE_MAX];
    for (size_t j = 0; j < ne; j++)
        theta0[j] = *(const double *)((const char *)&veh->effects + c.fx[j].offset);
    st = select_effects(&c, sel, n, res, err);
    if (st)
        goto out_free;
    /* backward elimination: a step made redundant by later ones (joint |t|
     * below the threshold) drops out, weakest first */
    while (res->n_steps > 0) {
        double v[KMAX], t[KMAX];
        st = values_on(&c, sel, n, res, res->theta, v, t, NULL, err);
        if (st)
            goto out_free;
        int weakest = -1;
        for (int i = 0; i < res->n_steps; i++)
            if (!(fabs(t[i]) >= opt.t_min) && (weakest < 0 || fabs(t[i]) < fabs(t[weakest])))
                weakest = i;
        for (int i = 0; i < res->n_steps; i++) {
            res->theta[res->steps[i].effect] = v[i];
            res->steps[i].value = v[i];
        }
        if (weakest < 0)
            break;
        res->theta[res->steps[weakest].effect] = theta0[res->steps[weakest].effect];
        memmove(&res->steps[weakest], &res->steps[weakest + 1],
                (size_t)(res->n_steps - weakest - 1) * sizeof res->steps[0]);
        res->n_steps--;
    }
    st = exchange_steps(&c, sel, n, res, theta0, err);
    if (!st)
        st = recheck_ambiguous(&c, sel, n, res, theta0, err);
    if (!st)
        st = recheck_dependents(&c, sel, n, res, theta0, err);
    if (st)
        goto out_free;
    /* does the evidence survive other pre-processing? */
    if (res->n_steps > 0) {
        double v_sel[KMAX], t_sel[KMAX], se_sel[KMAX], v_oth[KMAX], t_oth[KMAX], se_oth[KMAX],
            v_alt[KMAX], t_alt[KMAX], se_alt[KMAX];
        st = values_on(&c, sel, n, res, res->theta, v_sel, t_sel, se_sel, err);
        if (!st) {
            /* backward elimination and the exchange pass changed the set since
             * select_effects computed the values and intervals: the final
             * set's own, jointly */
            for (int i = 0; i < res->n_steps; i++) {
                dstep *d = &res->steps[i];
                const vehicle_effect_info *fx = &c.fx[d->effect];
                /* bounded: the joint linear step may cross a bound */
                v_sel[i] = v_sel[i] < fx->fit_min ? fx->fit_min
                           : v_sel[i] > fx->max   ? fx->max
                                                  : v_sel[i];
                d->value = res->theta[d->effect] = v_sel[i];
                d->t = t_sel[i];
                d->ci_lo = v_sel[i] - 1.96 * se_sel[i];
                d->ci_hi = v_sel[i] + 1.96 * se_sel[i];
            }
        }
        if (!st)
            st = values_on(&c, oth, n, res, res->theta, v_oth, t_oth, se_oth, err);
        if (!st && diag_sel)
            st = values_on(&c, alt, n, res, res->theta, v_alt, t_alt, se_alt, err);
        if (st)
            goto out_free;
        for (int i = 0; i < res->n_steps; i++) {
            dstep *d = &res->steps[i];
            d->other_value = v_oth[i];
            d->other_t = t_oth[i];
            d->other_ok = isfinite(d->other_t);
            /* diagnostic selection: checked against another slope smoothing;
             * profile selection: against the diagnostic view */
            d->alt_value = diag_sel ? v_alt[i] : v_oth[i];
            d->alt_t = diag_sel ? t_alt[i] : t_oth[i];
            double se_a = diag_sel ? se_alt[i] : se_oth[i];
            double base = c.fx[d->effect].baseline;
            double tol = 0.25 * fabs(d->value - base) +
                         2.0 * sqrt(se_sel[i] * se_sel[i] + se_a * se_a);
            d->fragile = !(fabs(d->alt_t) >= opt.t_min / 2.0 &&
                           (d->alt_value - base) * (d->value - base) > 0.0 &&
                           fabs(d->alt_value - d->value) <= tol);
        }
    }
    /* sizes this vehicle cannot have are not named (plausible_limit) */
    for (int i = 0; i < res->n_steps; i++) {
        dstep *d = &res->steps[i];
        const char *why;
        d->implausible = is_implausible(veh, &c.fx[d->effect], d->value, &d->limit, &why);
    }
    /* the named effects alone (ambiguous, fragile and implausible ones at
     * baseline): their values are what apply would set, and each must still
     * be significant */
    {
        dresult *named = res_other; /* reused as scratch */
        memset(named, 0, sizeof *named);
        int map[KMAX];
        for (int i = 0; i < res->n_steps; i++)
            if (!res->steps[i].ambiguous && !res->steps[i].fragile && !res->steps[i].implausible) {
                map[named->n_steps] = i;
                named->steps[named->n_steps++] = res->steps[i];
            }
        memcpy(named->theta, theta0, ne * sizeof(double));
        for (int i = 0; i < named->n_steps; i++)
            named->theta[named->steps[i].effect] = named->steps[i].value;
        if (named->n_steps > 0) {
            double t[KMAX];
            st = values_on(&c, sel, n, named, named->theta, NULL, t, NULL, err);
            if (st)
                goto out_free;
            for (int i = 0; i < named->n_steps; i++) {
                dstep *d = &res->steps[map[i]];
                d->t_alone = t[i];
                d->weak_alone = !(fabs(t[i]) >= opt.t_min);
            }
            /* and applying them (joint values, the others at baseline:
             * named->theta) must shrink the gap on the fitting and the
             * held-out trips: the RMSE on both, and the |energy error| on
             * the held-out trips (the fitting ones when none is given): a
             * smaller RMSE bought with a worse Wh/km is not a found effect */
            const double *th = named->theta;
            summary f0, f1, h0, h1;
            st = summarise(&c, sel, n, theta0, 0, &f0, err);
            if (!st)
                st = summarise(&c, sel, n, th, 0, &f1, err);
            if (!st)
                st = summarise(&c, sel, n, theta0, 1, &h0, err);
            if (!st)
                st = summarise(&c, sel, n, th, 1, &h1, err);
            if (st)
                goto out_free;
            const summary *e0 = h0.n > 0.0 ? &h0 : &f0, *e1 = h0.n > 0.0 ? &h1 : &f1;
            int worse = f1.rss >= f0.rss || (h0.n > 0.0 && h1.rss >= h0.rss) ||
                        fabs(e1->e_sim - e1->e_meas) > fabs(e0->e_sim - e0->e_meas);
            for (int i = 0; worse && i < named->n_steps; i++)
                res->steps[map[i]].weak_alone = 1;
        }
    }
    report = cJSON_CreateObject();
    if (!report) {
        st = TW_ENOMEM;
        goto out_free;
    }
    st = build_report(&c, sel, n, res, theta0, report, err);
    if (st)
        goto out_free;
    cJSON *info = cJSON_AddObjectToObject(report, "method");
    if (!info ||
        !cJSON_AddStringToObject(info, "preprocess",
                                 opt.preprocess == DOCTOR_PP_DIAGNOSTIC
                                     ? "diagnostic (speed smoothing off for rpm speed; grade "
                                       "over distance travelled, slope_sigma_m)"
                                     : "profile") ||
        !cJSON_AddStringToObject(info, "holdout",
                                 c.has_explicit_holdout ? "given held-out trips"
                                 : n_fit == 1 ? "three contiguous blocks of the trip (linearised)"
                                              : "leave-one-trip-out (linearised)") ||
        !cJSON_AddNumberToObject(info, "fitting_trips", (double)n_fit) ||
        !cJSON_AddNumberToObject(info, "heldout_trips", (double)(n - n_fit)) ||
        !cJSON_AddNumberToObject(info, "t_min", opt.t_min) ||
        !cJSON_AddNumberToObject(info, "slope_sigma_m", slope_sigma)) {
        st = TW_ENOMEM;
        goto out_free;
    }
    if (calibrated) {
        *calibrated = *veh;
        for (int i = 0; i < res->n_steps; i++)
            if (step_named(&res->steps[i]))
                *theta_ptr(calibrated, &c.fx[res->steps[i].effect]) = res->steps[i].value;
    }
    *report_out = report;
    report = NULL;
out_free:
    cJSON_Delete(report);
    if (views)
        for (size_t i = 0; i < N_VIEWS * n; i++)
            view_free(&views[i], ne);
    if (pr)
        for (size_t i = 0; i < N_VIEWS * n; i++)
            pipeline_result_free(&pr[i]);
    free(views);
    free(pr);
    free(diag);
    free(c.work);
    free(res);
    free(res_other);
    return st;
}

tw_status doctor_apply(vehicle *veh, const cJSON *report, tw_error *err)
{
    const cJSON *pe = cJSON_GetObjectItemCaseSensitive(report, "profile_effects");
    if (!cJSON_IsObject(pe) || !pe->child)
        return tw_error_set(err, TW_ENODATA, 0, NULL, "the report names no effect to apply");
    const cJSON *it;
    cJSON_ArrayForEach(it, pe)
    {
        const vehicle_effect_info *e = vehicle_effect_find(it->string);
        if (!e || !cJSON_IsNumber(it))
            return tw_error_set(err, TW_EINVAL, 0, it->string, "unknown effect '%s'", it->string);
        *(double *)((char *)&veh->effects + e->offset) = it->valuedouble;
    }
    return vehicle_validate(veh, err);
}

static int sinkf(int (*sink)(void *, const char *, size_t), void *ctx, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));
static int sinkf(int (*sink)(void *, const char *, size_t), void *ctx, const char *fmt, ...)
{
    char buf[1024];
    va_list ap;
    va_start(ap, fmt);
    int len = vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    if (len < 0)
        return -1;
    return sink(ctx, buf, (size_t)len < sizeof buf ? (size_t)len : sizeof buf - 1);
}

static double num(const cJSON *o, const char *k)
{
    const cJSON *x = cJSON_GetObjectItemCaseSensitive(o, k);
    return cJSON_IsNumber(x) ? x->valuedouble : NAN;
}

tw_status doctor_format_text(const cJSON *r, int (*sink)(void *, const char *, size_t), void *ctx)
{
    const cJSON *b = cJSON_GetObjectItemCaseSensitive(r, "baseline");
    const cJSON *f = cJSON_GetObjectItemCaseSensitive(r, "final");
    int bad = 0;
    bad |= sinkf(sink, ctx, "Model doctor\n\n1. Where the model and the measurement disagree\n");
    const cJSON *w;
    int any = 0;
    cJSON_ArrayForEach(w, cJSON_GetObjectItemCaseSensitive(r, "where"))
    {
        const cJSON *t = cJSON_GetObjectItemCaseSensitive(w, "text");
        bad |= sinkf(sink, ctx, "   - %s (%.0f %% of samples)\n", cJSON_IsString(t) ? t->valuestring : "?",
                     100.0 * num(w, "share_of_samples"));
        any = 1;
    }
    if (!any)
        bad |= sinkf(sink, ctx, "   no condition stands out\n");
    bad |= sinkf(sink, ctx, "\n2. Effects examined (forward selection)\n");
    any = 0;
    cJSON_ArrayForEach(w, cJSON_GetObjectItemCaseSensitive(r, "steps"))
    {
        const cJSON *ci = cJSON_GetObjectItemCaseSensitive(w, "ci95");
        const cJSON *amb = cJSON_GetObjectItemCaseSensitive(w, "ambiguous");
        const cJSON *frag = cJSON_GetObjectItemCaseSensitive(w, "fragile");
        const cJSON *weak = cJSON_GetObjectItemCaseSensitive(w, "weak_alone");
        const cJSON *impl = cJSON_GetObjectItemCaseSensitive(w, "implausible");
        bad |= sinkf(sink, ctx, "   %s %s = %.4g %s, 95 %% [%.4g, %.4g]%s\n      %s\n",
                     cJSON_GetObjectItemCaseSensitive(w, "effect")->valuestring,
                     cJSON_GetObjectItemCaseSensitive(w, "parameter")->valuestring,
                     num(w, "value"), cJSON_GetObjectItemCaseSensitive(w, "unit")->valuestring,
                     cJSON_GetArrayItem(ci, 0)->valuedouble, cJSON_GetArrayItem(ci, 1)->valuedouble,
                     cJSON_IsTrue(amb)    ? "  (AMBIGUOUS: not named)"
                     : cJSON_IsTrue(frag) ? "  (FRAGILE: not named)"
                     : cJSON_IsTrue(weak) ? "  (NOT SIGNIFICANT ALONE: not named)"
                     : cJSON_IsTrue(impl) ? "  (IMPLAUSIBLE: not named)"
                                          : "",
                     cJSON_GetObjectItemCaseSensitive(w, "evidence")->valuestring);
        any = 1;
    }
    const cJSON *nc = cJSON_GetObjectItemCaseSensitive(r, "next_candidate");
    if (nc)
        bad |= sinkf(sink, ctx, "   next candidate %s not added: %s (t = %.1f)\n",
                     cJSON_GetObjectItemCaseSensitive(nc, "effect")->valuestring,
                     cJSON_GetObjectItemCaseSensitive(nc, "rejected_because")->valuestring,
                     num(nc, "t"));
    bad |= sinkf(sink, ctx, "\n3. Named: ");
    any = 0;
    cJSON_ArrayForEach(w, cJSON_GetObjectItemCaseSensitive(r, "named"))
    {
        bad |= sinkf(sink, ctx, "%s%s", any ? ", " : "", w->valuestring);
        any = 1;
    }
    bad |= sinkf(sink, ctx, "%s\n", any ? "" : "none (no missing effect found)");
    bad |= sinkf(sink, ctx,
                 "\n4. Before -> after            fitting trips          held-out\n"
                 "   RMSE (W)                   %8.1f -> %-8.1f   %8.1f -> %.1f\n"
                 "   Wh/km error (%%)            %+8.2f -> %+-8.2f   %+8.2f -> %+.2f\n",
                 num(b, "rmse_w"), num(f, "rmse_w"), num(b, "holdout_rmse_w"),
                 num(f, "holdout_rmse_w"), num(b, "wh_per_km_error_pct"),
                 num(f, "wh_per_km_error_pct"), num(b, "holdout_wh_per_km_error_pct"),
                 num(f, "holdout_wh_per_km_error_pct"));
    return bad ? TW_EIO : TW_OK;
}
