/* Damping controllers: off and constant clipping, the semi-active law of
 * eq. (9) (dissipativity, exact value, first-order smoothing), the safety
 * fallback and recovery, config validation and determinism. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "control/ctl.h"
#include "common/err.h"
#include "model/plant.h"

/* A gear like the reference drive's, with c_min > 0 so that "c_min" and "0"
 * are told apart. */
static plant_gear_t gear(void)
{
    plant_gear_t g;
    memset(&g, 0, sizeof g);
    g.actuators = 2;
    g.arm_radius = 0.25; /* n R^2 = 0.125 m^2 */
    g.c_min = 100;
    g.c_max = 5000;
    g.lag = 0.015;
    return g;
}

static ctl_config_t config(ctl_mode_t mode)
{
    plant_gear_t g = gear();
    ctl_config_t c;
    ctl_config_default(&c, &g);
    c.mode = mode;
    return c;
}

static ctl_t *make(const ctl_config_t *cfg)
{
    char why[128] = "";
    ctl_t *c = ctl_create(cfg, why, sizeof why);
    if (!c)
        fail_msg("ctl_create: %s", why);
    return c;
}

/* A healthy sample at time t with the given housing torque and rate. */
static ctl_meas_t meas(double t, double mh, double rate)
{
    ctl_meas_t m = {
        .t = t,
        .housing_torque_Nm = mh,
        .housing_angle_rad = 0.01,
        .housing_rate_rads = rate,
        .motor_speed_rpm = 1465,
        .tool_speed_rpm = 1465 / 4.25,
        .shaft_in_torque_Nm = 143,
        .shaft_out_torque_Nm = 143 * 4.25,
        .damping_Nspm = 1000,
    };
    return m;
}

/* splitmix64 stream: fixed seed, reproducible. */
static uint64_t rng_next(uint64_t *s)
{
    uint64_t z = (*s += 0x9e3779b97f4a7c15ULL);
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

static double rng_uniform(uint64_t *s, double lo, double hi)
{
    return lo + (hi - lo) * ((double)(rng_next(s) >> 11) * 0x1.0p-53);
}

/* A random sample: mostly healthy, with signed torques and rates over many
 * decades (including the deadband), occasionally a bad field. */
static ctl_meas_t meas_random(uint64_t *s, double *t)
{
    *t += rng_uniform(s, 1e-4, 2e-3);
    double mh = rng_uniform(s, -1, 1) * pow(10, rng_uniform(s, -3, 5));
    double rate = rng_uniform(s, -1, 1) * pow(10, rng_uniform(s, -6, 1));
    ctl_meas_t m = meas(*t, mh, rate);
    m.housing_angle_rad = rng_uniform(s, -0.4, 0.4);
    uint64_t r = rng_next(s) % 1000;
    if (r == 0)
        m.housing_rate_rads = NAN;
    else if (r == 1)
        m.housing_torque_Nm = 2e5;
    else if (r == 2)
        m.motor_speed_rpm = INFINITY;
    return m;
}

static void test_defaults(void **state)
{
    (void)state;
    plant_gear_t g = gear();
    ctl_config_t c;
    ctl_config_default(&c, &g);
    char why[128];
    assert_int_equal(ctl_config_check(&c, why, sizeof why), 0);
    assert_int_equal(c.mode, CTL_OFF);
    assert_int_equal(c.actuators, 2);
    assert_true(c.arm_radius == 0.25 && c.c_min == 100 && c.c_max == 5000);
    assert_true(c.constant_Nspm == 1125 && c.c_base_Nspm == 1125 && c.fallback_Nspm == 1125);
    assert_true(c.epsilon == 1 && c.a_c1 == 1 && c.c_var_max_Nspm == 5000);
    assert_true(c.rate_deadband_rads == 1e-3 && c.smoothing_s == 5e-3);
    assert_true(c.stale_s == 0.05 && c.period_s == 1e-3 && c.recover_s == 0.1);
    assert_true(c.torque_max_Nm == 1e5 && c.angle_max_rad == 0.5 && c.speed_max_rpm == 3000);
    /* a gear damping above c_min is the constant part; a narrow range clips */
    g.damping = 800;
    ctl_config_default(&c, &g);
    assert_true(c.constant_Nspm == 800 && c.c_base_Nspm == 800 && c.fallback_Nspm == 800);
    g.damping = 0;
    g.c_max = 600;
    ctl_config_default(&c, &g);
    assert_true(c.c_base_Nspm == 600 && c.c_var_max_Nspm == 600);
    /* fallback: the midpoint when the constant part sits at c_min */
    g.c_min = 2000;
    g.c_max = 5000;
    ctl_config_default(&c, &g);
    assert_true(c.c_base_Nspm == 2000 && c.fallback_Nspm == 3500);
    /* the reference drive's gear gives a valid config */
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    ctl_config_default(&c, &p.gears[0]);
    assert_int_equal(ctl_config_check(&c, why, sizeof why), 0);
}

static void test_off(void **state)
{
    (void)state;
    ctl_config_t cfg = config(CTL_OFF);
    ctl_t *c = make(&cfg);
    for (int i = 0; i < 100; i++) {
        ctl_update(c, &(ctl_meas_t){0}); /* even a broken sample */
        ctl_meas_t m = meas(1.0 + i * 1e-3, 500.0 * (i % 3 - 1), 0.3);
        assert_true(ctl_update(c, &m) == 100);
    }
    ctl_destroy(c);
    c = make(&cfg);
    ctl_meas_t m = meas(0, 1000, 0.5);
    assert_true(ctl_update(c, &m) == 100);
    ctl_status_t st;
    ctl_status(c, &st);
    assert_int_equal(st.mode, CTL_OFF);
    assert_false(st.fallback);
    assert_true(st.command_Nspm == 100 && st.C0_Nmsrad == 12.5);
    ctl_destroy(c);
}

static void test_constant_clip(void **state)
{
    (void)state;
    const double in[] = {0, 50, 100, 1500, 5000, 9000};
    const double want[] = {100, 100, 100, 1500, 5000, 5000};
    for (size_t i = 0; i < sizeof in / sizeof in[0]; i++) {
        ctl_config_t cfg = config(CTL_CONSTANT);
        cfg.constant_Nspm = in[i];
        ctl_t *c = make(&cfg);
        for (int k = 0; k < 10; k++) {
            ctl_meas_t m = meas(k * 1e-3, 3000.0 * (k % 2 ? 1 : -1), 0.2);
            assert_true(ctl_update(c, &m) == want[i]);
        }
        ctl_destroy(c);
    }
}

/* Off and constant do not read measurements: bad ones are reported, the
 * command stands. */
static void test_open_loop_ignores_faults(void **state)
{
    (void)state;
    ctl_config_t cfg = config(CTL_CONSTANT);
    cfg.constant_Nspm = 1500;
    ctl_t *c = make(&cfg);
    ctl_meas_t m = meas(0, 10, 0.1);
    ctl_update(c, &m);
    m = meas(1e-3, NAN, 0.1);
    assert_true(ctl_update(c, &m) == 1500);
    ctl_status_t st;
    ctl_status(c, &st);
    assert_false(st.fallback);
    assert_false(st.meas_ok);
    assert_string_equal(st.reason, "housing_torque_Nm: not finite");
    assert_int_equal(st.bad_samples, 1);
    assert_int_equal(st.fallbacks, 0);
    /* switching to semi-active while the sensors are bad starts in fallback */
    cfg.mode = CTL_SEMI_ACTIVE;
    assert_int_equal(ctl_set_config(c, &cfg, NULL, 0), 0);
    m = meas(2e-3, 10, 0.1);
    assert_true(ctl_update(c, &m) == 1125);
    ctl_status(c, &st);
    assert_true(st.fallback && st.meas_ok);
    assert_int_equal(st.fallbacks, 1);
    ctl_destroy(c);
}

/* Random sequences: never negative, never outside the limits, the variable
 * part never negative; with strong and with weak correction. */
static void test_semi_random_bounds(void **state)
{
    (void)state;
    const double eps[] = {1.0, 0.01, 50.0};
    for (size_t e = 0; e < sizeof eps / sizeof eps[0]; e++) {
        ctl_config_t cfg = config(CTL_SEMI_ACTIVE);
        cfg.epsilon = eps[e];
        cfg.c_base_Nspm = 300;
        cfg.recover_s = 0.01;
        ctl_t *c = make(&cfg);
        uint64_t s = 20240601u + e;
        double t = 0;
        int above_base = 0, fallbacks = 0;
        for (int i = 0; i < 100000; i++) {
            ctl_meas_t m = meas_random(&s, &t);
            double cmd = ctl_update(c, &m);
            ctl_status_t st;
            ctl_status(c, &st);
            assert_true(isfinite(cmd));
            assert_true(cmd >= 0);
            assert_true(cmd >= cfg.c_min && cmd <= cfg.c_max);
            assert_true(st.c_var_Nspm >= 0 && st.C_var_Nmsrad >= 0);
            if (!st.fallback)
                assert_true(cmd >= cfg.c_base_Nspm);
            above_base += cmd > cfg.c_base_Nspm;
            fallbacks += st.fallback;
        }
        /* the sequence exercised both the law and the fallback */
        assert_true(above_base > 1000);
        assert_true(fallbacks > 100);
        ctl_destroy(c);
    }
}

static ctl_config_t semi_sharp(void)
{
    ctl_config_t cfg = config(CTL_SEMI_ACTIVE);
    cfg.epsilon = 0.5;
    cfg.a_c1 = 1.0;
    cfg.c_base_Nspm = 1000; /* C_base = 125 N m s/rad */
    cfg.smoothing_s = 1e-9; /* 1 - exp(-1e6) = 1: no smoothing at dt = 1 ms */
    return cfg;
}

/* Zero variable part when M_h opposes phi' or |phi'| <= deadband, even right
 * after a large one. */
static void test_semi_zero_var(void **state)
{
    (void)state;
    ctl_config_t cfg = semi_sharp();
    ctl_t *c = make(&cfg);
    const double cases[][2] = {
        {20, -0.1}, {-20, 0.1}, {20, 5e-4}, {-20, -1e-3}, {20, 1e-3}, {0, 0.2}, {20, 0}, {-1e4, 3},
    };
    double t = 0;
    ctl_meas_t m = meas(t, 0, 0);
    ctl_update(c, &m);
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        t += 1e-3;
        m = meas(t, 20, 0.1); /* a large variable part first */
        assert_true(ctl_update(c, &m) > 3000);
        t += 1e-3;
        m = meas(t, cases[i][0], cases[i][1]);
        double cmd = ctl_update(c, &m);
        ctl_status_t st;
        ctl_status(c, &st);
        assert_true(st.C_var_Nmsrad == 0);
        assert_true(cmd == 1000);
    }
    ctl_destroy(c);
}

/* Signs agreeing: C0* = M_h / (eps a_C1 phi'); the command is C0* / (n R^2). */
static void test_semi_exact(void **state)
{
    (void)state;
    ctl_config_t cfg = semi_sharp();
    ctl_t *c = make(&cfg);
    ctl_meas_t m = meas(0, 0, 0);
    ctl_update(c, &m);
    /* C0* = 20 / (0.5 * 0.1) = 400 N m s/rad; C_var = 275; c = 400 / 0.125 = 3200 */
    m = meas(1e-3, 20, 0.1);
    double cmd = ctl_update(c, &m);
    ctl_status_t st;
    ctl_status(c, &st);
    assert_true(fabs(cmd - 3200) < 1e-9);
    assert_true(fabs(st.C_var_Nmsrad - 275) < 1e-12);
    assert_true(fabs(st.c_var_Nspm - 2200) < 1e-9);
    assert_true(fabs(st.C0_Nmsrad - 400) < 1e-9);
    /* both negative: the same */
    m = meas(2e-3, -20, -0.1);
    assert_true(fabs(ctl_update(c, &m) - 3200) < 1e-9);
    /* a_C1 scales like eps */
    ctl_config_t c2 = cfg;
    c2.epsilon = 1.0;
    c2.a_c1 = 0.5;
    assert_int_equal(ctl_set_config(c, &c2, NULL, 0), 0);
    m = meas(3e-3, 20, 0.1);
    assert_true(fabs(ctl_update(c, &m) - 3200) < 1e-9);
    /* C0* below C_base: no variable part */
    m = meas(4e-3, 2, 0.1); /* C0* = 40 < 125 */
    assert_true(ctl_update(c, &m) == 1000);
    /* the cap on the variable part, then the clip at c_max */
    c2.c_var_max_Nspm = 1500;
    assert_int_equal(ctl_set_config(c, &c2, NULL, 0), 0);
    m = meas(5e-3, 200, 0.1);
    assert_true(fabs(ctl_update(c, &m) - 2500) < 1e-9);
    ctl_status(c, &st);
    assert_true(fabs(st.c_var_Nspm - 1500) < 1e-9);
    c2.c_var_max_Nspm = 9000;
    assert_int_equal(ctl_set_config(c, &c2, NULL, 0), 0);
    m = meas(6e-3, 200, 0.1);
    assert_true(ctl_update(c, &m) == 5000);
    ctl_destroy(c);
}

/* First-order smoothing at a fixed measurement: 1 - e^-1 = 63.2 % after one
 * time constant, 1 - e^-2 after two, also with an irregular tick. */
static void test_semi_smoothing_step(void **state)
{
    (void)state;
    ctl_config_t cfg = semi_sharp();
    cfg.smoothing_s = 5e-3;
    const double raw = 275; /* C_var_raw at M_h = 20, phi' = 0.1 */
    for (int irregular = 0; irregular < 2; irregular++) {
        ctl_t *c = make(&cfg);
        ctl_meas_t m = meas(0, 20, 0.1);
        ctl_update(c, &m); /* first sample: no interval yet, C_var = 0 */
        ctl_status_t st;
        ctl_status(c, &st);
        assert_true(st.C_var_Nmsrad == 0);
        double t = 0;
        for (int k = 1; k <= 10; k++) {
            if (irregular) { /* 0.25 ms then 0.75 ms: the same instants every 1 ms */
                m = meas(t + 2.5e-4, 20, 0.1);
                ctl_update(c, &m);
            }
            t = k * 1e-3;
            m = meas(t, 20, 0.1);
            double cmd = ctl_update(c, &m);
            ctl_status(c, &st);
            double want = raw * -expm1(-t / 5e-3);
            assert_true(fabs(st.C_var_Nmsrad - want) < 1e-9 * raw);
            assert_true(fabs(cmd - (1000 + st.C_var_Nmsrad / 0.125)) < 1e-9);
            if (k == 5)
                assert_true(fabs(st.C_var_Nmsrad / raw - 0.6321205588) < 1e-9);
            if (k == 10)
                assert_true(fabs(st.C_var_Nmsrad / raw - 0.8646647168) < 1e-9);
        }
        ctl_destroy(c);
    }
}

/* Feeds n good samples at 1 ms from t0; returns the last command. */
static double feed_good(ctl_t *c, double t0, int n)
{
    double cmd = 0;
    for (int i = 0; i < n; i++) {
        ctl_meas_t m = meas(t0 + i * 1e-3, 20, 0.1);
        cmd = ctl_update(c, &m);
    }
    return cmd;
}

static void expect_fallback(ctl_t *c, const char *reason, unsigned long count)
{
    ctl_status_t st;
    ctl_status(c, &st);
    assert_true(st.fallback);
    assert_string_equal(st.reason, reason);
    assert_int_equal(st.fallbacks, count);
    assert_true(st.command_Nspm == 2000);
}

static ctl_config_t semi_safety(void)
{
    ctl_config_t cfg = semi_sharp();
    cfg.fallback_Nspm = 2000;
    cfg.recover_s = 0.0995; /* 100 samples at 1 ms, clear of rounding in t */
    return cfg;
}

static void test_fallback_nan(void **state)
{
    (void)state;
    ctl_config_t cfg = semi_safety();
    ctl_t *c = make(&cfg);
    assert_true(fabs(feed_good(c, 0, 10) - 3200) < 1e-9);
    ctl_meas_t m = meas(0.010, 20, NAN);
    assert_true(ctl_update(c, &m) == 2000);
    expect_fallback(c, "housing_rate_rads: not finite", 1);
    m = meas(0.011, 20, 0.1);
    m.shaft_out_torque_Nm = -INFINITY;
    ctl_update(c, &m);
    expect_fallback(c, "shaft_out_torque_Nm: not finite", 1);
    m = meas(NAN, 20, 0.1);
    ctl_update(c, &m);
    expect_fallback(c, "t: not finite", 1);
    m = meas(0.012, 20, 0.1);
    m.damping_Nspm = NAN;
    ctl_update(c, &m);
    expect_fallback(c, "damping_Nspm: not finite", 1);
    assert_true(ctl_update(c, NULL) == 2000);
    expect_fallback(c, "measurement: missing", 1);
    ctl_status_t st;
    ctl_status(c, &st);
    assert_int_equal(st.bad_samples, 5);
    assert_int_equal(st.ticks, 15);
    ctl_destroy(c);
}

static void test_fallback_stale(void **state)
{
    (void)state;
    ctl_config_t cfg = semi_safety();
    /* t frozen: aged by period_s per call; stale beyond 50 repeats */
    ctl_t *c = make(&cfg);
    feed_good(c, 0, 5);
    ctl_meas_t m = meas(4e-3, 20, 0.1);
    for (int i = 1; i <= 50; i++) {
        assert_true(fabs(ctl_update(c, &m) - 3200) < 1e-9);
        ctl_status_t st;
        ctl_status(c, &st);
        assert_false(st.fallback);
    }
    assert_true(ctl_update(c, &m) == 2000);
    expect_fallback(c, "t: stale for 0.051 s", 1);
    ctl_destroy(c);
    /* a gap longer than stale_s */
    c = make(&cfg);
    feed_good(c, 1.0, 1);
    m = meas(1.04, 20, 0.1);
    assert_true(fabs(ctl_update(c, &m) - 3200) < 1e-9);
    m = meas(1.12, 20, 0.1);
    assert_true(ctl_update(c, &m) == 2000);
    expect_fallback(c, "t: stale for 0.08 s", 1);
    ctl_destroy(c);
    /* t going backwards */
    c = make(&cfg);
    feed_good(c, 2.0, 3);
    m = meas(1.5, 20, 0.1);
    assert_true(ctl_update(c, &m) == 2000);
    expect_fallback(c, "t: goes backwards, 1.5 s after 2.002 s", 1);
    /* the reset clock is the new reference: it recovers from there */
    assert_true(feed_good(c, 1.501, 100) == 2000);
    assert_true(fabs(feed_good(c, 1.601, 1) - 3200) < 1e-9);
    ctl_destroy(c);
}

/* A rig's sample comes with its age: older than stale_s (or none at all) is
 * stale whatever t says, and fresh samples recover after recover_s. */
static void test_fallback_age(void **state)
{
    (void)state;
    ctl_config_t cfg = semi_safety();
    ctl_t *c = make(&cfg);
    feed_good(c, 0, 5);
    ctl_meas_t m = meas(5e-3, 20, 0.1);
    m.age_s = 0.05; /* at the limit: still fresh */
    assert_true(fabs(ctl_update(c, &m) - 3200) < 1e-9);
    m.t = 6e-3;
    m.age_s = 0.0625;
    assert_true(ctl_update(c, &m) == 2000);
    expect_fallback(c, "t: the sample is 0.0625 s old (at most 0.05 s)", 1);
    m.t = 7e-3;
    m.age_s = INFINITY;
    assert_true(ctl_update(c, &m) == 2000);
    expect_fallback(c, "t: no sample yet", 1);
    m.t = 8e-3;
    m.age_s = NAN;
    assert_true(ctl_update(c, &m) == 2000);
    expect_fallback(c, "t: the sample is nan s old (at most 0.05 s)", 1);
    /* a clock ahead of ours gives negative ages: fresh */
    m.age_s = -0.5;
    double t = 9e-3;
    for (int i = 0; i < 100; i++, t += 1e-3) {
        m.t = t;
        assert_true(ctl_update(c, &m) == 2000); /* recover_s of good samples first */
    }
    m.t = t;
    assert_true(fabs(ctl_update(c, &m) - 3200) < 1e-9);
    ctl_destroy(c);
}

static void test_fallback_range(void **state)
{
    (void)state;
    ctl_config_t cfg = semi_safety();
    const struct {
        size_t offset;
        double v;
        const char *reason;
    } cases[] = {
        {offsetof(ctl_meas_t, housing_torque_Nm), 1.2e5, "housing_torque_Nm: |1.2e+05| > 1e+05"},
        {offsetof(ctl_meas_t, housing_torque_Nm), -1.2e5, "housing_torque_Nm: |-1.2e+05| > 1e+05"},
        {offsetof(ctl_meas_t, housing_angle_rad), 0.6, "housing_angle_rad: |0.6| > 0.5"},
        {offsetof(ctl_meas_t, motor_speed_rpm), 3100, "motor_speed_rpm: |3100| > 3000"},
        {offsetof(ctl_meas_t, tool_speed_rpm), -3500, "tool_speed_rpm: |-3500| > 3000"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        ctl_t *c = make(&cfg);
        feed_good(c, 0, 3);
        ctl_meas_t m = meas(3e-3, 20, 0.1);
        *(double *)((char *)&m + cases[i].offset) = cases[i].v;
        assert_true(ctl_update(c, &m) == 2000);
        expect_fallback(c, cases[i].reason, 1);
        ctl_destroy(c);
    }
    /* at the limit is still in range */
    ctl_t *c = make(&cfg);
    ctl_meas_t m = meas(0, 1e5, 0.1);
    m.housing_angle_rad = -0.5;
    m.motor_speed_rpm = 3000;
    ctl_update(c, &m);
    ctl_status_t st;
    ctl_status(c, &st);
    assert_false(st.fallback);
    assert_true(st.meas_ok);
    ctl_destroy(c);
}

/* Recovery only after recover_s of good samples; a bad one restarts the
 * wait; the smoothing restarts from 0; each episode counts once. */
static void test_recovery(void **state)
{
    (void)state;
    ctl_config_t cfg = semi_safety();
    cfg.smoothing_s = 5e-3;
    ctl_t *c = make(&cfg);
    feed_good(c, 0, 100); /* C_var near its raw value */
    ctl_meas_t m = meas(0.100, 20, NAN);
    ctl_update(c, &m);
    /* good from t = 0.101: still fallback up to t = 0.199 (98 ms of good samples) */
    for (int i = 1; i < 100; i++) {
        m = meas(0.100 + i * 1e-3, 20, 0.1);
        assert_true(ctl_update(c, &m) == 2000);
    }
    /* a bad sample at 0.200 restarts the wait */
    m = meas(0.200, 1e6, 0.1);
    ctl_update(c, &m);
    expect_fallback(c, "housing_torque_Nm: |1e+06| > 1e+05", 1);
    for (int i = 1; i <= 100; i++) { /* up to t = 0.300: 99 ms of good samples */
        m = meas(0.200 + i * 1e-3, 20, 0.1);
        assert_true(ctl_update(c, &m) == 2000);
    }
    /* t = 0.301: 100 ms after the first good sample at 0.201, >= recover_s */
    m = meas(0.301, 20, 0.1);
    double cmd = ctl_update(c, &m);
    ctl_status_t st;
    ctl_status(c, &st);
    assert_false(st.fallback);
    assert_true(st.meas_ok);
    assert_int_equal(st.fallbacks, 1);
    assert_string_equal(st.reason, "housing_torque_Nm: |1e+06| > 1e+05"); /* the last cause */
    /* smoothing restarted from 0: one 1 ms step of the 5 ms lag */
    double want = 275 * -expm1(-1e-3 / 5e-3);
    assert_true(fabs(st.C_var_Nmsrad - want) < 1e-9);
    assert_true(fabs(cmd - (1000 + want / 0.125)) < 1e-8);
    /* a second episode counts again */
    m = meas(0.302, NAN, 0.1);
    ctl_update(c, &m);
    expect_fallback(c, "housing_torque_Nm: not finite", 2);
    ctl_destroy(c);
}

static void test_set_config(void **state)
{
    (void)state;
    ctl_config_t cfg = semi_sharp();
    ctl_t *c = make(&cfg);
    feed_good(c, 0, 3);
    ctl_config_t bad = cfg;
    bad.epsilon = -1;
    char why[128] = "";
    assert_int_equal(ctl_set_config(c, &bad, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "epsilon: must be in (0, 100], got -1");
    ctl_config_t now;
    ctl_get_config(c, &now);
    assert_true(now.epsilon == 0.5 && now.c_max == 5000 && now.mode == CTL_SEMI_ACTIVE);
    ctl_meas_t m = meas(3e-3, 20, 0.1);
    assert_true(fabs(ctl_update(c, &m) - 3200) < 1e-9); /* still eps = 0.5 */
    bad = cfg;
    bad.c_max = 50; /* below c_min */
    assert_int_equal(ctl_set_config(c, &bad, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "c_max: must be finite and >= c_min (100), got 50");
    assert_int_equal(ctl_set_config(c, NULL, why, sizeof why), TD_EINVAL);
    ctl_get_config(c, &now);
    assert_true(now.epsilon == 0.5 && now.c_max == 5000);
    /* a good change takes effect at the next tick */
    ctl_config_t good = cfg;
    good.epsilon = 1.0;
    assert_int_equal(ctl_set_config(c, &good, why, sizeof why), 0);
    m = meas(4e-3, 20, 0.1);
    assert_true(fabs(ctl_update(c, &m) - 1600) < 1e-9);
    /* a mode change restarts the smoothing state */
    good.mode = CTL_CONSTANT;
    assert_int_equal(ctl_set_config(c, &good, why, sizeof why), 0);
    ctl_status_t st;
    ctl_status(c, &st);
    assert_true(st.C_var_Nmsrad == 0);
    m = meas(5e-3, 20, 0.1);
    assert_true(ctl_update(c, &m) == good.constant_Nspm);
    ctl_destroy(c);
}

static void test_determinism(void **state)
{
    (void)state;
    ctl_config_t cfg = config(CTL_SEMI_ACTIVE);
    cfg.c_base_Nspm = 500;
    cfg.recover_s = 0.02;
    ctl_t *a = make(&cfg), *b = make(&cfg);
    uint64_t sa = 7, sb = 7;
    double ta = 0, tb = 0;
    int differ = 0;
    double prev = -1;
    for (int i = 0; i < 20000; i++) {
        ctl_meas_t ma = meas_random(&sa, &ta), mb = meas_random(&sb, &tb);
        double ya = ctl_update(a, &ma), yb = ctl_update(b, &mb);
        assert_memory_equal(&ya, &yb, sizeof ya);
        differ += ya != prev;
        prev = ya;
    }
    assert_true(differ > 1000); /* the outputs did vary */
    ctl_status_t st_a, st_b;
    ctl_status(a, &st_a);
    ctl_status(b, &st_b);
    assert_memory_equal(&st_a, &st_b, sizeof st_a);
    ctl_destroy(a);
    ctl_destroy(b);
}

static void test_create_rejects(void **state)
{
    (void)state;
    const struct {
        size_t offset; /* a double field; SIZE_MAX: special case below */
        double v;
        const char *why;
    } cases[] = {
        {offsetof(ctl_config_t, epsilon), -1, "epsilon: must be in (0, 100], got -1"},
        {offsetof(ctl_config_t, epsilon), 0, "epsilon: must be in (0, 100], got 0"},
        {offsetof(ctl_config_t, epsilon), 101, "epsilon: must be in (0, 100], got 101"},
        {offsetof(ctl_config_t, c_min), -5, "c_min: must be finite and >= 0, got -5"},
        {offsetof(ctl_config_t, c_max), NAN, "c_max: must be finite and >= c_min (100), got nan"},
        {offsetof(ctl_config_t, constant_Nspm), -1,
         "constant_Nspm: must be finite and >= 0, got -1"},
        {offsetof(ctl_config_t, arm_radius), 0, "arm_radius: must be finite and > 0, got 0"},
        {offsetof(ctl_config_t, a_c1), INFINITY, "a_c1: must be finite and > 0, got inf"},
        {offsetof(ctl_config_t, c_base_Nspm), 6000,
         "c_base_Nspm: must be in [c_min, c_max] = [100, 5000], got 6000"},
        {offsetof(ctl_config_t, rate_deadband_rads), 0,
         "rate_deadband_rads: must be finite and > 0, got 0"},
        {offsetof(ctl_config_t, smoothing_s), -1e-3,
         "smoothing_s: must be finite and >= 0, got -0.001"},
        {offsetof(ctl_config_t, c_var_max_Nspm), NAN,
         "c_var_max_Nspm: must be finite and >= 0, got nan"},
        {offsetof(ctl_config_t, fallback_Nspm), -2,
         "fallback_Nspm: must be finite and >= 0, got -2"},
        {offsetof(ctl_config_t, period_s), 0, "period_s: must be finite and > 0, got 0"},
        {offsetof(ctl_config_t, stale_s), -1, "stale_s: must be finite and > 0, got -1"},
        {offsetof(ctl_config_t, torque_max_Nm), 0, "torque_max_Nm: must be finite and > 0, got 0"},
        {offsetof(ctl_config_t, angle_max_rad), -0.1,
         "angle_max_rad: must be finite and > 0, got -0.1"},
        {offsetof(ctl_config_t, speed_max_rpm), INFINITY,
         "speed_max_rpm: must be finite and > 0, got inf"},
        {offsetof(ctl_config_t, recover_s), -0.5, "recover_s: must be finite and >= 0, got -0.5"},
    };
    char why[128];
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        ctl_config_t cfg = config(CTL_SEMI_ACTIVE);
        *(double *)((char *)&cfg + cases[i].offset) = cases[i].v;
        why[0] = 0;
        assert_null(ctl_create(&cfg, why, sizeof why));
        assert_string_equal(why, cases[i].why);
        assert_int_equal(ctl_config_check(&cfg, NULL, 0), TD_EINVAL);
    }
    ctl_config_t cfg = config(CTL_OFF);
    cfg.actuators = 0;
    assert_null(ctl_create(&cfg, why, sizeof why));
    assert_string_equal(why, "actuators: must be >= 1, got 0");
    cfg = config(CTL_OFF);
    cfg.mode = (ctl_mode_t)7;
    assert_null(ctl_create(&cfg, why, sizeof why));
    assert_string_equal(why, "mode: must be off, constant or semi-active, got 7");
    assert_null(ctl_create(NULL, why, sizeof why));
    assert_null(ctl_create(NULL, NULL, 0)); /* no reason buffer: still safe */
    /* a small buffer truncates, never overflows */
    cfg = config(CTL_OFF);
    cfg.epsilon = -1;
    char small[8];
    assert_null(ctl_create(&cfg, small, sizeof small));
    assert_string_equal(small, "epsilon");
    ctl_destroy(NULL);
}

static void test_mode_names(void **state)
{
    (void)state;
    const ctl_mode_t all[] = {CTL_OFF, CTL_CONSTANT, CTL_SEMI_ACTIVE};
    const char *names[] = {"off", "constant", "semi-active"};
    for (int i = 0; i < 3; i++) {
        assert_string_equal(ctl_mode_name(all[i]), names[i]);
        ctl_mode_t m = (ctl_mode_t)-1;
        assert_int_equal(ctl_mode_parse(names[i], &m), 0);
        assert_int_equal(m, all[i]);
    }
    ctl_mode_t m = CTL_CONSTANT;
    assert_int_equal(ctl_mode_parse("semi_active", &m), TD_EINVAL);
    assert_int_equal(ctl_mode_parse("", &m), TD_EINVAL);
    assert_int_equal(ctl_mode_parse(NULL, &m), TD_EINVAL);
    assert_int_equal(m, CTL_CONSTANT);
    assert_string_equal(ctl_mode_name((ctl_mode_t)9), "unknown");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_defaults),           cmocka_unit_test(test_off),
        cmocka_unit_test(test_constant_clip),      cmocka_unit_test(test_open_loop_ignores_faults),
        cmocka_unit_test(test_semi_random_bounds), cmocka_unit_test(test_semi_zero_var),
        cmocka_unit_test(test_semi_exact),         cmocka_unit_test(test_semi_smoothing_step),
        cmocka_unit_test(test_fallback_nan),       cmocka_unit_test(test_fallback_stale),
        cmocka_unit_test(test_fallback_age),
        cmocka_unit_test(test_fallback_range),     cmocka_unit_test(test_recovery),
        cmocka_unit_test(test_set_config),         cmocka_unit_test(test_determinism),
        cmocka_unit_test(test_create_rejects),     cmocka_unit_test(test_mode_names),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
