/* Benchmark of the time-series store (storage/store.h): sustained samples/s
 * the writer absorbs, bytes per sample on disk for realistic signals, the
 * time of a 1000-point history query over 24 h of 1 kHz data, and the insert
 * path of rig mode (60,000-sample batches through writer_insert_sync one
 * after another, with and without fsync; store_insert and its commit apart;
 * the cost of late samples). Prints the targets beside the figures;
 * never fails on them. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <sqlite3.h>

#include "bench/bench.h"
#include "daemon/writer.h"
#include "storage/store.h"

#define NCH       11
#define RATE      1000.0
#define SIM_S     60   /* the real-time cadence's stream and the size figures */
#define LONG_S    3600 /* the writer cadence's stream: the SIM_S signal, repeated */
#define COMMIT_N  250  /* samples per commit at the real-time cadence: 250 ms at 1 kHz */
#define RUNS      3
#define T_START   1700000000.0
#define HIST_RUNS 21

static const char *const names[NCH] = {
    "motor_speed_rpm",    "tool_speed_rpm",      "motor_torque_Nm",   "load_torque_Nm",
    "shaft_in_torque_Nm", "shaft_out_torque_Nm", "housing_angle_rad", "housing_torque_Nm",
    "damping_Nspm",       "damping_cmd_Nspm",    "stator_current_A"};
static const char *const units[NCH] = {"rpm", "rpm", "N m",   "N m",   "N m", "N m",
                                       "rad", "N m", "N s/m", "N s/m", "A"};

static double median(const double *x, int n)
{
    double s[64]; /* n <= 64 */
    memcpy(s, x, sizeof *x * (size_t)n);
    qsort(s, (size_t)n, sizeof *s, cmp);
    return s[n / 2];
}

/* The q-quantile of x[n] (sorts x). */
static double quantile(double *x, int n, double q)
{
    qsort(x, (size_t)n, sizeof *x, cmp);
    int i = (int)(q * (n - 1) + 0.5);
    return x[i < n ? i : n - 1];
}

/* Noise-free drive-train signals: the running drive's modes (4.88, 51.42,
 * 92.25 Hz) and the 100 Hz torque ripple of the 50 Hz supply on each
 * channel's level; the shaft torques swing through zero as at resonance. */
static void signal_harmonic(double t, double *v)
{
    const double w1 = 2 * M_PI * 4.883, w2 = 2 * M_PI * 51.42, w3 = 2 * M_PI * 92.248;
    const double ws = 2 * M_PI * 50.0;
    v[0] = 1465 + 3.0 * sin(w1 * t) + 0.2 * sin(w2 * t);
    v[1] = 344.7 + 1.1 * sin(w1 * t + 0.4) + 0.05 * sin(w2 * t);
    v[2] = 143 + 60 * sin(w1 * t) + 8 * sin(2 * ws * t) + 3 * sin(w2 * t);
    v[3] = 143 * (1 + 0.5 * sin(w1 * 0.5 * t));
    v[4] = 143 + 420 * sin(w1 * t) + 35 * sin(w2 * t + 1) + 6 * sin(w3 * t);
    v[5] = 608 + 1700 * sin(w1 * t + 0.2) + 90 * sin(w2 * t) + 10 * sin(w3 * t);
    v[6] = 0.02 + 0.006 * sin(w1 * t) + 4e-4 * sin(w3 * t);
    v[7] = 158 + 47 * sin(w1 * t) + 3 * sin(w3 * t);
    v[8] = 1125;
    v[9] = 1125 + 400 * sin(w1 * t);
    v[10] = 38.8 + 2 * sin(w1 * t) + 0.3 * sin(2 * ws * t); /* RMS current */
}

/* Channel 4 (shaft_in_torque_Nm) of signal_harmonic alone. */
static void signal_harmonic_one(double t, double *v)
{
    const double w1 = 2 * M_PI * 4.883, w2 = 2 * M_PI * 51.42, w3 = 2 * M_PI * 92.248;
    *v = 143 + 420 * sin(w1 * t) + 35 * sin(w2 * t + 1) + 6 * sin(w3 * t);
}

static unsigned long long rng = 88172645463325252ull;
static double uniform(void)
{
    rng ^= rng << 13;
    rng ^= rng >> 7;
    rng ^= rng << 17;
    return ((rng >> 11) + 0.5) * (1.0 / 9007199254740992.0);
}
static double gauss(void)
{
    return sqrt(-2 * log(uniform())) * cos(2 * M_PI * uniform());
}

/* Random walks on the same levels, step sigma = 1e-4 of the level (1e-4 rad
 * for the angle). */
static const double walk_level[NCH] = {1465, 344.7, 143, 143, 143, 608, 1, 158, 1125, 1125, 38.8};
static void signal_walk(double *state, double *v)
{
    for (int c = 0; c < NCH; c++) {
        state[c] += 1e-4 * walk_level[c] * gauss();
        v[c] = state[c];
    }
}

static store_t *open_store(const char *path, int nch, int first)
{
    store_config_t cfg = {.path = path,
                          .n_channels = nch,
                          .channels = names + first,
                          .units = units + first,
                          .rate_hz = RATE,
                          .retention_raw_s = 86400,
                          .retention_1s_s = 30 * 86400.0,
                          .retention_1m_s = 730 * 86400.0};
    char why[256];
    bool crashed;
    store_t *s = store_open(&cfg, &crashed, why, sizeof why);
    if (!s)
        fprintf(stderr, "bench_store: %s\n", why);
    return s;
}

static void temp_path(char *buf, size_t len, const char *tag)
{
    snprintf(buf, len, "/tmp/bench_store_%s_%ld.db", tag, (long)getpid());
}

static void remove_db(const char *path)
{
    char p[300];
    unlink(path);
    snprintf(p, sizeof p, "%s-wal", path);
    unlink(p);
    snprintf(p, sizeof p, "%s-shm", path);
    unlink(p);
    snprintf(p, sizeof p, "%s.lock", path); /* the writer's lock file (storage/store.h) */
    unlink(p);
}

static long long file_size(const char *path)
{
    struct stat st;
    return stat(path, &st) ? -1 : (long long)st.st_size;
}

/* Writes n frames of v[n][NCH] at 1 kHz and returns the wall time of the
 * appends and commits, or -1. Commits every COMMIT_N frames (the real-time
 * cadence: what the daemon's writer does when the engine runs at speed 1), or
 * with wall_cadence as daemon/writer.c does: when WRITER_COMMIT_S of wall
 * time has passed (checked every 1024 frames), which is how a writer that is
 * behind catches up. n may exceed n_v: v repeats. *commits gets the number
 * of commits. */
static double write_frames(store_t *s, const double *v, long n_v, long n, double t_start,
                           bool wall_cadence, long *commits)
{
    double t0 = now(), last = t0;
    *commits = 0;
    for (long i = 0; i < n; i++) {
        if (store_append(s, t_start + i / RATE, v + (i % n_v) * NCH))
            return -1;
        bool due = wall_cadence ? (i & 1023) == 1023 && now() - last >= WRITER_COMMIT_S
                                : (i + 1) % COMMIT_N == 0;
        if (due) {
            if (store_commit(s))
                return -1;
            last = now();
            ++*commits;
        }
    }
    if (store_commit(s))
        return -1;
    ++*commits;
    return now() - t0;
}

/* RUNS fresh stores of n frames each; prints the median rates and returns the
 * path of the last file (kept for the size figures) in path. */
static int throughput(const double *v, long n_v, long n, bool wall_cadence, char *path,
                      size_t path_len)
{
    double wall[RUNS], total[RUNS];
    long commits = 0;
    temp_path(path, path_len, wall_cadence ? "wall" : "rate");
    for (int r = 0; r < RUNS; r++) {
        remove_db(path);
        store_t *s = open_store(path, NCH, 0);
        if (!s)
            return 1;
        double t0 = now();
        wall[r] = write_frames(s, v, n_v, n, T_START, wall_cadence, &commits);
        store_close(s, true); /* the last checkpoint: every WAL frame reaches the file */
        total[r] = now() - t0;
        if (wall[r] < 0) {
            fprintf(stderr, "bench_store: write failed\n");
            return 1;
        }
    }
    double samples = (double)n * NCH, w_med = median(wall, RUNS), t_med = median(total, RUNS);
    if (wall_cadence)
        printf(
            "  writer cadence (a commit per %.0f ms of wall time, as daemon/writer.c), %.0f s of "
            "data, %ld commits:\n",
            1e3 * WRITER_COMMIT_S, n / RATE, commits);
    else
        printf("  real-time cadence (a commit per %d frames = %.0f ms of data), %.0f s of data, "
               "%ld commits:\n",
               COMMIT_N, 1e3 * COMMIT_N / RATE, n / RATE, commits);
    printf("    %6.2f M samples/s incl. the final checkpoint at close (median of %d: %.1f / %.1f / "
           "%.1f ms)%s\n",
           samples / t_med / 1e6, RUNS, 1e3 * total[0], 1e3 * total[1], 1e3 * total[2],
           wall_cadence ? "; target >= 10 M/s" : "");
    printf("    %6.2f M samples/s appends and commits only (median %.1f ms)\n",
           samples / w_med / 1e6, 1e3 * w_med);
    if (!wall_cadence)
        printf(
            "    %.0f us per %d ms of data: the writer is busy %.2f %% of the time at real time\n",
            1e6 * t_med / commits, (int)(1e3 * COMMIT_N / RATE), 100 * t_med / (n / RATE));
    return 0;
}

/* The single value of sql (?1 bound to c when c >= 0) over the file, per sample. */
static double per_sample(const char *path, const char *sql, int c, double samples)
{
    sqlite3 *db;
    double b = -1;
    if (sqlite3_open_v2(path, &db, SQLITE_OPEN_READONLY, NULL) == SQLITE_OK) {
        sqlite3_stmt *st;
        if (sqlite3_prepare_v2(db, sql, -1, &st, NULL) == SQLITE_OK) {
            if (c >= 0)
                sqlite3_bind_int(st, 1, c);
            if (sqlite3_step(st) == SQLITE_ROW)
                b = sqlite3_column_double(st, 0) / samples;
            sqlite3_finalize(st);
        }
    }
    sqlite3_close(db);
    return b;
}

static const char *const SQL_BLOBS = "SELECT sum(length(data)) FROM raw";
static const char *const SQL_BLOBS_CH = "SELECT sum(length(data)) FROM raw WHERE channel = ?1";
/* pages of the time-series tables: the file without its fixed schema pages */
static const char *const SQL_TIERS =
    "SELECT sum(pgsize) FROM dbstat WHERE name IN ('raw', 'rollup_1s', 'rollup_1m')";

static void print_size(const char *what, const char *path, double samples)
{
    long long bytes = file_size(path);
    printf("  %-17s %5.2f B/sample (file %lld B); raw and rollup pages %.2f; packed chunks %.2f\n",
           what, (double)bytes / samples, bytes, per_sample(path, SQL_TIERS, -1, samples),
           per_sample(path, SQL_BLOBS, -1, samples));
}

static int bench_throughput(void)
{
    const long n = (long)(SIM_S * RATE);
    double *v = malloc(sizeof *v * NCH * (size_t)n);
    if (!v)
        return 1;
    for (long i = 0; i < n; i++)
        signal_harmonic(i / RATE, v + i * NCH);
    printf("writer: %d channels x %.0f Hz; fresh file per run, closed cleanly\n", NCH, RATE);
    char path[256];
    if (throughput(v, n, (long)(LONG_S * RATE), true, path, sizeof path))
        return 1;
    remove_db(path);
    if (throughput(v, n, n, false, path, sizeof path))
        return 1;
    double samples = (double)n * NCH;
    printf("bytes per sample on disk (file after clean close / samples; target <= 4, stretch "
           "<= 2):\n");
    print_size("harmonic signals", path, samples);
    for (int c = 0; c < NCH; c++)
        printf("    %-20s %5.2f B/sample (packed chunk)\n", names[c],
               per_sample(path, SQL_BLOBS_CH, c, (double)n));
    remove_db(path);

    double state[NCH];
    memcpy(state, walk_level, sizeof state);
    for (long i = 0; i < n; i++)
        signal_walk(state, v + i * NCH);
    temp_path(path, sizeof path, "walk");
    remove_db(path);
    store_t *s = open_store(path, NCH, 0);
    long commits;
    if (!s || write_frames(s, v, n, n, T_START, false, &commits) < 0)
        return 1;
    store_close(s, true);
    /* entropy of a Gaussian step in float32 ulps: log2(sigma/ulp * sqrt(2 pi e)) bits */
    double h = 0;
    for (int c = 0; c < NCH; c++) {
        int e;
        frexp(walk_level[c], &e);
        double ulp = ldexp(1.0, e - 24);
        h += log2(1e-4 * walk_level[c] / ulp * sqrt(2 * M_PI * M_E)) / 8;
    }
    print_size("random walks", path, samples);
    printf("    (entropy of the walks' float32 steps: %.2f B/sample, the floor for any lossless "
           "code)\n",
           h / NCH);
    remove_db(path);
    free(v);
    return 0;
}

static const char *tier_name(store_tier_t t)
{
    return t == STORE_TIER_RAW ? "raw" : t == STORE_TIER_1S ? "1 s" : "1 min";
}

/* Median time of a history query of channel 4 on an open reader; *open_s the
 * median time of store_reader_open + the query + store_reader_close. */
static double time_history(const char *path, double from, double to, int points, store_tier_t *tier,
                           double *open_s)
{
    char why[256];
    store_bucket_t *b = malloc(sizeof *b * (size_t)points);
    double t[HIST_RUNS], t_open[HIST_RUNS];
    store_reader_t *r = store_reader_open(path, why, sizeof why);
    for (int i = 0; r && b && i < HIST_RUNS; i++) {
        double t0 = now();
        if (store_history(r, names[4], from, to, points, b, tier, why, sizeof why))
            break;
        t[i] = now() - t0;
        store_reader_t *r2 = store_reader_open(path, why, sizeof why);
        if (!r2 || store_history(r2, names[4], from, to, points, b, tier, why, sizeof why))
            break;
        store_reader_close(r2);
        t_open[i] = now() - t0 - t[i];
        if (i == HIST_RUNS - 1) {
            free(b);
            store_reader_close(r);
            *open_s = median(t_open, HIST_RUNS);
            return median(t, HIST_RUNS);
        }
    }
    fprintf(stderr, "bench_store: %s\n", why);
    free(b);
    store_reader_close(r);
    return -1;
}

static int bench_history(void)
{
    char path[256];
    temp_path(path, sizeof path, "day");
    remove_db(path);
    store_t *s = open_store(path, 1, 4);
    if (!s)
        return 1;
    double w0 = now(), hours = 24;
    long i = 0;
    for (int h = 0; h < 24; h++) {
        for (long k = 0; k < 3600 * (long)RATE; k++, i++) {
            double t = i / RATE, v;
            signal_harmonic_one(t, &v);
            if (store_append(s, T_START + t, &v) || ((i + 1) % COMMIT_N == 0 && store_commit(s))) {
                fprintf(stderr, "bench_store: write failed\n");
                return 1;
            }
        }
        if (h == 0 && 24 * (now() - w0) > 60) {
            printf("history: 24 h would take %.0f s to generate; using 2 h instead\n",
                   24 * (now() - w0));
            hours = 2;
        }
        if (h + 1 >= hours)
            break;
    }
    store_commit(s);
    double gen = now() - w0;
    store_close(s, true);
    double span = hours * 3600;
    printf("history: %.0f h of 1 kHz data of one channel (%s) generated in %.1f s "
           "(%.2f M samples/s incl. the signal), medians of %d queries:\n",
           hours, names[4], gen, span * RATE / gen / 1e6, HIST_RUNS);
    print_size("that file", path, span * RATE);
    static const double spans[3] = {0, 3600, 600}; /* 0: everything */
    for (int k = 0; k < 3; k++) {
        double from = k ? T_START + span / 2 : T_START, to = from + (k ? spans[k] : span);
        store_tier_t tier = STORE_TIER_RAW;
        double with_open, t = time_history(path, from, to, 1000, &tier, &with_open);
        if (t < 0)
            return 1;
        printf("  1000 points over %5.0f s: %7.3f ms from the %-5s tier (%.3f ms with a new "
               "reader)%s\n",
               to - from, 1e3 * t, tier_name(tier), 1e3 * with_open, k ? "" : "; target < 20 ms");
    }
    remove_db(path);
    return 0;
}

/* ---- the insert path (rig mode) ---- */

#define INS_CH      6     /* the batch: 10,000 lines of 6 fields */
#define INS_ROWS    10000 /* time stamps per batch, 1 kHz: 10 s of data */
#define INS_BATCHES 40    /* per run: 400 s of data, 2.4 M samples */
#define INS_RUNS    5

/* Batch b of a run starting at second t0: INS_ROWS stamps of INS_CH
 * channels of the drive's signals, channels interleaved as line protocol
 * gives them; slots with (i % skip == 0) left out when skip > 0 (gaps for
 * the late-sample figures). Returns the count. */
static size_t insert_batch(double t0, int b, int skip, store_sample_t *x)
{
    size_t k = 0;
    double v[NCH];
    for (long i = (long)b * INS_ROWS; i < (long)(b + 1) * INS_ROWS; i++) {
        if (skip > 0 && i % skip == 0)
            continue;
        signal_harmonic(i / RATE, v);
        for (int c = 0; c < INS_CH; c++)
            x[k++] = (store_sample_t){t0 + i / RATE, c, v[c]};
    }
    return k;
}

/* INS_RUNS fresh files, INS_BATCHES batches each through writer_insert_sync
 * one after another (the batch built before the call, not timed); prints
 * the median rate and the latency quantiles of the calls. */
static int bench_insert_writer(bool nosync, double t0)
{
    store_sample_t *x = malloc(sizeof *x * INS_ROWS * INS_CH);
    double rate[INS_RUNS], lat[INS_RUNS * INS_BATCHES];
    int nl = 0;
    char path[256];
    temp_path(path, sizeof path, nosync ? "ins_nosync" : "ins_sync");
    for (int r = 0; r < INS_RUNS && x; r++) {
        remove_db(path);
        store_t *s = open_store(path, INS_CH, 0);
        writer_config_t wc = {.ingest_nosync = nosync, .db_path = path};
        writer_t *w = s ? writer_start(s, NULL, &wc) : NULL;
        if (!w)
            return 1;
        double busy = 0;
        for (int b = 0; b < INS_BATCHES; b++) {
            size_t n = insert_batch(t0, b, 0, x);
            char why[256];
            double a = now();
            int rc = writer_insert_sync(w, x, n, NULL, 10, why, sizeof why);
            double d = now() - a;
            if (rc) {
                fprintf(stderr, "bench_store: writer_insert_sync: %s\n", why);
                return 1;
            }
            busy += d;
            lat[nl++] = d;
        }
        writer_stop(w);
        store_close(s, true);
        rate[r] = (double)INS_BATCHES * INS_ROWS * INS_CH / busy;
    }
    free(x);
    remove_db(path);
    double med = median(rate, INS_RUNS);
    printf("  writer_insert_sync, %s: %5.1f batches/s, %5.2f M samples/s (median of %d runs of %d "
           "batches: %.2f / %.2f / %.2f / %.2f / %.2f M/s); per call median %.2f ms, p90 %.2f, "
           "max %.2f\n",
           nosync ? "no fsync (ingest_nosync)" : "fsync'ed (the default)",
           med / (INS_ROWS * INS_CH), med / 1e6, INS_RUNS, INS_BATCHES, rate[0] / 1e6,
           rate[1] / 1e6, rate[2] / 1e6, rate[3] / 1e6, rate[4] / 1e6, 1e3 * quantile(lat, nl, 0.5),
           1e3 * quantile(lat, nl, 0.9), 1e3 * quantile(lat, nl, 1.0));
    return 0;
}

/* store_insert and its commit apart, on the writer's own thread (no queue):
 * medians over INS_RUNS x INS_BATCHES batches. */
static int bench_insert_store(bool durable, double t0)
{
    store_sample_t *x = malloc(sizeof *x * INS_ROWS * INS_CH);
    double ins[INS_RUNS * INS_BATCHES], com[INS_RUNS * INS_BATCHES];
    int k = 0;
    char path[256], why[256];
    temp_path(path, sizeof path, "ins_store");
    for (int r = 0; r < INS_RUNS && x; r++) {
        remove_db(path);
        store_t *s = open_store(path, INS_CH, 0);
        if (!s)
            return 1;
        for (int b = 0; b < INS_BATCHES; b++) {
            size_t n = insert_batch(t0, b, 0, x);
            double a = now();
            int rc = store_insert(s, x, n, NULL, why, sizeof why);
            double m = now();
            if (rc || (durable ? store_commit_durable(s) : store_commit(s))) {
                fprintf(stderr, "bench_store: store_insert: %s %s\n", why, store_errmsg(s));
                return 1;
            }
            ins[k] = m - a;
            com[k++] = now() - m;
        }
        store_close(s, true);
    }
    free(x);
    remove_db(path);
    double i50 = quantile(ins, k, 0.5), c50 = quantile(com, k, 0.5), c90 = quantile(com, k, 0.9);
    printf("  store_insert + %s: insert median %.2f ms (%.1f M samples/s), commit median %.2f ms, "
           "p90 %.2f ms (some commits run SQLite's checkpoint of the WAL past 4 MB)\n",
           durable ? "store_commit_durable" : "store_commit", 1e3 * i50,
           INS_ROWS * INS_CH / i50 / 1e6, 1e3 * c50, 1e3 * c90);
    return 0;
}

/* Late samples: a file of 120 s with every 10th slot empty, then batches
 * into its written seconds (all older than the open ones): scattered (one
 * sample in each of 100 seconds of one channel) and dense (the gaps of 10 s
 * of every channel: 100 samples a row). Time per rewritten row, insert and
 * commit, median of INS_RUNS. */
static int bench_late(double t0)
{
    store_sample_t *x = malloc(sizeof *x * INS_ROWS * INS_CH);
    char path[256], why[256];
    temp_path(path, sizeof path, "late");
    remove_db(path);
    store_t *s = open_store(path, INS_CH, 0);
    if (!s || !x)
        return 1;
    for (int b = 0; b < 12; b++) {
        size_t n = insert_batch(t0, b, 10, x);
        if (store_insert(s, x, n, NULL, why, sizeof why) || store_commit(s))
            return 1;
    }
    double scattered[INS_RUNS], dense[INS_RUNS];
    store_stats_t st0, st1;
    for (int r = 0; r < INS_RUNS; r++) {
        /* one sample in each of seconds 0..99 of channel r: slot 10 r of the second */
        size_t n = 0;
        double v[NCH];
        for (int sec = 0; sec < 100; sec++) {
            long i = sec * (long)RATE + 10 * r;
            signal_harmonic(i / RATE, v);
            x[n++] = (store_sample_t){t0 + i / RATE, r, v[r]};
        }
        store_stats(s, &st0);
        double a = now();
        if (store_insert(s, x, n, NULL, why, sizeof why) || store_commit(s))
            return 1;
        scattered[r] = (now() - a) / 100;
        store_stats(s, &st1);
        if (st1.insert.rewrites - st0.insert.rewrites != 100 ||
            st1.insert.late - st0.insert.late != 100)
            fprintf(stderr, "bench_store: %lld rows rewritten, want 100\n",
                    st1.insert.rewrites - st0.insert.rewrites);
        /* the remaining gaps of seconds 10 r .. 10 r + 9 of every channel */
        n = 0;
        for (long i = (long)(10 * r) * (long)RATE; i < (long)(10 * r + 10) * (long)RATE; i += 10) {
            signal_harmonic(i / RATE, v);
            for (int c = 0; c < INS_CH; c++)
                if (!(c <= r && (i % 1000) == 10 * c)) /* not filled by a scattered batch */
                    x[n++] = (store_sample_t){t0 + i / RATE, c, v[c]};
        }
        store_stats(s, &st0);
        a = now();
        if (store_insert(s, x, n, NULL, why, sizeof why) || store_commit(s))
            return 1;
        store_stats(s, &st1);
        dense[r] = (now() - a) / (double)(st1.insert.rewrites - st0.insert.rewrites);
    }
    store_close(s, true);
    remove_db(path);
    free(x);
    printf("  late samples (into written seconds of a 120 s file, every 10th slot empty): %.1f us "
           "per rewritten row scattered (1 sample a row, 100 rows a batch), %.1f us dense (about "
           "100 samples a row, 60 rows a batch); insert and commit, medians of %d\n",
           1e6 * median(scattered, INS_RUNS), 1e6 * median(dense, INS_RUNS), INS_RUNS);
    return 0;
}

static int bench_insert(void)
{
    /* an hour ago, on a whole second: inside the raw tier's retention (store_insert refuses
     * older samples) */
    double t0 = floor((double)time(NULL)) - 3600;
    printf("insert (rig mode): batches of %d stamps x %d channels = %d samples at 1 kHz, one "
           "after another; target: storage well inside the 10 ms a batch has at 6 M samples/s "
           "over HTTP\n",
           INS_ROWS, INS_CH, INS_ROWS * INS_CH);
    if (bench_insert_writer(false, t0) || bench_insert_writer(true, t0) ||
        bench_insert_store(false, t0) || bench_insert_store(true, t0) || bench_late(t0))
        return 1;
    return 0;
}

/* bench_store [write|history|insert]: one part only (for profiling). */
int main(int argc, char **argv)
{
    const char *only = argc > 1 ? argv[1] : "";
    if ((!only[0] || !strcmp(only, "write")) && bench_throughput())
        return 1;
    if ((!only[0] || !strcmp(only, "insert")) && bench_insert())
        return 1;
    return !only[0] || !strcmp(only, "history") ? bench_history() : 0;
}
