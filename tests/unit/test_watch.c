/* The monitor thread (daemon/watch.h): the facts read from the engine's and
 * the writer's snapshots, and the thread draining a ring into the monitor
 * and telling it the facts. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <string.h>
#include <time.h>

#include <cmocka.h>

#include "daemon/watch.h"

static void test_facts_of(void **state)
{
    (void)state;
    engine_snapshot_t s;
    memset(&s, 0, sizeof s);
    writer_stats_t ws;
    memset(&ws, 0, sizeof ws);
    monitor_facts_t f = watch_facts_of(&s, &ws, 123.5);
    assert_true(f.t == 123.5);
    assert_false(f.fallback || f.stale || f.storage_error);
    assert_true(f.overruns == 0);
    s.ctl.fallback = true;
    s.meas_stale = true; /* the simulation is never stale: only a rig's measurements */
    s.timing.window_overruns = 42;
    ws.state = WRITER_DISK_FULL;
    f = watch_facts_of(&s, &ws, 1);
    assert_true(f.fallback && !f.stale && f.storage_error && f.overruns == 42);
    s.rig = true;
    ws.state = WRITER_FAILING;
    f = watch_facts_of(&s, &ws, 1);
    assert_true(f.stale && f.storage_error);
    ws.state = WRITER_OK;
    f = watch_facts_of(NULL, &ws, 1);
    assert_false(f.fallback || f.stale || f.storage_error);
}

/* A ring drained by the thread: every frame reaches the monitor by
 * watch_stop; without an engine or a writer no fact is told (nothing raises). */
static void test_thread(void **state)
{
    (void)state;
    int nd;
    const alarm_def_t *defs = monitor_default_alarms(&nd);
    monitor_config_t mc = {.Mn = 143, .window_s = 1, .speed_n_rpm = 1465, .alarms = defs,
                           .n_alarms = nd};
    monitor_t *m = monitor_create(&mc, NULL, 0);
    ring_t r;
    assert_int_equal(ring_init(&r, 1 << 14), 0);
    watch_config_t wc = {.monitor = m, .ring = &r};
    watch_t *w = watch_start(&wc);
    assert_non_null(w);
    for (int i = 0; i < 5000; i++) {
        frame_t f;
        memset(&f, 0, sizeof f);
        f.t = 1e9 + i * 1e-3;
        f.plant_t = i * 1e-3;
        f.v[FRAME_CH_shaft_in_torque_Nm] = 143 * (1 + 2.5 * sin(2 * M_PI * 5 * i * 1e-3));
        f.v[FRAME_CH_motor_speed_rpm] = 1465;
        while (!ring_push(&r, &f)) {
            struct timespec ts = {0, 1000000};
            nanosleep(&ts, NULL);
        }
    }
    watch_stop(w);
    watch_stop(NULL);
    monitor_snapshot_t s;
    monitor_snapshot(m, &s);
    assert_int_equal(s.frames, 5000);
    assert_true(fabs(s.pp_in - 5.0) < 1e-6);
    alarm_t a;
    assert_int_equal(monitor_alarm(m, "shaft_in_pp_high", &a), 0);
    assert_int_equal(alarm_state(&a), ALARM_ACTIVE_UNACKED); /* 4 windows over 3 M_n */
    assert_int_equal(monitor_alarm(m, "storage_error", &a), 0);
    assert_true(isnan(a.value)); /* never told */
    ring_free(&r);
    monitor_destroy(m);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_facts_of),
                                       cmocka_unit_test(test_thread)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
