/* The alarms' part of the API backend (daemon/backend.h): GET
 * /api/v1/alarms and /api/v1/alarms/config, acknowledgement and shelving
 * (audited, committed before the answer), status.alarms, the /metrics
 * gauges and the event stream's alarm events, all from monitor/. */
#include "daemon/backend.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/buf.h"
#include "common/err.h"
#include "common/json.h"

static double wall_unix(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static bool is_torque(alarm_qty_t q)
{
    return !strcmp(alarm_qty_units[q], "Mn");
}

/* a time, or null for none (0) */
static void add_time(cJSON *o, const char *k, double t)
{
    if (t > 0)
        cJSON_AddNumberToObject(o, k, t);
    else
        cJSON_AddNullToObject(o, k);
}

/* a value (NaN: null; -0 written as 0) */
static void add_num(cJSON *o, const char *k, double v)
{
    if (isfinite(v))
        cJSON_AddNumberToObject(o, k, v == 0 ? 0 : v);
    else
        cJSON_AddNullToObject(o, k);
}

/* a value in its unit, and in N m beside it for torques */
static void add_val(cJSON *o, const char *k, const alarm_def_t *d, double v, double Mn)
{
    add_num(o, k, v);
    char kn[48];
    snprintf(kn, sizeof kn, "%s_Nm", k);
    if (is_torque(d->qty))
        add_num(o, kn, v * Mn);
}

static cJSON *alarm_obj(const alarm_t *a, double Mn)
{
    const alarm_def_t *d = &a->def;
    alarm_state_t st = alarm_state(a);
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "id", d->id);
    cJSON_AddStringToObject(o, "state", alarm_state_name(st));
    cJSON_AddBoolToObject(o, "active", st == ALARM_ACTIVE_UNACKED || st == ALARM_ACTIVE_ACKED);
    cJSON_AddBoolToObject(o, "unacknowledged",
                          st == ALARM_ACTIVE_UNACKED || st == ALARM_CLEARED_UNACKED);
    cJSON_AddStringToObject(o, "severity", alarm_sev_name(d->sev));
    cJSON_AddStringToObject(o, "quantity", alarm_qty_names[d->qty]);
    cJSON_AddStringToObject(o, "unit", alarm_qty_units[d->qty]);
    add_time(o, "since", a->since);
    add_val(o, "value", d, a->trip_value, Mn); /* the value that tripped it */
    add_val(o, "threshold", d, d->threshold, Mn);
    cJSON_AddStringToObject(o, "direction", alarm_dir_name(d->dir));
    add_val(o, "current", d, a->value, Mn);
    add_time(o, "current_t", a->value_t);
    add_time(o, "raised_t", a->raised_t);
    add_time(o, "cleared_t", a->cleared_t);
    add_time(o, "acked_t", a->acked_t);
    if (a->acked_by[0] && a->acked_t > 0)
        cJSON_AddStringToObject(o, "acked_by", a->acked_by);
    else
        cJSON_AddNullToObject(o, "acked_by");
    add_time(o, "shelved_until", a->shelved_until);
    if (st == ALARM_SHELVED)
        cJSON_AddStringToObject(o, "shelved_by", a->shelved_by);
    else
        cJSON_AddNullToObject(o, "shelved_by");
    cJSON_AddNumberToObject(o, "raises", (double)a->raises);
    return o;
}

static char *print(cJSON *o)
{
    char *s = cJSON_PrintUnformatted(o);
    cJSON_Delete(o);
    return s;
}

static char *alarms_json(void *ctx)
{
    backend_t *b = ctx;
    alarm_t al[MONITOR_MAX_ALARMS];
    int n = monitor_alarms(b->monitor, al, MONITOR_MAX_ALARMS);
    cJSON *o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "time", wall_unix());
    cJSON *arr = cJSON_AddArrayToObject(o, "alarms");
    int act = 0, un = 0;
    for (int i = 0; i < n && i < MONITOR_MAX_ALARMS; i++) {
        alarm_state_t st = alarm_state(&al[i]);
        act += st == ALARM_ACTIVE_UNACKED || st == ALARM_ACTIVE_ACKED;
        un += st == ALARM_ACTIVE_UNACKED || st == ALARM_CLEARED_UNACKED;
        cJSON_AddItemToArray(arr, alarm_obj(&al[i], b->Mn));
    }
    cJSON_AddNumberToObject(o, "active", act);
    cJSON_AddNumberToObject(o, "unacknowledged", un);
    return print(o);
}

static char *alarms_config_json(void *ctx)
{
    backend_t *b = ctx;
    alarm_t al[MONITOR_MAX_ALARMS];
    int n = monitor_alarms(b->monitor, al, MONITOR_MAX_ALARMS);
    cJSON *o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "Mn_Nm", b->Mn);
    cJSON_AddNumberToObject(o, "window_s", 1.0);
    cJSON *arr = cJSON_AddArrayToObject(o, "alarms");
    for (int i = 0; i < n && i < MONITOR_MAX_ALARMS; i++) {
        const alarm_def_t *d = &al[i].def;
        cJSON *a = cJSON_CreateObject();
        cJSON_AddStringToObject(a, "id", d->id);
        cJSON_AddStringToObject(a, "quantity", alarm_qty_names[d->qty]);
        cJSON_AddStringToObject(a, "description", alarm_qty_descriptions[d->qty]);
        cJSON_AddStringToObject(a, "unit", alarm_qty_units[d->qty]);
        cJSON_AddStringToObject(a, "severity", alarm_sev_name(d->sev));
        cJSON_AddStringToObject(a, "direction", alarm_dir_name(d->dir));
        add_num(a, "threshold", d->threshold);
        add_num(a, "deadband", d->deadband);
        if (is_torque(d->qty)) {
            add_num(a, "threshold_Mn", d->threshold);
            add_num(a, "threshold_Nm", d->threshold * b->Mn);
            add_num(a, "deadband_Nm", d->deadband * b->Mn);
        }
        add_num(a, "on_delay_s", d->on_delay_s);
        add_num(a, "off_delay_s", d->off_delay_s);
        cJSON_AddBoolToObject(a, "latched", d->latched);
        cJSON_AddItemToArray(arr, a);
    }
    return print(o);
}

static int __attribute__((format(printf, 3, 4))) fail(api_error_t *err, int rc, const char *fmt,
                                                      ...)
{
    va_list ap;
    va_start(ap, fmt);
    err->rc = rc;
    vsnprintf(err->message, sizeof err->message, fmt, ap);
    va_end(ap);
    return rc;
}

typedef enum { OP_ACK, OP_SHELVE } op_t;

/* An acknowledgement or a shelving: checked, its audit row committed
 * durably, then applied; the answer is the alarm after it. Serialised with
 * the setpoint changes (sp_mu): one recorded change at a time. */
static int alarm_change(backend_t *b, const char *id, op_t op, double duration_s,
                        const api_client_t *who, char **doc, api_error_t *err)
{
    alarm_t a;
    int rc;
    if (monitor_alarm(b->monitor, id, &a))
        return fail(err, TD_ENOTFOUND, "alarms.%.40s: no such alarm (see GET /api/v1/alarms)", id);
    pthread_mutex_lock(&b->sp_mu);
    monitor_alarm(b->monitor, id, &a);
    const char *before = alarm_state_name(alarm_state(&a));
    if (op == OP_ACK && !alarm_ackable(&a)) {
        rc = fail(err, TD_ECONFLICT, "alarms.%.40s: nothing to acknowledge (state %s)", id, before);
        goto out;
    }
    char field[64], oldv[48], newv[64];
    snprintf(field, sizeof field, "alarm.%s", id);
    snprintf(oldv, sizeof oldv, "\"%s\"", before);
    if (op == OP_ACK)
        snprintf(newv, sizeof newv, "\"%s\"",
                 alarm_state(&a) == ALARM_ACTIVE_UNACKED ? "active_acked" : "normal");
    else
        snprintf(newv, sizeof newv, "\"shelved for %.0f s\"", duration_s);
    writer_audit_t row = {who->address, who->token_id[0] ? who->token_id : NULL, field, oldv,
                          newv};
    double t = wall_unix();
    int wrc = writer_commit_sync(b->writer, t, &row, 1, NULL, 0, BACKEND_SYNC_TIMEOUT_S);
    /* on the alarm's own clock, which runs ahead of the wall clock faster than real time */
    if (a.value_t > t)
        t = a.value_t;
    if (wrc) {
        rc = backend_storage_refused(b, wrc, err);
        goto out;
    }
    rc = op == OP_ACK ? monitor_ack(b->monitor, id, t, who->token_id)
                      : monitor_shelve(b->monitor, id, t, duration_s, who->token_id);
    if (rc == TD_ECONFLICT) { /* it changed between the check and now (a clear) */
        fail(err, rc, "alarms.%.40s: nothing to acknowledge any more (it returned to normal "
             "meanwhile)", id);
        goto out;
    }
    if (rc) {
        fail(err, rc, "alarms.%.40s: %s", id, td_strerror(rc));
        goto out;
    }
    monitor_alarm(b->monitor, id, &a);
    if (!(*doc = print(alarm_obj(&a, b->Mn))))
        rc = fail(err, TD_ENOMEM, "alarms.%.40s: out of memory (the change is made)", id);
out:
    pthread_mutex_unlock(&b->sp_mu);
    return rc;
}

static int ack_cb(void *ctx, const char *id, const api_client_t *who, char **doc,
                     api_error_t *err)
{
    return alarm_change(ctx, id, OP_ACK, 0, who, doc, err);
}

static int shelve_cb(void *ctx, const char *id, const char *body, const api_client_t *who,
                        char **doc, api_error_t *err)
{
    size_t len = body ? strlen(body) : 0;
    char jw[200];
    cJSON *root = len ? json_parse_strict(body, len, jw, sizeof jw) : NULL;
    if (!root) {
        err->rc = TD_EPARSE;
        if (len)
            json_why_prefix(err->message, sizeof err->message, "shelve", jw);
        else
            snprintf(err->message, sizeof err->message,
                     "shelve: body must be a JSON object {\"duration_s\": N}");
        return TD_EPARSE;
    }
    int rc = 0;
    double dur = NAN;
    if (!cJSON_IsObject(root))
        rc = fail(err, TD_EINVAL, "shelve: body must be a JSON object {\"duration_s\": N}");
    for (const cJSON *it = root->child; !rc && it; it = it->next) {
        if (strcmp(it->string, "duration_s"))
            rc = fail(err, TD_EINVAL, "shelve.%.40s: unknown field", it->string);
        else if (!cJSON_IsNumber(it) || !(it->valuedouble > 0 &&
                                          it->valuedouble <= ALARM_SHELVE_MAX_S))
            rc = fail(err, TD_EINVAL, "shelve.duration_s: must be a number in (0, 86400]");
        else
            dur = it->valuedouble;
    }
    if (!rc && isnan(dur))
        rc = fail(err, TD_EINVAL, "shelve.duration_s: required");
    cJSON_Delete(root);
    return rc ? rc : alarm_change(ctx, id, OP_SHELVE, dur, who, doc, err);
}

static void sse_event(buf_t *o, const monitor_alarm_event_t *e)
{
    buf_printf(o, "event: alarm\ndata: {\"seq\":%lu,\"t\":", e->seq);
    buf_json_num(o, e->t, 17);
    buf_puts(o, ",\"kind\":");
    buf_json_str(o, e->kind);
    buf_puts(o, ",\"id\":");
    buf_json_str(o, e->id);
    buf_puts(o, ",\"state\":");
    buf_json_str(o, alarm_state_name(e->state));
    buf_puts(o, ",\"severity\":");
    buf_json_str(o, alarm_sev_name(e->sev));
    buf_puts(o, ",\"value\":");
    buf_json_num(o, e->value, 7);
    buf_puts(o, ",\"threshold\":");
    buf_json_num(o, e->threshold, 7);
    buf_puts(o, ",\"who\":");
    buf_json_str(o, e->who[0] ? e->who : NULL);
    buf_puts(o, ",\"message\":");
    buf_json_str(o, e->message);
    buf_puts(o, "}\n\n");
}

static char *alarm_events_sse(void *ctx, unsigned long *after)
{
    backend_t *b = ctx;
    monitor_alarm_event_t ev[16];
    buf_t o = BUF_INIT;
    buf_puts(&o, "");
    for (int round = 0; round < MONITOR_EVENTS / 16; round++) {
        unsigned long newest;
        size_t n = monitor_events_since(b->monitor, *after, ev, 16, &newest);
        for (size_t i = 0; i < n; i++)
            sse_event(&o, &ev[i]);
        *after = n ? ev[n - 1].seq : newest;
        if (n < 16)
            break;
    }
    return buf_finish(&o, NULL);
}

void backend_alarms_status(backend_t *b, cJSON *o)
{
    alarm_t al[MONITOR_MAX_ALARMS];
    int n = monitor_alarms(b->monitor, al, MONITOR_MAX_ALARMS);
    cJSON *act = cJSON_AddArrayToObject(o, "alarms");
    cJSON *un = cJSON_AddArrayToObject(o, "alarms_unacknowledged");
    for (int i = 0; i < n && i < MONITOR_MAX_ALARMS; i++) {
        alarm_state_t st = alarm_state(&al[i]);
        if (st == ALARM_ACTIVE_UNACKED || st == ALARM_ACTIVE_ACKED)
            cJSON_AddItemToArray(act, cJSON_CreateString(al[i].def.id));
        if (st == ALARM_ACTIVE_UNACKED || st == ALARM_CLEARED_UNACKED)
            cJSON_AddItemToArray(un, cJSON_CreateString(al[i].def.id));
    }
}

void backend_alarms_metrics(backend_t *b, buf_t *o)
{
    alarm_t al[MONITOR_MAX_ALARMS];
    int n = monitor_alarms(b->monitor, al, MONITOR_MAX_ALARMS);
    if (n > MONITOR_MAX_ALARMS)
        n = MONITOR_MAX_ALARMS;
    static const char *const names[4] = {"active", "unacknowledged", "shelved", "raises_total"};
    static const char *const help[4] = {
        "1 while the alarm is raised (active_unacked or active_acked).",
        "1 while the alarm waits for an acknowledgement (active_unacked or cleared_unacked).",
        "1 while the alarm is shelved.", "Times the alarm was raised since start."};
    for (int k = 0; k < 4; k++) {
        buf_printf(o, "# HELP torsiond_alarm_%s %s\n# TYPE torsiond_alarm_%s %s\n", names[k],
                   help[k], names[k], k == 3 ? "counter" : "gauge");
        for (int i = 0; i < n; i++) {
            alarm_state_t st = alarm_state(&al[i]);
            double v = k == 0   ? (st == ALARM_ACTIVE_UNACKED || st == ALARM_ACTIVE_ACKED)
                       : k == 1 ? (st == ALARM_ACTIVE_UNACKED || st == ALARM_CLEARED_UNACKED)
                       : k == 2 ? st == ALARM_SHELVED
                                : (double)al[i].raises;
            buf_printf(o, "torsiond_alarm_%s{alarm=\"%s\",severity=\"%s\"} %.0f\n", names[k],
                       al[i].def.id, alarm_sev_name(al[i].def.sev), v);
        }
    }
}

void backend_bind_alarms(backend_t *b, api_backend_t *be)
{
    (void)b;
    be->alarms_json = alarms_json;
    be->alarms_config_json = alarms_config_json;
    be->alarm_ack = ack_cb;
    be->alarm_shelve = shelve_cb;
    be->alarm_events_sse = alarm_events_sse;
}
