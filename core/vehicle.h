/*
 * vehicle.h - the vehicle profile (model.md section 2), its effects (section 6),
 * pre-processing settings (section 4) and JSON form (interfaces.md section 2).
 *
 * A vehicle is plain data (about 340 KB with its five maps): allocate it on
 * the heap, copy it with `=`, share it read-only between threads.
 */
#ifndef TW_VEHICLE_H
#define TW_VEHICLE_H

#include <cjson/cJSON.h>
#include <stddef.h>

#include "effmap.h"
#include "status.h"

#define VEHICLE_ID_MAX 64
#define VEHICLE_NAME_MAX 128
#define GRAVITY_MPS2 9.81 /* model.md section 1 */
#define PREPROCESS_SIGMA_MAX_S 200.0 /* s, largest smoothing sigma accepted */
#define PREPROCESS_SLOPE_SIGMA_MAX_M 1000.0 /* m, largest slope_sigma_m accepted */

typedef enum sim_discretization {
    SIM_BACKWARD = 0, /* v[n] in every term (paper 000 as written; default) */
    SIM_MIDPOINT = 1  /* (v[n] + v[n-1]) / 2 for drag, omega and power */
} sim_discretization;

/* Calibrated effects, model.md section 6. Each is 0 in the baseline except
 * regen_torque_scale, which is 1. */
typedef struct vehicle_effects {
    double aux_power_delta_w;  /* W, P_bat += delta every sample */
    double dc_resistance_ohm;  /* Ohm, P_bat += R (P_bat / V)^2 */
    double inertial_mass_kg;   /* kg, F_acc = (m + m_r) a */
    double cda_delta_m2;       /* m^2, F_aero = rho/2 (Cd A + delta) v^2 */
    double crr_delta;          /* -, F_roll = m g (Crr + delta) cos(theta) */
    double payload_delta_kg;   /* kg, m += delta in F_slope, F_roll, F_acc */
    double headwind_ms;        /* m/s, F_aero = rho/2 Cd A (v + w) |v + w| */
    double regen_torque_scale; /* -, tau_rmax x scale (baseline 1) */
    double drag_torque_nm;     /* Nm, tau_m += tau_d when omega > 0 */
} vehicle_effects;

/* Pre-processing settings, model.md section 4 (profile key "preprocess"). */
typedef struct preprocess_settings {
    double speed_sigma_s;     /* s, Gaussian sigma of speed (1); 0 = off */
    double distance_sigma_s;  /* s, of per-second distance (4); 0 = off */
    double elevation_sigma_s; /* s, of elevation difference (10); 0 = off */
    double max_gap_s;         /* s, longer gaps split the trip (30) */
    /* m, extension (docs/model.md): > 0 takes the grade from a Gaussian-
     * weighted line of elevation against distance travelled (sigma in metres)
     * instead of smoothed dh / dx over time; elevation_sigma_s is then unused.
     * 0 (default) = model.md section 4 as written. */
    double slope_sigma_m;
} preprocess_settings;

typedef struct vehicle {
    char id[VEHICLE_ID_MAX];     /* "roam-air" */
    char name[VEHICLE_NAME_MAX]; /* "Roam Air" */
    int version;                 /* profile version, 1-based; 0 = unversioned */

    double curb_mass_kg;         /* kg, vehicle incl. battery (153) */
    double payload_kg;           /* kg, default rider + cargo per trip (85) */
    double frontal_area_m2;      /* m^2, A (0.773) */
    double drag_coefficient;     /* -, Cd (0.5) */
    double rolling_resistance;   /* -, Crr (0.01) */
    double air_density;          /* kg/m^3, rho (0.9896, Nairobi) */
    double wheel_radius_m;       /* m, r_w (0.2859) */
    double sprocket_ratio;       /* -, N motor turns per wheel turn (56/11) */
    double chain_efficiency;     /* -, eta_c (0.931) */
    double aux_power_w;          /* W, P_aux (35) */
    double regen_max_torque_nm;  /* Nm, tau_rmax (15, assumed) */
    double regen_base_speed_rpm; /* rpm, n_r (1500, assumed) */
    double regen_min_speed_kmh;  /* km/h, v_rmin (0) */
    double nominal_voltage_v;    /* V, V_nom (72) */
    double motor_map_scale;      /* -, s_m (1) */
    double inverter_map_scale;   /* -, s_inv (1) */
    double motor_map_sigma;      /* grid steps, smoothing at load (0) */
    double inverter_map_sigma;   /* grid steps, smoothing at load (0) */

    effmap motor_map;            /* eta_m(|tau_m| Nm, rpm), smoothed */
    effmap inverter_map;         /* eta_inv(|tau_m| Nm, rpm), smoothed */
    effmap motor_map_raw;        /* as given (what vehicle_to_json writes) */
    effmap inverter_map_raw;
    /* Combined electric-drive map (motor and inverter together, e.g. estimated
     * on the road, paper 001): when has_drive_map, the simulator uses
     * eta_m = clamp(drive_map) and eta_inv = 1 in place of the two maps. */
    int has_drive_map;
    effmap drive_map;            /* eta_drive(|tau_m| Nm, rpm) */

    vehicle_effects effects;
    preprocess_settings preprocess;
    sim_discretization discretization;
} vehicle;

/* ---- parameters by name ----------------------------------------------- */

/* One numeric scalar of the profile: its JSON name, unit, where it lives in
 * the struct, and the range vehicle_validate() accepts. */
typedef struct vehicle_param_info {
    const char *name;   /* model.md section 2 name, e.g. "sprocket_ratio" */
    const char *unit;   /* "kg", "m^2", "-" ... */
    size_t offset;      /* offsetof(vehicle, ...) */
    double min, max;    /* accepted closed range */
} vehicle_param_info;

/* One effect of model.md section 6. */
typedef struct vehicle_effect_info {
    const char *id;        /* "rotational_inertia" */
    const char *parameter; /* "inertial_mass_kg" */
    const char *unit;      /* "kg" */
    size_t offset;         /* offsetof(vehicle_effects, ...) */
    double baseline;       /* 0, or 1 for regen_torque_scale */
    double min, max;       /* bounds a profile may hold */
    double fit_min;        /* lowest value the model doctor fits (>= min): drag_torque_nm
                              0, a drag never an assist; min elsewhere. Profiles stored
                              before that bound may hold down to min. */
} vehicle_effect_info;

/* Static tables; *n (OUT) receives the count. Never NULL. */
const vehicle_param_info *vehicle_params(size_t *n);
const vehicle_effect_info *vehicle_effect_infos(size_t *n);

/* Lookup by JSON name (params) or by id or parameter name (effects);
 * NULL when unknown. */
const vehicle_param_info *vehicle_param_find(const char *name);
const vehicle_effect_info *vehicle_effect_find(const char *id_or_parameter);

/* Value of a named scalar: a section 2 parameter, an effect parameter, or a
 * preprocess setting ("speed_sigma_s"). OUT *value. TW_ENOENT if unknown. */
tw_status vehicle_get(const vehicle *v, const char *name, double *value);
/* Set a named scalar (no range check; call vehicle_validate after). */
tw_status vehicle_set(vehicle *v, const char *name, double value);

/* Set every effect to its baseline (no effect). */
void vehicle_effects_baseline(vehicle_effects *e);
/* 1 if every effect is at its baseline. */
int vehicle_effects_are_baseline(const vehicle_effects *e);

/* ---- defaults, validation, JSON --------------------------------------- */

/* Fill *v (OUT, caller-owned) with the Roam Air defaults of model.md section 2
 * and the synthetic maps of docs/model.md ("Default efficiency maps"). */
void vehicle_default(vehicle *v);

/* The synthetic default maps alone (OUT, caller-owned). */
void vehicle_default_motor_map(effmap *m);
void vehicle_default_inverter_map(effmap *m);

/* Check every field's range. */
tw_status vehicle_validate(const vehicle *v, tw_error *err);

/* Build *v (OUT) from a JSON profile: the Roam Air defaults, overridden by
 * every key present. Unknown keys are an error (a typo must not silently fall
 * back to a default). Maps are smoothed with their sigma. obj is borrowed. */
tw_status vehicle_from_json(vehicle *v, const cJSON *obj, tw_error *err);

/* Same from JSON text of len bytes (need not be NUL-terminated). */
tw_status vehicle_from_json_text(vehicle *v, const char *text, size_t len, tw_error *err);

/* The profile as a JSON object (OUT *out, caller owns it: cJSON_Delete).
 * Writes the maps as given (before smoothing) and only the effects that are
 * not at their baseline. */
tw_status vehicle_to_json(const vehicle *v, cJSON **out);

/* A map as {"torque_nm": [..], "speed_rpm": [..], "efficiency": [[..]..]}
 * with null for undefined points (OUT *out, caller owns it). */
tw_status effmap_to_json(const effmap *m, cJSON **out);
/* Parse that JSON form (OUT *m). obj is borrowed. */
tw_status effmap_from_json(effmap *m, const cJSON *obj, const char *what, tw_error *err);

#endif /* TW_VEHICLE_H */
