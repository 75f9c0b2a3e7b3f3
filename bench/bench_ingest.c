/* Benchmark of the ingest parsers (ingest/ingest.h): samples/s each format
 * parses on one core from batches of 10,000 lines (rows, samples) of 6
 * channels, the shape of the target (line protocol over HTTP at
 * least 5x InfluxDB's ~1 M samples/s, i.e. 5-6 M samples/s end to end).
 * Median of RUNS parses of the same batch into a reused sample array.
 * Prints figures; never fails on them. `bench_ingest line` runs only the
 * benchmarks whose label starts with "line" (for a profiler). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bench/bench.h"
#include "common/buf.h"
#include "ingest/chanmap.h"
#include "ingest/ingest.h"

#define LINES 10000
#define NF    6
#define RUNS  21
#define RATE  1000.0       /* Hz */
#define T0    1734000000.0 /* Unix s of the first sample */
#define T0_NS 1734000000000000000LL

static const char *const ours[] = {"motor_speed_rpm",   "tool_speed_rpm",     "motor_torque_Nm",
                                   "load_torque_Nm",    "shaft_in_torque_Nm", "shaft_out_torque_Nm",
                                   "housing_angle_rad", "housing_torque_Nm",  "damping_Nspm",
                                   "damping_cmd_Nspm",  "stator_current_A",   "housing_rate_rads"};
#define N_OURS ((int)(sizeof ours / sizeof ours[0]))

/* the six channels of a batch, and the names a rig with its own map sends */
static const char *const names[NF] = {"shaft_in_torque_Nm", "shaft_out_torque_Nm",
                                      "housing_torque_Nm",  "housing_angle_rad",
                                      "motor_speed_rpm",    "tool_speed_rpm"};
static const char *const rig_names[NF] = {"T_in_kNm",   "T_out_kNm", "T_housing_kNm",
                                          "phi_R_mrad", "n_motor",   "n_tool"};
static const char *const rig_specs[NF] = {"shaft_in_torque_Nm scale=1000 min=-20000 max=20000",
                                          "shaft_out_torque_Nm scale=1000 min=-80000 max=80000",
                                          "housing_torque_Nm scale=1000 min=-20000 max=20000",
                                          "housing_angle_rad scale=0.001",
                                          "motor_speed_rpm min=-3000 max=3000",
                                          "tool_speed_rpm"};

/* drive-train-like values at sample i: the running modes on each level */
static double value(int ch, int i)
{
    double t = i / RATE, w1 = 2 * M_PI * 4.883, w2 = 2 * M_PI * 51.42;
    static const double level[NF] = {143, 608, 158, 0.02, 1465, 344.7};
    static const double amp[NF] = {420, 1700, 47, 0.006, 3, 1.1};
    return level[ch] + amp[ch] * sin(w1 * t + ch) + 0.05 * amp[ch] * sin(w2 * t);
}

/* line protocol as Telegraf writes it; divide: values in the rig's units */
static void make_lp(buf_t *b, const char *const *keys, const double *divide)
{
    for (int i = 0; i < LINES; i++) {
        buf_puts(b, "torsion,rig=r1 ");
        for (int k = 0; k < NF; k++)
            buf_printf(b, "%s%s=%.6g", k ? "," : "", keys[k], value(k, i) / divide[k]);
        buf_printf(b, " %lld\n", T0_NS + (long long)i * 1000000LL);
    }
}

static void make_csv(buf_t *b)
{
    buf_puts(b, "t");
    for (int k = 0; k < NF; k++)
        buf_printf(b, ",%s", names[k]);
    buf_putc(b, '\n');
    for (int i = 0; i < LINES; i++) {
        buf_printf(b, "%.3f", T0 + i / RATE);
        for (int k = 0; k < NF; k++)
            buf_printf(b, ",%.6g", value(k, i));
        buf_putc(b, '\n');
    }
}

static void make_json_columnar(buf_t *b)
{
    buf_printf(b, "{\"t0\":%.3f,\"rate_hz\":%g,\"channels\":{", T0, RATE);
    for (int k = 0; k < NF; k++) {
        buf_printf(b, "%s\"%s\":[", k ? "," : "", names[k]);
        for (int i = 0; i < LINES; i++)
            buf_printf(b, "%s%.6g", i ? "," : "", value(k, i));
        buf_putc(b, ']');
    }
    buf_puts(b, "}}");
}

static void make_json_list(buf_t *b)
{
    buf_putc(b, '[');
    for (int i = 0; i < LINES; i++) {
        buf_printf(b, "%s{\"t\":%.3f", i ? "," : "", T0 + i / RATE);
        for (int k = 0; k < NF; k++)
            buf_printf(b, ",\"%s\":%.6g", names[k], value(k, i));
        buf_putc(b, '}');
    }
    buf_putc(b, ']');
}

static const char *only; /* argv[1]: run only the benchmarks whose label starts so */

static void run(const char *label, ingest_format_t fmt, const chanmap_t *map, const buf_t *text,
                const ingest_opts_t *o)
{
    if (only && strncmp(label, only, strlen(only)) != 0)
        return;
    ingest_batch_t batch = INGEST_BATCH_INIT;
    double dt[RUNS];
    char why[256];
    ingest_report_t rep;
    for (int r = 0; r < RUNS; r++) {
        ingest_batch_clear(&batch);
        double t = now();
        int rc = ingest_parse(fmt, map, text->p, text->len, o, &batch, &rep, why, sizeof why);
        dt[r] = now() - t;
        if (rc || batch.n != (size_t)LINES * NF) {
            printf("%-36s refused: %s (%zu samples)\n", label, why, batch.n);
            ingest_batch_free(&batch);
            return;
        }
    }
    qsort(dt, RUNS, sizeof dt[0], cmp);
    double med = dt[RUNS / 2];
    printf("%-36s %7.2f M samples/s  %7.1f MB/s  %6.2f ms/batch (%zu bytes)\n", label,
           LINES * NF / med / 1e6, text->len / med / 1e6, med * 1e3, text->len);
    ingest_batch_free(&batch);
}

int main(int argc, char **argv)
{
    only = argc > 1 ? argv[1] : NULL;
    char why[256];
    chanmap_t *map = chanmap_create(ours, N_OURS, why, sizeof why);
    if (!map) {
        fprintf(stderr, "bench_ingest: %s\n", why);
        return 1;
    }
    for (int k = 0; k < NF; k++)
        if (chanmap_add(map, rig_names[k], rig_specs[k], why, sizeof why)) {
            fprintf(stderr, "bench_ingest: %s\n", why);
            return 1;
        }
    ingest_opts_t o;
    ingest_opts_default(&o, T0 + 5);
    static const double unit[NF] = {1, 1, 1, 1, 1, 1},
                        rig_unit[NF] = {1000, 1000, 1000, 0.001, 1, 1};
    buf_t lp = BUF_INIT, lp_rig = BUF_INIT, csv = BUF_INIT, jc = BUF_INIT, jl = BUF_INIT;
    make_lp(&lp, names, unit);
    make_lp(&lp_rig, rig_names, rig_unit);
    make_csv(&csv);
    make_json_columnar(&jc);
    make_json_list(&jl);
    printf("ingest parsers: batches of %d lines x %d fields, median of %d runs, one core\n", LINES,
           NF, RUNS);
    run("line protocol, our names", INGEST_LP, map, &lp, &o);
    run("line protocol, rig names, scaled", INGEST_LP, map, &lp_rig, &o);
    run("CSV", INGEST_CSV, map, &csv, &o);
    run("JSON columnar", INGEST_JSON, map, &jc, &o);
    run("JSON list of samples", INGEST_JSON, map, &jl, &o);
    printf("target: line protocol over HTTP >= 5-6 M samples/s end to end (5x InfluxDB)\n");
    buf_reset(&lp);
    buf_reset(&lp_rig);
    buf_reset(&csv);
    buf_reset(&jc);
    buf_reset(&jl);
    chanmap_destroy(map);
    return 0;
}
