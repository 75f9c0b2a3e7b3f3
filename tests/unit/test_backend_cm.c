/* Condition monitoring's backend (daemon/backend_cm.c): the start with the
 * model's modes as targets, GET /api/v1/fatigue and /api/v1/spectrum's
 * documents and refusals, status.fatigue and the metrics families, and all of
 * them with condition monitoring off. */
#include <cjson/cJSON.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "common/err.h"
#include "daemon/backend.h"

static plant_t plant;
static sim_config_t sim;

static int setup(void **state)
{
    (void)state;
    sim_config_default(&sim);
    return plant_reference(&plant);
}

/* 20 s of 1 kHz frames from t0 (Unix s): a 41 Hz housing oscillation with noise, torques
 * around their means */
static void feed_at(cm_t *cm, double t0)
{
    enum { N = 20001 };
    frame_t *fr = calloc(N, sizeof *fr);
    assert_non_null(fr);
    uint64_t s = 7;
    for (long k = 0; k < N; k++) {
        s = s * 6364136223846793005ULL + 1442695040888963407ULL;
        double u = (double)(s >> 11) / 9007199254740992.0 - 0.5;
        double x = sin(2 * M_PI * 41.0 * k / 1000.0);
        fr[k].t = t0 + k / 1000.0;
        fr[k].plant_t = t0 - 100 + k / 1000.0;
        fr[k].v[FRAME_CH_shaft_in_torque_Nm] = 143 + 100 * x + 20 * u;
        fr[k].v[FRAME_CH_shaft_out_torque_Nm] = 608 + 400 * x + 80 * u;
        fr[k].v[FRAME_CH_housing_angle_rad] = 0.01 * x + 0.001 * u;
    }
    cm_feed(cm, fr, N, NULL);
    free(fr);
}

static void feed(cm_t *cm)
{
    feed_at(cm, 100);
}

static void test_create(void **state)
{
    (void)state;
    lin_result_t *modes = NULL;
    char note[700], why[300];
    cm_t *cm =
        backend_cm_create(&plant, &sim, 1000, 60, 4096, 0, &modes, note, sizeof note, why, sizeof why,
                          NULL);
    assert_non_null(cm);
    assert_non_null(modes);
    assert_string_equal(note, "");
    /* the model's coupled modes (docs/spectrum.md: 41.12 and 50.69 Hz) are the targets */
    cm_spectrum_info_t si;
    assert_int_equal(cm_spectrum(cm, CM_HOUSING, NULL, 0, &si), TD_EUNAVAIL);
    assert_int_equal(si.n_track, 2);
    assert_true(fabs(si.track[0].model_hz - 41.12) < 0.01);
    assert_true(fabs(si.track[1].model_hz - 50.69) < 0.01);
    cm_destroy(cm);
    free(modes);
    /* a bad segment: NULL, why names it, nothing to free */
    cm = backend_cm_create(&plant, &sim, 1000, 60, 3, 0, &modes, note, sizeof note, why, sizeof why,
                          NULL);
    assert_null(cm);
    assert_null(modes);
    assert_non_null(strstr(why, "segment"));
}

static void test_documents(void **state)
{
    (void)state;
    backend_t b;
    memset(&b, 0, sizeof b);
    lin_result_t *modes = NULL;
    char note[700], why[300];
    b.cm =
        backend_cm_create(&plant, &sim, 1000, 10, 1024, 0, &modes, note, sizeof note, why, sizeof why,
                          NULL);
    assert_non_null(b.cm);
    b.cm_modes = modes;
    api_backend_t be;
    memset(&be, 0, sizeof be);
    backend_bind_cm(&b, &be);
    assert_non_null(be.fatigue);
    assert_non_null(be.spectrum);
    api_error_t err;
    memset(&err, 0, sizeof err);
    char *doc = NULL;
    /* no density before the first segment */
    assert_int_equal(be.spectrum(&b, "housing_angle_rad", INFINITY, NAN, &doc, &err), TD_EUNAVAIL);
    assert_non_null(strstr(err.message, "no density of housing_angle_rad yet"));
    feed(b.cm);
    assert_int_equal(be.spectrum(&b, "motor_speed_rpm", INFINITY, NAN, &doc, &err), TD_EINVAL);
    assert_int_equal(err.rc, TD_EINVAL);
    assert_non_null(strstr(err.message, "channel: expected shaft_in_torque_Nm"));
    assert_non_null(strstr(err.message, "got 'motor_speed_rpm'"));

    assert_int_equal(be.spectrum(&b, "housing_angle_rad", 60, NAN, &doc, &err), 0);
    cJSON *o = cJSON_Parse(doc);
    free(doc);
    assert_non_null(o);
    double df = cJSON_GetObjectItem(o, "df_hz")->valuedouble;
    assert_true(fabs(df - 1000.0 / 1024) < 1e-12);
    cJSON *f = cJSON_GetObjectItem(o, "f"), *psd = cJSON_GetObjectItem(o, "psd");
    assert_int_equal(cJSON_GetArraySize(f), (int)floor(60 / df) + 1);
    assert_int_equal(cJSON_GetArraySize(psd), cJSON_GetArraySize(f));
    int kmax = 0;
    for (int k = 0; k < cJSON_GetArraySize(psd); k++)
        if (cJSON_GetArrayItem(psd, k)->valuedouble > cJSON_GetArrayItem(psd, kmax)->valuedouble)
            kmax = k;
    assert_true(fabs(cJSON_GetArrayItem(f, kmax)->valuedouble - 41.0) <= df);
    assert_string_equal(cJSON_GetObjectItem(o, "psd_unit")->valuestring, "(rad)^2/Hz");
    cJSON *mm = cJSON_GetObjectItem(o, "model_modes");
    assert_true(cJSON_GetArraySize(mm) >= 2);
    /* the reference drive at c_min: every listed mode converged (model/linear.h) */
    for (int k = 0; k < cJSON_GetArraySize(mm); k++)
        assert_true(cJSON_IsTrue(cJSON_GetObjectItem(cJSON_GetArrayItem(mm, k), "converged")));
    cJSON *tr = cJSON_GetObjectItem(o, "tracked");
    assert_int_equal(cJSON_GetArraySize(tr), 2);
    cJSON *t0 = cJSON_GetArrayItem(tr, 0);
    assert_true(cJSON_IsTrue(cJSON_GetObjectItem(t0, "found")));
    /* a pure 41 Hz line: -0.3 % from the model's 41.12 */
    assert_true(fabs(cJSON_GetObjectItem(t0, "drift_pct")->valuedouble -
                     100 * (41.0 - 41.12) / 41.12) < 0.2);
    /* baseline_s = 0: none learned, none asked */
    assert_true(cJSON_IsNull(cJSON_GetObjectItem(t0, "baseline_hz")));
    assert_true(cJSON_IsNull(cJSON_GetObjectItem(t0, "shift_pct")));
    cJSON *bl = cJSON_GetObjectItem(o, "baseline");
    assert_true(cJSON_IsFalse(cJSON_GetObjectItem(bl, "learning")));
    assert_true(cJSON_IsNull(cJSON_GetObjectItem(bl, "t")));
    assert_int_equal(cJSON_GetObjectItem(o, "segments_full")->valueint, 19);
    cJSON_Delete(o);

    /* window: the newest 5 segments of 512-sample hops (3.072 s); the peak stays at 41 Hz */
    assert_int_equal(be.spectrum(&b, "housing_angle_rad", 60, 3, &doc, &err), 0);
    o = cJSON_Parse(doc);
    free(doc);
    assert_non_null(o);
    assert_int_equal(cJSON_GetObjectItem(o, "segments")->valueint, 5);
    assert_true(fabs(cJSON_GetObjectItem(o, "window_s")->valuedouble - 3.072) < 1e-9);
    psd = cJSON_GetObjectItem(o, "psd");
    f = cJSON_GetObjectItem(o, "f");
    kmax = 0;
    for (int k = 0; k < cJSON_GetArraySize(psd); k++)
        if (cJSON_GetArrayItem(psd, k)->valuedouble > cJSON_GetArrayItem(psd, kmax)->valuedouble)
            kmax = k;
    assert_true(fabs(cJSON_GetArrayItem(f, kmax)->valuedouble - 41.0) <= df);
    cJSON_Delete(o);
    assert_int_equal(be.spectrum(&b, "housing_angle_rad", 60, 0.5, &doc, &err), TD_EINVAL);
    assert_non_null(strstr(err.message, "window: must be in [1.024, 10] s"));
    assert_non_null(strstr(err.message, "got 0.5"));
    assert_int_equal(be.spectrum(&b, "housing_angle_rad", 60, 11, &doc, &err), TD_EINVAL);
    assert_non_null(strstr(err.message, "got 11"));

    /* POST /api/v1/modes/baseline: nothing or {} only */
    assert_non_null(be.modes_baseline);
    api_client_t who = {"127.0.0.1", "ops"};
    assert_int_equal(be.modes_baseline(&b, "{\"x\": 1}", &who, &doc, &err), TD_EINVAL);
    assert_non_null(strstr(err.message, "body: expected nothing or {}"));
    assert_int_equal(be.modes_baseline(&b, "[]", &who, &doc, &err), TD_EINVAL);
    assert_int_equal(be.modes_baseline(&b, "{", &who, &doc, &err), TD_EINVAL);
    assert_int_equal(be.modes_baseline(&b, " {} ", &who, &doc, &err), 0);
    o = cJSON_Parse(doc);
    free(doc);
    assert_true(cJSON_IsTrue(cJSON_GetObjectItem(o, "learning")));
    cJSON_Delete(o);
    assert_int_equal(be.modes_baseline(&b, "", &who, &doc, &err), 0);
    free(doc);

    assert_int_equal(be.fatigue(&b, &doc, &err), 0);
    o = cJSON_Parse(doc);
    free(doc);
    assert_non_null(o);
    cJSON *secs = cJSON_GetObjectItem(o, "sections");
    assert_int_equal(cJSON_GetArraySize(secs), plant.n_sections);
    for (int i = 0; i < plant.n_sections; i++) {
        cJSON *s = cJSON_GetArrayItem(secs, i);
        assert_string_equal(cJSON_GetObjectItem(s, "name")->valuestring, plant.sections[i].name);
        assert_true(cJSON_GetObjectItem(s, "cycles")->valuedouble > 700); /* 41 Hz for 20 s */
        assert_true(cJSON_GetObjectItem(s, "damage")->valuedouble > 0);
        assert_true(cJSON_IsNumber(cJSON_GetObjectItem(s, "damage_rate_per_h")));
    }
    assert_true(cJSON_GetObjectItem(o, "t")->valuedouble >= 119);
    cJSON_Delete(o);

    o = cJSON_CreateObject();
    backend_cm_status(&b, o);
    cJSON *fs = cJSON_GetObjectItem(o, "fatigue");
    assert_true(cJSON_IsObject(fs));
    assert_true(cJSON_GetObjectItem(fs, "damage_max")->valuedouble > 0);
    assert_true(cJSON_IsString(cJSON_GetObjectItem(fs, "damage_rate_max_section")));
    cJSON_Delete(o);

    buf_t m = BUF_INIT;
    backend_cm_metrics(&b, &m);
    char *txt = buf_finish(&m, NULL);
    assert_non_null(txt);
    char line[160];
    snprintf(line, sizeof line, "torsiond_fatigue_damage{section=\"%s\"} ", plant.sections[0].name);
    assert_non_null(strstr(txt, line));
    assert_non_null(strstr(txt, "# TYPE torsiond_fatigue_damage_rate_per_hour gauge\n"));
    assert_non_null(strstr(txt, "torsiond_mode_frequency_hz{mode=\"1\"} 4"));
    assert_non_null(strstr(txt, "torsiond_mode_drift_pct{mode=\"2\"} "));
    assert_non_null(strstr(txt, "torsiond_mode_shift_pct{mode=\"1\"} NaN\n"));
    assert_non_null(strstr(txt, "torsiond_mode_baseline_hz{mode=\"2\"} NaN\n"));
    free(txt);
    cm_destroy(b.cm);
    free(modes);
}

static void test_off(void **state)
{
    (void)state;
    backend_t b;
    memset(&b, 0, sizeof b);
    api_backend_t be;
    memset(&be, 0, sizeof be);
    backend_bind_cm(&b, &be);
    api_error_t err;
    memset(&err, 0, sizeof err);
    char *doc = NULL;
    assert_int_equal(be.fatigue(&b, &doc, &err), TD_EUNAVAIL);
    assert_non_null(strstr(err.message, "condition_monitoring = false"));
    assert_int_equal(be.spectrum(&b, "housing_angle_rad", 10, NAN, &doc, &err), TD_EUNAVAIL);
    assert_null(doc);
    assert_int_equal(be.modes_baseline(&b, "", NULL, &doc, &err), TD_EUNAVAIL);
    assert_null(doc);
    cJSON *o = cJSON_CreateObject();
    backend_cm_status(&b, o);
    assert_true(cJSON_IsNull(cJSON_GetObjectItem(o, "fatigue")));
    cJSON_Delete(o);
    buf_t m = BUF_INIT;
    backend_cm_metrics(&b, &m);
    char *txt = buf_finish(&m, NULL);
    assert_string_equal(txt, "");
    free(txt);
}

/* The stored baseline: its JSON text parses back to what it was (NaN as
 * null); bad texts are refused naming what is wrong; backend_cm_baseline_keep
 * takes a text of the cm's modes, and says why it does not take another
 * model's or an unreadable one. */
static void test_baseline_text(void **state)
{
    (void)state;
    lin_result_t *modes = NULL;
    char note[700], why[300];
    cm_t *cm = backend_cm_create(&plant, &sim, 1000, 10, 1024, 0, &modes, note, sizeof note, why,
                                 sizeof why, NULL);
    assert_non_null(cm);
    cm_baseline_t b;
    cm_baseline_get(cm, &b);
    assert_int_equal(b.n_modes, 2);
    b.t = 1797469640.25;
    for (int ch = 0; ch < CM_N_CHANNELS; ch++)
        for (int k = 0; k < 2; k++)
            b.freq_hz[ch][k] = ch == CM_SHAFT_IN && k == 1 ? NAN : 40.0 + ch + 0.123456789012 * k;
    char *text = backend_cm_baseline_json(&b);
    assert_non_null(text);
    assert_non_null(strstr(text, "\"shaft_in_torque_Nm\":[40,null]"));
    cm_baseline_t p;
    assert_int_equal(backend_cm_baseline_parse(text, &p, why, sizeof why), 0);
    assert_true(p.t == b.t && p.n_modes == 2);
    for (int k = 0; k < 2; k++) {
        assert_true(p.model_hz[k] == b.model_hz[k]);
        for (int ch = 0; ch < CM_N_CHANNELS; ch++)
            assert_true(p.freq_hz[ch][k] == b.freq_hz[ch][k] ||
                        (isnan(p.freq_hz[ch][k]) && isnan(b.freq_hz[ch][k])));
    }
    /* refusals */
    static const struct {
        const char *text, *why;
        int rc;
    } bad[] = {
        {"{", "mode_baseline: not JSON", TD_EPARSE},
        {"[]", "mode_baseline: expected {", TD_EINVAL},
        {"{\"t\": 1, \"model_hz\": [41], \"freq_hz\": {}}",
         "mode_baseline: freq_hz.shaft_in_torque_Nm: expected 1 numbers or nulls", TD_EINVAL},
        {"{\"t\": 1, \"model_hz\": [1, 2, 3], \"freq_hz\": {}}",
         "mode_baseline: 3 modes, at most 2", TD_EINVAL},
        {"{\"t\": 1, \"model_hz\": [\"a\"], \"freq_hz\": {}}",
         "mode_baseline: model_hz[0]: not a number", TD_EINVAL},
        {"{\"t\": 1, \"model_hz\": [41], \"freq_hz\": {\"shaft_in_torque_Nm\": [41], "
         "\"shaft_out_torque_Nm\": [true], \"housing_angle_rad\": [41]}}",
         "mode_baseline: freq_hz.shaft_out_torque_Nm[0]: not a number or null", TD_EINVAL},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        why[0] = '\0';
        assert_int_equal(backend_cm_baseline_parse(bad[i].text, &p, why, sizeof why), bad[i].rc);
        if (!strstr(why, bad[i].why))
            fail_msg("%s: why '%s', want '%s'", bad[i].text, why, bad[i].why);
    }
    /* keep: an unreadable text, another model's, then this one's */
    backend_cm_baseline_keep(cm, NULL, "{", note, sizeof note);
    assert_non_null(strstr(note, "the stored baseline is unreadable (mode_baseline: not JSON)"));
    cm_baseline_t other = b;
    other.model_hz[0] += 0.5;
    char *ot = backend_cm_baseline_json(&other);
    backend_cm_baseline_keep(cm, NULL, ot, note, sizeof note);
    free(ot);
    assert_non_null(strstr(note, "belongs to other model modes"));
    cm_baseline_t g;
    cm_baseline_get(cm, &g);
    assert_true(isnan(g.t));
    backend_cm_baseline_keep(cm, NULL, "", note, sizeof note);
    assert_string_equal(note, "");
    backend_cm_baseline_keep(cm, NULL, text, note, sizeof note);
    assert_non_null(strstr(note, "the tracked modes' baseline from the file: mode 1 at 42.000 Hz"));
    cm_baseline_get(cm, &g);
    assert_true(g.t == b.t && g.freq_hz[CM_HOUSING][0] == 42.0);
    free(text);
    cm_destroy(cm);
    free(modes);
}

/* A setpoint change of the damping (mode, or the constant mode's c) relearns
 * the baseline; one of the load does not. */
static void test_setpoints_relearn(void **state)
{
    (void)state;
    backend_t b;
    memset(&b, 0, sizeof b);
    lin_result_t *modes = NULL;
    char note[700], why[300];
    b.cm = backend_cm_create(&plant, &sim, 1000, 10, 1024, 0, &modes, note, sizeof note, why,
                             sizeof why, NULL);
    assert_non_null(b.cm);
    cm_baseline_t bl;
    cm_baseline_get(b.cm, &bl);
    bl.t = 50;
    for (int ch = 0; ch < CM_N_CHANNELS; ch++)
        bl.freq_hz[ch][0] = bl.freq_hz[ch][1] = 41.0;
    assert_int_equal(cm_baseline_set(b.cm, &bl), 0);
    setpoints_t old = {.mode = CTL_OFF, .damping_Nspm = 0, .k = 1, .a = 1};
    setpoints_t load = old, cst = old, cst2 = old;
    load.k = 0.425;
    cst.mode = cst2.mode = CTL_CONSTANT;
    cst.damping_Nspm = 1000;
    cst2.damping_Nspm = 2000;
    cm_spectrum_info_t si;
    backend_cm_setpoints(&b, &old, &load); /* the load: kept */
    feed_at(b.cm, 100);
    cm_spectrum(b.cm, CM_HOUSING, NULL, 0, &si);
    assert_false(si.base_learning);
    assert_true(si.track[0].base_hz == 41.0);
    backend_cm_setpoints(&b, &old, &cst); /* off to constant: relearned */
    feed_at(b.cm, 121);
    cm_spectrum(b.cm, CM_HOUSING, NULL, 0, &si);
    assert_true(si.base_learning && isnan(si.track[0].base_hz));
    assert_int_equal(cm_baseline_set(b.cm, &bl), 0);
    backend_cm_setpoints(&b, &cst, &cst); /* nothing changed */
    feed_at(b.cm, 142);
    cm_spectrum(b.cm, CM_HOUSING, NULL, 0, &si);
    assert_false(si.base_learning);
    backend_cm_setpoints(&b, &cst, &cst2); /* another constant c: relearned */
    feed_at(b.cm, 163);
    cm_spectrum(b.cm, CM_HOUSING, NULL, 0, &si);
    assert_true(si.base_learning);
    backend_t none;
    memset(&none, 0, sizeof none);
    backend_cm_setpoints(&none, &old, &cst); /* no cm: nothing */
    cm_destroy(b.cm);
    free(modes);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_create),
        cmocka_unit_test(test_documents),
        cmocka_unit_test(test_off),
        cmocka_unit_test(test_baseline_text),
        cmocka_unit_test(test_setpoints_relearn),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
