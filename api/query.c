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
#include <time.h>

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

/* Days from 1970-01-01 to y-m-d, proleptic Gregorian (H. Hinnant,
 * "chrono-Compatible Low-Level Date Algorithms", days_from_civil). */
static long days_from_civil(long y, int m, int d)
{
    y -= m <= 2;
    long era = (y >= 0 ? y : y - 399) / 400;
    long yoe = y - era * 400;
    long doy = (153L * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
    long doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    return era * 146097 + doe - 719468;
}

static int days_in_month(long y, int m)
{
    static const int dm[12] = {31, 28, 31, 30, 31, 30, 31, 31, 30, 31, 30, 31};
    bool leap = (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
    return m == 2 && leap ? 29 : dm[m - 1];
}

/* Exactly n decimal digits at *p into *v; advances *p. */
static bool digits(const char **p, int n, int *v)
{
    int x = 0;
    for (int i = 0; i < n; i++) {
        char c = (*p)[i];
        if (c < '0' || c > '9')
            return false;
        x = x * 10 + (c - '0');
    }
    *p += n;
    *v = x;
    return true;
}

/* An RFC 3339 date-time (section 5.6) into Unix seconds. */
static int parse_rfc3339(const char *key, const char *s, double *out, char *why, size_t why_len)
{
    const char *p = s;
    int y, mo, d, h, mi, sec;
    if (!digits(&p, 4, &y) || *p++ != '-' || !digits(&p, 2, &mo) || *p++ != '-' ||
        !digits(&p, 2, &d)) {
        td_why(why, why_len, "%s: '%.40s' is not a date: want YYYY-MM-DD, as in 2026-12-16T23:00:00Z",
               key, s);
        return TD_EINVAL;
    }
    if (mo < 1 || mo > 12) {
        td_why(why, why_len, "%s: month %02d is not in 01..12", key, mo);
        return TD_EINVAL;
    }
    if (d < 1 || d > days_in_month(y, mo)) {
        td_why(why, why_len, "%s: day %02d is not in 01..%02d (%04d-%02d)", key, d,
               days_in_month(y, mo), y, mo);
        return TD_EINVAL;
    }
    if (*p == '\0') {
        td_why(why, why_len, "%s: a date needs a time and an offset: %.10sT00:00:00Z", key, s);
        return TD_EINVAL;
    }
    if (*p != 'T' && *p != 't' && *p != ' ') {
        td_why(why, why_len, "%s: want 'T' between the date and the time, got '%c'", key, *p);
        return TD_EINVAL;
    }
    p++;
    if (!digits(&p, 2, &h) || *p++ != ':' || !digits(&p, 2, &mi) || *p++ != ':' ||
        !digits(&p, 2, &sec)) {
        td_why(why, why_len, "%s: the time must be HH:MM:SS, as in 2026-12-16T23:00:00Z", key);
        return TD_EINVAL;
    }
    if (h > 23 || mi > 59 || sec > 59) {
        td_why(why, why_len, "%s: %02d:%02d:%02d is not a time of day (00:00:00..23:59:59; no "
               "leap seconds)", key, h, mi, sec);
        return TD_EINVAL;
    }
    double frac = 0;
    if (*p == '.') {
        p++;
        int n = 0;
        double scale = 0.1;
        for (; *p >= '0' && *p <= '9'; p++, n++, scale /= 10)
            frac += (*p - '0') * scale;
        if (n == 0 || n > 9) {
            td_why(why, why_len, "%s: a fraction of a second needs 1 to 9 digits after '.'", key);
            return TD_EINVAL;
        }
    }
    long off = 0; /* seconds east of UTC */
    if (*p == 'Z' || *p == 'z') {
        p++;
    } else if (*p == '+' || *p == '-') {
        int sign = *p++ == '-' ? -1 : 1, oh, om;
        if (!digits(&p, 2, &oh) || *p++ != ':' || !digits(&p, 2, &om) || oh > 23 || om > 59) {
            td_why(why, why_len, "%s: the offset must be Z or +HH:MM / -HH:MM (00..23, 00..59)",
                   key);
            return TD_EINVAL;
        }
        off = sign * (oh * 3600L + om * 60L);
    } else if (*p == ' ') {
        td_why(why, why_len,
               "%s: a blank where the offset should be: write '+' as %%2B in a URL "
               "(2026-12-16T23:00:00%%2B01:00)", key);
        return TD_EINVAL;
    } else {
        td_why(why, why_len, "%s: the time needs an offset: Z (UTC) or +HH:MM", key);
        return TD_EINVAL;
    }
    if (*p) {
        td_why(why, why_len, "%s: unexpected '%.20s' after the time", key, p);
        return TD_EINVAL;
    }
    *out = (double)(days_from_civil(y, mo, d) * 86400L + h * 3600L + mi * 60L + sec - off) + frac;
    return 0;
}

/* "now", "now-1h", "now+30s": now plus or minus an amount of s, m, h or d. */
static int parse_relative(const char *key, const char *s, double now, double *out, char *why,
                          size_t why_len)
{
    const char *p = s + 3;
    if (*p == '\0') {
        *out = now;
        return 0;
    }
    if (*p == ' ') {
        td_why(why, why_len, "%s: a blank after 'now': write '+' as %%2B in a URL (now%%2B1h)", key);
        return TD_EINVAL;
    }
    if (*p != '-' && *p != '+') {
        td_why(why, why_len, "%s: want now, now-N[smhd] or now+N[smhd], got '%.40s'", key, s);
        return TD_EINVAL;
    }
    double sign = *p++ == '-' ? -1 : 1;
    const char *num = p;
    while ((*p >= '0' && *p <= '9') || *p == '.')
        p++;
    char amount[32];
    size_t n = (size_t)(p - num);
    double v = 0;
    bool ok = n > 0 && n < sizeof amount && num[0] != '.';
    if (ok) {
        memcpy(amount, num, n);
        amount[n] = '\0';
        ok = query_parse_number(amount, &v) && strchr(amount, '.') == strrchr(amount, '.');
    }
    if (!ok) {
        td_why(why, why_len, "%s: want an amount after 'now%c', as in now-15m, got '%.40s'", key,
               sign < 0 ? '-' : '+', s);
        return TD_EINVAL;
    }
    double unit = *p == 's' ? 1 : *p == 'm' ? 60 : *p == 'h' ? 3600 : *p == 'd' ? 86400 : 0;
    if (unit == 0 || p[1] != '\0') {
        td_why(why, why_len, "%s: the unit after %s must be one of s, m, h, d, got '%.20s'", key,
               amount, p);
        return TD_EINVAL;
    }
    *out = now + sign * v * unit;
    return 0;
}

int query_parse_time(const char *key, const char *s, double now, double *out, char *why,
                     size_t why_len)
{
    if (!s || !*s) {
        td_why(why, why_len, "%s: empty (want Unix seconds, an RFC 3339 time or now-1h)", key);
        return TD_EINVAL;
    }
    int rc = 0;
    size_t n = strlen(s);
    if (strncmp(s, "now", 3) == 0)
        rc = parse_relative(key, s, now, out, why, why_len);
    else if (n >= 5 && s[4] == '-' && s[0] >= '0' && s[0] <= '9')
        rc = parse_rfc3339(key, s, out, why, why_len);
    else if (!query_parse_number(s, out)) {
        td_why(why, why_len,
               "%s: '%.40s' is not a time (want Unix seconds, an RFC 3339 time such as "
               "2026-12-16T23:00:00Z, or now-1h)", key, s);
        rc = TD_EINVAL;
    }
    if (rc)
        return rc;
    if (!(*out >= HISTORY_T_MIN && *out <= HISTORY_T_MAX)) {
        td_why(why, why_len, "%s: must be in [%.0f, %.0f] (Unix seconds, 1970 to 2200), got %.6g",
               key, HISTORY_T_MIN, HISTORY_T_MAX, *out);
        return TD_EINVAL;
    }
    return 0;
}

static double wall_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* A time parameter: required, in any form query_parse_time reads. */
static int parse_time(const query_t *q, const char *key, double *out, char *why, size_t why_len)
{
    const char *v = query_get(q, key);
    if (!v) {
        td_why(why, why_len, "%s: required (Unix seconds, an RFC 3339 time or now-1h)", key);
        return TD_EINVAL;
    }
    return query_parse_time(key, v, q->now != 0 ? q->now : wall_now(), out, why, why_len);
}

/* from and to (required, from < to) and points (optional, [1,
 * HISTORY_MAX_POINTS]; *points untouched when absent): the time range both
 * history routes share. */
static int parse_range(const query_t *q, double *from, double *to, int *points, char *why,
                       size_t why_len)
{
    int rc = parse_time(q, "from", from, why, why_len);
    if (!rc)
        rc = parse_time(q, "to", to, why, why_len);
    if (rc)
        return rc;
    if (!(*from < *to)) {
        td_why(why, why_len, "to: must be greater than from");
        return TD_EINVAL;
    }
    const char *v = query_get(q, "points");
    if (v) {
        long p;
        if (!query_parse_long(v, 1, HISTORY_MAX_POINTS, &p)) {
            td_why(why, why_len, "points: must be an integer in [1, %d]", HISTORY_MAX_POINTS);
            return TD_EINVAL;
        }
        *points = (int)p;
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
    int rc = parse_range(q, &h->from, &h->to, &h->points, why, why_len);
    if (rc)
        return rc;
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
    const char *v;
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

int query_cm_history(const query_t *q, const char *name_key, api_cm_history_req_t *h, char *why,
                     size_t why_len)
{
    memset(h, 0, sizeof *h);
    h->points = HISTORY_DEFAULT_POINTS;
    int rc = parse_range(q, &h->from, &h->to, &h->points, why, why_len);
    if (rc)
        return rc;
    h->name = query_get(q, name_key);
    if (h->name && !h->name[0]) {
        td_why(why, why_len, "%s: empty", name_key);
        return TD_EINVAL;
    }
    return 0;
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

static bool kind_char(char c)
{
    return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '.' || c == '-';
}

/* Splits the comma-separated kinds in list (modified) into e. */
static int split_kinds(char *list, api_events_req_t *e, char *why, size_t why_len)
{
    for (char *p = list;;) {
        char *comma = strchr(p, ',');
        if (comma)
            *comma = '\0';
        size_t n = strlen(p);
        bool ok = n >= 1 && n <= EVENT_KIND_MAX;
        for (size_t i = 0; ok && i < n; i++)
            ok = kind_char(p[i]);
        if (!ok) {
            td_why(why, why_len, "kind: '%.64s' is not an event kind (letters, digits, _ . -)", p);
            return TD_EINVAL;
        }
        if (e->n_kinds == API_EVENT_KINDS) {
            td_why(why, why_len, "kind: at most %d kinds", API_EVENT_KINDS);
            return TD_EINVAL;
        }
        e->kinds[e->n_kinds++] = p;
        if (!comma)
            return 0;
        p = comma + 1;
    }
}

int query_events(const query_t *q, api_events_req_t *e, char **kinds, char *why, size_t why_len)
{
    memset(e, 0, sizeof *e);
    *kinds = NULL;
    e->from = -INFINITY;
    e->to = INFINITY;
    long after = 0, before = 0, limit = LIST_DEFAULT_LIMIT;
    const char *v;
    if ((v = query_get(q, "after")) && !query_parse_long(v, 0, LONG_MAX, &after)) {
        td_why(why, why_len, "after: must be an integer >= 0 (an id)");
        return TD_EINVAL;
    }
    if ((v = query_get(q, "before")) && !query_parse_long(v, 1, LONG_MAX, &before)) {
        td_why(why, why_len, "before: must be an integer >= 1 (an id)");
        return TD_EINVAL;
    }
    if ((v = query_get(q, "limit")) && !query_parse_long(v, 1, LIST_MAX_LIMIT, &limit)) {
        td_why(why, why_len, "limit: must be an integer in [1, %d]", LIST_MAX_LIMIT);
        return TD_EINVAL;
    }
    int rc;
    if (query_get(q, "from") && (rc = parse_time(q, "from", &e->from, why, why_len)))
        return rc;
    if (query_get(q, "to") && (rc = parse_time(q, "to", &e->to, why, why_len)))
        return rc;
    if (!(e->from < e->to)) {
        td_why(why, why_len, "to: must be greater than from");
        return TD_EINVAL;
    }
    if (before && !(after < before - 1)) {
        td_why(why, why_len, "before: must be greater than after + 1 (no id lies between them)");
        return TD_EINVAL;
    }
    e->after = after;
    e->before = before;
    e->limit = (int)limit;
    e->newest_first = !(query_get(q, "after") && !query_get(q, "before"));
    if ((v = query_get(q, "order"))) {
        if (strcmp(v, "asc") == 0)
            e->newest_first = false;
        else if (strcmp(v, "desc") == 0)
            e->newest_first = true;
        else {
            td_why(why, why_len, "order: must be asc (oldest first) or desc (newest first)");
            return TD_EINVAL;
        }
    }
    if (!(v = query_get(q, "kind")))
        return 0;
    if (!(*kinds = strdup(v))) {
        td_why(why, why_len, "events: out of memory");
        return TD_ENOMEM;
    }
    return split_kinds(*kinds, e, why, why_len);
}

/* Unix s as 20261216T230000Z (UTC, whole seconds). */
static void utc_stamp(double t, char *out, size_t len)
{
    time_t tt = (time_t)floor(t);
    struct tm tm;
    if (!gmtime_r(&tt, &tm) || !strftime(out, len, "%Y%m%dT%H%M%SZ", &tm))
        snprintf(out, len, "%.0f", floor(t));
}

void query_history_filename(const api_history_req_t *h, char *out, size_t len)
{
    char a[32], b[32];
    utc_stamp(h->from, a, sizeof a);
    utc_stamp(h->to, b, sizeof b);
    snprintf(out, len, "torsiond-history-%s-%s.csv", a, b);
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
