/* Welch PSD on FFTW's real-to-complex transform: the contract and the
 * normalisation are in spectrum.h. */
#include "spectrum.h"

#include <fftw3.h>
#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

struct spec {
    spec_config_t cfg;
    int hop;     /* samples between segment starts: N / 2 */
    size_t bins; /* N / 2 + 1 */
    double *win; /* Hann window w[0..N) */
    double s2;   /* sum of w^2 */
    double *buf; /* the open segment, fill samples of N */
    int fill;
    double *in;        /* windowed, detrended segment (FFTW's input) */
    fftw_complex *out; /* its transform, bins values */
    fftw_plan plan;
    double *scale; /* per-bin factor: 2 / (fs S2), 1 / (fs S2) at DC and Nyquist */
    double *sum;   /* cumulative average: sum of the segment spectra */
    double *ring;  /* moving average: the last M segment spectra, M x bins */
    long segments; /* segments in the average */
    long total;    /* segments since reset (the ring's write position) */
};

/* FFTW's planner and its plan destruction share global state. */
static pthread_mutex_t spec_planner_lock = PTHREAD_MUTEX_INITIALIZER;

spec_t *spec_create(const spec_config_t *cfg, char *why, size_t why_len)
{
    if (!cfg || !(cfg->fs_hz > 0) || !isfinite(cfg->fs_hz)) {
        td_why(why, why_len, "fs_hz: must be a finite rate > 0, got %g", cfg ? cfg->fs_hz : NAN);
        return NULL;
    }
    if (cfg->segment < SPEC_MIN_SEGMENT || cfg->segment > SPEC_MAX_SEGMENT) {
        td_why(why, why_len, "segment: must be in [%d, %d] samples, got %d", SPEC_MIN_SEGMENT,
               SPEC_MAX_SEGMENT, cfg->segment);
        return NULL;
    }
    size_t bins = (size_t)cfg->segment / 2 + 1;
    if (cfg->average < 0 || cfg->average > SPEC_MAX_AVERAGE ||
        (size_t)cfg->average * bins > SPEC_MAX_RING) {
        td_why(why, why_len,
               "average: must be 0 (all segments) or 1..%d segments with average * (segment/2 + 1) "
               "<= %d, got %d",
               SPEC_MAX_AVERAGE, SPEC_MAX_RING, cfg->average);
        return NULL;
    }
    spec_t *s = calloc(1, sizeof *s);
    if (!s)
        goto out_oom;
    s->cfg = *cfg;
    int n = cfg->segment;
    s->hop = n / 2;
    s->bins = bins;
    s->win = malloc((size_t)n * sizeof *s->win);
    s->buf = malloc((size_t)n * sizeof *s->buf);
    s->scale = malloc(bins * sizeof *s->scale);
    if (cfg->average > 0)
        s->ring = calloc((size_t)cfg->average * bins, sizeof *s->ring);
    else
        s->sum = calloc(bins, sizeof *s->sum);
    s->in = fftw_malloc((size_t)n * sizeof *s->in);
    s->out = fftw_malloc(bins * sizeof *s->out);
    if (!s->win || !s->buf || !s->scale || !(s->ring || s->sum) || !s->in || !s->out)
        goto out_free_spec;
    /* the periodic (DFT-even) Hann window: 50 % overlapped copies sum to a constant */
    s->s2 = 0;
    for (int i = 0; i < n; i++) {
        s->win[i] = 0.5 * (1.0 - cos(2.0 * M_PI * i / n));
        s->s2 += s->win[i] * s->win[i];
    }
    for (size_t k = 0; k < bins; k++)
        s->scale[k] = 2.0 / (cfg->fs_hz * s->s2);
    s->scale[0] /= 2.0;
    if (n % 2 == 0)
        s->scale[bins - 1] /= 2.0;
    pthread_mutex_lock(&spec_planner_lock);
    s->plan = fftw_plan_dft_r2c_1d(n, s->in, s->out, FFTW_ESTIMATE);
    pthread_mutex_unlock(&spec_planner_lock);
    if (!s->plan)
        goto out_free_spec;
    return s;

out_free_spec:
    spec_destroy(s);
out_oom:
    td_why(why, why_len, "out of memory for a %d-sample spectrum", cfg->segment);
    return NULL;
}

void spec_destroy(spec_t *s)
{
    if (!s)
        return;
    if (s->plan) {
        pthread_mutex_lock(&spec_planner_lock);
        fftw_destroy_plan(s->plan);
        pthread_mutex_unlock(&spec_planner_lock);
    }
    fftw_free(s->in);
    fftw_free(s->out);
    free(s->win);
    free(s->buf);
    free(s->scale);
    free(s->sum);
    free(s->ring);
    free(s);
}

/* The full segment in buf: detrend, window, transform, add to the average. */
static void segment_done(spec_t *s)
{
    int n = s->cfg.segment;
    double mean = 0;
    for (int i = 0; i < n; i++)
        mean += s->buf[i];
    mean /= n;
    for (int i = 0; i < n; i++)
        s->in[i] = s->win[i] * (s->buf[i] - mean);
    fftw_execute(s->plan); /* thread-safe on its own plan and arrays */
    double *dst = s->sum;
    if (s->ring) {
        dst = s->ring + (size_t)(s->total % s->cfg.average) * s->bins;
        for (size_t k = 0; k < s->bins; k++)
            dst[k] = 0;
    }
    for (size_t k = 0; k < s->bins; k++)
        dst[k] += s->scale[k] * (s->out[k][0] * s->out[k][0] + s->out[k][1] * s->out[k][1]);
    s->total++;
    s->segments = s->ring && s->total > s->cfg.average ? s->cfg.average : s->total;
}

int spec_feed(spec_t *s, const double *x, size_t n)
{
    if (!s || (n > 0 && !x))
        return TD_EINVAL;
    for (size_t i = 0; i < n; i++)
        if (!isfinite(x[i]))
            return TD_EINVAL;
    int len = s->cfg.segment;
    while (n > 0) {
        size_t take = (size_t)(len - s->fill);
        if (take > n)
            take = n;
        memcpy(s->buf + s->fill, x, take * sizeof *x);
        s->fill += (int)take;
        x += take;
        n -= take;
        if (s->fill == len) {
            segment_done(s);
            memmove(s->buf, s->buf + s->hop, (size_t)(len - s->hop) * sizeof *s->buf);
            s->fill = len - s->hop;
        }
    }
    return 0;
}

void spec_reset(spec_t *s)
{
    if (!s)
        return;
    s->fill = 0;
    s->segments = 0;
    s->total = 0;
    if (s->sum)
        memset(s->sum, 0, s->bins * sizeof *s->sum);
}

size_t spec_bins(const spec_t *s)
{
    return s->bins;
}

double spec_df(const spec_t *s)
{
    return s->cfg.fs_hz / s->cfg.segment;
}

long spec_segments(const spec_t *s)
{
    return s->segments;
}

int spec_psd(const spec_t *s, double *psd, size_t n)
{
    if (!s || !psd || n < s->bins)
        return TD_EINVAL;
    if (s->segments == 0)
        return TD_EUNAVAIL;
    if (s->sum) {
        for (size_t k = 0; k < s->bins; k++)
            psd[k] = s->sum[k] / (double)s->segments;
    } else {
        for (size_t k = 0; k < s->bins; k++)
            psd[k] = 0;
        for (long m = 0; m < s->segments; m++) {
            const double *row = s->ring + (size_t)m * s->bins;
            for (size_t k = 0; k < s->bins; k++)
                psd[k] += row[k];
        }
        for (size_t k = 0; k < s->bins; k++)
            psd[k] /= (double)s->segments;
    }
    return s->segments > 0x7fffffffL ? 0x7fffffff : (int)s->segments;
}

int spec_psd_recent(const spec_t *s, long k, double *psd, size_t n)
{
    if (!s || !psd || n < s->bins || k < 1)
        return TD_EINVAL;
    if (s->segments == 0)
        return TD_EUNAVAIL;
    if (k > s->segments || (!s->ring && k != s->segments))
        return TD_EINVAL;
    if (!s->ring)
        return spec_psd(s, psd, n);
    for (size_t j = 0; j < s->bins; j++)
        psd[j] = 0;
    /* the newest segment is at (total - 1) mod M, the k-th newest at (total - k) mod M */
    for (long m = 1; m <= k; m++) {
        const double *row = s->ring + (size_t)((s->total - m) % s->cfg.average) * s->bins;
        for (size_t j = 0; j < s->bins; j++)
            psd[j] += row[j];
    }
    for (size_t j = 0; j < s->bins; j++)
        psd[j] /= (double)k;
    return k > 0x7fffffffL ? 0x7fffffff : (int)k;
}
