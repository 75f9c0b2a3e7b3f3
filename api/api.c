/* HTTP API of torsiond on libmicrohttpd: routing, JSON errors, bearer-token
 * authentication, limits, server-sent events, /metrics and the dashboard's
 * static files. Handlers parse and validate, call the backend, and wrap what
 * it returns; the backend owns every JSON document but the errors.
 *
 * Threads: MHD's worker pool (cfg->threads) runs every handler and so every
 * backend call but one: a ticker thread calls status_json at 10 Hz while at
 * least one stream is open and hands the event to all streams, which are
 * suspended MHD connections between events (so a stream never holds a
 * worker). */
#include "api/api.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <netdb.h>
#include <netinet/in.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <time.h>
#include <unistd.h>

#include <cjson/cJSON.h>
#include <microhttpd.h>

#include "api/auth.h"
#include "common/buf.h"
#include "common/err.h"

#define HISTORY_MAX_POINTS     10000
#define HISTORY_DEFAULT_POINTS 1000
#define LIST_MAX_LIMIT         1000
#define LIST_DEFAULT_LIMIT     100
#define MAX_QUERY_ARGS         16
#define CHANNEL_NAME_MAX       63
#define STREAM_PERIOD_NS       100000000L /* 10 Hz */
#define STREAM_HEARTBEAT_TICKS 10         /* a comment line every second */
#define CONN_MEMORY_LIMIT      (64 * 1024)
#define ETAG_MAX               128
#define REALM                  "Bearer realm=\"torsiond\""

/* HTTP status -> error code of the JSON error body. */
#define API_STATUS_MAP(XX)                                                                         \
    XX(400, "bad_request")                                                                         \
    XX(401, "unauthorized")                                                                        \
    XX(403, "forbidden")                                                                           \
    XX(404, "not_found")                                                                           \
    XX(405, "method_not_allowed")                                                                  \
    XX(409, "conflict")                                                                            \
    XX(412, "precondition_failed")                                                                 \
    XX(413, "payload_too_large")                                                                   \
    XX(415, "unsupported_media_type")                                                              \
    XX(422, "unprocessable_entity")                                                                \
    XX(428, "precondition_required")                                                               \
    XX(429, "too_many_requests")                                                                   \
    XX(500, "internal")                                                                            \
    XX(501, "not_implemented")                                                                     \
    XX(503, "unavailable")

static const char *code_of_status(int status)
{
    switch (status) {
#define XX(st, code)                                                                               \
    case st:                                                                                       \
        return code;
        API_STATUS_MAP(XX)
#undef XX
    default:
        return status >= 500 ? "internal" : "bad_request";
    }
}

/* td_err code -> HTTP status, for a backend that leaves api_error_t.status 0 */
static int status_of_td(int rc)
{
    switch (rc) {
    case TD_EINVAL:
    case TD_EPARSE:
    case TD_ERANGE:
        return 400;
    case TD_ENOTSUP:
        return 501;
    default:
        return 500;
    }
}

/* request latency histogram bounds, seconds */
static const double lat_le[] = {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025,
                                0.05,   0.1,   0.25,   0.5,   1.0,  2.5};
#define N_LAT ((int)(sizeof lat_le / sizeof lat_le[0]))

typedef struct stream stream_t;

struct api {
    struct MHD_Daemon *d;
    api_backend_t be;
    auth_t *auth;
    bool protect_reads;
    size_t max_body;
    char *static_root; /* realpath of static_dir, NULL: no static files */
    int port;

    atomic_ulong by_code[600]; /* responses by HTTP status */
    atomic_ulong lat[N_LAT + 1];
    atomic_ullong lat_sum_us;
    atomic_ulong streams_open;

    atomic_bool starting; /* MHD log lines go to start_msg, not stderr */
    char start_msg[400];
    pthread_mutex_t log_mu;
    time_t log_window;
    int log_count, log_dropped;

    pthread_mutex_t mu; /* guards what follows */
    pthread_cond_t cond;
    pthread_t ticker;
    bool ticker_started;
    bool stopping;
    stream_t *streams; /* open streams, doubly linked */
    char *event;       /* latest event text (status + heartbeat) */
    size_t event_len;
    unsigned long event_gen;
};

struct stream {
    api_t *a;
    struct MHD_Connection *conn;
    stream_t *prev, *next;
    bool suspended;    /* by stream_read, until the ticker resumes it */
    unsigned long gen; /* generation of the event in buf */
    char *buf;         /* text being sent */
    size_t len, off, cap;
};

enum { M_GET = 1, M_HEAD = 2, M_PUT = 4, M_POST = 8, M_OPTIONS = 16, M_OTHER = 32 };

typedef struct req req_t;
typedef enum MHD_Result (*handler_fn)(req_t *r);

typedef struct {
    const char *path;
    unsigned methods; /* GET implies HEAD; every route answers OPTIONS */
    const char *allow;
    bool guarded; /* protect_reads applies */
    handler_fn read, write;
} route_t;

/* per request; on the stack for reads, on the heap for writes (which get a body) */
struct req {
    api_t *a;
    struct MHD_Connection *conn;
    const route_t *route;
    const char *url; /* valid during the first call only */
    unsigned method;
    double t0; /* monotonic seconds at the first call */
    api_client_t who;
    char *body;
    size_t len, cap, discarded;
    bool too_large;
};

/* ---- small helpers ---------------------------------------------------- */

static double mono_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Log through syslog priority prefixes (journald reads them), at most 10
 * lines in 10 s so that a flood of refused connections cannot fill the log. */
static void api_log(api_t *a, int prio, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;
static void api_log(api_t *a, int prio, const char *fmt, ...)
{
    char line[512];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(line, sizeof line, fmt, ap);
    va_end(ap);
    size_t n = strlen(line);
    while (n > 0 && (line[n - 1] == '\n' || line[n - 1] == '\r'))
        line[--n] = '\0';
    pthread_mutex_lock(&a->log_mu);
    time_t now = time(NULL);
    if (now - a->log_window >= 10) {
        if (a->log_dropped > 0)
            fprintf(stderr, "<4>api: %d log lines suppressed\n", a->log_dropped);
        a->log_window = now;
        a->log_count = 0;
        a->log_dropped = 0;
    }
    if (a->log_count++ < 10)
        fprintf(stderr, "<%d>api: %s\n", prio, line);
    else
        a->log_dropped++;
    pthread_mutex_unlock(&a->log_mu);
}

static void on_mhd_log(void *cls, const char *fm, va_list ap)
{
    api_t *a = cls;
    char line[400];
    vsnprintf(line, sizeof line, fm, ap);
    if (atomic_load(&a->starting)) {
        if (!a->start_msg[0]) {
            size_t n = strlen(line);
            while (n > 0 && (line[n - 1] == '\n' || line[n - 1] == '.'))
                line[--n] = '\0';
            snprintf(a->start_msg, sizeof a->start_msg, "%s", line);
        }
        return;
    }
    /* a client that went away (a closed dashboard tab ends its stream so) is
     * routine; running out of connections is not */
    if (strstr(line, "no longer available"))
        return;
    api_log(a, strstr(line, "limit") ? 4 : 6, "%s", line);
}

/* ---- responses ---------------------------------------------------------- */

static void count_response(api_t *a, unsigned status, double t0)
{
    if (status < 600)
        atomic_fetch_add(&a->by_code[status], 1);
    if (t0 > 0) {
        double dt = mono_now() - t0;
        if (dt < 0)
            dt = 0;
        int i = 0;
        while (i < N_LAT && dt > lat_le[i])
            i++;
        atomic_fetch_add(&a->lat[i], 1);
        atomic_fetch_add(&a->lat_sum_us, (unsigned long long)(dt * 1e6 + 0.5));
    }
}

enum cache_kind { CACHE_NO_STORE, CACHE_NO_CACHE };

/* Adds the headers every response carries, queues it, counts it, and
 * releases our reference. resp may be NULL (out of memory): the connection
 * is then closed. */
static enum MHD_Result send_response(req_t *r, unsigned status, struct MHD_Response *resp,
                                     const char *ctype, enum cache_kind cache)
{
    if (!resp)
        return MHD_NO;
    if (ctype)
        MHD_add_response_header(resp, MHD_HTTP_HEADER_CONTENT_TYPE, ctype);
    MHD_add_response_header(resp, MHD_HTTP_HEADER_CACHE_CONTROL,
                            cache == CACHE_NO_STORE ? "no-store" : "no-cache");
    MHD_add_response_header(resp, "X-Content-Type-Options", "nosniff");
    MHD_add_response_header(resp, "X-Frame-Options", "DENY");
    MHD_add_response_header(resp, "Referrer-Policy", "no-referrer");
    enum MHD_Result ret = MHD_queue_response(r->conn, status, resp);
    MHD_destroy_response(resp);
    if (ret == MHD_YES)
        count_response(r->a, status, r->t0);
    return ret;
}

/* Response owning text (malloc'd); frees it on failure. */
static struct MHD_Response *text_response(char *text, size_t len)
{
    struct MHD_Response *resp = MHD_create_response_from_buffer(len, text, MHD_RESPMEM_MUST_FREE);
    if (!resp)
        free(text);
    return resp;
}

static struct MHD_Response *static_response(const char *text)
{
    return MHD_create_response_from_buffer(strlen(text), (void *)text, MHD_RESPMEM_PERSISTENT);
}

static struct MHD_Response *error_response(int status, const char *code, const char *message)
{
    cJSON *root = cJSON_CreateObject();
    cJSON *e = cJSON_AddObjectToObject(root, "error");
    char *text = NULL;
    if (e && cJSON_AddStringToObject(e, "code", code ? code : code_of_status(status)) &&
        cJSON_AddStringToObject(e, "message", message))
        text = cJSON_PrintUnformatted(root);
    cJSON_Delete(root);
    if (!text)
        return static_response("{\"error\":{\"code\":\"internal\",\"message\":\"out of memory\"}}");
    return text_response(text, strlen(text));
}

static enum MHD_Result reply_error_h(req_t *r, int status, const char *code, const char *hname,
                                     const char *hvalue, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 6, 7)))
#endif
    ;
static enum MHD_Result reply_error_h(req_t *r, int status, const char *code, const char *hname,
                                     const char *hvalue, const char *fmt, ...)
{
    char msg[300];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    struct MHD_Response *resp = error_response(status, code, msg);
    if (resp && hname)
        MHD_add_response_header(resp, hname, hvalue);
    return send_response(r, (unsigned)status, resp, "application/json", CACHE_NO_STORE);
}

#define reply_error(r, status, ...) reply_error_h(r, status, NULL, NULL, NULL, __VA_ARGS__)

/* The backend's verdict on a failed call. */
static enum MHD_Result reply_backend_error(req_t *r, int rc, const api_error_t *err,
                                           const char *what)
{
    api_error_t e = *err;
    e.code[sizeof e.code - 1] = '\0';
    e.message[sizeof e.message - 1] = '\0';
    int st = (e.status >= 400 && e.status <= 599) ? e.status : status_of_td(rc);
    const char *code = e.code[0] ? e.code : code_of_status(st);
    if (e.message[0])
        return reply_error_h(r, st, code, NULL, NULL, "%s", e.message);
    return reply_error_h(r, st, code, NULL, NULL, "%s: %s", what,
                         rc < 0 ? td_strerror(rc) : "failed");
}

/* A backend document: JSON or any text (malloc'd, owned from here). */
static enum MHD_Result reply_doc(req_t *r, unsigned status, char *doc, const char *ctype,
                                 const char *what)
{
    if (!doc)
        return reply_error(r, 500, "%s: internal error in the daemon", what);
    return send_response(r, status, text_response(doc, strlen(doc)), ctype, CACHE_NO_STORE);
}

#define JSON_TYPE "application/json"

/* ---- query strings ------------------------------------------------------ */

typedef struct {
    const char *key[MAX_QUERY_ARGS], *value[MAX_QUERY_ARGS];
    int n;
    bool overflow;
} query_t;

static enum MHD_Result query_collect(void *cls, enum MHD_ValueKind kind, const char *key,
                                     const char *value)
{
    (void)kind;
    query_t *q = cls;
    if (q->n == MAX_QUERY_ARGS) {
        q->overflow = true;
        return MHD_NO;
    }
    q->key[q->n] = key;
    q->value[q->n] = value ? value : "";
    q->n++;
    return MHD_YES;
}

/* Collects the query and checks keys against allowed[] (NULL-terminated),
 * each at most once. Queues a 400 and returns false when it is not so. */
static bool query_read(req_t *r, query_t *q, const char *const *allowed, enum MHD_Result *ret)
{
    memset(q, 0, sizeof *q);
    MHD_get_connection_values(r->conn, MHD_GET_ARGUMENT_KIND, query_collect, q);
    if (q->overflow) {
        *ret = reply_error(r, 400, "query: more than %d parameters", MAX_QUERY_ARGS);
        return false;
    }
    for (int i = 0; i < q->n; i++) {
        bool known = false;
        for (int k = 0; allowed[k]; k++)
            known = known || strcmp(q->key[i], allowed[k]) == 0;
        if (!known) {
            *ret = reply_error(r, 400, "%.64s: unknown parameter", q->key[i]);
            return false;
        }
        for (int j = 0; j < i; j++)
            if (strcmp(q->key[i], q->key[j]) == 0) {
                *ret = reply_error(r, 400, "%.64s: given more than once", q->key[i]);
                return false;
            }
    }
    return true;
}

static const char *query_get(const query_t *q, const char *key)
{
    for (int i = 0; i < q->n; i++)
        if (strcmp(q->key[i], key) == 0)
            return q->value[i];
    return NULL;
}

/* strict decimal integer in [lo, hi] */
static bool parse_long(const char *s, long lo, long hi, long *out)
{
    if (!s || !*s || !(s[0] == '-' || (s[0] >= '0' && s[0] <= '9')))
        return false;
    errno = 0;
    char *end;
    long v = strtol(s, &end, 10);
    if (errno || *end || v < lo || v > hi)
        return false;
    *out = v;
    return true;
}

/* finite decimal number ("1700000000.5", "1.7e9"); no hex, inf or nan */
static bool parse_number(const char *s, double *out)
{
    if (!s || !*s)
        return false;
    for (const char *p = s; *p; p++)
        if (!strchr("0123456789+-.eE", *p))
            return false;
    errno = 0;
    char *end;
    double v = strtod(s, &end);
    if (errno || *end || !isfinite(v))
        return false;
    *out = v;
    return true;
}

static bool channel_char(char c)
{
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '.' || c == '-';
}

/* ---- authentication ----------------------------------------------------- */

/* Decides whether the request may go on; fills r->who.token_id. Queues 401
 * or 403 and returns false when not. write: the request changes state. */
static bool authorize(req_t *r, bool write, enum MHD_Result *ret)
{
    api_t *a = r->a;
    const char *h =
        MHD_lookup_connection_value(r->conn, MHD_HEADER_KIND, MHD_HTTP_HEADER_AUTHORIZATION);
    bool needed = write || (a->protect_reads && r->route->guarded);
    if (!h && !needed)
        return true;
    if (!h && a->auth) {
        *ret = reply_error_h(r, 401, NULL, MHD_HTTP_HEADER_WWW_AUTHENTICATE, REALM,
                             "missing 'Authorization: Bearer <token>'");
        return false;
    }
    if (!a->auth) {
        *ret = reply_error_h(r, 401, NULL, MHD_HTTP_HEADER_WWW_AUTHENTICATE, REALM,
                             "no tokens are configured (token_file): %s refused",
                             write ? "writes are" : "this route is");
        return false;
    }
    const char *tok;
    size_t len;
    if (auth_bearer(h, &tok, &len) < 0) {
        *ret = reply_error_h(r, 401, NULL, MHD_HTTP_HEADER_WWW_AUTHENTICATE,
                             REALM ", error=\"invalid_request\"",
                             "expected 'Authorization: Bearer <token>'");
        return false;
    }
    auth_role_t role = auth_lookup(a->auth, tok, len, r->who.token_id, sizeof r->who.token_id);
    if (role == AUTH_NONE) {
        *ret = reply_error_h(r, 401, NULL, MHD_HTTP_HEADER_WWW_AUTHENTICATE,
                             REALM ", error=\"invalid_token\"", "unknown token");
        return false;
    }
    if (write && role != AUTH_RW) {
        *ret = reply_error(r, 403, "token '%s' is read-only", r->who.token_id);
        return false;
    }
    return true;
}

static void client_address(struct MHD_Connection *conn, char *out, size_t len)
{
    snprintf(out, len, "unknown");
    const union MHD_ConnectionInfo *ci =
        MHD_get_connection_info(conn, MHD_CONNECTION_INFO_CLIENT_ADDRESS);
    if (!ci || !ci->client_addr)
        return;
    const struct sockaddr *sa = ci->client_addr;
    if (sa->sa_family == AF_INET) {
        const struct sockaddr_in *in = (const void *)sa;
        inet_ntop(AF_INET, &in->sin_addr, out, (socklen_t)len);
    } else if (sa->sa_family == AF_INET6) {
        const struct sockaddr_in6 *in6 = (const void *)sa;
        if (IN6_IS_ADDR_V4MAPPED(&in6->sin6_addr))
            inet_ntop(AF_INET, &in6->sin6_addr.s6_addr[12], out, (socklen_t)len);
        else
            inet_ntop(AF_INET6, &in6->sin6_addr, out, (socklen_t)len);
    }
}

/* ---- routes --------------------------------------------------------------- */

#define NOT_IMPLEMENTED(r, fn)                                                                     \
    do {                                                                                           \
        if (!(r)->a->be.fn)                                                                        \
            return reply_error(r, 501, "%s: not provided by this daemon", #fn);                    \
    } while (0)

static enum MHD_Result h_status(req_t *r)
{
    NOT_IMPLEMENTED(r, status_json);
    return reply_doc(r, 200, r->a->be.status_json(r->a->be.ctx), JSON_TYPE, "status");
}

static enum MHD_Result h_channels(req_t *r)
{
    NOT_IMPLEMENTED(r, channels_json);
    return reply_doc(r, 200, r->a->be.channels_json(r->a->be.ctx), JSON_TYPE, "channels");
}

static enum MHD_Result h_eigen(req_t *r)
{
    NOT_IMPLEMENTED(r, eigen_json);
    return reply_doc(r, 200, r->a->be.eigen_json(r->a->be.ctx), JSON_TYPE, "eigen");
}

/* true when the If-None-Match header lists etag (or is "*") */
static bool etag_matches(const char *header, const char *etag)
{
    if (!header || !etag[0])
        return false;
    size_t el = strlen(etag);
    const char *p = header;
    while (*p) {
        while (*p == ' ' || *p == '\t' || *p == ',')
            p++;
        const char *s = p;
        while (*p && *p != ',')
            p++;
        const char *e = p;
        while (e > s && (e[-1] == ' ' || e[-1] == '\t'))
            e--;
        if ((size_t)(e - s) == 1 && *s == '*')
            return true;
        if (e - s >= 2 && s[0] == 'W' && s[1] == '/')
            s += 2; /* weak comparison, RFC 9110 section 13.1.2 */
        if ((size_t)(e - s) == el && memcmp(s, etag, el) == 0)
            return true;
    }
    return false;
}

static enum MHD_Result h_setpoints_get(req_t *r)
{
    NOT_IMPLEMENTED(r, setpoints_json);
    char etag[ETAG_MAX] = "";
    char *doc = r->a->be.setpoints_json(r->a->be.ctx, etag, sizeof etag);
    etag[sizeof etag - 1] = '\0';
    if (!doc)
        return reply_error(r, 500, "setpoints: internal error in the daemon");
    const char *inm =
        MHD_lookup_connection_value(r->conn, MHD_HEADER_KIND, MHD_HTTP_HEADER_IF_NONE_MATCH);
    struct MHD_Response *resp;
    unsigned status = 200;
    if (etag_matches(inm, etag)) {
        free(doc);
        status = 304;
        resp = static_response("");
    } else {
        resp = text_response(doc, strlen(doc));
    }
    if (resp && etag[0])
        MHD_add_response_header(resp, MHD_HTTP_HEADER_ETAG, etag);
    return send_response(r, status, resp, status == 200 ? JSON_TYPE : NULL, CACHE_NO_STORE);
}

static enum MHD_Result h_setpoints_put(req_t *r)
{
    api_t *a = r->a;
    NOT_IMPLEMENTED(r, setpoints_put);
    api_error_t err;
    memset(&err, 0, sizeof err);
    char etag[ETAG_MAX] = "";
    const char *im =
        MHD_lookup_connection_value(r->conn, MHD_HEADER_KIND, MHD_HTTP_HEADER_IF_MATCH);
    int rc = a->be.setpoints_put(a->be.ctx, r->body, im, &r->who, etag, sizeof etag, &err);
    etag[sizeof etag - 1] = '\0';
    if (rc < 0)
        return reply_backend_error(r, rc, &err, "setpoints");
    /* answer with the state now in force and its own ETag */
    char etag2[ETAG_MAX] = "";
    char *doc = a->be.setpoints_json ? a->be.setpoints_json(a->be.ctx, etag2, sizeof etag2) : NULL;
    etag2[sizeof etag2 - 1] = '\0';
    if (!doc)
        doc = strdup("{\"ok\":true}");
    struct MHD_Response *resp = doc ? text_response(doc, strlen(doc)) : NULL;
    const char *tag = etag2[0] ? etag2 : etag;
    if (resp && tag[0])
        MHD_add_response_header(resp, MHD_HTTP_HEADER_ETAG, tag);
    return send_response(r, 200, resp, JSON_TYPE, CACHE_NO_STORE);
}

static enum MHD_Result h_scenario(req_t *r)
{
    api_t *a = r->a;
    NOT_IMPLEMENTED(r, scenario_post);
    api_error_t err;
    memset(&err, 0, sizeof err);
    int rc = a->be.scenario_post(a->be.ctx, r->body, &r->who, &err);
    if (rc < 0)
        return reply_backend_error(r, rc, &err, "scenario");
    /* 0: queued for the engine (202); > 0: already in force (200) */
    return send_response(r, rc > 0 ? 200 : 202, static_response("{\"ok\":true}"), JSON_TYPE,
                         CACHE_NO_STORE);
}

static enum MHD_Result h_history(req_t *r)
{
    api_t *a = r->a;
    static const char *const keys[] = {"channels", "from", "to", "points", "format", NULL};
    query_t q;
    enum MHD_Result ret;
    if (!query_read(r, &q, keys, &ret))
        return ret;
    api_history_req_t h;
    memset(&h, 0, sizeof h);
    h.points = HISTORY_DEFAULT_POINTS;

    const char *ch = query_get(&q, "channels");
    if (!ch)
        return reply_error(r, 400, "channels: required (comma-separated channel names)");
    const char *v;
    if (!(v = query_get(&q, "from")))
        return reply_error(r, 400, "from: required (Unix seconds)");
    if (!parse_number(v, &h.from))
        return reply_error(r, 400, "from: must be a number (Unix seconds)");
    if (!(v = query_get(&q, "to")))
        return reply_error(r, 400, "to: required (Unix seconds)");
    if (!parse_number(v, &h.to))
        return reply_error(r, 400, "to: must be a number (Unix seconds)");
    if (!(h.from < h.to))
        return reply_error(r, 400, "to: must be greater than from");
    if ((v = query_get(&q, "points"))) {
        long p;
        if (!parse_long(v, 1, HISTORY_MAX_POINTS, &p))
            return reply_error(r, 400, "points: must be an integer in [1, %d]", HISTORY_MAX_POINTS);
        h.points = (int)p;
    }
    if ((v = query_get(&q, "format"))) {
        if (strcmp(v, "csv") == 0)
            h.csv = true;
        else if (strcmp(v, "json") != 0)
            return reply_error(r, 400, "format: must be json or csv");
    }

    char *names = strdup(ch);
    if (!names)
        return reply_error(r, 500, "history: out of memory");
    char *p = names;
    for (;;) {
        char *comma = strchr(p, ',');
        if (comma)
            *comma = '\0';
        size_t n = strlen(p);
        const char *bad = NULL;
        if (n == 0)
            bad = "channels: empty channel name";
        else if (h.n_channels == (int)(sizeof h.channels / sizeof h.channels[0]))
            bad = "channels: at most 32 names";
        if (bad) {
            free(names);
            return reply_error(r, 400, "%s", bad);
        }
        bool ok = n <= CHANNEL_NAME_MAX;
        for (size_t i = 0; ok && i < n; i++)
            ok = channel_char(p[i]);
        if (!ok) {
            ret = reply_error(r, 400, "channels: '%.64s' is not a channel name", p);
            free(names);
            return ret;
        }
        for (int i = 0; i < h.n_channels; i++)
            if (strcmp(h.channels[i], p) == 0) {
                ret = reply_error(r, 400, "channels: '%s' given more than once", p);
                free(names);
                return ret;
            }
        h.channels[h.n_channels++] = p;
        if (!comma)
            break;
        p = comma + 1;
    }

    if (!a->be.history) {
        free(names);
        return reply_error(r, 501, "history: not provided by this daemon");
    }
    api_error_t err;
    memset(&err, 0, sizeof err);
    char *doc = a->be.history(a->be.ctx, &h, &err);
    free(names);
    if (!doc) {
        if (err.status == 0 && !err.code[0] && !err.message[0])
            return reply_error(r, 500, "history: internal error in the daemon");
        return reply_backend_error(r, TD_EINVAL, &err, "history");
    }
    return reply_doc(r, 200, doc, h.csv ? "text/csv; charset=utf-8" : JSON_TYPE, "history");
}

/* events and audit: ?after=ID&limit=N */
static enum MHD_Result list_route(req_t *r, char *(*fn)(void *, long, int), const char *what)
{
    static const char *const keys[] = {"after", "limit", NULL};
    query_t q;
    enum MHD_Result ret;
    if (!query_read(r, &q, keys, &ret))
        return ret;
    long after = 0, limit = LIST_DEFAULT_LIMIT;
    const char *v;
    if ((v = query_get(&q, "after")) && !parse_long(v, 0, LONG_MAX, &after))
        return reply_error(r, 400, "after: must be an integer >= 0 (an id)");
    if ((v = query_get(&q, "limit")) && !parse_long(v, 1, LIST_MAX_LIMIT, &limit))
        return reply_error(r, 400, "limit: must be an integer in [1, %d]", LIST_MAX_LIMIT);
    if (!fn)
        return reply_error(r, 501, "%s: not provided by this daemon", what);
    return reply_doc(r, 200, fn(r->a->be.ctx, after, (int)limit), JSON_TYPE, what);
}

static enum MHD_Result h_events(req_t *r)
{
    return list_route(r, r->a->be.events_json, "events");
}

static enum MHD_Result h_audit(req_t *r)
{
    return list_route(r, r->a->be.audit_json, "audit");
}

static enum MHD_Result h_livez(req_t *r)
{
    return send_response(r, 200, static_response("{\"status\":\"ok\"}"), JSON_TYPE, CACHE_NO_STORE);
}

static enum MHD_Result h_readyz(req_t *r)
{
    bool ready = r->a->be.ready ? r->a->be.ready(r->a->be.ctx) : true;
    if (!ready)
        return reply_error_h(r, 503, "not_ready", NULL, NULL, "the daemon is not ready");
    return send_response(r, 200, static_response("{\"status\":\"ready\"}"), JSON_TYPE,
                         CACHE_NO_STORE);
}

static void metrics_http(api_t *a, buf_t *b)
{
    buf_puts(b, "# HELP torsiond_http_requests_total HTTP responses sent, by status code.\n"
               "# TYPE torsiond_http_requests_total counter\n");
    for (unsigned c = 100; c < 600; c++) {
        unsigned long n = atomic_load(&a->by_code[c]);
        if (n)
            buf_printf(b, "torsiond_http_requests_total{code=\"%u\"} %lu\n", c, n);
    }
    buf_puts(b, "# HELP torsiond_http_streams_open Server-sent event streams open.\n"
               "# TYPE torsiond_http_streams_open gauge\n");
    buf_printf(b, "torsiond_http_streams_open %lu\n", atomic_load(&a->streams_open));
    buf_puts(b, "# HELP torsiond_http_request_duration_seconds Time from request headers to "
               "response, streams excluded.\n"
               "# TYPE torsiond_http_request_duration_seconds histogram\n");
    unsigned long cum = 0;
    for (int i = 0; i <= N_LAT; i++) {
        cum += atomic_load(&a->lat[i]);
        if (i < N_LAT)
            buf_printf(b, "torsiond_http_request_duration_seconds_bucket{le=\"%g\"} %lu\n",
                      lat_le[i], cum);
        else
            buf_printf(b, "torsiond_http_request_duration_seconds_bucket{le=\"+Inf\"} %lu\n", cum);
    }
    buf_printf(b, "torsiond_http_request_duration_seconds_sum %.6f\n",
              1e-6 * (double)atomic_load(&a->lat_sum_us));
    buf_printf(b, "torsiond_http_request_duration_seconds_count %lu\n", cum);
}

static enum MHD_Result h_metrics(req_t *r)
{
    api_t *a = r->a;
    buf_t b = BUF_INIT;
    if (a->be.metrics_text) {
        char *t = a->be.metrics_text(a->be.ctx);
        if (!t)
            return reply_error(r, 500, "metrics: internal error in the daemon");
        buf_puts(&b, t);
        if (b.len > 0 && buf_str(&b)[b.len - 1] != '\n')
            buf_puts(&b, "\n");
        free(t);
    }
    metrics_http(a, &b);
    char *text = buf_finish(&b, NULL);
    if (!text)
        return reply_error(r, 500, "metrics: out of memory");
    return send_response(r, 200, text_response(text, strlen(text)),
                         "text/plain; version=0.0.4; charset=utf-8", CACHE_NO_STORE);
}

/* ---- server-sent events ----------------------------------------------------- */

/* "event: status" with the document split into data lines (SSE forbids
 * newlines in a data line), or a comment when the backend failed. */
static void event_status(buf_t *b, const char *doc)
{
    if (!doc) {
        buf_puts(b, ": status unavailable\n\n");
        return;
    }
    buf_puts(b, "event: status\n");
    const char *p = doc;
    for (;;) {
        const char *nl = strchr(p, '\n');
        size_t n = nl ? (size_t)(nl - p) : strlen(p);
        if (n > 0 && p[n - 1] == '\r')
            n--;
        buf_puts(b, "data: ");
        buf_append(b, p, n);
        buf_puts(b, "\n");
        if (!nl || !nl[1])
            break;
        p = nl + 1;
    }
    buf_puts(b, "\n");
}

static bool stream_fill(stream_t *s, const char *text, size_t len)
{
    if (len > s->cap) {
        char *nb = realloc(s->buf, len);
        if (!nb)
            return false;
        s->buf = nb;
        s->cap = len;
    }
    memcpy(s->buf, text, len);
    s->len = len;
    s->off = 0;
    return true;
}

static ssize_t stream_read(void *cls, uint64_t pos, char *buf, size_t max)
{
    (void)pos;
    stream_t *s = cls;
    api_t *a = s->a;
    if (s->off == s->len) {
        pthread_mutex_lock(&a->mu);
        if (a->stopping) {
            pthread_mutex_unlock(&a->mu);
            return MHD_CONTENT_READER_END_OF_STREAM;
        }
        if (s->gen == a->event_gen || !a->event) {
            /* nothing new: park the connection until the ticker resumes it */
            s->suspended = true;
            MHD_suspend_connection(s->conn);
            pthread_mutex_unlock(&a->mu);
            return 0;
        }
        bool ok = stream_fill(s, a->event, a->event_len);
        s->gen = a->event_gen;
        pthread_mutex_unlock(&a->mu);
        if (!ok)
            return MHD_CONTENT_READER_END_WITH_ERROR;
    }
    size_t n = s->len - s->off;
    if (n > max)
        n = max;
    memcpy(buf, s->buf + s->off, n);
    s->off += n;
    return (ssize_t)n;
}

static void stream_free(void *cls)
{
    stream_t *s = cls;
    api_t *a = s->a;
    pthread_mutex_lock(&a->mu);
    if (s->prev)
        s->prev->next = s->next;
    else if (a->streams == s)
        a->streams = s->next;
    if (s->next)
        s->next->prev = s->prev;
    pthread_mutex_unlock(&a->mu);
    atomic_fetch_sub(&a->streams_open, 1);
    free(s->buf);
    free(s);
}

static enum MHD_Result h_stream(req_t *r)
{
    api_t *a = r->a;
    NOT_IMPLEMENTED(r, status_json);
    if (r->method == M_HEAD)
        return send_response(r, 200, static_response(""), "text/event-stream", CACHE_NO_STORE);
    pthread_mutex_lock(&a->mu);
    bool stopping = a->stopping;
    pthread_mutex_unlock(&a->mu);
    if (stopping)
        return reply_error(r, 503, "the server is stopping");

    stream_t *s = calloc(1, sizeof *s);
    if (!s)
        return reply_error(r, 500, "stream: out of memory");
    s->a = a;
    s->conn = r->conn;
    /* the first event at once, the next ones from the ticker */
    buf_t b = BUF_INIT;
    buf_puts(&b, "retry: 1000\n: torsiond status, 10 Hz\n\n");
    char *doc = a->be.status_json(a->be.ctx);
    event_status(&b, doc);
    free(doc);
    size_t first_len = b.len;
    s->buf = buf_finish(&b, NULL);
    if (!s->buf) {
        free(s);
        return reply_error(r, 500, "stream: out of memory");
    }
    s->len = s->cap = first_len;
    struct MHD_Response *resp =
        MHD_create_response_from_callback(MHD_SIZE_UNKNOWN, 4096, stream_read, s, stream_free);
    if (!resp) {
        free(s->buf);
        free(s);
        return MHD_NO;
    }
    pthread_mutex_lock(&a->mu);
    s->gen = a->event_gen;
    s->next = a->streams;
    if (a->streams)
        a->streams->prev = s;
    a->streams = s;
    atomic_fetch_add(&a->streams_open, 1);
    pthread_mutex_unlock(&a->mu);
    MHD_add_response_header(resp, "X-Accel-Buffering", "no");
    r->t0 = 0; /* a stream's lifetime is no latency */
    return send_response(r, 200, resp, "text/event-stream", CACHE_NO_STORE);
}

static void ts_add_ns(struct timespec *t, long ns)
{
    t->tv_nsec += ns;
    while (t->tv_nsec >= 1000000000L) {
        t->tv_nsec -= 1000000000L;
        t->tv_sec++;
    }
}

static bool ts_before(const struct timespec *a, const struct timespec *b)
{
    return a->tv_sec < b->tv_sec || (a->tv_sec == b->tv_sec && a->tv_nsec < b->tv_nsec);
}

/* Resumes every parked stream; a->mu held. */
static void streams_resume(api_t *a)
{
    for (stream_t *s = a->streams; s; s = s->next)
        if (s->suspended) {
            s->suspended = false;
            MHD_resume_connection(s->conn);
        }
}

static void *ticker_main(void *arg)
{
    api_t *a = arg;
    struct timespec next, now;
    clock_gettime(CLOCK_MONOTONIC, &next);
    unsigned long tick = 0;
    pthread_mutex_lock(&a->mu);
    while (!a->stopping) {
        ts_add_ns(&next, STREAM_PERIOD_NS);
        while (!a->stopping && pthread_cond_timedwait(&a->cond, &a->mu, &next) != ETIMEDOUT)
            ;
        if (a->stopping)
            break;
        clock_gettime(CLOCK_MONOTONIC, &now);
        struct timespec late = next;
        ts_add_ns(&late, STREAM_PERIOD_NS);
        if (ts_before(&late, &now))
            next = now; /* fell behind (slow backend): skip, do not burst */
        if (!a->streams)
            continue;
        pthread_mutex_unlock(&a->mu);
        buf_t b = BUF_INIT;
        char *doc = a->be.status_json(a->be.ctx);
        event_status(&b, doc);
        free(doc);
        if (++tick % STREAM_HEARTBEAT_TICKS == 0)
            buf_printf(&b, ": heartbeat %ld\n\n", (long)time(NULL));
        size_t ev_len = b.len;
        char *ev = buf_finish(&b, NULL);
        pthread_mutex_lock(&a->mu);
        if (ev) {
            free(a->event);
            a->event = ev;
            a->event_len = ev_len;
            a->event_gen++;
        }
        streams_resume(a);
    }
    pthread_mutex_unlock(&a->mu);
    return NULL;
}

/* ---- static files ------------------------------------------------------------ */

static const struct {
    const char *ext, *type;
} mime[] = {
    {".html", "text/html; charset=utf-8"},
    {".js", "text/javascript; charset=utf-8"},
    {".mjs", "text/javascript; charset=utf-8"},
    {".css", "text/css; charset=utf-8"},
    {".svg", "image/svg+xml"},
    {".png", "image/png"},
    {".json", "application/json"},
    {".map", "application/json"},
    {".ico", "image/x-icon"},
    {".txt", "text/plain; charset=utf-8"},
    {".woff2", "font/woff2"},
};

static const char *mime_of(const char *path)
{
    const char *slash = strrchr(path, '/');
    const char *dot = strrchr(slash ? slash : path, '.');
    if (!dot)
        return NULL;
    for (size_t i = 0; i < sizeof mime / sizeof mime[0]; i++)
        if (strcasecmp(dot, mime[i].ext) == 0)
            return mime[i].type;
    return NULL;
}

static enum MHD_Result h_static(req_t *r)
{
    api_t *a = r->a;
    const char *url = r->url;
    if (!a->static_root || url[0] != '/')
        return reply_error(r, 404, "%.200s: not found", url);
    /* no dot segments, no hidden files; MHD has already percent-decoded url */
    for (const char *p = url; *p;) {
        p++;
        const char *e = strchr(p, '/');
        size_t n = e ? (size_t)(e - p) : strlen(p);
        if (n == 2 && p[0] == '.' && p[1] == '.')
            return reply_error(r, 400, "path: '..' is not allowed");
        if (n > 0 && p[0] == '.')
            return reply_error(r, 404, "%.200s: not found", url);
        p += n;
    }
    if (strchr(url, '\\'))
        return reply_error(r, 404, "%.200s: not found", url);
    char path[PATH_MAX], real[PATH_MAX];
    size_t ul = strlen(url);
    int n = snprintf(path, sizeof path, "%s%s%s", a->static_root, url,
                     url[ul - 1] == '/' ? "index.html" : "");
    if (n < 0 || (size_t)n >= sizeof path || !realpath(path, real))
        return reply_error(r, 404, "%.200s: not found", url);
    size_t rl = strlen(a->static_root);
    if (strncmp(real, a->static_root, rl) != 0 || (real[rl] != '/' && real[rl] != '\0'))
        return reply_error(r, 404, "%.200s: not found", url); /* a link out of static_dir */
    struct stat st;
    if (stat(real, &st) != 0)
        return reply_error(r, 404, "%.200s: not found", url);
    if (S_ISDIR(st.st_mode)) {
        /* "/sub" -> "/sub/", so that the page's relative links work */
        char loc[PATH_MAX];
        snprintf(loc, sizeof loc, "%s/", url);
        return reply_error_h(r, 301, "moved", MHD_HTTP_HEADER_LOCATION, loc, "see %.200s/", url);
    }
    const char *type = mime_of(path);
    if (!S_ISREG(st.st_mode) || !type)
        return reply_error(r, 404, "%.200s: not found", url);
    int fd = open(real, O_RDONLY | O_CLOEXEC);
    if (fd < 0)
        return reply_error(r, 404, "%.200s: not found", url);
    if (fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
        close(fd);
        return reply_error(r, 404, "%.200s: not found", url);
    }
    struct MHD_Response *resp = MHD_create_response_from_fd64((uint64_t)st.st_size, fd);
    if (!resp) {
        close(fd);
        return MHD_NO;
    }
    return send_response(r, 200, resp, type, CACHE_NO_CACHE);
}

/* ---- dispatch ---------------------------------------------------------------- */

#define ALLOW_GET "GET, HEAD, OPTIONS"

static const route_t routes[] = {
    {"/api/v1/status", M_GET, ALLOW_GET, true, h_status, NULL},
    {"/api/v1/setpoints", M_GET | M_PUT, "GET, HEAD, PUT, OPTIONS", true, h_setpoints_get,
     h_setpoints_put},
    {"/api/v1/scenario", M_POST, "POST, OPTIONS", true, NULL, h_scenario},
    {"/api/v1/history", M_GET, ALLOW_GET, true, h_history, NULL},
    {"/api/v1/channels", M_GET, ALLOW_GET, true, h_channels, NULL},
    {"/api/v1/events", M_GET, ALLOW_GET, true, h_events, NULL},
    {"/api/v1/audit", M_GET, ALLOW_GET, true, h_audit, NULL},
    {"/api/v1/model/eigen", M_GET, ALLOW_GET, true, h_eigen, NULL},
    {"/api/v1/stream", M_GET, ALLOW_GET, true, h_stream, NULL},
    {"/metrics", M_GET, ALLOW_GET, true, h_metrics, NULL},
    {"/livez", M_GET, ALLOW_GET, false, h_livez, NULL},
    {"/readyz", M_GET, ALLOW_GET, false, h_readyz, NULL},
};

/* everything outside /api/ and the routes above: read-only files */
static const route_t static_route = {NULL, M_GET, ALLOW_GET, false, h_static, NULL};

static unsigned method_of(const char *m)
{
    if (strcmp(m, "GET") == 0)
        return M_GET;
    if (strcmp(m, "HEAD") == 0)
        return M_HEAD;
    if (strcmp(m, "PUT") == 0)
        return M_PUT;
    if (strcmp(m, "POST") == 0)
        return M_POST;
    if (strcmp(m, "OPTIONS") == 0)
        return M_OPTIONS;
    return M_OTHER;
}

static const route_t *route_of(const char *url)
{
    for (size_t i = 0; i < sizeof routes / sizeof routes[0]; i++)
        if (strcmp(url, routes[i].path) == 0)
            return &routes[i];
    if (strcmp(url, "/api") == 0 || strncmp(url, "/api/", 5) == 0)
        return NULL;
    return &static_route;
}

static void req_free(req_t *r)
{
    if (!r)
        return;
    free(r->body);
    free(r);
}

/* body bytes discarded after 413 before the connection is simply closed */
#define DISCARD_MAX (1024 * 1024)

/* Appends upload data; past max_body it keeps nothing and answers 413 at the end. */
static enum MHD_Result req_append(req_t *r, const char *data, size_t n)
{
    if (r->too_large || r->len + n > r->a->max_body) {
        if (!r->too_large) {
            r->too_large = true;
            free(r->body);
            r->body = NULL;
            r->len = r->cap = 0;
        }
        r->discarded += n;
        return r->discarded > DISCARD_MAX ? MHD_NO : MHD_YES;
    }
    if (r->len + n + 1 > r->cap) {
        size_t nc = r->cap ? r->cap : 1024;
        while (nc < r->len + n + 1)
            nc *= 2;
        char *nb = realloc(r->body, nc);
        if (!nb)
            return MHD_NO;
        r->body = nb;
        r->cap = nc;
    }
    memcpy(r->body + r->len, data, n);
    r->len += n;
    r->body[r->len] = '\0';
    return MHD_YES;
}

/* Marks a read whose first call has been seen: a response queued in the
 * first call makes MHD close the connection (it cannot know yet that no
 * body follows), so reads answer in the second call and keep it alive. */
static char read_pending;

static enum MHD_Result on_request(void *cls, struct MHD_Connection *conn, const char *url,
                                  const char *method, const char *version, const char *upload_data,
                                  size_t *upload_data_size, void **con_cls)
{
    (void)version;
    api_t *a = cls;
    req_t *w = *con_cls;
    bool second = *con_cls == (void *)&read_pending;
    if (second && *upload_data_size) { /* a body on a read: discarded */
        *upload_data_size = 0;
        return MHD_YES;
    }
    if (second) {
        *con_cls = NULL;
        w = NULL;
    } else if (!w && (!strcmp(method, "GET") || !strcmp(method, "HEAD"))) {
        *con_cls = &read_pending;
        return MHD_YES;
    }
    if (w) {
        /* a write's body, then its final call */
        if (*upload_data_size) {
            size_t n = *upload_data_size;
            *upload_data_size = 0;
            return req_append(w, upload_data, n);
        }
        if (w->too_large)
            return reply_error(w, 413, "body larger than %zu bytes", a->max_body);
        if (!w->body && !(w->body = strdup("")))
            return MHD_NO;
        return w->route->write(w);
    }

    req_t r;
    memset(&r, 0, sizeof r);
    r.a = a;
    r.conn = conn;
    r.url = url;
    r.t0 = mono_now();
    r.method = method_of(method);
    client_address(conn, r.who.address, sizeof r.who.address);
    r.route = route_of(url);
    if (!r.route)
        return reply_error(&r, 404, "%.200s: no such route", url);
    const route_t *rt = r.route;
    if (r.method == M_OPTIONS) {
        struct MHD_Response *resp = static_response("");
        if (resp)
            MHD_add_response_header(resp, MHD_HTTP_HEADER_ALLOW, rt->allow);
        return send_response(&r, 204, resp, NULL, CACHE_NO_STORE);
    }
    unsigned m = r.method == M_HEAD ? M_GET : r.method;
    if (!(rt->methods & m))
        return reply_error_h(&r, 405, NULL, MHD_HTTP_HEADER_ALLOW, rt->allow,
                             "%.16s not allowed here; allowed: %s", method, rt->allow);
    enum MHD_Result ret;
    if (m == M_GET) {
        /* a body on a read is not read: MHD closes the connection after it */
        if (!authorize(&r, false, &ret))
            return ret;
        return rt->read(&r);
    }
    if (!authorize(&r, true, &ret))
        return ret;
    const char *cl =
        MHD_lookup_connection_value(conn, MHD_HEADER_KIND, MHD_HTTP_HEADER_CONTENT_LENGTH);
    if (cl) {
        char *end;
        errno = 0;
        unsigned long long v = strtoull(cl, &end, 10);
        if (!errno && end != cl && v > a->max_body)
            return reply_error(&r, 413, "body larger than %zu bytes", a->max_body);
    }
    req_t *heap = malloc(sizeof *heap);
    if (!heap)
        return MHD_NO;
    *heap = r;
    heap->url = NULL;
    *con_cls = heap;
    return MHD_YES;
}

static void on_completed(void *cls, struct MHD_Connection *conn, void **con_cls,
                         enum MHD_RequestTerminationCode toe)
{
    (void)cls;
    (void)conn;
    (void)toe;
    if (*con_cls != (void *)&read_pending)
        req_free(*con_cls);
    *con_cls = NULL;
}

/* ---- lifecycle --------------------------------------------------------------- */

void api_config_default(api_config_t *c)
{
    memset(c, 0, sizeof *c);
    c->bind = "127.0.0.1";
    c->port = 8080;
    c->token_file = NULL;
    c->protect_reads = false;
    c->static_dir = NULL;
    c->max_connections = 256;
    c->max_per_ip = 64;
    c->timeout_s = 10;
    c->max_body = 65536;
    c->threads = 2;
}

static int check_config(const api_config_t *c, char *why, size_t len)
{
    if (c->port < 0 || c->port > 65535)
        td_why(why, len, "api: port %d: must be in [0, 65535]", c->port);
    else if (c->threads < 1 || c->threads > 64)
        td_why(why, len, "api: threads %d: must be in [1, 64]", c->threads);
    else if (c->max_connections < c->threads || c->max_connections > 100000)
        td_why(why, len, "api: max_connections %d: must be in [threads, 100000]",
               c->max_connections);
    else if (c->max_per_ip < 0)
        td_why(why, len, "api: max_per_ip %d: must be >= 0 (0: no limit)", c->max_per_ip);
    else if (c->timeout_s < 1)
        td_why(why, len, "api: timeout_s %d: must be >= 1", c->timeout_s);
    else if (c->max_body > (size_t)1 << 30)
        td_why(why, len, "api: max_body %zu: must be at most 1 GiB", c->max_body);
    else
        return 0;
    return TD_EINVAL;
}

static void api_free(api_t *a)
{
    auth_destroy(a->auth);
    free(a->static_root);
    free(a->event);
    pthread_cond_destroy(&a->cond);
    pthread_mutex_destroy(&a->mu);
    pthread_mutex_destroy(&a->log_mu);
    free(a);
}

static void ticker_stop(api_t *a)
{
    pthread_mutex_lock(&a->mu);
    a->stopping = true;
    pthread_cond_broadcast(&a->cond);
    streams_resume(a); /* their next read ends them */
    pthread_mutex_unlock(&a->mu);
    if (a->ticker_started)
        pthread_join(a->ticker, NULL);
    a->ticker_started = false;
}

api_t *api_start(const api_config_t *cfg, const api_backend_t *be, char *why, size_t why_len)
{
    if (!cfg || !be) {
        td_why(why, why_len, "api: no configuration or backend");
        return NULL;
    }
    if (check_config(cfg, why, why_len) < 0)
        return NULL;
    api_t *a = calloc(1, sizeof *a);
    if (!a) {
        td_why(why, why_len, "api: out of memory");
        return NULL;
    }
    a->be = *be;
    a->protect_reads = cfg->protect_reads;
    a->max_body = cfg->max_body;
    for (int i = 0; i < 600; i++)
        atomic_init(&a->by_code[i], 0);
    for (int i = 0; i <= N_LAT; i++)
        atomic_init(&a->lat[i], 0);
    atomic_init(&a->lat_sum_us, 0);
    atomic_init(&a->streams_open, 0);
    atomic_init(&a->starting, true);
    pthread_mutex_init(&a->log_mu, NULL);
    pthread_mutex_init(&a->mu, NULL);
    pthread_condattr_t ca;
    pthread_condattr_init(&ca);
    pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
    pthread_cond_init(&a->cond, &ca);
    pthread_condattr_destroy(&ca);

    if (cfg->token_file && !(a->auth = auth_load(cfg->token_file, why, why_len)))
        goto out_free;
    if (cfg->static_dir) {
        char real[PATH_MAX];
        struct stat st;
        if (!realpath(cfg->static_dir, real) || stat(real, &st) != 0) {
            td_why(why, why_len, "api: static_dir %s: %s", cfg->static_dir, strerror(errno));
            goto out_free;
        }
        if (!S_ISDIR(st.st_mode)) {
            td_why(why, why_len, "api: static_dir %s: not a directory", cfg->static_dir);
            goto out_free;
        }
        if (!(a->static_root = strdup(strcmp(real, "/") == 0 ? "" : real))) {
            td_why(why, why_len, "api: out of memory");
            goto out_free;
        }
    }

    const char *host = cfg->bind ? cfg->bind : "127.0.0.1";
    struct addrinfo hints, *ai = NULL;
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_PASSIVE;
    char port_s[8];
    snprintf(port_s, sizeof port_s, "%d", cfg->port);
    int gai = getaddrinfo(host, port_s, &hints, &ai);
    if (gai != 0 || !ai) {
        td_why(why, why_len, "api: bind address %s: %s", host, gai_strerror(gai));
        goto out_free;
    }
    struct sockaddr_storage ss;
    memset(&ss, 0, sizeof ss);
    memcpy(&ss, ai->ai_addr, ai->ai_addrlen < sizeof ss ? ai->ai_addrlen : sizeof ss);
    freeaddrinfo(ai);

    unsigned flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_AUTO | MHD_ALLOW_SUSPEND_RESUME |
                     MHD_USE_ERROR_LOG;
    if (ss.ss_family == AF_INET6) {
        const struct sockaddr_in6 *in6 = (const void *)&ss;
        flags |= IN6_IS_ADDR_UNSPECIFIED(&in6->sin6_addr) ? MHD_USE_DUAL_STACK : MHD_USE_IPv6;
    }

    if (pthread_create(&a->ticker, NULL, ticker_main, a) != 0) {
        td_why(why, why_len, "api: cannot start the stream thread");
        goto out_free;
    }
    a->ticker_started = true;

    /* one thread: MHD's own polling thread; more: a pool of them */
    a->d = MHD_start_daemon(
        flags, (uint16_t)cfg->port, NULL, NULL, on_request, a, MHD_OPTION_EXTERNAL_LOGGER,
        on_mhd_log, a, MHD_OPTION_SOCK_ADDR, (struct sockaddr *)&ss, MHD_OPTION_THREAD_POOL_SIZE,
        (unsigned)(cfg->threads > 1 ? cfg->threads : 0), MHD_OPTION_CONNECTION_LIMIT,
        (unsigned)cfg->max_connections, MHD_OPTION_PER_IP_CONNECTION_LIMIT,
        (unsigned)cfg->max_per_ip, MHD_OPTION_CONNECTION_TIMEOUT, (unsigned)cfg->timeout_s,
        MHD_OPTION_CONNECTION_MEMORY_LIMIT, (size_t)CONN_MEMORY_LIMIT,
        MHD_OPTION_LISTEN_BACKLOG_SIZE, 128u, MHD_OPTION_NOTIFY_COMPLETED, on_completed, a,
        MHD_OPTION_END);
    if (!a->d) {
        int e = errno;
        td_why(why, why_len, "api: cannot listen on %s%s%s:%d: %s",
               ss.ss_family == AF_INET6 ? "[" : "", host, ss.ss_family == AF_INET6 ? "]" : "",
               cfg->port, a->start_msg[0] ? a->start_msg : strerror(e));
        goto out_stop_ticker;
    }
    atomic_store(&a->starting, false);
    const union MHD_DaemonInfo *di = MHD_get_daemon_info(a->d, MHD_DAEMON_INFO_BIND_PORT);
    a->port = di ? di->port : cfg->port;
    if (a->auth && auth_count(a->auth) == 0)
        api_log(a, 4, "token file %s has no tokens: writes are refused", cfg->token_file);
    return a;

out_stop_ticker:
    ticker_stop(a);
out_free:
    api_free(a);
    return NULL;
}

int api_port(const api_t *a)
{
    return a ? a->port : -1;
}

void api_stop(api_t *a)
{
    if (!a)
        return;
    /* no stream parks itself once stopping is set, and every parked one is
     * resumed, so MHD_stop_daemon finds no suspended connection */
    ticker_stop(a);
    MHD_stop_daemon(a->d);
    api_free(a);
}

void api_stats(const api_t *a, api_stats_t *st)
{
    memset(st, 0, sizeof *st);
    if (!a)
        return;
    for (int c = 100; c < 600; c++) {
        unsigned long n = atomic_load(&a->by_code[c]);
        st->by_class[c / 100] += n;
        st->requests += n;
    }
    st->streams_open = atomic_load(&a->streams_open);
}
