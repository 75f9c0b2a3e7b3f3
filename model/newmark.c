/* Newmark average-acceleration integrator with a banded Cholesky factor of
 * the effective matrix and a rank-one update for the housing damping
 * (Sherman-Morrison). */
#include "newmark.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

#define BETA 0.25
#define GAMMA 0.5

struct newmark {
    int n, bw;           /* size, half-bandwidth */
    double *b;           /* rank-one damping direction, NULL if none */
    double h;
    double *m, *c, *k;   /* band rows: row i holds (i, i-bw .. i+bw), row-major (2bw+1) x n */
    double *lf;          /* Cholesky factor of the effective matrix A0, lower band rows (bw+1) */
    double *mf;          /* Cholesky factor of M, for the initial acceleration */
    double *z;           /* A0^-1 b */
    double *rhs, *tmp, *tmp2;
    double *ku;          /* K u, updated by increments (see newmark_step) */
    newmark_stats_t st;
};

static double dot(const double *x, const double *y, int n)
{
    double s = 0.0;
    for (int i = 0; i < n; i++)
        s += x[i] * y[i];
    return s;
}

/* y += A x + B z for band-row matrices A, B (B may be NULL). */
static void band_mv2(const newmark_t *nm, const double *A, const double *x, const double *B,
                     const double *z, double *y)
{
    const int n = nm->n, bw = nm->bw, w = 2 * bw + 1;
    for (int i = 0; i < n; i++) {
        int j0 = i - bw < 0 ? 0 : i - bw, j1 = i + bw >= n ? n - 1 : i + bw;
        const double *a = A + (size_t)i * w + (j0 - i + bw), *bb = B ? B + (size_t)i * w + (j0 - i + bw) : NULL;
        double acc = 0.0;
        for (int j = j0; j <= j1; j++, a++)
            acc += *a * x[j];
        if (bb)
            for (int j = j0; j <= j1; j++, bb++)
                acc += *bb * z[j];
        y[i] += acc;
    }
}

/* Banded Cholesky A = L L^T of sum s_q mats_q (symmetric positive definite),
 * L in lower band rows: l[i (bw+1) + (j - i + bw)], j in [i-bw, i]; the
 * diagonal is stored inverted for the solves. */
static int band_cholesky(newmark_t *nm, const double *const mats[3], const double s[3], double *l)
{
    const int n = nm->n, bw = nm->bw, w = 2 * bw + 1, lw = bw + 1;
    nm->st.factorisations++;
    for (int i = 0; i < n; i++) {
        for (int j = (i - bw < 0 ? 0 : i - bw); j <= i; j++) {
            double a = 0.0;
            for (int q = 0; q < 3; q++)
                if (mats[q])
                    a += s[q] * mats[q][(size_t)i * w + (j - i + bw)];
            int k0 = i - bw > j - bw ? i - bw : j - bw;
            for (int k = k0 < 0 ? 0 : k0; k < j; k++)
                a -= l[(size_t)i * lw + (k - i + bw)] * l[(size_t)j * lw + (k - j + bw)];
            if (i == j) {
                if (!(a > 0))
                    return TD_ELAPACK; /* not positive definite */
                l[(size_t)i * lw + bw] = 1.0 / sqrt(a);
            } else {
                l[(size_t)i * lw + (j - i + bw)] = a * l[(size_t)j * lw + bw];
            }
        }
    }
    return 0;
}

/* Turns the Cholesky factor into A = L D L^T with unit L (off-diagonals
 * scaled by 1 / L_kk), storing D^-1 on the diagonal: the substitutions then
 * carry one multiply-add per band entry on their dependency chain. */
static void band_to_ldlt(const newmark_t *nm, double *l)
{
    const int n = nm->n, bw = nm->bw, lw = bw + 1;
    for (int i = 0; i < n; i++)
        for (int k = i - bw < 0 ? 0 : i - bw; k < i; k++)
            l[(size_t)i * lw + (k - i + bw)] *= l[(size_t)k * lw + bw];
    for (int i = 0; i < n; i++)
        l[(size_t)i * lw + bw] *= l[(size_t)i * lw + bw];
}

/* x <- A^-1 x with the L D L^T factor l: forward, scale, backward. */
static void band_solve(newmark_t *nm, const double *l, double *x)
{
    const int n = nm->n, bw = nm->bw, lw = bw + 1;
    nm->st.solves++;
    for (int i = 1; i < n; i++) {
        const double *row = l + (size_t)i * lw + bw;
        int kmax = i < bw ? i : bw;
        double acc = x[i];
        for (int d = kmax; d >= 1; d--)
            acc -= row[-d] * x[i - d];
        x[i] = acc;
    }
    for (int i = 0; i < n; i++)
        x[i] *= l[(size_t)i * lw + bw];
    for (int i = n - 2; i >= 0; i--) {
        int kmax = n - 1 - i < bw ? n - 1 - i : bw;
        double acc = x[i];
        for (int d = kmax; d >= 1; d--)
            acc -= l[(size_t)(i + d) * lw + (bw - d)] * x[i + d];
        x[i] = acc;
    }
}

newmark_t *newmark_create(int n, const double *m, const double *c, const double *k, double h,
                          const double *b)
{
    if (n < 1 || !(h > 0))
        return NULL;
    newmark_t *nm = calloc(1, sizeof *nm);
    if (!nm)
        return NULL;
    nm->n = n;
    nm->h = h;
    int bw = 0;
    for (int i = 0; i < n; i++)
        for (int j = 0; j < n; j++)
            if ((m[i * n + j] != 0 || c[i * n + j] != 0 || k[i * n + j] != 0) && abs(i - j) > bw)
                bw = abs(i - j);
    nm->bw = bw;
    size_t band = (size_t)(2 * bw + 1) * n, lband = (size_t)(bw + 1) * n;
    nm->m = calloc(band, sizeof(double));
    nm->c = calloc(band, sizeof(double));
    nm->k = calloc(band, sizeof(double));
    nm->lf = calloc(lband, sizeof(double));
    nm->mf = calloc(lband, sizeof(double));
    nm->z = calloc((size_t)n, sizeof(double));
    nm->rhs = calloc((size_t)n, sizeof(double));
    nm->tmp = calloc((size_t)n, sizeof(double));
    nm->tmp2 = calloc((size_t)n, sizeof(double));
    nm->ku = calloc((size_t)n, sizeof(double));
    if (b && (nm->b = malloc((size_t)n * sizeof(double))) == NULL)
        goto out_destroy;
    if (!nm->m || !nm->c || !nm->k || !nm->lf || !nm->mf || !nm->z || !nm->rhs || !nm->tmp ||
        !nm->tmp2 || !nm->ku)
        goto out_destroy;
    const int w = 2 * bw + 1;
    for (int i = 0; i < n; i++)
        for (int j = (i - bw < 0 ? 0 : i - bw); j <= (i + bw >= n ? n - 1 : i + bw); j++) {
            nm->m[(size_t)i * w + (j - i + bw)] = m[i * n + j];
            nm->c[(size_t)i * w + (j - i + bw)] = c[i * n + j];
            nm->k[(size_t)i * w + (j - i + bw)] = k[i * n + j];
        }
    const double *mats[3] = {nm->m, nm->c, nm->k};
    const double s[3] = {1.0 / (BETA * h * h), GAMMA / (BETA * h), 1.0};
    if (band_cholesky(nm, mats, s, nm->lf))
        goto out_destroy;
    band_to_ldlt(nm, nm->lf);
    const double *mo[3] = {nm->m, NULL, NULL};
    const double so[3] = {1.0, 0.0, 0.0};
    if (band_cholesky(nm, mo, so, nm->mf))
        goto out_destroy;
    band_to_ldlt(nm, nm->mf);
    if (b) {
        memcpy(nm->b, b, (size_t)n * sizeof(double));
        memcpy(nm->z, b, (size_t)n * sizeof(double));
        band_solve(nm, nm->lf, nm->z);
    }
    return nm;
out_destroy:
    newmark_destroy(nm);
    return NULL;
}

void newmark_destroy(newmark_t *nm)
{
    if (!nm)
        return;
    free(nm->m);
    free(nm->c);
    free(nm->k);
    free(nm->lf);
    free(nm->mf);
    free(nm->z);
    free(nm->rhs);
    free(nm->tmp);
    free(nm->tmp2);
    free(nm->ku);
    free(nm->b);
    free(nm);
}

void newmark_set_displacement(newmark_t *nm, const double *u)
{
    memset(nm->ku, 0, (size_t)nm->n * sizeof *nm->ku);
    band_mv2(nm, nm->k, u, NULL, NULL, nm->ku);
}

int newmark_init_accel(newmark_t *nm, const double *f, double c0, const double *u,
                       const double *v, double *a)
{
    const int n = nm->n;
    newmark_set_displacement(nm, u);
    for (int i = 0; i < n; i++) {
        nm->tmp[i] = -v[i];
        a[i] = f[i] - nm->ku[i];
    }
    band_mv2(nm, nm->c, nm->tmp, NULL, NULL, a);
    if (nm->b) {
        double bv = c0 * dot(nm->b, v, nm->n);
        for (int i = 0; i < nm->n; i++)
            a[i] -= bv * nm->b[i];
    }
    band_solve(nm, nm->mf, a);
    return 0;
}

/* Incremental form: (a0 M + b0 C + K) du = f - K u + M t1 + C t2, with
 * t1 = a1 v + a2 a, t2 = b1 v + b2 a; K u is carried along by increments, so
 * a drive that has turned through thousands of radians loses no digits to
 * its rigid-body angle (the absolute form subtracts a0 u_n from a0 u_n+1). */
int newmark_step(newmark_t *nm, const double *f_next, double c0_next, double *u, double *v,
                 double *a)
{
    const int n = nm->n;
    const double h = nm->h, a0 = 1.0 / (BETA * h * h), a1 = 1.0 / (BETA * h),
                 a2 = 1.0 / (2.0 * BETA) - 1.0, b0 = GAMMA / (BETA * h), b1 = GAMMA / BETA - 1.0,
                 b2 = h * (GAMMA / (2.0 * BETA) - 1.0);
    double *du = nm->rhs, *t1 = nm->tmp2, *t2 = nm->tmp;
    for (int i = 0; i < n; i++) {
        du[i] = f_next[i] - nm->ku[i];
        t1[i] = a1 * v[i] + a2 * a[i];
        t2[i] = b1 * v[i] + b2 * a[i];
    }
    band_mv2(nm, nm->m, t1, nm->c, t2, du);
    if (nm->b) {
        double bt = c0_next * dot(nm->b, t2, n);
        for (int i = 0; i < n; i++)
            du[i] += bt * nm->b[i];
    }
    band_solve(nm, nm->lf, du);
    if (nm->b && c0_next != 0.0) { /* (A0 + al b b^T)^-1 y = x - al (b.x) z / (1 + al b.z) */
        double al = b0 * c0_next;
        double corr = al * dot(nm->b, du, n) / (1.0 + al * dot(nm->b, nm->z, n));
        for (int i = 0; i < n; i++)
            du[i] -= corr * nm->z[i];
    }
    band_mv2(nm, nm->k, du, NULL, NULL, nm->ku);
    for (int i = 0; i < n; i++) {
        double an = a0 * du[i] - t1[i];
        v[i] += h * ((1.0 - GAMMA) * a[i] + GAMMA * an);
        a[i] = an;
        u[i] += du[i];
    }
    nm->st.steps++;
    return 0;
}

newmark_stats_t newmark_stats(const newmark_t *nm) { return nm->st; }
