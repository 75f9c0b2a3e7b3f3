/* The storage writer thread: drains the engine's frame ring into the store,
 * writes the engine's events and the API's records, commits every 200 ms,
 * and at once (durably) when a request waits for its records, runs retention
 * in bounded batches once a minute and keeps the WAL bounded. It is the only
 * thread that writes the database.
 *
 * In rig mode it also stores batches of ingested samples (store_insert):
 * writer_insert_sync waits until the transaction holding its batch is
 * committed (group commit: each pass takes every waiting batch, inserts
 * each, a refused one alone changing nothing, and commits once for all),
 * writer_insert_async queues without waiting; a queue over its limit refuses
 * (TD_EBUSY), never drops silently. From the engine's frames it then stores
 * only the command (damping_cmd_Nspm) at the engine's stamps: the rest of a
 * rig-mode frame is the newest measured values, stored from the batches at
 * the rig's stamps (docs/storage.md, "Inserting samples").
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
    (64LL << 20)                            /* past this, a TRUNCATE checkpoint (once a second) */
#define WRITER_WAL_MAX_BYTES  (256LL << 20) /* past this, writes stop until one succeeds */
#define WRITER_QUEUE_MAX      256           /* audit rows, events and values waiting for a commit */
#define WRITER_TEXT_MAX       256 /* bytes of an audit row's old or new value, an event's message */
#define WRITER_VALUE_MAX      1024         /* bytes of a value (writer_value_t) */
#define WRITER_INGEST_SAMPLES 1000000LL    /* samples of ingest batches waiting or being stored */
#define WRITER_INGEST_BYTES   (32LL << 20) /* and the bytes they hold (the samples, 24 each) */
#define WRITER_CM_MAX         4096 /* condition-monitoring rows waiting for a commit */

typedef struct {
    double commit_s;                /* 0: WRITER_COMMIT_S */
    double retry_s;                 /* 0: WRITER_RETRY_S */
    long long wal_checkpoint_bytes; /* 0: WRITER_WAL_CHECKPOINT_BYTES */
    long long wal_max_bytes;        /* 0: WRITER_WAL_MAX_BYTES */
    const char *db_path;            /* named in the log (copied; NULL: "the database") */
    bool rig;           /* rig mode: frames give only damping_cmd_Nspm, through store_insert (the
                         * store then takes no store_append) */
    bool ingest_nosync; /* a commit holding writer_insert_sync batches is not fsync'ed: the
                         * batches survive a kill -9 of the daemon, not a power loss (default:
                         * fsync'ed, as writer_commit_sync's records are; docs/storage.md,
                         * "Durability of acknowledged samples") */
    long long ingest_samples; /* queue limit (0: WRITER_INGEST_SAMPLES) */
    long long ingest_bytes;   /* queue limit (0: WRITER_INGEST_BYTES) */
} writer_config_t;

typedef enum { WRITER_OK = 0, WRITER_DISK_FULL = 1, WRITER_FAILING = 2 } writer_state_t;

/* "ok", "disk_full", "error" (the names of status.storage.state). */
const char *writer_state_name(writer_state_t s);

/* The ingest batches (writer_insert_sync and _async) since start. Samples
 * unless said; a batch is counted once, where it ended. */
typedef struct {
    unsigned long long accepted; /* in committed batches: stored + duplicates */
    unsigned long long stored, duplicates, out_of_order, late; /* as store_insert_result_t */
    unsigned long long refused; /* in batches the store refused (conflict, invalid) */
    unsigned long long busy;    /* in batches refused because the queue was full (the
                                 * caller told TD_EBUSY; async: dropped) or not taken in time */
    unsigned long long failed;  /* in batches storage could not record (disk full, I/O
                                 * error, the writer stopping) */
    unsigned long batches, batches_refused, batches_busy, batches_failed;
    unsigned long queued_batches; /* waiting or being stored now */
    unsigned long long queued_samples, queued_bytes;
    unsigned long commits; /* commits that held batches */
    double last_commit_s;  /* the last of them: its batches' inserts and the commit, s */
    double last_commit_t;  /* when it ended, Unix s (0: none yet) */
} writer_ingest_stats_t;

typedef struct {
    unsigned long frames;         /* committed to the file */
    unsigned frame_samples;       /* samples a frame stores: FRAME_N_CHANNELS, 1 in rig mode */
    unsigned long frames_lost;    /* taken from the ring and never stored: dropped while the
                                   * store failed, rolled back with a failed transaction, or
                                   * refused by the store (out of time order) */
    unsigned long frames_pending; /* appended, not yet committed */
    unsigned long commits, errors, audits, events;
    unsigned long events_dropped; /* asynchronous events refused by a full queue */
    unsigned long cm_rows;        /* condition-monitoring rows committed (writer_cm) */
    unsigned long cm_dropped;     /* refused by a full queue */
    unsigned long cm_queued;      /* waiting for a commit now */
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
    writer_ingest_stats_t ingest;
} writer_stats_t;

/* Starts the thread on an open store (borrowed: closed by the caller after
 * writer_stop). e may be NULL: no frames and no engine events (tests,
 * benchmarks). cfg may be NULL (defaults). NULL on failure. */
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

/* One row of a condition-monitoring series (store_cm_put's arguments). */
typedef struct {
    char series[STORE_CM_NAME_MAX];
    char unit[STORE_CM_UNIT_MAX];
    double t; /* Unix s */
    double v; /* NaN: stored as NULL */
} writer_cm_row_t;

/* Queues copies of rows[n] for store_cm_put: written into the open
 * transaction at the next pass and committed with it; while storage fails
 * they wait (kept, retried with the next transaction). 0; TD_EINVAL (a bad
 * name, unit or time: nothing queued); TD_EBUSY (the queue would hold more
 * than WRITER_CM_MAX rows: nothing queued, counted in cm_dropped). Never
 * blocks for long; any thread (not the engine's: it copies under a lock). */
int writer_cm(writer_t *w, const writer_cm_row_t *rows, int n);

/* Stores x[n] (samples of any channels in any order, store_insert's rules)
 * and waits until the transaction holding it is committed: fsync'ed unless
 * ingest_nosync (then it survives a kill -9 of the daemon, not a power
 * loss). x is not copied: the writer reads it while the call waits. Returns
 * 0 with *res (may be NULL), or, with nothing of the batch stored and why
 * (may be NULL) saying what:
 *   TD_EINVAL, TD_ECONFLICT, TD_ENOTSUP  store_insert's refusal and its why
 *                (a conflicting batch does not affect the others of its commit)
 *   TD_EBUSY     the queue holds more than its limit in samples or bytes with
 *                this batch, or the writer did not take it within timeout_s:
 *                retry later (HTTP 503 + Retry-After)
 *   TD_ETOOBIG   the batch alone is larger than the queue's limit
 *   TD_EFULL     the disk is full (now, or the commit failed on it)
 *   TD_ESTORAGE  any other storage failure (why: the writer's last_error)
 *   TD_EUNAVAIL  the writer is stopping
 * n == 0 returns 0 at once. Never waits past timeout_s for a batch the
 * writer has not started; one it has started is waited for until its commit
 * ends. Any thread, many at once. */
int writer_insert_sync(writer_t *w, const store_sample_t *x, size_t n, store_insert_result_t *res,
                       double timeout_s, char *why, size_t why_len);

/* Queues a copy of x[n] without waiting (UDP, MQTT): committed with the
 * next commit (within WRITER_COMMIT_S, or with the next synchronous one).
 * 0 (queued); TD_EBUSY (the queue is full), TD_EFULL or TD_ESTORAGE (storage
 * fails now), TD_ENOMEM (no memory for the copy), TD_EUNAVAIL (stopping):
 * dropped and counted; TD_EINVAL for NULL arguments. What the store does with
 * the batch later (refusal, a failed commit) is counted in writer_stats and
 * logged, rate-limited. Any thread; never blocks for long. */
int writer_insert_async(writer_t *w, const store_sample_t *x, size_t n);

/* Drains everything queued, commits, stops the thread, logs what was stored
 * and lost. NULL accepted. */
void writer_stop(writer_t *w);

void writer_stats(writer_t *w, writer_stats_t *st);

#endif
