/* What torsiond derives from the measurements for people: the figures of
 * the last complete window (shaft-torque peak-to-peak and RMS per M_n, the
 * housing angle's peak, the motor speed's deviation from nominal) and the
 * alarms (monitor/alarm.h) on those and on the facts other threads know
 * (controller fallback, stale measurements, storage errors, engine
 * overruns). The same code for the simulated and the live source: it sees
 * only frames (common/frame.h) and the facts it is told.
 *
 * Evaluation: the window quantities' alarms at each window's close, at the
 * window's end time (frame time: the wall clock at speed 1, the simulated
 * clock faster); the facts' alarms at each monitor_facts, at its time.
 * Every alarm transition becomes a monitor_alarm_event_t, kept in a ring of
 * the last MONITOR_EVENTS (monitor_events_since) and handed, in order and
 * outside the monitor's lock, to cfg.on_event. The frames' envelope for
 * live charts (monitor/envelope.h, 100 ms buckets) is kept beside them
 * (monitor_envelope_since).
 *
 * Threads: one thread at a time feeds frames (monitor_feed); any thread may
 * call monitor_facts, take snapshots and acknowledge (a brief lock). On_event
 * runs on the thread whose call caused the transition. Nothing here runs on
 * the engine thread. */
#ifndef TORSION_MONITOR_H
#define TORSION_MONITOR_H

#include <stdbool.h>
#include <stddef.h>

#include "common/frame.h"
#include "monitor/alarm.h"
#include "monitor/envelope.h"

#define MONITOR_MAX_ALARMS 32  /* definitions */
#define MONITOR_EVENTS     128 /* transitions kept for monitor_events_since */
#define MONITOR_MSG_MAX    240 /* bytes of an event's message with its NUL */
#define MONITOR_ENVELOPE_BUCKET_S 0.1 /* the live charts' envelope: bucket length, s */
#define MONITOR_ENVELOPE_KEEP     64  /* closed buckets kept (6.4 s) */

/* One alarm transition, as it is stored and streamed. */
typedef struct {
    unsigned long seq;   /* 1, 2, ... in the order of the transitions */
    double t;            /* when (the alarm's clock), Unix s */
    char kind[16];       /* "alarm_raise", "alarm_clear", "alarm_ack", "alarm_shelve",
                            "alarm_unshelve" */
    char id[ALARM_ID_MAX];
    alarm_state_t state; /* after it */
    alarm_sev_t sev;
    double value;        /* the value then (the acknowledged raise's for an ack) */
    double threshold;    /* in the quantity's unit */
    char who[ALARM_WHO_MAX]; /* ack, shelve: the token's name */
    char message[MONITOR_MSG_MAX]; /* "shaft_in_pp_high raised (warning): shaft_in_pp 9.6 Mn
                                      (1373 N m) > 8.5 Mn (1216 N m)" */
} monitor_alarm_event_t;

typedef void (*monitor_event_fn)(void *ctx, const monitor_alarm_event_t *ev);

typedef struct {
    double Mn;          /* rated torque at the motor shaft, N m: torques are per M_n */
    double window_s;    /* length of the windows, s (1) */
    double speed_n_rpm; /* nominal motor speed for speed_dev, rpm (> 0) */
    const alarm_def_t *alarms; /* n_alarms definitions, copied; ids unique */
    int n_alarms;              /* 0..MONITOR_MAX_ALARMS */
    monitor_event_fn on_event; /* NULL: none */
    void *event_ctx;
} monitor_config_t;

/* The facts the monitor does not see in the frames, told by their owner
 * (the daemon's watch thread polls them). */
typedef struct {
    double t;              /* Unix s */
    bool fallback;         /* the controller runs on its safe fallback */
    bool stale;            /* the rig's measurements are stale */
    bool storage_error;    /* the storage writer fails */
    double overruns;       /* engine overruns in the engine's timing window */
} monitor_facts_t;

typedef struct {
    double t;                              /* Unix s of the newest frame fed (0: none yet) */
    unsigned long frames;                  /* frames fed */
    double pp_in, rms_in, pp_out, rms_out; /* last complete window, per M_n (0 before one) */
    double housing_peak_rad;               /* its largest |housing angle|, rad (0 before one) */
    double speed_dev_pct;                  /* its mean motor speed - nominal, % (NaN: none) */
    double window_t0, window_t1;           /* that window, Unix s */
    int n_active;                          /* alarms raised now (active_unacked, active_acked) */
    int n_unacked;                         /* alarms waiting for an acknowledgement */
    unsigned long events, events_lost;     /* transitions; those the ring lost before
                                              on_event took them */
} monitor_snapshot_t;

typedef struct monitor monitor_t;

/* The default alarm definitions of the reference drive (docs/operations.md,
 * "Alarms"): *n set, a static table. */
const alarm_def_t *monitor_default_alarms(int *n);

/* NULL with why when the configuration is bad (Mn, window_s or speed_n_rpm
 * not > 0, n_alarms out of range, an id given twice) or out of memory. */
monitor_t *monitor_create(const monitor_config_t *cfg, char *why, size_t why_len);
void monitor_destroy(monitor_t *m); /* NULL accepted */

/* Feeds n frames (not retained) and publishes the figures; a window that
 * closes evaluates its quantities' alarms. Frames come in time order; one
 * whose plant_t went back (a new start-up) starts new windows. */
void monitor_feed(monitor_t *m, const frame_t *f, size_t n);

/* Evaluates the facts' alarms at f->t. */
void monitor_facts(monitor_t *m, const monitor_facts_t *f);

/* Evaluates the alarms on quantity q at value v, time t (Unix s): for the
 * quantities derived elsewhere on the feeding thread (monitor/cm.h:
 * fatigue_rate, mode_drift_pct). Non-finite v is ignored. */
void monitor_quantity(monitor_t *m, alarm_qty_t q, double v, double t);

/* A consistent copy of the latest figures. */
void monitor_snapshot(monitor_t *m, monitor_snapshot_t *out);

/* Copies the alarms (definitions and states, in definition order) into
 * out[max]; returns how many there are (may exceed max). */
int monitor_alarms(monitor_t *m, alarm_t *out, int max);

/* The alarm id into *out: 0, or TD_ENOTFOUND. */
int monitor_alarm(monitor_t *m, const char *id, alarm_t *out);

/* Acknowledges alarm id at time t (Unix s) for who (the token's name):
 * 0; TD_ENOTFOUND (no such id); TD_ECONFLICT (nothing to acknowledge). */
int monitor_ack(monitor_t *m, const char *id, double t, const char *who);

/* Shelves alarm id at t for duration_s (alarm_shelve): 0, TD_ENOTFOUND,
 * TD_EINVAL (duration out of range). */
int monitor_shelve(monitor_t *m, const char *id, double t, double duration_s, const char *who);

/* Copies the kept transitions with seq > after, oldest first, into
 * out[max]; returns how many were copied. *newest (may be NULL) gets the
 * newest seq (0: none yet). */
size_t monitor_events_since(monitor_t *m, unsigned long after, monitor_alarm_event_t *out,
                            size_t max, unsigned long *newest);

/* Replaces the alarm definitions (a reload): n definitions, ids unique,
 * 0..MONITOR_MAX_ALARMS. An alarm whose id stays keeps its state (raised,
 * acknowledged, shelved, its delays' clocks) under the new definition and is
 * judged by it from the next evaluation; a new id starts normal; an id no
 * longer defined is dropped with its state. *kept (may be NULL) gets how many
 * ids stayed. 0, or TD_EINVAL with why (nothing changed). Any thread. */
int monitor_set_alarms(monitor_t *m, const alarm_def_t *defs, int n, int *kept, char *why,
                       size_t why_len);

/* The envelope of the frames fed (monitor/envelope.h: buckets of
 * MONITOR_ENVELOPE_BUCKET_S aligned to Unix time, the newest
 * MONITOR_ENVELOPE_KEEP closed ones kept) for the live charts: copies the
 * closed buckets whose t0 is later than after_t0, oldest first, into
 * out[max] (the newest max when there are more); returns how many. Any
 * thread (a brief lock). */
size_t monitor_envelope_since(monitor_t *m, double after_t0, envelope_bucket_t *out, size_t max);

/* The configuration's Mn (N m). */
double monitor_Mn(const monitor_t *m);

#endif
