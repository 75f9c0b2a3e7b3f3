/* What the three ingest parsers share (ingest/batch.c): the context of one
 * parse (output batch, report, limits, message), pushing a sample, mapping
 * a value through its entry, noting an unknown name, the text check for
 * NUL and invalid UTF-8, and the end of a parse (repeated samples found,
 * or the batch put back as it was). Not part of the contract. */
#ifndef TORSION_INGEST_INTERNAL_H
#define TORSION_INGEST_INTERNAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "common/err.h"
#include "ingest/chanmap.h"
#include "ingest/ingest.h"

/* A hash of name[0..n) for the channel map (8 bytes a step). */
uint64_t ingest_hash(const char *s, size_t n);

typedef struct ictx ictx_t;

/* Writes where sample s came from ("line 4", "[11]", ".channels.x[3]")
 * into out[n], for the message about a repeated sample. */
typedef void (*ictx_where_fn)(const ictx_t *c, const ingest_sample_t *s, char *out, size_t n);

struct ictx {
    const chanmap_t *map;
    const ingest_opts_t *o;
    ingest_batch_t *out;
    size_t n0;            /* out->n when the parse began */
    size_t limit;         /* samples this parse may add */
    double t_lo, t_hi;    /* the time stamps allowed, Unix s */
    ingest_report_t *rep; /* never NULL (a local one when the caller passed none) */
    char *why;
    size_t why_len;
    ictx_where_fn where; /* how the formats name a sample */
    const void *arg;     /* for where */
};

/* Starts a parse: checks the options and clears the report. 0, or TD_EINVAL
 * with why (bad options). */
int ictx_begin(ictx_t *c, const chanmap_t *map, const ingest_opts_t *o, ingest_batch_t *out,
               ingest_report_t *rep, ingest_report_t *local, char *why, size_t why_len);

/* Ends a parse with rc: on success finds repeated samples (identical ones
 * kept once; different values refuse the batch with TD_EINVAL) and fills the
 * report's totals; on any failure truncates the batch back to n0. Returns
 * the final code. */
int ictx_end(ictx_t *c, int rc);

/* Grows the batch; 0 or TD_ENOMEM (with why). */
int ictx_grow(ictx_t *c);

/* The refusal of the sample past the limit (where, col): TD_ETOOBIG with
 * "more than N samples (at line 12001)". */
int ictx_too_many(ictx_t *c, uint32_t where, int col);

/* Appends one sample; TD_ETOOBIG past the limit, TD_ENOMEM (with why). */
static inline int ictx_push(ictx_t *c, double t, int ch, double v, uint32_t where, int col)
{
    ingest_batch_t *b = c->out;
    if (b->n - c->n0 >= c->limit)
        return ictx_too_many(c, where, col);
    if (b->n == b->cap && ictx_grow(c))
        return TD_ENOMEM;
    ingest_sample_t *s = &b->s[b->n++];
    s->t = t;
    s->v = v;
    s->where = where;
    s->ch = (uint16_t)ch;
    s->col = (uint16_t)(col > UINT16_MAX ? UINT16_MAX : col);
    return 0;
}

/* Whether raw maps through e to a value of ours within its limits and the
 * store's range: *v is then that value. */
static inline bool ictx_map(const chanmap_entry_t *e, double raw, double *v)
{
    double x = raw * e->scale + e->offset;
    *v = x;
    return x >= e->min && x <= e->max && x >= -CHANMAP_VALUE_MAX && x <= CHANMAP_VALUE_MAX;
}

/* The message for a value ictx_map refused: "<at>: 6 gives
 * shaft_in_torque_Nm = 6000, out of [-5000, 5000]"; text is the value as
 * written (NULL: raw is printed). Returns TD_EINVAL. */
int ictx_bad_value(ictx_t *c, const char *at, const chanmap_entry_t *e, const char *text,
                   size_t text_len, double raw);

/* Whether time stamp t (Unix s) is inside the window. */
static inline bool ictx_time_ok(const ictx_t *c, double t)
{
    return t >= c->t_lo && t <= c->t_hi;
}

/* The refusal of a time stamp outside the window: TD_EINVAL with "<at>:
 * <what> is 1.7e+09 s in the past (at most 86400 s)". */
int ictx_bad_time(ictx_t *c, double t, const char *at, const char *what);

/* Notes the unknown channel name[0..n): its name listed once (the caller
 * counts its values in rep->unknown). 0, or in strict mode TD_EINVAL (the
 * caller writes why). */
int ictx_unknown(ictx_t *c, const char *name, size_t n);

/* Refuses text with a NUL byte or invalid UTF-8: TD_EPARSE with "line 2:
 * invalid UTF-8 at byte 14" (line and byte within it 1-based). 0 else. */
int ictx_check_text(ictx_t *c, const char *text, size_t len);

/* The shortest of %.15g / %.17g that reads back as v, into out[32]. */
void ingest_fmt_num(double v, char out[32]);

#endif
