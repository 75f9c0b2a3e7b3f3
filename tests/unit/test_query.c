/* Query strings of the HTTP API (api/query.h): the time syntaxes of the
 * history and events routes (Unix seconds, RFC 3339, relative to now)
 * against known instants, each refusal with its message, the events
 * route's parameters and orders, and the CSV download's file name. */
#include <limits.h>
#include <math.h>
#include <stdbool.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "api/query.h"
#include "common/err.h"

#define NOW 1797462000.0 /* 2026-12-16T23:00:00Z */

static double t_of(const char *s)
{
    double t = -1;
    char why[256] = "";
    int rc = query_parse_time("from", s, NOW, &t, why, sizeof why);
    if (rc)
        print_error("%s: %s\n", s, why);
    assert_int_equal(rc, 0);
    return t;
}

/* Instants worked out by hand (and by Python's datetime, see each line). */
static void test_time_forms(void **state)
{
    (void)state;
    /* Unix seconds, as before */
    assert_true(t_of("1797462000") == NOW);
    assert_true(t_of("1.797462e9") == 1797462000.0);
    assert_true(t_of("0") == 0.0);
    assert_true(t_of("1797462000.25") == NOW + 0.25);
    /* RFC 3339 */
    assert_true(t_of("1970-01-01T00:00:00Z") == 0.0);
    assert_true(t_of("2026-12-16T23:00:00Z") == NOW);
    assert_true(t_of("2026-12-16t23:00:00z") == NOW);
    assert_true(t_of("2026-12-16 23:00:00Z") == NOW);
    assert_true(t_of("2026-12-17T00:00:00+01:00") == NOW);
    assert_true(t_of("2026-12-16T17:30:00-05:30") == NOW);
    assert_true(t_of("2026-12-16T23:00:00.5Z") == NOW + 0.5);
    assert_true(fabs(t_of("2026-12-16T23:00:00.123456789Z") - (NOW + 0.123456789)) < 1e-6);
    assert_true(t_of("2024-02-29T12:00:00Z") == 1709208000.0); /* a leap day */
    assert_true(t_of("2000-02-29T00:00:00Z") == 951782400.0);  /* 400-year rule */
    assert_true(t_of("2199-12-31T23:59:59Z") == 7258118399.0);
    assert_true(t_of("2200-01-01T00:00:00Z") == HISTORY_T_MAX);
    /* relative */
    assert_true(t_of("now") == NOW);
    assert_true(t_of("now-1h") == NOW - 3600);
    assert_true(t_of("now-15m") == NOW - 900);
    assert_true(t_of("now-30s") == NOW - 30);
    assert_true(t_of("now-2d") == NOW - 172800);
    assert_true(t_of("now+1.5h") == NOW + 5400);
    assert_true(t_of("now-0s") == NOW);
}

static void refused(const char *s, const char *what)
{
    double t = 12345;
    char why[256] = "";
    int rc = query_parse_time("to", s, NOW, &t, why, sizeof why);
    if (rc != TD_EINVAL || !strstr(why, what))
        print_error("'%s': want '%s', got %d '%s'\n", s, what, rc, why);
    assert_int_equal(rc, TD_EINVAL);
    assert_non_null(strstr(why, what));
    assert_true(strncmp(why, "to: ", 4) == 0); /* names the parameter */
}

static void test_time_refusals(void **state)
{
    (void)state;
    refused("", "to: empty (want Unix seconds, an RFC 3339 time or now-1h)");
    refused("yesterday", "to: 'yesterday' is not a time (want Unix seconds, an RFC 3339 time");
    refused("0x10", "'0x10' is not a time");
    refused("inf", "'inf' is not a time");
    refused("1e999", "'1e999' is not a time");
    refused("-1", "to: must be in [0, 7258118400] (Unix seconds, 1970 to 2200), got -1");
    refused("1e100", "to: must be in [0, 7258118400]");
    /* RFC 3339, each part */
    refused("2026-1-16T23:00:00Z", "to: '2026-1-16T23:00:00Z' is not a date: want YYYY-MM-DD");
    refused("2026-13-16T23:00:00Z", "to: month 13 is not in 01..12");
    refused("2026-00-16T23:00:00Z", "to: month 00 is not in 01..12");
    refused("2026-02-29T00:00:00Z", "to: day 29 is not in 01..28 (2026-02)");
    refused("1900-02-29T00:00:00Z", "to: day 29 is not in 01..28 (1900-02)");
    refused("2026-04-31T00:00:00Z", "to: day 31 is not in 01..30");
    refused("2026-12-00T00:00:00Z", "to: day 00 is not in 01..31");
    refused("2026-12-16", "to: a date needs a time and an offset: 2026-12-16T00:00:00Z");
    refused("2026-12-16X23:00:00Z", "to: want 'T' between the date and the time, got 'X'");
    refused("2026-12-16T23:00Z", "to: the time must be HH:MM:SS");
    refused("2026-12-16T24:00:00Z", "to: 24:00:00 is not a time of day");
    refused("2026-12-16T23:60:00Z", "to: 23:60:00 is not a time of day");
    refused("2026-12-31T23:59:60Z", "no leap seconds");
    refused("2026-12-16T23:00:00.Z", "to: a fraction of a second needs 1 to 9 digits");
    refused("2026-12-16T23:00:00.1234567890Z", "to: a fraction of a second needs 1 to 9 digits");
    refused("2026-12-16T23:00:00", "to: the time needs an offset: Z (UTC) or +HH:MM");
    refused("2026-12-16T23:00:00 01:00", "write '+' as %2B in a URL");
    refused("2026-12-16T23:00:00+1:00", "to: the offset must be Z or +HH:MM");
    refused("2026-12-16T23:00:00+24:00", "to: the offset must be Z or +HH:MM");
    refused("2026-12-16T23:00:00+0100", "to: the offset must be Z or +HH:MM");
    refused("2026-12-16T23:00:00Zjunk", "to: unexpected 'junk' after the time");
    refused("1969-12-31T23:59:59Z", "to: must be in [0, 7258118400]");
    refused("2200-01-01T00:00:01Z", "to: must be in [0, 7258118400]");
    /* relative */
    refused("now 1h", "to: a blank after 'now': write '+' as %2B in a URL");
    refused("nowish", "to: want now, now-N[smhd] or now+N[smhd], got 'nowish'");
    refused("now-", "to: want an amount after 'now-', as in now-15m");
    refused("now-h", "to: want an amount after 'now-'");
    refused("now-.5h", "to: want an amount after 'now-'");
    refused("now-1.2.3h", "to: want an amount after 'now-'");
    refused("now-1", "to: the unit after 1 must be one of s, m, h, d, got ''");
    refused("now-1w", "to: the unit after 1 must be one of s, m, h, d, got 'w'");
    refused("now-1hh", "got 'hh'");
    refused("now-1e3s", "got 'e3s'");
    refused("now-100000d", "to: must be in [0, 7258118400]");
}

static void build(query_t *q, const char *const *kv)
{
    memset(q, 0, sizeof *q);
    q->now = NOW;
    for (int i = 0; kv[i]; i += 2)
        assert_true(query_add(q, kv[i], kv[i + 1]));
}

static void test_history_times(void **state)
{
    (void)state;
    query_t q;
    const char *kv[] = {"channels", "a,b", "from", "now-1h", "to", "2026-12-16T23:00:00Z", NULL};
    build(&q, kv);
    api_history_req_t h;
    char *names = NULL, why[256] = "";
    assert_int_equal(query_history(&q, &h, &names, why, sizeof why), 0);
    assert_true(h.from == NOW - 3600 && h.to == NOW);
    assert_int_equal(h.n_channels, 2);
    free(names);
    const char *bad[] = {"channels", "a", "from", "now", "to", "now-1h", NULL};
    build(&q, bad);
    assert_int_equal(query_history(&q, &h, &names, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "to: must be greater than from");
    free(names);
    const char *missing[] = {"channels", "a", "to", "now", NULL};
    build(&q, missing);
    assert_int_equal(query_history(&q, &h, &names, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "from: required (Unix seconds, an RFC 3339 time or now-1h)");
    free(names);
    /* q.now 0: the wall clock, which is after 2020 and before 2200 */
    const char *wall[] = {"channels", "a", "from", "2020-01-01T00:00:00Z", "to", "now", NULL};
    build(&q, wall);
    q.now = 0;
    assert_int_equal(query_history(&q, &h, &names, why, sizeof why), 0);
    assert_true(h.to > 1577836800.0 && h.to < HISTORY_T_MAX);
    free(names);
}

/* The cm history routes: from and to as /api/v1/history reads them, points
 * with its default and bounds, the name parameter. */
static void test_cm_history(void **state)
{
    (void)state;
    query_t q;
    api_cm_history_req_t h;
    char why[256] = "";
    const char *kv[] = {"from", "now-1d", "to", "2026-12-16T23:00:00Z", "section", "shaft_in", NULL};
    build(&q, kv);
    assert_int_equal(query_cm_history(&q, "section", &h, why, sizeof why), 0);
    assert_true(h.from == NOW - 86400 && h.to == NOW);
    assert_int_equal(h.points, HISTORY_DEFAULT_POINTS);
    assert_string_equal(h.name, "shaft_in");
    const char *pts[] = {"from", "1765926000", "to", "1765929600", "points", "10000", NULL};
    build(&q, pts);
    assert_int_equal(query_cm_history(&q, "channel", &h, why, sizeof why), 0);
    assert_int_equal(h.points, 10000);
    assert_null(h.name);
    assert_true(h.from == 1765926000.0 && h.to == 1765929600.0);
    const char *many[] = {"from", "1765926000", "to", "1765929600", "points", "10001", NULL};
    build(&q, many);
    assert_int_equal(query_cm_history(&q, "channel", &h, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "points: must be an integer in [1, 10000]");
    const char *zero[] = {"from", "1765926000", "to", "1765929600", "points", "0", NULL};
    build(&q, zero);
    assert_int_equal(query_cm_history(&q, "channel", &h, why, sizeof why), TD_EINVAL);
    const char *order[] = {"from", "now", "to", "now-1h", NULL};
    build(&q, order);
    assert_int_equal(query_cm_history(&q, "channel", &h, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "to: must be greater than from");
    const char *nofrom[] = {"to", "now", NULL};
    build(&q, nofrom);
    assert_int_equal(query_cm_history(&q, "channel", &h, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "from: required (Unix seconds, an RFC 3339 time or now-1h)");
    const char *badto[] = {"from", "now-1h", "to", "2026-02-30T00:00:00Z", NULL};
    build(&q, badto);
    assert_int_equal(query_cm_history(&q, "channel", &h, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "to: "));
    const char *empty[] = {"from", "now-1h", "to", "now", "channel", "", NULL};
    build(&q, empty);
    assert_int_equal(query_cm_history(&q, "channel", &h, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "channel: empty");
}

static void test_history_filename(void **state)
{
    (void)state;
    api_history_req_t h = {.from = NOW, .to = NOW + 3600.9};
    char name[96];
    query_history_filename(&h, name, sizeof name);
    assert_string_equal(name, "torsiond-history-20261216T230000Z-20261217T000000Z.csv");
    h.from = 0;
    query_history_filename(&h, name, sizeof name);
    assert_string_equal(name, "torsiond-history-19700101T000000Z-20261217T000000Z.csv");
}

static int events_of(const char *const *kv, api_events_req_t *e, char *why, size_t why_len)
{
    query_t q;
    build(&q, kv);
    char *kinds = NULL;
    int rc = query_events(&q, e, &kinds, why, why_len);
    free(kinds); /* e->kinds are not read after this */
    return rc;
}

static void test_events(void **state)
{
    (void)state;
    api_events_req_t e;
    char why[256] = "";
    /* nothing given: newest first, every kind, all times */
    const char *none[] = {NULL};
    assert_int_equal(events_of(none, &e, why, sizeof why), 0);
    assert_true(e.newest_first);
    assert_int_equal(e.limit, LIST_DEFAULT_LIMIT);
    assert_int_equal(e.after, 0);
    assert_int_equal(e.before, 0);
    assert_int_equal(e.n_kinds, 0);
    assert_true(isinf(e.from) && e.from < 0 && isinf(e.to) && e.to > 0);
    /* after alone: the id cursor of old clients, oldest first */
    const char *after[] = {"after", "41", "limit", "7", NULL};
    assert_int_equal(events_of(after, &e, why, sizeof why), 0);
    assert_false(e.newest_first);
    assert_int_equal(e.after, 41);
    assert_int_equal(e.limit, 7);
    /* before pages newest first, also with after as a floor */
    const char *before[] = {"after", "10", "before", "50", NULL};
    assert_int_equal(events_of(before, &e, why, sizeof why), 0);
    assert_true(e.newest_first);
    assert_int_equal(e.after, 10);
    assert_int_equal(e.before, 50);
    /* order overrides */
    const char *asc[] = {"before", "50", "order", "asc", NULL};
    assert_int_equal(events_of(asc, &e, why, sizeof why), 0);
    assert_false(e.newest_first);
    const char *desc[] = {"after", "5", "order", "desc", NULL};
    assert_int_equal(events_of(desc, &e, why, sizeof why), 0);
    assert_true(e.newest_first);
    /* kinds and times */
    query_t q;
    const char *kv[] = {"kind", "alarm.raise,alarm.clear,storage", "from", "now-1d", "to",
                        "2026-12-16T23:00:00Z", NULL};
    build(&q, kv);
    char *kinds = NULL;
    assert_int_equal(query_events(&q, &e, &kinds, why, sizeof why), 0);
    assert_int_equal(e.n_kinds, 3);
    assert_string_equal(e.kinds[0], "alarm.raise");
    assert_string_equal(e.kinds[1], "alarm.clear");
    assert_string_equal(e.kinds[2], "storage");
    assert_true(e.from == NOW - 86400 && e.to == NOW);
    free(kinds);
    const char *one[] = {"kind", "start", NULL};
    build(&q, one);
    assert_int_equal(query_events(&q, &e, &kinds, why, sizeof why), 0);
    assert_int_equal(e.n_kinds, 1);
    assert_string_equal(e.kinds[0], "start");
    free(kinds);
    const char *eight[] = {"kind", "a,b,c,d,e,f,g,h", NULL};
    assert_int_equal(events_of(eight, &e, why, sizeof why), 0);
    assert_int_equal(e.n_kinds, 8);
}

static void test_events_refusals(void **state)
{
    (void)state;
    static const struct {
        const char *kv[5], *what;
    } bad[] = {
        {{"after", "-1", NULL}, "after: must be an integer >= 0 (an id)"},
        {{"before", "0", NULL}, "before: must be an integer >= 1 (an id)"},
        {{"before", "x", NULL}, "before: must be an integer >= 1 (an id)"},
        {{"after", "5", "before", "6"}, "before: must be greater than after + 1 (no id lies between them)"},
        {{"limit", "0", NULL}, "limit: must be an integer in [1, 1000]"},
        {{"limit", "1001", NULL}, "limit: must be an integer in [1, 1000]"},
        {{"order", "newest", NULL}, "order: must be asc (oldest first) or desc (newest first)"},
        {{"kind", "", NULL}, "kind: '' is not an event kind (letters, digits, _ . -)"},
        {{"kind", "a,", NULL}, "kind: '' is not an event kind (letters, digits, _ . -)"},
        {{"kind", "a;b", NULL}, "kind: 'a;b' is not an event kind (letters, digits, _ . -)"},
        {{"kind", "a,b,c,d,e,f,g,h,i", NULL}, "kind: at most 8 kinds"},
        {{"from", "soon", NULL}, "from: 'soon' is not a time"},
        {{"to", "2026-12-16T25:00:00Z", NULL}, "to: 25:00:00 is not a time of day"},
        {{"from", "now", "to", "now"}, "to: must be greater than from"},
        {{"from", "now", "to", "now-1m"}, "to: must be greater than from"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        const char *kv[5] = {bad[i].kv[0], bad[i].kv[1], bad[i].kv[2], bad[i].kv[3], NULL};
        api_events_req_t e;
        char why[256] = "";
        int rc = events_of(kv, &e, why, sizeof why);
        bool starts = strncmp(why, bad[i].what, strlen(bad[i].what)) == 0;
        if (rc != TD_EINVAL || !starts)
            print_error("#%zu: want '%s...', got %d '%s'\n", i, bad[i].what, rc, why);
        assert_int_equal(rc, TD_EINVAL);
        assert_true(starts);
    }
}

/* query_parse_long: a strict decimal integer in [lo, hi] into *out. */
static void test_parse_long(void **state)
{
    (void)state;
    long v = -7;
    assert_true(query_parse_long("0", 0, 10, &v));
    assert_int_equal(v, 0);
    assert_true(query_parse_long("42", 1, 1000, &v));
    assert_int_equal(v, 42);
    assert_true(query_parse_long("-15", -20, 0, &v));
    assert_int_equal(v, -15);
    assert_true(query_parse_long("1000", 1, 1000, &v)); /* both bounds inclusive */
    assert_int_equal(v, 1000);
    assert_true(query_parse_long("1", 1, 1000, &v));
    assert_int_equal(v, 1);
    assert_true(query_parse_long("9223372036854775807", 0, LONG_MAX, &v));
    assert_true(v == LONG_MAX);
    assert_true(query_parse_long("-9223372036854775808", LONG_MIN, 0, &v));
    assert_true(v == LONG_MIN);
    static const char *const bad[] = {
        "",      /* empty */
        " 5",    /* blanks */
        "5 ",    "\t5", "+5", /* no '+' */
        "0x10",  /* no hex */
        "5x",    "12abc", "1.0", "1e3", "5.", /* trailing junk */
        "-",     "--5", "-+5", "- 5",
        "abc",   "nan", "inf",
        "9223372036854775808",  /* overflow */
        "-9223372036854775809", /* underflow */
        "99999999999999999999999",
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        v = -7;
        if (query_parse_long(bad[i], LONG_MIN, LONG_MAX, &v))
            print_error("'%s' accepted as %ld\n", bad[i], v);
        assert_false(query_parse_long(bad[i], LONG_MIN, LONG_MAX, &v));
    }
    assert_false(query_parse_long(NULL, 0, 10, &v));
    /* out of range */
    assert_false(query_parse_long("0", 1, 1000, &v));
    assert_false(query_parse_long("1001", 1, 1000, &v));
    assert_false(query_parse_long("-1", 0, LONG_MAX, &v));
    assert_false(query_parse_long("11", 0, 10, &v));
}

/* query_parse_number: a finite decimal number into *out; no hex, inf, nan,
 * blanks or trailing junk, and nothing that overflows a double. */
static void test_parse_number(void **state)
{
    (void)state;
    double v = -7;
    assert_true(query_parse_number("1700000000.5", &v));
    assert_true(v == 1700000000.5);
    assert_true(query_parse_number("1.7e9", &v));
    assert_true(v == 1.7e9);
    assert_true(query_parse_number("1.7E9", &v));
    assert_true(v == 1.7e9);
    assert_true(query_parse_number("-2.5", &v));
    assert_true(v == -2.5);
    assert_true(query_parse_number("0", &v));
    assert_true(v == 0);
    assert_true(query_parse_number(".5", &v));
    assert_true(v == 0.5);
    assert_true(query_parse_number("5.", &v));
    assert_true(v == 5);
    assert_true(query_parse_number("2.5e-3", &v));
    assert_true(v == 2.5e-3);
    assert_true(query_parse_number("1e308", &v));
    assert_true(v == 1e308);
    static const char *const bad[] = {
        "",     " 1",  "1 ",  "1\n",             /* empty, blanks */
        "nan",  "NaN", "-nan", "inf", "-inf", "infinity", "INF", /* not finite */
        "0x10", "0x1p3",                          /* no hex */
        "1e",   "1e+", "1.5.5", "5x", "1,5", "1..2", "--1", "1-", /* trailing junk */
        "e5",   ".",   "-",   "+",  "abc",
        "1e309", "-1e309", "1e99999",             /* overflow */
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        v = -7;
        if (query_parse_number(bad[i], &v))
            print_error("'%s' accepted as %g\n", bad[i], v);
        assert_false(query_parse_number(bad[i], &v));
    }
    assert_false(query_parse_number(NULL, &v));
}

/* Their refusals reach the client as messages naming the parameter: the
 * list routes' after and limit (query_list), a time in Unix seconds
 * (query_parse_time), the history route's points. */
static void test_parse_messages(void **state)
{
    (void)state;
    query_t q;
    long after = -1;
    int limit = -1;
    char why[256] = "";
    const char *none[] = {NULL};
    build(&q, none);
    assert_int_equal(query_list(&q, &after, &limit, why, sizeof why), 0);
    assert_int_equal(after, 0);
    assert_int_equal(limit, LIST_DEFAULT_LIMIT);
    const char *good[] = {"after", "17", "limit", "1000", NULL};
    build(&q, good);
    assert_int_equal(query_list(&q, &after, &limit, why, sizeof why), 0);
    assert_int_equal(after, 17);
    assert_int_equal(limit, 1000);
    static const struct {
        const char *kv[3], *what;
    } bad[] = {
        {{"after", "", NULL}, "after: must be an integer >= 0 (an id)"},
        {{"after", "-1", NULL}, "after: must be an integer >= 0 (an id)"},
        {{"after", "3x", NULL}, "after: must be an integer >= 0 (an id)"},
        {{"after", "99999999999999999999", NULL}, "after: must be an integer >= 0 (an id)"},
        {{"limit", "", NULL}, "limit: must be an integer in [1, 1000]"},
        {{"limit", "0", NULL}, "limit: must be an integer in [1, 1000]"},
        {{"limit", "1001", NULL}, "limit: must be an integer in [1, 1000]"},
        {{"limit", "+5", NULL}, "limit: must be an integer in [1, 1000]"},
        {{"limit", "5.0", NULL}, "limit: must be an integer in [1, 1000]"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        const char *kv[3] = {bad[i].kv[0], bad[i].kv[1], NULL};
        build(&q, kv);
        why[0] = '\0';
        assert_int_equal(query_list(&q, &after, &limit, why, sizeof why), TD_EINVAL);
        assert_string_equal(why, bad[i].what);
    }
    double t = 0;
    const char *const bad_t[] = {"1e400", "nan", "1700000000.5x", "0x10"};
    for (size_t i = 0; i < sizeof bad_t / sizeof bad_t[0]; i++) {
        why[0] = '\0';
        assert_int_equal(query_parse_time("to", bad_t[i], NOW, &t, why, sizeof why), TD_EINVAL);
        char want[128];
        snprintf(want, sizeof want, "to: '%s' is not a time", bad_t[i]);
        if (strncmp(why, want, strlen(want)) != 0)
            print_error("%s: got '%s'\n", bad_t[i], why);
        assert_true(strncmp(why, want, strlen(want)) == 0);
    }
    assert_int_equal(query_parse_time("to", "1700000000.5", NOW, &t, why, sizeof why), 0);
    assert_true(t == 1700000000.5);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_time_forms),     cmocka_unit_test(test_time_refusals),
        cmocka_unit_test(test_history_times),  cmocka_unit_test(test_history_filename),
        cmocka_unit_test(test_cm_history),
        cmocka_unit_test(test_events),         cmocka_unit_test(test_events_refusals),
        cmocka_unit_test(test_parse_long),     cmocka_unit_test(test_parse_number),
        cmocka_unit_test(test_parse_messages),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
