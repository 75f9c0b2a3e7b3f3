/* What torsiond derives from the measurements for people: for now the
 * shaft-torque figures of the last complete window (peak-to-peak and RMS,
 * per M_n) and the torque alarms; alarms with states, fatigue and spectra
 * grow here. The same code for the simulated and the live source: it sees
 * only frames (common/frame.h).
 *
 * Threads: one thread feeds frames (monitor_feed); any thread may take a
 * snapshot (monitor_snapshot, a brief lock). Nothing here runs on the
 * engine thread. */
#ifndef TORSION_MONITOR_H
#define TORSION_MONITOR_H

#include <stddef.h>

#include "common/frame.h"

#define MONITOR_MAX_ALARMS 4
#define MONITOR_ALARM_LEN  64

typedef struct {
    double Mn;       /* rated torque at the motor shaft, N m: the figures are per M_n */
    double window_s; /* length of the torque windows, s (1) */
} monitor_config_t;

typedef struct {
    double t;                              /* Unix s of the newest frame fed (0: none yet) */
    unsigned long frames;                  /* frames fed */
    double pp_in, rms_in, pp_out, rms_out; /* last complete window, per M_n (0 before one) */
    double window_t0, window_t1;           /* that window, Unix s */
    int n_alarms;                          /* on the newest frame */
    char alarms[MONITOR_MAX_ALARMS][MONITOR_ALARM_LEN];
} monitor_snapshot_t;

typedef struct monitor monitor_t;

/* NULL with why when the configuration is bad (Mn or window_s not > 0) or
 * out of memory. */
monitor_t *monitor_create(const monitor_config_t *cfg, char *why, size_t why_len);
void monitor_destroy(monitor_t *m); /* NULL accepted */

/* Feeds n frames (not retained) and publishes the figures once. Frames come
 * in time order; one whose plant_t went back (a new start-up) starts new
 * windows. */
void monitor_feed(monitor_t *m, const frame_t *f, size_t n);

/* A consistent copy of the latest figures. */
void monitor_snapshot(monitor_t *m, monitor_snapshot_t *out);

#endif
