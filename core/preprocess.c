/*
 * preprocess.c - raw trip channels to 1 Hz channels (model.md section 4).
 *
 * Order of work: sort by time and drop repeated timestamps; cumulative
 * haversine distance; a 1 Hz grid on whole seconds from the first sample, with
 * the seconds inside gaps longer than max_gap_s left out (each such gap starts
 * a new segment); every channel resampled onto the grid (mean of the samples
 * within +-0.5 s when there are any, else linear interpolation between the
 * neighbouring samples; cumulative distance always by interpolation so the
 * per-second distances add up to the path); speed source; Gaussian smoothing
 * within each segment; slope with the outlier rules; measured power.
 * docs/model.md ("Pre-processing") states each of these decisions.
 */
#include "preprocess.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

static const char *const warn_codes_[] = {
#define PP_CODE_(E, code, text) code,
    PREPROCESS_WARNING_MAP(PP_CODE_)
#undef PP_CODE_
};
static const char *const warn_texts_[] = {
#define PP_TEXT_(E, code, text) text,
    PREPROCESS_WARNING_MAP(PP_TEXT_)
#undef PP_TEXT_
};

const char *preprocess_warning_code(preprocess_warning w)
{
    return (unsigned)w < PP_WARN_COUNT ? warn_codes_[w] : "unknown";
}

const char *preprocess_warning_text(preprocess_warning w)
{
    return (unsigned)w < PP_WARN_COUNT ? warn_texts_[w] : "unknown";
}

void trip_channels_init(trip_channels *c)
{
    memset(c, 0, sizeof *c);
    c->dt_s = 1.0;
}

#define CHANNEL_ARRAYS(XX) \
    XX(time_s) XX(speed_mps) XX(dist_m) XX(elev_m) XX(dh_m) XX(slope_rad) XX(voltage_v) XX(p_meas_w)

void trip_channels_free(trip_channels *c)
{
    if (!c)
        return;
#define FREE_(f) free(c->f);
    CHANNEL_ARRAYS(FREE_)
#undef FREE_
    free(c->seg_start);
    trip_channels_init(c);
}

/* Make room for n samples in every array (keeps capacity across runs). */
static tw_status channels_reserve(trip_channels *c, size_t n)
{
    if (n <= c->cap && c->time_s)
        return TW_OK;
#define GROW_(f)                                       \
    {                                                  \
        double *p = realloc(c->f, n * sizeof *p);      \
        if (!p)                                        \
            return TW_ENOMEM;                          \
        c->f = p;                                      \
    }
    CHANNEL_ARRAYS(GROW_)
#undef GROW_
    unsigned char *s = realloc(c->seg_start, n);
    if (!s)
        return TW_ENOMEM;
    c->seg_start = s;
    c->cap = n;
    return TW_OK;
}

double preprocess_haversine_m(double lat1_deg, double lon1_deg, double lat2_deg, double lon2_deg)
{
    const double d2r = M_PI / 180.0;
    double p1 = lat1_deg * d2r, p2 = lat2_deg * d2r;
    double dp = p2 - p1, dl = (lon2_deg - lon1_deg) * d2r;
    double s1 = sin(dp / 2.0), s2 = sin(dl / 2.0);
    double h = s1 * s1 + cos(p1) * cos(p2) * s2 * s2;
    if (h > 1.0)
        h = 1.0;
    return 2.0 * EARTH_RADIUS_M * asin(sqrt(h));
}

size_t preprocess_gaussian_kernel(double sigma, double *w, size_t cap)
{
    if (!(sigma > 0.0))
        return 0;
    size_t half = (size_t)ceil(3.0 * sigma - 1e-9);
    size_t len = 2 * half + 1;
    if (len > cap)
        return 0;
    double sum = 0.0;
    for (size_t k = 0; k < len; k++) {
        double d = (double)k - (double)half;
        w[k] = exp(-d * d / (2.0 * sigma * sigma));
        sum += w[k];
    }
    for (size_t k = 0; k < len; k++)
        w[k] /= sum;
    return len;
}

#define KERNEL_MAX 1201 /* sigma up to PREPROCESS_SIGMA_MAX_S = 200 samples */

void preprocess_smooth(const double *x, size_t n, double sigma, double *y)
{
    double w[KERNEL_MAX];
    size_t len = preprocess_gaussian_kernel(sigma, w, KERNEL_MAX);
    if (len <= 1) {
        memmove(y, x, n * sizeof *x);
        return;
    }
    size_t half = len / 2;
    for (size_t i = 0; i < n; i++) {
        size_t k0 = i < half ? half - i : 0;           /* first kernel tap inside */
        size_t k1 = i + half >= n ? half + (n - 1 - i) : len - 1; /* last tap inside */
        double sum = 0.0, wsum = 0.0;
        for (size_t k = k0; k <= k1; k++) {
            sum += w[k] * x[i + k - half];
            wsum += w[k];
        }
        y[i] = sum / wsum;
    }
}

/* Smooth each segment of x separately (segments start where seg[i] != 0). */
static void smooth_segments(double *x, size_t n, const unsigned char *seg, double sigma,
                            double *scratch)
{
    if (!(sigma > 0.0))
        return;
    size_t a = 0;
    while (a < n) {
        size_t b = a + 1;
        while (b < n && !seg[b])
            b++;
        preprocess_smooth(x + a, b - a, sigma, scratch);
        memcpy(x + a, scratch, (b - a) * sizeof *x);
        a = b;
    }
}

/* Grade over distance travelled instead of time: in each segment, the slope
 * at second k is the Gaussian-weighted least-squares line of elevation
 * against cumulative distance x, weights exp(-(x_j - x_k)^2 / 2 sigma_m^2)
 * over |x_j - x_k| <= 3 sigma_m. Standing still adds samples at one x (their
 * altitude noise averages out instead of becoming grade), and the window
 * covers the same stretch of road at any speed. x comes from dist, the
 * unsmoothed per-second distance. Seconds at one x form a group (one point
 * of weight n and summed elevation), so a long stop costs one point, not n;
 * non-finite elevations are left out. A window whose distance spread is
 * below sigma_m / 10 (not enough travel) gives grade 0, as does a second
 * without a finite elevation of its own. OUT grade[k] (dh / dx). Returns
 * TW_ENOMEM when the group arrays cannot be allocated. */
static tw_status slope_over_distance(const double *h, const double *dist, size_t n,
                                     const unsigned char *seg, double sigma_m, double *grade)
{
    double *gx = malloc(3 * (n ? n : 1) * sizeof *gx);
    if (!gx)
        return TW_ENOMEM;
    double *gw = gx + n, *gh = gw + n; /* group x, weight (finite samples), sum of h */
    const double reach = 3.0 * sigma_m, inv2s2 = 1.0 / (2.0 * sigma_m * sigma_m);
    const double min_var = 0.01 * sigma_m * sigma_m;
    size_t a = 0;
    while (a < n) {
        size_t b = a + 1;
        while (b < n && !seg[b])
            b++;
        /* groups of seconds at one x */
        size_t ng = 0;
        double x = 0.0;
        for (size_t k = a; k < b; k++) {
            if (k > a && dist[k] > 0.0)
                x += dist[k];
            if (ng == 0 || x != gx[ng - 1]) {
                gx[ng] = x;
                gw[ng] = gh[ng] = 0.0;
                ng++;
            }
            if (isfinite(h[k])) {
                gw[ng - 1] += 1.0;
                gh[ng - 1] += h[k];
            }
        }
        size_t lo = 0, hi = 0, g = 0, done = (size_t)-1; /* window [lo, hi) around group g */
        double line = 0.0;                                /* the grade of group done */
        x = 0.0;
        for (size_t k = a; k < b; k++) {
            if (k > a && dist[k] > 0.0)
                x += dist[k];
            if (x != gx[g])
                g++;
            if (!isfinite(h[k])) {
                grade[k] = 0.0;
                continue;
            }
            if (g != done) { /* the line does not depend on which second of the group */
                while (gx[g] - gx[lo] > reach)
                    lo++;
                if (hi < g + 1)
                    hi = g + 1;
                while (hi < ng && gx[hi] - gx[g] <= reach)
                    hi++;
                /* one pass, offsets from x_k and h_k (|u| <= 3 sigma: no cancellation) */
                double sw = 0.0, sx = 0.0, sh = 0.0, suu = 0.0, suh = 0.0;
                for (size_t j = lo; j < hi; j++) {
                    double u = gx[j] - gx[g], w = exp(-u * u * inv2s2);
                    double wn = w * gw[j], dhs = gh[j] - gw[j] * h[k]; /* group sum of h - h_k */
                    sw += wn;
                    sx += wn * u;
                    sh += w * dhs;
                    suu += wn * u * u;
                    suh += w * u * dhs;
                }
                double sxx = suu - sx * sx / sw, sxh = suh - sx * sh / sw;
                line = sxx > min_var * sw ? sxh / sxx : 0.0;
                done = g;
            }
            grade[k] = line;
        }
        a = b;
    }
    free(gx);
    return TW_OK;
}

typedef struct sample_key {
    double t;
    size_t i;
} sample_key;

static int cmp_key(const void *pa, const void *pb)
{
    const sample_key *a = pa, *b = pb;
    if (a->t < b->t)
        return -1;
    if (a->t > b->t)
        return 1;
    return a->i < b->i ? -1 : (a->i > b->i);
}

/*
 * Resample the sorted series (ts[i], xs[i]), i < n, NaN = missing, onto the
 * grid times gt[k], k < K. mean_bins: mean of the valid samples within
 * [gt - 0.5, gt + 0.5) when there are any; otherwise (or always when
 * mean_bins is 0) linear interpolation between the nearest valid samples on
 * either side, or the nearest one when only one side has any. Returns 0 when
 * the series has no valid sample (out untouched), -1 when out of memory.
 */
static int resample(const double *ts, const double *xs, size_t n, const double *gt, size_t K,
                    int mean_bins, double *out)
{
    /* prev_valid[i]: largest valid index <= i, or n; next_valid[i]: smallest
     * valid index >= i, or n (next_valid[n] = n) */
    size_t *prev_valid = malloc(n * sizeof *prev_valid);
    size_t *next_valid = malloc((n + 1) * sizeof *next_valid);
    int found = 0;
    if (!prev_valid || !next_valid) {
        found = -1;
        goto out_free;
    }
    size_t last = n;
    for (size_t i = 0; i < n; i++) {
        if (xs[i] == xs[i])
            last = i;
        prev_valid[i] = last;
    }
    next_valid[n] = n;
    for (size_t i = n; i-- > 0;)
        next_valid[i] = xs[i] == xs[i] ? i : next_valid[i + 1];
    if (next_valid[0] == n)
        goto out_free;
    found = 1;
    size_t lo = 0, p = 0; /* lo: first ts >= bin start; p: first ts >= g */
    for (size_t k = 0; k < K; k++) {
        double g = gt[k];
        if (mean_bins) {
            while (lo < n && ts[lo] < g - 0.5)
                lo++;
            double sum = 0.0;
            size_t cnt = 0;
            for (size_t i = lo; i < n && ts[i] < g + 0.5; i++)
                if (xs[i] == xs[i]) {
                    sum += xs[i];
                    cnt++;
                }
            if (cnt) {
                out[k] = sum / (double)cnt;
                continue;
            }
        }
        while (p < n && ts[p] < g)
            p++;
        size_t nx = next_valid[p];
        size_t pv = p > 0 ? prev_valid[p - 1] : n;
        if (nx < n && (ts[nx] == g || pv == n))
            out[k] = xs[nx];
        else if (nx == n)
            out[k] = xs[pv];
        else
            out[k] = xs[pv] + (xs[nx] - xs[pv]) * (g - ts[pv]) / (ts[nx] - ts[pv]);
    }
out_free:
    free(prev_valid);
    free(next_valid);
    return found;
}

/* A channel of raw in sorted order (keys), or NULL when absent. */
static double *sorted_channel(const trip_raw *raw, trip_channel ch, const sample_key *keys,
                              size_t n, tw_status *st)
{
    if (!raw->ch[ch])
        return NULL;
    double *x = malloc(n * sizeof *x);
    if (!x) {
        *st = TW_ENOMEM;
        return NULL;
    }
    for (size_t i = 0; i < n; i++)
        x[i] = raw->ch[ch][keys[i].i];
    return x;
}

static int any_valid(const double *x, size_t n)
{
    if (!x)
        return 0;
    for (size_t i = 0; i < n; i++)
        if (x[i] == x[i])
            return 1;
    return 0;
}

tw_status preprocess_run(const trip_raw *raw, const vehicle *veh,
                         preprocess_elevation_fn elevation, void *elevation_ctx,
                         trip_channels *out, tw_error *err)
{
    tw_status st = TW_OK;
    const preprocess_settings *ps = &veh->preprocess;
    sample_key *keys = NULL;
    double *ts = NULL, *grid = NULL, *scratch = NULL, *cum = NULL;
    double *x_lat = NULL, *x_lon = NULL, *x_alt = NULL, *x_spd = NULL, *x_rpm = NULL;
    double *x_volt = NULL, *x_curr = NULL, *x_pow = NULL, *x_pmeas = NULL;
    size_t n = raw->n;

    if (!raw->ch[TRIP_CH_TIME])
        return tw_error_set(err, TW_EPARSE, 0, "time", "the log has no time column");
    if (n < 2)
        return tw_error_set(err, TW_ENODATA, 0, NULL, "a trip needs at least 2 samples");

    /* 1. sort (stable), drop repeated timestamps (keep the first) */
    keys = malloc(n * sizeof *keys);
    if (!keys)
        return TW_ENOMEM;
    unsigned warn = 0;
    for (size_t i = 0; i < n; i++) {
        double t = raw->ch[TRIP_CH_TIME][i];
        if (!isfinite(t)) {
            st = tw_error_set(err, TW_EPARSE, raw->line ? raw->line[i] : (long)i + 1, "time",
                              "time is not a finite number");
            goto out_free;
        }
        keys[i].t = t;
        keys[i].i = i;
        if (i > 0 && t < keys[i - 1].t)
            warn |= 1u << PP_WARN_UNSORTED_TIME;
    }
    if (warn & (1u << PP_WARN_UNSORTED_TIME))
        qsort(keys, n, sizeof *keys, cmp_key);
    size_t m = 0;
    for (size_t i = 0; i < n; i++)
        if (m == 0 || keys[i].t != keys[m - 1].t)
            keys[m++] = keys[i];
    out->n_dropped_duplicates = n - m;
    if (m < n)
        warn |= 1u << PP_WARN_DUPLICATE_TIME;
    n = m;
    if (n < 2) {
        st = tw_error_set(err, TW_ENODATA, 0, "time", "a trip needs at least 2 distinct times");
        goto out_free;
    }
    ts = malloc(n * sizeof *ts);
    if (!ts) {
        st = TW_ENOMEM;
        goto out_free;
    }
    for (size_t i = 0; i < n; i++)
        ts[i] = keys[i].t;
    double t0 = ts[0], span = ts[n - 1] - t0;
    if (span > (double)TRIPIO_MAX_SAMPLES) {
        st = tw_error_set(err, TW_ETOOBIG, 0, "time",
                          "the trip spans %.0f s; at most %d s are accepted", span,
                          TRIPIO_MAX_SAMPLES);
        goto out_free;
    }
    {
        double dts = 0.0;
        for (size_t i = 1; i < n; i++)
            dts += ts[i] - ts[i - 1];
        double mean_dt = dts / (double)(n - 1);
        if (mean_dt < 0.9)
            warn |= 1u << PP_WARN_DOWNSAMPLED;
        else if (mean_dt > 1.1)
            warn |= 1u << PP_WARN_UPSAMPLED;
    }

    x_lat = sorted_channel(raw, TRIP_CH_LAT, keys, n, &st);
    x_lon = sorted_channel(raw, TRIP_CH_LON, keys, n, &st);
    x_alt = sorted_channel(raw, TRIP_CH_ALT, keys, n, &st);
    x_spd = sorted_channel(raw, TRIP_CH_SPEED, keys, n, &st);
    x_rpm = sorted_channel(raw, TRIP_CH_RPM, keys, n, &st);
    x_volt = sorted_channel(raw, TRIP_CH_VOLT, keys, n, &st);
    x_curr = sorted_channel(raw, TRIP_CH_CURR, keys, n, &st);
    x_pow = sorted_channel(raw, TRIP_CH_POWER, keys, n, &st);
    if (st)
        goto out_free;

    /* 2. cumulative haversine distance over the samples with a position */
    int has_gps = x_lat && x_lon && any_valid(x_lat, n) && any_valid(x_lon, n);
    if (has_gps) {
        cum = malloc(n * sizeof *cum);
        if (!cum) {
            st = TW_ENOMEM;
            goto out_free;
        }
        double d = 0.0, plat = NAN, plon = NAN;
        for (size_t i = 0; i < n; i++) {
            if (x_lat[i] != x_lat[i] || x_lon[i] != x_lon[i]) {
                cum[i] = NAN;
                continue;
            }
            if (plat == plat)
                d += preprocess_haversine_m(plat, plon, x_lat[i], x_lon[i]);
            plat = x_lat[i];
            plon = x_lon[i];
            cum[i] = d;
        }
    }

    /* 3. the 1 Hz grid, without the seconds inside long gaps: a first pass
     * counts the kept seconds (memory follows them, not the time span), the
     * second fills the grid */
    const size_t K_all = (size_t)floor(span + 1e-9) + 1;
    size_t K = 0;
    for (int fill = 0; fill < 2; fill++) {
        if (fill) {
            grid = malloc((K ? K : 1) * sizeof *grid);
            if (!grid) {
                st = TW_ENOMEM;
                goto out_free;
            }
            st = channels_reserve(out, K ? K : 1);
            if (st)
                goto out_free;
        }
        size_t kept = 0, gi = 0;
        int in_gap_before = 0;
        for (size_t k = 0; k < K_all; k++) {
            double g = t0 + (double)k;
            while (gi + 1 < n && ts[gi + 1] <= g)
                gi++;
            int dropped = gi + 1 < n && ts[gi] < g && g < ts[gi + 1] &&
                          ts[gi + 1] - ts[gi] > ps->max_gap_s;
            if (dropped) {
                in_gap_before = 1;
                continue;
            }
            if (fill) {
                out->seg_start[kept] = kept == 0 || in_gap_before;
                grid[kept] = g;
                out->time_s[kept] = (double)k;
            }
            in_gap_before = 0;
            kept++;
        }
        K = kept;
    }
    out->n = K;
    out->dt_s = 1.0;
    out->n_segments = 0;
    for (size_t k = 0; k < K; k++)
        out->n_segments += out->seg_start[k];
    if (out->n_segments > 1)
        warn |= 1u << PP_WARN_GAP_SPLIT;
    scratch = malloc(K * sizeof *scratch);
    if (!scratch) {
        st = TW_ENOMEM;
        goto out_free;
    }

    /* per-second distance (raw), from GPS; no sample with both coordinates
     * means no GPS after all */
    if (has_gps) {
        int got = resample(ts, cum, n, grid, K, 0, scratch);
        if (got < 0) {
            st = TW_ENOMEM;
            goto out_free;
        }
        has_gps = got > 0;
    }
    if (has_gps) {
        for (size_t k = 0; k < K; k++)
            out->dist_m[k] = out->seg_start[k] ? 0.0 : scratch[k] - scratch[k - 1];
    }

    /* 4. speed: motor rpm, else the speed column, else GPS distance */
    double *v = out->speed_mps;
    if (any_valid(x_rpm, n)) {
        if (resample(ts, x_rpm, n, grid, K, 1, v) < 0) {
            st = TW_ENOMEM;
            goto out_free;
        }
        double k_rpm = M_PI * veh->wheel_radius_m / (30.0 * veh->sprocket_ratio);
        for (size_t k = 0; k < K; k++)
            v[k] *= k_rpm;
    } else if (any_valid(x_spd, n)) {
        if (resample(ts, x_spd, n, grid, K, 1, v) < 0) {
            st = TW_ENOMEM;
            goto out_free;
        }
        for (size_t k = 0; k < K; k++)
            v[k] /= 3.6;
        warn |= 1u << PP_WARN_SPEED_FROM_GPS_SPEED;
    } else if (has_gps) {
        for (size_t k = 0; k < K; k++)
            v[k] = out->dist_m[k] / out->dt_s;
        warn |= 1u << PP_WARN_SPEED_FROM_DISTANCE;
    } else {
        st = tw_error_set(err, TW_ENODATA, 0, NULL,
                          "no speed source: the log needs motor_rpm, speed_kmh or lat/lon");
        goto out_free;
    }
    for (size_t k = 0; k < K; k++)
        if (v[k] < 0.0) {
            v[k] = 0.0;
            warn |= 1u << PP_WARN_NEGATIVE_SPEED;
        }
    if (!has_gps) /* path length from the (unsmoothed) speed */
        for (size_t k = 0; k < K; k++)
            out->dist_m[k] = out->seg_start[k] ? 0.0 : v[k] * out->dt_s;

    /* elevation: altitude column, else the DEM callback, else flat */
    int has_alt = any_valid(x_alt, n);
    if (has_alt) {
        if (resample(ts, x_alt, n, grid, K, 1, out->elev_m) < 0) {
            st = TW_ENOMEM;
            goto out_free;
        }
    } else if (elevation && has_gps) {
        double *la = scratch, *lo = out->dh_m; /* dh_m is free until below */
        if (resample(ts, x_lat, n, grid, K, 1, la) < 0) {
            st = TW_ENOMEM;
            goto out_free;
        }
        if (resample(ts, x_lon, n, grid, K, 1, lo) < 0) {
            st = TW_ENOMEM;
            goto out_free;
        }
        has_alt = 1;
        for (size_t k = 0; k < K && has_alt; k++)
            if (elevation(elevation_ctx, la[k], lo[k], &out->elev_m[k]) != 0)
                has_alt = 0;
    }
    if (!has_alt) {
        for (size_t k = 0; k < K; k++)
            out->elev_m[k] = 0.0;
        warn |= 1u << PP_WARN_NO_ELEVATION;
    }
    for (size_t k = 0; k < K; k++)
        out->dh_m[k] = out->seg_start[k] ? 0.0 : out->elev_m[k] - out->elev_m[k - 1];

    /* 5. smoothing within segments; the extension's grade over distance
     * (docs/model.md) takes the unsmoothed distance, then dh = grade x the
     * smoothed one so that step 6 gives back atan(grade) */
    smooth_segments(v, K, out->seg_start, ps->speed_sigma_s, scratch);
    if (ps->slope_sigma_m > 0.0) {
        st = slope_over_distance(out->elev_m, out->dist_m, K, out->seg_start, ps->slope_sigma_m,
                                 out->dh_m);
        if (st)
            goto out_free;
    }
    smooth_segments(out->dist_m, K, out->seg_start, ps->distance_sigma_s, scratch);
    if (ps->slope_sigma_m > 0.0)
        for (size_t k = 0; k < K; k++)
            out->dh_m[k] *= out->dist_m[k];
    else
        smooth_segments(out->dh_m, K, out->seg_start, ps->elevation_sigma_s, scratch);

    /* 6. slope with the outlier rules */
    out->n_slope_outliers = 0;
    for (size_t k = 0; k < K; k++) {
        double dx = out->dist_m[k];
        double th = dx < SLOPE_MIN_DX_M ? 0.0 : atan(out->dh_m[k] / dx);
        if (!(fabs(th) <= SLOPE_MAX_RAD)) { /* also NaN (a DEM without a value) */
            th = 0.0;
            out->n_slope_outliers++;
        }
        out->slope_rad[k] = th;
    }
    if (out->n_slope_outliers)
        warn |= 1u << PP_WARN_SLOPE_OUTLIERS;

    /* 8. measured power: V*I per raw sample, else the power column */
    int has_vi = any_valid(x_volt, n) && any_valid(x_curr, n);
    if (has_vi) {
        x_pmeas = malloc(n * sizeof *x_pmeas);
        if (!x_pmeas) {
            st = TW_ENOMEM;
            goto out_free;
        }
        for (size_t i = 0; i < n; i++)
            x_pmeas[i] = x_volt[i] * x_curr[i];
        has_vi = any_valid(x_pmeas, n);
    }
    double *pm_src = has_vi ? x_pmeas : (any_valid(x_pow, n) ? x_pow : NULL);
    if (pm_src) {
        if (resample(ts, pm_src, n, grid, K, 1, out->p_meas_w) < 0) {
            st = TW_ENOMEM;
            goto out_free;
        }
    } else {
        warn |= 1u << PP_WARN_NO_MEASURED_POWER;
    }
    if (any_valid(x_volt, n)) {
        if (resample(ts, x_volt, n, grid, K, 1, out->voltage_v) < 0) {
            st = TW_ENOMEM;
            goto out_free;
        }
    } else {
        warn |= 1u << PP_WARN_NO_VOLTAGE;
    }
    out->has_p_meas = pm_src != NULL;
    out->has_voltage = any_valid(x_volt, n);
    out->time_absolute = raw->time_absolute;
    out->t0_epoch_s = raw->time_absolute ? t0 : 0.0;
    out->warnings = warn;

out_free:
    free(keys);
    free(ts);
    free(grid);
    free(scratch);
    free(cum);
    free(x_lat);
    free(x_lon);
    free(x_alt);
    free(x_spd);
    free(x_rpm);
    free(x_volt);
    free(x_curr);
    free(x_pow);
    free(x_pmeas);
    return st;
}
