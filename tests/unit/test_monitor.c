/* Windows (monitor/window.h) against closed forms, and the monitor
 * (monitor/monitor.h) fed frames of a known torque signal. */
#include <math.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <string.h>

#include <cmocka.h>

#include "monitor/monitor.h"
#include "monitor/window.h"

/* A sine of amplitude A sampled at 1 kHz over whole periods: pp -> 2A,
 * rms = A / sqrt(2), mean = offset; windows hold exactly 1000 samples. */
static void test_window_sine(void **state)
{
    (void)state;
    win_t w;
    win_init(&w, 1.0);
    const double A = 3.0, off = 0.5, f = 5.0;
    win_stats_t st;
    int closed = 0;
    for (int i = 0; i <= 3000; i++) {
        double t = 100.0 + i * 1e-3;
        if (win_add(&w, t, off + A * sin(2 * M_PI * f * i * 1e-3), &st)) {
            closed++;
            assert_int_equal(st.n, 1000);
            assert_true(fabs(st.t1 - st.t0 - 1.0) < 1e-12);
            assert_true(fabs(st.mean - off) < 1e-9);
            assert_true(fabs(st.rms - sqrt(off * off + A * A / 2)) < 1e-9);
            assert_true(fabs(st.pp - 2 * A) < 1e-9); /* samples hit the peaks at 5 Hz */
            assert_true(st.max == off + A || fabs(st.max - (off + A)) < 1e-9);
        }
    }
    assert_int_equal(closed, 3);
    /* non-finite samples are not counted */
    win_init(&w, 1.0);
    assert_false(win_add(&w, 0, NAN, &st));
    assert_false(win_add(&w, 0, 1, &st));
    assert_false(win_add(&w, 0.5, INFINITY, &st));
    assert_true(win_add(&w, 1.0, 3, &st));
    assert_int_equal(st.n, 1);
    assert_true(st.pp == 0 && st.mean == 1);
}

static frame_t frame(double t, double plant_t, double tin, double tout)
{
    frame_t f;
    memset(&f, 0, sizeof f);
    f.t = t;
    f.plant_t = plant_t;
    f.v[FRAME_CH_shaft_in_torque_Nm] = tin;
    f.v[FRAME_CH_shaft_out_torque_Nm] = tout;
    return f;
}

static void test_monitor_figures(void **state)
{
    (void)state;
    monitor_config_t c = {.Mn = 143, .window_s = 1};
    char why[100];
    assert_null(monitor_create(&(monitor_config_t){.Mn = 0, .window_s = 1}, why, sizeof why));
    monitor_t *m = monitor_create(&c, why, sizeof why);
    assert_non_null(m);
    monitor_snapshot_t s;
    monitor_snapshot(m, &s);
    assert_int_equal(s.frames, 0);
    /* input: 143 + 286 sin (pp 4 M_n), output: 4.25 times it */
    for (int i = 0; i <= 2000; i++) {
        double x = 143 + 286 * sin(2 * M_PI * 5 * i * 1e-3);
        frame_t f = frame(1e9 + i * 1e-3, i * 1e-3, x, 4.25 * x);
        monitor_feed(m, &f, 1);
    }
    monitor_snapshot(m, &s);
    assert_int_equal(s.frames, 2001);
    assert_true(fabs(s.pp_in - 4.0) < 1e-9);
    assert_true(fabs(s.pp_out - 17.0) < 1e-9);
    assert_true(fabs(s.rms_in - sqrt(1 + 2.0)) < 1e-9); /* (1 + (2)^2 / 2) per M_n^2 */
    assert_true(fabs(s.window_t0 - (1e9 + 1.0)) < 1e-6);
    /* the newest sample: input 143 (1 M_n), output 4.25 M_n: no alarm */
    assert_int_equal(s.n_alarms, 0);
    frame_t hot = frame(1e9 + 2.001, 2.001, 500, 1500);
    monitor_feed(m, &hot, 1);
    monitor_snapshot(m, &s);
    assert_int_equal(s.n_alarms, 2);
    assert_string_equal(s.alarms[0], "output shaft torque above 10 M_n");
    assert_string_equal(s.alarms[1], "input shaft torque above 3 M_n");
    /* a new start-up (plant time back to 0) starts new windows: the old window's
     * figures stay until a new one completes */
    frame_t again = frame(1e9 + 2.002, 0.001, 143, 143 * 4.25);
    monitor_feed(m, &again, 1);
    monitor_snapshot(m, &s);
    assert_true(fabs(s.pp_in - 4.0) < 1e-9);
    monitor_destroy(m);
    monitor_destroy(NULL);
}

static void *feeder(void *arg)
{
    monitor_t *m = arg;
    frame_t batch[100];
    for (int k = 0; k < 50; k++) {
        for (int i = 0; i < 100; i++)
            batch[i] = frame(1e9 + (k * 100 + i) * 1e-3, (k * 100 + i) * 1e-3, 143, 143 * 4.25);
        monitor_feed(m, batch, 100);
    }
    return NULL;
}

/* A thread feeds while another takes snapshots (ThreadSanitizer runs this
 * in make check): every snapshot is one the feeder published. */
static void test_monitor_threads(void **state)
{
    (void)state;
    monitor_config_t c = {.Mn = 143, .window_s = 1};
    monitor_t *m = monitor_create(&c, NULL, 0);
    pthread_t th;
    assert_int_equal(pthread_create(&th, NULL, feeder, m), 0);
    unsigned long last = 0;
    for (int i = 0; i < 2000; i++) {
        monitor_snapshot_t s;
        monitor_snapshot(m, &s);
        assert_true(s.frames % 100 == 0 && s.frames >= last);
        last = s.frames;
    }
    pthread_join(th, NULL);
    monitor_snapshot_t s;
    monitor_snapshot(m, &s);
    assert_int_equal(s.frames, 5000);
    assert_true(fabs(s.pp_in) < 1e-12); /* a constant torque */
    monitor_destroy(m);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_window_sine),
                                       cmocka_unit_test(test_monitor_figures),
                                       cmocka_unit_test(test_monitor_threads)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
