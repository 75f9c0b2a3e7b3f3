/* The checks a start of torsiond runs before it opens the database: engine
 * CPU, engine configuration, API (token file, static files, address, port),
 * database path, and an existing database's own verdicts (read only).
 * Shared by the start and --check-config. */
#define _GNU_SOURCE /* sched_getaffinity, CPU_ISSET */
#include "daemon/preflight.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "common/buf.h"
#include "common/err.h"
#include "common/log.h"
#include "daemon/backend.h"
#include "daemon/mqttd.h"
#include "daemon/persist.h"

int preflight_cpu(int cpu, char *why, size_t why_len)
{
    cpu_set_t set;
    if (cpu >= 0 && sched_getaffinity(0, sizeof set, &set) == 0 && cpu < CPU_SETSIZE &&
        CPU_ISSET(cpu, &set))
        return 0;
    td_why(why, why_len, "engine_cpu: CPU %d is not one this process may run on (%ld online)", cpu,
           sysconf(_SC_NPROCESSORS_ONLN));
    return TD_EINVAL;
}

/* The directory part of path ("." without a '/', "/" for "/x"); false when
 * it does not fit. */
static bool dir_of(const char *path, char *dir, size_t len)
{
    const char *slash = strrchr(path, '/');
    if (!slash)
        return (size_t)snprintf(dir, len, ".") < len;
    size_t n = slash == path ? 1 : (size_t)(slash - path);
    if (n >= len)
        return false;
    memcpy(dir, path, n);
    dir[n] = '\0';
    return true;
}

/* Whether this process can create files in dir: 0, or TD_EINVAL with why
 * (lead, then the reason). It creates and removes one, the kernel's own
 * answer: permission bits are not (root passes them, yet cannot create
 * files in /proc or on a read-only mount). */
static int writable_dir(const char *dir, const char *lead, char *why, size_t why_len)
{
    struct stat st;
    int e = stat(dir, &st) != 0 ? errno : !S_ISDIR(st.st_mode) ? ENOTDIR : 0;
    if (e) {
        td_why(why, why_len, "%sdirectory %s: %s", lead, dir, strerror(e));
        return TD_EINVAL;
    }
    char probe[PATH_MAX];
    int fd = -1;
    if ((size_t)snprintf(probe, sizeof probe, "%s/.torsiond-probe-XXXXXX", dir) >= sizeof probe)
        errno = ENAMETOOLONG;
    else
        fd = mkstemp(probe);
    if (fd < 0) {
        td_why(why, why_len,
               "%sdirectory %s: cannot create files there (%s); SQLite needs the database "
               "and its -wal and -shm files there",
               lead, dir, strerror(errno));
        return TD_EINVAL;
    }
    close(fd);
    unlink(probe);
    return 0;
}

int preflight_db(const char *path, char *why, size_t why_len)
{
    char dir[PATH_MAX], parent[PATH_MAX];
    if (!path || !*path || !dir_of(path, dir, sizeof dir)) {
        td_why(why, why_len, "db: '%s': not a usable path", path ? path : "");
        return TD_EINVAL;
    }
    struct stat st;
    if (stat(dir, &st) != 0 && errno == ENOENT) {
        /* the start creates one missing level (main.c) */
        char lead[PATH_MAX + 64];
        snprintf(lead, sizeof lead, "db: directory %s does not exist and cannot be created: ", dir);
        if (!dir_of(dir, parent, sizeof parent)) {
            td_why(why, why_len, "%spath too long", lead);
            return TD_EINVAL;
        }
        return writable_dir(parent, lead, why, why_len);
    }
    if (writable_dir(dir, "db: ", why, why_len))
        return TD_EINVAL;
    static const char *const suffix[] = {"", "-wal", "-shm"};
    for (size_t i = 0; i < sizeof suffix / sizeof suffix[0]; i++) {
        char f[PATH_MAX + 8];
        snprintf(f, sizeof f, "%s%s", path, suffix[i]);
        if (stat(f, &st) != 0) {
            if (errno == ENOENT)
                continue;
            td_why(why, why_len, "db: %s: %s", f, strerror(errno));
            return TD_EINVAL;
        }
        if (!S_ISREG(st.st_mode)) {
            td_why(why, why_len, "db: %s: not a regular file", f);
            return TD_EINVAL;
        }
        /* opening changes nothing; it is the kernel's own answer */
        int fd = open(f, O_RDWR | O_CLOEXEC | O_NOCTTY | O_NONBLOCK);
        if (fd < 0) {
            td_why(why, why_len, "db: %s: cannot be opened for reading and writing: %s", f,
                   strerror(errno));
            return TD_EINVAL;
        }
        close(fd);
    }
    return 0;
}

void preflight_store_config(const config_t *cfg, store_config_t *sc)
{
    *sc = (store_config_t){.path = cfg->db,
                           .n_channels = FRAME_N_CHANNELS,
                           .channels = frame_channel_names,
                           .units = frame_channel_units,
                           .rate_hz = 1000.0,
                           .retention_raw_s = cfg->retention_raw_s,
                           .retention_1s_s = cfg->retention_1s_s,
                           .retention_1m_s = cfg->retention_1m_s,
                           .retention_cm_s = cfg->retention_cm_s};
}

/* A rig's clock may run ahead of ours by up to ingest_max_future_s, and its
 * samples are stored at its time stamps: the time-base rule allows for it. */
double time_base_slack(const config_t *cfg)
{
    return strcmp(cfg->source, "rig") ? 0 : cfg->ingest_max_future_s;
}

int preflight_database(const store_config_t *sc, double speed_factor, double now, char *why,
                       size_t why_len)
{
    char w[768] = "";
    store_probe_t pr;
    int rc = store_probe(sc, PERSIST_TIME_BASE_KEY, &pr, w, sizeof w);
    if (!rc && pr.exists)
        rc = persist_check_probe(&pr, sc->path, speed_factor, now, w, sizeof w);
    if (!rc)
        return 0;
    td_why(why, why_len, "storage: %s", w);
    return rc == TD_EBUSY || rc == TD_ENOMEM || rc == TD_EIO ? rc : TD_ECONFLICT;
}

int preflight_run(const config_t *cfg, const engine_config_t *ec, api_t **api, char *why,
                  size_t why_len)
{
    *api = NULL;
    int rc;
    if (cfg->engine_cpu >= 0 && (rc = preflight_cpu(cfg->engine_cpu, why, why_len)) < 0)
        return rc;
    bool rig = !strcmp(cfg->source, "rig");
    if (rig && ec->initial.speed_factor != 1) {
        td_why(why, why_len, "speed: must be 1 with source = rig (a rig runs in real time), got %g",
               ec->initial.speed_factor);
        return TD_EINVAL;
    }
    if (!rig && cfg->udp_listen[0]) {
        td_why(why, why_len,
               "udp_listen: only with source = rig (the simulation takes no "
               "measurements)");
        return TD_EINVAL;
    }
    if ((rc = mqttd_check(cfg, why, why_len)) < 0) /* MQTT's keys and files, no connection */
        return rc;
    engine_config_t pc = *ec; /* the probe's: a source of its own */
    if (rig && !(pc.source = source_rig_create(why, why_len)))
        return TD_ENOMEM;
    pc.rig = rig;
    engine_t *probe = engine_create(&pc, why, why_len);
    if (!probe)
        return TD_EINVAL;
    /* the site's damping limits against this plant's actuator */
    rc = engine_set_site_limits(probe, cfg->damping_min_Nspm, cfg->damping_max_Nspm, why, why_len);
    engine_destroy(probe);
    if (rc < 0)
        return rc;
    if ((rc = preflight_fatigue_initial(cfg, ec->plant, NULL, why, why_len)) < 0)
        return rc;
    char *eigen = NULL; /* the API's list of modes, which the start computes too */
    rc = backend_eigen_json(ec->plant, &eigen, why, why_len);
    free(eigen);
    if (rc < 0)
        return rc;

    api_config_t ac;
    api_config_default(&ac);
    ac.bind = cfg->bind;
    ac.port = cfg->port;
    ac.token_file = cfg->token_file[0] ? cfg->token_file : NULL;
    ac.static_dir = cfg->static_dir[0] ? cfg->static_dir : NULL;
    ac.protect_reads = cfg->protect_reads;
    ac.timeout_s = cfg->http_timeout_s;
    ac.request_timeout_s = cfg->http_request_timeout_s;
    ac.max_ingest_body = (size_t)cfg->ingest_max_body_mb << 20;
    if ((rc = api_open(&ac, api, why, why_len)) < 0)
        return rc;
    store_config_t sc;
    preflight_store_config(cfg, &sc);
    struct timespec now;
    clock_gettime(CLOCK_REALTIME, &now);
    if ((rc = preflight_db(cfg->db, why, why_len)) < 0 ||
        (rc = preflight_database(&sc, ec->initial.speed_factor,
                                 now.tv_sec + 1e-9 * now.tv_nsec + time_base_slack(cfg), why,
                                 why_len)) < 0) {
        api_stop(*api);
        *api = NULL;
        return rc;
    }
    if (!ac.token_file)
        log_msg(LOG_WARNING, "api", "no token_file: every write is refused (401)%s",
                ac.protect_reads ? ", and with protect_reads every read but /livez, /readyz "
                                   "and the dashboard's files"
                                 : "");
    return 0;
}

int preflight_fatigue_initial(const config_t *cfg, const plant_t *p, double *out, char *why,
                              size_t why_len)
{
    for (int i = 0; out && i < p->n_sections; i++)
        out[i] = 0;
    for (int k = 0; k < cfg->n_initial; k++) {
        const config_initial_t *e = &cfg->initial[k];
        int i = 0;
        while (i < p->n_sections && strcmp(p->sections[i].name, e->section))
            i++;
        if (i == p->n_sections) {
            buf_t m = BUF_INIT;
            for (int j = 0; j < p->n_sections; j++)
                buf_printf(&m, "%s%s", j ? ", " : "", p->sections[j].name);
            td_why(why, why_len, "%s%s: the plant has no section %s (it has %s)",
                   CONFIG_INITIAL_PREFIX, e->section, e->section,
                   buf_str(&m) ? buf_str(&m) : "none");
            buf_reset(&m);
            return TD_EINVAL;
        }
        if (out)
            out[i] = e->damage;
    }
    return 0;
}

int preflight_exit_status(int rc)
{
    if (rc == 0)
        return 0;
    return rc == TD_EBUSY || rc == TD_EUNAVAIL || rc == TD_ENOMEM || rc == TD_EIO ||
                   rc == TD_ECONFLICT
               ? 1
               : 2;
}
