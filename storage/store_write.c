/* The store's writer (storage/store.h): appends into one-second chunks,
 * rollups as seconds and minutes complete, commits, retention, audit and
 * events, close. One thread only. */
#include "storage/internal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "common/err.h"

#define ROLLUP_COLS "(channel, t, count, min, max, sum, sumsq) VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7)"

const char *const store_writer_sql[W_N_STMT] = {
    [W_BEGIN] = "BEGIN IMMEDIATE",
    [W_COMMIT] = "COMMIT",
    [W_ROLLBACK] = "ROLLBACK",
    [W_FREELIST] = "PRAGMA freelist_count",
    [W_VACUUM] = "PRAGMA incremental_vacuum(" VACUUM_PAGES ")",
    [W_PAGES] = "PRAGMA page_count",
    [W_CHUNK_INS] = "INSERT INTO raw(channel, t0, n, off, data) VALUES(?1, ?2, ?3, ?4, ?5) "
                    "ON CONFLICT(t0, channel) DO UPDATE SET n = excluded.n, off = excluded.off, "
                    "data = excluded.data",
    [W_CHUNK_UPD] = "UPDATE raw SET n = ?3, off = ?4, data = ?5 WHERE t0 = ?2 AND channel = ?1",
    [W_GET_CHUNK] = "SELECT n, off, data FROM raw WHERE t0 = ?2 AND channel = ?1",
    [W_R1S] = "INSERT INTO rollup_1s" ROLLUP_COLS " ON CONFLICT(t, channel) DO UPDATE SET "
              "count = excluded.count, min = excluded.min, max = excluded.max, "
              "sum = excluded.sum, sumsq = excluded.sumsq",
    [W_R1M] = "INSERT INTO rollup_1m" ROLLUP_COLS " ON CONFLICT(channel, t) DO UPDATE SET "
              "count = count + excluded.count, min = min(min, excluded.min), "
              "max = max(max, excluded.max), sum = sum + excluded.sum, "
              "sumsq = sumsq + excluded.sumsq",
    [W_AUDIT] =
        "INSERT INTO audit(t, client, token, field, old, new) VALUES(?1, ?2, ?3, ?4, ?5, ?6)",
    [W_EVENT] = "INSERT INTO events(t, kind, message) VALUES(?1, ?2, ?3)",
    [W_META] = "INSERT INTO meta(key, value) VALUES(?1, ?2) "
               "ON CONFLICT(key) DO UPDATE SET value = excluded.value",
    [W_META_GET] = "SELECT value FROM meta WHERE key = ?1",
    [W_DEL_RAW] = "DELETE FROM raw WHERE (t0, channel) IN (SELECT t0, channel FROM raw "
                  "WHERE t0 <= ?1 ORDER BY t0 LIMIT ?2)",
    [W_DEL_1S] = "DELETE FROM rollup_1s WHERE channel = ?3 AND t IN (SELECT t FROM rollup_1s "
                 "WHERE channel = ?3 AND t <= ?1 ORDER BY t LIMIT ?2)",
    [W_DEL_1M] = "DELETE FROM rollup_1m WHERE channel = ?3 AND t IN (SELECT t FROM rollup_1m "
                 "WHERE channel = ?3 AND t <= ?1 ORDER BY t LIMIT ?2)",
    /* store_insert: a minute's 1 min row from its 1 s rows (replaced, not merged) */
    [W_R1M_REDO] = "INSERT OR REPLACE INTO rollup_1m(channel, t, count, min, max, sum, sumsq) "
                   "SELECT ?1, ?2, sum(count), min(min), max(max), sum(sum), sum(sumsq) "
                   "FROM rollup_1s WHERE channel = ?1 AND t >= ?2 AND t < ?2 + 60 "
                   "HAVING count(*) > 0",
    [W_NEWEST_SEC] = "SELECT max(t0) FROM raw",
    [W_RECENT_ROWS] = "SELECT channel, t0, off, n FROM raw WHERE t0 >= ?1",
};

/* raw is keyed time first, so each commit touches the few pages at the end
 * of its b-tree rather than one per channel; the rollups are keyed channel
 * first, so a one-channel read touches only that channel's rows (a 1 h read
 * of rollup_1s: 3600 rows, not 11 x 3600). */
const char *const store_schema_sql =
    "CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT);"
    "CREATE TABLE channels(id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE, unit TEXT NOT NULL);"
    "CREATE TABLE raw(channel INTEGER NOT NULL, t0 INTEGER NOT NULL, n INTEGER NOT NULL,"
    " off REAL NOT NULL, data BLOB NOT NULL, PRIMARY KEY(t0, channel)) WITHOUT ROWID;"
    "CREATE TABLE rollup_1s(channel INTEGER NOT NULL, t INTEGER NOT NULL, count INTEGER NOT NULL,"
    " min REAL, max REAL, sum REAL, sumsq REAL, PRIMARY KEY(channel, t)) WITHOUT ROWID;"
    "CREATE TABLE rollup_1m(channel INTEGER NOT NULL, t INTEGER NOT NULL, count INTEGER NOT NULL,"
    " min REAL, max REAL, sum REAL, sumsq REAL, PRIMARY KEY(channel, t)) WITHOUT ROWID;"
    "CREATE TABLE audit(id INTEGER PRIMARY KEY, t REAL NOT NULL, client TEXT, token TEXT,"
    " field TEXT NOT NULL, old TEXT, new TEXT);"
    "CREATE TABLE events(id INTEGER PRIMARY KEY, t REAL NOT NULL, kind TEXT NOT NULL,"
    " message TEXT);" STORE_CM_SCHEMA_SQL;

void stat_add(_Atomic long *x, long d)
{
    atomic_store_explicit(x, atomic_load_explicit(x, memory_order_relaxed) + d,
                          memory_order_relaxed);
}

void stat_add_ll(_Atomic long long *x, long long d)
{
    atomic_store_explicit(x, atomic_load_explicit(x, memory_order_relaxed) + d,
                          memory_order_relaxed);
}

int ensure_txn(store_t *s)
{
    if (s->in_txn)
        return SQLITE_OK;
    int rc = step_done(s->st[W_BEGIN]);
    if (rc == SQLITE_OK)
        s->in_txn = true;
    return rc;
}

static void reset_encoders(store_t *s)
{
    for (int c = 0; c < s->nch; c++)
        s->enc[c].done = 0;
}

/* After a failed write: rolls back everything since the last commit, counts
 * the samples appended since as lost, and puts the in-memory state back at
 * that commit: the current chunk holds exactly the slots the file has (the
 * chunk of the last commit is reloaded from the file when its buffer was
 * reused), the minute accumulators are those of the commit. Returns the
 * td_err code of rc. */
int write_failed(store_t *s, int rc)
{
    snprintf(s->errmsg, sizeof s->errmsg, "%s", sqlite3_errmsg(s->db));
    if (!sqlite3_get_autocommit(s->db))
        step_done(s->st[W_ROLLBACK]);
    s->in_txn = false;
    s->cm_n = 0; /* series created in the transaction are gone */
    if (s->ins)
        ins_rolled_back(s);
    stat_add_ll(&s->lost, s->pending);
    s->pending = 0;
    memcpy(s->acc, s->c_acc, (size_t)s->nch * sizeof *s->acc);
    s->acc_minute = s->c_acc_minute;
    reset_encoders(s);
    if (s->c_valid) {
        if (!(s->have_chunk && s->t0 == s->c_t0) && !load_chunk(s, s->c_t0))
            s->have_chunk = false; /* unreadable now: the file keeps what it has */
        if (s->have_chunk) {
            s->n = s->written = s->c_written;
            s->row_exists = s->c_row_exists;
            s->base = s->c_base;
        }
    } else if (s->have_chunk && s->t0 == s->open_t0 && s->base > 0) {
        s->n = s->written = s->base; /* the file's chunk as it was at open */
        s->row_exists = true;
    } else {
        s->have_chunk = false; /* begun after open, never committed */
    }
    int e = store_td(rc);
    return e ? e : TD_EIO;
}

int bind_rollup(sqlite3_stmt *st, int c, int64_t t, const agg_t *a)
{
    sqlite3_bind_int(st, 1, c);
    sqlite3_bind_int64(st, 2, t);
    sqlite3_bind_int64(st, 3, a->count);
    sqlite3_bind_double(st, 4, a->min);
    sqlite3_bind_double(st, 5, a->max);
    sqlite3_bind_double(st, 6, a->sum);
    sqlite3_bind_double(st, 7, a->sumsq);
    return step_done(st);
}

/* Writes the current chunk's raw rows if they lack samples. SQLite code. */
static int write_rows(store_t *s)
{
    if (!s->have_chunk || s->written == s->n)
        return SQLITE_OK;
    int rc = ensure_txn(s);
    for (int c = 0; rc == SQLITE_OK && c < s->nch; c++) {
        const uint8_t *blob;
        size_t len = codec_encode(&s->enc[c], s->buf + (size_t)c * s->cap, s->n, s->raw_buf, &blob);
        sqlite3_stmt *st = s->st[s->row_exists ? W_CHUNK_UPD : W_CHUNK_INS];
        sqlite3_bind_int(st, 1, c);
        sqlite3_bind_int64(st, 2, s->t0);
        sqlite3_bind_int(st, 3, s->n);
        sqlite3_bind_double(st, 4, s->off);
        sqlite3_bind_blob(st, 5, blob, (int)len, SQLITE_STATIC);
        rc = step_done(st);
        if (rc == SQLITE_OK && s->row_exists && sqlite3_changes(s->db) == 0) {
            st = s->st[W_CHUNK_INS]; /* the row went with a rollback: insert it */
            sqlite3_bind_int(st, 1, c);
            sqlite3_bind_int64(st, 2, s->t0);
            sqlite3_bind_int(st, 3, s->n);
            sqlite3_bind_double(st, 4, s->off);
            sqlite3_bind_blob(st, 5, blob, (int)len, SQLITE_STATIC);
            rc = step_done(st);
        }
    }
    if (rc != SQLITE_OK)
        return rc;
    if (!s->row_exists)
        stat_add(&s->chunks, s->nch);
    s->row_exists = true;
    s->written = s->n;
    return SQLITE_OK;
}

/* Writes the current minute's accumulated seconds into rollup_1m (merged
 * with a row a previous run left) and empties the accumulator. */
static int flush_minute(store_t *s)
{
    if (s->acc_minute < 0)
        return SQLITE_OK;
    int rc = ensure_txn(s);
    for (int c = 0; rc == SQLITE_OK && c < s->nch; c++)
        if (s->acc[c].count > 0)
            rc = bind_rollup(s->st[W_R1M], c, s->acc_minute, &s->acc[c]);
    if (rc != SQLITE_OK)
        return rc;
    for (int c = 0; c < s->nch; c++)
        s->acc[c] = AGG_EMPTY;
    s->acc_minute = -1;
    return SQLITE_OK;
}

/* The current second is complete (or the store closes): its final raw rows,
 * its 1 s rows, and its new samples folded into the minute (written when the
 * minute changes). The chunk stays current until start_chunk. */
static int finish_second(store_t *s)
{
    int rc = write_rows(s);
    if (rc == SQLITE_OK)
        rc = ensure_txn(s); /* the rows may have been complete already */
    if (rc != SQLITE_OK)
        return rc;
    int64_t m = minute_of(s->t0);
    if (s->acc_minute >= 0 && s->acc_minute != m && (rc = flush_minute(s)) != SQLITE_OK)
        return rc;
    for (int c = 0; c < s->nch; c++) {
        const float *x = s->buf + (size_t)c * s->cap;
        agg_t a = agg_slice(x, 0, s->n);
        if (a.count > 0 && (rc = bind_rollup(s->st[W_R1S], c, s->t0, &a)) != SQLITE_OK)
            return rc;
    }
    /* the minute gets the samples the file's rollups do not have yet */
    for (int c = 0; c < s->nch; c++) {
        agg_t a = agg_slice(s->buf + (size_t)c * s->cap, s->base, s->n);
        agg_merge(&s->acc[c], &a);
    }
    s->acc_minute = m;
    return SQLITE_OK;
}

bool load_chunk(store_t *s, int64_t sec)
{
    sqlite3_stmt *st = s->st[W_GET_CHUNK];
    int n_max = 0;
    double off = 0;
    bool found = false, bad = false;
    for (int c = 0; c < s->nch && !bad; c++) {
        float *x = s->buf + (size_t)c * s->cap;
        sqlite3_bind_int(st, 1, c);
        sqlite3_bind_int64(st, 2, sec);
        if (sqlite3_step(st) == SQLITE_ROW) {
            int n = sqlite3_column_int(st, 0);
            const void *blob = sqlite3_column_blob(st, 2);
            bad = n < 1 || n >= s->cap || !blob ||
                  codec_decode(blob, (size_t)sqlite3_column_bytes(st, 2), n, x);
            if (!bad) {
                if (!found)
                    off = sqlite3_column_double(st, 1);
                found = true;
                for (int i = n; i < s->cap; i++) /* pads channels to the longest */
                    x[i] = codec_float_from_bits(CODEC_NAN_BITS);
                n_max = n > n_max ? n : n_max;
            }
        } else
            for (int i = 0; i < s->cap; i++)
                x[i] = codec_float_from_bits(CODEC_NAN_BITS);
        sqlite3_reset(st);
    }
    if (!found || bad)
        return false;
    s->have_chunk = true;
    s->t0 = sec;
    s->off = off;
    s->n = s->written = n_max;
    s->row_exists = true;
    reset_encoders(s);
    return true;
}

/* Starts the chunk of second sec at sample time t. When the file's newest
 * chunk is of that second (a restart within it), loads it so the row is
 * extended rather than replaced. */
static void start_chunk(store_t *s, int64_t sec, double t)
{
    s->have_chunk = true;
    s->t0 = sec;
    s->off = t - (double)sec;
    s->n = s->written = s->base = 0;
    s->row_exists = false;
    reset_encoders(s);
    if (sec != s->file_t0)
        return;
    s->file_t0 = -1; /* only once */
    /* a chunk that cannot be read (corrupt, no memory) is replaced by the new samples */
    if (load_chunk(s, sec))
        s->base = s->n;
}

int store_append(store_t *s, double t, const double *values)
{
    if (s && s->mode == STORE_MODE_INSERT)
        return TD_ENOTSUP;
    if (!s || !values || !isfinite(t) || t < 0 || !(t > s->last_t))
        return TD_EINVAL;
    s->mode = STORE_MODE_APPEND;
    if (t > 9e15)
        return TD_ERANGE;
    int64_t sec = (int64_t)t;
    if (!s->have_chunk || sec != s->t0) {
        if (s->have_chunk) {
            int rc = finish_second(s);
            if (rc != SQLITE_OK)
                return write_failed(s, rc);
        }
        start_chunk(s, sec, t);
    }
    double k = nearbyint((t - (double)s->t0 - s->off) * s->rate);
    int slot = s->n;
    if (k > (double)slot) {
        if (k >= (double)s->cap)
            return TD_ERANGE;
        slot = (int)k;
    }
    if (slot >= s->cap)
        return TD_ERANGE;
    for (int c = 0; c < s->nch; c++) {
        float *b = s->buf + (size_t)c * s->cap;
        for (int i = s->n; i < slot; i++)
            b[i] = codec_float_from_bits(CODEC_NAN_BITS);
        b[slot] = (float)values[c];
    }
    s->n = slot + 1;
    s->last_t = t;
    s->pending += s->nch;
    stat_add(&s->samples, s->nch);
    return 0;
}

void update_file_bytes(store_t *s)
{
    sqlite3_stmt *st = s->st[W_PAGES];
    if (sqlite3_step(st) == SQLITE_ROW)
        atomic_store_explicit(&s->file_bytes, sqlite3_column_int64(st, 0) * s->page_size,
                              memory_order_relaxed);
    sqlite3_reset(st);
}

int store_commit(store_t *s)
{
    if (!s)
        return TD_EINVAL;
    double t_start = store_mono_now();
    int rc = write_rows(s);
    if (rc == SQLITE_OK && s->ins)
        rc = ins_flush(s);
    if (rc != SQLITE_OK)
        return write_failed(s, rc);
    if (!s->in_txn)
        return 0;
    rc = step_done(s->st[W_COMMIT]);
    if (rc != SQLITE_OK)
        return write_failed(s, rc);
    s->in_txn = false;
    if (s->ins)
        ins_committed(s);
    s->c_valid = s->have_chunk;
    s->c_t0 = s->t0;
    s->c_written = s->written;
    s->c_row_exists = s->row_exists;
    s->c_base = s->base;
    memcpy(s->c_acc, s->acc, (size_t)s->nch * sizeof *s->acc);
    s->c_acc_minute = s->acc_minute;
    stat_add_ll(&s->committed, s->pending);
    s->pending = 0;
    update_file_bytes(s);
    stat_add(&s->commits, 1);
    atomic_store_explicit(&s->last_commit_s, store_mono_now() - t_start, memory_order_relaxed);
    return 0;
}

int store_commit_durable(store_t *s)
{
    int rc = store_commit(s);
    if (rc)
        return rc;
    sqlite3_file *wal = NULL;
    rc = sqlite3_file_control(s->db, "main", SQLITE_FCNTL_JOURNAL_POINTER, &wal);
    if (rc == SQLITE_OK && wal && wal->pMethods)
        rc = wal->pMethods->xSync(wal, SQLITE_SYNC_NORMAL);
    else if (rc == SQLITE_OK)
        rc = SQLITE_IOERR_FSYNC; /* no WAL open: cannot say it is on disk */
    if (rc != SQLITE_OK) {
        snprintf(s->errmsg, sizeof s->errmsg, "fsync of the WAL: %s", sqlite3_errstr(rc));
        return TD_EIO;
    }
    return 0;
}

const char *store_errmsg(const store_t *s)
{
    return s ? s->errmsg : "";
}

int store_checkpoint(store_t *s, bool truncate)
{
    if (!s)
        return TD_EINVAL;
    if (s->in_txn)
        return TD_EBUSY;
    int log = -1, done = -1;
    if (truncate)
        sqlite3_busy_timeout(s->db, CHECKPOINT_WAIT_MS);
    int mode = truncate ? SQLITE_CHECKPOINT_TRUNCATE : SQLITE_CHECKPOINT_PASSIVE;
    int rc = sqlite3_wal_checkpoint_v2(s->db, NULL, mode, &log, &done);
    if (truncate)
        sqlite3_busy_timeout(s->db, BUSY_TIMEOUT_MS);
    update_file_bytes(s);
    if (rc == SQLITE_BUSY || rc == SQLITE_LOCKED || (rc == SQLITE_OK && log != done))
        return TD_EBUSY;
    if (rc != SQLITE_OK) {
        snprintf(s->errmsg, sizeof s->errmsg, "checkpoint: %s", sqlite3_errmsg(s->db));
        int e = store_td(rc);
        return e ? e : TD_EIO;
    }
    return 0;
}

long long store_wal_bytes(const store_t *s)
{
    if (!s || !s->path)
        return 0;
    size_t n = strlen(s->path) + 5;
    char *p = malloc(n);
    if (!p)
        return 0;
    snprintf(p, n, "%s-wal", s->path);
    struct stat sb;
    long long bytes = stat(p, &sb) == 0 ? (long long)sb.st_size : 0;
    free(p);
    return bytes;
}

int store_set_max_pages(store_t *s, long long max_pages)
{
    if (!s || max_pages < 1)
        return TD_EINVAL;
    char sql[64];
    snprintf(sql, sizeof sql, "PRAGMA max_page_count = %lld", max_pages);
    int rc = sqlite3_exec(s->db, sql, NULL, NULL, NULL);
    return rc == SQLITE_OK ? 0 : sql_fail(s->db, rc, "max_page_count", s->errmsg, sizeof s->errmsg);
}

int store_retention(store_t *s, double now_unix, int max_rows)
{
    if (!s || !isfinite(now_unix) || max_rows < 1)
        return TD_EINVAL;
    int rc = ensure_txn(s);
    if (rc != SQLITE_OK)
        return write_failed(s, rc);
    static const int width[3] = {1, 1, 60}; /* s covered by one row of the tier */
    const int del[3] = {W_DEL_RAW, W_DEL_1S, W_DEL_1M};
    long total = 0;
    for (int k = 0; k < 3; k++) {
        if (!(s->retention[k] > 0))
            continue;
        /* a row goes once all of [t, t + width) is older than now - retention */
        double last_start = now_unix - s->retention[k] - width[k];
        sqlite3_stmt *st = s->st[del[k]];
        int budget = max_rows;
        for (int c = 0; c < (k > 0 ? s->nch : 1) && budget > 0; c++) {
            int groups = k > 0 ? s->nch - c : 1; /* rollups: a fair share per channel */
            sqlite3_bind_double(st, 1, last_start);
            sqlite3_bind_int(st, 2, (budget + groups - 1) / groups);
            if (k > 0)
                sqlite3_bind_int(st, 3, c);
            rc = step_done(st);
            if (rc != SQLITE_OK)
                return write_failed(s, rc);
            int d = sqlite3_changes(s->db);
            budget -= d;
            total += d;
        }
    }
    if (s->retention_cm > 0 && total < max_rows) {
        long d = cm_retention(s, now_unix, max_rows - (int)total);
        if (d < 0)
            return write_failed(s, (int)-d);
        total += d;
    }
    sqlite3_stmt *fl = s->st[W_FREELIST];
    long long free_pages = sqlite3_step(fl) == SQLITE_ROW ? sqlite3_column_int64(fl, 0) : 0;
    sqlite3_reset(fl);
    if (free_pages > 0) {
        sqlite3_stmt *v = s->st[W_VACUUM];
        while ((rc = sqlite3_step(v)) == SQLITE_ROW)
            ;
        sqlite3_reset(v);
        if (rc != SQLITE_DONE)
            return write_failed(s, rc);
    }
    return total > INT32_MAX ? INT32_MAX : (int)total;
}

static void bind_text_or_null(sqlite3_stmt *st, int i, const char *v)
{
    if (v)
        sqlite3_bind_text(st, i, v, -1, SQLITE_STATIC);
    else
        sqlite3_bind_null(st, i);
}

/* One row of a log table: time, then n text columns (NULL-safe); the
 * column `required` must not be NULL. */
static int insert_row(store_t *s, int which, double t, int n, const char *const *texts,
                      int required)
{
    if (!s || !texts[required] || !isfinite(t))
        return TD_EINVAL;
    int rc = ensure_txn(s);
    if (rc != SQLITE_OK)
        return write_failed(s, rc);
    sqlite3_stmt *st = s->st[which];
    sqlite3_bind_double(st, 1, t);
    for (int i = 0; i < n; i++)
        bind_text_or_null(st, i + 2, texts[i]);
    rc = step_done(st);
    sqlite3_clear_bindings(st);
    return rc == SQLITE_OK ? 0 : write_failed(s, rc);
}

int store_audit(store_t *s, double t, const char *client, const char *token_id, const char *field,
                const char *old_value, const char *new_value)
{
    const char *texts[5] = {client, token_id, field, old_value, new_value};
    return insert_row(s, W_AUDIT, t, 5, texts, 2);
}

int store_event(store_t *s, double t, const char *kind, const char *message)
{
    const char *texts[2] = {kind, message};
    return insert_row(s, W_EVENT, t, 2, texts, 0);
}

/* The meta keys the store writes itself. */
static const char *const own_keys[] = {"schema_version", "channels",  "rate_hz", "clean_shutdown",
                                       "opened_at",      "closed_at", "db_id"};

bool store_value_key_ok(const char *key)
{
    if (!name_ok(key))
        return false;
    for (size_t i = 0; i < sizeof own_keys / sizeof *own_keys; i++)
        if (!strcmp(key, own_keys[i]))
            return false;
    return true;
}

int store_put_value(store_t *s, const char *key, const char *value)
{
    if (!s || !store_value_key_ok(key) || !value)
        return TD_EINVAL;
    int rc = ensure_txn(s);
    if (rc == SQLITE_OK)
        rc = meta_set(s, key, value);
    return rc == SQLITE_OK ? 0 : write_failed(s, rc);
}

int store_get_value(store_t *s, const char *key, char *out, size_t len)
{
    if (!s || !key || !out || len == 0)
        return TD_EINVAL;
    sqlite3_stmt *st = s->st[W_META_GET];
    sqlite3_bind_text(st, 1, key, -1, SQLITE_STATIC);
    int rc = sqlite3_step(st), err = 0;
    out[0] = '\0';
    if (rc == SQLITE_ROW) {
        const char *v = (const char *)sqlite3_column_text(st, 0);
        size_t n = v ? strlen(v) : 0;
        if (n >= len)
            err = TD_ETOOBIG;
        else if (v)
            memcpy(out, v, n + 1);
    } else if (rc == SQLITE_DONE)
        err = TD_ENOTFOUND;
    else
        err = sql_fail(s->db, rc, "meta", s->errmsg, sizeof s->errmsg);
    sqlite3_reset(st);
    sqlite3_clear_bindings(st);
    return err;
}

const char *store_id(const store_t *s)
{
    return s ? s->db_id : "";
}

void store_stats(const store_t *s, store_stats_t *st)
{
    if (!st)
        return;
    memset(st, 0, sizeof *st);
    if (!s)
        return;
    st->samples = atomic_load_explicit(&s->samples, memory_order_relaxed);
    st->committed = atomic_load_explicit(&s->committed, memory_order_relaxed);
    st->lost = atomic_load_explicit(&s->lost, memory_order_relaxed);
    st->check_s = s->check_s;
    st->check_done = s->check_done;
    st->chunks = atomic_load_explicit(&s->chunks, memory_order_relaxed);
    st->commits = atomic_load_explicit(&s->commits, memory_order_relaxed);
    st->last_commit_s = atomic_load_explicit(&s->last_commit_s, memory_order_relaxed);
    st->file_bytes = atomic_load_explicit(&s->file_bytes, memory_order_relaxed);
    store_insert_stats_t *in = &st->insert;
    in->stored = atomic_load_explicit(&s->ins_stored, memory_order_relaxed);
    in->duplicates = atomic_load_explicit(&s->ins_dups, memory_order_relaxed);
    in->out_of_order = atomic_load_explicit(&s->ins_ooo, memory_order_relaxed);
    in->late = atomic_load_explicit(&s->ins_late, memory_order_relaxed);
    in->committed = atomic_load_explicit(&s->ins_committed, memory_order_relaxed);
    in->lost = atomic_load_explicit(&s->ins_lost, memory_order_relaxed);
    in->rewrites = atomic_load_explicit(&s->ins_rewrites, memory_order_relaxed);
    in->batches = atomic_load_explicit(&s->ins_batches, memory_order_relaxed);
    in->refused = atomic_load_explicit(&s->ins_refused, memory_order_relaxed);
}

int meta_set(store_t *s, const char *key, const char *value)
{
    sqlite3_stmt *st = s->st[W_META];
    sqlite3_bind_text(st, 1, key, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 2, value, -1, SQLITE_TRANSIENT);
    return step_done(st);
}

void free_store(store_t *s)
{
    finalize_all(s->st, W_N_STMT);
    finalize_all(s->cm_st, CM_W_N);
    sqlite3_close(s->db); /* checkpoints and removes the WAL when it is the last connection */
    if (s->lock_fd >= 0)
        close(s->lock_fd); /* releases the lock, after the database is closed */
    free(s->path);
    if (s->enc)
        for (int c = 0; c < s->nch; c++)
            free(s->enc[c].buf);
    free(s->enc);
    free(s->buf);
    free(s->raw_buf);
    free(s->acc);
    free(s->c_acc);
    free(s->names);
    ins_free(s->ins);
    free(s);
}

void store_close(store_t *s, bool clean)
{
    if (!s)
        return;
    if (s->db && s->st[W_META]) {
        char now[32];
        snprintf(now, sizeof now, "%.3f", store_wall_now());
        int rc = s->have_chunk ? finish_second(s) : SQLITE_OK;
        if (rc == SQLITE_OK)
            rc = flush_minute(s);
        if (rc == SQLITE_OK && s->ins)
            rc = ins_flush(s);
        if (rc == SQLITE_OK)
            rc = ensure_txn(s);
        if (rc == SQLITE_OK)
            rc = meta_set(s, "closed_at", now);
        if (rc == SQLITE_OK)
            rc = meta_set(s, "clean_shutdown", clean ? "1" : "0");
        if (rc == SQLITE_OK)
            rc = step_done(s->st[W_COMMIT]);
        if (rc != SQLITE_OK && !sqlite3_get_autocommit(s->db))
            step_done(s->st[W_ROLLBACK]);
        stat_add_ll(rc == SQLITE_OK ? &s->committed : &s->lost, s->pending);
        s->pending = 0;
        if (s->ins && rc == SQLITE_OK)
            ins_committed(s);
        else if (s->ins)
            ins_rolled_back(s);
    }
    free_store(s);
}

double store_last_t(const store_t *s)
{
    return s ? s->last_t : -INFINITY;
}
