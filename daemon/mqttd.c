/* The daemon's MQTT (daemon/mqttd.h): the configuration mapped onto the
 * client, the ingest handler into the hub, the command hook and the status
 * hand-over, and a mutex that keeps the hook off a client being stopped. */
#include "daemon/mqttd.h"

#include <math.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/err.h"

struct mqttd {
    config_t cfg; /* the keys, copied: mqtt_config_t points into it */
    mqtt_config_t mc;
    rig_t *hub;            /* borrowed; NULL: no ingest topic */
    ingest_batch_t batch;  /* the client thread's scratch for rig_ingest */
    pthread_mutex_t mu;    /* guards client against mqttd_stop while the hook or status use it */
    mqtt_t *client;        /* NULL before mqttd_start and after mqttd_stop */
};

static const char *opt(const char *s)
{
    return s[0] ? s : NULL;
}

void mqttd_config(const config_t *c, mqtt_config_t *m)
{
    mqtt_config_default(m);
    m->host = c->mqtt_host;
    m->port = c->mqtt_port;
    m->client_id = opt(c->mqtt_client_id);
    m->credentials_file = opt(c->mqtt_credentials_file);
    m->keepalive_s = c->mqtt_keepalive_s;
    m->connect_timeout_s = c->mqtt_connect_timeout_s;
    m->ingest_topic = opt(c->mqtt_ingest_topic);
    m->ingest_qos = c->mqtt_ingest_qos;
    (void)mqtt_format_parse(c->mqtt_ingest_format, &m->ingest_format); /* config_check's */
    m->command_topic = opt(c->mqtt_command_topic);
    (void)mqtt_format_parse(c->mqtt_command_format, &m->command_format);
    m->max_inflight = c->mqtt_max_inflight;
    m->status_topic = opt(c->mqtt_status_topic);
    m->status_qos = c->mqtt_status_qos;
    m->backoff_min_s = c->mqtt_backoff_min_s;
    m->backoff_max_s = c->mqtt_backoff_max_s;
    m->tls_ca_file = opt(c->mqtt_tls_ca_file);
    m->tls_cert_file = opt(c->mqtt_tls_cert_file);
    m->tls_key_file = opt(c->mqtt_tls_key_file);
}

int mqttd_check(const config_t *c, char *why, size_t why_len)
{
    if (!config_mqtt_on(c))
        return 0;
    mqtt_config_t m;
    mqttd_config(c, &m);
    return mqtt_check(&m, m.ingest_topic != NULL, why, why_len);
}

mqttd_t *mqttd_create(const config_t *c)
{
    mqttd_t *d = calloc(1, sizeof *d);
    if (!d)
        return NULL;
    d->cfg = *c;
    mqttd_config(&d->cfg, &d->mc);
    d->batch = (ingest_batch_t)INGEST_BATCH_INIT;
    pthread_mutex_init(&d->mu, NULL);
    return d;
}

static double unix_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* mqtt_ingest_fn: one message, one batch, queued to storage like a UDP
 * datagram (line protocol's stamps in ns, InfluxDB's default). The client
 * counts and logs (rate-limited) a refusal; the hub counts it by reason. */
static int on_ingest(void *ctx, const char *topic, const char *payload, size_t len,
                     mqtt_format_t format, char *why, size_t why_len)
{
    (void)topic;
    mqttd_t *d = ctx;
    return rig_ingest(d->hub, format == MQTT_FORMAT_JSON ? INGEST_JSON : INGEST_LP, payload, len,
                      INGEST_NS, unix_now(), false, &d->batch, NULL, why, why_len);
}

int mqttd_start(mqttd_t *d, rig_t *hub, char *why, size_t why_len)
{
    d->hub = hub;
    mqtt_handlers_t h = {.ingest = d->mc.ingest_topic ? on_ingest : NULL, .ctx = d};
    mqtt_t *m = mqtt_start(&d->mc, &h, why, why_len);
    if (!m)
        return TD_EINVAL;
    pthread_mutex_lock(&d->mu);
    d->client = m;
    pthread_mutex_unlock(&d->mu);
    return 0;
}

void mqttd_on_command(void *ctx, const engine_command_t *c, const char *line, size_t len)
{
    (void)line, (void)len;
    mqttd_t *d = ctx;
    if (!d->mc.command_topic)
        return;
    /* the command's own time, as in the datagram: whole seconds and the rest apart */
    double sec = floor(c->t);
    mqtt_command_t cmd = {.damping_Nspm = c->damping_Nspm,
                          .fallback = c->fallback,
                          .sample_t = c->sample_t,
                          .ctl_t = c->ctl_t,
                          .t_ns = (long long)sec * 1000000000LL + llround((c->t - sec) * 1e9)};
    pthread_mutex_lock(&d->mu);
    if (d->client)
        (void)mqtt_publish_command(d->client, &cmd); /* never waits; a refusal is a NaN damping */
    pthread_mutex_unlock(&d->mu);
}

void mqttd_publish_status(mqttd_t *d, const char *json)
{
    if (!d || !d->mc.status_topic || !json)
        return;
    pthread_mutex_lock(&d->mu);
    if (d->client)
        (void)mqtt_publish_status(d->client, json); /* too big or no memory: counted nowhere */
    pthread_mutex_unlock(&d->mu);
}

bool mqttd_has_status(const mqttd_t *d)
{
    return d && d->mc.status_topic;
}

void mqttd_stats(mqttd_t *d, mqtt_stats_t *st, char *broker, size_t broker_len)
{
    pthread_mutex_lock(&d->mu);
    mqtt_stats(d->client, st); /* NULL: disconnected, zeros */
    pthread_mutex_unlock(&d->mu);
    if (broker)
        snprintf(broker, broker_len, strchr(d->mc.host, ':') ? "[%s]:%d" : "%s:%d", d->mc.host,
                 d->mc.port);
}

const char *mqttd_topic(const mqttd_t *d, int which)
{
    const char *t = which == 0 ? d->mc.ingest_topic
                    : which == 1 ? d->mc.command_topic
                                 : d->mc.status_topic;
    return t ? t : "";
}

void mqttd_stop(mqttd_t *d)
{
    if (!d)
        return;
    pthread_mutex_lock(&d->mu);
    mqtt_t *m = d->client;
    d->client = NULL;
    pthread_mutex_unlock(&d->mu);
    mqtt_stop(m); /* joins the client thread: no ingest handler runs after this */
    ingest_batch_free(&d->batch);
}

void mqttd_destroy(mqttd_t *d)
{
    if (!d)
        return;
    mqttd_stop(d);
    pthread_mutex_destroy(&d->mu);
    free(d);
}
