/* The daemon's body parsers (daemon/backend.h): setpoints and scenario
 * bodies as partial updates, their field messages, and the strict JSON
 * rules in front of them with the body's name in every message; and the
 * list of modes the API serves, with the model's reason when it refuses
 * the plant. */
#include <setjmp.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>
#include <cjson/cJSON.h>
#include <math.h>
#include <stdlib.h>

#include "common/err.h"
#include "daemon/backend.h"

static setpoints_t base(void)
{
    setpoints_t sp;
    memset(&sp, 0, sizeof sp);
    sp.mode = CTL_SEMI_ACTIVE;
    sp.damping_Nspm = 1125;
    sp.epsilon = 3.947;
    sp.c_base_Nspm = 100;
    sp.smoothing_s = 0.01;
    sp.k = 1;
    sp.a = 1;
    sp.load_kind = LOAD_SQUARE;
    sp.seed = 1;
    sp.speed_factor = 1;
    return sp;
}

static void test_setpoints_partial_update(void **state)
{
    (void)state;
    char why[256] = "";
    setpoints_t sp = base(), want = base();
    assert_int_equal(backend_parse_setpoints("{}", &sp, why, sizeof why), 0);
    assert_memory_equal(&sp, &want, sizeof sp);
    assert_int_equal(backend_parse_setpoints(
                         " {\"damping_mode\": \"constant\", \"damping_Nspm\": 777.5,\n"
                         "  \"load\": {\"k\": 0.425, \"kind\": \"stochastic\", \"seed\": 42}} ",
                         &sp, why, sizeof why),
                     0);
    want.mode = CTL_CONSTANT;
    want.damping_Nspm = 777.5;
    want.k = 0.425;
    want.load_kind = LOAD_STOCHASTIC;
    want.seed = 42;
    assert_memory_equal(&sp, &want, sizeof sp);
    assert_int_equal(backend_parse_setpoints("{\"epsilon\":2,\"c_base_Nspm\":50,\"smoothing_s\":0,"
                                             "\"speed_factor\":4,\"load\":{\"a\":0.5}}",
                                             &sp, why, sizeof why),
                     0);
    assert_true(sp.epsilon == 2 && sp.c_base_Nspm == 50 && sp.smoothing_s == 0 &&
                sp.speed_factor == 4 && sp.a == 0.5 && sp.k == 0.425);
}

typedef struct {
    const char *body;
    int rc;
    const char *why;
} bad_t;

static void check_bad(const bad_t *c, size_t n, bool scenario)
{
    for (size_t i = 0; i < n; i++) {
        char why[256] = "";
        setpoints_t sp = base(), before = base();
        bool startup = true, load = true;
        int rc = scenario ? backend_parse_scenario(c[i].body, &sp, &startup, &load, why, sizeof why)
                          : backend_parse_setpoints(c[i].body, &sp, why, sizeof why);
        if (rc != c[i].rc || strcmp(why, c[i].why) != 0)
            print_error("'%s': %d '%s', want %d '%s'\n", c[i].body ? c[i].body : "(null)", rc, why,
                        c[i].rc, c[i].why);
        assert_int_equal(rc, c[i].rc);
        assert_string_equal(why, c[i].why);
        if (scenario)
            assert_false(startup || load);
        if (c[i].rc == TD_EPARSE) /* nothing applied from a body that is no JSON object */
            assert_memory_equal(&sp, &before, sizeof sp);
    }
}

static void test_setpoints_refused(void **state)
{
    (void)state;
    static const bad_t bad[] = {
        /* the messages the integration and browser tests rely on */
        {"{\"epsilonn\": 1}", TD_EINVAL, "setpoints.epsilonn: unknown field"},
        {"{\"damping_Nspm\": \"lots\"}", TD_EINVAL, "setpoints.damping_Nspm: must be a number"},
        {"{\"damping_mode\": \"fast\"}", TD_EINVAL,
         "setpoints.damping_mode: must be off, constant or semi-active"},
        {"{\"load\": 1}", TD_EINVAL, "setpoints.load: must be an object"},
        {"{\"load\": {\"kind\": \"sine\"}}", TD_EINVAL,
         "setpoints.load.kind: must be square or stochastic"},
        {"{\"load\": {\"seed\": 1.5}}", TD_EINVAL,
         "setpoints.load.seed: must be a whole number >= 0"},
        {"{\"load\": {\"seed\": -1}}", TD_EINVAL,
         "setpoints.load.seed: must be a whole number >= 0"},
        {"{\"load\": {\"z\": 1}}", TD_EINVAL, "setpoints.load.z: unknown field"},
        {"[1]", TD_EPARSE, "setpoints: body must be a JSON object"},
        {"\"off\"", TD_EPARSE, "setpoints: body must be a JSON object"},
        {"", TD_EPARSE, "setpoints: body must be a JSON object, got an empty body"},
        {NULL, TD_EPARSE, "setpoints: body must be a JSON object, got an empty body"},
        {"{not json", TD_EPARSE, "setpoints: byte 1: expected a key (a string) or '}', got 'n'"},
        /* strict JSON (the reliability issue's cases) */
        {"{\"epsilon\":3.9} garbage", TD_EPARSE,
         "setpoints: byte 16: trailing data after the JSON value, starting 'g'"},
        {"{\"epsilon\":3.9}{\"epsilon\":50}", TD_EPARSE,
         "setpoints: byte 15: trailing data after the JSON value, starting '{'"},
        {"{\"damping_mode\":\"off\\u0000x\"}", TD_EPARSE,
         "setpoints.damping_mode: byte 20: \\u0000 (NUL) inside a string is refused"},
        {"{\"epsilon\":1,\"epsilon\":50}", TD_EPARSE, "setpoints.epsilon: given twice"},
        {"{\"load\":{\"k\":0.4,\"k\":1}}", TD_EPARSE, "setpoints.load.k: given twice"},
        {"\xEF\xBB\xBF{\"epsilon\":3.9}", TD_EPARSE,
         "setpoints: byte 0: a byte order mark (U+FEFF) is not allowed before the value"},
        {"{\"epsilon\":0003}", TD_EPARSE,
         "setpoints.epsilon: byte 11: number '0003': leading zeros are not allowed"},
        {"{\"epsilon\":1e999}", TD_EPARSE,
         "setpoints.epsilon: byte 11: number '1e999': out of range for a double"},
        {"{\"epsilon\":+3}", TD_EPARSE,
         "setpoints.epsilon: byte 11: number '+3': a number cannot start with '+'"},
    };
    check_bad(bad, sizeof bad / sizeof bad[0], false);
    /* a field error after good fields leaves the good ones applied: the
     * caller works on a copy */
    setpoints_t sp = base();
    char why[128];
    assert_int_equal(backend_parse_setpoints("{\"epsilon\":2,\"colour\":1}", &sp, why, sizeof why),
                     TD_EINVAL);
    assert_true(sp.epsilon == 2);
}

static void test_scenario(void **state)
{
    (void)state;
    char why[256] = "";
    setpoints_t sp = base(), want = base();
    bool startup = false, load = true;
    assert_int_equal(
        backend_parse_scenario("{\"action\": \"startup\"}", &sp, &startup, &load, why, sizeof why),
        0);
    assert_true(startup);
    assert_false(load);
    assert_memory_equal(&sp, &want, sizeof sp);
    assert_int_equal(backend_parse_scenario("{\"load\": {\"k\": 0.425, \"a\": 0.5}}", &sp, &startup,
                                            &load, why, sizeof why),
                     0);
    assert_false(startup);
    assert_true(load);
    want.k = 0.425;
    want.a = 0.5;
    assert_memory_equal(&sp, &want, sizeof sp);
    assert_int_equal(
        backend_parse_scenario("{\"load\":{\"kind\":\"stochastic\"},\"action\":\"startup\"}", &sp,
                               &startup, &load, why, sizeof why),
        0);
    assert_true(startup && load);
    assert_int_equal(sp.load_kind, LOAD_STOCHASTIC);

    static const bad_t bad[] = {
        {"{\"action\": \"explode\"}", TD_EINVAL, "scenario.action: must be \"startup\""},
        {"{\"action\": 1}", TD_EINVAL, "scenario.action: must be \"startup\""},
        {"{}", TD_EINVAL, "scenario: give \"action\": \"startup\" and/or \"load\""},
        {"{\"colour\": 1, \"action\": \"startup\"}", TD_EINVAL, "scenario.colour: unknown field"},
        {"{\"load\": {\"k\": \"x\"}}", TD_EINVAL, "scenario.load.k: must be a number"},
        {"{\"load\": []}", TD_EINVAL, "scenario.load: must be an object"},
        {"{\"load\": {\"speed\": 2}}", TD_EINVAL, "scenario.load.speed: unknown field"},
        {"[]", TD_EPARSE, "scenario: body must be a JSON object"},
        {"", TD_EPARSE, "scenario: body must be a JSON object, got an empty body"},
        {"{\"action\":\"startup\"} x", TD_EPARSE,
         "scenario: byte 21: trailing data after the JSON value, starting 'x'"},
        {"{\"action\":\"startup\",\"action\":\"startup\"}", TD_EPARSE,
         "scenario.action: given twice"},
        {"{\"load\":{\"k\":1,\"k\":2}}", TD_EPARSE, "scenario.load.k: given twice"},
        {"{\"action\":\"start\\u0000up\"}", TD_EPARSE,
         "scenario.action: byte 16: \\u0000 (NUL) inside a string is refused"},
    };
    check_bad(bad, sizeof bad / sizeof bad[0], true);
}

/* The reference drive's modes (the figures of DESIGN.md); shafts too stiff
 * for the hybrid model give its reason. */
static void test_eigen_json(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    char *out = NULL, why[512] = "";
    assert_int_equal(backend_eigen_json(&p, &out, why, sizeof why), 0);
    cJSON *o = cJSON_Parse(out);
    assert_non_null(o);
    assert_string_equal(cJSON_GetObjectItem(o, "model")->valuestring, "hybrid");
    const cJSON *rigid = cJSON_GetObjectItem(o, "rigid"), *elastic = cJSON_GetObjectItem(o, "elastic");
    assert_int_equal(cJSON_GetArraySize(rigid), 4);    /* 0, f1, f2, f3 below 200 Hz */
    assert_int_equal(cJSON_GetArraySize(elastic), 5); /* and the housing's f4 */
    double f1 = cJSON_GetObjectItem(cJSON_GetArrayItem(rigid, 1), "frequency_hz")->valuedouble;
    double f4 = cJSON_GetObjectItem(cJSON_GetArrayItem(elastic, 4), "frequency_hz")->valuedouble;
    assert_true(fabs(f1 / 4.883 - 1) < 1e-3);
    assert_true(fabs(f4 / 92.248 - 1) < 1e-3);
    cJSON_Delete(o);
    free(out);
    for (int e = 0; e < p.n_elements; e++)
        if (p.elements[e].kind == PLANT_SHAFT)
            p.elements[e].G *= 1e10;
    out = (char *)why; /* not NULL: a refusal must clear it */
    assert_int_equal(backend_eigen_json(&p, &out, why, sizeof why), TD_ERANGE);
    assert_null(out);
    assert_non_null(strstr(why, "api: the modes GET /api/v1/model/eigen lists (hybrid model, rigid "
                                "housing): hybrid: mode 1 at "));
    assert_non_null(strstr(why, "not resolved at working precision"));
}

/* The answer to an accepted ingest: every count, the unknown names as
 * valid JSON whatever bytes they hold. */
static void test_ingest_json(void **state)
{
    (void)state;
    rig_result_t res = {.accepted = 6,
                        .stored = 5,
                        .duplicates = 2,
                        .out_of_order = 1,
                        .late = 3,
                        .ignored = 4,
                        .unknown = 7,
                        .n_unknown = 2,
                        .unknown_more = true};
    snprintf(res.unknown_names[0], sizeof res.unknown_names[0], "drive_speed_rpm");
    snprintf(res.unknown_names[1], sizeof res.unknown_names[1], "quote\"back\\slash");
    char *doc = backend_ingest_json(&res);
    assert_string_equal(doc, "{\"accepted\":6,\"stored\":5,\"duplicates\":2,\"out_of_order\":1,"
                             "\"late\":3,\"ignored\":4,\"unknown\":7,\"unknown_names\":["
                             "\"drive_speed_rpm\",\"quote\\\"back\\\\slash\"],"
                             "\"unknown_more\":true}");
    cJSON *o = cJSON_Parse(doc);
    assert_non_null(o);
    assert_string_equal(cJSON_GetArrayItem(cJSON_GetObjectItem(o, "unknown_names"), 1)->valuestring,
                        "quote\"back\\slash");
    cJSON_Delete(o);
    free(doc);
    memset(&res, 0, sizeof res);
    doc = backend_ingest_json(&res);
    assert_non_null(strstr(doc, "\"unknown_names\":[],\"unknown_more\":false}"));
    free(doc);
}

static void test_command_json(void **state)
{
    (void)state;
    engine_snapshot_t s;
    memset(&s, 0, sizeof s);
    s.command = (engine_command_t){.seq = 42,
                                   .t = 1734000000.5,
                                   .damping_Nspm = 2000,
                                   .mode = CTL_SEMI_ACTIVE,
                                   .fallback = true,
                                   .sample_t = 1734000000.25,
                                   .ctl_t = 12.5};
    snprintf(s.ctl.reason, sizeof s.ctl.reason, "t: the sample is 0.25 s old (at most 0.05 s)");
    s.source_name = "rig";
    char *doc = backend_command_json(&s);
    cJSON *o = cJSON_Parse(doc);
    assert_non_null(o);
    assert_true(cJSON_GetObjectItem(o, "seq")->valuedouble == 42);
    assert_true(cJSON_GetObjectItem(o, "t")->valuedouble == 1734000000.5);
    assert_true(cJSON_GetObjectItem(o, "damping_Nspm")->valuedouble == 2000);
    assert_string_equal(cJSON_GetObjectItem(o, "mode")->valuestring, "semi-active");
    assert_true(cJSON_IsTrue(cJSON_GetObjectItem(o, "fallback")));
    assert_string_equal(cJSON_GetObjectItem(o, "reason")->valuestring, s.ctl.reason);
    assert_true(cJSON_GetObjectItem(o, "sample_t")->valuedouble == 1734000000.25);
    assert_true(cJSON_GetObjectItem(o, "ctl_t")->valuedouble == 12.5);
    assert_string_equal(cJSON_GetObjectItem(o, "source")->valuestring, "rig");
    cJSON_Delete(o);
    free(doc);
    s.command.sample_t = NAN; /* no sample yet */
    doc = backend_command_json(&s);
    assert_non_null(strstr(doc, "\"sample_t\":null"));
    free(doc);
}

static void test_rig_setpoints(void **state)
{
    (void)state;
    char why[160] = "";
    setpoints_t old = base(), sp = base();
    sp.mode = CTL_CONSTANT; /* the damping's setpoints work as in the simulation */
    sp.damping_Nspm = 800;
    sp.epsilon = 2;
    assert_int_equal(backend_rig_setpoints_check(&old, &sp, why, sizeof why), 0);
    const struct {
        size_t off;
        double v;
        const char *why;
    } cases[] = {
        {offsetof(setpoints_t, k), 0.425, "setpoints.load: the rig's load and start-ups are the "
                                          "rig's (source = rig)"},
        {offsetof(setpoints_t, a), 0.5, "setpoints.load"},
        {offsetof(setpoints_t, speed_factor), 4,
         "setpoints.speed_factor: the rig runs in real time (source = rig)"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        sp = base();
        *(double *)((char *)&sp + cases[i].off) = cases[i].v;
        assert_int_equal(backend_rig_setpoints_check(&old, &sp, why, sizeof why), TD_ECONFLICT);
        assert_true(strncmp(why, cases[i].why, strlen(cases[i].why)) == 0);
    }
    sp = base();
    sp.seed = 9;
    assert_int_equal(backend_rig_setpoints_check(&old, &sp, why, sizeof why), TD_ECONFLICT);
    sp = base();
    sp.load_kind = LOAD_STOCHASTIC;
    assert_int_equal(backend_rig_setpoints_check(&old, &sp, why, sizeof why), TD_ECONFLICT);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_setpoints_partial_update),
        cmocka_unit_test(test_setpoints_refused),
        cmocka_unit_test(test_scenario),
        cmocka_unit_test(test_eigen_json),
        cmocka_unit_test(test_ingest_json),
        cmocka_unit_test(test_command_json),
        cmocka_unit_test(test_rig_setpoints),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
