/* Unit tests of the plant loader: the reference drive, exact JSON round trips,
 * one malformed plant per rule (exact messages), and the rigid-body quantities
 * against hand-computed values. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "common/err.h"
#include "model/plant.h"

/* A frozen copy of an early reference drive: the loader's tests must not
 * depend on the calibration of plants/pulverizer.json. */
static const char fixture_json[] =
    "{\n"
    "  \"name\": \"coal-pulverizer drive (reference)\",\n"
    "  \"mesh_size\": 0.01,\n"
    "  \"elements\": [\n"
    "    {\"name\": \"rotor_core\", \"type\": \"shaft\", \"length\": 0.35, \"G\": 80.77e9, \"density\": 7850,\n"
    "     \"outer_diameter\": 0.075, \"J_I\": 1.70e-4, \"tau\": 1e-4, \"motor\": true},\n"
    "    {\"name\": \"motor_shaft_de\", \"type\": \"shaft\", \"length\": 0.15, \"G\": 80.77e9, \"density\": 7850,\n"
    "     \"outer_diameter\": 0.055, \"tau\": 1e-4},\n"
    "    {\"name\": \"coupling_1\", \"type\": \"coupling\", \"length\": 0.12, \"stiffness\": 2.0e4,\n"
    "     \"hub_inertia\": [0.02, 0.02], \"tau\": 1e-4},\n"
    "    {\"name\": \"torque_meter_1\", \"type\": \"shaft\", \"length\": 0.30, \"G\": 80.77e9, \"density\": 7850,\n"
    "     \"outer_diameter\": 0.050, \"tau\": 1e-4},\n"
    "    {\"name\": \"coupling_2\", \"type\": \"coupling\", \"length\": 0.12, \"stiffness\": 2.0e4,\n"
    "     \"hub_inertia\": [0.015, 0.015], \"tau\": 1e-4},\n"
    "    {\"name\": \"sun_shaft\", \"type\": \"shaft\", \"length\": 0.21, \"G\": 80.77e9, \"density\": 7850,\n"
    "     \"outer_diameter\": 0.050, \"tau\": 1e-4},\n"
    "    {\"name\": \"carrier_shaft\", \"type\": \"shaft\", \"length\": 0.25, \"G\": 80.77e9, \"density\": 7850,\n"
    "     \"outer_diameter\": 0.090, \"tau\": 1e-4},\n"
    "    {\"name\": \"torque_meter_2\", \"type\": \"shaft\", \"length\": 0.30, \"G\": 80.77e9, \"density\": 7850,\n"
    "     \"outer_diameter\": 0.080, \"tau\": 1e-4},\n"
    "    {\"name\": \"coupling_3\", \"type\": \"coupling\", \"length\": 0.15, \"stiffness\": 2.0e5,\n"
    "     \"hub_inertia\": [0.1, 0.1], \"tau\": 1e-4},\n"
    "    {\"name\": \"tool_shaft\", \"type\": \"shaft\", \"length\": 0.40, \"G\": 80.77e9, \"density\": 7850,\n"
    "     \"outer_diameter\": 0.100, \"tau\": 1e-4}\n"
    "  ],\n"
    "  \"bodies\": [\n"
    "    {\"name\": \"working_tool\", \"at\": 10, \"inertia\": 10.0}\n"
    "  ],\n"
    "  \"gears\": [\n"
    "    {\"at\": 6, \"ratio_rR_rS\": 3.25, \"sun_inertia\": 0.002, \"carrier_inertia\": 0.25,\n"
    "     \"housing_inertia\": 0.02,\n"
    "     \"housing\": {\"support\": \"elastic\", \"K0\": 7900, \"actuators\": 2, \"arm_radius\": 0.25,\n"
    "                 \"damping_Nspm\": 0, \"c_min\": 0, \"c_max\": 5000, \"lag_s\": 0.015}}\n"
    "  ],\n"
    "  \"torque_meters\": {\"input\": \"torque_meter_1\", \"output\": \"torque_meter_2\"},\n"
    "  \"tool\": \"working_tool\"\n"
    "}\n";

static int fixture_plant(plant_t *p) { return plant_parse(fixture_json, p, NULL); }

/* A "motor" object for the fixture (JSON with ' for "): round numbers that
 * satisfy every rule, leakages 0.004 and 0.006 H. */
static const char motor_json[] = "{'U': 565.685424949238, 'f0': 50, 'pole_pairs': 2, 'R1': 0.6,"
                                 " 'R2': 0.44, 'L1': 0.126, 'L2': 0.128, 'M': 0.122}";

#define PI 3.14159265358979323846

#define assert_close(a, b, tol) check_close((a), (b), (tol), #a, __FILE__, __LINE__)

static void check_close(double a, double b, double tol, const char *expr, const char *file,
                        int line)
{
    if (fabs(a - b) <= tol)
        return;
    print_error("%s = %.17g, expected %.17g (tolerance %g)\n", expr, a, b, tol);
    _fail(file, line);
}

/* ---- helpers --------------------------------------------------------------- */

/* Copy of s with ' turned into ", so JSON reads well in C literals. */
static char *dq(const char *s)
{
    char *t = strdup(s);
    assert_non_null(t);
    for (char *c = t; *c; c++)
        if (*c == '\'')
            *c = '"';
    return t;
}

/* Applies one edit to the tree: ptr is a '/'-separated path ("elements/3/length",
 * "bodies/-" appends), value JSON text with ' for " (NULL deletes). An object
 * or array value is parsed, so later edits can reach into it. */
static void edit(cJSON *root, const char *ptr, const char *value)
{
    char *path = strdup(ptr), *tok, *next, *save = NULL;
    cJSON *parent = root, *item = NULL;

    assert_non_null(path);
    if (value) { /* else raw: printed verbatim, so "1e999" reaches the parser */
        char *text = dq(value);
        item = text[0] == '{' || text[0] == '[' ? cJSON_Parse(text) : cJSON_CreateRaw(text);
        free(text);
        assert_non_null(item);
    }
    tok = strtok_r(path, "/", &save);
    while ((next = strtok_r(NULL, "/", &save))) {
        parent = cJSON_IsArray(parent) ? cJSON_GetArrayItem(parent, atoi(tok))
                                       : cJSON_GetObjectItemCaseSensitive(parent, tok);
        assert_non_null(parent);
        tok = next;
    }
    if (cJSON_IsArray(parent) && !strcmp(tok, "-")) {
        assert_true(cJSON_AddItemToArray(parent, item));
    } else if (cJSON_IsArray(parent)) {
        if (item)
            assert_true(cJSON_ReplaceItemInArray(parent, atoi(tok), item));
        else
            cJSON_DeleteItemFromArray(parent, atoi(tok));
    } else if (!item) {
        assert_non_null(cJSON_GetObjectItemCaseSensitive(parent, tok));
        cJSON_DeleteItemFromObjectCaseSensitive(parent, tok);
    } else if (cJSON_GetObjectItemCaseSensitive(parent, tok)) {
        assert_true(cJSON_ReplaceItemInObjectCaseSensitive(parent, tok, item));
    } else {
        assert_true(cJSON_AddItemToObject(parent, tok, item));
    }
    free(path);
}

/* The reference drive's JSON with edits (pairs of ptr, value; NULL-ended).
 * Caller frees. */
static char *edited(const char *ptr, ...)
{
    cJSON *root = cJSON_Parse(fixture_json);
    va_list ap;
    char *text;

    assert_non_null(root);
    va_start(ap, ptr);
    for (; ptr; ptr = va_arg(ap, const char *))
        edit(root, ptr, va_arg(ap, const char *));
    va_end(ap);
    text = cJSON_Print(root);
    cJSON_Delete(root);
    assert_non_null(text);
    return text;
}

/* Parses json (and frees it) and checks the code, message and a zeroed plant. */
static void expect_fail(char *json, int code, const char *message)
{
    plant_t p;
    plant_error_t err;
    static const plant_t zero;

    assert_int_equal(plant_parse(json, &p, &err), code);
    assert_string_equal(err.message, message);
    assert_memory_equal(&p, &zero, sizeof p);
    free(json);
}

#define EXPECT(message, ...) expect_fail(edited(__VA_ARGS__, NULL), TD_EINVAL, message)

static void expect_invalid(const plant_t *p, const char *message)
{
    plant_error_t err;

    assert_int_equal(plant_validate(p, &err), TD_EINVAL);
    assert_string_equal(err.message, message);
    assert_null(plant_to_json(p));
}

static void parse_ok(const char *json, plant_t *p)
{
    plant_error_t err = {{0}};
    int rc = plant_parse(json, p, &err);

    if (rc)
        fail_msg("plant_parse: %s", err.message);
}

/* JSON text -> plant -> JSON text -> plant must reproduce the plant bit for bit. */
static void assert_round_trip(const plant_t *p)
{
    plant_t back;
    char *json = plant_to_json(p);

    assert_non_null(json);
    parse_ok(json, &back);
    assert_memory_equal(p, &back, sizeof back);
    free(json);
}

/* A small drive whose inertias are easy to add up by hand:
 *   e0 shaft  rho J L = 1000 * 1e-3 * 1     = 1 kg m^2 (motor)
 *   e1 coupling hubs 0.5 + 0.25              (sun side of the gear)
 *   gear at junction 2, kappa = 4, sun 0.1, carrier 0.8, housing 5
 *   e2 shaft  rho J L = 500 * 2e-3 * 2       = 2 kg m^2
 *   tool body at junction 3, 16 kg m^2 */
static const char small_plant[] =
    "{'name': 'small', 'elements': ["
    " {'name': 'e0', 'length': 1, 'G': 8e10, 'density': 1000, 'J_E': 1e-3, 'motor': true},"
    " {'name': 'e1', 'type': 'coupling', 'stiffness': 1e4, 'hub_inertia': [0.5, 0.25]},"
    " {'name': 'e2', 'length': 2, 'G': 8e10, 'density': 500, 'J_E': 1e-3, 'J_I': 1e-3}],"
    " 'bodies': [{'name': 'tool', 'at': 3, 'inertia': 16}],"
    " 'gears': [{'at': 2, 'ratio_rR_rS': 3, 'sun_inertia': 0.1, 'carrier_inertia': 0.8,"
    "   'housing_inertia': 5, 'housing': {'support': 'rigid'}}],"
    " 'torque_meters': {'input': 'e0', 'output': 'e2'}, 'tool': 'tool'}";

static void parse_small(plant_t *p)
{
    char *json = dq(small_plant);
    parse_ok(json, p);
    free(json);
}

/* ---- the reference drive --------------------------------------------------- */

static void test_reference(void **state)
{
    plant_t p;
    plant_error_t err;
    const plant_gear_t *g;
    (void)state;

    /* the compiled-in reference drive loads and validates */
    assert_int_equal(plant_reference(&p), 0);
    assert_int_equal(plant_validate(&p, &err), 0);
    assert_string_equal(p.bodies[p.tool].name, "working_tool");

    assert_int_equal(fixture_plant(&p), 0);
    assert_int_equal(plant_validate(&p, &err), 0);
    assert_false(p.has_motor); /* no "motor" object */
    assert_string_equal(p.name, "coal-pulverizer drive (reference)");
    assert_int_equal(p.n_elements, 10);
    assert_int_equal(p.n_bodies, 1);
    assert_int_equal(p.n_gears, 1);
    assert_string_equal(p.elements[p.tm_input].name, "torque_meter_1");
    assert_string_equal(p.elements[p.tm_output].name, "torque_meter_2");
    assert_string_equal(p.bodies[p.tool].name, "working_tool");
    assert_int_equal(p.bodies[p.tool].at, 10);
    assert_true(p.elements[0].motor);
    assert_false(p.elements[1].motor);
    assert_int_equal(p.elements[2].kind, PLANT_COUPLING);
    assert_close(p.elements[2].hub_inertia[1], 0.02, 0);
    assert_close(p.elements[0].J_I, 1.70e-4, 0);
    assert_int_equal(p.elements[0].fem_elements, 0);
    assert_close(p.mesh_size, 0.01, 0);
    g = &p.gears[0];
    assert_int_equal(g->at, 6);
    assert_int_equal(g->support, HOUSING_ELASTIC);
    assert_close(g->K0, 7900, 0);
    assert_close(g->r_rs, 3.25, 0);
    assert_int_equal(g->actuators, 2);
    assert_close(g->c_max, 5000, 0);
    assert_close(g->lag, 0.015, 0);
    assert_int_equal(plant_gear_at(&p, 6), 0);
    assert_int_equal(plant_gear_at(&p, 5), -1);
}

static void test_defaults(void **state)
{
    plant_t p;
    char *json;
    (void)state;

    parse_small(&p);
    assert_close(p.mesh_size, 0.01, 0);
    assert_close(p.elements[0].tau, 0, 0);
    assert_close(p.elements[1].length, 0, 0);
    assert_int_equal(p.gears[0].support, HOUSING_RIGID);
    assert_close(p.gears[0].K0, 0, 0);
    assert_int_equal(p.gears[0].actuators, 2);
    assert_close(p.gears[0].arm_radius, 0.25, 0);
    assert_close(p.gears[0].damping, 0, 0);
    assert_close(p.gears[0].c_min, 0, 0);
    assert_close(p.gears[0].c_max, 5000, 0);
    assert_close(p.gears[0].lag, 0.015, 0);

    json = edited("name", NULL, NULL);
    parse_ok(json, &p);
    free(json);
    assert_string_equal(p.name, "plant");
}

/* The reference drive carries exactly motor_reference()'s motor. */
static void test_reference_motor(void **state)
{
    plant_t p;
    motor_params_t m;
    (void)state;

    assert_int_equal(plant_reference(&p), 0);
    motor_reference(&m);
    assert_true(p.has_motor);
    assert_close(p.motor.U, m.U, 0);
    assert_close(p.motor.f0, m.f0, 0);
    assert_int_equal(p.motor.p, m.p);
    assert_close(p.motor.R1, m.R1, 0);
    assert_close(p.motor.R2, m.R2, 0);
    assert_close(p.motor.L1, m.L1, 0);
    assert_close(p.motor.L2, m.L2, 0);
    assert_close(p.motor.M, m.M, 0);
    assert_int_equal(motor_check(&p.motor), 0);
}

/* ---- round trips ----------------------------------------------------------- */

static void test_round_trip_reference(void **state)
{
    plant_t p;
    char *json;
    (void)state;

    assert_int_equal(fixture_plant(&p), 0);
    assert_round_trip(&p);
    json = plant_to_json(&p);
    assert_non_null(json);
    assert_non_null(strstr(json, "\"J_E\""));
    /* elements are written with J_E; only the sections have diameters */
    assert_non_null(strstr(json, "\"sections\""));
    assert_true(strstr(json, "outer_diameter") > strstr(json, "\"sections\""));
    assert_non_null(strstr(json, "\"lag_s\""));
    assert_null(strstr(json, "\"pole_pairs\"")); /* no motor, no "motor" object */
    free(json);

    /* with a motor: the fixture's and the compiled-in reference drive's */
    json = edited("motor", motor_json, NULL);
    parse_ok(json, &p);
    free(json);
    assert_true(p.has_motor);
    assert_round_trip(&p);
    json = plant_to_json(&p);
    assert_non_null(json);
    assert_non_null(strstr(json, "\"pole_pairs\":\t2"));
    free(json);
    assert_int_equal(plant_reference(&p), 0);
    assert_true(p.has_motor);
    assert_round_trip(&p);
}

/* Numbers that defeat 15-digit printing (cJSON 1.7.15 prints 0.1 + 0.2 as 0.3),
 * extremes, -0, and the "unset" zeros (K0 of a rigid housing, fem_elements). */
static void test_round_trip_awkward(void **state)
{
    plant_t p;
    (void)state;

    assert_int_equal(fixture_plant(&p), 0);
    p.elements[0].length = 0.1 + 0.2;
    p.elements[1].length = 1.0 / 3;
    p.elements[1].J_I = 5e-324;
    p.elements[3].G = 1.7976931348623157e308;
    p.elements[3].tau = -0.0;
    p.elements[5].fem_elements = 7;
    p.elements[2].hub_inertia[1] = 2.0 / 3;
    p.gears[0].support = HOUSING_RIGID;
    p.gears[0].K0 = 0;
    p.gears[0].damping = 4999.999999999999;
    p.mesh_size = 0.007;
    assert_int_equal(plant_validate(&p, NULL), 0);
    assert_round_trip(&p);

    /* a motor with awkward numbers; U = 0 and R1 = 0 are allowed */
    assert_int_equal(plant_reference(&p), 0);
    p.motor.U = 0;
    p.motor.R1 = 0;
    p.motor.f0 = 0.1 + 0.2;
    p.motor.R2 = 5e-324;
    p.motor.M = 1.0 / 3;
    p.motor.L1 = p.motor.M;
    p.motor.L2 = 2.0 / 3;
    p.motor.p = INT32_MAX;
    assert_int_equal(plant_validate(&p, NULL), 0);
    assert_round_trip(&p);

    parse_small(&p);
    assert_round_trip(&p);
}

/* ---- shaft sections -------------------------------------------------------- */

static void test_diameters(void **state)
{
    plant_t p;
    char *json;
    (void)state;

    json = edited("elements/5/outer_diameter", "0.1", NULL);
    parse_ok(json, &p);
    free(json);
    assert_close(p.elements[5].J_E, PI * 1e-4 / 32, 1e-20);
    assert_close(p.elements[5].J_E, 9.8174770424681e-06, 1e-18);

    json = edited("elements/5/outer_diameter", "0.1", "elements/5/inner_diameter", "0.06", NULL);
    parse_ok(json, &p);
    free(json);
    assert_close(p.elements[5].J_E, PI * (1e-4 - 1.296e-5) / 32, 1e-20);

    json = edited("elements/5/outer_diameter", NULL, "elements/5/J_E", "2.5e-6", NULL);
    parse_ok(json, &p);
    free(json);
    assert_close(p.elements[5].J_E, 2.5e-6, 0);

    EXPECT("elements[5]: give either \"J_E\" or \"outer_diameter\", not both", "elements/5/J_E",
           "1e-6");
    EXPECT("elements[5].J_E: required (or \"outer_diameter\")", "elements/5/outer_diameter", NULL);
    EXPECT("elements[5].inner_diameter: must be < outer_diameter = 0.05, got 0.05",
           "elements/5/inner_diameter", "0.05");
    EXPECT("elements[5].inner_diameter: must be >= 0, got -0.01", "elements/5/inner_diameter",
           "-0.01");
    EXPECT("elements[5].inner_diameter: requires \"outer_diameter\"", "elements/5/outer_diameter",
           NULL, "elements/5/J_E", "1e-6", "elements/5/inner_diameter", "0.01");
    EXPECT("elements[5].outer_diameter: must be > 0, got 0", "elements/5/outer_diameter", "0");
    EXPECT("elements[5].J_E: must be > 0, got -1", "elements/5/outer_diameter", NULL,
           "elements/5/J_E", "-1");
}

/* ---- the motor ------------------------------------------------------------- */

static void test_motor_rules(void **state)
{
    static const char *const keys[] = {"U", "f0", "pole_pairs", "R1", "R2", "L1", "L2", "M"};
    char ptr[32], msg[64];
    plant_t p;
    char *json;
    (void)state;

    json = edited("motor", motor_json, NULL);
    parse_ok(json, &p);
    free(json);
    assert_true(p.has_motor);
    assert_close(p.motor.U, 565.685424949238, 0);
    assert_close(p.motor.f0, 50, 0);
    assert_int_equal(p.motor.p, 2);
    assert_close(p.motor.R1, 0.6, 0);
    assert_close(p.motor.R2, 0.44, 0);
    assert_close(p.motor.L1, 0.126, 0);
    assert_close(p.motor.L2, 0.128, 0);
    assert_close(p.motor.M, 0.122, 0);

    /* every key is required */
    for (size_t k = 0; k < sizeof keys / sizeof keys[0]; k++) {
        snprintf(ptr, sizeof ptr, "motor/%s", keys[k]);
        snprintf(msg, sizeof msg, "motor.%s: required", keys[k]);
        EXPECT(msg, "motor", motor_json, ptr, NULL);
    }
    EXPECT("motor: unknown key \"X\"", "motor", motor_json, "motor/X", "1");
    EXPECT("motor: unknown key \"p\"", "motor", motor_json, "motor/p", "2");
    EXPECT("motor: must be an object, got array", "motor", "[565.7, 50]");
    EXPECT("motor.U: required", "motor", "{}");
    EXPECT("motor.f0: must be a number, got string", "motor", motor_json, "motor/f0", "'50'");

    /* the table's ranges */
    EXPECT("motor.U: must be >= 0, got -1", "motor", motor_json, "motor/U", "-1");
    EXPECT("motor.U: must be finite, got inf", "motor", motor_json, "motor/U", "1e999");
    EXPECT("motor.f0: must be > 0, got 0", "motor", motor_json, "motor/f0", "0");
    EXPECT("motor.pole_pairs: must be >= 1, got 0", "motor", motor_json, "motor/pole_pairs", "0");
    EXPECT("motor.pole_pairs: must be an integer, got 1.5", "motor", motor_json,
           "motor/pole_pairs", "1.5");
    EXPECT("motor.R1: must be >= 0, got -0.1", "motor", motor_json, "motor/R1", "-0.1");
    EXPECT("motor.R2: must be > 0, got -1", "motor", motor_json, "motor/R2", "-1");
    EXPECT("motor.R2: must be > 0, got 0", "motor", motor_json, "motor/R2", "0");
    EXPECT("motor.L1: must be > 0, got 0", "motor", motor_json, "motor/L1", "0");
    EXPECT("motor.L2: must be > 0, got -0.1", "motor", motor_json, "motor/L2", "-0.1");
    EXPECT("motor.M: must be > 0, got 0", "motor", motor_json, "motor/M", "0");

    /* the rules motor_check adds */
    EXPECT("motor: L1 must be >= M (leakage L1 - M >= 0), got L1 = 0.12, M = 0.122", "motor",
           motor_json, "motor/L1", "0.12");
    EXPECT("motor: L2 must be >= M (leakage L2 - M >= 0), got L2 = 0.1, M = 0.122", "motor",
           motor_json, "motor/L2", "0.1");
    EXPECT("motor: needs some leakage (L1 > M or L2 > M; the inductance matrix is singular), "
           "got L1 - M = 0, L2 - M = 0",
           "motor", motor_json, "motor/L1", "0.122", "motor/L2", "0.122");

    /* one leakage suffices */
    json = edited("motor", motor_json, "motor/L1", "0.122", NULL);
    parse_ok(json, &p);
    free(json);
    assert_int_equal(motor_check(&p.motor), 0);
}

/* plant_validate and motor_check accept and reject the same motors. */
static void test_motor_in_code(void **state)
{
    plant_t ref, p;
    (void)state;

    assert_int_equal(plant_reference(&ref), 0);
    p = ref;
    p.motor.L1 = NAN;
    expect_invalid(&p, "motor.L1: must be finite, got nan");
    assert_int_equal(motor_check(&p.motor), TD_EINVAL);
    p = ref;
    p.motor.p = 0;
    expect_invalid(&p, "motor.pole_pairs: must be >= 1, got 0");
    assert_int_equal(motor_check(&p.motor), TD_EINVAL);
    p = ref;
    p.motor.f0 = -50;
    expect_invalid(&p, "motor.f0: must be > 0, got -50");
    assert_int_equal(motor_check(&p.motor), TD_EINVAL);
    p = ref;
    p.motor.U = -1;
    expect_invalid(&p, "motor.U: must be >= 0, got -1");
    assert_int_equal(motor_check(&p.motor), TD_EINVAL);
    p = ref;
    p.motor.R1 = -0.5;
    expect_invalid(&p, "motor.R1: must be >= 0, got -0.5");
    assert_int_equal(motor_check(&p.motor), TD_EINVAL);
    p = ref;
    p.motor.R2 = 0;
    expect_invalid(&p, "motor.R2: must be > 0, got 0");
    assert_int_equal(motor_check(&p.motor), TD_EINVAL);
    p = ref;
    p.motor.M = INFINITY;
    expect_invalid(&p, "motor.M: must be finite, got inf");
    assert_int_equal(motor_check(&p.motor), TD_EINVAL);
    p = ref;
    p.motor.L2 = 0.1;
    expect_invalid(&p, "motor: L2 must be >= M (leakage L2 - M >= 0), got L2 = 0.1, M = 0.122474");
    assert_int_equal(motor_check(&p.motor), TD_EINVAL);
    p = ref;
    p.motor.L1 = p.motor.L2 = p.motor.M = 0.5;
    expect_invalid(&p, "motor: needs some leakage (L1 > M or L2 > M; the inductance matrix is "
                       "singular), got L1 - M = 0, L2 - M = 0");
    assert_int_equal(motor_check(&p.motor), TD_EINVAL);

    /* the leakage threshold is motor_check's own: just below it and above it */
    p = ref;
    p.motor.L1 = p.motor.M;
    p.motor.L2 = p.motor.M * (1 + 1e-14);
    assert_int_equal(plant_validate(&p, NULL), TD_EINVAL);
    assert_int_equal(motor_check(&p.motor), TD_EINVAL);
    p.motor.L2 = p.motor.M * (1 + 1e-9);
    assert_int_equal(plant_validate(&p, NULL), 0);
    assert_int_equal(motor_check(&p.motor), 0);

    /* without has_motor the motor fields are not looked at */
    p = ref;
    p.has_motor = false;
    p.motor.R2 = -1;
    assert_int_equal(plant_validate(&p, NULL), 0);
}

/* ---- one rule each --------------------------------------------------------- */

static void test_missing_field(void **state)
{
    (void)state;
    EXPECT("elements[5].G: required", "elements/5/G", NULL);
    EXPECT("elements[2].name: required", "elements/2/name", NULL);
    EXPECT("elements[2].stiffness: required", "elements/2/stiffness", NULL);
    EXPECT("bodies[0].inertia: required", "bodies/0/inertia", NULL);
    EXPECT("gears[0].housing_inertia: required", "gears/0/housing_inertia", NULL);
    EXPECT("gears[0].housing: required", "gears/0/housing", NULL);
    EXPECT("gears[0].housing.support: required", "gears/0/housing/support", NULL);
    EXPECT("gears[0].housing.K0: required when support is \"elastic\"", "gears/0/housing/K0", NULL);
    EXPECT("elements: required", "elements", NULL);
    EXPECT("tool: required", "tool", NULL);
}

static void test_wrong_type(void **state)
{
    (void)state;
    EXPECT("elements[0].G: must be a number, got string", "elements/0/G", "'80e9'");
    EXPECT("elements[0].motor: must be true or false, got number", "elements/0/motor", "1");
    EXPECT("elements[0].name: must be a string, got null", "elements/0/name", "null");
    EXPECT("elements[0].type: must be \"shaft\" or \"coupling\", got \"gear\"", "elements/0/type",
           "'gear'");
    EXPECT("elements[2].hub_inertia: must be an array of 2 numbers, got 3 entries",
           "elements/2/hub_inertia", "[1, 2, 3]");
    EXPECT("elements[2].hub_inertia[1]: must be >= 0, got -0.1", "elements/2/hub_inertia",
           "[0.1, -0.1]");
    EXPECT("elements[3]: must be an object, got array", "elements/3", "[]");
    EXPECT("elements: must be an array, got object", "elements", "{}");
    EXPECT("torque_meters: must be an object, got string", "torque_meters", "'x'");
    EXPECT("gears[0].housing.support: must be \"rigid\" or \"elastic\", got \"soft\"",
           "gears/0/housing/support", "'soft'");
    EXPECT("gears[0].housing.actuators: must be an integer, got string",
           "gears/0/housing/actuators", "'2'");
    expect_fail(dq("[1]"), TD_EINVAL, "plant: must be an object");
}

static void test_number_rules(void **state)
{
    (void)state;
    EXPECT("elements[3].length: must be > 0, got -0.2", "elements/3/length", "-0.2");
    EXPECT("elements[3].length: must be finite, got inf", "elements/3/length", "1e999");
    EXPECT("elements[2].length: must be >= 0, got -0.1", "elements/2/length", "-0.1");
    EXPECT("elements[0].tau: must be >= 0, got -1e-05", "elements/0/tau", "-1e-5");
    EXPECT("elements[0].fem_elements: must be >= 1, got 0", "elements/0/fem_elements", "0");
    EXPECT("mesh_size: must be > 0, got 0", "mesh_size", "0");
    EXPECT("bodies[0].inertia: must be > 0, got 0", "bodies/0/inertia", "0");
    EXPECT("gears[0].ratio_rR_rS: must be > 0, got -3", "gears/0/ratio_rR_rS", "-3");
    EXPECT("gears[0].housing.K0: must be > 0, got 0", "gears/0/housing/support", "'rigid'",
           "gears/0/housing/K0", "0");
    EXPECT("gears[0].housing.lag_s: must be > 0, got 0", "gears/0/housing/lag_s", "0");
    EXPECT("gears[0].housing.c_max: must be >= c_min = 100, got 50", "gears/0/housing/c_min", "100",
           "gears/0/housing/c_max", "50", "gears/0/housing/damping_Nspm", "70");
}

static void test_unknown_key(void **state)
{
    (void)state;
    EXPECT("elements[1]: unknown key \"lenght\"", "elements/1/lenght", "0.15");
    EXPECT("plant: unknown key \"comment\"", "comment", "'hello'");
    EXPECT("gears[0].housing: unknown key \"k0\"", "gears/0/housing/k0", "1");
    EXPECT("torque_meters: unknown key \"middle\"", "torque_meters/middle", "'sun_shaft'");
    EXPECT("elements[3].stiffness: not allowed for a shaft", "elements/3/stiffness", "1e4");
    EXPECT("elements[2].motor: not allowed for a coupling", "elements/2/motor", "false");
    EXPECT("elements[2].outer_diameter: not allowed for a coupling", "elements/2/outer_diameter",
           "0.1");
    /* keys compare case-sensitively */
    EXPECT("elements[0]: unknown key \"g\"", "elements/0/g", "1");
    expect_fail(dq("{'name': 'a', 'name': 'b'}"), TD_EINVAL, "plant: duplicate key \"name\"");
}

static void test_integer_rules(void **state)
{
    (void)state;
    EXPECT("gears[0].at: must be an integer, got 2.5", "gears/0/at", "2.5");
    EXPECT("bodies[0].at: must be an integer, got 9.5", "bodies/0/at", "9.5");
    EXPECT("bodies[0].at: out of range, got 1e+20", "bodies/0/at", "1e20");
    EXPECT("gears[0].housing.actuators: must be >= 1, got 0", "gears/0/housing/actuators", "0");
}

static void test_gear_position(void **state)
{
    (void)state;
    EXPECT("gears[0].at: must be an interior junction 1..9, got 14", "gears/0/at", "14");
    EXPECT("gears[0].at: must be an interior junction 1..9, got 0", "gears/0/at", "0");
    EXPECT("gears[0].at: must be an interior junction 1..9, got 10", "gears/0/at", "10");
    EXPECT("gears[1].at: duplicate junction 6 (also gears[0])", "gears/-",
           "{'at': 6, 'ratio_rR_rS': 2, 'housing_inertia': 1, 'housing': {'support': 'rigid'}}");
}

static void test_counts(void **state)
{
    cJSON *root = cJSON_Parse(fixture_json), *arr;
    char name[32];
    (void)state;

    EXPECT("elements: must have at least 1 element", "elements", "[]");
    assert_non_null(root);
    arr = cJSON_GetObjectItemCaseSensitive(root, "elements");
    for (int i = cJSON_GetArraySize(arr); i <= PLANT_MAX_ELEMENTS; i++) {
        cJSON *e = cJSON_Duplicate(cJSON_GetArrayItem(arr, 1), true);
        snprintf(name, sizeof name, "extra_%d", i);
        cJSON_ReplaceItemInObjectCaseSensitive(e, "name", cJSON_CreateString(name));
        cJSON_AddItemToArray(arr, e);
    }
    assert_int_equal(cJSON_GetArraySize(arr), PLANT_MAX_ELEMENTS + 1);
    expect_fail(cJSON_Print(root), TD_EINVAL, "elements: must have at most 64 elements, got 65");
    cJSON_Delete(root);

    EXPECT("gears: must have at most 4 gears, got 5", "gears", "[{}, {}, {}, {}, {}]");
}

static void test_names(void **state)
{
    char value[64];
    (void)state;

    EXPECT("elements[4].name: duplicate \"motor_shaft_de\" (also elements[1])", "elements/4/name",
           "'motor_shaft_de'");
    EXPECT("bodies[1].name: duplicate \"working_tool\" (also bodies[0])", "bodies/-",
           "{'name': 'working_tool', 'at': 9, 'inertia': 1}");
    EXPECT("elements[0].name: must not be empty", "elements/0/name", "''");
    snprintf(value, sizeof value, "'%048d'", 0);
    EXPECT("elements[0].name: must be at most 47 characters, got 48", "elements/0/name", value);
    snprintf(value, sizeof value, "'%047d'", 0);
    EXPECT("torque_meters.input: no element named \"torque_meter_1\"", "elements/3/name", value);
}

static void test_torque_meters(void **state)
{
    (void)state;
    EXPECT("torque_meters: required", "torque_meters", NULL);
    EXPECT("torque_meters.output: required", "torque_meters/output", NULL);
    EXPECT("torque_meters.input: no element named \"foo\"", "torque_meters/input", "'foo'");
    EXPECT("torque_meters.input: element \"coupling_1\" is a coupling; a torque meter must be on "
           "a shaft",
           "torque_meters/input", "'coupling_1'");
    EXPECT("torque_meters.input: element \"carrier_shaft\" (elements[6]) must lie before the "
           "first gear (junction 6)",
           "torque_meters/input", "'carrier_shaft'");
    EXPECT("torque_meters.output: element \"sun_shaft\" (elements[5]) must lie after the last "
           "gear (junction 6)",
           "torque_meters/output", "'sun_shaft'");
}

static void test_bodies_and_tool(void **state)
{
    (void)state;
    EXPECT("bodies[1].at: junction 6 is a gear stage; put the inertia in the gear's sun_inertia "
           "or carrier_inertia",
           "bodies/-", "{'name': 'b', 'at': 6, 'inertia': 1}");
    EXPECT("bodies[0].at: must be a junction 0..10, got 11", "bodies/0/at", "11");
    EXPECT("tool: no body named \"mill\"", "tool", "'mill'");
    EXPECT("tool: body \"working_tool\" at junction 3 must lie after the last gear (junction 6)",
           "bodies/0/at", "3");
    EXPECT("elements: no element has \"motor\": true", "elements/0/motor", "false");
}

static void test_damping_limits(void **state)
{
    (void)state;
    EXPECT("gears[0].housing.damping_Nspm: must be in [c_min, c_max] = [0, 5000], got 9000",
           "gears/0/housing/damping_Nspm", "9000");
    EXPECT("gears[0].housing.damping_Nspm: must be in [c_min, c_max] = [100, 5000], got 50",
           "gears/0/housing/c_min", "100", "gears/0/housing/damping_Nspm", "50");
}

static void test_malformed(void **state)
{
    plant_t p;
    (void)state;

    expect_fail(dq("{'name': }"), TD_EPARSE, "plant: malformed JSON near byte 9");
    expect_fail(dq("{} x"), TD_EPARSE, "plant: malformed JSON near byte 3");
    expect_fail(dq(""), TD_EPARSE, "plant: malformed JSON near byte 0");
    assert_int_equal(plant_parse(NULL, &p, NULL), TD_EINVAL);
}

/* A plant built in code gets the loader's messages. */
static void test_validate_in_code(void **state)
{
    plant_t ref, p;
    (void)state;

    assert_int_equal(fixture_plant(&ref), 0);
    p = ref;
    p.elements[3].length = -0.2;
    expect_invalid(&p, "elements[3].length: must be > 0, got -0.2");
    p = ref;
    p.elements[2].G = 8e10;
    expect_invalid(&p, "elements[2].G: not allowed for a coupling");
    p = ref;
    p.elements[3].hub_inertia[0] = 1;
    expect_invalid(&p, "elements[3].hub_inertia: not allowed for a shaft");
    p = ref;
    p.elements[1].tau = NAN;
    expect_invalid(&p, "elements[1].tau: must be finite, got nan");
    p = ref;
    p.n_elements = 0;
    expect_invalid(&p, "elements: must have at least 1 element");
    p = ref;
    p.n_gears = 5;
    expect_invalid(&p, "gears: must have at most 4 gears, got 5");
    p = ref;
    p.elements[7].fem_elements = -1;
    expect_invalid(&p, "elements[7].fem_elements: must be >= 1, got -1");
    p = ref;
    memset(p.elements[4].name, 'x', PLANT_NAME_MAX);
    expect_invalid(&p, "elements[4].name: must be at most 47 characters");
    p = ref;
    p.gears[0].K0 = 0;
    expect_invalid(&p, "gears[0].housing.K0: required when support is \"elastic\"");
    p = ref;
    p.tm_output = 10;
    expect_invalid(&p, "torque_meters.output: must be an element index 0..9, got 10");
    p = ref;
    p.tool = 1;
    expect_invalid(&p, "tool: must be a body index 0..0, got 1");
    p = ref;
    p.n_bodies = 0;
    expect_invalid(&p, "tool: the plant has no bodies");
    p = ref;
    p.elements[5].kind = (plant_elem_kind_t)7;
    expect_invalid(&p, "elements[5].type: must be \"shaft\" or \"coupling\"");
}

/* ---- rigid-body quantities ------------------------------------------------- */

static void test_speed_ratio(void **state)
{
    plant_t p;
    (void)state;

    parse_small(&p);
    assert_close(plant_speed_ratio(&p, 0), 1, 0);
    assert_close(plant_speed_ratio(&p, 1), 1, 0);
    assert_close(plant_speed_ratio(&p, 2), 0.25, 0); /* carrier side of the gear */
    assert_close(plant_speed_ratio(&p, 3), 0.25, 0);

    assert_int_equal(fixture_plant(&p), 0); /* kappa = 4.25 at junction 6 */
    assert_close(plant_speed_ratio(&p, 5), 1, 0);
    assert_close(plant_speed_ratio(&p, 6), 1 / 4.25, 1e-15);
    assert_close(plant_speed_ratio(&p, 10), 1 / 4.25, 1e-15);

    /* two stages multiply: kappa 4.25 at junction 6, then 3 at junction 8 */
    p.gears[1] = p.gears[0];
    p.gears[1].at = 8;
    p.gears[1].r_rs = 2;
    p.n_gears = 2;
    p.tm_output = 9;
    p.sections[1].element = 9; /* the output meter's section moves with it */
    assert_int_equal(plant_validate(&p, NULL), 0);
    assert_close(plant_speed_ratio(&p, 7), 1 / 4.25, 1e-15);
    assert_close(plant_speed_ratio(&p, 8), 1 / 12.75, 1e-15);
    assert_close(plant_speed_ratio(&p, 10), 1 / 12.75, 1e-15);
    assert_int_equal(plant_gear_at(&p, 8), 1);
}

static void test_reduced_inertia(void **state)
{
    plant_t p;
    (void)state;

    parse_small(&p);
    /* 1 + (0.5 + 0.25) + 0.1 (sun, ratio 1) + 0.8/16 + 2/16 + 16/16; the
     * housing (5) does not move in rigid-body motion */
    assert_close(plant_reduced_inertia(&p), 3.025, 1e-12);

    p.gears[0].r_rs = 1; /* kappa 2: 1 + 0.75 + 0.1 + 0.8/4 + 2/4 + 16/4 */
    assert_close(plant_reduced_inertia(&p), 6.55, 1e-12);
}

static void test_geometry(void **state)
{
    plant_t p;
    double D = 0.075;
    (void)state;

    assert_int_equal(fixture_plant(&p), 0);
    assert_close(plant_junction_x(&p, 0), 0, 0);
    assert_close(plant_junction_x(&p, 3), 0.62, 1e-12);
    assert_close(plant_junction_x(&p, 10), 2.35, 1e-12);
    assert_close(p.elements[0].J_E, PI * D * D * D * D / 32, 1e-20);
    assert_close(plant_elem_rho_j(&p.elements[0]), 7850 * (PI * D * D * D * D / 32 + 1.70e-4),
                 1e-12);
    assert_close(plant_elem_rho_j(&p.elements[2]), 0, 0);
}

/* ---- files ----------------------------------------------------------------- */

static void test_load(void **state)
{
    plant_t p, ref;
    plant_error_t err;
    char path[] = "/tmp/test_plant_XXXXXX";
    int fd = mkstemp(path);
    FILE *f;
    (void)state;

    assert_int_equal(plant_load("/nonexistent/plant.json", &p, &err), TD_EIO);
    assert_string_equal(err.message,
                        "/nonexistent/plant.json: cannot read: No such file or directory");
    assert_int_equal(plant_load("/", &p, &err), TD_EIO);
    assert_string_equal(err.message, "/: cannot read: Is a directory");

    assert_true(fd >= 0);
    f = fdopen(fd, "w");
    assert_non_null(f);
    fputs(fixture_json, f);
    fclose(f);
    assert_int_equal(plant_load(path, &p, &err), 0);
    assert_int_equal(fixture_plant(&ref), 0);
    assert_memory_equal(&p, &ref, sizeof p);

    f = fopen(path, "w");
    assert_non_null(f);
    fputs("{\"elements\": [", f);
    fclose(f);
    assert_int_equal(plant_load(path, &p, &err), TD_EPARSE);
    assert_string_equal(err.message, "plant: malformed JSON near byte 14");
    unlink(path);
}

/* ---- fatigue: materials and sections ---------------------------------------- */

#define STEEL                                                                                      \
    "{'name': 'steel', 'ultimate_strength_Pa': 1e9, 'fatigue_strength_coefficient_Pa': 1.3e9,"    \
    " 'fatigue_strength_exponent': -0.1, 'endurance_limit_Pa': 3e8}"

/* Without "materials" and "sections": the built-in steel, and one section at
 * each torque-meter with the meter's diameter (from J_E = pi d^4 / 32). */
static void test_fatigue_defaults(void **state)
{
    plant_t p;
    char *json;
    (void)state;

    assert_int_equal(fixture_plant(&p), 0);
    assert_int_equal(p.n_materials, 1);
    assert_string_equal(p.materials[0].name, "42CrMo4+QT");
    assert_close(p.materials[0].S_u, 900e6, 0);
    assert_close(p.materials[0].sigma_f, 1245e6, 0);
    assert_close(p.materials[0].b, -0.1082, 0);
    assert_close(p.materials[0].S_e, 259e6, 0);
    assert_int_equal(p.materials[0].below, PLANT_BELOW_HAIBACH);
    assert_int_equal(p.n_sections, 2);
    assert_string_equal(p.sections[0].name, "shaft_in");
    assert_int_equal(p.sections[0].element, 3);
    assert_int_equal(p.sections[0].torque, PLANT_TORQUE_IN);
    assert_close(p.sections[0].d_o, 0.050, 1e-15);
    assert_close(p.sections[0].d_i, 0, 0);
    assert_close(p.sections[0].Kt, 1, 0);
    assert_int_equal(p.sections[0].material, 0);
    assert_string_equal(p.sections[1].name, "shaft_out");
    assert_int_equal(p.sections[1].element, 7);
    assert_int_equal(p.sections[1].torque, PLANT_TORQUE_OUT);
    assert_close(p.sections[1].d_o, 0.080, 1e-15);
    assert_round_trip(&p);

    /* a huge J_E (stiffness only) still gives a finite diameter: 32 J_E / pi would overflow */
    json = edited("elements/3/outer_diameter", NULL, "elements/3/J_E", "1e307", NULL);
    parse_ok(json, &p);
    free(json);
    assert_close(p.sections[0].d_o / (pow(32 / M_PI, 0.25) * pow(1e307, 0.25)), 1, 1e-14);

    /* the reference drive: its meters are 55 and 70 mm */
    assert_int_equal(plant_reference(&p), 0);
    assert_int_equal(p.n_sections, 2);
    assert_close(p.sections[0].d_o, 0.055, 1e-15);
    assert_close(p.sections[1].d_o, 0.070, 1e-15);
}

static void test_fatigue_sections(void **state)
{
    plant_t p;
    char *json;
    (void)state;

    json = edited("materials",
                  "[" STEEL ", {'name': 'soft', 'ultimate_strength_Pa': 5e8,"
                  " 'fatigue_strength_coefficient_Pa': 9e8, 'fatigue_strength_exponent': -0.09,"
                  " 'endurance_limit_Pa': 2e8, 'below_endurance_limit': 'cutoff'}]",
                  "sections",
                  "[{'name': 'sun_groove', 'element': 'sun_shaft', 'Kt': 2.1,"
                  "  'inner_diameter': 0.02},"
                  " {'name': 'meter_2', 'torque': 'shaft_out', 'outer_diameter': 0.07,"
                  "  'material': 'soft'},"
                  " {'name': 'tool_end', 'element': 'tool_shaft', 'torque': 'shaft_out'}]",
                  NULL);
    parse_ok(json, &p);
    free(json);
    assert_int_equal(p.n_materials, 2);
    assert_int_equal(p.materials[0].below, PLANT_BELOW_HAIBACH);
    assert_int_equal(p.materials[1].below, PLANT_BELOW_CUTOFF);
    assert_close(p.materials[1].S_e, 2e8, 0);
    assert_int_equal(p.n_sections, 3);
    /* hollow: d_o from the element's J_E with the bore, pi (d_o^4 - d_i^4) / 32 = J_E */
    assert_int_equal(p.sections[0].element, 5);
    assert_int_equal(p.sections[0].torque, PLANT_TORQUE_IN); /* before the gear */
    assert_close(p.sections[0].d_o, pow(pow(0.05, 4) + pow(0.02, 4), 0.25), 1e-15);
    assert_close(p.sections[0].d_i, 0.02, 0);
    assert_close(p.sections[0].Kt, 2.1, 0);
    assert_int_equal(p.sections[0].material, 0);
    assert_int_equal(p.sections[1].element, 7); /* the output meter's element */
    assert_close(p.sections[1].d_o, 0.07, 0);
    assert_int_equal(p.sections[1].material, 1);
    assert_int_equal(p.sections[2].element, 9);
    assert_int_equal(p.sections[2].torque, PLANT_TORQUE_OUT);
    assert_round_trip(&p);
    json = plant_to_json(&p);
    assert_non_null(strstr(json, "\"below_endurance_limit\":\t\"cutoff\""));
    assert_non_null(strstr(json, "\"material\":\t\"soft\""));
    free(json);

    /* no sections at all: fatigue off */
    json = edited("sections", "[]", NULL);
    parse_ok(json, &p);
    free(json);
    assert_int_equal(p.n_sections, 0);
    assert_int_equal(p.n_materials, 1);
    assert_round_trip(&p);
}

static void test_fatigue_rules(void **state)
{
    cJSON *root, *arr;
    (void)state;

    EXPECT("materials: must have at least 1 material", "materials", "[]");
    EXPECT("materials: must be an array, got object", "materials", "{}");
    EXPECT("materials[0].ultimate_strength_Pa: required", "materials", "[" STEEL "]",
           "materials/0/ultimate_strength_Pa", NULL);
    EXPECT("materials[0].name: required", "materials", "[" STEEL "]", "materials/0/name", NULL);
    EXPECT("materials[0].endurance_limit_Pa: must be > 0, got -1", "materials", "[" STEEL "]",
           "materials/0/endurance_limit_Pa", "-1");
    EXPECT("materials[0].fatigue_strength_exponent: must be in (-1, 0), got 0.1", "materials",
           "[" STEEL "]", "materials/0/fatigue_strength_exponent", "0.1");
    EXPECT("materials[0].fatigue_strength_exponent: must be in (-1, 0), got -1", "materials",
           "[" STEEL "]", "materials/0/fatigue_strength_exponent", "-1");
    EXPECT("materials[0].endurance_limit_Pa: must be < fatigue_strength_coefficient_Pa = 1.3e+09, "
           "got 1.4e+09",
           "materials", "[" STEEL "]", "materials/0/endurance_limit_Pa", "1.4e9");
    EXPECT("materials[0].endurance_limit_Pa: must be < ultimate_strength_Pa = 1e+09, got 1e+09",
           "materials", "[" STEEL "]", "materials/0/endurance_limit_Pa", "1e9");
    EXPECT("materials[0].below_endurance_limit: must be \"haibach\", \"cutoff\" or \"basquin\", "
           "got \"none\"",
           "materials", "[" STEEL "]", "materials/0/below_endurance_limit", "'none'");
    EXPECT("materials[0]: unknown key \"Su\"", "materials", "[" STEEL "]", "materials/0/Su", "1");
    EXPECT("materials[1].name: duplicate \"steel\" (also materials[0])", "materials",
           "[" STEEL ", " STEEL "]");

    EXPECT("sections: must be an array, got number", "sections", "1");
    EXPECT("sections[0].element: required (or \"torque\")", "sections", "[{'name': 'x'}]");
    EXPECT("sections[0].name: required", "sections", "[{'torque': 'shaft_in'}]");
    EXPECT("sections[0]: unknown key \"kt\"", "sections",
           "[{'name': 'x', 'torque': 'shaft_in', 'kt': 2}]");
    EXPECT("sections[0].element: no element named \"foo\"", "sections",
           "[{'name': 'x', 'element': 'foo'}]");
    EXPECT("sections[0].element: \"coupling_2\" is a coupling; a section must be on a shaft",
           "sections", "[{'name': 'x', 'element': 'coupling_2'}]");
    EXPECT("sections[0].torque: must be \"shaft_in\" or \"shaft_out\", got \"middle\"", "sections",
           "[{'name': 'x', 'torque': 'middle'}]");
    EXPECT("sections[0].torque: \"shaft_in\" sees the torque of elements before the first gear, "
           "\"shaft_out\" after the last; element \"carrier_shaft\" (elements[6]) is after the "
           "last",
           "sections", "[{'name': 'x', 'element': 'carrier_shaft', 'torque': 'shaft_in'}]");
    EXPECT("sections[0].Kt: must be >= 1, got 0.9", "sections",
           "[{'name': 'x', 'torque': 'shaft_in', 'Kt': 0.9}]");
    EXPECT("sections[0].outer_diameter: must be > 0, got 0", "sections",
           "[{'name': 'x', 'torque': 'shaft_in', 'outer_diameter': 0}]");
    EXPECT("sections[0].inner_diameter: must be < outer_diameter = 0.05, got 0.06", "sections",
           "[{'name': 'x', 'torque': 'shaft_in', 'outer_diameter': 0.05, 'inner_diameter': 0.06}]");
    EXPECT("sections[0].material: no material named \"steel\"", "sections",
           "[{'name': 'x', 'torque': 'shaft_in', 'material': 'steel'}]");
    EXPECT("sections[1].name: duplicate \"x\" (also sections[0])", "sections",
           "[{'name': 'x', 'torque': 'shaft_in'}, {'name': 'x', 'torque': 'shaft_out'}]");
    EXPECT("sections[0].element: \"torque_meter_2\" lies between two gears, where no "
           "torque-meter sees its torque",
           "gears/-",
           "{'at': 8, 'ratio_rR_rS': 2, 'housing_inertia': 1, 'housing': {'support': 'rigid'}}",
           "torque_meters/output", "'tool_shaft'", "sections",
           "[{'name': 'x', 'element': 'torque_meter_2'}]");

    root = cJSON_Parse(fixture_json);
    assert_non_null(root);
    arr = cJSON_AddArrayToObject(root, "sections");
    for (int i = 0; i <= PLANT_MAX_SECTIONS; i++) {
        char text[64];
        snprintf(text, sizeof text, "{\"name\": \"s%d\", \"torque\": \"shaft_in\"}", i);
        cJSON_AddItemToArray(arr, cJSON_Parse(text));
    }
    expect_fail(cJSON_Print(root), TD_EINVAL, "sections: must have at most 16 sections, got 17");
    cJSON_Delete(root);
}

static void test_fatigue_in_code(void **state)
{
    plant_t ref, p;
    (void)state;

    assert_int_equal(fixture_plant(&ref), 0);
    p = ref;
    p.n_materials = 0;
    expect_invalid(&p, "materials: must have at least 1 material");
    p = ref;
    p.sections[0].material = 3;
    expect_invalid(&p, "sections[0].material: must be a material index 0..0, got 3");
    p = ref;
    p.sections[1].element = 8;
    expect_invalid(&p, "sections[1].element: \"coupling_3\" is a coupling; a section must be on a "
                       "shaft");
    p = ref;
    p.sections[1].element = 10;
    expect_invalid(&p, "sections[1].element: must be an element index 0..9, got 10");
    p = ref;
    p.sections[0].d_i = 0.05;
    expect_invalid(&p, "sections[0].inner_diameter: must be < outer_diameter = 0.05, got 0.05");
    p = ref;
    p.sections[0].Kt = NAN;
    expect_invalid(&p, "sections[0].Kt: must be finite, got nan");
    p = ref;
    p.sections[0].torque = (plant_torque_t)2;
    expect_invalid(&p, "sections[0].torque: must be \"shaft_in\" or \"shaft_out\"");
    p = ref;
    p.materials[0].below = (plant_below_t)3;
    expect_invalid(&p, "materials[0].below_endurance_limit: must be \"haibach\", \"cutoff\" or "
                       "\"basquin\"");
    p = ref;
    p.materials[0].b = -0.0;
    expect_invalid(&p, "materials[0].fatigue_strength_exponent: must be in (-1, 0), got -0");
    p = ref;
    p.n_sections = PLANT_MAX_SECTIONS + 1;
    expect_invalid(&p, "sections: must have at most 16 sections, got 17");
    /* a second gear at junction 8 puts torque_meter_2 between two gears */
    p = ref;
    p.gears[1] = p.gears[0];
    p.gears[1].at = 8;
    p.n_gears = 2;
    p.tm_output = 9;
    expect_invalid(&p, "sections[1].torque: \"shaft_in\" sees the torque of elements before the "
                       "first gear, \"shaft_out\" after the last; element \"torque_meter_2\" "
                       "(elements[7]) is between two gears");
    p.sections[1].element = 9;
    assert_int_equal(plant_validate(&p, NULL), 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_reference),
        cmocka_unit_test(test_reference_motor),
        cmocka_unit_test(test_defaults),
        cmocka_unit_test(test_round_trip_reference),
        cmocka_unit_test(test_round_trip_awkward),
        cmocka_unit_test(test_diameters),
        cmocka_unit_test(test_motor_rules),
        cmocka_unit_test(test_motor_in_code),
        cmocka_unit_test(test_missing_field),
        cmocka_unit_test(test_wrong_type),
        cmocka_unit_test(test_number_rules),
        cmocka_unit_test(test_unknown_key),
        cmocka_unit_test(test_integer_rules),
        cmocka_unit_test(test_gear_position),
        cmocka_unit_test(test_counts),
        cmocka_unit_test(test_names),
        cmocka_unit_test(test_torque_meters),
        cmocka_unit_test(test_bodies_and_tool),
        cmocka_unit_test(test_damping_limits),
        cmocka_unit_test(test_malformed),
        cmocka_unit_test(test_validate_in_code),
        cmocka_unit_test(test_speed_ratio),
        cmocka_unit_test(test_reduced_inertia),
        cmocka_unit_test(test_geometry),
        cmocka_unit_test(test_load),
        cmocka_unit_test(test_fatigue_defaults),
        cmocka_unit_test(test_fatigue_sections),
        cmocka_unit_test(test_fatigue_rules),
        cmocka_unit_test(test_fatigue_in_code),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
