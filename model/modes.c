/* Storage and normalisation of natural modes. */
#include "modes.h"

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

int modes_alloc(modes_t *m, const chain_t *c, int n)
{
    memset(m, 0, sizeof *m);
    m->n_modes = n;
    m->n_red = c->n_red;
    m->n_full = c->n_full;
    size_t nn = n > 0 ? (size_t)n : 1;
    m->freq_hz = calloc(nn, sizeof *m->freq_hz);
    m->modal_mass = calloc(nn, sizeof *m->modal_mass);
    m->housing = calloc(nn * PLANT_MAX_GEARS, sizeof *m->housing);
    m->u_full = calloc(nn * (size_t)c->n_full, sizeof *m->u_full);
    m->residual = calloc(nn, sizeof *m->residual);
    if (!m->freq_hz || !m->modal_mass || !m->housing || !m->u_full || !m->residual) {
        modes_free(m);
        return TD_ENOMEM;
    }
    return 0;
}

void modes_free(modes_t *m)
{
    if (!m)
        return;
    free(m->freq_hz);
    free(m->modal_mass);
    free(m->housing);
    free(m->u_full);
    free(m->residual);
    memset(m, 0, sizeof *m);
}

void modes_scale(modes_t *m, int k, double s)
{
    double *u = m->u_full + (size_t)k * m->n_full;
    for (int i = 0; i < m->n_full; i++)
        u[i] *= s;
    for (int g = 0; g < PLANT_MAX_GEARS; g++)
        m->housing[k * PLANT_MAX_GEARS + g] *= s;
    m->modal_mass[k] *= s * s;
}

void modes_normalise(modes_t *m, const chain_t *c, int k)
{
    const double *u = m->u_full + (size_t)k * m->n_full;
    double amax = 0.0;
    for (int i = 0; i < c->n_full; i++)
        if (fabs(u[i]) > amax)
            amax = fabs(u[i]);
    if (amax == 0.0)
        return;
    /* the motor end is node 0; if it is (numerically) still, use the largest */
    double ref = u[0];
    if (fabs(ref) < 1e-9 * amax) {
        for (int i = 0; i < c->n_full; i++)
            if (fabs(u[i]) == amax) {
                ref = u[i];
                break;
            }
    }
    modes_scale(m, k, (ref < 0 ? -1.0 : 1.0) / amax);
}
