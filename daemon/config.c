/* Configuration file and flags of torsiond. */
#include "daemon/config.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

const char config_usage[] =
    "usage: torsiond [--config FILE] [--bind ADDR] [--port N] [--db FILE] [--token-file FILE]\n"
    "                [--plant FILE] [--speed X] [--static-dir DIR] [--model hybrid|fem]\n"
    "                [--damping off|constant|semi-active] [--spin-us N] [--engine-cpu N]\n"
    "                [--check-config] [--help]\n"
    "  Runs the drive-train model and its MR damping controller in real time, stores the\n"
    "  time series in SQLite and serves REST/JSON (docs/api.md) and the dashboard.\n"
    "  --port 0 picks a free port and logs it. Flags override the config file\n"
    "  (docs/operations.md, example: systemd/torsiond.conf).\n";

void config_default(config_t *c)
{
    memset(c, 0, sizeof *c);
    snprintf(c->bind, sizeof c->bind, "127.0.0.1");
    c->port = 8080;
    snprintf(c->db, sizeof c->db, "./var/torsiond.db");
    snprintf(c->model, sizeof c->model, "hybrid");
    snprintf(c->damping, sizeof c->damping, "semi-active");
    c->speed = 1.0;
    c->damping_Nspm = 1125.0;
    c->epsilon = 3.947;
    c->retention_raw_s = 86400.0;
    c->retention_1s_s = 30 * 86400.0;
    c->retention_1m_s = 2 * 365 * 86400.0;
    c->log_level = 6;
    c->spin_us = SPIN_US_DEFAULT;
    c->engine_cpu = -1;
}

static char *trim(char *s)
{
    while (*s == ' ' || *s == '\t')
        s++;
    char *e = s + strlen(s);
    while (e > s && (e[-1] == ' ' || e[-1] == '\t' || e[-1] == '\n' || e[-1] == '\r'))
        *--e = '\0';
    return s;
}

static int num(const char *v, double *out)
{
    char *end;
    errno = 0;
    double d = strtod(v, &end);
    if (end == v || *end || errno || !isfinite(d))
        return -1;
    *out = d;
    return 0;
}

/* Sets key to value; 0, or -1 with why (unknown key or bad value). */
static int set(config_t *c, const char *key, const char *v, char *why, size_t wl)
{
    struct {
        const char *key;
        char *dst;
        size_t len;
    } strs[] = {{"bind", c->bind, sizeof c->bind},
                {"db", c->db, sizeof c->db},
                {"token_file", c->token_file, sizeof c->token_file},
                {"plant", c->plant, sizeof c->plant},
                {"static_dir", c->static_dir, sizeof c->static_dir},
                {"model", c->model, sizeof c->model},
                {"damping", c->damping, sizeof c->damping}};
    for (size_t i = 0; i < sizeof strs / sizeof strs[0]; i++)
        if (!strcmp(key, strs[i].key)) {
            if (strlen(v) >= strs[i].len) {
                td_why(why, wl, "%s: too long", key);
                return -1;
            }
            snprintf(strs[i].dst, strs[i].len, "%s", v);
            return 0;
        }
    struct {
        const char *key;
        double *dst;
    } nums[] = {{"speed", &c->speed},
                {"damping_Nspm", &c->damping_Nspm},
                {"epsilon", &c->epsilon},
                {"retention_raw_s", &c->retention_raw_s},
                {"retention_1s_s", &c->retention_1s_s},
                {"retention_1m_s", &c->retention_1m_s},
                {"spin_us", &c->spin_us}};
    for (size_t i = 0; i < sizeof nums / sizeof nums[0]; i++)
        if (!strcmp(key, nums[i].key)) {
            if (num(v, nums[i].dst)) {
                td_why(why, wl, "%s: expected a number, got '%s'", key, v);
                return -1;
            }
            return 0;
        }
    double d;
    if (!strcmp(key, "port") || !strcmp(key, "log_level") || !strcmp(key, "engine_cpu")) {
        if (num(v, &d) || floor(d) != d || fabs(d) > 1e6) {
            td_why(why, wl, "%s: expected a whole number, got '%s'", key, v);
            return -1;
        }
        *(!strcmp(key, "port")        ? &c->port
          : !strcmp(key, "log_level") ? &c->log_level
                                      : &c->engine_cpu) = (int)d;
        return 0;
    }
    if (!strcmp(key, "protect_reads")) {
        if (strcmp(v, "true") && strcmp(v, "false")) {
            td_why(why, wl, "protect_reads: expected true or false, got '%s'", v);
            return -1;
        }
        c->protect_reads = !strcmp(v, "true");
        return 0;
    }
    td_why(why, wl, "unknown key '%s'", key);
    return -1;
}

int config_load(config_t *c, const char *path, char *why, size_t why_len)
{
    FILE *f = fopen(path, "r");
    if (!f) {
        td_why(why, why_len, "%s: cannot read: %s", path, strerror(errno));
        return 2;
    }
    char line[1024], msg[256];
    int n = 0, rc = 0;
    while (fgets(line, sizeof line, f)) {
        n++;
        char *s = trim(line);
        if (!*s || *s == '#')
            continue;
        char *eq = strchr(s, '=');
        if (!eq) {
            td_why(why, why_len, "%s:%d: expected key = value", path, n);
            rc = 2;
            break;
        }
        *eq = '\0';
        if (set(c, trim(s), trim(eq + 1), msg, sizeof msg)) {
            td_why(why, why_len, "%s:%d: %s", path, n, msg);
            rc = 2;
            break;
        }
    }
    fclose(f);
    return rc;
}

int config_args(config_t *c, int argc, char **argv, const char **config_path, bool *check,
                bool *help, char *why, size_t why_len)
{
    static const struct {
        const char *flag, *key;
    } map[] = {{"--bind", "bind"},
               {"--port", "port"},
               {"--db", "db"},
               {"--token-file", "token_file"},
               {"--plant", "plant"},
               {"--speed", "speed"},
               {"--static-dir", "static_dir"},
               {"--model", "model"},
               {"--damping", "damping"},
               {"--spin-us", "spin_us"},
               {"--engine-cpu", "engine_cpu"}};
    *config_path = NULL;
    *check = *help = false;
    for (int i = 1; i < argc; i++) {
        const char *a = argv[i];
        if (!strcmp(a, "--help") || !strcmp(a, "-h")) {
            *help = true;
            continue;
        }
        if (!strcmp(a, "--check-config")) {
            *check = true;
            continue;
        }
        if (!strcmp(a, "--config")) {
            if (i + 1 >= argc) {
                td_why(why, why_len, "--config needs a value");
                return 2;
            }
            *config_path = argv[++i];
            continue;
        }
        size_t k = 0;
        while (k < sizeof map / sizeof map[0] && strcmp(a, map[k].flag))
            k++;
        if (k == sizeof map / sizeof map[0]) {
            td_why(why, why_len, "unknown option '%s' (see torsiond --help)", a);
            return 2;
        }
        if (i + 1 >= argc) {
            td_why(why, why_len, "%s needs a value", a);
            return 2;
        }
        char msg[256];
        if (set(c, map[k].key, argv[++i], msg, sizeof msg)) {
            td_why(why, why_len, "%s: %s", a, msg);
            return 2;
        }
    }
    return 0;
}

int config_check(const config_t *c, char *why, size_t why_len)
{
    if (c->port < 0 || c->port > 65535) {
        td_why(why, why_len, "port: must be in [0, 65535], got %d", c->port);
        return 2;
    }
    if (!(c->speed >= 0.01 && c->speed <= 1000)) {
        td_why(why, why_len, "speed: must be in [0.01, 1000], got %g", c->speed);
        return 2;
    }
    if (strcmp(c->model, "hybrid") && strcmp(c->model, "fem")) {
        td_why(why, why_len, "model: expected hybrid or fem, got '%s'", c->model);
        return 2;
    }
    if (strcmp(c->damping, "off") && strcmp(c->damping, "constant") &&
        strcmp(c->damping, "semi-active")) {
        td_why(why, why_len, "damping: expected off, constant or semi-active, got '%s'",
               c->damping);
        return 2;
    }
    if (!c->db[0]) {
        td_why(why, why_len, "db: required");
        return 2;
    }
    if (!(c->retention_raw_s > 0 && c->retention_1s_s > 0 && c->retention_1m_s > 0)) {
        td_why(why, why_len, "retention_*: must be > 0");
        return 2;
    }
    if (!(c->spin_us >= 0 && c->spin_us <= 500)) {
        td_why(why, why_len, "spin_us: must be in [0, 500], got %g", c->spin_us);
        return 2;
    }
    if (c->engine_cpu < -1 || c->engine_cpu > 1023) {
        td_why(why, why_len,
               "engine_cpu: must be -1 (no pinning) or a CPU number in [0, 1023], got %d",
               c->engine_cpu);
        return 2;
    }
    if (c->log_level < 0 || c->log_level > 7) {
        td_why(why, why_len, "log_level: must be in [0, 7], got %d", c->log_level);
        return 2;
    }
    return 0;
}
