/* Benchmark: real-time factor (simulated s / wall s, median of 5 runs) of the
 * reference start-up (3 s from standstill, k = 1, a = 1, elastic housing,
 * damping off = c_min, default dt) for the hybrid and the FEM model. Times
 * only sim_step plus sim_frame at 1 kHz (no I/O); set-up and one warm-up
 * run are excluded.
 * Prints the targets beside the figures and never fails on them.
 * `bench_simulate hybrid|fem` runs one model only (profiling: docs/performance.md). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench/bench.h"
#include "model/fem.h"
#include "model/sim.h"

#define RUNS       5
#define DURATION   3.0 /* simulated s */
#define FRAME_RATE 1e3 /* Hz */

/* Sink for the frames so the compiler keeps sim_frame. */
static volatile double sink;

/* One timed start-up: wall seconds of the stepping loop, or < 0 on failure. */
static double run_once(const plant_t *p, const sim_config_t *cfg, double c_cmd, int *n_dof,
                       long *steps)
{
    char why[256];
    sim_t *s = sim_create(p, cfg, why, sizeof why);
    if (!s) {
        fprintf(stderr, "bench_simulate: sim_create: %s\n", why);
        return -1.0;
    }
    const long n = lround(DURATION / cfg->dt);
    long every = lround(1.0 / (FRAME_RATE * cfg->dt));
    if (every < 1)
        every = 1;
    sim_frame_t fr;
    double acc = 0.0;
    double t0 = now();
    for (long i = 1; i <= n; i++) {
        if (sim_step(s, c_cmd)) {
            fprintf(stderr, "bench_simulate: step %ld failed\n", i);
            sim_destroy(s);
            return -1.0;
        }
        if (i % every == 0) {
            sim_frame(s, &fr);
            acc += fr.shaft_in_torque_Nm;
        }
    }
    double w = now() - t0;
    sink = acc;
    *n_dof = sim_n_dof(s);
    *steps = sim_steps(s);
    sim_destroy(s);
    return w;
}

static int bench(const char *label, const plant_t *p, sim_model_t model, double target)
{
    sim_config_t cfg;
    sim_config_default(&cfg);
    cfg.model = model;
    cfg.housing = CHAIN_HOUSING_ELASTIC;
    cfg.load.k = 1.0;
    cfg.load.a = 1.0;
    double c_cmd = p->n_gears > 0 ? p->gears[0].c_min : 0.0;
    plant_t q = *p;
    if (q.n_gears > 0)
        q.gears[0].damping = c_cmd; /* fluid starts at the commanded level, as torsion simulate */
    double w[RUNS];
    int n_dof = 0;
    long steps = 0;
    if (run_once(&q, &cfg, c_cmd, &n_dof, &steps) < 0) /* warm-up, not counted */
        return 1;
    for (int r = 0; r < RUNS; r++)
        if ((w[r] = run_once(&q, &cfg, c_cmd, &n_dof, &steps)) < 0)
            return 1;
    qsort(w, RUNS, sizeof *w, cmp);
    double med = w[RUNS / 2], sim_s = steps * cfg.dt;
    char what[96];
    if (model == SIM_FEM) {
        fem_t *f = fem_create(&q, cfg.housing, cfg.mesh_size, NULL);
        snprintf(what, sizeof what, "%s (%d rods)", label, f ? fem_n_rod_elements(f) : -1);
        fem_destroy(f);
    } else {
        snprintf(what, sizeof what, "%s (modes <= %g Hz)", label, cfg.mode_fmax);
    }
    printf(
        "%-28s dofs %4d  dt %.3g s  %ld steps: real-time factor %8.0f x (target >= %.0f x: %s)\n",
        what, n_dof, cfg.dt, steps, sim_s / med, target, sim_s / med >= target ? "met" : "MISSED");
    printf("%-28s median %.3f ms wall (min %.3f, max %.3f; %d runs), %.3g steps/s, %.0f ns/step\n",
           "", 1e3 * med, 1e3 * w[0], 1e3 * w[RUNS - 1], RUNS, steps / med, 1e9 * med / steps);
    return 0;
}

/* Optional argument: hybrid or fem runs one model only (for profiling). */
int main(int argc, char **argv)
{
    const char *only = argc > 1 ? argv[1] : "";
    if (argc > 2 || (*only && strcmp(only, "hybrid") != 0 && strcmp(only, "fem") != 0)) {
        fprintf(stderr, "usage: bench_simulate [hybrid|fem]\n");
        return 2;
    }
    plant_t p;
    if (plant_reference(&p)) {
        fprintf(stderr, "bench_simulate: reference plant does not load\n");
        return 1;
    }
    printf("reference start-up: %.0f s from standstill, k = 1, a = 1, elastic housing, damping "
           "off (c_min), frames at %.0f Hz; one core\n",
           DURATION, FRAME_RATE);
    if (strcmp(only, "fem") != 0 && bench("hybrid", &p, SIM_HYBRID, 1000.0))
        return 1;
    if (strcmp(only, "hybrid") != 0 && bench("FEM", &p, SIM_FEM, 100.0))
        return 1;
    return 0;
}
