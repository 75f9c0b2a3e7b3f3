/* The channel map (ingest/chanmap.h): entries in insertion order, found by
 * name through an open-addressing hash table of indices, which the parsers
 * probe once per field they read. */
#include "ingest/chanmap.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
#include "ingest/ingest.h"
#include "ingest/internal.h"

typedef struct {
    chanmap_entry_t pub;
    size_t len;    /* bytes of pub.rig */
    uint64_t hash; /* ingest_hash of pub.rig */
} entry_t;

struct chanmap {
    char **ours; /* n_ours names, owned */
    int n_ours;
    entry_t *e; /* n entries of cap; their names owned */
    int n, cap;
    uint32_t *slot; /* mask + 1 slots: 0 empty, else 1 + index into e */
    size_t mask;
};

void chanmap_destroy(chanmap_t *m)
{
    if (!m)
        return;
    for (int i = 0; i < m->n; i++)
        free((char *)m->e[i].pub.rig);
    for (int i = 0; i < m->n_ours; i++)
        free(m->ours[i]);
    free(m->ours);
    free(m->e);
    free(m->slot);
    free(m);
}

/* index into m->e of name, or -1 */
static int find(const chanmap_t *m, const char *name, size_t len, uint64_t h)
{
    for (size_t i = h & m->mask;; i = (i + 1) & m->mask) {
        uint32_t s = m->slot[i];
        if (s == 0)
            return -1;
        const entry_t *e = &m->e[s - 1];
        if (e->hash == h && e->len == len && memcmp(e->pub.rig, name, len) == 0)
            return (int)(s - 1);
    }
}

/* Rebuilds the table with at least twice as many slots as entries + 1. */
static int rehash(chanmap_t *m, int n_entries)
{
    size_t want = 16;
    while (want < 2 * (size_t)n_entries + 2)
        want *= 2;
    if (m->slot && want <= m->mask + 1)
        return 0;
    uint32_t *slot = calloc(want, sizeof *slot);
    if (!slot)
        return TD_ENOMEM;
    free(m->slot);
    m->slot = slot;
    m->mask = want - 1;
    for (int k = 0; k < m->n; k++) {
        size_t i = m->e[k].hash & m->mask;
        while (m->slot[i])
            i = (i + 1) & m->mask;
        m->slot[i] = (uint32_t)k + 1;
    }
    return 0;
}

/* Appends an entry (name copied) and indexes it; 0 or TD_ENOMEM. */
static int push(chanmap_t *m, const chanmap_entry_t *pub, size_t len)
{
    if (m->n == m->cap) {
        int cap = m->cap ? 2 * m->cap : 16;
        entry_t *e = realloc(m->e, sizeof *e * (size_t)cap);
        if (!e)
            return TD_ENOMEM;
        m->e = e;
        m->cap = cap;
    }
    if (rehash(m, m->n + 1))
        return TD_ENOMEM;
    char *name = malloc(len + 1);
    if (!name)
        return TD_ENOMEM;
    memcpy(name, pub->rig, len);
    name[len] = '\0';
    entry_t *e = &m->e[m->n];
    e->pub = *pub;
    e->pub.rig = name;
    e->pub.id = m->n;
    e->len = len;
    e->hash = ingest_hash(name, len);
    size_t i = e->hash & m->mask;
    while (m->slot[i])
        i = (i + 1) & m->mask;
    m->slot[i] = (uint32_t)m->n + 1;
    m->n++;
    return 0;
}

/* Whether name[0..len) is a valid channel name: 1..CHANMAP_NAME_MAX bytes of
 * UTF-8, no control characters, no blank at either end (or none at all when
 * !blanks_inside). */
static bool name_ok(const char *name, size_t len, bool blanks_inside)
{
    if (len == 0 || len > CHANMAP_NAME_MAX || !buf_utf8_valid(name, len))
        return false;
    for (size_t i = 0; i < len; i++) {
        unsigned char c = (unsigned char)name[i];
        if (c < 0x20 || c == 0x7f)
            return false;
        if (c == ' ' && (!blanks_inside || i == 0 || i == len - 1))
            return false;
    }
    return true;
}

chanmap_t *chanmap_create(const char *const *ours, int n_ours, char *why, size_t why_len)
{
    if (!ours || n_ours < 1 || n_ours > CHANMAP_OURS_MAX) {
        td_why(why, why_len, "ours: expected 1 to %d channel names, got %d", CHANMAP_OURS_MAX,
               n_ours);
        return NULL;
    }
    for (int i = 0; i < n_ours; i++) {
        if (!ours[i] || !name_ok(ours[i], strlen(ours[i]), false)) {
            td_why(why, why_len,
                   "ours[%d]: a channel name is 1 to %d bytes of printable UTF-8 without blanks", i,
                   CHANMAP_NAME_MAX);
            return NULL;
        }
        for (int j = 0; j < i; j++)
            if (!strcmp(ours[i], ours[j])) {
                td_why(why, why_len, "ours[%d]: '%s' given twice (first at ours[%d])", i, ours[i],
                       j);
                return NULL;
            }
    }
    chanmap_t *m = calloc(1, sizeof *m);
    if (!m)
        goto out_oom;
    m->ours = calloc((size_t)n_ours, sizeof *m->ours);
    if (!m->ours)
        goto out_free_map;
    for (int i = 0; i < n_ours; i++) {
        size_t len = strlen(ours[i]);
        m->ours[i] = malloc(len + 1);
        if (!m->ours[i])
            goto out_free_map;
        memcpy(m->ours[i], ours[i], len + 1);
        m->n_ours = i + 1;
        chanmap_entry_t id = {.rig = ours[i],
                              .ch = i,
                              .scale = 1,
                              .offset = 0,
                              .min = -INFINITY,
                              .max = INFINITY,
                              .configured = false};
        if (push(m, &id, len))
            goto out_free_map;
    }
    return m;
out_free_map:
    chanmap_destroy(m);
out_oom:
    td_why(why, why_len, "out of memory");
    return NULL;
}

/* Parses an option's number (the configuration's decimal form). */
static int option_number(const char *rig, const char *opt, const char *text, size_t n, double *v,
                         char *why, size_t why_len)
{
    if (ingest_number(text, n, v) != 0) {
        td_why(why, why_len, "%s%s: %s: expected a decimal number, got '%.*s'", CHANMAP_KEY_PREFIX,
               rig, opt, (int)(n > 40 ? 40 : n), text);
        return TD_EINVAL;
    }
    return 0;
}

int chanmap_add(chanmap_t *m, const char *rig, const char *spec, char *why, size_t why_len)
{
    if (!m || !rig || !spec) {
        td_why(why, why_len, "chanmap_add: no map, name or spec");
        return TD_EINVAL;
    }
    size_t rl = strlen(rig);
    if (!name_ok(rig, rl, true)) {
        td_why(why, why_len,
               "%s%.*s: a rig channel name is 1 to %d bytes of UTF-8 without control "
               "characters or blanks at either end",
               CHANMAP_KEY_PREFIX, (int)(rl > 64 ? 64 : rl), rig, CHANMAP_NAME_MAX);
        return TD_EINVAL;
    }
    chanmap_entry_t e = {
        .rig = rig, .scale = 1, .offset = 0, .min = -INFINITY, .max = INFINITY, .configured = true};
    bool given[4] = {false, false, false, false};
    static const char *const opts[4] = {"scale", "offset", "min", "max"};
    double *field[4] = {&e.scale, &e.offset, &e.min, &e.max};
    const char *p = spec;
    int ntok = 0;
    for (;;) {
        while (*p == ' ' || *p == '\t')
            p++;
        if (!*p)
            break;
        const char *tok = p;
        while (*p && *p != ' ' && *p != '\t')
            p++;
        size_t tl = (size_t)(p - tok);
        if (ntok++ == 0) { /* the target */
            if (tl == 6 && !memcmp(tok, "ignore", 6)) {
                e.ch = CHANMAP_IGNORE;
                continue;
            }
            e.ch = -2;
            for (int i = 0; i < m->n_ours; i++)
                if (strlen(m->ours[i]) == tl && !memcmp(m->ours[i], tok, tl))
                    e.ch = i;
            if (e.ch == -2) {
                buf_t b = BUF_INIT;
                for (int i = 0; i < m->n_ours; i++)
                    buf_printf(&b, "%s%s", i ? ", " : "", m->ours[i]);
                td_why(why, why_len, "%s%s: unknown channel '%.*s' (ours: %s, or ignore)",
                       CHANMAP_KEY_PREFIX, rig, (int)(tl > 64 ? 64 : tl), tok, buf_str(&b));
                buf_reset(&b);
                return TD_EINVAL;
            }
            continue;
        }
        if (e.ch == CHANMAP_IGNORE) {
            td_why(why, why_len, "%s%s: an ignored channel takes no options, got '%.*s'",
                   CHANMAP_KEY_PREFIX, rig, (int)(tl > 64 ? 64 : tl), tok);
            return TD_EINVAL;
        }
        const char *eq = memchr(tok, '=', tl);
        int k = -1;
        for (int i = 0; eq && i < 4; i++)
            if ((size_t)(eq - tok) == strlen(opts[i]) && !memcmp(tok, opts[i], strlen(opts[i])))
                k = i;
        if (k < 0) {
            td_why(why, why_len,
                   "%s%s: unknown option '%.*s' (expected scale=, offset=, min= or max=)",
                   CHANMAP_KEY_PREFIX, rig, (int)(tl > 64 ? 64 : tl), tok);
            return TD_EINVAL;
        }
        if (given[k]) {
            td_why(why, why_len, "%s%s: %s given twice", CHANMAP_KEY_PREFIX, rig, opts[k]);
            return TD_EINVAL;
        }
        given[k] = true;
        int rc = option_number(rig, opts[k], eq + 1, tl - (size_t)(eq + 1 - tok), field[k], why,
                               why_len);
        if (rc)
            return rc;
    }
    if (ntok == 0) {
        td_why(why, why_len,
               "%s%s: expected <our channel> [scale=] [offset=] [min=] [max=] or "
               "ignore, got nothing",
               CHANMAP_KEY_PREFIX, rig);
        return TD_EINVAL;
    }
    if (e.scale == 0) {
        td_why(why, why_len, "%s%s: scale: must not be 0", CHANMAP_KEY_PREFIX, rig);
        return TD_EINVAL;
    }
    if (given[2] && given[3] && !(e.min < e.max)) {
        td_why(why, why_len, "%s%s: min (%.17g) must be below max (%.17g)", CHANMAP_KEY_PREFIX, rig,
               e.min, e.max);
        return TD_EINVAL;
    }
    for (int k = 2; k < 4; k++)
        if (given[k] && fabs(*field[k]) > CHANMAP_VALUE_MAX) {
            td_why(why, why_len, "%s%s: %s: must be within +-%.9g (a float32)", CHANMAP_KEY_PREFIX,
                   rig, opts[k], CHANMAP_VALUE_MAX);
            return TD_EINVAL;
        }
    uint64_t h = ingest_hash(rig, rl);
    int at = find(m, rig, rl, h);
    if (at >= 0) {
        if (m->e[at].pub.configured) {
            td_why(why, why_len, "%s%s: given twice", CHANMAP_KEY_PREFIX, rig);
            return TD_EINVAL;
        }
        e.rig = m->e[at].pub.rig; /* the identity entry's copy of the same name */
        e.id = at;
        m->e[at].pub = e;
        return 0;
    }
    if (push(m, &e, rl)) {
        td_why(why, why_len, "out of memory");
        return TD_ENOMEM;
    }
    return 0;
}

const chanmap_entry_t *chanmap_find(const chanmap_t *m, const char *name, size_t len)
{
    int i = find(m, name, len, ingest_hash(name, len));
    return i < 0 ? NULL : &m->e[i].pub;
}

int chanmap_count(const chanmap_t *m)
{
    return m ? m->n : 0;
}

const chanmap_entry_t *chanmap_get(const chanmap_t *m, int i)
{
    return m && i >= 0 && i < m->n ? &m->e[i].pub : NULL;
}

int chanmap_n_ours(const chanmap_t *m)
{
    return m ? m->n_ours : 0;
}

const char *chanmap_our_name(const chanmap_t *m, int ch)
{
    return m && ch >= 0 && ch < m->n_ours ? m->ours[ch] : NULL;
}

int chanmap_our_index(const chanmap_t *m, const char *name)
{
    for (int i = 0; m && name && i < m->n_ours; i++)
        if (!strcmp(m->ours[i], name))
            return i;
    return -1;
}

void chanmap_format(const chanmap_t *m, const chanmap_entry_t *e, buf_t *b)
{
    if (e->ch == CHANMAP_IGNORE) {
        buf_puts(b, "ignore");
        return;
    }
    buf_puts(b, chanmap_our_name(m, e->ch));
    if (e->scale != 1)
        buf_printf(b, " scale=%.17g", e->scale);
    if (e->offset != 0)
        buf_printf(b, " offset=%.17g", e->offset);
    if (e->min != -INFINITY)
        buf_printf(b, " min=%.17g", e->min);
    if (e->max != INFINITY)
        buf_printf(b, " max=%.17g", e->max);
}
