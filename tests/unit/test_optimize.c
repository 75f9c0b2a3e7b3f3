/* Scan-bracketed Brent minimisation on functions with known minima. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>

#include <cmocka.h>

#include "control/optimize.h"
#include "common/err.h"

static double parabola(double x, void *arg, int *err)
{
    (void)arg, (void)err;
    return (x - 1125.0) * (x - 1125.0) + 3.0;
}

static double kink(double x, void *arg, int *err)
{
    (void)arg, (void)err;
    return fabs(x - 0.3) + 1.0;
}

/* two minima: a local one at 1 (value 0.5) and the global one at 4 (value 0) */
static double two_wells(double x, void *arg, int *err)
{
    (void)arg, (void)err;
    return fmin(0.5 + (x - 1) * (x - 1), 2.0 * (x - 4) * (x - 4));
}

static double failing(double x, void *arg, int *err)
{
    (void)arg;
    if (x > 0.5)
        *err = TD_ERANGE;
    return x;
}

static void test_smooth(void **state)
{
    (void)state;
    opt_result_t r;
    assert_int_equal(opt_minimize(parabola, NULL, 0, 5000, 9, 1e-3, &r), 0);
    assert_true(fabs(r.x - 1125.0) < 1e-3);
    assert_true(fabs(r.fx - 3.0) < 1e-6);
    assert_true(r.evaluations < 9 + 40); /* parabolic steps converge fast */
}

static void test_nonsmooth(void **state)
{
    (void)state;
    opt_result_t r;
    assert_int_equal(opt_minimize(kink, NULL, -2, 2, 5, 1e-6, &r), 0);
    assert_true(fabs(r.x - 0.3) < 1e-5);
    assert_true(r.hi - r.lo <= 1e-6 || r.iterations < 200);
}

static void test_global_bracket(void **state)
{
    (void)state;
    opt_result_t r;
    assert_int_equal(opt_minimize(two_wells, NULL, 0, 6, 13, 1e-6, &r), 0);
    assert_true(fabs(r.x - 4.0) < 1e-4);
}

static void test_errors(void **state)
{
    (void)state;
    opt_result_t r;
    assert_int_equal(opt_minimize(parabola, NULL, 1, 0, 9, 1e-3, &r), TD_EINVAL);
    assert_int_equal(opt_minimize(parabola, NULL, 0, 1, 2, 1e-3, &r), TD_EINVAL);
    assert_int_equal(opt_minimize(parabola, NULL, 0, 1, 9, 0, &r), TD_EINVAL);
    assert_int_equal(opt_minimize(failing, NULL, 0, 1, 5, 1e-3, &r), TD_ERANGE);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_smooth),
        cmocka_unit_test(test_nonsmooth),
        cmocka_unit_test(test_global_bracket),
        cmocka_unit_test(test_errors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
