/* torsiond's configuration (daemon/config): the line syntax of config_parse
 * (comments, duplicates, strict numbers, long lines), config_load's bounded
 * read of regular files only, flags, and the range checks. */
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
#include "daemon/config.h"
#include "daemon/mqtt.h"
#include "monitor/monitor.h"
#include "ingest/chanmap.h"

static int parse(config_t *c, const char *text, char *why, size_t len)
{
    return config_parse(c, text, strlen(text), "t.conf", why, len);
}

static void test_defaults(void **state)
{
    (void)state;
    config_t c;
    config_default(&c);
    assert_string_equal(c.bind, "127.0.0.1");
    assert_int_equal(c.port, 8080);
    assert_string_equal(c.db, "./var/torsiond.db");
    assert_string_equal(c.token_file, "");
    assert_string_equal(c.model, "hybrid");
    assert_string_equal(c.damping, "semi-active");
    assert_int_equal(c.engine_cpu, -1);
    assert_true(c.spin_us == SPIN_US_DEFAULT);
    char why[128];
    assert_int_equal(config_check(&c, why, sizeof why), 0);
}

static void test_parse_syntax(void **state)
{
    (void)state;
    config_t c;
    config_default(&c);
    char why[256] = "";
    int rc = parse(&c,
                   "# a comment line\n"
                   "   # an indented one\n"
                   "\n"
                   " \t \n"
                   "port = 9090   # inline comment after blanks\n"
                   "bind=::1\n"
                   "token_file = /etc/tok#1\t# '#' inside a value is kept\n"
                   "static_dir = /srv/web\r\n"
                   "engine_cpu = 1   # pin the engine to CPU 1, the other threads elsewhere\n"
                   "protect_reads = true\n"
                   "epsilon\t=\t2.5\n"
                   "plant =\n"    /* empty: the built-in drive */
                   "speed = 1e1", /* no final newline */
                   why, sizeof why);
    if (rc)
        print_error("%s\n", why);
    assert_int_equal(rc, 0);
    assert_int_equal(c.port, 9090);
    assert_string_equal(c.bind, "::1");
    assert_string_equal(c.token_file, "/etc/tok#1");
    assert_string_equal(c.static_dir, "/srv/web");
    assert_int_equal(c.engine_cpu, 1);
    assert_true(c.protect_reads);
    assert_true(c.epsilon == 2.5);
    assert_string_equal(c.plant, "");
    assert_true(c.speed == 10.0);
    /* keys not given keep their values */
    assert_string_equal(c.db, "./var/torsiond.db");
    assert_true(c.damping_Nspm == 1125.0);
    /* an empty text changes nothing */
    config_t d = c;
    assert_int_equal(config_parse(&d, "", 0, "t.conf", why, sizeof why), 0);
    assert_memory_equal(&d, &c, sizeof c);
}

static void test_parse_numbers(void **state)
{
    (void)state;
    /* whole numbers: decimal digits with an optional '-' */
    static const struct {
        const char *text;
        int port;
    } good[] = {{"port = 0\n", 0},
                {"port = 80\n", 80},
                {"port = 0080\n", 80},
                {"port = 65535\n", 65535},
                {"port = -1\n", -1}};
    for (size_t i = 0; i < sizeof good / sizeof good[0]; i++) {
        config_t c;
        config_default(&c);
        char why[256] = "";
        assert_int_equal(parse(&c, good[i].text, why, sizeof why), 0);
        assert_int_equal(c.port, good[i].port);
    }
    static const char *const bad_whole[] = {"0x50", "80x",   "1e2", "8.0", "+80", " ",
                                            "--1",  "0b101", "8 0", "inf", "-"};
    for (size_t i = 0; i < sizeof bad_whole / sizeof bad_whole[0]; i++) {
        config_t c, before;
        config_default(&c);
        before = c;
        char text[64], why[256] = "", want[128];
        snprintf(text, sizeof text, "# x\nport = %s\n", bad_whole[i]);
        assert_int_equal(parse(&c, text, why, sizeof why), TD_EINVAL);
        /* the value is trimmed: " " is the empty value */
        char shown[32];
        snprintf(shown, sizeof shown, "%s", strcmp(bad_whole[i], " ") ? bad_whole[i] : "");
        snprintf(want, sizeof want,
                 "t.conf:2: port: expected a whole number in decimal digits, got '%s'", shown);
        if (strcmp(why, want))
            print_error("'%s': got '%s'\n", bad_whole[i], why);
        assert_string_equal(why, want);
        assert_memory_equal(&c, &before, sizeof c); /* unchanged on failure */
    }
    /* beyond int: refused as out of range, not wrapped */
    config_t big;
    config_default(&big);
    char bwhy[256] = "";
    assert_int_equal(parse(&big, "port = 99999999999\n", bwhy, sizeof bwhy), TD_ERANGE);
    assert_string_equal(bwhy, "t.conf:1: port: 99999999999 is out of range");
    assert_int_equal(parse(&big, "engine_cpu = -2147483649\n", bwhy, sizeof bwhy), TD_ERANGE);
    assert_int_equal(parse(&big, "engine_cpu = -2147483648\n", bwhy, sizeof bwhy), 0);
    assert_int_equal(big.engine_cpu, -2147483647 - 1);
    /* other numbers: decimal, finite */
    static const struct {
        const char *v;
        double x;
    } reals[] = {{"1125", 1125},   {"3.947", 3.947}, {".5", 0.5}, {"5.", 5},
                 {"-2e-3", -2e-3}, {"+1E2", 100},    {"0", 0}};
    for (size_t i = 0; i < sizeof reals / sizeof reals[0]; i++) {
        config_t c;
        config_default(&c);
        char text[64], why[256] = "";
        snprintf(text, sizeof text, "damping_Nspm = %s\n", reals[i].v);
        assert_int_equal(parse(&c, text, why, sizeof why), 0);
        assert_true(c.damping_Nspm == reals[i].x);
    }
    static const char *const bad_real[] = {"0x50", "0x1p3", "inf", "nan",   "1e",  "1e+",
                                           ".",    "1..2",  "1,5", "1e999", "abc", "12abc"};
    for (size_t i = 0; i < sizeof bad_real / sizeof bad_real[0]; i++) {
        config_t c;
        config_default(&c);
        char text[64], why[256] = "", want[128];
        snprintf(text, sizeof text, "speed = %s\n", bad_real[i]);
        assert_int_equal(parse(&c, text, why, sizeof why), TD_EINVAL);
        snprintf(want, sizeof want, "t.conf:1: speed: expected a number, got '%s'", bad_real[i]);
        assert_string_equal(why, want);
        assert_true(c.speed == 1.0);
    }
    config_t c;
    config_default(&c);
    char why[256];
    assert_int_equal(parse(&c, "protect_reads = yes\n", why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "t.conf:1: protect_reads: expected true or false, got 'yes'");
}

static void test_parse_errors(void **state)
{
    (void)state;
    static const struct {
        const char *text;
        int rc;
        const char *why;
    } cases[] = {
        {"port = 80\n\nport = 81\n", TD_EPARSE,
         "t.conf:3: key 'port' given twice (first at line 1)"},
        {"# c\nbind = a\nport = 1\nbind = b # again\n", TD_EPARSE,
         "t.conf:4: key 'bind' given twice (first at line 2)"},
        {"port 80\n", TD_EPARSE, "t.conf:1: expected key = value"},
        {"= 80\n", TD_EPARSE, "t.conf:1: expected key = value, got no key"},
        {"prot = 80\n", TD_EPARSE, "t.conf:1: unknown key 'prot'"},
        {"Port = 80\n", TD_EPARSE, "t.conf:1: unknown key 'Port'"},
        {"port# = 80\n", TD_EPARSE, "t.conf:1: unknown key 'port#'"},
        {"port = 80x\n", TD_EINVAL,
         "t.conf:1: port: expected a whole number in decimal digits, got '80x'"},
        /* a comment needs a blank before its '#': "80#c" is the value */
        {"port = 80#c\n", TD_EINVAL,
         "t.conf:1: port: expected a whole number in decimal digits, got '80#c'"},
        {"port = # all comment\n", TD_EINVAL,
         "t.conf:1: port: expected a whole number in decimal digits, got ''"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        config_t c;
        config_default(&c);
        char why[256] = "";
        int rc = parse(&c, cases[i].text, why, sizeof why);
        if (rc != cases[i].rc || strcmp(why, cases[i].why))
            print_error("case %zu: got %d '%s', want %d '%s'\n", i, rc, why, cases[i].rc,
                        cases[i].why);
        assert_int_equal(rc, cases[i].rc);
        assert_string_equal(why, cases[i].why);
        /* nothing of a refused text is applied, not even its good lines */
        assert_int_equal(c.port, 8080);
        assert_string_equal(c.bind, "127.0.0.1");
    }
    /* a string longer than its field */
    config_t c;
    config_default(&c);
    char text[CFG_STR + 32], why[256] = "";
    snprintf(text, sizeof text, "db = %0*d\n", CFG_STR, 7);
    assert_int_equal(parse(&c, text, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "t.conf:1: db: too long (at most 255 characters)");
    /* a NUL byte inside a line */
    const char nul[] = "port = 8\0"
                       "0\n";
    assert_int_equal(config_parse(&c, nul, sizeof nul - 1, "t.conf", why, sizeof why), TD_EPARSE);
    assert_string_equal(why, "t.conf:1: NUL byte");
}

/* a line longer than CONFIG_LINE_MAX is refused, never split into two */
static void test_parse_long_line(void **state)
{
    (void)state;
    size_t n = CONFIG_LINE_MAX + 64;
    char *text = malloc(n + 16);
    assert_non_null(text);
    /* a comment line of exactly CONFIG_LINE_MAX characters is fine ... */
    memset(text, ' ', CONFIG_LINE_MAX);
    text[0] = '#';
    memcpy(text + CONFIG_LINE_MAX, "\nport = 1\n", 11);
    config_t c;
    config_default(&c);
    char why[256] = "";
    assert_int_equal(config_parse(&c, text, strlen(text), "t.conf", why, sizeof why), 0);
    assert_int_equal(c.port, 1);
    /* ... one character more is not, even where the tail would read as a setting */
    config_default(&c);
    memset(text, ' ', n);
    text[0] = '#';
    memcpy(text + CONFIG_LINE_MAX + 1 - 8, "port = 2", 8);
    memcpy(text + CONFIG_LINE_MAX + 1, "\n", 2);
    assert_int_equal(config_parse(&c, text, strlen(text), "t.conf", why, sizeof why), TD_EPARSE);
    assert_string_equal(why, "t.conf:1: line longer than 1023 characters");
    assert_int_equal(c.port, 8080);
    free(text);
}

static char g_dir[64];

static int group_setup(void **state)
{
    (void)state;
    snprintf(g_dir, sizeof g_dir, "/tmp/test_config_XXXXXX");
    return mkdtemp(g_dir) ? 0 : -1;
}

static int group_teardown(void **state)
{
    (void)state;
    char cmd[128];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", g_dir);
    return system(cmd) == 0 ? 0 : -1;
}

static void write_file(const char *path, const char *text)
{
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
}

static void test_load(void **state)
{
    (void)state;
    char path[128], why[512] = "";
    snprintf(path, sizeof path, "%s/good.conf", g_dir);
    write_file(path, "port = 1234 # c\nmodel = fem\n");
    config_t c;
    config_default(&c);
    assert_int_equal(config_load(&c, path, why, sizeof why), 0);
    assert_int_equal(c.port, 1234);
    assert_string_equal(c.model, "fem");
    /* messages carry the path and the line */
    snprintf(path, sizeof path, "%s/bad.conf", g_dir);
    write_file(path, "port = 80x\n");
    assert_int_equal(config_load(&c, path, why, sizeof why), TD_EINVAL);
    char want[256];
    snprintf(want, sizeof want, "%s:1: port: expected a whole number in decimal digits, got '80x'",
             path);
    assert_string_equal(why, want);
    /* missing, a directory, a device, a FIFO: refused, without waiting */
    assert_int_equal(config_load(&c, "/nonexistent/t.conf", why, sizeof why), TD_EIO);
    assert_string_equal(why, "/nonexistent/t.conf: cannot read: No such file or directory");
    assert_int_equal(config_load(&c, g_dir, why, sizeof why), TD_EIO);
    snprintf(want, sizeof want, "%s: is a directory, expected a configuration file", g_dir);
    assert_string_equal(why, want);
    assert_int_equal(config_load(&c, "/dev/zero", why, sizeof why), TD_EIO);
    assert_string_equal(why, "/dev/zero: not a regular file");
    snprintf(path, sizeof path, "%s/fifo", g_dir);
    assert_int_equal(mkfifo(path, 0600), 0);
    assert_int_equal(config_load(&c, path, why, sizeof why), TD_EIO);
    assert_non_null(strstr(why, "fifo: not a regular file"));
    /* at most CONFIG_FILE_MAX bytes: one more is refused before parsing */
    snprintf(path, sizeof path, "%s/big.conf", g_dir);
    write_file(path, "");
    assert_int_equal(truncate(path, CONFIG_FILE_MAX + 1), 0);
    assert_int_equal(config_load(&c, path, why, sizeof why), TD_ETOOBIG);
    assert_non_null(strstr(why, "big.conf: larger than 1048576 bytes"));
    /* exactly CONFIG_FILE_MAX bytes of comment lines is read and parsed */
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    for (size_t i = 0; i < CONFIG_FILE_MAX / 64; i++)
        fprintf(f, "#%62d\n", (int)i);
    fclose(f);
    struct stat st;
    assert_int_equal(stat(path, &st), 0);
    assert_int_equal(st.st_size, CONFIG_FILE_MAX);
    assert_int_equal(config_load(&c, path, why, sizeof why), 0);
    assert_int_equal(c.port, 1234);
}

static void test_args(void **state)
{
    (void)state;
    config_t c;
    config_default(&c);
    const char *cfg_path;
    bool check, help;
    char why[256] = "";
    char *argv[] = {"torsiond",     "--config", "/etc/t.conf", "--port", "0", "--check-config",
                    "--engine-cpu", "-1",       "--port",      "81",     NULL};
    assert_int_equal(config_args(&c, 10, argv, &cfg_path, &check, &help, why, sizeof why), 0);
    assert_string_equal(cfg_path, "/etc/t.conf");
    assert_true(check);
    assert_false(help);
    assert_int_equal(c.port, 81); /* the last one */
    char *bad[] = {"torsiond", "--port", "0x50", NULL};
    assert_int_equal(config_args(&c, 3, bad, &cfg_path, &check, &help, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "--port: port: expected a whole number in decimal digits, got '0x50'");
    char *unknown[] = {"torsiond", "--epsilon", "1", NULL};
    assert_int_equal(config_args(&c, 3, unknown, &cfg_path, &check, &help, why, sizeof why),
                     TD_EINVAL);
    assert_string_equal(why, "unknown option '--epsilon' (see torsiond --help)");
    char *novalue[] = {"torsiond", "--db", NULL};
    assert_int_equal(config_args(&c, 2, novalue, &cfg_path, &check, &help, why, sizeof why),
                     TD_EINVAL);
    assert_string_equal(why, "--db needs a value");
    char *h[] = {"torsiond", "-h", NULL};
    assert_int_equal(config_args(&c, 2, h, &cfg_path, &check, &help, why, sizeof why), 0);
    assert_true(help);
    assert_null(cfg_path);
}

static void test_check(void **state)
{
    (void)state;
    static const struct {
        const char *text, *why;
    } cases[] = {
        {"port = 65536", "port: must be in [0, 65535], got 65536"},
        {"port = -1", "port: must be in [0, 65535], got -1"},
        {"speed = 0.001", "speed: must be in [0.01, 1000], got 0.001"},
        {"model = modal", "model: expected hybrid or fem, got 'modal'"},
        {"damping = on", "damping: expected off, constant or semi-active, got 'on'"},
        {"db =", "db: required"},
        {"retention_1s_s = 0", "retention_*: must be > 0"},
        {"spin_us = 900", "spin_us: must be in [0, 500], got 900"},
        {"engine_cpu = 1024",
         "engine_cpu: must be -1 (no pinning) or a CPU number in [0, 1023], got 1024"},
        {"log_level = 8", "log_level: must be in [0, 7], got 8"},
        {"cm_store_s = 0.5", "cm_store_s: must be in [1, 3600], got 0.5"},
        {"cm_store_s = 3601", "cm_store_s: must be in [1, 3600], got 3601"},
        {"retention_cm_s = 0", "retention_cm_s: must be > 0, got 0"},
        {"fatigue_since = yesterday",
         "fatigue_since: expected an RFC 3339 time such as 2026-01-01T00:00:00Z, got 'yesterday'"},
        {"fatigue_since = 1767225600",
         "fatigue_since: expected an RFC 3339 time such as 2026-01-01T00:00:00Z, got "
         "'1767225600'"},
        {"fatigue_since = 2026-02-30T00:00:00Z",
         "fatigue_since: expected an RFC 3339 time such as 2026-01-01T00:00:00Z, got "
         "'2026-02-30T00:00:00Z'; fatigue_since: day 30 is not in 01..28 (2026-02)"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        config_t c;
        config_default(&c);
        char why[256] = "";
        assert_int_equal(parse(&c, cases[i].text, why, sizeof why), 0);
        assert_int_equal(config_check(&c, why, sizeof why), TD_EINVAL);
        assert_string_equal(why, cases[i].why);
    }
}

/* fatigue_since's times; the cm keys' defaults */
static void test_since(void **state)
{
    (void)state;
    double t = 0;
    char why[256] = "";
    assert_int_equal(config_since("2026-01-01T00:00:00Z", &t, why, sizeof why), 0);
    assert_true(t == 1767225600.0);
    assert_int_equal(config_since("2026-01-01T01:00:00+01:00", &t, why, sizeof why), 0);
    assert_true(t == 1767225600.0);
    assert_int_equal(config_since("now-1d", &t, why, sizeof why), TD_EINVAL);
    assert_int_equal(config_since("", &t, why, sizeof why), TD_EINVAL);
    config_t c;
    config_default(&c);
    assert_true(c.cm_store_s == 10);
    assert_true(c.retention_cm_s == 2 * 365 * 86400.0);
    assert_string_equal(c.fatigue_since, "");
    assert_int_equal(config_check(&c, why, sizeof why), 0);
    assert_int_equal(parse(&c, "fatigue_since = 2026-01-01T00:00:00Z\ncm_store_s = 1", why,
                           sizeof why),
                     0);
    assert_int_equal(config_check(&c, why, sizeof why), 0);
    /* fatigue_initial.<section>: numbers >= 0, each section once */
    assert_int_equal(parse(&c, "fatigue_initial.shaft_in = 0.125\nfatigue_initial.b = 0", why,
                           sizeof why),
                     0);
    assert_int_equal(c.n_initial, 2);
    assert_string_equal(c.initial[0].section, "shaft_in");
    assert_true(c.initial[0].damage == 0.125 && c.initial[0].line == 1);
    config_default(&c);
    assert_int_equal(parse(&c, "fatigue_initial.a = 1\nfatigue_initial.a = 2", why, sizeof why),
                     TD_EPARSE);
    assert_non_null(strstr(why, "fatigue_initial.a given twice (first at line 1)"));
    assert_int_equal(parse(&c, "fatigue_initial.a = -1", why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "fatigue_initial.a: expected a damage >= 0 (a number), got '-1'"));
    assert_int_equal(parse(&c, "fatigue_initial.a = x", why, sizeof why), TD_EINVAL);
    assert_int_equal(parse(&c, "fatigue_initial. = 1", why, sizeof why), TD_EINVAL);
    assert_int_equal(c.n_initial, 0); /* a refused file changes nothing */
    config_t d = c;
    assert_int_equal(parse(&d, "fatigue_initial.x = 0.5", why, sizeof why), 0);
    const char *names[4];
    assert_int_equal(config_diff(&c, &d, names, 4), 1);
    assert_string_equal(names[0], "fatigue_initial.<section>");
    assert_int_equal(config_diff(&d, &d, names, 4), 0);
}

/* channel.<rig> entries: kept in order, checked against the map as they
 * come (the message names the line and the entry), duplicates refused. */
/* config_key_name lists the table: every name is a key the parser knows,
 * each once; config_diff names what differs in the table's order */
static void test_key_names_and_diff(void **state)
{
    (void)state;
    size_t n = 0;
    for (; config_key_name(n); n++) {
        const char *k = config_key_name(n);
        for (size_t j = 0; j < n; j++)
            assert_string_not_equal(config_key_name(j), k);
        config_t c;
        config_default(&c);
        char line[128], why[256] = "";
        snprintf(line, sizeof line, "%s = @\n", k);
        config_parse(&c, line, strlen(line), "t.conf", why, sizeof why);
        assert_null(strstr(why, "unknown key")); /* refused for its value, if at all */
    }
    assert_true(n >= 27);
    assert_string_equal(config_key_name(0), "bind");
    assert_null(config_key_name(n + 5));

    config_t a, b;
    config_default(&a);
    config_default(&b);
    const char *names[4];
    assert_int_equal(config_diff(&a, &b, names, 4), 0);
    b.port = 9000;
    snprintf(b.token_file, sizeof b.token_file, "/etc/torsiond/tokens");
    b.protect_reads = true;
    assert_int_equal(config_diff(&a, &b, names, 4), 3);
    assert_string_equal(names[0], "port");
    assert_string_equal(names[1], "token_file");
    assert_string_equal(names[2], "protect_reads");
    assert_int_equal(config_diff(&a, &b, names, 1), 3); /* counted beyond max */
    assert_string_equal(names[0], "port");
}

static void test_channel_entries(void **state)
{
    (void)state;
    config_t c;
    config_default(&c);
    char why[512] = "";
    const char *text = "source = rig\n"
                       "channel.load_cell_kN = housing_torque_Nm scale=1000 min=-5000 max=5000\n"
                       "channel.speed_rads = motor_speed_rpm scale=9.549296585513721\n"
                       "channel.temp = ignore   # not ours\n"
                       "udp_listen = 127.0.0.1:0\n"
                       "command_udp = [::1]:9000\n";
    assert_int_equal(config_parse(&c, text, strlen(text), "r.conf", why, sizeof why), 0);
    assert_int_equal(c.n_channels, 3);
    assert_string_equal(c.channels[0].rig, "load_cell_kN");
    assert_string_equal(c.channels[2].spec, "ignore");
    assert_int_equal(c.channels[1].line, 3);
    assert_int_equal(config_check(&c, why, sizeof why), 0);
    chanmap_t *m;
    assert_int_equal(config_channel_map(&c, &m, why, sizeof why), 0);
    const chanmap_entry_t *e = chanmap_find(m, "load_cell_kN", strlen("load_cell_kN"));
    assert_non_null(e);
    assert_true(e->scale == 1000 && e->max == 5000);
    assert_non_null(chanmap_find(m, "housing_rate_rads", strlen("housing_rate_rads")));
    chanmap_destroy(m);
    char host[64];
    int port;
    assert_int_equal(config_host_port(c.command_udp, host, sizeof host, &port), 0);
    assert_string_equal(host, "::1");
    assert_int_equal(port, 9000);
    static const struct {
        const char *text, *why;
    } bad[] = {
        {"channel.x = nope\n", "r.conf:1: channel.x: "},
        {"channel.x = housing_torque_Nm scale=0\n", "r.conf:1: channel.x: "},
        {"channel.x = housing_torque_Nm\nchannel.x = motor_speed_rpm\n",
         "r.conf:2: channel.x given twice (first at line 1)"},
        {"source = plant\n", NULL},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        config_t d;
        config_default(&d);
        int rc = config_parse(&d, bad[i].text, strlen(bad[i].text), "r.conf", why, sizeof why);
        if (bad[i].why) {
            assert_true(rc < 0);
            assert_non_null(strstr(why, bad[i].why));
            assert_int_equal(d.n_channels, 0); /* a refused file changes nothing */
        } else {
            assert_int_equal(rc, 0);
            assert_int_equal(config_check(&d, why, sizeof why), TD_EINVAL);
            assert_string_equal(why, "source: expected simulation or rig, got 'plant'");
        }
    }
    assert_int_equal(config_host_port("host", NULL, 0, NULL), TD_EINVAL);
    assert_int_equal(config_host_port("host:99999", NULL, 0, NULL), TD_EINVAL);
    assert_int_equal(config_host_port(":80", NULL, 0, NULL), TD_EINVAL);
    assert_int_equal(config_host_port("h:-1", NULL, 0, NULL), TD_EINVAL);
    config_t d;
    config_default(&d);
    const char *sim_cmd = "command_udp = 127.0.0.1:9000\n";
    assert_int_equal(config_parse(&d, sim_cmd, strlen(sim_cmd), "r.conf", why, sizeof why), 0);
    assert_int_equal(config_check(&d, why, sizeof why), TD_EINVAL); /* simulation: no command out */
}

/* The mqtt_* keys: defaults are the client's, each key parses strictly,
 * MQTT is on only with a topic, format names and the simulation's refusal of
 * the ingest topic are config_check's. */
static void test_mqtt_keys(void **state)
{
    (void)state;
    config_t c;
    config_default(&c);
    mqtt_config_t m;
    mqtt_config_default(&m);
    assert_string_equal(c.mqtt_host, m.host);
    assert_int_equal(c.mqtt_port, m.port);
    assert_int_equal(c.mqtt_keepalive_s, m.keepalive_s);
    assert_true(c.mqtt_connect_timeout_s == m.connect_timeout_s);
    assert_string_equal(c.mqtt_ingest_format, "auto");
    assert_string_equal(c.mqtt_command_format, "lp");
    assert_int_equal(c.mqtt_max_inflight, m.max_inflight);
    assert_true(c.mqtt_backoff_min_s == m.backoff_min_s && c.mqtt_backoff_max_s == m.backoff_max_s);
    assert_false(config_mqtt_on(&c));
    char why[512] = "";
    const char *text = "source = rig\n"
                       "mqtt_host = broker.example\n"
                       "mqtt_port = 8883\n"
                       "mqtt_client_id = torsiond-r1\n"
                       "mqtt_credentials_file = /etc/torsiond/mqtt\n"
                       "mqtt_keepalive_s = 60\n"
                       "mqtt_connect_timeout_s = 2.5\n"
                       "mqtt_ingest_topic = rig/r1/#\n"
                       "mqtt_ingest_qos = 1\n"
                       "mqtt_ingest_format = json\n"
                       "mqtt_command_topic = torsiond/r1/command\n"
                       "mqtt_command_format = json\n"
                       "mqtt_max_inflight = 100\n"
                       "mqtt_status_topic = torsiond/r1/status\n"
                       "mqtt_status_qos = 1\n"
                       "mqtt_backoff_min_s = 0.1\n"
                       "mqtt_backoff_max_s = 5\n"
                       "mqtt_tls_ca_file = /etc/ssl/ca.pem\n"
                       "mqtt_tls_cert_file = /etc/torsiond/c.pem\n"
                       "mqtt_tls_key_file = /etc/torsiond/k.pem\n";
    assert_int_equal(parse(&c, text, why, sizeof why), 0);
    assert_int_equal(config_check(&c, why, sizeof why), 0);
    assert_true(config_mqtt_on(&c));
    assert_string_equal(c.mqtt_host, "broker.example");
    assert_int_equal(c.mqtt_port, 8883);
    assert_true(c.mqtt_connect_timeout_s == 2.5 && c.mqtt_backoff_max_s == 5);
    assert_int_equal(c.mqtt_max_inflight, 100);
    assert_string_equal(c.mqtt_tls_key_file, "/etc/torsiond/k.pem");
    /* any one topic turns it on */
    static const char *const one[] = {"mqtt_ingest_topic = a", "mqtt_command_topic = a",
                                      "mqtt_status_topic = a"};
    for (int i = 0; i < 3; i++) {
        config_default(&c);
        assert_int_equal(parse(&c, one[i], why, sizeof why), 0);
        assert_true(config_mqtt_on(&c));
    }
    static const struct {
        const char *text, *why;
    } bad[] = {
        {"mqtt_port = 18x", "t.conf:1: mqtt_port: expected a whole number in decimal digits, got '18x'"},
        {"mqtt_connect_timeout_s = inf", "t.conf:1: mqtt_connect_timeout_s: expected a number, got 'inf'"},
        {"mqtt_hots = x", "t.conf:1: unknown key 'mqtt_hots'"},
        {"mqtt_port = 1\nmqtt_port = 2", "t.conf:2: key 'mqtt_port' given twice (first at line 1)"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        config_default(&c);
        assert_true(parse(&c, bad[i].text, why, sizeof why) < 0);
        assert_string_equal(why, bad[i].why);
    }
    static const struct {
        const char *text, *why;
    } check[] = {
        {"mqtt_ingest_format = xml", "mqtt_ingest_format: expected auto, lp or json, got 'xml'"},
        {"mqtt_command_format = auto", "mqtt_command_format: expected lp or json, got 'auto'"},
        {"mqtt_ingest_topic = rig/#",
         "mqtt_ingest_topic: only with source = rig (the simulation takes no measurements); "
         "mqtt_command_topic and mqtt_status_topic work in both"},
    };
    for (size_t i = 0; i < sizeof check / sizeof check[0]; i++) {
        config_default(&c);
        assert_int_equal(parse(&c, check[i].text, why, sizeof why), 0);
        assert_int_equal(config_check(&c, why, sizeof why), TD_EINVAL);
        assert_string_equal(why, check[i].why);
    }
    /* the simulation may publish its command and status */
    config_default(&c);
    assert_int_equal(parse(&c, "mqtt_command_topic = t/c\nmqtt_status_topic = t/s", why, sizeof why), 0);
    assert_int_equal(config_check(&c, why, sizeof why), 0);
}

/* alarm.<id> entries over the defaults: a default replaced in place, one
 * dropped, one added at the end; refusals name the line and the key. */
static void test_alarm_entries(void **state)
{
    (void)state;
    int nd;
    const alarm_def_t *defs = monitor_default_alarms(&nd);
    config_t c;
    config_default(&c);
    char why[512] = "";
    alarm_def_t out[MONITOR_MAX_ALARMS];
    int n = -1;
    assert_int_equal(config_alarm_defs(&c, out, MONITOR_MAX_ALARMS, &n, why, sizeof why), 0);
    assert_int_equal(n, nd);
    assert_string_equal(out[0].id, defs[0].id);
    const char *text = "alarm.shaft_in_pp_high = quantity=shaft_in_pp threshold=8.5 unit=Mn "
                       "severity=critical deadband=0.5 on_delay_s=2 off_delay_s=5\n"
                       "alarm.speed_low = off   # not on this drive\n"
                       "alarm.tool_rms = quantity=shaft_out_rms threshold=10\n";
    assert_int_equal(config_parse(&c, text, strlen(text), "a.conf", why, sizeof why), 0);
    assert_int_equal(c.n_alarms, 3);
    assert_int_equal(c.alarms[2].line, 3);
    assert_int_equal(config_alarm_defs(&c, out, MONITOR_MAX_ALARMS, &n, why, sizeof why), 0);
    assert_int_equal(n, nd); /* one dropped, one added */
    assert_string_equal(out[0].id, "shaft_in_pp_high");
    assert_true(out[0].threshold == 8.5);
    assert_int_equal(out[0].sev, ALARM_CRITICAL);
    assert_string_equal(out[n - 1].id, "tool_rms");
    for (int i = 0; i < n; i++)
        assert_string_not_equal(out[i].id, "speed_low");
    static const struct {
        const char *text, *why;
    } bad[] = {
        {"alarm.a = quantity=shaft_in_pp threshold=abc\n",
         "b.conf:1: alarm.a: threshold: expected a number, got 'abc'"},
        {"port = 1\nalarm.a = quantity=x threshold=1\n", "b.conf:2: alarm.a: quantity: unknown 'x'"},
        {"alarm.zzz = off\n", "b.conf:1: alarm.zzz = off: no default alarm zzz"},
        {"alarm.A = quantity=shaft_in_pp threshold=1\n", "b.conf:1: alarm.A: id 'A'"},
        {"alarm. = quantity=shaft_in_pp threshold=1\n", "b.conf:1: alarm.: id ''"},
        {"alarm.a = quantity=shaft_in_pp threshold=1\nalarm.a = off\n",
         "b.conf:2: alarm.a given twice (first at line 1)"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        config_t d;
        config_default(&d);
        int rc = config_parse(&d, bad[i].text, strlen(bad[i].text), "b.conf", why, sizeof why);
        assert_true(rc < 0);
        if (!strstr(why, bad[i].why))
            fail_msg("got '%s', expected '%s'", why, bad[i].why);
        assert_int_equal(d.n_alarms, 0); /* a refused file changes nothing */
    }
    /* more than MONITOR_MAX_ALARMS in all */
    config_t d;
    config_default(&d);
    int rc = 0;
    for (int i = 0; i < CONFIG_ALARMS_MAX && !rc; i++) {
        char line[128];
        snprintf(line, sizeof line, "alarm.extra%d = quantity=shaft_in_rms threshold=%d\n", i, i);
        rc = config_parse(&d, line, strlen(line), "m.conf", why, sizeof why);
    }
    assert_int_equal(rc, TD_EINVAL);
    assert_non_null(strstr(why, "more than 32 alarms"));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_mqtt_keys),       cmocka_unit_test(test_channel_entries),
        cmocka_unit_test(test_alarm_entries),   cmocka_unit_test(test_defaults),
        cmocka_unit_test(test_parse_syntax),
        cmocka_unit_test(test_parse_numbers),
        cmocka_unit_test(test_parse_errors),
        cmocka_unit_test(test_parse_long_line),
        cmocka_unit_test(test_load),
        cmocka_unit_test(test_args),
        cmocka_unit_test(test_check), cmocka_unit_test(test_since),
        cmocka_unit_test(test_key_names_and_diff),
    };
    return cmocka_run_group_tests(tests, group_setup, group_teardown);
}
