/* Hybrid model against analytic solutions, the FEM model and the paper. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>
#include <lapacke.h>

#include "fixtures.h"
#include "common/err.h"
#include "model/fem.h"
#include "model/hybrid.h"

static double rel(double a, double b) { return fabs(a - b) / fabs(b); }

/* Uniform free-free shaft: f_n = n c / (2 L), c = sqrt(G / rho). Cut into
 * macro-elements of 0.3 and 0.7 m so that no natural frequency coincides with
 * a member's clamped-clamped frequency (see the next test). */
static void test_uniform_shaft(void **state)
{
    (void)state;
    plant_t p;
    fx_init(&p);
    fx_add(&p, fx_shaft("a", 0.3, 80e9, 7800, 1e-6));
    fx_add(&p, fx_shaft("b", 0.7, 80e9, 7800, 1e-6));
    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    fem_t *f = fem_create(&p, CHAIN_HOUSING_PLANT, 0.002, NULL);
    assert_non_null(h);
    assert_non_null(f);
    modes_t m, mf;
    assert_int_equal(hybrid_eigen(h, 5000, &m), 0);
    assert_int_equal(fem_eigen(f, 5000, &mf, NULL, 0), 0);
    double c = sqrt(80e9 / 7800);
    assert_int_equal(m.n_modes, 4); /* 0, 1601, 3203, 4804 Hz */
    assert_int_equal(mf.n_modes, 4);
    assert_true(m.freq_hz[0] == 0.0);
    for (int n = 1; n < 4; n++) {
        assert_true(rel(m.freq_hz[n], n * c / 2.0) < 1e-12);
        assert_true(rel(mf.freq_hz[n], n * c / 2.0) < 1e-4);
    }
    /* rigid mode is exactly uniform; mode 1 is cos(pi x / L) */
    assert_true(fabs(hybrid_value(h, &m, 0, 1, 0.37) - 1.0) < 1e-15);
    assert_true(fabs(hybrid_value(h, &m, 1, 1, 0.25) - cos(M_PI * 0.55)) < 1e-12);
    assert_true(fabs(hybrid_slope(h, &m, 1, 0, 0.2) + M_PI * sin(M_PI * 0.2)) < 1e-11);
    modes_free(&m);
    modes_free(&mf);
    fem_destroy(f);
    hybrid_destroy(h);
}

/* A single uniform element: every free-free frequency is also a pole of
 * C(omega) (clamped-clamped frequency of the member). The count still finds
 * each root, but the nodal form loses half the digits there (docs/model.md). */
static void test_root_on_pole(void **state)
{
    (void)state;
    plant_t p;
    fx_init(&p);
    fx_add(&p, fx_shaft("s", 1.0, 80e9, 7800, 1e-6));
    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    modes_t m;
    assert_int_equal(hybrid_eigen(h, 5000, &m), 0);
    double c = sqrt(80e9 / 7800);
    assert_int_equal(m.n_modes, 4);
    for (int n = 1; n < 4; n++)
        assert_true(rel(m.freq_hz[n], n * c / 2.0) < 1e-7);
    modes_free(&m);
    hybrid_destroy(h);
}

/* Two disks on a massless spring: w^2 = k (I1 + I2) / (I1 I2). */
static void test_two_disks(void **state)
{
    (void)state;
    plant_t p;
    fx_init(&p);
    fx_add(&p, fx_coupling("k", 2.0e4, 0.3, 0.7));
    double w = sqrt(2.0e4 * (0.3 + 0.7) / (0.3 * 0.7));
    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    modes_t m;
    assert_int_equal(hybrid_eigen(h, 100, &m), 0);
    assert_int_equal(m.n_modes, 2);
    assert_true(rel(m.freq_hz[1], w / (2 * M_PI)) < 1e-12);
    /* disks move in opposite senses, amplitude ratio -I1/I2 */
    const double *u = m.u_full + m.n_full;
    assert_true(rel(u[1] / u[0], -0.3 / 0.7) < 1e-10);
    fem_t *f = fem_create(&p, CHAIN_HOUSING_PLANT, 0, NULL);
    modes_t mf;
    assert_int_equal(fem_eigen(f, 100, &mf, NULL, 0), 0);
    assert_int_equal(mf.n_modes, 2);
    assert_true(rel(mf.freq_hz[1], w / (2 * M_PI)) < 1e-12);
    modes_free(&mf);
    fem_destroy(f);
    modes_free(&m);
    hybrid_destroy(h);
}

/* A disk behind a rigid-housing gear is seen as I / kappa^2: with the output
 * stiffly coupled, w^2 = k1 (I1 + Ie) / (I1 Ie), Ie = I_S + (I_C + I3) / kappa^2. */
static void test_reflected_inertia(void **state)
{
    (void)state;
    const double I1 = 0.2, IS = 0.01, IC = 0.5, I3 = 4.0, k1 = 3e4, r = 3.25, kap = 1 + r;
    plant_t p;
    fx_init(&p);
    fx_add(&p, fx_coupling("k1", k1, I1, 0));
    fx_add(&p, fx_coupling("k2", 1e13, 0, I3));
    fx_gear(&p, 1, r, IS, IC, 0.1, 0);
    double ie = IS + (IC + I3) / (kap * kap);
    double f = sqrt(k1 * (I1 + ie) / (I1 * ie)) / (2 * M_PI);
    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_RIGID, NULL);
    modes_t m;
    assert_int_equal(hybrid_eigen(h, 1000, &m), 0);
    assert_int_equal(m.n_modes, 2);
    assert_true(rel(m.freq_hz[1], f) < 1e-6); /* k2 finite: O(k1 kappa^2 / k2) */
    /* rigid-body mode: output turns 1/kappa of the input, housing still */
    const double *u0 = m.u_full;
    const chain_t *ch = hybrid_chain(h);
    assert_true(rel(u0[ch->carrier_full[0]] / u0[0], 1 / kap) < 1e-14);
    assert_true(m.housing[0] == 0.0);
    fem_t *fe = fem_create(&p, CHAIN_HOUSING_RIGID, 0, NULL);
    modes_t mf;
    assert_int_equal(fem_eigen(fe, 1000, &mf, NULL, 0), 0);
    assert_int_equal(mf.n_modes, 2);
    assert_true(rel(mf.freq_hz[1], f) < 1e-6);
    modes_free(&mf);
    fem_destroy(fe);
    modes_free(&m);
    hybrid_destroy(h);
}

/* Elastic housing of a simple gear system against the hand-derived
 * Lagrangian (eqs. 2a-2c): q = (theta0, phi_R, theta_c, theta2),
 * T = I1 t0'^2 + IS (kap tc' - r phi')^2 + IR phi'^2 + IC tc'^2 + I3 t2'^2,
 * V = k1 (kap tc - r phi - t0)^2 + K0 phi^2 + k2 (t2 - tc)^2  (all halved). */
static void test_housing_mode(void **state)
{
    (void)state;
    const double I1 = 0.3, IS = 0.004, IC = 0.2, IR = 0.03, I3 = 6.0;
    const double k1 = 5e4, k2 = 4e5, K0 = 7900, r = 3.25, kap = 1 + r;
    plant_t p;
    fx_init(&p);
    fx_add(&p, fx_coupling("k1", k1, I1, 0));
    fx_add(&p, fx_coupling("k2", k2, 0, I3));
    fx_gear(&p, 1, r, IS, IC, IR, K0);
    double M[16] = {I1, 0, 0, 0,
                    0, IR + r * r * IS, -kap * r * IS, 0,
                    0, -kap * r * IS, IC + kap * kap * IS, 0,
                    0, 0, 0, I3};
    /* V = 1/2 q^T K q with the strain vectors a = (-1, -r, kap, 0), b = (0, 0, -1, 1) */
    double a[4] = {-1, -r, kap, 0}, b[4] = {0, 0, -1, 1}, K[16];
    for (int i = 0; i < 4; i++)
        for (int j = 0; j < 4; j++)
            K[4 * i + j] = k1 * a[i] * a[j] + k2 * b[i] * b[j] + (i == 1 && j == 1 ? K0 : 0);
    double w[4];
    assert_int_equal(LAPACKE_dsygv(LAPACK_ROW_MAJOR, 1, 'N', 'U', 4, K, 4, M, 4, w), 0);

    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    fem_t *f = fem_create(&p, CHAIN_HOUSING_PLANT, 0, NULL);
    assert_non_null(h);
    assert_non_null(f);
    modes_t mh, mf;
    assert_int_equal(hybrid_eigen(h, 1e4, &mh), 0);
    assert_int_equal(fem_eigen(f, 1e4, &mf, NULL, 0), 0);
    assert_int_equal(mh.n_modes, 4);
    assert_int_equal(mf.n_modes, 4);
    for (int k = 1; k < 4; k++) {
        double fk = sqrt(w[k]) / (2 * M_PI);
        assert_true(rel(mh.freq_hz[k], fk) < 1e-10);
        assert_true(rel(mf.freq_hz[k], fk) < 1e-10);
        assert_true(fabs(mh.housing[k * PLANT_MAX_GEARS] - mf.housing[k * PLANT_MAX_GEARS]) < 1e-8);
    }
    modes_free(&mh);
    modes_free(&mf);
    fem_destroy(f);
    hybrid_destroy(h);
}

/* Wittrick-Williams count agrees with a brute-force sign scan of the FEM
 * eigenvalues on a plant with shafts, couplings and an elastic gear. */
static plant_t mixed_plant(void)
{
    plant_t p;
    fx_init(&p);
    plant_element_t rotor = fx_shaft("rotor", 0.3, 80e9, 7850, 3e-6);
    rotor.J_I = 5e-5;
    rotor.motor = true;
    fx_add(&p, rotor);
    fx_add(&p, fx_coupling("c1", 3e4, 0.02, 0.02));
    fx_add(&p, fx_shaft("s1", 0.4, 80e9, 7850, 6e-7));
    fx_add(&p, fx_shaft("s2", 0.3, 80e9, 7850, 4e-6));
    fx_add(&p, fx_coupling("c2", 2e5, 0.1, 0.1));
    fx_add(&p, fx_shaft("s3", 0.5, 80e9, 7850, 8e-6));
    fx_body(&p, "tool", 6, 9.0);
    fx_gear(&p, 3, 3.25, 0.003, 0.2, 0.025, 7900);
    p.tm_input = 2;
    p.tm_output = 3;
    p.tool = 0;
    return p;
}

static void test_count_and_fem_agreement(void **state)
{
    (void)state;
    plant_t p = mixed_plant();
    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    fem_t *f = fem_create(&p, CHAIN_HOUSING_PLANT, 0.005, NULL);
    modes_t mh, mf;
    assert_int_equal(hybrid_eigen(h, 3000, &mh), 0);
    assert_int_equal(fem_eigen(f, 3000, &mf, NULL, 0), 0);
    assert_int_equal(mh.n_modes, mf.n_modes);
    assert_true(mh.n_modes >= 6);
    for (int k = 1; k < mh.n_modes; k++)
        assert_true(rel(mf.freq_hz[k], mh.freq_hz[k]) < 1e-3);
    /* the count steps by one across each root */
    for (int k = 1; k < mh.n_modes; k++) {
        double w = 2 * M_PI * mh.freq_hz[k];
        assert_int_equal(hybrid_count_below(h, w * (1 - 1e-9)), k);
        assert_int_equal(hybrid_count_below(h, w * (1 + 1e-9)), k + 1);
    }
    modes_free(&mh);
    modes_free(&mf);
    fem_destroy(f);
    hybrid_destroy(h);
}

/* Two gear stages in series, both housings elastic: the models agree and
 * the rigid-body mode turns the last section at 1 / (kappa1 kappa2). */
static void test_two_stages(void **state)
{
    (void)state;
    plant_t p = mixed_plant();
    fx_gear(&p, 5, 2.0, 0.01, 0.3, 0.05, 2e4);
    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    fem_t *f = fem_create(&p, CHAIN_HOUSING_PLANT, 0.005, NULL);
    modes_t mh, mf;
    assert_int_equal(hybrid_eigen(h, 1500, &mh), 0);
    assert_int_equal(fem_eigen(f, 1500, &mf, NULL, 0), 0);
    assert_int_equal(mh.n_modes, mf.n_modes);
    for (int k = 1; k < mh.n_modes; k++) {
        assert_true(rel(mf.freq_hz[k], mh.freq_hz[k]) < 1e-3);
        for (int i = 0; i < k; i++)
            assert_true(fabs(hybrid_inner_mass(h, &mh, i, k)) <
                        1e-9 * sqrt(mh.modal_mass[i] * mh.modal_mass[k]));
    }
    const chain_t *ch = hybrid_chain(h);
    const double *u0 = mh.u_full;
    assert_true(rel(u0[ch->n_full - 1] / u0[0], 1.0 / (4.25 * 3.0)) < 1e-14);
    assert_true(mh.housing[1] == 0.0);
    modes_free(&mh);
    modes_free(&mf);
    fem_destroy(f);
    hybrid_destroy(h);
}

/* Modes are mass-orthogonal and satisfy the Rayleigh quotient exactly. */
static void test_orthogonality(void **state)
{
    (void)state;
    plant_t p = mixed_plant();
    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    modes_t m;
    assert_int_equal(hybrid_eigen(h, 3000, &m), 0);
    for (int i = 0; i < m.n_modes; i++) {
        double mii = hybrid_inner_mass(h, &m, i, i);
        assert_true(rel(m.modal_mass[i], mii) < 1e-12);
        double kii = hybrid_inner_stiffness(h, &m, i, i), w = 2 * M_PI * m.freq_hz[i];
        if (i == 0)
            assert_true(kii < 1e-9 * hybrid_inner_stiffness(h, &m, 1, 1));
        else
            assert_true(rel(kii / mii, w * w) < 1e-9);
        /* uniform tau on every member: Voigt damping is tau times the elastic
         * stiffness without the housing support */
        plant_t q = p;
        for (int e = 0; e < q.n_elements; e++)
            q.elements[e].tau = 2e-4;
        hybrid_t *hq = hybrid_create(&q, CHAIN_HOUSING_PLANT, NULL);
        double kel = kii - 7900 * m.housing[i * PLANT_MAX_GEARS] * m.housing[i * PLANT_MAX_GEARS];
        assert_true(fabs(hybrid_inner_voigt(hq, &m, i, i) - 2e-4 * kel) <= 1e-9 * 2e-4 * kii);
        hybrid_destroy(hq);
        for (int j = 0; j < i; j++) {
            double mjj = hybrid_inner_mass(h, &m, j, j);
            assert_true(fabs(hybrid_inner_mass(h, &m, i, j)) < 1e-9 * sqrt(mii * mjj));
        }
    }
    modes_free(&m);
    hybrid_destroy(h);
}

/* FEM converges to the hybrid model with second order in the mesh size. */
static void test_fem_convergence(void **state)
{
    (void)state;
    plant_t p = mixed_plant();
    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    modes_t mh;
    assert_int_equal(hybrid_eigen(h, 3000, &mh), 0);
    int k = mh.n_modes - 1; /* the highest mode is the most mesh-sensitive */
    double err[3];
    for (int r = 0; r < 3; r++) {
        fem_t *f = fem_create(&p, CHAIN_HOUSING_PLANT, 0.02 / (1 << r), NULL);
        modes_t mf;
        assert_int_equal(fem_eigen(f, 3100, &mf, NULL, 0), 0);
        assert_true(mf.n_modes > k);
        err[r] = (mf.freq_hz[k] - mh.freq_hz[k]) / mh.freq_hz[k];
        assert_true(err[r] > 0); /* consistent mass: from above */
        modes_free(&mf);
        fem_destroy(f);
    }
    for (int r = 1; r < 3; r++)
        assert_true(err[r - 1] / err[r] > 3.5 && err[r - 1] / err[r] < 4.5);
    modes_free(&mh);
    hybrid_destroy(h);
}

/* Rounding of C(omega) on very stiff shafts (and for modes very close to
 * 0 Hz): hybrid_eigen refuses instead of returning rounding. Before the
 * check, shafts of G x 1e10 gave f1 = 4.508 Hz for 4.520, G x 1e12 6.366 Hz,
 * G x 1e15 "did not converge", G x 1e30 the rigid-body mode alone, and a
 * housing support of 1e-9 N m/rad 7.25e-6 Hz for 4.117e-6. Where the check
 * accepts (G x 1e5, 1e6, and 1e7 with a rigid housing), the modes agree with
 * the FEM's (strain coordinates, reliable there) to 2e-5; the largest
 * difference measured is 7.1e-6. */
static void test_rounding_refusals(void **state)
{
    (void)state;
    int refused = 0, accepted = 0;
    for (double g = 1e5; g <= 1.01e9; g *= 10)
        for (int hs = 0; hs < 2; hs++) {
            plant_t p;
            assert_int_equal(plant_reference(&p), 0);
            for (int e = 0; e < p.n_elements; e++)
                if (p.elements[e].kind == PLANT_SHAFT)
                    p.elements[e].G *= g;
            hybrid_t *h = hybrid_create(&p, (chain_housing_t)hs, NULL);
            fem_t *f = fem_create(&p, (chain_housing_t)hs, 0, NULL);
            modes_t mh, mf;
            char why[320] = "";
            int rc = hybrid_eigen_why(h, 200, &mh, why, sizeof why);
            assert_int_equal(hybrid_eigen(h, 200, &mf), rc);
            if (rc == 0)
                modes_free(&mf);
            assert_int_equal(fem_eigen(f, 200, &mf, NULL, 0), 0);
            if (rc == 0) {
                accepted++;
                assert_int_equal(mh.n_modes, mf.n_modes);
                for (int k = 1; k < mh.n_modes; k++)
                    assert_true(rel(mh.freq_hz[k], mf.freq_hz[k]) < 2e-5);
                modes_free(&mh);
            } else {
                refused++;
                assert_int_equal(rc, TD_ERANGE);
                assert_non_null(strstr(why, "hybrid: mode 1 at "));
                assert_non_null(strstr(why, "not resolved at working precision"));
                assert_int_equal(mh.n_modes, 0);
                assert_null(mh.freq_hz);
            }
            modes_free(&mf);
            fem_destroy(f);
            hybrid_destroy(h);
        }
    assert_int_equal(accepted, 5);
    assert_int_equal(refused, 5);

    /* the count itself is rounding: refused before the root search */
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    for (int e = 0; e < p.n_elements; e++)
        if (p.elements[e].kind == PLANT_SHAFT)
            p.elements[e].G *= 1e30;
    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_ELASTIC, NULL);
    modes_t m;
    char why[320] = "";
    assert_int_equal(hybrid_eigen_why(h, 200, &m, why, sizeof why), TD_ERANGE);
    assert_non_null(strstr(why, "hybrid: modes below 200 Hz not resolved at working precision"));
    char small[10];
    assert_int_equal(hybrid_eigen_why(h, 200, &m, small, sizeof small), TD_ERANGE);
    assert_true(strlen(small) < sizeof small);
    hybrid_destroy(h);

    /* a near-rigid mode at 4.1e-6 Hz beside the rigid-body one */
    assert_int_equal(plant_reference(&p), 0);
    p.gears[0].K0 = 1e-9;
    h = hybrid_create(&p, CHAIN_HOUSING_ELASTIC, NULL);
    assert_int_equal(hybrid_eigen_why(h, 200, &m, why, sizeof why), TD_ERANGE);
    assert_non_null(strstr(why, "mode 1 at "));
    assert_non_null(strstr(why, "too close to 0 Hz"));
    hybrid_destroy(h);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_uniform_shaft),
        cmocka_unit_test(test_root_on_pole),
        cmocka_unit_test(test_two_disks),
        cmocka_unit_test(test_reflected_inertia),
        cmocka_unit_test(test_housing_mode),
        cmocka_unit_test(test_count_and_fem_agreement),
        cmocka_unit_test(test_two_stages),
        cmocka_unit_test(test_orthogonality),
        cmocka_unit_test(test_fem_convergence),
        cmocka_unit_test(test_rounding_refusals),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
