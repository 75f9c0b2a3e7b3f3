/* Time-series store (storage/store.h): schema and crash marker, exact round
 * trip of the chunk codec, rollup tiers against the raw samples, history
 * tiers and buckets, retention and file size, audit/events JSON, bad inputs,
 * a reader beside the writer (WAL), and failures on purpose (full disk,
 * corrupt chunk). Every database is a mkstemp file under /tmp, removed after. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>
#include <cjson/cJSON.h>
#include <sqlite3.h>

#include "common/err.h"
#include "storage/store.h"
#include "tests/unit/tmpdb.h"

#define T0   1700000040.0 /* a whole minute */
#define RATE 1000.0
#define NCH  3

static const char *const names[NCH] = {"speed_rpm", "torque_Nm", "noise"};
static const char *const units[NCH] = {"rpm", "N m", "1"};

typedef struct {
    char path[64];
} fx_t;

static int setup(void **state)
{
    fx_t *f = calloc(1, sizeof *f);
    if (tmpdb_make(f->path, sizeof f->path, "test_store") != 0)
        return -1; /* an empty file: SQLite makes it a new database */
    *state = f;
    return 0;
}

static int teardown(void **state)
{
    fx_t *f = *state;
    tmpdb_remove(f->path);
    free(f);
    return 0;
}

static store_config_t config(const char *path)
{
    return (store_config_t){.path = path,
                            .n_channels = NCH,
                            .channels = names,
                            .units = units,
                            .rate_hz = RATE,
                            .retention_raw_s = 86400,
                            .retention_1s_s = 30 * 86400.0,
                            .retention_1m_s = 730 * 86400.0};
}

static store_t *open_ok(const store_config_t *cfg, bool *crashed)
{
    char why[256] = "";
    bool c = true;
    store_t *s = store_open(cfg, &c, why, sizeof why);
    if (!s)
        fail_msg("store_open: %s", why);
    if (crashed)
        *crashed = c;
    return s;
}

static uint64_t rng = 0x9e3779b97f4a7c15ull;
static uint32_t rnd32(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return (uint32_t)(rng >> 16);
}

/* A random finite float: any bit pattern but NaN and infinity. */
static float rnd_float(void)
{
    for (;;) {
        uint32_t b = rnd32();
        float f;
        memcpy(&f, &b, sizeof f);
        if (isfinite(f))
            return f;
    }
}

/* Sample i of channel c: smooth, smooth with a zero crossing, and noise
 * (deterministic, so a test can recompute what it wrote). */
static double value(int c, long i)
{
    double t = i / RATE;
    switch (c) {
    case 0:
        return 1465 + 3 * sin(2 * M_PI * 4.883 * t);
    case 1:
        return 143 + 420 * sin(2 * M_PI * 4.883 * t) + 35 * sin(2 * M_PI * 51.42 * t);
    default: {
        uint64_t x = (uint64_t)i * 0x9e3779b97f4a7c15ull;
        x ^= x >> 29;
        return (double)(x % 20001) / 100.0 - 100.0;
    }
    }
}

/* Appends samples [from, to) of the test signals at T0 + i / RATE,
 * committing every commit_every samples (0: never). */
static void write_range(store_t *s, long from, long to, long commit_every)
{
    double v[NCH];
    for (long i = from; i < to; i++) {
        for (int c = 0; c < NCH; c++)
            v[c] = value(c, i);
        assert_int_equal(store_append(s, T0 + i / RATE, v), 0);
        if (commit_every && (i + 1) % commit_every == 0)
            assert_int_equal(store_commit(s), 0);
    }
}

static store_reader_t *reader_ok(const char *path)
{
    char why[256] = "";
    store_reader_t *r = store_reader_open(path, why, sizeof why);
    if (!r)
        fail_msg("store_reader_open: %s", why);
    return r;
}

/* All raw samples of channel c in [from, to); *n their number. Caller frees. */
static double *raw_all(store_reader_t *r, const char *ch, double from, double to, long *n,
                       double **t_out)
{
    long max = (long)((to - from) * RATE) + 16;
    double *t = malloc(sizeof *t * (size_t)max), *v = malloc(sizeof *v * (size_t)max);
    char why[256] = "";
    *n = store_raw(r, ch, from, to, max, t, v, why, sizeof why);
    if (*n < 0)
        fail_msg("store_raw: %s", why);
    if (t_out)
        *t_out = t;
    else
        free(t);
    return v;
}

/* One SQL value of the file, read beside the store with its own connection. */
static long long sql_int(const char *path, const char *sql)
{
    sqlite3 *db;
    sqlite3_stmt *st;
    long long v = -1;
    assert_int_equal(sqlite3_open_v2(path, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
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
    assert_int_equal(sqlite3_prepare_v2(db, sql, -1, &st, NULL), SQLITE_OK);
    if (sqlite3_step(st) == SQLITE_ROW && sqlite3_column_text(st, 0))
        snprintf(out, len, "%s", (const char *)sqlite3_column_text(st, 0));
    sqlite3_finalize(st);
    sqlite3_close(db);
}

static void sql_exec(const char *path, const char *sql)
{
    sqlite3 *db;
    assert_int_equal(sqlite3_open(path, &db), SQLITE_OK);
    sqlite3_busy_timeout(db, 2000);
    assert_int_equal(sqlite3_exec(db, sql, NULL, NULL, NULL), SQLITE_OK);
    sqlite3_close(db);
}

/* Statistics of v[n] as the store's buckets define them. */
static store_bucket_t stats_of(const double *v, long n)
{
    store_bucket_t b = {0, 0, INFINITY, -INFINITY, 0, 0};
    for (long i = 0; i < n; i++) {
        b.count++;
        b.min = fmin(b.min, v[i]);
        b.max = fmax(b.max, v[i]);
        b.mean += v[i];
        b.rms += v[i] * v[i];
    }
    if (n) {
        b.mean /= (double)n;
        b.rms = sqrt(b.rms / (double)n);
    }
    return b;
}

static void assert_close(double a, double b, double rel)
{
    if (!(fabs(a - b) <= rel * fmax(fabs(a), fabs(b)) + 1e-300))
        fail_msg("%.17g != %.17g (rel %.3g)", a, b, rel);
}

static void assert_bucket_eq(const store_bucket_t *got, const store_bucket_t *want)
{
    assert_int_equal(got->count, want->count);
    assert_true(got->min == want->min);
    assert_true(got->max == want->max);
    assert_close(got->mean, want->mean, 1e-12);
    assert_close(got->rms, want->rms, 1e-12);
}

/* ---- schema, marker ---- */

static void test_create_reopen(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    bool crashed = true;
    store_t *s = open_ok(&cfg, &crashed);
    assert_false(crashed); /* a new file */
    char v[256];
    sql_text(f->path, "PRAGMA journal_mode", v, sizeof v);
    assert_string_equal(v, "wal");
    assert_int_equal(sql_int(f->path, "PRAGMA auto_vacuum"), 2); /* incremental */
    assert_int_equal(sql_int(f->path, "PRAGMA page_size"), 16384);
    sql_text(f->path, "SELECT value FROM meta WHERE key = 'clean_shutdown'", v, sizeof v);
    assert_string_equal(v, "0"); /* open: not clean until closed */
    sql_text(f->path, "SELECT value FROM meta WHERE key = 'channels'", v, sizeof v);
    assert_string_equal(v, "speed_rpm,torque_Nm,noise");
    sql_text(f->path, "SELECT value FROM meta WHERE key = 'schema_version'", v, sizeof v);
    assert_string_equal(v, "3");
    sql_text(f->path, "SELECT value FROM meta WHERE key = 'rate_hz'", v, sizeof v);
    assert_string_equal(v, "1000");
    sql_text(f->path, "SELECT unit FROM channels WHERE name = 'torque_Nm'", v, sizeof v);
    assert_string_equal(v, "N m");
    assert_true(sql_int(f->path, "SELECT count(*) FROM sqlite_master WHERE type = 'table' AND "
                                 "name IN ('meta', 'channels', 'raw', 'rollup_1s', 'rollup_1m', "
                                 "'audit', 'events')") == 7);
    write_range(s, 0, 2500, 250);
    store_close(s, true);
    sql_text(f->path, "SELECT value FROM meta WHERE key = 'clean_shutdown'", v, sizeof v);
    assert_string_equal(v, "1");
    sql_text(f->path, "SELECT value FROM meta WHERE key = 'closed_at'", v, sizeof v);
    assert_true(atof(v) > 1.6e9);
    s = open_ok(&cfg, &crashed);
    assert_false(crashed);
    write_range(s, 2500, 3000, 0); /* appends continue after the stored data */
    store_close(s, true);
    store_reader_t *r = reader_ok(f->path);
    long n;
    double *x = raw_all(r, names[0], T0, T0 + 10, &n, NULL);
    assert_int_equal(n, 3000);
    free(x);
    store_reader_close(r);
    store_close(NULL, true); /* accepted */
    store_reader_close(NULL);
}

/* A schema-1 file (rollup_1s keyed time first) is upgraded in place at open:
 * same rows, key channel first, version 3 (through 2); readers read it before and after. */
static void test_upgrade_v1(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    bool crashed;
    store_t *s = open_ok(&cfg, &crashed);
    write_range(s, 0, 5000, 250);
    store_close(s, true);
    long rows = sql_int(f->path, "SELECT count(*) FROM rollup_1s");
    double sum = 0;
    {
        char v[64];
        sql_text(f->path, "SELECT sum(sum) + sum(min) + sum(max) FROM rollup_1s", v, sizeof v);
        sum = atof(v);
    }
    sql_exec(f->path,
             "CREATE TABLE old(channel INTEGER NOT NULL, t INTEGER NOT NULL, count "
             "INTEGER NOT NULL, min REAL, max REAL, sum REAL, sumsq REAL, PRIMARY KEY(t, "
             "channel)) WITHOUT ROWID; INSERT INTO old SELECT * FROM rollup_1s; DROP TABLE "
             "rollup_1s; ALTER TABLE old RENAME TO rollup_1s; DROP TABLE cm_series; DROP TABLE "
             "cm_series_names; UPDATE meta SET value = '1' WHERE key = 'schema_version';");
    store_reader_t *r = reader_ok(f->path); /* a reader reads schema 1 as it is */
    store_bucket_t b[5];
    store_tier_t tier;
    char why[256];
    assert_int_equal(store_history(r, names[1], T0, T0 + 5, 5, b, &tier, why, sizeof why), 0);
    store_reader_close(r);
    s = open_ok(&cfg, &crashed);
    assert_false(crashed);
    char v[256];
    sql_text(f->path, "SELECT value FROM meta WHERE key = 'schema_version'", v, sizeof v);
    assert_string_equal(v, "3"); /* through 2 */
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM cm_series"), 0);
    sql_text(f->path, "SELECT sql FROM sqlite_master WHERE name = 'rollup_1s'", v, sizeof v);
    assert_non_null(strstr(v, "PRIMARY KEY(channel, t)"));
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM rollup_1s"), rows);
    sql_text(f->path, "SELECT sum(sum) + sum(min) + sum(max) FROM rollup_1s", v, sizeof v);
    assert_true(atof(v) == sum);
    write_range(s, 5000, 6000, 250); /* and the upgraded file takes appends */
    store_close(s, true);
    r = reader_ok(f->path);
    store_bucket_t b2[5];
    assert_int_equal(store_history(r, names[1], T0, T0 + 5, 5, b2, &tier, why, sizeof why), 0);
    for (int i = 0; i < 5; i++)
        assert_bucket_eq(&b2[i], &b[i]);
    store_reader_close(r);
    /* an unknown version is refused, naming it */
    sql_exec(f->path, "UPDATE meta SET value = '7' WHERE key = 'schema_version'");
    assert_null(store_open(&cfg, &crashed, why, sizeof why));
    assert_non_null(strstr(why, "schema_version: file"));
    assert_non_null(strstr(why, "has \"7\""));
}

/* The child opens, writes 1.6 s, commits, writes more without committing
 * and is killed (kill -9) without closing: the next open must report the
 * crash and have exactly the committed samples. */
static void test_crash_detection(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    int ready[2];
    assert_int_equal(pipe(ready), 0);
    fflush(NULL);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        char why[256], st = 'x';
        bool crashed;
        store_t *s = store_open(&cfg, &crashed, why, sizeof why);
        double v[NCH];
        for (long i = 0; s && i < 2200; i++) {
            for (int c = 0; c < NCH; c++)
                v[c] = value(c, i);
            if (store_append(s, T0 + i / RATE, v) || (i == 1599 && store_commit(s)))
                break;
            if (i == 2199)
                st = 'k';
        }
        if (write(ready[1], &st, 1) != 1)
            _exit(1);
        for (;;)
            pause(); /* until killed */
    }
    char st = 0;
    assert_int_equal(read(ready[0], &st, 1), 1);
    close(ready[0]);
    close(ready[1]);
    kill(pid, SIGKILL);
    int status;
    assert_int_equal(waitpid(pid, &status, 0), pid);
    assert_true(WIFSIGNALED(status));
    assert_int_equal(st, 'k');
    char ok[16];
    sql_text(f->path, "PRAGMA integrity_check", ok, sizeof ok);
    assert_string_equal(ok, "ok");
    bool crashed = false;
    store_t *s = open_ok(&cfg, &crashed);
    assert_true(crashed);
    store_reader_t *r = reader_ok(f->path);
    long n;
    double *v = raw_all(r, names[1], T0, T0 + 10, &n, NULL);
    assert_int_equal(n, 1600); /* every committed sample, none after the commit */
    for (long i = 0; i < n; i++)
        assert_true(v[i] == (double)(float)value(1, i));
    free(v);
    /* the rollups of the partial second were rebuilt from its chunk */
    store_bucket_t b[2];
    store_tier_t tier;
    char why[256];
    assert_int_equal(store_history(r, names[1], T0, T0 + 2, 2, b, &tier, why, sizeof why), 0);
    assert_int_equal(tier, STORE_TIER_1S);
    assert_int_equal(b[0].count, 1000);
    assert_int_equal(b[1].count, 600);
    assert_int_equal(store_history(r, names[1], T0, T0 + 60, 1, b, &tier, why, sizeof why), 0);
    assert_int_equal(tier, STORE_TIER_1M);
    assert_int_equal(b[0].count, 1600);
    store_close(s, true);
    s = open_ok(&cfg, &crashed);
    assert_false(crashed); /* the clean close cleared it */
    store_close(s, false); /* a close that does not claim clean */
    s = open_ok(&cfg, &crashed);
    assert_true(crashed);
    store_close(s, true);
    store_reader_close(r);
}

/* ---- codec and raw round trip ---- */

static void test_roundtrip_exact(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    const long n = 5300; /* 5.3 s: complete and partial chunks */
    float *want[NCH];
    static const float special[] = {0.0f,     -0.0f,   1e-45f,   -1e-45f,   1.17549435e-38f,
                                    -3.4e38f, 3.4e38f, INFINITY, -INFINITY, 1.0f,
                                    -1.0f,    0.1f};
    for (int c = 0; c < NCH; c++)
        want[c] = malloc(sizeof(float) * (size_t)n);
    for (long i = 0; i < n; i++) {
        double v[NCH];
        want[0][i] = (float)value(0, i);
        /* a smooth signal with a few arbitrary bit patterns and specials in it */
        want[1][i] = i % 97 == 5   ? rnd_float()
                     : i % 89 == 3 ? special[(i / 89) % (sizeof special / sizeof *special)]
                                   : (float)value(1, i);
        want[2][i] = rnd_float(); /* incompressible: stored as plain float32 */
        for (int c = 0; c < NCH; c++)
            v[c] = want[c][i];
        assert_int_equal(store_append(s, T0 + i / RATE, v), 0);
        if (i % 300 == 299)
            assert_int_equal(store_commit(s), 0);
    }
    assert_int_equal(store_commit(s), 0);
    store_stats_t st;
    store_stats(s, &st);
    assert_int_equal(st.samples, n * NCH);
    assert_int_equal(st.chunks, 6 * NCH);
    assert_true(st.commits >= 17);
    assert_true(st.file_bytes > 0);
    store_reader_t *r = reader_ok(f->path); /* reads while the writer is open */
    for (int c = 0; c < NCH; c++) {
        long got;
        double *t;
        double *v = raw_all(r, names[c], T0, T0 + 100, &got, &t);
        assert_int_equal(got, n);
        for (long i = 0; i < n; i++) {
            float g = (float)v[i];
            if (memcmp(&g, &want[c][i], sizeof g) || v[i] != (double)g)
                fail_msg("channel %d sample %ld: %a != %a", c, i, (double)g, (double)want[c][i]);
            assert_true(fabs(t[i] - (T0 + i / RATE)) < 1e-6);
        }
        free(v);
        free(t);
    }
    /* the smooth channels are packed, the random one falls back to float32 */
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM raw WHERE channel IN (0, 1) AND "
                                      "substr(data, 1, 1) = x'01'"),
                     12);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM raw WHERE channel = 2 AND "
                                      "substr(data, 1, 1) = x'00' AND length(data) = 1 + 4 * n"),
                     6);
    assert_true(sql_int(f->path, "SELECT sum(length(data)) FROM raw WHERE channel = 0") < 2 * n);
    /* a window, and max */
    double tt[10], vv[10];
    char why[256];
    assert_int_equal(store_raw(r, names[0], T0 + 1.0005, T0 + 1.0105, 100, tt, vv, why, sizeof why),
                     0 + 10);
    assert_true(fabs(tt[0] - (T0 + 1.001)) < 1e-6);
    assert_int_equal(store_raw(r, names[0], T0, T0 + 5, 10, tt, vv, why, sizeof why), 10);
    assert_true(vv[9] == (double)want[0][9]);
    assert_int_equal(store_raw(r, names[0], T0 + 50, T0 + 60, 10, tt, vv, why, sizeof why), 0);
    store_reader_close(r);
    store_close(s, true);
    for (int c = 0; c < NCH; c++)
        free(want[c]);
}

/* Samples with a gap inside a second and NaN values: the gap keeps the
 * times of later samples, NaN is "no data" for raw reads and rollups. */
static void test_gap_and_nan(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    long kept = 0;
    for (long i = 0; i < 2000; i++) {
        if (i >= 300 && i < 420)
            continue; /* 120 samples missing */
        double v[NCH] = {value(0, i), i % 10 == 0 ? NAN : value(1, i), value(2, i)};
        assert_int_equal(store_append(s, T0 + i / RATE + 1e-5, v), 0); /* jitter of 10 us */
        kept++;
    }
    store_close(s, true);
    store_reader_t *r = reader_ok(f->path);
    long n;
    double *t;
    double *v = raw_all(r, names[0], T0, T0 + 3, &n, &t);
    assert_int_equal(n, kept);
    for (long k = 0; k < n; k++) {
        long i = k < 300 ? k : k + 120;
        assert_true(fabs(t[k] - (T0 + i / RATE + 1e-5)) < 1e-6);
        assert_true(v[k] == (double)(float)value(0, i));
    }
    free(v);
    free(t);
    v = raw_all(r, names[1], T0, T0 + 3, &n, NULL);
    long nan_count = 0;
    for (long i = 0; i < 2000; i++)
        if (!(i >= 300 && i < 420) && i % 10 == 0)
            nan_count++;
    assert_int_equal(n, kept - nan_count);
    free(v);
    store_bucket_t b[2];
    store_tier_t tier;
    char why[256];
    assert_int_equal(store_history(r, names[1], T0, T0 + 2, 2, b, &tier, why, sizeof why), 0);
    assert_int_equal(tier, STORE_TIER_1S);
    assert_int_equal(b[0].count + b[1].count, kept - nan_count);
    store_reader_close(r);
}

/* ---- rollups and history ---- */

/* 150 s of data: two complete minutes and a partial one. */
static void write_150s(const char *path)
{
    store_config_t cfg = config(path);
    store_t *s = open_ok(&cfg, NULL);
    write_range(s, 0, 150000, 250);
    store_close(s, true);
}

static void test_rollup_consistency(void **state)
{
    fx_t *f = *state;
    write_150s(f->path);
    store_reader_t *r = reader_ok(f->path);
    char why[256];
    store_tier_t tier;
    for (int c = 0; c < NCH; c++) {
        /* the 1 s tier over a known window equals the raw samples' statistics */
        store_bucket_t b1[60];
        assert_int_equal(
            store_history(r, names[c], T0 + 37, T0 + 47, 10, b1, &tier, why, sizeof why), 0);
        assert_int_equal(tier, STORE_TIER_1S);
        for (int i = 0; i < 10; i++) {
            long n;
            double *v = raw_all(r, names[c], T0 + 37 + i, T0 + 38 + i, &n, NULL);
            assert_int_equal(n, 1000);
            store_bucket_t want = stats_of(v, n);
            assert_bucket_eq(&b1[i], &want);
            assert_true(b1[i].t == T0 + 37 + i);
            free(v);
        }
        /* the 1 min tier equals the aggregate of its 1 s rows, for each minute */
        for (int m = 0; m < 3; m++) {
            store_bucket_t bm;
            double from = T0 + 60 * m;
            assert_int_equal(
                store_history(r, names[c], from, from + 60, 1, &bm, &tier, why, sizeof why), 0);
            assert_int_equal(tier, STORE_TIER_1M);
            assert_int_equal(
                store_history(r, names[c], from, from + 60, 60, b1, &tier, why, sizeof why), 0);
            assert_int_equal(tier, STORE_TIER_1S);
            store_bucket_t agg = {from, 0, INFINITY, -INFINITY, 0, 0};
            for (int i = 0; i < 60; i++) {
                if (!b1[i].count)
                    continue;
                agg.count += b1[i].count;
                agg.min = fmin(agg.min, b1[i].min);
                agg.max = fmax(agg.max, b1[i].max);
                agg.mean += b1[i].mean * (double)b1[i].count;
                agg.rms += b1[i].rms * b1[i].rms * (double)b1[i].count;
            }
            agg.mean /= (double)agg.count;
            agg.rms = sqrt(agg.rms / (double)agg.count);
            assert_int_equal(agg.count, m < 2 ? 60000 : 30000);
            assert_bucket_eq(&bm, &agg);
        }
    }
    store_reader_close(r);
}

static void test_history_tiers(void **state)
{
    fx_t *f = *state;
    write_150s(f->path);
    store_reader_t *r = reader_ok(f->path);
    char why[256];
    store_tier_t tier = -1;
    store_bucket_t *b = calloc(10000, sizeof *b);
    /* short: w = 0.1 s from the raw chunks, exact per bucket */
    assert_int_equal(
        store_history(r, names[1], T0 + 10.0505, T0 + 20.0505, 100, b, &tier, why, sizeof why), 0);
    assert_int_equal(tier, STORE_TIER_RAW);
    for (int i = 0; i < 100; i += 7) {
        long n;
        double from = T0 + 10.0505 + 0.1 * i;
        double *v = raw_all(r, names[1], from, from + 0.1, &n, NULL);
        store_bucket_t want = stats_of(v, n);
        assert_int_equal(n, 100);
        assert_bucket_eq(&b[i], &want);
        free(v);
    }
    /* medium: w = 6 s from the 1 s tier; past the data the buckets are empty */
    assert_int_equal(store_history(r, names[1], T0, T0 + 600, 100, b, &tier, why, sizeof why), 0);
    assert_int_equal(tier, STORE_TIER_1S);
    assert_int_equal(b[0].count, 6000);
    assert_int_equal(b[24].count, 6000);
    assert_int_equal(b[25].count, 0); /* [150, 156): after the last sample */
    assert_true(isnan(b[25].mean) && isnan(b[25].min) && isnan(b[25].rms));
    assert_true(b[99].t == T0 + 594);
    /* long: w = 864 s from the 1 min tier */
    assert_int_equal(store_history(r, names[1], T0, T0 + 86400, 100, b, &tier, why, sizeof why), 0);
    assert_int_equal(tier, STORE_TIER_1M);
    assert_int_equal(b[0].count, 150000);
    for (int i = 1; i < 100; i++)
        assert_int_equal(b[i].count, 0);
    /* before any data: all empty */
    assert_int_equal(
        store_history(r, names[0], T0 - 100, T0 - 90, 10000, b, &tier, why, sizeof why), 0);
    assert_int_equal(tier, STORE_TIER_RAW);
    for (int i = 0; i < 10000; i++)
        assert_int_equal(b[i].count, 0);
    free(b);
    store_reader_close(r);
}

/* Raw data past its retention: a short range there comes from the 1 s tier. */
static void test_history_after_retention(void **state)
{
    fx_t *f = *state;
    write_150s(f->path);
    store_config_t cfg = config(f->path);
    cfg.retention_raw_s = 60;
    store_t *s = open_ok(&cfg, NULL);
    int del = store_retention(s, T0 + 150, 1000000);
    assert_int_equal(del, 90 * NCH); /* t0 + 1 <= 150 - 60: seconds 0..89 */
    assert_int_equal(store_commit(s), 0);
    store_reader_t *r = reader_ok(f->path);
    char why[256];
    store_tier_t tier;
    store_bucket_t b[100];
    assert_int_equal(store_history(r, names[0], T0 + 10, T0 + 20, 100, b, &tier, why, sizeof why),
                     0);
    assert_int_equal(tier, STORE_TIER_1S);
    assert_int_equal(b[0].count, 1000);
    assert_int_equal(b[1].count, 0); /* 1 s rows in 0.1 s buckets */
    assert_int_equal(
        store_history(r, names[0], T0 + 100.0005, T0 + 110.0005, 100, b, &tier, why, sizeof why),
        0);
    assert_int_equal(tier, STORE_TIER_RAW); /* still in the raw tier */
    assert_int_equal(b[0].count, 100);
    store_reader_close(r);
    store_close(s, true);
}

/* ---- retention and file size ---- */

static void test_retention_batches(void **state)
{
    fx_t *f = *state;
    write_150s(f->path);
    store_config_t cfg = config(f->path);
    cfg.retention_raw_s = 100;
    cfg.retention_1s_s = 120;
    cfg.retention_1m_s = 30;
    store_t *s = open_ok(&cfg, NULL);
    const char *count_sql[3] = {"SELECT count(*) FROM raw", "SELECT count(*) FROM rollup_1s",
                                "SELECT count(*) FROM rollup_1m"};
    long long before[3], total = 0;
    for (int k = 0; k < 3; k++)
        before[k] = sql_int(f->path, count_sql[k]);
    assert_int_equal(before[0], 150 * NCH);
    assert_int_equal(before[1], 150 * NCH);
    assert_int_equal(before[2], 3 * NCH);
    /* a row goes when t + width <= 150 - retention: raw seconds 0..49, 1 s rows 0..29,
     * 1 min rows of minutes 0 and 1 */
    const long long due = 50 * NCH + 30 * NCH + 2 * NCH;
    int calls = 0, d;
    while ((d = store_retention(s, T0 + 150, 10)) > 0) {
        assert_true(d <= 30); /* at most max_rows per tier */
        assert_int_equal(store_commit(s), 0);
        long long now_rows = 0;
        for (int k = 0; k < 3; k++)
            now_rows += sql_int(f->path, count_sql[k]);
        total += d;
        assert_int_equal(now_rows, before[0] + before[1] + before[2] - total);
        calls++;
    }
    assert_int_equal(d, 0);
    assert_int_equal(total, due);
    assert_int_equal(calls, 15); /* raw: 150 rows in batches of 10 */
    assert_int_equal(sql_int(f->path, "SELECT min(t0) FROM raw"), (long long)T0 + 50);
    assert_int_equal(sql_int(f->path, "SELECT min(t) FROM rollup_1s"), (long long)T0 + 30);
    assert_int_equal(sql_int(f->path, "SELECT min(t) FROM rollup_1m"), (long long)T0 + 120);
    /* events and audit are kept */
    assert_int_equal(store_event(s, T0 - 1e6, "old", "kept forever"), 0);
    assert_int_equal(store_retention(s, T0 + 1e7, 1000), 100 * NCH + 120 * NCH + NCH);
    assert_int_equal(store_commit(s), 0);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM events"), 1);
    assert_int_equal(store_retention(s, T0, 0), TD_EINVAL);
    store_close(s, true);
}

/* Writing and retaining in a loop: the file stops growing once retention
 * has caught up (incremental vacuum returns the freed pages). */
static void test_file_bounded(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    cfg.rate_hz = 500;
    cfg.retention_raw_s = 60;
    cfg.retention_1s_s = 120;
    cfg.retention_1m_s = 300;
    store_t *s = open_ok(&cfg, NULL);
    long long pages_at[3] = {0, 0, 0};
    double v[NCH];
    const long per_s = 500, seconds = 1200;
    for (long i = 0; i < seconds * per_s; i++) {
        double t = T0 + (double)i / per_s;
        for (int c = 0; c < NCH; c++)
            v[c] = value(c, 2 * i);
        assert_int_equal(store_append(s, t, v), 0);
        if (i % (per_s / 4) == 0)
            assert_int_equal(store_commit(s), 0);
        if (i % (10 * per_s) == 0) {
            assert_true(store_retention(s, t, 200) >= 0);
            assert_int_equal(store_commit(s), 0);
        }
        long sec = i / per_s;
        if (i % per_s == 0 && (sec == 400 || sec == 800 || sec == 1199)) {
            pages_at[sec == 400 ? 0 : sec == 800 ? 1 : 2] = sql_int(f->path, "PRAGMA page_count");
            assert_true(sql_int(f->path, "PRAGMA freelist_count") <= 8);
        }
    }
    store_close(s, true);
    assert_true(pages_at[0] > 10);
    /* steady state: after 400 s every tier is at its retention */
    assert_true(pages_at[1] <= pages_at[0] * 11 / 10 + 2);
    assert_true(pages_at[2] <= pages_at[0] * 11 / 10 + 2);
    assert_true(sql_int(f->path, "SELECT count(*) FROM raw") <= 72 * NCH); /* 60 s + 10 s */
}

/* Retention that frees most of the file: the incremental vacuum gives the
 * pages back to the file system instead of keeping them on the freelist. */
static void test_vacuum_shrinks(void **state)
{
    fx_t *f = *state;
    write_150s(f->path);
    long long before = sql_int(f->path, "PRAGMA page_count");
    store_config_t cfg = config(f->path);
    cfg.retention_raw_s = 10;
    store_t *s = open_ok(&cfg, NULL);
    assert_int_equal(store_retention(s, T0 + 150, 100000), 140 * NCH); /* seconds 0..139 */
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    long long after = sql_int(f->path, "PRAGMA page_count");
    assert_true(before > 30);
    assert_true(after < before / 3);
    assert_int_equal(sql_int(f->path, "PRAGMA freelist_count"), 0);
}

/* Samples far denser than rate_hz overflow the chunk buffer (2 s of slots). */
static void test_too_dense(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    double v[NCH] = {1, 2, 3};
    int rc = 0;
    long i;
    for (i = 0; i < 5000 && rc == 0; i++)
        rc = store_append(s, T0 + i * 1e-4, v); /* 10 kHz into a 1 kHz store */
    assert_int_equal(rc, TD_ERANGE);
    assert_int_equal(i, 2002);                         /* 2001 slots, then the refusal */
    assert_int_equal(store_append(s, T0 + 1.5, v), 0); /* the next second is fine */
    store_close(s, true);
}

/* ---- audit and events ---- */

/* Rows handed over by store_events / store_audits, copied for the checks. */
typedef struct {
    int n;
    long id[8];
    double t[8];
    char text[8][5][64];
    bool null[8][5];
} rows_t;

static void keep(rows_t *x, long id, double t, const char *const *v, int nv)
{
    assert_true(x->n < 8);
    x->id[x->n] = id;
    x->t[x->n] = t;
    for (int k = 0; k < nv; k++) {
        x->null[x->n][k] = v[k] == NULL;
        snprintf(x->text[x->n][k], sizeof x->text[0][0], "%s", v[k] ? v[k] : "");
    }
    x->n++;
}

static int keep_event(void *ctx, const store_event_t *e)
{
    const char *v[2] = {e->kind, e->message};
    keep(ctx, e->id, e->t, v, 2);
    return 0;
}

static int keep_audit(void *ctx, const store_audit_t *a)
{
    const char *v[5] = {a->client, a->token, a->field, a->old_value, a->new_value};
    keep(ctx, a->id, a->t, v, 5);
    return 0;
}

static int stop_at_first(void *ctx, const store_event_t *e)
{
    keep_event(ctx, e);
    return 1;
}

static void test_audit_events(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    assert_int_equal(store_event(s, T0 + 0.25, "startup", "drive started from standstill"), 0);
    assert_int_equal(store_event(s, T0 + 1.5, "alarm", "torque \"high\" \\ 4.1 M_n, \xc2\xb5"), 0);
    assert_int_equal(store_event(s, T0 + 2, "mode", NULL), 0);
    assert_int_equal(
        store_audit(s, T0 + 3.125, "127.0.0.1", "ops", "damping_mode", "off", "semi-active"), 0);
    assert_int_equal(store_audit(s, T0 + 4, "::1", "eng", "epsilon", NULL, "0.5"), 0);
    assert_int_equal(store_event(s, T0, NULL, "x"), TD_EINVAL);
    assert_int_equal(store_audit(s, T0, "c", "t", NULL, "a", "b"), TD_EINVAL);
    store_reader_t *r = reader_ok(f->path);
    char why[128];
    rows_t x = {0};
    assert_int_equal(store_events(r, 0, 100, keep_event, &x, why, sizeof why),
                     0); /* not committed */
    assert_int_equal(store_commit(s), 0);
    assert_int_equal(store_events(r, 0, 100, keep_event, &x, why, sizeof why), 3);
    assert_int_equal(x.id[1], 2);
    assert_true(x.t[1] == T0 + 1.5);
    assert_string_equal(x.text[1][0], "alarm");
    assert_string_equal(x.text[1][1], "torque \"high\" \\ 4.1 M_n, \xc2\xb5");
    assert_true(x.null[2][1]);
    memset(&x, 0, sizeof x);
    assert_int_equal(store_events(r, 1, 1, keep_event, &x, why, sizeof why), 1); /* paging */
    assert_int_equal(x.id[0], 2);
    memset(&x, 0, sizeof x);
    assert_int_equal(store_events(r, 0, 100, stop_at_first, &x, why, sizeof why), 1); /* stops */
    assert_int_equal(x.n, 1);
    memset(&x, 0, sizeof x);
    assert_int_equal(store_audits(r, 0, 10, keep_audit, &x, why, sizeof why), 2);
    assert_true(x.t[0] == T0 + 3.125);
    assert_string_equal(x.text[0][0], "127.0.0.1");
    assert_string_equal(x.text[0][1], "ops");
    assert_string_equal(x.text[0][2], "damping_mode");
    assert_string_equal(x.text[0][3], "off");
    assert_string_equal(x.text[0][4], "semi-active");
    assert_true(x.null[1][3]);
    assert_int_equal(store_audits(r, 2, 10, keep_audit, &x, why, sizeof why), 0);
    assert_int_equal(store_audits(r, 0, -1, keep_audit, &x, why, sizeof why), TD_EINVAL);
    assert_int_equal(store_events(NULL, 0, 10, keep_event, &x, why, sizeof why), TD_EINVAL);
    store_reader_close(r);
    store_close(s, true);
}

/* store_events_find: both orders, the id bounds, the time window, kinds. */
static void test_events_find(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    static const char *const kind[6] = {"start", "alarm.raise", "mode", "alarm.clear", "alarm.raise",
                                        "stop"};
    for (int i = 0; i < 6; i++) /* ids 1..6 at T0 + 10 i */
        assert_int_equal(store_event(s, T0 + 10 * i, kind[i], "m"), 0);
    assert_int_equal(store_commit(s), 0);
    store_reader_t *r = reader_ok(f->path);
    char why[128];
    rows_t x = {0};
    store_events_query_t q = {0, 0, -INFINITY, INFINITY, NULL, 0, 4, true};
    assert_int_equal(store_events_find(r, &q, keep_event, &x, why, sizeof why), 4);
    assert_int_equal(x.id[0], 6); /* newest first */
    assert_int_equal(x.id[3], 3);
    /* the next page: before the last id handed over */
    memset(&x, 0, sizeof x);
    q.before_id = 3;
    assert_int_equal(store_events_find(r, &q, keep_event, &x, why, sizeof why), 2);
    assert_int_equal(x.id[0], 2);
    assert_int_equal(x.id[1], 1);
    /* oldest first with both bounds */
    memset(&x, 0, sizeof x);
    q = (store_events_query_t){2, 6, -INFINITY, INFINITY, NULL, 0, 10, false};
    assert_int_equal(store_events_find(r, &q, keep_event, &x, why, sizeof why), 3);
    assert_int_equal(x.id[0], 3);
    assert_int_equal(x.id[2], 5);
    /* time window [T0 + 10, T0 + 40): ids 2, 3, 4 */
    memset(&x, 0, sizeof x);
    q = (store_events_query_t){0, 0, T0 + 10, T0 + 40, NULL, 0, 10, false};
    assert_int_equal(store_events_find(r, &q, keep_event, &x, why, sizeof why), 3);
    assert_int_equal(x.id[0], 2);
    assert_int_equal(x.id[2], 4);
    /* kinds, one and two; the unused slots of the statement hold nothing from before */
    const char *raise[] = {"alarm.raise"};
    memset(&x, 0, sizeof x);
    q = (store_events_query_t){0, 0, -INFINITY, INFINITY, raise, 1, 10, true};
    assert_int_equal(store_events_find(r, &q, keep_event, &x, why, sizeof why), 2);
    assert_int_equal(x.id[0], 5);
    assert_int_equal(x.id[1], 2);
    const char *two[] = {"stop", "start"};
    memset(&x, 0, sizeof x);
    q = (store_events_query_t){0, 0, -INFINITY, INFINITY, two, 2, 10, false};
    assert_int_equal(store_events_find(r, &q, keep_event, &x, why, sizeof why), 2);
    assert_int_equal(x.id[0], 1);
    assert_int_equal(x.id[1], 6);
    memset(&x, 0, sizeof x);
    q = (store_events_query_t){0, 0, -INFINITY, INFINITY, NULL, 0, 10, false}; /* any again */
    assert_int_equal(store_events_find(r, &q, keep_event, &x, why, sizeof why), 6);
    /* everything at once: alarm.raise in [T0, T0 + 35), id > 1 */
    memset(&x, 0, sizeof x);
    q = (store_events_query_t){1, 0, T0, T0 + 35, raise, 1, 10, true};
    assert_int_equal(store_events_find(r, &q, keep_event, &x, why, sizeof why), 1);
    assert_int_equal(x.id[0], 2);
    const char *unknown[] = {"nope"};
    q = (store_events_query_t){0, 0, -INFINITY, INFINITY, unknown, 1, 10, true};
    assert_int_equal(store_events_find(r, &q, keep_event, &x, why, sizeof why), 0);
    /* refusals */
    q.max = -1;
    assert_int_equal(store_events_find(r, &q, keep_event, &x, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "max: must be >= 0");
    q.max = 1;
    q.n_kinds = STORE_EVENT_KINDS + 1;
    assert_int_equal(store_events_find(r, &q, keep_event, &x, why, sizeof why), TD_EINVAL);
    assert_int_equal(store_events_find(NULL, &q, keep_event, &x, why, sizeof why), TD_EINVAL);
    assert_int_equal(store_events_find(r, NULL, keep_event, &x, why, sizeof why), TD_EINVAL);
    store_reader_close(r);
    store_close(s, true);
}

/* ---- bad inputs ---- */

static void test_bad_inputs(void **state)
{
    fx_t *f = *state;
    write_150s(f->path);
    store_reader_t *r = reader_ok(f->path);
    store_bucket_t b[4];
    store_tier_t tier;
    char why[256];
    double t[4], v[4];
    assert_int_equal(store_history(r, "foo", T0, T0 + 1, 4, b, &tier, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "channel: unknown \"foo\"");
    assert_int_equal(store_raw(r, "foo", T0, T0 + 1, 4, t, v, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "channel: unknown \"foo\"");
    assert_int_equal(store_history(r, names[0], T0 + 1, T0 + 1, 4, b, &tier, why, sizeof why),
                     TD_EINVAL);
    assert_string_equal(why, "from: must be < to");
    assert_int_equal(store_history(r, names[0], T0 + 2, T0 + 1, 4, b, &tier, why, sizeof why),
                     TD_EINVAL);
    assert_string_equal(why, "from: must be < to");
    assert_int_equal(store_raw(r, names[0], T0 + 2, T0 + 1, 4, t, v, why, sizeof why), TD_EINVAL);
    assert_int_equal(store_history(r, names[0], NAN, T0 + 1, 4, b, &tier, why, sizeof why),
                     TD_EINVAL);
    assert_int_equal(store_history(r, names[0], T0, T0 + 1, 0, b, &tier, why, sizeof why),
                     TD_EINVAL);
    assert_string_equal(why, "points: must be in [1, 10000]");
    assert_int_equal(store_history(r, names[0], T0, T0 + 1, 10001, b, &tier, why, sizeof why),
                     TD_EINVAL);
    assert_string_equal(why, "points: must be in [1, 10000]");
    assert_int_equal(store_raw(r, names[0], T0, T0 + 1, -1, t, v, why, sizeof why), TD_EINVAL);
    store_reader_close(r);

    store_config_t cfg = config(f->path);
    const char *other[NCH] = {"speed_rpm", "torque_kNm", "noise"};
    cfg.channels = other;
    assert_null(store_open(&cfg, NULL, why, sizeof why));
    assert_non_null(strstr(why, "channels[1]"));
    assert_non_null(strstr(why, "torque_kNm"));
    cfg = config(f->path);
    cfg.n_channels = 2;
    assert_null(store_open(&cfg, NULL, why, sizeof why));
    assert_non_null(strstr(why, "channels: file"));
    cfg = config(f->path);
    cfg.rate_hz = 500;
    assert_null(store_open(&cfg, NULL, why, sizeof why));
    assert_non_null(strstr(why, "rate_hz"));

    cfg = config("/nonexistent-dir/sub/x.db");
    assert_null(store_open(&cfg, NULL, why, sizeof why));
    assert_non_null(strstr(why, "open /nonexistent-dir/sub/x.db"));
    assert_null(store_reader_open("/nonexistent-dir/sub/x.db", why, sizeof why));
    assert_non_null(strstr(why, "open /nonexistent-dir/sub/x.db"));
    cfg = config(f->path);
    cfg.n_channels = 0;
    assert_null(store_open(&cfg, NULL, why, sizeof why));
    assert_non_null(strstr(why, "n_channels"));
    const char *dup[NCH] = {"a", "b", "a"};
    cfg = config(f->path);
    cfg.channels = dup;
    assert_null(store_open(&cfg, NULL, why, sizeof why));
    assert_string_equal(why, "channels[2]: duplicate \"a\"");
    const char *comma[NCH] = {"a", "b,c", "d"};
    cfg.channels = comma;
    assert_null(store_open(&cfg, NULL, why, sizeof why));
    assert_non_null(strstr(why, "channels[1]"));
    cfg = config(f->path);
    cfg.rate_hz = 0;
    assert_null(store_open(&cfg, NULL, why, sizeof why));
    assert_non_null(strstr(why, "rate_hz"));
    assert_null(store_open(NULL, NULL, why, sizeof why));

    /* not a database */
    char junk[80];
    snprintf(junk, sizeof junk, "%s.junk", f->path);
    FILE *fp = fopen(junk, "w");
    fputs("this is not an SQLite file, just some text that is long enough", fp);
    fclose(fp);
    cfg = config(junk);
    assert_null(store_open(&cfg, NULL, why, sizeof why));
    assert_non_null(strstr(why, junk));
    tmpdb_remove(junk);

    /* appends out of order, NULL values */
    cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    double vals[NCH] = {1, 2, 3};
    assert_int_equal(store_append(s, T0 + 149.999, vals), TD_EINVAL); /* not after the file */
    assert_int_equal(store_append(s, T0 + 150.5, vals), 0);
    assert_int_equal(store_append(s, T0 + 150.5, vals), TD_EINVAL);
    assert_int_equal(store_append(s, T0 + 150.4, vals), TD_EINVAL);
    assert_int_equal(store_append(s, T0 + 151, NULL), TD_EINVAL);
    assert_int_equal(store_append(s, INFINITY, vals), TD_EINVAL);
    assert_int_equal(store_append(NULL, T0 + 152, vals), TD_EINVAL);
    assert_int_equal(store_commit(NULL), TD_EINVAL);
    store_close(s, true);
}

/* ---- concurrency and restarts ---- */

static void test_reader_beside_writer(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    write_range(s, 0, 2500, 0);
    assert_int_equal(store_commit(s), 0);
    store_reader_t *r = reader_ok(f->path);
    long n;
    double *v = raw_all(r, names[0], T0, T0 + 10, &n, NULL);
    assert_int_equal(n, 2500); /* including the committed partial second */
    free(v);
    write_range(s, 2500, 3700, 0); /* not committed: invisible */
    v = raw_all(r, names[0], T0, T0 + 10, &n, NULL);
    assert_int_equal(n, 2500);
    free(v);
    assert_int_equal(store_commit(s), 0);
    v = raw_all(r, names[0], T0, T0 + 10, &n, NULL); /* the same reader sees the commit */
    assert_int_equal(n, 3700);
    free(v);
    store_bucket_t b[4];
    store_tier_t tier;
    char why[256];
    assert_int_equal(store_history(r, names[2], T0, T0 + 4, 4, b, &tier, why, sizeof why), 0);
    assert_int_equal(b[0].count + b[1].count + b[2].count, 3000); /* 1 s rows of whole seconds */
    store_reader_close(r);
    store_close(s, true);
    r = reader_ok(f->path); /* after the writer closed (WAL gone) */
    v = raw_all(r, names[0], T0, T0 + 10, &n, NULL);
    assert_int_equal(n, 3700);
    free(v);
    store_reader_close(r);
}

/* A restart within a second and within a minute: the chunk of that second
 * is extended, and the rollups count every sample once. */
static void test_restart_same_second(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    write_range(s, 0, 61500, 1000);
    store_close(s, true);
    s = open_ok(&cfg, NULL);
    write_range(s, 61500, 62800, 250);
    store_close(s, true);
    assert_int_equal(sql_int(f->path, "SELECT n FROM raw WHERE channel = 0 AND t0 = 1700000101"),
                     1000);
    store_reader_t *r = reader_ok(f->path);
    long n;
    double *v = raw_all(r, names[1], T0 + 61, T0 + 62, &n, NULL);
    assert_int_equal(n, 1000);
    for (long i = 0; i < n; i++)
        assert_true(v[i] == (double)(float)value(1, 61000 + i));
    store_bucket_t want = stats_of(v, n), b[60];
    free(v);
    store_tier_t tier;
    char why[256];
    assert_int_equal(store_history(r, names[1], T0 + 60, T0 + 63, 3, b, &tier, why, sizeof why), 0);
    assert_int_equal(tier, STORE_TIER_1S);
    assert_bucket_eq(&b[1], &want);
    assert_int_equal(store_history(r, names[1], T0 + 60, T0 + 120, 1, b, &tier, why, sizeof why),
                     0);
    assert_int_equal(tier, STORE_TIER_1M);
    v = raw_all(r, names[1], T0 + 60, T0 + 120, &n, NULL);
    assert_int_equal(n, 2800);
    want = stats_of(v, n);
    free(v);
    assert_bucket_eq(&b[0], &want);
    store_reader_close(r);
}

/* ---- failures on purpose ---- */

/* A full disk (RLIMIT_FSIZE): writes fail with an error code, nothing
 * crashes, and the file keeps exactly what was committed before the failure;
 * the store counts what the rolled-back transaction took with it. */
static void test_full_disk(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    int out[2];
    assert_int_equal(pipe(out), 0);
    fflush(NULL);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        signal(SIGXFSZ, SIG_IGN);
        char why[256];
        store_t *s = store_open(&cfg, NULL, why, sizeof why);
        if (!s)
            _exit(2);
        struct rlimit rl = {600 * 1024, 600 * 1024};
        setrlimit(RLIMIT_FSIZE, &rl);
        double v[NCH];
        long long rep[4] = {0, 0, 0, 0}; /* rc, samples committed (ours), store's committed, lost */
        int rc = 0;
        long i;
        for (i = 0; i < 1000000 && rc == 0; i++) {
            for (int c = 0; c < NCH; c++)
                v[c] = rnd_float(); /* incompressible: fills the disk fast */
            rc = store_append(s, T0 + i / RATE, v);
            if (rc == 0 && i % 250 == 249) {
                rc = store_commit(s);
                if (rc == 0)
                    rep[1] = (i + 1) * NCH;
            }
        }
        store_stats_t st;
        store_stats(s, &st);
        rep[0] = rc;
        rep[2] = st.committed;
        rep[3] = st.lost;
        /* every appended sample is committed or lost, none in between */
        if (st.committed + st.lost != st.samples || strlen(store_errmsg(s)) == 0)
            rep[0] = 1;
        store_close(s, true); /* must not crash either */
        if (write(out[1], rep, sizeof rep) != (ssize_t)sizeof rep)
            _exit(1);
        _exit(0);
    }
    close(out[1]);
    long long rep[4];
    assert_int_equal(read(out[0], rep, sizeof rep), (ssize_t)sizeof rep);
    close(out[0]);
    int status;
    assert_int_equal(waitpid(pid, &status, 0), pid);
    assert_true(WIFEXITED(status) && WEXITSTATUS(status) == 0);
    /* a partial write is SQLITE_FULL, a write refused whole EFBIG (SQLITE_IOERR_WRITE) */
    assert_true(rep[0] == TD_EFULL || rep[0] == TD_EIO);
    assert_true(rep[1] > 0);
    assert_int_equal(rep[2], rep[1]);
    assert_true(rep[3] > 0);
    char ok[16];
    sql_text(f->path, "PRAGMA integrity_check", ok, sizeof ok);
    assert_string_equal(ok, "ok");
    store_t *s = open_ok(&cfg, NULL);
    store_reader_t *r = reader_ok(f->path);
    for (int c = 0; c < NCH; c++) {
        long n;
        double *v = raw_all(r, names[c], T0, T0 + 1000, &n, NULL);
        assert_int_equal(n, rep[1] / NCH); /* exactly what was committed */
        free(v);
    }
    store_reader_close(r);
    store_close(s, true);
}

/* Every tier against the raw samples in the file: each 1 s row is the
 * statistics of its second's samples, each 1 min row the sum of its 1 s rows,
 * and the raw samples total want per channel. */
static void assert_tiers_agree(const char *path, long want)
{
    char sql[256];
    for (int c = 0; c < NCH; c++) {
        snprintf(sql, sizeof sql, "SELECT count(*) FROM rollup_1s WHERE channel = %d", c);
        assert_true(sql_int(path, sql) > 0);
        snprintf(sql, sizeof sql,
                 "SELECT count(*) FROM rollup_1m m WHERE channel = %d AND count != (SELECT "
                 "sum(count) FROM rollup_1s s WHERE s.channel = m.channel AND s.t >= m.t AND "
                 "s.t < m.t + 60)",
                 c);
        assert_int_equal(sql_int(path, sql), 0);
        snprintf(sql, sizeof sql,
                 "SELECT count(*) FROM rollup_1s s WHERE channel = %d AND NOT EXISTS (SELECT 1 "
                 "FROM rollup_1m m WHERE m.channel = s.channel AND m.t = s.t - s.t %% 60)",
                 c);
        assert_int_equal(sql_int(path, sql), 0);
    }
    store_reader_t *r = reader_ok(path);
    char why[256];
    for (int c = 0; c < NCH; c++) {
        long n;
        double *v = raw_all(r, names[c], T0, T0 + 3600, &n, NULL);
        assert_int_equal(n, want);
        free(v);
        snprintf(sql, sizeof sql, "SELECT min(t), max(t) FROM rollup_1s WHERE channel = %d", c);
        long t_first = sql_int(path, sql);
        snprintf(sql, sizeof sql, "SELECT max(t) FROM rollup_1s WHERE channel = %d", c);
        long t_last = sql_int(path, sql);
        for (long t = t_first; t <= t_last; t++) {
            v = raw_all(r, names[c], (double)t, (double)t + 1, &n, NULL);
            store_bucket_t want1 = stats_of(v, n), got;
            free(v);
            store_tier_t tier;
            store_bucket_t two[2];
            double a = (double)t;
            assert_int_equal(store_history(r, names[c], a, a + 1, 2, two, &tier, why, sizeof why),
                             0);
            got.count = two[0].count + two[1].count;
            assert_int_equal(got.count, want1.count);
            if (n) {
                assert_int_equal(tier, STORE_TIER_RAW);
                snprintf(sql, sizeof sql,
                         "SELECT count FROM rollup_1s WHERE channel = %d AND t = %ld", c, t);
                assert_int_equal(sql_int(path, sql), n); /* the 1 s row counts them all */
            }
        }
    }
    store_reader_close(r);
}

/* A full disk simulated with the file's page limit: the failing commit
 * loses exactly what was appended since the last commit (counted), the file
 * keeps exactly what was committed, and once there is room again the store
 * continues by itself; every tier then agrees with the raw samples (the
 * chunk committed half-way through its second is reloaded from the file and
 * completed). */
static void test_disk_full_recovers(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    write_range(s, 0, 5500, 0);
    assert_int_equal(store_commit(s), 0); /* second 5 committed half-way */
    char pages[32];
    sql_text(f->path, "PRAGMA page_count", pages, sizeof pages);
    assert_int_equal(store_set_max_pages(s, atoll(pages)), 0); /* no page more */
    double v0[NCH];
    long i;
    int rc = 0;
    for (i = 5500; i < 100000 && rc == 0; i++) {
        for (int c = 0; c < NCH; c++)
            v0[c] = value(c, i);
        rc = store_append(s, T0 + i / RATE, v0);
        if (rc == 0 && i % 5000 == 4999)
            rc = store_commit(s);
    }
    assert_int_equal(rc, TD_EFULL);
    long failed_at = i - 1;
    assert_true(failed_at > 6000); /* at least one second was finished in the transaction */
    assert_non_null(strstr(store_errmsg(s), "full"));
    store_stats_t st;
    store_stats(s, &st);
    assert_int_equal(st.committed, 5500 * NCH);
    assert_int_equal(st.samples, st.committed + st.lost);
    store_reader_t *r = reader_ok(f->path);
    long n;
    double *v = raw_all(r, names[1], T0, T0 + 100, &n, NULL);
    assert_int_equal(n, 5500);
    free(v);
    store_reader_close(r);
    /* still full: the next writes fail too, and lose only what they appended */
    long long lost = st.lost;
    long appended = 0;
    rc = 0;
    for (i = failed_at + 1000; i < failed_at + 100000 && rc == 0; i++) {
        for (int c = 0; c < NCH; c++)
            v0[c] = value(c, i);
        rc = store_append(s, T0 + i / RATE, v0);
        appended += rc == 0;
    }
    if (rc == 0)
        rc = store_commit(s);
    assert_int_equal(rc, TD_EFULL);
    store_stats(s, &st);
    assert_int_equal(st.lost, lost + appended * NCH);
    assert_int_equal(st.committed, 5500 * NCH);
    long restart = i + 1000;
    /* room again: appends continue after the gap */
    assert_int_equal(store_set_max_pages(s, 1 << 30), 0);
    restart = (restart / 1000 + 1) * 1000; /* on a whole second */
    assert_true(restart + 5000 < 60000);   /* in the same minute */
    write_range(s, restart, restart + 5000, 500);
    assert_int_equal(store_commit(s), 0);
    store_stats(s, &st);
    assert_int_equal(st.committed, (5500 + 5000) * NCH);
    store_close(s, true);
    assert_int_equal(sql_int(f->path, "SELECT count FROM rollup_1s WHERE channel = 0 AND t = "
                                      "1700000045"),
                     500); /* the second of the last commit, completed from the file */
    assert_int_equal(sql_int(f->path, "SELECT count FROM rollup_1m WHERE channel = 0"), 10500);
    assert_tiers_agree(f->path, 10500);
}

/* A write that cannot begin (another connection holds the write lock past
 * the busy timeout) rolls back to the last commit within the same second:
 * the samples since are lost, the second continues after the gap. */
static void test_busy_rolls_back(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    write_range(s, 0, 5500, 0);
    assert_int_equal(store_commit(s), 0);
    write_range(s, 5500, 5900, 0);
    sqlite3 *other;
    assert_int_equal(sqlite3_open(f->path, &other), SQLITE_OK);
    assert_int_equal(sqlite3_exec(other, "BEGIN IMMEDIATE", NULL, NULL, NULL), SQLITE_OK);
    assert_int_equal(store_commit(s), TD_EBUSY);
    assert_int_equal(sqlite3_exec(other, "COMMIT", NULL, NULL, NULL), SQLITE_OK);
    sqlite3_close(other);
    store_stats_t st;
    store_stats(s, &st);
    assert_int_equal(st.lost, 400 * NCH);
    write_range(s, 5950, 6500, 0);
    store_close(s, true);
    assert_int_equal(sql_int(f->path, "SELECT count FROM rollup_1s WHERE channel = 2 AND t = "
                                      "1700000045"),
                     550);
    assert_tiers_agree(f->path, 5500 + 550);
}

/* One writer per file: a second store_open is refused with the holder's
 * PID and changes nothing; readers still read; the lock goes with close. */
static void test_lock(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    write_range(s, 0, 1500, 500);
    char lock[96], text[32] = "", want[32], opened[64], opened2[64];
    snprintf(lock, sizeof lock, "%s.lock", f->path);
    FILE *fp = fopen(lock, "r");
    assert_non_null(fp);
    assert_non_null(fgets(text, sizeof text, fp));
    fclose(fp);
    snprintf(want, sizeof want, "%ld\n", (long)getpid());
    assert_string_equal(text, want);
    sql_text(f->path, "SELECT value FROM meta WHERE key = 'opened_at'", opened, sizeof opened);
    char why[512] = "";
    bool crashed = false;
    assert_null(store_open(&cfg, &crashed, why, sizeof why));
    snprintf(want, sizeof want, "(pid %ld holds ", (long)getpid());
    assert_non_null(strstr(why, "is in use by another process"));
    assert_non_null(strstr(why, want));
    assert_non_null(strstr(why, lock));
    sql_text(f->path, "SELECT value FROM meta WHERE key = 'opened_at'", opened2, sizeof opened2);
    assert_string_equal(opened, opened2); /* the refused open wrote nothing */
    store_reader_t *r = reader_ok(f->path);
    long n;
    double *v = raw_all(r, names[0], T0, T0 + 10, &n, NULL);
    assert_int_equal(n, 1500);
    free(v);
    store_reader_close(r);
    store_close(s, true);
    s = open_ok(&cfg, &crashed); /* released */
    assert_false(crashed);
    store_close(s, true);
    /* a lock file that cannot be created names the file */
    cfg = config("/nonexistent-dir/x.db");
    assert_null(store_open(&cfg, NULL, why, sizeof why));
    assert_non_null(strstr(why, "open /nonexistent-dir/x.db: cannot create the lock file"));
}

static void copy_file(const char *from, const char *to)
{
    FILE *a = fopen(from, "rb"), *b = fopen(to, "wb");
    assert_non_null(a);
    assert_non_null(b);
    char buf[65536];
    size_t n;
    while ((n = fread(buf, 1, sizeof buf, a)) > 0)
        assert_int_equal(fwrite(buf, 1, n, b), n);
    fclose(a);
    fclose(b);
}

static long file_size(const char *path)
{
    FILE *fp = fopen(path, "rb");
    assert_non_null(fp);
    fseek(fp, 0, SEEK_END);
    long n = ftell(fp);
    fclose(fp);
    return n;
}

/* Overwrites len bytes at off with random bytes (or zeros). */
static void scribble(const char *path, long off, long len, bool zeros)
{
    FILE *fp = fopen(path, "r+b");
    assert_non_null(fp);
    assert_int_equal(fseek(fp, off, SEEK_SET), 0);
    for (long i = 0; i < len; i++)
        fputc(zeros ? 0 : (int)(rnd32() & 0xff), fp);
    fclose(fp);
}

/* Damaged copies of a file: truncated, random bytes over pages (header,
 * b-tree pages of each table), a zeroed page. store_open refuses each one
 * that fails PRAGMA integrity_check, with the file's name and the way to
 * recover; none opens "ready" on a damaged file. */
static void test_corrupt_files(void **state)
{
    fx_t *f = *state;
    write_150s(f->path);
    long size = file_size(f->path), page = sql_int(f->path, "PRAGMA page_size");
    char root[7][16] = {"meta", "channels", "raw", "rollup_1s", "rollup_1m", "audit", "events"};
    long roots[7];
    for (int i = 0; i < 7; i++) {
        char sql[96];
        snprintf(sql, sizeof sql, "SELECT rootpage FROM sqlite_master WHERE name = '%s'", root[i]);
        roots[i] = sql_int(f->path, sql);
        assert_true(roots[i] >= 1);
    }
    char copy[96];
    snprintf(copy, sizeof copy, "%s.bad", f->path);
    int refused = 0, total = 0;
    for (int k = 0; k < 22; k++) {
        tmpdb_remove(copy);
        copy_file(f->path, copy);
        if (k < 4) { /* truncated */
            const long at[4] = {size / 2, size - page, page + 100, 100};
            assert_int_equal(truncate(copy, at[k]), 0);
        } else if (k == 4) {
            scribble(copy, 0, 100, false); /* the header */
        } else if (k < 11) { /* the b-tree header of each table's root page but meta's (page 1) */
            scribble(copy, (roots[k - 4] - 1) * page, 12, false);
        } else if (k < 18) { /* random bytes over random pages */
            long p = 1 + (long)(rnd32() % (uint32_t)(size / page - 1));
            scribble(copy, p * page + (long)(rnd32() % (uint32_t)(page - 600)), 512, false);
        } else { /* a whole page zeroed */
            long p = 1 + (long)(rnd32() % (uint32_t)(size / page - 1));
            scribble(copy, p * page, page, true);
        }
        char ic[64] = "";
        {
            sqlite3 *db;
            sqlite3_stmt *st;
            assert_int_equal(sqlite3_open_v2(copy, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
            if (sqlite3_prepare_v2(db, "PRAGMA integrity_check", -1, &st, NULL) == SQLITE_OK) {
                int rc = sqlite3_step(st);
                snprintf(ic, sizeof ic, "%s",
                         rc == SQLITE_ROW ? (const char *)sqlite3_column_text(st, 0) : "error");
                sqlite3_finalize(st);
            } else
                snprintf(ic, sizeof ic, "error");
            sqlite3_close(db);
        }
        store_config_t cfg = config(copy);
        char why[768] = "";
        store_t *s = store_open(&cfg, NULL, why, sizeof why);
        total++;
        if (s) {
            if (strcmp(ic, "ok"))
                fail_msg("copy %d: opened although integrity_check says \"%s\"", k, ic);
            store_close(s, true);
        } else {
            refused++;
            if (!strstr(why, "is damaged") || !strstr(why, copy) || !strstr(why, " .dump | "))
                fail_msg("copy %d: refused without the diagnosis: %s", k, why);
        }
    }
    assert_true(refused >= total / 2); /* the damage above is rarely harmless */
    /* a file too large for the budget gets the check of its small tables only */
    tmpdb_remove(copy);
    copy_file(f->path, copy);
    store_config_t cfg = config(copy);
    cfg.check_budget_s = 1e-9;
    store_t *s = open_ok(&cfg, NULL);
    store_stats_t st;
    store_stats(s, &st);
    assert_false(st.check_done);
    store_close(s, true);
    scribble(copy, (roots[6] - 1) * page, 200, false); /* the events table */
    char why[768];
    assert_null(store_open(&cfg, NULL, why, sizeof why));
    assert_non_null(strstr(why, "is damaged"));
    cfg.check_budget_s = -1; /* no check: it opens (the damage is found when events are read) */
    s = store_open(&cfg, NULL, why, sizeof why);
    assert_non_null(s);
    store_close(s, false);
    tmpdb_remove(copy);
    cfg = config(f->path);
    s = open_ok(&cfg, NULL);
    store_stats(s, &st);
    assert_true(st.check_done && st.check_s >= 0 && st.check_s < 5);
    store_close(s, true);
}

/* A damaged chunk is skipped and counted, not decoded into garbage, and the
 * rest of the range is answered; a rollup row with impossible values too. */
static void test_corrupt_chunk(void **state)
{
    fx_t *f = *state;
    write_150s(f->path);
    sql_exec(f->path, "UPDATE raw SET data = substr(data, 1, length(data) - 3) "
                      "WHERE channel = 0 AND t0 = 1700000045");
    sql_exec(f->path, "UPDATE raw SET data = x'07' || substr(data, 2) "
                      "WHERE channel = 1 AND t0 = 1700000046");
    sql_exec(f->path, "UPDATE raw SET n = -1 WHERE channel = 0 AND t0 = 1700000047");
    sql_exec(f->path, "UPDATE rollup_1s SET count = -5 WHERE channel = 2 AND t = 1700000050");
    store_reader_t *r = reader_ok(f->path);
    store_reader_stats_t rs;
    store_reader_stats(r, &rs);
    assert_int_equal(rs.bad_chunks, 0);
    double t[10], v[10];
    char why[256];
    assert_int_equal(store_raw(r, names[0], T0 + 5, T0 + 6, 10, t, v, why, sizeof why), 0);
    store_reader_stats(r, &rs);
    assert_int_equal(rs.bad_chunks, 1);
    assert_string_equal(rs.last_bad, "chunk speed_rpm/1700000045: malformed");
    assert_int_equal(store_raw(r, names[1], T0 + 6, T0 + 7, 10, t, v, why, sizeof why), 0);
    long n;
    double *x = raw_all(r, names[0], T0 + 3, T0 + 9, &n, NULL);
    assert_int_equal(n, 4000); /* six seconds but two bad chunks */
    free(x);
    store_reader_stats(r, &rs);
    assert_int_equal(rs.bad_chunks, 4);
    assert_string_equal(rs.last_bad, "chunk speed_rpm/1700000047: bad header");
    store_bucket_t b[100];
    store_tier_t tier;
    assert_int_equal(store_history(r, names[0], T0, T0 + 10, 100, b, &tier, why, sizeof why), 0);
    assert_int_equal(tier, STORE_TIER_RAW);
    long total = 0;
    for (int i = 0; i < 100; i++)
        total += b[i].count;
    assert_int_equal(total, 8000);
    assert_int_equal(b[55].count, 0);
    assert_true(isnan(b[55].mean));
    assert_int_equal(store_raw(r, names[0], T0 + 6, T0 + 7, 10, t, v, why, sizeof why), 10);
    assert_int_equal(store_history(r, names[2], T0, T0 + 60, 30, b, &tier, why, sizeof why), 0);
    assert_int_equal(tier, STORE_TIER_1S);
    assert_int_equal(b[5].count, 1000); /* seconds 50 and 51: one row skipped */
    assert_int_equal(b[6].count, 2000);
    store_reader_stats(r, &rs);
    assert_int_equal(rs.bad_rows, 1);
    assert_string_equal(rs.last_bad, "rollup row noise/1700000050: impossible values");
    store_reader_close(r);
    store_reader_stats(NULL, &rs);
    assert_int_equal(rs.bad_chunks, 0);
}

/* Values the daemon keeps: written in the open transaction, read back by
 * the writer before and after the commit and after a reopen; the store's own
 * keys refused; sizes checked. The file's id is stable and its own. */
static void test_values(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    char out[64], id[24];
    assert_int_equal(strlen(store_id(s)), 16);
    snprintf(id, sizeof id, "%s", store_id(s));
    for (int i = 0; i < 16; i++)
        assert_non_null(strchr("0123456789abcdef", id[i]));
    assert_int_equal(store_get_value(s, "setpoints", out, sizeof out), TD_ENOTFOUND);
    assert_int_equal(store_put_value(s, "setpoints", "{\"a\":1}"), 0);
    assert_int_equal(store_get_value(s, "setpoints", out, sizeof out), 0); /* pending */
    assert_string_equal(out, "{\"a\":1}");
    assert_int_equal(store_put_value(s, "setpoints", "{\"a\":2}"), 0);
    assert_int_equal(store_put_value(s, "setpoints_version", "7"), 0);
    assert_int_equal(store_get_value(s, "setpoints", out, 7), TD_ETOOBIG);
    assert_int_equal(store_get_value(s, "setpoints", out, 8), 0);
    assert_string_equal(out, "{\"a\":2}");
    assert_int_equal(store_put_value(s, "rate_hz", "5"), TD_EINVAL); /* the store's own */
    assert_int_equal(store_put_value(s, "db_id", "x"), TD_EINVAL);
    assert_int_equal(store_put_value(s, "a,b", "x"), TD_EINVAL);
    assert_int_equal(store_put_value(s, "x", NULL), TD_EINVAL);
    assert_int_equal(store_put_value(NULL, "x", "y"), TD_EINVAL);
    assert_false(store_value_key_ok("clean_shutdown"));
    assert_false(store_value_key_ok(""));
    assert_true(store_value_key_ok("time_base"));
    assert_int_equal(store_get_value(s, "rate_hz", out, sizeof out), 0); /* readable */
    assert_string_equal(out, "1000");
    assert_int_equal(store_commit_durable(s), 0);
    char v[64];
    sql_text(f->path, "SELECT value FROM meta WHERE key = 'setpoints_version'", v, sizeof v);
    assert_string_equal(v, "7"); /* another connection sees the durable commit */
    store_close(s, true);
    s = open_ok(&cfg, NULL);
    assert_string_equal(store_id(s), id);
    assert_int_equal(store_get_value(s, "setpoints", out, sizeof out), 0);
    assert_string_equal(out, "{\"a\":2}");
    /* values written after the last commit go with a failed write */
    char pages[32];
    sql_text(f->path, "PRAGMA page_count", pages, sizeof pages);
    assert_int_equal(store_set_max_pages(s, atoll(pages)), 0);
    assert_int_equal(store_put_value(s, "setpoints", "{\"a\":3}"), 0);
    double x[NCH] = {0};
    int rc = 0;
    for (long i = 0; i < 200000 && rc == 0; i++) {
        for (int c = 0; c < NCH; c++)
            x[c] = rnd_float();
        rc = store_append(s, T0 + 1000 + i / RATE, x);
    }
    assert_int_equal(rc, TD_EFULL);
    assert_int_equal(store_get_value(s, "setpoints", out, sizeof out), 0);
    assert_string_equal(out, "{\"a\":2}");
    assert_int_equal(store_set_max_pages(s, 1 << 30), 0);
    store_close(s, true);
    /* an older file without an id gets one at its first open */
    sql_exec(f->path, "DELETE FROM meta WHERE key = 'db_id'");
    s = open_ok(&cfg, NULL);
    assert_int_equal(strlen(store_id(s)), 16);
    assert_string_not_equal(store_id(s), id);
    store_close(s, true);
}

/* Checkpoints by size: a reader holding an old snapshot keeps the WAL from
 * being emptied (the checkpoint says so and does not wait long); once it is
 * gone a TRUNCATE checkpoint empties the WAL file. */
static void test_checkpoint(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    write_range(s, 0, 2000, 250);
    sqlite3 *rd;
    assert_int_equal(sqlite3_open_v2(f->path, &rd, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_exec(rd, "BEGIN; SELECT count(*) FROM raw;", NULL, NULL, NULL),
                     SQLITE_OK);
    write_range(s, 2000, 120000, 250);
    long long wal = store_wal_bytes(s);
    assert_true(wal > 8 * 1024 * 1024); /* past the autocheckpoint: the reader holds it */
    assert_int_equal(store_checkpoint(s, false), TD_EBUSY);
    double t0 = (double)clock() / CLOCKS_PER_SEC;
    struct timespec a, b;
    clock_gettime(CLOCK_MONOTONIC, &a);
    assert_int_equal(store_checkpoint(s, true), TD_EBUSY);
    clock_gettime(CLOCK_MONOTONIC, &b);
    (void)t0;
    assert_true((b.tv_sec - a.tv_sec) + 1e-9 * (b.tv_nsec - a.tv_nsec) < 1.0);
    assert_true(store_wal_bytes(s) >= wal);
    sqlite3_exec(rd, "COMMIT", NULL, NULL, NULL);
    sqlite3_close(rd);
    write_range(s, 120000, 120100, 0); /* a transaction is open: no checkpoint */
    assert_int_equal(store_checkpoint(s, true), TD_EBUSY);
    assert_int_equal(store_commit(s), 0);
    assert_int_equal(store_checkpoint(s, true), 0);
    assert_int_equal(store_wal_bytes(s), 0);
    assert_int_equal(store_checkpoint(NULL, true), TD_EINVAL);
    /* without a stuck reader the WAL stays near the autocheckpoint size */
    write_range(s, 120100, 240000, 250);
    assert_true(store_wal_bytes(s) < 8 * 1024 * 1024);
    store_close(s, true);
    store_reader_t *r = reader_ok(f->path);
    long n;
    double *v = raw_all(r, names[0], T0, T0 + 300, &n, NULL);
    assert_int_equal(n, 240000);
    free(v);
    store_reader_close(r);
}

int main(void)
{
#define T(fn) cmocka_unit_test_setup_teardown(fn, setup, teardown)
    const struct CMUnitTest tests[] = {
        T(test_create_reopen),
        T(test_upgrade_v1),
        T(test_crash_detection),
        T(test_roundtrip_exact),
        T(test_gap_and_nan),
        T(test_rollup_consistency),
        T(test_history_tiers),
        T(test_history_after_retention),
        T(test_retention_batches),
        T(test_file_bounded),
        T(test_vacuum_shrinks),
        T(test_too_dense),
        T(test_audit_events),
        T(test_events_find),
        T(test_bad_inputs),
        T(test_reader_beside_writer),
        T(test_restart_same_second),
        T(test_full_disk),
        T(test_disk_full_recovers),
        T(test_busy_rolls_back),
        T(test_lock),
        T(test_corrupt_files),
        T(test_corrupt_chunk),
        T(test_values),
        T(test_checkpoint),
    };
#undef T
    return cmocka_run_group_tests(tests, NULL, NULL);
}
