/* Electromechanical simulation against the paper's start-up, energy
 * conservation and balance, FEM/hybrid agreement, the actuator lag, and the
 * quasi-static load sharing. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "common/err.h"
#include "model/fem.h"
#include "model/hybrid.h"
#include "model/sim.h"

static plant_t ref(void)
{
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    return p;
}

static sim_t *make(const plant_t *p, const sim_config_t *c)
{
    char why[256] = "";
    sim_t *s = sim_create(p, c, why, sizeof why);
    if (!s)
        fail_msg("sim_create: %s", why);
    return s;
}

typedef struct {
    double t95;            /* drive speed first >= 95 % of 1465 rpm, s */
    double in_max, out_max; /* max |shaft torque| over the run, N m */
    double in_mean, out_mean, in_min, in_max_late; /* over t >= t_late */
} run_t;

static run_t run(sim_t *s, double duration, double t_late, double c_cmd)
{
    run_t r = {.t95 = -1};
    double dt = 0, sum_in = 0, sum_out = 0;
    long n_late = 0;
    r.in_min = INFINITY;
    r.in_max_late = -INFINITY;
    sim_frame_t f;
    for (;;) {
        assert_int_equal(sim_step(s, c_cmd), 0);
        sim_frame(s, &f);
        if (dt == 0)
            dt = f.t;
        if (r.t95 < 0 && f.drive_speed_rpm >= 0.95 * 1465)
            r.t95 = f.t;
        r.in_max = fmax(r.in_max, fabs(f.shaft_in_torque_Nm));
        r.out_max = fmax(r.out_max, fabs(f.shaft_out_torque_Nm));
        if (f.t >= t_late) {
            sum_in += f.shaft_in_torque_Nm;
            sum_out += f.shaft_out_torque_Nm;
            r.in_min = fmin(r.in_min, f.shaft_in_torque_Nm);
            r.in_max_late = fmax(r.in_max_late, f.shaft_in_torque_Nm);
            n_late++;
        }
        if (f.t >= duration - 0.5 * dt)
            break;
    }
    r.in_mean = sum_in / n_late;
    r.out_mean = sum_out / n_late;
    return r;
}

/* The reference drive reaches nominal speed in about 1 s (paper, Fig. 6b),
 * and the shaft torques then oscillate about the quasi-static level: M_n on
 * the input shaft, kappa M_n on the output (k = 1, a = 1, rigid housing). */
static void test_startup_and_quasi_static(void **state)
{
    (void)state;
    plant_t p = ref();
    sim_config_t c;
    sim_config_default(&c);
    c.housing = CHAIN_HOUSING_RIGID;
    sim_t *s = make(&p, &c);
    run_t r = run(s, 5.0, 3.0, 0.0);
    assert_true(r.t95 >= 0.8 && r.t95 <= 1.2);
    assert_true(fabs(r.in_mean / 143.0 - 1.0) < 0.05);
    assert_true(fabs(r.out_mean / (4.25 * r.in_mean) - 1.0) < 0.02);
    /* oscillation stays near the quasi-static level: within +-40 % of M_n */
    assert_true(r.in_min > 0.6 * 143 && r.in_max_late < 1.4 * 143);
    /* the start-up transient is far larger than the nominal level */
    assert_true(r.in_max > 2.5 * 143);
    sim_destroy(s);
}

/* k = 0.425: the square wave at half of f1 drives the sub-harmonic
 * resonance (paper Fig. 7): steady-state peaks far above those at k = 1.
 * Paper: about 4 M_n (input) and 15 M_n (output); docs/simulation.md gives
 * what the model reaches and why. */
static void test_subharmonic_resonance(void **state)
{
    (void)state;
    plant_t p = ref();
    sim_config_t c;
    sim_config_default(&c);
    c.housing = CHAIN_HOUSING_RIGID;
    run_t r[2];
    const double k[2] = {1.0, 0.425};
    for (int i = 0; i < 2; i++) {
        c.load.k = k[i];
        sim_t *s = make(&p, &c);
        run(s, 3.0, 3.0, 0.0); /* start-up */
        r[i] = run(s, 8.0, 0.0, 0.0); /* steady state, t in (3, 8] */
        sim_destroy(s);
    }
    assert_true(r[1].in_max > 2.0 * r[0].in_max);
    assert_true(r[1].out_max > 2.0 * r[0].out_max);
    assert_true(r[1].in_max / 143 > 3.0 && r[1].in_max / 143 < 5.0);
    assert_true(r[1].out_max / 143 > 12.0 && r[1].out_max / 143 < 18.0);
}

/* The default step is converged: halving it changes the peak shaft torques
 * of the start-up by less than 0.5 % (the study is in docs/simulation.md). */
static void test_step_convergence(void **state)
{
    (void)state;
    plant_t p = ref();
    sim_config_t c;
    sim_config_default(&c);
    c.load.k = 0.425;
    run_t r[2];
    double dt = c.dt;
    for (int i = 0; i < 2; i++) {
        c.dt = dt / (1 << i);
        sim_t *s = make(&p, &c);
        r[i] = run(s, 3.0, 2.0, 0.0);
        sim_destroy(s);
    }
    assert_true(fabs(r[0].in_max / r[1].in_max - 1) < 5e-3);
    assert_true(fabs(r[0].out_max / r[1].out_max - 1) < 5e-3);
}

/* FEM (215 rods) and hybrid (modes below 1000 Hz) agree on the start-up's
 * peak shaft torques within 2 %. */
static void test_fem_matches_hybrid(void **state)
{
    (void)state;
    plant_t p = ref();
    sim_config_t c;
    sim_config_default(&c);
    run_t r[2];
    for (int m = 0; m < 2; m++) {
        c.model = m ? SIM_FEM : SIM_HYBRID;
        sim_t *s = make(&p, &c);
        r[m] = run(s, 2.0, 1.5, 0.0);
        sim_destroy(s);
    }
    assert_true(fabs(r[1].in_max / r[0].in_max - 1) < 0.02);
    assert_true(fabs(r[1].out_max / r[0].out_max - 1) < 0.02);
    assert_true(fabs(r[1].t95 - r[0].t95) < 0.01);
}

/* With a large housing damping the hybrid model's shaft torques converge
 * only through the static correction of the left-out modes: 7 modes then
 * agree with FEM (without it they read 40 % low at c = 5000 N s/m). */
static void test_damped_hybrid_matches_fem(void **state)
{
    (void)state;
    plant_t p = ref();
    p.gears[0].damping = 5000.0;
    sim_config_t c;
    sim_config_default(&c);
    c.load.k = 0.425;
    run_t r[2];
    for (int m = 0; m < 2; m++) {
        c.model = m ? SIM_FEM : SIM_HYBRID;
        sim_t *s = make(&p, &c);
        r[m] = run(s, 4.0, 3.0, 5000.0);
        sim_destroy(s);
    }
    assert_true(fabs(r[0].in_max / r[1].in_max - 1) < 0.01);
    assert_true(fabs(r[0].out_max / r[1].out_max - 1) < 0.01);
    assert_true(fabs(r[0].in_min / r[1].in_min - 1) < 0.02);
}

/* Undamped, unloaded, unpowered: energy conserved to 1e-6 over 10 s. */
static void test_energy_conservation(void **state)
{
    (void)state;
    plant_t p = ref();
    sim_config_t c;
    sim_config_default(&c);
    c.motor_on = c.load_on = c.voigt_on = false;
    for (int m = 0; m < 2; m++) {
        c.model = m ? SIM_FEM : SIM_HYBRID;
        double duration = 10.0;
        sim_t *s = make(&p, &c);
        int n = sim_n_dof(s);
        assert_int_equal(sim_set_speed(s, 1465.0), 0);
        /* add vibration: a 5 rad/s kick on mode 1 (hybrid) or on the motor
         * rotor's nodes (FEM: the first 20 coordinates, smooth in x) */
        double *q = calloc((size_t)n, sizeof *q), *v = calloc((size_t)n, sizeof *v);
        sim_get_state(s, q, v);
        for (int i = m ? 0 : 1; i < (m ? 20 : 2); i++)
            v[i] += 5.0;
        assert_int_equal(sim_set_state(s, q, v), 0);
        free(q);
        free(v);
        sim_energy_t e0, e1;
        sim_frame_t f0, f;
        sim_frame(s, &f0);
        sim_energy(s, &e0);
        double E0 = e0.kinetic + e0.potential;
        long steps = lround(duration / c.dt);
        for (long i = 0; i < steps; i++)
            assert_int_equal(sim_step(s, 0.0), 0);
        sim_energy(s, &e1);
        sim_frame(s, &f);
        double E1 = e1.kinetic + e1.potential;
        assert_true(E0 > 0);
        assert_true(fabs(E1 / E0 - 1) < 1e-6);
        double w0 = f0.drive_speed_rpm * M_PI / 30;
        assert_true(E0 - 0.5 * plant_reduced_inertia(&p) * w0 * w0 > 0.5); /* it vibrates */
        /* the rigid-body speed is a decoupled mode: it keeps its value */
        assert_true(fabs(f.drive_speed_rpm / f0.drive_speed_rpm - 1) < 1e-6);
        sim_destroy(s);
    }
}

/* With motor, load, Voigt and housing damping: work in = dissipated + stored. */
static void test_energy_balance(void **state)
{
    (void)state;
    plant_t p = ref();
    sim_config_t c;
    sim_config_default(&c);
    c.track_energy = true;
    c.load.k = 0.425;
    for (int m = 0; m < 2; m++) {
        c.model = m ? SIM_FEM : SIM_HYBRID;
        sim_t *s = make(&p, &c);
        for (int i = 0; i < 2000; i++) /* 1 s: start-up, commanded damping changing */
            assert_int_equal(sim_step(s, i < 1000 ? 200.0 : 1500.0), 0);
        sim_energy_t e;
        sim_energy(s, &e);
        double stored = e.kinetic + e.potential;
        double in = e.work_motor + e.work_load;
        assert_true(e.work_motor > 0 && e.work_load < 0 && e.dissipated > 0);
        /* exact for average acceleration up to round-off, which the FEM's
         * stiffest modes (w dt >> 1) amplify */
        assert_true(fabs(in - e.dissipated - stored) < (m ? 1e-6 : 1e-9) * e.work_motor);
        sim_destroy(s);
    }
}

/* MR fluid: first-order lag towards the clipped command. */
static void test_actuator_lag(void **state)
{
    (void)state;
    plant_t p = ref();
    sim_config_t c;
    sim_config_default(&c);
    c.dt = 1e-4;
    sim_t *s = make(&p, &c);
    const plant_gear_t *g = &p.gears[0];
    sim_frame_t f;
    long n = lround(g->lag / c.dt);
    for (long i = 0; i < n; i++)
        sim_step(s, 1000.0);
    sim_frame(s, &f);
    assert_true(fabs(f.damping_Nspm - 1000.0 * (1 - exp(-1.0))) < 1e-6 * 1000);
    for (long i = 0; i < 20 * n; i++)
        sim_step(s, 1e9); /* clipped to c_max */
    sim_frame(s, &f);
    assert_true(fabs(f.damping_Nspm - g->c_max) < 1e-3);
    for (long i = 0; i < 20 * n; i++)
        sim_step(s, -50.0); /* clipped to c_min: never negative damping */
    sim_frame(s, &f);
    assert_true(f.damping_Nspm >= g->c_min && f.damping_Nspm < g->c_min + 1e-3);
    /* after 40 lags (e^-40 of the step left) the damping is the command itself:
     * no decay through the subnormals towards 0 */
    for (long i = 0; i < 20 * n; i++)
        sim_step(s, g->c_min);
    sim_frame(s, &f);
    assert_true(f.damping_Nspm == g->c_min);
    assert_true(fpclassify(f.damping_Nspm) != FP_SUBNORMAL);
    for (long i = 0; i < 20 * n; i++)
        sim_step(s, 0.0); /* the command of mode off, clipped to c_min */
    sim_frame(s, &f);
    assert_true(f.damping_Nspm == g->c_min);
    /* the housing reaction the load cell sees is K0 phi + C0 phi' */
    double c0 = g->actuators * g->arm_radius * g->arm_radius * f.damping_Nspm;
    assert_true(fabs(f.housing_torque_Nm - (g->K0 * f.housing_angle_rad + c0 * f.housing_rate_rads)) <
                1e-9 * (1 + fabs(f.housing_torque_Nm)));
    sim_destroy(s);
}

/* The load can change under a running drive; bad loads are refused. */
static void test_set_load(void **state)
{
    (void)state;
    plant_t p = ref();
    sim_config_t c;
    sim_config_default(&c);
    sim_t *s = make(&p, &c);
    for (int i = 0; i < 4000; i++)
        sim_step(s, 0.0);
    load_t l = c.load;
    l.a = 0.0; /* smooth load: the torque follows the speed */
    assert_int_equal(sim_set_load(s, &l), 0);
    for (int i = 0; i < 4000; i++)
        sim_step(s, 0.0);
    sim_frame_t f;
    sim_frame(s, &f);
    double wn = 1465 * M_PI / 30, ratio = sim_tool_ratio(s);
    double expect = 143.0 / ratio / (wn * ratio) * f.tool_speed_rpm * M_PI / 30;
    assert_true(fabs(f.load_torque_Nm - expect) < 1e-6 * expect);
    l.k = -1;
    assert_int_equal(sim_set_load(s, &l), TD_EINVAL);
    sim_destroy(s);
}

/* Bad configurations are refused with a reason. */
static void test_bad_config(void **state)
{
    (void)state;
    plant_t p = ref();
    sim_config_t c;
    char why[256];
    sim_config_default(&c);
    c.dt = 0;
    assert_null(sim_create(&p, &c, why, sizeof why));
    assert_non_null(strstr(why, "dt"));
    sim_config_default(&c);
    c.load.k = -1;
    assert_null(sim_create(&p, &c, why, sizeof why));
    assert_non_null(strstr(why, "load"));
    sim_config_default(&c);
    p.has_motor = false;
    assert_null(sim_create(&p, &c, why, sizeof why));
    assert_non_null(strstr(why, "motor"));
    /* shafts too stiff for the hybrid model: its reason, not a bare code; the FEM runs them */
    p = ref();
    for (int e = 0; e < p.n_elements; e++)
        if (p.elements[e].kind == PLANT_SHAFT)
            p.elements[e].G *= 1e10;
    char w2[400] = "";
    sim_config_default(&c);
    assert_null(sim_create(&p, &c, w2, sizeof w2));
    assert_non_null(strstr(w2, "hybrid: mode 1 at "));
    assert_non_null(strstr(w2, "not resolved at working precision"));
    assert_non_null(strstr(w2, "use the FEM model"));
    assert_null(strstr(w2, "value out of range"));
    c.model = SIM_FEM;
    sim_t *s = sim_create(&p, &c, w2, sizeof w2);
    if (!s)
        fail_msg("FEM on stiff shafts: %s", w2);
    sim_destroy(s);
}

/* sim_system is the plant's assembled system: for FEM the fem.h matrices of
 * the same plant, mesh and housing (copied, so equal to the bit), C zero with
 * Voigt off, b the unit vector on phi_R (NULL for a rigid housing), fm of
 * unit total, fl the tool node's row, c0 = n R^2 c of the current actuator
 * damping; for the hybrid model the modal equations (4) of hybrid_eigen's
 * modes below mode_fmax: M = diag(modal masses), K = diag(M_k w_k^2), C the
 * Voigt inner products, b the housing modal displacements, fl the modes at
 * the tool. The borrowed pointers stay the same across steps. */
static void test_system(void **state)
{
    (void)state;
    plant_t p = ref();
    p.gears[0].damping = 800.0;
    const plant_gear_t *g = &p.gears[0];
    const double c0_scale = g->actuators * g->arm_radius * g->arm_radius;
    for (int hs = 0; hs < 2; hs++) {
        chain_housing_t housing = hs ? CHAIN_HOUSING_ELASTIC : CHAIN_HOUSING_RIGID;
        for (int voigt = 0; voigt < 2; voigt++) {
            sim_config_t c;
            sim_config_default(&c);
            c.model = SIM_FEM;
            c.housing = housing;
            c.voigt_on = voigt;
            sim_t *s = make(&p, &c);
            fem_t *f = fem_create(&p, housing, c.mesh_size, NULL);
            assert_non_null(f);
            sim_system_t sys;
            sim_system(s, &sys);
            const int n = fem_n_dof(f);
            assert_int_equal(sys.n, n);
            assert_int_equal(sim_n_dof(s), n);
            const double *M = fem_mass(f), *K = fem_stiffness(f), *C = fem_damping(f);
            for (int i = 0; i < n * n; i++) {
                assert_true(sys.M[i] == M[i]);
                assert_true(sys.K[i] == K[i]);
                assert_true(sys.C[i] == (voigt ? C[i] : 0.0));
            }
            const chain_t *ch = fem_chain(f);
            if (hs) {
                assert_non_null(sys.b);
                for (int i = 0; i < n; i++)
                    assert_true(sys.b[i] == (i == ch->housing_red[0] ? 1.0 : 0.0));
                assert_true(sys.c0 == c0_scale * 800.0);
            } else {
                assert_null(sys.b);
                assert_true(sys.c0 == 0.0);
            }
            /* the motor torque is distributed with unit total (16 ulp of the
             * sum), the tool load acts on the tool's node alone */
            double sum = 0.0;
            int tool_red = ch->nodes[ch->junction_left[p.bodies[p.tool].at]].red[0];
            for (int i = 0; i < n; i++) {
                sum += sys.fm[i];
                assert_true(sys.fl[i] == (i == tool_red ? 1.0 : 0.0));
            }
            assert_true(fabs(sum - 1.0) < 16 * 2.2e-16 * n);
            /* c0 follows the actuator's lag; the pointers are borrowed */
            if (hs) {
                const double *Mp = sys.M;
                sim_frame_t fr;
                for (int k = 0; k < 3; k++)
                    assert_int_equal(sim_step(s, 2000.0), 0);
                sim_frame(s, &fr);
                sim_system(s, &sys);
                assert_true(fr.damping_Nspm > 800.0 && fr.damping_Nspm < 2000.0);
                assert_true(sys.c0 == c0_scale * fr.damping_Nspm);
                assert_true(sys.M == Mp);
            }
            fem_destroy(f);
            sim_destroy(s);
        }
    }

    /* hybrid: the modal system */
    sim_config_t c;
    sim_config_default(&c);
    c.housing = CHAIN_HOUSING_ELASTIC;
    sim_t *s = make(&p, &c);
    hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_ELASTIC, NULL);
    assert_non_null(h);
    modes_t m;
    assert_int_equal(hybrid_eigen(h, c.mode_fmax, &m), 0);
    sim_system_t sys;
    sim_system(s, &sys);
    const int n = m.n_modes;
    assert_int_equal(sys.n, n);
    assert_true(n >= 3);
    const chain_t *ch = hybrid_chain(h);
    const int tool = ch->junction_left[p.bodies[p.tool].at];
    for (int i = 0; i < n; i++) {
        double w = 2.0 * M_PI * m.freq_hz[i];
        for (int j = 0; j < n; j++) {
            double mij = i == j ? m.modal_mass[i] : 0.0, kij = i == j ? m.modal_mass[i] * w * w : 0.0;
            assert_true(sys.M[i * n + j] == mij);
            /* w^2 formed in another order in the code: a few ulp */
            assert_true(fabs(sys.K[i * n + j] - kij) <= 1e-15 * kij);
            double cij = hybrid_inner_voigt(h, &m, i, j);
            assert_true(fabs(sys.C[i * n + j] - cij) <= 1e-15 * fabs(cij));
        }
        assert_true(sys.b[i] == m.housing[i * PLANT_MAX_GEARS]);
        assert_true(sys.fl[i] == m.u_full[(size_t)i * m.n_full + tool]);
    }
    assert_true(sys.K[0] == 0.0); /* the rigid-body mode: exactly 0 Hz */
    assert_true(sys.c0 == c0_scale * 800.0);
    modes_free(&m);
    hybrid_destroy(h);
    sim_destroy(s);
}

/* sim_steps counts the steps taken since creation; setting the state or the
 * speed does not step. Each step advances the frame time by dt. */
static void test_steps(void **state)
{
    (void)state;
    plant_t p = ref();
    sim_config_t c;
    sim_config_default(&c);
    c.housing = CHAIN_HOUSING_RIGID;
    sim_t *s = make(&p, &c);
    assert_true(sim_steps(s) == 0);
    sim_frame_t f;
    for (long k = 1; k <= 25; k++) {
        assert_int_equal(sim_step(s, 0.0), 0);
        assert_true(sim_steps(s) == k);
        sim_frame(s, &f);
        /* t accumulates dt by addition: k roundings of at most half an ulp */
        assert_true(fabs(f.t - k * c.dt) <= k * 2.2e-16 * f.t);
    }
    assert_int_equal(sim_set_speed(s, 1000.0), 0);
    assert_true(sim_steps(s) == 25);
    assert_int_equal(sim_step(s, 0.0), 0);
    assert_true(sim_steps(s) == 26);
    sim_destroy(s);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_startup_and_quasi_static),
        cmocka_unit_test(test_subharmonic_resonance),
        cmocka_unit_test(test_step_convergence),
        cmocka_unit_test(test_fem_matches_hybrid),
        cmocka_unit_test(test_damped_hybrid_matches_fem),
        cmocka_unit_test(test_energy_conservation),
        cmocka_unit_test(test_energy_balance),
        cmocka_unit_test(test_actuator_lag),
        cmocka_unit_test(test_set_load),
        cmocka_unit_test(test_bad_config),
        cmocka_unit_test(test_system),
        cmocka_unit_test(test_steps),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
