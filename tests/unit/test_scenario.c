/* Closed-loop scenario runs: the controller's command reaches the actuator,
 * the figures over the window, the criterion, and bad configurations. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <string.h>

#include <cmocka.h>

#include "control/scenario.h"
#include "common/err.h"

static void test_constant_reaches_actuator(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    scenario_t s;
    scenario_startup(&s);
    s.duration = s.to = 0.5;
    ctl_config_t c;
    ctl_config_default(&c, &p.gears[0]);
    c.mode = CTL_CONSTANT;
    c.constant_Nspm = 700.0;
    scenario_metrics_t m;
    char why[256];
    assert_int_equal(scenario_run(&p, &s, &c, &m, NULL, NULL, why, sizeof why), 0);
    /* the fluid starts at the first command and stays there */
    assert_true(fabs(m.c_mean - 700.0) < 1e-9);
    assert_true(m.pp_in > 0 && m.pp_out > m.pp_in);
    assert_int_equal((int)m.fallbacks, 0);
}

static void test_semi_active_bounded(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    scenario_t s;
    scenario_resonant(&s);
    s.duration = s.to = 2.0;
    s.from = 1.0;
    ctl_config_t c;
    ctl_config_default(&c, &p.gears[0]);
    c.mode = CTL_SEMI_ACTIVE;
    scenario_metrics_t m;
    char why[256];
    assert_int_equal(scenario_run(&p, &s, &c, &m, NULL, NULL, why, sizeof why), 0);
    assert_true(m.c_mean >= c.c_min && m.c_mean <= c.c_max);
    assert_true(m.c_mean > c.c_base_Nspm); /* the response-dependent part adds damping */
}

/* Leaves NaN bit patterns (all ones) in the stack below the caller's frame. */
static __attribute__((noinline)) void dirty_stack(void)
{
    volatile unsigned char junk[1 << 16];
    memset((void *)junk, 0xff, sizeof junk);
}

/* A semi-active run measures every tick afresh: no sample is stale, so the
 * controller never falls back, whatever the stack held (the measurement's
 * age was once left unset, and stale garbage made the law fall back to c_base
 * for part of a run, differently from one call to the next). */
static void test_semi_active_no_stale_samples(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    scenario_t s;
    scenario_resonant(&s);
    s.duration = s.to = 1.0;
    s.from = 0.5;
    ctl_config_t c;
    ctl_config_default(&c, &p.gears[0]);
    c.mode = CTL_SEMI_ACTIVE;
    scenario_metrics_t a, b;
    char why[256];
    assert_int_equal(scenario_run(&p, &s, &c, &a, NULL, NULL, why, sizeof why), 0);
    dirty_stack();
    assert_int_equal(scenario_run(&p, &s, &c, &b, NULL, NULL, why, sizeof why), 0);
    assert_int_equal((int)a.fallbacks, 0);
    assert_int_equal((int)b.fallbacks, 0);
    assert_true(a.pp_in == b.pp_in && a.pp_out == b.pp_out && a.c_mean == b.c_mean);
}

static void test_criterion(void **state)
{
    (void)state;
    scenario_metrics_t m = {.pp_in = 286.0, .pp_out = 1215.5};
    /* 2 M_n on the input, 2 kappa M_n on the output: J = 2 */
    assert_true(fabs(scenario_criterion(&m, 143.0, 1.0 / 4.25) - 2.0) < 1e-12);
}

static void test_meas_mapping(void **state)
{
    (void)state;
    sim_frame_t f = {.t = 1.5, .housing_torque_Nm = 2, .housing_angle_rad = 3,
                     .housing_rate_rads = 4, .motor_speed_rpm = 5, .tool_speed_rpm = 6,
                     .shaft_in_torque_Nm = 7, .shaft_out_torque_Nm = 8, .damping_Nspm = 9};
    ctl_meas_t m;
    memset(&m, 0xff, sizeof m); /* whatever was there before: every field is written */
    scenario_meas(&f, &m);
    assert_true(m.age_s == 0); /* measured at the tick: never stale */
    assert_true(m.t == 1.5 && m.housing_torque_Nm == 2 && m.housing_angle_rad == 3 &&
                m.housing_rate_rads == 4 && m.motor_speed_rpm == 5 && m.tool_speed_rpm == 6 &&
                m.shaft_in_torque_Nm == 7 && m.shaft_out_torque_Nm == 8 && m.damping_Nspm == 9);
}

static void test_bad(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    scenario_t s;
    scenario_startup(&s);
    ctl_config_t c;
    ctl_config_default(&c, &p.gears[0]);
    scenario_metrics_t m;
    char why[256] = "";
    s.to = s.from;
    assert_int_equal(scenario_run(&p, &s, &c, &m, NULL, NULL, why, sizeof why), TD_EINVAL);
    scenario_startup(&s);
    c.epsilon = -1;
    assert_int_equal(scenario_run(&p, &s, &c, &m, NULL, NULL, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "epsilon"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_constant_reaches_actuator),
        cmocka_unit_test(test_semi_active_bounded),
        cmocka_unit_test(test_semi_active_no_stale_samples),
        cmocka_unit_test(test_criterion),
        cmocka_unit_test(test_meas_mapping),
        cmocka_unit_test(test_bad),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
