/* Condition monitoring (monitor/cm.h) against closed forms: a constant-
 * amplitude torque's damage and damage rate (n / N(S_ar) per cycle), a sine's
 * density (its peak bin, Parseval: the integral is A^2 / 2), a resonator's
 * tracked frequency and its drift against a model, the alarms told, the
 * skipped non-finite samples, a new start-up, the offset, and bad
 * configurations named. */
#include <math.h>
#include <pthread.h>
#include <stdatomic.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cmocka.h>

#include "common/err.h"
#include "monitor/cm.h"
#include "monitor/fatigue.h"

#define FS 1000.0

#define assert_rel(a, b, tol)                                                                      \
    do {                                                                                           \
        double a_ = (a), b_ = (b);                                                                 \
        if (!(fabs(a_ - b_) <= (tol)*fabs(b_)))                                                    \
            fail_msg("%s = %.17g, expected %.17g (rel tol %g)", #a, a_, b_, (double)(tol));        \
    } while (0)

static plant_t plant;

static int setup(void **state)
{
    (void)state;
    return plant_reference(&plant);
}

static cm_config_t config(int segment, double window_s)
{
    return (cm_config_t){.plant = &plant,
                         .fs_hz = FS,
                         .spectrum_window_s = window_s,
                         .spectrum_segment = segment,
                         .eval_s = 1.0,
                         .rate_window_s = 10.0};
}

static frame_t frame(long k, double t0, double in, double out, double housing)
{
    frame_t f;
    memset(&f, 0, sizeof f);
    for (int c = 0; c < FRAME_N_CHANNELS; c++)
        f.v[c] = 0;
    f.t = t0 + k / FS;
    f.plant_t = k / FS;
    f.v[FRAME_CH_shaft_in_torque_Nm] = in;
    f.v[FRAME_CH_shaft_out_torque_Nm] = out;
    f.v[FRAME_CH_housing_angle_rad] = housing;
    return f;
}

static int section_on(const cm_fatigue_t *f, cm_channel_t ch)
{
    for (int i = 0; i < f->n_sections; i++)
        if (f->s[i].channel == ch)
            return i;
    return -1;
}

static void test_channels(void **state)
{
    (void)state;
    assert_int_equal(cm_channel_find("shaft_in_torque_Nm"), CM_SHAFT_IN);
    assert_int_equal(cm_channel_find("shaft_out_torque_Nm"), CM_SHAFT_OUT);
    assert_int_equal(cm_channel_find("housing_angle_rad"), CM_HOUSING);
    assert_int_equal(cm_channel_find("motor_speed_rpm"), -1);
    assert_int_equal(cm_channel_find(NULL), -1);
    assert_string_equal(cm_channel_units[CM_HOUSING], "rad");
}

static void bad(cm_config_t c, const char *field)
{
    char why[200] = "";
    cm_t *cm = cm_create(&c, why, sizeof why);
    if (cm) {
        cm_destroy(cm);
        fail_msg("accepted a bad %s", field);
    }
    if (!strstr(why, field))
        fail_msg("why '%s' does not name %s", why, field);
}

static void test_bad_config(void **state)
{
    (void)state;
    cm_config_t c = config(1024, 10);
    c.plant = NULL;
    bad(c, "plant");
    c = config(1024, 10);
    c.fs_hz = 0;
    bad(c, "fs_hz");
    c = config(1024, 10);
    c.spectrum_window_s = NAN;
    bad(c, "spectrum_window_s");
    c = config(1024, 10);
    c.eval_s = -1;
    bad(c, "eval_s");
    c = config(1024, 10);
    c.rate_window_s = 0.5;
    bad(c, "rate_window_s");
    c.rate_window_s = CM_RATE_SLOTS * 1.0;
    bad(c, "rate_window_s");
    c = config(1024, 10);
    c.n_modes = CM_MAX_TRACK + 1;
    lin_mode_t m[CM_MAX_TRACK + 1] = {{0}};
    c.modes = m;
    bad(c, "n_modes");
    c = config(1024, 10);
    c.band_rel = 1;
    bad(c, "band_rel");
    c = config(3, 10);
    bad(c, "segment");
    cm_destroy(NULL);
}

/* Before any frame: the offset, rates unknown, no density. */
static void test_initial(void **state)
{
    (void)state;
    double off[PLANT_MAX_SECTIONS] = {0.25, 0.5};
    cm_config_t c = config(1024, 10);
    c.damage_offset = off;
    char why[200];
    cm_t *cm = cm_create(&c, why, sizeof why);
    assert_non_null(cm);
    cm_fatigue_t f;
    cm_fatigue(cm, &f);
    assert_int_equal(f.n_sections, plant.n_sections);
    for (int i = 0; i < f.n_sections; i++) {
        assert_string_equal(f.s[i].name, plant.sections[i].name);
        assert_string_equal(f.s[i].material, plant.materials[plant.sections[i].material].name);
        assert_true(f.s[i].damage == off[i] && f.s[i].damage_closed == off[i]);
        assert_true(isnan(f.s[i].rate_per_h) && isnan(f.s[i].life_h));
    }
    assert_true(isnan(f.rate_max_per_h) && isnan(f.drift_max_pct));
    assert_int_equal(cm_bins(cm), 513);
    cm_spectrum_info_t si;
    double psd[513];
    assert_int_equal(cm_spectrum(cm, CM_HOUSING, psd, 513, &si), TD_EUNAVAIL);
    assert_int_equal(si.segments, 0);
    assert_int_equal(cm_spectrum(cm, (cm_channel_t)CM_N_CHANNELS, psd, 513, &si), TD_EINVAL);
    cm_destroy(cm);
}

/* A 10 Hz sine of torque on the input shaft, equivalent stress amplitude
 * 300 MPa (above S_e): every cycle adds fatigue_cycle_damage(2 S_a, 0, 1), so
 * the damage over 30 s is what a fatigue_t fed the same samples counts, and
 * the rate is that per cycle times 36 000 cycles per hour. The fatigue_rate
 * alarm of the monitor told raises. */
static void test_fatigue_sine(void **state)
{
    (void)state;
    double off[PLANT_MAX_SECTIONS] = {0.125, 0};
    cm_config_t c = config(1024, 10);
    c.damage_offset = off;
    char why[200];
    cm_t *cm = cm_create(&c, why, sizeof why);
    assert_non_null(cm);
    fatigue_t *ref = fatigue_create(&plant, NULL, why, sizeof why);
    assert_non_null(ref);
    int i_in = -1;
    for (int i = 0; i < plant.n_sections; i++)
        if (plant.sections[i].torque == PLANT_TORQUE_IN)
            i_in = i;
    assert_true(i_in >= 0);
    const plant_section_t *sec = &plant.sections[i_in];
    const plant_material_t *mat = &plant.materials[sec->material];
    double Sa = 300e6, Ta = Sa / fatigue_section_stress(sec, 1.0);
    alarm_def_t def = {"fat", ALARM_Q_fatigue_rate, 0, ALARM_HIGH, ALARM_WARNING, 0, 0, 0, false};
    def.threshold = 0.5 * fatigue_cycle_damage(mat, 2 * Sa, 0, 1) * 36000;
    monitor_config_t mc = {
        .Mn = 143, .window_s = 1, .speed_n_rpm = 1480, .alarms = &def, .n_alarms = 1};
    monitor_t *mon = monitor_create(&mc, why, sizeof why);
    assert_non_null(mon);
    enum { N = 30001 };
    frame_t *fr = malloc(N * sizeof *fr);
    double *x = malloc(N * sizeof *x);
    assert_non_null(fr);
    assert_non_null(x);
    for (long k = 0; k < N; k++) {
        x[k] = Ta * sin(2 * M_PI * k / 100.0);
        fr[k] = frame(k, 1000.0, x[k], 0, 0);
    }
    for (long k = 0; k < N; k += 777) /* batches of any size */
        cm_feed(cm, fr + k, (size_t)(k + 777 <= N ? 777 : N - k), mon);
    fatigue_feed(ref, PLANT_TORQUE_IN, x, N);
    cm_fatigue_t f;
    cm_fatigue(cm, &f);
    assert_rel(f.t, 1030.0, 1e-12);
    int s = section_on(&f, CM_SHAFT_IN);
    assert_int_equal(s, i_in);
    fatigue_account_t acc, closed;
    fatigue_account(ref, i_in, &acc);
    fatigue_account_closed(ref, i_in, &closed);
    assert_rel(f.s[s].damage, 0.125 + acc.damage, 1e-12);
    assert_rel(f.s[s].damage_closed, 0.125 + closed.damage, 1e-12);
    assert_rel(f.s[s].cycles, acc.cycles, 1e-12);
    assert_rel(f.s[s].cycles, 300, 0.01);
    double d1 = fatigue_cycle_damage(mat, 2 * Sa, 0, 1);
    assert_rel(closed.damage, 299 * d1, 0.01);
    assert_rel(f.s[s].rate_per_h, d1 * 36000, 0.02);
    assert_rel(f.rate_max_per_h, f.s[s].rate_per_h, 1e-12);
    assert_rel(f.s[s].life_h, (1 - f.s[s].damage) / f.s[s].rate_per_h, 1e-12);
    assert_rel(f.s[s].max_amplitude_Pa, Sa, 1e-6);
    int o = section_on(&f, CM_SHAFT_OUT); /* its torque is 0: no damage, rate 0, life infinite */
    assert_true(o >= 0);
    assert_true(f.s[o].damage == 0 && f.s[o].rate_per_h == 0 && isinf(f.s[o].life_h));
    alarm_t a;
    assert_int_equal(monitor_alarm(mon, "fat", &a), 0);
    assert_true(a.active);
    assert_rel(a.value, f.rate_max_per_h, 1e-12);
    free(fr);
    free(x);
    fatigue_destroy(ref);
    monitor_destroy(mon);
    cm_destroy(cm);
}

/* A sine of amplitude A at bin 41 of N = 1024 on the housing angle: the
 * density's largest bin is 41 and sum psd df = A^2 / 2 (Parseval, the
 * window-weighted variance). fmax-limited copies take the first bins. */
static void test_spectrum_sine(void **state)
{
    (void)state;
    cm_config_t c = config(1024, 10);
    char why[200];
    cm_t *cm = cm_create(&c, why, sizeof why);
    assert_non_null(cm);
    const double A = 0.02, df = FS / 1024;
    enum { N = 20001 };
    frame_t *fr = malloc(N * sizeof *fr);
    assert_non_null(fr);
    for (long k = 0; k < N; k++)
        fr[k] = frame(k, 0.0, 0, 0, A * sin(2 * M_PI * 41 * df * k / FS));
    cm_feed(cm, fr, N, NULL);
    double psd[513];
    cm_spectrum_info_t si;
    assert_int_equal(cm_spectrum(cm, CM_HOUSING, psd, 513, &si), 0);
    assert_rel(si.df_hz, df, 1e-12);
    assert_int_equal(si.bins, 513);
    assert_int_equal(si.segment, 1024);
    assert_rel(si.window_s, 10, 0);
    /* a 10 s window of 512-sample hops: 19 segments */
    assert_int_equal(si.segments, 19);
    size_t kmax = 0;
    double sum = 0;
    for (size_t k = 0; k < 513; k++) {
        sum += psd[k] * df;
        if (psd[k] > psd[kmax])
            kmax = k;
    }
    assert_int_equal(kmax, 41);
    assert_rel(sum, A * A / 2, 0.01);
    double part[10];
    assert_int_equal(cm_spectrum(cm, CM_HOUSING, part, 10, &si), 0);
    assert_memory_equal(part, psd, sizeof part);
    /* the torque channels were 0: a density of zeros */
    assert_int_equal(cm_spectrum(cm, CM_SHAFT_IN, psd, 513, &si), 0);
    for (size_t k = 0; k < 513; k++)
        assert_true(psd[k] == 0);
    free(fr);
    cm_destroy(cm);
}

/* A resonator (f_n = 41 Hz, zeta = 0.02) driven by deterministic noise on the
 * housing angle: tracked against a model at 41 Hz the drift is below 1 %;
 * against a model at 43.5 Hz it is about -5.7 %, and the monitor's
 * mode_drift_pct alarm (5 %) raises. */
static void resonance(frame_t *fr, long n)
{
    const double fn = 41, zeta = 0.02, w = 2 * M_PI * fn / FS;
    const double r = exp(-zeta * w), a1 = 2 * r * cos(w * sqrt(1 - zeta * zeta)), a2 = -r * r;
    double y1 = 0, y2 = 0;
    uint64_t s = 12345;
    for (long k = 0; k < n; k++) {
        s = s * 6364136223846793005ULL + 1442695040888963407ULL;
        double u = (double)(s >> 11) / 9007199254740992.0 - 0.5;
        double y = a1 * y1 + a2 * y2 + u;
        y2 = y1;
        y1 = y;
        fr[k] = frame(k, 5000.0, 0, 0, 1e-3 * y);
    }
}

static void test_tracking(void **state)
{
    (void)state;
    enum { N = 200001 };
    frame_t *fr = malloc(N * sizeof *fr);
    assert_non_null(fr);
    resonance(fr, N);
    const double model[2] = {41.0, 43.5};
    for (int j = 0; j < 2; j++) {
        lin_mode_t m = {.freq_hz = model[j], .damping_ratio = 0.02};
        cm_config_t c = config(4096, 200);
        c.modes = &m;
        c.n_modes = 1;
        alarm_def_t def = {"drift", ALARM_Q_mode_drift_pct, 5, ALARM_HIGH, ALARM_WARNING, 0.5, 0, 0,
                           false};
        monitor_config_t mc = {
            .Mn = 143, .window_s = 1, .speed_n_rpm = 1480, .alarms = &def, .n_alarms = 1};
        char why[200];
        monitor_t *mon = monitor_create(&mc, why, sizeof why);
        cm_t *cm = cm_create(&c, why, sizeof why);
        assert_non_null(cm);
        assert_non_null(mon);
        cm_feed(cm, fr, N, mon);
        cm_spectrum_info_t si;
        assert_int_equal(cm_spectrum(cm, CM_HOUSING, NULL, 0, &si), 0);
        assert_int_equal(si.n_track, 1);
        assert_rel(si.track[0].model_hz, model[j], 0);
        assert_int_equal(si.track[0].rc, 0);
        assert_string_equal(si.track[0].why, "");
        assert_rel(si.track[0].pk.freq_hz, 41.0, 0.01);
        double want = 100 * (41.0 - model[j]) / model[j];
        assert_true(fabs(si.track[0].drift_pct - want) < 1.0);
        /* not found on a channel without the resonance */
        cm_spectrum_info_t sz;
        assert_int_equal(cm_spectrum(cm, CM_SHAFT_IN, NULL, 0, &sz), 0);
        assert_int_not_equal(sz.track[0].rc, 0);
        assert_true(isnan(sz.track[0].drift_pct) && sz.track[0].why[0]);
        cm_fatigue_t f;
        cm_fatigue(cm, &f);
        assert_rel(f.drift_max_pct, fabs(si.track[0].drift_pct), 1e-12);
        alarm_t a;
        assert_int_equal(monitor_alarm(mon, "drift", &a), 0);
        assert_int_equal(a.active, j == 1);
        cm_destroy(cm);
        monitor_destroy(mon);
    }
    free(fr);
}

/* Frames whose channels are NaN (a rig's other channels' time stamps) change
 * nothing: the same damage and density as without them. */
static void test_nan_skipped(void **state)
{
    (void)state;
    enum { N = 12001 };
    frame_t *a = malloc(N * sizeof *a), *b = malloc(2 * N * sizeof *b);
    assert_non_null(a);
    assert_non_null(b);
    for (long k = 0; k < N; k++) {
        double x = 800 * sin(2 * M_PI * k / 37.0) + 300 * sin(2 * M_PI * k / 11.0);
        a[k] = frame(k, 0, x, -x, 1e-3 * x);
        b[2 * k] = a[k];
        b[2 * k + 1] = frame(k, 0.0002, NAN, NAN, NAN);
    }
    char why[200];
    cm_config_t c = config(1024, 10);
    cm_t *ca = cm_create(&c, why, sizeof why), *cb = cm_create(&c, why, sizeof why);
    assert_non_null(ca);
    assert_non_null(cb);
    cm_feed(ca, a, N, NULL);
    cm_feed(cb, b, 2 * N - 1, NULL);
    cm_fatigue_t fa, fb;
    cm_fatigue(ca, &fa);
    cm_fatigue(cb, &fb);
    for (int i = 0; i < fa.n_sections; i++) {
        assert_true(fa.s[i].damage > 0);
        assert_rel(fb.s[i].damage, fa.s[i].damage, 1e-12);
        assert_rel(fb.s[i].cycles, fa.s[i].cycles, 1e-12);
    }
    double pa[513], pb[513];
    cm_spectrum_info_t sa, sb;
    assert_int_equal(cm_spectrum(ca, CM_SHAFT_OUT, pa, 513, &sa), 0);
    assert_int_equal(cm_spectrum(cb, CM_SHAFT_OUT, pb, 513, &sb), 0);
    assert_int_equal(sa.segments, sb.segments);
    for (int k = 0; k < 513; k++)
        assert_rel(pb[k], pa[k], 1e-9);
    free(a);
    free(b);
    cm_destroy(ca);
    cm_destroy(cb);
}

/* A new start-up (plant_t back to 0) restarts the densities, not the damage. */
static void test_new_startup(void **state)
{
    (void)state;
    enum { N = 20001, M = 3001 };
    frame_t *fr = malloc((N + M) * sizeof *fr);
    assert_non_null(fr);
    for (long k = 0; k < N; k++)
        fr[k] = frame(k, 0, 2000 * sin(2 * M_PI * k / 50.0), 0, 1e-3 * sin(k * 0.3));
    for (long k = 0; k < M; k++) { /* the clock goes on, plant_t starts again */
        fr[N + k] = frame(k, N / FS, 2000 * sin(2 * M_PI * k / 50.0), 0, 1e-3 * sin(k * 0.3));
        fr[N + k].t = (N + k) / FS;
    }
    char why[200];
    cm_config_t c = config(1024, 10);
    cm_t *cm = cm_create(&c, why, sizeof why);
    assert_non_null(cm);
    cm_feed(cm, fr, N, NULL);
    cm_spectrum_info_t si;
    cm_fatigue_t f1, f2;
    assert_int_equal(cm_spectrum(cm, CM_HOUSING, NULL, 0, &si), 0);
    assert_int_equal(si.segments, 19);
    cm_fatigue(cm, &f1);
    cm_feed(cm, fr + N, M, NULL);
    assert_int_equal(cm_spectrum(cm, CM_HOUSING, NULL, 0, &si), 0);
    /* 3 s from the restart: (3000 - 1024) / 512 + 1 = 4 segments */
    assert_int_equal(si.segments, 4);
    cm_fatigue(cm, &f2);
    int s = section_on(&f2, CM_SHAFT_IN);
    assert_true(f2.s[s].damage_closed > f1.s[s].damage_closed);
    free(fr);
    cm_destroy(cm);
}

/* Readers on another thread while the feeder evaluates (the published copies
 * under the lock; run under TSan by make tsan-unit): every copy they take is
 * consistent, its damage never decreasing. */
typedef struct {
    cm_t *cm;
    atomic_bool stop;
    atomic_long reads;
    bool ok;
} reader_t;

static void *reader(void *arg)
{
    reader_t *r = arg;
    double last = 0;
    static double psd[513];
    while (!atomic_load(&r->stop)) {
        cm_fatigue_t f;
        cm_fatigue(r->cm, &f);
        int s = section_on(&f, CM_SHAFT_IN);
        if (s < 0 || f.s[s].damage_closed < last)
            r->ok = false;
        else
            last = f.s[s].damage_closed;
        cm_spectrum_info_t si;
        int rc = cm_spectrum(r->cm, CM_HOUSING, psd, 513, &si);
        if (rc != 0 && rc != TD_EUNAVAIL)
            r->ok = false;
        atomic_fetch_add(&r->reads, 1);
    }
    return NULL;
}

static void test_concurrent_readers(void **state)
{
    (void)state;
    char why[200];
    cm_config_t c = config(1024, 10);
    reader_t r = {.cm = cm_create(&c, why, sizeof why), .ok = true};
    assert_non_null(r.cm);
    atomic_init(&r.stop, false);
    atomic_init(&r.reads, 0);
    pthread_t th;
    assert_int_equal(pthread_create(&th, NULL, reader, &r), 0);
    /* the reader running before the feed (a loaded machine could let the whole
     * feed pass before its thread is scheduled): a bound, not a timing claim */
    for (int i = 0; i < 5000 && atomic_load(&r.reads) == 0; i++)
        nanosleep(&(struct timespec){.tv_nsec = 1000000}, NULL);
    enum { N = 1000 };
    frame_t fr[N];
    for (int b = 0; b < 30; b++) {
        for (long k = 0; k < N; k++) {
            long j = b * N + k;
            fr[k] = frame(j, 0, 3000 * sin(2 * M_PI * j / 40.0), 0, 1e-3 * sin(j * 0.25));
        }
        cm_feed(r.cm, fr, N, NULL);
    }
    atomic_store(&r.stop, true);
    pthread_join(th, NULL);
    assert_true(r.ok);
    assert_true(atomic_load(&r.reads) > 0);
    cm_destroy(r.cm);
}

/* monitor_quantity: a finite value is evaluated, a non-finite one ignored. */
static void test_monitor_quantity(void **state)
{
    (void)state;
    alarm_def_t def = {"fr", ALARM_Q_fatigue_rate, 1e-20, ALARM_HIGH, ALARM_WARNING, 0, 0, 0,
                       false};
    monitor_config_t mc = {
        .Mn = 143, .window_s = 1, .speed_n_rpm = 1480, .alarms = &def, .n_alarms = 1};
    char why[200];
    monitor_t *mon = monitor_create(&mc, why, sizeof why);
    assert_non_null(mon);
    alarm_t a;
    monitor_quantity(mon, ALARM_Q_fatigue_rate, NAN, 1.0);
    monitor_quantity(mon, ALARM_Q_fatigue_rate, INFINITY, 1.0);
    assert_int_equal(monitor_alarm(mon, "fr", &a), 0);
    assert_false(a.active);
    assert_true(isnan(a.value));
    monitor_quantity(mon, ALARM_Q_mode_drift_pct, 50, 2.0); /* another quantity */
    assert_int_equal(monitor_alarm(mon, "fr", &a), 0);
    assert_false(a.active);
    monitor_quantity(mon, ALARM_Q_fatigue_rate, 1e-17, 3.0);
    assert_int_equal(monitor_alarm(mon, "fr", &a), 0);
    assert_true(a.active);
    monitor_snapshot_t s;
    monitor_snapshot(mon, &s);
    assert_int_equal(s.n_active, 1);
    monitor_destroy(mon);
}

/* Resonators on the housing angle: f_n = f1 before frame k_switch, f2 from
 * it on (zeta = 0.02 both; deterministic noise). */
static void resonance_step(frame_t *fr, long n, double f1, double f2, long k_switch)
{
    const double zeta = 0.02;
    double y1 = 0, y2 = 0;
    uint64_t s = 777;
    for (long k = 0; k < n; k++) {
        double w = 2 * M_PI * (k < k_switch ? f1 : f2) / FS;
        double r = exp(-zeta * w), a1 = 2 * r * cos(w * sqrt(1 - zeta * zeta)), a2 = -r * r;
        s = s * 6364136223846793005ULL + 1442695040888963407ULL;
        double u = (double)(s >> 11) / 9007199254740992.0 - 0.5;
        double y = a1 * y1 + a2 * y2 + u;
        y2 = y1;
        y1 = y;
        fr[k] = frame(k, 1000.0, 0, 0, 1e-3 * y);
    }
}

/* What the baseline hook was told. */
static int hook_calls;
static cm_baseline_t hook_last;
static void hook(void *ctx, const cm_baseline_t *b)
{
    assert_true(ctx == &hook_calls);
    hook_calls++;
    hook_last = *b;
}

/* The baseline: none while the first window fills, learned over baseline_s
 * once it is full (the tracked 41 Hz), no shift while the drive stays; a
 * resonance 3 % lower shifts the mode by -3 % against the baseline (within
 * 0.5 %) and raises a mode_shift_pct alarm at 1.5 %, which stayed quiet
 * before; cm_baseline_learn relearns on the new drive, whose shift is then
 * about 0. */
static void test_baseline(void **state)
{
    (void)state;
    enum { N = 140001, SWITCH = 80000 };
    frame_t *fr = malloc(N * sizeof *fr);
    assert_non_null(fr);
    resonance_step(fr, N, 41.0, 41.0 * 0.97, SWITCH);
    lin_mode_t m = {.freq_hz = 41.0, .damping_ratio = 0.02};
    cm_config_t c = config(4096, 20);
    c.modes = &m;
    c.n_modes = 1;
    c.baseline_s = 30;
    alarm_def_t def = {"shift", ALARM_Q_mode_shift_pct, 1.5, ALARM_HIGH, ALARM_WARNING, 0.5, 0, 0,
                       false};
    monitor_config_t mc = {
        .Mn = 143, .window_s = 1, .speed_n_rpm = 1480, .alarms = &def, .n_alarms = 1};
    char why[200];
    monitor_t *mon = monitor_create(&mc, why, sizeof why);
    cm_t *cm = cm_create(&c, why, sizeof why);
    assert_non_null(cm);
    assert_non_null(mon);
    hook_calls = 0;
    cm_set_baseline_hook(cm, hook, &hook_calls);
    cm_spectrum_info_t si;
    cm_fatigue_t f;
    alarm_t a;
    cm_baseline_t bg;
    cm_baseline_get(cm, &bg);
    assert_true(isnan(bg.t) && isnan(bg.freq_hz[CM_HOUSING][0]) && bg.n_modes == 1);
    /* 15 s: the 20 s window is not full, nothing learned */
    cm_feed(cm, fr, 15000, mon);
    cm_spectrum(cm, CM_HOUSING, NULL, 0, &si);
    assert_true(si.base_learning && isnan(si.base_t) && isnan(si.track[0].base_hz));
    assert_true(isnan(si.track[0].shift_pct));
    /* to 70 s: full at about 20 s, learned over 30 s from then */
    cm_feed(cm, fr + 15000, 55000, mon);
    cm_spectrum(cm, CM_HOUSING, NULL, 0, &si);
    assert_false(si.base_learning);
    assert_true(si.base_t > 1000 + 49 && si.base_t < 1000 + 52);
    assert_rel(si.track[0].base_hz, 41.0, 0.005);
    assert_true(fabs(si.track[0].shift_pct) < 0.5);
    /* the hook: told once, with what the spectrum says */
    assert_int_equal(hook_calls, 1);
    assert_true(hook_last.t == si.base_t && hook_last.n_modes == 1);
    assert_true(hook_last.freq_hz[CM_HOUSING][0] == si.track[0].base_hz);
    assert_true(hook_last.model_hz[0] == 41.0);
    cm_baseline_get(cm, &bg);
    assert_true(bg.t == si.base_t && bg.freq_hz[CM_HOUSING][0] == si.track[0].base_hz);
    cm_fatigue(cm, &f);
    assert_rel(f.shift_max_pct, fabs(si.track[0].shift_pct), 1e-12);
    assert_int_equal(monitor_alarm(mon, "shift", &a), 0);
    assert_false(a.active);
    /* to the end: 40 s of the lower resonance fill the window */
    cm_feed(cm, fr + 70000, N - 70000, mon);
    cm_spectrum(cm, CM_HOUSING, NULL, 0, &si);
    double base = si.track[0].base_hz;
    assert_true(fabs(si.track[0].shift_pct + 3.0) < 0.5);
    assert_rel(si.track[0].shift_pct, 100 * (si.track[0].pk.freq_hz - base) / base, 1e-12);
    assert_int_equal(monitor_alarm(mon, "shift", &a), 0);
    assert_true(a.active);
    /* relearn on the new drive: a window (20 s) of data after the request, then 30 s */
    assert_int_equal(cm_baseline_learn(cm), 0);
    resonance_step(fr, 60001, 41.0 * 0.97, 41.0 * 0.97, 0);
    for (long k = 0; k < 60001; k++)
        fr[k].t += (N + 1) / FS, fr[k].plant_t += (N + 1) / FS;
    cm_feed(cm, fr, 2000, mon);
    cm_spectrum(cm, CM_HOUSING, NULL, 0, &si);
    assert_true(si.base_learning && isnan(si.track[0].shift_pct));
    cm_feed(cm, fr + 2000, 47000, mon); /* 49 s after the request: still learning */
    cm_spectrum(cm, CM_HOUSING, NULL, 0, &si);
    assert_true(si.base_learning && isnan(si.track[0].base_hz));
    cm_feed(cm, fr + 49000, 12001, mon);
    cm_spectrum(cm, CM_HOUSING, NULL, 0, &si);
    assert_false(si.base_learning);
    assert_rel(si.track[0].base_hz, 41.0 * 0.97, 0.005);
    assert_true(fabs(si.track[0].shift_pct) < 0.5);
    assert_int_equal(monitor_alarm(mon, "shift", &a), 0);
    assert_false(a.active);
    assert_int_equal(hook_calls, 2);
    assert_rel(hook_last.freq_hz[CM_HOUSING][0], 41.0 * 0.97, 0.005);
    cm_destroy(cm);

    /* a stored baseline: taken at once, no learning, no hook; the lower resonance then reads
     * -3 % as soon as its window is full */
    cm = cm_create(&c, why, sizeof why);
    assert_non_null(cm);
    hook_calls = 0;
    cm_set_baseline_hook(cm, hook, &hook_calls);
    cm_baseline_t set = {.t = 500, .n_modes = 1, .model_hz = {41.0}};
    for (int ch = 0; ch < CM_N_CHANNELS; ch++)
        set.freq_hz[ch][0] = ch == CM_HOUSING ? 41.0 : NAN;
    cm_baseline_t badb = set;
    badb.n_modes = 2;
    assert_int_equal(cm_baseline_set(cm, &badb), TD_EINVAL);
    badb = set;
    badb.model_hz[0] = 41.5; /* another model's */
    assert_int_equal(cm_baseline_set(cm, &badb), TD_EINVAL);
    badb = set;
    badb.freq_hz[CM_SHAFT_IN][0] = -1;
    assert_int_equal(cm_baseline_set(cm, &badb), TD_EINVAL);
    assert_int_equal(cm_baseline_set(cm, NULL), TD_EINVAL);
    cm_baseline_get(cm, &bg);
    assert_true(isnan(bg.t));
    assert_int_equal(cm_baseline_set(cm, &set), 0);
    cm_spectrum(cm, CM_HOUSING, NULL, 0, &si);
    assert_false(si.base_learning);
    assert_true(si.base_t == 500 && si.track[0].base_hz == 41.0);
    resonance_step(fr, 40001, 41.0 * 0.97, 41.0 * 0.97, 0);
    cm_feed(cm, fr, 40001, NULL);
    assert_false(si.base_learning);
    cm_spectrum(cm, CM_HOUSING, NULL, 0, &si);
    assert_true(si.track[0].base_hz == 41.0 && fabs(si.track[0].shift_pct + 3.0) < 0.5);
    cm_spectrum(cm, CM_SHAFT_IN, NULL, 0, &si);
    assert_true(isnan(si.track[0].base_hz) && isnan(si.track[0].shift_pct));
    assert_int_equal(hook_calls, 0);
    cm_baseline_get(cm, &bg);
    assert_true(bg.t == 500 && bg.freq_hz[CM_HOUSING][0] == 41.0);
    free(fr);
    cm_destroy(cm);
    monitor_destroy(mon);
}

/* cm_spectrum_recent: the full window is cm_spectrum's density; a shorter one
 * averages fewer segments (k = round(2 W fs / N) - 1) and says the window it
 * used; windows outside [N / fs, configured] and bad channels are refused. */
static void test_spectrum_recent(void **state)
{
    (void)state;
    cm_config_t c = config(1024, 10);
    char why[200];
    cm_t *cm = cm_create(&c, why, sizeof why);
    assert_non_null(cm);
    enum { N = 20001 };
    frame_t *fr = malloc(N * sizeof *fr);
    assert_non_null(fr);
    resonance_step(fr, N, 41.0, 41.0, 0);
    double psd[513], full[513];
    cm_spectrum_info_t si, sf;
    assert_int_equal(cm_spectrum_recent(cm, CM_HOUSING, 10, psd, 513, &si), TD_EUNAVAIL);
    cm_feed(cm, fr, N, NULL);
    assert_true(fabs(cm_window_min_s(cm) - 1.024) < 1e-12);
    assert_int_equal(cm_spectrum(cm, CM_HOUSING, full, 513, &sf), 0);
    assert_int_equal(cm_spectrum_recent(cm, CM_HOUSING, 10, psd, 513, &si), 0);
    assert_int_equal(si.segments, 19);
    assert_rel(si.window_s, 20 * 512 / FS, 1e-12);
    for (int k = 0; k < 513; k++)
        assert_rel(psd[k], full[k], 1e-12);
    assert_int_equal(cm_spectrum_recent(cm, CM_HOUSING, 3, psd, 513, &si), 0);
    assert_int_equal(si.segments, 5); /* round(3000 / 512) - 1 */
    assert_rel(si.window_s, 6 * 512 / FS, 1e-12);
    double sum = 0, sumf = 0;
    for (int k = 0; k < 513; k++)
        sum += psd[k], sumf += full[k];
    assert_true(sum > 0 && fabs(sum - sumf) < 0.5 * sumf); /* the same signal's power */
    assert_int_equal(cm_spectrum_recent(cm, CM_HOUSING, 1.024, psd, 513, &si), 0);
    assert_int_equal(si.segments, 1);
    assert_int_equal(cm_spectrum_recent(cm, CM_HOUSING, 1.0, psd, 513, &si), TD_EINVAL);
    assert_int_equal(cm_spectrum_recent(cm, CM_HOUSING, 10.5, psd, 513, &si), TD_EINVAL);
    assert_int_equal(cm_spectrum_recent(cm, CM_HOUSING, NAN, psd, 513, &si), TD_EINVAL);
    assert_int_equal(cm_spectrum_recent(cm, CM_N_CHANNELS, 5, psd, 513, &si), TD_EINVAL);
    assert_int_equal(cm_spectrum_recent(cm, CM_HOUSING, 5, psd, 512, &si), TD_EINVAL);
    assert_int_equal(cm_spectrum_recent(cm, CM_HOUSING, 5, NULL, 513, &si), TD_EINVAL);
    free(fr);
    cm_destroy(cm);
}

/* The defaults hold an alarm on each new quantity (docs/operations.md). */
static void test_default_alarms(void **state)
{
    (void)state;
    int n;
    const alarm_def_t *d = monitor_default_alarms(&n);
    int fr = -1, md = -1, ms = -1;
    for (int i = 0; i < n; i++) {
        if (d[i].qty == ALARM_Q_mode_shift_pct)
            ms = i;
        if (d[i].qty == ALARM_Q_fatigue_rate)
            fr = i;
        if (d[i].qty == ALARM_Q_mode_drift_pct)
            md = i;
    }
    assert_true(fr >= 0 && md >= 0);
    /* between nominal (~1e-35 /h) and resonance (~1e-17 /h), docs/fatigue.md */
    assert_true(d[fr].threshold > 1e-33 && d[fr].threshold < 1e-19);
    /* above the offsets of nominal running (2.2 %, 9.4 % under semi-active damping) */
    assert_true(d[md].threshold > 9.4 && d[md].threshold < 20);
    assert_true(d[md].on_delay_s >= 60);
    /* docs/spectrum.md §6: above the scatter against the baseline (0.81 % at most, 0.41 % held
     * 60 s), below the smallest shift of a 10 % softer coupling_3 (1.93 %, semi-active); it
     * clears above the held scatter, and holds longer than one stray reading */
    assert_true(ms >= 0 && d[ms].threshold > 0.81 && d[ms].threshold < 1.93);
    assert_true(d[ms].threshold - d[ms].deadband > 0.41);
    assert_true(d[ms].on_delay_s >= 30);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_channels),
        cmocka_unit_test(test_bad_config),
        cmocka_unit_test(test_initial),
        cmocka_unit_test(test_fatigue_sine),
        cmocka_unit_test(test_spectrum_sine),
        cmocka_unit_test(test_tracking),
        cmocka_unit_test(test_nan_skipped),
        cmocka_unit_test(test_new_startup),
        cmocka_unit_test(test_concurrent_readers),
        cmocka_unit_test(test_monitor_quantity),
        cmocka_unit_test(test_default_alarms),
        cmocka_unit_test(test_baseline),
        cmocka_unit_test(test_spectrum_recent),
    };
    return cmocka_run_group_tests(tests, setup, NULL);
}
