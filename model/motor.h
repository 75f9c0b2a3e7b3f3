/* Symmetric three-phase squirrel-cage induction motor (paper section 3,
 * eqs. 6-7): the Park model in the stationary (stator) alpha-beta frame with
 * constant inductances, its steady-state equivalent circuit, and the fit of a
 * single-cage circuit to catalogue data. Derivation in docs/motor.md.
 *
 * Conventions (all SI):
 *  - alpha-beta is the power-invariant Clarke transform
 *    x_ab = sqrt(2/3) [1 -1/2 -1/2; 0 sqrt(3)/2 -sqrt(3)/2] x_abc, so the
 *    instantaneous power is u_ab . i_ab and a space vector's magnitude is
 *    sqrt(3) times the RMS phase value in a balanced sinusoidal state.
 *  - Rotor quantities are referred to the stator winding (primed in the paper)
 *    and, in the state vector, rotated into the stator frame.
 *  - Positive torque accelerates the rotor in the direction of the rotating
 *    field (motoring); positive speed is that direction. theta, Omega are
 *    mechanical; the electrical angle is p theta.
 * No function allocates, logs or does I/O; all are thread-safe. */
#ifndef TORSION_MOTOR_H
#define TORSION_MOTOR_H

typedef struct {
    double U;  /* peak phase voltage, V: the supply in eq. (6) is
                * sqrt(3/2) U [cos, sin](2 pi f0 t) in alpha-beta; a phase
                * (winding) sees U cos(2 pi f0 t - k 2 pi/3). 400 V delta:
                * U = sqrt(2) 400 = 565.7 V */
    double f0; /* supply frequency, Hz */
    int p;     /* pole pairs */
    double R1; /* stator phase (winding) resistance, ohm */
    double R2; /* rotor resistance per phase referred to the stator (R2'), ohm */
    double L1; /* stator phase self-inductance, H: leakage plus main,
                * L1 = L1sigma + M; alpha-beta self-inductance Ls = L1 + M/2 */
    double L2; /* referred rotor phase self-inductance (L2'), H:
                * L2 = L2sigma + M; alpha-beta Lr = L2 + M/2 */
    double M;  /* peak stator-rotor phase mutual inductance, H (also minus
                * twice the stator phase-to-phase mutual); alpha-beta mutual
                * Lm = 3M/2, equivalent-circuit magnetising reactance
                * Xm = 2 pi f0 (3/2) M; leakage reactances 2 pi f0 (L1 - M),
                * 2 pi f0 (L2 - M) */
} motor_params_t;

/* Returns 0 if *m describes a physical motor (U >= 0, f0 > 0, p >= 1,
 * R1 >= 0, R2 > 0, M > 0, L1 >= M, L2 >= M, some leakage), else TD_EINVAL.
 * The other functions assume a valid *m. */
int motor_check(const motor_params_t *m);

/* State x (4 doubles): flux linkages in the stator frame, V s,
 *   x = [psi_s_alpha, psi_s_beta, psi_r_alpha, psi_r_beta],
 * psi_s = Ls i_s + Lm i_r, psi_r = Lm i_s + Lr i_r, with i_r the rotor
 * current rotated by p theta into the stator frame. x = 0 is the motor at rest
 * switched onto the network at t = 0. The stator-frame state does not depend
 * on the rotor angle, only on the speed.
 *
 * Right-hand side (eq. 6 with the rotor rotated into the stator frame):
 *   dpsi_s/dt = u_s(t) - R1 i_s,
 *   dpsi_r/dt = -R2 i_r + p omega_mech J psi_r,  J = [0 -1; 1 0].
 * t: time since switch-on, s (sets the supply phase); omega_mech: rotor
 * mechanical speed, rad/s. Writes dxdt (may not alias x). */
void motor_derivs(const motor_params_t *m, double t, const double x[4], double omega_mech,
                  double dxdt[4]);

/* The same with the supply voltage space vector u (V, as motor_voltage
 * gives it) supplied by the caller, e.g. from a phasor it rotates. */
void motor_derivs_u(const motor_params_t *m, const double u[2], const double x[4],
                    double omega_mech, double dxdt[4]);

/* Electromagnetic torque on the rotor, N m (eq. 7 in stator-frame terms):
 * T = p (psi_s_alpha i_s_beta - psi_s_beta i_s_alpha). */
double motor_torque(const motor_params_t *m, const double x[4]);

/* Currents of state x, A: i[0..1] stator alpha-beta, i[2..3] referred rotor
 * alpha-beta in the stator frame. */
void motor_currents(const motor_params_t *m, const double x[4], double i[4]);

/* RMS phase (winding) current, A: |i_s| / sqrt(3), the instantaneous
 * magnitude of the stator current space vector scaled so that it equals the
 * RMS winding current in a balanced sinusoidal state. For a delta winding the
 * line current is sqrt(3) times this (= |i_s|); for star it is equal. */
double motor_stator_current(const motor_params_t *m, const double x[4]);

/* Supply voltage space vector at t, V: u = sqrt(3/2) U [cos, sin](2 pi f0 t). */
void motor_voltage(const motor_params_t *m, double t, double u[2]);

/* Magnetic energy 0.5 (psi_s . i_s + psi_r . i_r), J. */
double motor_magnetic_energy(const motor_params_t *m, const double x[4]);

/* Slip (omega_sync - omega_mech) / omega_sync, omega_sync = 2 pi f0 / p. */
double motor_slip_of_speed(const motor_params_t *m, double omega_mech);

/* Mechanical speed of a slip, rad/s (inverse of motor_slip_of_speed). */
double motor_speed_of_slip(const motor_params_t *m, double slip);

/* Steady electromagnetic torque at a slip from the equivalent circuit, exact
 * (Thevenin form with the stator impedance), N m. Any slip: 0 gives 0,
 * negative slip is generating (negative torque), slip > 1 is plugging. */
double motor_steady_torque(const motor_params_t *m, double slip);

/* Steady operating point from the full equivalent circuit. */
typedef struct {
    double slip;
    double speed;        /* rad/s, mechanical */
    double torque;       /* N m */
    double current;      /* RMS phase (winding) current, A */
    double line_current; /* RMS line current for a delta winding, A (sqrt(3) current) */
    double power_in;     /* electrical input, W */
    double power_mech;   /* torque * speed, W */
    double loss_stator;  /* stator copper losses, W */
    double loss_rotor;   /* rotor copper losses, W */
    double power_factor; /* cos phi = power_in / apparent power */
    double efficiency;   /* power_mech / power_in (copper losses only) */
} motor_point_t;

void motor_operating_point(const motor_params_t *m, double slip, motor_point_t *out);

/* Breakdown (pull-out) torque in motoring, N m, and its slip (may be NULL),
 * exact from the Thevenin form. */
double motor_breakdown_torque(const motor_params_t *m, double *slip);

/* Targets of the single-cage fit. Free: R2', the stator leakage (the rotor
 * leakage follows by leakage_ratio) and M. Fixed: U, f0, p, R1. */
typedef struct {
    double U, f0; /* as in motor_params_t */
    int p;
    double torque_rated;    /* N m */
    double speed_rated;     /* rpm */
    double breakdown_ratio; /* breakdown torque / rated torque */
    double power_factor;    /* cos phi at the rated point */
    double R1;              /* fixed stator resistance, ohm */
    double leakage_ratio;   /* fixed rotor / stator leakage inductance */
} motor_fit_target_t;

typedef struct {
    int iterations;          /* Newton iterations */
    double max_rel_error;    /* largest relative miss of the three targets */
    motor_point_t rated;     /* at the rated slip */
    motor_point_t start;     /* at standstill */
    double torque_breakdown; /* N m */
    double slip_breakdown;
} motor_fit_report_t;

/* The reference drive's targets: the catalogue 22 kW 4-pole motor of
 * DESIGN.md at the paper's rated point (143 N m, 1465 rpm, 50 Hz, p = 2,
 * 400 V delta), breakdown 2.8 x, cos phi 0.90, R1 = 0.60 ohm, leakage ratio 1.5. */
void motor_fit_target_reference(motor_fit_target_t *t);

/* Fits the circuit to *t by Newton's method (three equations, three
 * unknowns). Writes *out and, if rep is not NULL, *rep. Returns 0,
 * TD_EINVAL for targets out of range, TD_ENOCONV if it does not converge
 * (then *out is untouched). */
int motor_fit(const motor_fit_target_t *t, motor_params_t *out, motor_fit_report_t *rep);

/* The reference motor: motor_fit on motor_fit_target_reference, stored as
 * literals (tests/unit/test_motor.c refits and compares). */
void motor_reference(motor_params_t *out);

/* ---- The paper's own form, for checking (slow: a 4x4 solve per call) ----
 * Eq. (6) in the original currents i = [i_s_alpha, i_s_beta, i_r_alpha,
 * i_r_beta], the rotor currents in the rotor's own alpha-beta frame:
 *   L(theta) di/dt = u - (R + omega dL/dtheta) i.
 * MOTOR_PARK_CORRECTED uses dL/dtheta exactly (p in every motional term);
 * MOTOR_PARK_AS_PRINTED drops p from the second row's motional terms as the
 * printed matrix does. Returns 0, or TD_EINVAL if L(theta) is singular. */
typedef enum { MOTOR_PARK_CORRECTED = 0, MOTOR_PARK_AS_PRINTED = 1 } motor_park_form_t;

int motor_park_derivs(const motor_params_t *m, motor_park_form_t form, double t, double theta_mech,
                      double omega_mech, const double i[4], double didt[4]);

/* Eq. (7) as printed, N m, on the original currents. */
double motor_park_torque(const motor_params_t *m, double theta_mech, const double i[4]);

/* The stator-frame flux state of the original currents at rotor angle
 * theta_mech (rad): rotates the rotor current by p theta, then psi = L i. */
void motor_state_from_park(const motor_params_t *m, double theta_mech, const double i[4],
                           double x[4]);

#endif
