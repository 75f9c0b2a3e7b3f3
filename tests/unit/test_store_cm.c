/* The condition-monitoring series of the store (storage/store.h,
 * store_cm_*): round trip with NULL for NaN, the list, many series,
 * decimation against a direct computation, latest and first rows, bad
 * inputs, a rolled-back transaction, retention, and the upgrade of a
 * schema-2 file. Every database is a mkstemp file under /tmp, removed after. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>
#include <sqlite3.h>

#include "common/err.h"
#include "storage/store.h"
#include "tests/unit/tmpdb.h"

#define T0  1700000000.0
#define NCH 2

static const char *const names[NCH] = {"a", "b"};

typedef struct {
    char path[64];
} fx_t;

static int setup(void **state)
{
    fx_t *f = calloc(1, sizeof *f);
    if (tmpdb_make(f->path, sizeof f->path, "test_store_cm") != 0)
        return -1;
    *state = f;
    return 0;
}

static int teardown(void **state)
{
    fx_t *f = *state;
    tmpdb_remove(f->path);
    free(f);
    return 0;
}

static store_config_t config(const char *path)
{
    return (store_config_t){.path = path,
                            .n_channels = NCH,
                            .channels = names,
                            .rate_hz = 10,
                            .retention_raw_s = 86400,
                            .retention_1s_s = 86400,
                            .retention_1m_s = 86400};
}

static store_t *open_ok(const store_config_t *cfg)
{
    char why[512] = "";
    bool crashed;
    store_t *s = store_open(cfg, &crashed, why, sizeof why);
    if (!s)
        fail_msg("store_open: %s", why);
    return s;
}

static store_reader_t *reader_ok(const char *path)
{
    char why[512] = "";
    store_reader_t *r = store_reader_open(path, why, sizeof why);
    if (!r)
        fail_msg("store_reader_open: %s", why);
    return r;
}

static long long sql_int(const char *path, const char *sql)
{
    sqlite3 *db;
    assert_int_equal(sqlite3_open_v2(path, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
    sqlite3_stmt *st;
    assert_int_equal(sqlite3_prepare_v2(db, sql, -1, &st, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_step(st), SQLITE_ROW);
    long long v = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
    sqlite3_close(db);
    return v;
}

static void sql_exec(const char *path, const char *sql)
{
    sqlite3 *db;
    assert_int_equal(sqlite3_open(path, &db), SQLITE_OK);
    char *msg = NULL;
    if (sqlite3_exec(db, sql, NULL, NULL, &msg) != SQLITE_OK)
        fail_msg("%s: %s", sql, msg);
    sqlite3_close(db);
}

/* Round trip: values to the millisecond, NaN as NULL (no row lost), units, the list. */
static void test_round_trip(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg);
    assert_int_equal(store_cm_put(s, "fatigue.s1.damage", "1", T0 + 0.0004, 1e-9), 0);
    assert_int_equal(store_cm_put(s, "fatigue.s1.damage", "1", T0 + 10, 2.5e-9), 0);
    assert_int_equal(store_cm_put(s, "fatigue.s1.damage", "1", T0 + 20, NAN), 0);
    assert_int_equal(store_cm_put(s, "mode.x.1.freq_hz", "Hz", T0 + 10, 41.25), 0);
    /* the same millisecond replaces */
    assert_int_equal(store_cm_put(s, "mode.x.1.freq_hz", "Hz", T0 + 10.0001, 42.5), 0);
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM cm_series"), 4);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM cm_series WHERE value IS NULL"), 1);
    assert_int_equal(sql_int(f->path, "SELECT min(t) FROM cm_series"), 1700000000000LL);

    store_reader_t *r = reader_ok(f->path);
    double t[8], v[8];
    char why[256];
    assert_int_equal(store_cm_read(r, "fatigue.s1.damage", T0, T0 + 100, 10, t, v, why, sizeof why),
                     3);
    assert_true(t[0] == T0 && v[0] == 1e-9);
    assert_true(t[1] == T0 + 10 && v[1] == 2.5e-9);
    assert_true(t[2] == T0 + 20 && isnan(v[2]));
    /* [from, to): the row at to is out */
    assert_int_equal(store_cm_read(r, "fatigue.s1.damage", T0, T0 + 20, 10, t, v, why, sizeof why),
                     2);
    assert_int_equal(store_cm_read(r, "mode.x.1.freq_hz", T0, T0 + 100, 10, t, v, why, sizeof why),
                     1);
    assert_true(v[0] == 42.5);
    /* empty range, unknown series */
    assert_int_equal(
        store_cm_read(r, "fatigue.s1.damage", T0 + 30, T0 + 100, 10, t, v, why, sizeof why), 0);
    assert_int_equal(store_cm_read(r, "nope", T0, T0 + 100, 10, t, v, why, sizeof why),
                     TD_ENOTFOUND);
    assert_non_null(strstr(why, "nope"));
    store_cm_info_t info[4];
    assert_int_equal(store_cm_list(r, info, 4, why, sizeof why), 2);
    assert_string_equal(info[0].name, "fatigue.s1.damage");
    assert_string_equal(info[0].unit, "1");
    assert_string_equal(info[1].name, "mode.x.1.freq_hz");
    assert_string_equal(info[1].unit, "Hz");
    assert_int_equal(store_cm_list(r, info, 1, why, sizeof why), 2); /* counts past max */
    store_reader_close(r);
}

/* Latest at or before t, and the first row. */
static void test_latest_first(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg);
    for (int i = 0; i < 5; i++)
        assert_int_equal(store_cm_put(s, "d", "1", T0 + 10 * i, i * 0.5), 0);
    assert_int_equal(store_commit(s), 0);
    store_reader_t *r = reader_ok(f->path);
    double t, v;
    assert_int_equal(store_cm_latest(r, "d", INFINITY, &t, &v), 0);
    assert_true(t == T0 + 40 && v == 2.0);
    assert_int_equal(store_cm_latest(r, "d", T0 + 25, &t, &v), 0);
    assert_true(t == T0 + 20 && v == 1.0);
    assert_int_equal(store_cm_latest(r, "d", T0 + 20, &t, &v), 0); /* at t counts */
    assert_true(t == T0 + 20);
    assert_int_equal(store_cm_latest(r, "d", T0 - 1, &t, &v), TD_ENOTFOUND);
    assert_int_equal(store_cm_latest(r, "d", NAN, &t, &v), TD_EINVAL);
    assert_int_equal(store_cm_latest(r, "x", INFINITY, &t, &v), TD_ENOTFOUND);
    assert_int_equal(store_cm_first(r, "d", &t, &v), 0);
    assert_true(t == T0 && v == 0.0);
    assert_int_equal(store_cm_first(r, "x", &t, &v), TD_ENOTFOUND);
    /* a reader sees the writer's next commit, not its open transaction */
    assert_int_equal(store_cm_put(s, "d", "1", T0 + 50, 9.0), 0);
    assert_int_equal(store_cm_latest(r, "d", INFINITY, &t, &v), 0);
    assert_true(t == T0 + 40);
    assert_int_equal(store_commit(s), 0);
    assert_int_equal(store_cm_latest(r, "d", INFINITY, &t, &v), 0);
    assert_true(t == T0 + 50 && v == 9.0);
    store_reader_close(r);
    store_close(s, true);
}

/* Decimation: points buckets over [from, to), each the last row it holds;
 * computed here from the rows themselves. */
static void test_decimation(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg);
    enum { N = 1000 };
    for (int i = 0; i < N; i++) /* every 10 s, a cumulative series with gaps (NaN) */
        assert_int_equal(store_cm_put(s, "c", "1", T0 + 10.0 * i, i % 97 == 5 ? NAN : i * 1e-6), 0);
    assert_int_equal(store_commit(s), 0);
    store_reader_t *r = reader_ok(f->path);
    double t[100], v[100];
    char why[256];
    const double from = T0 + 3, to = T0 + 10.0 * N; /* the first row is before from */
    const int P = 37;
    long n = store_cm_read(r, "c", from, to, P, t, v, why, sizeof why);
    /* expected: for each bucket k of width (to - from) / P, the last row in it */
    int64_t fm = (int64_t)ceil(from * 1e3), um = (int64_t)ceil(to * 1e3);
    long k_n = 0;
    int last_b = -1;
    double et[100], ev[100];
    for (int i = 1; i < N; i++) {
        int64_t tm = (int64_t)llround((T0 + 10.0 * i) * 1e3);
        int b = (int)((tm - fm) * P / (um - fm));
        double val = i % 97 == 5 ? NAN : i * 1e-6;
        if (b != last_b)
            k_n++;
        et[k_n - 1] = (double)tm / 1e3;
        ev[k_n - 1] = val;
        last_b = b;
    }
    assert_int_equal(n, k_n);
    assert_int_equal(n, P); /* every bucket holds rows here */
    for (long i = 0; i < n; i++) {
        assert_true(t[i] == et[i]);
        assert_true((isnan(v[i]) && isnan(ev[i])) || v[i] == ev[i]);
        if (i)
            assert_true(t[i] > t[i - 1]);
    }
    /* as many points as rows or more: every row */
    n = store_cm_read(r, "c", T0, T0 + 10.0 * 100, 100, t, v, why, sizeof why);
    assert_int_equal(n, 100);
    for (int i = 0; i < 100; i++)
        assert_true(t[i] == T0 + 10.0 * i);
    /* sparse buckets: a range with 3 rows and points 2 gives at most 2, the last of each */
    n = store_cm_read(r, "c", T0, T0 + 30, 2, t, v, why, sizeof why);
    assert_int_equal(n, 2);
    assert_true(t[0] == T0 + 10 && t[1] == T0 + 20);
    store_reader_close(r);
    store_close(s, true);
}

/* Many series: ids stay apart past the writer's cache of ids. */
static void test_many_series(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg);
    enum { M = 300 };
    char name[32];
    for (int k = 0; k < 3; k++)
        for (int i = 0; i < M; i++) {
            snprintf(name, sizeof name, "s%03d", i);
            assert_int_equal(store_cm_put(s, name, "u", T0 + k, i * 10 + k), 0);
        }
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    s = open_ok(&cfg); /* known series found again, not created twice */
    assert_int_equal(store_cm_put(s, "s299", "u", T0 + 5, -1), 0);
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM cm_series_names"), M);
    store_reader_t *r = reader_ok(f->path);
    char why[256];
    assert_int_equal(store_cm_list(r, NULL, 0, why, sizeof why), M);
    double t[8], v[8];
    for (int i = 0; i < M; i += 37) {
        snprintf(name, sizeof name, "s%03d", i);
        assert_int_equal(store_cm_read(r, name, T0, T0 + 3, 8, t, v, why, sizeof why), 3);
        for (int k = 0; k < 3; k++)
            assert_true(v[k] == i * 10 + k);
    }
    assert_int_equal(store_cm_latest(r, "s299", INFINITY, t, v), 0);
    assert_true(v[0] == -1);
    store_reader_close(r);
}

static void test_bad_inputs(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg);
    assert_int_equal(store_cm_put(s, "", "1", T0, 1), TD_EINVAL);
    assert_int_equal(store_cm_put(s, "a b", "1", T0, 1), TD_EINVAL);
    assert_int_equal(store_cm_put(s, NULL, "1", T0, 1), TD_EINVAL);
    char longname[STORE_CM_NAME_MAX + 1];
    memset(longname, 'x', sizeof longname - 1);
    longname[sizeof longname - 1] = '\0';
    assert_int_equal(store_cm_put(s, longname, "1", T0, 1), TD_EINVAL);
    longname[STORE_CM_NAME_MAX - 1] = '\0'; /* 95 characters: fits */
    assert_int_equal(store_cm_put(s, longname, "1", T0, 1), 0);
    assert_int_equal(store_cm_put(s, "a", "a unit too long!", T0, 1), TD_EINVAL);
    assert_int_equal(store_cm_put(s, "a", "1", NAN, 1), TD_EINVAL);
    assert_int_equal(store_cm_put(s, "a", "1", -1, 1), TD_EINVAL);
    assert_int_equal(store_cm_put(s, "a", "1", 1e13, 1), TD_EINVAL);
    assert_int_equal(store_cm_put(s, "a", "1", T0, INFINITY), TD_EINVAL);
    assert_int_equal(store_cm_put(NULL, "a", "1", T0, 1), TD_EINVAL);
    assert_int_equal(store_commit(s), 0);
    store_reader_t *r = reader_ok(f->path);
    double t[2], v[2];
    char why[256];
    assert_int_equal(store_cm_read(r, longname, T0, T0 + 1, 0, t, v, why, sizeof why), TD_EINVAL);
    assert_int_equal(store_cm_read(r, longname, T0, T0 + 1, 10001, t, v, why, sizeof why),
                     TD_EINVAL);
    assert_int_equal(store_cm_read(r, longname, T0 + 1, T0, 2, t, v, why, sizeof why), TD_EINVAL);
    assert_int_equal(store_cm_read(r, longname, NAN, T0, 2, t, v, why, sizeof why), TD_EINVAL);
    assert_int_equal(store_cm_read(r, longname, T0, T0 + 1, 2, t, v, why, sizeof why), 1);
    assert_int_equal(store_cm_read(r, "a b", T0, T0 + 1, 2, t, v, why, sizeof why), TD_ENOTFOUND);
    assert_int_equal(store_cm_list(r, NULL, 1, why, sizeof why), TD_EINVAL);
    store_reader_close(r);
    store_close(s, true);
}

/* A failed write rolls the series back with the rest: a series created in
 * the lost transaction is created again, with its own id. */
static void test_rollback(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg);
    assert_int_equal(store_cm_put(s, "kept", "1", T0, 1), 0);
    assert_int_equal(store_commit(s), 0);
    long long pages = sql_int(f->path, "PRAGMA page_count");
    assert_int_equal(store_set_max_pages(s, pages), 0);
    int rc = 0;
    char name[32];
    for (int i = 0; i < 5000 && rc == 0; i++) { /* new series until the file is full */
        snprintf(name, sizeof name, "lost%04d", i);
        rc = store_cm_put(s, name, "1", T0 + i, i);
        if (rc == 0 && i % 100 == 99)
            rc = store_commit(s);
    }
    assert_int_equal(rc, TD_EFULL);
    assert_int_equal(store_set_max_pages(s, 1 << 30), 0);
    assert_int_equal(store_cm_put(s, "lost0000", "1", T0 + 1, 7), 0);
    assert_int_equal(store_cm_put(s, "kept", "1", T0 + 1, 2), 0);
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    store_reader_t *r = reader_ok(f->path);
    double t[4], v[4];
    char why[256];
    assert_int_equal(store_cm_read(r, "lost0000", T0, T0 + 10, 4, t, v, why, sizeof why) >= 1,
                     true);
    assert_int_equal(store_cm_latest(r, "lost0000", INFINITY, t, v), 0);
    assert_true(v[0] == 7);
    assert_int_equal(store_cm_read(r, "kept", T0, T0 + 10, 4, t, v, why, sizeof why), 2);
    assert_true(v[0] == 1 && v[1] == 2);
    store_reader_close(r);
    /* no row without its name: ids of the lost transaction were not kept */
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM cm_series WHERE series NOT IN "
                                      "(SELECT id FROM cm_series_names)"),
                     0);
    assert_int_equal(sql_int(f->path, "SELECT count(DISTINCT series) FROM cm_series"),
                     sql_int(f->path, "SELECT count(*) FROM cm_series_names"));
}

/* Retention: rows older than retention_cm_s go, in bounded batches; 0 keeps all. */
static void test_retention(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    cfg.retention_cm_s = 100;
    store_t *s = open_ok(&cfg);
    for (int i = 0; i < 50; i++) {
        assert_int_equal(store_cm_put(s, "x", "1", T0 + 10 * i, i), 0);
        assert_int_equal(store_cm_put(s, "y", "1", T0 + 10 * i, i), 0);
    }
    assert_int_equal(store_commit(s), 0);
    /* now = T0 + 500: rows at t <= T0 + 400 go (41 per series) */
    int total = 0, d;
    while ((d = store_retention(s, T0 + 500, 15)) > 0) {
        assert_true(d <= 15);
        total += d;
        assert_int_equal(store_commit(s), 0);
    }
    assert_int_equal(d, 0);
    assert_int_equal(total, 82);
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM cm_series"), 18);
    assert_int_equal(sql_int(f->path, "SELECT min(t) FROM cm_series"), 1700000410000LL);
    cfg.retention_cm_s = 0;
    s = open_ok(&cfg);
    assert_int_equal(store_retention(s, T0 + 1e6, 1000), 0);
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM cm_series"), 18);
    cfg.retention_cm_s = NAN;
    char why[256];
    assert_null(store_open(&cfg, NULL, why, sizeof why));
    assert_non_null(strstr(why, "retention_cm_s"));
}

/* A schema-2 file (no cm tables) is upgraded at open to 3, its rows kept;
 * a reader of it before the upgrade finds no series. */
static void test_upgrade_v2(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg);
    assert_int_equal(store_event(s, T0, "k", "m"), 0);
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    sql_exec(f->path, "DROP TABLE cm_series; DROP TABLE cm_series_names; UPDATE meta SET value "
                      "= '2' WHERE key = 'schema_version';");
    store_reader_t *r = reader_ok(f->path);
    char why[256];
    double t[2], v[2];
    assert_int_equal(store_cm_list(r, NULL, 0, why, sizeof why), 0);
    assert_int_equal(store_cm_read(r, "x", T0, T0 + 1, 2, t, v, why, sizeof why), TD_ENOTFOUND);
    assert_int_equal(store_cm_latest(r, "x", INFINITY, t, v), TD_ENOTFOUND);
    store_reader_close(r);
    store_probe_t pr;
    assert_int_equal(store_probe(&cfg, NULL, &pr, why, sizeof why), 0);
    assert_int_equal(pr.schema_version, 2);
    s = open_ok(&cfg);
    assert_int_equal(store_cm_put(s, "x", "1", T0, 3), 0);
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    assert_int_equal(sql_int(f->path, "SELECT value FROM meta WHERE key = 'schema_version'"), 3);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM events WHERE kind = 'k'"), 1);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM cm_series"), 1);
    /* a version beyond this build's is refused */
    sql_exec(f->path, "UPDATE meta SET value = '4' WHERE key = 'schema_version'");
    assert_null(store_open(&cfg, NULL, why, sizeof why));
    assert_non_null(strstr(why, "this build reads 1 to 3"));
}

#define T(fn) cmocka_unit_test_setup_teardown(fn, setup, teardown)

int main(void)
{
    const struct CMUnitTest tests[] = {
        T(test_round_trip), T(test_latest_first), T(test_decimation), T(test_many_series),
        T(test_bad_inputs), T(test_rollback),     T(test_retention),  T(test_upgrade_v2),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
