/* Calibration of a drive train to target natural frequencies and reduced
 * inertia (how plants/pulverizer.json is made reproducible):
 *  1. the tool body's inertia from the total inertia reduced to the motor
 *     shaft (linear in it);
 *  2. the coupling stiffnesses, in axial order, from the first elastic
 *     rigid-housing frequencies (Newton in log space, hybrid model);
 *  3. gear 0's housing inertia from the frequency of one elastic-housing mode
 *     (secant in log space).
 * Everything else in the plant is kept. */
#ifndef TORSION_CALIBRATE_H
#define TORSION_CALIBRATE_H

#include "plant.h"

typedef struct {
    double reduced_inertia;    /* kg m^2; <= 0: keep the tool inertia */
    double f_rigid[8];         /* Hz, rigid housing modes 1..n (0 is the rigid-body mode) */
    int n_rigid;               /* must equal the number of couplings; 0: keep them */
    double f_housing;          /* Hz; <= 0: keep the housing inertia */
    int housing_mode;          /* index of that mode in the elastic spectrum */
} calib_target_t;

typedef struct {
    int iterations;            /* Newton + secant iterations */
    double max_rel_error;      /* largest |achieved/target - 1| */
    char why[320];             /* why calib_solve failed ("" on success) */
} calib_report_t;

/* Adjusts *p in place to meet *t. Returns 0, or a code with the reason in
 * rep->why: TD_EINVAL (targets that do not fit the plant, e.g. n_rigid !=
 * number of couplings, or a tool inertia that would have to be negative),
 * TD_ERANGE (the hybrid model refuses the plant, hybrid_eigen_why's reason:
 * shafts too stiff for it), TD_ENOCONV, TD_ENOMEM. */
int calib_solve(plant_t *p, const calib_target_t *t, calib_report_t *rep);

#endif
