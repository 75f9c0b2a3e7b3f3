/* torsion: offline model work on a drive-train plant (eigen analysis,
 * calibration; simulation and control studies as they land). */
#include <stdio.h>
#include <string.h>

#include "cmds.h"
#include "model/err.h"

static void usage(FILE *f)
{
    fputs("usage: torsion COMMAND [OPTIONS]\n"
          "\n"
          "commands:\n"
          "  eigen       natural frequencies and mode shapes (hybrid or FEM model)\n"
          "  calibrate   recompute the reference drive's calibration\n"
          "  simulate    start-up and nominal operation, time series as CSV\n"
          "\n"
          "Run 'torsion COMMAND --help' for a command's options.\n",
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
    if (strcmp(cmd, "eigen") == 0)
        return cmd_eigen(argc - 2, argv + 2);
    if (strcmp(cmd, "calibrate") == 0)
        return cmd_calibrate(argc - 2, argv + 2);
    if (strcmp(cmd, "simulate") == 0)
        return cmd_simulate(argc - 2, argv + 2);
    fprintf(stderr, "torsion: unknown command '%s'\n", cmd);
    usage(stderr);
    return 2;
}
