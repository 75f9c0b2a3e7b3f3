/* Windows (monitor/window.h) against closed forms, and the monitor
 * (monitor/monitor.h) fed frames of a known torque signal. */
#include <math.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>

#include <cmocka.h>

#include "common/err.h"

#include "monitor/monitor.h"
#include "monitor/window.h"

/* A sine of amplitude A sampled at 1 kHz over whole periods: pp -> 2A,
 * rms = A / sqrt(2), mean = offset; windows hold exactly 1000 samples. */
static void test_window_sine(void **state)
{
    (void)state;
    win_t w;
    win_init(&w, 1.0);
    const double A = 3.0, off = 0.5, f = 5.0;
    win_stats_t st;
    int closed = 0;
    for (int i = 0; i <= 3000; i++) {
        double t = 100.0 + i * 1e-3;
        if (win_add(&w, t, off + A * sin(2 * M_PI * f * i * 1e-3), &st)) {
            closed++;
            assert_int_equal(st.n, 1000);
            assert_true(fabs(st.t1 - st.t0 - 1.0) < 1e-12);
            assert_true(fabs(st.mean - off) < 1e-9);
            assert_true(fabs(st.rms - sqrt(off * off + A * A / 2)) < 1e-9);
            assert_true(fabs(st.pp - 2 * A) < 1e-9); /* samples hit the peaks at 5 Hz */
            assert_true(st.max == off + A || fabs(st.max - (off + A)) < 1e-9);
        }
    }
    assert_int_equal(closed, 3);
    /* non-finite samples are not counted */
    win_init(&w, 1.0);
    assert_false(win_add(&w, 0, NAN, &st));
    assert_false(win_add(&w, 0, 1, &st));
    assert_false(win_add(&w, 0.5, INFINITY, &st));
    assert_true(win_add(&w, 1.0, 3, &st));
    assert_int_equal(st.n, 1);
    assert_true(st.pp == 0 && st.mean == 1);
}

/* win_reset: the open window is forgotten (no statistics for it, ever); the
 * next sample starts a new window at its own time, even one earlier than the
 * forgotten window's (a new start-up), and the span is kept. */
static void test_window_reset(void **state)
{
    (void)state;
    win_t w;
    win_init(&w, 1.0);
    win_stats_t st;
    memset(&st, 0, sizeof st);
    for (int i = 0; i < 600; i++) /* 0.6 s of 100 at t = 50 */
        assert_false(win_add(&w, 50.0 + i * 1e-3, 100.0, &st));
    win_reset(&w);
    assert_int_equal(w.n, 0);
    assert_true(w.span_s == 1.0);
    /* a new start-up: the clock starts again at 0 */
    int closed = 0;
    for (int i = 0; i <= 1000; i++) {
        double x = i < 1000 ? (i % 2 ? -1.0 : 3.0) : 7.0;
        if (win_add(&w, i * 1e-3, x, &st)) {
            closed++;
            assert_int_equal(i, 1000); /* [0, 1) closes at t = 1, not before */
        }
    }
    assert_int_equal(closed, 1);
    assert_true(st.t0 == 0.0 && st.t1 == 1.0);
    assert_int_equal(st.n, 1000); /* none of the 600 forgotten samples */
    assert_true(st.min == -1.0 && st.max == 3.0 && st.pp == 4.0);
    assert_true(fabs(st.mean - 1.0) < 1e-12);
    assert_true(fabs(st.rms - sqrt(5.0)) < 1e-12);
    /* a gap: reset, and the sample after it opens [t, t + span) */
    win_reset(&w);
    assert_false(win_add(&w, 10.25, 2.0, &st));
    assert_false(win_add(&w, 11.0, 4.0, &st));
    assert_true(win_add(&w, 11.25, 0.0, &st));
    assert_true(st.t0 == 10.25 && st.t1 == 11.25);
    assert_int_equal(st.n, 2);
    assert_true(st.min == 2.0 && st.max == 4.0 && st.mean == 3.0);
    /* a reset of an empty window changes nothing */
    win_reset(&w);
    win_reset(&w);
    assert_false(win_add(&w, 20.0, 1.0, &st));
    assert_true(win_add(&w, 21.0, 1.0, &st));
    assert_int_equal(st.n, 1);
    assert_true(st.t0 == 20.0 && st.mean == 1.0 && st.pp == 0.0);
}

static frame_t frame(double t, double plant_t, double tin, double tout)
{
    frame_t f;
    memset(&f, 0, sizeof f);
    f.t = t;
    f.plant_t = plant_t;
    f.v[FRAME_CH_shaft_in_torque_Nm] = tin;
    f.v[FRAME_CH_shaft_out_torque_Nm] = tout;
    return f;
}

static monitor_config_t config(const alarm_def_t *defs, int n)
{
    monitor_config_t c = {.Mn = 143, .window_s = 1, .speed_n_rpm = 1465, .alarms = defs,
                          .n_alarms = n};
    return c;
}

static void test_monitor_figures(void **state)
{
    (void)state;
    monitor_config_t c = config(NULL, 0);
    char why[100];
    assert_null(monitor_create(&(monitor_config_t){.Mn = 0, .window_s = 1, .speed_n_rpm = 1},
                               why, sizeof why));
    assert_non_null(strstr(why, "must be > 0"));
    alarm_def_t twice[2] = {{.id = "a", .threshold = 1}, {.id = "a", .threshold = 2}};
    monitor_config_t ct = config(twice, 2);
    assert_null(monitor_create(&ct, why, sizeof why));
    assert_string_equal(why, "monitor: alarm a defined twice");
    monitor_t *m = monitor_create(&c, why, sizeof why);
    assert_non_null(m);
    monitor_snapshot_t s;
    monitor_snapshot(m, &s);
    assert_int_equal(s.frames, 0);
    assert_true(isnan(s.speed_dev_pct));
    /* input: 143 + 286 sin (pp 4 M_n), output: 4.25 times it; housing angle
     * 0.01 sin; motor speed 1465 * 0.9 (-10 %) */
    for (int i = 0; i <= 2000; i++) {
        double x = 143 + 286 * sin(2 * M_PI * 5 * i * 1e-3);
        frame_t f = frame(1e9 + i * 1e-3, i * 1e-3, x, 4.25 * x);
        f.v[FRAME_CH_housing_angle_rad] = -0.01 * sin(2 * M_PI * 5 * i * 1e-3);
        f.v[FRAME_CH_motor_speed_rpm] = 1465 * 0.9;
        monitor_feed(m, &f, 1);
    }
    monitor_snapshot(m, &s);
    assert_int_equal(s.frames, 2001);
    assert_true(fabs(s.pp_in - 4.0) < 1e-9);
    assert_true(fabs(s.pp_out - 17.0) < 1e-9);
    assert_true(fabs(s.rms_in - sqrt(1 + 2.0)) < 1e-9); /* (1 + (2)^2 / 2) per M_n^2 */
    assert_true(fabs(s.window_t0 - (1e9 + 1.0)) < 1e-6);
    assert_true(fabs(s.housing_peak_rad - 0.01) < 1e-9);
    assert_true(fabs(s.speed_dev_pct + 10) < 1e-9);
    assert_int_equal(s.n_active, 0);
    /* a new start-up (plant time back to 0) starts new windows: the old window's
     * figures stay until a new one completes */
    frame_t again = frame(1e9 + 2.002, 0.001, 143, 143 * 4.25);
    monitor_feed(m, &again, 1);
    monitor_snapshot(m, &s);
    assert_true(fabs(s.pp_in - 4.0) < 1e-9);
    monitor_destroy(m);
    monitor_destroy(NULL);
}

/* what on_event heard */
typedef struct {
    int n;
    monitor_alarm_event_t ev[16];
} sink_t;

static void sink(void *ctx, const monitor_alarm_event_t *ev)
{
    sink_t *k = ctx;
    if (k->n < 16)
        k->ev[k->n++] = *ev;
}

/* Feeds seconds [from, to) of a 5 Hz input torque of peak-to-peak pp M_n
 * (the output torque steady at 4.25 M_n: only the input's alarms see it). */
static void feed_pp(monitor_t *m, double from, double to, double pp)
{
    frame_t b[100];
    for (long i = lround(from * 1000); i < lround(to * 1000);) {
        size_t n = 0;
        for (; n < 100 && i < lround(to * 1000); n++, i++) {
            double x = 143 * (1 + pp / 2 * sin(2 * M_PI * 5 * i * 1e-3));
            b[n] = frame(1e9 + i * 1e-3, i * 1e-3, x, 4.25 * 143);
            b[n].v[FRAME_CH_motor_speed_rpm] = 1465;
        }
        monitor_feed(m, b, n);
    }
}

/* The defaults against a resonance: the input peak-to-peak alarm raises at
 * its on-delay, stays raised, clears after the off-delay, is acknowledged;
 * every transition reaches on_event and the ring with value and threshold. */
static void test_monitor_alarms(void **state)
{
    (void)state;
    int nd;
    const alarm_def_t *defs = monitor_default_alarms(&nd);
    assert_true(nd >= 8 && nd <= MONITOR_MAX_ALARMS);
    sink_t k = {0};
    monitor_config_t c = config(defs, nd);
    c.on_event = sink;
    c.event_ctx = &k;
    monitor_t *m = monitor_create(&c, NULL, 0);
    alarm_t a;
    assert_int_equal(monitor_alarm(m, "nope", &a), TD_ENOTFOUND);
    assert_int_equal(monitor_alarm(m, "shaft_in_pp_high", &a), 0);
    const double thr = a.def.threshold, on = a.def.on_delay_s, off = a.def.off_delay_s;
    feed_pp(m, 0, 5, 0.4); /* nominal: windows close at 1..4 s */
    assert_int_equal(monitor_alarm(m, "shaft_in_pp_high", &a), 0);
    assert_int_equal(alarm_state(&a), ALARM_NORMAL);
    assert_int_equal(k.n, 0);
    /* resonance from 5 s: first window beyond closes at 6 s, the raise at 6 + on */
    feed_pp(m, 5, 6 + on, thr + 1);
    monitor_alarm(m, "shaft_in_pp_high", &a);
    assert_int_equal(alarm_state(&a), ALARM_NORMAL);
    feed_pp(m, 6 + on, 7 + on, thr + 1);
    monitor_alarm(m, "shaft_in_pp_high", &a);
    assert_int_equal(alarm_state(&a), ALARM_ACTIVE_UNACKED);
    assert_int_equal(k.n, 1);
    assert_string_equal(k.ev[0].kind, "alarm_raise");
    assert_string_equal(k.ev[0].id, "shaft_in_pp_high");
    assert_true(fabs(k.ev[0].value - (thr + 1)) < 1e-6 && k.ev[0].threshold == thr);
    assert_true(fabs(k.ev[0].t - (1e9 + 6 + on)) < 1e-6);
    assert_non_null(strstr(k.ev[0].message, "shaft_in_pp_high raised (warning): shaft_in_pp"));
    assert_non_null(strstr(k.ev[0].message, "N m)"));
    monitor_snapshot_t s;
    monitor_snapshot(m, &s);
    assert_int_equal(s.n_active, 1);
    assert_int_equal(s.n_unacked, 1);
    /* held for 20 s: no flicker */
    feed_pp(m, 7 + on, 27 + on, thr + 0.2);
    assert_int_equal(k.n, 1);
    /* back to nominal: windows back close from 28 + on; clear at 28 + on + off */
    feed_pp(m, 27 + on, 28 + on + off, 0.4);
    monitor_alarm(m, "shaft_in_pp_high", &a);
    assert_int_equal(alarm_state(&a), ALARM_ACTIVE_UNACKED);
    feed_pp(m, 28 + on + off, 29 + on + off, 0.4);
    monitor_alarm(m, "shaft_in_pp_high", &a);
    assert_int_equal(alarm_state(&a), ALARM_CLEARED_UNACKED);
    assert_int_equal(k.n, 2);
    assert_string_equal(k.ev[1].kind, "alarm_clear");
    /* the acknowledgement */
    assert_int_equal(monitor_ack(m, "nope", 2e9, "ops"), TD_ENOTFOUND);
    assert_int_equal(monitor_ack(m, "speed_low", 2e9, "ops"), TD_ECONFLICT);
    assert_int_equal(monitor_ack(m, "shaft_in_pp_high", 2e9, "ops"), 0);
    monitor_alarm(m, "shaft_in_pp_high", &a);
    assert_int_equal(alarm_state(&a), ALARM_NORMAL);
    assert_string_equal(a.acked_by, "ops");
    assert_int_equal(k.n, 3);
    assert_string_equal(k.ev[2].kind, "alarm_ack");
    assert_string_equal(k.ev[2].who, "ops");
    assert_non_null(strstr(k.ev[2].message, "acknowledged by ops"));
    /* the ring has them, in order */
    monitor_alarm_event_t r[8];
    unsigned long newest = 0;
    assert_int_equal(monitor_events_since(m, 0, r, 8, &newest), 3);
    assert_int_equal(newest, 3);
    assert_true(r[0].seq == 1 && r[2].seq == 3);
    assert_int_equal(monitor_events_since(m, 2, r, 8, NULL), 1);
    assert_string_equal(r[0].kind, "alarm_ack");
    /* facts: storage error raises at once (on-delay 0), shelving */
    monitor_facts(m, &(monitor_facts_t){.t = 2e9 + 1, .storage_error = true});
    monitor_alarm(m, "storage_error", &a);
    assert_int_equal(alarm_state(&a), ALARM_ACTIVE_UNACKED);
    assert_int_equal(a.def.sev, ALARM_CRITICAL);
    assert_int_equal(monitor_shelve(m, "storage_error", 2e9 + 2, 0, "ops"), TD_EINVAL);
    assert_int_equal(monitor_shelve(m, "storage_error", 2e9 + 2, 60, "ops"), 0);
    monitor_alarm(m, "storage_error", &a);
    assert_int_equal(alarm_state(&a), ALARM_SHELVED);
    alarm_t all[MONITOR_MAX_ALARMS];
    assert_int_equal(monitor_alarms(m, all, MONITOR_MAX_ALARMS), nd);
    assert_string_equal(all[0].def.id, defs[0].id);
    assert_true(monitor_Mn(m) == 143);
    monitor_destroy(m);
}

/* A reload's new definitions: a raised alarm whose id stays keeps its state
 * and is judged by its new threshold; a new id starts normal; a dropped one
 * is gone; duplicate ids are refused with nothing changed. */
static void test_monitor_set_alarms(void **state)
{
    (void)state;
    int nd;
    const alarm_def_t *defs = monitor_default_alarms(&nd);
    monitor_config_t c = config(defs, nd);
    monitor_t *m = monitor_create(&c, NULL, 0);
    alarm_t a;
    assert_int_equal(monitor_alarm(m, "shaft_in_pp_high", &a), 0);
    const double thr = a.def.threshold, on = a.def.on_delay_s;
    feed_pp(m, 0, 7 + on, thr + 1); /* raised */
    monitor_alarm(m, "shaft_in_pp_high", &a);
    assert_int_equal(alarm_state(&a), ALARM_ACTIVE_UNACKED);
    const double raised = a.raised_t;
    alarm_def_t next[2] = {a.def, defs[1]};
    next[0].threshold = thr + 5; /* the running value is now below it */
    snprintf(next[1].id, sizeof next[1].id, "%s", "extra_pp");
    int kept = -1;
    char why[128];
    assert_int_equal(monitor_set_alarms(m, next, 2, &kept, why, sizeof why), 0);
    assert_int_equal(kept, 1);
    assert_int_equal(monitor_alarm(m, "shaft_out_pp_high", &a), TD_ENOTFOUND);
    assert_int_equal(monitor_alarm(m, "extra_pp", &a), 0);
    assert_int_equal(alarm_state(&a), ALARM_NORMAL);
    assert_int_equal(monitor_alarm(m, "shaft_in_pp_high", &a), 0);
    assert_int_equal(alarm_state(&a), ALARM_ACTIVE_UNACKED); /* kept */
    assert_true(a.raised_t == raised && a.def.threshold == thr + 5);
    monitor_snapshot_t s;
    monitor_snapshot(m, &s);
    assert_int_equal(s.n_active, 1);
    alarm_t all[MONITOR_MAX_ALARMS];
    assert_int_equal(monitor_alarms(m, all, MONITOR_MAX_ALARMS), 2);
    /* under the new threshold the same value clears it after the off-delay */
    feed_pp(m, 7 + on, 9 + on + next[0].off_delay_s, thr + 1);
    monitor_alarm(m, "shaft_in_pp_high", &a);
    assert_int_equal(alarm_state(&a), ALARM_CLEARED_UNACKED);
    /* refused: an id twice; nothing changed */
    next[1] = next[0];
    assert_int_equal(monitor_set_alarms(m, next, 2, NULL, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "shaft_in_pp_high defined twice"));
    assert_int_equal(monitor_alarm(m, "extra_pp", &a), 0);
    assert_int_equal(monitor_set_alarms(m, next, MONITOR_MAX_ALARMS + 1, NULL, why, sizeof why),
                     TD_EINVAL);
    assert_int_equal(monitor_set_alarms(m, NULL, 0, &kept, why, sizeof why), 0);
    assert_int_equal(kept, 0);
    assert_int_equal(monitor_alarms(m, all, MONITOR_MAX_ALARMS), 0);
    monitor_destroy(m);
}

/* Transitions beyond the ring's room before a consumer asks: the oldest
 * are gone, the rest come in order. */
static void test_monitor_ring(void **state)
{
    (void)state;
    alarm_def_t d = {.id = "st", .qty = ALARM_Q_storage_error, .threshold = 0.5, .latched = false};
    monitor_config_t c = config(&d, 1);
    monitor_t *m = monitor_create(&c, NULL, 0);
    for (int i = 0; i < MONITOR_EVENTS; i++) /* 2 * MONITOR_EVENTS transitions */
        for (int e = 0; e < 2; e++)
            monitor_facts(m, &(monitor_facts_t){.t = 1 + 2 * i + e, .storage_error = e == 0});
    monitor_alarm_event_t r[MONITOR_EVENTS + 4];
    unsigned long newest;
    size_t n = monitor_events_since(m, 0, r, MONITOR_EVENTS + 4, &newest);
    assert_int_equal(n, MONITOR_EVENTS);
    assert_int_equal(newest, 2 * MONITOR_EVENTS);
    assert_int_equal(r[0].seq, MONITOR_EVENTS + 1);
    assert_int_equal(r[n - 1].seq, 2 * MONITOR_EVENTS);
    assert_string_equal(r[n - 1].kind, "alarm_clear");
    monitor_destroy(m);
}

static void *feeder(void *arg)
{
    monitor_t *m = arg;
    frame_t batch[100];
    for (int k = 0; k < 50; k++) {
        for (int i = 0; i < 100; i++)
            batch[i] = frame(1e9 + (k * 100 + i) * 1e-3, (k * 100 + i) * 1e-3, 143, 143 * 4.25);
        monitor_feed(m, batch, 100);
    }
    return NULL;
}

/* what the threads test's on_event saw: seqs strictly increasing */
typedef struct {
    unsigned long last, n;
    int out_of_order;
} order_t;

static void in_order(void *ctx, const monitor_alarm_event_t *ev)
{
    order_t *o = ctx;
    o->out_of_order += ev->seq <= o->last;
    o->last = ev->seq;
    o->n++;
}

/* The envelope of what was fed: a 50 Hz sine of amplitude A in the input
 * torque at 1 kHz, from a whole second of Unix time. 10 Hz point samples of
 * it read sin(2 pi 50 k / 10) = 0 (aliased flat); the 100 ms buckets hold 5
 * whole periods each, 100 frames that hit both peaks, so min = -A, max = A
 * and mean = 0 to rounding. The cursor, the bound of `max` and the ring's
 * MONITOR_ENVELOPE_KEEP hold through the monitor. */
static void test_monitor_envelope(void **state)
{
    (void)state;
    monitor_config_t c = config(NULL, 0);
    monitor_t *m = monitor_create(&c, NULL, 0);
    assert_non_null(m);
    envelope_bucket_t b[MONITOR_ENVELOPE_KEEP + 8];
    assert_int_equal(monitor_envelope_since(m, -INFINITY, b, 8), 0); /* nothing fed */
    const double A = 700, t0 = 1765000000.0;
    enum { N = 10001 }; /* 10 s and the frame that closes the 100th bucket */
    static frame_t f[N];
    for (int i = 0; i < N; i++)
        f[i] = frame(t0 + i * 1e-3, i * 1e-3, A * sin(2 * M_PI * 50.0 * i * 1e-3), 5.0);
    for (int i = 0; i < N; i += 997) /* batches that do not line up with the buckets */
        monitor_feed(m, f + i, i + 997 > N ? (size_t)(N - i) : 997);
    size_t n = monitor_envelope_since(m, -INFINITY, b, MONITOR_ENVELOPE_KEEP + 8);
    assert_int_equal(n, MONITOR_ENVELOPE_KEEP); /* 100 closed, the newest kept */
    for (size_t k = 0; k < n; k++) {
        double want_t0 = t0 + (100 - MONITOR_ENVELOPE_KEEP + (double)k) * 0.1;
        assert_true(fabs(b[k].t0 - want_t0) < 1e-6);
        assert_true(fabs(b[k].t1 - b[k].t0 - MONITOR_ENVELOPE_BUCKET_S) < 1e-6);
        assert_true(b[k].frames >= 99 && b[k].frames <= 101); /* 1 ms steps in floating point */
        const int in = FRAME_CH_shaft_in_torque_Nm, out = FRAME_CH_shaft_out_torque_Nm;
        if (b[k].frames == 100) {
            assert_true(fabs(b[k].max[in] - A) < 1e-9 && fabs(b[k].min[in] + A) < 1e-9);
            assert_true(fabs(b[k].mean[in]) < 1e-9);
        }
        assert_true(b[k].min[in] <= b[k].mean[in] && b[k].mean[in] <= b[k].max[in]);
        assert_true(b[k].max[in] - b[k].min[in] > 1.99 * A); /* the full swing, not aliased */
        assert_true(b[k].min[out] == 5.0 && b[k].max[out] == 5.0 && b[k].mean[out] == 5.0);
    }
    /* the cursor: a client that has the buckets to b[n-4] gets the last 3 */
    size_t m3 = monitor_envelope_since(m, b[n - 4].t0, b, 8);
    assert_int_equal(m3, 3);
    assert_true(fabs(b[2].t0 - (t0 + 9.9)) < 1e-6);
    assert_int_equal(monitor_envelope_since(m, b[2].t0, b, 8), 0);
    /* max takes the newest */
    assert_int_equal(monitor_envelope_since(m, -INFINITY, b, 5), 5);
    assert_true(fabs(b[0].t0 - (t0 + 9.5)) < 1e-6 && fabs(b[4].t0 - (t0 + 9.9)) < 1e-6);
    monitor_destroy(m);
}

/* A thread feeds while another takes snapshots, tells facts and
 * acknowledges (ThreadSanitizer runs this in make check): every snapshot is
 * one the feeder published, and on_event hears every transition once, in
 * order, whichever thread caused it. */
static void test_monitor_threads(void **state)
{
    (void)state;
    int nd;
    const alarm_def_t *defs = monitor_default_alarms(&nd);
    order_t o = {0};
    monitor_config_t c = config(defs, nd);
    c.on_event = in_order;
    c.event_ctx = &o;
    monitor_t *m = monitor_create(&c, NULL, 0);
    pthread_t th;
    assert_int_equal(pthread_create(&th, NULL, feeder, m), 0);
    unsigned long last = 0;
    for (int i = 0; i < 2000; i++) {
        monitor_snapshot_t s;
        monitor_snapshot(m, &s);
        assert_true(s.frames % 100 == 0 && s.frames >= last);
        last = s.frames;
        monitor_facts(m, &(monitor_facts_t){.t = 2e9 + i, .storage_error = i % 2 == 0});
        monitor_ack(m, "storage_error", 2e9 + i + 0.5, "ops");
        envelope_bucket_t b[8]; /* the envelope read while it is fed */
        size_t nb = monitor_envelope_since(m, -INFINITY, b, 8);
        for (size_t k = 0; k < nb; k++)
            assert_true(b[k].min[FRAME_CH_shaft_in_torque_Nm] == 143 &&
                        b[k].max[FRAME_CH_shaft_in_torque_Nm] == 143);
    }
    pthread_join(th, NULL);
    monitor_snapshot_t s;
    monitor_snapshot(m, &s);
    assert_int_equal(s.frames, 5000);
    assert_true(fabs(s.pp_in) < 1e-12); /* a constant torque */
    assert_true(s.events >= 2000 && o.n == s.events && s.events_lost == 0);
    assert_int_equal(o.out_of_order, 0);
    monitor_destroy(m);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_window_sine),
                                       cmocka_unit_test(test_window_reset),
                                       cmocka_unit_test(test_monitor_figures),
                                       cmocka_unit_test(test_monitor_alarms),
                                       cmocka_unit_test(test_monitor_set_alarms),
                                       cmocka_unit_test(test_monitor_ring),
                                       cmocka_unit_test(test_monitor_envelope),
                                       cmocka_unit_test(test_monitor_threads)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
