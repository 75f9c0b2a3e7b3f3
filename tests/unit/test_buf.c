/* The growable buffer (common/buf.h): appends, formatting across the growth
 * boundary, the sticky size-limit error, JSON strings and numbers. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>
#include <cmocka.h>

#include "common/buf.h"
#include "common/err.h"

static void test_append_and_finish(void **state)
{
    (void)state;
    buf_t b;
    buf_init(&b, 0);
    assert_string_equal(buf_str(&b), "");
    buf_puts(&b, "ab");
    buf_putc(&b, 'c');
    buf_append(&b, "defgh", 2);
    buf_append(&b, NULL, 0);
    assert_string_equal(buf_str(&b), "abcde");
    assert_int_equal(b.len, 5);
    int err = -1;
    char *s = buf_finish(&b, &err);
    assert_int_equal(err, 0);
    assert_string_equal(s, "abcde");
    free(s);
    assert_int_equal(b.len, 0); /* finished: empty again */
    s = buf_finish(&b, &err);   /* an empty buffer finishes as "" */
    assert_string_equal(s, "");
    free(s);
}

/* Formatting exactly at and across the spare-space boundary gives the same
 * text as snprintf into a large array. */
static void test_printf_growth(void **state)
{
    (void)state;
    char want[5000], big[4200];
    memset(want, 0, sizeof want);
    for (size_t pre = 0; pre < 300; pre += 7) {
        for (size_t n = 0; n < 4100; n += 97) {
            memset(big, 'x', n);
            big[n] = '\0';
            buf_t b;
            buf_init(&b, 0);
            for (size_t i = 0; i < pre; i++)
                buf_putc(&b, 'p');
            buf_printf(&b, "[%s|%d|%.3f]", big, (int)n, 1.5);
            memset(want, 'p', pre);
            snprintf(want + pre, sizeof want - pre, "[%s|%d|%.3f]", big, (int)n, 1.5);
            assert_int_equal(buf_error(&b), 0);
            assert_string_equal(buf_str(&b), want);
            assert_int_equal(b.len, strlen(want));
            buf_reset(&b);
        }
    }
}

/* Past the limit the first error sticks, nothing more is appended, and
 * finishing reports it and returns NULL. */
static void test_limit_sticky(void **state)
{
    (void)state;
    buf_t b;
    buf_init(&b, 10);
    buf_puts(&b, "0123456789"); /* exactly the limit */
    assert_int_equal(buf_error(&b), 0);
    buf_putc(&b, 'x');
    assert_int_equal(buf_error(&b), TD_ETOOBIG);
    buf_reset(&b);
    buf_init(&b, 10);
    buf_puts(&b, "01234");
    buf_printf(&b, "%s", "abcdefgh"); /* would pass the limit */
    assert_int_equal(buf_error(&b), TD_ETOOBIG);
    buf_puts(&b, "z"); /* ignored: the error is sticky */
    assert_string_equal(buf_str(&b), "01234");
    int err = 0;
    assert_null(buf_finish(&b, &err));
    assert_int_equal(err, TD_ETOOBIG);
}

/* Whatever bytes go in, the JSON string parses and round-trips valid UTF-8. */
static void test_json_str(void **state)
{
    (void)state;
    buf_t b;
    buf_init(&b, 0);
    buf_json_str(&b, "a\"b\\c\n\t\x01\x7f é €");
    assert_string_equal(buf_str(&b), "\"a\\\"b\\\\c\\n\\t\\u0001\\u007f é €\"");
    buf_reset(&b);
    /* invalid: a lone continuation byte, an overlong '/', a surrogate, a cut sequence */
    const char bad[] = "x\x80y\xc0\xafz\xed\xa0\x80w\xe2\x82";
    buf_json_strn(&b, bad, sizeof bad - 1);
    assert_true(buf_utf8_valid(buf_str(&b), b.len));
    cJSON *j = cJSON_Parse(buf_str(&b));
    assert_non_null(j);
    assert_true(cJSON_IsString(j));
    assert_non_null(strstr(j->valuestring, "x\xef\xbf\xbdy"));
    cJSON_Delete(j);
    buf_reset(&b);
    buf_json_str(&b, NULL);
    assert_string_equal(buf_str(&b), "null");
    buf_reset(&b);
    /* a NUL inside n bytes is escaped, not a terminator */
    buf_json_strn(&b, "a\0b", 3);
    assert_string_equal(buf_str(&b), "\"a\\u0000b\"");
    buf_reset(&b);
    /* random bytes always give valid JSON */
    srand(7);
    for (int round = 0; round < 2000; round++) {
        char in[64];
        int n = rand() % 64;
        for (int i = 0; i < n; i++)
            in[i] = (char)(rand() & 0xff);
        buf_json_strn(&b, in, (size_t)n);
        assert_true(buf_utf8_valid(buf_str(&b), b.len));
        cJSON *p = cJSON_ParseWithLength(buf_str(&b), b.len);
        assert_non_null(p);
        cJSON_Delete(p);
        buf_reset(&b);
    }
}

static void test_utf8_valid(void **state)
{
    (void)state;
    assert_true(buf_utf8_valid("plain", 5));
    assert_true(buf_utf8_valid("\xf0\x9f\x98\x80", 4));  /* U+1F600 */
    assert_false(buf_utf8_valid("\xf4\x90\x80\x80", 4)); /* above U+10FFFF */
    assert_false(buf_utf8_valid("\xe0\x80\xaf", 3));     /* overlong */
    assert_false(buf_utf8_valid("\xed\xb0\x80", 3));     /* surrogate */
    assert_false(buf_utf8_valid("\xc3", 1));             /* cut */
}

static void test_json_num(void **state)
{
    (void)state;
    buf_t b;
    buf_init(&b, 0);
    buf_json_num(&b, -0.0, 7);
    buf_putc(&b, ',');
    buf_json_num(&b, 7.4e-323, 7); /* subnormal */
    buf_putc(&b, ',');
    buf_json_num(&b, NAN, 7);
    buf_putc(&b, ',');
    buf_json_num(&b, -INFINITY, 7);
    buf_putc(&b, ',');
    buf_json_num(&b, 1125.0, 7);
    buf_putc(&b, ',');
    buf_json_num(&b, 0.1, 17);
    assert_string_equal(buf_str(&b), "0,0,null,null,1125,0.10000000000000001");
    buf_reset(&b);
}

/* A va_list wrapper, as a caller of buf_vprintf (a logger, a message
 * builder) has one. */
static void __attribute__((format(printf, 2, 3))) vp(buf_t *b, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    buf_vprintf(b, fmt, ap);
    va_end(ap);
}

/* buf_vprintf: appends the formatted text, growing past the first
 * allocation (formatting again with the same va_list, which it must copy);
 * the text equals vsnprintf's. */
static void test_vprintf_growth(void **state)
{
    (void)state;
    buf_t b;
    buf_init(&b, 0);
    vp(&b, "%d-%s", 42, "a");
    assert_string_equal(buf_str(&b), "42-a");
    assert_int_equal(b.len, 4);
    size_t cap0 = b.cap;
    char big[3000], want[3100];
    memset(big, 'y', sizeof big - 1);
    big[sizeof big - 1] = '\0';
    vp(&b, "<%s|%d|%s>", big, 7, "end"); /* past the first allocation: formatted twice */
    assert_int_equal(buf_error(&b), 0);
    assert_true(b.cap > cap0);
    snprintf(want, sizeof want, "42-a<%s|%d|%s>", big, 7, "end");
    assert_string_equal(buf_str(&b), want);
    assert_int_equal(b.len, strlen(want));
    vp(&b, "%s", ""); /* an empty text appends nothing */
    assert_int_equal(b.len, strlen(want));
    for (int i = 0; i < 1000; i++) /* many small appends across several growths */
        vp(&b, "%03d,", i);
    assert_int_equal(b.len, strlen(want) + 4000);
    assert_memory_equal(buf_str(&b) + strlen(want), "000,001,002,", 12);
    assert_string_equal(buf_str(&b) + b.len - 4, "999,");
    int err = -1;
    char *s = buf_finish(&b, &err);
    assert_int_equal(err, 0);
    assert_int_equal(strlen(s), strlen(want) + 4000);
    free(s);
}

/* buf_vprintf under a limit: a text that fits is appended whole, even within
 * the last bytes of the limit; one that would pass it sets TD_ETOOBIG, leaves
 * the text as it was, and every later append (formatted or not) is ignored. */
static void test_vprintf_sticky(void **state)
{
    (void)state;
    buf_t b;
    buf_init(&b, 10);
    vp(&b, "%d", 12345); /* 5 of 10 bytes */
    assert_int_equal(buf_error(&b), 0);
    assert_string_equal(buf_str(&b), "12345");
    vp(&b, "%s", "abcde"); /* exactly the limit */
    assert_int_equal(buf_error(&b), 0);
    assert_string_equal(buf_str(&b), "12345abcde");
    vp(&b, "%c", 'x'); /* one byte past it */
    assert_int_equal(buf_error(&b), TD_ETOOBIG);
    assert_string_equal(buf_str(&b), "12345abcde");
    assert_int_equal(b.len, 10);
    vp(&b, "%s", ""); /* sticky: ignored, error kept */
    buf_puts(&b, "z");
    assert_int_equal(buf_error(&b), TD_ETOOBIG);
    assert_int_equal(b.len, 10);
    int err = 0;
    assert_null(buf_finish(&b, &err));
    assert_int_equal(err, TD_ETOOBIG);

    /* within 64 bytes of a larger limit */
    buf_init(&b, 4096);
    char fill[4100];
    memset(fill, 'f', 4090);
    fill[4090] = '\0';
    buf_puts(&b, fill);
    vp(&b, "%d", 123456); /* 4096 bytes: fits */
    assert_int_equal(buf_error(&b), 0);
    assert_int_equal(b.len, 4096);
    assert_string_equal(buf_str(&b) + 4090, "123456");
    vp(&b, "%d", 7);
    assert_int_equal(buf_error(&b), TD_ETOOBIG);
    assert_int_equal(b.len, 4096);
    buf_reset(&b);

    /* the first formatted append larger than the limit */
    buf_init(&b, 100);
    vp(&b, "%0200d", 1);
    assert_int_equal(buf_error(&b), TD_ETOOBIG);
    assert_string_equal(buf_str(&b), "");
    assert_int_equal(b.len, 0);
    buf_reset(&b);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_append_and_finish), cmocka_unit_test(test_printf_growth),
        cmocka_unit_test(test_limit_sticky),      cmocka_unit_test(test_json_str),
        cmocka_unit_test(test_utf8_valid),        cmocka_unit_test(test_json_num),
        cmocka_unit_test(test_vprintf_growth),    cmocka_unit_test(test_vprintf_sticky),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
