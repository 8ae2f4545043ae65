/*
 * vehicle.c - the vehicle profile: Roam Air defaults, the synthetic default
 * maps, parameters by name, validation and the JSON form.
 */
#include "vehicle.h"

#include <math.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#define PARAM_(name, unit, lo, hi) {#name, unit, offsetof(vehicle, name), lo, hi}

static const vehicle_param_info params_[] = {
    PARAM_(curb_mass_kg, "kg", 1.0, 100000.0),
    PARAM_(payload_kg, "kg", 0.0, 100000.0),
    PARAM_(frontal_area_m2, "m^2", 0.01, 100.0),
    PARAM_(drag_coefficient, "-", 0.0, 5.0),
    PARAM_(rolling_resistance, "-", 0.0, 1.0),
    PARAM_(air_density, "kg/m^3", 0.1, 5.0),
    PARAM_(wheel_radius_m, "m", 0.01, 5.0),
    PARAM_(sprocket_ratio, "-", 0.01, 1000.0),
    PARAM_(chain_efficiency, "-", 0.01, 1.0),
    PARAM_(aux_power_w, "W", 0.0, 1e6),
    PARAM_(regen_max_torque_nm, "Nm", 0.0, 1e5),
    PARAM_(regen_base_speed_rpm, "rpm", 1.0, 1e6),
    PARAM_(regen_min_speed_kmh, "km/h", 0.0, 1000.0),
    PARAM_(nominal_voltage_v, "V", 1.0, 10000.0),
    PARAM_(motor_map_scale, "-", 0.01, 10.0),
    PARAM_(inverter_map_scale, "-", 0.01, 10.0),
    PARAM_(motor_map_sigma, "grid steps", 0.0, 10.0),
    PARAM_(inverter_map_sigma, "grid steps", 0.0, 10.0),
};
#undef PARAM_

#define EFFECT_(id, name, unit, base, lo, hi, fit_lo) \
    {#id, #name, unit, offsetof(vehicle_effects, name), base, lo, hi, fit_lo}

/* Physical bounds: what a calibration may propose for a two-wheeler. */
static const vehicle_effect_info effects_[] = {
    EFFECT_(aux_power, aux_power_delta_w, "W", 0.0, -1000.0, 5000.0, -1000.0),
    EFFECT_(dc_resistance, dc_resistance_ohm, "ohm", 0.0, 0.0, 5.0, 0.0),
    EFFECT_(rotational_inertia, inertial_mass_kg, "kg", 0.0, 0.0, 200.0, 0.0),
    EFFECT_(aero_drag, cda_delta_m2, "m^2", 0.0, -1.0, 2.0, -1.0),
    EFFECT_(rolling_resistance, crr_delta, "-", 0.0, -0.05, 0.1, -0.05),
    EFFECT_(payload, payload_delta_kg, "kg", 0.0, -100.0, 500.0, -100.0), /* -100: no rider */
    EFFECT_(headwind, headwind_ms, "m/s", 0.0, -30.0, 30.0, -30.0),
    EFFECT_(regen_limit, regen_torque_scale, "-", 1.0, 0.0, 10.0, 0.0),
    EFFECT_(drivetrain_drag, drag_torque_nm, "Nm", 0.0, -20.0, 50.0, 0.0), /* fitted >= 0 */
};
#undef EFFECT_

#define PREPROCESS_TIME_KEYS(XX) \
    XX(speed_sigma_s)            \
    XX(distance_sigma_s)         \
    XX(elevation_sigma_s)        \
    XX(max_gap_s)
#define PREPROCESS_KEYS(XX) PREPROCESS_TIME_KEYS(XX) XX(slope_sigma_m)

const vehicle_param_info *vehicle_params(size_t *n)
{
    *n = sizeof params_ / sizeof params_[0];
    return params_;
}

const vehicle_effect_info *vehicle_effect_infos(size_t *n)
{
    *n = sizeof effects_ / sizeof effects_[0];
    return effects_;
}

const vehicle_param_info *vehicle_param_find(const char *name)
{
    for (size_t i = 0; i < sizeof params_ / sizeof params_[0]; i++)
        if (strcmp(params_[i].name, name) == 0)
            return &params_[i];
    return NULL;
}

const vehicle_effect_info *vehicle_effect_find(const char *id_or_parameter)
{
    for (size_t i = 0; i < sizeof effects_ / sizeof effects_[0]; i++)
        if (strcmp(effects_[i].id, id_or_parameter) == 0 ||
            strcmp(effects_[i].parameter, id_or_parameter) == 0)
            return &effects_[i];
    return NULL;
}

/* Address of a named scalar, or NULL. */
static double *scalar_ptr(vehicle *v, const char *name)
{
    const vehicle_param_info *p = vehicle_param_find(name);
    if (p)
        return (double *)((char *)v + p->offset);
    const vehicle_effect_info *e = vehicle_effect_find(name);
    if (e)
        return (double *)((char *)&v->effects + e->offset);
#define PP_PTR_(key)                  \
    if (strcmp(name, #key) == 0)      \
        return &v->preprocess.key;
    PREPROCESS_KEYS(PP_PTR_)
#undef PP_PTR_
    return NULL;
}

tw_status vehicle_get(const vehicle *v, const char *name, double *value)
{
    double *p = scalar_ptr((vehicle *)v, name);
    if (!p)
        return TW_ENOENT;
    *value = *p;
    return TW_OK;
}

tw_status vehicle_set(vehicle *v, const char *name, double value)
{
    double *p = scalar_ptr(v, name);
    if (!p)
        return TW_ENOENT;
    *p = value;
    return TW_OK;
}

void vehicle_effects_baseline(vehicle_effects *e)
{
    for (size_t i = 0; i < sizeof effects_ / sizeof effects_[0]; i++)
        *(double *)((char *)e + effects_[i].offset) = effects_[i].baseline;
}

int vehicle_effects_are_baseline(const vehicle_effects *e)
{
    for (size_t i = 0; i < sizeof effects_ / sizeof effects_[0]; i++)
        if (*(const double *)((const char *)e + effects_[i].offset) != effects_[i].baseline)
            return 0;
    return 1;
}

/* ---- default maps ------------------------------------------------------
 * A physical loss model (docs/model.md, "Default efficiency maps"):
 *   motor:    P_loss = k_cu tau^2 + k_fe omega + k_w omega^2 + P_0
 *   inverter: P_loss = c_0 + c_sw P_in + c_cond tau^2, P_in = tau omega / eta_m
 * eta = P_out / (P_out + P_loss), evaluated at the grid points.
 */
#define MOTOR_K_CU 1.0    /* W/Nm^2, copper (winding resistance) */
#define MOTOR_K_FE 1.2    /* W/(rad/s), hysteresis iron + bearing friction */
#define MOTOR_K_W 0.0     /* W/(rad/s)^2, eddy + windage */
#define MOTOR_P0 20.0     /* W, constant (controller-side magnetising) */
#define INV_C0 15.0       /* W, gate drive and control */
#define INV_C_SW 0.03     /* -, switching loss per watt through */
#define INV_C_COND 0.08   /* W/Nm^2, conduction (phase current^2) */

static const double default_torque_nm[] = {0.5, 1, 2, 3, 4, 5, 10, 15, 20, 25,
                                           30, 35, 40, 45, 50, 55};
static const double default_speed_rpm[] = {250,  500,  750,  1000, 1250, 1500, 1750, 2000,
                                           2250, 2500, 2750, 3000, 3250, 3500, 3750, 4000};
#define N_DEF_T (int)(sizeof default_torque_nm / sizeof default_torque_nm[0])
#define N_DEF_S (int)(sizeof default_speed_rpm / sizeof default_speed_rpm[0])

static double motor_loss_eta(double tau_nm, double omega_rad_s)
{
    double p = tau_nm * omega_rad_s;
    double loss = MOTOR_K_CU * tau_nm * tau_nm + MOTOR_K_FE * omega_rad_s +
                  MOTOR_K_W * omega_rad_s * omega_rad_s + MOTOR_P0;
    return p / (p + loss);
}

static double inverter_loss_eta(double tau_nm, double omega_rad_s)
{
    double p_in = tau_nm * omega_rad_s / motor_loss_eta(tau_nm, omega_rad_s);
    double loss = INV_C0 + INV_C_SW * p_in + INV_C_COND * tau_nm * tau_nm;
    return p_in / (p_in + loss);
}

static void default_map(effmap *m, double (*eta)(double, double))
{
    double e[N_DEF_T * N_DEF_S];
    for (int i = 0; i < N_DEF_T; i++)
        for (int j = 0; j < N_DEF_S; j++)
            e[i * N_DEF_S + j] = eta(default_torque_nm[i], default_speed_rpm[j] * M_PI / 30.0);
    /* cannot fail: the axes and values above are valid */
    (void)effmap_init(m, N_DEF_T, default_torque_nm, N_DEF_S, default_speed_rpm, e, NULL);
}

void vehicle_default_motor_map(effmap *m) { default_map(m, motor_loss_eta); }
void vehicle_default_inverter_map(effmap *m) { default_map(m, inverter_loss_eta); }

void vehicle_default(vehicle *v)
{
    memset(v, 0, sizeof *v);
    snprintf(v->id, sizeof v->id, "roam-air");
    snprintf(v->name, sizeof v->name, "Roam Air (paper 000 Table 1; synthetic maps)");
    v->version = 0;
    v->curb_mass_kg = 153.0;
    v->payload_kg = 85.0;
    v->frontal_area_m2 = 0.773;
    v->drag_coefficient = 0.5;
    v->rolling_resistance = 0.01;
    v->air_density = 0.9896;
    v->wheel_radius_m = 0.2859;
    v->sprocket_ratio = 56.0 / 11.0;
    v->chain_efficiency = 0.931;
    v->aux_power_w = 35.0;
    v->regen_max_torque_nm = 15.0;
    v->regen_base_speed_rpm = 1500.0;
    v->regen_min_speed_kmh = 0.0;
    v->nominal_voltage_v = 72.0;
    v->motor_map_scale = 1.0;
    v->inverter_map_scale = 1.0;
    v->motor_map_sigma = 0.0;
    v->inverter_map_sigma = 0.0;
    vehicle_default_motor_map(&v->motor_map_raw);
    vehicle_default_inverter_map(&v->inverter_map_raw);
    v->motor_map = v->motor_map_raw;
    v->inverter_map = v->inverter_map_raw;
    vehicle_effects_baseline(&v->effects);
    v->preprocess.speed_sigma_s = 1.0;
    v->preprocess.distance_sigma_s = 4.0;
    v->preprocess.elevation_sigma_s = 10.0;
    v->preprocess.max_gap_s = 30.0;
    v->discretization = SIM_BACKWARD;
}

tw_status vehicle_validate(const vehicle *v, tw_error *err)
{
    for (size_t i = 0; i < sizeof params_ / sizeof params_[0]; i++) {
        double x = *(const double *)((const char *)v + params_[i].offset);
        if (!isfinite(x) || x < params_[i].min || x > params_[i].max)
            return tw_error_set(err, TW_ERANGE, 0, params_[i].name,
                                "%s = %g is outside [%g, %g] %s", params_[i].name, x,
                                params_[i].min, params_[i].max, params_[i].unit);
    }
    for (size_t i = 0; i < sizeof effects_ / sizeof effects_[0]; i++) {
        double x = *(const double *)((const char *)&v->effects + effects_[i].offset);
        if (!isfinite(x) || x < effects_[i].min || x > effects_[i].max)
            return tw_error_set(err, TW_ERANGE, 0, effects_[i].parameter,
                                "effect %s = %g is outside [%g, %g] %s", effects_[i].parameter,
                                x, effects_[i].min, effects_[i].max, effects_[i].unit);
    }
#define PP_CHECK_(key)                                                                    \
    if (!isfinite(v->preprocess.key) || v->preprocess.key < 0.0 || v->preprocess.key > 600.0) \
        return tw_error_set(err, TW_ERANGE, 0, #key, "preprocess.%s = %g is outside [0, 600] s", \
                            #key, v->preprocess.key);
    PREPROCESS_TIME_KEYS(PP_CHECK_)
#undef PP_CHECK_
    if (!isfinite(v->preprocess.slope_sigma_m) ||
        !(v->preprocess.slope_sigma_m == 0.0 || v->preprocess.slope_sigma_m >= 1.0) ||
        v->preprocess.slope_sigma_m > PREPROCESS_SLOPE_SIGMA_MAX_M)
        return tw_error_set(err, TW_ERANGE, 0, "slope_sigma_m",
                            "preprocess.slope_sigma_m = %g must be 0 (off) or in [1, %g] m",
                            v->preprocess.slope_sigma_m, PREPROCESS_SLOPE_SIGMA_MAX_M);
    if (v->preprocess.speed_sigma_s > PREPROCESS_SIGMA_MAX_S ||
        v->preprocess.distance_sigma_s > PREPROCESS_SIGMA_MAX_S ||
        v->preprocess.elevation_sigma_s > PREPROCESS_SIGMA_MAX_S)
        return tw_error_set(err, TW_ERANGE, 0, "preprocess",
                            "smoothing sigmas must be at most %g s", PREPROCESS_SIGMA_MAX_S);
    if (!(v->curb_mass_kg + v->payload_kg + v->effects.payload_delta_kg > 0.0))
        return tw_error_set(err, TW_ERANGE, 0, "payload_delta_kg",
                            "curb mass + payload + payload_delta_kg must be > 0 kg");
    if (v->preprocess.max_gap_s < 1.0)
        return tw_error_set(err, TW_ERANGE, 0, "max_gap_s", "preprocess.max_gap_s must be >= 1 s");
    if (v->id[0] == '\0')
        return tw_error_set(err, TW_EINVAL, 0, "id", "the profile needs an id");
    for (const char *c = v->id; *c; c++) {
        int ok = (*c >= 'a' && *c <= 'z') || (*c >= 'A' && *c <= 'Z') || (*c >= '0' && *c <= '9') ||
                 *c == '-' || *c == '_' || *c == '.';
        if (!ok)
            return tw_error_set(err, TW_EINVAL, 0, "id",
                                "id '%s' may hold only letters, digits, '-', '_' and '.'", v->id);
    }
    return TW_OK;
}

/* ---- JSON -------------------------------------------------------------- */

tw_status effmap_to_json(const effmap *m, cJSON **out)
{
    cJSON *o = cJSON_CreateObject();
    if (!o)
        return TW_ENOMEM;
    cJSON *t = cJSON_AddArrayToObject(o, "torque_nm");
    cJSON *s = cJSON_AddArrayToObject(o, "speed_rpm");
    cJSON *e = cJSON_AddArrayToObject(o, "efficiency");
    if (!t || !s || !e)
        goto fail_delete;
    for (int i = 0; i < m->torque.n; i++)
        if (!cJSON_AddItemToArray(t, cJSON_CreateNumber(m->torque.v[i])))
            goto fail_delete;
    for (int j = 0; j < m->speed.n; j++)
        if (!cJSON_AddItemToArray(s, cJSON_CreateNumber(m->speed.v[j])))
            goto fail_delete;
    for (int i = 0; i < m->torque.n; i++) {
        cJSON *row = cJSON_CreateArray();
        if (!row || !cJSON_AddItemToArray(e, row)) {
            cJSON_Delete(row);
            goto fail_delete;
        }
        for (int j = 0; j < m->speed.n; j++) {
            double x = effmap_at(m, i, j);
            cJSON *c = x == x ? cJSON_CreateNumber(x) : cJSON_CreateNull();
            if (!cJSON_AddItemToArray(row, c))
                goto fail_delete;
        }
    }
    *out = o;
    return TW_OK;
fail_delete:
    cJSON_Delete(o);
    return TW_ENOMEM;
}

static tw_status json_number_array(const cJSON *a, double *dst, int max, int *n,
                                   const char *what, const char *key, tw_error *err)
{
    if (!cJSON_IsArray(a))
        return tw_error_set(err, TW_EINVAL, 0, key, "%s.%s must be an array of numbers", what, key);
    int k = 0;
    const cJSON *it;
    cJSON_ArrayForEach(it, a)
    {
        if (k >= max)
            return tw_error_set(err, TW_ETOOBIG, 0, key, "%s.%s has more than %d values", what,
                                key, max);
        if (!cJSON_IsNumber(it))
            return tw_error_set(err, TW_EINVAL, 0, key, "%s.%s[%d] is not a number", what, key, k);
        dst[k++] = it->valuedouble;
    }
    *n = k;
    return TW_OK;
}

/* A profile's map object holds exactly torque_nm, speed_rpm, efficiency (a
 * typo must not pass silently; an estimated map's extra keys such as
 * "samples" are accepted where the estimate is read, not in a profile). */
static tw_status profile_map_keys(const cJSON *obj, const char *what, tw_error *err)
{
    const cJSON *key;
    cJSON_ArrayForEach(key, obj)
    {
        if (strcmp(key->string, "torque_nm") != 0 && strcmp(key->string, "speed_rpm") != 0 &&
            strcmp(key->string, "efficiency") != 0)
            return tw_error_set(err, TW_EINVAL, 0, key->string,
                                "unknown key '%s' in %s (torque_nm, speed_rpm, efficiency)",
                                key->string, what);
    }
    return TW_OK;
}

tw_status effmap_from_json(effmap *m, const cJSON *obj, const char *what, tw_error *err)
{
    double t[EFFMAP_MAX_AXIS], s[EFFMAP_MAX_AXIS];
    double e[EFFMAP_MAX_AXIS * EFFMAP_MAX_AXIS];
    int nt = 0, ns = 0;
    if (!cJSON_IsObject(obj))
        return tw_error_set(err, TW_EINVAL, 0, what,
                            "%s must be an object {torque_nm, speed_rpm, efficiency}", what);

    tw_status st = json_number_array(cJSON_GetObjectItemCaseSensitive(obj, "torque_nm"), t,
                                     EFFMAP_MAX_AXIS, &nt, what, "torque_nm", err);
    if (st)
        return st;
    st = json_number_array(cJSON_GetObjectItemCaseSensitive(obj, "speed_rpm"), s, EFFMAP_MAX_AXIS,
                           &ns, what, "speed_rpm", err);
    if (st)
        return st;
    const cJSON *rows = cJSON_GetObjectItemCaseSensitive(obj, "efficiency");
    if (!cJSON_IsArray(rows) || cJSON_GetArraySize(rows) != nt)
        return tw_error_set(err, TW_EINVAL, 0, "efficiency",
                            "%s.efficiency must hold one row per torque value (%d)", what, nt);
    int i = 0;
    const cJSON *row;
    cJSON_ArrayForEach(row, rows)
    {
        if (!cJSON_IsArray(row) || cJSON_GetArraySize(row) != ns)
            return tw_error_set(err, TW_EINVAL, 0, "efficiency",
                                "%s.efficiency row %d must hold one value per speed (%d)", what,
                                i, ns);
        int j = 0;
        const cJSON *c;
        cJSON_ArrayForEach(c, row)
        {
            if (cJSON_IsNull(c))
                e[i * ns + j] = NAN;
            else if (cJSON_IsNumber(c))
                e[i * ns + j] = c->valuedouble;
            else
                return tw_error_set(err, TW_EINVAL, 0, "efficiency",
                                    "%s.efficiency[%d][%d] is neither a number nor null", what,
                                    i, j);
            j++;
        }
        i++;
    }
    st = effmap_init(m, nt, t, ns, s, e, err);
    if (st && err) {
        char inner[TW_ERROR_MESSAGE_MAX];
        snprintf(inner, sizeof inner, "%s", err->message);
        tw_error_set(err, st, 0, what, "%s: %s", what, inner);
    }
    return st;
}

static tw_status json_double(const cJSON *it, const char *key, double *dst, tw_error *err)
{
    if (!cJSON_IsNumber(it))
        return tw_error_set(err, TW_EINVAL, 0, key, "%s must be a number", key);
    *dst = it->valuedouble;
    return TW_OK;
}

static tw_status effects_from_json(vehicle_effects *e, const cJSON *obj, tw_error *err)
{
    if (!cJSON_IsObject(obj))
        return tw_error_set(err, TW_EINVAL, 0, "effects", "effects must be an object");
    const cJSON *it;
    cJSON_ArrayForEach(it, obj)
    {
        const vehicle_effect_info *info = vehicle_effect_find(it->string);
        if (!info || strcmp(info->parameter, it->string) != 0)
            return tw_error_set(err, TW_EINVAL, 0, it->string,
                                "unknown effect parameter '%s' (model.md section 6 names, "
                                "e.g. inertial_mass_kg)",
                                it->string);
        tw_status st = json_double(it, it->string, (double *)((char *)e + info->offset), err);
        if (st)
            return st;
    }
    return TW_OK;
}

static tw_status preprocess_from_json(preprocess_settings *p, const cJSON *obj, tw_error *err)
{
    if (!cJSON_IsObject(obj))
        return tw_error_set(err, TW_EINVAL, 0, "preprocess", "preprocess must be an object");
    const cJSON *it;
    cJSON_ArrayForEach(it, obj)
    {
        double *dst = NULL;
#define PP_KEY_(key)                     \
    if (strcmp(it->string, #key) == 0)   \
        dst = &p->key;
        PREPROCESS_KEYS(PP_KEY_)
#undef PP_KEY_
        if (!dst)
            return tw_error_set(err, TW_EINVAL, 0, it->string,
                                "unknown preprocess setting '%s' (speed_sigma_s, "
                                "distance_sigma_s, elevation_sigma_s, max_gap_s, slope_sigma_m)",
                                it->string);
        tw_status st = json_double(it, it->string, dst, err);
        if (st)
            return st;
    }
    return TW_OK;
}

static tw_status json_string(const cJSON *it, const char *key, char *dst, size_t size,
                             tw_error *err)
{
    if (!cJSON_IsString(it) || strlen(it->valuestring) >= size)
        return tw_error_set(err, TW_EINVAL, 0, key, "%s must be a string of fewer than %zu bytes",
                            key, size);
    memcpy(dst, it->valuestring, strlen(it->valuestring) + 1);
    return TW_OK;
}

tw_status vehicle_from_json(vehicle *v, const cJSON *obj, tw_error *err)
{
    vehicle_default(v);
    if (!cJSON_IsObject(obj))
        return tw_error_set(err, TW_EINVAL, 0, NULL, "a vehicle profile must be a JSON object");
    tw_status st = TW_OK;
    const cJSON *it;
    cJSON_ArrayForEach(it, obj)
    {
        const char *key = it->string;
        const vehicle_param_info *p = vehicle_param_find(key);
        if (p)
            st = json_double(it, key, (double *)((char *)v + p->offset), err);
        else if (strcmp(key, "id") == 0)
            st = json_string(it, key, v->id, sizeof v->id, err);
        else if (strcmp(key, "name") == 0)
            st = json_string(it, key, v->name, sizeof v->name, err);
        else if (strcmp(key, "version") == 0) {
            double ver = 0.0;
            st = json_double(it, key, &ver, err);
            if (!st && (ver < 0 || ver > 1e9 || ver != floor(ver)))
                st = tw_error_set(err, TW_EINVAL, 0, key, "version must be a whole number >= 0");
            if (!st)
                v->version = (int)ver;
        } else if (strcmp(key, "motor_map") == 0) {
            if (!(st = profile_map_keys(it, key, err)))
                st = effmap_from_json(&v->motor_map_raw, it, "motor_map", err);
        } else if (strcmp(key, "inverter_map") == 0) {
            if (!(st = profile_map_keys(it, key, err)))
                st = effmap_from_json(&v->inverter_map_raw, it, "inverter_map", err);
        } else if (strcmp(key, "drive_map") == 0) {
            v->has_drive_map = !cJSON_IsNull(it);
            if (v->has_drive_map && !(st = profile_map_keys(it, key, err)))
                st = effmap_from_json(&v->drive_map, it, "drive_map", err);
        }
        else if (strcmp(key, "effects") == 0)
            st = effects_from_json(&v->effects, it, err);
        else if (strcmp(key, "preprocess") == 0)
            st = preprocess_from_json(&v->preprocess, it, err);
        else if (strcmp(key, "discretization") == 0) {
            if (cJSON_IsString(it) && strcmp(it->valuestring, "backward") == 0)
                v->discretization = SIM_BACKWARD;
            else if (cJSON_IsString(it) && strcmp(it->valuestring, "midpoint") == 0)
                v->discretization = SIM_MIDPOINT;
            else
                st = tw_error_set(err, TW_EINVAL, 0, key,
                                  "discretization must be \"backward\" or \"midpoint\"");
        } else
            st = tw_error_set(err, TW_EINVAL, 0, key, "unknown profile key '%s'", key);
        if (st)
            return st;
    }
    st = vehicle_validate(v, err);
    if (st)
        return st;
    v->motor_map = v->motor_map_raw;
    v->inverter_map = v->inverter_map_raw;
    effmap_smooth(&v->motor_map, v->motor_map_sigma);
    effmap_smooth(&v->inverter_map, v->inverter_map_sigma);
    return TW_OK;
}

tw_status vehicle_from_json_text(vehicle *v, const char *text, size_t len, tw_error *err)
{
    const char *at = NULL; /* per call: cJSON_GetErrorPtr is process-global */
    cJSON *root = cJSON_ParseWithLengthOpts(text, len, &at, 0);
    if (!root) {
        long line = 1;
        if (at && at >= text && at <= text + len)
            for (const char *c = text; c < at; c++)
                line += *c == '\n';
        return tw_error_set(err, TW_EPARSE, line, NULL, "the profile is not valid JSON (line %ld)",
                            line);
    }
    tw_status st = vehicle_from_json(v, root, err);
    cJSON_Delete(root);
    return st;
}

tw_status vehicle_to_json(const vehicle *v, cJSON **out)
{
    cJSON *o = cJSON_CreateObject();
    cJSON *map = NULL;
    if (!o)
        return TW_ENOMEM;
    if (!cJSON_AddStringToObject(o, "id", v->id) || !cJSON_AddStringToObject(o, "name", v->name) ||
        !cJSON_AddNumberToObject(o, "version", v->version))
        goto fail_delete;
    for (size_t i = 0; i < sizeof params_ / sizeof params_[0]; i++)
        if (!cJSON_AddNumberToObject(o, params_[i].name,
                                     *(const double *)((const char *)v + params_[i].offset)))
            goto fail_delete;
    if (effmap_to_json(&v->motor_map_raw, &map))
        goto fail_delete;
    if (!cJSON_AddItemToObject(o, "motor_map", map))
        goto fail_delete_map;
    if (effmap_to_json(&v->inverter_map_raw, &map))
        goto fail_delete;
    if (!cJSON_AddItemToObject(o, "inverter_map", map))
        goto fail_delete_map;
    if (v->has_drive_map) {
        if (effmap_to_json(&v->drive_map, &map))
            goto fail_delete;
        if (!cJSON_AddItemToObject(o, "drive_map", map))
            goto fail_delete_map;
    }
    cJSON *eff = cJSON_AddObjectToObject(o, "effects");
    if (!eff)
        goto fail_delete;
    for (size_t i = 0; i < sizeof effects_ / sizeof effects_[0]; i++) {
        double x = *(const double *)((const char *)&v->effects + effects_[i].offset);
        if (x != effects_[i].baseline && !cJSON_AddNumberToObject(eff, effects_[i].parameter, x))
            goto fail_delete;
    }
    cJSON *pp = cJSON_AddObjectToObject(o, "preprocess");
    if (!pp)
        goto fail_delete;
#define PP_OUT_(key)                                                   \
    if (!cJSON_AddNumberToObject(pp, #key, v->preprocess.key))         \
        goto fail_delete;
    PREPROCESS_KEYS(PP_OUT_)
#undef PP_OUT_
    if (!cJSON_AddStringToObject(o, "discretization",
                                 v->discretization == SIM_MIDPOINT ? "midpoint" : "backward"))
        goto fail_delete;
    *out = o;
    return TW_OK;
fail_delete_map:
    cJSON_Delete(map);
fail_delete:
    cJSON_Delete(o);
    return TW_ENOMEM;
}
