/* What the three ingest parsers share (ingest/batch.c): the number reader
 * (grammar, exact rounding against strtod, NaN/Inf and overflow told
 * apart), Content-Type and precision names, the options and their checks,
 * the dispatcher, the sample batch, and the search for repeated samples in
 * large batches in and out of time order. */
#include <float.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>

#include <cmocka.h>

#include "tests/unit/ingest_fixtures.h"

static void test_number_grammar(void **state)
{
    (void)state;
    static const struct {
        const char *s;
        int rc;
    } cases[] = {
        {"0", 0},
        {"-0", 0},
        {"+1", 0},
        {"1.", 0},
        {".5", 0},
        {"-.5", 0},
        {"1e5", 0},
        {"1E+5", 0},
        {"1e-5", 0},
        {"00012", 0},
        {"1.5e0003", 0},
        {"", TD_EPARSE},
        {"-", TD_EPARSE},
        {"+", TD_EPARSE},
        {".", TD_EPARSE},
        {"-.", TD_EPARSE},
        {"e5", TD_EPARSE},
        {"1e", TD_EPARSE},
        {"1e+", TD_EPARSE},
        {"1.2.3", TD_EPARSE},
        {"1,5", TD_EPARSE},
        {" 1", TD_EPARSE},
        {"1 ", TD_EPARSE},
        {"0x10", TD_EPARSE},
        {"1_000", TD_EPARSE},
        {"--1", TD_EPARSE},
        {"1e5.5", TD_EPARSE},
        {"12i", TD_EPARSE},
        {"nanx", TD_EPARSE},
        {"in", TD_EPARSE},
        {"true", TD_EPARSE},
        {"nan", TD_EINVAL},
        {"NaN", TD_EINVAL},
        {"-nan", TD_EINVAL},
        {"inf", TD_EINVAL},
        {"+Inf", TD_EINVAL},
        {"-INFINITY", TD_EINVAL},
        {"infinity", TD_EINVAL},
        {"1e309", TD_ERANGE},
        {"-1e309", TD_ERANGE},
        {"1.8e308", TD_ERANGE},
        {"1e99999999999", TD_ERANGE},
        {"1.7976931348623157e308", 0},
        {"1e-99999999999", 0},
        {"4.9e-324", 0},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        double v = 12345;
        int rc = ingest_number(cases[i].s, strlen(cases[i].s), &v);
        if (rc != cases[i].rc)
            print_error("'%s': got %d, want %d\n", cases[i].s, rc, cases[i].rc);
        assert_int_equal(rc, cases[i].rc);
        if (rc == 0)
            assert_true(v == strtod(cases[i].s, NULL));
    }
    double v;
    assert_int_equal(ingest_number("1.7976931348623157e308", 22, &v), 0);
    assert_true(v == DBL_MAX);
    assert_int_equal(ingest_number("-0", 2, &v), 0);
    assert_true(v == 0 && signbit(v));
    /* a length, not a NUL: "12" of "125" */
    assert_int_equal(ingest_number("125", 2, &v), 0);
    assert_true(v == 12);
    /* 64 characters at most */
    char longnum[80];
    memset(longnum, '1', 64);
    longnum[64] = '\0';
    assert_int_equal(ingest_number(longnum, 64, &v), 0);
    assert_true(v == strtod(longnum, NULL));
    longnum[64] = '1';
    assert_int_equal(ingest_number(longnum, 65, &v), TD_EPARSE);
}

/* Correct rounding wherever the digits and exponent fall, fast path or not. */
static void test_number_exact(void **state)
{
    (void)state;
    unsigned long long x = 0x2545F4914F6CDD1Dull;
    for (int i = 0; i < 200000; i++) {
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        unsigned long long y = x * 0x2545F4914F6CDD1Dull;
        char s[80];
        int k = 0;
        if (y & 1)
            s[k++] = "-+"[(y >> 1) & 1];
        int digits = 1 + (int)((y >> 2) % 25), point = (int)((y >> 8) % (unsigned)(digits + 2));
        unsigned long long z = y;
        for (int d = 0; d < digits; d++) {
            if (d == point)
                s[k++] = '.';
            s[k++] = (char)('0' + z % 10);
            z = z / 10 + (z << 5);
        }
        if ((y >> 16) % 2)
            k += snprintf(s + k, sizeof s - (size_t)k, "e%d", (int)((y >> 20) % 700) - 350);
        s[k] = '\0';
        double v = 0, want = strtod(s, NULL);
        int rc = ingest_number(s, (size_t)k, &v);
        if (isinf(want)) {
            assert_int_equal(rc, TD_ERANGE);
            continue;
        }
        if (rc != 0 || v != want)
            print_error("'%s': rc %d, got %.17g, want %.17g\n", s, rc, v, want);
        assert_int_equal(rc, 0);
        assert_true(v == want);
    }
}

static void test_names(void **state)
{
    (void)state;
    char why[256];
    ingest_format_t f = INGEST_JSON;
    static const struct {
        const char *ct;
        ingest_format_t f;
    } ok[] = {
        {"text/plain", INGEST_LP},
        {"text/plain; charset=utf-8", INGEST_LP},
        {"Text/Plain;Charset=\"UTF-8\"", INGEST_LP},
        {"application/x-www-form-urlencoded", INGEST_LP}, /* curl --data-binary */
        {NULL, INGEST_LP},
        {"", INGEST_LP},
        {"text/csv", INGEST_CSV},
        {" text/csv ; header=present", INGEST_CSV},
        {"application/json", INGEST_JSON},
        {"application/json; charset=us-ascii", INGEST_JSON},
    };
    for (size_t i = 0; i < sizeof ok / sizeof ok[0]; i++) {
        f = (ingest_format_t)99;
        assert_int_equal(ingest_format_of(ok[i].ct, &f, why, sizeof why), 0);
        assert_int_equal(f, ok[i].f);
    }
    assert_int_equal(ingest_format_of("application/xml", &f, why, sizeof why), TD_EMEDIA);
    assert_string_equal(why, "Content-Type 'application/xml': expected text/plain (line protocol), "
                             "text/csv or application/json");
    assert_int_equal(ingest_format_of("text/csv; charset=latin1", &f, why, sizeof why), TD_EMEDIA);
    assert_string_equal(why, "Content-Type 'text/csv; charset=latin1': charset must be utf-8");
    assert_int_equal(ingest_format_of("application/jsonx", &f, why, sizeof why), TD_EMEDIA);
    assert_int_equal(td_http_status(TD_EMEDIA), 415);
    static const struct {
        const char *s;
        ingest_precision_t p;
    } precs[] = {{"ns", INGEST_NS}, {"n", INGEST_NS},  {"us", INGEST_US},
                 {"u", INGEST_US},  {"ms", INGEST_MS}, {"s", INGEST_S}};
    for (size_t i = 0; i < sizeof precs / sizeof precs[0]; i++) {
        ingest_precision_t p = (ingest_precision_t)99;
        assert_int_equal(ingest_precision_of(precs[i].s, &p, why, sizeof why), 0);
        assert_int_equal(p, precs[i].p);
    }
    ingest_precision_t p;
    assert_int_equal(ingest_precision_of("h", &p, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "precision: expected ns, us, ms or s, got 'h'");
    assert_int_equal(ingest_precision_of("NS", &p, why, sizeof why), TD_EINVAL);
    assert_int_equal(ingest_precision_of(NULL, &p, why, sizeof why), TD_EINVAL);
}

static void test_options(void **state)
{
    (void)state;
    ingest_opts_t o;
    ingest_opts_default(&o, 123.5);
    assert_true(o.now == 123.5 && o.max_future_s == INGEST_FUTURE_DEFAULT_S &&
                o.max_past_s == INGEST_PAST_DEFAULT_S);
    assert_int_equal(o.precision, INGEST_NS);
    assert_int_equal(o.max_samples, INGEST_MAX_SAMPLES_DEFAULT);
    assert_false(o.strict);
    assert_null(o.measurement);
    chanmap_t *map = fx_map();
    assert_non_null(map);
    static const char want[] = "ingest: options: now must be finite, max_future_s and max_past_s "
                               ">= 0, precision ns, us, ms or s";
    for (int f = INGEST_LP; f <= INGEST_JSON; f++) {
        ingest_opts_t bad = fx_opts();
        bad.now = NAN;
        fx_bad((ingest_format_t)f, map, "t", &bad, TD_EINVAL, want);
        bad = fx_opts();
        bad.max_future_s = -1;
        fx_bad((ingest_format_t)f, map, "t", &bad, TD_EINVAL, want);
        bad = fx_opts();
        bad.max_past_s = NAN;
        fx_bad((ingest_format_t)f, map, "t", &bad, TD_EINVAL, want);
        bad = fx_opts();
        bad.precision = (ingest_precision_t)7;
        fx_bad((ingest_format_t)f, map, "t", &bad, TD_EINVAL, want);
    }
    /* the dispatcher and missing arguments */
    ingest_batch_t b = INGEST_BATCH_INIT;
    char why[256];
    o = fx_opts();
    assert_int_equal(ingest_parse((ingest_format_t)5, map, "", 0, &o, &b, NULL, why, sizeof why),
                     TD_EINVAL);
    assert_string_equal(why, "ingest: unknown format 5");
    assert_int_equal(ingest_lp(NULL, "", 0, &o, &b, NULL, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "ingest: no map, options or batch");
    assert_int_equal(ingest_csv(map, "", 0, NULL, &b, NULL, why, sizeof why), TD_EINVAL);
    assert_int_equal(ingest_json(map, "", 0, &o, NULL, NULL, why, sizeof why), TD_EINVAL);
    assert_int_equal(ingest_lp(map, NULL, 5, &o, &b, NULL, why, sizeof why), TD_EINVAL);
    assert_int_equal(ingest_lp(map, NULL, 0, &o, &b, NULL, why, sizeof why), 0);
    /* no why buffer: the outcome alone */
    assert_int_equal(ingest_lp(map, "m x", 3, &o, &b, NULL, NULL, 0), TD_EPARSE);
    assert_int_equal(b.n, 0);
    ingest_batch_free(&b);
    chanmap_destroy(map);
}

/* The batch: appended to, cleared with its memory kept, freed. */
static void test_batch(void **state)
{
    (void)state;
    chanmap_t *map = fx_map();
    assert_non_null(map);
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    buf_t t = BUF_INIT;
    for (int i = 0; i < 3000; i++)
        buf_printf(&t, "m tool_speed_rpm=%d %lld\n", i, 1733990000000000000LL + i * 1000000LL);
    char why[256];
    assert_int_equal(ingest_lp(map, buf_str(&t), t.len, &o, &b, NULL, why, sizeof why), 0);
    assert_int_equal(b.n, 3000);
    assert_true(b.cap >= 3000);
    for (int i = 0; i < 3000; i++)
        assert_true(b.s[i].v == i && b.s[i].where == (uint32_t)i + 1);
    size_t cap = b.cap;
    ingest_sample_t *s = b.s;
    ingest_batch_clear(&b);
    assert_int_equal(b.n, 0);
    assert_int_equal(b.cap, cap);
    assert_ptr_equal(b.s, s);
    ingest_batch_clear(NULL);
    ingest_batch_free(NULL);
    ingest_batch_free(&b);
    assert_null(b.s);
    assert_int_equal(b.cap, 0);
    buf_reset(&t);
    chanmap_destroy(map);
}

/* Large batches: repeats found in time order (runs of equal t) and out of
 * it (a hash set), equal ones kept once, the first different one refused
 * with both lines named. */
static void test_repeats_large(void **state)
{
    (void)state;
    chanmap_t *map = fx_map();
    assert_non_null(map);
    ingest_opts_t o = fx_opts();
    ingest_batch_t b = INGEST_BATCH_INIT;
    ingest_report_t r;
    char why[512];
    enum { N = 5000, K = 1234 };
    for (int shuffled = 0; shuffled < 2; shuffled++) {
        for (int conflict = 0; conflict < 2; conflict++) {
            buf_t t = BUF_INIT;
            int line = 0, line_k = 0, line_conflict = 0;
            for (int i = 0; i < N; i++) {
                int k = shuffled ? (int)((long)i * 7919 % N) : i; /* 7919 is prime: a permutation */
                long long ns = 1733990000000000000LL + k * 1000000LL;
                buf_printf(&t, "m tool_speed_rpm=%d,motor_speed_rpm=1 %lld\n", k, ns);
                line++;
                if (k == K)
                    line_k = line;
                if (k % 10 == 0) { /* every tenth line again at once: in time order still */
                    buf_printf(&t, "m tool_speed_rpm=%d %lld\n", k, ns);
                    line++;
                }
                if (k == K && conflict) {
                    buf_printf(&t, "m tool_speed_rpm=77 %lld\n", ns);
                    line_conflict = ++line;
                }
            }
            int rc = ingest_lp(map, buf_str(&t), t.len, &o, &b, &r, why, sizeof why);
            if (!conflict) {
                assert_int_equal(rc, 0);
                assert_int_equal(r.samples, 2 * N);
                assert_int_equal(r.duplicates, N / 10);
                assert_int_equal(b.n, 2 * N);
                for (size_t i = 1; !shuffled && i < b.n; i++)
                    assert_true(b.s[i].t >= b.s[i - 1].t);
            } else {
                assert_int_equal(rc, TD_EINVAL);
                char want[160];
                snprintf(want, sizeof want,
                         "line %d: tool_speed_rpm at t = 1733990001.234 given twice with "
                         "different values: %d (at line %d) and 77",
                         line_conflict, K, line_k);
                if (strcmp(why, want))
                    print_error("got  '%s'\nwant '%s'\n", why, want);
                assert_string_equal(why, want);
                assert_int_equal(b.n, 0);
            }
            ingest_batch_clear(&b);
            buf_reset(&t);
        }
    }
    ingest_batch_free(&b);
    chanmap_destroy(map);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_number_grammar), cmocka_unit_test(test_number_exact),
        cmocka_unit_test(test_names),          cmocka_unit_test(test_options),
        cmocka_unit_test(test_batch),          cmocka_unit_test(test_repeats_large),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
