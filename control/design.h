/* The support design study (torsion design): a design point is a housing
 * support stiffness K0 with a damping law (constant c per actuator, or the
 * semi-active law of eq. 9 with c_base and epsilon); evaluating it runs the
 * paper's two cases (control/scenario.h) on a copy of the plant with that K0
 * and reports the reductions of the criterion J against the passive drive
 * (rigid housing, damping off), the housing stroke and the damper force.
 * Constraints (a housing-angle limit, the actuators' c range) mark points
 * infeasible; the Pareto front is taken over the feasible ones.
 *
 * Plain data; no globals, no I/O. design_eval() and the design_refine*() only
 * read the design_t that design_init() filled. Nothing here keeps a pointer
 * to the caller's data. */
#ifndef TORSION_DESIGN_H
#define TORSION_DESIGN_H

#include <stdbool.h>
#include <stddef.h>

#include "control/scenario.h"

typedef enum { DESIGN_CONSTANT = 0, DESIGN_SEMI_ACTIVE = 1 } design_law_t;

/* Why a point is infeasible: a bit set, 0 when feasible. */
#define DESIGN_BAD_C      1u /* c (or c_base) outside [c_min, c_max]: not run */
#define DESIGN_BAD_ANGLE  2u /* peak |phi_R| above max_angle_rad */
#define DESIGN_BAD_RESULT 4u /* a figure is not finite (the run diverged) */

typedef struct {
    double K0; /* housing support stiffness, N m/rad (> 0) */
    design_law_t law;
    double c;       /* constant: per-actuator damping; semi-active: c_base; N s/m */
    double epsilon; /* semi-active: the law's epsilon (> 0); ignored for constant */
} design_point_t;

typedef struct {
    sim_model_t model;         /* SIM_HYBRID or SIM_FEM */
    bool no_static_correction; /* as sim_config_t's (a diagnostic) */
    double c_min, c_max;       /* actuator range, N s/m; the plant's copy gets c_max */
    double max_angle_rad;      /* limit of the peak |phi_R|, rad (INFINITY: none) */
} design_config_t;

typedef struct {
    plant_t plant; /* copy of the caller's plant, gear 0 elastic */
    design_config_t cfg;
    scenario_t resonant;    /* k = 0.425, window 3..8 s */
    scenario_t startup;     /* k = 1, window 0..2 s */
    double Mn;              /* rated torque, N m */
    double ratio;           /* speed ratio motor / tool (kappa) */
    double J_passive_res;   /* J of the passive drive (rigid housing, off), resonant */
    double J_passive_start; /* the same, start-up */
} design_t;

typedef struct {
    design_point_t at;
    double f_housing_hz;       /* housing mode at this K0 (design_housing_mode), Hz; NAN if
                                * not computed */
    double J_res, J_start;     /* criterion J in the two cases */
    double red_res, red_start; /* 1 - J / J_passive, fractions (negative: worse than passive) */
    double angle_rad;          /* peak |phi_R| over both runs (start-up and steady), rad */
    double angle_pp_rad;       /* peak-to-peak phi_R in the resonant window, rad */
    double stroke_mm;          /* actuator stroke R * angle_rad, mm */
    double force_N;            /* peak per-actuator damper force c R |phi_R'| over both runs, N */
    double c_mean_res;         /* mean actual per-actuator damping, resonant window, N s/m */
    unsigned long fallbacks;   /* controller fallbacks over both runs (semi-active) */
    unsigned infeasible;       /* DESIGN_BAD_* bits, 0: feasible */
    bool pareto;               /* on the front (design_pareto) */
} design_eval_t;

/* Fills *cfg with the plant's gear 0: hybrid model, static correction on,
 * c range [c_min, c_max] of the gear, no angle limit. */
void design_config_default(design_config_t *cfg, const plant_t *p);

/* Prepares d for plant p (copied) under *cfg (copied): checks that gear 0
 * has housing actuators (n >= 1, R > 0) and the plant a motor, checks cfg
 * (c_min >= 0, c_max > c_min, max_angle_rad > 0), and runs the passive
 * reference of both cases. Returns 0, TD_EINVAL with why naming the bad
 * input, or a run's error with why set. */
int design_init(design_t *d, const plant_t *p, const design_config_t *cfg, char *why,
                size_t why_len);

/* Evaluates point *pt: both cases on the plant with K0 = pt->K0 (f_housing_hz
 * is left NAN: see design_housing_mode), then design_check(). A c outside
 * [c_min, c_max] is not run: its figures are NAN and DESIGN_BAD_C is set.
 * Returns 0 (feasible or not), TD_EINVAL (K0 <= 0, epsilon <= 0 for the
 * semi-active law, an unknown law) or a run's error, with why set. */
int design_eval(const design_t *d, const design_point_t *pt, design_eval_t *out, char *why,
                size_t why_len);

/* Recomputes e->infeasible from its figures against cfg: DESIGN_BAD_C when
 * at.c is outside [c_min, c_max], DESIGN_BAD_ANGLE when angle_rad >
 * max_angle_rad, DESIGN_BAD_RESULT when a reduction, angle or stroke is not
 * finite (and not already DESIGN_BAD_C). Returns true if feasible. */
bool design_check(design_eval_t *e, const design_config_t *cfg);

/* Which case a refinement optimises. */
typedef enum { DESIGN_RESONANT = 0, DESIGN_STARTUP = 1 } design_case_t;

/* The constant c in [c_min, c_max] that minimises J of case `which` at
 * K0 (opt_minimize: n_scan samples then Brent to tol N s/m), evaluated as a
 * design point into *out. Returns 0 or an error as design_eval. */
int design_refine(const design_t *d, double K0, design_case_t which, int n_scan, double tol,
                  design_eval_t *out, char *why, size_t why_len);

/* The semi-active law's epsilon in [eps_lo, eps_hi] that minimises J of case
 * `which` at K0 with c_base, searched on ln(epsilon) as the grid is log-spaced
 * (opt_minimize: n_scan samples then Brent until the bracket is narrower than
 * a factor 1 + tol in epsilon), evaluated as a design point into *out. A
 * c_base outside [c_min, c_max] is not searched: *out is that infeasible
 * point (DESIGN_BAD_C). Returns 0 or an error as design_eval; TD_EINVAL also
 * for a range that is not 0 < eps_lo < eps_hi or tol <= 0. */
int design_refine_epsilon(const design_t *d, double K0, double c_base, double eps_lo,
                          double eps_hi, design_case_t which, int n_scan, double tol,
                          design_eval_t *out, char *why, size_t why_len);

/* The housing mode of plant p with K0 (elastic housing, hybrid model): of
 * the modes up to 300 Hz, the one whose housing carries the largest share of
 * its modal mass, I_0R phi_R^2 / (u^T M u). Returns 0 with *f_hz, or a
 * negative code with why set. */
int design_housing_mode(const plant_t *p, double K0, double *f_hz, char *why, size_t why_len);

/* Marks the Pareto front of e[0..n): a feasible point is on it when no
 * other feasible point is at least as good in all three objectives (red_res
 * and red_start higher, stroke_mm lower) and strictly better in one. Equal
 * points are all on it. Infeasible points never are. Returns the number on
 * the front. */
size_t design_pareto(design_eval_t *e, size_t n);

/* Index of the feasible point with the smallest stroke among those with
 * red_res >= min_res and red_start >= min_start (fractions; -INFINITY: no
 * condition), the higher red_res + red_start on equal strokes; -1 if none. */
long design_best(const design_eval_t *e, size_t n, double min_res, double min_start);

/* Index of the feasible point with the highest reduction of case `which`
 * (red_res or red_start), the smaller stroke on ties; -1 if none. */
long design_top(const design_eval_t *e, size_t n, design_case_t which);

/* Index of the feasible point nearest to (res, start) in the plane of the
 * two reductions (Euclidean), the smaller stroke on ties; -1 if none. */
long design_nearest(const design_eval_t *e, size_t n, double res, double start);

/* "constant" or "semi-active"; "unknown" otherwise. */
const char *design_law_name(design_law_t law);

#endif
