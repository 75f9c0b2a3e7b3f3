/* Answers of the HTTP API: the headers every response carries, the JSON
 * error body, the backend's verdicts, and the counters of what was sent. */
#include "api/internal.h"

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

const double api_lat_le[N_LAT] = {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025,
                                  0.05,   0.1,   0.25,   0.5,   1.0,  2.5};

/* HTTP status -> error code of the JSON error body. */
#define API_STATUS_MAP(XX)                                                                         \
    XX(400, "bad_request")                                                                         \
    XX(401, "unauthorized")                                                                        \
    XX(403, "forbidden")                                                                           \
    XX(404, "not_found")                                                                           \
    XX(405, "method_not_allowed")                                                                  \
    XX(409, "conflict")                                                                            \
    XX(412, "precondition_failed")                                                                 \
    XX(413, "payload_too_large")                                                                   \
    XX(415, "unsupported_media_type")                                                              \
    XX(422, "unprocessable_entity")                                                                \
    XX(428, "precondition_required")                                                               \
    XX(429, "too_many_requests")                                                                   \
    XX(500, "internal")                                                                            \
    XX(501, "not_implemented")                                                                     \
    XX(503, "unavailable")                                                                         \
    XX(507, "insufficient_storage")

static const char *code_of_status(int status)
{
    switch (status) {
#define XX(st, code)                                                                               \
    case st:                                                                                       \
        return code;
        API_STATUS_MAP(XX)
#undef XX
    default:
        return status >= 500 ? "internal" : "bad_request";
    }
}

void count_response(api_t *a, unsigned status, double t0)
{
    if (status < 600)
        atomic_fetch_add(&a->by_code[status], 1);
    if (t0 > 0) {
        double dt = api_mono_now() - t0;
        if (dt < 0)
            dt = 0;
        int i = 0;
        while (i < N_LAT && dt > api_lat_le[i])
            i++;
        atomic_fetch_add(&a->lat[i], 1);
        atomic_fetch_add(&a->lat_sum_us, (unsigned long long)(dt * 1e6 + 0.5));
    }
}

/* Adds the headers every response carries, queues it, counts it, and
 * releases our reference. resp may be NULL (out of memory): the connection
 * is then closed. */
enum MHD_Result send_response(req_t *r, unsigned status, struct MHD_Response *resp,
                              const char *ctype, enum cache_kind cache)
{
    if (!resp)
        return MHD_NO;
    conn_reached(r->a, r->conn); /* answered: no deadline for this request any more */
    if (ctype)
        MHD_add_response_header(resp, MHD_HTTP_HEADER_CONTENT_TYPE, ctype);
    MHD_add_response_header(resp, MHD_HTTP_HEADER_CACHE_CONTROL,
                            cache == CACHE_NO_STORE ? "no-store" : "no-cache");
    MHD_add_response_header(resp, "X-Content-Type-Options", "nosniff");
    MHD_add_response_header(resp, "X-Frame-Options", "DENY");
    MHD_add_response_header(resp, "Referrer-Policy", "no-referrer");
    enum MHD_Result ret = MHD_queue_response(r->conn, status, resp);
    MHD_destroy_response(resp);
    if (ret == MHD_YES)
        count_response(r->a, status, r->t0);
    return ret;
}

/* Response owning text (malloc'd); frees it on failure. */
struct MHD_Response *text_response(char *text, size_t len)
{
    struct MHD_Response *resp = MHD_create_response_from_buffer(len, text, MHD_RESPMEM_MUST_FREE);
    if (!resp)
        free(text);
    return resp;
}

struct MHD_Response *static_response(const char *text)
{
    return MHD_create_response_from_buffer(strlen(text), (void *)text, MHD_RESPMEM_PERSISTENT);
}

static struct MHD_Response *error_response(int status, const char *code, const char *message)
{
    /* message may quote the client's bytes: buf_json_str keeps it valid JSON */
    buf_t b = BUF_INIT;
    buf_puts(&b, "{\"error\":{\"code\":");
    buf_json_str(&b, code ? code : code_of_status(status));
    buf_puts(&b, ",\"message\":");
    buf_json_str(&b, message);
    buf_puts(&b, "}}");
    size_t len = b.len;
    char *text = buf_finish(&b, NULL);
    if (!text)
        return static_response("{\"error\":{\"code\":\"internal\",\"message\":\"out of memory\"}}");
    return text_response(text, len);
}

enum MHD_Result reply_error_h(req_t *r, int status, const char *code, const char *hname,
                              const char *hvalue, const char *fmt, ...)
{
    char msg[300];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    struct MHD_Response *resp = error_response(status, code, msg);
    if (resp && hname)
        MHD_add_response_header(resp, hname, hvalue);
    return send_response(r, (unsigned)status, resp, "application/json", CACHE_NO_STORE);
}

/* The backend's verdict on a failed call: its td_err code picks the status
 * and the JSON code (common/err.h's table, the one place that maps them). */
enum MHD_Result reply_backend_error(req_t *r, int rc, const api_error_t *err, const char *what)
{
    api_error_t e = *err;
    e.message[sizeof e.message - 1] = '\0';
    int code = e.rc < 0 ? e.rc : rc;
    int st = td_http_status(code);
    const char *retry = st == 503 ? "Retry-After" : NULL; /* busy or failing: try again soon */
    if (e.message[0])
        return reply_error_h(r, st, td_http_code(code), retry, "1", "%s", e.message);
    return reply_error_h(r, st, td_http_code(code), retry, "1", "%s: %s", what,
                         code < 0 ? td_strerror(code) : "failed");
}

/* A backend document: JSON or any text (malloc'd, owned from here). */
enum MHD_Result reply_doc(req_t *r, unsigned status, char *doc, const char *ctype, const char *what)
{
    if (!doc)
        return reply_error(r, 500, "%s: internal error in the daemon", what);
    return send_response(r, status, text_response(doc, strlen(doc)), ctype, CACHE_NO_STORE);
}
