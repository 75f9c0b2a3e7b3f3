/* HTTP API of torsiond (libmicrohttpd + cJSON): routes, JSON errors,
 * bearer-token authentication, limits, server-sent events, Prometheus
 * metrics, static dashboard files. Handlers stay thin: they parse and
 * validate the request, call the backend (the daemon), and serialise.
 * Reference: docs/api.md and docs/openapi.yaml. */
#ifndef TORSION_API_H
#define TORSION_API_H

#include <stdbool.h>
#include <stddef.h>

/* A backend's refusal: a td_err code (common/err.h), which the API alone
 * turns into the HTTP status and the JSON error code, and why. */
typedef struct {
    int rc;            /* TD_EINVAL, TD_ESTALE, TD_EBUSY, ...; 0: the call's return value says */
    char message[256]; /* names the field: "setpoints.epsilon: must be in [0.001, 100]" */
} api_error_t;

typedef struct {
    char address[64];  /* client IP as text */
    char token_id[48]; /* name of the token used ("" if none) */
} api_client_t;

typedef struct {
    const char *channels[32]; /* requested channel names */
    int n_channels;
    double from, to; /* Unix seconds */
    int points;      /* buckets requested (<= 10000) */
    bool csv;        /* format=csv */
} api_history_req_t;

/* GET /api/v1/fatigue/history and /api/v1/modes/history */
typedef struct {
    double from, to; /* Unix seconds, from < to */
    int points;      /* at most this many rows per series (1..10000) */
    const char *name; /* section (NULL: every one) or channel; points into the query */
} api_cm_history_req_t;

#define API_EVENT_KINDS 8

/* GET /api/v1/events: ids after < id < before (0: no bound), times
 * from <= t < to, one of kinds[] (none: any), at most limit rows,
 * newest first or oldest first. */
typedef struct {
    long after, before;
    double from, to; /* Unix s; -INFINITY / INFINITY when not given */
    const char *kinds[API_EVENT_KINDS];
    int n_kinds;
    int limit;
    bool newest_first;
} api_events_req_t;
/* GET /api/v1/raw: one channel's stored samples over [from, to), a page of
 * at most limit starting at start (from, or just after the cursor's sample). */
typedef struct {
    const char *channel; /* points into the query string */
    double from, to;     /* Unix seconds, as asked */
    double start;        /* this page's first possible time stamp, in [from, to] */
    long limit;          /* samples per page, [1, RAW_MAX_LIMIT] (api/query.h) */
    bool csv;            /* format=csv */
} api_raw_req_t;

/* What the server asks of the daemon. Every char * returned is malloc'd and
 * freed by the server; NULL means an internal error (500). Calls may come
 * from several server threads at once: the backend synchronises. */
typedef struct {
    void *ctx;
    char *(*status_json)(void *ctx);
    /* current setpoints as JSON, and their ETag (a quoted string) in etag */
    char *(*setpoints_json)(void *ctx, char *etag, size_t etag_len);
    /* GET /api/v1/setpoints/schema: a JSON Schema of the PUT body, with the
     * ranges the daemon checks (minimum, maximum, unit) */
    char *(*setpoints_schema_json)(void *ctx);
    /* partial update (the request body, a JSON object); if_match is the
     * If-Match header or NULL. On success returns 0 and the new ETag; else a
     * negative td_err code with *err filled (TD_EINVAL a bad field, TD_ESTALE a
     * stale ETag, TD_EBUSY, ...). */
    int (*setpoints_put)(void *ctx, const char *body, const char *if_match, const api_client_t *who,
                         char *etag, size_t etag_len, api_error_t *err);
    /* POST /api/v1/scenario: {"action": "startup"} or {"load": {...}} */
    int (*scenario_post)(void *ctx, const char *body, const api_client_t *who, api_error_t *err);
    char *(*channels_json)(void *ctx);
    /* history in JSON or CSV (q->csv); NULL with *err on bad requests */
    char *(*history)(void *ctx, const api_history_req_t *q, api_error_t *err);
    char *(*events_json)(void *ctx, const api_events_req_t *q);
    /* GET /api/v1/raw: the stored samples of channel in [from, to), at most
     * max, into t[] (Unix s) and v[] (the stored value) in time order, and
     * the channel's unit (a static string, NULL if none known). Returns how
     * many, or a negative td_err code with *err (TD_EINVAL: unknown channel). */
    long (*raw)(void *ctx, const char *channel, double from, double to, long max, double *t,
                double *v, const char **unit, api_error_t *err);
    char *(*audit_json)(void *ctx, long after_id, int limit);
    char *(*eigen_json)(void *ctx);
    /* the daemon's part of /metrics (Prometheus text); the server appends
     * its own HTTP counters */
    char *(*metrics_text)(void *ctx);
    bool (*ready)(void *ctx);
    /* POST /api/v1/ingest (rig mode): the body (len bytes, NUL-terminated
     * beyond them; NUL bytes inside are the parser's to refuse), its
     * Content-Type (NULL: none) and ?precision= (NULL: not given). Answers
     * only once the samples are committed: 0 with *doc (JSON counts,
     * malloc'd), or a negative td_err code with *err: TD_EPARSE / TD_EINVAL
     * 400, TD_ETOOBIG 413, TD_EMEDIA 415, TD_ECONFLICT 409, TD_EBUSY 503 (with
     * Retry-After: 1), TD_EFULL 507, TD_ENOTSUP 501, ... */
    int (*ingest)(void *ctx, const char *body, size_t len, const char *content_type,
                  const char *precision, const api_client_t *who, char **doc, api_error_t *err);
    /* GET /api/v1/command: the damping command of the latest period */
    char *(*command_json)(void *ctx);
    /* GET /api/v1/alarms (the alarms and their states) and
     * GET /api/v1/alarms/config (their definitions) */
    char *(*alarms_json)(void *ctx);
    char *(*alarms_config_json)(void *ctx);
    /* POST /api/v1/alarms/{id}/ack: acknowledges alarm id (a NUL-terminated
     * name from the path, not checked) for who, answering only once the
     * audit row is committed: 0 with *doc (the alarm, malloc'd), or a
     * negative td_err code with *err (TD_ENOTFOUND no such alarm,
     * TD_ECONFLICT nothing to acknowledge, storage's codes as for setpoints) */
    int (*alarm_ack)(void *ctx, const char *id, const api_client_t *who, char **doc,
                     api_error_t *err);
    /* POST /api/v1/alarms/{id}/shelve with body {"duration_s": N}: the same
     * answers, and TD_EINVAL / TD_EPARSE for a bad body */
    int (*alarm_shelve)(void *ctx, const char *id, const char *body, const api_client_t *who,
                        char **doc, api_error_t *err);
    /* The event stream's alarm events after *after (updated to the newest),
     * as SSE text ("event: alarm\ndata: {...}\n\n" each; "" none); NULL when
     * out of memory. */
    char *(*alarm_events_sse)(void *ctx, unsigned long *after);
    /* GET /api/v1/fatigue: 0 with *doc (malloc'd), or TD_EUNAVAIL with *err
     * (condition monitoring off) */
    int (*fatigue)(void *ctx, char **doc, api_error_t *err);
    /* GET /api/v1/spectrum?channel=&fmax=&window=: channel (NUL-terminated,
     * not checked), fmax_hz (> 0; INFINITY: every bin), window_s (> 0, not
     * checked against the configured window; NAN: the configured window): 0
     * with *doc (malloc'd), or TD_EINVAL (unknown channel: *err names the
     * known ones; a window outside the limits: *err names them), TD_EUNAVAIL
     * (condition monitoring off, or no density yet) */
    int (*spectrum)(void *ctx, const char *channel, double fmax_hz, double window_s, char **doc,
                    api_error_t *err);
    /* POST /api/v1/modes/baseline (rw): forgets the tracked modes' baseline
     * and learns it anew, for who; body (NUL-terminated) empty or "{}": 0 with
     * *doc (malloc'd), TD_EINVAL (another body), TD_EUNAVAIL (condition
     * monitoring off) */
    int (*modes_baseline)(void *ctx, const char *body, const api_client_t *who, char **doc,
                          api_error_t *err);
    /* GET /api/v1/fatigue/history (q->name: a section or NULL) and
     * GET /api/v1/modes/history (q->name: a channel): 0 with *doc (malloc'd),
     * or TD_EINVAL (an unknown section or channel: *err names the known
     * ones), TD_EUNAVAIL (condition monitoring off), a storage code */
    int (*fatigue_history)(void *ctx, const api_cm_history_req_t *q, char **doc,
                           api_error_t *err);
    int (*modes_history)(void *ctx, const api_cm_history_req_t *q, char **doc, api_error_t *err);
} api_backend_t;

typedef struct {
    const char *bind;       /* "127.0.0.1" (a name is resolved, the first address used) */
    int port;               /* 8080; 0 = any free port (see api_port) */
    const char *token_file; /* lines "NAME TOKEN rw|ro|ingest", mode 0600 or 0400 (auth.h);
                               NULL: writes refused (401) */
    bool protect_reads;     /* reads need a token too */
    const char *static_dir; /* dashboard files served under / (NULL: none) */
    int max_connections;    /* 256 */
    int max_per_ip;         /* 64 */
    int timeout_s;          /* 10: an idle connection is closed after this many s, and an event
                               stream whose client has not taken its data for as long */
    int request_timeout_s;  /* 10: a request's headers and body must be complete within this
                               many s of its connection's accept (timeout_s + this after the
                               previous request on a kept-alive connection), whatever the
                               client sends meanwhile */
    size_t max_body;        /* 65536 bytes: larger gets 413 */
    size_t max_ingest_body; /* POST /api/v1/ingest's limit, bytes (0: max_body) */
    int threads;            /* worker threads (2) */
} api_config_t;

void api_config_default(api_config_t *c);

typedef struct api api_t;

/* A start in two steps, so that a daemon finds every refusal before it
 * touches anything else (docs/operations.md, "Start"):
 *
 * api_open checks cfg, loads the token file (auth_load: also refused when
 * group or others may read it), resolves static_dir and the bind address,
 * and binds and listens on the port, so connections queue from then on. It
 * starts no thread and calls no backend. Returns 0 with *out, or with why
 * (one message, its own prefix: "tokens: /etc/torsiond/tokens: ...",
 * "api: bind address no.such.host: Name or service not known", "api: cannot
 * listen on 127.0.0.1:8080: Address already in use") TD_EINVAL (bad
 * configuration or file), TD_EBUSY (port in use), TD_EUNAVAIL (the resolver
 * cannot answer now), TD_ENOMEM or TD_EIO. *out is owned by the caller:
 * api_serve it, or api_stop it. */
int api_open(const api_config_t *cfg, api_t **out, char *why, size_t why_len);

/* Starts serving an opened api: the stream thread and libmicrohttpd's
 * workers on the socket api_open made. The backend is copied; its ctx must
 * outlive the server. Returns 0, or TD_ENOMEM / TD_EIO / TD_EINVAL (served
 * already) with why; a is then still the caller's to api_stop. */
int api_serve(api_t *a, const api_backend_t *be, char *why, size_t why_len);

/* api_open and api_serve in one; NULL with why on failure. */
api_t *api_start(const api_config_t *cfg, const api_backend_t *be, char *why, size_t why_len);

/* The port actually bound (useful with port 0), from api_open on. */
int api_port(const api_t *a);

/* Replaces the tokens with those of token_file (auth_load's checks; NULL:
 * no tokens, every write refused) without touching a connection: a request
 * is checked against the old set or the new one, never a mix, and an open
 * event stream stays open. Returns the number of tokens now in force
 * (>= 0), or TD_EINVAL with why (auth_load's message) and the old tokens
 * kept. Any thread; not concurrently with api_stop. */
int api_reload_tokens(api_t *a, const char *token_file, char *why, size_t why_len);

/* Stops accepting, ends streams, waits for handlers, closes the socket,
 * frees. Accepts an api that was opened and never served, and NULL. */
void api_stop(api_t *a);

/* HTTP requests served so far by status class, for status and metrics. */
typedef struct {
    unsigned long requests, by_class[6]; /* [2] = 2xx, [4] = 4xx, ... */
    unsigned long streams_open;
    unsigned long deadline_closed; /* connections shut down past request_timeout_s */
    unsigned long streams_stalled; /* streams closed: data not taken for timeout_s */
} api_stats_t;
void api_stats(const api_t *a, api_stats_t *st);

#endif
