/* What the daemon keeps in its database across restarts (daemon/persist.h):
 * the time-base rules a start applies to a file (wall clock at speed <= 1,
 * simulated above, a newest sample ahead of the wall clock), the setpoints
 * restored with the configuration's speed factor, their version and audit
 * rows when the start changes them, the ETag, the speed-factor check of a
 * change, and the JSON of a set. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>
#include <sqlite3.h>

#include "common/err.h"
#include "daemon/backend.h"
#include "daemon/persist.h"
#include "tests/unit/tmpdb.h"

#define NOW 1800000000.0

typedef struct {
    char path[64];
} fx_t;

static int setup(void **state)
{
    fx_t *f = calloc(1, sizeof *f);
    if (tmpdb_make(f->path, sizeof f->path, "test_persist") != 0)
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

static store_t *open_store(const char *path)
{
    store_config_t sc = {.path = path,
                         .n_channels = FRAME_N_CHANNELS,
                         .channels = frame_channel_names,
                         .units = frame_channel_units,
                         .rate_hz = 1000};
    char why[512] = "";
    store_t *st = store_open(&sc, NULL, why, sizeof why);
    if (!st)
        fail_msg("store_open: %s", why);
    return st;
}

/* A file whose newest sample is at t (and optionally a time base). */
static void make_file(const char *path, double t, const char *time_base)
{
    store_t *st = open_store(path);
    double v[FRAME_N_CHANNELS] = {0};
    assert_int_equal(store_append(st, t - 0.001, v), 0);
    assert_int_equal(store_append(st, t, v), 0);
    if (time_base)
        assert_int_equal(store_put_value(st, "time_base", time_base), 0);
    assert_int_equal(store_commit(st), 0);
    store_close(st, true);
}

static setpoints_t config(double speed)
{
    return (setpoints_t){.mode = CTL_SEMI_ACTIVE,
                         .damping_Nspm = 1125,
                         .epsilon = 3.947,
                         .c_base_Nspm = 1125,
                         .smoothing_s = 5e-3,
                         .k = 1,
                         .a = 1,
                         .load_kind = LOAD_SQUARE,
                         .seed = 1,
                         .speed_factor = speed};
}

/* persist_load on path; returns its code, why in why. */
static int load(const char *path, double speed, double now, persist_t *p, char *why, size_t len)
{
    store_t *st = open_store(path);
    setpoints_t c = config(speed);
    int rc = persist_load(p, st, path, &c, now, why, len);
    store_close(st, true);
    return rc;
}

static void test_new_file(void **state)
{
    fx_t *f = *state;
    store_t *st = open_store(f->path);
    setpoints_t c = config(1);
    persist_t p;
    char why[512] = "";
    assert_int_equal(persist_load(&p, st, f->path, &c, NOW, why, sizeof why), 0);
    assert_false(p.restored);
    assert_false(p.has_stored);
    assert_false(p.time_base_known);
    assert_int_equal(p.time_base, PERSIST_TIME_WALL);
    assert_int_equal(p.version, 0);
    assert_true(p.epoch_min == 0);
    assert_true(memcmp(&p.sp, &c, sizeof c) == 0);
    assert_string_equal(p.db_id, store_id(st));
    assert_int_equal(persist_save(&p, st, why, sizeof why), 0);
    assert_int_equal(p.version, 1);
    char v[512];
    assert_int_equal(store_get_value(st, "time_base", v, sizeof v), 0);
    assert_string_equal(v, "wall");
    assert_int_equal(store_get_value(st, "setpoints_version", v, sizeof v), 0);
    assert_string_equal(v, "1");
    assert_int_equal(store_get_value(st, "setpoints", v, sizeof v), 0);
    char *want = persist_setpoints_text(&c);
    assert_string_equal(v, want);
    free(want);
    /* a second save with nothing changed writes nothing */
    assert_int_equal(persist_save(&p, st, why, sizeof why), 0);
    assert_int_equal(p.version, 1);
    char etag[64], expect[64];
    persist_etag(&p, 1, etag, sizeof etag);
    snprintf(expect, sizeof expect, "\"sp-%.8s-1\"", store_id(st));
    assert_string_equal(etag, expect);
    store_close(st, true);
    /* a new file at speed > 1 holds simulated time */
    tmpdb_remove(f->path);
    st = open_store(f->path);
    c = config(4);
    assert_int_equal(persist_load(&p, st, f->path, &c, NOW, why, sizeof why), 0);
    assert_int_equal(p.time_base, PERSIST_TIME_SIMULATED);
    assert_int_equal(persist_save(&p, st, why, sizeof why), 0);
    store_close(st, true);
    assert_int_equal(load(f->path, 1, NOW, &p, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "holds simulated time"));
    assert_non_null(strstr(why, f->path));
}

/* The stored set comes back with the configuration's speed factor; the
 * difference is audited and bumps the version, so an ETag from before the
 * restart no longer matches. */
static void test_restore(void **state)
{
    fx_t *f = *state;
    store_t *st = open_store(f->path);
    setpoints_t s = config(1);
    s.epsilon = 2;
    s.mode = CTL_CONSTANT;
    s.load_kind = LOAD_STOCHASTIC;
    s.seed = 42;
    char *text = persist_setpoints_text(&s);
    assert_int_equal(store_put_value(st, "setpoints", text), 0);
    assert_int_equal(store_put_value(st, "setpoints_version", "17"), 0);
    assert_int_equal(store_put_value(st, "time_base", "wall"), 0);
    assert_int_equal(store_commit(st), 0);
    free(text);
    setpoints_t c = config(0.5);
    persist_t p;
    char why[512] = "";
    assert_int_equal(persist_load(&p, st, f->path, &c, NOW, why, sizeof why), 0);
    assert_true(p.restored && p.has_stored && p.time_base_known);
    assert_int_equal(p.version, 17);
    assert_true(p.sp.epsilon == 2 && p.sp.mode == CTL_CONSTANT && p.sp.seed == 42 &&
                p.sp.load_kind == LOAD_STOCHASTIC);
    assert_true(p.sp.speed_factor == 0.5); /* how this run is started */
    assert_true(p.stored.speed_factor == 1);
    assert_int_equal(persist_save(&p, st, why, sizeof why), 0);
    assert_int_equal(p.version, 18);
    store_close(st, true);
    sqlite3 *db;
    sqlite3_stmt *q;
    assert_int_equal(sqlite3_open_v2(f->path, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
    assert_int_equal(
        sqlite3_prepare_v2(db, "SELECT client, token, field, old, new FROM audit", -1, &q, NULL),
        SQLITE_OK);
    assert_int_equal(sqlite3_step(q), SQLITE_ROW);
    assert_string_equal((const char *)sqlite3_column_text(q, 0), "torsiond");
    assert_int_equal(sqlite3_column_type(q, 1), SQLITE_NULL);
    assert_string_equal((const char *)sqlite3_column_text(q, 2), "speed_factor");
    assert_string_equal((const char *)sqlite3_column_text(q, 3), "1");
    assert_string_equal((const char *)sqlite3_column_text(q, 4), "0.5");
    assert_int_equal(sqlite3_step(q), SQLITE_DONE); /* one row: the one field that changed */
    sqlite3_finalize(q);
    sqlite3_close(db);
    /* the same start again: nothing to record */
    st = open_store(f->path);
    assert_int_equal(persist_load(&p, st, f->path, &c, NOW, why, sizeof why), 0);
    assert_int_equal(p.version, 18);
    assert_int_equal(persist_save(&p, st, why, sizeof why), 0);
    assert_int_equal(p.version, 18);
    /* the engine refuses the stored set (this plant's limits): the configuration's */
    persist_use_config(&p, "setpoints.damping_Nspm: must be in [0, 100], got 1125");
    assert_non_null(strstr(p.note, "do not fit this plant"));
    assert_non_null(strstr(p.note, "setpoints.damping_Nspm"));
    assert_false(p.restored);
    assert_true(memcmp(&p.sp, &c, sizeof c) == 0);
    assert_int_equal(persist_save(&p, st, why, sizeof why), 0);
    assert_int_equal(p.version, 19);
    store_close(st, true);
    assert_int_equal(sqlite3_open_v2(f->path, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_prepare_v2(db, "SELECT count(*) FROM audit", -1, &q, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_step(q), SQLITE_ROW);
    assert_int_equal(sqlite3_column_int(q, 0), 1 + 3); /* epsilon, damping_mode, load */
    sqlite3_finalize(q);
    sqlite3_close(db);
    /* an unreadable stored set: the configuration's, said in the note */
    st = open_store(f->path);
    assert_int_equal(store_put_value(st, "setpoints", "{\"epsilon\": \"lots\"}"), 0);
    assert_int_equal(store_commit(st), 0);
    assert_int_equal(persist_load(&p, st, f->path, &c, NOW, why, sizeof why), 0);
    assert_false(p.restored);
    assert_non_null(strstr(p.note, "cannot be read"));
    assert_non_null(strstr(p.note, "setpoints.epsilon"));
    assert_int_equal(persist_save(&p, st, why, sizeof why), 0);
    assert_int_equal(p.version, 20);
    store_close(st, true);
}

/* Which file a start may use, and where its stamps begin. */
static void test_time_base(void **state)
{
    fx_t *f = *state;
    persist_t p;
    char why[512];
    /* a real-time file: speed <= 1 continues after its newest sample, faster is refused */
    make_file(f->path, NOW - 100, "wall");
    assert_int_equal(load(f->path, 1, NOW, &p, why, sizeof why), 0);
    assert_true(fabs(p.epoch_min - (NOW - 100)) < 1e-6);
    assert_int_equal(load(f->path, 0.5, NOW, &p, why, sizeof why), 0);
    assert_int_equal(load(f->path, 4, NOW, &p, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "holds wall-clock time"));
    assert_non_null(strstr(why, "speed 4"));
    assert_non_null(strstr(why, "--db"));
    /* its newest sample ahead of the wall clock: refused at speed 1 beyond PERSIST_AHEAD_S */
    assert_int_equal(load(f->path, 1, NOW - 100.5, &p, why, sizeof why), 0);
    assert_int_equal(load(f->path, 1, NOW - 5980, &p, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "is 5880 s ahead of the wall clock"));
    assert_non_null(strstr(why, f->path));
    assert_non_null(strstr(why, "check the system clock, or start with another --db"));
    tmpdb_remove(f->path);
    /* a row dated 2100 in a file that does not say: simulated; at speed 1 refused */
    make_file(f->path, 4102444800.0, NULL);
    assert_int_equal(load(f->path, 1, NOW, &p, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "2100-01-01T00:00:00Z"));
    assert_non_null(strstr(why, "ahead of the wall clock"));
    assert_int_equal(load(f->path, 10, NOW, &p, why, sizeof why), 0); /* a simulation goes on */
    assert_int_equal(p.time_base, PERSIST_TIME_SIMULATED);
    assert_true(p.epoch_min == 4102444800.0);
    tmpdb_remove(f->path);
    /* samples behind the wall clock and no time base (an older build's file): wall clock */
    make_file(f->path, NOW - 3600, NULL);
    assert_int_equal(load(f->path, 2, NOW, &p, why, sizeof why), TD_ECONFLICT);
    assert_int_equal(load(f->path, 1, NOW, &p, why, sizeof why), 0);
    assert_int_equal(p.time_base, PERSIST_TIME_WALL);
    assert_false(p.time_base_known);
    tmpdb_remove(f->path);
    /* a simulated file whose newest sample is behind the wall clock is still simulated */
    make_file(f->path, NOW - 3600, "simulated");
    assert_int_equal(load(f->path, 1, NOW, &p, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "holds simulated time (it was written faster than real time)."));
    assert_int_equal(load(f->path, 1000, NOW, &p, why, sizeof why), 0);
}

/* The probe's verdict (store_probe, then persist_check_probe) is
 * persist_load's, code and message, on every kind of file, speed and clock. */
static void test_check_probe(void **state)
{
    fx_t *f = *state;
    static const struct {
        double newest; /* relative to NOW; NAN: no sample */
        const char *time_base;
    } files[] = {{-100, "wall"},       {5880, "wall"},   {-3600, "simulated"}, {5880, NULL},
                 {-3600, NULL},        {NAN, NULL},      {NAN, "simulated"},   {0.5, "wall"},
                 {-1, "garbage-value"}};
    static const double speeds[] = {0.5, 1, 4};
    store_config_t sc = {.path = f->path,
                         .n_channels = FRAME_N_CHANNELS,
                         .channels = frame_channel_names,
                         .units = frame_channel_units,
                         .rate_hz = 1000};
    int refusals = 0, n = 0;
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        tmpdb_remove(f->path);
        if (isnan(files[i].newest)) {
            store_t *st = open_store(f->path);
            if (files[i].time_base)
                assert_int_equal(store_put_value(st, "time_base", files[i].time_base), 0);
            assert_int_equal(store_commit(st), 0);
            store_close(st, true);
        } else
            make_file(f->path, NOW + files[i].newest, files[i].time_base);
        for (size_t k = 0; k < sizeof speeds / sizeof speeds[0]; k++) {
            char pwhy[512] = "", lwhy[512] = "";
            store_probe_t pr;
            assert_int_equal(store_probe(&sc, PERSIST_TIME_BASE_KEY, &pr, pwhy, sizeof pwhy), 0);
            int prc = persist_check_probe(&pr, f->path, speeds[k], NOW, pwhy, sizeof pwhy);
            persist_t p;
            int lrc = load(f->path, speeds[k], NOW, &p, lwhy, sizeof lwhy);
            if (prc != lrc || (lrc && strcmp(pwhy, lwhy)))
                fail_msg("file %zu, speed %g: probe %d '%s', persist_load %d '%s'", i, speeds[k],
                         prc, pwhy, lrc, lwhy);
            refusals += lrc != 0;
            n++;
        }
    }
    assert_true(refusals >= 8 && refusals <= n - 8); /* both outcomes were exercised */
}

static void test_check_speed(void **state)
{
    (void)state;
    persist_t p = {.time_base = PERSIST_TIME_WALL};
    char why[256];
    assert_int_equal(persist_check_speed(&p, 1, why, sizeof why), 0);
    assert_int_equal(persist_check_speed(&p, 0.01, why, sizeof why), 0);
    assert_int_equal(persist_check_speed(&p, 1.5, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "setpoints.speed_factor: this database holds wall-clock time"));
    p.time_base = PERSIST_TIME_SIMULATED;
    assert_int_equal(persist_check_speed(&p, 10, why, sizeof why), 0);
    assert_int_equal(persist_check_speed(&p, 1, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "setpoints.speed_factor: this database holds simulated time"));
}

static void test_diff_and_text(void **state)
{
    (void)state;
    setpoints_t a = config(1), b = a;
    persist_change_t ch[PERSIST_CHANGES];
    assert_int_equal(persist_diff(&a, &b, ch), 0);
    b.epsilon = 0.5;
    b.k = 0.425;
    b.mode = CTL_OFF;
    assert_int_equal(persist_diff(&a, &b, ch), 3);
    assert_string_equal(ch[0].field, "damping_mode");
    assert_string_equal(ch[0].old_v, "\"semi-active\"");
    assert_string_equal(ch[0].new_v, "\"off\"");
    assert_string_equal(ch[1].field, "epsilon");
    assert_string_equal(ch[1].old_v, "3.947");
    assert_string_equal(ch[1].new_v, "0.5");
    assert_string_equal(ch[2].field, "load");
    assert_non_null(strstr(ch[2].new_v, "\"k\":0.425"));
    /* the text reads back as the same set */
    char *t = persist_setpoints_text(&b);
    setpoints_t c = config(7);
    char why[256];
    assert_int_equal(backend_parse_setpoints(t, &c, why, sizeof why), 0);
    free(t);
    assert_int_equal(persist_diff(&b, &c, ch), 0);
}

int main(void)
{
#define T(fn) cmocka_unit_test_setup_teardown(fn, setup, teardown)
    const struct CMUnitTest tests[] = {
        T(test_new_file),    T(test_restore),       T(test_time_base),
        T(test_check_probe), T(test_check_speed),   T(test_diff_and_text),
    };
#undef T
    return cmocka_run_group_tests(tests, NULL, NULL);
}
