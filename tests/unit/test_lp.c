/* Line protocol (ingest_lp): InfluxDB 1.x syntax with its escapes, value
 * types and precisions, the values exact, the map's scale/offset/limits,
 * unknown and ignored fields, the caches (series and keys) never changing
 * an answer, and the bad-input matrix: each refusal names the line and the
 * field, and leaves the batch as it was. */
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

#define LP_OK(text, o, b)         fx_ok(INGEST_LP, map, (text), (o), (b))
#define LP_BAD(text, o, rc, want) fx_bad(INGEST_LP, map, (text), (o), (rc), (want))

static void test_issue_line(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r =
        LP_OK("torsion,rig=r1 shaft_in_torque_Nm=120.5,housing_torque_Nm=410.2 1734000000000000000",
              &o, &b);
    assert_int_equal(b.n, 2);
    assert_true(b.s[0].t == 1734000000.0 && b.s[1].t == 1734000000.0);
    assert_int_equal(b.s[0].ch, FX_SHAFT_IN);
    assert_true(b.s[0].v == 120.5);
    assert_int_equal(b.s[1].ch, FX_HOUSING_TORQUE);
    assert_true(b.s[1].v == 410.2);
    assert_int_equal(b.s[0].where, 1);
    assert_int_equal(b.s[0].col, 0);
    assert_int_equal(b.s[1].col, 1);
    assert_int_equal(r.lines, 1);
    assert_int_equal(r.samples, 2);
    assert_int_equal(r.unknown + r.ignored + r.duplicates + r.skipped, 0);
    assert_true(r.t_min == 1734000000.0 && r.t_max == 1734000000.0);
    ingest_batch_free(&b);
}

/* One instant in the four precisions; the fraction survives the ns form. */
static void test_precisions(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    static const struct {
        ingest_precision_t p;
        const char *stamp;
        double t;
    } cases[] = {
        {INGEST_NS, "1734000000123456789", 1734000000.123456789},
        {INGEST_NS, "1734000000123456000", 1734000000.123456},
        {INGEST_US, "1734000000123456", 1734000000.123456},
        {INGEST_MS, "1734000000123", 1734000000.123},
        {INGEST_S, "1734000000", 1734000000.0},
        {INGEST_S, "1734000001", 1734000001.0},
        {INGEST_MS, "1733999999999", 1733999999.999},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        o.precision = cases[i].p;
        char text[128];
        snprintf(text, sizeof text, "m tool_speed_rpm=1 %s\n", cases[i].stamp);
        LP_OK(text, &o, &b);
        assert_int_equal(b.n, 1);
        if (b.s[0].t != cases[i].t)
            print_error("%s: t = %.17g, want %.17g\n", cases[i].stamp, b.s[0].t, cases[i].t);
        assert_true(b.s[0].t == cases[i].t);
    }
    /* before 1970: negative stamps, as InfluxDB allows (here within a window around now) */
    o = fx_opts();
    o.now = -1.5;
    LP_OK("m tool_speed_rpm=1 -1500000000", &o, &b);
    assert_true(b.s[0].t == -1.5);
    /* a line without a time stamp gets now, whatever the precision */
    o = fx_opts();
    o.now = 1734000000.25;
    o.precision = INGEST_S;
    LP_OK("m tool_speed_rpm=1\nm tool_speed_rpm=1", &o, &b);
    assert_int_equal(b.n, 1); /* both lines at now: the same sample twice, kept once */
    assert_true(b.s[0].t == 1734000000.25);
    ingest_batch_free(&b);
}

/* Values as written, exactly: the fast reader against strtod. */
static void test_values_exact(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    o.max_past_s = INFINITY;
    ingest_batch_t b = INGEST_BATCH_INIT;
    static const char *const nums[] = {
        "120.5",
        "-1e-3",
        "0",
        "-0",
        "0.1",
        "1465.2334",
        "-0.000123",
        "1.5e-05",
        "3e+2",
        "1E3",
        ".5",
        "5.",
        "+7.25",
        "007",
        "123456789012345678",
        "1234567890123456789",
        "12345678901234567890",
        "0.1234567890123456789012",
        "9007199254740993",
        "1e22",
        "1e23",
        "1e-22",
        "1e-23",
        "4.9406564584124654e-324",
        "2.2250738585072014e-308",
        "3.4028234663852886e38",
        "-3.4028234663852886e38",
        "1e-400",
        "179.99999999999999999999",
    };
    for (size_t i = 0; i < sizeof nums / sizeof nums[0]; i++) {
        char text[160];
        snprintf(text, sizeof text, "m tool_speed_rpm=%s 1734000000000000000", nums[i]);
        LP_OK(text, &o, &b);
        double want = strtod(nums[i], NULL);
        /* (-0 comes out as 0: the map adds its offset, and -0 + 0 is 0) */
        if (b.n != 1 || b.s[0].v != want)
            print_error("%s: got %.17g, want %.17g\n", nums[i], b.s[0].v, want);
        assert_true(b.s[0].v == want);
    }
    /* random decimal forms of every length and exponent a DAQ writes */
    unsigned long long x = 88172645463325252ull;
    for (int i = 0; i < 20000; i++) {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        char num[64];
        int digits = 1 + (int)(x % 20), point = (int)((x >> 8) % (unsigned)(digits + 1));
        int k = 0;
        if ((x >> 16) & 1)
            num[k++] = '-';
        unsigned long long y = x;
        for (int d = 0; d < digits; d++) {
            if (d == point && d > 0)
                num[k++] = '.';
            num[k++] = (char)('0' + (y % 10));
            y = y / 10 ^ (y << 7);
        }
        if ((x >> 20) % 3 == 0)
            k += snprintf(num + k, sizeof num - (size_t)k, "e%d", (int)((x >> 24) % 48) - 30);
        num[k] = '\0';
        char text[160];
        snprintf(text, sizeof text, "m tool_speed_rpm=%s", num);
        LP_OK(text, &o, &b);
        double want = strtod(num, NULL);
        if (b.s[0].v != want)
            print_error("%s: got %.17g, want %.17g\n", num, b.s[0].v, want);
        assert_true(b.s[0].v == want);
    }
    ingest_batch_free(&b);
}

static void test_value_types(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r = LP_OK("m tool_speed_rpm=12i,motor_speed_rpm=-12i,load_torque_Nm=12u,"
                              "motor_torque_Nm=9223372036854775807i,stator_current_A=0u",
                              &o, &b);
    assert_int_equal(r.samples, 5);
    assert_true(b.s[0].v == 12 && b.s[1].v == -12 && b.s[2].v == 12);
    assert_true(b.s[3].v == 9223372036854775807.0 && b.s[4].v == 0);
    LP_OK("m tool_speed_rpm=18446744073709551615u,motor_speed_rpm=-9223372036854775808i", &o, &b);
    assert_true(b.s[0].v == 18446744073709551615.0 && b.s[1].v == -9223372036854775808.0);
    /* strings and booleans are values, but not numbers: fine for others' fields */
    r = LP_OK("m,rig=r1 note=\"a, b=\\\"c\\\" \\\\ d\",ok=true,estop=F,rig_status=\"run\","
              "tool_speed_rpm=3 1734000000000000000",
              &o, &b);
    assert_int_equal(r.samples, 1);
    assert_true(b.s[0].v == 3);
    assert_int_equal(b.s[0].col, 4);
    assert_int_equal(r.unknown, 3);
    assert_int_equal(r.ignored, 1);
    assert_int_equal(r.n_unknown, 3);
    assert_string_equal(r.unknown_names[0], "note");
    assert_string_equal(r.unknown_names[1], "ok");
    assert_string_equal(r.unknown_names[2], "estop");
    static const char *const bools[] = {"t", "T", "true",  "True",  "TRUE",
                                        "f", "F", "false", "False", "FALSE"};
    for (size_t i = 0; i < 10; i++) {
        char text[64];
        snprintf(text, sizeof text, "m flag=%s", bools[i]);
        LP_OK(text, &o, &b);
        snprintf(text, sizeof text, "m tool_speed_rpm=%s", bools[i]);
        LP_BAD(text, &o, TD_EINVAL, "line 1: field tool_speed_rpm: the boolean ");
    }
    LP_BAD("m shaft_in_torque_Nm=\"abc\"", &o, TD_EINVAL,
           "line 1: field shaft_in_torque_Nm: the string \"abc\" is not a number");
    LP_BAD("m tool_speed_rpm=-12u", &o, TD_EPARSE,
           "line 1: field tool_speed_rpm: '-12u' is not a value");
    LP_BAD("m tool_speed_rpm=1.5i", &o, TD_EPARSE, "'1.5i' is not a value");
    LP_BAD("m tool_speed_rpm=i", &o, TD_EPARSE, "'i' is not a value");
    LP_BAD("m tool_speed_rpm=9223372036854775808i", &o, TD_EINVAL,
           "line 1: field tool_speed_rpm: 9223372036854775808i is out of the range of a 64-bit "
           "integer");
    LP_BAD("m tool_speed_rpm=18446744073709551616u", &o, TD_EINVAL,
           "is out of the range of an unsigned 64-bit integer");
    LP_BAD("m other=yes", &o, TD_EPARSE,
           "line 1: field other: 'yes' is not a value (a number, 12i, 12u, true, false or a "
           "\"string\")");
    LP_BAD("m other=truee", &o, TD_EPARSE, "'truee' is not a value");
    LP_BAD("m tool_speed_rpm=1_000", &o, TD_EPARSE, "'1_000' is not a value");
    LP_BAD("m tool_speed_rpm=0x10", &o, TD_EPARSE, "'0x10' is not a value");
    ingest_batch_free(&b);
}

static void test_syntax_accepted(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    o.now = FX_NOW + 10;
    ingest_batch_t b = INGEST_BATCH_INIT;
    /* comments, blank lines, CRLF, blanks and tabs around and between sections */
    ingest_report_t r = LP_OK("# a comment\n"
                              "\n"
                              "   \t\n"
                              "  m,a=b  tool_speed_rpm=1 \t 1734000000000000000  \r\n"
                              "m\ttool_speed_rpm=2\t1734000001000000000\r\n"
                              "   # indented comment with = and , and \"\n"
                              "m tool_speed_rpm=3\r\n"
                              "\r\n",
                              &o, &b);
    assert_int_equal(r.lines, 8);
    assert_int_equal(b.n, 3);
    assert_true(b.s[0].v == 1 && b.s[0].where == 4 && b.s[0].t == 1734000000.0);
    assert_true(b.s[1].v == 2 && b.s[1].where == 5 && b.s[1].t == 1734000001.0);
    assert_true(b.s[2].v == 3 && b.s[2].where == 7 && b.s[2].t == FX_NOW + 10);
    assert_true(r.t_min == 1734000000.0 && r.t_max == FX_NOW + 10);
    /* nothing at all, or only comments: an empty batch */
    r = LP_OK("", &o, &b);
    assert_int_equal(r.samples, 0);
    assert_true(isnan(r.t_min) && isnan(r.t_max));
    r = LP_OK("# nothing\n\n", &o, &b);
    assert_int_equal(r.lines, 2);
    assert_int_equal(b.n, 0);
    /* the last line without a newline */
    LP_OK("m tool_speed_rpm=1 1734000000000000000\nm tool_speed_rpm=2 1734000001000000000", &o, &b);
    assert_int_equal(b.n, 2);
    ingest_batch_free(&b);
}

/* \, \= and "\ " in keys and tag values, \, and "\ " in measurements; any
 * other backslash stays. */
static void test_escapes(void **state)
{
    (void)state;
    char why[256];
    chanmap_t *m = chanmap_create(fx_ours, FX_N_OURS, why, sizeof why);
    assert_non_null(m);
    assert_int_equal(chanmap_add(m, "T 2", "shaft_out_torque_Nm", why, sizeof why), 0);
    assert_int_equal(chanmap_add(m, "a,b=c", "load_torque_Nm", why, sizeof why), 0);
    assert_int_equal(chanmap_add(m, "x\\y", "motor_torque_Nm", why, sizeof why), 0);
    ingest_opts_t o = fx_opts();
    o.now = FX_NOW + 1;
    o.measurement = "tor sion,x=y";
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r = fx_ok(INGEST_LP, m,
                              "tor\\ sion\\,x=y,tag\\ key=va\\,l\\=ue\\ x T\\ "
                              "2=1,a\\,b\\=c=2,x\\y=3 1734000000000000000\n"
                              "tor\\ sion\\,x=y T\\ 2=4\n"
                              "torsion T\\ 2=5\n",
                              &o, &b);
    assert_int_equal(b.n, 4);
    assert_int_equal(b.s[0].ch, FX_SHAFT_OUT);
    assert_true(b.s[0].v == 1);
    assert_int_equal(b.s[1].ch, FX_LOAD_TORQUE);
    assert_true(b.s[1].v == 2);
    assert_int_equal(b.s[2].ch, FX_MOTOR_TORQUE);
    assert_true(b.s[2].v == 3);
    assert_true(b.s[3].v == 4);
    assert_int_equal(r.skipped, 1);
    /* an unknown escaped key is listed unescaped */
    o = fx_opts();
    r = fx_ok(INGEST_LP, m, "m odd\\ key\\,1=1,tool_speed_rpm=2", &o, &b);
    assert_int_equal(r.n_unknown, 1);
    assert_string_equal(r.unknown_names[0], "odd key,1");
    /* an escaped blank does not end the key: "T\ 2" is not "T" */
    fx_bad(INGEST_LP, m, "m T\\ 2", &o, TD_EPARSE, "line 1: field T\\ 2 has no value");
    /* a backslash at the end of a line */
    fx_bad(INGEST_LP, m, "m tool_speed_rpm=1 1734000000000000000\\", &o, TD_EPARSE,
           "timestamp '1734000000000000000\\' is not an integer");
    fx_bad(INGEST_LP, m, "m a\\", &o, TD_EPARSE, "line 1: field a\\ has no value");
    fx_bad(INGEST_LP, m, "m\\", &o, TD_EPARSE, "line 1: no fields");
    ingest_batch_free(&b);
    chanmap_destroy(m);
}

static void test_map_applied(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    LP_OK("rig T1=0.1205,w_rad_s=153.93804002589985,phi_mrad=20,rig_status=1 1734000000000000000",
          &o, &b);
    assert_int_equal(b.n, 3);
    assert_int_equal(b.s[0].ch, FX_SHAFT_IN);
    assert_true(b.s[0].v == 0.1205 * 1000);
    assert_int_equal(b.s[1].ch, FX_MOTOR_SPEED);
    assert_true(fabs(b.s[1].v - 1470.0) < 1e-9);
    assert_int_equal(b.s[2].ch, FX_HOUSING_ANGLE);
    assert_true(fabs(b.s[2].v - (-0.48)) < 1e-15);
    /* limits, in our units, after scaling, inclusive */
    LP_OK("rig T1=20,T1_other=1 1734000000000000000", &o, &b);
    assert_true(b.s[0].v == 20000);
    LP_OK("rig housing_torque_Nm=-5000", &o, &b);
    LP_BAD("rig housing_torque_Nm=5000.001", &o, TD_EINVAL,
           "line 1: field housing_torque_Nm: 5000.001 is out of [-5000, 5000]");
    LP_BAD("rig tool_speed_rpm=1\nrig T1=-20.5 1734000000000000000", &o, TD_EINVAL,
           "line 2: field T1: -20.5 gives shaft_in_torque_Nm = -20500, out of [-20000, 20000]");
    /* beyond what the store keeps (float32), with no limit configured */
    LP_BAD("rig tool_speed_rpm=1e39", &o, TD_EINVAL,
           "line 1: field tool_speed_rpm: 1e39 is beyond the range the store keeps (float32, "
           "+-3.4e+38)");
    LP_BAD("rig tool_speed_rpm=1.7976931348623157e308", &o, TD_EINVAL,
           "1.7976931348623157e308 is beyond the range the store keeps");
    LP_BAD("rig w_rad_s=3.6e37", &o, TD_EINVAL,
           "line 1: field w_rad_s: 3.6e37 gives motor_speed_rpm = 3.43774677078494e+38, beyond "
           "the range the store keeps");
    LP_OK("rig tool_speed_rpm=3.4028234663852886e38", &o, &b);
    ingest_batch_free(&b);
}

static void test_unknown_fields(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    /* twenty unknown names on two lines: sixteen listed once each, the rest flagged */
    buf_t text = BUF_INIT;
    for (int line = 0; line < 2; line++) {
        buf_puts(&text, "m tool_speed_rpm=1");
        for (int i = 0; i < 20; i++)
            buf_printf(&text, ",u%02d=%d", i, i);
        buf_printf(&text, " %d000000000\n", 1734000000 + line);
    }
    ingest_report_t r = LP_OK(buf_str(&text), &o, &b);
    assert_int_equal(r.samples, 2);
    assert_int_equal(r.unknown, 40);
    assert_int_equal(r.n_unknown, INGEST_UNKNOWN_LIST);
    assert_true(r.unknown_more);
    for (int i = 0; i < INGEST_UNKNOWN_LIST; i++) {
        char want[16];
        snprintf(want, sizeof want, "u%02d", i);
        assert_string_equal(r.unknown_names[i], want);
    }
    /* a long unknown name is listed cut to CHANMAP_NAME_MAX bytes */
    char longkey[200];
    memset(longkey, 'k', 100);
    snprintf(longkey + 100, sizeof longkey - 100, "=1,tool_speed_rpm=2");
    char line[256];
    snprintf(line, sizeof line, "m %s", longkey);
    r = LP_OK(line, &o, &b);
    assert_int_equal(r.n_unknown, 1);
    assert_int_equal(strlen(r.unknown_names[0]), CHANMAP_NAME_MAX);
    /* strict: the first unknown field refuses the batch */
    o.strict = true;
    LP_BAD("m tool_speed_rpm=1\nm tool_speed_rpm=1,drive_speed_rpm=3", &o, TD_EINVAL,
           "line 2: field drive_speed_rpm: unknown channel (strict: every field must be mapped)");
    /* an ignored field is no unknown one, even when strict */
    r = LP_OK("m tool_speed_rpm=1,rig_status=3", &o, &b);
    assert_int_equal(r.ignored, 1);
    buf_reset(&text);
    ingest_batch_free(&b);
}

/* The key cache and the series cache must never change an answer. */
static void test_caches(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r = LP_OK("m T1=1,tool_speed_rpm=2 1734000000000000000\n"
                              "m tool_speed_rpm=3,T1=4 1734000001000000000\n" /* swapped */
                              "m T10=5,T1=6 1734000002000000000\n" /* T1 is a prefix of T10 */
                              "m T=7,T1=8 1734000003000000000\n"   /* and T of T1 */
                              "m,x=1 T1=9 1734000004000000000\n"   /* another series */
                              "m,x=1x T1=10 1734000005000000000\n" /* its prefix, extended */
                              "m,x=1 T1=11 1734000006000000000\n",
                              &o, &b);
    static const struct {
        int ch;
        double v;
    } want[] = {{FX_SHAFT_IN, 1000}, {FX_TOOL_SPEED, 2},   {FX_TOOL_SPEED, 3},
                {FX_SHAFT_IN, 4000}, {FX_SHAFT_IN, 6000},  {FX_SHAFT_IN, 8000},
                {FX_SHAFT_IN, 9000}, {FX_SHAFT_IN, 10000}, {FX_SHAFT_IN, 11000}};
    assert_int_equal(b.n, sizeof want / sizeof want[0]);
    for (size_t i = 0; i < b.n; i++) {
        assert_int_equal(b.s[i].ch, want[i].ch);
        assert_true(b.s[i].v == want[i].v);
    }
    assert_int_equal(r.unknown, 2);
    assert_int_equal(r.n_unknown, 2);
    /* a measurement filter with the series cache: the verdict follows the series */
    o.measurement = "torsion";
    r = LP_OK("torsion,rig=r1 tool_speed_rpm=1 1734000000000000000\n"
              "cpu,rig=r1 usage=5 1734000000000000000\n"
              "cpu,rig=r1 usage=6 1734000001000000000\n"
              "torsion,rig=r1 tool_speed_rpm=2 1734000001000000000\n"
              "torsion,rig=r1 tool_speed_rpm=3 1734000002000000000\n"
              "torsionx,rig=r1 tool_speed_rpm=4 1734000003000000000\n"
              "torsion tool_speed_rpm=5 1734000004000000000\n",
              &o, &b);
    assert_int_equal(b.n, 4);
    assert_true(b.s[0].v == 1 && b.s[1].v == 2 && b.s[2].v == 3 && b.s[3].v == 5);
    assert_int_equal(r.skipped, 3);
    assert_int_equal(r.unknown, 0); /* fields of skipped lines are not reported */
    /* a skipped line is still checked */
    LP_BAD("torsion tool_speed_rpm=1\ncpu usage=abc", &o, TD_EPARSE,
           "line 2: field usage: 'abc' is not a value");
    LP_BAD("torsion tool_speed_rpm=1\ncpu usage=1,usage=2", &o, TD_EPARSE,
           "line 2: field usage given twice");
    /* the same series, then a broken rest of line */
    o = fx_opts();
    LP_BAD("m,a=b tool_speed_rpm=1\nm,a=b ", &o, TD_EPARSE, "line 2: no fields");
    LP_BAD("m,a=b tool_speed_rpm=1\nm,a=b tool_speed_rpm", &o, TD_EPARSE,
           "line 2: field tool_speed_rpm has no value");
    LP_BAD("m,a=b tool_speed_rpm=1 1734000000000000000\nm,a=b tool_speed_rpm=", &o, TD_EPARSE,
           "line 2: field tool_speed_rpm: no value after '='");
    ingest_batch_free(&b);
}

/* Samples of one channel at one time: kept once when equal, refused when
 * not, in time order and out of it. */
static void test_repeats(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r = LP_OK("m tool_speed_rpm=1,motor_speed_rpm=5 1734000000000000000\n"
                              "m tool_speed_rpm=1 1734000000000000000\n"
                              "m tool_speed_rpm=2 1734000001000000000\n",
                              &o, &b);
    assert_int_equal(r.samples, 3);
    assert_int_equal(r.duplicates, 1);
    assert_true(b.s[0].v == 1 && b.s[1].v == 5 && b.s[2].v == 2);
    LP_BAD("m tool_speed_rpm=1 1734000000000000000\n"
           "m tool_speed_rpm=2 1734000000000000000\n",
           &o, TD_EINVAL,
           "line 2: tool_speed_rpm at t = 1734000000 given twice with different values: 1 (at "
           "line 1) and 2");
    /* out of order: line 3 repeats line 1 */
    r = LP_OK("m tool_speed_rpm=1 1734000005000000000\n"
              "m tool_speed_rpm=7 1734000001000000000\n"
              "m tool_speed_rpm=1 1734000005000000000\n",
              &o, &b);
    assert_int_equal(r.samples, 2);
    assert_int_equal(r.duplicates, 1);
    assert_true(b.s[0].v == 1 && b.s[1].v == 7);
    LP_BAD("m tool_speed_rpm=1 1734000005000000000\n"
           "m tool_speed_rpm=7 1734000001000000000\n"
           "m tool_speed_rpm=1.5 1734000005000000000\n",
           &o, TD_EINVAL, "line 3: tool_speed_rpm at t = 1734000005 given twice");
    /* two rig names onto one channel in one line */
    r = LP_OK("m T1=0.001,shaft_in_torque_Nm=1", &o, &b);
    assert_int_equal(r.samples, 1);
    assert_int_equal(r.duplicates, 1);
    LP_BAD("m T1=0.002,shaft_in_torque_Nm=1", &o, TD_EINVAL,
           "line 1: shaft_in_torque_Nm at t = 1734000000 given twice with different values: 2 "
           "(at line 1) and 1");
    /* the same key twice in one line is malformed, equal or not */
    LP_BAD("m tool_speed_rpm=1,tool_speed_rpm=1", &o, TD_EPARSE,
           "line 1: field tool_speed_rpm given twice");
    LP_BAD("m a=1,b=2,a=1", &o, TD_EPARSE, "line 1: field a given twice");
    LP_BAD("m rig_status=1,rig_status=2", &o, TD_EPARSE, "line 1: field rig_status given twice");
    /* many unknown keys in one line: the set grows and still finds repeats */
    buf_t t = BUF_INIT;
    buf_puts(&t, "m ");
    for (int i = 0; i < 500; i++)
        buf_printf(&t, "k%d=%d,", i, i);
    buf_puts(&t, "tool_speed_rpm=1\nm ");
    for (int i = 0; i < 500; i++)
        buf_printf(&t, "k%d=%d,", i, i);
    buf_puts(&t, "k250=3");
    LP_BAD(buf_str(&t), &o, TD_EPARSE, "line 2: field k250 given twice");
    buf_reset(&t);
    ingest_batch_free(&b);
}

static void test_time_window(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    LP_OK("m tool_speed_rpm=1 1734000060000000000", &o, &b); /* 60 s ahead: the most */
    LP_OK("m tool_speed_rpm=1 1733913600000000000", &o, &b); /* a day ago: the most */
    /* (1 ns more would round to the same double: 0.24 us apart at this epoch) */
    LP_BAD("m tool_speed_rpm=1 1734000060000001000", &o, TD_EINVAL,
           "line 1: timestamp 1734000060000001000 ns is 60 s in the future (at most 60 s)");
    LP_BAD("m tool_speed_rpm=1\nm tool_speed_rpm=1 1900000000000000000", &o, TD_EINVAL,
           "line 2: timestamp 1900000000000000000 ns is 1.66e+08 s in the future (at most 60 s)");
    LP_BAD("m tool_speed_rpm=1 0", &o, TD_EINVAL,
           "line 1: timestamp 0 ns is 1.73e+09 s in the past (at most 86400 s)");
    o.precision = INGEST_MS;
    LP_BAD("m tool_speed_rpm=1 1734000000000000000", &o, TD_EINVAL,
           "line 1: timestamp 1734000000000000000 ms is 1.73e+15 s in the future");
    /* lines of unknown fields only are checked too */
    o = fx_opts();
    LP_BAD("m drive_speed_rpm=1 1900000000000000000", &o, TD_EINVAL, "in the future");
    /* no window */
    o.max_future_s = o.max_past_s = INFINITY;
    LP_OK("m tool_speed_rpm=1 0\nm tool_speed_rpm=1 9223372036854775807", &o, &b);
    assert_true(b.s[0].t == 0 && b.s[1].t == 9223372036.854775807);
    ingest_batch_free(&b);
}

/* The bad-input matrix of the issue, for line protocol. */
static void test_bad_input(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    static const struct {
        const char *text;
        int rc;
        const char *want;
    } cases[] = {
        /* truncated lines */
        {"torsion", TD_EPARSE,
         "line 1: no fields (expected 'measurement[,tag=value...] field=value[,...] [timestamp]')"},
        {"torsion ", TD_EPARSE, "line 1: no fields"},
        {"torsion,", TD_EPARSE, "line 1: empty tag key"},
        {"torsion,rig", TD_EPARSE, "line 1: tag rig has no value (expected key=value)"},
        {"torsion,rig=", TD_EPARSE, "line 1: tag rig has an empty value"},
        {"torsion,rig=r1", TD_EPARSE, "line 1: no fields"},
        {"torsion,rig=r1 shaft_in_torque_Nm", TD_EPARSE,
         "line 1: field shaft_in_torque_Nm has no value (expected key=value)"},
        {"torsion,rig=r1 shaft_in_torque_Nm=", TD_EPARSE,
         "line 1: field shaft_in_torque_Nm: no value after '='"},
        {"torsion,rig=r1 shaft_in_torque_Nm=120.5,", TD_EPARSE, "line 1: empty field key"},
        {"torsion,rig=r1 shaft_in_torque_Nm=120.5,housing", TD_EPARSE,
         "line 1: field housing has no value"},
        {"torsion,rig=r1 note=\"unterminated", TD_EPARSE,
         "line 1: field note: the string has no closing '\"'"},
        {"torsion,rig=r1 note=\"a\\\"", TD_EPARSE, "field note: the string has no closing"},
        {"torsion,rig=r1 tool_speed_rpm=1 17340000", TD_EINVAL,
         "line 1: timestamp 17340000 ns is 1.73e+09 s in the past"},
        /* malformed */
        {",rig=r1 x=1", TD_EPARSE, "line 1: no measurement before ','"},
        {"m =1", TD_EPARSE, "line 1: empty field key"},
        {"m x=1,,y=2", TD_EPARSE, "line 1: empty field key"},
        {"m x==1", TD_EPARSE, "line 1: field x: '=1' is not a value"},
        {"m,a=b=c x=1", TD_EPARSE, "line 1: tag a: an '=' in a tag value must be escaped (\\=)"},
        {"m,=b x=1", TD_EPARSE, "line 1: empty tag key"},
        {"m x=1 1.5e18", TD_EPARSE, "line 1: timestamp '1.5e18' is not an integer"},
        {"m x=1 -", TD_EPARSE, "line 1: timestamp '-' is not an integer"},
        {"m x=1 +1734000000000000000", TD_EPARSE,
         "timestamp '+1734000000000000000' is not an integer"},
        {"m x=1 99999999999999999999", TD_EINVAL,
         "line 1: timestamp 99999999999999999999 is out of the range of a 64-bit integer"},
        {"m x=1 9223372036854775808", TD_EINVAL, "out of the range of a 64-bit integer"},
        {"m x=1 1734000000000000000 extra", TD_EPARSE,
         "line 1: unexpected 'extra' after the timestamp"},
        {"m x=\"s\"y", TD_EPARSE, "line 1: field x: unexpected 'y' after the string"},
        {"m x=1 y=2", TD_EPARSE, "line 1: timestamp 'y=2' is not an integer"},
        /* NaN, Inf, beyond a double */
        {"m tool_speed_rpm=NaN", TD_EINVAL,
         "line 1: field tool_speed_rpm: NaN is not a finite number"},
        {"m tool_speed_rpm=nan", TD_EINVAL, "nan is not a finite number"},
        {"m tool_speed_rpm=-Inf", TD_EINVAL, "-Inf is not a finite number"},
        {"m tool_speed_rpm=+infinity", TD_EINVAL, "+infinity is not a finite number"},
        {"m other=NaN", TD_EINVAL, "line 1: field other: NaN is not a finite number"},
        {"m tool_speed_rpm=1e999", TD_EINVAL,
         "line 1: field tool_speed_rpm: 1e999 is beyond the range of a double"},
        {"m tool_speed_rpm=-1.8e308", TD_EINVAL, "-1.8e308 is beyond the range of a double"},
        /* encoding */
        {"m tool_speed_rpm=1\nm note=\"\xC3\x28\"", TD_EPARSE, "line 2: invalid UTF-8 at byte 9"},
        {"m,rig=\xED\xA0\x80 x=1", TD_EPARSE, "line 1: invalid UTF-8 at byte 7"}, /* a surrogate */
        {"m,rig=\xC0\xAF x=1", TD_EPARSE, "line 1: invalid UTF-8 at byte 7"},     /* overlong */
        {"# \xFF in a comment\nm x=1", TD_EPARSE, "line 1: invalid UTF-8 at byte 3"},
        {"m x=1\n\nm x=\"\xF4\x90\x80\x80\"", TD_EPARSE,
         "line 3: invalid UTF-8 at byte 6"},                                     /* > U+10FFFF */
        {"m,rig=r1 x=1\xE2\x82", TD_EPARSE, "line 1: invalid UTF-8 at byte 13"}, /* cut */
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++)
        LP_BAD(cases[i].text, &o, cases[i].rc, cases[i].want);
    /* a NUL byte */
    fx_bad_n(INGEST_LP, map, "m x=1\nm,a\0=b x=1", 16, &o, TD_EPARSE,
             "line 2: a NUL byte at byte 4");
    /* valid UTF-8 in names and strings is fine */
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r =
        LP_OK("m,ort=M\xC3\xBCnchen \xE2\x82\xAC=1,note=\"\xF0\x9F\x98\x80\"", &o, &b);
    assert_int_equal(r.n_unknown, 2);
    assert_string_equal(r.unknown_names[0], "\xE2\x82\xAC");
    ingest_batch_free(&b);
}

/* Every prefix of a valid batch is accepted or refused with a line number,
 * never anything else. */
static void test_truncated_everywhere(void **state)
{
    (void)state;
    static const char text[] =
        "torsion,rig=r1 shaft_in_torque_Nm=120.5,housing_torque_Nm=410.2,note=\"a b\" "
        "1734000000000000000\r\n"
        "torsion,rig=r1 T1=0.12i,rig_status=true 1734000001000000000\n";
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    int accepted = 0, refused = 0;
    for (size_t n = 0; n <= sizeof text - 1; n++) {
        char why[512] = "";
        ingest_batch_clear(&b);
        int rc = ingest_lp(map, text, n, &o, &b, NULL, why, sizeof why);
        if (rc == 0) {
            accepted++;
        } else {
            refused++;
            assert_true(rc == TD_EPARSE || rc == TD_EINVAL);
            assert_true(!strncmp(why, "line 1: ", 8) || !strncmp(why, "line 2: ", 8));
            assert_int_equal(b.n, 0);
        }
    }
    /* T1=0.12i is no integer: the whole second line is refused, so only prefixes of line 1 pass */
    assert_true(accepted > 10 && refused > 50);
    ingest_batch_free(&b);
}

static void test_limit_and_append(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    o.max_samples = 5;
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r;
    char why[256];
    /* five samples: the limit, accepted; appended after what the batch held */
    assert_int_equal(ingest_lp(map, "m tool_speed_rpm=1", 18, &o, &b, &r, why, sizeof why), 0);
    const char *five = "m tool_speed_rpm=1,motor_speed_rpm=2,load_torque_Nm=3 1734000001000000000\n"
                       "m tool_speed_rpm=1,motor_speed_rpm=2 1734000002000000000\n";
    assert_int_equal(ingest_lp(map, five, strlen(five), &o, &b, &r, why, sizeof why), 0);
    assert_int_equal(r.samples, 5);
    assert_int_equal(b.n, 6);
    assert_true(b.s[0].t == FX_NOW && b.s[1].t == 1734000001.0);
    /* six: refused, the batch back to its six samples */
    const char *six =
        "m tool_speed_rpm=1,motor_speed_rpm=2,load_torque_Nm=3 1734000003000000000\n"
        "m tool_speed_rpm=1,motor_speed_rpm=2,stator_current_A=3 1734000004000000000\n";
    assert_int_equal(ingest_lp(map, six, strlen(six), &o, &b, &r, why, sizeof why), TD_ETOOBIG);
    assert_string_equal(why, "the batch has more than 5 samples (the limit), at line 2");
    assert_int_equal(b.n, 6);
    assert_int_equal(r.samples, 0);
    /* refused later than the limit: still nothing kept */
    o.max_samples = 0; /* no limit */
    const char *late = "m tool_speed_rpm=1 1734000010000000000\nm tool_speed_rpm=x";
    assert_int_equal(ingest_lp(map, late, strlen(late), &o, &b, &r, why, sizeof why), TD_EPARSE);
    assert_int_equal(b.n, 6);
    /* repeats across two calls are not looked for: each call is its own batch */
    assert_int_equal(ingest_lp(map, "m tool_speed_rpm=9", 18, &o, &b, &r, why, sizeof why), 0);
    assert_int_equal(b.n, 7);
    ingest_batch_free(&b);
    ingest_batch_free(&b); /* twice is fine */
    assert_null(b.s);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_issue_line),
        cmocka_unit_test(test_precisions),
        cmocka_unit_test(test_values_exact),
        cmocka_unit_test(test_value_types),
        cmocka_unit_test(test_syntax_accepted),
        cmocka_unit_test(test_escapes),
        cmocka_unit_test(test_map_applied),
        cmocka_unit_test(test_unknown_fields),
        cmocka_unit_test(test_caches),
        cmocka_unit_test(test_repeats),
        cmocka_unit_test(test_time_window),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_truncated_everywhere),
        cmocka_unit_test(test_limit_and_append),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
