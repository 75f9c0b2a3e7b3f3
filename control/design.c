/* Design points of the housing support (K0 and damping law), their
 * evaluation over the paper's two cases, constraints and the Pareto front. */
#include "design.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "common/err.h"
#include "control/optimize.h"
#include "model/hybrid.h"

/* the semi-active law must see the housing's real motion, not trip the
 * controller's angle guard (0.5 rad) on a soft support's static deflection */
#define DESIGN_ANGLE_GUARD_RAD 100.0
#define DESIGN_MODE_FMAX_HZ    300.0

const char *design_law_name(design_law_t law)
{
    switch (law) {
    case DESIGN_CONSTANT:
        return "constant";
    case DESIGN_SEMI_ACTIVE:
        return "semi-active";
    }
    return "unknown";
}

void design_config_default(design_config_t *cfg, const plant_t *p)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->model = SIM_HYBRID;
    cfg->c_min = p->n_gears > 0 ? p->gears[0].c_min : 0.0;
    cfg->c_max = p->n_gears > 0 ? p->gears[0].c_max : 0.0;
    cfg->max_angle_rad = INFINITY;
}

static void setup_case(scenario_t *s, const design_config_t *cfg, bool resonant)
{
    if (resonant)
        scenario_resonant(s);
    else
        scenario_startup(s);
    s->sim.model = cfg->model;
    s->sim.housing = CHAIN_HOUSING_ELASTIC;
    s->sim.no_static_correction = cfg->no_static_correction;
}

static double criterion(const design_t *d, const scenario_metrics_t *m)
{
    return scenario_criterion(m, d->Mn, d->ratio);
}

int design_init(design_t *d, const plant_t *p, const design_config_t *cfg, char *why,
                size_t why_len)
{
    memset(d, 0, sizeof *d);
    if (p->n_gears < 1 || p->gears[0].actuators < 1 || !(p->gears[0].arm_radius > 0)) {
        td_why(why, why_len,
               "plant: gear 0 needs housing actuators (actuators >= 1, arm_radius > 0)");
        return TD_EINVAL;
    }
    if (!p->has_motor) {
        td_why(why, why_len, "plant: needs a motor");
        return TD_EINVAL;
    }
    if (!(isfinite(cfg->c_min) && cfg->c_min >= 0 && isfinite(cfg->c_max) &&
          cfg->c_max > cfg->c_min)) {
        td_why(why, why_len, "c range: need 0 <= c_min < c_max, finite; got [%g, %g]", cfg->c_min,
               cfg->c_max);
        return TD_EINVAL;
    }
    if (!(cfg->max_angle_rad > 0)) {
        td_why(why, why_len, "max housing angle: must be > 0 rad, got %g", cfg->max_angle_rad);
        return TD_EINVAL;
    }
    if (cfg->model != SIM_HYBRID && cfg->model != SIM_FEM) {
        td_why(why, why_len, "model: unknown (%d)", (int)cfg->model);
        return TD_EINVAL;
    }
    d->plant = *p;
    d->plant.gears[0].support = HOUSING_ELASTIC;
    d->plant.gears[0].c_min = cfg->c_min;
    d->plant.gears[0].c_max = cfg->c_max;
    d->cfg = *cfg;
    setup_case(&d->resonant, cfg, true);
    setup_case(&d->startup, cfg, false);
    d->Mn = d->resonant.sim.load.Mn;
    d->ratio = plant_speed_ratio(&d->plant, d->plant.bodies[d->plant.tool].at);

    ctl_config_t off;
    ctl_config_default(&off, &d->plant.gears[0]);
    off.mode = CTL_OFF;
    const scenario_t *cases[2] = {&d->resonant, &d->startup};
    double *J[2] = {&d->J_passive_res, &d->J_passive_start};
    for (int i = 0; i < 2; i++) {
        scenario_t ps = *cases[i];
        ps.sim.housing = CHAIN_HOUSING_RIGID;
        scenario_metrics_t m;
        int rc = scenario_run(&d->plant, &ps, &off, &m, NULL, NULL, why, why_len);
        if (rc)
            return rc;
        *J[i] = criterion(d, &m);
        if (!(*J[i] > 0)) {
            td_why(why, why_len, "passive reference: J = %g, expected > 0", *J[i]);
            return TD_ERANGE;
        }
    }
    return 0;
}

/* peak |phi_R|, peak damper force and the resonant window's phi_R range */
typedef struct {
    double R;            /* arm radius, m */
    double from, to;     /* window for the range, s */
    double angle, force; /* peaks so far */
    double lo, hi;       /* phi_R range in the window */
} track_t;

static void track(const sim_frame_t *f, void *arg)
{
    track_t *t = arg;
    t->angle = fmax(t->angle, fabs(f->housing_angle_rad));
    t->force = fmax(t->force, f->damping_Nspm * t->R * fabs(f->housing_rate_rads));
    if (f->t >= t->from - 1e-12 && f->t <= t->to + 1e-12) {
        t->lo = fmin(t->lo, f->housing_angle_rad);
        t->hi = fmax(t->hi, f->housing_angle_rad);
    }
}

bool design_check(design_eval_t *e, const design_config_t *cfg)
{
    unsigned bad = 0;
    if (!(e->at.c >= cfg->c_min && e->at.c <= cfg->c_max))
        bad |= DESIGN_BAD_C;
    else if (!(isfinite(e->red_res) && isfinite(e->red_start) && isfinite(e->angle_rad) &&
               isfinite(e->stroke_mm)))
        bad |= DESIGN_BAD_RESULT;
    if (e->angle_rad > cfg->max_angle_rad)
        bad |= DESIGN_BAD_ANGLE;
    e->infeasible = bad;
    return bad == 0;
}

/* 0 for a support stiffness K0 > 0 and finite, else TD_EINVAL with why. */
static int check_k0(double K0, char *why, size_t why_len)
{
    if (K0 > 0 && isfinite(K0))
        return 0;
    td_why(why, why_len, "K0: must be finite and > 0 N m/rad, got %g", K0);
    return TD_EINVAL;
}

/* The controller of design point pt on gear g: the law, its parameters, and
 * the angle guard raised for the study (the runs measure the law, not the
 * safety fallback). */
static void point_ctl(const design_point_t *pt, const plant_gear_t *g, ctl_config_t *cc)
{
    ctl_config_default(cc, g);
    cc->angle_max_rad = DESIGN_ANGLE_GUARD_RAD;
    if (pt->law == DESIGN_CONSTANT) {
        cc->mode = CTL_CONSTANT;
        cc->constant_Nspm = pt->c;
    } else {
        cc->mode = CTL_SEMI_ACTIVE;
        cc->c_base_Nspm = pt->c;
        cc->epsilon = pt->epsilon;
        cc->fallback_Nspm = pt->c;
    }
}

int design_eval(const design_t *d, const design_point_t *pt, design_eval_t *out, char *why,
                size_t why_len)
{
    memset(out, 0, sizeof *out);
    out->at = *pt;
    out->f_housing_hz = out->J_res = out->J_start = out->red_res = out->red_start = NAN;
    out->angle_rad = out->angle_pp_rad = out->stroke_mm = out->force_N = out->c_mean_res = NAN;
    if (check_k0(pt->K0, why, why_len))
        return TD_EINVAL;
    if (pt->law != DESIGN_CONSTANT && pt->law != DESIGN_SEMI_ACTIVE) {
        td_why(why, why_len, "law: unknown (%d)", (int)pt->law);
        return TD_EINVAL;
    }
    if (pt->law == DESIGN_SEMI_ACTIVE && !(pt->epsilon > 0 && isfinite(pt->epsilon))) {
        td_why(why, why_len, "epsilon: must be finite and > 0, got %g", pt->epsilon);
        return TD_EINVAL;
    }
    if (!(pt->c >= d->cfg.c_min && pt->c <= d->cfg.c_max)) {
        design_check(out, &d->cfg);
        return 0;
    }
    plant_t q = d->plant;
    q.gears[0].K0 = pt->K0;
    ctl_config_t cc;
    point_ctl(pt, &q.gears[0], &cc);
    track_t t = {.R = q.gears[0].arm_radius,
                 .from = d->resonant.from,
                 .to = d->resonant.to,
                 .lo = INFINITY,
                 .hi = -INFINITY};
    scenario_metrics_t mr, ms;
    int rc = scenario_run(&q, &d->resonant, &cc, &mr, track, &t, why, why_len);
    if (rc)
        return rc;
    t.from = INFINITY; /* the range is the resonant window's only */
    rc = scenario_run(&q, &d->startup, &cc, &ms, track, &t, why, why_len);
    if (rc)
        return rc;
    out->J_res = criterion(d, &mr);
    out->J_start = criterion(d, &ms);
    out->red_res = 1.0 - out->J_res / d->J_passive_res;
    out->red_start = 1.0 - out->J_start / d->J_passive_start;
    out->angle_rad = t.angle;
    out->angle_pp_rad = t.hi - t.lo;
    out->stroke_mm = 1e3 * q.gears[0].arm_radius * t.angle;
    out->force_N = t.force;
    out->c_mean_res = mr.c_mean;
    out->fallbacks = mr.fallbacks + ms.fallbacks;
    design_check(out, &d->cfg);
    return 0;
}

typedef struct {
    const design_t *d;
    design_point_t pt; /* the point searched; the variable is set per call */
    bool epsilon;      /* the variable: ln(epsilon) of the semi-active law, else c */
    design_case_t which;
    char why[256];
} refine_arg_t;

/* J of one case only: the other run is not needed while searching */
static double refine_objective(double x, void *argp, int *err)
{
    refine_arg_t *a = argp;
    const design_t *d = a->d;
    design_point_t pt = a->pt;
    if (a->epsilon)
        pt.epsilon = exp(x);
    else
        pt.c = x;
    plant_t q = d->plant;
    q.gears[0].K0 = pt.K0;
    ctl_config_t cc;
    point_ctl(&pt, &q.gears[0], &cc);
    scenario_metrics_t m;
    int rc = scenario_run(&q, a->which == DESIGN_RESONANT ? &d->resonant : &d->startup, &cc, &m,
                          NULL, NULL, a->why, sizeof a->why);
    if (rc) {
        *err = rc;
        return 0;
    }
    return criterion(d, &m);
}

static int refine_check(double K0, design_case_t which, char *why, size_t why_len)
{
    if (check_k0(K0, why, why_len))
        return TD_EINVAL;
    if (which != DESIGN_RESONANT && which != DESIGN_STARTUP) {
        td_why(why, why_len, "case: unknown (%d)", (int)which);
        return TD_EINVAL;
    }
    return 0;
}

int design_refine(const design_t *d, double K0, design_case_t which, int n_scan, double tol,
                  design_eval_t *out, char *why, size_t why_len)
{
    int rc = refine_check(K0, which, why, why_len);
    if (rc)
        return rc;
    refine_arg_t a = {.d = d, .pt = {.K0 = K0, .law = DESIGN_CONSTANT}, .which = which};
    opt_result_t r;
    rc = opt_minimize(refine_objective, &a, d->cfg.c_min, d->cfg.c_max, n_scan, tol, &r);
    if (rc) {
        td_why(why, why_len, "refine at K0 = %g: %s", K0, a.why[0] ? a.why : td_strerror(rc));
        return rc;
    }
    design_point_t pt = {.K0 = K0, .law = DESIGN_CONSTANT, .c = r.x};
    return design_eval(d, &pt, out, why, why_len);
}

int design_refine_epsilon(const design_t *d, double K0, double c_base, double eps_lo,
                          double eps_hi, design_case_t which, int n_scan, double tol,
                          design_eval_t *out, char *why, size_t why_len)
{
    int rc = refine_check(K0, which, why, why_len);
    if (rc)
        return rc;
    if (!(eps_lo > 0 && eps_hi > eps_lo && isfinite(eps_hi))) {
        td_why(why, why_len, "epsilon: the range must be 0 < lo < hi, got %g..%g", eps_lo, eps_hi);
        return TD_EINVAL;
    }
    if (!(tol > 0 && isfinite(tol))) {
        td_why(why, why_len, "epsilon: the tolerance must be > 0, got %g", tol);
        return TD_EINVAL;
    }
    design_point_t pt = {.K0 = K0, .law = DESIGN_SEMI_ACTIVE, .c = c_base, .epsilon = eps_lo};
    if (!(c_base >= d->cfg.c_min && c_base <= d->cfg.c_max)) /* infeasible, not run */
        return design_eval(d, &pt, out, why, why_len);
    refine_arg_t a = {.d = d, .pt = pt, .epsilon = true, .which = which};
    opt_result_t r;
    rc = opt_minimize(refine_objective, &a, log(eps_lo), log(eps_hi), n_scan, log1p(tol), &r);
    if (rc) {
        td_why(why, why_len, "refine epsilon at K0 = %g, c_base = %g: %s", K0, c_base,
               a.why[0] ? a.why : td_strerror(rc));
        return rc;
    }
    pt.epsilon = exp(r.x);
    return design_eval(d, &pt, out, why, why_len);
}

int design_housing_mode(const plant_t *p, double K0, double *f_hz, char *why, size_t why_len)
{
    if (p->n_gears < 1 || !(K0 > 0 && isfinite(K0))) {
        td_why(why, why_len, "housing mode: need a gear and K0 > 0, got %d gears, K0 = %g",
               p->n_gears, K0);
        return TD_EINVAL;
    }
    plant_t q = *p;
    q.gears[0].K0 = K0;
    const char *hw = NULL;
    hybrid_t *h = hybrid_create(&q, CHAIN_HOUSING_ELASTIC, &hw);
    if (!h) {
        td_why(why, why_len, "housing mode: %s", hw ? hw : "out of memory");
        return hw ? TD_EINVAL : TD_ENOMEM;
    }
    modes_t m;
    int rc = hybrid_eigen_why(h, DESIGN_MODE_FMAX_HZ, &m, why, why_len);
    if (rc)
        goto out_destroy_hybrid;
    double best = -1;
    *f_hz = NAN;
    for (int k = 1; k < m.n_modes; k++) {
        double phi = m.housing[k * PLANT_MAX_GEARS];
        double share = q.gears[0].housing_inertia * phi * phi / m.modal_mass[k];
        if (share > best) {
            best = share;
            *f_hz = m.freq_hz[k];
        }
    }
    modes_free(&m);
    if (best < 0) {
        td_why(why, why_len, "housing mode: no elastic mode below %g Hz", DESIGN_MODE_FMAX_HZ);
        rc = TD_ERANGE;
    }
out_destroy_hybrid:
    hybrid_destroy(h);
    return rc;
}

/* a dominates b: at least as good in every objective, strictly better in one */
static bool dominates(const design_eval_t *a, const design_eval_t *b)
{
    bool ge =
        a->red_res >= b->red_res && a->red_start >= b->red_start && a->stroke_mm <= b->stroke_mm;
    bool gt = a->red_res > b->red_res || a->red_start > b->red_start || a->stroke_mm < b->stroke_mm;
    return ge && gt;
}

size_t design_pareto(design_eval_t *e, size_t n)
{
    size_t front = 0;
    for (size_t i = 0; i < n; i++) {
        e[i].pareto = false;
        if (e[i].infeasible)
            continue;
        bool dominated = false;
        for (size_t j = 0; j < n && !dominated; j++)
            dominated = j != i && !e[j].infeasible && dominates(&e[j], &e[i]);
        e[i].pareto = !dominated;
        front += !dominated;
    }
    return front;
}

long design_best(const design_eval_t *e, size_t n, double min_res, double min_start)
{
    long best = -1;
    for (size_t i = 0; i < n; i++) {
        if (e[i].infeasible || !(e[i].red_res >= min_res) || !(e[i].red_start >= min_start))
            continue;
        if (best < 0 || e[i].stroke_mm < e[best].stroke_mm ||
            (e[i].stroke_mm == e[best].stroke_mm &&
             e[i].red_res + e[i].red_start > e[best].red_res + e[best].red_start))
            best = (long)i;
    }
    return best;
}

long design_top(const design_eval_t *e, size_t n, design_case_t which)
{
    long best = -1;
    for (size_t i = 0; i < n; i++) {
        if (e[i].infeasible)
            continue;
        double r = which == DESIGN_RESONANT ? e[i].red_res : e[i].red_start;
        double rb =
            best < 0 ? -INFINITY : (which == DESIGN_RESONANT ? e[best].red_res : e[best].red_start);
        if (best < 0 || r > rb || (r == rb && e[i].stroke_mm < e[best].stroke_mm))
            best = (long)i;
    }
    return best;
}

long design_nearest(const design_eval_t *e, size_t n, double res, double start)
{
    long best = -1;
    double dbest = INFINITY;
    for (size_t i = 0; i < n; i++) {
        if (e[i].infeasible)
            continue;
        double d = hypot(e[i].red_res - res, e[i].red_start - start);
        if (best < 0 || d < dbest || (d == dbest && e[i].stroke_mm < e[best].stroke_mm)) {
            best = (long)i;
            dbest = d;
        }
    }
    return best;
}
