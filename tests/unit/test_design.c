/* The support design study: the Pareto front and the picks on hand-made
 * point sets with known answers, the constraints, and the evaluation on the
 * reference drive against torsion optimize and docs/validation.md section 3. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <string.h>

#include <cmocka.h>

#include "common/err.h"
#include "control/design.h"

static design_eval_t pt(double res, double start, double stroke, unsigned bad)
{
    design_eval_t e;
    memset(&e, 0, sizeof e);
    e.at.K0 = 7900;
    e.at.c = 1000;
    e.red_res = res;
    e.red_start = start;
    e.stroke_mm = stroke;
    e.angle_rad = stroke / 430.0;
    e.infeasible = bad;
    e.pareto = true; /* design_pareto must clear it where due */
    return e;
}

static void test_pareto_known_front(void **state)
{
    (void)state;
    design_eval_t e[] = {
        pt(0.5, 0.5, 10, 0),               /* 0 A: front */
        pt(0.4, 0.4, 10, 0),               /* 1 dominated by A */
        pt(0.6, 0.3, 20, 0),               /* 2 best resonant: front */
        pt(0.5, 0.5, 10, 0),               /* 3 equal to A: both on the front */
        pt(0.9, 0.9, 1, DESIGN_BAD_ANGLE), /* 4 infeasible: off, and dominates nobody */
        pt(0.1, 0.1, 5, 0),                /* 5 least stroke: front */
        pt(0.5, 0.5, 12, 0),               /* 6 dominated by A (more stroke only) */
        pt(0.5, 0.6, 10, 0),               /* 7 dominates A and 3 (start-up only) */
    };
    size_t n = sizeof e / sizeof e[0];
    assert_int_equal(design_pareto(e, n), 3);
    bool want[] = {false, false, true, false, false, true, false, true};
    for (size_t i = 0; i < n; i++)
        assert_int_equal(e[i].pareto, want[i]);
    /* without point 7, A and its twin are both on the front */
    assert_int_equal(design_pareto(e, n - 1), 4);
    assert_true(e[0].pareto && e[3].pareto && e[2].pareto && e[5].pareto);
    assert_false(e[1].pareto || e[4].pareto || e[6].pareto);
}

static void test_pareto_edge_sets(void **state)
{
    (void)state;
    assert_int_equal(design_pareto(NULL, 0), 0);
    design_eval_t one = pt(0.2, 0.2, 3, DESIGN_BAD_C);
    assert_int_equal(design_pareto(&one, 1), 0);
    assert_false(one.pareto);
    one.infeasible = 0;
    assert_int_equal(design_pareto(&one, 1), 1);
    assert_true(one.pareto);
    /* a chain where each point is better in everything: only the last survives */
    design_eval_t chain[5];
    for (int i = 0; i < 5; i++)
        chain[i] = pt(0.1 * i, 0.1 * i, 10 - i, 0);
    assert_int_equal(design_pareto(chain, 5), 1);
    assert_true(chain[4].pareto);
    /* a trade-off line: nobody dominates anybody */
    design_eval_t line[5];
    for (int i = 0; i < 5; i++)
        line[i] = pt(0.1 * i, 0.5 - 0.1 * i, 10 + i, 0);
    assert_int_equal(design_pareto(line, 5), 5);
}

static void test_best_and_nearest(void **state)
{
    (void)state;
    design_eval_t e[] = {
        pt(0.45, 0.30, 50, 0),                /* 0 */
        pt(0.42, 0.48, 90, 0),                /* 1 meets both */
        pt(0.41, 0.47, 40, DESIGN_BAD_ANGLE), /* 2 exact but infeasible */
        pt(0.20, 0.50, 30, 0),                /* 3 */
        pt(0.43, 0.20, 50, 0),                /* 4 same stroke as 0, smaller sum */
        pt(0.42, 0.48, 80, 0),                /* 5 the same as 1 with less stroke */
    };
    size_t n = sizeof e / sizeof e[0];
    assert_int_equal(design_best(e, n, 0.41, -INFINITY), 0); /* 0 beats 4 on the sum */
    assert_int_equal(design_best(e, n, -INFINITY, 0.47), 3);
    assert_int_equal(design_best(e, n, 0.41, 0.47), 5);
    assert_int_equal(design_best(e, n, 0.99, -INFINITY), -1);
    assert_int_equal(design_best(e, n, -INFINITY, -INFINITY), 3);
    assert_int_equal(design_nearest(e, n, 0.41, 0.47), 5); /* ties with 1: less stroke */
    assert_int_equal(design_nearest(e, n, 0.0, 0.5), 3);
    assert_int_equal(design_top(e, n, DESIGN_RESONANT), 0); /* 2 is higher but infeasible */
    assert_int_equal(design_top(e, n, DESIGN_STARTUP), 3);
    e[3].red_start = 0.48; /* ties with 1 and 5: the least stroke of the three */
    assert_int_equal(design_top(e, n, DESIGN_STARTUP), 3);
    e[3].stroke_mm = 85;
    assert_int_equal(design_top(e, n, DESIGN_STARTUP), 5);
    for (size_t i = 0; i < n; i++)
        e[i].infeasible = DESIGN_BAD_C;
    assert_int_equal(design_nearest(e, n, 0.41, 0.47), -1);
    assert_int_equal(design_best(e, n, -INFINITY, -INFINITY), -1);
    assert_int_equal(design_top(e, n, DESIGN_RESONANT), -1);
}

static void test_check(void **state)
{
    (void)state;
    design_config_t cfg = {.c_min = 0, .c_max = 5000, .max_angle_rad = 0.2};
    design_eval_t e = pt(0.1, 0.2, 43, 0);
    e.angle_rad = 0.1;
    assert_true(design_check(&e, &cfg));
    assert_int_equal(e.infeasible, 0);
    e.angle_rad = 0.2; /* at the limit: allowed */
    assert_true(design_check(&e, &cfg));
    e.angle_rad = 0.2000001;
    assert_false(design_check(&e, &cfg));
    assert_int_equal(e.infeasible, DESIGN_BAD_ANGLE);
    e.angle_rad = 0.1;
    e.at.c = 5000.5;
    assert_false(design_check(&e, &cfg));
    assert_int_equal(e.infeasible, DESIGN_BAD_C);
    e.at.c = -1;
    assert_false(design_check(&e, &cfg));
    e.at.c = 100;
    e.red_start = NAN;
    assert_false(design_check(&e, &cfg));
    assert_int_equal(e.infeasible, DESIGN_BAD_RESULT);
    e.red_start = 0.1;
    e.angle_rad = 0.5;
    e.at.c = 6000;
    assert_false(design_check(&e, &cfg));
    assert_int_equal(e.infeasible, DESIGN_BAD_C | DESIGN_BAD_ANGLE);
    assert_string_equal(design_law_name(DESIGN_CONSTANT), "constant");
    assert_string_equal(design_law_name(DESIGN_SEMI_ACTIVE), "semi-active");
    assert_string_equal(design_law_name((design_law_t)7), "unknown");
}

static design_t *ref_design(void)
{
    static design_t d;
    static bool ready;
    if (!ready) {
        plant_t p;
        assert_int_equal(plant_reference(&p), 0);
        design_config_t cfg;
        design_config_default(&cfg, &p);
        char why[256];
        assert_int_equal(design_init(&d, &p, &cfg, why, sizeof why), 0);
        ready = true;
    }
    return &d;
}

static void test_bad_input(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    design_config_t cfg;
    design_config_default(&cfg, &p);
    design_t *d = test_malloc(sizeof *d);
    char why[256] = "";
    plant_t q = p;
    q.gears[0].actuators = 0;
    assert_int_equal(design_init(d, &q, &cfg, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "actuators"));
    q = p;
    q.n_gears = 0;
    assert_int_equal(design_init(d, &q, &cfg, why, sizeof why), TD_EINVAL);
    q = p;
    q.has_motor = false;
    assert_int_equal(design_init(d, &q, &cfg, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "motor"));
    design_config_t bad = cfg;
    bad.c_max = bad.c_min;
    assert_int_equal(design_init(d, &p, &bad, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "c_max"));
    bad = cfg;
    bad.max_angle_rad = 0;
    assert_int_equal(design_init(d, &p, &bad, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "angle"));
    test_free(d);

    const design_t *r = ref_design();
    design_eval_t e;
    design_point_t pt0 = {.K0 = 0, .law = DESIGN_CONSTANT, .c = 100};
    assert_int_equal(design_eval(r, &pt0, &e, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "K0"));
    pt0.K0 = NAN;
    assert_int_equal(design_eval(r, &pt0, &e, why, sizeof why), TD_EINVAL);
    design_point_t sa = {.K0 = 7900, .law = DESIGN_SEMI_ACTIVE, .c = 1125, .epsilon = 0};
    assert_int_equal(design_eval(r, &sa, &e, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "epsilon"));
    design_point_t law = {.K0 = 7900, .law = (design_law_t)5, .c = 100};
    assert_int_equal(design_eval(r, &law, &e, why, sizeof why), TD_EINVAL);
    assert_int_equal(design_refine(r, -1, DESIGN_RESONANT, 5, 5, &e, why, sizeof why), TD_EINVAL);
    assert_int_equal(design_refine(r, 7900, (design_case_t)3, 5, 5, &e, why, sizeof why),
                     TD_EINVAL);
    assert_int_equal(design_refine(r, 7900, DESIGN_RESONANT, 2, 5, &e, why, sizeof why),
                     TD_EINVAL); /* opt_minimize wants >= 3 samples */
    assert_int_equal(design_housing_mode(&r->plant, 0, &(double){0}, why, sizeof why), TD_EINVAL);
    /* a c above c_max is reported infeasible, not run */
    design_point_t over = {.K0 = 7900, .law = DESIGN_CONSTANT, .c = r->cfg.c_max + 1};
    assert_int_equal(design_eval(r, &over, &e, why, sizeof why), 0);
    assert_int_equal(e.infeasible, DESIGN_BAD_C);
    assert_true(isnan(e.red_res) && isnan(e.stroke_mm));
    assert_true(e.at.c == over.c);
}

/* torsion optimize --scenario resonant: 8.08 % at c = 1131 N s/m; passive J 4.7666 */
static void test_paper_support_matches_optimize(void **state)
{
    (void)state;
    const design_t *d = ref_design();
    assert_true(fabs(d->J_passive_res - 4.76663) < 1e-4);
    design_eval_t e;
    char why[256];
    assert_int_equal(design_refine(d, 7900, DESIGN_RESONANT, 11, 5.0, &e, why, sizeof why), 0);
    assert_true(fabs(e.red_res - 0.0808) < 0.001);
    assert_true(fabs(e.at.c - 1115) < 60); /* J is flat: optimize finds 1131 or 1099 */
    assert_int_equal(e.infeasible, 0);
    /* the stroke is the angle on the arm, and the resonant swing fits in the peak */
    assert_true(fabs(e.stroke_mm - 1e3 * d->plant.gears[0].arm_radius * e.angle_rad) < 1e-9);
    assert_true(e.angle_pp_rad > 0 && e.angle_pp_rad <= 2 * e.angle_rad);
    assert_true(e.force_N > 0);
    assert_true(fabs(e.c_mean_res - e.at.c) < 1e-6);
    /* a grid point next to it is no better */
    design_point_t g = {.K0 = 7900, .law = DESIGN_CONSTANT, .c = 2000};
    design_eval_t eg;
    assert_int_equal(design_eval(d, &g, &eg, why, sizeof why), 0);
    assert_true(eg.red_res < e.red_res);
    assert_true(eg.angle_rad < e.angle_rad); /* more damping, less swing */
}

/* docs/validation.md section 3: 68.7 % (K0 = 1000), 46.2 % (2000), start-up 41.4 % (2000) */
static void test_softer_support_table(void **state)
{
    (void)state;
    const design_t *d = ref_design();
    design_eval_t e;
    char why[256];
    assert_int_equal(design_refine(d, 1000, DESIGN_RESONANT, 11, 5.0, &e, why, sizeof why), 0);
    assert_true(fabs(e.red_res - 0.687) < 0.003);
    assert_true(e.at.c < 150);
    assert_int_equal(design_refine(d, 2000, DESIGN_RESONANT, 11, 5.0, &e, why, sizeof why), 0);
    assert_true(fabs(e.red_res - 0.462) < 0.003);
    assert_int_equal(design_refine(d, 2000, DESIGN_STARTUP, 11, 5.0, &e, why, sizeof why), 0);
    assert_true(fabs(e.red_start - 0.414) < 0.003);
}

/* The optimal epsilon of the semi-active law (design_refine_epsilon): within
 * the range, no worse than any point of the log grid it starts from (its scan
 * samples are the grid's values, and Brent keeps the best so far), the same
 * figures as design_eval at that epsilon, and the bad inputs refused. */
static void test_refine_epsilon(void **state)
{
    (void)state;
    const design_t *d = ref_design();
    char why[256] = "";
    const double lo = 0.5, hi = 8, grid[] = {0.5, 1, 2, 4, 8};
    for (int w = 0; w < 2; w++) {
        design_case_t which = w == 0 ? DESIGN_RESONANT : DESIGN_STARTUP;
        design_eval_t e;
        assert_int_equal(design_refine_epsilon(d, 3967, 400, lo, hi, which, 5, 0.01, &e, why,
                                               sizeof why),
                         0);
        assert_int_equal(e.at.law, DESIGN_SEMI_ACTIVE);
        assert_true(e.at.K0 == 3967 && e.at.c == 400);
        assert_true(e.at.epsilon >= lo && e.at.epsilon <= hi);
        double J = w == 0 ? e.J_res : e.J_start, best = INFINITY;
        for (size_t i = 0; i < sizeof grid / sizeof grid[0]; i++) {
            design_point_t g = {.K0 = 3967, .law = DESIGN_SEMI_ACTIVE, .c = 400, .epsilon = grid[i]};
            design_eval_t eg;
            assert_int_equal(design_eval(d, &g, &eg, why, sizeof why), 0);
            best = fmin(best, w == 0 ? eg.J_res : eg.J_start);
        }
        /* the scan's ln-spaced samples are the grid's values to an ulp or so */
        assert_true(J <= best * (1 + 1e-9));
        design_point_t again = e.at;
        design_eval_t ea;
        assert_int_equal(design_eval(d, &again, &ea, why, sizeof why), 0);
        assert_true(ea.J_res == e.J_res && ea.J_start == e.J_start && ea.stroke_mm == e.stroke_mm);
    }
    design_eval_t e;
    assert_int_equal(design_refine_epsilon(d, -1, 400, lo, hi, DESIGN_RESONANT, 5, 0.01, &e, why,
                                           sizeof why),
                     TD_EINVAL);
    assert_non_null(strstr(why, "K0"));
    assert_int_equal(design_refine_epsilon(d, 7900, 400, lo, hi, (design_case_t)3, 5, 0.01, &e,
                                           why, sizeof why),
                     TD_EINVAL);
    const double bad[][2] = {{0, 8}, {-1, 8}, {8, 8}, {8, 0.5}, {0.5, INFINITY}, {NAN, 8}};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        assert_int_equal(design_refine_epsilon(d, 7900, 400, bad[i][0], bad[i][1],
                                               DESIGN_RESONANT, 5, 0.01, &e, why, sizeof why),
                         TD_EINVAL);
        assert_non_null(strstr(why, "epsilon"));
    }
    assert_int_equal(design_refine_epsilon(d, 7900, 400, lo, hi, DESIGN_RESONANT, 5, 0, &e, why,
                                           sizeof why),
                     TD_EINVAL);
    assert_int_equal(design_refine_epsilon(d, 7900, 400, lo, hi, DESIGN_RESONANT, 2, 0.01, &e, why,
                                           sizeof why),
                     TD_EINVAL); /* opt_minimize wants >= 3 samples */
    /* a c_base above c_max: the infeasible point, not searched */
    assert_int_equal(design_refine_epsilon(d, 7900, d->cfg.c_max + 1, lo, hi, DESIGN_RESONANT, 5,
                                           0.01, &e, why, sizeof why),
                     0);
    assert_int_equal(e.infeasible, DESIGN_BAD_C);
    assert_true(isnan(e.J_res));
}

static void test_housing_mode(void **state)
{
    (void)state;
    const design_t *d = ref_design();
    double f7900, f2000, f1000;
    char why[256];
    assert_int_equal(design_housing_mode(&d->plant, 7900, &f7900, why, sizeof why), 0);
    assert_true(fabs(f7900 / 92.248 - 1) < 1e-3); /* the calibrated f4 */
    assert_int_equal(design_housing_mode(&d->plant, 2000, &f2000, why, sizeof why), 0);
    assert_int_equal(design_housing_mode(&d->plant, 1000, &f1000, why, sizeof why), 0);
    assert_true(fabs(f2000 - 63.0) < 0.1 && fabs(f1000 - 58.7) < 0.1); /* validation.md */
    assert_true(f1000 < f2000 && f2000 < f7900);
}

/* a tighter stroke limit never raises the best feasible reduction, and the
 * semi-active law evaluates on the same footing */
static void test_limits_monotonic(void **state)
{
    (void)state;
    const design_t *d = ref_design();
    design_eval_t e[6];
    double K0[] = {1000, 7900}, c[] = {100, 1000, 4000};
    char why[256];
    size_t n = 0;
    for (int i = 0; i < 2; i++)
        for (int j = 0; j < 3; j++) {
            design_point_t p = {.K0 = K0[i], .law = DESIGN_CONSTANT, .c = c[j]};
            assert_int_equal(design_eval(d, &p, &e[n++], why, sizeof why), 0);
        }
    design_config_t cfg = d->cfg;
    double prev_res = INFINITY, prev_start = INFINITY;
    size_t prev_feasible = n + 1;
    for (double lim = 2.0; lim > 0.01; lim *= 0.7) {
        cfg.max_angle_rad = lim;
        size_t feasible = 0;
        double best_res = -INFINITY, best_start = -INFINITY;
        for (size_t i = 0; i < n; i++)
            if (design_check(&e[i], &cfg)) {
                feasible++;
                best_res = fmax(best_res, e[i].red_res);
                best_start = fmax(best_start, e[i].red_start);
            } else {
                assert_int_equal(e[i].infeasible, DESIGN_BAD_ANGLE);
                assert_true(e[i].angle_rad > lim);
            }
        assert_true(feasible <= prev_feasible);
        assert_true(best_res <= prev_res && best_start <= prev_start);
        prev_res = best_res, prev_start = best_start, prev_feasible = feasible;
    }
    assert_int_equal(prev_feasible, 0); /* 0.01 rad: no support here holds the housing so still */
    /* the soft support reduces more and swings more */
    assert_true(e[0].red_res > e[3].red_res && e[0].angle_rad > e[3].angle_rad);

    /* semi-active at the paper's K0 with the validate epsilon: 8.5 % (validation.md section 5) */
    design_point_t sa = {.K0 = 7900, .law = DESIGN_SEMI_ACTIVE, .c = 1125, .epsilon = 3.947};
    design_eval_t es;
    assert_int_equal(design_eval(d, &sa, &es, why, sizeof why), 0);
    assert_true(fabs(es.red_res - 0.085) < 0.005);
    assert_int_equal((int)es.fallbacks, 0);
    assert_int_equal(es.infeasible, 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_pareto_known_front),
        cmocka_unit_test(test_pareto_edge_sets),
        cmocka_unit_test(test_best_and_nearest),
        cmocka_unit_test(test_check),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_paper_support_matches_optimize),
        cmocka_unit_test(test_softer_support_table),
        cmocka_unit_test(test_refine_epsilon),
        cmocka_unit_test(test_housing_mode),
        cmocka_unit_test(test_limits_monotonic),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
