/* torsion eigen: natural frequencies, housing modal displacements and mode
 * shapes of a plant, from the hybrid or the FEM model. */
#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "args.h"
#include "cmds.h"
#include "common/err.h"
#include "model/fem.h"
#include "model/hybrid.h"
#include "model/linear.h"

static const char *eigen_help =
    "usage: torsion eigen [--plant FILE] [--model hybrid|fem] [--housing rigid|elastic]\n"
    "                     [--fmax HZ] [--mesh M] [--json] [--shapes FILE.csv]\n"
    "  --plant FILE     plant file (default: the built-in reference drive)\n"
    "  --model          hybrid (default; roots of det C(omega) = 0) or fem; both\n"
    "                   check every mode and refuse, exit 2, a plant too badly\n"
    "                   conditioned for them\n"
    "  --housing        gear housing support (default: elastic)\n"
    "  --fmax HZ        highest frequency reported (default 200)\n"
    "  --mesh M         FEM element length in m (default: the plant's mesh_size)\n"
    "  --json           print one JSON object instead of the table\n"
    "  --shapes FILE    write mode shapes (abscissa in m, one column per mode) as CSV\n"
    "  --operating nominal   linearise the full electromechanical model (motor\n"
    "                   fluxes, load, housing damping) at the nominal operating point\n"
    "                   and print the coupled modes with damping ratio and housing\n"
    "                   participation (on the model's modes up to 10 kHz; every mode\n"
    "                   checked, exit 2 when one cannot be trusted; a mode with\n"
    "                   damping ratio >= 0.707, no resonance, that is not converged\n"
    "                   in the basis is kept, marked * (--json: converged false))\n"
    "  --damping-c C    with --operating: per-actuator damping, N s/m (default c_min)\n";

/* Writes one CSV row: x, kind, then each mode's value. */
static void shape_row(FILE *f, double x, const char *kind, const double *v, int n)
{
    fprintf(f, "%.6f,%s", x, kind);
    for (int k = 0; k < n; k++)
        fprintf(f, ",%.9g", v[k]);
    fputc('\n', f);
}

static int write_shapes(const char *path, const chain_t *ch, const modes_t *m, const hybrid_t *h)
{
    FILE *f = fopen(path, "w");
    if (!f)
        return TD_EIO;
    double v[256]; /* --shapes writes at most the 256 lowest modes */
    int n = m->n_modes < 256 ? m->n_modes : 256;
    fputs("x_m,kind", f);
    for (int k = 0; k < n; k++)
        fprintf(f, ",mode%d_%.3fHz", k, m->freq_hz[k]);
    fputc('\n', f);
    const plant_t *p = &ch->plant;
    if (h) { /* sample each macro-element at about the plant's mesh size */
        for (int e = 0; e < ch->n_members; e++) {
            const chain_member_t *mb = &ch->members[e];
            double x0 = plant_junction_x(p, mb->elem);
            int pts = mb->spring ? 1 : (int)fmax(1.0, lround(mb->len / p->mesh_size));
            for (int q = 0; q <= pts; q++) {
                double s = mb->len * q / pts;
                for (int k = 0; k < n; k++)
                    v[k] = hybrid_value(h, m, k, e, s);
                shape_row(f, x0 + s, "shaft", v, n);
            }
        }
    } else {
        for (int i = 0; i < ch->n_full; i++) {
            if (ch->nodes[i].kind != NODE_SHAFT)
                continue;
            for (int k = 0; k < n; k++)
                v[k] = m->u_full[(size_t)k * m->n_full + i];
            shape_row(f, ch->nodes[i].x, "shaft", v, n);
        }
    }
    for (int g = 0; g < p->n_gears; g++) {
        for (int k = 0; k < n; k++)
            v[k] = m->housing[k * PLANT_MAX_GEARS + g];
        shape_row(f, plant_junction_x(p, p->gears[g].at), "housing", v, n);
    }
    return fclose(f) == 0 ? 0 : TD_EIO;
}

static void print_json(const char *model, const char *housing, const plant_t *p, double fmax,
                       const modes_t *m, int rods)
{
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "model", model);
    cJSON_AddStringToObject(o, "housing", housing);
    cJSON_AddStringToObject(o, "plant", p->name);
    cJSON_AddNumberToObject(o, "fmax_hz", fmax);
    cJSON_AddNumberToObject(o, "reduced_inertia_kgm2", plant_reduced_inertia(p));
    if (rods > 0)
        cJSON_AddNumberToObject(o, "fem_elements", rods);
    cJSON_AddStringToObject(o, "normalisation", "max |displacement| = 1, motor end >= 0");
    cJSON *arr = cJSON_AddArrayToObject(o, "modes");
    for (int k = 0; k < m->n_modes; k++) {
        cJSON *md = cJSON_CreateObject();
        cJSON_AddNumberToObject(md, "frequency_hz", m->freq_hz[k]);
        cJSON_AddNumberToObject(md, "housing_displacement", m->housing[k * PLANT_MAX_GEARS]);
        cJSON_AddNumberToObject(md, "modal_mass_kgm2", m->modal_mass[k]);
        if (rods > 0)
            cJSON_AddNumberToObject(md, "residual", m->residual[k]);
        cJSON_AddItemToArray(arr, md);
    }
    char *s = cJSON_Print(o);
    if (s)
        puts(s);
    free(s);
    cJSON_Delete(o);
}

/* --operating nominal: the linearised electromechanical modes. */
static int operating(const arg_opt_t *opts, const plant_t *p, const char *model,
                     const char *housing, chain_housing_t hs, double fmax, double mesh)
{
    if (strcmp(args_get(opts, "operating"), "nominal") != 0) {
        fprintf(stderr, "torsion eigen: --operating: expected nominal, got '%s'\n",
                args_get(opts, "operating"));
        return 2;
    }
    if (args_get(opts, "shapes")) {
        fprintf(stderr, "torsion eigen: --shapes does not apply to --operating\n");
        return 2;
    }
    double c = p->n_gears > 0 ? p->gears[0].c_min : 0.0;
    if (args_get(opts, "damping-c")) {
        if (args_double("eigen", "damping-c", args_get(opts, "damping-c"), &c))
            return 2;
        if (p->n_gears == 0 || c < p->gears[0].c_min || c > p->gears[0].c_max) {
            fprintf(stderr, "torsion eigen: --damping-c: must be in [c_min, c_max] = [%g, %g], got %g\n",
                    p->n_gears ? p->gears[0].c_min : 0.0, p->n_gears ? p->gears[0].c_max : 0.0, c);
            return 2;
        }
    }
    sim_config_t cfg;
    sim_config_default(&cfg);
    cfg.model = model[0] == 'h' ? SIM_HYBRID : SIM_FEM;
    cfg.housing = hs;
    cfg.mesh_size = mesh;
    static lin_result_t r; /* about 20 kB: not on the stack */
    char why[640] = "";
    int rc = lin_operating_modes(p, &cfg, c, fmax, &r, why, sizeof why);
    if (rc) {
        fprintf(stderr, "torsion eigen: %s\n", why);
        /* TD_ERANGE: the checks refused the answer; a property of the input */
        return rc == TD_EINVAL || rc == TD_ERANGE ? 2 : 1;
    }
    if (args_get(opts, "json")) {
        cJSON *o = cJSON_CreateObject();
        cJSON_AddStringToObject(o, "model", model);
        cJSON_AddStringToObject(o, "housing", housing);
        cJSON_AddStringToObject(o, "operating", "nominal");
        cJSON_AddNumberToObject(o, "damping_Nspm", c);
        cJSON_AddNumberToObject(o, "speed_rpm", r.speed_rpm);
        cJSON_AddNumberToObject(o, "slip", r.slip);
        cJSON_AddNumberToObject(o, "torque_Nm", r.torque_Nm);
        cJSON_AddNumberToObject(o, "states", r.n_states);
        cJSON_AddNumberToObject(o, "basis_hz", r.basis_fmax_hz);
        cJSON_AddNumberToObject(o, "truncation_limit", LIN_TRUNCATION_MAX);
        cJSON_AddNumberToObject(o, "unconverged", r.n_unconverged);
        cJSON *arr = cJSON_AddArrayToObject(o, "modes");
        for (int k = 0; k < r.n_modes; k++) {
            cJSON *md = cJSON_CreateObject();
            cJSON_AddNumberToObject(md, "frequency_hz", r.modes[k].freq_hz);
            cJSON_AddNumberToObject(md, "damping_ratio", r.modes[k].damping_ratio);
            cJSON_AddNumberToObject(md, "real_per_s", r.modes[k].re);
            cJSON_AddNumberToObject(md, "housing_participation", r.modes[k].housing);
            cJSON_AddNumberToObject(md, "electrical_share", r.modes[k].electrical);
            cJSON_AddNumberToObject(md, "residual", r.modes[k].residual);
            cJSON_AddNumberToObject(md, "error_bound", r.modes[k].error);
            cJSON_AddNumberToObject(md, "truncation", r.modes[k].truncation);
            cJSON_AddBoolToObject(md, "converged", r.modes[k].converged);
            cJSON_AddItemToArray(arr, md);
        }
        char *js = cJSON_Print(o);
        if (js)
            puts(js);
        free(js);
        cJSON_Delete(o);
        return 0;
    }
    printf("%s model, %s housing, linearised at %.2f rpm (slip %.4f, %.2f N m), c = %g N s/m, "
           "%d states\n",
           model, housing, r.speed_rpm, r.slip, r.torque_Nm, c, r.n_states);
    printf("%4s %14s %14s %10s %11s %10s\n", "mode", "frequency_Hz", "damping_ratio", "housing",
           "Re_1/s", "electric");
    for (int k = 0; k < r.n_modes; k++)
        printf("%4d %14.3f %14.4f %10.4f %11.2f %10.3f%s\n", k + 1, r.modes[k].freq_hz,
               r.modes[k].damping_ratio, r.modes[k].housing, r.modes[k].re, r.modes[k].electrical,
               r.modes[k].converged ? "" : "  *");
    if (r.n_unconverged > 0)
        printf("* not converged in the modal basis: it moves by more than %.0e (relative) between "
               "the modes up to %g Hz and those up to %g Hz; damping ratio >= %.3f (no "
               "resonance): its figures are estimates (--json: truncation)\n",
               LIN_TRUNCATION_MAX, 0.5 * r.basis_fmax_hz, r.basis_fmax_hz, LIN_RESONANT_ZETA);
    return 0;
}

int cmd_eigen(int argc, char **argv)
{
    arg_opt_t opts[] = {{"plant", true, NULL}, {"model", true, NULL},  {"housing", true, NULL},
                        {"fmax", true, NULL},  {"mesh", true, NULL},   {"json", false, NULL},
                        {"shapes", true, NULL}, {"help", false, NULL}, {"operating", true, NULL},
                        {"damping-c", true, NULL}, {NULL, false, NULL}};
    if (args_parse("eigen", argc, argv, opts))
        return 2;
    if (args_get(opts, "help")) {
        fputs(eigen_help, stdout);
        return 0;
    }
    const char *model = args_get(opts, "model") ? args_get(opts, "model") : "hybrid";
    if (strcmp(model, "hybrid") != 0 && strcmp(model, "fem") != 0) {
        fprintf(stderr, "torsion eigen: --model: expected hybrid or fem, got '%s'\n", model);
        return 2;
    }
    const char *housing = args_get(opts, "housing") ? args_get(opts, "housing") : "elastic";
    chain_housing_t hs;
    if (cli_housing("eigen", housing, &hs))
        return 2;
    double fmax = 200.0, mesh = 0.0;
    if (args_get(opts, "fmax") && args_double("eigen", "fmax", args_get(opts, "fmax"), &fmax))
        return 2;
    if (!(fmax > 0)) {
        fprintf(stderr, "torsion eigen: --fmax: must be > 0, got %g\n", fmax);
        return 2;
    }
    if (args_get(opts, "mesh") && args_double("eigen", "mesh", args_get(opts, "mesh"), &mesh))
        return 2;
    if (args_get(opts, "mesh") && !(mesh > 0)) {
        fprintf(stderr, "torsion eigen: --mesh: must be > 0, got %g\n", mesh);
        return 2;
    }
    plant_t p;
    if (cli_load_plant("eigen", args_get(opts, "plant"), &p))
        return 2;
    if (args_get(opts, "operating"))
        return operating(opts, &p, model, housing, hs, fmax, mesh);
    if (args_get(opts, "damping-c")) {
        fprintf(stderr, "torsion eigen: --damping-c needs --operating nominal\n");
        return 2;
    }

    const char *why = NULL;
    hybrid_t *h = NULL;
    fem_t *f = NULL;
    const chain_t *ch;
    if (model[0] == 'h') {
        h = hybrid_create(&p, hs, &why);
        ch = h ? hybrid_chain(h) : NULL;
    } else {
        f = fem_create(&p, hs, mesh, &why);
        ch = f ? fem_chain(f) : NULL;
    }
    if (!ch) {
        fprintf(stderr, "torsion eigen: %s\n", why ? why : "out of memory");
        return why ? 2 : 1;
    }
    modes_t m;
    char fwhy[320] = "";
    int rc = h ? hybrid_eigen_why(h, fmax, &m, fwhy, sizeof fwhy)
               : fem_eigen(f, fmax, &m, fwhy, sizeof fwhy);
    int status = 0;
    if (rc) {
        /* TD_ERANGE: the model's checks refused the plant; a property of the
         * input (rerunning cannot help, the other model may), so exit 2 */
        fprintf(stderr, "torsion eigen: %s\n", fwhy[0] ? fwhy : td_strerror(rc));
        status = rc == TD_ERANGE ? 2 : 1;
        goto out;
    }
    if (args_get(opts, "json")) {
        print_json(model, housing, &p, fmax, &m, f ? fem_n_rod_elements(f) : 0);
    } else {
        printf("%s model, %s housing, plant \"%s\"", model, housing, p.name);
        if (f)
            printf(", %d rod elements", fem_n_rod_elements(f));
        printf("\n%4s %14s %10s %14s\n", "mode", "frequency_Hz", "housing", "modal_mass");
        for (int k = 0; k < m.n_modes; k++)
            printf("%4d %14.3f %10.4f %14.6g\n", k, m.freq_hz[k], m.housing[k * PLANT_MAX_GEARS],
                   m.modal_mass[k]);
        printf("inertia reduced to the motor shaft: %.4f kg m^2\n", plant_reduced_inertia(&p));
    }
    if (args_get(opts, "shapes") && write_shapes(args_get(opts, "shapes"), ch, &m, h)) {
        fprintf(stderr, "torsion eigen: %s: cannot write\n", args_get(opts, "shapes"));
        status = 1;
    }
    modes_free(&m);
out:
    hybrid_destroy(h);
    fem_destroy(f);
    return status;
}
