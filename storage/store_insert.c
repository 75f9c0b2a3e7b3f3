/* store_insert (storage/store.h): samples of any channels in any order at
 * their own time stamps, into the raw slots round(t * rate) (chunk offset
 * 0), all or nothing, with duplicates accepted once and conflicts refused.
 * The newest seconds of each channel are kept in memory and written at each
 * commit with their 1 s rows; a sample for an older second reads, merges and
 * rewrites its row. Rules and costs: docs/storage.md, "Inserting samples". */
#include "storage/internal.h"

#include <float.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

#define K STORE_INSERT_OPEN_S
/* seconds before the file's newest that store_insert reads at its first call
 * to know each channel's newest row (a chunk spans less than 3 s) */
#define RECENT_S (K + 3)
#define SLOT_MAX 9e15 /* slots stay exact integers in a double */

enum { INS_NEW = 0, INS_DUP = 1 };

static inline uint32_t bits_of(float f)
{
    uint32_t b;
    memcpy(&b, &f, sizeof b);
    return b;
}

static inline bool empty_slot(float f)
{
    return isnan(f);
}

static void fill_nan(float *x, int n)
{
    float nan = codec_float_from_bits(CODEC_NAN_BITS);
    for (int i = 0; i < n; i++)
        x[i] = nan;
}

void ins_free(ins_t *in)
{
    if (!in)
        return;
    if (in->ch)
        for (int c = 0; c < in->nch; c++) {
            ins_chan_t *ch = &in->ch[c];
            for (int k = 0; k < K; k++)
                free(ch->sec[k].enc.buf);
            free(ch->buf);
        }
    free(in->ch);
    free(in->late);
    free(in->late_enc.buf);
    free(in->cmp);
    free(in->slot);
    free(in->disp);
    free(in->keys);
    free(in->minutes);
    free(in);
}

/* Each channel's newest row, from the rows of the file's newest seconds:
 * bounded work at the first store_insert (see NEWEST_ROWS_SQL in schema.c).
 * A channel without a row there has none newer than RECENT_S before the
 * file's newest second, and that bound is what it gets. SQLite code. */
static int find_newest(store_t *s)
{
    ins_t *in = s->ins;
    sqlite3_stmt *st = s->st[W_NEWEST_SEC];
    int64_t g = -1;
    int rc = sqlite3_step(st);
    if (rc == SQLITE_ROW && sqlite3_column_type(st, 0) != SQLITE_NULL)
        g = sqlite3_column_int64(st, 0);
    sqlite3_reset(st);
    if (rc != SQLITE_ROW)
        return rc;
    for (int c = 0; c < s->nch; c++) {
        ins_chan_t *ch = &in->ch[c];
        ch->newest = g - RECENT_S - 1 >= 0 ? g - RECENT_S - 1 : -1;
        ch->last_slot = g >= 0 ? (int64_t)(g - RECENT_S + 3) * in->rate : -1;
    }
    if (g < 0)
        return SQLITE_OK;
    bool seen[STORE_MAX_CHANNELS] = {false};
    st = s->st[W_RECENT_ROWS];
    sqlite3_bind_int64(st, 1, g - RECENT_S);
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
        int c = sqlite3_column_int(st, 0), n = sqlite3_column_int(st, 3);
        if (c < 0 || c >= s->nch)
            continue;
        int64_t t0 = sqlite3_column_int64(st, 1);
        double off = sqlite3_column_double(st, 2);
        /* the row's last slot; a row of another grid (store_append's) is rounded up */
        double end = n >= 1 && isfinite(off)
                         ? ceil(((double)t0 + off + (n - 1) / s->rate) * s->rate)
                         : (double)(t0 + 3) * in->rate;
        ins_chan_t *ch = &in->ch[c];
        if (!seen[c]) {
            ch->newest = t0;
            ch->last_slot = (int64_t)end;
            seen[c] = true;
        } else {
            ch->newest = t0 > ch->newest ? t0 : ch->newest;
            ch->last_slot = (int64_t)end > ch->last_slot ? (int64_t)end : ch->last_slot;
        }
    }
    sqlite3_reset(st);
    return rc == SQLITE_DONE ? SQLITE_OK : rc;
}

/* The state at the first store_insert. 0 or a code with why. */
static int ins_init(store_t *s, char *why, size_t why_len)
{
    if (s->ins)
        return 0;
    if (s->mode == STORE_MODE_APPEND) {
        td_why(why, why_len,
               "store_insert: this store took store_append's frames since it was opened (a store "
               "takes one or the other); nothing of the batch was stored");
        return TD_ENOTSUP;
    }
    if (s->rate != floor(s->rate) || s->rate < 1) {
        td_why(why, why_len, "store_insert: rate_hz %g is not a whole number of Hz", s->rate);
        return TD_ENOTSUP;
    }
    ins_t *in = calloc(1, sizeof *in);
    if (!in)
        goto out_nomem;
    in->rate = (int)s->rate;
    in->late_sec = -1;
    in->ch = calloc((size_t)s->nch, sizeof *in->ch);
    in->late = malloc(sizeof *in->late * (size_t)in->rate);
    in->late_enc.buf = malloc(codec_bound(in->rate));
    in->cmp = malloc(sizeof *in->cmp * (size_t)in->rate);
    if (!in->ch || !in->late || !in->late_enc.buf || !in->cmp)
        goto out_free;
    in->nch = s->nch;
    for (int c = 0; c < s->nch; c++) {
        ins_chan_t *ch = &in->ch[c];
        ch->marked = -1;
        for (int k = 0; k < K; k++)
            ch->sec[k].sec = -1;
    }
    s->ins = in;
    int rc = find_newest(s);
    if (rc != SQLITE_OK) {
        s->ins = NULL;
        ins_free(in);
        return sql_fail(s->db, rc, "store_insert: the file's newest rows", why, why_len);
    }
    s->mode = STORE_MODE_INSERT;
    return 0;

out_free:
    ins_free(in);
out_nomem:
    td_why(why, why_len, "store_insert: out of memory");
    return TD_ENOMEM;
}

/* The open seconds' buffers of channel c, allocated at its first sample. */
static bool chan_alloc(ins_t *in, ins_chan_t *ch)
{
    if (ch->buf)
        return true;
    float *b = malloc(sizeof *b * (size_t)K * (size_t)in->rate);
    if (!b)
        return false;
    for (int k = 0; k < K; k++) {
        if (!(ch->sec[k].enc.buf = malloc(codec_bound(in->rate)))) {
            for (int j = 0; j < k; j++) {
                free(ch->sec[j].enc.buf);
                ch->sec[j].enc.buf = NULL;
            }
            free(b);
            return false;
        }
        ch->sec[k].x = b + (size_t)k * (size_t)in->rate;
    }
    ch->buf = b;
    return true;
}

/* Grows the per-sample scratch to n. */
static bool scratch(ins_t *in, size_t n)
{
    if (n <= in->cap)
        return true;
    size_t cap = in->cap ? in->cap : 4096;
    while (cap < n)
        cap *= 2;
    int64_t *slot = realloc(in->slot, sizeof *slot * cap);
    if (slot)
        in->slot = slot;
    uint8_t *disp = realloc(in->disp, cap);
    if (disp)
        in->disp = disp;
    ins_key_t *keys = realloc(in->keys, sizeof *keys * cap);
    if (keys)
        in->keys = keys;
    if (!slot || !disp || !keys)
        return false;
    in->cap = cap;
    return true;
}

static ins_sec_t *find_open(ins_chan_t *ch, int64_t sec)
{
    for (int k = 0; k < K; k++)
        if (ch->sec[k].sec == sec)
            return &ch->sec[k];
    return NULL;
}

typedef enum { ROW_NONE, ROW_OK, ROW_FOREIGN } row_kind_t;

/* Reads the file's row (c, sec) into x[rate] (NaN-padded; *n its slots, 0
 * when none). A row on another time grid (store_append's, off != 0 or more
 * slots than a second) is ROW_FOREIGN with its off and n; a row that does not
 * decode is read as empty (the new samples replace it, as store_append does;
 * readers skip it anyway). SQLite code. */
static int read_row(store_t *s, int c, int64_t sec, float *x, int *n, row_kind_t *kind,
                    double *off_out)
{
    ins_t *in = s->ins;
    sqlite3_stmt *st = s->st[W_GET_CHUNK];
    sqlite3_bind_int(st, 1, c);
    sqlite3_bind_int64(st, 2, sec);
    int rc = sqlite3_step(st);
    *n = 0;
    *kind = ROW_NONE;
    fill_nan(x, in->rate);
    if (rc == SQLITE_ROW) {
        int rn = sqlite3_column_int(st, 0);
        double off = sqlite3_column_double(st, 1);
        const void *blob = sqlite3_column_blob(st, 2);
        if (off != 0 || rn > in->rate) {
            *kind = ROW_FOREIGN;
            *n = rn;
            *off_out = off;
        } else {
            *kind = ROW_OK; /* it exists, readable or not */
            if (rn >= 1 && blob && !codec_decode(blob, (size_t)sqlite3_column_bytes(st, 2), rn, x))
                *n = rn;
            else
                fill_nan(x, in->rate);
        }
        rc = SQLITE_OK;
    } else if (rc == SQLITE_DONE)
        rc = SQLITE_OK;
    sqlite3_reset(st);
    return rc;
}

/* Marks (c, minute of sec) for a 1 min recompute at commit. */
static int mark_minute(ins_t *in, int c, int64_t sec)
{
    int64_t m = minute_of(sec);
    if (in->ch[c].marked == m)
        return SQLITE_OK;
    if (in->n_minutes == in->cap_minutes) {
        size_t cap = in->cap_minutes ? 2 * in->cap_minutes : 64;
        ins_minute_t *p = realloc(in->minutes, sizeof *p * cap);
        if (!p)
            return SQLITE_NOMEM;
        in->minutes = p;
        in->cap_minutes = cap;
    }
    in->minutes[in->n_minutes++] = (ins_minute_t){c, m};
    in->ch[c].marked = m;
    return SQLITE_OK;
}

/* Writes second sec of channel c (x[n], encoder e): its raw row and its 1 s
 * row, and marks its minute. SQLite code. */
static int write_second(store_t *s, int c, int64_t sec, const float *x, int n, enc_t *e,
                        bool *row_exists)
{
    int rc = ensure_txn(s);
    if (rc != SQLITE_OK)
        return rc;
    const uint8_t *blob;
    size_t len = codec_encode(e, x, n, s->raw_buf, &blob);
    sqlite3_stmt *st = s->st[W_CHUNK_INS];
    sqlite3_bind_int(st, 1, c);
    sqlite3_bind_int64(st, 2, sec);
    sqlite3_bind_int(st, 3, n);
    sqlite3_bind_double(st, 4, 0.0);
    sqlite3_bind_blob(st, 5, blob, (int)len, SQLITE_STATIC);
    rc = step_done(st);
    if (rc != SQLITE_OK)
        return rc;
    if (!*row_exists)
        stat_add(&s->chunks, 1);
    *row_exists = true;
    agg_t a = agg_slice(x, 0, n);
    if (a.count > 0 && (rc = bind_rollup(s->st[W_R1S], c, sec, &a)) != SQLITE_OK)
        return rc;
    return mark_minute(s->ins, c, sec);
}

static int flush_open(store_t *s, int c, ins_sec_t *o)
{
    if (!o->dirty)
        return SQLITE_OK;
    int rc = write_second(s, c, o->sec, o->x, o->n, &o->enc, &o->row_exists);
    if (rc == SQLITE_OK)
        o->dirty = false;
    return rc;
}

static int flush_late(store_t *s)
{
    ins_t *in = s->ins;
    if (in->late_sec < 0)
        return SQLITE_OK;
    bool existed = in->late_exists;
    in->late_enc.done = 0;
    int rc = write_second(s, in->late_c, in->late_sec, in->late, in->late_n, &in->late_enc,
                          &in->late_exists);
    if (rc != SQLITE_OK)
        return rc;
    if (existed)
        stat_add_ll(&s->ins_rewrites, 1);
    in->late_sec = -1;
    return SQLITE_OK;
}

static int cmp_minute(const void *a, const void *b)
{
    const ins_minute_t *x = a, *y = b;
    if (x->c != y->c)
        return x->c < y->c ? -1 : 1;
    return (x->m > y->m) - (x->m < y->m);
}

int ins_flush(store_t *s)
{
    ins_t *in = s->ins;
    int rc = flush_late(s);
    for (int c = 0; rc == SQLITE_OK && c < s->nch; c++)
        for (int k = 0; rc == SQLITE_OK && k < K; k++)
            if (in->ch[c].sec[k].sec >= 0)
                rc = flush_open(s, c, &in->ch[c].sec[k]);
    if (rc != SQLITE_OK || in->n_minutes == 0)
        return rc;
    qsort(in->minutes, in->n_minutes, sizeof *in->minutes, cmp_minute);
    sqlite3_stmt *st = s->st[W_R1M_REDO];
    for (size_t i = 0; rc == SQLITE_OK && i < in->n_minutes; i++) {
        if (i > 0 && !cmp_minute(&in->minutes[i], &in->minutes[i - 1]))
            continue;
        sqlite3_bind_int(st, 1, in->minutes[i].c);
        sqlite3_bind_int64(st, 2, in->minutes[i].m);
        rc = step_done(st);
    }
    if (rc == SQLITE_OK) {
        in->n_minutes = 0;
        for (int c = 0; c < s->nch; c++)
            in->ch[c].marked = -1;
    }
    return rc;
}

void ins_rolled_back(store_t *s)
{
    ins_t *in = s->ins;
    stat_add_ll(&s->ins_lost, in->pending);
    in->pending = 0;
    /* newest and last_slot stay: upper bounds are still bounds */
    for (int c = 0; c < s->nch; c++) {
        for (int k = 0; k < K; k++) {
            in->ch[c].sec[k].sec = -1;
            in->ch[c].sec[k].dirty = false;
        }
        in->ch[c].marked = -1;
    }
    in->late_sec = -1;
    in->n_minutes = 0;
}

void ins_committed(store_t *s)
{
    stat_add_ll(&s->ins_committed, s->ins->pending);
    s->ins->pending = 0;
}

/* A storage failure inside store_insert that is not a failed write (a read
 * error, no memory): the transaction is rolled back all the same, so that
 * every code but a refusal means "back at the last commit" (store.h). The
 * message stays in why and in store_errmsg. Returns err. */
static int ins_failed(store_t *s, int sqlite_rc, int err, const char *why)
{
    write_failed(s, sqlite_rc);
    snprintf(s->errmsg, sizeof s->errmsg, "%s", why);
    return err;
}

/* ---- checking a batch (no side effect) ---- */

static void why_conflict(store_t *s, const store_sample_t *x, size_t i, int64_t slot, float had,
                         long long other, char *why, size_t why_len)
{
    const ins_t *in = s->ins;
    double st = (double)(slot / in->rate) + (double)(slot % in->rate) / s->rate;
    if (other >= 0)
        td_why(why, why_len,
               "samples[%zu]: channel %s at t %.6f (slot %.6f): %.9g differs from samples[%lld] "
               "(%.9g) in the same slot; nothing of the batch was stored",
               i, s->names[x[i].ch], x[i].t, st, (double)(float)x[i].v, other, (double)had);
    else
        td_why(why, why_len,
               "samples[%zu]: channel %s at t %.6f (slot %.6f): %.9g differs from the stored "
               "%.9g; nothing of the batch was stored",
               i, s->names[x[i].ch], x[i].t, st, (double)(float)x[i].v, (double)had);
}

static int cmp_key(const void *a, const void *b)
{
    const ins_key_t *x = a, *y = b;
    if (x->slot != y->slot)
        return x->slot < y->slot ? -1 : 1;
    return (x->i > y->i) - (x->i < y->i);
}

/* Decides NEW or DUP for the samples of a channel that need it (keys[n]:
 * its samples in slot order), against memory, the file and each other. 0,
 * TD_ECONFLICT with why, or an SQLite failure's code with why. */
static int check_channel(store_t *s, const store_sample_t *x, int c, const ins_key_t *keys,
                         size_t n, char *why, size_t why_len)
{
    ins_t *in = s->ins;
    ins_chan_t *ch = &in->ch[c];
    size_t g0 = 0;
    while (g0 < n) {
        int64_t sec = keys[g0].slot / in->rate;
        size_t g1 = g0;
        while (g1 < n && keys[g1].slot / in->rate == sec)
            g1++;
        /* the stored values of (c, sec): memory, the file, or none */
        const float *had = NULL;
        int had_n = 0;
        ins_sec_t *o = find_open(ch, sec);
        if (o) {
            had = o->x;
            had_n = o->n;
        } else if (sec <= ch->newest) {
            row_kind_t kind;
            double off = 0;
            int rc = read_row(s, c, sec, in->cmp, &had_n, &kind, &off);
            if (rc != SQLITE_OK) {
                char what[96];
                snprintf(what, sizeof what, "store_insert: reading chunk %s/%lld", s->names[c],
                         (long long)sec);
                return sql_fail(s->db, rc, what, why, why_len);
            }
            if (kind == ROW_FOREIGN) {
                size_t i = keys[g0].i;
                td_why(why, why_len,
                       "samples[%zu]: channel %s at t %.6f: second %lld was stored by store_append "
                       "on its own time grid (offset %.6f s, %d slots), which inserted samples "
                       "cannot join; nothing of the batch was stored",
                       i, s->names[c], x[i].t, (long long)sec, off, had_n);
                return TD_ECONFLICT;
            }
            had = in->cmp;
        }
        for (size_t k = g0; k < g1; k++) {
            size_t i = keys[k].i;
            int idx = (int)(keys[k].slot - sec * in->rate);
            float f = (float)x[i].v;
            if (had && idx < had_n && !empty_slot(had[idx])) {
                if (bits_of(had[idx]) != bits_of(f)) {
                    why_conflict(s, x, i, keys[k].slot, had[idx], -1, why, why_len);
                    return TD_ECONFLICT;
                }
                in->disp[i] = INS_DUP;
            } else if (k > g0 && keys[k - 1].slot == keys[k].slot) {
                /* the first of the batch in this slot is the one stored */
                size_t j = k - 1;
                while (j > g0 && keys[j - 1].slot == keys[k].slot)
                    j--;
                float first = (float)x[keys[j].i].v;
                if (bits_of(first) != bits_of(f)) {
                    why_conflict(s, x, i, keys[k].slot, first, (long long)keys[j].i, why, why_len);
                    return TD_ECONFLICT;
                }
                in->disp[i] = INS_DUP;
            } else
                in->disp[i] = INS_NEW;
        }
        g0 = g1;
    }
    return 0;
}

/* ---- applying a checked batch ---- */

/* Stores one new sample (slot g, value f) of channel c. SQLite code. */
static int put(store_t *s, int c, int64_t g, float f)
{
    ins_t *in = s->ins;
    ins_chan_t *ch = &in->ch[c];
    int64_t sec = g / in->rate;
    int idx = (int)(g - sec * in->rate);
    int rc;
    ins_sec_t *o = NULL;
    if (sec > ch->newest) {
        /* the window moves on: seconds that leave it are written and dropped */
        for (int k = 0; k < K; k++) {
            ins_sec_t *e = &ch->sec[k];
            if (e->sec >= 0 && e->sec <= sec - K) {
                if ((rc = flush_open(s, c, e)) != SQLITE_OK)
                    return rc;
                e->sec = -1;
            }
        }
        ch->newest = sec;
        o = find_open(ch, -1);
        o->sec = sec;
        o->n = 0;
        o->dirty = o->row_exists = false;
        o->enc.done = 0;
        fill_nan(o->x, in->rate);
    } else if (sec > ch->newest - K) {
        if (!(o = find_open(ch, sec))) { /* an open second not in memory: the file's row */
            o = find_open(ch, -1);
            row_kind_t kind;
            double off;
            if ((rc = read_row(s, c, sec, o->x, &o->n, &kind, &off)) != SQLITE_OK)
                return rc;
            o->sec = sec;
            o->dirty = false;
            o->row_exists = kind != ROW_NONE;
            o->enc.done = 0;
        }
    } else {
        /* late: the written row is read, merged and rewritten (flush_late) */
        if (!(in->late_c == c && in->late_sec == sec)) {
            if ((rc = flush_late(s)) != SQLITE_OK)
                return rc;
            row_kind_t kind;
            double off;
            if ((rc = read_row(s, c, sec, in->late, &in->late_n, &kind, &off)) != SQLITE_OK)
                return rc;
            in->late_c = c;
            in->late_sec = sec;
            in->late_exists = kind != ROW_NONE;
        }
        in->late[idx] = f;
        in->late_n = idx + 1 > in->late_n ? idx + 1 : in->late_n;
        return SQLITE_OK;
    }
    o->x[idx] = f;
    if (idx + 1 > o->n)
        o->n = idx + 1;
    if (idx < o->enc.done)
        o->enc.done = 0; /* a packed slot changed: pack again */
    o->dirty = true;
    return SQLITE_OK;
}

int store_insert(store_t *s, const store_sample_t *x, size_t n, store_insert_result_t *res,
                 char *why, size_t why_len)
{
    if (res)
        *res = (store_insert_result_t){0};
    if (why && why_len)
        why[0] = '\0';
    if (!s || (n && !x)) {
        td_why(why, why_len, "store_insert: %s is NULL", !s ? "the store" : "samples");
        return TD_EINVAL;
    }
    int rc = ins_init(s, why, why_len);
    if (rc == TD_ENOTSUP)
        return rc;
    if (rc) {
        stat_add(&s->ins_refused, 1);
        return ins_failed(s, rc == TD_ENOMEM ? SQLITE_NOMEM : SQLITE_IOERR, rc, why ? why : "");
    }
    if (n == 0)
        return 0;
    ins_t *in = s->ins;
    const int nch = s->nch;
    int err = 0;
    if (n > UINT32_MAX) {
        td_why(why, why_len, "store_insert: %zu samples in one batch (at most %u)", n, UINT32_MAX);
        err = TD_ETOOBIG;
        goto out_refused;
    }
    if (!scratch(in, n)) {
        td_why(why, why_len, "store_insert: out of memory for a batch of %zu samples", n);
        err = TD_ENOMEM;
        goto out_failed;
    }
    /* 1. every sample on its own, and each channel's order */
    double oldest = s->retention[0] > 0 ? store_wall_now() - s->retention[0] : -INFINITY;
    size_t count[STORE_MAX_CHANNELS] = {0};
    int64_t lo[STORE_MAX_CHANNELS], prev[STORE_MAX_CHANNELS];
    bool increasing[STORE_MAX_CHANNELS];
    for (int c = 0; c < nch; c++)
        increasing[c] = true;
    for (size_t i = 0; i < n; i++) {
        int c = x[i].ch;
        double t = x[i].t, v = x[i].v;
        if (c < 0 || c >= nch) {
            td_why(why, why_len,
                   "samples[%zu].ch: %d is not a channel of the store (0 to %d); nothing of the "
                   "batch was stored",
                   i, c, nch - 1);
            err = TD_EINVAL;
            goto out_refused;
        }
        if (!isfinite(t) || t < 0 || t * s->rate > SLOT_MAX) {
            td_why(why, why_len,
                   "samples[%zu].t: %g (channel %s) is not a Unix time in [0, %g] s; nothing of "
                   "the batch was stored",
                   i, t, s->names[c], SLOT_MAX / s->rate);
            err = TD_EINVAL;
            goto out_refused;
        }
        if (!isfinite(v) || fabs(v) > FLT_MAX) {
            td_why(why, why_len,
                   "samples[%zu].v: %g (channel %s at t %.6f) is not a finite float32 value; "
                   "nothing of the batch was stored",
                   i, v, s->names[c], t);
            err = TD_EINVAL;
            goto out_refused;
        }
        int64_t g = (int64_t)nearbyint(t * s->rate);
        if ((double)(g / in->rate) + 1 <= oldest) {
            td_why(why, why_len,
                   "samples[%zu].t: %.6f (channel %s) is older than the raw tier's retention "
                   "(%g s); nothing of the batch was stored",
                   i, t, s->names[c], s->retention[0]);
            err = TD_EINVAL;
            goto out_refused;
        }
        in->slot[i] = g;
        in->disp[i] = INS_NEW;
        if (count[c]++ == 0)
            lo[c] = g;
        else if (g <= prev[c])
            increasing[c] = false;
        prev[c] = g;
        lo[c] = g < lo[c] ? g : lo[c];
    }
    /* 2. a channel whose samples increase and all come after its newest slot
     * cannot meet a stored value (the fast path of a DAQ sending in time
     * order); the others are checked slot by slot, in slot order */
    bool fresh[STORE_MAX_CHANNELS];
    size_t start[STORE_MAX_CHANNELS + 1], n_other = 0;
    for (int c = 0; c < nch; c++) {
        ins_chan_t *ch = &in->ch[c];
        fresh[c] = count[c] == 0 ||
                   (increasing[c] && lo[c] > ch->last_slot &&
                    (lo[c] / in->rate > ch->newest || find_open(ch, lo[c] / in->rate) != NULL));
        start[c] = n_other;
        n_other += fresh[c] ? 0 : count[c];
        if (count[c] && !chan_alloc(in, ch)) {
            td_why(why, why_len, "store_insert: out of memory for channel %s", s->names[c]);
            err = TD_ENOMEM;
            goto out_failed;
        }
    }
    start[nch] = n_other;
    if (n_other > 0) {
        size_t fill[STORE_MAX_CHANNELS];
        memcpy(fill, start, sizeof fill[0] * (size_t)nch);
        for (size_t i = 0; i < n; i++)
            if (!fresh[x[i].ch])
                in->keys[fill[x[i].ch]++] = (ins_key_t){in->slot[i], (uint32_t)i};
        for (int c = 0; c < nch; c++) {
            size_t m = start[c + 1] - start[c];
            if (fresh[c] || m == 0)
                continue;
            if (!increasing[c])
                qsort(in->keys + start[c], m, sizeof *in->keys, cmp_key);
            err = check_channel(s, x, c, in->keys + start[c], m, why, why_len);
            if (err == TD_ECONFLICT)
                goto out_refused;
            if (err)
                goto out_failed; /* the file could not be read */
        }
    }
    /* 3. the counts, in batch order: out of order against the newest slot so far */
    store_insert_result_t r = {0};
    if (n_other == 0)
        r.stored = n;
    else {
        int64_t newest_slot[STORE_MAX_CHANNELS];
        for (int c = 0; c < nch; c++)
            newest_slot[c] = in->ch[c].last_slot;
        for (size_t i = 0; i < n; i++) {
            int c = x[i].ch;
            if (in->disp[i] == INS_DUP) {
                r.duplicates++;
                continue;
            }
            r.stored++;
            int64_t g = in->slot[i];
            if (g / in->rate <= in->ch[c].newest - K)
                r.late++;
            else if (g < newest_slot[c])
                r.out_of_order++;
            newest_slot[c] = g > newest_slot[c] ? g : newest_slot[c];
        }
    }
    /* 4. apply: each channel's new samples in slot order */
    rc = ensure_txn(s);
    for (size_t i = 0; rc == SQLITE_OK && i < n; i++)
        if (fresh[x[i].ch])
            rc = put(s, x[i].ch, in->slot[i], (float)x[i].v);
    for (size_t k = 0; rc == SQLITE_OK && k < n_other; k++) {
        uint32_t i = in->keys[k].i;
        if (in->disp[i] == INS_NEW)
            rc = put(s, x[i].ch, in->slot[i], (float)x[i].v);
    }
    if (rc == SQLITE_OK)
        rc = flush_late(s);
    if (rc != SQLITE_OK) {
        err = write_failed(s, rc); /* ins_rolled_back counts the earlier pending samples lost */
        td_why(why, why_len, "store_insert: %s", s->errmsg);
        goto out_refused;
    }
    double last = -INFINITY;
    for (int c = 0; c < nch; c++) {
        if (!count[c])
            continue;
        ins_chan_t *ch = &in->ch[c];
        int64_t hi = fresh[c] ? prev[c] : in->keys[start[c + 1] - 1].slot;
        if (hi > ch->last_slot)
            ch->last_slot = hi;
        double t = (double)(hi / in->rate) + (double)(hi % in->rate) / s->rate;
        last = t > last ? t : last;
    }
    if (last > s->last_t)
        s->last_t = last;
    in->pending += (long long)r.stored;
    stat_add_ll(&s->ins_stored, (long long)r.stored);
    stat_add_ll(&s->ins_dups, (long long)r.duplicates);
    stat_add_ll(&s->ins_ooo, (long long)r.out_of_order);
    stat_add_ll(&s->ins_late, (long long)r.late);
    stat_add(&s->ins_batches, 1);
    if (res)
        *res = r;
    return 0;

out_refused:
    stat_add(&s->ins_refused, 1);
    return err;

out_failed:
    stat_add(&s->ins_refused, 1);
    return ins_failed(s, err == TD_ENOMEM ? SQLITE_NOMEM : SQLITE_IOERR, err, why ? why : "");
}
