/* Electromechanical simulation of the drive (paper sections 2-4): the
 * mechanical model (FEM eq. 5, or the hybrid model's coupled modal
 * equations 4) integrated by Newmark, the induction motor (eqs. 6-7)
 * integrated by RK4 over each step, the retarding torque (eq. 8) on the
 * tool, and the MR actuators' first-order lag on the housing.
 *
 * Coupling: staggered step-by-step extrapolation, as in the paper. Over a
 * step t_n -> t_n+1 the electromagnetic torque is extrapolated linearly from
 * the last two steps and the retarding torque is evaluated at the tool state
 * predicted by a Taylor step (angle, speed, acceleration at t_n); the
 * mechanics take one Newmark step; the motor fluxes are integrated by RK4
 * with the rotor speed interpolated between the old and the new value; the
 * new electromagnetic torque then enters the next step.
 *
 * Both models are reduced to the same plain data: M q'' + (C + C0 b b^T) q'
 * + K q = T_el f_m - M_r f_l, with output rows for the measured channels. */
#ifndef TORSION_SIM_H
#define TORSION_SIM_H

#include <stdbool.h>

#include "chain.h"
#include "load.h"

typedef enum { SIM_HYBRID = 0, SIM_FEM = 1 } sim_model_t;

typedef struct {
    sim_model_t model;
    chain_housing_t housing; /* support override (CHAIN_HOUSING_PLANT: plant's) */
    double dt;               /* fixed step, s */
    double mode_fmax;        /* hybrid: modes up to this frequency, Hz */
    double mesh_size;        /* FEM element length, m (<= 0: plant's) */
    load_t load;             /* retarding torque (eq. 8) */
    bool motor_on;           /* false: motor disconnected (no electromagnetic torque) */
    bool load_on;            /* false: no retarding torque */
    bool voigt_on;           /* false: material damping off (energy tests) */
    bool track_energy;       /* accumulate work and dissipation (costs a dense product) */
    bool no_static_correction; /* hybrid: leave out the static correction of the shaft
                                * torques (a diagnostic: shows the truncation error) */
} sim_config_t;

/* Defaults: hybrid, plant's housing, dt = 5e-4 s (docs/simulation.md convergence
 * study), modes up to 1000 Hz, paper load (k = 1, a = 1), everything on. */
void sim_config_default(sim_config_t *c);

/* One output sample (DESIGN.md channels), SI units as named. */
typedef struct {
    double t;                   /* s since switch-on */
    double motor_speed_rpm;     /* mean speed of the motor-rotor elements */
    double tool_speed_rpm;
    double drive_speed_rpm;     /* rigid-body (momentum-weighted) speed reduced to the motor
                                 * shaft: the drive's speed without its vibration */
    double motor_torque_Nm;     /* electromagnetic torque (7) */
    double load_torque_Nm;      /* retarding torque (8) on the tool */
    double shaft_in_torque_Nm;  /* internal torque -G J_E (1 + tau d/dt) dtheta/dx at the
                                 * middle of the input torque-meter; > 0 when transmitting
                                 * power from motor to tool */
    double shaft_out_torque_Nm; /* the same at the output torque-meter */
    double housing_angle_rad;   /* phi_R (gear 0) */
    double housing_rate_rads;   /* d phi_R / dt */
    double housing_torque_Nm;   /* support reaction K0 phi_R + C0 phi_R' (load cell) */
    double damping_Nspm;        /* actual per-actuator damping c */
    double stator_current_A;    /* RMS winding current */
} sim_frame_t;

typedef struct {
    double kinetic, potential;  /* mechanical energy stored, J */
    double magnetic;            /* motor field energy, J */
    double work_motor;          /* work of the electromagnetic torque on the shafts, J */
    double work_load;           /* work of the retarding torque (negative: absorbed), J */
    double dissipated;          /* Voigt plus housing damping, J */
} sim_energy_t;

typedef struct sim sim_t;

/* Builds a simulation of plant p (copied) at standstill, motor switched on at
 * t = 0. The plant needs a motor (has_motor) if cfg->motor_on. Returns NULL
 * with a reason in why[why_len] on bad input or allocation failure. */
sim_t *sim_create(const plant_t *p, const sim_config_t *cfg, char *why, size_t why_len);
void sim_destroy(sim_t *s);

/* Advances one step dt with the commanded per-actuator damping c_cmd (N s/m;
 * clipped to [c_min, c_max] of gear 0). Allocates nothing, no I/O. Returns
 * 0, or TD_ERANGE (state no longer finite: the last good state is kept). */
int sim_step(sim_t *s, double c_cmd);

void sim_frame(const sim_t *s, sim_frame_t *f);
/* Energies and the work/dissipation accumulated since creation (the latter
 * only with track_energy). Uses the simulator's scratch space: not
 * concurrently with sim_step. */
void sim_energy(const sim_t *s, sim_energy_t *e);

/* Changes the retarding torque's parameters for the following steps (the
 * drive keeps running). Returns 0 or TD_EINVAL (load_check). */
int sim_set_load(sim_t *s, const load_t *l);

/* Mechanical coordinates (FEM: reduced nodal angles; hybrid: modal). */
int sim_n_dof(const sim_t *s);
/* Replaces the mechanical state (q, q'; n = sim_n_dof) and recomputes the
 * acceleration; for tests and restarts. Returns 0 or TD_ELAPACK. */
int sim_set_state(sim_t *s, const double *q, const double *v);
/* Copies the mechanical state (n = sim_n_dof doubles each). */
void sim_get_state(const sim_t *s, double *q, double *v);
/* Rigid-body state: every section at angle 0 and motor speed rpm. */
int sim_set_speed(sim_t *s, double motor_rpm);

/* The mechanical system as plain data (borrowed; valid while s lives):
 * M q'' + (C + c0 b b^T) q' + K q = T_el fm - M_r fl, dense n x n row-major;
 * b is NULL for a rigid housing. c0 is the current C0 = n c R^2. */
typedef struct {
    int n;
    const double *M, *C, *K, *b, *fm, *fl;
    const double *r_in, *r_out; /* shaft torque rows (torque = r.q + tau r.v) */
    double c0;                  /* N m s/rad */
} sim_system_t;
void sim_system(const sim_t *s, sim_system_t *sys);

/* Speed ratio tool / motor in rigid motion (1 / kappa). */
double sim_tool_ratio(const sim_t *s);
long sim_steps(const sim_t *s);

#endif
