/* FEM model of the drive chain (paper eq. 5): 2-node rod elements with
 * consistent mass, rigid bodies lumped at nodes, coupling springs, the
 * planetary gear by the transformation T of chain.h (eqs. 2a-2c), Voigt
 * damping C = sum tau_e K_e, housing support K0 (and C0 when simulating).
 * Matrices are dense, row-major, over the reduced coordinates. */
#ifndef TORSION_FEM_H
#define TORSION_FEM_H

#include <stddef.h>

#include "chain.h"
#include "modes.h"

typedef struct fem fem_t;

/* Meshes plant p: shaft element i gets fem_elements if set, else
 * max(1, round(length / mesh_size)) elements; mesh_size <= 0 means the
 * plant's. Returns NULL on allocation failure or a bad housing override
 * (then *why says why). The plant is copied. */
fem_t *fem_create(const plant_t *p, chain_housing_t housing, double mesh_size, const char **why);
void fem_destroy(fem_t *f);

const chain_t *fem_chain(const fem_t *f);
int fem_n_dof(const fem_t *f);           /* reduced coordinates */
int fem_n_rod_elements(const fem_t *f);  /* 2-node rod elements (couplings excluded) */
const double *fem_mass(const fem_t *f);      /* kg m^2 */
const double *fem_stiffness(const fem_t *f); /* N m/rad */
const double *fem_damping(const fem_t *f);   /* Voigt part only, N m s/rad */

/* Acceptance limits of fem_eigen's checks. */
#define FEM_RESIDUAL_MAX 1e-6 /* relative residual of every elastic pair */
#define FEM_RIGID_MAX 1e-6    /* rigid-body eigenvalue / first elastic eigenvalue */

/* Natural modes with frequency <= fmax_hz of K u = w^2 M u, the rigid-body
 * mode first at exactly 0 Hz. Solved in strain coordinates (rotation of the
 * motor end, twist of each member, housing angles), where K is exactly
 * diagonal and the rigid-body mode exactly known, as the shifted and inverted
 * pencil M x = mu (K + s M) x (LAPACK dsygvx), so that stiff or light shafts
 * (huge mesh eigenvalues) do not swamp the low modes; w^2 is the Rayleigh
 * quotient of each vector. Every pair is checked before it is returned: the
 * lowest eigenvalue must be below FEM_RIGID_MAX of the next (the rigid-body
 * mode; then its exact vector is returned) and every other pair's residual
 * ||K x - w^2 M x|| / (||K x|| + w^2 ||M x||) below FEM_RESIDUAL_MAX (kept in
 * out->residual). Fills *out (caller frees with modes_free).
 * Returns 0; TD_ENOMEM; TD_ELAPACK (a LAPACK argument error, a bug);
 * TD_ERANGE when a check fails: the plant is too badly conditioned for the
 * FEM model at working precision (*out is then empty). On failure why (if
 * not NULL) gets a sentence naming the problem. */
int fem_eigen(const fem_t *f, double fmax_hz, modes_t *out, char *why, size_t why_len);

#endif
