/* What torsiond keeps in its database across restarts, and what a start may
 * do with the file: the setpoints in force with a version that only grows
 * (the ETag's), and the kind of time the file holds, wall clock (runs at
 * speed <= 1) or simulated (runs at speed > 1), so that a run faster than
 * real time never leaves the file ahead of the wall clock for a real-time
 * run. Rules: docs/operations.md, "Restarts and the database".
 *
 * Used by main on the open store before the writer starts (persist_load,
 * persist_use_config, persist_save: the store's one thread then), by
 * preflight before the store is opened (persist_check_probe), and by the
 * backend for setpoint changes (persist_etag, persist_check_speed,
 * persist_diff, persist_setpoints_text). The last five are pure: any
 * thread. */
#ifndef TORSION_PERSIST_H
#define TORSION_PERSIST_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "daemon/engine.h"
#include "storage/store.h"

#define PERSIST_TIME_BASE_KEY "time_base" /* the file's value: "wall" or "simulated" */
#define PERSIST_AHEAD_S  1.0 /* a real-time start accepts a newest sample this far ahead, s */
#define PERSIST_CHANGES  8   /* top-level fields of a set (persist_diff's bound) */
#define PERSIST_TEXT_MAX 160 /* a field's value as JSON text */

typedef enum { PERSIST_TIME_WALL = 0, PERSIST_TIME_SIMULATED = 1 } persist_time_t;

typedef struct {
    setpoints_t sp;     /* what the engine starts with */
    setpoints_t config; /* the configuration's set */
    setpoints_t stored; /* the file's set as stored (valid when has_stored) */
    bool has_stored;    /* the file holds a readable set */
    bool restored;      /* sp is the file's set (with the configuration's speed factor) */
    uint64_t version;   /* of the file's set, 0 when it has none */
    persist_time_t time_base;
    bool time_base_known; /* recorded in the file (else persist_save records it) */
    char db_id[24];       /* store_id */
    double newest;        /* the file's newest sample, Unix s (-INFINITY: none) */
    double epoch_min;     /* frames are stamped after this (engine_config_t.epoch_min) */
    char note[320];       /* what persist_load or persist_use_config decided that the log
                           * should say ("" when nothing) */
} persist_t;

/* Reads what the file holds and decides how a run at config->speed_factor
 * may use it, now being the wall clock (Unix s):
 * - speed <= 1 (frames stamped with the wall clock): refused when the file
 *   holds simulated time, or when its newest sample is more than
 *   PERSIST_AHEAD_S ahead of now;
 * - speed > 1: refused when the file holds wall-clock time;
 * - a file that does not say (new, or from an older build): simulated when
 *   its newest sample is ahead of now, wall clock when it has samples that
 *   are not, else the kind of this run.
 * A refusal returns TD_ECONFLICT with why naming the file, its newest
 * sample, how far ahead it is, and what to do. Then the stored setpoints,
 * if any, become p->sp with the configuration's speed factor (an unreadable
 * stored set is replaced by the configuration's, said in p->note). 0, or
 * another negative code with why. */
int persist_load(persist_t *p, store_t *st, const char *db_path, const setpoints_t *config,
                 double now, char *why, size_t why_len);

/* persist_load's time-base rule on what store_probe found in the file
 * (probe->newest, and the value of PERSIST_TIME_BASE_KEY, which the probe
 * must have been asked for): 0 when a run at speed_factor may use the file
 * now, else TD_ECONFLICT with persist_load's message. Reads nothing else,
 * writes nothing: --check-config says with it what the start would refuse.
 * Pure, any thread. */
int persist_check_probe(const store_probe_t *probe, const char *db_path, double speed_factor,
                        double now, char *why, size_t why_len);

/* The engine refused p->sp (why_engine, e.g. a stored value outside the
 * plant's limits): the configuration's set is used instead (p->note says
 * so). */
void persist_use_config(persist_t *p, const char *why_engine);

/* Records in the file, durably, the set the engine starts with when it is
 * not what the file holds: the set with version + 1, one audit row per
 * changed field (client "torsiond", token NULL), and the time base when it
 * was not recorded. Nothing when all is as stored. 0 or a store code with
 * why. */
int persist_save(persist_t *p, store_t *st, char *why, size_t why_len);

/* The ETag of version v of the setpoints: "sp-<first 8 digits of the file's
 * id>-<v>", quoted, unique across restarts and files. */
void persist_etag(const persist_t *p, uint64_t version, char *out, size_t len);

/* Whether a speed factor may be put in force on this file: 0, or
 * TD_ECONFLICT with "setpoints.speed_factor: ..." in why when it is on the
 * other side of 1 from the file's time base. */
int persist_check_speed(const persist_t *p, double speed_factor, char *why, size_t why_len);

/* A changed field: its name and its old and new values as JSON text. */
typedef struct {
    char field[32];
    char old_v[PERSIST_TEXT_MAX], new_v[PERSIST_TEXT_MAX];
} persist_change_t;

/* The fields whose JSON differs from a to b into out[PERSIST_CHANGES], in
 * the order of the document; returns how many (0: the same set), or
 * TD_ENOMEM. */
int persist_diff(const setpoints_t *a, const setpoints_t *b, persist_change_t *out);

/* The set as the JSON object of GET /api/v1/setpoints (malloc'd; NULL: no
 * memory). */
char *persist_setpoints_text(const setpoints_t *sp);

#endif
