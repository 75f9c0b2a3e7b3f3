/* torsion sensitivity: derivatives of the input and output shafts'
 * peak-to-peak torques with respect to the actuator control characteristics
 * (constant c; semi-active epsilon and constant part), by central
 * differences at two step sizes (the step-size check). */
#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "args.h"
#include "cmds.h"
#include "control/scenario.h"
#include "common/err.h"

static const char *sensitivity_help =
    "usage: torsion sensitivity [--plant FILE] [--model hybrid|fem] [--scenario resonant|startup|both]\n"
    "                           [--c C] [--epsilon E] [--c-base C] [--step REL] [--json]\n"
    "Central differences of pp_in and pp_out (peak-to-peak shaft torques, N m) with respect\n"
    "to c (constant mode, at --c, default 1125 N s/m), epsilon (semi-active, at --epsilon,\n"
    "default 1) and the constant part c_base (semi-active, at --c-base, default 1125), with\n"
    "relative steps REL (default 0.1) and REL/2; 'check' is the relative difference of the\n"
    "two estimates (small: the derivative is resolved).\n";

typedef struct {
    const char *name;
    ctl_mode_t mode;
    double x0;
} param_t;

static int eval(const plant_t *p, const scenario_t *s, const ctl_config_t *base, int which, double x,
                double pp[2])
{
    ctl_config_t c = *base;
    if (which == 0)
        c.constant_Nspm = x;
    else if (which == 1)
        c.epsilon = x;
    else
        c.c_base_Nspm = x;
    scenario_metrics_t m;
    char why[256];
    int rc = scenario_run(p, s, &c, &m, NULL, NULL, why, sizeof why);
    if (rc)
        fprintf(stderr, "torsion sensitivity: %s\n", why);
    pp[0] = m.pp_in;
    pp[1] = m.pp_out;
    return rc;
}

int cmd_sensitivity(int argc, char **argv)
{
    arg_opt_t opts[] = {{"plant", true, NULL},  {"model", true, NULL},    {"scenario", true, NULL},
                        {"c", true, NULL},      {"epsilon", true, NULL},  {"c-base", true, NULL},
                        {"step", true, NULL},   {"json", false, NULL},    {"help", false, NULL},
                        {NULL, false, NULL}};
    if (args_parse("sensitivity", argc, argv, opts))
        return 2;
    if (args_get(opts, "help")) {
        fputs(sensitivity_help, stdout);
        return 0;
    }
    plant_t p;
    if (cli_load_plant("sensitivity", args_get(opts, "plant"), &p))
        return 2;
    if (p.n_gears == 0 || !p.has_motor) {
        fprintf(stderr, "torsion sensitivity: the plant needs a gear with actuators and a motor\n");
        return 2;
    }
    const char *model = args_get(opts, "model") ? args_get(opts, "model") : "hybrid";
    const char *scen = args_get(opts, "scenario") ? args_get(opts, "scenario") : "both";
    if (strcmp(model, "hybrid") && strcmp(model, "fem")) {
        fprintf(stderr, "torsion sensitivity: --model: expected hybrid or fem, got '%s'\n", model);
        return 2;
    }
    if (strcmp(scen, "resonant") && strcmp(scen, "startup") && strcmp(scen, "both")) {
        fprintf(stderr, "torsion sensitivity: --scenario: expected resonant, startup or both, got '%s'\n",
                scen);
        return 2;
    }
    double c0 = 1125, e0 = 1, b0 = 1125, step = 0.1;
    const char *nums[] = {"c", "epsilon", "c-base", "step"};
    double *dst[] = {&c0, &e0, &b0, &step};
    for (int i = 0; i < 4; i++)
        if (args_get(opts, nums[i]) && args_double("sensitivity", nums[i], args_get(opts, nums[i]), dst[i]))
            return 2;
    const plant_gear_t *g = &p.gears[0];
    if (!(step > 0 && step <= 0.5)) {
        fprintf(stderr, "torsion sensitivity: --step: must be in (0, 0.5], got %g\n", step);
        return 2;
    }
    if (c0 * (1 - step) < g->c_min || c0 * (1 + step) > g->c_max || b0 * (1 - step) < g->c_min ||
        b0 * (1 + step) > g->c_max || !(e0 > 0)) {
        fprintf(stderr, "torsion sensitivity: --c and --c-base (+- the step) must stay in [c_min, "
                        "c_max] = [%g, %g] and --epsilon > 0\n",
                g->c_min, g->c_max);
        return 2;
    }
    const param_t params[3] = {{"c (constant)", CTL_CONSTANT, c0},
                               {"epsilon (semi-active)", CTL_SEMI_ACTIVE, e0},
                               {"c_base (semi-active)", CTL_SEMI_ACTIVE, b0}};
    cJSON *root = cJSON_CreateObject(), *arr = cJSON_AddArrayToObject(root, "rows");
    bool json = args_get(opts, "json") != NULL;
    if (!json)
        printf("%-9s %-22s %9s %14s %14s %8s %14s %14s %8s\n", "scenario", "parameter", "value",
               "dpp_in (h)", "dpp_in (h/2)", "check", "dpp_out (h)", "dpp_out (h/2)", "check");
    int status = 0;
    for (int sc = 0; sc < 2 && !status; sc++) {
        if ((sc == 0 && !strcmp(scen, "startup")) || (sc == 1 && !strcmp(scen, "resonant")))
            continue;
        scenario_t s;
        if (sc == 0)
            scenario_resonant(&s);
        else
            scenario_startup(&s);
        s.sim.model = model[0] == 'h' ? SIM_HYBRID : SIM_FEM;
        s.sim.housing = CHAIN_HOUSING_ELASTIC;
        for (int k = 0; k < 3 && !status; k++) {
            ctl_config_t base;
            ctl_config_default(&base, g);
            base.mode = params[k].mode;
            base.constant_Nspm = c0;
            base.epsilon = e0;
            base.c_base_Nspm = b0;
            double x = params[k].x0, d[2][2];
            for (int hh = 0; hh < 2; hh++) {
                double h = x * step / (1 << hh), pp_p[2], pp_m[2];
                if (eval(&p, &s, &base, k, x + h, pp_p) || eval(&p, &s, &base, k, x - h, pp_m)) {
                    status = 1;
                    break;
                }
                for (int o = 0; o < 2; o++)
                    d[hh][o] = (pp_p[o] - pp_m[o]) / (2 * h);
            }
            if (status)
                break;
            double chk[2];
            for (int o = 0; o < 2; o++)
                chk[o] = fabs(d[0][o] - d[1][o]) / fmax(fabs(d[1][o]), 1e-12);
            const char *sname = sc == 0 ? "resonant" : "startup";
            if (!json)
                printf("%-9s %-22s %9.4g %14.5g %14.5g %7.1f%% %14.5g %14.5g %7.1f%%\n", sname,
                       params[k].name, x, d[0][0], d[1][0], 100 * chk[0], d[0][1], d[1][1],
                       100 * chk[1]);
            cJSON *r = cJSON_CreateObject();
            cJSON_AddStringToObject(r, "scenario", sname);
            cJSON_AddStringToObject(r, "parameter", params[k].name);
            cJSON_AddNumberToObject(r, "value", x);
            cJSON_AddNumberToObject(r, "dpp_in", d[1][0]);
            cJSON_AddNumberToObject(r, "dpp_in_coarse", d[0][0]);
            cJSON_AddNumberToObject(r, "dpp_out", d[1][1]);
            cJSON_AddNumberToObject(r, "dpp_out_coarse", d[0][1]);
            cJSON_AddNumberToObject(r, "step_check_in", chk[0]);
            cJSON_AddNumberToObject(r, "step_check_out", chk[1]);
            cJSON_AddItemToArray(arr, r);
        }
    }
    if (json && !status) {
        char *js = cJSON_Print(root);
        if (js)
            puts(js);
        free(js);
    }
    cJSON_Delete(root);
    return status;
}
