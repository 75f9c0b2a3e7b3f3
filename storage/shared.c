/* SQLite helpers shared by the store's writer, schema and readers. */
#include "storage/internal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/err.h"

int store_td(int rc)
{
    switch (rc & 0xff) {
    case SQLITE_OK:
    case SQLITE_ROW:
    case SQLITE_DONE:
        return 0;
    case SQLITE_NOMEM:
        return TD_ENOMEM;
    case SQLITE_FULL:
        return TD_EFULL;
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
        return TD_ECORRUPT;
    case SQLITE_BUSY:
    case SQLITE_LOCKED:
        return TD_EBUSY;
    case SQLITE_FORMAT:
        return TD_EPARSE;
    case SQLITE_TOOBIG:
    case SQLITE_RANGE:
        return TD_ERANGE;
    case SQLITE_MISUSE:
    case SQLITE_MISMATCH:
    case SQLITE_CONSTRAINT:
        return TD_EINVAL;
    default:
        return TD_EIO; /* IOERR, CANTOPEN, READONLY, PERM, ... */
    }
}

/* Fills why with "what: <SQLite's message>"; returns the td_err code. */
int sql_fail(sqlite3 *db, int rc, const char *what, char *why, size_t why_len)
{
    td_why(why, why_len, "%s: %s", what, db ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
    int e = store_td(rc);
    return e ? e : TD_EIO;
}

double store_wall_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

double store_mono_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Start of the minute of t (t >= 0). */
int64_t minute_of(int64_t t)
{
    return t - t % 60;
}

/* Steps a statement that returns no rows and resets it; SQLite code. */
int step_done(sqlite3_stmt *st)
{
    int rc = sqlite3_step(st);
    sqlite3_reset(st);
    return rc == SQLITE_DONE || rc == SQLITE_ROW ? SQLITE_OK : rc;
}

void finalize_all(sqlite3_stmt **sts, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        sqlite3_finalize(sts[i]);
        sts[i] = NULL;
    }
}

bool name_ok(const char *s)
{
    size_t n = s ? strlen(s) : 0;
    if (n == 0 || n >= STORE_NAME_MAX)
        return false;
    for (size_t i = 0; i < n; i++) {
        char c = s[i];
        if (!((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
              c == '_' || c == '.' || c == '-'))
            return false;
    }
    return true;
}

/* Reads one meta value into out[len] ("" if missing). SQLite code. */
int meta_get(sqlite3 *db, const char *key, char *out, size_t len)
{
    sqlite3_stmt *st = NULL;
    out[0] = 0;
    int rc = sqlite3_prepare_v2(db, "SELECT value FROM meta WHERE key = ?1", -1, &st, NULL);
    if (rc != SQLITE_OK)
        return rc;
    sqlite3_bind_text(st, 1, key, -1, SQLITE_STATIC);
    rc = sqlite3_step(st);
    if (rc == SQLITE_ROW) {
        const unsigned char *v = sqlite3_column_text(st, 0);
        snprintf(out, len, "%s", v ? (const char *)v : "");
        rc = SQLITE_OK;
    } else if (rc == SQLITE_DONE)
        rc = SQLITE_OK;
    sqlite3_finalize(st);
    return rc;
}

void corrupt_why(const char *path, const char *detail, char *why, size_t why_len)
{
    td_why(why, why_len,
           "database %s is damaged (%s); it is not opened for writing. Keep it for analysis and "
           "start with another --db, or on what can be read of it: sqlite3 %s .dump | sed "
           "'s/^ROLLBACK; -- due to errors$/COMMIT;/' | sqlite3 NEW.db (docs/storage.md, "
           "\"Damaged files\")",
           path, detail, path);
}

agg_t agg_slice(const float *x, int from, int to)
{
    agg_t a = AGG_EMPTY;
    for (int i = from; i < to; i++) {
        double v = x[i];
        if (!isfinite(v))
            continue;
        a.count++;
        a.min = v < a.min ? v : a.min;
        a.max = v > a.max ? v : a.max;
        a.sum += v;
        a.sumsq += v * v;
    }
    return a;
}

void agg_merge(agg_t *a, const agg_t *b)
{
    a->count += b->count;
    a->min = b->min < a->min ? b->min : a->min;
    a->max = b->max > a->max ? b->max : a->max;
    a->sum += b->sum;
    a->sumsq += b->sumsq;
}

/* Whether this build reads schema version v (1 and SCHEMA_VERSION); if not,
 * why names the file and the version. */
bool version_readable(const char *path, const char *v, char *why, size_t why_len)
{
    char *end = NULL;
    long n = strtol(v, &end, 10);
    if (end != v && *end == '\0' && n >= 1 && n <= SCHEMA_VERSION)
        return true;
    td_why(why, why_len, "schema_version: file %s has \"%s\", this build reads 1 to %d", path, v,
           SCHEMA_VERSION);
    return false;
}
