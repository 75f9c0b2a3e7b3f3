/* Induction motor: Park's equations (paper eqs. 6-7) in the stator frame with
 * constant inductances, the equivalent circuit, and the single-cage fit.
 * The derivation (and why this is eq. 6 with its p factors restored) is in
 * docs/motor.md; a summary:
 *
 *  Phase domain (stator a,b,c at 0, 2pi/3, 4pi/3; rotor likewise, turned by
 *  the electrical angle g = p theta), sinusoidally distributed windings:
 *    L_ss[j][j] = L1, L_ss[j][k] = M cos(2pi/3) = -M/2 (j != k),
 *    L_rr likewise with L2', L_sr[j][k] = M cos(g + (k - j) 2pi/3),
 *    u = R i + d/dt (L(g) i)   (the six voltage equations).
 *  With the power-invariant Clarke matrix C (C C^T = I, C [1 1 1]^T = 0):
 *    C L_ss C^T = (L1 + M/2) I,  C L_sr C^T = (3/2) M Rot(g),
 *  which is the inductance matrix of eq. (6). So Ls = L1 + M/2,
 *  Lr = L2' + M/2, Lm = 3M/2, leakages Ls - Lm = L1 - M, Lr - Lm = L2' - M,
 *  and the per-phase equivalent circuit has X1s = w (L1 - M),
 *  Xm = w (3/2) M, X2s = w (L2' - M). (The zero-sequence inductance is
 *  L1 - M; with a balanced delta supply no zero-sequence current flows.)
 *  Eq. (6)'s second matrix is R + Omega dL/dtheta; dL/dtheta carries the
 *  factor p in every entry, which the printed second row omits.
 *  Rotating the rotor quantities by p theta (i_r' = Rot(p theta) i_r) makes
 *  the inductances constant and leaves the motional term p Omega J psi_r in
 *  the rotor equation: that is motor_derivs. */
#include "motor.h"

#include <complex.h>
#include <math.h>
#include <stddef.h>

#include "common/err.h"

static const double PI = 3.14159265358979323846;

typedef struct {
    double Ls, Lr, Lm, D; /* alpha-beta inductances, H; D = Ls Lr - Lm^2, H^2 */
} ind_t;

static ind_t inductances(const motor_params_t *m)
{
    ind_t k;
    k.Ls = m->L1 + 0.5 * m->M;
    k.Lr = m->L2 + 0.5 * m->M;
    k.Lm = 1.5 * m->M;
    k.D = k.Ls * k.Lr - k.Lm * k.Lm;
    return k;
}

int motor_check(const motor_params_t *m)
{
    if (!m)
        return TD_EINVAL;
    if (!(m->U >= 0 && isfinite(m->U) && m->f0 > 0 && isfinite(m->f0) && m->p >= 1))
        return TD_EINVAL;
    if (!(m->R1 >= 0 && isfinite(m->R1) && m->R2 > 0 && isfinite(m->R2)))
        return TD_EINVAL;
    if (!(m->M > 0 && isfinite(m->M) && m->L1 >= m->M && m->L2 >= m->M && isfinite(m->L1) &&
          isfinite(m->L2)))
        return TD_EINVAL;
    ind_t k = inductances(m);
    if (!(k.D > 1e-12 * k.Ls * k.Lr))
        return TD_EINVAL;
    return 0;
}

void motor_voltage(const motor_params_t *m, double t, double u[2])
{
    const double w = 2.0 * PI * m->f0 * t;
    const double a = sqrt(1.5) * m->U; /* eq. (6): sqrt(3/2) U */
    u[0] = a * cos(w);
    u[1] = a * sin(w);
}

void motor_currents(const motor_params_t *m, const double x[4], double i[4])
{
    const ind_t k = inductances(m);
    for (int c = 0; c < 2; c++) {
        i[c] = (k.Lr * x[c] - k.Lm * x[2 + c]) / k.D;
        i[2 + c] = (k.Ls * x[2 + c] - k.Lm * x[c]) / k.D;
    }
}

void motor_derivs(const motor_params_t *m, double t, const double x[4], double omega_mech,
                  double dxdt[4])
{
    double u[2];
    motor_voltage(m, t, u);
    motor_derivs_u(m, u, x, omega_mech, dxdt);
}

void motor_derivs_u(const motor_params_t *m, const double u[2], const double x[4],
                    double omega_mech, double dxdt[4])
{
    double i[4];
    motor_currents(m, x, i);
    const double wr = m->p * omega_mech; /* electrical rotor speed, rad/s */
    dxdt[0] = u[0] - m->R1 * i[0];
    dxdt[1] = u[1] - m->R1 * i[1];
    dxdt[2] = -m->R2 * i[2] - wr * x[3];
    dxdt[3] = -m->R2 * i[3] + wr * x[2];
}

double motor_torque(const motor_params_t *m, const double x[4])
{
    double i[4];
    motor_currents(m, x, i);
    return m->p * (x[0] * i[1] - x[1] * i[0]);
}

double motor_stator_current(const motor_params_t *m, const double x[4])
{
    double i[4];
    motor_currents(m, x, i);
    return hypot(i[0], i[1]) / sqrt(3.0);
}

double motor_magnetic_energy(const motor_params_t *m, const double x[4])
{
    double i[4];
    motor_currents(m, x, i);
    return 0.5 * (x[0] * i[0] + x[1] * i[1] + x[2] * i[2] + x[3] * i[3]);
}

double motor_slip_of_speed(const motor_params_t *m, double omega_mech)
{
    const double ws = 2.0 * PI * m->f0 / m->p;
    return (ws - omega_mech) / ws;
}

double motor_speed_of_slip(const motor_params_t *m, double slip)
{
    return (1.0 - slip) * 2.0 * PI * m->f0 / m->p;
}

/* ---- equivalent circuit (per phase; space-vector voltage sqrt(3/2) U) ---- */

typedef struct {
    double w;          /* supply angular frequency, rad/s */
    double V;          /* space-vector voltage magnitude, V (sqrt(3) x RMS phase) */
    double X1, X2, Xm; /* leakage and magnetising reactances, ohm */
} circuit_t;

static circuit_t circuit(const motor_params_t *m)
{
    circuit_t c;
    c.w = 2.0 * PI * m->f0;
    c.V = sqrt(1.5) * m->U;
    c.X1 = c.w * (m->L1 - m->M);
    c.X2 = c.w * (m->L2 - m->M);
    c.Xm = c.w * 1.5 * m->M;
    return c;
}

/* Thevenin source seen by the rotor branch: |Vth|^2, Rth, Xth. */
static void thevenin(const motor_params_t *m, const circuit_t *c, double *v2, double *rth,
                     double *xth)
{
    const double complex den = m->R1 + I * (c->X1 + c->Xm);
    const double complex vth = c->V * (I * c->Xm) / den;
    const double complex zth = (I * c->Xm) * (m->R1 + I * c->X1) / den;
    *v2 = creal(vth) * creal(vth) + cimag(vth) * cimag(vth);
    *rth = creal(zth);
    *xth = cimag(zth);
}

double motor_steady_torque(const motor_params_t *m, double slip)
{
    const circuit_t c = circuit(m);
    double v2, rth, xth;
    thevenin(m, &c, &v2, &rth, &xth);
    /* P_airgap = |Vth|^2 (R2/s) / ((Rth + R2/s)^2 + (Xth + X2)^2), times s^2/s^2 */
    const double a = slip * rth + m->R2, b = slip * (xth + c.X2);
    return m->p / c.w * v2 * m->R2 * slip / (a * a + b * b);
}

double motor_breakdown_torque(const motor_params_t *m, double *slip)
{
    const circuit_t c = circuit(m);
    double v2, rth, xth;
    thevenin(m, &c, &v2, &rth, &xth);
    const double z = hypot(rth, xth + c.X2);
    if (slip)
        *slip = m->R2 / z;
    return m->p / c.w * v2 / (2.0 * (rth + z));
}

void motor_operating_point(const motor_params_t *m, double slip, motor_point_t *out)
{
    const circuit_t c = circuit(m);
    const double complex y2 = slip / (m->R2 + I * slip * c.X2); /* rotor branch admittance */
    const double complex zp = 1.0 / (-I / c.Xm + y2);           /* air-gap branches */
    const double complex is = c.V / (m->R1 + I * c.X1 + zp);
    const double complex e = is * zp; /* air-gap voltage */
    const double e2 = creal(e * conj(e));
    const double is2 = creal(is * conj(is));
    out->slip = slip;
    out->speed = motor_speed_of_slip(m, slip);
    out->torque = m->p / c.w * e2 * creal(y2); /* air-gap power / synchronous speed */
    out->current = sqrt(is2 / 3.0);
    out->line_current = sqrt(is2);
    out->power_in = c.V * creal(is);
    out->power_mech = out->torque * out->speed;
    out->loss_stator = m->R1 * is2;
    out->loss_rotor = m->R2 * e2 * creal(y2 * conj(y2));
    out->power_factor = is2 > 0 ? out->power_in / (c.V * sqrt(is2)) : 0.0;
    out->efficiency = out->power_in != 0 ? out->power_mech / out->power_in : 0.0;
}

/* ---- dense solve for the small systems here ---- */

/* Solves a x = b in place (a: n x n row-major, destroyed; b becomes x) by
 * Gaussian elimination with partial pivoting. Returns 0 or TD_EINVAL. */
static int solve(int n, double *a, double *b)
{
    double scale = 0;
    for (int k = 0; k < n * n; k++)
        scale = fmax(scale, fabs(a[k]));
    if (!(scale > 0))
        return TD_EINVAL;
    for (int col = 0; col < n; col++) {
        int piv = col;
        for (int r = col + 1; r < n; r++)
            if (fabs(a[r * n + col]) > fabs(a[piv * n + col]))
                piv = r;
        if (!(fabs(a[piv * n + col]) > 1e-14 * scale))
            return TD_EINVAL;
        if (piv != col) {
            for (int k = 0; k < n; k++) {
                double tmp = a[col * n + k];
                a[col * n + k] = a[piv * n + k];
                a[piv * n + k] = tmp;
            }
            double tmp = b[col];
            b[col] = b[piv];
            b[piv] = tmp;
        }
        for (int r = col + 1; r < n; r++) {
            const double f = a[r * n + col] / a[col * n + col];
            for (int k = col; k < n; k++)
                a[r * n + k] -= f * a[col * n + k];
            b[r] -= f * b[col];
        }
    }
    for (int r = n - 1; r >= 0; r--) {
        double s = b[r];
        for (int k = r + 1; k < n; k++)
            s -= a[r * n + k] * b[k];
        b[r] = s / a[r * n + r];
    }
    return 0;
}

/* ---- the fit ---- */

void motor_fit_target_reference(motor_fit_target_t *t)
{
    t->U = sqrt(2.0) * 400.0; /* 400 V delta: a winding sees the line voltage */
    t->f0 = 50.0;
    t->p = 2;
    t->torque_rated = 143.0;  /* paper's M_n */
    t->speed_rated = 1465.0;  /* rpm */
    t->breakdown_ratio = 2.8; /* catalogue */
    t->power_factor = 0.90;   /* catalogue */
    /* IMC_withLosses' Rs = 0.56 ohm at 20 C is 0.714 ohm at its 90 C operating
     * temperature; per unit of 400 V / (32.85 A / sqrt 3) and rescaled to
     * 400 V / (38.8 A / sqrt 3): 0.605 ohm, rounded. */
    t->R1 = 0.60;
    t->leakage_ratio = 1.5; /* IMC_withLosses: 2.31 / 1.52 = 1.52 */
}

static int fit_target_ok(const motor_fit_target_t *t)
{
    if (!t || !(t->U > 0 && t->f0 > 0 && t->p >= 1 && t->torque_rated > 0))
        return 0;
    const double ns = 60.0 * t->f0 / t->p;
    return t->speed_rated > 0 && t->speed_rated < ns && t->breakdown_ratio > 1 &&
           t->power_factor > 0 && t->power_factor < 1 && t->R1 >= 0 && t->leakage_ratio > 0 &&
           isfinite(t->U + t->f0 + t->torque_rated + t->speed_rated + t->breakdown_ratio +
                    t->power_factor + t->R1 + t->leakage_ratio);
}

/* Parameters of log-space unknowns y = ln [R2, X1sigma, Xm] (ohm). */
static motor_params_t fit_params(const motor_fit_target_t *t, const double y[3])
{
    motor_params_t m;
    const double w = 2.0 * PI * t->f0;
    m.U = t->U;
    m.f0 = t->f0;
    m.p = t->p;
    m.R1 = t->R1;
    m.R2 = exp(y[0]);
    const double sig1 = exp(y[1]) / w;
    m.M = exp(y[2]) / (1.5 * w);
    m.L1 = m.M + sig1;
    m.L2 = m.M + t->leakage_ratio * sig1;
    return m;
}

static double fit_slip(const motor_fit_target_t *t)
{
    const double ns = 60.0 * t->f0 / t->p;
    return (ns - t->speed_rated) / ns;
}

static void fit_residual(const motor_fit_target_t *t, const double y[3], double r[3])
{
    const motor_params_t m = fit_params(t, y);
    motor_point_t pt;
    motor_operating_point(&m, fit_slip(t), &pt);
    r[0] = pt.torque / t->torque_rated - 1.0;
    r[1] = motor_breakdown_torque(&m, NULL) / (t->breakdown_ratio * t->torque_rated) - 1.0;
    r[2] = pt.power_factor / t->power_factor - 1.0;
}

static double max_abs3(const double r[3])
{
    return fmax(fabs(r[0]), fmax(fabs(r[1]), fabs(r[2])));
}

int motor_fit(const motor_fit_target_t *t, motor_params_t *out, motor_fit_report_t *rep)
{
    if (!fit_target_ok(t) || !out)
        return TD_EINVAL;
    /* start from IMC_withLosses in per unit of the rated air-gap impedance
     * 3 V_phase^2 / (T_n omega_sync): R2' 0.021, X1sigma 0.060, Xm 2.6 */
    const double vph = t->U / sqrt(2.0);
    const double zb = 3.0 * vph * vph / (t->torque_rated * 2.0 * PI * t->f0 / t->p);
    double y[3] = {log(0.021 * zb), log(0.060 * zb), log(2.6 * zb)};
    double r[3];
    fit_residual(t, y, r);
    int it = 0;
    const int max_it = 60;
    while (max_abs3(r) > 1e-13 && it < max_it) {
        it++;
        double jac[9], step[3];
        const double h = 1e-6;
        for (int k = 0; k < 3; k++) {
            double yp[3] = {y[0], y[1], y[2]}, ym[3] = {y[0], y[1], y[2]}, rp[3], rm[3];
            yp[k] += h;
            ym[k] -= h;
            fit_residual(t, yp, rp);
            fit_residual(t, ym, rm);
            for (int e = 0; e < 3; e++)
                jac[e * 3 + k] = (rp[e] - rm[e]) / (2.0 * h);
        }
        for (int e = 0; e < 3; e++)
            step[e] = -r[e];
        if (solve(3, jac, step) != 0)
            return TD_ENOCONV;
        /* damped: halve the step until the residual decreases */
        double lambda = 1.0, yn[3], rn[3];
        for (int tries = 0;; tries++) {
            for (int e = 0; e < 3; e++)
                yn[e] = y[e] + lambda * step[e];
            fit_residual(t, yn, rn);
            if (max_abs3(rn) < max_abs3(r) || tries == 40)
                break;
            lambda *= 0.5;
        }
        if (!(max_abs3(rn) < max_abs3(r))) /* stalled at rounding level */
            break;
        for (int e = 0; e < 3; e++) {
            y[e] = yn[e];
            r[e] = rn[e];
        }
    }
    if (!(max_abs3(r) < 1e-10))
        return TD_ENOCONV;
    *out = fit_params(t, y);
    if (rep) {
        rep->iterations = it;
        rep->max_rel_error = max_abs3(r);
        motor_operating_point(out, fit_slip(t), &rep->rated);
        motor_operating_point(out, 1.0, &rep->start);
        rep->torque_breakdown = motor_breakdown_torque(out, &rep->slip_breakdown);
    }
    return 0;
}

void motor_reference(motor_params_t *out)
{
    /* motor_fit(motor_fit_target_reference()); printed with %.17g by
     * build/tests/test_motor (test_fit_reproduces_reference) */
    out->U = 565.68542494923804; /* sqrt(2) 400 V */
    out->f0 = 50.0;
    out->p = 2;
    out->R1 = 0.59999999999999998;
    out->R2 = 0.43950673013300218;
    out->L1 = 0.12635612330154936;
    out->L2 = 0.12829723324833001;
    out->M = 0.12247390340798804;
}

/* ---- the paper's form ---- */

int motor_park_derivs(const motor_params_t *m, motor_park_form_t form, double t, double theta_mech,
                      double omega_mech, const double i[4], double didt[4])
{
    const double c = cos(m->p * theta_mech), s = sin(m->p * theta_mech);
    const double ls = m->L1 + 0.5 * m->M, lr = m->L2 + 0.5 * m->M, lm = 1.5 * m->M;
    const double g = lm * m->p * omega_mech;                               /* (3/2) p M Omega */
    const double g2 = form == MOTOR_PARK_AS_PRINTED ? lm * omega_mech : g; /* row 2 */
    /* eq. (6), first matrix: L(theta) */
    double L[16] = {ls,      0,      lm * c, -lm * s, /* */
                    0,       ls,     lm * s, lm * c,  /* */
                    lm * c,  lm * s, lr,     0,       /* */
                    -lm * s, lm * c, 0,      lr};
    /* eq. (6), second matrix: R + Omega dL/dtheta */
    const double K[16] = {m->R1,  0,      -g * s, -g * c,  /* */
                          0,      m->R1,  g2 * c, -g2 * s, /* */
                          -g * s, g * c,  m->R2,  0,       /* */
                          -g * c, -g * s, 0,      m->R2};
    double u[2];
    motor_voltage(m, t, u);
    double rhs[4] = {u[0], u[1], 0, 0};
    for (int r = 0; r < 4; r++)
        for (int k = 0; k < 4; k++)
            rhs[r] -= K[r * 4 + k] * i[k];
    int rc = solve(4, L, rhs);
    if (rc != 0)
        return rc;
    for (int r = 0; r < 4; r++)
        didt[r] = rhs[r];
    return 0;
}

double motor_park_torque(const motor_params_t *m, double theta_mech, const double i[4])
{
    const double c = cos(m->p * theta_mech), s = sin(m->p * theta_mech);
    /* eq. (7) */
    return 1.5 * m->p * m->M * ((i[1] * i[2] - i[0] * i[3]) * c - (i[0] * i[2] + i[1] * i[3]) * s);
}

void motor_state_from_park(const motor_params_t *m, double theta_mech, const double i[4],
                           double x[4])
{
    const ind_t k = inductances(m);
    const double c = cos(m->p * theta_mech), s = sin(m->p * theta_mech);
    const double ra = c * i[2] - s * i[3], rb = s * i[2] + c * i[3];
    x[0] = k.Ls * i[0] + k.Lm * ra;
    x[1] = k.Ls * i[1] + k.Lm * rb;
    x[2] = k.Lm * i[0] + k.Lr * ra;
    x[3] = k.Lm * i[1] + k.Lr * rb;
}
