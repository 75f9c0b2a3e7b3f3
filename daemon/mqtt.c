/* The MQTT client (daemon/mqtt.h): one thread owns a libmosquitto handle per
 * connection attempt and runs its I/O from a poll loop of ours (the socket
 * and a wake pipe), so that publishers never touch libmosquitto and stop is
 * immediate; commands and status wait in one-deep slots. */
#include "daemon/mqtt.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <mosquitto.h>
#include <netdb.h>
#include <poll.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "common/buf.h"
#include "common/err.h"
#include "common/log.h"
#include "common/thread.h"

#define MOD               "mqtt"
#define STOP_DISCONNECT_S 1.0 /* mqtt_stop waits at most this for DISCONNECT to be written */
#define ERR_MAX           256

typedef struct {
    int mid; /* message id of a command sent and not acknowledged */
    bool used;
} inflight_t;

struct mqtt {
    /* configuration: written by mqtt_start, read-only afterwards */
    char *host, *client_id, *ingest_topic, *command_topic, *status_topic;
    char *tls_ca, *tls_cert, *tls_key;
    char *username, *password; /* wiped at stop */
    int port, keepalive_s, ingest_qos, status_qos, max_inflight;
    double connect_timeout_s, backoff_min_s, backoff_max_s;
    mqtt_format_t ingest_format, command_format;
    mqtt_handlers_t h;
    char endpoint[300]; /* "host:port" for messages */

    pthread_t thread;
    int wake_r, wake_w; /* a publisher filling an empty slot, or stop, writes a byte */

    /* shared: under mu */
    pthread_mutex_t mu;
    bool stopping;
    bool cmd_full;
    mqtt_command_t cmd;
    char *status; /* the status document waiting, or NULL */
    mqtt_stats_t st;
    double retry_at; /* monotonic s of the next attempt while disconnected; 0 otherwise */

    /* the client's thread only */
    bool up;                 /* the broker accepted the current connection */
    bool up_seen;            /* up handled by the loop (subscription made, state set) */
    char refusal[ERR_MAX];   /* why the broker refused the current attempt, "" if it did not */
    char lib_error[ERR_MAX]; /* libmosquitto's last error log line of the attempt (TLS) */
    int sub_mid;
    inflight_t *inflight; /* max_inflight entries */
    unsigned n_inflight;
    bool status_inflight;
    int status_mid;
    buf_t out; /* payload being built */
};

static double mono_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static double wall_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void wipe(void *p, size_t n)
{
    volatile unsigned char *q = p;
    while (n--)
        *q++ = 0;
}

static void free_secret(char *s)
{
    if (s) {
        wipe(s, strlen(s));
        free(s);
    }
}

const char *mqtt_format_name(mqtt_format_t f)
{
    switch (f) {
    case MQTT_FORMAT_AUTO:
        return "auto";
    case MQTT_FORMAT_LP:
        return "lp";
    case MQTT_FORMAT_JSON:
        return "json";
    }
    return "?";
}

int mqtt_format_parse(const char *name, mqtt_format_t *f)
{
    static const mqtt_format_t all[] = {MQTT_FORMAT_AUTO, MQTT_FORMAT_LP, MQTT_FORMAT_JSON};
    for (size_t i = 0; name && i < sizeof all / sizeof all[0]; i++)
        if (strcmp(name, mqtt_format_name(all[i])) == 0) {
            *f = all[i];
            return 0;
        }
    return TD_EINVAL;
}

const char *mqtt_state_name(mqtt_state_t s)
{
    switch (s) {
    case MQTT_CONNECTING:
        return "connecting";
    case MQTT_CONNECTED:
        return "connected";
    case MQTT_DISCONNECTED:
        return "disconnected";
    }
    return "?";
}

void mqtt_config_default(mqtt_config_t *c)
{
    memset(c, 0, sizeof *c);
    c->host = "127.0.0.1";
    c->port = 1883;
    c->keepalive_s = 30;
    c->connect_timeout_s = 10;
    c->ingest_qos = 0;
    c->ingest_format = MQTT_FORMAT_AUTO;
    c->command_format = MQTT_FORMAT_LP;
    c->max_inflight = 16;
    c->status_qos = 0;
    c->backoff_min_s = 0.5;
    c->backoff_max_s = 30;
}

/* ---- configuration ---------------------------------------------------- */

static bool printable_ascii(const char *s)
{
    for (; *s; s++)
        if (*s <= ' ' || *s > '~')
            return false;
    return true;
}

static int check_topic(const char *key, const char *t, bool sub, char *why, size_t why_len)
{
    size_t n = strlen(t);
    if (n == 0 || n > 65535) {
        td_why(why, why_len, "%s: must be 1 to 65535 bytes", key);
        return TD_EINVAL;
    }
    if (mosquitto_validate_utf8(t, (int)n) != MOSQ_ERR_SUCCESS) {
        td_why(why, why_len, "%s: \"%s\" is not valid UTF-8 without NUL or control characters", key,
               t);
        return TD_EINVAL;
    }
    if (sub && mosquitto_sub_topic_check(t) != MOSQ_ERR_SUCCESS) {
        td_why(why, why_len,
               "%s: \"%s\" is not a valid subscription (+ and # stand alone in a level, # last)",
               key, t);
        return TD_EINVAL;
    }
    if (!sub && mosquitto_pub_topic_check(t) != MOSQ_ERR_SUCCESS) {
        td_why(why, why_len, "%s: \"%s\" is not a valid topic to publish to (no + or #)", key, t);
        return TD_EINVAL;
    }
    return 0;
}

/* Opens a secret file and checks it as auth_load checks the token file:
 * regular, mode 0600 or 0400, owned by us or root. Returns the fd or -1. */
static int open_secret(const char *key, const char *path, char *why, size_t why_len)
{
    /* O_NONBLOCK: opening a FIFO must not wait for a writer; fstat refuses it */
    int fd = open(path, O_RDONLY | O_CLOEXEC | O_NOCTTY | O_NONBLOCK);
    if (fd < 0) {
        td_why(why, why_len, "%s: %s: %s", key, path, strerror(errno));
        return -1;
    }
    struct stat st;
    if (fstat(fd, &st) != 0) {
        td_why(why, why_len, "%s: %s: %s", key, path, strerror(errno));
        goto out_close;
    }
    if (!S_ISREG(st.st_mode)) {
        td_why(why, why_len, "%s: %s: not a regular file", key, path);
        goto out_close;
    }
    if (st.st_mode & 077) {
        td_why(why, why_len,
               "%s: %s: permissions %04o are too open (group or others may read or change it); "
               "run: chmod 600 %s",
               key, path, (unsigned)(st.st_mode & 07777), path);
        goto out_close;
    }
    if (st.st_uid != geteuid() && st.st_uid != 0) {
        td_why(why, why_len,
               "%s: %s: owned by uid %u, neither this process's user (uid %u) nor root; "
               "run: chown %u %s",
               key, path, (unsigned)st.st_uid, (unsigned)geteuid(), (unsigned)geteuid(), path);
        goto out_close;
    }
    return fd;
out_close:
    close(fd);
    return -1;
}

/* Reads "USERNAME:PASSWORD" (one line; '#' comments and blank lines
 * allowed) into m->username and m->password. */
static int read_credentials(mqtt_t *m, const char *path, char *why, size_t why_len)
{
    static const char key[] = "mqtt_credentials_file";
    int fd = open_secret(key, path, why, why_len);
    if (fd < 0)
        return TD_EINVAL;
    int rc = TD_EINVAL;
    char *text = malloc(MQTT_CREDENTIALS_MAX + 1);
    size_t n = 0;
    if (!text) {
        td_why(why, why_len, "%s: out of memory", key);
        rc = TD_ENOMEM;
        goto out_close;
    }
    while (n < MQTT_CREDENTIALS_MAX + 1) {
        ssize_t r = read(fd, text + n, MQTT_CREDENTIALS_MAX + 1 - n);
        if (r < 0 && errno == EINTR)
            continue;
        if (r < 0) {
            td_why(why, why_len, "%s: %s: %s", key, path, strerror(errno));
            goto out_free;
        }
        if (r == 0)
            break;
        n += (size_t)r;
    }
    if (n > MQTT_CREDENTIALS_MAX) {
        td_why(why, why_len, "%s: %s: larger than %d bytes", key, path, MQTT_CREDENTIALS_MAX);
        goto out_free;
    }
    text[n] = '\0';
    if (memchr(text, '\0', n)) {
        td_why(why, why_len, "%s: %s: holds a NUL byte", key, path);
        goto out_free;
    }
    const char *line = NULL;
    size_t line_len = 0;
    int lineno = 0, found_at = 0;
    for (char *p = text; *p;) {
        char *e = strchr(p, '\n');
        size_t len = e ? (size_t)(e - p) : strlen(p);
        lineno++;
        if (len > 0 && p[len - 1] == '\r')
            len--;
        size_t lead = 0;
        while (lead < len && (p[lead] == ' ' || p[lead] == '\t'))
            lead++;
        if (lead < len && p[lead] != '#') {
            if (line) {
                td_why(why, why_len,
                       "%s: %s: line %d: a second credentials line (the first at line %d); "
                       "expected one USERNAME:PASSWORD",
                       key, path, lineno, found_at);
                goto out_free;
            }
            line = p;
            line_len = len;
            found_at = lineno;
        }
        p = e ? e + 1 : p + strlen(p);
    }
    const char *colon = line ? memchr(line, ':', line_len) : NULL;
    if (!line || !colon || colon == line) {
        td_why(why, why_len, "%s: %s: %s; expected one line USERNAME:PASSWORD", key, path,
               !line    ? "no credentials line"
               : !colon ? "no ':' in the credentials line"
                        : "the user name is empty");
        goto out_free;
    }
    size_t ulen = (size_t)(colon - line), plen = line_len - ulen - 1;
    if (mosquitto_validate_utf8(line, (int)ulen) != MOSQ_ERR_SUCCESS) {
        td_why(why, why_len, "%s: %s: line %d: the user name is not valid UTF-8", key, path,
               found_at);
        goto out_free;
    }
    m->username = malloc(ulen + 1);
    m->password = malloc(plen + 1);
    if (!m->username || !m->password) {
        td_why(why, why_len, "%s: out of memory", key);
        rc = TD_ENOMEM;
        goto out_free;
    }
    memcpy(m->username, line, ulen);
    m->username[ulen] = '\0';
    memcpy(m->password, colon + 1, plen);
    m->password[plen] = '\0';
    rc = 0;
out_free:
    wipe(text, n);
    free(text);
out_close:
    close(fd);
    return rc;
}

static int check_readable(const char *key, const char *path, char *why, size_t why_len)
{
    FILE *f = fopen(path, "r");
    if (!f) {
        td_why(why, why_len, "%s: %s: %s", key, path, strerror(errno));
        return TD_EINVAL;
    }
    fclose(f);
    return 0;
}

static int check_config(const mqtt_config_t *c, const mqtt_handlers_t *h, char *why, size_t why_len)
{
    if (!c->host || !c->host[0] || strlen(c->host) > 253 || !printable_ascii(c->host)) {
        td_why(why, why_len,
               "mqtt_host: must be a host name or address (1 to 253 characters "
               "without blanks)");
        return TD_EINVAL;
    }
    if (c->port < 1 || c->port > 65535) {
        td_why(why, why_len, "mqtt_port: %d is out of [1, 65535]", c->port);
        return TD_EINVAL;
    }
    if (c->client_id && c->client_id[0] &&
        (strlen(c->client_id) > 128 || !printable_ascii(c->client_id))) {
        td_why(why, why_len,
               "mqtt_client_id: must be 1 to 128 printable ASCII characters "
               "without blanks");
        return TD_EINVAL;
    }
    if (c->keepalive_s < 5 || c->keepalive_s > 65535) {
        td_why(why, why_len, "mqtt_keepalive_s: %d is out of [5, 65535]", c->keepalive_s);
        return TD_EINVAL;
    }
    if (!(c->connect_timeout_s > 0 && c->connect_timeout_s <= 600)) {
        td_why(why, why_len, "mqtt_connect_timeout_s: %g is out of (0, 600]", c->connect_timeout_s);
        return TD_EINVAL;
    }
    if (!(c->backoff_min_s >= 0.01 && c->backoff_min_s <= 3600)) {
        td_why(why, why_len, "mqtt_backoff_min_s: %g is out of [0.01, 3600]", c->backoff_min_s);
        return TD_EINVAL;
    }
    if (!(c->backoff_max_s >= c->backoff_min_s && c->backoff_max_s <= 3600)) {
        td_why(why, why_len, "mqtt_backoff_max_s: %g is out of [mqtt_backoff_min_s = %g, 3600]",
               c->backoff_max_s, c->backoff_min_s);
        return TD_EINVAL;
    }
    if (c->ingest_qos < 0 || c->ingest_qos > 1) {
        td_why(why, why_len, "mqtt_ingest_qos: %d: must be 0 or 1", c->ingest_qos);
        return TD_EINVAL;
    }
    if (c->status_qos < 0 || c->status_qos > 1) {
        td_why(why, why_len, "mqtt_status_qos: %d: must be 0 or 1", c->status_qos);
        return TD_EINVAL;
    }
    if (c->ingest_format != MQTT_FORMAT_AUTO && c->ingest_format != MQTT_FORMAT_LP &&
        c->ingest_format != MQTT_FORMAT_JSON) {
        td_why(why, why_len, "mqtt_ingest_format: must be auto, lp or json");
        return TD_EINVAL;
    }
    if (c->command_format != MQTT_FORMAT_LP && c->command_format != MQTT_FORMAT_JSON) {
        td_why(why, why_len, "mqtt_command_format: must be lp or json");
        return TD_EINVAL;
    }
    if (c->max_inflight < 1 || c->max_inflight > MQTT_INFLIGHT_MAX) {
        td_why(why, why_len, "mqtt_max_inflight: %d is out of [1, %d]", c->max_inflight,
               MQTT_INFLIGHT_MAX);
        return TD_EINVAL;
    }
    int rc;
    if (c->ingest_topic &&
        (rc = check_topic("mqtt_ingest_topic", c->ingest_topic, true, why, why_len)))
        return rc;
    if (c->command_topic &&
        (rc = check_topic("mqtt_command_topic", c->command_topic, false, why, why_len)))
        return rc;
    if (c->status_topic &&
        (rc = check_topic("mqtt_status_topic", c->status_topic, false, why, why_len)))
        return rc;
    if (c->ingest_topic && (!h || !h->ingest)) {
        td_why(why, why_len, "mqtt_ingest_topic: set, but no ingest handler was given");
        return TD_EINVAL;
    }
    bool cert = c->tls_cert_file && c->tls_cert_file[0];
    bool key = c->tls_key_file && c->tls_key_file[0];
    bool ca = c->tls_ca_file && c->tls_ca_file[0];
    if (cert != key) {
        td_why(why, why_len, "mqtt_tls_cert_file and mqtt_tls_key_file: give both or neither");
        return TD_EINVAL;
    }
    if (cert && !ca) {
        td_why(why, why_len, "mqtt_tls_cert_file: TLS needs mqtt_tls_ca_file (the broker's CA)");
        return TD_EINVAL;
    }
    if (ca && (rc = check_readable("mqtt_tls_ca_file", c->tls_ca_file, why, why_len)))
        return rc;
    if (cert && (rc = check_readable("mqtt_tls_cert_file", c->tls_cert_file, why, why_len)))
        return rc;
    if (key) {
        int fd = open_secret("mqtt_tls_key_file", c->tls_key_file, why, why_len);
        if (fd < 0)
            return TD_EINVAL;
        close(fd);
    }
    return 0;
}

/* strdup of an optional string: NULL and "" give NULL; false when out of memory */
static bool dup_opt(char **dst, const char *s)
{
    *dst = NULL;
    if (!s || !s[0])
        return true;
    return (*dst = strdup(s)) != NULL;
}

static void free_config(mqtt_t *m)
{
    free(m->host);
    free(m->client_id);
    free(m->ingest_topic);
    free(m->command_topic);
    free(m->status_topic);
    free(m->tls_ca);
    free(m->tls_cert);
    free(m->tls_key);
    free_secret(m->username);
    free_secret(m->password);
}

/* ---- state, under mu -------------------------------------------------- */

static bool is_stopping(mqtt_t *m)
{
    pthread_mutex_lock(&m->mu);
    bool s = m->stopping;
    pthread_mutex_unlock(&m->mu);
    return s;
}

static void set_state_locked(mqtt_t *m, mqtt_state_t s, double retry_in_s)
{
    m->retry_at = s == MQTT_DISCONNECTED && retry_in_s > 0 ? mono_now() + retry_in_s : 0;
    double now = wall_now();
    if (m->st.state != s)
        m->st.since = now;
    if (s == MQTT_CONNECTED)
        m->st.down_since = 0;
    else if (m->st.state == MQTT_CONNECTED)
        m->st.down_since = now;
    m->st.state = s;
    if (s != MQTT_CONNECTED)
        m->st.subscribed = false;
}

static void set_state(mqtt_t *m, mqtt_state_t s, double retry_in_s)
{
    pthread_mutex_lock(&m->mu);
    set_state_locked(m, s, retry_in_s);
    pthread_mutex_unlock(&m->mu);
}

static void set_error(mqtt_t *m, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
static void set_error(mqtt_t *m, const char *fmt, ...)
{
    char e[ERR_MAX];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(e, sizeof e, fmt, ap);
    va_end(ap);
    pthread_mutex_lock(&m->mu);
    snprintf(m->st.last_error, sizeof m->st.last_error, "%s", e);
    m->st.last_error_t = wall_now();
    pthread_mutex_unlock(&m->mu);
}

/* The text of a libmosquitto error, with errno's where it has one. */
static void mosq_error(char *out, size_t len, int rc, int err)
{
    if (rc == MOSQ_ERR_ERRNO)
        td_why(out, len, "%s", strerror(err));
    else if (rc == MOSQ_ERR_EAI)
        td_why(out, len, "cannot resolve the host: %s", gai_strerror(err));
    else if (rc == MOSQ_ERR_KEEPALIVE)
        td_why(out, len, "no answer from the broker within 1.5 keepalive periods");
    else if (rc == MOSQ_ERR_CONN_LOST)
        td_why(out, len, "the broker closed the connection");
    else
        td_why(out, len, "%s", mosquitto_strerror(rc));
}

/* Why a connection attempt or a connection ended: the broker's refusal, or
 * libmosquitto's code rc with errno e. */
static void loop_error(const mqtt_t *m, char *err, size_t len, int rc, int e)
{
    char t[ERR_MAX];
    mosq_error(t, sizeof t, rc, e);
    if (m->refusal[0])
        td_why(err, len, "connect to %s: %s", m->endpoint, m->refusal);
    else if (m->up)
        td_why(err, len, "%s: connection lost: %s%s%s%s", m->endpoint, t,
               m->lib_error[0] ? " (" : "", m->lib_error, m->lib_error[0] ? ")" : "");
    else
        td_why(err, len, "connect to %s: %s%s%s%s", m->endpoint, t, m->lib_error[0] ? " (" : "",
               m->lib_error, m->lib_error[0] ? ")" : "");
}

/* ---- payloads ------------------------------------------------------------ */

/* The fewest significant digits (up to 17) that read back to v. */
static void put_num(buf_t *b, double v)
{
    char s[40];
    for (int p = 1; p <= 17; p++) {
        snprintf(s, sizeof s, "%.*g", p, v);
        if (strtod(s, NULL) == v)
            break;
    }
    buf_puts(b, s);
}

static void put_num_or_null(buf_t *b, double v)
{
    if (isnan(v))
        buf_puts(b, "null");
    else
        put_num(b, v);
}

static void format_command(buf_t *b, mqtt_format_t f, const mqtt_command_t *c)
{
    buf_reset(b);
    if (f == MQTT_FORMAT_JSON) {
        buf_puts(b, "{\"t\":");
        /* whole seconds and the rest apart: t_ns itself is beyond a double's 2^53 */
        put_num(b, (double)(c->t_ns / 1000000000) + 1e-9 * (double)(c->t_ns % 1000000000));
        buf_printf(b, ",\"t_ns\":%lld,\"damping_Nspm\":", (long long)c->t_ns);
        put_num(b, c->damping_Nspm);
        buf_printf(b, ",\"fallback\":%s,\"sample_t\":", c->fallback ? "true" : "false");
        put_num_or_null(b, c->sample_t);
        buf_puts(b, ",\"ctl_t\":");
        put_num_or_null(b, c->ctl_t);
        buf_putc(b, '}');
        return;
    }
    buf_puts(b, "torsion_command damping_Nspm=");
    put_num(b, c->damping_Nspm);
    buf_printf(b, ",fallback=%di", c->fallback ? 1 : 0);
    if (!isnan(c->sample_t)) { /* NaN: no sample yet, the field left out as in the datagram */
        buf_puts(b, ",sample_t=");
        put_num(b, c->sample_t);
    }
    if (!isnan(c->ctl_t)) {
        buf_puts(b, ",ctl_t=");
        put_num(b, c->ctl_t);
    }
    buf_printf(b, " %lld", (long long)c->t_ns);
}

/* ---- libmosquitto callbacks (the client's thread, inside loop_read/write) */

static void on_connect(struct mosquitto *mosq, void *ud, int rc)
{
    (void)mosq;
    mqtt_t *m = ud;
    if (rc == 0)
        m->up = true;
    else
        td_why(m->refusal, sizeof m->refusal, "the broker refused the connection: %s",
               mosquitto_connack_string(rc));
}

/* libmosquitto says what OpenSSL refused only in its log ("OpenSSL Error[0]:
 * error:0A000086:SSL routines::certificate verify failed") */
static void on_log(struct mosquitto *mosq, void *ud, int level, const char *text)
{
    (void)mosq;
    mqtt_t *m = ud;
    if (level & MOSQ_LOG_ERR)
        td_why(m->lib_error, sizeof m->lib_error, "%s", text);
}

static void on_publish(struct mosquitto *mosq, void *ud, int mid)
{
    (void)mosq;
    mqtt_t *m = ud;
    if (m->status_inflight && mid == m->status_mid) {
        m->status_inflight = false;
        pthread_mutex_lock(&m->mu);
        m->st.status_out++;
        pthread_mutex_unlock(&m->mu);
        return;
    }
    for (int i = 0; i < m->max_inflight; i++)
        if (m->inflight[i].used && m->inflight[i].mid == mid) {
            m->inflight[i].used = false;
            m->n_inflight--;
            pthread_mutex_lock(&m->mu);
            m->st.cmds_out++;
            m->st.cmds_inflight = m->n_inflight;
            pthread_mutex_unlock(&m->mu);
            return;
        }
}

static void on_subscribe(struct mosquitto *mosq, void *ud, int mid, int n, const int *granted)
{
    (void)mosq;
    mqtt_t *m = ud;
    if (mid != m->sub_mid)
        return;
    bool ok = n >= 1 && granted[0] >= 0 && granted[0] <= 2;
    pthread_mutex_lock(&m->mu);
    m->st.subscribed = ok;
    pthread_mutex_unlock(&m->mu);
    if (ok) {
        log_msg(LOG_INFO, MOD, "subscribed to %s (QoS %d granted)", m->ingest_topic, granted[0]);
    } else {
        set_error(m, "the broker refused the subscription to %s", m->ingest_topic);
        log_msg(LOG_WARNING, MOD, "%s: the broker refused the subscription to %s", m->endpoint,
                m->ingest_topic);
    }
}

/* AUTO: JSON when the topic's last level is "json" */
static mqtt_format_t format_of(const mqtt_t *m, const char *topic)
{
    if (m->ingest_format != MQTT_FORMAT_AUTO)
        return m->ingest_format;
    const char *slash = strrchr(topic, '/');
    const char *last = slash ? slash + 1 : topic;
    return strcmp(last, "json") == 0 ? MQTT_FORMAT_JSON : MQTT_FORMAT_LP;
}

static void on_message(struct mosquitto *mosq, void *ud, const struct mosquitto_message *msg)
{
    (void)mosq;
    mqtt_t *m = ud;
    char why[ERR_MAX] = "";
    const char *payload = msg->payload ? msg->payload : "";
    size_t len = msg->payloadlen > 0 ? (size_t)msg->payloadlen : 0;
    int rc =
        m->h.ingest(m->h.ctx, msg->topic, payload, len, format_of(m, msg->topic), why, sizeof why);
    pthread_mutex_lock(&m->mu);
    m->st.msgs_in++;
    if (rc)
        m->st.msgs_refused++;
    pthread_mutex_unlock(&m->mu);
    if (rc)
        LOG_RATELIMITED(LOG_WARNING, MOD, "%s: %zu bytes refused (%s): %s", msg->topic, len,
                        td_err_name(rc), why[0] ? why : td_strerror(rc));
}

/* ---- the client's thread ------------------------------------------------ */

static void drain_wake(mqtt_t *m)
{
    char b[64];
    while (read(m->wake_r, b, sizeof b) > 0)
        ;
}

static void wake(mqtt_t *m)
{
    ssize_t r = write(m->wake_w, "", 1); /* a full pipe is already a wake-up */
    (void)r;
}

/* Sends the waiting command and status, when the window allows. */
static void flush(mqtt_t *m, struct mosquitto *mosq)
{
    mqtt_command_t cmd;
    bool have_cmd = false;
    char *status = NULL;
    pthread_mutex_lock(&m->mu);
    if (m->cmd_full && m->n_inflight < (unsigned)m->max_inflight) {
        cmd = m->cmd;
        m->cmd_full = false;
        have_cmd = true;
    }
    if (m->status && !m->status_inflight) {
        status = m->status;
        m->status = NULL;
    }
    pthread_mutex_unlock(&m->mu);

    if (have_cmd) {
        inflight_t *slot = NULL; /* there is one: n_inflight < max_inflight */
        for (int i = 0; i < m->max_inflight && !slot; i++)
            if (!m->inflight[i].used)
                slot = &m->inflight[i];
        format_command(&m->out, m->command_format, &cmd);
        int rc = buf_error(&m->out) || !slot ? MOSQ_ERR_NOMEM : MOSQ_ERR_SUCCESS;
        if (!rc) {
            /* marked before the call: a PUBACK cannot come before it returns, but the
             * mid is written through the pointer before any callback could look */
            slot->used = true;
            m->n_inflight++;
            rc = mosquitto_publish(mosq, &slot->mid, m->command_topic, (int)m->out.len,
                                   buf_str(&m->out), 1, false);
            if (rc) {
                slot->used = false;
                m->n_inflight--;
            }
        }
        pthread_mutex_lock(&m->mu);
        m->st.cmds_inflight = m->n_inflight;
        if (rc)
            m->st.cmds_dropped++;
        pthread_mutex_unlock(&m->mu);
        if (rc)
            LOG_RATELIMITED(LOG_WARNING, MOD, "%s: a command could not be sent: %s",
                            m->command_topic, mosquitto_strerror(rc));
    }
    if (status) {
        /* QoS 0 is written inside mosquitto_publish, and on_publish runs there: the
         * flag and the mid (written through the pointer first) must be set by then */
        m->status_inflight = true;
        m->status_mid = -1;
        int rc = mosquitto_publish(mosq, &m->status_mid, m->status_topic, (int)strlen(status),
                                   status, m->status_qos, true);
        free(status);
        if (rc) {
            m->status_inflight = false;
            pthread_mutex_lock(&m->mu);
            m->st.status_dropped++;
            pthread_mutex_unlock(&m->mu);
            LOG_RATELIMITED(LOG_WARNING, MOD, "%s: a status could not be sent: %s", m->status_topic,
                            mosquitto_strerror(rc));
        }
    }
}

static struct mosquitto *new_handle(mqtt_t *m, char *err, size_t err_len)
{
    struct mosquitto *mosq = mosquitto_new(m->client_id, true, m);
    if (!mosq) {
        td_why(err, err_len, "cannot create a client: %s", strerror(errno));
        return NULL;
    }
    int rc = MOSQ_ERR_SUCCESS;
    const char *what = "";
    mosquitto_connect_callback_set(mosq, on_connect);
    mosquitto_publish_callback_set(mosq, on_publish);
    mosquitto_subscribe_callback_set(mosq, on_subscribe);
    mosquitto_message_callback_set(mosq, on_message);
    mosquitto_log_callback_set(mosq, on_log);
    if ((rc = mosquitto_int_option(mosq, MOSQ_OPT_SEND_MAXIMUM, m->max_inflight + 1)))
        what = "send maximum";
    else if ((rc = mosquitto_int_option(mosq, MOSQ_OPT_TCP_NODELAY, 1)))
        what = "TCP_NODELAY";
    else if (m->username && (rc = mosquitto_username_pw_set(mosq, m->username, m->password)))
        what = "user name and password";
    else if (m->tls_ca &&
             (rc = mosquitto_tls_set(mosq, m->tls_ca, NULL, m->tls_cert, m->tls_key, NULL)))
        what = "TLS files";
    if (rc) {
        td_why(err, err_len, "cannot set the %s: %s", what, mosquitto_strerror(rc));
        mosquitto_destroy(mosq);
        return NULL;
    }
    return mosq;
}

/* The client's end of a connection it is asked to stop: DISCONNECT is
 * queued behind what waits and written within STOP_DISCONNECT_S. */
static void disconnect_clean(mqtt_t *m, struct mosquitto *mosq)
{
    if (mosquitto_disconnect(mosq) != MOSQ_ERR_SUCCESS)
        return;
    double until = mono_now() + STOP_DISCONNECT_S;
    for (int i = 0; i < 1000 && mosquitto_socket(mosq) >= 0 && mosquitto_want_write(mosq); i++) {
        double left = until - mono_now();
        if (left <= 0)
            break;
        struct pollfd p = {mosquitto_socket(mosq), POLLOUT, 0};
        if (poll(&p, 1, (int)ceil(left * 1000)) < 0 && errno != EINTR)
            break;
        if (mosquitto_loop_write(mosq, 1) != MOSQ_ERR_SUCCESS)
            break;
    }
    (void)m;
}

/* One connection attempt and, if the broker accepts it, the connection until
 * it is lost or the client stops. Returns whether the broker accepted it. */
static bool session(mqtt_t *m)
{
    char err[ERR_MAX] = "";
    m->up = m->up_seen = false;
    m->refusal[0] = '\0';
    m->lib_error[0] = '\0';
    m->status_inflight = false;
    memset(m->inflight, 0, (size_t)m->max_inflight * sizeof *m->inflight);
    m->n_inflight = 0;

    pthread_mutex_lock(&m->mu);
    m->st.attempts++;
    set_state_locked(m, MQTT_CONNECTING, 0);
    pthread_mutex_unlock(&m->mu);

    struct mosquitto *mosq = new_handle(m, err, sizeof err);
    if (!mosq)
        goto out_failed;
    /* a host name is resolved here, on this thread (getaddrinfo) */
    int rc = mosquitto_connect_async(mosq, m->host, m->port, m->keepalive_s);
    if (rc) {
        loop_error(m, err, sizeof err, rc, errno);
        goto out_destroy;
    }
    double deadline = mono_now() + m->connect_timeout_s;
    for (;;) {
        int fd = mosquitto_socket(mosq);
        if (fd < 0) {
            td_why(err, sizeof err, "%s: the connection was closed", m->endpoint);
            break;
        }
        double now = mono_now(), wait_s = 1.0; /* keepalive is checked once a second */
        if (!m->up) {
            if (now >= deadline) {
                td_why(err, sizeof err, "connect to %s: no CONNACK within %g s", m->endpoint,
                       m->connect_timeout_s);
                break;
            }
            wait_s = fmin(wait_s, deadline - now);
        }
        struct pollfd p[2] = {
            {fd, (short)(POLLIN | (mosquitto_want_write(mosq) ? POLLOUT : 0)), 0},
            {m->wake_r, POLLIN, 0},
        };
        if (poll(p, 2, (int)ceil(wait_s * 1000)) < 0 && errno != EINTR) {
            td_why(err, sizeof err, "poll: %s", strerror(errno));
            break;
        }
        if (p[1].revents)
            drain_wake(m);
        if (is_stopping(m)) {
            if (m->up)
                disconnect_clean(m, mosq);
            break;
        }
        /* on a readable or a writable socket alike: during a TLS handshake
         * loop_read is what advances it (libmosquitto's want_connect) */
        if (p[0].revents) {
            errno = 0;
            rc = mosquitto_loop_read(mosq, 1);
            if (rc) {
                loop_error(m, err, sizeof err, rc, errno);
                break;
            }
        }
        if (m->up && !m->up_seen) {
            m->up_seen = true;
            pthread_mutex_lock(&m->mu);
            m->st.connects++;
            m->st.reconnects = m->st.connects - 1;
            set_state_locked(m, MQTT_CONNECTED, 0);
            pthread_mutex_unlock(&m->mu);
            log_msg(LOG_INFO, MOD, "connected to %s", m->endpoint);
            if (m->ingest_topic &&
                (rc = mosquitto_subscribe(mosq, &m->sub_mid, m->ingest_topic, m->ingest_qos))) {
                td_why(err, sizeof err, "%s: subscribe to %s: %s", m->endpoint, m->ingest_topic,
                       mosquitto_strerror(rc));
                break;
            }
        }
        if (m->up)
            flush(m, mosq);
        errno = 0;
        if (mosquitto_want_write(mosq) && (rc = mosquitto_loop_write(mosq, 1))) {
            loop_error(m, err, sizeof err, rc, errno);
            break;
        }
        if ((rc = mosquitto_loop_misc(mosq))) {
            loop_error(m, err, sizeof err, rc, errno);
            break;
        }
    }
out_destroy:
    mosquitto_destroy(mosq);
out_failed:;
    /* what was sent and not acknowledged is lost with the session (clean session) */
    bool stopping = is_stopping(m);
    pthread_mutex_lock(&m->mu);
    m->st.cmds_dropped += m->n_inflight;
    if (m->status_inflight)
        m->st.status_dropped++;
    m->n_inflight = 0;
    m->st.cmds_inflight = 0;
    m->status_inflight = false;
    if (m->up_seen && !stopping)
        m->st.disconnects++;
    pthread_mutex_unlock(&m->mu);
    if (!stopping && err[0]) {
        set_error(m, "%s", err);
        if (m->up_seen)
            log_msg(LOG_WARNING, MOD, "%s", err);
        else
            LOG_RATELIMITED(LOG_WARNING, MOD, "%s (retrying)", err);
    }
    return m->up_seen;
}

/* Waits until the monotonic time `until` or stop; publishers' wake-ups are
 * drained (what they left waits in its slot). */
static void wait_until(mqtt_t *m, double until)
{
    for (int i = 0; i < 100000; i++) {
        double left = until - mono_now();
        if (left <= 0 || is_stopping(m))
            return;
        struct pollfd p = {m->wake_r, POLLIN, 0};
        int ms = (int)ceil(fmin(left, 1.0) * 1000);
        if (poll(&p, 1, ms) > 0)
            drain_wake(m);
    }
}

static void *mqtt_main(void *arg)
{
    mqtt_t *m = arg;
    thread_name("td-mqtt");
    double delay = m->backoff_min_s;
    while (!is_stopping(m)) {
        if (session(m))
            delay = m->backoff_min_s;
        if (is_stopping(m))
            break;
        set_state(m, MQTT_DISCONNECTED, delay);
        wait_until(m, mono_now() + delay); /* the same instant as retry_at, near enough */
        delay = fmin(delay * 2, m->backoff_max_s);
    }
    set_state(m, MQTT_DISCONNECTED, 0);
    return NULL;
}

/* ---- the contract ------------------------------------------------------- */

static pthread_once_t g_lib_once = PTHREAD_ONCE_INIT;
static int g_lib_rc;

static void lib_init(void)
{
    g_lib_rc = mosquitto_lib_init();
}

static int make_pipe(int fd[2])
{
    if (pipe(fd) != 0)
        return -1;
    for (int i = 0; i < 2; i++) {
        int fl = fcntl(fd[i], F_GETFL);
        if (fl < 0 || fcntl(fd[i], F_SETFL, fl | O_NONBLOCK) != 0 ||
            fcntl(fd[i], F_SETFD, FD_CLOEXEC) != 0) {
            close(fd[0]);
            close(fd[1]);
            return -1;
        }
    }
    return 0;
}

static int ignore_ingest(void *ctx, const char *topic, const char *payload, size_t len,
                         mqtt_format_t format, char *why, size_t why_len)
{
    (void)ctx, (void)topic, (void)payload, (void)len, (void)format, (void)why, (void)why_len;
    return 0;
}

int mqtt_check(const mqtt_config_t *c, bool ingest, char *why, size_t why_len)
{
    if (!c) {
        td_why(why, why_len, "mqtt: no configuration");
        return TD_EINVAL;
    }
    const mqtt_handlers_t h = {.ingest = ingest ? ignore_ingest : NULL};
    int rc = check_config(c, &h, why, why_len);
    if (rc || !c->credentials_file || !c->credentials_file[0])
        return rc;
    mqtt_t *m = calloc(1, sizeof *m); /* only its username and password are used */
    if (!m) {
        td_why(why, why_len, "mqtt_credentials_file: out of memory");
        return TD_ENOMEM;
    }
    rc = read_credentials(m, c->credentials_file, why, why_len);
    free_secret(m->username);
    free_secret(m->password);
    free(m);
    return rc;
}

mqtt_t *mqtt_start(const mqtt_config_t *c, const mqtt_handlers_t *h, char *why, size_t why_len)
{
    if (!c) {
        td_why(why, why_len, "mqtt: no configuration");
        return NULL;
    }
    if (check_config(c, h, why, why_len))
        return NULL;
    pthread_once(&g_lib_once, lib_init);
    if (g_lib_rc != MOSQ_ERR_SUCCESS) {
        td_why(why, why_len, "mqtt: libmosquitto: %s", mosquitto_strerror(g_lib_rc));
        return NULL;
    }
    mqtt_t *m = calloc(1, sizeof *m);
    if (!m) {
        td_why(why, why_len, "mqtt: out of memory");
        return NULL;
    }
    m->port = c->port;
    m->keepalive_s = c->keepalive_s;
    m->ingest_qos = c->ingest_qos;
    m->status_qos = c->status_qos;
    m->max_inflight = c->max_inflight;
    m->connect_timeout_s = c->connect_timeout_s;
    m->backoff_min_s = c->backoff_min_s;
    m->backoff_max_s = c->backoff_max_s;
    m->ingest_format = c->ingest_format;
    m->command_format = c->command_format;
    if (h)
        m->h = *h;
    buf_init(&m->out, 4096);
    if (!dup_opt(&m->host, c->host) || !dup_opt(&m->client_id, c->client_id) ||
        !dup_opt(&m->ingest_topic, c->ingest_topic) ||
        !dup_opt(&m->command_topic, c->command_topic) ||
        !dup_opt(&m->status_topic, c->status_topic) || !dup_opt(&m->tls_ca, c->tls_ca_file) ||
        !dup_opt(&m->tls_cert, c->tls_cert_file) || !dup_opt(&m->tls_key, c->tls_key_file) ||
        !(m->inflight = calloc((size_t)m->max_inflight, sizeof *m->inflight))) {
        td_why(why, why_len, "mqtt: out of memory");
        goto out_free;
    }
    snprintf(m->endpoint, sizeof m->endpoint, strchr(m->host, ':') ? "[%s]:%d" : "%s:%d", m->host,
             m->port);
    if (c->credentials_file && c->credentials_file[0] &&
        read_credentials(m, c->credentials_file, why, why_len))
        goto out_free;
    int fds[2];
    if (make_pipe(fds) != 0) {
        td_why(why, why_len, "mqtt: pipe: %s", strerror(errno));
        goto out_free;
    }
    m->wake_r = fds[0];
    m->wake_w = fds[1];
    int e = pthread_mutex_init(&m->mu, NULL);
    if (e) {
        td_why(why, why_len, "mqtt: mutex: %s", strerror(e));
        goto out_close_pipe;
    }
    m->st.state = MQTT_CONNECTING;
    m->st.since = m->st.down_since = wall_now();
    if ((e = pthread_create(&m->thread, NULL, mqtt_main, m))) {
        td_why(why, why_len, "mqtt: cannot start its thread: %s", strerror(e));
        goto out_destroy_mutex;
    }
    log_msg(LOG_INFO, MOD, "client for %s started%s%s%s", m->endpoint, m->tls_ca ? " (TLS)" : "",
            m->username ? ", user " : "", m->username ? m->username : "");
    return m;
out_destroy_mutex:
    pthread_mutex_destroy(&m->mu);
out_close_pipe:
    close(m->wake_r);
    close(m->wake_w);
out_free:
    free_config(m);
    free(m->inflight);
    free(m);
    return NULL;
}

int mqtt_publish_command(mqtt_t *m, const mqtt_command_t *cmd)
{
    if (!m || !cmd || !isfinite(cmd->damping_Nspm) || isinf(cmd->sample_t) || isinf(cmd->ctl_t))
        return TD_EINVAL;
    if (!m->command_topic)
        return TD_ENOTSUP;
    mqtt_command_t c = *cmd;
    if (c.t_ns == 0) {
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        c.t_ns = (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
    }
    pthread_mutex_lock(&m->mu);
    bool was_full = m->cmd_full;
    if (was_full)
        m->st.cmds_dropped++;
    m->cmd = c;
    m->cmd_full = true;
    pthread_mutex_unlock(&m->mu);
    if (!was_full)
        wake(m);
    return 0;
}

int mqtt_publish_status(mqtt_t *m, const char *json)
{
    if (!m || !json)
        return TD_EINVAL;
    if (!m->status_topic)
        return TD_ENOTSUP;
    size_t n = strlen(json);
    if (n > MQTT_STATUS_MAX)
        return TD_ETOOBIG;
    char *copy = malloc(n + 1);
    if (!copy)
        return TD_ENOMEM;
    memcpy(copy, json, n + 1);
    pthread_mutex_lock(&m->mu);
    char *old = m->status;
    if (old)
        m->st.status_dropped++;
    m->status = copy;
    pthread_mutex_unlock(&m->mu);
    free(old);
    if (!old)
        wake(m);
    return 0;
}

void mqtt_stats(mqtt_t *m, mqtt_stats_t *st)
{
    if (!m) {
        memset(st, 0, sizeof *st);
        st->state = MQTT_DISCONNECTED;
        return;
    }
    pthread_mutex_lock(&m->mu);
    *st = m->st;
    st->retry_in_s = m->retry_at > 0 ? fmax(0, m->retry_at - mono_now()) : 0;
    pthread_mutex_unlock(&m->mu);
}

void mqtt_stop(mqtt_t *m)
{
    if (!m)
        return;
    pthread_mutex_lock(&m->mu);
    m->stopping = true;
    pthread_mutex_unlock(&m->mu);
    wake(m);
    pthread_join(m->thread, NULL);
    log_msg(LOG_INFO, MOD, "client for %s stopped", m->endpoint);
    pthread_mutex_destroy(&m->mu);
    close(m->wake_r);
    close(m->wake_w);
    free(m->status);
    buf_reset(&m->out);
    free(m->inflight);
    free_config(m);
    free(m);
}
