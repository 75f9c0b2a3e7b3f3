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

#include <stdbool.h>
#include <stddef.h>

#include "sim.h"

#define LIN_MAX_MODES 512

/* The mechanics enter in modal coordinates, the modes up to
 * f_b = max(cfg->mode_fmax, LIN_BASIS_FACTOR * fmax_hz, LIN_BASIS_MIN_HZ):
 * the hybrid model's (hybrid_eigen), or the FEM's (fem_eigen, every pair
 * checked there). The housing damper couples the low modes to local modes of
 * the housing far above them (docs/model.md), hence the wide basis. Every
 * reported eigenvalue is compared with the nearest one that the modes up to
 * f_b / 2 give: an estimate of the truncation, blind to modes above f_b.
 * A resonant mode (damping ratio below LIN_RESONANT_ZETA: the modes whose f
 * and zeta are read, and tracked) must agree within LIN_TRUNCATION_MAX
 * (relative), or the whole result is refused. A non-resonant one (zeta >=
 * LIN_RESONANT_ZETA, every real eigenvalue among them) that misses the limit
 * is reported with converged = false and its truncation: the damper's
 * overdamped housing modes (|lambda| of some kHz, a slow convergence in the
 * basis), whose pairs pass exceptional points as c varies (near critical
 * damping a pair turns into two real roots, and the half basis may give the
 * two roots, so that the estimate exceeds the pair's error by far;
 * docs/model.md section 3). */
#define LIN_BASIS_FACTOR    50.0
#define LIN_BASIS_MIN_HZ    10000.0
#define LIN_TRUNCATION_MAX  1e-4
/* 1/sqrt(2): from it up a mode's receptance has no resonance peak */
#define LIN_RESONANT_ZETA   0.70710678118654752
#define LIN_BASIS_MAX_MODES 400 /* bounds the cost: a larger basis is refused */
/* Acceptance limits of every reported eigenpair (lambda, v) of the state
 * matrix A: its relative residual ||A v - lambda v|| / (|lambda| ||v||) (a
 * backward error), and LAPACK's error bound eps ||A_bal|| / rcond(lambda)
 * relative to |lambda| (a forward error: dgeevx on the balanced A_bal). */
#define LIN_RESIDUAL_MAX 1e-6
#define LIN_ERROR_MAX    1e-4

typedef struct {
    double freq_hz;       /* damped frequency |Im lambda| / (2 pi); 0 for a real eigenvalue */
    double damping_ratio; /* -Re lambda / |lambda| (1 for a real, decaying one) */
    double re;            /* Re lambda, 1/s */
    double im;            /* Im lambda >= 0, rad/s */
    double housing;       /* housing participation in [0, 1]: r_RS |phi_R| over the largest of
                           * |theta_motor|, |theta_tool| / ratio and r_RS |phi_R| (motor-shaft
                           * angles) in the mode's eigenvector; 0 with a rigid housing */
    double electrical;    /* share of the eigenvector in the motor fluxes, after scaling the
                           * fluxes by their steady magnitude and the angles by 1 rad */
    double residual;      /* ||A v - lambda v|| / (|lambda| ||v||) */
    double error;         /* relative error bound of lambda (LIN_ERROR_MAX) */
    double truncation;    /* |lambda - lambda(modes up to f_b / 2)| / |lambda| */
    bool converged;       /* truncation <= LIN_TRUNCATION_MAX; false only with damping_ratio
                           * >= LIN_RESONANT_ZETA (above): its figures are estimates */
} lin_mode_t;

typedef struct {
    double slip;          /* operating slip */
    double speed_rpm;     /* motor speed */
    double torque_Nm;     /* electromagnetic torque = load reduced to the motor */
    double load_damping;  /* c_L at the tool, N m s/rad */
    int n_states;         /* 2 n_basis + 4 (the rigid-body angle included) */
    int n_basis;          /* mechanical modes in the basis, the rigid-body mode included */
    double basis_fmax_hz; /* their upper frequency f_b, Hz */
    double a_norm;        /* 1-norm of the balanced state matrix, 1/s */
    int n_modes;          /* reported: one per complex pair or real eigenvalue */
    int n_unconverged;    /* of them with converged = false */
    lin_mode_t modes[LIN_MAX_MODES];
} lin_result_t;

/* Linearises plant p (its motor required) as simulated with cfg (model,
 * housing, mode_fmax, mesh_size, load: k is irrelevant, Mn and speed_n set the
 * load line) at per-actuator damping c (N s/m), and reports the oscillatory
 * modes with freq_hz <= fmax_hz and the real eigenvalues with
 * |lambda| <= 2 pi fmax_hz, sorted by frequency. The neutral rigid-body angle
 * (lambda = 0 exactly: no equation depends on it) is left out of the
 * eigenproblem and of the list. Every reported pair is checked (the limits
 * above); a non-resonant mode (zeta >= LIN_RESONANT_ZETA) that misses
 * LIN_TRUNCATION_MAX is kept, flagged converged = false, and counted in
 * out->n_unconverged. Returns 0; TD_EINVAL (no motor, fmax_hz <= 0, a bad
 * configuration; why says which); TD_ENOMEM; TD_ELAPACK; TD_ERANGE when the
 * answer would be wrong: the modal basis failed its model's checks or has more
 * than LIN_BASIS_MAX_MODES modes, a reported pair failed the residual or error
 * limit, a reported resonant mode (zeta < LIN_RESONANT_ZETA) is not converged
 * in the basis, or no mode was found below fmax_hz although the mechanics has
 * modes there. On failure out->n_modes and out->n_unconverged are 0 and why
 * (if not NULL) gets a sentence naming the mode and the figure. */
int lin_operating_modes(const plant_t *p, const sim_config_t *cfg, double c, double fmax_hz,
                        lin_result_t *out, char *why, size_t why_len);

#endif
