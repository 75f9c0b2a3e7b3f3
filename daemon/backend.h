/* The daemon's side of the HTTP API (api/api.h): status, setpoints with
 * ETag, scenarios, history, events, audit, eigen, metrics, readiness, built
 * from the engine's snapshots, the writer's queues and read-only store
 * connections. */
#ifndef TORSION_BACKEND_H
#define TORSION_BACKEND_H

#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>

#include "api/api.h"
#include "common/buf.h"
#include "daemon/cmdout.h"
#include "daemon/engine.h"
#include "daemon/mqttd.h"
#include "daemon/persist.h"
#include "daemon/rig.h"
#include "daemon/udp.h"
#include "daemon/writer.h"
#include "daemon/cmstore.h"
#include "monitor/cm.h"
#include "monitor/monitor.h"

#define BACKEND_SYNC_TIMEOUT_S 5.0 /* a change waits this long for storage to take it */
#define BACKEND_SUBMIT_S       1.0 /* and this long for the engine to take it, once recorded */

typedef struct {
    engine_t *engine;
    writer_t *writer;
    monitor_t *monitor; /* the figures derived from the frames (borrowed) */
    cm_t *cm;           /* condition monitoring (borrowed; NULL: off) */
    const lin_result_t *cm_modes; /* the model's linearised modes (borrowed; NULL: none) */
    const cmstore_base_t *cm_base; /* where the damage is counted from (borrowed; NULL: cm off) */
    /* rig mode (borrowed; NULL in the simulation): the hub, its UDP listener and the
     * command out (each NULL when not configured) */
    rig_t *rig;
    udp_t *udp;
    cmdout_t *cmdout;
    mqttd_t *mqtt; /* MQTT (either mode; borrowed): NULL when off */
    api_t *api; /* set once listening (for its stats) */
    char db_path[256];
    bool crashed;          /* the previous run did not shut down cleanly */
    double Mn;             /* rated torque for the normalised figures, N m */
    pthread_mutex_t sp_mu; /* serialises setpoint changes (ETag check, record, submit) */
    setpoints_t sp;        /* the set in force: the last one recorded in the file */
    uint64_t sp_version;   /* its version in the file (the ETag's) */
    persist_t ps;          /* the file's id and time base (set by backend_init) */
    _Atomic unsigned long bad_chunks; /* damaged chunks and rollup rows skipped by history */
    char *eigen;           /* the running plant's modes as JSON, computed once */
    pthread_mutex_t status_mu;
    char *status_cache; /* the last status document and when it was built */
    double status_at;
    _Atomic bool listening;
    pthread_key_t reader_key; /* each HTTP thread's store reader */
} backend_t;

/* Fills *be with the callbacks over b (which must outlive the server). */
void backend_bind(backend_t *b, api_backend_t *be);

/* The alarms' part (daemon/backend_alarms.c): its callbacks into *be;
 * status.alarms (the ids of the raised alarms) and
 * status.alarms_unacknowledged (those waiting for an acknowledgement) into
 * the status object o; the torsiond_alarm_* families into the metrics text. */
struct cJSON;
void backend_bind_alarms(backend_t *b, api_backend_t *be);
void backend_alarms_status(backend_t *b, struct cJSON *o);
void backend_alarms_metrics(backend_t *b, buf_t *o);

/* The calling thread's store reader (opened on first use, closed with the
 * thread), NULL with why; backend_drop_reader closes it after a failure rc
 * that says the connection is bad (the next use opens a fresh one). */
store_reader_t *backend_reader(backend_t *b, char *why, size_t why_len);
void backend_drop_reader(backend_t *b, int rc);

/* Condition monitoring's part (daemon/backend_cm.c): GET /api/v1/fatigue and
 * /api/v1/spectrum into *be; status.fatigue (compact: the largest damage and
 * rate and their sections; null when off) into o; the torsiond_fatigue_* and
 * torsiond_mode_* families into the metrics text. */
void backend_bind_cm(backend_t *b, api_backend_t *be);
void backend_cm_status(backend_t *b, struct cJSON *o);
void backend_cm_metrics(backend_t *b, buf_t *o);

/* Starts condition monitoring for plant p as simulated with sim, frames at
 * fs_hz: the linearised modes at the nominal operating point (per-actuator
 * damping c_min; LAPACK: off the engine thread) into *modes (malloc'd, the
 * caller frees; NULL when the model refuses the plant: then nothing is
 * tracked, and why says so in *note), the first CM_MAX_TRACK of them worth
 * tracking as targets, densities over window_s with segment samples. The
 * cm_t or NULL with why (a bad window or segment, out of memory).
 * damage_offset: per section of p, added to the damage (copied; NULL: 0;
 * daemon/cmstore.h's offsets). */
cm_t *backend_cm_create(const plant_t *p, const sim_config_t *sim, double fs_hz, double window_s,
                        int segment, double baseline_s, lin_result_t **modes, char *note,
                        size_t note_len, char *why, size_t why_len, const double *damage_offset);

/* A recorded setpoint change from old to now: a change of the damping mode,
 * or of the constant mode's damping, moves the coupled modes (docs/spectrum.md
 * §6: about +2 % for mode 1 from off to semi-active), so the tracked modes'
 * baseline is learned anew (cm_baseline_learn; logged). No-op without cm. */
void backend_cm_setpoints(backend_t *b, const setpoints_t *old, const setpoints_t *now);

/* The tracked modes' baseline in the file (docs/spectrum.md §6): the value
 * BACKEND_CM_BASELINE_KEY holds JSON {"t": frame time, "model_hz": [...],
 * "freq_hz": {"<channel>": [per mode, null: none], ...}}.
 * backend_cm_baseline_json: that text of b (malloc'd; NULL out of memory).
 * backend_cm_baseline_parse: text into *out, 0; TD_EPARSE or TD_EINVAL with
 * why (not JSON, a field missing or of the wrong type, more modes than
 * CM_MAX_TRACK). Pure, any thread. */
#define BACKEND_CM_BASELINE_KEY "mode_baseline"
char *backend_cm_baseline_json(const cm_baseline_t *b);
int backend_cm_baseline_parse(const char *text, cm_baseline_t *out, char *why, size_t why_len);

/* Before the first frame is fed: takes stored (the file's value, "" when it
 * has none) as cm's baseline when it belongs to cm's modes (note says what
 * happened: restored, or why it is learned anew), and has every baseline
 * that learning fixes from now on stored with writer_commit_sync on w (the
 * feeder's thread; a failure is logged, the baseline kept in memory). */
void backend_cm_baseline_keep(cm_t *cm, writer_t *w, const char *stored, char *note,
                              size_t note_len);

/* The answer to a recorded change that storage refused (writer_commit_sync's
 * code rc): *err filled, its code returned. */
int backend_storage_refused(backend_t *b, int rc, api_error_t *err);

/* The natural modes of plant p below 200 Hz, hybrid model, rigid and elastic
 * housing, as the JSON of GET /api/v1/model/eigen into *out (malloc'd, the
 * caller frees). 0, or TD_ERANGE (the model refuses the plant: shafts too
 * stiff for it), TD_ENOCONV, TD_ELAPACK, TD_ENOMEM with why ("api: the
 * modes GET /api/v1/model/eigen lists (hybrid model, rigid housing): hybrid:
 * mode 1 at 4.94 Hz not resolved at working precision: ..."). Pure;
 * preflight runs it so that a start refuses such a plant before it opens
 * the database. */
int backend_eigen_json(const plant_t *p, char **out, char *why, size_t why_len);

/* Initialises the fields that need work (eigen JSON, mutex); the setpoints
 * in force, their version and the file's id and time base come from ps
 * (persist_save has recorded them). 0 or negative (the reason logged). */
int backend_init(backend_t *b, const persist_t *ps);
void backend_free(backend_t *b);

/* Parses a setpoints JSON object (NUL-terminated text) over *sp: a partial
 * update, fields not given keep their values. The text goes through
 * json_parse_strict (common/json.h), so trailing data, duplicate keys, a
 * BOM, NUL escapes and the like are refused. Returns 0; TD_EPARSE when the
 * text is no strict JSON object ("setpoints: byte 16: trailing data ...",
 * "setpoints.load.k: given twice"); TD_EINVAL for a bad field
 * ("setpoints.epsilon: must be a number", "setpoints.colour: unknown
 * field"); TD_ENOMEM. Ranges are the engine's to check
 * (engine_check_setpoints). Pure: no locks, no I/O (fuzzable). */
int backend_parse_setpoints(const char *json, setpoints_t *sp, char *why, size_t why_len);

/* Parses a scenario body, {"action": "startup"} and/or {"load": {...}}:
 * *startup says whether the action was given, *load whether a load was,
 * and the load's fields (k, a, kind, seed) are applied over *sp as
 * backend_parse_setpoints would. Strict JSON as above; messages name
 * "scenario": "scenario.action: must be \"startup\"", "scenario.load.k:
 * must be a number", "scenario.colour: unknown field". Returns 0,
 * TD_EPARSE, TD_EINVAL or TD_ENOMEM; on failure *startup and *load are
 * false (*sp may be partly updated). Pure (fuzzable). */
int backend_parse_scenario(const char *json, setpoints_t *sp, bool *startup, bool *load, char *why,
                           size_t why_len);

/* The answer to an accepted POST /api/v1/ingest (malloc'd JSON; NULL when
 * out of memory):
 *   {"accepted": n, "stored": n, "duplicates": n, "out_of_order": n, "late": n,
 *    "ignored": n, "unknown": n, "unknown_names": ["..."], "unknown_more": false}
 * Pure. */
char *backend_ingest_json(const rig_result_t *res);

/* GET /api/v1/command from a snapshot (malloc'd JSON; NULL when out of
 * memory): {"seq", "t", "damping_Nspm", "mode", "fallback", "reason",
 * "sample_t", "ctl_t", "source"}; reason is the controller's last bad
 * measurement ("" if none), sample_t null before the first sample. Pure. */
char *backend_command_json(const engine_snapshot_t *s);

/* Rig mode: what a setpoint change may not touch, the rig's own load and
 * pace: 0, or TD_ECONFLICT with why ("setpoints.load: the rig's load and
 * start-ups are the rig's (source = rig)", "setpoints.speed_factor: the rig
 * runs in real time (source = rig)"). Pure. */
int backend_rig_setpoints_check(const setpoints_t *old, const setpoints_t *sp, char *why,
                                size_t why_len);

#endif
