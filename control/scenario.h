/* Closed-loop runs: the simulator (model/sim.h) with a controller
 * (control/ctl.h) fed from the simulated measurements every control period,
 * and the figures the paper judges a run by: peak-to-peak and peak dynamic
 * torques of the input and output shafts over a time window. Used by
 * torsion simulate, optimize, sensitivity and validate. */
#ifndef TORSION_SCENARIO_H
#define TORSION_SCENARIO_H

#include "control/ctl.h"
#include "model/sim.h"

typedef struct {
    sim_config_t sim;      /* model, housing, dt, load (k, a, kind, seed) */
    double duration;       /* s, from standstill (start-up at t = 0) */
    double from, to;       /* window of the figures, s */
    double period;         /* control period, s (1e-3) */
} scenario_t;

typedef struct {
    double pp_in, pp_out;      /* peak-to-peak shaft torque in the window, N m */
    double max_in, max_out;    /* max |shaft torque| in the window, N m */
    double mean_in, mean_out;  /* mean shaft torque in the window, N m */
    double c_mean;             /* mean actual per-actuator damping in the window, N s/m */
    unsigned long fallbacks;   /* controller fallbacks during the run */
} scenario_metrics_t;

/* The paper's two cases: resonant (k = 0.425, steady state: window 3..8 s of
 * an 8 s run) and non-resonant (k = 1, start-up transient: window 0..2 s). */
void scenario_resonant(scenario_t *s);
void scenario_startup(scenario_t *s);

/* Called with the frame at t = 0 and after each simulation step (for CSV output). */
typedef void (*scenario_sink_t)(const sim_frame_t *f, void *arg);

/* Runs plant p under controller configuration c (its mode decides) and fills
 * *m. sink, if not NULL, receives every frame. Returns 0, or a negative code
 * with why set (bad configuration, a step that failed). */
int scenario_run(const plant_t *p, const scenario_t *s, const ctl_config_t *c,
                 scenario_metrics_t *m, scenario_sink_t sink, void *arg, char *why,
                 size_t why_len);

/* The paper's criterion for constant damping: the input and output
 * peak-to-peak dynamic torques, each normalised by its own rated level (M_n
 * and M_n / ratio, the output carrying 1/ratio = kappa times the input), and
 * averaged: J = (pp_in / M_n + pp_out ratio / M_n) / 2. */
double scenario_criterion(const scenario_metrics_t *m, double Mn, double ratio);

/* Measurements a rig would give, from a simulated frame, taken at the
 * frame's tick (age 0). Writes every field of *m. */
void scenario_meas(const sim_frame_t *f, ctl_meas_t *m);

#endif
