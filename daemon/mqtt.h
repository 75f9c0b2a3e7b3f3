/* The MQTT client of rig mode (libmosquitto): subscribes to the rig's ingest
 * topic and hands each payload to the daemon, publishes the damping command
 * (QoS 1) and a status summary (retained). One thread of its own owns the
 * libmosquitto handle and is the only one that calls libmosquitto; other
 * threads hand it commands and status through one-deep slots that never
 * wait. A broker that is down, refuses us or goes away is a reported state
 * (mqtt_stats), retried with a doubling backoff: never a crash, a block, or
 * memory that grows (docs/rig.md, "MQTT"). */
#ifndef TORSION_MQTT_H
#define TORSION_MQTT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

typedef struct mqtt mqtt_t;

#define MQTT_STATUS_MAX      65536 /* bytes of a status document */
#define MQTT_INFLIGHT_MAX    1000  /* upper bound of mqtt_config_t.max_inflight */
#define MQTT_CREDENTIALS_MAX 4096  /* bytes of a credentials file */

/* Payload formats. AUTO (ingest only): JSON when the message's topic ends in
 * the level "json" (rig/r1/json), line protocol otherwise. */
typedef enum { MQTT_FORMAT_AUTO = 0, MQTT_FORMAT_LP = 1, MQTT_FORMAT_JSON = 2 } mqtt_format_t;

/* "auto", "lp", "json"; and back (0, or TD_EINVAL for another name). */
const char *mqtt_format_name(mqtt_format_t f);
int mqtt_format_parse(const char *name, mqtt_format_t *f);

typedef struct {
    const char *host;             /* broker: a host name or an address */
    int port;                     /* TCP port, 1..65535 */
    const char *client_id;        /* MQTT client id, 1..128 printable ASCII bytes; NULL or "": the
                                   * broker assigns one (two daemons must not share an id: the broker
                                   * would disconnect each in turn) */
    const char *credentials_file; /* one line "USERNAME:PASSWORD" (the password may hold ':';
                                   * '#' comment lines and blank lines allowed), a regular file
                                   * of mode 0600 or 0400 owned by this user or root, read once
                                   * by mqtt_start; NULL: anonymous */
    int keepalive_s;              /* MQTT keepalive, 5..65535 s: a silent broker is given up
                                   * after 1.5 times this */
    double connect_timeout_s;     /* an attempt without CONNACK within this is given up, (0, 600] */

    const char *ingest_topic;    /* subscription (wildcards + and # allowed); NULL: none */
    int ingest_qos;              /* 0 or 1 */
    mqtt_format_t ingest_format; /* AUTO, LP or JSON */

    const char *command_topic;    /* where commands go (QoS 1, not retained); NULL: none */
    mqtt_format_t command_format; /* LP or JSON */
    int max_inflight; /* commands sent and not yet acknowledged by the broker, 1..MQTT_INFLIGHT_MAX
                       */

    const char *status_topic; /* where the status summary goes (retained); NULL: none */
    int status_qos;           /* 0 or 1 */

    double backoff_min_s; /* first wait after a failed or lost connection, [0.01, 3600] s */
    double backoff_max_s; /* the wait doubles up to this, [backoff_min_s, 3600] s */

    /* TLS: on when tls_ca_file is set. The broker's certificate must chain to
     * this CA (PEM) and name host (hostname verification is always on); a
     * client certificate (PEM, with its unencrypted key: mode 0600/0400 as the
     * credentials file) is optional, both or neither. */
    const char *tls_ca_file;
    const char *tls_cert_file;
    const char *tls_key_file;
} mqtt_config_t;

/* Fills *c with the defaults: host 127.0.0.1, port 1883, broker-assigned id,
 * anonymous, keepalive 30 s, connect timeout 10 s, no topics, ingest QoS 0
 * with format AUTO, commands in LP with 16 in flight, status QoS 0, backoff
 * 0.5 s doubling to 30 s, no TLS. */
void mqtt_config_default(mqtt_config_t *c);

/* Called on the client's own thread for each message on the ingest topic:
 * payload (len bytes, not NUL-terminated, borrowed for the call) of topic,
 * in format (LP or JSON, AUTO resolved). Returns 0 when it took the payload,
 * or a negative td_err code with why (NUL-terminated, at most why_len bytes)
 * when it refused it: refusals are counted and logged (rate-limited), and the
 * message is not redelivered (a QoS 1 message is acknowledged either way).
 * It must not call mqtt_stop; it may call the other functions. Its time is
 * the client's: a slow handler delays keepalives and commands. */
typedef int (*mqtt_ingest_fn)(void *ctx, const char *topic, const char *payload, size_t len,
                              mqtt_format_t format, char *why, size_t why_len);

typedef struct {
    mqtt_ingest_fn ingest; /* required when ingest_topic is set */
    void *ctx;             /* passed to ingest, borrowed until mqtt_stop returns */
} mqtt_handlers_t;

/* Checks c, reads the credentials file and starts the client's thread,
 * which connects in the background: a broker that is down is not an error
 * here (mqtt_stats says connecting or disconnected). The strings of c are
 * copied; h is copied (its ctx borrowed). Returns NULL with why naming the
 * field ("mqtt_port: 70000 is out of [1, 65535]", "mqtt_credentials_file:
 * /etc/torsiond/mqtt: permissions 0640 are too open (...); run: chmod 600
 * ...") or when out of memory or threads. */
mqtt_t *mqtt_start(const mqtt_config_t *c, const mqtt_handlers_t *h, char *why, size_t why_len);

/* What mqtt_start would refuse of c, without connecting or starting a
 * thread (a start's preflight and --check-config): the fields, the TLS files
 * and the credentials file (opened, its mode and owner checked, read and
 * parsed, the secret wiped at once). ingest: whether mqtt_start will be given
 * an ingest handler. Returns 0, or TD_EINVAL (or TD_ENOMEM) with why naming
 * the key as mqtt_start does. */
int mqtt_check(const mqtt_config_t *c, bool ingest, char *why, size_t why_len);

/* One damping command (RIG_DESIGN.md's command datagram). */
typedef struct {
    double damping_Nspm; /* per-actuator damping command, N s/m */
    bool fallback;       /* the controller fell back to its safe constant damping */
    double sample_t;     /* Unix s of the newest housing sample the controller used; NaN:
                          * none yet (left out of line protocol, null in JSON) */
    double ctl_t;        /* the controller's time of this command, s; NaN: none, as sample_t */
    int64_t t_ns;        /* Unix ns of the command; 0: now (the time of the call) */
} mqtt_command_t;

/* Hands a command to the client for the command topic (QoS 1). Never waits
 * and allocates nothing: the command goes into a one-deep slot, replacing a
 * command not yet sent (counted in cmds_dropped), and the client sends it as
 * soon as it is connected with fewer than max_inflight commands unacknowledged.
 * So a broker that is down keeps exactly one command waiting, the newest,
 * sent first on reconnect. Any thread but the engine's (the call takes a
 * mutex for a copy and writes a byte to a pipe). Payload, line protocol:
 *   torsion_command damping_Nspm=1125,fallback=0i,sample_t=1734000000.001,ctl_t=12.5
 * 1734000000002000000 or JSON: {"t":1734000000.002,"t_ns":1734000000002000000,"damping_Nspm":1125,
 *   "fallback":false,"sample_t":1734000000.001,"ctl_t":12.5}
 * (numbers in the fewest digits that read back to the same double). Returns 0,
 * TD_EINVAL (m or cmd NULL, damping_Nspm not finite, an infinite time) or
 * TD_ENOTSUP (no command topic). */
int mqtt_publish_command(mqtt_t *m, const mqtt_command_t *cmd);

/* Hands a status document (json, NUL-terminated, copied: at most
 * MQTT_STATUS_MAX bytes) to the client for the status topic: retained, at
 * status_qos. One-deep like commands: a document not yet sent is replaced
 * (status_dropped). Not for the engine thread (it allocates). Returns 0,
 * TD_EINVAL (NULL), TD_ETOOBIG, TD_ENOTSUP (no status topic), TD_ENOMEM. */
int mqtt_publish_status(mqtt_t *m, const char *json);

typedef enum { MQTT_CONNECTING = 0, MQTT_CONNECTED = 1, MQTT_DISCONNECTED = 2 } mqtt_state_t;

/* "connecting", "connected", "disconnected". */
const char *mqtt_state_name(mqtt_state_t s);

typedef struct {
    mqtt_state_t state;           /* connecting: an attempt is under way (TCP, TLS, waiting for the
                                   * broker's CONNACK); connected: the broker accepted us;
                                   * disconnected: waiting retry_in_s before the next attempt after
                                   * a failed attempt or a lost connection (last_error says why) */
    double since;                 /* Unix s when the state was entered */
    double down_since;            /* Unix s since when the client has not been connected (lost, or
                                   * the start); 0 while connected */
    double retry_in_s;            /* disconnected: s until the next attempt; else 0 */
    bool subscribed;              /* the broker granted the ingest subscription (connected only) */
    char last_error[256];         /* the last failure ("connect to 127.0.0.1:1883: Connection
                                   * refused", "the broker refused us: not authorised", "connection
                                   * lost"); "" when nothing failed since start */
    double last_error_t;          /* Unix s of last_error; 0 if none */
    unsigned long attempts;       /* connection attempts */
    unsigned long connects;       /* attempts the broker accepted */
    unsigned long reconnects;     /* of those, the ones after the first (connects - 1, or 0) */
    unsigned long disconnects;    /* accepted connections lost (not by mqtt_stop) */
    unsigned long msgs_in;        /* ingest messages handed to the handler */
    unsigned long msgs_refused;   /* of those, the ones it refused */
    unsigned long cmds_out;       /* commands the broker acknowledged (PUBACK) */
    unsigned long cmds_dropped;   /* commands replaced before they were sent, or sent and lost
                                   * unacknowledged with their connection */
    unsigned cmds_inflight;       /* commands sent, not yet acknowledged */
    unsigned long status_out;     /* status documents written (QoS 0) or acknowledged (QoS 1) */
    unsigned long status_dropped; /* status documents replaced or lost */
} mqtt_stats_t;

/* A consistent copy of the counters and state; any thread. m NULL: zeros
 * (state disconnected). */
void mqtt_stats(mqtt_t *m, mqtt_stats_t *st);

/* Disconnects cleanly when connected (MQTT DISCONNECT, at most 1 s), stops
 * and joins the thread, wipes the credentials and frees. Returns promptly
 * with the broker down. NULL accepted. Not from the ingest handler. */
void mqtt_stop(mqtt_t *m);

#endif
