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
