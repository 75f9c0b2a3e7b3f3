/* Scan-bracketed Brent minimisation. */
#include "optimize.h"

#include <math.h>

#include "common/err.h"

#define SCAN_MAX 64

int opt_minimize(opt_fn_t f, void *arg, double lo, double hi, int n_scan, double tol,
                 opt_result_t *r)
{
    if (!(hi > lo) || n_scan < 3 || n_scan > SCAN_MAX || !(tol > 0))
        return TD_EINVAL;
    int err = 0;
    double xs[SCAN_MAX], fs[SCAN_MAX];
    r->evaluations = r->iterations = 0;
    int best = 0;
    for (int i = 0; i < n_scan; i++) {
        xs[i] = lo + (hi - lo) * i / (n_scan - 1);
        fs[i] = f(xs[i], arg, &err);
        r->evaluations++;
        if (err)
            return err;
        if (fs[i] < fs[best])
            best = i;
    }
    double a = xs[best > 0 ? best - 1 : 0], b = xs[best < n_scan - 1 ? best + 1 : n_scan - 1];
    /* Brent's localmin: x best so far, w second best, v previous w */
    const double cg = 0.5 * (3.0 - sqrt(5.0));
    double x = xs[best], w = x, v = x, fx = fs[best], fw = fx, fv = fx, d = 0.0, e = 0.0;
    while (b - a > tol && r->iterations < 200) {
        r->iterations++;
        double m = 0.5 * (a + b), t2 = 2.0 * (1e-10 * fabs(x) + 0.25 * tol);
        double p = 0, q = 0, rr = 0;
        if (fabs(e) > 0.25 * tol) { /* try a parabola through x, w, v */
            rr = (x - w) * (fx - fv);
            q = (x - v) * (fx - fw);
            p = (x - v) * q - (x - w) * rr;
            q = 2.0 * (q - rr);
            if (q > 0)
                p = -p;
            else
                q = -q;
            rr = e;
            e = d;
        }
        if (fabs(p) < fabs(0.5 * q * rr) && p > q * (a - x) && p < q * (b - x)) {
            d = p / q;
            double u = x + d;
            if (u - a < t2 || b - u < t2)
                d = x < m ? 0.25 * tol : -0.25 * tol;
        } else { /* golden section into the larger part */
            e = (x < m ? b : a) - x;
            d = cg * e;
        }
        double u = x + (fabs(d) >= 0.25 * tol ? d : (d > 0 ? 0.25 * tol : -0.25 * tol));
        double fu = f(u, arg, &err);
        r->evaluations++;
        if (err)
            return err;
        if (fu <= fx) {
            if (u < x)
                b = x;
            else
                a = x;
            v = w, fv = fw, w = x, fw = fx, x = u, fx = fu;
        } else {
            if (u < x)
                a = u;
            else
                b = u;
            if (fu <= fw || w == x) {
                v = w, fv = fw, w = u, fw = fu;
            } else if (fu <= fv || v == x || v == w) {
                v = u, fv = fu;
            }
        }
    }
    r->x = x;
    r->fx = fx;
    r->lo = a;
    r->hi = b;
    return 0;
}
