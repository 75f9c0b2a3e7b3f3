/* API backend of torsiond: JSON views of the engine and the store. */
#include "daemon/backend.h"

#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/buf.h"
#include "common/err.h"
#include "common/frame.h"
#include "common/json.h"
#include "common/log.h"
#include "model/hybrid.h"
#include "storage/store.h"

static double wall_unix(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static char *print(cJSON *o)
{
    json_tidy_numbers(o); /* no "-0", no subnormals */
    char *s = cJSON_PrintUnformatted(o);
    cJSON_Delete(o);
    return s;
}

static int want_number(const cJSON *it, const char *path, double *out, char *why, size_t wl)
{
    if (!cJSON_IsNumber(it) || !isfinite(it->valuedouble)) {
        td_why(why, wl, "%s: must be a number", path);
        return TD_EINVAL;
    }
    *out = it->valuedouble;
    return 0;
}

/* A request body through the strict parser (common/json.h): the tree of a
 * JSON object, or NULL with "<name>...: what and where" in why and
 * TD_EPARSE (TD_ENOMEM) in *rc. */
static cJSON *parse_body(const char *json, const char *name, int *rc, char *why, size_t why_len)
{
    size_t len = json ? strlen(json) : 0;
    *rc = TD_EPARSE;
    if (len == 0) {
        td_why(why, why_len, "%s: body must be a JSON object, got an empty body", name);
        return NULL;
    }
    char jw[256];
    cJSON *root = json_parse_strict(json, len, jw, sizeof jw);
    if (!root) {
        if (strcmp(jw, "out of memory") == 0)
            *rc = TD_ENOMEM;
        json_why_prefix(why, why_len, name, jw);
        return NULL;
    }
    if (!cJSON_IsObject(root)) {
        cJSON_Delete(root);
        td_why(why, why_len, "%s: body must be a JSON object", name);
        return NULL;
    }
    *rc = 0;
    return root;
}

/* The load object (k, a, kind, seed) over *sp; path names it in messages. */
static int parse_load(const cJSON *it, const char *path, setpoints_t *sp, char *why, size_t why_len)
{
    if (!cJSON_IsObject(it)) {
        td_why(why, why_len, "%s: must be an object", path);
        return TD_EINVAL;
    }
    int rc = 0;
    for (const cJSON *l = it->child; l && !rc; l = l->next) {
        char lp[128];
        snprintf(lp, sizeof lp, "%s.%s", path, l->string);
        double seed;
        if (!strcmp(l->string, "k"))
            rc = want_number(l, lp, &sp->k, why, why_len);
        else if (!strcmp(l->string, "a"))
            rc = want_number(l, lp, &sp->a, why, why_len);
        else if (!strcmp(l->string, "kind")) {
            if (cJSON_IsString(l) && !strcmp(l->valuestring, "square"))
                sp->load_kind = LOAD_SQUARE;
            else if (cJSON_IsString(l) && !strcmp(l->valuestring, "stochastic"))
                sp->load_kind = LOAD_STOCHASTIC;
            else {
                td_why(why, why_len, "%s: must be square or stochastic", lp);
                rc = TD_EINVAL;
            }
        } else if (!strcmp(l->string, "seed")) {
            rc = want_number(l, lp, &seed, why, why_len);
            if (!rc && (seed < 0 || seed > 9007199254740992.0 || floor(seed) != seed)) {
                td_why(why, why_len, "%s: must be a whole number >= 0", lp);
                rc = TD_EINVAL;
            }
            if (!rc)
                sp->seed = (uint64_t)seed;
        } else {
            td_why(why, why_len, "%s: unknown field", lp);
            rc = TD_EINVAL;
        }
    }
    return rc;
}

int backend_parse_setpoints(const char *json, setpoints_t *sp, char *why, size_t why_len)
{
    int rc;
    cJSON *root = parse_body(json, "setpoints", &rc, why, why_len);
    if (!root)
        return rc;
    for (const cJSON *it = root->child; it && !rc; it = it->next) {
        const char *k = it->string;
        char path[96];
        snprintf(path, sizeof path, "setpoints.%s", k);
        if (!strcmp(k, "damping_mode")) {
            if (!cJSON_IsString(it) || ctl_mode_parse(it->valuestring, &sp->mode)) {
                td_why(why, why_len, "%s: must be off, constant or semi-active", path);
                rc = TD_EINVAL;
            }
        } else if (!strcmp(k, "damping_Nspm")) {
            rc = want_number(it, path, &sp->damping_Nspm, why, why_len);
        } else if (!strcmp(k, "epsilon")) {
            rc = want_number(it, path, &sp->epsilon, why, why_len);
        } else if (!strcmp(k, "c_base_Nspm")) {
            rc = want_number(it, path, &sp->c_base_Nspm, why, why_len);
        } else if (!strcmp(k, "smoothing_s")) {
            rc = want_number(it, path, &sp->smoothing_s, why, why_len);
        } else if (!strcmp(k, "speed_factor")) {
            rc = want_number(it, path, &sp->speed_factor, why, why_len);
        } else if (!strcmp(k, "load")) {
            rc = parse_load(it, path, sp, why, why_len);
        } else {
            td_why(why, why_len, "%s: unknown field", path);
            rc = TD_EINVAL;
        }
    }
    cJSON_Delete(root);
    return rc;
}

int backend_parse_scenario(const char *json, setpoints_t *sp, bool *startup, bool *load, char *why,
                           size_t why_len)
{
    *startup = *load = false;
    int rc;
    cJSON *root = parse_body(json, "scenario", &rc, why, why_len);
    if (!root)
        return rc;
    const cJSON *action = NULL, *ld = NULL;
    for (const cJSON *it = root->child; it && !rc; it = it->next) {
        if (!strcmp(it->string, "action"))
            action = it;
        else if (!strcmp(it->string, "load"))
            ld = it;
        else {
            td_why(why, why_len, "scenario.%s: unknown field", it->string);
            rc = TD_EINVAL;
        }
    }
    if (!rc && action && (!cJSON_IsString(action) || strcmp(action->valuestring, "startup"))) {
        td_why(why, why_len, "scenario.action: must be \"startup\"");
        rc = TD_EINVAL;
    }
    if (!rc && !action && !ld) {
        td_why(why, why_len, "scenario: give \"action\": \"startup\" and/or \"load\"");
        rc = TD_EINVAL;
    }
    if (!rc && ld)
        rc = parse_load(ld, "scenario.load", sp, why, why_len);
    if (!rc) {
        *startup = action != NULL;
        *load = ld != NULL;
    }
    cJSON_Delete(root);
    return rc;
}

/* Fills the refusal and returns its code (the API maps it to HTTP). */
static int fill_err(api_error_t *err, int rc, const char *msg)
{
    err->rc = rc;
    snprintf(err->message, sizeof err->message, "%s", msg);
    return rc;
}

/* ---- callbacks ---- */

/* The live charts' envelope (monitor_envelope_since): the newest closed
 * 100 ms buckets of the charted channels, 5 at speed 1 (a tick of the 10 Hz
 * stream spans one; a client that misses up to 4 ticks loses no bucket, and
 * skips the t0 it has) and 5 per tick's worth faster than real time (a tick
 * spans speed_factor of them), at most STATUS_ENVELOPE_MAX. Built as text
 * with the buffer's JSON numbers (non-finite -> null, no -0) and attached
 * raw: about 0.12 KB a bucket. */
#define STATUS_ENVELOPE_MIN 5
#define STATUS_ENVELOPE_MAX 20
static void add_envelope(backend_t *b, cJSON *o, double speed_factor)
{
    static const int chans[] = {FRAME_CH_shaft_in_torque_Nm, FRAME_CH_shaft_out_torque_Nm,
                                FRAME_CH_motor_speed_rpm, FRAME_CH_tool_speed_rpm};
    static const char *const stat[] = {"min", "max", "mean"};
    envelope_bucket_t e[STATUS_ENVELOPE_MAX];
    double want = STATUS_ENVELOPE_MIN * (speed_factor > 1 ? ceil(speed_factor) : 1);
    size_t n = monitor_envelope_since(b->monitor, -INFINITY, e,
                                      want < STATUS_ENVELOPE_MAX ? (size_t)want
                                                                 : STATUS_ENVELOPE_MAX);
    buf_t t;
    buf_init(&t, 16384);
    buf_puts(&t, "{\"bucket_s\":");
    buf_json_num(&t, MONITOR_ENVELOPE_BUCKET_S, 6);
    buf_puts(&t, ",\"t0\":[");
    for (size_t k = 0; k < n; k++) {
        if (k)
            buf_putc(&t, ',');
        buf_json_num(&t, e[k].t0, 15); /* to the 0.1 ms at Unix times of today */
    }
    buf_puts(&t, "],\"channels\":{");
    for (size_t c = 0; c < sizeof chans / sizeof chans[0]; c++) {
        buf_printf(&t, "%s\"%s\":{", c ? "," : "", frame_channel_names[chans[c]]);
        for (int s = 0; s < 3; s++) {
            buf_printf(&t, "%s\"%s\":[", s ? "," : "", stat[s]);
            for (size_t k = 0; k < n; k++) {
                const double *v = s == 0 ? e[k].min : s == 1 ? e[k].max : e[k].mean;
                if (k)
                    buf_putc(&t, ',');
                buf_json_num(&t, v[chans[c]], 7);
            }
            buf_putc(&t, ']');
        }
        buf_putc(&t, '}');
    }
    buf_puts(&t, "}}");
    char *text = buf_finish(&t, NULL);
    if (text) /* else (out of memory) the document goes without it */
        cJSON_AddItemToObject(o, "envelope", cJSON_CreateRaw(text));
    free(text);
}

static char *build_status(backend_t *b);

/* The status document, rebuilt at most every 5 ms: the API may be asked for
 * it tens of thousands of times a second, the engine changes it once a
 * period. */
static char *status_json(void *ctx)
{
    backend_t *b = ctx;
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    double now = ts.tv_sec + 1e-9 * ts.tv_nsec;
    pthread_mutex_lock(&b->status_mu);
    if (!b->status_cache || now - b->status_at > 5e-3) {
        char *fresh = build_status(b);
        if (fresh) {
            free(b->status_cache);
            b->status_cache = fresh;
            b->status_at = now;
        }
    }
    char *out = b->status_cache ? strdup(b->status_cache) : NULL;
    pthread_mutex_unlock(&b->status_mu);
    return out;
}

/* status.command: the command of the latest period (also on the event stream) */
static void add_command(cJSON *o, const engine_snapshot_t *s)
{
    cJSON *c = cJSON_AddObjectToObject(o, "command");
    cJSON_AddNumberToObject(c, "seq", (double)s->command.seq);
    cJSON_AddNumberToObject(c, "t", s->command.t);
    cJSON_AddNumberToObject(c, "damping_Nspm", s->command.damping_Nspm);
    cJSON_AddBoolToObject(c, "fallback", s->command.fallback);
    cJSON_AddNumberToObject(c, "sample_t", s->command.sample_t); /* NaN: null */
    cJSON_AddNumberToObject(c, "ctl_t", s->command.ctl_t);
}

/* status.rig: the measurements' way in and the command's way out */
static void add_rig(backend_t *b, cJSON *o, const engine_snapshot_t *s)
{
    rig_stats_t rs;
    rig_stats(b->rig, &rs);
    cJSON *r = cJSON_AddObjectToObject(o, "rig");
    cJSON_AddNumberToObject(r, "housing_age_s", s->housing_age_s); /* none: null */
    cJSON_AddBoolToObject(r, "stale", s->meas_stale);
    cJSON_AddNumberToObject(r, "newest_t", rs.newest_t);
    cJSON *in = cJSON_AddObjectToObject(r, "ingest");
    cJSON_AddNumberToObject(in, "batches", (double)rs.batches);
    cJSON_AddNumberToObject(in, "samples", (double)rs.samples);
    cJSON_AddNumberToObject(in, "stored", (double)rs.stored);
    cJSON_AddNumberToObject(in, "duplicates", (double)rs.duplicates);
    cJSON_AddNumberToObject(in, "out_of_order", (double)rs.out_of_order);
    cJSON_AddNumberToObject(in, "late", (double)rs.late);
    cJSON_AddNumberToObject(in, "ignored", (double)rs.ignored);
    cJSON_AddNumberToObject(in, "unknown", (double)rs.unknown);
    cJSON_AddNumberToObject(in, "refused_samples", (double)rs.refused_samples);
    cJSON_AddNumberToObject(in, "dropped", (double)rs.dropped);
    cJSON_AddNumberToObject(in, "dropped_samples", (double)rs.dropped_samples);
    cJSON *ref = cJSON_AddObjectToObject(in, "refused");
    for (int i = 0; i < RIG_N_REFUSALS; i++)
        cJSON_AddNumberToObject(ref, rig_refusal_names[i], (double)rs.refused[i]);
    cJSON *un = cJSON_AddArrayToObject(r, "unknown_channels");
    for (int i = 0; i < rs.n_listed; i++)
        cJSON_AddItemToArray(un, cJSON_CreateString(rs.unknown_names[i]));
    cJSON_AddNumberToObject(r, "unknown_channels_total", rs.n_unknown_names);
    if (b->udp) {
        udp_stats_t us;
        udp_stats(b->udp, &us);
        cJSON *u = cJSON_AddObjectToObject(r, "udp");
        cJSON_AddNumberToObject(u, "datagrams", (double)us.datagrams);
        cJSON_AddNumberToObject(u, "accepted", (double)us.accepted);
        cJSON_AddNumberToObject(u, "bad", (double)us.bad);
        cJSON_AddNumberToObject(u, "dropped", (double)us.dropped);
        cJSON_AddNumberToObject(u, "samples", (double)us.samples);
        cJSON_AddStringToObject(u, "last_error", us.last_error);
    } else {
        cJSON_AddNullToObject(r, "udp");
    }
    cmdout_stats_t cs = {0};
    if (b->cmdout) /* also runs, with no target, for MQTT's command topic alone */
        cmdout_stats(b->cmdout, &cs);
    if (cs.target[0]) {
        cJSON *c = cJSON_AddObjectToObject(r, "command_out");
        cJSON_AddStringToObject(c, "target", cs.target);
        cJSON_AddNumberToObject(c, "sent", (double)cs.sent);
        cJSON_AddNumberToObject(c, "errors", (double)cs.errors);
        cJSON_AddNumberToObject(c, "skipped", (double)cs.skipped);
        cJSON_AddStringToObject(c, "last_error", cs.last_error);
    } else {
        cJSON_AddNullToObject(r, "command_out");
    }
}

/* status.mqtt: the MQTT client's state and counters (null when MQTT is off) */
static void add_mqtt(backend_t *b, cJSON *o)
{
    if (!b->mqtt) {
        cJSON_AddNullToObject(o, "mqtt");
        return;
    }
    mqtt_stats_t m;
    char broker[300];
    mqttd_stats(b->mqtt, &m, broker, sizeof broker);
    cJSON *q = cJSON_AddObjectToObject(o, "mqtt");
    cJSON_AddStringToObject(q, "broker", broker);
    cJSON_AddStringToObject(q, "state", mqtt_state_name(m.state));
    cJSON_AddNumberToObject(q, "since", m.since);
    if (m.down_since > 0)
        cJSON_AddNumberToObject(q, "down_since", m.down_since);
    else
        cJSON_AddNullToObject(q, "down_since");
    cJSON_AddNumberToObject(q, "retry_in_s", m.retry_in_s);
    cJSON_AddBoolToObject(q, "subscribed", m.subscribed);
    if (m.last_error[0]) {
        cJSON_AddStringToObject(q, "last_error", m.last_error);
        cJSON_AddNumberToObject(q, "last_error_t", m.last_error_t);
    } else {
        cJSON_AddNullToObject(q, "last_error");
        cJSON_AddNullToObject(q, "last_error_t");
    }
    static const char *const topic[] = {"ingest_topic", "command_topic", "status_topic"};
    for (int i = 0; i < 3; i++) {
        const char *t = mqttd_topic(b->mqtt, i);
        if (t[0])
            cJSON_AddStringToObject(q, topic[i], t);
        else
            cJSON_AddNullToObject(q, topic[i]);
    }
    cJSON_AddNumberToObject(q, "attempts", (double)m.attempts);
    cJSON_AddNumberToObject(q, "connects", (double)m.connects);
    cJSON_AddNumberToObject(q, "reconnects", (double)m.reconnects);
    cJSON_AddNumberToObject(q, "disconnects", (double)m.disconnects);
    cJSON_AddNumberToObject(q, "msgs_in", (double)m.msgs_in);
    cJSON_AddNumberToObject(q, "msgs_refused", (double)m.msgs_refused);
    cJSON_AddNumberToObject(q, "cmds_out", (double)m.cmds_out);
    cJSON_AddNumberToObject(q, "cmds_dropped", (double)m.cmds_dropped);
    cJSON_AddNumberToObject(q, "cmds_inflight", (double)m.cmds_inflight);
    cJSON_AddNumberToObject(q, "status_out", (double)m.status_out);
    cJSON_AddNumberToObject(q, "status_dropped", (double)m.status_dropped);
}

static char *build_status(backend_t *b)
{
    engine_snapshot_t s;
    engine_snapshot(b->engine, &s);
    writer_stats_t ws;
    writer_stats(b->writer, &ws);
    cJSON *o = cJSON_CreateObject();
    monitor_snapshot_t ms;
    monitor_snapshot(b->monitor, &ms);
    cJSON_AddStringToObject(o, "source", s.source_name ? s.source_name : "simulation");
    cJSON_AddStringToObject(o, "mode", s.running ? "running" : "starting");
    cJSON_AddNumberToObject(o, "time", s.frame.t);
    cJSON_AddNumberToObject(o, "uptime_s", s.uptime_s);
    cJSON_AddNumberToObject(o, "plant_time_s", s.frame.plant_t);
    cJSON_AddBoolToObject(o, "crashed_last_run", b->crashed);
    cJSON *ch = cJSON_AddObjectToObject(o, "channels");
    for (int i = 0; i < FRAME_N_CHANNELS; i++)
        cJSON_AddNumberToObject(ch, frame_channel_names[i], s.frame.v[i]);
    cJSON *sh = cJSON_AddObjectToObject(o, "shaft_torque_1s");
    cJSON_AddNumberToObject(sh, "Mn_Nm", b->Mn); /* the unit of the figures below, N m */
    cJSON_AddNumberToObject(sh, "input_pp_per_Mn", ms.pp_in);
    cJSON_AddNumberToObject(sh, "input_rms_per_Mn", ms.rms_in);
    cJSON_AddNumberToObject(sh, "output_pp_per_Mn", ms.pp_out);
    cJSON_AddNumberToObject(sh, "output_rms_per_Mn", ms.rms_out);
    add_envelope(b, o, s.sp.speed_factor);
    cJSON *d = cJSON_AddObjectToObject(o, "damping");
    cJSON_AddStringToObject(d, "mode", ctl_mode_name(s.sp.mode));
    cJSON_AddNumberToObject(d, "command_Nspm", s.ctl.command_Nspm);
    cJSON_AddNumberToObject(d, "actual_Nspm", s.frame.v[FRAME_CH_damping_Nspm]);
    cJSON *c = cJSON_AddObjectToObject(o, "controller");
    cJSON_AddBoolToObject(c, "fallback", s.ctl.fallback);
    cJSON_AddStringToObject(c, "reason", s.ctl.reason);
    cJSON_AddNumberToObject(c, "fallbacks", (double)s.ctl.fallbacks);
    add_command(o, &s);
    if (b->rig)
        add_rig(b, o, &s);
    add_mqtt(b, o);
    cJSON *e = cJSON_AddObjectToObject(o, "engine");
    cJSON_AddNumberToObject(e, "speed_factor", s.sp.speed_factor);
    cJSON_AddBoolToObject(e, "realtime_priority", s.realtime);
    cJSON_AddNumberToObject(e, "jitter_p50_us", s.timing.jitter_p50_us);
    cJSON_AddNumberToObject(e, "jitter_p99_us", s.timing.jitter_p99_us);
    cJSON_AddNumberToObject(e, "jitter_max_us", s.timing.jitter_max_us);
    cJSON_AddNumberToObject(e, "compute_p50_us", s.timing.compute_p50_us);
    cJSON_AddNumberToObject(e, "compute_max_us", s.timing.compute_max_us);
    cJSON_AddNumberToObject(e, "window_s", s.timing.window_s);
    cJSON_AddNumberToObject(e, "window_overruns", (double)s.timing.window_overruns);
    cJSON_AddNumberToObject(e, "jitter_max_since_start_us", s.timing.jitter_max_total_us);
    cJSON_AddNumberToObject(e, "periods", (double)s.timing.periods);
    cJSON_AddNumberToObject(e, "overruns", (double)s.timing.overruns);
    cJSON_AddNumberToObject(e, "overruns_late", (double)s.timing.overruns_late);
    cJSON_AddNumberToObject(e, "spin_us", s.timing.spin_us);
    if (s.timing.pinned)
        cJSON_AddNumberToObject(e, "cpu", s.timing.cpu);
    else
        cJSON_AddNullToObject(e, "cpu");
    cJSON_AddNumberToObject(e, "frames", (double)s.frames);
    cJSON_AddNumberToObject(e, "frames_dropped", (double)s.dropped);
    cJSON_AddNumberToObject(e, "storage_held_s", s.held_s);
    cJSON_AddNumberToObject(e, "startups", (double)s.startups);
    cJSON_AddBoolToObject(e, "startup_building", s.source.building);
    cJSON_AddNumberToObject(e, "last_build_ms", s.source.last_build_ms);
    cJSON_AddNumberToObject(e, "divergences", (double)s.source.divergences);
    cJSON_AddNumberToObject(e, "monitor_frames_dropped", (double)s.monitor_dropped);
    cJSON *st = cJSON_AddObjectToObject(o, "storage");
    cJSON_AddStringToObject(st, "state", writer_state_name(ws.state));
    if (ws.state != WRITER_OK)
        cJSON_AddNumberToObject(st, "since", ws.since);
    else
        cJSON_AddNullToObject(st, "since");
    if (ws.last_error[0])
        cJSON_AddStringToObject(st, "last_error", ws.last_error);
    else
        cJSON_AddNullToObject(st, "last_error");
    cJSON_AddNumberToObject(st, "frames", (double)ws.frames);
    cJSON_AddNumberToObject(st, "samples", (double)ws.frames * ws.frame_samples);
    cJSON_AddNumberToObject(st, "frames_lost", (double)ws.frames_lost);
    cJSON_AddNumberToObject(st, "samples_lost", (double)ws.frames_lost * ws.frame_samples);
    cJSON_AddNumberToObject(st, "frames_pending", (double)ws.frames_pending);
    cJSON_AddNumberToObject(st, "failures", (double)ws.failures);
    cJSON_AddNumberToObject(st, "commits", (double)ws.commits);
    cJSON_AddNumberToObject(st, "errors", (double)ws.errors);
    cJSON_AddNumberToObject(st, "events_dropped", (double)ws.events_dropped);
    cJSON_AddNumberToObject(st, "cm_rows", (double)ws.cm_rows);
    cJSON_AddNumberToObject(st, "cm_dropped", (double)ws.cm_dropped);
    cJSON_AddNumberToObject(st, "cm_queued", (double)ws.cm_queued);
    cJSON_AddNumberToObject(st, "bad_chunks", (double)atomic_load(&b->bad_chunks));
    cJSON_AddNumberToObject(st, "lag_frames", (double)ws.lag);
    cJSON_AddNumberToObject(st, "last_commit_ms", 1e3 * ws.last_commit_s);
    cJSON_AddNumberToObject(st, "file_bytes", (double)ws.file_bytes);
    cJSON_AddNumberToObject(st, "wal_bytes", (double)ws.wal_bytes);
    cJSON_AddStringToObject(st, "time_base",
                            b->ps.time_base == PERSIST_TIME_WALL ? "wall" : "simulated");
    const writer_ingest_stats_t *g = &ws.ingest; /* batches of ingested samples (rig mode) */
    cJSON *ig = cJSON_AddObjectToObject(st, "ingest");
    cJSON_AddNumberToObject(ig, "accepted", (double)g->accepted);
    cJSON_AddNumberToObject(ig, "stored", (double)g->stored);
    cJSON_AddNumberToObject(ig, "duplicates", (double)g->duplicates);
    cJSON_AddNumberToObject(ig, "out_of_order", (double)g->out_of_order);
    cJSON_AddNumberToObject(ig, "late", (double)g->late);
    cJSON_AddNumberToObject(ig, "refused", (double)g->refused);
    cJSON_AddNumberToObject(ig, "busy", (double)g->busy);
    cJSON_AddNumberToObject(ig, "failed", (double)g->failed);
    cJSON_AddNumberToObject(ig, "batches", (double)g->batches);
    cJSON_AddNumberToObject(ig, "batches_refused", (double)g->batches_refused);
    cJSON_AddNumberToObject(ig, "batches_busy", (double)g->batches_busy);
    cJSON_AddNumberToObject(ig, "batches_failed", (double)g->batches_failed);
    cJSON_AddNumberToObject(ig, "queued_batches", (double)g->queued_batches);
    cJSON_AddNumberToObject(ig, "queued_samples", (double)g->queued_samples);
    cJSON_AddNumberToObject(ig, "queued_bytes", (double)g->queued_bytes);
    cJSON_AddNumberToObject(ig, "commits", (double)g->commits);
    cJSON_AddNumberToObject(ig, "last_commit_ms", 1e3 * g->last_commit_s);
    if (g->last_commit_t > 0)
        cJSON_AddNumberToObject(ig, "last_commit_t", g->last_commit_t);
    else
        cJSON_AddNullToObject(ig, "last_commit_t");
    backend_alarms_status(b, o); /* the alarms of monitor/ (daemon/backend_alarms.c) */
    backend_cm_status(b, o);     /* condition monitoring (daemon/backend_cm.c) */
    return print(o);
}

static char *setpoints_json(void *ctx, char *etag, size_t etag_len)
{
    backend_t *b = ctx;
    pthread_mutex_lock(&b->sp_mu);
    char *doc = persist_setpoints_text(&b->sp);
    persist_etag(&b->ps, b->sp_version, etag, etag_len);
    pthread_mutex_unlock(&b->sp_mu);
    return doc;
}

/* GET /api/v1/setpoints/schema: a JSON Schema of PUT /api/v1/setpoints's
 * body, its ranges from engine_setpoint_ranges (the table the PUT is checked
 * against), with each number's unit. */
static char *setpoints_schema_json(void *ctx)
{
    backend_t *b = ctx;
    engine_range_t r[ENGINE_N_RANGES];
    engine_setpoint_ranges(b->engine, r);
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "type", "object");
    cJSON_AddBoolToObject(o, "additionalProperties", false);
    cJSON *props = cJSON_AddObjectToObject(o, "properties");
    cJSON *mode = cJSON_AddObjectToObject(props, "damping_mode");
    cJSON_AddStringToObject(mode, "type", "string");
    cJSON *modes = cJSON_AddArrayToObject(mode, "enum");
    const ctl_mode_t m[3] = {CTL_OFF, CTL_CONSTANT, CTL_SEMI_ACTIVE};
    for (int i = 0; i < 3; i++)
        cJSON_AddItemToArray(modes, cJSON_CreateString(ctl_mode_name(m[i])));
    cJSON *load = cJSON_AddObjectToObject(props, "load");
    cJSON_AddStringToObject(load, "type", "object");
    cJSON_AddBoolToObject(load, "additionalProperties", false);
    cJSON *lprops = cJSON_AddObjectToObject(load, "properties");
    for (int i = 0; i < ENGINE_N_RANGES; i++) {
        bool in_load = strncmp(r[i].name, "load.", 5) == 0;
        cJSON *f = cJSON_AddObjectToObject(in_load ? lprops : props, r[i].name + (in_load ? 5 : 0));
        cJSON_AddStringToObject(f, "type", "number");
        cJSON_AddNumberToObject(f, "minimum", r[i].lo);
        cJSON_AddNumberToObject(f, "maximum", r[i].hi);
        cJSON_AddStringToObject(f, "unit", r[i].unit);
        cJSON_AddStringToObject(f, "description", r[i].what);
    }
    cJSON *kind = cJSON_AddObjectToObject(lprops, "kind");
    cJSON_AddStringToObject(kind, "type", "string");
    cJSON *kinds = cJSON_AddArrayToObject(kind, "enum");
    cJSON_AddItemToArray(kinds, cJSON_CreateString("square"));
    cJSON_AddItemToArray(kinds, cJSON_CreateString("stochastic"));
    cJSON *seed = cJSON_AddObjectToObject(lprops, "seed");
    cJSON_AddStringToObject(seed, "type", "integer");
    cJSON_AddNumberToObject(seed, "minimum", 0);
    cJSON_AddNumberToObject(seed, "maximum", 9007199254740992.0); /* 2^53, backend_parse_load */
    return print(o);
}

/* The answer to a change that storage did not record (nothing changed). */
static int storage_refused(backend_t *b, int rc, api_error_t *err)
{
    char m[256];
    if (rc == TD_EBUSY) {
        return fill_err(
            err, TD_EBUSY,
            "storage: the write queue is full or the commit is slow; nothing changed, retry");
    }
    if (rc == TD_EUNAVAIL) {
        return fill_err(err, TD_EUNAVAIL, "storage: the daemon is stopping; nothing changed");
    }
    writer_stats_t ws;
    writer_stats(b->writer, &ws);
    snprintf(m, sizeof m, "%.190s; the change was not recorded, so it was not applied",
             ws.last_error[0] ? ws.last_error : td_strerror(rc));
    return fill_err(err, rc == TD_EFULL ? TD_EFULL : TD_ESTORAGE, m);
}

int backend_storage_refused(backend_t *b, int rc, api_error_t *err)
{
    return storage_refused(b, rc, err);
}

/* Hands a command to the engine, which drains its queue every period: only
 * a stalled engine keeps it full for BACKEND_SUBMIT_S. 0 or TD_ERANGE. */
static int submit(backend_t *b, const engine_cmd_t *cmd)
{
    int rc = engine_submit(b->engine, cmd);
    for (int i = 0; rc && i < (int)(BACKEND_SUBMIT_S * 1000); i++) {
        struct timespec ts = {0, 1000000};
        nanosleep(&ts, NULL);
        rc = engine_submit(b->engine, cmd);
    }
    return rc;
}

typedef int (*sp_parser_t)(const char *body, setpoints_t *sp, char *why, size_t why_len);

/* A change (body parsed over the current setpoints by parse) is validated,
 * recorded in the file with its audit rows (durably: a 200 means both are on
 * disk), then handed to the engine. */
static int setpoints_change(backend_t *b, const char *body, sp_parser_t parse, const char *if_match,
                            const api_client_t *who, char *etag, size_t etag_len, api_error_t *err)
{
    char why[256];
    pthread_mutex_lock(&b->sp_mu);
    char cur[64];
    persist_etag(&b->ps, b->sp_version, cur, sizeof cur);
    int rc = 0;
    char *text = NULL;
    if (if_match && strcmp(if_match, "*") && strcmp(if_match, cur)) {
        snprintf(why, sizeof why, "setpoints changed since %s (now %s): reload and retry", if_match,
                 cur);
        rc = fill_err(err, TD_ESTALE, why);
        goto out;
    }
    setpoints_t sp = b->sp;
    int prc = parse(body, &sp, why, sizeof why);
    if (prc == 0)
        prc = engine_check_setpoints(b->engine, &sp, why, sizeof why);
    if (prc) {
        rc = fill_err(err, prc, why);
        goto out;
    }
    if ((b->rig && backend_rig_setpoints_check(&b->sp, &sp, why, sizeof why)) ||
        persist_check_speed(&b->ps, sp.speed_factor, why, sizeof why)) {
        rc = fill_err(err, TD_ECONFLICT, why);
        goto out;
    }
    persist_change_t ch[PERSIST_CHANGES];
    int n = persist_diff(&b->sp, &sp, ch);
    if (n <= 0) { /* nothing changes (or no memory to tell): nothing to record */
        if (n < 0) {
            rc = fill_err(err, TD_ENOMEM, "out of memory");
        } else
            snprintf(etag, etag_len, "%s", cur);
        goto out;
    }
    writer_audit_t rows[PERSIST_CHANGES];
    for (int i = 0; i < n; i++)
        rows[i] = (writer_audit_t){who->address, who->token_id[0] ? who->token_id : NULL,
                                   ch[i].field, ch[i].old_v, ch[i].new_v};
    char ver[32];
    snprintf(ver, sizeof ver, "%llu", (unsigned long long)(b->sp_version + 1));
    text = persist_setpoints_text(&sp);
    if (!text) {
        rc = fill_err(err, TD_ENOMEM, "out of memory");
        goto out;
    }
    writer_value_t vals[2] = {{"setpoints", text}, {"setpoints_version", ver}};
    int wrc = writer_commit_sync(b->writer, wall_unix(), rows, n, vals, 2, BACKEND_SYNC_TIMEOUT_S);
    if (wrc) {
        rc = storage_refused(b, wrc, err);
        goto out;
    }
    backend_cm_setpoints(b, &b->sp, &sp); /* the damping moves the modes: a new baseline */
    b->sp = sp; /* recorded: this is the set in force from now on, also after a restart */
    b->sp_version++;
    persist_etag(&b->ps, b->sp_version, etag, etag_len);
    engine_cmd_t cmd = {.kind = ENGINE_CMD_SETPOINTS, .sp = sp};
    if (submit(b, &cmd)) {
        snprintf(why, sizeof why,
                 "the change is recorded (now %s) but the engine did not take it within %g s; it "
                 "takes effect at the next start",
                 etag, BACKEND_SUBMIT_S);
        rc = fill_err(err, TD_ESTALLED, why);
    }
out:
    pthread_mutex_unlock(&b->sp_mu);
    free(text);
    return rc;
}

static int setpoints_put(void *ctx, const char *body, const char *if_match, const api_client_t *who,
                         char *etag, size_t etag_len, api_error_t *err)
{
    return setpoints_change(ctx, body, backend_parse_setpoints, if_match, who, etag, etag_len, err);
}

/* The scenario's load over the setpoints (its action was checked before). */
static int scenario_load(const char *body, setpoints_t *sp, char *why, size_t why_len)
{
    bool startup, load;
    return backend_parse_scenario(body, sp, &startup, &load, why, why_len);
}

static int scenario_post(void *ctx, const char *body, const api_client_t *who, api_error_t *err)
{
    backend_t *b = ctx;
    char why[256];
    if (b->rig)
        return fill_err(err, TD_ECONFLICT,
                        "scenario: the rig's load and start-ups are the rig's (source = rig)");
    bool startup, load;
    setpoints_t probe;
    memset(&probe, 0, sizeof probe);
    int prc = backend_parse_scenario(body, &probe, &startup, &load, why, sizeof why);
    if (prc) {
        return fill_err(err, prc, why);
    }
    int rc = 0;
    if (load) { /* a load change is a setpoint change: same validation and audit */
        char etag[64];
        rc = setpoints_change(b, body, scenario_load, NULL, who, etag, sizeof etag, err);
    }
    if (rc == 0 && startup) { /* recorded first, as a setpoint change is */
        writer_audit_t row = {who->address, who->token_id[0] ? who->token_id : NULL, "scenario",
                              "\"running\"", "\"startup\""};
        int wrc =
            writer_commit_sync(b->writer, wall_unix(), &row, 1, NULL, 0, BACKEND_SYNC_TIMEOUT_S);
        engine_cmd_t cmd = {.kind = ENGINE_CMD_STARTUP};
        if (wrc) {
            rc = storage_refused(b, wrc, err);
        } else if (submit(b, &cmd)) {
            rc = fill_err(err, TD_ESTALLED,
                          "the start-up is recorded but the engine did not take it within 1 s");
        }
    }
    return rc;
}

int backend_rig_setpoints_check(const setpoints_t *old, const setpoints_t *sp, char *why,
                                size_t why_len)
{
    if (sp->k != old->k || sp->a != old->a || sp->load_kind != old->load_kind ||
        sp->seed != old->seed) {
        td_why(why, why_len, "setpoints.load: the rig's load and start-ups are the rig's "
                             "(source = rig)");
        return TD_ECONFLICT;
    }
    if (sp->speed_factor != old->speed_factor) {
        td_why(why, why_len, "setpoints.speed_factor: the rig runs in real time (source = rig)");
        return TD_ECONFLICT;
    }
    return 0;
}

char *backend_ingest_json(const rig_result_t *res)
{
    buf_t o = BUF_INIT;
    buf_printf(&o,
               "{\"accepted\":%zu,\"stored\":%zu,\"duplicates\":%zu,\"out_of_order\":%zu,"
               "\"late\":%zu,\"ignored\":%zu,\"unknown\":%zu,\"unknown_names\":[",
               res->accepted, res->stored, res->duplicates, res->out_of_order, res->late,
               res->ignored, res->unknown);
    for (int i = 0; i < res->n_unknown && i < INGEST_UNKNOWN_LIST; i++) {
        if (i)
            buf_putc(&o, ',');
        buf_json_str(&o, res->unknown_names[i]);
    }
    buf_printf(&o, "],\"unknown_more\":%s}", res->unknown_more ? "true" : "false");
    return buf_finish(&o, NULL);
}

char *backend_command_json(const engine_snapshot_t *s)
{
    cJSON *o = cJSON_CreateObject();
    cJSON_AddNumberToObject(o, "seq", (double)s->command.seq);
    cJSON_AddNumberToObject(o, "t", s->command.t);
    cJSON_AddNumberToObject(o, "damping_Nspm", s->command.damping_Nspm);
    cJSON_AddStringToObject(o, "mode", ctl_mode_name(s->command.mode));
    cJSON_AddBoolToObject(o, "fallback", s->command.fallback);
    cJSON_AddStringToObject(o, "reason", s->ctl.reason);
    cJSON_AddNumberToObject(o, "sample_t", s->command.sample_t); /* NaN: null */
    cJSON_AddNumberToObject(o, "ctl_t", s->command.ctl_t);
    cJSON_AddStringToObject(o, "source", s->source_name ? s->source_name : "simulation");
    return print(o);
}

static char *command_json(void *ctx)
{
    backend_t *b = ctx;
    engine_snapshot_t s;
    engine_snapshot(b->engine, &s);
    return backend_command_json(&s);
}

/* POST /api/v1/ingest: parsed with the daemon's map, handed to the hub,
 * which answers once storage has committed the samples. */
static int ingest(void *ctx, const char *body, size_t len, const char *ctype, const char *precision,
                  const api_client_t *who, char **doc, api_error_t *err)
{
    backend_t *b = ctx;
    (void)who;
    char why[256] = "";
    if (!b->rig)
        return fill_err(err, TD_ENOTSUP,
                        "ingest: source = simulation; start torsiond with --source rig");
    ingest_format_t fmt;
    ingest_precision_t prec = INGEST_NS;
    int rc = ingest_format_of(ctype, &fmt, why, sizeof why);
    if (!rc && precision)
        rc = ingest_precision_of(precision, &prec, why, sizeof why);
    if (rc) {
        rig_refused(b->rig, rc);
        return fill_err(err, rc, why);
    }
    ingest_batch_t batch = INGEST_BATCH_INIT;
    rig_result_t res;
    rc = rig_ingest(b->rig, fmt, body, len, prec, wall_unix(), true, &batch, &res, why,
                    sizeof why);
    ingest_batch_free(&batch);
    if (rc == TD_EBUSY)
        return fill_err(err, rc, "ingest: the storage writer cannot keep up; nothing of this "
                                 "request was stored: retry");
    if (rc)
        return fill_err(err, rc, why);
    if (!(*doc = backend_ingest_json(&res)))
        return fill_err(err, TD_ENOMEM, "ingest: out of memory (the samples are stored)");
    return 0;
}

static char *channels_json(void *ctx)
{
    (void)ctx;
    cJSON *arr = cJSON_CreateArray();
    for (int i = 0; i < FRAME_N_CHANNELS; i++) {
        cJSON *c = cJSON_CreateObject();
        cJSON_AddStringToObject(c, "name", frame_channel_names[i]);
        cJSON_AddStringToObject(c, "unit", frame_channel_units[i]);
        cJSON_AddNumberToObject(c, "rate_hz", 1000);
        cJSON_AddItemToArray(arr, c);
    }
    cJSON *o = cJSON_CreateObject();
    cJSON_AddItemToObject(o, "channels", arr);
    return print(o);
}

static const char *tier_name(store_tier_t t)
{
    return t == STORE_TIER_RAW ? "raw" : (t == STORE_TIER_1S ? "1s" : "1m");
}

/* This thread's reader (opened on first use, statements prepared once, closed
 * when the thread ends): a history request no longer pays for an open. */
static store_reader_t *thread_reader(backend_t *b, char *why, size_t why_len)
{
    store_reader_t *r = pthread_getspecific(b->reader_key);
    if (r)
        return r;
    r = store_reader_open(b->db_path, why, why_len);
    if (r && pthread_setspecific(b->reader_key, r) != 0) {
        store_reader_close(r);
        td_why(why, why_len, "reader: out of memory");
        r = NULL;
    }
    return r;
}

/* After a failure that may be the connection's (not the request's): the next
 * request opens a fresh reader. */
static void drop_reader(backend_t *b, int rc)
{
    if (rc == TD_EINVAL || rc == 0)
        return;
    store_reader_close(pthread_getspecific(b->reader_key));
    pthread_setspecific(b->reader_key, NULL);
}

store_reader_t *backend_reader(backend_t *b, char *why, size_t why_len)
{
    return thread_reader(b, why, why_len);
}

void backend_drop_reader(backend_t *b, int rc)
{
    drop_reader(b, rc);
}

static void reader_destructor(void *r)
{
    store_reader_close(r);
}

/* GET /api/v1/raw: store_raw on this thread's reader. */
static long raw(void *ctx, const char *channel, double from, double to, long max, double *t,
                double *v, const char **unit, api_error_t *err)
{
    backend_t *b = ctx;
    char why[256];
    store_reader_t *r = thread_reader(b, why, sizeof why);
    if (!r)
        return fill_err(err, TD_EUNAVAIL, why);
    long n = store_raw(r, channel, from, to, max, t, v, why, sizeof why);
    if (n < 0) {
        fill_err(err, (int)n, why);
        drop_reader(b, (int)n);
        return n;
    }
    int i = frame_channel_index(channel);
    *unit = i >= 0 ? frame_channel_units[i] : NULL;
    return n;
}

static char *history(void *ctx, const api_history_req_t *q, api_error_t *err)
{
    backend_t *b = ctx;
    char why[256];
    store_reader_t *r = thread_reader(b, why, sizeof why);
    if (!r) {
        fill_err(err, TD_EUNAVAIL, why);
        return NULL;
    }
    store_bucket_t *bk = calloc((size_t)q->points * (size_t)q->n_channels, sizeof *bk);
    store_tier_t tier = STORE_TIER_RAW, coarsest = STORE_TIER_RAW;
    char *out = NULL;
    if (!bk) {
        fill_err(err, TD_ENOMEM, "out of memory");
        goto done;
    }
    for (int c = 0; c < q->n_channels; c++) {
        int rc = store_history(r, q->channels[c], q->from, q->to, q->points,
                               bk + (size_t)c * q->points, &tier, why, sizeof why);
        if (tier > coarsest)
            coarsest = tier; /* channels may be answered from different tiers */
        if (rc) {
            fill_err(err, rc, why);
            drop_reader(b, rc);
            goto done;
        }
    }
    store_reader_stats_t rs;
    store_reader_stats(r, &rs);
    if (rs.bad_chunks + rs.bad_rows > 0) { /* answered without them */
        atomic_fetch_add(&b->bad_chunks, (unsigned long)(rs.bad_chunks + rs.bad_rows));
        LOG_RATELIMITED(LOG_ERR, "storage",
                        "history: skipped %ld damaged chunk(s) and %ld rollup row(s) (last: %s)",
                        rs.bad_chunks, rs.bad_rows, rs.last_bad);
    }
    buf_t o;
    buf_init(&o, 0);
    if (q->csv) {
        buf_puts(&o, "t");
        for (int c = 0; c < q->n_channels; c++)
            buf_printf(&o, ",%s_count,%s_min,%s_max,%s_mean,%s_rms", q->channels[c], q->channels[c],
                       q->channels[c], q->channels[c], q->channels[c]);
        buf_putc(&o, '\n');
        for (int i = 0; i < q->points; i++) {
            buf_printf(&o, "%.3f", bk[i].t);
            for (int c = 0; c < q->n_channels; c++) {
                const store_bucket_t *x = &bk[(size_t)c * q->points + i];
                if (x->count) { /* buf_json_num: finite here, and never "-0" */
                    buf_printf(&o, ",%ld", x->count);
                    const double v[4] = {x->min, x->max, x->mean, x->rms};
                    for (int k = 0; k < 4; k++) {
                        buf_putc(&o, ',');
                        buf_json_num(&o, v[k], 6);
                    }
                } else
                    buf_puts(&o, ",0,,,,");
            }
            buf_putc(&o, '\n');
        }
    } else { /* written directly: cJSON costs more than the query for long responses */
        buf_puts(&o, "{\"from\":");
        buf_json_num(&o, q->from, 17);
        buf_puts(&o, ",\"to\":");
        buf_json_num(&o, q->to, 17);
        buf_printf(&o, ",\"points\":%d,\"bucket_s\":", q->points);
        buf_json_num(&o, (q->to - q->from) / q->points, 17);
        buf_printf(&o, ",\"t_is\":\"start\",\"tier\":\"%s\",\"units\":{", tier_name(coarsest));
        for (int c = 0; c < q->n_channels; c++) {
            int k = frame_channel_index(q->channels[c]);
            buf_printf(&o, "%s", c ? "," : "");
            buf_json_str(&o, q->channels[c]);
            buf_putc(&o, ':');
            buf_json_str(&o, k >= 0 ? frame_channel_units[k] : NULL);
        }
        buf_puts(&o, "},\"t\":[");
        for (int i = 0; i < q->points; i++)
            buf_printf(&o, "%s%.3f", i ? "," : "", bk[i].t);
        buf_puts(&o, "],\"channels\":{");
        for (int c = 0; c < q->n_channels; c++) {
            const store_bucket_t *x = bk + (size_t)c * q->points;
            if (c)
                buf_putc(&o, ',');
            buf_json_str(&o, q->channels[c]);
            buf_puts(&o, ":{\"count\":[");
            for (int i = 0; i < q->points; i++)
                buf_printf(&o, "%s%ld", i ? "," : "", x[i].count);
            const char *names[4] = {"min", "max", "mean", "rms"};
            for (int k = 0; k < 4; k++) {
                buf_printf(&o, "],\"%s\":[", names[k]);
                for (int i = 0; i < q->points; i++) {
                    double v = k == 0   ? x[i].min
                               : k == 1 ? x[i].max
                               : k == 2 ? x[i].mean
                                        : x[i].rms;
                    if (i)
                        buf_putc(&o, ',');
                    buf_json_num(&o, x[i].count ? v : NAN, 7);
                }
            }
            buf_puts(&o, "]}");
        }
        buf_puts(&o, "}}");
    }
    int berr = 0;
    out = buf_finish(&o, &berr);
    if (!out)
        fill_err(err, berr, td_strerror(berr));
done:
    free(bk);
    return out;
}

/* A JSON array being filled row by row. */
typedef struct {
    buf_t o;
    int n;
} rows_t;

static int event_row(void *ctx, const store_event_t *e)
{
    rows_t *x = ctx;
    buf_t *o = &x->o;
    buf_printf(o, "%s{\"id\":%ld,\"t\":", x->n++ ? "," : "", e->id);
    buf_json_num(o, e->t, 17);
    buf_puts(o, ",\"kind\":");
    buf_json_str(o, e->kind);
    buf_puts(o, ",\"message\":");
    buf_json_str(o, e->message);
    buf_putc(o, '}');
    return 0;
}

/* An audit row's old or new value: stored as the JSON text of the value
 * (persist_diff), given back as that JSON value; a text that is not JSON
 * (rows written before values were stored as JSON) as a string. */
static void audit_value(buf_t *o, const char *text)
{
    char why[8];
    cJSON *v = text ? json_parse_strict(text, strlen(text), why, sizeof why) : NULL;
    if (v)
        json_buf_value(o, v);
    else
        buf_json_str(o, text);
    cJSON_Delete(v);
}

static int audit_row(void *ctx, const store_audit_t *a)
{
    rows_t *x = ctx;
    buf_t *o = &x->o;
    buf_printf(o, "%s{\"id\":%ld,\"t\":", x->n++ ? "," : "", a->id);
    buf_json_num(o, a->t, 17);
    const char *names[5] = {"client", "token", "field", "old", "new"};
    const char *vals[5] = {a->client, a->token, a->field, a->old_value, a->new_value};
    for (int k = 0; k < 5; k++) {
        buf_printf(o, ",\"%s\":", names[k]);
        if (k < 3)
            buf_json_str(o, vals[k]);
        else
            audit_value(o, vals[k]);
    }
    buf_putc(o, '}');
    return 0;
}

/* A page of events: the last id handed over is the next page's cursor. */
typedef struct {
    rows_t rows;
    long last_id;
} event_page_t;

static int event_page_row(void *ctx, const store_event_t *e)
{
    event_page_t *pg = ctx;
    pg->last_id = e->id;
    return event_row(&pg->rows, e);
}

/* {"order": "desc", "events": [...], "next": {"before": ID} or null}: a full
 * page names the cursor of the next one (before= newest first, after= oldest
 * first). */
static char *events_json(void *ctx, const api_events_req_t *q)
{
    backend_t *b = ctx;
    char why[256];
    store_reader_t *r = thread_reader(b, why, sizeof why);
    if (!r)
        return NULL;
    store_events_query_t sq = {q->after, q->before, q->from, q->to, q->kinds, q->n_kinds,
                               q->limit, q->newest_first};
    event_page_t pg = {{BUF_INIT, 0}, 0};
    buf_printf(&pg.rows.o, "{\"order\":\"%s\",\"events\":[", q->newest_first ? "desc" : "asc");
    int rc = store_events_find(r, &sq, event_page_row, &pg, why, sizeof why);
    if (rc < 0) {
        drop_reader(b, rc);
        buf_reset(&pg.rows.o);
        return NULL;
    }
    if (rc == q->limit && rc > 0)
        buf_printf(&pg.rows.o, "],\"next\":{\"%s\":%ld}}", q->newest_first ? "before" : "after",
                   pg.last_id);
    else
        buf_puts(&pg.rows.o, "],\"next\":null}");
    return buf_finish(&pg.rows.o, NULL);
}

/* {"audit": [...]}, oldest first after id `after`. */
static char *audit_json(void *ctx, long after_id, int limit)
{
    backend_t *b = ctx;
    char why[256];
    store_reader_t *r = thread_reader(b, why, sizeof why);
    if (!r)
        return NULL;
    rows_t x = {BUF_INIT, 0};
    buf_puts(&x.o, "{\"audit\":[");
    int rc = store_audits(r, after_id, limit, audit_row, &x, why, sizeof why);
    buf_puts(&x.o, "]}");
    if (rc < 0) {
        drop_reader(b, rc);
        buf_reset(&x.o);
        return NULL;
    }
    return buf_finish(&x.o, NULL);
}

static char *eigen_json(void *ctx)
{
    backend_t *b = ctx;
    return b->eigen ? strdup(b->eigen) : NULL;
}

/* The rig's part of /metrics: ingest, UDP, the command out, the watchdog. */
static void metrics_rig(backend_t *b, const engine_snapshot_t *s, buf_t *o)
{
    rig_stats_t rs;
    rig_stats(b->rig, &rs);
#define M(...) buf_printf(o, __VA_ARGS__)
    M("# HELP torsiond_ingest_batches_total Batches of measurements accepted (all transports).\n"
      "# TYPE torsiond_ingest_batches_total counter\ntorsiond_ingest_batches_total %lu\n",
      rs.batches);
    M("# HELP torsiond_ingest_samples_total Samples of measurements, by what became of them "
      "(accepted, stored, duplicate, out_of_order, late, ignored, unknown: dropped as not "
      "mapped; refused: in refused batches).\n"
      "# TYPE torsiond_ingest_samples_total counter\n"
      "torsiond_ingest_samples_total{result=\"accepted\"} %lu\n"
      "torsiond_ingest_samples_total{result=\"stored\"} %lu\n"
      "torsiond_ingest_samples_total{result=\"duplicate\"} %lu\n"
      "torsiond_ingest_samples_total{result=\"out_of_order\"} %lu\n"
      "torsiond_ingest_samples_total{result=\"late\"} %lu\n"
      "torsiond_ingest_samples_total{result=\"ignored\"} %lu\n"
      "torsiond_ingest_samples_total{result=\"unknown\"} %lu\n"
      "torsiond_ingest_samples_total{result=\"refused\"} %lu\n",
      rs.samples, rs.stored, rs.duplicates, rs.out_of_order, rs.late, rs.ignored, rs.unknown,
      rs.refused_samples);
    M("# HELP torsiond_ingest_refused_total Batches of measurements refused, by reason.\n"
      "# TYPE torsiond_ingest_refused_total counter\n");
    for (int i = 0; i < RIG_N_REFUSALS; i++)
        M("torsiond_ingest_refused_total{reason=\"%s\"} %lu\n", rig_refusal_names[i],
          rs.refused[i]);
    M("# HELP torsiond_ingest_dropped_total Batches not waited for (UDP, MQTT) that storage could "
      "not take.\n"
      "# TYPE torsiond_ingest_dropped_total counter\ntorsiond_ingest_dropped_total %lu\n",
      rs.dropped);
    M("# HELP torsiond_ingest_unknown_channels Distinct unknown channel names seen.\n"
      "# TYPE torsiond_ingest_unknown_channels gauge\ntorsiond_ingest_unknown_channels %d\n",
      rs.n_unknown_names);
    char age[32] = "+Inf"; /* none yet */
    if (!isinf(s->housing_age_s))
        snprintf(age, sizeof age, "%.6g", s->housing_age_s);
    M("# HELP torsiond_measurement_age_seconds Age of the housing samples the controller ran on "
      "last.\n"
      "# TYPE torsiond_measurement_age_seconds gauge\ntorsiond_measurement_age_seconds %s\n",
      age);
    M("# HELP torsiond_measurements_stale 1 while the housing samples are older than "
      "rig_max_age_s.\n"
      "# TYPE torsiond_measurements_stale gauge\ntorsiond_measurements_stale %d\n",
      s->meas_stale ? 1 : 0);
    if (b->udp) {
        udp_stats_t us;
        udp_stats(b->udp, &us);
        M("# HELP torsiond_udp_datagrams_total Line-protocol datagrams received, by result.\n"
          "# TYPE torsiond_udp_datagrams_total counter\n"
          "torsiond_udp_datagrams_total{result=\"accepted\"} %lu\n"
          "torsiond_udp_datagrams_total{result=\"bad\"} %lu\n"
          "torsiond_udp_datagrams_total{result=\"dropped\"} %lu\n",
          us.accepted, us.bad, us.dropped);
    }
    cmdout_stats_t cs = {0};
    if (b->cmdout)
        cmdout_stats(b->cmdout, &cs);
    if (cs.target[0]) {
        M("# HELP torsiond_command_datagrams_total Command datagrams to the actuator driver, by "
          "result (skipped: periods the sender was behind).\n"
          "# TYPE torsiond_command_datagrams_total counter\n"
          "torsiond_command_datagrams_total{result=\"sent\"} %lu\n"
          "torsiond_command_datagrams_total{result=\"error\"} %lu\n"
          "torsiond_command_datagrams_total{result=\"skipped\"} %lu\n",
          cs.sent, cs.errors, cs.skipped);
    }
#undef M
}

/* MQTT's part of /metrics (when it is on). */
static void metrics_mqtt(backend_t *b, buf_t *o)
{
    mqtt_stats_t m;
    mqttd_stats(b->mqtt, &m, NULL, 0);
#define M(...) buf_printf(o, __VA_ARGS__)
    M("# HELP torsiond_mqtt_connected 1 while the broker has accepted the MQTT client's "
      "connection.\n"
      "# TYPE torsiond_mqtt_connected gauge\ntorsiond_mqtt_connected %d\n",
      m.state == MQTT_CONNECTED ? 1 : 0);
    M("# HELP torsiond_mqtt_subscribed 1 while the broker grants the ingest subscription.\n"
      "# TYPE torsiond_mqtt_subscribed gauge\ntorsiond_mqtt_subscribed %d\n",
      m.subscribed ? 1 : 0);
    M("# HELP torsiond_mqtt_connection_attempts_total Connection attempts to the broker.\n"
      "# TYPE torsiond_mqtt_connection_attempts_total counter\n"
      "torsiond_mqtt_connection_attempts_total %lu\n",
      m.attempts);
    M("# HELP torsiond_mqtt_reconnects_total Connections the broker accepted after the first.\n"
      "# TYPE torsiond_mqtt_reconnects_total counter\ntorsiond_mqtt_reconnects_total %lu\n",
      m.reconnects);
    M("# HELP torsiond_mqtt_disconnects_total Accepted connections lost.\n"
      "# TYPE torsiond_mqtt_disconnects_total counter\ntorsiond_mqtt_disconnects_total %lu\n",
      m.disconnects);
    M("# HELP torsiond_mqtt_messages_total Ingest messages received, by result (refused: by the "
      "parser or storage).\n"
      "# TYPE torsiond_mqtt_messages_total counter\n"
      "torsiond_mqtt_messages_total{result=\"accepted\"} %lu\n"
      "torsiond_mqtt_messages_total{result=\"refused\"} %lu\n",
      m.msgs_in - m.msgs_refused, m.msgs_refused);
    M("# HELP torsiond_mqtt_commands_total Commands to the command topic, by result (out: "
      "acknowledged by the broker; dropped: replaced before they were sent, or lost "
      "unacknowledged with their connection).\n"
      "# TYPE torsiond_mqtt_commands_total counter\n"
      "torsiond_mqtt_commands_total{result=\"out\"} %lu\n"
      "torsiond_mqtt_commands_total{result=\"dropped\"} %lu\n",
      m.cmds_out, m.cmds_dropped);
    M("# HELP torsiond_mqtt_commands_inflight Commands sent and not yet acknowledged.\n"
      "# TYPE torsiond_mqtt_commands_inflight gauge\ntorsiond_mqtt_commands_inflight %u\n",
      m.cmds_inflight);
    M("# HELP torsiond_mqtt_status_total Status documents to the status topic, by result.\n"
      "# TYPE torsiond_mqtt_status_total counter\n"
      "torsiond_mqtt_status_total{result=\"out\"} %lu\n"
      "torsiond_mqtt_status_total{result=\"dropped\"} %lu\n",
      m.status_out, m.status_dropped);
#undef M
}

static char *metrics_text(void *ctx)
{
    backend_t *b = ctx;
    engine_snapshot_t s;
    engine_snapshot(b->engine, &s);
    writer_stats_t ws;
    writer_stats(b->writer, &ws);
    monitor_snapshot_t ms;
    monitor_snapshot(b->monitor, &ms);
    buf_t o;
    buf_init(&o, 0);
#define M(...) buf_printf(&o, __VA_ARGS__)
    M("# HELP torsiond_source_info The source of the measurements (simulation or rig).\n"
      "# TYPE torsiond_source_info gauge\ntorsiond_source_info{source=\"%s\"} 1\n",
      s.source_name ? s.source_name : "simulation");
    M("# HELP torsiond_shaft_torque_pp_ratio Peak-to-peak shaft torque over the last second, per "
      "M_n.\n"
      "# TYPE torsiond_shaft_torque_pp_ratio gauge\n"
      "torsiond_shaft_torque_pp_ratio{shaft=\"input\"} "
      "%.6g\ntorsiond_shaft_torque_pp_ratio{shaft=\"output\"} %.6g\n",
      ms.pp_in, ms.pp_out);
    M("# HELP torsiond_shaft_torque_rms_ratio RMS shaft torque over the last second, per M_n.\n"
      "# TYPE torsiond_shaft_torque_rms_ratio gauge\n"
      "torsiond_shaft_torque_rms_ratio{shaft=\"input\"} "
      "%.6g\ntorsiond_shaft_torque_rms_ratio{shaft=\"output\"} %.6g\n",
      ms.rms_in, ms.rms_out);
    M("# HELP torsiond_speed_rpm Rotational speed.\n# TYPE torsiond_speed_rpm gauge\n"
      "torsiond_speed_rpm{part=\"motor\"} %.6g\ntorsiond_speed_rpm{part=\"tool\"} %.6g\n",
      s.frame.v[FRAME_CH_motor_speed_rpm], s.frame.v[FRAME_CH_tool_speed_rpm]);
    M("# HELP torsiond_damping_nspm Per-actuator MR damping, N s/m.\n# TYPE torsiond_damping_nspm "
      "gauge\n"
      "torsiond_damping_nspm{value=\"actual\"} %.6g\ntorsiond_damping_nspm{value=\"command\"} "
      "%.6g\n",
      s.frame.v[FRAME_CH_damping_Nspm], s.ctl.command_Nspm);
    M("# HELP torsiond_damping_mode The damping mode in force (setpoint damping_mode): 1 for "
      "it, 0 for the others.\n# TYPE torsiond_damping_mode gauge\n");
    for (int m = CTL_OFF; m <= CTL_SEMI_ACTIVE; m++)
        M("torsiond_damping_mode{mode=\"%s\"} %d\n", ctl_mode_name((ctl_mode_t)m),
          s.sp.mode == (ctl_mode_t)m);
    M("# HELP torsiond_engine_jitter_p50_seconds Median lateness of the engine's wake-ups (last "
      "10-20 s).\n"
      "# TYPE torsiond_engine_jitter_p50_seconds gauge\ntorsiond_engine_jitter_p50_seconds %.9g\n",
      1e-6 * s.timing.jitter_p50_us);
    M("# HELP torsiond_engine_jitter_p99_seconds 99th percentile lateness of the engine's wake-ups "
      "(last 10-20 s).\n"
      "# TYPE torsiond_engine_jitter_p99_seconds gauge\ntorsiond_engine_jitter_p99_seconds %.9g\n",
      1e-6 * s.timing.jitter_p99_us);
    M("# HELP torsiond_engine_jitter_max_seconds Largest lateness of the engine's wake-ups (last "
      "10-20 s).\n"
      "# TYPE torsiond_engine_jitter_max_seconds gauge\ntorsiond_engine_jitter_max_seconds %.9g\n",
      1e-6 * s.timing.jitter_max_us);
    M("# HELP torsiond_engine_periods_total Control periods run.\n# TYPE "
      "torsiond_engine_periods_total counter\n"
      "torsiond_engine_periods_total %lu\n",
      s.timing.periods);
    M("# HELP torsiond_engine_overruns_total Periods whose lateness plus work exceeded the period, "
      "by "
      "cause (wakeup: the wake-up alone was a period late).\n"
      "# TYPE torsiond_engine_overruns_total counter\n"
      "torsiond_engine_overruns_total{cause=\"wakeup\"} %lu\n"
      "torsiond_engine_overruns_total{cause=\"work\"} %lu\n",
      s.timing.overruns_late, s.timing.overruns - s.timing.overruns_late);
    M("# HELP torsiond_frames_dropped_total Frames dropped because the storage ring was full.\n"
      "# TYPE torsiond_frames_dropped_total counter\ntorsiond_frames_dropped_total %lu\n",
      s.dropped);
    M("# HELP torsiond_storage_frames_total Frames (one value of every channel) committed to "
      "storage.\n"
      "# TYPE torsiond_storage_frames_total counter\ntorsiond_storage_frames_total %lu\n",
      ws.frames);
    M("# HELP torsiond_storage_frames_lost_total Frames taken from the engine and never stored "
      "(storage failed, a transaction was rolled back, or the store refused them).\n"
      "# TYPE torsiond_storage_frames_lost_total counter\ntorsiond_storage_frames_lost_total "
      "%lu\n",
      ws.frames_lost);
    M("# HELP torsiond_storage_state 1 for the storage writer's current state.\n"
      "# TYPE torsiond_storage_state gauge\n"
      "torsiond_storage_state{state=\"ok\"} %d\ntorsiond_storage_state{state=\"disk_full\"} %d\n"
      "torsiond_storage_state{state=\"error\"} %d\n",
      ws.state == WRITER_OK, ws.state == WRITER_DISK_FULL, ws.state == WRITER_FAILING);
    M("# HELP torsiond_storage_cm_rows_total Condition-monitoring series rows committed "
      "(fatigue and tracked modes, every cm_store_s).\n"
      "# TYPE torsiond_storage_cm_rows_total counter\ntorsiond_storage_cm_rows_total %lu\n"
      "# HELP torsiond_storage_cm_dropped_total Condition-monitoring rows refused by a full "
      "queue (storage failing for long).\n"
      "# TYPE torsiond_storage_cm_dropped_total counter\ntorsiond_storage_cm_dropped_total %lu\n",
      ws.cm_rows, ws.cm_dropped);
    M("# HELP torsiond_storage_failures_total Times storage started failing.\n"
      "# TYPE torsiond_storage_failures_total counter\ntorsiond_storage_failures_total %lu\n",
      ws.failures);
    M("# HELP torsiond_storage_bad_chunks_total Damaged chunks and rollup rows skipped by "
      "history queries.\n"
      "# TYPE torsiond_storage_bad_chunks_total counter\ntorsiond_storage_bad_chunks_total %lu\n",
      atomic_load(&b->bad_chunks));
    M("# HELP torsiond_storage_wal_bytes Size of the database's WAL file.\n"
      "# TYPE torsiond_storage_wal_bytes gauge\ntorsiond_storage_wal_bytes %lld\n",
      ws.wal_bytes);
    M("# HELP torsiond_storage_commits_total Storage commits.\n"
      "# TYPE torsiond_storage_commits_total counter\ntorsiond_storage_commits_total %lu\n",
      ws.commits);
    M("# HELP torsiond_storage_errors_total Storage write errors.\n"
      "# TYPE torsiond_storage_errors_total counter\ntorsiond_storage_errors_total %lu\n",
      ws.errors);
    M("# HELP torsiond_storage_lag_frames Frames waiting for the writer.\n"
      "# TYPE torsiond_storage_lag_frames gauge\ntorsiond_storage_lag_frames %lu\n",
      ws.lag);
    M("# HELP torsiond_storage_file_bytes Database file size.\n"
      "# TYPE torsiond_storage_file_bytes gauge\ntorsiond_storage_file_bytes %lld\n",
      ws.file_bytes);
    const writer_ingest_stats_t *g = &ws.ingest;
    M("# HELP torsiond_storage_ingest_samples_total Ingested samples by what storage did with "
      "them: stored, duplicate (accepted, already stored), refused (in a batch the store refused),"
      " busy (in a batch refused because the queue was full or slow), failed (storage could not "
      "record it).\n"
      "# TYPE torsiond_storage_ingest_samples_total counter\n"
      "torsiond_storage_ingest_samples_total{outcome=\"stored\"} %llu\n"
      "torsiond_storage_ingest_samples_total{outcome=\"duplicate\"} %llu\n"
      "torsiond_storage_ingest_samples_total{outcome=\"refused\"} %llu\n"
      "torsiond_storage_ingest_samples_total{outcome=\"busy\"} %llu\n"
      "torsiond_storage_ingest_samples_total{outcome=\"failed\"} %llu\n",
      g->stored, g->duplicates, g->refused, g->busy, g->failed);
    M("# HELP torsiond_storage_ingest_out_of_order_samples_total Stored samples earlier than their "
      "channel's newest, into a second still in memory.\n"
      "# TYPE torsiond_storage_ingest_out_of_order_samples_total counter\n"
      "torsiond_storage_ingest_out_of_order_samples_total %llu\n",
      g->out_of_order);
    M("# HELP torsiond_storage_ingest_late_samples_total Stored samples into an older second "
      "already written (its row rewritten).\n"
      "# TYPE torsiond_storage_ingest_late_samples_total counter\n"
      "torsiond_storage_ingest_late_samples_total %llu\n",
      g->late);
    M("# HELP torsiond_storage_ingest_batches_total Ingest batches by outcome.\n"
      "# TYPE torsiond_storage_ingest_batches_total counter\n"
      "torsiond_storage_ingest_batches_total{outcome=\"accepted\"} %lu\n"
      "torsiond_storage_ingest_batches_total{outcome=\"refused\"} %lu\n"
      "torsiond_storage_ingest_batches_total{outcome=\"busy\"} %lu\n"
      "torsiond_storage_ingest_batches_total{outcome=\"failed\"} %lu\n",
      g->batches, g->batches_refused, g->batches_busy, g->batches_failed);
    M("# HELP torsiond_storage_ingest_queue_samples Samples of ingest batches waiting or being "
      "stored.\n"
      "# TYPE torsiond_storage_ingest_queue_samples gauge\n"
      "torsiond_storage_ingest_queue_samples %llu\n",
      g->queued_samples);
    M("# HELP torsiond_storage_ingest_commit_seconds Duration of the last commit holding ingest "
      "batches (their inserts and the commit).\n"
      "# TYPE torsiond_storage_ingest_commit_seconds gauge\n"
      "torsiond_storage_ingest_commit_seconds %.9g\n",
      g->last_commit_s);
    M("# HELP torsiond_controller_fallback 1 while the controller runs on its safe fallback.\n"
      "# TYPE torsiond_controller_fallback gauge\ntorsiond_controller_fallback %d\n",
      s.ctl.fallback ? 1 : 0);
#undef M
    backend_alarms_metrics(b, &o);
    backend_cm_metrics(b, &o);
    if (b->rig)
        metrics_rig(b, &s, &o);
    if (b->mqtt)
        metrics_mqtt(b, &o);
    return buf_finish(&o, NULL);
}

/* Ready: the engine runs, the listener is up, and storage writes. */
static bool ready(void *ctx)
{
    backend_t *b = ctx;
    engine_snapshot_t s;
    engine_snapshot(b->engine, &s);
    writer_stats_t ws;
    writer_stats(b->writer, &ws);
    return s.running && atomic_load(&b->listening) && ws.state == WRITER_OK;
}

void backend_bind(backend_t *b, api_backend_t *be)
{
    memset(be, 0, sizeof *be);
    be->ctx = b;
    be->status_json = status_json;
    be->setpoints_json = setpoints_json;
    be->setpoints_schema_json = setpoints_schema_json;
    be->setpoints_put = setpoints_put;
    be->scenario_post = scenario_post;
    be->channels_json = channels_json;
    be->history = history;
    be->raw = raw;
    be->events_json = events_json;
    be->audit_json = audit_json;
    be->eigen_json = eigen_json;
    be->metrics_text = metrics_text;
    be->ready = ready;
    be->ingest = ingest;
    be->command_json = command_json;
    backend_bind_alarms(b, be);
    backend_bind_cm(b, be);
}

/* The running plant's natural modes (hybrid model, both supports). */
int backend_eigen_json(const plant_t *p, char **out, char *why, size_t why_len)
{
    *out = NULL;
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "model", "hybrid");
    cJSON_AddStringToObject(o, "plant", p->name);
    cJSON_AddNumberToObject(o, "reduced_inertia_kgm2", plant_reduced_inertia(p));
    const char *names[2] = {"rigid", "elastic"};
    for (int hs = 0; hs < 2; hs++) {
        const char *hw = NULL;
        hybrid_t *h = hybrid_create(p, hs ? CHAIN_HOUSING_ELASTIC : CHAIN_HOUSING_RIGID, &hw);
        modes_t m;
        char mw[320] = "";
        int rc = h ? hybrid_eigen_why(h, 200.0, &m, mw, sizeof mw) : hw ? TD_EINVAL : TD_ENOMEM;
        if (rc) {
            td_why(why, why_len, "api: the modes GET /api/v1/model/eigen lists (hybrid model, %s "
                   "housing): %s", names[hs],
                   !h && hw ? hw : mw[0] ? mw : td_strerror(rc));
            hybrid_destroy(h);
            cJSON_Delete(o);
            return rc;
        }
        cJSON *arr = cJSON_AddArrayToObject(o, names[hs]);
        for (int k = 0; k < m.n_modes; k++) {
            cJSON *md = cJSON_CreateObject();
            cJSON_AddNumberToObject(md, "frequency_hz", m.freq_hz[k]);
            cJSON_AddNumberToObject(md, "housing_displacement", m.housing[k * PLANT_MAX_GEARS]);
            cJSON_AddItemToArray(arr, md);
        }
        modes_free(&m);
        hybrid_destroy(h);
    }
    if (!(*out = print(o))) {
        td_why(why, why_len, "api: the modes GET /api/v1/model/eigen lists: out of memory");
        return TD_ENOMEM;
    }
    return 0;
}

int backend_init(backend_t *b, const persist_t *ps)
{
    pthread_mutex_init(&b->sp_mu, NULL);
    pthread_mutex_init(&b->status_mu, NULL);
    b->status_cache = NULL;
    b->ps = *ps;
    b->sp = ps->sp;
    b->sp_version = ps->version;
    atomic_init(&b->bad_chunks, 0);
    atomic_init(&b->listening, false);
    if (pthread_key_create(&b->reader_key, reader_destructor) != 0)
        return TD_ENOMEM;
    char why[400];
    int rc = backend_eigen_json(engine_plant(b->engine), &b->eigen, why, sizeof why);
    if (rc)
        log_msg(LOG_ERR, "torsiond", "%s", why);
    return rc;
}

void backend_free(backend_t *b)
{
    /* the HTTP threads have ended (their readers went with them); this one's */
    drop_reader(b, TD_EIO);
    pthread_key_delete(b->reader_key);
    free(b->eigen);
    b->eigen = NULL;
    free(b->status_cache);
    b->status_cache = NULL;
    pthread_mutex_destroy(&b->sp_mu);
    pthread_mutex_destroy(&b->status_mu);
}
