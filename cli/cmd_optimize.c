/* torsion optimize: the optimal constant per-actuator damping (and the best
 * epsilon of the semi-active law) by the paper's criterion, found by a scan
 * and Brent's method over simulated runs. */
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

static const char *optimize_help =
    "usage: torsion optimize [--plant FILE] [--model hybrid|fem] [--scenario resonant|startup|both]\n"
    "                        [--param c|epsilon] [--lo X] [--hi X] [--scan N] [--tol X]\n"
    "                        [--c-base C] [--no-static-correction] [--json]\n"
    "Minimises J = (pp_in / M_n + pp_out / (kappa M_n)) / 2, the mean of the input and\n"
    "output shafts' peak-to-peak torques each over its rated level, over simulated runs:\n"
    "  resonant: k = 0.425, steady state (window 3..8 s of an 8 s run)\n"
    "  startup:  k = 1, start-up transient (window 0..2 s)\n"
    "  --param c        constant damping per actuator, N s/m (default range c_min..c_max)\n"
    "  --param epsilon  the semi-active law's epsilon (default range 0.05..10), with the\n"
    "                   constant part --c-base (default 1125 N s/m)\n"
    "Reports the optimum, J there, J of the passive drive (rigid housing) and the reduction.\n";

typedef struct {
    const plant_t *p;
    scenario_t sc;
    ctl_config_t cc;
    int param; /* 0: c, 1: epsilon */
    scenario_metrics_t last;
    char why[256];
} opt_arg_t;

static double objective(double x, void *argp, int *err)
{
    opt_arg_t *a = argp;
    ctl_config_t cc = a->cc;
    if (a->param == 0)
        cc.constant_Nspm = x;
    else
        cc.epsilon = x;
    int rc = scenario_run(a->p, &a->sc, &cc, &a->last, NULL, NULL, a->why, sizeof a->why);
    if (rc) {
        *err = rc;
        return 0;
    }
    return scenario_criterion(&a->last, a->sc.sim.load.Mn, plant_speed_ratio(a->p, a->p->bodies[a->p->tool].at));
}

int cmd_optimize(int argc, char **argv)
{
    arg_opt_t opts[] = {{"plant", true, NULL}, {"model", true, NULL},  {"scenario", true, NULL},
                        {"param", true, NULL}, {"lo", true, NULL},     {"hi", true, NULL},
                        {"scan", true, NULL},  {"tol", true, NULL},    {"c-base", true, NULL},
                        {"json", false, NULL}, {"help", false, NULL}, {"no-static-correction", false, NULL},  {NULL, false, NULL}};
    if (args_parse("optimize", argc, argv, opts))
        return 2;
    if (args_get(opts, "help")) {
        fputs(optimize_help, stdout);
        return 0;
    }
    plant_t p;
    if (cli_load_plant("optimize", args_get(opts, "plant"), &p))
        return 2;
    if (p.n_gears == 0 || !p.has_motor) {
        fprintf(stderr, "torsion optimize: the plant needs a gear with housing actuators and a motor\n");
        return 2;
    }
    const char *model = args_get(opts, "model") ? args_get(opts, "model") : "hybrid";
    if (strcmp(model, "hybrid") && strcmp(model, "fem")) {
        fprintf(stderr, "torsion optimize: --model: expected hybrid or fem, got '%s'\n", model);
        return 2;
    }
    const char *scen = args_get(opts, "scenario") ? args_get(opts, "scenario") : "both";
    if (strcmp(scen, "resonant") && strcmp(scen, "startup") && strcmp(scen, "both")) {
        fprintf(stderr, "torsion optimize: --scenario: expected resonant, startup or both, got '%s'\n",
                scen);
        return 2;
    }
    const char *param = args_get(opts, "param") ? args_get(opts, "param") : "c";
    int ip = strcmp(param, "c") == 0 ? 0 : (strcmp(param, "epsilon") == 0 ? 1 : -1);
    if (ip < 0) {
        fprintf(stderr, "torsion optimize: --param: expected c or epsilon, got '%s'\n", param);
        return 2;
    }
    const plant_gear_t *g = &p.gears[0];
    double lo = ip == 0 ? g->c_min : 0.05, hi = ip == 0 ? g->c_max : 10.0;
    double scan = 11, tol = ip == 0 ? 5.0 : 0.01, cbase = 1125.0;
    const char *nums[] = {"lo", "hi", "scan", "tol", "c-base"};
    double *dst[] = {&lo, &hi, &scan, &tol, &cbase};
    for (int i = 0; i < 5; i++)
        if (args_get(opts, nums[i]) && args_double("optimize", nums[i], args_get(opts, nums[i]), dst[i]))
            return 2;
    if (!(hi > lo) || (ip == 0 && (lo < g->c_min || hi > g->c_max)) || (ip == 1 && !(lo > 0))) {
        fprintf(stderr, "torsion optimize: --lo/--hi: need lo < hi%s, got [%g, %g]\n",
                ip == 0 ? " within [c_min, c_max]" : " and lo > 0", lo, hi);
        return 2;
    }
    if (!(scan >= 3 && scan <= 64 && floor(scan) == scan) || !(tol > 0)) {
        fprintf(stderr, "torsion optimize: --scan must be a whole number in [3, 64] and --tol > 0\n");
        return 2;
    }
    if (!(cbase >= g->c_min && cbase <= g->c_max)) {
        fprintf(stderr, "torsion optimize: --c-base: must be in [c_min, c_max] = [%g, %g], got %g\n",
                g->c_min, g->c_max, cbase);
        return 2;
    }
    cJSON *root = cJSON_CreateObject(), *arr = cJSON_AddArrayToObject(root, "results");
    cJSON_AddStringToObject(root, "param", param);
    cJSON_AddStringToObject(root, "model", model);
    int status = 0;
    for (int which = 0; which < 2; which++) {
        if ((which == 0 && !strcmp(scen, "startup")) || (which == 1 && !strcmp(scen, "resonant")))
            continue;
        opt_arg_t a = {.p = &p, .param = ip};
        if (which == 0)
            scenario_resonant(&a.sc);
        else
            scenario_startup(&a.sc);
        a.sc.sim.model = model[0] == 'h' ? SIM_HYBRID : SIM_FEM;
        a.sc.sim.housing = CHAIN_HOUSING_ELASTIC;
        a.sc.sim.no_static_correction = args_get(opts, "no-static-correction") != NULL;
        ctl_config_default(&a.cc, g);
        a.cc.mode = ip == 0 ? CTL_CONSTANT : CTL_SEMI_ACTIVE;
        a.cc.c_base_Nspm = cbase;
        opt_result_t r;
        int rc = opt_minimize(objective, &a, lo, hi, (int)scan, tol, &r);
        if (rc) {
            fprintf(stderr, "torsion optimize: %s\n", a.why[0] ? a.why : td_strerror(rc));
            status = 1;
            break;
        }
        scenario_metrics_t best, passive;
        objective(r.x, &a, &rc);
        best = a.last;
        /* the passive reference: rigid housing, no actuators */
        scenario_t ps = a.sc;
        ps.sim.housing = CHAIN_HOUSING_RIGID;
        ctl_config_t pc = a.cc;
        pc.mode = CTL_OFF;
        if (rc == 0)
            rc = scenario_run(&p, &ps, &pc, &passive, NULL, NULL, a.why, sizeof a.why);
        if (rc) {
            fprintf(stderr, "torsion optimize: %s\n", a.why[0] ? a.why : td_strerror(rc));
            status = 1;
            break;
        }
        double jp = scenario_criterion(&passive, ps.sim.load.Mn, plant_speed_ratio(&p, p.bodies[p.tool].at));
        const char *name = which == 0 ? "resonant" : "startup";
        double red = 1.0 - r.fx / jp;
        if (!args_get(opts, "json")) {
            printf("%s (k = %g, window %g..%g s): optimal %s = %.4g%s, J = %.4f (passive rigid %.4f): "
                   "%.1f %% smaller; pp_in %.1f -> %.1f N m, pp_out %.1f -> %.1f N m; %d runs\n",
                   name, a.sc.sim.load.k, a.sc.from, a.sc.to, param, r.x, ip == 0 ? " N s/m" : "",
                   r.fx, jp, 100 * red, passive.pp_in, best.pp_in, passive.pp_out, best.pp_out,
                   r.evaluations + 2);
        }
        cJSON *o = cJSON_CreateObject();
        cJSON_AddStringToObject(o, "scenario", name);
        cJSON_AddNumberToObject(o, "optimum", r.x);
        cJSON_AddNumberToObject(o, "criterion", r.fx);
        cJSON_AddNumberToObject(o, "criterion_passive", jp);
        cJSON_AddNumberToObject(o, "reduction", red);
        cJSON_AddNumberToObject(o, "pp_in_Nm", best.pp_in);
        cJSON_AddNumberToObject(o, "pp_out_Nm", best.pp_out);
        cJSON_AddNumberToObject(o, "passive_pp_in_Nm", passive.pp_in);
        cJSON_AddNumberToObject(o, "passive_pp_out_Nm", passive.pp_out);
        cJSON_AddNumberToObject(o, "runs", r.evaluations + 2);
        cJSON_AddItemToArray(arr, o);
    }
    if (status == 0 && args_get(opts, "json")) {
        char *s = cJSON_Print(root);
        if (s)
            puts(s);
        free(s);
    }
    cJSON_Delete(root);
    return status;
}
