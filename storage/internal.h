/* What the files of storage/ share and nobody else sees: the writer's
 * state, its prepared statements, and the SQLite helpers. Only storage/
 * includes sqlite3.h; other layers see td_err codes. */
#ifndef TORSION_STORAGE_INTERNAL_H
#define TORSION_STORAGE_INTERNAL_H

#include <math.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>

#include <sqlite3.h>

#include "storage/codec.h"
#include "storage/store.h"

#define SCHEMA_VERSION  3 /* 3: the condition-monitoring series (cm_series, cm_series_names);
                          * 2: rollup_1s keyed channel first (1: time first) */
#define BUSY_TIMEOUT_MS 2000
#define JOURNAL_LIMIT   (4 * 1024 * 1024) /* WAL bytes kept after a checkpoint */
#define WAL_AUTOCHECKPOINT_BYTES (4 * 1024 * 1024) /* SQLite checkpoints (PASSIVE) past this */
#define VACUUM_PAGES    "1024"             /* pages freed per store_retention at most */
#define POINTS_MAX      10000
#define RATE_MAX_HZ     100000.0
#define CHUNK_N_MAX     (1 << 22) /* sanity bound on a stored chunk's sample count */
#define CHECK_BUDGET_S  10.0      /* default time budget of the quick_check at open */
#define CHECKPOINT_WAIT_MS 100    /* a TRUNCATE checkpoint waits this long for readers */

/* Count, min, max, sum and sum of squares of finite values. */
typedef struct {
    long count;
    double min, max, sum, sumsq;
} agg_t;

#define AGG_EMPTY ((agg_t){0, INFINITY, -INFINITY, 0, 0})

enum {
    W_BEGIN,
    W_COMMIT,
    W_ROLLBACK,
    W_FREELIST,
    W_VACUUM,
    W_PAGES,
    W_FIRST_TABLE_STMT, /* the statements below need the tables */
    W_CHUNK_INS = W_FIRST_TABLE_STMT,
    W_CHUNK_UPD,
    W_GET_CHUNK,
    W_R1S,
    W_R1M,
    W_AUDIT,
    W_EVENT,
    W_META,
    W_META_GET,
    W_DEL_RAW,
    W_DEL_1S,
    W_DEL_1M,
    W_R1M_REDO,
    W_NEWEST_SEC,
    W_RECENT_ROWS,
    W_N_STMT
};

/* ---- store_insert's state (store_insert.c) ---- */

/* One open second of a channel: its slots in memory. */
typedef struct {
    int64_t sec;     /* the second, -1: free */
    int n;           /* slots up to the highest filled + 1 (the row's n) */
    bool dirty;      /* changed since its row was written */
    bool row_exists; /* the file has its row (committed or in this transaction) */
    float *x;        /* rate slots (NaN: empty) */
    enc_t enc;       /* encoder of x; enc.done = 0 when a packed slot changed */
} ins_sec_t;

typedef struct {
    ins_sec_t sec[STORE_INSERT_OPEN_S];
    int64_t newest;    /* newest second open or written: no row of the channel is newer
                        * (an upper bound after open and after a rollback); -1: none */
    int64_t last_slot; /* no stored slot of the channel is newer (upper bound); -1: none */
    int64_t marked;    /* the last minute marked for a 1 min recompute, -1 */
    float *buf;        /* STORE_INSERT_OPEN_S * rate slots, allocated at its first sample */
} ins_chan_t;

typedef struct {
    int c;
    int64_t m; /* minute start */
} ins_minute_t;

typedef struct {
    int64_t slot; /* absolute slot: round(t * rate) */
    uint32_t i;   /* index in the batch */
} ins_key_t;

typedef struct {
    int rate; /* slots per second (rate_hz, a whole number) */
    int nch;
    ins_chan_t *ch; /* nch */
    /* a second older than the open ones, being merged (late samples) */
    int late_c;
    int64_t late_sec; /* -1: none */
    int late_n;
    bool late_exists;
    float *late; /* rate slots */
    enc_t late_enc;
    float *cmp; /* rate slots: a file row read while checking a batch */
    /* the batch's scratch, grown as needed */
    size_t cap;
    int64_t *slot;
    uint8_t *disp; /* per sample: INS_NEW or INS_DUP */
    ins_key_t *keys;
    /* minutes whose 1 min row is recomputed from the 1 s rows at commit */
    ins_minute_t *minutes;
    size_t n_minutes, cap_minutes;
    long long pending; /* samples stored since the last commit */
} ins_t;

/* ---- the condition-monitoring series (store_cm.c) ---- */

enum { CM_W_NAME_GET, CM_W_NAME_INS, CM_W_PUT, CM_W_IDS, CM_W_DEL, CM_W_N };
enum { CM_R_LIST, CM_R_ID, CM_R_COUNT, CM_R_ROWS, CM_R_BUCKETS, CM_R_LATEST, CM_R_FIRST, CM_R_N };
#define CM_CACHE 128 /* series ids the writer remembers */
/* Version 3's tables: slow series keyed by series then time (ms), so that a
 * series' range is one b-tree walk; value NULL: not known at t. */
#define STORE_CM_SCHEMA_SQL                                                                         \
    "CREATE TABLE cm_series_names(id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE,"              \
    " unit TEXT NOT NULL);"                                                                        \
    "CREATE TABLE cm_series(series INTEGER NOT NULL, t INTEGER NOT NULL, value REAL,"              \
    " PRIMARY KEY(series, t)) WITHOUT ROWID;"

typedef struct {
    char name[STORE_CM_NAME_MAX];
    int64_t id;
} cm_id_t;

typedef enum { STORE_MODE_NONE = 0, STORE_MODE_APPEND = 1, STORE_MODE_INSERT = 2 } store_mode_t;

struct store {
    sqlite3 *db;
    char *path;  /* the database file (owned) */
    int lock_fd; /* PATH.lock, held with flock(LOCK_EX) while open; -1 none */
    char db_id[24];
    char errmsg[256]; /* the last failed write: SQLite's message */
    sqlite3_stmt *st[W_N_STMT];
    int nch;
    double rate;         /* Hz */
    double retention[3]; /* raw, 1 s, 1 min; s; <= 0 keeps forever */
    int cap;             /* slots per channel buffer: 2 s of samples */
    float *buf;          /* nch * cap: the current second of every channel */
    enc_t *enc;          /* nch encoders of the current second */
    uint8_t *raw_buf;    /* codec_bound(cap): the CODEC_RAW form */
    agg_t *acc;          /* nch: the current minute's finished seconds */
    int64_t acc_minute;  /* that minute's start, or -1 (empty) */
    bool in_txn;
    store_mode_t mode;             /* what this store_t took since open */
    char (*names)[STORE_NAME_MAX]; /* nch channel names, for messages */
    ins_t *ins;                    /* store_insert's state (NULL until its first call) */
    sqlite3_stmt *cm_st[CM_W_N];   /* store_cm.c's statements (prepared after the upgrades) */
    cm_id_t cm_ids[CM_CACHE];      /* series ids known in the file (as of the open transaction) */
    int cm_n;
    double retention_cm;           /* s; <= 0 keeps forever */
    /* the current chunk: second t0, slots at t0 + off + i / rate, same for all channels */
    bool have_chunk;
    int64_t t0;
    double off;  /* s */
    int n;       /* slots filled */
    int written; /* slots in the file's raw rows (this transaction or committed) */
    int base;    /* slots loaded from the file at a restart within the second */
    bool row_exists;
    /* the above as of the last commit, restored when a transaction is rolled back */
    bool c_valid, c_row_exists;
    int64_t c_t0, c_acc_minute;
    int c_written, c_base;
    agg_t *c_acc;
    int64_t open_t0;   /* second of the file's newest chunk at open, or -1 */
    long long pending; /* samples appended since the last commit */
    double last_t;   /* time of the newest sample, appended or in the file */
    int64_t file_t0; /* second of the file's newest chunk at open, or -1 */
    long long page_size;
    double check_s;  /* duration of the quick_check at open, s */
    bool check_done; /* it ran to the end (false: budget exceeded or skipped) */
    /* statistics, readable from any thread */
    _Atomic long samples, chunks, commits;
    _Atomic long long committed, lost;
    _Atomic double last_commit_s;
    _Atomic long long file_bytes;
    _Atomic long long ins_stored, ins_dups, ins_ooo, ins_late, ins_committed, ins_lost,
        ins_rewrites;
    _Atomic long ins_batches, ins_refused;
};

extern const char *const store_writer_sql[W_N_STMT];
extern const char *const store_schema_sql;

/* ---- shared helpers (shared.c) ---- */

/* SQLite result code -> td_err code (0 for OK, ROW, DONE; SQLITE_FULL ->
 * TD_EFULL, CORRUPT and NOTADB -> TD_ECORRUPT, BUSY and LOCKED -> TD_EBUSY). */
int store_td(int rc);
/* Fills why with "what: <SQLite's message>"; returns the td_err code. */
int sql_fail(sqlite3 *db, int rc, const char *what, char *why, size_t why_len);
double store_wall_now(void);
double store_mono_now(void);
/* Start of the minute of t (t >= 0). */
int64_t minute_of(int64_t t);
/* Steps a statement that returns no rows and resets it; SQLite code. */
int step_done(sqlite3_stmt *st);
void finalize_all(sqlite3_stmt **sts, size_t n);
/* A channel name: 1..STORE_NAME_MAX-1 of [A-Za-z0-9_.-]. */
bool name_ok(const char *s);
/* Reads one meta value into out[len] ("" if missing). SQLite code. */
int meta_get(sqlite3 *db, const char *key, char *out, size_t len);
/* Fills why with the refusal of a damaged file, with what to do about it. */
void corrupt_why(const char *path, const char *detail, char *why, size_t why_len);
agg_t agg_slice(const float *x, int from, int to);
void agg_merge(agg_t *a, const agg_t *b);
/* Whether this build reads schema version v; if not, why names the file. */
bool version_readable(const char *path, const char *v, char *why, size_t why_len);

/* ---- the writer (store_write.c), used by store_open ---- */

int meta_set(store_t *s, const char *key, const char *value);
int bind_rollup(sqlite3_stmt *st, int c, int64_t t, const agg_t *a);
void update_file_bytes(store_t *s);
void free_store(store_t *s);
/* Rolls back the open transaction after a failed write (rc, an SQLite
 * code) and puts the in-memory state back at the last commit; returns the
 * td_err code of rc. */
int write_failed(store_t *s, int rc);
int ensure_txn(store_t *s);
void stat_add(_Atomic long *x, long d);
void stat_add_ll(_Atomic long long *x, long long d);

/* ---- store_cm.c, used by store_open, the retention and the readers ---- */

/* Prepares the writer's cm statements (the tables exist). SQLite code. */
int cm_prepare(store_t *s);
/* Deletes at most max_rows cm rows older than retention_cm; rows deleted or -SQLite code. */
long cm_retention(store_t *s, double now_unix, int max_rows);
/* The reader's connection and its CM_R_N statement slots (prepared by
 * store_cm.c at first use, finalized by store_reader_close). */
sqlite3 *reader_db(store_reader_t *r);
sqlite3_stmt **reader_cm_st(store_reader_t *r);

/* ---- store_insert.c, used by the writer's commit, rollback and close ---- */

/* Writes the dirty open seconds (raw and 1 s rows) and recomputes the 1 min
 * rows of the minutes marked since the last commit. SQLite code. */
int ins_flush(store_t *s);
/* After a rollback: the open seconds are dropped (the file has them as of
 * the last commit), the marks forgotten, the samples since counted lost. */
void ins_rolled_back(store_t *s);
/* After a commit: the samples since the last one are committed. */
void ins_committed(store_t *s);
void ins_free(ins_t *in);

/* Loads the file's rows of second sec into the chunk buffer (the current
 * chunk becomes sec, all of its stored slots written); false when it has
 * no readable row (the buffer is then NaN). */
bool load_chunk(store_t *s, int64_t sec);

#endif
