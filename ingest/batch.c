/* What the ingest parsers share (ingest/internal.h) and the small parts of
 * ingest/ingest.h that are no parser: the sample batch, the options, the
 * Content-Type and precision names, the number reader, and the end of a
 * parse, which finds samples given twice. */
#include <ctype.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "common/err.h"
#include "ingest/ingest.h"
#include "ingest/internal.h"

void ingest_batch_clear(ingest_batch_t *b)
{
    if (b)
        b->n = 0;
}

void ingest_batch_free(ingest_batch_t *b)
{
    if (!b)
        return;
    free(b->s);
    b->s = NULL;
    b->n = b->cap = 0;
}

void ingest_opts_default(ingest_opts_t *o, double now)
{
    *o = (ingest_opts_t){.now = now,
                         .max_future_s = INGEST_FUTURE_DEFAULT_S,
                         .max_past_s = INGEST_PAST_DEFAULT_S,
                         .precision = INGEST_NS,
                         .max_samples = INGEST_MAX_SAMPLES_DEFAULT,
                         .strict = false,
                         .measurement = NULL};
}

/* ---- names ---- */

/* s[0..n) without blanks at either end */
static void trim(const char **s, size_t *n)
{
    while (*n && (**s == ' ' || **s == '\t')) {
        (*s)++;
        (*n)--;
    }
    while (*n && ((*s)[*n - 1] == ' ' || (*s)[*n - 1] == '\t'))
        (*n)--;
}

static bool word_is(const char *s, size_t n, const char *w)
{
    return strlen(w) == n && strncasecmp(s, w, n) == 0;
}

int ingest_format_of(const char *content_type, ingest_format_t *fmt, char *why, size_t why_len)
{
    const char *s = content_type ? content_type : "";
    const char *semi = strchr(s, ';');
    size_t n = semi ? (size_t)(semi - s) : strlen(s);
    const char *type = s;
    trim(&type, &n);
    if (n == 0 || word_is(type, n, "text/plain") ||
        word_is(type, n, "application/x-www-form-urlencoded"))
        *fmt = INGEST_LP;
    else if (word_is(type, n, "text/csv"))
        *fmt = INGEST_CSV;
    else if (word_is(type, n, "application/json"))
        *fmt = INGEST_JSON;
    else {
        td_why(why, why_len,
               "Content-Type '%.64s': expected text/plain (line protocol), text/csv or "
               "application/json",
               s);
        return TD_EMEDIA;
    }
    /* parameters: only a charset matters, and it must be UTF-8 (ASCII is a part of it) */
    while (semi) {
        const char *p = semi + 1;
        semi = strchr(p, ';');
        size_t pn = semi ? (size_t)(semi - p) : strlen(p);
        trim(&p, &pn);
        const char *eq = memchr(p, '=', pn);
        if (!eq)
            continue;
        const char *k = p, *v = eq + 1;
        size_t kn = (size_t)(eq - p), vn = pn - kn - 1;
        trim(&k, &kn);
        trim(&v, &vn);
        if (vn >= 2 && v[0] == '"' && v[vn - 1] == '"') {
            v++;
            vn -= 2;
        }
        if (word_is(k, kn, "charset") && !word_is(v, vn, "utf-8") && !word_is(v, vn, "utf8") &&
            !word_is(v, vn, "us-ascii")) {
            td_why(why, why_len, "Content-Type '%.64s': charset must be utf-8", s);
            return TD_EMEDIA;
        }
    }
    return 0;
}

int ingest_precision_of(const char *s, ingest_precision_t *p, char *why, size_t why_len)
{
    static const struct {
        const char *name;
        ingest_precision_t p;
    } names[] = {{"ns", INGEST_NS}, {"n", INGEST_NS},  {"us", INGEST_US},
                 {"u", INGEST_US},  {"ms", INGEST_MS}, {"s", INGEST_S}};
    for (size_t i = 0; s && i < sizeof names / sizeof names[0]; i++)
        if (!strcmp(s, names[i].name)) {
            *p = names[i].p;
            return 0;
        }
    td_why(why, why_len, "precision: expected ns, us, ms or s, got '%.16s'", s ? s : "");
    return TD_EINVAL;
}

/* ---- numbers ---- */

static const double pow10_exact[23] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,
                                       1e8,  1e9,  1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
                                       1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

#define NUMBER_MAX_LEN 64

int ingest_number(const char *s, size_t n, double *v)
{
    if (n == 0 || n > NUMBER_MAX_LEN)
        return TD_EPARSE;
    const char *p = s, *e = s + n;
    bool neg = false;
    if (*p == '+' || *p == '-')
        neg = *p++ == '-';
    uint64_t m = 0; /* the significant digits read, at most 19 */
    int nd = 0, ex = 0;
    bool inexact = false; /* a non-zero digit beyond the 19th */
    const char *d0 = p;
    for (; p < e && (unsigned)(*p - '0') < 10; p++) {
        unsigned d = (unsigned)(*p - '0');
        if (nd < 19) {
            if (m || d) {
                m = m * 10 + d;
                nd++;
            }
        } else {
            ex++;
            inexact |= d != 0;
        }
    }
    size_t ip = (size_t)(p - d0), fp = 0;
    if (p < e && *p == '.') {
        const char *f0 = ++p;
        for (; p < e && (unsigned)(*p - '0') < 10; p++) {
            unsigned d = (unsigned)(*p - '0');
            if (nd < 19) {
                if (m || d) {
                    m = m * 10 + d;
                    nd++;
                }
                ex--;
            } else {
                inexact |= d != 0;
            }
        }
        fp = (size_t)(p - f0);
    }
    if (ip + fp == 0) {
        size_t wn = (size_t)(e - d0);
        if (word_is(d0, wn, "nan") || word_is(d0, wn, "inf") || word_is(d0, wn, "infinity"))
            return TD_EINVAL;
        return TD_EPARSE;
    }
    if (p < e && (*p == 'e' || *p == 'E')) {
        p++;
        bool eneg = false;
        if (p < e && (*p == '+' || *p == '-'))
            eneg = *p++ == '-';
        const char *x0 = p;
        int x = 0;
        for (; p < e && (unsigned)(*p - '0') < 10; p++)
            if (x < 100000)
                x = x * 10 + (*p - '0');
        if (p == x0)
            return TD_EPARSE;
        ex += eneg ? -x : x;
    }
    if (p != e)
        return TD_EPARSE;
    if (m == 0) {
        *v = neg ? -0.0 : 0.0;
        return 0;
    }
    /* Clinger's fast path: m and 10^|ex| are exact doubles, so one IEEE
     * multiplication or division rounds correctly */
    if (!inexact && m <= (1ull << 53) && ex >= -22 && ex <= 22) {
        double d = (double)m;
        d = ex >= 0 ? d * pow10_exact[ex] : d / pow10_exact[-ex];
        *v = neg ? -d : d;
        return 0;
    }
    char tmp[NUMBER_MAX_LEN + 1];
    memcpy(tmp, s, n);
    tmp[n] = '\0';
    double d = strtod(tmp, NULL); /* the grammar above is a subset of strtod's */
    if (isinf(d))
        return TD_ERANGE;
    *v = d;
    return 0;
}

void ingest_fmt_num(double v, char out[32])
{
    snprintf(out, 32, "%.15g", v);
    if (strtod(out, NULL) != v)
        snprintf(out, 32, "%.17g", v);
}

uint64_t ingest_hash(const char *s, size_t n)
{
    uint64_t h = 0x9e3779b97f4a7c15ull ^ n;
    while (n >= 8) {
        uint64_t w;
        memcpy(&w, s, 8);
        h = (h ^ w) * 0xff51afd7ed558ccdull;
        h ^= h >> 32;
        s += 8;
        n -= 8;
    }
    if (n) {
        uint64_t w = 0;
        memcpy(&w, s, n);
        h = (h ^ w) * 0xc4ceb9fe1a85ec53ull;
    }
    h ^= h >> 29;
    h *= 0xbf58476d1ce4e5b9ull;
    h ^= h >> 32;
    return h;
}

/* ---- the parse context ---- */

int ictx_begin(ictx_t *c, const chanmap_t *map, const ingest_opts_t *o, ingest_batch_t *out,
               ingest_report_t *rep, ingest_report_t *local, char *why, size_t why_len)
{
    if (why && why_len)
        why[0] = '\0';
    *c = (ictx_t){
        .map = map, .o = o, .out = out, .rep = rep ? rep : local, .why = why, .why_len = why_len};
    memset(c->rep, 0, sizeof *c->rep);
    c->rep->t_min = c->rep->t_max = NAN;
    if (!map || !o || !out) {
        td_why(why, why_len, "ingest: no map, options or batch");
        return TD_EINVAL;
    }
    c->n0 = out->n;
    if (!isfinite(o->now) || !(o->max_future_s >= 0) || !(o->max_past_s >= 0) ||
        (unsigned)o->precision > INGEST_S) {
        td_why(why, why_len,
               "ingest: options: now must be finite, max_future_s and max_past_s >= 0, "
               "precision ns, us, ms or s");
        return TD_EINVAL;
    }
    c->limit = o->max_samples ? o->max_samples : SIZE_MAX;
    c->t_lo = o->now - o->max_past_s;
    c->t_hi = o->now + o->max_future_s;
    return 0;
}

int ictx_grow(ictx_t *c)
{
    ingest_batch_t *b = c->out;
    size_t cap = b->cap ? 2 * b->cap : 1024;
    ingest_sample_t *s = cap < SIZE_MAX / sizeof *s ? realloc(b->s, cap * sizeof *s) : NULL;
    if (!s) {
        td_why(c->why, c->why_len, "out of memory (%zu samples)", b->n);
        return TD_ENOMEM;
    }
    b->s = s;
    b->cap = cap;
    return 0;
}

int ictx_too_many(ictx_t *c, uint32_t where, int col)
{
    char at[96] = "";
    ingest_sample_t s = {.where = where, .col = (uint16_t)col};
    if (c->where)
        c->where(c, &s, at, sizeof at);
    td_why(c->why, c->why_len, "the batch has more than %zu samples (the limit), at %s", c->limit,
           at);
    return TD_ETOOBIG;
}

int ictx_bad_value(ictx_t *c, const char *at, const chanmap_entry_t *e, const char *text,
                   size_t text_len, double raw)
{
    char rs[32], vs[32], lo[32], hi[32];
    ingest_fmt_num(raw, rs);
    if (!text) {
        text = rs;
        text_len = strlen(rs);
    }
    double v = raw * e->scale + e->offset;
    ingest_fmt_num(v, vs);
    const char *ours = chanmap_our_name(c->map, e->ch);
    bool mapped = e->scale != 1 || e->offset != 0 || strcmp(e->rig, ours) != 0;
    char gives[128] = "";
    if (mapped)
        snprintf(gives, sizeof gives, " gives %s = %s,", ours, vs);
    int tl = (int)(text_len > 40 ? 40 : text_len);
    if (!(fabs(v) <= CHANMAP_VALUE_MAX)) {
        td_why(c->why, c->why_len, "%s: %.*s%s beyond the range the store keeps (float32, +-%.3g)",
               at, tl, text, mapped ? gives : " is", CHANMAP_VALUE_MAX);
    } else {
        ingest_fmt_num(e->min, lo);
        ingest_fmt_num(e->max, hi);
        td_why(c->why, c->why_len, "%s: %.*s%s out of [%s, %s]", at, tl, text,
               mapped ? gives : " is", lo, hi);
    }
    return TD_EINVAL;
}

int ictx_bad_time(ictx_t *c, double t, const char *at, const char *what)
{
    bool future = t > c->t_hi;
    double d = future ? t - c->o->now : c->o->now - t;
    td_why(c->why, c->why_len, "%s: %s is %.3g s in the %s (at most %g s)", at, what, d,
           future ? "future" : "past", future ? c->o->max_future_s : c->o->max_past_s);
    return TD_EINVAL;
}

int ictx_unknown(ictx_t *c, const char *name, size_t n)
{
    ingest_report_t *r = c->rep;
    if (n > CHANMAP_NAME_MAX)
        n = CHANMAP_NAME_MAX;
    for (int i = 0; i < r->n_unknown; i++)
        if (!strncmp(r->unknown_names[i], name, n) && r->unknown_names[i][n] == '\0')
            return c->o->strict ? TD_EINVAL : 0;
    if (r->n_unknown < INGEST_UNKNOWN_LIST) {
        memcpy(r->unknown_names[r->n_unknown], name, n);
        r->unknown_names[r->n_unknown][n] = '\0';
        r->n_unknown++;
    } else {
        r->unknown_more = true;
    }
    return c->o->strict ? TD_EINVAL : 0;
}

/* The length of the valid UTF-8 sequence at s[0..n) (RFC 3629), 0 if none. */
static size_t utf8_seq(const unsigned char *s, size_t n)
{
    unsigned c = s[0];
    size_t len;
    unsigned lo = 0x80, hi = 0xbf; /* the second byte's range */
    if (c >= 0xc2 && c <= 0xdf)
        len = 2;
    else if (c >= 0xe0 && c <= 0xef) {
        len = 3;
        if (c == 0xe0)
            lo = 0xa0;
        if (c == 0xed)
            hi = 0x9f;
    } else if (c >= 0xf0 && c <= 0xf4) {
        len = 4;
        if (c == 0xf0)
            lo = 0x90;
        if (c == 0xf4)
            hi = 0x8f;
    } else
        return 0;
    if (n < len || s[1] < lo || s[1] > hi)
        return 0;
    for (size_t i = 2; i < len; i++)
        if ((s[i] & 0xc0) != 0x80)
            return 0;
    return len;
}

int ictx_check_text(ictx_t *c, const char *text, size_t len)
{
    const unsigned char *s = (const unsigned char *)text;
    const uint64_t ones = 0x0101010101010101ull, high = 0x8080808080808080ull;
    size_t i = 0;
    while (i < len) {
        if (len - i >= 8) { /* eight ASCII bytes without NUL at a time */
            uint64_t w;
            memcpy(&w, s + i, 8);
            if (!(w & high) && !((w - ones) & ~w & high)) {
                i += 8;
                continue;
            }
        }
        if (s[i] >= 0x01 && s[i] < 0x80) {
            i++;
            continue;
        }
        size_t k = s[i] ? utf8_seq(s + i, len - i) : 0;
        if (k) {
            i += k;
            continue;
        }
        size_t line = 1, bol = 0;
        for (size_t j = 0; j < i; j++)
            if (s[j] == '\n') {
                line++;
                bol = j + 1;
            }
        td_why(c->why, c->why_len, "line %zu: %s at byte %zu", line,
               s[i] ? "invalid UTF-8" : "a NUL byte", i - bol + 1);
        return TD_EPARSE;
    }
    return 0;
}

/* ---- repeated samples ---- */

/* Refuses s[b] given again after s[a] with a different value. */
static int conflict(ictx_t *c, const ingest_sample_t *a, const ingest_sample_t *b)
{
    char wa[96] = "", wb[96] = "", va[32], vb[32], ts[32];
    c->where(c, a, wa, sizeof wa);
    c->where(c, b, wb, sizeof wb);
    ingest_fmt_num(a->v, va);
    ingest_fmt_num(b->v, vb);
    ingest_fmt_num(a->t, ts);
    td_why(c->why, c->why_len,
           "%s: %s at t = %s given twice with different values: %s (at %s) and %s", wb,
           chanmap_our_name(c->map, a->ch), ts, va, wa, vb);
    return TD_EINVAL;
}

#define GONE UINT16_MAX /* ch of a repeated sample to drop (ch < CHANMAP_OURS_MAX) */

/* Time stamps in order: repeats sit in one run of equal t. */
static int repeats_sorted(ictx_t *c, ingest_sample_t *s, size_t n, size_t *dropped)
{
    _Static_assert(CHANMAP_OURS_MAX <= 1024, "the stamp arrays are on the stack");
    uint32_t run_of[CHANMAP_OURS_MAX], at[CHANMAP_OURS_MAX];
    memset(run_of, 0, sizeof run_of);
    memset(at, 0, sizeof at);
    uint32_t run = 1;
    for (size_t i = 0; i < n; i++) {
        if (i > 0 && s[i].t != s[i - 1].t)
            run++;
        unsigned ch = s[i].ch;
        if (run_of[ch] == run) {
            const ingest_sample_t *first = &s[at[ch]];
            if (first->v != s[i].v)
                return conflict(c, first, &s[i]);
            s[i].ch = GONE;
            (*dropped)++;
        } else {
            run_of[ch] = run;
            at[ch] = (uint32_t)i;
        }
    }
    return 0;
}

/* Any order: a hash set of (t, ch). */
static int repeats_hashed(ictx_t *c, ingest_sample_t *s, size_t n, size_t *dropped)
{
    size_t cap = 16;
    while (cap < 2 * n)
        cap *= 2;
    uint32_t *slot = calloc(cap, sizeof *slot); /* 1 + index into s, 0 empty */
    if (!slot) {
        td_why(c->why, c->why_len, "out of memory (%zu samples)", n);
        return TD_ENOMEM;
    }
    int rc = 0;
    for (size_t i = 0; i < n && rc == 0; i++) {
        double t = s[i].t == 0 ? 0.0 : s[i].t; /* -0 and 0 are one time */
        uint64_t bits;
        memcpy(&bits, &t, sizeof bits);
        uint64_t h = (bits ^ ((uint64_t)s[i].ch << 48)) * 0x9e3779b97f4a7c15ull;
        h ^= h >> 31;
        size_t k = (size_t)h & (cap - 1);
        for (;; k = (k + 1) & (cap - 1)) {
            if (!slot[k]) {
                slot[k] = (uint32_t)i + 1;
                break;
            }
            const ingest_sample_t *first = &s[slot[k] - 1];
            if (first->t == s[i].t && first->ch == s[i].ch) {
                if (first->v != s[i].v)
                    rc = conflict(c, first, &s[i]);
                else {
                    s[i].ch = GONE;
                    (*dropped)++;
                }
                break;
            }
        }
    }
    free(slot);
    return rc;
}

int ictx_end(ictx_t *c, int rc)
{
    ingest_batch_t *b = c->out;
    if (rc == 0 && b) {
        ingest_sample_t *s = b->s + c->n0;
        size_t n = b->n - c->n0, dropped = 0;
        bool sorted = true;
        for (size_t i = 1; i < n && sorted; i++)
            sorted = s[i].t >= s[i - 1].t;
        if (n > UINT32_MAX - 1) {
            td_why(c->why, c->why_len, "the batch has more than %u samples", UINT32_MAX - 1);
            rc = TD_ETOOBIG;
        } else if (n > 1) {
            rc = sorted ? repeats_sorted(c, s, n, &dropped) : repeats_hashed(c, s, n, &dropped);
        }
        if (rc == 0 && dropped) {
            size_t w = 0;
            for (size_t i = 0; i < n; i++)
                if (s[i].ch != GONE)
                    s[w++] = s[i];
            b->n = c->n0 + w;
        }
        if (rc == 0) {
            ingest_report_t *r = c->rep;
            r->duplicates = dropped;
            r->samples = b->n - c->n0;
            for (size_t i = 0; i < r->samples; i++) {
                if (!(s[i].t >= r->t_min))
                    r->t_min = s[i].t;
                if (!(s[i].t <= r->t_max))
                    r->t_max = s[i].t;
            }
        }
    }
    if (rc != 0 && b && b->n > c->n0)
        b->n = c->n0;
    if (rc != 0)
        c->rep->samples = 0;
    return rc;
}

int ingest_parse(ingest_format_t fmt, const chanmap_t *map, const char *text, size_t len,
                 const ingest_opts_t *o, ingest_batch_t *out, ingest_report_t *rep, char *why,
                 size_t why_len)
{
    switch (fmt) {
    case INGEST_LP:
        return ingest_lp(map, text, len, o, out, rep, why, why_len);
    case INGEST_CSV:
        return ingest_csv(map, text, len, o, out, rep, why, why_len);
    case INGEST_JSON:
        return ingest_json(map, text, len, o, out, rep, why, why_len);
    }
    td_why(why, why_len, "ingest: unknown format %d", (int)fmt);
    return TD_EINVAL;
}
