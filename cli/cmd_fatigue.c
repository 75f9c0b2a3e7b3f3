/* torsion fatigue: the fatigue a recorded run (a CSV as torsion simulate
 * writes it) consumed at each shaft section of the plant: rainflow cycles,
 * Miner damage, damage rate per hour and the life at that rate
 * (monitor/fatigue.h, docs/fatigue.md). The file is read as a stream, in
 * batches of --chunk rows, so its size is not bounded by memory. */
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>

#include "args.h"
#include "cmds.h"
#include "common/buf.h"
#include "common/err.h"
#include "ingest/ingest.h"
#include "monitor/fatigue.h"

static const char *fatigue_help =
    "usage: torsion fatigue FILE.csv [--plant FILE] [--json] [--from S] [--chunk N] [--gate PA]\n"
    "  Fatigue consumed at each section of the plant file (\"sections\"; without them one at\n"
    "  each torque-meter) by the run in FILE.csv (header t,...,shaft_in_torque_Nm,\n"
    "  shaft_out_torque_Nm,...: torsion simulate's output; an empty cell is no sample).\n"
    "  Per section: rainflow cycles (ASTM E1049-85), those at or above the endurance limit,\n"
    "  the largest equivalent amplitude (Goodman), the Miner damage D, the damage rate per\n"
    "  hour over the run's duration and the life at that rate (1 / rate, hours).\n"
    "  --from S   count only rows with t >= S (skip a start-up)\n"
    "  --chunk N  rows per batch fed to the counters (default 4096; any N gives the same\n"
    "             result)\n"
    "  --gate PA  rainflow hysteresis gate on the equivalent stress (default 1e6 Pa)\n"
    "  --json     one JSON object instead of the table\n";

#define LINE_MAX_BYTES (1u << 20) /* longest CSV line read */

static const char *const channel_cols[2] = {"shaft_in_torque_Nm", "shaft_out_torque_Nm"};
static const char *const channel_names[2] = {"shaft_in", "shaft_out"};

typedef struct {
    const char *path;
    FILE *f;
    char *line;
    size_t cap;
    size_t lineno;
    int n_cols;
    int col_t;
    int col[2]; /* column of each channel, -1 when absent */
} reader_t;

typedef struct {
    long rows;          /* rows counted (t >= from) */
    double t0, t1;      /* first and last counted t, s */
    long samples[2];    /* per channel */
} run_t;

static int bad(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static int bad(const char *fmt, ...)
{
    va_list ap;
    fputs("torsion fatigue: ", stderr);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
    return 2;
}

/* The next line without its "\r\n"/"\n"; 1 at the end, 0, or 2 after a message. */
static int next_line(reader_t *r, size_t *len)
{
    ssize_t n = getline(&r->line, &r->cap, r->f);

    if (n < 0)
        return ferror(r->f) ? bad("%s: read error", r->path) : 1;
    r->lineno++;
    if ((size_t)n > LINE_MAX_BYTES)
        return bad("%s: line %zu: longer than %u bytes", r->path, r->lineno, LINE_MAX_BYTES);
    if (memchr(r->line, '\0', (size_t)n))
        return bad("%s: line %zu: a NUL byte (not a CSV text file)", r->path, r->lineno);
    while (n > 0 && (r->line[n - 1] == '\n' || r->line[n - 1] == '\r'))
        r->line[--n] = '\0';
    *len = (size_t)n;
    return 0;
}

static int read_header(reader_t *r, const plant_t *p)
{
    size_t len;
    int rc;
    char *s;

    do {
        if ((rc = next_line(r, &len)) == 1)
            return bad("%s: empty (expected a header t,<channel>,...)", r->path);
        if (rc)
            return rc;
    } while (len == 0);
    s = r->line;
    if (r->lineno == 1 && len >= 3 && memcmp(s, "\xEF\xBB\xBF", 3) == 0)
        s += 3;
    r->col_t = r->col[0] = r->col[1] = -1;
    r->n_cols = 0;
    for (char *c = s;; r->n_cols++) {
        char *e = strchr(c, ',');
        size_t n = e ? (size_t)(e - c) : strlen(c);
        if (n == 1 && c[0] == 't')
            r->col_t = r->n_cols;
        for (int k = 0; k < 2; k++)
            if (n == strlen(channel_cols[k]) && !memcmp(c, channel_cols[k], n))
                r->col[k] = r->n_cols;
        if (!e) {
            r->n_cols++;
            break;
        }
        c = e + 1;
    }
    if (r->col_t < 0)
        return bad("%s: line %zu: no column t in the header", r->path, r->lineno);
    for (int i = 0; i < p->n_sections; i++) {
        int k = p->sections[i].torque;
        if (r->col[k] < 0)
            return bad("%s: line %zu: no column %s in the header (section \"%s\" sees it)",
                       r->path, r->lineno, channel_cols[k], p->sections[i].name);
    }
    return 0;
}

/* Splits the current line into its cells: t and each channel's value (NAN:
 * an empty cell). 0 or 2 after a message. */
static int read_row(reader_t *r, double *t, double v[2])
{
    char *c = r->line;
    int n = 0;

    v[0] = v[1] = NAN;
    *t = NAN;
    for (;; n++) {
        char *e = strchr(c, ',');
        size_t len = e ? (size_t)(e - c) : strlen(c);
        int k = n == r->col[0] ? 0 : n == r->col[1] ? 1 : -1;
        if (n == r->col_t || k >= 0) {
            double x;
            if (len == 0 && n == r->col_t)
                return bad("%s: line %zu: t is empty", r->path, r->lineno);
            if (len > 0 && ingest_number(c, len, &x))
                return bad("%s: line %zu: %s: not a finite number: '%.*s'", r->path, r->lineno,
                           n == r->col_t ? "t" : channel_cols[k], len > 40 ? 40 : (int)len, c);
            if (n == r->col_t)
                *t = x;
            else if (len > 0)
                v[k] = x;
        }
        if (!e)
            break;
        c = e + 1;
    }
    if (n + 1 != r->n_cols)
        return bad("%s: line %zu: %d cells, the header has %d", r->path, r->lineno, n + 1,
                   r->n_cols);
    return 0;
}

/* Reads the rows and feeds them to f in batches of chunk rows. */
static int count_file(reader_t *r, const plant_t *p, fatigue_t *f, size_t chunk, double from,
                      run_t *run)
{
    double *buf[2] = {malloc(chunk * sizeof(double)), malloc(chunk * sizeof(double))};
    size_t fill[2] = {0, 0}, len;
    double t_prev = -INFINITY;
    int rc = 0;

    if (!buf[0] || !buf[1]) {
        rc = bad("out of memory (--chunk %zu)", chunk);
        goto out_free_buf;
    }
    if ((rc = read_header(r, p)))
        goto out_free_buf;
    while ((rc = next_line(r, &len)) == 0) {
        double t, v[2];
        if (len == 0)
            continue;
        if ((rc = read_row(r, &t, v)))
            goto out_free_buf;
        if (t < t_prev) {
            rc = bad("%s: line %zu: t = %.17g goes back (the row before has %.17g)", r->path,
                     r->lineno, t, t_prev);
            goto out_free_buf;
        }
        t_prev = t;
        if (t < from)
            continue;
        if (run->rows++ == 0)
            run->t0 = t;
        run->t1 = t;
        for (int k = 0; k < 2; k++) {
            if (isnan(v[k]))
                continue;
            run->samples[k]++;
            buf[k][fill[k]++] = v[k];
            if (fill[k] == chunk) {
                fatigue_feed(f, (plant_torque_t)k, buf[k], fill[k]);
                fill[k] = 0;
            }
        }
    }
    if (rc != 1)
        goto out_free_buf;
    rc = 0;
    for (int k = 0; k < 2; k++)
        fatigue_feed(f, (plant_torque_t)k, buf[k], fill[k]);
    if (run->rows == 0)
        rc = bad("%s: no data rows%s", r->path, from > -INFINITY ? " at or after --from" : "");

out_free_buf:
    free(buf[0]);
    free(buf[1]);
    return rc;
}

static void print_table(const char *path, const plant_t *p, fatigue_t *f, const run_t *run,
                        double gate)
{
    double hours = (run->t1 - run->t0) / 3600;

    printf("%s: %ld rows, t = %.3f .. %.3f s (%.3f s); gate %g MPa; plant \"%s\"\n", path,
           run->rows, run->t0, run->t1, run->t1 - run->t0, gate / 1e6, p->name);
    printf("%-16s %-9s %7s %7s %5s %-12s %10s %9s %9s %9s %11s %11s %11s\n", "section", "channel",
           "d_o/mm", "d_i/mm", "Kt", "material", "cycles", ">=S_e", "range/MPa", "S_ar/MPa",
           "damage", "damage/h", "life/h");
    for (int i = 0; i < fatigue_n_sections(f); i++) {
        const plant_section_t *s = fatigue_section(f, i);
        fatigue_account_t a;
        char rate[32] = "-", life[32] = "-";
        fatigue_account(f, i, &a);
        if (hours > 0) {
            snprintf(rate, sizeof rate, "%.4g", a.damage / hours);
            snprintf(life, sizeof life, "%.4g", hours / a.damage); /* inf when D = 0 */
        }
        printf("%-16s %-9s %7.2f %7.2f %5.2f %-12s %10.1f %9.1f %9.2f %9.2f %11.4g %11s %11s\n",
               s->name, channel_names[s->torque], 1e3 * s->d_o, 1e3 * s->d_i, s->Kt,
               fatigue_material(f, s->material)->name, a.cycles, a.cycles_damaging,
               a.max_range_Pa / 1e6, a.max_amplitude_Pa / 1e6, a.damage, rate, life);
    }
}

static int print_json(const char *path, const plant_t *p, fatigue_t *f, const run_t *run,
                      double gate)
{
    static const char *const below[] = {"haibach", "cutoff", "basquin"};
    double hours = (run->t1 - run->t0) / 3600;
    buf_t b = BUF_INIT;
    char *text;
    int err;

    buf_puts(&b, "{\"file\":");
    buf_json_str(&b, path);
    buf_puts(&b, ",\"plant\":");
    buf_json_str(&b, p->name);
    buf_printf(&b, ",\"rows\":%ld,\"t0\":", run->rows);
    buf_json_num(&b, run->t0, 17);
    buf_puts(&b, ",\"t1\":");
    buf_json_num(&b, run->t1, 17);
    buf_puts(&b, ",\"duration_s\":");
    buf_json_num(&b, run->t1 - run->t0, 17);
    buf_puts(&b, ",\"gate_Pa\":");
    buf_json_num(&b, gate, 17);
    buf_puts(&b, ",\"sections\":[");
    for (int i = 0; i < fatigue_n_sections(f); i++) {
        const plant_section_t *s = fatigue_section(f, i);
        const plant_material_t *m = fatigue_material(f, s->material);
        fatigue_account_t a, c;
        fatigue_account(f, i, &a);
        fatigue_account_closed(f, i, &c);
        buf_puts(&b, i ? ",{\"name\":" : "{\"name\":");
        buf_json_str(&b, s->name);
        buf_puts(&b, ",\"element\":");
        buf_json_str(&b, p->elements[s->element].name);
        buf_printf(&b, ",\"torque\":\"%s\",\"outer_diameter_m\":", channel_names[s->torque]);
        buf_json_num(&b, s->d_o, 17);
        buf_puts(&b, ",\"inner_diameter_m\":");
        buf_json_num(&b, s->d_i, 17);
        buf_puts(&b, ",\"Kt\":");
        buf_json_num(&b, s->Kt, 17);
        buf_puts(&b, ",\"material\":{\"name\":");
        buf_json_str(&b, m->name);
        buf_puts(&b, ",\"ultimate_strength_Pa\":");
        buf_json_num(&b, m->S_u, 17);
        buf_puts(&b, ",\"fatigue_strength_coefficient_Pa\":");
        buf_json_num(&b, m->sigma_f, 17);
        buf_puts(&b, ",\"fatigue_strength_exponent\":");
        buf_json_num(&b, m->b, 17);
        buf_puts(&b, ",\"endurance_limit_Pa\":");
        buf_json_num(&b, m->S_e, 17);
        buf_printf(&b, ",\"below_endurance_limit\":\"%s\"}", below[m->below]);
        buf_printf(&b, ",\"samples\":%ld,\"cycles\":", a.samples);
        buf_json_num(&b, a.cycles, 17);
        buf_puts(&b, ",\"cycles_damaging\":");
        buf_json_num(&b, a.cycles_damaging, 17);
        buf_puts(&b, ",\"max_range_Pa\":");
        buf_json_num(&b, a.max_range_Pa, 17);
        buf_puts(&b, ",\"max_amplitude_Pa\":");
        buf_json_num(&b, a.max_amplitude_Pa, 17);
        buf_puts(&b, ",\"damage\":");
        buf_json_num(&b, a.damage, 17);
        buf_puts(&b, ",\"damage_closed\":");
        buf_json_num(&b, c.damage, 17);
        buf_puts(&b, ",\"damage_per_hour\":");
        buf_json_num(&b, hours > 0 ? a.damage / hours : NAN, 17);
        buf_puts(&b, ",\"life_hours\":"); /* null: no damage (infinite) or no duration */
        buf_json_num(&b, hours > 0 ? hours / a.damage : NAN, 17);
        buf_putc(&b, '}');
    }
    buf_puts(&b, "]}\n");
    if (!(text = buf_finish(&b, &err)))
        return bad("%s", td_strerror(err));
    fputs(text, stdout);
    free(text);
    return 0;
}

/* The first argument that is neither an option nor an option's value. */
static const char *positional(int argc, char **argv, const arg_opt_t *opts, char **rest, int *nr)
{
    const char *file = NULL;

    *nr = 0;
    for (int i = 0; i < argc; i++) {
        if (strncmp(argv[i], "--", 2) != 0 && !file) {
            bool is_value = false;
            if (i > 0 && strncmp(argv[i - 1], "--", 2) == 0 && !strchr(argv[i - 1], '='))
                for (const arg_opt_t *o = opts; o->name; o++)
                    if (o->has_value && strcmp(argv[i - 1] + 2, o->name) == 0)
                        is_value = true;
            if (!is_value) {
                file = argv[i];
                continue;
            }
        }
        rest[(*nr)++] = argv[i];
    }
    return file;
}

int cmd_fatigue(int argc, char **argv)
{
    arg_opt_t opts[] = {
        {"plant", true, NULL}, {"json", false, NULL}, {"from", true, NULL},
        {"chunk", true, NULL}, {"gate", true, NULL},  {"help", false, NULL},
        {NULL, false, NULL},
    };
    char **rest = malloc(((size_t)argc + 1) * sizeof *rest);
    reader_t r = {0};
    run_t run = {0};
    fatigue_config_t cfg;
    fatigue_t *f = NULL;
    double from = -INFINITY, chunk = 4096;
    char why[320];
    plant_t *p;
    int nr, rc;

    if (!rest)
        return bad("out of memory");
    r.path = positional(argc, argv, opts, rest, &nr);
    rc = args_parse("fatigue", nr, rest, opts);
    free(rest);
    if (rc)
        return 2;
    if (args_get(opts, "help")) {
        fputs(fatigue_help, stdout);
        return 0;
    }
    if (!r.path)
        return bad("no FILE.csv (see torsion fatigue --help)");
    fatigue_config_default(&cfg);
    if (args_get(opts, "from") && args_double("fatigue", "from", args_get(opts, "from"), &from))
        return 2;
    if (args_get(opts, "chunk")) {
        if (args_double("fatigue", "chunk", args_get(opts, "chunk"), &chunk))
            return 2;
        if (!(chunk >= 1 && chunk <= 1e7 && floor(chunk) == chunk))
            return bad("--chunk: must be a whole number of rows in [1, 1e7], got %s",
                       args_get(opts, "chunk"));
    }
    if (args_get(opts, "gate")) {
        if (args_double("fatigue", "gate", args_get(opts, "gate"), &cfg.gate_Pa))
            return 2;
        if (cfg.gate_Pa < 0)
            return bad("--gate: must be >= 0 Pa, got %s", args_get(opts, "gate"));
    }
    if (!(p = malloc(sizeof *p)))
        return bad("out of memory");
    if ((rc = cli_load_plant("fatigue", args_get(opts, "plant"), p)))
        goto out_free_plant;
    if (p->n_sections == 0) {
        rc = bad("%s: the plant has no sections (\"sections\": [])",
                 args_get(opts, "plant") ? args_get(opts, "plant") : "built-in reference plant");
        goto out_free_plant;
    }
    if (!(f = fatigue_create(p, &cfg, why, sizeof why))) {
        rc = bad("%s", why);
        goto out_free_plant;
    }
    if (!(r.f = fopen(r.path, "r"))) {
        rc = bad("%s: cannot read: %s", r.path, strerror(errno));
        goto out_destroy_fatigue;
    }
    if ((rc = count_file(&r, p, f, (size_t)chunk, from, &run)))
        goto out_close_file;
    if (args_get(opts, "json"))
        rc = print_json(r.path, p, f, &run, cfg.gate_Pa);
    else
        print_table(r.path, p, f, &run, cfg.gate_Pa);
    if (fflush(stdout) != 0)
        rc = bad("writing the output failed");

out_close_file:
    fclose(r.f);
    free(r.line);
out_destroy_fatigue:
    fatigue_destroy(f);
out_free_plant:
    free(p);
    return rc;
}
