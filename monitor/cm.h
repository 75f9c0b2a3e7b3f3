/* Condition monitoring on the running daemon (docs/fatigue.md, docs/spectrum.md):
 * fatigue consumed at each shaft section of the plant (monitor/fatigue.h, fed the
 * torque-meter channel of every frame), the Welch densities of the shaft torques
 * and the housing angle over a moving window (monitor/spectrum.h), and the
 * first coupled modes tracked on them against the model (monitor/modes_track.h).
 *
 * Every eval_s of frame time (the wall clock at speed 1, the simulated clock
 * faster) the figures are recomputed and published: per section the damage
 * (since creation, plus the caller's offset), its rate per hour over the last
 * rate_window_s, the life left at that rate; per channel the density and the
 * tracked modes. With a monitor to tell, the quantities fatigue_rate (the
 * largest section's rate, 1/h) and mode_drift_pct (the largest |tracked -
 * model| / model of the modes found on the housing angle, %) and
 * mode_shift_pct (the largest |tracked - baseline| / baseline there, %) are
 * evaluated against its alarms at that time (monitor_quantity).
 *
 * The baseline (monitor/modes_track.h, mtrack_base_t; one per channel) is the
 * drive's own settled tracked frequencies: learned over baseline_s of frame
 * time from the first evaluation whose density window is full (after the
 * creation), or holds only data after the request (cm_baseline_learn), then fixed; a new start-up
 * of the plant does not touch it (it is the healthy drive's, which a later run is compared with).
 *
 * Non-finite samples (a rig's channel not given at a time stamp) are skipped:
 * the density joins the samples on either side. A new start-up (plant_t goes
 * back) restarts the densities; fatigue keeps counting (a start-up is itself a
 * damaging event).
 *
 * Threads: cm_create and cm_destroy plan FFTW (a lock, allocation): never on
 * the engine thread. One thread at a time feeds (cm_feed: the monitor thread in
 * simulation, the hub's feeder in rig mode); any thread may read the published
 * figures (a brief lock). Feeding allocates nothing. */
#ifndef TORSION_CM_H
#define TORSION_CM_H

#include <stdbool.h>
#include <stddef.h>

#include "common/frame.h"
#include "model/linear.h"
#include "model/plant.h"
#include "monitor/modes_track.h"
#include "monitor/monitor.h"

#define CM_MAX_TRACK  2   /* modes tracked per channel */
#define CM_RATE_SLOTS 600 /* evaluations kept for the damage rate */

typedef enum { CM_SHAFT_IN, CM_SHAFT_OUT, CM_HOUSING, CM_N_CHANNELS } cm_channel_t;

/* "shaft_in_torque_Nm", "shaft_out_torque_Nm", "housing_angle_rad" (frame channel names). */
extern const char *const cm_channel_names[CM_N_CHANNELS];
/* "N m", "N m", "rad" */
extern const char *const cm_channel_units[CM_N_CHANNELS];

/* The channel named name, or -1. */
int cm_channel_find(const char *name);

typedef struct {
    const plant_t *plant;     /* sections and materials (copied) */
    double fs_hz;             /* frame rate, Hz (> 0; 1 / the engine's period) */
    double spectrum_window_s; /* moving window of the densities, s (> 0) */
    int spectrum_segment;     /* Welch segment, samples (SPEC_MIN_SEGMENT..; 4096) */
    double eval_s;            /* figures recomputed every this much frame time (> 0; 1) */
    double rate_window_s;     /* damage rate over this much frame time (>= eval_s, at most
                                 CM_RATE_SLOTS evaluations; 60) */
    const lin_mode_t *modes;  /* the model's modes to track (copied; NULL: none) */
    int n_modes;              /* 0..CM_MAX_TRACK */
    double band_rel; /* half-width of a search band / model frequency (0: MTRACK_BAND_REL) */
    const double *damage_offset; /* per section, added to the damage (NULL: 0) */
    double baseline_s;           /* learn the baseline over this much frame time once the window is
                                    full (> 0), or not before cm_baseline_learn asks (0) */
} cm_config_t;

/* One section's figures. */
typedef struct {
    char name[PLANT_NAME_MAX];
    char material[PLANT_NAME_MAX];
    cm_channel_t channel;    /* CM_SHAFT_IN or CM_SHAFT_OUT */
    double cycles;           /* rainflow cycles counted (the residue's as halves) */
    double damage;           /* offset + Miner sum with the residue (conservative) */
    double damage_closed;    /* offset + Miner sum of the closed cycles (never decreases) */
    double rate_per_h;       /* change of damage_closed over the rate window, per hour of
                                frame time (NaN before two evaluations) */
    double life_h;           /* (1 - damage) / rate_per_h (INFINITY at rate 0, NaN unknown) */
    double max_amplitude_Pa; /* largest Goodman amplitude counted */
} cm_section_t;

typedef struct {
    double t; /* frame time of the last evaluation (0: none yet) */
    int n_sections;
    cm_section_t s[PLANT_MAX_SECTIONS];
    double rate_max_per_h; /* the largest section's rate (NaN: unknown) */
    double drift_max_pct;  /* the largest mode drift on the housing angle (NaN: none found) */
    double shift_max_pct;  /* the largest |shift| from the baseline there (NaN: none) */
} cm_fatigue_t;

/* A mode tracked on one channel's density. */
typedef struct {
    double model_hz, model_zeta; /* the model's */
    int rc;                      /* mtrack_peak's: 0 found (pk valid), else not */
    mtrack_peak_t pk;
    double drift_pct; /* 100 (pk.freq_hz - model_hz) / model_hz (NaN: not found) */
    double base_hz;   /* the baseline (NaN: none: learning, or never found while learning) */
    double shift_pct; /* 100 (pk.freq_hz - base_hz) / base_hz (NaN: not found or no baseline) */
    char why[120];    /* why not found ("" when found) */
} cm_track_t;

typedef struct {
    double t;           /* frame time of the density (0: none yet) */
    double df_hz;       /* bin width */
    size_t bins;        /* N/2 + 1 */
    long segments;      /* segments averaged (0: no density yet) */
    double window_s;    /* the configured window */
    int segment;        /* N */
    long full;          /* segments of a full window (the moving average's M) */
    bool base_learning; /* the baseline is being learned (or waits for a full window) */
    double base_t;      /* frame time the baseline was fixed (NaN: none yet) */
    int n_track;
    cm_track_t track[CM_MAX_TRACK];
} cm_spectrum_info_t;

typedef struct cm cm_t;

/* NULL with why on a bad configuration or out of memory. */
cm_t *cm_create(const cm_config_t *cfg, char *why, size_t why_len);
void cm_destroy(cm_t *c); /* NULL accepted */

/* Feeds n frames in time order; evaluates (and tells tell's alarms, NULL: none)
 * at each eval_s of frame time. */
void cm_feed(cm_t *c, const frame_t *f, size_t n, monitor_t *tell);

/* The published fatigue figures. */
void cm_fatigue(cm_t *c, cm_fatigue_t *out);

/* Channel ch's published density into psd[0..max) (the first min(max, bins)
 * bins) and *info. 0; TD_EINVAL (bad channel); TD_EUNAVAIL (no density yet:
 * *info filled, psd untouched). */
int cm_spectrum(cm_t *c, cm_channel_t ch, double *psd, size_t max, cm_spectrum_info_t *info);

/* Channel ch's density over the newest window_s seconds of its moving window
 * (spec_psd_recent over k = round(window_s fs / (N/2)) - 1 segments, at least
 * 1, at most those averaged now), read now from the feeder's estimator under
 * a lock: psd[0..bins) (max >= cm_bins(c)) and *info as cm_spectrum gives them
 * (the tracked modes those of the last evaluation, on the configured window), with
 * info->segments = k and info->window_s = (k + 1) N / (2 fs), the window
 * used. 0; TD_EINVAL (bad channel, window_s outside [cm_window_min_s,
 * configured window], psd NULL or max < cm_bins(c)); TD_EUNAVAIL (no density
 * yet). Cost O(k bins). */
int cm_spectrum_recent(cm_t *c, cm_channel_t ch, double window_s, double *psd, size_t max,
                       cm_spectrum_info_t *info);

/* The shortest window cm_spectrum_recent takes: one segment, N / fs s. */
double cm_window_min_s(const cm_t *c);

/* Forgets the baseline of every channel and learns it anew over baseline_s
 * (the configured one; 60 s when that is 0), from the first evaluation whose
 * window holds only data after the request (spectrum_window_s of frame time
 * after the feeder's next evaluation, which takes the request). Any thread.
 * 0. */
int cm_baseline_learn(cm_t *c);

/* A fixed baseline: what cm_baseline_hook_t is told and cm_baseline_set takes. */
typedef struct {
    double t;                                    /* frame time it was fixed */
    int n_modes;                                 /* 0..CM_MAX_TRACK */
    double model_hz[CM_MAX_TRACK];               /* the model's frequencies it belongs to */
    double freq_hz[CM_N_CHANNELS][CM_MAX_TRACK]; /* per channel and mode (NaN: none) */
} cm_baseline_t;

/* Called on the feeder's thread, outside the cm's locks, when the housing
 * angle's baseline has just been fixed by learning (not by cm_baseline_set):
 * for the caller to keep it (the daemon stores it in its file). It may block
 * briefly (a commit); it must not call back into c. */
typedef void (*cm_baseline_hook_t)(void *ctx, const cm_baseline_t *b);

/* Sets the hook (NULL: none). Before the first cm_feed only. */
void cm_set_baseline_hook(cm_t *c, cm_baseline_hook_t hook, void *ctx);

/* Takes b as the baseline of every channel (a stored one, at a restart),
 * learning stopped. On the feeder's thread, or before feeding starts. 0; TD_EINVAL (b NULL,
 * b->n_modes not the cm's, b->model_hz not the cm's modes to 1e-9, or a
 * frequency neither NaN nor finite and > 0): nothing changed. */
int cm_baseline_set(cm_t *c, const cm_baseline_t *b);

/* The current baseline (t NaN and every frequency NaN while none is fixed).
 * Any thread. */
void cm_baseline_get(cm_t *c, cm_baseline_t *out);

/* Bins of each density (for the caller's buffer). */
size_t cm_bins(const cm_t *c);

#endif
