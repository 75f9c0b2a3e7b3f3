/* The torsion subcommands; each returns the process exit status
 * (0 success, 1 runtime failure, 2 bad usage or bad input). */
#ifndef TORSION_CLI_CMDS_H
#define TORSION_CLI_CMDS_H

#include "cli/args.h"
#include "control/ctl.h"
#include "model/chain.h"
#include "model/plant.h"

int cmd_eigen(int argc, char **argv);
int cmd_calibrate(int argc, char **argv);
int cmd_simulate(int argc, char **argv);
int cmd_optimize(int argc, char **argv);
int cmd_design(int argc, char **argv);
int cmd_validate(int argc, char **argv);
int cmd_sensitivity(int argc, char **argv);
int cmd_replay(int argc, char **argv);
int cmd_spectrum(int argc, char **argv);
int cmd_fatigue(int argc, char **argv);
int cmd_backup(int argc, char **argv);

/* Loads the plant at path, or the built-in reference drive if path is NULL.
 * Prints "torsion CMD: PATH: reason" and returns 2 on a bad file. */
int cli_load_plant(const char *cmd, const char *path, plant_t *p);

/* Applies --damping off|constant:C|semi-active, --epsilon and --c-base (any
 * of them may be absent from opts) to *cc, checked by ctl_config_check.
 * Also sets the plant's initial actuator damping. Returns 0 or 2. */
int cli_damping(const char *cmd, const arg_opt_t *opts, plant_t *p, ctl_config_t *cc);

/* Parses --housing rigid|elastic (NULL: the plant's own). Returns 0 or 2. */
int cli_housing(const char *cmd, const char *text, chain_housing_t *out);

#endif
