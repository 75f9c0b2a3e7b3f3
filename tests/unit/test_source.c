/* The simulated source (daemon/source.h, daemon/source_sim.c): reads advance
 * the plant by one control period; a start-up is built off the engine
 * thread and swapped in at a later read; a load change survives a start-up
 * that was being built when it came; a divergence asks for a start-up by
 * itself; every simulation is freed (LSan watches). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <time.h>

#include <cmocka.h>

#include "common/err.h"
#include "daemon/source.h"

static plant_t plant;

static source_t *make(sim_model_t model)
{
    sim_config_t sc;
    sim_config_default(&sc);
    sc.model = model;
    char why[200] = "";
    source_t *s = source_sim_create(&plant, &sc, 1e-3, 1125, why, sizeof why);
    if (!s)
        fail_msg("source_sim_create: %s", why);
    return s;
}

static void nap(void)
{
    struct timespec ts = {0, 1000000};
    nanosleep(&ts, NULL);
}

/* Reads until one reports a new start-up (at most 5 s of 1 ms naps); returns
 * the number of reads it took, -1 if none did. */
static int until_restarted(source_t *s, source_meas_t *m)
{
    for (int i = 0; i < 5000; i++) {
        int rc = s->ops->read(s, m);
        assert_true(rc == 0 || rc == TD_EBUSY);
        if (rc == 0 && m->restarted)
            return i + 1;
        nap();
    }
    return -1;
}

static void test_reads_advance(void **state)
{
    (void)state;
    source_t *s = make(SIM_HYBRID);
    assert_string_equal(s->ops->name, "simulation");
    source_meas_t m;
    assert_int_equal(s->ops->read(s, &m), 0);
    assert_true(m.restarted); /* the first read starts the first run */
    assert_true(fabs(m.plant_t - 1e-3) < 1e-12);
    for (int i = 0; i < 499; i++)
        assert_int_equal(s->ops->read(s, &m), 0);
    assert_false(m.restarted);
    assert_true(fabs(m.plant_t - 0.5) < 1e-9);
    for (int c = 0; c < FRAME_N_CHANNELS; c++) {
        assert_true(isfinite(m.v[c]));
        assert_true(m.age_s[c] == 0);
    }
    assert_true(m.v[FRAME_CH_motor_speed_rpm] > 10); /* the motor is running up */
    assert_true(m.v[FRAME_CH_damping_cmd_Nspm] == 1125);
    s->ops->command(s, 2000);
    assert_int_equal(s->ops->read(s, &m), 0);
    assert_true(m.v[FRAME_CH_damping_cmd_Nspm] == 2000);
    source_destroy(s);
}

static void test_startup_off_thread(void **state)
{
    (void)state;
    for (int model = 0; model < 2; model++) {
        source_t *s = make(model == 0 ? SIM_HYBRID : SIM_FEM);
        source_meas_t m;
        for (int i = 0; i < 300; i++)
            assert_int_equal(s->ops->read(s, &m), 0);
        source_req_t r = {.kind = SOURCE_REQ_STARTUP};
        assert_int_equal(s->ops->request(s, &r), 0);
        int rc = s->ops->request(s, &r); /* one at a time */
        assert_true(rc == TD_EBUSY || rc == 0);
        /* the running simulation keeps going while the new one is built */
        assert_int_equal(s->ops->read(s, &m), 0);
        int reads = until_restarted(s, &m);
        assert_true(reads >= 1);
        assert_true(fabs(m.plant_t - 1e-3) < 1e-12); /* from standstill again */
        assert_true(m.v[FRAME_CH_motor_speed_rpm] < 50);
        source_stats_t st;
        s->ops->stats(s, &st);
        assert_int_equal(st.startups, 2);
        assert_true(st.builds >= 1);
        assert_string_equal(st.error, "");
        source_destroy(s);
    }
}

/* A load change that arrives while a start-up is being built applies to the
 * new run too (its simulation was built with the old load). */
static void test_load_survives_startup(void **state)
{
    (void)state;
    source_t *s = make(SIM_FEM);
    source_meas_t m;
    source_req_t bad = {.kind = SOURCE_REQ_LOAD};
    load_default(&bad.load);
    bad.load.k = -1;
    assert_int_equal(s->ops->request(s, &bad), TD_EINVAL);
    source_req_t up = {.kind = SOURCE_REQ_STARTUP};
    assert_int_equal(s->ops->request(s, &up), 0);
    source_req_t l = {.kind = SOURCE_REQ_LOAD};
    load_default(&l.load);
    l.load.a = 0; /* a constant retarding torque: the load channel has no steps */
    assert_int_equal(s->ops->request(s, &l), 0);
    assert_true(until_restarted(s, &m) >= 1);
    /* run up for 3 s: with a = 0 the retarding torque is (M_n/Omega_n) Omega, smooth */
    double lo = INFINITY, hi = -INFINITY;
    for (int i = 0; i < 3000; i++) {
        assert_int_equal(s->ops->read(s, &m), 0);
        if (i >= 2500) {
            lo = fmin(lo, m.v[FRAME_CH_load_torque_Nm]);
            hi = fmax(hi, m.v[FRAME_CH_load_torque_Nm]);
        }
    }
    /* with a = 1 the square wave would swing it between 0 and about 2 kappa M_n */
    assert_true(hi - lo < 0.2 * (hi + lo) / 2);
    source_destroy(s);
}

/* With winding resistances of 60 ohm the motor's electrical time constants
 * (L/R, about 2 ms here) put the explicit RK4 of its fluxes outside its
 * stability limit at dt = 0.5 ms: the state blows up within a few steps
 * (`torsion simulate` on such a plant stops at step 7). The source reports
 * the divergence once, then prepares a start-up by itself. */
static void test_divergence_restarts(void **state)
{
    (void)state;
    sim_config_t sc;
    sim_config_default(&sc);
    plant_t p = plant;
    p.motor.R1 = p.motor.R2 = 60;
    char why[200] = "";
    source_t *s = source_sim_create(&p, &sc, 1e-3, 1125, why, sizeof why);
    assert_non_null(s);
    source_meas_t m;
    int rc = 0, reads = 0;
    while (rc == 0 && reads < 10000) {
        rc = s->ops->read(s, &m);
        reads++;
    }
    assert_int_equal(rc, TD_ERANGE);
    source_stats_t st;
    s->ops->stats(s, &st);
    assert_int_equal(st.divergences, 1);
    /* until the new run is ready there is nothing to read, and the request is taken */
    source_req_t r = {.kind = SOURCE_REQ_STARTUP};
    assert_int_equal(s->ops->request(s, &r), TD_EBUSY);
    int got = -1;
    for (int i = 0; i < 5000 && got < 0; i++) {
        rc = s->ops->read(s, &m);
        assert_true(rc == TD_EBUSY || rc == 0 || rc == TD_ERANGE);
        if (rc == 0 && m.restarted)
            got = i;
        else if (rc == TD_ERANGE)
            break; /* the new run diverged in its first period: it was swapped in too */
        nap();
    }
    s->ops->stats(s, &st);
    assert_true(st.startups >= 2);
    source_destroy(s);
}

/* Destroyed with a start-up still being built: nothing leaks. */
static void test_destroy_while_building(void **state)
{
    (void)state;
    source_t *s = make(SIM_FEM);
    source_req_t r = {.kind = SOURCE_REQ_STARTUP};
    assert_int_equal(s->ops->request(s, &r), 0);
    source_destroy(s);
    source_destroy(NULL);
}

static void test_bad_period(void **state)
{
    (void)state;
    sim_config_t sc;
    sim_config_default(&sc);
    char why[200];
    assert_null(source_sim_create(&plant, &sc, 0.7e-3, 1125, why, sizeof why));
    assert_string_equal(why, "source: the control period must be a whole number of steps dt");
}

static int setup(void **state)
{
    (void)state;
    return plant_reference(&plant);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_reads_advance),          cmocka_unit_test(test_startup_off_thread),
        cmocka_unit_test(test_load_survives_startup),  cmocka_unit_test(test_divergence_restarts),
        cmocka_unit_test(test_destroy_while_building), cmocka_unit_test(test_bad_period),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
