/* The chunk codec (storage/codec.h): lossless for every bit pattern, the
 * incremental encoder equal to a one-shot encode, and malformed blobs
 * refused without reading outside them (ASan watches). */
#include <float.h>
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

/* codec_float_from_bits: the float whose IEEE 754 bits are b, every pattern
 * kept (NaN payloads, the sign of zero, infinities, subnormals). */
static void test_float_from_bits(void **state)
{
    (void)state;
    assert_true(codec_float_from_bits(0x3f800000u) == 1.0f);
    assert_true(codec_float_from_bits(0xc0490fdbu) == -3.14159274f);
    assert_true(codec_float_from_bits(0x00000000u) == 0.0f);
    float nz = codec_float_from_bits(0x80000000u); /* -0 */
    assert_true(nz == 0.0f);
    assert_true(signbit(nz));
    assert_false(signbit(codec_float_from_bits(0x00000000u)));
    float pinf = codec_float_from_bits(0x7f800000u), ninf = codec_float_from_bits(0xff800000u);
    assert_true(isinf(pinf) && pinf > 0);
    assert_true(isinf(ninf) && ninf < 0);
    float pad = codec_float_from_bits(CODEC_NAN_BITS);
    assert_true(isnan(pad));
    assert_false(signbit(pad));
    assert_true(isnan(codec_float_from_bits(0xffc00001u))); /* negative NaN with a payload */
    float sub = codec_float_from_bits(0x00000001u); /* the smallest subnormal */
    assert_true(sub > 0.0f && sub < FLT_MIN);
    assert_true(sub == nextafterf(0.0f, 1.0f));
    /* the inverse of memcpy to bits, for NaN payloads too (compared as bits) */
    const uint32_t pat[] = {0x7fc00000u, 0x7f800001u, 0xffffffffu, 0x7fbfffffu, 0x80000001u,
                            0x7f7fffffu, 0xff7fffffu, 0x00800000u, 0x12345678u};
    for (size_t i = 0; i < sizeof pat / sizeof pat[0]; i++) {
        float f = codec_float_from_bits(pat[i]);
        uint32_t b;
        memcpy(&b, &f, sizeof b);
        assert_int_equal(b, pat[i]);
    }
}

/* codec_encode_raw: byte 0 CODEC_RAW, then each sample's bits little-endian,
 * 1 + 4 n bytes in all, which codec_decode reads back bit for bit; the raw
 * form of another length is refused. */
static void test_encode_raw(void **state)
{
    (void)state;
    const uint32_t pat[] = {0x3f800000u, 0x80000000u, 0x7f800000u, 0xff800000u,
                            CODEC_NAN_BITS, 0xffc00001u, 0x00000001u, 0x12345678u};
    enum { n = sizeof pat / sizeof pat[0] };
    float x[n], y[n];
    for (int i = 0; i < n; i++)
        x[i] = codec_float_from_bits(pat[i]);
    uint8_t out[1 + 4 * n + 4];
    memset(out, 0xa5, sizeof out);
    size_t len = codec_encode_raw(x, n, out);
    assert_int_equal(len, 1 + 4 * n);
    assert_int_equal(out[0], CODEC_RAW);
    for (int i = 0; i < n; i++) {
        const uint8_t *p = out + 1 + 4 * i;
        uint32_t b =
            (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
        assert_int_equal(b, pat[i]);
    }
    assert_int_equal(out[1 + 4 * n], 0xa5); /* nothing written past 1 + 4 n */
    assert_int_equal(out[1], 0x00);         /* 1.0f = 0x3f800000, least significant first */
    assert_int_equal(out[4], 0x3f);
    memset(y, 0, sizeof y);
    assert_int_equal(codec_decode(out, len, n, y), 0);
    assert_memory_equal(x, y, sizeof x); /* -0, infinities, NaN payloads kept */
    /* n = 1: 5 bytes */
    float one = -2.5f, back = 0;
    uint8_t o1[5];
    assert_int_equal(codec_encode_raw(&one, 1, o1), 5);
    assert_int_equal(codec_decode(o1, 5, 1, &back), 0);
    assert_true(back == -2.5f);
    /* n = 0: the codec byte alone */
    uint8_t o0[1] = {0xff};
    assert_int_equal(codec_encode_raw(x, 0, o0), 1);
    assert_int_equal(o0[0], CODEC_RAW);
    /* the decoder's refusals of a raw blob: a length other than 1 + 4 n */
    assert_int_equal(codec_decode(out, len - 1, n, y), TD_EPARSE);
    assert_int_equal(codec_decode(out, len, n - 1, y), TD_EPARSE);
    assert_int_equal(codec_decode(out, len, n + 1, y), TD_EPARSE);
    assert_int_equal(codec_decode(o0, 1, 1, y), TD_EPARSE);
    /* and a large chunk (one second at 2 kHz) round trips too */
    static float big[N], bigy[N];
    static uint8_t bigout[1 + 4 * N];
    for (int i = 0; i < N; i++)
        big[i] = codec_float_from_bits(next());
    assert_int_equal(codec_encode_raw(big, N, bigout), 1 + 4 * N);
    assert_int_equal(codec_decode(bigout, 1 + 4 * N, N, bigy), 0);
    assert_memory_equal(big, bigy, sizeof big);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_lossless),
                                       cmocka_unit_test(test_incremental),
                                       cmocka_unit_test(test_malformed),
                                       cmocka_unit_test(test_float_from_bits),
                                       cmocka_unit_test(test_encode_raw)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
