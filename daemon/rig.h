/* The hub of rig mode: every transport (POST /api/v1/ingest, UDP, MQTT)
 * hands its parsed batches here. A batch updates the newest value of each
 * channel in the rig source (daemon/source.h: the controller acts on it at
 * its next period, before storage has committed it), feeds the monitor,
 * reports each unknown channel name once (log, event, counter, status), and
 * goes to storage through a function the daemon supplies (a synchronous
 * commit for HTTP, a queue for UDP and MQTT). Counters for status and
 * /metrics. Rules and counters: docs/rig.md.
 *
 * Channels: the map's list of our channels is the frame's channels in their
 * order (common/frame.h), then housing_rate_rads (SOURCE_RIG_RATE), as
 * config_channel_map builds it. Storage is given the samples of the frame's
 * channels only: housing_rate_rads is the controller's (frames do not store
 * it) and damping_cmd_Nspm is the engine's own command (stored from its
 * frames), so both are left out of what is stored and a rig's
 * damping_cmd_Nspm is counted as ignored.
 *
 * Threads: rig_accept and rig_ingest may run on any number of threads at
 * once (HTTP workers, the UDP listener, the MQTT client); the monitor is fed
 * under a mutex (it has one feeder), the unknown names under another.
 * Nothing here runs on the engine thread. */
#ifndef TORSION_RIG_H
#define TORSION_RIG_H

#include <stdbool.h>
#include <stddef.h>

#include "daemon/source.h"
#include "ingest/ingest.h"
#include "monitor/cm.h"
#include "monitor/monitor.h"

/* What storage did with a batch. */
typedef struct {
    size_t stored;       /* samples written (or, not waiting, queued) */
    size_t duplicates;   /* the store held the same channel, slot and value: kept once */
    size_t out_of_order; /* older than their channel's newest stored sample */
    size_t late;         /* for a second already finished: its chunk and rollups rewritten */
} rig_store_counts_t;

/* The daemon's way to storage: n samples (ch: frame channel index, t: the
 * rig's Unix s, v: our units), all or nothing. wait: return once they are
 * committed durably (HTTP: a 2xx only then); !wait: queue them and return
 * at once (UDP, MQTT). Returns 0 with *out filled (counts a queued batch
 * does not know yet are 0), or a negative code with why:
 *   TD_EBUSY      the writer cannot keep up: nothing stored (HTTP: 503, Retry-After)
 *   TD_ECONFLICT  a sample conflicts with a stored one (same slot, another value): 409
 *   TD_EFULL      disk full: 507;  TD_ENOTSUP  this build stores no samples: 501
 *   others        storage failed (TD_EIO, TD_ESTORAGE, ...)
 * Called from the transports' threads, several at once. */
typedef int (*rig_store_fn)(void *ctx, const ingest_sample_t *s, size_t n, bool wait,
                            rig_store_counts_t *out, char *why, size_t why_len);

/* An event for the record (writer_event): t Unix s, kind, message. Any thread, never
 * blocks for long. */
typedef void (*rig_event_fn)(void *ctx, double t, const char *kind, const char *message);

typedef struct {
    source_t *source;     /* from source_rig_create (borrowed); NULL: no newest values */
    monitor_t *monitor;   /* borrowed; NULL: none */
    cm_t *cm;             /* condition monitoring, fed the monitor's frames (borrowed; NULL: none) */
    const chanmap_t *map; /* borrowed: our channels as above (config_channel_map) */
    rig_store_fn store;   /* NULL: every batch answers TD_ENOTSUP */
    void *store_ctx;
    rig_event_fn event; /* NULL: none */
    void *event_ctx;
    /* parsing (rig_ingest): ingest_opts_t's window, sample limit and measurement */
    double max_future_s, max_past_s;
    size_t max_samples;      /* 0: INGEST_MAX_SAMPLES_DEFAULT */
    const char *measurement; /* copied; NULL or "": every line */
} rig_config_t;

typedef struct rig rig_t;

/* NULL with why when the configuration is bad (no map, a map whose
 * channels are not the frame's and SOURCE_RIG_RATE in that order) or out
 * of memory. The borrowed parts must outlive rig_destroy. */
rig_t *rig_create(const rig_config_t *cfg, char *why, size_t why_len);
void rig_destroy(rig_t *r); /* NULL accepted */

/* What became of one batch. */
typedef struct {
    size_t accepted;     /* samples of our channels (repeats within the batch kept once) */
    size_t stored;       /* of them, handed to storage and taken (rig_store_counts_t) */
    size_t duplicates;   /* repeats within the batch and those the store already held */
    size_t out_of_order; /* from the store */
    size_t late;         /* from the store */
    size_t ignored;      /* values of channels mapped to ignore, and a rig's damping_cmd_Nspm */
    size_t unknown;      /* values of unknown channels, dropped */
    int n_unknown;       /* their names (the parser's report: the first INGEST_UNKNOWN_LIST) */
    bool unknown_more;
    char unknown_names[INGEST_UNKNOWN_LIST][CHANMAP_NAME_MAX + 1];
} rig_result_t;

/* Takes a parsed batch (b and rep from ingest_parse through the hub's map;
 * neither retained): newest values, monitor, unknown names, then storage
 * (wait as for rig_store_fn). Returns 0 with *res (may be NULL), or the
 * store's code with why: the newest values and the monitor have taken the
 * batch all the same (the controller's latency comes first: docs/rig.md).
 * An empty batch is accepted without calling the store. */
int rig_accept(rig_t *r, const ingest_batch_t *b, const ingest_report_t *rep, bool wait,
               rig_result_t *res, char *why, size_t why_len);

/* Parses text[0..len) in fmt with the hub's map and options (now, Unix s:
 * the time of lines without a time stamp and the window's centre;
 * precision: line protocol's stamps) into *scratch (cleared first; the
 * caller's, reused across calls) and rig_accept's it. Returns 0 or the
 * parser's code (TD_EPARSE, TD_EINVAL, TD_ETOOBIG, TD_ENOMEM: nothing of the
 * text taken) or rig_accept's, with why. Every refusal is counted. */
int rig_ingest(rig_t *r, ingest_format_t fmt, const char *text, size_t len,
               ingest_precision_t precision, double now, bool wait, ingest_batch_t *scratch,
               rig_result_t *res, char *why, size_t why_len);

/* Counts a batch a transport refused before it was parsed (rc: TD_EMEDIA
 * for a Content-Type, TD_EINVAL for a bad ?precision=, ...). */
void rig_refused(rig_t *r, int rc);

/* Why batches were refused: the name (in status and /metrics) of each. */
#define RIG_REFUSALS(XX)                                                                           \
    XX(SYNTAX, "syntax")       /* TD_EPARSE: malformed text */                                     \
    XX(VALUE, "value")         /* TD_EINVAL, TD_ERANGE: NaN, limits, time window, ... */           \
    XX(TOO_LARGE, "too_large") /* TD_ETOOBIG: more samples than the limit */                       \
    XX(MEDIA, "media")         /* TD_EMEDIA: a Content-Type none of the three */                   \
    XX(CONFLICT, "conflict")   /* TD_ECONFLICT: another value in a stored slot */                  \
    XX(BUSY, "busy")           /* TD_EBUSY: the writer could not keep up */                        \
    XX(FULL, "disk_full")      /* TD_EFULL */                                                      \
    XX(NOT_STORED, "not_stored") /* TD_ENOTSUP: this build stores no samples */                    \
    XX(STORAGE, "storage")     /* any other failure of storage (or memory) */

typedef enum {
#define XX(id, name) RIG_REFUSED_##id,
    RIG_REFUSALS(XX)
#undef XX
        RIG_N_REFUSALS
} rig_refusal_t;

extern const char *const rig_refusal_names[RIG_N_REFUSALS];

/* The reason a code counts under. */
rig_refusal_t rig_refusal_of(int rc);

#define RIG_UNKNOWN_MAX 64 /* distinct unknown names kept for status; more are counted */

typedef struct {
    unsigned long batches;  /* accepted (taken by storage, or empty) */
    unsigned long samples;  /* in them */
    unsigned long stored, duplicates, out_of_order, late, ignored;
    unsigned long unknown;  /* values of unknown channels, dropped */
    unsigned long refused[RIG_N_REFUSALS];  /* batches, by reason */
    unsigned long refused_samples;          /* parsed samples in the refused batches */
    unsigned long dropped;  /* of the refused, batches not waited for (UDP, MQTT) */
    unsigned long dropped_samples;
    unsigned long updates;  /* newest values replaced in the rig source */
    double newest_t;        /* Unix s of the newest sample taken (NaN: none) */
    int n_unknown_names;    /* distinct unknown names seen (all of them) */
    int n_listed;           /* of them, listed below (at most RIG_UNKNOWN_MAX) */
    char unknown_names[RIG_UNKNOWN_MAX][CHANMAP_NAME_MAX + 1];
} rig_stats_t;

/* A consistent copy of the counters. Any thread. */
void rig_stats(rig_t *r, rig_stats_t *st);

#endif
