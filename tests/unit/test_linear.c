/* Linearised electromechanical modes: the operating point, the modal basis,
 * agreement of the two mechanical models on the reference drive and on badly
 * conditioned plants (stiff or light shafts), the checks of every pair and the
 * refusals, the mechanical limit, and the effect of housing damping. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "common/err.h"
#include "model/hybrid.h"
#include "model/linear.h"
#include "model/motor.h"

static lin_result_t r1, r2; /* large: static storage */
static char why[640];

static int lin_rc(const plant_t *p, sim_model_t model, chain_housing_t hs, double c, double fmax,
                  lin_result_t *r)
{
    sim_config_t cfg;
    sim_config_default(&cfg);
    cfg.model = model;
    cfg.housing = hs;
    why[0] = '\0';
    return lin_operating_modes(p, &cfg, c, fmax, r, why, sizeof why);
}

static void lin(const plant_t *p, sim_model_t model, chain_housing_t hs, double c, lin_result_t *r)
{
    if (lin_rc(p, model, hs, c, 120.0, r))
        fail_msg("lin_operating_modes: %s", why);
}

static const lin_mode_t *first_oscillatory(const lin_result_t *r)
{
    for (int k = 0; k < r->n_modes; k++)
        if (r->modes[k].freq_hz > 0)
            return &r->modes[k];
    return NULL;
}

/* Every shaft element of p gets its G or density multiplied by g, rho. */
static void scale_shafts(plant_t *p, double g, double rho)
{
    for (int e = 0; e < p->n_elements; e++)
        if (p->elements[e].kind == PLANT_SHAFT) {
            p->elements[e].G *= g;
            p->elements[e].density *= rho;
        }
}

/* |lambda_a - lambda_b| / |lambda_b| */
static double lam_rel(const lin_mode_t *a, const lin_mode_t *b)
{
    return hypot(a->re - b->re, a->im - b->im) / hypot(b->re, b->im);
}

/* The two results list the same modes: same count, eigenvalues within tol
 * (relative), housing participation and electrical share within 10 tol. */
static void assert_same_modes(const lin_result_t *a, const lin_result_t *b, double tol)
{
    assert_int_equal(a->n_modes, b->n_modes);
    for (int k = 0; k < a->n_modes; k++) {
        const lin_mode_t *x = &a->modes[k], *y = &b->modes[k];
        if (!(lam_rel(x, y) < tol))
            fail_msg("mode %d: %.9g%+.9gi against %.9g%+.9gi", k + 1, x->re, x->im, y->re, y->im);
        assert_true(fabs(x->housing - y->housing) < 10 * tol);
        assert_true(fabs(x->electrical - y->electrical) < 10 * tol);
    }
}

/* The operating point lies on the load line: T_el = M_n w / w_n = the
 * equivalent circuit's torque at that slip. The mechanics are the hybrid
 * modes up to f_b = max(1000, 50 fmax, 10 kHz) = 10 kHz, the rigid-body angle
 * counted in the states; every reported pair is far inside the limits. */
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
    assert_true(r1.basis_fmax_hz == LIN_BASIS_MIN_HZ);
    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    modes_t m;
    assert_int_equal(hybrid_eigen(h, LIN_BASIS_MIN_HZ, &m), 0);
    assert_int_equal(r1.n_basis, m.n_modes);
    assert_int_equal(r1.n_states, 2 * m.n_modes + 4);
    modes_free(&m);
    hybrid_destroy(h);
    assert_int_equal(r1.n_modes, 7);
    for (int k = 0; k < r1.n_modes; k++) {
        assert_true(r1.modes[k].residual < 1e-10);
        assert_true(r1.modes[k].error < 1e-10);
        assert_true(r1.modes[k].truncation <= LIN_TRUNCATION_MAX && r1.modes[k].converged);
        assert_true(r1.modes[k].im >= 0 && r1.modes[k].freq_hz == r1.modes[k].im / (2 * M_PI));
        if (k > 0) /* by frequency, real ones slowest first */
            assert_true(r1.modes[k].freq_hz > r1.modes[k - 1].freq_hz ||
                        (r1.modes[k].freq_hz == 0 && r1.modes[k].re <= r1.modes[k - 1].re));
    }
    assert_true(r1.a_norm > 0);
    assert_int_equal(r1.n_unconverged, 0);
    assert_string_equal(why, "");
}

/* FEM and hybrid linearised on the same modal basis (10 kHz) give the same
 * modes. Their mechanical modes below 200 Hz agree to 3.3e-8 (docs/model.md
 * section 8) and the linearised ones were measured to 4e-8; 1e-6 leaves room
 * for the mesh error of the basis' upper modes. Both housings, and housing
 * damping from none to the actuators' limit. */
static void test_fem_matches_hybrid(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    const double cs[3] = {0.0, 1125.0, 5000.0};
    for (int i = 0; i < 3; i++) {
        lin(&p, SIM_HYBRID, CHAIN_HOUSING_ELASTIC, cs[i], &r1);
        lin(&p, SIM_FEM, CHAIN_HOUSING_ELASTIC, cs[i], &r2);
        assert_int_equal(r1.n_basis, r2.n_basis);
        assert_same_modes(&r2, &r1, 1e-6);
    }
    lin(&p, SIM_HYBRID, CHAIN_HOUSING_RIGID, 0.0, &r1);
    lin(&p, SIM_FEM, CHAIN_HOUSING_RIGID, 0.0, &r2);
    assert_same_modes(&r2, &r1, 1e-6);
}

/* Shafts of G x 1e5 (8.1e15 Pa) or density x 1e-6: the FEM's nodal state
 * matrix had ||A|| = 8e17 and 8e18, dgeev's rounding (eps ||A|| = 190 and
 * 1900 1/s) swamped every mode below 200 Hz and the table came out empty.
 * On the FEM's modes from fem_eigen both models agree: to 1e-6, the hybrid
 * root's own error on the stiff shafts being 1.8e-7 (docs/model.md section
 * 3); the first coupled mode lies below the mechanical f1 and is well
 * damped, as on the reference drive. */
static void test_stiff_and_light(void **state)
{
    (void)state;
    const double g[2] = {1e5, 1.0}, rho[2] = {1.0, 1e-6};
    const chain_housing_t hs[2] = {CHAIN_HOUSING_ELASTIC, CHAIN_HOUSING_RIGID};
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 2; j++)
            for (int c = 0; c <= 1125; c += 1125) {
                plant_t p;
                assert_int_equal(plant_reference(&p), 0);
                scale_shafts(&p, g[i], rho[i]);
                lin(&p, SIM_HYBRID, hs[j], c, &r1);
                lin(&p, SIM_FEM, hs[j], c, &r2);
                assert_true(r2.n_modes >= 6);
                assert_same_modes(&r2, &r1, 1e-6);
                const lin_mode_t *m1 = first_oscillatory(&r2);
                assert_non_null(m1);
                assert_true(m1->freq_hz > 1.0 && m1->freq_hz < 4.0);
                assert_true(m1->damping_ratio > 0.05 && m1->damping_ratio < 0.5);
                for (int k = 0; k < r2.n_modes; k++) {
                    assert_true(r2.modes[k].residual < 1e-10);
                    assert_true(r2.modes[k].re < 0);
                }
                /* the stiff or light shafts' modes lie far above the basis */
                assert_true(r2.n_basis <= 9);
            }
}

/* The basis truncation: each eigenvalue moves from the 10 kHz basis to a
 * 20 kHz one by less than the estimate (the move from 5 to 10 kHz), which is
 * within LIN_TRUNCATION_MAX. Housing damping couples the low modes to the
 * housing's local modes at 1.06 and 1.38 kHz: the simulation's 1 kHz basis
 * would miss them. */
static void test_truncation_estimate(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    sim_config_t cfg;
    sim_config_default(&cfg);
    lin(&p, SIM_HYBRID, CHAIN_HOUSING_ELASTIC, 1125.0, &r1);
    cfg.mode_fmax = 2 * LIN_BASIS_MIN_HZ;
    assert_int_equal(lin_operating_modes(&p, &cfg, 1125.0, 120.0, &r2, why, sizeof why), 0);
    assert_true(r2.basis_fmax_hz == 2 * LIN_BASIS_MIN_HZ && r2.n_basis > r1.n_basis);
    assert_int_equal(r1.n_modes, r2.n_modes);
    double worst = 0.0;
    for (int k = 0; k < r1.n_modes; k++) {
        assert_true(lam_rel(&r1.modes[k], &r2.modes[k]) <= r1.modes[k].truncation);
        worst = fmax(worst, r1.modes[k].truncation);
    }
    assert_true(worst > 1e-6 && worst <= LIN_TRUNCATION_MAX); /* the damper's coupling shows */
    /* to 1 kHz fmax the hybrid's basis (50 kHz) does not converge: refused */
    assert_int_equal(lin_rc(&p, SIM_HYBRID, CHAIN_HOUSING_ELASTIC, 500.0, 1000.0, &r1), TD_ERANGE);
    assert_non_null(strstr(why, "not converged in the modal basis"));
    assert_non_null(strstr(why, "for a resonant mode: damping ratio 0.1"));
    assert_int_equal(r1.n_modes, 0);
    assert_int_equal(r1.n_unconverged, 0);
    /* to 5 kHz it would need 518 hybrid modes (250 kHz): refused before the
     * cost; the FEM has only 220, all of them */
    assert_int_equal(lin_rc(&p, SIM_HYBRID, CHAIN_HOUSING_ELASTIC, 500.0, 5000.0, &r1), TD_ERANGE);
    assert_non_null(strstr(why,
                           "the hybrid model has 518 modes up to the basis frequency 250000 Hz, "
                           "more than 400"));
}

/* c = 625 N s/m on the reference drive: the damper's overdamped housing
 * modes (|lambda| about 1.2e4 1/s) pass critical damping, and one of them is
 * a pair at 165.6 Hz with zeta = 0.996, next to an exceptional point: the
 * 5 kHz basis gives two real roots for it, and its estimate (8.9e-2) was
 * refusing the whole result. It is kept, flagged (its move to a 20 kHz basis
 * within the estimate); the resonant modes are converged and equal what the
 * 20 kHz basis gives. The FEM gives the same. A real eigenvalue in the band
 * at c = 100 (-884.7 1/s, estimate 2.1e-4) is flagged in the same way. */
static void test_near_critical(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    sim_config_t cfg;
    sim_config_default(&cfg);
    cfg.housing = CHAIN_HOUSING_ELASTIC;
    for (int model = 0; model < 2; model++) {
        cfg.model = model ? SIM_FEM : SIM_HYBRID;
        cfg.mode_fmax = 0.0;
        if (lin_operating_modes(&p, &cfg, 625.0, 200.0, &r1, why, sizeof why))
            fail_msg("c = 625: %s", why);
        cfg.mode_fmax = 2 * LIN_BASIS_MIN_HZ;
        if (lin_operating_modes(&p, &cfg, 625.0, 200.0, &r2, why, sizeof why))
            fail_msg("c = 625, 20 kHz basis: %s", why);
        assert_true(r1.basis_fmax_hz == LIN_BASIS_MIN_HZ && r2.n_basis > r1.n_basis);
        assert_int_equal(r1.n_modes, r2.n_modes);
        assert_int_equal(r1.n_unconverged, 1);
        int resonant = 0;
        for (int k = 0; k < r1.n_modes; k++) {
            const lin_mode_t *a = &r1.modes[k], *b = &r2.modes[k];
            if (a->converged) {
                assert_true(a->truncation <= LIN_TRUNCATION_MAX);
                if (a->damping_ratio < LIN_RESONANT_ZETA) {
                    resonant++;
                    if (!(lam_rel(a, b) < 1e-6))
                        fail_msg("mode %d moves by %.2e to the 20 kHz basis", k + 1, lam_rel(a, b));
                }
                continue;
            }
            assert_true(fabs(a->freq_hz - 165.5) < 0.2 && a->damping_ratio > 0.99);
            assert_true(a->truncation > 0.05 && a->truncation < 0.1);
            assert_true(lam_rel(a, b) < a->truncation && lam_rel(a, b) > 1e-3);
            assert_true(a->residual < 1e-10);
        }
        assert_int_equal(resonant, 5); /* 2.1, 15.9, 42.1, 48.8, 51.4 Hz */
    }
    assert_int_equal(lin_rc(&p, SIM_HYBRID, CHAIN_HOUSING_ELASTIC, 100.0, 200.0, &r1), 0);
    assert_int_equal(r1.n_unconverged, 1);
    for (int k = 0; k < r1.n_modes; k++)
        if (!r1.modes[k].converged) {
            assert_true(r1.modes[k].im == 0 && fabs(r1.modes[k].re + 884.7) < 0.1);
            assert_true(r1.modes[k].truncation > LIN_TRUNCATION_MAX);
        }
}

/* Refusals, TD_ERANGE with a reason and no modes: a 1e12 kg m^2 tool on
 * G x 1e5 shafts is beyond the FEM's eigen solver; the hybrid model solves
 * its mechanics, but the drive's speed then relaxes at -6.5e-10 1/s, below
 * what eps ||A|| (1e-12 1/s) lets the pair's residual show; shafts of
 * G x 1e10 are beyond the hybrid model's root search, and the FEM solves
 * them. */
static void test_refusals(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    p.bodies[p.tool].inertia = 1e12;
    scale_shafts(&p, 1e5, 1.0);
    assert_int_equal(lin_rc(&p, SIM_FEM, CHAIN_HOUSING_ELASTIC, 0, 200, &r1), TD_ERANGE);
    assert_non_null(strstr(why, "linearisation: the FEM modes up to 10000 Hz are refused: fem: "
                                "eigenpairs inaccurate"));
    assert_int_equal(r1.n_modes, 0);
    assert_int_equal(lin_rc(&p, SIM_HYBRID, CHAIN_HOUSING_ELASTIC, 0, 200, &r1), TD_ERANGE);
    assert_non_null(strstr(why, "linearisation: real eigenvalue -6.4"));
    assert_non_null(strstr(why, "inaccurate at working precision: relative residual"));
    assert_int_equal(r1.n_modes, 0);
    /* no why buffer, or a short one: the same code, terminated */
    sim_config_t cfg;
    sim_config_default(&cfg);
    assert_int_equal(lin_operating_modes(&p, &cfg, 0, 200, &r1, NULL, 0), TD_ERANGE);
    char small[12];
    assert_int_equal(lin_operating_modes(&p, &cfg, 0, 200, &r1, small, sizeof small), TD_ERANGE);
    assert_true(strlen(small) < sizeof small);

    assert_int_equal(plant_reference(&p), 0);
    scale_shafts(&p, 1e10, 1.0);
    assert_int_equal(lin_rc(&p, SIM_HYBRID, CHAIN_HOUSING_ELASTIC, 0, 200, &r1), TD_ERANGE);
    assert_non_null(strstr(why, "the hybrid modes up to 10000 Hz are refused: hybrid: mode 1 at "));
    lin(&p, SIM_FEM, CHAIN_HOUSING_ELASTIC, 0, &r2);
    assert_true(fabs(first_oscillatory(&r2)->freq_hz - 2.136) < 1e-3);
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

static void test_bad_input(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    assert_int_equal(lin_rc(&p, SIM_HYBRID, CHAIN_HOUSING_PLANT, 0, 0.0, &r1), TD_EINVAL);
    assert_non_null(strstr(why, "fmax: must be > 0"));
    assert_int_equal(lin_rc(&p, SIM_HYBRID, CHAIN_HOUSING_PLANT, 0, NAN, &r1), TD_EINVAL);
    p.has_motor = false;
    assert_int_equal(lin_rc(&p, SIM_HYBRID, CHAIN_HOUSING_PLANT, 0, 100, &r1), TD_EINVAL);
    assert_non_null(strstr(why, "motor"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_operating_point),    cmocka_unit_test(test_fem_matches_hybrid),
        cmocka_unit_test(test_stiff_and_light),    cmocka_unit_test(test_truncation_estimate),
        cmocka_unit_test(test_near_critical),      cmocka_unit_test(test_refusals),
        cmocka_unit_test(test_rigid_and_coupling), cmocka_unit_test(test_damping_optimum),
        cmocka_unit_test(test_bad_input),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
