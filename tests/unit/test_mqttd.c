/* The daemon's MQTT (daemon/mqttd): the mqtt_* keys onto mqtt_config_t, the
 * preflight's check (off without a topic; the key named), and the command
 * hook and status hand-over before, during and after the client's life,
 * against a port where no broker listens (the broker-backed flow is
 * tests/cli/test_rig_mqtt.sh's). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <math.h>
#include <netinet/in.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "common/err.h"
#include "daemon/mqttd.h"

static config_t rig_config(void)
{
    config_t c;
    config_default(&c);
    snprintf(c.source, sizeof c.source, "rig");
    return c;
}

/* A loopback port where nothing listens (bound, then closed). */
static int dead_port(void)
{
    int s = socket(AF_INET, SOCK_STREAM, 0);
    struct sockaddr_in a = {.sin_family = AF_INET, .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
    socklen_t l = sizeof a;
    assert_int_equal(bind(s, (struct sockaddr *)&a, sizeof a), 0);
    assert_int_equal(getsockname(s, (struct sockaddr *)&a, &l), 0);
    close(s);
    return ntohs(a.sin_port);
}

static void test_config_mapping(void **state)
{
    (void)state;
    config_t c = rig_config();
    mqtt_config_t m;
    mqttd_config(&c, &m); /* nothing set: the client's defaults, no topics */
    mqtt_config_t d;
    mqtt_config_default(&d);
    assert_string_equal(m.host, d.host);
    assert_int_equal(m.port, d.port);
    assert_null(m.client_id);
    assert_null(m.credentials_file);
    assert_null(m.ingest_topic);
    assert_null(m.command_topic);
    assert_null(m.status_topic);
    assert_null(m.tls_ca_file);
    assert_int_equal(m.ingest_format, MQTT_FORMAT_AUTO);
    assert_int_equal(m.command_format, MQTT_FORMAT_LP);

    snprintf(c.mqtt_host, sizeof c.mqtt_host, "::1");
    c.mqtt_port = 8883;
    snprintf(c.mqtt_client_id, sizeof c.mqtt_client_id, "r1");
    snprintf(c.mqtt_ingest_topic, sizeof c.mqtt_ingest_topic, "rig/#");
    snprintf(c.mqtt_ingest_format, sizeof c.mqtt_ingest_format, "json");
    snprintf(c.mqtt_command_topic, sizeof c.mqtt_command_topic, "t/c");
    snprintf(c.mqtt_command_format, sizeof c.mqtt_command_format, "json");
    snprintf(c.mqtt_status_topic, sizeof c.mqtt_status_topic, "t/s");
    c.mqtt_ingest_qos = 1;
    c.mqtt_status_qos = 1;
    c.mqtt_max_inflight = 7;
    c.mqtt_keepalive_s = 9;
    c.mqtt_connect_timeout_s = 1.5;
    c.mqtt_backoff_min_s = 0.2;
    c.mqtt_backoff_max_s = 2;
    mqttd_config(&c, &m);
    assert_string_equal(m.host, "::1");
    assert_int_equal(m.port, 8883);
    assert_string_equal(m.client_id, "r1");
    assert_string_equal(m.ingest_topic, "rig/#");
    assert_int_equal(m.ingest_format, MQTT_FORMAT_JSON);
    assert_string_equal(m.command_topic, "t/c");
    assert_int_equal(m.command_format, MQTT_FORMAT_JSON);
    assert_string_equal(m.status_topic, "t/s");
    assert_int_equal(m.ingest_qos, 1);
    assert_int_equal(m.status_qos, 1);
    assert_int_equal(m.max_inflight, 7);
    assert_int_equal(m.keepalive_s, 9);
    assert_true(m.connect_timeout_s == 1.5 && m.backoff_min_s == 0.2 && m.backoff_max_s == 2);
}

static void test_check(void **state)
{
    (void)state;
    char why[512] = "";
    config_t c = rig_config();
    c.mqtt_port = 70000; /* MQTT off: its keys are not the start's concern */
    assert_int_equal(mqttd_check(&c, why, sizeof why), 0);
    snprintf(c.mqtt_status_topic, sizeof c.mqtt_status_topic, "t/s");
    assert_int_equal(mqttd_check(&c, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "mqtt_port: 70000 is out of [1, 65535]");
    c.mqtt_port = 1883;
    assert_int_equal(mqttd_check(&c, why, sizeof why), 0);
    /* the ingest topic is checked as a subscription with its handler */
    snprintf(c.mqtt_ingest_topic, sizeof c.mqtt_ingest_topic, "rig/#/x");
    assert_int_equal(mqttd_check(&c, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "mqtt_ingest_topic: \"rig/#/x\" is not a valid subscription"));
    snprintf(c.mqtt_ingest_topic, sizeof c.mqtt_ingest_topic, "rig/#");
    assert_int_equal(mqttd_check(&c, why, sizeof why), 0);
    /* the credentials file: read, its mode checked */
    char dir[] = "/tmp/test_mqttd.XXXXXX";
    assert_non_null(mkdtemp(dir));
    snprintf(c.mqtt_credentials_file, sizeof c.mqtt_credentials_file, "%s/creds", dir);
    FILE *f = fopen(c.mqtt_credentials_file, "w");
    assert_non_null(f);
    fputs("torsiond:secret\n", f);
    fclose(f);
    chmod(c.mqtt_credentials_file, 0644);
    assert_int_equal(mqttd_check(&c, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "mqtt_credentials_file: "));
    assert_non_null(strstr(why, "permissions 0644 are too open"));
    chmod(c.mqtt_credentials_file, 0600);
    assert_int_equal(mqttd_check(&c, why, sizeof why), 0);
    unlink(c.mqtt_credentials_file);
    assert_int_equal(mqttd_check(&c, why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "No such file or directory"));
    rmdir(dir);
}

static engine_command_t command(uint64_t seq, double damping)
{
    return (engine_command_t){.seq = seq,
                              .t = 1734000000.002,
                              .damping_Nspm = damping,
                              .fallback = false,
                              .sample_t = 1734000000.001,
                              .ctl_t = 12.5};
}

static bool wait_state(mqttd_t *d, mqtt_state_t want, mqtt_stats_t *st)
{
    for (int i = 0; i < 500; i++) {
        mqttd_stats(d, st, NULL, 0);
        if (st->state == want && st->attempts > 0)
            return true;
        struct timespec ts = {0, 10000000};
        nanosleep(&ts, NULL);
    }
    return false;
}

/* The hook and the status before the client starts, while its broker is
 * down (the one-deep slot: the newest command waits, the others count as
 * dropped) and after it stopped: never a wait, a crash or a count. */
static void test_hook_and_status(void **state)
{
    (void)state;
    config_t c = rig_config();
    c.mqtt_port = dead_port();
    c.mqtt_backoff_min_s = 0.05;
    c.mqtt_backoff_max_s = 0.1;
    snprintf(c.mqtt_command_topic, sizeof c.mqtt_command_topic, "t/c");
    mqttd_t *d = mqttd_create(&c);
    assert_non_null(d);
    assert_false(mqttd_has_status(d));
    assert_string_equal(mqttd_topic(d, 0), "");
    assert_string_equal(mqttd_topic(d, 1), "t/c");
    assert_string_equal(mqttd_topic(d, 2), "");
    mqtt_stats_t st;
    char broker[300];
    mqttd_stats(d, &st, broker, sizeof broker);
    assert_int_equal(st.state, MQTT_DISCONNECTED);
    assert_int_equal(st.attempts, 0);
    char want[64];
    snprintf(want, sizeof want, "127.0.0.1:%d", c.mqtt_port);
    assert_string_equal(broker, want);
    engine_command_t cmd = command(1, 1125);
    mqttd_on_command(d, &cmd, "", 0); /* no client yet: nothing */
    mqttd_publish_status(d, "{}");    /* no status topic: nothing */

    char why[256] = "";
    assert_int_equal(mqttd_start(d, NULL, why, sizeof why), 0);
    assert_true(wait_state(d, MQTT_DISCONNECTED, &st));
    assert_non_null(strstr(st.last_error, "Connection refused"));
    for (uint64_t i = 2; i <= 4; i++) {
        cmd = command(i, 1000 + (double)i);
        mqttd_on_command(d, &cmd, "", 0);
    }
    cmd = command(5, NAN); /* refused by the client: not a command, not counted */
    mqttd_on_command(d, &cmd, "", 0);
    mqttd_stats(d, &st, NULL, 0);
    assert_int_equal(st.cmds_dropped, 2); /* of three, the newest waits */
    assert_int_equal(st.cmds_out, 0);

    mqttd_stop(d);
    mqttd_stats(d, &st, NULL, 0);
    assert_int_equal(st.state, MQTT_DISCONNECTED);
    assert_int_equal(st.cmds_dropped, 0); /* no client: zeros */
    cmd = command(6, 1125);
    mqttd_on_command(d, &cmd, "", 0); /* after the stop: nothing */
    mqttd_destroy(d);
    mqttd_stop(NULL);
    mqttd_destroy(NULL);
    mqttd_publish_status(NULL, "{}");
    assert_false(mqttd_has_status(NULL));

    /* a status topic: the document is handed over; a v6 broker is shown in brackets */
    c = rig_config();
    snprintf(c.mqtt_host, sizeof c.mqtt_host, "::1");
    c.mqtt_port = dead_port();
    snprintf(c.mqtt_status_topic, sizeof c.mqtt_status_topic, "t/s");
    d = mqttd_create(&c);
    assert_true(mqttd_has_status(d));
    mqttd_stats(d, &st, broker, sizeof broker);
    snprintf(want, sizeof want, "[::1]:%d", c.mqtt_port);
    assert_string_equal(broker, want);
    assert_int_equal(mqttd_start(d, NULL, why, sizeof why), 0);
    mqttd_publish_status(d, "{\"a\":1}");
    mqttd_publish_status(d, "{\"a\":2}");
    mqttd_stats(d, &st, NULL, 0);
    assert_int_equal(st.status_dropped, 1);
    cmd = command(1, 1125);
    mqttd_on_command(d, &cmd, "", 0); /* no command topic: nothing */
    mqttd_stats(d, &st, NULL, 0);
    assert_int_equal(st.cmds_dropped, 0);
    mqttd_destroy(d);

    /* a bad configuration: mqtt_start's refusal, named */
    c = rig_config();
    c.mqtt_keepalive_s = 1;
    snprintf(c.mqtt_status_topic, sizeof c.mqtt_status_topic, "t/s");
    d = mqttd_create(&c);
    assert_int_equal(mqttd_start(d, NULL, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "mqtt_keepalive_s: 1 is out of [5, 65535]");
    mqttd_destroy(d);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_config_mapping),
        cmocka_unit_test(test_check),
        cmocka_unit_test(test_hook_and_status),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
