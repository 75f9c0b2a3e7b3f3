/* Rainflow counting, ASTM E1049-85 section 5.4.4 (three-point method with
 * the starting-point rule), fed sample by sample through a turning-point
 * extractor with a hysteresis gate. */
#include "rainflow.h"

#include <math.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

struct rf {
    double gate;   /* hysteresis gate, signal units */
    size_t cap;    /* residue capacity, points */
    double *stack; /* residue: stack[0] is the starting point S; ranges decrease strictly */
    size_t n;
    double *scratch; /* cap + 1 points for rf_residue */
    bool started;    /* the first sample (the first turning point) has been seen */
    int dir;         /* +1 rising, -1 falling, 0 not yet moved beyond the gate */
    double cand;     /* extremum of the current excursion (the pending turning point) */
    rf_stats_t st;
};

rf_t *rf_create(double gate, size_t residue_cap)
{
    rf_t *r;

    if (!isfinite(gate) || gate < 0)
        return NULL;
    if (residue_cap == 0)
        residue_cap = RF_RESIDUE_DEFAULT;
    if (residue_cap < 3 || residue_cap > ((size_t)1 << 24))
        return NULL;
    if (!(r = calloc(1, sizeof *r)))
        return NULL;
    r->gate = gate;
    r->cap = residue_cap;
    r->stack = malloc(residue_cap * sizeof *r->stack);
    r->scratch = malloc((residue_cap + 1) * sizeof *r->scratch);
    if (!r->stack || !r->scratch) {
        rf_destroy(r);
        return NULL;
    }
    return r;
}

void rf_destroy(rf_t *r)
{
    if (!r)
        return;
    free(r->stack);
    free(r->scratch);
    free(r);
}

void rf_reset(rf_t *r)
{
    r->n = 0;
    r->started = false;
    r->dir = 0;
    r->cand = 0;
    memset(&r->st, 0, sizeof r->st);
}

static void emit(rf_sink_fn sink, void *ctx, double a, double b, double count)
{
    rf_cycle_t c = {fabs(a - b), 0.5 * (a + b), count};

    if (sink)
        sink(ctx, &c);
}

/* ASTM E1049-85 5.4.4 steps 2-5 on the stack s[0..*n) after a point was
 * pushed: X the newest range, Y the one before; while X >= Y, Y is counted,
 * a half cycle when it holds the starting point s[0], else a full cycle.
 * Returns the cycles counted; *full and *half (if not NULL) add up each kind. */
static size_t close_ranges(double *s, size_t *n, rf_sink_fn sink, void *ctx, long *full,
                           long *half)
{
    size_t k = *n, sent = 0;

    while (k >= 3) {
        double X = fabs(s[k - 1] - s[k - 2]);
        double Y = fabs(s[k - 2] - s[k - 3]);
        if (X < Y)
            break;
        if (k == 3) { /* step 5: Y holds S: half cycle, S moves to Y's second point */
            emit(sink, ctx, s[0], s[1], 0.5);
            s[0] = s[1];
            s[1] = s[2];
            k = 2;
            if (half)
                (*half)++;
        } else { /* step 4: a closed cycle; its peak and valley leave the residue */
            emit(sink, ctx, s[k - 3], s[k - 2], 1.0);
            s[k - 3] = s[k - 1];
            k -= 2;
            if (full)
                (*full)++;
        }
        sent++;
    }
    *n = k;
    return sent;
}

static void push(rf_t *r, double tp, rf_sink_fn sink, void *ctx)
{
    if (r->n == r->cap) { /* full: the oldest range becomes a half cycle */
        emit(sink, ctx, r->stack[0], r->stack[1], 0.5);
        memmove(r->stack, r->stack + 1, (r->n - 1) * sizeof *r->stack);
        r->n--;
        r->st.half_cycles++;
        r->st.overflows++;
    }
    r->stack[r->n++] = tp;
    r->st.turning_points++;
    close_ranges(r->stack, &r->n, sink, ctx, &r->st.full_cycles, &r->st.half_cycles);
}

void rf_feed(rf_t *r, const double *x, size_t n, rf_sink_fn sink, void *ctx)
{
    for (size_t i = 0; i < n; i++) {
        double v = x[i];
        if (!isfinite(v)) {
            r->st.skipped++;
            continue;
        }
        r->st.samples++;
        if (!r->started) { /* the record's first point is its first turning point */
            r->started = true;
            r->cand = v;
            r->dir = 0;
            push(r, v, sink, ctx);
            continue;
        }
        if (r->dir == 0) {
            if (v - r->cand > r->gate) {
                r->dir = 1;
                r->cand = v;
            } else if (r->cand - v > r->gate) {
                r->dir = -1;
                r->cand = v;
            }
        } else if (r->dir > 0) {
            if (v > r->cand)
                r->cand = v;
            else if (r->cand - v > r->gate) { /* the peak is confirmed */
                push(r, r->cand, sink, ctx);
                r->dir = -1;
                r->cand = v;
            }
        } else {
            if (v < r->cand)
                r->cand = v;
            else if (v - r->cand > r->gate) { /* the valley is confirmed */
                push(r, r->cand, sink, ctx);
                r->dir = 1;
                r->cand = v;
            }
        }
    }
}

size_t rf_residue(rf_t *r, rf_sink_fn sink, void *ctx)
{
    size_t k = r->n, sent;

    memcpy(r->scratch, r->stack, k * sizeof *r->stack);
    if (r->started && r->dir != 0) /* the pending extremum ends the record */
        r->scratch[k++] = r->cand;
    sent = close_ranges(r->scratch, &k, sink, ctx, NULL, NULL);
    for (size_t i = 0; i + 1 < k; i++) /* step 6 */
        emit(sink, ctx, r->scratch[i], r->scratch[i + 1], 0.5);
    return sent + (k > 1 ? k - 1 : 0);
}

void rf_stats(const rf_t *r, rf_stats_t *st)
{
    *st = r->st;
    st->residue = r->n;
}

void rf_buf_sink(void *buf, const rf_cycle_t *c)
{
    rf_buf_t *b = buf;

    if (b->n < b->cap)
        b->cycles[b->n++] = *c;
    else
        b->dropped++;
}
