/* What a start of torsiond can refuse, checked in one place before the
 * database is opened for writing, so that a refused start leaves no trace
 * (no file, no "crashed" marker, no write to an existing file): the real
 * start and --check-config run the same code. The order and the exit
 * statuses are in docs/operations.md ("Start"). */
#ifndef TORSION_PREFLIGHT_H
#define TORSION_PREFLIGHT_H

#include <stddef.h>

#include "api/api.h"
#include "daemon/config.h"
#include "daemon/engine.h"
#include "storage/store.h"

/* 0 when this process may run on cpu, else TD_EINVAL with why
 * ("engine_cpu: CPU 1023 is not one this process may run on (2 online)"). */
int preflight_cpu(int cpu, char *why, size_t why_len);

/* Whether this process can use path as its database: the directory exists,
 * or is missing with a parent directory this process can create files in
 * (the start creates it, one level); files can be created in the directory
 * (SQLite keeps its -wal and -shm files beside the database); the file and
 * its -wal and -shm, where they exist, are regular files that open for
 * reading and writing. "Can create" is asked of the kernel by creating and
 * removing an empty probe file (".torsiond-probe-XXXXXX"), so it holds for
 * root too, whom permission bits do not stop but /proc, a read-only mount or
 * a path through a regular file do. Nothing else is created or changed; the
 * database is not opened. Returns 0, or TD_EINVAL with why ("db: ..."). */
int preflight_db(const char *path, char *why, size_t why_len);

/* The store a start of cfg opens: cfg->db, the frame's channels, 1 kHz,
 * cfg's retention, the default check budget (the names are static). */
void preflight_store_config(const config_t *cfg, store_config_t *sc);

/* cfg's fatigue_initial.<section> entries against p's sections: each names
 * one, else TD_EINVAL with why naming the key and the sections there are.
 * out (NULL: not filled): per section of p, its entry's damage or 0. */
int preflight_fatigue_initial(const config_t *cfg, const plant_t *p, double *out, char *why,
                              size_t why_len);

/* What an existing database at sc->path says of a run at speed_factor, now
 * being the wall clock (Unix s), found without writing anything: store_probe
 * (another process holds it; damaged; a schema version this build does not
 * read; another rate or channel list: store_open's verdicts, with its
 * quick_check and budget) and persist_check_probe (its time base against
 * this speed: persist_load's verdict). 0 when a start may use the file, or
 * there is none yet; else the refusal with the start's own message,
 * prefixed as the start logs it ("storage: database x.db is in use by
 * another process (pid 4242 holds x.db.lock): ..."), and TD_EBUSY (another
 * process holds it), TD_ENOMEM or TD_EIO (it cannot be read now), or
 * TD_ECONFLICT for every verdict on the file itself: the start's exit
 * status is 1 for each (preflight_exit_status). */
int preflight_database(const store_config_t *sc, double speed_factor, double now, char *why,
                       size_t why_len);

/* Everything a start can refuse, in the start's order: the engine's CPU
 * (preflight_cpu), rig mode's rules (source = rig runs at speed 1;
 * udp_listen only with source = rig), MQTT's keys and files when it is on
 * (mqttd_check: no connection), the engine configuration (an engine
 * is built from ec, on a rig source of its own in rig mode, and freed), the fatigue_initial
 * entries against the plant's sections (preflight_fatigue_initial), the plant's modes the API
 * lists (backend_eigen_json), the API (api_open: token file, static_dir, bind address, the port
 * bound and listening), the database path (preflight_db) and, when the
 * database exists, its own verdicts on this run (preflight_database, on
 * preflight_store_config(cfg) at ec->initial.speed_factor). Starts no
 * thread and writes nothing: the database is only read, through a read-only
 * connection. On success *api is the opened API, listening but not served,
 * owned by the caller (api_serve or api_stop it), and a warning is logged
 * when no token file is configured. Returns 0, or the first refusal's code
 * with why: one message with one prefix, e.g. "tokens: /etc/torsiond/tokens:
 * No such file or directory". */
int preflight_run(const config_t *cfg, const engine_config_t *ec, api_t **api, char *why,
                  size_t why_len);

/* Seconds the database's newest sample may be ahead of the wall clock beyond
 * the time-base rule's own margin: a rig's clock may lead ours by up to
 * ingest_max_future_s (its samples keep their stamps); 0 for the simulation. */
double time_base_slack(const config_t *cfg);

/* The exit status of a start refused with rc: 1 (runtime failure) when a
 * resource is busy or short now and a later start may pass (TD_EBUSY: port
 * or database in use; TD_EUNAVAIL: the resolver cannot answer; TD_ENOMEM;
 * TD_EIO), or when the database refuses this run (TD_ECONFLICT, see
 * preflight_database: the status store_open and persist_load give a start),
 * 2 (bad configuration or input) for every other code; 0 for 0. */
int preflight_exit_status(int rc);

#endif
