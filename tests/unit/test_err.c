/* Error-code names and messages. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <string.h>

#include <cmocka.h>

#include "common/err.h"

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
    const int codes[] = {
#define XX(c, st, name, msg) TD_##c,
        TD_ERRNO_MAP(XX)
#undef XX
    };
    for (size_t i = 0; i < sizeof codes / sizeof codes[0]; i++) {
        assert_true(codes[i] < 0);
        for (size_t j = 0; j < i; j++)
            assert_int_not_equal(codes[i], codes[j]);
    }
}

/* Each code maps to an HTTP status through the table, and only there. */
static void test_http_status(void **state)
{
    (void)state;
    assert_int_equal(td_http_status(0), 200);
    assert_int_equal(td_http_status(TD_EINVAL), 400);
    assert_int_equal(td_http_status(TD_EBUSY), 503);
    assert_int_equal(td_http_status(TD_ECONFLICT), 409);
    assert_int_equal(td_http_status(TD_ETOOBIG), 413);
    assert_int_equal(td_http_status(-12345), 500);
    assert_string_equal(td_http_code(TD_ESTALE), "precondition_failed");
    assert_string_equal(td_http_code(TD_EFULL), "insufficient_storage");
    assert_string_equal(td_http_code(-12345), "internal");
#define XX(c, st, name, msg) assert_true(st >= 400 && st <= 599 && name[0]);
    TD_ERRNO_MAP(XX)
#undef XX
}

static void test_why(void **state)
{
    (void)state;
    char buf[16];
    td_why(buf, sizeof buf, "%s: %d", "dt", 42);
    assert_string_equal(buf, "dt: 42");
    td_why(buf, 4, "%s", "truncated");
    assert_string_equal(buf, "tru");
    td_why(NULL, 10, "%s", "ignored"); /* no crash */
    td_why(buf, 0, "%s", "ignored");
    assert_string_equal(buf, "tru");
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_names), cmocka_unit_test(test_http_status),
                                       cmocka_unit_test(test_why)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
