/* The frame ring between the engine and the storage writer (daemon/ring.h):
 * ring_used, the frames pushed and not yet popped, which the writer reports
 * as its lag and the engine compares with 3/4 of the capacity (holding a fast
 * simulation back): 0 when empty, the capacity when full (a push then drops
 * and counts, and changes nothing), exact across the wrap of the indices,
 * and within [0, cap] as either side sees it while the other works. */
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "daemon/ring.h"

static frame_t frame(double t)
{
    frame_t f;
    memset(&f, 0, sizeof f);
    f.t = t;
    f.plant_t = t;
    return f;
}

static void test_used_single(void **state)
{
    (void)state;
    ring_t r;
    assert_int_equal(ring_init(&r, 5), 0);
    assert_int_equal(r.cap, 8); /* rounded up to a power of two */
    assert_int_equal(ring_used(&r), 0);
    frame_t f = frame(1), g;
    for (int i = 1; i <= 3; i++) {
        f.t = i;
        assert_true(ring_push(&r, &f));
        assert_int_equal(ring_used(&r), (size_t)i);
    }
    assert_true(ring_pop(&r, &g));
    assert_true(g.t == 1);
    assert_int_equal(ring_used(&r), 2);
    for (int i = 4; i <= 9; i++) { /* to full */
        f.t = i;
        assert_true(ring_push(&r, &f));
    }
    assert_int_equal(ring_used(&r), r.cap);
    f.t = 10;
    assert_false(ring_push(&r, &f)); /* full: dropped, counted, nothing changed */
    assert_int_equal(ring_used(&r), r.cap);
    assert_int_equal(atomic_load(&r.dropped), 1);
    for (size_t k = r.cap; k > 0; k--) {
        assert_true(ring_pop(&r, &g));
        assert_int_equal(ring_used(&r), k - 1);
    }
    assert_true(g.t == 9);
    assert_false(ring_pop(&r, &g)); /* empty: no change */
    assert_int_equal(ring_used(&r), 0);
    /* many wraps of the slot index: the count stays exact */
    double next_in = 100, next_out = 100;
    for (int round = 0; round < 1000; round++) {
        int in = 1 + round % 8, out = 1 + (round * 5) % 8;
        for (int i = 0; i < in && ring_used(&r) < r.cap; i++) {
            f.t = next_in++;
            assert_true(ring_push(&r, &f));
        }
        size_t before = ring_used(&r);
        int popped = 0;
        for (int i = 0; i < out && ring_pop(&r, &g); i++) {
            assert_true(g.t == next_out++); /* in order */
            popped++;
        }
        assert_int_equal(ring_used(&r), before - (size_t)popped);
        assert_true(ring_used(&r) == (size_t)(next_in - next_out));
    }
    ring_free(&r);
    assert_null(r.buf);
}

/* One producer, one consumer, as the engine and the writer. */
enum { N = 200000 };
static ring_t R;
static atomic_int bad_used; /* a ring_used outside [0, cap] seen */

static void *producer(void *arg)
{
    (void)arg;
    for (int i = 0; i < N; i++) {
        frame_t f = frame(i);
        ring_push(&R, &f);
        size_t u = ring_used(&R);
        if (u > R.cap)
            atomic_store(&bad_used, 1);
    }
    return NULL;
}

static void test_used_two_threads(void **state)
{
    (void)state;
    assert_int_equal(ring_init(&R, 1 << 8), 0);
    atomic_store(&bad_used, 0);
    pthread_t t;
    assert_int_equal(pthread_create(&t, NULL, producer, NULL), 0);
    long popped = 0;
    double last = -1;
    frame_t g;
    /* until the producer has pushed or dropped all N and the ring is empty */
    for (;;) {
        size_t u = ring_used(&R);
        if (u > R.cap)
            atomic_store(&bad_used, 1);
        if (ring_pop(&R, &g)) {
            assert_true(g.t > last); /* in order (dropped ones missing) */
            last = g.t;
            popped++;
        } else if (popped + (long)atomic_load(&R.dropped) == N) {
            break;
        }
    }
    pthread_join(t, NULL);
    assert_int_equal(atomic_load(&bad_used), 0);
    assert_int_equal(ring_used(&R), 0);
    assert_int_equal(popped + (long)atomic_load(&R.dropped), N);
    ring_free(&R);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_used_single),
        cmocka_unit_test(test_used_two_threads),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
