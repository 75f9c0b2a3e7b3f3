/* The alarm state machine and the parser of its definitions
 * (monitor/alarm.h). */
#include "monitor/alarm.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
#include "common/num.h"

const char *const alarm_qty_names[ALARM_N_QUANTITIES] = {
#define XX(name, unit, what) #name,
    ALARM_QUANTITIES(XX)
#undef XX
};
const char *const alarm_qty_units[ALARM_N_QUANTITIES] = {
#define XX(name, unit, what) unit,
    ALARM_QUANTITIES(XX)
#undef XX
};
const char *const alarm_qty_descriptions[ALARM_N_QUANTITIES] = {
#define XX(name, unit, what) what,
    ALARM_QUANTITIES(XX)
#undef XX
};

/* time comparisons forgive rounding: 1 s windows evaluated at t0 + k * 1.0 */
#define T_EPS 1e-9

const char *alarm_state_name(alarm_state_t s)
{
    static const char *const n[] = {"normal", "active_unacked", "active_acked", "cleared_unacked",
                                    "shelved"};
    return (unsigned)s < sizeof n / sizeof n[0] ? n[s] : "unknown";
}

const char *alarm_tr_name(alarm_tr_t tr)
{
    static const char *const n[] = {"raise", "clear", "ack", "shelve", "unshelve"};
    return (unsigned)tr < sizeof n / sizeof n[0] ? n[tr] : "unknown";
}

const char *alarm_sev_name(alarm_sev_t s)
{
    return s == ALARM_CRITICAL ? "critical" : "warning";
}

const char *alarm_dir_name(alarm_dir_t d)
{
    return d == ALARM_LOW ? "low" : "high";
}

int alarm_qty_parse(const char *name, alarm_qty_t *q)
{
    for (int i = 0; i < ALARM_N_QUANTITIES; i++)
        if (!strcmp(name, alarm_qty_names[i])) {
            *q = (alarm_qty_t)i;
            return 0;
        }
    return TD_EINVAL;
}

enum { W_QUANTITY, W_THRESHOLD, W_UNIT, W_SEVERITY, W_DIRECTION, W_DEADBAND, W_ON, W_OFF,
       W_LATCHED, W_N };
static const char *const word_names[W_N] = {"quantity", "threshold",  "unit",
                                            "severity", "direction",  "deadband",
                                            "on_delay_s", "off_delay_s", "latched"};

/* One key=value word into *d; seen[] records which were given. */
static int parse_word(const char *key, const char *v, alarm_def_t *d, bool *seen, char *unit,
                      size_t unit_len, char *why, size_t wl)
{
    int w = 0;
    while (w < W_N && strcmp(key, word_names[w]))
        w++;
    if (w == W_N) {
        td_why(why, wl, "unknown word '%.40s' (expected quantity, threshold, unit, severity, "
                        "direction, deadband, on_delay_s, off_delay_s, latched)",
               key);
        return TD_EINVAL;
    }
    if (seen[w]) {
        td_why(why, wl, "%s: given twice", key);
        return TD_EINVAL;
    }
    seen[w] = true;
    double x = 0;
    switch (w) {
    case W_QUANTITY:
        if (alarm_qty_parse(v, &d->qty)) {
            td_why(why, wl, "quantity: unknown '%.40s' (see docs/operations.md, \"Alarms\")", v);
            return TD_EINVAL;
        }
        return 0;
    case W_UNIT:
        snprintf(unit, unit_len, "%s", v);
        return 0;
    case W_SEVERITY:
        if (strcmp(v, "warning") && strcmp(v, "critical")) {
            td_why(why, wl, "severity: expected warning or critical, got '%.40s'", v);
            return TD_EINVAL;
        }
        d->sev = strcmp(v, "critical") ? ALARM_WARNING : ALARM_CRITICAL;
        return 0;
    case W_DIRECTION:
        if (strcmp(v, "high") && strcmp(v, "low")) {
            td_why(why, wl, "direction: expected high or low, got '%.40s'", v);
            return TD_EINVAL;
        }
        d->dir = strcmp(v, "low") ? ALARM_HIGH : ALARM_LOW;
        return 0;
    case W_LATCHED:
        if (strcmp(v, "true") && strcmp(v, "false")) {
            td_why(why, wl, "latched: expected true or false, got '%.40s'", v);
            return TD_EINVAL;
        }
        d->latched = !strcmp(v, "true");
        return 0;
    default:
        break;
    }
    if (!num_decimal(v, &x)) {
        td_why(why, wl, "%s: expected a number, got '%.40s'", key, v);
        return TD_EINVAL;
    }
    if (w == W_THRESHOLD) {
        d->threshold = x;
        return 0;
    }
    double hi = w == W_DEADBAND ? 1e12 : 3600;
    if (!(x >= 0 && x <= hi)) {
        td_why(why, wl, "%s: must be in [0, %g], got %g", key, hi, x);
        return TD_EINVAL;
    }
    if (w == W_DEADBAND)
        d->deadband = x;
    else if (w == W_ON)
        d->on_delay_s = x;
    else
        d->off_delay_s = x;
    return 0;
}

int alarm_def_parse(const char *id, const char *spec, alarm_def_t *out, char *why,
                    size_t why_len)
{
    size_t il = strlen(id);
    if (il == 0 || il >= ALARM_ID_MAX || strspn(id, "abcdefghijklmnopqrstuvwxyz0123456789_") != il) {
        td_why(why, why_len, "id '%.40s': must be 1 to %d of a-z, 0-9 and _", id,
               ALARM_ID_MAX - 1);
        return TD_EINVAL;
    }
    alarm_def_t d = {.dir = ALARM_HIGH, .sev = ALARM_WARNING, .latched = true};
    memcpy(d.id, id, il + 1);
    bool seen[W_N] = {false};
    char unit[16] = "";
    const char *p = spec;
    for (;;) {
        while (*p == ' ' || *p == '\t')
            p++;
        if (!*p)
            break;
        size_t n = strcspn(p, " \t");
        char word[128];
        if (n >= sizeof word) {
            td_why(why, why_len, "word '%.20s...' too long", p);
            return TD_EINVAL;
        }
        memcpy(word, p, n);
        word[n] = '\0';
        p += n;
        char *eq = strchr(word, '=');
        if (!eq || eq == word || !eq[1]) {
            td_why(why, why_len, "'%.40s': expected key=value", word);
            return TD_EINVAL;
        }
        *eq = '\0';
        int rc = parse_word(word, eq + 1, &d, seen, unit, sizeof unit, why, why_len);
        if (rc)
            return rc;
    }
    if (!seen[W_QUANTITY] || !seen[W_THRESHOLD]) {
        td_why(why, why_len, "%s required (e.g. quantity=shaft_in_pp threshold=8.5 unit=Mn)",
               !seen[W_QUANTITY] ? "quantity" : "threshold");
        return TD_EINVAL;
    }
    if (seen[W_UNIT] && strcmp(unit, alarm_qty_units[d.qty])) {
        td_why(why, why_len, "unit: %s is in %s, got '%.15s'", alarm_qty_names[d.qty],
               alarm_qty_units[d.qty], unit);
        return TD_EINVAL;
    }
    *out = d;
    return 0;
}

void alarm_init(alarm_t *a, const alarm_def_t *d)
{
    memset(a, 0, sizeof *a);
    a->def = *d;
    a->cond_since = a->clear_since = NAN;
    a->trip_value = a->value = NAN;
}

alarm_state_t alarm_state(const alarm_t *a)
{
    if (a->shelved_until > 0)
        return ALARM_SHELVED;
    if (a->active)
        return a->unacked ? ALARM_ACTIVE_UNACKED : ALARM_ACTIVE_ACKED;
    return a->unacked ? ALARM_CLEARED_UNACKED : ALARM_NORMAL;
}

static void report(alarm_t *a, alarm_tr_t tr, double t, alarm_cb_t cb, void *ctx)
{
    a->since = t;
    if (cb)
        cb(ctx, a, tr, t);
}

void alarm_eval(alarm_t *a, double value, double t, alarm_cb_t cb, void *ctx)
{
    if (isnan(value))
        return;
    a->value = value;
    a->value_t = t;
    const alarm_def_t *d = &a->def;
    if (a->shelved_until > 0 && t >= a->shelved_until - T_EPS) {
        a->shelved_until = 0;
        report(a, ALARM_TR_UNSHELVE, t, cb, ctx);
    }
    bool beyond = d->dir == ALARM_HIGH ? value > d->threshold : value < d->threshold;
    if (!a->active) {
        if (!beyond)
            a->cond_since = NAN;
        else if (isnan(a->cond_since))
            a->cond_since = t;
        if (a->shelved_until > 0 || isnan(a->cond_since) ||
            t - a->cond_since < d->on_delay_s - T_EPS)
            return;
        a->active = a->unacked = true;
        a->raised_t = t;
        a->trip_value = value;
        a->clear_since = NAN;
        a->raises++;
        report(a, ALARM_TR_RAISE, t, cb, ctx);
        return;
    }
    bool back = d->dir == ALARM_HIGH ? value <= d->threshold - d->deadband
                                     : value >= d->threshold + d->deadband;
    if (!back)
        a->clear_since = NAN;
    else if (isnan(a->clear_since))
        a->clear_since = t;
    if (isnan(a->clear_since) || t - a->clear_since < d->off_delay_s - T_EPS)
        return;
    a->active = false;
    a->cond_since = NAN;
    a->clear_since = NAN;
    a->cleared_t = t;
    if (!d->latched)
        a->unacked = false;
    report(a, ALARM_TR_CLEAR, t, cb, ctx);
}

bool alarm_ackable(const alarm_t *a)
{
    alarm_state_t s = alarm_state(a);
    return s == ALARM_ACTIVE_UNACKED || s == ALARM_CLEARED_UNACKED;
}

int alarm_ack(alarm_t *a, double t, const char *who, alarm_cb_t cb, void *ctx)
{
    if (!alarm_ackable(a))
        return TD_ECONFLICT;
    a->unacked = false;
    a->acked_t = t;
    snprintf(a->acked_by, sizeof a->acked_by, "%s", who ? who : "");
    report(a, ALARM_TR_ACK, t, cb, ctx);
    return 0;
}

int alarm_shelve(alarm_t *a, double t, double duration_s, const char *who, alarm_cb_t cb,
                 void *ctx)
{
    if (!(duration_s > 0 && duration_s <= ALARM_SHELVE_MAX_S))
        return TD_EINVAL;
    a->shelved_until = t + duration_s;
    a->active = a->unacked = false;
    a->clear_since = NAN;
    snprintf(a->shelved_by, sizeof a->shelved_by, "%s", who ? who : "");
    report(a, ALARM_TR_SHELVE, t, cb, ctx);
    return 0;
}
