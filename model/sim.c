/* Electromechanical simulation: both mechanical models as plain second-order
 * data, Newmark for the mechanics, RK4 for the motor fluxes, staggered
 * extrapolation between them (paper section 3, last paragraph). */
#include "sim.h"

#include <lapacke.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
#include "fem.h"
#include "hybrid.h"
#include "motor.h"
#include "newmark.h"

/* A sparse view of a dense row: FEM load and output rows touch few nodes. */
typedef struct {
    int nnz;
    int *idx;
    double *val;
} sparse_t;

struct sim {
    plant_t plant;
    sim_config_t cfg;
    int n;
    double *M, *C, *K;       /* dense n x n, row-major */
    double *b;               /* housing direction (NULL: rigid housing) */
    double *fm, *fl;         /* motor (distributed, unit total) and tool load vectors */
    double *r_in, *r_out;    /* shaft torque rows: torque = r.q + tau r.v */
    double tau_in, tau_out;
    double rho_in[3], rho_out[3]; /* static correction of the shaft torques for the modes the
                                   * hybrid model leaves out, per unit motor torque, retarding
                                   * torque and housing torque (0 for FEM) */
    double *q_rigid;         /* rigid-body motion at unit motor speed */
    double *p_rigid;         /* M q_rigid / (q_rigid^T M q_rigid): drive speed = p_rigid . v */
    double *q, *v, *a;
    double *F, *tmp, *q_old, *v_old;
    sparse_t sfm, sfl, sb, sin_, sout, spr; /* sparse views of fm, fl, b, r_in, r_out, p_rigid */
    newmark_t *nm;
    double x[4];             /* motor fluxes (motor.h) */
    double ph[2];            /* supply phasor [cos, sin](2 pi f0 t) */
    double rot[2];           /* its rotation over half a step */
    double u_amp;            /* sqrt(3/2) U, V */
    double t;
    double T_el, T_el_prev;  /* electromagnetic torque at t_n, t_n-1 */
    double T_used, Mr_used;  /* torques that entered the last step's equilibrium */
    double Mr;               /* retarding torque at the current state */
    double ratio;            /* tool / motor speed in rigid motion */
    double c;                /* actual per-actuator damping, N s/m */
    double c0_scale;         /* C0 = c0_scale * c = n R^2 c */
    double K0;
    long steps;
    sim_energy_t en;
};

void sim_config_default(sim_config_t *c)
{
    memset(c, 0, sizeof *c);
    c->model = SIM_HYBRID;
    c->housing = CHAIN_HOUSING_PLANT;
    c->dt = 5e-4;
    c->mode_fmax = 1000.0;
    load_default(&c->load);
    c->motor_on = true;
    c->load_on = true;
    c->voigt_on = true;
}

static double dot(const double *x, const double *y, int n)
{
    double s = 0.0;
    for (int i = 0; i < n; i++)
        s += x[i] * y[i];
    return s;
}

static int sparse_of(const double *d, int n, sparse_t *sp)
{
    sp->nnz = 0;
    if (!d)
        return 0;
    for (int i = 0; i < n; i++)
        sp->nnz += d[i] != 0.0;
    sp->idx = malloc((size_t)(sp->nnz ? sp->nnz : 1) * sizeof *sp->idx);
    sp->val = malloc((size_t)(sp->nnz ? sp->nnz : 1) * sizeof *sp->val);
    if (!sp->idx || !sp->val)
        return TD_ENOMEM;
    for (int i = 0, k = 0; i < n; i++)
        if (d[i] != 0.0) {
            sp->idx[k] = i;
            sp->val[k++] = d[i];
        }
    return 0;
}

static void sparse_free(sparse_t *sp)
{
    free(sp->idx);
    free(sp->val);
}

static double spdot(const sparse_t *sp, const double *x)
{
    double s = 0.0;
    for (int k = 0; k < sp->nnz; k++)
        s += sp->val[k] * x[sp->idx[k]];
    return s;
}

/* Adds v times full node i's reduced coefficients to the row r. */
static void row_add_node(const chain_t *ch, int i, double v, double *r)
{
    for (int p = 0; p < 2; p++)
        if (ch->nodes[i].red[p] >= 0)
            r[ch->nodes[i].red[p]] += v * ch->nodes[i].coef[p];
}

static double rotor_length(const plant_t *p)
{
    double l = 0.0;
    for (int e = 0; e < p->n_elements; e++)
        if (p->elements[e].motor)
            l += p->elements[e].length;
    return l;
}

/* FEM: reduced nodal coordinates (eq. 5). */
static int build_fem(sim_t *s, char *why, size_t wl)
{
    const char *w = NULL;
    fem_t *f = fem_create(&s->plant, s->cfg.housing, s->cfg.mesh_size, &w);
    if (!f) {
        td_why(why, wl, "%s", w ? w : "out of memory");
        return TD_EINVAL;
    }
    const chain_t *ch = fem_chain(f);
    const plant_t *p = &ch->plant;
    int n = s->n = fem_n_dof(f);
    size_t nn = (size_t)n * n;
    s->M = malloc(nn * sizeof(double));
    s->C = calloc(nn, sizeof(double));
    s->K = malloc(nn * sizeof(double));
    s->fm = calloc((size_t)n, sizeof(double));
    s->fl = calloc((size_t)n, sizeof(double));
    s->r_in = calloc((size_t)n, sizeof(double));
    s->r_out = calloc((size_t)n, sizeof(double));
    s->q_rigid = calloc((size_t)n, sizeof(double));
    if (p->n_gears > 0 && ch->housing_red[0] >= 0 && (s->b = calloc((size_t)n, sizeof(double))))
        s->b[ch->housing_red[0]] = 1.0;
    if (!s->M || !s->C || !s->K || !s->fm || !s->fl || !s->r_in || !s->r_out || !s->q_rigid ||
        (p->n_gears > 0 && ch->housing_red[0] >= 0 && !s->b)) {
        fem_destroy(f);
        return TD_ENOMEM;
    }
    memcpy(s->M, fem_mass(f), nn * sizeof(double));
    memcpy(s->K, fem_stiffness(f), nn * sizeof(double));
    if (s->cfg.voigt_on)
        memcpy(s->C, fem_damping(f), nn * sizeof(double));
    double lr = rotor_length(p);
    for (int m = 0; m < ch->n_members; m++) {
        const chain_member_t *mb = &ch->members[m];
        if (!mb->spring && p->elements[mb->elem].motor) { /* consistent load of a uniform torque */
            row_add_node(ch, mb->a, 0.5 * mb->len / lr, s->fm);
            row_add_node(ch, mb->b, 0.5 * mb->len / lr, s->fm);
        }
    }
    row_add_node(ch, ch->junction_left[p->bodies[p->tool].at], 1.0, s->fl);
    const int tm[2] = {p->tm_input, p->tm_output};
    double *rows[2] = {s->r_in, s->r_out}, *taus[2] = {&s->tau_in, &s->tau_out};
    for (int i = 0; i < 2; i++) { /* the member at the middle of the torque-meter */
        const chain_member_t *mb =
            &ch->members[ch->elem_first_member[tm[i]] + ch->elem_members[tm[i]] / 2];
        row_add_node(ch, mb->b, -mb->gj / mb->len, rows[i]);
        row_add_node(ch, mb->a, mb->gj / mb->len, rows[i]);
        *taus[i] = s->cfg.voigt_on ? mb->tau : 0.0;
    }
    for (int i = 0; i < ch->n_full; i++) {
        const chain_node_t *nd = &ch->nodes[i];
        bool sun = nd->gear >= 0 && ch->sun_full[nd->gear] == i;
        if (nd->kind == NODE_SHAFT && !sun && nd->red[0] >= 0)
            s->q_rigid[nd->red[0]] = plant_speed_ratio(p, nd->elem);
    }
    fem_destroy(f);
    return 0;
}

/* Static correction (mode-acceleration idea) of the hybrid model's shaft
 * torques: the modes above mode_fmax respond quasi-statically to the loads,
 * and a torque-meter reading converges slowly in the modes (a large housing
 * damping torque, in particular, twists the shafts through many of them).
 * The exact quasi-static torque per unit load comes from the continuous
 * model's static stiffness C(0) with inertia relief; the truncated modal sum
 * is subtracted; the difference rho is added to every reading. */
static int static_correction(sim_t *s, hybrid_t *h, const modes_t *m)
{
    const chain_t *ch = hybrid_chain(h);
    const plant_t *p = &ch->plant;
    const int nr = ch->n_red, n = s->n;
    size_t nn = (size_t)nr * nr;
    double *Ks = malloc(nn * sizeof *Ks), *A = malloc(nn * sizeof *A);
    double *qr = calloc((size_t)nr, sizeof *qr), *mv = calloc((size_t)nr, sizeof *mv);
    double *f = calloc((size_t)nr, sizeof *f), *uf = calloc((size_t)ch->n_full, sizeof *uf);
    lapack_int *piv = malloc((size_t)nr * sizeof *piv);
    int rc = TD_ENOMEM;
    if (!Ks || !A || !qr || !mv || !f || !uf || !piv)
        goto out;
    hybrid_char_matrix(h, 0.0, Ks);
    /* rigid-body motion (mode 0) in reduced coordinates, and its inertia forces */
    for (int i = 0; i < ch->n_full; i++) {
        const chain_node_t *nd = &ch->nodes[i];
        if (nd->red[0] >= 0 && nd->red[1] < 0 && nd->coef[0] == 1.0)
            qr[nd->red[0]] = m->u_full[i];
    }
    memset(A, 0, nn * sizeof *A);
    chain_add_lumped(ch, A, NULL);
    for (int e = 0; e < ch->n_members; e++) { /* uniform inertia load: half to each end */
        const chain_member_t *mb = &ch->members[e];
        if (!mb->spring) {
            chain_scatter1(ch, mb->a, 0.5 * mb->rhoj * mb->len, A);
            chain_scatter1(ch, mb->b, 0.5 * mb->rhoj * mb->len, A);
        }
    }
    for (int i = 0; i < nr; i++)
        mv[i] = dot(A + (size_t)i * nr, qr, nr);
    double jr = dot(qr, mv, nr), mm = dot(mv, mv, nr), tr = 0.0;
    for (int i = 0; i < nr; i++)
        tr += Ks[(size_t)i * nr + i];
    /* Ks + (tr / n) mv mv^T / |mv|^2: regular, and equal to Ks on loads orthogonal to qr */
    for (int i = 0; i < nr; i++)
        for (int j = 0; j < nr; j++)
            A[(size_t)i * nr + j] = Ks[(size_t)i * nr + j] + tr / nr * mv[i] * mv[j] / mm;
    rc = TD_ELAPACK;
    if (LAPACKE_dgetrf(LAPACK_ROW_MAJOR, nr, nr, A, nr, piv) != 0)
        goto out;
    double lr = rotor_length(p);
    const int tms[2] = {p->tm_input, p->tm_output};
    for (int load = 0; load < 3; load++) {
        memset(f, 0, (size_t)nr * sizeof *f);
        const double *modal = load == 0 ? s->fm : (load == 1 ? s->fl : s->b);
        if (load == 2 && !s->b)
            continue;
        if (load == 0) {
            for (int e = 0; e < ch->n_members; e++)
                if (!ch->members[e].spring && p->elements[ch->members[e].elem].motor) {
                    row_add_node(ch, ch->members[e].a, 0.5 * ch->members[e].len / lr, f);
                    row_add_node(ch, ch->members[e].b, 0.5 * ch->members[e].len / lr, f);
                }
        } else if (load == 1) {
            row_add_node(ch, ch->junction_left[p->bodies[p->tool].at], 1.0, f);
        } else {
            f[ch->housing_red[0]] = 1.0;
        }
        double a = dot(qr, f, nr) / jr; /* rigid-body acceleration: inertia relief */
        for (int i = 0; i < nr; i++)
            f[i] -= a * mv[i];
        if (LAPACKE_dgetrs(LAPACK_ROW_MAJOR, 'N', nr, 1, A, nr, piv, f, 1) != 0)
            goto out;
        chain_expand(ch, f, uf);
        for (int t = 0; t < 2; t++) {
            const chain_member_t *mb = &ch->members[tms[t]];
            double exact = -mb->gj * (uf[mb->b] - uf[mb->a]) / mb->len, trunc = 0.0;
            const double *row = t ? s->r_out : s->r_in;
            for (int k = 1; k < n; k++)
                trunc += row[k] * modal[k] / s->K[(size_t)k * n + k];
            (t ? s->rho_out : s->rho_in)[load] = exact - trunc;
        }
    }
    rc = 0;
out:
    free(Ks), free(A), free(qr), free(mv), free(f), free(uf), free(piv);
    return rc;
}

/* Hybrid: coupled modal equations (4) on the modes below mode_fmax. */
static int build_hybrid(sim_t *s, char *why, size_t wl)
{
    const char *w = NULL;
    hybrid_t *h = hybrid_create(&s->plant, s->cfg.housing, &w);
    if (!h) {
        td_why(why, wl, "%s", w ? w : "out of memory");
        return TD_EINVAL;
    }
    modes_t m;
    char hw[320] = "";
    int rc = hybrid_eigen_why(h, s->cfg.mode_fmax, &m, hw, sizeof hw);
    if (rc) {
        if (hw[0]) /* the model's reason, e.g. shafts too stiff for it (TD_ERANGE) */
            td_why(why, wl, "%s", hw);
        else
            td_why(why, wl, "hybrid eigen analysis failed: %s", td_strerror(rc));
        hybrid_destroy(h);
        return rc;
    }
    const chain_t *ch = hybrid_chain(h);
    const plant_t *p = &ch->plant;
    int n = s->n = m.n_modes;
    size_t nn = (size_t)n * n;
    s->M = calloc(nn, sizeof(double));
    s->C = calloc(nn, sizeof(double));
    s->K = calloc(nn, sizeof(double));
    s->fm = calloc((size_t)n, sizeof(double));
    s->fl = calloc((size_t)n, sizeof(double));
    s->r_in = calloc((size_t)n, sizeof(double));
    s->r_out = calloc((size_t)n, sizeof(double));
    s->q_rigid = calloc((size_t)n, sizeof(double));
    bool elastic = p->n_gears > 0 && ch->housing_red[0] >= 0;
    if (elastic)
        s->b = calloc((size_t)n, sizeof(double));
    if (!s->M || !s->C || !s->K || !s->fm || !s->fl || !s->r_in || !s->r_out || !s->q_rigid ||
        (elastic && !s->b)) {
        rc = TD_ENOMEM;
        goto out;
    }
    double lr = rotor_length(p);
    int tool = ch->junction_left[p->bodies[p->tool].at];
    for (int k = 0; k < n; k++) {
        double w2 = 4.0 * M_PI * M_PI * m.freq_hz[k] * m.freq_hz[k];
        s->M[k * n + k] = m.modal_mass[k];
        s->K[k * n + k] = m.modal_mass[k] * w2;
        if (s->cfg.voigt_on)
            for (int j = 0; j < n; j++)
                s->C[k * n + j] = hybrid_inner_voigt(h, &m, k, j);
        if (elastic)
            s->b[k] = m.housing[k * PLANT_MAX_GEARS];
        s->fl[k] = m.u_full[(size_t)k * m.n_full + tool];
        for (int e = 0; e < p->n_elements; e++) { /* mean of the mode over the rotor: Simpson */
            if (!p->elements[e].motor)
                continue;
            const int np = 64;
            double l = p->elements[e].length, acc = 0.0;
            for (int q = 0; q <= np; q++)
                acc += (q == 0 || q == np ? 1 : (q % 2 ? 4 : 2)) * hybrid_value(h, &m, k, e, l * q / np);
            s->fm[k] += acc * l / (3.0 * np) / lr;
        }
        s->r_in[k] = -p->elements[p->tm_input].G * p->elements[p->tm_input].J_E *
                     hybrid_slope(h, &m, k, p->tm_input, 0.5 * p->elements[p->tm_input].length);
        s->r_out[k] = -p->elements[p->tm_output].G * p->elements[p->tm_output].J_E *
                      hybrid_slope(h, &m, k, p->tm_output, 0.5 * p->elements[p->tm_output].length);
    }
    s->tau_in = s->cfg.voigt_on ? p->elements[p->tm_input].tau : 0.0;
    s->tau_out = s->cfg.voigt_on ? p->elements[p->tm_output].tau : 0.0;
    s->q_rigid[0] = 1.0 / s->fm[0]; /* mode 0 is the rigid-body mode */
    if (!s->cfg.no_static_correction && (rc = static_correction(s, h, &m)) != 0)
        td_why(why, wl, "static correction: %s", td_strerror(rc));
out:
    modes_free(&m);
    hybrid_destroy(h);
    return rc;
}

/* Equilibrium load at the current state with the given torques. */
static void load_vector(sim_t *s, double t_el, double m_r)
{
    memset(s->F, 0, (size_t)s->n * sizeof *s->F);
    for (int k = 0; k < s->sfm.nnz; k++)
        s->F[s->sfm.idx[k]] += t_el * s->sfm.val[k];
    for (int k = 0; k < s->sfl.nnz; k++)
        s->F[s->sfl.idx[k]] -= m_r * s->sfl.val[k];
}

static double retarding(const sim_t *s, double theta_r, double omega_r)
{
    return s->cfg.load_on ? load_torque(&s->cfg.load, s->ratio, theta_r, omega_r) : 0.0;
}

sim_t *sim_create(const plant_t *p, const sim_config_t *cfg, char *why, size_t why_len)
{
    td_why(why, why_len, "out of memory");
    if (!(cfg->dt > 0) || !(cfg->dt <= 0.01)) {
        td_why(why, why_len, "dt: must be in (0, 0.01] s, got %g", cfg->dt);
        return NULL;
    }
    if (cfg->load_on && load_check(&cfg->load)) {
        td_why(why, why_len, "load: k > 0, a >= 0, M_n > 0 and nominal speed > 0 required");
        return NULL;
    }
    if (cfg->motor_on && !p->has_motor) {
        td_why(why, why_len, "plant has no \"motor\" object");
        return NULL;
    }
    sim_t *s = calloc(1, sizeof *s);
    if (!s)
        return NULL;
    s->plant = *p;
    s->cfg = *cfg;
    s->ratio = plant_speed_ratio(p, p->bodies[p->tool].at);
    s->ph[0] = 1.0; /* switched on at t = 0: u = sqrt(3/2) U [cos, sin](2 pi f0 t) */
    if (p->has_motor) {
        s->rot[0] = cos(M_PI * p->motor.f0 * cfg->dt);
        s->rot[1] = sin(M_PI * p->motor.f0 * cfg->dt);
        s->u_amp = sqrt(1.5) * p->motor.U;
    }
    if (p->n_gears > 0) {
        const plant_gear_t *g = &p->gears[0];
        s->c0_scale = g->actuators * g->arm_radius * g->arm_radius;
        s->c = g->damping;
        s->K0 = g->K0;
    }
    int rc = cfg->model == SIM_FEM ? build_fem(s, why, why_len) : build_hybrid(s, why, why_len);
    if (rc)
        goto out_destroy;
    int n = s->n;
    s->q = calloc((size_t)n, sizeof(double));
    s->v = calloc((size_t)n, sizeof(double));
    s->a = calloc((size_t)n, sizeof(double));
    s->F = calloc((size_t)n, sizeof(double));
    s->tmp = calloc((size_t)n, sizeof(double));
    s->q_old = calloc((size_t)n, sizeof(double));
    s->v_old = calloc((size_t)n, sizeof(double));
    if (!s->q || !s->v || !s->a || !s->F || !s->tmp || !s->q_old || !s->v_old)
        goto out_destroy;
    s->p_rigid = calloc((size_t)n, sizeof(double));
    if (!s->p_rigid)
        goto out_destroy;
    double jr = 0.0;
    for (int i = 0; i < n; i++) {
        s->p_rigid[i] = dot(s->M + (size_t)i * n, s->q_rigid, n);
        jr += s->q_rigid[i] * s->p_rigid[i];
    }
    for (int i = 0; i < n; i++)
        s->p_rigid[i] /= jr;
    if (sparse_of(s->fm, n, &s->sfm) || sparse_of(s->fl, n, &s->sfl) || sparse_of(s->b, n, &s->sb) ||
        sparse_of(s->r_in, n, &s->sin_) || sparse_of(s->r_out, n, &s->sout) ||
        sparse_of(s->p_rigid, n, &s->spr))
        goto out_destroy;
    s->nm = newmark_create(n, s->M, s->C, s->K, cfg->dt, s->b);
    if (!s->nm) {
        td_why(why, why_len, "cannot factorise the effective matrix");
        goto out_destroy;
    }
    if (sim_set_state(s, s->q, s->v))
        goto out_destroy;
    return s;
out_destroy:
    sim_destroy(s);
    return NULL;
}

void sim_destroy(sim_t *s)
{
    if (!s)
        return;
    newmark_destroy(s->nm);
    sparse_free(&s->sfm), sparse_free(&s->sfl), sparse_free(&s->sb);
    sparse_free(&s->sin_), sparse_free(&s->sout), sparse_free(&s->spr);
    free(s->M), free(s->C), free(s->K), free(s->b), free(s->fm), free(s->fl);
    free(s->r_in), free(s->r_out), free(s->q_rigid), free(s->p_rigid);
    free(s->q), free(s->v), free(s->a), free(s->F), free(s->tmp), free(s->q_old), free(s->v_old);
    free(s);
}

int sim_n_dof(const sim_t *s) { return s->n; }

int sim_set_load(sim_t *s, const load_t *l)
{
    if (load_check(l))
        return TD_EINVAL;
    s->cfg.load = *l;
    return 0;
}

void sim_system(const sim_t *s, sim_system_t *sys)
{
    sys->n = s->n;
    sys->M = s->M;
    sys->C = s->C;
    sys->K = s->K;
    sys->b = s->b;
    sys->fm = s->fm;
    sys->fl = s->fl;
    sys->r_in = s->r_in;
    sys->r_out = s->r_out;
    sys->c0 = s->b ? s->c0_scale * s->c : 0.0;
}
double sim_tool_ratio(const sim_t *s) { return s->ratio; }
long sim_steps(const sim_t *s) { return s->steps; }

static double c0_of(const sim_t *s) { return s->c0_scale * s->c; }

int sim_set_state(sim_t *s, const double *q, const double *v)
{
    if (q != s->q)
        memcpy(s->q, q, (size_t)s->n * sizeof *q);
    if (v != s->v)
        memcpy(s->v, v, (size_t)s->n * sizeof *v);
    s->Mr = retarding(s, spdot(&s->sfl, s->q), spdot(&s->sfl, s->v));
    s->T_used = s->cfg.motor_on ? s->T_el : 0.0;
    s->Mr_used = s->Mr;
    load_vector(s, s->T_used, s->Mr_used);
    return newmark_init_accel(s->nm, s->F, c0_of(s), s->q, s->v, s->a);
}

int sim_set_speed(sim_t *s, double motor_rpm)
{
    double w = motor_rpm * M_PI / 30.0;
    for (int i = 0; i < s->n; i++) {
        s->q[i] = 0.0;
        s->v[i] = w * s->q_rigid[i];
    }
    return sim_set_state(s, s->q, s->v);
}

/* RK4 over [t, t + h] with the rotor speed linear from w0 to w1; the supply
 * voltage comes from the phasor, rotated by half steps (no libm call). */
static void motor_advance(sim_t *s, double h, double w0, double w1)
{
    const motor_params_t *m = &s->plant.motor;
    double k1[4], k2[4], k3[4], k4[4], y[4], wm = 0.5 * (w0 + w1), *x = s->x;
    double *ph = s->ph, c = s->rot[0], sn = s->rot[1];
    double u0[2] = {s->u_amp * ph[0], s->u_amp * ph[1]};
    double p1[2] = {ph[0] * c - ph[1] * sn, ph[0] * sn + ph[1] * c};
    double p2[2] = {p1[0] * c - p1[1] * sn, p1[0] * sn + p1[1] * c};
    double g = 1.5 - 0.5 * (p2[0] * p2[0] + p2[1] * p2[1]); /* keep |phasor| = 1 */
    ph[0] = g * p2[0];
    ph[1] = g * p2[1];
    double uh[2] = {s->u_amp * p1[0], s->u_amp * p1[1]}, u1[2] = {s->u_amp * ph[0], s->u_amp * ph[1]};
    motor_derivs_u(m, u0, x, w0, k1);
    for (int i = 0; i < 4; i++)
        y[i] = x[i] + 0.5 * h * k1[i];
    motor_derivs_u(m, uh, y, wm, k2);
    for (int i = 0; i < 4; i++)
        y[i] = x[i] + 0.5 * h * k2[i];
    motor_derivs_u(m, uh, y, wm, k3);
    for (int i = 0; i < 4; i++)
        y[i] = x[i] + h * k3[i];
    motor_derivs_u(m, u1, y, w1, k4);
    for (int i = 0; i < 4; i++)
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
}

int sim_step(sim_t *s, double c_cmd)
{
    const int n = s->n;
    const double h = s->cfg.dt;
    const plant_t *p = &s->plant;
    const double c0_n = s->b ? c0_of(s) : 0.0; /* housing damping that held at t_n */
    /* actuator: clip, then the fluid's first-order lag, exact over the step */
    if (p->n_gears > 0) {
        const plant_gear_t *g = &p->gears[0];
        double cc = c_cmd < g->c_min ? g->c_min : (c_cmd > g->c_max ? g->c_max : c_cmd);
        if (!isfinite(cc))
            cc = g->c_min;
        s->c = cc + (s->c - cc) * exp(-h / g->lag);
        /* within 1e-10 of the command the lag is over: the state takes the command
         * exactly, instead of decaying towards 0 through the subnormals (7.4e-323
         * N s/m in mode off), which are slow to compute with and unreadable out */
        if (fabs(s->c - cc) <= 1e-10 * (1 + fabs(cc)))
            s->c = cc;
    }
    /* predicted torques at t_n+1 */
    double t_el = s->steps > 0 ? 2.0 * s->T_el - s->T_el_prev : s->T_el;
    if (!s->cfg.motor_on)
        t_el = 0.0;
    double th = spdot(&s->sfl, s->q), wr = spdot(&s->sfl, s->v), ar = spdot(&s->sfl, s->a);
    double m_r = retarding(s, th + h * wr + 0.5 * h * h * ar, wr + h * ar);
    double wm0 = spdot(&s->sfm, s->v);
    if (s->cfg.track_energy) {
        memcpy(s->q_old, s->q, (size_t)n * sizeof(double));
        memcpy(s->v_old, s->v, (size_t)n * sizeof(double));
    }
    double t_old = s->T_used, m_old = s->Mr_used;
    load_vector(s, t_el, m_r);
    int rc = newmark_step(s->nm, s->F, c0_of(s), s->q, s->v, s->a);
    if (rc)
        return rc;
    double wm1 = spdot(&s->sfm, s->v);
    if (s->cfg.motor_on)
        motor_advance(s, h, wm0, wm1);
    s->t += h;
    s->T_used = t_el;
    s->Mr_used = m_r;
    s->T_el_prev = s->T_el;
    s->T_el = s->cfg.motor_on ? motor_torque(&p->motor, s->x) : 0.0;
    s->Mr = retarding(s, spdot(&s->sfl, s->q), spdot(&s->sfl, s->v));
    s->steps++;
    if (!isfinite(s->T_el) || !isfinite(wm1))
        return TD_ERANGE;
    if (s->cfg.track_energy) { /* trapezoidal balance, exact for average acceleration */
        double dq_m = 0, dq_l = 0, dis = 0, bdq = 0, bv0 = 0, bv1 = 0;
        for (int i = 0; i < n; i++) {
            double dq = s->q[i] - s->q_old[i];
            dq_m += dq * s->fm[i];
            dq_l += dq * s->fl[i];
            if (s->b) {
                bdq += dq * s->b[i];
                bv0 += s->v_old[i] * s->b[i];
                bv1 += s->v[i] * s->b[i];
            }
        }
        for (int i = 0; i < n; i++)
            s->tmp[i] = 0.5 * (s->v_old[i] + s->v[i]);
        for (int i = 0; i < n; i++) {
            double dq = s->q[i] - s->q_old[i];
            dis += dq * dot(s->C + (size_t)i * n, s->tmp, n);
        }
        dis += 0.5 * bdq * (c0_n * bv0 + c0_of(s) * bv1);
        s->en.work_motor += 0.5 * dq_m * (t_old + t_el);
        s->en.work_load -= 0.5 * dq_l * (m_old + m_r);
        s->en.dissipated += dis;
    }
    return 0;
}

void sim_frame(const sim_t *s, sim_frame_t *f)
{
    const plant_t *p = &s->plant;
    memset(f, 0, sizeof *f);
    f->t = s->t;
    f->motor_speed_rpm = spdot(&s->sfm, s->v) * 30.0 / M_PI;
    f->tool_speed_rpm = spdot(&s->sfl, s->v) * 30.0 / M_PI;
    f->drive_speed_rpm = spdot(&s->spr, s->v) * 30.0 / M_PI;
    f->motor_torque_Nm = s->T_el;
    f->load_torque_Nm = s->Mr;
    double rate = s->b ? spdot(&s->sb, s->v) : 0.0;
    const double load[3] = {s->T_el, -s->Mr, -c0_of(s) * rate}; /* as they act on the shafts */
    f->shaft_in_torque_Nm = spdot(&s->sin_, s->q) + s->tau_in * spdot(&s->sin_, s->v);
    f->shaft_out_torque_Nm = spdot(&s->sout, s->q) + s->tau_out * spdot(&s->sout, s->v);
    for (int i = 0; i < 3; i++) {
        f->shaft_in_torque_Nm += s->rho_in[i] * load[i];
        f->shaft_out_torque_Nm += s->rho_out[i] * load[i];
    }
    if (s->b) {
        f->housing_angle_rad = spdot(&s->sb, s->q);
        f->housing_rate_rads = spdot(&s->sb, s->v);
        f->housing_torque_Nm = s->K0 * f->housing_angle_rad + c0_of(s) * f->housing_rate_rads;
    }
    f->damping_Nspm = p->n_gears > 0 ? s->c : 0.0;
    f->stator_current_A = s->cfg.motor_on ? motor_stator_current(&p->motor, s->x) : 0.0;
}

void sim_get_state(const sim_t *s, double *q, double *v)
{
    memcpy(q, s->q, (size_t)s->n * sizeof *q);
    memcpy(v, s->v, (size_t)s->n * sizeof *v);
}

void sim_energy(const sim_t *s, sim_energy_t *e)
{
    *e = s->en;
    const int n = s->n;
    double kin = 0.0, pot = 0.0, qr = dot(s->p_rigid, s->q, n);
    /* strain energy of q less its rigid-body part (K q_rigid = 0): the angles
     * grow without bound while the twist stays small, so this avoids the
     * cancellation in q^T K q */
    double *qe = s->tmp;
    for (int i = 0; i < n; i++)
        qe[i] = s->q[i] - qr * s->q_rigid[i];
    for (int i = 0; i < n; i++) {
        kin += 0.5 * s->v[i] * dot(s->M + (size_t)i * n, s->v, n);
        pot += 0.5 * qe[i] * dot(s->K + (size_t)i * n, qe, n);
    }
    e->kinetic = kin;
    e->potential = pot;
    e->magnetic = s->cfg.motor_on ? motor_magnetic_energy(&s->plant.motor, s->x) : 0.0;
}
