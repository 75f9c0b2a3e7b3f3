/* Minimal long-option parser shared by the torsion subcommands:
 * "--name VALUE", "--name=VALUE" and value-less flags. */
#ifndef TORSION_CLI_ARGS_H
#define TORSION_CLI_ARGS_H

#include <stdbool.h>

typedef struct {
    const char *name;  /* without the leading "--" */
    bool has_value;
    const char *value; /* set by args_parse; "1" for a flag that was given */
} arg_opt_t;

/* Parses argv[0..argc) against opts (terminated by a NULL name).
 * Returns 0, or 2 after printing "torsion CMD: ..." to stderr. */
int args_parse(const char *cmd, int argc, char **argv, arg_opt_t *opts);

/* The value of option name, or NULL if not given. */
const char *args_get(const arg_opt_t *opts, const char *name);

/* Parses a finite double; on error prints "torsion CMD: --NAME: ..." and returns 2. */
int args_double(const char *cmd, const char *name, const char *text, double *out);

#endif
