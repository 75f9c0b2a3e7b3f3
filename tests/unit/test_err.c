/* Error-code names and messages. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <string.h>

#include <cmocka.h>

#include "model/err.h"

static void test_names(void **state)
{
    (void)state;
    assert_string_equal(td_err_name(TD_OK), "OK");
    assert_string_equal(td_err_name(TD_EINVAL), "EINVAL");
    assert_string_equal(td_strerror(TD_ENOMEM), "out of memory");
    assert_string_equal(td_strerror(TD_ENOCONV), "iteration did not converge");
    assert_string_equal(td_err_name(12345), "EUNKNOWN");
    assert_string_equal(td_strerror(-12345), "unknown error");
    /* every code is negative and distinct */
    const int codes[] = {TD_ENOMEM, TD_EINVAL, TD_EIO, TD_EPARSE, TD_ELAPACK, TD_ENOCONV, TD_ERANGE, TD_ENOTSUP};
    for (size_t i = 0; i < sizeof codes / sizeof codes[0]; i++) {
        assert_true(codes[i] < 0);
        for (size_t j = 0; j < i; j++)
            assert_int_not_equal(codes[i], codes[j]);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_names)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
