/* srv_webhook.c - the job callback delivery thread (srv_webhook.h). */
#include "srv_webhook.h"

#include <cjson/cJSON.h>
#include <curl/curl.h>
#include <errno.h>
#include <openssl/evp.h>
#include <openssl/hmac.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "api.h"
#include "srv_log.h"
#include "store_jobs.h"

/* One pending delivery; url and body are owned (free). */
typedef struct srv_delivery {
    char *url;
    char *body;
    int64_t job_id;
    int tries;      /* made so far */
    double due_s;   /* monotonic s of the next try */
} srv_delivery;

struct srv_webhook {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    pthread_t thread;
    int started;
    int stop;                              /* under mu */
    srv_delivery q[SRV_WEBHOOK_QUEUE];     /* under mu: q[0..n) */
    size_t n;
    char secret[256];
};

static double srv_webhook_now(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec + (double)t.tv_nsec * 1e-9;
}

int srv_webhook_sign(const char *secret, const char *body, size_t len, char *out, size_t size)
{
    unsigned char md[EVP_MAX_MD_SIZE];
    unsigned int mdlen = 0;
    static const char hex[] = "0123456789abcdef";
    if (size < 7 + 2 * 32 + 1 ||
        !HMAC(EVP_sha256(), secret, (int)strlen(secret), (const unsigned char *)body, len, md,
              &mdlen) ||
        mdlen != 32)
        return -1;
    memcpy(out, "sha256=", 7);
    for (unsigned i = 0; i < mdlen; i++) {
        out[7 + 2 * i] = hex[md[i] >> 4];
        out[7 + 2 * i + 1] = hex[md[i] & 15];
    }
    out[7 + 2 * mdlen] = '\0';
    return 0;
}

static size_t srv_webhook_discard(char *p, size_t size, size_t n, void *ctx)
{
    (void)p;
    (void)ctx;
    return size * n;
}

/* One try. OUT *status (0 on a transport error). 0 when the receiver
 * answered 2xx. */
static int srv_webhook_post(CURL *c, const srv_webhook *h, const srv_delivery *d, long *status,
                            char *why, size_t why_size)
{
    struct curl_slist *hdr = NULL;
    char line[128];
    int rc = -1;
    *status = 0;
    curl_easy_reset(c);
    curl_easy_setopt(c, CURLOPT_URL, d->url);
    curl_easy_setopt(c, CURLOPT_PROTOCOLS_STR, "http,https");
    curl_easy_setopt(c, CURLOPT_FOLLOWLOCATION, 0L);
    curl_easy_setopt(c, CURLOPT_NOSIGNAL, 1L);
    curl_easy_setopt(c, CURLOPT_CONNECTTIMEOUT, 2L);
    curl_easy_setopt(c, CURLOPT_TIMEOUT, (long)SRV_WEBHOOK_TIMEOUT_S);
    curl_easy_setopt(c, CURLOPT_POSTFIELDS, d->body);
    curl_easy_setopt(c, CURLOPT_POSTFIELDSIZE_LARGE, (curl_off_t)strlen(d->body));
    curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, srv_webhook_discard);
    hdr = curl_slist_append(hdr, "Content-Type: application/json");
    hdr = curl_slist_append(hdr, "Expect:");
    hdr = curl_slist_append(hdr, "User-Agent: tripwattd");
    snprintf(line, sizeof line, "X-Tripwatt-Job: %lld", (long long)d->job_id);
    hdr = curl_slist_append(hdr, line);
    snprintf(line, sizeof line, "X-Tripwatt-Delivery-Attempt: %d", d->tries + 1);
    hdr = curl_slist_append(hdr, line);
    if (h->secret[0]) {
        char sig[80];
        if (srv_webhook_sign(h->secret, d->body, strlen(d->body), sig, sizeof sig) != 0) {
            snprintf(why, why_size, "cannot sign");
            goto out_headers;
        }
        snprintf(line, sizeof line, "X-Tripwatt-Signature: %s", sig);
        hdr = curl_slist_append(hdr, line);
    }
    if (!hdr) {
        snprintf(why, why_size, "out of memory");
        goto out_headers;
    }
    curl_easy_setopt(c, CURLOPT_HTTPHEADER, hdr);
    CURLcode cc = curl_easy_perform(c);
    if (cc != CURLE_OK) {
        snprintf(why, why_size, "%s", curl_easy_strerror(cc));
        goto out_headers;
    }
    curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, status);
    if (*status >= 200 && *status < 300)
        rc = 0;
    else
        snprintf(why, why_size, "HTTP %ld", *status);
out_headers:
    curl_slist_free_all(hdr);
    return rc;
}

static void srv_delivery_free(srv_delivery *d)
{
    free(d->url);
    free(d->body);
    d->url = d->body = NULL;
}

static void *srv_webhook_main(void *arg)
{
    srv_webhook *h = arg;
    CURL *c = curl_easy_init();
    pthread_mutex_lock(&h->mu);
    while (!h->stop) {
        /* the earliest due delivery */
        size_t best = h->n;
        for (size_t i = 0; i < h->n; i++)
            if (best == h->n || h->q[i].due_s < h->q[best].due_s)
                best = i;
        double now = srv_webhook_now();
        if (best == h->n || h->q[best].due_s > now) {
            struct timespec until;
            double wait = best == h->n ? 1.0 : h->q[best].due_s - now;
            clock_gettime(CLOCK_REALTIME, &until);
            long ns = until.tv_nsec + (long)(wait * 1e9);
            until.tv_sec += ns / 1000000000L;
            until.tv_nsec = ns % 1000000000L;
            pthread_cond_timedwait(&h->cv, &h->mu, &until);
            continue;
        }
        srv_delivery d = h->q[best]; /* take it out while it is tried */
        h->q[best] = h->q[--h->n];
        pthread_mutex_unlock(&h->mu);

        long status = 0;
        char why[160] = "";
        int ok = c ? srv_webhook_post(c, h, &d, &status, why, sizeof why) == 0 : 0;
        d.tries++;
        srv_log_line l;
        if (ok || d.tries >= SRV_WEBHOOK_TRIES) {
            srv_log_begin(&l, ok ? SRV_LOG_INFO : SRV_LOG_WARN,
                          ok ? "webhook delivered" : "webhook given up");
            srv_log_int(&l, "job", (long long)d.job_id);
            srv_log_str(&l, "url", d.url);
            srv_log_int(&l, "tries", d.tries);
            srv_log_int(&l, "status", status);
            if (!ok)
                srv_log_str(&l, "error", c ? why : "no curl handle");
            srv_log_end(&l);
            srv_delivery_free(&d);
            pthread_mutex_lock(&h->mu);
            continue;
        }
        srv_log_begin(&l, SRV_LOG_INFO, "webhook retry");
        srv_log_int(&l, "job", (long long)d.job_id);
        srv_log_str(&l, "url", d.url);
        srv_log_int(&l, "tries", d.tries);
        srv_log_str(&l, "error", why);
        srv_log_end(&l);
        d.due_s = srv_webhook_now() + (double)(1 << (d.tries - 1)); /* 1, 2, 4, 8 s */
        pthread_mutex_lock(&h->mu);
        if (h->n < SRV_WEBHOOK_QUEUE) {
            h->q[h->n++] = d;
        } else {
            srv_log_msg(SRV_LOG_WARN, "webhook queue full: delivery dropped", d.url);
            srv_delivery_free(&d);
        }
    }
    pthread_mutex_unlock(&h->mu);
    if (c)
        curl_easy_cleanup(c);
    return NULL;
}

tw_status srv_webhook_start(const char *secret, srv_webhook **out, tw_error *err)
{
    srv_webhook *h = calloc(1, sizeof *h);
    if (!h)
        return tw_error_set(err, TW_ENOMEM, 0, NULL, "out of memory (webhooks)");
    pthread_mutex_init(&h->mu, NULL);
    pthread_cond_init(&h->cv, NULL);
    snprintf(h->secret, sizeof h->secret, "%s", secret ? secret : "");
    if (pthread_create(&h->thread, NULL, srv_webhook_main, h) != 0) {
        srv_webhook_stop(h);
        return tw_error_set(err, TW_EINTERNAL, 0, NULL, "cannot start the webhook thread");
    }
    h->started = 1;
    if (!h->secret[0])
        srv_log_msg(SRV_LOG_WARN, "no webhook secret: job callbacks are sent unsigned",
                    "set --webhook-secret or TRIPWATT_WEBHOOK_SECRET");
    *out = h;
    return TW_OK;
}

int srv_webhook_enqueue(srv_webhook *h, const char *url, int64_t job_id, const char *body)
{
    srv_delivery d = {.url = strdup(url), .body = strdup(body), .job_id = job_id,
                      .due_s = srv_webhook_now()};
    if (!d.url || !d.body) {
        srv_delivery_free(&d);
        srv_log_msg(SRV_LOG_WARN, "webhook dropped: out of memory", url);
        return -1;
    }
    pthread_mutex_lock(&h->mu);
    int full = h->n >= SRV_WEBHOOK_QUEUE || h->stop;
    if (!full) {
        h->q[h->n++] = d;
        pthread_cond_signal(&h->cv);
    }
    pthread_mutex_unlock(&h->mu);
    if (full) {
        srv_log_line l;
        srv_log_begin(&l, SRV_LOG_WARN, "webhook queue full: delivery dropped");
        srv_log_int(&l, "job", (long long)job_id);
        srv_log_str(&l, "url", url);
        srv_log_end(&l);
        srv_delivery_free(&d);
        return -1;
    }
    return 0;
}

void srv_webhook_job_done(void *ctx, store *s, int64_t job_id)
{
    srv_webhook *h = ctx;
    store_job j;
    tw_error err;
    char *body = NULL;
    if (!h || store_job_get(s, job_id, &j, &err) != TW_OK)
        return;
    cJSON *p = j.params_json ? cJSON_Parse(j.params_json) : NULL;
    const cJSON *cb = cJSON_GetObjectItemCaseSensitive(p, "callback_url");
    if (cJSON_IsString(cb) && cb->valuestring[0]) {
        if (api_job_json_text(s, job_id, &body, &err) == TW_OK)
            srv_webhook_enqueue(h, cb->valuestring, job_id, body);
        else
            srv_log_msg(SRV_LOG_WARN, "webhook: cannot read the job", err.message);
    }
    cJSON_free(body);
    cJSON_Delete(p);
    store_job_cleanup(&j);
}

void srv_webhook_stop(srv_webhook *h)
{
    if (!h)
        return;
    pthread_mutex_lock(&h->mu);
    h->stop = 1;
    pthread_cond_broadcast(&h->cv);
    pthread_mutex_unlock(&h->mu);
    if (h->started)
        pthread_join(h->thread, NULL);
    for (size_t i = 0; i < h->n; i++) {
        srv_log_line l;
        srv_log_begin(&l, SRV_LOG_WARN, "webhook not delivered: shutting down");
        srv_log_int(&l, "job", (long long)h->q[i].job_id);
        srv_log_str(&l, "url", h->q[i].url);
        srv_log_int(&l, "tries", h->q[i].tries);
        srv_log_end(&l);
        srv_delivery_free(&h->q[i]);
    }
    pthread_mutex_destroy(&h->mu);
    pthread_cond_destroy(&h->cv);
    free(h);
}
