/* Newmark time integration (average acceleration, beta = 1/4, gamma = 1/2:
 * unconditionally stable, second order, energy-conserving for linear undamped
 * systems) of  M a + (C + c0(t) b b^T) v + K u = f(t)  (paper eq. 5),
 * where the only time-varying term, the housing damping C0(t) b b^T, is of
 * rank one (FEM: b = e_d on the housing coordinate; modal model: b = the
 * modes' housing displacements, eq. 4's D_C). The effective matrix is
 * factorised once (banded Cholesky); C0(t) enters each step through a
 * Sherman-Morrison correction, so a changing damping never refactorises. */
#ifndef TORSION_NEWMARK_H
#define TORSION_NEWMARK_H

typedef struct newmark newmark_t;

typedef struct {
    long steps;          /* steps taken */
    long factorisations; /* LU factorisations of the effective matrix */
    long solves;         /* banded triangular solve pairs */
} newmark_stats_t;

/* Creates an integrator for the n-dof system with dense row-major n x n
 * symmetric matrices m (positive definite), c, k (positive semi-definite;
 * copied, their bandwidth detected), step h > 0 s, and
 * the direction b (n doubles, copied; NULL: no time-varying damping) of the
 * rank-one damping. Returns NULL on allocation failure, n < 1, h <= 0, or an
 * effective matrix that is not positive definite. */
newmark_t *newmark_create(int n, const double *m, const double *c, const double *k, double h,
                          const double *b);
void newmark_destroy(newmark_t *nm);

/* Consistent initial acceleration a = M^-1 (f - (C + c0 b b^T) v - K u).
 * Returns 0. Allocates nothing. */
int newmark_init_accel(newmark_t *nm, const double *f, double c0, const double *u,
                       const double *v, double *a);

/* Tells the integrator that u was changed outside newmark_step (recomputes
 * the K u it carries); a and v are taken as they are. */
void newmark_set_displacement(newmark_t *nm, const double *u);

/* Advances (u, v, a) in place by one step h with the load f and the damping
 * c0 (N m s/rad) at the end of the step. u must be what the last
 * newmark_init_accel, newmark_set_displacement or newmark_step saw (K u is
 * carried internally).
 * Allocates nothing, no I/O. */
int newmark_step(newmark_t *nm, const double *f_next, double c0_next, double *u, double *v,
                 double *a);

newmark_stats_t newmark_stats(const newmark_t *nm);

#endif
