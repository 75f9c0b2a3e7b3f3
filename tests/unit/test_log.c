/* Logging (common/log.h): the level filter, log_msg's line on stderr
 * ("<priority>module: text\n", which journald reads), and the rate limiter
 * (one message per 10 s per limiter, then the count of those suppressed).
 * stderr is redirected to a temporary file while a test writes and restored
 * before it asserts. */
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "common/log.h"

static int saved_fd = -1;
static FILE *cap;

/* From here to capture_end, what goes to stderr lands in a temporary file. */
static void capture_begin(void)
{
    fflush(stderr);
    cap = tmpfile();
    assert_non_null(cap);
    saved_fd = dup(STDERR_FILENO);
    assert_true(saved_fd >= 0);
    assert_int_equal(dup2(fileno(cap), STDERR_FILENO), STDERR_FILENO);
}

/* Restores stderr and returns what was written (malloc'd, the caller frees). */
static char *capture_end(void)
{
    fflush(stderr);
    dup2(saved_fd, STDERR_FILENO);
    close(saved_fd);
    saved_fd = -1;
    /* the text went through fd 2, not through cap's FILE: find its end */
    assert_int_equal(fseek(cap, 0, SEEK_END), 0);
    long n = ftell(cap);
    assert_true(n >= 0);
    rewind(cap);
    char *s = malloc((size_t)n + 1);
    assert_non_null(s);
    size_t got = fread(s, 1, (size_t)n, cap);
    s[got] = '\0';
    fclose(cap);
    cap = NULL;
    return s;
}

static int count_lines(const char *s)
{
    int n = 0;
    for (; *s; s++)
        n += *s == '\n';
    return n;
}

static double mono(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static int reset_level(void **state)
{
    (void)state;
    log_set_level(LOG_INFO);
    return 0;
}

/* log_enabled: true for priorities at or below the level (more severe),
 * false above it; LOG_INFO by default. */
static void test_enabled(void **state)
{
    (void)state;
    assert_true(log_enabled(LOG_ERR)); /* the default, LOG_INFO */
    assert_true(log_enabled(LOG_INFO));
    assert_false(log_enabled(LOG_DEBUG));
    log_set_level(LOG_WARNING);
    assert_true(log_enabled(LOG_ERR));
    assert_true(log_enabled(LOG_WARNING));
    assert_false(log_enabled(LOG_NOTICE));
    assert_false(log_enabled(LOG_INFO));
    assert_false(log_enabled(LOG_DEBUG));
    log_set_level(LOG_DEBUG);
    assert_true(log_enabled(LOG_DEBUG));
    log_set_level(LOG_ERR);
    assert_true(log_enabled(LOG_ERR));
    assert_false(log_enabled(LOG_WARNING));
}

/* log_msg: one line "<level>module: text" per message, formatted; nothing for
 * a level above the threshold. */
static void test_msg_format(void **state)
{
    (void)state;
    capture_begin();
    log_msg(LOG_ERR, "storage", "disk %s at %d %%", "full", 97);
    log_msg(LOG_INFO, "api", "listening on %s:%u", "127.0.0.1", 8080u);
    log_msg(LOG_DEBUG, "engine", "not shown %d", 1); /* above LOG_INFO */
    log_set_level(LOG_WARNING);
    log_msg(LOG_NOTICE, "engine", "not shown either");
    log_msg(LOG_WARNING, "engine", "late by %.1f ms", 2.5);
    char *out = capture_end();
    assert_string_equal(out, "<3>storage: disk full at 97 %\n"
                             "<6>api: listening on 127.0.0.1:8080\n"
                             "<4>engine: late by 2.5 ms\n");
    free(out);
}

/* log_limited: the first message of a limiter is printed, its repeats within
 * 10 s are not; the next one printed after the interval is followed by
 * "(N similar messages suppressed)" at its level, and the count starts again. */
static void test_limited(void **state)
{
    (void)state;
    log_limit_t lim = {0, 0};
    capture_begin();
    for (int i = 0; i < 5; i++)
        log_limited(&lim, LOG_WARNING, "storage", "commit took %d ms", 100 + i);
    char *out = capture_end();
    assert_string_equal(out, "<4>storage: commit took 100 ms\n"); /* one of five */
    free(out);
    assert_int_equal(lim.dropped, 4);
    double t0 = mono();
    assert_true(lim.last > 0 && lim.last <= t0 && t0 - lim.last < 5.0);

    /* 9 s later (the limiter's clock moved back): still suppressed */
    lim.last = mono() - 9.0;
    capture_begin();
    log_limited(&lim, LOG_WARNING, "storage", "commit took %d ms", 200);
    out = capture_end();
    assert_string_equal(out, "");
    free(out);
    assert_int_equal(lim.dropped, 5);

    /* past 10 s: printed, then the count of the suppressed ones */
    lim.last = mono() - 10.5;
    capture_begin();
    log_limited(&lim, LOG_WARNING, "storage", "commit took %d ms", 300);
    log_limited(&lim, LOG_WARNING, "storage", "commit took %d ms", 301);
    out = capture_end();
    assert_string_equal(out, "<4>storage: commit took 300 ms\n"
                             "<4>storage: (5 similar messages suppressed)\n");
    free(out);
    assert_int_equal(lim.dropped, 1); /* 301, counted afresh */

    /* once more after the interval: the count is 1, not 6 */
    lim.last = mono() - 11.0;
    capture_begin();
    log_limited(&lim, LOG_ERR, "storage", "disk full");
    out = capture_end();
    assert_string_equal(out, "<3>storage: disk full\n"
                             "<3>storage: (1 similar messages suppressed)\n");
    free(out);
    assert_int_equal(lim.dropped, 0);

    /* nothing suppressed since: no count line */
    lim.last = mono() - 11.0;
    capture_begin();
    log_limited(&lim, LOG_ERR, "storage", "disk full again");
    out = capture_end();
    assert_string_equal(out, "<3>storage: disk full again\n");
    free(out);

    /* two limiters are independent */
    log_limit_t a = {0, 0}, b = {0, 0};
    capture_begin();
    log_limited(&a, LOG_WARNING, "x", "a");
    log_limited(&b, LOG_WARNING, "y", "b");
    log_limited(&a, LOG_WARNING, "x", "a");
    out = capture_end();
    assert_string_equal(out, "<4>x: a\n<4>y: b\n");
    free(out);
    assert_int_equal(a.dropped, 1);
    assert_int_equal(b.dropped, 0);
}

/* A message filtered out by the level is neither printed nor counted, and
 * does not start the limiter's interval. */
static void test_limited_filtered(void **state)
{
    (void)state;
    log_limit_t lim = {0, 0};
    capture_begin();
    log_limited(&lim, LOG_DEBUG, "engine", "hidden");
    log_limited(&lim, LOG_DEBUG, "engine", "hidden");
    char *out = capture_end();
    assert_string_equal(out, "");
    free(out);
    assert_true(lim.last == 0);
    assert_int_equal(lim.dropped, 0);
    capture_begin();
    log_limited(&lim, LOG_NOTICE, "engine", "shown"); /* the first at an enabled level */
    out = capture_end();
    assert_string_equal(out, "<5>engine: shown\n");
    free(out);
}

enum { THREADS = 4, EACH = 500 };
static log_limit_t shared;

static void *hammer(void *arg)
{
    (void)arg;
    for (int i = 0; i < EACH; i++)
        log_limited(&shared, LOG_WARNING, "writer", "queue full %d", i);
    return NULL;
}

/* Thread-safe: of THREADS x EACH calls on one limiter within the interval,
 * exactly one is printed and every other one is counted. */
static void test_limited_threads(void **state)
{
    (void)state;
    pthread_t t[THREADS];
    capture_begin();
    for (int i = 0; i < THREADS; i++)
        assert_int_equal(pthread_create(&t[i], NULL, hammer, NULL), 0);
    for (int i = 0; i < THREADS; i++)
        pthread_join(t[i], NULL);
    char *out = capture_end();
    assert_int_equal(count_lines(out), 1);
    assert_non_null(strstr(out, "<4>writer: queue full "));
    free(out);
    assert_int_equal(shared.dropped, THREADS * EACH - 1);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_teardown(test_enabled, reset_level),
        cmocka_unit_test_teardown(test_msg_format, reset_level),
        cmocka_unit_test_teardown(test_limited, reset_level),
        cmocka_unit_test_teardown(test_limited_filtered, reset_level),
        cmocka_unit_test_teardown(test_limited_threads, reset_level),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
