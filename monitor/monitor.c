/* Windows, derived quantities and alarms from the frames and the facts
 * (monitor/monitor.h). */
#include "monitor/monitor.h"

#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
#include "monitor/window.h"

enum { W_IN, W_OUT, W_HOUSING, W_SPEED, N_WIN };

struct monitor {
    monitor_config_t cfg;
    alarm_def_t defs[MONITOR_MAX_ALARMS];
    /* the feeder's */
    win_t win[N_WIN]; /* input, output shaft torque per M_n, housing angle rad, motor rpm */
    double last_plant_t;
    pthread_mutex_t mu; /* guards what follows */
    monitor_snapshot_t snap;
    alarm_t alarms[MONITOR_MAX_ALARMS];
    monitor_alarm_event_t ring[MONITOR_EVENTS];
    envelope_t *env; /* the frames' envelope for the live charts */
    unsigned long seq; /* the newest transition's */
    pthread_mutex_t emu; /* serialises the delivery to on_event (taken before mu) */
    unsigned long delivered; /* the newest seq on_event has had */
};

/* The reference drive's defaults (M_n = 143 N m at the motor shaft). The
 * torque thresholds sit between the nominal running and the resonance that
 * bench/alarm_levels.sh measures (docs/operations.md, "Alarms"). */
static const alarm_def_t default_alarms[] = {
    {"shaft_in_pp_high", ALARM_Q_shaft_in_pp, 3.0, ALARM_HIGH, ALARM_WARNING, 0.5, 2, 5, true},
    {"shaft_out_pp_high", ALARM_Q_shaft_out_pp, 12.75, ALARM_HIGH, ALARM_WARNING, 2.0, 2, 5, true},
    {"shaft_in_pp_critical", ALARM_Q_shaft_in_pp, 6.0, ALARM_HIGH, ALARM_CRITICAL, 0.5, 2, 5,
     true},
    {"shaft_out_pp_critical", ALARM_Q_shaft_out_pp, 25.5, ALARM_HIGH, ALARM_CRITICAL, 2.0, 2, 5,
     true},
    {"housing_angle_high", ALARM_Q_housing_angle, 0.13, ALARM_HIGH, ALARM_WARNING, 0.01, 2, 5,
     true},
    {"speed_low", ALARM_Q_speed_dev, -10.0, ALARM_LOW, ALARM_WARNING, 2.0, 5, 2, true},
    {"controller_fallback", ALARM_Q_controller_fallback, 0.5, ALARM_HIGH, ALARM_WARNING, 0, 0, 1,
     true},
    {"measurements_stale", ALARM_Q_measurements_stale, 0.5, ALARM_HIGH, ALARM_CRITICAL, 0, 0, 0,
     true},
    {"storage_error", ALARM_Q_storage_error, 0.5, ALARM_HIGH, ALARM_CRITICAL, 0, 0, 0, true},
    {"engine_overruns", ALARM_Q_engine_overruns, 100, ALARM_HIGH, ALARM_WARNING, 50, 0, 10, true},
    /* docs/fatigue.md: nominal running ~1e-35 /h, resonance ~1e-17 /h; 1e-26 /h sits nine
     * decades from each. A start-up's damage stays in the rate's 60 s window for 60 s: the
     * 90 s on-delay lets a start pass and raises on a resonance that lasts */
    {"fatigue_rate_high", ALARM_Q_fatigue_rate, 1e-26, ALARM_HIGH, ALARM_WARNING, 0, 90, 60, true},
    /* docs/operations.md ("Condition monitoring"): in the daemon's nominal running (square-wave
     * load) the modes tracked on the housing angle sit 2.2 % (mode 1) and, under semi-active
     * damping, 9.4 % (mode 2) off the model linearised at c_min; 12 % flags only a gross
     * change, lasting five minutes */
    {"mode_drift", ALARM_Q_mode_drift_pct, 12.0, ALARM_HIGH, ALARM_WARNING, 1.0, 300, 60, true},
    /* docs/spectrum.md §6 (scripts/mode_shift_scatter.py): against the drive's own baseline,
     * mode 1 on the housing angle reads at most 0.81 % off it (one reading 1.44 %), and at most
     * 0.41 % held for 60 s, over five seeds each of damping off and semi-active; coupling_3 10 %
     * softer shifts it by at least 2.55 % (off) and 1.93 % (semi-active). 1.5 % held 60 s sits
     * between; it clears below 1 % */
    {"mode_shift", ALARM_Q_mode_shift_pct, 1.5, ALARM_HIGH, ALARM_WARNING, 0.5, 60, 60, true},
};

const alarm_def_t *monitor_default_alarms(int *n)
{
    *n = (int)(sizeof default_alarms / sizeof default_alarms[0]);
    return default_alarms;
}

/* n definitions at defs: at most MONITOR_MAX_ALARMS, ids unique. */
static int check_defs(const alarm_def_t *defs, int n, char *why, size_t why_len)
{
    if (n < 0 || n > MONITOR_MAX_ALARMS || (n > 0 && !defs)) {
        td_why(why, why_len, "monitor: at most %d alarm definitions", MONITOR_MAX_ALARMS);
        return TD_EINVAL;
    }
    for (int i = 0; i < n; i++)
        for (int j = 0; j < i; j++)
            if (!strcmp(defs[i].id, defs[j].id)) {
                td_why(why, why_len, "monitor: alarm %s defined twice", defs[i].id);
                return TD_EINVAL;
            }
    return 0;
}

monitor_t *monitor_create(const monitor_config_t *cfg, char *why, size_t why_len)
{
    if (!(cfg->Mn > 0) || !(cfg->window_s > 0) || !(cfg->speed_n_rpm > 0)) {
        td_why(why, why_len, "monitor: Mn, window_s and speed_n_rpm must be > 0");
        return NULL;
    }
    if (check_defs(cfg->alarms, cfg->n_alarms, why, why_len))
        return NULL;
    monitor_t *m = calloc(1, sizeof *m);
    if (!m) {
        td_why(why, why_len, "monitor: out of memory");
        return NULL;
    }
    m->env = envelope_create(MONITOR_ENVELOPE_BUCKET_S, MONITOR_ENVELOPE_KEEP, why, why_len);
    if (!m->env) {
        free(m);
        return NULL;
    }
    m->cfg = *cfg;
    for (int i = 0; i < cfg->n_alarms; i++) {
        m->defs[i] = cfg->alarms[i];
        alarm_init(&m->alarms[i], &m->defs[i]);
    }
    m->cfg.alarms = m->defs;
    for (int i = 0; i < N_WIN; i++)
        win_init(&m->win[i], cfg->window_s);
    m->last_plant_t = -INFINITY;
    m->snap.speed_dev_pct = NAN;
    pthread_mutex_init(&m->mu, NULL);
    pthread_mutex_init(&m->emu, NULL);
    return m;
}

static void count_states(monitor_t *m);

int monitor_set_alarms(monitor_t *m, const alarm_def_t *defs, int n, int *kept, char *why,
                       size_t why_len)
{
    if (check_defs(defs, n, why, why_len))
        return TD_EINVAL;
    alarm_t next[MONITOR_MAX_ALARMS];
    int same = 0;
    pthread_mutex_lock(&m->mu);
    for (int i = 0; i < n; i++) {
        int old = -1;
        for (int j = 0; j < m->cfg.n_alarms && old < 0; j++)
            if (!strcmp(m->alarms[j].def.id, defs[i].id))
                old = j;
        if (old >= 0) { /* its state goes on under the new definition */
            next[i] = m->alarms[old];
            next[i].def = defs[i];
            same++;
        } else {
            alarm_init(&next[i], &defs[i]);
        }
    }
    for (int i = 0; i < n; i++) {
        m->defs[i] = defs[i];
        m->alarms[i] = next[i];
    }
    m->cfg.n_alarms = n;
    count_states(m);
    pthread_mutex_unlock(&m->mu);
    if (kept)
        *kept = same;
    return 0;
}

void monitor_destroy(monitor_t *m)
{
    if (!m)
        return;
    pthread_mutex_destroy(&m->mu);
    pthread_mutex_destroy(&m->emu);
    envelope_destroy(m->env);
    free(m);
}

size_t monitor_envelope_since(monitor_t *m, double after_t0, envelope_bucket_t *out, size_t max)
{
    pthread_mutex_lock(&m->mu);
    size_t n = envelope_since(m->env, after_t0, out, max);
    pthread_mutex_unlock(&m->mu);
    return n;
}

double monitor_Mn(const monitor_t *m)
{
    return m->cfg.Mn;
}

/* "9.62 Mn (1376 N m)" for torques, "0.052 rad" otherwise */
static void value_text(const monitor_t *m, alarm_qty_t q, double v, char *out, size_t len)
{
    const char *u = alarm_qty_units[q];
    if (!strcmp(u, "Mn"))
        snprintf(out, len, "%.4g Mn (%.4g N m)", v, v * m->cfg.Mn);
    else if (!strcmp(u, "bool") || !strcmp(u, "count"))
        snprintf(out, len, "%.6g", v);
    else
        snprintf(out, len, "%.4g %s", v, !strcmp(u, "pct") ? "%" : u);
}

/* The event's message, cut to fit (a message is a line, never accumulated). */
static void __attribute__((format(printf, 2, 3))) set_msg(monitor_alarm_event_t *e, const char *fmt,
                                                          ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(e->message, sizeof e->message, fmt, ap);
    va_end(ap);
}

/* The alarm callback: the transition into the ring (m->mu held). */
static void on_transition(void *ctx, const alarm_t *a, alarm_tr_t tr, double t)
{
    monitor_t *m = ctx;
    const alarm_def_t *d = &a->def;
    monitor_alarm_event_t *e = &m->ring[m->seq % MONITOR_EVENTS];
    memset(e, 0, sizeof *e);
    e->seq = ++m->seq;
    e->t = t;
    snprintf(e->kind, sizeof e->kind, "alarm_%s", alarm_tr_name(tr));
    snprintf(e->id, sizeof e->id, "%s", d->id);
    e->state = alarm_state(a);
    e->sev = d->sev;
    e->threshold = d->threshold;
    char v[64], th[64], back[64];
    value_text(m, d->qty, d->threshold, th, sizeof th);
    const char *cmp = d->dir == ALARM_HIGH ? ">" : "<";
    switch (tr) {
    case ALARM_TR_RAISE:
        e->value = a->trip_value;
        value_text(m, d->qty, a->value, v, sizeof v);
        set_msg(e, "%s raised (%s): %s %s %s %s", d->id,
                 alarm_sev_name(d->sev), alarm_qty_names[d->qty], v, cmp, th);
        break;
    case ALARM_TR_CLEAR:
        e->value = a->value;
        value_text(m, d->qty, a->value, v, sizeof v);
        value_text(m, d->qty, d->dir == ALARM_HIGH ? d->threshold - d->deadband
                                                   : d->threshold + d->deadband,
                   back, sizeof back);
        set_msg(e, "%s cleared: %s %s, back %s %s (threshold %s)%s",
                 d->id, alarm_qty_names[d->qty], v, d->dir == ALARM_HIGH ? "<=" : ">=", back, th,
                 e->state == ALARM_CLEARED_UNACKED ? "; waiting for an acknowledgement" : "");
        break;
    case ALARM_TR_ACK:
        e->value = a->trip_value;
        snprintf(e->who, sizeof e->who, "%s", a->acked_by);
        value_text(m, d->qty, a->trip_value, v, sizeof v);
        set_msg(e, "%s acknowledged by %s (raised at %s %s threshold %s)", d->id,
                 a->acked_by[0] ? a->acked_by : "(no token)", v, cmp, th);
        break;
    case ALARM_TR_SHELVE:
        e->value = a->value;
        snprintf(e->who, sizeof e->who, "%s", a->shelved_by);
        set_msg(e, "%s shelved by %s for %.0f s", d->id,
                 a->shelved_by[0] ? a->shelved_by : "(no token)", a->shelved_until - t);
        break;
    case ALARM_TR_UNSHELVE:
        e->value = a->value;
        set_msg(e, "%s: shelving over, evaluated again", d->id);
        break;
    }
    m->snap.events++;
}

/* Counts the raised and unacknowledged alarms into the snapshot (mu held). */
static void count_states(monitor_t *m)
{
    int act = 0, un = 0;
    for (int i = 0; i < m->cfg.n_alarms; i++) {
        alarm_state_t s = alarm_state(&m->alarms[i]);
        act += s == ALARM_ACTIVE_UNACKED || s == ALARM_ACTIVE_ACKED;
        un += s == ALARM_ACTIVE_UNACKED || s == ALARM_CLEARED_UNACKED;
    }
    m->snap.n_active = act;
    m->snap.n_unacked = un;
}

/* Hands the transitions on_event has not had to it, in order, outside mu. */
static void deliver(monitor_t *m)
{
    if (!m->cfg.on_event)
        return;
    pthread_mutex_lock(&m->emu);
    for (;;) {
        monitor_alarm_event_t e;
        pthread_mutex_lock(&m->mu);
        if (m->delivered == m->seq) {
            pthread_mutex_unlock(&m->mu);
            break;
        }
        if (m->seq - m->delivered > MONITOR_EVENTS) { /* overwritten before it was taken */
            m->snap.events_lost += m->seq - m->delivered - MONITOR_EVENTS;
            m->delivered = m->seq - MONITOR_EVENTS;
        }
        e = m->ring[m->delivered % MONITOR_EVENTS];
        m->delivered++;
        pthread_mutex_unlock(&m->mu);
        m->cfg.on_event(m->cfg.event_ctx, &e);
    }
    pthread_mutex_unlock(&m->emu);
}

/* Evaluates every alarm on quantity q (mu held). */
static void eval_qty(monitor_t *m, alarm_qty_t q, double v, double t)
{
    for (int i = 0; i < m->cfg.n_alarms; i++)
        if (m->alarms[i].def.qty == q)
            alarm_eval(&m->alarms[i], v, t, on_transition, m);
}

/* A closed window of w into the figures and its alarms (mu held). */
static void window_closed(monitor_t *m, int w, const win_stats_t *st)
{
    monitor_snapshot_t *s = &m->snap;
    double t = st->t1;
    switch (w) {
    case W_IN:
        s->pp_in = st->pp;
        s->rms_in = st->rms;
        s->window_t0 = st->t0;
        s->window_t1 = st->t1;
        eval_qty(m, ALARM_Q_shaft_in_pp, st->pp, t);
        eval_qty(m, ALARM_Q_shaft_in_rms, st->rms, t);
        break;
    case W_OUT:
        s->pp_out = st->pp;
        s->rms_out = st->rms;
        eval_qty(m, ALARM_Q_shaft_out_pp, st->pp, t);
        eval_qty(m, ALARM_Q_shaft_out_rms, st->rms, t);
        break;
    case W_HOUSING:
        s->housing_peak_rad = fmax(fabs(st->min), fabs(st->max));
        eval_qty(m, ALARM_Q_housing_angle, s->housing_peak_rad, t);
        break;
    case W_SPEED:
        s->speed_dev_pct = 100.0 * (st->mean - m->cfg.speed_n_rpm) / m->cfg.speed_n_rpm;
        eval_qty(m, ALARM_Q_speed_dev, s->speed_dev_pct, t);
        break;
    }
}

void monitor_feed(monitor_t *m, const frame_t *f, size_t n)
{
    if (n == 0)
        return;
    const double Mn = m->cfg.Mn;
    win_stats_t done[N_WIN];
    bool closed = false;
    for (size_t i = 0; i < n; i++) {
        if (f[i].plant_t < m->last_plant_t) /* a new start-up */
            for (int w = 0; w < N_WIN; w++)
                win_reset(&m->win[w]);
        m->last_plant_t = f[i].plant_t;
        const double x[N_WIN] = {f[i].v[FRAME_CH_shaft_in_torque_Nm] / Mn,
                                 f[i].v[FRAME_CH_shaft_out_torque_Nm] / Mn,
                                 f[i].v[FRAME_CH_housing_angle_rad],
                                 f[i].v[FRAME_CH_motor_speed_rpm]};
        bool any = false, hit[N_WIN];
        for (int w = 0; w < N_WIN; w++)
            any |= hit[w] = win_add(&m->win[w], f[i].t, x[w], &done[w]);
        if (any) { /* once a window: the lock and the alarms */
            pthread_mutex_lock(&m->mu);
            for (int w = 0; w < N_WIN; w++)
                if (hit[w])
                    window_closed(m, w, &done[w]);
            pthread_mutex_unlock(&m->mu);
            closed = true;
        }
    }
    pthread_mutex_lock(&m->mu);
    envelope_feed(m->env, f, n); /* O(n), no allocation */
    m->snap.t = f[n - 1].t;
    m->snap.frames += n;
    if (closed)
        count_states(m);
    pthread_mutex_unlock(&m->mu);
    if (closed)
        deliver(m);
}

void monitor_facts(monitor_t *m, const monitor_facts_t *f)
{
    pthread_mutex_lock(&m->mu);
    eval_qty(m, ALARM_Q_controller_fallback, f->fallback ? 1 : 0, f->t);
    eval_qty(m, ALARM_Q_measurements_stale, f->stale ? 1 : 0, f->t);
    eval_qty(m, ALARM_Q_storage_error, f->storage_error ? 1 : 0, f->t);
    eval_qty(m, ALARM_Q_engine_overruns, f->overruns, f->t);
    count_states(m);
    pthread_mutex_unlock(&m->mu);
    deliver(m);
}

void monitor_quantity(monitor_t *m, alarm_qty_t q, double v, double t)
{
    if (!isfinite(v) || (int)q < 0 || q >= ALARM_N_QUANTITIES)
        return;
    pthread_mutex_lock(&m->mu);
    eval_qty(m, q, v, t);
    count_states(m);
    pthread_mutex_unlock(&m->mu);
    deliver(m);
}

void monitor_snapshot(monitor_t *m, monitor_snapshot_t *out)
{
    pthread_mutex_lock(&m->mu);
    *out = m->snap;
    pthread_mutex_unlock(&m->mu);
}

int monitor_alarms(monitor_t *m, alarm_t *out, int max)
{
    pthread_mutex_lock(&m->mu);
    int n = m->cfg.n_alarms;
    for (int i = 0; i < n && i < max; i++)
        out[i] = m->alarms[i];
    pthread_mutex_unlock(&m->mu);
    return n;
}

/* The index of alarm id, or -1 (mu held). */
static int find(const monitor_t *m, const char *id)
{
    for (int i = 0; i < m->cfg.n_alarms; i++)
        if (!strcmp(m->defs[i].id, id))
            return i;
    return -1;
}

int monitor_alarm(monitor_t *m, const char *id, alarm_t *out)
{
    pthread_mutex_lock(&m->mu); /* the definitions may change (monitor_set_alarms) */
    int i = find(m, id);
    if (i >= 0)
        *out = m->alarms[i];
    pthread_mutex_unlock(&m->mu);
    return i < 0 ? TD_ENOTFOUND : 0;
}

int monitor_ack(monitor_t *m, const char *id, double t, const char *who)
{
    pthread_mutex_lock(&m->mu);
    int i = find(m, id);
    if (i < 0) {
        pthread_mutex_unlock(&m->mu);
        return TD_ENOTFOUND;
    }
    int rc = alarm_ack(&m->alarms[i], t, who, on_transition, m);
    count_states(m);
    pthread_mutex_unlock(&m->mu);
    deliver(m);
    return rc;
}

int monitor_shelve(monitor_t *m, const char *id, double t, double duration_s, const char *who)
{
    pthread_mutex_lock(&m->mu);
    int i = find(m, id);
    if (i < 0) {
        pthread_mutex_unlock(&m->mu);
        return TD_ENOTFOUND;
    }
    int rc = alarm_shelve(&m->alarms[i], t, duration_s, who, on_transition, m);
    count_states(m);
    pthread_mutex_unlock(&m->mu);
    deliver(m);
    return rc;
}

size_t monitor_events_since(monitor_t *m, unsigned long after, monitor_alarm_event_t *out,
                            size_t max, unsigned long *newest)
{
    pthread_mutex_lock(&m->mu);
    unsigned long first = after + 1;
    if (m->seq >= MONITOR_EVENTS && first <= m->seq - MONITOR_EVENTS)
        first = m->seq - MONITOR_EVENTS + 1; /* older ones are gone */
    size_t k = 0;
    for (unsigned long s = first; s <= m->seq && k < max; s++)
        out[k++] = m->ring[(s - 1) % MONITOR_EVENTS];
    if (newest)
        *newest = m->seq;
    pthread_mutex_unlock(&m->mu);
    return k;
}
