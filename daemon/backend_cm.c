/* Condition monitoring's part of the API backend (daemon/backend.h): GET
 * /api/v1/fatigue and /api/v1/spectrum, status.fatigue and the /metrics
 * families, from monitor/cm.h's published figures; GET /api/v1/fatigue/history
 * and /api/v1/modes/history from the stored series (daemon/cmstore.h); and
 * its start (the model's linearised modes, the tracking targets). */
#include "daemon/backend.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/buf.h"
#include "common/err.h"
#include "common/log.h"
#include "monitor/modes_track.h"

#define CM_MODEL_FMAX_HZ 200.0 /* the modes torsion eigen --operating nominal lists by default */
#define CM_EVAL_S        1.0   /* figures recomputed every second of frame time */
#define CM_RATE_WINDOW_S 60.0  /* damage rate over the last minute of frame time */

cm_t *backend_cm_create(const plant_t *p, const sim_config_t *sim, double fs_hz, double window_s,
                        int segment, double baseline_s, lin_result_t **modes, char *note,
                        size_t note_len, char *why, size_t why_len, const double *damage_offset)
{
    *modes = NULL;
    if (note_len)
        note[0] = '\0';
    lin_result_t *r = malloc(sizeof *r);
    if (!r) {
        td_why(why, why_len, "condition monitoring: out of memory");
        return NULL;
    }
    lin_mode_t targets[CM_MAX_TRACK];
    int n = 0;
    char lwhy[640] = "";
    double c = p->n_gears > 0 ? p->gears[0].c_min : 0.0;
    if (lin_operating_modes(p, sim, c, CM_MODEL_FMAX_HZ, r, lwhy, sizeof lwhy) == 0) {
        /* the bands must fit below the Nyquist frequency */
        n = mtrack_targets(r, 0.0, 0.5 * fs_hz / (1 + MTRACK_BAND_REL), targets, CM_MAX_TRACK);
        if (n < 0)
            n = 0;
    } else {
        td_why(note, note_len, "condition monitoring: no model modes, nothing tracked: %s", lwhy);
        free(r);
        r = NULL;
    }
    cm_config_t cc = {.plant = p,
                      .fs_hz = fs_hz,
                      .spectrum_window_s = window_s,
                      .spectrum_segment = segment,
                      .eval_s = CM_EVAL_S,
                      .rate_window_s = CM_RATE_WINDOW_S,
                      .modes = targets,
                      .n_modes = n,
                      .baseline_s = baseline_s,
                      .damage_offset = damage_offset};
    cm_t *cm = cm_create(&cc, why, why_len);
    if (!cm) {
        free(r);
        return NULL;
    }
    *modes = r;
    return cm;
}

char *backend_cm_baseline_json(const cm_baseline_t *b)
{
    buf_t o = BUF_INIT;
    buf_puts(&o, "{\"t\":");
    buf_json_num(&o, b->t, 17);
    buf_puts(&o, ",\"model_hz\":[");
    for (int k = 0; k < b->n_modes; k++) {
        if (k)
            buf_putc(&o, ',');
        buf_json_num(&o, b->model_hz[k], 17);
    }
    buf_puts(&o, "],\"freq_hz\":{");
    for (int ch = 0; ch < CM_N_CHANNELS; ch++) {
        buf_printf(&o, "%s\"%s\":[", ch ? "," : "", cm_channel_names[ch]);
        for (int k = 0; k < b->n_modes; k++) {
            if (k)
                buf_putc(&o, ',');
            buf_json_num(&o, b->freq_hz[ch][k], 17);
        }
        buf_putc(&o, ']');
    }
    buf_puts(&o, "}}");
    int e = 0;
    return buf_finish(&o, &e);
}

/* a number or null (NaN) from a JSON item; false when it is neither */
static bool num_or_null(const cJSON *j, double *v)
{
    if (cJSON_IsNull(j))
        *v = NAN;
    else if (cJSON_IsNumber(j))
        *v = j->valuedouble;
    else
        return false;
    return true;
}

int backend_cm_baseline_parse(const char *text, cm_baseline_t *out, char *why, size_t why_len)
{
    cJSON *j = cJSON_Parse(text ? text : "");
    if (!j) {
        td_why(why, why_len, "%s: not JSON", BACKEND_CM_BASELINE_KEY);
        return TD_EPARSE;
    }
    int rc = TD_EINVAL;
    cm_baseline_t b = {.t = NAN};
    const cJSON *t = cJSON_GetObjectItemCaseSensitive(j, "t");
    const cJSON *m = cJSON_GetObjectItemCaseSensitive(j, "model_hz");
    const cJSON *f = cJSON_GetObjectItemCaseSensitive(j, "freq_hz");
    if (!t || !num_or_null(t, &b.t) || !cJSON_IsArray(m) || !cJSON_IsObject(f)) {
        td_why(why, why_len, "%s: expected {\"t\": s, \"model_hz\": [...], \"freq_hz\": {...}}",
               BACKEND_CM_BASELINE_KEY);
        goto out_delete;
    }
    b.n_modes = cJSON_GetArraySize(m);
    if (b.n_modes > CM_MAX_TRACK) {
        td_why(why, why_len, "%s: %d modes, at most %d", BACKEND_CM_BASELINE_KEY, b.n_modes,
               CM_MAX_TRACK);
        goto out_delete;
    }
    for (int k = 0; k < b.n_modes; k++)
        if (!cJSON_IsNumber(cJSON_GetArrayItem(m, k))) {
            td_why(why, why_len, "%s: model_hz[%d]: not a number", BACKEND_CM_BASELINE_KEY, k);
            goto out_delete;
        } else {
            b.model_hz[k] = cJSON_GetArrayItem(m, k)->valuedouble;
        }
    for (int ch = 0; ch < CM_N_CHANNELS; ch++) {
        const cJSON *a = cJSON_GetObjectItemCaseSensitive(f, cm_channel_names[ch]);
        if (!cJSON_IsArray(a) || cJSON_GetArraySize(a) != b.n_modes) {
            td_why(why, why_len, "%s: freq_hz.%s: expected %d numbers or nulls",
                   BACKEND_CM_BASELINE_KEY, cm_channel_names[ch], b.n_modes);
            goto out_delete;
        }
        for (int k = 0; k < b.n_modes; k++)
            if (!num_or_null(cJSON_GetArrayItem(a, k), &b.freq_hz[ch][k])) {
                td_why(why, why_len, "%s: freq_hz.%s[%d]: not a number or null",
                       BACKEND_CM_BASELINE_KEY, cm_channel_names[ch], k);
                goto out_delete;
            }
    }
    *out = b;
    rc = 0;
out_delete:
    cJSON_Delete(j);
    return rc;
}

/* cm_baseline_hook_t: the fixed baseline into the file */
static void keep_hook(void *ctx, const cm_baseline_t *b)
{
    writer_t *w = ctx;
    char *text = backend_cm_baseline_json(b);
    if (!text) {
        log_msg(LOG_WARNING, "cm", "the tracked modes' baseline is not stored: out of memory");
        return;
    }
    writer_value_t v = {BACKEND_CM_BASELINE_KEY, text};
    int rc = writer_commit_sync(w, b->t, NULL, 0, &v, 1, 2.0);
    if (rc)
        log_msg(LOG_WARNING, "cm", "the tracked modes' baseline is not stored (%s): kept in memory",
                td_strerror(rc));
    else
        log_msg(LOG_NOTICE, "cm",
                "the tracked modes' baseline is fixed and stored: mode 1 at %.3f Hz on the "
                "housing angle",
                b->n_modes > 0 ? b->freq_hz[CM_HOUSING][0] : NAN);
    free(text);
}

void backend_cm_baseline_keep(cm_t *cm, writer_t *w, const char *stored, char *note,
                              size_t note_len)
{
    if (note_len)
        note[0] = '\0';
    if (w)
        cm_set_baseline_hook(cm, keep_hook, w);
    if (!stored || !stored[0])
        return;
    cm_baseline_t b;
    char why[200] = "";
    if (backend_cm_baseline_parse(stored, &b, why, sizeof why)) {
        td_why(note, note_len, "the stored baseline is unreadable (%s): learned anew", why);
        return;
    }
    if (cm_baseline_set(cm, &b)) {
        td_why(note, note_len,
               "the stored baseline belongs to other model modes (mode 1 at %.3f Hz): learned anew",
               b.n_modes > 0 ? b.model_hz[0] : NAN);
        return;
    }
    td_why(note, note_len,
           "the tracked modes' baseline from the file: mode 1 at %.3f Hz on the housing angle",
           b.n_modes > 0 ? b.freq_hz[CM_HOUSING][0] : NAN);
}

void backend_cm_setpoints(backend_t *b, const setpoints_t *old, const setpoints_t *now)
{
    if (!b->cm)
        return;
    bool moved = old->mode != now->mode ||
                 (now->mode == CTL_CONSTANT && old->damping_Nspm != now->damping_Nspm);
    if (!moved)
        return;
    cm_baseline_learn(b->cm);
    log_msg(LOG_NOTICE, "cm",
            "the damping changed (%s to %s): the tracked modes' baseline is relearned once a "
            "spectrum window of the new damping has come",
            ctl_mode_name(old->mode), ctl_mode_name(now->mode));
}

static int off(api_error_t *err)
{
    err->rc = TD_EUNAVAIL;
    snprintf(err->message, sizeof err->message,
             "condition monitoring is off (condition_monitoring = false)");
    return TD_EUNAVAIL;
}

static void num(buf_t *o, const char *key, double v)
{
    buf_printf(o, ",\"%s\":", key);
    buf_json_num(o, v, 10);
}

/* a time, Unix s, to the digit as /api/v1/history's from and to */
static void num_t(buf_t *o, const char *key, double v)
{
    buf_printf(o, ",\"%s\":", key);
    buf_json_num(o, v, 17);
}

/* ,"since":N|null,"counted_from":N,"counted_from_note":"..." (daemon/cmstore.h) */
static void cm_since_fields(buf_t *o, const cmstore_base_t *cb)
{
    num_t(o, "since", cb ? cb->since : NAN);
    num_t(o, "counted_from", cb ? cb->counted_from : NAN);
    buf_puts(o, ",\"counted_from_note\":");
    buf_json_str(o, cb ? cb->note : "");
}

/* The figures as shown: with the damage consumed before the records
 * (fatigue_initial, daemon/cmstore.h) and the life left after it. */
static void cm_shown(const backend_t *b, cm_fatigue_t *f)
{
    const cmstore_base_t *cb = b->cm_base;
    for (int i = 0; cb && i < f->n_sections && i < cb->n_sections; i++) {
        cm_section_t *s = &f->s[i];
        if (cb->initial[i] == 0)
            continue;
        s->damage += cb->initial[i];
        s->damage_closed += cb->initial[i];
        s->life_h = !isfinite(s->rate_per_h) ? NAN /* as monitor/cm.c's */
                    : s->rate_per_h > 0      ? fmax(0.0, 1.0 - s->damage) / s->rate_per_h
                                             : INFINITY;
    }
}

static int fatigue_doc(void *ctx, char **doc, api_error_t *err)
{
    backend_t *b = ctx;
    if (!b->cm)
        return off(err);
    cm_fatigue_t *fp = malloc(sizeof *fp); /* about 5 kB: not on an HTTP thread's stack */
    if (!fp) {
        err->rc = TD_ENOMEM;
        snprintf(err->message, sizeof err->message, "fatigue: out of memory");
        return TD_ENOMEM;
    }
    cm_fatigue(b->cm, fp);
    cm_shown(b, fp);
    buf_t o = BUF_INIT;
    buf_puts(&o, "{\"t\":");
    buf_json_num(&o, fp->t > 0 ? fp->t : NAN, 17);
    num(&o, "rate_window_s", CM_RATE_WINDOW_S);
    cm_since_fields(&o, b->cm_base);
    num(&o, "damage_rate_max_per_h", fp->rate_max_per_h);
    buf_puts(&o, ",\"sections\":[");
    for (int i = 0; i < fp->n_sections; i++) {
        const cm_section_t *s = &fp->s[i];
        buf_puts(&o, i ? ",{\"name\":" : "{\"name\":");
        buf_json_str(&o, s->name);
        buf_puts(&o, ",\"channel\":");
        buf_json_str(&o, cm_channel_names[s->channel]);
        buf_puts(&o, ",\"material\":");
        buf_json_str(&o, s->material);
        num(&o, "cycles", s->cycles);
        num(&o, "damage", s->damage);
        num(&o, "damage_closed", s->damage_closed);
        num(&o, "damage_rate_per_h", s->rate_per_h);
        num(&o, "life_h", s->life_h);
        num(&o, "max_amplitude_Pa", s->max_amplitude_Pa);
        buf_putc(&o, '}');
    }
    buf_puts(&o, "]}");
    free(fp);
    int e = 0;
    *doc = buf_finish(&o, &e);
    if (!*doc) {
        err->rc = TD_ENOMEM;
        snprintf(err->message, sizeof err->message, "fatigue: out of memory");
        return TD_ENOMEM;
    }
    return 0;
}

static int spectrum_doc(void *ctx, const char *channel, double fmax_hz, double window_s, char **doc,
                        api_error_t *err)
{
    backend_t *b = ctx;
    if (!b->cm)
        return off(err);
    int ch = cm_channel_find(channel);
    if (ch < 0) {
        err->rc = TD_EINVAL;
        snprintf(err->message, sizeof err->message, "channel: expected %s, %s or %s, got '%.64s'",
                 cm_channel_names[0], cm_channel_names[1], cm_channel_names[2],
                 channel ? channel : "");
        return TD_EINVAL;
    }
    size_t bins = cm_bins(b->cm);
    double *psd = malloc(bins * sizeof *psd);
    if (!psd) {
        err->rc = TD_ENOMEM;
        snprintf(err->message, sizeof err->message, "spectrum: out of memory");
        return TD_ENOMEM;
    }
    cm_spectrum_info_t si;
    int rc = isnan(window_s)
                 ? cm_spectrum(b->cm, (cm_channel_t)ch, psd, bins, &si)
                 : cm_spectrum_recent(b->cm, (cm_channel_t)ch, window_s, psd, bins, &si);
    if (rc == TD_EINVAL) {
        free(psd);
        cm_spectrum(b->cm, (cm_channel_t)ch, NULL, 0, &si);
        err->rc = TD_EINVAL;
        snprintf(err->message, sizeof err->message,
                 "window: must be in [%g, %g] s (one %d-sample segment to the configured "
                 "spectrum_window_s), got %g",
                 cm_window_min_s(b->cm), si.window_s, si.segment, window_s);
        return TD_EINVAL;
    }
    if (rc) {
        free(psd);
        err->rc = TD_EUNAVAIL;
        snprintf(err->message, sizeof err->message,
                 "spectrum: no density of %s yet (the first segment takes %d samples)",
                 cm_channel_names[ch], si.segment);
        return TD_EUNAVAIL;
    }
    size_t n = bins;
    if (fmax_hz < (bins - 1) * si.df_hz)
        n = (size_t)floor(fmax_hz / si.df_hz) + 1;
    buf_t o = BUF_INIT;
    buf_puts(&o, "{\"channel\":");
    buf_json_str(&o, cm_channel_names[ch]);
    buf_printf(&o, ",\"unit\":\"%s\",\"psd_unit\":\"(%s)^2/Hz\"", cm_channel_units[ch],
               cm_channel_units[ch]);
    num(&o, "t", si.t);
    num(&o, "window_s", si.window_s);
    buf_printf(&o, ",\"segment\":%d,\"segments\":%ld,\"segments_full\":%ld", si.segment,
               si.segments, si.full);
    num(&o, "df_hz", si.df_hz);
    num(&o, "fmax_hz", (double)(n - 1) * si.df_hz);
    buf_puts(&o, ",\"f\":[");
    for (size_t k = 0; k < n; k++) {
        if (k)
            buf_putc(&o, ',');
        buf_json_num(&o, (double)k * si.df_hz, 10);
    }
    buf_puts(&o, "],\"psd\":[");
    for (size_t k = 0; k < n; k++) {
        if (k)
            buf_putc(&o, ',');
        buf_json_num(&o, psd[k], 6);
    }
    free(psd);
    buf_puts(&o, "],\"model_modes\":[");
    const lin_result_t *r = b->cm_modes;
    int nm = 0;
    for (int k = 0; r && k < r->n_modes; k++) {
        if (!(r->modes[k].freq_hz > 0))
            continue;
        buf_puts(&o, nm++ ? ",{\"freq_hz\":" : "{\"freq_hz\":");
        buf_json_num(&o, r->modes[k].freq_hz, 8);
        num(&o, "damping_ratio", r->modes[k].damping_ratio);
        num(&o, "housing", r->modes[k].housing);
        num(&o, "electrical", r->modes[k].electrical);
        /* false: a non-resonant mode the modal basis has not converged (model/linear.h) */
        buf_printf(&o, ",\"converged\":%s", r->modes[k].converged ? "true" : "false");
        buf_putc(&o, '}');
    }
    buf_printf(&o, "],\"baseline\":{\"learning\":%s", si.base_learning ? "true" : "false");
    num(&o, "t", si.base_t);
    buf_puts(&o, "},\"tracked\":[");
    for (int k = 0; k < si.n_track; k++) {
        const cm_track_t *tr = &si.track[k];
        bool found = tr->rc == 0;
        buf_printf(&o, "%s{\"mode\":%d", k ? "," : "", k + 1);
        num(&o, "model_hz", tr->model_hz);
        num(&o, "model_damping_ratio", tr->model_zeta);
        buf_printf(&o, ",\"found\":%s", found ? "true" : "false");
        num(&o, "freq_hz", found ? tr->pk.freq_hz : NAN);
        num(&o, "damping_ratio", found ? tr->pk.damping_ratio : NAN);
        num(&o, "peak_hz", found ? tr->pk.peak_hz : NAN);
        num(&o, "drift_pct", tr->drift_pct);
        num(&o, "baseline_hz", tr->base_hz);
        num(&o, "shift_pct", tr->shift_pct);
        buf_puts(&o, ",\"why\":");
        buf_json_str(&o, tr->why);
        buf_putc(&o, '}');
    }
    buf_puts(&o, "]}");
    int e = 0;
    *doc = buf_finish(&o, &e);
    if (!*doc) {
        err->rc = TD_ENOMEM;
        snprintf(err->message, sizeof err->message, "spectrum: out of memory");
        return TD_ENOMEM;
    }
    return 0;
}

static int baseline_doc(void *ctx, const char *body, const api_client_t *who, char **doc,
                        api_error_t *err)
{
    backend_t *b = ctx;
    if (!b->cm)
        return off(err);
    const char *s = body ? body : "";
    s += strspn(s, " \t\r\n");
    if (*s) {
        cJSON *j = cJSON_Parse(s);
        bool empty = j && cJSON_IsObject(j) && !j->child;
        cJSON_Delete(j);
        if (!empty) {
            err->rc = TD_EINVAL;
            snprintf(err->message, sizeof err->message,
                     "body: expected nothing or {} (the baseline is relearned from the live data)");
            return TD_EINVAL;
        }
    }
    cm_spectrum_info_t si;
    cm_spectrum(b->cm, CM_HOUSING, NULL, 0, &si);
    /* audited before it is done, as every change an operator makes (a 2xx means recorded):
     * the old value is the housing angle's baseline per mode, Hz (null: none) */
    if (b->writer) {
        buf_t oldv = BUF_INIT;
        buf_putc(&oldv, '[');
        for (int k = 0; k < si.n_track; k++) {
            if (k)
                buf_putc(&oldv, ',');
            buf_json_num(&oldv, si.track[k].base_hz, 8);
        }
        buf_putc(&oldv, ']');
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        writer_audit_t row = {who ? who->address : NULL,
                              who && who->token_id[0] ? who->token_id : NULL, "modes.baseline",
                              buf_str(&oldv) ? buf_str(&oldv) : "null", "\"relearn\""};
        int wrc = writer_commit_sync(b->writer, ts.tv_sec + 1e-9 * ts.tv_nsec, &row, 1, NULL, 0,
                                     BACKEND_SYNC_TIMEOUT_S);
        buf_reset(&oldv);
        if (wrc)
            return backend_storage_refused(b, wrc, err);
    }
    cm_baseline_learn(b->cm);
    log_msg(LOG_NOTICE, "cm", "the tracked modes' baseline is relearned (asked by %s from %s)",
            who && who->token_id[0] ? who->token_id : "?", who ? who->address : "?");
    buf_t o = BUF_INIT;
    buf_puts(&o, "{\"learning\":true");
    num(&o, "window_s", si.window_s);
    buf_putc(&o, '}');
    int e = 0;
    *doc = buf_finish(&o, &e);
    if (!*doc) {
        err->rc = TD_ENOMEM;
        snprintf(err->message, sizeof err->message, "baseline: out of memory");
        return TD_ENOMEM;
    }
    return 0;
}

/* ---- the stored series (daemon/cmstore.h) ---- */

static int fail(api_error_t *err, int rc, const char *what)
{
    err->rc = rc;
    snprintf(err->message, sizeof err->message, "%s", what);
    return rc;
}

/* A history's columns: t and up to 2 series merged on t (the rows of one
 * evaluation share their t). */
typedef struct {
    double *t, *a, *b; /* points each: t, sa's values, sb's at those t */
    double *tb, *vb;    /* sb's rows as read */
    long n;
} cols_t;

static void cols_free(cols_t *c)
{
    free(c->t);
    free(c->a);
    free(c->b);
    free(c->tb);
    free(c->vb);
}

/* Reads series sa (the t column) and sb (merged on t; NaN where it has no
 * row at that t) over q. 0, or a code with err filled. A series not in the
 * file yet is empty. */
static int read_cols(backend_t *b, store_reader_t *r, const api_cm_history_req_t *q,
                     const char *sa, const char *sb, cols_t *c, api_error_t *err)
{
    size_t p = (size_t)q->points;
    memset(c, 0, sizeof *c);
    c->t = malloc(p * sizeof *c->t);
    c->a = malloc(p * sizeof *c->a);
    c->b = malloc(p * sizeof *c->b);
    c->tb = malloc(p * sizeof *c->tb);
    c->vb = malloc(p * sizeof *c->vb);
    if (!c->t || !c->a || !c->b || !c->tb || !c->vb)
        return fail(err, TD_ENOMEM, "history: out of memory");
    char why[256];
    long n = store_cm_read(r, sa, q->from, q->to, q->points, c->t, c->a, why, sizeof why);
    if (n == TD_ENOTFOUND)
        n = 0;
    if (n < 0) {
        backend_drop_reader(b, (int)n);
        return fail(err, (int)n, why);
    }
    long m = store_cm_read(r, sb, q->from, q->to, q->points, c->tb, c->vb, why, sizeof why);
    if (m == TD_ENOTFOUND)
        m = 0;
    if (m < 0) {
        backend_drop_reader(b, (int)m);
        return fail(err, (int)m, why);
    }
    long j = 0; /* the value of sb at each t of sa (both ascending) */
    for (long i = 0; i < n; i++) {
        while (j < m && c->tb[j] < c->t[i])
            j++;
        c->b[i] = j < m && c->tb[j] == c->t[i] ? c->vb[j] : NAN;
    }
    c->n = n;
    return 0;
}

static void arr(buf_t *o, const char *key, const double *v, long n, double sub, int digits)
{
    buf_printf(o, ",\"%s\":[", key);
    for (long i = 0; i < n; i++) {
        if (i)
            buf_putc(o, ',');
        buf_json_num(o, v[i] - sub, digits);
    }
    buf_putc(o, ']');
}

static void times(buf_t *o, const double *t, long n)
{
    buf_puts(o, ",\"t\":["); /* as /api/v1/history's t */
    for (long i = 0; i < n; i++)
        buf_printf(o, "%s%.3f", i ? "," : "", t[i]);
    buf_putc(o, ']');
}

static int finish_doc(buf_t *o, char **doc, api_error_t *err)
{
    int e = 0;
    *doc = buf_finish(o, &e);
    return *doc ? 0 : fail(err, TD_ENOMEM, "history: out of memory");
}

static int fatigue_history_doc(void *ctx, const api_cm_history_req_t *q, char **doc,
                               api_error_t *err)
{
    backend_t *b = ctx;
    if (!b->cm)
        return off(err);
    cm_fatigue_t *fp = malloc(sizeof *fp);
    if (!fp)
        return fail(err, TD_ENOMEM, "fatigue history: out of memory");
    cm_fatigue(b->cm, fp);
    int only = -1;
    if (q->name) {
        for (int i = 0; i < fp->n_sections && only < 0; i++)
            if (!strcmp(fp->s[i].name, q->name))
                only = i;
        if (only < 0) {
            buf_t m = BUF_INIT;
            for (int i = 0; i < fp->n_sections; i++)
                buf_printf(&m, "%s%s", i ? ", " : "", fp->s[i].name);
            snprintf(err->message, sizeof err->message, "section: expected one of %s, got '%.64s'",
                     buf_str(&m) ? buf_str(&m) : "", q->name);
            buf_reset(&m);
            err->rc = TD_EINVAL;
            free(fp);
            return TD_EINVAL;
        }
    }
    char why[256];
    store_reader_t *r = backend_reader(b, why, sizeof why);
    if (!r) {
        free(fp);
        return fail(err, TD_EUNAVAIL, why);
    }
    const cmstore_base_t *cb = b->cm_base;
    buf_t o = BUF_INIT;
    buf_puts(&o, "{\"since\":");
    buf_json_num(&o, cb ? cb->since : NAN, 17);
    num_t(&o, "counted_from", cb ? cb->counted_from : NAN);
    num_t(&o, "from", q->from);
    num_t(&o, "to", q->to);
    buf_puts(&o, ",\"sections\":[");
    int rc = 0, k = 0;
    for (int i = 0; i < fp->n_sections && !rc; i++) {
        if (only >= 0 && i != only)
            continue;
        char sa[STORE_CM_NAME_MAX], sb[STORE_CM_NAME_MAX];
        cmstore_series(sa, "fatigue", fp->s[i].name, "damage");
        cmstore_series(sb, "fatigue", fp->s[i].name, "damage_rate_per_h");
        cols_t c;
        rc = read_cols(b, r, q, sa, sb, &c, err);
        if (!rc) {
            buf_puts(&o, k++ ? ",{\"name\":" : "{\"name\":");
            buf_json_str(&o, fp->s[i].name);
            times(&o, c.t, c.n);
            /* stored: damage counted by the file; shown: since counted_from */
            arr(&o, "damage", c.a, c.n,
                cb && i < cb->n_sections ? cb->base[i] - cb->initial[i] : 0, 10);
            arr(&o, "damage_rate_per_h", c.b, c.n, 0, 10);
            buf_putc(&o, '}');
        }
        cols_free(&c);
    }
    free(fp);
    buf_puts(&o, "]}");
    if (rc) {
        buf_reset(&o);
        return rc;
    }
    return finish_doc(&o, doc, err);
}

static int modes_history_doc(void *ctx, const api_cm_history_req_t *q, char **doc,
                             api_error_t *err)
{
    backend_t *b = ctx;
    if (!b->cm)
        return off(err);
    int ch = cm_channel_find(q->name);
    if (ch < 0) {
        err->rc = TD_EINVAL;
        snprintf(err->message, sizeof err->message, "channel: expected %s, %s or %s, got '%.64s'",
                 cm_channel_names[0], cm_channel_names[1], cm_channel_names[2],
                 q->name ? q->name : "");
        return TD_EINVAL;
    }
    cm_spectrum_info_t si;
    cm_spectrum(b->cm, (cm_channel_t)ch, NULL, 0, &si);
    char why[256];
    store_reader_t *r = backend_reader(b, why, sizeof why);
    if (!r)
        return fail(err, TD_EUNAVAIL, why);
    buf_t o = BUF_INIT;
    buf_puts(&o, "{\"channel\":");
    buf_json_str(&o, cm_channel_names[ch]);
    num_t(&o, "from", q->from);
    num_t(&o, "to", q->to);
    buf_puts(&o, ",\"modes\":[");
    int rc = 0;
    for (int k = 0; k < si.n_track && !rc; k++) {
        char sa[STORE_CM_NAME_MAX], sb[STORE_CM_NAME_MAX], fa[32], fb[32];
        snprintf(fa, sizeof fa, "%d.freq_hz", k + 1);
        snprintf(fb, sizeof fb, "%d.damping_ratio", k + 1);
        cmstore_series(sa, "mode", cm_channel_names[ch], fa);
        cmstore_series(sb, "mode", cm_channel_names[ch], fb);
        cols_t c;
        rc = read_cols(b, r, q, sa, sb, &c, err);
        if (!rc) {
            buf_printf(&o, "%s{\"mode\":%d", k ? "," : "", k + 1);
            num(&o, "model_hz", si.track[k].model_hz);
            times(&o, c.t, c.n);
            arr(&o, "freq_hz", c.a, c.n, 0, 8);
            arr(&o, "damping_ratio", c.b, c.n, 0, 6);
            buf_putc(&o, '}');
        }
        cols_free(&c);
    }
    buf_puts(&o, "]}");
    if (rc) {
        buf_reset(&o);
        return rc;
    }
    return finish_doc(&o, doc, err);
}

void backend_bind_cm(backend_t *b, api_backend_t *be)
{
    (void)b;
    be->fatigue = fatigue_doc;
    be->spectrum = spectrum_doc;
    be->modes_baseline = baseline_doc;
    be->fatigue_history = fatigue_history_doc;
    be->modes_history = modes_history_doc;
}

/* a number, or null (NaN, infinite) */
static void add_num(cJSON *o, const char *k, double v)
{
    if (isfinite(v))
        cJSON_AddNumberToObject(o, k, v == 0 ? 0 : v);
    else
        cJSON_AddNullToObject(o, k);
}

void backend_cm_status(backend_t *b, cJSON *o)
{
    if (!b->cm) {
        cJSON_AddNullToObject(o, "fatigue");
        return;
    }
    cm_fatigue_t *f = malloc(sizeof *f);
    cJSON *fo = cJSON_AddObjectToObject(o, "fatigue");
    if (!f || !fo) {
        free(f);
        return;
    }
    cm_fatigue(b->cm, f);
    cm_shown(b, f);
    int imax = -1, irate = -1;
    for (int i = 0; i < f->n_sections; i++) {
        if (imax < 0 || f->s[i].damage > f->s[imax].damage)
            imax = i;
        if (isfinite(f->s[i].rate_per_h) &&
            (irate < 0 || f->s[i].rate_per_h > f->s[irate].rate_per_h))
            irate = i;
    }
    add_num(fo, "damage_max", imax >= 0 ? f->s[imax].damage : NAN);
    if (imax >= 0)
        cJSON_AddStringToObject(fo, "damage_max_section", f->s[imax].name);
    else
        cJSON_AddNullToObject(fo, "damage_max_section");
    add_num(fo, "damage_rate_max_per_h", irate >= 0 ? f->s[irate].rate_per_h : NAN);
    if (irate >= 0)
        cJSON_AddStringToObject(fo, "damage_rate_max_section", f->s[irate].name);
    else
        cJSON_AddNullToObject(fo, "damage_rate_max_section");
    add_num(fo, "mode_drift_max_pct", f->drift_max_pct);
    add_num(fo, "mode_shift_max_pct", f->shift_max_pct);
    add_num(fo, "since", b->cm_base ? b->cm_base->since : NAN);
    add_num(fo, "counted_from", b->cm_base ? b->cm_base->counted_from : NAN);
    free(f);
}

/* a label value, escaped as the exposition format wants */
static void prom_label(buf_t *o, const char *s)
{
    for (; *s; s++) {
        if (*s == '\\' || *s == '"')
            buf_putc(o, '\\');
        if (*s == '\n')
            buf_puts(o, "\\n");
        else
            buf_putc(o, *s);
    }
}

/* a Prometheus sample value: NaN for unknown */
static void prom_num(buf_t *o, double v)
{
    if (isnan(v))
        buf_puts(o, "NaN");
    else if (isinf(v))
        buf_puts(o, v > 0 ? "+Inf" : "-Inf");
    else
        buf_printf(o, "%.9g", v);
}

/* one gauge family with a sample per tracked mode (label mode="1"...) */
static void mode_family(buf_t *o, const char *name, const char *help, const double *v, int n)
{
    buf_printf(o, "# HELP %s %s\n# TYPE %s gauge\n", name, help, name);
    for (int k = 0; k < n; k++) {
        buf_printf(o, "%s{mode=\"%d\"} ", name, k + 1);
        prom_num(o, v[k]);
        buf_putc(o, '\n');
    }
}

void backend_cm_metrics(backend_t *b, buf_t *o)
{
    if (!b->cm)
        return;
    cm_fatigue_t *f = malloc(sizeof *f);
    if (!f)
        return;
    cm_fatigue(b->cm, f);
    cm_shown(b, f);
    buf_puts(o, "# HELP torsiond_fatigue_damage Palmgren-Miner damage of the shaft section since "
                "fatigue_since (1 = its life used up; the rainflow residue counted as half "
                "cycles).\n"
                "# TYPE torsiond_fatigue_damage gauge\n");
    for (int i = 0; i < f->n_sections; i++) {
        buf_puts(o, "torsiond_fatigue_damage{section=\"");
        prom_label(o, f->s[i].name);
        buf_puts(o, "\"} ");
        prom_num(o, f->s[i].damage);
        buf_putc(o, '\n');
    }
    buf_puts(o, "# HELP torsiond_fatigue_damage_rate_per_hour Damage per hour of operation over "
                "the last minute (NaN before two evaluations).\n"
                "# TYPE torsiond_fatigue_damage_rate_per_hour gauge\n");
    for (int i = 0; i < f->n_sections; i++) {
        buf_puts(o, "torsiond_fatigue_damage_rate_per_hour{section=\"");
        prom_label(o, f->s[i].name);
        buf_puts(o, "\"} ");
        prom_num(o, f->s[i].rate_per_h);
        buf_putc(o, '\n');
    }
    free(f);
    cm_spectrum_info_t si;
    cm_spectrum(b->cm, CM_HOUSING, NULL, 0, &si);
    double freq[CM_MAX_TRACK], drift[CM_MAX_TRACK], base[CM_MAX_TRACK], shift[CM_MAX_TRACK];
    for (int k = 0; k < si.n_track; k++) {
        freq[k] = si.track[k].rc == 0 ? si.track[k].pk.freq_hz : NAN;
        drift[k] = si.track[k].drift_pct;
        base[k] = si.track[k].base_hz;
        shift[k] = si.track[k].shift_pct;
    }
    mode_family(o, "torsiond_mode_frequency_hz",
                "Frequency of a coupled mode tracked on the housing angle's density (NaN: not "
                "found).",
                freq, si.n_track);
    mode_family(o, "torsiond_mode_drift_pct",
                "(tracked - model) / model of a coupled mode on the housing angle, per cent (NaN: "
                "not found).",
                drift, si.n_track);
    mode_family(o, "torsiond_mode_baseline_hz",
                "The drive's own settled frequency of a coupled mode on the housing angle (NaN: "
                "not learned yet).",
                base, si.n_track);
    mode_family(o, "torsiond_mode_shift_pct",
                "(tracked - baseline) / baseline of a coupled mode on the housing angle, per cent "
                "(NaN: not found or no baseline).",
                shift, si.n_track);
}
