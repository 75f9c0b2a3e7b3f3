/* What the ingest tests share (test_chanmap, test_ingest, test_lp, test_csv,
 * test_json_ingest): our channel list as the daemon passes it (DESIGN.md's
 * channels plus housing_rate_rads), a map with a few rig entries, and
 * helpers that parse a batch and check its outcome. Include after cmocka.h. */
#ifndef TORSION_TEST_INGEST_FIXTURES_H
#define TORSION_TEST_INGEST_FIXTURES_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
#include "ingest/chanmap.h"
#include "ingest/ingest.h"

static const char *const fx_ours[] = {
    "motor_speed_rpm",    "tool_speed_rpm",      "motor_torque_Nm",   "load_torque_Nm",
    "shaft_in_torque_Nm", "shaft_out_torque_Nm", "housing_angle_rad", "housing_torque_Nm",
    "damping_Nspm",       "damping_cmd_Nspm",    "stator_current_A",  "housing_rate_rads"};
#define FX_N_OURS ((int)(sizeof fx_ours / sizeof fx_ours[0]))

enum {
    FX_MOTOR_SPEED = 0,
    FX_TOOL_SPEED = 1,
    FX_MOTOR_TORQUE = 2,
    FX_LOAD_TORQUE = 3,
    FX_SHAFT_IN = 4,
    FX_SHAFT_OUT = 5,
    FX_HOUSING_ANGLE = 6,
    FX_HOUSING_TORQUE = 7,
    FX_DAMPING = 8,
    FX_DAMPING_CMD = 9,
    FX_CURRENT = 10,
    FX_HOUSING_RATE = 11,
};

#define FX_NOW 1734000000.0 /* Unix s: "now" of the tests */

/* Our channels plus a rig's: T1 in kN m onto shaft_in_torque_Nm with
 * limits, housing_torque_Nm limited to +-5000 N m, w_rad_s in rad/s onto
 * motor_speed_rpm (60 / 2 pi), an offset channel, one ignored. */
static inline chanmap_t *fx_map(void)
{
    char why[256];
    chanmap_t *m = chanmap_create(fx_ours, FX_N_OURS, why, sizeof why);
    if (!m) {
        fprintf(stderr, "fx_map: %s\n", why);
        return NULL;
    }
    static const char *const entries[][2] = {
        {"T1", "shaft_in_torque_Nm scale=1000 min=-20000 max=20000"},
        {"housing_torque_Nm", "housing_torque_Nm min=-5000 max=5000"},
        {"w_rad_s", "motor_speed_rpm scale=9.5492965855137211"},
        {"phi_mrad", "housing_angle_rad scale=0.001 offset=-0.5"},
        {"rig_status", "ignore"},
    };
    for (size_t i = 0; i < sizeof entries / sizeof entries[0]; i++)
        if (chanmap_add(m, entries[i][0], entries[i][1], why, sizeof why)) {
            fprintf(stderr, "fx_map: %s\n", why);
            chanmap_destroy(m);
            return NULL;
        }
    return m;
}

static inline ingest_opts_t fx_opts(void)
{
    ingest_opts_t o;
    ingest_opts_default(&o, FX_NOW);
    return o;
}

/* Parses text (strlen) in fmt into a fresh *b; fails the test unless it is
 * accepted. Returns the report. */
#define fx_ok(fmt, map, text, o, b) fx_ok_((fmt), (map), (text), (o), (b), __FILE__, __LINE__)
static inline ingest_report_t fx_ok_(ingest_format_t fmt, const chanmap_t *map, const char *text,
                                     const ingest_opts_t *o, ingest_batch_t *b, const char *file,
                                     int line)
{
    ingest_report_t rep;
    char why[512] = "x";
    ingest_batch_clear(b);
    int rc = ingest_parse(fmt, map, text, strlen(text), o, b, &rep, why, sizeof why);
    if (rc != 0)
        print_error("%s:%d: refused (%s): %s\n", file, line, td_err_name(rc), why);
    _assert_int_equal((uintmax_t)rc, 0, file, line);
    _assert_string_equal(why, "", file, line);
    _assert_int_equal(rep.samples, b->n, file, line);
    return rep;
}

/* Parses text (strlen) and fails the test unless it is refused with code
 * rc and a message containing want; checks that the batch (holding one
 * sentinel sample) is untouched. */
#define fx_bad(fmt, map, text, o, rc, want)                                                        \
    fx_bad_((fmt), (map), (text), strlen(text), (o), (rc), (want), __FILE__, __LINE__)
#define fx_bad_n(fmt, map, text, len, o, rc, want)                                                 \
    fx_bad_((fmt), (map), (text), (len), (o), (rc), (want), __FILE__, __LINE__)
static inline void fx_bad_(ingest_format_t fmt, const chanmap_t *map, const char *text, size_t len,
                           const ingest_opts_t *o, int want_rc, const char *want, const char *file,
                           int line)
{
    ingest_batch_t b = INGEST_BATCH_INIT;
    b.s = malloc(sizeof *b.s); /* full: the first push reallocates */
    _assert_true(b.s != NULL, "malloc", file, line);
    b.s[0] = (ingest_sample_t){.t = 1.5, .v = 2.5, .where = 7, .ch = 3, .col = 1};
    b.n = b.cap = 1;
    char why[512] = "";
    int rc = ingest_parse(fmt, map, text, len, o, &b, NULL, why, sizeof why);
    if (rc != want_rc || !strstr(why, want))
        print_error("%s:%d: got %s '%s', want %s '%s'\n", file, line, td_err_name(rc), why,
                    td_err_name(want_rc), want);
    _assert_int_equal((uintmax_t)rc, (uintmax_t)want_rc, file, line);
    _assert_true(strstr(why, want) != NULL, "message", file, line);
    _assert_int_equal(b.n, 1, file, line);
    _assert_true(b.s[0].t == 1.5 && b.s[0].v == 2.5 && b.s[0].ch == 3, "sentinel", file, line);
    ingest_batch_free(&b);
}

#endif
