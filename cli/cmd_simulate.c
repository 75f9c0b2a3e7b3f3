/* torsion simulate: start-up from standstill and nominal operation of a
 * plant, written as CSV (one row per output sample, DESIGN.md channels). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "args.h"
#include "cmds.h"
#include "model/err.h"
#include "model/sim.h"

static const char *simulate_help =
    "usage: torsion simulate [--plant FILE] [--model hybrid|fem] [--housing rigid|elastic]\n"
    "                        [--k K] [--a A] [--load square|stochastic] [--seed N]\n"
    "                        [--damping off|constant:C] [--duration S] [--dt S] [--rate HZ]\n"
    "                        [--modes-fmax HZ] [--out FILE.csv]\n"
    "  Start-up from standstill (motor switched on at t = 0), then nominal operation.\n"
    "  --k, --a         retarding torque (8): frequency parameter (1) and step ratio (1)\n"
    "  --load           square (eq. 8) or stochastic (seeded random steps, --seed)\n"
    "  --damping        off (c_min) or constant:C (N s/m per actuator); default off\n"
    "  --duration S     simulated time (default 3 s); --dt S fixed step (default 5e-4)\n"
    "  --rate HZ        output rate (default 1000); --out FILE (default stdout)\n"
    "  --modes-fmax HZ  hybrid model: modes up to this frequency (default 1000)\n"
    "Prints a one-line summary (simulated s, wall s, real-time factor) on stderr.\n";

static const char *columns =
    "t,motor_speed_rpm,tool_speed_rpm,drive_speed_rpm,motor_torque_Nm,load_torque_Nm,shaft_in_torque_Nm,"
    "shaft_out_torque_Nm,housing_angle_rad,housing_torque_Nm,damping_Nspm,stator_current_A\n";

static void write_row(FILE *f, const sim_frame_t *fr)
{
    fprintf(f, "%.6f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.4f,%.6e,%.4f,%.2f,%.4f\n", fr->t,
            fr->motor_speed_rpm, fr->tool_speed_rpm, fr->drive_speed_rpm, fr->motor_torque_Nm, fr->load_torque_Nm,
            fr->shaft_in_torque_Nm, fr->shaft_out_torque_Nm, fr->housing_angle_rad,
            fr->housing_torque_Nm, fr->damping_Nspm, fr->stator_current_A);
}

static double wall(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* Parses --NAME as a number in [lo, hi] (hi < lo: no upper bound). */
static int number(const arg_opt_t *opts, const char *name, double lo, double hi, double *out)
{
    const char *v = args_get(opts, name);
    if (!v)
        return 0;
    if (args_double("simulate", name, v, out))
        return 2;
    if (*out < lo || (hi >= lo && *out > hi)) {
        if (hi >= lo)
            fprintf(stderr, "torsion simulate: --%s: must be in [%g, %g], got %g\n", name, lo, hi,
                    *out);
        else
            fprintf(stderr, "torsion simulate: --%s: must be >= %g, got %g\n", name, lo, *out);
        return 2;
    }
    return 0;
}

int cmd_simulate(int argc, char **argv)
{
    arg_opt_t opts[] = {{"plant", true, NULL},    {"model", true, NULL},   {"housing", true, NULL},
                        {"k", true, NULL},        {"a", true, NULL},       {"load", true, NULL},
                        {"seed", true, NULL},     {"damping", true, NULL}, {"duration", true, NULL},
                        {"dt", true, NULL},       {"rate", true, NULL},    {"out", true, NULL},
                        {"modes-fmax", true, NULL}, {"help", false, NULL}, {NULL, false, NULL}};
    if (args_parse("simulate", argc, argv, opts))
        return 2;
    if (args_get(opts, "help")) {
        fputs(simulate_help, stdout);
        return 0;
    }
    sim_config_t cfg;
    sim_config_default(&cfg);
    const char *model = args_get(opts, "model") ? args_get(opts, "model") : "hybrid";
    if (strcmp(model, "hybrid") == 0)
        cfg.model = SIM_HYBRID;
    else if (strcmp(model, "fem") == 0)
        cfg.model = SIM_FEM;
    else {
        fprintf(stderr, "torsion simulate: --model: expected hybrid or fem, got '%s'\n", model);
        return 2;
    }
    if (cli_housing("simulate", args_get(opts, "housing"), &cfg.housing))
        return 2;
    const char *kind = args_get(opts, "load") ? args_get(opts, "load") : "square";
    if (strcmp(kind, "square") == 0)
        cfg.load.kind = LOAD_SQUARE;
    else if (strcmp(kind, "stochastic") == 0)
        cfg.load.kind = LOAD_STOCHASTIC;
    else {
        fprintf(stderr, "torsion simulate: --load: expected square or stochastic, got '%s'\n", kind);
        return 2;
    }
    double duration = 3.0, rate = 1000.0, seed = 1.0;
    if (number(opts, "k", 1e-3, 100, &cfg.load.k) || number(opts, "a", 0, 10, &cfg.load.a) ||
        number(opts, "duration", 1e-3, 86400, &duration) || number(opts, "dt", 1e-6, 1e-2, &cfg.dt) ||
        number(opts, "rate", 1e-3, 1e6, &rate) || number(opts, "seed", 0, 9007199254740992.0, &seed) ||
        number(opts, "modes-fmax", 1, 1e5, &cfg.mode_fmax))
        return 2;
    if (floor(seed) != seed) {
        fprintf(stderr, "torsion simulate: --seed: must be a whole number, got %g\n", seed);
        return 2;
    }
    cfg.load.seed = (uint64_t)seed;
    plant_t p;
    if (cli_load_plant("simulate", args_get(opts, "plant"), &p))
        return 2;
    double c_cmd = p.n_gears > 0 ? p.gears[0].c_min : 0.0;
    const char *damping = args_get(opts, "damping") ? args_get(opts, "damping") : "off";
    if (strncmp(damping, "constant:", 9) == 0) {
        char *end;
        c_cmd = strtod(damping + 9, &end);
        if (end == damping + 9 || *end || !isfinite(c_cmd) || p.n_gears == 0 ||
            c_cmd < p.gears[0].c_min || c_cmd > p.gears[0].c_max) {
            fprintf(stderr,
                    "torsion simulate: --damping: constant:C needs C in [c_min, c_max] = [%g, %g] "
                    "N s/m, got '%s'\n",
                    p.n_gears ? p.gears[0].c_min : 0.0, p.n_gears ? p.gears[0].c_max : 0.0,
                    damping + 9);
            return 2;
        }
    } else if (strcmp(damping, "semi-active") == 0) {
        fprintf(stderr, "torsion simulate: --damping semi-active: the closed-loop controller is "
                        "not available yet (control issue); use off or constant:C\n");
        return 2;
    } else if (strcmp(damping, "off") != 0) {
        fprintf(stderr, "torsion simulate: --damping: expected off, constant:C or semi-active, got "
                        "'%s'\n",
                damping);
        return 2;
    }
    if (p.n_gears > 0)
        p.gears[0].damping = c_cmd; /* start with the fluid at the commanded level */
    char why[256];
    sim_t *s = sim_create(&p, &cfg, why, sizeof why);
    if (!s) {
        fprintf(stderr, "torsion simulate: %s\n", why);
        return 2;
    }
    const char *out = args_get(opts, "out");
    FILE *f = out ? fopen(out, "w") : stdout;
    if (!f) {
        fprintf(stderr, "torsion simulate: %s: cannot write\n", out);
        sim_destroy(s);
        return 1;
    }
    long steps = lround(duration / cfg.dt);
    if (steps < 1) {
        fprintf(stderr, "torsion simulate: --duration: must be at least one step (dt = %g s), got %g\n",
                cfg.dt, duration);
        sim_destroy(s);
        if (out)
            fclose(f);
        return 2;
    }
    long every = lround(1.0 / (rate * cfg.dt));
    if (every < 1)
        every = 1;
    if (fabs(every * cfg.dt * rate - 1.0) > 1e-9)
        fprintf(stderr, "torsion simulate: --rate %g Hz is not a whole number of steps: writing every "
                        "%ld steps (%g Hz)\n",
                rate, every, 1.0 / (every * cfg.dt));
    fputs(columns, f);
    sim_frame_t fr;
    sim_frame(s, &fr);
    write_row(f, &fr);
    int status = 0;
    double t0 = wall(), compute = 0.0;
    for (long i = 1; i <= steps; i++) {
        double c0 = wall();
        int rc = sim_step(s, c_cmd);
        compute += wall() - c0;
        if (rc) {
            fprintf(stderr, "torsion simulate: step %ld (t = %g s): %s\n", i, i * cfg.dt,
                    td_strerror(rc));
            status = 1;
            break;
        }
        if (i % every == 0) {
            sim_frame(s, &fr);
            write_row(f, &fr);
        }
    }
    double w = wall() - t0;
    if ((out && fclose(f) != 0) || (!out && fflush(f) != 0)) {
        fprintf(stderr, "torsion simulate: %s: write failed\n", out ? out : "stdout");
        status = 1;
    }
    fprintf(stderr,
            "torsion simulate: %s model, %.3f s simulated in %.3f s wall (%.3f s stepping): "
            "real-time factor %.0f (%.0f stepping only)\n",
            model, steps * cfg.dt, w, compute, steps * cfg.dt / w, steps * cfg.dt / compute);
    sim_destroy(s);
    return status;
}
