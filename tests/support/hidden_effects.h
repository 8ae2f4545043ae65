/*
 * hidden_effects.h - the model.md section 6 effects at the realistic sizes
 * the doctor's proof hides them at (issue 5; docs/doctor.md section 2 says
 * why each size is realistic). Shared by tests/test_doctor.c and
 * tests/slow_doctor.c so that the fast test and the sweep prove the same
 * thing. Header-only: each test gets its own copy of the table.
 */
#ifndef TW_HIDDEN_EFFECTS_H
#define TW_HIDDEN_EFFECTS_H

typedef struct hidden {
    const char *id;    /* model.md section 6 id */
    const char *param; /* its parameter */
    double value;      /* realistic size, in the parameter's unit */
} hidden;

static const hidden effects[] = {
    {"aux_power", "aux_power_delta_w", 60.0},
    {"dc_resistance", "dc_resistance_ohm", 0.15},
    {"rotational_inertia", "inertial_mass_kg", 20.0},
    {"aero_drag", "cda_delta_m2", 0.05},
    {"rolling_resistance", "crr_delta", 0.004},
    {"payload", "payload_delta_kg", 20.0},
    {"headwind", "headwind_ms", 5.0},
    {"regen_limit", "regen_torque_scale", 0.6},
    {"drivetrain_drag", "drag_torque_nm", 1.0},
};
#define N_EFFECTS (int)(sizeof effects / sizeof effects[0])

#endif
