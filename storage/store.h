/* Time-series store of torsiond on SQLite (WAL): raw samples packed in
 * one-second chunks per channel, rollup tiers (1 s, 1 min) with count, min,
 * max, sum and sum of squares (so RMS and peak-to-peak are exact), retention
 * per tier in bounded batches with incremental vacuum, an audit table of
 * setpoint changes, an events table, and a clean-shutdown marker.
 * Schema and guarantees: docs/storage.md.
 *
 * Threads: a store_t opened with store_open() is used by ONE writer thread
 * (store_append, store_commit, store_retention, store_audit, store_event,
 * store_close). Queries go through store_reader_t handles (read-only
 * connections), one per thread; any number may run beside the writer. */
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
} store_config_t;

typedef struct store store_t;
typedef struct store_reader store_reader_t;

/* Opens (creating the schema when new) and reports whether the previous run
 * ended without the clean-shutdown marker (*crashed; a new file: false).
 * Marks the run as open (not clean) until store_close(..., true). The
 * channel list of an existing file must match (same names in order), else
 * NULL with why. Returns NULL with why on any error. */
store_t *store_open(const store_config_t *cfg, bool *crashed, char *why, size_t why_len);

/* Appends one sample (t: Unix seconds; values[n_channels]). Samples must
 * come in time order at about rate_hz; a second's chunk is written when the
 * next second begins. Rollups are updated as chunks complete. Does not
 * commit. Returns 0 or a negative td_err code. */
int store_append(store_t *s, double t, const double *values);

/* Commits everything appended so far (the writer calls it at least every
 * 250 ms). Returns 0 or a negative code. */
int store_commit(store_t *s);

/* Deletes at most max_rows rows older than each tier's retention (relative
 * to now_unix) and runs an incremental vacuum step. Returns the number of
 * rows deleted (>= 0) or a negative code. */
int store_retention(store_t *s, double now_unix, int max_rows);

/* Audit and events (committed with the next store_commit). */
int store_audit(store_t *s, double t, const char *client, const char *token_id, const char *field,
                const char *old_value, const char *new_value);
int store_event(store_t *s, double t, const char *kind, const char *message);

/* Time of the newest sample, appended or already in the file at open
 * (0 for an empty store): the next append must be later. */
double store_last_t(const store_t *s);

/* Writes the pending chunk and, if clean, the clean-shutdown marker; closes.
 * NULL is accepted. */
void store_close(store_t *s, bool clean);

typedef struct {
    long samples; /* raw samples appended since open */
    long chunks;  /* raw chunk rows written since open */
    long commits;
    double last_commit_s; /* duration of the last commit, s */
    long long file_bytes; /* database file size */
} store_stats_t;
void store_stats(const store_t *s, store_stats_t *st);

/* ---- queries ---- */

store_reader_t *store_reader_open(const char *path, char *why, size_t why_len);
void store_reader_close(store_reader_t *r);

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
 * out[points]; *tier says which tier answered. Returns 0, TD_EINVAL (unknown
 * channel, bad range) with why, or another negative code. */
int store_history(store_reader_t *r, const char *channel, double from, double to, int points,
                  store_bucket_t *out, store_tier_t *tier, char *why, size_t why_len);

/* Raw samples of a channel in [from, to), at most max; returns how many were
 * written to t[] and v[], or a negative code. */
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

#endif
