/* The alarm state machine (monitor/alarm.h) through its contract: on-delay,
 * deadband, off-delay, latching, acknowledgement, shelving, low alarms, and
 * the parser of definitions with its messages. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <string.h>

#include <cmocka.h>

#include "common/err.h"
#include "monitor/alarm.h"

/* the transitions heard, in order */
typedef struct {
    int n;
    alarm_tr_t tr[32];
    double t[32];
    alarm_state_t state[32];
} heard_t;

static void hear(void *ctx, const alarm_t *a, alarm_tr_t tr, double t)
{
    heard_t *h = ctx;
    if (h->n < 32) {
        h->tr[h->n] = tr;
        h->t[h->n] = t;
        h->state[h->n] = alarm_state(a);
        h->n++;
    }
}

static alarm_def_t def_pp(void)
{
    alarm_def_t d = {.id = "pp_high",
                     .qty = ALARM_Q_shaft_in_pp,
                     .threshold = 8.5,
                     .dir = ALARM_HIGH,
                     .sev = ALARM_WARNING,
                     .deadband = 0.5,
                     .on_delay_s = 2,
                     .off_delay_s = 5,
                     .latched = true};
    return d;
}

/* on-delay: beyond the threshold at t = 10, 11: no raise; at 12 (2 s on) it
 * raises, with the value of that evaluation; a dip below the threshold
 * before the delay restarts it. */
static void test_on_delay(void **state)
{
    (void)state;
    alarm_def_t d = def_pp();
    alarm_t a;
    alarm_init(&a, &d);
    heard_t h = {0};
    assert_int_equal(alarm_state(&a), ALARM_NORMAL);
    alarm_eval(&a, 9.0, 10, hear, &h);
    alarm_eval(&a, 9.1, 11, hear, &h);
    assert_int_equal(h.n, 0);
    assert_int_equal(alarm_state(&a), ALARM_NORMAL);
    alarm_eval(&a, 9.2, 12, hear, &h);
    assert_int_equal(h.n, 1);
    assert_int_equal(h.tr[0], ALARM_TR_RAISE);
    assert_true(h.t[0] == 12);
    assert_int_equal(h.state[0], ALARM_ACTIVE_UNACKED);
    assert_true(a.trip_value == 9.2 && a.raised_t == 12 && a.since == 12);
    assert_int_equal(a.raises, 1);
    /* a dip restarts the delay */
    alarm_t b;
    alarm_init(&b, &d);
    heard_t hb = {0};
    alarm_eval(&b, 9, 0, hear, &hb);
    alarm_eval(&b, 9, 1, hear, &hb);
    alarm_eval(&b, 8.4, 2, hear, &hb); /* below: the condition ended */
    alarm_eval(&b, 9, 3, hear, &hb);
    alarm_eval(&b, 9, 4, hear, &hb);
    assert_int_equal(hb.n, 0);
    alarm_eval(&b, 9, 5, hear, &hb);
    assert_int_equal(hb.n, 1);
    assert_true(hb.t[0] == 5);
    /* on-delay 0 raises at the first evaluation beyond; equal to the
     * threshold is not beyond */
    d.on_delay_s = 0;
    alarm_init(&b, &d);
    hb.n = 0;
    alarm_eval(&b, 8.5, 0, hear, &hb);
    assert_int_equal(hb.n, 0);
    alarm_eval(&b, 8.50001, 0.5, hear, &hb);
    assert_int_equal(hb.n, 1);
    /* NaN changes nothing */
    alarm_eval(&b, NAN, 1, hear, &hb);
    assert_int_equal(hb.n, 1);
    assert_int_equal(alarm_state(&b), ALARM_ACTIVE_UNACKED);
    assert_true(b.value == 8.50001);
}

/* deadband: once raised, values between threshold - deadband and the
 * threshold keep it raised; no transition however long it wanders there */
static void test_deadband_no_flicker(void **state)
{
    (void)state;
    alarm_def_t d = def_pp();
    d.on_delay_s = 0;
    d.off_delay_s = 0;
    alarm_t a;
    alarm_init(&a, &d);
    heard_t h = {0};
    alarm_eval(&a, 9, 0, hear, &h);
    assert_int_equal(h.n, 1);
    for (int i = 1; i <= 200; i++) /* around the threshold, within the band */
        alarm_eval(&a, 8.5 + 0.49 * sin(i * 0.7), i, hear, &h);
    assert_int_equal(h.n, 1);
    assert_int_equal(alarm_state(&a), ALARM_ACTIVE_UNACKED);
    alarm_eval(&a, 8.0, 201, hear, &h); /* threshold - deadband: cleared */
    assert_int_equal(h.n, 2);
    assert_int_equal(h.tr[1], ALARM_TR_CLEAR);
    assert_int_equal(alarm_state(&a), ALARM_CLEARED_UNACKED);
    /* without the deadband the same wandering flickers: what the band prevents */
    d.deadband = 0;
    alarm_init(&a, &d);
    heard_t h0 = {0};
    for (int i = 0; i <= 20; i++)
        alarm_eval(&a, 8.5 + 0.49 * sin(i * 0.7 + 0.3), i, hear, &h0);
    assert_true(h0.n > 4);
}

/* off-delay: back by the deadband for 5 s before it clears; a value beyond
 * the band meanwhile restarts the delay */
static void test_off_delay(void **state)
{
    (void)state;
    alarm_def_t d = def_pp();
    d.on_delay_s = 0;
    alarm_t a;
    alarm_init(&a, &d);
    heard_t h = {0};
    alarm_eval(&a, 10, 0, hear, &h);
    for (int t = 1; t <= 4; t++)
        alarm_eval(&a, 7, t, hear, &h); /* back since 1: 3 s at t = 4 */
    alarm_eval(&a, 8.2, 5, hear, &h);   /* within the band, not back: restarts */
    for (int t = 6; t <= 10; t++)
        alarm_eval(&a, 7, t, hear, &h);
    assert_int_equal(h.n, 1); /* back since 6: 4 s at t = 10 */
    assert_int_equal(alarm_state(&a), ALARM_ACTIVE_UNACKED);
    alarm_eval(&a, 7, 11, hear, &h);
    assert_int_equal(h.n, 2);
    assert_int_equal(h.tr[1], ALARM_TR_CLEAR);
    assert_true(h.t[1] == 11 && a.cleared_t == 11);
}

/* latching: a raise stays shown until it is cleared AND acknowledged, in
 * either order; an acknowledgement of a cleared-unacknowledged alarm
 * returns it to normal */
static void test_latch_and_ack(void **state)
{
    (void)state;
    alarm_def_t d = def_pp();
    d.on_delay_s = d.off_delay_s = 0;
    alarm_t a;
    alarm_init(&a, &d);
    heard_t h = {0};
    assert_int_equal(alarm_ack(&a, 0, "ops", hear, &h), TD_ECONFLICT); /* nothing to ack */
    assert_false(alarm_ackable(&a));
    /* raise, clear: cleared_unacked; ack: normal */
    alarm_eval(&a, 9, 1, hear, &h);
    alarm_eval(&a, 5, 2, hear, &h);
    assert_int_equal(alarm_state(&a), ALARM_CLEARED_UNACKED);
    alarm_eval(&a, 5, 3, hear, &h); /* stays until acknowledged */
    assert_int_equal(alarm_state(&a), ALARM_CLEARED_UNACKED);
    assert_true(alarm_ackable(&a));
    assert_int_equal(alarm_ack(&a, 4, "ops", hear, &h), 0);
    assert_int_equal(alarm_state(&a), ALARM_NORMAL);
    assert_string_equal(a.acked_by, "ops");
    assert_true(a.acked_t == 4 && a.since == 4);
    assert_int_equal(h.n, 3);
    assert_int_equal(h.tr[2], ALARM_TR_ACK);
    assert_int_equal(alarm_ack(&a, 5, "ops", hear, &h), TD_ECONFLICT);
    /* raise, ack: active_acked (ack again refused), clear: normal at once */
    alarm_eval(&a, 9, 6, hear, &h);
    assert_int_equal(alarm_ack(&a, 7, "eng", hear, &h), 0);
    assert_int_equal(alarm_state(&a), ALARM_ACTIVE_ACKED);
    assert_int_equal(alarm_ack(&a, 7.5, "eng", hear, &h), TD_ECONFLICT);
    alarm_eval(&a, 5, 8, hear, &h);
    assert_int_equal(alarm_state(&a), ALARM_NORMAL);
    assert_int_equal(h.n, 6);
    assert_int_equal(h.tr[5], ALARM_TR_CLEAR);
    /* a re-raise while cleared_unacked raises again, unacknowledged */
    alarm_eval(&a, 9, 9, hear, &h);
    alarm_eval(&a, 5, 10, hear, &h);
    alarm_eval(&a, 9, 11, hear, &h);
    assert_int_equal(alarm_state(&a), ALARM_ACTIVE_UNACKED);
    assert_int_equal(a.raises, 4);
    /* not latched: a clear returns to normal by itself */
    d.latched = false;
    alarm_init(&a, &d);
    alarm_eval(&a, 9, 0, NULL, NULL);
    alarm_eval(&a, 5, 1, NULL, NULL);
    assert_int_equal(alarm_state(&a), ALARM_NORMAL);
    /* who is cut to fit */
    alarm_eval(&a, 9, 2, NULL, NULL);
    char longname[100];
    memset(longname, 'x', sizeof longname - 1);
    longname[99] = '\0';
    assert_int_equal(alarm_ack(&a, 3, longname, NULL, NULL), 0);
    assert_int_equal(strlen(a.acked_by), ALARM_WHO_MAX - 1);
}

/* a low alarm mirrors a high one: below threshold raises, threshold +
 * deadband clears */
static void test_low(void **state)
{
    (void)state;
    alarm_def_t d = {.id = "speed_low",
                     .qty = ALARM_Q_speed_dev,
                     .threshold = -10,
                     .dir = ALARM_LOW,
                     .deadband = 2,
                     .latched = true};
    alarm_t a;
    alarm_init(&a, &d);
    heard_t h = {0};
    alarm_eval(&a, -9, 0, hear, &h);
    assert_int_equal(h.n, 0);
    alarm_eval(&a, -11, 1, hear, &h);
    assert_int_equal(h.n, 1);
    alarm_eval(&a, -8.5, 2, hear, &h); /* within the band */
    assert_int_equal(h.n, 1);
    alarm_eval(&a, -8, 3, hear, &h);
    assert_int_equal(h.n, 2);
    assert_int_equal(alarm_state(&a), ALARM_CLEARED_UNACKED);
}

/* shelving: shelved at once (an active alarm too), nothing raised while
 * shelved, and at expiry a condition that held throughout raises */
static void test_shelve(void **state)
{
    (void)state;
    alarm_def_t d = def_pp();
    d.off_delay_s = 0;
    alarm_t a;
    alarm_init(&a, &d);
    heard_t h = {0};
    assert_int_equal(alarm_shelve(&a, 0, 0, "ops", hear, &h), TD_EINVAL);
    assert_int_equal(alarm_shelve(&a, 0, ALARM_SHELVE_MAX_S + 1, "ops", hear, &h), TD_EINVAL);
    assert_int_equal(h.n, 0);
    alarm_eval(&a, 9, 0, hear, &h);
    alarm_eval(&a, 9, 2, hear, &h); /* raised at 2 */
    assert_int_equal(h.n, 1);
    assert_int_equal(alarm_shelve(&a, 3, 10, "ops", hear, &h), 0);
    assert_int_equal(alarm_state(&a), ALARM_SHELVED);
    assert_string_equal(a.shelved_by, "ops");
    assert_false(alarm_ackable(&a));
    assert_int_equal(alarm_ack(&a, 3.5, "ops", hear, &h), TD_ECONFLICT);
    for (int t = 4; t <= 12; t++)
        alarm_eval(&a, 9, t, hear, &h);
    assert_int_equal(h.n, 2); /* the shelve only */
    assert_int_equal(h.tr[1], ALARM_TR_SHELVE);
    assert_int_equal(alarm_state(&a), ALARM_SHELVED);
    alarm_eval(&a, 9, 13, hear, &h); /* expired: unshelve, and the condition raises */
    assert_int_equal(h.n, 4);
    assert_int_equal(h.tr[2], ALARM_TR_UNSHELVE);
    assert_int_equal(h.tr[3], ALARM_TR_RAISE);
    assert_int_equal(alarm_state(&a), ALARM_ACTIVE_UNACKED);
    /* expiry with the condition gone: back to normal, no raise */
    alarm_init(&a, &d);
    h.n = 0;
    alarm_eval(&a, 9, 0, hear, &h);
    alarm_eval(&a, 9, 2, hear, &h);
    alarm_shelve(&a, 2, 5, "ops", hear, &h);
    alarm_eval(&a, 5, 4, hear, &h);
    alarm_eval(&a, 5, 7, hear, &h);
    assert_int_equal(h.n, 3);
    assert_int_equal(h.tr[2], ALARM_TR_UNSHELVE);
    assert_int_equal(alarm_state(&a), ALARM_NORMAL);
    /* a condition that begins after the shelving waits its on-delay */
    alarm_eval(&a, 9, 8, hear, &h);
    alarm_eval(&a, 9, 9, hear, &h);
    assert_int_equal(h.n, 3);
    alarm_eval(&a, 9, 10, hear, &h);
    assert_int_equal(h.n, 4);
}

static void test_names(void **state)
{
    (void)state;
    assert_string_equal(alarm_state_name(ALARM_CLEARED_UNACKED), "cleared_unacked");
    assert_string_equal(alarm_state_name(ALARM_ACTIVE_ACKED), "active_acked");
    assert_string_equal(alarm_tr_name(ALARM_TR_ACK), "ack");
    assert_string_equal(alarm_sev_name(ALARM_CRITICAL), "critical");
    assert_string_equal(alarm_dir_name(ALARM_LOW), "low");
    alarm_qty_t q;
    assert_int_equal(alarm_qty_parse("housing_angle", &q), 0);
    assert_int_equal(q, ALARM_Q_housing_angle);
    assert_string_equal(alarm_qty_units[q], "rad");
    assert_int_equal(alarm_qty_parse("housing", &q), TD_EINVAL);
}

static void expect_refused(const char *id, const char *spec, const char *msg)
{
    alarm_def_t d;
    char why[200] = "";
    assert_int_equal(alarm_def_parse(id, spec, &d, why, sizeof why), TD_EINVAL);
    if (!strstr(why, msg))
        fail_msg("'%s': got '%s', expected it to contain '%s'", spec, why, msg);
}

static void test_parse(void **state)
{
    (void)state;
    alarm_def_t d;
    char why[200];
    assert_int_equal(alarm_def_parse("shaft_pp_high",
                                     "quantity=shaft_in_pp threshold=8.5 unit=Mn severity=critical "
                                     "deadband=0.5 on_delay_s=2 off_delay_s=5 latched=false",
                                     &d, why, sizeof why),
                     0);
    assert_string_equal(d.id, "shaft_pp_high");
    assert_int_equal(d.qty, ALARM_Q_shaft_in_pp);
    assert_true(d.threshold == 8.5 && d.deadband == 0.5 && d.on_delay_s == 2 &&
                d.off_delay_s == 5);
    assert_int_equal(d.sev, ALARM_CRITICAL);
    assert_int_equal(d.dir, ALARM_HIGH);
    assert_false(d.latched);
    /* defaults, blanks, a low direction */
    assert_int_equal(alarm_def_parse("s", "  quantity=speed_dev\tthreshold=-10 direction=low ", &d,
                                     why, sizeof why),
                     0);
    assert_true(d.threshold == -10 && d.deadband == 0 && d.on_delay_s == 0);
    assert_int_equal(d.dir, ALARM_LOW);
    assert_int_equal(d.sev, ALARM_WARNING);
    assert_true(d.latched);
    expect_refused("Bad", "quantity=shaft_in_pp threshold=1", "id 'Bad'");
    expect_refused("", "quantity=shaft_in_pp threshold=1", "id ''");
    expect_refused("a", "threshold=1", "quantity required");
    expect_refused("a", "quantity=shaft_in_pp", "threshold required");
    expect_refused("a", "quantity=torque threshold=1", "quantity: unknown 'torque'");
    expect_refused("a", "quantity=shaft_in_pp threshold=x", "threshold: expected a number, got 'x'");
    expect_refused("a", "quantity=shaft_in_pp threshold=nan", "threshold: expected a number");
    expect_refused("a", "quantity=shaft_in_pp threshold=1 unit=Nm", "unit: shaft_in_pp is in Mn");
    expect_refused("a", "quantity=shaft_in_pp threshold=1 severity=high", "severity: expected");
    expect_refused("a", "quantity=shaft_in_pp threshold=1 direction=up", "direction: expected");
    expect_refused("a", "quantity=shaft_in_pp threshold=1 deadband=-1", "deadband: must be in");
    expect_refused("a", "quantity=shaft_in_pp threshold=1 on_delay_s=4000", "on_delay_s: must be");
    expect_refused("a", "quantity=shaft_in_pp threshold=1 latched=yes", "latched: expected");
    expect_refused("a", "quantity=shaft_in_pp threshold=1 threshold=2", "threshold: given twice");
    expect_refused("a", "quantity=shaft_in_pp threshold=1 colour=red", "unknown word 'colour'");
    expect_refused("a", "quantity=shaft_in_pp threshold", "'threshold': expected key=value");
    expect_refused("a", "quantity=shaft_in_pp =1", "expected key=value");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_on_delay),   cmocka_unit_test(test_deadband_no_flicker),
        cmocka_unit_test(test_off_delay),  cmocka_unit_test(test_latch_and_ack),
        cmocka_unit_test(test_low),        cmocka_unit_test(test_shelve),
        cmocka_unit_test(test_names),      cmocka_unit_test(test_parse),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
