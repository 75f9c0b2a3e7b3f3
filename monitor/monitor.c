/* Shaft-torque windows and torque alarms from the frames (monitor/monitor.h). */
#include "monitor/monitor.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
#include "monitor/window.h"

struct monitor {
    monitor_config_t cfg;
    win_t win[2]; /* input, output shaft torque, per M_n */
    double last_plant_t;
    pthread_mutex_t mu; /* guards snap */
    monitor_snapshot_t snap;
};

monitor_t *monitor_create(const monitor_config_t *cfg, char *why, size_t why_len)
{
    if (!(cfg->Mn > 0) || !(cfg->window_s > 0)) {
        td_why(why, why_len, "monitor: Mn and window_s must be > 0");
        return NULL;
    }
    monitor_t *m = calloc(1, sizeof *m);
    if (!m) {
        td_why(why, why_len, "monitor: out of memory");
        return NULL;
    }
    m->cfg = *cfg;
    win_init(&m->win[0], cfg->window_s);
    win_init(&m->win[1], cfg->window_s);
    m->last_plant_t = -INFINITY;
    pthread_mutex_init(&m->mu, NULL);
    return m;
}

void monitor_destroy(monitor_t *m)
{
    if (!m)
        return;
    pthread_mutex_destroy(&m->mu);
    free(m);
}

/* One frame into the windows and, when one closes, its figures into *s. */
static void feed_one(monitor_t *m, const frame_t *f, monitor_snapshot_t *s)
{
    const double Mn = m->cfg.Mn;
    if (f->plant_t < m->last_plant_t) { /* a new start-up */
        win_reset(&m->win[0]);
        win_reset(&m->win[1]);
    }
    m->last_plant_t = f->plant_t;
    double tin = f->v[FRAME_CH_shaft_in_torque_Nm], tout = f->v[FRAME_CH_shaft_out_torque_Nm];
    win_stats_t done;
    if (win_add(&m->win[0], f->t, tin / Mn, &done)) {
        s->pp_in = done.pp;
        s->rms_in = done.rms;
        s->window_t0 = done.t0;
        s->window_t1 = done.t1;
    }
    if (win_add(&m->win[1], f->t, tout / Mn, &done)) {
        s->pp_out = done.pp;
        s->rms_out = done.rms;
    }
    s->t = f->t;
    s->frames++;
}

void monitor_feed(monitor_t *m, const frame_t *f, size_t n)
{
    if (n == 0)
        return;
    monitor_snapshot_t s;
    pthread_mutex_lock(&m->mu);
    s = m->snap;
    pthread_mutex_unlock(&m->mu);
    for (size_t i = 0; i < n; i++)
        feed_one(m, &f[i], &s);
    /* torque alarms on the newest sample (the alarm issue replaces these with
     * configured definitions, deadbands and delays) */
    const double Mn = m->cfg.Mn, tin = f[n - 1].v[FRAME_CH_shaft_in_torque_Nm],
                 tout = f[n - 1].v[FRAME_CH_shaft_out_torque_Nm];
    s.n_alarms = 0;
    if (fabs(tout) > 10 * Mn)
        snprintf(s.alarms[s.n_alarms++], MONITOR_ALARM_LEN, "output shaft torque above 10 M_n");
    if (fabs(tin) > 3 * Mn)
        snprintf(s.alarms[s.n_alarms++], MONITOR_ALARM_LEN, "input shaft torque above 3 M_n");
    pthread_mutex_lock(&m->mu);
    m->snap = s;
    pthread_mutex_unlock(&m->mu);
}

void monitor_snapshot(monitor_t *m, monitor_snapshot_t *out)
{
    pthread_mutex_lock(&m->mu);
    *out = m->snap;
    pthread_mutex_unlock(&m->mu);
}
