/* torsion calibrate: recompute the coupling stiffnesses, tool inertia and
 * housing inertia of a plant from the paper's published figures. */
#include <cjson/cJSON.h>
#include <stdio.h>
#include <stdlib.h>

#include "args.h"
#include "cmds.h"
#include "model/calibrate.h"
#include "common/err.h"

static const char *calibrate_help =
    "usage: torsion calibrate [--plant FILE] [--f1 HZ] [--f2 HZ] [--f3 HZ] [--inertia KGM2]\n"
    "                         [--f-housing HZ] [--housing-mode N] [--write FILE]\n"
    "Solves, in this order: the tool inertia for the inertia reduced to the motor\n"
    "shaft (default 0.78), the coupling stiffnesses for the rigid-housing modes\n"
    "f1 f2 f3 (defaults 4.883, 42, 51.42 Hz), and gear 0's housing inertia for\n"
    "elastic-housing mode N (default 4) at --f-housing (default 92.248 Hz).\n"
    "--write FILE saves the calibrated plant (plants/pulverizer.json for the reference).\n";

extern const char plant_reference_json[];

/* Reads a whole file into a malloc'd NUL-terminated string, or NULL. */
static char *slurp(const char *path)
{
    FILE *f = fopen(path, "rb");
    if (!f)
        return NULL;
    char *buf = NULL;
    if (fseek(f, 0, SEEK_END) == 0) {
        long n = ftell(f);
        if (n >= 0 && fseek(f, 0, SEEK_SET) == 0 && (buf = malloc((size_t)n + 1)) != NULL) {
            if (fread(buf, 1, (size_t)n, f) != (size_t)n) {
                free(buf);
                buf = NULL;
            } else {
                buf[n] = '\0';
            }
        }
    }
    fclose(f);
    return buf;
}

static void set_number(cJSON *obj, const char *key, double v)
{
    cJSON *it = cJSON_GetObjectItemCaseSensitive(obj, key);
    if (it)
        cJSON_SetNumberValue(it, v);
    else
        cJSON_AddNumberToObject(obj, key, v);
}

/* Writes the source plant file with only the calibrated numbers replaced, so
 * its layout (diameters, key order) survives. Returns 0 or 1. */
static int write_patched(const char *src_path, const char *out, const plant_t *p)
{
    char *src = src_path ? slurp(src_path) : NULL;
    cJSON *root = cJSON_Parse(src_path ? (src ? src : "") : plant_reference_json);
    free(src);
    if (!root)
        return 1;
    cJSON *els = cJSON_GetObjectItemCaseSensitive(root, "elements");
    for (int i = 0; i < p->n_elements; i++)
        if (p->elements[i].kind == PLANT_COUPLING)
            set_number(cJSON_GetArrayItem(els, i), "stiffness", p->elements[i].stiffness);
    set_number(cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(root, "bodies"), p->tool),
               "inertia", p->bodies[p->tool].inertia);
    if (p->n_gears > 0)
        set_number(cJSON_GetArrayItem(cJSON_GetObjectItemCaseSensitive(root, "gears"), 0),
                   "housing_inertia", p->gears[0].housing_inertia);
    char *js = cJSON_Print(root);
    cJSON_Delete(root);
    FILE *f = js ? fopen(out, "w") : NULL;
    int bad = !f || fputs(js, f) < 0 || fputc('\n', f) < 0;
    if (f && fclose(f) != 0)
        bad = 1;
    free(js);
    return bad;
}

int cmd_calibrate(int argc, char **argv)
{
    arg_opt_t opts[] = {{"plant", true, NULL},     {"f1", true, NULL},
                        {"f2", true, NULL},        {"f3", true, NULL},
                        {"inertia", true, NULL},   {"f-housing", true, NULL},
                        {"housing-mode", true, NULL}, {"write", true, NULL},
                        {"help", false, NULL},     {NULL, false, NULL}};
    if (args_parse("calibrate", argc, argv, opts))
        return 2;
    if (args_get(opts, "help")) {
        fputs(calibrate_help, stdout);
        return 0;
    }
    calib_target_t t = {.reduced_inertia = 0.78,
                        .f_rigid = {4.883, 42.0, 51.42},
                        .n_rigid = 3,
                        .f_housing = 92.248,
                        .housing_mode = 4};
    const char *num[] = {"f1", "f2", "f3", "inertia", "f-housing", "housing-mode"};
    double *dst[] = {&t.f_rigid[0], &t.f_rigid[1], &t.f_rigid[2], &t.reduced_inertia,
                     &t.f_housing, NULL};
    double hm = t.housing_mode;
    dst[5] = &hm;
    for (int i = 0; i < 6; i++) {
        const char *v = args_get(opts, num[i]);
        if (v && args_double("calibrate", num[i], v, dst[i]))
            return 2;
        if (!(*dst[i] > 0)) {
            fprintf(stderr, "torsion calibrate: --%s: must be > 0, got %g\n", num[i], *dst[i]);
            return 2;
        }
    }
    t.housing_mode = (int)hm;
    if (!(t.f_rigid[0] < t.f_rigid[1] && t.f_rigid[1] < t.f_rigid[2])) {
        fprintf(stderr, "torsion calibrate: --f1 < --f2 < --f3 required\n");
        return 2;
    }
    plant_t p;
    if (cli_load_plant("calibrate", args_get(opts, "plant"), &p))
        return 2;
    calib_report_t rep;
    int rc = calib_solve(&p, &t, &rep);
    if (rc) {
        fprintf(stderr, "torsion calibrate: %s\n", rep.why[0] ? rep.why : td_strerror(rc));
        return rc == TD_EINVAL || rc == TD_ERANGE ? 2 : 1; /* the plant or the targets */
    }
    printf("calibrated in %d iterations, largest relative error %.2e\n", rep.iterations,
           rep.max_rel_error);
    for (int i = 0; i < p.n_elements; i++)
        if (p.elements[i].kind == PLANT_COUPLING)
            printf("  %-16s stiffness %.6g N m/rad\n", p.elements[i].name, p.elements[i].stiffness);
    printf("  %-16s inertia   %.6g kg m^2\n", p.bodies[p.tool].name, p.bodies[p.tool].inertia);
    if (p.n_gears > 0)
        printf("  %-16s inertia   %.6g kg m^2\n", "housing", p.gears[0].housing_inertia);
    const char *out = args_get(opts, "write");
    if (out) {
        if (write_patched(args_get(opts, "plant"), out, &p)) {
            fprintf(stderr, "torsion calibrate: %s: cannot write\n", out);
            return 1;
        }
        printf("wrote %s\n", out);
    }
    return 0;
}
