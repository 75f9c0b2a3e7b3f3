/* Calibration by Newton/secant iterations on the hybrid model's spectrum. */
#include "calibrate.h"

#include <lapacke.h>
#include <math.h>
#include <stdbool.h>
#include <string.h>

#include "common/err.h"
#include "hybrid.h"

/* Frequencies of modes first..first+n-1 of p, Hz. On failure rep->why says
 * why (the hybrid model's reason when it refuses the plant: TD_ERANGE). */
static int spectrum(const plant_t *p, chain_housing_t housing, int first, int n, double *f,
                    calib_report_t *rep)
{
    const char *w = NULL;
    hybrid_t *h = hybrid_create(p, housing, &w);
    if (!h) {
        td_why(rep->why, sizeof rep->why, "%s", w ? w : "out of memory");
        return w ? TD_EINVAL : TD_ENOMEM;
    }
    /* widen the band until it holds modes 0..first+n-1 (no more roots than needed),
     * and while the model refuses it: the count's rounding check eases as it widens */
    int rc = TD_ERANGE;
    double fmax = 200.0;
    bool refused = false; /* the model refused a band (rep->why says why) */
    for (; fmax <= 1e5 && rc == TD_ERANGE; fmax *= 4.0) {
        int have = hybrid_count_below(h, 2.0 * M_PI * fmax);
        if (have < 0) {
            td_why(rep->why, sizeof rep->why, "hybrid: counting the modes below %g Hz: %s", fmax,
                   td_strerror(have));
            rc = have;
            break;
        }
        if (have < first + n)
            continue;
        modes_t m;
        rep->why[0] = '\0';
        rc = hybrid_eigen_why(h, fmax, &m, rep->why, sizeof rep->why);
        if (rc == 0) {
            for (int i = 0; i < n; i++)
                f[i] = m.freq_hz[first + i];
            modes_free(&m);
        } else if (rc == TD_ERANGE)
            refused = true;
        else if (!rep->why[0])
            td_why(rep->why, sizeof rep->why, "hybrid eigen analysis below %g Hz: %s", fmax,
                   td_strerror(rc));
    }
    if (rc == TD_ERANGE && !refused)
        td_why(rep->why, sizeof rep->why, "the plant has fewer than %d modes below %g Hz", first + n,
               fmax / 4.0);
    hybrid_destroy(h);
    return rc;
}

/* Residual r_i = log(target_i / f_i) of the rigid-housing modes; returns its
 * max norm in *norm. */
static int coupling_residual(const plant_t *p, const calib_target_t *t, int n, double *r,
                             double *norm, calib_report_t *rep)
{
    double f[8];
    int rc = spectrum(p, CHAIN_HOUSING_RIGID, 1, n, f, rep);
    if (rc)
        return rc;
    *norm = 0.0;
    for (int i = 0; i < n; i++) {
        r[i] = log(t->f_rigid[i] / f[i]);
        *norm = fmax(*norm, fabs(r[i]));
    }
    return 0;
}

static int solve_couplings(plant_t *p, const calib_target_t *t, calib_report_t *rep)
{
    int idx[8], n = 0;
    for (int i = 0; i < p->n_elements; i++)
        if (p->elements[i].kind == PLANT_COUPLING) {
            if (n == 8) {
                td_why(rep->why, sizeof rep->why, "the plant has more than 8 couplings");
                return TD_EINVAL;
            }
            idx[n++] = i;
        }
    if (n != t->n_rigid) {
        td_why(rep->why, sizeof rep->why,
               "%d rigid-housing frequencies for the plant's %d couplings (one each)", t->n_rigid,
               n);
        return TD_EINVAL;
    }
    double r[8], rp[8], jac[64], step[8], k0[8], norm, np;
    int rc = coupling_residual(p, t, n, r, &norm, rep);
    for (int it = 0; rc == 0 && it < 100; it++) {
        rep->iterations++;
        if (norm < 1e-13)
            return 0;
        for (int j = 0; j < n; j++) { /* d r_i / d log k_j, forward differences */
            double kj = p->elements[idx[j]].stiffness, dl = 1e-7;
            p->elements[idx[j]].stiffness = kj * exp(dl);
            rc = coupling_residual(p, t, n, rp, &np, rep);
            p->elements[idx[j]].stiffness = kj;
            if (rc)
                return rc;
            for (int i = 0; i < n; i++)
                jac[i * n + j] = (rp[i] - r[i]) / dl;
        }
        lapack_int piv[8];
        for (int i = 0; i < n; i++)
            step[i] = -r[i];
        if (LAPACKE_dgesv(LAPACK_ROW_MAJOR, n, 1, jac, n, piv, step, 1) != 0) {
            td_why(rep->why, sizeof rep->why,
                   "couplings: the frequencies do not depend on the stiffnesses independently "
                   "(singular Jacobian)");
            return TD_ENOCONV;
        }
        for (int j = 0; j < n; j++)
            k0[j] = p->elements[idx[j]].stiffness;
        /* backtracking line search on the max-norm of the residual */
        double lam = 1.0;
        for (int ls = 0; ls < 30; ls++, lam *= 0.5) {
            for (int j = 0; j < n; j++)
                p->elements[idx[j]].stiffness = k0[j] * exp(lam * fmax(-2.0, fmin(2.0, step[j])));
            rc = coupling_residual(p, t, n, rp, &np, rep);
            if (rc == 0 && np < norm)
                break;
        }
        if (rc == 0 && !(np < norm) && norm < 1e-10)
            return 0; /* at the floor of the frequencies' rounding */
        if (rc || !(np < norm))
            break;
        memcpy(r, rp, sizeof r);
        norm = np;
    }
    if (!rc) {
        td_why(rep->why, sizeof rep->why,
               "couplings: the frequencies cannot be met (relative error %.1e after %d "
               "iterations)",
               norm, rep->iterations);
        rc = TD_ENOCONV;
    }
    return rc;
}

static int solve_housing(plant_t *p, const calib_target_t *t, calib_report_t *rep)
{
    if (p->n_gears < 1 || t->housing_mode < 1) {
        td_why(rep->why, sizeof rep->why,
               p->n_gears < 1 ? "housing: the plant has no gear stage"
                              : "housing: the mode must be an elastic one (index >= 1)");
        return TD_EINVAL;
    }
    double *ir = &p->gears[0].housing_inertia;
    double x0 = log(*ir), f0, x1 = x0 + 0.05, f1;
    int rc = spectrum(p, CHAIN_HOUSING_ELASTIC, t->housing_mode, 1, &f0, rep);
    if (rc)
        return rc;
    double g0 = log(f0 / t->f_housing);
    for (int it = 0; it < 60; it++) {
        *ir = exp(x1);
        rc = spectrum(p, CHAIN_HOUSING_ELASTIC, t->housing_mode, 1, &f1, rep);
        if (rc)
            return rc;
        rep->iterations++;
        double g1 = log(f1 / t->f_housing);
        if (fabs(f1 / t->f_housing - 1.0) < 1e-12)
            return 0;
        if (g1 == g0)
            break;
        double x2 = x1 - g1 * (x1 - x0) / (g1 - g0);
        if (x2 > x1 + 1.0)
            x2 = x1 + 1.0;
        if (x2 < x1 - 1.0)
            x2 = x1 - 1.0;
        x0 = x1, g0 = g1, x1 = x2;
    }
    td_why(rep->why, sizeof rep->why,
           "housing: mode %d cannot be brought to %g Hz by the housing inertia", t->housing_mode,
           t->f_housing);
    return TD_ENOCONV;
}

int calib_solve(plant_t *p, const calib_target_t *t, calib_report_t *rep)
{
    calib_report_t dummy;
    if (!rep)
        rep = &dummy;
    memset(rep, 0, sizeof *rep);
    if (t->reduced_inertia > 0) {
        plant_body_t *tool = &p->bodies[p->tool];
        double ratio = plant_speed_ratio(p, tool->at);
        double rest = plant_reduced_inertia(p) - tool->inertia * ratio * ratio;
        double it = (t->reduced_inertia - rest) / (ratio * ratio);
        if (!(it > 0)) {
            td_why(rep->why, sizeof rep->why,
                   "inertia: %g kg m^2 is less than the plant's without its tool (%g kg m^2)",
                   t->reduced_inertia, rest);
            return TD_EINVAL;
        }
        tool->inertia = it;
    }
    int rc;
    if (t->n_rigid > 0 && (rc = solve_couplings(p, t, rep)) != 0)
        return rc;
    if (t->f_housing > 0 && (rc = solve_housing(p, t, rep)) != 0)
        return rc;
    /* report what was achieved */
    double worst = 0.0, f[8];
    if (t->n_rigid > 0 && spectrum(p, CHAIN_HOUSING_RIGID, 1, t->n_rigid, f, rep) == 0)
        for (int i = 0; i < t->n_rigid; i++)
            worst = fmax(worst, fabs(f[i] / t->f_rigid[i] - 1.0));
    if (t->f_housing > 0 && spectrum(p, CHAIN_HOUSING_ELASTIC, t->housing_mode, 1, f, rep) == 0)
        worst = fmax(worst, fabs(f[0] / t->f_housing - 1.0));
    if (t->reduced_inertia > 0)
        worst = fmax(worst, fabs(plant_reduced_inertia(p) / t->reduced_inertia - 1.0));
    rep->max_rel_error = worst;
    rep->why[0] = '\0'; /* a failed trial step of a line search may have left a reason */
    return 0;
}
