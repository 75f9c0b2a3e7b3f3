/* Linearised electromechanical modes at the operating point. */
#include "linear.h"

#include <lapacke.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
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

static int cmp_mode(const void *a, const void *b)
{
    const lin_mode_t *x = a, *y = b;
    return (x->freq_hz > y->freq_hz) - (x->freq_hz < y->freq_hz);
}

int lin_operating_modes(const plant_t *p, const sim_config_t *cfg, double c, double fmax_hz,
                        lin_result_t *out, char *why, size_t why_len)
{
    memset(out, 0, sizeof *out);
    if (!p->has_motor) {
        td_why(why, why_len, "plant has no \"motor\" object");
        return TD_EINVAL;
    }
    plant_t q = *p;
    if (q.n_gears > 0)
        q.gears[0].damping = c;
    sim_config_t sc = *cfg;
    sc.motor_on = true;
    sim_t *s = sim_create(&q, &sc, why, why_len);
    if (!s)
        return TD_EINVAL;
    sim_system_t sys;
    sim_system(s, &sys);
    const motor_params_t *m = &q.motor;
    const int n = sys.n, N = 2 * n + 4;
    const double ratio = sim_tool_ratio(s);
    /* operating point: T_el(w) = M_n w / w_n (the load line reduced to the motor) */
    const double ws_mech = 2.0 * M_PI * m->f0 / m->p, wn = cfg->load.speed_n * M_PI / 30.0;
    double lo = ws_mech * 0.8, hi = ws_mech, x0[4];
    int rc = 0;
    for (int it = 0; it < 200 && hi - lo > 1e-13 * ws_mech; it++) {
        double w = 0.5 * (lo + hi);
        if ((rc = motor_steady(m, w, x0)))
            goto out_sim;
        if (motor_torque(m, x0) > cfg->load.Mn * w / wn)
            lo = w;
        else
            hi = w;
    }
    double w0 = 0.5 * (lo + hi);
    if ((rc = motor_steady(m, w0, x0)))
        goto out_sim;
    out->speed_rpm = w0 * 30.0 / M_PI;
    out->slip = 1.0 - w0 / ws_mech;
    out->torque_Nm = motor_torque(m, x0);
    out->load_damping = (cfg->load.Mn / ratio) / (wn * ratio);
    out->n_states = N;

    double *A = calloc((size_t)N * N, sizeof *A), *Minv = calloc((size_t)n * n, sizeof *Minv);
    double *wr = malloc((size_t)N * sizeof *wr), *wi = malloc((size_t)N * sizeof *wi);
    double *vr = malloc((size_t)N * N * sizeof *vr), *Mc = malloc((size_t)n * n * sizeof *Mc);
    lapack_int *piv = malloc((size_t)n * sizeof *piv);
    rc = TD_ENOMEM;
    if (!A || !Minv || !wr || !wi || !vr || !Mc || !piv)
        goto out_free;
    /* M^-1 */
    memcpy(Mc, sys.M, (size_t)n * n * sizeof *Mc);
    for (int i = 0; i < n; i++)
        Minv[i * n + i] = 1.0;
    rc = TD_ELAPACK;
    if (LAPACKE_dgesv(LAPACK_ROW_MAJOR, n, n, Mc, n, piv, Minv, n) != 0)
        goto out_free;
    /* motor Jacobians: d f / d x (affine: unit differences), d f / d w, d T / d x (central) */
    double Jx[16], Jw[4], dT[4], f0[4], f1[4];
    motor_sync(m, x0, w0, f0);
    double sc_x = hypot(x0[0], x0[1]) + hypot(x0[2], x0[3]);
    for (int j = 0; j < 4; j++) {
        double xp[4], xm[4], hx = 1e-6 * sc_x;
        memcpy(xp, x0, sizeof xp);
        memcpy(xm, x0, sizeof xm);
        xp[j] += hx;
        xm[j] -= hx;
        motor_sync(m, xp, w0, f1);
        for (int i = 0; i < 4; i++)
            Jx[i * 4 + j] = (f1[i] - f0[i]) / hx;
        dT[j] = (motor_torque(m, xp) - motor_torque(m, xm)) / (2.0 * hx);
    }
    motor_sync(m, x0, w0 + 1.0, f1);
    for (int i = 0; i < 4; i++)
        Jw[i] = f1[i] - f0[i];
    /* A: [dq; dv; dx]' */
    double *Dv = Mc; /* reuse: the velocity coefficient (C + c0 b b^T + c_L fl fl^T) */
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            Dv[i * n + j] = sys.C[i * n + j] + (sys.b ? sys.c0 * sys.b[i] * sys.b[j] : 0.0) +
                            out->load_damping * sys.fl[i] * sys.fl[j];
    for (int i = 0; i < n; i++) {
        A[(size_t)i * N + n + i] = 1.0;
        for (int j = 0; j < n; j++) {
            double kq = 0.0, dv = 0.0;
            for (int k = 0; k < n; k++) {
                kq += Minv[i * n + k] * sys.K[k * n + j];
                dv += Minv[i * n + k] * Dv[k * n + j];
            }
            A[(size_t)(n + i) * N + j] = -kq;
            A[(size_t)(n + i) * N + n + j] = -dv;
        }
        double mf = 0.0;
        for (int k = 0; k < n; k++)
            mf += Minv[i * n + k] * sys.fm[k];
        for (int j = 0; j < 4; j++)
            A[(size_t)(n + i) * N + 2 * n + j] = mf * dT[j];
    }
    for (int i = 0; i < 4; i++) {
        for (int j = 0; j < n; j++)
            A[(size_t)(2 * n + i) * N + n + j] = Jw[i] * sys.fm[j];
        for (int j = 0; j < 4; j++)
            A[(size_t)(2 * n + i) * N + 2 * n + j] = Jx[i * 4 + j];
    }
    if (LAPACKE_dgeev(LAPACK_ROW_MAJOR, 'N', 'V', N, A, N, wr, wi, NULL, 1, vr, N) != 0)
        goto out_free;
    const double r_rs = q.n_gears > 0 ? q.gears[0].r_rs : 0.0;
    double lam_scale = 0.0;
    for (int k = 0; k < N; k++)
        lam_scale = fmax(lam_scale, hypot(wr[k], wi[k]));
    for (int k = 0; k < N; k++) {
        if (wi[k] < 0)
            continue; /* the conjugate of the previous column */
        double lam = hypot(wr[k], wi[k]);
        if (lam < 1e-9 * lam_scale)
            continue; /* the neutral rigid-body angle */
        double f = wi[k] / (2.0 * M_PI);
        /* oscillatory modes up to fmax; real ones as fast as that (|lambda| <= 2 pi fmax) */
        if (f > fmax_hz || (wi[k] == 0.0 && lam > 2.0 * M_PI * fmax_hz) || out->n_modes >= LIN_MAX_MODES)
            continue;
        /* eigenvector: column k (real part) and k+1 (imaginary) for a complex pair */
        double th_m[2] = {0}, th_t[2] = {0}, ph[2] = {0}, mech = 0.0, el = 0.0;
        for (int part = 0; part < (wi[k] > 0 ? 2 : 1); part++) {
            int col = k + part;
            for (int i = 0; i < n; i++) {
                double xv = vr[(size_t)i * N + col];
                th_m[part] += sys.fm[i] * xv;
                th_t[part] += sys.fl[i] * xv;
                if (sys.b)
                    ph[part] += sys.b[i] * xv;
            }
            for (int i = 0; i < 4; i++)
                el += pow(vr[(size_t)(2 * n + i) * N + col] / (0.5 * sc_x), 2);
        }
        double am = hypot(th_m[0], th_m[1]), at = hypot(th_t[0], th_t[1]) / ratio,
               ah = r_rs * hypot(ph[0], ph[1]);
        mech = am * am + at * at + ah * ah;
        lin_mode_t *md = &out->modes[out->n_modes++];
        md->freq_hz = f;
        md->re = wr[k];
        md->damping_ratio = -wr[k] / lam;
        double big = fmax(fmax(am, at), ah);
        md->housing = big > 0 ? ah / big : 0.0;
        md->electrical = el / (el + mech);
    }
    qsort(out->modes, (size_t)out->n_modes, sizeof out->modes[0], cmp_mode);
    rc = 0;
out_free:
    free(A), free(Minv), free(wr), free(wi), free(vr), free(Mc), free(piv);
out_sim:
    if (rc && why && why_len && !why[0])
        td_why(why, why_len, "%s", td_strerror(rc));
    sim_destroy(s);
    return rc;
}
