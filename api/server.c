/* HTTP server of torsiond on libmicrohttpd: the route table, dispatch,
 * request bodies (each route's limit), authentication, and the server's
 * lifecycle. The handlers
 * live in routes_*.c, sse.c and static.c; answers are built by reply.c.
 *
 * Threads: MHD's worker pool (cfg->threads) runs every handler and so every
 * backend call but one: the SSE ticker thread (sse.c) calls status_json at
 * 10 Hz while a stream is open. The ticker also sweeps the request
 * deadlines kept here (conn_track_t), since libmicrohttpd's own timeout
 * is an idle one that every byte a client sends renews. */
#include "api/internal.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <netdb.h>
#include <netinet/in.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include "api/query.h"
#include "common/err.h"
#include "common/log.h"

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
    size_t n = strlen(line);
    while (n > 0 && (line[n - 1] == '\n' || line[n - 1] == '\r'))
        line[--n] = '\0';
    /* rate-limited, so that a flood of refused connections cannot fill the log */
    if (strstr(line, "limit"))
        LOG_RATELIMITED(LOG_WARNING, "api", "%s", line);
    else
        LOG_RATELIMITED(LOG_INFO, "api", "%s", line);
}

static enum MHD_Result query_collect(void *cls, enum MHD_ValueKind kind, const char *key,
                                     const char *value)
{
    (void)kind;
    return query_add(cls, key, value) ? MHD_YES : MHD_NO;
}

bool query_read(req_t *r, query_t *q, const char *const *allowed, enum MHD_Result *ret)
{
    memset(q, 0, sizeof *q);
    MHD_get_connection_values(r->conn, MHD_GET_ARGUMENT_KIND, query_collect, q);
    char why[160];
    if (query_check(q, allowed, why, sizeof why) == 0)
        return true;
    *ret = reply_error(r, 400, "%s", why);
    return false;
}

/* Decides whether the request may go on; fills r->who.token_id. Queues 401
 * or 403 and returns false when not. write: the request changes state.
 * Reads of unguarded routes (probes, the dashboard's files) ignore any
 * Authorization header: a probe must answer whatever credentials a proxy
 * or a browser attaches. */
static bool authorize_locked(req_t *r, bool write, enum MHD_Result *ret)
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
    bool may = role == AUTH_RW || (role == AUTH_INGEST && (r->route->flags & R_INGEST));
    if (write && !may) {
        if (role == AUTH_INGEST)
            *ret = reply_error(r, 403, "token '%s' may only send measurements (POST "
                                       "/api/v1/ingest)", r->who.token_id);
        else
            *ret = reply_error(r, 403, "token '%s' is read-only", r->who.token_id);
        return false;
    }
    return true;
}

static bool authorize(req_t *r, bool write, enum MHD_Result *ret)
{
    if (!write && !r->route->guarded)
        return true;
    pthread_rwlock_rdlock(&r->a->auth_mu); /* a reload swaps the tokens between requests */
    bool may = authorize_locked(r, write, ret);
    pthread_rwlock_unlock(&r->a->auth_mu);
    return may;
}

int api_reload_tokens(api_t *a, const char *token_file, char *why, size_t why_len)
{
    auth_t *next = NULL;
    if (token_file && !(next = auth_load(token_file, why, why_len)))
        return TD_EINVAL;
    pthread_rwlock_wrlock(&a->auth_mu);
    auth_t *old = a->auth;
    a->auth = next;
    pthread_rwlock_unlock(&a->auth_mu);
    auth_destroy(old);
    return auth_count(next);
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

/* ---- request deadlines ---- */

/* One open connection (the socket context MHD keeps for it). Guarded by
 * a->conn_mu. */
struct conn_track {
    conn_track_t *prev, *next;
    int fd;       /* the connection's socket: valid while the record is linked */
    double since; /* monotonic s: accepted, or its previous request completed */
    bool kept;    /* since marks the end of a previous request (keep-alive) */
    bool reached; /* the current request has reached its handler */
    bool shut;    /* shut down by conns_sweep */
    char address[64];
    struct sockaddr_storage peer; /* the fd's peer at the start: conns_sweep shuts fd down only
                                   * while it still has this peer (an fd number closed and
                                   * taken again by another socket of the process is spared) */
    socklen_t peer_len;
};

/* Whether fd is still connected to the peer recorded at the start. */
static bool same_peer(const conn_track_t *t)
{
    struct sockaddr_storage now;
    socklen_t len = sizeof now;
    if (getpeername(t->fd, (struct sockaddr *)&now, &len) != 0)
        return false;
    return len == t->peer_len && memcmp(&now, &t->peer, len) == 0;
}

static conn_track_t *track_of(struct MHD_Connection *conn)
{
    const union MHD_ConnectionInfo *ci =
        MHD_get_connection_info(conn, MHD_CONNECTION_INFO_SOCKET_CONTEXT);
    return ci ? ci->socket_context : NULL;
}

/* MHD_OPTION_NOTIFY_CONNECTION: links a record at the start, unlinks it at
 * the close. libmicrohttpd 0.9.75 calls the close notification before it
 * closes the socket, on every path that notified the start (daemon.c,
 * MHD_cleanup_connections and the failure path of new_connection_process_). */
static void on_connection(void *cls, struct MHD_Connection *conn, void **socket_context,
                          enum MHD_ConnectionNotificationCode code)
{
    api_t *a = cls;
    if (code == MHD_CONNECTION_NOTIFY_STARTED) {
        const union MHD_ConnectionInfo *ci =
            MHD_get_connection_info(conn, MHD_CONNECTION_INFO_CONNECTION_FD);
        conn_track_t *t = ci ? calloc(1, sizeof *t) : NULL;
        *socket_context = t;
        if (!t) {
            LOG_RATELIMITED(LOG_WARNING, "api", "out of memory: a connection has no deadline");
            return;
        }
        t->fd = ci->connect_fd;
        t->peer_len = sizeof t->peer;
        if (getpeername(t->fd, (struct sockaddr *)&t->peer, &t->peer_len) != 0)
            t->peer_len = 0;
        t->since = api_mono_now();
        client_address(conn, t->address, sizeof t->address);
        pthread_mutex_lock(&a->conn_mu);
        t->next = a->conns;
        if (a->conns)
            a->conns->prev = t;
        a->conns = t;
        pthread_mutex_unlock(&a->conn_mu);
        return;
    }
    conn_track_t *t = *socket_context;
    if (!t)
        return;
    pthread_mutex_lock(&a->conn_mu);
    if (t->prev)
        t->prev->next = t->next;
    else if (a->conns == t)
        a->conns = t->next;
    if (t->next)
        t->next->prev = t->prev;
    pthread_mutex_unlock(&a->conn_mu);
    free(t);
    *socket_context = NULL;
}

void conn_reached(api_t *a, struct MHD_Connection *conn)
{
    conn_track_t *t = track_of(conn);
    if (!t)
        return;
    pthread_mutex_lock(&a->conn_mu);
    t->reached = true;
    pthread_mutex_unlock(&a->conn_mu);
}

/* The request on the connection completed: the next one's deadline runs
 * from now, after an idle wait of up to timeout_s (MHD's to enforce). */
static void conn_completed(api_t *a, struct MHD_Connection *conn)
{
    conn_track_t *t = track_of(conn);
    if (!t)
        return;
    pthread_mutex_lock(&a->conn_mu);
    t->reached = false;
    t->kept = true;
    t->since = api_mono_now();
    pthread_mutex_unlock(&a->conn_mu);
}

void conns_sweep(api_t *a, double now)
{
    unsigned long n = 0;
    char last[64] = "";
    double first = a->request_timeout_s, kept = (double)a->timeout_s + a->request_timeout_s;
    pthread_mutex_lock(&a->conn_mu);
    for (conn_track_t *t = a->conns; t; t = t->next) {
        if (t->reached || t->shut || now - t->since <= (t->kept ? kept : first))
            continue;
        if (!same_peer(t)) { /* not the socket it was: never shut another one down */
            t->shut = true;
            continue;
        }
        /* ends both directions: MHD's next read sees the end and closes */
        shutdown(t->fd, SHUT_RDWR);
        t->shut = true;
        n++;
        snprintf(last, sizeof last, "%s", t->address);
    }
    pthread_mutex_unlock(&a->conn_mu);
    if (n) {
        atomic_fetch_add(&a->deadline_closed, n);
        LOG_RATELIMITED(LOG_NOTICE, "api",
                        "closed %lu connection(s) (last from %s) whose request was not complete "
                        "within request_timeout_s = %d s",
                        n, last, a->request_timeout_s);
    }
}

#define ALLOW_GET "GET, HEAD, OPTIONS"

static const route_t routes[] = {
    {"/api/v1/status", M_GET, ALLOW_GET, true, h_status, NULL, 0},
    {"/api/v1/setpoints", M_GET | M_PUT, "GET, HEAD, PUT, OPTIONS", true, h_setpoints_get,
     h_setpoints_put, 0},
    {"/api/v1/setpoints/schema", M_GET, ALLOW_GET, true, h_setpoints_schema, NULL, 0},
    {"/api/v1/scenario", M_POST, "POST, OPTIONS", true, NULL, h_scenario, 0},
    {"/api/v1/history", M_GET, ALLOW_GET, true, h_history, NULL, 0},
    {"/api/v1/raw", M_GET, ALLOW_GET, true, h_raw, NULL, 0},
    {"/api/v1/channels", M_GET, ALLOW_GET, true, h_channels, NULL, 0},
    {"/api/v1/events", M_GET, ALLOW_GET, true, h_events, NULL, 0},
    {"/api/v1/audit", M_GET, ALLOW_GET, true, h_audit, NULL, 0},
    {"/api/v1/model/eigen", M_GET, ALLOW_GET, true, h_eigen, NULL, 0},
    {"/api/v1/stream", M_GET, ALLOW_GET, true, h_stream, NULL, 0},
    {"/api/v1/ingest", M_POST, "POST, OPTIONS", true, NULL, h_ingest, R_INGEST},
    {"/api/v1/command", M_GET, ALLOW_GET, true, h_command, NULL, 0},
    {"/api/v1/fatigue", M_GET, ALLOW_GET, true, h_fatigue, NULL, 0},
    {"/api/v1/spectrum", M_GET, ALLOW_GET, true, h_spectrum, NULL, 0},
    {"/api/v1/modes/baseline", M_POST, "POST, OPTIONS", true, NULL, h_modes_baseline, 0},
    {"/api/v1/fatigue/history", M_GET, ALLOW_GET, true, h_fatigue_history, NULL, 0},
    {"/api/v1/modes/history", M_GET, ALLOW_GET, true, h_modes_history, NULL, 0},
    {"/api/v1/alarms", M_GET, ALLOW_GET, true, h_alarms, NULL, 0},
    {"/api/v1/alarms/config", M_GET, ALLOW_GET, true, h_alarms_config, NULL, 0},
    {"/api/v1/alarms/", M_POST, "POST, OPTIONS", true, NULL, h_alarm_action, R_PREFIX},
    {"/metrics", M_GET, ALLOW_GET, true, h_metrics, NULL, 0},
    {"/livez", M_GET, ALLOW_GET, false, h_livez, NULL, 0},
    {"/readyz", M_GET, ALLOW_GET, false, h_readyz, NULL, 0},
};

/* everything outside /api/ and the routes above: read-only files */
static const route_t static_route = {NULL, M_GET, ALLOW_GET, false, h_static, NULL, 0};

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
        if (strcmp(url, routes[i].path) == 0 && !(routes[i].flags & R_PREFIX))
            return &routes[i];
    for (size_t i = 0; i < sizeof routes / sizeof routes[0]; i++) {
        size_t pl = strlen(routes[i].path);
        if ((routes[i].flags & R_PREFIX) && strncmp(url, routes[i].path, pl) == 0 && url[pl] &&
            strlen(url + pl) < SUB_MAX)
            return &routes[i];
    }
    if (strcmp(url, "/api") == 0 || strncmp(url, "/api/", 5) == 0)
        return NULL;
    return &static_route;
}

static void req_free(req_t *r)
{
    if (!r)
        return;
    buf_reset(&r->body);
    free(r);
}

/* body bytes discarded after 413 before the connection is simply closed */
#define DISCARD_MAX (1024 * 1024)

/* Appends upload data; past max_body it keeps nothing and answers 413 at the end. */
static enum MHD_Result req_append(req_t *r, const char *data, size_t n)
{
    if (buf_error(&r->body) != TD_ETOOBIG)
        buf_append(&r->body, data, n);
    int e = buf_error(&r->body);
    if (e == TD_ETOOBIG) {
        r->discarded += n;
        return r->discarded > DISCARD_MAX ? MHD_NO : MHD_YES;
    }
    return e ? MHD_NO : MHD_YES;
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
        if (buf_error(&w->body) == TD_ETOOBIG)
            return reply_error(w, 413, "body larger than %zu bytes", w->max_body);
        conn_reached(a, conn);
        if (!(w->route->flags & R_INGEST) && w->body.len &&
            memchr(buf_str(&w->body), '\0', w->body.len))
            return reply_error(w, 400, "body: contains a NUL byte");
        return w->route->write(w);
    }

    if (second) /* a read, headers and any body complete */
        conn_reached(a, conn);
    req_t r;
    memset(&r, 0, sizeof r);
    r.a = a;
    r.conn = conn;
    r.url = url;
    r.t0 = api_mono_now();
    r.method = method_of(method);
    client_address(conn, r.who.address, sizeof r.who.address);
    r.route = route_of(url);
    if (!r.route)
        return reply_error(&r, 404, "%.200s: no such route", url);
    const route_t *rt = r.route;
    if (rt->flags & R_PREFIX)
        snprintf(r.sub, sizeof r.sub, "%s", url + strlen(rt->path));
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
    size_t limit = rt->flags & R_INGEST ? a->max_ingest_body : a->max_body;
    const char *cl =
        MHD_lookup_connection_value(conn, MHD_HEADER_KIND, MHD_HTTP_HEADER_CONTENT_LENGTH);
    if (cl) {
        char *end;
        errno = 0;
        unsigned long long v = strtoull(cl, &end, 10);
        if (!errno && end != cl && v > limit)
            return reply_error(&r, 413, "body larger than %zu bytes", limit);
    }
    req_t *heap = malloc(sizeof *heap);
    if (!heap)
        return MHD_NO;
    *heap = r;
    heap->url = NULL;
    heap->max_body = limit;
    buf_init(&heap->body, limit);
    *con_cls = heap;
    return MHD_YES;
}

static void on_completed(void *cls, struct MHD_Connection *conn, void **con_cls,
                         enum MHD_RequestTerminationCode toe)
{
    (void)toe;
    conn_completed(cls, conn);
    if (*con_cls != (void *)&read_pending)
        req_free(*con_cls);
    *con_cls = NULL;
}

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
    c->request_timeout_s = 10;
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
    else if (c->timeout_s < 1 || c->timeout_s > 86400)
        td_why(why, len, "api: timeout_s %d: must be in [1, 86400]", c->timeout_s);
    else if (c->request_timeout_s < 1 || c->request_timeout_s > 86400)
        td_why(why, len, "api: request_timeout_s %d: must be in [1, 86400]", c->request_timeout_s);
    else if (c->max_body > (size_t)1 << 30)
        td_why(why, len, "api: max_body %zu: must be at most 1 GiB", c->max_body);
    else if (c->max_ingest_body > (size_t)1 << 30)
        td_why(why, len, "api: max_ingest_body %zu: must be at most 1 GiB", c->max_ingest_body);
    else
        return 0;
    return TD_EINVAL;
}

static void api_free(api_t *a)
{
    /* MHD has notified every close by now; nothing should be left */
    for (conn_track_t *t = a->conns, *next; t; t = next) {
        next = t->next;
        free(t);
    }
    pthread_mutex_destroy(&a->conn_mu);
    auth_destroy(a->auth);
    pthread_rwlock_destroy(&a->auth_mu);
    free(a->static_root);
    free(a->event);
    pthread_cond_destroy(&a->cond);
    pthread_mutex_destroy(&a->mu);
    free(a);
}

int api_open(const api_config_t *cfg, api_t **out, char *why, size_t why_len)
{
    *out = NULL;
    if (!cfg) {
        td_why(why, why_len, "api: no configuration");
        return TD_EINVAL;
    }
    if (check_config(cfg, why, why_len) < 0)
        return TD_EINVAL;
    api_t *a = calloc(1, sizeof *a);
    if (!a) {
        td_why(why, why_len, "api: out of memory");
        return TD_ENOMEM;
    }
    a->listen_fd = -1;
    a->protect_reads = cfg->protect_reads;
    a->max_body = cfg->max_body;
    a->max_ingest_body = cfg->max_ingest_body ? cfg->max_ingest_body : cfg->max_body;
    a->threads = (unsigned)cfg->threads;
    a->max_connections = (unsigned)cfg->max_connections;
    a->max_per_ip = (unsigned)cfg->max_per_ip;
    a->timeout_s = cfg->timeout_s;
    a->request_timeout_s = cfg->request_timeout_s;
    for (int i = 0; i < 600; i++)
        atomic_init(&a->by_code[i], 0);
    for (int i = 0; i <= N_LAT; i++)
        atomic_init(&a->lat[i], 0);
    atomic_init(&a->lat_sum_us, 0);
    atomic_init(&a->streams_open, 0);
    atomic_init(&a->deadline_closed, 0);
    atomic_init(&a->streams_stalled, 0);
    atomic_init(&a->starting, true);
    pthread_mutex_init(&a->mu, NULL);
    pthread_mutex_init(&a->conn_mu, NULL);
    pthread_rwlock_init(&a->auth_mu, NULL);
    pthread_condattr_t ca;
    pthread_condattr_init(&ca);
    pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
    pthread_cond_init(&a->cond, &ca);
    pthread_condattr_destroy(&ca);

    int rc = TD_EINVAL;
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
            rc = TD_ENOMEM;
            goto out_free;
        }
    }
    rc = api_listen(cfg->bind ? cfg->bind : "127.0.0.1", cfg->port, &a->listen_fd, &a->port, why,
                    why_len);
    if (rc < 0)
        goto out_free;
    if (a->auth && auth_count(a->auth) == 0)
        log_msg(LOG_WARNING, "api", "token file %s has no tokens: writes are refused",
                cfg->token_file);
    *out = a;
    return 0;

out_free:
    api_free(a);
    return rc;
}

int api_serve(api_t *a, const api_backend_t *be, char *why, size_t why_len)
{
    if (!a || !be || a->listen_fd < 0) {
        td_why(why, why_len, "api: %s", !a || !be ? "no server or backend" : "served already");
        return TD_EINVAL;
    }
    a->be = *be;
    if (pthread_create(&a->ticker, NULL, sse_ticker_main, a) != 0) {
        td_why(why, why_len, "api: cannot start the stream thread");
        return TD_ENOMEM;
    }
    a->ticker_started = true;

    /* the socket is api_open's: MHD takes it as it is (IPv4 or IPv6), makes
     * it its own, and closes it at MHD_stop_daemon. One thread: MHD's own
     * polling thread; more: a pool of them. */
    unsigned flags = MHD_USE_INTERNAL_POLLING_THREAD | MHD_USE_AUTO | MHD_ALLOW_SUSPEND_RESUME |
                     MHD_USE_ERROR_LOG;
    a->d = MHD_start_daemon(
        flags, 0, NULL, NULL, on_request, a, MHD_OPTION_EXTERNAL_LOGGER, on_mhd_log, a,
        MHD_OPTION_LISTEN_SOCKET, (MHD_socket)a->listen_fd, MHD_OPTION_THREAD_POOL_SIZE,
        a->threads > 1 ? a->threads : 0u, MHD_OPTION_CONNECTION_LIMIT, a->max_connections,
        MHD_OPTION_PER_IP_CONNECTION_LIMIT, a->max_per_ip, MHD_OPTION_CONNECTION_TIMEOUT,
        (unsigned)a->timeout_s, MHD_OPTION_CONNECTION_MEMORY_LIMIT, (size_t)CONN_MEMORY_LIMIT,
        MHD_OPTION_NOTIFY_COMPLETED, on_completed, a, MHD_OPTION_NOTIFY_CONNECTION,
        on_connection, a, MHD_OPTION_END);
    if (!a->d) {
        int e = errno;
        td_why(why, why_len, "api: cannot serve on port %d: %s", a->port,
               a->start_msg[0] ? a->start_msg : strerror(e));
        /* MHD closes the socket on some of its failure paths: keep it only if open */
        if (fcntl(a->listen_fd, F_GETFD) < 0)
            a->listen_fd = -1;
        sse_ticker_stop(a);
        return TD_EIO;
    }
    a->listen_fd = -1; /* MHD's now */
    atomic_store(&a->starting, false);
    return 0;
}

api_t *api_start(const api_config_t *cfg, const api_backend_t *be, char *why, size_t why_len)
{
    api_t *a;
    if (!be) {
        td_why(why, why_len, "api: no configuration or backend");
        return NULL;
    }
    if (api_open(cfg, &a, why, why_len) < 0)
        return NULL;
    if (api_serve(a, be, why, why_len) < 0) {
        api_stop(a);
        return NULL;
    }
    return a;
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
    sse_ticker_stop(a);
    if (a->d)
        MHD_stop_daemon(a->d);
    if (a->listen_fd >= 0)
        close(a->listen_fd);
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
    st->deadline_closed = atomic_load(&a->deadline_closed);
    st->streams_stalled = atomic_load(&a->streams_stalled);
}
