/* The monitor thread: drains the engine's monitor ring into monitor/ every
 * WATCH_POLL_S, in batches, so that windows, alarms and whatever else is
 * derived from the frames never run on the engine thread. */
#ifndef TORSION_WATCH_H
#define TORSION_WATCH_H

#include "daemon/ring.h"
#include "monitor/monitor.h"

#define WATCH_POLL_S 0.01 /* the thread drains the ring this often */

typedef struct watch watch_t;

/* Starts the thread on ring r (its consumer side) feeding m; both borrowed,
 * they must outlive watch_stop. NULL when the thread cannot start. */
watch_t *watch_start(monitor_t *m, ring_t *r);

/* Drains what is left, stops the thread, frees. NULL accepted. */
void watch_stop(watch_t *w);

#endif
