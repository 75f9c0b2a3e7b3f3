/* Newmark integrator: exact discrete solution of the undamped oscillator,
 * energy conservation, second-order convergence, and the rank-one housing
 * damping against a full refactorisation. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "model/fem.h"
#include "model/newmark.h"

/* Average acceleration integrates u'' + w^2 u = 0 exactly as
 * u_n = cos(w_d n h) with tan(w_d h / 2) = w h / 2, conserving energy. */
static void test_oscillator_exact(void **state)
{
    (void)state;
    const double w = 2 * M_PI * 5.0, h = 1e-3, m = 2.0, k = m * w * w, c = 0;
    newmark_t *nm = newmark_create(1, &m, &c, &k, h, NULL);
    assert_non_null(nm);
    double u = 1, v = 0, a, f = 0;
    assert_int_equal(newmark_init_accel(nm, &f, 0, &u, &v, &a), 0);
    double wd = 2.0 / h * atan(w * h / 2.0), e0 = 0.5 * k;
    for (int n = 1; n <= 20000; n++) {
        assert_int_equal(newmark_step(nm, &f, 0, &u, &v, &a), 0);
        if (n % 1000 == 0) {
            assert_true(fabs(u - cos(wd * n * h)) < 1e-9);
            assert_true(fabs((0.5 * m * v * v + 0.5 * k * u * u) / e0 - 1) < 1e-11); /* round-off */
        }
    }
    assert_int_equal(newmark_stats(nm).steps, 20000);
    newmark_destroy(nm);
}

/* Damped oscillator, damping through the rank-one channel: second order. */
static void test_damped_convergence(void **state)
{
    (void)state;
    const double w = 2 * M_PI * 3.0, zeta = 0.1, m = 1.0, k = w * w, c = 0, c0 = 2 * zeta * w;
    double err[3];
    for (int r = 0; r < 3; r++) {
        double h = 4e-3 / (1 << r);
        const double one = 1.0;
        newmark_t *nm = newmark_create(1, &m, &c, &k, h, &one);
        double u = 1, v = 0, a, f = 0;
        newmark_init_accel(nm, &f, c0, &u, &v, &a);
        int steps = (int)lround(1.0 / h);
        for (int n = 0; n < steps; n++)
            newmark_step(nm, &f, c0, &u, &v, &a);
        double wd = w * sqrt(1 - zeta * zeta);
        double exact = exp(-zeta * w) * (cos(wd) + zeta * w / wd * sin(wd));
        err[r] = fabs(u - exact);
        assert_int_equal(newmark_stats(nm).factorisations, 2); /* effective + mass */
        newmark_destroy(nm);
    }
    for (int r = 1; r < 3; r++)
        assert_true(err[r - 1] / err[r] > 3.8 && err[r - 1] / err[r] < 4.2);
}

/* Reference drive (FEM, elastic housing): a time-varying C0 through the
 * rank-one update matches integrators refactorised with C0 built in. */
static void test_rank_one_matches_refactorisation(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    fem_t *f = fem_create(&p, CHAIN_HOUSING_ELASTIC, 0, NULL);
    const chain_t *ch = fem_chain(f);
    int n = fem_n_dof(f), d = ch->housing_red[0];
    const double h = 1e-4;
    double *e = calloc((size_t)n, sizeof *e);
    e[d] = 1.0;
    newmark_t *nm = newmark_create(n, fem_mass(f), fem_damping(f), fem_stiffness(f), h, e);
    assert_non_null(nm);
    double *u = calloc((size_t)n, sizeof *u), *v = calloc((size_t)n, sizeof *v);
    double *a = calloc((size_t)n, sizeof *a), *F = calloc((size_t)n, sizeof *F);
    double *u2 = calloc((size_t)n, sizeof *u2), *v2 = calloc((size_t)n, sizeof *v2);
    double *a2 = calloc((size_t)n, sizeof *a2);
    double *cfull = malloc((size_t)n * n * sizeof *cfull);
    F[0] = 143.0; /* torque at the motor end */
    newmark_init_accel(nm, F, 0, u, v, a);
    memcpy(u2, u, n * sizeof *u);
    memcpy(v2, v, n * sizeof *v);
    memcpy(a2, a, n * sizeof *a);
    /* piecewise-constant C0: 0, 300, 800 N m s/rad over 3 x 200 steps */
    const double c0s[3] = {0, 300, 800};
    for (int seg = 0; seg < 3; seg++) {
        memcpy(cfull, fem_damping(f), (size_t)n * n * sizeof *cfull);
        cfull[d * n + d] += c0s[seg];
        newmark_t *ref = newmark_create(n, fem_mass(f), cfull, fem_stiffness(f), h, NULL);
        assert_non_null(ref);
        newmark_set_displacement(ref, u2);
        for (int s = 0; s < 200; s++) {
            assert_int_equal(newmark_step(nm, F, c0s[seg], u, v, a), 0);
            assert_int_equal(newmark_step(ref, F, 0, u2, v2, a2), 0);
        }
        double scale = 0, diff = 0;
        for (int i = 0; i < n; i++) {
            scale = fmax(scale, fabs(v2[i]));
            diff = fmax(diff, fabs(v[i] - v2[i]));
        }
        assert_true(scale > 0);
        assert_true(diff < 1e-9 * scale);
        newmark_destroy(ref);
    }
    assert_int_equal(newmark_stats(nm).factorisations, 2); /* never refactorised */
    free(u), free(v), free(a), free(F), free(u2), free(v2), free(a2), free(cfull), free(e);
    newmark_destroy(nm);
    fem_destroy(f);
}

/* Undamped, unforced reference drive: energy is conserved up to round-off
 * (which the stiffest FEM modes, w h >> 1, amplify). */
static void test_energy_conservation(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    fem_t *f = fem_create(&p, CHAIN_HOUSING_ELASTIC, 0, NULL);
    int n = fem_n_dof(f);
    double *zero = calloc((size_t)n * n, sizeof *zero);
    newmark_t *nm = newmark_create(n, fem_mass(f), zero, fem_stiffness(f), 1e-4, NULL);
    double *u = calloc((size_t)n, sizeof *u), *v = calloc((size_t)n, sizeof *v);
    double *a = calloc((size_t)n, sizeof *a), *F = calloc((size_t)n, sizeof *F);
    for (int i = 0; i < n; i++)
        v[i] = sin(0.1 * i); /* a broadband initial velocity */
    newmark_init_accel(nm, F, 0, u, v, a);
    const double *M = fem_mass(f), *K = fem_stiffness(f);
    double e0 = 0;
    for (int s = 0; s <= 5000; s++) {
        if (s % 1000 == 0) {
            double e = 0;
            for (int i = 0; i < n; i++)
                for (int j = 0; j < n; j++)
                    e += 0.5 * (v[i] * M[i * n + j] * v[j] + u[i] * K[i * n + j] * u[j]);
            if (s == 0)
                e0 = e;
            assert_true(fabs(e / e0 - 1) < 1e-7); /* round-off of the stiff modes (w h ~ 1e2) */
        }
        newmark_step(nm, F, 0, u, v, a);
    }
    free(u), free(v), free(a), free(F), free(zero);
    newmark_destroy(nm);
    fem_destroy(f);
}

/* A general direction b (the modal model's housing displacements): the
 * rank-one update equals C + c0 b b^T built in. */
static void test_rank_one_general_direction(void **state)
{
    (void)state;
    enum { N = 4 };
    double m[N * N] = {0}, c[N * N] = {0}, k[N * N] = {0}, full[N * N];
    const double b[N] = {0.2, -0.7, 1.0, 0.4}, c0 = 35.0, h = 1e-3;
    for (int i = 0; i < N; i++) {
        m[i * N + i] = 1.0 + i;
        k[i * N + i] = 1e4 * (i + 1) * (i + 1);
        c[i * N + i] = 0.5;
    }
    for (int i = 0; i < N * N; i++)
        full[i] = c[i] + c0 * b[i / N] * b[i % N];
    newmark_t *r1 = newmark_create(N, m, c, k, h, b), *ref = newmark_create(N, m, full, k, h, NULL);
    double u1[N] = {0.01, 0, -0.02, 0}, v1[N] = {0}, a1[N], u2[N], v2[N] = {0}, a2[N],
           f[N] = {1, 0, 0, 0};
    memcpy(u2, u1, sizeof u1);
    newmark_init_accel(r1, f, c0, u1, v1, a1);
    newmark_init_accel(ref, f, 0, u2, v2, a2);
    for (int i = 0; i < N; i++)
        assert_true(fabs(a1[i] - a2[i]) < 1e-9 * (1 + fabs(a2[i])));
    for (int s = 0; s < 500; s++) {
        newmark_step(r1, f, c0, u1, v1, a1);
        newmark_step(ref, f, 0, u2, v2, a2);
    }
    for (int i = 0; i < N; i++)
        assert_true(fabs(u1[i] - u2[i]) < 1e-12);
    newmark_destroy(r1);
    newmark_destroy(ref);
}

/* A free mass turning at constant speed through 10^4 rad, with a small
 * oscillator beside it: the incremental form keeps the energy of both to
 * round-off (the absolute form loses digits to the growing angle). */
static void test_large_rotation(void **state)
{
    (void)state;
    double m[4] = {0.78, 0, 0, 0.24}, c[4] = {0}, k[4] = {0, 0, 0, 0.24 * 800.0};
    newmark_t *nm = newmark_create(2, m, c, k, 5e-4, NULL);
    double u[2] = {0, 0}, v[2] = {150.0, 5.0}, a[2], f[2] = {0, 0};
    newmark_init_accel(nm, f, 0, u, v, a);
    double e0 = 0.5 * 0.24 * 25.0;
    for (int s = 0; s < 80000; s++)
        newmark_step(nm, f, 0, u, v, a);
    assert_true(u[0] > 5000);
    assert_true(fabs((0.5 * 0.24 * v[1] * v[1] + 0.5 * k[3] * u[1] * u[1]) / e0 - 1) < 1e-9);
    assert_true(fabs(v[0] / 150.0 - 1) < 1e-9);
    newmark_destroy(nm);
}

static void test_bad_arguments(void **state)
{
    (void)state;
    double m = 1, c = 0, k = 1;
    assert_null(newmark_create(1, &m, &c, &k, 0.0, NULL));
    assert_null(newmark_create(0, &m, &c, &k, 1e-3, NULL));
    newmark_destroy(NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_oscillator_exact),
        cmocka_unit_test(test_damped_convergence),
        cmocka_unit_test(test_rank_one_matches_refactorisation),
        cmocka_unit_test(test_energy_conservation),
        cmocka_unit_test(test_rank_one_general_direction),
        cmocka_unit_test(test_large_rotation),
        cmocka_unit_test(test_bad_arguments),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
