/* The store's probe (store_probe, storage/store.h): on every file store_open
 * refuses it refuses with the same code class and the very same message, on
 * every file store_open accepts it accepts and reports what the open would
 * find (newest sample, crash marker, a value), and it writes nothing: the
 * directory's listing and every file's bytes (the -shm index aside, which
 * every reader of a WAL uses) are the same after it, and no lock file is
 * left where there was none. Every database lives in a mkdtemp directory. */
#include <dirent.h>
#include <math.h>
#include <setjmp.h>
#include <signal.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmocka.h>
#include <sqlite3.h>

#include "common/err.h"
#include "storage/store.h"

#define T0   1700000040.0 /* a whole minute */
#define RATE 1000.0
#define NCH  3

static const char *const names[NCH] = {"speed_rpm", "torque_Nm", "noise"};
static const char *const units[NCH] = {"rpm", "N m", "1"};

typedef struct {
    char dir[64];
    char path[128]; /* dir/t.db */
} fx_t;

static int setup(void **state)
{
    fx_t *f = calloc(1, sizeof *f);
    snprintf(f->dir, sizeof f->dir, "/tmp/test_store_probe_XXXXXX");
    if (!f || !mkdtemp(f->dir))
        return -1;
    snprintf(f->path, sizeof f->path, "%s/t.db", f->dir);
    *state = f;
    return 0;
}

static int teardown(void **state)
{
    fx_t *f = *state;
    char cmd[128];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", f->dir);
    int rc = system(cmd);
    free(f);
    return rc == 0 ? 0 : -1;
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

static store_t *open_ok(const store_config_t *cfg)
{
    char why[512] = "";
    store_t *s = store_open(cfg, NULL, why, sizeof why);
    if (!s)
        fail_msg("store_open: %s", why);
    return s;
}

/* Appends samples [from, to) at T0 + i / RATE, committing every
 * commit_every samples (0: never). */
static void write_range(store_t *s, long from, long to, long commit_every)
{
    double v[NCH];
    for (long i = from; i < to; i++) {
        for (int c = 0; c < NCH; c++)
            v[c] = 100.0 * c + sin(0.01 * (double)i);
        assert_int_equal(store_append(s, T0 + i / RATE, v), 0);
        if (commit_every && (i + 1) % commit_every == 0)
            assert_int_equal(store_commit(s), 0);
    }
}

static void sql_exec(const char *path, const char *sql)
{
    sqlite3 *db;
    assert_int_equal(sqlite3_open(path, &db), SQLITE_OK);
    sqlite3_busy_timeout(db, 2000);
    char *msg = NULL;
    if (sqlite3_exec(db, sql, NULL, NULL, &msg) != SQLITE_OK)
        fail_msg("%s: %s", sql, msg ? msg : "?");
    sqlite3_close(db);
}

/* ---- what the directory holds: names and bytes ---- */

typedef struct {
    int n;
    char name[16][256];
    char *data[16];
    long len[16];
} snap_t;

static int by_name(const void *a, const void *b)
{
    return strcmp(a, b);
}

/* The directory's entries, sorted, and the bytes of each regular file but
 * the -shm index. */
static void snap(const char *dir, snap_t *s)
{
    memset(s, 0, sizeof *s);
    DIR *d = opendir(dir);
    assert_non_null(d);
    for (struct dirent *e; (e = readdir(d));)
        if (strcmp(e->d_name, ".") && strcmp(e->d_name, "..")) {
            assert_true(s->n < 16);
            snprintf(s->name[s->n++], sizeof s->name[0], "%s", e->d_name);
        }
    closedir(d);
    qsort(s->name, (size_t)s->n, sizeof s->name[0], by_name);
    for (int i = 0; i < s->n; i++) {
        size_t k = strlen(s->name[i]);
        if (k > 4 && !strcmp(s->name[i] + k - 4, "-shm"))
            continue;
        char p[512];
        snprintf(p, sizeof p, "%s/%s", dir, s->name[i]);
        FILE *fp = fopen(p, "rb");
        assert_non_null(fp);
        fseek(fp, 0, SEEK_END);
        s->len[i] = ftell(fp);
        rewind(fp);
        s->data[i] = malloc((size_t)s->len[i] + 1);
        assert_int_equal(fread(s->data[i], 1, (size_t)s->len[i], fp), (size_t)s->len[i]);
        fclose(fp);
    }
}

static void snap_free(snap_t *s)
{
    for (int i = 0; i < s->n; i++)
        free(s->data[i]);
}

/* Fails unless the directory is as snapped in *before (which is freed). */
static void assert_unchanged(const char *dir, snap_t *before)
{
    snap_t after;
    snap(dir, &after);
    if (after.n != before->n)
        fail_msg("%d entries in %s, %d before", after.n, dir, before->n);
    for (int i = 0; i < after.n; i++) {
        assert_string_equal(after.name[i], before->name[i]);
        assert_int_equal(after.len[i], before->len[i]);
        if (before->data[i] && memcmp(after.data[i], before->data[i], (size_t)before->len[i]))
            fail_msg("%s/%s changed", dir, after.name[i]);
    }
    snap_free(&after);
    snap_free(before);
}

static bool exists(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0;
}

static void unlink_lock(const char *path)
{
    char lock[160];
    snprintf(lock, sizeof lock, "%s.lock", path);
    unlink(lock);
}

/* The probe refuses cfg's file as store_open does: rc, and why equal to
 * store_open's. The probe runs first; the directory is unchanged by it. */
static void assert_refused_alike(const char *dir, const store_config_t *cfg, int want_rc,
                                 const char *want_part)
{
    char pwhy[1024] = "", owhy[1024] = "";
    store_probe_t pr;
    snap_t before;
    snap(dir, &before);
    int rc = store_probe(cfg, "k", &pr, pwhy, sizeof pwhy);
    if (rc != want_rc)
        fail_msg("store_probe: %d (%s), want %d", rc, pwhy, want_rc);
    assert_unchanged(dir, &before);
    assert_non_null(strstr(pwhy, want_part));
    store_t *s = store_open(cfg, NULL, owhy, sizeof owhy);
    if (s)
        fail_msg("store_open accepted what the probe refused: %s", pwhy);
    assert_string_equal(pwhy, owhy);
}

/* ---- tests ---- */

/* A missing or empty file: accepted as new; nothing is created. */
static void test_new_file(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_probe_t pr;
    char why[512] = "";
    snap_t before;
    snap(f->dir, &before);
    assert_int_equal(store_probe(&cfg, "k", &pr, why, sizeof why), 0);
    assert_false(pr.exists);
    assert_true(isinf(pr.newest) && pr.newest < 0);
    assert_int_equal(pr.value_rc, TD_ENOTFOUND);
    assert_unchanged(f->dir, &before); /* no database, no lock file */
    FILE *fp = fopen(f->path, "w");
    fclose(fp);
    snap(f->dir, &before);
    assert_int_equal(store_probe(&cfg, NULL, &pr, why, sizeof why), 0);
    assert_false(pr.exists);
    assert_unchanged(f->dir, &before);
    /* bad arguments, as store_open's */
    assert_int_equal(store_probe(NULL, NULL, &pr, why, sizeof why), TD_EINVAL);
    assert_int_equal(store_probe(&cfg, NULL, NULL, why, sizeof why), TD_EINVAL);
    cfg.rate_hz = 0;
    assert_int_equal(store_probe(&cfg, NULL, &pr, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "rate_hz"));
}

/* A cleanly closed file: what store_open then finds (newest sample, no
 * crash, a value), without -wal, -shm or lock file appearing. */
static void test_clean_file(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg);
    write_range(s, 0, 2500, 500);
    assert_int_equal(store_put_value(s, "k", "simulated"), 0);
    char longv[200];
    memset(longv, 'x', sizeof longv - 1);
    longv[sizeof longv - 1] = '\0';
    assert_int_equal(store_put_value(s, "long", longv), 0);
    store_close(s, true);
    unlink_lock(f->path);
    assert_true(exists(f->path));
    char wal[160];
    snprintf(wal, sizeof wal, "%s-wal", f->path);
    assert_false(exists(wal)); /* the clean close removed it */

    store_probe_t pr;
    char why[512] = "";
    snap_t before;
    snap(f->dir, &before);
    assert_int_equal(store_probe(&cfg, "k", &pr, why, sizeof why), 0);
    assert_unchanged(f->dir, &before);
    assert_true(pr.exists);
    assert_int_equal(pr.schema_version, 3);
    assert_false(pr.crashed);
    assert_true(pr.check_done);
    assert_int_equal(pr.value_rc, 0);
    assert_string_equal(pr.value, "simulated");
    /* the newest sample as the store sees it after its open */
    s = open_ok(&cfg);
    double last = store_last_t(s);
    store_close(s, true);
    assert_true(pr.newest == last);
    assert_true(fabs(pr.newest - (T0 + 2499 / RATE)) < 1e-9);
    /* a value too long for the probe's buffer, a missing one */
    assert_int_equal(store_probe(&cfg, "long", &pr, why, sizeof why), 0);
    assert_int_equal(pr.value_rc, TD_ETOOBIG);
    assert_string_equal(pr.value, "");
    assert_int_equal(store_probe(&cfg, "none", &pr, why, sizeof why), 0);
    assert_int_equal(pr.value_rc, TD_ENOTFOUND);
    /* a check budget below 0 turns the check off, as for store_open */
    cfg.check_budget_s = -1;
    assert_int_equal(store_probe(&cfg, NULL, &pr, why, sizeof why), 0);
    assert_false(pr.check_done);
}

/* A file held by a store: refused with store_open's message naming the
 * holder's PID; the lock file keeps its bytes; free again after the close. */
static void test_locked(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg);
    write_range(s, 0, 1200, 600);
    char want[256];
    snprintf(want, sizeof want, "(pid %ld holds %s.lock)", (long)getpid(), f->path);
    assert_refused_alike(f->dir, &cfg, TD_EBUSY, want);
    store_close(s, true);
    store_probe_t pr;
    char why[512] = "";
    assert_int_equal(store_probe(&cfg, NULL, &pr, why, sizeof why), 0);
    /* the probe's shared lock was released: the store opens */
    s = open_ok(&cfg);
    store_close(s, true);
}

/* After a kill -9: the WAL's frames are read (the committed samples are
 * the newest, the crash marker is seen) and the database file, the WAL and
 * the listing are unchanged. */
static void test_crashed(void **state)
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
        store_t *s = store_open(&cfg, NULL, why, sizeof why);
        double v[NCH] = {1, 2, 3};
        for (long i = 0; s && i < 1800; i++) {
            if (store_append(s, T0 + i / RATE, v) || (i == 1499 && store_commit(s)))
                break;
            if (i == 1799)
                st = 'k';
        }
        if (write(ready[1], &st, 1) != 1)
            _exit(1);
        for (;;)
            pause();
    }
    char st = 0;
    assert_int_equal(read(ready[0], &st, 1), 1);
    close(ready[0]);
    close(ready[1]);
    kill(pid, SIGKILL);
    int status;
    assert_int_equal(waitpid(pid, &status, 0), pid);
    assert_int_equal(st, 'k');
    char wal[160];
    snprintf(wal, sizeof wal, "%s-wal", f->path);
    struct stat sb;
    assert_int_equal(stat(wal, &sb), 0);
    assert_true(sb.st_size > 0); /* the commit is in the WAL only */

    store_probe_t pr;
    char why[512] = "";
    snap_t before;
    snap(f->dir, &before);
    assert_int_equal(store_probe(&cfg, NULL, &pr, why, sizeof why), 0);
    assert_unchanged(f->dir, &before);
    assert_true(pr.exists);
    assert_true(pr.crashed);
    assert_true(fabs(pr.newest - (T0 + 1499 / RATE)) < 1e-9);
    bool crashed = false;
    store_t *s = store_open(&cfg, &crashed, why, sizeof why);
    assert_non_null(s);
    assert_true(crashed);
    assert_true(store_last_t(s) == pr.newest);
    store_close(s, true);
}

/* Files store_open refuses: the probe refuses each with the same message. */
static void test_refusals(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg);
    write_range(s, 0, 3000, 1000);
    store_close(s, true);
    /* another channel list, fewer channels, another rate */
    const char *other[NCH] = {"speed_rpm", "torque_kNm", "noise"};
    store_config_t c2 = cfg;
    c2.channels = other;
    assert_refused_alike(f->dir, &c2, TD_EINVAL, "channels[1]: file ");
    c2 = cfg;
    c2.n_channels = 2;
    assert_refused_alike(f->dir, &c2, TD_EINVAL, "channels: file ");
    c2 = cfg;
    c2.rate_hz = 500;
    assert_refused_alike(f->dir, &c2, TD_EINVAL, "rate_hz: file ");
    /* the channels table edited (as with the sqlite3 shell) */
    sql_exec(f->path, "UPDATE channels SET name = 'speed_Hz' WHERE id = 0");
    assert_refused_alike(f->dir, &cfg, TD_EINVAL, "channels[0]: file ");
    sql_exec(f->path, "UPDATE channels SET name = 'speed_rpm' WHERE id = 0");
    /* a newer schema */
    sql_exec(f->path, "UPDATE meta SET value = '4' WHERE key = 'schema_version'");
    assert_refused_alike(f->dir, &cfg, TD_ENOTSUP, "schema_version: file ");
    /* version 1 is accepted (store_open upgrades it); the probe leaves it at 1 */
    sql_exec(f->path, "UPDATE meta SET value = '1' WHERE key = 'schema_version'");
    store_probe_t pr;
    char why[512] = "";
    assert_int_equal(store_probe(&cfg, NULL, &pr, why, sizeof why), 0);
    assert_int_equal(pr.schema_version, 1);
    sql_exec(f->path, "UPDATE meta SET value = '3' WHERE key = 'schema_version'");
    /* tables that are not the store's */
    char foreign[160];
    snprintf(foreign, sizeof foreign, "%s/foreign.db", f->dir);
    sql_exec(foreign, "CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT);"
                      "CREATE TABLE raw(x)");
    c2 = config(foreign);
    assert_refused_alike(f->dir, &c2, TD_EIO, "not a torsiond store");
    /* not a database at all, checked or not */
    char junk[160];
    snprintf(junk, sizeof junk, "%s/junk.db", f->dir);
    FILE *fp = fopen(junk, "w");
    fputs("this is not an SQLite file, just some text that is long enough to be read", fp);
    fclose(fp);
    c2 = config(junk);
    assert_refused_alike(f->dir, &c2, TD_ECORRUPT, "is damaged (");
    c2.check_budget_s = -1;
    assert_refused_alike(f->dir, &c2, TD_ECORRUPT, "is damaged (");
}

/* Damaged copies: each one store_open refuses, the probe refuses with the
 * same message; each one it opens, the probe accepts. */
static void test_damaged(void **state)
{
    fx_t *f = *state;
    store_config_t cfg = config(f->path);
    store_t *s = open_ok(&cfg);
    write_range(s, 0, 20000, 1000);
    assert_int_equal(store_event(s, T0, "start", "a start"), 0);
    store_close(s, true);
    struct stat sb;
    assert_int_equal(stat(f->path, &sb), 0);
    char copy[160], cmd[512];
    snprintf(copy, sizeof copy, "%s/bad.db", f->dir);
    int refused = 0;
    for (int k = 0; k < 6; k++) {
        snprintf(cmd, sizeof cmd, "rm -f '%s'*; cp '%s' '%s'", copy, f->path, copy);
        assert_int_equal(system(cmd), 0);
        FILE *fp = fopen(copy, "r+b");
        assert_non_null(fp);
        if (k < 2) { /* truncated */
            fclose(fp);
            assert_int_equal(truncate(copy, k ? sb.st_size / 2 : 100), 0);
        } else { /* bytes over pages 2.. (b-tree headers, cells) */
            long page = 16384, at = (k - 1) * page + (k == 5 ? 1000 : 0);
            fseek(fp, at, SEEK_SET);
            for (int i = 0; i < 200; i++)
                fputc((i * 37 + k) & 0xff, fp);
            fclose(fp);
        }
        store_config_t c2 = config(copy);
        char pwhy[1024] = "", owhy[1024] = "";
        store_probe_t pr;
        snap_t before;
        snap(f->dir, &before);
        int rc = store_probe(&c2, NULL, &pr, pwhy, sizeof pwhy);
        assert_unchanged(f->dir, &before);
        store_t *o = store_open(&c2, NULL, owhy, sizeof owhy);
        if (o) {
            if (rc)
                fail_msg("copy %d: store_open accepted what the probe refused: %s", k, pwhy);
            store_close(o, true);
        } else {
            refused++;
            if (rc != TD_ECORRUPT || strcmp(pwhy, owhy))
                fail_msg("copy %d: probe %d '%s', store_open '%s'", k, rc, pwhy, owhy);
            assert_non_null(strstr(pwhy, "is damaged"));
        }
    }
    assert_true(refused >= 3);
}

/* A path that a URI would misread ('?', '#', '%', a relative path). */
static void test_odd_paths(void **state)
{
    fx_t *f = *state;
    char p[192];
    snprintf(p, sizeof p, "%s/a?b#c%%20d.db", f->dir);
    store_config_t cfg = config(p);
    store_t *s = open_ok(&cfg);
    write_range(s, 0, 1500, 0);
    store_close(s, true);
    store_probe_t pr;
    char why[512] = "";
    assert_int_equal(store_probe(&cfg, NULL, &pr, why, sizeof why), 0);
    assert_true(pr.exists);
    assert_true(fabs(pr.newest - (T0 + 1499 / RATE)) < 1e-9);
    char cwd[512];
    assert_non_null(getcwd(cwd, sizeof cwd));
    assert_int_equal(chdir(f->dir), 0);
    cfg = config("a?b#c%20d.db");
    assert_int_equal(store_probe(&cfg, NULL, &pr, why, sizeof why), 0);
    assert_true(pr.exists);
    assert_int_equal(chdir(cwd), 0);
}

int main(void)
{
#define T(fn) cmocka_unit_test_setup_teardown(fn, setup, teardown)
    const struct CMUnitTest tests[] = {
        T(test_new_file), T(test_clean_file), T(test_locked),       T(test_crashed),
        T(test_refusals), T(test_damaged),    T(test_odd_paths),
    };
#undef T
    return cmocka_run_group_tests(tests, NULL, NULL);
}
