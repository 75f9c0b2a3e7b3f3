/* The monitor thread: drains the engine's monitor ring into monitor/ every
 * WATCH_POLL_S, in batches, so that windows, alarms and whatever else is
 * derived from the frames never run on the engine thread; and every
 * WATCH_FACTS_S tells the monitor the facts its alarms need that are not in
 * the frames (controller fallback, stale measurements, storage failing,
 * engine overruns), read from the engine's and the writer's snapshots, and
 * hands condition monitoring's figures to the database (cmstore_poll). In
 * rig mode there is no ring (the hub feeds the monitor) and the thread only
 * tells the facts. */
#ifndef TORSION_WATCH_H
#define TORSION_WATCH_H

#include "daemon/cmstore.h"
#include "daemon/engine.h"
#include "daemon/ring.h"
#include "daemon/writer.h"
#include "monitor/cm.h"
#include "monitor/monitor.h"

#define WATCH_POLL_S  0.01 /* the thread drains the ring this often */
#define WATCH_FACTS_S 0.1  /* and tells the facts this often */

typedef struct {
    monitor_t *monitor; /* fed */
    cm_t *cm;           /* condition monitoring, fed the same frames after it (NULL: none) */
    cmstore_t *cmstore; /* its figures to the database, polled with the facts (NULL: none) */
    ring_t *ring;       /* its consumer side; NULL: none (rig mode) */
    engine_t *engine;   /* fallback, staleness, overruns (NULL: not told) */
    writer_t *writer;   /* storage state (NULL: not told) */
} watch_config_t;

typedef struct watch watch_t;

/* Starts the thread; everything in c is borrowed and must outlive
 * watch_stop. NULL when the thread cannot start. */
watch_t *watch_start(const watch_config_t *c);

/* Drains what is left, stops the thread, frees. NULL accepted. */
void watch_stop(watch_t *w);

/* The facts of the engine's and the writer's snapshots at time t (Unix s):
 * fallback and overruns (timing.window_overruns) from s, stale from s in
 * rig mode, storage_error when ws's state is not ok. Pure. */
monitor_facts_t watch_facts_of(const engine_snapshot_t *s, const writer_stats_t *ws, double t);

#endif
