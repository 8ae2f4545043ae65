/*
 * srv_webhook.h - job callbacks. A job request may carry "callback_url"
 * (kept in the job's params); when the job ends (succeeded or failed) the
 * worker hands the job's JSON (GET /v1/jobs/{id}) to srv_webhook_enqueue,
 * which only copies it into a bounded in-memory queue: one delivery thread
 * POSTs it with libcurl, signed
 *     X-Tripwatt-Signature: sha256=<hex HMAC-SHA256(secret, body)>
 * and retries a failure (transport error or a non-2xx answer) after 1, 2, 4
 * and 8 s: at most SRV_WEBHOOK_TRIES tries. Neither a worker nor a request
 * thread ever waits on a receiver. Deliveries are not persisted: those still
 * pending at shutdown (or dropped because the queue is full) are logged.
 */
#ifndef TW_SRV_WEBHOOK_H
#define TW_SRV_WEBHOOK_H

#include <stdint.h>

#include "status.h"
#include "store.h"

#define SRV_WEBHOOK_QUEUE 256   /* deliveries waiting, at most */
#define SRV_WEBHOOK_TRIES 5     /* tries per delivery */
#define SRV_WEBHOOK_TIMEOUT_S 5 /* s, one try (connect + answer) */

typedef struct srv_webhook srv_webhook;

/* Start the delivery thread. secret: HMAC key ("" or NULL: deliveries go
 * unsigned, a warning is logged at start). OUT *out. */
tw_status srv_webhook_start(const char *secret, srv_webhook **out, tw_error *err);

/* Queue body (copied) for url (copied). Never blocks on the network.
 * Returns 0 when queued, -1 when the queue is full (logged). */
int srv_webhook_enqueue(srv_webhook *h, const char *url, int64_t job_id, const char *body);

/* The worker's job-done hook (ctx: the srv_webhook): when job_id's params
 * hold a callback_url, queue the job's JSON read through s. */
void srv_webhook_job_done(void *ctx, store *s, int64_t job_id);

/* Stop: a delivery in progress finishes (bounded by its timeout); pending
 * deliveries are logged and dropped; join; free. NULL no-op. */
void srv_webhook_stop(srv_webhook *h);

/* "sha256=<64 hex>" of body under secret into out (size >= 72). 0 ok. */
int srv_webhook_sign(const char *secret, const char *body, size_t len, char *out, size_t size);

#endif /* TW_SRV_WEBHOOK_H */
