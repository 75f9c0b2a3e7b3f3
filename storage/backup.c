/* store_backup: SQLite's online backup of a live store into a new file,
 * checked, synced, and linked into place (docs/storage.md, "Backup"). */
#include "storage/backup.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "common/err.h"
#include "storage/internal.h"

#define BACKUP_BUSY_TRIES 200 /* 10 ms apart: a source locked for 2 s is refused */

/* fsync of a path (a file, or the directory of one) */
static int sync_path(const char *path, bool dir_of)
{
    char d[4096];
    if (dir_of) {
        snprintf(d, sizeof d, "%s", path);
        char *slash = strrchr(d, '/');
        if (!slash)
            snprintf(d, sizeof d, ".");
        else if (slash == d)
            d[1] = '\0';
        else
            *slash = '\0';
        path = d;
    }
    int fd = open(path, O_RDONLY | O_CLOEXEC | (dir_of ? O_DIRECTORY : 0));
    if (fd < 0)
        return -1;
    int rc = fsync(fd);
    close(fd);
    return rc;
}

/* The first row of PRAGMA integrity_check: "ok" or the first problem. */
static int check_copy(sqlite3 *db, char *why, size_t why_len)
{
    sqlite3_stmt *q;
    int rc = sqlite3_prepare_v2(db, "PRAGMA integrity_check", -1, &q, NULL);
    if (rc != SQLITE_OK)
        return sql_fail(db, rc, "backup: integrity_check", why, why_len);
    rc = sqlite3_step(q);
    const char *v = rc == SQLITE_ROW ? (const char *)sqlite3_column_text(q, 0) : NULL;
    int out = 0;
    if (rc != SQLITE_ROW)
        out = sql_fail(db, rc, "backup: integrity_check", why, why_len);
    else if (!v || strcmp(v, "ok")) {
        td_why(why, why_len, "backup: the copy fails integrity_check: %s", v ? v : "(null)");
        out = TD_ECORRUPT;
    }
    sqlite3_finalize(q);
    return out;
}

/* src must hold the store's meta table with a schema version */
static int check_source(sqlite3 *db, const char *src, char *why, size_t why_len)
{
    sqlite3_stmt *q;
    int rc = sqlite3_prepare_v2(db, "SELECT value FROM meta WHERE key = 'schema_version'", -1, &q,
                                NULL);
    if (rc != SQLITE_OK) {
        int e = store_td(rc);
        td_why(why, why_len, "backup: %s: not a torsiond database (%s)", src, sqlite3_errmsg(db));
        return e == TD_ECORRUPT || e == TD_EBUSY ? e : TD_EINVAL;
    }
    rc = sqlite3_step(q);
    sqlite3_finalize(q);
    if (rc != SQLITE_ROW) {
        td_why(why, why_len, "backup: %s: not a torsiond database (no schema_version)", src);
        return TD_EINVAL;
    }
    return 0;
}

static double mono_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int store_backup(const char *src, const char *dst, store_backup_stats_t *st, char *why,
                 size_t why_len)
{
    double t0 = mono_s();
    struct stat sb;
    if (lstat(dst, &sb) == 0) {
        td_why(why, why_len, "backup: %s exists: remove it or choose another path", dst);
        return TD_ECONFLICT;
    }
    if (stat(src, &sb) != 0) {
        td_why(why, why_len, "backup: %s: %s", src, strerror(errno));
        return TD_EINVAL;
    }
    if (!S_ISREG(sb.st_mode)) {
        td_why(why, why_len, "backup: %s: not a regular file", src);
        return TD_EINVAL;
    }
    char tmp[4096], journal[4200];
    snprintf(tmp, sizeof tmp, "%s.tmp-%ld", dst, (long)getpid());
    snprintf(journal, sizeof journal, "%s-journal", tmp);
    sqlite3 *from = NULL, *to = NULL;
    int out = 0, rc = sqlite3_open_v2(src, &from, SQLITE_OPEN_READONLY, NULL);
    if (rc != SQLITE_OK) {
        out = sql_fail(from, rc, "backup: open the source", why, why_len);
        goto out_close;
    }
    sqlite3_busy_timeout(from, BUSY_TIMEOUT_MS);
    if ((out = check_source(from, src, why, why_len)) != 0)
        goto out_close;
    unlink(tmp); /* what a killed backup of the same pid left */
    rc = sqlite3_open_v2(tmp, &to, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE, NULL);
    if (rc != SQLITE_OK) {
        out = sql_fail(to, rc, "backup: create the copy", why, why_len);
        goto out_remove;
    }
    sqlite3_backup *b = sqlite3_backup_init(to, "main", from, "main");
    if (!b) {
        out = sql_fail(to, sqlite3_errcode(to), "backup", why, why_len);
        goto out_remove;
    }
    /* one step of every page: one read transaction, so one consistent state
     * (steps of fewer pages restart whenever the writer commits) */
    for (int i = 0; (rc = sqlite3_backup_step(b, -1)) == SQLITE_BUSY || rc == SQLITE_LOCKED; i++) {
        if (i == BACKUP_BUSY_TRIES)
            break;
        struct timespec ms10 = {0, 10000000};
        nanosleep(&ms10, NULL);
    }
    long long pages = sqlite3_backup_pagecount(b);
    sqlite3_backup_finish(b);
    if (rc != SQLITE_DONE) {
        out = store_td(rc) ? store_td(rc) : TD_EIO;
        td_why(why, why_len, "backup: copying %s: %s", src, sqlite3_errstr(rc));
        goto out_remove;
    }
    /* a single file to keep; the store switches a copy it opens back to WAL */
    rc = sqlite3_exec(to, "PRAGMA journal_mode=DELETE", NULL, NULL, NULL);
    if (rc != SQLITE_OK) {
        out = sql_fail(to, rc, "backup: journal_mode of the copy", why, why_len);
        goto out_remove;
    }
    if ((out = check_copy(to, why, why_len)) != 0)
        goto out_remove;
    rc = sqlite3_close(to);
    to = NULL;
    if (rc != SQLITE_OK) {
        td_why(why, why_len, "backup: closing the copy: %s", sqlite3_errstr(rc));
        out = TD_EIO;
        goto out_remove;
    }
    if (sync_path(tmp, false) != 0 || stat(tmp, &sb) != 0) {
        td_why(why, why_len, "backup: syncing %s: %s", tmp, strerror(errno));
        out = errno == ENOSPC ? TD_EFULL : TD_EIO;
        goto out_remove;
    }
    if (link(tmp, dst) != 0) { /* never replaces: a dst made meanwhile stays */
        int e = errno;
        td_why(why, why_len, "backup: %s: %s", dst,
               e == EEXIST ? "exists: remove it or choose another path" : strerror(e));
        out = e == EEXIST ? TD_ECONFLICT : TD_EIO;
        goto out_remove;
    }
    unlink(tmp);
    sync_path(dst, true);
    if (st)
        *st = (store_backup_stats_t){pages, (long long)sb.st_size, mono_s() - t0};
    goto out_close;

out_remove:
    sqlite3_close(to);
    to = NULL;
    unlink(tmp);
    unlink(journal);
out_close:
    sqlite3_close(to);
    sqlite3_close(from);
    return out;
}
