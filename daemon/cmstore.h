/* Condition monitoring's figures kept in the database (docs/fatigue.md,
 * "Since a date, across restarts"): every store_s of frame time the
 * published figures of monitor/cm.h go to the writer as rows of named
 * series (storage/store.h, store_cm_put):
 *   fatigue.<section>.damage             cumulative damage, with the residue
 *   fatigue.<section>.damage_closed      cumulative damage of closed cycles
 *   fatigue.<section>.damage_rate_per_h  1/h (NULL before two evaluations)
 *   mode.<channel>.<k>.freq_hz           tracked mode k (1, 2) of the channel
 *   mode.<channel>.<k>.damping_ratio     (both NULL while not found)
 * The damage series hold the damage counted by this database since its
 * first record (the "absolute" damage A), whatever fatigue_since says; the
 * figures shown (cm's damage) are the damage since fatigue_since:
 *   cm's damage = A - base, shown = cm's damage + initial
 * where base is A at the date (cmstore_base_load) and initial the damage
 * consumed before the records (fatigue_initial.<section>), added only where
 * the figures are shown: a large initial added to A's 1e-20 and taken off
 * again would round A away. So a restart resumes A
 * from its newest row (the damage survives a kill -9 but for at most one
 * store_s), and a changed date only moves base.
 *
 * Threads: cmstore_base_load at start, before the monitor thread; the
 * poller (cmstore_poll) on one thread (the monitor thread), reading cm's
 * published figures and queueing rows with writer_cm: never the engine. */
#ifndef TORSION_CMSTORE_H
#define TORSION_CMSTORE_H

#include <stddef.h>

#include "daemon/writer.h"
#include "model/plant.h"
#include "monitor/cm.h"

#define CMSTORE_NOTE_MAX 200

/* Where the damage is counted from, fixed for a run. */
typedef struct {
    double since;                /* fatigue_since, Unix s (NaN: not configured) */
    double counted_from;         /* Unix s the damage shown is counted from */
    char note[CMSTORE_NOTE_MAX]; /* why counted_from is not since ("" when it is) */
    int n_sections;
    double base[PLANT_MAX_SECTIONS];    /* A at counted_from */
    double initial[PLANT_MAX_SECTIONS]; /* consumed before the records (fatigue_initial): added
                                         * where the figures are shown, never stored */
    double offset[PLANT_MAX_SECTIONS];  /* cm_config_t.damage_offset: A's newest row - base */
    double resumed_t;                   /* time of the newest damage row at start (NaN: none) */
} cmstore_base_t;

/* The series name of a section's (kind "fatigue") or a channel's mode
 * (kind "mode", field "<k>.freq_hz") figure into out[STORE_CM_NAME_MAX]:
 * "<kind>.<name>.<field>", characters of name outside [A-Za-z0-9_-]
 * replaced by '_'. */
void cmstore_series(char *out, const char *kind, const char *name, const char *field);

/* Reads the newest and the first damage rows of each section of p in the
 * database at db_path (a reader of its own, closed before it returns) and
 * sets *out for a run starting at now (Unix s: the frame time the run
 * starts at) with since (Unix s, NaN: not configured):
 *   no since             counted from the first record (now: none yet)
 *   since <= the first   counted from the first record, note says so
 *   inside the records   counted from the newest row at or before since
 *   after the newest     counted from since, or from now when since is
 *                        later (in the future: note says so; a restart
 *                        after the date counts from it)
 * initial (per section of p, copied into out; NULL: 0) is for the display.
 * 0, or a negative code with why (the database cannot be read). */
int cmstore_base_load(const char *db_path, const plant_t *p, double since, double now,
                      const double *initial, cmstore_base_t *out, char *why, size_t why_len);

typedef struct cmstore cmstore_t;

/* The poller of cm (borrowed) into w (borrowed) every store_s (>= 1) of
 * frame time, with b's bases (copied). NULL when out of memory. */
cmstore_t *cmstore_create(cm_t *cm, writer_t *w, const cmstore_base_t *b, double store_s);
void cmstore_destroy(cmstore_t *c); /* NULL accepted */

/* Queues the rows of the newest evaluation when it is the first one seen or
 * lies in a later store_s period than the last stored; returns the number
 * of rows queued (0: nothing due) or a negative code (writer_cm's). */
int cmstore_poll(cmstore_t *c);

#endif
