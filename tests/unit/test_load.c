/* Retarding torque (eq. 8): nominal level, square-wave period, clipping,
 * stochastic reproducibility and statistics. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>

#include <cmocka.h>

#include "common/err.h"
#include "model/load.h"

static const double ratio = 1.0 / 4.25;

static void test_square(void **state)
{
    (void)state;
    load_t l;
    load_default(&l);
    double wn = 1465 * 2 * M_PI / 60 * ratio, mt = 143 / ratio;
    /* at nominal speed: 2 M_tool on the positive half-wave, 0 on the negative */
    assert_true(fabs(load_torque(&l, ratio, 0.5, wn) - 2 * mt) < 1e-9);
    assert_true(load_torque(&l, ratio, M_PI + 0.5, wn) == 0.0);
    /* the mean over one period 2 pi / k is the rated torque, proportional to speed */
    l.k = 0.425;
    double sum = 0;
    int n = 100000;
    for (int i = 0; i < n; i++)
        sum += load_torque(&l, ratio, (i + 0.5) * (2 * M_PI / l.k) / n, 0.5 * wn);
    assert_true(fabs(sum / n - 0.5 * mt) < 1e-3 * mt);
    /* a = 0: smooth linear load; negative speed clipped at 0 */
    l.a = 0;
    assert_true(fabs(load_torque(&l, ratio, 2.0, wn) - mt) < 1e-9);
    assert_true(load_torque(&l, ratio, 2.0, -wn) == 0.0);
}

static void test_stochastic(void **state)
{
    (void)state;
    load_t l;
    load_default(&l);
    l.kind = LOAD_STOCHASTIC;
    l.seed = 42;
    /* held over each half-period, reproducible, different for another seed */
    double s0 = load_level(&l, 0.1), s1 = load_level(&l, 0.1 + M_PI / 2);
    assert_true(s0 == s1);
    assert_true(load_level(&l, 0.1 + M_PI * 1.01) != s0);
    load_t m = l;
    m.seed = 43;
    int same = 0;
    double mean = 0, var = 0;
    for (int j = 0; j < 20000; j++) {
        double th = (j + 0.5) * M_PI, v = load_level(&l, th);
        assert_true(v >= -1 && v <= 1);
        same += v == load_level(&m, th);
        mean += v;
        var += v * v;
    }
    mean /= 20000, var /= 20000;
    assert_true(same < 5);
    assert_true(fabs(mean) < 0.02);           /* uniform on [-1, 1] */
    assert_true(fabs(var - 1.0 / 3.0) < 0.02);
}

static void test_check(void **state)
{
    (void)state;
    load_t l;
    load_default(&l);
    assert_int_equal(load_check(&l), 0);
    l.k = 0;
    assert_int_equal(load_check(&l), TD_EINVAL);
    load_default(&l);
    l.a = -1;
    assert_int_equal(load_check(&l), TD_EINVAL);
    load_default(&l);
    l.Mn = NAN;
    assert_int_equal(load_check(&l), TD_EINVAL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_square),
        cmocka_unit_test(test_stochastic),
        cmocka_unit_test(test_check),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
