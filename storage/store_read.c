/* Readers of the store (storage/store.h): read-only connections, history
 * in buckets from the finest tier that covers the range, raw samples, the
 * events and the audit rows. */
#include "storage/internal.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

enum {
    R_RAW,
    R_1S,
    R_1M,
    R_FIRST_RAW,
    R_FIRST_1S,
    R_FIRST_1M,
    R_EVENTS,
    R_AUDIT,
    R_EVENTS_ASC,
    R_EVENTS_DESC,
    R_N_STMT
};

static const char *const reader_sql[R_N_STMT] = {
    [R_RAW] = "SELECT t0, n, off, data FROM raw WHERE channel = ?1 AND t0 > ?2 AND t0 < ?3 "
              "ORDER BY t0",
    [R_1S] = "SELECT t, count, min, max, sum, sumsq FROM rollup_1s "
             "WHERE channel = ?1 AND t >= ?2 AND t < ?3 ORDER BY t",
    [R_1M] = "SELECT t, count, min, max, sum, sumsq FROM rollup_1m "
             "WHERE channel = ?1 AND t >= ?2 AND t < ?3 ORDER BY t",
    [R_FIRST_RAW] = "SELECT t0 FROM raw WHERE channel = ?1 ORDER BY t0 LIMIT 1",
    [R_FIRST_1S] = "SELECT t FROM rollup_1s WHERE channel = ?1 ORDER BY t LIMIT 1",
    [R_FIRST_1M] = "SELECT t FROM rollup_1m WHERE channel = ?1 ORDER BY t LIMIT 1",
    [R_EVENTS] = "SELECT id, t, kind, message FROM events WHERE id > ?1 ORDER BY id LIMIT ?2",
    [R_AUDIT] = "SELECT id, t, client, token, field, old, new FROM audit WHERE id > ?1 "
                "ORDER BY id LIMIT ?2",
/* ids in (?1, ?2), times in [?3, ?4), kind one of ?5..?12 unless ?5 is NULL */
#define EVENTS_WHERE                                                                               \
    "SELECT id, t, kind, message FROM events WHERE id > ?1 AND id < ?2 AND t >= ?3 AND t < ?4 "    \
    "AND (?5 IS NULL OR kind IN (?5, ?6, ?7, ?8, ?9, ?10, ?11, ?12)) "
    [R_EVENTS_ASC] = EVENTS_WHERE "ORDER BY id LIMIT ?13",
    [R_EVENTS_DESC] = EVENTS_WHERE "ORDER BY id DESC LIMIT ?13",
#undef EVENTS_WHERE
};

struct store_reader {
    sqlite3 *db;
    sqlite3_stmt *st[R_N_STMT];
    sqlite3_stmt *cm[CM_R_N]; /* store_cm.c's, prepared at first use */
    double rate; /* Hz */
    int nch;
    char names[STORE_MAX_CHANNELS][STORE_NAME_MAX];
    float *dec; /* decoded chunk */
    int dec_cap;
    store_reader_stats_t stats; /* what was skipped */
};

void store_reader_stats(const store_reader_t *r, store_reader_stats_t *st)
{
    if (!st)
        return;
    memset(st, 0, sizeof *st);
    if (r)
        *st = r->stats;
}

/* Counts a skipped chunk or rollup row and remembers it. */
static void skipped(store_reader_t *r, bool chunk, int ch, double t, const char *what)
{
    if (chunk)
        r->stats.bad_chunks++;
    else
        r->stats.bad_rows++;
    snprintf(r->stats.last_bad, sizeof r->stats.last_bad, "%s %s/%.0f: %s",
             chunk ? "chunk" : "rollup row", r->names[ch], t, what);
}

sqlite3 *reader_db(store_reader_t *r)
{
    return r->db;
}

sqlite3_stmt **reader_cm_st(store_reader_t *r)
{
    return r->cm;
}

void store_reader_close(store_reader_t *r)
{
    if (!r)
        return;
    finalize_all(r->st, R_N_STMT);
    finalize_all(r->cm, CM_R_N);
    sqlite3_close(r->db);
    free(r->dec);
    free(r);
}

store_reader_t *store_reader_open(const char *path, char *why, size_t why_len)
{
    if (!path || !path[0]) {
        td_why(why, why_len, "path: empty");
        return NULL;
    }
    store_reader_t *r = calloc(1, sizeof *r);
    if (!r) {
        td_why(why, why_len, "reader: out of memory");
        return NULL;
    }
    char what[320];
    snprintf(what, sizeof what, "open %s", path);
    int rc = sqlite3_open_v2(path, &r->db, SQLITE_OPEN_READONLY | SQLITE_OPEN_NOMUTEX, NULL);
    if (rc != SQLITE_OK) {
        sql_fail(r->db, rc, what, why, why_len);
        goto out_close;
    }
    sqlite3_busy_timeout(r->db, BUSY_TIMEOUT_MS);
    char v[64];
    rc = meta_get(r->db, "schema_version", v, sizeof v);
    if (rc != SQLITE_OK) {
        sql_fail(r->db, rc, what, why, why_len);
        goto out_close;
    }
    if (!version_readable(path, v, why, why_len)) /* the queries read 1 to 3 alike */
        goto out_close;
    rc = meta_get(r->db, "rate_hz", v, sizeof v);
    r->rate = strtod(v, NULL);
    if (rc != SQLITE_OK || !(r->rate > 0)) {
        td_why(why, why_len, "%s: meta rate_hz missing or bad", what);
        goto out_close;
    }
    sqlite3_stmt *st = NULL;
    rc = sqlite3_prepare_v2(r->db, "SELECT id, name FROM channels ORDER BY id", -1, &st, NULL);
    while (st && (rc = sqlite3_step(st)) == SQLITE_ROW) {
        const char *name = (const char *)sqlite3_column_text(st, 1);
        if (r->nch >= STORE_MAX_CHANNELS || sqlite3_column_int(st, 0) != r->nch || !name) {
            rc = SQLITE_CORRUPT;
            break;
        }
        snprintf(r->names[r->nch++], STORE_NAME_MAX, "%s", name);
    }
    sqlite3_finalize(st);
    if (rc != SQLITE_DONE) {
        sql_fail(r->db, rc, "channels", why, why_len);
        goto out_close;
    }
    for (int i = 0; i < R_N_STMT; i++) {
        rc = sqlite3_prepare_v2(r->db, reader_sql[i], -1, &r->st[i], NULL);
        if (rc != SQLITE_OK) {
            sql_fail(r->db, rc, reader_sql[i], why, why_len);
            goto out_close;
        }
    }
    return r;

out_close:
    store_reader_close(r);
    return NULL;
}

static int channel_id(const store_reader_t *r, const char *name)
{
    for (int c = 0; name && c < r->nch; c++)
        if (!strcmp(r->names[c], name))
            return c;
    return -1;
}

/* Common argument checks of the range queries: 0 or TD_EINVAL with why. */
static int check_range(const store_reader_t *r, const char *channel, double from, double to,
                       int *ch, char *why, size_t why_len)
{
    if (!r) {
        td_why(why, why_len, "reader: NULL");
        return TD_EINVAL;
    }
    *ch = channel_id(r, channel);
    if (*ch < 0) {
        td_why(why, why_len, "channel: unknown \"%s\"", channel ? channel : "(null)");
        return TD_EINVAL;
    }
    if (!isfinite(from) || !isfinite(to)) {
        td_why(why, why_len, "from, to: must be finite Unix seconds");
        return TD_EINVAL;
    }
    if (!(from < to)) {
        td_why(why, why_len, "from: must be < to");
        return TD_EINVAL;
    }
    return 0;
}

static int ensure_dec(store_reader_t *r, int n)
{
    if (n <= r->dec_cap)
        return 0;
    float *p = realloc(r->dec, (size_t)n * sizeof *p);
    if (!p)
        return TD_ENOMEM;
    r->dec = p;
    r->dec_cap = n;
    return 0;
}

/* Calls fn(ctx, t, v) for every non-NaN raw sample of channel ch in
 * [from, to), oldest first, until fn returns false. 0 or a td_err code. */
typedef bool (*sample_fn)(void *ctx, double t, double v);

static int scan_raw(store_reader_t *r, int ch, double from, double to, sample_fn fn, void *ctx,
                    char *why, size_t why_len)
{
    sqlite3_stmt *st = r->st[R_RAW];
    sqlite3_bind_int(st, 1, ch);
    sqlite3_bind_double(st, 2, floor(from) - 4); /* a chunk spans less than 3 s */
    sqlite3_bind_double(st, 3, to);
    int rc, err = 0;
    bool more = true;
    while (more && (rc = sqlite3_step(st)) == SQLITE_ROW) {
        double t0 = (double)sqlite3_column_int64(st, 0);
        int n = sqlite3_column_int(st, 1);
        double off = sqlite3_column_double(st, 2);
        const void *blob = sqlite3_column_blob(st, 3);
        size_t len = (size_t)sqlite3_column_bytes(st, 3);
        if (n >= 1 && t0 + off + (n - 1) / r->rate < from)
            continue; /* ends before the range: not decoded */
        if (n < 1 || n > CHUNK_N_MAX || !blob || !isfinite(off)) {
            skipped(r, true, ch, t0, "bad header");
            continue;
        }
        if ((err = ensure_dec(r, n)) != 0) {
            td_why(why, why_len, "raw: chunk %s/%.0f is too large for memory", r->names[ch], t0);
            break;
        }
        if (codec_decode(blob, len, n, r->dec) != 0) {
            skipped(r, true, ch, t0, "malformed");
            continue; /* the rest of the range is still answered */
        }
        for (int i = 0; i < n; i++) {
            double t = t0 + off + i / r->rate;
            if (t < from)
                continue;
            if (t >= to) {
                more = false;
                break;
            }
            if (isnan(r->dec[i]))
                continue;
            if (!fn(ctx, t, r->dec[i])) {
                more = false;
                break;
            }
        }
    }
    if (!err && more && rc != SQLITE_DONE)
        err = sql_fail(r->db, rc, "raw", why, why_len);
    sqlite3_reset(st);
    return err;
}

typedef struct {
    long max, n;
    double *t, *v;
} raw_ctx_t;

static bool raw_collect(void *ctx, double t, double v)
{
    raw_ctx_t *c = ctx;
    if (c->n >= c->max)
        return false;
    c->t[c->n] = t;
    c->v[c->n] = v;
    c->n++;
    return c->n < c->max;
}

long store_raw(store_reader_t *r, const char *channel, double from, double to, long max, double *t,
               double *v, char *why, size_t why_len)
{
    int ch;
    int err = check_range(r, channel, from, to, &ch, why, why_len);
    if (err)
        return err;
    if (max < 0 || (max > 0 && (!t || !v))) {
        td_why(why, why_len, "max: must be >= 0 with t and v for max samples");
        return TD_EINVAL;
    }
    if (max == 0)
        return 0;
    raw_ctx_t c = {max, 0, t, v};
    err = scan_raw(r, ch, from, to, raw_collect, &c, why, why_len);
    return err ? err : c.n;
}

/* Buckets accumulate sum in .mean and sum of squares in .rms until finish_buckets. */
typedef struct {
    store_bucket_t *out;
    int points;
    double from, w;
} bucket_ctx_t;

static inline void bucket_add(bucket_ctx_t *b, double t, long count, double mn, double mx,
                              double sum, double sumsq)
{
    long i = (long)((t - b->from) / b->w);
    if (i < 0)
        return;
    if (i >= b->points)
        i = b->points - 1;
    store_bucket_t *o = &b->out[i];
    o->count += count;
    o->min = mn < o->min ? mn : o->min;
    o->max = mx > o->max ? mx : o->max;
    o->mean += sum;
    o->rms += sumsq;
}

static bool bucket_sample(void *ctx, double t, double v)
{
    if (isfinite(v))
        bucket_add(ctx, t, 1, v, v, v, v * v);
    return true;
}

static int rollup_buckets(store_reader_t *r, sqlite3_stmt *st, int ch, bucket_ctx_t *b, double to,
                          char *why, size_t why_len)
{
    sqlite3_bind_int(st, 1, ch);
    sqlite3_bind_double(st, 2, b->from);
    sqlite3_bind_double(st, 3, to);
    int rc;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
        double t = (double)sqlite3_column_int64(st, 0);
        long long count = sqlite3_column_int64(st, 1);
        double mn = sqlite3_column_double(st, 2), mx = sqlite3_column_double(st, 3);
        double sum = sqlite3_column_double(st, 4), sumsq = sqlite3_column_double(st, 5);
        if (count < 1 || !(mn <= mx) || !isfinite(sum) || !(sumsq >= 0)) {
            skipped(r, false, ch, t, "impossible values");
            continue;
        }
        bucket_add(b, t, (long)count, mn, mx, sum, sumsq);
    }
    sqlite3_reset(st);
    return rc == SQLITE_DONE ? 0 : sql_fail(r->db, rc, "rollup", why, why_len);
}

/* Start of the oldest row of a tier for channel ch, +inf when it has none. */
static double tier_first(store_reader_t *r, int tier, int ch)
{
    sqlite3_stmt *st = r->st[R_FIRST_RAW + tier];
    sqlite3_bind_int(st, 1, ch);
    double t = sqlite3_step(st) == SQLITE_ROW ? (double)sqlite3_column_int64(st, 0) : INFINITY;
    sqlite3_reset(st);
    return t;
}

int store_history(store_reader_t *r, const char *channel, double from, double to, int points,
                  store_bucket_t *out, store_tier_t *tier, char *why, size_t why_len)
{
    int ch;
    int err = check_range(r, channel, from, to, &ch, why, why_len);
    if (err)
        return err;
    if (points < 1 || points > POINTS_MAX) {
        td_why(why, why_len, "points: must be in [1, %d]", POINTS_MAX);
        return TD_EINVAL;
    }
    if (!out) {
        td_why(why, why_len, "out: NULL");
        return TD_EINVAL;
    }
    static const double res[3] = {0, 1, 60}; /* s per row of each tier */
    double w = (to - from) / points;
    int k = w < 1 ? STORE_TIER_RAW : (w < 60 ? STORE_TIER_1S : STORE_TIER_1M);
    /* a finer tier cut by its retention gives way to a coarser one that reaches further back */
    double first = tier_first(r, k, ch);
    while (k < STORE_TIER_1M && first > from) {
        double coarser = tier_first(r, k + 1, ch);
        if (!(coarser + res[k + 1] <= first))
            break;
        k++;
        first = coarser;
    }
    for (int i = 0; i < points; i++)
        out[i] = (store_bucket_t){from + i * w, 0, INFINITY, -INFINITY, 0, 0};
    bucket_ctx_t b = {out, points, from, w};
    if (k == STORE_TIER_RAW)
        err = scan_raw(r, ch, from, to, bucket_sample, &b, why, why_len);
    else
        err = rollup_buckets(r, r->st[k == STORE_TIER_1S ? R_1S : R_1M], ch, &b, to, why, why_len);
    if (err)
        return err;
    for (int i = 0; i < points; i++) {
        store_bucket_t *o = &out[i];
        if (o->count > 0) {
            o->mean /= (double)o->count;
            o->rms = sqrt(o->rms / (double)o->count);
        } else
            o->min = o->max = o->mean = o->rms = NAN;
    }
    if (tier)
        *tier = (store_tier_t)k;
    return 0;
}

/* Steps an events or audit statement bound to (after_id, max) and hands each
 * row's id, time and n text columns to emit. Rows or a negative code. */
static int scan_rows(store_reader_t *r, int which, long after_id, int max, int n,
                     int (*emit)(void *ctx, long id, double t, const char *const *texts), void *ctx,
                     char *why, size_t why_len)
{
    if (!r || max < 0) {
        td_why(why, why_len, "%s", !r ? "reader: NULL" : "max: must be >= 0");
        return TD_EINVAL;
    }
    sqlite3_stmt *st = r->st[which];
    sqlite3_bind_int64(st, 1, after_id);
    sqlite3_bind_int(st, 2, max);
    int rc, rows = 0;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
        const char *texts[5] = {NULL, NULL, NULL, NULL, NULL};
        for (int c = 0; c < n; c++)
            texts[c] = (const char *)sqlite3_column_text(st, 2 + c);
        rows++;
        if (emit(ctx, sqlite3_column_int64(st, 0), sqlite3_column_double(st, 1), texts))
            break;
    }
    int err = rc == SQLITE_ROW || rc == SQLITE_DONE ? 0 : sql_fail(r->db, rc, "rows", why, why_len);
    sqlite3_reset(st);
    return err ? err : rows;
}

typedef struct {
    store_event_fn fn;
    store_audit_fn afn;
    void *ctx;
} rows_ctx_t;

static int emit_event(void *ctx, long id, double t, const char *const *x)
{
    rows_ctx_t *c = ctx;
    store_event_t e = {id, t, x[0], x[1]};
    return c->fn(c->ctx, &e);
}

static int emit_audit(void *ctx, long id, double t, const char *const *x)
{
    rows_ctx_t *c = ctx;
    store_audit_t a = {id, t, x[0], x[1], x[2], x[3], x[4]};
    return c->afn(c->ctx, &a);
}

int store_events(store_reader_t *r, long after_id, int max, store_event_fn fn, void *ctx, char *why,
                 size_t why_len)
{
    rows_ctx_t c = {.fn = fn, .ctx = ctx};
    return scan_rows(r, R_EVENTS, after_id, max, 2, emit_event, &c, why, why_len);
}

int store_audits(store_reader_t *r, long after_id, int max, store_audit_fn fn, void *ctx, char *why,
                 size_t why_len)
{
    rows_ctx_t c = {.afn = fn, .ctx = ctx};
    return scan_rows(r, R_AUDIT, after_id, max, 5, emit_audit, &c, why, why_len);
}

int store_events_find(store_reader_t *r, const store_events_query_t *q, store_event_fn fn,
                      void *ctx, char *why, size_t why_len)
{
    if (!r || !q || q->max < 0 || q->n_kinds < 0 || q->n_kinds > STORE_EVENT_KINDS ||
        (q->n_kinds > 0 && !q->kinds)) {
        td_why(why, why_len, "%s",
               !r || !q ? "events: NULL reader or query"
                        : (q->max < 0 ? "max: must be >= 0" : "kinds: at most 8, not NULL"));
        return TD_EINVAL;
    }
    sqlite3_stmt *st = r->st[q->newest_first ? R_EVENTS_DESC : R_EVENTS_ASC];
    sqlite3_clear_bindings(st); /* unused kind slots read NULL */
    sqlite3_bind_int64(st, 1, q->after_id);
    sqlite3_bind_int64(st, 2, q->before_id > 0 ? q->before_id : INT64_MAX);
    /* open ends as the largest finite doubles: every stored t compares inside */
    sqlite3_bind_double(st, 3, isfinite(q->from) ? q->from : -DBL_MAX);
    sqlite3_bind_double(st, 4, isfinite(q->to) ? q->to : DBL_MAX);
    for (int i = 0; i < q->n_kinds; i++)
        sqlite3_bind_text(st, 5 + i, q->kinds[i], -1, SQLITE_STATIC);
    sqlite3_bind_int(st, 13, q->max);
    int rc, rows = 0;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
        store_event_t e = {sqlite3_column_int64(st, 0), sqlite3_column_double(st, 1),
                           (const char *)sqlite3_column_text(st, 2),
                           (const char *)sqlite3_column_text(st, 3)};
        rows++;
        if (fn(ctx, &e))
            break;
    }
    int err =
        rc == SQLITE_ROW || rc == SQLITE_DONE ? 0 : sql_fail(r->db, rc, "events", why, why_len);
    sqlite3_reset(st);
    sqlite3_clear_bindings(st); /* the kinds were the caller's */
    return err ? err : rows;
}
