/* Where the engine's measurements come from and where its command goes: one
 * interface, one implementation per file (daemon/source_sim.c: the simulated
 * plant; the live rig in its own file), chosen at start as Redis's ae.c picks
 * ae_epoll.c. Everything downstream of the source (controller, storage,
 * monitor, API, dashboard) is the same code whichever source runs.
 *
 * Real-time contract. read() and command() run on the engine thread inside
 * the control period: they must not block, allocate, log or do I/O, and
 * their cost must be bounded. Anything heavy (building a new simulation for a
 * start-up, freeing an old one) is prepared off the engine thread and
 * swapped in at a later read(); request() only posts the wish and returns.
 * A measurement comes with its age, so that the controller can refuse stale
 * data. */
#ifndef TORSION_SOURCE_H
#define TORSION_SOURCE_H

#include <stdbool.h>
#include <stddef.h>

#include "common/frame.h"
#include "model/load.h"

/* The newest value of each measured channel at one read. */
typedef struct {
    double v[FRAME_N_CHANNELS];     /* newest value, NaN if the channel has none yet
                                     * (damping_cmd_Nspm is the engine's, not measured) */
    double age_s[FRAME_N_CHANNELS]; /* how old each value is at the read, s (INFINITY: none) */
    double housing_rate_rads;       /* phi_R', the housing's angular velocity, rad/s */
    double plant_t;                 /* s since the current start-up (the rig: since start) */
    double now_unix;                /* the rig: Unix s of the read, which the ages count from
                                     * (a sample's time is now_unix - age_s, exactly: both are
                                     * Unix times within a factor 2 of each other, so the
                                     * differences are exact); the simulation: 0 */
    bool restarted;                 /* this read is the first of a new start-up */
} source_meas_t;

typedef enum {
    SOURCE_REQ_STARTUP = 0, /* a new start-up from standstill, with the current load */
    SOURCE_REQ_LOAD = 1,    /* new retarding-torque parameters (eq. 8) */
} source_req_kind_t;

typedef struct {
    source_req_kind_t kind;
    load_t load; /* SOURCE_REQ_LOAD */
} source_req_t;

typedef struct {
    unsigned long startups; /* start-ups swapped in since creation (the first included) */
    unsigned long builds;   /* simulations built off the engine thread */
    unsigned long divergences;
    double last_build_ms; /* wall time of the last build, ms */
    bool building;        /* a start-up is being prepared */
    char error[160];      /* the last failed build, "" if none */
} source_stats_t;

typedef struct source source_t;

typedef struct {
    const char *name; /* "simulation", "rig": status and /metrics say which runs */
    /* Engine thread. Advances to the end of this control period (the
     * simulation steps its plant with the last command) and fills *m with the
     * newest measurements. 0; TD_EBUSY when there is nothing to read this
     * period (a start-up being prepared after a divergence); TD_ERANGE when
     * the simulation diverged at this read (a start-up is then requested by
     * the source itself). Never blocks, allocates or logs. */
    int (*read)(source_t *s, source_meas_t *m);
    /* Engine thread: the per-actuator damping command for the next period,
     * N s/m. Never blocks. */
    void (*command)(source_t *s, double c_Nspm);
    /* Engine thread (between periods): posts a request, prepared off-thread
     * and in force from a later read(). 0; TD_EBUSY (a start-up is already
     * being prepared: try again), TD_EINVAL (bad load), TD_ENOTSUP (the rig
     * has no load or start-up to change). Never blocks. */
    int (*request)(source_t *s, const source_req_t *r);
    /* Any thread: counters (a consistent copy). */
    void (*stats)(source_t *s, source_stats_t *st);
    /* Stops the source's own threads and frees it; NULL accepted by source_destroy. */
    void (*destroy)(source_t *s);
} source_ops_t;

/* Each implementation embeds this first. */
struct source {
    const source_ops_t *ops;
};

/* ---- implementations ---- */

#include "model/sim.h"

/* The simulated plant (daemon/source_sim.c): a copy of plant p run by the
 * simulator with configuration cfg (copied), `period_s` of plant time per
 * read, the fluid starting at c_initial (N s/m). Builds the first simulation
 * here, on the calling thread, and starts the builder thread that prepares
 * later start-ups. NULL with why on bad input. */
source_t *source_sim_create(const plant_t *p, const sim_config_t *cfg, double period_s,
                            double c_initial, char *why, size_t why_len);

/* The live rig (daemon/source_rig.c): the newest sample of each channel,
 * handed in from other threads (the hub, daemon/rig.h) and read by the
 * engine without a lock: one seqlock per channel, the writers serialised
 * among themselves by a mutex the engine never takes. read() gives each
 * value with its age (now - its time stamp, on CLOCK_REALTIME; INFINITY and
 * NaN before the first sample), damping_cmd_Nspm the last command();
 * request() answers TD_ENOTSUP (a rig's load and start-ups are its own).
 *
 * The housing's angular velocity is the channel housing_rate_rads
 * (SOURCE_RIG_RATE) while the rig sends it; until then it is the derivative
 * of housing_angle_rad over its two newest samples, (v1 - v0) / (t1 - t0),
 * with the newer sample's time and age. NULL with why when out of memory. */
#define SOURCE_RIG_RATE     FRAME_N_CHANNELS       /* housing_rate_rads, after the frame's */
#define SOURCE_RIG_CHANNELS (FRAME_N_CHANNELS + 1) /* channels a rig source keeps */
source_t *source_rig_create(char *why, size_t why_len);

/* Any thread but the engine's, s from source_rig_create: channel ch
 * (0 <= ch < SOURCE_RIG_CHANNELS; the frame's channels in their order, then
 * SOURCE_RIG_RATE) had value v at Unix time t. Kept when t is later than
 * the channel's newest (the newest time stamp wins, whatever the order of
 * arrival); returns whether it was. damping_cmd_Nspm is the engine's own
 * and never kept. Brief: a mutex among writers, never waited on by read(). */
bool source_rig_update(source_t *s, int ch, double t, double v);

/* Whether the rig has sent housing_rate_rads (then it is used, not the
 * derivative of the angle). Any thread. */
bool source_rig_rate_measured(source_t *s);

static inline void source_destroy(source_t *s)
{
    if (s)
        s->ops->destroy(s);
}

#endif
