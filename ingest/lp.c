/* InfluxDB 1.x line protocol (ingest_lp in ingest/ingest.h):
 *     measurement[,tag=value...] field=value[,field=value...] [timestamp]
 * One pass over the text, no allocation per line or field: keys are looked
 * up through a per-position cache (a DAQ sends the same keys in the same
 * order on every line) in front of the map's hash table, a line that starts
 * with the previous line's measurement and tags skips their parse, numbers
 * are read in the pass that finds their end (fast_float, else
 * ingest_number), and samples go straight into the caller's batch. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
#include "ingest/ingest.h"
#include "ingest/internal.h"

#define LP_CACHE 64 /* field positions whose key lookup is remembered */

typedef struct {
    const char *key; /* raw key bytes in the text; NULL: empty slot */
    size_t len;
    const chanmap_entry_t *e; /* NULL: unknown */
} lp_slot_t;

typedef struct {
    uint32_t line; /* the line the key was seen in (0: free) */
    uint32_t len;
    const char *p;
} lp_ukey_t;

typedef struct {
    ictx_t c;
    uint32_t *seen; /* per map entry: the last line that gave it */
    lp_slot_t cache[LP_CACHE];
    lp_ukey_t *uk; /* keys without an entry in the current line: a set */
    size_t uk_cap, uk_n;
    uint32_t uk_line;
    const char *series; /* the previous line's measurement and tags, checked */
    size_t series_len;
    bool series_emit;
    const char *meas; /* the measurement to read, NULL: all */
    size_t meas_len;
    int64_t ts_div; /* time stamp units per second */
    const char *unit;
} lp_t;

/* bytes that end or escape a key (tag key, tag value, field key) */
static const unsigned char key_special[256] = {
    ['\\'] = 1, ['='] = 1, [','] = 1, [' '] = 1, ['\t'] = 1};
/* bytes that end a field value that is no string */
static const unsigned char value_end[256] = {[','] = 1, [' '] = 1, ['\t'] = 1};

static inline bool blank(char c)
{
    return c == ' ' || c == '\t';
}

__attribute__((format(printf, 4, 5))) static int fail(lp_t *L, int rc, uint32_t line,
                                                      const char *fmt, ...)
{
    char msg[384];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    td_why(L->c.why, L->c.why_len, "line %u: %s", line, msg);
    return rc;
}

static void where_line(const ictx_t *c, const ingest_sample_t *s, char *out, size_t n)
{
    (void)c;
    snprintf(out, n, "line %u", s->where);
}

/* The end of a key starting at p: the first unescaped '=', ',' or blank, or
 * e. *esc is set when a backslash was seen. */
static inline const char *scan_key(const char *p, const char *e, bool *esc)
{
    for (;;) {
        while (p < e && !key_special[(unsigned char)*p])
            p++;
        if (p < e && *p == '\\') {
            *esc = true;
            p += p + 1 < e ? 2 : 1;
            continue;
        }
        return p;
    }
}

/* Unescapes a key (\, \= and "\ " lose their backslash; any other stays)
 * into out[CHANMAP_NAME_MAX + 1]; returns its length, or SIZE_MAX when it
 * is longer than CHANMAP_NAME_MAX (then out holds the first bytes). */
static size_t unescape_key(const char *k, size_t n, char *out, bool measurement)
{
    size_t w = 0;
    for (size_t i = 0; i < n; i++) {
        char ch = k[i];
        if (ch == '\\' && i + 1 < n &&
            (k[i + 1] == ',' || k[i + 1] == ' ' || (!measurement && k[i + 1] == '=')))
            ch = k[++i];
        if (w == CHANMAP_NAME_MAX)
            return SIZE_MAX;
        out[w++] = ch;
    }
    out[w] = '\0';
    return w;
}

/* Whether the raw measurement m[0..n) unescapes to want[0..wn). */
static bool measurement_is(const char *m, size_t n, const char *want, size_t wn)
{
    size_t w = 0;
    for (size_t i = 0; i < n; i++, w++) {
        char ch = m[i];
        if (ch == '\\' && i + 1 < n && (m[i + 1] == ',' || m[i + 1] == ' '))
            ch = m[++i];
        if (w >= wn || want[w] != ch)
            return false;
    }
    return w == wn;
}

/* Adds an unknown key to the line's set; false if it is there already. */
static int ukey_add(lp_t *L, const char *k, size_t n, uint32_t line, bool *dup)
{
    *dup = false;
    if (L->uk_line != line) {
        L->uk_line = line;
        L->uk_n = 0;
    }
    if (2 * (L->uk_n + 1) > L->uk_cap) { /* grow: the set holds this line's keys only */
        size_t cap = L->uk_cap ? 2 * L->uk_cap : 64;
        lp_ukey_t *uk = calloc(cap, sizeof *uk);
        if (!uk) {
            td_why(L->c.why, L->c.why_len, "out of memory");
            return TD_ENOMEM;
        }
        for (size_t i = 0; i < L->uk_cap; i++) {
            if (L->uk[i].line != line)
                continue;
            size_t s = ingest_hash(L->uk[i].p, L->uk[i].len) & (cap - 1);
            while (uk[s].line == line)
                s = (s + 1) & (cap - 1);
            uk[s] = L->uk[i];
        }
        free(L->uk);
        L->uk = uk;
        L->uk_cap = cap;
    }
    /* slots of earlier lines count as free */
    for (size_t s = ingest_hash(k, n) & (L->uk_cap - 1);; s = (s + 1) & (L->uk_cap - 1)) {
        lp_ukey_t *u = &L->uk[s];
        if (u->line != line) {
            *u = (lp_ukey_t){.line = line, .len = (uint32_t)n, .p = k};
            L->uk_n++;
            return 0;
        }
        if (u->len == n && memcmp(u->p, k, n) == 0) {
            *dup = true;
            return 0;
        }
    }
}

typedef enum { V_FLOAT, V_INT, V_UINT, V_BOOL, V_STRING } vkind_t;

static const double pow10_neg[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                     1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                                     1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

/* The float forms a DAQ writes ("-120.5", "0.000123", "1.5e-05"), read in
 * the same pass that finds the value's end: at most 19 digits and a
 * decimal exponent within +-22, so that Clinger's one-operation rounding
 * is exact (as in ingest_number). Returns the end, or NULL for anything
 * else, which lp_value then reads. */
static inline const char *fast_float(const char *p, const char *e, double *v)
{
    bool neg = *p == '-';
    p += neg;
    uint64_t m = 0;
    const char *d0 = p;
    while (p < e && (unsigned)(*p - '0') < 10)
        m = m * 10 + (unsigned)(*p++ - '0');
    size_t nd = (size_t)(p - d0);
    int ex = 0;
    if (p < e && *p == '.') {
        const char *f0 = ++p;
        while (p < e && (unsigned)(*p - '0') < 10)
            m = m * 10 + (unsigned)(*p++ - '0');
        ex = -(int)(p - f0);
        nd += (size_t)(p - f0);
    }
    if (nd == 0 || nd > 19)
        return NULL;
    if (p < e && (*p == 'e' || *p == 'E')) {
        p++;
        bool eneg = p < e && *p == '-';
        p += p < e && (*p == '-' || *p == '+');
        const char *x0 = p;
        int x = 0;
        while (p < e && (unsigned)(*p - '0') < 10 && p - x0 < 4)
            x = x * 10 + (*p++ - '0');
        if (p == x0)
            return NULL;
        ex += eneg ? -x : x;
    }
    if ((p < e && !value_end[(unsigned char)*p]) || m > (1ull << 53) || ex < -22 || ex > 22)
        return NULL;
    double d = (double)m;
    d = ex >= 0 ? d * pow10_neg[ex] : d / pow10_neg[-ex];
    *v = neg ? -d : d;
    return p;
}

/* Reads the field value at p (p < e); *end is set past it. 0 with *kind
 * and (for numbers) *v; otherwise the refusal, with why naming key. */
static int lp_value(lp_t *L, const char *p, const char *e, uint32_t line, const char *key, int kl,
                    const char **end, vkind_t *kind, double *v)
{
    if (*p == '"') {
        const char *q = p + 1;
        while (q < e && *q != '"')
            q += *q == '\\' && q + 1 < e ? 2 : 1;
        if (q >= e)
            return fail(L, TD_EPARSE, line, "field %.*s: the string has no closing '\"'", kl, key);
        q++;
        if (q < e && !value_end[(unsigned char)*q])
            return fail(L, TD_EPARSE, line, "field %.*s: unexpected '%c' after the string", kl, key,
                        *q);
        *end = q;
        *kind = V_STRING;
        return 0;
    }
    const char *q = fast_float(p, e, v);
    if (q) {
        *end = q;
        *kind = V_FLOAT;
        return 0;
    }
    q = p;
    while (q < e && !value_end[(unsigned char)*q])
        q++;
    *end = q;
    size_t n = (size_t)(q - p);
    if (n == 0)
        return fail(L, TD_EPARSE, line, "field %.*s: no value after '='", kl, key);
    int tl = (int)(n > 40 ? 40 : n);
    char last = p[n - 1];
    if (last == 'i' || last == 'u') { /* 12i, -12i, 12u */
        const char *d = p;
        bool neg = last == 'i' && *d == '-';
        d += neg;
        uint64_t x = 0;
        bool over = false;
        if (d == p + n - 1)
            goto not_a_value;
        for (; d < p + n - 1; d++) {
            unsigned dg = (unsigned)(*d - '0');
            if (dg > 9)
                goto not_a_value;
            over |= x > (UINT64_MAX - dg) / 10;
            x = x * 10 + dg;
        }
        if (last == 'i' && x > (neg ? (uint64_t)INT64_MAX + 1 : (uint64_t)INT64_MAX))
            over = true;
        if (over)
            return fail(L, TD_EINVAL, line, "field %.*s: %.*s is out of the range of a%s integer",
                        kl, key, tl, p, last == 'i' ? " 64-bit" : "n unsigned 64-bit");
        *v = neg ? -(double)x : (double)x;
        *kind = last == 'i' ? V_INT : V_UINT;
        return 0;
    }
    int rc = ingest_number(p, n, v);
    if (rc == 0) {
        *kind = V_FLOAT;
        return 0;
    }
    if (rc == TD_EINVAL)
        return fail(L, TD_EINVAL, line, "field %.*s: %.*s is not a finite number", kl, key, tl, p);
    if (rc == TD_ERANGE)
        return fail(L, TD_EINVAL, line, "field %.*s: %.*s is beyond the range of a double", kl, key,
                    tl, p);
    static const char *const bools[] = {"t", "T", "true",  "True",  "TRUE",
                                        "f", "F", "false", "False", "FALSE"};
    for (size_t i = 0; i < sizeof bools / sizeof bools[0]; i++)
        if (strlen(bools[i]) == n && !memcmp(bools[i], p, n)) {
            *kind = V_BOOL;
            *v = i < 5;
            return 0;
        }
not_a_value:
    return fail(L, TD_EPARSE, line,
                "field %.*s: '%.*s' is not a value (a number, 12i, 12u, true, false or "
                "a \"string\")",
                kl, key, tl, p);
}

/* The entry of the key k[0..kl) (raw, escaped when esc). */
static const chanmap_entry_t *lookup(lp_t *L, const char *k, size_t kl, bool esc, char *name,
                                     size_t *name_len)
{
    if (!esc) {
        *name_len = kl;
        return chanmap_find(L->c.map, k, kl);
    }
    size_t n = unescape_key(k, kl, name, false);
    *name_len = n == SIZE_MAX ? CHANMAP_NAME_MAX : n;
    return n == SIZE_MAX ? NULL : chanmap_find(L->c.map, name, n);
}

/* The time of integer stamp ts in units of 1/div s, without losing the
 * fraction to a double's 53 bits before the division. */
static double stamp_time(int64_t ts, int64_t div)
{
    if (div == 1)
        return (double)ts;
    int64_t sec = ts / div, rem = ts % div;
    return (double)sec + (double)rem / (double)div;
}

static int lp_line(lp_t *L, const char *p, const char *e, uint32_t line)
{
    ictx_t *c = &L->c;
    while (p < e && blank(*p))
        p++;
    if (p == e || *p == '#')
        return 0;
    bool emit;
    const char *m0 = p;
    if (L->series && (size_t)(e - p) > L->series_len && blank(p[L->series_len]) &&
        memcmp(p, L->series, L->series_len) == 0) {
        /* the same measurement and tags as the line before: the same verdict */
        p += L->series_len;
        emit = L->series_emit;
        goto fields;
    }
    /* measurement: \, and "\ " are escapes */
    while (p < e && *p != ',' && !blank(*p))
        p += *p == '\\' && p + 1 < e ? 2 : 1;
    if (p == m0)
        return fail(L, TD_EPARSE, line, "no measurement before ','");
    emit = !L->meas || measurement_is(m0, (size_t)(p - m0), L->meas, L->meas_len);
    /* tags: checked, not used */
    while (p < e && *p == ',') {
        const char *k0 = ++p;
        bool esc = false;
        p = scan_key(p, e, &esc);
        int kl = (int)(p - k0 > 64 ? 64 : p - k0);
        if (p == k0)
            return fail(L, TD_EPARSE, line, "empty tag key");
        if (p == e || *p != '=')
            return fail(L, TD_EPARSE, line, "tag %.*s has no value (expected key=value)", kl, k0);
        const char *v0 = ++p;
        p = scan_key(p, e, &esc);
        if (p == v0 || (p < e && *p == '='))
            return fail(L, TD_EPARSE, line,
                        p == v0 ? "tag %.*s has an empty value"
                                : "tag %.*s: an '=' in a tag value must be escaped (\\=)",
                        kl, k0);
    }
    if (p < e) { /* at a blank: remembered for the next line */
        L->series = m0;
        L->series_len = (size_t)(p - m0);
        L->series_emit = emit;
    }
fields:
    while (p < e && blank(*p))
        p++;
    if (p == e)
        return fail(L, TD_EPARSE, line,
                    "no fields (expected 'measurement[,tag=value...] field=value[,...] "
                    "[timestamp]')");
    /* fields */
    size_t first = c->out->n;
    for (int j = 0;; j++) {
        const char *k0 = p;
        bool esc = false;
        lp_slot_t *slot = j < LP_CACHE && emit ? &L->cache[j] : NULL;
        bool hit = slot && slot->key && slot->len < (size_t)(e - p) && p[slot->len] == '=' &&
                   memcmp(slot->key, p, slot->len) == 0;
        if (hit) /* the key at this position on the line before: no scan, no lookup */
            p += slot->len;
        else
            p = scan_key(p, e, &esc);
        size_t kn = (size_t)(p - k0);
        int kl = (int)(kn > 64 ? 64 : kn);
        if (kn == 0)
            return fail(L, TD_EPARSE, line, "empty field key");
        if (p == e || *p != '=')
            return fail(L, TD_EPARSE, line, "field %.*s has no value (expected key=value)", kl, k0);
        p++;
        if (p == e || value_end[(unsigned char)*p])
            return fail(L, TD_EPARSE, line, "field %.*s: no value after '='", kl, k0);
        const chanmap_entry_t *ent = NULL;
        bool fresh = true; /* a key not seen at this position on the previous line */
        char name[CHANMAP_NAME_MAX + 1];
        size_t name_len = 0;
        if (emit) {
            if (hit) {
                ent = slot->e;
                fresh = false;
            } else {
                ent = lookup(L, k0, kn, esc, name, &name_len);
                if (slot)
                    *slot = (lp_slot_t){.key = k0, .len = kn, .e = ent};
            }
        }
        /* a key twice in one line */
        if (ent) {
            if (L->seen[ent->id] == line)
                return fail(L, TD_EPARSE, line, "field %.*s given twice", kl, k0);
            L->seen[ent->id] = line;
        } else {
            bool dup;
            int rc = ukey_add(L, k0, kn, line, &dup);
            if (rc)
                return rc;
            if (dup)
                return fail(L, TD_EPARSE, line, "field %.*s given twice", kl, k0);
        }
        const char *q = p;
        vkind_t kind = V_FLOAT;
        double v = 0;
        int rc = lp_value(L, p, e, line, k0, kl, &q, &kind, &v);
        if (rc)
            return rc;
        if (emit && ent && ent->ch >= 0) {
            if (kind == V_STRING || kind == V_BOOL)
                return fail(L, TD_EINVAL, line, "field %.*s: %s%.*s is not a number", kl, k0,
                            kind == V_STRING ? "the string " : "the boolean ",
                            (int)(q - p > 40 ? 40 : q - p), p);
            double x;
            if (!ictx_map(ent, v, &x)) {
                char at[96];
                snprintf(at, sizeof at, "line %u: field %.*s", line, kl, k0);
                return ictx_bad_value(c, at, ent, p, (size_t)(q - p), v);
            }
            rc = ictx_push(c, 0, ent->ch, x, line, j);
            if (rc)
                return rc;
        } else if (emit && ent) {
            c->rep->ignored++;
        } else if (emit) {
            c->rep->unknown++;
            if (fresh) {
                if (esc)
                    rc = ictx_unknown(c, name, name_len);
                else
                    rc = ictx_unknown(c, k0, kn);
            }
            if (rc)
                return fail(L, TD_EINVAL, line,
                            "field %.*s: unknown channel (strict: every field must be mapped)", kl,
                            k0);
        }
        p = q;
        if (p < e && *p == ',') {
            p++;
            continue;
        }
        break;
    }
    if (!emit)
        c->rep->skipped++;
    /* the time stamp */
    while (p < e && blank(*p))
        p++;
    double t = c->o->now;
    if (p < e) {
        const char *t0 = p;
        while (p < e && !blank(*p))
            p++;
        size_t tn = (size_t)(p - t0);
        int tl = (int)(tn > 40 ? 40 : tn);
        const char *d = t0 + (*t0 == '-');
        uint64_t x = 0;
        bool over = false;
        if (d == p)
            return fail(L, TD_EPARSE, line, "timestamp '%.*s' is not an integer", tl, t0);
        for (; d < p; d++) {
            unsigned dg = (unsigned)(*d - '0');
            if (dg > 9)
                return fail(L, TD_EPARSE, line, "timestamp '%.*s' is not an integer", tl, t0);
            over |= x > ((uint64_t)INT64_MAX + 1 - dg) / 10;
            x = x * 10 + dg;
        }
        if (over || (*t0 != '-' && x > (uint64_t)INT64_MAX))
            return fail(L, TD_EINVAL, line,
                        "timestamp %.*s is out of the range of a 64-bit integer", tl, t0);
        int64_t ts = *t0 == '-' ? (int64_t)(0 - x) : (int64_t)x;
        t = stamp_time(ts, L->ts_div);
        while (p < e && blank(*p))
            p++;
        if (p < e)
            return fail(L, TD_EPARSE, line, "unexpected '%.*s' after the timestamp",
                        (int)(e - p > 40 ? 40 : e - p), p);
        if (!ictx_time_ok(c, t)) {
            char at[32], what[96];
            snprintf(at, sizeof at, "line %u", line);
            snprintf(what, sizeof what, "timestamp %.*s %s", tl, t0, L->unit);
            return ictx_bad_time(c, t, at, what);
        }
    }
    for (size_t i = first; i < c->out->n; i++)
        c->out->s[i].t = t;
    return 0;
}

int ingest_lp(const chanmap_t *map, const char *text, size_t len, const ingest_opts_t *o,
              ingest_batch_t *out, ingest_report_t *rep, char *why, size_t why_len)
{
    ingest_report_t local;
    lp_t L;
    memset(&L, 0, sizeof L);
    int rc = ictx_begin(&L.c, map, o, out, rep, &local, why, why_len);
    if (rc)
        return rc;
    L.c.where = where_line;
    static const int64_t div[] = {1000000000, 1000000, 1000, 1};
    static const char *const unit[] = {"ns", "us", "ms", "s"};
    L.ts_div = div[o->precision];
    L.unit = unit[o->precision];
    if (o->measurement && o->measurement[0]) {
        L.meas = o->measurement;
        L.meas_len = strlen(o->measurement);
    }
    if (!text && len) {
        td_why(why, why_len, "ingest: no text");
        return ictx_end(&L.c, TD_EINVAL);
    }
    rc = ictx_check_text(&L.c, text, len);
    if (rc)
        return ictx_end(&L.c, rc);
    L.seen = calloc((size_t)chanmap_count(map), sizeof *L.seen);
    if (!L.seen) {
        td_why(why, why_len, "out of memory");
        return ictx_end(&L.c, TD_ENOMEM);
    }
    size_t pos = 0;
    uint32_t line = 0;
    while (pos < len && rc == 0) {
        const char *s = text + pos;
        const char *nl = memchr(s, '\n', len - pos);
        size_t n = nl ? (size_t)(nl - s) : len - pos;
        pos += n + (nl != NULL);
        if (line == UINT32_MAX - 1) {
            td_why(why, why_len, "more than %u lines", UINT32_MAX - 1);
            rc = TD_ETOOBIG;
            break;
        }
        line++;
        if (n && s[n - 1] == '\r')
            n--;
        rc = lp_line(&L, s, s + n, line);
    }
    L.c.rep->lines = line;
    free(L.seen);
    free(L.uk);
    return ictx_end(&L.c, rc);
}
