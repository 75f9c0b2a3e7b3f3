/* GET /api/v1/raw: one channel's stored samples as they are (no buckets),
 * a page at a time with an opaque cursor, in JSON or CSV (docs/api.md). */
#include "api/internal.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "api/query.h"
#include "common/err.h"

/* The page as text: t with µs (rig samples sit on the 1 ms grid), v with 9
 * significant digits (a float32 reads back as the same float). */
static char *raw_doc(const api_raw_req_t *q, const char *unit, const double *t, const double *v,
                     long n, const char *cursor)
{
    buf_t o = BUF_INIT;
    if (q->csv) {
        buf_printf(&o, "t,%s\n", q->channel);
        for (long i = 0; i < n; i++)
            buf_printf(&o, "%.6f,%.9g\n", t[i], v[i]);
        return buf_finish(&o, NULL);
    }
    buf_puts(&o, "{\"channel\":");
    buf_json_str(&o, q->channel);
    buf_puts(&o, ",\"unit\":");
    if (unit)
        buf_json_str(&o, unit);
    else
        buf_puts(&o, "null");
    buf_puts(&o, ",\"from\":");
    buf_json_num(&o, q->from, 17);
    buf_puts(&o, ",\"to\":");
    buf_json_num(&o, q->to, 17);
    buf_printf(&o, ",\"count\":%ld,\"t\":[", n);
    for (long i = 0; i < n; i++)
        buf_printf(&o, i ? ",%.6f" : "%.6f", t[i]);
    buf_puts(&o, "],\"v\":[");
    for (long i = 0; i < n; i++) {
        if (i)
            buf_putc(&o, ',');
        if (isfinite(v[i]))
            buf_printf(&o, "%.9g", v[i]);
        else
            buf_puts(&o, "null");
    }
    buf_puts(&o, "],\"next_cursor\":");
    if (cursor)
        buf_json_str(&o, cursor);
    else
        buf_puts(&o, "null");
    buf_puts(&o, "}");
    return buf_finish(&o, NULL);
}

enum MHD_Result h_raw(req_t *r)
{
    api_t *a = r->a;
    static const char *const keys[] = {"channel", "from", "to", "limit", "cursor", "format", NULL};
    query_t q;
    enum MHD_Result ret;
    if (!query_read(r, &q, keys, &ret))
        return ret;
    api_raw_req_t rq;
    char why[256];
    if (query_raw(&q, &rq, why, sizeof why))
        return reply_error(r, 400, "%s", why);
    NOT_IMPLEMENTED(r, raw);
    /* one more than the page: whether another page follows */
    double *t = malloc(sizeof *t * (size_t)(rq.limit + 1));
    double *v = malloc(sizeof *v * (size_t)(rq.limit + 1));
    if (!t || !v) {
        free(t);
        free(v);
        return reply_error(r, 500, "raw: out of memory");
    }
    const char *unit = NULL;
    long n = 0;
    if (rq.start < rq.to) { /* else the cursor was the range's last sample */
        api_error_t err;
        memset(&err, 0, sizeof err);
        n = a->be.raw(a->be.ctx, rq.channel, rq.start, rq.to, rq.limit + 1, t, v, &unit, &err);
        if (n < 0) {
            free(t);
            free(v);
            return reply_backend_error(r, (int)n, &err, "raw");
        }
    }
    char cursor[RAW_CURSOR_SIZE];
    bool more = n > rq.limit;
    if (more) {
        n = rq.limit;
        query_raw_cursor(t[n - 1], cursor);
    }
    char *doc = raw_doc(&rq, unit, t, v, n, more ? cursor : NULL);
    free(t);
    free(v);
    if (!doc)
        return reply_error(r, 500, "raw: out of memory");
    struct MHD_Response *resp = text_response(doc, strlen(doc));
    if (resp && rq.csv) {
        char name[160];
        snprintf(name, sizeof name, "attachment; filename=\"torsiond-raw-%s-%.15g-%.15g.csv\"",
                 rq.channel, rq.from, rq.to);
        MHD_add_response_header(resp, "Content-Disposition", name);
        if (more)
            MHD_add_response_header(resp, "X-Next-Cursor", cursor);
    }
    return send_response(r, 200, resp, rq.csv ? "text/csv; charset=utf-8" : JSON_TYPE,
                         CACHE_NO_STORE);
}
