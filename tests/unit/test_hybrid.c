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

/* log10 |det A| and its sign by Gaussian elimination with partial pivoting
 * (independent of the LDL^T that hybrid_log_det uses). */
static double lu_log_det(const double *a, int n, int *sign)
{
    double *w = malloc((size_t)n * n * sizeof *w), ld = 0.0;
    assert_non_null(w);
    memcpy(w, a, (size_t)n * n * sizeof *w);
    int sg = 1;
    for (int k = 0; k < n; k++) {
        int p = k;
        for (int i = k + 1; i < n; i++)
            if (fabs(w[i * n + k]) > fabs(w[p * n + k]))
                p = i;
        if (p != k) {
            for (int j = 0; j < n; j++) {
                double t = w[k * n + j];
                w[k * n + j] = w[p * n + j];
                w[p * n + j] = t;
            }
            sg = -sg;
        }
        double piv = w[k * n + k];
        if (piv == 0.0) {
            ld = -INFINITY;
            break;
        }
        if (piv < 0)
            sg = -sg;
        ld += log10(fabs(piv));
        for (int i = k + 1; i < n; i++) {
            double l = w[i * n + k] / piv;
            for (int j = k; j < n; j++)
                w[i * n + j] -= l * w[k * n + j];
        }
    }
    free(w);
    *sign = sg;
    return ld;
}

static double max_abs(const double *a, int n)
{
    double m = 0.0;
    for (int i = 0; i < n; i++)
        m = fmax(m, fabs(a[i]));
    return m;
}

/* C(omega) of eq. (3) entry by entry against hand-built matrices:
 * - a shaft of 0.3 + 0.7 m with a disk I at its end: each member adds the
 *   dynamic stiffness k beta [cot(beta l), -1/sin(beta l); .., cot(beta l)]
 *   (k = G J_E, beta = omega sqrt(rho / G)) on its two junctions, the disk
 *   -omega^2 I on its diagonal, zeros elsewhere;
 * - a single 1 m member at omega = 0 (the static k/l [1 -1; -1 1], exact)
 *   and on both sides of the series branch (beta l = 1e-4);
 * - two couplings and an elastic-housing gear (test_housing_mode's
 *   Lagrangian): C = K - omega^2 M exactly.
 * Tolerances: the test forms beta from rho / G, the code from
 * rho J_E / (G J_E), a relative 1e-16 apart; the member terms amplify that by
 * beta l / sin^2(beta l) < 10 at the frequencies used (all away from the
 * members' clamped-clamped poles): 1e-12 of the matrix's largest entry. */
static void test_char_matrix(void **state)
{
    (void)state;
    const double G = 80e9, rho = 7800, je = 1e-6, k = G * je, Idisk = 0.02;
    plant_t p;
    fx_init(&p);
    fx_add(&p, fx_shaft("a", 0.3, G, rho, je));
    fx_add(&p, fx_shaft("b", 0.7, G, rho, je));
    fx_body(&p, "disk", 2, Idisk);
    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    assert_non_null(h);
    assert_int_equal(hybrid_chain(h)->n_red, 3);
    const double fs[3] = {700.0, 1900.0, 3500.0}; /* poles: 2287.6, 4575, 5338 Hz */
    for (int q = 0; q < 3; q++) {
        double w = 2 * M_PI * fs[q], b = w * sqrt(rho / G), c[9];
        double a11 = k * b / tan(b * 0.3), a12 = -k * b / sin(b * 0.3);
        double b11 = k * b / tan(b * 0.7), b12 = -k * b / sin(b * 0.7);
        double e[9] = {a11, a12, 0, a12, a11 + b11, b12, 0, b12, b11 - w * w * Idisk};
        for (int i = 0; i < 9; i++)
            c[i] = NAN;
        hybrid_char_matrix(h, w, c); /* writes every entry */
        double tol = 1e-12 * max_abs(e, 9);
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) {
                assert_true(fabs(c[3 * i + j] - e[3 * i + j]) < tol);
                assert_true(c[3 * i + j] == c[3 * j + i]);
            }
        assert_true(c[2] == 0.0 && c[6] == 0.0);
    }
    hybrid_destroy(h);

    fx_init(&p);
    fx_add(&p, fx_shaft("s", 1.0, G, rho, je));
    h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    assert_non_null(h);
    double c[4];
    hybrid_char_matrix(h, 0.0, c);
    assert_true(c[0] == k && c[3] == k && c[1] == -k && c[2] == -k);
    const double bls[2] = {0.99e-4, 1.01e-4}; /* series branch below 1e-4 */
    for (int q = 0; q < 2; q++) {
        double bl = bls[q], w = bl / sqrt(rho / G);
        hybrid_char_matrix(h, w, c);
        /* the series' truncation is bl^4 / 45 ~ 2e-18: a few ulp either side */
        assert_true(rel(c[0], k * bl * cos(bl) / sin(bl)) < 1e-14);
        assert_true(rel(c[1], -k * bl / sin(bl)) < 1e-14);
        assert_true(c[0] == c[3] && c[1] == c[2]);
    }
    hybrid_destroy(h);

    const double I1 = 0.3, IS = 0.004, IC = 0.2, IR = 0.03, I3 = 6.0;
    const double k1 = 5e4, k2 = 4e5, K0 = 7900, r = 3.25, kap = 1 + r;
    fx_init(&p);
    fx_add(&p, fx_coupling("k1", k1, I1, 0));
    fx_add(&p, fx_coupling("k2", k2, 0, I3));
    fx_gear(&p, 1, r, IS, IC, IR, K0);
    h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    assert_non_null(h);
    assert_int_equal(hybrid_chain(h)->n_red, 4); /* (theta0, phi_R, theta_c, theta2) */
    const double M[16] = {I1, 0, 0, 0,
                          0, IR + r * r * IS, -kap * r * IS, 0,
                          0, -kap * r * IS, IC + kap * kap * IS, 0,
                          0, 0, 0, I3};
    const double av[4] = {-1, -r, kap, 0}, bv[4] = {0, 0, -1, 1};
    for (int q = 0; q < 3; q++) {
        double w = 2 * M_PI * (q == 0 ? 0.0 : (q == 1 ? 37.0 : 450.0)), cg[16], e[16];
        for (int i = 0; i < 4; i++)
            for (int j = 0; j < 4; j++)
                e[4 * i + j] = k1 * av[i] * av[j] + k2 * bv[i] * bv[j] + (i == 1 && j == 1 ? K0 : 0) -
                               w * w * M[4 * i + j];
        hybrid_char_matrix(h, w, cg);
        /* sums of a few products of exact-ish data: 1e-13 of the largest */
        double tol = 1e-13 * (max_abs(e, 16) + w * w * I3);
        for (int i = 0; i < 16; i++)
            assert_true(fabs(cg[i] - e[i]) < tol);
    }
    hybrid_destroy(h);
}

/* hybrid_log_det against closed forms and an independent LU:
 * - one uniform member: det C = k^2 beta^2 (cot^2 - 1/sin^2) = -(k beta)^2
 *   for every omega > 0 off the poles: the free-free roots beta l = n pi
 *   coincide with the member's poles and cancel (test_root_on_pole), so det
 *   has no zero there; at omega = 0 it is singular (rigid-body mode);
 * - members of 0.3 and 0.7 m: det C = -(k beta)^3 sin(beta L) /
 *   (sin(beta l_a) sin(beta l_b)), zero at the free-free roots
 *   f_n = n c / (2 L) and changing sign across each;
 * - the mixed plant (couplings, shafts, an elastic gear): log10 |det| and
 *   sign equal those of an LU of hybrid_char_matrix, and the sign changes
 *   across every elastic root hybrid_eigen finds.
 * Tolerances are given at each check. */
static void test_log_det(void **state)
{
    (void)state;
    const double G = 80e9, rho = 7800, je = 1e-6, k = G * je, cw = sqrt(G / rho);
    plant_t p;
    fx_init(&p);
    fx_add(&p, fx_shaft("s", 1.0, G, rho, je));
    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    assert_non_null(h);
    const double f1[4] = {100.0, 1000.0, 2500.0, 4000.0}; /* poles at n 1601 Hz */
    for (int q = 0; q < 4; q++) {
        double w = 2 * M_PI * f1[q], b = w / cw;
        int sg = 0;
        double ld = hybrid_log_det(h, w, &sg);
        /* the subtraction cot^2 - 1/sin^2 loses 1/sin^2 (< 30 here) digits'
         * worth of ulps: 1e-12 in log10 is a relative 2.3e-12 */
        assert_true(fabs(ld - 2 * log10(k * b)) < 1e-12);
        assert_int_equal(sg, -1);
    }
    int sg0 = 0;
    /* rounding only: |det| <= a few eps (k/l)^2 */
    assert_true(hybrid_log_det(h, 0.0, &sg0) < 2 * log10(k) - 13);
    hybrid_destroy(h);

    fx_init(&p);
    fx_add(&p, fx_shaft("a", 0.3, G, rho, je));
    fx_add(&p, fx_shaft("b", 0.7, G, rho, je));
    h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    assert_non_null(h);
    const double f2[5] = {300.0, 1200.0, 2000.0, 2900.0, 4000.0};
    for (int q = 0; q < 5; q++) {
        double w = 2 * M_PI * f2[q], b = w / cw;
        double det = -pow(k * b, 3) * sin(b) / (sin(0.3 * b) * sin(0.7 * b));
        int sg = 0;
        double ld = hybrid_log_det(h, w, &sg);
        /* three pivots of a well-scaled 3 x 3, frequencies away from roots
         * and poles: 1e-11 in log10 */
        assert_true(fabs(ld - log10(fabs(det))) < 1e-11);
        assert_int_equal(sg, det < 0 ? -1 : 1);
    }
    for (int n = 1; n <= 3; n++) {
        double wn = 2 * M_PI * n * cw / 2.0; /* L = 1 m */
        int below = 0, above = 0;
        double lb = hybrid_log_det(h, wn * (1 - 1e-6), &below);
        double la = hybrid_log_det(h, wn * (1 + 1e-6), &above);
        assert_int_equal(below, -above);
        /* near a simple root |det| ~ |det'| d omega: 1e-6 relative off the
         * root, against a scale (k beta)^3 / |sin sin| well above it */
        double b = wn / cw, scale = log10(pow(k * b, 3) / fabs(sin(0.3 * b) * sin(0.7 * b)));
        assert_true(lb < scale - 4 && la < scale - 4);
        assert_true(lb > scale - 8 && la > scale - 8);
    }
    hybrid_destroy(h);

    p = mixed_plant();
    h = hybrid_create(&p, CHAIN_HOUSING_PLANT, NULL);
    assert_non_null(h);
    const int n = hybrid_chain(h)->n_red;
    double *c = malloc((size_t)n * n * sizeof *c);
    assert_non_null(c);
    modes_t m;
    assert_int_equal(hybrid_eigen(h, 3000, &m), 0);
    assert_true(m.n_modes >= 6);
    for (int q = 1; q < m.n_modes; q++) {
        /* halfway (geometric) between consecutive roots: far from both */
        double wq = 2 * M_PI * sqrt(m.freq_hz[q] * (q + 1 < m.n_modes ? m.freq_hz[q + 1] : 1.2 * m.freq_hz[q]));
        int sh = 0, sl = 0;
        double ld = hybrid_log_det(h, wq, &sh);
        hybrid_char_matrix(h, wq, c);
        double ll = lu_log_det(c, n, &sl);
        /* two backward-stable factorisations of the same matrix: the
         * determinants differ by about n cond(C) eps; 1e-8 in log10 allows
         * cond(C) up to 1e6 (measured: 1.4e-14). Between the roots at 1104
         * and 2240 Hz the sign changes once more, at a member's pole. */
        assert_true(fabs(ld - ll) < 1e-8);
        assert_int_equal(sh, sl);
        /* and across the root */
        double w = 2 * M_PI * m.freq_hz[q];
        int below = 0, above = 0;
        hybrid_log_det(h, w * (1 - 1e-7), &below);
        hybrid_log_det(h, w * (1 + 1e-7), &above);
        assert_int_equal(below, -above);
    }
    modes_free(&m);
    free(c);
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
        cmocka_unit_test(test_char_matrix),
        cmocka_unit_test(test_log_det),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
