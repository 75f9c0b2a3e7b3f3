/* torsion replay: batches published over MQTT 3.1.1 at QoS 1 with
 * libmosquitto (cli/replay.h), driven by mosquitto_loop on the command's one
 * thread; a message counts as acknowledged when its PUBACK comes. */
#include "replay.h"

#include <errno.h>
#include <limits.h>
#include <mosquitto.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "common/err.h"

#define MID_SLOTS      65536 /* message ids are 16-bit */
#define MAX_UNACKED    30000 /* published without PUBACK before publish waits */
#define MQTT_KEEPALIVE 60    /* s */

struct rp_mqtt {
    struct mosquitto *m;
    char where[300];
    char *topic;
    int connack; /* -1 waiting, else the CONNACK's code */
    bool lost;   /* the connection went down unasked */
    int lost_rc;
    unsigned long published, acked;
    unsigned long long acked_samples;
    uint32_t *samples; /* by message id: the samples of a message in flight */
};

static double mono(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static void on_connect(struct mosquitto *m, void *obj, int rc)
{
    (void)m;
    ((rp_mqtt_t *)obj)->connack = rc;
}

static void on_publish(struct mosquitto *m, void *obj, int mid)
{
    (void)m;
    rp_mqtt_t *q = obj;
    q->acked++;
    q->acked_samples += q->samples[(unsigned)mid % MID_SLOTS];
}

static void on_disconnect(struct mosquitto *m, void *obj, int rc)
{
    (void)m;
    rp_mqtt_t *q = obj;
    if (rc != 0) {
        q->lost = true;
        q->lost_rc = rc;
    }
}

/* One round of the connection's I/O, waiting at most ms. 0 or TD_EIO with why. */
static int service(rp_mqtt_t *q, int ms, char *why, size_t why_len)
{
    int rc = mosquitto_loop(q->m, ms, 1);
    if (rc == MOSQ_ERR_SUCCESS && !q->lost)
        return 0;
    if (rc == MOSQ_ERR_SUCCESS)
        rc = q->lost_rc;
    td_why(why, why_len, "mqtt %s: connection lost: %s", q->where,
           rc == MOSQ_ERR_ERRNO ? strerror(errno) : mosquitto_strerror(rc));
    q->lost = true;
    return TD_EIO;
}

rp_mqtt_t *rp_mqtt_open(const char *host, int port, const char *topic, double timeout_s, char *why,
                        size_t why_len)
{
    mosquitto_lib_init();
    rp_mqtt_t *q = calloc(1, sizeof *q);
    if (!q) {
        mosquitto_lib_cleanup();
        goto out_nomem;
    }
    snprintf(q->where, sizeof q->where, "%s:%d", host, port);
    q->topic = strdup(topic);
    q->samples = calloc(MID_SLOTS, sizeof *q->samples);
    q->connack = -1;
    char id[64];
    snprintf(id, sizeof id, "torsion-replay-%ld", (long)getpid());
    if (!q->topic || !q->samples || !(q->m = mosquitto_new(id, true, q)))
        goto out_free_client;
    mosquitto_int_option(q->m, MOSQ_OPT_PROTOCOL_VERSION, MQTT_PROTOCOL_V311);
    mosquitto_max_inflight_messages_set(q->m, 1000);
    mosquitto_connect_callback_set(q->m, on_connect);
    mosquitto_publish_callback_set(q->m, on_publish);
    mosquitto_disconnect_callback_set(q->m, on_disconnect);
    int rc = mosquitto_connect(q->m, host, port, MQTT_KEEPALIVE);
    if (rc != MOSQ_ERR_SUCCESS) {
        td_why(why, why_len, "mqtt %s: %s", q->where,
               rc == MOSQ_ERR_ERRNO ? strerror(errno) : mosquitto_strerror(rc));
        rp_mqtt_close(q);
        return NULL;
    }
    double deadline = mono() + timeout_s;
    while (q->connack < 0) {
        if (mono() > deadline) {
            td_why(why, why_len, "mqtt %s: no CONNACK within %g s", q->where, timeout_s);
            rp_mqtt_close(q);
            return NULL;
        }
        if (service(q, 100, why, why_len)) {
            rp_mqtt_close(q);
            return NULL;
        }
    }
    if (q->connack != 0) {
        td_why(why, why_len, "mqtt %s: the broker refused the connection: %s", q->where,
               mosquitto_connack_string(q->connack));
        rp_mqtt_close(q);
        return NULL;
    }
    return q;
out_free_client:
    rp_mqtt_close(q);
out_nomem:
    td_why(why, why_len, "out of memory");
    return NULL;
}

void rp_mqtt_close(rp_mqtt_t *q)
{
    if (!q)
        return;
    {
        if (q->m) {
            if (q->connack == 0 && !q->lost) {
                mosquitto_disconnect(q->m);
                for (int i = 0; i < 10 && mosquitto_loop(q->m, 10, 1) == MOSQ_ERR_SUCCESS; i++)
                    ;
            }
            mosquitto_destroy(q->m);
        }
        free(q->topic);
        free(q->samples);
        free(q);
    }
    mosquitto_lib_cleanup();
}

int rp_mqtt_publish(rp_mqtt_t *q, const char *payload, size_t len, size_t samples, char *why,
                    size_t why_len)
{
    if (len > 268435455u) { /* MQTT's remaining length */
        td_why(why, why_len, "mqtt: a message of %zu bytes is over MQTT's limit", len);
        return TD_ETOOBIG;
    }
    while (q->published - q->acked >= MAX_UNACKED)
        if (service(q, 100, why, why_len))
            return TD_EIO;
    int mid = 0;
    int rc = mosquitto_publish(q->m, &mid, q->topic, (int)len, payload, 1, false);
    if (rc != MOSQ_ERR_SUCCESS) {
        td_why(why, why_len, "mqtt %s: publish: %s", q->where,
               rc == MOSQ_ERR_ERRNO ? strerror(errno) : mosquitto_strerror(rc));
        return TD_EIO;
    }
    q->samples[(unsigned)mid % MID_SLOTS] = (uint32_t)samples;
    q->published++;
    return service(q, 0, why, why_len);
}

int rp_mqtt_idle(rp_mqtt_t *q, double s, const volatile int *stop, char *why, size_t why_len)
{
    double until = mono() + s;
    for (double left; !*stop && (left = until - mono()) > 0;)
        if (service(q, left > 0.1 ? 100 : (int)(left * 1e3) + 1, why, why_len))
            return TD_EIO;
    return 0;
}

int rp_mqtt_drain(rp_mqtt_t *q, double timeout_s, char *why, size_t why_len)
{
    double deadline = mono() + timeout_s;
    while (q->acked < q->published) {
        if (mono() > deadline) {
            td_why(why, why_len, "mqtt %s: %lu message(s) without PUBACK after %g s", q->where,
                   q->published - q->acked, timeout_s);
            return TD_EIO;
        }
        if (service(q, 50, why, why_len))
            return TD_EIO;
    }
    return 0;
}

unsigned long rp_mqtt_acked(const rp_mqtt_t *q, unsigned long long *samples)
{
    if (samples)
        *samples = q->acked_samples;
    return q->acked;
}
