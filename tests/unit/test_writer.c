/* The storage writer thread (daemon/writer.h): frames from the ring into
 * the store, synchronous requests committed durably within milliseconds and
 * refused (never dropped) when the queue is full, and the failures of a
 * machine on purpose: a full disk (the file's page limit, space coming back
 * when another connection frees pages), a lock held by another connection,
 * a WAL that a reader keeps from being checkpointed. The frames are pushed
 * into the ring by the test, in the engine's place. Ingest batches: from
 * several threads, group commit, back-pressure, a conflicting batch beside
 * good ones, rig mode (the frames' command only), a full disk, and kill -9
 * of a process whose batches were acknowledged. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <math.h>
#include <pthread.h>
#include <signal.h>
#include <sys/wait.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>
#include <sqlite3.h>

#include "common/err.h"
#include "common/log.h"
#include "daemon/writer.h"
#include "tests/unit/tmpdb.h"

#define T0 1700000040.0

typedef struct {
    char path[64];
    plant_t plant;
    engine_t *e;
    store_t *st;
    writer_t *w;
    long next; /* index of the next frame to push */
} fx_t;

static double mono(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static void sleep_s(double s)
{
    struct timespec ts = {(time_t)s, (long)((s - (time_t)s) * 1e9)};
    nanosleep(&ts, NULL);
}

static store_t *open_store(const char *path)
{
    store_config_t sc = {.path = path,
                         .n_channels = FRAME_N_CHANNELS,
                         .channels = frame_channel_names,
                         .units = frame_channel_units,
                         .rate_hz = 1000,
                         .retention_raw_s = 0,
                         .retention_1s_s = 0,
                         .retention_1m_s = 0};
    char why[512] = "";
    store_t *st = store_open(&sc, NULL, why, sizeof why);
    if (!st)
        fail_msg("store_open: %s", why);
    return st;
}

static int setup(void **state)
{
    fx_t *f = calloc(1, sizeof *f);
    if (tmpdb_make(f->path, sizeof f->path, "test_writer") != 0)
        return -1;
    if (plant_reference(&f->plant))
        return -1;
    engine_config_t c = {.plant = &f->plant, .period_s = 1e-3, .ring_frames = 1 << 16};
    sim_config_default(&c.sim);
    c.initial = (setpoints_t){.mode = CTL_OFF,
                              .damping_Nspm = 1125,
                              .epsilon = 1,
                              .c_base_Nspm = 1125,
                              .smoothing_s = 5e-3,
                              .k = 1,
                              .a = 1,
                              .load_kind = LOAD_SQUARE,
                              .seed = 1,
                              .speed_factor = 1};
    char why[256];
    f->e = engine_create(&c, why, sizeof why); /* not started: the test is its frames' source */
    if (!f->e)
        return -1;
    f->st = open_store(f->path);
    *state = f;
    log_set_level(LOG_WARNING); /* the failures on purpose are logged as errors */
    return 0;
}

static int teardown(void **state)
{
    fx_t *f = *state;
    writer_stop(f->w);
    store_close(f->st, true);
    engine_destroy(f->e);
    tmpdb_remove(f->path);
    free(f);
    return 0;
}

/* Pushes n frames at 1 kHz of stamps, in the engine's place. */
static void push(fx_t *f, long n)
{
    for (long i = 0; i < n; i++, f->next++) {
        frame_t fr = {.t = T0 + f->next / 1000.0, .plant_t = f->next / 1000.0};
        for (int c = 0; c < FRAME_N_CHANNELS; c++)
            fr.v[c] = 100 * c + sin(f->next * 1e-2 * (c + 1));
        while (!ring_push(engine_ring(f->e), &fr))
            sleep_s(1e-3); /* the writer takes them: wait as the engine's pacing would */
    }
}

static writer_stats_t stats(fx_t *f)
{
    writer_stats_t s;
    writer_stats(f->w, &s);
    return s;
}

static long long sql_int(const char *path, const char *sql)
{
    sqlite3 *db;
    sqlite3_stmt *st;
    long long v = -1;
    assert_int_equal(sqlite3_open_v2(path, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
    sqlite3_busy_timeout(db, 2000);
    assert_int_equal(sqlite3_prepare_v2(db, sql, -1, &st, NULL), SQLITE_OK);
    if (sqlite3_step(st) == SQLITE_ROW)
        v = sqlite3_column_int64(st, 0);
    sqlite3_finalize(st);
    sqlite3_close(db);
    return v;
}

static void sql_text(const char *path, const char *sql, char *out, size_t len)
{
    sqlite3 *db;
    sqlite3_stmt *st;
    out[0] = 0;
    assert_int_equal(sqlite3_open_v2(path, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
    sqlite3_busy_timeout(db, 2000);
    assert_int_equal(sqlite3_prepare_v2(db, sql, -1, &st, NULL), SQLITE_OK);
    if (sqlite3_step(st) == SQLITE_ROW && sqlite3_column_text(st, 0))
        snprintf(out, len, "%s", (const char *)sqlite3_column_text(st, 0));
    sqlite3_finalize(st);
    sqlite3_close(db);
}

/* Raw samples of channel 0 in the file (a reader's view). */
static long stored_samples(const char *path, double from, double to)
{
    char why[256];
    store_reader_t *r = store_reader_open(path, why, sizeof why);
    if (!r)
        fail_msg("reader: %s", why);
    long max = (long)((to - from) * 1000) + 16;
    double *t = malloc(sizeof *t * (size_t)max), *v = malloc(sizeof *v * (size_t)max);
    long n = store_raw(r, frame_channel_names[0], from, to, max, t, v, why, sizeof why);
    free(t);
    free(v);
    store_reader_close(r);
    return n;
}

/* Waits up to s seconds for cond (re-evaluated every 5 ms). */
#define WAIT_FOR(cond, s)                                                                          \
    do {                                                                                           \
        double until_ = mono() + (s);                                                              \
        while (!(cond) && mono() < until_)                                                         \
            sleep_s(5e-3);                                                                         \
    } while (0)

static void test_frames_committed(void **state)
{
    fx_t *f = *state;
    push(f, 3000);
    f->w = writer_start(f->st, f->e, NULL);
    assert_non_null(f->w);
    /* the store's count comes first, the writer's commit count just after */
    WAIT_FOR(stats(f).frames == 3000 && stats(f).commits >= 1, 2);
    writer_stats_t s = stats(f);
    assert_int_equal(s.frames, 3000);
    assert_int_equal(s.frames_lost, 0);
    assert_int_equal(s.frame_samples, FRAME_N_CHANNELS);
    assert_int_equal(s.state, WRITER_OK);
    assert_string_equal(writer_state_name(s.state), "ok");
    assert_true(s.commits >= 1);
    assert_int_equal(stored_samples(f->path, T0, T0 + 10), 3000);
    writer_event(f->w, T0 + 1, "startup", "from standstill");
    writer_stop(f->w); /* drains and commits */
    f->w = NULL;
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM events WHERE kind = 'startup'"), 1);
    writer_stop(NULL);
}

/* A synchronous request is on disk when it returns, long before the 200 ms
 * cadence; its rows and values all land in one transaction. */
static void test_sync_commit(void **state)
{
    fx_t *f = *state;
    f->w = writer_start(f->st, f->e, NULL);
    push(f, 100);
    sleep_s(0.25); /* past a cadence commit: the next one is 200 ms away */
    writer_audit_t rows[2] = {{"127.0.0.1", "ops", "epsilon", "1", "2"},
                              {"127.0.0.1", NULL, "damping_mode", "\"off\"", "\"constant\""}};
    writer_value_t vals[2] = {{"setpoints", "{\"epsilon\":2}"}, {"setpoints_version", "2"}};
    double dt[5];
    for (int k = 0; k < 5; k++) {
        push(f, 20);
        double t0 = mono();
        assert_int_equal(writer_commit_sync(f->w, T0 + k, rows, 2, vals, 2, 5), 0);
        dt[k] = mono() - t0;
        /* another connection sees it at once */
        assert_int_equal(sql_int(f->path, "SELECT count(*) FROM audit"), 2 * (k + 1));
    }
    int below = 0; /* most within a few ms, none near the 200 ms cadence (a busy disk aside) */
    for (int k = 0; k < 5; k++)
        below += dt[k] < 0.05;
    assert_true(below >= 3);
    char v[64];
    sql_text(f->path, "SELECT value FROM meta WHERE key = 'setpoints_version'", v, sizeof v);
    assert_string_equal(v, "2");
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM audit WHERE token IS NULL"), 5);
    assert_int_equal(stats(f).audits, 10);
    /* bad requests are refused whole, nothing queued */
    writer_audit_t bad = {"c", "t", NULL, "a", "b"};
    assert_int_equal(writer_commit_sync(f->w, T0, &bad, 1, NULL, 0, 1), TD_EINVAL);
    writer_value_t own = {"rate_hz", "5"};
    assert_int_equal(writer_commit_sync(f->w, T0, NULL, 0, &own, 1, 1), TD_EINVAL);
    assert_int_equal(writer_commit_sync(f->w, T0, NULL, 0, NULL, 0, 1), TD_EINVAL);
    assert_int_equal(writer_commit_sync(f->w, NAN, rows, 1, NULL, 0, 1), TD_EINVAL);
    assert_int_equal(writer_commit_sync(NULL, T0, rows, 1, NULL, 0, 1), TD_EINVAL);
    char big[WRITER_TEXT_MAX + 1];
    memset(big, 'x', sizeof big - 1);
    big[sizeof big - 1] = '\0';
    writer_audit_t toolong = {"c", "t", "f", big, "b"};
    assert_int_equal(writer_commit_sync(f->w, T0, &toolong, 1, NULL, 0, 1), TD_ETOOBIG);
    writer_audit_t many[WRITER_QUEUE_MAX + 1];
    for (int i = 0; i <= WRITER_QUEUE_MAX; i++)
        many[i] = rows[0];
    assert_int_equal(writer_commit_sync(f->w, T0, many, WRITER_QUEUE_MAX + 1, NULL, 0, 1),
                     TD_EBUSY);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM audit"), 10);
}

typedef struct {
    writer_t *w;
    int rc;
} req_arg_t;

static void *requester(void *arg)
{
    req_arg_t *a = arg;
    writer_audit_t row = {"127.0.0.1", "ops", "epsilon", "1", "2"};
    a->rc = writer_commit_sync(a->w, T0, &row, 1, NULL, 0, 10);
    return NULL;
}

/* Another connection holds the write lock: the writer's write fails after
 * the busy timeout (state "error"); meanwhile the queue fills, and a
 * synchronous request gets TD_EBUSY at once instead of being dropped; when
 * the lock goes the writer resumes by itself and writes every queued event. */
static void test_queue_full_and_lock(void **state)
{
    fx_t *f = *state;
    writer_config_t wc = {.retry_s = 0.1, .db_path = f->path};
    f->w = writer_start(f->st, f->e, &wc);
    push(f, 500);
    WAIT_FOR(stats(f).frames == 500, 2);
    sqlite3 *other;
    assert_int_equal(sqlite3_open(f->path, &other), SQLITE_OK);
    assert_int_equal(sqlite3_exec(other, "BEGIN IMMEDIATE", NULL, NULL, NULL), SQLITE_OK);
    /* a request in flight when the lock is taken: it fails with the write, not silently */
    req_arg_t a = {f->w, 1};
    pthread_t th;
    assert_int_equal(pthread_create(&th, NULL, requester, &a), 0);
    sleep_s(0.1);
    for (int i = 0; i < WRITER_QUEUE_MAX; i++)
        writer_event(f->w, T0 + 2, "test", "queued while the file is locked");
    writer_audit_t row = {"127.0.0.1", "ops", "epsilon", "1", "2"};
    double t0 = mono();
    assert_int_equal(writer_commit_sync(f->w, T0 + 2, &row, 1, NULL, 0, 5), TD_EBUSY);
    assert_true(mono() - t0 < 0.5); /* refused at once (the timeout is 5 s): the queue is full */
    assert_true(stats(f).events_dropped >= 1);
    push(f, 1500);
    pthread_join(th, NULL);
    /* failed with the write (TD_EIO), or refused by the full queue if it came late: never 0 */
    assert_true(a.rc == TD_EIO || a.rc == TD_EBUSY);
    WAIT_FOR(stats(f).state == WRITER_FAILING, 4);
    writer_stats_t s = stats(f);
    assert_int_equal(s.state, WRITER_FAILING);
    assert_string_equal(writer_state_name(s.state), "error");
    assert_non_null(strstr(s.last_error, "storage error"));
    assert_non_null(strstr(s.last_error, "locked"));
    assert_true(s.since > 1.6e9);
    assert_int_equal(writer_commit_sync(f->w, T0 + 3, &row, 1, NULL, 0, 5), TD_EIO);
    assert_int_equal(sqlite3_exec(other, "COMMIT", NULL, NULL, NULL), SQLITE_OK);
    sqlite3_close(other);
    WAIT_FOR(stats(f).state == WRITER_OK, 3);
    s = stats(f);
    assert_int_equal(s.state, WRITER_OK);
    assert_int_equal(s.failures, 1);
    assert_int_equal(writer_commit_sync(f->w, T0 + 4, &row, 1, NULL, 0, 5), 0);
    push(f, 500);
    writer_stop(f->w);
    f->w = NULL;
    long kept = sql_int(f->path, "SELECT count(*) FROM events WHERE kind = 'test'");
    assert_int_equal(kept + (long)s.events_dropped, WRITER_QUEUE_MAX);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM events WHERE kind = 'storage_failed'"),
                     1);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM events WHERE kind = 'storage_resumed'"),
                     1);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM audit"), 1);
}

/* A full disk: the file may not grow (its page limit), then another
 * connection frees pages, as deleting files frees a disk. The writer names
 * the condition, drops and counts the frames while it lasts, refuses
 * synchronous requests with TD_EFULL, resumes by itself, and records the
 * gap; the counters are exact: what was stored is in the file, the rest is
 * counted as lost, and the file has no sample inside the gap. */
static void test_disk_full(void **state)
{
    fx_t *f = *state;
    /* room to fill: a table of filler pages, then no page more */
    {
        sqlite3 *db;
        assert_int_equal(sqlite3_open(f->path, &db), SQLITE_OK);
        assert_int_equal(sqlite3_exec(db,
                                      "CREATE TABLE filler(x BLOB); WITH RECURSIVE n(i) AS "
                                      "(SELECT 1 UNION ALL SELECT i + 1 FROM n WHERE i < 200) "
                                      "INSERT INTO filler SELECT randomblob(8000) FROM n;",
                                      NULL, NULL, NULL),
                         SQLITE_OK);
        sqlite3_close(db);
    }
    char pages[32];
    snprintf(pages, sizeof pages, "%lld", sql_int(f->path, "PRAGMA page_count") + 30);
    assert_int_equal(store_set_max_pages(f->st, atoll(pages)), 0);
    writer_config_t wc = {.retry_s = 0.1, .db_path = f->path};
    f->w = writer_start(f->st, f->e, &wc);
    push(f, 1000); /* a second stored before the disk fills */
    WAIT_FOR(stats(f).frames == 1000, 2);
    assert_int_equal(stats(f).frames, 1000);
    double until = mono() + 10;
    while (stats(f).state == WRITER_OK && mono() < until) {
        push(f, 500);
        sleep_s(0.005);
    }
    writer_stats_t s = stats(f);
    assert_int_equal(s.state, WRITER_DISK_FULL);
    assert_string_equal(writer_state_name(s.state), "disk_full");
    assert_non_null(strstr(s.last_error, "disk full: "));
    assert_non_null(strstr(s.last_error, f->path));
    assert_non_null(strstr(s.last_error, "full"));
    writer_audit_t row = {"127.0.0.1", "ops", "epsilon", "1", "2"};
    assert_int_equal(writer_commit_sync(f->w, T0, &row, 1, NULL, 0, 5), TD_EFULL);
    push(f, 3000); /* lost: counted */
    WAIT_FOR(stats(f).lag == 0, 2);
    s = stats(f);
    /* a little room: a probe write fits, then a few frames; each stored stretch ends a
     * failure and the next write that does not fit begins another */
    {
        sqlite3 *db;
        assert_int_equal(sqlite3_open(f->path, &db), SQLITE_OK);
        sqlite3_busy_timeout(db, 2000);
        assert_int_equal(sqlite3_exec(db, "DELETE FROM filler WHERE rowid <= 6", NULL, NULL, NULL),
                         SQLITE_OK);
        sqlite3_close(db);
    }
    for (int i = 0; i < 40; i++) {
        push(f, 500);
        sleep_s(0.005);
    }
    until = mono() + 5; /* until the room is used up again */
    while (!(stats(f).state == WRITER_DISK_FULL && stats(f).lag == 0) && mono() < until) {
        push(f, 500);
        sleep_s(0.02);
    }
    assert_int_equal(stats(f).state, WRITER_DISK_FULL);
    /* space comes back */
    {
        sqlite3 *db;
        assert_int_equal(sqlite3_open(f->path, &db), SQLITE_OK);
        sqlite3_busy_timeout(db, 2000);
        assert_int_equal(sqlite3_exec(db, "DELETE FROM filler", NULL, NULL, NULL), SQLITE_OK);
        sqlite3_close(db);
    }
    until = mono() + 5;
    while (stats(f).state != WRITER_OK && mono() < until) {
        push(f, 50);
        sleep_s(0.005);
    }
    assert_int_equal(stats(f).state, WRITER_OK);
    push(f, 2000);
    assert_int_equal(writer_commit_sync(f->w, T0, &row, 1, NULL, 0, 5), 0);
    writer_stop(f->w);
    f->w = NULL;
    s = (writer_stats_t){0};
    /* exact counts: every frame pushed is stored or lost */
    store_stats_t ss;
    store_stats(f->st, &ss);
    long stored = stored_samples(f->path, T0, T0 + 3600);
    assert_int_equal(stored * FRAME_N_CHANNELS, ss.committed);
    /* each failure's gap: contiguous, every frame in it lost, none stored; together they
     * are every frame lost */
    sqlite3 *db;
    sqlite3_stmt *q;
    assert_int_equal(sqlite3_open_v2(f->path, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_prepare_v2(db,
                                        "SELECT message FROM events WHERE kind = "
                                        "'storage_resumed' ORDER BY id",
                                        -1, &q, NULL),
                     SQLITE_OK);
    long lost_total = 0, gaps = 0;
    while (sqlite3_step(q) == SQLITE_ROW) {
        const char *msg = (const char *)sqlite3_column_text(q, 0);
        assert_non_null(strstr(msg, "storage resumed after"));
        assert_non_null(strstr(msg, "of disk full"));
        unsigned long lost = 0, lost_samples = 0;
        double g0 = 0, g1 = 0;
        const char *p = strstr(msg, ": ");
        assert_non_null(p);
        assert_int_equal(
            sscanf(p, ": %lu frames (%lu samples) lost, stamped %lf", &lost, &lost_samples, &g0),
            3);
        p = strstr(msg, ") to ");
        assert_non_null(p);
        assert_int_equal(sscanf(p, ") to %lf", &g1), 1);
        assert_int_equal(lost_samples, lost * FRAME_N_CHANNELS);
        assert_true(g1 >= g0);
        assert_int_equal(stored_samples(f->path, g0, g1 + 1e-4), 0);
        assert_true(stored_samples(f->path, g0 - 0.01, g0) > 0);
        assert_true(stored_samples(f->path, g1 + 1e-4, g1 + 0.1) > 0);
        assert_int_equal((long)lost, (long)(llround((g1 - g0) * 1000)) + 1);
        lost_total += (long)lost;
        gaps++;
    }
    sqlite3_finalize(q);
    sqlite3_close(db);
    assert_true(gaps >= 1);
    assert_true(lost_total >= 3000);
    assert_int_equal(stored + lost_total, f->next);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM events WHERE kind = 'storage_failed'"),
                     gaps);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM audit"), 1);
}

/* A reader holding an old snapshot keeps the WAL from being checkpointed:
 * past wal_max_bytes the writer stops writing (counted, state "error"),
 * so the WAL stays bounded; once the reader is gone it resumes. */
static void test_wal_bounded(void **state)
{
    fx_t *f = *state;
    writer_config_t wc = {.retry_s = 0.1,
                          .wal_checkpoint_bytes = 1 << 20,
                          .wal_max_bytes = 6 << 20,
                          .db_path = f->path};
    f->w = writer_start(f->st, f->e, &wc);
    push(f, 1000);
    WAIT_FOR(stats(f).frames == 1000, 2);
    sqlite3 *rd;
    assert_int_equal(sqlite3_open_v2(f->path, &rd, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_exec(rd, "BEGIN; SELECT count(*) FROM raw;", NULL, NULL, NULL),
                     SQLITE_OK);
    double until = mono() + 30;
    long long wal_max = 0;
    while (stats(f).state == WRITER_OK && mono() < until) {
        push(f, 2000);
        sleep_s(0.01);
        long long wb = stats(f).wal_bytes;
        wal_max = wb > wal_max ? wb : wal_max;
    }
    writer_stats_t s = stats(f);
    assert_int_equal(s.state, WRITER_FAILING);
    assert_non_null(strstr(s.last_error, "WAL"));
    for (int i = 0; i < 20; i++) { /* while it lasts the WAL does not grow */
        push(f, 2000);
        sleep_s(0.01);
    }
    WAIT_FOR(stats(f).lag == 0, 2);
    s = stats(f);
    assert_true(s.wal_bytes <= (6 << 20) + (4 << 20));
    assert_true(s.frames_lost >= 20 * 2000);
    sqlite3_exec(rd, "COMMIT", NULL, NULL, NULL);
    sqlite3_close(rd);
    until = mono() + 5;
    while (stats(f).state != WRITER_OK && mono() < until) {
        push(f, 100);
        sleep_s(0.01);
    }
    s = stats(f);
    assert_int_equal(s.state, WRITER_OK);
    push(f, 2000);
    WAIT_FOR(stats(f).lag == 0, 2);
    sleep_s(0.3);
    assert_true(stats(f).wal_bytes < (6 << 20));
    writer_stop(f->w);
    f->w = NULL;
    store_stats_t ss;
    store_stats(f->st, &ss);
    assert_int_equal(stored_samples(f->path, T0, T0 + 3600) * FRAME_N_CHANNELS, ss.committed);
}

/* ---- ingest batches ---- */

/* The value of channel c at absolute ms slot g (a function of the slot, so
 * that a test can recompute what was stored). */
static double ivalue(int c, long long g)
{
    return 10.0 * c + sin((double)(g % 100000) * 1e-3 * (c + 1)) + (double)(g % 7) * 1e-3;
}

#define G0 (1700000040LL * 1000) /* T0 in ms slots */

/* Slots [from, to) of channels [c0, c1) in time order, channels interleaved. */
static store_sample_t *ibatch(int c0, int c1, long long from, long long to, size_t *n)
{
    *n = (size_t)((to - from) * (c1 - c0));
    store_sample_t *x = malloc(sizeof *x * (*n ? *n : 1));
    size_t k = 0;
    for (long long g = from; g < to; g++)
        for (int c = c0; c < c1; c++)
            x[k++] = (store_sample_t){(double)g / 1000.0, c, ivalue(c, g)};
    return x;
}

/* Channel c holds ivalue(c, g) at each slot of [from, to), nothing else there. */
static void expect_ingested(const char *path, int c, long long from, long long to)
{
    char why[256];
    store_reader_t *r = store_reader_open(path, why, sizeof why);
    if (!r)
        fail_msg("reader: %s", why);
    long max = (long)(to - from) + 16;
    double *t = malloc(sizeof *t * (size_t)max), *v = malloc(sizeof *v * (size_t)max);
    long n = store_raw(r, frame_channel_names[c], (double)from / 1000.0, (double)to / 1000.0, max,
                       t, v, why, sizeof why);
    if (n != to - from)
        fail_msg("channel %d: %ld samples in [%lld, %lld), want %lld", c, n, from, to, to - from);
    for (long i = 0; i < n; i++) {
        assert_int_equal(llround(t[i] * 1000), from + i);
        assert_true(v[i] == (double)(float)ivalue(c, from + i));
    }
    free(t);
    free(v);
    store_reader_close(r);
}

typedef struct {
    writer_t *w;
    int c0, c1;
    long long from;
    int batches;
    size_t per; /* slots per batch */
    int rc;
    char why[256];
    store_insert_result_t sum;
} ing_arg_t;

static void *ing_thread(void *arg)
{
    ing_arg_t *a = arg;
    for (int b = 0; b < a->batches && !a->rc; b++) {
        size_t n;
        long long from = a->from + (long long)b * (long long)a->per;
        store_sample_t *x = ibatch(a->c0, a->c1, from, from + (long long)a->per, &n);
        store_insert_result_t r;
        a->rc = writer_insert_sync(a->w, x, n, &r, 10, a->why, sizeof a->why);
        a->sum.stored += r.stored;
        a->sum.duplicates += r.duplicates;
        free(x);
    }
    return NULL;
}

/* Another connection holds the write lock: the writer's next write waits
 * for it (within the 2 s busy timeout), so batches pile up behind it. */
static sqlite3 *hold_lock(const char *path)
{
    sqlite3 *db;
    assert_int_equal(sqlite3_open(path, &db), SQLITE_OK);
    assert_int_equal(sqlite3_exec(db, "BEGIN IMMEDIATE", NULL, NULL, NULL), SQLITE_OK);
    return db;
}

static void release_lock(sqlite3 *db)
{
    assert_int_equal(sqlite3_exec(db, "COMMIT", NULL, NULL, NULL), SQLITE_OK);
    sqlite3_close(db);
}

/* Batches from four threads at once, each its own channels: every call
 * returns 0 once its batch is committed, and every sample is there. */
static void test_ingest_threads(void **state)
{
    fx_t *f = *state;
    f->w = writer_start(f->st, NULL, NULL);
    assert_non_null(f->w);
    ing_arg_t a[4];
    pthread_t th[4];
    for (int i = 0; i < 4; i++) {
        a[i] = (ing_arg_t){.w = f->w,
                           .c0 = 2 * i,
                           .c1 = 2 * i + 2,
                           .from = G0 + 5000 * i,
                           .batches = 25,
                           .per = 1000};
        assert_int_equal(pthread_create(&th[i], NULL, ing_thread, &a[i]), 0);
    }
    for (int i = 0; i < 4; i++) {
        pthread_join(th[i], NULL);
        if (a[i].rc)
            fail_msg("thread %d: %s (%s)", i, td_err_name(a[i].rc), a[i].why);
        assert_int_equal(a[i].sum.stored, 25 * 1000 * 2);
        /* committed when it returned: another connection sees it (checked at the end too) */
    }
    writer_stats_t s = stats(f);
    assert_int_equal(s.ingest.batches, 100);
    assert_int_equal(s.ingest.accepted, 200000);
    assert_int_equal(s.ingest.stored, 200000);
    assert_int_equal(s.ingest.queued_batches, 0);
    assert_int_equal(s.ingest.queued_samples + s.ingest.queued_bytes, 0);
    assert_true(s.ingest.commits >= 1 && s.ingest.commits <= 100);
    assert_true(s.ingest.last_commit_s > 0 && s.ingest.last_commit_t > 1.6e9);
    for (int i = 0; i < 4; i++)
        for (int c = 2 * i; c < 2 * i + 2; c++)
            expect_ingested(f->path, c, G0 + 5000 * i, G0 + 5000 * i + 25000);
    /* the bad calls */
    char why[256];
    store_insert_result_t r;
    assert_int_equal(writer_insert_sync(NULL, NULL, 1, &r, 1, why, sizeof why), TD_EINVAL);
    assert_int_equal(writer_insert_sync(f->w, NULL, 1, &r, 1, why, sizeof why), TD_EINVAL);
    assert_int_equal(writer_insert_sync(f->w, NULL, 0, &r, 1, why, sizeof why), 0);
    assert_int_equal(writer_insert_async(f->w, NULL, 3), TD_EINVAL);
    assert_int_equal(writer_insert_async(NULL, NULL, 0), TD_EINVAL);
}

/* Group commit: while the writer waits for the file's lock with one batch,
 * eight more arrive; once the lock goes they are committed together. */
static void test_group_commit(void **state)
{
    fx_t *f = *state;
    f->w = writer_start(f->st, NULL, NULL);
    size_t n;
    store_sample_t *x = ibatch(0, 1, G0, G0 + 10, &n);
    assert_int_equal(writer_insert_sync(f->w, x, n, NULL, 5, NULL, 0), 0); /* warmed up */
    free(x);
    unsigned long c0 = stats(f).ingest.commits;
    sqlite3 *lock = hold_lock(f->path);
    ing_arg_t a[9];
    pthread_t th[9];
    for (int i = 0; i < 9; i++) {
        a[i] = (ing_arg_t){
            .w = f->w, .c0 = i, .c1 = i + 1, .from = G0 + 1000, .batches = 1, .per = 2000};
        assert_int_equal(pthread_create(&th[i], NULL, ing_thread, &a[i]), 0);
        if (i == 0)
            WAIT_FOR(stats(f).ingest.queued_batches == 1 && stats(f).ingest.commits == c0, 1);
        sleep_s(0.02); /* the first is taken (and waits for the lock) before the others come */
    }
    WAIT_FOR(stats(f).ingest.queued_batches == 9, 2);
    assert_int_equal(stats(f).ingest.queued_batches, 9);
    assert_int_equal(stats(f).ingest.queued_samples, 9 * 2000);
    sleep_s(0.2);
    release_lock(lock);
    for (int i = 0; i < 9; i++) {
        pthread_join(th[i], NULL);
        assert_int_equal(a[i].rc, 0);
    }
    writer_stats_t s = stats(f);
    assert_true(s.ingest.commits - c0 <= 2); /* the first batch's commit, then one for eight */
    assert_int_equal(s.ingest.batches, 10);
    for (int i = 0; i < 9; i++)
        expect_ingested(f->path, i, G0 + 1000, G0 + 3000);
}

/* Back-pressure: a queue over its limit refuses at once (TD_EBUSY, never a
 * silent drop), a batch larger than the whole queue is TD_ETOOBIG, and a
 * batch the writer does not take within the caller's timeout goes untouched. */
static void test_ingest_backpressure(void **state)
{
    fx_t *f = *state;
    writer_config_t wc = {.ingest_samples = 1000, .db_path = f->path};
    f->w = writer_start(f->st, NULL, &wc);
    sqlite3 *lock = hold_lock(f->path);
    ing_arg_t a = {.w = f->w, .c0 = 0, .c1 = 1, .from = G0, .batches = 1, .per = 600};
    pthread_t th;
    assert_int_equal(pthread_create(&th, NULL, ing_thread, &a), 0);
    WAIT_FOR(stats(f).ingest.queued_batches == 1, 1);
    sleep_s(0.05);
    size_t n;
    store_sample_t *x = ibatch(1, 2, G0, G0 + 600, &n);
    char why[256];
    double t0 = mono();
    assert_int_equal(writer_insert_sync(f->w, x, n, NULL, 5, why, sizeof why), TD_EBUSY);
    assert_true(mono() - t0 < 0.5); /* at once, not after the timeout */
    assert_non_null(strstr(why, "the ingest queue holds 600 samples in 1 batches (limit 1000)"));
    assert_int_equal(writer_insert_async(f->w, x, n), TD_EBUSY);
    store_sample_t *big = ibatch(2, 3, G0, G0 + 1001, &n);
    assert_int_equal(writer_insert_sync(f->w, big, n, NULL, 5, why, sizeof why), TD_ETOOBIG);
    assert_non_null(strstr(why, "larger than the ingest queue"));
    free(big);
    /* a small one fits beside, but the writer is stuck on the first: it times out */
    store_sample_t *small = ibatch(3, 4, G0, G0 + 100, &n);
    t0 = mono();
    assert_int_equal(writer_insert_sync(f->w, small, n, NULL, 0.2, why, sizeof why), TD_EBUSY);
    assert_true(mono() - t0 >= 0.19);
    assert_non_null(strstr(why, "did not take the batch within 0.2 s"));
    release_lock(lock);
    pthread_join(th, NULL);
    assert_int_equal(a.rc, 0);
    writer_stats_t s = stats(f);
    assert_int_equal(s.ingest.batches_busy, 3);
    assert_int_equal(s.ingest.busy, 600 + 600 + 100);
    assert_int_equal(s.ingest.batches_refused, 1);
    assert_int_equal(s.ingest.queued_batches, 0);
    assert_int_equal(writer_insert_sync(f->w, x, 600, NULL, 5, why, sizeof why), 0);
    writer_stop(f->w);
    f->w = NULL;
    assert_int_equal(stored_samples(f->path, T0 - 1, T0 + 10), 600);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM raw WHERE channel = 3"), 0);
    expect_ingested(f->path, 1, G0, G0 + 600);
    free(x);
    free(small);
}

/* A batch that conflicts with committed samples is refused with its why and
 * changes nothing; the good batches committed with it are stored. */
static void test_ingest_conflict(void **state)
{
    fx_t *f = *state;
    f->w = writer_start(f->st, NULL, NULL);
    size_t n;
    store_sample_t *x = ibatch(0, 2, G0, G0 + 1000, &n);
    assert_int_equal(writer_insert_sync(f->w, x, n, NULL, 5, NULL, 0), 0);
    free(x);
    sqlite3 *lock = hold_lock(f->path);
    ing_arg_t a[3] = {{.w = f->w, .c0 = 2, .c1 = 3, .from = G0, .batches = 1, .per = 500},
                      {.w = f->w, .c0 = 0, .c1 = 2, .from = G0 + 1000, .batches = 1, .per = 500},
                      {.w = f->w, .c0 = 3, .c1 = 4, .from = G0, .batches = 1, .per = 500}};
    pthread_t th[3];
    assert_int_equal(pthread_create(&th[0], NULL, ing_thread, &a[0]), 0);
    WAIT_FOR(stats(f).ingest.queued_batches == 1, 1);
    sleep_s(0.05);
    /* the conflicting one: new samples of channel 1, and one slot of channel 0 changed */
    x = ibatch(0, 2, G0 + 1000, G0 + 1500, &n);
    x[n - 1] = (store_sample_t){(double)(G0 + 400) / 1000.0, 0, 99.5};
    assert_int_equal(pthread_create(&th[1], NULL, ing_thread, &a[2]), 0);
    WAIT_FOR(stats(f).ingest.queued_batches == 2, 1);
    sleep_s(0.05);
    release_lock(lock);
    char why[256];
    assert_int_equal(writer_insert_sync(f->w, x, n, NULL, 5, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "samples[999]: channel motor_speed_rpm at t 1700000040.400000"));
    assert_non_null(strstr(why, "99.5 differs from the stored"));
    pthread_join(th[0], NULL);
    pthread_join(th[1], NULL);
    assert_int_equal(a[0].rc, 0);
    assert_int_equal(a[2].rc, 0);
    writer_stats_t s = stats(f);
    assert_int_equal(s.ingest.batches_refused, 1);
    assert_int_equal(s.ingest.refused, 1000);
    assert_int_equal(s.state, WRITER_OK);
    expect_ingested(f->path, 0, G0, G0 + 1000); /* nothing of the refused batch */
    expect_ingested(f->path, 1, G0, G0 + 1000);
    expect_ingested(f->path, 2, G0, G0 + 500);
    expect_ingested(f->path, 3, G0, G0 + 500);
    /* the same batch without the bad sample is taken */
    assert_int_equal(writer_insert_sync(f->w, x, n - 1, NULL, 5, why, sizeof why), 0);
    free(x);
}

/* Asynchronous batches (UDP, MQTT): queued copies (the caller's buffer may
 * go at once), committed within the cadence; one the store refuses is
 * counted and changes nothing; writer_stop commits what is queued. */
static void test_ingest_async(void **state)
{
    fx_t *f = *state;
    f->w = writer_start(f->st, NULL, NULL);
    for (int b = 0; b < 20; b++) {
        size_t n;
        store_sample_t *x = ibatch(0, 3, G0 + 100 * b, G0 + 100 * (b + 1), &n);
        assert_int_equal(writer_insert_async(f->w, x, n), 0);
        memset(x, 0xff, sizeof *x * n); /* copied: the caller's buffer is its own again */
        free(x);
    }
    WAIT_FOR(stats(f).ingest.batches == 20, 2); /* within the 200 ms cadence */
    writer_stats_t s = stats(f);
    assert_int_equal(s.ingest.batches, 20);
    assert_int_equal(s.ingest.stored, 6000);
    expect_ingested(f->path, 1, G0, G0 + 2000);
    size_t n;
    store_sample_t *x = ibatch(0, 3, G0 + 1900, G0 + 2100, &n); /* half duplicates */
    x[0].v += 1;                                                /* and one conflict */
    assert_int_equal(writer_insert_async(f->w, x, n), 0);
    free(x);
    WAIT_FOR(stats(f).ingest.batches_refused == 1, 2);
    s = stats(f);
    assert_int_equal(s.ingest.batches_refused, 1);
    assert_int_equal(s.ingest.refused, 600);
    assert_int_equal(s.ingest.batches, 20);
    x = ibatch(3, 4, G0, G0 + 700, &n);
    assert_int_equal(writer_insert_async(f->w, x, n), 0);
    free(x);
    writer_stop(f->w); /* commits what is queued */
    f->w = NULL;
    expect_ingested(f->path, 0, G0, G0 + 2000); /* nothing of the refused batch */
    expect_ingested(f->path, 3, G0, G0 + 700);
}

/* Rig mode: from the engine's frames only the command is stored (at the
 * frames' stamps), through store_insert, beside the ingested channels; a
 * frame whose slot holds another value is refused and counted, alone. */
static void test_rig_frames(void **state)
{
    fx_t *f = *state;
    writer_config_t wc = {.rig = true, .db_path = f->path};
    f->w = writer_start(f->st, f->e, &wc);
    push(f, 2500);
    size_t n;
    store_sample_t *x = ibatch(0, 8, G0, G0 + 2500, &n); /* the rig's channels, same times */
    assert_int_equal(writer_insert_sync(f->w, x, n, NULL, 5, NULL, 0), 0);
    free(x);
    WAIT_FOR(stats(f).frames == 2500, 2);
    writer_stats_t s = stats(f);
    assert_int_equal(s.frames, 2500);
    assert_int_equal(s.frame_samples, 1);
    assert_int_equal(s.frames_lost + s.frames_pending, 0);
    const int cmd = FRAME_CH_damping_cmd_Nspm;
    char sql[160];
    snprintf(sql, sizeof sql, "SELECT count(*) FROM raw WHERE channel NOT IN (%d) AND channel >= 8",
             cmd);
    assert_int_equal(sql_int(f->path, sql), 0); /* no other frame channel */
    for (int c = 0; c < 8; c++)
        expect_ingested(f->path, c, G0, G0 + 2500);
    char why[256];
    store_reader_t *r = store_reader_open(f->path, why, sizeof why);
    double t[3000], v[3000];
    assert_int_equal(
        store_raw(r, frame_channel_names[cmd], T0, T0 + 10, 3000, t, v, why, sizeof why), 2500);
    for (int i = 0; i < 2500; i++) {
        assert_true(fabs(t[i] - (T0 + i / 1000.0)) < 1e-6);
        assert_true(v[i] == (double)(float)(100 * cmd + sin(i * 1e-2 * (cmd + 1))));
    }
    store_reader_close(r);
    /* frames again over the same stamps: the same values are duplicates (kept), others refused */
    f->next = 2000;
    push(f, 1000);
    WAIT_FOR(stats(f).frames == 3500, 2);
    s = stats(f);
    assert_int_equal(s.frames, 3500);
    assert_int_equal(s.frames_lost, 0);
    frame_t fr = {.t = T0 + 0.1};
    fr.v[cmd] = 1;
    assert_true(ring_push(engine_ring(f->e), &fr));
    WAIT_FOR(stats(f).frames_lost == 1, 2);
    assert_int_equal(stats(f).frames_lost, 1);
    assert_int_equal(stats(f).state, WRITER_OK);
}

/* A full disk: synchronous batches get TD_EFULL naming it and store
 * nothing, asynchronous ones are refused and counted while it lasts; when
 * space comes back batches are stored again, none of the refused ones. */
static void test_ingest_disk_full(void **state)
{
    fx_t *f = *state;
    writer_config_t wc = {.retry_s = 0.05, .db_path = f->path};
    f->w = writer_start(f->st, NULL, &wc);
    size_t n;
    store_sample_t *x = ibatch(0, 4, G0, G0 + 1000, &n);
    assert_int_equal(writer_insert_sync(f->w, x, n, NULL, 5, NULL, 0), 0);
    free(x);
    assert_int_equal(store_set_max_pages(f->st, sql_int(f->path, "PRAGMA page_count") + 3), 0);
    int rc = 0;
    long long from = G0 + 1000, ok_to = from;
    char why[256];
    for (int b = 0; b < 200 && rc == 0; b++, from += 1000) {
        x = ibatch(0, 4, from, from + 1000, &n);
        rc = writer_insert_sync(f->w, x, n, NULL, 5, why, sizeof why);
        free(x);
        if (rc == 0)
            ok_to = from + 1000;
    }
    assert_int_equal(rc, TD_EFULL);
    assert_non_null(strstr(why, "disk full: "));
    assert_non_null(strstr(why, "nothing of the batch was stored"));
    x = ibatch(0, 4, from, from + 1000, &n);
    assert_int_equal(writer_insert_sync(f->w, x, n, NULL, 5, why, sizeof why), TD_EFULL);
    assert_int_equal(writer_insert_async(f->w, x, n), TD_EFULL);
    free(x);
    writer_stats_t s = stats(f);
    assert_int_equal(s.state, WRITER_DISK_FULL);
    assert_true(s.ingest.batches_failed >= 3);
    assert_int_equal(store_set_max_pages(f->st, 1 << 30), 0);
    WAIT_FOR(stats(f).state == WRITER_OK, 3);
    assert_int_equal(stats(f).state, WRITER_OK);
    x = ibatch(0, 4, ok_to, ok_to + 1000, &n);
    assert_int_equal(writer_insert_sync(f->w, x, n, NULL, 5, why, sizeof why), 0);
    assert_int_equal(writer_insert_async(f->w, x, n), 0); /* again: duplicates */
    free(x);
    writer_stop(f->w);
    f->w = NULL;
    for (int c = 0; c < 4; c++)
        expect_ingested(f->path, c, G0, ok_to + 1000);
}

static char self_path[512];

/* test_ingest_kill9's child (this program run as "test_writer ingest-child
 * PATH"): a writer thread, batches from the main thread, each acknowledged
 * on fd 3 once writer_insert_sync returned 0, until killed. */
static int ingest_child(const char *path)
{
    store_config_t sc = {.path = path,
                         .n_channels = FRAME_N_CHANNELS,
                         .channels = frame_channel_names,
                         .units = frame_channel_units,
                         .rate_hz = 1000};
    char why[512];
    store_t *st = store_open(&sc, NULL, why, sizeof why);
    writer_config_t wc = {.ingest_nosync = true, .db_path = path};
    writer_t *w = st ? writer_start(st, NULL, &wc) : NULL;
    for (long b = 0; w; b++) {
        size_t n;
        store_sample_t *x = ibatch(0, 3, G0 + 500 * b, G0 + 500 * (b + 1), &n);
        if (writer_insert_sync(w, x, n, NULL, 10, NULL, 0))
            return 2;
        free(x);
        if (write(3, &b, sizeof b) != (ssize_t)sizeof b)
            return 1;
    }
    return 3;
}

/* kill -9 of a daemon-like process (a writer thread, batches from the
 * caller's thread, commits not fsync'ed: the weaker setting): after the
 * restart every batch whose writer_insert_sync returned 0 is in the file. */
static void test_ingest_kill9(void **state)
{
    fx_t *f = *state;
    store_close(f->st, true); /* the child opens the file itself */
    f->st = NULL;
    int acks[2];
    assert_int_equal(pipe(acks), 0);
    fflush(NULL);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) { /* a fresh process (this one has threads: the engine's builder) */
        if (dup2(acks[1], 3) < 0)
            _exit(1);
        execl(self_path, self_path, "ingest-child", f->path, (char *)NULL);
        _exit(4);
    }
    close(acks[1]);
    long last = -1, b;
    double until = mono() + 10;
    while (last < 80 && mono() < until) {
        assert_int_equal(read(acks[0], &b, sizeof b), (ssize_t)sizeof b);
        last = b;
    }
    kill(pid, SIGKILL);
    while (read(acks[0], &b, sizeof b) == (ssize_t)sizeof b)
        last = b;
    close(acks[0]);
    int status;
    assert_int_equal(waitpid(pid, &status, 0), pid);
    assert_true(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL);
    assert_true(last >= 80);
    bool crashed = false;
    char why[512];
    store_config_t sc = {.path = f->path,
                         .n_channels = FRAME_N_CHANNELS,
                         .channels = frame_channel_names,
                         .units = frame_channel_units,
                         .rate_hz = 1000};
    f->st = store_open(&sc, &crashed, why, sizeof why);
    assert_non_null(f->st);
    assert_true(crashed);
    for (int c = 0; c < 3; c++) { /* every acknowledged slot (maybe more after them) */
        store_reader_t *r = store_reader_open(f->path, why, sizeof why);
        long max = 500 * (last + 1);
        double *t = malloc(sizeof *t * (size_t)max), *v = malloc(sizeof *v * (size_t)max);
        assert_int_equal(
            store_raw(r, frame_channel_names[c], T0, T0 + max / 1000.0, max, t, v, why, sizeof why),
            max);
        for (long i = 0; i < max; i++) {
            assert_int_equal(llround(t[i] * 1000), G0 + i);
            assert_true(v[i] == (double)(float)ivalue(c, G0 + i));
        }
        free(t);
        free(v);
        store_reader_close(r);
    }
}

static writer_cm_row_t cm_row(const char *series, double t, double v)
{
    writer_cm_row_t r = {.t = t, .v = v};
    snprintf(r.series, sizeof r.series, "%s", series);
    snprintf(r.unit, sizeof r.unit, "1");
    return r;
}

/* Condition-monitoring rows: committed within a commit's cadence, NaN as
 * NULL; bad rows refused whole; a full queue refuses and counts; rows queued
 * while the disk is full are kept and land once it has room. */
static void test_cm_rows(void **state)
{
    fx_t *f = *state;
    writer_config_t wc = {.retry_s = 0.05, .db_path = f->path};
    f->w = writer_start(f->st, NULL, &wc);
    writer_cm_row_t rows[3] = {cm_row("fatigue.a.damage", T0, 1e-6),
                               cm_row("fatigue.a.damage", T0 + 10, 2e-6),
                               cm_row("fatigue.a.damage_rate_per_h", T0 + 10, NAN)};
    assert_int_equal(writer_cm(f->w, rows, 3), 0);
    WAIT_FOR(stats(f).cm_rows == 3, 2);
    assert_int_equal(stats(f).cm_rows, 3);
    assert_int_equal(stats(f).cm_queued, 0);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM cm_series"), 3);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM cm_series WHERE value IS NULL"), 1);
    writer_cm_row_t bad[2] = {cm_row("ok", T0 + 20, 1), cm_row("not ok", T0 + 20, 1)};
    assert_int_equal(writer_cm(f->w, bad, 2), TD_EINVAL);
    bad[1] = cm_row("ok2", NAN, 1);
    assert_int_equal(writer_cm(f->w, bad, 2), TD_EINVAL);
    bad[1] = cm_row("ok2", T0, INFINITY);
    assert_int_equal(writer_cm(f->w, bad, 2), TD_EINVAL);
    assert_int_equal(writer_cm(NULL, bad, 1), TD_EINVAL);
    assert_int_equal(writer_cm(f->w, NULL, 1), TD_EINVAL);
    assert_int_equal(writer_cm(f->w, NULL, 0), 0);
    writer_cm_row_t *many = calloc(WRITER_CM_MAX + 1, sizeof *many);
    for (int i = 0; i <= WRITER_CM_MAX; i++)
        many[i] = cm_row("many", T0 + i, i);
    assert_int_equal(writer_cm(f->w, many, WRITER_CM_MAX + 1), TD_EBUSY);
    assert_int_equal(stats(f).cm_dropped, WRITER_CM_MAX + 1);
    /* the disk fills: rows wait, then land */
    assert_int_equal(store_set_max_pages(f->st, sql_int(f->path, "PRAGMA page_count")), 0);
    assert_int_equal(writer_cm(f->w, many, 2000), 0);
    WAIT_FOR(stats(f).state == WRITER_DISK_FULL, 5);
    assert_int_equal(stats(f).state, WRITER_DISK_FULL);
    assert_int_equal(stats(f).cm_rows, 3);
    assert_int_equal(stats(f).cm_queued, 2000);
    assert_int_equal(store_set_max_pages(f->st, 1 << 30), 0); /* as test_ingest_disk_full */
    WAIT_FOR(stats(f).cm_rows == 2003, 5);
    assert_int_equal(stats(f).cm_rows, 2003);
    assert_int_equal(stats(f).state, WRITER_OK);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM cm_series"), 2003);
    assert_int_equal(sql_int(f->path, "SELECT max(value) FROM cm_series"), 1999);
    free(many);
}

int main(int argc, char **argv)
{
    if (argc == 3 && !strcmp(argv[1], "ingest-child"))
        return ingest_child(argv[2]);
    ssize_t len = readlink("/proc/self/exe", self_path, sizeof self_path - 1);
    if (len <= 0)
        return 1;
    self_path[len] = '\0';
#define T(fn) cmocka_unit_test_setup_teardown(fn, setup, teardown)
    const struct CMUnitTest tests[] = {
        T(test_frames_committed), T(test_sync_commit),         T(test_queue_full_and_lock),
        T(test_disk_full),        T(test_wal_bounded),         T(test_ingest_threads),
        T(test_group_commit),     T(test_ingest_backpressure), T(test_ingest_conflict),
        T(test_ingest_async),     T(test_rig_frames),          T(test_ingest_disk_full),
        T(test_ingest_kill9),     T(test_cm_rows),
    };
#undef T
    return cmocka_run_group_tests(tests, NULL, NULL);
}
