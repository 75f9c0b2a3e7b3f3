/* The hub of rig mode (daemon/rig.h): newest values, monitor, unknown
 * names, storage and the counters, for batches from every transport. */
#include "daemon/rig.h"

#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/err.h"
#include "common/log.h"
#include "daemon/config.h"

#define FEED_FRAMES  512  /* frames handed to the monitor at once */
#define SEEN_SLOTS   2048 /* unknown names remembered (open addressing, at most half full) */
#define SEEN_MAX     (SEEN_SLOTS / 2)

const char *const rig_refusal_names[RIG_N_REFUSALS] = {
#define XX(id, name) name,
    RIG_REFUSALS(XX)
#undef XX
};

struct rig {
    rig_config_t cfg;
    char measurement[64];
    double t0; /* Unix s at creation: the monitor frames' plant_t counts from it */
    /* the monitor's feed, under mmu */
    pthread_mutex_t mmu;
    double mon_t;          /* Unix s of the newest sample fed (later ones only are fed) */
    ingest_sample_t *ms;   /* scratch: the samples to feed */
    size_t ms_cap;
    frame_t frames[FEED_FRAMES];
    /* unknown names, under umu */
    pthread_mutex_t umu;
    char (*seen)[CHANMAP_NAME_MAX + 1]; /* SEEN_SLOTS names, "" = free */
    int n_seen;
    bool seen_full_logged;
    /* counters, under smu */
    pthread_mutex_t smu;
    rig_stats_t st;
};

static double unix_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

rig_refusal_t rig_refusal_of(int rc)
{
    switch (rc) {
    case TD_EPARSE:
        return RIG_REFUSED_SYNTAX;
    case TD_EINVAL:
    case TD_ERANGE:
        return RIG_REFUSED_VALUE;
    case TD_ETOOBIG:
        return RIG_REFUSED_TOO_LARGE;
    case TD_EMEDIA:
        return RIG_REFUSED_MEDIA;
    case TD_ECONFLICT:
        return RIG_REFUSED_CONFLICT;
    case TD_EBUSY:
        return RIG_REFUSED_BUSY;
    case TD_EFULL:
        return RIG_REFUSED_FULL;
    case TD_ENOTSUP:
        return RIG_REFUSED_NOT_STORED;
    default:
        return RIG_REFUSED_STORAGE;
    }
}

rig_t *rig_create(const rig_config_t *cfg, char *why, size_t why_len)
{
    if (!cfg || !cfg->map) {
        td_why(why, why_len, "rig: no channel map");
        return NULL;
    }
    bool ours = chanmap_n_ours(cfg->map) == SOURCE_RIG_CHANNELS;
    for (int i = 0; ours && i < FRAME_N_CHANNELS; i++)
        ours = !strcmp(chanmap_our_name(cfg->map, i), frame_channel_names[i]);
    if (!ours || strcmp(chanmap_our_name(cfg->map, SOURCE_RIG_RATE), CONFIG_RATE_CHANNEL)) {
        td_why(why, why_len, "rig: the map's channels must be the frame's, then %s",
               CONFIG_RATE_CHANNEL);
        return NULL;
    }
    if (cfg->measurement && strlen(cfg->measurement) >= sizeof ((rig_t *)0)->measurement) {
        td_why(why, why_len, "rig: measurement longer than 63 bytes");
        return NULL;
    }
    rig_t *r = calloc(1, sizeof *r);
    if (!r || !(r->seen = calloc(SEEN_SLOTS, sizeof *r->seen))) {
        free(r);
        td_why(why, why_len, "rig: out of memory");
        return NULL;
    }
    r->cfg = *cfg;
    snprintf(r->measurement, sizeof r->measurement, "%s", cfg->measurement ? cfg->measurement : "");
    r->cfg.measurement = r->measurement;
    r->t0 = unix_now();
    r->mon_t = -INFINITY;
    r->st.newest_t = NAN;
    pthread_mutex_init(&r->mmu, NULL);
    pthread_mutex_init(&r->umu, NULL);
    pthread_mutex_init(&r->smu, NULL);
    return r;
}

void rig_destroy(rig_t *r)
{
    if (!r)
        return;
    pthread_mutex_destroy(&r->mmu);
    pthread_mutex_destroy(&r->umu);
    pthread_mutex_destroy(&r->smu);
    free(r->ms);
    free(r->seen);
    free(r);
}

static int by_time(const void *a, const void *b)
{
    double x = ((const ingest_sample_t *)a)->t, y = ((const ingest_sample_t *)b)->t;
    return (x > y) - (x < y);
}

/* The monitor's frames to the monitor and condition monitoring (mmu held). */
static void feed_frames(rig_t *r, const frame_t *f, size_t n)
{
    monitor_feed(r->cfg.monitor, f, n);
    if (r->cfg.cm)
        cm_feed(r->cfg.cm, f, n, r->cfg.monitor);
}

/* The batch's samples later than the newest fed so far, as frames in time
 * order, one per time stamp (channels not given at it NaN): the monitor
 * sees what a frame-by-frame source would have given it. */
static void feed_monitor(rig_t *r, const ingest_batch_t *b)
{
    if (!r->cfg.monitor)
        return;
    pthread_mutex_lock(&r->mmu);
    if (b->n > r->ms_cap) {
        ingest_sample_t *n = realloc(r->ms, b->n * sizeof *n);
        if (!n) {
            pthread_mutex_unlock(&r->mmu);
            LOG_RATELIMITED(LOG_WARNING, "rig", "out of memory: a batch was not shown to the "
                                                "monitor");
            return;
        }
        r->ms = n;
        r->ms_cap = b->n;
    }
    size_t n = 0;
    bool sorted = true;
    for (size_t i = 0; i < b->n; i++) {
        const ingest_sample_t *s = &b->s[i];
        if (s->ch >= FRAME_N_CHANNELS || s->ch == FRAME_CH_damping_cmd_Nspm || !(s->t > r->mon_t))
            continue;
        sorted = sorted && (n == 0 || s->t >= r->ms[n - 1].t);
        r->ms[n++] = *s;
    }
    if (!sorted)
        qsort(r->ms, n, sizeof *r->ms, by_time);
    size_t nf = 0;
    for (size_t i = 0; i < n; i++) {
        const ingest_sample_t *s = &r->ms[i];
        if (nf == 0 || r->frames[nf - 1].t != s->t) {
            if (nf == FEED_FRAMES) { /* every frame held is complete */
                feed_frames(r, r->frames, nf);
                nf = 0;
            }
            frame_t *f = &r->frames[nf++];
            f->t = s->t;
            f->plant_t = s->t - r->t0;
            for (int c = 0; c < FRAME_N_CHANNELS; c++)
                f->v[c] = NAN;
        }
        r->frames[nf - 1].v[s->ch] = s->v;
    }
    feed_frames(r, r->frames, nf);
    if (n > 0)
        r->mon_t = r->ms[n - 1].t;
    pthread_mutex_unlock(&r->mmu);
}

static uint32_t fnv1a(const char *s)
{
    uint32_t h = 2166136261u;
    for (; *s; s++)
        h = (h ^ (unsigned char)*s) * 16777619u;
    return h;
}

/* Each unknown name once: remembered, logged, recorded as an event. */
static void note_unknown(rig_t *r, const ingest_report_t *rep)
{
    if (!rep || rep->n_unknown == 0)
        return;
    char fresh[INGEST_UNKNOWN_LIST][CHANMAP_NAME_MAX + 1];
    int n_fresh = 0;
    bool full_now = false;
    pthread_mutex_lock(&r->umu);
    for (int i = 0; i < rep->n_unknown && i < INGEST_UNKNOWN_LIST; i++) {
        char name[CHANMAP_NAME_MAX + 1];
        snprintf(name, sizeof name, "%s", rep->unknown_names[i]);
        for (char *p = name; *p; p++) /* for the log: no control characters */
            if ((unsigned char)*p < 0x20 || *p == 0x7f)
                *p = '?';
        if (!name[0])
            continue;
        uint32_t h = fnv1a(name) & (SEEN_SLOTS - 1);
        while (r->seen[h][0] && strcmp(r->seen[h], name))
            h = (h + 1) & (SEEN_SLOTS - 1);
        if (r->seen[h][0])
            continue; /* reported before */
        if (r->n_seen == SEEN_MAX) {
            full_now = !r->seen_full_logged;
            r->seen_full_logged = true;
            continue;
        }
        memcpy(r->seen[h], name, sizeof name);
        r->n_seen++;
        memcpy(fresh[n_fresh++], name, sizeof name);
    }
    pthread_mutex_unlock(&r->umu);
    if (n_fresh || full_now) {
        pthread_mutex_lock(&r->smu);
        for (int i = 0; i < n_fresh; i++) {
            if (r->st.n_listed < RIG_UNKNOWN_MAX)
                memcpy(r->st.unknown_names[r->st.n_listed++], fresh[i], sizeof fresh[i]);
            r->st.n_unknown_names++;
        }
        pthread_mutex_unlock(&r->smu);
    }
    double now = unix_now();
    for (int i = 0; i < n_fresh; i++) {
        log_msg(LOG_WARNING, "rig",
                "unknown channel '%s': its values are dropped (reported once; map it with "
                "channel.%s = <our channel>, or channel.%s = ignore)",
                fresh[i], fresh[i], fresh[i]);
        if (r->cfg.event) {
            char msg[128];
            snprintf(msg, sizeof msg, "unknown channel '%.63s': its values are dropped", fresh[i]);
            r->cfg.event(r->cfg.event_ctx, now, "unknown_channel", msg);
        }
    }
    if (full_now)
        log_msg(LOG_WARNING, "rig", "more than %d distinct unknown channel names: later ones are "
                "counted but no longer reported one by one", SEEN_MAX);
}

static void count_refusal(rig_t *r, int rc, size_t samples, bool wait, bool stored_side)
{
    pthread_mutex_lock(&r->smu);
    r->st.refused[rig_refusal_of(rc)]++;
    r->st.refused_samples += samples;
    if (!wait && stored_side) {
        r->st.dropped++;
        r->st.dropped_samples += samples;
    }
    pthread_mutex_unlock(&r->smu);
}

void rig_refused(rig_t *r, int rc)
{
    count_refusal(r, rc, 0, true, false);
}

int rig_accept(rig_t *r, const ingest_batch_t *b, const ingest_report_t *rep, bool wait,
               rig_result_t *res, char *why, size_t why_len)
{
    rig_result_t local;
    if (!res)
        res = &local;
    memset(res, 0, sizeof *res);
    if (why_len)
        why[0] = '\0';
    res->accepted = b->n;
    if (rep) {
        res->duplicates = rep->duplicates;
        res->ignored = rep->ignored;
        res->unknown = rep->unknown;
        res->n_unknown = rep->n_unknown;
        res->unknown_more = rep->unknown_more;
        memcpy(res->unknown_names, rep->unknown_names, sizeof res->unknown_names);
    }
    /* the newest (and for the angle the second newest) sample of each channel */
    double best_t[SOURCE_RIG_CHANNELS], best_v[SOURCE_RIG_CHANNELS], a2_t = -INFINITY, a2_v = 0;
    for (int c = 0; c < SOURCE_RIG_CHANNELS; c++)
        best_t[c] = -INFINITY, best_v[c] = NAN;
    size_t n_store = 0, n_cmd = 0;
    double newest = -INFINITY;
    for (size_t i = 0; i < b->n; i++) {
        const ingest_sample_t *s = &b->s[i];
        if (s->ch >= SOURCE_RIG_CHANNELS)
            continue; /* not a map of ours: rig_create checked */
        if (s->ch == FRAME_CH_damping_cmd_Nspm) {
            n_cmd++;
            continue;
        }
        n_store += s->ch < FRAME_N_CHANNELS;
        newest = fmax(newest, s->t);
        if (s->t > best_t[s->ch]) {
            if (s->ch == FRAME_CH_housing_angle_rad)
                a2_t = best_t[s->ch], a2_v = best_v[s->ch];
            best_t[s->ch] = s->t;
            best_v[s->ch] = s->v;
        } else if (s->ch == FRAME_CH_housing_angle_rad && s->t > a2_t && s->t < best_t[s->ch]) {
            a2_t = s->t;
            a2_v = s->v;
        }
    }
    res->accepted -= n_cmd;
    res->ignored += n_cmd;
    unsigned long updates = 0;
    if (r->cfg.source) {
        if (a2_t > -INFINITY) /* the older first: the derivative takes the pair */
            updates += source_rig_update(r->cfg.source, FRAME_CH_housing_angle_rad, a2_t, a2_v);
        for (int c = 0; c < SOURCE_RIG_CHANNELS; c++)
            if (best_t[c] > -INFINITY)
                updates += source_rig_update(r->cfg.source, c, best_t[c], best_v[c]);
    }
    feed_monitor(r, b);
    note_unknown(r, rep);

    int rc = 0;
    rig_store_counts_t sc = {0};
    if (n_store > 0) {
        const ingest_sample_t *s = b->s;
        ingest_sample_t *copy = NULL;
        if (n_store < b->n) { /* leave out the engine's channel and the housing rate */
            if (!(copy = malloc(n_store * sizeof *copy))) {
                rc = TD_ENOMEM;
                td_why(why, why_len, "ingest: out of memory");
            } else {
                size_t k = 0;
                for (size_t i = 0; i < b->n; i++)
                    if (b->s[i].ch < FRAME_N_CHANNELS && b->s[i].ch != FRAME_CH_damping_cmd_Nspm)
                        copy[k++] = b->s[i];
                s = copy;
            }
        }
        if (!rc && !r->cfg.store) {
            rc = TD_ENOTSUP;
            td_why(why, why_len, "storage of rig samples is not in this build");
        } else if (!rc) {
            rc = r->cfg.store(r->cfg.store_ctx, s, n_store, wait, &sc, why, why_len);
        }
        free(copy);
    }
    if (rc) {
        count_refusal(r, rc, res->accepted, wait, true);
        pthread_mutex_lock(&r->smu);
        r->st.updates += updates;
        pthread_mutex_unlock(&r->smu);
        return rc;
    }
    res->stored = sc.stored;
    res->duplicates += sc.duplicates;
    res->out_of_order = sc.out_of_order;
    res->late = sc.late;
    pthread_mutex_lock(&r->smu);
    rig_stats_t *st = &r->st;
    st->batches++;
    st->samples += res->accepted;
    st->stored += res->stored;
    st->duplicates += res->duplicates;
    st->out_of_order += res->out_of_order;
    st->late += res->late;
    st->ignored += res->ignored;
    st->unknown += res->unknown;
    st->updates += updates;
    if (newest > -INFINITY && !(newest <= st->newest_t))
        st->newest_t = newest;
    pthread_mutex_unlock(&r->smu);
    return 0;
}

int rig_ingest(rig_t *r, ingest_format_t fmt, const char *text, size_t len,
               ingest_precision_t precision, double now, bool wait, ingest_batch_t *scratch,
               rig_result_t *res, char *why, size_t why_len)
{
    ingest_opts_t o;
    ingest_opts_default(&o, now);
    o.max_future_s = r->cfg.max_future_s;
    o.max_past_s = r->cfg.max_past_s;
    o.precision = precision;
    o.measurement = r->measurement[0] ? r->measurement : NULL;
    if (r->cfg.max_samples)
        o.max_samples = r->cfg.max_samples;
    ingest_batch_clear(scratch);
    ingest_report_t rep;
    int rc = ingest_parse(fmt, r->cfg.map, text, len, &o, scratch, &rep, why, why_len);
    if (rc) {
        count_refusal(r, rc, 0, wait, false);
        return rc;
    }
    return rig_accept(r, scratch, &rep, wait, res, why, why_len);
}

void rig_stats(rig_t *r, rig_stats_t *st)
{
    pthread_mutex_lock(&r->smu);
    *st = r->st;
    pthread_mutex_unlock(&r->smu);
}
