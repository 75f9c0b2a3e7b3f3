/* JSON batches (ingest_json): the columnar form (t_i = t0 + i / rate_hz)
 * and the list of sample objects, nulls, unknown and ignored channels, and
 * the bad-input matrix: what the strict reader refuses (NaN, 1e999,
 * duplicate keys, invalid UTF-8, trailing data) and what the shapes refuse,
 * each with the JSON path. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>

#include "tests/unit/ingest_fixtures.h"

static chanmap_t *map;

static int setup(void **state)
{
    (void)state;
    map = fx_map();
    return map ? 0 : -1;
}

static int teardown(void **state)
{
    (void)state;
    chanmap_destroy(map);
    return 0;
}

#define JS_OK(text, o, b)         fx_ok(INGEST_JSON, map, (text), (o), (b))
#define JS_BAD(text, o, rc, want) fx_bad(INGEST_JSON, map, (text), (o), (rc), (want))

static void test_columnar(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r = JS_OK("{\"t0\": 1734000000, \"rate_hz\": 1000, \"channels\": {"
                              "\"shaft_in_torque_Nm\": [120.5, -1e-3, null, 7],"
                              "\"phi_mrad\": [20],"
                              "\"drive_speed_rpm\": [1, 2, \"x\"],"
                              "\"rig_status\": [true, null],"
                              "\"tool_speed_rpm\": []}}",
                              &o, &b);
    assert_int_equal(b.n, 4);
    /* channel by channel, in the document's order */
    assert_true(b.s[0].t == 1734000000.0 && b.s[0].v == 120.5 && b.s[0].ch == FX_SHAFT_IN);
    assert_true(b.s[1].t == 1734000000.0 + 1 / 1000.0 && b.s[1].v == -1e-3);
    assert_true(b.s[2].t == 1734000000.0 + 3 / 1000.0 && b.s[2].v == 7);
    assert_int_equal(b.s[2].where, 3);
    assert_int_equal(b.s[2].col, 0);
    assert_true(b.s[3].t == 1734000000.0 && b.s[3].v == 20 * 0.001 + -0.5 && b.s[3].col == 1);
    assert_int_equal(b.s[3].ch, FX_HOUSING_ANGLE);
    assert_int_equal(r.unknown, 3); /* "x" too: an unknown channel's values are not read */
    assert_int_equal(r.ignored, 1);
    assert_int_equal(r.n_unknown, 1);
    assert_string_equal(r.unknown_names[0], "drive_speed_rpm");
    assert_int_equal(r.lines, 4 + 1 + 3 + 2);
    assert_true(r.t_min == 1734000000.0 && r.t_max == 1734000000.003);
    /* keys in any order, t0 with a fraction, a slow rate */
    JS_OK("{\"channels\": {\"tool_speed_rpm\": [1, 2]}, \"rate_hz\": 0.5, \"t0\": 1733999990.5}",
          &o, &b);
    assert_true(b.s[0].t == 1733999990.5 && b.s[1].t == 1733999992.5);
    /* no channels at all */
    r = JS_OK("{\"t0\": 1734000000, \"rate_hz\": 1, \"channels\": {}}", &o, &b);
    assert_int_equal(r.samples, 0);
    ingest_batch_free(&b);
}

static void test_list(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r =
        JS_OK("[{\"t\": 1734000000.001, \"shaft_in_torque_Nm\": 120.5, "
              "\"housing_torque_Nm\": 410.2},"
              " {\"housing_torque_Nm\": null, \"t\": 1734000000.002, \"w_rad_s\": 0,"
              " \"note\": {\"a\": [1]}, \"rig_status\": \"ok\"},"
              " {\"t\": 1734000000.003}]",
              &o, &b);
    assert_int_equal(b.n, 3);
    assert_true(b.s[0].t == 1734000000.001 && b.s[0].v == 120.5 && b.s[0].ch == FX_SHAFT_IN);
    assert_true(b.s[1].v == 410.2 && b.s[1].ch == FX_HOUSING_TORQUE && b.s[1].col == 2);
    assert_true(b.s[2].t == 1734000000.002 && b.s[2].v == 0 && b.s[2].ch == FX_MOTOR_SPEED);
    assert_int_equal(b.s[2].where, 1);
    assert_int_equal(r.lines, 3);
    assert_int_equal(r.unknown, 1);
    assert_int_equal(r.ignored, 1);
    assert_string_equal(r.unknown_names[0], "note");
    r = JS_OK("[]", &o, &b);
    assert_int_equal(r.samples, 0);
    /* strict */
    o.strict = true;
    JS_BAD("[{\"t\": 1734000000, \"tool_speed_rpm\": 1, \"x y\": 2}]", &o, TD_EINVAL,
           "[0][\"x y\"]: unknown channel (strict: every channel must be mapped)");
    JS_BAD("{\"t0\": 1734000000, \"rate_hz\": 1, \"channels\": {\"drive_speed_rpm\": [1]}}", &o,
           TD_EINVAL, ".channels.drive_speed_rpm[0]: unknown channel (strict");
    ingest_batch_free(&b);
}

static void test_bad_input(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    static const struct {
        const char *text;
        int rc;
        const char *want;
    } cases[] = {
        /* what the strict reader refuses */
        {"", TD_EPARSE, "no JSON value: the text is empty"},
        {"[{\"t\": 1734000000, \"tool_speed_rpm\": NaN}]", TD_EPARSE,
         "[0].tool_speed_rpm: byte 37: expected a JSON value"},
        {"[{\"t\": 1734000000, \"tool_speed_rpm\": Infinity}]", TD_EPARSE,
         "[0].tool_speed_rpm: byte 37: expected a JSON value"},
        {"[{\"t\": 1734000000, \"tool_speed_rpm\": 1e999}]", TD_EPARSE,
         "[0].tool_speed_rpm: byte 37: number '1e999': out of range for a double"},
        {"{\"t0\": 1734000000, \"rate_hz\": 1, \"channels\": {\"x\": [NaN]}}", TD_EPARSE,
         ".channels.x[0]: byte 52: expected a JSON value, got 'N'"},
        {"[{\"t\": 1734000000, \"tool_speed_rpm\": 1, \"tool_speed_rpm\": 2}]", TD_EPARSE,
         "[0].tool_speed_rpm: given twice"},
        {"{\"t0\": 1, \"t0\": 1734000000, \"rate_hz\": 1, \"channels\": {}}", TD_EPARSE,
         ".t0: given twice"},
        {"[{\"t\": 1734000000, \"n\xC3\": 1}]", TD_EPARSE, "invalid UTF-8"},
        {"[{\"t\": 1734000000}] x", TD_EPARSE, "trailing data"},
        {"[{\"t\": 1734000000, \"tool_speed_rpm\": 1}", TD_EPARSE, "byte"}, /* truncated */
        {"{\"t0\": 1734000000, \"rate_hz\": 1, \"channels\": {\"x\": [1, 2", TD_EPARSE, "byte"},
        /* the shapes */
        {"42", TD_EINVAL,
         "expected an object {\"t0\", \"rate_hz\", \"channels\"} or an array of sample objects, "
         "got a number"},
        {"\"x\"", TD_EINVAL, "got a string"},
        {"[1]", TD_EINVAL, "[0]: expected a sample object {\"t\": <Unix s>, ...}, got a value"},
        {"[{\"t\": 1734000000}, []]", TD_EINVAL, "[1]: expected a sample object"},
        {"[{\"tool_speed_rpm\": 1}]", TD_EINVAL, "[0].t: missing (the time of the sample, Unix s)"},
        {"[{\"t\": \"1734000000\"}]", TD_EINVAL, "[0].t: expected a number (Unix s), got a string"},
        {"[{\"t\": 1900000000, \"tool_speed_rpm\": 1}]", TD_EINVAL,
         "[0].t: 1900000000 is 1.66e+08 s in the future (at most 60 s)"},
        {"[{\"t\": 0}]", TD_EINVAL, "[0].t: 0 is 1.73e+09 s in the past (at most 86400 s)"},
        {"[{\"t\": 1734000000, \"tool_speed_rpm\": \"1\"}]", TD_EINVAL,
         "[0].tool_speed_rpm: a string is not a number"},
        {"[{\"t\": 1734000000, \"tool_speed_rpm\": true}]", TD_EINVAL,
         "[0].tool_speed_rpm: a boolean is not a number"},
        {"[{\"t\": 1734000000, \"tool_speed_rpm\": [1]}]", TD_EINVAL,
         "[0].tool_speed_rpm: an array is not a number"},
        {"[{\"t\": 1734000000, \"tool_speed_rpm\": {}}]", TD_EINVAL, "an object is not a number"},
        {"[{\"t\": 1734000000, \"housing_torque_Nm\": 1e9}]", TD_EINVAL,
         "[0].housing_torque_Nm (t = 1734000000): 1000000000 is out of [-5000, 5000]"},
        {"[{\"t\": 1734000000, \"tool_speed_rpm\": 1e39}]", TD_EINVAL,
         "[0].tool_speed_rpm (t = 1734000000): 1e+39 is beyond the range the store keeps"},
        {"{\"t0\": 1734000000, \"rate_hz\": 1000, \"channels\": {\"T1\": [1, 2, 30]}}", TD_EINVAL,
         ".channels.T1[2] (t = 1734000000.002): 30 gives shaft_in_torque_Nm = 30000, out of "
         "[-20000, 20000]"},
        {"{\"t0\": 1734000000, \"rate_hz\": 1, \"channels\": {\"tool_speed_rpm\": [1, \"2\"]}}",
         TD_EINVAL, ".channels.tool_speed_rpm[1]: a string is not a number"},
        {"{\"t0\": 1734000000, \"rate_hz\": 1, \"channels\": {\"tool_speed_rpm\": 1}}", TD_EINVAL,
         ".channels.tool_speed_rpm: expected an array of values, got a value"},
        {"{\"t0\": 1734000000, \"rate_hz\": 1, \"channels\": [1]}", TD_EINVAL,
         ".channels: expected an object {\"<name>\": [values], ...}, got an array"},
        {"{\"t0\": 1734000000, \"rate_hz\": 1}", TD_EINVAL,
         ".channels: missing (the columnar form has t0, rate_hz and channels)"},
        {"{\"rate_hz\": 1, \"channels\": {}}", TD_EINVAL, ".t0: missing"},
        {"{\"t0\": 1734000000, \"channels\": {}}", TD_EINVAL, ".rate_hz: missing"},
        {"{\"t0\": 1734000000, \"rate_hz\": 1, \"channels\": {}, \"rate\": 5}", TD_EINVAL,
         ".rate: unknown key (the columnar form has t0, rate_hz and channels)"},
        {"{\"t0\": \"now\", \"rate_hz\": 1, \"channels\": {}}", TD_EINVAL,
         ".t0: expected a number (Unix s), got a string"},
        {"{\"t0\": 1734000000, \"rate_hz\": 0, \"channels\": {}}", TD_EINVAL,
         ".rate_hz: expected a number in (0, 1e+09] Hz"},
        {"{\"t0\": 1734000000, \"rate_hz\": -5, \"channels\": {}}", TD_EINVAL,
         ".rate_hz: expected a number in (0, 1e+09] Hz"},
        {"{\"t0\": 1734000000, \"rate_hz\": 2e9, \"channels\": {}}", TD_EINVAL,
         ".rate_hz: expected a number"},
        {"{\"t0\": 1734000000, \"rate_hz\": 1, \"channels\": {\"tool_speed_rpm\": [1, 2, 3, 4, 5, "
         "6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, "
         "29, 30, 31, 32, 33, 34, 35, 36, 37, 38, 39, 40, 41, 42, 43, 44, 45, 46, 47, 48, 49, 50, "
         "51, 52, 53, 54, 55, 56, 57, 58, 59, 60, 61, 62]}}",
         TD_EINVAL,
         ".channels.tool_speed_rpm[61]: t = 1734000061 is 61 s in the future (at most 60 s)"},
        /* the same channel at one time with different values: two rig names, or two objects */
        {"{\"t0\": 1734000000, \"rate_hz\": 1, \"channels\": {\"T1\": [0.001, 0.002], "
         "\"shaft_in_torque_Nm\": [1, 3]}}",
         TD_EINVAL,
         ".channels.shaft_in_torque_Nm[1]: shaft_in_torque_Nm at t = 1734000001 given twice with "
         "different values: 2 (at .channels.T1[1]) and 3"},
        {"[{\"t\": 1734000000, \"tool_speed_rpm\": 1}, {\"t\": 1734000001, \"tool_speed_rpm\": 1}, "
         "{\"t\": 1734000000, \"tool_speed_rpm\": 2}]",
         TD_EINVAL,
         "[2]: tool_speed_rpm at t = 1734000000 given twice with different values: 1 (at [0]) and "
         "2"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++)
        JS_BAD(cases[i].text, &o, cases[i].rc, cases[i].want);
    /* equal repeats are kept once */
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r = JS_OK("{\"t0\": 1734000000, \"rate_hz\": 1, \"channels\": {\"T1\": [0.001, "
                              "0.002], \"shaft_in_torque_Nm\": [1, 2]}}",
                              &o, &b);
    assert_int_equal(r.samples, 2);
    assert_int_equal(r.duplicates, 2);
    /* the limit */
    o.max_samples = 2;
    JS_BAD("[{\"t\": 1734000000, \"tool_speed_rpm\": 1, \"motor_speed_rpm\": 2}, {\"t\": "
           "1734000001, \"tool_speed_rpm\": 3}]",
           &o, TD_ETOOBIG, "the batch has more than 2 samples (the limit), at [1]");
    ingest_batch_free(&b);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_columnar),
        cmocka_unit_test(test_list),
        cmocka_unit_test(test_bad_input),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
