/* Opening the store: configuration checks, the schema (created, checked,
 * upgraded from versions 1 and 2), repair of what a crash leaves, pragmas; and the
 * probe, which takes the same decisions on a file without writing to it. */
#include "storage/internal.h"

#include <errno.h>
#include <fcntl.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/file.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "common/buf.h"
#include "common/err.h"

/* Cold reads of this VM's disk ran at 75 MB/s (docs/storage.md): a file up
 * to check_budget_s times this gets the whole quick_check. */
#define CHECK_RATE_BYTES_S (50.0 * 1024 * 1024)

static int check_config(const store_config_t *cfg, char *why, size_t why_len)
{
    if (!cfg) {
        td_why(why, why_len, "cfg: NULL");
        return TD_EINVAL;
    }
    if (!cfg->path || !cfg->path[0]) {
        td_why(why, why_len, "path: empty");
        return TD_EINVAL;
    }
    if (cfg->n_channels < 1 || cfg->n_channels > STORE_MAX_CHANNELS || !cfg->channels) {
        td_why(why, why_len, "n_channels: must be in [1, %d]", STORE_MAX_CHANNELS);
        return TD_EINVAL;
    }
    if (!(cfg->rate_hz > 0 && cfg->rate_hz <= RATE_MAX_HZ)) {
        td_why(why, why_len, "rate_hz: must be in (0, %g]", RATE_MAX_HZ);
        return TD_EINVAL;
    }
    if (isnan(cfg->check_budget_s)) {
        td_why(why, why_len, "check_budget_s: not a number");
        return TD_EINVAL;
    }
    const double ret[4] = {cfg->retention_raw_s, cfg->retention_1s_s, cfg->retention_1m_s,
                           cfg->retention_cm_s};
    static const char *const ret_name[4] = {"retention_raw_s", "retention_1s_s", "retention_1m_s",
                                            "retention_cm_s"};
    for (int k = 0; k < 4; k++)
        if (isnan(ret[k])) {
            td_why(why, why_len, "%s: not a number", ret_name[k]);
            return TD_EINVAL;
        }
    for (int i = 0; i < cfg->n_channels; i++) {
        if (!name_ok(cfg->channels[i])) {
            td_why(why, why_len, "channels[%d]: must be 1 to %d characters of [A-Za-z0-9_.-]", i,
                   STORE_NAME_MAX - 1);
            return TD_EINVAL;
        }
        for (int j = 0; j < i; j++)
            if (!strcmp(cfg->channels[i], cfg->channels[j])) {
                td_why(why, why_len, "channels[%d]: duplicate \"%s\"", i, cfg->channels[i]);
                return TD_EINVAL;
            }
        if (cfg->units && cfg->units[i] && strlen(cfg->units[i]) >= STORE_NAME_MAX) {
            td_why(why, why_len, "units[%d]: longer than %d characters", i, STORE_NAME_MAX - 1);
            return TD_EINVAL;
        }
    }
    return 0;
}

/* A new file: the channel rows and the static meta keys (tables exist). */
static int fill_schema(store_t *s, const store_config_t *cfg, char *why, size_t why_len)
{
    sqlite3_stmt *st = NULL;
    int rc = sqlite3_prepare_v2(s->db, "INSERT INTO channels(id, name, unit) VALUES(?1, ?2, ?3)",
                                -1, &st, NULL);
    buf_t list = BUF_INIT;
    for (int c = 0; rc == SQLITE_OK && c < cfg->n_channels; c++) {
        sqlite3_bind_int(st, 1, c);
        sqlite3_bind_text(st, 2, cfg->channels[c], -1, SQLITE_STATIC);
        sqlite3_bind_text(st, 3, cfg->units && cfg->units[c] ? cfg->units[c] : "", -1,
                          SQLITE_STATIC);
        rc = step_done(st);
        buf_printf(&list, "%s%s", c ? "," : "", cfg->channels[c]);
    }
    sqlite3_finalize(st);
    if (rc != SQLITE_OK)
        return sql_fail(s->db, rc, "schema: channels", why, why_len);
    char buf[64];
    snprintf(buf, sizeof buf, "%d", SCHEMA_VERSION);
    rc = meta_set(s, "schema_version", buf);
    if (rc == SQLITE_OK)
        rc = buf_error(&list) ? SQLITE_NOMEM : meta_set(s, "channels", buf_str(&list));
    buf_reset(&list);
    snprintf(buf, sizeof buf, "%.17g", cfg->rate_hz);
    if (rc == SQLITE_OK)
        rc = meta_set(s, "rate_hz", buf);
    if (rc == SQLITE_OK)
        rc = meta_set(s, "closed_at", "");
    return rc == SQLITE_OK ? 0 : sql_fail(s->db, rc, "schema: meta", why, why_len);
}

/* 16 hex digits from the kernel's random source (time and PID if it fails). */
static void new_id(char out[24])
{
    uint64_t x = 0;
    if (getrandom(&x, sizeof x, GRND_NONBLOCK) != (ssize_t)sizeof x)
        x = (uint64_t)time(NULL) * 0x9e3779b97f4a7c15ull ^ (uint64_t)getpid() ^
            (uint64_t)(store_mono_now() * 1e9);
    snprintf(out, 24, "%016llx", (unsigned long long)x);
}

/* The file's id (meta db_id), drawn now if the file has none. SQLite code. */
static int ensure_id(store_t *s)
{
    int rc = meta_get(s->db, "db_id", s->db_id, sizeof s->db_id);
    if (rc != SQLITE_OK || s->db_id[0])
        return rc;
    new_id(s->db_id);
    return meta_set(s, "db_id", s->db_id);
}

/* The refusal of PATH.lock that flock would not give (errno e from flock,
 * fd open on the lock file, closed here): EWOULDBLOCK names the holder's
 * PID, read from the file. TD_EBUSY or TD_EIO with why. Shared by store_open
 * and store_probe, so that both refuse with one message. */
static int lock_refused(int fd, int e, const char *path, const char *lock, char *why,
                        size_t why_len)
{
    char text[24] = "", pid[24] = "";
    ssize_t n = pread(fd, text, sizeof text - 1, 0);
    for (ssize_t i = 0, k = 0; i < n && text[i] >= '0' && text[i] <= '9'; i++)
        pid[k++] = text[i];
    close(fd);
    if (e == EWOULDBLOCK) {
        td_why(why, why_len,
               "database %s is in use by another process (pid %s holds %s): stop it, or use "
               "another database file",
               path, pid[0] ? pid : "unknown", lock);
        return TD_EBUSY;
    }
    td_why(why, why_len, "open %s: cannot lock %s: %s", path, lock, strerror(e));
    return TD_EIO;
}

/* Takes PATH.lock: flock(LOCK_EX | LOCK_NB), then writes this process's PID
 * into it for the one that will be refused. Nothing else is touched before;
 * the file stays (removing it would race with the next writer). */
static int take_lock(store_t *s, const char *path, char *why, size_t why_len)
{
    buf_t lp = BUF_INIT;
    buf_printf(&lp, "%s.lock", path);
    if (buf_error(&lp)) {
        td_why(why, why_len, "store: out of memory");
        return TD_ENOMEM;
    }
    const char *lock = buf_str(&lp);
    int err = 0, fd = open(lock, O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (fd < 0) {
        td_why(why, why_len, "open %s: cannot create the lock file %s: %s", path, lock,
               strerror(errno));
        err = TD_EIO;
    } else if (flock(fd, LOCK_EX | LOCK_NB) != 0) {
        err = lock_refused(fd, errno, path, lock, why, why_len);
    } else {
        char pid[24];
        int n = snprintf(pid, sizeof pid, "%ld\n", (long)getpid());
        if (ftruncate(fd, 0) != 0 || pwrite(fd, pid, (size_t)n, 0) != n) {
            /* the lock holds without it: the PID only helps the message of a refused start */
        }
        s->lock_fd = fd;
    }
    buf_reset(&lp);
    return err;
}

/* Whether another process holds PATH.lock, as take_lock would find, without
 * taking it: a missing lock file is left missing (nobody holds it; store_open
 * would create it), an existing one is opened without O_CREAT, locked shared
 * without waiting and released at once. 0, or take_lock's refusal. */
static int try_lock(const char *path, char *why, size_t why_len)
{
    buf_t lp = BUF_INIT;
    buf_printf(&lp, "%s.lock", path);
    if (buf_error(&lp)) {
        td_why(why, why_len, "store: out of memory");
        return TD_ENOMEM;
    }
    const char *lock = buf_str(&lp);
    int err = 0, fd = open(lock, O_RDWR | O_CLOEXEC | O_NOCTTY | O_NONBLOCK);
    if (fd < 0) {
        if (errno != ENOENT) {
            td_why(why, why_len, "open %s: cannot create the lock file %s: %s", path, lock,
                   strerror(errno));
            err = TD_EIO;
        }
    } else if (flock(fd, LOCK_SH | LOCK_NB) != 0) {
        err = lock_refused(fd, errno, path, lock, why, why_len);
    } else {
        flock(fd, LOCK_UN);
        close(fd);
    }
    buf_reset(&lp);
    return err;
}

/* Collects the rows of a quick_check: the first problem and their number. */
static int run_check(sqlite3 *db, const char *sql, buf_t *first, int *problems)
{
    sqlite3_stmt *st = NULL;
    int rc = sqlite3_prepare_v2(db, sql, -1, &st, NULL);
    if (rc != SQLITE_OK)
        return rc;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW) {
        const char *m = (const char *)sqlite3_column_text(st, 0);
        /* a row may hold several lines, the first naming the schema ("*** in database main ***") */
        for (const char *line = m; line && *line && strcmp(m, "ok");) {
            size_t n = strcspn(line, "\n");
            if (strncmp(line, "*** ", 4)) {
                if (!*problems)
                    buf_printf(first, "%.*s", (int)n, line);
                ++*problems;
            }
            line += n + (line[n] == '\n');
        }
    }
    sqlite3_finalize(st);
    return rc == SQLITE_DONE ? SQLITE_OK : rc;
}

/* Checks an existing file before anything is written to it: the whole
 * PRAGMA quick_check when the file is small enough to be read within
 * budget_s at CHECK_RATE_BYTES_S, else the quick_check of the small tables
 * (SQLite 3.40 cannot interrupt a check once it runs: the budget has to be
 * kept by choosing what to check). Shared by store_open and store_probe.
 * 0 (*check_done says whether all of the file was checked, *check_s how long
 * it took), TD_ECORRUPT with why, or another code. */
static int check_file(sqlite3 *db, const char *path, long long bytes, double budget_s,
                      double *check_s, bool *check_done, char *why, size_t why_len)
{
    double t0 = store_mono_now();
    buf_t first = BUF_INIT;
    int problems = 0, rc;
    bool whole = (double)bytes <= budget_s * CHECK_RATE_BYTES_S;
    if (whole)
        rc = run_check(db, "PRAGMA quick_check(10)", &first, &problems);
    else {
        static const char *const small[] = {"meta", "channels", "events", "audit", "rollup_1m"};
        rc = SQLITE_OK;
        for (size_t i = 0; rc == SQLITE_OK && !problems && i < sizeof small / sizeof *small; i++) {
            char sql[64];
            snprintf(sql, sizeof sql, "PRAGMA quick_check(%s)", small[i]);
            rc = run_check(db, sql, &first, &problems);
            if (rc == SQLITE_ERROR) /* no such table: a file from elsewhere, found below */
                rc = SQLITE_OK;
        }
    }
    *check_s = store_mono_now() - t0;
    *check_done = whole && rc == SQLITE_OK && !problems;
    int err = 0;
    if (problems) {
        buf_t d = BUF_INIT;
        buf_printf(&d, "quick_check: %.100s", buf_error(&first) ? "(no memory)" : buf_str(&first));
        if (problems > 1)
            buf_printf(&d, "; %s%d more", problems >= 10 ? "at least " : "", problems - 1);
        corrupt_why(path, buf_error(&d) ? "quick_check failed" : buf_str(&d), why, why_len);
        buf_reset(&d);
        err = TD_ECORRUPT;
    } else if (store_td(rc) == TD_ECORRUPT) {
        corrupt_why(path, sqlite3_errmsg(db), why, why_len);
        err = TD_ECORRUPT;
    } else if (rc != SQLITE_OK) {
        char what[320];
        snprintf(what, sizeof what, "open %s: quick_check", path);
        err = sql_fail(db, rc, what, why, why_len);
    }
    buf_reset(&first);
    return err;
}

/* Schema 1 to 2, inside store_open's transaction (all or nothing): rollup_1s
 * rebuilt with its key channel first (the rows are kept as they are). */
static int upgrade_v1(store_t *s, char *why, size_t why_len)
{
    static const char sql[] =
        "CREATE TABLE rollup_1s_v2(channel INTEGER NOT NULL, t INTEGER NOT NULL,"
        " count INTEGER NOT NULL, min REAL, max REAL, sum REAL, sumsq REAL,"
        " PRIMARY KEY(channel, t)) WITHOUT ROWID;"
        "INSERT INTO rollup_1s_v2 SELECT channel, t, count, min, max, sum, sumsq FROM rollup_1s;"
        "DROP TABLE rollup_1s;"
        "ALTER TABLE rollup_1s_v2 RENAME TO rollup_1s;"
        "UPDATE meta SET value = '2' WHERE key = 'schema_version';";
    char *msg = NULL;
    int rc = sqlite3_exec(s->db, sql, NULL, NULL, &msg);
    if (rc != SQLITE_OK) {
        td_why(why, why_len, "schema_version: upgrading the file from 1 to 2: %s",
               msg ? msg : sqlite3_errstr(rc));
        sqlite3_free(msg);
        return store_td(rc) ? store_td(rc) : TD_EIO;
    }
    return 0;
}

/* Schema 2 to 3, inside store_open's transaction: the condition-monitoring
 * series' tables, empty. */
static int upgrade_v2(store_t *s, char *why, size_t why_len)
{
    static const char sql[] = STORE_CM_SCHEMA_SQL
        "UPDATE meta SET value = '3' WHERE key = 'schema_version';";
    char *msg = NULL;
    int rc = sqlite3_exec(s->db, sql, NULL, NULL, &msg);
    if (rc != SQLITE_OK) {
        td_why(why, why_len, "schema_version: upgrading the file from 2 to 3: %s",
               msg ? msg : sqlite3_errstr(rc));
        sqlite3_free(msg);
        return store_td(rc) ? store_td(rc) : TD_EIO;
    }
    return 0;
}

/* An existing file, read only (store_open upgrades a version-1 or -2 file after):
 * a schema version this build reads (*version), the rate and the channel
 * names in order, and the clean-shutdown marker (*crashed). Shared by
 * store_open and store_probe. */
static int check_schema(sqlite3 *db, const store_config_t *cfg, int *version, bool *crashed,
                        char *why, size_t why_len)
{
    char v[64];
    int rc = meta_get(db, "schema_version", v, sizeof v);
    if (rc != SQLITE_OK)
        return sql_fail(db, rc, "meta", why, why_len);
    if (!version_readable(cfg->path, v, why, why_len))
        return TD_ENOTSUP;
    *version = atoi(v);
    rc = meta_get(db, "rate_hz", v, sizeof v);
    if (rc != SQLITE_OK)
        return sql_fail(db, rc, "meta", why, why_len);
    if (strtod(v, NULL) != cfg->rate_hz) {
        td_why(why, why_len, "rate_hz: file %s has %s, config %g", cfg->path, v, cfg->rate_hz);
        return TD_EINVAL;
    }
    sqlite3_stmt *st = NULL;
    rc = sqlite3_prepare_v2(db, "SELECT id, name FROM channels ORDER BY id", -1, &st, NULL);
    if (rc != SQLITE_OK)
        return sql_fail(db, rc, "channels", why, why_len);
    int n = 0, err = 0;
    while (!err && (rc = sqlite3_step(st)) == SQLITE_ROW) {
        const char *name = (const char *)sqlite3_column_text(st, 1);
        if (sqlite3_column_int(st, 0) != n) {
            td_why(why, why_len, "channels: ids in file %s are not 0..n-1", cfg->path);
            err = TD_EPARSE;
        } else if (n >= cfg->n_channels) {
            td_why(why, why_len, "channels: file %s has more than the %d of the config (\"%s\")",
                   cfg->path, cfg->n_channels, name ? name : "");
            err = TD_EINVAL;
        } else if (!name || strcmp(name, cfg->channels[n])) {
            td_why(why, why_len, "channels[%d]: file %s has \"%s\", config \"%s\"", n, cfg->path,
                   name ? name : "", cfg->channels[n]);
            err = TD_EINVAL;
        }
        n++;
    }
    sqlite3_finalize(st);
    if (err)
        return err;
    if (rc != SQLITE_DONE)
        return sql_fail(db, rc, "channels", why, why_len);
    if (n != cfg->n_channels) {
        td_why(why, why_len, "channels: file %s has %d, config %d (\"%s\" missing)", cfg->path, n,
               cfg->n_channels, cfg->channels[n]);
        return TD_EINVAL;
    }
    rc = meta_get(db, "clean_shutdown", v, sizeof v);
    if (rc != SQLITE_OK)
        return sql_fail(db, rc, "meta", why, why_len);
    *crashed = strcmp(v, "1") != 0;
    return 0;
}

/* The rows of the file's newest seconds: every chunk that can hold the
 * newest sample (a chunk spans less than 3 s), of every channel. Bounded
 * work whatever the size of the file: max(t0) and the range are read on
 * raw's key, which is time first (a per-channel "newest chunk" would scan
 * the whole table for a channel without chunks, as a rig's unused channel). */
#define NEWEST_SECOND_SQL "SELECT max(t0) FROM raw"
#define NEWEST_ROWS_SQL   "SELECT channel, t0, off, n, data FROM raw WHERE t0 >= ?1"

/* The file's newest second (*g, -1 when raw is empty) and its newest sample
 * (*end, Unix s: the last slot of the chunks from *g - 2 on; -INFINITY when
 * empty), what store_last_t reports after store_open. When fn is not NULL
 * it is called with each row of second *g (its channel, n and data) with
 * the statement still on it. SQLite code. Shared by store_open (repair) and
 * store_probe. */
static int newest_rows(sqlite3 *db, double rate, int64_t *g, double *end,
                       int (*fn)(void *ctx, int c, int n, const void *blob, int bytes), void *ctx)
{
    *g = -1;
    *end = -INFINITY;
    sqlite3_stmt *st = NULL;
    int rc = sqlite3_prepare_v2(db, NEWEST_SECOND_SQL, -1, &st, NULL);
    if (rc == SQLITE_OK && (rc = sqlite3_step(st)) == SQLITE_ROW) {
        if (sqlite3_column_type(st, 0) != SQLITE_NULL)
            *g = sqlite3_column_int64(st, 0);
        rc = SQLITE_OK;
    }
    sqlite3_finalize(st);
    st = NULL;
    if (rc != SQLITE_OK || *g < 0)
        return rc;
    rc = sqlite3_prepare_v2(db, NEWEST_ROWS_SQL, -1, &st, NULL);
    if (rc == SQLITE_OK)
        sqlite3_bind_int64(st, 1, *g - 2);
    while (rc == SQLITE_OK && (rc = sqlite3_step(st)) == SQLITE_ROW) {
        int c = sqlite3_column_int(st, 0), n = sqlite3_column_int(st, 3);
        int64_t t0 = sqlite3_column_int64(st, 1);
        double e = (double)t0 + sqlite3_column_double(st, 2) + (n - 1) / rate;
        *end = e > *end ? e : *end;
        rc = SQLITE_OK;
        if (fn && t0 == *g)
            rc = fn(ctx, c, n, sqlite3_column_blob(st, 4), sqlite3_column_bytes(st, 4));
    }
    sqlite3_finalize(st);
    return rc == SQLITE_DONE ? SQLITE_OK : rc;
}

/* The 1 s row of one chunk of the newest second, rebuilt from the chunk. */
static int repair_second(void *ctx, int c, int n, const void *blob, int bytes)
{
    store_t *s = ctx;
    if (c < 0 || c >= s->nch)
        return SQLITE_OK;
    float *x = s->buf + (size_t)c * s->cap;
    if (n < 1 || n >= s->cap || !blob || codec_decode(blob, (size_t)bytes, n, x))
        return SQLITE_OK; /* unreadable: the readers skip it */
    agg_t a = agg_slice(x, 0, n);
    return a.count > 0 ? bind_rollup(s->st[W_R1S], c, s->file_t0, &a) : SQLITE_OK;
}

/* Rebuilds what a crash can leave behind (idempotent after a clean close):
 * the 1 s rows of the newest second (store_append writes them only when a
 * second completes) and the 1 min rows from the minute before its minute on
 * (written once a minute). Also finds where appends continue. store_insert
 * leaves every tier complete at each commit: this is the appends' repair. */
static int repair(store_t *s, char *why, size_t why_len)
{
    sqlite3_stmt *last_1m = NULL, *redo_1m = NULL;
    int64_t g;
    double end;
    int rc = newest_rows(s->db, s->rate, &g, &end, NULL, NULL);
    s->file_t0 = g;
    s->last_t = end;
    if (rc == SQLITE_OK && g >= 0)
        rc = newest_rows(s->db, s->rate, &g, &end, repair_second, s);
    if (rc == SQLITE_OK)
        rc = sqlite3_prepare_v2(s->db, "SELECT max(t) FROM rollup_1m WHERE channel = ?1", -1,
                                &last_1m, NULL);
    if (rc == SQLITE_OK)
        rc =
            sqlite3_prepare_v2(s->db,
                               "INSERT OR REPLACE INTO rollup_1m(channel, t, count, min, max, sum,"
                               " sumsq) SELECT channel, t - t % 60, sum(count), min(min), max(max),"
                               " sum(sum), sum(sumsq) FROM rollup_1s WHERE channel = ?1 AND"
                               " t >= ?2 GROUP BY t - t % 60",
                               -1, &redo_1m, NULL);
    /* rebuilding a minute needs all of its seconds in the 1 s tier */
    bool redo_minutes = !(s->retention[1] > 0 && s->retention[1] < 120);
    for (int c = 0; rc == SQLITE_OK && redo_minutes && c < s->nch; c++) {
        /* a crash loses at most the minute of the newest second and the one before;
         * older minutes are complete (bounded work however old the newest 1 min row) */
        bool have = g >= 0;
        int64_t from = have ? minute_of(g) - 60 : 0;
        sqlite3_bind_int(last_1m, 1, c);
        if ((rc = sqlite3_step(last_1m)) == SQLITE_ROW &&
            sqlite3_column_type(last_1m, 0) != SQLITE_NULL) {
            int64_t m = sqlite3_column_int64(last_1m, 0);
            from = !have || m > from ? m : from;
            have = true;
        }
        rc = rc == SQLITE_ROW || rc == SQLITE_DONE ? SQLITE_OK : rc;
        sqlite3_reset(last_1m);
        if (have && rc == SQLITE_OK) {
            sqlite3_bind_int(redo_1m, 1, c);
            sqlite3_bind_int64(redo_1m, 2, from);
            rc = step_done(redo_1m);
        }
    }
    sqlite3_finalize(last_1m);
    sqlite3_finalize(redo_1m);
    return rc == SQLITE_OK ? 0 : sql_fail(s->db, rc, "repair", why, why_len);
}

/* Runs a pragma and compares its single result with want (when non-NULL). */
static int pragma(sqlite3 *db, const char *sql, const char *want, char *why, size_t why_len)
{
    sqlite3_stmt *st = NULL;
    int rc = sqlite3_prepare_v2(db, sql, -1, &st, NULL);
    if (rc != SQLITE_OK)
        return sql_fail(db, rc, sql, why, why_len);
    rc = sqlite3_step(st);
    int err = 0;
    if (rc == SQLITE_ROW && want) {
        const char *got = (const char *)sqlite3_column_text(st, 0);
        if (!got || strcmp(got, want)) {
            td_why(why, why_len, "%s: got \"%s\", need \"%s\"", sql, got ? got : "", want);
            err = TD_ENOTSUP;
        }
    } else if (rc != SQLITE_ROW && rc != SQLITE_DONE)
        err = sql_fail(db, rc, sql, why, why_len);
    sqlite3_finalize(st);
    return err;
}

/* Smallest page size whose b-tree cells hold a whole second of raw samples
 * without overflow pages (cells up to (P - 12) * 64 / 255 - 23 bytes). */
static int page_size_for(double rate_hz)
{
    double row = 4 * ceil(rate_hz) + 48;
    for (int p = 4096; p < 65536; p *= 2)
        if ((p - 12) * 64 / 255 - 23 >= row)
            return p;
    return 65536;
}

/* Prepares the writer's statements on the tables into st[W_FIRST_TABLE_STMT
 * .. W_N_STMT - 1]: a file whose tables are not the store's fails here
 * ("open PATH: not a torsiond store: ..."). Shared by store_open and
 * store_probe. 0 or a code with why. */
static int prepare_tables(sqlite3 *db, sqlite3_stmt **st, const char *what, char *why,
                          size_t why_len)
{
    for (int i = W_FIRST_TABLE_STMT; i < W_N_STMT; i++) {
        int rc = sqlite3_prepare_v2(db, store_writer_sql[i], -1, &st[i], NULL);
        if (rc != SQLITE_OK) {
            char w2[400];
            snprintf(w2, sizeof w2, "%s: not a torsiond store", what);
            return sql_fail(db, rc, w2, why, why_len);
        }
    }
    return 0;
}

static bool alloc_buffers(store_t *s)
{
    s->buf = malloc((size_t)s->nch * (size_t)s->cap * sizeof *s->buf);
    s->raw_buf = malloc(codec_bound(s->cap) > 1 + 4 * (size_t)s->cap ? codec_bound(s->cap)
                                                                     : 1 + 4 * (size_t)s->cap);
    s->enc = calloc((size_t)s->nch, sizeof *s->enc);
    s->acc = malloc((size_t)s->nch * sizeof *s->acc);
    s->c_acc = malloc((size_t)s->nch * sizeof *s->c_acc);
    s->names = calloc((size_t)s->nch, sizeof *s->names);
    if (!s->buf || !s->raw_buf || !s->enc || !s->acc || !s->c_acc || !s->names)
        return false;
    for (int c = 0; c < s->nch; c++) {
        s->acc[c] = s->c_acc[c] = AGG_EMPTY;
        if (!(s->enc[c].buf = malloc(codec_bound(s->cap))))
            return false;
    }
    return true;
}

store_t *store_open(const store_config_t *cfg, bool *crashed, char *why, size_t why_len)
{
    bool crashed_local = false;
    if (!crashed)
        crashed = &crashed_local;
    *crashed = false;
    if (check_config(cfg, why, why_len))
        return NULL;
    store_t *s = calloc(1, sizeof *s);
    if (!s) {
        td_why(why, why_len, "store: out of memory");
        return NULL;
    }
    s->lock_fd = -1;
    s->nch = cfg->n_channels;
    s->rate = cfg->rate_hz;
    s->retention[0] = cfg->retention_raw_s;
    s->retention[1] = cfg->retention_1s_s;
    s->retention[2] = cfg->retention_1m_s;
    s->retention_cm = cfg->retention_cm_s;
    s->cap = (int)ceil(2 * cfg->rate_hz) + 1;
    s->last_t = -INFINITY;
    s->file_t0 = s->open_t0 = -1;
    s->acc_minute = s->c_acc_minute = -1;
    if (!(s->path = strdup(cfg->path)) || !alloc_buffers(s)) {
        td_why(why, why_len, "store: out of memory");
        goto out_free;
    }
    for (int c = 0; c < s->nch; c++)
        snprintf(s->names[c], STORE_NAME_MAX, "%s", cfg->channels[c]);
    /* one writer per file: the lock comes before anything reads or writes the database */
    if (take_lock(s, cfg->path, why, why_len))
        goto out_free;
    struct stat sb;
    long long bytes = stat(cfg->path, &sb) == 0 ? (long long)sb.st_size : 0;
    char what[320];
    snprintf(what, sizeof what, "open %s", cfg->path);
    int rc = sqlite3_open_v2(
        cfg->path, &s->db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, NULL);
    if (rc != SQLITE_OK) {
        sql_fail(s->db, rc, what, why, why_len);
        goto out_free;
    }
    sqlite3_busy_timeout(s->db, BUSY_TIMEOUT_MS);
    double budget = cfg->check_budget_s == 0 ? CHECK_BUDGET_S : cfg->check_budget_s;
    if (bytes > 0 && budget > 0 &&
        check_file(s->db, cfg->path, bytes, budget, &s->check_s, &s->check_done, why, why_len))
        goto out_free;
    /* page size and auto_vacuum take effect only before the first table (and before WAL);
     * journal_mode is the first statement that writes the file */
    char sql[2][64];
    snprintf(sql[0], sizeof sql[0], "PRAGMA page_size = %d", page_size_for(cfg->rate_hz));
    snprintf(sql[1], sizeof sql[1], "PRAGMA journal_size_limit = %d", JOURNAL_LIMIT);
    static const char *const settings[] = {
        "PRAGMA auto_vacuum = INCREMENTAL", "PRAGMA journal_mode = WAL",
        "PRAGMA synchronous = NORMAL", "PRAGMA secure_delete = OFF"};
    int err = pragma(s->db, sql[0], NULL, why, why_len);
    for (size_t i = 0; !err && i < sizeof settings / sizeof *settings; i++)
        err = pragma(s->db, settings[i], i == 1 ? "wal" : NULL, why, why_len);
    if (!err)
        err = pragma(s->db, sql[1], NULL, why, why_len);
    if (err) {
        int code = sqlite3_errcode(s->db);
        if (store_td(code) == TD_ECORRUPT) /* an unchecked file that is not a database */
            corrupt_why(cfg->path, sqlite3_errmsg(s->db), why, why_len);
        else if (err != TD_ENOTSUP) /* name the file: these are the first statements that read it */
            sql_fail(s->db, code, what, why, why_len);
        goto out_free;
    }
    sqlite3_stmt *ps = NULL;
    if (sqlite3_prepare_v2(s->db, "PRAGMA page_size", -1, &ps, NULL) == SQLITE_OK &&
        sqlite3_step(ps) == SQLITE_ROW)
        s->page_size = sqlite3_column_int64(ps, 0);
    sqlite3_finalize(ps);
    /* checkpoint by size: SQLite's own (PASSIVE, after a commit) once the WAL holds 4 MB */
    long long page = s->page_size > 0 ? s->page_size : 4096;
    sqlite3_wal_autocheckpoint(s->db, (int)(WAL_AUTOCHECKPOINT_BYTES / page));
    for (int i = 0; i < W_FIRST_TABLE_STMT; i++) {
        rc = sqlite3_prepare_v2(s->db, store_writer_sql[i], -1, &s->st[i], NULL);
        if (rc != SQLITE_OK) {
            sql_fail(s->db, rc, store_writer_sql[i], why, why_len);
            goto out_free;
        }
    }
    rc = step_done(s->st[W_BEGIN]);
    if (rc != SQLITE_OK) {
        sql_fail(s->db, rc, what, why, why_len);
        goto out_free;
    }
    sqlite3_stmt *st = NULL;
    rc = sqlite3_prepare_v2(s->db, "SELECT count(*) FROM sqlite_master WHERE name = 'meta'", -1,
                            &st, NULL);
    if (rc == SQLITE_OK)
        rc = sqlite3_step(st);
    bool exists = rc == SQLITE_ROW && sqlite3_column_int(st, 0) > 0;
    sqlite3_finalize(st);
    if (rc != SQLITE_ROW) {
        sql_fail(s->db, rc, what, why, why_len);
        goto out_rollback;
    }
    if (!exists) {
        char *msg = NULL;
        rc = sqlite3_exec(s->db, store_schema_sql, NULL, NULL, &msg);
        if (rc != SQLITE_OK) {
            td_why(why, why_len, "schema: %s", msg ? msg : sqlite3_errstr(rc));
            sqlite3_free(msg);
            goto out_rollback;
        }
    }
    if (prepare_tables(s->db, s->st, what, why, why_len))
        goto out_rollback;
    int version = SCHEMA_VERSION;
    if (exists ? check_schema(s->db, cfg, &version, crashed, why, why_len) ||
                     (version == 1 && upgrade_v1(s, why, why_len)) ||
                     (version <= 2 && upgrade_v2(s, why, why_len)) || repair(s, why, why_len)
               : fill_schema(s, cfg, why, why_len))
        goto out_rollback;
    rc = cm_prepare(s);
    if (rc != SQLITE_OK) {
        char w2[400];
        snprintf(w2, sizeof w2, "%s: not a torsiond store", what);
        sql_fail(s->db, rc, w2, why, why_len);
        goto out_rollback;
    }
    s->open_t0 = s->file_t0;
    char now[32];
    snprintf(now, sizeof now, "%.3f", store_wall_now());
    rc = ensure_id(s);
    if (rc == SQLITE_OK)
        rc = meta_set(s, "clean_shutdown", "0");
    if (rc == SQLITE_OK)
        rc = meta_set(s, "opened_at", now);
    if (rc == SQLITE_OK)
        rc = step_done(s->st[W_COMMIT]);
    if (rc != SQLITE_OK) {
        sql_fail(s->db, rc, what, why, why_len);
        goto out_rollback;
    }
    update_file_bytes(s);
    return s;

out_rollback:
    if (!sqlite3_get_autocommit(s->db))
        step_done(s->st[W_ROLLBACK]);
out_free:
    free_store(s);
    return NULL;
}

/* "file:PATH?immutable=1" or "file:PATH?mode=ro", PATH percent-encoded where
 * a URI needs it (docs: sqlite.org/uri.html). */
static void probe_uri(buf_t *u, const char *path, bool immutable)
{
    buf_puts(u, path[0] == '/' ? "file://" : "file:");
    for (const unsigned char *p = (const unsigned char *)path; *p; p++)
        if (*p == '%' || *p == '?' || *p == '#' || *p < 0x20 || *p >= 0x7f)
            buf_printf(u, "%%%02X", *p);
        else
            buf_putc(u, (char)*p);
    buf_puts(u, immutable ? "?immutable=1" : "?mode=ro");
}

/* A value of the meta table as store_get_value gives it: 0, TD_ENOTFOUND,
 * TD_ETOOBIG (out is then ""), or an SQLite code > 0. */
static int probe_value(sqlite3 *db, const char *key, char *out, size_t len)
{
    sqlite3_stmt *st = NULL;
    out[0] = '\0';
    int rc = sqlite3_prepare_v2(db, store_writer_sql[W_META_GET], -1, &st, NULL);
    if (rc != SQLITE_OK)
        return rc;
    sqlite3_bind_text(st, 1, key, -1, SQLITE_STATIC);
    rc = sqlite3_step(st);
    if (rc == SQLITE_ROW) {
        const char *v = (const char *)sqlite3_column_text(st, 0);
        size_t n = v ? strlen(v) : 0;
        rc = n >= len ? TD_ETOOBIG : 0;
        if (v && !rc)
            memcpy(out, v, n + 1);
    } else if (rc == SQLITE_DONE)
        rc = TD_ENOTFOUND;
    sqlite3_finalize(st);
    return rc;
}

/* Opens the existing, non-empty database read only, so that nothing is
 * created or changed: with its WAL holding frames (a crash, a reader beside),
 * a read-only connection that reads them and never checkpoints on close;
 * without one (a clean close removed it), an immutable one, which creates no
 * -wal and -shm (a read-only connection would, and could not remove them). */
static int probe_connect(const char *path, sqlite3 **db, char *why, size_t why_len)
{
    buf_t wal = BUF_INIT, uri = BUF_INIT;
    buf_printf(&wal, "%s-wal", path);
    struct stat sb;
    bool frames = !buf_error(&wal) && stat(buf_str(&wal), &sb) == 0 && sb.st_size > 0;
    probe_uri(&uri, path, !frames);
    int rc = buf_error(&wal) || buf_error(&uri)
                 ? SQLITE_NOMEM
                 : sqlite3_open_v2(buf_str(&uri), db,
                                   SQLITE_OPEN_READONLY | SQLITE_OPEN_URI | SQLITE_OPEN_NOMUTEX,
                                   NULL);
    buf_reset(&wal);
    buf_reset(&uri);
    if (rc == SQLITE_OK) {
        sqlite3_busy_timeout(*db, BUSY_TIMEOUT_MS);
        rc = sqlite3_db_config(*db, SQLITE_DBCONFIG_NO_CKPT_ON_CLOSE, 1, NULL);
    }
    if (rc != SQLITE_OK) {
        char what[320];
        snprintf(what, sizeof what, "open %s", path);
        return sql_fail(*db, rc, what, why, why_len);
    }
    return 0;
}

/* The probe on an open connection, in store_open's order after the lock. */
static int probe_file(sqlite3 *db, const store_config_t *cfg, long long bytes, const char *key,
                      store_probe_t *out, char *why, size_t why_len)
{
    char what[320];
    snprintf(what, sizeof what, "open %s", cfg->path);
    double budget = cfg->check_budget_s == 0 ? CHECK_BUDGET_S : cfg->check_budget_s;
    int err = 0;
    if (budget > 0 && (err = check_file(db, cfg->path, bytes, budget, &out->check_s,
                                        &out->check_done, why, why_len)))
        return err;
    sqlite3_stmt *st = NULL;
    int rc = sqlite3_prepare_v2(db, "SELECT count(*) FROM sqlite_master WHERE name = 'meta'", -1,
                                &st, NULL);
    if (rc == SQLITE_OK)
        rc = sqlite3_step(st);
    bool exists = rc == SQLITE_ROW && sqlite3_column_int(st, 0) > 0;
    sqlite3_finalize(st);
    if (rc != SQLITE_ROW) {
        if (store_td(rc) == TD_ECORRUPT) /* an unchecked file that is not a database */
            corrupt_why(cfg->path, sqlite3_errmsg(db), why, why_len);
        else
            sql_fail(db, rc, what, why, why_len);
        return store_td(rc) ? store_td(rc) : TD_EIO;
    }
    if (!exists) /* store_open writes the schema into it */
        return 0;
    sqlite3_stmt *sts[W_N_STMT] = {NULL};
    err = prepare_tables(db, sts, what, why, why_len);
    finalize_all(sts, W_N_STMT);
    if (err)
        return err;
    out->exists = true;
    if ((err = check_schema(db, cfg, &out->schema_version, &out->crashed, why, why_len)))
        return err;
    int64_t g;
    rc = newest_rows(db, cfg->rate_hz, &g, &out->newest, NULL, NULL);
    if (rc != SQLITE_OK)
        return sql_fail(db, rc, "repair", why, why_len);
    if (key) {
        out->value_rc = probe_value(db, key, out->value, sizeof out->value);
        if (out->value_rc > 0)
            return sql_fail(db, out->value_rc, "meta", why, why_len);
    }
    return 0;
}

int store_probe(const store_config_t *cfg, const char *key, store_probe_t *out, char *why,
                size_t why_len)
{
    if (!out) {
        td_why(why, why_len, "out: NULL");
        return TD_EINVAL;
    }
    *out = (store_probe_t){.newest = -INFINITY, .value_rc = TD_ENOTFOUND};
    int err = check_config(cfg, why, why_len);
    if (!err)
        err = try_lock(cfg->path, why, why_len);
    struct stat sb;
    if (!err && stat(cfg->path, &sb) != 0) {
        if (errno == ENOENT)
            return 0; /* store_open creates the database */
        td_why(why, why_len, "open %s: %s", cfg->path, strerror(errno));
        return TD_EIO;
    }
    if (err || sb.st_size == 0)
        return err; /* an empty file: store_open writes a new database into it */
    sqlite3 *db = NULL;
    if (!(err = probe_connect(cfg->path, &db, why, why_len)))
        err = probe_file(db, cfg, (long long)sb.st_size, key, out, why, why_len);
    sqlite3_close(db);
    return err;
}
