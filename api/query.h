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
#define RAW_DEFAULT_LIMIT      10000
#define RAW_MAX_LIMIT          100000
#define RAW_CURSOR_SIZE        19 /* "r1" + 16 hex digits + NUL */

/* The query's keys and values: pointers into the caller's strings (not
 * copied), in the order given. */
typedef struct query {
    const char *key[QUERY_MAX_ARGS], *value[QUERY_MAX_ARGS];
    int n;
    bool overflow; /* more than QUERY_MAX_ARGS were offered */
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

/* The history route's parameters (channels, from, to, points, format) into
 * *h. The channel names point into *names, a malloc'd copy the caller frees
 * (also on failure; NULL then is fine). Times must lie in 1970..2200 and a
 * bucket must be at least 1 ms wide (a single one may be narrower). 0,
 * TD_EINVAL with why, or TD_ENOMEM. */
int query_history(const query_t *q, api_history_req_t *h, char **names, char *why, size_t why_len);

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
