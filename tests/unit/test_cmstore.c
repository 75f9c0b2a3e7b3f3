/* Condition monitoring's figures in the database (daemon/cmstore.h): the
 * series names, where the damage is counted from in each case of
 * cmstore_base_load (no date, before, inside and after the records, in the
 * future, an empty file, a missing one), and the poller's rows (one per
 * store_s period, the stored damage = the shown damage + base) through a
 * real writer. Databases are mkstemp files under /tmp, removed after. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "common/err.h"
#include "common/log.h"
#include "daemon/cmstore.h"
#include "tests/unit/tmpdb.h"

#define T0 1700000000.0
#define FS 1000.0

static const char *const chan[1] = {"x"};
static plant_t plant;

typedef struct {
    char path[64];
} fx_t;

static int setup(void **state)
{
    fx_t *f = calloc(1, sizeof *f);
    if (tmpdb_make(f->path, sizeof f->path, "test_cmstore") != 0)
        return -1;
    *state = f;
    log_set_level(LOG_WARNING);
    return plant_reference(&plant);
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
    store_config_t sc = {.path = path, .n_channels = 1, .channels = chan, .rate_hz = 10};
    char why[512] = "";
    store_t *st = store_open(&sc, NULL, why, sizeof why);
    if (!st)
        fail_msg("store_open: %s", why);
    return st;
}

static void test_series_names(void **state)
{
    (void)state;
    char n[STORE_CM_NAME_MAX];
    cmstore_series(n, "fatigue", "shaft in/1", "damage");
    assert_string_equal(n, "fatigue.shaft_in_1.damage");
    assert_true(store_cm_name_ok(n));
    cmstore_series(n, "mode", "housing_angle_rad", "2.freq_hz");
    assert_string_equal(n, "mode.housing_angle_rad.2.freq_hz");
    char longname[PLANT_NAME_MAX + 10];
    memset(longname, 'a', sizeof longname - 1);
    longname[sizeof longname - 1] = '\0';
    cmstore_series(n, "fatigue", longname, "damage_rate_per_h"); /* cut, still a name */
    assert_true(store_cm_name_ok(n));
}

/* Rows of section i's damage: A_k = (k + 1) (i + 1) 1e-6 at T0 + 10 k, k < 5. */
static double A(int i, int k)
{
    return (k + 1) * (i + 1) * 1e-6;
}

static void write_rows(const char *path)
{
    store_t *st = open_store(path);
    assert_true(plant.n_sections >= 2);
    for (int i = 0; i < plant.n_sections; i++) {
        char n[STORE_CM_NAME_MAX];
        cmstore_series(n, "fatigue", plant.sections[i].name, "damage");
        for (int k = 0; k < 5; k++)
            assert_int_equal(store_cm_put(st, n, "1", T0 + 10 * k, A(i, k)), 0);
    }
    assert_int_equal(store_commit(st), 0);
    store_close(st, true);
}

static void load(const char *path, double since, double now, cmstore_base_t *b)
{
    char why[256] = "";
    if (cmstore_base_load(path, &plant, since, now, NULL, b, why, sizeof why))
        fail_msg("cmstore_base_load: %s", why);
}

static void test_base_cases(void **state)
{
    fx_t *f = *state;
    write_rows(f->path);
    cmstore_base_t b;
    /* no date: from the first record; the damage resumes at the newest row */
    load(f->path, NAN, T0 + 100, &b);
    assert_true(isnan(b.since));
    assert_true(b.counted_from == T0);
    assert_true(b.resumed_t == T0 + 40);
    assert_string_equal(b.note, "");
    assert_int_equal(b.n_sections, plant.n_sections);
    for (int i = 0; i < plant.n_sections; i++) {
        assert_true(b.base[i] == 0);
        assert_true(b.offset[i] == A(i, 4));
    }
    /* before the first record: the same, and said */
    load(f->path, T0 - 86400, T0 + 100, &b);
    assert_true(b.since == T0 - 86400);
    assert_true(b.counted_from == T0);
    assert_non_null(strstr(b.note, "before the first record"));
    assert_non_null(strstr(b.note, "2023-11-13T22:13:20Z")); /* T0 */
    assert_true(b.offset[1] == A(1, 4));
    /* at the first record exactly: no note */
    load(f->path, T0, T0 + 100, &b);
    assert_string_equal(b.note, "");
    assert_true(b.counted_from == T0);
    /* inside: from the newest row at or before the date */
    load(f->path, T0 + 25, T0 + 100, &b);
    assert_true(b.counted_from == T0 + 20);
    for (int i = 0; i < plant.n_sections; i++) {
        assert_true(b.base[i] == A(i, 2));
        assert_true(b.offset[i] == A(i, 4) - A(i, 2));
    }
    assert_string_equal(b.note, "");
    load(f->path, T0 + 40, T0 + 100, &b); /* at the newest: nothing since */
    assert_true(b.offset[0] == 0 && b.counted_from == T0 + 40);
    /* after the records, before now (the daemon was off): from the date, nothing yet */
    load(f->path, T0 + 70, T0 + 100, &b);
    assert_true(b.counted_from == T0 + 70);
    for (int i = 0; i < plant.n_sections; i++) {
        assert_true(b.base[i] == A(i, 4));
        assert_true(b.offset[i] == 0);
    }
    assert_string_equal(b.note, "");
    /* in the future: from this run's start, said */
    load(f->path, T0 + 1000, T0 + 100, &b);
    assert_true(b.counted_from == T0 + 100);
    assert_true(b.offset[0] == 0 && b.base[0] == A(0, 4));
    assert_non_null(strstr(b.note, "in the future"));
    /* damage consumed before the records: added to what is shown, whatever the date */
    double initial[PLANT_MAX_SECTIONS] = {0.25, 0.5};
    char why[256] = "";
    assert_int_equal(
        cmstore_base_load(f->path, &plant, T0 + 25, T0 + 100, initial, &b, why, sizeof why), 0);
    for (int i = 0; i < 2; i++) {
        assert_true(b.initial[i] == initial[i]);
        assert_true(b.base[i] == A(i, 2));
        assert_true(b.offset[i] == A(i, 4) - A(i, 2)); /* initial is the display's */
    }
}

static void test_base_empty(void **state)
{
    fx_t *f = *state;
    store_close(open_store(f->path), true);
    cmstore_base_t b;
    load(f->path, NAN, T0, &b);
    assert_true(b.counted_from == T0 && isnan(b.resumed_t));
    assert_true(b.offset[0] == 0 && b.base[0] == 0);
    load(f->path, T0 - 10, T0, &b); /* a date before an empty file's start: from the date */
    assert_true(b.counted_from == T0 - 10 && b.offset[0] == 0);
    load(f->path, T0 + 10, T0, &b);
    assert_true(b.counted_from == T0);
    assert_non_null(strstr(b.note, "in the future"));
    char why[256] = "";
    assert_int_equal(
        cmstore_base_load("/nonexistent/dir/x.db", &plant, NAN, T0, NULL, &b, why, sizeof why),
        TD_EIO);
    assert_non_null(strstr(why, "/nonexistent/dir/x.db"));
}

static void sleep_s(double s)
{
    struct timespec ts = {(time_t)s, (long)((s - (time_t)s) * 1e9)};
    nanosleep(&ts, NULL);
}

/* The poller: rows at the first evaluation and once per store_s period of
 * frame time after, the damage stored = cm's damage + base. */
static void test_poll(void **state)
{
    fx_t *f = *state;
    store_t *st = open_store(f->path);
    writer_t *w = writer_start(st, NULL, NULL);
    assert_non_null(w);
    cm_config_t cc = {.plant = &plant,
                      .fs_hz = FS,
                      .spectrum_window_s = 4,
                      .spectrum_segment = 1024,
                      .eval_s = 1.0,
                      .rate_window_s = 10.0};
    char why[256];
    cm_t *cm = cm_create(&cc, why, sizeof why);
    assert_non_null(cm);
    cmstore_base_t b = {.n_sections = plant.n_sections};
    for (int i = 0; i < plant.n_sections; i++) {
        b.base[i] = 0.5 * (i + 1);
        b.initial[i] = 0.125; /* the display's: not in the rows */
    }
    assert_null(cmstore_create(cm, w, &b, 0.5)); /* store_s < 1 */
    cmstore_t *c = cmstore_create(cm, w, &b, 5);
    assert_non_null(c);
    assert_int_equal(cmstore_poll(c), 0); /* no evaluation yet */
    frame_t fr[1000];
    int stored = 0;
    for (int s = 0; s < 12; s++) { /* 12 s of a 20 Hz torque on both shafts */
        for (int k = 0; k < 1000; k++) {
            long j = s * 1000L + k;
            memset(&fr[k], 0, sizeof fr[k]);
            fr[k].t = T0 + j / FS;
            fr[k].plant_t = j / FS;
            double tq = 20000 + 15000 * sin(2 * M_PI * 20 * j / FS);
            fr[k].v[FRAME_CH_shaft_in_torque_Nm] = tq;
            fr[k].v[FRAME_CH_shaft_out_torque_Nm] = 30 * tq;
        }
        cm_feed(cm, fr, 1000, NULL);
        int n = cmstore_poll(c);
        assert_true(n >= 0);
        if (n > 0) {
            assert_int_equal(n, 3 * plant.n_sections); /* no modes tracked here */
            stored++;
        }
        assert_int_equal(cmstore_poll(c), 0); /* once per evaluation */
    }
    /* evaluations at 1 .. 11 s (the first frame at 0): stored at 1, 5 and 10 */
    assert_int_equal(stored, 3);
    cm_fatigue_t fig;
    cm_fatigue(cm, &fig);
    writer_stats_t ws;
    for (int i = 0; i < 200; i++) {
        writer_stats(w, &ws);
        if (ws.cm_rows == (unsigned long)(9 * plant.n_sections))
            break;
        sleep_s(0.01);
    }
    assert_int_equal(ws.cm_rows, 9 * plant.n_sections);
    store_reader_t *r = store_reader_open(f->path, why, sizeof why);
    assert_non_null(r);
    for (int i = 0; i < plant.n_sections; i++) {
        char n[STORE_CM_NAME_MAX];
        cmstore_series(n, "fatigue", fig.s[i].name, "damage");
        double t[8], v[8];
        assert_int_equal(store_cm_read(r, n, T0, T0 + 100, 8, t, v, why, sizeof why), 3);
        assert_true(fabs(t[0] - (T0 + 1)) < 2e-3);
        assert_true(fabs(t[1] - (T0 + 5)) < 2e-3);
        assert_true(fabs(t[2] - (T0 + 10)) < 2e-3);
        assert_true(v[0] >= b.base[i] && v[2] > v[0]); /* cumulative, over its base */
        cmstore_series(n, "fatigue", fig.s[i].name, "damage_rate_per_h");
        assert_int_equal(store_cm_read(r, n, T0, T0 + 100, 8, t, v, why, sizeof why), 3);
        assert_true(isnan(v[0])); /* one evaluation: no rate yet (NULL) */
        assert_true(v[2] > 0);
    }
    store_reader_close(r);
    /* the evaluations at 12 to 14 s are in the period of 10 s: nothing; 15 s is stored */
    for (int s = 12; s < 16; s++) {
        for (int k = 0; k < 1000; k++) {
            long j = s * 1000L + k;
            fr[k].t = T0 + j / FS;
            fr[k].plant_t = j / FS;
        }
        cm_feed(cm, fr, 1000, NULL);
        assert_int_equal(cmstore_poll(c), s == 15 ? 3 * plant.n_sections : 0);
    }
    cm_fatigue(cm, &fig);
    writer_stop(w);
    r = store_reader_open(f->path, why, sizeof why);
    for (int i = 0; i < plant.n_sections; i++) {
        char n[STORE_CM_NAME_MAX];
        cmstore_series(n, "fatigue", fig.s[i].name, "damage");
        double t, v;
        assert_int_equal(store_cm_latest(r, n, INFINITY, &t, &v), 0);
        assert_true(fabs(t - fig.t) < 1e-3);
        assert_true(v == fig.s[i].damage + b.base[i]);
    }
    store_reader_close(r);
    cmstore_destroy(c);
    cmstore_destroy(NULL);
    cm_destroy(cm);
    store_close(st, true);
}

#define T(fn) cmocka_unit_test_setup_teardown(fn, setup, teardown)

int main(void)
{
    const struct CMUnitTest tests[] = {
        T(test_series_names),
        T(test_base_cases),
        T(test_base_empty),
        T(test_poll),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
