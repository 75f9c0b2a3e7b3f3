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

static inline void source_destroy(source_t *s)
{
    if (s)
        s->ops->destroy(s);
}

#endif
