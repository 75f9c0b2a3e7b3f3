/* Time-series store of torsiond on SQLite (WAL): raw samples packed in
 * one-second chunks per channel, rollup tiers (1 s, 1 min) with count, min,
 * max, sum and sum of squares (so RMS and peak-to-peak are exact), retention
 * per tier in bounded batches with incremental vacuum, slow named series of
 * condition monitoring (a value every few seconds), an audit table of
 * setpoint changes, an events table, values the daemon keeps across
 * restarts, and a clean-shutdown marker. Schema and guarantees:
 * docs/storage.md.
 *
 * One writer per file: store_open() takes an exclusive lock (flock on
 * PATH.lock, holding the writer's PID) before it reads or writes the
 * database, and checks the file (quick_check) before it writes to it.
 *
 * Threads: a store_t opened with store_open() is used by ONE thread at a
 * time, the writer (store_append or store_insert, store_commit, store_retention, store_audit,
 * store_event, store_put_value, store_close, ...); store_stats may be called
 * from any thread. Queries go through store_reader_t handles (read-only
 * connections), one per thread; any number may run beside the writer, also
 * in other processes (the sqlite3 shell). */
#ifndef TORSION_STORE_H
#define TORSION_STORE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define STORE_MAX_CHANNELS 32
#define STORE_NAME_MAX     48

typedef struct {
    const char *path; /* database file (created if missing) */
    int n_channels;
    const char *const *channels; /* names, e.g. "motor_speed_rpm" (copied) */
    const char *const *units;    /* units, e.g. "rpm" (copied) */
    double rate_hz;              /* raw sample rate (1000) */
    double retention_raw_s;      /* 86400 */
    double retention_1s_s;       /* 30 days */
    double retention_1m_s;       /* 2 years */
    double retention_cm_s;       /* the condition-monitoring series (<= 0: kept forever) */
    double check_budget_s;       /* time allowed to the quick_check at open, s (0: 10 s;
                                  * < 0: no check) */
} store_config_t;

typedef struct store store_t;
typedef struct store_reader store_reader_t;

/* Opens (creating the schema when new) and reports whether the previous run
 * ended without the clean-shutdown marker (*crashed; a new file: false).
 * First takes the lock PATH.lock: when another process (or another store_t)
 * holds it, returns NULL with why naming the holder's PID ("database X is
 * in use by another process (pid N holds X.lock)"), having touched nothing.
 * Then an existing file must pass PRAGMA quick_check within
 * cfg->check_budget_s (a check that runs out of time lets the file open,
 * see store_stats.check_done); a damaged file gives NULL with why naming the
 * file, the first problem found and how to recover it. Marks the run as open
 * (not clean) until store_close(..., true). The channel list of an existing
 * file must match (same names in order), else NULL with why. Returns NULL
 * with why on any error. */
store_t *store_open(const store_config_t *cfg, bool *crashed, char *why, size_t why_len);

/* What store_probe found in an existing file. */
typedef struct {
    bool exists;        /* the file holds the store's tables (false: missing, empty, or a
                         * database without them: store_open writes the schema) */
    int schema_version; /* 1 or 2 (store_open upgrades them) or 3 */
    bool crashed;       /* no clean-shutdown marker: store_open would set *crashed */
    double newest;      /* the newest sample, Unix s (-INFINITY: none), what store_last_t
                         * gives after store_open */
    int value_rc;       /* the value of key as store_get_value would give it: 0 (in value),
                         * TD_ENOTFOUND, TD_ETOOBIG */
    char value[64];
    double check_s;     /* duration of the quick_check, s */
    bool check_done;    /* it read the whole file (as store_stats.check_done) */
} store_probe_t;

/* Takes store_open's decisions on cfg->path without writing anything, and
 * reads what a caller decides on before it uses the file: the newest sample
 * and the value of key (store_put_value's keys; NULL: none). The same code
 * as store_open, in its order: the configuration; the lock, where PATH.lock
 * exists (locked shared without waiting and released at once; a missing one
 * is not created); the quick_check within cfg->check_budget_s; the tables,
 * the schema version, the rate and the channel list. The database is read
 * through a read-only connection that never checkpoints: an immutable one
 * when no -wal file with frames exists (so no -wal or -shm is created), else
 * one that reads the WAL (and, like every reader, uses the -shm index,
 * creating it only when the WAL has frames but no -shm is left). Returns 0
 * when store_open would accept the file (also a missing or empty file:
 * out->exists false), else store_open's refusal with its message in why:
 * TD_EBUSY (another process holds the lock, its PID named), TD_ECORRUPT
 * (damaged, or not a database), TD_ENOTSUP (a schema version this build does
 * not read), TD_EINVAL (another rate or channel list, a bad cfg), TD_EPARSE
 * (channel ids out of order), TD_EIO (tables that are not the store's, a
 * file that cannot be read), TD_ENOMEM. A store_t open on the file in this process counts as another
 * process. Any thread; nothing shared. */
int store_probe(const store_config_t *cfg, const char *key, store_probe_t *out, char *why,
                size_t why_len);

/* Appends one sample (t: Unix seconds; values[n_channels]). Samples must
 * come in time order at about rate_hz; a second's chunk is written when the
 * next second begins. Rollups are updated as chunks complete. Does not
 * commit. Returns 0 or a negative td_err code (TD_ENOTSUP once this store_t
 * took store_insert's samples). */
int store_append(store_t *s, double t, const double *values);

/* One sample of one channel, for store_insert. */
typedef struct {
    double t; /* Unix s; stored in the raw slot round(t * rate_hz) */
    int ch;   /* channel: index into store_config_t.channels */
    double v; /* value (stored as float32) */
} store_sample_t;

/* What store_insert did with a batch it accepted. */
typedef struct {
    size_t stored;       /* samples written into an empty slot */
    size_t duplicates;   /* samples whose slot already held the same float32 value (in the
                          * file, in memory, or earlier in the batch): accepted, stored once */
    size_t out_of_order; /* of stored: earlier than the newest sample of their channel before
                          * them (in batch order), into a second still in memory */
    size_t late;         /* of stored: into a second older than the channel's open seconds
                          * (its row read, merged and rewritten with its 1 s row and its
                          * minute's 1 min row) */
} store_insert_result_t;

#define STORE_INSERT_OPEN_S 4 /* seconds of each channel kept in memory (the open seconds) */

/* Inserts x[n]: samples of any channels in any order, each into the raw
 * slot round(x[i].t * rate_hz) of its channel (a whole multiple of 1/rate_hz:
 * chunks of inserted samples have off = 0, slot i of second t0 is at
 * t0 + i / rate_hz). All or nothing: the whole batch is checked first, and
 * a refused batch changes nothing, in memory or in the file:
 *   TD_EINVAL    a channel out of range, t not finite, negative, beyond 9e15
 *                slots, or in a second older than the raw tier's retention
 *                (the wall clock minus retention_raw_s: a row retention would
 *                delete now), v not finite as float32; why names the sample
 *                ("samples[12].t: ...")
 *   TD_ECONFLICT a slot that already holds a different float32 value (in the
 *                file, in memory, or from an earlier sample of the batch), or
 *                a second that store_append wrote on its own time grid (a file
 *                of an earlier run); why names the sample index, its time and
 *                channel and both values
 *   TD_ETOOBIG   more than UINT32_MAX samples
 *   TD_ENOTSUP   this store_t took store_append's frames since it was opened
 *                (a store_t takes either; docs/storage.md), or rate_hz is not
 *                a whole number of Hz
 * (These four are refusals: the open transaction goes on. Any other code is
 * a storage failure, after which the transaction was rolled back as below.)
 * A slot holding the same value is a duplicate: accepted and counted, not
 * stored twice. The newest STORE_INSERT_OPEN_S seconds of each channel stay
 * in memory, as store_append's current second does, and are written at each
 * commit; a sample for an older second (late) reads, merges and rewrites
 * that chunk row and recomputes its 1 s row and its minute's 1 min row.
 * After each commit every tier holds every inserted sample. Does not commit.
 * A failed write, a read that fails, or no memory for the batch's scratch
 * rolls the transaction back as store_commit says (the batch and everything
 * since the last commit are lost and counted, the in-memory seconds are
 * dropped and read again from the file when needed) and returns its code
 * (TD_EFULL, TD_EBUSY, TD_EIO, TD_ENOMEM, TD_ECORRUPT) with the message in
 * why and store_errmsg.
 * On 0, *res (may be NULL) says what happened to the batch; on refusal it is
 * zeroed. x is only read. */
int store_insert(store_t *s, const store_sample_t *x, size_t n, store_insert_result_t *res,
                 char *why, size_t why_len);

/* Commits everything appended, inserted and written so far (the writer
 * calls it at least every 250 ms; inserted samples: their open seconds'
 * rows and 1 s rows, and the 1 min rows of their minutes, are written
 * first). Returns 0 or a negative code: TD_EFULL when the disk
 * (or the file's page limit) is full, TD_EBUSY when another connection holds
 * the write lock past the 2 s busy timeout, TD_EIO for other I/O errors.
 *
 * Any failed write (here, or in store_append, store_insert, store_retention,
 * store_audit, store_event, store_put_value) rolls the transaction back:
 * every sample appended or inserted since the last successful commit is
 * lost and counted (store_stats.lost, .insert.lost), audit and event rows
 * and values written since then
 * are gone too, and the store is back at that commit; later calls may try
 * again. store_errmsg() says what failed. */
int store_commit(store_t *s);

/* As store_commit, and the commit is on disk when it returns 0 (the WAL is
 * fsync'ed; store_commit leaves that to the next checkpoint, so a power loss
 * can take the last commits). TD_EIO when the sync fails: the transaction is
 * then committed (readers see it) but may not survive a power loss. */
int store_commit_durable(store_t *s);

/* SQLite's message for the last failed write ("database or disk is full"),
 * "" if none failed. Valid until the next call on s. */
const char *store_errmsg(const store_t *s);

/* Deletes at most max_rows rows older than each tier's retention (relative
 * to now_unix) and runs an incremental vacuum step. Returns the number of
 * rows deleted (>= 0) or a negative code. */
int store_retention(store_t *s, double now_unix, int max_rows);

/* Audit and events (committed with the next store_commit). */
int store_audit(store_t *s, double t, const char *client, const char *token_id, const char *field,
                const char *old_value, const char *new_value);
int store_event(store_t *s, double t, const char *kind, const char *message);

/* Values the daemon keeps in the file across restarts (the meta table):
 * store_put_value joins the open transaction (committed with the next
 * store_commit); TD_EINVAL when !store_value_key_ok(key) or value is NULL.
 * store_get_value copies a committed or pending value into out[len]:
 * 0, TD_ENOTFOUND (no such key), TD_ETOOBIG (len too small). Keys are 1 to
 * 47 characters of [A-Za-z0-9_.-] and not one of the store's own (
 * schema_version, channels, rate_hz, clean_shutdown, opened_at, closed_at,
 * db_id); those may be read, never written. */
bool store_value_key_ok(const char *key);
int store_put_value(store_t *s, const char *key, const char *value);
int store_get_value(store_t *s, const char *key, char *out, size_t len);

/* The file's identity: 16 hex digits drawn at random when it was created
 * (or when a file from an older build was first opened). */
const char *store_id(const store_t *s);

/* Checkpoints the WAL into the database file: PASSIVE (truncate false: copies
 * what no reader needs, never waits) or TRUNCATE (waits up to 100 ms for
 * readers, then copies everything and empties the WAL file). Outside a
 * transaction only (after store_commit). 0 when every frame was copied;
 * TD_EBUSY when a reader or writer kept some (or a transaction is open);
 * another negative code on failure (TD_EFULL: the database file could not
 * grow). */
int store_checkpoint(store_t *s, bool truncate);

/* Size of the WAL file, bytes (0 when there is none). */
long long store_wal_bytes(const store_t *s);

/* Tests only: limits the file to max_pages pages (PRAGMA max_page_count),
 * so that writes beyond fail as on a full disk (TD_EFULL); a larger value
 * lets them succeed again. 0 or a negative code. */
int store_set_max_pages(store_t *s, long long max_pages);

/* Time of the newest sample, appended or already in the file at open
 * (-INFINITY for an empty store): the next append must be later. The
 * newest sample of the file at open is store_last_t before the first
 * append. */
double store_last_t(const store_t *s);

/* Writes the pending chunk and, if clean, the clean-shutdown marker; closes
 * and releases the lock. NULL is accepted. */
void store_close(store_t *s, bool clean);

/* store_insert's counts since open (samples unless said). */
typedef struct {
    /* as store_insert_result_t */
    long long stored, duplicates, out_of_order, late;
    long long committed; /* of stored, committed (in the file) */
    long long lost;      /* of stored, rolled back by a failed write (never stored) */
    long long rewrites;  /* chunk rows of older seconds read, merged and rewritten */
    long batches;        /* batches accepted */
    long refused;        /* batches refused: TD_EINVAL, TD_ECONFLICT, a failed write, ... */
} store_insert_stats_t;

typedef struct {
    long samples;        /* raw samples (channel values) appended since open */
    long long committed; /* of them, committed (in the file) */
    long long lost;      /* of them, rolled back by a failed write (never stored) */
    long chunks;         /* raw chunk rows written since open */
    long commits;
    double last_commit_s; /* duration of the last commit, s */
    long long file_bytes; /* database file size */
    double check_s;       /* duration of the quick_check at open, s */
    bool check_done;      /* it ran to the end (false: out of time, skipped, or a new file) */
    store_insert_stats_t insert; /* store_insert's samples (not in samples, committed, lost) */
} store_stats_t;
void store_stats(const store_t *s, store_stats_t *st);

/* ---- condition-monitoring series ----
 * Slow named series (fatigue damage, tracked mode frequencies: a value every
 * few seconds), kept beside the sample tiers: rows (series, t in ms, value),
 * value NULL where the figure was not known at t (docs/storage.md). */

#define STORE_CM_NAME_MAX 96 /* bytes of a series' name with its NUL */
#define STORE_CM_UNIT_MAX 16 /* bytes of its unit with its NUL */

/* A series name: 1..STORE_CM_NAME_MAX-1 of [A-Za-z0-9_.-]. */
bool store_cm_name_ok(const char *name);

/* Writes value v of series `series` (unit: its unit, recorded when the series
 * is new; NULL: "") at time t (Unix s, stored to the millisecond; a row at
 * the same millisecond is replaced). A NaN v is stored as NULL (the figure
 * was not known); infinite v or t, t < 0, a bad name or a unit of
 * STORE_CM_UNIT_MAX bytes or more: TD_EINVAL, nothing written. Joins the
 * open transaction (committed with the next store_commit); a failed write
 * rolls it back as store_commit says and returns its code. Writer only. */
int store_cm_put(store_t *s, const char *series, const char *unit, double t, double v);

typedef struct {
    char name[STORE_CM_NAME_MAX];
    char unit[STORE_CM_UNIT_MAX];
} store_cm_info_t;

/* The series in the file, by name, into out[max]; returns how many there
 * are (may exceed max; 0 for a file before schema 3), or a negative code
 * with why. */
int store_cm_list(store_reader_t *r, store_cm_info_t *out, int max, char *why, size_t why_len);

/* Series `series` over [from, to) (Unix s), oldest first, into t[points] and
 * v[points] (v NaN: a NULL row). When the range holds at most points rows,
 * every row; else [from, to) is cut into points equal buckets and each
 * bucket that holds rows gives its last row (decimation: a cumulative
 * series keeps its exact values, and t says when). Returns the number of
 * rows written (0..points), TD_ENOTFOUND (no such series, with why),
 * TD_EINVAL (from >= to, not finite, points not in [1, 10000]) or another
 * negative code. */
long store_cm_read(store_reader_t *r, const char *series, double from, double to, int points,
                   double *t, double *v, char *why, size_t why_len);

/* The newest row of series at or before t (INFINITY: the newest of all) into
 * *t_out and *v (NaN: NULL): 0, or TD_ENOTFOUND (no such series or no such
 * row), another negative code. */
int store_cm_latest(store_reader_t *r, const char *series, double t, double *t_out, double *v);

/* The oldest row of series, as store_cm_latest. */
int store_cm_first(store_reader_t *r, const char *series, double *t_out, double *v);

/* ---- queries ---- */

store_reader_t *store_reader_open(const char *path, char *why, size_t why_len);
void store_reader_close(store_reader_t *r);

/* What the reader met since it was opened: raw chunks it could not decode
 * (skipped, see store_history) and rollup rows with impossible values
 * (skipped too), and the last one of them ("chunk torque_Nm/1700000045:
 * malformed"). */
typedef struct {
    long bad_chunks, bad_rows;
    char last_bad[96];
} store_reader_stats_t;
void store_reader_stats(const store_reader_t *r, store_reader_stats_t *st);

/* One bucket of a history query. */
typedef struct {
    double t;   /* bucket start, Unix s */
    long count; /* samples in the bucket (0: no data) */
    double min, max, mean, rms;
} store_bucket_t;

typedef enum { STORE_TIER_RAW = 0, STORE_TIER_1S = 1, STORE_TIER_1M = 2 } store_tier_t;

/* History of channel `channel` over [from, to) in `points` equal buckets
 * (points in [1, 10000], else TD_EINVAL), from raw when the bucket width is
 * under 1 s, the 1 s tier under 60 s, else the 1 min tier (a coarser tier
 * answers where retention has cut a finer one). Fills
 * out[points]; *tier says which tier answered. A raw chunk that cannot be
 * decoded, or a rollup row with impossible values, is skipped and counted
 * (store_reader_stats): the buckets hold the rest. Returns 0, TD_EINVAL
 * (unknown channel, bad range) with why, or another negative code
 * (TD_ECORRUPT: SQLite found the file itself damaged). */
int store_history(store_reader_t *r, const char *channel, double from, double to, int points,
                  store_bucket_t *out, store_tier_t *tier, char *why, size_t why_len);

/* Raw samples of a channel in [from, to), at most max; returns how many were
 * written to t[] and v[], or a negative code. Chunks that cannot be decoded
 * are skipped and counted, as in store_history. */
long store_raw(store_reader_t *r, const char *channel, double from, double to, long max, double *t,
               double *v, char *why, size_t why_len);

/* A row of the events or the audit table, valid during the callback only;
 * text fields may be NULL. */
typedef struct {
    long id;
    double t; /* Unix s */
    const char *kind, *message;
} store_event_t;

typedef struct {
    long id;
    double t; /* Unix s */
    const char *client, *token, *field, *old_value, *new_value;
} store_audit_t;

/* Called for each row; a nonzero return stops the scan. */
typedef int (*store_event_fn)(void *ctx, const store_event_t *row);
typedef int (*store_audit_fn)(void *ctx, const store_audit_t *row);

/* Events or audit rows with id > after_id, oldest first, at most max, each
 * handed to fn. Returns the number of rows handed over, or a negative code
 * with why (TD_EINVAL: NULL reader or max < 0). How rows are presented is
 * the caller's business: storage knows no JSON. */
int store_events(store_reader_t *r, long after_id, int max, store_event_fn fn, void *ctx, char *why,
                 size_t why_len);
int store_audits(store_reader_t *r, long after_id, int max, store_audit_fn fn, void *ctx, char *why,
                 size_t why_len);

#define STORE_EVENT_KINDS 8

/* Which events store_events_find hands over: ids in (after_id, before_id)
 * (before_id 0: no upper bound), times in [from, to) (non-finite: open),
 * kind one of kinds[0..n_kinds) (n_kinds 0: any kind; the strings are the
 * caller's, used during the call only), at most max rows, by id descending
 * (newest_first) or ascending. */
typedef struct {
    long after_id, before_id;
    double from, to; /* Unix s */
    const char *const *kinds;
    int n_kinds; /* 0..STORE_EVENT_KINDS */
    int max;
    bool newest_first;
} store_events_query_t;

/* Events matching *q handed to fn in q's order. Returns the number of rows
 * handed over, or a negative code with why (TD_EINVAL: NULL reader or
 * query, max < 0, more than STORE_EVENT_KINDS kinds). */
int store_events_find(store_reader_t *r, const store_events_query_t *q, store_event_fn fn,
                      void *ctx, char *why, size_t why_len);

#endif
