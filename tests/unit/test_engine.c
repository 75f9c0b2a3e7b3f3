/* The real-time engine: pacing, frames to the ring and the latest slot,
 * setpoint and start-up commands between periods, events, validation,
 * timing windows, spinning and pinning. */
#define _GNU_SOURCE /* sched_getaffinity */
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <string.h>
#include <time.h>

#include <cmocka.h>

#include "daemon/engine.h"
#include "common/err.h"

static void sleep_s(double s)
{
    struct timespec ts = {(time_t)s, (long)((s - (time_t)s) * 1e9)};
    nanosleep(&ts, NULL);
}

static setpoints_t defaults(void)
{
    setpoints_t sp = {.mode = CTL_OFF,
                      .damping_Nspm = 1125,
                      .epsilon = 1,
                      .c_base_Nspm = 1125,
                      .smoothing_s = 5e-3,
                      .k = 1,
                      .a = 1,
                      .load_kind = LOAD_SQUARE,
                      .seed = 1,
                      .speed_factor = 10};
    return sp;
}

static engine_t *make_with(plant_t *p, engine_config_t c)
{
    assert_int_equal(plant_reference(p), 0);
    c.plant = p;
    c.initial = defaults();
    c.period_s = 1e-3;
    if (!c.ring_frames)
        c.ring_frames = 1 << 16;
    sim_config_default(&c.sim);
    char why[256] = "";
    engine_t *e = engine_create(&c, why, sizeof why);
    if (!e)
        fail_msg("engine_create: %s", why);
    return e;
}

static engine_t *make(plant_t *p)
{
    return make_with(p, (engine_config_t){0});
}

static void test_runs_paced(void **state)
{
    (void)state;
    plant_t p;
    engine_t *e = make(&p);
    assert_int_equal(engine_start(e), 0);
    sleep_s(0.5);
    engine_snapshot_t s;
    engine_snapshot(e, &s);
    engine_stop(e);
    assert_true(s.running);
    /* speed factor 10: about 10 plant ms per wall ms */
    assert_true(s.frame.plant_t > 2.5 && s.frame.plant_t < 6.0);
    assert_true(s.frames > 2500);
    assert_true(s.frame.v[FRAME_CH_motor_speed_rpm] > 0);
    assert_true(s.timing.periods > 200);
    /* frames reached the ring in time order */
    frame_t a, b;
    assert_true(ring_pop(engine_ring(e), &a));
    long n = 1;
    while (ring_pop(engine_ring(e), &b)) {
        assert_true(b.t > a.t);
        a = b;
        n++;
    }
    assert_true(n > 2500);
    engine_event_t ev;
    assert_true(engine_pop_event(e, &ev));
    assert_string_equal(ev.kind, "startup");
    engine_destroy(e);
}

static void test_commands(void **state)
{
    (void)state;
    plant_t p;
    engine_t *e = make(&p);
    assert_int_equal(engine_start(e), 0);
    sleep_s(0.05);
    engine_cmd_t c = {.kind = ENGINE_CMD_SETPOINTS, .sp = defaults()};
    c.sp.mode = CTL_CONSTANT;
    c.sp.damping_Nspm = 800;
    assert_int_equal(engine_submit(e, &c), 0);
    engine_cmd_t r = {.kind = ENGINE_CMD_STARTUP};
    assert_int_equal(engine_submit(e, &r), 0);
    sleep_s(0.2);
    engine_snapshot_t s;
    engine_snapshot(e, &s);
    assert_int_equal((int)s.sp.mode, CTL_CONSTANT);
    assert_true(s.sp_version >= 1);
    assert_true(s.startups >= 2);
    assert_true(fabs(s.frame.v[FRAME_CH_damping_cmd_Nspm] - 800) < 1e-9);
    engine_stop(e);
    int modes = 0, startups = 0;
    engine_event_t ev;
    while (engine_pop_event(e, &ev)) {
        modes += !strcmp(ev.kind, "mode");
        startups += !strcmp(ev.kind, "startup");
    }
    assert_int_equal(modes, 1);
    assert_int_equal(startups, 2);
    engine_destroy(e);
}

/* Snapshots taken while commands are applied, from the very start (before
 * the first period is published): every snapshot is a consistent set, and
 * the version never goes back. Run under ThreadSanitizer this is the case
 * that found engine_snapshot reading the setpoints without the lock. */
static void test_snapshot_while_commands(void **state)
{
    (void)state;
    plant_t p;
    engine_t *e = make(&p);
    assert_int_equal(engine_start(e), 0);
    uint64_t last = 0;
    for (int i = 0; i < 200; i++) {
        engine_cmd_t c = {.kind = ENGINE_CMD_SETPOINTS, .sp = defaults()};
        c.sp.mode = CTL_CONSTANT;
        c.sp.damping_Nspm = 500 + i; /* the version and the value move together */
        (void)engine_submit(e, &c);
        engine_snapshot_t s;
        engine_snapshot(e, &s);
        assert_true(s.sp_version >= last);
        last = s.sp_version;
        if (s.sp_version > 0)
            assert_true(s.sp.mode == CTL_CONSTANT && s.sp.damping_Nspm >= 500);
        if (i % 20 == 0)
            sleep_s(0.002);
    }
    engine_stop(e);
    engine_destroy(e);
}

/* Timing: windows roll over (the figures cover one to two windows), the
 * percentiles are ordered, spinning keeps the pacing, pinning is reported. */
static void test_timing_window(void **state)
{
    (void)state;
    cpu_set_t set;
    assert_int_equal(sched_getaffinity(0, sizeof set, &set), 0);
    int cpu = 0;
    while (!CPU_ISSET(cpu, &set))
        cpu++;
    plant_t p;
    engine_t *e = make_with(
        &p, (engine_config_t){.spin_s = 100e-6, .pin = true, .cpu = cpu, .window_s = 0.4});
    assert_int_equal(engine_start(e), 0);
    sleep_s(2.3);
    engine_snapshot_t s;
    engine_snapshot(e, &s);
    engine_stop(e);
    const engine_timing_t *t = &s.timing;
    /* published at about 1 s and 2 s; windows of 0.4 s: 0.4 to 0.8 s covered */
    assert_true(t->window_s >= 0.4 - 1e-9 && t->window_s <= 0.8 + 0.01);
    assert_true(t->jitter_p50_us <= t->jitter_p99_us);
    assert_true(t->jitter_p99_us <= t->jitter_max_us + 1);
    assert_true(t->jitter_max_us <= t->jitter_max_total_us);
    assert_true(t->compute_p50_us <= t->compute_max_us + 1);
    assert_true(t->window_overruns <= t->overruns);
    assert_true(t->periods >= 1000 && t->periods <= 2400);
    assert_true(fabs(t->spin_us - 100) < 1e-9);
    assert_true(t->pinned);
    assert_int_equal(t->cpu, cpu);
    /* spinning does not change the pacing: speed 10, about 2.3 s of wall time */
    assert_true(s.frame.plant_t > 10 && s.frame.plant_t < 24);
    engine_destroy(e);
}

/* Faster than real time a full ring holds the plant back (no frame lost);
 * at real time the engine never waits, and a full ring drops frames. */
static void test_storage_backpressure(void **state)
{
    (void)state;
    plant_t p;
    engine_t *e = make_with(&p, (engine_config_t){.ring_frames = 1024}); /* speed 10, no reader */
    assert_int_equal(engine_start(e), 0);
    sleep_s(0.5);
    engine_snapshot_t s;
    engine_snapshot(e, &s);
    engine_stop(e);
    assert_int_equal(s.dropped, 0);
    if (!(s.frames >= 768 && s.frames <= 1024))
        fail_msg("frames %lu, held %g s", s.frames, s.held_s);
    assert_true(s.held_s > 1.0); /* about 5 s of plant time owed, 0.77 s run */
    engine_destroy(e);

    engine_config_t c = {.ring_frames = 1024};
    e = make_with(&p, c);
    engine_cmd_t cmd = {.kind = ENGINE_CMD_SETPOINTS, .sp = defaults()};
    cmd.sp.speed_factor = 1;
    assert_int_equal(engine_start(e), 0);
    assert_int_equal(engine_submit(e, &cmd), 0);
    sleep_s(1.3);
    engine_snapshot(e, &s);
    engine_stop(e);
    assert_true(s.dropped > 0);
    assert_true(s.held_s < 1.0); /* only what speed 10 held before the command */
    engine_destroy(e);
}

/* ---- rig mode ---- */

static double unix_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* The hook: commands seen by the engine thread (written there, read after
 * engine_stop, which joins it). */
static struct {
    unsigned long calls;
    uint64_t last_seq;
    bool in_order;
    engine_command_t last;
} H;

static void on_command(void *ctx, const engine_command_t *c)
{
    (void)ctx;
    H.in_order = H.in_order && c->seq == H.last_seq + 1;
    H.last_seq = c->seq;
    H.last = *c;
    H.calls++;
}

/* One healthy sample of every channel the controller checks, at Unix t. */
static void feed(source_t *src, double t, double angle)
{
    const struct {
        int ch;
        double v;
    } v[] = {
        {FRAME_CH_housing_torque_Nm, 120},  {FRAME_CH_housing_angle_rad, angle},
        {FRAME_CH_motor_speed_rpm, 1465},   {FRAME_CH_tool_speed_rpm, 344.7},
        {FRAME_CH_shaft_in_torque_Nm, 143}, {FRAME_CH_shaft_out_torque_Nm, 608},
        {FRAME_CH_damping_Nspm, 1125},
    };
    for (size_t i = 0; i < sizeof v / sizeof v[0]; i++)
        assert_true(source_rig_update(src, v[i].ch, t, v[i].v));
}

/* Feeds samples stamped now every ms for dur_s; returns the last stamp. */
static double feed_for(source_t *src, double dur_s, double *angle)
{
    double end = unix_now() + dur_s, t, fed = 0;
    while ((t = unix_now()) < end) {
        *angle += 1e-6;
        feed(src, t, *angle);
        fed = t;
        sleep_s(1e-3);
    }
    return fed;
}

/* The engine on a rig source: real time whatever speed_factor says, the
 * controller on the newest samples at their own time, the watchdog (stale
 * housing samples: fallback, alarm, recovery), the command hook each period,
 * no start-ups. */
static void test_rig_mode(void **state)
{
    (void)state;
    char why[128];
    source_t *src = source_rig_create(why, sizeof why);
    assert_non_null(src);
    plant_t p;
    memset(&H, 0, sizeof H);
    H.in_order = true;
    engine_config_t c = {.source = src, .rig = true, .stale_s = 0.02, .on_command = on_command,
                         .monitor_frames = 0};
    assert_int_equal(plant_reference(&p), 0);
    c.plant = &p;
    c.initial = defaults();
    c.initial.mode = CTL_SEMI_ACTIVE;
    c.initial.speed_factor = 10; /* ignored: a rig runs in real time */
    c.period_s = 1e-3;
    c.ring_frames = 1 << 14;
    sim_config_default(&c.sim);
    engine_t *e = engine_create(&c, why, sizeof why);
    if (!e)
        fail_msg("engine_create: %s", why);
    assert_null(engine_monitor_ring(e));
    assert_int_equal(engine_start(e), 0);
    sleep_s(0.1);
    engine_snapshot_t s;
    engine_snapshot(e, &s);
    assert_string_equal(s.source_name, "rig");
    assert_true(s.rig && s.meas_stale && isinf(s.housing_age_s));
    assert_true(s.ctl.fallback); /* no sample yet */
    assert_string_equal(s.ctl.reason, "t: no sample yet");
    assert_true(isnan(s.command.sample_t));
    /* speed 10 ignored: about one frame per wall ms */
    assert_true(s.frames > 20 && s.frames < 160);
    assert_true(isnan(s.frame.v[FRAME_CH_housing_torque_Nm]));
    /* data flows: recovery after recover_s (0.1 s) of fresh samples */
    double angle = 0.001;
    double last = feed_for(src, 0.4, &angle);
    engine_snapshot(e, &s);
    assert_false(s.meas_stale);
    assert_true(s.housing_age_s >= 0 && s.housing_age_s < 0.02);
    assert_false(s.ctl.fallback);
    assert_true(s.frame.v[FRAME_CH_housing_torque_Nm] == 120);
    assert_true(s.frame.v[FRAME_CH_motor_speed_rpm] == 1465);
    assert_true(s.command.sample_t <= last && s.command.sample_t > last - 0.02);
    assert_true(fabs(s.command.ctl_t - (s.command.sample_t - (s.command.t - s.frame.plant_t))) <
                1.0); /* ctl_t counts from the engine's start, as plant_t roughly does */
    assert_true(s.command.damping_Nspm == s.ctl.command_Nspm);
    /* data stops: stale within stale_s and a few periods */
    sleep_s(0.05);
    engine_snapshot(e, &s);
    assert_true(s.meas_stale && s.housing_age_s > 0.02);
    assert_true(s.ctl.fallback);
    assert_non_null(strstr(s.ctl.reason, "t: the sample is"));
    assert_true(s.command.sample_t == last); /* the last sample, still the newest */
    /* and flows again */
    feed_for(src, 0.3, &angle);
    engine_snapshot(e, &s);
    assert_false(s.meas_stale);
    assert_false(s.ctl.fallback);
    /* a start-up has nothing to start */
    engine_cmd_t r = {.kind = ENGINE_CMD_STARTUP};
    assert_int_equal(engine_submit(e, &r), 0);
    sleep_s(0.005); /* within stale_s of the last sample */
    engine_stop(e);
    engine_snapshot(e, &s);
    assert_int_equal(s.startups, 0);
    assert_true(H.in_order && H.calls == s.command.seq && H.calls > 400);
    assert_true(H.last.seq == s.command.seq || H.last.seq == s.command.seq + 1);
    engine_event_t ev;
    int alarms = 0, fresh = 0, fallbacks = 0, recovered = 0, refused = 0, startups = 0;
    while (engine_pop_event(e, &ev)) {
        alarms += !strcmp(ev.kind, "alarm") && strstr(ev.message, "measurements stale");
        fresh += !strcmp(ev.kind, "recovered") && strstr(ev.message, "measurements fresh");
        fallbacks += !strcmp(ev.kind, "fallback");
        recovered += !strcmp(ev.kind, "recovered");
        refused += !strcmp(ev.kind, "error") && strstr(ev.message, "start-up refused");
        startups += !strcmp(ev.kind, "startup");
    }
    /* at start (no sample) and when the data stopped: 2 episodes, each recovered. A
     * machine that holds up this test's feeding thread for over stale_s (20 ms) adds
     * an episode, which is right; so each count is at least its 2, and every stale
     * episode but possibly one at the very end (the stop) recovered */
    assert_true(alarms >= 2 && fresh >= 2 && (alarms == fresh || alarms == fresh + 1));
    assert_true(fallbacks >= 2 && fallbacks <= alarms);
    assert_true(recovered >= 4); /* measurements fresh, and the controller, each episode */
    assert_int_equal(refused, 1);
    assert_int_equal(startups, 0);
    engine_destroy(e); /* frees the source */
}

static void test_check_setpoints(void **state)
{
    (void)state;
    plant_t p;
    engine_t *e = make(&p);
    setpoints_t sp = defaults();
    char why[256];
    assert_int_equal(engine_check_setpoints(e, &sp, why, sizeof why), 0);
    sp.epsilon = -1;
    assert_int_equal(engine_check_setpoints(e, &sp, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "setpoints.epsilon"));
    sp = defaults();
    sp.damping_Nspm = 1e6;
    assert_int_equal(engine_check_setpoints(e, &sp, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "setpoints.damping_Nspm"));
    sp = defaults();
    sp.speed_factor = 0;
    assert_int_equal(engine_check_setpoints(e, &sp, why, sizeof why), TD_EINVAL);
    engine_destroy(e);
}

/* The ranges shown to clients are those checked: each bound passes, a step
 * beyond it is refused with the range in the message. */
static void test_setpoint_ranges(void **state)
{
    (void)state;
    plant_t p;
    engine_t *e = make(&p);
    engine_range_t r[ENGINE_N_RANGES];
    engine_setpoint_ranges(e, r);
    static const struct {
        const char *name;
        double lo, hi;
        const char *unit;
    } want[ENGINE_N_RANGES] = {
        {"damping_Nspm", 0, 5000, "N s/m"}, /* the reference drive's c_min, c_max */
        {"c_base_Nspm", 0, 5000, "N s/m"},  {"epsilon", 0.001, 100, "1"},
        {"smoothing_s", 0, 1, "s"},         {"load.k", 0.001, 100, "1"},
        {"load.a", 0, 10, "1"},             {"speed_factor", 0.01, 1000, "1"},
    };
    for (int i = 0; i < ENGINE_N_RANGES; i++) {
        assert_string_equal(r[i].name, want[i].name);
        assert_true(r[i].lo == want[i].lo && r[i].hi == want[i].hi);
        assert_string_equal(r[i].unit, want[i].unit);
        assert_true(r[i].what && r[i].what[0]);
    }
    double *field[ENGINE_N_RANGES];
    setpoints_t sp = defaults();
    double *const f0[ENGINE_N_RANGES] = {&sp.damping_Nspm, &sp.c_base_Nspm, &sp.epsilon,
                                         &sp.smoothing_s,  &sp.k,           &sp.a,
                                         &sp.speed_factor};
    memcpy(field, f0, sizeof field);
    char why[256], msg[160];
    for (int i = 0; i < ENGINE_N_RANGES; i++) {
        const double edge[4] = {r[i].lo, r[i].hi, r[i].lo - 1e-9 * (1 + fabs(r[i].lo)),
                                r[i].hi * (1 + 1e-9) + 1e-12};
        for (int k = 0; k < 4; k++) {
            setpoints_t saved = sp;
            *field[i] = edge[k];
            int rc = engine_check_setpoints(e, &sp, why, sizeof why);
            sp = saved;
            if (k < 2) {
                assert_int_equal(rc, 0);
                continue;
            }
            assert_int_equal(rc, TD_EINVAL);
            snprintf(msg, sizeof msg, "setpoints.%s: must be in [%g, %g], got ", want[i].name,
                     want[i].lo, want[i].hi);
            assert_true(strncmp(why, msg, strlen(msg)) == 0);
        }
    }
    engine_range_t none[ENGINE_N_RANGES];
    engine_setpoint_ranges(NULL, none); /* no plant: the actuator's range is empty */
    assert_true(none[0].lo == 0 && none[0].hi == 0 && none[2].hi == 100);
    engine_destroy(e);
}

/* The site's limits narrow the actuator's ranges (both damping fields), are
 * checked against the plant's c_min..c_max (nothing changed on a refusal),
 * NaN gives the plant's bound back, and the other ranges are untouched. */
static void test_site_limits(void **state)
{
    (void)state;
    plant_t p;
    engine_t *e = make(&p);
    char why[256];
    assert_int_equal(engine_set_site_limits(e, 100, 2000, why, sizeof why), 0);
    engine_range_t r[ENGINE_N_RANGES];
    engine_setpoint_ranges(e, r);
    assert_true(r[0].lo == 100 && r[0].hi == 2000 && r[1].lo == 100 && r[1].hi == 2000);
    assert_true(r[2].lo == 0.001 && r[2].hi == 100);
    setpoints_t sp = defaults();
    sp.damping_Nspm = 2000;
    assert_int_equal(engine_check_setpoints(e, &sp, why, sizeof why), 0);
    sp.damping_Nspm = 2000.5;
    assert_int_equal(engine_check_setpoints(e, &sp, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "setpoints.damping_Nspm: must be in [100, 2000], got 2000.5");
    /* refused: outside the plant's [0, 5000], or crossed; the limits in force stay */
    assert_int_equal(engine_set_site_limits(e, NAN, 6000, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "damping_max_Nspm: 6000 is outside the plant's actuator range [0, 5000]");
    assert_int_equal(engine_set_site_limits(e, -1, NAN, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "damping_min_Nspm: -1 is outside"));
    assert_int_equal(engine_set_site_limits(e, 3000, 2000, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "damping_min_Nspm: 3000 is above damping_max_Nspm 2000");
    assert_int_equal(engine_set_site_limits(e, 4000, NAN, why, sizeof why), 0); /* up to c_max */
    engine_setpoint_ranges(e, r);
    assert_true(r[0].lo == 4000 && r[0].hi == 5000);
    assert_int_equal(engine_set_site_limits(e, NAN, NAN, why, sizeof why), 0);
    engine_setpoint_ranges(e, r);
    assert_true(r[0].lo == 0 && r[0].hi == 5000);
    engine_destroy(e);
}

/* engine_plant: the engine's own copy of the configured plant (engine_config_t
 * says copied): equal to the plant given, not the caller's object, unchanged
 * when the caller's changes or goes, the same object while the engine runs,
 * and the plant whose actuator limits the setpoint ranges come from. */
/* Whether this process may run a thread at SCHED_FIFO 20 (root, CAP_SYS_NICE
 * or RLIMIT_RTPRIO): tried on a thread of its own. */
static void *try_fifo(void *arg)
{
    struct sched_param prio = {.sched_priority = 20};
    *(bool *)arg = pthread_setschedparam(pthread_self(), SCHED_FIFO, &prio) == 0;
    return NULL;
}

/* Real-time priority for a real-time run only: at speed 1 the engine thread
 * has SCHED_FIFO whenever the process may have it; faster than real time it
 * computes flat out and runs as an ordinary thread (it would otherwise starve
 * the machine: 88 % of a core at SCHED_FIFO at speed 1000). */
static void test_priority_by_speed(void **state)
{
    (void)state;
    bool can = false;
    pthread_t th;
    assert_int_equal(pthread_create(&th, NULL, try_fifo, &can), 0);
    assert_int_equal(pthread_join(th, NULL), 0);
    const double speeds[] = {1, 10};
    for (int i = 0; i < 2; i++) {
        plant_t p;
        assert_int_equal(plant_reference(&p), 0);
        engine_config_t c = {.plant = &p, .initial = defaults(), .period_s = 1e-3,
                             .ring_frames = 1 << 16};
        c.initial.speed_factor = speeds[i];
        sim_config_default(&c.sim);
        char why[256] = "";
        engine_t *e = engine_create(&c, why, sizeof why);
        if (!e)
            fail_msg("engine_create: %s", why);
        assert_int_equal(engine_start(e), 0);
        engine_snapshot_t s = {0};
        for (int k = 0; k < 200 && !s.running; k++) { /* at most 2 s */
            sleep_s(0.01);
            engine_snapshot(e, &s);
        }
        engine_stop(e);
        engine_destroy(e);
        assert_true(s.running);
        assert_true(s.realtime == (speeds[i] <= 1 && can));
    }
}

static void test_plant(void **state)
{
    (void)state;
    plant_t p, ref;
    engine_t *e = make(&p);
    assert_int_equal(plant_reference(&ref), 0);
    const plant_t *ep = engine_plant(e);
    assert_non_null(ep);
    assert_true(ep != &p);
    assert_string_equal(ep->name, ref.name);
    assert_int_equal(ep->n_elements, ref.n_elements);
    assert_int_equal(ep->n_bodies, ref.n_bodies);
    assert_int_equal(ep->n_gears, ref.n_gears);
    assert_int_equal(ep->n_sections, ref.n_sections);
    assert_true(ep->gears[0].c_min == ref.gears[0].c_min);
    assert_true(ep->gears[0].c_max == ref.gears[0].c_max);
    assert_true(ep->gears[0].K0 == ref.gears[0].K0 && ep->mesh_size == ref.mesh_size);
    assert_string_equal(ep->sections[1].name, ref.sections[1].name);
    /* the caller's plant changes (or its storage is reused): the engine's does not */
    snprintf(p.name, sizeof p.name, "changed");
    p.gears[0].c_max = 1;
    p.n_sections = 0;
    assert_true(engine_plant(e) == ep);
    assert_string_equal(ep->name, ref.name);
    assert_true(ep->gears[0].c_max == ref.gears[0].c_max);
    assert_int_equal(ep->n_sections, ref.n_sections);
    engine_range_t r[ENGINE_N_RANGES];
    engine_setpoint_ranges(e, r); /* from the engine's plant, not the caller's */
    assert_true(r[0].lo == ep->gears[0].c_min && r[0].hi == ep->gears[0].c_max);
    /* running: the same object, the same plant */
    assert_int_equal(engine_start(e), 0);
    sleep_s(0.02);
    assert_true(engine_plant(e) == ep);
    assert_string_equal(engine_plant(e)->name, ref.name);
    engine_stop(e);
    engine_destroy(e);
    /* another plant (the actuator's range changed), another engine: its own */
    plant_t q;
    assert_int_equal(plant_reference(&q), 0);
    q.gears[0].c_max = 4000;
    engine_config_t c = {
        .plant = &q, .initial = defaults(), .period_s = 1e-3, .ring_frames = 1 << 10};
    sim_config_default(&c.sim);
    char why[256] = "";
    engine_t *e2 = engine_create(&c, why, sizeof why);
    if (!e2)
        fail_msg("engine_create: %s", why);
    assert_true(engine_plant(e2)->gears[0].c_max == 4000);
    assert_true(engine_plant(e2) != &q);
    engine_destroy(e2);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_runs_paced),      cmocka_unit_test(test_commands),
        cmocka_unit_test(test_timing_window),   cmocka_unit_test(test_storage_backpressure),
        cmocka_unit_test(test_check_setpoints), cmocka_unit_test(test_setpoint_ranges), cmocka_unit_test(test_site_limits), cmocka_unit_test(test_rig_mode), cmocka_unit_test(test_snapshot_while_commands),
        cmocka_unit_test(test_priority_by_speed),
        cmocka_unit_test(test_plant),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
