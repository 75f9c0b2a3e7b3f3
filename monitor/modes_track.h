/* Peak tracking on a power spectral density: the frequency and damping
 * ratio of a lightly damped mode from its peak (half-power bandwidth,
 * zeta = (f_hi - f_lo) / (2 f_n); Ewins, "Modal Testing", 2nd ed., §4.3), in a
 * search band around the model's frequency; and the choice of the modes to
 * track from the linearised model (model/linear.h). Pure computation. */
#ifndef TORSION_MODES_TRACK_H
#define TORSION_MODES_TRACK_H

#include <stdbool.h>
#include <stddef.h>

#include "model/linear.h"

/* Modes worth tracking: a mechanical mode (electrical share at most
 * MTRACK_MAX_ELECTRICAL) whose damping ratio is at most MTRACK_MAX_ZETA
 * (half-power bandwidth 2 zeta f_n: a heavier one is a hump, not a peak). */
#define MTRACK_MAX_ELECTRICAL 0.5
#define MTRACK_MAX_ZETA       0.1
/* Default half-width of a search band, relative to the model's frequency. */
#define MTRACK_BAND_REL 0.1

typedef struct {
    double freq_hz;        /* natural frequency: the midpoint of the half-power points (f_n to
                            * O(zeta^2) for a resonance; steadier than the maximum, on the flat
                            * top where the estimate's scatter moves it most) */
    double damping_ratio;  /* (f_hi_hz - f_lo_hz) / (2 freq_hz) */
    double peak_hz;        /* the maximum: the largest bin refined by a parabola through the
                            * logarithms of it and its neighbours (exact for a Gaussian peak) */
    double f_lo_hz;        /* half-power points: where the density crosses peak / 2, */
    double f_hi_hz;        /* linearly interpolated between bins */
    double peak;           /* the interpolated peak density, unit^2/Hz */
    double bandwidth_bins; /* (f_hi_hz - f_lo_hz) / df: the Hann window widens a peak by about
                            * a bin, so zeta is biased high unless this is several bins */
} mtrack_peak_t;

/* Finds the peak of psd[0..bins) (bin k at k df_hz) in [f_lo_hz, f_hi_hz]:
 * the largest bin there, which must be a local maximum strictly inside the
 * band, and its half-power points, both inside the band. Returns 0 with *out
 * filled; TD_EINVAL (bad arguments: psd NULL, df_hz <= 0, the band not inside
 * (0, (bins - 1) df_hz] or narrower than 3 bins, a negative or non-finite
 * density in the band); TD_ENOTFOUND (no peak: the maximum is on the band's
 * edge, or the density does not fall to half of it on either side within the
 * band). why (if not NULL) says which. *out is written only on success. */
int mtrack_peak(const double *psd, size_t bins, double df_hz, double f_lo_hz, double f_hi_hz,
                mtrack_peak_t *out, char *why, size_t why_len);

/* Copies into out[0..max) the modes of the linearisation r worth tracking
 * (the limits above) with freq_hz in [fmin_hz, fmax_hz], by frequency: for the
 * reference drive the two modes near 41 and 51 Hz that the housing and the
 * couplings carry. Returns how many (0..max); TD_EINVAL if r or out is NULL or
 * max < 0. */
int mtrack_targets(const lin_result_t *r, double fmin_hz, double fmax_hz, lin_mode_t *out, int max);

/* A baseline of the tracked frequencies: the drive's own settled figures,
 * against which a change (a softened coupling) is measured better than
 * against the model (docs/spectrum.md §6). Learning averages each mode's
 * tracked frequency over learn_s of frame time from the first sample given;
 * then the baseline is fixed until restarted or set. Pure data, no lock: the
 * owner's thread. */
#define MTRACK_BASE_MODES 4

typedef struct {
    double learn_s;                    /* frame time averaged over, s (> 0) */
    double t0;                         /* frame time of the first sample (NaN: none yet) */
    bool learning;                     /* samples are being averaged */
    int n_modes;                       /* 0..MTRACK_BASE_MODES */
    long n[MTRACK_BASE_MODES];         /* samples averaged per mode */
    double sum[MTRACK_BASE_MODES];     /* their sum, Hz */
    double freq_hz[MTRACK_BASE_MODES]; /* the baseline (NaN: none; a mode never found
                                          while learning stays NaN) */
    double t_set;                      /* frame time the baseline was fixed (NaN: not yet) */
} mtrack_base_t;

/* Starts learning anew for n_modes modes over learn_s: the baseline is
 * forgotten. TD_EINVAL (b untouched) if b is NULL, n_modes is outside
 * 0..MTRACK_BASE_MODES or learn_s is not a finite number > 0. */
int mtrack_base_learn(mtrack_base_t *b, int n_modes, double learn_s);

/* Sets the baseline to freq_hz[0..n_modes) (NaN: none for that mode) at
 * frame time t, learning stopped. TD_EINVAL (b untouched) on a bad n_modes,
 * freq_hz NULL, or a frequency that is neither NaN nor finite and > 0. */
int mtrack_base_set(mtrack_base_t *b, int n_modes, const double *freq_hz, double t);

/* Gives the tracked frequencies at frame time t (freq_hz[k] NaN: mode k not
 * found; the first b->n_modes are read). While learning, adds them; once t
 * is learn_s after the first sample, fixes the baseline (the mean per mode)
 * and returns 1; otherwise 0 (also when not learning). */
int mtrack_base_add(mtrack_base_t *b, double t, const double *freq_hz);

/* 100 (f_hz - baseline) / baseline for mode k; NaN when mode k has no
 * baseline (none yet, or never found while learning), f_hz is not finite or
 * k is out of range. */
double mtrack_base_shift_pct(const mtrack_base_t *b, int k, double f_hz);

#endif
