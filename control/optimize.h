/* One-dimensional minimisation over simulated runs (torsion optimize): a
 * coarse scan to bracket the global minimum of a possibly multimodal
 * criterion, then Brent's method (golden section with parabolic steps;
 * Brent 1973, ch. 5) inside the best bracket. The objective is any function
 * of one parameter; each evaluation is counted. */
#ifndef TORSION_OPTIMIZE_H
#define TORSION_OPTIMIZE_H

/* Objective: returns f(x), or sets *err to a negative code. */
typedef double (*opt_fn_t)(double x, void *arg, int *err);

typedef struct {
    double x, fx;      /* the minimiser and its value */
    double lo, hi;     /* the final bracket */
    int evaluations;
    int iterations;    /* Brent iterations */
} opt_result_t;

/* Minimises f over [lo, hi]: n_scan >= 3 equally spaced samples (ends
 * included), then Brent in the bracket around the best sample until the
 * bracket is narrower than tol (absolute, in x). Returns 0, TD_EINVAL (bad
 * arguments) or the objective's error. */
int opt_minimize(opt_fn_t f, void *arg, double lo, double hi, int n_scan, double tol,
                 opt_result_t *r);

#endif
