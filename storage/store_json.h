/*
 * store_json.h - JSON text that reads back bit for bit. cJSON 1.7.15 prints
 * a double with 15 digits when that reads back within DBL_EPSILON, which can
 * lose the last bit; a vehicle profile stored that way would simulate a
 * hair differently from the profile it came from. Every JSON text storage
 * keeps for computation (profiles) is printed here: shortest of %.15g /
 * %.16g / %.17g that strtod reads back exactly.
 */
#ifndef TW_STORE_JSON_H
#define TW_STORE_JSON_H

#include <cjson/cJSON.h>

#include "status.h"

/* Compact text of item (borrowed). OUT *out: malloc'd, caller frees. */
tw_status store_json_print(const cJSON *item, char **out);

#endif /* TW_STORE_JSON_H */
