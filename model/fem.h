/* FEM model of the drive chain (paper eq. 5): 2-node rod elements with
 * consistent mass, rigid bodies lumped at nodes, coupling springs, the
 * planetary gear by the transformation T of chain.h (eqs. 2a-2c), Voigt
 * damping C = sum tau_e K_e, housing support K0 (and C0 when simulating).
 * Matrices are dense, row-major, over the reduced coordinates. */
#ifndef TORSION_FEM_H
#define TORSION_FEM_H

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

/* Natural modes with frequency <= fmax_hz (generalised symmetric eigenproblem
 * K u = w^2 M u, LAPACK dsygvd). Fills *out (caller frees with modes_free).
 * Returns 0, TD_ENOMEM or TD_ELAPACK. */
int fem_eigen(const fem_t *f, double fmax_hz, modes_t *out);

#endif
