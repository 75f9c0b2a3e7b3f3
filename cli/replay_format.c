/* torsion replay: batch bodies in the four shapes torsiond's ingest route
 * reads (docs/rig.md), from rows of the recorded run (cli/replay.h). The
 * value texts are copied from the CSV; only the time stamps are written. */
#include "replay.h"

#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

const char *rp_content_type(rp_format_t format)
{
    switch (format) {
    case RP_LP:
        return "text/plain; charset=utf-8";
    case RP_CSV:
        return "text/csv";
    case RP_JSON:
    case RP_JSON_LIST:
        return "application/json";
    }
    return "application/octet-stream";
}

/* Decimal digits of v into s (no sign handling beyond '-'); returns the length. */
static int i64_text(int64_t v, char *s)
{
    char d[24];
    int n = 0, k = 0;
    uint64_t u = v < 0 ? (uint64_t)0 - (uint64_t)v : (uint64_t)v;
    do {
        d[n++] = (char)('0' + u % 10);
        u /= 10;
    } while (u);
    if (v < 0)
        s[k++] = '-';
    while (n)
        s[k++] = d[--n];
    s[k] = '\0';
    return k;
}

int rp_ns_text(int64_t ns, char *s)
{
    uint64_t u = ns < 0 ? (uint64_t)0 - (uint64_t)ns : (uint64_t)ns;
    int k = 0;
    if (ns < 0)
        s[k++] = '-';
    k += i64_text((int64_t)(u / 1000000000u), s + k);
    unsigned frac = (unsigned)(u % 1000000000u);
    if (frac) {
        char f[10];
        snprintf(f, sizeof f, "%09u", frac);
        int fn = 9;
        while (fn > 0 && f[fn - 1] == '0')
            fn--;
        s[k++] = '.';
        memcpy(s + k, f, (size_t)fn);
        k += fn;
    }
    s[k] = '\0';
    return k;
}

/* x / d rounded half away from zero (d > 0). */
static int64_t div_round(int64_t x, int64_t d)
{
    return x >= 0 ? (x + d / 2) / d : -((-x + d / 2) / d);
}

/* The name as a CSV cell: quoted when it holds a comma, quote, blank at an end. */
static void csv_name(buf_t *b, const char *s)
{
    size_t n = strlen(s);
    bool quote = n == 0 || s[0] == ' ' || s[n - 1] == ' ' || strpbrk(s, ",\"\r\n");
    if (!quote) {
        buf_append(b, s, n);
        return;
    }
    buf_putc(b, '"');
    for (const char *p = s; *p; p++) {
        if (*p == '"')
            buf_putc(b, '"');
        buf_putc(b, *p);
    }
    buf_putc(b, '"');
}

int rp_fmt_init(rp_fmt_t *f, const rp_table_t *tab, rp_format_t format, const char *measurement,
                int64_t unit_ns)
{
    memset(f, 0, sizeof *f);
    f->format = format;
    f->measurement = measurement;
    f->unit_ns = unit_ns > 0 ? unit_ns : 1;
    buf_init(&f->keys, 0);
    f->key_off = malloc(((size_t)tab->n_cols + 1) * sizeof *f->key_off);
    if (!f->key_off)
        return TD_ENOMEM;
    for (int k = 0; k < tab->n_cols; k++) {
        f->key_off[k] = f->keys.len;
        const char *s = tab->names[k];
        switch (format) {
        case RP_LP: /* field keys escape comma, equals sign and space */
            for (const char *p = s; *p; p++) {
                if (*p == ',' || *p == '=' || *p == ' ')
                    buf_putc(&f->keys, '\\');
                buf_putc(&f->keys, *p);
            }
            buf_putc(&f->keys, '=');
            break;
        case RP_CSV:
            buf_putc(&f->keys, ',');
            csv_name(&f->keys, s);
            break;
        case RP_JSON:
            buf_json_str(&f->keys, s);
            buf_puts(&f->keys, ":[");
            break;
        case RP_JSON_LIST:
            buf_putc(&f->keys, ',');
            buf_json_str(&f->keys, s);
            buf_putc(&f->keys, ':');
            break;
        }
    }
    f->key_off[tab->n_cols] = f->keys.len;
    if (buf_error(&f->keys)) {
        rp_fmt_free(f);
        return TD_ENOMEM;
    }
    return 0;
}

void rp_fmt_free(rp_fmt_t *f)
{
    buf_reset(&f->keys);
    free(f->key_off);
    f->key_off = NULL;
}

static void key(buf_t *b, const rp_fmt_t *f, int k)
{
    buf_append(b, buf_str(&f->keys) + f->key_off[k], f->key_off[k + 1] - f->key_off[k]);
}

static void cell(buf_t *b, const rp_table_t *tab, const rp_cell_t *c)
{
    buf_append(b, tab->text + c->off, c->len);
}

size_t rp_format(const rp_fmt_t *f, const rp_table_t *tab, size_t from, size_t to,
                 int64_t offset_ns, buf_t *out)
{
    size_t samples = 0, nc = (size_t)tab->n_cols;
    char ts[32];
    int tn;
    switch (f->format) {
    case RP_LP: {
        size_t ml = strlen(f->measurement);
        for (size_t r = from; r < to; r++) {
            const rp_cell_t *row = &tab->cells[r * nc];
            bool any = false;
            for (size_t k = 0; k < nc; k++) {
                if (!row[k].len)
                    continue;
                if (!any) {
                    buf_append(out, f->measurement, ml);
                    buf_putc(out, ' ');
                } else
                    buf_putc(out, ',');
                any = true;
                key(out, f, (int)k);
                cell(out, tab, &row[k]);
                samples++;
            }
            if (!any)
                continue;
            buf_putc(out, ' ');
            tn = i64_text(div_round(tab->t_ns[r] + offset_ns, f->unit_ns), ts);
            buf_append(out, ts, (size_t)tn);
            buf_putc(out, '\n');
        }
        break;
    }
    case RP_CSV:
        buf_putc(out, 't');
        buf_append(out, buf_str(&f->keys), f->key_off[nc]); /* ",name" for each column */
        buf_putc(out, '\n');
        for (size_t r = from; r < to; r++) {
            const rp_cell_t *row = &tab->cells[r * nc];
            size_t before = samples;
            for (size_t k = 0; k < nc; k++)
                samples += row[k].len ? 1 : 0;
            if (samples == before)
                continue;
            tn = rp_ns_text(tab->t_ns[r] + offset_ns, ts);
            buf_append(out, ts, (size_t)tn);
            for (size_t k = 0; k < nc; k++) {
                buf_putc(out, ',');
                cell(out, tab, &row[k]);
            }
            buf_putc(out, '\n');
        }
        break;
    case RP_JSON:
        buf_puts(out, "{\"t0\":");
        tn = rp_ns_text(tab->t_ns[from] + offset_ns, ts);
        buf_append(out, ts, (size_t)tn);
        buf_printf(out, ",\"rate_hz\":%.17g,\"channels\":{", tab->rate_hz > 0 ? tab->rate_hz : 1.0);
        for (size_t k = 0; k < nc; k++) {
            if (k)
                buf_putc(out, ',');
            key(out, f, (int)k);
            for (size_t r = from; r < to; r++) {
                const rp_cell_t *c = &tab->cells[r * nc + k];
                if (r > from)
                    buf_putc(out, ',');
                if (c->len) {
                    cell(out, tab, c);
                    samples++;
                } else
                    buf_puts(out, "null");
            }
            buf_putc(out, ']');
        }
        buf_puts(out, "}}");
        break;
    case RP_JSON_LIST: {
        bool first = true;
        buf_putc(out, '[');
        for (size_t r = from; r < to; r++) {
            const rp_cell_t *row = &tab->cells[r * nc];
            size_t before = samples;
            for (size_t k = 0; k < nc; k++)
                samples += row[k].len ? 1 : 0;
            if (samples == before)
                continue;
            buf_puts(out, first ? "{\"t\":" : ",{\"t\":");
            first = false;
            tn = rp_ns_text(tab->t_ns[r] + offset_ns, ts);
            buf_append(out, ts, (size_t)tn);
            for (size_t k = 0; k < nc; k++)
                if (row[k].len) {
                    key(out, f, (int)k);
                    cell(out, tab, &row[k]);
                }
            buf_putc(out, '}');
        }
        buf_putc(out, ']');
        break;
    }
    }
    return samples;
}
