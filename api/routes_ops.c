/* Routes for operations: liveness, readiness and the Prometheus metrics
 * (the daemon's part and the server's own HTTP counters). */
#include "api/internal.h"

#include <stdlib.h>
#include <string.h>

enum MHD_Result h_livez(req_t *r)
{
    return send_response(r, 200, static_response("{\"status\":\"ok\"}"), JSON_TYPE, CACHE_NO_STORE);
}

enum MHD_Result h_readyz(req_t *r)
{
    bool ready = r->a->be.ready ? r->a->be.ready(r->a->be.ctx) : true;
    if (!ready)
        return reply_error_h(r, 503, "not_ready", NULL, NULL, "the daemon is not ready");
    return send_response(r, 200, static_response("{\"status\":\"ready\"}"), JSON_TYPE,
                         CACHE_NO_STORE);
}

static void metrics_http(api_t *a, buf_t *b)
{
    buf_puts(b, "# HELP torsiond_http_requests_total HTTP responses sent, by status code.\n"
                "# TYPE torsiond_http_requests_total counter\n");
    for (unsigned c = 100; c < 600; c++) {
        unsigned long n = atomic_load(&a->by_code[c]);
        if (n)
            buf_printf(b, "torsiond_http_requests_total{code=\"%u\"} %lu\n", c, n);
    }
    buf_puts(b, "# HELP torsiond_http_streams_open Server-sent event streams open.\n"
                "# TYPE torsiond_http_streams_open gauge\n");
    buf_printf(b, "torsiond_http_streams_open %lu\n", atomic_load(&a->streams_open));
    buf_puts(b, "# HELP torsiond_http_streams_stalled_total Event streams closed because their "
                "client took no data for timeout_s.\n"
                "# TYPE torsiond_http_streams_stalled_total counter\n");
    buf_printf(b, "torsiond_http_streams_stalled_total %lu\n", atomic_load(&a->streams_stalled));
    buf_puts(b, "# HELP torsiond_http_deadline_closed_total Connections closed because their "
                "request's headers and body were not complete by the deadline "
                "(request_timeout_s).\n"
                "# TYPE torsiond_http_deadline_closed_total counter\n");
    buf_printf(b, "torsiond_http_deadline_closed_total %lu\n", atomic_load(&a->deadline_closed));
    buf_puts(b, "# HELP torsiond_http_request_duration_seconds Time from request headers to "
                "response, streams excluded.\n"
                "# TYPE torsiond_http_request_duration_seconds histogram\n");
    unsigned long cum = 0;
    for (int i = 0; i <= N_LAT; i++) {
        cum += atomic_load(&a->lat[i]);
        if (i < N_LAT)
            buf_printf(b, "torsiond_http_request_duration_seconds_bucket{le=\"%g\"} %lu\n",
                       api_lat_le[i], cum);
        else
            buf_printf(b, "torsiond_http_request_duration_seconds_bucket{le=\"+Inf\"} %lu\n", cum);
    }
    buf_printf(b, "torsiond_http_request_duration_seconds_sum %.6f\n",
               1e-6 * (double)atomic_load(&a->lat_sum_us));
    buf_printf(b, "torsiond_http_request_duration_seconds_count %lu\n", cum);
}

enum MHD_Result h_metrics(req_t *r)
{
    api_t *a = r->a;
    buf_t b = BUF_INIT;
    if (a->be.metrics_text) {
        char *t = a->be.metrics_text(a->be.ctx);
        if (!t)
            return reply_error(r, 500, "metrics: internal error in the daemon");
        buf_puts(&b, t);
        if (b.len > 0 && buf_str(&b)[b.len - 1] != '\n')
            buf_puts(&b, "\n");
        free(t);
    }
    metrics_http(a, &b);
    char *text = buf_finish(&b, NULL);
    if (!text)
        return reply_error(r, 500, "metrics: out of memory");
    return send_response(r, 200, text_response(text, strlen(text)),
                         "text/plain; version=0.0.4; charset=utf-8", CACHE_NO_STORE);
}
