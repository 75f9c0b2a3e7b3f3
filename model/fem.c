/* FEM assembly and eigen analysis (paper eq. 5; consistent-mass rod elements). */
#include "fem.h"

#include <lapacke.h>
#include <stdbool.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

struct fem {
    chain_t *chain;
    int n;
    int n_rods;
    double *m, *k, *c;
};

fem_t *fem_create(const plant_t *p, chain_housing_t housing, double mesh_size, const char **why)
{
    if (mesh_size <= 0)
        mesh_size = p->mesh_size > 0 ? p->mesh_size : 0.01;
    int subdiv[PLANT_MAX_ELEMENTS];
    int rods = 0;
    for (int i = 0; i < p->n_elements; i++) {
        const plant_element_t *e = &p->elements[i];
        int s = 1;
        if (e->kind == PLANT_SHAFT) {
            s = e->fem_elements > 0 ? e->fem_elements : (int)lround(e->length / mesh_size);
            if (s < 1)
                s = 1;
            rods += s;
        }
        subdiv[i] = s;
    }
    fem_t *f = calloc(1, sizeof *f);
    if (!f)
        return NULL;
    f->chain = chain_create(p, housing, subdiv, why);
    if (!f->chain) {
        free(f);
        return NULL;
    }
    f->n = f->chain->n_red;
    f->n_rods = rods;
    size_t nn = (size_t)f->n * (size_t)f->n;
    f->m = calloc(nn, sizeof *f->m);
    f->k = calloc(nn, sizeof *f->k);
    f->c = calloc(nn, sizeof *f->c);
    if (!f->m || !f->k || !f->c) {
        fem_destroy(f);
        return NULL;
    }
    const chain_t *ch = f->chain;
    for (int i = 0; i < ch->n_members; i++) {
        const chain_member_t *mb = &ch->members[i];
        double ks = mb->spring ? mb->k : mb->gj / mb->len;
        double ke[4] = {ks, -ks, -ks, ks};
        double ce[4] = {mb->tau * ks, -mb->tau * ks, -mb->tau * ks, mb->tau * ks};
        chain_scatter2(ch, mb->a, mb->b, ke, f->k);
        chain_scatter2(ch, mb->a, mb->b, ce, f->c);
        if (!mb->spring) {
            double ms = mb->rhoj * mb->len / 6.0;
            double me[4] = {2 * ms, ms, ms, 2 * ms};
            chain_scatter2(ch, mb->a, mb->b, me, f->m);
        }
    }
    chain_add_lumped(ch, f->m, f->k);
    return f;
}

void fem_destroy(fem_t *f)
{
    if (!f)
        return;
    chain_destroy(f->chain);
    free(f->m);
    free(f->k);
    free(f->c);
    free(f);
}

const chain_t *fem_chain(const fem_t *f) { return f->chain; }
int fem_n_dof(const fem_t *f) { return f->n; }
int fem_n_rod_elements(const fem_t *f) { return f->n_rods; }
const double *fem_mass(const fem_t *f) { return f->m; }
const double *fem_stiffness(const fem_t *f) { return f->k; }
const double *fem_damping(const fem_t *f) { return f->c; }

/* ---- eigen analysis in strain coordinates ------------------------------
 * The reduced nodal coordinates are a bad basis for the low modes of a stiff
 * or light shaft: the pencil's largest eigenvalue (the mesh modes, about
 * 12 c^2 / h^2, or a nearly massless node) sets the absolute error of every
 * eigenvalue a dense solver returns, and rounding in the assembled K acts
 * like grounding springs of size eps k_shaft that lift the rigid-body mode.
 * Strain coordinates y = (rotation of the motor end, twist u_b - u_a of each
 * member in chain order, angle of each elastic housing) are the same space:
 * u = S y, S built by walking the chain (Willis, eq. 2a, at each sun:
 * theta_C = (theta_S + r phi_R) / kappa). In them the stiffness is exactly
 * diagonal, K_y = diag(0, k_member..., K0...), and the rigid-body mode is
 * exactly e_0; the mass M_y = S^T M S is dense and well scaled.
 * The pencil is then solved shifted and inverted, M_y x = mu (K_y + s M_y) x,
 * mu = 1 / (w^2 + s): the wanted modes are the largest mu, near 1/s, and the
 * mesh modes collect at mu -> 0 however stiff or light the shaft. */

static bool is_sun(const chain_t *ch, int i)
{
    int g = ch->nodes[i].gear;
    return g >= 0 && ch->sun_full[g] == i;
}

/* Full node i carries reduced coordinate ch->nodes[i].red[0] as its own
 * (every node but suns and rigid housings). */
static bool owns_coordinate(const chain_t *ch, int i)
{
    return !is_sun(ch, i) && ch->nodes[i].red[0] >= 0;
}

/* Strain index of each gear's housing angle (-1: rigid) into hy. Checks that
 * the chain is the tree the walk below assumes: node 0 starts it, each member
 * reaches one new node from a known one, a sun brings its carrier and housing,
 * only housings are grounded. Returns 0 or TD_EINVAL. done: n_full bytes. */
static int strain_layout(const chain_t *ch, int hy[PLANT_MAX_GEARS], char *done)
{
    int k = 1 + ch->n_members;
    for (int g = 0; g < ch->plant.n_gears; g++)
        hy[g] = ch->housing_red[g] >= 0 ? k++ : -1;
    if (k != ch->n_red || !owns_coordinate(ch, 0))
        return TD_EINVAL;
    memset(done, 0, (size_t)ch->n_full);
    done[0] = 1;
    for (int j = 0; j < ch->n_members; j++) {
        int a = ch->members[j].a, b = ch->members[j].b;
        if (!done[a] || done[b])
            return TD_EINVAL;
        done[b] = 1;
        if (is_sun(ch, b)) {
            int g = ch->nodes[b].gear, c = ch->carrier_full[g], h = ch->housing_full[g];
            if (done[c] || done[h])
                return TD_EINVAL;
            done[c] = done[h] = 1;
        }
    }
    for (int i = 0; i < ch->n_full; i++)
        if (!done[i] || (ch->nodes[i].stiffness != 0.0 && ch->nodes[i].kind != NODE_HOUSING))
            return TD_EINVAL;
    return 0;
}

/* uf = S y: full nodal angles from strain coordinates. */
static void strain_forward(const chain_t *ch, const int *hy, const double *y, double *uf)
{
    uf[0] = y[0];
    for (int j = 0; j < ch->n_members; j++) {
        int a = ch->members[j].a, b = ch->members[j].b;
        uf[b] = uf[a] + y[1 + j];
        if (is_sun(ch, b)) { /* Willis (2a) solved for the carrier */
            int g = ch->nodes[b].gear;
            double r = ch->plant.gears[g].r_rs, phi = hy[g] >= 0 ? y[hy[g]] : 0.0;
            uf[ch->housing_full[g]] = phi;
            uf[ch->carrier_full[g]] = (uf[b] + r * phi) / (1.0 + r);
        }
    }
}

/* The reduced coordinates of full angles uf (each from the node owning it). */
static void full_to_red(const chain_t *ch, const double *uf, double *ur)
{
    for (int i = 0; i < ch->n_full; i++)
        if (owns_coordinate(ch, i))
            ur[ch->nodes[i].red[0]] = uf[i];
}

/* z = S^T w for w over the reduced coordinates: strain_forward run backwards
 * (its adjoint). acc: n_full doubles. */
static void strain_adjoint(const chain_t *ch, const int *hy, const double *w, double *z,
                           double *acc)
{
    for (int i = 0; i < ch->n_full; i++)
        acc[i] = owns_coordinate(ch, i) ? w[ch->nodes[i].red[0]] : 0.0;
    for (int j = ch->n_members - 1; j >= 0; j--) {
        int a = ch->members[j].a, b = ch->members[j].b;
        if (is_sun(ch, b)) {
            int g = ch->nodes[b].gear;
            double r = ch->plant.gears[g].r_rs, ac = acc[ch->carrier_full[g]] / (1.0 + r);
            acc[b] += ac;
            if (hy[g] >= 0)
                acc[ch->housing_full[g]] += r * ac;
        }
        z[1 + j] = acc[b];
        acc[a] += acc[b];
    }
    z[0] = acc[0];
    for (int g = 0; g < ch->plant.n_gears; g++)
        if (hy[g] >= 0)
            z[hy[g]] = acc[ch->housing_full[g]];
}

static double dot(const double *a, const double *b, int n)
{
    double s = 0.0;
    for (int i = 0; i < n; i++)
        s += a[i] * b[i];
    return s;
}

/* The two forms fem_eigen can solve the pencil in. Strain coordinates keep
 * stiff members exact; nodal coordinates keep heavy bodies exact (in strain
 * coordinates every twist upstream of a heavy body carries its inertia, and
 * M_y's small entries drown in its rounding). */
typedef enum { FORM_STRAIN = 0, FORM_NODAL = 1 } fem_form_t;
static const char *const form_name[] = {"strain", "nodal"};

/* Working arrays of fem_eigen, one allocation each. */
typedef struct {
    double *kf, *mf;  /* the form's K and M, dense n x n */
    double *a, *b, *z; /* dsygvx: M, K + s M, eigenvectors */
    double *v;        /* accepted vectors, row per mode, ascending */
    double *kr, *mr;  /* Rayleigh-Ritz on a cluster, up to n x n */
    double *w, *lam, *res, *d, *x, *kx, *mx, *ur, *col;
    double *uf, *acc; /* n_full */
    int *order, *rlo, *rhi; /* mode order; each row's nonzero range in M */
    lapack_int *ifail;
    char *done;
} fem_work_t;

static void work_free(fem_work_t *wk)
{
    double **arr[] = {&wk->kf, &wk->mf, &wk->a,   &wk->b,  &wk->z,  &wk->v,  &wk->kr,
                      &wk->mr, &wk->w,  &wk->lam, &wk->res, &wk->d, &wk->x,  &wk->kx,
                      &wk->mx, &wk->ur, &wk->col, &wk->uf, &wk->acc};
    for (size_t i = 0; i < sizeof arr / sizeof arr[0]; i++)
        free(*arr[i]);
    free(wk->order);
    free(wk->rlo);
    free(wk->rhi);
    free(wk->ifail);
    free(wk->done);
}

static int work_alloc(fem_work_t *wk, int n, int n_full)
{
    memset(wk, 0, sizeof *wk);
    size_t nn = (size_t)n * (size_t)n;
    double **sq[] = {&wk->kf, &wk->mf, &wk->a, &wk->b, &wk->z, &wk->v, &wk->kr, &wk->mr};
    double **vec[] = {&wk->w, &wk->lam, &wk->res, &wk->d, &wk->x,
                      &wk->kx, &wk->mx, &wk->ur, &wk->col};
    bool ok = true;
    for (size_t i = 0; i < sizeof sq / sizeof sq[0]; i++)
        ok = (*sq[i] = malloc(nn * sizeof(double))) && ok;
    for (size_t i = 0; i < sizeof vec / sizeof vec[0]; i++)
        ok = (*vec[i] = malloc((size_t)n * sizeof(double))) && ok;
    ok = (wk->uf = malloc((size_t)n_full * sizeof(double))) && ok;
    ok = (wk->acc = malloc((size_t)n_full * sizeof(double))) && ok;
    ok = (wk->order = malloc((size_t)n * sizeof *wk->order)) && ok;
    ok = (wk->rlo = malloc((size_t)n * sizeof *wk->rlo)) && ok;
    ok = (wk->rhi = malloc((size_t)n * sizeof *wk->rhi)) && ok;
    ok = (wk->ifail = malloc((size_t)n * sizeof *wk->ifail)) && ok;
    ok = (wk->done = malloc((size_t)n_full)) && ok;
    if (!ok) {
        work_free(wk);
        return TD_ENOMEM;
    }
    return 0;
}

/* The strain form: M_y = S^T M S column by column (S e_q by the walk, M by
 * each row's band, S^T by the adjoint walk) into wk->mf,
 * and the diagonal K_y into wk->kf. */
static void strain_matrices(const fem_t *f, const int *hy, fem_work_t *wk)
{
    const chain_t *ch = f->chain;
    const int n = f->n;
    for (int i = 0; i < n; i++) { /* each row's nonzeros: M is banded along the chain */
        const double *row = f->m + (size_t)i * n;
        int lo = 0, hi = n - 1;
        while (lo < i && row[lo] == 0.0)
            lo++;
        while (hi > i && row[hi] == 0.0)
            hi--;
        wk->rlo[i] = lo;
        wk->rhi[i] = hi;
    }
    for (int q = 0; q < n; q++) {
        memset(wk->x, 0, (size_t)n * sizeof *wk->x);
        wk->x[q] = 1.0;
        strain_forward(ch, hy, wk->x, wk->uf);
        full_to_red(ch, wk->uf, wk->ur);
        for (int i = 0; i < n; i++) {
            const double *row = f->m + (size_t)i * n;
            double s = 0.0;
            for (int j = wk->rlo[i]; j <= wk->rhi[i]; j++)
                s += row[j] * wk->ur[j];
            wk->mx[i] = s;
        }
        strain_adjoint(ch, hy, wk->mx, wk->col, wk->acc);
        for (int p = 0; p < n; p++)
            wk->mf[(size_t)p * n + q] = wk->col[p];
    }
    memset(wk->kf, 0, (size_t)n * n * sizeof *wk->kf);
    for (int j = 0; j < ch->n_members; j++) {
        const chain_member_t *mb = &ch->members[j];
        wk->kf[(size_t)(1 + j) * n + 1 + j] = mb->spring ? mb->k : mb->gj / mb->len;
    }
    for (int g = 0; g < ch->plant.n_gears; g++)
        if (hy[g] >= 0)
            wk->kf[(size_t)hy[g] * n + hy[g]] = ch->nodes[ch->housing_full[g]].stiffness;
}

/* The shift s of the inverted pencil: wmax^2, but never above the largest
 * diagonal Rayleigh quotient K_ii / M_ii of the nodal form, a lower bound of
 * the largest eigenvalue (a shift far above every eigenvalue would drown K in
 * s M and leave the eigenvalues unresolved). */
static double shift(const fem_t *f, double wmax)
{
    double s = wmax * wmax, qmax = 0.0;
    for (int i = 0; i < f->n; i++) {
        double kii = f->k[(size_t)i * f->n + i], mii = f->m[(size_t)i * f->n + i];
        if (mii > 0.0 && isfinite(kii / mii) && kii / mii > qmax)
            qmax = kii / mii;
    }
    return qmax > 0.0 && qmax < s ? qmax : s;
}

static void matvec(const double *a, const double *x, double *y, int n)
{
    for (int i = 0; i < n; i++)
        y[i] = dot(a + (size_t)i * n, x, n);
}

/* Rayleigh quotient of x into *lam; returns the relative residual
 * ||D (K x - lam M x)|| / (||D K x|| + lam ||D M x||) with D = diag(K + s M)^-1/2:
 * the residual of the diagonally scaled pencil, so that no coordinate's units
 * (a stiff twist, a light node) weigh in it. */
static double pair_residual(fem_work_t *wk, int n, const double *x, double *lam)
{
    matvec(wk->kf, x, wk->kx, n);
    matvec(wk->mf, x, wk->mx, n);
    *lam = dot(x, wk->kx, n) / dot(x, wk->mx, n);
    double r2 = 0.0, k2 = 0.0, m2 = 0.0;
    for (int i = 0; i < n; i++) {
        double kx = wk->d[i] * wk->kx[i], mx = wk->d[i] * wk->mx[i], r = kx - *lam * mx;
        r2 += r * r;
        k2 += kx * kx;
        m2 += mx * mx;
    }
    double den = sqrt(k2) + fabs(*lam) * sqrt(m2);
    return den > 0.0 && isfinite(r2) ? sqrt(r2) / den : 1.0;
}

/* Rayleigh-Ritz on modes [k0, k1) of wk->v: where the inverted pencil cannot
 * tell eigenvalues apart (mu within rounding, as for modes near 0 Hz beside the
 * rigid-body mode), its vectors are an accurate basis of their span but not
 * the modes; the small pencil (V K V^T, V M V^T) separates them. */
static int ritz(fem_work_t *wk, int n, int k0, int k1)
{
    const int g = k1 - k0;
    double *v = wk->v + (size_t)k0 * n;
    for (int i = 0; i < g; i++) {
        matvec(wk->kf, v + (size_t)i * n, wk->kx, n);
        matvec(wk->mf, v + (size_t)i * n, wk->mx, n);
        for (int j = 0; j < g; j++) {
            wk->kr[i * g + j] = dot(v + (size_t)j * n, wk->kx, n);
            wk->mr[i * g + j] = dot(v + (size_t)j * n, wk->mx, n);
        }
    }
    if (LAPACKE_dsygv(LAPACK_ROW_MAJOR, 1, 'V', 'U', g, wk->kr, g, wk->mr, g, wk->col) != 0)
        return TD_ERANGE;
    /* new rows: column c of the Ritz vectors combines the old rows */
    double *nv = wk->z; /* free after the vectors were copied out */
    for (int c = 0; c < g; c++)
        for (int i = 0; i < n; i++) {
            double s = 0.0;
            for (int j = 0; j < g; j++)
                s += wk->kr[j * g + c] * v[(size_t)j * n + i];
            nv[(size_t)c * n + i] = s;
        }
    memcpy(v, nv, (size_t)g * n * sizeof *v);
    return 0;
}

/* Solves the pencil in one form with shift s and checks every pair. On
 * success wk->v, wk->lam, wk->res hold *nm modes in ascending order (through
 * wk->order). *l1 gets the first elastic Rayleigh quotient (0 if none), even
 * on failure: it is accurate when the vectors are not (its error is quadratic
 * in theirs). Returns 0, TD_ELAPACK (argument error) or TD_ERANGE (a check
 * failed; why says which, without the "fem: " prefix). */
static int solve_form(const fem_t *f, fem_form_t form, const int *hy, double wmax, double s,
                      fem_work_t *wk, int *nm, double *l1, char *why, size_t wl)
{
    const int n = f->n;
    const size_t nn = (size_t)n * (size_t)n;
    const char *fn = form_name[form];
    if (form == FORM_STRAIN) {
        strain_matrices(f, hy, wk);
    } else {
        memcpy(wk->kf, f->k, nn * sizeof *wk->kf);
        memcpy(wk->mf, f->m, nn * sizeof *wk->mf);
    }
    *l1 = 0.0;
    for (size_t i = 0; i < nn; i++) {
        wk->a[i] = wk->mf[i];
        wk->b[i] = wk->kf[i] + s * wk->mf[i];
    }
    for (int i = 0; i < n; i++)
        wk->d[i] = 1.0 / sqrt(wk->b[(size_t)i * n + i]);
    /* mu in [1 / (wmax^2 + s), 4 / s): w^2 <= wmax^2, and the rigid-body mode
     * (mu = 1/s) with room for rounding */
    lapack_int m = 0;
    lapack_int info = LAPACKE_dsygvx(LAPACK_ROW_MAJOR, 1, 'V', 'V', 'U', n, wk->a, n, wk->b, n,
                                     1.0 / (wmax * wmax + s), 4.0 / s, 0, 0,
                                     2.0 * LAPACKE_dlamch('S'), &m, wk->w, wk->z, n, wk->ifail);
    if (info < 0) {
        td_why(why, wl, "dsygvx: argument %d is invalid", (int)-info);
        return TD_ELAPACK;
    }
    if (info > n) {
        td_why(why, wl, "%s coordinates: K + s M not positive definite at working precision", fn);
        return TD_ERANGE;
    }
    if (info > 0) {
        td_why(why, wl, "%s coordinates: %d eigenvectors did not converge", fn, (int)info);
        return TD_ERANGE;
    }
    if (m == 0) {
        td_why(why, wl, "%s coordinates: no eigenvalue found, not even the rigid-body mode", fn);
        return TD_ERANGE;
    }
    /* mu ascending is w^2 descending: mode k is column m - 1 - k */
    for (int k = 0; k < m; k++)
        for (int i = 0; i < n; i++)
            wk->v[(size_t)k * n + i] = wk->z[(size_t)i * n + (m - 1 - k)];
    double mu_prev = wk->w[m - 1];
    int k0 = 0;
    for (int k = 1; k <= m; k++) { /* clusters: mu within 1e-6 of 1/s of the previous */
        double mu = k < m ? wk->w[m - 1 - k] : -1.0;
        if (k < m && mu_prev - mu < 1e-6 / s) {
            mu_prev = mu;
            continue;
        }
        if (k - k0 > 1 && ritz(wk, n, k0, k)) {
            td_why(why, wl, "%s coordinates: Rayleigh-Ritz on modes %d-%d failed", fn, k0, k - 1);
            return TD_ERANGE;
        }
        k0 = k;
        mu_prev = mu;
    }
    for (int k = 0; k < m; k++) {
        wk->res[k] = pair_residual(wk, n, wk->v + (size_t)k * n, &wk->lam[k]);
        wk->order[k] = k;
    }
    for (int k = 1; k < m; k++) /* ascending w^2 (Ritz values may swap near-equal neighbours) */
        for (int j = k; j > 0 && wk->lam[wk->order[j]] < wk->lam[wk->order[j - 1]]; j--) {
            int t = wk->order[j];
            wk->order[j] = wk->order[j - 1];
            wk->order[j - 1] = t;
        }
    /* a free chain has exactly one rigid-body mode: its eigenvalue is round-off */
    double l0 = wk->lam[wk->order[0]], lnext = m > 1 ? wk->lam[wk->order[1]] : wmax * wmax;
    if (!(fabs(l0) <= FEM_RIGID_MAX * lnext)) {
        td_why(why, wl,
               "%s coordinates: rigid-body mode not resolved (lowest w^2 = %.3g and %.3g 1/s^2)",
               fn, l0, lnext);
        return TD_ERANGE;
    }
    *l1 = m > 1 ? lnext : 0.0;
    for (int k = 1; k < m; k++) {
        double r = wk->res[wk->order[k]], l = wk->lam[wk->order[k]];
        if (!(r <= FEM_RESIDUAL_MAX)) {
            td_why(why, wl, "%s coordinates: residual %.1e for mode %d at %.3f Hz", fn, r, k,
                   sqrt(fmax(l, 0.0)) / (2.0 * M_PI));
            return TD_ERANGE;
        }
    }
    *nm = (int)m;
    return 0;
}

int fem_eigen(const fem_t *f, double fmax_hz, modes_t *out, char *why, size_t why_len)
{
    const int n = f->n;
    const chain_t *ch = f->chain;
    memset(out, 0, sizeof *out);
    fem_work_t wk;
    int rc = work_alloc(&wk, n, ch->n_full);
    if (rc) {
        td_why(why, why_len, "fem: out of memory");
        return rc;
    }
    int hy[PLANT_MAX_GEARS];
    if (strain_layout(ch, hy, wk.done)) {
        td_why(why, why_len, "fem: the chain is not a tree from the motor end");
        rc = TD_EINVAL;
        goto out_free_work;
    }
    const double wmax = 2.0 * M_PI * fmax_hz;
    char w1[160] = "", w2[160] = "";
    int nm = 0;
    fem_form_t form;
    /* strain form first, then nodal; in each, when the shift s (wmax^2) is far
     * above the first elastic eigenvalue l1, the low modes' vectors are
     * resolved only to about eps s / (their gap): retry at sqrt(l1 s) */
    for (form = FORM_STRAIN; form <= FORM_NODAL; form++) {
        char *w = form == FORM_STRAIN ? w1 : w2;
        double s = shift(f, wmax), l1 = 0.0;
        rc = solve_form(f, form, hy, wmax, s, &wk, &nm, &l1, w, sizeof w1);
        if (rc == TD_ERANGE && l1 > 0.0 && s > 1e2 * l1)
            rc = solve_form(f, form, hy, wmax, sqrt(l1 * s), &wk, &nm, &l1, w, sizeof w1);
        if (rc != TD_ERANGE)
            break;
    }
    if (rc) {
        if (rc == TD_ERANGE)
            td_why(why, why_len,
                   "fem: eigenpairs inaccurate (%s; %s): the plant is too badly conditioned for "
                   "the FEM model; use the hybrid model",
                   w1, w2);
        else
            td_why(why, why_len, "fem: %s", w2[0] ? w2 : w1);
        goto out_free_work;
    }
    if ((rc = modes_alloc(out, ch, nm))) {
        td_why(why, why_len, "fem: out of memory");
        goto out_free_work;
    }
    for (int k = 0; k < nm; k++) {
        const double *x = wk.v + (size_t)wk.order[k] * n;
        if (k == 0) { /* checked above; the exact vector kept: every twist 0 */
            memset(wk.x, 0, (size_t)n * sizeof *wk.x);
            wk.x[0] = 1.0;
            strain_forward(ch, hy, wk.x, wk.uf);
            full_to_red(ch, wk.uf, wk.ur);
        } else if (form == FORM_STRAIN) {
            strain_forward(ch, hy, x, wk.uf);
            full_to_red(ch, wk.uf, wk.ur);
        } else {
            memcpy(wk.ur, x, (size_t)n * sizeof *wk.ur);
        }
        matvec(f->m, wk.ur, wk.mx, n);
        double mm = sqrt(dot(wk.ur, wk.mx, n));
        for (int i = 0; i < n; i++)
            wk.ur[i] /= mm; /* M-normalised */
        double lam = k == 0 ? 0.0 : wk.lam[wk.order[k]];
        out->freq_hz[k] = sqrt(lam) / (2.0 * M_PI);
        out->residual[k] = k == 0 ? 0.0 : wk.res[wk.order[k]];
        chain_expand(ch, wk.ur, out->u_full + (size_t)k * ch->n_full);
        out->modal_mass[k] = 1.0;
        for (int g = 0; g < ch->plant.n_gears; g++)
            out->housing[k * PLANT_MAX_GEARS + g] =
                ch->housing_red[g] >= 0 ? wk.ur[ch->housing_red[g]] : 0.0;
        modes_normalise(out, ch, k);
    }
out_free_work:
    work_free(&wk);
    return rc;
}
