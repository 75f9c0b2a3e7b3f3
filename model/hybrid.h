/* Hybrid (discrete-continuous) model of the drive chain (paper eqs. 1-3):
 * every shaft macro-element is a continuous wave-equation member with the
 * analytic local solution
 *   theta(s) = [u_a sin(beta (l - s)) + u_b sin(beta s)] / sin(beta l),
 *   beta = omega sqrt(rho (J_E + J_I) / (G J_E)),
 * written in its end rotations u_a, u_b; couplings are massless springs and
 * rigid bodies, gears and housings enter through the boundary conditions
 * (1a), (1b), (2a)-(2c). Eliminating the sun by (2a) and assembling the
 * dynamic boundary conditions gives the characteristic matrix C(omega) of
 * eq. (3) over the junction rotations and housing angles; the natural
 * frequencies are the roots of det C(omega) = 0, bracketed without misses by
 * the Wittrick-Williams count and refined by bisection. */
#ifndef TORSION_HYBRID_H
#define TORSION_HYBRID_H

#include <stddef.h>

#include "chain.h"
#include "modes.h"

typedef struct hybrid hybrid_t;

/* Builds the hybrid model of plant p (copied). NULL on allocation failure or
 * a bad housing override (*why says why). */
hybrid_t *hybrid_create(const plant_t *p, chain_housing_t housing, const char **why);
void hybrid_destroy(hybrid_t *h);

const chain_t *hybrid_chain(const hybrid_t *h);

/* Characteristic (dynamic stiffness) matrix C(omega), n_red x n_red,
 * row-major, written to c. omega in rad/s, >= 0. */
void hybrid_char_matrix(const hybrid_t *h, double omega, double *c);

/* Number of natural angular frequencies strictly below omega > 0, counting
 * the rigid-body mode (Wittrick-Williams: J = J0 + s{C(omega)}).
 * Returns the count or TD_ELAPACK. */
int hybrid_count_below(hybrid_t *h, double omega);

/* log10 |det C(omega)| and its sign in *sign (for plots and tests). */
double hybrid_log_det(hybrid_t *h, double omega, int *sign);

/* Acceptance limits of hybrid_eigen. C(omega) carries the members' static
 * stiffness k_m in its entries, and their rounding (about eps k_m) moves a
 * mode's omega^2 by up to eps [sum_m k_m (|u_a| + |u_b|)^2 + K0 phi^2] / M
 * (first order; u normalised, M its modal mass). Relative to omega_k^2 that
 * figure must stay below HYBRID_ROUNDING_MAX for every elastic mode, and for
 * the rigid-body shape at 2 pi fmax_hz below HYBRID_COUNT_ROUNDING_MAX (else
 * the count itself is rounding). The figure overestimates the measured shift
 * 3 to 36 times (docs/model.md, section 4). */
#define HYBRID_ROUNDING_MAX       1e-4
#define HYBRID_COUNT_ROUNDING_MAX 0.1

/* All modes with frequency <= fmax_hz, the rigid-body mode first (exact:
 * every shaft section at its gear ratio, housings still). Amplitudes at the
 * junction nodes from the null space of C(omega_k); modal masses by 20-point
 * Gauss-Legendre per member (round-off accurate for beta l < pi).
 * Returns 0, TD_ENOMEM, TD_ELAPACK, TD_ENOCONV, or TD_ERANGE when a limit
 * above is exceeded: the shafts are too stiff for the hybrid model at working
 * precision, or a mode is too close to 0 Hz (*out is then empty).
 * Caller frees *out. */
int hybrid_eigen(hybrid_t *h, double fmax_hz, modes_t *out);
/* The same, with a sentence naming the failing mode and figure in why (if
 * not NULL) on failure. */
int hybrid_eigen_why(hybrid_t *h, double fmax_hz, modes_t *out, char *why, size_t why_len);

/* Mode k's rotation and slope d theta/dx at local coordinate s (m) of
 * member `member` (one per plant element). */
double hybrid_value(const hybrid_t *h, const modes_t *m, int k, int member, double s);
double hybrid_slope(const hybrid_t *h, const modes_t *m, int k, int member, double s);

/* Mass and stiffness inner products of modes i and j:
 *   M_ij = sum int rho J theta_i theta_j dx + sum I u_i u_j,
 *   K_ij = sum int G J_E theta_i' theta_j' dx + sum k du_i du_j + K0 phi_i phi_j.
 * Orthogonality: M_ij = K_ij = 0 for i != j; K_ii / M_ii = omega_i^2. */
double hybrid_inner_mass(const hybrid_t *h, const modes_t *m, int i, int j);
double hybrid_inner_stiffness(const hybrid_t *h, const modes_t *m, int i, int j);

/* Voigt damping of modes i and j, N m s/rad: the stiffness inner product with
 * each member (shaft or coupling) weighted by its retardation time tau. The
 * housing support is excluded (its damping is C0). Equals tau K_ij when every
 * member has the same tau. */
double hybrid_inner_voigt(const hybrid_t *h, const modes_t *m, int i, int j);

#endif
