/* The MQTT client (daemon/mqtt.h) against a real mosquitto broker that the
 * test starts on a free loopback port with a generated configuration in a
 * temporary directory, and stops by its PID: ingest payloads published by a
 * second libmosquitto client, commands and status received by it, the broker
 * stopped and restarted under the client, credentials and TLS, and bad
 * configurations. Skipped, saying why, only when the mosquitto binary is
 * missing (scripts/deps.sh check installs it). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <malloc.h>
#include <math.h>
#include <netinet/in.h>
#include <pthread.h>
#include <signal.h>
#include <spawn.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cjson/cJSON.h>
#include <cmocka.h>
#include <mosquitto.h>

#include "common/err.h"
#include "common/log.h"
#include "daemon/mqtt.h"

extern char **environ;

static char g_dir[128];       /* the test's temporary directory */
static char g_mosquitto[256]; /* the broker binary, "" when missing */

static double mono(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void sleep_s(double s)
{
    struct timespec ts = {(time_t)s, (long)((s - (double)(time_t)s) * 1e9)};
    nanosleep(&ts, NULL);
}

static void write_file(const char *path, const char *text, mode_t mode)
{
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(text, f);
    assert_int_equal(fclose(f), 0);
    assert_int_equal(chmod(path, mode), 0);
}

/* A loopback port nothing listens on (bound and released: the kernel does not
 * hand it out again at once). */
static int free_port(void)
{
    int s = socket(AF_INET, SOCK_STREAM, 0);
    assert_true(s >= 0);
    struct sockaddr_in a = {.sin_family = AF_INET, .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
    assert_int_equal(bind(s, (struct sockaddr *)&a, sizeof a), 0);
    socklen_t len = sizeof a;
    assert_int_equal(getsockname(s, (struct sockaddr *)&a, &len), 0);
    close(s);
    return ntohs(a.sin_port);
}

static bool port_accepts(int port)
{
    int s = socket(AF_INET, SOCK_STREAM, 0);
    if (s < 0)
        return false;
    struct sockaddr_in a = {.sin_family = AF_INET,
                            .sin_port = htons((uint16_t)port),
                            .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
    bool ok = connect(s, (struct sockaddr *)&a, sizeof a) == 0;
    close(s);
    return ok;
}

/* ---- the broker ---------------------------------------------------------- */

typedef struct {
    pid_t pid;
    int port;
    char conf[256], log[256];
} broker_t;

static void print_log(const char *path)
{
    FILE *f = fopen(path, "r");
    char line[512];
    while (f && fgets(line, sizeof line, f))
        print_message("  %s", line);
    if (f)
        fclose(f);
}

/* Every broker running, so that a test that fails half-way (cmocka jumps out
 * of it) still has its broker stopped, by PID, in the teardown. */
#define BROKERS_MAX 8
static pid_t g_running[BROKERS_MAX];

static void running_set(pid_t old, pid_t pid)
{
    for (int i = 0; i < BROKERS_MAX; i++)
        if (g_running[i] == old) {
            g_running[i] = pid;
            return;
        }
}

/* Starts mosquitto on 127.0.0.1:port with `extra` configuration lines
 * (default: anonymous clients allowed) and waits until the port accepts. */
static void broker_start(broker_t *b, int port, const char *extra)
{
    memset(b, 0, sizeof *b);
    b->port = port;
    snprintf(b->conf, sizeof b->conf, "%s/mosquitto-%d.conf", g_dir, port);
    snprintf(b->log, sizeof b->log, "%s/mosquitto-%d.log", g_dir, port);
    char text[2048];
    /* "user root": as root, mosquitto would otherwise switch to its own user,
     * who cannot read the test's directory; ignored when not root */
    snprintf(text, sizeof text,
             "listener %d 127.0.0.1\npersistence false\nuser root\nlog_dest stderr\n%s\n", port,
             extra ? extra : "allow_anonymous true");
    write_file(b->conf, text, 0600);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 1, b->log, O_WRONLY | O_CREAT | O_APPEND, 0600);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    char *argv[] = {g_mosquitto, "-c", b->conf, NULL};
    int e = posix_spawn(&b->pid, g_mosquitto, &fa, NULL, argv, environ);
    posix_spawn_file_actions_destroy(&fa);
    assert_int_equal(e, 0);
    running_set(0, b->pid);
    double until = mono() + 5;
    while (!port_accepts(port)) {
        int status;
        if (waitpid(b->pid, &status, WNOHANG) == b->pid) {
            print_message("mosquitto exited at start; its log:\n");
            print_log(b->log);
            running_set(b->pid, 0);
            b->pid = 0;
            fail_msg("mosquitto did not start on port %d", port);
        }
        if (mono() > until) {
            print_log(b->log);
            fail_msg("mosquitto: port %d does not accept within 5 s", port);
        }
        sleep_s(0.01);
    }
}

/* Stops exactly the broker this test started: SIGTERM, then SIGKILL after 3 s. */
static void stop_pid(pid_t pid)
{
    kill(pid, SIGTERM);
    double until = mono() + 3;
    int status;
    while (waitpid(pid, &status, WNOHANG) == 0) {
        if (mono() > until) {
            kill(pid, SIGKILL);
            waitpid(pid, &status, 0);
            break;
        }
        sleep_s(0.01);
    }
    running_set(pid, 0);
}

static void broker_stop(broker_t *b)
{
    if (b->pid > 0)
        stop_pid(b->pid);
    b->pid = 0;
}

static int stop_leftover_brokers(void **state)
{
    (void)state;
    for (int i = 0; i < BROKERS_MAX; i++)
        if (g_running[i] > 0) {
            print_message("stopping broker %ld left by a failed test\n", (long)g_running[i]);
            stop_pid(g_running[i]);
        }
    return 0;
}

/* ---- a second client: the rig, or a consumer of the command ------------ */

#define PEER_RX 64

typedef struct {
    char topic[128];
    char payload[512];
    int len, qos;
    bool retain;
} rx_t;

typedef struct {
    struct mosquitto *mosq;
    bool connected;
    int sub_acks, pub_acks;
    rx_t rx[PEER_RX];
    int n;
} peer_t;

static void peer_on_connect(struct mosquitto *mosq, void *ud, int rc)
{
    (void)mosq;
    ((peer_t *)ud)->connected = rc == 0;
}

static void peer_on_subscribe(struct mosquitto *mosq, void *ud, int mid, int n, const int *g)
{
    (void)mosq, (void)mid, (void)n, (void)g;
    ((peer_t *)ud)->sub_acks++;
}

static void peer_on_publish(struct mosquitto *mosq, void *ud, int mid)
{
    (void)mosq, (void)mid;
    ((peer_t *)ud)->pub_acks++;
}

static void peer_on_message(struct mosquitto *mosq, void *ud, const struct mosquitto_message *m)
{
    (void)mosq;
    peer_t *p = ud;
    if (p->n >= PEER_RX)
        return;
    rx_t *r = &p->rx[p->n++];
    snprintf(r->topic, sizeof r->topic, "%s", m->topic);
    r->len =
        m->payloadlen < (int)sizeof r->payload - 1 ? m->payloadlen : (int)sizeof r->payload - 1;
    memcpy(r->payload, m->payload, (size_t)r->len);
    r->payload[r->len] = '\0';
    r->qos = m->qos;
    r->retain = m->retain;
}

/* pumps the peer's network for s seconds (its calls stay on this thread) */
static void peer_pump(peer_t *p, double s)
{
    double until = mono() + s;
    do
        mosquitto_loop(p->mosq, 5, 1);
    while (mono() < until);
}

static void peer_connect(peer_t *p, int port)
{
    memset(p, 0, sizeof *p);
    p->mosq = mosquitto_new(NULL, true, p);
    assert_non_null(p->mosq);
    mosquitto_connect_callback_set(p->mosq, peer_on_connect);
    mosquitto_subscribe_callback_set(p->mosq, peer_on_subscribe);
    mosquitto_publish_callback_set(p->mosq, peer_on_publish);
    mosquitto_message_callback_set(p->mosq, peer_on_message);
    assert_int_equal(mosquitto_connect(p->mosq, "127.0.0.1", port, 30), MOSQ_ERR_SUCCESS);
    for (int i = 0; i < 400 && !p->connected; i++)
        peer_pump(p, 0.005);
    assert_true(p->connected);
}

static void peer_subscribe(peer_t *p, const char *topic, int qos)
{
    int acks = p->sub_acks;
    assert_int_equal(mosquitto_subscribe(p->mosq, NULL, topic, qos), MOSQ_ERR_SUCCESS);
    for (int i = 0; i < 400 && p->sub_acks == acks; i++)
        peer_pump(p, 0.005);
    assert_int_equal(p->sub_acks, acks + 1);
}

static void peer_publish(peer_t *p, const char *topic, const char *payload, int qos)
{
    int acks = p->pub_acks;
    assert_int_equal(
        mosquitto_publish(p->mosq, NULL, topic, (int)strlen(payload), payload, qos, false),
        MOSQ_ERR_SUCCESS);
    for (int i = 0; i < 400 && p->pub_acks == acks; i++)
        peer_pump(p, 0.005);
    assert_int_equal(p->pub_acks, acks + 1);
}

static bool peer_wait_rx(peer_t *p, int n, double timeout_s)
{
    double until = mono() + timeout_s;
    while (p->n < n && mono() < until)
        peer_pump(p, 0.005);
    return p->n >= n;
}

static void peer_close(peer_t *p)
{
    if (!p->mosq)
        return;
    mosquitto_disconnect(p->mosq);
    peer_pump(p, 0.02);
    mosquitto_destroy(p->mosq);
    p->mosq = NULL;
}

/* ---- the module's ingest handler ---------------------------------------- */

#define SINK_MAX 16

typedef struct {
    pthread_mutex_t mu;
    int n;
    char topic[SINK_MAX][128];
    char payload[SINK_MAX][256];
    size_t len[SINK_MAX];
    mqtt_format_t format[SINK_MAX];
} sink_t;

/* takes every payload; refuses those that contain "bad" */
static int sink_ingest(void *ctx, const char *topic, const char *payload, size_t len,
                       mqtt_format_t format, char *why, size_t why_len)
{
    sink_t *s = ctx;
    pthread_mutex_lock(&s->mu);
    int i = s->n < SINK_MAX ? s->n++ : SINK_MAX - 1;
    snprintf(s->topic[i], sizeof s->topic[i], "%s", topic);
    size_t n = len < sizeof s->payload[i] - 1 ? len : sizeof s->payload[i] - 1;
    memcpy(s->payload[i], payload, n);
    s->payload[i][n] = '\0';
    s->len[i] = len;
    s->format[i] = format;
    bool bad = strstr(s->payload[i], "bad") != NULL;
    pthread_mutex_unlock(&s->mu);
    if (bad) {
        td_why(why, why_len, "line 1: a bad payload");
        return TD_EPARSE;
    }
    return 0;
}

static int sink_count(sink_t *s)
{
    pthread_mutex_lock(&s->mu);
    int n = s->n;
    pthread_mutex_unlock(&s->mu);
    return n;
}

/* Waits (bounded) until pred holds for the module's stats, pumping the peer
 * if there is one. */
typedef bool (*pred_fn)(const mqtt_stats_t *st, long arg);

static bool wait_stats(mqtt_t *m, pred_fn pred, long arg, double timeout_s, peer_t *p,
                       mqtt_stats_t *st)
{
    double until = mono() + timeout_s;
    for (;;) {
        mqtt_stats(m, st);
        if (pred(st, arg))
            return true;
        if (mono() > until)
            return false;
        if (p)
            peer_pump(p, 0.005);
        else
            sleep_s(0.005);
    }
}

static bool is_state(const mqtt_stats_t *st, long s)
{
    return st->state == (mqtt_state_t)s;
}
static bool is_subscribed(const mqtt_stats_t *st, long arg)
{
    (void)arg;
    return st->state == MQTT_CONNECTED && st->subscribed;
}
static bool cmds_out_at_least(const mqtt_stats_t *st, long n)
{
    return st->cmds_out >= (unsigned long)n;
}
static bool status_out_at_least(const mqtt_stats_t *st, long n)
{
    return st->status_out >= (unsigned long)n;
}
static bool attempts_at_least(const mqtt_stats_t *st, long n)
{
    return st->attempts >= (unsigned long)n;
}

static mqtt_config_t base_config(int port)
{
    mqtt_config_t c;
    mqtt_config_default(&c);
    c.port = port;
    c.backoff_min_s = 0.05;
    c.backoff_max_s = 0.2;
    c.keepalive_s = 5;
    return c;
}

#define NEED_BROKER()                                                                              \
    do {                                                                                           \
        if (!g_mosquitto[0]) {                                                                     \
            print_message("%s: skipped: no mosquitto binary (MOSQUITTO, /usr/sbin/mosquitto or "   \
                          "PATH); scripts/deps.sh check installs it\n",                            \
                          __func__);                                                               \
            skip();                                                                                \
        }                                                                                          \
    } while (0)

/* ---- tests --------------------------------------------------------------- */

static void test_names_and_defaults(void **state)
{
    (void)state;
    mqtt_config_t c;
    mqtt_config_default(&c);
    assert_string_equal(c.host, "127.0.0.1");
    assert_int_equal(c.port, 1883);
    assert_true(c.backoff_min_s == 0.5 && c.backoff_max_s == 30);
    assert_int_equal(c.max_inflight, 16);
    assert_int_equal(c.ingest_format, MQTT_FORMAT_AUTO);
    assert_int_equal(c.command_format, MQTT_FORMAT_LP);
    assert_string_equal(mqtt_state_name(MQTT_CONNECTING), "connecting");
    assert_string_equal(mqtt_state_name(MQTT_CONNECTED), "connected");
    assert_string_equal(mqtt_state_name(MQTT_DISCONNECTED), "disconnected");
    mqtt_format_t f = MQTT_FORMAT_AUTO;
    assert_int_equal(mqtt_format_parse("json", &f), 0);
    assert_int_equal(f, MQTT_FORMAT_JSON);
    assert_int_equal(mqtt_format_parse("lp", &f), 0);
    assert_int_equal(f, MQTT_FORMAT_LP);
    assert_int_equal(mqtt_format_parse("csv", &f), TD_EINVAL);
    assert_int_equal(mqtt_format_parse(NULL, &f), TD_EINVAL);
    assert_string_equal(mqtt_format_name(MQTT_FORMAT_AUTO), "auto");
    /* NULL handles */
    mqtt_stop(NULL);
    mqtt_stats_t st;
    memset(&st, 0xff, sizeof st);
    mqtt_stats(NULL, &st);
    assert_int_equal(st.state, MQTT_DISCONNECTED);
    assert_int_equal(st.attempts, 0);
    mqtt_command_t cmd = {0};
    assert_int_equal(mqtt_publish_command(NULL, &cmd), TD_EINVAL);
    assert_int_equal(mqtt_publish_status(NULL, "{}"), TD_EINVAL);
}

typedef struct {
    const char *what;
    void (*set)(mqtt_config_t *c);
    const char *expect; /* in why */
} bad_t;

static void set_port0(mqtt_config_t *c)
{
    c->port = 0;
}
static void set_port_big(mqtt_config_t *c)
{
    c->port = 70000;
}
static void set_host_empty(mqtt_config_t *c)
{
    c->host = "";
}
static void set_host_blank(mqtt_config_t *c)
{
    c->host = "broker one";
}
static void set_id_blank(mqtt_config_t *c)
{
    c->client_id = "tor siond";
}
static void set_keepalive(mqtt_config_t *c)
{
    c->keepalive_s = 2;
}
static void set_timeout(mqtt_config_t *c)
{
    c->connect_timeout_s = 0;
}
static void set_backoff_min(mqtt_config_t *c)
{
    c->backoff_min_s = 0;
}
static void set_backoff_max(mqtt_config_t *c)
{
    c->backoff_max_s = 0.01;
}
static void set_backoff_nan(mqtt_config_t *c)
{
    c->backoff_max_s = NAN;
}
static void set_qos2(mqtt_config_t *c)
{
    c->ingest_qos = 2;
}
static void set_status_qos(mqtt_config_t *c)
{
    c->status_qos = -1;
}
static void set_cmd_auto(mqtt_config_t *c)
{
    c->command_format = MQTT_FORMAT_AUTO;
}
static void set_inflight0(mqtt_config_t *c)
{
    c->max_inflight = 0;
}
static void set_inflight_big(mqtt_config_t *c)
{
    c->max_inflight = MQTT_INFLIGHT_MAX + 1;
}
static void set_sub_bad(mqtt_config_t *c)
{
    c->ingest_topic = "rig/#/x";
}
static void set_sub_nohandler(mqtt_config_t *c)
{
    c->ingest_topic = "rig/#";
}
static void set_pub_wild(mqtt_config_t *c)
{
    c->command_topic = "torsiond/+/command";
}
static void set_status_empty(mqtt_config_t *c)
{
    c->status_topic = "";
}
static void set_cert_only(mqtt_config_t *c)
{
    c->tls_cert_file = "/etc/hostname";
}
static void set_ca_missing(mqtt_config_t *c)
{
    c->tls_ca_file = "/nonexistent/ca.pem";
}

static void test_bad_config(void **state)
{
    (void)state;
    static const bad_t bad[] = {
        {"port 0", set_port0, "mqtt_port: 0 is out of [1, 65535]"},
        {"port 70000", set_port_big, "mqtt_port: 70000 is out of [1, 65535]"},
        {"empty host", set_host_empty, "mqtt_host:"},
        {"blank in host", set_host_blank, "mqtt_host:"},
        {"blank in id", set_id_blank, "mqtt_client_id:"},
        {"keepalive", set_keepalive, "mqtt_keepalive_s: 2 is out of [5, 65535]"},
        {"timeout", set_timeout, "mqtt_connect_timeout_s: 0 is out of (0, 600]"},
        {"backoff min", set_backoff_min, "mqtt_backoff_min_s: 0 is out of"},
        {"backoff max", set_backoff_max, "mqtt_backoff_max_s: 0.01 is out of"},
        {"backoff NaN", set_backoff_nan, "mqtt_backoff_max_s: nan is out of"},
        {"ingest QoS 2", set_qos2, "mqtt_ingest_qos: 2: must be 0 or 1"},
        {"status QoS", set_status_qos, "mqtt_status_qos: -1: must be 0 or 1"},
        {"command auto", set_cmd_auto, "mqtt_command_format: must be lp or json"},
        {"inflight 0", set_inflight0, "mqtt_max_inflight: 0 is out of [1, 1000]"},
        {"inflight big", set_inflight_big, "mqtt_max_inflight: 1001 is out of [1, 1000]"},
        {"bad subscription", set_sub_bad,
         "mqtt_ingest_topic: \"rig/#/x\" is not a valid "
         "subscription"},
        {"no handler", set_sub_nohandler, "mqtt_ingest_topic: set, but no ingest handler"},
        {"wildcard publish", set_pub_wild,
         "mqtt_command_topic: \"torsiond/+/command\" is not "
         "a valid topic to publish to"},
        {"empty status topic", set_status_empty, "mqtt_status_topic: must be 1 to 65535 bytes"},
        {"cert without key", set_cert_only, "give both or neither"},
        {"missing CA", set_ca_missing, "mqtt_tls_ca_file: /nonexistent/ca.pem: No such file"},
    };
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        mqtt_config_t c = base_config(1883);
        bad[i].set(&c);
        char why[512] = "";
        mqtt_t *m = mqtt_start(&c, NULL, why, sizeof why);
        if (m || !strstr(why, bad[i].expect)) {
            mqtt_stop(m);
            fail_msg("%s: expected a refusal with \"%s\", got %s \"%s\"", bad[i].what,
                     bad[i].expect, m ? "a client" : "", why);
        }
        /* the preflight's check refuses it with the same words, without a client */
        char pre[512] = "";
        if (mqtt_check(&c, false, pre, sizeof pre) != TD_EINVAL || strcmp(pre, why))
            fail_msg("%s: mqtt_check said \"%s\", mqtt_start \"%s\"", bad[i].what, pre, why);
    }
    char why[512] = "";
    assert_null(mqtt_start(NULL, NULL, why, sizeof why));
    assert_non_null(strstr(why, "no configuration"));
    assert_int_equal(mqtt_check(NULL, false, why, sizeof why), TD_EINVAL);
    /* a good configuration passes; a subscription passes once a handler will be given */
    mqtt_config_t c = base_config(1883);
    assert_int_equal(mqtt_check(&c, false, why, sizeof why), 0);
    c.ingest_topic = "rig/r1/#";
    assert_int_equal(mqtt_check(&c, true, why, sizeof why), 0);
    assert_int_equal(mqtt_check(&c, false, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "mqtt_ingest_topic: set, but no ingest handler"));
}

static void test_bad_credentials_file(void **state)
{
    (void)state;
    char path[256], why[512];
    mqtt_config_t c = base_config(1883);
    c.credentials_file = path;

    snprintf(path, sizeof path, "%s/absent", g_dir);
    assert_null(mqtt_start(&c, NULL, why, sizeof why));
    assert_non_null(strstr(why, "mqtt_credentials_file: "));
    assert_non_null(strstr(why, "No such file or directory"));

    /* readable by the group: refused with the fix, as the token file is */
    snprintf(path, sizeof path, "%s/creds-0640", g_dir);
    write_file(path, "torsiond:secret\n", 0640);
    assert_null(mqtt_start(&c, NULL, why, sizeof why));
    assert_non_null(strstr(why, "permissions 0640 are too open"));
    assert_non_null(strstr(why, "run: chmod 600"));
    snprintf(path, sizeof path, "%s/creds-0604", g_dir);
    write_file(path, "torsiond:secret\n", 0604);
    assert_null(mqtt_start(&c, NULL, why, sizeof why));
    assert_non_null(strstr(why, "permissions 0604 are too open"));

    /* unreadable (a directory), not a regular file */
    snprintf(path, sizeof path, "%s", g_dir);
    assert_null(mqtt_start(&c, NULL, why, sizeof why));
    assert_non_null(strstr(why, "not a regular file"));

    static const struct {
        const char *text, *expect;
    } bad[] = {
        {"", "no credentials line"},
        {"# only a comment\n\n", "no credentials line"},
        {"torsiond secret\n", "no ':' in the credentials line"},
        {":secret\n", "the user name is empty"},
        {"a:b\nc:d\n", "line 2: a second credentials line (the first at line 1)"},
    };
    snprintf(path, sizeof path, "%s/creds-bad", g_dir);
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        unlink(path);
        write_file(path, bad[i].text, 0600);
        why[0] = '\0';
        mqtt_t *m = mqtt_start(&c, NULL, why, sizeof why);
        if (m || !strstr(why, bad[i].expect)) {
            mqtt_stop(m);
            fail_msg("credentials \"%s\": expected \"%s\", got \"%s\"", bad[i].text, bad[i].expect,
                     why);
        }
        char pre[512] = "";
        if (mqtt_check(&c, false, pre, sizeof pre) != TD_EINVAL || strcmp(pre, why))
            fail_msg("credentials \"%s\": mqtt_check said \"%s\"", bad[i].text, pre);
    }
    /* the preflight reads a good file and refuses one too open, as the start does */
    unlink(path);
    write_file(path, "torsiond:pa:ss\n", 0600);
    assert_int_equal(mqtt_check(&c, false, why, sizeof why), 0);
    chmod(path, 0644);
    assert_int_equal(mqtt_check(&c, false, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "permissions 0644 are too open"));
    /* a key file readable by others is refused like the credentials */
    mqtt_config_t t = base_config(1883);
    char key[256];
    snprintf(key, sizeof key, "%s/key-0644.pem", g_dir);
    write_file(key, "not a key\n", 0644);
    t.tls_ca_file = "/etc/hostname";
    t.tls_cert_file = "/etc/hostname";
    t.tls_key_file = key;
    assert_null(mqtt_start(&t, NULL, why, sizeof why));
    assert_non_null(strstr(why, "mqtt_tls_key_file: "));
    assert_non_null(strstr(why, "permissions 0644 are too open"));
}

/* Ingest: payloads of the subscribed topics reach the handler with the
 * format their topic says (AUTO) or the configuration forces; a refusal is
 * counted. */
static void test_ingest(void **state)
{
    (void)state;
    NEED_BROKER();
    broker_t b;
    broker_start(&b, free_port(), NULL);
    sink_t s = {.mu = PTHREAD_MUTEX_INITIALIZER};
    mqtt_handlers_t h = {sink_ingest, &s};
    mqtt_config_t c = base_config(b.port);
    c.ingest_topic = "rig/r1/#";
    c.ingest_qos = 1;
    c.client_id = "torsiond-test-ingest";
    char why[512] = "";
    mqtt_t *m = mqtt_start(&c, &h, why, sizeof why);
    assert_non_null(m);
    mqtt_stats_t st;
    assert_true(wait_stats(m, is_subscribed, 0, 5, NULL, &st));
    assert_int_equal(st.connects, 1);
    assert_int_equal(st.reconnects, 0);
    assert_true(st.since > 1e9 && st.down_since == 0);

    peer_t p;
    peer_connect(&p, b.port);
    const char *lp = "torsion,rig=r1 shaft_in_torque_Nm=120.5,housing_torque_Nm=410.2 "
                     "1734000000000000000";
    const char *json = "{\"t0\":1734000000.0,\"rate_hz\":1000,\"channels\":"
                       "{\"shaft_in_torque_Nm\":[120.5]}}";
    peer_publish(&p, "rig/r1/lp", lp, 1);
    peer_publish(&p, "rig/r1/json", json, 1);
    peer_publish(&p, "rig/r1/lp", "bad payload", 0);
    peer_publish(&p, "rig/r2/lp", "not ours", 0); /* outside the subscription */
    double until = mono() + 5;
    while (sink_count(&s) < 3 && mono() < until)
        peer_pump(&p, 0.005);
    peer_pump(&p, 0.05);
    assert_int_equal(sink_count(&s), 3);
    assert_string_equal(s.topic[0], "rig/r1/lp");
    assert_string_equal(s.payload[0], lp);
    assert_int_equal(s.len[0], strlen(lp));
    assert_int_equal(s.format[0], MQTT_FORMAT_LP);
    assert_string_equal(s.topic[1], "rig/r1/json");
    assert_string_equal(s.payload[1], json);
    assert_int_equal(s.format[1], MQTT_FORMAT_JSON);
    assert_string_equal(s.payload[2], "bad payload");
    mqtt_stats(m, &st);
    assert_int_equal(st.msgs_in, 3);
    assert_int_equal(st.msgs_refused, 1);
    mqtt_stop(m);

    /* forced JSON whatever the topic */
    c.ingest_format = MQTT_FORMAT_JSON;
    c.client_id = NULL; /* broker-assigned */
    m = mqtt_start(&c, &h, why, sizeof why);
    assert_non_null(m);
    assert_true(wait_stats(m, is_subscribed, 0, 5, &p, &st));
    peer_publish(&p, "rig/r1/lp", "[]", 1);
    until = mono() + 5;
    while (sink_count(&s) < 4 && mono() < until)
        peer_pump(&p, 0.005);
    assert_int_equal(sink_count(&s), 4);
    assert_int_equal(s.format[3], MQTT_FORMAT_JSON);
    mqtt_stop(m);
    peer_close(&p);
    broker_stop(&b);
}

/* Commands (QoS 1, acknowledged, the exact payload of RIG_DESIGN.md) and the
 * retained status reach a consumer. */
static void test_command_and_status(void **state)
{
    (void)state;
    NEED_BROKER();
    broker_t b;
    broker_start(&b, free_port(), NULL);
    peer_t p;
    peer_connect(&p, b.port);
    peer_subscribe(&p, "torsiond/#", 1);

    mqtt_config_t c = base_config(b.port);
    c.command_topic = "torsiond/r1/command";
    c.status_topic = "torsiond/r1/status";
    c.status_qos = 1;
    char why[512] = "";
    mqtt_t *m = mqtt_start(&c, NULL, why, sizeof why);
    assert_non_null(m);
    mqtt_stats_t st;
    assert_true(wait_stats(m, is_state, MQTT_CONNECTED, 5, &p, &st));
    assert_false(st.subscribed); /* no ingest topic */

    mqtt_command_t cmd = {.damping_Nspm = 1125,
                          .fallback = false,
                          .sample_t = 1734000000.001,
                          .ctl_t = 12.5,
                          .t_ns = 1734000000002000000};
    assert_int_equal(mqtt_publish_command(m, &cmd), 0);
    assert_true(peer_wait_rx(&p, 1, 5));
    assert_string_equal(p.rx[0].topic, "torsiond/r1/command");
    assert_string_equal(p.rx[0].payload, "torsion_command damping_Nspm=1125,fallback=0i,"
                                         "sample_t=1734000000.001,ctl_t=12.5 "
                                         "1734000000002000000");
    assert_int_equal(p.rx[0].qos, 1);
    assert_false(p.rx[0].retain);
    assert_true(wait_stats(m, cmds_out_at_least, 1, 5, &p, &st));
    assert_int_equal(st.cmds_inflight, 0);
    assert_int_equal(st.cmds_dropped, 0);

    /* the fewest digits that read back: 0.1 + 0.2 needs 17 */
    cmd.damping_Nspm = 0.1 + 0.2;
    cmd.fallback = true;
    cmd.t_ns = 0; /* now */
    double before = (double)time(NULL);
    assert_int_equal(mqtt_publish_command(m, &cmd), 0);
    assert_true(peer_wait_rx(&p, 2, 5));
    char head[128];
    long long t_ns = 0;
    assert_int_equal(sscanf(p.rx[1].payload, "%127s damping_Nspm=%*[^ ] %lld", head, &t_ns), 2);
    assert_non_null(strstr(p.rx[1].payload, "damping_Nspm=0.30000000000000004,fallback=1i,"));
    assert_true(fabs((double)t_ns / 1e9 - before) < 5);

    assert_int_equal(mqtt_publish_status(m, "{\"state\":\"ok\",\"damping_Nspm\":1125}"), 0);
    assert_true(peer_wait_rx(&p, 3, 5));
    assert_string_equal(p.rx[2].topic, "torsiond/r1/status");
    assert_string_equal(p.rx[2].payload, "{\"state\":\"ok\",\"damping_Nspm\":1125}");
    assert_true(wait_stats(m, status_out_at_least, 1, 5, &p, &st));

    /* retained: a consumer that comes later gets the last status at once */
    peer_t late;
    peer_connect(&late, b.port);
    peer_subscribe(&late, "torsiond/r1/status", 0);
    assert_true(peer_wait_rx(&late, 1, 5));
    assert_string_equal(late.rx[0].payload, "{\"state\":\"ok\",\"damping_Nspm\":1125}");
    assert_true(late.rx[0].retain);
    peer_close(&late);

    /* no housing sample yet (NaN): sample_t and ctl_t left out, as in the command datagram */
    cmd = (mqtt_command_t){1125, true, NAN, NAN, 1734000000002000000};
    assert_int_equal(mqtt_publish_command(m, &cmd), 0);
    assert_true(peer_wait_rx(&p, 4, 5));
    assert_string_equal(p.rx[3].payload,
                        "torsion_command damping_Nspm=1125,fallback=1i 1734000000002000000");

    /* refused input */
    cmd.damping_Nspm = NAN;
    assert_int_equal(mqtt_publish_command(m, &cmd), TD_EINVAL);
    cmd.damping_Nspm = 1;
    cmd.sample_t = INFINITY;
    assert_int_equal(mqtt_publish_command(m, &cmd), TD_EINVAL);
    assert_int_equal(mqtt_publish_command(m, NULL), TD_EINVAL);
    assert_int_equal(mqtt_publish_status(m, NULL), TD_EINVAL);
    char *big = malloc(MQTT_STATUS_MAX + 2);
    assert_non_null(big);
    memset(big, ' ', MQTT_STATUS_MAX + 1);
    big[MQTT_STATUS_MAX + 1] = '\0';
    assert_int_equal(mqtt_publish_status(m, big), TD_ETOOBIG);
    free(big);
    mqtt_stop(m);

    /* JSON commands; no status topic */
    c.command_format = MQTT_FORMAT_JSON;
    c.status_topic = NULL;
    m = mqtt_start(&c, NULL, why, sizeof why);
    assert_non_null(m);
    assert_int_equal(mqtt_publish_status(m, "{}"), TD_ENOTSUP);
    cmd = (mqtt_command_t){1125, false, 1734000000.001, 12.5, 1734000000002000000};
    assert_int_equal(mqtt_publish_command(m, &cmd), 0); /* waits for the connection */
    assert_true(peer_wait_rx(&p, 5, 5));
    assert_string_equal(p.rx[4].payload,
                        "{\"t\":1734000000.002,\"t_ns\":1734000000002000000,\"damping_Nspm\":1125,"
                        "\"fallback\":false,\"sample_t\":1734000000.001,\"ctl_t\":12.5}");
    cJSON *doc = cJSON_Parse(p.rx[4].payload);
    assert_non_null(doc);
    assert_true(cJSON_GetObjectItem(doc, "damping_Nspm")->valuedouble == 1125);
    cJSON_Delete(doc);
    cmd.sample_t = NAN;
    assert_int_equal(mqtt_publish_command(m, &cmd), 0);
    assert_true(peer_wait_rx(&p, 6, 5));
    assert_non_null(strstr(p.rx[5].payload, "\"fallback\":false,\"sample_t\":null,\"ctl_t\":12.5}"));
    mqtt_stop(m);

    /* no command topic */
    c.command_topic = NULL;
    m = mqtt_start(&c, NULL, why, sizeof why);
    assert_non_null(m);
    assert_int_equal(mqtt_publish_command(m, &cmd), TD_ENOTSUP);
    mqtt_stop(m);
    peer_close(&p);
    broker_stop(&b);
}

static size_t heap_in_use(void)
{
#if defined(__GLIBC__) && defined(__GLIBC_MINOR__) && (__GLIBC__ > 2 || __GLIBC_MINOR__ >= 33)
    return mallinfo2().uordblks;
#else
    return 0;
#endif
}

/* The broker stopped under a connected client: the state says so, commands
 * never wait and do not pile up (one waits, the newest; the rest are counted
 * as dropped), and the broker restarted on the same port is found again
 * within the backoff; the waiting command goes out first. */
static void test_broker_down_and_back(void **state)
{
    (void)state;
    NEED_BROKER();
    broker_t b;
    int port = free_port();
    broker_start(&b, port, NULL);
    mqtt_config_t c = base_config(port);
    c.command_topic = "torsiond/r1/command";
    c.status_topic = "torsiond/r1/status";
    char why[512] = "";
    mqtt_t *m = mqtt_start(&c, NULL, why, sizeof why);
    assert_non_null(m);
    mqtt_stats_t st;
    assert_true(wait_stats(m, is_state, MQTT_CONNECTED, 5, NULL, &st));
    mqtt_command_t cmd = {1125, false, 1734000000.001, 12.5, 1734000000002000000};
    assert_int_equal(mqtt_publish_command(m, &cmd), 0);
    assert_true(wait_stats(m, cmds_out_at_least, 1, 5, NULL, &st));

    double t_down = (double)time(NULL);
    broker_stop(&b);
    assert_true(wait_stats(m, is_state, MQTT_DISCONNECTED, 5, NULL, &st));
    assert_int_equal(st.disconnects, 1);
    assert_true(st.last_error[0] != '\0');
    assert_true(st.down_since >= t_down - 1 && st.down_since <= t_down + 5);
    assert_true(st.last_error_t >= t_down - 1);
    print_message("broker stopped: %s since %.3f: %s\n", mqtt_state_name(st.state), st.since,
                  st.last_error);
    /* it keeps trying, with backoff */
    unsigned long a0 = st.attempts;
    assert_true(wait_stats(m, attempts_at_least, (long)a0 + 2, 5, NULL, &st));
    assert_true(strstr(st.last_error, "Connection refused") != NULL);

    /* publishing while down: bounded time, bounded memory, counted */
    size_t heap0 = heap_in_use();
    double worst = 0;
    const int N = 20000;
    for (int i = 0; i < N; i++) {
        cmd.damping_Nspm = 1000 + i;
        double t0 = mono();
        assert_int_equal(mqtt_publish_command(m, &cmd), 0);
        worst = fmax(worst, mono() - t0);
        if (i % 1000 == 0)
            assert_int_equal(mqtt_publish_status(m, "{\"state\":\"down\"}"), 0);
    }
    size_t heap1 = heap_in_use();
    mqtt_stats(m, &st);
    print_message("%d commands while down: the slowest call %.1f us, heap %+ld bytes, "
                  "%lu dropped\n",
                  N, worst * 1e6, (long)heap1 - (long)heap0, st.cmds_dropped);
    assert_true(worst < 0.25); /* nothing waits for the network: only preemption counts */
    assert_int_equal(st.cmds_dropped, (unsigned long)N - 1); /* all but the newest */
    assert_int_equal(st.status_dropped, (unsigned long)N / 1000 - 1);
    assert_int_equal(st.cmds_out, 1);
    assert_true(heap1 < heap0 + (1u << 20)); /* 20000 queued commands would be ~4 MB */

    /* back on the same port: connected again within the backoff (0.2 s at most
     * between attempts) */
    peer_t p;
    broker_start(&b, port, NULL);
    double t_up = mono();
    assert_true(wait_stats(m, is_state, MQTT_CONNECTED, 5, NULL, &st));
    double took = mono() - t_up;
    print_message("broker back: connected again after %.3f s (%lu attempts)\n", took, st.attempts);
    assert_true(took < c.backoff_max_s + 1.0);
    assert_int_equal(st.reconnects, 1);
    assert_int_equal(st.connects, 2);
    assert_true(st.down_since == 0);
    /* the waiting command (the newest) was sent first and acknowledged */
    assert_true(wait_stats(m, cmds_out_at_least, 2, 5, NULL, &st));
    assert_int_equal(st.cmds_dropped, (unsigned long)N - 1);
    /* and the waiting status too, retained */
    assert_true(wait_stats(m, status_out_at_least, 1, 5, NULL, &st));
    peer_connect(&p, port);
    peer_subscribe(&p, "torsiond/r1/#", 1);
    assert_true(peer_wait_rx(&p, 1, 5));
    assert_string_equal(p.rx[0].payload, "{\"state\":\"down\"}");
    assert_true(p.rx[0].retain);
    cmd.damping_Nspm = 777;
    assert_int_equal(mqtt_publish_command(m, &cmd), 0);
    assert_true(peer_wait_rx(&p, 2, 5));
    assert_non_null(strstr(p.rx[1].payload, "damping_Nspm=777,"));
    peer_close(&p);
    mqtt_stop(m);
    broker_stop(&b);
}

/* With no broker at all: disconnected, retrying; stop returns at once, also
 * in the middle of a long backoff. */
static void test_stop_with_broker_down(void **state)
{
    (void)state;
    int port = free_port();
    mqtt_config_t c = base_config(port);
    c.backoff_min_s = 30;
    c.backoff_max_s = 60;
    c.command_topic = "torsiond/r1/command";
    char why[512] = "";
    mqtt_t *m = mqtt_start(&c, NULL, why, sizeof why);
    assert_non_null(m);
    mqtt_stats_t st;
    assert_true(wait_stats(m, is_state, MQTT_DISCONNECTED, 5, NULL, &st));
    assert_int_equal(st.attempts, 1);
    assert_int_equal(st.connects, 0);
    assert_true(st.retry_in_s > 20 && st.retry_in_s <= 30);
    sleep_s(0.1);
    mqtt_stats_t st2;
    mqtt_stats(m, &st2);
    assert_true(st2.retry_in_s < st.retry_in_s - 0.05); /* counts down */
    assert_true(st.down_since > 0);
    char expect[64];
    snprintf(expect, sizeof expect, "connect to 127.0.0.1:%d: Connection refused", port);
    assert_string_equal(st.last_error, expect);
    mqtt_command_t cmd = {1, false, 0, 0, 0};
    assert_int_equal(mqtt_publish_command(m, &cmd), 0);
    double t0 = mono();
    mqtt_stop(m);
    double took = mono() - t0;
    print_message("stop with the broker down: %.1f ms\n", took * 1e3);
    assert_true(took < 0.5);
}

/* A listener that accepts TCP and never answers: the attempt is given up at
 * the connect timeout, and stop during an attempt is prompt. */
static void test_connect_timeout(void **state)
{
    (void)state;
    int s = socket(AF_INET, SOCK_STREAM, 0);
    assert_true(s >= 0);
    struct sockaddr_in a = {.sin_family = AF_INET, .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
    assert_int_equal(bind(s, (struct sockaddr *)&a, sizeof a), 0);
    assert_int_equal(listen(s, 8), 0);
    socklen_t len = sizeof a;
    assert_int_equal(getsockname(s, (struct sockaddr *)&a, &len), 0);
    mqtt_config_t c = base_config(ntohs(a.sin_port));
    c.connect_timeout_s = 0.3;
    char why[512] = "";
    mqtt_t *m = mqtt_start(&c, NULL, why, sizeof why);
    assert_non_null(m);
    mqtt_stats_t st;
    sleep_s(0.1);
    mqtt_stats(m, &st);
    assert_int_equal(st.state, MQTT_CONNECTING);
    assert_true(wait_stats(m, is_state, MQTT_DISCONNECTED, 5, NULL, &st));
    assert_non_null(strstr(st.last_error, "no CONNACK within 0.3 s"));
    /* stop in the middle of the next attempt */
    assert_true(wait_stats(m, is_state, MQTT_CONNECTING, 5, NULL, &st));
    double t0 = mono();
    mqtt_stop(m);
    assert_true(mono() - t0 < 0.5);
    close(s);
}

/* A broker with a password file: our credentials get in, wrong ones are a
 * reported refusal, retried. */
static void test_credentials(void **state)
{
    (void)state;
    NEED_BROKER();
    char passwd[256], cmdline[768], good[256], wrong[256];
    snprintf(passwd, sizeof passwd, "%s/broker.passwd", g_dir);
    unlink(passwd);
    snprintf(cmdline, sizeof cmdline,
             "mosquitto_passwd -b -c %s torsiond 's3cret:with colon' "
             ">>%s/passwd.log 2>&1",
             passwd, g_dir);
    if (system(cmdline) != 0) {
        print_message("test_credentials: mosquitto_passwd failed (see %s/passwd.log)\n", g_dir);
        fail();
    }
    char extra[512];
    snprintf(extra, sizeof extra, "allow_anonymous false\npassword_file %s", passwd);
    broker_t b;
    broker_start(&b, free_port(), extra);

    snprintf(good, sizeof good, "%s/creds-good", g_dir);
    write_file(good, "# the broker's user for torsiond\ntorsiond:s3cret:with colon\r\n", 0600);
    mqtt_config_t c = base_config(b.port);
    c.credentials_file = good;
    char why[512] = "";
    mqtt_t *m = mqtt_start(&c, NULL, why, sizeof why);
    assert_non_null(m);
    mqtt_stats_t st;
    assert_true(wait_stats(m, is_state, MQTT_CONNECTED, 5, NULL, &st));
    mqtt_stop(m);

    snprintf(wrong, sizeof wrong, "%s/creds-wrong", g_dir);
    write_file(wrong, "torsiond:guess\n", 0400);
    c.credentials_file = wrong;
    m = mqtt_start(&c, NULL, why, sizeof why);
    assert_non_null(m);
    assert_true(wait_stats(m, attempts_at_least, 2, 5, NULL, &st));
    assert_int_not_equal(st.state, MQTT_CONNECTED);
    assert_int_equal(st.connects, 0);
    print_message("wrong password: %s\n", st.last_error);
    assert_non_null(strstr(st.last_error, "the broker refused the connection"));
    assert_non_null(strstr(st.last_error, "not authorised"));
    mqtt_stop(m);

    c.credentials_file = NULL; /* anonymous: refused too */
    m = mqtt_start(&c, NULL, why, sizeof why);
    assert_non_null(m);
    assert_true(wait_stats(m, attempts_at_least, 2, 5, NULL, &st));
    assert_int_equal(st.connects, 0);
    assert_non_null(strstr(st.last_error, "not authorised"));
    mqtt_stop(m);
    broker_stop(&b);
}

/* TLS: the broker's certificate verified against the configured CA (and its
 * name, 127.0.0.1), ingest and commands over it; a CA that did not sign it
 * is a reported failure. */
static void test_tls(void **state)
{
    (void)state;
    NEED_BROKER();
    if (system("command -v openssl >/dev/null 2>&1") != 0) {
        print_message("test_tls: skipped: no openssl to make certificates "
                      "(scripts/deps.sh check installs it)\n");
        skip();
    }
    char cmdline[1024];
    const char *names[] = {"srv", "other", "client"};
    for (int i = 0; i < 3; i++) {
        snprintf(cmdline, sizeof cmdline,
                 "openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes "
                 "-keyout %s/%s.key -out %s/%s.crt -subj /CN=127.0.0.1 "
                 "-addext subjectAltName=IP:127.0.0.1 -days 2 >>%s/openssl.log 2>&1",
                 g_dir, names[i], g_dir, names[i], g_dir);
        if (system(cmdline) != 0) {
            snprintf(cmdline, sizeof cmdline, "%s/openssl.log", g_dir);
            print_log(cmdline);
            fail_msg("openssl could not make a certificate (%s/openssl.log)", g_dir);
        }
        snprintf(cmdline, sizeof cmdline, "%s/%s.key", g_dir, names[i]);
        assert_int_equal(chmod(cmdline, 0600), 0);
    }
    char extra[1024];
    snprintf(extra, sizeof extra,
             "allow_anonymous true\ncertfile %s/srv.crt\nkeyfile %s/srv.key\n"
             "cafile %s/client.crt\nrequire_certificate true",
             g_dir, g_dir, g_dir);
    broker_t b;
    broker_start(&b, free_port(), extra);

    char ca[256], cert[256], key[256], other[256];
    snprintf(ca, sizeof ca, "%s/srv.crt", g_dir);
    snprintf(cert, sizeof cert, "%s/client.crt", g_dir);
    snprintf(key, sizeof key, "%s/client.key", g_dir);
    snprintf(other, sizeof other, "%s/other.crt", g_dir);
    sink_t s = {.mu = PTHREAD_MUTEX_INITIALIZER};
    mqtt_handlers_t h = {sink_ingest, &s};
    mqtt_config_t c = base_config(b.port);
    c.tls_ca_file = ca;
    c.tls_cert_file = cert;
    c.tls_key_file = key;
    c.ingest_topic = "rig/r1/lp";
    c.command_topic = "torsiond/r1/command";
    char why[512] = "";
    mqtt_t *m = mqtt_start(&c, &h, why, sizeof why);
    assert_non_null(m);
    mqtt_stats_t st;
    if (!wait_stats(m, is_subscribed, 0, 5, NULL, &st)) {
        print_log(b.log);
        fail_msg("TLS: not connected: %s", st.last_error);
    }
    mqtt_command_t cmd = {1125, false, 1734000000.001, 12.5, 1734000000002000000};
    assert_int_equal(mqtt_publish_command(m, &cmd), 0);
    assert_true(wait_stats(m, cmds_out_at_least, 1, 5, NULL, &st));
    mqtt_stop(m);

    /* a CA that did not sign the broker's certificate */
    c.tls_ca_file = other;
    m = mqtt_start(&c, &h, why, sizeof why);
    assert_non_null(m);
    assert_true(wait_stats(m, attempts_at_least, 2, 5, NULL, &st));
    assert_int_equal(st.connects, 0);
    print_message("TLS with the wrong CA: %s\n", st.last_error);
    assert_non_null(strstr(st.last_error, "TLS"));
    assert_non_null(strstr(st.last_error, "certificate verify failed"));
    mqtt_stop(m);

    /* without a client certificate the broker (require_certificate) refuses */
    c.tls_ca_file = ca;
    c.tls_cert_file = c.tls_key_file = NULL;
    m = mqtt_start(&c, &h, why, sizeof why);
    assert_non_null(m);
    assert_true(wait_stats(m, attempts_at_least, 2, 5, NULL, &st));
    assert_int_equal(st.connects, 0);
    mqtt_stop(m);
    broker_stop(&b);
}

static int group_setup(void **state)
{
    (void)state;
    log_set_level(LOG_ERR);
    const char *tmp = getenv("TMPDIR") && getenv("TMPDIR")[0] ? getenv("TMPDIR") : "/tmp";
    snprintf(g_dir, sizeof g_dir, "%s/test_mqtt.XXXXXX", tmp);
    if (!mkdtemp(g_dir))
        return -1;
    const char *env = getenv("MOSQUITTO");
    const char *cands[] = {env, "/usr/sbin/mosquitto", "/usr/local/sbin/mosquitto"};
    for (size_t i = 0; i < 3 && !g_mosquitto[0]; i++)
        if (cands[i] && access(cands[i], X_OK) == 0)
            snprintf(g_mosquitto, sizeof g_mosquitto, "%s", cands[i]);
    if (!g_mosquitto[0]) {
        FILE *f = popen("command -v mosquitto 2>/dev/null", "r");
        char line[256] = "";
        if (f && fgets(line, sizeof line, f)) {
            line[strcspn(line, "\n")] = '\0';
            if (access(line, X_OK) == 0)
                snprintf(g_mosquitto, sizeof g_mosquitto, "%s", line);
        }
        if (f)
            pclose(f);
    }
    mosquitto_lib_init();
    return 0;
}

static int group_teardown(void **state)
{
    (void)state;
    mosquitto_lib_cleanup();
    char cmd[256];
    snprintf(cmd, sizeof cmd, "rm -rf '%s'", g_dir);
    return system(cmd) == 0 ? 0 : -1;
}

int main(void)
{
#define T(fn) cmocka_unit_test_teardown(fn, stop_leftover_brokers)
    const struct CMUnitTest tests[] = {
        T(test_names_and_defaults),    T(test_bad_config),
        T(test_bad_credentials_file),  T(test_ingest),
        T(test_command_and_status),    T(test_broker_down_and_back),
        T(test_stop_with_broker_down), T(test_connect_timeout),
        T(test_credentials),           T(test_tls),
    };
#undef T
    return cmocka_run_group_tests(tests, group_setup, group_teardown);
}
