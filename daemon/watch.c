/* The monitor thread (daemon/watch.h). */
#include "daemon/watch.h"

#include <pthread.h>
#include <stdatomic.h>
#include <stdlib.h>
#include <time.h>

#define BATCH 4096 /* frames handed to the monitor at once */

struct watch {
    monitor_t *m;
    ring_t *r;
    pthread_t thread;
    _Atomic bool stop;
    frame_t batch[BATCH];
};

static void drain(watch_t *w)
{
    size_t n;
    do {
        n = 0;
        while (n < BATCH && ring_pop(w->r, &w->batch[n]))
            n++;
        monitor_feed(w->m, w->batch, n);
    } while (n == BATCH);
}

static void *watch_main(void *arg)
{
    watch_t *w = arg;
    while (!atomic_load(&w->stop)) {
        struct timespec ts = {0, (long)(WATCH_POLL_S * 1e9)};
        nanosleep(&ts, NULL);
        drain(w);
    }
    drain(w);
    return NULL;
}

watch_t *watch_start(monitor_t *m, ring_t *r)
{
    watch_t *w = calloc(1, sizeof *w);
    if (!w)
        return NULL;
    w->m = m;
    w->r = r;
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
