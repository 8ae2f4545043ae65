/*
 * analysis.h - what-if analyses on trips (model.md section 8; paper 000
 * section 4.3, Tables 5-6): one-at-a-time parameter sensitivity, riding
 * scenarios against a flat-road baseline, constant-speed sweeps.
 *
 * Each drives the very same simulator with modified inputs. Pure; allocates
 * its scratch per call; thread-safe.
 */
#ifndef TW_ANALYSIS_H
#define TW_ANALYSIS_H

#include <cjson/cJSON.h>
#include <stddef.h>

#include "pipeline.h"
#include "status.h"
#include "tripio.h"
#include "vehicle.h"

/* The parameters of paper 000 Table 5, in its order. */
#define ANALYSIS_DEFAULT_PARAMS \
    {"sprocket_ratio", "wheel_radius_m", "drag_coefficient", "inverter_map_scale", "motor_map_scale"}
#define ANALYSIS_N_DEFAULT_PARAMS 5

/* One side (low or high) of a sensitivity row. */
typedef struct sensitivity_side {
    double value;            /* parameter value used */
    double wh_per_km;        /* simulated */
    double delta_wh_per_km;  /* vs baseline */
    double delta_km_per_kwh; /* vs baseline (1000 / Wh/km) */
    double delta_pct;        /* delta_km_per_kwh / baseline km/kWh x 100 */
} sensitivity_side;

typedef struct sensitivity_row {
    char parameter[64];
    double baseline_value;
    double baseline_wh_per_km;
    sensitivity_side low, high;
} sensitivity_row;

/* Sensitivity of one trip's simulated Wh/km to each named parameter at
 * value x (1 - delta) and x (1 + delta). The whole pipeline reruns for each
 * (wheel radius and sprocket ratio also change the speed derived from motor
 * rpm, as they would on the real vehicle). Any name vehicle_set() accepts is
 * allowed. rows: caller array of n_params (OUT). Rows are written in the
 * given order; analysis_sensitivity_sort orders them as a tornado. */
tw_status analysis_sensitivity(const vehicle *veh, const trip_raw *raw, double payload_kg,
                               const char *const *params, size_t n_params, double delta,
                               sensitivity_row *rows, tw_error *err);

/* Order rows by decreasing max(|low.delta|, |high.delta|) Wh/km. */
void analysis_sensitivity_sort(sensitivity_row *rows, size_t n);

/* A riding scenario: a name, and either a built-in or parameter overrides. */
#define ANALYSIS_MAX_OVERRIDES 16
typedef struct scenario {
    char name[64];
    int hilly;                  /* alternate +slope / -slope sections */
    double hill_slope_deg;      /* 5 */
    double hill_section_m;      /* 500 */
    size_t n_overrides;
    char override_name[ANALYSIS_MAX_OVERRIDES][64]; /* vehicle_set names, or "payload_kg" */
    double override_value[ANALYSIS_MAX_OVERRIDES];
} scenario;

/* Built-in scenario by name: "hilly" (+-5 deg, 500 m sections), "passenger"
 * (payload 160 kg), "low_drag" (CdA 0.1824 m^2), "gravel" (Crr 0.03).
 * OUT *sc. TW_ENOENT when unknown. */
tw_status analysis_scenario_builtin(const char *name, scenario *sc);

/* Parse {"name": "...", "overrides": {"param": value, ...}} or a built-in's
 * name string. OUT *sc. */
tw_status analysis_scenario_from_json(const cJSON *item, scenario *sc, tw_error *err);

typedef struct scenario_row {
    char scenario[64];
    double baseline_wh_per_km; /* the trip's speed trace on a flat road */
    double wh_per_km;
    double delta_wh_per_km;
    double delta_pct;          /* delta_wh_per_km / baseline x 100 */
} scenario_row;

/* Run scenario sc on a pre-processed trip (its own speed trace) against the
 * theta = 0 baseline. ch is borrowed. OUT *row. */
tw_status analysis_scenario_run(const vehicle *veh, const trip_channels *ch, double payload_kg,
                                const scenario *sc, scenario_row *row, tw_error *err);

/* JSON of the analyses (OUT *out, caller owns). trip_id labels every row. */
tw_status analysis_sensitivity_json(const char *trip_id, const sensitivity_row *rows, size_t n,
                                    cJSON *rows_array);
tw_status analysis_scenario_json(const char *trip_id, const scenario_row *row, cJSON *rows_array);
/* Constant-speed sweep rows {speed_kmh, wh_per_km, motor_rpm, motor_torque_nm,
 * eta_motor, eta_inverter, p_bat_w} appended to rows_array. */
tw_status analysis_sweep_json(const vehicle *veh, double payload_kg, const double *speeds_kmh,
                              size_t n, cJSON *rows_array, tw_error *err);

#endif /* TW_ANALYSIS_H */
