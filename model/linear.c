/* Linearised electromechanical modes at the operating point: the mechanics in
 * modal coordinates (the hybrid model's modes, or the FEM's from fem_eigen),
 * the motor fluxes in the synchronous frame, one dense eigenproblem, and a
 * check of every reported eigenpair. */
#include "linear.h"

#include <lapacke.h>
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
#include "fem.h"
#include "hybrid.h"
#include "motor.h"

/* Motor flux derivatives in the frame turning at the supply frequency, where
 * the supply is the constant vector (sqrt(3/2) U, 0): the stationary-frame
 * equations rotated (they commute with rotations) minus the frame's motion. */
static void motor_sync(const motor_params_t *m, const double x[4], double w_mech, double f[4])
{
    const double u[2] = {sqrt(1.5) * m->U, 0.0}, ws = 2.0 * M_PI * m->f0;
    motor_derivs_u(m, u, x, w_mech, f);
    f[0] += ws * x[1];
    f[1] -= ws * x[0];
    f[2] += ws * x[3];
    f[3] -= ws * x[2];
}

/* Steady fluxes at speed w (the sync-frame equations are affine in x). */
static int motor_steady(const motor_params_t *m, double w, double x[4])
{
    double f0[4], J[16], e[4] = {0};
    motor_sync(m, e, w, f0);
    for (int j = 0; j < 4; j++) {
        double fj[4];
        e[j] = 1.0;
        motor_sync(m, e, w, fj);
        e[j] = 0.0;
        for (int i = 0; i < 4; i++)
            J[i * 4 + j] = fj[i] - f0[i];
    }
    lapack_int piv[4];
    for (int i = 0; i < 4; i++)
        x[i] = -f0[i];
    return LAPACKE_dgesv(LAPACK_ROW_MAJOR, 4, 1, J, 4, piv, x, 1) == 0 ? 0 : TD_ELAPACK;
}

/* By frequency; real eigenvalues (0 Hz) slowest first. */
static int cmp_mode(const void *a, const void *b)
{
    const lin_mode_t *x = a, *y = b;
    if (x->freq_hz != y->freq_hz)
        return (x->freq_hz > y->freq_hz) - (x->freq_hz < y->freq_hz);
    return (x->re < y->re) - (x->re > y->re);
}

static double dot(const double *a, const double *b, int n)
{
    double s = 0.0;
    for (int i = 0; i < n; i++)
        s += a[i] * b[i];
    return s;
}

/* The mechanics in modal coordinates eta, mode 0 the rigid body (k[0] = 0):
 * m_i eta_i'' + sum_j d_ij eta_j' + k_i eta_i = T_el fm_i - M_r fl_i. */
typedef struct {
    int n;
    double *m, *k;   /* modal mass, kg m^2; modal stiffness m w^2, N m/rad */
    double *d;       /* n x n: Voigt + C0 b b^T + c_L fl fl^T, N m s/rad */
    double *fm, *fl; /* mean rotor angle and tool angle of each mode */
    double *b;       /* housing angle of each mode (NULL: rigid housing) */
} lin_mech_t;

static void mech_free(lin_mech_t *mc)
{
    free(mc->m), free(mc->k), free(mc->d), free(mc->fm), free(mc->fl), free(mc->b);
    memset(mc, 0, sizeof *mc);
}

static int mech_alloc(lin_mech_t *mc, int n, bool housing)
{
    memset(mc, 0, sizeof *mc);
    mc->n = n;
    mc->m = calloc((size_t)n, sizeof *mc->m);
    mc->k = calloc((size_t)n, sizeof *mc->k);
    mc->d = calloc((size_t)n * n, sizeof *mc->d);
    mc->fm = calloc((size_t)n, sizeof *mc->fm);
    mc->fl = calloc((size_t)n, sizeof *mc->fl);
    mc->b = housing ? calloc((size_t)n, sizeof *mc->b) : NULL;
    if (!mc->m || !mc->k || !mc->d || !mc->fm || !mc->fl || (housing && !mc->b)) {
        mech_free(mc);
        return TD_ENOMEM;
    }
    return 0;
}

/* The hybrid simulation's system is modal already (sim.h): copy it and add
 * the housing and load damping to the Voigt part. */
static int mech_from_hybrid(const sim_system_t *sys, double c_load, lin_mech_t *mc)
{
    const int n = sys->n;
    int rc = mech_alloc(mc, n, sys->b != NULL);
    if (rc)
        return rc;
    for (int i = 0; i < n; i++) {
        mc->m[i] = sys->M[(size_t)i * n + i];
        mc->k[i] = sys->K[(size_t)i * n + i];
        mc->fm[i] = sys->fm[i];
        mc->fl[i] = sys->fl[i];
        if (sys->b)
            mc->b[i] = sys->b[i];
        for (int j = 0; j < n; j++)
            mc->d[(size_t)i * n + j] = sys->C[(size_t)i * n + j] +
                                       (sys->b ? sys->c0 * sys->b[i] * sys->b[j] : 0.0) +
                                       c_load * sys->fl[i] * sys->fl[j];
    }
    return 0;
}

/* Reduced nodal coordinates of a mode from its full amplitudes (every full
 * node but the suns carries one reduced coordinate with coefficient 1). */
static void red_of_full(const chain_t *ch, const double *u_full, double *u_red)
{
    for (int i = 0; i < ch->n_full; i++) {
        const chain_node_t *nd = &ch->nodes[i];
        bool sun = nd->gear >= 0 && ch->sun_full[nd->gear] == i;
        if (!sun && nd->red[0] >= 0)
            u_red[nd->red[0]] = u_full[i];
    }
}

/* The FEM's nodal system (sys, from the same plant and mesh) projected on its
 * modes up to fbasis_hz from fem_eigen (checked there, pair by pair). The
 * Voigt damping is summed member by member from the modal twists, not as
 * Phi^T C Phi: with stiff shafts C's entries are huge and that product would
 * cancel them in rounding. */
static int mech_from_fem(const plant_t *q, const sim_config_t *sc, const sim_system_t *sys,
                         double c_load, double fbasis_hz, lin_mech_t *mc, char *why, size_t why_len)
{
    const char *w = NULL;
    fem_t *f = fem_create(q, sc->housing, sc->mesh_size, &w);
    if (!f) {
        td_why(why, why_len, "%s", w ? w : "out of memory");
        return w ? TD_EINVAL : TD_ENOMEM;
    }
    const chain_t *ch = fem_chain(f);
    const int nr = fem_n_dof(f);
    modes_t md;
    char fw[320] = "";
    int rc = fem_eigen(f, fbasis_hz, &md, fw, sizeof fw);
    if (rc) {
        td_why(why, why_len, "linearisation: the FEM modes up to %g Hz are refused: %s", fbasis_hz,
               fw[0] ? fw : td_strerror(rc));
        goto out_fem;
    }
    rc = TD_ERANGE;
    if (md.n_modes > LIN_BASIS_MAX_MODES) {
        td_why(why, why_len,
               "linearisation: the FEM has %d modes up to the basis frequency %g Hz, more than %d: "
               "lower fmax",
               md.n_modes, fbasis_hz, LIN_BASIS_MAX_MODES);
        goto out_modes;
    }
    rc = TD_ELAPACK;
    if (nr != sys->n || md.n_modes < 1 || md.freq_hz[0] != 0.0) {
        td_why(why, why_len, "linearisation: the FEM's modes do not match the simulated system");
        goto out_modes;
    }
    const int n = md.n_modes;
    double *ur = calloc((size_t)n * nr, sizeof *ur);
    if (!ur || (rc = mech_alloc(mc, n, sys->b != NULL))) {
        free(ur);
        rc = TD_ENOMEM;
        goto out_modes;
    }
    for (int i = 0; i < n; i++) {
        const double *uf = md.u_full + (size_t)i * md.n_full;
        red_of_full(ch, uf, ur + (size_t)i * nr);
        double w2 = 4.0 * M_PI * M_PI * md.freq_hz[i] * md.freq_hz[i];
        mc->m[i] = md.modal_mass[i];
        mc->k[i] = md.modal_mass[i] * w2;
        mc->fm[i] = dot(sys->fm, ur + (size_t)i * nr, nr);
        mc->fl[i] = dot(sys->fl, ur + (size_t)i * nr, nr);
        if (sys->b)
            mc->b[i] = dot(sys->b, ur + (size_t)i * nr, nr);
    }
    for (int i = 0; i < n; i++)
        for (int j = 0; j <= i; j++) {
            double v = 0.0;
            if (sc->voigt_on) /* C = sum tau_e K_e (fem.h) */
                for (int e = 0; e < ch->n_members; e++) {
                    const chain_member_t *mb = &ch->members[e];
                    const double *ui = md.u_full + (size_t)i * md.n_full,
                                 *uj = md.u_full + (size_t)j * md.n_full;
                    double ke = mb->spring ? mb->k : mb->gj / mb->len;
                    v += mb->tau * ke * (ui[mb->b] - ui[mb->a]) * (uj[mb->b] - uj[mb->a]);
                }
            if (sys->b)
                v += sys->c0 * mc->b[i] * mc->b[j];
            v += c_load * mc->fl[i] * mc->fl[j];
            mc->d[(size_t)i * n + j] = mc->d[(size_t)j * n + i] = v;
        }
    free(ur);
    rc = 0;
out_modes:
    modes_free(&md);
out_fem:
    fem_destroy(f);
    return rc;
}

/* The motor linearised at the operating point (speed w0, fluxes x0). */
typedef struct {
    double Jx[16]; /* d f / d x, 1/s */
    double Jw[4];  /* d f / d w_mech, Wb */
    double dT[4];  /* d T_el / d x, N m/Wb */
    double sc_x;   /* flux scale |psi_s| + |psi_r| at the operating point, Wb */
} lin_motor_t;

static void motor_linearise(const motor_params_t *m, const double x0[4], double w0, lin_motor_t *mo)
{
    double f0[4], f1[4];
    motor_sync(m, x0, w0, f0);
    mo->sc_x = hypot(x0[0], x0[1]) + hypot(x0[2], x0[3]);
    /* d f / d x (affine: unit differences), d f / d w, d T / d x (central) */
    for (int j = 0; j < 4; j++) {
        double xp[4], xm[4], hx = 1e-6 * mo->sc_x;
        memcpy(xp, x0, sizeof xp);
        memcpy(xm, x0, sizeof xm);
        xp[j] += hx;
        xm[j] -= hx;
        motor_sync(m, xp, w0, f1);
        for (int i = 0; i < 4; i++)
            mo->Jx[i * 4 + j] = (f1[i] - f0[i]) / hx;
        mo->dT[j] = (motor_torque(m, xp) - motor_torque(m, xm)) / (2.0 * hx);
    }
    motor_sync(m, x0, w0 + 1.0, f1);
    for (int i = 0; i < 4; i++)
        mo->Jw[i] = f1[i] - f0[i];
}

/* Working arrays of the eigenproblem, one allocation each, for up to N states. */
typedef struct {
    double *a0, *a, *vl, *vr, *wr, *wi, *scale, *rconde, *rcondv;
    double abnrm; /* 1-norm of the balanced matrix of the last solve */
} lin_work_t;

static void work_free(lin_work_t *wk)
{
    free(wk->a0), free(wk->a), free(wk->vl), free(wk->vr), free(wk->wr), free(wk->wi);
    free(wk->scale), free(wk->rconde), free(wk->rcondv);
    memset(wk, 0, sizeof *wk);
}

static int work_alloc(lin_work_t *wk, int N)
{
    memset(wk, 0, sizeof *wk);
    size_t nn = (size_t)N * N;
    double **sq[] = {&wk->a0, &wk->a, &wk->vl, &wk->vr};
    double **vec[] = {&wk->wr, &wk->wi, &wk->scale, &wk->rconde, &wk->rcondv};
    bool ok = true;
    for (size_t i = 0; i < sizeof sq / sizeof sq[0]; i++)
        ok = (*sq[i] = malloc(nn * sizeof(double))) && ok;
    for (size_t i = 0; i < sizeof vec / sizeof vec[0]; i++)
        ok = (*vec[i] = malloc((size_t)N * sizeof(double))) && ok;
    if (!ok) {
        work_free(wk);
        return TD_ENOMEM;
    }
    return 0;
}

/* State matrix of the first n modes of mc with the motor, into wk->a0, and
 * its eigenvalues, right eigenvectors and eigenvalue condition numbers
 * (dgeevx, balanced). The rigid-body angle eta_0 enters no equation (k_0 = 0;
 * motor and load see speeds): its eigenvalue is exactly 0 and it is left out.
 * States: eta_1..eta_{n-1} (0..n-2), eta'_0..eta'_{n-1} (n-1..2n-2), the four
 * fluxes (2n-1..2n+2); N = 2n + 3. Returns 0 or TD_ELAPACK. */
static int state_eigen(const lin_mech_t *mc, int n, const lin_motor_t *mo, lin_work_t *wk)
{
    const int N = 2 * n + 3, iv = n - 1, ix = 2 * n - 1, nm = mc->n;
    double *A = wk->a0;
    memset(A, 0, (size_t)N * N * sizeof *A);
    for (int i = 0; i < n; i++) {
        if (i > 0)
            A[(size_t)(i - 1) * N + iv + i] = 1.0;
        double *row = A + (size_t)(iv + i) * N;
        if (i > 0)
            row[i - 1] = -mc->k[i] / mc->m[i];
        for (int j = 0; j < n; j++)
            row[iv + j] = -mc->d[(size_t)i * nm + j] / mc->m[i];
        for (int j = 0; j < 4; j++)
            row[ix + j] = mc->fm[i] * mo->dT[j] / mc->m[i];
    }
    for (int i = 0; i < 4; i++) {
        for (int j = 0; j < n; j++)
            A[(size_t)(ix + i) * N + iv + j] = mo->Jw[i] * mc->fm[j];
        for (int j = 0; j < 4; j++)
            A[(size_t)(ix + i) * N + ix + j] = mo->Jx[i * 4 + j];
    }
    memcpy(wk->a, A, (size_t)N * N * sizeof *A);
    lapack_int ilo, ihi;
    return LAPACKE_dgeevx(LAPACK_ROW_MAJOR, 'B', 'V', 'V', 'E', N, wk->a, N, wk->wr, wk->wi, wk->vl,
                          N, wk->vr, N, &ilo, &ihi, wk->scale, &wk->abnrm, wk->rconde,
                          wk->rcondv) == 0
               ? 0
               : TD_ELAPACK;
}

/* "mode at F Hz (lambda = ...)" or "real eigenvalue ..." into buf, for reasons. */
static void mode_name(char *buf, size_t len, double re, double im)
{
    if (im > 0)
        td_why(buf, len, "mode at %.3f Hz (lambda = %.4g %+.4gi 1/s)", im / (2.0 * M_PI), re, im);
    else
        td_why(buf, len, "real eigenvalue %.4g 1/s", re);
}

/* Relative residual ||A v - lambda v|| / (|lambda| ||v||) of eigenpair k of
 * the N x N matrix a (v = column k, plus i times column k+1 for a pair). */
static double pair_residual(const double *a, const double *vr, int N, int k, double re, double im)
{
    double r2 = 0.0, v2 = 0.0;
    const bool cplx = im != 0.0;
    for (int i = 0; i < N; i++) {
        double sr = 0.0, si = 0.0;
        for (int j = 0; j < N; j++) {
            sr += a[(size_t)i * N + j] * vr[(size_t)j * N + k];
            if (cplx)
                si += a[(size_t)i * N + j] * vr[(size_t)j * N + k + 1];
        }
        double xr = vr[(size_t)i * N + k], xi = cplx ? vr[(size_t)i * N + k + 1] : 0.0;
        double rr = sr - (re * xr - im * xi), ri = si - (re * xi + im * xr);
        r2 += rr * rr + ri * ri;
        v2 += xr * xr + xi * xi;
    }
    double den = hypot(re, im) * sqrt(v2);
    return den > 0.0 && isfinite(r2) ? sqrt(r2) / den : INFINITY;
}

/* The modes of the last state_eigen (n mechanical modes) up to fmax_hz, each
 * pair checked, with its shares, into out. Returns 0 or TD_ERANGE (why set). */
static int report_modes(const lin_mech_t *mc, int n, const lin_motor_t *mo, const lin_work_t *wk,
                        double r_rs, double ratio, double fmax_hz, lin_result_t *out, char *why,
                        size_t why_len)
{
    const int N = 2 * n + 3, iv = n - 1, ix = 2 * n - 1;
    const double eps = LAPACKE_dlamch('E');
    out->n_modes = 0;
    for (int k = 0; k < N; k++) {
        const double re = wk->wr[k], im = wk->wi[k];
        if (im < 0)
            continue; /* the conjugate of the previous column */
        double lam = hypot(re, im), f = im / (2.0 * M_PI);
        /* oscillatory modes up to fmax; real ones as fast as that (|lambda| <= 2 pi fmax) */
        if (f > fmax_hz || (im == 0.0 && lam > 2.0 * M_PI * fmax_hz))
            continue;
        if (out->n_modes >= LIN_MAX_MODES) {
            td_why(why, why_len, "more than %d modes below %g Hz", LIN_MAX_MODES, fmax_hz);
            return TD_ERANGE;
        }
        /* every reported pair is checked: its residual against |lambda| (backward
         * error), and LAPACK's error bound eps ||A_bal|| / rcond against |lambda|
         * (forward error: backward error times the eigenvalue's condition) */
        double res = pair_residual(wk->a0, wk->vr, N, k, re, im);
        double err = eps * wk->abnrm / wk->rconde[k] / lam;
        if (!(res <= LIN_RESIDUAL_MAX) || !(err <= LIN_ERROR_MAX)) {
            char what[96];
            mode_name(what, sizeof what, re, im);
            td_why(why, why_len,
                   "linearisation: %s inaccurate at working precision: relative residual %.1e, "
                   "error bound %.1e (limits %.0e, %.0e; eps ||A|| = %.1e 1/s): the plant is too "
                   "badly conditioned for the linearisation",
                   what, res, err, LIN_RESIDUAL_MAX, LIN_ERROR_MAX, eps * wk->abnrm);
            return TD_ERANGE;
        }
        /* eigenvector: column k (real part) and k+1 (imaginary) for a complex pair;
         * the rigid-body angle left out of A is eta'_0 / lambda */
        double th_m[2] = {0}, th_t[2] = {0}, ph[2] = {0}, el = 0.0;
        const double l2 = lam * lam, v0r = wk->vr[(size_t)iv * N + k],
                     v0i = im > 0 ? wk->vr[(size_t)iv * N + k + 1] : 0.0;
        const double eta0[2] = {(v0r * re + v0i * im) / l2, (v0i * re - v0r * im) / l2};
        for (int part = 0; part < (im > 0 ? 2 : 1); part++) {
            int col = k + part;
            for (int i = 0; i < n; i++) {
                double xv = i == 0 ? eta0[part] : wk->vr[(size_t)(i - 1) * N + col];
                th_m[part] += mc->fm[i] * xv;
                th_t[part] += mc->fl[i] * xv;
                if (mc->b)
                    ph[part] += mc->b[i] * xv;
            }
            for (int i = 0; i < 4; i++)
                el += pow(wk->vr[(size_t)(ix + i) * N + col] / (0.5 * mo->sc_x), 2);
        }
        double am = hypot(th_m[0], th_m[1]), at = hypot(th_t[0], th_t[1]) / ratio,
               ah = r_rs * hypot(ph[0], ph[1]);
        double mech = am * am + at * at + ah * ah, big = fmax(fmax(am, at), ah);
        lin_mode_t *md = &out->modes[out->n_modes++];
        md->freq_hz = f;
        md->re = re;
        md->im = im;
        md->damping_ratio = -re / lam;
        md->housing = big > 0 ? ah / big : 0.0;
        md->electrical = el / (el + mech);
        md->residual = res;
        md->error = err;
    }
    return 0;
}

/* The mechanics of plant q in modal coordinates up to fbasis_hz (sc's model,
 * housing and mesh), into *mc. */
static int mech_build(const plant_t *q, const sim_config_t *cfg, double fbasis_hz, double c_load,
                      lin_mech_t *mc, char *why, size_t why_len)
{
    sim_config_t sc = *cfg;
    sc.motor_on = true;
    sc.mode_fmax = fbasis_hz;
    if (sc.model == SIM_HYBRID) { /* the hybrid model's checks, with their reason */
        const char *w = NULL;
        hybrid_t *h = hybrid_create(q, sc.housing, &w);
        if (!h) {
            td_why(why, why_len, "%s", w ? w : "out of memory");
            return w ? TD_EINVAL : TD_ENOMEM;
        }
        int cnt = hybrid_count_below(h, 2.0 * M_PI * fbasis_hz);
        if (cnt > LIN_BASIS_MAX_MODES) {
            td_why(why, why_len,
                   "linearisation: the hybrid model has %d modes up to the basis frequency %g Hz, "
                   "more than %d: lower fmax",
                   cnt, fbasis_hz, LIN_BASIS_MAX_MODES);
            hybrid_destroy(h);
            return TD_ERANGE;
        }
        modes_t md;
        char hw[320] = "";
        int rc = hybrid_eigen_why(h, fbasis_hz, &md, hw, sizeof hw);
        hybrid_destroy(h);
        modes_free(&md);
        if (rc) {
            td_why(why, why_len, "linearisation: the hybrid modes up to %g Hz are refused: %s",
                   fbasis_hz, hw[0] ? hw : td_strerror(rc));
            return rc;
        }
    }
    char sw[256] = "";
    sim_t *s = sim_create(q, &sc, sw, sizeof sw);
    if (!s) { /* the loads and output rows come from the simulated model */
        td_why(why, why_len, "linearisation: the simulated %s model cannot be built: %s",
               sc.model == SIM_FEM ? "FEM" : "hybrid", sw);
        return TD_EINVAL;
    }
    sim_system_t sys;
    sim_system(s, &sys);
    int rc = sc.model == SIM_FEM ? mech_from_fem(q, &sc, &sys, c_load, fbasis_hz, mc, why, why_len)
                                 : mech_from_hybrid(&sys, c_load, mc);
    sim_destroy(s);
    if (rc == 0 && mc->k[0] != 0.0) {
        td_why(why, why_len, "linearisation: mode 0 of the basis is not the rigid-body mode");
        mech_free(mc);
        rc = TD_ELAPACK;
    }
    return rc;
}

int lin_operating_modes(const plant_t *p, const sim_config_t *cfg, double c, double fmax_hz,
                        lin_result_t *out, char *why, size_t why_len)
{
    memset(out, 0, sizeof *out);
    if (why && why_len)
        why[0] = '\0';
    if (!p->has_motor) {
        td_why(why, why_len, "plant has no \"motor\" object");
        return TD_EINVAL;
    }
    if (!(fmax_hz > 0) || !isfinite(fmax_hz)) {
        td_why(why, why_len, "fmax: must be > 0, got %g", fmax_hz);
        return TD_EINVAL;
    }
    plant_t q = *p;
    if (q.n_gears > 0)
        q.gears[0].damping = c;
    const motor_params_t *m = &q.motor;
    const double ratio = plant_speed_ratio(&q, q.bodies[q.tool].at);
    const double r_rs = q.n_gears > 0 ? q.gears[0].r_rs : 0.0;
    /* operating point: T_el(w) = M_n w / w_n (the load line reduced to the motor) */
    const double ws_mech = 2.0 * M_PI * m->f0 / m->p, wn = cfg->load.speed_n * M_PI / 30.0;
    double lo = ws_mech * 0.8, hi = ws_mech, x0[4];
    int rc = 0;
    for (int it = 0; it < 200 && hi - lo > 1e-13 * ws_mech; it++) {
        double w = 0.5 * (lo + hi);
        if ((rc = motor_steady(m, w, x0)))
            goto out;
        if (motor_torque(m, x0) > cfg->load.Mn * w / wn)
            lo = w;
        else
            hi = w;
    }
    double w0 = 0.5 * (lo + hi);
    if ((rc = motor_steady(m, w0, x0)))
        goto out;
    out->speed_rpm = w0 * 30.0 / M_PI;
    out->slip = 1.0 - w0 / ws_mech;
    out->torque_Nm = motor_torque(m, x0);
    out->load_damping = (cfg->load.Mn / ratio) / (wn * ratio);
    lin_motor_t mo;
    motor_linearise(m, x0, w0, &mo);

    /* the mechanics in modal coordinates up to f_b, and the check of the
     * truncation: the same eigenvalues from the modes up to f_b / 2 */
    const double fb = fmax(fmax(cfg->mode_fmax, LIN_BASIS_FACTOR * fmax_hz), LIN_BASIS_MIN_HZ);
    lin_mech_t mc;
    lin_work_t wk;
    if ((rc = mech_build(&q, cfg, fb, out->load_damping, &mc, why, why_len)))
        goto out;
    const int n = mc.n;
    int n_half = 0, n_below = 0; /* modes up to f_b / 2; elastic modes up to fmax */
    for (int i = 0; i < n; i++) {
        double w2 = mc.k[i] / mc.m[i];
        n_half += w2 <= pow(M_PI * fb, 2);
        n_below += i > 0 && w2 <= pow(2.0 * M_PI * fmax_hz, 2);
    }
    out->n_states = 2 * n + 4;
    out->n_basis = n;
    out->basis_fmax_hz = fb;
    if ((rc = work_alloc(&wk, 2 * n + 3)))
        goto out_mech;
    if ((rc = state_eigen(&mc, n, &mo, &wk)))
        goto out_work;
    out->a_norm = wk.abnrm;
    if ((rc = report_modes(&mc, n, &mo, &wk, r_rs, ratio, fmax_hz, out, why, why_len)))
        goto out_work;
    if (out->n_modes == 0 && n_below > 0) {
        td_why(why, why_len,
               "linearisation: no mode found below %g Hz although the mechanics has %d there",
               fmax_hz, n_below);
        rc = TD_ERANGE;
        goto out_work;
    }
    if ((rc = state_eigen(&mc, n_half, &mo, &wk)))
        goto out_work;
    for (int k = 0; k < out->n_modes; k++) {
        lin_mode_t *md = &out->modes[k];
        double best = INFINITY;
        for (int j = 0; j < 2 * n_half + 3; j++)
            best = fmin(best, hypot(wk.wr[j] - md->re, wk.wi[j] - md->im));
        md->truncation = best / hypot(md->re, md->im);
        md->converged = md->truncation <= LIN_TRUNCATION_MAX;
        /* a non-resonant mode is flagged, not refused (linear.h) */
        if (!md->converged && md->damping_ratio >= LIN_RESONANT_ZETA && isfinite(md->truncation)) {
            out->n_unconverged++;
            continue;
        }
        if (!md->converged) {
            char what[96];
            mode_name(what, sizeof what, md->re, md->im);
            td_why(why, why_len,
                   "linearisation: %s not converged in the modal basis: it moves by %.1e "
                   "(relative) between the modes up to %g Hz and those up to %g Hz (limit %.0e "
                   "for a resonant mode: damping ratio %.3f < %.3f)",
                   what, md->truncation, 0.5 * fb, fb, LIN_TRUNCATION_MAX, md->damping_ratio,
                   LIN_RESONANT_ZETA);
            rc = TD_ERANGE;
            goto out_work;
        }
    }
out_work:
    if (rc == TD_ELAPACK && why && why_len && !why[0])
        td_why(why, why_len, "dgeevx: the eigenvalues of the linearised system did not converge");
    work_free(&wk);
out_mech:
    mech_free(&mc);
    if (rc == 0)
        qsort(out->modes, (size_t)out->n_modes, sizeof out->modes[0], cmp_mode);
out:
    if (rc) {
        out->n_modes = 0;
        out->n_unconverged = 0;
        if (why && why_len && !why[0])
            td_why(why, why_len, "%s", td_strerror(rc));
    }
    return rc;
}
