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

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_layout_elastic),
        cmocka_unit_test(test_layout_rigid),
        cmocka_unit_test(test_elastic_needs_k0),
        cmocka_unit_test(test_modes_normalise),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
