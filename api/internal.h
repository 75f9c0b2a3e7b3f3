/* What the files of api/ share and nobody else sees (mosquitto's
 * broker-internal header): the server's state, one request, the route
 * table's shape, and the helpers every handler uses to answer. */
#ifndef TORSION_API_INTERNAL_H
#define TORSION_API_INTERNAL_H

#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stddef.h>
#include <time.h>

#include <microhttpd.h>

#include "api/api.h"
#include "api/auth.h"
#include "common/buf.h"

#define STREAM_PERIOD_NS       100000000L /* 10 Hz */
#define STREAM_HEARTBEAT_TICKS 10         /* a comment line every second */
#define CONN_MEMORY_LIMIT      (64 * 1024)
#define STREAM_SNDBUF          (16 * 1024) /* SO_SNDBUF of a stream (Linux doubles it) */
#define ETAG_MAX               128
#define REALM                  "Bearer realm=\"torsiond\""
#define JSON_TYPE              "application/json"

/* request latency histogram bounds, seconds */
extern const double api_lat_le[];
#define N_LAT 12

typedef struct stream stream_t;
typedef struct conn_track conn_track_t;

struct api {
    struct MHD_Daemon *d;
    api_backend_t be;
    pthread_rwlock_t auth_mu; /* guards auth: handlers read it, api_reload_tokens swaps it */
    auth_t *auth;
    bool protect_reads;
    size_t max_body;
    size_t max_ingest_body; /* of the routes flagged R_INGEST */
    char *static_root; /* realpath of static_dir, NULL: no static files */
    int port;      /* bound */
    int listen_fd; /* from api_open to api_serve (then MHD's); -1: none */
    unsigned threads, max_connections, max_per_ip; /* for api_serve */
    int timeout_s;         /* idle limit, and how long a stream's data may stay untaken */
    int request_timeout_s; /* a request's headers and body must arrive within this */

    atomic_ulong by_code[600]; /* responses by HTTP status */
    atomic_ulong lat[N_LAT + 1];
    atomic_ullong lat_sum_us;
    atomic_ulong streams_open;
    atomic_ulong deadline_closed; /* connections shut down by conns_sweep */
    atomic_ulong streams_stalled; /* streams shut down because their data was not taken */

    atomic_bool starting; /* MHD log lines go to start_msg, not stderr */
    char start_msg[400];

    pthread_mutex_t mu; /* guards what follows */
    pthread_cond_t cond;
    pthread_t ticker;
    bool ticker_started;
    bool stopping;
    stream_t *streams; /* open streams, doubly linked */
    char *event;       /* latest event text (status + heartbeat) */
    size_t event_len;
    unsigned long event_gen;

    /* Every connection MHD has open (server.c), for the request deadline.
     * A record is linked when MHD notifies the connection's start and
     * unlinked when it notifies its close, which MHD does before it closes
     * the socket: so a record's fd is always the connection's own and a
     * shutdown() under conn_mu never reaches a reused descriptor. Never
     * held together with mu. */
    pthread_mutex_t conn_mu;
    conn_track_t *conns;
};

enum { M_GET = 1, M_HEAD = 2, M_PUT = 4, M_POST = 8, M_OPTIONS = 16, M_OTHER = 32 };

typedef struct req req_t;
typedef enum MHD_Result (*handler_fn)(req_t *r);

/* R_INGEST: a rig's measurements in. The ingest role may write it, its body
 * may hold max_ingest_body bytes (not max_body), and a NUL byte in it is
 * left to the handler (the parser names its line). */
enum { R_INGEST = 1, R_PREFIX = 2 };
/* R_PREFIX: the route's path ends in '/' and matches every longer path;
 * the rest of it (at most SUB_MAX - 1 bytes, else 404) is the request's sub. */
#define SUB_MAX 96

typedef struct {
    const char *path;
    unsigned methods; /* GET implies HEAD; every route answers OPTIONS */
    const char *allow;
    bool guarded; /* protect_reads applies */
    handler_fn read, write;
    unsigned flags; /* R_INGEST */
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
    buf_t body;       /* limited to the route's limit: TD_ETOOBIG past it */
    size_t max_body;  /* the route's limit, bytes */
    size_t discarded; /* body bytes dropped after it grew too large */
    char sub[SUB_MAX]; /* R_PREFIX routes: the path after the route's ("" otherwise) */
};

static inline double api_mono_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- connections (server.c) ---- */

/* The request on conn has reached its handler or has been answered: its
 * connection is off the deadline until the request completes. Any thread
 * serving conn; idempotent. */
void conn_reached(api_t *a, struct MHD_Connection *conn);
/* Shuts down (shutdown(2), SHUT_RDWR) every connection whose request is
 * still incomplete past its deadline, and counts them; MHD then sees the
 * end of the socket and closes it. now: api_mono_now(). Ticker thread. */
void conns_sweep(api_t *a, double now);

/* ---- answering (reply.c) ---- */

enum cache_kind { CACHE_NO_STORE, CACHE_NO_CACHE };

/* Adds the headers every response carries, queues it, counts it, and
 * releases our reference. resp may be NULL (out of memory): the connection
 * is then closed. */
enum MHD_Result send_response(req_t *r, unsigned status, struct MHD_Response *resp,
                              const char *ctype, enum cache_kind cache);
/* A response owning text (malloc'd); frees it on failure. */
struct MHD_Response *text_response(char *text, size_t len);
struct MHD_Response *static_response(const char *text);
/* A JSON error (message formatted), with one extra header when hname is set. */
enum MHD_Result reply_error_h(req_t *r, int status, const char *code, const char *hname,
                              const char *hvalue, const char *fmt, ...)
    __attribute__((format(printf, 6, 7)));
#define reply_error(r, status, ...) reply_error_h(r, status, NULL, NULL, NULL, __VA_ARGS__)
/* The backend's verdict on a failed call: rc (a td_err code) picks the
 * status unless err->status is set; err->message names the field. */
enum MHD_Result reply_backend_error(req_t *r, int rc, const api_error_t *err, const char *what);
/* A backend document (malloc'd, owned from here); NULL answers 500. */
enum MHD_Result reply_doc(req_t *r, unsigned status, char *doc, const char *ctype,
                          const char *what);
/* Counts a response by status and, when t0 > 0, its latency. */
void count_response(api_t *a, unsigned status, double t0);

#define NOT_IMPLEMENTED(r, fn)                                                                     \
    do {                                                                                           \
        if (!(r)->a->be.fn)                                                                        \
            return reply_error(r, 501, "%s: not provided by this daemon", #fn);                    \
    } while (0)

/* ---- the query string (server.c over query.h) ---- */

struct query;
/* Collects the query and checks its keys against allowed[] (NULL-terminated),
 * each at most once. Queues a 400 and returns false when it is not so. */
bool query_read(req_t *r, struct query *q, const char *const *allowed, enum MHD_Result *ret);

/* ---- handlers (routes_*.c, sse.c, static.c) ---- */

enum MHD_Result h_status(req_t *r);
enum MHD_Result h_channels(req_t *r);
enum MHD_Result h_eigen(req_t *r);
enum MHD_Result h_setpoints_get(req_t *r);
enum MHD_Result h_setpoints_put(req_t *r);
enum MHD_Result h_setpoints_schema(req_t *r);
enum MHD_Result h_scenario(req_t *r);
enum MHD_Result h_history(req_t *r);
enum MHD_Result h_raw(req_t *r);
enum MHD_Result h_events(req_t *r);
enum MHD_Result h_audit(req_t *r);
enum MHD_Result h_livez(req_t *r);
enum MHD_Result h_readyz(req_t *r);
enum MHD_Result h_metrics(req_t *r);
enum MHD_Result h_stream(req_t *r);
enum MHD_Result h_static(req_t *r);
enum MHD_Result h_ingest(req_t *r);
enum MHD_Result h_command(req_t *r);
enum MHD_Result h_fatigue(req_t *r);
enum MHD_Result h_spectrum(req_t *r);
enum MHD_Result h_modes_baseline(req_t *r);
enum MHD_Result h_fatigue_history(req_t *r);
enum MHD_Result h_modes_history(req_t *r);
enum MHD_Result h_alarms(req_t *r);
enum MHD_Result h_alarms_config(req_t *r);
enum MHD_Result h_alarm_action(req_t *r); /* POST /api/v1/alarms/{id}/ack and .../shelve */

/* ---- the listening socket (listen.c) ---- */

/* Resolves host, binds a TCP socket to it and port (0: any free port) and
 * listens. Returns 0 with the socket (non-blocking, close-on-exec) in *fd and
 * the bound port in *bound_port, or with why ("api: cannot listen on
 * 127.0.0.1:8080: Address already in use"): TD_EBUSY (port in use),
 * TD_EUNAVAIL (the resolver cannot answer now), TD_EINVAL (unknown host,
 * address not of this host, port not allowed), TD_ENOMEM, TD_EIO. */
int api_listen(const char *host, int port, int *fd, int *bound_port, char *why, size_t why_len);

/* ---- server-sent events (sse.c) ---- */

/* The ticker thread, at 10 Hz: sweeps the request deadlines (conns_sweep),
 * closes the streams whose data has not been taken for timeout_s, builds
 * the status event while a stream is open and resumes the parked streams. */
void *sse_ticker_main(void *arg);
/* Sets stopping, wakes the ticker and every parked stream, joins the ticker. */
void sse_ticker_stop(api_t *a);

#endif
