/* Streaming rainflow cycle counting, ASTM E1049-85 section 5.4.4 (the
 * three-point method, with the starting-point rule: a range that holds the
 * record's starting point counts as a half cycle when it closes). Samples
 * arrive in batches of any size; a hysteresis gate extracts the turning
 * points, and the residue (the points not yet closed) is kept across batches,
 * so a stream yields the same cycles however it is cut. Pure computation:
 * one owner, no threads, no allocation after rf_create. */
#ifndef TORSION_RAINFLOW_H
#define TORSION_RAINFLOW_H

#include <stddef.h>

/* One counted cycle, in the units of the signal. */
typedef struct {
    double range; /* |peak - valley|, >= 0 */
    double mean;  /* (peak + valley) / 2 */
    double count; /* 1 (a closed cycle) or 0.5 (a half cycle) */
} rf_cycle_t;

/* Receives each cycle as it is counted; must not call back into the same rf_t. */
typedef void (*rf_sink_fn)(void *ctx, const rf_cycle_t *c);

typedef struct rf rf_t;

#define RF_RESIDUE_DEFAULT 1024 /* residue capacity of rf_create(0, ...), points */

/* A counter with an empty record.
 * gate: the hysteresis gate, in the signal's units (>= 0, finite): a turning
 *   point is confirmed only once the signal has come back from it by more
 *   than gate; smaller reversals are ignored (noise, a plateau's ripple).
 *   0 keeps every strict reversal. The record's first sample is its first
 *   turning point (as in the standard's examples).
 * residue_cap: points the residue may hold (0: RF_RESIDUE_DEFAULT; at least 3).
 *   The residue's ranges decrease strictly, so it is short for any real
 *   signal; should it fill, its oldest range is counted as a half cycle and
 *   its starting point moved on (counted in rf_stats.overflows), which keeps
 *   the result independent of the batch boundaries.
 * Returns NULL on bad arguments or out of memory. */
rf_t *rf_create(double gate, size_t residue_cap);
void rf_destroy(rf_t *r); /* NULL accepted */

/* Feeds n samples x[0..n) (x may be NULL when n is 0); each closed cycle or
 * half cycle goes to sink(ctx, ...) before rf_feed returns (sink may be
 * NULL: cycles are then counted in the statistics only). Non-finite samples
 * are skipped and counted. No allocation. */
void rf_feed(rf_t *r, const double *x, size_t n, rf_sink_fn sink, void *ctx);

/* Counts what is left as if the record ended now: the pending extremum is
 * read as the record's last turning point (it may close cycles, full or
 * half, as any turning point does), then each range not yet counted is a
 * half cycle (ASTM 5.4.4 step 6); all of them go to sink. The streaming
 * state is unchanged: rf_feed continues the record as if rf_residue had not
 * been called, and the statistics do not count these cycles.
 * Returns the number of cycles (full and half) sent. */
size_t rf_residue(rf_t *r, rf_sink_fn sink, void *ctx);

/* Forgets the record (a new start-up, a gap in the data); keeps gate and capacity. */
void rf_reset(rf_t *r);

typedef struct {
    long samples;       /* finite samples fed */
    long skipped;       /* non-finite samples skipped */
    long turning_points;/* confirmed turning points (the pending one excluded) */
    long full_cycles;   /* closed cycles sent */
    long half_cycles;   /* half cycles sent by rf_feed (the starting-point rule, overflows) */
    long overflows;     /* half cycles forced by a full residue */
    size_t residue;     /* points in the residue now */
} rf_stats_t;

void rf_stats(const rf_t *r, rf_stats_t *st);

/* A bounded buffer sink: rf_buf_sink(buf, c) stores c while there is room
 * and counts the rest in dropped. The caller owns cycles[cap]. */
typedef struct {
    rf_cycle_t *cycles;
    size_t cap, n;
    size_t dropped;
} rf_buf_t;

void rf_buf_sink(void *buf, const rf_cycle_t *c);

#endif
