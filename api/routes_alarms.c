/* Routes of the alarms: their states, their definitions, and an operator's
 * acknowledgement or shelving of one (rw token; the backend audits it and
 * answers once the audit row is committed). */
#include "api/internal.h"

#include <stdlib.h>
#include <string.h>

enum MHD_Result h_alarms(req_t *r)
{
    NOT_IMPLEMENTED(r, alarms_json);
    return reply_doc(r, 200, r->a->be.alarms_json(r->a->be.ctx), JSON_TYPE, "alarms");
}

enum MHD_Result h_alarms_config(req_t *r)
{
    NOT_IMPLEMENTED(r, alarms_config_json);
    return reply_doc(r, 200, r->a->be.alarms_config_json(r->a->be.ctx), JSON_TYPE,
                     "alarms/config");
}

/* POST /api/v1/alarms/{id}/ack and /api/v1/alarms/{id}/shelve: r->sub is
 * "{id}/ack" or "{id}/shelve". */
enum MHD_Result h_alarm_action(req_t *r)
{
    api_t *a = r->a;
    char id[SUB_MAX];
    const char *slash = strchr(r->sub, '/');
    if (!slash || slash == r->sub || strchr(slash + 1, '/') ||
        (strcmp(slash + 1, "ack") && strcmp(slash + 1, "shelve")))
        return reply_error(r, 404,
                           "/api/v1/alarms/%.80s: no such route (POST /api/v1/alarms/{id}/ack "
                           "or /api/v1/alarms/{id}/shelve)",
                           r->sub);
    memcpy(id, r->sub, (size_t)(slash - r->sub));
    id[slash - r->sub] = '\0';
    bool ack = !strcmp(slash + 1, "ack");
    api_error_t err;
    memset(&err, 0, sizeof err);
    char *doc = NULL;
    int rc;
    if (ack) {
        NOT_IMPLEMENTED(r, alarm_ack);
        rc = a->be.alarm_ack(a->be.ctx, id, &r->who, &doc, &err);
    } else {
        NOT_IMPLEMENTED(r, alarm_shelve);
        rc = a->be.alarm_shelve(a->be.ctx, id, buf_str(&r->body), &r->who, &doc, &err);
    }
    if (rc < 0)
        return reply_backend_error(r, rc, &err, ack ? "ack" : "shelve");
    return reply_doc(r, 200, doc, JSON_TYPE, ack ? "ack" : "shelve");
}
