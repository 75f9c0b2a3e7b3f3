/* Chain topology and the reduced-coordinate transformation (Willis, eq. 2a),
 * and the storage/normalisation of modes. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "fixtures.h"
#include "model/chain.h"
#include "common/err.h"
#include "model/modes.h"

/* shaft(2 pieces) | gear at 1 | coupling, with a body at the end */
static plant_t geared(double k0)
{
    plant_t p;
    fx_init(&p);
    fx_add(&p, fx_shaft("s", 0.4, 80e9, 7850, 1e-6));
    fx_add(&p, fx_coupling("c", 1e4, 0.1, 0.2));
    fx_body(&p, "tool", 2, 3.0);
    fx_gear(&p, 1, 3.25, 0.01, 0.02, 0.03, k0);
    return p;
}

static void test_layout_elastic(void **state)
{
    (void)state;
    plant_t p = geared(7900);
    int sub[2] = {2, 1};
    chain_t *c = chain_create(&p, CHAIN_HOUSING_PLANT, sub, NULL);
    assert_non_null(c);
    /* nodes: x=0, x=0.2, sun, housing, carrier, end */
    assert_int_equal(c->n_full, 6);
    assert_int_equal(c->n_red, 5);
    assert_int_equal(c->n_members, 3);
    int sun = c->sun_full[0], car = c->carrier_full[0], hou = c->housing_full[0];
    assert_true(c->nodes[hou].kind == NODE_HOUSING);
    assert_true(c->nodes[hou].stiffness == 7900);
    assert_true(c->nodes[sun].inertia == 0.01);
    assert_true(c->nodes[car].inertia == 0.02 + 0.1); /* carrier + coupling's left hub */
    assert_true(c->nodes[5].inertia == 0.2 + 3.0);    /* right hub + tool */
    assert_true(fabs(c->nodes[1].x - 0.2) < 1e-15);
    assert_int_equal(c->junction_left[1], sun);
    assert_int_equal(c->junction_right[1], car);
    assert_int_equal(c->junction_left[0], 0);
    assert_int_equal(c->junction_left[2], 5);
    /* u_sun = kappa u_carrier - r phi_R */
    double ured[5] = {0.1, 0.2, 0.3, 0.4, 0.5}, uf[6];
    chain_expand(c, ured, uf);
    double phi = ured[c->housing_red[0]], tc = ured[c->nodes[car].red[0]];
    assert_true(fabs(uf[sun] - (4.25 * tc - 3.25 * phi)) < 1e-15);
    assert_true(uf[hou] == phi);
    /* scatter of a unit spring between the shaft node and the sun gives the
     * strain vector (-1, kappa, -r) on (node 1, carrier, housing) */
    int n = c->n_red;
    double *m = calloc((size_t)n * n, sizeof *m), ke[4] = {1, -1, -1, 1};
    chain_scatter2(c, 1, sun, ke, m);
    int a = c->nodes[1].red[0], b = c->nodes[car].red[0], h = c->housing_red[0];
    assert_true(m[a * n + a] == 1.0);
    assert_true(m[a * n + b] == -4.25);
    assert_true(m[b * n + b] == 4.25 * 4.25);
    assert_true(m[h * n + h] == 3.25 * 3.25);
    assert_true(m[b * n + h] == -4.25 * 3.25);
    assert_true(m[h * n + b] == m[b * n + h]);
    /* lumped: sun inertia appears as kappa^2 I_S, -kappa r I_S, r^2 I_S (2b-2c) */
    for (int i = 0; i < n * n; i++)
        m[i] = 0;
    double *k = calloc((size_t)n * n, sizeof *k);
    chain_add_lumped(c, m, k);
    assert_true(fabs(m[b * n + b] - (0.12 + 4.25 * 4.25 * 0.01)) < 1e-15);
    assert_true(fabs(m[b * n + h] + 4.25 * 3.25 * 0.01) < 1e-15);
    assert_true(fabs(m[h * n + h] - (0.03 + 3.25 * 3.25 * 0.01)) < 1e-15);
    assert_true(k[h * n + h] == 7900);
    free(k);
    free(m);
    chain_destroy(c);
}

static void test_layout_rigid(void **state)
{
    (void)state;
    plant_t p = geared(7900);
    chain_t *c = chain_create(&p, CHAIN_HOUSING_RIGID, NULL, NULL);
    assert_non_null(c);
    assert_int_equal(c->n_red, 3); /* sun and housing eliminated */
    assert_int_equal(c->housing_red[0], -1);
    double ured[3] = {1, 2, 3}, uf[5];
    chain_expand(c, ured, uf);
    assert_true(uf[c->housing_full[0]] == 0.0);
    assert_true(uf[c->sun_full[0]] == 4.25 * uf[c->carrier_full[0]]);
    chain_destroy(c);
    chain_destroy(NULL);
}

static void test_elastic_needs_k0(void **state)
{
    (void)state;
    plant_t p = geared(0);
    const char *why = NULL;
    assert_null(chain_create(&p, CHAIN_HOUSING_ELASTIC, NULL, &why));
    assert_non_null(why);
    assert_non_null(strstr(why, "K0"));
}

static void test_modes_normalise(void **state)
{
    (void)state;
    plant_t p = geared(7900);
    chain_t *c = chain_create(&p, CHAIN_HOUSING_PLANT, NULL, NULL);
    modes_t m;
    assert_int_equal(modes_alloc(&m, c, 2), 0);
    double *u = m.u_full + m.n_full; /* mode 1 */
    for (int i = 0; i < m.n_full; i++)
        u[i] = -0.5 * (i + 1);
    m.modal_mass[1] = 2.0;
    m.housing[PLANT_MAX_GEARS] = u[c->housing_full[0]];
    modes_normalise(&m, c, 1);
    /* largest |u| = 1, motor end positive, modal mass scaled by s^2 */
    double amax = 0;
    for (int i = 0; i < m.n_full; i++)
        amax = fmax(amax, fabs(u[i]));
    assert_true(fabs(amax - 1.0) < 1e-15);
    assert_true(u[0] > 0);
    assert_true(fabs(m.modal_mass[1] - 2.0 / (0.5 * m.n_full) / (0.5 * m.n_full)) < 1e-15);
    assert_true(m.housing[PLANT_MAX_GEARS] == u[c->housing_full[0]]);
    modes_free(&m);
    modes_free(&m); /* twice is harmless */
    chain_destroy(c);
}

/* chain_scatter1 adds v T_a^T T_a: on a plain node v at its own diagonal; on
 * the sun of an elastic-housing gear (u_sun = kappa u_c - r phi_R) the outer
 * product of (kappa, -r) on (carrier, housing); with a rigid housing only
 * kappa^2 v on the carrier; on a rigid (eliminated) housing nothing. The
 * matrix is pre-filled to check that the call adds instead of storing. The
 * values are chosen so that every product and sum is exact in binary
 * (kappa = 4.25, r = 3.25, v = 2 or -0.5), hence the exact comparisons. */
static void test_scatter1(void **state)
{
    (void)state;
    plant_t p = geared(7900);
    const double kap = 4.25, r = 3.25;
    for (int rigid = 0; rigid < 2; rigid++) {
        chain_t *c = chain_create(&p, rigid ? CHAIN_HOUSING_RIGID : CHAIN_HOUSING_PLANT, NULL, NULL);
        assert_non_null(c);
        const int n = c->n_red;
        assert_int_equal(n, rigid ? 3 : 4);
        double *m = malloc((size_t)n * n * sizeof *m), *e = malloc((size_t)n * n * sizeof *e);
        assert_non_null(m);
        assert_non_null(e);
        for (int i = 0; i < n * n; i++)
            m[i] = e[i] = 1.0 + i; /* exact small integers */
        int car = c->nodes[c->carrier_full[0]].red[0], hou = c->housing_red[0];
        /* the sun */
        chain_scatter1(c, c->sun_full[0], 2.0, m);
        e[car * n + car] += kap * kap * 2.0;
        if (!rigid) {
            assert_true(hou >= 0);
            e[car * n + hou] += -kap * r * 2.0;
            e[hou * n + car] += -kap * r * 2.0;
            e[hou * n + hou] += r * r * 2.0;
        }
        for (int i = 0; i < n * n; i++)
            assert_true(m[i] == e[i]);
        /* a plain shaft node (the motor end) and the end node, negative v */
        chain_scatter1(c, 0, -0.5, m);
        e[c->nodes[0].red[0] * (n + 1)] += -0.5;
        int last = c->n_full - 1;
        chain_scatter1(c, last, 2.0, m);
        e[c->nodes[last].red[0] * (n + 1)] += 2.0;
        /* the housing: its own diagonal if elastic, nothing if rigid */
        chain_scatter1(c, c->housing_full[0], 2.0, m);
        if (!rigid)
            e[hou * (n + 1)] += 2.0;
        for (int i = 0; i < n; i++)
            for (int j = 0; j < n; j++) {
                assert_true(m[i * n + j] == e[i * n + j]);
                /* what was added is symmetric (the pre-fill is not) */
                double di = m[i * n + j] - (1.0 + i * n + j), dj = m[j * n + i] - (1.0 + j * n + i);
                assert_true(di == dj);
            }
        free(e);
        free(m);
        chain_destroy(c);
    }
}

/* modes_scale(m, k, s): mode k's full amplitudes and housing angles times s,
 * its modal mass times s^2; frequency and residual unchanged; every other
 * mode untouched. The modal mass stays the generalised mass u^T M u of the
 * scaled amplitudes: checked on a lumped chain (couplings only, so reduced
 * and full coordinates coincide and M is chain_add_lumped's diagonal). */
static void test_modes_scale(void **state)
{
    (void)state;
    plant_t p = geared(7900);
    chain_t *c = chain_create(&p, CHAIN_HOUSING_PLANT, NULL, NULL);
    assert_non_null(c);
    modes_t m, ref;
    assert_int_equal(modes_alloc(&m, c, 3), 0);
    assert_int_equal(modes_alloc(&ref, c, 3), 0);
    for (int k = 0; k < 3; k++) {
        m.freq_hz[k] = 10.0 * k;
        m.modal_mass[k] = 0.5 + k;
        m.residual[k] = 1e-12 * (k + 1);
        for (int i = 0; i < m.n_full; i++)
            m.u_full[k * m.n_full + i] = sin(1.0 + k + 0.7 * i);
        for (int g = 0; g < PLANT_MAX_GEARS; g++)
            m.housing[k * PLANT_MAX_GEARS + g] = cos(2.0 + k + g);
    }
    size_t nf = (size_t)3 * m.n_full * sizeof(double), nh = (size_t)3 * PLANT_MAX_GEARS * sizeof(double);
    memcpy(ref.freq_hz, m.freq_hz, 3 * sizeof(double));
    memcpy(ref.modal_mass, m.modal_mass, 3 * sizeof(double));
    memcpy(ref.residual, m.residual, 3 * sizeof(double));
    memcpy(ref.u_full, m.u_full, nf);
    memcpy(ref.housing, m.housing, nh);
    const double s = -2.5;
    modes_scale(&m, 1, s);
    for (int k = 0; k < 3; k++) {
        double f = k == 1 ? s : 1.0;
        assert_true(m.freq_hz[k] == ref.freq_hz[k]);
        assert_true(m.residual[k] == ref.residual[k]);
        assert_true(m.modal_mass[k] == ref.modal_mass[k] * f * f); /* 6.25 x 1.5: exact */
        for (int i = 0; i < m.n_full; i++)
            assert_true(m.u_full[k * m.n_full + i] == ref.u_full[k * m.n_full + i] * f);
        for (int g = 0; g < PLANT_MAX_GEARS; g++)
            assert_true(m.housing[k * PLANT_MAX_GEARS + g] == ref.housing[k * PLANT_MAX_GEARS + g] * f);
    }
    /* s = 0 is allowed and zeroes the mode */
    modes_scale(&m, 2, 0.0);
    assert_true(m.modal_mass[2] == 0.0 && m.u_full[2 * m.n_full] == 0.0);
    assert_true(m.freq_hz[2] == ref.freq_hz[2]);
    modes_free(&ref);
    modes_free(&m);
    chain_destroy(c);

    /* generalised mass: three disks on two couplings */
    plant_t q;
    fx_init(&q);
    fx_add(&q, fx_coupling("c1", 1e4, 0.3, 0.2));
    fx_add(&q, fx_coupling("c2", 2e4, 0.1, 0.7));
    c = chain_create(&q, CHAIN_HOUSING_PLANT, NULL, NULL);
    assert_non_null(c);
    const int n = c->n_red;
    assert_int_equal(n, c->n_full);
    double *M = calloc((size_t)n * n, sizeof *M);
    assert_non_null(M);
    chain_add_lumped(c, M, NULL);
    assert_int_equal(modes_alloc(&m, c, 1), 0);
    for (int i = 0; i < n; i++)
        m.u_full[i] = 1.0 - 0.8 * i;
    double mm = 0.0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            mm += m.u_full[i] * M[i * n + j] * m.u_full[j];
    m.modal_mass[0] = mm;
    modes_scale(&m, 0, 1.0 / 3.0); /* inexact factor: compare to rounding */
    mm = 0.0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            mm += m.u_full[i] * M[i * n + j] * m.u_full[j];
    /* a few roundings in each of two sums of n^2 = 16 terms: 1e-14 relative */
    assert_true(fabs(m.modal_mass[0] - mm) < 1e-14 * mm);
    modes_free(&m);
    free(M);
    chain_destroy(c);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_layout_elastic),
        cmocka_unit_test(test_layout_rigid),
        cmocka_unit_test(test_elastic_needs_k0),
        cmocka_unit_test(test_modes_normalise),
        cmocka_unit_test(test_scatter1),
        cmocka_unit_test(test_modes_scale),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
