/* Welch PSD (monitor/spectrum.h) against closed forms: a sine's power at
 * its frequency, white noise's flat density, Parseval's identity, and the
 * independence of the result from the batches the stream is cut into. */
#include <math.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "common/err.h"
#include "monitor/spectrum.h"

/* xorshift64* and Box-Muller: a reproducible standard normal sequence. */
static uint64_t rng_state = 0x9e3779b97f4a7c15ULL;
static double rng_uniform(void)
{
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return ((rng_state * 0x2545f4914f6cdd1dULL) >> 11) * 0x1.0p-53 + 0x1.0p-54;
}
static double rng_normal(void)
{
    return sqrt(-2.0 * log(rng_uniform())) * cos(2.0 * M_PI * rng_uniform());
}

static spec_t *make(double fs, int n, int avg)
{
    spec_config_t c = {.fs_hz = fs, .segment = n, .average = avg};
    char why[160] = "";
    spec_t *s = spec_create(&c, why, sizeof why);
    assert_non_null(s);
    return s;
}

/* A sine of amplitude A at f0 (off-bin): the largest bin is within one bin of
 * f0, the density integrated over the Hann main lobe and its first sidelobes
 * (+-4 bins) holds A^2 / 2, and so does the whole integral. */
static void test_sine_peak(void **state)
{
    (void)state;
    const double fs = 1000, A = 2.5, f0 = 50.3;
    const int n = 1024;
    spec_t *s = make(fs, n, 0);
    enum { LEN = 20000 };
    static double x[LEN];
    for (int i = 0; i < LEN; i++)
        x[i] = 7.0 + A * sin(2 * M_PI * f0 * i / fs + 0.3);
    assert_int_equal(spec_feed(s, x, LEN), 0);
    size_t nb = spec_bins(s);
    assert_int_equal(nb, n / 2 + 1);
    double df = spec_df(s);
    assert_true(fabs(df - fs / n) < 1e-15);
    double psd[n / 2 + 1];
    int segs = spec_psd(s, psd, nb);
    assert_int_equal(segs, (LEN - n) / (n / 2) + 1);
    size_t kmax = 0;
    for (size_t k = 1; k < nb; k++)
        if (psd[k] > psd[kmax])
            kmax = k;
    assert_true(fabs(kmax * df - f0) <= df);
    double band = 0, total = 0;
    for (size_t k = 0; k < nb; k++) {
        total += psd[k] * df;
        if (fabs(k * df - f0) <= 4 * df)
            band += psd[k] * df;
    }
    assert_true(fabs(band / (A * A / 2) - 1) < 2e-3);
    assert_true(fabs(total / (A * A / 2) - 1) < 2e-3);
    spec_destroy(s);
}

/* White noise of variance sigma^2: a flat one-sided density sigma^2 / (fs / 2).
 * About 780 segments: each bin's estimate has a relative standard deviation
 * near 1.03 / sqrt(780) = 3.7 % (Hann, 50 % overlap: adjacent segments
 * correlate by 0.167, Welch 1967); every bin within 20 % (5 sigma), their
 * mean within 1 %. */
static void test_white_noise(void **state)
{
    (void)state;
    const double fs = 1000, sigma = 1.5;
    const int n = 256;
    spec_t *s = make(fs, n, 0);
    enum { LEN = 100000 };
    static double x[LEN];
    for (int i = 0; i < LEN; i++)
        x[i] = sigma * rng_normal();
    assert_int_equal(spec_feed(s, x, LEN), 0);
    double psd[n / 2 + 1];
    assert_true(spec_psd(s, psd, spec_bins(s)) > 700);
    double want = sigma * sigma / (fs / 2), mean = 0;
    for (int k = 2; k < n / 2; k++) { /* DC and its neighbour see the detrending */
        assert_true(fabs(psd[k] / want - 1) < 0.2);
        mean += psd[k] / (n / 2 - 2);
    }
    assert_true(fabs(mean / want - 1) < 0.01);
    spec_destroy(s);
}

/* Parseval, to 1e-9: sum psd df equals the mean over the segments of the
 * window-weighted variance sum (w d)^2 / sum w^2 (d: the segment minus its
 * mean), computed here directly; even and odd segment lengths (the Nyquist
 * bin is single only for even N). */
static void check_parseval(int n)
{
    const double fs = 512.0;
    spec_t *s = make(fs, n, 0);
    enum { LEN = 6000 };
    static double x[LEN];
    for (int i = 0; i < LEN; i++)
        x[i] = 3.0 + 0.01 * i + rng_normal() + 2 * sin(0.37 * i);
    assert_int_equal(spec_feed(s, x, LEN), 0);
    int hop = n / 2, segs = (LEN - n) / hop + 1;
    double want = 0;
    for (int m = 0; m < segs; m++) {
        const double *seg = x + (size_t)m * hop;
        double mean = 0, s2 = 0, e = 0;
        for (int i = 0; i < n; i++)
            mean += seg[i] / n;
        for (int i = 0; i < n; i++) {
            double w = 0.5 * (1 - cos(2 * M_PI * i / n));
            s2 += w * w;
            e += w * w * (seg[i] - mean) * (seg[i] - mean);
        }
        want += e / s2 / segs;
    }
    double *psd = malloc(spec_bins(s) * sizeof *psd);
    assert_non_null(psd);
    assert_int_equal(spec_psd(s, psd, spec_bins(s)), segs);
    double got = 0;
    for (size_t k = 0; k < spec_bins(s); k++)
        got += psd[k] * spec_df(s);
    assert_true(fabs(got / want - 1) < 1e-9);
    free(psd);
    spec_destroy(s);
}

static void test_parseval(void **state)
{
    (void)state;
    check_parseval(500);
    check_parseval(501);
    check_parseval(512);
}

/* The same stream fed at once and in batches of random sizes (0 and 1
 * included) gives bit-identical densities. */
static void test_batch_invariance(void **state)
{
    (void)state;
    enum { LEN = 9000, N = 300 };
    static double x[LEN];
    for (int i = 0; i < LEN; i++)
        x[i] = rng_normal();
    spec_t *a = make(1000, N, 0), *b = make(1000, N, 0);
    assert_int_equal(spec_feed(a, x, LEN), 0);
    size_t at = 0;
    while (at < LEN) {
        size_t take = (size_t)(rng_uniform() * 700);
        if (take > LEN - at)
            take = LEN - at;
        assert_int_equal(spec_feed(b, x + at, take), 0);
        at += take;
    }
    double pa[N / 2 + 1], pb[N / 2 + 1];
    assert_int_equal(spec_psd(a, pa, N / 2 + 1), spec_psd(b, pb, N / 2 + 1));
    assert_int_equal(spec_segments(a), (LEN - N) / (N / 2) + 1);
    assert_memory_equal(pa, pb, sizeof pa);
    spec_destroy(a);
    spec_destroy(b);
}

/* A moving average of M segments equals the cumulative average of a fresh
 * estimator fed only the data of the last M segments. */
static void test_moving_average(void **state)
{
    (void)state;
    enum { LEN = 5000, N = 128, M = 7, HOP = N / 2 };
    static double x[LEN];
    for (int i = 0; i < LEN; i++)
        x[i] = rng_normal() * (1 + i / 1000.0); /* non-stationary: old segments differ */
    spec_t *mov = make(1000, N, M), *ref = make(1000, N, 0);
    assert_int_equal(spec_feed(mov, x, LEN), 0);
    long total = (LEN - N) / HOP + 1;
    assert_int_equal(spec_segments(mov), M);
    size_t from = (size_t)(total - M) * HOP;
    assert_int_equal(spec_feed(ref, x + from, (size_t)(M - 1) * HOP + N), 0);
    double pm[N / 2 + 1], pr[N / 2 + 1];
    assert_int_equal(spec_psd(mov, pm, N / 2 + 1), M);
    assert_int_equal(spec_psd(ref, pr, N / 2 + 1), M);
    for (int k = 0; k < N / 2 + 1; k++)
        assert_true(fabs(pm[k] - pr[k]) <= 1e-12 * fabs(pr[k]) + 1e-300);
    spec_destroy(mov);
    spec_destroy(ref);
}

/* spec_psd_recent: a sine whose amplitude steps from A1 to A2. The newest k
 * segments, all after the step, integrate to A2^2 / 2 (Parseval on a sine,
 * 0.5 % for the off-bin leakage beyond the band) and equal, to rounding, a
 * fresh estimator fed only their samples; the whole moving window mixes both
 * amplitudes; k = segments is spec_psd; the ring has wrapped (total > M). */
static void test_psd_recent(void **state)
{
    (void)state;
    enum { N = 256, HOP = N / 2, M = 12, LEN = 40 * HOP, K = 4 };
    const double fs = 1000, f0 = 62.7, A1 = 1.0, A2 = 3.0;
    static double x[LEN];
    size_t step = (size_t)(LEN - 8 * HOP); /* the last 7 segments lie wholly after it */
    for (size_t i = 0; i < LEN; i++)
        x[i] = (i < step ? A1 : A2) * sin(2 * M_PI * f0 * (double)i / fs);
    spec_t *mov = make(fs, N, M), *ref = make(fs, N, 0);
    assert_int_equal(spec_feed(mov, x, LEN), 0);
    long total = (LEN - N) / HOP + 1;
    assert_true(total > M);
    assert_int_equal(spec_segments(mov), M);
    double pk[N / 2 + 1], pf[N / 2 + 1], pr[N / 2 + 1];
    assert_int_equal(spec_psd_recent(mov, K, pk, N / 2 + 1), K);
    size_t from = (size_t)(total - K) * HOP;
    assert_int_equal(spec_feed(ref, x + from, (size_t)(K - 1) * HOP + N), 0);
    assert_int_equal(spec_psd(ref, pr, N / 2 + 1), K);
    double ik = 0, ifull = 0;
    assert_int_equal(spec_psd(mov, pf, N / 2 + 1), M);
    for (int j = 0; j < N / 2 + 1; j++) {
        assert_true(fabs(pk[j] - pr[j]) <= 1e-12 * fabs(pr[j]) + 1e-300);
        ik += pk[j] * spec_df(mov);
        ifull += pf[j] * spec_df(mov);
    }
    assert_true(fabs(ik - A2 * A2 / 2) < 0.005 * A2 * A2 / 2);
    /* the full window: at least 4 segments wholly before the step (A1) */
    assert_true(ifull < ik - 4.0 / M * (A2 * A2 - A1 * A1) / 2 * 0.9);
    /* k = all: spec_psd (summed in another order) */
    assert_int_equal(spec_psd_recent(mov, M, pk, N / 2 + 1), M);
    for (int j = 0; j < N / 2 + 1; j++)
        assert_true(fabs(pk[j] - pf[j]) <= 1e-12 * fabs(pf[j]) + 1e-300);
    /* refusals */
    assert_int_equal(spec_psd_recent(mov, 0, pk, N / 2 + 1), TD_EINVAL);
    assert_int_equal(spec_psd_recent(mov, M + 1, pk, N / 2 + 1), TD_EINVAL);
    assert_int_equal(spec_psd_recent(mov, 1, NULL, N / 2 + 1), TD_EINVAL);
    assert_int_equal(spec_psd_recent(mov, 1, pk, N / 2), TD_EINVAL);
    assert_int_equal(spec_psd_recent(ref, K - 1, pk, N / 2 + 1), TD_EINVAL); /* cumulative */
    assert_int_equal(spec_psd_recent(ref, K, pk, N / 2 + 1), K);
    spec_reset(mov);
    pk[0] = -1;
    assert_int_equal(spec_psd_recent(mov, 1, pk, N / 2 + 1), TD_EUNAVAIL);
    assert_true(pk[0] == -1);
    spec_destroy(mov);
    spec_destroy(ref);
}

/* Bad configurations are refused with the field named; a non-finite sample
 * refuses its batch and leaves the state as it was; no density before the
 * first segment; reset forgets everything. */
static void test_bad_input_and_reset(void **state)
{
    (void)state;
    char why[200];
    struct {
        spec_config_t c;
        const char *field;
    } bad[] = {
        {{.fs_hz = 0, .segment = 64}, "fs_hz"},
        {{.fs_hz = NAN, .segment = 64}, "fs_hz"},
        {{.fs_hz = INFINITY, .segment = 64}, "fs_hz"},
        {{.fs_hz = 1000, .segment = SPEC_MIN_SEGMENT - 1}, "segment"},
        {{.fs_hz = 1000, .segment = SPEC_MAX_SEGMENT + 1}, "segment"},
        {{.fs_hz = 1000, .segment = 64, .average = -1}, "average"},
        {{.fs_hz = 1000, .segment = 64, .average = SPEC_MAX_AVERAGE + 1}, "average"},
        {{.fs_hz = 1000, .segment = 1 << 20, .average = 100}, "average"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        why[0] = 0;
        assert_null(spec_create(&bad[i].c, why, sizeof why));
        assert_non_null(strstr(why, bad[i].field));
    }
    assert_null(spec_create(NULL, why, sizeof why));
    spec_destroy(NULL);
    spec_reset(NULL);

    enum { N = 64 };
    spec_t *s = make(100, N, 0);
    double psd[N / 2 + 1], again[N / 2 + 1], x[200];
    assert_int_equal(spec_psd(s, psd, N / 2 + 1), TD_EUNAVAIL);
    for (int i = 0; i < 200; i++)
        x[i] = sin(0.5 * i) + 0.1 * rng_normal();
    assert_int_equal(spec_feed(s, x, N - 1), 0);
    assert_int_equal(spec_psd(s, psd, N / 2 + 1), TD_EUNAVAIL); /* one sample short */
    assert_int_equal(spec_feed(s, x + N - 1, 200 - (N - 1)), 0);
    assert_int_equal(spec_psd(s, psd, N / 2), TD_EINVAL);
    assert_int_equal(spec_psd(s, NULL, N / 2 + 1), TD_EINVAL);
    assert_int_equal(spec_feed(NULL, x, 1), TD_EINVAL);
    assert_int_equal(spec_feed(s, NULL, 1), TD_EINVAL);
    assert_int_equal(spec_feed(s, NULL, 0), 0);
    int segs = spec_psd(s, psd, N / 2 + 1);
    assert_true(segs > 0);
    double poison[3 * N];
    for (int i = 0; i < 3 * N; i++)
        poison[i] = 1.0;
    poison[2 * N] = NAN;
    assert_int_equal(spec_feed(s, poison, 3 * N), TD_EINVAL);
    poison[2 * N] = -INFINITY;
    assert_int_equal(spec_feed(s, poison, 3 * N), TD_EINVAL);
    assert_int_equal(spec_psd(s, again, N / 2 + 1), segs);
    assert_memory_equal(psd, again, sizeof psd);

    spec_reset(s);
    assert_int_equal(spec_segments(s), 0);
    assert_int_equal(spec_psd(s, again, N / 2 + 1), TD_EUNAVAIL);
    assert_int_equal(spec_feed(s, x, 200), 0);
    assert_int_equal(spec_psd(s, again, N / 2 + 1), segs);
    assert_memory_equal(psd, again, sizeof psd);
    spec_destroy(s);
}

/* Two threads creating, using and destroying estimators of different
 * lengths at once: the planner lock keeps FFTW's planner consistent, and
 * each thread's densities match those of its estimator made alone. */
static void *churn(void *arg)
{
    int base = *(const int *)arg;
    double x[700], p0[200], p1[200];
    for (int i = 0; i < 700; i++)
        x[i] = sin(0.1 * i * base) + cos(0.013 * i * i);
    spec_config_t c = {.fs_hz = 100, .segment = base};
    spec_t *ref = spec_create(&c, NULL, 0);
    if (!ref || spec_feed(ref, x, 700) || spec_psd(ref, p0, 200) <= 0)
        return (void *)1;
    for (int r = 0; r < 150; r++) {
        c.segment = base + r % 5;
        spec_t *s = spec_create(&c, NULL, 0);
        if (!s || spec_feed(s, x, 700) || spec_psd(s, p1, 200) <= 0)
            return (void *)1;
        if (r % 5 == 0 && memcmp(p0, p1, ((size_t)base / 2 + 1) * sizeof *p0) != 0)
            return (void *)1;
        spec_destroy(s);
    }
    spec_destroy(ref);
    return NULL;
}

static void test_threads(void **state)
{
    (void)state;
    int a = 96, b = 250;
    pthread_t ta, tb;
    assert_int_equal(pthread_create(&ta, NULL, churn, &a), 0);
    assert_int_equal(pthread_create(&tb, NULL, churn, &b), 0);
    void *ra, *rb;
    assert_int_equal(pthread_join(ta, &ra), 0);
    assert_int_equal(pthread_join(tb, &rb), 0);
    assert_null(ra);
    assert_null(rb);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sine_peak),
        cmocka_unit_test(test_white_noise),
        cmocka_unit_test(test_parseval),
        cmocka_unit_test(test_batch_invariance),
        cmocka_unit_test(test_moving_average),
        cmocka_unit_test(test_psd_recent),
        cmocka_unit_test(test_bad_input_and_reset),
        cmocka_unit_test(test_threads),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
