/* Retarding torque (eq. 8), square and stochastic step variants. */
#include "load.h"

#include <math.h>

#include "common/err.h"

void load_default(load_t *l)
{
    l->kind = LOAD_SQUARE;
    l->k = 1.0;
    l->a = 1.0;
    l->Mn = 143.0;
    l->speed_n = 1465.0;
    l->seed = 1;
}

int load_check(const load_t *l)
{
    if (!(l->k > 0) || !(l->a >= 0) || !(l->Mn > 0) || !(l->speed_n > 0) || !isfinite(l->k) ||
        !isfinite(l->a) || !isfinite(l->Mn) || !isfinite(l->speed_n))
        return TD_EINVAL;
    return 0;
}

/* splitmix64 (Steele, Lea, Flood 2014): a well-mixed hash of (seed, index). */
static uint64_t mix(uint64_t z)
{
    z += 0x9e3779b97f4a7c15ULL;
    z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
    z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
    return z ^ (z >> 31);
}

double load_level(const load_t *l, double theta_r)
{
    double ph = l->k * theta_r / M_PI;
    double fl = floor(ph);
    if (l->kind == LOAD_SQUARE) { /* sgn(sin(pi ph)): +1 on even half-periods */
        if (ph == fl)
            return 0.0;
        return fmod(fl, 2.0) == 0.0 ? 1.0 : -1.0;
    }
    int64_t j = (int64_t)fl;
    uint64_t h = mix(l->seed ^ mix((uint64_t)j));
    return 2.0 * ((double)(h >> 11) * 0x1.0p-53) - 1.0;
}

double load_torque(const load_t *l, double ratio, double theta_r, double omega_r)
{
    double omega_n = l->speed_n * (2.0 * M_PI / 60.0) * ratio; /* tool, rad/s */
    double m = (l->Mn / ratio) / omega_n * omega_r * (1.0 + l->a * load_level(l, theta_r));
    return m > 0 ? m : 0.0;
}
