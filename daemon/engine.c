/* Real-time engine: paced source + controller loop (daemon/engine.h). The
 * engine steps nothing itself: the source (daemon/source.h) advances the
 * simulated plant or brings the rig's newest samples, the controller turns
 * them into the damping command, and the frame goes to the storage and
 * monitor rings. */
#define _GNU_SOURCE /* pthread_setaffinity_np, CPU_SET */
#include "daemon/engine.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include "common/err.h"
#include "common/thread.h"

#define CMD_MAX     16
#define EVENT_MAX   64
#define STAMP_LAG_S 0.05 /* at speed 1, stamps further behind the wall clock are moved to it */
#define HIST_US     4000 /* lateness / compute histogram: 1 us buckets up to 4 ms */

/* Lateness and compute time of the periods of one timing window. */
typedef struct {
    unsigned lat[HIST_US + 1], cmp[HIST_US + 1]; /* 1 us buckets */
    double lat_max, cmp_max;
    unsigned long n, overruns;
} timing_window_t;

struct engine {
    plant_t plant;
    engine_config_t cfg;
    source_t *src;
    ctl_t *ctl;
    setpoints_t sp;
    uint64_t sp_version;
    double c_cmd;
    double epoch;          /* Unix time of plant time 0 (daemon start); at speed <= 1 moved
                            * forward when the stamps fall behind the wall clock */
    double plant_clock;    /* plant seconds since the daemon started */
    double step_acc;       /* fractional control periods owed */
    _Atomic double held_s; /* plant time not run because the ring was nearly full (read
                            * directly: no frame is published while it grows) */
    unsigned long startups;
    bool was_fallback;
    bool was_stale;          /* rig: the "measurements stale" alarm is raised */
    double housing_age;      /* rig: at the latest period, s */
    double ctl_stale_s;      /* the controller's stale_s */
    double rig_t0;           /* rig: Unix s at creation, the origin of the controller's t (fixed:
                              * epoch moves when the stamps follow the wall clock) */
    engine_command_t cmd;    /* of the latest period */
    bool startup_pending;       /* an operator start-up the source could not take yet */
    const char *startup_reason; /* of the start-up being prepared */
    /* timing */
    timing_window_t win[2]; /* [cur]: this window, [cur ^ 1]: the one before */
    int cur;
    double win_start; /* monotonic s at the start of win[cur] */
    double lat_max_total;
    unsigned long periods, overruns, overruns_late, overruns_reported;
    int overrun_quiet; /* seconds since the last overrun event */
    engine_timing_t timing;
    struct timespec t_start;
    /* thread */
    pthread_t thread;
    _Atomic bool stop;
    bool realtime; /* the thread runs SCHED_FIFO */
    bool started;
    /* latest slot */
    pthread_mutex_t latest_mu;
    engine_snapshot_t latest;
    /* commands in, events out */
    pthread_mutex_t cmd_mu;
    engine_cmd_t cmds[CMD_MAX];
    int n_cmds;
    pthread_mutex_t ev_mu;
    /* the site's limits on the actuator's setpoints (engine_set_site_limits),
     * read by the HTTP threads' checks; NaN: the plant's. Each is atomic; a
     * check between a reload's two stores sees one old and one new bound,
     * both valid against the plant */
    _Atomic double site_lo, site_hi;
    engine_event_t evs[EVENT_MAX];
    int ev_head, ev_n;
    engine_event_t pending_ev[8];
    int n_pending_ev;
    ring_t ring;     /* to the storage writer */
    ring_t mon_ring; /* to the monitor (a full one drops: the monitor is not a record) */
    unsigned long frames;
};

static double wall_unix(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static double mono_s(const struct timespec *ts)
{
    return ts->tv_sec + 1e-9 * ts->tv_nsec;
}

/* The numeric setpoints' ranges: the one table that engine_check_setpoints
 * checks and GET /api/v1/setpoints/schema shows (the actuator's from the
 * plant's c_min..c_max). */
static const struct {
    const char *name; /* JSON path under "setpoints" */
    size_t off;       /* of the double in setpoints_t */
    double lo, hi;    /* inclusive; unused for the actuator's */
    bool actuator;    /* lo, hi: the plant's c_min, c_max */
    const char *unit, *what;
} SP_RANGES[ENGINE_N_RANGES] = {
    {"damping_Nspm", offsetof(setpoints_t, damping_Nspm), 0, 0, true, "N s/m",
     "per-actuator damping c in constant mode"},
    {"c_base_Nspm", offsetof(setpoints_t, c_base_Nspm), 0, 0, true, "N s/m",
     "constant part of the semi-active law, eq. (9)"},
    {"epsilon", offsetof(setpoints_t, epsilon), 1e-3, 100, false, "1",
     "correction coefficient of the semi-active law, eq. (9)"},
    {"smoothing_s", offsetof(setpoints_t, smoothing_s), 0, 1, false, "s",
     "smoothing time of the semi-active law"},
    {"load.k", offsetof(setpoints_t, k), 1e-3, 100, false, "1",
     "frequency parameter of the retarding torque, eq. (8) (1 non-resonant, 0.425 resonant)"},
    {"load.a", offsetof(setpoints_t, a), 0, 10, false, "1", "step amplitude ratio, eq. (8)"},
    {"speed_factor", offsetof(setpoints_t, speed_factor), 0.01, 1000, false, "1",
     "plant seconds per wall second (1: real time)"},
};

void engine_setpoint_ranges(const engine_t *e, engine_range_t out[ENGINE_N_RANGES])
{
    const plant_gear_t *g = e && e->plant.n_gears > 0 ? &e->plant.gears[0] : NULL;
    double lo = NAN, hi = NAN;
    if (e) {
        lo = e->site_lo;
        hi = e->site_hi;
    }
    for (int i = 0; i < ENGINE_N_RANGES; i++) {
        out[i] = (engine_range_t){SP_RANGES[i].name, SP_RANGES[i].lo, SP_RANGES[i].hi,
                                  SP_RANGES[i].unit, SP_RANGES[i].what};
        if (SP_RANGES[i].actuator) {
            out[i].lo = g ? g->c_min : 0;
            out[i].hi = g ? g->c_max : 0;
            if (isfinite(lo))
                out[i].lo = lo;
            if (isfinite(hi))
                out[i].hi = hi;
        }
    }
}

int engine_set_site_limits(engine_t *e, double lo, double hi, char *why, size_t why_len)
{
    const plant_gear_t *g = e->plant.n_gears > 0 ? &e->plant.gears[0] : NULL;
    double c_min = g ? g->c_min : 0, c_max = g ? g->c_max : 0;
    if (!isnan(lo) && !(lo >= c_min && lo <= c_max)) {
        td_why(why, why_len, "damping_min_Nspm: %g is outside the plant's actuator range [%g, %g]",
               lo, c_min, c_max);
        return TD_EINVAL;
    }
    if (!isnan(hi) && !(hi >= c_min && hi <= c_max)) {
        td_why(why, why_len, "damping_max_Nspm: %g is outside the plant's actuator range [%g, %g]",
               hi, c_min, c_max);
        return TD_EINVAL;
    }
    if ((isnan(lo) ? c_min : lo) > (isnan(hi) ? c_max : hi)) {
        td_why(why, why_len, "damping_min_Nspm: %g is above damping_max_Nspm %g",
               isnan(lo) ? c_min : lo, isnan(hi) ? c_max : hi);
        return TD_EINVAL;
    }
    e->site_lo = lo;
    e->site_hi = hi;
    return 0;
}

int engine_check_setpoints(const engine_t *e, const setpoints_t *sp, char *why, size_t why_len)
{
    engine_range_t r[ENGINE_N_RANGES];
    engine_setpoint_ranges(e, r);
    for (int i = 0; i < ENGINE_N_RANGES; i++) {
        double v;
        memcpy(&v, (const char *)sp + SP_RANGES[i].off, sizeof v);
        if (!(v >= r[i].lo && v <= r[i].hi)) {
            td_why(why, why_len, "setpoints.%s: must be in [%g, %g], got %g", r[i].name, r[i].lo,
                   r[i].hi, v);
            return TD_EINVAL;
        }
    }
    if (sp->mode != CTL_OFF && sp->mode != CTL_CONSTANT && sp->mode != CTL_SEMI_ACTIVE) {
        td_why(why, why_len, "setpoints.damping_mode: must be off, constant or semi-active");
        return TD_EINVAL;
    }
    if (sp->load_kind != LOAD_SQUARE && sp->load_kind != LOAD_STOCHASTIC) {
        td_why(why, why_len, "setpoints.load.kind: must be square or stochastic");
        return TD_EINVAL;
    }
    return 0;
}

static void ctl_config_from(const engine_t *e, const setpoints_t *sp, ctl_config_t *c)
{
    ctl_config_default(c, &e->plant.gears[0]);
    c->mode = sp->mode;
    c->constant_Nspm = sp->damping_Nspm;
    c->epsilon = sp->epsilon;
    c->c_base_Nspm = sp->c_base_Nspm;
    c->smoothing_s = sp->smoothing_s;
    c->period_s = e->cfg.period_s;
    if (e->cfg.stale_s > 0)
        c->stale_s = e->cfg.stale_s;
}

/* Plant seconds per wall second: the rig runs in real time. */
static double speed_of(const engine_t *e)
{
    return e->cfg.rig ? 1.0 : e->sp.speed_factor;
}

/* SCHED_FIFO priority 20 for a real-time run (speed <= 1), when allowed (root
 * or CAP_SYS_NICE); a run faster than real time computes flat out and would
 * starve the machine at that priority, so it runs as an ordinary thread.
 * e->realtime says what the thread has now. */
static void set_priority(engine_t *e, bool rt)
{
    struct sched_param prio = {.sched_priority = rt ? 20 : 0};
    int rc = pthread_setschedparam(pthread_self(), rt ? SCHED_FIFO : SCHED_OTHER, &prio);
    e->realtime = rt && rc == 0;
}

static void queue_event(engine_t *e, const char *kind, const char *fmt, const char *arg)
{
    if (e->n_pending_ev >= (int)(sizeof e->pending_ev / sizeof e->pending_ev[0]))
        return;
    engine_event_t *ev = &e->pending_ev[e->n_pending_ev++];
    ev->t = e->epoch + e->plant_clock;
    snprintf(ev->kind, sizeof ev->kind, "%s", kind);
    snprintf(ev->message, sizeof ev->message, fmt, arg);
}

/* Moves pending events to the shared queue (trylock: never waits). */
static void flush_events(engine_t *e)
{
    if (e->n_pending_ev == 0 || pthread_mutex_trylock(&e->ev_mu) != 0)
        return;
    for (int i = 0; i < e->n_pending_ev; i++) {
        if (e->ev_n == EVENT_MAX) { /* drop the oldest */
            e->ev_head = (e->ev_head + 1) % EVENT_MAX;
            e->ev_n--;
        }
        e->evs[(e->ev_head + e->ev_n++) % EVENT_MAX] = e->pending_ev[i];
    }
    e->n_pending_ev = 0;
    pthread_mutex_unlock(&e->ev_mu);
}

/* Asks the source for a start-up; one it cannot take yet (one is being
 * prepared) stays pending and is asked again next period. */
static void request_startup(engine_t *e)
{
    source_req_t r = {.kind = SOURCE_REQ_STARTUP};
    int rc = e->src->ops->request(e->src, &r);
    e->startup_pending = rc == TD_EBUSY;
    if (rc == 0)
        e->startup_reason = "start-up from standstill (operator)";
    else if (rc != TD_EBUSY)
        queue_event(e, "error", "%s", "start-up refused by the source");
}

static void apply_commands(engine_t *e)
{
    if (e->startup_pending)
        request_startup(e);
    engine_cmd_t cmds[CMD_MAX];
    int n = 0;
    if (pthread_mutex_trylock(&e->cmd_mu) != 0)
        return;
    n = e->n_cmds;
    memcpy(cmds, e->cmds, (size_t)n * sizeof cmds[0]);
    e->n_cmds = 0;
    pthread_mutex_unlock(&e->cmd_mu);
    for (int i = 0; i < n; i++) {
        char why[200];
        if (cmds[i].kind == ENGINE_CMD_STARTUP) {
            request_startup(e);
            continue;
        }
        setpoints_t old = e->sp, *sp = &cmds[i].sp;
        ctl_config_t cc;
        ctl_config_from(e, sp, &cc);
        if (ctl_set_config(e->ctl, &cc, why, sizeof why) != 0)
            continue; /* validated by the API already; keep the old set */
        e->sp = *sp;
        e->sp_version++;
        if (!e->cfg.rig && (old.speed_factor <= 1) != (sp->speed_factor <= 1))
            set_priority(e, sp->speed_factor <= 1); /* across real time */
        if (old.mode != sp->mode)
            queue_event(e, "mode", "damping mode %s", ctl_mode_name(sp->mode));
        if (old.k != sp->k || old.a != sp->a || old.load_kind != sp->load_kind ||
            old.seed != sp->seed) {
            source_req_t r = {.kind = SOURCE_REQ_LOAD, .load = e->cfg.sim.load};
            r.load.k = sp->k;
            r.load.a = sp->a;
            r.load.kind = sp->load_kind;
            r.load.seed = sp->seed;
            if (e->src->ops->request(e->src, &r) == 0)
                queue_event(e, "load", "%s",
                            sp->load_kind == LOAD_SQUARE ? "load changed (square)"
                                                         : "load changed (stochastic)");
        }
    }
}

static void hist_add(unsigned *h, double us)
{
    int b = us < 0 ? 0 : (us > HIST_US ? HIST_US : (int)us);
    h[b]++;
}

/* The q-quantile of the union of histograms a and b (n entries in all). */
static double hist_pct(const unsigned *a, const unsigned *b, unsigned long n, double q)
{
    unsigned long want = (unsigned long)ceil(q * (double)n), acc = 0;
    for (int k = 0; k <= HIST_US; k++) {
        acc += a[k] + b[k];
        if (acc >= want && acc > 0)
            return k;
    }
    return HIST_US;
}

/* Accounts one period to the current window; rolls the windows over every
 * window_s and publishes the figures once a second (then returns true). */
static bool account(engine_t *e, double late_us, double cmp_us, bool overrun, double now,
                    double *last_stats)
{
    const double window = e->cfg.window_s > 0 ? e->cfg.window_s : ENGINE_WINDOW_S;
    if (now - e->win_start >= window) {
        e->cur ^= 1;
        memset(&e->win[e->cur], 0, sizeof e->win[e->cur]);
        e->win_start = now;
    }
    timing_window_t *w = &e->win[e->cur];
    hist_add(w->lat, late_us);
    hist_add(w->cmp, cmp_us);
    w->lat_max = fmax(w->lat_max, late_us);
    w->cmp_max = fmax(w->cmp_max, cmp_us);
    w->n++;
    w->overruns += overrun;
    e->lat_max_total = fmax(e->lat_max_total, late_us);
    if (now - *last_stats < 1.0)
        return false;
    *last_stats = now;
    const timing_window_t *p = &e->win[e->cur ^ 1];
    unsigned long n = w->n + p->n;
    engine_timing_t *t = &e->timing;
    t->jitter_p50_us = hist_pct(w->lat, p->lat, n, 0.5);
    t->jitter_p99_us = hist_pct(w->lat, p->lat, n, 0.99);
    t->jitter_max_us = fmax(w->lat_max, p->lat_max);
    t->compute_p50_us = hist_pct(w->cmp, p->cmp, n, 0.5);
    t->compute_max_us = fmax(w->cmp_max, p->cmp_max);
    t->window_s = now - e->win_start + (p->n ? window : 0);
    t->jitter_max_total_us = e->lat_max_total;
    t->window_overruns = w->overruns + p->overruns;
    t->periods = e->periods;
    t->overruns = e->overruns;
    t->overruns_late = e->overruns_late;
    return true;
}

static void publish(engine_t *e, const frame_t *f)
{
    if (pthread_mutex_trylock(&e->latest_mu) != 0)
        return; /* a reader is copying: publish next period */
    engine_snapshot_t *s = &e->latest;
    s->frame = *f;
    ctl_status(e->ctl, &s->ctl);
    s->sp = e->sp;
    s->sp_version = e->sp_version;
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    s->uptime_s = mono_s(&now) - mono_s(&e->t_start);
    s->timing = e->timing; /* percentiles: refreshed once a second */
    s->timing.periods = e->periods;
    s->timing.overruns = e->overruns;
    s->frames = e->frames;
    s->startups = e->startups;
    s->running = true;
    s->realtime = e->realtime;
    s->command = e->cmd;
    s->rig = e->cfg.rig;
    s->meas_stale = e->was_stale;
    s->housing_age_s = e->housing_age;
    pthread_mutex_unlock(&e->latest_mu);
}

/* One control period of plant time: the source's newest measurements, the
 * controller on them, the command back to the source, a frame. */
static void control_period(engine_t *e)
{
    source_meas_t m;
    int rc = e->src->ops->read(e->src, &m);
    e->plant_clock += e->cfg.period_s;
    if (rc == TD_ERANGE) {
        queue_event(e, "error", "%s", "simulation diverged: restarting");
        e->startup_reason = "start-up from standstill (after a divergence)";
    }
    if (rc)
        return; /* nothing to read this period (a start-up being prepared) */
    if (m.restarted) {
        e->startups++;
        queue_event(e, "startup", "%s", e->startup_reason);
    }
    /* the controller sees what a rig measures. Simulation: measured this
     * period, at the engine's clock. Rig: the time of the older of the newest
     * housing torque and angle samples (exact: now_unix - age), so t stays put
     * while no new sample comes, and their age, which the controller checks
     * against stale_s */
    double age = 0, sample_t = e->epoch + e->plant_clock, t = e->plant_clock;
    if (e->cfg.rig) {
        age = fmax(m.age_s[FRAME_CH_housing_torque_Nm], m.age_s[FRAME_CH_housing_angle_rad]);
        sample_t = isinf(age) ? NAN : m.now_unix - age;
        t = sample_t - e->rig_t0;
    }
    ctl_meas_t cm = {
        .t = t,
        .age_s = age,
        .housing_torque_Nm = m.v[FRAME_CH_housing_torque_Nm],
        .housing_angle_rad = m.v[FRAME_CH_housing_angle_rad],
        .housing_rate_rads = m.housing_rate_rads,
        .motor_speed_rpm = m.v[FRAME_CH_motor_speed_rpm],
        .tool_speed_rpm = m.v[FRAME_CH_tool_speed_rpm],
        .shaft_in_torque_Nm = m.v[FRAME_CH_shaft_in_torque_Nm],
        .shaft_out_torque_Nm = m.v[FRAME_CH_shaft_out_torque_Nm],
        .damping_Nspm = m.v[FRAME_CH_damping_Nspm],
    };
    e->c_cmd = ctl_update(e->ctl, &cm);
    e->src->ops->command(e->src, e->c_cmd);
    ctl_status_t st;
    ctl_status(e->ctl, &st);
    if (st.fallback != e->was_fallback) {
        queue_event(e, st.fallback ? "fallback" : "recovered", "%s",
                    st.fallback ? st.reason : "measurements good again");
        e->was_fallback = st.fallback;
    }
    if (e->cfg.rig) {
        bool stale = !(age <= e->ctl_stale_s);
        if (stale != e->was_stale) {
            char msg[96];
            if (!stale)
                snprintf(msg, sizeof msg, "measurements fresh again");
            else if (isinf(age))
                snprintf(msg, sizeof msg, "measurements stale: no housing sample yet");
            else
                snprintf(msg, sizeof msg, "measurements stale: the housing sample is %.3g s old "
                         "(rig_max_age_s %.3g)", age, e->ctl_stale_s);
            queue_event(e, stale ? "alarm" : "recovered", "%s", msg);
            e->was_stale = stale;
        }
        e->housing_age = age;
    }
    frame_t fr = {.t = e->epoch + e->plant_clock, .plant_t = m.plant_t};
    e->cmd = (engine_command_t){.seq = e->cmd.seq + 1,
                                .t = fr.t,
                                .damping_Nspm = e->c_cmd,
                                .mode = st.mode,
                                .fallback = st.fallback,
                                .sample_t = sample_t,
                                .ctl_t = t};
    if (e->cfg.on_command)
        e->cfg.on_command(e->cfg.command_ctx, &e->cmd);
    memcpy(fr.v, m.v, sizeof fr.v);
    fr.v[FRAME_CH_damping_cmd_Nspm] = e->c_cmd;
    ring_push(&e->ring, &fr);
    if (e->mon_ring.cap)
        ring_push(&e->mon_ring, &fr);
    e->frames++;
    publish(e, &fr);
}

/* At speed <= 1 frames carry the wall clock: when the engine resynchronised
 * (it skipped the plant time it was behind) or, at speed 1, the stamps fell
 * more than STAMP_LAG_S behind the wall clock (a forward step of the clock),
 * the stamps jump to the wall clock; they never run ahead of it. At speed
 * < 1 (slow motion) they lag between resynchronisations; at speed > 1 they
 * run ahead by design. */
static void follow_wall_clock(engine_t *e, bool resynced)
{
    if (speed_of(e) > 1)
        return;
    double lag = wall_unix() - (e->epoch + e->plant_clock);
    if (!(lag > (resynced ? 0 : STAMP_LAG_S)) || (!resynced && speed_of(e) != 1))
        return;
    e->epoch += lag;
    char msg[64];
    snprintf(msg, sizeof msg, "%.3f", lag);
    queue_event(e, "clock", "frames are stamped %s s later: back on the wall clock", msg);
}

static inline void cpu_relax(void)
{
#if defined(__x86_64__) || defined(__i386__)
    __builtin_ia32_pause();
#endif
}

static bool before(const struct timespec *a, const struct timespec *b)
{
    return a->tv_sec < b->tv_sec || (a->tv_sec == b->tv_sec && a->tv_nsec < b->tv_nsec);
}

/* Waits until the absolute time `at`: sleeps until spin_ns before it, then
 * spins. The early wake-up absorbs the kernel's wake-up latency (a vCPU's exit
 * from idle, a non-preemptible kernel section of another task on this CPU). */
static void wait_until(const struct timespec *at, long spin_ns)
{
    struct timespec wake = *at;
    wake.tv_nsec -= spin_ns;
    while (wake.tv_nsec < 0) {
        wake.tv_nsec += 1000000000L;
        wake.tv_sec--;
    }
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &wake, NULL) == EINTR)
        ;
    struct timespec t;
    while (spin_ns > 0 && clock_gettime(CLOCK_MONOTONIC, &t) == 0 && before(&t, at))
        cpu_relax();
}

static void *engine_main(void *arg)
{
    engine_t *e = arg;
    thread_name("td-engine");
    /* real-time priority when allowed (root or CAP_SYS_NICE); else best effort */
    set_priority(e, speed_of(e) <= 1);
    if (e->cfg.pin) {
        cpu_set_t set;
        CPU_ZERO(&set);
        CPU_SET(e->cfg.cpu, &set);
        e->timing.pinned = pthread_setaffinity_np(pthread_self(), sizeof set, &set) == 0;
        e->timing.cpu = e->cfg.cpu;
    }
    e->timing.spin_us = 1e6 * e->cfg.spin_s;
    const long spin_ns = lround(e->cfg.spin_s * 1e9);
    const double period = e->cfg.period_s;
    struct timespec next;
    clock_gettime(CLOCK_MONOTONIC, &next);
    e->t_start = next;
    e->win_start = mono_s(&next);
    double last_stats = e->win_start - 0.9; /* the first figures after 0.1 s */
    if (speed_of(e) <= 1) {                  /* the thread starts a little after engine_create */
        double lag = wall_unix() - (e->epoch + e->plant_clock);
        e->epoch += lag > 0 ? lag : 0;
    }
    while (!atomic_load(&e->stop)) {
        long ns = next.tv_nsec + (long)lround(period * 1e9);
        next.tv_sec += ns / 1000000000L;
        next.tv_nsec = ns % 1000000000L;
        wait_until(&next, spin_ns);
        struct timespec woke, done;
        clock_gettime(CLOCK_MONOTONIC, &woke);
        double late_us = (mono_s(&woke) - mono_s(&next)) * 1e6;
        apply_commands(e);
        /* plant time owed this period */
        e->step_acc += speed_of(e);
        while (e->step_acc >= 1.0 - 1e-12) {
            /* faster than real time the storage sets the pace: with the ring
             * 3/4 full the plant waits rather than a frame being dropped */
            if (speed_of(e) > 1 && ring_used(&e->ring) > e->ring.cap - e->ring.cap / 4) {
                double owed = floor(e->step_acc + 1e-12);
                atomic_store_explicit(&e->held_s,
                                      atomic_load_explicit(&e->held_s, memory_order_relaxed) +
                                          owed * e->cfg.period_s,
                                      memory_order_relaxed);
                e->step_acc -= owed;
                break;
            }
            control_period(e);
            e->step_acc -= 1.0;
        }
        flush_events(e);
        clock_gettime(CLOCK_MONOTONIC, &done);
        double cmp_us = (mono_s(&done) - mono_s(&woke)) * 1e6;
        e->periods++;
        bool overrun = late_us + cmp_us > period * 1e6;
        if (overrun) {
            e->overruns++;
            e->overruns_late += late_us > period * 1e6;
            if (mono_s(&done) - mono_s(&next) > 10 * period) { /* far behind: resynchronise */
                next = done;
                follow_wall_clock(e, true);
            }
        }
        if (account(e, late_us, cmp_us, overrun, mono_s(&done), &last_stats)) {
            follow_wall_clock(e, false);
            if (e->overruns > e->overruns_reported &&
                ++e->overrun_quiet >= 60) { /* once a minute */
                e->overrun_quiet = 0;
                char msg[64];
                snprintf(msg, sizeof msg, "%lu", e->overruns - e->overruns_reported);
                queue_event(e, "overrun", "%s period overrun(s) since the last report", msg);
                e->overruns_reported = e->overruns;
            }
        }
    }
    return NULL;
}

engine_t *engine_create(const engine_config_t *cfg, char *why, size_t why_len)
{
    if (cfg->plant->n_gears < 1 || !cfg->plant->has_motor) {
        source_destroy(cfg->source); /* ours also on failure */
        td_why(why, why_len, "plant: needs a gear stage with a housing and a motor");
        return NULL;
    }
    if (cfg->rig && !cfg->source) {
        td_why(why, why_len, "engine: rig mode needs the rig's source");
        return NULL;
    }
    engine_t *e = calloc(1, sizeof *e);
    if (!e) {
        source_destroy(cfg->source);
        td_why(why, why_len, "out of memory");
        return NULL;
    }
    e->plant = *cfg->plant;
    e->cfg = *cfg;
    e->cfg.plant = &e->plant;
    e->sp = cfg->initial;
    pthread_mutex_init(&e->latest_mu, NULL);
    pthread_mutex_init(&e->cmd_mu, NULL);
    e->site_lo = NAN;
    e->site_hi = NAN;
    pthread_mutex_init(&e->ev_mu, NULL);
    e->src = cfg->source; /* ours from here, also on failure */
    e->cfg.source = NULL;
    e->latest.sp = e->sp; /* what a snapshot shows until the first period */
    e->startup_reason = "start-up from standstill (daemon start)";
    if (engine_check_setpoints(e, &e->sp, why, why_len))
        goto out_destroy;
    if (ring_init(&e->ring, cfg->ring_frames ? cfg->ring_frames : 1 << 16) ||
        (cfg->monitor_frames && ring_init(&e->mon_ring, cfg->monitor_frames))) {
        td_why(why, why_len, "engine: out of memory for the frame rings");
        goto out_destroy;
    }
    ctl_config_t cc;
    ctl_config_from(e, &e->sp, &cc);
    if (!(e->ctl = ctl_create(&cc, why, why_len)))
        goto out_destroy;
    e->ctl_stale_s = cc.stale_s;
    e->housing_age = INFINITY;
    ctl_meas_t m0 = {.t = -cfg->period_s};
    e->c_cmd = ctl_update(e->ctl, &m0); /* the fluid starts at the first command */
    e->epoch = e->rig_t0 = wall_unix();
    if (e->epoch <= cfg->epoch_min) /* time must not go back across restarts (at speed <= 1
                                     * the daemon refuses a file more than 1 s ahead) */
        e->epoch = cfg->epoch_min + 1e-3;
    if (!e->src) { /* the simulated plant, its fluid at the first command */
        sim_config_t sc = cfg->sim;
        sc.load.k = e->sp.k;
        sc.load.a = e->sp.a;
        sc.load.kind = e->sp.load_kind;
        sc.load.seed = e->sp.seed;
        e->src = source_sim_create(&e->plant, &sc, cfg->period_s, e->c_cmd, why, why_len);
        if (!e->src)
            goto out_destroy;
    }
    e->src->ops->command(e->src, e->c_cmd);
    return e;
out_destroy:
    engine_destroy(e);
    return NULL;
}

int engine_start(engine_t *e)
{
    atomic_store(&e->stop, false);
    if (pthread_create(&e->thread, NULL, engine_main, e) != 0)
        return TD_ENOMEM;
    e->started = true;
    return 0;
}

void engine_stop(engine_t *e)
{
    if (!e || !e->started)
        return;
    atomic_store(&e->stop, true);
    pthread_join(e->thread, NULL);
    e->started = false;
    flush_events(e);
}

void engine_destroy(engine_t *e)
{
    if (!e)
        return;
    engine_stop(e);
    source_destroy(e->src);
    ctl_destroy(e->ctl);
    ring_free(&e->ring);
    ring_free(&e->mon_ring);
    pthread_mutex_destroy(&e->latest_mu);
    pthread_mutex_destroy(&e->cmd_mu);
    pthread_mutex_destroy(&e->ev_mu);
    free(e);
}

void engine_snapshot(engine_t *e, engine_snapshot_t *s)
{
    pthread_mutex_lock(&e->latest_mu);
    *s = e->latest;
    pthread_mutex_unlock(&e->latest_mu);
    s->held_s = atomic_load_explicit(&e->held_s, memory_order_relaxed);
    s->dropped = atomic_load(&e->ring.dropped);
    s->monitor_dropped = e->mon_ring.cap ? atomic_load(&e->mon_ring.dropped) : 0;
    e->src->ops->stats(e->src, &s->source);
    s->source_name = e->src->ops->name;
}

int engine_submit(engine_t *e, const engine_cmd_t *c)
{
    pthread_mutex_lock(&e->cmd_mu);
    int rc = TD_EBUSY;
    if (e->n_cmds < CMD_MAX) {
        e->cmds[e->n_cmds++] = *c;
        rc = 0;
    }
    pthread_mutex_unlock(&e->cmd_mu);
    return rc;
}

ring_t *engine_ring(engine_t *e)
{
    return &e->ring;
}

ring_t *engine_monitor_ring(engine_t *e)
{
    return e->mon_ring.cap ? &e->mon_ring : NULL;
}

bool engine_pop_event(engine_t *e, engine_event_t *ev)
{
    pthread_mutex_lock(&e->ev_mu);
    bool ok = e->ev_n > 0;
    if (ok) {
        *ev = e->evs[e->ev_head];
        e->ev_head = (e->ev_head + 1) % EVENT_MAX;
        e->ev_n--;
    }
    pthread_mutex_unlock(&e->ev_mu);
    return ok;
}

const plant_t *engine_plant(const engine_t *e)
{
    return &e->plant;
}
