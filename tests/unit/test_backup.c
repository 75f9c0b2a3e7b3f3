/* storage/backup.h: a copy of a store taken while a writer thread appends
 * and commits is one committed state (its raw samples are an exact prefix
 * of the source's, its history over the part written before equals the
 * source's), passes integrity_check, is a single file, and opens as a store;
 * refusals (an existing destination, a missing source, a database that is
 * not a store, garbage, a directory that does not exist) leave no file. */
#include <dirent.h>
#include <math.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>
#include <sqlite3.h>

#include "common/err.h"
#include "storage/backup.h"
#include "storage/store.h"

#define T0   1700000040.0
#define RATE 1000.0
#define NCH  2

static const char *const names[NCH] = {"speed_rpm", "torque_Nm"};
static const char *const units[NCH] = {"rpm", "N m"};

typedef struct {
    char dir[64], live[96], copy[96];
} fx_t;

static int setup(void **state)
{
    fx_t *f = calloc(1, sizeof *f);
    snprintf(f->dir, sizeof f->dir, "/tmp/test_backup_XXXXXX");
    if (!mkdtemp(f->dir))
        return -1;
    snprintf(f->live, sizeof f->live, "%s/live.db", f->dir);
    snprintf(f->copy, sizeof f->copy, "%s/copy.db", f->dir);
    *state = f;
    return 0;
}

static int teardown(void **state)
{
    fx_t *f = *state;
    DIR *d = opendir(f->dir);
    struct dirent *e;
    char p[400];
    while (d && (e = readdir(d)))
        if (e->d_name[0] != '.') {
            snprintf(p, sizeof p, "%s/%s", f->dir, e->d_name);
            unlink(p);
        }
    if (d)
        closedir(d);
    rmdir(f->dir);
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

static double value(int c, long i)
{
    return c == 0 ? 1465 + 10 * sin(i / 50.0) : 143 * cos(i / 7.0) + 0.001 * (double)(i % 97);
}

static void write_range(store_t *s, long from, long to, long commit_every)
{
    double v[NCH];
    for (long i = from; i < to; i++) {
        for (int c = 0; c < NCH; c++)
            v[c] = value(c, i);
        assert_int_equal(store_append(s, T0 + i / RATE, v), 0);
        if ((i + 1) % commit_every == 0)
            assert_int_equal(store_commit(s), 0);
    }
}

typedef struct {
    store_t *s;
    long from, to;
} writer_arg_t;

static void *writer_main(void *p)
{
    writer_arg_t *w = p;
    write_range(w->s, w->from, w->to, 100);
    return NULL;
}

static long files_named(const char *dir, const char *part)
{
    DIR *d = opendir(dir);
    struct dirent *e;
    long n = 0;
    while (d && (e = readdir(d)))
        n += strstr(e->d_name, part) != NULL;
    if (d)
        closedir(d);
    return n;
}

static void test_live_copy(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->live);
    char why[512] = "";
    bool crashed;
    store_t *s = store_open(&cfg, &crashed, why, sizeof why);
    assert_non_null(s);
    write_range(s, 0, 5000, 250);
    /* the writer goes on appending and committing while the copy is taken */
    writer_arg_t w = {s, 5000, 40000};
    pthread_t th;
    assert_int_equal(pthread_create(&th, NULL, writer_main, &w), 0);
    struct timespec ms20 = {0, 20000000};
    nanosleep(&ms20, NULL);
    store_backup_stats_t st = {0};
    int rc = store_backup(f->live, f->copy, &st, why, sizeof why);
    pthread_join(th, NULL);
    if (rc)
        fail_msg("store_backup: %s", why);
    store_close(s, true);

    struct stat sb;
    assert_int_equal(stat(f->copy, &sb), 0);
    assert_true(st.pages > 0);
    assert_int_equal(st.bytes, (long long)sb.st_size);
    assert_true(st.seconds >= 0 && st.seconds < 30);
    assert_int_equal(files_named(f->dir, ".tmp-"), 0);
    assert_int_equal(files_named(f->dir, "copy.db-"), 0); /* no -wal, -shm or -journal */

    sqlite3 *db;
    assert_int_equal(sqlite3_open_v2(f->copy, &db, SQLITE_OPEN_READONLY, NULL), SQLITE_OK);
    sqlite3_stmt *q;
    assert_int_equal(sqlite3_prepare_v2(db, "PRAGMA integrity_check", -1, &q, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_step(q), SQLITE_ROW);
    assert_string_equal((const char *)sqlite3_column_text(q, 0), "ok");
    sqlite3_finalize(q);
    assert_int_equal(sqlite3_prepare_v2(db, "PRAGMA journal_mode", -1, &q, NULL), SQLITE_OK);
    assert_int_equal(sqlite3_step(q), SQLITE_ROW);
    assert_string_equal((const char *)sqlite3_column_text(q, 0), "delete");
    sqlite3_finalize(q);
    sqlite3_close(db);

    /* one committed state: the copy's raw samples are an exact prefix of the source's */
    store_reader_t *a = store_reader_open(f->live, why, sizeof why);
    store_reader_t *b = store_reader_open(f->copy, why, sizeof why);
    assert_non_null(a);
    assert_non_null(b);
    enum { MAX = 50000 };
    double *ta = malloc(MAX * sizeof *ta), *va = malloc(MAX * sizeof *va);
    double *tb = malloc(MAX * sizeof *tb), *vb = malloc(MAX * sizeof *vb);
    for (int c = 0; c < NCH; c++) {
        long na = store_raw(a, names[c], T0, T0 + 60, MAX, ta, va, why, sizeof why);
        long nb = store_raw(b, names[c], T0, T0 + 60, MAX, tb, vb, why, sizeof why);
        assert_int_equal(na, 40000);
        assert_true(nb >= 5000 && nb <= na);
        assert_int_equal(nb % 100, 0); /* whole commits only */
        if (c == 0)
            print_message("the copy holds %ld of the %ld samples written\n", nb, na);
        for (long i = 0; i < nb; i++) {
            assert_true(tb[i] == ta[i]);
            assert_true(vb[i] == va[i]);
        }
        /* and the same history over what was written before */
        store_bucket_t ba[25], bb[25];
        store_tier_t tier;
        assert_int_equal(store_history(a, names[c], T0, T0 + 5, 25, ba, &tier, why, sizeof why), 0);
        assert_int_equal(store_history(b, names[c], T0, T0 + 5, 25, bb, &tier, why, sizeof why), 0);
        for (int i = 0; i < 25; i++) {
            assert_int_equal(bb[i].count, ba[i].count);
            assert_true(bb[i].min == ba[i].min && bb[i].max == ba[i].max);
            assert_true(bb[i].mean == ba[i].mean && bb[i].rms == ba[i].rms);
        }
    }
    free(ta);
    free(va);
    free(tb);
    free(vb);
    store_reader_close(a);
    store_reader_close(b);

    /* the copy opens as a store; it was taken from a running one, so it says so */
    store_config_t cc = config(f->copy);
    s = store_open(&cc, &crashed, why, sizeof why);
    assert_non_null(s);
    assert_true(crashed);
    store_close(s, true);
}

static void test_refusals(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->live);
    char why[512] = "";
    bool crashed;
    store_t *s = store_open(&cfg, &crashed, why, sizeof why);
    assert_non_null(s);
    write_range(s, 0, 1000, 500);
    store_close(s, true);

    /* an existing destination is never replaced */
    FILE *fp = fopen(f->copy, "w");
    fputs("keep me", fp);
    fclose(fp);
    assert_int_equal(store_backup(f->live, f->copy, NULL, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "exists"));
    char got[16] = "";
    fp = fopen(f->copy, "r");
    assert_non_null(fgets(got, sizeof got, fp));
    fclose(fp);
    assert_string_equal(got, "keep me");
    unlink(f->copy);

    char p[160];
    snprintf(p, sizeof p, "%s/missing.db", f->dir);
    assert_int_equal(store_backup(p, f->copy, NULL, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "No such file"));

    /* a database without the store's tables, and a file that is no database */
    snprintf(p, sizeof p, "%s/other.db", f->dir);
    sqlite3 *db;
    assert_int_equal(sqlite3_open(p, &db), SQLITE_OK);
    assert_int_equal(sqlite3_exec(db, "CREATE TABLE x(a)", NULL, NULL, NULL), SQLITE_OK);
    sqlite3_close(db);
    assert_int_equal(store_backup(p, f->copy, NULL, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "not a torsiond database"));
    snprintf(p, sizeof p, "%s/garbage.db", f->dir);
    fp = fopen(p, "w");
    for (int i = 0; i < 512; i++)
        fputs("not sqlite ", fp);
    fclose(fp);
    int rc = store_backup(p, f->copy, NULL, why, sizeof why);
    assert_true(rc == TD_ECORRUPT || rc == TD_EINVAL);
    assert_non_null(strstr(why, "not a torsiond database"));
    assert_int_equal(store_backup(f->dir, f->copy, NULL, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "not a regular file"));

    /* a destination directory that does not exist */
    snprintf(p, sizeof p, "%s/no/such/dir/copy.db", f->dir);
    assert_true(store_backup(f->live, p, NULL, why, sizeof why) < 0);
    assert_non_null(strstr(why, "backup: create the copy"));
    assert_int_equal(files_named(f->dir, "copy.db"), 0);
    assert_int_equal(files_named(f->dir, ".tmp-"), 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(test_live_copy, setup, teardown),
        cmocka_unit_test_setup_teardown(test_refusals, setup, teardown),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
