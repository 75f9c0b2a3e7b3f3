/* Damping controllers (off, constant, semi-active eq. 9) with a measurement
 * safety layer: bad samples switch the semi-active command to a safe constant
 * until recover_s of good samples have passed. */
#include "ctl.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

#define CTL_PAPER_OPTIMUM_NSPM 1125.0 /* paper section 4: optimal constant c per actuator */
#define CTL_EPS_MAX            100.0

struct ctl {
    ctl_config_t cfg;
    double nr2; /* n R^2, m^2: C0 = nr2 * c */
    /* time bookkeeping */
    bool have_t;   /* t_prev is set */
    double t_prev; /* t of the previous sample with a finite t, s */
    long repeats;  /* consecutive samples with t == t_prev */
    /* safety */
    bool holding;      /* measurements bad, or not yet good for recover_s */
    bool good_run;     /* holding, but good since good_since */
    double good_since; /* t of the first good sample of the current run, s */
    bool was_fallback; /* last command was the fallback */
    bool meas_ok;
    char reason[CTL_REASON_MAX];
    unsigned long fallbacks, bad_samples, ticks;
    /* semi-active */
    double C_var; /* smoothed variable part, N m s/rad */
    double cmd;   /* last command, N s/m */
};

static double clip(double x, double lo, double hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

void ctl_config_default(ctl_config_t *cfg, const plant_gear_t *g)
{
    memset(cfg, 0, sizeof *cfg);
    cfg->mode = CTL_OFF;
    cfg->c_min = g->c_min;
    cfg->c_max = g->c_max;
    cfg->actuators = g->actuators;
    cfg->arm_radius = g->arm_radius;
    double c0 = g->damping > g->c_min ? g->damping : CTL_PAPER_OPTIMUM_NSPM;
    c0 = clip(c0, g->c_min, g->c_max);
    cfg->constant_Nspm = c0;
    cfg->epsilon = 1.0;
    cfg->a_c1 = 1.0;
    cfg->c_base_Nspm = c0;
    cfg->rate_deadband_rads = 1e-3;
    cfg->smoothing_s = 5e-3;
    cfg->c_var_max_Nspm = g->c_max;
    cfg->fallback_Nspm = c0 > g->c_min ? c0 : 0.5 * (g->c_min + g->c_max);
    cfg->period_s = 1e-3;
    cfg->stale_s = 0.05;
    cfg->torque_max_Nm = 1e5;
    cfg->angle_max_rad = 0.5;
    cfg->speed_max_rpm = 3000.0;
    cfg->recover_s = 0.1;
}

/* One rule per field: finite and (lo, hi] / [lo, hi] with open or closed ends. */
static int check_range(const char *name, double v, double lo, bool lo_open, double hi, bool hi_open,
                       char *why, size_t len)
{
    bool ok = isfinite(v) && (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
    if (ok)
        return 0;
    if (isinf(hi))
        td_why(why, len, "%s: must be finite and %s %g, got %g", name, lo_open ? ">" : ">=", lo,
                v);
    else
        td_why(why, len, "%s: must be in %c%g, %g%c, got %g", name, lo_open ? '(' : '[', lo, hi,
                hi_open ? ')' : ']', v);
    return TD_EINVAL;
}

int ctl_config_check(const ctl_config_t *cfg, char *why, size_t why_len)
{
    if (!cfg) {
        td_why(why, why_len, "config: missing");
        return TD_EINVAL;
    }
    if (cfg->mode != CTL_OFF && cfg->mode != CTL_CONSTANT && cfg->mode != CTL_SEMI_ACTIVE) {
        td_why(why, why_len, "mode: must be off, constant or semi-active, got %d", (int)cfg->mode);
        return TD_EINVAL;
    }
    if (cfg->actuators < 1) {
        td_why(why, why_len, "actuators: must be >= 1, got %d", cfg->actuators);
        return TD_EINVAL;
    }
    const double inf = INFINITY;
    int rc;
#define RANGE(field, lo, lo_open, hi, hi_open)                                                     \
    if ((rc = check_range(#field, cfg->field, lo, lo_open, hi, hi_open, why, why_len)) != 0)       \
        return rc;
    RANGE(c_min, 0, false, inf, true);
    if (!(isfinite(cfg->c_max) && cfg->c_max >= cfg->c_min)) {
        td_why(why, why_len, "c_max: must be finite and >= c_min (%g), got %g", cfg->c_min,
                cfg->c_max);
        return TD_EINVAL;
    }
    RANGE(constant_Nspm, 0, false, inf, true);
    RANGE(arm_radius, 0, true, inf, true);
    RANGE(epsilon, 0, true, CTL_EPS_MAX, false);
    RANGE(a_c1, 0, true, inf, true);
    if (!(isfinite(cfg->c_base_Nspm) && cfg->c_base_Nspm >= cfg->c_min &&
          cfg->c_base_Nspm <= cfg->c_max)) {
        td_why(why, why_len, "c_base_Nspm: must be in [c_min, c_max] = [%g, %g], got %g",
                cfg->c_min, cfg->c_max, cfg->c_base_Nspm);
        return TD_EINVAL;
    }
    RANGE(rate_deadband_rads, 0, true, inf, true);
    RANGE(smoothing_s, 0, false, inf, true);
    RANGE(c_var_max_Nspm, 0, false, inf, true);
    RANGE(fallback_Nspm, 0, false, inf, true);
    RANGE(period_s, 0, true, inf, true);
    RANGE(stale_s, 0, true, inf, true);
    RANGE(torque_max_Nm, 0, true, inf, true);
    RANGE(angle_max_rad, 0, true, inf, true);
    RANGE(speed_max_rpm, 0, true, inf, true);
    RANGE(recover_s, 0, false, inf, true);
#undef RANGE
    return 0;
}

ctl_t *ctl_create(const ctl_config_t *cfg, char *why, size_t why_len)
{
    if (ctl_config_check(cfg, why, why_len) != 0)
        return NULL;
    ctl_t *c = calloc(1, sizeof *c);
    if (!c) {
        td_why(why, why_len, "controller: out of memory");
        return NULL;
    }
    c->cfg = *cfg;
    c->nr2 = cfg->actuators * cfg->arm_radius * cfg->arm_radius;
    c->meas_ok = true;
    c->cmd = cfg->c_min;
    return c;
}

void ctl_destroy(ctl_t *c)
{
    free(c);
}

/* Time checks: the sample's age at most stale_s, t finite, not backwards,
 * not frozen or gapped longer than stale_s. Updates the bookkeeping; *dt is
 * the interval to integrate over. */
static bool check_time(ctl_t *c, double t, double age_s, double *dt, char *why, size_t len)
{
    *dt = 0;
    if (!(age_s <= c->cfg.stale_s)) { /* NaN included; infinite: there is no sample */
        if (isinf(age_s))
            td_why(why, len, "t: no sample yet");
        else
            td_why(why, len, "t: the sample is %.4g s old (at most %.4g s)", age_s,
                   c->cfg.stale_s);
        return false;
    }
    if (!isfinite(t)) {
        td_why(why, len, "t: not finite");
        return false;
    }
    if (!c->have_t) {
        c->have_t = true;
        c->t_prev = t;
        c->repeats = 0;
        return true;
    }
    double prev = c->t_prev;
    c->t_prev = t; /* a reset clock becomes the new reference */
    if (t < prev) {
        c->repeats = 0;
        td_why(why, len, "t: goes backwards, %.4g s after %.4g s", t, prev);
        return false;
    }
    if (t == prev) {
        c->repeats++;
        double age = (double)c->repeats * c->cfg.period_s;
        if (age > c->cfg.stale_s) {
            td_why(why, len, "t: stale for %.4g s", age);
            return false;
        }
        return true;
    }
    c->repeats = 0;
    *dt = t - prev;
    if (*dt > c->cfg.stale_s) {
        td_why(why, len, "t: stale for %.4g s", *dt);
        return false;
    }
    return true;
}

static bool check_meas(ctl_t *c, const ctl_meas_t *m, double *dt, char *why, size_t len)
{
    *dt = 0;
    if (!m) {
        td_why(why, len, "measurement: missing");
        return false;
    }
    if (!check_time(c, m->t, m->age_s, dt, why, len))
        return false;
    const struct {
        const char *name;
        double v;
        double max; /* |v| limit; 0: finiteness only */
    } f[] = {
        {"housing_torque_Nm", m->housing_torque_Nm, c->cfg.torque_max_Nm},
        {"housing_angle_rad", m->housing_angle_rad, c->cfg.angle_max_rad},
        {"housing_rate_rads", m->housing_rate_rads, 0},
        {"motor_speed_rpm", m->motor_speed_rpm, c->cfg.speed_max_rpm},
        {"tool_speed_rpm", m->tool_speed_rpm, c->cfg.speed_max_rpm},
        {"shaft_in_torque_Nm", m->shaft_in_torque_Nm, 0},
        {"shaft_out_torque_Nm", m->shaft_out_torque_Nm, 0},
        {"damping_Nspm", m->damping_Nspm, 0},
    };
    const size_t nf = sizeof f / sizeof f[0];
    for (size_t i = 0; i < nf; i++)
        if (!isfinite(f[i].v)) {
            td_why(why, len, "%s: not finite", f[i].name);
            return false;
        }
    for (size_t i = 0; i < nf; i++)
        if (f[i].max > 0 && fabs(f[i].v) > f[i].max) {
            td_why(why, len, "%s: |%.4g| > %.4g", f[i].name, f[i].v, f[i].max);
            return false;
        }
    return true;
}

/* Eq. (9): the response-dependent part of C0 that cancels Q1 ~ M_h, N m s/rad. */
static double c_var_raw(const ctl_t *c, const ctl_meas_t *m)
{
    const ctl_config_t *k = &c->cfg;
    double rate = m->housing_rate_rads;
    if (!(fabs(rate) > k->rate_deadband_rads))
        return 0;
    double c0_star = m->housing_torque_Nm / (k->epsilon * k->a_c1 * rate);
    double extra = c0_star - c->nr2 * k->c_base_Nspm;
    if (!(c0_star > 0) || !(extra > 0))
        return 0; /* a damper can only oppose the housing velocity */
    double cap = c->nr2 * k->c_var_max_Nspm;
    return extra < cap ? extra : cap;
}

double ctl_update(ctl_t *c, const ctl_meas_t *m)
{
    const ctl_config_t *k = &c->cfg;
    char why[CTL_REASON_MAX];
    double dt;
    c->ticks++;
    bool ok = check_meas(c, m, &dt, why, sizeof why);
    c->meas_ok = ok;
    if (!ok) {
        c->bad_samples++;
        snprintf(c->reason, sizeof c->reason, "%s", why); /* no uninitialised tail */
        c->holding = true;
        c->good_run = false;
        c->C_var = 0; /* not in effect while holding; the smoothing restarts from 0 */
    } else if (c->holding) {
        if (!c->good_run) {
            c->good_run = true;
            c->good_since = m->t;
        }
        if (m->t - c->good_since >= k->recover_s) {
            c->holding = false;
            c->good_run = false;
        }
    }

    bool fallback = false;
    double cmd;
    switch (k->mode) {
    case CTL_CONSTANT:
        cmd = k->constant_Nspm;
        break;
    case CTL_SEMI_ACTIVE:
        if (c->holding) {
            fallback = true;
            cmd = k->fallback_Nspm;
            break;
        }
        {
            double u = c_var_raw(c, m);
            /* exact first-order lag over dt with u held (smoothing_s = 0: none) */
            double a = k->smoothing_s > 0 ? -expm1(-dt / k->smoothing_s) : 1.0;
            c->C_var += a * (u - c->C_var);
            cmd = k->c_base_Nspm + c->C_var / c->nr2;
        }
        break;
    case CTL_OFF:
    default:
        cmd = k->c_min;
        break;
    }
    if (fallback && !c->was_fallback)
        c->fallbacks++;
    c->was_fallback = fallback;
    c->cmd = clip(cmd, k->c_min, k->c_max);
    return c->cmd;
}

void ctl_status(const ctl_t *c, ctl_status_t *st)
{
    memset(st, 0, sizeof *st);
    st->mode = c->cfg.mode;
    st->fallback = c->was_fallback;
    st->meas_ok = c->meas_ok;
    memcpy(st->reason, c->reason, sizeof st->reason);
    st->fallbacks = c->fallbacks;
    st->bad_samples = c->bad_samples;
    st->ticks = c->ticks;
    st->command_Nspm = c->cmd;
    st->C_var_Nmsrad = c->C_var;
    st->c_var_Nspm = c->C_var / c->nr2;
    st->C0_Nmsrad = c->nr2 * c->cmd;
}

void ctl_get_config(const ctl_t *c, ctl_config_t *cfg)
{
    *cfg = c->cfg;
}

int ctl_set_config(ctl_t *c, const ctl_config_t *cfg, char *why, size_t why_len)
{
    if (!c) {
        td_why(why, why_len, "controller: missing");
        return TD_EINVAL;
    }
    int rc = ctl_config_check(cfg, why, why_len);
    if (rc != 0)
        return rc;
    bool mode_changed = cfg->mode != c->cfg.mode;
    c->cfg = *cfg;
    c->nr2 = cfg->actuators * cfg->arm_radius * cfg->arm_radius;
    double cap = c->nr2 * cfg->c_var_max_Nspm;
    if (mode_changed)
        c->C_var = 0;
    else if (c->C_var > cap)
        c->C_var = cap;
    return 0;
}

const char *ctl_mode_name(ctl_mode_t mode)
{
    switch (mode) {
    case CTL_OFF:
        return "off";
    case CTL_CONSTANT:
        return "constant";
    case CTL_SEMI_ACTIVE:
        return "semi-active";
    default:
        return "unknown";
    }
}

int ctl_mode_parse(const char *name, ctl_mode_t *mode)
{
    static const ctl_mode_t all[] = {CTL_OFF, CTL_CONSTANT, CTL_SEMI_ACTIVE};
    if (!name || !mode)
        return TD_EINVAL;
    for (size_t i = 0; i < sizeof all / sizeof all[0]; i++)
        if (strcmp(name, ctl_mode_name(all[i])) == 0) {
            *mode = all[i];
            return 0;
        }
    return TD_EINVAL;
}
