/* The live charts' envelope (monitor/envelope.h) against closed forms: a
 * sine's min/max/mean over whole periods, bucket alignment, invariance to how
 * the frames are cut into batches, the cursor, the ring's bound, gaps, a clock
 * stepping back, non-finite values and bad configurations. Times are exact
 * binary fractions (i / 1024 s) so that every bucket's frame count is known. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "monitor/envelope.h"

#define FS 1024.0 /* frames per s in these tests */

static frame_t frame_at(double t, double x)
{
    frame_t f;
    memset(&f, 0, sizeof f);
    f.t = t;
    for (int c = 0; c < FRAME_N_CHANNELS; c++)
        f.v[c] = (c + 1) * x;
    return f;
}

/* A 64 Hz sine of amplitude A at 1024 frames/s in 1/8 s buckets: each bucket
 * holds 128 frames, 8 whole periods, so min = -A, max = A exactly (the frames
 * hit the peaks) and mean = 0 to rounding; channel c carries (c+1) times it. */
static void test_sine_buckets(void **state)
{
    (void)state;
    char why[128];
    envelope_t *e = envelope_create(0.125, 64, why, sizeof why);
    assert_non_null(e);
    const double A = 2.5, t0 = 1734000000.0;
    frame_t f[1024 + 1];
    for (int i = 0; i <= 1024; i++)
        f[i] = frame_at(t0 + i / FS, A * sin(2 * M_PI * 64.0 * i / FS));
    envelope_feed(e, f, 1025); /* the last frame opens the 9th bucket and closes the 8th */
    envelope_bucket_t b[16];
    size_t n = envelope_since(e, -INFINITY, b, 16);
    assert_int_equal(n, 8);
    for (size_t k = 0; k < n; k++) {
        assert_true(b[k].t0 == t0 + 0.125 * (double)k);
        assert_true(b[k].t1 == b[k].t0 + 0.125);
        assert_int_equal(b[k].frames, 128);
        for (int c = 0; c < FRAME_N_CHANNELS; c++) {
            assert_true(fabs(b[k].max[c] - (c + 1) * A) < 1e-12);
            assert_true(fabs(b[k].min[c] + (c + 1) * A) < 1e-12);
            assert_true(fabs(b[k].mean[c]) < 1e-12);
        }
    }
    assert_true(envelope_bucket_s(e) == 0.125);
    envelope_destroy(e);
}

/* However the frames are cut into batches, the buckets are the same, bit for bit. */
static void test_batch_invariance(void **state)
{
    (void)state;
    enum { N = 5000 };
    frame_t *f = malloc(N * sizeof *f);
    assert_non_null(f);
    unsigned s = 12345;
    for (int i = 0; i < N; i++) {
        s = s * 1103515245u + 12345u;
        f[i] = frame_at(1700000000.0 + i / FS, (double)(s >> 8) / (1 << 24) - 0.5);
    }
    envelope_t *whole = envelope_create(0.1, 128, NULL, 0);
    envelope_t *cut = envelope_create(0.1, 128, NULL, 0);
    assert_non_null(whole);
    assert_non_null(cut);
    envelope_feed(whole, f, N);
    for (size_t i = 0, len = 1; i < N; i += len, len = len * 7 % 97 + 1)
        envelope_feed(cut, f + i, i + len > N ? N - i : len);
    static envelope_bucket_t a[128], b[128];
    size_t na = envelope_since(whole, 0, a, 128), nb = envelope_since(cut, 0, b, 128);
    assert_int_equal(na, nb);
    assert_true(na >= 45);
    assert_memory_equal(a, b, na * sizeof a[0]);
    /* the frames add up: every frame but the open bucket's is in a closed one */
    unsigned long frames = 0;
    for (size_t k = 0; k < na; k++)
        frames += a[k].frames;
    assert_true(frames < N && frames >= N - 103);
    envelope_destroy(whole);
    envelope_destroy(cut);
    free(f);
}

/* The cursor takes only buckets after it; the ring keeps the newest `keep`. */
static void test_cursor_and_ring(void **state)
{
    (void)state;
    envelope_t *e = envelope_create(0.125, 4, NULL, 0);
    assert_non_null(e);
    for (int i = 0; i <= 10 * 128; i++) {
        frame_t f = frame_at(1000.0 + i / FS, i);
        envelope_feed(e, &f, 1);
    }
    envelope_bucket_t b[8];
    size_t n = envelope_since(e, -INFINITY, b, 8);
    assert_int_equal(n, 4); /* 10 closed, 4 kept: the newest */
    assert_true(b[0].t0 == 1000.0 + 6 * 0.125);
    assert_true(b[3].t0 == 1000.0 + 9 * 0.125);
    /* the mean of 0..127 shifted by the bucket's first frame number */
    assert_true(fabs(b[3].mean[0] - (9 * 128 + 63.5)) < 1e-9);
    n = envelope_since(e, b[1].t0, b, 8);
    assert_int_equal(n, 2);
    assert_true(b[0].t0 == 1000.0 + 8 * 0.125);
    n = envelope_since(e, 1000.0 + 9 * 0.125, b, 8);
    assert_int_equal(n, 0);
    /* max limits to the newest */
    n = envelope_since(e, -INFINITY, b, 1);
    assert_int_equal(n, 1);
    assert_true(b[0].t0 == 1000.0 + 9 * 0.125);
    envelope_destroy(e);
}

/* A gap makes no empty buckets; a clock stepping back closes the open bucket
 * and starts the earlier one; the cursor still finds it (it is the newest). */
static void test_gap_and_step_back(void **state)
{
    (void)state;
    envelope_t *e = envelope_create(0.125, 16, NULL, 0);
    assert_non_null(e);
    frame_t f[3] = {frame_at(10.0, 1), frame_at(20.0, 2), frame_at(5.0, 3)};
    envelope_feed(e, f, 3);
    frame_t last = frame_at(5.5, 4);
    envelope_feed(e, &last, 1);
    envelope_bucket_t b[8];
    size_t n = envelope_since(e, -INFINITY, b, 8);
    assert_int_equal(n, 3);
    assert_true(b[0].t0 == 10.0 && b[1].t0 == 20.0 && b[2].t0 == 5.0);
    assert_int_equal(b[1].frames, 1);
    /* a cursor later than the newest bucket's start (a client from before the
     * step back) finds nothing: the client sees the newest t0 behind its cursor
     * and starts over (docs/api.md, the stream's envelope) */
    n = envelope_since(e, 6.0, b, 8);
    assert_int_equal(n, 0);
    envelope_destroy(e);
}

/* Non-finite values are left out of their channel; a channel with none is NaN;
 * a frame with a non-finite time is ignored. */
static void test_non_finite(void **state)
{
    (void)state;
    envelope_t *e = envelope_create(1.0, 4, NULL, 0);
    assert_non_null(e);
    frame_t f[4];
    for (int i = 0; i < 3; i++) {
        f[i] = frame_at(100.0 + 0.25 * i, i + 1.0);
        f[i].v[2] = NAN;
    }
    f[1].v[0] = INFINITY;
    f[3] = frame_at(NAN, 99);
    envelope_feed(e, f, 4);
    frame_t next = frame_at(101.0, 0);
    envelope_feed(e, &next, 1);
    envelope_bucket_t b[2];
    assert_int_equal(envelope_since(e, 0, b, 2), 1);
    assert_int_equal(b[0].frames, 3);
    assert_true(b[0].min[0] == 1.0 && b[0].max[0] == 3.0 && b[0].mean[0] == 2.0);
    assert_true(isnan(b[0].min[2]) && isnan(b[0].max[2]) && isnan(b[0].mean[2]));
    assert_true(b[0].mean[1] == 4.0); /* 2 * (1 + 2 + 3) / 3 */
    envelope_destroy(e);
}

static void test_bad_config(void **state)
{
    (void)state;
    char why[128];
    assert_null(envelope_create(0.0, 4, why, sizeof why));
    assert_non_null(strstr(why, "bucket_s 0 is out of [0.001, 60] s"));
    assert_null(envelope_create(NAN, 4, why, sizeof why));
    assert_null(envelope_create(61, 4, why, sizeof why));
    assert_null(envelope_create(0.1, 0, why, sizeof why));
    assert_non_null(strstr(why, "keep 0 is out of [1, 4096]"));
    assert_null(envelope_create(0.1, ENVELOPE_KEEP_MAX + 1, why, sizeof why));
    envelope_destroy(NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sine_buckets),    cmocka_unit_test(test_batch_invariance),
        cmocka_unit_test(test_cursor_and_ring), cmocka_unit_test(test_gap_and_step_back),
        cmocka_unit_test(test_non_finite),      cmocka_unit_test(test_bad_config),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
