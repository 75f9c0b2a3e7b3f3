/* The simulated plant as the engine's source (daemon/source.h). The engine
 * thread steps the running simulation; a builder thread prepares each new
 * start-up (sim_create: allocation and LAPACK, milliseconds for the FEM
 * model) and frees the simulation it replaces, so neither ever runs inside a
 * control period. Hand-over is through two atomic pointer slots:
 *   ready   built by the builder, taken by the engine at its next read;
 *   retired left by the engine at the swap, freed by the builder.
 * The builder frees `retired` before it builds again, so each slot holds at
 * most one simulation. The engine wakes the builder with sem_post, which
 * never blocks. */
#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <semaphore.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/err.h"
#include "common/thread.h"
#include "daemon/source.h"

typedef struct {
    source_t base;
    plant_t plant;           /* the builder's copy */
    sim_config_t cfg;        /* the first run's; read by the builder, never written after create */
    double period_s;         /* plant time per read */
    long steps;              /* simulator steps per read */
    sim_t *sim;              /* running: engine thread only */
    double c_cmd;            /* last command, N s/m (engine thread) */
    double run_t;            /* plant s since the current start-up */
    bool diverged;           /* waiting for a start-up after a divergence */
    bool swapped;            /* the next read reports restarted */
    load_t load;             /* as last requested (engine thread); a new run gets it at the swap */
    _Atomic double c_latest; /* the command the builder starts a new fluid at */
    /* hand-over */
    _Atomic(sim_t *) ready;
    _Atomic(sim_t *) retired;
    _Atomic bool want_build; /* a start-up was requested and is not yet built */
    _Atomic bool stop;
    sem_t wake;
    pthread_t builder;
    bool builder_started;
    /* statistics: written by the builder under mu, the engine's by atomics */
    pthread_mutex_t mu;
    source_stats_t st;
    _Atomic unsigned long startups, divergences;
} sim_source_t;

static double mono(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static sim_t *build(sim_source_t *s, char *why, size_t why_len)
{
    /* built with the load of the first run: the engine gives it the current one at
     * the swap (at standstill the retarding torque is 0 whatever its parameters) */
    sim_config_t sc = s->cfg;
    plant_t p = s->plant;
    if (p.n_gears > 0)
        p.gears[0].damping = atomic_load(&s->c_latest);
    return sim_create(&p, &sc, why, why_len);
}

static void *builder_main(void *arg)
{
    sim_source_t *s = arg;
    thread_name("td-builder");
    for (;;) {
        while (sem_wait(&s->wake) != 0 && errno == EINTR)
            ;
        sim_destroy(atomic_exchange(&s->retired, NULL));
        if (atomic_load(&s->stop))
            break;
        if (!atomic_load(&s->want_build) || atomic_load(&s->ready))
            continue;
        char why[160] = "";
        double t0 = mono();
        sim_t *n = build(s, why, sizeof why);
        double ms = 1e3 * (mono() - t0);
        pthread_mutex_lock(&s->mu);
        s->st.builds += n != NULL;
        s->st.last_build_ms = ms;
        snprintf(s->st.error, sizeof s->st.error, "%s", n ? "" : why);
        pthread_mutex_unlock(&s->mu);
        if (n) {
            atomic_store(&s->ready, n);
            atomic_store(&s->want_build, false);
        }
    }
    return NULL;
}

/* Takes a built simulation, if one is ready, in place of the running one. */
static void maybe_swap(sim_source_t *s)
{
    sim_t *n = atomic_exchange(&s->ready, NULL);
    if (!n)
        return;
    atomic_store(&s->retired, s->sim); /* empty: the builder freed it before building */
    s->sim = n;
    sim_set_load(n, &s->load); /* a load changed while it was being built */
    s->run_t = 0;
    s->diverged = false;
    s->swapped = true;
    atomic_fetch_add(&s->startups, 1);
    sem_post(&s->wake); /* free the old one */
}

static int sim_read(source_t *base, source_meas_t *m)
{
    sim_source_t *s = (sim_source_t *)base;
    maybe_swap(s);
    if (s->diverged)
        return TD_EBUSY;
    for (long i = 0; i < s->steps; i++) {
        if (sim_step(s->sim, s->c_cmd) != 0) {
            s->diverged = true;
            atomic_fetch_add(&s->divergences, 1);
            atomic_store(&s->want_build, true);
            sem_post(&s->wake);
            return TD_ERANGE;
        }
    }
    s->run_t += (double)s->steps * s->cfg.dt;
    sim_frame_t f;
    sim_frame(s->sim, &f);
    m->v[FRAME_CH_motor_speed_rpm] = f.motor_speed_rpm;
    m->v[FRAME_CH_tool_speed_rpm] = f.tool_speed_rpm;
    m->v[FRAME_CH_motor_torque_Nm] = f.motor_torque_Nm;
    m->v[FRAME_CH_load_torque_Nm] = f.load_torque_Nm;
    m->v[FRAME_CH_shaft_in_torque_Nm] = f.shaft_in_torque_Nm;
    m->v[FRAME_CH_shaft_out_torque_Nm] = f.shaft_out_torque_Nm;
    m->v[FRAME_CH_housing_angle_rad] = f.housing_angle_rad;
    m->v[FRAME_CH_housing_torque_Nm] = f.housing_torque_Nm;
    m->v[FRAME_CH_damping_Nspm] = f.damping_Nspm;
    m->v[FRAME_CH_damping_cmd_Nspm] = s->c_cmd;
    m->v[FRAME_CH_stator_current_A] = f.stator_current_A;
    for (int c = 0; c < FRAME_N_CHANNELS; c++)
        m->age_s[c] = 0; /* measured this very period */
    m->housing_rate_rads = f.housing_rate_rads;
    m->plant_t = s->run_t;
    m->now_unix = 0; /* ages are 0: measured this very period */
    m->restarted = s->swapped;
    s->swapped = false;
    return 0;
}

static void sim_command(source_t *base, double c)
{
    sim_source_t *s = (sim_source_t *)base;
    s->c_cmd = c;
    atomic_store_explicit(&s->c_latest, c, memory_order_relaxed);
}

static int sim_request(source_t *base, const source_req_t *r)
{
    sim_source_t *s = (sim_source_t *)base;
    if (r->kind == SOURCE_REQ_LOAD) {
        if (load_check(&r->load))
            return TD_EINVAL;
        s->load = r->load;
        /* sim_set_load copies a few numbers: cheap enough for the engine thread */
        return sim_set_load(s->sim, &r->load);
    }
    if (atomic_load(&s->want_build) || atomic_load(&s->ready))
        return TD_EBUSY;
    atomic_store(&s->want_build, true);
    sem_post(&s->wake);
    return 0;
}

static void sim_stats(source_t *base, source_stats_t *st)
{
    sim_source_t *s = (sim_source_t *)base;
    pthread_mutex_lock(&s->mu);
    *st = s->st;
    pthread_mutex_unlock(&s->mu);
    st->startups = atomic_load(&s->startups);
    st->divergences = atomic_load(&s->divergences);
    st->building = atomic_load(&s->want_build);
}

static void sim_source_destroy(source_t *base)
{
    sim_source_t *s = (sim_source_t *)base;
    if (s->builder_started) {
        atomic_store(&s->stop, true);
        sem_post(&s->wake);
        pthread_join(s->builder, NULL);
    }
    sim_destroy(atomic_exchange(&s->ready, NULL));
    sim_destroy(atomic_exchange(&s->retired, NULL));
    sim_destroy(s->sim);
    sem_destroy(&s->wake);
    pthread_mutex_destroy(&s->mu);
    free(s);
}

static const source_ops_t sim_ops = {
    .name = "simulation",
    .read = sim_read,
    .command = sim_command,
    .request = sim_request,
    .stats = sim_stats,
    .destroy = sim_source_destroy,
};

source_t *source_sim_create(const plant_t *p, const sim_config_t *cfg, double period_s,
                            double c_initial, char *why, size_t why_len)
{
    if (!(period_s > 0) || !(cfg->dt > 0) ||
        fabs(period_s / cfg->dt - lround(period_s / cfg->dt)) > 1e-9 ||
        lround(period_s / cfg->dt) < 1) {
        td_why(why, why_len, "source: the control period must be a whole number of steps dt");
        return NULL;
    }
    sim_source_t *s = calloc(1, sizeof *s);
    if (!s) {
        td_why(why, why_len, "source: out of memory");
        return NULL;
    }
    s->base.ops = &sim_ops;
    s->plant = *p;
    s->cfg = *cfg;
    s->load = cfg->load;
    s->period_s = period_s;
    s->steps = lround(period_s / cfg->dt);
    s->c_cmd = c_initial;
    atomic_init(&s->c_latest, c_initial);
    atomic_init(&s->ready, NULL);
    atomic_init(&s->retired, NULL);
    atomic_init(&s->want_build, false);
    atomic_init(&s->stop, false);
    atomic_init(&s->startups, 1);
    atomic_init(&s->divergences, 0);
    pthread_mutex_init(&s->mu, NULL);
    if (sem_init(&s->wake, 0, 0) != 0) {
        pthread_mutex_destroy(&s->mu);
        free(s);
        td_why(why, why_len, "source: %s", strerror(errno));
        return NULL;
    }
    s->sim = build(s, why, why_len);
    s->swapped = true;
    if (!s->sim)
        goto out_destroy;
    if (pthread_create(&s->builder, NULL, builder_main, s) != 0) {
        td_why(why, why_len, "source: cannot start the builder thread");
        goto out_destroy;
    }
    s->builder_started = true;
    return &s->base;
out_destroy:
    sim_source_destroy(&s->base);
    return NULL;
}
