/* The condition-monitoring series (storage/store.h): named slow series in
 * cm_series / cm_series_names, written by the writer in its transaction,
 * read by readers with optional decimation, cut by retention. */
#include "storage/internal.h"

#include <stdio.h>
#include <string.h>

#include "common/err.h"

static const char *const cm_writer_sql[CM_W_N] = {
    [CM_W_NAME_GET] = "SELECT id FROM cm_series_names WHERE name = ?1",
    [CM_W_NAME_INS] = "INSERT INTO cm_series_names(name, unit) VALUES(?1, ?2)",
    [CM_W_PUT] = "INSERT OR REPLACE INTO cm_series(series, t, value) VALUES(?1, ?2, ?3)",
    [CM_W_IDS] = "SELECT id FROM cm_series_names ORDER BY id",
    [CM_W_DEL] = ("DELETE FROM cm_series WHERE series = ?3 AND t IN (SELECT t FROM cm_series "
                  "WHERE series = ?3 AND t <= ?1 ORDER BY t LIMIT ?2)"),
};

static const char *const cm_reader_sql[CM_R_N] = {
    [CM_R_LIST] = "SELECT name, unit FROM cm_series_names ORDER BY name",
    [CM_R_ID] = "SELECT id FROM cm_series_names WHERE name = ?1",
    [CM_R_COUNT] = "SELECT count(*) FROM cm_series WHERE series = ?1 AND t >= ?2 AND t < ?3",
    [CM_R_ROWS] = "SELECT t, value FROM cm_series WHERE series = ?1 AND t >= ?2 AND t < ?3 "
                  "ORDER BY t",
    /* a bare column beside max(): SQLite takes it from the row holding the maximum */
    [CM_R_BUCKETS] = "SELECT max(t), value FROM cm_series WHERE series = ?1 AND t >= ?2 AND t < ?3 "
                     "GROUP BY (t - ?2) * ?4 / (?3 - ?2) ORDER BY 1",
    [CM_R_LATEST] = "SELECT t, value FROM cm_series WHERE series = ?1 AND t <= ?2 "
                    "ORDER BY t DESC LIMIT 1",
    [CM_R_FIRST] = "SELECT t, value FROM cm_series WHERE series = ?1 ORDER BY t LIMIT 1",
};

#define T_MAX_MS 9.0e15 /* well inside int64 and exact in a double */

int cm_prepare(store_t *s)
{
    for (int i = 0; i < CM_W_N; i++) {
        int rc = sqlite3_prepare_v2(s->db, cm_writer_sql[i], -1, &s->cm_st[i], NULL);
        if (rc != SQLITE_OK)
            return rc;
    }
    return SQLITE_OK;
}

bool store_cm_name_ok(const char *name)
{
    if (!name)
        return false;
    size_t n = 0;
    for (const char *p = name; *p; p++, n++) {
        char c = *p;
        if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
              c == '_' || c == '.' || c == '-'))
            return false;
    }
    return n >= 1 && n < STORE_CM_NAME_MAX;
}

/* The id of series name, created (with unit) when the file has none. SQLite code. */
static int series_id(store_t *s, const char *name, const char *unit, int64_t *id)
{
    for (int i = 0; i < s->cm_n; i++)
        if (!strcmp(s->cm_ids[i].name, name)) {
            *id = s->cm_ids[i].id;
            return SQLITE_OK;
        }
    sqlite3_stmt *g = s->cm_st[CM_W_NAME_GET];
    sqlite3_bind_text(g, 1, name, -1, SQLITE_STATIC);
    int rc = sqlite3_step(g);
    if (rc == SQLITE_ROW)
        *id = sqlite3_column_int64(g, 0);
    sqlite3_reset(g);
    if (rc == SQLITE_DONE) {
        sqlite3_stmt *ins = s->cm_st[CM_W_NAME_INS];
        sqlite3_bind_text(ins, 1, name, -1, SQLITE_STATIC);
        sqlite3_bind_text(ins, 2, unit ? unit : "", -1, SQLITE_STATIC);
        rc = step_done(ins);
        if (rc != SQLITE_OK)
            return rc;
        *id = sqlite3_last_insert_rowid(s->db);
    } else if (rc != SQLITE_ROW)
        return rc;
    if (s->cm_n < CM_CACHE) {
        snprintf(s->cm_ids[s->cm_n].name, STORE_CM_NAME_MAX, "%s", name);
        s->cm_ids[s->cm_n++].id = *id;
    }
    return SQLITE_OK;
}

int store_cm_put(store_t *s, const char *series, const char *unit, double t, double v)
{
    if (!s || !store_cm_name_ok(series) || (unit && strlen(unit) >= STORE_CM_UNIT_MAX) ||
        !isfinite(t) || t < 0 || t * 1e3 > T_MAX_MS || isinf(v))
        return TD_EINVAL;
    int rc = ensure_txn(s);
    int64_t id = 0;
    if (rc == SQLITE_OK)
        rc = series_id(s, series, unit, &id);
    if (rc != SQLITE_OK)
        return write_failed(s, rc);
    sqlite3_stmt *p = s->cm_st[CM_W_PUT];
    sqlite3_bind_int64(p, 1, id);
    sqlite3_bind_int64(p, 2, llround(t * 1e3));
    if (isnan(v))
        sqlite3_bind_null(p, 3);
    else
        sqlite3_bind_double(p, 3, v);
    rc = step_done(p);
    return rc == SQLITE_OK ? 0 : write_failed(s, rc);
}

long cm_retention(store_t *s, double now_unix, int max_rows)
{
    double last = (now_unix - s->retention_cm) * 1e3;
    if (!(last > 0))
        return 0;
    int64_t ids[CM_CACHE];
    int n = 0, rc;
    sqlite3_stmt *q = s->cm_st[CM_W_IDS];
    while ((rc = sqlite3_step(q)) == SQLITE_ROW)
        if (n < CM_CACHE)
            ids[n++] = sqlite3_column_int64(q, 0);
    sqlite3_reset(q);
    if (rc != SQLITE_DONE)
        return -rc;
    long total = 0;
    sqlite3_stmt *d = s->cm_st[CM_W_DEL];
    for (int i = 0; i < n && total < max_rows; i++) {
        sqlite3_bind_int64(d, 1, (int64_t)floor(last));
        sqlite3_bind_int(d, 2, max_rows - (int)total);
        sqlite3_bind_int64(d, 3, ids[i]);
        rc = step_done(d);
        if (rc != SQLITE_OK)
            return -rc;
        total += sqlite3_changes(s->db);
    }
    return total;
}

/* ---- readers ---- */

/* The reader's statement k, prepared at its first use. SQLite code (an
 * older file without the tables: SQLITE_ERROR). */
static int rstmt(store_reader_t *r, int k, sqlite3_stmt **out)
{
    sqlite3_stmt **st = reader_cm_st(r);
    if (!st[k]) {
        int rc = sqlite3_prepare_v2(reader_db(r), cm_reader_sql[k], -1, &st[k], NULL);
        if (rc != SQLITE_OK)
            return rc;
    }
    *out = st[k];
    return SQLITE_OK;
}

/* Whether the file has the series' tables (schema 3). */
static bool has_tables(store_reader_t *r)
{
    sqlite3_stmt *st;
    return rstmt(r, CM_R_ID, &st) == SQLITE_OK;
}

/* The id of series into *id: 0, TD_ENOTFOUND, or another code. */
static int find_id(store_reader_t *r, const char *series, int64_t *id)
{
    if (!store_cm_name_ok(series) || !has_tables(r))
        return TD_ENOTFOUND;
    sqlite3_stmt *st;
    int rc = rstmt(r, CM_R_ID, &st);
    if (rc != SQLITE_OK)
        return store_td(rc);
    sqlite3_bind_text(st, 1, series, -1, SQLITE_TRANSIENT);
    rc = sqlite3_step(st);
    if (rc == SQLITE_ROW)
        *id = sqlite3_column_int64(st, 0);
    sqlite3_reset(st);
    if (rc == SQLITE_ROW)
        return 0;
    if (rc == SQLITE_DONE)
        return TD_ENOTFOUND;
    return store_td(rc) ? store_td(rc) : TD_EIO;
}

static double col_value(sqlite3_stmt *st, int i)
{
    return sqlite3_column_type(st, i) == SQLITE_NULL ? NAN : sqlite3_column_double(st, i);
}

int store_cm_list(store_reader_t *r, store_cm_info_t *out, int max, char *why, size_t why_len)
{
    if (!r || max < 0 || (max > 0 && !out)) {
        td_why(why, why_len, "cm list: bad arguments");
        return TD_EINVAL;
    }
    if (!has_tables(r))
        return 0;
    sqlite3_stmt *st;
    int rc = rstmt(r, CM_R_LIST, &st);
    if (rc != SQLITE_OK)
        return sql_fail(reader_db(r), rc, "cm series", why, why_len);
    int n = 0;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
        if (n < max) {
            const char *name = (const char *)sqlite3_column_text(st, 0);
            const char *unit = (const char *)sqlite3_column_text(st, 1);
            snprintf(out[n].name, sizeof out[n].name, "%s", name ? name : "");
            snprintf(out[n].unit, sizeof out[n].unit, "%s", unit ? unit : "");
        }
        n++;
    }
    sqlite3_reset(st);
    if (rc != SQLITE_DONE)
        return sql_fail(reader_db(r), rc, "cm series", why, why_len);
    return n;
}

long store_cm_read(store_reader_t *r, const char *series, double from, double to, int points,
                   double *t, double *v, char *why, size_t why_len)
{
    if (!r || !t || !v || !isfinite(from) || !isfinite(to) || !(from < to) || points < 1 ||
        points > POINTS_MAX) {
        td_why(why, why_len, "cm read: need from < to (finite) and points in [1, %d]", POINTS_MAX);
        return TD_EINVAL;
    }
    int64_t id = 0;
    int e = find_id(r, series, &id);
    if (e) {
        if (e == TD_ENOTFOUND)
            td_why(why, why_len, "series '%.96s': not in the file", series ? series : "");
        else
            td_why(why, why_len, "series '%.96s': %s", series, sqlite3_errmsg(reader_db(r)));
        return e;
    }
    int64_t f = (int64_t)ceil(from * 1e3), u = (int64_t)ceil(to * 1e3);
    if (u <= f)
        u = f + 1;
    sqlite3_stmt *c;
    int rc = rstmt(r, CM_R_COUNT, &c);
    if (rc != SQLITE_OK)
        return sql_fail(reader_db(r), rc, "cm read", why, why_len);
    sqlite3_bind_int64(c, 1, id);
    sqlite3_bind_int64(c, 2, f);
    sqlite3_bind_int64(c, 3, u);
    rc = sqlite3_step(c);
    long long rows = rc == SQLITE_ROW ? sqlite3_column_int64(c, 0) : 0;
    sqlite3_reset(c);
    if (rc != SQLITE_ROW)
        return sql_fail(reader_db(r), rc, "cm read", why, why_len);
    bool all = rows <= points;
    sqlite3_stmt *st;
    rc = rstmt(r, all ? CM_R_ROWS : CM_R_BUCKETS, &st);
    if (rc != SQLITE_OK)
        return sql_fail(reader_db(r), rc, "cm read", why, why_len);
    sqlite3_bind_int64(st, 1, id);
    sqlite3_bind_int64(st, 2, f);
    sqlite3_bind_int64(st, 3, u);
    if (!all)
        sqlite3_bind_int(st, 4, points);
    long n = 0;
    while (n < points && (rc = sqlite3_step(st)) == SQLITE_ROW) {
        t[n] = (double)sqlite3_column_int64(st, 0) / 1e3;
        v[n++] = col_value(st, 1);
    }
    if (n == points)
        rc = SQLITE_DONE;
    sqlite3_reset(st);
    if (rc != SQLITE_DONE)
        return sql_fail(reader_db(r), rc, "cm read", why, why_len);
    return n;
}

/* One row of statement k for series (LATEST: bound t_ms). */
static int one_row(store_reader_t *r, int k, const char *series, int64_t t_ms, double *t_out,
                   double *v)
{
    if (!r || !t_out || !v)
        return TD_EINVAL;
    int64_t id = 0;
    int e = find_id(r, series, &id);
    if (e)
        return e;
    sqlite3_stmt *st;
    int rc = rstmt(r, k, &st);
    if (rc != SQLITE_OK)
        return store_td(rc) ? store_td(rc) : TD_EIO;
    sqlite3_bind_int64(st, 1, id);
    if (k == CM_R_LATEST)
        sqlite3_bind_int64(st, 2, t_ms);
    rc = sqlite3_step(st);
    if (rc == SQLITE_ROW) {
        *t_out = (double)sqlite3_column_int64(st, 0) / 1e3;
        *v = col_value(st, 1);
    }
    sqlite3_reset(st);
    if (rc == SQLITE_ROW)
        return 0;
    if (rc == SQLITE_DONE)
        return TD_ENOTFOUND;
    return store_td(rc) ? store_td(rc) : TD_EIO;
}

int store_cm_latest(store_reader_t *r, const char *series, double t, double *t_out, double *v)
{
    if (isnan(t))
        return TD_EINVAL;
    double ms = t * 1e3;
    int64_t lim = ms >= T_MAX_MS ? (int64_t)T_MAX_MS : ms < 0 ? -1 : (int64_t)floor(ms);
    return one_row(r, CM_R_LATEST, series, lim, t_out, v);
}

int store_cm_first(store_reader_t *r, const char *series, double *t_out, double *v)
{
    return one_row(r, CM_R_FIRST, series, 0, t_out, v);
}
