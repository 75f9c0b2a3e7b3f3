/* Routes of rig mode: POST /api/v1/ingest (a batch of measurements,
 * answered once it is committed) and GET /api/v1/command (the damping
 * command of the latest period). The daemon parses and stores; this file
 * reads the request and maps the verdict to HTTP (docs/api.md). */
#include "api/internal.h"

#include <stdlib.h>
#include <string.h>

#include "api/query.h"
#include "common/err.h"

enum MHD_Result h_ingest(req_t *r)
{
    api_t *a = r->a;
    static const char *const keys[] = {"precision", NULL};
    query_t q;
    enum MHD_Result ret;
    if (!query_read(r, &q, keys, &ret))
        return ret;
    NOT_IMPLEMENTED(r, ingest);
    const char *ctype =
        MHD_lookup_connection_value(r->conn, MHD_HEADER_KIND, MHD_HTTP_HEADER_CONTENT_TYPE);
    api_error_t err;
    memset(&err, 0, sizeof err);
    char *doc = NULL;
    int rc = a->be.ingest(a->be.ctx, buf_str(&r->body), r->body.len, ctype,
                          query_get(&q, "precision"), &r->who, &doc, &err);
    if (rc < 0) {
        free(doc);
        return reply_backend_error(r, rc, &err, "ingest");
    }
    return reply_doc(r, 200, doc, JSON_TYPE, "ingest");
}

enum MHD_Result h_command(req_t *r)
{
    NOT_IMPLEMENTED(r, command_json);
    return reply_doc(r, 200, r->a->be.command_json(r->a->be.ctx), JSON_TYPE, "command");
}
