/* Welch power spectral density of one signal, fed in batches of any size:
 * Hann-windowed segments with 50 % overlap, each detrended (mean removed),
 * transformed by FFTW and averaged into a one-sided density in unit^2/Hz.
 * Welch, IEEE Trans. Audio Electroacoust. 15(2), 1967; normalisation as in
 * Heinzel, Ruediger & Schilling, "Spectrum and spectral density estimation by
 * the DFT" (2002), eq. (24): PSD = 2 |X_k|^2 / (fs S2), S2 = sum w^2. */
#ifndef TORSION_SPECTRUM_H
#define TORSION_SPECTRUM_H

#include <stddef.h>

#define SPEC_MIN_SEGMENT 8
#define SPEC_MAX_SEGMENT (1 << 22) /* 4 Mi samples: about 70 min at 1 kHz */
#define SPEC_MAX_AVERAGE 4096      /* segments kept by a moving average */
#define SPEC_MAX_RING    (1 << 23) /* average * bins: at most 64 MiB of kept spectra */

typedef struct {
    double fs_hz; /* sample rate of the fed signal, Hz (> 0) */
    int segment;  /* samples per segment N, SPEC_MIN_SEGMENT..SPEC_MAX_SEGMENT; any length FFTW
                   * handles, fastest for products of small primes (a power of two); the bin
                   * width is fs_hz / N */
    int average;  /* 0: mean of every segment since creation or spec_reset; M > 0: mean of
                   * the last M segments (a moving window of about M N / (2 fs) seconds),
                   * M (N/2 + 1) <= SPEC_MAX_RING */
} spec_config_t;

typedef struct spec spec_t;

/* Creates an estimator with its working arrays and its FFTW plan (FFTW_ESTIMATE:
 * about 1 ms for N = 4096, the same plan every run, no trial transforms on the
 * arrays). cfg is copied. Returns NULL on a bad configuration (why names
 * the field and the allowed range) or when out of memory (why says so).
 * Threads: FFTW's planner is not thread-safe; spec_create and spec_destroy take
 * one process-wide lock around it, so any thread may call them, but they cost
 * an allocation and planning: never call them on a real-time thread. */
spec_t *spec_create(const spec_config_t *cfg, char *why, size_t why_len);

/* Frees s and its plan (NULL is accepted). Same thread rule as spec_create. */
void spec_destroy(spec_t *s);

/* Feeds n samples x[0..n) (the estimator keeps no pointer to x). Every
 * completed segment (each N/2 samples once the first N have come) is
 * windowed, transformed and added to the average. The result does not
 * depend on how the stream is cut into batches. Allocation-free, no I/O, no
 * lock; cost O(n + (n / (N/2)) N log N). Returns 0, or TD_EINVAL if any x[i] is
 * not finite: then the whole batch is refused and the state is unchanged.
 * Threads: one thread at a time per estimator (the owner); fftw_execute on
 * distinct estimators is thread-safe. */
int spec_feed(spec_t *s, const double *x, size_t n);

/* Forgets the average and the partial segment (a gap in the data, a new run). */
void spec_reset(spec_t *s);

/* Number of bins of the one-sided density: N/2 + 1 (bin k at k fs / N Hz). */
size_t spec_bins(const spec_t *s);

/* Bin width fs / N, Hz. */
double spec_df(const spec_t *s);

/* Segments in the current average (at most cfg.average when it is > 0). */
long spec_segments(const spec_t *s);

/* Writes the averaged one-sided density, unit^2/Hz, into psd[0..spec_bins(s)):
 * DC and (for even N) Nyquist once, every other bin doubled, so that
 * sum_k psd[k] df equals the average over the segments of sum_n (w_n d_n)^2 / S2,
 * d the segment minus its mean: the window-weighted variance (Parseval); for a
 * stationary signal its expectation is the signal's variance. Costs O(bins)
 * (O(M bins) for a moving average of M segments). Returns the number of
 * segments averaged (> 0); TD_EINVAL if psd is NULL or n < spec_bins(s);
 * TD_EUNAVAIL (psd untouched) while no segment has completed. Same thread rule
 * as spec_feed. */
int spec_psd(const spec_t *s, double *psd, size_t n);

/* As spec_psd, over the newest k segments only (a shorter window of about
 * (k + 1) N / (2 fs) seconds): psd[j] is the mean of the last k segment
 * spectra. k = spec_segments(s) gives spec_psd's result. Needs a moving
 * average (cfg.average > 0), except for k = spec_segments(s). Costs O(k bins).
 * Returns k; TD_EINVAL if psd is NULL, n < spec_bins(s), k < 1, k >
 * spec_segments(s) while some segment has completed, or k < spec_segments(s)
 * on a cumulative average; TD_EUNAVAIL (psd untouched) while no segment has
 * completed. Same thread rule as spec_feed. */
int spec_psd_recent(const spec_t *s, long k, double *psd, size_t n);

#endif
