/* torsion: offline model work on a drive-train plant (eigen analysis,
 * calibration; simulation and control studies as they land), and a fake rig
 * (replay). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "cmds.h"
#include "common/err.h"
#include "common/version.h"

static void usage(FILE *f)
{
    fputs("usage: torsion COMMAND [OPTIONS]\n"
          "\n"
          "commands:\n"
          "  eigen       natural frequencies and mode shapes (hybrid or FEM model)\n"
          "  calibrate   recompute the reference drive's calibration\n"
          "  simulate    start-up and nominal operation, time series as CSV\n"
          "  optimize    optimal constant damping / semi-active epsilon over simulated runs\n"
          "  design      housing-support design study: K0 and damping, Pareto front\n"
          "  sensitivity derivatives of the shaft torques w.r.t. the damping characteristics\n"
          "  validate    the model against the paper's published figures\n"
          "  replay      stream a recorded run (CSV) to torsiond's ingest or InfluxDB (a fake rig)\n"
          "  spectrum    Welch PSD of a recorded run's channel, and the model's modes tracked in it\n"
          "  fatigue     fatigue consumed per shaft section by a recorded run (rainflow, Miner)\n"
          "  backup      a consistent copy of a torsiond database, also while the daemon runs\n"
          "\n"
          "Run 'torsion COMMAND --help' for a command's options; 'torsion --version' prints\n"
          "the release.\n",
          f);
}

int cli_load_plant(const char *cmd, const char *path, plant_t *p)
{
    plant_error_t err = {{0}};
    int rc = path ? plant_load(path, p, &err) : plant_reference(p);
    if (rc == 0)
        return 0;
    const char *why = err.message[0] ? err.message : td_strerror(rc);
    const char *where = path ? path : "built-in reference plant";
    if (strncmp(why, where, strlen(where)) == 0) /* the loader named the file already */
        fprintf(stderr, "torsion %s: %s\n", cmd, why);
    else
        fprintf(stderr, "torsion %s: %s: %s\n", cmd, where, why);
    return 2;
}

int cli_housing(const char *cmd, const char *text, chain_housing_t *out)
{
    if (!text)
        *out = CHAIN_HOUSING_PLANT;
    else if (strcmp(text, "rigid") == 0)
        *out = CHAIN_HOUSING_RIGID;
    else if (strcmp(text, "elastic") == 0)
        *out = CHAIN_HOUSING_ELASTIC;
    else {
        fprintf(stderr, "torsion %s: --housing: expected rigid or elastic, got '%s'\n", cmd, text);
        return 2;
    }
    return 0;
}

int cli_damping(const char *cmd, const arg_opt_t *opts, plant_t *p, ctl_config_t *cc)
{
    const char *damping = args_get(opts, "damping") ? args_get(opts, "damping") : "off";
    if (strncmp(damping, "constant:", 9) == 0) {
        char *end;
        double c = strtod(damping + 9, &end);
        if (end == damping + 9 || *end || !isfinite(c) || c < cc->c_min || c > cc->c_max) {
            fprintf(stderr,
                    "torsion %s: --damping: constant:C needs C in [c_min, c_max] = [%g, %g] N s/m, "
                    "got '%s'\n",
                    cmd, cc->c_min, cc->c_max, damping + 9);
            return 2;
        }
        cc->mode = CTL_CONSTANT;
        cc->constant_Nspm = c;
    } else if (ctl_mode_parse(damping, &cc->mode) != 0 || cc->mode == CTL_CONSTANT) {
        fprintf(stderr, "torsion %s: --damping: expected off, constant:C or semi-active, got '%s'\n",
                cmd, damping);
        return 2;
    }
    if ((args_get(opts, "epsilon") || args_get(opts, "c-base")) && cc->mode != CTL_SEMI_ACTIVE) {
        fprintf(stderr, "torsion %s: --epsilon and --c-base need --damping semi-active\n", cmd);
        return 2;
    }
    if (args_get(opts, "epsilon") && args_double(cmd, "epsilon", args_get(opts, "epsilon"), &cc->epsilon))
        return 2;
    if (args_get(opts, "c-base") && args_double(cmd, "c-base", args_get(opts, "c-base"), &cc->c_base_Nspm))
        return 2;
    char why[256];
    if (ctl_config_check(cc, why, sizeof why)) {
        fprintf(stderr, "torsion %s: %s\n", cmd, why);
        return 2;
    }
    (void)p;
    return 0;
}

int main(int argc, char **argv)
{
    if (argc < 2) {
        usage(stderr);
        return 2;
    }
    const char *cmd = argv[1];
    if (strcmp(cmd, "--help") == 0 || strcmp(cmd, "-h") == 0 || strcmp(cmd, "help") == 0) {
        usage(stdout);
        return 0;
    }
    if (strcmp(cmd, "--version") == 0) {
        printf("torsion %s\n", TD_VERSION);
        return 0;
    }
    if (strcmp(cmd, "eigen") == 0)
        return cmd_eigen(argc - 2, argv + 2);
    if (strcmp(cmd, "calibrate") == 0)
        return cmd_calibrate(argc - 2, argv + 2);
    if (strcmp(cmd, "simulate") == 0)
        return cmd_simulate(argc - 2, argv + 2);
    if (strcmp(cmd, "optimize") == 0)
        return cmd_optimize(argc - 2, argv + 2);
    if (strcmp(cmd, "design") == 0)
        return cmd_design(argc - 2, argv + 2);
    if (strcmp(cmd, "validate") == 0)
        return cmd_validate(argc - 2, argv + 2);
    if (strcmp(cmd, "sensitivity") == 0)
        return cmd_sensitivity(argc - 2, argv + 2);
    if (strcmp(cmd, "replay") == 0)
        return cmd_replay(argc - 2, argv + 2);
    if (strcmp(cmd, "spectrum") == 0)
        return cmd_spectrum(argc - 2, argv + 2);
    if (strcmp(cmd, "fatigue") == 0)
        return cmd_fatigue(argc - 2, argv + 2);
    if (strcmp(cmd, "backup") == 0)
        return cmd_backup(argc - 2, argv + 2);
    fprintf(stderr, "torsion: unknown command '%s'\n", cmd);
    usage(stderr);
    return 2;
}
