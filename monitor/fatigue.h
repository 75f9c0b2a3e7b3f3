/* Fatigue consumed at the shaft sections of a plant (docs/fatigue.md): the
 * torque of a torque-meter channel -> the section's equivalent stress ->
 * rainflow cycles (monitor/rainflow.h) -> Goodman's mean-stress correction ->
 * cycles to failure on the material's S-N curve -> Palmgren-Miner damage.
 *
 * Conventions (Shigley, Mechanical Engineering Design, 10th ed., 6-14:
 * combined loading through the von Mises stress, with load factor k_c = 1):
 *   tau     = 16 T d_o / (pi (d_o^4 - d_i^4))    nominal shear stress at the surface
 *   sigma   = sqrt(3) Kt tau                      equivalent stress, signed like T
 *   S_a     = range / 2,  S_m = |mean|            of a rainflow cycle of sigma
 *   S_ar    = S_a / (1 - S_m / S_u)               Goodman; infinite for S_m >= S_u
 *   N       = (S_ar / sigma_f)^(1/b) / 2          Basquin, sigma_a = sigma_f (2N)^b, N >= 1/2
 *   below S_e (N_e = N(S_e)): haibach N = N_e (S_e / S_ar)^(2k - 1), k = -1/b;
 *             cutoff: no damage; basquin: the line continued
 *   D       = sum count / N                       Palmgren-Miner, count 1 or 0.5
 * The functions are pure; a fatigue_t has one owner (no locking), allocates
 * in fatigue_create only, and costs O(1) per sample (a pow() per cycle). */
#ifndef TORSION_FATIGUE_H
#define TORSION_FATIGUE_H

#include <stddef.h>

#include "model/plant.h"

/* Nominal shear stress at the surface of a round section, Pa: torque T (N m),
 * outer and inner diameter d_o > d_i >= 0 (m). */
double fatigue_shear_stress(double torque_Nm, double d_o, double d_i);

/* Equivalent (von Mises) stress at section s under torque T: sqrt(3) Kt tau, Pa,
 * signed like T. */
double fatigue_section_stress(const plant_section_t *s, double torque_Nm);

/* Goodman's fully reversed equivalent amplitude of a cycle with amplitude S_a
 * (>= 0) and mean S_m (its magnitude is used), Pa; INFINITY when |S_m| >= S_u. */
double fatigue_goodman(const plant_material_t *m, double S_a, double S_m);

/* Cycles to failure at the fully reversed amplitude S_ar (Pa) on m's S-N
 * curve; INFINITY for S_ar <= 0 and, with a cutoff, below S_e. At least 0.5
 * (one reversal: S_ar >= sigma_f). */
double fatigue_life_cycles(const plant_material_t *m, double S_ar);

/* Miner damage of count (1 or 0.5) cycles of the given equivalent stress
 * range (>= 0) and mean, Pa: count / N(Goodman(range / 2, mean)). */
double fatigue_cycle_damage(const plant_material_t *m, double range, double mean, double count);

typedef struct {
    double gate_Pa;     /* rainflow hysteresis gate on the equivalent stress, Pa */
    size_t residue_cap; /* rainflow residue capacity, points (0: the default) */
} fatigue_config_t;

/* gate 1 MPa (far below any damaging range: docs/fatigue.md), default residue. */
void fatigue_config_default(fatigue_config_t *c);

/* One section's account since creation (or fatigue_reset). */
typedef struct {
    double cycles;         /* rainflow cycles counted (1 a full, 0.5 a half cycle) */
    double cycles_damaging;/* of them, cycles with S_ar >= S_e */
    double damage;         /* Miner sum D (1 = the section's life used up) */
    double max_range_Pa;   /* largest equivalent stress range counted */
    double max_amplitude_Pa; /* largest Goodman amplitude S_ar counted (INFINITY: a cycle
                              * with |S_m| >= S_u) */
    long samples;          /* torque samples counted (non-finite ones skipped) */
} fatigue_account_t;

typedef struct fatigue fatigue_t;

/* An account for each section of p (p->sections and p->materials are copied;
 * p is not retained). cfg NULL: the defaults. Returns NULL with the reason in
 * why[why_len] on a bad configuration or out of memory. */
fatigue_t *fatigue_create(const plant_t *p, const fatigue_config_t *cfg, char *why,
                          size_t why_len);
void fatigue_destroy(fatigue_t *f); /* NULL accepted */

int fatigue_n_sections(const fatigue_t *f);
/* Section i's description (borrowed, valid while f lives), or NULL. */
const plant_section_t *fatigue_section(const fatigue_t *f, int i);
const plant_material_t *fatigue_material(const fatigue_t *f, int i);

/* Feeds n torque samples of one channel (N m, in time order, continuing the
 * channel's earlier batches) to every section that sees that channel. The
 * result does not depend on how a record is cut into batches. No allocation. */
void fatigue_feed(fatigue_t *f, plant_torque_t channel, const double *torque_Nm, size_t n);

/* Section i's account as if the record ended now: the closed cycles plus the
 * rainflow residue counted as half cycles (ASTM E1049-85 5.4.4 step 6), which
 * is conservative while the record goes on. The state is unchanged.
 * Returns 0, or TD_EINVAL for a bad index. */
int fatigue_account(fatigue_t *f, int i, fatigue_account_t *out);

/* The same without the residue: what is settled for good (never decreases). */
int fatigue_account_closed(const fatigue_t *f, int i, fatigue_account_t *out);

/* Forgets every record and account (a new start-up; a damage offset kept
 * across restarts belongs to the caller). */
void fatigue_reset(fatigue_t *f);

#endif
