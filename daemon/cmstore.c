/* Condition monitoring's figures into the database and the damage bases of
 * a run (daemon/cmstore.h). */
#include "daemon/cmstore.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/err.h"

struct cmstore {
    cm_t *cm;
    writer_t *w;
    cmstore_base_t b;
    double store_s;
    double last_t;    /* frame time of the last evaluation stored (0: none) */
    cm_fatigue_t fig; /* about 5 kB: here, not on the thread's stack */
    writer_cm_row_t rows[PLANT_MAX_SECTIONS * 3 + CM_N_CHANNELS * CM_MAX_TRACK * 2];
};

void cmstore_series(char *out, const char *kind, const char *name, const char *field)
{
    char clean[PLANT_NAME_MAX];
    size_t i = 0;
    for (; name[i] && i < sizeof clean - 1; i++) {
        char c = name[i];
        bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                  c == '_' || c == '-';
        clean[i] = ok ? c : '_';
    }
    clean[i] = '\0';
    snprintf(out, STORE_CM_NAME_MAX, "%s.%s.%s", kind, clean, field);
}

static void utc(double t, char *out, size_t len)
{
    time_t s = (time_t)floor(t);
    struct tm tm;
    gmtime_r(&s, &tm);
    strftime(out, len, "%Y-%m-%dT%H:%M:%SZ", &tm);
}

int cmstore_base_load(const char *db_path, const plant_t *p, double since, double now,
                      const double *initial, cmstore_base_t *out, char *why, size_t why_len)
{
    memset(out, 0, sizeof *out);
    for (int i = 0; initial && i < p->n_sections; i++)
        out->initial[i] = initial[i];
    out->since = since;
    out->resumed_t = NAN;
    out->n_sections = p->n_sections;
    store_reader_t *r = store_reader_open(db_path, why, why_len);
    if (!r)
        return TD_EIO;
    /* the records' span: the first and the newest damage row of any section */
    double first = INFINITY, newest = -INFINITY;
    double latest[PLANT_MAX_SECTIONS];
    int err = 0;
    for (int i = 0; i < p->n_sections && !err; i++) {
        char name[STORE_CM_NAME_MAX];
        cmstore_series(name, "fatigue", p->sections[i].name, "damage");
        double t, v;
        latest[i] = 0;
        int rc = store_cm_latest(r, name, INFINITY, &t, &v);
        if (rc == 0) {
            latest[i] = isfinite(v) ? v : 0;
            newest = fmax(newest, t);
            if (store_cm_first(r, name, &t, &v) == 0)
                first = fmin(first, t);
        } else if (rc != TD_ENOTFOUND) {
            td_why(why, why_len, "fatigue: reading %s: %s", name, td_strerror(rc));
            err = rc;
        }
    }
    bool rows = isfinite(first);
    out->resumed_t = rows ? newest : NAN;
    char a[32], b[32];
    if (!err && isnan(since)) {
        out->counted_from = rows ? first : now;
    } else if (!err && rows && since <= first) {
        out->counted_from = first;
        if (since < first) {
            utc(since, a, sizeof a);
            utc(first, b, sizeof b);
            snprintf(out->note, sizeof out->note,
                     "fatigue_since %s is before the first record: counted from %s", a, b);
        }
    } else if (!err && rows && since <= newest) {
        double from = INFINITY;
        for (int i = 0; i < p->n_sections && !err; i++) {
            char name[STORE_CM_NAME_MAX];
            cmstore_series(name, "fatigue", p->sections[i].name, "damage");
            double t, v;
            int rc = store_cm_latest(r, name, since, &t, &v);
            if (rc == 0) {
                out->base[i] = isfinite(v) ? v : 0;
                from = fmin(from, t);
            } else if (rc != TD_ENOTFOUND) {
                td_why(why, why_len, "fatigue: reading %s: %s", name, td_strerror(rc));
                err = rc;
            }
        }
        out->counted_from = isfinite(from) ? from : since;
    } else if (!err) { /* after the records: nothing counted since the date yet */
        for (int i = 0; i < p->n_sections; i++)
            out->base[i] = latest[i];
        out->counted_from = since <= now ? since : now;
        if (since > now) {
            utc(since, a, sizeof a);
            utc(now, b, sizeof b);
            snprintf(out->note, sizeof out->note,
                     "fatigue_since %s is in the future: counted from the start of this run, %s", a,
                     b);
        }
    }
    for (int i = 0; i < p->n_sections; i++)
        out->offset[i] = rows ? latest[i] - out->base[i] : 0;
    store_reader_close(r);
    return err;
}

cmstore_t *cmstore_create(cm_t *cm, writer_t *w, const cmstore_base_t *b, double store_s)
{
    if (!cm || !w || !b || !(store_s >= 1))
        return NULL;
    cmstore_t *c = calloc(1, sizeof *c);
    if (!c)
        return NULL;
    c->cm = cm;
    c->w = w;
    c->b = *b;
    c->store_s = store_s;
    return c;
}

void cmstore_destroy(cmstore_t *c)
{
    free(c);
}

static void row(writer_cm_row_t *r, const char *series, const char *unit, double t, double v)
{
    snprintf(r->series, sizeof r->series, "%s", series);
    snprintf(r->unit, sizeof r->unit, "%s", unit);
    r->t = t;
    r->v = isfinite(v) ? v : NAN;
}

int cmstore_poll(cmstore_t *c)
{
    cm_fatigue(c->cm, &c->fig);
    double t = c->fig.t;
    if (!(t > 0) || t <= c->last_t)
        return 0;
    if (c->last_t > 0 && floor(t / c->store_s) <= floor(c->last_t / c->store_s))
        return 0;
    int n = 0;
    char name[STORE_CM_NAME_MAX];
    for (int i = 0; i < c->fig.n_sections && i < c->b.n_sections; i++) {
        const cm_section_t *s = &c->fig.s[i];
        cmstore_series(name, "fatigue", s->name, "damage");
        row(&c->rows[n++], name, "1", t, s->damage + c->b.base[i]);
        cmstore_series(name, "fatigue", s->name, "damage_closed");
        row(&c->rows[n++], name, "1", t, s->damage_closed + c->b.base[i]);
        cmstore_series(name, "fatigue", s->name, "damage_rate_per_h");
        row(&c->rows[n++], name, "1/h", t, s->rate_per_h);
    }
    for (int ch = 0; ch < CM_N_CHANNELS; ch++) {
        cm_spectrum_info_t si;
        cm_spectrum(c->cm, (cm_channel_t)ch, NULL, 0, &si);
        for (int k = 0; k < si.n_track; k++) {
            const cm_track_t *tr = &si.track[k];
            bool found = tr->rc == 0;
            char field[32];
            snprintf(field, sizeof field, "%d.freq_hz", k + 1);
            cmstore_series(name, "mode", cm_channel_names[ch], field);
            row(&c->rows[n++], name, "Hz", t, found ? tr->pk.freq_hz : NAN);
            snprintf(field, sizeof field, "%d.damping_ratio", k + 1);
            cmstore_series(name, "mode", cm_channel_names[ch], field);
            row(&c->rows[n++], name, "1", t, found ? tr->pk.damping_ratio : NAN);
        }
    }
    int rc = writer_cm(c->w, c->rows, n);
    c->last_t = t; /* a refused batch is not retried: the next period's figures follow */
    return rc < 0 ? rc : n;
}
