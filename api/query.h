/* Query strings of the HTTP API, parsed and validated without an HTTP
 * library (so they can be fuzzed): the key/value list, strict numbers, and
 * the parameters of the history and list routes. Every refusal comes back as
 * TD_EINVAL with a message naming the parameter. */
#ifndef TORSION_API_QUERY_H
#define TORSION_API_QUERY_H

#include <stdbool.h>
#include <stddef.h>

#include "api/api.h"

#define QUERY_MAX_ARGS         16
#define HISTORY_MAX_POINTS     10000
#define HISTORY_DEFAULT_POINTS 1000
#define HISTORY_MIN_BUCKET_S   1e-3         /* narrower buckets would share a printed t */
#define HISTORY_T_MIN          0.0          /* 1970-01-01 */
#define HISTORY_T_MAX          7258118400.0 /* 2200-01-01, Unix s */
#define LIST_MAX_LIMIT         1000
#define LIST_DEFAULT_LIMIT     100
#define CHANNEL_NAME_MAX       63
#define EVENT_KIND_MAX         63
#define RAW_DEFAULT_LIMIT      10000
#define RAW_MAX_LIMIT          100000
#define RAW_CURSOR_SIZE        19 /* "r1" + 16 hex digits + NUL */

/* The query's keys and values: pointers into the caller's strings (not
 * copied), in the order given. */
typedef struct query {
    const char *key[QUERY_MAX_ARGS], *value[QUERY_MAX_ARGS];
    int n;
    bool overflow; /* more than QUERY_MAX_ARGS were offered */
    double now;    /* Unix s that relative times ("now-1h") count from; 0: the wall clock */
} query_t;

/* Adds a pair (value NULL reads as ""); false, with overflow set, when full. */
bool query_add(query_t *q, const char *key, const char *value);

/* Checks that every key is in allowed[] (NULL-terminated) and given at most
 * once, and that the query did not overflow. 0 or TD_EINVAL with why. */
int query_check(const query_t *q, const char *const *allowed, char *why, size_t why_len);

/* The value of key, or NULL when absent. */
const char *query_get(const query_t *q, const char *key);

/* A strict decimal integer in [lo, hi] (no blanks, no '+', no hex). */
bool query_parse_long(const char *s, long lo, long hi, long *out);

/* A finite decimal number ("1700000000.5", "1.7e9"): no hex, inf or nan. */
bool query_parse_number(const char *s, double *out);

/* A time parameter's value s into *out (Unix s), in one of three forms:
 *   Unix seconds     "1765926000", "1.7659e9", "1765926000.25"
 *   RFC 3339         "2026-12-16T23:00:00Z", "2026-12-16T23:00:00.5+01:00"
 *                    ('T' or 't' or one blank between date and time, 'Z' or
 *                    'z' or +-HH:MM; up to 9 digits of fraction; no leap second)
 *   relative to now  "now", "now-1h", "now-15m", "now-30s", "now-2d", "now+1.5h"
 *                    (units s, m, h, d; a decimal amount)
 * and inside 1970..2200. now (Unix s) is what "now" means. 0, or TD_EINVAL
 * with why naming key and what is wrong ("from: month 13 is not in 01..12"). */
int query_parse_time(const char *key, const char *s, double now, double *out, char *why,
                     size_t why_len);

/* The history route's parameters (channels, from, to, points, format) into
 * *h. The channel names point into *names, a malloc'd copy the caller frees
 * (also on failure; NULL then is fine). Times must lie in 1970..2200 and a
 * bucket must be at least 1 ms wide (a single one may be narrower). 0,
 * TD_EINVAL with why, or TD_ENOMEM. */
int query_history(const query_t *q, api_history_req_t *h, char **names, char *why, size_t why_len);

/* The condition-monitoring history routes' parameters: from and to
 * (required, as query_history reads them), points (1..HISTORY_MAX_POINTS,
 * default HISTORY_DEFAULT_POINTS) and name_key's value (h->name, pointing
 * into q; NULL when absent, "" refused). 0 or TD_EINVAL with why naming the
 * parameter. */
int query_cm_history(const query_t *q, const char *name_key, api_cm_history_req_t *h, char *why,
                     size_t why_len);

/* The events route's parameters: after, before (ids), limit, kind (one
 * kind or a comma list), from and to (times as query_parse_time reads them;
 * from <= t < to), order (asc or desc). The kinds point into *kinds, a
 * malloc'd copy the caller frees (also on failure; NULL then is fine).
 * Without order: oldest first when after alone is given (the id cursor of
 * old clients), else newest first. 0, TD_EINVAL with why, or TD_ENOMEM. */
int query_events(const query_t *q, api_events_req_t *e, char **kinds, char *why, size_t why_len);

/* The file name a CSV history download is offered under (Content-Disposition):
 * "torsiond-history-20261216T230000Z-20261217T000000Z.csv" (from and to in
 * UTC, to the second; only [A-Za-z0-9.-] in it). */
void query_history_filename(const api_history_req_t *h, char *out, size_t len);

/* The list routes' parameters: after (an id, default 0) and limit (default
 * LIST_DEFAULT_LIMIT). 0 or TD_EINVAL with why. */
int query_list(const query_t *q, long *after, int *limit, char *why, size_t why_len);

/* The raw route's parameters (channel, from, to, limit, cursor, format)
 * into *r (r->channel points into q). from < to, both in 1970..2200; limit
 * in [1, RAW_MAX_LIMIT] (default RAW_DEFAULT_LIMIT); a cursor must be one
 * query_raw_cursor wrote for a time stamp in [from, to), and r->start is
 * then the next double after it, else from. 0 or TD_EINVAL with why. */
int query_raw(const query_t *q, api_raw_req_t *r, char *why, size_t why_len);

/* The cursor that resumes a raw export just after the sample at t: "r1" and
 * the 16 hex digits of t's bits, so that the next page starts exactly after
 * it (clients treat it as opaque). */
void query_raw_cursor(double t, char out[RAW_CURSOR_SIZE]);

#endif
