/* Newmark average-acceleration integrator with banded LU and a rank-one
 * update for the housing damping (Sherman-Morrison). */
#include "newmark.h"

#include <lapacke.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "err.h"

#define BETA 0.25
#define GAMMA 0.5

struct newmark {
    int n, bw;           /* size, half-bandwidth */
    double *b;           /* rank-one damping direction, NULL if none */
    double h;
    double *m, *c, *k;   /* banded (general band, row-major (2bw+1) x n diagonals) */
    double *lu;          /* LAPACK band LU storage, column-major ldab = 3bw+1 */
    lapack_int *ipiv;
    double *mlu;         /* band LU of M, for the initial acceleration */
    lapack_int *mpiv;
    double *z;           /* A0^-1 b */
    double *rhs, *tmp;
    newmark_stats_t st;
};

/* element (i, j) of a dense n x n row-major matrix in the diagonal-major
 * band copy: b[(j - i + bw) * n + i] */
static double *band_at(const newmark_t *nm, double *b, int i, int j)
{
    return &b[(size_t)(j - i + nm->bw) * nm->n + i];
}

static double dot(const double *x, const double *y, int n)
{
    double s = 0.0;
    for (int i = 0; i < n; i++)
        s += x[i] * y[i];
    return s;
}

static void band_mv(const newmark_t *nm, const double *b, const double *x, double *y, double s)
{
    const int n = nm->n, bw = nm->bw;
    for (int i = 0; i < n; i++) {
        double acc = 0.0;
        int j0 = i - bw < 0 ? 0 : i - bw, j1 = i + bw >= n ? n - 1 : i + bw;
        for (int j = j0; j <= j1; j++)
            acc += b[(size_t)(j - i + bw) * n + i] * x[j];
        y[i] += s * acc;
    }
}

/* LAPACK general-band storage (column-major, kl = ku = bw, ldab = 3bw + 1) of
 * a + s b (band copies), then LU. */
static int band_factor(newmark_t *nm, const double *const mats[3], const double s[3], double *lu,
                       lapack_int *piv)
{
    const int n = nm->n, bw = nm->bw, ld = 3 * bw + 1;
    memset(lu, 0, (size_t)ld * n * sizeof *lu);
    for (int i = 0; i < n; i++)
        for (int j = (i - bw < 0 ? 0 : i - bw); j <= (i + bw >= n ? n - 1 : i + bw); j++) {
            double v = 0.0;
            for (int q = 0; q < 3; q++)
                if (mats[q])
                    v += s[q] * mats[q][(size_t)(j - i + bw) * n + i];
            lu[(size_t)j * ld + (2 * bw + i - j)] = v; /* AB(kl+ku+i-j, j) */
        }
    nm->st.factorisations++;
    return LAPACKE_dgbtrf(LAPACK_COL_MAJOR, n, n, bw, bw, lu, ld, piv) == 0 ? 0 : TD_ELAPACK;
}

static int band_solve(newmark_t *nm, const double *lu, const lapack_int *piv, double *x)
{
    nm->st.solves++;
    return LAPACKE_dgbtrs(LAPACK_COL_MAJOR, 'N', nm->n, nm->bw, nm->bw, 1, lu, 3 * nm->bw + 1, piv,
                          x, nm->n) == 0
               ? 0
               : TD_ELAPACK;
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
    size_t band = (size_t)(2 * bw + 1) * n, ldab = (size_t)(3 * bw + 1) * n;
    nm->m = calloc(band, sizeof(double));
    nm->c = calloc(band, sizeof(double));
    nm->k = calloc(band, sizeof(double));
    nm->lu = calloc(ldab, sizeof(double));
    nm->mlu = calloc(ldab, sizeof(double));
    nm->ipiv = calloc((size_t)n, sizeof(lapack_int));
    nm->mpiv = calloc((size_t)n, sizeof(lapack_int));
    nm->z = calloc((size_t)n, sizeof(double));
    nm->rhs = calloc((size_t)n, sizeof(double));
    nm->tmp = calloc((size_t)n, sizeof(double));
    if (b && (nm->b = malloc((size_t)n * sizeof(double))) == NULL)
        goto out_destroy;
    if (!nm->m || !nm->c || !nm->k || !nm->lu || !nm->mlu || !nm->ipiv || !nm->mpiv || !nm->z ||
        !nm->rhs || !nm->tmp)
        goto out_destroy;
    for (int i = 0; i < n; i++)
        for (int j = (i - bw < 0 ? 0 : i - bw); j <= (i + bw >= n ? n - 1 : i + bw); j++) {
            *band_at(nm, nm->m, i, j) = m[i * n + j];
            *band_at(nm, nm->c, i, j) = c[i * n + j];
            *band_at(nm, nm->k, i, j) = k[i * n + j];
        }
    const double *mats[3] = {nm->m, nm->c, nm->k};
    const double s[3] = {1.0 / (BETA * h * h), GAMMA / (BETA * h), 1.0};
    if (band_factor(nm, mats, s, nm->lu, nm->ipiv))
        goto out_destroy;
    const double *mo[3] = {nm->m, NULL, NULL};
    const double so[3] = {1.0, 0.0, 0.0};
    if (band_factor(nm, mo, so, nm->mlu, nm->mpiv))
        goto out_destroy;
    if (b) {
        memcpy(nm->b, b, (size_t)n * sizeof(double));
        memcpy(nm->z, b, (size_t)n * sizeof(double));
        if (band_solve(nm, nm->lu, nm->ipiv, nm->z))
            goto out_destroy;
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
    free(nm->lu);
    free(nm->mlu);
    free(nm->ipiv);
    free(nm->mpiv);
    free(nm->z);
    free(nm->rhs);
    free(nm->tmp);
    free(nm->b);
    free(nm);
}

int newmark_init_accel(newmark_t *nm, const double *f, double c0, const double *u,
                       const double *v, double *a)
{
    memcpy(a, f, (size_t)nm->n * sizeof *a);
    band_mv(nm, nm->c, v, a, -1.0);
    band_mv(nm, nm->k, u, a, -1.0);
    if (nm->b) {
        double bv = c0 * dot(nm->b, v, nm->n);
        for (int i = 0; i < nm->n; i++)
            a[i] -= bv * nm->b[i];
    }
    return band_solve(nm, nm->mlu, nm->mpiv, a);
}

int newmark_step(newmark_t *nm, const double *f_next, double c0_next, double *u, double *v,
                 double *a)
{
    const int n = nm->n;
    const double h = nm->h, a0 = 1.0 / (BETA * h * h), a1 = 1.0 / (BETA * h),
                 a2 = 1.0 / (2.0 * BETA) - 1.0, b0 = GAMMA / (BETA * h), b1 = GAMMA / BETA - 1.0,
                 b2 = h * (GAMMA / (2.0 * BETA) - 1.0);
    double *rhs = nm->rhs, *t = nm->tmp;
    memcpy(rhs, f_next, (size_t)n * sizeof *rhs);
    for (int i = 0; i < n; i++)
        t[i] = a0 * u[i] + a1 * v[i] + a2 * a[i];
    band_mv(nm, nm->m, t, rhs, 1.0);
    for (int i = 0; i < n; i++)
        t[i] = b0 * u[i] + b1 * v[i] + b2 * a[i];
    band_mv(nm, nm->c, t, rhs, 1.0);
    if (nm->b) {
        double bt = c0_next * dot(nm->b, t, n);
        for (int i = 0; i < n; i++)
            rhs[i] += bt * nm->b[i];
    }
    int rc = band_solve(nm, nm->lu, nm->ipiv, rhs);
    if (rc)
        return rc;
    if (nm->b && c0_next != 0.0) { /* (A0 + al b b^T)^-1 y = x - al (b.x) z / (1 + al b.z) */
        double al = b0 * c0_next;
        double corr = al * dot(nm->b, rhs, n) / (1.0 + al * dot(nm->b, nm->z, n));
        for (int i = 0; i < n; i++)
            rhs[i] -= corr * nm->z[i];
    }
    for (int i = 0; i < n; i++) {
        double an = a0 * (rhs[i] - u[i]) - a1 * v[i] - a2 * a[i];
        v[i] += h * ((1.0 - GAMMA) * a[i] + GAMMA * an);
        a[i] = an;
        u[i] = rhs[i];
    }
    nm->st.steps++;
    return 0;
}

newmark_stats_t newmark_stats(const newmark_t *nm) { return nm->st; }
