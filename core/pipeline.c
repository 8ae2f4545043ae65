/* pipeline.c - one trip from raw channels to results (preprocess, sim, metrics). */
#include "pipeline.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#define SIM_ARRAYS(XX)                                                                 \
    XX(accel_mps2) XX(f_slope_n) XX(f_aero_n) XX(f_roll_n) XX(f_acc_n) XX(f_total_n)   \
    XX(wheel_torque_nm) XX(motor_rpm) XX(motor_torque_nm) XX(regen_limit_nm)           \
    XX(brake_power_w) XX(eta_motor) XX(eta_inverter) XX(p_motor_w) XX(p_motor_loss_w)  \
    XX(p_inv_loss_w) XX(p_bat_w)

void pipeline_result_init(pipeline_result *r)
{
    memset(r, 0, sizeof *r);
    trip_channels_init(&r->ch);
}

void pipeline_result_free(pipeline_result *r)
{
    if (!r)
        return;
    trip_channels_free(&r->ch);
#define FREE_(f) free(r->f);
    SIM_ARRAYS(FREE_)
#undef FREE_
    pipeline_result_init(r);
}

static tw_status reserve(pipeline_result *r, size_t n)
{
    if (n <= r->cap && r->p_bat_w)
        return TW_OK;
#define GROW_(f)                                       \
    {                                                  \
        double *p = realloc(r->f, n * sizeof *p);      \
        if (!p)                                        \
            return TW_ENOMEM;                          \
        r->f = p;                                      \
    }
    SIM_ARRAYS(GROW_)
#undef GROW_
    r->cap = n;
    return TW_OK;
}

tw_status pipeline_run(const trip_raw *raw, const vehicle *veh, double payload_kg,
                       pipeline_result *out, tw_error *err)
{
    tw_status st = preprocess_run(raw, veh, NULL, NULL, &out->ch, err);
    if (st)
        return st;
    const trip_channels *ch = &out->ch;
    st = reserve(out, ch->n);
    if (st)
        return tw_error_set(err, st, 0, NULL, "out of memory for %zu samples", ch->n);
    sim_input in = {
        .n = ch->n,
        .dt_s = ch->dt_s,
        .speed_mps = ch->speed_mps,
        .slope_rad = ch->slope_rad,
        .voltage_v = ch->has_voltage ? ch->voltage_v : NULL,
        .seg_start = ch->seg_start,
        .payload_kg = isnan(payload_kg) ? veh->payload_kg : payload_kg,
    };
    sim_output so = {
#define OUT_(f) .f = out->f,
        SIM_ARRAYS(OUT_)
#undef OUT_
    };
    st = sim_run(veh, &in, &so, err);
    if (st)
        return st;
    return metrics_compute(ch->speed_mps, out->p_bat_w, ch->has_p_meas ? ch->p_meas_w : NULL,
                           ch->n, ch->dt_s, &out->metrics, err);
}

static const char *const series_names_[PIPELINE_SERIES_COUNT] = {
#define NAME_(f, name) name,
    PIPELINE_SERIES_MAP(NAME_)
#undef NAME_
};

const char *pipeline_series_name(int k)
{
    return k >= 0 && k < PIPELINE_SERIES_COUNT ? series_names_[k] : NULL;
}

double pipeline_series_value(const pipeline_result *r, int k, size_t i)
{
    const trip_channels *ch = &r->ch;
    switch (k) {
    case 0:
        return ch->time_s[i];
    case 1:
        return ch->speed_mps[i] * 3.6;
    case 2:
        return ch->slope_rad[i] * 180.0 / M_PI;
    case 3:
        return ch->has_p_meas ? ch->p_meas_w[i] : NAN;
    case 4:
        return r->p_bat_w[i];
    case 5:
        return r->motor_rpm[i];
    case 6:
        return r->motor_torque_nm[i];
    default:
        return NAN;
    }
}

tw_status pipeline_warnings_json(const trip_channels *ch, cJSON **out)
{
    cJSON *a = cJSON_CreateArray();
    if (!a)
        return TW_ENOMEM;
    for (int w = 0; w < PP_WARN_COUNT; w++) {
        if (!(ch->warnings & (1u << w)))
            continue;
        cJSON *o = cJSON_CreateObject();
        if (!o || !cJSON_AddItemToArray(a, o)) {
            cJSON_Delete(o);
            goto fail_delete;
        }
        if (!cJSON_AddStringToObject(o, "code", preprocess_warning_code((preprocess_warning)w)) ||
            !cJSON_AddStringToObject(o, "message", preprocess_warning_text((preprocess_warning)w)))
            goto fail_delete;
        if (w == PP_WARN_SLOPE_OUTLIERS &&
            !cJSON_AddNumberToObject(o, "count", (double)ch->n_slope_outliers))
            goto fail_delete;
        if (w == PP_WARN_DUPLICATE_TIME &&
            !cJSON_AddNumberToObject(o, "count", (double)ch->n_dropped_duplicates))
            goto fail_delete;
        if (w == PP_WARN_GAP_SPLIT &&
            !cJSON_AddNumberToObject(o, "segments", (double)ch->n_segments))
            goto fail_delete;
    }
    *out = a;
    return TW_OK;
fail_delete:
    cJSON_Delete(a);
    return TW_ENOMEM;
}
