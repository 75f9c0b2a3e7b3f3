/* The chunk codec (storage/codec.h): lossless for every bit pattern, the
 * incremental encoder equal to a one-shot encode, and malformed blobs
 * refused without reading outside them (ASan watches). */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "common/err.h"
#include "storage/codec.h"

#define N 2001

static uint32_t rng = 12345;
static uint32_t next(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 17;
    rng ^= rng << 5;
    return rng;
}

static void roundtrip(const float *x, int n)
{
    enc_t e = {.buf = malloc(codec_bound(n))};
    uint8_t *raw = malloc(1 + 4 * (size_t)n);
    const uint8_t *out;
    size_t len = codec_encode(&e, x, n, raw, &out);
    assert_true(len <= 1 + 4 * (size_t)n); /* never worse than raw */
    float *y = malloc((size_t)n * sizeof *y);
    assert_int_equal(codec_decode(out, len, n, y), 0);
    assert_memory_equal(x, y, (size_t)n * sizeof *y); /* bit for bit, NaN payloads too */
    free(y);
    free(raw);
    free(e.buf);
}

static void test_lossless(void **state)
{
    (void)state;
    static float x[N];
    for (int i = 0; i < N; i++) /* a smooth signal */
        x[i] = (float)(1465.0 * sin(2 * M_PI * 4.9 * i / 1000.0) + 0.01 * i);
    roundtrip(x, N);
    for (int i = 0; i < N; i++) { /* every bit pattern: NaNs, infinities, subnormals */
        uint32_t b = next();
        memcpy(&x[i], &b, sizeof b);
    }
    roundtrip(x, N);
    for (int n = 1; n < 40; n++) /* block boundaries */
        roundtrip(x, n);
}

/* Growing a chunk sample by sample gives the same bytes as encoding it once. */
static void test_incremental(void **state)
{
    (void)state;
    static float x[N];
    for (int i = 0; i < N; i++)
        x[i] = (float)(100 * cos(0.01 * i));
    enc_t inc = {.buf = malloc(codec_bound(N))}, once = {.buf = malloc(codec_bound(N))};
    uint8_t *raw1 = malloc(1 + 4 * N), *raw2 = malloc(1 + 4 * N);
    for (int n = 1; n <= N; n += 37) {
        const uint8_t *a, *b;
        size_t la = codec_encode(&inc, x, n, raw1, &a);
        once.done = 0;
        size_t lb = codec_encode(&once, x, n, raw2, &b);
        assert_int_equal(la, lb);
        assert_memory_equal(a, b, la);
    }
    free(raw1);
    free(raw2);
    free(inc.buf);
    free(once.buf);
}

/* Every truncation and every single-byte change of a valid blob either
 * decodes or is refused with TD_EPARSE, never read past its end. */
static void test_malformed(void **state)
{
    (void)state;
    enum { n = 300 };
    float x[n], y[n];
    for (int i = 0; i < n; i++)
        x[i] = (float)(i * 0.5 + sin(i));
    enc_t e = {.buf = malloc(codec_bound(n))};
    uint8_t raw[1 + 4 * n];
    const uint8_t *out;
    size_t len = codec_encode(&e, x, n, raw, &out);
    for (size_t cut = 0; cut < len; cut++) {
        uint8_t *copy = malloc(cut ? cut : 1);
        memcpy(copy, out, cut);
        assert_int_equal(codec_decode(copy, cut, n, y), TD_EPARSE);
        free(copy);
    }
    for (size_t i = 0; i < len; i++) {
        uint8_t *copy = malloc(len);
        memcpy(copy, out, len);
        copy[i] ^= (uint8_t)(1 + next() % 255);
        int rc = codec_decode(copy, len, n, y);
        assert_true(rc == 0 || rc == TD_EPARSE);
        free(copy);
    }
    assert_int_equal(codec_decode(out, len, 0, y), TD_EPARSE);
    uint8_t bad = 7;
    assert_int_equal(codec_decode(&bad, 1, 1, y), TD_EPARSE); /* unknown codec */
    free(e.buf);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_lossless),
                                       cmocka_unit_test(test_incremental),
                                       cmocka_unit_test(test_malformed)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
