/* Calibration by Newton/secant iterations on the hybrid model's spectrum. */
#include "calibrate.h"

#include <lapacke.h>
#include <math.h>
#include <string.h>

#include "common/err.h"
#include "hybrid.h"

/* Frequencies of modes 1..n (rigid-body mode skipped) of p, Hz. */
static int spectrum(const plant_t *p, chain_housing_t housing, int first, int n, double *f)
{
    hybrid_t *h = hybrid_create(p, housing, NULL);
    if (!h)
        return TD_ENOMEM;
    /* widen the band until it holds modes 0..first+n-1 (no more roots than needed) */
    int rc = TD_ERANGE;
    for (double fmax = 200.0; fmax <= 1e5 && rc == TD_ERANGE; fmax *= 4.0) {
        int have = hybrid_count_below(h, 2.0 * M_PI * fmax);
        if (have < 0) {
            rc = have;
            break;
        }
        if (have < first + n)
            continue;
        modes_t m;
        rc = hybrid_eigen(h, fmax, &m);
        if (rc == 0) {
            for (int i = 0; i < n; i++)
                f[i] = m.freq_hz[first + i];
            modes_free(&m);
        }
    }
    hybrid_destroy(h);
    return rc;
}

/* Residual r_i = log(target_i / f_i) of the rigid-housing modes; returns its
 * max norm in *norm. */
static int coupling_residual(const plant_t *p, const calib_target_t *t, int n, double *r,
                             double *norm)
{
    double f[8];
    int rc = spectrum(p, CHAIN_HOUSING_RIGID, 1, n, f);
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
            if (n == 8)
                return TD_EINVAL;
            idx[n++] = i;
        }
    if (n != t->n_rigid)
        return TD_EINVAL;
    double r[8], rp[8], jac[64], step[8], k0[8], norm, np;
    int rc = coupling_residual(p, t, n, r, &norm);
    for (int it = 0; rc == 0 && it < 100; it++) {
        rep->iterations++;
        if (norm < 1e-13)
            return 0;
        for (int j = 0; j < n; j++) { /* d r_i / d log k_j, forward differences */
            double kj = p->elements[idx[j]].stiffness, dl = 1e-7;
            p->elements[idx[j]].stiffness = kj * exp(dl);
            rc = coupling_residual(p, t, n, rp, &np);
            p->elements[idx[j]].stiffness = kj;
            if (rc)
                return rc;
            for (int i = 0; i < n; i++)
                jac[i * n + j] = (rp[i] - r[i]) / dl;
        }
        lapack_int piv[8];
        for (int i = 0; i < n; i++)
            step[i] = -r[i];
        if (LAPACKE_dgesv(LAPACK_ROW_MAJOR, n, 1, jac, n, piv, step, 1) != 0)
            return TD_ENOCONV;
        for (int j = 0; j < n; j++)
            k0[j] = p->elements[idx[j]].stiffness;
        /* backtracking line search on the max-norm of the residual */
        double lam = 1.0;
        for (int ls = 0; ls < 30; ls++, lam *= 0.5) {
            for (int j = 0; j < n; j++)
                p->elements[idx[j]].stiffness = k0[j] * exp(lam * fmax(-2.0, fmin(2.0, step[j])));
            rc = coupling_residual(p, t, n, rp, &np);
            if (rc == 0 && np < norm)
                break;
        }
        if (rc == 0 && !(np < norm) && norm < 1e-10)
            return 0; /* at the floor of the frequencies' rounding */
        if (rc || !(np < norm))
            return rc ? rc : TD_ENOCONV;
        memcpy(r, rp, sizeof r);
        norm = np;
    }
    return rc ? rc : TD_ENOCONV;
}

static int solve_housing(plant_t *p, const calib_target_t *t, calib_report_t *rep)
{
    if (p->n_gears < 1 || t->housing_mode < 1)
        return TD_EINVAL;
    double *ir = &p->gears[0].housing_inertia;
    double x0 = log(*ir), f0, x1 = x0 + 0.05, f1;
    int rc = spectrum(p, CHAIN_HOUSING_ELASTIC, t->housing_mode, 1, &f0);
    if (rc)
        return rc;
    double g0 = log(f0 / t->f_housing);
    for (int it = 0; it < 60; it++) {
        *ir = exp(x1);
        rc = spectrum(p, CHAIN_HOUSING_ELASTIC, t->housing_mode, 1, &f1);
        if (rc)
            return rc;
        rep->iterations++;
        double g1 = log(f1 / t->f_housing);
        if (fabs(f1 / t->f_housing - 1.0) < 1e-12)
            return 0;
        if (g1 == g0)
            return TD_ENOCONV;
        double x2 = x1 - g1 * (x1 - x0) / (g1 - g0);
        if (x2 > x1 + 1.0)
            x2 = x1 + 1.0;
        if (x2 < x1 - 1.0)
            x2 = x1 - 1.0;
        x0 = x1, g0 = g1, x1 = x2;
    }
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
        if (!(it > 0))
            return TD_EINVAL;
        tool->inertia = it;
    }
    int rc;
    if (t->n_rigid > 0 && (rc = solve_couplings(p, t, rep)) != 0)
        return rc;
    if (t->f_housing > 0 && (rc = solve_housing(p, t, rep)) != 0)
        return rc;
    /* report what was achieved */
    double worst = 0.0, f[8];
    if (t->n_rigid > 0 && spectrum(p, CHAIN_HOUSING_RIGID, 1, t->n_rigid, f) == 0)
        for (int i = 0; i < t->n_rigid; i++)
            worst = fmax(worst, fabs(f[i] / t->f_rigid[i] - 1.0));
    if (t->f_housing > 0 && spectrum(p, CHAIN_HOUSING_ELASTIC, t->housing_mode, 1, f) == 0)
        worst = fmax(worst, fabs(f[0] / t->f_housing - 1.0));
    if (t->reduced_inertia > 0)
        worst = fmax(worst, fabs(plant_reduced_inertia(p) / t->reduced_inertia - 1.0));
    rep->max_rel_error = worst;
    return 0;
}
