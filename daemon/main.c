/* torsiond: runs the drive-train model with its MR damping controller in
 * real time (or, in rig mode, the controller on a test rig's measurements),
 * stores the time series in SQLite, serves REST/JSON and the dashboard.
 * Lifecycle: configuration, every check a start can fail (preflight.h; in
 * rig mode also the UDP socket and the command's target) before the
 * database is opened, then storage, engine, storage writer, the rig's hub
 * and UDP listener, the MQTT client (either mode: the ingest topic in rig
 * mode only), HTTP server, signals (SIGTERM/SIGINT: clean shutdown,
 * SIGHUP: reload), sd_notify (daemon/notify.h); the status document goes to
 * MQTT's status topic from this thread once a second. */
#define _GNU_SOURCE /* sched_getaffinity, CPU_SET */
#include <errno.h>
#include <math.h>
#include <sched.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "api/api.h"
#include "daemon/backend.h"
#include "daemon/cmdout.h"
#include "daemon/config.h"
#include "daemon/engine.h"
#include "daemon/mqttd.h"
#include "daemon/notify.h"
#include "daemon/preflight.h"
#include "daemon/rig.h"
#include "daemon/udp.h"
#include "ingest/chanmap.h"
#include "common/buf.h"
#include "common/log.h"
#include "common/version.h"
#include "daemon/persist.h"
#include "daemon/watch.h"
#include "daemon/writer.h"
#include "common/err.h"
#include "storage/store.h"

/* The calling thread, and the threads it starts from now on (storage writer,
 * HTTP), leave cpu to the engine when another CPU is allowed. */
static void keep_off_cpu(int cpu)
{
    cpu_set_t set;
    if (sched_getaffinity(0, sizeof set, &set))
        return;
    CPU_CLR(cpu, &set);
    if (CPU_COUNT(&set) > 0 && sched_setaffinity(0, sizeof set, &set) == 0)
        log_msg(LOG_INFO, "engine",
                "pinned to CPU %d; the other threads run on the other %d CPU(s)", cpu,
                CPU_COUNT(&set));
    else
        log_msg(LOG_INFO, "engine",
                "pinned to CPU %d, the only CPU allowed; the other threads share it", cpu);
}

/* Tells the service manager (daemon/notify.h); a failure is logged, never fatal. */
static void tell(const char *msg)
{
    char why[256];
    if (notify_send(msg, why, sizeof why) < 0)
        LOG_RATELIMITED(LOG_WARNING, "torsiond", "%s", why);
}

/* SIGHUP (docs/operations.md, "Reload"): the configuration file is read again
 * with the flags over it, as at the start. A file that is refused changes
 * nothing. Otherwise the token file is loaded again: a refused one keeps the
 * tokens in force. Keys whose new values only a start applies are named.
 * Connections and event streams stay open throughout. *running follows what
 * was applied. */
static void reload(config_t *running, const char *cfg_path, int argc, char **argv, api_t *api,
                   monitor_t *mon, engine_t *eng)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    char msg[96], why[1024];
    snprintf(msg, sizeof msg, "RELOADING=1\nMONOTONIC_USEC=%llu",
             (unsigned long long)now.tv_sec * 1000000ull + (unsigned long long)now.tv_nsec / 1000);
    tell(msg);
    config_t next;
    config_default(&next);
    const char *path = NULL;
    bool check, help;
    if ((cfg_path && config_load(&next, cfg_path, why, sizeof why)) ||
        config_args(&next, argc, argv, &path, &check, &help, why, sizeof why) ||
        config_check(&next, why, sizeof why)) {
        log_msg(LOG_ERR, "reload", "%s: nothing changed", why);
        tell("READY=1");
        return;
    }
    int n = api_reload_tokens(api, next.token_file[0] ? next.token_file : NULL, why, sizeof why);
    if (n < 0) {
        log_msg(LOG_ERR, "reload", "%s: the tokens in force are kept", why);
        snprintf(next.token_file, sizeof next.token_file, "%s", running->token_file);
    } else if (next.token_file[0]) {
        log_msg(LOG_NOTICE, "reload", "%d token(s) from %s", n, next.token_file);
    } else {
        log_msg(LOG_WARNING, "reload", "no token_file: every write is refused (401)");
    }
    /* the alarm definitions: a raised alarm whose id stays keeps its state */
    alarm_def_t defs[MONITOR_MAX_ALARMS];
    int nd = 0, kept = 0;
    if (config_alarm_defs(&next, defs, MONITOR_MAX_ALARMS, &nd, why, sizeof why) ||
        monitor_set_alarms(mon, defs, nd, &kept, why, sizeof why)) {
        log_msg(LOG_ERR, "reload", "%s: the alarms in force are kept", why);
    } else {
        log_msg(LOG_NOTICE, "reload", "%d alarm definition(s), %d of them kept their state", nd,
                kept);
        running->n_alarms = next.n_alarms;
        memcpy(running->alarms, next.alarms, sizeof running->alarms);
    }
    /* the site's damping limits: later setpoint changes are checked against them */
    if (engine_set_site_limits(eng, next.damping_min_Nspm, next.damping_max_Nspm, why,
                               sizeof why)) {
        log_msg(LOG_ERR, "reload", "%s: the setpoint limits in force are kept", why);
    } else {
        running->damping_min_Nspm = next.damping_min_Nspm;
        running->damping_max_Nspm = next.damping_max_Nspm;
    }
    /* the token file, the alarms and the setpoint limits are what a reload applies */
    const char *changed[64];
    size_t nc = config_diff(running, &next, changed, 64);
    buf_t list = BUF_INIT;
    for (size_t i = 0; i < nc && i < 64; i++)
        if (strcmp(changed[i], "token_file"))
            buf_printf(&list, "%s%s", list.len ? ", " : "", changed[i]);
    if (list.len)
        log_msg(LOG_NOTICE, "reload", "changed, applied at the next start: %s", buf_str(&list));
    buf_reset(&list);
    snprintf(running->token_file, sizeof running->token_file, "%s", next.token_file);
    tell("READY=1");
}

static double mono(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

#define RIG_STORE_TIMEOUT_S 5.0 /* an ingest request waits this long for its commit */

static double wall_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* The hub's way to storage (daemon/rig.h, rig_store_fn): the writer's
 * sample batches, waited for (HTTP: a 2xx only once they are committed) or
 * queued (UDP, MQTT). Our frame channels are the store's channels in the
 * same order. */
static int rig_store(void *ctx, const ingest_sample_t *s, size_t n, bool wait,
                     rig_store_counts_t *out, char *why, size_t why_len)
{
    *out = (rig_store_counts_t){0};
    store_sample_t *x = malloc((n ? n : 1) * sizeof *x);
    if (!x) {
        td_why(why, why_len, "ingest: out of memory for %zu samples", n);
        return TD_ENOMEM;
    }
    for (size_t i = 0; i < n; i++)
        x[i] = (store_sample_t){.t = s[i].t, .ch = s[i].ch, .v = s[i].v};
    int rc;
    if (wait) {
        store_insert_result_t res = {0};
        rc = writer_insert_sync(ctx, x, n, &res, RIG_STORE_TIMEOUT_S, why, why_len);
        if (rc == 0)
            *out = (rig_store_counts_t){res.stored, res.duplicates, res.out_of_order, res.late};
    } else {
        rc = writer_insert_async(ctx, x, n);
        if (rc == 0)
            out->stored = n;
        else
            td_why(why, why_len, "ingest: %s", td_strerror(rc));
    }
    free(x);
    return rc;
}

/* The hub's events go to the record as the engine's do. */
static void rig_event(void *ctx, double t, const char *kind, const char *message)
{
    writer_event(ctx, t, kind, message);
}

/* Alarm transitions (monitor thread, a rig's ingest threads, an HTTP
 * worker's acknowledgement) go to the record as events and to the log. */
static void alarm_event(void *ctx, const monitor_alarm_event_t *ev)
{
    if (ctx)
        writer_event(ctx, ev->t, ev->kind, ev->message);
    bool raise = !strcmp(ev->kind, "alarm_raise");
    log_msg(raise ? (ev->sev == ALARM_CRITICAL ? LOG_ERR : LOG_WARNING) : LOG_NOTICE, "alarm",
            "%s", ev->message);
}

/* Creates the database's directory if it is missing (one level). */
static void ensure_dir(const char *db)
{
    char dir[256];
    snprintf(dir, sizeof dir, "%s", db);
    char *slash = strrchr(dir, '/');
    if (!slash || slash == dir)
        return;
    *slash = '\0';
    if (mkdir(dir, 0750) != 0 && errno != EEXIST)
        log_msg(LOG_WARNING, "torsiond", "cannot create %s: %s", dir, strerror(errno));
}

int main(int argc, char **argv)
{
    config_t cfg;
    config_default(&cfg);
    char why[1024];
    const char *cfg_path = NULL;
    bool check = false, help = false;
    /* flags are applied twice: first to find --config, then over the file */
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--version")) {
            printf("torsiond %s\n", TD_VERSION);
            return 0;
        }
        if (!strcmp(argv[i], "--list-config-keys")) {
            for (size_t k = 0; config_key_name(k); k++)
                printf("%s\n", config_key_name(k));
            printf("%s<rig name>\n", CHANMAP_KEY_PREFIX);
            printf("alarm.<id>\n");
            printf("%s<section>\n", CONFIG_INITIAL_PREFIX);
            return 0;
        }
    }
    config_t scratch = cfg;
    if (config_args(&scratch, argc, argv, &cfg_path, &check, &help, why, sizeof why)) {
        fprintf(stderr, "torsiond: %s\n", why);
        return 2;
    }
    if (help) {
        fputs(config_usage, stdout);
        return 0;
    }
    if (cfg_path && config_load(&cfg, cfg_path, why, sizeof why)) {
        fprintf(stderr, "torsiond: %s\n", why);
        return 2;
    }
    if (config_args(&cfg, argc, argv, &cfg_path, &check, &help, why, sizeof why) ||
        config_check(&cfg, why, sizeof why)) {
        fprintf(stderr, "torsiond: %s\n", why);
        return 2;
    }
    log_set_level(cfg.log_level);
    alarm_def_t alarm_defs[MONITOR_MAX_ALARMS];
    int n_alarm_defs = 0;
    if (config_alarm_defs(&cfg, alarm_defs, MONITOR_MAX_ALARMS, &n_alarm_defs, why, sizeof why)) {
        fprintf(stderr, "torsiond: %s\n", why);
        return 2;
    }
    plant_t plant;
    plant_error_t perr = {{0}};
    int prc = cfg.plant[0] ? plant_load(cfg.plant, &plant, &perr) : plant_reference(&plant);
    if (prc) {
        fprintf(stderr, "torsiond: plant %s: %s\n", cfg.plant[0] ? cfg.plant : "(built-in)",
                perr.message[0] ? perr.message : td_strerror(prc));
        return 2;
    }
    if (!plant.has_motor || plant.n_gears < 1) {
        fprintf(stderr, "torsiond: plant: needs a \"motor\" and a gear stage\n");
        return 2;
    }
    const bool rig_mode = !strcmp(cfg.source, "rig");
    engine_config_t ec = {.plant = &plant,
                          .period_s = 1e-3,
                          .spin_s = 1e-6 * cfg.spin_us,
                          .pin = cfg.engine_cpu >= 0,
                          .cpu = cfg.engine_cpu,
                          .ring_frames = 1 << 18,
                          /* in rig mode the hub feeds the monitor the ingested samples */
                          .monitor_frames = rig_mode ? 0 : 1 << 15,
                          .rig = rig_mode,
                          .stale_s = rig_mode ? cfg.rig_max_age_s : 0};
    sim_config_default(&ec.sim);
    ec.sim.model = strcmp(cfg.model, "fem") ? SIM_HYBRID : SIM_FEM;
    ctl_mode_t mode = CTL_SEMI_ACTIVE;
    ctl_mode_parse(cfg.damping, &mode);
    ec.initial = (setpoints_t){.mode = mode,
                               .damping_Nspm = cfg.damping_Nspm,
                               .epsilon = cfg.epsilon,
                               .c_base_Nspm = 1125.0,
                               .smoothing_s = 5e-3,
                               .k = 1.0,
                               .a = 1.0,
                               .load_kind = LOAD_SQUARE,
                               .seed = 1,
                               .speed_factor = cfg.speed};
    /* signals: handled by sigwait in this thread only */
    sigset_t sigs;
    sigemptyset(&sigs);
    sigaddset(&sigs, SIGTERM);
    sigaddset(&sigs, SIGINT);
    sigaddset(&sigs, SIGHUP);
    pthread_sigmask(SIG_BLOCK, &sigs, NULL);
    signal(SIGPIPE, SIG_IGN);

    api_t *api = NULL;
    int rc = preflight_run(&cfg, &ec, &api, why, sizeof why);
    if (rc < 0) {
        fprintf(stderr, "torsiond: %s\n", why);
        return preflight_exit_status(rc);
    }
    /* rig mode's own refusals, also before the database: the map, the UDP
     * socket (bound now, read once the hub runs), the command's target */
    chanmap_t *map = NULL;
    int udp_fd = -1;
    cmdout_t *cmdout = NULL;
    /* MQTT (either mode): its client starts once the hub exists; the command out
     * hands it the commands from its sender thread */
    mqttd_t *mq = NULL;
    if (config_mqtt_on(&cfg) && !(mq = mqttd_create(&cfg))) {
        td_why(why, sizeof why, "mqtt: out of memory");
        rc = TD_ENOMEM;
    }
    if (rc == 0 && rig_mode) {
        char bound[96] = "";
        if ((rc = config_channel_map(&cfg, &map, why, sizeof why)) == 0 && cfg.udp_listen[0])
            rc = udp_open(cfg.udp_listen, &udp_fd, bound, sizeof bound, why, sizeof why);
        if (rc == 0 && udp_fd >= 0 && !check)
            log_msg(LOG_NOTICE, "udp", "listening on %s (line protocol)", bound);
    }
    cmdout_config_t oc = {.target = rig_mode ? cfg.command_udp : NULL};
    if (mq && cfg.mqtt_command_topic[0]) {
        oc.hook = mqttd_on_command;
        oc.hook_ctx = mq;
    }
    if (rc == 0 && ((oc.target && oc.target[0]) || oc.hook))
        cmdout = cmdout_start(&oc, &rc, why, sizeof why);
    if (rc < 0) {
        fprintf(stderr, "torsiond: %s\n", why);
        mqttd_destroy(mq);
        chanmap_destroy(map);
        if (udp_fd >= 0)
            close(udp_fd);
        api_stop(api);
        return preflight_exit_status(rc);
    }
    if (cmdout) {
        cmdout_stats_t cs;
        cmdout_stats(cmdout, &cs);
        if (!check && cs.target[0])
            log_msg(LOG_NOTICE, "cmdout", "the damping command goes to %s, a datagram a period",
                    cs.target);
        ec.on_command = cmdout_on_command;
        ec.command_ctx = cmdout;
    }
    if (check) {
        printf("torsiond: configuration ok (plant \"%s\", db %s, %s:%d%s)\n", plant.name, cfg.db,
               cfg.bind, cfg.port, rig_mode ? ", source rig" : "");
        cmdout_stop(cmdout);
        mqttd_destroy(mq);
        if (udp_fd >= 0)
            close(udp_fd);
        chanmap_destroy(map);
        api_stop(api);
        return 0;
    }
    ensure_dir(cfg.db);
    store_config_t sc;
    preflight_store_config(&cfg, &sc); /* the store preflight_run has probed */
    bool crashed = false;
    store_t *st = store_open(&sc, &crashed, why, sizeof why);
    if (!st) {
        log_msg(LOG_ERR, "storage", "%s", why);
        cmdout_stop(cmdout);
        mqttd_destroy(mq);
        if (udp_fd >= 0)
            close(udp_fd);
        chanmap_destroy(map);
        api_stop(api);
        return 1;
    }
    if (crashed)
        log_msg(LOG_WARNING, "storage", "the previous run did not shut down cleanly (%s)", cfg.db);
    /* From here every way out stops what was started and closes the store
     * with the clean marker once a crash of the previous run is on record (or
     * there was none): a start that fails now is not a crash. Only the
     * failures preflight cannot foresee are left (threads, memory), and the
     * file's own verdict on this run (persist_load). */
    int status = 1;
    bool on_record = !crashed, backend_ready = false;
    writer_t *wr = NULL;
    engine_t *eng = NULL;
    monitor_t *mon = NULL;
    cm_t *cm = NULL;              /* condition monitoring: NULL when off */
    cmstore_t *cms = NULL;         /* its figures into the database */
    cmstore_base_t cmb;            /* where its damage is counted from */
    lin_result_t *cm_modes = NULL; /* its model modes */
    watch_t *watch = NULL;
    rig_t *hub = NULL;
    udp_t *udp = NULL;
    source_t *rig_src = NULL; /* the engine's once engine_create has it */
    backend_t be = {.crashed = crashed, .Mn = ec.sim.load.Mn};
    /* the setpoints in force and what this run may do with the file (docs/operations.md) */
    persist_t ps;
    if (persist_load(&ps, st, cfg.db, &ec.initial, wall_now() + time_base_slack(&cfg), why,
                     sizeof why)) {
        log_msg(LOG_ERR, "storage", "%s", why);
        goto out_close_store;
    }
    ec.initial = ps.sp;
    /* rig mode: samples keep the rig's stamps and are inserted in any order, so the
     * engine's command stamps follow the wall clock whatever the file's newest is */
    ec.epoch_min = rig_mode ? 0 : ps.epoch_min;
    /* the rig source, the engine's from engine_create on (also when it fails) */
    if (rig_mode && !(ec.source = rig_src = source_rig_create(why, sizeof why)))
        goto out_close_store;
    eng = engine_create(&ec, why, sizeof why);
    if (!eng && ps.restored) { /* a stored value this plant refuses */
        persist_use_config(&ps, why);
        ec.initial = ps.sp;
        if (rig_mode && !(ec.source = rig_src = source_rig_create(why, sizeof why)))
            goto out_close_store;
        eng = engine_create(&ec, why, sizeof why);
    }
    if (!eng) {
        log_msg(LOG_ERR, "engine", "%s", why);
        goto out_close_store;
    }
    if (engine_set_site_limits(eng, cfg.damping_min_Nspm, cfg.damping_max_Nspm, why, sizeof why)) {
        log_msg(LOG_ERR, "engine", "%s", why); /* preflight checked it: not reached */
        goto out_stop_writer;
    }
    if (ps.note[0])
        log_msg(LOG_WARNING, "torsiond", "%s", ps.note);
    if (persist_save(&ps, st, why, sizeof why)) {
        log_msg(LOG_ERR, "storage", "%s", why);
        goto out_stop_writer;
    }
    /* the tracked modes' stored baseline, read while the store is still this thread's */
    char cm_baseline[WRITER_VALUE_MAX] = "";
    if (store_get_value(st, BACKEND_CM_BASELINE_KEY, cm_baseline, sizeof cm_baseline))
        cm_baseline[0] = '\0';
    if (cfg.engine_cpu >= 0)
        keep_off_cpu(cfg.engine_cpu);
    /* rig mode: the writer keeps only damping_cmd_Nspm of the engine's frames; the
     * measured channels come from the hub at the rig's time stamps */
    writer_config_t wc = {.db_path = cfg.db, .rig = rig_mode};
    double run_t0 = fmax(wall_now(), store_last_t(st)); /* the file's clock, before the writer's */
    wr = writer_start(st, eng, &wc);
    monitor_config_t mc = {.Mn = ec.sim.load.Mn,
                           .window_s = 1.0,
                           .speed_n_rpm = ec.sim.load.speed_n,
                           .alarms = alarm_defs,
                           .n_alarms = n_alarm_defs,
                           .on_event = alarm_event,
                           .event_ctx = wr};
    /* the watch thread feeds the simulation's frames and, in both modes, the facts */
    watch_config_t wtc = {.ring = rig_mode ? NULL : engine_monitor_ring(eng),
                          .engine = eng,
                          .writer = wr};
    if (cfg.condition_monitoring) { /* FFTW's planning and LAPACK: here, not on the engine */
        char note[700];
        double since = NAN; /* the damage resumes from the stored series (docs/fatigue.md) */
        if (cfg.fatigue_since[0])
            config_since(cfg.fatigue_since, &since, why, sizeof why); /* checked by config_check */
        double initial[PLANT_MAX_SECTIONS];
        if (preflight_fatigue_initial(&cfg, &plant, initial, why, sizeof why) ||
            cmstore_base_load(cfg.db, &plant, since, run_t0, initial, &cmb, why, sizeof why)) {
            log_msg(LOG_ERR, "monitor", "%s", why);
            goto out_stop_writer;
        }
        if (cmb.note[0])
            log_msg(LOG_WARNING, "monitor", "%s", cmb.note);
        cm = backend_cm_create(&plant, &ec.sim, 1.0 / ec.period_s, cfg.spectrum_window_s,
                               cfg.spectrum_segment, cfg.mode_baseline_s, &cm_modes, note,
                               sizeof note, why, sizeof why, cmb.offset);
        if (!cm) {
            log_msg(LOG_ERR, "monitor", "%s", why);
            goto out_stop_writer;
        }
        if (note[0])
            log_msg(LOG_WARNING, "monitor", "%s", note);
        backend_cm_baseline_keep(cm, wr, cm_baseline, note, sizeof note);
        if (note[0])
            log_msg(LOG_NOTICE, "monitor", "%s", note);
        if (wr && !(cms = cmstore_create(cm, wr, &cmb, cfg.cm_store_s))) {
            log_msg(LOG_ERR, "monitor", "condition monitoring: out of memory");
            goto out_stop_writer;
        }
    }
    wtc.cm = cm;
    wtc.cmstore = cms;
    if (!(mon = monitor_create(&mc, why, sizeof why)) ||
        !(wtc.monitor = mon, watch = watch_start(&wtc))) {
        log_msg(LOG_ERR, "torsiond", "cannot start the monitor: %s", mon ? "no thread" : why);
        goto out_stop_writer;
    }
    if (rig_mode && wr) {
        rig_config_t hc = {.source = rig_src,
                           .monitor = mon,
                           .cm = cm,
                           .map = map,
                           .store = rig_store,
                           .store_ctx = wr,
                           .event = rig_event,
                           .event_ctx = wr,
                           .max_future_s = cfg.ingest_max_future_s,
                           .max_past_s = cfg.retention_raw_s,
                           .measurement = cfg.ingest_measurement};
        if (!(hub = rig_create(&hc, why, sizeof why))) {
            log_msg(LOG_ERR, "rig", "%s", why);
            goto out_stop_writer;
        }
        if (udp_fd >= 0) {
            udp = udp_start(udp_fd, hub, why, sizeof why);
            udp_fd = -1; /* the listener's, also on failure */
            if (!udp) {
                log_msg(LOG_ERR, "udp", "%s", why);
                goto out_stop_writer;
            }
        }
    }
    if (mq && wr && mqttd_start(mq, hub, why, sizeof why) < 0) {
        log_msg(LOG_ERR, "mqtt", "%s", why);
        goto out_stop_writer;
    }
    be.engine = eng;
    be.writer = wr;
    be.monitor = mon;
    be.cm = cm;
    be.cm_modes = cm_modes;
    be.cm_base = cm ? &cmb : NULL;
    be.rig = hub;
    be.udp = udp;
    be.cmdout = cmdout;
    be.mqtt = mq;
    snprintf(be.db_path, sizeof be.db_path, "%s", cfg.db);
    if (!wr || !(backend_ready = backend_init(&be, &ps) == 0)) {
        log_msg(LOG_ERR, "torsiond", "%s",
                !wr ? "cannot start the storage writer" : "cannot initialise the API's backend");
        goto out_stop_writer;
    }
    if (crashed) {
        writer_event(wr, (double)time(NULL), "crash", "the previous run did not shut down cleanly");
        on_record = true;
    }
    if (engine_start(eng)) {
        log_msg(LOG_ERR, "engine", "cannot start the engine thread");
        goto out_stop_writer;
    }
    api_backend_t ab;
    backend_bind(&be, &ab);
    if (api_serve(api, &ab, why, sizeof why) < 0) {
        log_msg(LOG_ERR, "torsiond", "%s", why);
        goto out_shutdown;
    }
    status = 0;
    be.api = api;
    atomic_store(&be.listening, true);
    bool v6 = strchr(cfg.bind, ':') != NULL; /* a URL puts an IPv6 address in brackets */
    log_msg(LOG_NOTICE, "api", "listening on http://%s%s%s:%d/ (dashboard), API under /api/v1",
            v6 ? "[" : "", cfg.bind, v6 ? "]" : "", api_port(api));
    /* READY once the first period has run and the listener is up */
    for (int i = 0; i < 500; i++) {
        engine_snapshot_t s;
        engine_snapshot(eng, &s);
        if (s.running)
            break;
        struct timespec ts = {0, 2000000};
        nanosleep(&ts, NULL);
    }
    tell("READY=1");
    /* the health check and WATCHDOG=1 every second, or at half the manager's
     * watchdog interval when that is shorter */
    double wd = notify_watchdog_s(), every = wd > 0 && wd / 2 < 1 ? wd / 2 : 1;
    if (every < 0.05)
        every = 0.05;
    for (;;) {
        struct timespec wait = {(time_t)every, (long)((every - (time_t)every) * 1e9)};
        int sig = sigtimedwait(&sigs, NULL, &wait);
        if (sig == SIGTERM || sig == SIGINT) {
            log_msg(LOG_NOTICE, "torsiond", "%s: shutting down",
                    sig == SIGTERM ? "SIGTERM" : "SIGINT");
            break;
        }
        if (sig == SIGHUP)
            reload(&cfg, cfg_path, argc, argv, api, mon, eng);
        /* watchdog: engine advancing, writer running (also while storage fails), listener up */
        engine_snapshot_t s;
        engine_snapshot(eng, &s);
        writer_stats_t ws;
        writer_stats(wr, &ws);
        static unsigned long last_periods;
        bool advancing = s.timing.periods > last_periods;
        bool healthy = advancing && mono() - ws.alive_mono < 5.0;
        last_periods = s.timing.periods;
        if (mqttd_has_status(mq)) { /* the status document, retained, about once a second */
            char *doc = ab.status_json(ab.ctx);
            mqttd_publish_status(mq, doc);
            free(doc);
        }
        if (healthy)
            tell("WATCHDOG=1");
        else
            LOG_RATELIMITED(LOG_WARNING, "torsiond",
                            "unhealthy: engine %s, storage writer %.1f s "
                            "since its last pass",
                            advancing ? "running" : "stalled", mono() - ws.alive_mono);
    }
out_shutdown:
    tell("STOPPING=1");
    api_stop(api);
    api = NULL;
    udp_stop(udp); /* no batch arrives from here on */
    udp = NULL;
    mqttd_stop(mq); /* nor a message */
    engine_stop(eng);
out_stop_writer:
    watch_stop(watch);
    udp_stop(udp);
    mqttd_stop(mq);
    rig_destroy(hub); /* before the writer it stores through and the source the engine frees */
    writer_stop(wr);
    if (backend_ready)
        backend_free(&be);
    monitor_destroy(mon);
    cmstore_destroy(cms); /* its poller (watch) stopped */
    cm_destroy(cm); /* its feeders (watch, hub) stopped */
    free(cm_modes);
    engine_destroy(eng); /* its thread stopped: no cmdout_post from here on */
out_close_store:
    cmdout_stop(cmdout); /* its hook is mq's */
    mqttd_destroy(mq);
    if (udp_fd >= 0)
        close(udp_fd);
    chanmap_destroy(map);
    api_stop(api);
    store_close(st, on_record);
    log_msg(LOG_NOTICE, "torsiond", "stopped%s", status == 0 ? " cleanly" : "");
    return status;
}
