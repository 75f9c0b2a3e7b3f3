/* Statistics of a signal over consecutive windows of fixed length in time
 * (tumbling windows): minimum, maximum, peak-to-peak, mean and RMS of each
 * completed window. Pure computation, one owner, no allocation. */
#ifndef TORSION_WINDOW_H
#define TORSION_WINDOW_H

#include <stdbool.h>

typedef struct {
    double t0, t1;       /* the window's first and last sample times, s */
    long n;              /* samples in it */
    double min, max, pp; /* pp = max - min */
    double mean, rms;
} win_stats_t;

typedef struct {
    double span_s;  /* window length, s */
    double t_start; /* time of the window's first sample */
    double lo, hi, sum, sumsq;
    long n;
} win_t;

/* An empty window sequence of span_s seconds (> 0). */
void win_init(win_t *w, double span_s);

/* Adds sample x at time t (s; non-decreasing). A window spans [t_start,
 * t_start + span_s): when t lies beyond it, the window is closed, its
 * statistics go to *done and true is returned, and the sample starts the
 * next window. Non-finite samples are skipped (not counted). */
bool win_add(win_t *w, double t, double x, win_stats_t *done);

/* Forgets the open window (a new start-up, a gap in the data). */
void win_reset(win_t *w);

#endif
