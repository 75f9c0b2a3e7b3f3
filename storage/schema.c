/* Opening the store: configuration checks, the schema (created, checked,
 * upgraded from version 1), repair of what a crash leaves, pragmas. */
#include "storage/internal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/buf.h"
#include "common/err.h"

static int check_config(const store_config_t *cfg, char *why, size_t why_len)
{
    if (!cfg) {
        td_why(why, why_len, "cfg: NULL");
        return TD_EINVAL;
    }
    if (!cfg->path || !cfg->path[0]) {
        td_why(why, why_len, "path: empty");
        return TD_EINVAL;
    }
    if (cfg->n_channels < 1 || cfg->n_channels > STORE_MAX_CHANNELS || !cfg->channels) {
        td_why(why, why_len, "n_channels: must be in [1, %d]", STORE_MAX_CHANNELS);
        return TD_EINVAL;
    }
    if (!(cfg->rate_hz > 0 && cfg->rate_hz <= RATE_MAX_HZ)) {
        td_why(why, why_len, "rate_hz: must be in (0, %g]", RATE_MAX_HZ);
        return TD_EINVAL;
    }
    const double ret[3] = {cfg->retention_raw_s, cfg->retention_1s_s, cfg->retention_1m_s};
    static const char *const ret_name[3] = {"retention_raw_s", "retention_1s_s", "retention_1m_s"};
    for (int k = 0; k < 3; k++)
        if (isnan(ret[k])) {
            td_why(why, why_len, "%s: not a number", ret_name[k]);
            return TD_EINVAL;
        }
    for (int i = 0; i < cfg->n_channels; i++) {
        if (!name_ok(cfg->channels[i])) {
            td_why(why, why_len, "channels[%d]: must be 1 to %d characters of [A-Za-z0-9_.-]", i,
                   STORE_NAME_MAX - 1);
            return TD_EINVAL;
        }
        for (int j = 0; j < i; j++)
            if (!strcmp(cfg->channels[i], cfg->channels[j])) {
                td_why(why, why_len, "channels[%d]: duplicate \"%s\"", i, cfg->channels[i]);
                return TD_EINVAL;
            }
        if (cfg->units && cfg->units[i] && strlen(cfg->units[i]) >= STORE_NAME_MAX) {
            td_why(why, why_len, "units[%d]: longer than %d characters", i, STORE_NAME_MAX - 1);
            return TD_EINVAL;
        }
    }
    return 0;
}

/* A new file: the channel rows and the static meta keys (tables exist). */
static int fill_schema(store_t *s, const store_config_t *cfg, char *why, size_t why_len)
{
    sqlite3_stmt *st = NULL;
    int rc = sqlite3_prepare_v2(s->db, "INSERT INTO channels(id, name, unit) VALUES(?1, ?2, ?3)",
                                -1, &st, NULL);
    buf_t list = BUF_INIT;
    for (int c = 0; rc == SQLITE_OK && c < cfg->n_channels; c++) {
        sqlite3_bind_int(st, 1, c);
        sqlite3_bind_text(st, 2, cfg->channels[c], -1, SQLITE_STATIC);
        sqlite3_bind_text(st, 3, cfg->units && cfg->units[c] ? cfg->units[c] : "", -1,
                          SQLITE_STATIC);
        rc = step_done(st);
        buf_printf(&list, "%s%s", c ? "," : "", cfg->channels[c]);
    }
    sqlite3_finalize(st);
    if (rc != SQLITE_OK)
        return sql_fail(s->db, rc, "schema: channels", why, why_len);
    char buf[64];
    snprintf(buf, sizeof buf, "%d", SCHEMA_VERSION);
    rc = meta_set(s, "schema_version", buf);
    if (rc == SQLITE_OK)
        rc = buf_error(&list) ? SQLITE_NOMEM : meta_set(s, "channels", buf_str(&list));
    buf_reset(&list);
    snprintf(buf, sizeof buf, "%.17g", cfg->rate_hz);
    if (rc == SQLITE_OK)
        rc = meta_set(s, "rate_hz", buf);
    if (rc == SQLITE_OK)
        rc = meta_set(s, "closed_at", "");
    return rc == SQLITE_OK ? 0 : sql_fail(s->db, rc, "schema: meta", why, why_len);
}

/* Schema 1 to 2, inside store_open's transaction (all or nothing): rollup_1s
 * rebuilt with its key channel first (the rows are kept as they are). */
static int upgrade_v1(store_t *s, char *why, size_t why_len)
{
    static const char sql[] =
        "CREATE TABLE rollup_1s_v2(channel INTEGER NOT NULL, t INTEGER NOT NULL,"
        " count INTEGER NOT NULL, min REAL, max REAL, sum REAL, sumsq REAL,"
        " PRIMARY KEY(channel, t)) WITHOUT ROWID;"
        "INSERT INTO rollup_1s_v2 SELECT channel, t, count, min, max, sum, sumsq FROM rollup_1s;"
        "DROP TABLE rollup_1s;"
        "ALTER TABLE rollup_1s_v2 RENAME TO rollup_1s;"
        "UPDATE meta SET value = '2' WHERE key = 'schema_version';";
    char *msg = NULL;
    int rc = sqlite3_exec(s->db, sql, NULL, NULL, &msg);
    if (rc != SQLITE_OK) {
        td_why(why, why_len, "schema_version: upgrading the file from 1 to 2: %s",
               msg ? msg : sqlite3_errstr(rc));
        sqlite3_free(msg);
        return store_td(rc) ? store_td(rc) : TD_EIO;
    }
    return 0;
}

/* An existing file: a schema version this build reads (1 is upgraded), rate
 * and channel names in order. */
static int check_schema(store_t *s, const store_config_t *cfg, bool *crashed, char *why,
                        size_t why_len)
{
    char v[64];
    int rc = meta_get(s->db, "schema_version", v, sizeof v);
    if (rc != SQLITE_OK)
        return sql_fail(s->db, rc, "meta", why, why_len);
    if (!version_readable(cfg->path, v, why, why_len))
        return TD_ENOTSUP;
    if (atoi(v) == 1 && (rc = upgrade_v1(s, why, why_len)) != 0)
        return rc;
    rc = meta_get(s->db, "rate_hz", v, sizeof v);
    if (rc != SQLITE_OK)
        return sql_fail(s->db, rc, "meta", why, why_len);
    if (strtod(v, NULL) != cfg->rate_hz) {
        td_why(why, why_len, "rate_hz: file %s has %s, config %g", cfg->path, v, cfg->rate_hz);
        return TD_EINVAL;
    }
    sqlite3_stmt *st = NULL;
    rc = sqlite3_prepare_v2(s->db, "SELECT id, name FROM channels ORDER BY id", -1, &st, NULL);
    if (rc != SQLITE_OK)
        return sql_fail(s->db, rc, "channels", why, why_len);
    int n = 0, err = 0;
    while (!err && (rc = sqlite3_step(st)) == SQLITE_ROW) {
        const char *name = (const char *)sqlite3_column_text(st, 1);
        if (sqlite3_column_int(st, 0) != n) {
            td_why(why, why_len, "channels: ids in file %s are not 0..n-1", cfg->path);
            err = TD_EPARSE;
        } else if (n >= cfg->n_channels) {
            td_why(why, why_len, "channels: file %s has more than the %d of the config (\"%s\")",
                   cfg->path, cfg->n_channels, name ? name : "");
            err = TD_EINVAL;
        } else if (!name || strcmp(name, cfg->channels[n])) {
            td_why(why, why_len, "channels[%d]: file %s has \"%s\", config \"%s\"", n, cfg->path,
                   name ? name : "", cfg->channels[n]);
            err = TD_EINVAL;
        }
        n++;
    }
    sqlite3_finalize(st);
    if (err)
        return err;
    if (rc != SQLITE_DONE)
        return sql_fail(s->db, rc, "channels", why, why_len);
    if (n != cfg->n_channels) {
        td_why(why, why_len, "channels: file %s has %d, config %d (\"%s\" missing)", cfg->path, n,
               cfg->n_channels, cfg->channels[n]);
        return TD_EINVAL;
    }
    rc = meta_get(s->db, "clean_shutdown", v, sizeof v);
    if (rc != SQLITE_OK)
        return sql_fail(s->db, rc, "meta", why, why_len);
    *crashed = strcmp(v, "1") != 0;
    return 0;
}

/* Rebuilds what a crash can leave behind (idempotent after a clean close):
 * the 1 s row of each channel's newest chunk (written only when a second
 * completes) and the 1 min rows from the newest one on (written once a
 * minute). Also finds where appends continue. */
static int repair(store_t *s, char *why, size_t why_len)
{
    sqlite3_stmt *last = NULL, *last_1m = NULL, *redo_1m = NULL;
    int rc = sqlite3_prepare_v2(s->db,
                                "SELECT t0, off, n, data FROM raw WHERE channel = ?1 "
                                "ORDER BY t0 DESC LIMIT 1",
                                -1, &last, NULL);
    if (rc == SQLITE_OK)
        rc = sqlite3_prepare_v2(s->db, "SELECT max(t) FROM rollup_1m WHERE channel = ?1", -1,
                                &last_1m, NULL);
    if (rc == SQLITE_OK)
        rc =
            sqlite3_prepare_v2(s->db,
                               "INSERT OR REPLACE INTO rollup_1m(channel, t, count, min, max, sum,"
                               " sumsq) SELECT channel, t - t % 60, sum(count), min(min), max(max),"
                               " sum(sum), sum(sumsq) FROM rollup_1s WHERE channel = ?1 AND"
                               " t >= ?2 GROUP BY t - t % 60",
                               -1, &redo_1m, NULL);
    /* rebuilding a minute needs all of its seconds in the 1 s tier */
    bool redo_minutes = !(s->retention[1] > 0 && s->retention[1] < 120);
    for (int c = 0; rc == SQLITE_OK && c < s->nch; c++) {
        int64_t newest = -1; /* second of the channel's newest chunk */
        sqlite3_bind_int(last, 1, c);
        if ((rc = sqlite3_step(last)) == SQLITE_ROW) {
            newest = sqlite3_column_int64(last, 0);
            int n = sqlite3_column_int(last, 2);
            double end = (double)newest + sqlite3_column_double(last, 1) + (n - 1) / s->rate;
            s->last_t = end > s->last_t ? end : s->last_t;
            s->file_t0 = newest > s->file_t0 ? newest : s->file_t0;
            const void *blob = sqlite3_column_blob(last, 3);
            float *x = s->buf + (size_t)c * s->cap;
            if (n >= 1 && n < s->cap && blob &&
                !codec_decode(blob, (size_t)sqlite3_column_bytes(last, 3), n, x)) {
                agg_t a = agg_slice(x, 0, n);
                if (a.count > 0)
                    rc = bind_rollup(s->st[W_R1S], c, newest, &a);
            }
        }
        rc = rc == SQLITE_ROW || rc == SQLITE_DONE ? SQLITE_OK : rc;
        sqlite3_reset(last);
        if (rc != SQLITE_OK || !redo_minutes)
            continue;
        /* a crash loses at most the minute of the newest chunk and the one before;
         * older minutes are complete (bounded work however old the newest 1 min row) */
        bool have = newest >= 0;
        int64_t from = have ? minute_of(newest) - 60 : 0;
        sqlite3_bind_int(last_1m, 1, c);
        if (sqlite3_step(last_1m) == SQLITE_ROW && sqlite3_column_type(last_1m, 0) != SQLITE_NULL) {
            int64_t m = sqlite3_column_int64(last_1m, 0);
            from = !have || m > from ? m : from;
            have = true;
        }
        sqlite3_reset(last_1m);
        if (have) {
            sqlite3_bind_int(redo_1m, 1, c);
            sqlite3_bind_int64(redo_1m, 2, from);
            rc = step_done(redo_1m);
        }
    }
    sqlite3_finalize(last);
    sqlite3_finalize(last_1m);
    sqlite3_finalize(redo_1m);
    return rc == SQLITE_OK ? 0 : sql_fail(s->db, rc, "repair", why, why_len);
}

/* Runs a pragma and compares its single result with want (when non-NULL). */
static int pragma(sqlite3 *db, const char *sql, const char *want, char *why, size_t why_len)
{
    sqlite3_stmt *st = NULL;
    int rc = sqlite3_prepare_v2(db, sql, -1, &st, NULL);
    if (rc != SQLITE_OK)
        return sql_fail(db, rc, sql, why, why_len);
    rc = sqlite3_step(st);
    int err = 0;
    if (rc == SQLITE_ROW && want) {
        const char *got = (const char *)sqlite3_column_text(st, 0);
        if (!got || strcmp(got, want)) {
            td_why(why, why_len, "%s: got \"%s\", need \"%s\"", sql, got ? got : "", want);
            err = TD_ENOTSUP;
        }
    } else if (rc != SQLITE_ROW && rc != SQLITE_DONE)
        err = sql_fail(db, rc, sql, why, why_len);
    sqlite3_finalize(st);
    return err;
}

/* Smallest page size whose b-tree cells hold a whole second of raw samples
 * without overflow pages (cells up to (P - 12) * 64 / 255 - 23 bytes). */
static int page_size_for(double rate_hz)
{
    double row = 4 * ceil(rate_hz) + 48;
    for (int p = 4096; p < 65536; p *= 2)
        if ((p - 12) * 64 / 255 - 23 >= row)
            return p;
    return 65536;
}

static bool alloc_buffers(store_t *s)
{
    s->buf = malloc((size_t)s->nch * (size_t)s->cap * sizeof *s->buf);
    s->raw_buf = malloc(codec_bound(s->cap) > 1 + 4 * (size_t)s->cap ? codec_bound(s->cap)
                                                                     : 1 + 4 * (size_t)s->cap);
    s->enc = calloc((size_t)s->nch, sizeof *s->enc);
    s->acc = malloc((size_t)s->nch * sizeof *s->acc);
    s->c_acc = malloc((size_t)s->nch * sizeof *s->c_acc);
    if (!s->buf || !s->raw_buf || !s->enc || !s->acc || !s->c_acc)
        return false;
    for (int c = 0; c < s->nch; c++) {
        s->acc[c] = s->c_acc[c] = AGG_EMPTY;
        if (!(s->enc[c].buf = malloc(codec_bound(s->cap))))
            return false;
    }
    return true;
}

store_t *store_open(const store_config_t *cfg, bool *crashed, char *why, size_t why_len)
{
    bool crashed_local = false;
    if (!crashed)
        crashed = &crashed_local;
    *crashed = false;
    if (check_config(cfg, why, why_len))
        return NULL;
    store_t *s = calloc(1, sizeof *s);
    if (!s) {
        td_why(why, why_len, "store: out of memory");
        return NULL;
    }
    s->nch = cfg->n_channels;
    s->rate = cfg->rate_hz;
    s->retention[0] = cfg->retention_raw_s;
    s->retention[1] = cfg->retention_1s_s;
    s->retention[2] = cfg->retention_1m_s;
    s->cap = (int)ceil(2 * cfg->rate_hz) + 1;
    s->last_t = -INFINITY;
    s->file_t0 = -1;
    s->acc_minute = s->c_acc_minute = -1;
    if (!alloc_buffers(s)) {
        td_why(why, why_len, "store: out of memory");
        goto out_free;
    }
    char what[320];
    snprintf(what, sizeof what, "open %s", cfg->path);
    int rc = sqlite3_open_v2(
        cfg->path, &s->db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, NULL);
    if (rc != SQLITE_OK) {
        sql_fail(s->db, rc, what, why, why_len);
        goto out_free;
    }
    sqlite3_busy_timeout(s->db, BUSY_TIMEOUT_MS);
    /* page size and auto_vacuum take effect only before the first table (and before WAL);
     * journal_mode is the first statement that touches the file */
    char sql[2][64];
    snprintf(sql[0], sizeof sql[0], "PRAGMA page_size = %d", page_size_for(cfg->rate_hz));
    snprintf(sql[1], sizeof sql[1], "PRAGMA journal_size_limit = %d", JOURNAL_LIMIT);
    static const char *const settings[] = {
        "PRAGMA auto_vacuum = INCREMENTAL", "PRAGMA journal_mode = WAL",
        "PRAGMA synchronous = NORMAL", "PRAGMA secure_delete = OFF"};
    int err = pragma(s->db, sql[0], NULL, why, why_len);
    for (size_t i = 0; !err && i < sizeof settings / sizeof *settings; i++)
        err = pragma(s->db, settings[i], i == 1 ? "wal" : NULL, why, why_len);
    if (!err)
        err = pragma(s->db, sql[1], NULL, why, why_len);
    if (err) {
        if (err != TD_ENOTSUP) /* name the file: these are the first statements that read it */
            sql_fail(s->db, sqlite3_errcode(s->db), what, why, why_len);
        goto out_free;
    }
    for (int i = 0; i < W_FIRST_TABLE_STMT; i++) {
        rc = sqlite3_prepare_v2(s->db, store_writer_sql[i], -1, &s->st[i], NULL);
        if (rc != SQLITE_OK) {
            sql_fail(s->db, rc, store_writer_sql[i], why, why_len);
            goto out_free;
        }
    }
    rc = step_done(s->st[W_BEGIN]);
    if (rc != SQLITE_OK) {
        sql_fail(s->db, rc, what, why, why_len);
        goto out_free;
    }
    sqlite3_stmt *st = NULL;
    rc = sqlite3_prepare_v2(s->db, "SELECT count(*) FROM sqlite_master WHERE name = 'meta'", -1,
                            &st, NULL);
    if (rc == SQLITE_OK)
        rc = sqlite3_step(st);
    bool exists = rc == SQLITE_ROW && sqlite3_column_int(st, 0) > 0;
    sqlite3_finalize(st);
    if (rc != SQLITE_ROW) {
        sql_fail(s->db, rc, what, why, why_len);
        goto out_rollback;
    }
    if (!exists) {
        char *msg = NULL;
        rc = sqlite3_exec(s->db, store_schema_sql, NULL, NULL, &msg);
        if (rc != SQLITE_OK) {
            td_why(why, why_len, "schema: %s", msg ? msg : sqlite3_errstr(rc));
            sqlite3_free(msg);
            goto out_rollback;
        }
    }
    for (int i = W_FIRST_TABLE_STMT; i < W_N_STMT; i++) {
        rc = sqlite3_prepare_v2(s->db, store_writer_sql[i], -1, &s->st[i], NULL);
        if (rc != SQLITE_OK) {
            char w2[400];
            snprintf(w2, sizeof w2, "%s: not a torsiond store", what);
            sql_fail(s->db, rc, w2, why, why_len);
            goto out_rollback;
        }
    }
    if (exists ? check_schema(s, cfg, crashed, why, why_len) || repair(s, why, why_len)
               : fill_schema(s, cfg, why, why_len))
        goto out_rollback;
    char now[32];
    snprintf(now, sizeof now, "%.3f", store_wall_now());
    rc = meta_set(s, "clean_shutdown", "0");
    if (rc == SQLITE_OK)
        rc = meta_set(s, "opened_at", now);
    if (rc == SQLITE_OK)
        rc = step_done(s->st[W_COMMIT]);
    if (rc != SQLITE_OK) {
        sql_fail(s->db, rc, what, why, why_len);
        goto out_rollback;
    }
    sqlite3_stmt *ps = NULL;
    if (sqlite3_prepare_v2(s->db, "PRAGMA page_size", -1, &ps, NULL) == SQLITE_OK &&
        sqlite3_step(ps) == SQLITE_ROW)
        s->page_size = sqlite3_column_int64(ps, 0);
    sqlite3_finalize(ps);
    update_file_bytes(s);
    return s;

out_rollback:
    if (!sqlite3_get_autocommit(s->db))
        step_done(s->st[W_ROLLBACK]);
out_free:
    free_store(s);
    return NULL;
}
