/* Tumbling-window statistics (monitor/window.h). */
#include "monitor/window.h"

#include <math.h>

void win_init(win_t *w, double span_s)
{
    w->span_s = span_s;
    win_reset(w);
}

void win_reset(win_t *w)
{
    w->n = 0;
    w->lo = INFINITY;
    w->hi = -INFINITY;
    w->sum = w->sumsq = 0;
    w->t_start = 0;
}

bool win_add(win_t *w, double t, double x, win_stats_t *done)
{
    if (!isfinite(x) || !isfinite(t))
        return false;
    bool closed = false;
    /* a tolerance of a nanosecond: 1000 samples at 1 ms span 0.999 s, and the
     * 1001st at t_start + 1.000 starts the next window */
    if (w->n > 0 && t >= w->t_start + w->span_s - 1e-9) {
        done->t0 = w->t_start;
        done->t1 = w->t_start + w->span_s;
        done->n = w->n;
        done->min = w->lo;
        done->max = w->hi;
        done->pp = w->hi - w->lo;
        done->mean = w->sum / (double)w->n;
        done->rms = sqrt(w->sumsq / (double)w->n);
        closed = true;
        win_reset(w);
    }
    if (w->n == 0)
        w->t_start = t;
    w->n++;
    w->lo = fmin(w->lo, x);
    w->hi = fmax(w->hi, x);
    w->sum += x;
    w->sumsq += x * x;
    return closed;
}
