/* torsion replay: the recorded run in memory (cli/replay.h). The file is
 * read whole; each cell sent is kept as its own text, so that what goes out
 * is what the CSV says, digit for digit. */
#include "replay.h"

#include <errno.h>
#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "common/err.h"
#include "ingest/ingest.h"

typedef struct {
    const char *p; /* cell text (inside quotes for a quoted cell) */
    size_t n;
    bool quoted;
} span_t;

/* Splits line[0..n) into at most max cells (RFC 4180; a quoted cell ends on
 * its line; blanks around unquoted cells dropped). Returns the number of
 * cells, or -1 (too many cells), -2 (unclosed quote), -3 (text after a
 * closing quote). */
static int split(const char *s, size_t n, span_t *cells, int max)
{
    int k = 0;
    size_t i = 0;
    for (;;) {
        if (k == max)
            return -1;
        while (i < n && (s[i] == ' ' || s[i] == '\t'))
            i++;
        span_t *c = &cells[k++];
        c->quoted = false;
        if (i < n && s[i] == '"') {
            size_t b = ++i;
            for (;;) {
                if (i >= n)
                    return -2;
                if (s[i] == '"') {
                    if (i + 1 < n && s[i + 1] == '"') {
                        i += 2;
                        continue;
                    }
                    break;
                }
                i++;
            }
            c->p = s + b;
            c->n = i - b;
            c->quoted = true;
            i++;
            while (i < n && (s[i] == ' ' || s[i] == '\t'))
                i++;
            if (i < n && s[i] != ',')
                return -3;
        } else {
            size_t b = i;
            while (i < n && s[i] != ',')
                i++;
            size_t e = i;
            while (e > b && (s[e - 1] == ' ' || s[e - 1] == '\t'))
                e--;
            c->p = s + b;
            c->n = e - b;
        }
        if (i >= n)
            return k;
        i++; /* the comma */
    }
}

/* A cell's text as a NUL-terminated string, "" unescaped (malloc'd). */
static char *cell_str(const span_t *c)
{
    char *o = malloc(c->n + 1);
    if (!o)
        return NULL;
    size_t j = 0;
    for (size_t i = 0; i < c->n; i++) {
        o[j++] = c->p[i];
        if (c->quoted && c->p[i] == '"')
            i++;
    }
    o[j] = '\0';
    return o;
}

static bool cell_is(const span_t *c, const char *name)
{
    char *s = cell_str(c);
    bool eq = s && strcmp(s, name) == 0;
    free(s);
    return eq;
}

/* Whether s[0..n) is a number in JSON's grammar (RFC 8259 section 6). */
static bool json_number(const char *s, size_t n)
{
    size_t i = 0;
    if (i < n && s[i] == '-')
        i++;
    if (i >= n)
        return false;
    if (s[i] == '0')
        i++;
    else if (s[i] >= '1' && s[i] <= '9')
        while (i < n && s[i] >= '0' && s[i] <= '9')
            i++;
    else
        return false;
    if (i < n && s[i] == '.') {
        size_t d = ++i;
        while (i < n && s[i] >= '0' && s[i] <= '9')
            i++;
        if (i == d)
            return false;
    }
    if (i < n && (s[i] == 'e' || s[i] == 'E')) {
        i++;
        if (i < n && (s[i] == '+' || s[i] == '-'))
            i++;
        size_t d = i;
        while (i < n && s[i] >= '0' && s[i] <= '9')
            i++;
        if (i == d)
            return false;
    }
    return i == n;
}

int rp_parse_ns(const char *s, size_t n, int64_t *out)
{
    size_t i = 0;
    bool neg = false;
    if (i < n && (s[i] == '+' || s[i] == '-'))
        neg = s[i++] == '-';
    int64_t sec = 0, frac = 0;
    size_t digits = 0, fd = 0;
    while (i < n && s[i] >= '0' && s[i] <= '9') {
        if (sec > (INT64_MAX / 1000000000 - 9) / 10)
            return -1;
        sec = sec * 10 + (s[i++] - '0');
        digits++;
    }
    bool round_up = false;
    if (i < n && s[i] == '.') {
        i++;
        while (i < n && s[i] >= '0' && s[i] <= '9') {
            if (fd < 9)
                frac = frac * 10 + (s[i] - '0');
            else if (fd == 9)
                round_up = s[i] >= '5';
            fd++;
            digits++;
            i++;
        }
    }
    if (i == n && digits > 0) {
        for (size_t k = fd; k < 9; k++)
            frac *= 10;
        int64_t v = sec * 1000000000 + frac + (round_up ? 1 : 0);
        *out = neg ? -v : v;
        return 0;
    }
    double d;
    if (ingest_number(s, n, &d) != 0 || fabs(d) > 9e9)
        return -1;
    *out = llround(d * 1e9);
    return 0;
}

static int read_file(const char *path, char **text, size_t *len, char *why, size_t why_len)
{
    FILE *f = fopen(path, "rb");
    if (!f) {
        td_why(why, why_len, "%s: %s", path, strerror(errno));
        return TD_EIO;
    }
    struct stat st;
    if (fstat(fileno(f), &st) != 0 || !S_ISREG(st.st_mode)) {
        td_why(why, why_len, "%s: not a regular file", path);
        fclose(f);
        return TD_EIO;
    }
    if ((uintmax_t)st.st_size >= RP_FILE_MAX) {
        td_why(why, why_len, "%s: %jd bytes, more than torsion replay reads (%u)", path,
               (intmax_t)st.st_size, RP_FILE_MAX);
        fclose(f);
        return TD_ETOOBIG;
    }
    size_t n = (size_t)st.st_size;
    char *p = malloc(n + 1);
    if (!p) {
        fclose(f);
        td_why(why, why_len, "%s: out of memory", path);
        return TD_ENOMEM;
    }
    size_t got = fread(p, 1, n, f);
    int bad = ferror(f);
    fclose(f);
    if (bad || got != n) {
        free(p);
        td_why(why, why_len, "%s: read failed", path);
        return TD_EIO;
    }
    p[n] = '\0';
    *text = p;
    *len = n;
    return 0;
}

/* The next line of text[*pos..len): its start and length (no "\r\n");
 * false at the end. */
static bool next_line(const char *text, size_t len, size_t *pos, const char **line, size_t *n)
{
    if (*pos >= len)
        return false;
    const char *b = text + *pos;
    const char *nl = memchr(b, '\n', len - *pos);
    size_t l = nl ? (size_t)(nl - b) : len - *pos;
    *pos += l + (nl ? 1 : 0);
    if (l > 0 && b[l - 1] == '\r')
        l--;
    *line = b;
    *n = l;
    return true;
}

static bool blank(const char *s, size_t n)
{
    for (size_t i = 0; i < n; i++)
        if (s[i] != ' ' && s[i] != '\t')
            return false;
    return true;
}

/* Keeps a cell spelt again in extra; its offset counts from the end of the
 * file's bytes, where extra is appended once every row is read. */
static int respell(const rp_table_t *tab, buf_t *extra, double v, rp_cell_t *o)
{
    char s[40];
    int n = snprintf(s, sizeof s, "%.17g", v);
    if (tab->text_len + extra->len + (size_t)n >= RP_FILE_MAX)
        return TD_ETOOBIG;
    o->off = (uint32_t)(tab->text_len + extra->len);
    o->len = (uint32_t)n;
    buf_append(extra, s, (size_t)n);
    return buf_error(extra);
}

/* Chooses the columns (header cells hdr[0..nh), t at t_col) into col[]. */
static int choose(const char *path, const span_t *hdr, int nh, int t_col, const char *channels,
                  const char *const *defaults, int n_defaults, int *col, int *n_col, char *why,
                  size_t why_len)
{
    *n_col = 0;
    if (!channels) {
        for (int i = 0; i < nh; i++)
            for (int d = 0; i != t_col && d < n_defaults; d++)
                if (cell_is(&hdr[i], defaults[d])) {
                    col[(*n_col)++] = i;
                    break;
                }
        if (*n_col == 0) {
            td_why(why, why_len,
                   "%s: no column is one of torsiond's channels (%s, ...); choose with --channels",
                   path, defaults[0]);
            return TD_EINVAL;
        }
        return 0;
    }
    const char *p = channels;
    for (;;) {
        const char *e = strchr(p, ',');
        size_t n = e ? (size_t)(e - p) : strlen(p);
        if (n == 0) {
            td_why(why, why_len, "--channels: an empty name in '%s'", channels);
            return TD_EINVAL;
        }
        int found = -1;
        for (int i = 0; i < nh && found < 0; i++) {
            char *s = cell_str(&hdr[i]);
            if (!s)
                return TD_ENOMEM;
            if (strlen(s) == n && memcmp(s, p, n) == 0)
                found = i;
            free(s);
        }
        if (found < 0 || found == t_col) {
            td_why(why, why_len, "--channels: %s '%.*s' in %s",
                   found < 0 ? "no column" : "the time column cannot be sent as", (int)n, p, path);
            return TD_EINVAL;
        }
        for (int k = 0; k < *n_col; k++)
            if (col[k] == found) {
                td_why(why, why_len, "--channels: '%.*s' given twice", (int)n, p);
                return TD_EINVAL;
            }
        col[(*n_col)++] = found;
        if (!e)
            break;
        p = e + 1;
    }
    /* header order, so that a row's cells go out in the file's order */
    for (int i = 1; i < *n_col; i++)
        for (int k = i; k > 0 && col[k - 1] > col[k]; k--) {
            int x = col[k];
            col[k] = col[k - 1];
            col[k - 1] = x;
        }
    return 0;
}

/* Applies --map ours=rig,... to tab->names. */
static int apply_map(rp_table_t *tab, const char *map, char *why, size_t why_len)
{
    const char *p = map;
    while (map) {
        const char *e = strchr(p, ',');
        size_t n = e ? (size_t)(e - p) : strlen(p);
        const char *eq = memchr(p, '=', n);
        if (!eq || eq == p || eq == p + n - 1) {
            td_why(why, why_len, "--map: expected ours=rig[,ours=rig...], got '%.*s'", (int)n, p);
            return TD_EINVAL;
        }
        size_t on = (size_t)(eq - p), rn = n - on - 1;
        int k = -1;
        for (int i = 0; i < tab->n_cols && k < 0; i++)
            if (strlen(tab->csv_names[i]) == on && memcmp(tab->csv_names[i], p, on) == 0)
                k = i;
        if (k < 0) {
            td_why(why, why_len, "--map: '%.*s' is not a column being sent", (int)on, p);
            return TD_EINVAL;
        }
        if (rn > RP_NAME_MAX) {
            td_why(why, why_len, "--map: '%.*s' is longer than %d bytes", (int)rn, eq + 1,
                   RP_NAME_MAX);
            return TD_EINVAL;
        }
        for (size_t i = 0; i < rn; i++)
            if ((unsigned char)eq[1 + i] < 0x20 || eq[1 + i] == 0x7f) {
                td_why(why, why_len, "--map: '%.*s' holds a control character", (int)on, p);
                return TD_EINVAL;
            }
        if ((rn == 1 && eq[1] == 't') || eq[1] == ' ' || eq[rn] == ' ') {
            td_why(why, why_len, "--map: '%.*s' cannot be a channel's name", (int)rn, eq + 1);
            return TD_EINVAL;
        }
        char *s = malloc(rn + 1);
        if (!s)
            return TD_ENOMEM;
        memcpy(s, eq + 1, rn);
        s[rn] = '\0';
        free(tab->names[k]);
        tab->names[k] = s;
        if (!e)
            break;
        p = e + 1;
    }
    for (int i = 0; i < tab->n_cols; i++)
        for (int j = 0; j < i; j++)
            if (strcmp(tab->names[i], tab->names[j]) == 0) {
                td_why(why, why_len, "%s: two columns would be sent as '%s'",
                       map ? "--map" : "the header", tab->names[i]);
                return TD_EINVAL;
            }
    return 0;
}

/* Checks whether the rows are evenly spaced (JSON columnar needs it). */
static void spacing(rp_table_t *tab)
{
    tab->even = true;
    tab->rate_hz = 0;
    tab->min_step_ns = INT64_MAX;
    if (tab->n_rows < 2)
        return;
    int64_t span = tab->t_ns[tab->n_rows - 1] - tab->t_ns[0];
    double step = (double)span / (double)(tab->n_rows - 1);
    for (size_t i = 1; i < tab->n_rows; i++) {
        int64_t d = tab->t_ns[i] - tab->t_ns[i - 1];
        if (d < tab->min_step_ns)
            tab->min_step_ns = d;
        if (tab->even && fabs((double)(tab->t_ns[i] - tab->t_ns[0]) - step * (double)i) > 1000.0) {
            tab->even = false;
            tab->uneven_row = i;
        }
    }
    if (span <= 0) {
        tab->even = false;
        tab->uneven_row = 1;
    }
    if (tab->even)
        tab->rate_hz = 1e9 * (double)(tab->n_rows - 1) / (double)span;
}

int rp_table_load(const char *path, const char *channels, const char *map,
                  const char *const *defaults, int n_defaults, rp_table_t *tab, char *why,
                  size_t why_len)
{
    memset(tab, 0, sizeof *tab);
    if (why_len)
        why[0] = '\0';
    int rc = read_file(path, &tab->text, &tab->text_len, why, why_len);
    if (rc)
        return rc;
    size_t pos = 0, lineno = 0;
    buf_t extra = BUF_INIT;
    const char *line;
    size_t n;
    span_t *cells = malloc(RP_MAX_COLUMNS * sizeof *cells);
    int *col = malloc(RP_MAX_COLUMNS * sizeof *col);
    if (!cells || !col) {
        rc = TD_ENOMEM;
        goto out_free_scratch;
    }
    if (tab->text_len >= 3 && memcmp(tab->text, "\xEF\xBB\xBF", 3) == 0)
        pos = 3;
    /* the header */
    int nh = 0;
    bool have = false;
    while (!have && next_line(tab->text, tab->text_len, &pos, &line, &n))
        have = (lineno++, !blank(line, n));
    if (!have) {
        td_why(why, why_len, "%s: empty (expected a header t,<channel>,...)", path);
        rc = TD_EPARSE;
        goto out_free_scratch;
    }
    if (memchr(line, '\0', n)) {
        td_why(why, why_len, "%s: line %zu: a NUL byte (not a CSV text file)", path, lineno);
        rc = TD_EPARSE;
        goto out_free_scratch;
    }
    nh = split(line, n, cells, RP_MAX_COLUMNS);
    if (nh < 0) {
        td_why(why, why_len, "%s: line %zu: %s", path, lineno,
               nh == -1 ? "more than 1024 columns" : "a quoted name does not end properly");
        rc = TD_EPARSE;
        goto out_free_scratch;
    }
    int t_col = -1;
    for (int i = 0; i < nh; i++)
        if (cell_is(&cells[i], "t")) {
            t_col = i;
            break;
        }
    if (t_col < 0) {
        td_why(why, why_len, "%s: line %zu: the header has no column t (expected t,<channel>,...)",
               path, lineno);
        rc = TD_EPARSE;
        goto out_free_scratch;
    }
    int n_col;
    rc = choose(path, cells, nh, t_col, channels, defaults, n_defaults, col, &n_col, why, why_len);
    if (rc)
        goto out_free_scratch;
    tab->n_cols = n_col;
    tab->csv_names = calloc((size_t)n_col, sizeof *tab->csv_names);
    tab->names = calloc((size_t)n_col, sizeof *tab->names);
    if (!tab->csv_names || !tab->names) {
        rc = TD_ENOMEM;
        goto out_free_scratch;
    }
    for (int k = 0; k < n_col; k++) {
        tab->csv_names[k] = cell_str(&cells[col[k]]);
        tab->names[k] = cell_str(&cells[col[k]]);
        if (!tab->csv_names[k] || !tab->names[k]) {
            rc = TD_ENOMEM;
            goto out_free_scratch;
        }
        if (strlen(tab->names[k]) > RP_NAME_MAX && !map) {
            td_why(why, why_len, "%s: column '%.20s...' has a name longer than %d bytes", path,
                   tab->names[k], RP_NAME_MAX);
            rc = TD_EINVAL;
            goto out_free_scratch;
        }
    }
    rc = apply_map(tab, map, why, why_len);
    if (rc)
        goto out_free_scratch;
    for (int k = 0; k < n_col; k++)
        if (strlen(tab->names[k]) > RP_NAME_MAX) {
            td_why(why, why_len, "%s: column '%.20s...' has a name longer than %d bytes", path,
                   tab->names[k], RP_NAME_MAX);
            rc = TD_EINVAL;
            goto out_free_scratch;
        }
    /* the rows: at most one a remaining line */
    size_t max_rows = 1;
    for (const char *q = tab->text + pos;
         (q = memchr(q, '\n', tab->text_len - (size_t)(q - tab->text))); q++)
        max_rows++;
    tab->t_ns = malloc(max_rows * sizeof *tab->t_ns);
    tab->cells = malloc(max_rows * (size_t)n_col * sizeof *tab->cells);
    if (!tab->t_ns || !tab->cells) {
        rc = TD_ENOMEM;
        goto out_free_scratch;
    }
    while (next_line(tab->text, tab->text_len, &pos, &line, &n)) {
        lineno++;
        if (blank(line, n))
            continue;
        if (memchr(line, '\0', n)) {
            td_why(why, why_len, "%s: line %zu: a NUL byte (not a CSV text file)", path, lineno);
            rc = TD_EPARSE;
            goto out_free_scratch;
        }
        int nc = split(line, n, cells, RP_MAX_COLUMNS);
        if (nc != nh) {
            if (nc < -1)
                td_why(why, why_len, "%s: line %zu: a quoted cell does not end properly", path,
                       lineno);
            else
                td_why(why, why_len, "%s: line %zu: %s%d cells, the header has %d", path, lineno,
                       nc < 0 ? "more than " : "", nc < 0 ? RP_MAX_COLUMNS : nc, nh);
            rc = TD_EPARSE;
            goto out_free_scratch;
        }
        size_t r = tab->n_rows;
        const span_t *tc = &cells[t_col];
        if (tc->n == 0 || rp_parse_ns(tc->p, tc->n, &tab->t_ns[r]) != 0) {
            td_why(why, why_len, "%s: line %zu: t = '%.*s' is not a time in s", path, lineno,
                   (int)(tc->n > 40 ? 40 : tc->n), tc->p);
            rc = TD_EPARSE;
            goto out_free_scratch;
        }
        if (r > 0 && tab->t_ns[r] < tab->t_ns[r - 1]) {
            td_why(why, why_len, "%s: line %zu: t = %.*s is before the previous row's", path,
                   lineno, (int)tc->n, tc->p);
            rc = TD_EPARSE;
            goto out_free_scratch;
        }
        for (int k = 0; k < n_col; k++) {
            const span_t *c = &cells[col[k]];
            rp_cell_t *o = &tab->cells[r * (size_t)n_col + (size_t)k];
            o->off = (uint32_t)(c->p - tab->text);
            o->len = (uint32_t)c->n;
            if (c->n == 0)
                continue;
            double v;
            int nr = ingest_number(c->p, c->n, &v);
            if (nr != 0) {
                td_why(why, why_len, "%s: line %zu, column %s: '%.*s' is not a %snumber", path,
                       lineno, tab->csv_names[k], (int)(c->n > 40 ? 40 : c->n), c->p,
                       nr == TD_EPARSE ? "" : "finite ");
                rc = TD_EPARSE;
                goto out_free_scratch;
            }
            tab->samples++;
            if (!json_number(c->p, c->n) && (rc = respell(tab, &extra, v, o)) != 0) {
                td_why(why, why_len, "%s: %s", path, td_strerror(rc));
                goto out_free_scratch;
            }
        }
        tab->n_rows++;
    }
    if (tab->n_rows == 0) {
        td_why(why, why_len, "%s: no rows after the header", path);
        rc = TD_EPARSE;
        goto out_free_scratch;
    }
    if (extra.len > 0) {
        char *np = realloc(tab->text, tab->text_len + extra.len + 1);
        if (!np) {
            rc = TD_ENOMEM;
            goto out_free_scratch;
        }
        memcpy(np + tab->text_len, extra.p, extra.len + 1);
        tab->text = np;
        tab->text_len += extra.len;
    }
    spacing(tab);
    rc = 0;
out_free_scratch:
    buf_reset(&extra);
    free(cells);
    free(col);
    if (rc)
        rp_table_free(tab);
    return rc;
}

void rp_table_free(rp_table_t *tab)
{
    if (!tab)
        return;
    for (int k = 0; k < tab->n_cols; k++) {
        if (tab->csv_names)
            free(tab->csv_names[k]);
        if (tab->names)
            free(tab->names[k]);
    }
    free(tab->csv_names);
    free(tab->names);
    free(tab->t_ns);
    free(tab->cells);
    free(tab->text);
    memset(tab, 0, sizeof *tab);
}
