/* Hybrid model: characteristic matrix C(omega) (eq. 3) from the boundary
 * conditions (1a), (1b), (2a)-(2c); Wittrick-Williams root bracketing. */
#include "hybrid.h"

#include <float.h>
#include <lapacke.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

#define GL_N 20 /* Gauss-Legendre points per member for the inner products */

struct hybrid {
    chain_t *chain;
    int n;
    double *c;        /* n x n work matrix */
    double *s, *vt;   /* SVD work */
    lapack_int *ipiv;
    double gl_x[GL_N], gl_w[GL_N]; /* on [0, 1] */
};

/* Gauss-Legendre nodes and weights on [0, 1] (Newton on P_n; Abramowitz &
 * Stegun 25.4.29). */
static void gauss_legendre(int n, double *x, double *w)
{
    for (int i = 0; i < n; i++) {
        double z = cos(M_PI * (i + 0.75) / (n + 0.5)), pp = 0.0;
        for (int it = 0; it < 100; it++) {
            double p1 = 1.0, p2 = 0.0;
            for (int j = 1; j <= n; j++) {
                double p3 = p2;
                p2 = p1;
                p1 = ((2.0 * j - 1.0) * z * p2 - (j - 1.0) * p3) / j;
            }
            pp = n * (z * p1 - p2) / (z * z - 1.0);
            double dz = p1 / pp;
            z -= dz;
            if (fabs(dz) < 1e-16)
                break;
        }
        x[i] = 0.5 * (1.0 - z);
        w[i] = 1.0 / ((1.0 - z * z) * pp * pp);
    }
}

hybrid_t *hybrid_create(const plant_t *p, chain_housing_t housing, const char **why)
{
    hybrid_t *h = calloc(1, sizeof *h);
    if (!h)
        return NULL;
    h->chain = chain_create(p, housing, NULL, why);
    if (!h->chain) {
        free(h);
        return NULL;
    }
    h->n = h->chain->n_red;
    size_t nn = (size_t)h->n * (size_t)h->n;
    h->c = malloc(nn * sizeof *h->c);
    h->vt = malloc(nn * sizeof *h->vt);
    h->s = malloc((size_t)h->n * sizeof *h->s);
    h->ipiv = malloc((size_t)h->n * sizeof *h->ipiv);
    if (!h->c || !h->vt || !h->s || !h->ipiv) {
        hybrid_destroy(h);
        return NULL;
    }
    gauss_legendre(GL_N, h->gl_x, h->gl_w);
    return h;
}

void hybrid_destroy(hybrid_t *h)
{
    if (!h)
        return;
    chain_destroy(h->chain);
    free(h->c);
    free(h->vt);
    free(h->s);
    free(h->ipiv);
    free(h);
}

const chain_t *hybrid_chain(const hybrid_t *h) { return h->chain; }

static double member_beta(const chain_member_t *m, double omega)
{
    return omega * sqrt(m->rhoj / m->gj);
}

/* Dynamic stiffness of a continuous member: end torques from end rotations
 * of the local solution; tends to the static GJ/l [1 -1; -1 1] at omega = 0. */
static void member_dyn_stiffness(const chain_member_t *m, double omega, double d[4])
{
    if (m->spring) {
        d[0] = d[3] = m->k;
        d[1] = d[2] = -m->k;
        return;
    }
    double bl = member_beta(m, omega) * m->len, l = m->len, d11, d12;
    if (bl < 1e-4) { /* series of bl cot(bl) and bl / sin(bl) */
        d11 = (1.0 - bl * bl / 3.0) / l;
        d12 = -(1.0 + bl * bl / 6.0) / l;
    } else {
        d11 = bl * cos(bl) / sin(bl) / l;
        d12 = -bl / sin(bl) / l;
    }
    d[0] = d[3] = m->gj * d11;
    d[1] = d[2] = m->gj * d12;
}

void hybrid_char_matrix(const hybrid_t *h, double omega, double *c)
{
    const chain_t *ch = h->chain;
    memset(c, 0, (size_t)h->n * (size_t)h->n * sizeof *c);
    for (int i = 0; i < ch->n_members; i++) {
        double d[4];
        member_dyn_stiffness(&ch->members[i], omega, d);
        chain_scatter2(ch, ch->members[i].a, ch->members[i].b, d, c);
    }
    for (int i = 0; i < ch->n_full; i++) {
        double v = ch->nodes[i].stiffness - omega * omega * ch->nodes[i].inertia;
        if (v != 0.0)
            chain_scatter1(ch, i, v, c);
    }
}

/* LDL^T of C(omega) (symmetric, so row- and column-major agree); counts the
 * negative eigenvalues of D (Sylvester) and accumulates log10 |det|. */
static int factor_inertia(hybrid_t *h, double omega, int *neg, double *logdet, int *sign)
{
    hybrid_char_matrix(h, omega, h->c);
    const int n = h->n;
    if (LAPACKE_dsytrf(LAPACK_COL_MAJOR, 'L', n, h->c, n, h->ipiv) < 0)
        return TD_ELAPACK;
    int cnt = 0, sg = 1;
    double ld = 0.0;
    for (int k = 0; k < n;) {
        double a11 = h->c[k + (size_t)k * n];
        if (h->ipiv[k] > 0 || k == n - 1) {
            if (a11 < 0)
                cnt++, sg = -sg;
            ld += a11 != 0.0 ? log10(fabs(a11)) : -INFINITY;
            k += 1;
        } else {
            double a21 = h->c[k + 1 + (size_t)k * n], a22 = h->c[k + 1 + (size_t)(k + 1) * n];
            double det = a11 * a22 - a21 * a21;
            if (det < 0)
                cnt++, sg = -sg;
            else if (a11 + a22 < 0)
                cnt += 2;
            ld += det != 0.0 ? log10(fabs(det)) : -INFINITY;
            k += 2;
        }
    }
    *neg = cnt;
    if (logdet)
        *logdet = ld;
    if (sign)
        *sign = sg;
    return 0;
}

int hybrid_count_below(hybrid_t *h, double omega)
{
    int neg, rc = factor_inertia(h, omega, &neg, NULL, NULL);
    if (rc)
        return rc;
    int j0 = 0; /* clamped-clamped member frequencies below omega: j pi < beta l */
    const chain_t *ch = h->chain;
    for (int i = 0; i < ch->n_members; i++) {
        const chain_member_t *m = &ch->members[i];
        if (!m->spring)
            j0 += (int)floor(member_beta(m, omega) * m->len / M_PI);
    }
    return j0 + neg;
}

double hybrid_log_det(hybrid_t *h, double omega, int *sign)
{
    int neg;
    double ld = NAN;
    if (factor_inertia(h, omega, &neg, &ld, sign))
        return NAN;
    return ld;
}

/* Rigid-body mode: every section turns at its speed ratio, housings still. */
static void rigid_mode(const chain_t *ch, double *ured)
{
    double ratio = 1.0;
    for (int i = 0; i < ch->n_full; i++) {
        const chain_node_t *nd = &ch->nodes[i];
        if (nd->gear >= 0 && ch->carrier_full[nd->gear] == i)
            ratio /= 1.0 + ch->plant.gears[nd->gear].r_rs;
        bool sun = nd->gear >= 0 && ch->sun_full[nd->gear] == i;
        if (sun || nd->red[0] < 0)
            continue; /* eliminated coordinates follow from chain_expand */
        ured[nd->red[0]] = nd->kind == NODE_HOUSING ? 0.0 : ratio;
    }
}

static double member_value(const chain_member_t *m, double omega, double ua, double ub, double s)
{
    if (m->spring) /* massless spring: linear in the plot abscissa */
        return m->len > 0 ? ua + (ub - ua) * s / m->len : ua;
    double b = member_beta(m, omega), bl = b * m->len;
    if (bl < 1e-6)
        return ua + (ub - ua) * s / m->len;
    return (ua * sin(b * (m->len - s)) + ub * sin(b * s)) / sin(bl);
}

static double member_slope(const chain_member_t *m, double omega, double ua, double ub, double s)
{
    if (m->spring)
        return m->len > 0 ? (ub - ua) / m->len : 0.0;
    double b = member_beta(m, omega), bl = b * m->len;
    if (bl < 1e-6)
        return (ub - ua) / m->len;
    return b * (-ua * cos(b * (m->len - s)) + ub * cos(b * s)) / sin(bl);
}

static double mode_omega(const modes_t *m, int k) { return 2.0 * M_PI * m->freq_hz[k]; }

double hybrid_value(const hybrid_t *h, const modes_t *m, int k, int member, double s)
{
    const chain_member_t *mb = &h->chain->members[member];
    const double *u = m->u_full + (size_t)k * m->n_full;
    return member_value(mb, mode_omega(m, k), u[mb->a], u[mb->b], s);
}

double hybrid_slope(const hybrid_t *h, const modes_t *m, int k, int member, double s)
{
    const chain_member_t *mb = &h->chain->members[member];
    const double *u = m->u_full + (size_t)k * m->n_full;
    return member_slope(mb, mode_omega(m, k), u[mb->a], u[mb->b], s);
}

typedef enum { INNER_MASS, INNER_STIFFNESS, INNER_VOIGT } inner_kind_t;

static double inner(const hybrid_t *h, const modes_t *m, int i, int j, inner_kind_t kind)
{
    const chain_t *ch = h->chain;
    const double *ui = m->u_full + (size_t)i * m->n_full, *uj = m->u_full + (size_t)j * m->n_full;
    const bool mass = kind == INNER_MASS;
    double sum = 0.0;
    for (int e = 0; e < ch->n_members; e++) {
        const chain_member_t *mb = &ch->members[e];
        double w = kind == INNER_VOIGT ? mb->tau : 1.0;
        if (mb->spring) {
            if (!mass)
                sum += w * mb->k * (ui[mb->b] - ui[mb->a]) * (uj[mb->b] - uj[mb->a]);
            continue;
        }
        double acc = 0.0;
        for (int q = 0; q < GL_N; q++) {
            double s = h->gl_x[q] * mb->len;
            acc += h->gl_w[q] * (mass ? hybrid_value(h, m, i, e, s) * hybrid_value(h, m, j, e, s)
                                      : hybrid_slope(h, m, i, e, s) * hybrid_slope(h, m, j, e, s));
        }
        sum += w * acc * mb->len * (mass ? mb->rhoj : mb->gj);
    }
    if (kind != INNER_VOIGT)
        for (int n = 0; n < ch->n_full; n++)
            sum += (mass ? ch->nodes[n].inertia : ch->nodes[n].stiffness) * ui[n] * uj[n];
    return sum;
}

double hybrid_inner_mass(const hybrid_t *h, const modes_t *m, int i, int j)
{
    return inner(h, m, i, j, INNER_MASS);
}

double hybrid_inner_stiffness(const hybrid_t *h, const modes_t *m, int i, int j)
{
    return inner(h, m, i, j, INNER_STIFFNESS);
}

double hybrid_inner_voigt(const hybrid_t *h, const modes_t *m, int i, int j)
{
    return inner(h, m, i, j, INNER_VOIGT);
}

/* Null vector of C(omega): right singular vector of the smallest singular value. */
static int null_vector(hybrid_t *h, double omega, double *ured)
{
    const int n = h->n;
    hybrid_char_matrix(h, omega, h->c);
    double superb[PLANT_MAX_ELEMENTS * 3 + 8];
    if (n > (int)(sizeof superb / sizeof superb[0]))
        return TD_ENOTSUP;
    if (LAPACKE_dgesvd(LAPACK_ROW_MAJOR, 'N', 'A', n, n, h->c, n, h->s, NULL, 1, h->vt, n,
                       superb) != 0)
        return TD_ELAPACK;
    for (int i = 0; i < n; i++)
        ured[i] = h->vt[(size_t)(n - 1) * n + i];
    return 0;
}

/* Scale to unit max |theta| over sampled sections and housings; motor end >= 0. */
static void normalise(const hybrid_t *h, modes_t *m, int k)
{
    const chain_t *ch = h->chain;
    const double *u = m->u_full + (size_t)k * m->n_full;
    double amax = 0.0;
    for (int n = 0; n < ch->n_full; n++)
        amax = fmax(amax, fabs(u[n]));
    for (int e = 0; e < ch->n_members; e++)
        if (!ch->members[e].spring)
            for (int q = 1; q < 16; q++)
                amax = fmax(amax, fabs(hybrid_value(h, m, k, e, ch->members[e].len * q / 16.0)));
    double ref = fabs(u[0]) > 1e-9 * amax ? u[0] : 0.0;
    if (ref == 0.0)
        for (int n = 0; n < ch->n_full; n++)
            if (fabs(u[n]) > fabs(ref))
                ref = u[n];
    if (amax > 0)
        modes_scale(m, k, (ref < 0 ? -1.0 : 1.0) / amax);
}

/* Rounding of C(omega): its entries carry the members' static stiffness
 * k_m = G J_E / l (or the coupling's k) and are rounded to about eps k_m, as
 * if every member's stiffness were off by that much. To first order that moves
 * the omega^2 of a mode u (modal mass M) by up to
 *   eps [sum_m k_m (|u_a| + |u_b|)^2 + sum K0 phi^2] / M,
 * returned here relative to w2 (w2 > 0). A very stiff shaft (or a mode very
 * close to 0 Hz) makes it large: the root search then finds rounding, not the
 * mode. */
static double rounding_figure(const chain_t *ch, const double *u, double mass, double w2)
{
    double sum = 0.0;
    for (int e = 0; e < ch->n_members; e++) {
        const chain_member_t *mb = &ch->members[e];
        double k = mb->spring ? mb->k : mb->gj / mb->len, a = fabs(u[mb->a]) + fabs(u[mb->b]);
        sum += k * a * a;
    }
    for (int i = 0; i < ch->n_full; i++)
        sum += ch->nodes[i].stiffness * u[i] * u[i];
    return DBL_EPSILON * sum / (mass * w2);
}

int hybrid_eigen(hybrid_t *h, double fmax_hz, modes_t *out)
{
    return hybrid_eigen_why(h, fmax_hz, out, NULL, 0);
}

int hybrid_eigen_why(hybrid_t *h, double fmax_hz, modes_t *out, char *why, size_t why_len)
{
    const chain_t *ch = h->chain;
    double wmax = 2.0 * M_PI * fmax_hz;
    memset(out, 0, sizeof *out);
    double *ured = calloc((size_t)h->n, sizeof *ured);
    double *u0 = calloc((size_t)ch->n_full, sizeof *u0);
    int rc = TD_ENOMEM;
    if (!ured || !u0)
        goto out_free;
    /* the count below wmax is only as good as the rounding of C allows: the
     * rigid-body shape's figure at wmax says whether rounding rivals the
     * inertia forces there (then spurious roots appear anywhere below) */
    rigid_mode(ch, ured);
    chain_expand(ch, ured, u0);
    double j0 = 0.0;
    for (int i = 0; i < ch->n_full; i++)
        j0 += ch->nodes[i].inertia * u0[i] * u0[i];
    for (int e = 0; e < ch->n_members; e++)
        if (!ch->members[e].spring)
            j0 += ch->members[e].rhoj * ch->members[e].len * u0[ch->members[e].a] *
                  u0[ch->members[e].a];
    double rho0 = rounding_figure(ch, u0, j0, wmax * wmax);
    if (!(rho0 <= HYBRID_COUNT_ROUNDING_MAX)) {
        td_why(why, why_len,
               "hybrid: modes below %g Hz not resolved at working precision: rounding of the "
               "shafts' stiffness is %.1e of the inertia forces there (limit %.0e); the shafts are "
               "too stiff for the hybrid model, use the FEM model",
               fmax_hz, rho0, HYBRID_COUNT_ROUNDING_MAX);
        rc = TD_ERANGE;
        goto out_free;
    }
    int total = hybrid_count_below(h, wmax * (1.0 + 1e-12));
    if (total < 0) {
        rc = total;
        goto out_free;
    }
    if ((rc = modes_alloc(out, ch, total)))
        goto out_free;
    for (int k = 0; k < total; k++) {
        double omega = 0.0;
        if (k == 0) {
            memset(ured, 0, (size_t)h->n * sizeof *ured);
            rigid_mode(ch, ured);
        } else {
            /* mode k is where the count steps from <= k to >= k + 1; it lies
             * above mode k - 1 */
            double lo = 2.0 * M_PI * out->freq_hz[k - 1], hi = wmax * (1.0 + 1e-12);
            int it = 0;
            while (hi - lo > 1e-14 * hi && it++ < 200) {
                double mid = 0.5 * (lo + hi);
                int cnt = hybrid_count_below(h, mid);
                if (cnt < 0) {
                    rc = cnt;
                    goto out_free;
                }
                if (cnt <= k)
                    lo = mid;
                else
                    hi = mid;
            }
            if (it >= 200) {
                td_why(why, why_len, "hybrid: the root search for mode %d did not converge", k);
                rc = TD_ENOCONV;
                goto out_free;
            }
            omega = 0.5 * (lo + hi);
            rc = null_vector(h, omega, ured);
            if (rc)
                goto out_free;
        }
        out->freq_hz[k] = omega / (2.0 * M_PI);
        chain_expand(ch, ured, out->u_full + (size_t)k * ch->n_full);
        for (int g = 0; g < ch->plant.n_gears; g++)
            out->housing[k * PLANT_MAX_GEARS + g] =
                ch->housing_red[g] >= 0 ? ured[ch->housing_red[g]] : 0.0;
        out->modal_mass[k] = 1.0;
        normalise(h, out, k);
        out->modal_mass[k] = inner(h, out, k, k, INNER_MASS);
        double rho = k == 0 ? 0.0
                            : rounding_figure(ch, out->u_full + (size_t)k * ch->n_full,
                                              out->modal_mass[k], omega * omega);
        if (!(rho <= HYBRID_ROUNDING_MAX)) {
            td_why(why, why_len,
                   "hybrid: mode %d at %.3g Hz not resolved at working precision: rounding of the "
                   "shafts' stiffness may move its omega^2 by %.1e (relative, limit %.0e); the "
                   "shafts are too stiff (or the mode too close to 0 Hz) for the hybrid model, "
                   "use the FEM model",
                   k, out->freq_hz[k], rho, HYBRID_ROUNDING_MAX);
            rc = TD_ERANGE;
            goto out_free;
        }
    }
    rc = 0;
out_free:
    free(ured);
    free(u0);
    if (rc)
        modes_free(out);
    return rc;
}
