/* torsion validate: the model against the paper's published figures
 * (DESIGN.md table): figure | paper | ours | error | tolerance | pass. */
#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "args.h"
#include "cmds.h"
#include "control/optimize.h"
#include "control/scenario.h"
#include "common/err.h"
#include "model/hybrid.h"

static const char *validate_help =
    "usage: torsion validate [--plant FILE] [--fast] [--json]\n"
    "Runs every scenario needed and prints figure | paper | ours | error | tolerance | pass.\n"
    "  --fast   only the eigen-analysis rows (no simulation)\n"
    "Exit status 0 when every row passes, 1 otherwise.\n";

typedef struct {
    const char *figure;
    double paper, ours, error, tol;
    const char *kind; /* "rel": |ours/paper - 1| <= tol; "pp": |ours - paper| <= tol (points); "eq" */
    bool pass;
} row_t;

#define MAX_ROWS 16

static void add(row_t *rows, int *n, const char *figure, double paper, double ours, double tol,
                const char *kind)
{
    row_t *r = &rows[(*n)++];
    r->figure = figure;
    r->paper = paper;
    r->ours = ours;
    r->tol = tol;
    r->kind = kind;
    if (!strcmp(kind, "rel"))
        r->error = ours / paper - 1.0;
    else
        r->error = ours - paper;
    r->pass = isfinite(ours) && fabs(r->error) <= tol;
}

/* Frequency of mode k below 200 Hz (NAN when there are fewer modes), Hz; on
 * failure prints why and returns the exit status: 2 when the model refuses
 * the plant (TD_ERANGE: shafts too stiff for it), else 1. */
static int mode_freq(const plant_t *p, chain_housing_t hs, int k, double *f)
{
    const char *hw = NULL;
    hybrid_t *h = hybrid_create(p, hs, &hw);
    modes_t m;
    char why[320] = "";
    int rc = h ? hybrid_eigen_why(h, 200.0, &m, why, sizeof why) : hw ? TD_EINVAL : TD_ENOMEM;
    if (rc == 0) {
        *f = k < m.n_modes ? m.freq_hz[k] : NAN;
        modes_free(&m);
    }
    hybrid_destroy(h);
    if (rc)
        fprintf(stderr, "torsion validate: %s housing: %s\n",
                hs == CHAIN_HOUSING_RIGID ? "rigid" : "elastic",
                !h && hw ? hw : why[0] ? why : td_strerror(rc));
    return rc == 0 ? 0 : rc == TD_ERANGE || rc == TD_EINVAL ? 2 : 1;
}

/* J and metrics of one closed-loop scenario. */
static int run(const plant_t *p, const scenario_t *s, const ctl_config_t *c, double *J,
               scenario_metrics_t *m)
{
    char why[256];
    int rc = scenario_run(p, s, c, m, NULL, NULL, why, sizeof why);
    if (rc)
        fprintf(stderr, "torsion validate: %s\n", why);
    else
        *J = scenario_criterion(m, s->sim.load.Mn, plant_speed_ratio(p, p->bodies[p->tool].at));
    return rc;
}

typedef struct {
    const plant_t *p;
    scenario_t s;
    ctl_config_t c;
} eps_arg_t;

static double eps_objective(double x, void *argp, int *err)
{
    eps_arg_t *a = argp;
    ctl_config_t c = a->c;
    c.epsilon = x;
    double J = 0;
    scenario_metrics_t m;
    *err = run(a->p, &a->s, &c, &J, &m);
    return J;
}

/* Start-up time: the drive's (rigid-body) speed first reaches nominal. */
typedef struct {
    double t_nominal;
    double speed;
} startup_t;

static void startup_sink(const sim_frame_t *f, void *arg)
{
    startup_t *s = arg;
    if (s->t_nominal < 0 && f->drive_speed_rpm >= s->speed)
        s->t_nominal = f->t;
}

int cmd_validate(int argc, char **argv)
{
    arg_opt_t opts[] = {{"plant", true, NULL}, {"fast", false, NULL}, {"json", false, NULL},
                        {"help", false, NULL}, {NULL, false, NULL}};
    if (args_parse("validate", argc, argv, opts))
        return 2;
    if (args_get(opts, "help")) {
        fputs(validate_help, stdout);
        return 0;
    }
    plant_t p;
    if (cli_load_plant("validate", args_get(opts, "plant"), &p))
        return 2;
    if (p.n_gears == 0) {
        fprintf(stderr, "torsion validate: the plant needs a gear stage\n");
        return 2;
    }
    row_t rows[MAX_ROWS];
    int n = 0;
    double f;
    int mst;
    if ((mst = mode_freq(&p, CHAIN_HOUSING_RIGID, 1, &f)))
        return mst;
    add(rows, &n, "rigid housing f1, Hz", 4.883, f, 1e-3, "rel");
    if ((mst = mode_freq(&p, CHAIN_HOUSING_RIGID, 3, &f)))
        return mst;
    add(rows, &n, "rigid housing f3, Hz", 51.42, f, 1e-3, "rel");
    if ((mst = mode_freq(&p, CHAIN_HOUSING_ELASTIC, 4, &f)))
        return mst;
    add(rows, &n, "elastic housing f4, Hz", 92.248, f, 1e-3, "rel");
    add(rows, &n, "inertia reduced to the motor shaft, kg m^2", 0.78, plant_reduced_inertia(&p),
        1e-2, "rel");
    if (!args_get(opts, "fast")) {
        if (!p.has_motor) {
            fprintf(stderr, "torsion validate: the plant has no \"motor\" (use --fast)\n");
            return 2;
        }
        const double Mn = 143.0;
        ctl_config_t off, cst, sa;
        ctl_config_default(&off, &p.gears[0]);
        cst = sa = off;
        cst.mode = CTL_CONSTANT;
        cst.constant_Nspm = 1125.0; /* the paper's optimum */
        sa.mode = CTL_SEMI_ACTIVE;
        sa.c_base_Nspm = 1125.0;
        scenario_t res, sup;
        scenario_resonant(&res);
        scenario_startup(&sup);
        res.sim.housing = sup.sim.housing = CHAIN_HOUSING_ELASTIC;
        scenario_t res_r = res, sup_r = sup;
        res_r.sim.housing = sup_r.sim.housing = CHAIN_HOUSING_RIGID;
        /* start-up time */
        startup_t st = {.t_nominal = -1, .speed = sup.sim.load.speed_n};
        scenario_metrics_t m;
        char why[256];
        if (scenario_run(&p, &sup_r, &off, &m, startup_sink, &st, why, sizeof why)) {
            fprintf(stderr, "torsion validate: %s\n", why);
            return 1;
        }
        add(rows, &n, "start-up to nominal speed (drive speed), s", 1.0,
            st.t_nominal < 0 ? NAN : st.t_nominal, 0.10, "rel");
        double Jp_res, Jp_sup, J;
        scenario_metrics_t mp_res, mp_sup;
        if (run(&p, &res_r, &off, &Jp_res, &mp_res) || run(&p, &sup_r, &off, &Jp_sup, &mp_sup))
            return 1;
        add(rows, &n, "passive resonant peak, input shaft, x M_n", 4.0, mp_res.max_in / Mn, 0.15,
            "rel");
        add(rows, &n, "passive resonant peak, output shaft, x M_n", 15.0, mp_res.max_out / Mn, 0.15,
            "rel");
        if (run(&p, &res, &cst, &J, &m))
            return 1;
        add(rows, &n, "constant c = 1125: resonant steady-state reduction, %", 41.0,
            100 * (1 - J / Jp_res), 10.0, "pp");
        double Jc_sup;
        if (run(&p, &sup, &cst, &Jc_sup, &m))
            return 1;
        add(rows, &n, "constant c = 1125: start-up transient reduction, %", 47.0,
            100 * (1 - Jc_sup / Jp_sup), 10.0, "pp");
        /* semi-active: the most effective epsilon for the resonant case */
        eps_arg_t ea = {.p = &p, .s = res, .c = sa};
        opt_result_t o;
        int rc = opt_minimize(eps_objective, &ea, 0.05, 20.0, 15, 0.01, &o);
        if (rc)
            return 1;
        add(rows, &n, "semi-active: resonant fluctuations, % of passive", 25.0, 100 * o.fx / Jp_res,
            10.0, "pp");
        sa.epsilon = o.x;
        double Js_sup;
        if (run(&p, &sup, &sa, &Js_sup, &m))
            return 1;
        add(rows, &n, "semi-active start-up transient worse than constant (1 = yes)", 1.0,
            Js_sup > Jc_sup ? 1.0 : 0.0, 0.0, "eq");
        if (!args_get(opts, "json"))
            printf("(semi-active epsilon = %.3f, best for the resonant case; passive = rigid housing, "
                   "c_min; criterion J = mean of pp_in / M_n and pp_out / (kappa M_n))\n",
                   o.x);
    }
    int failed = 0;
    for (int i = 0; i < n; i++)
        failed += !rows[i].pass;
    if (args_get(opts, "json")) {
        cJSON *o = cJSON_CreateObject(), *arr = cJSON_AddArrayToObject(o, "rows");
        for (int i = 0; i < n; i++) {
            cJSON *r = cJSON_CreateObject();
            cJSON_AddStringToObject(r, "figure", rows[i].figure);
            cJSON_AddNumberToObject(r, "paper", rows[i].paper);
            cJSON_AddNumberToObject(r, "ours", rows[i].ours);
            cJSON_AddNumberToObject(r, "error", rows[i].error);
            cJSON_AddNumberToObject(r, "tolerance", rows[i].tol);
            cJSON_AddStringToObject(r, "error_kind", !strcmp(rows[i].kind, "rel") ? "relative"
                                                     : !strcmp(rows[i].kind, "pp") ? "points"
                                                                                  : "exact");
            cJSON_AddBoolToObject(r, "pass", rows[i].pass);
            cJSON_AddItemToArray(arr, r);
        }
        cJSON_AddNumberToObject(o, "passed", n - failed);
        cJSON_AddNumberToObject(o, "failed", failed);
        char *s = cJSON_Print(o);
        if (s)
            puts(s);
        free(s);
        cJSON_Delete(o);
    } else {
        printf("%-62s %9s %9s %10s %10s  %s\n", "figure", "paper", "ours", "error", "tolerance",
               "result");
        for (int i = 0; i < n; i++) {
            const row_t *r = &rows[i];
            char err[32], tol[32];
            if (!strcmp(r->kind, "rel")) {
                snprintf(err, sizeof err, "%+.3f %%", 100 * r->error);
                snprintf(tol, sizeof tol, "%.1f %%", 100 * r->tol);
            } else {
                snprintf(err, sizeof err, "%+.1f", r->error);
                snprintf(tol, sizeof tol, "%.1f", r->tol);
            }
            printf("%-62s %9.4g %9.4g %10s %10s  %s\n", r->figure, r->paper, r->ours, err, tol,
                   r->pass ? "pass" : "FAIL");
        }
        printf("%d passed, %d failed\n", n - failed, failed);
    }
    return failed ? 1 : 0;
}
