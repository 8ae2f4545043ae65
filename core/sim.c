/*
 * sim.c - the per-sample powertrain model of model.md section 3, with the
 * effects of section 6. The hot path: one pass, no allocation, no state.
 *
 * Every effect enters so that at its baseline the arithmetic is bit-identical
 * to the plain model: additive terms that could meet a -0.0 are guarded by a
 * branch on the (loop-invariant) effect value; the others add an exact 0.0 to
 * a positive quantity or multiply by an exact 1.0.
 */
#include "sim.h"

#include <math.h>

#define RAD_S_TO_RPM (30.0 / M_PI)
#define ETA_MIN 0.05 /* model.md 3.7 clamp */
#define ETA_MAX 0.99
#define SIM_BLOCK 256 /* samples per block of the two-pass loop */

static inline double clamp_eta(double x)
{
    x = x < ETA_MIN ? ETA_MIN : x; /* compiles to maxsd/minsd */
    return x > ETA_MAX ? ETA_MAX : x;
}

tw_status sim_run(const vehicle *veh, const sim_input *in, const sim_output *out, tw_error *err)
{
    if (in->n == 0)
        return tw_error_set(err, TW_EINVAL, 0, NULL, "no samples to simulate");
    if (!(in->dt_s > 0.0))
        return tw_error_set(err, TW_EINVAL, 0, NULL, "sample period %g s must be > 0", in->dt_s);
    if (!out->p_bat_w || !in->speed_mps)
        return tw_error_set(err, TW_EINVAL, 0, NULL, "speed and p_bat_w arrays are required");

    const vehicle_effects *fx = &veh->effects;
    const int midpoint = veh->discretization == SIM_MIDPOINT;
    const double dt = in->dt_s;
    const double m = veh->curb_mass_kg + in->payload_kg + fx->payload_delta_kg; /* kg */
    const double m_acc = m + fx->inertial_mass_kg;                              /* kg */
    const double mg = m * GRAVITY_MPS2;                                         /* N */
    const double mg_crr = mg * (veh->rolling_resistance + fx->crr_delta);       /* N */
    const double k_aero = 0.5 * veh->air_density *
                          (veh->drag_coefficient * veh->frontal_area_m2 + fx->cda_delta_m2);
    const double wind = fx->headwind_ms;                 /* m/s */
    const double r_w = veh->wheel_radius_m;              /* m */
    const double n_over_r = veh->sprocket_ratio / r_w;   /* 1/m */
    const double eta_c = veh->chain_efficiency;
    const double prop_k = 1.0 / (veh->sprocket_ratio * eta_c); /* tau_w -> tau_m, F >= 0 */
    const double brake_k = eta_c / veh->sprocket_ratio;        /* tau_w -> tau_m, F < 0 */
    const double tau_rmax = veh->regen_max_torque_nm * fx->regen_torque_scale; /* Nm */
    const double n_r = veh->regen_base_speed_rpm;        /* rpm */
    const double tau_rmax_nr = tau_rmax * n_r;           /* Nm rpm, constant power */
    const double v_rmin = veh->regen_min_speed_kmh;      /* km/h */
    const double tau_d = fx->drag_torque_nm;             /* Nm */
    const double s_m = veh->motor_map_scale, s_inv = veh->inverter_map_scale;
    const double p_aux = veh->aux_power_w;               /* W */
    const double p_aux_delta = fx->aux_power_delta_w;    /* W */
    const double r_dc = fx->dc_resistance_ohm;           /* Ohm */
    const double v_nom = veh->nominal_voltage_v;         /* V */
    const effmap *mm = &veh->motor_map, *im = &veh->inverter_map;
    const int shared_axes = effmap_same_axes(mm, im); /* one grid search serves both */
    const effmap *dm = veh->has_drive_map ? &veh->drive_map : NULL;
    const double inv_dt = 1.0 / dt;
    const double *speed = in->speed_mps, *slope = in->slope_rad, *volt = in->voltage_v;
    const unsigned char *seg = in->seg_start;

    /* Two passes over blocks of SIM_BLOCK samples (stack buffers, no heap):
     * mechanics first, then efficiencies and power flow. Splitting the long
     * per-sample dependency chain lets the CPU overlap independent samples. */
    double b_tau[SIM_BLOCK], b_rpm[SIM_BLOCK], b_omega[SIM_BLOCK];
    double sink[SIM_BLOCK]; /* outputs nobody asked for are written here */
    for (size_t base = 0; base < in->n; base += SIM_BLOCK) {
        const size_t len = in->n - base < SIM_BLOCK ? in->n - base : SIM_BLOCK;
        /* where each output of this block goes: the caller's array, or the
         * scratch sink when the caller did not ask for it (no branch per
         * sample) */
#define SIM_DST_(field) (out->field ? out->field + base : sink)
        double *const o_acc = SIM_DST_(accel_mps2), *const o_fs = SIM_DST_(f_slope_n);
        double *const o_fa = SIM_DST_(f_aero_n), *const o_fr = SIM_DST_(f_roll_n);
        double *const o_fc = SIM_DST_(f_acc_n), *const o_ft = SIM_DST_(f_total_n);
        double *const o_tw = SIM_DST_(wheel_torque_nm), *const o_rpm = SIM_DST_(motor_rpm);
        double *const o_tm = SIM_DST_(motor_torque_nm), *const o_lim = SIM_DST_(regen_limit_nm);
        double *const o_brk = SIM_DST_(brake_power_w), *const o_em = SIM_DST_(eta_motor);
        double *const o_ei = SIM_DST_(eta_inverter), *const o_pm = SIM_DST_(p_motor_w);
        double *const o_pml = SIM_DST_(p_motor_loss_w), *const o_pil = SIM_DST_(p_inv_loss_w);
#undef SIM_DST_

        /* pass 1: forces (3.1-3.2), torque and speed (3.3-3.4), drivetrain
         * drag, regeneration limit (3.5) */
        for (size_t k = 0; k < len; k++) {
            const size_t n = base + k;
            const double v = speed[n];
            const int first = n == 0 || (seg && seg[n]);
            const double v_prev = first ? v : speed[n - 1];
            const double a = first ? 0.0 : (v - v_prev) * inv_dt;    /* m/s^2 */
            const double vv = midpoint ? 0.5 * (v + v_prev) : v;       /* m/s */
            const double theta = slope ? slope[n] : 0.0;               /* rad */

            const double f_slope = mg * sin(theta);
            const double v_air = vv + wind;
            const double f_aero = k_aero * v_air * fabs(v_air);
            const double f_roll = mg_crr * cos(theta);
            const double f_acc = m_acc * a;
            const double f = f_slope + f_aero + f_roll + f_acc;       /* N */

            const double tau_w = f * r_w;                              /* Nm */
            const double omega = vv * n_over_r;                        /* rad/s */
            const double rpm = omega * RAD_S_TO_RPM;
            double tau_m = f >= 0.0 ? tau_w * prop_k : tau_w * brake_k;
            if (tau_d != 0.0 && omega > 0.0)
                tau_m += tau_d;
            const double tau_req = tau_m;
            double tau_lim = 0.0;
            if (f < 0.0) {
                tau_lim = rpm <= n_r ? tau_rmax : tau_rmax_nr / rpm;
                if (vv * 3.6 < v_rmin)
                    tau_lim = 0.0;
                if (tau_m < -tau_lim)
                    tau_m = -tau_lim;
            }
            b_tau[k] = tau_m;
            b_rpm[k] = rpm;
            b_omega[k] = omega;
            o_acc[k] = a;
            o_fs[k] = f_slope;
            o_fa[k] = f_aero;
            o_fr[k] = f_roll;
            o_fc[k] = f_acc;
            o_ft[k] = f;
            o_tw[k] = tau_w;
            o_rpm[k] = rpm;
            o_tm[k] = tau_m;
            o_lim[k] = tau_lim;
            o_brk[k] = (tau_m - tau_req) * omega / eta_c;
        }

        /* pass 2: efficiencies (3.7), power flow (3.8), battery effects (6) */
        for (size_t k = 0; k < len; k++) {
            const size_t n = base + k;
            const double tau_m = b_tau[k], rpm = b_rpm[k];
            const double p_m = tau_m * b_omega[k];                    /* W */
            const double abs_tau = fabs(tau_m);
            effmap_pos pos;
            double eta_m, eta_i;
            if (dm) { /* combined drive map: all electric losses in one */
                eta_m = clamp_eta(s_m * effmap_lookup(dm, abs_tau, rpm));
                eta_i = 1.0;
            } else {
                effmap_locate(mm, abs_tau, rpm, &pos);
                const double e_m = effmap_value_at(mm, &pos);
                if (!shared_axes)
                    effmap_locate(im, abs_tau, rpm, &pos);
                const double e_i = effmap_value_at(im, &pos);
                eta_m = clamp_eta(s_m * e_m);
                eta_i = clamp_eta(s_inv * e_i);
            }
            const double p_m_loss = (1.0 - eta_m) * fabs(p_m) / eta_m;
            const double p_inv_out = p_m + p_m_loss;
            const double p_inv_loss = (1.0 - eta_i) * fabs(p_inv_out) / eta_i;
            double p_bat = p_inv_out + p_inv_loss + p_aux;
            if (r_dc != 0.0) {
                const double vb = volt && volt[n] > 0.0 ? volt[n] : v_nom;
                const double i_bat = p_bat / vb;
                p_bat += r_dc * i_bat * i_bat;
            }
            if (p_aux_delta != 0.0)
                p_bat += p_aux_delta;
            out->p_bat_w[n] = p_bat;
            o_em[k] = eta_m;
            o_ei[k] = eta_i;
            o_pm[k] = p_m;
            o_pml[k] = p_m_loss;
            o_pil[k] = p_inv_loss;
        }
    }
    return TW_OK;
}

tw_status sim_constant_speed(const vehicle *veh, double payload_kg, double speed_kmh,
                             sim_point *pt, tw_error *err)
{
    if (!(speed_kmh > 0.0) || !isfinite(speed_kmh))
        return tw_error_set(err, TW_EINVAL, 0, "speed_kmh", "speed %g km/h must be > 0",
                            speed_kmh);
    double v[2] = {speed_kmh / 3.6, speed_kmh / 3.6};
    double p[2], rpm[2], tau[2], em[2], ei[2];
    sim_input in = {.n = 2, .dt_s = 1.0, .speed_mps = v,
                    .payload_kg = isnan(payload_kg) ? veh->payload_kg : payload_kg};
    sim_output out = {.p_bat_w = p, .motor_rpm = rpm, .motor_torque_nm = tau,
                      .eta_motor = em, .eta_inverter = ei};
    tw_status st = sim_run(veh, &in, &out, err);
    if (st)
        return st;
    pt->speed_kmh = speed_kmh;
    pt->p_bat_w = p[1];
    pt->wh_per_km = p[1] / speed_kmh; /* W / (km/h) = Wh/km */
    pt->motor_rpm = rpm[1];
    pt->motor_torque_nm = tau[1];
    pt->eta_motor = em[1];
    pt->eta_inverter = ei[1];
    return TW_OK;
}
