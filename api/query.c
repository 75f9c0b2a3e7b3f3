/* Query-string parsing and validation of the HTTP API (api/query.h). */
#include "api/query.h"

#include <errno.h>
#include <inttypes.h>
#include <limits.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

bool query_add(query_t *q, const char *key, const char *value)
{
    if (q->n == QUERY_MAX_ARGS) {
        q->overflow = true;
        return false;
    }
    q->key[q->n] = key ? key : "";
    q->value[q->n] = value ? value : "";
    q->n++;
    return true;
}

int query_check(const query_t *q, const char *const *allowed, char *why, size_t why_len)
{
    if (q->overflow) {
        td_why(why, why_len, "query: more than %d parameters", QUERY_MAX_ARGS);
        return TD_EINVAL;
    }
    for (int i = 0; i < q->n; i++) {
        bool known = false;
        for (int k = 0; allowed[k]; k++)
            known = known || strcmp(q->key[i], allowed[k]) == 0;
        if (!known) {
            td_why(why, why_len, "%.64s: unknown parameter", q->key[i]);
            return TD_EINVAL;
        }
        for (int j = 0; j < i; j++)
            if (strcmp(q->key[i], q->key[j]) == 0) {
                td_why(why, why_len, "%.64s: given more than once", q->key[i]);
                return TD_EINVAL;
            }
    }
    return 0;
}

const char *query_get(const query_t *q, const char *key)
{
    for (int i = 0; i < q->n; i++)
        if (strcmp(q->key[i], key) == 0)
            return q->value[i];
    return NULL;
}

bool query_parse_long(const char *s, long lo, long hi, long *out)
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

bool query_parse_number(const char *s, double *out)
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

/* A time parameter: required, a number, inside 1970..2200. */
static int parse_time(const query_t *q, const char *key, double *out, char *why, size_t why_len)
{
    const char *v = query_get(q, key);
    if (!v) {
        td_why(why, why_len, "%s: required (Unix seconds)", key);
        return TD_EINVAL;
    }
    if (!query_parse_number(v, out)) {
        td_why(why, why_len, "%s: must be a number (Unix seconds)", key);
        return TD_EINVAL;
    }
    if (!(*out >= HISTORY_T_MIN && *out <= HISTORY_T_MAX)) {
        td_why(why, why_len, "%s: must be in [%.0f, %.0f] (Unix seconds, 1970 to 2200), got %.6g",
               key, HISTORY_T_MIN, HISTORY_T_MAX, *out);
        return TD_EINVAL;
    }
    return 0;
}

/* Splits the comma-separated channel list in names (modified) into h. */
static int split_channels(char *names, api_history_req_t *h, char *why, size_t why_len)
{
    const int max = (int)(sizeof h->channels / sizeof h->channels[0]);
    for (char *p = names;;) {
        char *comma = strchr(p, ',');
        if (comma)
            *comma = '\0';
        size_t n = strlen(p);
        if (n == 0) {
            td_why(why, why_len, "channels: empty channel name");
            return TD_EINVAL;
        }
        if (h->n_channels == max) {
            td_why(why, why_len, "channels: at most %d names", max);
            return TD_EINVAL;
        }
        bool ok = n <= CHANNEL_NAME_MAX;
        for (size_t i = 0; ok && i < n; i++)
            ok = channel_char(p[i]);
        if (!ok) {
            td_why(why, why_len, "channels: '%.64s' is not a channel name", p);
            return TD_EINVAL;
        }
        for (int i = 0; i < h->n_channels; i++)
            if (strcmp(h->channels[i], p) == 0) {
                td_why(why, why_len, "channels: '%s' given more than once", p);
                return TD_EINVAL;
            }
        h->channels[h->n_channels++] = p;
        if (!comma)
            return 0;
        p = comma + 1;
    }
}

int query_history(const query_t *q, api_history_req_t *h, char **names, char *why, size_t why_len)
{
    memset(h, 0, sizeof *h);
    *names = NULL;
    h->points = HISTORY_DEFAULT_POINTS;
    const char *ch = query_get(q, "channels");
    if (!ch) {
        td_why(why, why_len, "channels: required (comma-separated channel names)");
        return TD_EINVAL;
    }
    int rc = parse_time(q, "from", &h->from, why, why_len);
    if (!rc)
        rc = parse_time(q, "to", &h->to, why, why_len);
    if (rc)
        return rc;
    if (!(h->from < h->to)) {
        td_why(why, why_len, "to: must be greater than from");
        return TD_EINVAL;
    }
    const char *v;
    if ((v = query_get(q, "points"))) {
        long p;
        if (!query_parse_long(v, 1, HISTORY_MAX_POINTS, &p)) {
            td_why(why, why_len, "points: must be an integer in [1, %d]", HISTORY_MAX_POINTS);
            return TD_EINVAL;
        }
        h->points = (int)p;
    }
    /* one bucket may be narrower: there is no neighbour to share its t */
    double most = floor((h->to - h->from) / HISTORY_MIN_BUCKET_S + 1e-9);
    if (most < 1)
        most = 1;
    if (h->points > most) {
        td_why(why, why_len,
               "points: at most %.0f over %.6g s (a bucket is at least 1 ms wide), got %d", most,
               h->to - h->from, h->points);
        return TD_EINVAL;
    }
    if ((v = query_get(q, "format"))) {
        if (strcmp(v, "csv") == 0)
            h->csv = true;
        else if (strcmp(v, "json") != 0) {
            td_why(why, why_len, "format: must be json or csv");
            return TD_EINVAL;
        }
    }
    if (!(*names = strdup(ch))) {
        td_why(why, why_len, "history: out of memory");
        return TD_ENOMEM;
    }
    return split_channels(*names, h, why, why_len);
}

int query_list(const query_t *q, long *after, int *limit, char *why, size_t why_len)
{
    long a = 0, l = LIST_DEFAULT_LIMIT;
    const char *v;
    if ((v = query_get(q, "after")) && !query_parse_long(v, 0, LONG_MAX, &a)) {
        td_why(why, why_len, "after: must be an integer >= 0 (an id)");
        return TD_EINVAL;
    }
    if ((v = query_get(q, "limit")) && !query_parse_long(v, 1, LIST_MAX_LIMIT, &l)) {
        td_why(why, why_len, "limit: must be an integer in [1, %d]", LIST_MAX_LIMIT);
        return TD_EINVAL;
    }
    *after = a;
    *limit = (int)l;
    return 0;
}

void query_raw_cursor(double t, char out[RAW_CURSOR_SIZE])
{
    uint64_t bits;
    memcpy(&bits, &t, sizeof bits);
    snprintf(out, RAW_CURSOR_SIZE, "r1%016" PRIx64, bits);
}

/* A cursor of query_raw_cursor back into its time stamp. */
static bool parse_cursor(const char *s, double *t)
{
    if (strlen(s) != RAW_CURSOR_SIZE - 1 || s[0] != 'r' || s[1] != '1')
        return false;
    uint64_t bits = 0;
    for (const char *p = s + 2; *p; p++) {
        int d = (*p >= '0' && *p <= '9') ? *p - '0' : (*p >= 'a' && *p <= 'f') ? *p - 'a' + 10 : -1;
        if (d < 0)
            return false;
        bits = bits << 4 | (uint64_t)d;
    }
    memcpy(t, &bits, sizeof *t);
    return isfinite(*t);
}

int query_raw(const query_t *q, api_raw_req_t *r, char *why, size_t why_len)
{
    memset(r, 0, sizeof *r);
    r->limit = RAW_DEFAULT_LIMIT;
    const char *ch = query_get(q, "channel");
    if (!ch || !*ch) {
        td_why(why, why_len, "channel: required (one channel name)");
        return TD_EINVAL;
    }
    size_t n = strlen(ch);
    bool ok = n <= CHANNEL_NAME_MAX;
    for (size_t i = 0; ok && i < n; i++)
        ok = channel_char(ch[i]);
    if (!ok) {
        td_why(why, why_len, "channel: '%.64s' is not a channel name", ch);
        return TD_EINVAL;
    }
    r->channel = ch;
    int rc = parse_time(q, "from", &r->from, why, why_len);
    if (!rc)
        rc = parse_time(q, "to", &r->to, why, why_len);
    if (rc)
        return rc;
    if (!(r->from < r->to)) {
        td_why(why, why_len, "to: must be greater than from");
        return TD_EINVAL;
    }
    const char *v;
    if ((v = query_get(q, "limit")) && !query_parse_long(v, 1, RAW_MAX_LIMIT, &r->limit)) {
        td_why(why, why_len, "limit: must be an integer in [1, %d]", RAW_MAX_LIMIT);
        return TD_EINVAL;
    }
    r->start = r->from;
    if ((v = query_get(q, "cursor"))) {
        double t;
        if (!parse_cursor(v, &t)) {
            td_why(why, why_len, "cursor: not a cursor of this route (use next_cursor as given)");
            return TD_EINVAL;
        }
        if (!(t >= r->from && t < r->to)) {
            td_why(why, why_len, "cursor: points outside [from, to) (it belongs to another range)");
            return TD_EINVAL;
        }
        r->start = nextafter(t, INFINITY);
    }
    if ((v = query_get(q, "format"))) {
        if (strcmp(v, "csv") == 0)
            r->csv = true;
        else if (strcmp(v, "json") != 0) {
            td_why(why, why_len, "format: must be json or csv");
            return TD_EINVAL;
        }
    }
    return 0;
}
