/* What a start can refuse (daemon/preflight): the engine CPU, the database
 * path (with a path under a regular file and a read-only bind, which stop
 * root too), the whole run with the API opened or refused, an existing
 * database's verdicts (in use, damaged, other channels, time base), read
 * without a write, and the exit statuses. */
#define _GNU_SOURCE /* sched_getaffinity */
#include <errno.h>
#include <math.h>
#include <sched.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmocka.h>

#include "common/err.h"
#include "daemon/persist.h"
#include "daemon/preflight.h"

static char g_dir[64];

static int group_setup(void **state)
{
    (void)state;
    snprintf(g_dir, sizeof g_dir, "/tmp/test_preflight_XXXXXX");
    return mkdtemp(g_dir) ? 0 : -1;
}

static int group_teardown(void **state)
{
    (void)state;
    char cmd[256];
    snprintf(cmd, sizeof cmd, "chmod -R u+w '%s'; rm -rf '%s'", g_dir, g_dir);
    return system(cmd) == 0 ? 0 : -1;
}

static void path_in(char *out, size_t len, const char *name)
{
    snprintf(out, len, "%s/%s", g_dir, name);
}

static void write_file(const char *path, const char *text, mode_t mode)
{
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
    assert_int_equal(chmod(path, mode), 0);
}

static void test_cpu(void **state)
{
    (void)state;
    cpu_set_t set;
    assert_int_equal(sched_getaffinity(0, sizeof set, &set), 0);
    int allowed = -1;
    for (int i = 0; i < CPU_SETSIZE && allowed < 0; i++)
        if (CPU_ISSET(i, &set))
            allowed = i;
    char why[160] = "";
    assert_int_equal(preflight_cpu(allowed, why, sizeof why), 0);
    assert_int_equal(preflight_cpu(1023, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "engine_cpu: CPU 1023 is not one this process may run on ("));
    assert_int_equal(preflight_cpu(-1, why, sizeof why), TD_EINVAL);
}

static void test_db(void **state)
{
    (void)state;
    char p[256], q[256], why[512] = "", want[320];
    /* a new file in an existing directory; in a missing directory whose parent exists */
    path_in(p, sizeof p, "new.db");
    assert_int_equal(preflight_db(p, why, sizeof why), 0);
    path_in(p, sizeof p, "sub/new.db");
    assert_int_equal(preflight_db(p, why, sizeof why), 0);
    path_in(q, sizeof q, "sub");
    struct stat st;
    assert_int_equal(stat(q, &st), -1); /* checked, not created */
    /* two missing levels: the start creates one, so refused */
    path_in(p, sizeof p, "a/b/new.db");
    assert_int_equal(preflight_db(p, why, sizeof why), TD_EINVAL);
    snprintf(want, sizeof want,
             "db: directory %s/a/b does not exist and cannot be created: directory %s/a: No such "
             "file or directory",
             g_dir, g_dir);
    assert_string_equal(why, want);
    /* an existing regular file, with its -wal */
    path_in(p, sizeof p, "old.db");
    write_file(p, "SQLite format 3", 0600);
    path_in(q, sizeof q, "old.db-wal");
    write_file(q, "", 0600);
    assert_int_equal(preflight_db(p, why, sizeof why), 0);
    /* a path through a regular file: refused for root too */
    path_in(p, sizeof p, "old.db/x.db");
    assert_int_equal(preflight_db(p, why, sizeof why), TD_EINVAL);
    snprintf(want, sizeof want, "db: directory %s/old.db: Not a directory", g_dir);
    assert_string_equal(why, want);
    path_in(p, sizeof p, "old.db/sub/x.db");
    assert_int_equal(preflight_db(p, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "Not a directory"));
    /* the database a directory, its -shm a directory */
    path_in(p, sizeof p, "dir.db");
    assert_int_equal(mkdir(p, 0700), 0);
    assert_int_equal(preflight_db(p, why, sizeof why), TD_EINVAL);
    snprintf(want, sizeof want, "db: %s/dir.db: not a regular file", g_dir);
    assert_string_equal(why, want);
    path_in(q, sizeof q, "old.db-shm");
    assert_int_equal(mkdir(q, 0700), 0);
    path_in(p, sizeof p, "old.db");
    assert_int_equal(preflight_db(p, why, sizeof why), TD_EINVAL);
    snprintf(want, sizeof want, "db: %s/old.db-shm: not a regular file", g_dir);
    assert_string_equal(why, want);
    /* /proc is no place to create files in, for root neither, whom its mode
     * bits do not stop */
    assert_int_equal(preflight_db("/proc/torsiond.db", why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "db: directory /proc: cannot create files there ("));
    assert_int_equal(preflight_db("/proc/torsiond/x.db", why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "db: directory /proc/torsiond does not exist and cannot be "
                                "created: directory /proc: cannot create files there ("));
    /* the probe file is gone again */
    char cmd[128];
    snprintf(cmd, sizeof cmd, "ls -A '%s' | grep -q torsiond-probe", g_dir);
    assert_int_not_equal(system(cmd), 0);
    /* a read-only directory stops everyone but root */
    if (geteuid() != 0) {
        path_in(q, sizeof q, "ro");
        assert_int_equal(mkdir(q, 0500), 0);
        path_in(p, sizeof p, "ro/x.db");
        assert_int_equal(preflight_db(p, why, sizeof why), TD_EINVAL);
        assert_non_null(strstr(why, "cannot create files there (Permission denied)"));
    }
    assert_int_equal(preflight_db("", why, sizeof why), TD_EINVAL);
    assert_int_equal(preflight_db("relative.db", why, sizeof why), 0); /* in "." */
}

/* a config, an engine config on the reference drive, a token file */
typedef struct {
    config_t cfg;
    plant_t plant;
    engine_config_t ec;
    char tokens[256];
} fixture_t;

static void fixture(fixture_t *f)
{
    memset(f, 0, sizeof *f);
    config_default(&f->cfg);
    f->cfg.port = 0;
    path_in(f->cfg.db, sizeof f->cfg.db, "run.db");
    path_in(f->tokens, sizeof f->tokens, "tokens");
    write_file(f->tokens, "ops rw-token-0123456789abcdef rw\n", 0600);
    snprintf(f->cfg.token_file, sizeof f->cfg.token_file, "%s", f->tokens);
    assert_int_equal(plant_reference(&f->plant), 0);
    f->ec = (engine_config_t){.plant = &f->plant, .period_s = 1e-3, .ring_frames = 1 << 10};
    sim_config_default(&f->ec.sim);
    f->ec.initial = (setpoints_t){.mode = CTL_SEMI_ACTIVE,
                                  .damping_Nspm = 1125,
                                  .epsilon = 3.947,
                                  .c_base_Nspm = 1125,
                                  .smoothing_s = 5e-3,
                                  .k = 1,
                                  .a = 1,
                                  .load_kind = LOAD_SQUARE,
                                  .seed = 1,
                                  .speed_factor = 1};
}

static void test_run(void **state)
{
    (void)state;
    fixture_t f;
    fixture(&f);
    char why[512] = "";
    api_t *api = NULL;
    int rc = preflight_run(&f.cfg, &f.ec, &api, why, sizeof why);
    if (rc)
        print_error("%s\n", why);
    assert_int_equal(rc, 0);
    assert_non_null(api);
    int port = api_port(api);
    assert_true(port > 0);
    struct stat st;
    assert_int_equal(stat(f.cfg.db, &st), -1); /* no database yet */
    assert_int_equal(errno, ENOENT);

    /* while that api holds the port: busy, a runtime failure */
    fixture_t g;
    fixture(&g);
    g.cfg.port = port;
    api_t *other = NULL;
    assert_int_equal(preflight_run(&g.cfg, &g.ec, &other, why, sizeof why), TD_EBUSY);
    assert_null(other);
    assert_non_null(strstr(why, "Address already in use"));
    assert_int_equal(preflight_exit_status(TD_EBUSY), 1);
    api_stop(api);

    /* each refusal with its one message; bad input exits 2 */
    static const struct {
        const char *what;
        const char *want;
    } cases[] = {
        {"token_file missing", "tokens: /nonexistent/tokens: No such file or directory"},
        {"token_file loose", "are too open"},
        {"static_dir missing", "api: static_dir /nonexistent/www: No such file or directory"},
        {"bind unresolvable", "api: bind address no.such.host.invalid: "},
        {"db unusable", "db: directory /proc/self/status: Not a directory"},
        {"engine setpoints", "setpoints.damping_Nspm: must be in"},
        {"cpu", "engine_cpu: CPU 1023"},
        {"rig speed", "speed: must be 1 with source = rig (a rig runs in real time), got 4"},
        {"udp without rig", "udp_listen: only with source = rig"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        fixture(&g);
        switch (i) {
        case 0:
            snprintf(g.cfg.token_file, sizeof g.cfg.token_file, "/nonexistent/tokens");
            break;
        case 1:
            assert_int_equal(chmod(g.tokens, 0644), 0);
            break;
        case 2:
            snprintf(g.cfg.static_dir, sizeof g.cfg.static_dir, "/nonexistent/www");
            break;
        case 3:
            snprintf(g.cfg.bind, sizeof g.cfg.bind, "no.such.host.invalid");
            break;
        case 4:
            snprintf(g.cfg.db, sizeof g.cfg.db, "/proc/self/status/x.db");
            break;
        case 5:
            g.ec.initial.damping_Nspm = 1e12;
            break;
        case 6:
            g.cfg.engine_cpu = 1023;
            break;
        case 7:
            snprintf(g.cfg.source, sizeof g.cfg.source, "rig");
            g.ec.rig = true;
            g.ec.initial.speed_factor = 4;
            break;
        case 8:
            snprintf(g.cfg.udp_listen, sizeof g.cfg.udp_listen, "127.0.0.1:0");
            break;
        }
        other = (api_t *)&other; /* not NULL: a refusal must clear it */
        why[0] = '\0';
        rc = preflight_run(&g.cfg, &g.ec, &other, why, sizeof why);
        if (rc != TD_EINVAL || !strstr(why, cases[i].want))
            print_error("%s: got %d '%s', want '%s'\n", cases[i].what, rc, why, cases[i].want);
        assert_int_equal(rc, TD_EINVAL);
        assert_null(other);
        assert_non_null(strstr(why, cases[i].want));
        assert_int_equal(preflight_exit_status(rc), 2);
    }
    /* shafts too stiff for the hybrid model: its reason, bad input; with the
     * FEM engine, the modes the API lists (hybrid) refuse them */
    fixture(&g);
    for (int e = 0; e < g.plant.n_elements; e++)
        if (g.plant.elements[e].kind == PLANT_SHAFT)
            g.plant.elements[e].G *= 1e10;
    assert_int_equal(preflight_run(&g.cfg, &g.ec, &other, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "hybrid: mode 1 at "));
    assert_non_null(strstr(why, "not resolved at working precision"));
    assert_int_equal(preflight_exit_status(TD_ERANGE), 2);
    g.ec.sim.model = SIM_FEM;
    assert_int_equal(preflight_run(&g.cfg, &g.ec, &other, why, sizeof why), TD_ERANGE);
    assert_null(other);
    assert_non_null(strstr(why, "api: the modes GET /api/v1/model/eigen lists (hybrid model, "));
    /* source = rig passes: the probe engine runs on a rig source of its own */
    fixture(&g);
    snprintf(g.cfg.source, sizeof g.cfg.source, "rig");
    g.ec.rig = true;
    g.ec.stale_s = 0.05;
    assert_int_equal(preflight_run(&g.cfg, &g.ec, &other, why, sizeof why), 0);
    assert_null(g.ec.source); /* the caller's config is not touched */
    api_stop(other);
    /* a refusal after the port was bound (the database path) closed it again */
    fixture(&g);
    g.cfg.port = port;
    assert_int_equal(preflight_run(&g.cfg, &g.ec, &api, why, sizeof why), 0);
    api_stop(api);
}

/* A store file at path with the daemon's channels (or other ones), its
 * newest sample at t (none when t is NAN) and a time base (NULL: none). */
static void make_store(const char *path, bool daemon_channels, double t, const char *time_base)
{
    static const char *const other[2] = {"speed_rpm", "torque_Nm"};
    static const char *const other_units[2] = {"rpm", "N m"};
    store_config_t sc = {.path = path, .rate_hz = 1000};
    if (daemon_channels) {
        sc.n_channels = FRAME_N_CHANNELS;
        sc.channels = frame_channel_names;
        sc.units = frame_channel_units;
    } else {
        sc.n_channels = 2;
        sc.channels = other;
        sc.units = other_units;
    }
    char why[512] = "";
    store_t *st = store_open(&sc, NULL, why, sizeof why);
    if (!st)
        fail_msg("store_open: %s", why);
    double v[FRAME_N_CHANNELS] = {0};
    if (!isnan(t)) {
        assert_int_equal(store_append(st, t - 0.001, v), 0);
        assert_int_equal(store_append(st, t, v), 0);
    }
    if (time_base)
        assert_int_equal(store_put_value(st, "time_base", time_base), 0);
    assert_int_equal(store_commit(st), 0);
    store_close(st, true);
}

/* ls -l --full-time and md5sum of a directory's files, as text. */
static void listing(const char *dir, char *out, size_t len)
{
    char cmd[256];
    snprintf(cmd, sizeof cmd, "cd '%s' && ls -la --time-style=full-iso | grep -v ' \\.*$'; md5sum *",
             dir);
    FILE *p = popen(cmd, "r");
    assert_non_null(p);
    size_t n = fread(out, 1, len - 1, p);
    out[n] = '\0';
    pclose(p);
}

/* An existing database's own verdicts: what store_open and persist_load
 * would refuse, found read only, with their messages and exit status 1. */
static void test_database(void **state)
{
    (void)state;
    config_t cfg;
    config_default(&cfg);
    char dir[128], db[200];
    path_in(dir, sizeof dir, "dbv");
    assert_int_equal(mkdir(dir, 0700), 0);
    snprintf(db, sizeof db, "%s/t.db", dir);
    snprintf(cfg.db, sizeof cfg.db, "%s", db);
    store_config_t sc;
    preflight_store_config(&cfg, &sc);
    assert_string_equal(sc.path, db);
    assert_int_equal(sc.n_channels, FRAME_N_CHANNELS);
    assert_true(sc.channels == frame_channel_names && sc.rate_hz == 1000.0);
    assert_true(sc.retention_raw_s == cfg.retention_raw_s);
    double now = 1.8e9;
    char why[1024] = "", want[512];
    /* no database yet */
    assert_int_equal(preflight_database(&sc, 1, now, why, sizeof why), 0);
    /* a real-time file: speed 1 goes on, speed 4 is refused */
    make_store(db, true, now - 60, "wall");
    assert_int_equal(preflight_database(&sc, 1, now, why, sizeof why), 0);
    assert_int_equal(preflight_database(&sc, 4, now, why, sizeof why), TD_ECONFLICT);
    snprintf(want, sizeof want, "storage: database %s holds wall-clock time", db);
    assert_non_null(strstr(why, want));
    assert_int_equal(preflight_exit_status(TD_ECONFLICT), 1);
    /* its newest sample ahead of the clock at speed 1 */
    assert_int_equal(preflight_database(&sc, 1, now - 3600, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "is 3540 s ahead of the wall clock"));
    /* held by a store: in use, the holder named, exit 1 */
    store_t *st = store_open(&sc, NULL, why, sizeof why);
    assert_non_null(st);
    assert_int_equal(preflight_database(&sc, 1, now, why, sizeof why), TD_EBUSY);
    snprintf(want, sizeof want, "storage: database %s is in use by another process (pid %ld holds",
             db, (long)getpid());
    assert_non_null(strstr(why, want));
    store_close(st, true);
    /* a simulated file at speed 1 */
    unlink(db);
    make_store(db, true, now + 5000, "simulated");
    assert_int_equal(preflight_database(&sc, 1, now, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "holds simulated time"));
    assert_int_equal(preflight_database(&sc, 10, now, why, sizeof why), 0);
    /* another channel list */
    unlink(db);
    make_store(db, false, now - 60, NULL);
    assert_int_equal(preflight_database(&sc, 1, now, why, sizeof why), TD_ECONFLICT);
    snprintf(want, sizeof want, "storage: channels[0]: file %s has \"speed_rpm\", config \"%s\"",
             db, frame_channel_names[0]);
    assert_string_equal(why, want);
    /* preflight_run finds it too, after the port, and writes nothing: the
     * files' bytes and the listing are the same, no lock file appears */
    char lock[320], before[4096], after[4096];
    snprintf(lock, sizeof lock, "%s.lock", db);
    unlink(lock);
    listing(dir, before, sizeof before);
    fixture_t f;
    fixture(&f);
    snprintf(f.cfg.db, sizeof f.cfg.db, "%s", db);
    api_t *api = (api_t *)&api;
    assert_int_equal(preflight_run(&f.cfg, &f.ec, &api, why, sizeof why), TD_ECONFLICT);
    assert_null(api);
    assert_string_equal(why, want);
    listing(dir, after, sizeof after);
    assert_string_equal(before, after);
    struct stat sb;
    assert_int_equal(stat(lock, &sb), -1);
    /* a damaged file */
    unlink(db);
    make_store(db, true, now - 60, "wall");
    assert_int_equal(truncate(db, 1000), 0);
    assert_int_equal(preflight_database(&sc, 1, now, why, sizeof why), TD_ECONFLICT);
    snprintf(want, sizeof want, "storage: database %s is damaged (", db);
    assert_non_null(strstr(why, want));
}

/* fatigue_initial.<section> entries against the plant's sections */
static void test_fatigue_initial(void **state)
{
    (void)state;
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    config_t c;
    config_default(&c);
    const char *text = "fatigue_initial.shaft_out = 0.25\n";
    char why[256] = "";
    assert_int_equal(config_parse(&c, text, strlen(text), "t.conf", why, sizeof why), 0);
    double out[PLANT_MAX_SECTIONS];
    out[0] = out[1] = -1;
    assert_int_equal(preflight_fatigue_initial(&c, &p, out, why, sizeof why), 0);
    assert_true(!strcmp(p.sections[1].name, "shaft_out") && out[1] == 0.25 && out[0] == 0);
    assert_int_equal(preflight_fatigue_initial(&c, &p, NULL, why, sizeof why), 0);
    text = "fatigue_initial.keyseat = 0.1\n";
    config_default(&c);
    assert_int_equal(config_parse(&c, text, strlen(text), "t.conf", why, sizeof why), 0);
    assert_int_equal(preflight_fatigue_initial(&c, &p, out, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "fatigue_initial.keyseat: the plant has no section keyseat (it has "
                             "shaft_in, shaft_out)");
}

static void test_exit_status(void **state)
{
    (void)state;
    assert_int_equal(preflight_exit_status(0), 0);
    static const int one[] = {TD_EBUSY, TD_EUNAVAIL, TD_ENOMEM, TD_EIO, TD_ECONFLICT};
    for (size_t i = 0; i < sizeof one / sizeof one[0]; i++)
        assert_int_equal(preflight_exit_status(one[i]), 1);
    static const int two[] = {TD_EINVAL, TD_EPARSE, TD_ERANGE, TD_ETOOBIG, TD_ENOTFOUND};
    for (size_t i = 0; i < sizeof two / sizeof two[0]; i++)
        assert_int_equal(preflight_exit_status(two[i]), 2);
}

/* time_base_slack: a rig's clock may lead ours by ingest_max_future_s (its
 * samples keep their stamps), so with source = rig a newest sample that far
 * ahead passes the time-base rule when the start adds the slack to the wall
 * clock, as main.c and preflight_run do; the simulation has none. */
static void test_time_base_slack(void **state)
{
    (void)state;
    config_t sim, rig;
    char why[1024] = "";
    config_default(&sim);
    assert_true(time_base_slack(&sim) == 0);
    sim.ingest_max_future_s = 500; /* not the simulation's concern */
    assert_true(time_base_slack(&sim) == 0);
    config_default(&rig);
    const char *text = "source = rig\n";
    assert_int_equal(config_parse(&rig, text, strlen(text), "t.conf", why, sizeof why), 0);
    assert_true(time_base_slack(&rig) == 60); /* ingest_max_future_s's default */
    config_default(&rig);
    text = "source = rig\ningest_max_future_s = 30\n";
    assert_int_equal(config_parse(&rig, text, strlen(text), "t.conf", why, sizeof why), 0);
    assert_true(time_base_slack(&rig) == 30);
    config_default(&rig);
    text = "source = rig\ningest_max_future_s = 0\n";
    assert_int_equal(config_parse(&rig, text, strlen(text), "t.conf", why, sizeof why), 0);
    assert_true(time_base_slack(&rig) == 0);

    /* in use: a rig's file whose newest sample is 20 s ahead of the wall clock */
    config_default(&rig);
    text = "source = rig\ningest_max_future_s = 30\n";
    assert_int_equal(config_parse(&rig, text, strlen(text), "t.conf", why, sizeof why), 0);
    char dir[128], db[200];
    path_in(dir, sizeof dir, "slack");
    assert_int_equal(mkdir(dir, 0700), 0);
    snprintf(db, sizeof db, "%s/t.db", dir);
    snprintf(rig.db, sizeof rig.db, "%s", db);
    store_config_t sc;
    preflight_store_config(&rig, &sc);
    double now = 1.8e9;
    make_store(db, true, now + 20, "wall");
    assert_int_equal(preflight_database(&sc, 1, now, why, sizeof why), TD_ECONFLICT);
    assert_non_null(strstr(why, "is 20 s ahead of the wall clock"));
    assert_int_equal(preflight_database(&sc, 1, now + time_base_slack(&rig), why, sizeof why), 0);
    assert_int_equal(preflight_database(&sc, 1, now + time_base_slack(&sim), why, sizeof why),
                     TD_ECONFLICT);
    /* beyond the slack (and the rule's own margin) a rig's file is refused too */
    unlink(db);
    make_store(db, true, now + 30 + PERSIST_AHEAD_S + 5, "wall");
    assert_int_equal(preflight_database(&sc, 1, now + time_base_slack(&rig), why, sizeof why),
                     TD_ECONFLICT);
    assert_non_null(strstr(why, "is 6 s ahead of the wall clock"));
    unlink(db);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_cpu),
        cmocka_unit_test(test_db),
        cmocka_unit_test(test_run),
        cmocka_unit_test(test_database),
        cmocka_unit_test(test_exit_status),
        cmocka_unit_test(test_fatigue_initial),
        cmocka_unit_test(test_time_base_slack),
    };
    return cmocka_run_group_tests(tests, group_setup, group_teardown);
}
