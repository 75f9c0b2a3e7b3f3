/* Single-producer single-consumer ring of fixed-size frames (lock-free,
 * C11 atomics): the engine thread pushes, the storage writer pops. A full
 * ring drops the newest frame and counts it; the engine never waits. */
#ifndef TORSION_RING_H
#define TORSION_RING_H

#include <stdatomic.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#include "common/frame.h"

typedef struct {
    frame_t *buf;
    size_t cap;          /* a power of two */
    _Atomic size_t head; /* next slot to write (producer) */
    _Atomic size_t tail; /* next slot to read (consumer) */
    _Atomic unsigned long dropped;
} ring_t;

/* cap is rounded up to a power of two; returns 0 or -1 (no memory). The
 * buffer is written once here, so the producer (the engine thread) never
 * takes a page fault on first touch: in a VM one can cost more than a period. */
static inline int ring_init(ring_t *r, size_t cap)
{
    size_t c = 1;
    while (c < cap)
        c <<= 1;
    r->buf = calloc(c, sizeof *r->buf);
    /* volatile: a compiler may fold malloc + memset into calloc, whose pages
     * are mapped lazily */
    volatile unsigned char *p = (volatile unsigned char *)r->buf;
    for (size_t i = 0; p && i < c * sizeof *r->buf; i += 4096)
        p[i] = 0;
    r->cap = c;
    atomic_init(&r->head, 0);
    atomic_init(&r->tail, 0);
    atomic_init(&r->dropped, 0);
    return r->buf ? 0 : -1;
}

static inline void ring_free(ring_t *r)
{
    free(r->buf);
    r->buf = NULL;
}

static inline bool ring_push(ring_t *r, const frame_t *f)
{
    size_t h = atomic_load_explicit(&r->head, memory_order_relaxed);
    size_t t = atomic_load_explicit(&r->tail, memory_order_acquire);
    if (h - t >= r->cap) {
        atomic_fetch_add_explicit(&r->dropped, 1, memory_order_relaxed);
        return false;
    }
    r->buf[h & (r->cap - 1)] = *f;
    atomic_store_explicit(&r->head, h + 1, memory_order_release);
    return true;
}

static inline bool ring_pop(ring_t *r, frame_t *f)
{
    size_t t = atomic_load_explicit(&r->tail, memory_order_relaxed);
    size_t h = atomic_load_explicit(&r->head, memory_order_acquire);
    if (t == h)
        return false;
    *f = r->buf[t & (r->cap - 1)];
    atomic_store_explicit(&r->tail, t + 1, memory_order_release);
    return true;
}

/* Items pushed and not yet popped (0 .. capacity): exact on the producer's or
 * the consumer's thread, a snapshot anywhere else (the writer's lag, the
 * engine's three-quarters check). */
static inline size_t ring_used(ring_t *r)
{
    return atomic_load_explicit(&r->head, memory_order_acquire) -
           atomic_load_explicit(&r->tail, memory_order_acquire);
}

#endif
