/* The rig source (daemon/source.h, daemon/source_rig.c): the newest time
 * stamp of each channel wins whatever the order of arrival; ages count from
 * the read; the housing rate is measured when sent, else the derivative of
 * the angle's two newest samples; the engine's command is its own; reads
 * beside concurrent writers always see a consistent (time, value) pair
 * (also under ThreadSanitizer: make tsan-unit). */
#include <math.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stddef.h>
#include <time.h>

#include <cmocka.h>

#include "common/err.h"
#include "daemon/source.h"

static double unix_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static source_t *make(void)
{
    char why[128] = "";
    source_t *s = source_rig_create(why, sizeof why);
    if (!s)
        fail_msg("source_rig_create: %s", why);
    return s;
}

static void test_empty(void **state)
{
    (void)state;
    source_t *s = make();
    assert_string_equal(s->ops->name, "rig");
    source_meas_t m;
    double before = unix_now();
    assert_int_equal(s->ops->read(s, &m), 0);
    for (int c = 0; c < FRAME_N_CHANNELS; c++) {
        if (c == FRAME_CH_damping_cmd_Nspm)
            continue;
        assert_true(isnan(m.v[c]));
        assert_true(isinf(m.age_s[c]) && m.age_s[c] > 0);
    }
    assert_true(isnan(m.housing_rate_rads));
    assert_false(m.restarted);
    assert_true(m.now_unix >= before && m.now_unix <= unix_now());
    assert_true(m.plant_t >= 0 && m.plant_t < 1);
    source_req_t r = {.kind = SOURCE_REQ_STARTUP};
    assert_int_equal(s->ops->request(s, &r), TD_ENOTSUP);
    r.kind = SOURCE_REQ_LOAD;
    assert_int_equal(s->ops->request(s, &r), TD_ENOTSUP);
    source_stats_t st;
    s->ops->stats(s, &st);
    assert_int_equal(st.startups, 0);
    assert_false(source_rig_rate_measured(s));
    source_destroy(s);
    source_destroy(NULL);
}

static void test_newest_wins(void **state)
{
    (void)state;
    source_t *s = make();
    double t = unix_now() - 0.5;
    const int ch = FRAME_CH_housing_torque_Nm;
    assert_true(source_rig_update(s, ch, t, 410.5));
    assert_false(source_rig_update(s, ch, t - 1e-3, 999)); /* older: arrived late */
    assert_false(source_rig_update(s, ch, t, 998));        /* same time: the first stays */
    source_meas_t m;
    assert_int_equal(s->ops->read(s, &m), 0);
    assert_true(m.v[ch] == 410.5);
    assert_true(m.age_s[ch] >= 0.5 && m.age_s[ch] < 0.6);
    assert_true(m.now_unix - m.age_s[ch] == t); /* the sample's time, exactly */
    assert_true(isnan(m.v[FRAME_CH_shaft_in_torque_Nm])); /* others untouched */
    assert_true(source_rig_update(s, ch, t + 0.25, -3));
    assert_int_equal(s->ops->read(s, &m), 0);
    assert_true(m.v[ch] == -3 && m.now_unix - m.age_s[ch] == t + 0.25);
    /* a later read ages the same sample */
    double age = m.age_s[ch];
    struct timespec ts = {0, 2000000};
    nanosleep(&ts, NULL);
    assert_int_equal(s->ops->read(s, &m), 0);
    assert_true(m.age_s[ch] >= age + 2e-3);
    /* refused: bad channel, a time that is no number */
    assert_false(source_rig_update(s, -1, t + 1, 1));
    assert_false(source_rig_update(s, SOURCE_RIG_CHANNELS, t + 1, 1));
    assert_false(source_rig_update(s, ch, NAN, 1));
    assert_false(source_rig_update(s, ch, INFINITY, 1));
    source_destroy(s);
}

static void test_command_is_the_engines(void **state)
{
    (void)state;
    source_t *s = make();
    s->ops->command(s, 1125);
    assert_false(source_rig_update(s, FRAME_CH_damping_cmd_Nspm, unix_now(), 5));
    source_meas_t m;
    assert_int_equal(s->ops->read(s, &m), 0);
    assert_true(m.v[FRAME_CH_damping_cmd_Nspm] == 1125);
    assert_true(m.age_s[FRAME_CH_damping_cmd_Nspm] == 0);
    s->ops->command(s, 800);
    assert_int_equal(s->ops->read(s, &m), 0);
    assert_true(m.v[FRAME_CH_damping_cmd_Nspm] == 800);
    source_destroy(s);
}

static void test_housing_rate(void **state)
{
    (void)state;
    source_t *s = make();
    const int a = FRAME_CH_housing_angle_rad;
    double t0 = unix_now() - 0.01;
    source_meas_t m;
    assert_true(source_rig_update(s, a, t0, 0.010));
    assert_int_equal(s->ops->read(s, &m), 0);
    assert_true(isnan(m.housing_rate_rads)); /* one sample: no derivative yet */
    assert_true(source_rig_update(s, a, t0 + 0.001, 0.012));
    assert_int_equal(s->ops->read(s, &m), 0);
    double want = (0.012 - 0.010) / ((t0 + 0.001) - t0);
    assert_true(fabs(m.housing_rate_rads - want) < 1e-12 * fabs(want));
    /* Unix s as a double resolve 0.24 us today: 1 ms apart, the derivative is within 0.05 % */
    assert_true(fabs(m.housing_rate_rads - 2.0) < 1e-3);
    /* a late sample between the two newest: the derivative over the newest pair */
    assert_false(source_rig_update(s, a, t0 + 0.0005, 0.0115));
    assert_int_equal(s->ops->read(s, &m), 0);
    want = (0.012 - 0.0115) / ((t0 + 0.001) - (t0 + 0.0005));
    assert_true(fabs(m.housing_rate_rads - want) < 1e-12 * fabs(want));
    /* one older than both changes nothing */
    assert_false(source_rig_update(s, a, t0 - 1, 5));
    assert_int_equal(s->ops->read(s, &m), 0);
    assert_true(fabs(m.housing_rate_rads - want) < 1e-12 * fabs(want));
    assert_true(m.v[a] == 0.012);
    /* measured: used from now on, even with an older stamp than the derivative's */
    assert_true(source_rig_update(s, SOURCE_RIG_RATE, t0 + 0.0002, 0.75));
    assert_true(source_rig_rate_measured(s));
    assert_true(source_rig_update(s, a, t0 + 0.002, 0.02));
    assert_int_equal(s->ops->read(s, &m), 0);
    assert_true(m.housing_rate_rads == 0.75);
    assert_true(m.v[a] == 0.02);
    assert_true(source_rig_update(s, SOURCE_RIG_RATE, t0 + 0.003, -0.5));
    assert_false(source_rig_update(s, SOURCE_RIG_RATE, t0 + 0.0025, 9));
    assert_int_equal(s->ops->read(s, &m), 0);
    assert_true(m.housing_rate_rads == -0.5);
    source_destroy(s);
}

/* ---- concurrent writers and the engine's reads ---- */

static struct {
    source_t *s;
    double t0;
    _Atomic bool stop;
    _Atomic long writes;
} W;

/* Each writer stamps values v = 2 (t - t0) + ch on every channel: a read
 * that mixed the time of one write with the value of another would break
 * the relation. */
static void *writer_main(void *arg)
{
    long k = (long)(intptr_t)arg;
    while (!atomic_load(&W.stop)) {
        double t = W.t0 + 1e-6 * (double)k;
        for (int c = 0; c < FRAME_N_CHANNELS; c++)
            if (c != FRAME_CH_damping_cmd_Nspm)
                source_rig_update(W.s, c, t, 2 * (t - W.t0) + c);
        k += 2; /* the two writers interleave their stamps */
        atomic_fetch_add(&W.writes, 1);
    }
    return NULL;
}

static void test_concurrent_reads(void **state)
{
    (void)state;
    W.s = make();
    W.t0 = unix_now();
    atomic_store(&W.stop, false);
    atomic_store(&W.writes, 0);
    pthread_t th[2];
    for (long i = 0; i < 2; i++)
        assert_int_equal(pthread_create(&th[i], NULL, writer_main, (void *)(intptr_t)i), 0);
    double last[FRAME_N_CHANNELS];
    for (int c = 0; c < FRAME_N_CHANNELS; c++)
        last[c] = -INFINITY;
    long reads = 0, seen = 0;
    double end = unix_now() + 0.3;
    while (unix_now() < end || atomic_load(&W.writes) < 100) {
        source_meas_t m;
        assert_int_equal(W.s->ops->read(W.s, &m), 0);
        reads++;
        for (int c = 0; c < FRAME_N_CHANNELS; c++) {
            if (c == FRAME_CH_damping_cmd_Nspm || isnan(m.v[c]))
                continue;
            double t = m.now_unix - m.age_s[c];
            assert_true(t >= last[c]); /* the newest never goes back */
            last[c] = t;
            assert_true(fabs(m.v[c] - (2 * (t - W.t0) + c)) < 1e-9);
            seen++;
        }
    }
    atomic_store(&W.stop, true);
    for (int i = 0; i < 2; i++)
        pthread_join(th[i], NULL);
    assert_true(reads > 100 && seen > 0);
    source_destroy(W.s);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_empty),
        cmocka_unit_test(test_newest_wins),
        cmocka_unit_test(test_command_is_the_engines),
        cmocka_unit_test(test_housing_rate),
        cmocka_unit_test(test_concurrent_reads),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
