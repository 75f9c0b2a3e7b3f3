/* torsiond configuration: a file of "key = value" lines, overridden by
 * command-line flags. The syntax (comments, duplicates, numbers) and every
 * key are documented in docs/operations.md; the example is
 * systemd/torsiond.conf. Pure: no I/O but config_load's read of the file. */
#ifndef TORSION_CONFIG_H
#define TORSION_CONFIG_H

#include <stdbool.h>
#include <stddef.h>

#include "monitor/alarm.h"

#define CFG_STR         256
#define SPIN_US_DEFAULT 100.0
#define CONFIG_LINE_MAX 1023          /* characters of a line, without its newline */
#define CONFIG_FILE_MAX (1024 * 1024) /* bytes of a configuration file */
#define CONFIG_CHANNELS_MAX 128        /* channel.<rig name> entries */
#define CONFIG_ALARMS_MAX   32         /* alarm.<id> entries */
#define CONFIG_ALARM_PREFIX "alarm."
#define CONFIG_INITIAL_MAX  16 /* fatigue_initial.<section> entries */
#define CONFIG_INITIAL_PREFIX "fatigue_initial."

/* One fatigue_initial.<section> = damage entry: the damage a shaft section
 * consumed before the database's records (docs/fatigue.md). */
typedef struct {
    char section[48];
    double damage; /* >= 0, finite */
    int line;      /* where the file gave it */
} config_initial_t;

/* One channel-map entry: key channel.<rig> = spec (ingest/chanmap.h). */
typedef struct {
    char rig[64];   /* the rig's channel name */
    char spec[192]; /* "<our channel> [scale=] [offset=] [min=] [max=]" or "ignore" */
    int line;       /* where the file gave it (0: a flag) */
} config_channel_t;

/* One alarm entry: key alarm.<id> = definition (monitor/alarm.h's
 * alarm_def_parse) or "off" (drops the default of that id). */
typedef struct {
    char id[32];
    char spec[224];
    int line; /* where the file gave it */
} config_alarm_t;

typedef struct {
    char bind[64];            /* 127.0.0.1 */
    int port;                 /* 8080; 0 = any free port */
    char db[CFG_STR];         /* ./var/torsiond.db */
    char token_file[CFG_STR]; /* "" = writes refused */
    char plant[CFG_STR];      /* "" = the built-in reference drive */
    char static_dir[CFG_STR]; /* dashboard files; "" = none */
    double speed;             /* speed factor (1 = real time) */
    char model[16];           /* hybrid | fem */
    char damping[16];         /* initial damping mode: off | constant | semi-active */
    double damping_Nspm;      /* initial constant damping, N s/m */
    double damping_min_Nspm, damping_max_Nspm; /* the site's limits on the damping setpoints
                                                * inside the plant's c_min..c_max, N s/m;
                                                * NaN: the plant's (engine_set_site_limits) */
    double epsilon;           /* initial semi-active epsilon */
    bool protect_reads;
    double retention_raw_s, retention_1s_s, retention_1m_s; /* s */
    int log_level;                                          /* syslog priority number, 6 = info */
    double spin_us; /* engine wakes this early and spins to the deadline, us */
    int engine_cpu; /* pin the engine thread to this CPU; -1 = no pinning */
    int http_timeout_s;         /* idle limit of a connection (and of a stalled stream), s */
    int http_request_timeout_s; /* a request's headers and body must arrive within, s */
    /* rig mode (docs/rig.md) */
    char source[16];          /* simulation | rig */
    int n_channels;           /* channel map entries */
    config_channel_t channels[CONFIG_CHANNELS_MAX];
    double rig_max_age_s;     /* older measurements make the controller fall back, s */
    char ingest_measurement[64]; /* line protocol: only this measurement ("" = every one) */
    double ingest_max_future_s;  /* refuse sample times further ahead of the clock, s */
    int ingest_max_body_mb;      /* a POST /api/v1/ingest body may have this many MiB */
    char udp_listen[80];  /* "ADDR:PORT" for line-protocol datagrams in; "" = off */
    char command_udp[80]; /* "HOST:PORT" the command goes to, a datagram a period; "" = off */
    /* MQTT (daemon/mqtt.h, docs/rig.md "MQTT"): on when one of the three topics is set;
     * the defaults are mqtt_config_default's, "" = none */
    char mqtt_host[254];
    int mqtt_port;
    char mqtt_client_id[129];
    char mqtt_credentials_file[CFG_STR];
    int mqtt_keepalive_s;
    double mqtt_connect_timeout_s; /* s */
    char mqtt_ingest_topic[CFG_STR];
    int mqtt_ingest_qos;
    char mqtt_ingest_format[8]; /* auto | lp | json */
    char mqtt_command_topic[CFG_STR];
    char mqtt_command_format[8]; /* lp | json */
    int mqtt_max_inflight;
    char mqtt_status_topic[CFG_STR];
    int mqtt_status_qos;
    double mqtt_backoff_min_s, mqtt_backoff_max_s; /* s */
    char mqtt_tls_ca_file[CFG_STR], mqtt_tls_cert_file[CFG_STR], mqtt_tls_key_file[CFG_STR];
    /* condition monitoring (monitor/cm.h, docs/operations.md) */
    bool condition_monitoring; /* fatigue, spectra, tracked modes (true) */
    double spectrum_window_s;  /* the densities' moving window, s (60) */
    int spectrum_segment;      /* Welch segment, samples (4096) */
    double mode_baseline_s;    /* the tracked modes' baseline learned over this, s (600; 0: on
                                  request only) */
    double cm_store_s;         /* the figures stored every this much frame time, s (10) */
    double retention_cm_s;     /* their rows kept this long, s (2 years) */
    char fatigue_since[40];    /* damage counted from this RFC 3339 time ("": the records' start) */
    int n_initial;             /* fatigue_initial.<section> entries */
    config_initial_t initial[CONFIG_INITIAL_MAX];
    int n_alarms;         /* alarm.<id> entries, over the defaults (docs/operations.md, "Alarms") */
    config_alarm_t alarms[CONFIG_ALARMS_MAX];
} config_t;

void config_default(config_t *c);

/* Parses a configuration file's text (len bytes, need not be
 * NUL-terminated) over *c: keys not given keep their values. name is the
 * file's name for messages. Syntax, one setting a line:
 *   key = value      blanks around key and value are dropped
 *   # comment        a line whose first non-blank character is '#'
 *   key = value # c  a '#' after a blank (space or tab) starts a comment;
 *                    a '#' inside a value ("a#b") is part of it
 * A key may be given once per file. Whole numbers are decimal digits with an
 * optional '-' ("0x50", "80x", "1e2" are refused); other numbers are decimal
 * ("1125", "3.947", "1e-3"; no hex, inf or nan); booleans are true or false.
 * Lines hold at most CONFIG_LINE_MAX characters and no NUL byte; "\r\n" line
 * ends are accepted. Returns 0, or TD_EPARSE (syntax, unknown or repeated
 * key) / TD_EINVAL / TD_ERANGE (bad value) with "NAME:LINE: reason" in why, e.g.
 * "torsiond.conf:4: key 'port' given twice (first at line 3)"; *c is then
 * unchanged. */
int config_parse(config_t *c, const char *text, size_t len, const char *name, char *why,
                 size_t why_len);

/* Reads a configuration file (a regular file of at most CONFIG_FILE_MAX
 * bytes: a directory, a device or a FIFO is refused without reading it) and
 * parses it with config_parse. Returns 0, TD_EIO ("PATH: cannot read: ...",
 * "PATH: is a directory", "PATH: not a regular file"), TD_ETOOBIG, or
 * config_parse's codes, with why. */
int config_load(config_t *c, const char *path, char *why, size_t why_len);

/* Applies command-line flags (argv[1..argc)); a flag given twice keeps its
 * last value. Sets *config_path when --config is given (to be loaded first
 * by the caller; it points into argv), *check for --check-config, *help for
 * --help. Returns 0 or TD_EINVAL with why ("--port: port: expected ..."). */
int config_args(config_t *c, int argc, char **argv, const char **config_path, bool *check,
                bool *help, char *why, size_t why_len);

/* Checks ranges and combinations; 0 or TD_EINVAL with why naming the key
 * ("spin_us: must be in [0, 500], got 900"). */
int config_check(const config_t *c, char *why, size_t why_len);

/* fatigue_since's value s (RFC 3339: "2026-01-01T00:00:00Z", an offset or a
 * fraction allowed; 1970..2200) into *out, Unix s. 0, or TD_EINVAL with why
 * naming the key and the value. */
int config_since(const char *s, double *out, char *why, size_t why_len);

/* Whether MQTT is on: one of mqtt_ingest_topic, mqtt_command_topic and
 * mqtt_status_topic is set. */
bool config_mqtt_on(const config_t *c);

/* The name of the housing's angular velocity, a channel the controller
 * needs that frames do not store (rig mode; the simulation computes it). */
#define CONFIG_RATE_CHANNEL "housing_rate_rads"

/* Builds the channel map of rig mode: our frame channels and
 * CONFIG_RATE_CHANNEL, identity entries for them, and c's channel.<rig>
 * entries. 0 with *out (the caller destroys it), or a negative code with why
 * naming the entry. */
struct chanmap;
int config_channel_map(const config_t *c, struct chanmap **out, char *why, size_t why_len);

/* Splits "HOST:PORT" or "[V6]:PORT" (PORT in 0..65535, decimal); host and
 * port may be NULL. 0 or TD_EINVAL. */
int config_host_port(const char *s, char *host, size_t host_len, int *port);

/* The name of the i-th key of the table every file and flag goes through
 * (i from 0), NULL past the last; for torsiond --list-config-keys, which
 * the manual's test compares with torsiond.conf(5). Entries of the
 * channel map are keys CHANMAP_KEY_PREFIX + rig name, not in the table. */
const char *config_key_name(size_t i);

/* Names of the keys whose values differ between a and b, in the table's
 * order (then "fatigue_initial.<section>" when those entries differ), into
 * names[max]; returns how many differ (may exceed max). For a reload: what
 * changed in the file, and so what a restart would apply. */
size_t config_diff(const config_t *a, const config_t *b, const char **names, size_t max);
/* The alarm definitions in force: monitor_default_alarms, each replaced by
 * an alarm.<id> entry of its id or dropped by alarm.<id> = off, then the
 * entries of new ids in file order. Fills out[max] (max >=
 * MONITOR_MAX_ALARMS) and *n; 0, or TD_EINVAL with why naming the key
 * ("alarm.x: threshold: expected a number, got 'y'", "alarm.x = off: no
 * default alarm x", "alarm.x: more than 32 alarms"). */
int config_alarm_defs(const config_t *c, alarm_def_t *out, int max, int *n, char *why,
                      size_t why_len);

/* The flags, for --help. */
extern const char config_usage[];

#endif
