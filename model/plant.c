/* Plant files: JSON text <-> plant_t, and the rigid-body quantities of a plant.
 * One schema table per JSON object drives the parser, the validator and the
 * writer, so the three agree on every key, rule and default (docs/plant-format.md). */
#include "plant.h"

#include <cjson/cJSON.h>
#include <errno.h>
#include <limits.h>
#include <locale.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

extern const char plant_reference_json[]; /* build/gen, from plants/pulverizer.json */

#define PI       3.14159265358979323846
#define LEN(a)   (sizeof(a) / sizeof((a)[0]))
#define FILE_MAX ((size_t)1 << 20) /* largest plant file plant_load reads, bytes */

/* ---- schema ---------------------------------------------------------------- */

typedef enum { T_NUM, T_INT, T_BOOL, T_PAIR } ftype_t; /* T_PAIR: double[2] */
typedef enum { R_ANY, R_GT0, R_GE0, R_GE1 } rule_t;    /* every number also finite */
typedef enum {
    OPT,   /* optional, default def */
    REQ,   /* required */
    UNSET, /* optional; 0 in the struct means absent, so 0 is never written */
    CODE,  /* read by hand-written code, validated and written from the table */
} need_t;

typedef struct {
    const char *key;
    ftype_t type;
    size_t off; /* offset in the struct the object fills */
    rule_t rule;
    need_t need;
    double def;
} field_t;

typedef struct {
    const char *what; /* "shaft": "... not allowed for a shaft" */
    const field_t *fields;
    size_t n_fields;
    const char *const *extra; /* further allowed keys, handled by code; NULL-ended */
} schema_t;

#define EL(f) offsetof(plant_element_t, f)
#define BO(f) offsetof(plant_body_t, f)
#define GE(f) offsetof(plant_gear_t, f)
#define MO(f) offsetof(motor_params_t, f)
#define MA(f) offsetof(plant_material_t, f)
#define SE(f) offsetof(plant_section_t, f)

static const field_t top_fields[] = {
    {"mesh_size", T_NUM, offsetof(plant_t, mesh_size), R_GT0, OPT, 0.01},
};
static const field_t shaft_fields[] = {
    {"length", T_NUM, EL(length), R_GT0, REQ, 0},
    {"G", T_NUM, EL(G), R_GT0, REQ, 0},
    {"density", T_NUM, EL(density), R_GT0, REQ, 0},
    {"J_E", T_NUM, EL(J_E), R_GT0, CODE, 0}, /* or from the diameters */
    {"J_I", T_NUM, EL(J_I), R_GE0, OPT, 0},
    {"tau", T_NUM, EL(tau), R_GE0, OPT, 0},
    {"motor", T_BOOL, EL(motor), R_ANY, OPT, 0},
    {"fem_elements", T_INT, EL(fem_elements), R_GE1, UNSET, 0},
};
static const field_t coupling_fields[] = {
    {"length", T_NUM, EL(length), R_GE0, OPT, 0},
    {"stiffness", T_NUM, EL(stiffness), R_GT0, REQ, 0},
    {"hub_inertia", T_PAIR, EL(hub_inertia), R_GE0, OPT, 0},
    {"tau", T_NUM, EL(tau), R_GE0, OPT, 0},
};
static const field_t body_fields[] = {
    {"at", T_INT, BO(at), R_ANY, REQ, 0}, /* range checked against n_elements */
    {"inertia", T_NUM, BO(inertia), R_GT0, REQ, 0},
};
static const field_t gear_fields[] = {
    {"at", T_INT, GE(at), R_ANY, REQ, 0}, /* range checked against n_elements */
    {"ratio_rR_rS", T_NUM, GE(r_rs), R_GT0, REQ, 0},
    {"sun_inertia", T_NUM, GE(sun_inertia), R_GE0, OPT, 0},
    {"carrier_inertia", T_NUM, GE(carrier_inertia), R_GE0, OPT, 0},
    {"housing_inertia", T_NUM, GE(housing_inertia), R_GT0, REQ, 0},
};
static const field_t housing_fields[] = {
    /* stored in plant_gear_t too */
    {"K0", T_NUM, GE(K0), R_GT0, UNSET, 0}, /* required when elastic */
    {"actuators", T_INT, GE(actuators), R_GE1, OPT, 2},
    {"arm_radius", T_NUM, GE(arm_radius), R_GT0, OPT, 0.25},
    {"damping_Nspm", T_NUM, GE(damping), R_GE0, OPT, 0},
    {"c_min", T_NUM, GE(c_min), R_GE0, OPT, 0},
    {"c_max", T_NUM, GE(c_max), R_ANY, OPT, 5000}, /* >= c_min */
    {"lag_s", T_NUM, GE(lag), R_GT0, OPT, 0.015},
};
static const field_t motor_fields[] = {
    /* stored in plant_t.motor; L1 >= M, L2 >= M and some leakage: check_motor */
    {"U", T_NUM, MO(U), R_GE0, REQ, 0},
    {"f0", T_NUM, MO(f0), R_GT0, REQ, 0},
    {"pole_pairs", T_INT, MO(p), R_GE1, REQ, 0},
    {"R1", T_NUM, MO(R1), R_GE0, REQ, 0},
    {"R2", T_NUM, MO(R2), R_GT0, REQ, 0},
    {"L1", T_NUM, MO(L1), R_GT0, REQ, 0},
    {"L2", T_NUM, MO(L2), R_GT0, REQ, 0},
    {"M", T_NUM, MO(M), R_GT0, REQ, 0},
};

static const field_t material_fields[] = {
    {"ultimate_strength_Pa", T_NUM, MA(S_u), R_GT0, REQ, 0},
    {"fatigue_strength_coefficient_Pa", T_NUM, MA(sigma_f), R_GT0, REQ, 0},
    {"fatigue_strength_exponent", T_NUM, MA(b), R_ANY, REQ, 0}, /* in (-1, 0): check_material */
    {"endurance_limit_Pa", T_NUM, MA(S_e), R_GT0, REQ, 0},      /* < S_u, < sigma_f */
};
static const field_t section_fields[] = {
    {"outer_diameter", T_NUM, SE(d_o), R_GT0, CODE, 0}, /* default: the element's, from J_E */
    {"inner_diameter", T_NUM, SE(d_i), R_GE0, OPT, 0},  /* < outer_diameter */
    {"Kt", T_NUM, SE(Kt), R_GE1, OPT, 1},
};

/* Without "materials": 42CrMo4+QT, typical values for a machined shaft of
 * 40-100 mm (EN 10083-3 R_m minimum; Shigley's estimates; docs/fatigue.md). */
static const plant_material_t default_material = {
    .name = "42CrMo4+QT",
    .S_u = 900e6,
    .sigma_f = 1245e6,
    .b = -0.1082,
    .S_e = 259e6,
    .below = PLANT_BELOW_HAIBACH,
};
static const char *const below_names[] = {"haibach", "cutoff", "basquin"}; /* plant_below_t */
static const char *const torque_names[] = {"shaft_in", "shaft_out"};       /* plant_torque_t */

static const char *const top_extra[] = {"name",  "elements", "bodies",    "gears",    "torque_meters",
                                        "tool",  "motor",    "materials", "sections", NULL};
static const char *const shaft_extra[] = {"name", "type", "outer_diameter", "inner_diameter", NULL};
static const char *const coupling_extra[] = {"name", "type", NULL};
static const char *const body_extra[] = {"name", NULL};
static const char *const gear_extra[] = {"housing", NULL};
static const char *const housing_extra[] = {"support", NULL};
static const char *const meters_extra[] = {"input", "output", NULL};
static const char *const material_extra[] = {"name", "below_endurance_limit", NULL};
static const char *const section_extra[] = {"name", "element", "torque", "material", NULL};
static const char *const no_extra[] = {NULL};

static const schema_t top_schema = {"plant", top_fields, LEN(top_fields), top_extra};
static const schema_t shaft_schema = {"shaft", shaft_fields, LEN(shaft_fields), shaft_extra};
static const schema_t coupling_schema = {"coupling", coupling_fields, LEN(coupling_fields),
                                         coupling_extra};
static const schema_t body_schema = {"body", body_fields, LEN(body_fields), body_extra};
static const schema_t gear_schema = {"gear", gear_fields, LEN(gear_fields), gear_extra};
static const schema_t housing_schema = {"housing", housing_fields, LEN(housing_fields),
                                        housing_extra};
static const schema_t meters_schema = {"torque_meters", NULL, 0, meters_extra};
static const schema_t motor_schema = {"motor", motor_fields, LEN(motor_fields), no_extra};
static const schema_t material_schema = {"material", material_fields, LEN(material_fields),
                                         material_extra};
static const schema_t section_schema = {"section", section_fields, LEN(section_fields),
                                        section_extra};

static const schema_t *kind_schema(plant_elem_kind_t kind)
{
    return kind == PLANT_COUPLING ? &coupling_schema : &shaft_schema;
}

static const schema_t *other_schema(plant_elem_kind_t kind)
{
    return kind == PLANT_COUPLING ? &shaft_schema : &coupling_schema;
}

/* ---- messages -------------------------------------------------------------- */

/* Writes "PATH.KEY: <fmt>" ("PATH: " without a key, "KEY: " at the top level,
 * where PATH is "") to err; returns TD_EINVAL. */
static int fail(plant_error_t *err, const char *path, const char *key, const char *fmt, ...)
{
    size_t size = sizeof err->message;
    int n;
    va_list ap;

    if (path[0] && key)
        n = snprintf(err->message, size, "%s.%s: ", path, key);
    else
        n = snprintf(err->message, size, "%s: ", path[0] ? path : key);
    if (n >= 0 && (size_t)n < size) {
        va_start(ap, fmt);
        vsnprintf(err->message + n, size - (size_t)n, fmt, ap);
        va_end(ap);
    }
    return TD_EINVAL;
}

static const char *type_name(const cJSON *it)
{
    if (cJSON_IsNumber(it))
        return "number";
    if (cJSON_IsString(it))
        return "string";
    if (cJSON_IsBool(it))
        return "boolean";
    if (cJSON_IsNull(it))
        return "null";
    if (cJSON_IsArray(it))
        return "array";
    if (cJSON_IsObject(it))
        return "object";
    return "invalid";
}

static int check_rule(plant_error_t *err, const char *path, const char *key, double v, rule_t rule)
{
    if (!isfinite(v))
        return fail(err, path, key, "must be finite, got %g", v);
    if (rule == R_GT0 && !(v > 0))
        return fail(err, path, key, "must be > 0, got %g", v);
    if (rule == R_GE0 && !(v >= 0))
        return fail(err, path, key, "must be >= 0, got %g", v);
    if (rule == R_GE1 && !(v >= 1))
        return fail(err, path, key, "must be >= 1, got %g", v);
    return 0;
}

static int check_count(plant_error_t *err, const char *key, int n, int min, int max,
                       const char *one, const char *many)
{
    if (n < min)
        return fail(err, "", key, "must have at least %d %s", min, min == 1 ? one : many);
    if (n > max)
        return fail(err, "", key, "must have at most %d %s, got %d", max, many, n);
    return 0;
}

/* ---- typed getters: each checks one JSON value and writes the message ------ */

static int get_number(const cJSON *it, const char *path, const char *key, rule_t rule, double *out,
                      plant_error_t *err)
{
    if (!cJSON_IsNumber(it))
        return fail(err, path, key, "must be a number, got %s", type_name(it));
    *out = it->valuedouble;
    return check_rule(err, path, key, *out, rule);
}

static int get_int(const cJSON *it, const char *path, const char *key, rule_t rule, int *out,
                   plant_error_t *err)
{
    double v;

    if (!cJSON_IsNumber(it))
        return fail(err, path, key, "must be an integer, got %s", type_name(it));
    v = it->valuedouble;
    if (!isfinite(v) || floor(v) != v)
        return fail(err, path, key, "must be an integer, got %g", v);
    if (v < INT_MIN || v > INT_MAX)
        return fail(err, path, key, "out of range, got %g", v);
    *out = (int)v;
    return check_rule(err, path, key, v, rule);
}

static int get_bool(const cJSON *it, const char *path, const char *key, bool *out,
                    plant_error_t *err)
{
    if (!cJSON_IsBool(it))
        return fail(err, path, key, "must be true or false, got %s", type_name(it));
    *out = cJSON_IsTrue(it);
    return 0;
}

static int get_string(const cJSON *it, const char *path, const char *key, const char **out,
                      plant_error_t *err)
{
    if (!cJSON_IsString(it))
        return fail(err, path, key, "must be a string, got %s", type_name(it));
    *out = it->valuestring;
    return 0;
}

static int get_pair(const cJSON *it, const char *path, const char *key, rule_t rule, double out[2],
                    plant_error_t *err)
{
    char sub[32];
    int rc = 0;

    if (!cJSON_IsArray(it))
        return fail(err, path, key, "must be an array of 2 numbers, got %s", type_name(it));
    if (cJSON_GetArraySize(it) != 2)
        return fail(err, path, key, "must be an array of 2 numbers, got %d entries",
                    cJSON_GetArraySize(it));
    for (int k = 0; k < 2 && !rc; k++) {
        snprintf(sub, sizeof sub, "%s[%d]", key, k);
        rc = get_number(cJSON_GetArrayItem(it, k), path, sub, rule, &out[k], err);
    }
    return rc;
}

/* A name (string of 1..PLANT_NAME_MAX-1 bytes; may be empty when optional). */
static int get_name(const cJSON *obj, const char *path, const char *key, bool required,
                    char dst[PLANT_NAME_MAX], plant_error_t *err)
{
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(obj, key);
    const char *s = NULL;
    size_t len;
    int rc;

    if (!it)
        return required ? fail(err, path, key, "required") : 0;
    if ((rc = get_string(it, path, key, &s, err)))
        return rc;
    len = strlen(s);
    if (required && len == 0)
        return fail(err, path, key, "must not be empty");
    if (len >= PLANT_NAME_MAX)
        return fail(err, path, key, "must be at most %d characters, got %zu", PLANT_NAME_MAX - 1,
                    len);
    memcpy(dst, s, len + 1);
    return 0;
}

/* A required string naming something; *s points into the cJSON tree. */
static int get_ref(const cJSON *obj, const char *path, const char *key, const char **s,
                   plant_error_t *err)
{
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(obj, key);

    if (!it)
        return fail(err, path, key, "required");
    return get_string(it, path, key, s, err);
}

/* ---- parsing --------------------------------------------------------------- */

static bool in_schema(const schema_t *s, const char *key)
{
    for (size_t i = 0; i < s->n_fields; i++)
        if (!strcmp(s->fields[i].key, key))
            return true;
    for (const char *const *x = s->extra; *x; x++)
        if (!strcmp(*x, key))
            return true;
    return false;
}

/* Checks that obj is an object whose keys are distinct and allowed by own;
 * a key of the other schema is "not allowed for a <own>". */
static int open_object(const cJSON *obj, const char *path, const schema_t *own,
                       const schema_t *other, plant_error_t *err)
{
    if (!cJSON_IsObject(obj))
        return fail(err, path, NULL, "must be an object, got %s", type_name(obj));
    for (const cJSON *c = obj->child; c; c = c->next) {
        for (const cJSON *b = obj->child; b != c; b = b->next)
            if (!strcmp(b->string, c->string))
                return fail(err, path, NULL, "duplicate key \"%s\"", c->string);
        if (in_schema(own, c->string))
            continue;
        if (other && in_schema(other, c->string))
            return fail(err, path, c->string, "not allowed for a %s", own->what);
        return fail(err, path, NULL, "unknown key \"%s\"", c->string);
    }
    return 0;
}

/* Reads the table fields of obj into the struct at base (defaults when absent). */
static int read_fields(const cJSON *obj, const char *path, const schema_t *s, void *base,
                       plant_error_t *err)
{
    for (const field_t *f = s->fields; f < s->fields + s->n_fields; f++) {
        const cJSON *it = cJSON_GetObjectItemCaseSensitive(obj, f->key);
        char *dst = (char *)base + f->off;
        int rc = 0;

        if (f->need == CODE)
            continue;
        if (!it && f->need == REQ)
            return fail(err, path, f->key, "required");
        switch (f->type) {
        case T_NUM:
            if (!it)
                *(double *)dst = f->def;
            else
                rc = get_number(it, path, f->key, f->rule, (double *)dst, err);
            break;
        case T_INT:
            if (!it)
                *(int *)dst = (int)f->def;
            else
                rc = get_int(it, path, f->key, f->rule, (int *)dst, err);
            break;
        case T_BOOL:
            if (!it)
                *(bool *)dst = f->def != 0;
            else
                rc = get_bool(it, path, f->key, (bool *)dst, err);
            break;
        case T_PAIR:
            if (!it)
                ((double *)dst)[0] = ((double *)dst)[1] = f->def;
            else
                rc = get_pair(it, path, f->key, f->rule, (double *)dst, err);
            break;
        }
        if (rc)
            return rc;
    }
    return 0;
}

/* J_E given, or from the diameters: J_E = pi (D^4 - d^4) / 32. */
static int shaft_section(const cJSON *obj, const char *path, plant_element_t *e, plant_error_t *err)
{
    const cJSON *je = cJSON_GetObjectItemCaseSensitive(obj, "J_E");
    const cJSON *od = cJSON_GetObjectItemCaseSensitive(obj, "outer_diameter");
    const cJSON *id = cJSON_GetObjectItemCaseSensitive(obj, "inner_diameter");
    double D, d = 0;
    int rc;

    if (je && od)
        return fail(err, path, NULL, "give either \"J_E\" or \"outer_diameter\", not both");
    if (id && !od)
        return fail(err, path, "inner_diameter", "requires \"outer_diameter\"");
    if (je)
        return get_number(je, path, "J_E", R_GT0, &e->J_E, err);
    if (!od)
        return fail(err, path, "J_E", "required (or \"outer_diameter\")");
    if ((rc = get_number(od, path, "outer_diameter", R_GT0, &D, err)))
        return rc;
    if (id && (rc = get_number(id, path, "inner_diameter", R_GE0, &d, err)))
        return rc;
    if (!(d < D))
        return fail(err, path, "inner_diameter", "must be < outer_diameter = %g, got %g", D, d);
    e->J_E = PI * (D * D * D * D - d * d * d * d) / 32;
    return 0;
}

static int parse_element(const cJSON *obj, const char *path, plant_element_t *e, plant_error_t *err)
{
    const cJSON *type;
    const schema_t *own;
    const char *s = NULL;
    int rc;

    if (!cJSON_IsObject(obj))
        return fail(err, path, NULL, "must be an object, got %s", type_name(obj));
    type = cJSON_GetObjectItemCaseSensitive(obj, "type");
    e->kind = PLANT_SHAFT;
    if (type) {
        if ((rc = get_string(type, path, "type", &s, err)))
            return rc;
        if (!strcmp(s, "coupling"))
            e->kind = PLANT_COUPLING;
        else if (strcmp(s, "shaft"))
            return fail(err, path, "type", "must be \"shaft\" or \"coupling\", got \"%s\"", s);
    }
    own = kind_schema(e->kind);
    if ((rc = open_object(obj, path, own, other_schema(e->kind), err)) ||
        (rc = get_name(obj, path, "name", true, e->name, err)) ||
        (rc = read_fields(obj, path, own, e, err)))
        return rc;
    return e->kind == PLANT_SHAFT ? shaft_section(obj, path, e, err) : 0;
}

static int parse_body(const cJSON *obj, const char *path, plant_body_t *b, plant_error_t *err)
{
    int rc;

    if ((rc = open_object(obj, path, &body_schema, NULL, err)) ||
        (rc = get_name(obj, path, "name", true, b->name, err)))
        return rc;
    return read_fields(obj, path, &body_schema, b, err);
}

static int parse_gear(const cJSON *obj, const char *path, plant_gear_t *g, plant_error_t *err)
{
    const cJSON *h;
    const char *s = NULL;
    char hpath[48];
    int rc;

    if ((rc = open_object(obj, path, &gear_schema, NULL, err)) ||
        (rc = read_fields(obj, path, &gear_schema, g, err)))
        return rc;
    h = cJSON_GetObjectItemCaseSensitive(obj, "housing");
    if (!h)
        return fail(err, path, "housing", "required");
    snprintf(hpath, sizeof hpath, "%s.housing", path);
    if ((rc = open_object(h, hpath, &housing_schema, NULL, err)) ||
        (rc = get_ref(h, hpath, "support", &s, err)))
        return rc;
    if (!strcmp(s, "elastic"))
        g->support = HOUSING_ELASTIC;
    else if (!strcmp(s, "rigid"))
        g->support = HOUSING_RIGID;
    else
        return fail(err, hpath, "support", "must be \"rigid\" or \"elastic\", got \"%s\"", s);
    return read_fields(h, hpath, &housing_schema, g, err);
}

/* Finds the array KEY of the plant object and checks its length; *arr is
 * NULL when an optional array is absent. */
static int get_list(const cJSON *root, const char *key, int min, int max, const char *one,
                    const char *many, const cJSON **arr, int *n, plant_error_t *err)
{
    *arr = cJSON_GetObjectItemCaseSensitive(root, key);
    *n = 0;
    if (!*arr)
        return min > 0 ? fail(err, "", key, "required") : 0;
    if (!cJSON_IsArray(*arr))
        return fail(err, "", key, "must be an array, got %s", type_name(*arr));
    *n = cJSON_GetArraySize(*arr);
    return check_count(err, key, *n, min, max, one, many);
}

static int element_named(const plant_t *p, const char *name)
{
    for (int i = 0; i < p->n_elements; i++)
        if (!strcmp(p->elements[i].name, name))
            return i;
    return -1;
}

static int body_named(const plant_t *p, const char *name)
{
    for (int i = 0; i < p->n_bodies; i++)
        if (!strcmp(p->bodies[i].name, name))
            return i;
    return -1;
}

static int material_named(const plant_t *p, const char *name)
{
    for (int i = 0; i < p->n_materials; i++)
        if (!strcmp(p->materials[i].name, name))
            return i;
    return -1;
}

/* An optional string that must be one of names[0..n); *out its index (kept
 * when absent). */
static int get_choice(const cJSON *obj, const char *path, const char *key,
                      const char *const *names, int n, int *out, plant_error_t *err)
{
    const cJSON *it = cJSON_GetObjectItemCaseSensitive(obj, key);
    const char *s = NULL;
    int rc;

    if (!it)
        return 0;
    if ((rc = get_string(it, path, key, &s, err)))
        return rc;
    for (int i = 0; i < n; i++)
        if (!strcmp(s, names[i])) {
            *out = i;
            return 0;
        }
    if (n == 2)
        return fail(err, path, key, "must be \"%s\" or \"%s\", got \"%s\"", names[0], names[1],
                    s);
    return fail(err, path, key, "must be \"%s\", \"%s\" or \"%s\", got \"%s\"", names[0],
                names[1], names[2], s);
}

static int parse_material(const cJSON *obj, const char *path, plant_material_t *m,
                          plant_error_t *err)
{
    int below = PLANT_BELOW_HAIBACH, rc;

    if ((rc = open_object(obj, path, &material_schema, NULL, err)) ||
        (rc = get_name(obj, path, "name", true, m->name, err)) ||
        (rc = read_fields(obj, path, &material_schema, m, err)) ||
        (rc = get_choice(obj, path, "below_endurance_limit", below_names, 3, &below, err)))
        return rc;
    m->below = (plant_below_t)below;
    return 0;
}

/* The torque-meter side of shaft element i: before the first gear the input
 * meter's torque, after the last the output's; -1 between two gears. */
static int element_side(const plant_t *p, int i)
{
    int first = INT_MAX, last = INT_MIN;

    for (int g = 0; g < p->n_gears; g++) {
        first = p->gears[g].at < first ? p->gears[g].at : first;
        last = p->gears[g].at > last ? p->gears[g].at : last;
    }
    if (p->n_gears == 0 || i < first)
        return PLANT_TORQUE_IN;
    return i >= last ? PLANT_TORQUE_OUT : -1;
}

/* The outer diameter of a section of polar moment J_E with bore d_i:
 * J_E = pi (d_o^4 - d_i^4) / 32, in fourth roots so that no J_E overflows. */
static double section_diameter(double J_E, double d_i)
{
    double r = sqrt(sqrt(32 / PI)) * sqrt(sqrt(J_E));

    return d_i > 0 ? r * sqrt(sqrt(1 + (d_i / r) * (d_i / r) * (d_i / r) * (d_i / r))) : r;
}

/* "element" and "torque" (one at least; each gives the other), "material"
 * (default materials[0]), the diameters (outer default: the element's,
 * from J_E = pi (d_o^4 - d_i^4) / 32) and Kt. Needs the elements, the gears,
 * the meters and the materials. */
static int parse_section(const cJSON *obj, const char *path, const plant_t *p, plant_section_t *s,
                         plant_error_t *err)
{
    const cJSON *el = cJSON_GetObjectItemCaseSensitive(obj, "element");
    const cJSON *tq = cJSON_GetObjectItemCaseSensitive(obj, "torque");
    const cJSON *od = cJSON_GetObjectItemCaseSensitive(obj, "outer_diameter");
    const cJSON *mat = cJSON_GetObjectItemCaseSensitive(obj, "material");
    const char *name = NULL;
    int torque = -1, rc;

    if ((rc = open_object(obj, path, &section_schema, NULL, err)) ||
        (rc = get_name(obj, path, "name", true, s->name, err)) ||
        (rc = read_fields(obj, path, &section_schema, s, err)) ||
        (rc = get_choice(obj, path, "torque", torque_names, 2, &torque, err)))
        return rc;
    if (!el && !tq)
        return fail(err, path, "element", "required (or \"torque\")");
    if (el) {
        if ((rc = get_string(el, path, "element", &name, err)))
            return rc;
        if ((s->element = element_named(p, name)) < 0)
            return fail(err, path, "element", "no element named \"%s\"", name);
        if (p->elements[s->element].kind != PLANT_SHAFT)
            return fail(err, path, "element", "\"%s\" is a coupling; a section must be on a shaft",
                        name);
        if (torque < 0 && (torque = element_side(p, s->element)) < 0)
            return fail(err, path, "element",
                        "\"%s\" lies between two gears, where no torque-meter sees its torque",
                        name);
    } else {
        s->element = torque == PLANT_TORQUE_IN ? p->tm_input : p->tm_output;
    }
    s->torque = (plant_torque_t)torque;
    if (od) {
        if ((rc = get_number(od, path, "outer_diameter", R_GT0, &s->d_o, err)))
            return rc;
    } else {
        s->d_o = section_diameter(p->elements[s->element].J_E, s->d_i);
    }
    s->material = 0;
    if (mat) {
        if ((rc = get_string(mat, path, "material", &name, err)))
            return rc;
        if ((s->material = material_named(p, name)) < 0)
            return fail(err, path, "material", "no material named \"%s\"", name);
    }
    return 0;
}

/* "materials" (default: the built-in steel) and "sections" (default: one at
 * each torque-meter, named after its channel). */
static int parse_fatigue(const cJSON *root, plant_t *p, plant_error_t *err)
{
    const cJSON *arr, *it;
    char path[32];
    int rc, i;

    if ((rc = get_list(root, "materials", 0, PLANT_MAX_MATERIALS, "material", "materials", &arr,
                       &p->n_materials, err)))
        return rc;
    if (arr && p->n_materials == 0)
        return fail(err, "", "materials", "must have at least 1 material");
    if (!arr) {
        p->materials[0] = default_material;
        p->n_materials = 1;
    }
    i = 0;
    cJSON_ArrayForEach(it, arr)
    {
        snprintf(path, sizeof path, "materials[%d]", i);
        if ((rc = parse_material(it, path, &p->materials[i++], err)))
            return rc;
    }
    if ((rc = get_list(root, "sections", 0, PLANT_MAX_SECTIONS, "section", "sections", &arr,
                       &p->n_sections, err)))
        return rc;
    if (!arr) {
        for (int k = 0; k < 2; k++) {
            plant_section_t *s = &p->sections[k];
            double J = p->elements[k ? p->tm_output : p->tm_input].J_E;
            snprintf(s->name, sizeof s->name, "%s", torque_names[k]);
            s->element = k ? p->tm_output : p->tm_input;
            s->torque = (plant_torque_t)k;
            s->d_o = section_diameter(J, 0);
            s->Kt = 1;
        }
        p->n_sections = 2;
        return 0;
    }
    i = 0;
    cJSON_ArrayForEach(it, arr)
    {
        snprintf(path, sizeof path, "sections[%d]", i);
        if ((rc = parse_section(it, path, p, &p->sections[i++], err)))
            return rc;
    }
    return 0;
}

static int parse_plant(const cJSON *root, plant_t *p, plant_error_t *err)
{
    const cJSON *arr, *it, *tm;
    const char *s = NULL;
    char path[32];
    int rc, i;

    if (!cJSON_IsObject(root))
        return fail(err, "plant", NULL, "must be an object");
    strcpy(p->name, "plant");
    if ((rc = open_object(root, "plant", &top_schema, NULL, err)) ||
        (rc = get_name(root, "", "name", false, p->name, err)) ||
        (rc = read_fields(root, "", &top_schema, p, err)))
        return rc;

    if ((rc = get_list(root, "elements", 1, PLANT_MAX_ELEMENTS, "element", "elements", &arr,
                       &p->n_elements, err)))
        return rc;
    i = 0;
    cJSON_ArrayForEach(it, arr)
    {
        snprintf(path, sizeof path, "elements[%d]", i);
        if ((rc = parse_element(it, path, &p->elements[i++], err)))
            return rc;
    }
    if ((rc = get_list(root, "bodies", 0, PLANT_MAX_BODIES, "body", "bodies", &arr, &p->n_bodies,
                       err)))
        return rc;
    i = 0;
    cJSON_ArrayForEach(it, arr)
    {
        snprintf(path, sizeof path, "bodies[%d]", i);
        if ((rc = parse_body(it, path, &p->bodies[i++], err)))
            return rc;
    }
    if ((rc = get_list(root, "gears", 0, PLANT_MAX_GEARS, "gear", "gears", &arr, &p->n_gears, err)))
        return rc;
    i = 0;
    cJSON_ArrayForEach(it, arr)
    {
        snprintf(path, sizeof path, "gears[%d]", i);
        if ((rc = parse_gear(it, path, &p->gears[i++], err)))
            return rc;
    }

    tm = cJSON_GetObjectItemCaseSensitive(root, "torque_meters");
    if (!tm)
        return fail(err, "", "torque_meters", "required");
    if ((rc = open_object(tm, "torque_meters", &meters_schema, NULL, err)) ||
        (rc = get_ref(tm, "torque_meters", "input", &s, err)))
        return rc;
    if ((p->tm_input = element_named(p, s)) < 0)
        return fail(err, "torque_meters", "input", "no element named \"%s\"", s);
    if ((rc = get_ref(tm, "torque_meters", "output", &s, err)))
        return rc;
    if ((p->tm_output = element_named(p, s)) < 0)
        return fail(err, "torque_meters", "output", "no element named \"%s\"", s);

    if ((rc = get_ref(root, "", "tool", &s, err)))
        return rc;
    if ((p->tool = body_named(p, s)) < 0)
        return fail(err, "", "tool", "no body named \"%s\"", s);

    it = cJSON_GetObjectItemCaseSensitive(root, "motor");
    if (it) {
        p->has_motor = true;
        if ((rc = open_object(it, "motor", &motor_schema, NULL, err)) ||
            (rc = read_fields(it, "motor", &motor_schema, &p->motor, err)))
            return rc;
    }
    return parse_fatigue(root, p, err);
}

int plant_parse(const char *json, plant_t *out, plant_error_t *err)
{
    plant_error_t scratch;
    const char *end = NULL;
    cJSON *root;
    int rc;

    if (!err)
        err = &scratch;
    err->message[0] = '\0';
    if (!out)
        return fail(err, "plant", NULL, "no output plant");
    memset(out, 0, sizeof *out);
    if (!json)
        return fail(err, "plant", NULL, "no JSON text");
    root = cJSON_ParseWithOpts(json, &end, true);
    if (!root) {
        snprintf(err->message, sizeof err->message, "plant: malformed JSON near byte %td",
                 end ? end - json : (ptrdiff_t)0);
        return TD_EPARSE;
    }
    rc = parse_plant(root, out, err);
    cJSON_Delete(root);
    if (!rc)
        rc = plant_validate(out, err);
    if (rc)
        memset(out, 0, sizeof *out);
    return rc;
}

static int cannot_read(plant_error_t *err, const char *path, int errnum)
{
    snprintf(err->message, sizeof err->message, "%s: cannot read: %s", path, strerror(errnum));
    return errnum == ENOMEM ? TD_ENOMEM : TD_EIO;
}

/* Reads the whole file (at most FILE_MAX - 1 bytes) into a NUL-terminated
 * malloc'd string. */
static int read_file(const char *path, char **text, plant_error_t *err)
{
    FILE *f = fopen(path, "rb");
    char *buf = NULL, *grown;
    size_t len = 0, cap = 0;
    int errnum = 0;

    if (!f)
        return cannot_read(err, path, errno);
    errno = 0;
    while (!feof(f)) {
        if (cap - len < 2) {
            errnum = cap < FILE_MAX ? ENOMEM : EFBIG;
            grown = cap < FILE_MAX ? realloc(buf, cap ? 2 * cap : 4096) : NULL;
            if (!grown)
                goto out_free_buf;
            buf = grown;
            cap = cap ? 2 * cap : 4096;
        }
        len += fread(buf + len, 1, cap - len - 1, f);
        if (ferror(f)) {
            errnum = errno ? errno : EIO;
            goto out_free_buf;
        }
    }
    fclose(f);
    buf[len] = '\0';
    *text = buf;
    return 0;

out_free_buf:
    free(buf);
    fclose(f);
    return cannot_read(err, path, errnum);
}

int plant_load(const char *path, plant_t *out, plant_error_t *err)
{
    plant_error_t scratch;
    char *text;
    int rc;

    if (!err)
        err = &scratch;
    if (!path || !out)
        return fail(err, "plant", NULL, "no path or no output plant");
    if ((rc = read_file(path, &text, err))) {
        memset(out, 0, sizeof *out);
        return rc;
    }
    rc = plant_parse(text, out, err);
    free(text);
    return rc;
}

int plant_reference(plant_t *out)
{
    return plant_parse(plant_reference_json, out, NULL);
}

/* ---- validation ------------------------------------------------------------ */

/* Applies the rules of the table to the struct at base; 0 passes for UNSET. */
static int check_fields(const schema_t *s, const void *base, const char *path, plant_error_t *err)
{
    for (const field_t *f = s->fields; f < s->fields + s->n_fields; f++) {
        const char *src = (const char *)base + f->off;
        const double *pair = (const double *)src;
        char sub[32];
        double v = 0;
        int rc = 0;

        switch (f->type) {
        case T_BOOL:
            continue;
        case T_PAIR:
            for (int k = 0; k < 2 && !rc; k++) {
                snprintf(sub, sizeof sub, "%s[%d]", f->key, k);
                rc = check_rule(err, path, sub, pair[k], f->rule);
            }
            if (rc)
                return rc;
            continue;
        case T_NUM:
            v = *(const double *)src;
            break;
        case T_INT:
            v = *(const int *)src;
            break;
        }
        if (f->need == UNSET && v == 0)
            continue;
        if ((rc = check_rule(err, path, f->key, v, f->rule)))
            return rc;
    }
    return 0;
}

static bool field_is_zero(const field_t *f, const void *base)
{
    const char *src = (const char *)base + f->off;

    switch (f->type) {
    case T_NUM:
        return *(const double *)src == 0;
    case T_INT:
        return *(const int *)src == 0;
    case T_BOOL:
        return !*(const bool *)src;
    case T_PAIR:
        return ((const double *)src)[0] == 0 && ((const double *)src)[1] == 0;
    }
    return true;
}

static int check_name(const char *name, const char *path, bool required, plant_error_t *err)
{
    if (!memchr(name, '\0', PLANT_NAME_MAX))
        return fail(err, path, "name", "must be at most %d characters", PLANT_NAME_MAX - 1);
    if (required && !name[0])
        return fail(err, path, "name", "must not be empty");
    return 0;
}

static int check_element(const plant_t *p, int i, plant_error_t *err)
{
    const plant_element_t *e = &p->elements[i];
    const schema_t *own, *other;
    char path[32];
    int rc;

    snprintf(path, sizeof path, "elements[%d]", i);
    if (e->kind != PLANT_SHAFT && e->kind != PLANT_COUPLING)
        return fail(err, path, "type", "must be \"shaft\" or \"coupling\"");
    if ((rc = check_name(e->name, path, true, err)))
        return rc;
    for (int j = 0; j < i; j++)
        if (!strcmp(p->elements[j].name, e->name))
            return fail(err, path, "name", "duplicate \"%s\" (also elements[%d])", e->name, j);
    own = kind_schema(e->kind);
    other = other_schema(e->kind);
    if ((rc = check_fields(own, e, path, err)))
        return rc;
    for (const field_t *f = other->fields; f < other->fields + other->n_fields; f++)
        if (!in_schema(own, f->key) && !field_is_zero(f, e))
            return fail(err, path, f->key, "not allowed for a %s", own->what);
    return 0;
}

static int check_gear(const plant_t *p, int g, plant_error_t *err)
{
    const plant_gear_t *gr = &p->gears[g];
    char path[32], hpath[48];
    int rc;

    snprintf(path, sizeof path, "gears[%d]", g);
    snprintf(hpath, sizeof hpath, "%s.housing", path);
    if ((rc = check_fields(&gear_schema, gr, path, err)))
        return rc;
    if (gr->at < 1 || gr->at > p->n_elements - 1)
        return fail(err, path, "at", "must be an interior junction 1..%d, got %d",
                    p->n_elements - 1, gr->at);
    for (int h = 0; h < g; h++)
        if (p->gears[h].at == gr->at)
            return fail(err, path, "at", "duplicate junction %d (also gears[%d])", gr->at, h);
    if (gr->support != HOUSING_RIGID && gr->support != HOUSING_ELASTIC)
        return fail(err, hpath, "support", "must be \"rigid\" or \"elastic\"");
    if ((rc = check_fields(&housing_schema, gr, hpath, err)))
        return rc;
    if (gr->support == HOUSING_ELASTIC && gr->K0 == 0)
        return fail(err, hpath, "K0", "required when support is \"elastic\"");
    if (!(gr->c_max >= gr->c_min))
        return fail(err, hpath, "c_max", "must be >= c_min = %g, got %g", gr->c_min, gr->c_max);
    if (!(gr->damping >= gr->c_min && gr->damping <= gr->c_max))
        return fail(err, hpath, "damping_Nspm", "must be in [c_min, c_max] = [%g, %g], got %g",
                    gr->c_min, gr->c_max, gr->damping);
    return 0;
}

static int check_body(const plant_t *p, int i, plant_error_t *err)
{
    const plant_body_t *b = &p->bodies[i];
    char path[32];
    int rc;

    snprintf(path, sizeof path, "bodies[%d]", i);
    if ((rc = check_name(b->name, path, true, err)))
        return rc;
    for (int j = 0; j < i; j++)
        if (!strcmp(p->bodies[j].name, b->name))
            return fail(err, path, "name", "duplicate \"%s\" (also bodies[%d])", b->name, j);
    if ((rc = check_fields(&body_schema, b, path, err)))
        return rc;
    if (b->at < 0 || b->at > p->n_elements)
        return fail(err, path, "at", "must be a junction 0..%d, got %d", p->n_elements, b->at);
    if (plant_gear_at(p, b->at) >= 0)
        return fail(err, path, "at",
                    "junction %d is a gear stage; put the inertia in the gear's sun_inertia "
                    "or carrier_inertia",
                    b->at);
    return 0;
}

/* The table's ranges, then the rules motor_check adds, each with its own
 * message; the same inductances and threshold as motor.c, so the two agree. */
static int check_motor(const motor_params_t *m, plant_error_t *err)
{
    double Ls, Lr, Lm, D;
    int rc;

    if ((rc = check_fields(&motor_schema, m, "motor", err)))
        return rc;
    if (!(m->L1 >= m->M))
        return fail(err, "motor", NULL,
                    "L1 must be >= M (leakage L1 - M >= 0), got L1 = %g, M = %g", m->L1, m->M);
    if (!(m->L2 >= m->M))
        return fail(err, "motor", NULL,
                    "L2 must be >= M (leakage L2 - M >= 0), got L2 = %g, M = %g", m->L2, m->M);
    /* alpha-beta Ls = L1 + M/2, Lr = L2 + M/2, Lm = 3M/2 (docs/motor.md section 2) */
    Ls = m->L1 + 0.5 * m->M;
    Lr = m->L2 + 0.5 * m->M;
    Lm = 1.5 * m->M;
    D = Ls * Lr - Lm * Lm;
    if (!(D > 1e-12 * Ls * Lr))
        return fail(err, "motor", NULL,
                    "needs some leakage (L1 > M or L2 > M; the inductance matrix is singular), "
                    "got L1 - M = %g, L2 - M = %g",
                    m->L1 - m->M, m->L2 - m->M);
    if (motor_check(m))
        return fail(err, "motor", NULL, "rejected by motor_check");
    return 0;
}

static int check_material(const plant_t *p, int i, plant_error_t *err)
{
    const plant_material_t *m = &p->materials[i];
    char path[32];
    int rc;

    snprintf(path, sizeof path, "materials[%d]", i);
    if ((rc = check_name(m->name, path, true, err)))
        return rc;
    for (int j = 0; j < i; j++)
        if (!strcmp(p->materials[j].name, m->name))
            return fail(err, path, "name", "duplicate \"%s\" (also materials[%d])", m->name, j);
    if ((rc = check_fields(&material_schema, m, path, err)))
        return rc;
    if (!(m->b > -1 && m->b < 0))
        return fail(err, path, "fatigue_strength_exponent", "must be in (-1, 0), got %g", m->b);
    if (!(m->S_e < m->sigma_f))
        return fail(err, path, "endurance_limit_Pa",
                    "must be < fatigue_strength_coefficient_Pa = %g, got %g", m->sigma_f, m->S_e);
    if (!(m->S_e < m->S_u))
        return fail(err, path, "endurance_limit_Pa", "must be < ultimate_strength_Pa = %g, got %g",
                    m->S_u, m->S_e);
    if (m->below < PLANT_BELOW_HAIBACH || m->below > PLANT_BELOW_BASQUIN)
        return fail(err, path, "below_endurance_limit",
                    "must be \"haibach\", \"cutoff\" or \"basquin\"");
    return 0;
}

static int check_section(const plant_t *p, int i, plant_error_t *err)
{
    const plant_section_t *s = &p->sections[i];
    char path[32];
    int rc, side;

    snprintf(path, sizeof path, "sections[%d]", i);
    if ((rc = check_name(s->name, path, true, err)))
        return rc;
    for (int j = 0; j < i; j++)
        if (!strcmp(p->sections[j].name, s->name))
            return fail(err, path, "name", "duplicate \"%s\" (also sections[%d])", s->name, j);
    if ((rc = check_fields(&section_schema, s, path, err)))
        return rc;
    if (!(s->d_i < s->d_o))
        return fail(err, path, "inner_diameter", "must be < outer_diameter = %g, got %g", s->d_o,
                    s->d_i);
    if (s->element < 0 || s->element >= p->n_elements)
        return fail(err, path, "element", "must be an element index 0..%d, got %d",
                    p->n_elements - 1, s->element);
    if (p->elements[s->element].kind != PLANT_SHAFT)
        return fail(err, path, "element", "\"%s\" is a coupling; a section must be on a shaft",
                    p->elements[s->element].name);
    if (s->torque != PLANT_TORQUE_IN && s->torque != PLANT_TORQUE_OUT)
        return fail(err, path, "torque", "must be \"shaft_in\" or \"shaft_out\"");
    side = element_side(p, s->element);
    if (p->n_gears > 0 && side != (int)s->torque)
        return fail(err, path, "torque",
                    "\"%s\" sees the torque of elements before the first gear, \"%s\" after "
                    "the last; element \"%s\" (elements[%d]) is %s",
                    torque_names[0], torque_names[1], p->elements[s->element].name, s->element,
                    side < 0 ? "between two gears" : side == 0 ? "before the first" : "after the last");
    if (s->material < 0 || s->material >= p->n_materials)
        return fail(err, path, "material", "must be a material index 0..%d, got %d",
                    p->n_materials - 1, s->material);
    return 0;
}

/* The input meter lies before the first gear, the output after the last. */
static int check_meter(const plant_t *p, const char *key, int i, bool input, int first, int last,
                       plant_error_t *err)
{
    const plant_element_t *e;

    if (i < 0 || i >= p->n_elements)
        return fail(err, "torque_meters", key, "must be an element index 0..%d, got %d",
                    p->n_elements - 1, i);
    e = &p->elements[i];
    if (e->kind != PLANT_SHAFT)
        return fail(err, "torque_meters", key,
                    "element \"%s\" is a coupling; a torque meter must be on a shaft", e->name);
    if (p->n_gears > 0 && input && i >= first)
        return fail(err, "torque_meters", key,
                    "element \"%s\" (elements[%d]) must lie before the first gear (junction %d)",
                    e->name, i, first);
    if (p->n_gears > 0 && !input && i < last)
        return fail(err, "torque_meters", key,
                    "element \"%s\" (elements[%d]) must lie after the last gear (junction %d)",
                    e->name, i, last);
    return 0;
}

int plant_validate(const plant_t *p, plant_error_t *err)
{
    plant_error_t scratch;
    int rc, first = INT_MAX, last = INT_MIN;
    bool motor = false;

    if (!err)
        err = &scratch;
    if (!p)
        return fail(err, "plant", NULL, "no plant");
    if ((rc = check_name(p->name, "", false, err)) ||
        (rc = check_fields(&top_schema, p, "", err)) ||
        (rc = check_count(err, "elements", p->n_elements, 1, PLANT_MAX_ELEMENTS, "element",
                          "elements")) ||
        (rc = check_count(err, "bodies", p->n_bodies, 0, PLANT_MAX_BODIES, "body", "bodies")) ||
        (rc = check_count(err, "gears", p->n_gears, 0, PLANT_MAX_GEARS, "gear", "gears")))
        return rc;
    for (int i = 0; i < p->n_elements; i++) {
        if ((rc = check_element(p, i, err)))
            return rc;
        motor = motor || p->elements[i].motor;
    }
    if (!motor)
        return fail(err, "", "elements", "no element has \"motor\": true");
    for (int g = 0; g < p->n_gears; g++) {
        if ((rc = check_gear(p, g, err)))
            return rc;
        first = p->gears[g].at < first ? p->gears[g].at : first;
        last = p->gears[g].at > last ? p->gears[g].at : last;
    }
    for (int i = 0; i < p->n_bodies; i++)
        if ((rc = check_body(p, i, err)))
            return rc;
    if ((rc = check_meter(p, "input", p->tm_input, true, first, last, err)) ||
        (rc = check_meter(p, "output", p->tm_output, false, first, last, err)))
        return rc;
    if (p->n_bodies == 0)
        return fail(err, "", "tool", "the plant has no bodies");
    if (p->tool < 0 || p->tool >= p->n_bodies)
        return fail(err, "", "tool", "must be a body index 0..%d, got %d", p->n_bodies - 1,
                    p->tool);
    if (p->n_gears > 0 && p->bodies[p->tool].at <= last)
        return fail(err, "", "tool",
                    "body \"%s\" at junction %d must lie after the last gear "
                    "(junction %d)",
                    p->bodies[p->tool].name, p->bodies[p->tool].at, last);
    if (p->has_motor && (rc = check_motor(&p->motor, err)))
        return rc;
    if ((rc = check_count(err, "materials", p->n_materials, 1, PLANT_MAX_MATERIALS, "material",
                          "materials")) ||
        (rc = check_count(err, "sections", p->n_sections, 0, PLANT_MAX_SECTIONS, "section",
                          "sections")))
        return rc;
    for (int i = 0; i < p->n_materials; i++)
        if ((rc = check_material(p, i, err)))
            return rc;
    for (int i = 0; i < p->n_sections; i++)
        if ((rc = check_section(p, i, err)))
            return rc;
    return 0;
}

/* ---- writing --------------------------------------------------------------- */

/* Adds item to parent (under key, or appended when key is NULL); on failure
 * frees item, clears *ok and returns NULL. */
static cJSON *attach(cJSON *parent, const char *key, cJSON *item, bool *ok)
{
    bool added =
        item && parent &&
        (key ? cJSON_AddItemToObject(parent, key, item) : cJSON_AddItemToArray(parent, item));

    if (added)
        return item;
    cJSON_Delete(item);
    *ok = false;
    return NULL;
}

/* Shortest of %.15g..%.17g that reads back to the same double. cJSON's own
 * printer accepts a 1-ulp error (0.30000000000000004 prints as 0.3). */
static void put_num(cJSON *obj, const char *key, double v, bool *ok)
{
    char buf[40], *dp;
    char point = localeconv()->decimal_point[0];

    for (int prec = 15; prec <= 17; prec++) {
        snprintf(buf, sizeof buf, "%.*g", prec, v);
        if (strtod(buf, NULL) == v)
            break;
    }
    if (point != '.' && (dp = strchr(buf, point)))
        *dp = '.';
    attach(obj, key, cJSON_CreateRaw(buf), ok);
}

static void put_fields(cJSON *obj, const schema_t *s, const void *base, bool *ok)
{
    for (const field_t *f = s->fields; f < s->fields + s->n_fields; f++) {
        const char *src = (const char *)base + f->off;
        cJSON *pair;

        if (f->need == UNSET && field_is_zero(f, base))
            continue;
        switch (f->type) {
        case T_NUM:
            put_num(obj, f->key, *(const double *)src, ok);
            break;
        case T_INT:
            attach(obj, f->key, cJSON_CreateNumber(*(const int *)src), ok);
            break;
        case T_BOOL:
            attach(obj, f->key, cJSON_CreateBool(*(const bool *)src), ok);
            break;
        case T_PAIR:
            pair = attach(obj, f->key, cJSON_CreateArray(), ok);
            put_num(pair, NULL, ((const double *)src)[0], ok);
            put_num(pair, NULL, ((const double *)src)[1], ok);
            break;
        }
    }
}

static void put_str(cJSON *obj, const char *key, const char *s, bool *ok)
{
    attach(obj, key, cJSON_CreateString(s), ok);
}

char *plant_to_json(const plant_t *p)
{
    cJSON *root, *arr, *o, *h;
    char *text = NULL;
    bool ok = true;

    if (plant_validate(p, NULL) || !(root = cJSON_CreateObject()))
        return NULL;
    put_str(root, "name", p->name, &ok);
    put_fields(root, &top_schema, p, &ok);
    arr = attach(root, "elements", cJSON_CreateArray(), &ok);
    for (int i = 0; i < p->n_elements; i++) {
        const plant_element_t *e = &p->elements[i];
        o = attach(arr, NULL, cJSON_CreateObject(), &ok);
        put_str(o, "name", e->name, &ok);
        put_str(o, "type", kind_schema(e->kind)->what, &ok);
        put_fields(o, kind_schema(e->kind), e, &ok);
    }
    arr = attach(root, "bodies", cJSON_CreateArray(), &ok);
    for (int i = 0; i < p->n_bodies; i++) {
        o = attach(arr, NULL, cJSON_CreateObject(), &ok);
        put_str(o, "name", p->bodies[i].name, &ok);
        put_fields(o, &body_schema, &p->bodies[i], &ok);
    }
    arr = attach(root, "gears", cJSON_CreateArray(), &ok);
    for (int g = 0; g < p->n_gears; g++) {
        o = attach(arr, NULL, cJSON_CreateObject(), &ok);
        put_fields(o, &gear_schema, &p->gears[g], &ok);
        h = attach(o, "housing", cJSON_CreateObject(), &ok);
        put_str(h, "support", p->gears[g].support == HOUSING_ELASTIC ? "elastic" : "rigid", &ok);
        put_fields(h, &housing_schema, &p->gears[g], &ok);
    }
    o = attach(root, "torque_meters", cJSON_CreateObject(), &ok);
    put_str(o, "input", p->elements[p->tm_input].name, &ok);
    put_str(o, "output", p->elements[p->tm_output].name, &ok);
    put_str(root, "tool", p->bodies[p->tool].name, &ok);
    if (p->has_motor) {
        o = attach(root, "motor", cJSON_CreateObject(), &ok);
        put_fields(o, &motor_schema, &p->motor, &ok);
    }
    arr = attach(root, "materials", cJSON_CreateArray(), &ok);
    for (int i = 0; i < p->n_materials; i++) {
        o = attach(arr, NULL, cJSON_CreateObject(), &ok);
        put_str(o, "name", p->materials[i].name, &ok);
        put_fields(o, &material_schema, &p->materials[i], &ok);
        put_str(o, "below_endurance_limit", below_names[p->materials[i].below], &ok);
    }
    arr = attach(root, "sections", cJSON_CreateArray(), &ok);
    for (int i = 0; i < p->n_sections; i++) {
        const plant_section_t *s = &p->sections[i];
        o = attach(arr, NULL, cJSON_CreateObject(), &ok);
        put_str(o, "name", s->name, &ok);
        put_str(o, "element", p->elements[s->element].name, &ok);
        put_str(o, "torque", torque_names[s->torque], &ok);
        put_fields(o, &section_schema, s, &ok);
        put_str(o, "material", p->materials[s->material].name, &ok);
    }
    if (ok)
        text = cJSON_Print(root);
    cJSON_Delete(root);
    return text;
}

/* ---- rigid-body quantities ------------------------------------------------- */

double plant_junction_x(const plant_t *p, int j)
{
    double x = 0;

    for (int i = 0; i < j && i < p->n_elements; i++)
        x += p->elements[i].length;
    return x;
}

double plant_elem_rho_j(const plant_element_t *e)
{
    return e->kind == PLANT_SHAFT ? e->density * (e->J_E + e->J_I) : 0;
}

int plant_gear_at(const plant_t *p, int j)
{
    for (int g = 0; g < p->n_gears; g++)
        if (p->gears[g].at == j)
            return g;
    return -1;
}

/* Fixed ring: omega_C = omega_S / kappa, kappa = 1 + rR/rS (Willis, eq. 2a). */
double plant_speed_ratio(const plant_t *p, int j)
{
    double r = 1;

    for (int g = 0; g < p->n_gears; g++)
        if (p->gears[g].at <= j)
            r /= 1 + p->gears[g].r_rs;
    return r;
}

/* Kinetic energy sum I_k (r_k omega_0)^2 / 2 = I_red omega_0^2 / 2. Element i
 * turns with the carrier side of junction i, so both hubs of a coupling use
 * the coupling's ratio (a right hub at a gear junction sits on the sun). */
double plant_reduced_inertia(const plant_t *p)
{
    double total = 0, r;

    for (int i = 0; i < p->n_elements; i++) {
        const plant_element_t *e = &p->elements[i];
        r = plant_speed_ratio(p, i);
        if (e->kind == PLANT_SHAFT)
            total += plant_elem_rho_j(e) * e->length * r * r;
        else
            total += (e->hub_inertia[0] + e->hub_inertia[1]) * r * r;
    }
    for (int i = 0; i < p->n_bodies; i++) {
        r = plant_speed_ratio(p, p->bodies[i].at);
        total += p->bodies[i].inertia * r * r;
    }
    for (int g = 0; g < p->n_gears; g++) {
        const plant_gear_t *gr = &p->gears[g];
        double rs = plant_speed_ratio(p, gr->at - 1), rc = plant_speed_ratio(p, gr->at);
        total += gr->sun_inertia * rs * rs + gr->carrier_inertia * rc * rc;
    }
    return total;
}
