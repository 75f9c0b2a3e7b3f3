/* The daemon's MQTT: the mqtt_* configuration keys onto the client of
 * daemon/mqtt.h, its ingest messages into the rig's hub (queued, never
 * waited for, as UDP datagrams are), the command out's commands onto the
 * command topic (on cmdout's sender thread, never the engine's) and the
 * status document onto the status topic (the caller's 1 Hz). The command and
 * status topics work in both modes (the simulation's command and status over
 * MQTT), the ingest topic in rig mode only (docs/rig.md, "MQTT in the
 * daemon"). */
#ifndef TORSION_MQTTD_H
#define TORSION_MQTTD_H

#include <stddef.h>

#include "daemon/config.h"
#include "daemon/engine.h"
#include "daemon/mqtt.h"
#include "daemon/rig.h"

/* c's mqtt_* keys as the client's configuration: strings point into c
 * (which must outlive *out), "" as NULL; formats as config_check has
 * checked them. Pure. */
void mqttd_config(const config_t *c, mqtt_config_t *out);

/* A start's check, without connecting (preflight_run, --check-config):
 * nothing when MQTT is off (config_mqtt_on), else mqtt_check of
 * mqttd_config(c) (ranges, topics, the credentials file read and its mode
 * and owner checked, the TLS files). 0 or TD_EINVAL with why naming the key
 * ("mqtt_credentials_file: /etc/torsiond/mqtt: permissions 0644 are too
 * open ..."). */
int mqttd_check(const config_t *c, char *why, size_t why_len);

typedef struct mqttd mqttd_t;

/* The daemon's MQTT part, the client not yet started (cmdout takes
 * mqttd_on_command with it as its hook before the hub exists). c's keys are
 * copied. NULL when out of memory. */
mqttd_t *mqttd_create(const config_t *c);

/* Starts the client: hub (borrowed until mqttd_destroy) takes the ingest
 * messages; NULL when there is no ingest topic. Returns 0 or a negative
 * code with why (mqtt_start's). */
int mqttd_start(mqttd_t *d, rig_t *hub, char *why, size_t why_len);

/* cmdout_hook_fn (ctx: the mqttd_t): hands the command to the command topic
 * (mqtt_publish_command, one-deep, never waits); nothing before mqttd_start,
 * after mqttd_destroy began, or without a command topic. cmdout's sender
 * thread. */
void mqttd_on_command(void *ctx, const engine_command_t *c, const char *line, size_t len);

/* Hands json (NUL-terminated, copied) to the status topic; nothing without a
 * status topic or a client. Any thread but the engine's (it allocates). */
void mqttd_publish_status(mqttd_t *d, const char *json);

/* Whether a status topic is configured. */
bool mqttd_has_status(const mqttd_t *d);

/* The client's state and counters (mqtt_stats; before mqttd_start: state
 * disconnected, zeros), and where it connects ("host:port"). Any thread. */
void mqttd_stats(mqttd_t *d, mqtt_stats_t *st, char *broker, size_t broker_len);

/* The three topics ("" when not set). */
const char *mqttd_topic(const mqttd_t *d, int which); /* 0 ingest, 1 command, 2 status */

/* Stops the client (mqtt_stop: DISCONNECT, at most 1 s) before the hub it
 * feeds is destroyed: a hook call under way is waited for, later ones do
 * nothing. NULL accepted. */
void mqttd_stop(mqttd_t *d);

/* mqttd_stop, then frees: after cmdout_stop (the hook's ctx). NULL accepted. */
void mqttd_destroy(mqttd_t *d);

#endif
