/* The raw route's query (api/query.h: query_raw, query_raw_cursor): every
 * parameter's refusal names it; a cursor resumes exactly after its sample. */
#include <math.h>
#include <setjmp.h>
#include <stdio.h>
#include <stdarg.h>
#include <stddef.h>
#include <string.h>

#include <cmocka.h>

#include "api/query.h"
#include "common/err.h"

/* q from "k=v" pairs (NULL-terminated); the strings are the test's literals */
static query_t make(const char *const *kv)
{
    query_t q;
    memset(&q, 0, sizeof q);
    static char store[QUERY_MAX_ARGS][2][128];
    for (int i = 0; kv[i]; i++) {
        const char *eq = strchr(kv[i], '=');
        size_t k = (size_t)(eq - kv[i]);
        memcpy(store[i][0], kv[i], k);
        store[i][0][k] = '\0';
        strcpy(store[i][1], eq + 1);
        assert_true(query_add(&q, store[i][0], store[i][1]));
    }
    return q;
}

static void refused(const char *const *kv, const char *why_has)
{
    query_t q = make(kv);
    api_raw_req_t r;
    char why[256] = "";
    assert_int_equal(query_raw(&q, &r, why, sizeof why), TD_EINVAL);
    if (!strstr(why, why_has))
        fail_msg("'%s' lacks '%s'", why, why_has);
}

static void test_defaults(void **state)
{
    (void)state;
    query_t q = make((const char *const[]){"channel=housing_torque_Nm", "from=1700000000",
                                           "to=1700000001.5", NULL});
    api_raw_req_t r;
    char why[256];
    assert_int_equal(query_raw(&q, &r, why, sizeof why), 0);
    assert_string_equal(r.channel, "housing_torque_Nm");
    assert_true(r.from == 1700000000.0 && r.to == 1700000001.5 && r.start == r.from);
    assert_int_equal(r.limit, RAW_DEFAULT_LIMIT);
    assert_false(r.csv);
    q = make((const char *const[]){"channel=x", "from=0", "to=7258118400", "limit=100000",
                                   "format=csv", NULL});
    assert_int_equal(query_raw(&q, &r, why, sizeof why), 0);
    assert_int_equal(r.limit, RAW_MAX_LIMIT);
    assert_true(r.csv);
    q = make((const char *const[]){"channel=x", "from=0", "to=1", "limit=1", "format=json", NULL});
    assert_int_equal(query_raw(&q, &r, why, sizeof why), 0);
    assert_int_equal(r.limit, 1);
    assert_false(r.csv);
}

static void test_refusals(void **state)
{
    (void)state;
    refused((const char *const[]){"from=1", "to=2", NULL}, "channel: required");
    refused((const char *const[]){"channel=", "from=1", "to=2", NULL}, "channel: required");
    refused((const char *const[]){"channel=a b", "from=1", "to=2", NULL},
            "channel: 'a b' is not a channel name");
    refused((const char *const[]){"channel=x", "to=2", NULL}, "from: required");
    refused((const char *const[]){"channel=x", "from=1", NULL}, "to: required");
    refused((const char *const[]){"channel=x", "from=nan", "to=2", NULL}, "from: must be a number");
    refused((const char *const[]){"channel=x", "from=0x10", "to=2", NULL}, "from: must be a number");
    refused((const char *const[]){"channel=x", "from=-1", "to=2", NULL}, "from: must be in [0, ");
    refused((const char *const[]){"channel=x", "from=1", "to=7258118401", NULL},
            "to: must be in [0, 7258118400]");
    refused((const char *const[]){"channel=x", "from=2", "to=1", NULL},
            "to: must be greater than from");
    refused((const char *const[]){"channel=x", "from=2", "to=2", NULL},
            "to: must be greater than from");
    refused((const char *const[]){"channel=x", "from=1", "to=2", "limit=0", NULL},
            "limit: must be an integer in [1, 100000]");
    refused((const char *const[]){"channel=x", "from=1", "to=2", "limit=100001", NULL},
            "limit: must be an integer in [1, 100000]");
    refused((const char *const[]){"channel=x", "from=1", "to=2", "limit=1.5", NULL}, "limit: ");
    refused((const char *const[]){"channel=x", "from=1", "to=2", "format=xml", NULL},
            "format: must be json or csv");
    refused((const char *const[]){"channel=x", "from=1", "to=2", "cursor=", NULL}, "cursor: not a");
    refused((const char *const[]){"channel=x", "from=1", "to=2", "cursor=1.5", NULL},
            "cursor: not a");
    refused((const char *const[]){"channel=x", "from=1", "to=2", "cursor=r13ff800000000000g", NULL},
            "cursor: not a");
    refused((const char *const[]){"channel=x", "from=1", "to=2", "cursor=r13FF0000000000000", NULL},
            "cursor: not a"); /* upper-case digits are not what query_raw_cursor writes */
    refused((const char *const[]){"channel=x", "from=1", "to=2", "cursor=r17ff0000000000000", NULL},
            "cursor: not a"); /* the bits of +inf */
    refused((const char *const[]){"channel=x", "from=1", "to=2", "cursor=r13ff00000000000000", NULL},
            "cursor: not a"); /* a digit too many */
}

static void test_cursor(void **state)
{
    (void)state;
    char c[RAW_CURSOR_SIZE];
    query_raw_cursor(1.0, c);
    assert_string_equal(c, "r13ff0000000000000");
    /* the next page starts at the next double after the cursor's t: the
     * sample at t is not repeated, the one right after is not skipped */
    const double ts[] = {1700000000.001, 1.5, 7258118399.999};
    for (size_t i = 0; i < sizeof ts / sizeof ts[0]; i++) {
        query_raw_cursor(ts[i], c);
        char from[64], to[64], cur[64];
        snprintf(from, sizeof from, "from=%.17g", floor(ts[i]));
        snprintf(to, sizeof to, "to=%.17g", floor(ts[i]) + 1);
        snprintf(cur, sizeof cur, "cursor=%s", c);
        query_t q = make((const char *const[]){"channel=x", from, to, cur, NULL});
        api_raw_req_t r;
        char why[256];
        assert_int_equal(query_raw(&q, &r, why, sizeof why), 0);
        assert_true(r.start > ts[i]);
        assert_true(nextafter(r.start, 0) == ts[i]);
    }
    /* a cursor of another range */
    query_raw_cursor(5.0, c);
    char cur[64];
    snprintf(cur, sizeof cur, "cursor=%s", c);
    refused((const char *const[]){"channel=x", "from=1", "to=2", cur, NULL},
            "cursor: points outside [from, to)");
    refused((const char *const[]){"channel=x", "from=6", "to=7", cur, NULL},
            "cursor: points outside [from, to)");
    /* its own t at from is inside; at to is not */
    refused((const char *const[]){"channel=x", "from=4", "to=5", cur, NULL},
            "cursor: points outside [from, to)");
    query_t q = make((const char *const[]){"channel=x", "from=5", "to=6", cur, NULL});
    api_raw_req_t r;
    char why[256];
    assert_int_equal(query_raw(&q, &r, why, sizeof why), 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_defaults),
        cmocka_unit_test(test_refusals),
        cmocka_unit_test(test_cursor),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
