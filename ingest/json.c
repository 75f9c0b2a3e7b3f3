/* JSON batches (ingest_json in ingest/ingest.h), columnar or a list of
 * sample objects, read by the strict front end of common/json.h (duplicate
 * keys, trailing data, invalid UTF-8 and non-finite numbers are refused
 * there) and walked with cJSON. Messages name JSON paths as json.h does. */
#include <ctype.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>

#include "common/err.h"
#include "common/json.h"
#include "ingest/ingest.h"
#include "ingest/internal.h"

#define RATE_MAX_HZ 1e9

typedef struct {
    ictx_t c;
    bool columnar;
    const char **keys; /* columnar: channel names by position */
    int nkeys;
} js_t;

__attribute__((format(printf, 3, 4))) static int fail(js_t *J, int rc, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    if (J->c.why && J->c.why_len)
        vsnprintf(J->c.why, J->c.why_len, fmt, ap);
    va_end(ap);
    return rc;
}

/* ".name" or, for a name jq would quote, "[\"a b\"]" */
static void path_key(char *out, size_t n, const char *name)
{
    bool plain = isalpha((unsigned char)name[0]) || name[0] == '_';
    for (const char *p = name; plain && *p; p++)
        plain = isalnum((unsigned char)*p) || *p == '_';
    if (plain) {
        snprintf(out, n, ".%.64s", name);
        return;
    }
    buf_t b = BUF_INIT;
    buf_json_strn(&b, name, strnlen(name, 64));
    snprintf(out, n, "[%s]", buf_str(&b));
    buf_reset(&b);
}

static void where_json(const ictx_t *c, const ingest_sample_t *s, char *out, size_t n)
{
    const js_t *J = (const js_t *)c;
    if (J->columnar && s->col < J->nkeys) {
        char k[96];
        path_key(k, sizeof k, J->keys[s->col]);
        snprintf(out, n, ".channels%s[%u]", k, s->where);
    } else {
        snprintf(out, n, "[%u]", s->where);
    }
}

static const char *type_name(const cJSON *v)
{
    if (cJSON_IsString(v))
        return "a string";
    if (cJSON_IsBool(v))
        return "a boolean";
    if (cJSON_IsArray(v))
        return "an array";
    if (cJSON_IsObject(v))
        return "an object";
    return "a value";
}

/* The path of value i of channel name: ".channels.x[3]" (columnar) or
 * "[3].x" (list); only built for a message. */
static void value_path(const js_t *J, const char *name, uint32_t i, char *out, size_t n)
{
    char k[96];
    path_key(k, sizeof k, name);
    if (J->columnar)
        snprintf(out, n, ".channels%s[%u]", k, i);
    else
        snprintf(out, n, "[%u]%s", i, k);
}

/* The entry of a channel name, NULL when unknown. */
static const chanmap_entry_t *entry_of(const js_t *J, const char *name)
{
    size_t nl = strlen(name);
    return nl <= CHANMAP_NAME_MAX ? chanmap_find(J->c.map, name, nl) : NULL;
}

/* Value v of channel name (entry e, NULL when unknown) at time t: element
 * i of the list, or value i of the channel at position col. */
static int one_value(js_t *J, const chanmap_entry_t *e, const char *name, const cJSON *v, double t,
                     uint32_t i, int col)
{
    ictx_t *c = &J->c;
    if (cJSON_IsNull(v))
        return 0;
    char at[160];
    if (!e) {
        c->rep->unknown++;
        if (ictx_unknown(c, name, strlen(name))) {
            value_path(J, name, i, at, sizeof at);
            return fail(J, TD_EINVAL, "%s: unknown channel (strict: every channel must be mapped)",
                        at);
        }
        return 0;
    }
    if (e->ch < 0) {
        c->rep->ignored++;
        return 0;
    }
    if (!cJSON_IsNumber(v)) {
        value_path(J, name, i, at, sizeof at);
        return fail(J, TD_EINVAL, "%s: %s is not a number", at, type_name(v));
    }
    if (!ictx_time_ok(c, t)) {
        char ts[32], what[64];
        ingest_fmt_num(t, ts);
        snprintf(what, sizeof what, "t = %s", ts);
        value_path(J, name, i, at, sizeof at);
        return ictx_bad_time(c, t, at, what);
    }
    double x;
    if (!ictx_map(e, v->valuedouble, &x)) {
        char at2[200], ts[32];
        ingest_fmt_num(t, ts);
        value_path(J, name, i, at, sizeof at);
        snprintf(at2, sizeof at2, "%s (t = %s)", at, ts);
        return ictx_bad_value(c, at2, e, NULL, 0, v->valuedouble);
    }
    return ictx_push(c, t, e->ch, x, i, col);
}

/* [{"t": ..., "<name>": value, ...}, ...] */
static int read_list(js_t *J, const cJSON *root)
{
    ictx_t *c = &J->c;
    uint32_t i = 0;
    for (const cJSON *o = root->child; o; o = o->next, i++) {
        c->rep->lines++;
        if (!cJSON_IsObject(o))
            return fail(J, TD_EINVAL,
                        "[%u]: expected a sample object {\"t\": <Unix s>, ...}, got %s", i,
                        type_name(o));
        const cJSON *tj = cJSON_GetObjectItemCaseSensitive(o, "t");
        if (!tj)
            return fail(J, TD_EINVAL, "[%u].t: missing (the time of the sample, Unix s)", i);
        if (!cJSON_IsNumber(tj))
            return fail(J, TD_EINVAL, "[%u].t: expected a number (Unix s), got %s", i,
                        type_name(tj));
        double t = tj->valuedouble;
        if (!ictx_time_ok(c, t)) {
            char at[32], ts[32], what[64];
            snprintf(at, sizeof at, "[%u].t", i);
            ingest_fmt_num(t, ts);
            snprintf(what, sizeof what, "%s", ts);
            return ictx_bad_time(c, t, at, what);
        }
        int col = 0;
        for (const cJSON *v = o->child; v; v = v->next, col++) {
            if (v == tj)
                continue;
            int rc = one_value(J, entry_of(J, v->string), v->string, v, t, i, col);
            if (rc)
                return rc;
        }
    }
    return 0;
}

/* {"t0": ..., "rate_hz": ..., "channels": {"<name>": [...], ...}} */
static int read_columnar(js_t *J, const cJSON *root)
{
    ictx_t *c = &J->c;
    const cJSON *t0 = NULL, *rate = NULL, *chans = NULL;
    for (const cJSON *k = root->child; k; k = k->next) {
        if (!strcmp(k->string, "t0"))
            t0 = k;
        else if (!strcmp(k->string, "rate_hz"))
            rate = k;
        else if (!strcmp(k->string, "channels"))
            chans = k;
        else {
            char p[96];
            path_key(p, sizeof p, k->string);
            return fail(J, TD_EINVAL,
                        "%s: unknown key (the columnar form has t0, rate_hz and "
                        "channels)",
                        p);
        }
    }
    if (!t0 || !rate || !chans)
        return fail(J, TD_EINVAL, ".%s: missing (the columnar form has t0, rate_hz and channels)",
                    !t0     ? "t0"
                    : !rate ? "rate_hz"
                            : "channels");
    if (!cJSON_IsNumber(t0))
        return fail(J, TD_EINVAL, ".t0: expected a number (Unix s), got %s", type_name(t0));
    if (!cJSON_IsNumber(rate) || !(rate->valuedouble > 0 && rate->valuedouble <= RATE_MAX_HZ))
        return fail(J, TD_EINVAL, ".rate_hz: expected a number in (0, %g] Hz", RATE_MAX_HZ);
    if (!cJSON_IsObject(chans))
        return fail(J, TD_EINVAL,
                    ".channels: expected an object {\"<name>\": [values], ...}, got %s",
                    type_name(chans));
    int n = cJSON_GetArraySize(chans);
    if (n > UINT16_MAX)
        return fail(J, TD_EINVAL, ".channels: more than %d channels", UINT16_MAX);
    J->keys = calloc(n > 0 ? (size_t)n : 1, sizeof *J->keys);
    if (!J->keys)
        return fail(J, TD_ENOMEM, "out of memory");
    J->nkeys = n;
    int col = 0;
    for (const cJSON *a = chans->child; a; a = a->next, col++) {
        J->keys[col] = a->string;
        char k[96];
        path_key(k, sizeof k, a->string);
        if (!cJSON_IsArray(a))
            return fail(J, TD_EINVAL, ".channels%s: expected an array of values, got %s", k,
                        type_name(a));
        const chanmap_entry_t *e = entry_of(J, a->string); /* once per channel */
        uint32_t i = 0;
        for (const cJSON *v = a->child; v; v = v->next, i++) {
            c->rep->lines++;
            double t = t0->valuedouble + (double)i / rate->valuedouble;
            int rc = one_value(J, e, a->string, v, t, i, col);
            if (rc)
                return rc;
        }
    }
    return 0;
}

int ingest_json(const chanmap_t *map, const char *text, size_t len, const ingest_opts_t *o,
                ingest_batch_t *out, ingest_report_t *rep, char *why, size_t why_len)
{
    ingest_report_t local;
    js_t J;
    memset(&J, 0, sizeof J);
    int rc = ictx_begin(&J.c, map, o, out, rep, &local, why, why_len);
    if (rc)
        return rc;
    J.c.where = where_json;
    char msg[256] = "";
    cJSON *root = json_parse_strict(text, len, msg, sizeof msg);
    if (!root) {
        rc = strcmp(msg, "out of memory") ? TD_EPARSE : TD_ENOMEM;
        td_why(why, why_len, "%s", msg);
        return ictx_end(&J.c, rc);
    }
    if (cJSON_IsArray(root)) {
        rc = read_list(&J, root);
    } else if (cJSON_IsObject(root)) {
        J.columnar = true;
        rc = read_columnar(&J, root);
    } else {
        rc = fail(&J, TD_EINVAL,
                  "expected an object {\"t0\", \"rate_hz\", \"channels\"} or an array of sample "
                  "objects, got %s",
                  cJSON_IsNumber(root) ? "a number" : type_name(root));
    }
    rc = ictx_end(&J.c, rc);
    free(J.keys);
    cJSON_Delete(root);
    return rc;
}
