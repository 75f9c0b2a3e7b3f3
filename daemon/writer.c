/* Storage writer thread (daemon/writer.h). */
#include "daemon/writer.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/log.h"

#define AUDIT_MAX 256

typedef struct {
    double t;
    char client[64], token[48], field[48], old_v[128], new_v[128];
    bool is_event; /* event: field = kind, new_v = message */
} record_t;

struct writer {
    store_t *st;
    engine_t *e;
    pthread_t thread;
    _Atomic bool stop;
    pthread_mutex_t mu; /* records and stats */
    record_t recs[AUDIT_MAX];
    int n_recs;
    writer_stats_t stats;
};

static double mono(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static void write_records(writer_t *w)
{
    record_t recs[AUDIT_MAX];
    pthread_mutex_lock(&w->mu);
    int n = w->n_recs;
    memcpy(recs, w->recs, (size_t)n * sizeof recs[0]);
    w->n_recs = 0;
    pthread_mutex_unlock(&w->mu);
    for (int i = 0; i < n; i++) {
        int rc = recs[i].is_event ? store_event(w->st, recs[i].t, recs[i].field, recs[i].new_v)
                                  : store_audit(w->st, recs[i].t, recs[i].client, recs[i].token,
                                                recs[i].field, recs[i].old_v, recs[i].new_v);
        pthread_mutex_lock(&w->mu);
        if (rc)
            w->stats.errors++;
        else if (recs[i].is_event)
            w->stats.events++;
        else
            w->stats.audits++;
        pthread_mutex_unlock(&w->mu);
    }
}

/* One pass: frames, engine events, records, and a commit when due. */
static void drain(writer_t *w, bool force_commit, double *last_commit)
{
    frame_t f;
    unsigned long n = 0, errs = 0;
    while (ring_pop(engine_ring(w->e), &f)) {
        if (store_append(w->st, f.t, f.v))
            errs++;
        n++;
    }
    engine_event_t ev;
    while (engine_pop_event(w->e, &ev)) {
        writer_event(w, ev.t, ev.kind, ev.message);
        log_msg(LOG_NOTICE, "engine", "%s: %s", ev.kind, ev.message);
    }
    write_records(w);
    double now = mono();
    bool commit = force_commit || now - *last_commit >= WRITER_COMMIT_S;
    double dur = 0;
    int rc = 0;
    if (commit) {
        rc = store_commit(w->st);
        dur = mono() - now;
        *last_commit = now;
        if (rc)
            LOG_RATELIMITED(LOG_ERR, "storage", "commit failed (%d)", rc);
    }
    store_stats_t ss;
    store_stats(w->st, &ss);
    pthread_mutex_lock(&w->mu);
    w->stats.frames += n;
    w->stats.errors += errs + (rc != 0);
    if (commit && rc == 0) {
        w->stats.commits++;
        w->stats.last_commit_s = dur;
        w->stats.last_ok_mono = now;
    }
    w->stats.file_bytes = ss.file_bytes;
    pthread_mutex_unlock(&w->mu);
    if (dur > 0.1)
        LOG_RATELIMITED(LOG_WARNING, "storage", "commit took %.0f ms", 1e3 * dur);
}

static void *writer_main(void *arg)
{
    writer_t *w = arg;
    double last_commit = mono(), last_retention = mono();
    while (!atomic_load(&w->stop)) {
        struct timespec ts = {0, (long)(WRITER_POLL_S * 1e9)};
        nanosleep(&ts, NULL);
        drain(w, false, &last_commit);
        if (mono() - last_retention >= 60.0) {
            last_retention = mono();
            struct timespec rt;
            clock_gettime(CLOCK_REALTIME, &rt);
            int del = store_retention(w->st, rt.tv_sec + 1e-9 * rt.tv_nsec, 10000);
            if (del < 0)
                LOG_RATELIMITED(LOG_ERR, "storage", "retention failed (%d)", del);
        }
    }
    drain(w, true, &last_commit);
    return NULL;
}

writer_t *writer_start(store_t *st, engine_t *e)
{
    writer_t *w = calloc(1, sizeof *w);
    if (!w)
        return NULL;
    w->st = st;
    w->e = e;
    w->stats.last_ok_mono = mono();
    pthread_mutex_init(&w->mu, NULL);
    if (pthread_create(&w->thread, NULL, writer_main, w) != 0) {
        pthread_mutex_destroy(&w->mu);
        free(w);
        return NULL;
    }
    return w;
}

static void push(writer_t *w, const record_t *r)
{
    pthread_mutex_lock(&w->mu);
    if (w->n_recs < AUDIT_MAX)
        w->recs[w->n_recs++] = *r;
    else
        w->stats.errors++;
    pthread_mutex_unlock(&w->mu);
}

void writer_audit(writer_t *w, double t, const char *client, const char *token, const char *field,
                  const char *old_value, const char *new_value)
{
    record_t r = {.t = t};
    snprintf(r.client, sizeof r.client, "%s", client ? client : "");
    snprintf(r.token, sizeof r.token, "%s", token ? token : "");
    snprintf(r.field, sizeof r.field, "%s", field);
    snprintf(r.old_v, sizeof r.old_v, "%s", old_value);
    snprintf(r.new_v, sizeof r.new_v, "%s", new_value);
    push(w, &r);
}

void writer_event(writer_t *w, double t, const char *kind, const char *message)
{
    record_t r = {.t = t, .is_event = true};
    snprintf(r.field, sizeof r.field, "%s", kind);
    snprintf(r.new_v, sizeof r.new_v, "%s", message);
    push(w, &r);
}

void writer_stop(writer_t *w)
{
    if (!w)
        return;
    atomic_store(&w->stop, true);
    pthread_join(w->thread, NULL);
    pthread_mutex_destroy(&w->mu);
    free(w);
}

void writer_stats(writer_t *w, writer_stats_t *st)
{
    pthread_mutex_lock(&w->mu);
    *st = w->stats;
    pthread_mutex_unlock(&w->mu);
    st->lag = ring_used(engine_ring(w->e));
}
