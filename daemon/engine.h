/* The real-time engine of torsiond: one thread owns the source of the
 * measurements (daemon/source.h: the simulated plant or the rig) and the
 * controller and runs them paced to CLOCK_MONOTONIC with absolute sleeps,
 * one control period at a time. It never blocks, allocates or does I/O in a
 * period: frames go to two lock-free rings (the storage writer's and the
 * monitor's), the latest state to a slot the API copies, setpoint changes
 * arrive through a queue drained between periods, and events leave through
 * a queue the writer drains (both taken with trylock, so a busy reader only
 * delays them by a period). A start-up is prepared by the source off this
 * thread and swapped in at a later period. */
#ifndef TORSION_ENGINE_H
#define TORSION_ENGINE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "control/ctl.h"
#include "common/frame.h"
#include "daemon/ring.h"
#include "daemon/source.h"
#include "model/sim.h"

/* What an operator may change (PUT /api/v1/setpoints). */
typedef struct {
    ctl_mode_t mode;     /* damping_mode */
    double damping_Nspm; /* constant mode's c */
    double epsilon;      /* semi-active */
    double c_base_Nspm;  /* semi-active constant part */
    double smoothing_s;  /* semi-active smoothing */
    double k, a;         /* load (eq. 8) */
    load_kind_t load_kind;
    uint64_t seed;
    double speed_factor; /* plant seconds per wall second */
} setpoints_t;

/* The command of one control period: what goes to the actuator driver
 * (daemon/cmdout.h), GET /api/v1/command and the status. */
typedef struct {
    uint64_t seq;        /* increments every period (1: the first) */
    double t;            /* Unix s of the period (the frame's time) */
    double damping_Nspm; /* per-actuator damping command, N s/m */
    ctl_mode_t mode;
    bool fallback;       /* the controller's safe constant (bad or stale measurements) */
    double sample_t;     /* Unix s of the housing sample the controller ran on (the rig: the
                          * older of the newest housing torque and angle samples; NaN: none
                          * yet; the simulation: the period's time) */
    double ctl_t;        /* the controller's t (ctl_meas_t.t), s (the rig: the sample's time,
                          * counted from the engine's creation) */
} engine_command_t;

typedef struct {
    const plant_t *plant; /* copied */
    sim_config_t sim;     /* model, housing, dt */
    setpoints_t initial;
    double period_s; /* control period (1e-3) */
    double spin_s;   /* wake this early and spin to the deadline (0: sleep only) */
    bool pin;        /* pin the engine thread to CPU cpu */
    int cpu;
    double window_s;       /* timing window (0: ENGINE_WINDOW_S) */
    size_t ring_frames;    /* capacity of the storage writer's frame ring */
    size_t monitor_frames; /* capacity of the monitor's frame ring (0: no monitor ring) */
    source_t *source;      /* the measurements' source, owned by the engine from
                            * engine_create on (also when it fails); NULL: the simulated
                            * plant built from plant and sim */
    double epoch_min;      /* frames are stamped after this Unix time (the store's newest); at
                            * speed <= 1 they carry the wall clock (daemon/persist.h) */
    /* rig mode (docs/rig.md): source is source_rig_create's. One control period per wall
     * period whatever speed_factor says; the controller's t is the housing sample's time
     * and its age is checked against stale_s; a "measurements stale" alarm while the
     * housing samples are older than stale_s (raised and cleared as events). */
    bool rig;
    double stale_s; /* the controller's staleness limit, s (rig_max_age_s); 0: ctl's default */
    /* Called on the engine thread every period with the new command: must not block,
     * allocate or log (daemon/cmdout.h's cmdout_post posts a semaphore). NULL: none. */
    void (*on_command)(void *ctx, const engine_command_t *c);
    void *command_ctx;
} engine_config_t;

#define ENGINE_WINDOW_S 10.0 /* default timing window: the figures cover the last 10-20 s */

/* Engine timing (wall clock), published once a second. The percentiles and
 * maxima cover a recent window (the previous and the current 10 s), so a
 * bad minute shows and then clears; periods and overruns count since start.
 * (ENGINE_WINDOW_S stands for engine_config_t.window_s when that is set.) */
typedef struct {
    double jitter_p50_us, jitter_p99_us, jitter_max_us; /* lateness of the wake-ups */
    double compute_p50_us, compute_max_us;              /* work per period */
    double window_s;                                    /* wall time the figures cover */
    double jitter_max_total_us;                         /* since start */
    unsigned long periods, overruns;                    /* overrun: lateness + work > period */
    unsigned long overruns_late;   /* of them, those where the wake-up alone was a period late */
    unsigned long window_overruns; /* in the window */
    bool pinned;                   /* the thread is pinned to cpu */
    int cpu;
    double spin_us;
} engine_timing_t;

/* A consistent copy of the engine's latest state. */
typedef struct {
    frame_t frame;
    ctl_status_t ctl;
    setpoints_t sp;
    uint64_t sp_version; /* increments with every applied setpoint change */
    double uptime_s;     /* wall time since start */
    engine_timing_t timing;
    unsigned long frames, dropped;
    unsigned long monitor_dropped; /* frames the monitor's ring had no room for */
    const char *source_name;       /* "simulation", "rig" */
    source_stats_t source;
    double held_s; /* plant s not run at speed > 1 while the storage ring was 3/4 full */
    unsigned long startups;
    bool running;  /* the first step has been taken */
    bool realtime; /* the engine thread got SCHED_FIFO */
    engine_command_t command; /* of the latest period */
    bool rig;                 /* engine_config_t.rig */
    bool meas_stale;          /* rig: the housing samples are older than stale_s (or none) */
    double housing_age_s;     /* rig: their age at the latest period, s (INFINITY: none) */
} engine_snapshot_t;

typedef enum { ENGINE_CMD_SETPOINTS = 0, ENGINE_CMD_STARTUP = 1 } engine_cmd_kind_t;

typedef struct {
    engine_cmd_kind_t kind;
    setpoints_t sp; /* ENGINE_CMD_SETPOINTS: the complete new set */
} engine_cmd_t;

typedef struct {
    double t;      /* Unix s */
    char kind[24]; /* "startup", "mode", "fallback", "recovered", "alarm", "overrun" */
    char message[160];
} engine_event_t;

typedef struct engine engine_t;

/* Builds the simulation and the controller (not started). NULL with why. */
engine_t *engine_create(const engine_config_t *cfg, char *why, size_t why_len);
/* Starts the engine thread. 0 or a negative code. */
int engine_start(engine_t *e);
/* Stops the thread (returns within a period). */
void engine_stop(engine_t *e);
void engine_destroy(engine_t *e);

/* Copies the latest state (brief lock, never waits on the engine's work). */
void engine_snapshot(engine_t *e, engine_snapshot_t *s);

/* Queues a command for the next period. 0, or TD_EBUSY if the queue is full. */
int engine_submit(engine_t *e, const engine_cmd_t *c);

/* The frame rings (their consumer sides belong to the storage writer and to
 * the monitor thread; NULL when the engine has no monitor ring). */
ring_t *engine_ring(engine_t *e);
ring_t *engine_monitor_ring(engine_t *e);

/* Pops one pending event; false if none. For the storage writer. */
bool engine_pop_event(engine_t *e, engine_event_t *ev);

/* The allowed range of a numeric setpoint. */
typedef struct {
    const char *name; /* JSON path under "setpoints": "epsilon", "load.k" (static) */
    double lo, hi;    /* inclusive bounds, in unit */
    const char *unit; /* "N s/m", "s", "1" (dimensionless) (static) */
    const char *what; /* one line for people (static) */
} engine_range_t;

#define ENGINE_N_RANGES 7

/* The ranges engine_check_setpoints checks, in its order: damping_Nspm and
 * c_base_Nspm from the plant's actuator limits (c_min..c_max of gears[0];
 * [0, 0] without a gear) narrowed by the site's (engine_set_site_limits),
 * the others fixed. e may be NULL (no gear). */
void engine_setpoint_ranges(const engine_t *e, engine_range_t out[ENGINE_N_RANGES]);

/* The site's limits on the actuator's setpoints (damping_Nspm, c_base_Nspm),
 * inside the plant's c_min..c_max (config damping_min_Nspm, damping_max_Nspm;
 * NaN: the plant's bound). Checked against the plant: 0, or TD_EINVAL with why
 * naming the key (nothing changed). They bound later changes; setpoints in
 * force are kept. Any thread but the engine's; set at the start and by a
 * reload. */
int engine_set_site_limits(engine_t *e, double lo, double hi, char *why, size_t why_len);

/* Checks a setpoint set against the plant's actuator limits and sane ranges;
 * 0 or TD_EINVAL with "setpoints.FIELD: rule, got X" in why. */
int engine_check_setpoints(const engine_t *e, const setpoints_t *sp, char *why, size_t why_len);

/* The plant the engine runs (for the eigen route). */
const plant_t *engine_plant(const engine_t *e);

#endif
