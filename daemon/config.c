/* Configuration file and flags of torsiond: one table of keys (name, flag,
 * kind, field), a strict line parser over text in memory, and a bounded
 * reader of the file. */
#include "daemon/config.h"

#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "common/buf.h"
#include "common/err.h"
#include "common/num.h"
#include "common/frame.h"
#include "api/query.h"
#include "daemon/mqtt.h"
#include "ingest/chanmap.h"
#include "monitor/monitor.h"

const char config_usage[] =
    "usage: torsiond [--config FILE] [--bind ADDR] [--port N] [--db FILE] [--token-file FILE]\n"
    "                [--plant FILE] [--speed X] [--static-dir DIR] [--model hybrid|fem]\n"
    "                [--damping off|constant|semi-active] [--spin-us N] [--engine-cpu N]\n"
    "                [--source simulation|rig] [--udp-listen ADDR:PORT] [--command-udp HOST:PORT]\n"
    "                [--check-config] [--list-config-keys] [--version] [-h|--help]\n"
    "  Runs the drive-train model and its MR damping controller in real time, stores the\n"
    "  time series in SQLite and serves REST/JSON (docs/api.md) and the dashboard.\n"
    "  --port 0 picks a free port and logs it. Flags override the config file\n"
    "  (docs/operations.md, example: systemd/torsiond.conf). --check-config runs every\n"
    "  check of a start (files, address, port, database path) and exits 0 if it would pass.\n"
    "  --list-config-keys prints every key of the file, one a line. SIGHUP reloads the\n"
    "  token file (torsiond(8), RELOAD).\n";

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
    c->damping_min_Nspm = NAN; /* the plant's c_min */
    c->damping_max_Nspm = NAN; /* the plant's c_max */
    c->epsilon = 3.947;
    c->retention_raw_s = 86400.0;
    c->retention_1s_s = 30 * 86400.0;
    c->retention_1m_s = 2 * 365 * 86400.0;
    c->log_level = 6;
    c->spin_us = SPIN_US_DEFAULT;
    c->http_timeout_s = 10;
    c->http_request_timeout_s = 10;
    c->engine_cpu = -1;
    snprintf(c->source, sizeof c->source, "simulation");
    c->rig_max_age_s = 0.05;
    c->ingest_max_future_s = 60;
    c->ingest_max_body_mb = 16;
    mqtt_config_t m; /* MQTT's defaults are the client's */
    mqtt_config_default(&m);
    snprintf(c->mqtt_host, sizeof c->mqtt_host, "%s", m.host);
    c->mqtt_port = m.port;
    c->mqtt_keepalive_s = m.keepalive_s;
    c->mqtt_connect_timeout_s = m.connect_timeout_s;
    c->mqtt_ingest_qos = m.ingest_qos;
    snprintf(c->mqtt_ingest_format, sizeof c->mqtt_ingest_format, "%s",
             mqtt_format_name(m.ingest_format));
    snprintf(c->mqtt_command_format, sizeof c->mqtt_command_format, "%s",
             mqtt_format_name(m.command_format));
    c->mqtt_max_inflight = m.max_inflight;
    c->mqtt_status_qos = m.status_qos;
    c->mqtt_backoff_min_s = m.backoff_min_s;
    c->mqtt_backoff_max_s = m.backoff_max_s;
    c->condition_monitoring = true;
    c->spectrum_window_s = 60;
    c->spectrum_segment = 4096;
    c->mode_baseline_s = 600;
    c->cm_store_s = 10;
    c->retention_cm_s = 2 * 365 * 86400.0;
}

bool config_mqtt_on(const config_t *c)
{
    return c->mqtt_ingest_topic[0] || c->mqtt_command_topic[0] || c->mqtt_status_topic[0];
}

typedef enum { K_STR, K_NUM, K_INT, K_BOOL } kind_t;

#define FIELD(f) offsetof(config_t, f), sizeof(((config_t *)0)->f)

/* every key once: its flag (NULL: file only), kind and field */
static const struct key {
    const char *name, *flag;
    kind_t kind;
    size_t off, size;
} keys[] = {
    {"bind", "--bind", K_STR, FIELD(bind)},
    {"port", "--port", K_INT, FIELD(port)},
    {"db", "--db", K_STR, FIELD(db)},
    {"token_file", "--token-file", K_STR, FIELD(token_file)},
    {"plant", "--plant", K_STR, FIELD(plant)},
    {"static_dir", "--static-dir", K_STR, FIELD(static_dir)},
    {"speed", "--speed", K_NUM, FIELD(speed)},
    {"model", "--model", K_STR, FIELD(model)},
    {"damping", "--damping", K_STR, FIELD(damping)},
    {"damping_Nspm", NULL, K_NUM, FIELD(damping_Nspm)},
    {"damping_min_Nspm", NULL, K_NUM, FIELD(damping_min_Nspm)},
    {"damping_max_Nspm", NULL, K_NUM, FIELD(damping_max_Nspm)},
    {"epsilon", NULL, K_NUM, FIELD(epsilon)},
    {"protect_reads", NULL, K_BOOL, FIELD(protect_reads)},
    {"retention_raw_s", NULL, K_NUM, FIELD(retention_raw_s)},
    {"retention_1s_s", NULL, K_NUM, FIELD(retention_1s_s)},
    {"retention_1m_s", NULL, K_NUM, FIELD(retention_1m_s)},
    {"log_level", NULL, K_INT, FIELD(log_level)},
    {"spin_us", "--spin-us", K_NUM, FIELD(spin_us)},
    {"engine_cpu", "--engine-cpu", K_INT, FIELD(engine_cpu)},
    {"http_timeout_s", NULL, K_INT, FIELD(http_timeout_s)},
    {"http_request_timeout_s", NULL, K_INT, FIELD(http_request_timeout_s)},
    {"source", "--source", K_STR, FIELD(source)},
    {"rig_max_age_s", NULL, K_NUM, FIELD(rig_max_age_s)},
    {"ingest_measurement", NULL, K_STR, FIELD(ingest_measurement)},
    {"ingest_max_future_s", NULL, K_NUM, FIELD(ingest_max_future_s)},
    {"ingest_max_body_mb", NULL, K_INT, FIELD(ingest_max_body_mb)},
    {"udp_listen", "--udp-listen", K_STR, FIELD(udp_listen)},
    {"command_udp", "--command-udp", K_STR, FIELD(command_udp)},
    {"mqtt_host", NULL, K_STR, FIELD(mqtt_host)},
    {"mqtt_port", NULL, K_INT, FIELD(mqtt_port)},
    {"mqtt_client_id", NULL, K_STR, FIELD(mqtt_client_id)},
    {"mqtt_credentials_file", NULL, K_STR, FIELD(mqtt_credentials_file)},
    {"mqtt_keepalive_s", NULL, K_INT, FIELD(mqtt_keepalive_s)},
    {"mqtt_connect_timeout_s", NULL, K_NUM, FIELD(mqtt_connect_timeout_s)},
    {"mqtt_ingest_topic", NULL, K_STR, FIELD(mqtt_ingest_topic)},
    {"mqtt_ingest_qos", NULL, K_INT, FIELD(mqtt_ingest_qos)},
    {"mqtt_ingest_format", NULL, K_STR, FIELD(mqtt_ingest_format)},
    {"mqtt_command_topic", NULL, K_STR, FIELD(mqtt_command_topic)},
    {"mqtt_command_format", NULL, K_STR, FIELD(mqtt_command_format)},
    {"mqtt_max_inflight", NULL, K_INT, FIELD(mqtt_max_inflight)},
    {"mqtt_status_topic", NULL, K_STR, FIELD(mqtt_status_topic)},
    {"mqtt_status_qos", NULL, K_INT, FIELD(mqtt_status_qos)},
    {"mqtt_backoff_min_s", NULL, K_NUM, FIELD(mqtt_backoff_min_s)},
    {"mqtt_backoff_max_s", NULL, K_NUM, FIELD(mqtt_backoff_max_s)},
    {"mqtt_tls_ca_file", NULL, K_STR, FIELD(mqtt_tls_ca_file)},
    {"condition_monitoring", NULL, K_BOOL, FIELD(condition_monitoring)},
    {"spectrum_window_s", NULL, K_NUM, FIELD(spectrum_window_s)},
    {"spectrum_segment", NULL, K_INT, FIELD(spectrum_segment)},
    {"mode_baseline_s", NULL, K_NUM, FIELD(mode_baseline_s)},
    {"cm_store_s", NULL, K_NUM, FIELD(cm_store_s)},
    {"retention_cm_s", NULL, K_NUM, FIELD(retention_cm_s)},
    {"fatigue_since", NULL, K_STR, FIELD(fatigue_since)},
    {"mqtt_tls_cert_file", NULL, K_STR, FIELD(mqtt_tls_cert_file)},
    {"mqtt_tls_key_file", NULL, K_STR, FIELD(mqtt_tls_key_file)},
};
#define N_KEYS (sizeof keys / sizeof keys[0])

static const struct key *key_named(const char *name)
{
    for (size_t i = 0; i < N_KEYS; i++)
        if (!strcmp(name, keys[i].name))
            return &keys[i];
    return NULL;
}

const char *config_key_name(size_t i)
{
    return i < N_KEYS ? keys[i].name : NULL;
}

size_t config_diff(const config_t *a, const config_t *b, const char **names, size_t max)
{
    size_t n = 0;
    for (size_t i = 0; i < N_KEYS; i++) {
        const char *x = (const char *)a + keys[i].off, *y = (const char *)b + keys[i].off;
        bool same = keys[i].kind == K_STR ? strcmp(x, y) == 0 : memcmp(x, y, keys[i].size) == 0;
        if (!same && n++ < max)
            names[n - 1] = keys[i].name;
    }
    bool same = a->n_initial == b->n_initial; /* the entries, in file order */
    for (int k = 0; same && k < a->n_initial; k++)
        same = !strcmp(a->initial[k].section, b->initial[k].section) &&
               a->initial[k].damage == b->initial[k].damage;
    if (!same && n++ < max)
        names[n - 1] = CONFIG_INITIAL_PREFIX "<section>";
    return n;
}

static const char digits[] = "0123456789";

/* [-]digits: 0, -1 for other text, -2 beyond int */
static int parse_whole(const char *v, int *out)
{
    const char *p = v + (*v == '-');
    size_t n = strspn(p, digits);
    if (n == 0 || p[n])
        return -1;
    errno = 0;
    long l = strtol(v, NULL, 10);
    if (errno || l < INT_MIN || l > INT_MAX)
        return -2;
    *out = (int)l;
    return 0;
}

/* Sets k's field from text v; 0, or TD_EINVAL with why naming the key. */
static int set(config_t *c, const struct key *k, const char *v, char *why, size_t wl)
{
    void *dst = (char *)c + k->off;
    switch (k->kind) {
    case K_STR:
        if (strlen(v) >= k->size) {
            td_why(why, wl, "%s: too long (at most %zu characters)", k->name, k->size - 1);
            return TD_EINVAL;
        }
        memcpy(dst, v, strlen(v) + 1);
        return 0;
    case K_NUM:
        if (!num_decimal(v, dst)) {
            td_why(why, wl, "%s: expected a number, got '%s'", k->name, v);
            return TD_EINVAL;
        }
        return 0;
    case K_INT:
        switch (parse_whole(v, dst)) {
        case 0:
            return 0;
        case -1:
            td_why(why, wl, "%s: expected a whole number in decimal digits, got '%s'", k->name, v);
            return TD_EINVAL;
        default:
            td_why(why, wl, "%s: %s is out of range", k->name, v);
            return TD_ERANGE;
        }
    case K_BOOL:
        if (strcmp(v, "true") && strcmp(v, "false")) {
            td_why(why, wl, "%s: expected true or false, got '%s'", k->name, v);
            return TD_EINVAL;
        }
        *(bool *)dst = !strcmp(v, "true");
        return 0;
    }
    return TD_EINVAL;
}

int config_channel_map(const config_t *c, chanmap_t **out, char *why, size_t why_len)
{
    const char *ours[FRAME_N_CHANNELS + 1];
    for (int i = 0; i < FRAME_N_CHANNELS; i++)
        ours[i] = frame_channel_names[i];
    ours[FRAME_N_CHANNELS] = CONFIG_RATE_CHANNEL;
    chanmap_t *m = chanmap_create(ours, FRAME_N_CHANNELS + 1, why, why_len);
    if (!m)
        return TD_ENOMEM;
    for (int i = 0; i < c->n_channels; i++) {
        char msg[256];
        int rc = chanmap_add(m, c->channels[i].rig, c->channels[i].spec, msg, sizeof msg);
        if (rc) {
            td_why(why, why_len, "%s%s: %s", CHANMAP_KEY_PREFIX, c->channels[i].rig, msg);
            chanmap_destroy(m);
            return rc;
        }
    }
    *out = m;
    return 0;
}

/* A channel.<rig> = spec entry, checked against the map built so far. */
static int add_channel(config_t *c, const char *rig, const char *spec, int line, char *why,
                       size_t wl)
{
    for (int i = 0; i < c->n_channels; i++)
        if (!strcmp(c->channels[i].rig, rig)) {
            td_why(why, wl, "%s%s given twice (first at line %d)", CHANMAP_KEY_PREFIX, rig,
                   c->channels[i].line);
            return TD_EPARSE;
        }
    if (c->n_channels == CONFIG_CHANNELS_MAX) {
        td_why(why, wl, "%s%s: at most %d channel entries", CHANMAP_KEY_PREFIX, rig,
               CONFIG_CHANNELS_MAX);
        return TD_EINVAL;
    }
    config_channel_t *e = &c->channels[c->n_channels];
    if (strlen(rig) >= sizeof e->rig || strlen(spec) >= sizeof e->spec) {
        td_why(why, wl, "%s%.64s: name or value too long", CHANMAP_KEY_PREFIX, rig);
        return TD_EINVAL;
    }
    snprintf(e->rig, sizeof e->rig, "%s", rig);
    snprintf(e->spec, sizeof e->spec, "%s", spec);
    e->line = line;
    c->n_channels++;
    chanmap_t *m;
    int rc = config_channel_map(c, &m, why, wl); /* the whole map so far: names its fault */
    if (rc) {
        c->n_channels--;
        return rc;
    }
    chanmap_destroy(m);
    return 0;
}

int config_alarm_defs(const config_t *c, alarm_def_t *out, int max, int *n, char *why,
                      size_t why_len)
{
    int nd;
    const alarm_def_t *defs = monitor_default_alarms(&nd);
    int k = 0;
    for (int i = 0; i < nd && k < max; i++)
        out[k++] = defs[i];
    for (int i = 0; i < c->n_alarms; i++) {
        const config_alarm_t *e = &c->alarms[i];
        int at = -1;
        for (int j = 0; j < k; j++)
            if (!strcmp(out[j].id, e->id))
                at = j;
        if (!strcmp(e->spec, "off")) {
            if (at < 0) {
                td_why(why, why_len, "%s%s = off: no default alarm %s", CONFIG_ALARM_PREFIX,
                       e->id, e->id);
                return TD_EINVAL;
            }
            memmove(&out[at], &out[at + 1], (size_t)(k - at - 1) * sizeof *out);
            k--;
            continue;
        }
        alarm_def_t d;
        char msg[200];
        if (alarm_def_parse(e->id, e->spec, &d, msg, sizeof msg)) {
            td_why(why, why_len, "%s%s: %s", CONFIG_ALARM_PREFIX, e->id, msg);
            return TD_EINVAL;
        }
        if (at < 0 && (k == max || k == MONITOR_MAX_ALARMS)) {
            td_why(why, why_len, "%s%s: more than %d alarms", CONFIG_ALARM_PREFIX, e->id,
                   MONITOR_MAX_ALARMS);
            return TD_EINVAL;
        }
        out[at < 0 ? k++ : at] = d;
    }
    *n = k;
    return 0;
}

/* A fatigue_initial.<section> = damage entry: given once, a number >= 0 (the
 * section is checked against the plant by preflight). */
static int add_initial(config_t *c, const char *section, const char *v, int line, char *why,
                       size_t wl)
{
    if (!section[0] || strlen(section) >= sizeof c->initial[0].section) {
        td_why(why, wl, "%s%.60s: expected a section name of 1 to %zu characters",
               CONFIG_INITIAL_PREFIX, section, sizeof c->initial[0].section - 1);
        return TD_EINVAL;
    }
    for (int i = 0; i < c->n_initial; i++)
        if (!strcmp(c->initial[i].section, section)) {
            td_why(why, wl, "%s%s given twice (first at line %d)", CONFIG_INITIAL_PREFIX, section,
                   c->initial[i].line);
            return TD_EPARSE;
        }
    if (c->n_initial == CONFIG_INITIAL_MAX) {
        td_why(why, wl, "%s%s: at most %d entries", CONFIG_INITIAL_PREFIX, section,
               CONFIG_INITIAL_MAX);
        return TD_EINVAL;
    }
    double d;
    if (!num_decimal(v, &d) || !(d >= 0) || !isfinite(d)) {
        td_why(why, wl, "%s%s: expected a damage >= 0 (a number), got '%.40s'",
               CONFIG_INITIAL_PREFIX, section, v);
        return TD_EINVAL;
    }
    config_initial_t *e = &c->initial[c->n_initial++];
    snprintf(e->section, sizeof e->section, "%s", section);
    e->damage = d;
    e->line = line;
    return 0;
}

/* An alarm.<id> = spec entry: given once, and checked with the entries so far. */
static int add_alarm(config_t *c, const char *id, const char *spec, int line, char *why,
                     size_t wl)
{
    for (int i = 0; i < c->n_alarms; i++)
        if (!strcmp(c->alarms[i].id, id)) {
            td_why(why, wl, "%s%s given twice (first at line %d)", CONFIG_ALARM_PREFIX, id,
                   c->alarms[i].line);
            return TD_EPARSE;
        }
    if (c->n_alarms == CONFIG_ALARMS_MAX) {
        td_why(why, wl, "%s%.40s: at most %d alarm entries", CONFIG_ALARM_PREFIX, id,
               CONFIG_ALARMS_MAX);
        return TD_EINVAL;
    }
    config_alarm_t *e = &c->alarms[c->n_alarms];
    if (strlen(id) >= sizeof e->id || strlen(spec) >= sizeof e->spec) {
        td_why(why, wl, "%s%.40s: id or definition too long", CONFIG_ALARM_PREFIX, id);
        return TD_EINVAL;
    }
    snprintf(e->id, sizeof e->id, "%s", id);
    snprintf(e->spec, sizeof e->spec, "%s", spec);
    e->line = line;
    c->n_alarms++;
    alarm_def_t defs[MONITOR_MAX_ALARMS];
    int n;
    int rc = config_alarm_defs(c, defs, MONITOR_MAX_ALARMS, &n, why, wl);
    if (rc)
        c->n_alarms--;
    return rc;
}

static bool is_blank(char ch)
{
    return ch == ' ' || ch == '\t';
}

/* Drops blanks at both ends of s in place. */
static char *trim(char *s)
{
    while (is_blank(*s))
        s++;
    char *e = s + strlen(s);
    while (e > s && is_blank(e[-1]))
        *--e = '\0';
    return s;
}

/* Cuts s at its comment: a '#' first on the line or after a blank. */
static void cut_comment(char *s)
{
    for (char *p = s; *p; p++)
        if (*p == '#' && (p == s || is_blank(p[-1]))) {
            *p = '\0';
            return;
        }
}

int config_parse(config_t *c, const char *text, size_t len, const char *name, char *why,
                 size_t why_len)
{
    config_t next = *c;
    int first_line[N_KEYS] = {0};
    char line[CONFIG_LINE_MAX + 1], msg[CFG_STR + 128];
    int lineno = 0;
    size_t pos = 0;
    while (pos < len) {
        const char *s = text + pos;
        const char *nl = memchr(s, '\n', len - pos);
        size_t ll = nl ? (size_t)(nl - s) : len - pos;
        pos += ll + (nl ? 1 : 0);
        lineno++;
        if (ll > 0 && s[ll - 1] == '\r')
            ll--;
        if (ll > CONFIG_LINE_MAX) {
            td_why(why, why_len, "%s:%d: line longer than %d characters", name, lineno,
                   CONFIG_LINE_MAX);
            return TD_EPARSE;
        }
        if (memchr(s, '\0', ll)) {
            td_why(why, why_len, "%s:%d: NUL byte", name, lineno);
            return TD_EPARSE;
        }
        memcpy(line, s, ll);
        line[ll] = '\0';
        cut_comment(line);
        char *l = trim(line);
        if (!*l)
            continue;
        char *eq = strchr(l, '=');
        if (!eq) {
            td_why(why, why_len, "%s:%d: expected key = value", name, lineno);
            return TD_EPARSE;
        }
        *eq = '\0';
        const char *key = trim(l), *value = trim(eq + 1);
        if (!*key) {
            td_why(why, why_len, "%s:%d: expected key = value, got no key", name, lineno);
            return TD_EPARSE;
        }
        if (!strncmp(key, CHANMAP_KEY_PREFIX, strlen(CHANMAP_KEY_PREFIX))) {
            int rc = add_channel(&next, key + strlen(CHANMAP_KEY_PREFIX), value, lineno, msg,
                                 sizeof msg);
            if (rc) {
                td_why(why, why_len, "%s:%d: %s", name, lineno, msg);
                return rc;
            }
            continue;
        }
        if (!strncmp(key, CONFIG_INITIAL_PREFIX, strlen(CONFIG_INITIAL_PREFIX))) {
            int rc = add_initial(&next, key + strlen(CONFIG_INITIAL_PREFIX), value, lineno, msg,
                                 sizeof msg);
            if (rc) {
                td_why(why, why_len, "%s:%d: %s", name, lineno, msg);
                return rc;
            }
            continue;
        }
        if (!strncmp(key, CONFIG_ALARM_PREFIX, strlen(CONFIG_ALARM_PREFIX))) {
            int rc = add_alarm(&next, key + strlen(CONFIG_ALARM_PREFIX), value, lineno, msg,
                               sizeof msg);
            if (rc) {
                td_why(why, why_len, "%s:%d: %s", name, lineno, msg);
                return rc;
            }
            continue;
        }
        const struct key *k = key_named(key);
        if (!k) {
            td_why(why, why_len, "%s:%d: unknown key '%.64s'", name, lineno, key);
            return TD_EPARSE;
        }
        size_t i = (size_t)(k - keys);
        if (first_line[i]) {
            td_why(why, why_len, "%s:%d: key '%s' given twice (first at line %d)", name, lineno,
                   k->name, first_line[i]);
            return TD_EPARSE;
        }
        first_line[i] = lineno;
        int rc = set(&next, k, value, msg, sizeof msg);
        if (rc) {
            td_why(why, why_len, "%s:%d: %s", name, lineno, msg);
            return rc;
        }
    }
    *c = next;
    return 0;
}

int config_load(config_t *c, const char *path, char *why, size_t why_len)
{
    /* O_NONBLOCK: opening a FIFO must not wait for a writer; fstat refuses it */
    int fd = open(path, O_RDONLY | O_CLOEXEC | O_NOCTTY | O_NONBLOCK);
    if (fd < 0) {
        td_why(why, why_len, "%s: cannot read: %s", path, strerror(errno));
        return TD_EIO;
    }
    int rc = 0;
    buf_t text;
    buf_init(&text, CONFIG_FILE_MAX);
    struct stat st;
    if (fstat(fd, &st)) {
        td_why(why, why_len, "%s: cannot read: %s", path, strerror(errno));
        rc = TD_EIO;
        goto out_close;
    }
    if (!S_ISREG(st.st_mode)) {
        td_why(why, why_len, "%s: %s", path,
               S_ISDIR(st.st_mode) ? "is a directory, expected a configuration file"
                                   : "not a regular file");
        rc = TD_EIO;
        goto out_close;
    }
    /* bounded whatever st_size says (files in /proc report 0, a file may grow) */
    char chunk[4096];
    for (;;) {
        ssize_t r = read(fd, chunk, sizeof chunk);
        if (r < 0 && errno == EINTR)
            continue;
        if (r < 0) {
            td_why(why, why_len, "%s: cannot read: %s", path, strerror(errno));
            rc = TD_EIO;
            goto out_free_text;
        }
        if (r == 0)
            break;
        buf_append(&text, chunk, (size_t)r);
        if ((rc = buf_error(&text)) != 0) {
            if (rc == TD_ETOOBIG)
                td_why(why, why_len, "%s: larger than %d bytes", path, CONFIG_FILE_MAX);
            else
                td_why(why, why_len, "%s: out of memory", path);
            goto out_free_text;
        }
    }
    rc = config_parse(c, buf_str(&text), text.len, path, why, why_len);
out_free_text:
    buf_reset(&text);
out_close:
    close(fd);
    return rc;
}

int config_args(config_t *c, int argc, char **argv, const char **config_path, bool *check,
                bool *help, char *why, size_t why_len)
{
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
                return TD_EINVAL;
            }
            *config_path = argv[++i];
            continue;
        }
        const struct key *k = NULL;
        for (size_t j = 0; j < N_KEYS && !k; j++)
            if (keys[j].flag && !strcmp(a, keys[j].flag))
                k = &keys[j];
        if (!k) {
            td_why(why, why_len, "unknown option '%s' (see torsiond --help)", a);
            return TD_EINVAL;
        }
        if (i + 1 >= argc) {
            td_why(why, why_len, "%s needs a value", a);
            return TD_EINVAL;
        }
        char msg[CFG_STR + 128];
        if (set(c, k, argv[++i], msg, sizeof msg)) {
            td_why(why, why_len, "%s: %s", a, msg);
            return TD_EINVAL;
        }
    }
    return 0;
}

int config_since(const char *s, double *out, char *why, size_t why_len)
{
    /* RFC 3339 only ("2026-01-01T00:00:00Z"): the API's parser, without its other forms */
    bool form = strlen(s) >= 20 && s[4] == '-' && s[7] == '-';
    for (int i = 0; form && i < 4; i++)
        form = s[i] >= '0' && s[i] <= '9';
    char w[200] = "";
    if (!form || query_parse_time("fatigue_since", s, 0, out, w, sizeof w)) {
        td_why(why, why_len,
               "fatigue_since: expected an RFC 3339 time such as 2026-01-01T00:00:00Z, got "
               "'%.40s'%s%.200s",
               s, w[0] ? "; " : "", w);
        return TD_EINVAL;
    }
    return 0;
}

int config_check(const config_t *c, char *why, size_t why_len)
{
    char w2[320];
    if (c->port < 0 || c->port > 65535)
        td_why(why, why_len, "port: must be in [0, 65535], got %d", c->port);
    else if (!(c->speed >= 0.01 && c->speed <= 1000))
        td_why(why, why_len, "speed: must be in [0.01, 1000], got %g", c->speed);
    else if (strcmp(c->model, "hybrid") && strcmp(c->model, "fem"))
        td_why(why, why_len, "model: expected hybrid or fem, got '%s'", c->model);
    else if (strcmp(c->damping, "off") && strcmp(c->damping, "constant") &&
             strcmp(c->damping, "semi-active"))
        td_why(why, why_len, "damping: expected off, constant or semi-active, got '%s'",
               c->damping);
    else if (!c->db[0])
        td_why(why, why_len, "db: required");
    else if (!(c->retention_raw_s > 0 && c->retention_1s_s > 0 && c->retention_1m_s > 0))
        td_why(why, why_len, "retention_*: must be > 0");
    else if (!(c->spin_us >= 0 && c->spin_us <= 500))
        td_why(why, why_len, "spin_us: must be in [0, 500], got %g", c->spin_us);
    else if (c->engine_cpu < -1 || c->engine_cpu > 1023)
        td_why(why, why_len,
               "engine_cpu: must be -1 (no pinning) or a CPU number in [0, 1023], got %d",
               c->engine_cpu);
    else if (c->log_level < 0 || c->log_level > 7)
        td_why(why, why_len, "log_level: must be in [0, 7], got %d", c->log_level);
    else if (c->http_timeout_s < 1 || c->http_timeout_s > 86400)
        td_why(why, why_len, "http_timeout_s: must be in [1, 86400], got %d", c->http_timeout_s);
    else if (c->http_request_timeout_s < 1 || c->http_request_timeout_s > 3600)
        td_why(why, why_len, "http_request_timeout_s: must be in [1, 3600], got %d",
               c->http_request_timeout_s);
    else if (strcmp(c->source, "simulation") && strcmp(c->source, "rig"))
        td_why(why, why_len, "source: expected simulation or rig, got '%s'", c->source);
    else if (!isnan(c->damping_min_Nspm) && !(c->damping_min_Nspm >= 0 && c->damping_min_Nspm < 1e9))
        td_why(why, why_len, "damping_min_Nspm: must be in [0, 1e9) N s/m, got %g",
               c->damping_min_Nspm);
    else if (!isnan(c->damping_max_Nspm) && !(c->damping_max_Nspm >= 0 && c->damping_max_Nspm < 1e9))
        td_why(why, why_len, "damping_max_Nspm: must be in [0, 1e9) N s/m, got %g",
               c->damping_max_Nspm);
    else if (!(c->damping_min_Nspm <= c->damping_max_Nspm) && !isnan(c->damping_min_Nspm) &&
             !isnan(c->damping_max_Nspm))
        td_why(why, why_len, "damping_min_Nspm: %g is above damping_max_Nspm %g",
               c->damping_min_Nspm, c->damping_max_Nspm);
    else if (!(c->spectrum_window_s >= 1 && c->spectrum_window_s <= 3600))
        td_why(why, why_len, "spectrum_window_s: must be in [1, 3600], got %g",
               c->spectrum_window_s);
    else if (c->spectrum_segment < 256 || c->spectrum_segment > 65536 ||
             (c->spectrum_segment & (c->spectrum_segment - 1)))
        td_why(why, why_len, "spectrum_segment: must be a power of two in [256, 65536], got %d",
               c->spectrum_segment);
    else if (!(c->mode_baseline_s >= 0 && c->mode_baseline_s <= 86400))
        td_why(why, why_len,
               "mode_baseline_s: must be in [0, 86400] s (0: learned on request only), got %g",
               c->mode_baseline_s);
    else if (!(c->cm_store_s >= 1 && c->cm_store_s <= 3600))
        td_why(why, why_len, "cm_store_s: must be in [1, 3600], got %g", c->cm_store_s);
    else if (!(c->retention_cm_s > 0))
        td_why(why, why_len, "retention_cm_s: must be > 0, got %g", c->retention_cm_s);
    else if (c->fatigue_since[0] && config_since(c->fatigue_since, &(double){0}, w2, sizeof w2))
        td_why(why, why_len, "%s", w2);
    else if (!(c->rig_max_age_s >= 0.002 && c->rig_max_age_s <= 60))
        td_why(why, why_len, "rig_max_age_s: must be in [0.002, 60], got %g", c->rig_max_age_s);
    else if (!(c->ingest_max_future_s >= 0 && c->ingest_max_future_s <= 86400))
        td_why(why, why_len, "ingest_max_future_s: must be in [0, 86400], got %g",
               c->ingest_max_future_s);
    else if (c->ingest_max_body_mb < 1 || c->ingest_max_body_mb > 1024)
        td_why(why, why_len, "ingest_max_body_mb: must be in [1, 1024], got %d",
               c->ingest_max_body_mb);
    else if (c->udp_listen[0] && config_host_port(c->udp_listen, NULL, 0, NULL) < 0)
        td_why(why, why_len, "udp_listen: expected ADDR:PORT (PORT 0..65535), got '%s'",
               c->udp_listen);
    else if (c->command_udp[0] && config_host_port(c->command_udp, NULL, 0, NULL) < 0)
        td_why(why, why_len, "command_udp: expected HOST:PORT (PORT 1..65535), got '%s'",
               c->command_udp);
    else if (c->command_udp[0] && !strcmp(c->source, "simulation"))
        td_why(why, why_len, "command_udp: only with source = rig (the simulation's actuators "
                             "are simulated)");
    else if (mqtt_format_parse(c->mqtt_ingest_format, &(mqtt_format_t){0}))
        td_why(why, why_len, "mqtt_ingest_format: expected auto, lp or json, got '%s'",
               c->mqtt_ingest_format);
    else if (strcmp(c->mqtt_command_format, "lp") && strcmp(c->mqtt_command_format, "json"))
        td_why(why, why_len, "mqtt_command_format: expected lp or json, got '%s'",
               c->mqtt_command_format);
    else if (c->mqtt_ingest_topic[0] && !strcmp(c->source, "simulation"))
        td_why(why, why_len, "mqtt_ingest_topic: only with source = rig (the simulation takes "
                             "no measurements); mqtt_command_topic and mqtt_status_topic work "
                             "in both");
    else
        return 0;
    return TD_EINVAL;
}

int config_host_port(const char *s, char *host, size_t host_len, int *port)
{
    const char *colon = strrchr(s, ':');
    if (!colon || colon == s)
        return TD_EINVAL;
    const char *h = s, *he = colon;
    if (*h == '[') { /* [v6]:port */
        if (he[-1] != ']')
            return TD_EINVAL;
        h++;
        he--;
    }
    int p;
    if ((size_t)(he - h) == 0 || parse_whole(colon + 1, &p) || p < 0 || p > 65535 ||
        colon[1] == '-')
        return TD_EINVAL;
    if (host) {
        if ((size_t)(he - h) >= host_len)
            return TD_EINVAL;
        memcpy(host, h, (size_t)(he - h));
        host[he - h] = '\0';
    }
    if (port)
        *port = p;
    return 0;
}
