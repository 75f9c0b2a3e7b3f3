/* common/num.h: the strict decimal rule, accepted and refused forms. */
#include <float.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>

#include <cmocka.h>

#include "common/num.h"

static void test_accepted(void **state)
{
    (void)state;
    static const struct {
        const char *s;
        double v;
    } ok[] = {{"0", 0},       {"-1", -1},     {"+2.5", 2.5}, {"3.", 3},      {".5", 0.5},
              {"1e3", 1000},  {"1E-3", 1e-3}, {"-2.5e+2", -250},
              {"1.7976931348623157e308", DBL_MAX}};
    for (size_t i = 0; i < sizeof ok / sizeof ok[0]; i++) {
        double v = NAN;
        assert_true(num_decimal(ok[i].s, &v));
        assert_true(v == ok[i].v);
    }
}

static void test_refused(void **state)
{
    (void)state;
    static const char *const bad[] = {"",    "-",   "+",   ".",    "e3",  "1e",   "1e+",
                                      "0x10", "inf", "nan", "NaN",  " 1",  "1 ",   "1,5",
                                      "1.2.3", "--1", "1e999", "-1e999", "1f", "١", "4.9e-324"};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        double v = 42;
        if (num_decimal(bad[i], &v))
            fail_msg("'%s' accepted as %g", bad[i], v);
        assert_true(v == 42); /* untouched */
    }
    /* the smallest normal is fine; below it strtod reports ERANGE: refused */
    {
        double v;
        assert_true(num_decimal("2.2250738585072014e-308", &v) && v == DBL_MIN);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_accepted), cmocka_unit_test(test_refused)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
