/* Half-power peak tracking on a PSD and the choice of the modes to track:
 * the contract is in modes_track.h. */
#include "modes_track.h"

#include <math.h>

#include "common/err.h"

/* The vertex of the parabola through (-1, a), (0, b), (1, c): offset in bins
 * (|d| <= 1/2 when b is the largest) and value. */
static void vertex(double a, double b, double c, double *d, double *v)
{
    double den = a - 2 * b + c;
    *d = den < 0 ? 0.5 * (a - c) / den : 0.0;
    *v = b - 0.25 * (a - c) * *d;
}

int mtrack_peak(const double *psd, size_t bins, double df_hz, double f_lo_hz, double f_hi_hz,
                mtrack_peak_t *out, char *why, size_t why_len)
{
    if (!psd || !out || !(df_hz > 0) || !isfinite(df_hz) || bins < 3) {
        td_why(why, why_len, "peak search: no density (df must be > 0 and at least 3 bins)");
        return TD_EINVAL;
    }
    double top = (double)(bins - 1) * df_hz;
    if (!(f_lo_hz > 0) || !(f_hi_hz <= top) || !(f_lo_hz < f_hi_hz)) {
        td_why(why, why_len, "peak search: band [%g, %g] Hz must lie in (0, %g] Hz", f_lo_hz,
               f_hi_hz, top);
        return TD_EINVAL;
    }
    size_t lo = (size_t)ceil(f_lo_hz / df_hz), hi = (size_t)floor(f_hi_hz / df_hz);
    if (hi < lo + 2) {
        td_why(why, why_len, "peak search: band [%g, %g] Hz holds fewer than 3 bins of %g Hz",
               f_lo_hz, f_hi_hz, df_hz);
        return TD_EINVAL;
    }
    size_t km = lo;
    for (size_t k = lo; k <= hi; k++) {
        if (!isfinite(psd[k]) || psd[k] < 0) {
            td_why(why, why_len, "peak search: density at %g Hz is %g", k * df_hz, psd[k]);
            return TD_EINVAL;
        }
        if (psd[k] > psd[km])
            km = k;
    }
    if (km == lo || km == hi || !(psd[km] > 0)) {
        td_why(why, why_len, "no peak in [%g, %g] Hz: the density is largest at the band's edge",
               f_lo_hz, f_hi_hz);
        return TD_ENOTFOUND;
    }
    double a = psd[km - 1], b = psd[km], c = psd[km + 1], d, v;
    if (a > 0.1 * b && c > 0.1 * b) { /* a peak several bins wide: parabola in ln */
        vertex(log(a), log(b), log(c), &d, &v);
        v = exp(v);
    } else {
        vertex(a, b, c, &d, &v);
    }
    double half = 0.5 * v;
    size_t j = km;
    while (j > lo && psd[j] > half)
        j--;
    if (psd[j] > half) {
        td_why(why, why_len,
               "no peak in [%g, %g] Hz: the density near %g Hz does not fall to half "
               "of its peak below it",
               f_lo_hz, f_hi_hz, km * df_hz);
        return TD_ENOTFOUND;
    }
    double f1 = (j + (half - psd[j]) / (psd[j + 1] - psd[j])) * df_hz;
    j = km;
    while (j < hi && psd[j] > half)
        j++;
    if (psd[j] > half) {
        td_why(why, why_len,
               "no peak in [%g, %g] Hz: the density near %g Hz does not fall to half "
               "of its peak above it",
               f_lo_hz, f_hi_hz, km * df_hz);
        return TD_ENOTFOUND;
    }
    double f2 = (j - (half - psd[j]) / (psd[j - 1] - psd[j])) * df_hz;
    out->freq_hz = 0.5 * (f1 + f2);
    out->peak_hz = (km + d) * df_hz;
    out->peak = v;
    out->f_lo_hz = f1;
    out->f_hi_hz = f2;
    out->damping_ratio = (f2 - f1) / (2 * out->freq_hz);
    out->bandwidth_bins = (f2 - f1) / df_hz;
    return 0;
}

int mtrack_targets(const lin_result_t *r, double fmin_hz, double fmax_hz, lin_mode_t *out, int max)
{
    if (!r || !out || max < 0)
        return TD_EINVAL;
    int n = 0;
    for (int k = 0; k < r->n_modes && n < max; k++) {
        const lin_mode_t *m = &r->modes[k];
        if (m->freq_hz > 0 && m->freq_hz >= fmin_hz && m->freq_hz <= fmax_hz &&
            m->electrical <= MTRACK_MAX_ELECTRICAL && m->damping_ratio <= MTRACK_MAX_ZETA)
            out[n++] = *m;
    }
    return n;
}

int mtrack_base_learn(mtrack_base_t *b, int n_modes, double learn_s)
{
    if (!b || n_modes < 0 || n_modes > MTRACK_BASE_MODES || !(learn_s > 0) || !isfinite(learn_s))
        return TD_EINVAL;
    b->learn_s = learn_s;
    b->t0 = NAN;
    b->learning = true;
    b->n_modes = n_modes;
    b->t_set = NAN;
    for (int k = 0; k < MTRACK_BASE_MODES; k++) {
        b->n[k] = 0;
        b->sum[k] = 0;
        b->freq_hz[k] = NAN;
    }
    return 0;
}

int mtrack_base_set(mtrack_base_t *b, int n_modes, const double *freq_hz, double t)
{
    if (!b || n_modes < 0 || n_modes > MTRACK_BASE_MODES || (n_modes > 0 && !freq_hz))
        return TD_EINVAL;
    for (int k = 0; k < n_modes; k++)
        if (!isnan(freq_hz[k]) && !(freq_hz[k] > 0 && isfinite(freq_hz[k])))
            return TD_EINVAL;
    b->learning = false;
    b->n_modes = n_modes;
    b->t0 = NAN;
    b->t_set = t;
    for (int k = 0; k < MTRACK_BASE_MODES; k++) {
        b->n[k] = 0;
        b->sum[k] = 0;
        b->freq_hz[k] = k < n_modes ? freq_hz[k] : NAN;
    }
    return 0;
}

int mtrack_base_add(mtrack_base_t *b, double t, const double *freq_hz)
{
    if (!b || !b->learning || !freq_hz || !isfinite(t))
        return 0;
    if (isnan(b->t0))
        b->t0 = t;
    for (int k = 0; k < b->n_modes; k++)
        if (isfinite(freq_hz[k])) {
            b->sum[k] += freq_hz[k];
            b->n[k]++;
        }
    if (t - b->t0 < b->learn_s)
        return 0;
    for (int k = 0; k < b->n_modes; k++)
        b->freq_hz[k] = b->n[k] > 0 ? b->sum[k] / (double)b->n[k] : NAN;
    b->learning = false;
    b->t_set = t;
    return 1;
}

double mtrack_base_shift_pct(const mtrack_base_t *b, int k, double f_hz)
{
    if (!b || k < 0 || k >= b->n_modes || !isfinite(f_hz) || !(b->freq_hz[k] > 0))
        return NAN;
    return 100.0 * (f_hz - b->freq_hz[k]) / b->freq_hz[k];
}
