/* torsion design: the housing-support design study. Scans the support
 * stiffness K0 and the damping (constant c, or the semi-active law's c_base
 * and epsilon) over simulated runs of the paper's two cases, applies the
 * housing-angle and damping limits, and prints the Pareto front of resonant
 * reduction, start-up reduction and housing stroke (control/design.h). */
#include <cjson/cJSON.h>
#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "args.h"
#include "cmds.h"
#include "common/err.h"
#include "control/design.h"

#define RANGE_MAX_N    200   /* points of one axis */
#define DESIGN_MAX_PTS 20000 /* points of a whole scan (about 4 minutes) */
#define PAPER_RES      0.41  /* the paper's constant-damping reductions (section 4) */
#define PAPER_START    0.47

static const char *design_help =
    "usage: torsion design [--plant FILE] [--model hybrid|fem] [--no-static-correction]\n"
    "                      [--law constant|semi-active|both] [--k0 LO:HI:N] [--c LO:HI:N]\n"
    "                      [--c-base LO:HI:N] [--epsilon LO:HI:N] [--no-refine] [--refine-epsilon]\n"
    "                      [--refine-scan N]\n"
    "                      [--max-housing-angle RAD] [--max-stroke-mm MM] [--c-max C]\n"
    "                      [--all] [--json] [--csv FILE]\n"
    "Evaluates housing-support designs over simulated runs of the paper's two cases\n"
    "(resonant: k = 0.425, window 3..8 s; start-up: k = 1, window 0..2 s) and prints the\n"
    "Pareto front of resonant reduction, start-up reduction (both of J against the\n"
    "passive drive with a rigid housing, as torsion optimize) and housing stroke.\n"
    "  --k0 LO:HI:N        support stiffness K0, N m/rad, N log-spaced values\n"
    "                      (default 1000:7900:8)\n"
    "  --c LO:HI:N         constant law: damping per actuator, N s/m, N equally spaced\n"
    "                      (default c_min:c_max:26)\n"
    "  --c-base LO:HI:N    semi-active law: its constant part, N s/m, equally spaced\n"
    "                      (default 1125:1125:1)\n"
    "  --epsilon LO:HI:N   semi-active law: epsilon, N log-spaced values (default 0.5:8:5)\n"
    "  --law L             which laws to scan (default constant)\n"
    "  --no-refine         constant law: skip the optimal c per K0 and case (Brent, as\n"
    "                      torsion optimize; --refine-scan N samples first, default 11)\n"
    "  --refine-epsilon    semi-active law: add the optimal epsilon within the --epsilon\n"
    "                      range per K0, c_base and case (Brent on ln epsilon to 1 %)\n"
    "  --max-housing-angle RAD, --max-stroke-mm MM\n"
    "                      limits of the peak housing angle over both runs (stroke = R angle)\n"
    "  --c-max C           the actuators' upper limit, N s/m (default the plant's)\n"
    "  --all               the table lists every point, not only the front\n"
    "  --json              every point (with feasibility and the pareto flag) and the inputs\n"
    "  --csv FILE          every point as CSV (scripts/figures.sh draws the front from it)\n"
    "A point outside a limit is reported as infeasible and kept off the front. K0 moves\n"
    "the housing mode: f_h is the mode with the largest housing share of its modal mass.\n";

typedef struct {
    double lo, hi;
    int n;
    bool log;
} range_t;

static double range_at(const range_t *r, int i)
{
    if (r->n == 1)
        return r->lo;
    double u = (double)i / (r->n - 1);
    return r->log ? r->lo * pow(r->hi / r->lo, u) : r->lo + u * (r->hi - r->lo);
}

/* "LO:HI:N": N >= 1 (N = 1 needs LO = HI), LO < HI otherwise; log needs LO > 0 */
static int parse_range(const char *name, const char *text, bool log, double min_lo, range_t *r)
{
    if (!text)
        return 0;
    char *end;
    errno = 0;
    double lo = strtod(text, &end);
    if (end == text || *end != ':')
        goto out_bad_form;
    const char *p = end + 1;
    double hi = strtod(p, &end);
    if (end == p || *end != ':')
        goto out_bad_form;
    p = end + 1;
    long n = strtol(p, &end, 10);
    if (end == p || *end != '\0' || errno)
        goto out_bad_form;
    if (!isfinite(lo) || !isfinite(hi)) {
        fprintf(stderr, "torsion design: --%s: LO and HI must be finite, got '%s'\n", name, text);
        return 2;
    }
    if (n < 1 || n > RANGE_MAX_N) {
        fprintf(stderr, "torsion design: --%s: N must be in [1, %d], got %ld\n", name, RANGE_MAX_N,
                n);
        return 2;
    }
    if (n == 1 ? lo != hi : !(lo < hi)) {
        fprintf(stderr,
                "torsion design: --%s: need LO < HI (or LO = HI with N = 1), got %g:%g:%ld\n", name,
                lo, hi, n);
        return 2;
    }
    if (log ? !(lo > 0) : !(lo >= min_lo)) {
        fprintf(stderr, "torsion design: --%s: LO must be %s %g, got %g\n", name,
                log ? ">" : ">=", log ? 0.0 : min_lo, lo);
        return 2;
    }
    *r = (range_t){lo, hi, (int)n, log};
    return 0;
out_bad_form:
    fprintf(stderr, "torsion design: --%s: expected LO:HI:N (e.g. 1000:7900:8), got '%s'\n", name,
            text);
    return 2;
}

static const char *reasons(unsigned bad)
{
    static const char *names[] = {"",       "c",        "angle",        "c,angle",
                                  "result", "c,result", "angle,result", "c,angle,result"};
    return names[bad & 7u];
}

static void print_row(const design_eval_t *e)
{
    char eps[16] = "-";
    if (e->at.law == DESIGN_SEMI_ACTIVE)
        snprintf(eps, sizeof eps, "%.3g", e->at.epsilon);
    printf("%-11s %8.0f %7.2f %7.1f %7s %7.1f %7.1f %8.1f %8.1f %8.1f %8.0f %s%s\n",
           design_law_name(e->at.law), e->at.K0, e->f_housing_hz, e->at.c, eps, 100 * e->red_res,
           100 * e->red_start, 1e3 * e->angle_rad, 1e3 * e->angle_pp_rad, e->stroke_mm, e->force_N,
           e->infeasible ? "infeasible:" : (e->pareto ? "front" : "-"), reasons(e->infeasible));
}

static void print_pick(const char *what, const design_eval_t *e, long i)
{
    if (i < 0) {
        printf("%s: none among the feasible points\n", what);
        return;
    }
    const design_eval_t *p = &e[i];
    printf("%s: %s K0 = %.0f N m/rad (f_h %.1f Hz), c%s = %.0f N s/m", what,
           design_law_name(p->at.law), p->at.K0, p->f_housing_hz,
           p->at.law == DESIGN_SEMI_ACTIVE ? "_base" : "", p->at.c);
    if (p->at.law == DESIGN_SEMI_ACTIVE)
        printf(", epsilon %.3g", p->at.epsilon);
    printf(": resonant %.1f %%, start-up %.1f %%, housing angle %.1f mrad, stroke %.1f mm\n",
           100 * p->red_res, 100 * p->red_start, 1e3 * p->angle_rad, p->stroke_mm);
}

/* by stroke, points not run (NAN stroke) last, then by K0 */
static int by_stroke(const void *a, const void *b)
{
    const design_eval_t *x = *(const design_eval_t *const *)a,
                        *y = *(const design_eval_t *const *)b;
    if (isnan(x->stroke_mm) || isnan(y->stroke_mm)) {
        if (isnan(x->stroke_mm) != isnan(y->stroke_mm))
            return isnan(x->stroke_mm) ? 1 : -1;
    } else if (x->stroke_mm != y->stroke_mm)
        return x->stroke_mm < y->stroke_mm ? -1 : 1;
    return (x->at.K0 > y->at.K0) - (x->at.K0 < y->at.K0);
}

static cJSON *num_or_null(double v)
{
    return isfinite(v) ? cJSON_CreateNumber(v) : cJSON_CreateNull();
}

static void add_range(cJSON *o, const char *name, const range_t *r, bool used)
{
    if (!used)
        return;
    cJSON *a = cJSON_AddObjectToObject(o, name);
    cJSON_AddNumberToObject(a, "lo", r->lo);
    cJSON_AddNumberToObject(a, "hi", r->hi);
    cJSON_AddNumberToObject(a, "n", r->n);
    cJSON_AddStringToObject(a, "spacing", r->log ? "log" : "linear");
}

static cJSON *point_json(const design_eval_t *e)
{
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "law", design_law_name(e->at.law));
    cJSON_AddNumberToObject(o, "K0_Nmprad", e->at.K0);
    cJSON_AddItemToObject(o, "f_housing_hz", num_or_null(e->f_housing_hz));
    cJSON_AddNumberToObject(o, e->at.law == DESIGN_SEMI_ACTIVE ? "c_base_Nspm" : "c_Nspm", e->at.c);
    if (e->at.law == DESIGN_SEMI_ACTIVE)
        cJSON_AddNumberToObject(o, "epsilon", e->at.epsilon);
    cJSON_AddItemToObject(o, "J_resonant", num_or_null(e->J_res));
    cJSON_AddItemToObject(o, "J_startup", num_or_null(e->J_start));
    cJSON_AddItemToObject(o, "reduction_resonant", num_or_null(e->red_res));
    cJSON_AddItemToObject(o, "reduction_startup", num_or_null(e->red_start));
    cJSON_AddItemToObject(o, "housing_angle_rad", num_or_null(e->angle_rad));
    cJSON_AddItemToObject(o, "housing_angle_pp_rad", num_or_null(e->angle_pp_rad));
    cJSON_AddItemToObject(o, "stroke_mm", num_or_null(e->stroke_mm));
    cJSON_AddItemToObject(o, "damper_force_N", num_or_null(e->force_N));
    cJSON_AddItemToObject(o, "c_mean_resonant_Nspm", num_or_null(e->c_mean_res));
    cJSON_AddNumberToObject(o, "fallbacks", (double)e->fallbacks);
    cJSON_AddBoolToObject(o, "feasible", e->infeasible == 0);
    cJSON *why = cJSON_AddArrayToObject(o, "infeasible");
    if (e->infeasible & DESIGN_BAD_C)
        cJSON_AddItemToArray(why, cJSON_CreateString("c outside [c_min, c_max]"));
    if (e->infeasible & DESIGN_BAD_ANGLE)
        cJSON_AddItemToArray(why, cJSON_CreateString("housing angle above the limit"));
    if (e->infeasible & DESIGN_BAD_RESULT)
        cJSON_AddItemToArray(why, cJSON_CreateString("figures not finite"));
    cJSON_AddBoolToObject(o, "pareto", e->pareto);
    return o;
}

static void add_pick(cJSON *o, const char *name, long i)
{
    if (i < 0)
        cJSON_AddNullToObject(o, name);
    else
        cJSON_AddNumberToObject(o, name, (double)i);
}

/* writes and closes f */
static int write_csv(FILE *f, const char *path, const design_eval_t *e, size_t n)
{
    fputs("law,K0_Nmprad,f_housing_hz,c_Nspm,epsilon,reduction_resonant,reduction_startup,"
          "housing_angle_rad,housing_angle_pp_rad,stroke_mm,damper_force_N,feasible,pareto\n",
          f);
    for (size_t i = 0; i < n; i++)
        fprintf(f, "%s,%.6g,%.6g,%.6g,%.6g,%.6f,%.6f,%.6g,%.6g,%.6g,%.6g,%d,%d\n",
                design_law_name(e[i].at.law), e[i].at.K0, e[i].f_housing_hz, e[i].at.c,
                e[i].at.law == DESIGN_SEMI_ACTIVE ? e[i].at.epsilon : NAN, e[i].red_res,
                e[i].red_start, e[i].angle_rad, e[i].angle_pp_rad, e[i].stroke_mm, e[i].force_N,
                e[i].infeasible == 0, e[i].pareto);
    if (fclose(f) != 0) {
        fprintf(stderr, "torsion design: --csv: %s: %s\n", path, strerror(errno));
        return 1;
    }
    return 0;
}

int cmd_design(int argc, char **argv)
{
    arg_opt_t opts[] = {{"plant", true, NULL},
                        {"model", true, NULL},
                        {"no-static-correction", false, NULL},
                        {"law", true, NULL},
                        {"k0", true, NULL},
                        {"c", true, NULL},
                        {"c-base", true, NULL},
                        {"epsilon", true, NULL},
                        {"no-refine", false, NULL},
                        {"refine-scan", true, NULL},
                        {"refine-epsilon", false, NULL},
                        {"max-housing-angle", true, NULL},
                        {"max-stroke-mm", true, NULL},
                        {"c-max", true, NULL},
                        {"all", false, NULL},
                        {"json", false, NULL},
                        {"csv", true, NULL},
                        {"help", false, NULL},
                        {NULL, false, NULL}};
    if (args_parse("design", argc, argv, opts))
        return 2;
    if (args_get(opts, "help")) {
        fputs(design_help, stdout);
        return 0;
    }
    plant_t p;
    if (cli_load_plant("design", args_get(opts, "plant"), &p))
        return 2;
    if (p.n_gears == 0 || p.gears[0].actuators < 1 || !(p.gears[0].arm_radius > 0) ||
        !p.has_motor) {
        fprintf(stderr, "torsion design: the plant needs a gear with housing actuators "
                        "(actuators >= 1, arm_radius > 0) and a motor\n");
        return 2;
    }
    design_config_t cfg;
    design_config_default(&cfg, &p);
    const char *model = args_get(opts, "model") ? args_get(opts, "model") : "hybrid";
    if (strcmp(model, "hybrid") && strcmp(model, "fem")) {
        fprintf(stderr, "torsion design: --model: expected hybrid or fem, got '%s'\n", model);
        return 2;
    }
    cfg.model = model[0] == 'h' ? SIM_HYBRID : SIM_FEM;
    cfg.no_static_correction = args_get(opts, "no-static-correction") != NULL;
    const char *law = args_get(opts, "law") ? args_get(opts, "law") : "constant";
    bool use_c = !strcmp(law, "constant") || !strcmp(law, "both");
    bool use_sa = !strcmp(law, "semi-active") || !strcmp(law, "both");
    if (!use_c && !use_sa) {
        fprintf(stderr, "torsion design: --law: expected constant, semi-active or both, got '%s'\n",
                law);
        return 2;
    }
    /* an axis of a law that is not scanned would be ignored: refuse it */
    const char *only_c[] = {"c", "no-refine"}, *only_sa[] = {"c-base", "epsilon", "refine-epsilon"};
    for (int i = 0; i < 2; i++)
        if (!use_c && args_get(opts, only_c[i])) {
            fprintf(stderr,
                    "torsion design: --%s: applies to the constant law (--law constant or both)\n",
                    only_c[i]);
            return 2;
        }
    for (int i = 0; i < 3; i++)
        if (!use_sa && args_get(opts, only_sa[i])) {
            fprintf(stderr,
                    "torsion design: --%s: applies to the semi-active law (--law semi-active or "
                    "both)\n",
                    only_sa[i]);
            return 2;
        }
    if (args_get(opts, "c-max")) {
        if (args_double("design", "c-max", args_get(opts, "c-max"), &cfg.c_max))
            return 2;
        if (!(cfg.c_max > cfg.c_min)) {
            fprintf(stderr, "torsion design: --c-max: must be > c_min = %g N s/m, got %g\n",
                    cfg.c_min, cfg.c_max);
            return 2;
        }
    }
    const char *limits[] = {"max-housing-angle", "max-stroke-mm"};
    for (int i = 0; i < 2; i++) {
        if (!args_get(opts, limits[i]))
            continue;
        double v;
        if (args_double("design", limits[i], args_get(opts, limits[i]), &v))
            return 2;
        if (!(v > 0)) {
            fprintf(stderr, "torsion design: --%s: must be > 0, got %g\n", limits[i], v);
            return 2;
        }
        double rad = i == 0 ? v : v * 1e-3 / p.gears[0].arm_radius;
        cfg.max_angle_rad = fmin(cfg.max_angle_rad, rad);
    }
    range_t rk = {1000, 7900, 8, true}, rc = {cfg.c_min, cfg.c_max, 26, false};
    range_t rb = {1125, 1125, 1, false}, re = {0.5, 8, 5, true};
    if (parse_range("k0", args_get(opts, "k0"), true, 0, &rk) ||
        parse_range("c", args_get(opts, "c"), false, 0, &rc) ||
        parse_range("c-base", args_get(opts, "c-base"), false, 0, &rb) ||
        parse_range("epsilon", args_get(opts, "epsilon"), true, 0, &re))
        return 2;
    double rscan = 11;
    if (args_get(opts, "refine-scan") &&
        args_double("design", "refine-scan", args_get(opts, "refine-scan"), &rscan))
        return 2;
    if (!(rscan >= 3 && rscan <= 64 && floor(rscan) == rscan)) {
        fprintf(stderr,
                "torsion design: --refine-scan: must be a whole number in [3, 64], got %g\n",
                rscan);
        return 2;
    }
    bool refine = use_c && !args_get(opts, "no-refine");
    bool refine_eps = use_sa && args_get(opts, "refine-epsilon");
    if (args_get(opts, "refine-scan") && !refine && !refine_eps) {
        fprintf(stderr, "torsion design: --refine-scan: there is no refinement to scan for (the "
                        "constant law without --no-refine, or --refine-epsilon)\n");
        return 2;
    }
    if (refine_eps && !(re.hi > re.lo)) {
        fprintf(stderr, "torsion design: --refine-epsilon: needs an --epsilon range LO:HI:N with "
                        "LO < HI to search in, got %g:%g\n",
                re.lo, re.hi);
        return 2;
    }
    size_t n_max = (size_t)rk.n * ((use_c ? (size_t)rc.n + (refine ? 2u : 0u) : 0u) +
                                   (use_sa ? (size_t)rb.n * ((size_t)re.n + (refine_eps ? 2u : 0u))
                                           : 0u));
    if (n_max > DESIGN_MAX_PTS) {
        fprintf(stderr, "torsion design: the scan has %zu points, more than %d: use coarser axes\n",
                n_max, DESIGN_MAX_PTS);
        return 2;
    }
    char why[320] = "";
    /* opened before the scan: a bad path costs no runs */
    FILE *csv = NULL;
    if (args_get(opts, "csv") && !(csv = fopen(args_get(opts, "csv"), "w"))) {
        fprintf(stderr, "torsion design: --csv: %s: %s\n", args_get(opts, "csv"), strerror(errno));
        return 2;
    }
    design_t *d = malloc(sizeof *d);
    design_eval_t *e = calloc(n_max, sizeof *e);
    const design_eval_t **order = calloc(n_max, sizeof *order);
    double *fh = calloc((size_t)rk.n, sizeof *fh);
    int status = 0;
    if (!d || !e || !order || !fh) {
        fprintf(stderr, "torsion design: out of memory\n");
        status = 1;
        goto out_free;
    }
    int rcode = design_init(d, &p, &cfg, why, sizeof why);
    if (rcode) {
        fprintf(stderr, "torsion design: %s\n", why[0] ? why : td_strerror(rcode));
        status = rcode == TD_EINVAL ? 2 : 1;
        goto out_free;
    }
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    size_t n = 0;
    for (int ik = 0; ik < rk.n; ik++) {
        double K0 = range_at(&rk, ik);
        if ((rcode = design_housing_mode(&d->plant, K0, &fh[ik], why, sizeof why)) != 0) {
            fprintf(stderr, "torsion design: K0 = %g: %s\n", K0, why);
            status = 1;
            goto out_free;
        }
        size_t first = n;
        for (int ic = 0; use_c && ic < rc.n; ic++) {
            design_point_t pt = {.K0 = K0, .law = DESIGN_CONSTANT, .c = range_at(&rc, ic)};
            if ((rcode = design_eval(d, &pt, &e[n++], why, sizeof why)) != 0)
                goto out_run_failed;
        }
        for (int w = 0; refine && w < 2; w++)
            if ((rcode = design_refine(d, K0, w == 0 ? DESIGN_RESONANT : DESIGN_STARTUP, (int)rscan,
                                       1.0, &e[n++], why, sizeof why)) != 0)
                goto out_run_failed;
        for (int ib = 0; use_sa && ib < rb.n; ib++)
            for (int ie = 0; ie < re.n; ie++) {
                design_point_t pt = {.K0 = K0,
                                     .law = DESIGN_SEMI_ACTIVE,
                                     .c = range_at(&rb, ib),
                                     .epsilon = range_at(&re, ie)};
                if ((rcode = design_eval(d, &pt, &e[n++], why, sizeof why)) != 0)
                    goto out_run_failed;
            }
        for (int ib = 0; refine_eps && ib < rb.n; ib++)
            for (int w = 0; w < 2; w++)
                if ((rcode = design_refine_epsilon(d, K0, range_at(&rb, ib), re.lo, re.hi,
                                                   w == 0 ? DESIGN_RESONANT : DESIGN_STARTUP,
                                                   (int)rscan, 0.01, &e[n++], why, sizeof why)) != 0)
                    goto out_run_failed;
        for (size_t i = first; i < n; i++)
            e[i].f_housing_hz = fh[ik];
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    size_t front = design_pareto(e, n), feasible = 0;
    for (size_t i = 0; i < n; i++)
        feasible += e[i].infeasible == 0;
    long near = design_nearest(e, n, PAPER_RES, PAPER_START);
    long b_res = design_best(e, n, PAPER_RES, -INFINITY);
    long b_start = design_best(e, n, -INFINITY, PAPER_START);
    long b_both = design_best(e, n, PAPER_RES, PAPER_START);
    long top_res = design_top(e, n, DESIGN_RESONANT), top_start = design_top(e, n, DESIGN_STARTUP);
    double secs = (double)(t1.tv_sec - t0.tv_sec) + 1e-9 * (double)(t1.tv_nsec - t0.tv_nsec);

    if (csv) {
        status = write_csv(csv, args_get(opts, "csv"), e, n);
        csv = NULL;
        if (status)
            goto out_free;
    }
    if (args_get(opts, "json")) {
        cJSON *root = cJSON_CreateObject(), *in = cJSON_AddObjectToObject(root, "inputs");
        cJSON_AddStringToObject(in, "model", model);
        cJSON_AddBoolToObject(in, "static_correction", !cfg.no_static_correction);
        cJSON_AddStringToObject(in, "law", law);
        add_range(in, "k0", &rk, true);
        add_range(in, "c", &rc, use_c);
        add_range(in, "c_base", &rb, use_sa);
        add_range(in, "epsilon", &re, use_sa);
        cJSON_AddBoolToObject(in, "refine", refine);
        cJSON_AddBoolToObject(in, "refine_epsilon", refine_eps);
        if (refine || refine_eps)
            cJSON_AddNumberToObject(in, "refine_scan", rscan);
        cJSON_AddNumberToObject(in, "c_min_Nspm", cfg.c_min);
        cJSON_AddNumberToObject(in, "c_max_Nspm", cfg.c_max);
        cJSON_AddItemToObject(in, "max_housing_angle_rad", num_or_null(cfg.max_angle_rad));
        cJSON_AddNumberToObject(in, "arm_radius_m", p.gears[0].arm_radius);
        cJSON *ps = cJSON_AddObjectToObject(root, "passive");
        cJSON_AddNumberToObject(ps, "J_resonant", d->J_passive_res);
        cJSON_AddNumberToObject(ps, "J_startup", d->J_passive_start);
        cJSON *arr = cJSON_AddArrayToObject(root, "points");
        for (size_t i = 0; i < n; i++)
            cJSON_AddItemToArray(arr, point_json(&e[i]));
        cJSON_AddNumberToObject(root, "feasible", (double)feasible);
        cJSON_AddNumberToObject(root, "front", (double)front);
        cJSON *pp = cJSON_AddObjectToObject(root, "paper");
        cJSON_AddNumberToObject(pp, "reduction_resonant", PAPER_RES);
        cJSON_AddNumberToObject(pp, "reduction_startup", PAPER_START);
        add_pick(pp, "nearest", near);
        add_pick(pp, "least_stroke_resonant", b_res);
        add_pick(pp, "least_stroke_startup", b_start);
        add_pick(pp, "least_stroke_both", b_both);
        cJSON *tp = cJSON_AddObjectToObject(root, "best");
        add_pick(tp, "resonant", top_res);
        add_pick(tp, "startup", top_start);
        char *s = cJSON_Print(root);
        if (s)
            puts(s);
        else
            status = 1;
        free(s);
        cJSON_Delete(root);
        goto out_free;
    }
    printf("passive drive (rigid housing, damping off): J resonant %.4f, start-up %.4f\n",
           d->J_passive_res, d->J_passive_start);
    printf("%zu points (%s law%s%s), %zu feasible, %zu on the front; %.1f s of simulation\n", n, law,
           refine ? ", optimal c per K0 and case added" : "",
           refine_eps ? ", optimal epsilon per K0, c_base and case added" : "", feasible, front, secs);
    if (isfinite(cfg.max_angle_rad))
        printf("limit: housing angle <= %.4g rad (stroke <= %.1f mm at R = %g m)\n",
               cfg.max_angle_rad, 1e3 * cfg.max_angle_rad * p.gears[0].arm_radius,
               p.gears[0].arm_radius);
    printf(
        "f_h: the housing mode at that K0 (largest housing share of modal mass); angle: peak\n"
        "|phi_R| over both runs; swing: its peak-to-peak in the resonant window; stroke: R angle;\n"
        "force: peak per-actuator damper force c R |phi_R'|; c is c_base for semi-active\n\n");
    printf("%-11s %8s %7s %7s %7s %7s %7s %8s %8s %8s %8s %s\n", "law", "K0", "f_h", "c", "eps",
           "res", "start", "angle", "swing", "stroke", "force", "");
    printf("%-11s %8s %7s %7s %7s %7s %7s %8s %8s %8s %8s %s\n", "", "N m/rad", "Hz", "N s/m", "",
           "%", "%", "mrad", "mrad", "mm", "N", "");
    size_t shown = 0;
    for (size_t i = 0; i < n; i++)
        if (e[i].pareto || args_get(opts, "all"))
            order[shown++] = &e[i];
    qsort(order, shown, sizeof *order, by_stroke);
    for (size_t i = 0; i < shown; i++)
        print_row(order[i]);
    printf("\n");
    print_pick("best feasible resonant", e, top_res);
    print_pick("best feasible start-up", e, top_start);
    print_pick("nearest to the paper's 41 % / 47 %", e, near);
    print_pick("least stroke with >= 41 % resonant", e, b_res);
    print_pick("least stroke with >= 47 % start-up", e, b_start);
    print_pick("least stroke with both", e, b_both);
    goto out_free;

out_run_failed:
    fprintf(stderr, "torsion design: %s\n", why[0] ? why : td_strerror(rcode));
    status = rcode == TD_EINVAL ? 2 : 1;
out_free:
    if (csv)
        fclose(csv);
    free(fh);
    free(order);
    free(e);
    free(d);
    return status;
}
