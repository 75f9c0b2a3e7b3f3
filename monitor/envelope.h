/* The envelope of the 1 kHz frames for live charts: per time bucket (100 ms
 * by default) the minimum, maximum and mean of every channel, so that a chart
 * fed 10 times a second still shows a 40-50 Hz oscillation's full swing
 * instead of 10 Hz point samples that alias it.
 *
 * Buckets are aligned to whole multiples of bucket_s in Unix time (bucket k
 * covers [k bucket_s, (k+1) bucket_s)), so two feeds of the same frames cut
 * into different batches give the same buckets, and a client can tell buckets
 * apart by their start. A bucket is closed, and only then visible, when a
 * frame of a later bucket arrives; the last `keep` closed buckets are kept.
 *
 * Not thread-safe: one owner (the monitor, under its lock). No allocation
 * after envelope_create. */
#ifndef TORSION_ENVELOPE_H
#define TORSION_ENVELOPE_H

#include <stddef.h>

#include "common/frame.h"

#define ENVELOPE_KEEP_MAX 4096 /* upper bound of keep */

typedef struct {
    double t0, t1;                  /* the bucket's interval, Unix s: [t0, t1) */
    unsigned long frames;           /* frames that fell in it */
    double min[FRAME_N_CHANNELS];   /* per channel, over its finite values; NaN if none */
    double max[FRAME_N_CHANNELS];
    double mean[FRAME_N_CHANNELS];
} envelope_bucket_t;

typedef struct envelope envelope_t;

/* bucket_s in [0.001, 60] s, keep in [1, ENVELOPE_KEEP_MAX]; NULL with why
 * otherwise or when out of memory. */
envelope_t *envelope_create(double bucket_s, size_t keep, char *why, size_t why_len);
void envelope_destroy(envelope_t *e); /* NULL accepted */

/* Feeds n frames in time order. A frame of a later bucket closes the open one
 * (empty buckets in between are not made: a gap in the frames is a gap in the
 * buckets). A frame earlier than the open bucket (the clock or a start-up
 * went back) closes the open bucket and opens the frame's. Non-finite values
 * are left out of their channel's figures; frames with a non-finite t are
 * ignored. */
void envelope_feed(envelope_t *e, const frame_t *f, size_t n);

/* Copies the closed buckets whose t0 is later than after_t0, oldest first,
 * into out: at most max of them, the newest when there are more. Returns how
 * many. after_t0 = -INFINITY (or 0) takes all that are kept. */
size_t envelope_since(const envelope_t *e, double after_t0, envelope_bucket_t *out, size_t max);

/* The bucket length, s. */
double envelope_bucket_s(const envelope_t *e);

#endif
