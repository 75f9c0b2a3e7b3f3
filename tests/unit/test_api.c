/* The HTTP API against a fake backend: a real server on a free port, spoken
 * to by a small HTTP/1.1 client over sockets. Routes, errors, the history
 * and auth matrices, body limits, server-sent events, static files, metrics. */
#include <arpa/inet.h>
#include <errno.h>
#include <math.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <dirent.h>
#include <linux/sockios.h>
#include <sys/ioctl.h>

#include <cmocka.h>

#include "api/api.h"
#include "common/buf.h"
#include "common/err.h"
#include "common/json.h"

#define RW_TOKEN "rw-token-0123456789abcdef"
#define RO_TOKEN "ro-token-0123456789abcdef"
#define AUTH_RW  "Authorization: Bearer " RW_TOKEN "\r\n"
#define AUTH_RO  "Authorization: Bearer " RO_TOKEN "\r\n"
#define INGEST_TOKEN "daq-token-0123456789abcdef"
#define AUTH_INGEST  "Authorization: Bearer " INGEST_TOKEN "\r\n"

/* ---- fake backend --------------------------------------------------------- */

static struct fake {
    pthread_mutex_t mu;
    int version; /* setpoints version; ETag "vN" */
    char body[8192];
    char if_match[128];
    bool if_match_null;
    api_client_t who;
    int put_calls, scenario_calls, history_calls;
    int scenario_rc;
    api_history_req_t q;
    char q_names[32][64];
    long after;
    int limit;
    api_events_req_t ev; /* the last events request (kinds copied to ev_kinds) */
    char ev_kinds[API_EVENT_KINDS][64];
    int ev_n_kinds;
    bool ready, fail_status;
    int status_pad;       /* bytes of padding in the status document */
    int ingest_calls;
    size_t ingest_len;         /* the body's length as the backend got it */
    bool ingest_has_nul;       /* and whether it held a NUL byte */
    char ingest_ctype[128];    /* Content-Type ("(none)" when absent) */
    char ingest_precision[16]; /* ?precision= ("(none)" when absent) */
    int history_delay_ms; /* the history call takes this long */
    char alarm_id[96];    /* the id the last ack or shelve was given */
    int alarm_calls;
    atomic_int alarm_seq; /* the fake's alarm transitions so far */
    atomic_int status_calls;
} F;

/* A copy of the fake's state taken under its lock: the tests read this,
 * the server's threads write F. */
static struct fake S;

static const struct fake *snap(void)
{
    pthread_mutex_lock(&F.mu);
    size_t from = offsetof(struct fake, version), to = offsetof(struct fake, status_calls);
    memcpy((char *)&S + from, (const char *)&F + from,
           to - from); /* not the lock, not the atomic */
    for (int i = 0; i < S.q.n_channels; i++)
        S.q.channels[i] = S.q_names[i];
    pthread_mutex_unlock(&F.mu);
    return &S;
}

static void fake_reset(void)
{
    pthread_mutex_lock(&F.mu);
    F.version = 1;
    F.body[0] = F.if_match[0] = '\0';
    F.if_match_null = false;
    memset(&F.who, 0, sizeof F.who);
    F.put_calls = F.scenario_calls = F.history_calls = 0;
    F.scenario_rc = 0;
    memset(&F.q, 0, sizeof F.q);
    F.after = -1;
    F.limit = -1;
    F.ready = true;
    F.fail_status = false;
    F.status_pad = 0;
    F.history_delay_ms = 0;
    F.ingest_calls = 0;
    F.ingest_len = 0;
    F.ingest_has_nul = false;
    F.ingest_ctype[0] = F.ingest_precision[0] = '\0';
    F.alarm_id[0] = '\0';
    F.alarm_calls = 0;
    pthread_mutex_unlock(&F.mu);
    atomic_store(&F.alarm_seq, 0);
    atomic_store(&F.status_calls, 0);
}

static char *fake_status(void *ctx)
{
    (void)ctx;
    int n = atomic_fetch_add(&F.status_calls, 1) + 1;
    pthread_mutex_lock(&F.mu);
    bool fail = F.fail_status;
    int pad = F.status_pad;
    pthread_mutex_unlock(&F.mu);
    if (fail)
        return NULL;
    /* pretty-printed on purpose: the stream must split it into data lines */
    buf_t b = BUF_INIT;
    buf_printf(&b, "{\n  \"source\": \"simulation\",\n  \"n\": %d", n);
    if (pad > 0) {
        buf_puts(&b, ",\n  \"pad\": \"");
        for (int i = 0; i < pad; i++)
            buf_putc(&b, 'x');
        buf_putc(&b, '"');
    }
    buf_puts(&b, "\n}");
    return buf_finish(&b, NULL);
}

static char *fake_setpoints(void *ctx, char *etag, size_t len)
{
    (void)ctx;
    pthread_mutex_lock(&F.mu);
    int v = F.version;
    pthread_mutex_unlock(&F.mu);
    snprintf(etag, len, "\"v%d\"", v);
    char buf[128];
    snprintf(buf, sizeof buf, "{\"damping_mode\":\"constant\",\"version\":%d}", v);
    return strdup(buf);
}

static int set_err(api_error_t *e, int rc, const char *msg)
{
    e->rc = rc;
    snprintf(e->message, sizeof e->message, "%s", msg);
    return rc;
}

static int fake_put(void *ctx, const char *body, const char *if_match, const api_client_t *who,
                    char *etag, size_t etag_len, api_error_t *err)
{
    (void)ctx;
    pthread_mutex_lock(&F.mu);
    F.put_calls++;
    snprintf(F.body, sizeof F.body, "%s", body);
    F.if_match_null = if_match == NULL;
    snprintf(F.if_match, sizeof F.if_match, "%s", if_match ? if_match : "");
    F.who = *who;
    char cur[32];
    snprintf(cur, sizeof cur, "\"v%d\"", F.version);
    int rc = 0;
    if (if_match && strcmp(if_match, cur) != 0) {
        rc = set_err(err, TD_ESTALE, "setpoints: ETag is stale");
    } else if (strstr(body, "\"epsilon\": 99")) {
        rc = set_err(err, TD_ERANGE, "setpoints.epsilon: must be in [0.001, 100], got 200");
    } else {
        F.version++;
        snprintf(etag, etag_len, "\"v%d\"", F.version);
    }
    pthread_mutex_unlock(&F.mu);
    return rc;
}

static int fake_scenario(void *ctx, const char *body, const api_client_t *who, api_error_t *err)
{
    (void)ctx;
    pthread_mutex_lock(&F.mu);
    F.scenario_calls++;
    snprintf(F.body, sizeof F.body, "%s", body);
    F.who = *who;
    int rc = F.scenario_rc;
    pthread_mutex_unlock(&F.mu);
    if (strstr(body, "bogus")) {
        return set_err(err, TD_EINVAL, "scenario.action: must be startup");
    }
    if (strstr(body, "silent"))
        return TD_EPARSE; /* no message: the td_err code's own */
    return rc;
}

static char *fake_channels(void *ctx)
{
    (void)ctx;
    return strdup("{\"channels\":[{\"name\":\"motor_speed_rpm\",\"unit\":\"rpm\"}]}");
}

static char *fake_history(void *ctx, const api_history_req_t *q, api_error_t *err)
{
    (void)ctx;
    pthread_mutex_lock(&F.mu);
    F.history_calls++;
    int delay_ms = F.history_delay_ms;
    F.q = *q;
    for (int i = 0; i < q->n_channels; i++) {
        snprintf(F.q_names[i], sizeof F.q_names[i], "%s", q->channels[i]);
        F.q.channels[i] = F.q_names[i];
    }
    pthread_mutex_unlock(&F.mu);
    if (delay_ms > 0) {
        struct timespec ts = {delay_ms / 1000, (long)(delay_ms % 1000) * 1000000L};
        nanosleep(&ts, NULL);
    }
    for (int i = 0; i < q->n_channels; i++)
        if (strcmp(q->channels[i], "nope") == 0) {
            set_err(err, TD_ENOTFOUND, "channels: 'nope' is not a channel");
            return NULL;
        }
    if (q->csv)
        return strdup("t,motor_speed_rpm_mean\n1.5,1465\n");
    return strdup("{\"t\":[1.5],\"series\":{}}");
}

static char *fake_audit(void *ctx, long after, int limit)
{
    (void)ctx;
    pthread_mutex_lock(&F.mu);
    F.after = after;
    F.limit = limit;
    pthread_mutex_unlock(&F.mu);
    return strdup("{\"audit\":[]}");
}

static char *fake_events(void *ctx, const api_events_req_t *q)
{
    (void)ctx;
    pthread_mutex_lock(&F.mu);
    F.after = q->after;
    F.limit = q->limit;
    F.ev = *q;
    F.ev_n_kinds = q->n_kinds;
    for (int i = 0; i < q->n_kinds; i++)
        snprintf(F.ev_kinds[i], sizeof F.ev_kinds[i], "%s", q->kinds[i]);
    pthread_mutex_unlock(&F.mu);
    return strdup("{\"events\":[]}");
}

static char *fake_eigen(void *ctx)
{
    (void)ctx;
    return strdup("{\"modes\":[{\"f_Hz\":4.506}]}");
}

static char *fake_metrics(void *ctx)
{
    (void)ctx;
    return strdup("# HELP torsiond_engine_overruns_total Control periods overrun.\n"
                  "# TYPE torsiond_engine_overruns_total counter\n"
                  "torsiond_engine_overruns_total 3"); /* no final newline on purpose */
}

/* The verdict is picked by a word in the body. */
static int fake_ingest(void *ctx, const char *body, size_t len, const char *ctype,
                       const char *precision, const api_client_t *who, char **doc,
                       api_error_t *err)
{
    (void)ctx;
    pthread_mutex_lock(&F.mu);
    F.ingest_calls++;
    F.ingest_len = len;
    F.ingest_has_nul = memchr(body, '\0', len) != NULL;
    snprintf(F.ingest_ctype, sizeof F.ingest_ctype, "%s", ctype ? ctype : "(none)");
    snprintf(F.ingest_precision, sizeof F.ingest_precision, "%s", precision ? precision : "(none)");
    F.who = *who;
    pthread_mutex_unlock(&F.mu);
    static const struct {
        const char *word;
        int rc;
        const char *msg;
    } verdicts[] = {
        {"busy", TD_EBUSY, "ingest: the storage writer cannot keep up; nothing was stored"},
        {"conflict", TD_ECONFLICT, "line 2: housing_torque_Nm at t = 1 conflicts"},
        {"media", TD_EMEDIA, "ingest: Content-Type text/xml is none of text/plain, text/csv"},
        {"toomany", TD_ETOOBIG, "the batch has more than 5 samples (the limit), at line 2"},
        {"notsup", TD_ENOTSUP, "storage of rig samples is not in this build"},
        {"full", TD_EFULL, "storage: disk full"},
        {"syntax", TD_EPARSE, "line 1: field x: expected '='"},
    };
    for (size_t i = 0; i < sizeof verdicts / sizeof verdicts[0]; i++)
        if (strstr(body, verdicts[i].word))
            return set_err(err, verdicts[i].rc, verdicts[i].msg);
    *doc = strdup("{\"accepted\":2}");
    return 0;
}

static char *fake_command(void *ctx)
{
    (void)ctx;
    return strdup("{\"seq\":7,\"damping_Nspm\":1125}");
}

static char *fake_alarms(void *ctx)
{
    (void)ctx;
    return strdup("{\"alarms\":[{\"id\":\"pp\",\"state\":\"active_unacked\"}]}");
}

static char *fake_alarms_config(void *ctx)
{
    (void)ctx;
    return strdup("{\"Mn_Nm\":143,\"alarms\":[]}");
}

/* known: "pp" (ackable once) and "st" (nothing to ack) */
static int fake_alarm_ack(void *ctx, const char *id, const api_client_t *who, char **doc,
                          api_error_t *err)
{
    (void)ctx;
    pthread_mutex_lock(&F.mu);
    snprintf(F.alarm_id, sizeof F.alarm_id, "%s", id);
    F.alarm_calls++;
    F.who = *who;
    pthread_mutex_unlock(&F.mu);
    if (!strcmp(id, "st"))
        return set_err(err, TD_ECONFLICT, "alarms.st: nothing to acknowledge (state normal)");
    if (strcmp(id, "pp"))
        return set_err(err, TD_ENOTFOUND, "alarms.x: no such alarm");
    atomic_fetch_add(&F.alarm_seq, 1);
    *doc = strdup("{\"id\":\"pp\",\"state\":\"active_acked\"}");
    return 0;
}

static int fake_alarm_shelve(void *ctx, const char *id, const char *body, const api_client_t *who,
                             char **doc, api_error_t *err)
{
    (void)ctx;
    (void)who;
    pthread_mutex_lock(&F.mu);
    snprintf(F.alarm_id, sizeof F.alarm_id, "%s", id);
    snprintf(F.body, sizeof F.body, "%s", body);
    F.alarm_calls++;
    pthread_mutex_unlock(&F.mu);
    if (!strstr(body, "duration_s"))
        return set_err(err, TD_EINVAL, "shelve.duration_s: required");
    *doc = strdup("{\"id\":\"pp\",\"state\":\"shelved\"}");
    return 0;
}

/* one "event: alarm" per ack since *after */
static char *fake_alarm_events(void *ctx, unsigned long *after)
{
    (void)ctx;
    buf_t o = BUF_INIT;
    buf_puts(&o, "");
    unsigned long now = (unsigned long)atomic_load(&F.alarm_seq);
    for (; *after < now; (*after)++)
        buf_printf(&o, "event: alarm\ndata: {\"seq\":%lu,\"kind\":\"alarm_ack\"}\n\n",
                   *after + 1);
    return buf_finish(&o, NULL);
}

static bool fake_ready(void *ctx)
{
    (void)ctx;
    pthread_mutex_lock(&F.mu);
    bool r = F.ready;
    pthread_mutex_unlock(&F.mu);
    return r;
}

static const api_backend_t fake_be = {
    .ctx = NULL,
    .status_json = fake_status,
    .setpoints_json = fake_setpoints,
    .setpoints_put = fake_put,
    .scenario_post = fake_scenario,
    .channels_json = fake_channels,
    .history = fake_history,
    .events_json = fake_events,
    .audit_json = fake_audit,
    .eigen_json = fake_eigen,
    .metrics_text = fake_metrics,
    .ready = fake_ready,
    .ingest = fake_ingest,
    .command_json = fake_command,
    .alarms_json = fake_alarms,
    .alarms_config_json = fake_alarms_config,
    .alarm_ack = fake_alarm_ack,
    .alarm_shelve = fake_alarm_shelve,
    .alarm_events_sse = fake_alarm_events,
};

/* ---- files ------------------------------------------------------------------ */

static char g_dir[64], g_tokens[128], g_static[128];

static void write_file(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
}

static int group_setup(void **state)
{
    (void)state;
    pthread_mutex_init(&F.mu, NULL);
    snprintf(g_dir, sizeof g_dir, "/tmp/test_api_XXXXXX");
    if (!mkdtemp(g_dir))
        return -1;
    snprintf(g_tokens, sizeof g_tokens, "%s/tokens", g_dir);
    write_file(g_tokens, "# NAME TOKEN rw|ro\n"
                         "alice " RW_TOKEN " rw\n"
                         "\n"
                         "viewer " RO_TOKEN " ro\n"
                         "daq " INGEST_TOKEN " ingest\n");
    chmod(g_tokens, 0600);
    snprintf(g_static, sizeof g_static, "%s/www", g_dir);
    mkdir(g_static, 0755);
    char p[256];
    static const char *const files[][2] = {
        {"index.html", "<!doctype html><title>torsiond</title>"},
        {"app.js", "console.log('hi');"},
        {"style.css", "body{}"},
        {"icon.svg", "<svg xmlns='http://www.w3.org/2000/svg'/>"},
        {"logo.png", "\x89PNG\r\n"},
        {"data.json", "{\"a\":1}"},
        {".hidden", "secret"},
        {"tool.exe", "MZ"},
        {"sub/index.html", "<p>sub index</p>"},
        {"sub/page.html", "<p>sub page</p>"},
    };
    snprintf(p, sizeof p, "%s/sub", g_static);
    mkdir(p, 0755);
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        snprintf(p, sizeof p, "%s/%s", g_static, files[i][0]);
        write_file(p, files[i][1]);
    }
    snprintf(p, sizeof p, "%s/secret.html", g_dir);
    write_file(p, "outside");
    char link[256];
    snprintf(link, sizeof link, "%s/link.html", g_static);
    if (symlink(p, link) != 0)
        return -1;
    return 0;
}

static int group_teardown(void **state)
{
    (void)state;
    char cmd[128];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", g_dir);
    if (system(cmd) != 0)
        return -1;
    pthread_mutex_destroy(&F.mu);
    return 0;
}

/* ---- a small HTTP/1.1 client ------------------------------------------------ */

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int tcp_connect(int port)
{
    int fd = socket(AF_INET, SOCK_STREAM, 0);
    assert_true(fd >= 0);
    struct sockaddr_in sa;
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    sa.sin_port = htons((uint16_t)port);
    sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    assert_int_equal(connect(fd, (struct sockaddr *)&sa, sizeof sa), 0);
    return fd;
}

static void send_all(int fd, const char *p, size_t n)
{
    while (n > 0) {
        ssize_t k = send(fd, p, n, MSG_NOSIGNAL);
        if (k < 0 && errno == EINTR)
            continue;
        if (k <= 0)
            return; /* the server may close early (413); the reply tells */
        p += k;
        n -= (size_t)k;
    }
}

/* Reads what arrives within timeout_s into buf (appending); returns bytes
 * read this call, stopping at EOF (*eof set). */
static size_t recv_some(int fd, char **buf, size_t *len, size_t *cap, double timeout_s, bool *eof)
{
    size_t got = 0;
    double end = now_s() + timeout_s;
    for (;;) {
        double left = end - now_s();
        if (left <= 0)
            break;
        struct pollfd pfd = {.fd = fd, .events = POLLIN};
        int pr = poll(&pfd, 1, (int)(left * 1000) + 1);
        if (pr <= 0)
            break;
        if (*len + 4097 > *cap) {
            *cap = (*cap ? 2 * *cap : 8192) + 4097;
            *buf = realloc(*buf, *cap);
            assert_non_null(*buf);
        }
        ssize_t k = recv(fd, *buf + *len, *cap - *len - 1, 0);
        if (k <= 0) {
            *eof = true;
            break;
        }
        *len += (size_t)k;
        (*buf)[*len] = '\0';
        got += (size_t)k;
        break;
    }
    return got;
}

typedef struct {
    int status;
    char head[8192]; /* status line and headers */
    char *body;
    size_t body_len;
} resp_t;

static void resp_free(resp_t *r)
{
    free(r->body);
}

/* value of header name in r (case-insensitive), or NULL (static buffer) */
static const char *header(const resp_t *r, const char *name)
{
    static char val[1024];
    size_t nl = strlen(name);
    const char *p = strstr(r->head, "\r\n");
    while (p && p[2]) {
        p += 2;
        if (strncasecmp(p, name, nl) == 0 && p[nl] == ':') {
            const char *v = p + nl + 1;
            while (*v == ' ')
                v++;
            const char *e = strstr(v, "\r\n");
            size_t n = e ? (size_t)(e - v) : strlen(v);
            snprintf(val, sizeof val, "%.*s", (int)n, v);
            return val;
        }
        p = strstr(p, "\r\n");
    }
    return NULL;
}

/* decodes a chunked body in place; returns its length */
static size_t dechunk(char *b, size_t n)
{
    size_t in = 0, out = 0;
    while (in < n) {
        char *end;
        unsigned long sz = strtoul(b + in, &end, 16);
        char *crlf = strstr(b + in, "\r\n");
        if (!crlf || end > crlf)
            break;
        in = (size_t)(crlf - b) + 2;
        if (sz == 0 || in + sz > n)
            break;
        memmove(b + out, b + in, sz);
        out += sz;
        in += sz + 2;
    }
    b[out] = '\0';
    return out;
}

static void parse_response(char *raw, size_t len, resp_t *out)
{
    memset(out, 0, sizeof *out);
    char *sep = raw ? strstr(raw, "\r\n\r\n") : NULL;
    assert_non_null(sep);
    size_t hl = (size_t)(sep - raw) + 2;
    assert_true(hl < sizeof out->head);
    memcpy(out->head, raw, hl);
    out->head[hl] = '\0';
    assert_int_equal(sscanf(raw, "HTTP/1.%*d %d", &out->status), 1);
    size_t bl = len - (hl + 2);
    out->body = malloc(bl + 1);
    memcpy(out->body, sep + 4, bl);
    out->body[bl] = '\0';
    const char *te = header(out, "Transfer-Encoding");
    out->body_len = te && strcasecmp(te, "chunked") == 0 ? dechunk(out->body, bl) : bl;
}

/* Sends raw request text, reads to EOF (the request should ask for
 * Connection: close), parses. */
static void http_raw(int port, const char *req, size_t req_len, resp_t *out)
{
    int fd = tcp_connect(port);
    send_all(fd, req, req_len);
    char *buf = NULL;
    size_t len = 0, cap = 0;
    bool eof = false;
    double end = now_s() + 5;
    while (!eof && now_s() < end)
        recv_some(fd, &buf, &len, &cap, end - now_s(), &eof);
    close(fd);
    assert_true(eof);
    parse_response(buf, len, out);
    free(buf);
}

/* One request; headers are extra "Name: value\r\n" lines (or NULL). */
static int http(int port, const char *method, const char *path, const char *headers,
                const char *body, resp_t *out)
{
    size_t bl = body ? strlen(body) : 0;
    buf_t req = BUF_INIT;
    buf_printf(&req, "%s %s HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n", method, path);
    if (headers)
        buf_puts(&req, headers);
    if (body)
        buf_printf(&req, "Content-Type: application/json\r\nContent-Length: %zu\r\n", bl);
    buf_puts(&req, "\r\n");
    if (body)
        buf_puts(&req, body);
    assert_int_equal(buf_error(&req), 0);
    http_raw(port, buf_str(&req), req.len, out);
    buf_reset(&req);
    return out->status;
}

static int GET(int port, const char *path, resp_t *out)
{
    return http(port, "GET", path, NULL, NULL, out);
}

/* the error body's code and that its message contains what */
static void assert_error(const resp_t *r, int status, const char *code, const char *what)
{
    if (r->status != status || !strstr(r->body, code) || (what && !strstr(r->body, what)))
        print_error("want %d %s '%s', got %d %s\n", status, code, what ? what : "", r->status,
                    r->body);
    assert_int_equal(r->status, status);
    char want[96];
    snprintf(want, sizeof want, "{\"error\":{\"code\":\"%s\",\"message\":\"", code);
    assert_true(strncmp(r->body, want, strlen(want)) == 0);
    if (what)
        assert_non_null(strstr(r->body, what));
    assert_string_equal(header(r, "Content-Type"), "application/json");
    assert_string_equal(header(r, "X-Content-Type-Options"), "nosniff");
    assert_string_equal(header(r, "Cache-Control"), "no-store");
}

/* ---- servers ------------------------------------------------------------------- */

static void base_cfg(api_config_t *c)
{
    api_config_default(c);
    c->port = 0;
    c->token_file = g_tokens;
    c->static_dir = g_static;
    c->max_body = 4096;
}

static api_t *start(const api_config_t *c)
{
    fake_reset();
    char why[256] = "";
    api_t *a = api_start(c, &fake_be, why, sizeof why);
    if (!a)
        print_error("api_start: %s\n", why);
    assert_non_null(a);
    assert_true(api_port(a) > 0);
    return a;
}

static api_t *start_default(void)
{
    api_config_t c;
    base_cfg(&c);
    return start(&c);
}

/* ---- tests ------------------------------------------------------------------------ */

static void test_defaults_and_port(void **state)
{
    (void)state;
    api_config_t c;
    api_config_default(&c);
    assert_string_equal(c.bind, "127.0.0.1");
    assert_int_equal(c.port, 8080);
    assert_int_equal(c.max_connections, 256);
    assert_int_equal(c.max_per_ip, 64);
    assert_int_equal(c.timeout_s, 10);
    assert_int_equal(c.request_timeout_s, 10);
    assert_int_equal(c.max_body, 65536);
    assert_int_equal(c.threads, 2);
    assert_null(c.token_file);
    assert_false(c.protect_reads);

    api_t *a = start_default();
    int port = api_port(a);
    assert_true(port > 0 && port < 65536);
    /* the same port again: refused, saying why */
    base_cfg(&c);
    c.port = port;
    char why[256] = "";
    assert_null(api_start(&c, &fake_be, why, sizeof why));
    assert_non_null(strstr(why, "api: cannot listen on 127.0.0.1:"));
    /* bad configurations */
    base_cfg(&c);
    c.threads = 0;
    assert_null(api_start(&c, &fake_be, why, sizeof why));
    assert_non_null(strstr(why, "threads"));
    base_cfg(&c);
    c.request_timeout_s = 0;
    assert_null(api_start(&c, &fake_be, why, sizeof why));
    assert_string_equal(why, "api: request_timeout_s 0: must be in [1, 86400]");
    base_cfg(&c);
    c.timeout_s = 0;
    assert_null(api_start(&c, &fake_be, why, sizeof why));
    assert_string_equal(why, "api: timeout_s 0: must be in [1, 86400]");
    base_cfg(&c);
    c.bind = "not an address";
    assert_null(api_start(&c, &fake_be, why, sizeof why));
    assert_non_null(strstr(why, "api: bind address not an address"));
    base_cfg(&c);
    c.static_dir = "/nonexistent/www";
    assert_null(api_start(&c, &fake_be, why, sizeof why));
    assert_non_null(strstr(why, "static_dir /nonexistent/www"));
    api_stop(a);
    api_stop(NULL);
    assert_int_equal(api_port(NULL), -1);
}

static void test_bad_token_file(void **state)
{
    (void)state;
    char path[160];
    snprintf(path, sizeof path, "%s/bad_tokens", g_dir);
    write_file(path, "# ok so far\n"
                     "alice " RW_TOKEN " rw\n"
                     "bob " RO_TOKEN "\n");
    chmod(path, 0600);
    api_config_t c;
    base_cfg(&c);
    c.token_file = path;
    char why[256] = "", want[256];
    assert_null(api_start(&c, &fake_be, why, sizeof why));
    snprintf(want, sizeof want, "tokens: %s: line 3: expected NAME TOKEN rw|ro|ingest", path);
    assert_string_equal(why, want);
    c.token_file = "/nonexistent/tokens";
    assert_null(api_start(&c, &fake_be, why, sizeof why));
    assert_string_equal(why, "tokens: /nonexistent/tokens: No such file or directory");
}

/* api_reload_tokens: the new set replaces the old at once, a bad file keeps
 * the old one and says why, NULL leaves no tokens */
static void test_reload_tokens(void **state)
{
    (void)state;
    api_t *a = start_default();
    int port = api_port(a);
    const char *body = "{\"damping_mode\": \"off\"}";
    resp_t r;
    assert_int_equal(http(port, "PUT", "/api/v1/setpoints", AUTH_RW, body, &r), 200);
    resp_free(&r);
    char path[160], why[256] = "";
    snprintf(path, sizeof path, "%s/reload_tokens", g_dir);
    write_file(path, "carol new-rw-token-0123456789 rw\n");
    chmod(path, 0600);
    assert_int_equal(api_reload_tokens(a, path, why, sizeof why), 1);
    http(port, "PUT", "/api/v1/setpoints", AUTH_RW, body, &r);
    assert_error(&r, 401, "unauthorized", "unknown token");
    resp_free(&r);
    assert_int_equal(http(port, "PUT", "/api/v1/setpoints",
                          "Authorization: Bearer new-rw-token-0123456789\r\n", body, &r),
                     200);
    resp_free(&r);
    /* a file others may read is refused: the set in force stays */
    chmod(path, 0644);
    assert_int_equal(api_reload_tokens(a, path, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "too open"));
    assert_int_equal(http(port, "PUT", "/api/v1/setpoints",
                          "Authorization: Bearer new-rw-token-0123456789\r\n", body, &r),
                     200);
    resp_free(&r);
    /* no token file: every write refused */
    assert_int_equal(api_reload_tokens(a, NULL, why, sizeof why), 0);
    http(port, "PUT", "/api/v1/setpoints", "Authorization: Bearer new-rw-token-0123456789\r\n",
         body, &r);
    assert_error(&r, 401, "unauthorized", "no tokens are configured");
    resp_free(&r);
    api_stop(a);
    unlink(path);
}

/* api_open finds every refusal and holds the port, serving nothing until api_serve */
static void test_open_then_serve(void **state)
{
    (void)state;
    fake_reset();
    api_config_t c;
    base_cfg(&c);
    char why[256] = "";
    api_t *a = NULL;
    assert_int_equal(api_open(&c, &a, why, sizeof why), 0);
    assert_non_null(a);
    int port = api_port(a);
    assert_true(port > 0 && port < 65536);
    /* bound and listening: a client's connection queues; the same port is refused, busy */
    int early = tcp_connect(port);
    api_t *b = (api_t *)&b; /* not NULL: a refusal must clear it */
    c.port = port;
    assert_int_equal(api_open(&c, &b, why, sizeof why), TD_EBUSY);
    assert_null(b);
    char want[96];
    snprintf(want, sizeof want, "api: cannot listen on 127.0.0.1:%d: Address already in use", port);
    assert_string_equal(why, want);
    /* refusals of api_open: each an invalid configuration, each with its message */
    base_cfg(&c);
    c.bind = "no.such.host.invalid";
    assert_int_equal(api_open(&c, &b, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "api: bind address no.such.host.invalid: "));
    base_cfg(&c);
    c.bind = "192.0.2.1"; /* TEST-NET-1: not an address of this host */
    assert_int_equal(api_open(&c, &b, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "(not an address of this host)"));
    char loose[160];
    snprintf(loose, sizeof loose, "%s/loose_tokens", g_dir);
    write_file(loose, "alice " RW_TOKEN " rw\n");
    chmod(loose, 0640);
    base_cfg(&c);
    c.token_file = loose;
    assert_int_equal(api_open(&c, &b, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "permissions 0640 are too open"));
    assert_null(b);
    /* nothing is served before api_serve: the queued client gets no answer */
    struct pollfd pf = {.fd = early, .events = POLLIN};
    assert_int_equal(poll(&pf, 1, 100), 0);
    assert_int_equal(api_serve(NULL, &fake_be, why, sizeof why), TD_EINVAL);
    assert_int_equal(api_serve(a, &fake_be, why, sizeof why), 0);
    assert_int_equal(api_serve(a, &fake_be, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "api: served already");
    assert_int_equal(api_port(a), port);
    /* the connection queued before api_serve is served now */
    const char *req = "GET /livez HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
    send_all(early, req, strlen(req));
    char got[64] = "";
    assert_int_equal(poll(&pf, 1, 2000), 1);
    assert_true(recv(early, got, sizeof got - 1, 0) > 12);
    assert_memory_equal(got, "HTTP/1.1 200", 12);
    close(early);
    resp_t r;
    assert_int_equal(GET(port, "/api/v1/status", &r), 200);
    resp_free(&r);
    api_stop(a);
    /* opened, never served: api_stop closes the socket, so the port is free again */
    base_cfg(&c);
    c.port = port;
    assert_int_equal(api_open(&c, &a, why, sizeof why), 0);
    api_stop(a);
    assert_int_equal(api_open(&c, &a, why, sizeof why), 0);
    api_stop(a);
}

static void test_read_routes(void **state)
{
    (void)state;
    api_t *a = start_default();
    int port = api_port(a);
    resp_t r;

    assert_int_equal(GET(port, "/api/v1/status", &r), 200);
    assert_string_equal(header(&r, "Content-Type"), "application/json");
    assert_string_equal(header(&r, "Cache-Control"), "no-store");
    assert_string_equal(header(&r, "X-Content-Type-Options"), "nosniff");
    assert_non_null(strstr(r.body, "\"source\": \"simulation\""));
    resp_free(&r);
    /* query parameters of a parameterless route are ignored (cache busters) */
    assert_int_equal(GET(port, "/api/v1/status?_=123", &r), 200);
    resp_free(&r);

    assert_int_equal(GET(port, "/api/v1/setpoints", &r), 200);
    assert_string_equal(header(&r, "ETag"), "\"v1\"");
    assert_string_equal(r.body, "{\"damping_mode\":\"constant\",\"version\":1}");
    resp_free(&r);
    /* If-None-Match with the current ETag: 304 and no body */
    assert_int_equal(
        http(port, "GET", "/api/v1/setpoints", "If-None-Match: \"v0\", \"v1\"\r\n", NULL, &r), 304);
    assert_int_equal(r.body_len, 0);
    assert_string_equal(header(&r, "ETag"), "\"v1\"");
    resp_free(&r);

    assert_int_equal(GET(port, "/api/v1/channels", &r), 200);
    assert_non_null(strstr(r.body, "motor_speed_rpm"));
    resp_free(&r);

    assert_int_equal(GET(port, "/api/v1/model/eigen", &r), 200);
    assert_non_null(strstr(r.body, "4.506"));
    resp_free(&r);

    assert_int_equal(GET(port, "/api/v1/events?after=41&limit=7", &r), 200);
    assert_string_equal(r.body, "{\"events\":[]}");
    assert_int_equal(snap()->after, 41);
    assert_int_equal(snap()->limit, 7);
    assert_false(snap()->ev.newest_first); /* after alone: the old clients' order */
    assert_true(isinf(snap()->ev.from) && snap()->ev.from < 0 && isinf(snap()->ev.to));
    assert_int_equal(snap()->ev_n_kinds, 0);
    resp_free(&r);
    /* without after: newest first; kinds, times and the before cursor pass through */
    assert_int_equal(GET(port,
                         "/api/v1/events?limit=3&kind=alarm.raise,storage&before=90"
                         "&from=2026-12-16T23:00:00Z&to=2026-12-17T01:00:00.25%2B01:00",
                         &r),
                     200);
    assert_true(snap()->ev.newest_first);
    assert_int_equal(snap()->ev.before, 90);
    assert_int_equal(snap()->ev.after, 0);
    assert_int_equal(snap()->ev.limit, 3);
    assert_int_equal(snap()->ev_n_kinds, 2);
    assert_string_equal(snap()->ev_kinds[0], "alarm.raise");
    assert_string_equal(snap()->ev_kinds[1], "storage");
    assert_true(snap()->ev.from == 1797462000.0);
    assert_true(snap()->ev.to == 1797465600.25);
    resp_free(&r);
    assert_int_equal(GET(port, "/api/v1/events", &r), 200);
    assert_true(snap()->ev.newest_first);
    assert_int_equal(snap()->ev.limit, 100);
    resp_free(&r);
    assert_int_equal(GET(port, "/api/v1/events?after=3&order=desc", &r), 200);
    assert_true(snap()->ev.newest_first);
    resp_free(&r);
    assert_int_equal(GET(port, "/api/v1/audit", &r), 200);
    assert_int_equal(snap()->after, 0);
    assert_int_equal(snap()->limit, 100);
    resp_free(&r);
    static const struct {
        const char *path, *what;
    } bad[] = {
        {"/api/v1/events?limit=0", "limit: must be an integer in [1, 1000]"},
        {"/api/v1/events?limit=1001", "limit: must be an integer in [1, 1000]"},
        {"/api/v1/audit?limit=ten", "limit: must be an integer in [1, 1000]"},
        {"/api/v1/audit?after=-1", "after: must be an integer >= 0"},
        {"/api/v1/audit?after=1.5", "after: must be an integer >= 0"},
        {"/api/v1/events?before=0", "before: must be an integer >= 1"},
        {"/api/v1/events?after=5&before=6", "before: must be greater than after + 1"},
        {"/api/v1/events?order=up", "order: must be asc (oldest first) or desc (newest first)"},
        {"/api/v1/events?kind=a,,b", "kind: '' is not an event kind"},
        {"/api/v1/events?kind=a%20b", "kind: 'a b' is not an event kind"},
        {"/api/v1/events?kind=a,b,c,d,e,f,g,h,i", "kind: at most 8 kinds"},
        {"/api/v1/events?from=now&to=now-1h", "to: must be greater than from"},
        {"/api/v1/events?from=2026-12-16", "from: a date needs a time and an offset"},
        {"/api/v1/events?colour=red", "colour: unknown parameter"},
        {"/api/v1/events?limit=1&limit=2", "limit: given more than once"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        GET(port, bad[i].path, &r);
        assert_error(&r, 400, "bad_request", bad[i].what);
        resp_free(&r);
    }

    assert_int_equal(GET(port, "/livez", &r), 200);
    assert_string_equal(r.body, "{\"status\":\"ok\"}");
    resp_free(&r);
    assert_int_equal(GET(port, "/readyz", &r), 200);
    resp_free(&r);
    pthread_mutex_lock(&F.mu);
    F.ready = false;
    pthread_mutex_unlock(&F.mu);
    GET(port, "/readyz", &r);
    assert_error(&r, 503, "not_ready", "not ready");
    resp_free(&r);

    /* HEAD: the headers of GET, no body */
    assert_int_equal(http(port, "HEAD", "/api/v1/status", NULL, NULL, &r), 200);
    assert_int_equal(r.body_len, 0);
    assert_string_equal(header(&r, "Content-Type"), "application/json");
    resp_free(&r);
    /* OPTIONS: the methods of a route */
    assert_int_equal(http(port, "OPTIONS", "/api/v1/setpoints", NULL, NULL, &r), 204);
    assert_string_equal(header(&r, "Allow"), "GET, HEAD, PUT, OPTIONS");
    resp_free(&r);
    /* a body on a GET is ignored */
    assert_int_equal(http(port, "GET", "/api/v1/channels", NULL, "{\"ignored\": true}", &r), 200);
    resp_free(&r);
    api_stop(a);
}

static void test_not_found_and_methods(void **state)
{
    (void)state;
    api_t *a = start_default();
    int port = api_port(a);
    resp_t r;
    GET(port, "/api/v1/nope", &r);
    assert_error(&r, 404, "not_found", "/api/v1/nope: no such route");
    resp_free(&r);
    GET(port, "/api/v1/status/", &r);
    assert_error(&r, 404, "not_found", NULL);
    resp_free(&r);
    http(port, "DELETE", "/api/v2/status", NULL, NULL, &r);
    assert_error(&r, 404, "not_found", NULL);
    resp_free(&r);

    static const struct {
        const char *method, *path, *allow;
    } m[] = {
        {"POST", "/api/v1/status", "GET, HEAD, OPTIONS"},
        {"DELETE", "/api/v1/setpoints", "GET, HEAD, PUT, OPTIONS"},
        {"POST", "/api/v1/setpoints", "GET, HEAD, PUT, OPTIONS"},
        {"GET", "/api/v1/scenario", "POST, OPTIONS"},
        {"PATCH", "/metrics", "GET, HEAD, OPTIONS"},
        {"PUT", "/api/v1/history", "GET, HEAD, OPTIONS"},
        {"POST", "/index.html", "GET, HEAD, OPTIONS"},
    };
    for (size_t i = 0; i < sizeof m / sizeof m[0]; i++) {
        http(port, m[i].method, m[i].path, AUTH_RW, NULL, &r);
        assert_error(&r, 405, "method_not_allowed", "not allowed");
        assert_non_null(header(&r, "Allow"));
        assert_string_equal(header(&r, "Allow"), m[i].allow);
        resp_free(&r);
    }
    assert_int_equal(snap()->put_calls + snap()->scenario_calls, 0);
    api_stop(a);
}

static void test_history(void **state)
{
    (void)state;
    api_t *a = start_default();
    int port = api_port(a);
    resp_t r;
    assert_int_equal(GET(port,
                         "/api/v1/history?channels=motor_speed_rpm,shaft_in_torque_Nm"
                         "&from=1700000000&to=1700000600.5",
                         &r),
                     200);
    assert_string_equal(header(&r, "Content-Type"), "application/json");
    assert_int_equal(snap()->q.n_channels, 2);
    assert_string_equal(snap()->q.channels[0], "motor_speed_rpm");
    assert_string_equal(snap()->q.channels[1], "shaft_in_torque_Nm");
    assert_true(snap()->q.from == 1700000000.0);
    assert_true(snap()->q.to == 1700000600.5);
    assert_int_equal(snap()->q.points, 1000);
    assert_false(snap()->q.csv);
    resp_free(&r);
    assert_int_equal(
        GET(port, "/api/v1/history?format=csv&points=10000&to=2e9&from=1.5e9&channels=a", &r), 200);
    assert_string_equal(header(&r, "Content-Type"), "text/csv; charset=utf-8");
    assert_string_equal(r.body, "t,motor_speed_rpm_mean\n1.5,1465\n");
    assert_string_equal(header(&r, "Content-Disposition"),
                        "attachment; filename=\"torsiond-history-20170714T024000Z-20330518T033320Z.csv\"");
    assert_true(snap()->q.csv);
    assert_int_equal(snap()->q.points, 10000);
    assert_true(snap()->q.from == 1.5e9 && snap()->q.to == 2e9);
    resp_free(&r);
    /* RFC 3339 with a percent-encoded '+' and a fraction, and the JSON answer has no
     * Content-Disposition */
    assert_int_equal(GET(port,
                         "/api/v1/history?channels=a&from=2026-12-16T23:00:00.5%2B01:00"
                         "&to=2026-12-16T23:00:00Z",
                         &r),
                     200);
    assert_true(snap()->q.from == 1797462000.5 - 3600 && snap()->q.to == 1797462000.0);
    assert_null(header(&r, "Content-Disposition"));
    resp_free(&r);
    /* percent-encoded comma */
    assert_int_equal(GET(port, "/api/v1/history?channels=a%2Cb&from=1&to=2&points=1", &r), 200);
    assert_int_equal(snap()->q.n_channels, 2);
    assert_int_equal(snap()->q.points, 1);
    resp_free(&r);
    /* the backend's own verdict (an unknown channel) passes through */
    GET(port, "/api/v1/history?channels=a,nope&from=1&to=2", &r);
    assert_error(&r, 404, "not_found", "channels: 'nope' is not a channel");
    resp_free(&r);

    /* 32 names pass, 33 do not */
    char many[600] = "/api/v1/history?from=1&to=2&channels=c0";
    for (int i = 1; i < 32; i++)
        snprintf(many + strlen(many), sizeof many - strlen(many), ",c%d", i);
    assert_int_equal(GET(port, many, &r), 200);
    assert_int_equal(snap()->q.n_channels, 32);
    resp_free(&r);
    strcat(many, ",c32");

    int calls = snap()->history_calls;
    static const struct {
        const char *query, *what;
    } bad[] = {
        {"from=1&to=2", "channels: required"},
        {"channels=&from=1&to=2", "channels: empty channel name"},
        {"channels=a,,b&from=1&to=2", "channels: empty channel name"},
        {"channels=a,b,a&from=1&to=2", "channels: 'a' given more than once"},
        {"channels=a%20b&from=1&to=2", "channels: 'a b' is not a channel name"},
        {"channels=a&to=2", "from: required"},
        {"channels=a&from=1", "to: required"},
        {"channels=a&from=2&to=1", "to: must be greater than from"},
        {"channels=a&from=2&to=2", "to: must be greater than from"},
        {"channels=a&from=yesterday&to=2", "from: 'yesterday' is not a time (want Unix seconds"},
        {"channels=a&from=nan&to=2", "from: 'nan' is not a time"},
        {"channels=a&from=0x10&to=20", "from: '0x10' is not a time"},
        {"channels=a&from=1&to=1e999", "to: '1e999' is not a time"},
        {"channels=a&from=1&to=", "to: empty (want Unix seconds, an RFC 3339 time or now-1h)"},
        {"channels=a&from=2026-13-01T00:00:00Z&to=now", "from: month 13 is not in 01..12"},
        {"channels=a&from=now-1h&to=now%201h", "to: a blank after 'now'"},
        {"channels=a&from=now-1w&to=now", "from: the unit after 1 must be one of s, m, h, d, got 'w'"},
        {"channels=a&from=1&to=2&points=0", "points: must be an integer in [1, 10000]"},
        {"channels=a&from=1&to=2&points=10001", "points: must be an integer in [1, 10000]"},
        {"channels=a&from=1&to=2&points=5.5", "points: must be an integer in [1, 10000]"},
        {"channels=a&from=1&to=2&points=-3", "points: must be an integer in [1, 10000]"},
        {"channels=a&from=1&to=2&format=xml", "format: must be json or csv"},
        {"channels=a&from=1&to=2&colour=red", "colour: unknown parameter"},
        {"channels=a&from=1&to=2&from=3", "from: given more than once"},
        /* times outside 1970..2200, however large */
        {"channels=a&from=-1.7e308&to=1.7e308",
         "from: must be in [0, 7258118400] (Unix seconds, 1970 to 2200), got -1.7e+308"},
        {"channels=a&from=1e300&to=2e300",
         "from: must be in [0, 7258118400] (Unix seconds, 1970 to 2200), got 1e+300"},
        {"channels=a&from=1&to=1e100",
         "to: must be in [0, 7258118400] (Unix seconds, 1970 to 2200), got 1e+100"},
        {"channels=a&from=-1&to=2", "from: must be in [0, 7258118400]"},
        {"channels=a&from=1&to=7258118400.5", "to: must be in [0, 7258118400]"},
        /* a bucket narrower than 1 ms */
        {"channels=a&from=1&to=1.5&points=1000",
         "points: at most 500 over 0.5 s (a bucket is at least 1 ms wide), got 1000"},
        {"channels=a&from=1&to=1.0005",
         "points: at most 1 over 0.0005 s (a bucket is at least 1 ms wide), got 1000"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        char path[256];
        snprintf(path, sizeof path, "/api/v1/history?%s", bad[i].query);
        GET(port, path, &r);
        assert_error(&r, 400, "bad_request", bad[i].what);
        resp_free(&r);
    }
    GET(port, many, &r);
    assert_error(&r, 400, "bad_request", "channels: at most 32 names");
    resp_free(&r);
    assert_int_equal(snap()->history_calls, calls); /* none reached the backend */
    /* the edges themselves pass: 1 ms buckets, 1970 and 2200 */
    static const char *const edges[] = {
        "/api/v1/history?channels=a&from=1&to=1.5&points=500",
        "/api/v1/history?channels=a&from=1&to=11&points=10000",
        "/api/v1/history?channels=a&from=0&to=7258118400",
        "/api/v1/history?channels=a&from=1&to=1.0005&points=1", /* one bucket may be narrower */
    };
    for (size_t i = 0; i < sizeof edges / sizeof edges[0]; i++) {
        if (GET(port, edges[i], &r) != 200)
            print_error("%s: %d %s\n", edges[i], r.status, r.body);
        assert_int_equal(r.status, 200);
        resp_free(&r);
    }
    assert_int_equal(snap()->history_calls, calls + 4);
    api_stop(a);
}

static void test_auth_matrix(void **state)
{
    (void)state;
    api_t *a = start_default();
    int port = api_port(a);
    resp_t r;
    const char *body = "{\"damping_mode\": \"off\"}";
    static const struct {
        const char *headers, *www, *what;
    } refused[] = {
        {NULL, "Bearer realm=\"torsiond\"", "missing 'Authorization: Bearer <token>'"},
        {"Authorization: Basic YWxpY2U6c2VjcmV0\r\n",
         "Bearer realm=\"torsiond\", error=\"invalid_request\"", "expected 'Authorization: Bearer"},
        {"Authorization: Bearer\r\n", "Bearer realm=\"torsiond\", error=\"invalid_request\"",
         "expected"},
        {"Authorization: Bearer not-a-known-token-at-all\r\n",
         "Bearer realm=\"torsiond\", error=\"invalid_token\"", "unknown token"},
        {"Authorization: Bearer " RW_TOKEN "x\r\n",
         "Bearer realm=\"torsiond\", error=\"invalid_token\"", "unknown token"},
    };
    for (size_t i = 0; i < sizeof refused / sizeof refused[0]; i++) {
        http(port, "PUT", "/api/v1/setpoints", refused[i].headers, body, &r);
        assert_error(&r, 401, "unauthorized", refused[i].what);
        assert_string_equal(header(&r, "WWW-Authenticate"), refused[i].www);
        resp_free(&r);
        http(port, "POST", "/api/v1/scenario", refused[i].headers, "{\"action\":\"startup\"}", &r);
        assert_error(&r, 401, "unauthorized", NULL);
        resp_free(&r);
    }
    http(port, "PUT", "/api/v1/setpoints", AUTH_RO, body, &r);
    assert_error(&r, 403, "forbidden", "token 'viewer' is read-only");
    resp_free(&r);
    http(port, "POST", "/api/v1/scenario", AUTH_RO, "{\"action\":\"startup\"}", &r);
    assert_error(&r, 403, "forbidden", NULL);
    resp_free(&r);
    assert_int_equal(snap()->put_calls + snap()->scenario_calls, 0);

    /* rw: reaches the backend, which sees the token's name and the client */
    assert_int_equal(http(port, "PUT", "/api/v1/setpoints", AUTH_RW, body, &r), 200);
    assert_int_equal(snap()->put_calls, 1);
    assert_string_equal(snap()->body, body);
    assert_string_equal(snap()->who.token_id, "alice");
    assert_string_equal(snap()->who.address, "127.0.0.1");
    resp_free(&r);
    assert_int_equal(http(port, "POST", "/api/v1/scenario",
                          "authorization: bearer " RW_TOKEN "\r\n", "{\"action\":\"startup\"}", &r),
                     202);
    assert_string_equal(r.body, "{\"ok\":true}");
    assert_string_equal(snap()->who.token_id, "alice");
    resp_free(&r);

    /* reads are open, with or without a good token; a bad one is refused */
    assert_int_equal(GET(port, "/api/v1/status", &r), 200);
    resp_free(&r);
    assert_int_equal(http(port, "GET", "/api/v1/status", AUTH_RO, NULL, &r), 200);
    resp_free(&r);
    http(port, "GET", "/api/v1/status", "Authorization: Bearer wrong-token-0123456789\r\n", NULL,
         &r);
    assert_error(&r, 401, "unauthorized", "unknown token");
    resp_free(&r);
    api_stop(a);
}

/* A request with a body of type ctype (NULL: no Content-Type), len bytes. */
static int post(int port, const char *path, const char *headers, const char *ctype,
                const char *body, size_t len, resp_t *out)
{
    buf_t req = BUF_INIT;
    buf_printf(&req, "POST %s HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n", path);
    if (headers)
        buf_puts(&req, headers);
    if (ctype)
        buf_printf(&req, "Content-Type: %s\r\n", ctype);
    buf_printf(&req, "Content-Length: %zu\r\n\r\n", len);
    buf_append(&req, body, len);
    assert_int_equal(buf_error(&req), 0);
    http_raw(port, buf_str(&req), req.len, out);
    buf_reset(&req);
    return out->status;
}

/* POST /api/v1/ingest: the ingest role, its own body limit, the request's
 * parts handed over as they came, every verdict's status; GET /api/v1/command. */
static void test_ingest_route(void **state)
{
    (void)state;
    api_config_t c;
    base_cfg(&c); /* max_body 4096 */
    c.max_ingest_body = 100000;
    api_t *a = start(&c);
    int port = api_port(a);
    resp_t r;
    const char *lp = "torsion housing_torque_Nm=1 1\n";
    /* who may */
    post(port, "/api/v1/ingest", NULL, "text/plain", lp, strlen(lp), &r);
    assert_error(&r, 401, "unauthorized", "missing 'Authorization: Bearer <token>'");
    resp_free(&r);
    post(port, "/api/v1/ingest", AUTH_RO, "text/plain", lp, strlen(lp), &r);
    assert_error(&r, 403, "forbidden", "token 'viewer' is read-only");
    resp_free(&r);
    assert_int_equal(snap()->ingest_calls, 0);
    assert_int_equal(post(port, "/api/v1/ingest", AUTH_INGEST, "text/plain", lp, strlen(lp), &r),
                     200);
    assert_string_equal(r.body, "{\"accepted\":2}");
    assert_string_equal(header(&r, "Content-Type"), "application/json");
    assert_string_equal(snap()->who.token_id, "daq");
    assert_int_equal(snap()->ingest_len, strlen(lp));
    assert_string_equal(snap()->ingest_ctype, "text/plain");
    assert_string_equal(snap()->ingest_precision, "(none)");
    resp_free(&r);
    assert_int_equal(post(port, "/api/v1/ingest?precision=ms", AUTH_RW, NULL, lp, strlen(lp), &r),
                     200);
    assert_string_equal(snap()->who.token_id, "alice");
    assert_string_equal(snap()->ingest_ctype, "(none)");
    assert_string_equal(snap()->ingest_precision, "ms");
    resp_free(&r);
    /* the ingest role writes nothing else, and reads as ro does */
    http(port, "PUT", "/api/v1/setpoints", AUTH_INGEST, "{\"damping_mode\": \"off\"}", &r);
    assert_error(&r, 403, "forbidden",
                 "token 'daq' may only send measurements (POST /api/v1/ingest)");
    resp_free(&r);
    http(port, "POST", "/api/v1/scenario", AUTH_INGEST, "{\"action\":\"startup\"}", &r);
    assert_error(&r, 403, "forbidden", "may only send measurements");
    resp_free(&r);
    assert_int_equal(snap()->put_calls + snap()->scenario_calls, 0);
    assert_int_equal(http(port, "GET", "/api/v1/status", AUTH_INGEST, NULL, &r), 200);
    resp_free(&r);
    /* an unknown parameter */
    post(port, "/api/v1/ingest?db=rig", AUTH_INGEST, "text/plain", lp, strlen(lp), &r);
    assert_error(&r, 400, "bad_request", "db");
    resp_free(&r);
    /* its own body limit: far above max_body, and exact */
    size_t big = 100000;
    char *body = malloc(big + 2);
    memset(body, 'x', big + 1);
    body[big + 1] = '\0';
    int calls = snap()->ingest_calls;
    assert_int_equal(post(port, "/api/v1/ingest", AUTH_INGEST, "text/csv", body, big, &r), 200);
    assert_int_equal(snap()->ingest_len, big);
    resp_free(&r);
    post(port, "/api/v1/ingest", AUTH_INGEST, "text/csv", body, big + 1, &r);
    assert_error(&r, 413, "payload_too_large", "body larger than 100000 bytes");
    resp_free(&r);
    post(port, "/api/v1/setpoints", AUTH_RW, "application/json", body, 5000, &r);
    assert_true(r.status == 405); /* setpoints takes PUT: its own route answers first */
    resp_free(&r);
    http_raw(port, "PUT /api/v1/setpoints HTTP/1.1\r\nHost: x\r\n" AUTH_RW
                   "Content-Length: 5000\r\n\r\n",
             strlen("PUT /api/v1/setpoints HTTP/1.1\r\nHost: x\r\n" AUTH_RW
                    "Content-Length: 5000\r\n\r\n"),
             &r);
    assert_error(&r, 413, "payload_too_large", "body larger than 4096 bytes");
    resp_free(&r);
    assert_int_equal(snap()->ingest_calls, calls + 1);
    free(body);
    /* a NUL byte reaches the parser (which names its line) */
    assert_int_equal(post(port, "/api/v1/ingest", AUTH_INGEST, "text/plain", "a\0b", 3, &r), 200);
    assert_true(snap()->ingest_has_nul);
    assert_int_equal(snap()->ingest_len, 3);
    resp_free(&r);
    /* the verdicts */
    static const struct {
        const char *word;
        int status;
        const char *code, *what;
    } v[] = {
        {"busy", 503, "busy", "cannot keep up"},
        {"conflict", 409, "conflict", "line 2: housing_torque_Nm"},
        {"media", 415, "unsupported_media_type", "Content-Type text/xml"},
        {"toomany", 413, "payload_too_large", "more than 5 samples"},
        {"notsup", 501, "not_implemented", "storage of rig samples is not in this build"},
        {"full", 507, "insufficient_storage", "disk full"},
        {"syntax", 400, "bad_request", "line 1: field x"},
    };
    for (size_t i = 0; i < sizeof v / sizeof v[0]; i++) {
        post(port, "/api/v1/ingest", AUTH_INGEST, "text/plain", v[i].word, strlen(v[i].word), &r);
        assert_error(&r, v[i].status, v[i].code, v[i].what);
        const char *ra = header(&r, "Retry-After");
        if (v[i].status == 503)
            assert_string_equal(ra, "1");
        else
            assert_null(ra);
        resp_free(&r);
    }
    /* the methods */
    http(port, "GET", "/api/v1/ingest", NULL, NULL, &r);
    assert_error(&r, 405, "method_not_allowed", NULL);
    assert_string_equal(header(&r, "Allow"), "POST, OPTIONS");
    resp_free(&r);
    assert_int_equal(GET(port, "/api/v1/command", &r), 200);
    assert_string_equal(r.body, "{\"seq\":7,\"damping_Nspm\":1125}");
    resp_free(&r);
    post(port, "/api/v1/command", AUTH_RW, "text/plain", "x", 1, &r);
    assert_error(&r, 405, "method_not_allowed", NULL);
    resp_free(&r);
    api_stop(a);

    /* a daemon without the callbacks */
    api_backend_t be = {.status_json = fake_status};
    char why[256];
    a = api_start(&c, &be, why, sizeof why);
    assert_non_null(a);
    port = api_port(a);
    post(port, "/api/v1/ingest", AUTH_INGEST, "text/plain", lp, strlen(lp), &r);
    assert_error(&r, 501, "not_implemented", "ingest: not provided");
    resp_free(&r);
    GET(port, "/api/v1/command", &r);
    assert_error(&r, 501, "not_implemented", "command_json: not provided");
    resp_free(&r);
    api_stop(a);
}

static void test_protect_reads_and_no_tokens(void **state)
{
    (void)state;
    api_config_t c;
    base_cfg(&c);
    c.protect_reads = true;
    api_t *a = start(&c);
    int port = api_port(a);
    resp_t r;
    GET(port, "/api/v1/status", &r);
    assert_error(&r, 401, "unauthorized", NULL);
    resp_free(&r);
    GET(port, "/metrics", &r);
    assert_error(&r, 401, "unauthorized", NULL);
    resp_free(&r);
    assert_int_equal(http(port, "GET", "/api/v1/status", AUTH_RO, NULL, &r), 200);
    resp_free(&r);
    assert_int_equal(http(port, "GET", "/metrics", AUTH_RW, NULL, &r), 200);
    resp_free(&r);
    /* probes and the dashboard's files stay open */
    assert_int_equal(GET(port, "/livez", &r), 200);
    resp_free(&r);
    assert_int_equal(GET(port, "/readyz", &r), 200);
    resp_free(&r);
    assert_int_equal(GET(port, "/", &r), 200);
    resp_free(&r);
    api_stop(a);

    /* no token file: every write is refused */
    base_cfg(&c);
    c.token_file = NULL;
    a = start(&c);
    port = api_port(a);
    http(port, "PUT", "/api/v1/setpoints", AUTH_RW, "{}", &r);
    assert_error(&r, 401, "unauthorized", "no tokens are configured");
    resp_free(&r);
    assert_int_equal(snap()->put_calls, 0);
    api_stop(a);
}

/* Probes and the dashboard's files answer whatever Authorization header
 * comes with them: wrong, malformed, another scheme, with protect_reads or
 * without. Guarded routes still refuse a wrong token. */
static void test_open_routes_ignore_credentials(void **state)
{
    (void)state;
    static const char *const creds[] = {
        "Authorization: Bearer wrong-token-0123456789\r\n",
        "Authorization: Bearer\r\n",
        "Authorization: Basic YWxpY2U6c2VjcmV0\r\n",
        "Authorization: \r\n",
        "Authorization: Bearer two tokens\r\n",
        "Authorization: Bearer " RO_TOKEN "\r\n",
    };
    static const char *const open_paths[] = {"/livez", "/readyz", "/", "/app.js"};
    for (int protect = 0; protect < 2; protect++) {
        api_config_t c;
        base_cfg(&c);
        c.protect_reads = protect;
        api_t *a = start(&c);
        int port = api_port(a);
        resp_t r;
        for (size_t i = 0; i < sizeof creds / sizeof creds[0]; i++) {
            for (size_t k = 0; k < sizeof open_paths / sizeof open_paths[0]; k++) {
                if (http(port, "GET", open_paths[k], creds[i], NULL, &r) != 200)
                    print_error("protect_reads %d, %s with '%s': %d %s\n", protect, open_paths[k],
                                creds[i], r.status, r.body);
                assert_int_equal(r.status, 200);
                resp_free(&r);
            }
            assert_int_equal(http(port, "HEAD", "/livez", creds[i], NULL, &r), 200);
            resp_free(&r);
        }
        /* a guarded read with a wrong token: refused, with or without protect_reads */
        http(port, "GET", "/api/v1/status", creds[0], NULL, &r);
        assert_error(&r, 401, "unauthorized", "unknown token");
        resp_free(&r);
        /* a write with a wrong token: refused */
        http(port, "PUT", "/api/v1/setpoints", creds[0], "{}", &r);
        assert_error(&r, 401, "unauthorized", "unknown token");
        resp_free(&r);
        assert_int_equal(snap()->put_calls, 0);
        api_stop(a);
    }
}

/* An error body is valid JSON in valid UTF-8 whatever bytes of the
 * client's it quotes: keys and paths with invalid UTF-8 come back with
 * U+FFFD in their place. */
static void test_error_bodies_are_valid_utf8(void **state)
{
    (void)state;
    api_t *a = start_default();
    int port = api_port(a);
    resp_t r;
    static const struct {
        const char *raw; /* request line target, as sent */
        int status;
        const char *what;
    } cases[] = {
        {"/api/v1/events?%FF%FE=1", 400, "\xEF\xBF\xBD\xEF\xBF\xBD: unknown parameter"},
        {"/api/v1/events?%C3%28=1", 400, "\xEF\xBF\xBD(: unknown parameter"},
        {"/api/v1/history?channels=a&from=1&to=2&k%ED%A0%80=1", 400, "k\xEF\xBF\xBD"},
        {"/api/v1/%FF%FEnope", 404, "/api/v1/\xEF\xBF\xBD\xEF\xBF\xBDnope: no such route"},
        {"/api/\xC3\x28x", 404, "/api/\xEF\xBF\xBD(x: no such route"}, /* raw bytes */
        {"/api/v1/%22%5C%0A%01", 404, "/api/v1/\\\"\\\\\\n\\u0001: no such route"},
        {"/%FF.html", 404, "/\xEF\xBF\xBD.html: not found"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        char req[512];
        snprintf(req, sizeof req, "GET %s HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n",
                 cases[i].raw);
        http_raw(port, req, strlen(req), &r);
        assert_int_equal(r.status, cases[i].status);
        assert_true(buf_utf8_valid(r.body, r.body_len));
        char why[256] = "";
        cJSON *doc = json_parse_strict(r.body, r.body_len, why, sizeof why);
        if (!doc)
            print_error("%s: body is not strict JSON (%s): %s\n", cases[i].raw, why, r.body);
        assert_non_null(doc);
        cJSON_Delete(doc);
        if (!strstr(r.body, cases[i].what))
            print_error("%s: body '%s' lacks '%s'\n", cases[i].raw, r.body, cases[i].what);
        assert_non_null(strstr(r.body, cases[i].what));
        resp_free(&r);
    }
    api_stop(a);
}

static void test_setpoints_put(void **state)
{
    (void)state;
    api_t *a = start_default();
    int port = api_port(a);
    resp_t r;
    /* If-Match passes through; the answer is the new state and its ETag */
    assert_int_equal(http(port, "PUT", "/api/v1/setpoints", AUTH_RW "If-Match: \"v1\"\r\n",
                          "{\"damping_mode\": \"semi-active\"}", &r),
                     200);
    assert_string_equal(snap()->if_match, "\"v1\"");
    assert_false(snap()->if_match_null);
    assert_string_equal(header(&r, "ETag"), "\"v2\"");
    assert_string_equal(r.body, "{\"damping_mode\":\"constant\",\"version\":2}");
    assert_string_equal(header(&r, "Cache-Control"), "no-store");
    resp_free(&r);
    /* the stale ETag: 412 from the backend */
    http(port, "PUT", "/api/v1/setpoints", AUTH_RW "If-Match: \"v1\"\r\n", "{}", &r);
    assert_error(&r, 412, "precondition_failed", "setpoints: ETag is stale");
    resp_free(&r);
    /* no If-Match: the backend gets NULL */
    assert_int_equal(http(port, "PUT", "/api/v1/setpoints", AUTH_RW, "{}", &r), 200);
    assert_true(snap()->if_match_null);
    resp_free(&r);
    /* the backend's 400 names the field */
    http(port, "PUT", "/api/v1/setpoints", AUTH_RW, "{\"epsilon\": 99}", &r);
    assert_error(&r, 400, "bad_request", "setpoints.epsilon: must be in [0.001, 100], got 200");
    resp_free(&r);
    /* an empty body reaches the backend as "" */
    assert_int_equal(
        http(port, "PUT", "/api/v1/setpoints", AUTH_RW "Content-Length: 0\r\n", NULL, &r), 200);
    assert_string_equal(snap()->body, "");
    resp_free(&r);

    /* scenario: 202 queued, 200 done, errors */
    pthread_mutex_lock(&F.mu);
    F.scenario_rc = 1;
    pthread_mutex_unlock(&F.mu);
    assert_int_equal(
        http(port, "POST", "/api/v1/scenario", AUTH_RW, "{\"load\": {\"k\": 0.425}}", &r), 200);
    assert_string_equal(r.body, "{\"ok\":true}");
    assert_string_equal(snap()->body, "{\"load\": {\"k\": 0.425}}");
    resp_free(&r);
    http(port, "POST", "/api/v1/scenario", AUTH_RW, "{\"action\": \"bogus\"}", &r);
    assert_error(&r, 400, "bad_request", "scenario.action: must be startup");
    resp_free(&r);
    http(port, "POST", "/api/v1/scenario", AUTH_RW, "{\"action\": \"silent\"}", &r);
    assert_error(&r, 400, "bad_request", "scenario: malformed input");
    resp_free(&r);
    api_stop(a);
}

static void test_body_limit(void **state)
{
    (void)state;
    api_config_t c;
    base_cfg(&c);
    c.max_body = 1024;
    api_t *a = start(&c);
    int port = api_port(a);
    resp_t r;
    /* exactly max_body passes */
    char *big = malloc(5001);
    memset(big, ' ', 5000);
    big[0] = '{';
    big[1022] = '}';
    big[1023] = '\0';
    assert_int_equal(http(port, "PUT", "/api/v1/setpoints", AUTH_RW, big, &r), 200);
    assert_int_equal(strlen(snap()->body), 1023);
    resp_free(&r);
    big[1023] = ' ';
    big[1024] = '\0';
    assert_int_equal(http(port, "PUT", "/api/v1/setpoints", AUTH_RW, big, &r), 200);
    resp_free(&r);
    int calls = snap()->put_calls;

    /* announced too large: 413 before a byte of the body is sent */
    const char *hdr_only = "PUT /api/v1/setpoints HTTP/1.1\r\nHost: x\r\n" AUTH_RW
                           "Content-Type: application/json\r\nContent-Length: 100000\r\n\r\n";
    http_raw(port, hdr_only, strlen(hdr_only), &r);
    assert_error(&r, 413, "payload_too_large", "body larger than 1024 bytes");
    resp_free(&r);
    /* with Expect: 100-continue the client gets 413 instead of 100 */
    const char *expect = "POST /api/v1/scenario HTTP/1.1\r\nHost: x\r\n" AUTH_RW
                         "Expect: 100-continue\r\nContent-Length: 5000\r\n\r\n";
    http_raw(port, expect, strlen(expect), &r);
    assert_error(&r, 413, "payload_too_large", NULL);
    resp_free(&r);
    /* one byte over */
    big[1025] = '\0';
    big[1024] = ' ';
    http(port, "PUT", "/api/v1/setpoints", AUTH_RW, big, &r);
    assert_error(&r, 413, "payload_too_large", NULL);
    resp_free(&r);
    /* chunked, no length announced: counted as it comes */
    buf_t req = BUF_INIT;
    buf_puts(&req, "PUT /api/v1/setpoints HTTP/1.1\r\nHost: x\r\nConnection: close\r\n" AUTH_RW
                   "Transfer-Encoding: chunked\r\n\r\n");
    for (int i = 0; i < 5; i++)
        buf_printf(&req, "200\r\n%.*s\r\n", 512, big + 1);
    buf_puts(&req, "0\r\n\r\n");
    http_raw(port, buf_str(&req), req.len, &r);
    buf_reset(&req);
    assert_error(&r, 413, "payload_too_large", NULL);
    resp_free(&r);
    assert_int_equal(snap()->put_calls, calls);
    /* no token and too large: 401 first */
    http(port, "PUT", "/api/v1/setpoints", NULL, big, &r);
    assert_error(&r, 401, "unauthorized", NULL);
    resp_free(&r);
    free(big);
    api_stop(a);
}

static void test_backend_failures(void **state)
{
    (void)state;
    api_t *a = start_default();
    int port = api_port(a);
    resp_t r;
    pthread_mutex_lock(&F.mu);
    F.fail_status = true;
    pthread_mutex_unlock(&F.mu);
    GET(port, "/api/v1/status", &r);
    assert_error(&r, 500, "internal", "status: internal error in the daemon");
    resp_free(&r);
    api_stop(a);

    /* a daemon that provides only status */
    api_backend_t be = {.status_json = fake_status};
    api_config_t c;
    base_cfg(&c);
    char why[256];
    a = api_start(&c, &be, why, sizeof why);
    assert_non_null(a);
    port = api_port(a);
    pthread_mutex_lock(&F.mu);
    F.fail_status = false;
    pthread_mutex_unlock(&F.mu);
    assert_int_equal(GET(port, "/api/v1/status", &r), 200);
    resp_free(&r);
    GET(port, "/api/v1/model/eigen", &r);
    assert_error(&r, 501, "not_implemented", "eigen_json: not provided");
    resp_free(&r);
    GET(port, "/api/v1/history?channels=a&from=1&to=2", &r);
    assert_error(&r, 501, "not_implemented", NULL);
    resp_free(&r);
    assert_int_equal(GET(port, "/readyz", &r), 200); /* no ready(): ready */
    resp_free(&r);
    assert_int_equal(GET(port, "/metrics", &r), 200); /* only the HTTP counters */
    assert_non_null(strstr(r.body, "torsiond_http_requests_total{code=\"200\"}"));
    resp_free(&r);
    api_stop(a);
}

static void test_static_files(void **state)
{
    (void)state;
    api_t *a = start_default();
    int port = api_port(a);
    resp_t r;
    static const struct {
        const char *path, *type, *body;
    } ok[] = {
        {"/", "text/html; charset=utf-8", "<!doctype html><title>torsiond</title>"},
        {"/index.html", "text/html; charset=utf-8", "<!doctype html><title>torsiond</title>"},
        {"/app.js", "text/javascript; charset=utf-8", "console.log('hi');"},
        {"/style.css", "text/css; charset=utf-8", "body{}"},
        {"/icon.svg", "image/svg+xml", "<svg xmlns='http://www.w3.org/2000/svg'/>"},
        {"/logo.png", "image/png", "\x89PNG\r\n"},
        {"/data.json", "application/json", "{\"a\":1}"},
        {"/sub/", "text/html; charset=utf-8", "<p>sub index</p>"},
        {"/sub/page.html", "text/html; charset=utf-8", "<p>sub page</p>"},
        {"/sub//page.html", "text/html; charset=utf-8", "<p>sub page</p>"},
    };
    for (size_t i = 0; i < sizeof ok / sizeof ok[0]; i++) {
        assert_int_equal(GET(port, ok[i].path, &r), 200);
        assert_string_equal(header(&r, "Content-Type"), ok[i].type);
        assert_string_equal(header(&r, "X-Content-Type-Options"), "nosniff");
        assert_string_equal(r.body, ok[i].body);
        resp_free(&r);
    }
    assert_int_equal(http(port, "HEAD", "/app.js", NULL, NULL, &r), 200);
    assert_int_equal(r.body_len, 0);
    resp_free(&r);
    /* a folder without its slash is redirected */
    assert_int_equal(GET(port, "/sub", &r), 301);
    assert_string_equal(header(&r, "Location"), "/sub/");
    resp_free(&r);
    static const char *const missing[] = {
        "/missing.html", "/.hidden", "/tool.exe", "/link.html", "/sub/missing/", "/index.html/x",
    };
    for (size_t i = 0; i < sizeof missing / sizeof missing[0]; i++) {
        GET(port, missing[i], &r);
        assert_error(&r, 404, "not_found", NULL);
        resp_free(&r);
    }
    static const char *const escape[] = {
        "/../secret.html",
        "/sub/../../secret.html",
        "/%2e%2e/secret.html",
        "/sub/%2E%2E/index.html",
        "/..",
    };
    for (size_t i = 0; i < sizeof escape / sizeof escape[0]; i++) {
        GET(port, escape[i], &r);
        assert_error(&r, 400, "bad_request", "path: '..' is not allowed");
        assert_null(strstr(r.body, "outside"));
        resp_free(&r);
    }
    api_stop(a);

    /* no static_dir: nothing under / */
    api_config_t c;
    base_cfg(&c);
    c.static_dir = NULL;
    a = start(&c);
    GET(api_port(a), "/", &r);
    assert_error(&r, 404, "not_found", NULL);
    resp_free(&r);
    api_stop(a);
}

/* every sample line of a Prometheus text exposition: name{labels} value,
 * with a TYPE line for each metric family seen before its samples */
static void assert_prometheus(const char *text)
{
    char types[64][96];
    int nt = 0;
    const char *p = text;
    while (*p) {
        const char *e = strchr(p, '\n');
        assert_non_null(e); /* every line ends with a newline */
        char line[512];
        snprintf(line, sizeof line, "%.*s", (int)(e - p), p);
        p = e + 1;
        if (strncmp(line, "# TYPE ", 7) == 0) {
            char name[96], kind[32];
            assert_int_equal(sscanf(line + 7, "%95s %31s", name, kind), 2);
            assert_true(strcmp(kind, "counter") == 0 || strcmp(kind, "gauge") == 0 ||
                        strcmp(kind, "histogram") == 0 || strcmp(kind, "summary") == 0 ||
                        strcmp(kind, "untyped") == 0);
            for (int i = 0; i < nt; i++)
                assert_string_not_equal(types[i], name);
            assert_true(nt < 64);
            snprintf(types[nt++], sizeof types[0], "%s", name);
            continue;
        }
        if (line[0] == '#') {
            assert_true(strncmp(line, "# HELP ", 7) == 0);
            continue;
        }
        assert_true(line[0] != '\0');
        size_t n = strcspn(line, "{ ");
        char name[96];
        snprintf(name, sizeof name, "%.*s", (int)n, line);
        bool typed = false;
        for (int i = 0; i < nt; i++) {
            size_t tl = strlen(types[i]);
            if (strncmp(name, types[i], tl) == 0 &&
                (name[tl] == '\0' || strcmp(name + tl, "_bucket") == 0 ||
                 strcmp(name + tl, "_sum") == 0 || strcmp(name + tl, "_count") == 0))
                typed = true;
        }
        if (!typed)
            print_error("untyped sample: %s\n", line);
        assert_true(typed);
        const char *v = strrchr(line, ' ');
        assert_non_null(v);
        char *end;
        strtod(v + 1, &end);
        assert_true(*end == '\0' || strcmp(v + 1, "+Inf") == 0);
    }
}

static void test_metrics_and_stats(void **state)
{
    (void)state;
    api_t *a = start_default();
    int port = api_port(a);
    resp_t r;
    for (int i = 0; i < 3; i++) {
        GET(port, "/api/v1/status", &r);
        resp_free(&r);
    }
    GET(port, "/api/v1/nope", &r);
    resp_free(&r);
    http(port, "PUT", "/api/v1/setpoints", NULL, "{}", &r);
    resp_free(&r);
    pthread_mutex_lock(&F.mu);
    F.fail_status = true;
    pthread_mutex_unlock(&F.mu);
    GET(port, "/api/v1/status", &r);
    resp_free(&r);

    api_stats_t st;
    api_stats(a, &st);
    assert_int_equal(st.requests, 6);
    assert_int_equal(st.by_class[2], 3);
    assert_int_equal(st.by_class[4], 2);
    assert_int_equal(st.by_class[5], 1);
    assert_int_equal(st.streams_open, 0);

    assert_int_equal(GET(port, "/metrics", &r), 200);
    assert_string_equal(header(&r, "Content-Type"), "text/plain; version=0.0.4; charset=utf-8");
    assert_string_equal(header(&r, "Cache-Control"), "no-store");
    const char *want[] = {
        "# TYPE torsiond_engine_overruns_total counter\ntorsiond_engine_overruns_total 3\n",
        "# HELP torsiond_http_requests_total ",
        "# TYPE torsiond_http_requests_total counter\n",
        "torsiond_http_requests_total{code=\"200\"} 3\n",
        "torsiond_http_requests_total{code=\"401\"} 1\n",
        "torsiond_http_requests_total{code=\"404\"} 1\n",
        "torsiond_http_requests_total{code=\"500\"} 1\n",
        "# TYPE torsiond_http_streams_open gauge\ntorsiond_http_streams_open 0\n",
        "torsiond_http_request_duration_seconds_bucket{le=\"+Inf\"} 6\n",
        "torsiond_http_request_duration_seconds_count 6\n",
    };
    for (size_t i = 0; i < sizeof want / sizeof want[0]; i++) {
        if (!strstr(r.body, want[i]))
            print_error("missing '%s' in:\n%s\n", want[i], r.body);
        assert_non_null(strstr(r.body, want[i]));
    }
    assert_prometheus(r.body);
    resp_free(&r);
    api_stats(a, &st);
    assert_int_equal(st.requests, 7);
    api_stats(NULL, &st);
    assert_int_equal(st.requests, 0);
    api_stop(a);
}

static void test_connection_limits(void **state)
{
    (void)state;
    api_config_t c;
    base_cfg(&c);
    c.max_per_ip = 2;
    c.timeout_s = 1;
    api_t *a = start(&c);
    int port = api_port(a);
    /* two idle connections use up this address's share */
    int idle[2] = {tcp_connect(port), tcp_connect(port)};
    struct timespec ts = {0, 100000000};
    nanosleep(&ts, NULL);
    /* a third is closed without an answer */
    int fd = tcp_connect(port);
    const char *req = "GET /livez HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
    send_all(fd, req, strlen(req));
    char *buf = NULL;
    size_t len = 0, cap = 0;
    bool eof = false;
    double end = now_s() + 2.0;
    while (!eof && now_s() < end)
        recv_some(fd, &buf, &len, &cap, end - now_s(), &eof);
    assert_true(eof);
    assert_int_equal(len, 0);
    close(fd);
    free(buf);
    /* the idle ones time out after timeout_s, which frees the share */
    for (int i = 0; i < 2; i++) {
        char *b = NULL;
        size_t l = 0, cp = 0;
        bool e = false;
        double t0 = now_s();
        while (!e && now_s() < t0 + 3.0)
            recv_some(idle[i], &b, &l, &cp, t0 + 3.0 - now_s(), &e);
        assert_true(e);
        close(idle[i]);
        free(b);
    }
    /* MHD releases the share when it cleans the connections up, a moment
     * after closing them */
    bool answered = false;
    for (double t0 = now_s(); !answered && now_s() < t0 + 5.0;) {
        fd = tcp_connect(port);
        send_all(fd, req, strlen(req));
        buf = NULL;
        len = cap = 0;
        eof = false;
        end = now_s() + 1.0;
        while (!eof && now_s() < end)
            recv_some(fd, &buf, &len, &cap, end - now_s(), &eof);
        close(fd);
        answered = len > 0 && strncmp(buf, "HTTP/1.1 200", 12) == 0;
        free(buf);
        if (!answered)
            nanosleep(&ts, NULL);
    }
    assert_true(answered);
    api_stop(a);
}

/* ---- server-sent events ---------------------------------------------------------- */

/* case-insensitive strstr (strcasestr is a GNU extension) */
static const char *icontains(const char *hay, const char *needle)
{
    size_t n = strlen(needle);
    for (; hay && *hay; hay++)
        if (strncasecmp(hay, needle, n) == 0)
            return hay;
    return NULL;
}

typedef struct {
    int fd;
    char *buf;
    size_t len, cap;
    bool eof;
} sse_t;

static void sse_open(sse_t *s, int port)
{
    memset(s, 0, sizeof *s);
    s->fd = tcp_connect(port);
    const char *req = "GET /api/v1/stream HTTP/1.1\r\nHost: x\r\nAccept: text/event-stream\r\n\r\n";
    send_all(s->fd, req, strlen(req));
}

static int count(const char *hay, const char *needle)
{
    int n = 0;
    for (const char *p = hay; p && (p = strstr(p, needle)); p += strlen(needle))
        n++;
    return n;
}

/* reads until the stream holds n status events or until the deadline */
static int sse_wait(sse_t *s, int n, double deadline)
{
    while (!s->eof && now_s() < deadline && (!s->buf || count(s->buf, "event: status\n") < n))
        recv_some(s->fd, &s->buf, &s->len, &s->cap, deadline - now_s(), &s->eof);
    return s->buf ? count(s->buf, "event: status\n") : 0;
}

/* ---- slow clients ------------------------------------------------------------------ */

/* One GET /livez on a fresh connection: true when it is answered 200 within 1 s
 * (false when the per-address limit closes it unanswered). */
static bool livez_once(int port)
{
    int fd = tcp_connect(port);
    const char *req = "GET /livez HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n";
    send_all(fd, req, strlen(req));
    char *buf = NULL;
    size_t len = 0, cap = 0;
    bool eof = false;
    double end = now_s() + 1.0;
    while (!eof && now_s() < end)
        recv_some(fd, &buf, &len, &cap, end - now_s(), &eof);
    close(fd);
    bool ok = len > 0 && strncmp(buf, "HTTP/1.1 200", 12) == 0;
    free(buf);
    return ok;
}

/* true once the peer has closed fd (EOF or reset); never blocks */
static bool peer_closed(int fd)
{
    char b[256];
    for (;;) {
        ssize_t k = recv(fd, b, sizeof b, MSG_DONTWAIT);
        if (k == 0 || (k < 0 && errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR))
            return true;
        if (k < 0)
            return false;
    }
}

static void sleep_s(double s)
{
    struct timespec ts = {(time_t)s, (long)((s - (double)(time_t)s) * 1e9)};
    nanosleep(&ts, NULL);
}

/* Slowloris: connections that send a byte a second hold every slot of the
 * address until the request deadline, however active they are (the idle
 * timeout is far away); then /livez from the same address is answered. */
static void test_request_deadline(void **state)
{
    (void)state;
    enum { N_SLOW = 4 };
    api_config_t c;
    base_cfg(&c);
    c.max_per_ip = N_SLOW;
    c.timeout_s = 10; /* the idle timeout is not what closes them */
    c.request_timeout_s = 2;
    api_t *a = start(&c);
    int port = api_port(a);
    /* three drip their headers, one its body (headers complete, 40 bytes announced) */
    int slow[N_SLOW];
    double closed_at[N_SLOW];
    for (int i = 0; i < N_SLOW; i++) {
        slow[i] = tcp_connect(port);
        closed_at[i] = -1;
    }
    double t0 = now_s();
    for (int i = 0; i < N_SLOW - 1; i++)
        send_all(slow[i], "G", 1);
    const char *put = "PUT /api/v1/setpoints HTTP/1.1\r\nHost: x\r\n" AUTH_RW
                      "Content-Type: application/json\r\nContent-Length: 40\r\n\r\n{";
    send_all(slow[N_SLOW - 1], put, strlen(put));
    const char *drip = "ET /livez HTTP/1.1\r\nHost: x\r\nX-Slow: aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa";
    size_t dripped = 0;
    double next_drip = t0 + 1.0, ok_at = -1;
    int refused = 0;
    while (now_s() < t0 + c.request_timeout_s + 3.0) {
        double t = now_s();
        if (t >= next_drip) {
            for (int i = 0; i < N_SLOW; i++)
                if (closed_at[i] < 0)
                    send(slow[i], i < N_SLOW - 1 ? drip + dripped : " ", 1, MSG_NOSIGNAL);
            dripped++;
            next_drip += 1.0;
        }
        for (int i = 0; i < N_SLOW; i++)
            if (closed_at[i] < 0 && peer_closed(slow[i]))
                closed_at[i] = now_s() - t0;
        bool all = true;
        for (int i = 0; i < N_SLOW; i++)
            all = all && closed_at[i] >= 0;
        if (ok_at < 0) {
            if (livez_once(port))
                ok_at = now_s() - t0;
            else
                refused++;
        }
        if (all && ok_at >= 0)
            break;
        sleep_s(0.1);
    }
    for (int i = 0; i < N_SLOW; i++) {
        if (closed_at[i] < c.request_timeout_s - 0.3 || closed_at[i] > c.request_timeout_s + 1.0)
            print_error("slow connection %d closed at %.2f s (deadline %d s)\n", i, closed_at[i],
                        c.request_timeout_s);
        assert_true(closed_at[i] >= c.request_timeout_s - 0.3);
        assert_true(closed_at[i] <= c.request_timeout_s + 1.0);
        close(slow[i]);
    }
    /* /livez was refused while the slow ones held the address's slots, then answered */
    if (ok_at < 0 || ok_at > c.request_timeout_s + 2.0 || refused == 0)
        print_error("/livez answered at %.2f s after %d refusals\n", ok_at, refused);
    print_message("deadline %d s: slow connections closed at %.2f-%.2f s; /livez refused %d "
                  "times, then answered at %.2f s\n",
                  c.request_timeout_s, closed_at[0], closed_at[N_SLOW - 1], refused, ok_at);
    assert_true(refused > 0);
    assert_true(ok_at > 0 && ok_at <= c.request_timeout_s + 2.0);
    assert_int_equal(snap()->put_calls, 0);
    api_stats_t st;
    api_stats(a, &st);
    assert_int_equal(st.deadline_closed, N_SLOW);
    resp_t r;
    assert_int_equal(GET(port, "/metrics", &r), 200);
    assert_non_null(strstr(r.body, "# TYPE torsiond_http_deadline_closed_total counter\n"
                                   "torsiond_http_deadline_closed_total 4\n"));
    resp_free(&r);
    api_stop(a);
}

/* What the deadline leaves alone: a handler slower than the deadline, a
 * stream, and a kept-alive connection idle between requests. */
static void test_request_deadline_spares(void **state)
{
    (void)state;
    api_config_t c;
    base_cfg(&c);
    c.timeout_s = 3;
    c.request_timeout_s = 1;
    api_t *a = start(&c);
    int port = api_port(a);
    resp_t r;
    pthread_mutex_lock(&F.mu);
    F.history_delay_ms = 1500;
    pthread_mutex_unlock(&F.mu);
    double t0 = now_s();
    assert_int_equal(GET(port, "/api/v1/history?channels=a&from=1&to=2", &r), 200);
    assert_true(now_s() - t0 >= 1.4);
    resp_free(&r);

    /* a stream outlives the deadline */
    int fd = tcp_connect(port);
    const char *sreq = "GET /api/v1/stream HTTP/1.1\r\nHost: x\r\n\r\n";
    send_all(fd, sreq, strlen(sreq));
    /* a kept-alive connection: a request, 1.5 s idle, a second request */
    int ka = tcp_connect(port);
    const char *kreq = "GET /livez HTTP/1.1\r\nHost: x\r\n\r\n";
    char *buf = NULL, *kbuf = NULL;
    size_t len = 0, cap = 0, klen = 0, kcap = 0;
    bool eof = false, keof = false;
    send_all(ka, kreq, strlen(kreq));
    double t1 = now_s();
    while (!keof && now_s() < t1 + 1.0 && !(kbuf && strstr(kbuf, "{\"status\":\"ok\"}")))
        recv_some(ka, &kbuf, &klen, &kcap, t1 + 1.0 - now_s(), &keof);
    assert_non_null(strstr(kbuf, "HTTP/1.1 200"));
    size_t got = 0;
    while (!eof && now_s() < t1 + 2.5)
        got += recv_some(fd, &buf, &len, &cap, t1 + 2.5 - now_s(), &eof);
    assert_false(eof);
    assert_true(count(buf, "event: status\n") >= 20); /* 2.5 s at 10 Hz, past the deadline */
    send_all(ka, kreq, strlen(kreq));
    double t2 = now_s();
    while (!keof && now_s() < t2 + 1.0 && count(kbuf, "{\"status\":\"ok\"}") < 2)
        recv_some(ka, &kbuf, &klen, &kcap, t2 + 1.0 - now_s(), &keof);
    assert_int_equal(count(kbuf, "{\"status\":\"ok\"}"), 2);
    api_stats_t st;
    api_stats(a, &st);
    assert_int_equal(st.deadline_closed, 0);
    assert_int_equal(st.streams_open, 1);
    close(ka);
    close(fd);
    free(buf);
    free(kbuf);
    api_stop(a);
}

/* Of this process's sockets accepted on port (the server's ends): how many
 * there are, the largest send queue (bytes not yet acknowledged, SIOCOUTQ)
 * and the largest SO_SNDBUF. */
static int server_sockets(int port, int *max_outq, int *max_sndbuf)
{
    DIR *d = opendir("/proc/self/fd");
    assert_non_null(d);
    int n = 0;
    *max_outq = *max_sndbuf = 0;
    for (struct dirent *e; (e = readdir(d));) {
        if (e->d_name[0] < '0' || e->d_name[0] > '9')
            continue;
        int fd = atoi(e->d_name);
        struct sockaddr_in sa, pa;
        socklen_t sl = sizeof sa, pl = sizeof pa;
        if (fd == dirfd(d) || getsockname(fd, (struct sockaddr *)&sa, &sl) != 0 ||
            sa.sin_family != AF_INET || ntohs(sa.sin_port) != port ||
            getpeername(fd, (struct sockaddr *)&pa, &pl) != 0)
            continue; /* not a socket, not ours, or the listener */
        int q = 0, sb = 0;
        socklen_t bl = sizeof sb;
        if (ioctl(fd, SIOCOUTQ, &q) == 0 && q > *max_outq)
            *max_outq = q;
        if (getsockopt(fd, SOL_SOCKET, SO_SNDBUF, &sb, &bl) == 0 && sb > *max_sndbuf)
            *max_sndbuf = sb;
        n++;
    }
    closedir(d);
    return n;
}

/* Streams whose clients never read: the server keeps at most a small
 * socket buffer of data for each and closes them timeout_s after their
 * data stopped draining; a stream read alongside is left alone. */
static void test_stalled_streams(void **state)
{
    (void)state;
    enum { N = 6 };
    api_config_t c;
    base_cfg(&c);
    c.timeout_s = 1;
    api_t *a = start(&c);
    int port = api_port(a);
    pthread_mutex_lock(&F.mu);
    F.status_pad = 16000; /* 160 kB/s per stream: the buffers fill within a second */
    pthread_mutex_unlock(&F.mu);
    int fd[N];
    const char *req = "GET /api/v1/stream HTTP/1.1\r\nHost: x\r\n\r\n";
    for (int i = 0; i < N; i++) {
        fd[i] = socket(AF_INET, SOCK_STREAM, 0);
        assert_true(fd[i] >= 0);
        int rb = 4096;
        setsockopt(fd[i], SOL_SOCKET, SO_RCVBUF, &rb, sizeof rb);
        struct sockaddr_in sa;
        memset(&sa, 0, sizeof sa);
        sa.sin_family = AF_INET;
        sa.sin_port = htons((uint16_t)port);
        sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
        assert_int_equal(connect(fd[i], (struct sockaddr *)&sa, sizeof sa), 0);
        send_all(fd[i], req, strlen(req));
    }
    sse_t good;
    sse_open(&good, port);
    double t0 = now_s();
    int max_q = 0, max_sb = 0;
    unsigned long max_open = 0;
    api_stats_t st;
    do {
        sse_wait(&good, 1 << 30, now_s() + 0.05); /* keeps reading the good one */
        int q, sb;
        server_sockets(port, &q, &sb);
        max_q = q > max_q ? q : max_q;
        max_sb = sb > max_sb ? sb : max_sb;
        api_stats(a, &st);
        max_open = st.streams_open > max_open ? st.streams_open : max_open;
    } while (!(st.streams_stalled == N && st.streams_open == 1) &&
             now_s() < t0 + c.timeout_s + 2.0);
    double dt = now_s() - t0;
    if (st.streams_stalled != N || st.streams_open != 1)
        print_error("after %.2f s: %lu stalled, %lu open\n", dt, st.streams_stalled,
                    st.streams_open);
    print_message("%d stalled streams closed %.2f s after opening (timeout_s %d); server "
                  "sockets: SO_SNDBUF %d, send queue at most %d bytes\n",
                  N, dt, c.timeout_s, max_sb, max_q);
    assert_int_equal(max_open, N + 1);
    assert_int_equal(st.streams_stalled, N);
    assert_int_equal(st.streams_open, 1);
    assert_true(dt <= c.timeout_s + 2.0);
    /* the kernel doubles SO_SNDBUF; nothing queued beyond it */
    if (max_sb > 2 * 16384 || max_q > 2 * 16384)
        print_error("server sockets: SO_SNDBUF up to %d, send queue up to %d bytes\n", max_sb,
                    max_q);
    assert_true(max_sb <= 2 * 16384);
    assert_true(max_q <= 2 * 16384);
    assert_true(max_q > 0); /* the measure saw the stalled queues */
    /* the stalled clients find their streams ended */
    for (int i = 0; i < N; i++) {
        double end = now_s() + 2.0;
        bool gone = false;
        while (!gone && now_s() < end) {
            gone = peer_closed(fd[i]);
            if (!gone)
                sleep_s(0.01);
        }
        assert_true(gone);
        close(fd[i]);
    }
    /* the good one still flows */
    int before = count(good.buf, "event: status\n");
    assert_true(sse_wait(&good, before + 3, now_s() + 1.0) >= before + 3);
    assert_false(good.eof);
    resp_t r;
    assert_int_equal(GET(port, "/metrics", &r), 200);
    assert_non_null(strstr(r.body, "# TYPE torsiond_http_streams_stalled_total counter\n"
                                   "torsiond_http_streams_stalled_total 6\n"));
    assert_non_null(strstr(r.body, "torsiond_http_streams_open 1\n"));
    resp_free(&r);
    close(good.fd);
    free(good.buf);
    api_stop(a);
}

/* The alarm routes: reads, the id taken from the path of an ack or a
 * shelve, rw only, the backend's refusals mapped, unknown actions and
 * methods refused; an ack's transition on the stream after the status. */
static void test_alarm_routes(void **state)
{
    (void)state;
    api_t *a = start_default();
    int port = api_port(a);
    resp_t r;
    assert_int_equal(GET(port, "/api/v1/alarms", &r), 200);
    assert_non_null(strstr(r.body, "active_unacked"));
    resp_free(&r);
    assert_int_equal(GET(port, "/api/v1/alarms/config", &r), 200);
    assert_non_null(strstr(r.body, "Mn_Nm"));
    resp_free(&r);
    /* open a stream before the ack: its alarm event follows a status */
    sse_t s;
    sse_open(&s, port);
    assert_true(sse_wait(&s, 1, now_s() + 1.0) >= 1);
    /* who may */
    http(port, "POST", "/api/v1/alarms/pp/ack", NULL, NULL, &r);
    assert_error(&r, 401, "unauthorized", NULL);
    resp_free(&r);
    http(port, "POST", "/api/v1/alarms/pp/ack", AUTH_RO, NULL, &r);
    assert_error(&r, 403, "forbidden", "read-only");
    resp_free(&r);
    assert_int_equal(snap()->alarm_calls, 0);
    assert_int_equal(http(port, "POST", "/api/v1/alarms/pp/ack", AUTH_RW, NULL, &r), 200);
    assert_string_equal(r.body, "{\"id\":\"pp\",\"state\":\"active_acked\"}");
    assert_string_equal(snap()->alarm_id, "pp");
    assert_string_equal(snap()->who.token_id, "alice");
    resp_free(&r);
    http(port, "POST", "/api/v1/alarms/st/ack", AUTH_RW, NULL, &r);
    assert_error(&r, 409, "conflict", "alarms.st: nothing to acknowledge");
    resp_free(&r);
    http(port, "POST", "/api/v1/alarms/zz/ack", AUTH_RW, NULL, &r);
    assert_error(&r, 404, "not_found", "no such alarm");
    assert_string_equal(snap()->alarm_id, "zz");
    resp_free(&r);
    /* shelve takes a body */
    assert_int_equal(
        http(port, "POST", "/api/v1/alarms/pp/shelve", AUTH_RW, "{\"duration_s\": 60}", &r), 200);
    assert_non_null(strstr(snap()->body, "duration_s"));
    resp_free(&r);
    http(port, "POST", "/api/v1/alarms/pp/shelve", AUTH_RW, "{}", &r);
    assert_error(&r, 400, "bad_request", "shelve.duration_s: required");
    resp_free(&r);
    /* not an action: 404 before the backend; other methods: 405 */
    int calls = snap()->alarm_calls;
    static const char *const bad_paths[] = {"/api/v1/alarms/pp/frob", "/api/v1/alarms/pp",
                                            "/api/v1/alarms//ack", "/api/v1/alarms/pp/ack/x"};
    for (size_t i = 0; i < sizeof bad_paths / sizeof bad_paths[0]; i++) {
        http(port, "POST", bad_paths[i], AUTH_RW, NULL, &r);
        assert_error(&r, 404, "not_found", "no such route");
        resp_free(&r);
    }
    assert_int_equal(snap()->alarm_calls, calls);
    http(port, "GET", "/api/v1/alarms/pp/ack", NULL, NULL, &r);
    assert_error(&r, 405, "method_not_allowed", NULL);
    assert_string_equal(header(&r, "Allow"), "POST, OPTIONS");
    resp_free(&r);
    http(port, "POST", "/api/v1/alarms", AUTH_RW, "{}", &r);
    assert_int_equal(r.status, 405);
    resp_free(&r);
    /* the ack went out on the stream, after a status event */
    double end = now_s() + 5.0; /* a bound on the wait (ASan, loaded machine) */
    while (!s.eof && now_s() < end && !strstr(s.buf, "event: alarm\n"))
        recv_some(s.fd, &s.buf, &s.len, &s.cap, end - now_s(), &s.eof);
    const char *one = "event: alarm\ndata: {\"seq\":1,\"kind\":\"alarm_ack\"}\n\n";
    const char *al = strstr(s.buf, one);
    assert_non_null(al);
    assert_null(strstr(al + strlen(one), "\"seq\":1,")); /* once */
    assert_true(strstr(s.buf, "event: status\n") < al);
    close(s.fd);
    free(s.buf);
    api_stop(a);
}

static void test_stream(void **state)
{
    (void)state;
    api_config_t c;
    base_cfg(&c);
    c.threads = 1; /* one worker: a stream must not hold it */
    api_t *a = start(&c);
    int port = api_port(a);
    sse_t s;
    double t0 = now_s();
    sse_open(&s, port);
    assert_true(sse_wait(&s, 1, t0 + 1.0) >= 1);
    assert_non_null(strstr(s.buf, "HTTP/1.1 200"));
    assert_non_null(icontains(s.buf, "Content-Type: text/event-stream\r\n"));
    assert_non_null(icontains(s.buf, "Cache-Control: no-store\r\n"));
    assert_non_null(strstr(s.buf, "retry: 1000\n"));
    /* the pretty-printed document arrives as one data line per line */
    assert_non_null(strstr(s.buf, "event: status\ndata: {\ndata:   \"source\": \"simulation\",\n"
                                  "data:   \"n\": "));
    api_stats_t st;
    api_stats(a, &st);
    assert_int_equal(st.streams_open, 1);

    /* another connection is answered at once */
    resp_t r;
    double t1 = now_s();
    assert_int_equal(GET(port, "/api/v1/channels", &r), 200);
    double dt = now_s() - t1;
    resp_free(&r);
    if (dt > 0.25)
        print_error("second connection took %.3f s\n", dt);
    assert_true(dt < 0.25);

    int n = sse_wait(&s, 3, t0 + 1.0);
    if (n < 3)
        print_error("%d events in 1 s\n", n);
    assert_true(n >= 3);
    /* a heartbeat comment within about a second more */
    while (!s.eof && now_s() < t0 + 2.5 && !strstr(s.buf, ": heartbeat "))
        recv_some(s.fd, &s.buf, &s.len, &s.cap, t0 + 2.5 - now_s(), &s.eof);
    assert_non_null(strstr(s.buf, ": heartbeat "));
    /* about 10 status calls a second for the stream, whatever the clients */
    int calls = atomic_load(&F.status_calls);
    assert_true(calls >= 10 && calls <= 40);

    /* the client goes away: the server notices within a tick or two */
    close(s.fd);
    free(s.buf);
    double t2 = now_s();
    do {
        struct timespec ts = {0, 10000000};
        nanosleep(&ts, NULL);
        api_stats(a, &st);
    } while (st.streams_open != 0 && now_s() < t2 + 1.0);
    assert_int_equal(st.streams_open, 0);
    /* no streams, no status calls */
    calls = atomic_load(&F.status_calls);
    struct timespec ts = {0, 300000000};
    nanosleep(&ts, NULL);
    assert_int_equal(atomic_load(&F.status_calls), calls);
    api_stop(a);
}

static void test_stop_with_streams(void **state)
{
    (void)state;
    api_t *a = start_default();
    int port = api_port(a);
    sse_t s[3];
    for (int i = 0; i < 3; i++)
        sse_open(&s[i], port);
    for (int i = 0; i < 3; i++)
        assert_true(sse_wait(&s[i], 2, now_s() + 3.0) >= 2);
    api_stats_t st;
    api_stats(a, &st);
    assert_int_equal(st.streams_open, 3);
    double t0 = now_s();
    api_stop(a);
    double dt = now_s() - t0;
    if (dt >= 1.0)
        print_error("api_stop took %.3f s\n", dt);
    assert_true(dt < 1.0);
    /* the clients see the end of the stream */
    for (int i = 0; i < 3; i++) {
        double end = now_s() + 3.0;
        while (!s[i].eof && now_s() < end)
            recv_some(s[i].fd, &s[i].buf, &s[i].len, &s[i].cap, end - now_s(), &s[i].eof);
        assert_true(s[i].eof);
        close(s[i].fd);
        free(s[i].buf);
    }
}

static void test_stream_http10_and_head(void **state)
{
    (void)state;
    api_t *a = start_default();
    int port = api_port(a);
    /* HTTP/1.0: no chunking, the stream ends with the connection */
    sse_t s;
    memset(&s, 0, sizeof s);
    s.fd = tcp_connect(port);
    const char *req = "GET /api/v1/stream HTTP/1.0\r\n\r\n";
    send_all(s.fd, req, strlen(req));
    assert_true(sse_wait(&s, 2, now_s() + 1.0) >= 2);
    assert_null(icontains(s.buf, "Transfer-Encoding"));
    resp_t r;
    assert_int_equal(http(port, "HEAD", "/api/v1/stream", NULL, NULL, &r), 200);
    assert_string_equal(header(&r, "Content-Type"), "text/event-stream");
    resp_free(&r);
    api_stop(a);
    close(s.fd);
    free(s.buf);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_defaults_and_port),
        cmocka_unit_test(test_bad_token_file),
        cmocka_unit_test(test_open_then_serve),
        cmocka_unit_test(test_read_routes),
        cmocka_unit_test(test_not_found_and_methods),
        cmocka_unit_test(test_history),
        cmocka_unit_test(test_auth_matrix),
        cmocka_unit_test(test_reload_tokens),
        cmocka_unit_test(test_ingest_route),
        cmocka_unit_test(test_protect_reads_and_no_tokens),
        cmocka_unit_test(test_open_routes_ignore_credentials),
        cmocka_unit_test(test_error_bodies_are_valid_utf8),
        cmocka_unit_test(test_setpoints_put),
        cmocka_unit_test(test_body_limit),
        cmocka_unit_test(test_backend_failures),
        cmocka_unit_test(test_static_files),
        cmocka_unit_test(test_metrics_and_stats),
        cmocka_unit_test(test_connection_limits),
        cmocka_unit_test(test_request_deadline),
        cmocka_unit_test(test_request_deadline_spares),
        cmocka_unit_test(test_stalled_streams),
        cmocka_unit_test(test_stream),
        cmocka_unit_test(test_alarm_routes),
        cmocka_unit_test(test_stop_with_streams),
        cmocka_unit_test(test_stream_http10_and_head),
    };
    return cmocka_run_group_tests(tests, group_setup, group_teardown);
}
