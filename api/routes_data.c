/* Routes of the stored data: history (JSON or CSV), events, audit. */
#include "api/internal.h"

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
    return reply_doc(r, 200, doc, h.csv ? "text/csv; charset=utf-8" : JSON_TYPE, "history");
}

/* events and audit: ?after=ID&limit=N */
static enum MHD_Result list_route(req_t *r, char *(*fn)(void *, long, int), const char *what)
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
    if (!fn)
        return reply_error(r, 501, "%s: not provided by this daemon", what);
    return reply_doc(r, 200, fn(r->a->be.ctx, after, limit), JSON_TYPE, what);
}

enum MHD_Result h_events(req_t *r)
{
    return list_route(r, r->a->be.events_json, "events");
}

enum MHD_Result h_audit(req_t *r)
{
    return list_route(r, r->a->be.audit_json, "audit");
}
