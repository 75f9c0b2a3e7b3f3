/* Induction motor: the ODE against the equivalent circuit, the stator-frame
 * form against the paper's eq. (6) (p factors restored) and the phase-domain
 * model it comes from, the reference fit, and the power balance.
 * test_fit_reproduces_reference prints the figures quoted in docs/motor.md. */
#include <complex.h>
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "common/err.h"
#include "model/motor.h"

static const double PI = 3.14159265358979323846;
static const double M_N = 143.0; /* N m, the paper's rated torque */

static double rel(double a, double b)
{
    return fabs(a - b) / fmax(fabs(b), 1e-300);
}

static void rk4(const motor_params_t *m, double t, double dt, double omega, double x[4])
{
    double k1[4], k2[4], k3[4], k4[4], y[4];
    motor_derivs(m, t, x, omega, k1);
    for (int i = 0; i < 4; i++)
        y[i] = x[i] + 0.5 * dt * k1[i];
    motor_derivs(m, t + 0.5 * dt, y, omega, k2);
    for (int i = 0; i < 4; i++)
        y[i] = x[i] + 0.5 * dt * k2[i];
    motor_derivs(m, t + 0.5 * dt, y, omega, k3);
    for (int i = 0; i < 4; i++)
        y[i] = x[i] + dt * k3[i];
    motor_derivs(m, t + dt, y, omega, k4);
    for (int i = 0; i < 4; i++)
        x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

/* Switch-on at constant speed, RK4 with dt = 1e-5 s for `duration` s; returns
 * the Hann-weighted mean torque over the last five supply periods (the window
 * removes the mean that a slowly decaying transient leaves in a plain
 * average). */
static double ode_mean_torque(const motor_params_t *m, double slip, double duration)
{
    const double dt = 1e-5, omega = motor_speed_of_slip(m, slip);
    const long n = lround(duration / dt), nw = lround(5.0 / m->f0 / dt);
    double x[4] = {0, 0, 0, 0}, sum = 0, wsum = 0;
    for (long k = 0; k < n; k++) {
        rk4(m, k * dt, dt, omega, x);
        const long j = k + 1 - (n - nw); /* 1..nw inside the window */
        if (j >= 1) {
            const double s = sin(PI * (double)j / (double)(nw + 1));
            sum += s * s * motor_torque(m, x);
            wsum += s * s;
        }
    }
    return sum / wsum;
}

static double rated_slip(const motor_params_t *m)
{
    return motor_slip_of_speed(m, 1465.0 * 2.0 * PI / 60.0);
}

/* (1) steady torque-slip: the integrated ODE against the equivalent circuit. */
static void test_torque_slip_ode(void **state)
{
    (void)state;
    motor_params_t m;
    motor_reference(&m);
    double sb;
    motor_breakdown_torque(&m, &sb);
    /* 0.7 s of CPU in the ASan build */
    const double slips[] = {0.0, 0.005, 0.01, rated_slip(&m), 0.05, 0.1, sb,
                            0.2, 0.3,   0.5,  0.75,           1.0};
    const int n = (int)(sizeof slips / sizeof slips[0]);
    double worst = 0;
    for (int k = 0; k < n; k++) {
        /* the standstill transient has a 0.7 s time constant (the magnetising
         * mode, Lm (1/R1 + 1/R2)); elsewhere it rotates and dies in 0.5 s */
        const double dur = slips[k] > 0.6 ? 3.0 : 1.0;
        const double t_ode = ode_mean_torque(&m, slips[k], dur);
        const double t_eq = motor_steady_torque(&m, slips[k]);
        const double err = fabs(t_ode - t_eq) / fmax(fabs(t_eq), M_N);
        worst = fmax(worst, err);
        if (err > 0.005)
            fail_msg("slip %.5f: ODE %.6f N m, circuit %.6f N m", slips[k], t_ode, t_eq);
    }
    print_message("torque-slip: %d slips, worst |ODE - circuit| / max(|T|, M_n) = %.2e\n", n,
                  worst);
}

/* (1b) the steady state solved analytically in phasors (the linear ODE in the
 * synchronously rotating frame), fed to motor_derivs and motor_torque. */
static void test_steady_state_phasors(void **state)
{
    (void)state;
    motor_params_t m;
    motor_reference(&m);
    const double w = 2.0 * PI * m.f0;
    const double ls = m.L1 + 0.5 * m.M, lr = m.L2 + 0.5 * m.M, lm = 1.5 * m.M;
    for (int k = 0; k <= 50; k++) {
        const double s = -0.5 + 2.5 * k / 50.0;
        /* U = (R1 + j w Ls) Is + j w Lm Ir;  0 = j s w Lm Is + (R2 + j s w Lr) Ir */
        const double complex a11 = m.R1 + I * w * ls, a12 = I * w * lm;
        const double complex a21 = I * s * w * lm, a22 = m.R2 + I * s * w * lr;
        const double complex u = sqrt(1.5) * m.U, det = a11 * a22 - a12 * a21;
        const double complex is = u * a22 / det, ir = -u * a21 / det;
        const double complex ps = ls * is + lm * ir, pr = lm * is + lr * ir;
        const double x[4] = {creal(ps), cimag(ps), creal(pr), cimag(pr)};
        double dx[4];
        motor_derivs(&m, 0.0, x, motor_speed_of_slip(&m, s), dx);
        /* steady state: the flux vectors rotate at w, dx = j w x */
        const double scale = w * hypot(hypot(x[0], x[1]), hypot(x[2], x[3]));
        const double want[4] = {-w * x[1], w * x[0], -w * x[3], w * x[2]};
        for (int c = 0; c < 4; c++)
            assert_true(fabs(dx[c] - want[c]) < 1e-10 * scale);
        const double te = motor_steady_torque(&m, s);
        assert_true(fabs(motor_torque(&m, x) - te) < 1e-9 * fmax(fabs(te), M_N));
        motor_point_t pt;
        motor_operating_point(&m, s, &pt);
        assert_true(fabs(pt.torque - te) < 1e-9 * fmax(fabs(te), M_N));
        assert_true(rel(motor_stator_current(&m, x), pt.current) < 1e-9);
        assert_true(rel(pt.line_current, sqrt(3.0) * pt.current) < 1e-12);
        /* input = copper losses + mechanical power in a steady state */
        assert_true(fabs(pt.power_in - pt.loss_stator - pt.loss_rotor - pt.power_mech) <
                    1e-9 * fabs(pt.power_in));
    }
}

/* ---- (2) the paper's form ---- */

static void mat3_mul(const double a[9], const double b[9], double c[9])
{
    for (int r = 0; r < 3; r++)
        for (int k = 0; k < 3; k++) {
            c[r * 3 + k] = 0;
            for (int j = 0; j < 3; j++)
                c[r * 3 + k] += a[r * 3 + j] * b[j * 3 + k];
        }
}

/* 4x4 alpha-beta inductance matrix of the six-winding phase model, power-
 * invariant Clarke on both sides (rotor in its own frame), built from the
 * phase matrices alone: stator self L1, stator mutual -M/2, rotor likewise
 * with L2, stator-rotor M cos(g + (k - j) 2pi/3). Also the zero-sequence
 * inductance of the stator. */
static void phase_model_ab(const motor_params_t *m, double theta, double L4[16], double *l0)
{
    const double g = m->p * theta, a = 2.0 * PI / 3.0;
    const double c23 = sqrt(2.0 / 3.0), h = sqrt(3.0) / 2.0;
    const double C[6] = {c23, -0.5 * c23, -0.5 * c23, 0, h * c23, -h * c23}; /* 2x3 */
    double blocks[4][9];                                                     /* ss, sr, rs, rr */
    for (int j = 0; j < 3; j++)
        for (int k = 0; k < 3; k++) {
            blocks[0][j * 3 + k] = j == k ? m->L1 : -0.5 * m->M;
            blocks[3][j * 3 + k] = j == k ? m->L2 : -0.5 * m->M;
            blocks[1][j * 3 + k] = m->M * cos(g + (k - j) * a);
            blocks[2][k * 3 + j] = blocks[1][j * 3 + k];
        }
    for (int b = 0; b < 4; b++) {
        const int r0 = (b / 2) * 2, c0 = (b % 2) * 2;
        for (int r = 0; r < 2; r++)
            for (int c = 0; c < 2; c++) {
                double s = 0;
                for (int j = 0; j < 3; j++)
                    for (int k = 0; k < 3; k++)
                        s += C[r * 3 + j] * blocks[b][j * 3 + k] * C[c * 3 + k];
                L4[(r0 + r) * 4 + c0 + c] = s;
            }
    }
    double tmp[9], ones[9];
    for (int k = 0; k < 9; k++)
        ones[k] = 1.0 / 3.0; /* c0 c0^T, c0 = [1 1 1] / sqrt 3 */
    mat3_mul(blocks[0], ones, tmp);
    *l0 = tmp[0] + tmp[3] + tmp[6]; /* c0^T Lss c0 = trace(Lss c0 c0^T) */
}

static void solve4(double a[16], double b[4])
{
    for (int c = 0; c < 4; c++) {
        int piv = c;
        for (int r = c + 1; r < 4; r++)
            if (fabs(a[r * 4 + c]) > fabs(a[piv * 4 + c]))
                piv = r;
        for (int k = 0; k < 4; k++) {
            double t = a[c * 4 + k];
            a[c * 4 + k] = a[piv * 4 + k];
            a[piv * 4 + k] = t;
        }
        double t = b[c];
        b[c] = b[piv];
        b[piv] = t;
        for (int r = 0; r < 4; r++) {
            if (r == c)
                continue;
            const double f = a[r * 4 + c] / a[c * 4 + c];
            for (int k = 0; k < 4; k++)
                a[r * 4 + k] -= f * a[c * 4 + k];
            b[r] -= f * b[c];
        }
    }
    for (int r = 0; r < 4; r++)
        b[r] /= a[r * 4 + r];
}

/* a deterministic generator for the random states (xorshift64) */
static double uniform(unsigned long long *s)
{
    *s ^= *s << 13;
    *s ^= *s >> 7;
    *s ^= *s << 17;
    return (double)(*s >> 11) / 9007199254740992.0;
}

static void test_phase_model_is_eq6(void **state)
{
    (void)state;
    motor_params_t m;
    motor_reference(&m);
    unsigned long long seed = 0x9e3779b97f4a7c15ULL;
    for (int n = 0; n < 50; n++) {
        const double th = 20.0 * uniform(&seed) - 10.0;
        const double c = cos(m.p * th), s = sin(m.p * th);
        const double ls = m.L1 + 0.5 * m.M, lr = m.L2 + 0.5 * m.M, lm = 1.5 * m.M;
        /* eq. (6)'s first matrix as printed */
        const double L6[16] = {ls,     0,      lm * c, -lm * s, 0,       ls,     lm * s, lm * c,
                               lm * c, lm * s, lr,     0,       -lm * s, lm * c, 0,      lr};
        double L4[16], l0;
        phase_model_ab(&m, th, L4, &l0);
        for (int k = 0; k < 16; k++)
            assert_true(fabs(L4[k] - L6[k]) < 1e-12 * ls);
        assert_true(fabs(l0 - (m.L1 - m.M)) < 1e-12 * ls); /* zero sequence = leakage */
    }
    /* balanced phase voltages U cos(wt - k 2pi/3) -> sqrt(3/2) U [cos, sin] */
    const double t = 0.0123, w = 2.0 * PI * m.f0 * t, c23 = sqrt(2.0 / 3.0);
    double ua = m.U * cos(w), ub = m.U * cos(w - 2 * PI / 3), uc = m.U * cos(w - 4 * PI / 3);
    double u[2];
    motor_voltage(&m, t, u);
    assert_true(fabs(c23 * (ua - 0.5 * ub - 0.5 * uc) - u[0]) < 1e-10 * m.U);
    assert_true(fabs(c23 * sqrt(3.0) / 2.0 * (ub - uc) - u[1]) < 1e-10 * m.U);
}

/* (2) eq. (6) with the p factors restored == motor_derivs after rotation;
 * the derivative of (6) is checked against dL/dtheta of the phase model. */
static void test_park_equivalence(void **state)
{
    (void)state;
    motor_params_t m;
    motor_reference(&m);
    const double ls = m.L1 + 0.5 * m.M, lr = m.L2 + 0.5 * m.M, lm = 1.5 * m.M;
    const double D = ls * lr - lm * lm;
    unsigned long long seed = 0x243f6a8885a308d3ULL;
    double printed_dev = 0;
    for (int n = 0; n < 200; n++) {
        double i[4];
        for (int k = 0; k < 4; k++)
            i[k] = 400.0 * uniform(&seed) - 200.0; /* A */
        const double th = 20.0 * uniform(&seed) - 10.0;
        const double om = 400.0 * uniform(&seed) - 100.0; /* rad/s */
        const double t = uniform(&seed);

        double didt[4];
        assert_int_equal(motor_park_derivs(&m, MOTOR_PARK_CORRECTED, t, th, om, i, didt), 0);

        /* independent: L(theta) di/dt = u - R i - Omega dL/dtheta i from the
         * phase model, dL/dtheta by central differences */
        double L4[16], Lp[16], Lm_[16], l0, u[2];
        phase_model_ab(&m, th, L4, &l0);
        const double h = 1e-6;
        phase_model_ab(&m, th + h, Lp, &l0);
        phase_model_ab(&m, th - h, Lm_, &l0);
        motor_voltage(&m, t, u);
        double b[4] = {u[0] - m.R1 * i[0], u[1] - m.R1 * i[1], -m.R2 * i[2], -m.R2 * i[3]};
        for (int r = 0; r < 4; r++)
            for (int k = 0; k < 4; k++)
                b[r] -= om * (Lp[r * 4 + k] - Lm_[r * 4 + k]) / (2 * h) * i[k];
        solve4(L4, b);
        double scale = 0;
        for (int r = 0; r < 4; r++)
            scale = fmax(scale, fabs(b[r]));
        for (int r = 0; r < 4; r++)
            assert_true(fabs(didt[r] - b[r]) < 1e-6 * scale);

        /* the same state in the stator frame */
        double x[4], dx[4];
        motor_state_from_park(&m, th, i, x);
        motor_derivs(&m, t, x, om, dx);
        /* stator current derivative: i_s = (Lr psi_s - Lm psi_r) / D */
        for (int c = 0; c < 2; c++) {
            const double dis = (lr * dx[c] - lm * dx[2 + c]) / D;
            assert_true(fabs(dis - didt[c]) < 1e-9 * scale);
        }
        /* rotor: d/dt (Rot(p theta) i_r) = Rot (di_r/dt + p Omega J i_r) */
        const double cg = cos(m.p * th), sg = sin(m.p * th), wr = m.p * om;
        const double va = didt[2] - wr * i[3], vb = didt[3] + wr * i[2];
        const double dra = cg * va - sg * vb, drb = sg * va + cg * vb;
        assert_true(fabs((ls * dx[2] - lm * dx[0]) / D - dra) < 1e-9 * scale);
        assert_true(fabs((ls * dx[3] - lm * dx[1]) / D - drb) < 1e-9 * scale);
        /* torque (7) */
        const double t7 = motor_park_torque(&m, th, i), tx = motor_torque(&m, x);
        assert_true(fabs(t7 - tx) < 1e-9 * fmax(fabs(t7), M_N));
        /* and the currents come back */
        double ix[4];
        motor_currents(&m, x, ix);
        assert_true(fabs(hypot(ix[0], ix[1]) - hypot(i[0], i[1])) < 1e-9 * 200);
        assert_true(fabs(hypot(ix[2], ix[3]) - hypot(i[2], i[3])) < 1e-9 * 200);

        /* the matrix as printed (no p in row 2's motional terms) is different */
        double dp[4];
        assert_int_equal(motor_park_derivs(&m, MOTOR_PARK_AS_PRINTED, t, th, om, i, dp), 0);
        for (int r = 0; r < 4; r++)
            printed_dev = fmax(printed_dev, fabs(dp[r] - didt[r]) / scale);
    }
    assert_true(printed_dev > 1e-2);
}

/* (3) the reference motor at the catalogue's rated point. */
static void test_reference_rated_point(void **state)
{
    (void)state;
    motor_params_t m;
    motor_reference(&m);
    assert_int_equal(motor_check(&m), 0);
    const double s = rated_slip(&m);
    assert_true(fabs(s - 35.0 / 1500.0) < 1e-12);
    assert_true(rel(motor_steady_torque(&m, s), M_N) < 0.005);
    assert_true(rel(motor_breakdown_torque(&m, NULL) / M_N, 2.8) < 0.02);
    motor_point_t pt;
    motor_operating_point(&m, s, &pt);
    assert_true(fabs(pt.power_factor - 0.90) < 0.02);
    /* the breakdown is a maximum of the torque-slip curve */
    double sb;
    const double tb = motor_breakdown_torque(&m, &sb);
    assert_true(motor_steady_torque(&m, sb * 0.99) < tb);
    assert_true(motor_steady_torque(&m, sb * 1.01) < tb);
    assert_true(rel(motor_steady_torque(&m, sb), tb) < 1e-12);
}

/* (4) zero torque at synchronous speed, generating above it. */
static void test_synchronous_and_generator(void **state)
{
    (void)state;
    motor_params_t m;
    motor_reference(&m);
    assert_true(motor_steady_torque(&m, 0.0) == 0.0);
    assert_true(fabs(ode_mean_torque(&m, 0.0, 1.0)) < 1e-6 * M_N);
    assert_true(motor_steady_torque(&m, 1e-4) > 0.0);
    const double gen[] = {-0.005, -0.02333, -0.2};
    for (int k = 0; k < 3; k++) {
        const double te = motor_steady_torque(&m, gen[k]);
        assert_true(te < 0.0);
        const double to = ode_mean_torque(&m, gen[k], 1.0);
        assert_true(to < 0.0);
        assert_true(fabs(to - te) < 0.005 * fmax(fabs(te), M_N));
    }
    motor_point_t pt;
    motor_operating_point(&m, -0.02333, &pt);
    assert_true(pt.power_in < 0.0); /* it feeds the network */
}

/* (5) refitting reproduces the literals of motor_reference. */
static void test_fit_reproduces_reference(void **state)
{
    (void)state;
    motor_fit_target_t t;
    motor_fit_target_reference(&t);
    motor_params_t f, r;
    motor_fit_report_t rep;
    assert_int_equal(motor_fit(&t, &f, &rep), 0);
    motor_reference(&r);
    print_message("motor_fit (reference targets), %d iterations, max rel miss %.1e:\n"
                  "  U = %.17g; f0 = %g; p = %d;\n  R1 = %.17g; R2 = %.17g;\n"
                  "  L1 = %.17g; L2 = %.17g; M = %.17g;\n",
                  rep.iterations, rep.max_rel_error, f.U, f.f0, f.p, f.R1, f.R2, f.L1, f.L2, f.M);
    const double w = 2.0 * PI * f.f0;
    print_message(
        "  X1sigma %.4f ohm, X2sigma %.4f ohm, Xm %.3f ohm (w (L1-M), w (L2-M), w 3M/2)\n",
        w * (f.L1 - f.M), w * (f.L2 - f.M), w * 1.5 * f.M);
    print_message("  rated   s %.5f: T %.3f N m, I %.2f A phase / %.2f A line, cos phi %.4f, "
                  "eta %.4f (copper only), P_in %.0f W, P_cu %.0f + %.0f W\n",
                  rep.rated.slip, rep.rated.torque, rep.rated.current, rep.rated.line_current,
                  rep.rated.power_factor, rep.rated.efficiency, rep.rated.power_in,
                  rep.rated.loss_stator, rep.rated.loss_rotor);
    print_message("  breakdown %.2f N m = %.4f x at s %.4f (%.0f rpm)\n", rep.torque_breakdown,
                  rep.torque_breakdown / t.torque_rated, rep.slip_breakdown,
                  motor_speed_of_slip(&f, rep.slip_breakdown) * 60 / (2 * PI));
    print_message("  start   T %.2f N m = %.3f x, I %.1f A phase / %.1f A line = %.2f x rated, "
                  "cos phi %.3f\n",
                  rep.start.torque, rep.start.torque / t.torque_rated, rep.start.current,
                  rep.start.line_current, rep.start.current / rep.rated.current,
                  rep.start.power_factor);
    /* quasi-static run-up on the steady curve, for orientation only: the
     * paper's 0.78 kg m^2 and load M_n Omega / Omega_n (eq. 8 without steps) */
    const double J = 0.78, wn = t.speed_rated * 2 * PI / 60, dt = 1e-4;
    double om = 0, tt = 0;
    while (om < 0.95 * wn && tt < 10) {
        om += dt * (motor_steady_torque(&f, motor_slip_of_speed(&f, om)) - M_N * om / wn) / J;
        tt += dt;
    }
    print_message("  quasi-static run-up, J 0.78 kg m^2, load M_n Omega/Omega_n: 95 %% of "
                  "1465 rpm after %.2f s\n",
                  tt);
    /* what a single cage would need for the catalogue's 2.7 x at standstill */
    double klo = 1.0, khi = 7.0;
    for (int k = 0; k < 60; k++) {
        motor_params_t g = f;
        g.R2 = 0.5 * (klo + khi) * f.R2;
        if (motor_steady_torque(&g, 1.0) < 2.7 * t.torque_rated)
            klo = 0.5 * (klo + khi);
        else
            khi = 0.5 * (klo + khi);
    }
    print_message("  2.7 x starting torque with these leakages needs R2' x %.2f at standstill\n",
                  klo);
    assert_true(rep.max_rel_error < 1e-10);
    assert_true(f.U == r.U && f.f0 == r.f0 && f.p == r.p && f.R1 == r.R1);
    assert_true(rel(f.R2, r.R2) < 1e-9);
    assert_true(rel(f.L1, r.L1) < 1e-9);
    assert_true(rel(f.L2, r.L2) < 1e-9);
    assert_true(rel(f.M, r.M) < 1e-9);
    /* fixed leakage ratio */
    assert_true(rel((f.L2 - f.M) / (f.L1 - f.M), t.leakage_ratio) < 1e-12);
}

static void test_fit_rejects(void **state)
{
    (void)state;
    motor_fit_target_t t, bad;
    motor_params_t out;
    memset(&out, 0, sizeof out);
    motor_fit_target_reference(&t);
    bad = t;
    bad.speed_rated = 1500.0; /* synchronous: no slip */
    assert_int_equal(motor_fit(&bad, &out, NULL), TD_EINVAL);
    bad = t;
    bad.breakdown_ratio = 0.9;
    assert_int_equal(motor_fit(&bad, &out, NULL), TD_EINVAL);
    bad = t;
    bad.power_factor = 1.2;
    assert_int_equal(motor_fit(&bad, &out, NULL), TD_EINVAL);
    assert_int_equal(motor_fit(NULL, &out, NULL), TD_EINVAL);
    /* unreachable: a breakdown torque this high needs a negative leakage */
    bad = t;
    bad.breakdown_ratio = 60.0;
    assert_int_equal(motor_fit(&bad, &out, NULL), TD_ENOCONV);
    assert_true(out.R2 == 0.0); /* untouched on failure */
}

static void test_check(void **state)
{
    (void)state;
    motor_params_t m, b;
    motor_reference(&m);
    assert_int_equal(motor_check(&m), 0);
    assert_int_equal(motor_check(NULL), TD_EINVAL);
    b = m;
    b.p = 0;
    assert_int_equal(motor_check(&b), TD_EINVAL);
    b = m;
    b.R2 = 0;
    assert_int_equal(motor_check(&b), TD_EINVAL);
    b = m;
    b.L1 = 0.9 * m.M; /* negative leakage */
    assert_int_equal(motor_check(&b), TD_EINVAL);
    b = m;
    b.L1 = b.L2 = b.M; /* no leakage at all: L singular */
    assert_int_equal(motor_check(&b), TD_EINVAL);
    double i[4] = {1, 2, 3, 4}, d[4];
    assert_int_equal(motor_park_derivs(&b, MOTOR_PARK_CORRECTED, 0, 0.3, 10, i, d), TD_EINVAL);
    assert_true(rel(motor_slip_of_speed(&m, motor_speed_of_slip(&m, 0.37)), 0.37) < 1e-14);
}

/* (6) power balance along a transient: input work = copper losses +
 * mechanical work + magnetic energy, integrated with the same RK4. */
static double speed_profile(const motor_params_t *m, double t)
{
    /* a run-up with a superimposed torsional-like oscillation */
    const double ws = 2.0 * PI * m->f0 / m->p;
    return ws * (0.9 * (1.0 - exp(-t / 0.15)) + 0.05 * sin(2.0 * PI * 4.883 * t));
}

static void bal_derivs(const motor_params_t *m, double t, const double z[7], double dz[7])
{
    const double om = speed_profile(m, t);
    double i[4], u[2];
    motor_derivs(m, t, z, om, dz);
    motor_currents(m, z, i);
    motor_voltage(m, t, u);
    dz[4] = u[0] * i[0] + u[1] * i[1];                                                 /* input */
    dz[5] = m->R1 * (i[0] * i[0] + i[1] * i[1]) + m->R2 * (i[2] * i[2] + i[3] * i[3]); /* copper */
    dz[6] = motor_torque(m, z) * om; /* mechanical */
}

static void test_power_balance(void **state)
{
    (void)state;
    motor_params_t m;
    motor_reference(&m);
    double z[7] = {0, 0, 0, 0, 0, 0, 0};
    const double dt = 1e-5;
    const long n = lround(0.4 / dt);
    double k1[7], k2[7], k3[7], k4[7], y[7], worst = 0;
    for (long k = 0; k < n; k++) {
        const double t = k * dt;
        bal_derivs(&m, t, z, k1);
        for (int c = 0; c < 7; c++)
            y[c] = z[c] + 0.5 * dt * k1[c];
        bal_derivs(&m, t + 0.5 * dt, y, k2);
        for (int c = 0; c < 7; c++)
            y[c] = z[c] + 0.5 * dt * k2[c];
        bal_derivs(&m, t + 0.5 * dt, y, k3);
        for (int c = 0; c < 7; c++)
            y[c] = z[c] + dt * k3[c];
        bal_derivs(&m, t + dt, y, k4);
        for (int c = 0; c < 7; c++)
            z[c] += dt / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c]);
        if ((k + 1) % 1000 == 0) {
            const double miss = z[4] - z[5] - z[6] - motor_magnetic_energy(&m, z);
            worst = fmax(worst, fabs(miss) / fabs(z[4]));
        }
    }
    print_message("power balance over 0.4 s: E_in %.1f J, copper %.1f J, mechanical %.1f J, "
                  "magnetic %.1f J, worst relative miss %.1e\n",
                  z[4], z[5], z[6], motor_magnetic_energy(&m, z), worst);
    assert_true(z[4] > 1000.0 && z[6] > 100.0);
    assert_true(worst < 1e-6);
}

/* motor_derivs_u with a caller's voltage u against the stator-frame equations
 * of motor.h, built forwards from chosen currents (so that the test does not
 * share the inversion psi -> i with the code):
 *   psi_s = Ls i_s + Lm i_r, psi_r = Lm i_s + Lr i_r,
 *   dpsi_s/dt = u - R1 i_s, dpsi_r/dt = -R2 i_r + p w J psi_r,
 * Ls = L1 + M/2, Lr = L2 + M/2, Lm = 3M/2. The code recovers the currents
 * from x, which costs cond([Ls Lm; Lm Lr]) ~ (Ls + Lr)^2 / (Ls Lr - Lm^2)
 * (a few hundred for the reference motor's leakage) roundings: 1e-11 of the
 * terms' scale leaves a wide margin and still catches any wrong term. */
static void test_derivs_u(void **state)
{
    (void)state;
    motor_params_t m;
    motor_reference(&m);
    const double Ls = m.L1 + 0.5 * m.M, Lr = m.L2 + 0.5 * m.M, Lm = 1.5 * m.M;
    const double cur[3][4] = {{30.0, -12.0, -25.0, 8.0}, {-5.0, 40.0, 3.0, -38.0}, {0, 0, 0, 0}};
    const double us[3][2] = {{400.0, -250.0}, {-10.0, 690.0}, {123.0, 45.0}};
    const double ws[3] = {0.0, 150.0, -40.0};
    for (int c = 0; c < 3; c++)
        for (int k = 0; k < 3; k++) {
            const double *i = cur[c], *u = us[k], w = ws[(c + k) % 3];
            double x[4] = {Ls * i[0] + Lm * i[2], Ls * i[1] + Lm * i[3],
                           Lm * i[0] + Lr * i[2], Lm * i[1] + Lr * i[3]};
            double e[4] = {u[0] - m.R1 * i[0], u[1] - m.R1 * i[1],
                           -m.R2 * i[2] - m.p * w * x[3], -m.R2 * i[3] + m.p * w * x[2]};
            double d[4];
            motor_derivs_u(&m, u, x, w, d);
            double scale = hypot(u[0], u[1]) + (m.R1 + m.R2) * (fabs(i[0]) + fabs(i[1]) + fabs(i[2]) + fabs(i[3])) +
                           m.p * fabs(w) * (fabs(x[2]) + fabs(x[3])) + 1.0;
            for (int r = 0; r < 4; r++)
                assert_true(fabs(d[r] - e[r]) < 1e-11 * scale);
        }

    /* the voltage enters the stator rows with unit gain and nothing else:
     * changing u changes dpsi_s/dt by exactly the change (up to one
     * rounding of each difference) and leaves the rotor rows bit-identical */
    const double x[4] = {0.8, -0.3, 0.75, -0.2}, ua[2] = {300.0, -100.0}, ub[2] = {-50.0, 420.0};
    double da[4], db[4];
    motor_derivs_u(&m, ua, x, 140.0, da);
    motor_derivs_u(&m, ub, x, 140.0, db);
    for (int r = 0; r < 2; r++)
        assert_true(fabs((da[r] - db[r]) - (ua[r] - ub[r])) < 1e-12 * 500.0);
    assert_true(da[2] == db[2] && da[3] == db[3]);

    /* DC at standstill is an equilibrium: u constant, w = 0, i_s = u / R1,
     * i_r = 0 (psi_s = Ls u / R1, psi_r = Lm u / R1) gives dx/dt = 0 */
    const double u0[2] = {20.0, -35.0};
    double xe[4] = {Ls * u0[0] / m.R1, Ls * u0[1] / m.R1, Lm * u0[0] / m.R1, Lm * u0[1] / m.R1};
    double de[4];
    motor_derivs_u(&m, u0, xe, 0.0, de);
    for (int r = 0; r < 4; r++)
        assert_true(fabs(de[r]) < 1e-11 * hypot(u0[0], u0[1]));

    /* with the supply's own voltage it is motor_derivs (which is defined so) */
    for (int k = 0; k < 5; k++) {
        double t = 0.0037 * k, u[2], d1[4], d2[4];
        motor_voltage(&m, t, u);
        motor_derivs_u(&m, u, x, 150.0, d1);
        motor_derivs(&m, t, x, 150.0, d2);
        for (int r = 0; r < 4; r++)
            assert_true(d1[r] == d2[r]);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_torque_slip_ode),
        cmocka_unit_test(test_steady_state_phasors),
        cmocka_unit_test(test_phase_model_is_eq6),
        cmocka_unit_test(test_park_equivalence),
        cmocka_unit_test(test_reference_rated_point),
        cmocka_unit_test(test_synchronous_and_generator),
        cmocka_unit_test(test_fit_reproduces_reference),
        cmocka_unit_test(test_fit_rejects),
        cmocka_unit_test(test_check),
        cmocka_unit_test(test_power_balance),
        cmocka_unit_test(test_derivs_u),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
