/* CSV batches (ingest_csv in ingest/ingest.h): a header row "t,<name>,..."
 * looked up in the map once, then one row a time, cell by cell, numbers by
 * ingest_number. Cells may be quoted as RFC 4180 says but end on their
 * line. */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
#include "ingest/ingest.h"
#include "ingest/internal.h"

#define CSV_COLS_MAX 1024 /* columns of a header, t included */

typedef struct {
    const chanmap_entry_t *e; /* NULL: unknown */
    char name[CHANMAP_NAME_MAX + 1];
    size_t len;    /* bytes of the name (cut to CHANMAP_NAME_MAX in name) */
    bool too_long; /* the name is longer than CHANMAP_NAME_MAX */
} col_t;

typedef struct {
    ictx_t c;
    col_t *col;
    int ncol;
} csv_t;

/* One cell: content[0..n) (the inside of the quotes for a quoted cell, ""
 * still doubled: dq tells), and where the text goes on. */
typedef struct {
    const char *s;
    size_t n;
    bool quoted, dq;
} cell_t;

__attribute__((format(printf, 4, 5))) static int fail(csv_t *C, int rc, uint32_t line,
                                                      const char *fmt, ...)
{
    char msg[384];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    td_why(C->c.why, C->c.why_len, "line %u: %s", line, msg);
    return rc;
}

static void where_line(const ictx_t *c, const ingest_sample_t *s, char *out, size_t n)
{
    const csv_t *C = (const csv_t *)c;
    if (s->col < C->ncol)
        snprintf(out, n, "line %u, column %u (%s)", s->where, s->col + 1u, C->col[s->col].name);
    else
        snprintf(out, n, "line %u", s->where);
}

static inline bool blank(char c)
{
    return c == ' ' || c == '\t';
}

/* Reads the cell at p (p <= e) into *cell; returns the position after it
 * (at ',' or e), or NULL when a quoted cell is not closed or is followed by
 * something other than blanks and ','. */
static const char *read_cell(const char *p, const char *e, cell_t *cell)
{
    while (p < e && blank(*p))
        p++;
    cell->quoted = cell->dq = false;
    if (p < e && *p == '"') {
        const char *q = p + 1;
        for (;;) {
            q = memchr(q, '"', (size_t)(e - q));
            if (!q)
                return NULL;
            if (q + 1 < e && q[1] == '"') {
                cell->dq = true;
                q += 2;
                continue;
            }
            break;
        }
        cell->s = p + 1;
        cell->n = (size_t)(q - p - 1);
        cell->quoted = true;
        q++;
        while (q < e && blank(*q))
            q++;
        return q == e || *q == ',' ? q : NULL;
    }
    const char *q = p;
    while (q < e && *q != ',')
        q++;
    const char *end = q;
    while (end > p && blank(end[-1]))
        end--;
    cell->s = p;
    cell->n = (size_t)(end - p);
    return q;
}

/* The cell's text with "" undoubled, cut to CHANMAP_NAME_MAX bytes, into
 * out; returns its full length. */
static size_t cell_text(const cell_t *cell, char out[CHANMAP_NAME_MAX + 1])
{
    size_t w = 0, full = 0;
    for (size_t i = 0; i < cell->n; i++, full++) {
        char ch = cell->s[i];
        if (cell->dq && ch == '"')
            i++; /* the first of a pair */
        if (w < CHANMAP_NAME_MAX)
            out[w++] = ch;
    }
    out[w] = '\0';
    return full;
}

static int read_header(csv_t *C, const char *p, const char *e, uint32_t line)
{
    int n = 0;
    for (const char *q = p; q; q = memchr(q, ',', (size_t)(e - q)), q = q ? q + 1 : NULL)
        if (++n > CSV_COLS_MAX)
            return fail(C, TD_EPARSE, line, "more than %d columns", CSV_COLS_MAX);
    C->col = calloc((size_t)n, sizeof *C->col);
    if (!C->col) {
        td_why(C->c.why, C->c.why_len, "out of memory");
        return TD_ENOMEM;
    }
    for (int k = 0;; k++) {
        cell_t cell;
        const char *q = read_cell(p, e, &cell);
        if (!q)
            return fail(
                C, TD_EPARSE, line,
                "column %d: a quoted name must end with '\"' before ',' or the end of the line",
                k + 1);
        col_t *col = &C->col[k];
        col->len = cell_text(&cell, col->name);
        col->too_long = col->len > CHANMAP_NAME_MAX;
        C->ncol = k + 1;
        if (k == 0) {
            if (strcmp(col->name, "t") != 0 || col->too_long)
                return fail(C, TD_EPARSE, line, "the first column must be t (Unix s), got '%s'",
                            col->name);
        } else {
            if (col->len == 0)
                return fail(C, TD_EPARSE, line, "column %d has no name", k + 1);
            for (int i = 0; i < k; i++)
                if (C->col[i].len == col->len && !col->too_long &&
                    !strcmp(C->col[i].name, col->name))
                    return fail(C, TD_EPARSE, line, "column %d (%s) repeats column %d", k + 1,
                                col->name, i + 1);
            if (!col->too_long)
                col->e = chanmap_find(C->c.map, col->name, col->len);
            if (!col->e && ictx_unknown(&C->c, col->name, strlen(col->name)))
                return fail(C, TD_EINVAL, line,
                            "column %d (%s): unknown channel (strict: every column must be "
                            "mapped)",
                            k + 1, col->name);
        }
        if (q == e)
            break;
        p = q + 1;
    }
    return 0;
}

static int read_row(csv_t *C, const char *p, const char *e, uint32_t line)
{
    ictx_t *c = &C->c;
    double t = 0;
    int k = 0;
    for (;; k++) {
        cell_t cell;
        const char *q = read_cell(p, e, &cell);
        if (!q)
            return fail(C, TD_EPARSE, line,
                        "column %d: a quoted cell must end with '\"' before ',' or the end of "
                        "the line",
                        k + 1);
        if (k >= C->ncol)
            return fail(C, TD_EPARSE, line, "more cells than the header's %d", C->ncol);
        int tl = (int)(cell.n > 40 ? 40 : cell.n);
        const col_t *col = &C->col[k];
        if (k == 0) {
            if (cell.n == 0)
                return fail(C, TD_EPARSE, line, "t is empty");
            int rc = ingest_number(cell.s, cell.n, &t);
            if (rc == TD_EINVAL)
                return fail(C, TD_EINVAL, line, "t: %.*s is not a finite number", tl, cell.s);
            if (rc == TD_ERANGE)
                return fail(C, TD_EINVAL, line, "t: %.*s is beyond the range of a double", tl,
                            cell.s);
            if (rc)
                return fail(C, TD_EPARSE, line, "t: '%.*s' is not a number (Unix s)", tl, cell.s);
            if (!ictx_time_ok(c, t)) {
                char at[32], what[80];
                snprintf(at, sizeof at, "line %u", line);
                snprintf(what, sizeof what, "t = %.*s", tl, cell.s);
                return ictx_bad_time(c, t, at, what);
            }
        } else if (cell.n > 0) {
            if (!col->e) {
                c->rep->unknown++;
            } else if (col->e->ch < 0) {
                c->rep->ignored++;
            } else {
                double raw, v;
                int rc = ingest_number(cell.s, cell.n, &raw);
                if (rc == TD_EINVAL)
                    return fail(C, TD_EINVAL, line, "column %d (%s): %.*s is not a finite number",
                                k + 1, col->name, tl, cell.s);
                if (rc == TD_ERANGE)
                    return fail(C, TD_EINVAL, line,
                                "column %d (%s): %.*s is beyond the range of a double", k + 1,
                                col->name, tl, cell.s);
                if (rc)
                    return fail(C, TD_EPARSE, line, "column %d (%s): '%.*s' is not a number", k + 1,
                                col->name, tl, cell.s);
                if (!ictx_map(col->e, raw, &v)) {
                    char at[128];
                    snprintf(at, sizeof at, "line %u: column %d (%s)", line, k + 1, col->name);
                    return ictx_bad_value(c, at, col->e, cell.s, cell.n, raw);
                }
                rc = ictx_push(c, t, col->e->ch, v, line, k);
                if (rc)
                    return rc;
            }
        }
        if (q == e)
            break;
        p = q + 1;
    }
    if (k + 1 < C->ncol)
        return fail(C, TD_EPARSE, line, "%d cells, the header has %d", k + 1, C->ncol);
    return 0;
}

int ingest_csv(const chanmap_t *map, const char *text, size_t len, const ingest_opts_t *o,
               ingest_batch_t *out, ingest_report_t *rep, char *why, size_t why_len)
{
    ingest_report_t local;
    csv_t C;
    memset(&C, 0, sizeof C);
    int rc = ictx_begin(&C.c, map, o, out, rep, &local, why, why_len);
    if (rc)
        return rc;
    C.c.where = where_line;
    if (!text && len) {
        td_why(why, why_len, "ingest: no text");
        return ictx_end(&C.c, TD_EINVAL);
    }
    size_t pos = 0;
    if (len >= 3 && !memcmp(text, "\xEF\xBB\xBF", 3)) /* a byte order mark */
        pos = 3;
    rc = ictx_check_text(&C.c, text, len);
    uint32_t line = 0;
    bool header = false;
    while (rc == 0 && pos < len) {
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
        size_t b = 0;
        while (b < n && blank(s[b]))
            b++;
        if (b == n)
            continue; /* a blank line */
        if (!header) {
            rc = read_header(&C, s, s + n, line);
            header = true;
        } else {
            rc = read_row(&C, s, s + n, line);
        }
    }
    if (rc == 0 && !header) {
        td_why(why, why_len, "no header row (expected t,<channel>,...)");
        rc = TD_EPARSE;
    }
    C.c.rep->lines = line;
    rc = ictx_end(&C.c, rc);
    free(C.col);
    return rc;
}
