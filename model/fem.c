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

int fem_eigen(const fem_t *f, double fmax_hz, modes_t *out)
{
    const int n = f->n;
    const chain_t *ch = f->chain;
    size_t nn = (size_t)n * (size_t)n;
    double *a = malloc(nn * sizeof *a);
    double *b = malloc(nn * sizeof *b);
    double *z = malloc(nn * sizeof *z);
    double *w = malloc((size_t)n * sizeof *w);
    double *ured = malloc((size_t)n * sizeof *ured);
    lapack_int *ifail = malloc((size_t)n * sizeof *ifail);
    int rc = TD_ENOMEM;
    memset(out, 0, sizeof *out);
    if (!a || !b || !z || !w || !ured || !ifail)
        goto out_free;
    memcpy(a, f->k, nn * sizeof *a);
    memcpy(b, f->m, nn * sizeof *b);
    /* only the eigenpairs with w^2 in (-inf, wmax^2]: dsygvx, range 'V' */
    double wmax = 2.0 * M_PI * fmax_hz;
    lapack_int nm = 0;
    rc = TD_ELAPACK;
    if (LAPACKE_dsygvx(LAPACK_ROW_MAJOR, 1, 'V', 'V', 'U', n, a, n, b, n, -1.0, wmax * wmax, 0, 0,
                       0.0, &nm, w, z, n, ifail) != 0)
        goto out_free;
    rc = modes_alloc(out, ch, nm);
    if (rc)
        goto out_free;
    /* a free chain has exactly one rigid-body mode: the lowest eigenvalue,
     * which is round-off (< 1e-6 of the first elastic one), is exactly 0 */
    for (int k = 0; k < nm; k++) {
        double lam = w[k];
        bool rigid = k == 0 && (nm < 2 || fabs(lam) < 1e-6 * w[1]);
        out->freq_hz[k] = (rigid || lam <= 0) ? 0.0 : sqrt(lam) / (2.0 * M_PI);
        for (int i = 0; i < n; i++)
            ured[i] = z[(size_t)i * n + k]; /* eigenvectors are the columns, M-normalised */
        chain_expand(ch, ured, out->u_full + (size_t)k * ch->n_full);
        out->modal_mass[k] = 1.0;
        for (int g = 0; g < ch->plant.n_gears; g++)
            out->housing[k * PLANT_MAX_GEARS + g] =
                ch->housing_red[g] >= 0 ? ured[ch->housing_red[g]] : 0.0;
        modes_normalise(out, ch, k);
    }
    rc = 0;
out_free:
    free(a);
    free(b);
    free(z);
    free(w);
    free(ured);
    free(ifail);
    return rc;
}
