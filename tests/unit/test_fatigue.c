/* Fatigue (monitor/fatigue.h) against hand-computed values: shear stress of
 * a solid and a hollow shaft, Goodman, the S-N curve on both sides of the
 * endurance limit, and constant-amplitude streams whose Miner damage is
 * n / N(S_ar) in closed form, however the stream is cut. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "common/err.h"
#include "monitor/fatigue.h"

#define assert_rel(a, b, tol)                                                                      \
    do {                                                                                           \
        double a_ = (a), b_ = (b);                                                                 \
        if (!(fabs(a_ - b_) <= (tol) * fabs(b_)))                                                  \
            fail_msg("%s = %.17g, expected %.17g (rel tol %g)", #a, a_, b_, (double)(tol));        \
    } while (0)

/* The built-in steel (plant.c's default, docs/fatigue.md). */
static const plant_material_t steel = {
    .name = "42CrMo4+QT", .S_u = 900e6, .sigma_f = 1245e6, .b = -0.1082, .S_e = 259e6,
    .below = PLANT_BELOW_HAIBACH,
};

/* tau = 16 T d_o / (pi (d_o^4 - d_i^4)), by hand for T = 1000 N m:
 *   solid  d = 50 mm:           16 000 / (pi * 1.25e-4)         = 40.743 665 MPa
 *   hollow 50 / 30 mm: 800 / (pi * (6.25e-6 - 0.81e-6 = 5.44e-6)) = 46.810 277 MPa */
static void test_shear_stress(void **state)
{
    (void)state;
    plant_section_t s = {.d_o = 0.05, .d_i = 0, .Kt = 2};

    assert_rel(fatigue_shear_stress(1000, 0.05, 0), 40.743665e6, 1e-7);
    assert_rel(fatigue_shear_stress(1000, 0.05, 0.03), 46.810277e6, 1e-7);
    assert_rel(fatigue_shear_stress(-1000, 0.05, 0), -40.743665e6, 1e-7);
    assert_true(fatigue_shear_stress(0, 0.05, 0) == 0);
    /* equivalent stress: sqrt(3) Kt tau = 1.7320508 * 2 * 40.743665 MPa = 141.14 MPa */
    assert_rel(fatigue_section_stress(&s, 1000), 141.140e6, 1e-5);
    assert_rel(fatigue_section_stress(&s, -1000), -141.140e6, 1e-5);
}

/* S_ar = S_a / (1 - S_m / S_u): 200 MPa at a mean of 300 MPa, S_u = 900 MPa
 * -> 200 / (2/3) = 300 MPa; the mean's sign does not matter (torsion). */
static void test_goodman(void **state)
{
    (void)state;
    assert_rel(fatigue_goodman(&steel, 200e6, 300e6), 300e6, 1e-15);
    assert_rel(fatigue_goodman(&steel, 200e6, -300e6), 300e6, 1e-15);
    assert_true(fatigue_goodman(&steel, 200e6, 0) == 200e6);
    assert_true(isinf(fatigue_goodman(&steel, 1e6, 900e6)));
    assert_true(isinf(fatigue_goodman(&steel, 1e6, -1e9)));
}

/* N = (S / sigma_f)^(1/b) / 2, by hand with sigma_f = 1245 MPa, b = -0.1082:
 *   S = 300 MPa: ln(300/1245) = -1.42313, / -0.1082 = 13.1528, e^ = 515 335 -> 257 667
 *   S = S_e = 259 MPa: the knee, N_e = 1 002 091 (the defaults put it at 1e6)
 * below it, at 200 MPa: Haibach N_e (259/200)^(2k-1), k = 9.2421: 17.4843 * ln 1.295
 *   = 4.5204, e^ = 91.82 -> 9.2016e7; the Basquin line: 1.0927e7; cutoff: never. */
static void test_life(void **state)
{
    (void)state;
    plant_material_t m = steel;

    assert_rel(fatigue_life_cycles(&m, 300e6), 257667.49, 1e-7);
    assert_rel(fatigue_life_cycles(&m, 259e6), 1002090.7, 1e-7);
    assert_rel(fatigue_life_cycles(&m, 200e6), 9.2016147e7, 1e-7);
    m.below = PLANT_BELOW_BASQUIN;
    assert_rel(fatigue_life_cycles(&m, 200e6), 1.0927490e7, 1e-7);
    assert_rel(fatigue_life_cycles(&m, 300e6), 257667.49, 1e-7); /* the same above the knee */
    m.below = PLANT_BELOW_CUTOFF;
    assert_true(isinf(fatigue_life_cycles(&m, 258.9e6)));
    assert_rel(fatigue_life_cycles(&m, 259e6), 1002090.7, 1e-7);
    /* at and beyond sigma_f: one reversal; no stress: no failure */
    assert_true(fatigue_life_cycles(&m, 1245e6) == 0.5);
    assert_true(fatigue_life_cycles(&m, INFINITY) == 0.5);
    assert_true(isinf(fatigue_life_cycles(&m, 0)));
    /* damage of a cycle: count / N(Goodman(range / 2, mean)) */
    assert_rel(fatigue_cycle_damage(&steel, 600e6, 0, 1), 1 / 257667.49, 1e-7);
    assert_rel(fatigue_cycle_damage(&steel, 400e6, 300e6, 0.5), 0.5 / 257667.49, 1e-7);
    assert_true(fatigue_cycle_damage(&m, 400e6, 0, 1) == 0); /* cutoff, 200 MPa */
    assert_true(fatigue_cycle_damage(&steel, 1e6, 900e6, 1) == 2); /* mean at S_u */
}

/* The reference drive with its input section made a 20 mm solid shaft. */
static void small_section_plant(plant_t *p, plant_below_t below)
{
    assert_int_equal(plant_reference(p), 0);
    p->sections[0].d_o = 0.02;
    p->sections[0].d_i = 0;
    p->sections[0].Kt = 1;
    p->materials[0].below = below;
    assert_int_equal(plant_validate(p, NULL), 0);
}

/* n whole periods of T_m + T_a cos: n cycles of the equivalent amplitude. */
static double *cosine(double T_m, double T_a, int n, int per, size_t *len)
{
    double *x = malloc(((size_t)n * per + 1) * sizeof *x);
    assert_non_null(x);
    for (int i = 0; i <= n * per; i++)
        x[i] = T_m + T_a * cos(2 * M_PI * i / per);
    *len = (size_t)n * per + 1;
    return x;
}

/* Constant amplitude: S_a = 400 MPa at S_m = 90 MPa -> S_ar = 400 / 0.9 MPa;
 * 100 cycles: D = 100 / N(S_ar), the same for any cut of the stream. */
static void test_constant_amplitude(void **state)
{
    (void)state;
    plant_t p;
    fatigue_t *f, *g;
    fatigue_account_t a, b, c;
    double scale, *x;
    size_t n, i = 0, k = 0;
    const size_t cuts[] = {1, 7, 333, 2, 50};
    char why[128];

    small_section_plant(&p, PLANT_BELOW_HAIBACH);
    scale = sqrt(3) * 16 * 0.02 / (M_PI * pow(0.02, 4)); /* Pa per N m */
    x = cosine(90e6 / scale, 400e6 / scale, 100, 40, &n);
    f = fatigue_create(&p, NULL, why, sizeof why);
    g = fatigue_create(&p, NULL, why, sizeof why);
    assert_non_null(f);
    assert_non_null(g);
    assert_int_equal(fatigue_n_sections(f), 2);
    fatigue_feed(f, PLANT_TORQUE_IN, x, n);
    while (i < n) {
        size_t m = cuts[k++ % 5];
        m = m > n - i ? n - i : m;
        fatigue_feed(g, PLANT_TORQUE_IN, x + i, m);
        i += m;
    }
    assert_int_equal(fatigue_account(f, 0, &a), 0);
    assert_int_equal(fatigue_account(g, 0, &b), 0);
    assert_int_equal(a.samples, (long)n);
    assert_rel(a.cycles, 100, 0);
    assert_rel(a.cycles_damaging, 100, 0);
    assert_rel(a.damage, 100 / (0.5 * pow(400e6 / 0.9 / 1245e6, 1 / -0.1082)), 1e-9);
    assert_rel(a.max_range_Pa, 800e6, 1e-9);
    assert_rel(a.max_amplitude_Pa, 400e6 / 0.9, 1e-9);
    assert_memory_equal(&a, &b, sizeof a); /* every cut: the same, bit for bit */
    /* the settled part excludes the residue and is not more */
    assert_int_equal(fatigue_account_closed(f, 0, &c), 0);
    assert_true(c.damage <= a.damage && c.cycles < a.cycles);
    assert_int_equal(fatigue_account(f, 0, &b), 0); /* accounting changes nothing */
    assert_memory_equal(&a, &b, sizeof a);
    /* the output section saw nothing */
    assert_int_equal(fatigue_account(f, 1, &b), 0);
    assert_int_equal(b.samples, 0);
    assert_true(b.damage == 0 && b.cycles == 0);
    /* reset forgets */
    fatigue_reset(f);
    assert_int_equal(fatigue_account(f, 0, &b), 0);
    assert_true(b.damage == 0 && b.cycles == 0 && b.samples == 0);
    fatigue_destroy(f);
    fatigue_destroy(g);
    free(x);
}

/* Below the endurance limit: with the cutoff no damage at all; Haibach's
 * slope gives n / (N_e (S_e / S_a)^(2k - 1)); the Basquin line more. */
static void test_below_limit(void **state)
{
    (void)state;
    const plant_below_t kinds[] = {PLANT_BELOW_CUTOFF, PLANT_BELOW_HAIBACH, PLANT_BELOW_BASQUIN};
    const double expect[] = {0, 100 / 9.2016147e7, 100 / 1.0927490e7};
    plant_t p;
    double scale, *x;
    size_t n;

    scale = sqrt(3) * 16 * 0.02 / (M_PI * pow(0.02, 4));
    x = cosine(0, 200e6 / scale, 100, 40, &n);
    for (int k = 0; k < 3; k++) {
        fatigue_t *f;
        fatigue_account_t a;
        small_section_plant(&p, kinds[k]);
        f = fatigue_create(&p, NULL, NULL, 0);
        assert_non_null(f);
        fatigue_feed(f, PLANT_TORQUE_IN, x, n);
        assert_int_equal(fatigue_account(f, 0, &a), 0);
        assert_rel(a.cycles, 100, 0);
        assert_true(a.cycles_damaging == 0);
        if (k == 0)
            assert_true(a.damage == 0);
        else
            assert_rel(a.damage, expect[k], 1e-6);
        fatigue_destroy(f);
    }
    free(x);
}

/* Ripple below the gate (1 MPa equivalent range) counts nothing. */
static void test_gate(void **state)
{
    (void)state;
    plant_t p;
    fatigue_t *f;
    fatigue_account_t a;
    fatigue_config_t cfg;
    double scale, *x;
    size_t n;

    small_section_plant(&p, PLANT_BELOW_BASQUIN);
    scale = sqrt(3) * 16 * 0.02 / (M_PI * pow(0.02, 4));
    x = cosine(100e6 / scale, 0.45e6 / scale, 100, 40, &n); /* range 0.9 MPa */
    fatigue_config_default(&cfg);
    assert_true(cfg.gate_Pa == 1e6);
    f = fatigue_create(&p, &cfg, NULL, 0);
    fatigue_feed(f, PLANT_TORQUE_IN, x, n);
    assert_int_equal(fatigue_account(f, 0, &a), 0);
    assert_true(a.cycles == 0 && a.damage == 0);
    fatigue_destroy(f);
    cfg.gate_Pa = 0; /* without the gate the ripple counts */
    f = fatigue_create(&p, &cfg, NULL, 0);
    fatigue_feed(f, PLANT_TORQUE_IN, x, n);
    assert_int_equal(fatigue_account(f, 0, &a), 0);
    assert_rel(a.cycles, 100, 0);
    assert_true(a.damage > 0);
    fatigue_destroy(f);
    free(x);
}

static void test_create_errors(void **state)
{
    (void)state;
    plant_t p;
    fatigue_config_t cfg;
    fatigue_account_t a;
    fatigue_t *f;
    char why[160];

    assert_null(fatigue_create(NULL, NULL, why, sizeof why));
    assert_string_equal(why, "fatigue: no plant");
    assert_int_equal(plant_reference(&p), 0);
    p.sections[1].Kt = 0.5;
    assert_null(fatigue_create(&p, NULL, why, sizeof why));
    assert_string_equal(why, "fatigue: sections[1].Kt: must be >= 1, got 0.5");
    assert_int_equal(plant_reference(&p), 0);
    fatigue_config_default(&cfg);
    cfg.gate_Pa = -1;
    assert_null(fatigue_create(&p, &cfg, why, sizeof why));
    assert_string_equal(why, "fatigue: gate must be finite and >= 0 Pa, got -1");
    cfg.gate_Pa = NAN;
    assert_null(fatigue_create(&p, &cfg, NULL, 0));
    fatigue_config_default(&cfg);
    cfg.residue_cap = 2;
    assert_null(fatigue_create(&p, &cfg, why, sizeof why));
    assert_string_equal(why, "fatigue: residue capacity must be 0 (default) or >= 3, got 2");
    fatigue_destroy(NULL);

    f = fatigue_create(&p, NULL, NULL, 0);
    assert_non_null(f);
    assert_string_equal(fatigue_section(f, 0)->name, "shaft_in");
    assert_string_equal(fatigue_section(f, 1)->name, "shaft_out");
    assert_null(fatigue_section(f, 2));
    assert_null(fatigue_section(f, -1));
    assert_string_equal(fatigue_material(f, 0)->name, "42CrMo4+QT");
    assert_null(fatigue_material(f, 1));
    assert_int_equal(fatigue_account(f, 2, &a), TD_EINVAL);
    assert_int_equal(fatigue_account_closed(f, -1, &a), TD_EINVAL);
    fatigue_feed(f, PLANT_TORQUE_OUT, NULL, 0);
    fatigue_destroy(f);

    /* no sections: nothing to account */
    p.n_sections = 0;
    f = fatigue_create(&p, NULL, NULL, 0);
    assert_non_null(f);
    assert_int_equal(fatigue_n_sections(f), 0);
    assert_int_equal(fatigue_account(f, 0, &a), TD_EINVAL);
    fatigue_destroy(f);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_shear_stress),       cmocka_unit_test(test_goodman),
        cmocka_unit_test(test_life),               cmocka_unit_test(test_constant_amplitude),
        cmocka_unit_test(test_below_limit),        cmocka_unit_test(test_gate),
        cmocka_unit_test(test_create_errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
