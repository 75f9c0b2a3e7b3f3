/* Damping controllers of the MR actuators on the planetary-gear housing (paper
 * section 4): off, constant and the semi-active closed loop of eq. (9), behind
 * one interface that sees only what a rig can measure, with a safety layer that
 * falls back to a safe constant damping on bad measurements (docs/control.md).
 *
 * Semi-active law (eq. 9 and the paragraph after it). Eq. (9) asks that the
 * first mode's excitation be cancelled by the housing damping:
 *     Q1(t) - eps a_C1 C0(t) phi_R'(t) -> 0,
 * with Q1 approximated, as the paper proposes, by the measured housing reaction
 * torque M_h (the support's load cell, K0 phi_R + C0 phi_R'). Symbols:
 *     M_h     housing_torque_Nm of the measurement, N m
 *     phi_R'  housing_rate_rads of the measurement (housing angular velocity), rad/s
 *     eps     cfg.epsilon, the paper's correction coefficient, dimensionless
 *     a_C1    cfg.a_c1, first-mode modal weighting coefficient of the housing
 *             damping (a model constant supplied by the caller), dimensionless
 *     C0      rotational housing damping, N m s/rad; C0 = n c R^2 for n actuators
 *             of per-actuator damping c (N s/m) on an arm of radius R (m)
 *     C_base  n c_base R^2, the constant part of C0 (cfg.c_base_Nspm per actuator)
 *     C_var   the response-dependent part of C0 (this module's state)
 * Per tick, with dt = t - t_prev:
 *     C0*       = M_h / (eps a_C1 phi_R')                    (the damping that cancels Q1)
 *     C_var_raw = min(max(0, C0* - C_base), n c_var_max R^2)  if C0* > 0 and |phi_R'| > deadband,
 *               = 0                                           otherwise (a damper only dissipates)
 *     C_var    += (1 - exp(-dt / smoothing_s)) (C_var_raw - C_var)   (exact first-order lag,
 *                                                                     C_var_raw held over dt)
 *     c         = clip(c_base + C_var / (n R^2), c_min, c_max)       (the command, N s/m)
 * The command may step; the fluid's own lag is the plant's (model/sim.h), not
 * the controller's: the actual damping follows the command with that lag.
 *
 * Thread-safety: a ctl_t is used by one thread (the engine); calls on
 * different ctl_t are independent. No globals, no I/O, nothing allocated
 * after ctl_create(); the same inputs give bit-identical outputs. */
#ifndef TORSION_CTL_H
#define TORSION_CTL_H

#include <stdbool.h>
#include <stddef.h>

#include "model/plant.h"

#define CTL_REASON_MAX 96 /* bytes of a status reason, NUL included */

/* What a rig measures, one sample per control period. SI units as named. */
typedef struct {
    double t;                   /* s, time of the sample (any origin; must advance) */
    double age_s;               /* s, how old the sample is at this tick (0: measured now; a
                                 * rig's samples arrive with an age): above stale_s, or not a
                                 * number, the sample is stale */
    double housing_torque_Nm;   /* support load cell: reaction K0 phi_R + C0 phi_R' */
    double housing_angle_rad;   /* phi_R, housing angle against the foundation */
    double housing_rate_rads;   /* phi_R', housing angular velocity */
    double motor_speed_rpm;     /* motor rotor speed */
    double tool_speed_rpm;      /* working-tool speed */
    double shaft_in_torque_Nm;  /* input torque-meter */
    double shaft_out_torque_Nm; /* output torque-meter */
    double damping_Nspm;        /* actuator's actual per-actuator damping c */
} ctl_meas_t;

typedef enum {
    CTL_OFF = 0,         /* command c_min: fluid unenergised */
    CTL_CONSTANT = 1,    /* command constant_Nspm, clipped to [c_min, c_max] */
    CTL_SEMI_ACTIVE = 2, /* eq. (9) closed loop, see above */
} ctl_mode_t;

/* Plain data; ctl_config_default() fills every field, ctl_config_check() states
 * the accepted range of each. Damping per actuator in N s/m unless said. */
typedef struct {
    ctl_mode_t mode;
    double c_min, c_max;  /* actuator limits, N s/m */
    double constant_Nspm; /* CTL_CONSTANT's c, N s/m (clipped to the limits) */
    int actuators;        /* n, number of linear MR dampers */
    double arm_radius;    /* R, reaction-arm radius, m: C0 = n c R^2 */
    /* semi-active, eq. (9) */
    double epsilon;            /* eps, the paper's correction coefficient */
    double a_c1;               /* a_C1, first mode's modal weighting of the housing damping */
    double c_base_Nspm;        /* constant part of C0, per actuator, N s/m */
    double rate_deadband_rads; /* |phi_R'| at or below which C_var_raw = 0, rad/s */
    double smoothing_s;        /* time constant of C_var's first-order smoothing, s (0: none) */
    double c_var_max_Nspm;     /* cap of the variable part, per actuator, N s/m */
    /* safety */
    double fallback_Nspm; /* safe constant damping on bad measurements (clipped), N s/m */
    double period_s;      /* interval between ctl_update() calls, s: ages a sample
                           * whose t does not advance */
    double stale_s;       /* age_s above this, t frozen (repeats x period_s) or a gap in t
                           * longer than this, or t going backwards: stale, s */
    double torque_max_Nm; /* |housing_torque_Nm| limit, N m */
    double angle_max_rad; /* |housing_angle_rad| limit, rad */
    double speed_max_rpm; /* |motor_speed_rpm| and |tool_speed_rpm| limit, rpm */
    double recover_s;     /* good measurements needed (in t) before leaving fallback, s */
} ctl_config_t;

/* What the controller did last tick. */
typedef struct {
    ctl_mode_t mode;
    bool fallback; /* the command is fallback_Nspm (semi-active with bad measurements) */
    bool meas_ok;  /* the last measurement passed every check (any mode) */
    char reason[CTL_REASON_MAX]; /* the most recent bad measurement, field and rule, e.g.
                                  * "t: stale for 0.08 s"; kept after recovery; "" if none */
    unsigned long fallbacks;     /* times the command switched to the fallback */
    unsigned long bad_samples;   /* measurements that failed a check (any mode) */
    unsigned long ticks;         /* ctl_update() calls */
    double command_Nspm;         /* last command c, N s/m per actuator */
    double c_var_Nspm;           /* last smoothed variable part C_var / (n R^2), N s/m */
    double C_var_Nmsrad;         /* the same as rotational damping C_var, N m s/rad */
    double C0_Nmsrad;            /* n R^2 times the last command, N m s/rad */
} ctl_status_t;

typedef struct ctl ctl_t;

/* Fills *cfg for gear g (not retained; must not be NULL): c_min, c_max,
 * actuators and arm_radius from g; mode CTL_OFF; constant_Nspm and
 * c_base_Nspm the gear's damping if it is above c_min, else the paper's
 * optimum 1125 N s/m, clipped to the limits; epsilon 1; a_c1 1;
 * rate_deadband 1e-3 rad/s; smoothing 5e-3 s; c_var_max c_max; fallback
 * c_base if above c_min, else the midpoint of the limits; period 1e-3 s;
 * stale 0.05 s; torque 1e5 N m; angle 0.5 rad; speed 3000 rpm; recover 0.1 s. */
void ctl_config_default(ctl_config_t *cfg, const plant_gear_t *g);

/* Checks every field of *cfg. Returns 0, or TD_EINVAL with the first bad
 * field and its rule in why[why_len] (if why is not NULL), e.g.
 * "epsilon: must be in (0, 100], got -1". */
int ctl_config_check(const ctl_config_t *cfg, char *why, size_t why_len);

/* Creates a controller with a copy of *cfg (not retained). Returns NULL with
 * the reason in why[why_len] on a bad config or allocation failure. The
 * caller owns the result and frees it with ctl_destroy(). */
ctl_t *ctl_create(const ctl_config_t *cfg, char *why, size_t why_len);

/* Frees c; accepts NULL. */
void ctl_destroy(ctl_t *c);

/* One control tick: checks *m (not retained; NULL counts as a bad sample),
 * updates the state and returns the per-actuator damping command, N s/m,
 * always finite and in [c_min, c_max]. Allocates nothing, no I/O. */
double ctl_update(ctl_t *c, const ctl_meas_t *m);

/* Copies the status of the last tick into *st. */
void ctl_status(const ctl_t *c, ctl_status_t *st);

/* Copies the current config into *cfg. */
void ctl_get_config(const ctl_t *c, ctl_config_t *cfg);

/* Replaces the config between ticks (the caller sees old-then-new, never a
 * mix). *cfg is checked first: on error returns TD_EINVAL with the reason in
 * why[why_len] and the old config stays. A change of mode restarts the
 * smoothing state from 0; a lower cap clamps it. The measurement-health and
 * fallback state carry over. Returns 0 on success. */
int ctl_set_config(ctl_t *c, const ctl_config_t *cfg, char *why, size_t why_len);

/* "off", "constant", "semi-active"; "unknown" for other values. */
const char *ctl_mode_name(ctl_mode_t mode);

/* Parses one of the names above into *mode. Returns 0 or TD_EINVAL. */
int ctl_mode_parse(const char *name, ctl_mode_t *mode);

#endif
