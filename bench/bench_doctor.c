/*
 * bench_doctor.c - the model doctor on 6 trips x 2 h at 1 Hz with every
 * candidate effect (issue 5 target: under 2 s on this machine).
 * Prints "bench NAME VALUE UNIT".
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "doctor.h"
#include "synth.h"

#define N_TRIPS 6

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(void)
{
    vehicle *veh = malloc(sizeof *veh);
    trip_raw raw[N_TRIPS];
    doctor_trip trips[N_TRIPS];
    char ids[N_TRIPS][16];
    tw_error err;
    if (!veh)
        return 1;
    vehicle_default(veh);
    size_t samples = 0;
    for (int i = 0; i < N_TRIPS; i++) {
        synth_options o;
        synth_options_default(&o);
        o.kind = i % 2 ? SYNTH_HIGHWAY : SYNTH_CITY;
        o.minutes = 120;
        o.seed = (uint64_t)i + 1;
        o.payload_kg = 85.0 + 15.0 * i;
        o.noise_a = 2.0;
        o.effects.inertial_mass_kg = 20.0;
        if (synth_generate(veh, &o, &raw[i], NULL, &err) != TW_OK) {
            fprintf(stderr, "bench_doctor: %s\n", err.message);
            return 1;
        }
        snprintf(ids[i], sizeof ids[i], "trip%d", i + 1);
        trips[i] = (doctor_trip){.id = ids[i], .raw = &raw[i], .payload_kg = o.payload_kg,
                                 .holdout = i >= 4};
        samples += raw[i].n;
    }
    doctor_options opt;
    doctor_options_default(&opt);
    double best = INFINITY;
    int named_ok = 0;
    for (int rep = 0; rep < 3; rep++) {
        cJSON *report = NULL;
        double t0 = now_s();
        tw_status st = doctor_run(veh, trips, N_TRIPS, &opt, &report, NULL, &err);
        double dt = now_s() - t0;
        if (st) {
            fprintf(stderr, "bench_doctor: %s\n", err.message);
            return 1;
        }
        const cJSON *named = cJSON_GetObjectItemCaseSensitive(report, "named");
        named_ok = cJSON_GetArraySize(named) == 1 &&
                   cJSON_IsString(cJSON_GetArrayItem(named, 0)) &&
                   cJSON_GetArrayItem(named, 0)->valuestring[0] == 'r';
        cJSON_Delete(report);
        if (dt < best)
            best = dt;
    }
    printf("bench doctor_6x2h_s %.3f s\n", best);
    printf("bench doctor_samples %zu samples\n", samples);
    printf("bench doctor_named_rotational_inertia %d bool\n", named_ok);
    for (int i = 0; i < N_TRIPS; i++)
        trip_raw_free(&raw[i]);
    free(veh);
    return 0;
}
