/*
 * store_vehicles.h - vehicles as versioned profiles. Each version keeps the
 * profile's JSON text (vehicle_to_json); the vehicle row names the current
 * version, the one new simulations use.
 */
#ifndef TW_STORE_VEHICLES_H
#define TW_STORE_VEHICLES_H

#include "status.h"
#include "store.h"
#include "vehicle.h"

#define STORE_DEFAULT_VEHICLE_ID "roam-air"

/* One version of a vehicle. profile_json is heap text owned by the struct:
 * store_vehicle_row_cleanup frees it. */
typedef struct store_vehicle_row {
    char id[VEHICLE_ID_MAX];
    char name[VEHICLE_NAME_MAX];
    int version;         /* this row's version */
    int current_version; /* the vehicle's current version */
    double created_at_s; /* epoch s, of this version */
    char *profile_json;
} store_vehicle_row;

void store_vehicle_row_cleanup(store_vehicle_row *r); /* NULL no-op */

/* Version `version` (0 = current) of vehicle id. OUT *out; TW_ENOENT when
 * there is no such vehicle or version. */
tw_status store_vehicle_get(store *s, const char *id, int version, store_vehicle_row *out,
                            tw_error *err);

/* Store profile_json as the next version of vehicle id (creating the vehicle
 * at version 1) and make it current, in one transaction. OUT *version. */
tw_status store_vehicle_put(store *s, const char *id, const char *name, const char *profile_json,
                            double now_s, int *version, tw_error *err);

/* Called once per vehicle, current version, ordered by id; row is borrowed
 * for the call. Return non-zero to stop. */
typedef int (*store_vehicle_fn)(void *ctx, const store_vehicle_row *row);
tw_status store_vehicle_list(store *s, store_vehicle_fn fn, void *ctx, tw_error *err);

/* Insert the Roam Air default (vehicle_default + vehicle_to_json) under
 * STORE_DEFAULT_VEHICLE_ID when it is missing. */
tw_status store_vehicle_ensure_default(store *s, double now_s, tw_error *err);

#endif /* TW_STORE_VEHICLES_H */
