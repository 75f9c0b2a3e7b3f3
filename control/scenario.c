/* Closed-loop simulation runs and their figures. */
#include "scenario.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "common/err.h"

void scenario_resonant(scenario_t *s)
{
    memset(s, 0, sizeof *s);
    sim_config_default(&s->sim);
    s->sim.load.k = 0.425;
    s->duration = 8.0;
    s->from = 3.0;
    s->to = 8.0;
    s->period = 1e-3;
}

void scenario_startup(scenario_t *s)
{
    memset(s, 0, sizeof *s);
    sim_config_default(&s->sim);
    s->sim.load.k = 1.0;
    s->duration = 2.0;
    s->from = 0.0;
    s->to = 2.0;
    s->period = 1e-3;
}

void scenario_meas(const sim_frame_t *f, ctl_meas_t *m)
{
    m->t = f->t;
    m->age_s = 0; /* measured at this tick: an offline run has no transport delay */
    m->housing_torque_Nm = f->housing_torque_Nm;
    m->housing_angle_rad = f->housing_angle_rad;
    m->housing_rate_rads = f->housing_rate_rads;
    m->motor_speed_rpm = f->motor_speed_rpm;
    m->tool_speed_rpm = f->tool_speed_rpm;
    m->shaft_in_torque_Nm = f->shaft_in_torque_Nm;
    m->shaft_out_torque_Nm = f->shaft_out_torque_Nm;
    m->damping_Nspm = f->damping_Nspm;
}

double scenario_criterion(const scenario_metrics_t *m, double Mn, double ratio)
{
    return 0.5 * (m->pp_in / Mn + m->pp_out * ratio / Mn);
}

int scenario_run(const plant_t *p, const scenario_t *s, const ctl_config_t *c,
                 scenario_metrics_t *m, scenario_sink_t sink, void *arg, char *why,
                 size_t why_len)
{
    memset(m, 0, sizeof *m);
    if (!(s->period >= s->sim.dt) || !(s->duration > 0) || !(s->to > s->from)) {
        snprintf(why, why_len, "scenario: need period >= dt, duration > 0 and to > from");
        return TD_EINVAL;
    }
    ctl_config_t cc = *c;
    cc.period_s = s->period;
    ctl_t *ctl = ctl_create(&cc, why, why_len);
    if (!ctl)
        return TD_EINVAL;
    plant_t q = *p;
    sim_frame_t f;
    ctl_meas_t meas;
    /* the fluid starts at the first command */
    if (q.n_gears > 0) {
        memset(&f, 0, sizeof f);
        f.damping_Nspm = q.gears[0].damping;
        scenario_meas(&f, &meas);
        meas.t = -s->period;
        q.gears[0].damping = ctl_update(ctl, &meas);
    }
    sim_t *sim = sim_create(&q, &s->sim, why, why_len);
    if (!sim) {
        ctl_destroy(ctl);
        return TD_EINVAL;
    }
    if (sink) { /* the state at t = 0 */
        sim_frame(sim, &f);
        sink(&f, arg);
    }
    long steps = lround(s->duration / s->sim.dt), every = lround(s->period / s->sim.dt);
    double c_cmd = q.n_gears > 0 ? q.gears[0].damping : 0.0;
    double in_lo = INFINITY, in_hi = -INFINITY, out_lo = INFINITY, out_hi = -INFINITY;
    double sum_in = 0, sum_out = 0, sum_c = 0;
    long n_win = 0;
    int rc = 0;
    for (long i = 1; i <= steps; i++) {
        if ((rc = sim_step(sim, c_cmd)) != 0) {
            snprintf(why, why_len, "step %ld (t = %g s): %s", i, i * s->sim.dt, td_strerror(rc));
            break;
        }
        sim_frame(sim, &f);
        if (i % every == 0) {
            scenario_meas(&f, &meas);
            c_cmd = ctl_update(ctl, &meas);
        }
        if (sink)
            sink(&f, arg);
        if (f.t >= s->from - 1e-12 && f.t <= s->to + 1e-12) {
            in_lo = fmin(in_lo, f.shaft_in_torque_Nm);
            in_hi = fmax(in_hi, f.shaft_in_torque_Nm);
            out_lo = fmin(out_lo, f.shaft_out_torque_Nm);
            out_hi = fmax(out_hi, f.shaft_out_torque_Nm);
            sum_in += f.shaft_in_torque_Nm;
            sum_out += f.shaft_out_torque_Nm;
            sum_c += f.damping_Nspm;
            n_win++;
        }
    }
    if (rc == 0 && n_win > 0) {
        m->pp_in = in_hi - in_lo;
        m->pp_out = out_hi - out_lo;
        m->max_in = fmax(fabs(in_lo), fabs(in_hi));
        m->max_out = fmax(fabs(out_lo), fabs(out_hi));
        m->mean_in = sum_in / n_win;
        m->mean_out = sum_out / n_win;
        m->c_mean = sum_c / n_win;
    }
    ctl_status_t st;
    ctl_status(ctl, &st);
    m->fallbacks = st.fallbacks;
    sim_destroy(sim);
    ctl_destroy(ctl);
    return rc;
}
