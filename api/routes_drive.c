/* Routes of the drive itself: status, channels, the model's modes, the
 * setpoints (ETag, If-Match, If-None-Match) and the scenario. */
#include "api/internal.h"

#include <stdlib.h>
#include <string.h>

enum MHD_Result h_status(req_t *r)
{
    NOT_IMPLEMENTED(r, status_json);
    return reply_doc(r, 200, r->a->be.status_json(r->a->be.ctx), JSON_TYPE, "status");
}

enum MHD_Result h_channels(req_t *r)
{
    NOT_IMPLEMENTED(r, channels_json);
    return reply_doc(r, 200, r->a->be.channels_json(r->a->be.ctx), JSON_TYPE, "channels");
}

enum MHD_Result h_eigen(req_t *r)
{
    NOT_IMPLEMENTED(r, eigen_json);
    return reply_doc(r, 200, r->a->be.eigen_json(r->a->be.ctx), JSON_TYPE, "eigen");
}

/* true when the If-None-Match header lists etag (or is "*") */
static bool etag_matches(const char *header, const char *etag)
{
    if (!header || !etag[0])
        return false;
    size_t el = strlen(etag);
    const char *p = header;
    while (*p) {
        while (*p == ' ' || *p == '\t' || *p == ',')
            p++;
        const char *s = p;
        while (*p && *p != ',')
            p++;
        const char *e = p;
        while (e > s && (e[-1] == ' ' || e[-1] == '\t'))
            e--;
        if ((size_t)(e - s) == 1 && *s == '*')
            return true;
        if (e - s >= 2 && s[0] == 'W' && s[1] == '/')
            s += 2; /* weak comparison, RFC 9110 section 13.1.2 */
        if ((size_t)(e - s) == el && memcmp(s, etag, el) == 0)
            return true;
    }
    return false;
}

enum MHD_Result h_setpoints_get(req_t *r)
{
    NOT_IMPLEMENTED(r, setpoints_json);
    char etag[ETAG_MAX] = "";
    char *doc = r->a->be.setpoints_json(r->a->be.ctx, etag, sizeof etag);
    etag[sizeof etag - 1] = '\0';
    if (!doc)
        return reply_error(r, 500, "setpoints: internal error in the daemon");
    const char *inm =
        MHD_lookup_connection_value(r->conn, MHD_HEADER_KIND, MHD_HTTP_HEADER_IF_NONE_MATCH);
    struct MHD_Response *resp;
    unsigned status = 200;
    if (etag_matches(inm, etag)) {
        free(doc);
        status = 304;
        resp = static_response("");
    } else {
        resp = text_response(doc, strlen(doc));
    }
    if (resp && etag[0])
        MHD_add_response_header(resp, MHD_HTTP_HEADER_ETAG, etag);
    return send_response(r, status, resp, status == 200 ? JSON_TYPE : NULL, CACHE_NO_STORE);
}

enum MHD_Result h_setpoints_schema(req_t *r)
{
    NOT_IMPLEMENTED(r, setpoints_schema_json);
    return reply_doc(r, 200, r->a->be.setpoints_schema_json(r->a->be.ctx), JSON_TYPE,
                     "setpoints/schema");
}

enum MHD_Result h_setpoints_put(req_t *r)
{
    api_t *a = r->a;
    NOT_IMPLEMENTED(r, setpoints_put);
    api_error_t err;
    memset(&err, 0, sizeof err);
    char etag[ETAG_MAX] = "";
    const char *im =
        MHD_lookup_connection_value(r->conn, MHD_HEADER_KIND, MHD_HTTP_HEADER_IF_MATCH);
    int rc =
        a->be.setpoints_put(a->be.ctx, buf_str(&r->body), im, &r->who, etag, sizeof etag, &err);
    etag[sizeof etag - 1] = '\0';
    if (rc < 0)
        return reply_backend_error(r, rc, &err, "setpoints");
    /* answer with the state now in force and its own ETag */
    char etag2[ETAG_MAX] = "";
    char *doc = a->be.setpoints_json ? a->be.setpoints_json(a->be.ctx, etag2, sizeof etag2) : NULL;
    etag2[sizeof etag2 - 1] = '\0';
    if (!doc)
        doc = strdup("{\"ok\":true}");
    struct MHD_Response *resp = doc ? text_response(doc, strlen(doc)) : NULL;
    const char *tag = etag2[0] ? etag2 : etag;
    if (resp && tag[0])
        MHD_add_response_header(resp, MHD_HTTP_HEADER_ETAG, tag);
    return send_response(r, 200, resp, JSON_TYPE, CACHE_NO_STORE);
}

enum MHD_Result h_scenario(req_t *r)
{
    api_t *a = r->a;
    NOT_IMPLEMENTED(r, scenario_post);
    api_error_t err;
    memset(&err, 0, sizeof err);
    int rc = a->be.scenario_post(a->be.ctx, buf_str(&r->body), &r->who, &err);
    if (rc < 0)
        return reply_backend_error(r, rc, &err, "scenario");
    /* 0: queued for the engine (202); > 0: already in force (200) */
    return send_response(r, rc > 0 ? 200 : 202, static_response("{\"ok\":true}"), JSON_TYPE,
                         CACHE_NO_STORE);
}
