/* Condition monitoring: fatigue, densities and tracked modes from the frames
 * (monitor/cm.h). */
#include "monitor/cm.h"

#include <math.h>
#include <pthread.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
#include "monitor/fatigue.h"
#include "monitor/spectrum.h"

#define CHUNK             512  /* samples gathered per channel before they are fed */
#define CM_BASE_DEFAULT_S 60.0 /* cm_baseline_learn's stretch when baseline_s is 0 */

const char *const cm_channel_names[CM_N_CHANNELS] = {"shaft_in_torque_Nm", "shaft_out_torque_Nm",
                                                     "housing_angle_rad"};
const char *const cm_channel_units[CM_N_CHANNELS] = {"N m", "N m", "rad"};

static const int frame_ch[CM_N_CHANNELS] = {
    FRAME_CH_shaft_in_torque_Nm, FRAME_CH_shaft_out_torque_Nm, FRAME_CH_housing_angle_rad};

struct cm {
    cm_config_t cfg;
    lin_mode_t modes[CM_MAX_TRACK];
    double offset[PLANT_MAX_SECTIONS];
    /* the feeder's */
    fatigue_t *fat;
    spec_t *spec[CM_N_CHANNELS];
    double chunk[CM_N_CHANNELS][CHUNK];
    size_t n_chunk[CM_N_CHANNELS];
    double last_plant_t;
    double next_eval;               /* NaN: no frame yet */
    int n_slots, slot_head, slot_n; /* the rate's ring of evaluations */
    double slot_t[CM_RATE_SLOTS];
    double slot_d[CM_RATE_SLOTS][PLANT_MAX_SECTIONS];
    double *work; /* bins */
    long full;    /* segments of a full window */
    mtrack_base_t base[CM_N_CHANNELS];
    bool base_wait;          /* learning asked for: starts at the first full window */
    double base_wait_t;      /* ... at or after this frame time (-INFINITY: at once) */
    pthread_mutex_t spec_mu; /* the estimators: the feeder's use and cm_spectrum_recent's */
    cm_fatigue_t fwork;
    cm_spectrum_info_t swork[CM_N_CHANNELS];
    pthread_mutex_t mu; /* guards what follows */
    cm_fatigue_t fpub;
    cm_spectrum_info_t spub[CM_N_CHANNELS];
    double *psd[CM_N_CHANNELS]; /* bins each */
    bool relearn;               /* cm_baseline_learn asked */
    cm_baseline_t bpub;         /* the baseline as fixed */
    /* set before feeding */
    cm_baseline_hook_t hook;
    void *hook_ctx;
};

int cm_channel_find(const char *name)
{
    for (int i = 0; i < CM_N_CHANNELS; i++)
        if (name && !strcmp(name, cm_channel_names[i]))
            return i;
    return -1;
}

static int check_config(const cm_config_t *c, char *why, size_t why_len)
{
    if (!c->plant) {
        td_why(why, why_len, "cm: no plant");
        return TD_EINVAL;
    }
    if (!(c->fs_hz > 0) || !isfinite(c->fs_hz)) {
        td_why(why, why_len, "cm: fs_hz must be > 0, got %g", c->fs_hz);
        return TD_EINVAL;
    }
    if (!(c->spectrum_window_s > 0) || !isfinite(c->spectrum_window_s)) {
        td_why(why, why_len, "cm: spectrum_window_s must be > 0, got %g", c->spectrum_window_s);
        return TD_EINVAL;
    }
    if (!(c->eval_s > 0) || !isfinite(c->eval_s)) {
        td_why(why, why_len, "cm: eval_s must be > 0, got %g", c->eval_s);
        return TD_EINVAL;
    }
    if (!(c->rate_window_s >= c->eval_s) || c->rate_window_s / c->eval_s > CM_RATE_SLOTS - 1) {
        td_why(why, why_len, "cm: rate_window_s must be in [eval_s, %d eval_s], got %g",
               CM_RATE_SLOTS - 1, c->rate_window_s);
        return TD_EINVAL;
    }
    if (c->n_modes < 0 || c->n_modes > CM_MAX_TRACK || (c->n_modes > 0 && !c->modes)) {
        td_why(why, why_len, "cm: n_modes must be in [0, %d], got %d", CM_MAX_TRACK, c->n_modes);
        return TD_EINVAL;
    }
    if (!(c->baseline_s >= 0) || !isfinite(c->baseline_s)) {
        td_why(why, why_len, "cm: baseline_s must be a number of s >= 0, got %g", c->baseline_s);
        return TD_EINVAL;
    }
    if (!(c->band_rel >= 0 && c->band_rel < 1)) {
        td_why(why, why_len, "cm: band_rel must be in [0, 1), got %g", c->band_rel);
        return TD_EINVAL;
    }
    return 0;
}

cm_t *cm_create(const cm_config_t *cfg, char *why, size_t why_len)
{
    if (check_config(cfg, why, why_len))
        return NULL;
    cm_t *c = calloc(1, sizeof *c);
    if (!c) {
        td_why(why, why_len, "cm: out of memory");
        return NULL;
    }
    c->cfg = *cfg;
    c->cfg.plant = NULL; /* not retained */
    if (c->cfg.band_rel == 0)
        c->cfg.band_rel = MTRACK_BAND_REL;
    for (int k = 0; k < cfg->n_modes; k++)
        c->modes[k] = cfg->modes[k];
    c->cfg.modes = c->modes;
    for (int i = 0; i < cfg->plant->n_sections; i++)
        c->offset[i] = cfg->damage_offset ? cfg->damage_offset[i] : 0.0;
    c->cfg.damage_offset = NULL;
    if (!(c->fat = fatigue_create(cfg->plant, NULL, why, why_len)))
        goto out_free;
    int half = cfg->spectrum_segment / 2;
    double m = half > 0 ? round(cfg->spectrum_window_s * cfg->fs_hz / half) - 1 : 1;
    spec_config_t sc = {.fs_hz = cfg->fs_hz,
                        .segment = cfg->spectrum_segment,
                        .average = m < 1                  ? 1
                                   : m > SPEC_MAX_AVERAGE ? SPEC_MAX_AVERAGE
                                                          : (int)m};
    for (int i = 0; i < CM_N_CHANNELS; i++)
        if (!(c->spec[i] = spec_create(&sc, why, why_len)))
            goto out_destroy;
    c->full = sc.average;
    size_t bins = spec_bins(c->spec[0]);
    if (!(c->work = malloc(bins * sizeof *c->work))) {
        td_why(why, why_len, "cm: out of memory");
        goto out_destroy;
    }
    for (int i = 0; i < CM_N_CHANNELS; i++)
        if (!(c->psd[i] = calloc(bins, sizeof *c->psd[i]))) {
            td_why(why, why_len, "cm: out of memory");
            goto out_destroy;
        }
    c->n_slots = (int)ceil(cfg->rate_window_s / cfg->eval_s - 1e-9) + 1;
    c->last_plant_t = -INFINITY;
    c->next_eval = NAN;
    cm_fatigue_t *fw = &c->fwork;
    fw->n_sections = fatigue_n_sections(c->fat);
    for (int i = 0; i < fw->n_sections; i++) {
        const plant_section_t *s = fatigue_section(c->fat, i);
        memcpy(fw->s[i].name, s->name, sizeof fw->s[i].name);
        memcpy(fw->s[i].material, fatigue_material(c->fat, s->material)->name,
               sizeof fw->s[i].material);
        fw->s[i].channel = s->torque == PLANT_TORQUE_IN ? CM_SHAFT_IN : CM_SHAFT_OUT;
        fw->s[i].damage = fw->s[i].damage_closed = c->offset[i];
        fw->s[i].rate_per_h = fw->s[i].life_h = NAN;
    }
    fw->rate_max_per_h = fw->drift_max_pct = fw->shift_max_pct = NAN;
    double learn_s = cfg->baseline_s > 0 ? cfg->baseline_s : CM_BASE_DEFAULT_S;
    for (int i = 0; i < CM_N_CHANNELS; i++)
        mtrack_base_learn(&c->base[i], cfg->n_modes, learn_s); /* valid: checked above */
    c->base_wait = cfg->baseline_s > 0;
    c->base_wait_t = -INFINITY;
    for (int i = 0; i < CM_N_CHANNELS; i++)
        c->base[i].learning = false; /* until the window is full */
    for (int i = 0; i < CM_N_CHANNELS; i++) {
        cm_spectrum_info_t *si = &c->swork[i];
        si->df_hz = spec_df(c->spec[i]);
        si->bins = bins;
        si->window_s = cfg->spectrum_window_s;
        si->segment = cfg->spectrum_segment;
        si->n_track = cfg->n_modes;
        si->full = c->full;
        si->base_learning = c->base_wait;
        si->base_t = NAN;
        for (int k = 0; k < cfg->n_modes; k++) {
            si->track[k].base_hz = si->track[k].shift_pct = NAN;
            si->track[k].model_hz = c->modes[k].freq_hz;
            si->track[k].model_zeta = c->modes[k].damping_ratio;
            si->track[k].rc = TD_EUNAVAIL;
            si->track[k].drift_pct = NAN;
        }
        c->spub[i] = *si;
    }
    c->fpub = *fw;
    c->bpub.t = NAN;
    c->bpub.n_modes = cfg->n_modes;
    for (int k = 0; k < CM_MAX_TRACK; k++) {
        c->bpub.model_hz[k] = k < cfg->n_modes ? c->modes[k].freq_hz : NAN;
        for (int i = 0; i < CM_N_CHANNELS; i++)
            c->bpub.freq_hz[i][k] = NAN;
    }
    pthread_mutex_init(&c->mu, NULL);
    pthread_mutex_init(&c->spec_mu, NULL);
    return c;

out_destroy:
    for (int i = 0; i < CM_N_CHANNELS; i++) {
        spec_destroy(c->spec[i]);
        free(c->psd[i]);
    }
    free(c->work);
    fatigue_destroy(c->fat);
out_free:
    free(c);
    return NULL;
}

void cm_destroy(cm_t *c)
{
    if (!c)
        return;
    for (int i = 0; i < CM_N_CHANNELS; i++) {
        spec_destroy(c->spec[i]);
        free(c->psd[i]);
    }
    free(c->work);
    fatigue_destroy(c->fat);
    pthread_mutex_destroy(&c->mu);
    pthread_mutex_destroy(&c->spec_mu);
    free(c);
}

size_t cm_bins(const cm_t *c)
{
    return spec_bins(c->spec[0]);
}

/* Feeds what each channel has gathered. */
static void flush(cm_t *c)
{
    pthread_mutex_lock(&c->spec_mu);
    for (int i = 0; i < CM_N_CHANNELS; i++) {
        size_t n = c->n_chunk[i];
        if (!n)
            continue;
        if (i == CM_SHAFT_IN)
            fatigue_feed(c->fat, PLANT_TORQUE_IN, c->chunk[i], n);
        else if (i == CM_SHAFT_OUT)
            fatigue_feed(c->fat, PLANT_TORQUE_OUT, c->chunk[i], n);
        spec_feed(c->spec[i], c->chunk[i], n); /* finite: gathered so */
        c->n_chunk[i] = 0;
    }
    pthread_mutex_unlock(&c->spec_mu);
}

/* The figures at frame time t, published; the alarms told. */
static void evaluate(cm_t *c, double t, monitor_t *tell)
{
    flush(c);
    cm_fatigue_t *fw = &c->fwork;
    /* the rate's ring: the newest evaluation in, the oldest kept one is the base */
    int slot = (c->slot_head + c->slot_n) % c->n_slots;
    if (c->slot_n == c->n_slots) {
        c->slot_head = (c->slot_head + 1) % c->n_slots;
        slot = (c->slot_head + c->slot_n - 1) % c->n_slots;
    } else {
        c->slot_n++;
    }
    c->slot_t[slot] = t;
    int base = c->slot_head;
    fw->t = t;
    fw->rate_max_per_h = NAN;
    for (int i = 0; i < fw->n_sections; i++) {
        fatigue_account_t acc, closed;
        fatigue_account(c->fat, i, &acc);
        fatigue_account_closed(c->fat, i, &closed);
        cm_section_t *s = &fw->s[i];
        s->cycles = acc.cycles;
        s->damage = c->offset[i] + acc.damage;
        s->damage_closed = c->offset[i] + closed.damage;
        s->max_amplitude_Pa = acc.max_amplitude_Pa;
        c->slot_d[slot][i] = s->damage_closed;
        double dt = t - c->slot_t[base];
        s->rate_per_h =
            c->slot_n > 1 && dt > 0 ? (s->damage_closed - c->slot_d[base][i]) / dt * 3600.0 : NAN;
        s->life_h = !isfinite(s->rate_per_h) ? NAN
                    : s->rate_per_h > 0      ? fmax(0.0, 1.0 - s->damage) / s->rate_per_h
                                             : INFINITY;
        if (isfinite(s->rate_per_h) && !(s->rate_per_h <= fw->rate_max_per_h))
            fw->rate_max_per_h = s->rate_per_h;
    }
    fw->drift_max_pct = fw->shift_max_pct = NAN;
    pthread_mutex_lock(&c->mu);
    bool relearn = c->relearn;
    c->relearn = false;
    pthread_mutex_unlock(&c->mu);
    if (relearn) {
        double learn_s = c->cfg.baseline_s > 0 ? c->cfg.baseline_s : CM_BASE_DEFAULT_S;
        for (int ch = 0; ch < CM_N_CHANNELS; ch++) {
            mtrack_base_learn(&c->base[ch], c->cfg.n_modes, learn_s);
            c->base[ch].learning = false; /* until the window is full */
        }
        c->base_wait = true;
        c->base_wait_t = t + c->cfg.spectrum_window_s; /* a window of data after the request */
    }
    /* learning starts at the first full window of the housing angle, on every channel (the
     * estimators' counts: this thread is their only writer) */
    if (c->base_wait && t >= c->base_wait_t && spec_segments(c->spec[CM_HOUSING]) >= c->full) {
        for (int ch = 0; ch < CM_N_CHANNELS; ch++)
            c->base[ch].learning = true;
        c->base_wait = false;
    }
    bool fixed = false;
    for (int ch = 0; ch < CM_N_CHANNELS; ch++) {
        cm_spectrum_info_t *si = &c->swork[ch];
        pthread_mutex_lock(&c->spec_mu);
        int segs = spec_psd(c->spec[ch], c->work, si->bins);
        pthread_mutex_unlock(&c->spec_mu);
        si->t = t;
        si->segments = segs > 0 ? segs : 0;
        for (int k = 0; k < si->n_track; k++) {
            cm_track_t *tr = &si->track[k];
            tr->why[0] = '\0';
            tr->drift_pct = NAN;
            if (segs <= 0) {
                tr->rc = TD_EUNAVAIL;
                td_why(tr->why, sizeof tr->why, "no density yet");
                continue;
            }
            double b = c->cfg.band_rel;
            tr->rc = mtrack_peak(c->work, si->bins, si->df_hz, tr->model_hz * (1 - b),
                                 tr->model_hz * (1 + b), &tr->pk, tr->why, sizeof tr->why);
            if (tr->rc == 0) {
                tr->drift_pct = 100.0 * (tr->pk.freq_hz - tr->model_hz) / tr->model_hz;
                if (ch == CM_HOUSING && !(fabs(tr->drift_pct) <= fw->drift_max_pct))
                    fw->drift_max_pct = fabs(tr->drift_pct);
            }
        }
        /* the baseline: learned on full windows only (a start-up's refill is left out) */
        mtrack_base_t *bs = &c->base[ch];
        if (bs->learning && segs >= c->full) {
            double f[CM_MAX_TRACK];
            for (int k = 0; k < si->n_track; k++)
                f[k] = si->track[k].rc == 0 ? si->track[k].pk.freq_hz : NAN;
            if (mtrack_base_add(bs, t, f) == 1 && ch == CM_HOUSING)
                fixed = true;
        }
        si->base_learning = bs->learning || c->base_wait;
        si->base_t = bs->t_set;
        for (int k = 0; k < si->n_track; k++) {
            cm_track_t *tr = &si->track[k];
            tr->base_hz = bs->learning ? NAN : bs->freq_hz[k];
            tr->shift_pct = tr->rc == 0 ? mtrack_base_shift_pct(bs, k, tr->pk.freq_hz) : NAN;
            if (bs->learning)
                tr->shift_pct = NAN;
            if (ch == CM_HOUSING && isfinite(tr->shift_pct) &&
                !(fabs(tr->shift_pct) <= fw->shift_max_pct))
                fw->shift_max_pct = fabs(tr->shift_pct);
        }
        pthread_mutex_lock(&c->mu);
        if (segs > 0)
            memcpy(c->psd[ch], c->work, si->bins * sizeof *c->work);
        c->spub[ch] = *si;
        pthread_mutex_unlock(&c->mu);
    }
    cm_baseline_t bl = {.t = NAN, .n_modes = c->cfg.n_modes};
    for (int k = 0; k < c->cfg.n_modes; k++)
        bl.model_hz[k] = c->modes[k].freq_hz;
    for (int ch = 0; ch < CM_N_CHANNELS; ch++)
        for (int k = 0; k < CM_MAX_TRACK; k++)
            bl.freq_hz[ch][k] = c->base[ch].learning ? NAN : c->base[ch].freq_hz[k];
    if (!c->base[CM_HOUSING].learning && !c->base_wait)
        bl.t = c->base[CM_HOUSING].t_set;
    pthread_mutex_lock(&c->mu);
    c->fpub = *fw;
    c->bpub = bl;
    pthread_mutex_unlock(&c->mu);
    if (fixed && c->hook)
        c->hook(c->hook_ctx, &bl);
    if (tell) {
        if (isfinite(fw->rate_max_per_h))
            monitor_quantity(tell, ALARM_Q_fatigue_rate, fw->rate_max_per_h, t);
        if (isfinite(fw->drift_max_pct))
            monitor_quantity(tell, ALARM_Q_mode_drift_pct, fw->drift_max_pct, t);
        if (isfinite(fw->shift_max_pct))
            monitor_quantity(tell, ALARM_Q_mode_shift_pct, fw->shift_max_pct, t);
    }
}

void cm_feed(cm_t *c, const frame_t *f, size_t n, monitor_t *tell)
{
    for (size_t i = 0; i < n; i++) {
        if (f[i].plant_t < c->last_plant_t) { /* a new start-up: new densities */
            flush(c);
            pthread_mutex_lock(&c->spec_mu);
            for (int ch = 0; ch < CM_N_CHANNELS; ch++)
                spec_reset(c->spec[ch]);
            pthread_mutex_unlock(&c->spec_mu);
        }
        c->last_plant_t = f[i].plant_t;
        if (isnan(c->next_eval))
            c->next_eval = f[i].t + c->cfg.eval_s;
        for (int ch = 0; ch < CM_N_CHANNELS; ch++) {
            double x = f[i].v[frame_ch[ch]];
            if (!isfinite(x))
                continue;
            c->chunk[ch][c->n_chunk[ch]++] = x;
            if (c->n_chunk[ch] == CHUNK)
                flush(c);
        }
        if (f[i].t >= c->next_eval) {
            evaluate(c, f[i].t, tell);
            c->next_eval += c->cfg.eval_s;
            if (c->next_eval <= f[i].t) /* a gap: the clock moves on */
                c->next_eval = f[i].t + c->cfg.eval_s;
        }
    }
    flush(c);
}

void cm_fatigue(cm_t *c, cm_fatigue_t *out)
{
    pthread_mutex_lock(&c->mu);
    *out = c->fpub;
    pthread_mutex_unlock(&c->mu);
}

int cm_spectrum(cm_t *c, cm_channel_t ch, double *psd, size_t max, cm_spectrum_info_t *info)
{
    if ((int)ch < 0 || ch >= CM_N_CHANNELS)
        return TD_EINVAL;
    pthread_mutex_lock(&c->mu);
    *info = c->spub[ch];
    int rc = info->segments > 0 ? 0 : TD_EUNAVAIL;
    if (!rc && psd)
        memcpy(psd, c->psd[ch], (max < info->bins ? max : info->bins) * sizeof *psd);
    pthread_mutex_unlock(&c->mu);
    return rc;
}

double cm_window_min_s(const cm_t *c)
{
    return c->cfg.spectrum_segment / c->cfg.fs_hz;
}

int cm_spectrum_recent(cm_t *c, cm_channel_t ch, double window_s, double *psd, size_t max,
                       cm_spectrum_info_t *info)
{
    if ((int)ch < 0 || ch >= CM_N_CHANNELS)
        return TD_EINVAL;
    if (!(window_s >= cm_window_min_s(c) * (1 - 1e-9)) ||
        !(window_s <= c->cfg.spectrum_window_s * (1 + 1e-9)))
        return TD_EINVAL;
    pthread_mutex_lock(&c->mu);
    *info = c->spub[ch];
    pthread_mutex_unlock(&c->mu);
    double half = 0.5 * c->cfg.spectrum_segment;
    long k = lround(window_s * c->cfg.fs_hz / half) - 1;
    if (k < 1)
        k = 1;
    pthread_mutex_lock(&c->spec_mu);
    long have = spec_segments(c->spec[ch]);
    if (k > have)
        k = have;
    int rc = k > 0 ? spec_psd_recent(c->spec[ch], k, psd, max) : TD_EUNAVAIL;
    pthread_mutex_unlock(&c->spec_mu);
    if (rc < 0)
        return rc;
    info->segments = k;
    info->window_s = (double)(k + 1) * half / c->cfg.fs_hz;
    return 0;
}

int cm_baseline_learn(cm_t *c)
{
    pthread_mutex_lock(&c->mu);
    c->relearn = true;
    pthread_mutex_unlock(&c->mu);
    return 0;
}

void cm_set_baseline_hook(cm_t *c, cm_baseline_hook_t hook, void *ctx)
{
    c->hook = hook;
    c->hook_ctx = ctx;
}

int cm_baseline_set(cm_t *c, const cm_baseline_t *b)
{
    if (!b || b->n_modes != c->cfg.n_modes)
        return TD_EINVAL;
    for (int k = 0; k < b->n_modes; k++) {
        double m = c->modes[k].freq_hz;
        if (!(fabs(b->model_hz[k] - m) <= 1e-9 * m))
            return TD_EINVAL;
        for (int ch = 0; ch < CM_N_CHANNELS; ch++) {
            double f = b->freq_hz[ch][k];
            if (!isnan(f) && !(f > 0 && isfinite(f)))
                return TD_EINVAL;
        }
    }
    for (int ch = 0; ch < CM_N_CHANNELS; ch++)
        mtrack_base_set(&c->base[ch], b->n_modes, b->freq_hz[ch], b->t); /* checked above */
    c->base_wait = false;
    pthread_mutex_lock(&c->mu);
    c->bpub = *b;
    for (int ch = 0; ch < CM_N_CHANNELS; ch++) {
        cm_spectrum_info_t *si = &c->spub[ch];
        si->base_learning = false;
        si->base_t = b->t;
        for (int k = 0; k < si->n_track; k++)
            si->track[k].base_hz = b->freq_hz[ch][k];
        c->swork[ch] = *si;
    }
    pthread_mutex_unlock(&c->mu);
    return 0;
}

void cm_baseline_get(cm_t *c, cm_baseline_t *out)
{
    pthread_mutex_lock(&c->mu);
    *out = c->bpub;
    pthread_mutex_unlock(&c->mu);
}
