/* Server-sent events: GET /api/v1/stream sends the status document at
 * 10 Hz. A ticker thread builds each event once while at least one stream is
 * open and resumes the streams, which are suspended MHD connections between
 * events (so a stream never holds a worker thread).
 *
 * A client that stops reading costs bounded memory and is closed: a stream
 * holds at most one event in user space (a slow reader skips to the newest
 * one), its socket's send buffer is STREAM_SNDBUF, and a stream whose data
 * has not been taken for timeout_s is shut down by the ticker. */
#include "api/internal.h"

#include <errno.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/types.h>

#include "common/log.h"
#include "common/thread.h"

struct stream {
    api_t *a;
    struct MHD_Connection *conn;
    stream_t *prev, *next;
    int fd;            /* the connection's socket (-1: unknown); valid while linked */
    bool suspended;    /* by stream_read, until the ticker resumes it */
    bool shut;         /* shut down by the ticker: stalled */
    unsigned long gen; /* generation of the event in buf */
    char *buf;         /* text being sent: one event at most */
    size_t len, off, cap;
    /* monotonic ms when MHD last asked for data (so had sent all it had)
     * or the ticker resumed the stream: a stream not parked whose data has
     * not drained since timeout_s is stalled */
    atomic_llong drained_ms;
};

static long long mono_ms(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000 + ts.tv_nsec / 1000000;
}

/* "event: status" with the document split into data lines (SSE forbids
 * newlines in a data line), or a comment when the backend failed. */
static void event_status(buf_t *b, const char *doc)
{
    if (!doc) {
        buf_puts(b, ": status unavailable\n\n");
        return;
    }
    buf_puts(b, "event: status\n");
    const char *p = doc;
    for (;;) {
        const char *nl = strchr(p, '\n');
        size_t n = nl ? (size_t)(nl - p) : strlen(p);
        if (n > 0 && p[n - 1] == '\r')
            n--;
        buf_puts(b, "data: ");
        buf_append(b, p, n);
        buf_puts(b, "\n");
        if (!nl || !nl[1])
            break;
        p = nl + 1;
    }
    buf_puts(b, "\n");
}

static bool stream_fill(stream_t *s, const char *text, size_t len)
{
    if (len > s->cap) {
        char *nb = realloc(s->buf, len);
        if (!nb)
            return false;
        s->buf = nb;
        s->cap = len;
    }
    memcpy(s->buf, text, len);
    s->len = len;
    s->off = 0;
    return true;
}

static ssize_t stream_read(void *cls, uint64_t pos, char *buf, size_t max)
{
    (void)pos;
    stream_t *s = cls;
    api_t *a = s->a;
    atomic_store(&s->drained_ms, mono_ms());
    if (s->off == s->len) {
        pthread_mutex_lock(&a->mu);
        if (a->stopping || s->shut) {
            bool shut = s->shut;
            pthread_mutex_unlock(&a->mu);
            return shut ? MHD_CONTENT_READER_END_WITH_ERROR : MHD_CONTENT_READER_END_OF_STREAM;
        }
        if (s->gen == a->event_gen || !a->event) {
            /* nothing new: park the connection until the ticker resumes it */
            s->suspended = true;
            MHD_suspend_connection(s->conn);
            pthread_mutex_unlock(&a->mu);
            return 0;
        }
        bool ok = stream_fill(s, a->event, a->event_len);
        s->gen = a->event_gen;
        pthread_mutex_unlock(&a->mu);
        if (!ok)
            return MHD_CONTENT_READER_END_WITH_ERROR;
    }
    size_t n = s->len - s->off;
    if (n > max)
        n = max;
    memcpy(buf, s->buf + s->off, n);
    s->off += n;
    return (ssize_t)n;
}

static void stream_free(void *cls)
{
    stream_t *s = cls;
    api_t *a = s->a;
    pthread_mutex_lock(&a->mu);
    if (s->prev)
        s->prev->next = s->next;
    else if (a->streams == s)
        a->streams = s->next;
    if (s->next)
        s->next->prev = s->prev;
    pthread_mutex_unlock(&a->mu);
    atomic_fetch_sub(&a->streams_open, 1);
    free(s->buf);
    free(s);
}

enum MHD_Result h_stream(req_t *r)
{
    api_t *a = r->a;
    NOT_IMPLEMENTED(r, status_json);
    if (r->method == M_HEAD)
        return send_response(r, 200, static_response(""), "text/event-stream", CACHE_NO_STORE);
    pthread_mutex_lock(&a->mu);
    bool stopping = a->stopping;
    pthread_mutex_unlock(&a->mu);
    if (stopping)
        return reply_error(r, 503, "the server is stopping");

    stream_t *s = calloc(1, sizeof *s);
    if (!s)
        return reply_error(r, 500, "stream: out of memory");
    s->a = a;
    s->conn = r->conn;
    s->fd = -1;
    atomic_init(&s->drained_ms, mono_ms());
    const union MHD_ConnectionInfo *ci =
        MHD_get_connection_info(r->conn, MHD_CONNECTION_INFO_CONNECTION_FD);
    if (ci) {
        /* a small send buffer instead of the kernel's autotuned megabytes:
         * a client that stops reading stalls within a second or two */
        int sz = STREAM_SNDBUF;
        s->fd = ci->connect_fd;
        if (setsockopt(s->fd, SOL_SOCKET, SO_SNDBUF, &sz, sizeof sz) != 0)
            LOG_RATELIMITED(LOG_WARNING, "api", "stream: SO_SNDBUF: %s", strerror(errno));
    }
    /* the stall check below closes a stream after timeout_s; MHD's own
     * idle timeout, which measures the same thing, only backs it up */
    MHD_set_connection_option(r->conn, MHD_CONNECTION_OPTION_TIMEOUT, (unsigned)(2 * a->timeout_s));
    /* the first event at once, the next ones from the ticker */
    buf_t b = BUF_INIT;
    buf_puts(&b, "retry: 1000\n: torsiond status, 10 Hz\n\n");
    char *doc = a->be.status_json(a->be.ctx);
    event_status(&b, doc);
    free(doc);
    size_t first_len = b.len;
    s->buf = buf_finish(&b, NULL);
    if (!s->buf) {
        free(s);
        return reply_error(r, 500, "stream: out of memory");
    }
    s->len = s->cap = first_len;
    struct MHD_Response *resp =
        MHD_create_response_from_callback(MHD_SIZE_UNKNOWN, 4096, stream_read, s, stream_free);
    if (!resp) {
        free(s->buf);
        free(s);
        return MHD_NO;
    }
    pthread_mutex_lock(&a->mu);
    s->gen = a->event_gen;
    s->next = a->streams;
    if (a->streams)
        a->streams->prev = s;
    a->streams = s;
    atomic_fetch_add(&a->streams_open, 1);
    pthread_mutex_unlock(&a->mu);
    MHD_add_response_header(resp, "X-Accel-Buffering", "no");
    r->t0 = 0; /* a stream's lifetime is no latency */
    return send_response(r, 200, resp, "text/event-stream", CACHE_NO_STORE);
}

static void ts_add_ns(struct timespec *t, long ns)
{
    t->tv_nsec += ns;
    while (t->tv_nsec >= 1000000000L) {
        t->tv_nsec -= 1000000000L;
        t->tv_sec++;
    }
}

static bool ts_before(const struct timespec *a, const struct timespec *b)
{
    return a->tv_sec < b->tv_sec || (a->tv_sec == b->tv_sec && a->tv_nsec < b->tv_nsec);
}

/* Resumes every parked stream; a->mu held. */
static void streams_resume(api_t *a)
{
    long long now = mono_ms();
    for (stream_t *s = a->streams; s; s = s->next)
        if (s->suspended) {
            s->suspended = false;
            atomic_store(&s->drained_ms, now);
            MHD_resume_connection(s->conn);
        }
}

/* Shuts down the streams whose data has waited for the client for more
 * than timeout_s; a->mu held. The socket is reset on close (SO_LINGER 0),
 * so the kernel frees the unsent data at once instead of retrying it.
 * Returns how many. */
static unsigned long streams_close_stalled(api_t *a)
{
    long long now = mono_ms(), limit = 1000LL * a->timeout_s;
    unsigned long n = 0;
    for (stream_t *s = a->streams; s; s = s->next) {
        if (s->suspended || s->shut || s->fd < 0 || now - atomic_load(&s->drained_ms) <= limit)
            continue;
        struct linger lg = {.l_onoff = 1, .l_linger = 0};
        setsockopt(s->fd, SOL_SOCKET, SO_LINGER, &lg, sizeof lg);
        shutdown(s->fd, SHUT_RDWR);
        s->shut = true;
        n++;
    }
    if (n)
        atomic_fetch_add(&a->streams_stalled, n);
    return n;
}

void *sse_ticker_main(void *arg)
{
    api_t *a = arg;
    thread_name("td-sse");
    struct timespec next, now;
    clock_gettime(CLOCK_MONOTONIC, &next);
    unsigned long tick = 0, alarm_seq = 0;
    if (a->be.alarm_events_sse) /* from the transitions after the ticker's start */
        free(a->be.alarm_events_sse(a->be.ctx, &alarm_seq));
    pthread_mutex_lock(&a->mu);
    while (!a->stopping) {
        ts_add_ns(&next, STREAM_PERIOD_NS);
        while (!a->stopping && pthread_cond_timedwait(&a->cond, &a->mu, &next) != ETIMEDOUT)
            ;
        if (a->stopping)
            break;
        clock_gettime(CLOCK_MONOTONIC, &now);
        struct timespec late = next;
        ts_add_ns(&late, STREAM_PERIOD_NS);
        if (ts_before(&late, &now))
            next = now;               /* fell behind (slow backend): skip, do not burst */
        pthread_mutex_unlock(&a->mu); /* conn_mu is never taken under mu */
        conns_sweep(a, api_mono_now());
        pthread_mutex_lock(&a->mu);
        if (a->stopping)
            break;
        if (streams_close_stalled(a))
            LOG_RATELIMITED(LOG_NOTICE, "api",
                            "closed stream(s) whose client took no data for timeout_s = %d s",
                            a->timeout_s);
        bool any = a->streams != NULL;
        pthread_mutex_unlock(&a->mu);
        if (!any) { /* no stream: the alarm transitions of now are nobody's */
            if (a->be.alarm_events_sse)
                free(a->be.alarm_events_sse(a->be.ctx, &alarm_seq));
            pthread_mutex_lock(&a->mu);
            continue;
        }
        buf_t b = BUF_INIT;
        char *doc = a->be.status_json(a->be.ctx);
        event_status(&b, doc);
        free(doc);
        if (a->be.alarm_events_sse) { /* this tick's alarm transitions, after its status */
            char *al = a->be.alarm_events_sse(a->be.ctx, &alarm_seq);
            if (al)
                buf_puts(&b, al);
            free(al);
        }
        if (++tick % STREAM_HEARTBEAT_TICKS == 0)
            buf_printf(&b, ": heartbeat %ld\n\n", (long)time(NULL));
        size_t ev_len = b.len;
        char *ev = buf_finish(&b, NULL);
        pthread_mutex_lock(&a->mu);
        if (ev) {
            free(a->event);
            a->event = ev;
            a->event_len = ev_len;
            a->event_gen++;
        }
        streams_resume(a);
    }
    pthread_mutex_unlock(&a->mu);
    return NULL;
}

void sse_ticker_stop(api_t *a)
{
    pthread_mutex_lock(&a->mu);
    a->stopping = true;
    pthread_cond_broadcast(&a->cond);
    streams_resume(a); /* their next read ends them */
    pthread_mutex_unlock(&a->mu);
    if (a->ticker_started)
        pthread_join(a->ticker, NULL);
    a->ticker_started = false;
}
