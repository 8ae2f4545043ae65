/* analysis.c - sensitivity, scenarios and sweeps (model.md section 8). */
#include "analysis.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "metrics.h"
#include "sim.h"

static double km_per_kwh(double wh_per_km) { return 1000.0 / wh_per_km; }

static void side_fill(sensitivity_side *s, double value, double wh, double base)
{
    s->value = value;
    s->wh_per_km = wh;
    s->delta_wh_per_km = wh - base;
    s->delta_km_per_kwh = km_per_kwh(wh) - km_per_kwh(base);
    s->delta_pct = s->delta_km_per_kwh / km_per_kwh(base) * 100.0;
}

tw_status analysis_sensitivity(const vehicle *veh, const trip_raw *raw, double payload_kg,
                               const char *const *params, size_t n_params, double delta,
                               sensitivity_row *rows, tw_error *err)
{
    if (!(delta > 0.0 && delta < 1.0))
        return tw_error_set(err, TW_EINVAL, 0, "delta", "delta must be within (0, 1), e.g. 0.1");
    tw_status st = TW_OK;
    vehicle *v = malloc(sizeof *v);
    pipeline_result res;
    pipeline_result_init(&res);
    if (!v)
        return TW_ENOMEM;
    *v = *veh;
    st = pipeline_run(raw, v, payload_kg, &res, err);
    if (st)
        goto out_free;
    const double base = res.metrics.sim_wh_per_km;
    for (size_t p = 0; p < n_params; p++) {
        sensitivity_row *row = &rows[p];
        double x0;
        if (vehicle_get(veh, params[p], &x0) != TW_OK) {
            st = tw_error_set(err, TW_EINVAL, 0, params[p], "unknown parameter '%s'", params[p]);
            goto out_free;
        }
        snprintf(row->parameter, sizeof row->parameter, "%s", params[p]);
        row->baseline_value = x0;
        row->baseline_wh_per_km = base;
        for (int side = 0; side < 2; side++) {
            double x = x0 * (side ? 1.0 + delta : 1.0 - delta);
            *v = *veh;
            vehicle_set(v, params[p], x);
            st = vehicle_validate(v, err);
            if (st)
                goto out_free;
            st = pipeline_run(raw, v, payload_kg, &res, err);
            if (st)
                goto out_free;
            side_fill(side ? &row->high : &row->low, x, res.metrics.sim_wh_per_km, base);
        }
    }
out_free:
    pipeline_result_free(&res);
    free(v);
    return st;
}

static double row_span(const sensitivity_row *r)
{
    double a = fabs(r->low.delta_wh_per_km), b = fabs(r->high.delta_wh_per_km);
    return a > b ? a : b;
}

static int cmp_span(const void *pa, const void *pb)
{
    double a = row_span(pa), b = row_span(pb);
    return (a < b) - (a > b);
}

void analysis_sensitivity_sort(sensitivity_row *rows, size_t n)
{
    qsort(rows, n, sizeof *rows, cmp_span);
}

static void scenario_clear(scenario *sc, const char *name)
{
    memset(sc, 0, sizeof *sc);
    snprintf(sc->name, sizeof sc->name, "%s", name);
    sc->hill_slope_deg = 5.0;
    sc->hill_section_m = 500.0;
}

static void scenario_override(scenario *sc, const char *name, double value)
{
    if (sc->n_overrides >= ANALYSIS_MAX_OVERRIDES)
        return;
    snprintf(sc->override_name[sc->n_overrides], sizeof sc->override_name[0], "%s", name);
    sc->override_value[sc->n_overrides++] = value;
}

tw_status analysis_scenario_builtin(const char *name, scenario *sc)
{
    scenario_clear(sc, name);
    if (strcmp(name, "hilly") == 0)
        sc->hilly = 1;
    else if (strcmp(name, "passenger") == 0)
        scenario_override(sc, "payload_kg", 160.0); /* rider 85 kg -> 160 kg */
    else if (strcmp(name, "low_drag") == 0)
        scenario_override(sc, "cda_m2", 0.1824);   /* CdA 0.3865 -> 0.1824 m^2 */
    else if (strcmp(name, "gravel") == 0)
        scenario_override(sc, "rolling_resistance", 0.03); /* Crr 0.01 -> 0.03 */
    else
        return TW_ENOENT;
    return TW_OK;
}

static int override_known(const char *name)
{
    return strcmp(name, "payload_kg") == 0 || strcmp(name, "cda_m2") == 0 ||
           vehicle_param_find(name) || vehicle_effect_find(name);
}

tw_status analysis_scenario_from_json(const cJSON *item, scenario *sc, tw_error *err)
{
    if (cJSON_IsString(item)) {
        if (analysis_scenario_builtin(item->valuestring, sc) != TW_OK)
            return tw_error_set(err, TW_EINVAL, 0, "scenarios",
                                "unknown scenario '%s' (hilly, passenger, low_drag, gravel, or "
                                "{\"name\", \"overrides\"})",
                                item->valuestring);
        return TW_OK;
    }
    const cJSON *name = cJSON_GetObjectItemCaseSensitive(item, "name");
    const cJSON *ov = cJSON_GetObjectItemCaseSensitive(item, "overrides");
    if (!cJSON_IsObject(item) || !cJSON_IsString(name) || strlen(name->valuestring) >= 64 ||
        !cJSON_IsObject(ov))
        return tw_error_set(err, TW_EINVAL, 0, "scenarios",
                            "a custom scenario is {\"name\": \"...\", \"overrides\": {...}}");
    scenario_clear(sc, name->valuestring);
    const cJSON *it;
    cJSON_ArrayForEach(it, ov)
    {
        if (!cJSON_IsNumber(it) || !override_known(it->string))
            return tw_error_set(err, TW_EINVAL, 0, it->string,
                                "override '%s' must be a number for a profile parameter, an "
                                "effect parameter, payload_kg or cda_m2",
                                it->string);
        if (sc->n_overrides >= ANALYSIS_MAX_OVERRIDES)
            return tw_error_set(err, TW_ETOOBIG, 0, "overrides", "at most %d overrides",
                                ANALYSIS_MAX_OVERRIDES);
        scenario_override(sc, it->string, it->valuedouble);
    }
    return TW_OK;
}

/* Simulated Wh/km of the trace with an optional slope array. */
static tw_status run_whkm(const vehicle *v, const trip_channels *ch, double payload_kg,
                          const double *slope, double *p_bat, double *whkm, tw_error *err)
{
    sim_input in = {.n = ch->n, .dt_s = ch->dt_s, .speed_mps = ch->speed_mps,
                    .slope_rad = slope, .voltage_v = ch->has_voltage ? ch->voltage_v : NULL,
                    .seg_start = ch->seg_start, .payload_kg = payload_kg};
    sim_output out = {.p_bat_w = p_bat};
    tw_status st = sim_run(v, &in, &out, err);
    if (st)
        return st;
    trip_metrics m;
    st = metrics_compute(ch->speed_mps, p_bat, NULL, ch->n, ch->dt_s, &m, err);
    *whkm = m.sim_wh_per_km;
    return st;
}

tw_status analysis_scenario_run(const vehicle *veh, const trip_channels *ch, double payload_kg,
                                const scenario *sc, scenario_row *row, tw_error *err)
{
    tw_status st = TW_OK;
    vehicle *v = malloc(sizeof *v);
    double *p = malloc(ch->n * sizeof *p);
    double *slope = NULL;
    if (!v || !p) {
        st = TW_ENOMEM;
        goto out_free;
    }
    if (isnan(payload_kg))
        payload_kg = veh->payload_kg;
    double base;
    st = run_whkm(veh, ch, payload_kg, NULL, p, &base, err);
    if (st)
        goto out_free;
    *v = *veh;
    double payload = payload_kg;
    for (size_t i = 0; i < sc->n_overrides; i++) {
        const char *name = sc->override_name[i];
        double x = sc->override_value[i];
        if (strcmp(name, "payload_kg") == 0)
            payload = x;
        else if (strcmp(name, "cda_m2") == 0)
            v->drag_coefficient = x / v->frontal_area_m2;
        else if (vehicle_set(v, name, x) != TW_OK) {
            st = tw_error_set(err, TW_EINVAL, 0, name, "unknown override '%s'", name);
            goto out_free;
        }
    }
    st = vehicle_validate(v, err);
    if (st)
        goto out_free;
    if (sc->hilly) {
        slope = malloc(ch->n * sizeof *slope);
        if (!slope) {
            st = TW_ENOMEM;
            goto out_free;
        }
        const double th = sc->hill_slope_deg * M_PI / 180.0;
        double x = 0.0; /* m along the trip; sections by distance travelled */
        for (size_t k = 0; k < ch->n; k++) {
            x += ch->speed_mps[k] * ch->dt_s;
            long section = (long)floor(x / sc->hill_section_m);
            slope[k] = section % 2 == 0 ? th : -th;
        }
    }
    double wh;
    st = run_whkm(v, ch, payload, slope, p, &wh, err);
    if (st)
        goto out_free;
    snprintf(row->scenario, sizeof row->scenario, "%s", sc->name);
    row->baseline_wh_per_km = base;
    row->wh_per_km = wh;
    row->delta_wh_per_km = wh - base;
    row->delta_pct = (wh - base) / base * 100.0;
out_free:
    free(v);
    free(p);
    free(slope);
    return st;
}

static int add_side(cJSON *o, const char *key, const sensitivity_side *s)
{
    cJSON *j = cJSON_AddObjectToObject(o, key);
    return j && cJSON_AddNumberToObject(j, "value", s->value) &&
           cJSON_AddNumberToObject(j, "wh_per_km", s->wh_per_km) &&
           cJSON_AddNumberToObject(j, "delta_wh_per_km", s->delta_wh_per_km) &&
           cJSON_AddNumberToObject(j, "delta_km_per_kwh", s->delta_km_per_kwh) &&
           cJSON_AddNumberToObject(j, "delta_pct", s->delta_pct);
}

tw_status analysis_sensitivity_json(const char *trip_id, const sensitivity_row *rows, size_t n,
                                    cJSON *rows_array)
{
    for (size_t i = 0; i < n; i++) {
        cJSON *o = cJSON_CreateObject();
        if (!o || !cJSON_AddItemToArray(rows_array, o)) {
            cJSON_Delete(o);
            return TW_ENOMEM;
        }
        if (!cJSON_AddStringToObject(o, "trip", trip_id) ||
            !cJSON_AddStringToObject(o, "parameter", rows[i].parameter) ||
            !cJSON_AddNumberToObject(o, "baseline_value", rows[i].baseline_value) ||
            !cJSON_AddNumberToObject(o, "baseline_wh_per_km", rows[i].baseline_wh_per_km) ||
            !add_side(o, "low", &rows[i].low) || !add_side(o, "high", &rows[i].high))
            return TW_ENOMEM;
    }
    return TW_OK;
}

tw_status analysis_scenario_json(const char *trip_id, const scenario_row *row, cJSON *rows_array)
{
    cJSON *o = cJSON_CreateObject();
    if (!o || !cJSON_AddItemToArray(rows_array, o)) {
        cJSON_Delete(o);
        return TW_ENOMEM;
    }
    if (!cJSON_AddStringToObject(o, "trip", trip_id) ||
        !cJSON_AddStringToObject(o, "scenario", row->scenario) ||
        !cJSON_AddNumberToObject(o, "baseline_wh_per_km", row->baseline_wh_per_km) ||
        !cJSON_AddNumberToObject(o, "wh_per_km", row->wh_per_km) ||
        !cJSON_AddNumberToObject(o, "delta_wh_per_km", row->delta_wh_per_km) ||
        !cJSON_AddNumberToObject(o, "delta_pct", row->delta_pct))
        return TW_ENOMEM;
    return TW_OK;
}

tw_status analysis_sweep_json(const vehicle *veh, double payload_kg, const double *speeds_kmh,
                              size_t n, cJSON *rows_array, tw_error *err)
{
    for (size_t i = 0; i < n; i++) {
        sim_point pt;
        tw_status st = sim_constant_speed(veh, payload_kg, speeds_kmh[i], &pt, err);
        if (st)
            return st;
        cJSON *row = cJSON_CreateObject();
        if (!row || !cJSON_AddItemToArray(rows_array, row)) {
            cJSON_Delete(row);
            return TW_ENOMEM;
        }
        if (!cJSON_AddNumberToObject(row, "speed_kmh", pt.speed_kmh) ||
            !cJSON_AddNumberToObject(row, "wh_per_km", pt.wh_per_km) ||
            !cJSON_AddNumberToObject(row, "motor_rpm", pt.motor_rpm) ||
            !cJSON_AddNumberToObject(row, "motor_torque_nm", pt.motor_torque_nm) ||
            !cJSON_AddNumberToObject(row, "eta_motor", pt.eta_motor) ||
            !cJSON_AddNumberToObject(row, "eta_inverter", pt.eta_inverter) ||
            !cJSON_AddNumberToObject(row, "p_bat_w", pt.p_bat_w))
            return TW_ENOMEM;
    }
    return TW_OK;
}
