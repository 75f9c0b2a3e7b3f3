/* FEM model: assembly, and the eigen analysis against exact answers (the
 * discrete and continuous free-free shaft, two inertias on a spring, a
 * near-rigid housing mode), on badly conditioned plants (stiff or light
 * shafts, a heavy body, a wide frequency range) and where it must refuse. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "fixtures.h"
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

static void eigen_fem(const plant_t *p, chain_housing_t hs, double fmax, modes_t *m)
{
    char why[320] = "";
    fem_t *f = fem_create(p, hs, 0, NULL);
    assert_non_null(f);
    int rc = fem_eigen(f, fmax, m, why, sizeof why);
    if (rc)
        print_error("fem_eigen: %s\n", why);
    assert_int_equal(rc, 0);
    fem_destroy(f);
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

/* One uniform shaft of n rods: n + 1 coordinates, stiffness rows summing to
 * 0 (free ends), total inertia rho J L, Voigt damping tau K. */
static void test_assembly(void **state)
{
    (void)state;
    plant_t p;
    fx_init(&p);
    fx_add(&p, fx_shaft("s", 1.2, 80e9, 7800, 2e-6));
    p.elements[0].fem_elements = 30;
    p.elements[0].tau = 3e-4;
    fem_t *f = fem_create(&p, CHAIN_HOUSING_PLANT, 0, NULL);
    assert_non_null(f);
    const int n = fem_n_dof(f);
    assert_int_equal(n, 31);
    assert_int_equal(fem_n_rod_elements(f), 30);
    assert_int_equal(fem_chain(f)->n_red, n);
    const double *k = fem_stiffness(f), *m = fem_mass(f), *c = fem_damping(f);
    double total = 0.0, kel = 80e9 * 2e-6 / (1.2 / 30);
    for (int i = 0; i < n; i++) {
        double row = 0.0;
        for (int j = 0; j < n; j++) {
            row += k[i * n + j];
            total += m[i * n + j];
            assert_true(fabs(c[i * n + j] - 3e-4 * k[i * n + j]) <= 1e-15 * kel);
            assert_true(k[i * n + j] == k[j * n + i] && m[i * n + j] == m[j * n + i]);
        }
        assert_true(fabs(row) <= 1e-12 * kel);
    }
    assert_true(rel(total, 7800 * 2e-6 * 1.2) < 1e-12);
    assert_true(rel(k[n + 1], 2 * kel) < 1e-12); /* interior node: two rods */
    fem_destroy(f);
    fem_destroy(NULL);

    /* a mesh size instead of fem_elements: round(l / h) rods */
    p.elements[0].fem_elements = 0;
    f = fem_create(&p, CHAIN_HOUSING_PLANT, 0.05, NULL);
    assert_non_null(f);
    assert_int_equal(fem_n_rod_elements(f), 24);
    fem_destroy(f);

    /* elastic housing asked for a gear without K0 */
    plant_t q;
    fx_init(&q);
    fx_add(&q, fx_shaft("a", 0.3, 80e9, 7800, 1e-6));
    fx_add(&q, fx_shaft("b", 0.3, 80e9, 7800, 1e-6));
    fx_gear(&q, 1, 3.0, 0.01, 0.1, 0.05, 0);
    const char *why = NULL;
    assert_null(fem_create(&q, CHAIN_HOUSING_ELASTIC, 0, &why));
    assert_non_null(why);
    assert_non_null(strstr(why, "K0"));
}

/* A uniform free-free shaft of N equal rods with consistent mass has the
 * discrete modes u_j = cos(k x_j), k = n pi / L, exactly (the free-end row
 * holds as the interior ones do), with
 *   w_h^2 = (6 c^2 / h^2) (1 - cos k h) / (2 + cos k h),
 * which tends to (n pi c / L)^2 from above as h -> 0. */
static void test_uniform_shaft(void **state)
{
    (void)state;
    const double L = 1.0, G = 80e9, rho = 7800, c = sqrt(G / rho);
    const int N[2] = {40, 80};
    double err[2][6];
    for (int r = 0; r < 2; r++) {
        plant_t p;
        fx_init(&p);
        fx_add(&p, fx_shaft("s", L, G, rho, 1e-6));
        p.elements[0].fem_elements = N[r];
        fem_t *f = fem_create(&p, CHAIN_HOUSING_PLANT, 0, NULL);
        assert_non_null(f);
        modes_t m;
        assert_int_equal(fem_eigen(f, 5.5 * c / (2 * L), &m, NULL, 0), 0);
        assert_int_equal(m.n_modes, 6); /* rigid body and n = 1..5 */
        assert_true(m.freq_hz[0] == 0.0 && m.residual[0] == 0.0);
        for (int i = 0; i <= N[r]; i++)
            assert_true(fabs(m.u_full[i] - 1.0) < 1e-15);
        assert_true(rel(m.modal_mass[0], rho * 1e-6 * L) < 1e-12);
        const double h = L / N[r];
        for (int n = 1; n < 6; n++) {
            double k = n * M_PI / L, fe = n * c / (2 * L);
            double wh = sqrt(6 * c * c / (h * h) * (1 - cos(k * h)) / (2 + cos(k * h)));
            assert_true(rel(m.freq_hz[n], wh / (2 * M_PI)) < 1e-10);
            assert_true(m.residual[n] > 0.0 && m.residual[n] < FEM_RESIDUAL_MAX);
            /* mode n is cos(n pi x / L): max 1, motor end positive */
            const double *u = m.u_full + (size_t)n * m.n_full;
            for (int i = 0; i <= N[r]; i++)
                assert_true(fabs(u[i] - cos(k * i * h)) < 1e-8);
            err[r][n] = m.freq_hz[n] / fe - 1.0;
            assert_true(err[r][n] > 0); /* consistent mass: from above */
            assert_true(fabs(err[r][n] - (k * h) * (k * h) / 24) < (k * h) * (k * h) * (k * h) *
                                                                       (k * h) / 100);
        }
        modes_free(&m);
        fem_destroy(f);
    }
    for (int n = 1; n < 6; n++) /* second order in h */
        assert_true(err[0][n] / err[1][n] > 3.9 && err[0][n] / err[1][n] < 4.1);
}

/* Two inertias on a soft coupling between very stiff, very light shafts:
 * w^2 = k_s (I1 + I2) / (I1 I2) with k_s the series stiffness of the coupling
 * and both shafts. The mesh modes are some 1e20 times the wanted one: the
 * pencil that once returned bisection midpoints. */
static void test_two_inertias_stiff_light(void **state)
{
    (void)state;
    const double I1 = 0.3, I2 = 0.7, k = 1000, G = 8.1e15, rho = 1e-3, J = 3e-6, l = 0.4;
    plant_t p;
    fx_init(&p);
    fx_add(&p, fx_shaft("a", l, G, rho, J));
    fx_add(&p, fx_coupling("k", k, 0, 0));
    fx_add(&p, fx_shaft("b", l, G, rho, J));
    fx_body(&p, "disk1", 0, I1);
    fx_body(&p, "disk2", 3, I2);
    double ks = 1.0 / (1.0 / k + 2 * l / (G * J));
    double f1 = sqrt(ks * (I1 + I2) / (I1 * I2)) / (2 * M_PI);
    modes_t m, mh;
    eigen_fem(&p, CHAIN_HOUSING_PLANT, 200, &m);
    assert_int_equal(m.n_modes, 2);
    assert_true(m.freq_hz[0] == 0.0);
    for (int i = 0; i < m.n_full; i++) /* rigid: every node turns alike */
        assert_true(fabs(m.u_full[i] - 1.0) < 1e-15);
    assert_true(rel(m.modal_mass[0], I1 + I2 + 2 * rho * J * l) < 1e-12);
    assert_true(rel(m.freq_hz[1], f1) < 1e-8); /* shaft inertia 2.4e-9 of the disks */
    assert_true(m.residual[1] < FEM_RESIDUAL_MAX);
    /* the disks swing against each other, amplitudes -I1/I2 */
    const double *u = m.u_full + m.n_full;
    assert_true(rel(u[m.n_full - 1] / u[0], -I1 / I2) < 1e-8);
    eigen_hybrid(&p, CHAIN_HOUSING_PLANT, 200, &mh);
    assert_int_equal(mh.n_modes, 2);
    assert_true(rel(m.freq_hz[1], mh.freq_hz[1]) < 1e-8);
    modes_free(&m);
    modes_free(&mh);
}

/* The reference drive with stiff (G x 1e5 = 8.1e15 Pa) or light (density x
 * 1e-6) shafts, both housings: the FEM agrees with the hybrid model and the
 * rigid-body mode is at 0 Hz with the reduced inertia as modal mass. Before,
 * the stiff plant printed 0.529 Hz for the rigid-body mode (rigid housing) or
 * lost it (elastic), the light one printed 100 and 173.205 Hz for everything. */
static void test_reference_stiff_and_light(void **state)
{
    (void)state;
    const chain_housing_t hs[2] = {CHAIN_HOUSING_RIGID, CHAIN_HOUSING_ELASTIC};
    const double g[2] = {1e5, 1.0}, rho[2] = {1.0, 1e-6}, tol[2] = {1e-6, 1e-9};
    for (int v = 0; v < 2; v++)
        for (int i = 0; i < 2; i++) {
            plant_t p = ref();
            scale_shafts(&p, g[v], rho[v]);
            modes_t mf, mh;
            eigen_fem(&p, hs[i], 200, &mf);
            eigen_hybrid(&p, hs[i], 200, &mh);
            assert_int_equal(mf.n_modes, mh.n_modes);
            assert_int_equal(mf.n_modes, i == 0 ? 4 : 5);
            assert_true(mf.freq_hz[0] == 0.0);
            assert_true(rel(mf.modal_mass[0], plant_reduced_inertia(&p)) < 1e-9);
            for (int k = 1; k < mf.n_modes; k++) {
                assert_true(rel(mf.freq_hz[k], mh.freq_hz[k]) < tol[v]);
                assert_true(mf.residual[k] < FEM_RESIDUAL_MAX);
            }
            modes_free(&mf);
            modes_free(&mh);
        }
}

/* Returned pairs satisfy K u = w^2 M u in the nodal coordinates the caller
 * sees (fem_stiffness, fem_mass), are M-orthogonal, and the reference drive's
 * figures are the calibrated ones. */
static void test_reference_pairs(void **state)
{
    (void)state;
    plant_t p = ref();
    fem_t *f = fem_create(&p, CHAIN_HOUSING_ELASTIC, 0, NULL);
    assert_non_null(f);
    modes_t m;
    assert_int_equal(fem_eigen(f, 200, &m, NULL, 0), 0);
    const double want[5] = {0.0, 4.506, 41.026, 50.637, 92.248};
    assert_int_equal(m.n_modes, 5);
    for (int k = 0; k < 5; k++)
        assert_true(fabs(m.freq_hz[k] - want[k]) < 5e-4);
    const chain_t *ch = fem_chain(f);
    const int n = fem_n_dof(f);
    const double *K = fem_stiffness(f), *M = fem_mass(f);
    double *u = calloc((size_t)n * m.n_modes, sizeof *u), *ku = malloc(n * sizeof *ku),
           *mu = malloc(n * sizeof *mu);
    assert_non_null(u);
    for (int k = 0; k < m.n_modes; k++)
        for (int i = 0; i < ch->n_full; i++)
            if (ch->nodes[i].red[0] >= 0 && ch->nodes[i].red[1] < 0 && ch->nodes[i].coef[0] == 1.0)
                u[k * n + ch->nodes[i].red[0]] = m.u_full[(size_t)k * m.n_full + i];
    for (int k = 0; k < m.n_modes; k++) {
        double w2 = pow(2 * M_PI * m.freq_hz[k], 2), r2 = 0, k2 = 0, m2 = 0, uku = 0, umu = 0;
        for (int i = 0; i < n; i++) {
            ku[i] = mu[i] = 0;
            for (int j = 0; j < n; j++) {
                ku[i] += K[i * n + j] * u[k * n + j];
                mu[i] += M[i * n + j] * u[k * n + j];
            }
            r2 += (ku[i] - w2 * mu[i]) * (ku[i] - w2 * mu[i]);
            k2 += ku[i] * ku[i];
            m2 += mu[i] * mu[i];
            uku += u[k * n + i] * ku[i];
            umu += u[k * n + i] * mu[i];
        }
        assert_true(rel(umu, m.modal_mass[k]) < 1e-10);
        if (k == 0) /* the exact rigid-body mode: K u is round-off */
            assert_true(uku < 1e-9 * umu);
        else
            assert_true(sqrt(r2) / (sqrt(k2) + w2 * sqrt(m2)) < 1e-8);
        for (int j = 0; j < k; j++) {
            double s = 0;
            for (int i = 0; i < n; i++)
                for (int l = 0; l < n; l++)
                    s += u[k * n + i] * M[i * n + l] * u[j * n + l];
            assert_true(fabs(s) < 1e-9 * sqrt(m.modal_mass[k] * m.modal_mass[j]));
        }
    }
    free(u);
    free(ku);
    free(mu);
    modes_free(&m);
    fem_destroy(f);
}

/* A tool of 1e12 kg m^2: in strain coordinates every twist carries it and
 * the small inertias drown in its rounding; the nodal form, tried next,
 * solves it. */
static void test_heavy_body(void **state)
{
    (void)state;
    plant_t p = ref();
    p.bodies[p.tool].inertia = 1e12;
    modes_t mf, mh;
    eigen_fem(&p, CHAIN_HOUSING_ELASTIC, 200, &mf);
    eigen_hybrid(&p, CHAIN_HOUSING_ELASTIC, 200, &mh);
    assert_int_equal(mf.n_modes, mh.n_modes);
    for (int k = 1; k < mf.n_modes; k++)
        assert_true(rel(mf.freq_hz[k], mh.freq_hz[k]) < 1e-6);
    modes_free(&mf);
    modes_free(&mh);
}

/* fmax far above the first mode: the shift sits near wmax^2 and resolves the
 * low modes' vectors only to eps s / gap; fem_eigen shifts again where that
 * fails. All 220 modes of the reference, and the stiff plant to 1 MHz. */
static void test_wide_range(void **state)
{
    (void)state;
    plant_t p = ref();
    fem_t *f = fem_create(&p, CHAIN_HOUSING_ELASTIC, 0, NULL);
    modes_t m;
    assert_int_equal(fem_eigen(f, 1e7, &m, NULL, 0), 0);
    assert_int_equal(m.n_modes, fem_n_dof(f));
    for (int k = 1; k < m.n_modes; k++) {
        assert_true(m.freq_hz[k] >= m.freq_hz[k - 1]);
        assert_true(m.residual[k] < FEM_RESIDUAL_MAX);
    }
    assert_true(fabs(m.freq_hz[1] - 4.506) < 5e-4);
    modes_free(&m);
    fem_destroy(f);

    scale_shafts(&p, 1e5, 1.0);
    modes_t mf, mh;
    eigen_fem(&p, CHAIN_HOUSING_ELASTIC, 1e6, &mf);
    eigen_hybrid(&p, CHAIN_HOUSING_ELASTIC, 200, &mh);
    assert_true(mf.n_modes > mh.n_modes);
    for (int k = 1; k < mh.n_modes; k++)
        assert_true(rel(mf.freq_hz[k], mh.freq_hz[k]) < 1e-6);
    modes_free(&mf);
    modes_free(&mh);
}

/* A housing support of 1e-9 N m/rad: beside the rigid-body mode a second,
 * near-rigid one at about 4e-6 Hz where the housing turns the shafts as rigid
 * sections. With sun-side inertia I_S, carrier-side I_C, housing I_R and
 * theta_S = a, theta_C = b, phi = (kappa b - a) / r, M-orthogonal to the
 * rigid-body mode (a = -I_C b / (kappa I_S)):
 *   w^2 = K0 phi^2 / (I_S a^2 + I_C b^2 + I_R phi^2).
 * The inverted pencil at s = wmax^2 cannot tell it from 0; the second shift
 * near sqrt(w1^2 s) does. */
static void test_near_zero_mode(void **state)
{
    (void)state;
    plant_t p = ref();
    plant_gear_t *g = &p.gears[0];
    g->K0 = 1e-9;
    double is = g->sun_inertia, ic = g->carrier_inertia, ir = g->housing_inertia;
    for (int e = 0; e < p.n_elements; e++) {
        const plant_element_t *el = &p.elements[e];
        double in = el->kind == PLANT_SHAFT ? plant_elem_rho_j(el) * el->length
                                            : el->hub_inertia[0] + el->hub_inertia[1];
        *(e < g->at ? &is : &ic) += in;
    }
    for (int b = 0; b < p.n_bodies; b++)
        *(p.bodies[b].at < g->at ? &is : &ic) += p.bodies[b].inertia;
    double kap = 1 + g->r_rs, a = -ic / (kap * is), phi = (kap - a) / g->r_rs;
    double f1 = sqrt(g->K0 * phi * phi / (is * a * a + ic + ir * phi * phi)) / (2 * M_PI);
    modes_t m;
    eigen_fem(&p, CHAIN_HOUSING_ELASTIC, 200, &m);
    assert_int_equal(m.n_modes, 5);
    assert_true(m.freq_hz[0] == 0.0);
    assert_true(rel(m.freq_hz[1], f1) < 1e-4);
    /* normalised: motor end (a < 0 before the sign flip) positive */
    assert_true(fabs(m.housing[PLANT_MAX_GEARS] - (-phi / fabs(a))) < 1e-4);
    assert_true(m.residual[1] < FEM_RESIDUAL_MAX);
    modes_free(&m);
}

/* A tool of 1e12 kg m^2 on shafts of G = 8.1e15 Pa: the heavy body spoils
 * the strain form, the stiff shafts the nodal one. fem_eigen refuses with a
 * reason naming both, and leaves *out empty. */
static void test_refuses(void **state)
{
    (void)state;
    plant_t p = ref();
    p.bodies[p.tool].inertia = 1e12;
    scale_shafts(&p, 1e5, 1.0);
    fem_t *f = fem_create(&p, CHAIN_HOUSING_ELASTIC, 0, NULL);
    assert_non_null(f);
    modes_t m;
    char why[320] = "";
    assert_int_equal(fem_eigen(f, 200, &m, why, sizeof why), TD_ERANGE);
    assert_non_null(strstr(why, "fem: eigenpairs inaccurate (strain coordinates: residual "));
    assert_non_null(strstr(why, "; nodal coordinates: residual "));
    assert_non_null(strstr(why, "for mode 1 at 3.93"));
    assert_non_null(strstr(why, "too badly conditioned for the FEM model; use the hybrid model"));
    assert_int_equal(m.n_modes, 0);
    assert_null(m.freq_hz);
    assert_null(m.u_full);
    modes_free(&m);
    /* no why buffer: the same code */
    assert_int_equal(fem_eigen(f, 200, &m, NULL, 0), TD_ERANGE);
    /* a short buffer stays terminated */
    char small[16];
    assert_int_equal(fem_eigen(f, 200, &m, small, sizeof small), TD_ERANGE);
    assert_true(strlen(small) < sizeof small);
    fem_destroy(f);
    /* the hybrid model solves it */
    modes_t mh;
    eigen_hybrid(&p, CHAIN_HOUSING_ELASTIC, 200, &mh);
    assert_int_equal(mh.n_modes, 5);
    modes_free(&mh);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_assembly),
        cmocka_unit_test(test_uniform_shaft),
        cmocka_unit_test(test_two_inertias_stiff_light),
        cmocka_unit_test(test_reference_stiff_and_light),
        cmocka_unit_test(test_reference_pairs),
        cmocka_unit_test(test_heavy_body),
        cmocka_unit_test(test_wide_range),
        cmocka_unit_test(test_near_zero_mode),
        cmocka_unit_test(test_refuses),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
