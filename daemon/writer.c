/* Storage writer thread (daemon/writer.h): frames, events, audit rows,
 * values and ingest batches into the store, commits by cadence or on
 * request (group commit), retention, WAL size, and what happens while the
 * store fails. */
#include "daemon/writer.h"

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/err.h"
#include "common/log.h"
#include "common/thread.h"

#define DRAIN_CHECK  1024 /* frames appended between looks at the clock */
#define DRAIN_MAX_S  0.05 /* a pass appends frames for at most this long, then commits if due */
#define RETENTION_S  60.0
#define CHECKPOINT_S 1.0 /* TRUNCATE checkpoints of a large WAL at most this often */

typedef enum { REC_AUDIT, REC_EVENT, REC_VALUE } rec_kind_t;

/* A synchronous request, on its caller's stack while it waits. */
typedef struct {
    int rc;
    bool done;
} sync_req_t;

/* An ingest batch: on its caller's stack while it waits (sync), else on the
 * heap with its copy of the samples after it (async). */
typedef enum { ING_QUEUED, ING_CLAIMED, ING_IN_TXN, ING_DONE } ing_state_t;

typedef struct ingest_req {
    struct ingest_req *next;
    const store_sample_t *x;
    size_t n, bytes;
    bool sync;
    ing_state_t state;         /* under mu */
    int rc;                    /* when done */
    store_insert_result_t res; /* written by the writer thread, read by the caller when done */
    char why[256];
} ingest_req_t;

typedef struct {
    rec_kind_t kind;
    double t;
    /* audit: all; event: field = kind, new_v = message; value: field = key, new_v = value */
    char client[64], token[48], field[48], old_v[WRITER_TEXT_MAX], new_v[WRITER_VALUE_MAX];
    bool has_client, has_token, has_old, has_new;
    sync_req_t *req; /* NULL: asynchronous */
    bool in_txn;     /* claimed by the writer: written into the open transaction */
    bool dead;       /* given up by its requester before it was claimed */
} record_t;

struct writer {
    store_t *st;
    engine_t *e;
    writer_config_t cfg;
    char path[256];
    pthread_t thread;
    pthread_mutex_t mu;  /* everything below the line, and the stats */
    pthread_cond_t wake; /* the thread waits on it between passes */
    pthread_cond_t done; /* synchronous requesters wait on it */
    /* ---- */
    bool stop;
    int n_sync;              /* synchronous requests queued, not yet done */
    unsigned long n_dropped; /* frames never appended: taken while the store failed */
    unsigned long n_refused; /* frames store_append refused (out of time order, too dense) */
    record_t recs[WRITER_QUEUE_MAX];
    int n_recs;
    writer_stats_t stats;
    ingest_req_t *iq_head, *iq_tail; /* ingest batches, oldest first, until done */
    writer_cm_row_t *cmq;            /* WRITER_CM_MAX: cm rows, oldest first, until committed */
    int n_cm;
    unsigned long iq_unclaimed;      /* of them, not yet taken by the writer */
    unsigned long rig_pending, rig_committed, rig_lost; /* rig mode: frames (command samples) */
    /* ---- the thread's own */
    record_t claimed[WRITER_QUEUE_MAX]; /* copies of the records written this pass */
    int claimed_at[WRITER_QUEUE_MAX];   /* their places in recs */
    int cm_claimed;                     /* cmq[0, cm_claimed) are in the open transaction */
    bool sync_in_txn;                   /* the open transaction holds a synchronous request */
    bool ingest_sync_in_txn;            /* ... a writer_insert_sync batch */
    bool ingest_in_txn;                 /* ... any ingest batch */
    double ingest_t0;                   /* when the pass began inserting the open transaction's
                                         * batches (monotonic) */
    ingest_req_t **work;                /* the batches claimed by this pass */
    size_t work_cap;
    double last_commit, last_retention, last_retry, last_ckpt;
    double first_pending_t, last_t; /* stamps: first frame since the last commit, last frame */
    long long store_lost_ok;        /* the store's lost samples at the last good commit */
    /* the current failure */
    double gap_t0, gap_t1;    /* stamps of the first and last frame lost */
    unsigned long gap_frames; /* lost in it so far */
    double fail_mono;         /* when it began */
    bool wal_failure;         /* this failure is the WAL's size */
    bool probation;           /* a probe write succeeded: frames are stored again, and the
                               * failure is over when they commit */
    unsigned long n_popped;   /* frames taken from the ring */
};

static double mono(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static double wall(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* An absolute CLOCK_MONOTONIC time s seconds from now. */
static struct timespec deadline_in(double s)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    double ns = ts.tv_nsec + s * 1e9;
    ts.tv_sec += (time_t)(ns / 1e9);
    ts.tv_nsec = (long)fmod(ns, 1e9);
    return ts;
}

/* "2024-06-10T12:00:00.123Z" */
static void iso_utc(double t, char *out, size_t len)
{
    time_t s = (time_t)floor(t);
    struct tm tm;
    if (!isfinite(t) || !gmtime_r(&s, &tm)) {
        snprintf(out, len, "?");
        return;
    }
    char b[32];
    strftime(b, sizeof b, "%Y-%m-%dT%H:%M:%S", &tm);
    snprintf(out, len, "%s.%03dZ", b, (int)floor((t - floor(t)) * 1000));
}

const char *writer_state_name(writer_state_t s)
{
    return s == WRITER_OK ? "ok" : (s == WRITER_DISK_FULL ? "disk_full" : "error");
}

static const char *condition(writer_state_t s)
{
    return s == WRITER_DISK_FULL ? "disk full" : "storage error";
}

/* Appends a record to the queue (under mu); false when full. */
static bool enqueue(writer_t *w, const record_t *r)
{
    if (w->n_recs >= WRITER_QUEUE_MAX)
        return false;
    w->recs[w->n_recs++] = *r;
    return true;
}

/* Drops the records that are dead or done (under mu). */
static void compact(writer_t *w)
{
    int k = 0;
    for (int i = 0; i < w->n_recs; i++)
        if (!w->recs[i].dead)
            w->recs[k++] = w->recs[i];
    w->n_recs = k;
}

/* The transaction holding the claimed records was committed (rc 0) or
 * rolled back (rc < 0): synchronous requests learn it and their records go;
 * asynchronous records go when committed, else wait for the next try. */
static void finish_txn(writer_t *w, int rc)
{
    pthread_mutex_lock(&w->mu);
    bool woke = false;
    for (int i = 0; i < w->n_recs; i++) {
        record_t *r = &w->recs[i];
        if (!r->in_txn || r->dead)
            continue;
        if (r->req) {
            if (!r->req->done) {
                r->req->done = true;
                r->req->rc = rc;
                w->n_sync--;
                woke = true;
            }
            r->dead = true;
            if (rc == 0)
                w->stats.audits += r->kind == REC_AUDIT;
        } else if (rc == 0) {
            r->dead = true;
            w->stats.events += r->kind == REC_EVENT;
        } else
            r->in_txn = false;
    }
    compact(w);
    if (rc == 0 && w->cm_claimed > 0) { /* committed cm rows go; rolled back ones are rewritten */
        memmove(w->cmq, w->cmq + w->cm_claimed, (size_t)(w->n_cm - w->cm_claimed) * sizeof *w->cmq);
        w->n_cm -= w->cm_claimed;
        w->stats.cm_rows += (unsigned long)w->cm_claimed;
    }
    w->cm_claimed = 0;
    pthread_mutex_unlock(&w->mu);
    if (woke)
        pthread_cond_broadcast(&w->done);
    w->sync_in_txn = false;
}

/* Writes the cm rows not yet in the open transaction. 0 or the store's code
 * (then rolled back). Rows below n_cm are only appended to by other threads,
 * never changed, so they are read without the lock. */
static int write_cm(writer_t *w)
{
    pthread_mutex_lock(&w->mu);
    int n = w->n_cm;
    pthread_mutex_unlock(&w->mu);
    for (int i = w->cm_claimed; i < n; i++) {
        const writer_cm_row_t *r = &w->cmq[i];
        int rc = store_cm_put(w->st, r->series, r->unit, r->t, r->v);
        if (rc)
            return rc;
        w->cm_claimed = i + 1;
    }
    return 0;
}

/* Fails the synchronous requests not yet claimed (under mu; storage fails or
 * the writer stops). */
static bool fail_waiting(writer_t *w, int rc)
{
    bool woke = false;
    for (int i = 0; i < w->n_recs; i++) {
        record_t *r = &w->recs[i];
        if (r->req && !r->in_txn && !r->dead) {
            if (!r->req->done) {
                r->req->done = true;
                r->req->rc = rc;
                w->n_sync--;
                woke = true;
            }
            r->dead = true;
        }
    }
    compact(w);
    return woke;
}

/* The error code a synchronous request gets while storage fails. */
static int failing_code(const writer_t *w)
{
    return w->stats.state == WRITER_DISK_FULL ? TD_EFULL : TD_EIO;
}

/* Whether store_insert's code is a refusal (nothing changed, the
 * transaction goes on) rather than a storage failure (rolled back). */
static bool refusal(int rc)
{
    return rc == TD_EINVAL || rc == TD_ECONFLICT || rc == TD_ENOTSUP || rc == TD_ETOOBIG;
}

/* Unlinks r from the ingest queue and counts it where it ended (under mu).
 * An async batch is freed; a sync one is its caller's. */
static void ingest_end(writer_t *w, ingest_req_t *r, int rc)
{
    ingest_req_t **pp = &w->iq_head, *prev = NULL;
    while (*pp && *pp != r) {
        prev = *pp;
        pp = &(*pp)->next;
    }
    if (*pp) {
        *pp = r->next;
        if (w->iq_tail == r)
            w->iq_tail = prev;
    }
    if (r->state == ING_QUEUED)
        w->iq_unclaimed--;
    writer_ingest_stats_t *g = &w->stats.ingest;
    g->queued_batches--;
    g->queued_samples -= r->n;
    g->queued_bytes -= r->bytes;
    if (rc == 0) {
        g->batches++;
        g->accepted += r->res.stored + r->res.duplicates;
        g->stored += r->res.stored;
        g->duplicates += r->res.duplicates;
        g->out_of_order += r->res.out_of_order;
        g->late += r->res.late;
    } else if (rc == TD_EBUSY) {
        g->batches_busy++;
        g->busy += r->n;
    } else if (refusal(rc)) {
        g->batches_refused++;
        g->refused += r->n;
    } else {
        g->batches_failed++;
        g->failed += r->n;
    }
    r->rc = rc;
    r->state = ING_DONE;
    if (!r->sync)
        free(r);
}

/* The storage failure's code for an ingest batch: TD_EFULL or TD_ESTORAGE,
 * TD_EUNAVAIL when stopping; why gets the writer's last error. */
static int ingest_fail_code(const writer_t *w, int rc, ingest_req_t *r)
{
    if (rc == TD_EUNAVAIL) {
        snprintf(r->why, sizeof r->why, "storage: the daemon is stopping; nothing was stored");
        return rc;
    }
    snprintf(r->why, sizeof r->why, "%.200s; nothing of the batch was stored",
             w->stats.last_error[0] ? w->stats.last_error : td_strerror(rc));
    return rc == TD_EFULL ? TD_EFULL : TD_ESTORAGE;
}

/* Ends the ingest batches that storage failed (under mu): those in the
 * rolled-back transaction and those claimed by this pass (all), and the
 * ones still queued when queued is true. rc: the store's code or
 * TD_EUNAVAIL. Returns whether a caller must be woken. */
static bool ingest_fail(writer_t *w, int rc, bool queued)
{
    bool woke = false;
    for (ingest_req_t *r = w->iq_head, *next; r; r = next) {
        next = r->next;
        if (r->state == ING_QUEUED && !queued)
            continue;
        woke |= r->sync;
        if (!r->sync)
            LOG_RATELIMITED(LOG_WARNING, "storage",
                            "an ingest batch of %zu samples (async) was lost: %s", r->n,
                            w->stats.last_error);
        ingest_end(w, r, ingest_fail_code(w, rc, r));
    }
    w->ingest_in_txn = w->ingest_sync_in_txn = false;
    return woke;
}

/* The transaction holding the ingest batches was committed (under mu). */
static bool ingest_committed(writer_t *w)
{
    bool woke = false;
    for (ingest_req_t *r = w->iq_head, *next; r; r = next) {
        next = r->next;
        if (r->state != ING_IN_TXN)
            continue;
        woke |= r->sync;
        ingest_end(w, r, 0);
    }
    return woke;
}

static void queue_event(writer_t *w, double t, const char *kind, const char *message)
{
    record_t r = {.kind = REC_EVENT, .t = t, .has_new = true};
    snprintf(r.field, sizeof r.field, "%s", kind);
    snprintf(r.new_v, WRITER_TEXT_MAX, "%s", message);
    pthread_mutex_lock(&w->mu);
    bool ok = enqueue(w, &r);
    w->stats.events_dropped += !ok;
    pthread_mutex_unlock(&w->mu);
    if (!ok)
        LOG_RATELIMITED(LOG_WARNING, "storage", "event queue full: %s event dropped", kind);
}

/* The store failed with rc (its transaction rolled back, or the WAL is too
 * large): from now on frames are dropped and counted until a write succeeds.
 * t_fail: stamp of the frame that could not be stored (NAN if none). */
static void enter_failure(writer_t *w, int rc, double t_fail, const char *detail)
{
    writer_state_t state = rc == TD_EFULL ? WRITER_DISK_FULL : WRITER_FAILING;
    char err[sizeof w->stats.last_error];
    snprintf(err, sizeof err, "%s: %.160s: %.120s", condition(state), w->path,
             detail && detail[0] ? detail : td_strerror(rc));
    store_stats_t ss;
    store_stats(w->st, &ss);
    unsigned long rolled = (unsigned long)((ss.lost - w->store_lost_ok) / FRAME_N_CHANNELS);
    w->store_lost_ok = ss.lost;
    if (w->cfg.rig) { /* the frames inserted since the last commit went with it */
        pthread_mutex_lock(&w->mu);
        rolled = w->rig_pending;
        w->rig_lost += w->rig_pending;
        w->rig_pending = 0;
        pthread_mutex_unlock(&w->mu);
    }
    bool again = w->probation; /* the failure was not over: the same episode goes on */
    w->probation = false;
    if (!again) {
        w->gap_frames = 0;
        w->gap_t0 = !isnan(w->first_pending_t) ? w->first_pending_t : t_fail;
        w->fail_mono = mono();
    } else if (isnan(w->gap_t0))
        w->gap_t0 = !isnan(w->first_pending_t) ? w->first_pending_t : t_fail;
    w->gap_frames += rolled + (isnan(t_fail) ? 0 : 1);
    w->gap_t1 = !isnan(t_fail) ? t_fail : w->last_t;
    w->first_pending_t = NAN;
    w->last_retry = mono();
    double since = wall();
    pthread_mutex_lock(&w->mu);
    if (!again) {
        w->stats.state = state;
        w->stats.since = since;
        w->stats.failures++;
    }
    snprintf(w->stats.last_error, sizeof w->stats.last_error, "%s", err);
    w->stats.errors++;
    w->n_dropped += isnan(t_fail) ? 0 : 1;
    bool woke = fail_waiting(w, failing_code(w));
    woke |= ingest_fail(w, rc, true);
    pthread_mutex_unlock(&w->mu);
    if (woke)
        pthread_cond_broadcast(&w->done);
    finish_txn(w, failing_code(w)); /* the requests in the lost transaction learn why */
    if (again) {
        LOG_RATELIMITED(LOG_WARNING, "storage", "still %s (%s): %lu frames lost so far",
                        condition(state), detail ? detail : "", w->gap_frames);
        return;
    }
    static log_limit_t lim[2]; /* one per condition: a new one is always told */
    log_limited(&lim[state == WRITER_DISK_FULL], LOG_ERR, "storage",
                "%s; frames are dropped and counted until a write succeeds (tried every %g s)", err,
                w->cfg.retry_s);
    char msg[WRITER_TEXT_MAX];
    snprintf(msg, sizeof msg, "%.190s; storing stopped, frames are dropped and counted", err);
    queue_event(w, isnan(w->gap_t0) ? since : w->gap_t0, "storage_failed", msg);
}

/* Writes the unclaimed records into the open transaction (*written: how
 * many). 0 or the store's code (then rolled back). */
static int write_records(writer_t *w, int *written)
{
    pthread_mutex_lock(&w->mu);
    compact(w);
    int n = 0;
    for (int i = 0; i < w->n_recs; i++) {
        record_t *r = &w->recs[i];
        if (r->in_txn)
            continue;
        r->in_txn = true;
        w->sync_in_txn |= r->req != NULL;
        w->claimed[n] = *r;
        w->claimed_at[n++] = i;
    }
    pthread_mutex_unlock(&w->mu);
    for (int i = 0; i < n; i++) {
        const record_t *r = &w->claimed[i];
        int rc;
        if (r->kind == REC_AUDIT)
            rc = store_audit(w->st, r->t, r->has_client ? r->client : NULL,
                             r->has_token ? r->token : NULL, r->field, r->has_old ? r->old_v : NULL,
                             r->has_new ? r->new_v : NULL);
        else if (r->kind == REC_EVENT)
            rc = store_event(w->st, r->t, r->field, r->new_v);
        else
            rc = store_put_value(w->st, r->field, r->new_v);
        if (rc)
            return rc;
    }
    if (written)
        *written = n;
    return 0;
}

/* A commit that succeeded: the bookkeeping of the frames and records. */
static void committed(writer_t *w, double dur)
{
    store_stats_t ss;
    store_stats(w->st, &ss);
    w->store_lost_ok = ss.lost;
    w->first_pending_t = NAN;
    finish_txn(w, 0);
    pthread_mutex_lock(&w->mu);
    bool woke = false;
    if (w->ingest_in_txn) {
        woke = ingest_committed(w);
        w->stats.ingest.commits++;
        w->stats.ingest.last_commit_s = mono() - w->ingest_t0;
        w->stats.ingest.last_commit_t = wall();
        w->ingest_in_txn = w->ingest_sync_in_txn = false;
    }
    w->rig_committed += w->rig_pending;
    w->rig_pending = 0;
    w->stats.commits++;
    w->stats.last_commit_s = dur;
    w->stats.last_ok_mono = mono();
    w->stats.file_bytes = ss.file_bytes;
    pthread_mutex_unlock(&w->mu);
    if (woke)
        pthread_cond_broadcast(&w->done);
    if (dur > 0.1)
        LOG_RATELIMITED(LOG_WARNING, "storage", "commit took %.0f ms", 1e3 * dur);
}

/* After a good commit: a WAL past wal_checkpoint_bytes gets a TRUNCATE
 * checkpoint (at most once a second); one that stays past wal_max_bytes
 * stops the writes (a reader holding an old snapshot keeps it from being
 * emptied), so that it cannot grow without bound. */
static void bound_wal(writer_t *w, double now)
{
    long long wal = store_wal_bytes(w->st);
    if (wal > w->cfg.wal_checkpoint_bytes && now - w->last_ckpt >= CHECKPOINT_S) {
        w->last_ckpt = now;
        int rc = store_checkpoint(w->st, true);
        wal = store_wal_bytes(w->st);
        if (rc)
            LOG_RATELIMITED(LOG_WARNING, "storage",
                            "checkpoint of the %.0f MB WAL did not complete (%s)",
                            (double)wal / (1 << 20),
                            rc == TD_EBUSY ? "a reader holds it" : store_errmsg(w->st));
    }
    pthread_mutex_lock(&w->mu);
    w->stats.wal_bytes = wal;
    pthread_mutex_unlock(&w->mu);
    if (wal > w->cfg.wal_max_bytes) {
        char d[160];
        snprintf(d, sizeof d,
                 "the WAL is %.0f MB (limit %.0f MB) and cannot be checkpointed: a reader holds an "
                 "old snapshot",
                 (double)wal / (1 << 20), (double)w->cfg.wal_max_bytes / (1 << 20));
        w->wal_failure = true;
        enter_failure(w, TD_EBUSY, NAN, d);
    }
}

/* Storage fails: frames are taken from the ring and counted as lost. */
static void drop_frames(writer_t *w, bool all)
{
    frame_t f;
    unsigned long n = 0;
    while (w->e && (all || n < (1u << 20)) && ring_pop(engine_ring(w->e), &f)) {
        if (isnan(w->gap_t0))
            w->gap_t0 = f.t;
        w->gap_t1 = f.t;
        w->last_t = f.t;
        n++;
    }
    w->n_popped += n;
    w->gap_frames += n;
    pthread_mutex_lock(&w->mu);
    w->n_dropped += n;
    pthread_mutex_unlock(&w->mu);
}

/* While storage fails: one try to write (the WAL checkpointed first when it
 * is the cause, then the queued records, at least the storage_failed event,
 * and a commit). A small write may succeed where frames still cannot (a disk
 * with a few blocks free): on success the writer stores frames again on
 * probation, and the failure ends (end_failure) only when they commit; if
 * they do not, the same failure goes on. */
static void try_recover(writer_t *w)
{
    int rc = 0;
    if (w->wal_failure) {
        rc = store_checkpoint(w->st, true);
        if (store_wal_bytes(w->st) > w->cfg.wal_checkpoint_bytes)
            rc = rc ? rc : TD_EBUSY;
    }
    int written = 0;
    if (rc == 0)
        rc = write_records(w, &written);
    if (rc == 0 && written == 0) { /* a real write tells whether there is room again */
        char now[32];
        snprintf(now, sizeof now, "%.3f", wall());
        rc = store_put_value(w->st, "storage_probe", now);
    }
    if (rc == 0)
        rc = store_commit(w->st);
    if (rc) {
        finish_txn(w, rc);
        store_stats_t ss;
        store_stats(w->st, &ss);
        w->store_lost_ok = ss.lost;
        pthread_mutex_lock(&w->mu);
        writer_state_t state = w->stats.state;
        unsigned long lost = w->gap_frames;
        pthread_mutex_unlock(&w->mu);
        LOG_RATELIMITED(LOG_WARNING, "storage", "still %s (%s): %lu frames lost so far",
                        condition(state), w->wal_failure ? "WAL" : store_errmsg(w->st), lost);
        return;
    }
    committed(w, 0);
    w->probation = true; /* frames are appended again; the next commit tells */
    w->last_commit = mono() - w->cfg.commit_s;
}

/* The frames appended since the probe are committed: the failure is over,
 * and its gap is recorded. */
static void end_failure(writer_t *w)
{
    double now = mono();
    w->probation = false;
    pthread_mutex_lock(&w->mu);
    writer_state_t was = w->stats.state;
    w->stats.state = WRITER_OK;
    w->stats.since = 0;
    pthread_mutex_unlock(&w->mu);
    w->wal_failure = false;
    char a[40], b[40], msg[WRITER_TEXT_MAX];
    iso_utc(w->gap_t0, a, sizeof a);
    iso_utc(w->gap_t1, b, sizeof b);
    if (w->gap_frames)
        snprintf(msg, sizeof msg,
                 "storage resumed after %.1f s of %s: %lu frames (%lu samples) lost, stamped "
                 "%.3f (%s) to %.3f (%s)",
                 now - w->fail_mono, condition(was), w->gap_frames,
                 w->gap_frames * (w->cfg.rig ? 1ul : (unsigned long)FRAME_N_CHANNELS), w->gap_t0, a,
                 w->gap_t1, b);
    else
        snprintf(msg, sizeof msg, "storage resumed after %.1f s of %s: no frame lost",
                 now - w->fail_mono, condition(was));
    static log_limit_t lim; /* a flapping disk is told once per 10 s; the events keep all */
    log_limited(&lim, LOG_NOTICE, "storage", "%s", msg);
    queue_event(w, w->gap_frames ? w->gap_t1 : wall(), "storage_resumed", msg);
}

/* Rig mode: the frames' command samples are inserted (the frames' other
 * values are the newest measured ones, stored from the ingest batches),
 * DRAIN_CHECK at a time; a chunk the store refuses (a slot given another
 * value) is inserted frame by frame, so only the refused frames go. 0, or
 * the store's code after a failure (then in the failure state, the frames
 * taken and not committed counted lost). */
static int insert_frames(writer_t *w, bool final, unsigned long *refused)
{
    store_sample_t x[DRAIN_CHECK];
    double t_start = mono();
    char why[256];
    for (;;) {
        frame_t f;
        size_t k = 0;
        while (k < DRAIN_CHECK && ring_pop(engine_ring(w->e), &f))
            x[k++] =
                (store_sample_t){f.t, FRAME_CH_damping_cmd_Nspm, f.v[FRAME_CH_damping_cmd_Nspm]};
        if (k == 0)
            return 0;
        w->n_popped += k;
        if (isnan(w->first_pending_t))
            w->first_pending_t = x[0].t;
        w->last_t = x[k - 1].t;
        int rc = store_insert(w->st, x, k, NULL, why, sizeof why);
        size_t taken = rc == 0 ? k : 0; /* inserted, or lost with the transaction */
        if (refusal(rc)) {
            rc = 0;
            for (size_t i = 0; i < k && !rc; i++) {
                int r1 = store_insert(w->st, &x[i], 1, NULL, why, sizeof why);
                if (refusal(r1))
                    ++*refused;
                else if (r1 == 0)
                    taken++;
                else { /* this one and the rest go with the transaction */
                    taken += k - i;
                    rc = r1;
                }
            }
        } else if (rc)
            taken = k;
        pthread_mutex_lock(&w->mu);
        w->rig_pending += taken;
        pthread_mutex_unlock(&w->mu);
        if (rc) {
            enter_failure(w, rc, NAN, store_errmsg(w->st));
            return rc;
        }
        if (!final && mono() - t_start > DRAIN_MAX_S)
            return 0;
    }
}

/* Frames into the store, for at most DRAIN_MAX_S (all of them when final).
 * 0, or the store's code after a failed write (then in the failure state). */
static int append_frames(writer_t *w, bool final)
{
    frame_t f;
    unsigned long n = 0, refused = 0;
    double t_start = mono();
    int rc = 0;
    if (!w->e)
        return 0;
    if (w->cfg.rig) {
        rc = insert_frames(w, final, &refused);
        if (refused) {
            pthread_mutex_lock(&w->mu);
            w->n_refused += refused;
            w->stats.errors += refused;
            pthread_mutex_unlock(&w->mu);
            LOG_RATELIMITED(LOG_ERR, "storage",
                            "%lu frames' commands refused by the store (a slot stored with "
                            "another value)",
                            refused);
        }
        return rc;
    }
    while (ring_pop(engine_ring(w->e), &f)) {
        w->n_popped++;
        rc = store_append(w->st, f.t, f.v);
        if (rc == TD_EINVAL || rc == TD_ERANGE) { /* out of time order, too dense: this frame */
            refused++;
            rc = 0;
            continue;
        }
        if (rc) {
            enter_failure(w, rc, f.t, store_errmsg(w->st));
            break;
        }
        if (isnan(w->first_pending_t))
            w->first_pending_t = f.t;
        w->last_t = f.t;
        if (++n % DRAIN_CHECK == 0 && !final && mono() - t_start > DRAIN_MAX_S)
            break;
    }
    if (refused) {
        pthread_mutex_lock(&w->mu);
        w->n_refused += refused;
        w->stats.errors += refused;
        pthread_mutex_unlock(&w->mu);
        LOG_RATELIMITED(LOG_ERR, "storage", "%lu frames refused by the store (out of time order)",
                        refused);
    }
    return rc;
}

/* The ingest batches queued since the last pass into the open transaction:
 * each is inserted on its own; a refused one ends at once with its code (it
 * changed nothing), the others wait for the commit. 0, or the store's code
 * after a storage failure (then in the failure state: every batch of the
 * transaction and of this pass ends with the failure's code). */
static int insert_batches(writer_t *w)
{
    pthread_mutex_lock(&w->mu);
    size_t n = 0;
    if (w->iq_unclaimed > w->work_cap) {
        size_t cap = w->work_cap ? w->work_cap : 64;
        while (cap < w->iq_unclaimed)
            cap *= 2;
        ingest_req_t **p = realloc(w->work, sizeof *p * cap);
        if (p) {
            w->work = p;
            w->work_cap = cap;
        }
    }
    for (ingest_req_t *r = w->iq_head; r && n < w->work_cap; r = r->next)
        if (r->state == ING_QUEUED) {
            r->state = ING_CLAIMED;
            w->iq_unclaimed--;
            w->work[n++] = r;
        }
    pthread_mutex_unlock(&w->mu);
    if (n == 0)
        return 0;
    w->ingest_t0 = mono(); /* last_commit_s: this pass's inserts and the commit */
    for (size_t i = 0; i < n; i++) {
        ingest_req_t *r = w->work[i];
        int rc = store_insert(w->st, r->x, r->n, &r->res, r->why, sizeof r->why);
        if (rc && !refusal(rc)) {
            enter_failure(w, rc, NAN, store_errmsg(w->st));
            return rc;
        }
        pthread_mutex_lock(&w->mu);
        if (rc) {
            bool sync = r->sync;
            if (!sync)
                LOG_RATELIMITED(LOG_WARNING, "storage", "an ingest batch (async) refused: %s",
                                r->why);
            ingest_end(w, r, rc);
            pthread_mutex_unlock(&w->mu);
            if (sync)
                pthread_cond_broadcast(&w->done);
            continue;
        }
        r->state = ING_IN_TXN;
        w->ingest_in_txn = true;
        w->ingest_sync_in_txn |= r->sync;
        pthread_mutex_unlock(&w->mu);
    }
    return 0;
}

/* One pass: frames, engine events, records, ingest batches, a commit when
 * due or asked for. */
static void pass(writer_t *w, bool final)
{
    double now = mono();
    engine_event_t ev;
    while (w->e && engine_pop_event(w->e, &ev)) {
        queue_event(w, ev.t, ev.kind, ev.message);
        log_msg(LOG_NOTICE, "engine", "%s: %s", ev.kind, ev.message);
    }
    pthread_mutex_lock(&w->mu);
    w->stats.alive_mono = now;
    writer_state_t state = w->stats.state;
    pthread_mutex_unlock(&w->mu);
    if (state != WRITER_OK && !w->probation) {
        drop_frames(w, final);
        if (final || now - w->last_retry >= w->cfg.retry_s) {
            w->last_retry = now;
            try_recover(w);
        }
        if (!(final && w->probation))
            return;
    }
    if (append_frames(w, final))
        return;
    int rc = write_records(w, NULL);
    if (!rc)
        rc = write_cm(w);
    if (rc) {
        enter_failure(w, rc, NAN, store_errmsg(w->st));
        return;
    }
    if (insert_batches(w))
        return;
    now = mono();
    bool waited = w->sync_in_txn || w->ingest_sync_in_txn;
    if (!(final || waited || w->probation || now - w->last_commit >= w->cfg.commit_s))
        return;
    w->last_commit = now;
    bool durable = w->sync_in_txn || (w->ingest_sync_in_txn && !w->cfg.ingest_nosync);
    rc = durable ? store_commit_durable(w->st) : store_commit(w->st);
    if (rc) {
        enter_failure(w, rc, NAN, store_errmsg(w->st));
        return;
    }
    committed(w, mono() - now);
    if (w->probation)
        end_failure(w);
    bound_wal(w, now);
}

static void *writer_main(void *arg)
{
    writer_t *w = arg;
    thread_name("td-writer");
    w->last_commit = w->last_retention = mono();
    pthread_mutex_lock(&w->mu);
    while (!w->stop) {
        if (w->n_sync == 0 && w->iq_unclaimed == 0) {
            struct timespec until = deadline_in(WRITER_POLL_S);
            pthread_cond_timedwait(&w->wake, &w->mu, &until);
        }
        if (w->stop)
            break;
        pthread_mutex_unlock(&w->mu);
        pass(w, false);
        double now = mono();
        if (now - w->last_retention >= RETENTION_S) {
            w->last_retention = now;
            pthread_mutex_lock(&w->mu);
            bool ok = w->stats.state == WRITER_OK;
            pthread_mutex_unlock(&w->mu);
            int del = ok ? store_retention(w->st, wall(), 10000) : 0;
            if (del < 0) /* rolled back with the frames since the last commit: a failure */
                enter_failure(w, del, NAN, store_errmsg(w->st));
        }
        pthread_mutex_lock(&w->mu);
    }
    pthread_mutex_unlock(&w->mu);
    pass(w, true);
    pthread_mutex_lock(&w->mu);
    bool woke = fail_waiting(w, TD_EUNAVAIL);
    woke |= ingest_fail(w, TD_EUNAVAIL, true);
    pthread_mutex_unlock(&w->mu);
    if (woke)
        pthread_cond_broadcast(&w->done);
    return NULL;
}

writer_t *writer_start(store_t *st, engine_t *e, const writer_config_t *cfg)
{
    writer_t *w = calloc(1, sizeof *w);
    if (!w)
        return NULL;
    w->st = st;
    w->e = e;
    if (cfg)
        w->cfg = *cfg;
    if (!(w->cfg.commit_s > 0))
        w->cfg.commit_s = WRITER_COMMIT_S;
    if (!(w->cfg.retry_s > 0))
        w->cfg.retry_s = WRITER_RETRY_S;
    if (w->cfg.wal_checkpoint_bytes <= 0)
        w->cfg.wal_checkpoint_bytes = WRITER_WAL_CHECKPOINT_BYTES;
    if (w->cfg.wal_max_bytes <= 0)
        w->cfg.wal_max_bytes = WRITER_WAL_MAX_BYTES;
    if (w->cfg.ingest_samples <= 0)
        w->cfg.ingest_samples = WRITER_INGEST_SAMPLES;
    if (w->cfg.ingest_bytes <= 0)
        w->cfg.ingest_bytes = WRITER_INGEST_BYTES;
    snprintf(w->path, sizeof w->path, "%s",
             cfg && cfg->db_path && cfg->db_path[0] ? cfg->db_path : "the database");
    w->cfg.db_path = NULL;
    w->first_pending_t = w->last_t = w->gap_t0 = w->gap_t1 = NAN;
    w->work_cap = 256; /* grown when more wait; so a pass always takes some */
    w->work = malloc(sizeof *w->work * w->work_cap);
    w->cmq = malloc(sizeof *w->cmq * WRITER_CM_MAX);
    if (!w->work || !w->cmq) {
        free(w->cmq);
        free(w->work);
        free(w);
        return NULL;
    }
    store_stats_t ss;
    store_stats(st, &ss);
    w->store_lost_ok = ss.lost;
    w->stats.last_ok_mono = w->stats.alive_mono = mono();
    w->stats.file_bytes = ss.file_bytes;
    pthread_condattr_t ca;
    pthread_condattr_init(&ca);
    pthread_condattr_setclock(&ca, CLOCK_MONOTONIC);
    pthread_mutex_init(&w->mu, NULL);
    pthread_cond_init(&w->wake, &ca);
    pthread_cond_init(&w->done, &ca);
    pthread_condattr_destroy(&ca);
    if (pthread_create(&w->thread, NULL, writer_main, w) != 0) {
        pthread_cond_destroy(&w->wake);
        pthread_cond_destroy(&w->done);
        pthread_mutex_destroy(&w->mu);
        free(w->cmq);
        free(w->work);
        free(w);
        return NULL;
    }
    return w;
}

/* Copies text into a record field: false when it does not fit. */
static bool put_text(char *dst, size_t cap, const char *src, bool *has)
{
    if (has)
        *has = src != NULL;
    if (!src) {
        dst[0] = '\0';
        return true;
    }
    size_t n = strlen(src);
    if (n >= cap)
        return false;
    memcpy(dst, src, n + 1);
    return true;
}

int writer_commit_sync(writer_t *w, double t, const writer_audit_t *rows, int n_rows,
                       const writer_value_t *values, int n_values, double timeout_s)
{
    if (!w || n_rows < 0 || n_values < 0 || (n_rows && !rows) || (n_values && !values) ||
        n_rows + n_values == 0 || !isfinite(t))
        return TD_EINVAL;
    if (n_rows + n_values > WRITER_QUEUE_MAX)
        return TD_EBUSY;
    sync_req_t req = {0, false};
    record_t *recs = calloc((size_t)(n_rows + n_values), sizeof *recs);
    if (!recs)
        return TD_ENOMEM;
    int rc = 0;
    for (int i = 0; i < n_rows && !rc; i++) {
        record_t *r = &recs[i];
        const writer_audit_t *a = &rows[i];
        *r = (record_t){.kind = REC_AUDIT, .t = t, .req = &req};
        if (!a->field)
            rc = TD_EINVAL;
        else if (!put_text(r->client, sizeof r->client, a->client, &r->has_client) ||
                 !put_text(r->token, sizeof r->token, a->token, &r->has_token) ||
                 !put_text(r->field, sizeof r->field, a->field, NULL) ||
                 !put_text(r->old_v, sizeof r->old_v, a->old_value, &r->has_old) ||
                 !put_text(r->new_v, WRITER_TEXT_MAX, a->new_value, &r->has_new))
            rc = TD_ETOOBIG;
    }
    for (int i = 0; i < n_values && !rc; i++) {
        record_t *r = &recs[n_rows + i];
        *r = (record_t){.kind = REC_VALUE, .t = t, .req = &req, .has_new = true};
        if (!store_value_key_ok(values[i].key) || !values[i].value)
            rc = TD_EINVAL;
        else if (!put_text(r->field, sizeof r->field, values[i].key, NULL) ||
                 !put_text(r->new_v, sizeof r->new_v, values[i].value, NULL))
            rc = TD_ETOOBIG;
    }
    if (rc) {
        free(recs);
        return rc;
    }
    int n = n_rows + n_values;
    pthread_mutex_lock(&w->mu);
    if (w->stop)
        rc = TD_EUNAVAIL;
    else if (w->stats.state != WRITER_OK)
        rc = failing_code(w);
    else if (w->n_recs + n > WRITER_QUEUE_MAX)
        rc = TD_EBUSY;
    if (rc) {
        pthread_mutex_unlock(&w->mu);
        free(recs);
        return rc;
    }
    for (int i = 0; i < n; i++)
        enqueue(w, &recs[i]);
    free(recs);
    w->n_sync++;
    pthread_cond_signal(&w->wake);
    struct timespec until = deadline_in(timeout_s > 0 ? timeout_s : 0);
    while (!req.done) {
        if (pthread_cond_timedwait(&w->done, &w->mu, &until) != ETIMEDOUT || req.done)
            continue;
        bool started = false;
        for (int i = 0; i < w->n_recs; i++)
            started |= w->recs[i].req == &req && w->recs[i].in_txn;
        if (started) { /* its commit is under way: it ends in bounded time */
            until = deadline_in(3600);
            continue;
        }
        for (int i = 0; i < w->n_recs; i++)
            if (w->recs[i].req == &req)
                w->recs[i].dead = true;
        req.done = true;
        req.rc = TD_EBUSY;
        w->n_sync--;
    }
    pthread_mutex_unlock(&w->mu);
    return req.rc;
}

/* Queues r (under mu) unless the writer stops or fails, or the queue is
 * full. 0 or the code r ends with (r->why filled). */
static int ingest_enqueue(writer_t *w, ingest_req_t *r)
{
    writer_ingest_stats_t *g = &w->stats.ingest;
    int rc = 0;
    if (w->stop)
        rc = ingest_fail_code(w, TD_EUNAVAIL, r);
    else if (w->stats.state != WRITER_OK)
        rc = ingest_fail_code(w, failing_code(w), r);
    else if ((long long)r->n > w->cfg.ingest_samples || (long long)r->bytes > w->cfg.ingest_bytes) {
        snprintf(r->why, sizeof r->why,
                 "storage: a batch of %zu samples is larger than the ingest queue (%lld samples, "
                 "%lld MB): send smaller batches",
                 r->n, w->cfg.ingest_samples, w->cfg.ingest_bytes >> 20);
        rc = TD_ETOOBIG;
    } else if ((long long)(g->queued_samples + r->n) > w->cfg.ingest_samples ||
               (long long)(g->queued_bytes + r->bytes) > w->cfg.ingest_bytes) {
        snprintf(r->why, sizeof r->why,
                 "storage: the ingest queue holds %llu samples in %lu batches (limit %lld): "
                 "nothing was stored, retry later",
                 g->queued_samples, g->queued_batches, w->cfg.ingest_samples);
        rc = TD_EBUSY;
    }
    if (rc) {
        if (rc == TD_EBUSY) {
            g->batches_busy++;
            g->busy += r->n;
        } else if (rc == TD_ETOOBIG) {
            g->batches_refused++;
            g->refused += r->n;
        } else {
            g->batches_failed++;
            g->failed += r->n;
        }
        return rc;
    }
    r->state = ING_QUEUED;
    r->next = NULL;
    if (w->iq_tail)
        w->iq_tail->next = r;
    else
        w->iq_head = r;
    w->iq_tail = r;
    w->iq_unclaimed++;
    g->queued_batches++;
    g->queued_samples += r->n;
    g->queued_bytes += r->bytes;
    pthread_cond_signal(&w->wake);
    return 0;
}

static void copy_why(char *why, size_t why_len, const char *text)
{
    if (why && why_len)
        snprintf(why, why_len, "%s", text);
}

int writer_insert_sync(writer_t *w, const store_sample_t *x, size_t n, store_insert_result_t *res,
                       double timeout_s, char *why, size_t why_len)
{
    if (res)
        *res = (store_insert_result_t){0};
    copy_why(why, why_len, "");
    if (!w || (n && !x) || isnan(timeout_s)) {
        copy_why(why, why_len, "writer_insert_sync: NULL writer or samples");
        return TD_EINVAL;
    }
    if (n == 0)
        return 0;
    ingest_req_t r = {.x = x, .n = n, .bytes = n * sizeof *x + sizeof r, .sync = true};
    pthread_mutex_lock(&w->mu);
    int rc = ingest_enqueue(w, &r);
    if (rc) {
        pthread_mutex_unlock(&w->mu);
        copy_why(why, why_len, r.why);
        return rc;
    }
    struct timespec until = deadline_in(timeout_s > 0 ? timeout_s : 0);
    while (r.state != ING_DONE) {
        if (pthread_cond_timedwait(&w->done, &w->mu, &until) != ETIMEDOUT)
            continue;
        if (r.state == ING_QUEUED) { /* not taken in time: it goes, untouched */
            snprintf(r.why, sizeof r.why,
                     "storage: the writer did not take the batch within %g s; nothing was "
                     "stored, retry later",
                     timeout_s);
            ingest_end(w, &r, TD_EBUSY);
        } else if (r.state != ING_DONE)
            until = deadline_in(3600); /* its commit is under way: it ends in bounded time */
    }
    pthread_mutex_unlock(&w->mu);
    if (r.rc == 0 && res)
        *res = r.res;
    copy_why(why, why_len, r.rc ? r.why : "");
    return r.rc;
}

int writer_insert_async(writer_t *w, const store_sample_t *x, size_t n)
{
    if (!w || (n && !x))
        return TD_EINVAL;
    if (n == 0)
        return 0;
    ingest_req_t *r = malloc(sizeof *r + n * sizeof *x);
    if (!r) {
        pthread_mutex_lock(&w->mu);
        w->stats.ingest.batches_failed++;
        w->stats.ingest.failed += n;
        pthread_mutex_unlock(&w->mu);
        return TD_ENOMEM;
    }
    store_sample_t *copy = (store_sample_t *)(r + 1);
    memcpy(copy, x, n * sizeof *x);
    *r = (ingest_req_t){.x = copy, .n = n, .bytes = sizeof *r + n * sizeof *x, .sync = false};
    pthread_mutex_lock(&w->mu);
    int rc = ingest_enqueue(w, r);
    pthread_mutex_unlock(&w->mu);
    if (rc) {
        LOG_RATELIMITED(LOG_WARNING, "storage", "an ingest batch of %zu samples dropped: %s", n,
                        r->why);
        free(r);
    }
    return rc;
}

int writer_cm(writer_t *w, const writer_cm_row_t *rows, int n)
{
    if (!w || n < 0 || (n > 0 && !rows))
        return TD_EINVAL;
    if (n == 0)
        return 0;
    for (int i = 0; i < n; i++) {
        const writer_cm_row_t *r = &rows[i];
        if (!store_cm_name_ok(r->series) || !memchr(r->unit, '\0', sizeof r->unit) ||
            !isfinite(r->t) || r->t < 0 || isinf(r->v))
            return TD_EINVAL;
    }
    pthread_mutex_lock(&w->mu);
    bool room = w->n_cm + n <= WRITER_CM_MAX;
    if (room) {
        memcpy(w->cmq + w->n_cm, rows, (size_t)n * sizeof *rows);
        w->n_cm += n;
    } else
        w->stats.cm_dropped += (unsigned long)n;
    pthread_mutex_unlock(&w->mu);
    if (!room) {
        LOG_RATELIMITED(LOG_WARNING, "storage", "cm queue full: %d rows dropped", n);
        return TD_EBUSY;
    }
    return 0;
}

void writer_event(writer_t *w, double t, const char *kind, const char *message)
{
    if (!w || !kind)
        return;
    queue_event(w, t, kind, message ? message : "");
}

void writer_stop(writer_t *w)
{
    if (!w)
        return;
    pthread_mutex_lock(&w->mu);
    w->stop = true;
    pthread_cond_signal(&w->wake);
    pthread_mutex_unlock(&w->mu);
    pthread_join(w->thread, NULL);
    writer_stats_t s;
    writer_stats(w, &s);
    if (w->e)
        log_msg(LOG_NOTICE, "storage",
                "%lu frames taken from the engine: %lu stored, %lu lost (%lu dropped while storage "
                "failed, in %lu episode(s); %lu refused)",
                w->n_popped, s.frames, s.frames_lost, w->n_dropped, s.failures, w->n_refused);
    const writer_ingest_stats_t *g = &s.ingest;
    if (g->batches + g->batches_refused + g->batches_busy + g->batches_failed)
        log_msg(LOG_NOTICE, "storage",
                "ingest: %lu batches committed (%llu samples stored, %llu duplicates), %lu "
                "refused, %lu busy, %lu failed",
                g->batches, g->stored, g->duplicates, g->batches_refused, g->batches_busy,
                g->batches_failed);
    pthread_cond_destroy(&w->wake);
    pthread_cond_destroy(&w->done);
    pthread_mutex_destroy(&w->mu);
    free(w->cmq);
    free(w->work);
    free(w);
}

void writer_stats(writer_t *w, writer_stats_t *st)
{
    store_stats_t ss;
    store_stats(w->st, &ss);
    pthread_mutex_lock(&w->mu);
    *st = w->stats;
    st->cm_queued = (unsigned long)w->n_cm;
    st->frame_samples = w->cfg.rig ? 1 : FRAME_N_CHANNELS;
    if (w->cfg.rig) {
        st->frames = w->rig_committed;
        st->frames_lost = w->rig_lost + w->n_dropped + w->n_refused;
        st->frames_pending = w->rig_pending;
    } else {
        st->frames_lost = (unsigned long)(ss.lost / FRAME_N_CHANNELS) + w->n_dropped + w->n_refused;
        st->frames = (unsigned long)(ss.committed / FRAME_N_CHANNELS);
        long long pending = ss.samples - ss.committed - ss.lost;
        st->frames_pending = pending > 0 ? (unsigned long)(pending / FRAME_N_CHANNELS) : 0;
    }
    pthread_mutex_unlock(&w->mu);
    st->lag = w->e ? ring_used(engine_ring(w->e)) : 0;
}
