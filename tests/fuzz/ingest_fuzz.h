/* What the ingest fuzz targets (fuzz_lp, fuzz_csv, fuzz_ingest_json) share:
 * the first input byte chooses the options, the rest is the batch, parsed
 * through a map with scaled, limited and ignored entries; the parser's
 * contract is then asserted whatever the outcome:
 * - accepted: no message; only new samples, after the ones the batch held,
 *   which are untouched; each of a channel of ours, finite, within the
 *   store's range and the channel's limits, at a time inside the window;
 *   no (t, channel) twice; at most max_samples; the report agrees; a
 *   second parse gives the same samples;
 * - refused: one of the documented codes, a message, the batch as it was. */
#ifndef TORSION_FUZZ_INGEST_H
#define TORSION_FUZZ_INGEST_H

#include <assert.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
#include "ingest/chanmap.h"
#include "ingest/ingest.h"

static const char *const fz_ours[] = {
    "motor_speed_rpm",    "tool_speed_rpm",      "motor_torque_Nm",   "load_torque_Nm",
    "shaft_in_torque_Nm", "shaft_out_torque_Nm", "housing_angle_rad", "housing_torque_Nm",
    "damping_Nspm",       "damping_cmd_Nspm",    "stator_current_A",  "housing_rate_rads"};
#define FZ_N_OURS         ((int)(sizeof fz_ours / sizeof fz_ours[0]))
#define FZ_HOUSING_TORQUE 7 /* limited to +-5000 (its only source) */
#define FZ_NOW            1734000000.0

static chanmap_t *fz_map(void)
{
    static chanmap_t *m; /* built once, kept for the process */
    if (m)
        return m;
    char why[256];
    m = chanmap_create(fz_ours, FZ_N_OURS, why, sizeof why);
    assert(m);
    static const char *const entries[][2] = {
        {"T1", "shaft_in_torque_Nm scale=1000 min=-20000 max=20000"},
        {"housing_torque_Nm", "housing_torque_Nm min=-5000 max=5000"},
        {"w", "motor_speed_rpm scale=9.5492965855137211"},
        {"phi", "housing_angle_rad scale=0.001 offset=-0.5"},
        {"big", "damping_Nspm scale=1e300"},
        {"T 2", "shaft_out_torque_Nm"},
        {"a,b=c", "load_torque_Nm"},
        {"st", "ignore"},
    };
    for (size_t i = 0; i < sizeof entries / sizeof entries[0]; i++) {
        int rc = chanmap_add(m, entries[i][0], entries[i][1], why, sizeof why);
        assert(rc == 0);
        (void)rc;
    }
    return m;
}

static int fz_cmp(const void *a, const void *b)
{
    const ingest_sample_t *x = a, *y = b;
    if (x->t != y->t)
        return x->t < y->t ? -1 : 1;
    return (int)x->ch - (int)y->ch;
}

static void fz_run(ingest_format_t fmt, const uint8_t *data, size_t size)
{
    if (size == 0)
        return;
    uint8_t opt = data[0];
    const char *text = (const char *)data + 1;
    size_t len = size - 1;
    ingest_opts_t o;
    ingest_opts_default(&o, FZ_NOW);
    o.precision = (ingest_precision_t)(opt & 3);
    o.strict = opt & 4;
    o.measurement = opt & 8 ? "torsion" : NULL;
    o.max_samples = opt & 16 ? 7 : 0;
    if (opt & 32)
        o.max_future_s = o.max_past_s = INFINITY;
    size_t n0 = opt & 64 ? 3 : 0; /* samples the batch holds before */
    chanmap_t *map = fz_map();

    ingest_batch_t b = INGEST_BATCH_INIT;
    b.s = malloc(sizeof *b.s * 4);
    assert(b.s);
    b.cap = 4;
    for (size_t i = 0; i < n0; i++)
        b.s[i] = (ingest_sample_t){.t = -1.0 - (double)i, .v = 42, .where = 9, .ch = 1, .col = 2};
    b.n = n0;
    ingest_report_t rep;
    char why[512] = "x";
    int rc = ingest_parse(fmt, map, text, len, &o, &b, &rep, why, sizeof why);
    for (size_t i = 0; i < n0; i++)
        assert(b.s[i].t == -1.0 - (double)i && b.s[i].v == 42 && b.s[i].ch == 1);
    if (rc != 0) {
        assert(rc == TD_EPARSE || rc == TD_EINVAL || rc == TD_ETOOBIG || rc == TD_ENOMEM);
        assert(rc != TD_ETOOBIG || o.max_samples);
        assert(why[0] != '\0');
        assert(b.n == n0);
        ingest_batch_free(&b);
        return;
    }
    assert(why[0] == '\0');
    size_t n = b.n - n0;
    assert(rep.samples == n);
    assert(!o.max_samples || n <= o.max_samples);
    assert(rep.n_unknown >= 0 && rep.n_unknown <= INGEST_UNKNOWN_LIST);
    assert(!o.strict || rep.unknown == 0);
    assert(n == 0 ? isnan(rep.t_min) : rep.t_min <= rep.t_max);
    for (size_t i = n0; i < b.n; i++) {
        const ingest_sample_t *s = &b.s[i];
        assert(s->ch < FZ_N_OURS);
        assert(isfinite(s->v) && fabs(s->v) <= CHANMAP_VALUE_MAX);
        assert(s->ch != FZ_HOUSING_TORQUE || (s->v >= -5000 && s->v <= 5000));
        assert(isfinite(s->t) && s->t >= o.now - o.max_past_s && s->t <= o.now + o.max_future_s);
        assert(s->t >= rep.t_min && s->t <= rep.t_max);
    }
    /* no (t, channel) twice */
    ingest_sample_t *sorted = malloc(sizeof *sorted * (n ? n : 1));
    assert(sorted);
    memcpy(sorted, b.s + n0, sizeof *sorted * n);
    qsort(sorted, n, sizeof *sorted, fz_cmp);
    for (size_t i = 1; i < n; i++)
        assert(fz_cmp(&sorted[i - 1], &sorted[i]) != 0);
    free(sorted);
    /* the same again */
    ingest_batch_t again = INGEST_BATCH_INIT;
    ingest_report_t rep2;
    rc = ingest_parse(fmt, map, text, len, &o, &again, &rep2, why, sizeof why);
    assert(rc == 0 && again.n == n);
    assert(n == 0 || memcmp(again.s, b.s + n0, sizeof *again.s * n) == 0);
    assert(rep2.unknown == rep.unknown && rep2.duplicates == rep.duplicates);
    ingest_batch_free(&again);
    ingest_batch_free(&b);
}

#endif
