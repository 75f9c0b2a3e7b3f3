/* The hub of rig mode (daemon/rig.h) against a fake store: what reaches the
 * rig source (the newest stamp wins, across batches too), what storage is
 * given (the frame's channels only), the monitor's frames (sorted, one per
 * time stamp, later ones only), unknown names reported once, refusals
 * counted by reason (nothing stored, the newest values taken all the
 * same), and concurrent transports (under ThreadSanitizer too). */
#include <math.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cmocka.h>

#include "common/buf.h"
#include "common/err.h"
#include "common/log.h"
#include "daemon/config.h"
#include "daemon/rig.h"

/* ---- fakes ---- */

static struct {
    pthread_mutex_t mu;
    int calls;
    int rc; /* what the next calls return */
    bool last_wait;
    size_t n;         /* samples stored over all calls */
    ingest_sample_t s[4096];
    bool bad_channel; /* a sample of a channel storage must not get */
    int events;
    char last_kind[32], last_msg[160];
} F;

static int fake_store(void *ctx, const ingest_sample_t *s, size_t n, bool wait,
                      rig_store_counts_t *out, char *why, size_t why_len)
{
    assert_ptr_equal(ctx, &F);
    pthread_mutex_lock(&F.mu);
    F.calls++;
    F.last_wait = wait;
    int rc = F.rc;
    if (rc) {
        pthread_mutex_unlock(&F.mu);
        td_why(why, why_len, "fake: %s", td_strerror(rc));
        return rc;
    }
    for (size_t i = 0; i < n; i++) {
        if (s[i].ch >= FRAME_N_CHANNELS || s[i].ch == FRAME_CH_damping_cmd_Nspm)
            F.bad_channel = true;
        if (F.n < sizeof F.s / sizeof F.s[0])
            F.s[F.n] = s[i];
        F.n++;
    }
    pthread_mutex_unlock(&F.mu);
    *out = (rig_store_counts_t){.stored = n, .duplicates = 1, .out_of_order = 2, .late = 3};
    return 0;
}

static void fake_event(void *ctx, double t, const char *kind, const char *msg)
{
    assert_ptr_equal(ctx, &F);
    assert_true(t > 1.6e9);
    pthread_mutex_lock(&F.mu);
    F.events++;
    snprintf(F.last_kind, sizeof F.last_kind, "%s", kind);
    snprintf(F.last_msg, sizeof F.last_msg, "%s", msg);
    pthread_mutex_unlock(&F.mu);
}

/* ---- the hub under test ---- */

typedef struct {
    chanmap_t *map;
    source_t *src;
    monitor_t *mon;
    rig_t *rig;
    ingest_batch_t batch;
} hub_t;

static double unix_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static void hub_open(hub_t *h, bool with_store)
{
    memset(&F.calls, 0, sizeof F - offsetof(__typeof__(F), calls));
    memset(h, 0, sizeof *h);
    config_t c;
    config_default(&c);
    snprintf(c.channels[0].rig, sizeof c.channels[0].rig, "T_in_kNm");
    snprintf(c.channels[0].spec, sizeof c.channels[0].spec, "shaft_in_torque_Nm scale=1000");
    snprintf(c.channels[1].rig, sizeof c.channels[1].rig, "estop");
    snprintf(c.channels[1].spec, sizeof c.channels[1].spec, "ignore");
    c.n_channels = 2;
    char why[256] = "";
    if (config_channel_map(&c, &h->map, why, sizeof why))
        fail_msg("config_channel_map: %s", why);
    h->src = source_rig_create(why, sizeof why);
    monitor_config_t mc = {.Mn = 100, .window_s = 0.5, .speed_n_rpm = 1465};
    h->mon = monitor_create(&mc, why, sizeof why);
    assert_non_null(h->src);
    assert_non_null(h->mon);
    rig_config_t rc = {.source = h->src,
                       .monitor = h->mon,
                       .map = h->map,
                       .store = with_store ? fake_store : NULL,
                       .store_ctx = &F,
                       .event = fake_event,
                       .event_ctx = &F,
                       .max_future_s = 60,
                       .max_past_s = 86400,
                       .measurement = "torsion"};
    h->rig = rig_create(&rc, why, sizeof why);
    if (!h->rig)
        fail_msg("rig_create: %s", why);
}

static void hub_close(hub_t *h)
{
    rig_destroy(h->rig);
    ingest_batch_free(&h->batch);
    monitor_destroy(h->mon);
    source_destroy(h->src);
    chanmap_destroy(h->map);
}

static int lp(hub_t *h, const char *text, bool wait, rig_result_t *res, char *why, size_t wl)
{
    return rig_ingest(h->rig, INGEST_LP, text, strlen(text), INGEST_NS, unix_now(), wait,
                      &h->batch, res, why, wl);
}

/* "torsion a=1,b=2 <ns>" for a time t (Unix s) */
static void line(buf_t *b, const char *fields, double t)
{
    buf_printf(b, "torsion,rig=r1 %s %lld\n", fields, (long long)llround(t * 1e9));
}

static void test_create_refuses(void **state)
{
    (void)state;
    char why[160] = "";
    rig_config_t rc = {0};
    assert_null(rig_create(&rc, why, sizeof why));
    assert_string_equal(why, "rig: no channel map");
    const char *ours[] = {"a", "b"};
    chanmap_t *m = chanmap_create(ours, 2, why, sizeof why);
    rc.map = m;
    assert_null(rig_create(&rc, why, sizeof why));
    assert_string_equal(why, "rig: the map's channels must be the frame's, then housing_rate_rads");
    chanmap_destroy(m);
    rig_destroy(NULL);
}

static void test_accept(void **state)
{
    (void)state;
    hub_t h;
    hub_open(&h, true);
    double t = unix_now() - 0.2;
    buf_t b = BUF_INIT;
    line(&b, "housing_torque_Nm=410.5,T_in_kNm=0.12,estop=false,damping_cmd_Nspm=9", t);
    line(&b, "housing_torque_Nm=411,housing_rate_rads=0.25", t + 1e-3);
    buf_puts(&b, "cpu usage=3\n"); /* another measurement: skipped */
    rig_result_t res;
    char why[256] = "";
    assert_int_equal(lp(&h, buf_str(&b), true, &res, why, sizeof why), 0);
    assert_string_equal(why, "");
    /* 5 samples of ours (damping_cmd_Nspm the engine's: ignored with estop) */
    assert_int_equal(res.accepted, 4);
    assert_int_equal(res.ignored, 2);
    assert_int_equal(res.stored, 3); /* the housing rate is not stored */
    assert_int_equal(res.duplicates, 1);
    assert_int_equal(res.out_of_order, 2);
    assert_int_equal(res.late, 3);
    assert_int_equal(F.calls, 1);
    assert_true(F.last_wait);
    assert_int_equal(F.n, 3);
    assert_false(F.bad_channel);
    assert_int_equal(F.s[1].ch, FRAME_CH_shaft_in_torque_Nm);
    assert_true(F.s[1].v == 120);
    /* the newest values */
    source_meas_t m;
    assert_int_equal(h.src->ops->read(h.src, &m), 0);
    assert_true(m.v[FRAME_CH_housing_torque_Nm] == 411);
    assert_true(m.v[FRAME_CH_shaft_in_torque_Nm] == 120);
    assert_true(m.housing_rate_rads == 0.25);
    assert_true(isnan(m.v[FRAME_CH_motor_speed_rpm]));
    /* an older batch is stored but changes no newest value */
    buf_reset(&b);
    line(&b, "housing_torque_Nm=1", t - 1);
    line(&b, "motor_speed_rpm=1465", t - 1);
    assert_int_equal(lp(&h, buf_str(&b), false, &res, why, sizeof why), 0);
    assert_false(F.last_wait);
    assert_int_equal(F.n, 5);
    assert_int_equal(h.src->ops->read(h.src, &m), 0);
    assert_true(m.v[FRAME_CH_housing_torque_Nm] == 411);
    assert_true(m.v[FRAME_CH_motor_speed_rpm] == 1465); /* new for its channel */
    rig_stats_t st;
    rig_stats(h.rig, &st);
    assert_int_equal(st.batches, 2);
    assert_int_equal(st.samples, 6);
    assert_int_equal(st.stored, 5);
    assert_int_equal(st.ignored, 2);
    assert_int_equal(st.duplicates, 2);
    assert_int_equal(st.late, 6);
    assert_int_equal(st.updates, 4); /* torque, shaft_in, rate; then motor speed */
    assert_true(fabs(st.newest_t - (t + 1e-3)) < 1e-6);
    /* an empty batch (only comments) is accepted without the store */
    assert_int_equal(lp(&h, "# nothing\n", true, &res, why, sizeof why), 0);
    assert_int_equal(F.calls, 2);
    buf_reset(&b);
    hub_close(&h);
}

static void test_refusals(void **state)
{
    (void)state;
    hub_t h;
    hub_open(&h, true);
    rig_result_t res;
    char why[256] = "";
    double t = unix_now();
    buf_t b = BUF_INIT;
    /* the parser's: nothing taken, nothing stored */
    line(&b, "housing_torque_Nm=1,motor_speed_rpm=NaN", t);
    assert_int_equal(lp(&h, buf_str(&b), true, &res, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "line 1: field motor_speed_rpm"));
    assert_int_equal(lp(&h, "torsion housing_torque_Nm 1\n", true, &res, why, sizeof why),
                     TD_EPARSE);
    assert_int_equal(F.calls, 0);
    source_meas_t m;
    assert_int_equal(h.src->ops->read(h.src, &m), 0);
    assert_true(isnan(m.v[FRAME_CH_housing_torque_Nm]));
    /* the store's: the newest values are taken all the same */
    F.rc = TD_EBUSY;
    buf_reset(&b);
    line(&b, "housing_torque_Nm=7", t);
    assert_int_equal(lp(&h, buf_str(&b), true, &res, why, sizeof why), TD_EBUSY);
    assert_string_equal(why, "fake: busy, retry later");
    assert_int_equal(h.src->ops->read(h.src, &m), 0);
    assert_true(m.v[FRAME_CH_housing_torque_Nm] == 7);
    F.rc = TD_EBUSY;
    assert_int_equal(lp(&h, buf_str(&b), false, &res, why, sizeof why), TD_EBUSY); /* UDP */
    F.rc = TD_ECONFLICT;
    assert_int_equal(lp(&h, buf_str(&b), true, &res, why, sizeof why), TD_ECONFLICT);
    F.rc = TD_EFULL;
    assert_int_equal(lp(&h, buf_str(&b), true, &res, why, sizeof why), TD_EFULL);
    F.rc = TD_EIO;
    assert_int_equal(lp(&h, buf_str(&b), true, &res, why, sizeof why), TD_EIO);
    rig_refused(h.rig, TD_EMEDIA);
    rig_stats_t st;
    rig_stats(h.rig, &st);
    assert_int_equal(st.batches, 0);
    assert_int_equal(st.refused[RIG_REFUSED_VALUE], 1);
    assert_int_equal(st.refused[RIG_REFUSED_SYNTAX], 1);
    assert_int_equal(st.refused[RIG_REFUSED_BUSY], 2);
    assert_int_equal(st.refused[RIG_REFUSED_CONFLICT], 1);
    assert_int_equal(st.refused[RIG_REFUSED_FULL], 1);
    assert_int_equal(st.refused[RIG_REFUSED_STORAGE], 1);
    assert_int_equal(st.refused[RIG_REFUSED_MEDIA], 1);
    assert_int_equal(st.refused_samples, 5);
    assert_int_equal(st.dropped, 1);
    assert_int_equal(st.dropped_samples, 1);
    assert_string_equal(rig_refusal_names[RIG_REFUSED_NOT_STORED], "not_stored");
    assert_int_equal(rig_refusal_of(TD_ENOTSUP), RIG_REFUSED_NOT_STORED);
    assert_int_equal(rig_refusal_of(TD_ERANGE), RIG_REFUSED_VALUE);
    assert_int_equal(rig_refusal_of(TD_ETOOBIG), RIG_REFUSED_TOO_LARGE);
    buf_reset(&b);
    hub_close(&h);
    /* no storage in this build */
    hub_open(&h, false);
    assert_int_equal(lp(&h, "torsion housing_torque_Nm=1\n", true, &res, why, sizeof why),
                     TD_ENOTSUP);
    assert_string_equal(why, "storage of rig samples is not in this build");
    rig_stats(h.rig, &st);
    assert_int_equal(st.refused[RIG_REFUSED_NOT_STORED], 1);
    hub_close(&h);
}

/* rig_accept on batches built by hand (as a transport with its own parser
 * would hand them): accepted counts our channels' samples less the engine's
 * damping_cmd_Nspm (ignored, with the report's ignored ones); storage gets
 * the frame's channels only, in the batch's order; the report's duplicates
 * add to the store's; the newest values take a batch whatever storage says;
 * an empty batch (or one with nothing to store) is accepted without the
 * store; a refusal is counted by its reason and its accepted samples, as
 * dropped when not waited for, and no batch is counted. */
static void test_accept_direct(void **state)
{
    (void)state;
    hub_t h;
    hub_open(&h, true);
    double t = unix_now() - 1;
    const ingest_sample_t in[] = {
        {.t = t, .v = 400, .ch = FRAME_CH_housing_torque_Nm},
        {.t = t, .v = 5, .ch = FRAME_CH_damping_cmd_Nspm}, /* the engine's own */
        {.t = t, .v = 0.5, .ch = SOURCE_RIG_RATE},         /* the controller's, not stored */
        {.t = t + 2e-3, .v = 401, .ch = FRAME_CH_housing_torque_Nm},
        {.t = t + 1e-3, .v = 1465, .ch = FRAME_CH_motor_speed_rpm},
    };
    ingest_batch_t b = {.s = (ingest_sample_t *)in, .n = 5, .cap = 5};
    rig_result_t res;
    char why[256] = "stale";
    /* no report (rep NULL) */
    assert_int_equal(rig_accept(h.rig, &b, NULL, true, &res, why, sizeof why), 0);
    assert_string_equal(why, "");
    assert_int_equal(res.accepted, 4);
    assert_int_equal(res.ignored, 1);
    assert_int_equal(res.unknown, 0);
    assert_int_equal(res.n_unknown, 0);
    assert_int_equal(res.stored, 3);
    assert_int_equal(res.duplicates, 1); /* the fake store's */
    assert_int_equal(res.out_of_order, 2);
    assert_int_equal(res.late, 3);
    assert_int_equal(F.calls, 1);
    assert_true(F.last_wait);
    assert_int_equal(F.n, 3);
    assert_false(F.bad_channel);
    assert_int_equal(F.s[0].ch, FRAME_CH_housing_torque_Nm); /* in the batch's order */
    assert_true(F.s[0].v == 400);
    assert_int_equal(F.s[1].ch, FRAME_CH_housing_torque_Nm);
    assert_true(F.s[1].v == 401);
    assert_int_equal(F.s[2].ch, FRAME_CH_motor_speed_rpm);
    source_meas_t m;
    assert_int_equal(h.src->ops->read(h.src, &m), 0);
    assert_true(m.v[FRAME_CH_housing_torque_Nm] == 401); /* the newest of the batch */
    assert_true(m.v[FRAME_CH_motor_speed_rpm] == 1465);
    assert_true(m.housing_rate_rads == 0.5);
    assert_false(m.v[FRAME_CH_damping_cmd_Nspm] == 5); /* not the rig's to set */
    rig_stats_t st;
    rig_stats(h.rig, &st);
    assert_int_equal(st.batches, 1);
    assert_int_equal(st.samples, 4);
    assert_int_equal(st.stored, 3);
    assert_int_equal(st.ignored, 1);
    assert_int_equal(st.updates, 3); /* housing torque, motor speed, rate */
    assert_true(st.newest_t == t + 2e-3);

    /* with a report: its duplicates, ignored and unknown names join; res may be NULL */
    ingest_report_t rep;
    memset(&rep, 0, sizeof rep);
    rep.duplicates = 4;
    rep.ignored = 2;
    rep.unknown = 3;
    rep.n_unknown = 1;
    snprintf(rep.unknown_names[0], sizeof rep.unknown_names[0], "oil_C");
    const ingest_sample_t older[] = {{.t = t - 5, .v = 1, .ch = FRAME_CH_housing_torque_Nm}};
    ingest_batch_t b2 = {.s = (ingest_sample_t *)older, .n = 1, .cap = 1};
    assert_int_equal(rig_accept(h.rig, &b2, &rep, false, &res, why, sizeof why), 0);
    assert_int_equal(res.accepted, 1);
    assert_int_equal(res.duplicates, 4 + 1);
    assert_int_equal(res.ignored, 2);
    assert_int_equal(res.unknown, 3);
    assert_int_equal(res.n_unknown, 1);
    assert_string_equal(res.unknown_names[0], "oil_C");
    assert_false(F.last_wait);
    assert_int_equal(F.events, 1);
    assert_string_equal(F.last_msg, "unknown channel 'oil_C': its values are dropped");
    assert_int_equal(h.src->ops->read(h.src, &m), 0);
    assert_true(m.v[FRAME_CH_housing_torque_Nm] == 401); /* older: no newest value changed */
    assert_int_equal(rig_accept(h.rig, &b2, &rep, true, NULL, why, sizeof why), 0);
    assert_int_equal(F.events, 1); /* the name reported once */
    rig_stats(h.rig, &st);
    assert_int_equal(st.batches, 3);
    assert_int_equal(st.samples, 6);
    assert_int_equal(st.duplicates, 1 + 5 + 5);
    assert_int_equal(st.ignored, 1 + 2 + 2);
    assert_int_equal(st.unknown, 6);
    assert_int_equal(st.updates, 3);
    assert_true(st.newest_t == t + 2e-3); /* an older batch does not move it back */

    /* empty, or nothing to store: accepted without the store */
    ingest_batch_t empty = INGEST_BATCH_INIT;
    assert_int_equal(rig_accept(h.rig, &empty, NULL, true, &res, why, sizeof why), 0);
    assert_int_equal(res.accepted, 0);
    assert_int_equal(res.stored, 0);
    const ingest_sample_t unstored[] = {{.t = t + 3e-3, .v = 0.75, .ch = SOURCE_RIG_RATE},
                                        {.t = t + 3e-3, .v = 9, .ch = FRAME_CH_damping_cmd_Nspm}};
    ingest_batch_t b3 = {.s = (ingest_sample_t *)unstored, .n = 2, .cap = 2};
    assert_int_equal(rig_accept(h.rig, &b3, NULL, true, &res, why, sizeof why), 0);
    assert_int_equal(res.accepted, 1);
    assert_int_equal(res.ignored, 1);
    assert_int_equal(res.stored, 0);
    assert_int_equal(F.calls, 3); /* neither reached the store */
    assert_int_equal(h.src->ops->read(h.src, &m), 0);
    assert_true(m.housing_rate_rads == 0.75);
    rig_stats(h.rig, &st);
    assert_int_equal(st.batches, 5);
    assert_int_equal(st.samples, 7);

    /* refused by the store: the newest values taken, the refusal counted */
    const ingest_sample_t newer[] = {{.t = t + 5e-3, .v = 402, .ch = FRAME_CH_housing_torque_Nm},
                                     {.t = t + 5e-3, .v = 9, .ch = FRAME_CH_damping_cmd_Nspm},
                                     {.t = t + 5e-3, .v = 1466, .ch = FRAME_CH_motor_speed_rpm}};
    ingest_batch_t b4 = {.s = (ingest_sample_t *)newer, .n = 3, .cap = 3};
    F.rc = TD_EBUSY;
    assert_int_equal(rig_accept(h.rig, &b4, NULL, true, &res, why, sizeof why), TD_EBUSY);
    assert_string_equal(why, "fake: busy, retry later");
    assert_int_equal(res.accepted, 2);
    assert_int_equal(res.stored, 0);
    assert_int_equal(h.src->ops->read(h.src, &m), 0);
    assert_true(m.v[FRAME_CH_housing_torque_Nm] == 402);
    F.rc = TD_ECONFLICT;
    assert_int_equal(rig_accept(h.rig, &b4, NULL, false, &res, why, sizeof why), TD_ECONFLICT);
    F.rc = 0;
    rig_stats(h.rig, &st);
    assert_int_equal(st.batches, 5); /* unchanged */
    assert_int_equal(st.samples, 7);
    assert_int_equal(st.stored, 3 + 1 + 1);
    assert_int_equal(st.refused[RIG_REFUSED_BUSY], 1);
    assert_int_equal(st.refused[RIG_REFUSED_CONFLICT], 1);
    assert_int_equal(st.refused_samples, 4);
    assert_int_equal(st.dropped, 1); /* the one not waited for */
    assert_int_equal(st.dropped_samples, 2);
    assert_int_equal(st.updates, 3 + 1 + 2); /* the rate; then torque and speed */
    assert_true(st.newest_t == t + 3e-3); /* b3's rate sample; not b4's (refused) */
    hub_close(&h);

    /* no store (this build stores none): refused, the newest values taken */
    hub_open(&h, false);
    assert_int_equal(rig_accept(h.rig, &b, NULL, true, &res, why, sizeof why), TD_ENOTSUP);
    assert_string_equal(why, "storage of rig samples is not in this build");
    assert_int_equal(h.src->ops->read(h.src, &m), 0);
    assert_true(m.v[FRAME_CH_housing_torque_Nm] == 401);
    assert_int_equal(rig_accept(h.rig, &empty, NULL, true, &res, why, sizeof why), 0);
    rig_stats(h.rig, &st);
    assert_int_equal(st.refused[RIG_REFUSED_NOT_STORED], 1);
    assert_int_equal(st.batches, 1); /* the empty one */
    hub_close(&h);
}

static void test_unknown_once(void **state)
{
    (void)state;
    hub_t h;
    hub_open(&h, true);
    rig_result_t res;
    char why[256];
    for (int i = 0; i < 3; i++) {
        assert_int_equal(
            lp(&h, "torsion housing_torque_Nm=1,drive_speed_rpm=3,oil_C=40\n", true, &res, why,
               sizeof why),
            0);
        assert_int_equal(res.unknown, 2);
        assert_int_equal(res.n_unknown, 2);
        assert_string_equal(res.unknown_names[0], "drive_speed_rpm");
    }
    assert_int_equal(F.events, 2); /* once per name */
    assert_string_equal(F.last_kind, "unknown_channel");
    assert_string_equal(F.last_msg, "unknown channel 'oil_C': its values are dropped");
    rig_stats_t st;
    rig_stats(h.rig, &st);
    assert_int_equal(st.n_unknown_names, 2);
    assert_int_equal(st.n_listed, 2);
    assert_string_equal(st.unknown_names[1], "oil_C");
    assert_int_equal(st.unknown, 6);
    /* many names: the list keeps RIG_UNKNOWN_MAX, the count all */
    buf_t b = BUF_INIT;
    for (int k = 0; k < 10; k++) {
        buf_reset(&b);
        buf_puts(&b, "torsion ");
        for (int i = 0; i < 16; i++)
            buf_printf(&b, "%sx%d_%d=1", i ? "," : "", k, i);
        buf_puts(&b, "\n");
        assert_int_equal(lp(&h, buf_str(&b), true, &res, why, sizeof why), 0);
    }
    rig_stats(h.rig, &st);
    assert_int_equal(st.n_unknown_names, 162);
    assert_int_equal(st.n_listed, RIG_UNKNOWN_MAX);
    assert_int_equal(F.events, 162);
    buf_reset(&b);
    hub_close(&h);
}

/* The monitor sees one frame per time stamp, in time order, whatever the
 * order of the batch (JSON columnar: channel by channel), and only samples
 * later than the newest it has seen. */
static void test_monitor_frames(void **state)
{
    (void)state;
    hub_t h;
    hub_open(&h, true);
    double t0 = floor(unix_now()) - 10;
    buf_t b = BUF_INIT;
    /* 1.2 s at 1 kHz: shaft_in a +-50 N m square wave, shaft_out 200 N m */
    buf_printf(&b, "{\"t0\": %.3f, \"rate_hz\": 1000, \"channels\": {\"shaft_out_torque_Nm\": [",
               t0);
    for (int i = 0; i < 1200; i++)
        buf_printf(&b, "%s200", i ? "," : "");
    buf_puts(&b, "], \"shaft_in_torque_Nm\": [");
    for (int i = 0; i < 1200; i++)
        buf_printf(&b, "%s%d", i ? "," : "", i % 2 ? 50 : -50);
    buf_puts(&b, "]}}");
    rig_result_t res;
    char why[256] = "";
    assert_int_equal(rig_ingest(h.rig, INGEST_JSON, buf_str(&b), b.len, INGEST_NS, unix_now(),
                                true, &h.batch, &res, why, sizeof why),
                     0);
    monitor_snapshot_t ms;
    monitor_snapshot(h.mon, &ms);
    assert_int_equal(ms.frames, 1200);
    assert_true(fabs(ms.t - (t0 + 1.199)) < 1e-6);
    /* two windows of 0.5 s closed: the second from t0 + 0.5 */
    assert_true(fabs(ms.window_t0 - (t0 + 0.5)) < 1e-6);
    assert_true(fabs(ms.pp_in - 1.0) < 1e-12); /* 100 N m per M_n = 100 */
    assert_true(fabs(ms.rms_in - 0.5) < 1e-12);
    assert_true(fabs(ms.pp_out) < 1e-12 && fabs(ms.rms_out - 2.0) < 1e-12);
    /* an older batch is not shown to the monitor */
    buf_reset(&b);
    line(&b, "shaft_in_torque_Nm=1", t0 + 0.5);
    assert_int_equal(lp(&h, buf_str(&b), true, &res, why, sizeof why), 0);
    monitor_snapshot(h.mon, &ms);
    assert_int_equal(ms.frames, 1200);
    /* a later one is: one frame for two lines of one time stamp */
    buf_reset(&b);
    line(&b, "shaft_in_torque_Nm=1", t0 + 2);
    line(&b, "shaft_out_torque_Nm=2", t0 + 2);
    assert_int_equal(lp(&h, buf_str(&b), true, &res, why, sizeof why), 0);
    monitor_snapshot(h.mon, &ms);
    assert_int_equal(ms.frames, 1201);
    buf_reset(&b);
    hub_close(&h);
}

/* Within one batch the derivative of the angle takes its two newest samples. */
static void test_angle_derivative(void **state)
{
    (void)state;
    hub_t h;
    hub_open(&h, true);
    double t = floor(unix_now()) - 1;
    buf_t b = BUF_INIT;
    line(&b, "housing_angle_rad=0.003", t + 0.002);
    line(&b, "housing_angle_rad=0.001", t);
    line(&b, "housing_angle_rad=0.002", t + 0.001);
    rig_result_t res;
    char why[256];
    assert_int_equal(lp(&h, buf_str(&b), true, &res, why, sizeof why), 0);
    source_meas_t m;
    assert_int_equal(h.src->ops->read(h.src, &m), 0);
    assert_true(m.v[FRAME_CH_housing_angle_rad] == 0.003);
    assert_true(fabs(m.housing_rate_rads - 1.0) < 1e-3); /* 0.001 rad in 1 ms */
    buf_reset(&b);
    hub_close(&h);
}

/* ---- transports at once ---- */

static hub_t G;

static void *transport_main(void *arg)
{
    int k = (int)(intptr_t)arg;
    ingest_batch_t batch = INGEST_BATCH_INIT;
    double t0 = floor(unix_now()) - 5 + k;
    buf_t b = BUF_INIT;
    for (int i = 0; i < 200; i++) {
        buf_reset(&b);
        for (int j = 0; j < 5; j++)
            line(&b, "housing_torque_Nm=1,shaft_in_torque_Nm=2,unknown_thing=3",
                 t0 + 1e-3 * (5 * i + j));
        rig_result_t res;
        char why[256];
        int rc = rig_ingest(G.rig, INGEST_LP, buf_str(&b), b.len, INGEST_NS, unix_now(), k % 2,
                            &batch, &res, why, sizeof why);
        assert_int_equal(rc, 0);
    }
    buf_reset(&b);
    ingest_batch_free(&batch);
    return NULL;
}

static void test_concurrent(void **state)
{
    (void)state;
    hub_open(&G, true);
    pthread_t th[4];
    for (int i = 0; i < 4; i++)
        assert_int_equal(pthread_create(&th[i], NULL, transport_main, (void *)(intptr_t)i), 0);
    for (int i = 0; i < 4; i++)
        pthread_join(th[i], NULL);
    rig_stats_t st;
    rig_stats(G.rig, &st);
    assert_int_equal(st.batches, 800);
    assert_int_equal(st.samples, 8000);
    assert_int_equal(st.stored, 8000);
    assert_int_equal(st.unknown, 4000);
    assert_int_equal(st.n_unknown_names, 1);
    assert_int_equal(F.events, 1);
    assert_int_equal(F.n, 8000);
    monitor_snapshot_t ms;
    monitor_snapshot(G.mon, &ms);
    assert_true(ms.frames >= 1000 && ms.frames <= 4000); /* later stamps only */
    hub_close(&G);
}

static int setup(void **state)
{
    (void)state;
    pthread_mutex_init(&F.mu, NULL);
    log_set_level(LOG_ERR); /* the hub's warnings on unknown names: counted here instead */
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    pthread_mutex_destroy(&F.mu);
    return 0;
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_create_refuses),  cmocka_unit_test(test_accept),
        cmocka_unit_test(test_refusals),        cmocka_unit_test(test_unknown_once),
        cmocka_unit_test(test_monitor_frames),  cmocka_unit_test(test_angle_derivative),
        cmocka_unit_test(test_concurrent),
        cmocka_unit_test(test_accept_direct),
    };
    return cmocka_run_group_tests(tests, setup, teardown);
}
