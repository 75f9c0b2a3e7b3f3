/* Time-series store of torsiond on SQLite (storage/store.h): one-second raw
 * chunks per channel, losslessly packed float32 (predictive bit packing),
 * 1 s and 1 min rollups, retention with incremental vacuum, audit and events.
 * Schema, encoding and guarantees: docs/storage.md. */
#include "storage/store.h"

#include <math.h>
#include <stdatomic.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cjson/cJSON.h>
#include <sqlite3.h>

#include "common/buf.h"
#include "common/err.h"

#define SCHEMA_VERSION  2 /* 2: rollup_1s keyed channel first (1: time first) */
#define BUSY_TIMEOUT_MS 2000
#define JOURNAL_LIMIT   (16 * 1024 * 1024) /* WAL bytes kept after a checkpoint */
#define VACUUM_PAGES    "1024"             /* pages freed per store_retention at most */
#define POINTS_MAX      10000
#define RATE_MAX_HZ     100000.0
#define CHUNK_N_MAX     (1 << 22) /* sanity bound on a stored chunk's sample count */

/* ---- chunk encoding (docs/storage.md, "Encoding") ----
 * Byte 0 is the codec. CODEC_RAW: n float32, little-endian. CODEC_PRED: the
 * first sample's 32-bit key, then blocks of BLOCK samples, each a header byte
 * (bits 0-5: width w in 0..32, bits 6-7: predictor) followed by the zigzagged
 * residuals key - prediction (mod 2^32), w bits each, packed LSB first. The
 * key maps float bits to an unsigned integer in the order of the values, so
 * integer prediction sees the signal's smoothness. Lossless for every bit
 * pattern, NaN payloads included. */
#define CODEC_RAW  0
#define CODEC_PRED 1
#define BLOCK      16

static const uint32_t NAN_BITS = 0x7fc00000u; /* the padding of empty slots */

static inline uint32_t bits_of(float f)
{
    uint32_t b;
    memcpy(&b, &f, sizeof b);
    return b;
}

static inline float float_from_bits(uint32_t b)
{
    float f;
    memcpy(&f, &b, sizeof f);
    return f;
}

static inline uint32_t key_of(float f)
{
    uint32_t b = bits_of(f);
    return (b & 0x80000000u) ? ~b : (b | 0x80000000u);
}

static inline float float_of_key(uint32_t k)
{
    return float_from_bits((k & 0x80000000u) ? (k & 0x7fffffffu) : ~k);
}

static inline uint32_t zigzag(uint32_t r)
{
    return (r << 1) ^ (0u - (r >> 31));
}
static inline uint32_t unzigzag(uint32_t z)
{
    return (z >> 1) ^ (0u - (z & 1u));
}
static inline int bit_width(uint32_t v)
{
    return v ? 32 - __builtin_clz(v) : 0;
}

/* Prediction p from the last four keys (h1 the newest), mod 2^32: 0 previous
 * value, 1 linear, 2 quadratic, 3 cubic extrapolation (finite differences). */
static inline uint32_t predict(int p, uint32_t h1, uint32_t h2, uint32_t h3, uint32_t h4)
{
    switch (p) {
    case 0:
        return h1;
    case 1:
        return 2u * h1 - h2;
    case 2:
        return 3u * h1 - 3u * h2 + h3;
    default:
        return 4u * h1 - 6u * h2 + 4u * h3 - h4;
    }
}

static inline void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

static inline uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

/* Bytes the packed form of n samples may take (it can exceed the raw form
 * before the encoder falls back to it). */
static size_t codec_bound(int n)
{
    return 5 + (size_t)((n + BLOCK - 1) / BLOCK) * (1 + 4 * BLOCK) + 8;
}

static size_t encode_raw(const float *x, int n, uint8_t *out)
{
    out[0] = CODEC_RAW;
    for (int i = 0; i < n; i++)
        put_u32(out + 1 + 4 * (size_t)i, bits_of(x[i]));
    return 1 + 4 * (size_t)n;
}

/* Packs samples [i, n) of x as blocks (i >= 1, i - 1 a multiple of BLOCK);
 * returns the bytes written to out. Sample i's history is x[i-4..i-1], with
 * indices below 0 reading x[0]. */
static size_t pack_blocks(const float *x, int i, int n, uint8_t *out)
{
    uint8_t *p = out;
    for (; i < n; i += BLOCK) {
        int cnt = n - i < BLOCK ? n - i : BLOCK;
        uint32_t k[BLOCK + 4], z[4][BLOCK], o[4] = {0, 0, 0, 0};
        for (int j = -4; j < cnt; j++)
            k[j + 4] = key_of(x[i + j > 0 ? i + j : 0]);
        for (int j = 0; j < cnt; j++) {
            const uint32_t *h = k + j; /* h[4] the sample, h[3] the previous, ... */
            z[0][j] = zigzag(h[4] - h[3]);
            z[1][j] = zigzag(h[4] - 2u * h[3] + h[2]);
            z[2][j] = zigzag(h[4] - 3u * h[3] + 3u * h[2] - h[1]);
            z[3][j] = zigzag(h[4] - 4u * h[3] + 6u * h[2] - 4u * h[1] + h[0]);
            o[0] |= z[0][j];
            o[1] |= z[1][j];
            o[2] |= z[2][j];
            o[3] |= z[3][j];
        }
        int best = 0, w = bit_width(o[0]);
        for (int q = 1; q < 4; q++)
            if (bit_width(o[q]) < w) {
                w = bit_width(o[q]);
                best = q;
            }
        *p++ = (uint8_t)(w | best << 6);
        uint64_t acc = 0;
        int nb = 0;
        for (int j = 0; w > 0 && j < cnt; j++) {
            acc |= (uint64_t)z[best][j] << nb;
            nb += w;
            while (nb >= 8) {
                *p++ = (uint8_t)acc;
                acc >>= 8;
                nb -= 8;
            }
        }
        if (nb > 0)
            *p++ = (uint8_t)acc;
    }
    return (size_t)(p - out);
}

/* Incremental encoder of one channel's chunk: complete blocks are packed
 * once and kept; the last, incomplete block is packed on every write. */
typedef struct {
    uint8_t *buf; /* codec_bound(cap) bytes */
    size_t len;   /* bytes of the header and the complete blocks */
    int done;     /* samples they cover; 0 = nothing packed yet */
} enc_t;

/* Encodes x[n] (n >= 1, x[0..done) unchanged since the last call); *out is
 * e->buf or raw_buf (the CODEC_RAW form when packing does not pay). */
static size_t encode_chunk(enc_t *e, const float *x, int n, uint8_t *raw_buf, const uint8_t **out)
{
    if (e->done == 0) {
        e->buf[0] = CODEC_PRED;
        put_u32(e->buf + 1, key_of(x[0]));
        e->len = 5;
        e->done = 1;
    }
    int full = 1 + (n - 1) / BLOCK * BLOCK;
    if (full > e->done) {
        e->len += pack_blocks(x, e->done, full, e->buf + e->len);
        e->done = full;
    }
    size_t len = e->len + (n > full ? pack_blocks(x, full, n, e->buf + e->len) : 0);
    if (len > 1 + 4 * (size_t)n) {
        *out = raw_buf;
        return encode_raw(x, n, raw_buf);
    }
    *out = e->buf;
    return len;
}

/* Decodes a chunk of n samples into x[n]. 0, or TD_EPARSE when the blob is
 * malformed (x then undefined). */
static int decode(const uint8_t *in, size_t len, int n, float *x)
{
    if (n < 1 || len < 1)
        return TD_EPARSE;
    if (in[0] == CODEC_RAW) {
        if (len != 1 + 4 * (size_t)n)
            return TD_EPARSE;
        for (int i = 0; i < n; i++)
            x[i] = float_from_bits(get_u32(in + 1 + 4 * (size_t)i));
        return 0;
    }
    if (in[0] != CODEC_PRED || len < 5)
        return TD_EPARSE;
    uint32_t h1 = get_u32(in + 1), h2 = h1, h3 = h1, h4 = h1;
    x[0] = float_of_key(h1);
    size_t pos = 5;
    for (int i = 1; i < n; i += BLOCK) {
        int cnt = n - i < BLOCK ? n - i : BLOCK;
        if (pos >= len)
            return TD_EPARSE;
        int w = in[pos] & 63, q = in[pos] >> 6;
        pos++;
        size_t need = ((size_t)cnt * (size_t)w + 7) / 8;
        if (w > 32 || need > len - pos)
            return TD_EPARSE;
        const uint8_t *src = in + pos;
        const uint64_t mask = ((uint64_t)1 << w) - 1;
        uint64_t acc = 0;
        int nb = 0;
        for (int j = 0; j < cnt; j++) {
            while (nb < w) {
                acc |= (uint64_t)*src++ << nb;
                nb += 8;
            }
            uint32_t k = predict(q, h1, h2, h3, h4) + unzigzag((uint32_t)(acc & mask));
            acc >>= w;
            nb -= w;
            h4 = h3;
            h3 = h2;
            h2 = h1;
            h1 = k;
            x[i + j] = float_of_key(k);
        }
        pos += need;
    }
    return pos == len ? 0 : TD_EPARSE;
}

/* ---- shared helpers ---- */

static int td_from_sqlite(int rc)
{
    switch (rc & 0xff) {
    case SQLITE_OK:
    case SQLITE_ROW:
    case SQLITE_DONE:
        return 0;
    case SQLITE_NOMEM:
        return TD_ENOMEM;
    case SQLITE_CORRUPT:
    case SQLITE_NOTADB:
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
        return TD_EIO; /* IOERR, FULL, CANTOPEN, READONLY, PERM, BUSY, LOCKED, ... */
    }
}

/* Fills why with "what: <SQLite's message>"; returns the td_err code. */
static int sql_fail(sqlite3 *db, int rc, const char *what, char *why, size_t why_len)
{
    td_why(why, why_len, "%s: %s", what, db ? sqlite3_errmsg(db) : sqlite3_errstr(rc));
    int e = td_from_sqlite(rc);
    return e ? e : TD_EIO;
}

static double wall_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double mono_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Start of the minute of t (t >= 0). */
static int64_t minute_of(int64_t t)
{
    return t - t % 60;
}

/* Steps a statement that returns no rows and resets it; SQLite code. */
static int step_done(sqlite3_stmt *st)
{
    int rc = sqlite3_step(st);
    sqlite3_reset(st);
    return rc == SQLITE_DONE || rc == SQLITE_ROW ? SQLITE_OK : rc;
}

static void finalize_all(sqlite3_stmt **sts, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        sqlite3_finalize(sts[i]);
        sts[i] = NULL;
    }
}

static bool name_ok(const char *s)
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
static int meta_get(sqlite3 *db, const char *key, char *out, size_t len)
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

/* Count, min, max, sum and sum of squares of finite values. */
typedef struct {
    long count;
    double min, max, sum, sumsq;
} agg_t;

static const agg_t AGG_EMPTY = {0, INFINITY, -INFINITY, 0, 0};

static agg_t agg_slice(const float *x, int from, int to)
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

static void agg_merge(agg_t *a, const agg_t *b)
{
    a->count += b->count;
    a->min = b->min < a->min ? b->min : a->min;
    a->max = b->max > a->max ? b->max : a->max;
    a->sum += b->sum;
    a->sumsq += b->sumsq;
}

/* ---- the writer ---- */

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
    W_DEL_RAW,
    W_DEL_1S,
    W_DEL_1M,
    W_N_STMT
};

#define ROLLUP_COLS "(channel, t, count, min, max, sum, sumsq) VALUES(?1, ?2, ?3, ?4, ?5, ?6, ?7)"

static const char *const writer_sql[W_N_STMT] = {
    [W_BEGIN] = "BEGIN IMMEDIATE",
    [W_COMMIT] = "COMMIT",
    [W_ROLLBACK] = "ROLLBACK",
    [W_FREELIST] = "PRAGMA freelist_count",
    [W_VACUUM] = "PRAGMA incremental_vacuum(" VACUUM_PAGES ")",
    [W_PAGES] = "PRAGMA page_count",
    [W_CHUNK_INS] = "INSERT INTO raw(channel, t0, n, off, data) VALUES(?1, ?2, ?3, ?4, ?5) "
                    "ON CONFLICT(t0, channel) DO UPDATE SET n = excluded.n, off = excluded.off, "
                    "data = excluded.data",
    [W_CHUNK_UPD] = "UPDATE raw SET n = ?3, off = ?4, data = ?5 WHERE t0 = ?2 AND channel = ?1",
    [W_GET_CHUNK] = "SELECT n, off, data FROM raw WHERE t0 = ?2 AND channel = ?1",
    [W_R1S] = "INSERT INTO rollup_1s" ROLLUP_COLS " ON CONFLICT(t, channel) DO UPDATE SET "
              "count = excluded.count, min = excluded.min, max = excluded.max, "
              "sum = excluded.sum, sumsq = excluded.sumsq",
    [W_R1M] = "INSERT INTO rollup_1m" ROLLUP_COLS " ON CONFLICT(channel, t) DO UPDATE SET "
              "count = count + excluded.count, min = min(min, excluded.min), "
              "max = max(max, excluded.max), sum = sum + excluded.sum, "
              "sumsq = sumsq + excluded.sumsq",
    [W_AUDIT] =
        "INSERT INTO audit(t, client, token, field, old, new) VALUES(?1, ?2, ?3, ?4, ?5, ?6)",
    [W_EVENT] = "INSERT INTO events(t, kind, message) VALUES(?1, ?2, ?3)",
    [W_META] = "INSERT INTO meta(key, value) VALUES(?1, ?2) "
               "ON CONFLICT(key) DO UPDATE SET value = excluded.value",
    [W_DEL_RAW] = "DELETE FROM raw WHERE (t0, channel) IN (SELECT t0, channel FROM raw "
                  "WHERE t0 <= ?1 ORDER BY t0 LIMIT ?2)",
    [W_DEL_1S] = "DELETE FROM rollup_1s WHERE channel = ?3 AND t IN (SELECT t FROM rollup_1s "
                 "WHERE channel = ?3 AND t <= ?1 ORDER BY t LIMIT ?2)",
    [W_DEL_1M] = "DELETE FROM rollup_1m WHERE channel = ?3 AND t IN (SELECT t FROM rollup_1m "
                 "WHERE channel = ?3 AND t <= ?1 ORDER BY t LIMIT ?2)",
};

/* raw is keyed time first, so each commit touches the few pages at the end
 * of its b-tree rather than one per channel; the rollups are keyed channel
 * first, so a one-channel read touches only that channel's rows (a 1 h read
 * of rollup_1s: 3600 rows, not 11 x 3600). */
static const char *const schema_sql =
    "CREATE TABLE meta(key TEXT PRIMARY KEY, value TEXT);"
    "CREATE TABLE channels(id INTEGER PRIMARY KEY, name TEXT NOT NULL UNIQUE, unit TEXT NOT NULL);"
    "CREATE TABLE raw(channel INTEGER NOT NULL, t0 INTEGER NOT NULL, n INTEGER NOT NULL,"
    " off REAL NOT NULL, data BLOB NOT NULL, PRIMARY KEY(t0, channel)) WITHOUT ROWID;"
    "CREATE TABLE rollup_1s(channel INTEGER NOT NULL, t INTEGER NOT NULL, count INTEGER NOT NULL,"
    " min REAL, max REAL, sum REAL, sumsq REAL, PRIMARY KEY(channel, t)) WITHOUT ROWID;"
    "CREATE TABLE rollup_1m(channel INTEGER NOT NULL, t INTEGER NOT NULL, count INTEGER NOT NULL,"
    " min REAL, max REAL, sum REAL, sumsq REAL, PRIMARY KEY(channel, t)) WITHOUT ROWID;"
    "CREATE TABLE audit(id INTEGER PRIMARY KEY, t REAL NOT NULL, client TEXT, token TEXT,"
    " field TEXT NOT NULL, old TEXT, new TEXT);"
    "CREATE TABLE events(id INTEGER PRIMARY KEY, t REAL NOT NULL, kind TEXT NOT NULL,"
    " message TEXT);";

struct store {
    sqlite3 *db;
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
    int c_written;
    agg_t *c_acc;
    double last_t;   /* time of the newest sample, appended or in the file */
    int64_t file_t0; /* second of the file's newest chunk at open, or -1 */
    long long page_size;
    /* statistics, readable from any thread */
    _Atomic long samples, chunks, commits;
    _Atomic double last_commit_s;
    _Atomic long long file_bytes;
};

static inline void stat_add(_Atomic long *x, long d)
{
    atomic_store_explicit(x, atomic_load_explicit(x, memory_order_relaxed) + d,
                          memory_order_relaxed);
}

static int ensure_txn(store_t *s)
{
    if (s->in_txn)
        return SQLITE_OK;
    int rc = step_done(s->st[W_BEGIN]);
    if (rc == SQLITE_OK)
        s->in_txn = true;
    return rc;
}

/* After a failed write: rolls back everything since the last commit and
 * restores the bookkeeping to that commit (the current second stays in
 * memory and is written again). Returns the td_err code of rc. */
static int write_failed(store_t *s, int rc)
{
    if (!sqlite3_get_autocommit(s->db))
        step_done(s->st[W_ROLLBACK]);
    s->in_txn = false;
    if (s->c_valid && s->have_chunk && s->c_t0 == s->t0) {
        s->written = s->c_written;
        s->row_exists = s->c_row_exists;
    } else {
        s->written = s->base;
        s->row_exists = s->base > 0;
    }
    memcpy(s->acc, s->c_acc, (size_t)s->nch * sizeof *s->acc);
    s->acc_minute = s->c_acc_minute;
    int e = td_from_sqlite(rc);
    return e ? e : TD_EIO;
}

static int bind_rollup(sqlite3_stmt *st, int c, int64_t t, const agg_t *a)
{
    sqlite3_bind_int(st, 1, c);
    sqlite3_bind_int64(st, 2, t);
    sqlite3_bind_int64(st, 3, a->count);
    sqlite3_bind_double(st, 4, a->min);
    sqlite3_bind_double(st, 5, a->max);
    sqlite3_bind_double(st, 6, a->sum);
    sqlite3_bind_double(st, 7, a->sumsq);
    return step_done(st);
}

/* Writes the current chunk's raw rows if they lack samples. SQLite code. */
static int write_rows(store_t *s)
{
    if (!s->have_chunk || s->written == s->n)
        return SQLITE_OK;
    int rc = ensure_txn(s);
    for (int c = 0; rc == SQLITE_OK && c < s->nch; c++) {
        const uint8_t *blob;
        size_t len = encode_chunk(&s->enc[c], s->buf + (size_t)c * s->cap, s->n, s->raw_buf, &blob);
        sqlite3_stmt *st = s->st[s->row_exists ? W_CHUNK_UPD : W_CHUNK_INS];
        sqlite3_bind_int(st, 1, c);
        sqlite3_bind_int64(st, 2, s->t0);
        sqlite3_bind_int(st, 3, s->n);
        sqlite3_bind_double(st, 4, s->off);
        sqlite3_bind_blob(st, 5, blob, (int)len, SQLITE_STATIC);
        rc = step_done(st);
        if (rc == SQLITE_OK && s->row_exists && sqlite3_changes(s->db) == 0) {
            st = s->st[W_CHUNK_INS]; /* the row went with a rollback: insert it */
            sqlite3_bind_int(st, 1, c);
            sqlite3_bind_int64(st, 2, s->t0);
            sqlite3_bind_int(st, 3, s->n);
            sqlite3_bind_double(st, 4, s->off);
            sqlite3_bind_blob(st, 5, blob, (int)len, SQLITE_STATIC);
            rc = step_done(st);
        }
    }
    if (rc != SQLITE_OK)
        return rc;
    if (!s->row_exists)
        stat_add(&s->chunks, s->nch);
    s->row_exists = true;
    s->written = s->n;
    return SQLITE_OK;
}

/* Writes the current minute's accumulated seconds into rollup_1m (merged
 * with a row a previous run left) and empties the accumulator. */
static int flush_minute(store_t *s)
{
    if (s->acc_minute < 0)
        return SQLITE_OK;
    int rc = ensure_txn(s);
    for (int c = 0; rc == SQLITE_OK && c < s->nch; c++)
        if (s->acc[c].count > 0)
            rc = bind_rollup(s->st[W_R1M], c, s->acc_minute, &s->acc[c]);
    if (rc != SQLITE_OK)
        return rc;
    for (int c = 0; c < s->nch; c++)
        s->acc[c] = AGG_EMPTY;
    s->acc_minute = -1;
    return SQLITE_OK;
}

/* The current second is complete (or the store closes): its final raw rows,
 * its 1 s rows, and its new samples folded into the minute (written when the
 * minute changes). The chunk stays current until start_chunk. */
static int finish_second(store_t *s)
{
    int rc = write_rows(s);
    if (rc == SQLITE_OK)
        rc = ensure_txn(s); /* the rows may have been complete already */
    if (rc != SQLITE_OK)
        return rc;
    int64_t m = minute_of(s->t0);
    if (s->acc_minute >= 0 && s->acc_minute != m && (rc = flush_minute(s)) != SQLITE_OK)
        return rc;
    for (int c = 0; c < s->nch; c++) {
        const float *x = s->buf + (size_t)c * s->cap;
        agg_t a = agg_slice(x, 0, s->n);
        if (a.count > 0 && (rc = bind_rollup(s->st[W_R1S], c, s->t0, &a)) != SQLITE_OK)
            return rc;
    }
    /* the minute gets the samples the file's rollups do not have yet */
    for (int c = 0; c < s->nch; c++) {
        agg_t a = agg_slice(s->buf + (size_t)c * s->cap, s->base, s->n);
        agg_merge(&s->acc[c], &a);
    }
    s->acc_minute = m;
    return SQLITE_OK;
}

/* Starts the chunk of second sec at sample time t. When the file's newest
 * chunk is of that second (a restart within it), loads it so the row is
 * extended rather than replaced. */
static void start_chunk(store_t *s, int64_t sec, double t)
{
    s->have_chunk = true;
    s->t0 = sec;
    s->off = t - (double)sec;
    s->n = s->written = s->base = 0;
    s->row_exists = false;
    for (int c = 0; c < s->nch; c++)
        s->enc[c].done = 0;
    if (sec != s->file_t0)
        return;
    s->file_t0 = -1; /* only once */
    sqlite3_stmt *st = s->st[W_GET_CHUNK];
    int n_max = 0;
    double off = s->off;
    bool found = false, bad = false;
    for (int c = 0; c < s->nch && !bad; c++) {
        sqlite3_bind_int(st, 1, c);
        sqlite3_bind_int64(st, 2, sec);
        if (sqlite3_step(st) == SQLITE_ROW) {
            int n = sqlite3_column_int(st, 0);
            const void *blob = sqlite3_column_blob(st, 2);
            float *x = s->buf + (size_t)c * s->cap;
            bad = n < 1 || n >= s->cap || !blob ||
                  decode(blob, (size_t)sqlite3_column_bytes(st, 2), n, x);
            if (!bad) {
                if (!found)
                    off = sqlite3_column_double(st, 1);
                found = true;
                for (int i = n; i < s->cap; i++) /* pads channels to the longest */
                    x[i] = float_from_bits(NAN_BITS);
                n_max = n > n_max ? n : n_max;
            }
        } else
            for (int i = 0; i < s->cap; i++)
                s->buf[(size_t)c * s->cap + i] = float_from_bits(NAN_BITS);
        sqlite3_reset(st);
    }
    /* a chunk that cannot be read (corrupt, no memory) is replaced by the new samples */
    if (found && !bad) {
        s->off = off;
        s->n = s->written = s->base = n_max;
        s->row_exists = true;
    }
}

int store_append(store_t *s, double t, const double *values)
{
    if (!s || !values || !isfinite(t) || t < 0 || !(t > s->last_t))
        return TD_EINVAL;
    if (t > 9e15)
        return TD_ERANGE;
    int64_t sec = (int64_t)t;
    if (!s->have_chunk || sec != s->t0) {
        if (s->have_chunk) {
            int rc = finish_second(s);
            if (rc != SQLITE_OK)
                return write_failed(s, rc);
        }
        start_chunk(s, sec, t);
    }
    double k = nearbyint((t - (double)s->t0 - s->off) * s->rate);
    int slot = s->n;
    if (k > (double)slot) {
        if (k >= (double)s->cap)
            return TD_ERANGE;
        slot = (int)k;
    }
    if (slot >= s->cap)
        return TD_ERANGE;
    for (int c = 0; c < s->nch; c++) {
        float *b = s->buf + (size_t)c * s->cap;
        for (int i = s->n; i < slot; i++)
            b[i] = float_from_bits(NAN_BITS);
        b[slot] = (float)values[c];
    }
    s->n = slot + 1;
    s->last_t = t;
    stat_add(&s->samples, s->nch);
    return 0;
}

static void update_file_bytes(store_t *s)
{
    sqlite3_stmt *st = s->st[W_PAGES];
    if (sqlite3_step(st) == SQLITE_ROW)
        atomic_store_explicit(&s->file_bytes, sqlite3_column_int64(st, 0) * s->page_size,
                              memory_order_relaxed);
    sqlite3_reset(st);
}

int store_commit(store_t *s)
{
    if (!s)
        return TD_EINVAL;
    double t_start = mono_now();
    int rc = write_rows(s);
    if (rc != SQLITE_OK)
        return write_failed(s, rc);
    if (!s->in_txn)
        return 0;
    rc = step_done(s->st[W_COMMIT]);
    if (rc != SQLITE_OK)
        return write_failed(s, rc);
    s->in_txn = false;
    s->c_valid = s->have_chunk;
    s->c_t0 = s->t0;
    s->c_written = s->written;
    s->c_row_exists = s->row_exists;
    memcpy(s->c_acc, s->acc, (size_t)s->nch * sizeof *s->acc);
    s->c_acc_minute = s->acc_minute;
    update_file_bytes(s);
    stat_add(&s->commits, 1);
    atomic_store_explicit(&s->last_commit_s, mono_now() - t_start, memory_order_relaxed);
    return 0;
}

int store_retention(store_t *s, double now_unix, int max_rows)
{
    if (!s || !isfinite(now_unix) || max_rows < 1)
        return TD_EINVAL;
    int rc = ensure_txn(s);
    if (rc != SQLITE_OK)
        return write_failed(s, rc);
    static const int width[3] = {1, 1, 60}; /* s covered by one row of the tier */
    const int del[3] = {W_DEL_RAW, W_DEL_1S, W_DEL_1M};
    long total = 0;
    for (int k = 0; k < 3; k++) {
        if (!(s->retention[k] > 0))
            continue;
        /* a row goes once all of [t, t + width) is older than now - retention */
        double last_start = now_unix - s->retention[k] - width[k];
        sqlite3_stmt *st = s->st[del[k]];
        int budget = max_rows;
        for (int c = 0; c < (k > 0 ? s->nch : 1) && budget > 0; c++) {
            int groups = k > 0 ? s->nch - c : 1; /* rollups: a fair share per channel */
            sqlite3_bind_double(st, 1, last_start);
            sqlite3_bind_int(st, 2, (budget + groups - 1) / groups);
            if (k > 0)
                sqlite3_bind_int(st, 3, c);
            rc = step_done(st);
            if (rc != SQLITE_OK)
                return write_failed(s, rc);
            int d = sqlite3_changes(s->db);
            budget -= d;
            total += d;
        }
    }
    sqlite3_stmt *fl = s->st[W_FREELIST];
    long long free_pages = sqlite3_step(fl) == SQLITE_ROW ? sqlite3_column_int64(fl, 0) : 0;
    sqlite3_reset(fl);
    if (free_pages > 0) {
        sqlite3_stmt *v = s->st[W_VACUUM];
        while ((rc = sqlite3_step(v)) == SQLITE_ROW)
            ;
        sqlite3_reset(v);
        if (rc != SQLITE_DONE)
            return write_failed(s, rc);
    }
    return total > INT32_MAX ? INT32_MAX : (int)total;
}

static void bind_text_or_null(sqlite3_stmt *st, int i, const char *v)
{
    if (v)
        sqlite3_bind_text(st, i, v, -1, SQLITE_STATIC);
    else
        sqlite3_bind_null(st, i);
}

/* One row of a log table: time, then n text columns (NULL-safe); the
 * column `required` must not be NULL. */
static int insert_row(store_t *s, int which, double t, int n, const char *const *texts,
                      int required)
{
    if (!s || !texts[required] || !isfinite(t))
        return TD_EINVAL;
    int rc = ensure_txn(s);
    if (rc != SQLITE_OK)
        return write_failed(s, rc);
    sqlite3_stmt *st = s->st[which];
    sqlite3_bind_double(st, 1, t);
    for (int i = 0; i < n; i++)
        bind_text_or_null(st, i + 2, texts[i]);
    rc = step_done(st);
    sqlite3_clear_bindings(st);
    return rc == SQLITE_OK ? 0 : write_failed(s, rc);
}

int store_audit(store_t *s, double t, const char *client, const char *token_id, const char *field,
                const char *old_value, const char *new_value)
{
    const char *texts[5] = {client, token_id, field, old_value, new_value};
    return insert_row(s, W_AUDIT, t, 5, texts, 2);
}

int store_event(store_t *s, double t, const char *kind, const char *message)
{
    const char *texts[2] = {kind, message};
    return insert_row(s, W_EVENT, t, 2, texts, 0);
}

void store_stats(const store_t *s, store_stats_t *st)
{
    if (!st)
        return;
    memset(st, 0, sizeof *st);
    if (!s)
        return;
    st->samples = atomic_load_explicit(&s->samples, memory_order_relaxed);
    st->chunks = atomic_load_explicit(&s->chunks, memory_order_relaxed);
    st->commits = atomic_load_explicit(&s->commits, memory_order_relaxed);
    st->last_commit_s = atomic_load_explicit(&s->last_commit_s, memory_order_relaxed);
    st->file_bytes = atomic_load_explicit(&s->file_bytes, memory_order_relaxed);
}

static int meta_set(store_t *s, const char *key, const char *value)
{
    sqlite3_stmt *st = s->st[W_META];
    sqlite3_bind_text(st, 1, key, -1, SQLITE_STATIC);
    sqlite3_bind_text(st, 2, value, -1, SQLITE_TRANSIENT);
    return step_done(st);
}

static void free_store(store_t *s)
{
    finalize_all(s->st, W_N_STMT);
    sqlite3_close(s->db); /* checkpoints and removes the WAL when it is the last connection */
    if (s->enc)
        for (int c = 0; c < s->nch; c++)
            free(s->enc[c].buf);
    free(s->enc);
    free(s->buf);
    free(s->raw_buf);
    free(s->acc);
    free(s->c_acc);
    free(s);
}

void store_close(store_t *s, bool clean)
{
    if (!s)
        return;
    if (s->db && s->st[W_META]) {
        char now[32];
        snprintf(now, sizeof now, "%.3f", wall_now());
        int rc = s->have_chunk ? finish_second(s) : SQLITE_OK;
        if (rc == SQLITE_OK)
            rc = flush_minute(s);
        if (rc == SQLITE_OK)
            rc = ensure_txn(s);
        if (rc == SQLITE_OK)
            rc = meta_set(s, "closed_at", now);
        if (rc == SQLITE_OK)
            rc = meta_set(s, "clean_shutdown", clean ? "1" : "0");
        if (rc == SQLITE_OK)
            rc = step_done(s->st[W_COMMIT]);
        if (rc != SQLITE_OK && !sqlite3_get_autocommit(s->db))
            step_done(s->st[W_ROLLBACK]);
    }
    free_store(s);
}

/* ---- store_open ---- */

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
    const double ret[3] = {cfg->retention_raw_s, cfg->retention_1s_s, cfg->retention_1m_s};
    static const char *const ret_name[3] = {"retention_raw_s", "retention_1s_s", "retention_1m_s"};
    for (int k = 0; k < 3; k++)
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

/* Whether this build reads schema version v (1 and SCHEMA_VERSION); if not,
 * why names the file and the version. */
static bool version_readable(const char *path, const char *v, char *why, size_t why_len)
{
    if (atoi(v) == 1 || atoi(v) == SCHEMA_VERSION)
        return true;
    td_why(why, why_len, "schema_version: file %s has \"%s\", this build reads 1 and %d", path, v,
           SCHEMA_VERSION);
    return false;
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
        return td_from_sqlite(rc) ? td_from_sqlite(rc) : TD_EIO;
    }
    return 0;
}

/* An existing file: a schema version this build reads (1 is upgraded), rate
 * and channel names in order. */
static int check_schema(store_t *s, const store_config_t *cfg, bool *crashed, char *why,
                        size_t why_len)
{
    char v[64];
    int rc = meta_get(s->db, "schema_version", v, sizeof v);
    if (rc != SQLITE_OK)
        return sql_fail(s->db, rc, "meta", why, why_len);
    if (!version_readable(cfg->path, v, why, why_len))
        return TD_ENOTSUP;
    if (atoi(v) == 1 && (rc = upgrade_v1(s, why, why_len)) != 0)
        return rc;
    rc = meta_get(s->db, "rate_hz", v, sizeof v);
    if (rc != SQLITE_OK)
        return sql_fail(s->db, rc, "meta", why, why_len);
    if (strtod(v, NULL) != cfg->rate_hz) {
        td_why(why, why_len, "rate_hz: file %s has %s, config %g", cfg->path, v, cfg->rate_hz);
        return TD_EINVAL;
    }
    sqlite3_stmt *st = NULL;
    rc = sqlite3_prepare_v2(s->db, "SELECT id, name FROM channels ORDER BY id", -1, &st, NULL);
    if (rc != SQLITE_OK)
        return sql_fail(s->db, rc, "channels", why, why_len);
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
        return sql_fail(s->db, rc, "channels", why, why_len);
    if (n != cfg->n_channels) {
        td_why(why, why_len, "channels: file %s has %d, config %d (\"%s\" missing)", cfg->path, n,
               cfg->n_channels, cfg->channels[n]);
        return TD_EINVAL;
    }
    rc = meta_get(s->db, "clean_shutdown", v, sizeof v);
    if (rc != SQLITE_OK)
        return sql_fail(s->db, rc, "meta", why, why_len);
    *crashed = strcmp(v, "1") != 0;
    return 0;
}

/* Rebuilds what a crash can leave behind (idempotent after a clean close):
 * the 1 s row of each channel's newest chunk (written only when a second
 * completes) and the 1 min rows from the newest one on (written once a
 * minute). Also finds where appends continue. */
static int repair(store_t *s, char *why, size_t why_len)
{
    sqlite3_stmt *last = NULL, *last_1m = NULL, *redo_1m = NULL;
    int rc = sqlite3_prepare_v2(s->db,
                                "SELECT t0, off, n, data FROM raw WHERE channel = ?1 "
                                "ORDER BY t0 DESC LIMIT 1",
                                -1, &last, NULL);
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
    for (int c = 0; rc == SQLITE_OK && c < s->nch; c++) {
        int64_t newest = -1; /* second of the channel's newest chunk */
        sqlite3_bind_int(last, 1, c);
        if ((rc = sqlite3_step(last)) == SQLITE_ROW) {
            newest = sqlite3_column_int64(last, 0);
            int n = sqlite3_column_int(last, 2);
            double end = (double)newest + sqlite3_column_double(last, 1) + (n - 1) / s->rate;
            s->last_t = end > s->last_t ? end : s->last_t;
            s->file_t0 = newest > s->file_t0 ? newest : s->file_t0;
            const void *blob = sqlite3_column_blob(last, 3);
            float *x = s->buf + (size_t)c * s->cap;
            if (n >= 1 && n < s->cap && blob &&
                !decode(blob, (size_t)sqlite3_column_bytes(last, 3), n, x)) {
                agg_t a = agg_slice(x, 0, n);
                if (a.count > 0)
                    rc = bind_rollup(s->st[W_R1S], c, newest, &a);
            }
        }
        rc = rc == SQLITE_ROW || rc == SQLITE_DONE ? SQLITE_OK : rc;
        sqlite3_reset(last);
        if (rc != SQLITE_OK || !redo_minutes)
            continue;
        /* a crash loses at most the minute of the newest chunk and the one before;
         * older minutes are complete (bounded work however old the newest 1 min row) */
        bool have = newest >= 0;
        int64_t from = have ? minute_of(newest) - 60 : 0;
        sqlite3_bind_int(last_1m, 1, c);
        if (sqlite3_step(last_1m) == SQLITE_ROW && sqlite3_column_type(last_1m, 0) != SQLITE_NULL) {
            int64_t m = sqlite3_column_int64(last_1m, 0);
            from = !have || m > from ? m : from;
            have = true;
        }
        sqlite3_reset(last_1m);
        if (have) {
            sqlite3_bind_int(redo_1m, 1, c);
            sqlite3_bind_int64(redo_1m, 2, from);
            rc = step_done(redo_1m);
        }
    }
    sqlite3_finalize(last);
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

static bool alloc_buffers(store_t *s)
{
    s->buf = malloc((size_t)s->nch * (size_t)s->cap * sizeof *s->buf);
    s->raw_buf = malloc(codec_bound(s->cap) > 1 + 4 * (size_t)s->cap ? codec_bound(s->cap)
                                                                     : 1 + 4 * (size_t)s->cap);
    s->enc = calloc((size_t)s->nch, sizeof *s->enc);
    s->acc = malloc((size_t)s->nch * sizeof *s->acc);
    s->c_acc = malloc((size_t)s->nch * sizeof *s->c_acc);
    if (!s->buf || !s->raw_buf || !s->enc || !s->acc || !s->c_acc)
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
    s->nch = cfg->n_channels;
    s->rate = cfg->rate_hz;
    s->retention[0] = cfg->retention_raw_s;
    s->retention[1] = cfg->retention_1s_s;
    s->retention[2] = cfg->retention_1m_s;
    s->cap = (int)ceil(2 * cfg->rate_hz) + 1;
    s->last_t = -INFINITY;
    s->file_t0 = -1;
    s->acc_minute = s->c_acc_minute = -1;
    if (!alloc_buffers(s)) {
        td_why(why, why_len, "store: out of memory");
        goto out_free;
    }
    char what[320];
    snprintf(what, sizeof what, "open %s", cfg->path);
    int rc = sqlite3_open_v2(
        cfg->path, &s->db, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_NOMUTEX, NULL);
    if (rc != SQLITE_OK) {
        sql_fail(s->db, rc, what, why, why_len);
        goto out_free;
    }
    sqlite3_busy_timeout(s->db, BUSY_TIMEOUT_MS);
    /* page size and auto_vacuum take effect only before the first table (and before WAL);
     * journal_mode is the first statement that touches the file */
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
        if (err != TD_ENOTSUP) /* name the file: these are the first statements that read it */
            sql_fail(s->db, sqlite3_errcode(s->db), what, why, why_len);
        goto out_free;
    }
    for (int i = 0; i < W_FIRST_TABLE_STMT; i++) {
        rc = sqlite3_prepare_v2(s->db, writer_sql[i], -1, &s->st[i], NULL);
        if (rc != SQLITE_OK) {
            sql_fail(s->db, rc, writer_sql[i], why, why_len);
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
        rc = sqlite3_exec(s->db, schema_sql, NULL, NULL, &msg);
        if (rc != SQLITE_OK) {
            td_why(why, why_len, "schema: %s", msg ? msg : sqlite3_errstr(rc));
            sqlite3_free(msg);
            goto out_rollback;
        }
    }
    for (int i = W_FIRST_TABLE_STMT; i < W_N_STMT; i++) {
        rc = sqlite3_prepare_v2(s->db, writer_sql[i], -1, &s->st[i], NULL);
        if (rc != SQLITE_OK) {
            char w2[400];
            snprintf(w2, sizeof w2, "%s: not a torsiond store", what);
            sql_fail(s->db, rc, w2, why, why_len);
            goto out_rollback;
        }
    }
    if (exists ? check_schema(s, cfg, crashed, why, why_len) || repair(s, why, why_len)
               : fill_schema(s, cfg, why, why_len))
        goto out_rollback;
    char now[32];
    snprintf(now, sizeof now, "%.3f", wall_now());
    rc = meta_set(s, "clean_shutdown", "0");
    if (rc == SQLITE_OK)
        rc = meta_set(s, "opened_at", now);
    if (rc == SQLITE_OK)
        rc = step_done(s->st[W_COMMIT]);
    if (rc != SQLITE_OK) {
        sql_fail(s->db, rc, what, why, why_len);
        goto out_rollback;
    }
    sqlite3_stmt *ps = NULL;
    if (sqlite3_prepare_v2(s->db, "PRAGMA page_size", -1, &ps, NULL) == SQLITE_OK &&
        sqlite3_step(ps) == SQLITE_ROW)
        s->page_size = sqlite3_column_int64(ps, 0);
    sqlite3_finalize(ps);
    update_file_bytes(s);
    return s;

out_rollback:
    if (!sqlite3_get_autocommit(s->db))
        step_done(s->st[W_ROLLBACK]);
out_free:
    free_store(s);
    return NULL;
}

/* ---- readers ---- */

enum { R_RAW, R_1S, R_1M, R_FIRST_RAW, R_FIRST_1S, R_FIRST_1M, R_EVENTS, R_AUDIT, R_N_STMT };

static const char *const reader_sql[R_N_STMT] = {
    [R_RAW] = "SELECT t0, n, off, data FROM raw WHERE channel = ?1 AND t0 > ?2 AND t0 < ?3 "
              "ORDER BY t0",
    [R_1S] = "SELECT t, count, min, max, sum, sumsq FROM rollup_1s "
             "WHERE channel = ?1 AND t >= ?2 AND t < ?3 ORDER BY t",
    [R_1M] = "SELECT t, count, min, max, sum, sumsq FROM rollup_1m "
             "WHERE channel = ?1 AND t >= ?2 AND t < ?3 ORDER BY t",
    [R_FIRST_RAW] = "SELECT t0 FROM raw WHERE channel = ?1 ORDER BY t0 LIMIT 1",
    [R_FIRST_1S] = "SELECT t FROM rollup_1s WHERE channel = ?1 ORDER BY t LIMIT 1",
    [R_FIRST_1M] = "SELECT t FROM rollup_1m WHERE channel = ?1 ORDER BY t LIMIT 1",
    [R_EVENTS] = "SELECT id, t, kind, message FROM events WHERE id > ?1 ORDER BY id LIMIT ?2",
    [R_AUDIT] = "SELECT id, t, client, token, field, old, new FROM audit WHERE id > ?1 "
                "ORDER BY id LIMIT ?2",
};

struct store_reader {
    sqlite3 *db;
    sqlite3_stmt *st[R_N_STMT];
    double rate; /* Hz */
    int nch;
    char names[STORE_MAX_CHANNELS][STORE_NAME_MAX];
    float *dec; /* decoded chunk */
    int dec_cap;
};

void store_reader_close(store_reader_t *r)
{
    if (!r)
        return;
    finalize_all(r->st, R_N_STMT);
    sqlite3_close(r->db);
    free(r->dec);
    free(r);
}

store_reader_t *store_reader_open(const char *path, char *why, size_t why_len)
{
    if (!path || !path[0]) {
        td_why(why, why_len, "path: empty");
        return NULL;
    }
    store_reader_t *r = calloc(1, sizeof *r);
    if (!r) {
        td_why(why, why_len, "reader: out of memory");
        return NULL;
    }
    char what[320];
    snprintf(what, sizeof what, "open %s", path);
    int rc = sqlite3_open_v2(path, &r->db, SQLITE_OPEN_READONLY | SQLITE_OPEN_NOMUTEX, NULL);
    if (rc != SQLITE_OK) {
        sql_fail(r->db, rc, what, why, why_len);
        goto out_close;
    }
    sqlite3_busy_timeout(r->db, BUSY_TIMEOUT_MS);
    char v[64];
    rc = meta_get(r->db, "schema_version", v, sizeof v);
    if (rc != SQLITE_OK) {
        sql_fail(r->db, rc, what, why, why_len);
        goto out_close;
    }
    if (!version_readable(path, v, why, why_len)) /* the queries read 1 and 2 alike */
        goto out_close;
    rc = meta_get(r->db, "rate_hz", v, sizeof v);
    r->rate = strtod(v, NULL);
    if (rc != SQLITE_OK || !(r->rate > 0)) {
        td_why(why, why_len, "%s: meta rate_hz missing or bad", what);
        goto out_close;
    }
    sqlite3_stmt *st = NULL;
    rc = sqlite3_prepare_v2(r->db, "SELECT id, name FROM channels ORDER BY id", -1, &st, NULL);
    while (st && (rc = sqlite3_step(st)) == SQLITE_ROW) {
        const char *name = (const char *)sqlite3_column_text(st, 1);
        if (r->nch >= STORE_MAX_CHANNELS || sqlite3_column_int(st, 0) != r->nch || !name) {
            rc = SQLITE_CORRUPT;
            break;
        }
        snprintf(r->names[r->nch++], STORE_NAME_MAX, "%s", name);
    }
    sqlite3_finalize(st);
    if (rc != SQLITE_DONE) {
        sql_fail(r->db, rc, "channels", why, why_len);
        goto out_close;
    }
    for (int i = 0; i < R_N_STMT; i++) {
        rc = sqlite3_prepare_v2(r->db, reader_sql[i], -1, &r->st[i], NULL);
        if (rc != SQLITE_OK) {
            sql_fail(r->db, rc, reader_sql[i], why, why_len);
            goto out_close;
        }
    }
    return r;

out_close:
    store_reader_close(r);
    return NULL;
}

static int channel_id(const store_reader_t *r, const char *name)
{
    for (int c = 0; name && c < r->nch; c++)
        if (!strcmp(r->names[c], name))
            return c;
    return -1;
}

/* Common argument checks of the range queries: 0 or TD_EINVAL with why. */
static int check_range(const store_reader_t *r, const char *channel, double from, double to,
                       int *ch, char *why, size_t why_len)
{
    if (!r) {
        td_why(why, why_len, "reader: NULL");
        return TD_EINVAL;
    }
    *ch = channel_id(r, channel);
    if (*ch < 0) {
        td_why(why, why_len, "channel: unknown \"%s\"", channel ? channel : "(null)");
        return TD_EINVAL;
    }
    if (!isfinite(from) || !isfinite(to)) {
        td_why(why, why_len, "from, to: must be finite Unix seconds");
        return TD_EINVAL;
    }
    if (!(from < to)) {
        td_why(why, why_len, "from: must be < to");
        return TD_EINVAL;
    }
    return 0;
}

static int ensure_dec(store_reader_t *r, int n)
{
    if (n <= r->dec_cap)
        return 0;
    float *p = realloc(r->dec, (size_t)n * sizeof *p);
    if (!p)
        return TD_ENOMEM;
    r->dec = p;
    r->dec_cap = n;
    return 0;
}

/* Calls fn(ctx, t, v) for every non-NaN raw sample of channel ch in
 * [from, to), oldest first, until fn returns false. 0 or a td_err code. */
typedef bool (*sample_fn)(void *ctx, double t, double v);

static int scan_raw(store_reader_t *r, int ch, double from, double to, sample_fn fn, void *ctx,
                    char *why, size_t why_len)
{
    sqlite3_stmt *st = r->st[R_RAW];
    sqlite3_bind_int(st, 1, ch);
    sqlite3_bind_double(st, 2, floor(from) - 4); /* a chunk spans less than 3 s */
    sqlite3_bind_double(st, 3, to);
    int rc, err = 0;
    bool more = true;
    while (more && (rc = sqlite3_step(st)) == SQLITE_ROW) {
        double t0 = (double)sqlite3_column_int64(st, 0);
        int n = sqlite3_column_int(st, 1);
        double off = sqlite3_column_double(st, 2);
        const void *blob = sqlite3_column_blob(st, 3);
        size_t len = (size_t)sqlite3_column_bytes(st, 3);
        if (n >= 1 && t0 + off + (n - 1) / r->rate < from)
            continue; /* ends before the range: not decoded */
        if (n < 1 || n > CHUNK_N_MAX || !blob) {
            err = TD_EPARSE;
        } else if (!(err = ensure_dec(r, n)) && (err = decode(blob, len, n, r->dec)) != 0) {
            err = TD_EPARSE;
        }
        if (err) {
            td_why(why, why_len, "raw: chunk %s/%.0f is %s", r->names[ch], t0,
                   err == TD_ENOMEM ? "too large for memory" : "malformed");
            break;
        }
        for (int i = 0; i < n; i++) {
            double t = t0 + off + i / r->rate;
            if (t < from)
                continue;
            if (t >= to) {
                more = false;
                break;
            }
            if (isnan(r->dec[i]))
                continue;
            if (!fn(ctx, t, r->dec[i])) {
                more = false;
                break;
            }
        }
    }
    if (!err && more && rc != SQLITE_DONE)
        err = sql_fail(r->db, rc, "raw", why, why_len);
    sqlite3_reset(st);
    return err;
}

typedef struct {
    long max, n;
    double *t, *v;
} raw_ctx_t;

static bool raw_collect(void *ctx, double t, double v)
{
    raw_ctx_t *c = ctx;
    if (c->n >= c->max)
        return false;
    c->t[c->n] = t;
    c->v[c->n] = v;
    c->n++;
    return c->n < c->max;
}

long store_raw(store_reader_t *r, const char *channel, double from, double to, long max, double *t,
               double *v, char *why, size_t why_len)
{
    int ch;
    int err = check_range(r, channel, from, to, &ch, why, why_len);
    if (err)
        return err;
    if (max < 0 || (max > 0 && (!t || !v))) {
        td_why(why, why_len, "max: must be >= 0 with t and v for max samples");
        return TD_EINVAL;
    }
    if (max == 0)
        return 0;
    raw_ctx_t c = {max, 0, t, v};
    err = scan_raw(r, ch, from, to, raw_collect, &c, why, why_len);
    return err ? err : c.n;
}

/* Buckets accumulate sum in .mean and sum of squares in .rms until finish_buckets. */
typedef struct {
    store_bucket_t *out;
    int points;
    double from, w;
} bucket_ctx_t;

static inline void bucket_add(bucket_ctx_t *b, double t, long count, double mn, double mx,
                              double sum, double sumsq)
{
    long i = (long)((t - b->from) / b->w);
    if (i < 0)
        return;
    if (i >= b->points)
        i = b->points - 1;
    store_bucket_t *o = &b->out[i];
    o->count += count;
    o->min = mn < o->min ? mn : o->min;
    o->max = mx > o->max ? mx : o->max;
    o->mean += sum;
    o->rms += sumsq;
}

static bool bucket_sample(void *ctx, double t, double v)
{
    if (isfinite(v))
        bucket_add(ctx, t, 1, v, v, v, v * v);
    return true;
}

static int rollup_buckets(store_reader_t *r, sqlite3_stmt *st, int ch, bucket_ctx_t *b, double to,
                          char *why, size_t why_len)
{
    sqlite3_bind_int(st, 1, ch);
    sqlite3_bind_double(st, 2, b->from);
    sqlite3_bind_double(st, 3, to);
    int rc;
    while ((rc = sqlite3_step(st)) == SQLITE_ROW)
        bucket_add(b, (double)sqlite3_column_int64(st, 0), (long)sqlite3_column_int64(st, 1),
                   sqlite3_column_double(st, 2), sqlite3_column_double(st, 3),
                   sqlite3_column_double(st, 4), sqlite3_column_double(st, 5));
    sqlite3_reset(st);
    return rc == SQLITE_DONE ? 0 : sql_fail(r->db, rc, "rollup", why, why_len);
}

/* Start of the oldest row of a tier for channel ch, +inf when it has none. */
static double tier_first(store_reader_t *r, int tier, int ch)
{
    sqlite3_stmt *st = r->st[R_FIRST_RAW + tier];
    sqlite3_bind_int(st, 1, ch);
    double t = sqlite3_step(st) == SQLITE_ROW ? (double)sqlite3_column_int64(st, 0) : INFINITY;
    sqlite3_reset(st);
    return t;
}

int store_history(store_reader_t *r, const char *channel, double from, double to, int points,
                  store_bucket_t *out, store_tier_t *tier, char *why, size_t why_len)
{
    int ch;
    int err = check_range(r, channel, from, to, &ch, why, why_len);
    if (err)
        return err;
    if (points < 1 || points > POINTS_MAX) {
        td_why(why, why_len, "points: must be in [1, %d]", POINTS_MAX);
        return TD_EINVAL;
    }
    if (!out) {
        td_why(why, why_len, "out: NULL");
        return TD_EINVAL;
    }
    static const double res[3] = {0, 1, 60}; /* s per row of each tier */
    double w = (to - from) / points;
    int k = w < 1 ? STORE_TIER_RAW : (w < 60 ? STORE_TIER_1S : STORE_TIER_1M);
    /* a finer tier cut by its retention gives way to a coarser one that reaches further back */
    double first = tier_first(r, k, ch);
    while (k < STORE_TIER_1M && first > from) {
        double coarser = tier_first(r, k + 1, ch);
        if (!(coarser + res[k + 1] <= first))
            break;
        k++;
        first = coarser;
    }
    for (int i = 0; i < points; i++)
        out[i] = (store_bucket_t){from + i * w, 0, INFINITY, -INFINITY, 0, 0};
    bucket_ctx_t b = {out, points, from, w};
    if (k == STORE_TIER_RAW)
        err = scan_raw(r, ch, from, to, bucket_sample, &b, why, why_len);
    else
        err = rollup_buckets(r, r->st[k == STORE_TIER_1S ? R_1S : R_1M], ch, &b, to, why, why_len);
    if (err)
        return err;
    for (int i = 0; i < points; i++) {
        store_bucket_t *o = &out[i];
        if (o->count > 0) {
            o->mean /= (double)o->count;
            o->rms = sqrt(o->rms / (double)o->count);
        } else
            o->min = o->max = o->mean = o->rms = NAN;
    }
    if (tier)
        *tier = (store_tier_t)k;
    return 0;
}

static cJSON *json_text(sqlite3_stmt *st, int col)
{
    const unsigned char *v = sqlite3_column_text(st, col);
    return v ? cJSON_CreateString((const char *)v) : cJSON_CreateNull();
}

/* Rows of an events or audit statement as a JSON array text, or NULL. */
static char *rows_json(store_reader_t *r, int which, long after_id, int max,
                       const char *const *names, int ncols)
{
    if (!r || max < 0)
        return NULL;
    sqlite3_stmt *st = r->st[which];
    cJSON *arr = cJSON_CreateArray();
    if (!arr)
        return NULL;
    sqlite3_bind_int64(st, 1, after_id);
    sqlite3_bind_int(st, 2, max);
    int rc;
    bool ok = true;
    while (ok && (rc = sqlite3_step(st)) == SQLITE_ROW) {
        cJSON *o = cJSON_CreateObject();
        if (!o || !cJSON_AddItemToArray(arr, o)) {
            cJSON_Delete(o);
            ok = false;
        }
        for (int c = 0; ok && c < ncols; c++) {
            cJSON *v = c < 2 ? cJSON_CreateNumber(sqlite3_column_double(st, c)) : json_text(st, c);
            if (!v || !cJSON_AddItemToObject(o, names[c], v)) {
                cJSON_Delete(v);
                ok = false;
            }
        }
    }
    sqlite3_reset(st);
    char *text = ok && rc == SQLITE_DONE ? cJSON_PrintUnformatted(arr) : NULL;
    cJSON_Delete(arr);
    return text;
}

char *store_events_json(store_reader_t *r, long after_id, int max)
{
    static const char *const names[] = {"id", "t", "kind", "message"};
    return rows_json(r, R_EVENTS, after_id, max, names, 4);
}

char *store_audit_json(store_reader_t *r, long after_id, int max)
{
    static const char *const names[] = {"id", "t", "client", "token", "field", "old", "new"};
    return rows_json(r, R_AUDIT, after_id, max, names, 7);
}

double store_last_t(const store_t *s)
{
    return s->last_t;
}
