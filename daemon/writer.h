/* The storage writer thread: drains the engine's frame ring into the store,
 * writes the engine's events and the API's records, commits every 200 ms,
 * and at once (durably) when a request waits for its records, runs retention
 * in bounded batches once a minute and keeps the WAL bounded. It is the only
 * thread that writes the database.
 *
 * When the store fails (disk full, I/O error, a lock held by another
 * connection, a WAL that cannot be checkpointed) the writer keeps draining
 * the ring, so the engine never waits, and drops and counts the frames; it
 * refuses synchronous requests at once, tries again every retry_s and
 * resumes by itself. Each failure is logged, shown in writer_stats (state,
 * since, last_error), and recorded as a "storage_failed" event and, once
 * over, a "storage_resumed" event with the gap: the first and the last
 * sample lost and how many (docs/storage.md, "When writes fail"). */
#ifndef TORSION_WRITER_H
#define TORSION_WRITER_H

#include <stdbool.h>

#include "daemon/engine.h"
#include "storage/store.h"

typedef struct writer writer_t;

#define WRITER_COMMIT_S 0.2  /* a commit when this much wall time has passed since the last */
#define WRITER_POLL_S   0.02 /* the thread drains the ring this often */
#define WRITER_RETRY_S  1.0  /* while the store fails, a write is tried this often */
#define WRITER_WAL_CHECKPOINT_BYTES                                                                \
    (64LL << 20)                           /* past this, a TRUNCATE checkpoint (once a second) */
#define WRITER_WAL_MAX_BYTES (256LL << 20) /* past this, writes stop until one succeeds */
#define WRITER_QUEUE_MAX     256           /* audit rows, events and values waiting for a commit */
#define WRITER_TEXT_MAX      256  /* bytes of an audit row's old or new value, an event's message */
#define WRITER_VALUE_MAX     1024 /* bytes of a value (writer_value_t) */

typedef struct {
    double commit_s;                /* 0: WRITER_COMMIT_S */
    double retry_s;                 /* 0: WRITER_RETRY_S */
    long long wal_checkpoint_bytes; /* 0: WRITER_WAL_CHECKPOINT_BYTES */
    long long wal_max_bytes;        /* 0: WRITER_WAL_MAX_BYTES */
    const char *db_path;            /* named in the log (copied; NULL: "the database") */
} writer_config_t;

typedef enum { WRITER_OK = 0, WRITER_DISK_FULL = 1, WRITER_FAILING = 2 } writer_state_t;

/* "ok", "disk_full", "error" (the names of status.storage.state). */
const char *writer_state_name(writer_state_t s);

typedef struct {
    unsigned long frames;         /* committed to the file */
    unsigned long frames_lost;    /* taken from the ring and never stored: dropped while the
                                   * store failed, rolled back with a failed transaction, or
                                   * refused by the store (out of time order) */
    unsigned long frames_pending; /* appended, not yet committed */
    unsigned long commits, errors, audits, events;
    unsigned long events_dropped; /* asynchronous events refused by a full queue */
    unsigned long failures;       /* failure episodes since start */
    double last_commit_s;         /* duration of the last commit */
    unsigned long lag;            /* frames waiting in the ring */
    long long file_bytes, wal_bytes;
    double last_ok_mono; /* monotonic time of the last successful commit */
    double alive_mono; /* monotonic time of the thread's last pass (it runs while storage fails) */
    writer_state_t state;
    double since;         /* Unix s when the current failure began; 0 while ok */
    char last_error[320]; /* what failed last ("disk full: ...: database or disk is full"), "" if
                           * nothing failed since start */
} writer_stats_t;

/* Starts the thread on an open store (borrowed: closed by the caller after
 * writer_stop). cfg may be NULL (defaults). NULL on failure. */
writer_t *writer_start(store_t *st, engine_t *e, const writer_config_t *cfg);

/* One audit row of a synchronous request (texts copied; client, token,
 * old_value, new_value may be NULL). */
typedef struct {
    const char *client, *token, *field, *old_value, *new_value;
} writer_audit_t;

/* One value the daemon keeps in the file (store_put_value). */
typedef struct {
    const char *key, *value;
} writer_value_t;

/* Queues audit rows (time t, Unix s) and values and waits until the writer
 * has committed, durably, the transaction that holds all of them (it commits
 * within milliseconds of the request, not at its 200 ms cadence). Returns 0
 * (they are on disk); TD_EINVAL (a NULL field, a bad key, n < 0) or TD_ETOOBIG
 * (a text longer than its WRITER_*_MAX) with nothing queued; TD_EBUSY when
 * the queue has no room or the writer did not take the request within
 * timeout_s (nothing written: retry later); TD_EFULL, TD_EIO or another
 * store code when storage fails or the commit failed (nothing written);
 * TD_EUNAVAIL when the writer is stopping. Never waits past timeout_s for a
 * request the writer has not started; one it has started is waited for
 * until its commit ends. Any thread. */
int writer_commit_sync(writer_t *w, double t, const writer_audit_t *rows, int n_rows,
                       const writer_value_t *values, int n_values, double timeout_s);

/* Queues an event (copied; the message is cut at WRITER_TEXT_MAX - 1 bytes):
 * committed with the next commit, kept and retried while storage fails. A
 * full queue drops it and counts it (events_dropped). Never blocks for long;
 * any thread. */
void writer_event(writer_t *w, double t, const char *kind, const char *message);

/* Drains everything queued, commits, stops the thread, logs what was stored
 * and lost. NULL accepted. */
void writer_stop(writer_t *w);

void writer_stats(writer_t *w, writer_stats_t *st);

#endif
