/* The live rig as the engine's source (daemon/source.h): the newest sample
 * of each channel, written by the hub's threads and read by the engine.
 *
 * Each channel is a seqlock (Boehm, "Can seqlocks get along with
 * programming language memory models?", 2012): the writer makes the
 * sequence odd, stores the time stamp and the value, and makes it even
 * again; a reader that saw the same even sequence before and after its
 * loads has a consistent pair. Every field is an atomic and the fields are
 * stored with release and loaded with acquire (the paper's fence-free form:
 * free on x86, and ThreadSanitizer understands it, which it does not
 * fences), so the protocol is free of data races as C11 defines them. Writers are
 * serialised by a mutex among themselves; the engine never takes it, and
 * gives up on a channel after SEQ_TRIES attempts, keeping what it read the
 * period before: a read is bounded whatever the writers do. */
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <time.h>

#include "common/err.h"
#include "daemon/source.h"

#define SEQ_TRIES 4 /* attempts at a channel a writer keeps changing */

typedef struct {
    _Atomic unsigned seq; /* odd while a writer is inside */
    _Atomic double t;     /* Unix s of the newest sample; -INFINITY: none */
    _Atomic double v;
} slot_t;

typedef struct {
    source_t base;
    slot_t slot[SOURCE_RIG_CHANNELS];
    _Atomic double c_cmd;       /* the last command, N s/m (engine thread writes) */
    _Atomic bool rate_measured; /* the rig sends housing_rate_rads */
    double t0;                  /* Unix s at creation: plant_t counts from it */
    /* writers only, under wmu */
    pthread_mutex_t wmu;
    double angle_t[2], angle_v[2]; /* the two newest housing angles, [1] the newest */
    /* engine thread only: what the last read got */
    double last_t[SOURCE_RIG_CHANNELS], last_v[SOURCE_RIG_CHANNELS];
} rig_source_t;

static double unix_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* Writer side, under wmu. */
static void slot_write(slot_t *sl, double t, double v)
{
    unsigned q = atomic_load_explicit(&sl->seq, memory_order_relaxed);
    atomic_store_explicit(&sl->seq, q + 1, memory_order_relaxed);
    /* release: a reader that sees either new field sees the odd sequence after it */
    atomic_store_explicit(&sl->t, t, memory_order_release);
    atomic_store_explicit(&sl->v, v, memory_order_release);
    atomic_store_explicit(&sl->seq, q + 2, memory_order_release);
}

/* Reader side: true with a consistent pair, false after SEQ_TRIES changes. */
static bool slot_read(slot_t *sl, double *t, double *v)
{
    for (int i = 0; i < SEQ_TRIES; i++) {
        unsigned q1 = atomic_load_explicit(&sl->seq, memory_order_acquire);
        if (q1 & 1u)
            continue;
        double tt = atomic_load_explicit(&sl->t, memory_order_acquire);
        double vv = atomic_load_explicit(&sl->v, memory_order_acquire);
        if (atomic_load_explicit(&sl->seq, memory_order_relaxed) == q1) {
            *t = tt;
            *v = vv;
            return true;
        }
    }
    return false;
}

static double slot_t_relaxed(slot_t *sl)
{
    return atomic_load_explicit(&sl->t, memory_order_relaxed); /* writers: under wmu */
}

/* The derivative of the housing angle over its two newest samples, under wmu. */
static void derive_rate(rig_source_t *s)
{
    if (atomic_load_explicit(&s->rate_measured, memory_order_relaxed) ||
        !(s->angle_t[0] > -INFINITY))
        return;
    double dt = s->angle_t[1] - s->angle_t[0];
    slot_write(&s->slot[SOURCE_RIG_RATE], s->angle_t[1], (s->angle_v[1] - s->angle_v[0]) / dt);
}

bool source_rig_update(source_t *base, int ch, double t, double v)
{
    rig_source_t *s = (rig_source_t *)base;
    if (ch < 0 || ch >= SOURCE_RIG_CHANNELS || ch == FRAME_CH_damping_cmd_Nspm || !isfinite(t))
        return false;
    pthread_mutex_lock(&s->wmu);
    bool kept = false;
    if (ch == SOURCE_RIG_RATE && !atomic_load_explicit(&s->rate_measured, memory_order_relaxed)) {
        atomic_store(&s->rate_measured, true);
        slot_write(&s->slot[ch], t, v); /* replaces the derivative, whatever its time */
        kept = true;
    } else if (t > slot_t_relaxed(&s->slot[ch])) {
        slot_write(&s->slot[ch], t, v);
        kept = true;
    }
    if (ch == FRAME_CH_housing_angle_rad) { /* the two newest, for the derivative */
        if (t > s->angle_t[1]) {
            s->angle_t[0] = s->angle_t[1];
            s->angle_v[0] = s->angle_v[1];
            s->angle_t[1] = t;
            s->angle_v[1] = v;
            derive_rate(s);
        } else if (t > s->angle_t[0] && t < s->angle_t[1]) {
            s->angle_t[0] = t;
            s->angle_v[0] = v;
            derive_rate(s);
        }
    }
    pthread_mutex_unlock(&s->wmu);
    return kept;
}

bool source_rig_rate_measured(source_t *base)
{
    return atomic_load(&((rig_source_t *)base)->rate_measured);
}

static int rig_read(source_t *base, source_meas_t *m)
{
    rig_source_t *s = (rig_source_t *)base;
    double now = unix_now();
    for (int c = 0; c < SOURCE_RIG_CHANNELS; c++) {
        double t, v;
        if (slot_read(&s->slot[c], &t, &v)) {
            s->last_t[c] = t;
            s->last_v[c] = v;
        }
    }
    for (int c = 0; c < FRAME_N_CHANNELS; c++) {
        bool have = s->last_t[c] > -INFINITY;
        m->v[c] = have ? s->last_v[c] : NAN;
        m->age_s[c] = have ? now - s->last_t[c] : INFINITY;
    }
    m->v[FRAME_CH_damping_cmd_Nspm] = atomic_load_explicit(&s->c_cmd, memory_order_relaxed);
    m->age_s[FRAME_CH_damping_cmd_Nspm] = 0;
    m->housing_rate_rads = s->last_t[SOURCE_RIG_RATE] > -INFINITY ? s->last_v[SOURCE_RIG_RATE] : NAN;
    m->plant_t = now - s->t0;
    m->now_unix = now;
    m->restarted = false; /* the rig's start-ups are its own */
    return 0;
}

static void rig_command(source_t *base, double c)
{
    atomic_store_explicit(&((rig_source_t *)base)->c_cmd, c, memory_order_relaxed);
}

static int rig_request(source_t *base, const source_req_t *r)
{
    (void)base;
    (void)r;
    return TD_ENOTSUP;
}

static void rig_stats(source_t *base, source_stats_t *st)
{
    (void)base;
    *st = (source_stats_t){0};
}

static void rig_destroy(source_t *base)
{
    rig_source_t *s = (rig_source_t *)base;
    pthread_mutex_destroy(&s->wmu);
    free(s);
}

static const source_ops_t rig_ops = {
    .name = "rig",
    .read = rig_read,
    .command = rig_command,
    .request = rig_request,
    .stats = rig_stats,
    .destroy = rig_destroy,
};

source_t *source_rig_create(char *why, size_t why_len)
{
    rig_source_t *s = calloc(1, sizeof *s);
    if (!s) {
        td_why(why, why_len, "source: out of memory");
        return NULL;
    }
    s->base.ops = &rig_ops;
    for (int c = 0; c < SOURCE_RIG_CHANNELS; c++) {
        atomic_init(&s->slot[c].seq, 0);
        atomic_init(&s->slot[c].t, -INFINITY);
        atomic_init(&s->slot[c].v, NAN);
        s->last_t[c] = -INFINITY;
        s->last_v[c] = NAN;
    }
    s->angle_t[0] = s->angle_t[1] = -INFINITY;
    atomic_init(&s->c_cmd, NAN);
    atomic_init(&s->rate_measured, false);
    s->t0 = unix_now();
    pthread_mutex_init(&s->wmu, NULL);
    return &s->base;
}
