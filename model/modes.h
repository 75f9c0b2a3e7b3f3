/* Natural modes of a drive chain, as both models report them.
 * Normalisation (ours; the paper does not state its own): each mode is scaled
 * so that the largest |displacement| over the shaft cross-sections sampled
 * (FEM: every mesh node; hybrid: every junction and 15 interior points per
 * macro-element) and the housings is 1, with a non-negative value at the
 * motor end (x = 0); modal masses are given for that scaling. */
#ifndef TORSION_MODES_H
#define TORSION_MODES_H

#include "chain.h"

typedef struct {
    int n_modes;
    int n_red;           /* reduced coordinates of the chain the modes live on */
    int n_full;
    double *freq_hz;     /* [n_modes], ascending; the rigid-body mode is exactly 0 */
    double *modal_mass;  /* [n_modes], generalised mass u^T M u, kg m^2 */
    double *housing;     /* [n_modes * PLANT_MAX_GEARS], housing modal displacement phi_R */
    double *u_full;      /* [n_modes * n_full], full nodal amplitudes, row per mode */
    double *residual;    /* [n_modes], FEM only: ||K x - w^2 M x|| / (||K x|| + w^2 ||M x||) of
                          * the pair as solved (fem.h); 0 for the exact rigid-body mode and for
                          * every hybrid mode (roots of det C, not pairs of a matrix pencil) */
} modes_t;

/* Allocates room for n modes on chain c; returns 0 or TD_ENOMEM. */
int modes_alloc(modes_t *m, const chain_t *c, int n);
/* Frees the arrays; accepts a zeroed or already freed struct. */
void modes_free(modes_t *m);

/* Scales mode k by s (amplitudes, housing; modal mass by s^2). */
void modes_scale(modes_t *m, int k, double s);

/* Applies the normalisation above to mode k, using chain c's node kinds. */
void modes_normalise(modes_t *m, const chain_t *c, int k);

#endif
