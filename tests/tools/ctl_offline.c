/* The rig's controller offline: the damping command torsiond's engine
 * should have sent each period, from the measurements a replay sent and the
 * periods the daemon reported (tests/cli/test_rig_replay.sh).
 *
 * Reads the replayed CSV (header t,<channel>,...; t in s) and the command
 * datagrams the daemon sent (one line protocol line each, as docs/rig.md
 * gives them: damping_Nspm, fallback, sample_t, ctl_t, seq, the stamp in ns).
 * For each datagram it builds what daemon/engine.c builds for the controller
 * in rig mode: the values of the row whose time stamp is sample_t, the
 * housing rate as the derivative of the angle over that row and the one
 * before (daemon/source_rig.c: the rig sends no rate), t = ctl_t, and the age
 * stamp - sample_t; it feeds control/ctl.c (configured as the engine does,
 * from the reference plant's gear and the given setpoints) every period in
 * seq order, and prints per datagram
 *     seq daemon_cmd offline_cmd daemon_fallback offline_fallback row gap resolved
 * (row: the CSV row matched, -1 none; gap: datagrams missing before this
 * one). The daemon's sender sends the newest command when it runs, so on a
 * busy machine it skips periods; what the controller saw in them is found
 * by trying the possible row sequences (each period sees a row at least as
 * new as the period before) and keeping the one that reproduces the most
 * datagrams after the gap, up to the next one or LOOKAHEAD; resolved is 1
 * when it reproduces them all (0: the state from there on is uncertain; set
 * CTL_OFFLINE_DEBUG for the details on stderr). Row time stamps are computed as the replay and the
 * line-protocol parser compute them: ns = the row's t (exact decimal) + --offset-ns (+
 * --pause-shift-ns from --pause-row on), then sec + rem / 1e9.
 *
 * Usage: ctl_offline --csv RUN.csv --commands CMDS --offset-ns N
 *            [--pause-row R --pause-shift-ns S] --stale S --mode MODE
 *            --epsilon E --c-base C --smoothing S --damping C
 * Exit 0, 1 on unreadable input, 2 on bad usage. */
#include <errno.h>
#include <inttypes.h>
#include <malloc.h>
#include <math.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
#include "control/ctl.h"
#include "model/plant.h"

enum { C_TQ, C_ANG, C_MOT, C_TOOL, C_SIN, C_SOUT, C_DAMP, NCOL };
static const char *const col_names[NCOL] = {
    "housing_torque_Nm",  "housing_angle_rad",   "motor_speed_rpm", "tool_speed_rpm",
    "shaft_in_torque_Nm", "shaft_out_torque_Nm", "damping_Nspm"};

typedef struct {
    double t; /* Unix s, as the daemon holds it */
    double v[NCOL];
} row_t;

/* "12.345" s into ns, exactly (cli/replay_table.c's rule: 9 decimals, the 10th rounds). */
static bool parse_ns(const char *s, int64_t *out)
{
    bool neg = *s == '-';
    if (*s == '-' || *s == '+')
        s++;
    int64_t sec = 0, frac = 0;
    int fd = 0, digits = 0;
    bool up = false;
    for (; *s >= '0' && *s <= '9'; s++, digits++)
        sec = sec * 10 + (*s - '0');
    if (*s == '.')
        for (s++; *s >= '0' && *s <= '9'; s++, fd++, digits++) {
            if (fd < 9)
                frac = frac * 10 + (*s - '0');
            else if (fd == 9)
                up = *s >= '5';
        }
    if (*s || !digits)
        return false;
    for (int k = fd; k < 9; k++)
        frac *= 10;
    int64_t v = sec * 1000000000 + frac + (up ? 1 : 0);
    *out = neg ? -v : v;
    return true;
}

/* ingest/lp.c's stamp_time for ns */
static double stamp_time(int64_t ts)
{
    int64_t sec = ts / 1000000000, rem = ts % 1000000000;
    return (double)sec + (double)rem / 1e9;
}

static row_t *read_csv(const char *path, int64_t offset, long pause_row, int64_t pause_shift,
                       long *n_out)
{
    FILE *f = fopen(path, "r");
    if (!f) {
        fprintf(stderr, "ctl_offline: %s: %s\n", path, strerror(errno));
        return NULL;
    }
    char line[8192];
    int idx[NCOL], ncells = 0;
    for (int c = 0; c < NCOL; c++)
        idx[c] = -1;
    if (!fgets(line, sizeof line, f)) {
        fprintf(stderr, "ctl_offline: %s: empty\n", path);
        fclose(f);
        return NULL;
    }
    line[strcspn(line, "\r\n")] = '\0';
    for (char *save = NULL, *tok = strtok_r(line, ",", &save); tok;
         tok = strtok_r(NULL, ",", &save), ncells++)
        for (int c = 0; c < NCOL; c++)
            if (strcmp(tok, col_names[c]) == 0)
                idx[c] = ncells;
    for (int c = 0; c < NCOL; c++)
        if (idx[c] < 0) {
            fprintf(stderr, "ctl_offline: %s: no column %s\n", path, col_names[c]);
            fclose(f);
            return NULL;
        }
    long n = 0, cap = 0;
    row_t *rows = NULL;
    while (fgets(line, sizeof line, f)) {
        line[strcspn(line, "\r\n")] = '\0';
        if (n == cap) {
            cap = cap ? 2 * cap : 4096;
            row_t *g = realloc(rows, sizeof *rows * (size_t)cap);
            if (!g) {
                free(rows);
                fclose(f);
                fprintf(stderr, "ctl_offline: out of memory\n");
                return NULL;
            }
            rows = g;
        }
        row_t *r = &rows[n];
        int k = 0;
        bool ok = true;
        for (char *p = line, *comma;; p = comma + 1, k++) {
            comma = strchr(p, ',');
            if (comma)
                *comma = '\0';
            if (k == 0) {
                int64_t ns = 0;
                ok = ok && parse_ns(p, &ns);
                ns += offset + (pause_row >= 0 && n >= pause_row ? pause_shift : 0);
                r->t = stamp_time(ns);
            }
            for (int c = 0; c < NCOL; c++)
                if (idx[c] == k)
                    r->v[c] = *p ? strtod(p, NULL) : NAN;
            if (!comma)
                break;
        }
        if (!ok || k + 1 != ncells) {
            fprintf(stderr, "ctl_offline: %s: row %ld is not readable\n", path, n + 1);
            free(rows);
            fclose(f);
            return NULL;
        }
        n++;
    }
    fclose(f);
    *n_out = n;
    return rows;
}

/* The row whose t is within 0.1 ms of t (rows ascend), -1 if none. */
static long find_row(const row_t *rows, long n, double t)
{
    long lo = 0, hi = n - 1;
    while (lo < hi) {
        long mid = (lo + hi) / 2;
        if (rows[mid].t < t)
            lo = mid + 1;
        else
            hi = mid;
    }
    long best = -1;
    for (long i = lo - 1; i <= lo; i++)
        if (i >= 0 && i < n && fabs(rows[i].t - t) < 1e-4 &&
            (best < 0 || fabs(rows[i].t - t) < fabs(rows[best].t - t)))
            best = i;
    return best;
}

/* What the engine gives the controller when row r (-1: none matched) is the
 * newest: its values, the rate over it and the row before, t and age. */
static ctl_meas_t meas_of(const row_t *rows, long r, double t, double age)
{
    ctl_meas_t m = {.t = t, .age_s = age, .housing_torque_Nm = NAN};
    if (r < 0)
        return m; /* not a row of the run: a bad measurement */
    const row_t *x = &rows[r];
    m.housing_torque_Nm = x->v[C_TQ];
    m.housing_angle_rad = x->v[C_ANG];
    m.housing_rate_rads =
        r > 0 ? (x->v[C_ANG] - rows[r - 1].v[C_ANG]) / (x->t - rows[r - 1].t) : NAN;
    m.motor_speed_rpm = x->v[C_MOT];
    m.tool_speed_rpm = x->v[C_TOOL];
    m.shaft_in_torque_Nm = x->v[C_SIN];
    m.shaft_out_torque_Nm = x->v[C_SOUT];
    m.damping_Nspm = x->v[C_DAMP];
    return m;
}

/* One command datagram's fields; false if the line is not one. */
static bool parse_cmd(const char *l, double *cmd, int *fb, double *st, double *ct,
                      unsigned long long *seq, long long *ns)
{
    const char *p = strstr(l, "damping_Nspm=");
    if (strncmp(l, "torsion_command ", 16) != 0 || !p)
        return false;
    *cmd = strtod(p + 13, NULL);
    p = strstr(l, "fallback=");
    if (!p)
        return false;
    *fb = atoi(p + 9);
    *st = *ct = NAN;
    if ((p = strstr(l, "sample_t=")))
        *st = strtod(p + 9, NULL);
    if ((p = strstr(l, "ctl_t=")))
        *ct = strtod(p + 6, NULL);
    if (!(p = strstr(l, "seq=")))
        return false;
    *seq = strtoull(p + 4, NULL, 10);
    if (!(p = strrchr(l, ' ')))
        return false;
    *ns = strtoll(p + 1, NULL, 10);
    return true;
}

/* A copy of a controller and its state, to try what skipped periods saw.
 * control/ctl.h offers none; struct ctl (control/ctl.c) is plain data, no
 * pointers, allocated whole by ctl_create: a byte copy of the allocation is
 * a copy. (Replaying every measurement since the start into a new one
 * gives the same, bit for bit, at a cost a search cannot pay.) */
static ctl_t *ctl_clone(const ctl_t *src, const ctl_config_t *cc, char *why, size_t why_len)
{
    ctl_t *c = ctl_create(cc, why, why_len);
    if (!c)
        return NULL;
    size_t a = malloc_usable_size((void *)src), b = malloc_usable_size(c);
    memcpy(c, src, a < b ? a : b);
    return c;
}

#define GAP_MAX       32     /* skipped periods searched; more: one new row a period */
#define SEARCH_BUDGET 400000 /* candidate sequences tried at one gap */
#define LOOKAHEAD     200    /* datagrams a candidate must reproduce (to the next gap) */

/* One command datagram. */
typedef struct {
    double cmd, st, ct, age;
    long long ns; /* the datagram's stamp: the engine's period, ns */
    int fb;
    unsigned long long seq, gap;
    long row;
    ctl_meas_t m; /* what the engine fed the controller that period */
} dgram_t;

typedef struct {
    const ctl_config_t *cc;
    const ctl_t *ctl; /* the state before the gap */
    const row_t *rows;
    double t0, age;
    int gap;
    const dgram_t *next; /* the datagrams from this one on, without a gap */
    int n_next;
    int best[GAP_MAX];
    int best_score;
    long budget;
} search_t;

static bool same(double a, double b)
{
    return fabs(a - b) <= 1e-12 * fmax(1, fabs(a));
}

/* How many of the next datagrams come out as the daemon sent them (command
 * and fallback) when the skipped periods saw rows pick[]. */
static int try_pick(search_t *s, const int *pick)
{
    char why[128];
    ctl_t *c = ctl_clone(s->ctl, s->cc, why, sizeof why);
    if (!c)
        return -1;
    for (int k = 0; k < s->gap; k++) {
        ctl_meas_t g = meas_of(s->rows, pick[k], s->rows[pick[k]].t - s->t0, s->age);
        ctl_update(c, &g);
    }
    int score = 0;
    for (; score < s->n_next; score++) {
        double out = ctl_update(c, &s->next[score].m);
        ctl_status_t st;
        ctl_status(c, &st);
        if (!same(out, s->next[score].cmd) || st.fallback != (s->next[score].fb == 1))
            break;
    }
    ctl_destroy(c);
    return score;
}

static void consider(search_t *s, const int *pick)
{
    if (s->best_score == s->n_next || s->budget <= 0)
        return;
    s->budget--;
    int score = try_pick(s, pick);
    if (score > s->best_score) {
        s->best_score = score;
        memcpy(s->best, pick, sizeof s->best);
    }
}

/* The likely rows of the skipped periods: rows arrive at their own time
 * stamps (the replay paces them), so period k (its stamp interpolated
 * between the datagrams around the gap) saw the newest row older than its
 * stamp by the latency, itself interpolated. */
static void model_pick(const search_t *s, const dgram_t *a, const dgram_t *b, long lo, int *pick)
{
    long x = lo;
    for (int k = 0; k < s->gap; k++) {
        double f = (double)(k + 1) / (double)(s->gap + 1);
        double stamp = ((double)a->ns + f * (double)(b->ns - a->ns)) * 1e-9;
        double lat = a->age + f * (b->age - a->age);
        while (x < b->row && s->rows[x + 1].t <= stamp - lat + 1e-4)
            x++;
        pick[k] = (int)x;
    }
}

/* pick itself, then each one period seeing a row more or less */
static void try_around(search_t *s, const int *pick, long lo, long hi)
{
    int p[GAP_MAX];
    memcpy(p, pick, sizeof p);
    consider(s, p);
    for (int d = -1; d <= 1; d += 2)
        for (int k = 0; k < s->gap; k++) {
            memcpy(p, pick, sizeof p);
            long x = p[k] + d;
            if (x < lo || x > hi || (k > 0 && x < p[k - 1]) || (k + 1 < s->gap && x > p[k + 1]))
                continue;
            p[k] = (int)x;
            consider(s, p);
        }
}

/* Non-decreasing row sequences in [lo, hi] for the skipped periods k.. */
static void search(search_t *s, int *pick, int k, long lo, long hi)
{
    if (s->best_score == s->n_next || s->budget <= 0)
        return;
    if (k == s->gap) {
        consider(s, pick);
        return;
    }
    /* the period saw the next row (the usual case), the same as the one
     * before (a repeat), or one further on */
    for (long i = 0; i <= hi - lo; i++) {
        long x = i == 0 ? (lo + 1 <= hi ? lo + 1 : lo) : i == 1 ? lo : lo + i;
        if (x > hi || (i == 1 && lo + 1 > hi))
            continue;
        pick[k] = (int)x;
        search(s, pick, k + 1, x, hi);
    }
}

static const char *opt(int argc, char **argv, const char *name)
{
    for (int i = 1; i + 1 < argc; i++)
        if (strcmp(argv[i], name) == 0)
            return argv[i + 1];
    return NULL;
}

int main(int argc, char **argv)
{
    const char *csv = opt(argc, argv, "--csv"), *cmds = opt(argc, argv, "--commands");
    const char *need[] = {"--offset-ns", "--stale",     "--mode",   "--epsilon",
                          "--c-base",    "--smoothing", "--damping"};
    if (!csv || !cmds) {
        fprintf(stderr, "usage: ctl_offline --csv RUN.csv --commands CMDS --offset-ns N "
                        "[--pause-row R --pause-shift-ns S] --stale S --mode MODE --epsilon E "
                        "--c-base C --smoothing S --damping C\n");
        return 2;
    }
    for (size_t i = 0; i < sizeof need / sizeof need[0]; i++)
        if (!opt(argc, argv, need[i])) {
            fprintf(stderr, "ctl_offline: %s: required\n", need[i]);
            return 2;
        }
    int64_t offset = strtoll(opt(argc, argv, "--offset-ns"), NULL, 10);
    long pause_row = opt(argc, argv, "--pause-row") ? atol(opt(argc, argv, "--pause-row")) : -1;
    int64_t pause_shift = opt(argc, argv, "--pause-shift-ns")
                              ? strtoll(opt(argc, argv, "--pause-shift-ns"), NULL, 10)
                              : 0;

    plant_t plant;
    if (plant_reference(&plant) != 0 || plant.n_gears < 1) {
        fprintf(stderr, "ctl_offline: the reference plant did not load\n");
        return 1;
    }
    ctl_config_t cc; /* daemon/engine.c's ctl_config_from */
    ctl_config_default(&cc, &plant.gears[0]);
    if (ctl_mode_parse(opt(argc, argv, "--mode"), &cc.mode) != 0) {
        fprintf(stderr, "ctl_offline: --mode: off, constant or semi-active\n");
        return 2;
    }
    cc.constant_Nspm = atof(opt(argc, argv, "--damping"));
    cc.epsilon = atof(opt(argc, argv, "--epsilon"));
    cc.c_base_Nspm = atof(opt(argc, argv, "--c-base"));
    cc.smoothing_s = atof(opt(argc, argv, "--smoothing"));
    cc.period_s = 1e-3;
    cc.stale_s = atof(opt(argc, argv, "--stale"));
    char why[256];
    ctl_t *ctl = ctl_create(&cc, why, sizeof why);
    if (!ctl) {
        fprintf(stderr, "ctl_offline: %s\n", why);
        return 2;
    }
    ctl_meas_t m0 = {.t = -cc.period_s}; /* as the engine starts it */
    ctl_update(ctl, &m0);

    long n = 0;
    row_t *rows = read_csv(csv, offset, pause_row, pause_shift, &n);
    FILE *f = rows ? fopen(cmds, "r") : NULL;
    if (!f) {
        if (rows)
            fprintf(stderr, "ctl_offline: %s: %s\n", cmds, strerror(errno));
        free(rows);
        ctl_destroy(ctl);
        return 1;
    }
    /* every datagram first: a gap is resolved by the datagrams after it */
    dgram_t *dg = NULL;
    long nd = 0, capd = 0;
    char line[1024];
    unsigned long long prev_seq = 0;
    int status = 0;
    while (fgets(line, sizeof line, f)) {
        dgram_t d = {0};
        long long ns;
        if (!parse_cmd(line, &d.cmd, &d.fb, &d.st, &d.ct, &d.seq, &ns))
            continue;
        d.gap = prev_seq && d.seq > prev_seq + 1 ? d.seq - prev_seq - 1 : 0;
        prev_seq = d.seq;
        d.row = isfinite(d.st) ? find_row(rows, n, d.st) : -1;
        d.age = (double)ns * 1e-9 - d.st;
        d.ns = ns;
        d.m = (ctl_meas_t){.t = NAN, .age_s = INFINITY};
        if (isfinite(d.st))
            d.m = meas_of(rows, d.row, d.ct, d.age);
        if (nd == capd) {
            capd = capd ? 2 * capd : 8192;
            dgram_t *g = realloc(dg, sizeof *g * (size_t)capd);
            if (!g) {
                status = 1;
                break;
            }
            dg = g;
        }
        dg[nd++] = d;
    }
    long prev_row = -1;
    double t0 = NAN; /* the engine's rig_t0, as sample_t - ctl_t */
    for (long i = 0; i < nd && !status; i++) {
        dgram_t *d = &dg[i];
        int resolved = 1;
        if (d->gap > 0 && d->row >= 0 && prev_row >= 0 && d->row >= prev_row && isfinite(t0)) {
            /* periods whose datagram the daemon's sender skipped: which rows
             * they saw is found by trying the possibilities and keeping the
             * one that reproduces the most datagrams after them */
            int n_next = 1;
            while (n_next < LOOKAHEAD && i + n_next < nd && dg[i + n_next].gap == 0)
                n_next++;
            search_t sr = {.cc = &cc,
                           .ctl = ctl,
                           .rows = rows,
                           .t0 = t0,
                           .age = d->age,
                           .gap = (int)(d->gap < GAP_MAX ? d->gap : GAP_MAX),
                           .next = d,
                           .n_next = n_next,
                           .best_score = -1,
                           .budget = SEARCH_BUDGET};
            int pick[GAP_MAX];
            if (d->gap <= GAP_MAX) {
                model_pick(&sr, &dg[i - 1], d, prev_row, pick);
                try_around(&sr, pick, prev_row, d->row);
                search(&sr, pick, 0, prev_row, d->row);
            }
            if (sr.best_score < 0) /* too many: one new row a period */
                for (int k = 0; k < sr.gap; k++)
                    sr.best[k] = (int)(prev_row + 1 + k < d->row ? prev_row + 1 + k : d->row);
            resolved = sr.best_score == n_next;
            if (!resolved && getenv("CTL_OFFLINE_DEBUG"))
                fprintf(stderr,
                        "seq %llu: %llu skipped, rows %ld..%ld: %d of %d datagrams "
                        "reproduced, latency %.4g s then %.4g s\n",
                        d->seq, d->gap, prev_row, d->row, sr.best_score, n_next, dg[i - 1].age,
                        d->age);
            for (int k = 0; k < sr.gap; k++) {
                ctl_meas_t g = meas_of(rows, sr.best[k], rows[sr.best[k]].t - t0, d->age);
                ctl_update(ctl, &g);
            }
        }
        if (isfinite(d->st))
            t0 = d->st - d->ct;
        double mine = ctl_update(ctl, &d->m);
        ctl_status_t s;
        ctl_status(ctl, &s);
        printf("%llu %.17g %.17g %d %d %ld %llu %d\n", d->seq, d->cmd, mine, d->fb,
               s.fallback ? 1 : 0, d->row, d->gap, resolved);
        if (d->row >= 0)
            prev_row = d->row;
    }
    free(dg);
    if (status)
        fprintf(stderr, "ctl_offline: out of memory\n");
    fclose(f);
    free(rows);
    ctl_destroy(ctl);
    return 0;
}
