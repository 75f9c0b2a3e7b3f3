/* Per-bucket min/max/mean of every channel (see envelope.h). */
#include "monitor/envelope.h"

#include <math.h>
#include <stdlib.h>

#include "common/err.h"

struct envelope {
    double bucket_s;
    size_t keep;            /* capacity of ring */
    envelope_bucket_t *ring; /* closed buckets, oldest at head */
    size_t head, count;

    /* the open bucket */
    int open;    /* a frame has opened it */
    long long k; /* its index: t0 = k * bucket_s */
    unsigned long frames;
    unsigned long n[FRAME_N_CHANNELS];
    double sum[FRAME_N_CHANNELS], min[FRAME_N_CHANNELS], max[FRAME_N_CHANNELS];
};

envelope_t *envelope_create(double bucket_s, size_t keep, char *why, size_t why_len)
{
    if (!(bucket_s >= 0.001 && bucket_s <= 60)) {
        td_why(why, why_len, "envelope: bucket_s %g is out of [0.001, 60] s", bucket_s);
        return NULL;
    }
    if (keep < 1 || keep > ENVELOPE_KEEP_MAX) {
        td_why(why, why_len, "envelope: keep %zu is out of [1, %d]", keep, ENVELOPE_KEEP_MAX);
        return NULL;
    }
    envelope_t *e = calloc(1, sizeof *e);
    if (!e)
        goto fail;
    e->ring = calloc(keep, sizeof *e->ring);
    if (!e->ring)
        goto fail_e;
    e->bucket_s = bucket_s;
    e->keep = keep;
    return e;

fail_e:
    free(e);
fail:
    td_why(why, why_len, "envelope: out of memory");
    return NULL;
}

void envelope_destroy(envelope_t *e)
{
    if (!e)
        return;
    free(e->ring);
    free(e);
}

static void open_bucket(envelope_t *e, long long k)
{
    e->open = 1;
    e->k = k;
    e->frames = 0;
    for (int c = 0; c < FRAME_N_CHANNELS; c++) {
        e->n[c] = 0;
        e->sum[c] = 0;
        e->min[c] = INFINITY;
        e->max[c] = -INFINITY;
    }
}

static void close_bucket(envelope_t *e)
{
    if (!e->open || e->frames == 0)
        return;
    size_t at = (e->head + e->count) % e->keep;
    if (e->count == e->keep) { /* full: the oldest goes */
        at = e->head;
        e->head = (e->head + 1) % e->keep;
    } else {
        e->count++;
    }
    envelope_bucket_t *b = &e->ring[at];
    b->t0 = (double)e->k * e->bucket_s;
    b->t1 = (double)(e->k + 1) * e->bucket_s;
    b->frames = e->frames;
    for (int c = 0; c < FRAME_N_CHANNELS; c++) {
        if (e->n[c] == 0) {
            b->min[c] = b->max[c] = b->mean[c] = NAN;
        } else {
            b->min[c] = e->min[c];
            b->max[c] = e->max[c];
            b->mean[c] = e->sum[c] / (double)e->n[c];
        }
    }
    e->open = 0;
}

void envelope_feed(envelope_t *e, const frame_t *f, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        double t = f[i].t;
        if (!isfinite(t))
            continue;
        /* floor(t / bucket_s), in whole buckets; |t| of Unix time keeps this exact enough */
        long long k = (long long)floor(t / e->bucket_s);
        if (!e->open || k != e->k) {
            close_bucket(e);
            open_bucket(e, k);
        }
        e->frames++;
        for (int c = 0; c < FRAME_N_CHANNELS; c++) {
            double v = f[i].v[c];
            if (!isfinite(v))
                continue;
            e->n[c]++;
            e->sum[c] += v;
            if (v < e->min[c])
                e->min[c] = v;
            if (v > e->max[c])
                e->max[c] = v;
        }
    }
}

size_t envelope_since(const envelope_t *e, double after_t0, envelope_bucket_t *out, size_t max)
{
    /* the buckets are in arrival order; after a clock step back t0 is not
     * monotonic, so count from the newest back while t0 > after_t0 */
    size_t take = 0;
    while (take < e->count && take < max) {
        const envelope_bucket_t *b = &e->ring[(e->head + e->count - 1 - take) % e->keep];
        if (!(b->t0 > after_t0))
            break;
        take++;
    }
    for (size_t i = 0; i < take; i++)
        out[i] = e->ring[(e->head + e->count - take + i) % e->keep];
    return take;
}

double envelope_bucket_s(const envelope_t *e)
{
    return e->bucket_s;
}
