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

/* 20 s of 1 kHz frames: a 41 Hz housing oscillation with noise, torques around their means */
static void feed(cm_t *cm)
{
    enum { N = 20001 };
    frame_t *fr = calloc(N, sizeof *fr);
    assert_non_null(fr);
    uint64_t s = 7;
    for (long k = 0; k < N; k++) {
        s = s * 6364136223846793005ULL + 1442695040888963407ULL;
        double u = (double)(s >> 11) / 9007199254740992.0 - 0.5;
        double x = sin(2 * M_PI * 41.0 * k / 1000.0);
        fr[k].t = 100 + k / 1000.0;
        fr[k].plant_t = k / 1000.0;
        fr[k].v[FRAME_CH_shaft_in_torque_Nm] = 143 + 100 * x + 20 * u;
        fr[k].v[FRAME_CH_shaft_out_torque_Nm] = 608 + 400 * x + 80 * u;
        fr[k].v[FRAME_CH_housing_angle_rad] = 0.01 * x + 0.001 * u;
    }
    cm_feed(cm, fr, N, NULL);
    free(fr);
}

static void test_create(void **state)
{
    (void)state;
    lin_result_t *modes = NULL;
    char note[700], why[300];
    cm_t *cm =
        backend_cm_create(&plant, &sim, 1000, 60, 4096, &modes, note, sizeof note, why, sizeof why,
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
    cm = backend_cm_create(&plant, &sim, 1000, 60, 3, &modes, note, sizeof note, why, sizeof why,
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
        backend_cm_create(&plant, &sim, 1000, 10, 1024, &modes, note, sizeof note, why, sizeof why,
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
    assert_int_equal(be.spectrum(&b, "housing_angle_rad", INFINITY, &doc, &err), TD_EUNAVAIL);
    assert_non_null(strstr(err.message, "no density of housing_angle_rad yet"));
    feed(b.cm);
    assert_int_equal(be.spectrum(&b, "motor_speed_rpm", INFINITY, &doc, &err), TD_EINVAL);
    assert_int_equal(err.rc, TD_EINVAL);
    assert_non_null(strstr(err.message, "channel: expected shaft_in_torque_Nm"));
    assert_non_null(strstr(err.message, "got 'motor_speed_rpm'"));

    assert_int_equal(be.spectrum(&b, "housing_angle_rad", 60, &doc, &err), 0);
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
    cJSON *tr = cJSON_GetObjectItem(o, "tracked");
    assert_int_equal(cJSON_GetArraySize(tr), 2);
    cJSON *t0 = cJSON_GetArrayItem(tr, 0);
    assert_true(cJSON_IsTrue(cJSON_GetObjectItem(t0, "found")));
    /* a pure 41 Hz line: -0.3 % from the model's 41.12 */
    assert_true(fabs(cJSON_GetObjectItem(t0, "drift_pct")->valuedouble -
                     100 * (41.0 - 41.12) / 41.12) < 0.2);
    cJSON_Delete(o);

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
    assert_int_equal(be.spectrum(&b, "housing_angle_rad", 10, &doc, &err), TD_EUNAVAIL);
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

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_create),
        cmocka_unit_test(test_documents),
        cmocka_unit_test(test_off),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
