/* Peak tracking (monitor/modes_track.h) on the analytic response spectrum of
 * a single-degree-of-freedom oscillator, on the Welch PSD of one simulated
 * exactly (white-noise force held over each sample), and the choice of the
 * modes to track from the reference drive's linearisation. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include <cmocka.h>

#include "common/err.h"
#include "model/plant.h"
#include "monitor/modes_track.h"
#include "monitor/spectrum.h"

static uint64_t rng_state = 0x2545f4914f6cdd1dULL;
static double rng_uniform(void)
{
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return ((rng_state * 0x2545f4914f6cdd1dULL) >> 11) * 0x1.0p-53 + 0x1.0p-54;
}
static double rng_normal(void)
{
    return sqrt(-2.0 * log(rng_uniform())) * cos(2.0 * M_PI * rng_uniform());
}

/* |H(f)|^2 of x'' + 2 zeta w x' + w^2 x = F: proportional to the displacement
 * density under white-noise force. */
static double sdof_h2(double f, double fn, double zeta)
{
    double r = f / fn;
    return 1.0 / ((1 - r * r) * (1 - r * r) + (2 * zeta * r) * (2 * zeta * r));
}

/* The sampled analytic spectrum: f_n to 0.05 % and zeta to 3 % once the
 * half-power band spans 10 bins or more (the half-power points of |H|^2 are
 * at f_n sqrt(1 - 2 zeta^2 -+ 2 zeta sqrt(1 - zeta^2)): their midpoint is
 * f_n (1 - 1.5 zeta^2) and their distance 2 zeta f_n to O(zeta^2)); the maximum at
 * f_n sqrt(1 - 2 zeta^2). */
static void test_analytic_sdof(void **state)
{
    (void)state;
    struct {
        double fn, zeta, df;
    } cases[] = {{41.1, 0.012, 0.05}, {50.7, 0.016, 0.05}, {10.0, 0.05, 0.1}, {92.2, 0.0068, 0.02}};
    for (size_t c = 0; c < sizeof cases / sizeof cases[0]; c++) {
        enum { BINS = 8193 };
        static double psd[BINS];
        for (int k = 0; k < BINS; k++)
            psd[k] = 3e-4 * sdof_h2(k * cases[c].df, cases[c].fn, cases[c].zeta);
        mtrack_peak_t pk;
        char why[200] = "";
        double fn = cases[c].fn, z = cases[c].zeta;
        assert_int_equal(
            mtrack_peak(psd, BINS, cases[c].df, 0.85 * fn, 1.15 * fn, &pk, why, sizeof why), 0);
        double fr = fn * sqrt(1 - 2 * z * z);
        assert_true(fabs(pk.peak_hz / fr - 1) < 5e-4);
        double b = 2 * z * sqrt(1 - z * z);
        double mid = fn * 0.5 * (sqrt(1 - 2 * z * z - b) + sqrt(1 - 2 * z * z + b));
        assert_true(fabs(pk.freq_hz / mid - 1) < 5e-4);
        assert_true(fabs(pk.freq_hz / fn - 1) < 1.5 * z * z + 5e-4);
        assert_true(fabs(pk.damping_ratio / z - 1) < 0.03);
        assert_true(pk.bandwidth_bins >= 10);
        assert_true(pk.f_lo_hz < pk.freq_hz && pk.freq_hz < pk.f_hi_hz);
        assert_true(fabs(pk.peak / (3e-4 * sdof_h2(fr, fn, z)) - 1) < 0.02);
    }
}

/* x'' + 2 zeta w x' + w^2 x = u, u white and held over each sample h: the
 * exact discretisation x_{k+1} = Phi x_k + Gamma u_k (Phi = e^{Ah}, Gamma =
 * A^{-1} (Phi - I) b). Fed to a Welch estimator of 4096-sample segments at
 * 1 kHz (df = 0.244 Hz, the Hann window's 3 dB width 1.44 df = 0.35 Hz) for
 * 600 s (291 segments); the mode at f_n = 41.1 Hz, zeta = 0.02 (half-power
 * band 1.64 Hz = 6.7 bins) comes back within 0.5 % in frequency and 15 % in
 * damping ratio (the window's widening and the estimate's scatter: each bin
 * scatters by about 1.03 / sqrt(291) = 6 %). Over ten seeds: f_n within
 * -0.23 % .. +0.01 %, zeta within -7 % .. +12 %. */
static void test_simulated_sdof(void **state)
{
    (void)state;
    const double fs = 1000, h = 1 / fs, fn = 41.1, zeta = 0.02;
    const double w = 2 * M_PI * fn, sg = zeta * w, wd = w * sqrt(1 - zeta * zeta);
    double e = exp(-sg * h), co = cos(wd * h), si = sin(wd * h);
    double p00 = e * (co + sg / wd * si), p01 = e * si / wd;
    double p10 = -e * w * w / wd * si, p11 = e * (co - sg / wd * si);
    /* Gamma = A^{-1} (Phi - I) [0; 1], A^{-1} = [-2 zeta / w, -1 / w^2; 1, 0] */
    double g0 = -2 * zeta / w * p01 - (p11 - 1) / (w * w), g1 = p01;
    spec_config_t cfg = {.fs_hz = fs, .segment = 4096};
    char why[200] = "";
    spec_t *s = spec_create(&cfg, why, sizeof why);
    assert_non_null(s);
    enum { BATCH = 1000 };
    double x[BATCH], q = 0, v = 0;
    for (int sec = 0; sec < 600; sec++) {
        for (int i = 0; i < BATCH; i++) {
            double u = rng_normal();
            double qn = p00 * q + p01 * v + g0 * u;
            v = p10 * q + p11 * v + g1 * u;
            q = qn;
            x[i] = q;
        }
        assert_int_equal(spec_feed(s, x, BATCH), 0);
    }
    size_t nb = spec_bins(s);
    double *psd = malloc(nb * sizeof *psd);
    assert_non_null(psd);
    assert_int_equal(spec_psd(s, psd, nb), 291);
    mtrack_peak_t pk;
    assert_int_equal(mtrack_peak(psd, nb, spec_df(s), 0.9 * fn, 1.1 * fn, &pk, why, sizeof why), 0);
    assert_true(fabs(pk.freq_hz / fn - 1) < 0.005);
    assert_true(fabs(pk.damping_ratio / zeta - 1) < 0.15);
    free(psd);
    spec_destroy(s);
}

/* No peak: a monotone density, a maximum on the band's edge, a hump wider
 * than the band; bad bands and bad densities. */
static void test_no_peak_and_bad_input(void **state)
{
    (void)state;
    enum { BINS = 201 };
    double psd[BINS];
    mtrack_peak_t pk;
    memset(&pk, 0, sizeof pk);
    char why[200];
    for (int k = 0; k < BINS; k++)
        psd[k] = 1.0 / (1 + k);
    assert_int_equal(mtrack_peak(psd, BINS, 0.5, 10, 40, &pk, why, sizeof why), TD_ENOTFOUND);
    assert_non_null(strstr(why, "edge"));
    for (int k = 0; k < BINS; k++)
        psd[k] = sdof_h2(k * 0.5, 30, 0.01);
    assert_int_equal(mtrack_peak(psd, BINS, 0.5, 30.6, 50, &pk, why, sizeof why), TD_ENOTFOUND);
    for (int k = 0; k < BINS; k++)
        psd[k] = sdof_h2(k * 0.5, 30, 0.3); /* half-power band 18 Hz wide */
    assert_int_equal(mtrack_peak(psd, BINS, 0.5, 25, 35, &pk, why, sizeof why), TD_ENOTFOUND);
    assert_non_null(strstr(why, "half"));
    assert_true(pk.freq_hz == 0); /* untouched */
    assert_int_equal(mtrack_peak(psd, BINS, 0.5, 5, 70, &pk, why, sizeof why), 0);

    assert_int_equal(mtrack_peak(NULL, BINS, 0.5, 25, 35, &pk, why, sizeof why), TD_EINVAL);
    assert_int_equal(mtrack_peak(psd, BINS, 0.5, 25, 35, NULL, why, sizeof why), TD_EINVAL);
    assert_int_equal(mtrack_peak(psd, BINS, 0, 25, 35, &pk, why, sizeof why), TD_EINVAL);
    assert_int_equal(mtrack_peak(psd, BINS, NAN, 25, 35, &pk, why, sizeof why), TD_EINVAL);
    assert_int_equal(mtrack_peak(psd, BINS, 0.5, 0, 35, &pk, why, sizeof why), TD_EINVAL);
    assert_int_equal(mtrack_peak(psd, BINS, 0.5, 35, 25, &pk, why, sizeof why), TD_EINVAL);
    assert_int_equal(mtrack_peak(psd, BINS, 0.5, 25, 101, &pk, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "band"));
    assert_int_equal(mtrack_peak(psd, BINS, 0.5, 25, 25.9, &pk, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "3 bins"));
    psd[60] = NAN;
    assert_int_equal(mtrack_peak(psd, BINS, 0.5, 25, 35, &pk, why, sizeof why), TD_EINVAL);
    psd[60] = -1;
    assert_int_equal(mtrack_peak(psd, BINS, 0.5, 25, 35, &pk, NULL, 0), TD_EINVAL);
}

/* The modes worth tracking: oscillatory, mechanical, lightly damped, in the
 * range, by frequency, at most max; on the reference drive the two near 41
 * and 51 Hz that `torsion eigen --operating nominal` lists. */
static void test_targets(void **state)
{
    (void)state;
    static lin_result_t r;
    memset(&r, 0, sizeof r);
    const struct {
        double f, z, el;
    } m[] = {{0, 1, 0.9},       {2.1, 0.17, 0.02},  {15.8, 0.05, 0.8}, {41.1, 0.012, 0.2},
             {48.8, 0.2, 0.99}, {50.7, 0.016, 0.3}, {92.2, 0.007, 0.0}};
    r.n_modes = (int)(sizeof m / sizeof m[0]);
    for (int k = 0; k < r.n_modes; k++) {
        r.modes[k].freq_hz = m[k].f;
        r.modes[k].damping_ratio = m[k].z;
        r.modes[k].electrical = m[k].el;
    }
    lin_mode_t out[4];
    assert_int_equal(mtrack_targets(&r, 0, 200, out, 4), 3);
    assert_true(out[0].freq_hz == 41.1 && out[1].freq_hz == 50.7 && out[2].freq_hz == 92.2);
    assert_int_equal(mtrack_targets(&r, 0, 200, out, 2), 2);
    assert_true(out[1].freq_hz == 50.7);
    assert_int_equal(mtrack_targets(&r, 45, 60, out, 4), 1);
    assert_true(out[0].freq_hz == 50.7);
    assert_int_equal(mtrack_targets(&r, 0, 200, out, 0), 0);
    assert_int_equal(mtrack_targets(NULL, 0, 200, out, 2), TD_EINVAL);
    assert_int_equal(mtrack_targets(&r, 0, 200, NULL, 2), TD_EINVAL);
    assert_int_equal(mtrack_targets(&r, 0, 200, out, -1), TD_EINVAL);

    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    sim_config_t cfg;
    sim_config_default(&cfg);
    char why[640] = "";
    assert_int_equal(lin_operating_modes(&p, &cfg, p.gears[0].c_min, 200, &r, why, sizeof why), 0);
    assert_int_equal(mtrack_targets(&r, 0, 200, out, 2), 2);
    assert_true(fabs(out[0].freq_hz - 41.12) < 0.05);
    assert_true(fabs(out[1].freq_hz - 50.69) < 0.05);
}

/* The baseline: learning averages each mode over learn_s of frame time from
 * the first sample (a mode not found is left out of its mean, one never found
 * has no baseline), then stays fixed; the shift is relative to it; set and
 * relearn replace it; bad arguments are refused with the state untouched. */
static void test_baseline(void **state)
{
    (void)state;
    mtrack_base_t b;
    assert_int_equal(mtrack_base_learn(&b, 3, 10.0), 0);
    assert_true(isnan(mtrack_base_shift_pct(&b, 0, 41.0)));
    /* 11 samples at t = 100..110: mode 0 alternates 41 +- 0.1, mode 1 found every other
     * time at 50, mode 2 never */
    for (int i = 0; i <= 10; i++) {
        double f[3] = {41.0 + (i % 2 ? 0.1 : -0.1), i % 2 ? NAN : 50.0, NAN};
        int done = mtrack_base_add(&b, 100.0 + i, f);
        assert_int_equal(done, i == 10);
        assert_true(b.learning == (i < 10));
    }
    double mean0 = (6 * 40.9 + 5 * 41.1) / 11;
    assert_true(fabs(b.freq_hz[0] - mean0) < 1e-12);
    assert_true(fabs(b.freq_hz[1] - 50.0) < 1e-12);
    assert_true(isnan(b.freq_hz[2]));
    assert_true(b.t_set == 110.0);
    /* fixed: later samples change nothing */
    double far[3] = {30, 30, 30};
    assert_int_equal(mtrack_base_add(&b, 200, far), 0);
    assert_true(fabs(b.freq_hz[0] - mean0) < 1e-12);
    /* the shift: a mode 3 % lower reads -3 % */
    assert_true(fabs(mtrack_base_shift_pct(&b, 0, 0.97 * mean0) + 3.0) < 1e-9);
    assert_true(fabs(mtrack_base_shift_pct(&b, 1, 51.0) - 2.0) < 1e-9);
    assert_true(isnan(mtrack_base_shift_pct(&b, 2, 41.0))); /* never found */
    assert_true(isnan(mtrack_base_shift_pct(&b, 1, NAN)));  /* not found now */
    assert_true(isnan(mtrack_base_shift_pct(&b, 3, 41.0))); /* out of range */
    assert_true(isnan(mtrack_base_shift_pct(&b, -1, 41.0)));
    /* set */
    double set[2] = {40.0, NAN};
    assert_int_equal(mtrack_base_set(&b, 2, set, 300), 0);
    assert_false(b.learning);
    assert_true(fabs(mtrack_base_shift_pct(&b, 0, 41.0) - 2.5) < 1e-9);
    assert_true(isnan(mtrack_base_shift_pct(&b, 1, 50.0)));
    assert_true(b.t_set == 300.0);
    /* refusals leave the state */
    double badf[2] = {-1, 40};
    assert_int_equal(mtrack_base_set(&b, 2, badf, 1), TD_EINVAL);
    badf[0] = INFINITY;
    assert_int_equal(mtrack_base_set(&b, 2, badf, 1), TD_EINVAL);
    assert_int_equal(mtrack_base_set(&b, MTRACK_BASE_MODES + 1, set, 1), TD_EINVAL);
    assert_int_equal(mtrack_base_set(&b, 2, NULL, 1), TD_EINVAL);
    assert_int_equal(mtrack_base_learn(&b, 2, 0), TD_EINVAL);
    assert_int_equal(mtrack_base_learn(&b, 2, NAN), TD_EINVAL);
    assert_int_equal(mtrack_base_learn(&b, -1, 5), TD_EINVAL);
    assert_int_equal(mtrack_base_learn(NULL, 2, 5), TD_EINVAL);
    assert_true(fabs(b.freq_hz[0] - 40.0) < 1e-12 && b.t_set == 300.0);
    /* relearn: the baseline is forgotten; the first sample starts the clock */
    assert_int_equal(mtrack_base_learn(&b, 1, 5), 0);
    assert_true(isnan(mtrack_base_shift_pct(&b, 0, 41.0)));
    double one[1] = {42.0};
    assert_int_equal(mtrack_base_add(&b, 1000, one), 0);
    assert_int_equal(mtrack_base_add(&b, 1004.9, one), 0);
    assert_int_equal(mtrack_base_add(&b, 1005, one), 1);
    assert_true(fabs(b.freq_hz[0] - 42.0) < 1e-12);
    assert_int_equal(mtrack_base_add(NULL, 1, one), 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_analytic_sdof),
        cmocka_unit_test(test_simulated_sdof),
        cmocka_unit_test(test_no_peak_and_bad_input),
        cmocka_unit_test(test_targets),
        cmocka_unit_test(test_baseline),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
