/*
 * sim.h - the powertrain simulator (model.md section 3 and the effects of 6).
 *
 * Pure and thread-safe: it reads the profile and the 1 Hz channels, writes the
 * caller's arrays, allocates nothing and keeps no state between calls.
 */
#ifndef TW_SIM_H
#define TW_SIM_H

#include <stddef.h>

#include "status.h"
#include "vehicle.h"

/* Inputs: n samples at a uniform dt_s. Arrays are borrowed. */
typedef struct sim_input {
    size_t n;
    double dt_s;                    /* s, > 0 (1 at 1 Hz) */
    const double *speed_mps;        /* m/s, n values, >= 0 */
    const double *slope_rad;        /* rad, n values; NULL = flat */
    const double *voltage_v;        /* V, n values; NULL = nominal voltage */
    const unsigned char *seg_start; /* 1 where a segment starts (a[n] = 0
                                       there); NULL = only sample 0 */
    double payload_kg;              /* kg, rider + cargo of this trip */
} sim_input;

/* Outputs: caller-provided arrays of n values. A NULL member is not written,
 * except p_bat_w, which is required. */
typedef struct sim_output {
    double *accel_mps2;       /* m/s^2, (v[n] - v[n-1]) / dt */
    double *f_slope_n;        /* N */
    double *f_aero_n;         /* N */
    double *f_roll_n;         /* N */
    double *f_acc_n;          /* N */
    double *f_total_n;        /* N, tractive force F */
    double *wheel_torque_nm;  /* Nm, F r_w */
    double *motor_rpm;        /* rpm */
    double *motor_torque_nm;  /* Nm, after drivetrain drag and regen limit */
    double *regen_limit_nm;   /* Nm, tau_lim(rpm) (>= 0) */
    double *brake_power_w;    /* W, >= 0: braking power the mechanical brakes take */
    double *eta_motor;        /* -, after scale and clamp */
    double *eta_inverter;     /* -, after scale and clamp */
    double *p_motor_w;        /* W, P_m = tau_m omega */
    double *p_motor_loss_w;   /* W */
    double *p_inv_loss_w;     /* W */
    double *p_bat_w;          /* W, battery power (> 0 discharging) */
} sim_output;

/* Run the model over in (model.md section 3, discretisation and effects from
 * veh) into out. TW_EINVAL when n == 0, dt_s <= 0 or p_bat_w is NULL. */
tw_status sim_run(const vehicle *veh, const sim_input *in, const sim_output *out,
                  tw_error *err);

/* Operating point at a constant speed on a flat road (the sweeps of model.md
 * section 8): the steady state of sample 1 of a constant trace. */
typedef struct sim_point {
    double speed_kmh;
    double wh_per_km;       /* battery energy per distance */
    double p_bat_w;
    double motor_rpm;
    double motor_torque_nm;
    double eta_motor;
    double eta_inverter;
} sim_point;

/* OUT *pt. speed_kmh > 0. */
tw_status sim_constant_speed(const vehicle *veh, double payload_kg, double speed_kmh,
                             sim_point *pt, tw_error *err);

#endif /* TW_SIM_H */
