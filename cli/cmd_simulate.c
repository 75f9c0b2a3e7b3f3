/* torsion simulate: start-up from standstill and nominal operation of a
 * plant, written as CSV (one row per output sample, DESIGN.md channels). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "args.h"
#include "cmds.h"
#include "common/err.h"
#include "control/scenario.h"
#include "model/sim.h"

static const char *simulate_help =
    "usage: torsion simulate [--plant FILE] [--model hybrid|fem] [--housing rigid|elastic]\n"
    "                        [--k K] [--a A] [--load square|stochastic] [--seed N]\n"
    "                        [--damping off|constant:C|semi-active] [--epsilon E] [--c-base C]\n"
    "                        [--duration S] [--dt S] [--rate HZ]\n"
    "                        [--modes-fmax HZ] [--out FILE.csv]\n"
    "  Start-up from standstill (motor switched on at t = 0), then nominal operation.\n"
    "  --k, --a         retarding torque (8): frequency parameter (1) and step ratio (1)\n"
    "  --load           square (eq. 8) or stochastic (seeded random steps, --seed)\n"
    "  --damping        off (c_min), constant:C (N s/m per actuator) or semi-active (eq. 9,\n"
    "                   control period 1 ms; --epsilon, --c-base: its parameters); default off\n"
    "  --duration S     simulated time (default 3 s); --dt S fixed step (default 5e-4)\n"
    "  --rate HZ        output rate (default 1000); --out FILE (default stdout)\n"
    "  --modes-fmax HZ  hybrid model: modes up to this frequency (default 1000)\n"
    "  --no-static-correction  hybrid model: raw modal shaft torques (diagnostic)\n"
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

typedef struct {
    FILE *f;
    long every, n;
} csv_sink_t;

static void write_sink(const sim_frame_t *fr, void *arg)
{
    csv_sink_t *s = arg;
    if (s->n++ % s->every == 0)
        write_row(s->f, fr);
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
                        {"modes-fmax", true, NULL}, {"help", false, NULL}, {"no-static-correction", false, NULL}, {"epsilon", true, NULL},
                        {"c-base", true, NULL}, {NULL, false, NULL}};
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
    cfg.no_static_correction = args_get(opts, "no-static-correction") != NULL;
    plant_t p;
    if (cli_load_plant("simulate", args_get(opts, "plant"), &p))
        return 2;
    if (p.n_gears == 0 && strcmp(args_get(opts, "damping") ? args_get(opts, "damping") : "off", "off")) {
        fprintf(stderr, "torsion simulate: --damping: the plant has no gear housing to damp\n");
        return 2;
    }
    ctl_config_t cc;
    plant_gear_t nogear = {.actuators = 1, .arm_radius = 1.0, .c_max = 1.0, .lag = 0.015};
    ctl_config_default(&cc, p.n_gears > 0 ? &p.gears[0] : &nogear);
    int rc = cli_damping("simulate", opts, &p, &cc);
    if (rc)
        return rc;
    scenario_t sc = {.sim = cfg, .duration = duration, .from = 0, .to = duration, .period = 1e-3};
    if (sc.period < cfg.dt)
        sc.period = cfg.dt;
    long steps = lround(duration / cfg.dt);
    if (steps < 1) {
        fprintf(stderr, "torsion simulate: --duration: must be at least one step (dt = %g s), got %g\n",
                cfg.dt, duration);
        return 2;
    }
    long every = lround(1.0 / (rate * cfg.dt));
    if (every < 1)
        every = 1;
    if (fabs(every * cfg.dt * rate - 1.0) > 1e-9)
        fprintf(stderr, "torsion simulate: --rate %g Hz is not a whole number of steps: writing every "
                        "%ld steps (%g Hz)\n",
                rate, every, 1.0 / (every * cfg.dt));
    const char *out = args_get(opts, "out");
    FILE *f = out ? fopen(out, "w") : stdout;
    if (!f) {
        fprintf(stderr, "torsion simulate: %s: cannot write\n", out);
        return 1;
    }
    fputs(columns, f);
    csv_sink_t sink = {.f = f, .every = every};
    char why[256] = "";
    scenario_metrics_t m;
    double t0 = wall();
    rc = scenario_run(&p, &sc, &cc, &m, write_sink, &sink, why, sizeof why);
    double w = wall() - t0;
    int status = 0;
    if (rc) {
        fprintf(stderr, "torsion simulate: %s\n", why);
        status = rc == TD_EINVAL ? 2 : 1;
    }
    if ((out && fclose(f) != 0) || (!out && fflush(f) != 0)) {
        fprintf(stderr, "torsion simulate: %s: write failed\n", out ? out : "stdout");
        status = 1;
    }
    if (status == 0)
        fprintf(stderr,
                "torsion simulate: %s model, %s damping, %.3f s simulated in %.3f s wall "
                "(CSV included): real-time factor %.0f; controller fallbacks %lu\n",
                model, ctl_mode_name(cc.mode), steps * cfg.dt, w, steps * cfg.dt / w, m.fallbacks);
    return status;
}
