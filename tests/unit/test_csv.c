/* CSV batches (ingest_csv): the header and its names (quoted, unknown,
 * ignored, repeated), rows with empty and quoted cells, CRLF and a byte
 * order mark, the map's limits, the bad-input matrix with line and column
 * in every message, and the CSV `torsion simulate` writes read back with
 * its extra column reported unknown and every value exact. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <unistd.h>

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

#define CSV_OK(text, o, b)         fx_ok(INGEST_CSV, map, (text), (o), (b))
#define CSV_BAD(text, o, rc, want) fx_bad(INGEST_CSV, map, (text), (o), (rc), (want))

static void test_rows(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r = CSV_OK("t,shaft_in_torque_Nm,housing_torque_Nm\n"
                               "1734000000.001,120.5,410.2\n"
                               "1734000000.002,-1e-3,\n"
                               "1734000000.003,,-4999.5\n",
                               &o, &b);
    assert_int_equal(r.lines, 4);
    assert_int_equal(b.n, 4);
    assert_true(b.s[0].t == 1734000000.001 && b.s[0].v == 120.5 && b.s[0].ch == FX_SHAFT_IN);
    assert_true(b.s[1].t == 1734000000.001 && b.s[1].v == 410.2 && b.s[1].ch == FX_HOUSING_TORQUE);
    assert_true(b.s[2].t == 1734000000.002 && b.s[2].v == -1e-3);
    assert_true(b.s[3].t == 1734000000.003 && b.s[3].v == -4999.5);
    assert_int_equal(b.s[0].where, 2);
    assert_int_equal(b.s[0].col, 1);
    assert_int_equal(b.s[1].col, 2);
    assert_int_equal(b.s[3].where, 4);
    assert_true(r.t_min == 1734000000.001 && r.t_max == 1734000000.003);
    /* quotes, blanks, CRLF, blank lines, a byte order mark, no final newline */
    r = CSV_OK("\xEF\xBB\xBF\"t\" , \"T1\",\"tool_speed_rpm\"\r\n"
               "\r\n"
               " 1734000000 , \"0.1205\" ,  7 \r\n"
               "   \r\n"
               "1734000001,\"\",\"8\"",
               &o, &b);
    assert_int_equal(b.n, 3);
    assert_true(b.s[0].v == 0.1205 * 1000 && b.s[0].ch == FX_SHAFT_IN);
    assert_true(b.s[1].v == 7 && b.s[2].v == 8 && b.s[2].t == 1734000001.0);
    assert_int_equal(b.s[2].where, 5);
    /* a header alone: no samples */
    r = CSV_OK("t,tool_speed_rpm\n", &o, &b);
    assert_int_equal(r.samples, 0);
    /* only t */
    r = CSV_OK("t\n1734000000\n1734000001\n", &o, &b);
    assert_int_equal(r.samples, 0);
    ingest_batch_free(&b);
}

static void test_header_names(void **state)
{
    (void)state;
    char why[256];
    chanmap_t *m = chanmap_create(fx_ours, FX_N_OURS, why, sizeof why);
    assert_non_null(m);
    assert_int_equal(chanmap_add(m, "Load, kN", "load_torque_Nm scale=1000", why, sizeof why), 0);
    assert_int_equal(chanmap_add(m, "say \"hi\"", "tool_speed_rpm", why, sizeof why), 0);
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r = fx_ok(INGEST_CSV, m,
                              "t,\"Load, kN\",\"say \"\"hi\"\"\",drive_speed_rpm,rig_status\n"
                              "1734000000,1.5,2,3,4\n"
                              "1734000001,,2,,\n",
                              &o, &b);
    assert_int_equal(b.n, 3);
    assert_true(b.s[0].ch == FX_LOAD_TORQUE && b.s[0].v == 1500);
    assert_true(b.s[1].ch == FX_TOOL_SPEED && b.s[1].v == 2);
    assert_int_equal(r.unknown, 2); /* drive_speed_rpm's value, rig_status's: m has no entry */
    assert_int_equal(r.n_unknown, 2);
    assert_string_equal(r.unknown_names[0], "drive_speed_rpm");
    assert_string_equal(r.unknown_names[1], "rig_status");
    assert_false(r.unknown_more);
    /* the cells of unknown and ignored columns are not read */
    r = fx_ok(INGEST_CSV, map, "t,drive_speed_rpm,rig_status\n1734000000,abc,NaN\n", &o, &b);
    assert_int_equal(r.unknown, 1);
    assert_int_equal(r.ignored, 1);
    assert_int_equal(r.samples, 0);
    /* strict: an unknown column refuses the batch at the header */
    o.strict = true;
    fx_bad(INGEST_CSV, m, "t,tool_speed_rpm,drive_speed_rpm\n", &o, TD_EINVAL,
           "line 1: column 3 (drive_speed_rpm): unknown channel (strict: every column must be "
           "mapped)");
    r = fx_ok(INGEST_CSV, map, "t,tool_speed_rpm,rig_status\n1734000000,1,2\n", &o, &b);
    assert_int_equal(r.ignored, 1);
    ingest_batch_free(&b);
    chanmap_destroy(m);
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
        /* the header */
        {"", TD_EPARSE, "no header row (expected t,<channel>,...)"},
        {"\n \r\n\n", TD_EPARSE, "no header row"},
        {"time,tool_speed_rpm\n", TD_EPARSE,
         "line 1: the first column must be t (Unix s), got 'time'"},
        {"tool_speed_rpm,t\n", TD_EPARSE,
         "the first column must be t (Unix s), got 'tool_speed_rpm'"},
        {"\n\nT,x\n", TD_EPARSE, "line 3: the first column must be t"},
        {"t,,tool_speed_rpm\n", TD_EPARSE, "line 1: column 2 has no name"},
        {"t,tool_speed_rpm,\n", TD_EPARSE, "line 1: column 3 has no name"},
        {"t,tool_speed_rpm,x,tool_speed_rpm\n", TD_EPARSE,
         "line 1: column 4 (tool_speed_rpm) repeats column 2"},
        {"t,\"a\",a\n", TD_EPARSE, "line 1: column 3 (a) repeats column 2"},
        {"t,\"tool_speed_rpm\n1,2\n", TD_EPARSE,
         "line 1: column 2: a quoted name must end with '\"'"},
        {"t,\"a\"b\n", TD_EPARSE, "line 1: column 2: a quoted name must end"},
        /* truncated and overlong rows */
        {"t,tool_speed_rpm,motor_speed_rpm\n1734000000,1,2\n1734000001,1\n", TD_EPARSE,
         "line 3: 2 cells, the header has 3"},
        {"t,tool_speed_rpm,motor_speed_rpm\n1734000000\n", TD_EPARSE,
         "line 2: 1 cells, the header has 3"},
        {"t,tool_speed_rpm\n1734000000,1,2\n", TD_EPARSE, "line 2: more cells than the header's 2"},
        {"t,tool_speed_rpm\n1734000000,1,\n", TD_EPARSE, "line 2: more cells than the header's 2"},
        {"t,tool_speed_rpm\n1734000000,\"1\n", TD_EPARSE,
         "line 2: column 2: a quoted cell must end with '\"' before ',' or the end of the line"},
        {"t,tool_speed_rpm\n1734000000,\"1\"2\n", TD_EPARSE,
         "line 2: column 2: a quoted cell must end"},
        /* the time */
        {"t,tool_speed_rpm\n,1\n", TD_EPARSE, "line 2: t is empty"},
        {"t,tool_speed_rpm\n2024-12-12T10:40:00Z,1\n", TD_EPARSE,
         "line 2: t: '2024-12-12T10:40:00Z' is not a number (Unix s)"},
        {"t,tool_speed_rpm\nNaN,1\n", TD_EINVAL, "line 2: t: NaN is not a finite number"},
        {"t,tool_speed_rpm\n1e999,1\n", TD_EINVAL,
         "line 2: t: 1e999 is beyond the range of a double"},
        {"t,tool_speed_rpm\n1900000000,1\n", TD_EINVAL,
         "line 2: t = 1900000000 is 1.66e+08 s in the future (at most 60 s)"},
        {"t,tool_speed_rpm\n1734000000,1\n0,1\n", TD_EINVAL,
         "line 3: t = 0 is 1.73e+09 s in the past (at most 86400 s)"},
        {"t,drive_speed_rpm\n1734000000000,1\n", TD_EINVAL,
         "line 2: t = 1734000000000 is 1.73e+12 s in the future"},
        /* wrong types and values */
        {"t,tool_speed_rpm\n1734000000,abc\n", TD_EPARSE,
         "line 2: column 2 (tool_speed_rpm): 'abc' is not a number"},
        {"t,tool_speed_rpm\n1734000000,1.2.3\n", TD_EPARSE,
         "line 2: column 2 (tool_speed_rpm): '1.2.3' is not a number"},
        {"t,tool_speed_rpm\n1734000000,true\n", TD_EPARSE, "'true' is not a number"},
        {"t,tool_speed_rpm\n1734000000,12i\n", TD_EPARSE, "'12i' is not a number"},
        {"t,tool_speed_rpm\n1734000000,NaN\n", TD_EINVAL,
         "line 2: column 2 (tool_speed_rpm): NaN is not a finite number"},
        {"t,tool_speed_rpm\n1734000000,nan\n", TD_EINVAL, "nan is not a finite number"},
        {"t,tool_speed_rpm\n1734000000,\"NaN\"\n", TD_EINVAL, "NaN is not a finite number"},
        {"t,tool_speed_rpm\n1734000000,-inf\n", TD_EINVAL, "-inf is not a finite number"},
        {"t,tool_speed_rpm\n1734000000,Infinity\n", TD_EINVAL, "Infinity is not a finite number"},
        {"t,tool_speed_rpm\n1734000000,1e999\n", TD_EINVAL,
         "line 2: column 2 (tool_speed_rpm): 1e999 is beyond the range of a double"},
        {"t,tool_speed_rpm\n1734000000,1e39\n", TD_EINVAL,
         "line 2: column 2 (tool_speed_rpm): 1e39 is beyond the range the store keeps (float32, "
         "+-3.4e+38)"},
        {"t,housing_torque_Nm\n1734000000,-5001\n", TD_EINVAL,
         "line 2: column 2 (housing_torque_Nm): -5001 is out of [-5000, 5000]"},
        {"t,x,T1\n1734000000,,21\n", TD_EINVAL,
         "line 2: column 3 (T1): 21 gives shaft_in_torque_Nm = 21000, out of [-20000, 20000]"},
        /* encoding */
        {"t,tool_speed_rpm\n1734000000,1\xC3\n", TD_EPARSE, "line 2: invalid UTF-8 at byte 13"},
        {"t,\xE2\x82\xAC\xFF\n", TD_EPARSE, "line 1: invalid UTF-8 at byte 6"},
        /* repeats */
        {"t,tool_speed_rpm\n1734000000,1\n1734000000,2\n", TD_EINVAL,
         "line 3, column 2 (tool_speed_rpm): tool_speed_rpm at t = 1734000000 given twice with "
         "different values: 1 (at line 2, column 2 (tool_speed_rpm)) and 2"},
        {"t,T1,shaft_in_torque_Nm\n1734000000,0.001,2\n", TD_EINVAL,
         "line 2, column 3 (shaft_in_torque_Nm): shaft_in_torque_Nm at t = 1734000000 given twice "
         "with different values: 1 (at line 2, column 2 (T1)) and 2"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++)
        CSV_BAD(cases[i].text, &o, cases[i].rc, cases[i].want);
    fx_bad_n(INGEST_CSV, map, "t,x\n1734000000,\0\n", 17, &o, TD_EPARSE,
             "line 2: a NUL byte at byte 12");
    /* too many columns */
    buf_t h = BUF_INIT;
    buf_puts(&h, "t");
    for (int i = 0; i < 1024; i++)
        buf_printf(&h, ",c%d", i);
    CSV_BAD(buf_str(&h), &o, TD_EPARSE, "line 1: more than 1024 columns");
    buf_reset(&h);
    /* equal repeats are kept once */
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r =
        CSV_OK("t,tool_speed_rpm\n1734000000,1\n1734000001,1\n1734000000,1\n", &o, &b);
    assert_int_equal(r.samples, 2);
    assert_int_equal(r.duplicates, 1);
    ingest_batch_free(&b);
}

static void test_limit(void **state)
{
    (void)state;
    ingest_opts_t o = fx_opts();
    o.max_samples = 3;
    ingest_batch_t b = INGEST_BATCH_INIT;
    CSV_OK("t,tool_speed_rpm,motor_speed_rpm\n1734000000,1,2\n1734000001,,3\n", &o, &b);
    assert_int_equal(b.n, 3);
    CSV_BAD("t,tool_speed_rpm,motor_speed_rpm\n1734000000,1,2\n1734000001,3,4\n", &o, TD_ETOOBIG,
            "the batch has more than 3 samples (the limit), at line 3, column 3 (motor_speed_rpm)");
    ingest_batch_free(&b);
}

/* Every prefix of a valid batch is accepted or refused with a line number. */
static void test_truncated_everywhere(void **state)
{
    (void)state;
    static const char text[] = "t,\"T1\",housing_torque_Nm,drive_speed_rpm\r\n"
                               "1734000000.001,0.1205,410.2,3\r\n"
                               "1734000000.002,\"-0.5\",,4\n";
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    int accepted = 0, refused = 0;
    for (size_t n = 0; n < sizeof text; n++) {
        char why[512] = "";
        ingest_batch_clear(&b);
        int rc = ingest_csv(map, text, n, &o, &b, NULL, why, sizeof why);
        if (rc == 0) {
            accepted++;
        } else {
            refused++;
            assert_true(rc == TD_EPARSE || rc == TD_EINVAL);
            assert_true(!strncmp(why, "line ", 5) ||
                        !strcmp(why, "no header row (expected t,<channel>,...)"));
            assert_int_equal(b.n, 0);
        }
    }
    assert_true(accepted > 20 && refused > 20);
    ingest_batch_free(&b);
}

/* The CSV of `torsion simulate` (plant time from 0, one column ours does
 * not know: drive_speed_rpm) reads back value for value. */
static void test_simulate_csv(void **state)
{
    (void)state;
    const char *torsion = getenv("TORSION") ? getenv("TORSION") : "build/torsion";
    if (access(torsion, X_OK) != 0) {
        print_message("test_simulate_csv: %s not built, skipped (make all builds it)\n", torsion);
        skip();
    }
    char cmd[512];
    snprintf(cmd, sizeof cmd, "%s simulate --duration 0.2 --rate 1000 2>/dev/null", torsion);
    FILE *f = popen(cmd, "r");
    assert_non_null(f);
    buf_t text = BUF_INIT;
    char chunk[4096];
    size_t n;
    while ((n = fread(chunk, 1, sizeof chunk, f)) > 0)
        buf_append(&text, chunk, n);
    assert_int_equal(pclose(f), 0);
    assert_int_equal(buf_error(&text), 0);
    char why[256];
    chanmap_t *m = chanmap_create(fx_ours, FX_N_OURS, why, sizeof why);
    assert_non_null(m);
    ingest_opts_t o = fx_opts();
    o.now = 0; /* plant time */
    o.max_past_s = 0;
    o.max_future_s = 1;
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r = fx_ok(INGEST_CSV, m, buf_str(&text), &o, &b);
    assert_int_equal(r.lines, 202);
    assert_int_equal(r.n_unknown, 1);
    assert_string_equal(r.unknown_names[0], "drive_speed_rpm");
    assert_int_equal(r.unknown, 201);
    assert_int_equal(r.samples, 201 * 10); /* 11 columns, one unknown */
    assert_int_equal(r.duplicates, 0);
    assert_true(r.t_min == 0 && r.t_max == 0.2);
    /* value for value against strtod of the same cells */
    char *copy = strdup(buf_str(&text));
    assert_non_null(copy);
    char *save = NULL, *line = strtok_r(copy, "\n", &save);
    char *hsave = NULL, *names[16];
    int ncol = 0;
    for (char *c = strtok_r(line, ",", &hsave); c && ncol < 16; c = strtok_r(NULL, ",", &hsave))
        names[ncol++] = c;
    assert_int_equal(ncol, 12);
    size_t k = 0;
    while ((line = strtok_r(NULL, "\n", &save))) {
        char *csave = NULL;
        double t = strtod(strtok_r(line, ",", &csave), NULL);
        for (int c = 1; c < ncol; c++) {
            double v = strtod(strtok_r(NULL, ",", &csave), NULL);
            int ch = chanmap_our_index(m, names[c]);
            if (ch < 0)
                continue;
            assert_true(k < b.n);
            assert_true(b.s[k].t == t);
            assert_int_equal(b.s[k].ch, ch);
            assert_true(b.s[k].v == v);
            k++;
        }
    }
    assert_int_equal(k, b.n);
    free(copy);
    buf_reset(&text);
    ingest_batch_free(&b);
    chanmap_destroy(m);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_rows),
        cmocka_unit_test(test_header_names),
        cmocka_unit_test(test_bad_input),
        cmocka_unit_test(test_limit),
        cmocka_unit_test(test_truncated_everywhere),
        cmocka_unit_test(test_simulate_csv),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
