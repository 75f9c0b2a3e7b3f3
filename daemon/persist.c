/* What the daemon keeps in its database across restarts (daemon/persist.h). */
#include "daemon/persist.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/err.h"
#include "common/json.h"
#include "daemon/backend.h"
#include "daemon/writer.h"

static const char *load_kind_name(load_kind_t k)
{
    return k == LOAD_STOCHASTIC ? "stochastic" : "square";
}

static cJSON *setpoints_obj(const setpoints_t *sp)
{
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "damping_mode", ctl_mode_name(sp->mode));
    cJSON_AddNumberToObject(o, "damping_Nspm", sp->damping_Nspm);
    cJSON_AddNumberToObject(o, "epsilon", sp->epsilon);
    cJSON_AddNumberToObject(o, "c_base_Nspm", sp->c_base_Nspm);
    cJSON_AddNumberToObject(o, "smoothing_s", sp->smoothing_s);
    cJSON *l = cJSON_AddObjectToObject(o, "load");
    cJSON_AddNumberToObject(l, "k", sp->k);
    cJSON_AddNumberToObject(l, "a", sp->a);
    cJSON_AddStringToObject(l, "kind", load_kind_name(sp->load_kind));
    cJSON_AddNumberToObject(l, "seed", (double)sp->seed);
    cJSON_AddNumberToObject(o, "speed_factor", sp->speed_factor);
    json_tidy_numbers(o); /* the file and the audit rows hold neither -0 nor subnormals */
    return o;
}

char *persist_setpoints_text(const setpoints_t *sp)
{
    cJSON *o = setpoints_obj(sp);
    char *s = o ? cJSON_PrintUnformatted(o) : NULL;
    cJSON_Delete(o);
    return s;
}

int persist_diff(const setpoints_t *a, const setpoints_t *b, persist_change_t *out)
{
    cJSON *x = setpoints_obj(a), *y = setpoints_obj(b);
    int n = 0, err = x && y ? 0 : TD_ENOMEM;
    for (cJSON *p = x ? x->child : NULL, *q = y ? y->child : NULL; !err && p && q;
         p = p->next, q = q->next) {
        char *ps = cJSON_PrintUnformatted(p), *qs = cJSON_PrintUnformatted(q);
        if (!ps || !qs)
            err = TD_ENOMEM;
        else if (strcmp(ps, qs) && n < PERSIST_CHANGES) {
            snprintf(out[n].field, sizeof out[n].field, "%s", p->string);
            snprintf(out[n].old_v, sizeof out[n].old_v, "%s", ps);
            snprintf(out[n].new_v, sizeof out[n].new_v, "%s", qs);
            n++;
        }
        free(ps);
        free(qs);
    }
    cJSON_Delete(x);
    cJSON_Delete(y);
    return err ? err : n;
}

void persist_etag(const persist_t *p, uint64_t version, char *out, size_t len)
{
    snprintf(out, len, "\"sp-%.8s-%llu\"", p->db_id, (unsigned long long)version);
}

static const char *kind_name(persist_time_t k)
{
    return k == PERSIST_TIME_SIMULATED ? "simulated" : "wall";
}

int persist_check_speed(const persist_t *p, double speed_factor, char *why, size_t why_len)
{
    if (p->time_base == PERSIST_TIME_WALL && speed_factor > 1) {
        td_why(why, why_len,
               "setpoints.speed_factor: this database holds wall-clock time (real-time runs), got "
               "%g; a run faster than real time would stamp frames ahead of the wall clock: start "
               "it on a database of its own (torsiond --speed %g --db OTHER)",
               speed_factor, speed_factor);
        return TD_ECONFLICT;
    }
    if (p->time_base == PERSIST_TIME_SIMULATED && speed_factor <= 1) {
        td_why(why, why_len,
               "setpoints.speed_factor: this database holds simulated time (written faster than "
               "real time), got %g; at speed <= 1 frames are stamped with the wall clock: start "
               "a real-time run on a database of its own",
               speed_factor);
        return TD_ECONFLICT;
    }
    return 0;
}

/* "2024-06-10T12:00:00Z" */
static void iso_utc(double t, char *out, size_t len)
{
    time_t s = (time_t)floor(t);
    struct tm tm;
    if (!isfinite(t) || !gmtime_r(&s, &tm))
        snprintf(out, len, "none");
    else
        strftime(out, len, "%Y-%m-%dT%H:%M:%SZ", &tm);
}

/* The time base and whether this run may use the file (see persist_load),
 * from the file's time_base value as store_get_value gives it (rc, tb) and
 * p->newest. Shared by persist_load and persist_check_probe. */
static int decide_time(persist_t *p, int rc, const char *tb, const char *db_path, double speed,
                       double now, char *why, size_t why_len)
{
    if (rc && rc != TD_ENOTFOUND && rc != TD_ETOOBIG) {
        td_why(why, why_len, "%s: meta time_base: %s", db_path, td_strerror(rc));
        return rc;
    }
    bool ahead = p->newest > now + PERSIST_AHEAD_S;
    if (rc == 0 && (!strcmp(tb, "wall") || !strcmp(tb, "simulated"))) {
        p->time_base = strcmp(tb, "wall") ? PERSIST_TIME_SIMULATED : PERSIST_TIME_WALL;
        p->time_base_known = true;
    } else if (ahead) /* not said (a new file, an older build's): the samples tell */
        p->time_base = PERSIST_TIME_SIMULATED;
    else if (isfinite(p->newest))
        p->time_base = PERSIST_TIME_WALL;
    else
        p->time_base = speed > 1 ? PERSIST_TIME_SIMULATED : PERSIST_TIME_WALL;
    char newest[40];
    iso_utc(p->newest, newest, sizeof newest);
    if (speed <= 1 && p->time_base == PERSIST_TIME_SIMULATED) {
        char lead[160] = "";
        if (ahead)
            snprintf(lead, sizeof lead,
                     "; its newest sample (%s) is %.0f s ahead of the wall clock", newest,
                     p->newest - now);
        td_why(why, why_len,
               "database %s holds simulated time (it was written faster than real time)%s. At "
               "speed %g frames are stamped with the wall clock: give a real-time run a database "
               "of its own (--db), or continue the simulation at a speed above 1",
               db_path, lead, speed);
        return TD_ECONFLICT;
    }
    if (speed <= 1 && ahead) {
        td_why(why, why_len,
               "database %s: its newest sample (%s) is %.0f s ahead of the wall clock. At speed %g "
               "frames are stamped with the wall clock, after the newest sample: check the "
               "system clock, or start with another --db",
               db_path, newest, p->newest - now, speed);
        return TD_ECONFLICT;
    }
    if (speed > 1 && p->time_base == PERSIST_TIME_WALL) {
        td_why(why, why_len,
               "database %s holds wall-clock time (real-time runs; newest sample %s). A run at "
               "speed %g stamps frames ahead of the wall clock and would leave the file ahead of "
               "it for every later real-time run: give it a database of its own (--db)",
               db_path, newest, speed);
        return TD_ECONFLICT;
    }
    p->epoch_min = isfinite(p->newest) ? p->newest : 0;
    return 0;
}

int persist_load(persist_t *p, store_t *st, const char *db_path, const setpoints_t *config,
                 double now, char *why, size_t why_len)
{
    memset(p, 0, sizeof *p);
    p->config = p->sp = *config;
    snprintf(p->db_id, sizeof p->db_id, "%s", store_id(st));
    p->newest = store_last_t(st);
    char tb[32];
    int rc = store_get_value(st, PERSIST_TIME_BASE_KEY, tb, sizeof tb);
    rc = decide_time(p, rc, tb, db_path, config->speed_factor, now, why, why_len);
    if (rc)
        return rc;
    char *text = malloc(WRITER_VALUE_MAX);
    if (!text) {
        td_why(why, why_len, "out of memory");
        return TD_ENOMEM;
    }
    char ver[32];
    rc = store_get_value(st, "setpoints_version", ver, sizeof ver);
    if (rc == 0)
        p->version = strtoull(ver, NULL, 10);
    rc = store_get_value(st, "setpoints", text, WRITER_VALUE_MAX);
    if (rc == 0) {
        setpoints_t s = *config;
        char perr[200];
        if (backend_parse_setpoints(text, &s, perr, sizeof perr) == 0) {
            p->stored = s;
            p->has_stored = true;
            s.speed_factor = config->speed_factor; /* how this run is started */
            p->sp = s;
            p->restored = true;
        } else
            snprintf(p->note, sizeof p->note,
                     "the stored setpoints cannot be read (%s): starting from the configuration's",
                     perr);
        rc = 0;
    } else if (rc == TD_ENOTFOUND || rc == TD_ETOOBIG) {
        if (rc == TD_ETOOBIG)
            snprintf(p->note, sizeof p->note,
                     "the stored setpoints are too long to be read: starting from the "
                     "configuration's");
        rc = 0;
    } else
        td_why(why, why_len, "%s: meta setpoints: %s", db_path, td_strerror(rc));
    free(text);
    return rc;
}

int persist_check_probe(const store_probe_t *probe, const char *db_path, double speed_factor,
                        double now, char *why, size_t why_len)
{
    persist_t p;
    memset(&p, 0, sizeof p);
    p.newest = probe->newest;
    return decide_time(&p, probe->value_rc, probe->value, db_path, speed_factor, now, why,
                       why_len);
}

void persist_use_config(persist_t *p, const char *why_engine)
{
    p->sp = p->config;
    p->restored = false;
    snprintf(p->note, sizeof p->note,
             "the stored setpoints do not fit this plant (%s): starting from the configuration's",
             why_engine ? why_engine : "refused");
}

int persist_save(persist_t *p, store_t *st, char *why, size_t why_len)
{
    persist_change_t ch[PERSIST_CHANGES];
    int n = 0;
    bool write_set = !p->has_stored;
    if (p->has_stored) {
        n = persist_diff(&p->stored, &p->sp, ch);
        if (n < 0) {
            td_why(why, why_len, "setpoints: out of memory");
            return n;
        }
        write_set = n > 0;
    }
    if (!write_set && p->time_base_known)
        return 0;
    double t = 0;
    {
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        t = ts.tv_sec + 1e-9 * ts.tv_nsec;
    }
    int rc = 0;
    for (int i = 0; i < n && !rc; i++)
        rc = store_audit(st, t, "torsiond", NULL, ch[i].field, ch[i].old_v, ch[i].new_v);
    char *text = write_set ? persist_setpoints_text(&p->sp) : NULL;
    if (write_set && !text)
        rc = rc ? rc : TD_ENOMEM;
    char ver[32];
    snprintf(ver, sizeof ver, "%llu", (unsigned long long)(p->version + 1));
    if (!rc && write_set)
        rc = store_put_value(st, "setpoints", text);
    if (!rc && write_set)
        rc = store_put_value(st, "setpoints_version", ver);
    if (!rc && !p->time_base_known)
        rc = store_put_value(st, PERSIST_TIME_BASE_KEY, kind_name(p->time_base));
    if (!rc)
        rc = store_commit_durable(st);
    free(text);
    if (rc) {
        td_why(why, why_len, "recording the setpoints: %s",
               store_errmsg(st)[0] ? store_errmsg(st) : td_strerror(rc));
        return rc;
    }
    if (write_set) {
        p->version++;
        p->stored = p->sp;
        p->has_stored = true;
    }
    p->time_base_known = true;
    return 0;
}
