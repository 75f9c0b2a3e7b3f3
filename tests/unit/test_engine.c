/* The real-time engine: pacing, frames to the ring and the latest slot,
 * setpoint and start-up commands between periods, events, validation. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <string.h>
#include <time.h>

#include <cmocka.h>

#include "daemon/engine.h"
#include "model/err.h"

static void sleep_s(double s)
{
    struct timespec ts = {(time_t)s, (long)((s - (time_t)s) * 1e9)};
    nanosleep(&ts, NULL);
}

static setpoints_t defaults(void)
{
    setpoints_t sp = {.mode = CTL_OFF, .damping_Nspm = 1125, .epsilon = 1, .c_base_Nspm = 1125,
                      .smoothing_s = 5e-3, .k = 1, .a = 1, .load_kind = LOAD_SQUARE, .seed = 1,
                      .speed_factor = 10};
    return sp;
}

static engine_t *make(plant_t *p)
{
    assert_int_equal(plant_reference(p), 0);
    engine_config_t c = {.plant = p, .initial = defaults(), .period_s = 1e-3, .ring_frames = 1 << 16};
    sim_config_default(&c.sim);
    char why[256] = "";
    engine_t *e = engine_create(&c, why, sizeof why);
    if (!e)
        fail_msg("engine_create: %s", why);
    return e;
}

static void test_runs_paced(void **state)
{
    (void)state;
    plant_t p;
    engine_t *e = make(&p);
    assert_int_equal(engine_start(e), 0);
    sleep_s(0.5);
    engine_snapshot_t s;
    engine_snapshot(e, &s);
    engine_stop(e);
    assert_true(s.running);
    /* speed factor 10: about 10 plant ms per wall ms */
    assert_true(s.frame.plant_t > 2.5 && s.frame.plant_t < 6.0);
    assert_true(s.frames > 2500);
    assert_true(s.frame.v[FRAME_CH_motor_speed_rpm] > 0);
    assert_true(s.timing.periods > 200);
    /* frames reached the ring in time order */
    frame_t a, b;
    assert_true(ring_pop(engine_ring(e), &a));
    long n = 1;
    while (ring_pop(engine_ring(e), &b)) {
        assert_true(b.t > a.t);
        a = b;
        n++;
    }
    assert_true(n > 2500);
    engine_event_t ev;
    assert_true(engine_pop_event(e, &ev));
    assert_string_equal(ev.kind, "startup");
    engine_destroy(e);
}

static void test_commands(void **state)
{
    (void)state;
    plant_t p;
    engine_t *e = make(&p);
    assert_int_equal(engine_start(e), 0);
    sleep_s(0.05);
    engine_cmd_t c = {.kind = ENGINE_CMD_SETPOINTS, .sp = defaults()};
    c.sp.mode = CTL_CONSTANT;
    c.sp.damping_Nspm = 800;
    assert_int_equal(engine_submit(e, &c), 0);
    engine_cmd_t r = {.kind = ENGINE_CMD_STARTUP};
    assert_int_equal(engine_submit(e, &r), 0);
    sleep_s(0.2);
    engine_snapshot_t s;
    engine_snapshot(e, &s);
    assert_int_equal((int)s.sp.mode, CTL_CONSTANT);
    assert_true(s.sp_version >= 1);
    assert_true(s.startups >= 2);
    assert_true(fabs(s.frame.v[FRAME_CH_damping_cmd_Nspm] - 800) < 1e-9);
    engine_stop(e);
    int modes = 0, startups = 0;
    engine_event_t ev;
    while (engine_pop_event(e, &ev)) {
        modes += !strcmp(ev.kind, "mode");
        startups += !strcmp(ev.kind, "startup");
    }
    assert_int_equal(modes, 1);
    assert_int_equal(startups, 2);
    engine_destroy(e);
}

static void test_check_setpoints(void **state)
{
    (void)state;
    plant_t p;
    engine_t *e = make(&p);
    setpoints_t sp = defaults();
    char why[256];
    assert_int_equal(engine_check_setpoints(e, &sp, why, sizeof why), 0);
    sp.epsilon = -1;
    assert_int_equal(engine_check_setpoints(e, &sp, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "setpoints.epsilon"));
    sp = defaults();
    sp.damping_Nspm = 1e6;
    assert_int_equal(engine_check_setpoints(e, &sp, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "setpoints.damping_Nspm"));
    sp = defaults();
    sp.speed_factor = 0;
    assert_int_equal(engine_check_setpoints(e, &sp, why, sizeof why), TD_EINVAL);
    engine_destroy(e);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_runs_paced),
        cmocka_unit_test(test_commands),
        cmocka_unit_test(test_check_setpoints),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
