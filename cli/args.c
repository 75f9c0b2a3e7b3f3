/* Long-option parsing for the torsion CLI. */
#include "args.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

int args_parse(const char *cmd, int argc, char **argv, arg_opt_t *opts)
{
    for (int i = 0; i < argc; i++) {
        const char *a = argv[i];
        if (strncmp(a, "--", 2) != 0) {
            fprintf(stderr, "torsion %s: unexpected argument '%s'\n", cmd, a);
            return 2;
        }
        a += 2;
        const char *eq = strchr(a, '=');
        size_t len = eq ? (size_t)(eq - a) : strlen(a);
        arg_opt_t *o = NULL;
        for (arg_opt_t *p = opts; p->name; p++)
            if (strlen(p->name) == len && strncmp(p->name, a, len) == 0)
                o = p;
        if (!o) {
            fprintf(stderr, "torsion %s: unknown option '--%.*s' (see torsion %s --help)\n", cmd,
                    (int)len, a, cmd);
            return 2;
        }
        if (o->has_value) {
            if (eq)
                o->value = eq + 1;
            else if (i + 1 < argc)
                o->value = argv[++i];
            else {
                fprintf(stderr, "torsion %s: option '--%s' needs a value\n", cmd, o->name);
                return 2;
            }
        } else {
            if (eq) {
                fprintf(stderr, "torsion %s: option '--%s' takes no value\n", cmd, o->name);
                return 2;
            }
            o->value = "1";
        }
    }
    return 0;
}

const char *args_get(const arg_opt_t *opts, const char *name)
{
    for (const arg_opt_t *p = opts; p->name; p++)
        if (strcmp(p->name, name) == 0)
            return p->value;
    return NULL;
}

int args_double(const char *cmd, const char *name, const char *text, double *out)
{
    char *end;
    errno = 0;
    double v = strtod(text, &end);
    if (end == text || *end != '\0' || errno == ERANGE || !isfinite(v)) {
        fprintf(stderr, "torsion %s: --%s: expected a number, got '%s'\n", cmd, name, text);
        return 2;
    }
    *out = v;
    return 0;
}
