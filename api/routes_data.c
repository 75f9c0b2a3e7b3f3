/* Routes of the stored data: history (JSON or CSV), events, audit. */
#include "api/internal.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api/query.h"
#include "common/err.h"

enum MHD_Result h_history(req_t *r)
{
    api_t *a = r->a;
    static const char *const keys[] = {"channels", "from", "to", "points", "format", NULL};
    query_t q;
    enum MHD_Result ret;
    if (!query_read(r, &q, keys, &ret))
        return ret;
    api_history_req_t h;
    char *names = NULL, why[256];
    int rc = query_history(&q, &h, &names, why, sizeof why);
    if (rc) {
        free(names);
        return reply_error(r, rc == TD_ENOMEM ? 500 : 400, "%s", why);
    }
    if (!a->be.history) {
        free(names);
        return reply_error(r, 501, "history: not provided by this daemon");
    }
    api_error_t err;
    memset(&err, 0, sizeof err);
    char *doc = a->be.history(a->be.ctx, &h, &err);
    free(names);
    if (!doc) {
        if (err.rc == 0 && !err.message[0])
            return reply_error(r, 500, "history: internal error in the daemon");
        return reply_backend_error(r, TD_EIO, &err, "history");
    }
    if (!h.csv)
        return reply_doc(r, 200, doc, JSON_TYPE, "history");
    char name[96];
    query_history_filename(&h, name, sizeof name);
    char disp[128];
    snprintf(disp, sizeof disp, "attachment; filename=\"%s\"", name);
    struct MHD_Response *resp = text_response(doc, strlen(doc));
    if (resp)
        MHD_add_response_header(resp, "Content-Disposition", disp);
    return send_response(r, 200, resp, "text/csv; charset=utf-8", CACHE_NO_STORE);
}

enum MHD_Result h_events(req_t *r)
{
    static const char *const keys[] = {"after", "before", "limit", "kind", "from", "to", "order",
                                       NULL};
    query_t q;
    enum MHD_Result ret;
    if (!query_read(r, &q, keys, &ret))
        return ret;
    api_events_req_t e;
    char *kinds = NULL, why[256];
    int rc = query_events(&q, &e, &kinds, why, sizeof why);
    if (rc) {
        free(kinds);
        return reply_error(r, rc == TD_ENOMEM ? 500 : 400, "%s", why);
    }
    if (!r->a->be.events_json) {
        free(kinds);
        return reply_error(r, 501, "events: not provided by this daemon");
    }
    char *doc = r->a->be.events_json(r->a->be.ctx, &e);
    free(kinds);
    return reply_doc(r, 200, doc, JSON_TYPE, "events");
}

/* audit: ?after=ID&limit=N, oldest first */
enum MHD_Result h_audit(req_t *r)
{
    static const char *const keys[] = {"after", "limit", NULL};
    query_t q;
    enum MHD_Result ret;
    if (!query_read(r, &q, keys, &ret))
        return ret;
    long after;
    int limit;
    char why[128];
    if (query_list(&q, &after, &limit, why, sizeof why))
        return reply_error(r, 400, "%s", why);
    if (!r->a->be.audit_json)
        return reply_error(r, 501, "audit: not provided by this daemon");
    return reply_doc(r, 200, r->a->be.audit_json(r->a->be.ctx, after, limit), JSON_TYPE, "audit");
}
