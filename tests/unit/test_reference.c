/* The reference drive (plants/pulverizer.json) against the paper's published
 * figures (DESIGN.md table), FEM against hybrid, and the calibration. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "model/calibrate.h"
#include "common/err.h"
#include "model/fem.h"
#include "model/hybrid.h"

static double rel(double a, double b) { return fabs(a - b) / fabs(b); }

static plant_t ref(void)
{
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    return p;
}

static void eigen_hybrid(const plant_t *p, chain_housing_t hs, double fmax, modes_t *m)
{
    hybrid_t *h = hybrid_create(p, hs, NULL);
    assert_non_null(h);
    assert_int_equal(hybrid_eigen(h, fmax, m), 0);
    hybrid_destroy(h);
}

static void test_rigid_housing_frequencies(void **state)
{
    (void)state;
    plant_t p = ref();
    modes_t m;
    eigen_hybrid(&p, CHAIN_HOUSING_RIGID, 200, &m);
    assert_int_equal(m.n_modes, 4); /* 0, f1, f2, f3 below 200 Hz */
    assert_true(m.freq_hz[0] == 0.0);
    assert_true(rel(m.freq_hz[1], 4.883) < 1e-3);
    assert_true(rel(m.freq_hz[3], 51.42) < 1e-3);
    for (int k = 0; k < m.n_modes; k++)
        assert_true(m.housing[k * PLANT_MAX_GEARS] == 0.0);
    modes_free(&m);
    eigen_hybrid(&p, CHAIN_HOUSING_RIGID, 760, &m);
    assert_int_equal(m.n_modes, 4); /* nothing else up to 760 Hz */
    modes_free(&m);
}

static void test_elastic_housing_frequencies(void **state)
{
    (void)state;
    plant_t p = ref();
    modes_t r, m;
    eigen_hybrid(&p, CHAIN_HOUSING_RIGID, 200, &r);
    eigen_hybrid(&p, CHAIN_HOUSING_ELASTIC, 200, &m);
    assert_int_equal(m.n_modes, 5);
    assert_true(rel(m.freq_hz[4], 92.248) < 1e-3);
    /* the first three drop, f1 by about 9 % (DESIGN.md), f2 and f3 slightly */
    for (int k = 1; k <= 3; k++)
        assert_true(m.freq_hz[k] < r.freq_hz[k]);
    assert_true(m.freq_hz[1] / r.freq_hz[1] > 0.88 && m.freq_hz[1] / r.freq_hz[1] < 0.95);
    assert_true(m.freq_hz[2] / r.freq_hz[2] > 0.97);
    assert_true(m.freq_hz[3] / r.freq_hz[3] > 0.97);
    /* the new mode is the housing's: its largest displacement, and every
     * elastic mode moves the housing */
    assert_true(fabs(m.housing[4 * PLANT_MAX_GEARS]) == 1.0);
    for (int k = 1; k < 5; k++)
        assert_true(fabs(m.housing[k * PLANT_MAX_GEARS]) > 0.01);
    modes_free(&r);
    modes_free(&m);
}

static void test_reduced_inertia(void **state)
{
    (void)state;
    plant_t p = ref();
    assert_true(rel(plant_reduced_inertia(&p), 0.78) < 1e-2);
    /* the rigid-body mode's modal mass is that inertia (unit motor speed) */
    modes_t m;
    eigen_hybrid(&p, CHAIN_HOUSING_ELASTIC, 10, &m);
    assert_true(rel(m.modal_mass[0], plant_reduced_inertia(&p)) < 1e-12);
    modes_free(&m);
}

static void test_gear_abscissa(void **state)
{
    (void)state;
    plant_t p = ref();
    assert_int_equal(p.n_gears, 1);
    assert_true(fabs(plant_junction_x(&p, p.gears[0].at) - 1.25) < 0.05);
    assert_true(rel(1.0 + p.gears[0].r_rs, 4.25) < 1e-12);
    int couplings = 0;
    for (int i = 0; i < p.n_elements; i++)
        couplings += p.elements[i].kind == PLANT_COUPLING;
    assert_int_equal(couplings, 3);
}

/* FEM at the default mesh (about 215 rods, as in the paper) agrees with the
 * hybrid model within 0.1 % for every mode below 200 Hz, both housings. */
static void test_fem_matches_hybrid(void **state)
{
    (void)state;
    plant_t p = ref();
    const chain_housing_t hs[2] = {CHAIN_HOUSING_RIGID, CHAIN_HOUSING_ELASTIC};
    for (int i = 0; i < 2; i++) {
        modes_t mh, mf;
        eigen_hybrid(&p, hs[i], 200, &mh);
        fem_t *f = fem_create(&p, hs[i], 0, NULL);
        assert_non_null(f);
        assert_true(abs(fem_n_rod_elements(f) - 215) <= 5);
        assert_int_equal(fem_eigen(f, 200, &mf, NULL, 0), 0);
        assert_int_equal(mf.n_modes, mh.n_modes);
        for (int k = 1; k < mh.n_modes; k++) {
            assert_true(rel(mf.freq_hz[k], mh.freq_hz[k]) < 1e-3);
            assert_true(fabs(mf.housing[k * PLANT_MAX_GEARS] - mh.housing[k * PLANT_MAX_GEARS]) <
                        2e-2);
        }
        modes_free(&mh);
        modes_free(&mf);
        fem_destroy(f);
    }
}

/* Hybrid modes of the reference drive are mass-orthogonal to 1e-9; FEM
 * modes are M-orthogonal in the reduced coordinates. */
static void test_orthogonality(void **state)
{
    (void)state;
    plant_t p = ref();
    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_ELASTIC, NULL);
    modes_t m;
    assert_int_equal(hybrid_eigen(h, 1000, &m), 0);
    for (int i = 0; i < m.n_modes; i++)
        for (int j = 0; j < i; j++)
            assert_true(fabs(hybrid_inner_mass(h, &m, i, j)) <
                        1e-9 * sqrt(m.modal_mass[i] * m.modal_mass[j]));
    modes_free(&m);
    hybrid_destroy(h);

    fem_t *f = fem_create(&p, CHAIN_HOUSING_ELASTIC, 0, NULL);
    const chain_t *ch = fem_chain(f);
    assert_int_equal(fem_eigen(f, 200, &m, NULL, 0), 0);
    int n = fem_n_dof(f);
    double *u = calloc((size_t)n * m.n_modes, sizeof *u);
    for (int k = 0; k < m.n_modes; k++)
        for (int i = 0; i < ch->n_full; i++)
            if (ch->nodes[i].red[0] >= 0 && ch->nodes[i].red[1] < 0 && ch->nodes[i].coef[0] == 1.0)
                u[k * n + ch->nodes[i].red[0]] = m.u_full[(size_t)k * m.n_full + i];
    const double *M = fem_mass(f);
    for (int a = 0; a < m.n_modes; a++)
        for (int b = 0; b <= a; b++) {
            double s = 0;
            for (int i = 0; i < n; i++)
                for (int j = 0; j < n; j++)
                    s += u[a * n + i] * M[i * n + j] * u[b * n + j];
            if (a == b)
                assert_true(rel(s, m.modal_mass[a]) < 1e-9);
            else
                assert_true(fabs(s) < 1e-9 * sqrt(m.modal_mass[a] * m.modal_mass[b]));
        }
    free(u);
    modes_free(&m);
    fem_destroy(f);
}

/* The shipped plant sits at the calibrated point, and the calibration finds
 * it again from a perturbed start. (The coupling problem has a second root,
 * reached from starts that change the stiffness ratios a lot; docs/model.md.) */
static void test_calibration_reproducible(void **state)
{
    (void)state;
    plant_t p = ref(), q = ref();
    calib_target_t t = {.reduced_inertia = 0.78,
                        .f_rigid = {4.883, 42.0, 51.42},
                        .n_rigid = 3,
                        .f_housing = 92.248,
                        .housing_mode = 4};
    for (int i = 0; i < q.n_elements; i++)
        if (q.elements[i].kind == PLANT_COUPLING)
            q.elements[i].stiffness *= 1.3;
    q.gears[0].housing_inertia *= 0.7;
    q.bodies[q.tool].inertia *= 1.5;
    calib_report_t rep;
    assert_int_equal(calib_solve(&q, &t, &rep), 0);
    assert_true(rep.max_rel_error < 1e-9);
    assert_true(rep.iterations > 2);
    for (int i = 0; i < p.n_elements; i++)
        if (p.elements[i].kind == PLANT_COUPLING)
            assert_true(rel(q.elements[i].stiffness, p.elements[i].stiffness) < 1e-8);
    assert_true(rel(q.gears[0].housing_inertia, p.gears[0].housing_inertia) < 1e-8);
    assert_true(rel(q.bodies[q.tool].inertia, p.bodies[p.tool].inertia) < 1e-8);
    assert_string_equal(rep.why, "");
    /* targets that do not fit: more frequencies than couplings */
    t.n_rigid = 2;
    assert_int_equal(calib_solve(&q, &t, &rep), TD_EINVAL);
    assert_string_equal(rep.why, "2 rigid-housing frequencies for the plant's 3 couplings (one each)");
    /* a tool inertia that would have to be negative */
    t.n_rigid = 3;
    t.reduced_inertia = 0.01;
    assert_int_equal(calib_solve(&q, &t, &rep), TD_EINVAL);
    assert_non_null(strstr(rep.why, "inertia: 0.01 kg m^2 is less than the plant's without its tool"));
    /* shafts too stiff for the hybrid model: its reason */
    q = ref();
    for (int e = 0; e < q.n_elements; e++)
        if (q.elements[e].kind == PLANT_SHAFT)
            q.elements[e].G *= 1e10;
    t.reduced_inertia = 0.78;
    assert_int_equal(calib_solve(&q, &t, &rep), TD_ERANGE);
    assert_non_null(strstr(rep.why, "hybrid: mode 1 at "));
    assert_non_null(strstr(rep.why, "not resolved at working precision"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_rigid_housing_frequencies),
        cmocka_unit_test(test_elastic_housing_frequencies),
        cmocka_unit_test(test_reduced_inertia),
        cmocka_unit_test(test_gear_abscissa),
        cmocka_unit_test(test_fem_matches_hybrid),
        cmocka_unit_test(test_orthogonality),
        cmocka_unit_test(test_calibration_reproducible),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
