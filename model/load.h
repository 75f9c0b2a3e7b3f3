/* Retarding torque of the pulverizer's working tool (paper eq. 8):
 *   M_r = (M_tool / Omega_n) Omega_r (1 + a s(theta_r)),  clipped at 0,
 * with s = sgn(sin(k theta_r)) (square) or a seeded random step level in
 * [-1, 1] held over each half-period pi/k of tool angle (stochastic: the
 * paper's announced next step). M_tool = M_n / ratio is the rated torque
 * reduced to the tool (M_n is given at the motor shaft); Omega_n is the
 * tool's nominal speed. Stateless: the same (theta_r, Omega_r) always gives
 * the same torque, so a run is reproducible from its seed. */
#ifndef TORSION_LOAD_H
#define TORSION_LOAD_H

#include <stdint.h>

typedef enum { LOAD_SQUARE = 0, LOAD_STOCHASTIC = 1 } load_kind_t;

typedef struct {
    load_kind_t kind;
    double k;          /* frequency parameter: the level changes every pi/k of tool angle (1, 0.425) */
    double a;          /* step amplitude ratio (1 in the paper) */
    double Mn;         /* rated torque at the motor shaft, N m (143) */
    double speed_n;    /* nominal motor speed, rpm (1465) */
    uint64_t seed;     /* stochastic sequence */
} load_t;

/* The paper's defaults: square, k = 1, a = 1, M_n = 143 N m, 1465 rpm. */
void load_default(load_t *l);

/* Checks ranges (k > 0, a >= 0, Mn > 0, speed_n > 0); 0 or TD_EINVAL. */
int load_check(const load_t *l);

/* Level multiplier s(theta_r) in [-1, 1]. */
double load_level(const load_t *l, double theta_r);

/* Retarding torque on the tool, N m, for tool angle theta_r (rad) and speed
 * omega_r (rad/s); ratio = tool speed / motor speed in rigid motion (1/kappa). */
double load_torque(const load_t *l, double ratio, double theta_r, double omega_r);

#endif
