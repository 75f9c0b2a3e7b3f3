/* The storage writer thread: drains the engine's frame ring into the store,
 * writes the engine's events and the API's audit records, commits at least
 * every 250 ms, and runs retention in bounded batches once a minute. It is
 * the only thread that writes the database. */
#ifndef TORSION_WRITER_H
#define TORSION_WRITER_H

#include <stdbool.h>

#include "daemon/engine.h"
#include "storage/store.h"

typedef struct writer writer_t;

#define WRITER_COMMIT_S 0.2  /* a commit when this much wall time has passed since the last */
#define WRITER_POLL_S   0.02 /* the thread drains the ring this often */

typedef struct {
    unsigned long frames, commits, errors, audits, events; /* frames: written to the store */
    double last_commit_s;                                  /* duration of the last commit */
    unsigned long lag;                                     /* frames waiting in the ring */
    long long file_bytes;
    double last_ok_mono; /* monotonic time of the last successful commit */
} writer_stats_t;

/* Starts the thread on an open store (borrowed: closed by the caller after
 * writer_stop). NULL on failure. */
writer_t *writer_start(store_t *st, engine_t *e);

/* Queues an audit record / an event (copied; never blocks for long). */
void writer_audit(writer_t *w, double t, const char *client, const char *token, const char *field,
                  const char *old_value, const char *new_value);
void writer_event(writer_t *w, double t, const char *kind, const char *message);

/* Drains everything queued, commits, stops the thread. NULL accepted. */
void writer_stop(writer_t *w);

void writer_stats(writer_t *w, writer_stats_t *st);

#endif
