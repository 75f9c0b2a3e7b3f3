/* The monitor thread (daemon/watch.h). */
#include "common/thread.h"
#include "daemon/watch.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <time.h>

#define BATCH 4096 /* frames handed to the monitor at once */

struct watch {
    watch_config_t c;
    pthread_t thread;
    _Atomic bool stop;
    frame_t batch[BATCH];
};

static void drain(watch_t *w)
{
    if (!w->c.ring)
        return;
    size_t n;
    do {
        n = 0;
        while (n < BATCH && ring_pop(w->c.ring, &w->batch[n]))
            n++;
        monitor_feed(w->c.monitor, w->batch, n);
        if (w->c.cm)
            cm_feed(w->c.cm, w->batch, n, w->c.monitor);
    } while (n == BATCH);
}

monitor_facts_t watch_facts_of(const engine_snapshot_t *s, const writer_stats_t *ws, double t)
{
    monitor_facts_t f = {.t = t};
    if (s) {
        f.fallback = s->ctl.fallback;
        f.stale = s->rig && s->meas_stale;
        f.overruns = (double)s->timing.window_overruns;
    }
    if (ws)
        f.storage_error = ws->state != WRITER_OK;
    return f;
}

static void tell_facts(watch_t *w)
{
    if (!w->c.engine && !w->c.writer)
        return;
    engine_snapshot_t s;
    writer_stats_t ws;
    if (w->c.engine)
        engine_snapshot(w->c.engine, &s);
    if (w->c.writer)
        writer_stats(w->c.writer, &ws);
    struct timespec now;
    clock_gettime(CLOCK_REALTIME, &now);
    monitor_facts_t f = watch_facts_of(w->c.engine ? &s : NULL, w->c.writer ? &ws : NULL,
                                       now.tv_sec + 1e-9 * now.tv_nsec);
    monitor_facts(w->c.monitor, &f);
}

static void *watch_main(void *arg)
{
    watch_t *w = arg;
    thread_name("td-watch");
    const int facts_every = (int)(WATCH_FACTS_S / WATCH_POLL_S + 0.5);
    for (int tick = 0; !atomic_load(&w->stop); tick++) {
        struct timespec ts = {0, (long)(WATCH_POLL_S * 1e9)};
        nanosleep(&ts, NULL);
        drain(w);
        if (tick % facts_every == 0) {
            tell_facts(w);
            if (w->c.cmstore)
                cmstore_poll(w->c.cmstore);
        }
    }
    drain(w);
    return NULL;
}

watch_t *watch_start(const watch_config_t *c)
{
    watch_t *w = calloc(1, sizeof *w);
    if (!w)
        return NULL;
    w->c = *c;
    atomic_init(&w->stop, false);
    if (pthread_create(&w->thread, NULL, watch_main, w) != 0) {
        free(w);
        return NULL;
    }
    return w;
}

void watch_stop(watch_t *w)
{
    if (!w)
        return;
    atomic_store(&w->stop, true);
    pthread_join(w->thread, NULL);
    free(w);
}
