/* Linearisation of the full electromechanical model (mechanics, motor
 * fluxes, retarding torque, housing damping) about the nominal operating
 * point, and its eigenvalues: the coupled modes with their frequency,
 * damping ratio and housing participation (`torsion eigen --operating`).
 * The motor is written in the synchronously rotating frame, where the
 * operating point is an equilibrium; the load is linearised about its mean
 * level (M_r = (M_tool / Omega_n) Omega_r); the actuators give the constant
 * rotational damping C0 = n c R^2 of the chosen c. */
#ifndef TORSION_LINEAR_H
#define TORSION_LINEAR_H

#include <stddef.h>

#include "sim.h"

#define LIN_MAX_MODES 512

typedef struct {
    double freq_hz;       /* damped frequency |Im lambda| / (2 pi); 0 for a real eigenvalue */
    double damping_ratio; /* -Re lambda / |lambda| (1 for a real, decaying one) */
    double re;            /* Re lambda, 1/s */
    double housing;       /* housing participation in [0, 1]: r_RS |phi_R| over the largest of
                           * |theta_motor|, |theta_tool| / ratio and r_RS |phi_R| (motor-shaft
                           * angles) in the mode's eigenvector; 0 with a rigid housing */
    double electrical;    /* share of the eigenvector in the motor fluxes, after scaling the
                           * fluxes by their steady magnitude and the angles by 1 rad */
} lin_mode_t;

typedef struct {
    double slip;               /* operating slip */
    double speed_rpm;          /* motor speed */
    double torque_Nm;          /* electromagnetic torque = load reduced to the motor */
    double load_damping;       /* c_L at the tool, N m s/rad */
    int n_states;              /* 2 n_mech + 4 */
    int n_modes;               /* reported: one per complex pair or real eigenvalue */
    lin_mode_t modes[LIN_MAX_MODES];
} lin_result_t;

/* Linearises plant p (its motor required) as simulated with cfg (model,
 * housing, modes, load: k is irrelevant, Mn and speed_n set the load line)
 * at per-actuator damping c (N s/m), and reports the oscillatory modes with
 * freq_hz <= fmax_hz and the real eigenvalues with |lambda| <= 2 pi fmax_hz,
 * sorted by frequency (the neutral rigid-body angle, lambda = 0, is left out). Returns 0, or a negative code with why set. */
int lin_operating_modes(const plant_t *p, const sim_config_t *cfg, double c, double fmax_hz,
                        lin_result_t *out, char *why, size_t why_len);

#endif
