/* tw_daemon.c - test helpers: processes, a daemon under test, HTTP. */
#include "tw_daemon.h"

#include <arpa/inet.h>
#include <cjson/cJSON.h>
#include <curl/curl.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

extern char **environ;

void tw_bytes_free(tw_bytes *b)
{
    if (!b)
        return;
    free(b->data);
    b->data = NULL;
    b->len = 0;
}

static int tw_bytes_add(tw_bytes *b, const void *p, size_t n)
{
    char *q = realloc(b->data, b->len + n + 1);
    if (!q)
        return -1;
    memcpy(q + b->len, p, n);
    b->data = q;
    b->len += n;
    b->data[b->len] = '\0';
    return 0;
}

double tw_now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + (double)ts.tv_nsec * 1e-9;
}

int tw_tmpdir(char *dir, size_t size)
{
    const char *base = getenv("TMPDIR");
    snprintf(dir, size, "%s/tripwatt-test-XXXXXX", base && *base ? base : "/tmp");
    return mkdtemp(dir) ? 0 : -1;
}

void tw_rmdir(const char *dir)
{
    char *argv[] = {"rm", "-rf", (char *)dir, NULL};
    pid_t pid = fork();
    if (pid == 0) {
        execvp("rm", argv);
        _exit(127);
    }
    if (pid > 0)
        waitpid(pid, NULL, 0);
}

void tw_bin(const char *name, char *buf, size_t size)
{
    const char *dir = getenv("TW_BIN_DIR");
    if (!dir || !*dir)
        dir = "bin/";
    size_t n = strlen(dir);
    snprintf(buf, size, "%s%s%s", dir, n && dir[n - 1] == '/' ? "" : "/", name);
}

int tw_run(char *const argv[], const char *in, size_t in_len, tw_bytes *out)
{
    int pin[2], pout[2];
    if (pipe(pin) != 0)
        return -1;
    if (pipe(pout) != 0) {
        close(pin[0]);
        close(pin[1]);
        return -1;
    }
    pid_t pid = fork();
    if (pid < 0)
        return -1;
    if (pid == 0) {
        dup2(pin[0], 0);
        dup2(pout[1], 1);
        close(pin[0]);
        close(pin[1]);
        close(pout[0]);
        close(pout[1]);
        execv(argv[0], argv);
        _exit(127);
    }
    close(pin[0]);
    close(pout[1]);
    signal(SIGPIPE, SIG_IGN);
    size_t sent = 0;
    int in_open = 1;
    if (!in || in_len == 0) {
        close(pin[1]);
        in_open = 0;
    }
    fcntl(pout[0], F_SETFL, O_NONBLOCK);
    if (in_open)
        fcntl(pin[1], F_SETFL, O_NONBLOCK);
    for (;;) {
        struct pollfd fds[2] = {{pout[0], POLLIN, 0}, {in_open ? pin[1] : -1, POLLOUT, 0}};
        if (poll(fds, 2, 30000) <= 0)
            break;
        if (in_open && (fds[1].revents & (POLLOUT | POLLERR | POLLHUP))) {
            ssize_t n = write(pin[1], in + sent, in_len - sent);
            if (n > 0)
                sent += (size_t)n;
            if (n < 0 || sent == in_len) {
                close(pin[1]);
                in_open = 0;
            }
        }
        if (fds[0].revents & (POLLIN | POLLHUP | POLLERR)) {
            char buf[65536];
            ssize_t n = read(pout[0], buf, sizeof buf);
            if (n > 0) {
                if (out && tw_bytes_add(out, buf, (size_t)n) != 0)
                    break;
            } else if (n == 0 || errno != EAGAIN) {
                break;
            }
        }
    }
    if (in_open)
        close(pin[1]);
    close(pout[0]);
    int status;
    if (waitpid(pid, &status, 0) < 0)
        return -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

int tw_synth(const char *kind, int minutes, int seed, tw_bytes *out)
{
    char bin[512], m[16], s[16];
    tw_bin("tripwatt", bin, sizeof bin);
    snprintf(m, sizeof m, "%d", minutes);
    snprintf(s, sizeof s, "%d", seed);
    char *argv[] = {bin, "synth", "--kind", (char *)kind, "--minutes", m, "--seed", s, NULL};
    memset(out, 0, sizeof *out);
    return tw_run(argv, NULL, 0, out) == 0 && out->len > 0 ? 0 : -1;
}

int tw_write_file(const char *path, const void *data, size_t len)
{
    FILE *f = fopen(path, "wb");
    if (!f)
        return -1;
    size_t n = fwrite(data, 1, len, f);
    return fclose(f) == 0 && n == len ? 0 : -1;
}

/* A free loopback port (bind to 0, read it back, close). */
static unsigned tw_free_port(void)
{
    struct sockaddr_in a;
    socklen_t alen = sizeof a;
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    unsigned port = 0;
    if (fd < 0)
        return 0;
    memset(&a, 0, sizeof a);
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (bind(fd, (struct sockaddr *)&a, sizeof a) == 0 &&
        getsockname(fd, (struct sockaddr *)&a, &alen) == 0)
        port = ntohs(a.sin_port);
    close(fd);
    return port;
}

int tw_daemon_start(tw_daemon *d, const char *db, const char *log_path,
                    const char *const *extra_args, const char *const *extra_env)
{
    char bin[512], listen[64];
    char *argv[32];
    int argc = 0;
    memset(d, 0, sizeof *d);
    d->port = tw_free_port();
    if (!d->port)
        return -1;
    snprintf(d->url, sizeof d->url, "http://127.0.0.1:%u", d->port);
    snprintf(d->db, sizeof d->db, "%s", db);
    snprintf(d->log, sizeof d->log, "%s", log_path);
    snprintf(listen, sizeof listen, "127.0.0.1:%u", d->port);
    tw_bin("tripwattd", bin, sizeof bin);
    argv[argc++] = bin;
    argv[argc++] = "--listen";
    argv[argc++] = listen;
    argv[argc++] = "--db";
    argv[argc++] = (char *)db;
    argv[argc++] = "--no-auth";
    for (int i = 0; extra_args && extra_args[i] && argc < 30; i++)
        argv[argc++] = (char *)extra_args[i];
    argv[argc] = NULL;
    pid_t pid = fork();
    if (pid < 0)
        return -1;
    if (pid == 0) {
        int fd = open(log_path, O_WRONLY | O_CREAT | O_APPEND, 0644);
        if (fd >= 0) {
            dup2(fd, 2);
            dup2(fd, 1);
            close(fd);
        }
        for (int i = 0; extra_env && extra_env[i]; i++)
            putenv((char *)extra_env[i]);
        execv(bin, argv);
        _exit(127);
    }
    d->pid = pid;
    double t0 = tw_now_s();
    char url[128];
    snprintf(url, sizeof url, "%s/healthz", d->url);
    while (tw_now_s() - t0 < 10.0) {
        tw_http_resp r;
        int status;
        if (tw_http("GET", url, NULL, NULL, 0, NULL, 0, &r) == 200) {
            tw_http_resp_free(&r);
            return 0;
        }
        tw_http_resp_free(&r);
        if (waitpid(pid, &status, WNOHANG) == pid) {
            d->pid = 0;
            return -1;
        }
        usleep(20000);
    }
    tw_daemon_kill(d);
    return -1;
}

int tw_daemon_stop(tw_daemon *d, int timeout_s)
{
    int status;
    if (d->pid <= 0)
        return -1;
    kill(d->pid, SIGTERM);
    double t0 = tw_now_s();
    while (tw_now_s() - t0 < timeout_s) {
        pid_t p = waitpid(d->pid, &status, WNOHANG);
        if (p == d->pid) {
            d->pid = 0;
            return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
        }
        usleep(10000);
    }
    tw_daemon_kill(d);
    return -1;
}

void tw_daemon_kill(tw_daemon *d)
{
    if (d->pid <= 0)
        return;
    kill(d->pid, SIGKILL);
    waitpid(d->pid, NULL, 0);
    d->pid = 0;
}

long tw_daemon_peak_rss_kib(const tw_daemon *d)
{
    char path[64], line[256];
    long kib = -1;
    snprintf(path, sizeof path, "/proc/%d/status", (int)d->pid);
    FILE *f = fopen(path, "r");
    if (!f)
        return -1;
    while (fgets(line, sizeof line, f))
        if (strncmp(line, "VmHWM:", 6) == 0)
            kib = strtol(line + 6, NULL, 10);
    fclose(f);
    return kib;
}

void tw_http_resp_free(tw_http_resp *r)
{
    if (r)
        tw_bytes_free(&r->body);
}

static size_t tw_http_write(char *p, size_t size, size_t n, void *ctx)
{
    return tw_bytes_add(ctx, p, size * n) == 0 ? size * n : 0;
}

typedef struct tw_http_src {
    const char *data;
    size_t len, off;
} tw_http_src;

static size_t tw_http_read(char *p, size_t size, size_t n, void *ctx)
{
    tw_http_src *s = ctx;
    size_t want = size * n;
    if (want > 16384)
        want = 16384; /* several chunks for a chunked body */
    if (want > s->len - s->off)
        want = s->len - s->off;
    memcpy(p, s->data + s->off, want);
    s->off += want;
    return want;
}

long tw_http(const char *method, const char *url, const char *ctype, const void *body,
             size_t len, const char *accept, int chunked, tw_http_resp *r)
{
    CURL *c = curl_easy_init();
    struct curl_slist *h = NULL;
    char line[256];
    tw_http_src src = {body, len, 0};
    memset(r, 0, sizeof *r);
    if (!c)
        return 0;
    curl_easy_setopt(c, CURLOPT_URL, url);
    curl_easy_setopt(c, CURLOPT_CUSTOMREQUEST, method);
    curl_easy_setopt(c, CURLOPT_WRITEFUNCTION, tw_http_write);
    curl_easy_setopt(c, CURLOPT_WRITEDATA, &r->body);
    curl_easy_setopt(c, CURLOPT_TIMEOUT, 60L);
    curl_easy_setopt(c, CURLOPT_NOSIGNAL, 1L);
    h = curl_slist_append(h, "Expect:");
    if (ctype) {
        snprintf(line, sizeof line, "Content-Type: %s", ctype);
        h = curl_slist_append(h, line);
    }
    if (accept) {
        snprintf(line, sizeof line, "Accept: %s", accept);
        h = curl_slist_append(h, line);
    }
    if (body) {
        curl_easy_setopt(c, CURLOPT_UPLOAD, 1L);
        curl_easy_setopt(c, CURLOPT_READFUNCTION, tw_http_read);
        curl_easy_setopt(c, CURLOPT_READDATA, &src);
        if (chunked)
            h = curl_slist_append(h, "Transfer-Encoding: chunked");
        else
            curl_easy_setopt(c, CURLOPT_INFILESIZE_LARGE, (curl_off_t)len);
    } else if (strcmp(method, "HEAD") == 0) {
        curl_easy_setopt(c, CURLOPT_NOBODY, 1L);
    }
    curl_easy_setopt(c, CURLOPT_HTTPHEADER, h);
    /* A server may answer (413 from the Content-Length header) and close
     * while the body is still being sent: the send then fails, but the
     * response was received, so its status is taken either way. */
    CURLcode rc = curl_easy_perform(c);
    if (rc == CURLE_OK || rc == CURLE_SEND_ERROR || rc == CURLE_RECV_ERROR) {
        char *ct = NULL;
        curl_easy_getinfo(c, CURLINFO_RESPONSE_CODE, &r->status);
        if (curl_easy_getinfo(c, CURLINFO_CONTENT_TYPE, &ct) == CURLE_OK && ct)
            snprintf(r->content_type, sizeof r->content_type, "%s", ct);
    }
    curl_slist_free_all(h);
    curl_easy_cleanup(c);
    if (!r->body.data)
        tw_bytes_add(&r->body, "", 0);
    return r->status;
}

int tw_wait_job(const char *base_url, long long job_id, int timeout_s)
{
    char url[256];
    double t0 = tw_now_s();
    snprintf(url, sizeof url, "%s/v1/jobs/%lld", base_url, job_id);
    while (tw_now_s() - t0 < timeout_s) {
        tw_http_resp r;
        int done = -1;
        if (tw_http("GET", url, NULL, NULL, 0, NULL, 0, &r) == 200) {
            cJSON *j = cJSON_ParseWithLength(r.body.data, r.body.len);
            const cJSON *st = cJSON_GetObjectItemCaseSensitive(j, "status");
            if (cJSON_IsString(st) && strcmp(st->valuestring, "succeeded") == 0)
                done = 1;
            else if (cJSON_IsString(st) && strcmp(st->valuestring, "failed") == 0)
                done = 0;
            cJSON_Delete(j);
        }
        tw_http_resp_free(&r);
        if (done >= 0)
            return done;
        usleep(20000);
    }
    return -1;
}
