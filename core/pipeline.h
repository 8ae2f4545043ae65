/*
 * pipeline.h - one trip from raw channels to results: preprocess -> sim ->
 * metrics. The CLI's `simulate`, the daemon's workers and the tests all call
 * this one function, so they produce the very same numbers.
 */
#ifndef TW_PIPELINE_H
#define TW_PIPELINE_H

#include <cjson/cJSON.h>

#include "metrics.h"
#include "preprocess.h"
#include "sim.h"
#include "status.h"
#include "tripio.h"
#include "vehicle.h"

/* Per-second series a trip keeps (interfaces.md series endpoint). */
#define PIPELINE_SERIES_MAP(XX)                   \
    XX(time_s, "time_s")                          \
    XX(speed_kmh, "speed_kmh")                    \
    XX(slope_deg, "slope_deg")                    \
    XX(p_measured_w, "p_measured_w")              \
    XX(p_simulated_w, "p_simulated_w")            \
    XX(motor_rpm, "motor_rpm")                    \
    XX(motor_torque_nm, "motor_torque_nm")

/* Results of one trip, owned by the struct (pipeline_result_init / _free;
 * reusable across runs: capacity is kept). */
typedef struct pipeline_result {
    trip_channels ch;        /* the 1 Hz channels */
    size_t cap;              /* allocated samples of the arrays below */
    /* simulator outputs, ch.n values each */
    double *accel_mps2, *f_slope_n, *f_aero_n, *f_roll_n, *f_acc_n, *f_total_n;
    double *wheel_torque_nm, *motor_rpm, *motor_torque_nm, *regen_limit_nm;
    double *brake_power_w, *eta_motor, *eta_inverter;
    double *p_motor_w, *p_motor_loss_w, *p_inv_loss_w, *p_bat_w;
    trip_metrics metrics;
} pipeline_result;

void pipeline_result_init(pipeline_result *r);
void pipeline_result_free(pipeline_result *r); /* NULL is a no-op */

/* Run preprocess (with the vehicle's settings), the simulator and the metrics
 * for one trip. raw and veh are borrowed; OUT *out. payload_kg: the trip's
 * payload (NaN = the vehicle's default payload_kg). */
tw_status pipeline_run(const trip_raw *raw, const vehicle *veh, double payload_kg,
                       pipeline_result *out, tw_error *err);

/* Value of series column k (PIPELINE_SERIES_MAP order, 0-based) at sample i;
 * NaN for p_measured_w without a measurement. */
double pipeline_series_value(const pipeline_result *r, int k, size_t i);
/* Name of series column k, or NULL past the end. */
const char *pipeline_series_name(int k);
#define PIPELINE_SERIES_COUNT 7

/* Warnings of the trip as a JSON array of {"code", "message"} (OUT *out,
 * caller owns it). */
tw_status pipeline_warnings_json(const trip_channels *ch, cJSON **out);

#endif /* TW_PIPELINE_H */
