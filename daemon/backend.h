/* The daemon's side of the HTTP API (api/api.h): status, setpoints with
 * ETag, scenarios, history, events, audit, eigen, metrics, readiness, built
 * from the engine's snapshots, the writer's queues and read-only store
 * connections. */
#ifndef TORSION_BACKEND_H
#define TORSION_BACKEND_H

#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>

#include "api/api.h"
#include "daemon/engine.h"
#include "daemon/persist.h"
#include "daemon/writer.h"

#define BACKEND_SYNC_TIMEOUT_S 5.0 /* a change waits this long for storage to take it */
#define BACKEND_SUBMIT_S       1.0 /* and this long for the engine to take it, once recorded */

typedef struct {
    engine_t *engine;
    writer_t *writer;
    api_t *api; /* set once listening (for its stats) */
    char db_path[256];
    bool crashed;          /* the previous run did not shut down cleanly */
    double Mn;             /* rated torque for the normalised figures, N m */
    pthread_mutex_t sp_mu; /* serialises setpoint changes (ETag check, record, submit) */
    setpoints_t sp;        /* the set in force: the last one recorded in the file */
    uint64_t sp_version;   /* its version in the file (the ETag's) */
    persist_t ps;          /* the file's id and time base (set by backend_init) */
    _Atomic unsigned long bad_chunks; /* damaged chunks and rollup rows skipped by history */
    char *eigen;           /* the running plant's modes as JSON, computed once */
    pthread_mutex_t status_mu;
    char *status_cache; /* the last status document and when it was built */
    double status_at;
    _Atomic bool listening;
} backend_t;

/* Fills *be with the callbacks over b (which must outlive the server). */
void backend_bind(backend_t *b, api_backend_t *be);

/* Initialises the fields that need work (eigen JSON, mutex); the setpoints
 * in force, their version and the file's id and time base come from ps
 * (persist_save has recorded them). 0 or negative. */
int backend_init(backend_t *b, const persist_t *ps);
void backend_free(backend_t *b);

/* Parses a setpoints JSON object over *sp (partial update); 0, or a negative
 * code with "setpoints.FIELD: reason" in why. Exposed for tests. */
int backend_parse_setpoints(const char *json, setpoints_t *sp, char *why, size_t why_len);

#endif
