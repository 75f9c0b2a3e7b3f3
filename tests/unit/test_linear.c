/* Linearised electromechanical modes: the operating point, agreement of the
 * two mechanical models, the mechanical limit, and the effect of housing
 * damping. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "model/hybrid.h"
#include "model/linear.h"
#include "model/motor.h"

static lin_result_t r1, r2; /* large: static storage */

static void lin(const plant_t *p, sim_model_t model, chain_housing_t hs, double c, lin_result_t *r)
{
    sim_config_t cfg;
    sim_config_default(&cfg);
    cfg.model = model;
    cfg.housing = hs;
    char why[256] = "";
    if (lin_operating_modes(p, &cfg, c, 120.0, r, why, sizeof why))
        fail_msg("lin_operating_modes: %s", why);
}

static const lin_mode_t *first_oscillatory(const lin_result_t *r)
{
    for (int k = 0; k < r->n_modes; k++)
        if (r->modes[k].freq_hz > 0)
            return &r->modes[k];
    return NULL;
}

/* The operating point lies on the load line: T_el = M_n w / w_n = the
 * equivalent circuit's torque at that slip. */
static void test_operating_point(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    lin(&p, SIM_HYBRID, CHAIN_HOUSING_PLANT, 0.0, &r1);
    double w = r1.speed_rpm * M_PI / 30, wn = 1465 * M_PI / 30;
    assert_true(fabs(r1.torque_Nm - 143.0 * w / wn) < 1e-6 * 143);
    assert_true(fabs(r1.torque_Nm / motor_steady_torque(&p.motor, r1.slip) - 1) < 1e-6);
    assert_true(fabs(r1.speed_rpm - 1465) < 1.0); /* the fitted rated point */
    assert_int_equal(r1.n_states, 2 * 7 + 4);
}

/* FEM (444 states) and hybrid (18 states) give the same coupled modes. */
static void test_fem_matches_hybrid(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    lin(&p, SIM_HYBRID, CHAIN_HOUSING_PLANT, 1125.0, &r1);
    lin(&p, SIM_FEM, CHAIN_HOUSING_PLANT, 1125.0, &r2);
    int n_osc1 = 0, n_osc2 = 0;
    for (int k = 0; k < r1.n_modes; k++)
        n_osc1 += r1.modes[k].freq_hz > 0;
    for (int k = 0; k < r2.n_modes; k++)
        n_osc2 += r2.modes[k].freq_hz > 0;
    assert_int_equal(n_osc1, n_osc2);
    for (int k = 0, j = 0; k < r1.n_modes; k++) {
        if (r1.modes[k].freq_hz == 0)
            continue;
        while (r2.modes[j].freq_hz == 0)
            j++;
        assert_true(fabs(r2.modes[j].freq_hz / r1.modes[k].freq_hz - 1) < 2e-3);
        assert_true(fabs(r2.modes[j].damping_ratio - r1.modes[k].damping_ratio) < 2e-3);
        j++;
    }
}

/* Housing participation is zero with a rigid housing; the coupled first
 * mode lies below the mechanical f1 (the motor's field acts as a soft
 * spring and a damper) and is well damped. */
static void test_rigid_and_coupling(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    lin(&p, SIM_HYBRID, CHAIN_HOUSING_RIGID, 0.0, &r1);
    for (int k = 0; k < r1.n_modes; k++)
        assert_true(r1.modes[k].housing == 0.0);
    const lin_mode_t *m1 = first_oscillatory(&r1);
    assert_non_null(m1);
    assert_true(m1->freq_hz > 1.0 && m1->freq_hz < 4.883);
    assert_true(m1->damping_ratio > 0.05 && m1->damping_ratio < 0.5);
    /* the mechanical 51.42 Hz mode is still there, lightly damped */
    int found = 0;
    for (int k = 0; k < r1.n_modes; k++)
        found += fabs(r1.modes[k].freq_hz - 51.4) < 0.5 && r1.modes[k].damping_ratio < 0.05;
    assert_int_equal(found, 1);
}

/* Housing damping adds damping to the first coupled mode up to an interior
 * optimum; beyond it the housing locks and the mode tends to its
 * rigid-housing damping. Every mode stays stable. */
static void test_damping_optimum(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    const double cs[3] = {0.0, 1125.0, 5000.0};
    double z[3];
    for (int i = 0; i < 3; i++) {
        lin(&p, SIM_HYBRID, CHAIN_HOUSING_ELASTIC, cs[i], &r1);
        z[i] = first_oscillatory(&r1)->damping_ratio;
        for (int k = 0; k < r1.n_modes; k++)
            assert_true(r1.modes[k].re < 0);
    }
    assert_true(z[1] > z[0] + 0.02);
    assert_true(z[1] > z[2]);
    lin(&p, SIM_HYBRID, CHAIN_HOUSING_RIGID, 0.0, &r2);
    double zr = first_oscillatory(&r2)->damping_ratio;
    assert_true(fabs(z[2] - zr) < fabs(z[1] - zr));
}

static void test_needs_motor(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    p.has_motor = false;
    sim_config_t cfg;
    sim_config_default(&cfg);
    char why[256] = "";
    assert_int_not_equal(lin_operating_modes(&p, &cfg, 0, 100, &r1, why, sizeof why), 0);
    assert_non_null(strstr(why, "motor"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_operating_point),
        cmocka_unit_test(test_fem_matches_hybrid),
        cmocka_unit_test(test_rigid_and_coupling),
        cmocka_unit_test(test_damping_optimum),
        cmocka_unit_test(test_needs_motor),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
