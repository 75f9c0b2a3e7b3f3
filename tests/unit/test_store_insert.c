/* store_insert (storage/store.h): samples at their own time stamps into the
 * raw slots round(t * rate), in any order and of any channels; duplicates
 * accepted once, conflicts refused with nothing stored; late samples
 * rewriting a written second with every tier exact afterwards (checked
 * against rollups computed here from the raw samples); gaps; channels at
 * different seconds; bad input; reopening after a clean close, after a
 * close without the marker, after kill -9 (nothing committed lost); a full
 * disk; and store_append beside it. Every database is a mkstemp file under
 * /tmp, removed after. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>
#include <sqlite3.h>

#include "common/err.h"
#include "storage/store.h"
#include "tests/unit/tmpdb.h"

#define T0   1700000040.0 /* a whole minute */
#define S0   1700000040LL
#define RATE 1000.0
#define NCH  8

static const char *const names[NCH] = {"speed_rpm",  "torque_Nm", "angle_rad", "noise",
                                       "housing_Nm", "damping_N", "current_A", "cmd_N"};
static const char *const units[NCH] = {"rpm", "N m", "rad", "1", "N m", "N s/m", "A", "N s/m"};

typedef struct {
    char path[64];
} fx_t;

static int setup(void **state)
{
    fx_t *f = calloc(1, sizeof *f);
    if (tmpdb_make(f->path, sizeof f->path, "test_store_insert") != 0)
        return -1;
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
                            .retention_raw_s = 0, /* T0 is in 2023: keep everything */
                            .retention_1s_s = 0,
                            .retention_1m_s = 0};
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

/* The value of channel c at absolute slot g (ms since the epoch): smooth,
 * with zero crossings, and noise, so that both codec paths are used; a
 * function of the slot alone, so a test can recompute what was stored. */
static double value(int c, long long g)
{
    double t = (double)(g - S0 * 1000) / RATE;
    switch (c % 3) {
    case 0:
        return 1465 + 3 * sin(2 * M_PI * 4.883 * t) + c;
    case 1:
        return 143 + 420 * sin(2 * M_PI * 4.883 * t) + 35 * sin(2 * M_PI * 51.42 * t);
    default: {
        uint64_t x = (uint64_t)g * 0x9e3779b97f4a7c15ull + (uint64_t)c;
        x ^= x >> 29;
        return (double)(x % 20001) / 100.0 - 100.0;
    }
    }
}

static store_sample_t smp(int c, long long g)
{
    return (store_sample_t){(double)g / RATE, c, value(c, g)};
}

static long long slot_of(double sec_from_t0)
{
    return S0 * 1000 + llround(sec_from_t0 * RATE);
}

/* Inserts x[n], expecting 0, and returns the result. */
static store_insert_result_t insert_ok(store_t *s, const store_sample_t *x, size_t n)
{
    store_insert_result_t r;
    char why[512] = "";
    int rc = store_insert(s, x, n, &r, why, sizeof why);
    if (rc)
        fail_msg("store_insert: %s (%s)", td_err_name(rc), why);
    return r;
}

/* Slots [from, to) of the channels [c0, c1), interleaved as a DAQ sends them
 * (every channel at one time stamp, then the next). Caller frees. */
static store_sample_t *block(int c0, int c1, long long from, long long to, size_t *n)
{
    *n = (size_t)((to - from) * (c1 - c0));
    store_sample_t *x = malloc(sizeof *x * (*n ? *n : 1));
    size_t k = 0;
    for (long long g = from; g < to; g++)
        for (int c = c0; c < c1; c++)
            x[k++] = smp(c, g);
    return x;
}

static store_reader_t *reader_ok(const char *path)
{
    char why[256] = "";
    store_reader_t *r = store_reader_open(path, why, sizeof why);
    if (!r)
        fail_msg("store_reader_open: %s", why);
    return r;
}

#define RAW_MAX 400000

/* Every raw sample of channel c in [from, to) (store_raw). Caller frees both. */
static long raw_of(const char *path, int c, double from, double to, double **t, double **v)
{
    store_reader_t *r = reader_ok(path);
    *t = malloc(sizeof **t * RAW_MAX);
    *v = malloc(sizeof **v * RAW_MAX);
    char why[256] = "";
    long n = store_raw(r, names[c], from, to, RAW_MAX, *t, *v, why, sizeof why);
    if (n < 0)
        fail_msg("store_raw: %s", why);
    store_reader_close(r);
    return n;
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

/* FNV-1a over every column of every row of a query: the table's content. */
static uint64_t digest(const char *path, const char *sql)
{
    sqlite3 *db;
    sqlite3_stmt *st;
    uint64_t h = 1469598103934665603ull;
    assert_int_equal(sqlite3_open_v2(path, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
    sqlite3_busy_timeout(db, 2000);
    assert_int_equal(sqlite3_prepare_v2(db, sql, -1, &st, NULL), SQLITE_OK);
    while (sqlite3_step(st) == SQLITE_ROW)
        for (int i = 0; i < sqlite3_column_count(st); i++) {
            const unsigned char *p = sqlite3_column_type(st, i) == SQLITE_BLOB
                                         ? sqlite3_column_blob(st, i)
                                         : sqlite3_column_text(st, i);
            int len = sqlite3_column_bytes(st, i);
            for (int k = 0; p && k < len; k++)
                h = (h ^ p[k]) * 1099511628211ull;
            h = (h ^ 0xff) * 1099511628211ull;
        }
    sqlite3_finalize(st);
    sqlite3_close(db);
    return h;
}

/* The content of every tier. */
static uint64_t tiers_digest(const char *path)
{
    return digest(path, "SELECT channel, t0, n, off, data FROM raw ORDER BY t0, channel") ^
           3 * digest(path, "SELECT * FROM rollup_1s ORDER BY channel, t") ^
           7 * digest(path, "SELECT * FROM rollup_1m ORDER BY channel, t");
}

static void assert_close(double a, double b, double rel)
{
    if (!(fabs(a - b) <= rel * fmax(fabs(a), fabs(b)) + 1e-300))
        fail_msg("%.17g != %.17g (rel %.3g)", a, b, rel);
}

typedef struct {
    long long t;
    long count;
    double min, max, sum, sumsq;
} agg_row_t;

/* The rows of a rollup table of channel c, oldest first; *n their number. */
static agg_row_t *rollup_rows(const char *path, const char *table, int c, long *n)
{
    char sql[160];
    snprintf(sql, sizeof sql,
             "SELECT t, count, min, max, sum, sumsq FROM %s WHERE channel = %d ORDER BY t", table,
             c);
    sqlite3 *db;
    sqlite3_stmt *st;
    assert_int_equal(sqlite3_open_v2(path, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_prepare_v2(db, sql, -1, &st, NULL), SQLITE_OK);
    long cap = 64, k = 0;
    agg_row_t *rows = malloc(sizeof *rows * (size_t)cap);
    while (sqlite3_step(st) == SQLITE_ROW) {
        if (k == cap)
            rows = realloc(rows, sizeof *rows * (size_t)(cap *= 2));
        rows[k++] = (agg_row_t){sqlite3_column_int64(st, 0),  (long)sqlite3_column_int64(st, 1),
                                sqlite3_column_double(st, 2), sqlite3_column_double(st, 3),
                                sqlite3_column_double(st, 4), sqlite3_column_double(st, 5)};
    }
    sqlite3_finalize(st);
    sqlite3_close(db);
    *n = k;
    return rows;
}

/* Every rollup row of channel c equals the statistics of the raw samples of
 * its second or minute, computed here, and every second and minute with raw
 * samples has its row (count, min, max exactly; sums to rounding). Returns
 * the number of raw samples. */
static long verify_tiers(const char *path, int c)
{
    double *t, *v;
    long n = raw_of(path, c, T0 - 3600, T0 + 3600, &t, &v);
    for (int tier = 0; tier < 2; tier++) {
        long width = tier ? 60 : 1, nr;
        agg_row_t *rows = rollup_rows(path, tier ? "rollup_1m" : "rollup_1s", c, &nr);
        long r = 0;
        for (long i = 0; i < n;) {
            long long sec = (long long)floor(t[i] + 1e-9);
            long long start = sec - ((sec % width) + width) % width;
            agg_row_t want = {start, 0, INFINITY, -INFINITY, 0, 0};
            for (; i < n && (long long)floor(t[i] + 1e-9) < start + width; i++) {
                want.count++;
                want.min = fmin(want.min, v[i]);
                want.max = fmax(want.max, v[i]);
                want.sum += v[i];
                want.sumsq += v[i] * v[i];
            }
            if (r >= nr)
                fail_msg("channel %d: no %s row for %lld", c, tier ? "1 min" : "1 s", start);
            assert_int_equal(rows[r].t, start);
            assert_int_equal(rows[r].count, want.count);
            assert_true(rows[r].min == want.min);
            assert_true(rows[r].max == want.max);
            assert_close(rows[r].sum, want.sum, 1e-12);
            assert_close(rows[r].sumsq, want.sumsq, 1e-12);
            r++;
        }
        assert_int_equal(r, nr); /* no row without samples */
        free(rows);
    }
    free(t);
    free(v);
    return n;
}

/* Which slots a test expects to be stored: all, or all but some. */
typedef bool (*slot_fn)(int c, long long g);

/* Channel c holds exactly value(c, g) at every slot g in [from, to) that
 * want (NULL: all) accepts, and nothing else in the range. */
static void expect_slots(const char *path, int c, long long from, long long to, slot_fn want)
{
    double *t, *v;
    long n = raw_of(path, c, (double)from / RATE, (double)to / RATE, &t, &v);
    long k = 0;
    for (long long g = from; g < to; g++) {
        if (want && !want(c, g))
            continue;
        if (k >= n)
            fail_msg("channel %d: slot %lld missing (%ld samples)", c, g, n);
        if (llround(t[k] * RATE) != g)
            fail_msg("channel %d: sample %ld at %.6f, want slot %lld", c, k, t[k], g);
        assert_true(fabs(t[k] - (double)g / RATE) < 1e-6);
        assert_true(v[k] == (double)(float)value(c, g));
        k++;
    }
    assert_int_equal(n, k);
    free(t);
    free(v);
}

/* ---- the rules ---- */

/* A DAQ's batches in time order: every sample stored at its ms slot (a
 * stamp 0.3 ms off goes to the nearest), rows on the whole-ms grid, every
 * tier exact after the commit; the counters say so. */
static void test_in_order(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    long long g0 = slot_of(0);
    for (int b = 0; b < 5; b++) {
        size_t n;
        store_sample_t *x = block(0, 3, g0 + 500 * b, g0 + 500 * (b + 1), &n);
        for (size_t i = 0; i < n; i++)
            x[i].t += (i % 2 ? 3e-4 : -3e-4); /* jitter: the nearest slot */
        store_insert_result_t r = insert_ok(s, x, n);
        assert_int_equal(r.stored, 1500);
        assert_int_equal(r.duplicates + r.out_of_order + r.late, 0);
        free(x);
    }
    assert_int_equal(store_commit(s), 0);
    for (int c = 0; c < 3; c++) {
        expect_slots(f->path, c, g0, g0 + 2500, NULL);
        assert_int_equal(verify_tiers(f->path, c), 2500);
    }
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM raw WHERE off != 0"), 0);
    assert_int_equal(sql_int(f->path, "SELECT n FROM raw WHERE channel = 1 AND t0 = 1700000042"),
                     500);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM raw WHERE channel >= 3"), 0);
    store_stats_t st;
    store_stats(s, &st);
    assert_int_equal(st.insert.stored, 7500);
    assert_int_equal(st.insert.committed, 7500);
    assert_int_equal(st.insert.batches, 5);
    assert_int_equal(st.insert.refused + st.insert.lost + st.insert.duplicates, 0);
    assert_int_equal(st.samples, 0); /* store_append's counters are its own */
    assert_true(fabs(store_last_t(s) - (T0 + 2.499)) < 1e-6);
    store_close(s, true);
}

/* Samples earlier than their channel's newest, into seconds still in
 * memory: stored in place and counted out of order, not late. */
static void test_out_of_order(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    long long g0 = slot_of(0);
    size_t n;
    store_sample_t *x = block(0, 2, g0 + 1000, g0 + 1500, &n); /* second 1, first half */
    assert_int_equal(insert_ok(s, x, n).stored, 1000);
    free(x);
    x = block(0, 2, g0, g0 + 1000, &n); /* second 0: before the newest, still open */
    store_insert_result_t r = insert_ok(s, x, n);
    assert_int_equal(r.stored, 2000);
    assert_int_equal(r.out_of_order, 2000);
    assert_int_equal(r.late, 0);
    free(x);
    assert_int_equal(store_commit(s), 0);
    /* second 1's second half, backwards: its first sample is the newest, the rest go back */
    x = block(0, 2, g0 + 1500, g0 + 2000, &n);
    for (size_t i = 0; i < n / 2; i++) {
        store_sample_t tmp = x[i];
        x[i] = x[n - 1 - i];
        x[n - 1 - i] = tmp;
    }
    r = insert_ok(s, x, n);
    assert_int_equal(r.stored, 1000);
    assert_int_equal(r.out_of_order, 998); /* all but the first sample of each channel */
    free(x);
    assert_int_equal(store_commit(s), 0);
    for (int c = 0; c < 2; c++) {
        expect_slots(f->path, c, g0, g0 + 2000, NULL);
        assert_int_equal(verify_tiers(f->path, c), 2000);
    }
    store_stats_t st;
    store_stats(s, &st);
    assert_int_equal(st.insert.out_of_order, 2998);
    assert_int_equal(st.insert.late, 0);
    /* the open seconds are the newest and the three before, with or without samples: after
     * second 10, second 7 (never given a sample) is still open, second 6 is late */
    store_sample_t ten = smp(0, g0 + 10000), seven = smp(0, g0 + 7000), six = smp(0, g0 + 6000);
    assert_int_equal(insert_ok(s, &ten, 1).stored, 1);
    r = insert_ok(s, &seven, 1);
    assert_int_equal(r.out_of_order, 1);
    assert_int_equal(r.late, 0);
    r = insert_ok(s, &six, 1);
    assert_int_equal(r.out_of_order, 0);
    assert_int_equal(r.late, 1);
    assert_int_equal(store_commit(s), 0);
    verify_tiers(f->path, 0);
    store_close(s, true);
}

/* The same value again, in the batch, in memory and in the file after a
 * reopen: accepted and counted, stored once. */
static void test_duplicates(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    long long g0 = slot_of(0);
    size_t n;
    store_sample_t *x = block(0, 2, g0, g0 + 300, &n);
    x = realloc(x, sizeof *x * (n + 3));
    x[n] = x[5];     /* the same sample again */
    x[n + 1] = x[0]; /* and again, its time a little off */
    x[n + 1].t += 2e-4;
    x[n + 2] = smp(1, g0 + 299);
    store_insert_result_t r = insert_ok(s, x, n + 3);
    assert_int_equal(r.stored, 600);
    assert_int_equal(r.duplicates, 3);
    r = insert_ok(s, x, n); /* again: all in memory */
    assert_int_equal(r.stored, 0);
    assert_int_equal(r.duplicates, 600);
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    uint64_t before = tiers_digest(f->path);
    s = open_ok(&cfg, NULL);
    r = insert_ok(s, x, n); /* in the file */
    assert_int_equal(r.stored, 0);
    assert_int_equal(r.duplicates, 600);
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    assert_true(tiers_digest(f->path) == before);
    for (int c = 0; c < 2; c++)
        expect_slots(f->path, c, g0, g0 + 300, NULL);
    free(x);
}

/* A slot given another value: TD_ECONFLICT naming the sample, its time and
 * channel and both values, and nothing of the batch stored, neither in
 * memory (the rest of the batch can be sent alone afterwards) nor in the
 * file (its tiers unchanged byte for byte). */
static void test_conflicts(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    long long g0 = slot_of(0);
    char why[512];
    store_insert_result_t r = {1, 1, 1, 1};
    /* within the batch */
    store_sample_t two[3] = {smp(2, g0), smp(2, g0 + 1), smp(2, g0)};
    two[2].v += 1;
    assert_int_equal(store_insert(s, two, 3, &r, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "samples[2]"));
    assert_non_null(strstr(why, "angle_rad"));
    assert_non_null(strstr(why, "1700000040.000000"));
    assert_non_null(strstr(why, "differs from samples[0]"));
    assert_int_equal(r.stored + r.duplicates, 0);
    /* against memory: ten new samples and one that differs from a stored one */
    size_t n;
    store_sample_t *x = block(0, 1, g0, g0 + 1000, &n);
    assert_int_equal(insert_ok(s, x, n).stored, 1000);
    store_sample_t mix[11];
    for (int i = 0; i < 10; i++)
        mix[i] = smp(0, g0 + 1000 + i);
    mix[10] = smp(0, g0 + 500);
    mix[10].v = 7.25;
    assert_int_equal(store_insert(s, mix, 11, &r, why, sizeof why), TD_ECONFLICT);
    char want[160];
    snprintf(want, sizeof want,
             "samples[10]: channel speed_rpm at t 1700000040.500000 (slot "
             "1700000040.500000): 7.25 differs from the stored %.9g",
             (double)(float)value(0, g0 + 500));
    assert_non_null(strstr(why, want));
    assert_non_null(strstr(why, "nothing of the batch was stored"));
    assert_int_equal(store_commit(s), 0);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM raw WHERE t0 = 1700000041"), 0);
    r = insert_ok(s, mix, 10); /* the refused batch left no trace in memory */
    assert_int_equal(r.stored, 10);
    assert_int_equal(r.duplicates, 0);
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    /* against the file, after a reopen: the newest second (read from the file into
     * memory) and an older one (read for the check only) alike */
    s = open_ok(&cfg, NULL);
    store_sample_t zero = {T0 + 5, 4, 0.0}, negzero = {T0 + 5, 4, -0.0};
    assert_int_equal(insert_ok(s, &zero, 1).stored, 1);
    assert_int_equal(store_commit(s), 0);
    uint64_t before = tiers_digest(f->path);
    store_sample_t old = smp(0, g0 + 3), newest = smp(0, g0 + 1002), fresh = smp(0, g0 + 2000);
    old.v += 1;
    newest.v -= 1;
    store_sample_t pair[2] = {fresh, old};
    assert_int_equal(store_insert(s, pair, 2, &r, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "samples[1]"));
    assert_non_null(strstr(why, "differs from the stored"));
    pair[1] = newest;
    assert_int_equal(store_insert(s, pair, 2, &r, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "samples[1]: channel speed_rpm at t 1700000041.002000"));
    /* +0.0 and -0.0 are other bits: a conflict, not a duplicate */
    assert_int_equal(store_insert(s, &negzero, 1, &r, why, sizeof why), TD_ECONFLICT);
    assert_int_equal(store_commit(s), 0);
    store_stats_t st;
    store_stats(s, &st);
    assert_int_equal(st.insert.refused, 3);
    assert_int_equal(st.insert.stored, 1);
    store_close(s, true);
    assert_true(tiers_digest(f->path) == before);
    free(x);
}

/* test_late's channel 0: second 61 (slots 6000..6999 from 55 s) never sent */
static bool late_ch0(int c, long long g)
{
    (void)c;
    long long k = g - slot_of(55);
    return !(k >= 6000 && k < 7000);
}

/* Late samples: a second older than the open ones is read, merged and
 * rewritten, with its 1 s row and its minute's 1 min row recomputed (here
 * across a minute boundary); a gap second without a row gets one. Every
 * tier equals what the raw samples give. */
static void test_late(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    long long g0 = slot_of(55); /* seconds 55..66 of the minute T0: across T0 + 60 */
    for (int sec = 0; sec < 12; sec++) {
        if (sec == 6)
            continue; /* a second without any sample */
        size_t n;
        store_sample_t *x = block(0, 2, g0 + 1000 * sec, g0 + 1000 * (sec + 1), &n);
        size_t k = 0;
        for (size_t i = 0; i < n; i++) /* second 2 (57) without its odd slots */
            if (!(sec == 2 && (llround(x[i].t * RATE) - g0) % 2 == 1))
                x[k++] = x[i];
        insert_ok(s, x, k);
        free(x);
        if (sec % 3 == 2)
            assert_int_equal(store_commit(s), 0);
    }
    assert_int_equal(store_commit(s), 0);
    assert_int_equal(verify_tiers(f->path, 0), 10500);
    /* the odd slots of second 57 (late: the newest is 66, the open ones 63..66), and second 61
     * whole (late, no row) */
    size_t n = 0;
    store_sample_t *x = malloc(sizeof *x * 4000);
    for (long long g = g0 + 2000 + 1; g < g0 + 3000; g += 2)
        for (int c = 0; c < 2; c++)
            x[n++] = smp(c, g);
    for (long long g = g0 + 6000; g < g0 + 7000; g++)
        x[n++] = smp(1, g);
    x[n++] = smp(0, g0 + 2000); /* and a duplicate of a stored one */
    store_stats_t st0, st1;
    store_stats(s, &st0);
    store_insert_result_t r = insert_ok(s, x, n);
    assert_int_equal(r.stored, 2000);
    assert_int_equal(r.late, 2000);
    assert_int_equal(r.duplicates, 1);
    assert_int_equal(r.out_of_order, 0);
    store_stats(s, &st1);
    assert_int_equal(st1.insert.rewrites - st0.insert.rewrites, 2); /* second 57 of both */
    assert_int_equal(store_commit(s), 0);
    expect_slots(f->path, 0, g0, g0 + 12000, late_ch0);
    expect_slots(f->path, 1, g0, g0 + 12000, NULL);
    assert_int_equal(verify_tiers(f->path, 0), 11000);
    assert_int_equal(verify_tiers(f->path, 1), 12000);
    assert_int_equal(sql_int(f->path, "SELECT count FROM rollup_1m WHERE channel = 1 AND t = "
                                      "1700000040"),
                     5000);
    /* a late conflict changes nothing */
    uint64_t before = tiers_digest(f->path);
    store_sample_t bad[2] = {smp(1, g0 + 100), smp(1, g0 + 200)};
    bad[1].v += 0.5;
    char why[512];
    assert_int_equal(store_insert(s, bad, 2, &r, why, sizeof why), TD_ECONFLICT);
    assert_int_equal(store_commit(s), 0);
    assert_true(tiers_digest(f->path) == before);
    free(x);
    store_close(s, true);
}

/* Gaps: slots without a sample are NaN in the row and skipped by readers;
 * the row ends at the highest slot given. */
static void test_gaps(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    long long g0 = slot_of(0);
    store_sample_t x[4] = {smp(3, g0 + 500), smp(3, g0), smp(3, g0 + 10), smp(3, g0 + 1999)};
    store_insert_result_t r = insert_ok(s, x, 4);
    assert_int_equal(r.stored, 4);
    assert_int_equal(r.out_of_order, 2); /* g0 and g0 + 10 after g0 + 500 */
    assert_int_equal(store_commit(s), 0);
    assert_int_equal(sql_int(f->path, "SELECT n FROM raw WHERE channel = 3 AND t0 = 1700000040"),
                     501);
    assert_int_equal(sql_int(f->path, "SELECT n FROM raw WHERE channel = 3 AND t0 = 1700000041"),
                     1000);
    double *t, *v;
    assert_int_equal(raw_of(f->path, 3, T0, T0 + 2, &t, &v), 4);
    const long long want[4] = {g0, g0 + 10, g0 + 500, g0 + 1999};
    for (int i = 0; i < 4; i++) {
        assert_int_equal(llround(t[i] * RATE), want[i]);
        assert_true(v[i] == (double)(float)value(3, want[i]));
    }
    free(t);
    free(v);
    assert_int_equal(sql_int(f->path, "SELECT count FROM rollup_1s WHERE channel = 3 AND t = "
                                      "1700000040"),
                     3);
    store_reader_t *rd = reader_ok(f->path);
    store_bucket_t b[4];
    store_tier_t tier;
    char why[256];
    assert_int_equal(store_history(rd, names[3], T0, T0 + 2, 4, b, &tier, why, sizeof why), 0);
    assert_int_equal(tier, STORE_TIER_RAW);
    assert_int_equal(b[0].count, 2);
    assert_int_equal(b[1].count, 1);
    assert_int_equal(b[2].count, 0);
    assert_true(isnan(b[2].mean));
    assert_int_equal(b[3].count, 1);
    store_reader_close(rd);
    verify_tiers(f->path, 3);
    store_close(s, true);
}

/* The channels of a rig at different seconds, each sent in its own requests
 * (interleaved): each channel has its own open seconds, so one far ahead
 * makes no other late. */
static void test_channels_apart(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    for (int piece = 0; piece < 20; piece++)
        for (int c = 0; c < NCH; c++) {
            long long from = slot_of(3.0 * c) + 100 * piece;
            size_t n;
            store_sample_t *x = block(c, c + 1, from, from + 100, &n);
            store_insert_result_t r = insert_ok(s, x, n);
            assert_int_equal(r.stored, 100);
            assert_int_equal(r.out_of_order + r.late + r.duplicates, 0);
            free(x);
            if (piece % 7 == 6 && c == 3)
                assert_int_equal(store_commit(s), 0);
        }
    /* channel 0 goes on at T0 + 2 while channel 7 is at T0 + 23: in order for channel 0 */
    size_t n;
    store_sample_t *x = block(0, 1, slot_of(2), slot_of(2.5), &n);
    store_insert_result_t r = insert_ok(s, x, n);
    assert_int_equal(r.stored, 500);
    assert_int_equal(r.out_of_order + r.late, 0);
    free(x);
    assert_int_equal(store_commit(s), 0);
    for (int c = 0; c < NCH; c++) {
        expect_slots(f->path, c, slot_of(3.0 * c), slot_of(3.0 * c) + 2000, NULL);
        verify_tiers(f->path, c);
    }
    expect_slots(f->path, 0, slot_of(2), slot_of(2.5), NULL);
    store_close(s, true);
}

/* Bad input: refused with the sample named, nothing stored. */
static void test_bad_input(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    cfg.retention_raw_s = 3600;
    store_t *s = open_ok(&cfg, NULL);
    double now = (double)time(NULL);
    store_sample_t good = {now, 0, 1.5};
    char why[512];
    store_insert_result_t r;
    struct {
        store_sample_t x;
        const char *want;
    } bad[] = {
        {{now, -1, 1}, "samples[1].ch: -1 is not a channel of the store (0 to 7)"},
        {{now, NCH, 1}, "samples[1].ch: 8 is not a channel"},
        {{NAN, 0, 1}, "samples[1].t: nan (channel speed_rpm) is not a Unix time"},
        {{INFINITY, 0, 1}, "samples[1].t: inf"},
        {{-1, 0, 1}, "samples[1].t: -1"},
        {{1e13, 0, 1}, "samples[1].t: 1e+13"},
        {{now, 0, NAN}, "samples[1].v: nan (channel speed_rpm at t"},
        {{now, 0, -INFINITY}, "samples[1].v: -inf"},
        {{now, 0, 1e39}, "samples[1].v: 1e+39 (channel speed_rpm"},
        {{now - 7200, 2, 1}, "samples[1].t: "},
    };
    for (size_t k = 0; k < sizeof bad / sizeof *bad; k++) {
        store_sample_t two[2] = {good, bad[k].x};
        r = (store_insert_result_t){9, 9, 9, 9};
        assert_int_equal(store_insert(s, two, 2, &r, why, sizeof why), TD_EINVAL);
        if (!strstr(why, bad[k].want))
            fail_msg("case %zu: \"%s\" lacks \"%s\"", k, why, bad[k].want);
        assert_non_null(strstr(why, "nothing of the batch was stored"));
        assert_int_equal(r.stored + r.duplicates + r.out_of_order + r.late, 0);
    }
    assert_non_null(strstr(why, "(channel angle_rad) is older than the raw tier's retention "
                                "(3600 s)"));
    /* a second that retention deletes now is refused; the one after is not */
    store_sample_t edge = {floor(now) - 3601 + 0.5, 1, 2}, kept = {floor(now) - 3599.5, 1, 2};
    assert_int_equal(store_insert(s, &edge, 1, &r, why, sizeof why), TD_EINVAL);
    assert_int_equal(insert_ok(s, &kept, 1).stored, 1);
    assert_int_equal(store_insert(NULL, &good, 1, &r, why, sizeof why), TD_EINVAL);
    assert_int_equal(store_insert(s, NULL, 1, &r, why, sizeof why), TD_EINVAL);
    assert_int_equal(store_insert(s, NULL, 0, &r, why, sizeof why), 0);
    assert_int_equal(store_insert(s, &good, 1, NULL, NULL, 0), 0); /* res and why optional */
    assert_int_equal(store_commit(s), 0);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM raw"), 2);
    store_stats_t st;
    store_stats(s, &st);
    assert_int_equal(st.insert.refused, (long)(sizeof bad / sizeof *bad) + 1);
    assert_int_equal(st.insert.stored, 2);
    store_close(s, true);
    /* a rate that is not a whole number of Hz has no whole-slot grid */
    tmpdb_remove(f->path);
    cfg.rate_hz = 512.5;
    s = open_ok(&cfg, NULL);
    assert_int_equal(store_insert(s, &good, 1, &r, why, sizeof why), TD_ENOTSUP);
    assert_non_null(strstr(why, "512.5"));
    store_close(s, true);
}

/* A clean close, and a close without the marker: the next run reads each
 * channel's newest second back into memory and goes on in it, finds
 * duplicates and conflicts against the file, and every tier stays exact. */
static void test_reopen(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    long long g0 = slot_of(0);
    for (int run = 0; run < 4; run++) {
        bool crashed = false;
        store_t *s = open_ok(&cfg, &crashed);
        assert_int_equal(crashed, run == 2 || run == 3);
        /* channels 0-2 in time order from where the last run stopped (half a second on),
         * channel 5 going back 2 s (still open) */
        size_t n;
        store_sample_t *x = block(0, 3, g0 + 1500 * run, g0 + 1500 * (run + 1), &n);
        store_insert_result_t r = insert_ok(s, x, n);
        assert_int_equal(r.stored, n);
        assert_int_equal(r.out_of_order + r.late, 0);
        free(x);
        x = block(5, 6, g0 + 1500 * run + 2000, g0 + 1500 * run + 2100, &n);
        insert_ok(s, x, n);
        free(x);
        if (run > 0) {
            x = block(5, 6, g0 + 1500 * run, g0 + 1500 * run + 10, &n);
            r = insert_ok(s, x, n);
            assert_int_equal(r.stored, 10);
            assert_int_equal(r.out_of_order, 10);
            free(x);
            x = block(0, 1, g0 + 1500 * run - 5, g0 + 1500 * run + 5, &n); /* what it has */
            r = insert_ok(s, x, n);
            assert_int_equal(r.duplicates, 10);
            assert_int_equal(r.stored, 0);
            x[0].v += 1;
            char why[512];
            assert_int_equal(store_insert(s, x, n, &r, why, sizeof why), TD_ECONFLICT);
            free(x);
        }
        if (run == 1)
            store_close(s, false); /* no marker: the next open says crashed */
        else
            store_close(s, run != 2); /* run 2: crashed after a crash */
    }
    for (int c = 0; c < 3; c++) {
        expect_slots(f->path, c, g0, g0 + 6000, NULL);
        assert_int_equal(verify_tiers(f->path, c), 6000);
    }
    assert_int_equal(verify_tiers(f->path, 5), 430);
    assert_int_equal(sql_int(f->path, "SELECT count(*) FROM raw WHERE channel = 0"), 6);
}

/* kill -9 of a process inserting and committing, with samples in order,
 * backwards, and late: after the restart every batch whose commit returned
 * is in the file, and every tier agrees with the raw samples. */
#define KB    200 /* slots per channel and batch */
#define KCH   3
#define KLATE 30 /* a batch also fills the gaps of the batch this many before (6 s: late) */

static bool kill_hole(long long g)
{
    return (g - slot_of(0)) % 10 == 7;
}

/* Batch b: slots [b KB, (b + 1) KB) of channels 0..KCH-1 but the holes, and
 * the holes of batch b - KLATE; odd batches backwards. Returns n. */
static size_t kill_batch(long b, store_sample_t *x)
{
    size_t n = 0;
    long long from = slot_of(0) + b * KB;
    for (long long g = from; g < from + KB; g++)
        for (int c = 0; c < KCH; c++)
            if (!kill_hole(g))
                x[n++] = smp(c, g);
    if (b >= KLATE)
        for (long long g = from - KLATE * KB; g < from - (KLATE - 1) * KB; g++)
            for (int c = 0; c < KCH; c++)
                if (kill_hole(g))
                    x[n++] = smp(c, g);
    if (b % 2)
        for (size_t i = 0; i < n / 2; i++) {
            store_sample_t t = x[i];
            x[i] = x[n - 1 - i];
            x[n - 1 - i] = t;
        }
    return n;
}

static void test_kill9(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    int acks[2];
    assert_int_equal(pipe(acks), 0);
    fflush(NULL);
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        close(acks[0]);
        char why[256];
        store_t *s = store_open(&cfg, NULL, why, sizeof why);
        store_sample_t *x = malloc(sizeof *x * 2 * KB * KCH);
        for (long b = 0; s && x; b++) {
            size_t n = kill_batch(b, x);
            if (store_insert(s, x, n, NULL, why, sizeof why) || store_commit(s))
                _exit(2);
            if (write(acks[1], &b, sizeof b) != (ssize_t)sizeof b)
                _exit(1);
        }
        _exit(3);
    }
    close(acks[1]);
    long last = -1, b;
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    do { /* at least 60 batches (12 s of data, late ones among them), at most 10 s */
        assert_int_equal(read(acks[0], &b, sizeof b), (ssize_t)sizeof b);
        last = b;
        clock_gettime(CLOCK_MONOTONIC, &t1);
    } while (last < 60 && t1.tv_sec - t0.tv_sec < 10);
    kill(pid, SIGKILL);
    while (read(acks[0], &b, sizeof b) == (ssize_t)sizeof b) /* acknowledged before the kill */
        last = b;
    close(acks[0]);
    int status;
    assert_int_equal(waitpid(pid, &status, 0), pid);
    assert_true(WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL);
    assert_true(last >= 60);
    bool crashed = false;
    store_t *s = open_ok(&cfg, &crashed);
    assert_true(crashed);
    /* every acknowledged batch: its slots, and the holes it filled */
    double *t, *v;
    for (int c = 0; c < KCH; c++) {
        long n = raw_of(f->path, c, T0, T0 + (last + 1) * KB / RATE, &t, &v);
        long k = 0;
        for (long long g = slot_of(0); g < slot_of(0) + (last + 1) * KB; g++) {
            bool filled = !kill_hole(g) || (g - slot_of(0)) / KB + KLATE <= last;
            if (!filled)
                continue;
            if (k >= n || llround(t[k] * RATE) != g)
                fail_msg("channel %d: acknowledged slot %lld missing", c, g);
            assert_true(v[k] == (double)(float)value(c, g));
            k++;
        }
        assert_int_equal(k, n);
        free(t);
        free(v);
        verify_tiers(f->path, c);
    }
    /* and it goes on: the next batches after the last acknowledged one */
    store_sample_t *x = malloc(sizeof *x * 2 * KB * KCH);
    for (long k = last + 1; k < last + 40; k++) {
        size_t n = kill_batch(k, x);
        store_insert_result_t r;
        char why[512];
        assert_int_equal(store_insert(s, x, n, &r, why, sizeof why), 0);
    }
    free(x);
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    for (int c = 0; c < KCH; c++)
        verify_tiers(f->path, c);
}

/* store_append and store_insert on one store_t: one or the other. A second
 * that store_append wrote in an earlier run (its own time grid) takes no
 * inserted sample; the next second does. */
static void test_append_beside(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    double v[NCH] = {0};
    for (int i = 0; i < 700; i++) { /* 0.7 s from T0 + 0.0004: off 0.0004 */
        for (int c = 0; c < NCH; c++)
            v[c] = value(c, i);
        assert_int_equal(store_append(s, T0 + 0.0004 + i / RATE, v), 0);
    }
    store_sample_t one = smp(0, slot_of(5));
    char why[512];
    store_insert_result_t r;
    assert_int_equal(store_insert(s, &one, 1, &r, why, sizeof why), TD_ENOTSUP);
    assert_non_null(strstr(why, "store_append"));
    store_close(s, true);
    s = open_ok(&cfg, NULL);
    store_sample_t in_it[2] = {smp(1, slot_of(0.9)), smp(1, slot_of(0.95))};
    assert_int_equal(store_insert(s, in_it, 2, &r, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "samples[0]: channel torque_Nm at t 1700000040.900000: second "
                                "1700000040 was stored by store_append on its own time grid "
                                "(offset 0.000400 s, 700 slots)"));
    store_sample_t next[2] = {smp(1, slot_of(1)), smp(1, slot_of(1.5))};
    assert_int_equal(insert_ok(s, next, 2).stored, 2);
    assert_int_equal(store_append(s, T0 + 3, v), TD_ENOTSUP);
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    double *t, *val;
    assert_int_equal(raw_of(f->path, 1, T0, T0 + 2, &t, &val), 702);
    assert_true(fabs(t[700] - (T0 + 1)) < 1e-6 && fabs(t[701] - (T0 + 1.5)) < 1e-6);
    free(t);
    free(val);
    verify_tiers(f->path, 1);
}

/* A full disk (the file's page limit): the failing write rolls back every
 * sample inserted since the last commit (counted lost) and the seconds in
 * memory; the same batches sent again once there is room are stored (not
 * taken for duplicates), and every tier agrees with the raw samples. */
static void test_full_disk(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg, NULL);
    const int per = 250; /* slots per batch: 4 batches a second */
    store_sample_t *x = malloc(sizeof *x * (size_t)per * NCH);
    long b = 0;
    for (; b < 8; b++) {
        size_t n;
        store_sample_t *y = block(0, NCH, slot_of(0) + b * per, slot_of(0) + (b + 1) * per, &n);
        insert_ok(s, y, n);
        free(y);
        assert_int_equal(store_commit(s), 0);
    }
    assert_int_equal(store_set_max_pages(s, sql_int(f->path, "PRAGMA page_count") + 4), 0);
    long first_lost = -1, committed_upto = b;
    int rc = 0;
    for (; b < 400 && first_lost < 0; b++) {
        size_t n;
        store_sample_t *y = block(0, NCH, slot_of(0) + b * per, slot_of(0) + (b + 1) * per, &n);
        char why[512];
        rc = store_insert(s, y, n, NULL, why, sizeof why);
        free(y);
        if (rc == 0)
            rc = store_commit(s);
        if (rc)
            first_lost = committed_upto;
        else
            committed_upto = b + 1;
    }
    assert_int_equal(rc, TD_EFULL);
    assert_non_null(strstr(store_errmsg(s), "full"));
    store_stats_t st;
    store_stats(s, &st);
    assert_true(st.insert.lost > 0);
    assert_int_equal(st.insert.committed + st.insert.lost, st.insert.stored);
    long end = b;
    /* room again: what was lost is sent again, and more */
    assert_int_equal(store_set_max_pages(s, 1 << 30), 0);
    for (b = first_lost; b < end + 8; b++) {
        size_t n;
        store_sample_t *y = block(0, NCH, slot_of(0) + b * per, slot_of(0) + (b + 1) * per, &n);
        store_insert_result_t r = insert_ok(s, y, n);
        assert_int_equal(r.duplicates, 0);
        assert_int_equal(r.stored, n);
        free(y);
    }
    assert_int_equal(store_commit(s), 0);
    store_close(s, true);
    for (int c = 0; c < NCH; c++) {
        expect_slots(f->path, c, slot_of(0), slot_of(0) + (end + 8) * per, NULL);
        verify_tiers(f->path, c);
    }
    free(x);
}

int main(void)
{
#define T(fn) cmocka_unit_test_setup_teardown(fn, setup, teardown)
    const struct CMUnitTest tests[] = {
        T(test_in_order), T(test_out_of_order), T(test_duplicates),     T(test_conflicts),
        T(test_late),     T(test_gaps),         T(test_channels_apart), T(test_bad_input),
        T(test_reopen),   T(test_kill9),        T(test_append_beside),  T(test_full_disk),
    };
#undef T
    return cmocka_run_group_tests(tests, NULL, NULL);
}
