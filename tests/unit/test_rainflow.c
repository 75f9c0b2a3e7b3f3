/* Rainflow counting (monitor/rainflow.h) against ASTM E1049-85's worked
 * example, a constant-amplitude sine, the hysteresis gate, and the
 * invariance of the counted cycles to the batch boundaries. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "monitor/rainflow.h"

#define MAXC 20000

typedef struct {
    rf_cycle_t c[MAXC];
    rf_buf_t b;
} list_t;

static list_t *list_new(void)
{
    list_t *l = calloc(1, sizeof *l);
    assert_non_null(l);
    l->b.cycles = l->c;
    l->b.cap = MAXC;
    return l;
}

/* Feeds x[0..n) in batches of sizes cut[0], cut[1], ... (cycled; NULL: one
 * batch), then counts the residue, into l. */
static void count(rf_t *r, const double *x, size_t n, const size_t *cut, size_t ncut, list_t *l)
{
    size_t i = 0, k = 0;
    while (i < n) {
        size_t m = cut ? cut[k++ % ncut] : n;
        if (m > n - i)
            m = n - i;
        rf_feed(r, x + i, m, rf_buf_sink, &l->b);
        i += m;
    }
    rf_residue(r, rf_buf_sink, &l->b);
}

static double total_count(const list_t *l, double range, double tol)
{
    double s = 0;
    for (size_t i = 0; i < l->b.n; i++)
        if (fabs(l->c[i].range - range) <= tol)
            s += l->c[i].count;
    return s;
}

/* ASTM E1049-85 Fig. 6 / Table 4 (section 5.4.4), points A..I =
 * -2, 1, -3, 5, -1, 3, -4, 4, -2, worked by hand, S the starting point:
 *   A,B,C: X=|C-B|=4 >= Y=|B-A|=3, Y holds S -> A-B half (3, mean -0.5); S=B
 *   B,C,D: X=8 >= Y=4, Y holds S           -> B-C half (4, mean -1);   S=C
 *   C,D,E: X=6 < Y=8;  D,E,F: X=4 < Y=6
 *   E,F,G: X=7 >= Y=4, no S                -> E-F full (4, mean 1); E, F out
 *   C,D,G: X=9 >= Y=8, Y holds S           -> C-D half (8, mean 1);    S=D
 *   D,G,H: X=8 < Y=9;  G,H,I: X=6 < Y=8; end of data:
 *   residue D-G, G-H, H-I                  -> halves (9, 0.5), (8, 0), (6, 1)
 * Table 4: range 3: 0.5, 4: 1.5, 6: 0.5, 8: 1.0, 9: 0.5 (5, 7, 10: 0). */
static const double astm[] = {-2, 1, -3, 5, -1, 3, -4, 4, -2};
static const rf_cycle_t astm_cycles[] = {
    {3, -0.5, 0.5}, {4, -1, 0.5}, {4, 1, 1.0}, {8, 1, 0.5}, /* while streaming */
    {9, 0.5, 0.5},  {8, 0, 0.5},  {6, 1, 0.5},              /* the residue */
};

static void assert_cycles_equal(const list_t *a, const rf_cycle_t *c, size_t n)
{
    assert_int_equal(a->b.n, n);
    for (size_t i = 0; i < n; i++) {
        assert_true(a->c[i].range == c[i].range);
        assert_true(a->c[i].mean == c[i].mean);
        assert_true(a->c[i].count == c[i].count);
    }
}

static void test_astm_example(void **state)
{
    (void)state;
    rf_t *r = rf_create(0, 0);
    list_t *l = list_new();
    rf_stats_t st;

    assert_non_null(r);
    rf_feed(r, astm, 9, rf_buf_sink, &l->b);
    assert_int_equal(l->b.n, 4); /* the four counted while streaming */
    assert_cycles_equal(l, astm_cycles, 4);
    rf_stats(r, &st);
    assert_int_equal(st.samples, 9);
    assert_int_equal(st.turning_points, 8); /* I is still pending */
    assert_int_equal(st.full_cycles, 1);
    assert_int_equal(st.half_cycles, 3);
    assert_int_equal(st.residue, 3); /* D, G, H (I waits for its confirmation) */
    assert_int_equal(rf_residue(r, rf_buf_sink, &l->b), 3);
    assert_cycles_equal(l, astm_cycles, 7);
    /* the published table */
    assert_true(total_count(l, 3, 0) == 0.5);
    assert_true(total_count(l, 4, 0) == 1.5);
    assert_true(total_count(l, 5, 0) == 0);
    assert_true(total_count(l, 6, 0) == 0.5);
    assert_true(total_count(l, 7, 0) == 0);
    assert_true(total_count(l, 8, 0) == 1.0);
    assert_true(total_count(l, 9, 0) == 0.5);
    assert_true(total_count(l, 10, 0) == 0);
    rf_destroy(r);
    free(l);
}

/* rf_residue leaves the streaming state alone: twice in a row gives the
 * same cycles, and the record continued afterwards counts as if it had
 * never been called. */
static void test_residue_keeps_state(void **state)
{
    (void)state;
    const double more[] = {6, -5, 2, -1};
    double all[13];
    rf_t *r = rf_create(0, 0), *ref = rf_create(0, 0);
    list_t *a = list_new(), *b = list_new(), *l = list_new(), *m = list_new();
    rf_stats_t s1, s2;

    memcpy(all, astm, sizeof astm);
    memcpy(all + 9, more, sizeof more);
    rf_feed(r, astm, 9, NULL, NULL);
    rf_stats(r, &s1);
    rf_residue(r, rf_buf_sink, &a->b);
    rf_residue(r, rf_buf_sink, &b->b);
    rf_stats(r, &s2);
    assert_memory_equal(&s1, &s2, sizeof s1);
    assert_int_equal(a->b.n, 3);
    assert_cycles_equal(b, a->c, a->b.n);

    /* continued: the cycles after the interruption equal a straight count's */
    rf_feed(r, more, 4, rf_buf_sink, &l->b);
    rf_residue(r, rf_buf_sink, &l->b);
    count(ref, all, 13, NULL, 0, m);
    assert_true(m->b.n > 4);
    assert_int_equal(l->b.n + 4, m->b.n);
    assert_cycles_equal(l, m->c + 4, l->b.n);

    /* an empty record and a single sample have no residue */
    rf_reset(r);
    assert_int_equal(rf_residue(r, rf_buf_sink, &a->b), 0);
    rf_feed(r, astm, 1, NULL, NULL);
    assert_int_equal(rf_residue(r, rf_buf_sink, &a->b), 0);
    rf_destroy(r);
    rf_destroy(ref);
    free(a);
    free(b);
    free(l);
    free(m);
}

/* A cosine of amplitude A over N whole periods starts and ends on a peak:
 * 2N + 1 turning points, 2N ranges of 2A, so N cycles of range 2A in all
 * (ASTM 5.4.4 counts equal ranges beside the starting point as halves). */
static void test_sine(void **state)
{
    (void)state;
    const double A = 3.5, off = 1.25;
    const int N = 50, per = 40;
    size_t n = (size_t)N * per + 1;
    double *x = malloc(n * sizeof *x);
    list_t *l = list_new();
    rf_t *r = rf_create(1e-9, 0);
    double sum = 0;

    assert_non_null(x);
    for (size_t i = 0; i < n; i++)
        x[i] = off + A * cos(2 * M_PI * (double)i / per);
    count(r, x, n, NULL, 0, l);
    for (size_t i = 0; i < l->b.n; i++) {
        assert_true(fabs(l->c[i].range - 2 * A) < 1e-9);
        assert_true(fabs(l->c[i].mean - off) < 1e-9);
        sum += l->c[i].count;
    }
    assert_true(sum == N);
    assert_true(total_count(l, 2 * A, 1e-9) == N);
    rf_destroy(r);
    free(l);
    free(x);
}

/* The gate: a triangle of amplitude 1 with ripple of 0.1 peak to peak
 * counts as the clean triangle with gate 0.2; with gate 0 the ripple adds
 * small cycles. */
static void test_gate(void **state)
{
    (void)state;
    enum { n = 801 };
    double clean[n], rip[n];
    list_t *a = list_new(), *b = list_new(), *c = list_new();
    rf_t *r0 = rf_create(0.2, 0), *r1 = rf_create(0.2, 0), *r2 = rf_create(0, 0);

    for (int i = 0; i < n; i++) {
        double ph = fmod(i, 200.0) / 200.0; /* triangle period 200 samples */
        clean[i] = ph < 0.5 ? -1 + 4 * ph : 3 - 4 * ph;
        rip[i] = clean[i] + ((i % 4 == 1) ? 0.1 : 0);
    }
    count(r0, clean, n, NULL, 0, a);
    count(r1, rip, n, NULL, 0, b);
    count(r2, rip, n, NULL, 0, c);
    assert_true(total_count(a, 2, 1e-12) == 4);
    /* the gated ripple's peaks are higher by at most the ripple */
    assert_int_equal(b->b.n, a->b.n);
    for (size_t i = 0; i < a->b.n; i++) {
        assert_true(fabs(b->c[i].range - a->c[i].range) <= 0.1 + 1e-12);
        assert_true(b->c[i].count == a->c[i].count);
    }
    assert_true(c->b.n > 100); /* every ripple reversal counted without the gate */
    /* non-finite samples are skipped: the same cycles as without them */
    {
        double gap[n + 3];
        rf_stats_t st;
        list_t *d = list_new();
        memcpy(gap, clean, 100 * sizeof(double));
        gap[100] = NAN;
        gap[101] = INFINITY;
        gap[102] = -INFINITY;
        memcpy(gap + 103, clean + 100, (n - 100) * sizeof(double));
        rf_reset(r0);
        count(r0, gap, n + 3, NULL, 0, d);
        rf_stats(r0, &st);
        assert_int_equal(st.skipped, 3);
        assert_int_equal(st.samples, n);
        assert_cycles_equal(d, a->c, a->b.n);
        free(d);
    }
    rf_destroy(r0);
    rf_destroy(r1);
    rf_destroy(r2);
    free(a);
    free(b);
    free(c);
}

static uint64_t lcg(uint64_t *s)
{
    *s = *s * 6364136223846793005ULL + 1442695040888963407ULL;
    return *s >> 11;
}

/* Random streams, every cut: batches of 1, 2, 3, 7, 64, random sizes and
 * one batch give identical cycles (bit for bit), with and without a gate,
 * and with a residue so small that it overflows. */
static void test_batch_invariance(void **state)
{
    (void)state;
    enum { n = 5000 };
    static double x[n];
    static const size_t cuts[][4] = {{1}, {2}, {3}, {7}, {64}, {1, 999, 5, 13}};
    static const size_t ncuts[] = {1, 1, 1, 1, 1, 4};
    size_t rnd[64];
    uint64_t seed = 12345;
    const double gates[] = {0, 0.05, 0.3};
    const size_t caps[] = {0, 3, 5};

    for (int i = 0; i < n; i++) /* a random walk with random-amplitude sines */
        x[i] = (i ? x[i - 1] : 0) + ((double)(lcg(&seed) % 2001) / 1000.0 - 1.0) * 0.3 +
               0.5 * sin(i * 0.37);
    for (int k = 0; k < 64; k++)
        rnd[k] = 1 + lcg(&seed) % 300;
    for (size_t g = 0; g < 3; g++)
        for (size_t c = 0; c < 3; c++) {
            list_t *ref = list_new();
            rf_t *r = rf_create(gates[g], caps[c]);
            rf_stats_t st;
            assert_non_null(r);
            count(r, x, n, NULL, 0, ref);
            assert_true(ref->b.n > 100);
            assert_int_equal(ref->b.dropped, 0);
            rf_stats(r, &st);
            if (caps[c] == 3)
                assert_true(st.overflows > 0);
            for (size_t k = 0; k <= 6; k++) {
                list_t *l = list_new();
                rf_reset(r);
                if (k < 6)
                    count(r, x, n, cuts[k], ncuts[k], l);
                else
                    count(r, x, n, rnd, 64, l);
                assert_cycles_equal(l, ref->c, ref->b.n);
                free(l);
            }
            rf_destroy(r);
            free(ref);
        }
}

/* A residue that fills: ranges 19, 17, 15, ... never close; with capacity 3
 * the oldest range leaves as a half cycle each time (counted), and the
 * total count over all ranges stays (points - 1) / 2. */
static void test_overflow(void **state)
{
    (void)state;
    const double x[] = {10, -9, 8, -7, 6, -5, 4, -3};
    list_t *a = list_new(), *b = list_new();
    rf_t *big = rf_create(0, 0), *small = rf_create(0, 3);
    rf_stats_t st;

    count(big, x, 8, NULL, 0, a);
    count(small, x, 8, NULL, 0, b);
    rf_stats(small, &st);
    assert_true(st.overflows > 0);
    assert_int_equal(a->b.n, 7); /* all halves, from the residue */
    assert_int_equal(b->b.n, 7);
    for (size_t i = 0; i < 7; i++) {
        assert_true(a->c[i].count == 0.5);
        assert_true(b->c[i].count == 0.5);
        assert_true(a->c[i].range == b->c[i].range);
    }
    rf_destroy(big);
    rf_destroy(small);
    free(a);
    free(b);
}

static void test_create_and_buffer(void **state)
{
    (void)state;
    rf_cycle_t two[2];
    rf_buf_t b = {two, 2, 0, 0};
    rf_t *r;

    assert_null(rf_create(-1, 0));
    assert_null(rf_create(NAN, 0));
    assert_null(rf_create(INFINITY, 0));
    assert_null(rf_create(0, 2));
    rf_destroy(NULL);
    r = rf_create(0, 0);
    rf_feed(r, NULL, 0, rf_buf_sink, &b);
    rf_feed(r, astm, 9, rf_buf_sink, &b); /* 4 cycles into room for 2 */
    assert_int_equal(b.n, 2);
    assert_int_equal(b.dropped, 2);
    assert_true(two[0].range == 3 && two[1].range == 4);
    rf_destroy(r);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_astm_example),     cmocka_unit_test(test_residue_keeps_state),
        cmocka_unit_test(test_sine),             cmocka_unit_test(test_gate),
        cmocka_unit_test(test_batch_invariance), cmocka_unit_test(test_overflow),
        cmocka_unit_test(test_create_and_buffer),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
