/* The storage writer thread (daemon/writer.h): frames from the ring into
 * the store, synchronous requests committed durably within milliseconds and
 * refused (never dropped) when the queue is full, and the failures of a
 * machine on purpose: a full disk (the file's page limit, space coming back
 * when another connection frees pages), a lock held by another connection,
 * a WAL that a reader keeps from being checkpointed. The frames are pushed
 * into the ring by the test, in the engine's place. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <math.h>
#include <pthread.h>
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

static void remove_db(const char *path)
{
    const char *ext[] = {"", "-wal", "-shm", ".lock"};
    for (int i = 0; i < 4; i++) {
        char p[96];
        snprintf(p, sizeof p, "%s%s", path, ext[i]);
        unlink(p);
    }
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
    snprintf(f->path, sizeof f->path, "/tmp/test_writer_XXXXXX");
    int fd = mkstemp(f->path);
    if (fd < 0)
        return -1;
    close(fd);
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
    remove_db(f->path);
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
    WAIT_FOR(stats(f).frames == 3000, 2);
    writer_stats_t s = stats(f);
    assert_int_equal(s.frames, 3000);
    assert_int_equal(s.frames_lost, 0);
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

int main(void)
{
#define T(fn) cmocka_unit_test_setup_teardown(fn, setup, teardown)
    const struct CMUnitTest tests[] = {
        T(test_frames_committed), T(test_sync_commit), T(test_queue_full_and_lock),
        T(test_disk_full),        T(test_wal_bounded),
    };
#undef T
    return cmocka_run_group_tests(tests, NULL, NULL);
}
