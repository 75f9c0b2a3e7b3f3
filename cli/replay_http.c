/* torsion replay: a small HTTP/1.1 client over one kept-alive TCP
 * connection (RFC 9112 message framing: Content-Length, chunked, or up to
 * the close), enough to POST batches to torsiond or InfluxDB 1.x and read
 * their answers. Non-blocking sockets and poll() so that every wait is
 * bounded by the request's deadline. */
#include "replay.h"

#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <netdb.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/socket.h>
#include <sys/uio.h>
#include <time.h>
#include <unistd.h>

#include "common/err.h"

#define RBUF_CAP (RP_HTTP_HEAD_MAX + (32u << 10))

struct rp_http {
    rp_url_t url;        /* target owned */
    struct addrinfo *ai; /* the host's addresses */
    int fd;              /* -1 when no connection is open */
    double timeout_s;    /* per request */
    unsigned long connections;
    char *rbuf; /* received, not yet consumed: rbuf[rs..re) */
    size_t rs, re;
    size_t got; /* bytes received for the current answer */
    int rerr;   /* the last receive's failure: 0 the close, else an errno */
};

static double mono(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int rp_url_parse(const char *url, rp_url_t *u, char *why, size_t why_len)
{
    memset(u, 0, sizeof *u);
    if (strncasecmp(url, "http://", 7) != 0) {
        td_why(why, why_len, "--to: only http:// URLs (no TLS), got '%s'", url);
        return TD_EINVAL;
    }
    const char *a = url + 7;
    size_t an = strcspn(a, "/?#");
    if (a[an] == '#' || strchr(a, '#')) {
        td_why(why, why_len, "--to: a URL with a #fragment: '%s'", url);
        return TD_EINVAL;
    }
    if (memchr(a, '@', an)) {
        td_why(why, why_len, "--to: user info in the URL is not supported (use --token-file): '%s'",
               url);
        return TD_EINVAL;
    }
    if (an == 0 || an >= sizeof u->authority) {
        td_why(why, why_len, "--to: no host or a host too long in '%s'", url);
        return TD_EINVAL;
    }
    memcpy(u->authority, a, an);
    u->authority[an] = '\0';
    const char *hp = u->authority, *colon;
    size_t hn;
    if (hp[0] == '[') {
        const char *rb = strchr(hp, ']');
        if (!rb) {
            td_why(why, why_len, "--to: unclosed [ in '%s'", url);
            return TD_EINVAL;
        }
        hn = (size_t)(rb - hp - 1);
        memcpy(u->host, hp + 1, hn);
        colon = rb[1] == ':' ? rb + 1 : NULL;
        if (rb[1] && !colon) {
            td_why(why, why_len, "--to: text after ] in '%s'", url);
            return TD_EINVAL;
        }
    } else {
        colon = strrchr(hp, ':');
        hn = colon ? (size_t)(colon - hp) : strlen(hp);
        memcpy(u->host, hp, hn);
    }
    u->host[hn] = '\0';
    if (hn == 0) {
        td_why(why, why_len, "--to: no host in '%s'", url);
        return TD_EINVAL;
    }
    if (colon) {
        const char *p = colon + 1;
        size_t pn = strlen(p);
        long port = 0;
        for (size_t i = 0; i < pn; i++)
            port = (p[i] >= '0' && p[i] <= '9' && port < 100000) ? port * 10 + (p[i] - '0') : -1;
        if (pn == 0 || port < 1 || port > 65535) {
            td_why(why, why_len, "--to: bad port '%s' in '%s' (1..65535)", p, url);
            return TD_EINVAL;
        }
        snprintf(u->port, sizeof u->port, "%ld", port);
    } else
        strcpy(u->port, "80");
    const char *t = a + an;
    if (*t == '?') { /* a query without a path: the path is "/" */
        u->target = malloc(strlen(t) + 2);
        if (u->target)
            sprintf(u->target, "/%s", t);
    } else
        u->target = strdup(*t ? t : "/");
    if (!u->target) {
        td_why(why, why_len, "--to: out of memory");
        return TD_ENOMEM;
    }
    for (const char *c = u->target; *c; c++)
        if ((unsigned char)*c <= 0x20 || *c == 0x7f) {
            td_why(why, why_len, "--to: a blank or control character in the URL's path: '%s'", url);
            rp_url_free(u);
            return TD_EINVAL;
        }
    return 0;
}

void rp_url_free(rp_url_t *u)
{
    free(u->target);
    u->target = NULL;
}

rp_http_t *rp_http_create(const rp_url_t *u, double timeout_s, char *why, size_t why_len)
{
    rp_http_t *h = calloc(1, sizeof *h);
    if (!h)
        goto out_nomem;
    h->url = *u;
    h->url.target = strdup(u->target);
    h->rbuf = malloc(RBUF_CAP);
    h->fd = -1;
    h->timeout_s = timeout_s;
    if (!h->url.target || !h->rbuf)
        goto out_free_client;
    struct addrinfo hints = {.ai_family = AF_UNSPEC, .ai_socktype = SOCK_STREAM};
    int g = getaddrinfo(u->host, u->port, &hints, &h->ai);
    if (g != 0) {
        td_why(why, why_len, "--to: %s: %s", u->host, gai_strerror(g));
        h->ai = NULL;
        rp_http_destroy(h);
        return NULL;
    }
    return h;
out_free_client:
    rp_http_destroy(h);
out_nomem:
    td_why(why, why_len, "out of memory");
    return NULL;
}

static void disconnect(rp_http_t *h)
{
    if (h->fd >= 0)
        close(h->fd);
    h->fd = -1;
    h->rs = h->re = 0;
}

void rp_http_destroy(rp_http_t *h)
{
    if (!h)
        return;
    disconnect(h);
    if (h->ai)
        freeaddrinfo(h->ai);
    free(h->url.target);
    free(h->rbuf);
    free(h);
}

unsigned long rp_http_connections(const rp_http_t *h)
{
    return h->connections;
}

/* Waits for events on the connection until the deadline: 1 ready, 0 timed out, -1 error. */
static int wait_fd(int fd, short events, double deadline)
{
    for (;;) {
        double left = deadline - mono();
        if (left <= 0)
            return 0;
        struct pollfd p = {.fd = fd, .events = events};
        int ms = left > 1e6 ? 1000000000 : (int)ceil(left * 1e3);
        int n = poll(&p, 1, ms);
        if (n > 0)
            return 1;
        if (n < 0 && errno != EINTR)
            return -1;
    }
}

static int open_conn(rp_http_t *h, double deadline, char *why, size_t why_len)
{
    int err = 0;
    for (struct addrinfo *a = h->ai; a; a = a->ai_next) {
        int fd =
            socket(a->ai_family, a->ai_socktype | SOCK_NONBLOCK | SOCK_CLOEXEC, a->ai_protocol);
        if (fd < 0) {
            err = errno;
            continue;
        }
        int one = 1;
        setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
        if (connect(fd, a->ai_addr, a->ai_addrlen) == 0 ||
            (errno == EINPROGRESS && wait_fd(fd, POLLOUT, deadline) == 1)) {
            socklen_t sl = sizeof err;
            err = 0;
            if (getsockopt(fd, SOL_SOCKET, SO_ERROR, &err, &sl) == 0 && err == 0) {
                h->fd = fd;
                h->rs = h->re = 0;
                h->connections++;
                return 0;
            }
        } else
            err = errno == EINPROGRESS ? ETIMEDOUT : errno;
        close(fd);
    }
    td_why(why, why_len, "connect to %s:%s: %s", h->url.host, h->url.port, strerror(err));
    return TD_EIO;
}

/* Sends iov[0..n) whole. 0 or -errno. */
static int send_all(rp_http_t *h, struct iovec *iov, int n, double deadline)
{
    while (n > 0) {
        struct msghdr m = {.msg_iov = iov, .msg_iovlen = (size_t)n};
        ssize_t k = sendmsg(h->fd, &m, MSG_NOSIGNAL);
        if (k < 0) {
            if (errno == EINTR)
                continue;
            if (errno != EAGAIN && errno != EWOULDBLOCK)
                return -errno;
            int w = wait_fd(h->fd, POLLOUT, deadline);
            if (w <= 0)
                return w == 0 ? -ETIMEDOUT : -errno;
            continue;
        }
        size_t s = (size_t)k;
        while (n > 0 && s >= iov[0].iov_len) {
            s -= iov[0].iov_len;
            iov++;
            n--;
        }
        if (n > 0) {
            iov[0].iov_base = (char *)iov[0].iov_base + s;
            iov[0].iov_len -= s;
        }
    }
    return 0;
}

/* Receives more into rbuf (compacting first). >0 bytes, 0 at the close,
 * -errno (-ETIMEDOUT past the deadline; -ENOBUFS when rbuf is full). */
static int fill(rp_http_t *h, double deadline)
{
    if (h->rs > 0) {
        memmove(h->rbuf, h->rbuf + h->rs, h->re - h->rs);
        h->re -= h->rs;
        h->rs = 0;
    }
    if (h->re == RBUF_CAP)
        return -ENOBUFS;
    for (;;) {
        ssize_t k = recv(h->fd, h->rbuf + h->re, RBUF_CAP - h->re, 0);
        if (k > 0) {
            h->re += (size_t)k;
            h->got += (size_t)k;
            return (int)k;
        }
        if (k == 0) {
            h->rerr = 0;
            return 0;
        }
        if (errno == EINTR)
            continue;
        if (errno != EAGAIN && errno != EWOULDBLOCK)
            return -(h->rerr = errno);
        int w = wait_fd(h->fd, POLLIN, deadline);
        if (w <= 0)
            return -(h->rerr = w == 0 ? ETIMEDOUT : errno);
    }
}

/* Days from 1970-01-01 to y-m-d (proleptic Gregorian; Hinnant's days_from_civil). */
static long days_from_civil(long y, unsigned m, unsigned d)
{
    y -= m <= 2;
    long era = (y >= 0 ? y : y - 399) / 400;
    unsigned yoe = (unsigned)(y - era * 400);
    unsigned doy = (153 * (m + (m > 2 ? -3 : 9)) + 2) / 5 + d - 1;
    unsigned doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    return era * 146097 + (long)doe - 719468;
}

/* Retry-After: delta-seconds (a decimal fraction accepted too) or an
 * IMF-fixdate (RFC 9110 section 10.2.3). s from now, or -1. */
static double retry_after(const char *v, size_t n)
{
    char s[64];
    if (n >= sizeof s)
        return -1;
    memcpy(s, v, n);
    s[n] = '\0';
    char *end;
    double d = strtod(s, &end);
    if (end != s && *end == '\0' && d >= 0 && isfinite(d))
        return d;
    struct tm tm = {0};
    char *e = strptime(s, "%a, %d %b %Y %H:%M:%S GMT", &tm);
    if (!e || *e)
        return -1;
    double at =
        (double)days_from_civil(tm.tm_year + 1900L, (unsigned)tm.tm_mon + 1, (unsigned)tm.tm_mday) *
            86400.0 +
        tm.tm_hour * 3600.0 + tm.tm_min * 60.0 + tm.tm_sec;
    struct timespec now;
    clock_gettime(CLOCK_REALTIME, &now);
    double left = at - (double)now.tv_sec;
    return left > 0 ? left : 0;
}

static bool token_in(const char *v, size_t n, const char *tok)
{
    size_t tl = strlen(tok);
    for (size_t i = 0; i + tl <= n; i++)
        if (strncasecmp(v + i, tok, tl) == 0 && (i == 0 || v[i - 1] == ',' || v[i - 1] == ' ') &&
            (i + tl == n || v[i + tl] == ',' || v[i + tl] == ' '))
            return true;
    return false;
}

/* Takes up to n body bytes from rbuf into r (past RP_HTTP_BODY_MAX dropped). */
static size_t take(rp_http_t *h, rp_http_resp_t *r, size_t n)
{
    size_t have = h->re - h->rs;
    if (n > have)
        n = have;
    size_t keep = r->body.len < RP_HTTP_BODY_MAX ? RP_HTTP_BODY_MAX - r->body.len : 0;
    buf_append(&r->body, h->rbuf + h->rs, n < keep ? n : keep);
    h->rs += n;
    return n;
}

/* The next line in rbuf (CRLF or LF), receiving as needed. Its start and
 * length; advances past it. 0 or a negative errno. */
static int line(rp_http_t *h, double deadline, const char **l, size_t *n)
{
    for (;;) {
        char *nl = memchr(h->rbuf + h->rs, '\n', h->re - h->rs);
        if (nl) {
            *l = h->rbuf + h->rs;
            *n = (size_t)(nl - *l);
            if (*n > 0 && (*l)[*n - 1] == '\r')
                (*n)--;
            h->rs = (size_t)(nl - h->rbuf) + 1;
            return 0;
        }
        int k = fill(h, deadline);
        if (k <= 0)
            return k == 0 ? -ECONNRESET : k;
    }
}

typedef struct {
    int status;
    bool http10, close, chunked, has_length;
    size_t length;
} head_t;

/* Reads a status line and header block; the header block's lines stay in
 * rbuf only while parsed (values are copied into *hd and r). */
static int read_head(rp_http_t *h, double deadline, head_t *hd, rp_http_resp_t *r, char *why,
                     size_t why_len)
{
    memset(hd, 0, sizeof *hd);
    /* the whole block must fit in rbuf: wait for its end first */
    for (;;) {
        char *b = h->rbuf + h->rs;
        size_t have = h->re - h->rs;
        bool end = false;
        for (size_t i = 0; i + 1 < have && !end; i++)
            if (b[i] == '\n' &&
                (b[i + 1] == '\n' || (b[i + 1] == '\r' && i + 2 < have && b[i + 2] == '\n')))
                end = true;
        if (end)
            break;
        if (have > RP_HTTP_HEAD_MAX) {
            td_why(why, why_len, "%s:%s: an answer's header is over %u bytes", h->url.host,
                   h->url.port, RP_HTTP_HEAD_MAX);
            return TD_EPARSE;
        }
        int k = fill(h, deadline);
        if (k <= 0) {
            td_why(why, why_len, "%s:%s: %s before an answer%s", h->url.host, h->url.port,
                   k == 0 ? "connection closed" : strerror(-k), h->got > 0 ? " was complete" : "");
            return TD_EIO;
        }
    }
    const char *l;
    size_t n;
    line(h, deadline, &l, &n);
    int maj, min, st;
    char sp;
    char sl[64];
    snprintf(sl, sizeof sl, "%.*s", (int)(n < 63 ? n : 63), l);
    if (sscanf(sl, "HTTP/%d.%d %3d%c", &maj, &min, &st, &sp) < 3 || maj != 1 || st < 100 ||
        st > 599) {
        td_why(why, why_len, "%s:%s: not an HTTP/1.x answer: '%.40s'", h->url.host, h->url.port,
               sl);
        return TD_EPARSE;
    }
    hd->status = st;
    hd->http10 = min == 0;
    hd->close = hd->http10;
    for (;;) {
        line(h, deadline, &l, &n);
        if (n == 0)
            break;
        const char *c = memchr(l, ':', n);
        if (!c)
            continue;
        size_t kn = (size_t)(c - l);
        const char *v = c + 1;
        size_t vn = n - kn - 1;
        while (vn && (*v == ' ' || *v == '\t'))
            v++, vn--;
        while (vn && (v[vn - 1] == ' ' || v[vn - 1] == '\t'))
            vn--;
        if (kn == 14 && strncasecmp(l, "Content-Length", 14) == 0) {
            size_t len = 0;
            bool okn = vn > 0;
            for (size_t i = 0; i < vn; i++)
                okn = okn && v[i] >= '0' && v[i] <= '9' && len < ((size_t)1 << 50) &&
                      ((len = len * 10 + (size_t)(v[i] - '0')), true);
            if (!okn) {
                td_why(why, why_len, "%s:%s: bad Content-Length '%.*s'", h->url.host, h->url.port,
                       (int)(vn > 40 ? 40 : vn), v);
                return TD_EPARSE;
            }
            hd->has_length = true;
            hd->length = len;
        } else if (kn == 17 && strncasecmp(l, "Transfer-Encoding", 17) == 0) {
            hd->chunked = token_in(v, vn, "chunked");
        } else if (kn == 10 && strncasecmp(l, "Connection", 10) == 0) {
            if (token_in(v, vn, "close"))
                hd->close = true;
            else if (token_in(v, vn, "keep-alive"))
                hd->close = false;
        } else if (kn == 11 && strncasecmp(l, "Retry-After", 11) == 0) {
            r->retry_after_s = retry_after(v, vn);
        }
    }
    return 0;
}

static int read_body(rp_http_t *h, double deadline, head_t *hd, rp_http_resp_t *r, char *why,
                     size_t why_len)
{
    int k = 1;
    if (hd->status == 204 || hd->status == 304)
        return 0;
    if (hd->chunked) {
        for (;;) {
            const char *l;
            size_t n;
            if ((k = line(h, deadline, &l, &n)) < 0)
                goto out_io;
            size_t size = 0, i = 0;
            for (; i < n && i < 15; i++) {
                char c = l[i];
                int d = c >= '0' && c <= '9'                 ? c - '0'
                        : (c | 32) >= 'a' && (c | 32) <= 'f' ? (c | 32) - 'a' + 10
                                                             : -1;
                if (d < 0)
                    break;
                size = size * 16 + (size_t)d;
            }
            if (i == 0 || (i < n && l[i] != ';' && l[i] != ' ')) {
                td_why(why, why_len, "%s:%s: bad chunk size line", h->url.host, h->url.port);
                return TD_EPARSE;
            }
            if (size == 0)
                break;
            while (size > 0) {
                if (h->re == h->rs && (k = fill(h, deadline)) <= 0)
                    goto out_io;
                size -= take(h, r, size);
            }
            if ((k = line(h, deadline, &l, &n)) < 0) /* the CRLF after the data */
                goto out_io;
        }
        for (;;) { /* trailers, then the empty line */
            const char *l;
            size_t n;
            if ((k = line(h, deadline, &l, &n)) < 0)
                goto out_io;
            if (n == 0)
                return 0;
        }
    }
    if (hd->has_length) {
        size_t left = hd->length;
        while (left > 0) {
            if (h->re == h->rs && (k = fill(h, deadline)) <= 0)
                goto out_io;
            left -= take(h, r, left);
        }
        return 0;
    }
    /* no length: the body runs to the close */
    hd->close = true;
    for (;;) {
        take(h, r, h->re - h->rs);
        if ((k = fill(h, deadline)) == 0)
            return 0;
        if (k < 0)
            goto out_io;
    }
out_io:
    td_why(why, why_len, "%s:%s: %s in an answer's body", h->url.host, h->url.port,
           k == 0 ? "connection closed" : strerror(-k));
    return TD_EIO;
}

static int read_answer(rp_http_t *h, double deadline, rp_http_resp_t *r, char *why, size_t why_len)
{
    head_t hd;
    for (;;) {
        r->retry_after_s = -1;
        int rc = read_head(h, deadline, &hd, r, why, why_len);
        if (rc)
            return rc;
        if (hd.status >= 200 || hd.status == 101)
            break;
    }
    if (hd.status == 101) {
        td_why(why, why_len, "%s:%s: the server switched protocols (101)", h->url.host,
               h->url.port);
        return TD_EPARSE;
    }
    r->status = hd.status;
    int rc = read_body(h, deadline, &hd, r, why, why_len);
    if (rc)
        return rc;
    if (hd.close)
        disconnect(h);
    return 0;
}

int rp_http_post(rp_http_t *h, const char *content_type, const char *auth, const char *body,
                 size_t len, rp_http_resp_t *r, char *why, size_t why_len)
{
    double deadline = mono() + h->timeout_s;
    buf_t head = BUF_INIT;
    buf_printf(&head,
               "POST %s HTTP/1.1\r\nHost: %s\r\nUser-Agent: torsion-replay\r\n"
               "Content-Type: %s\r\nContent-Length: %zu\r\n",
               h->url.target, h->url.authority, content_type, len);
    if (auth)
        buf_printf(&head, "Authorization: %s\r\n", auth);
    buf_puts(&head, "\r\n");
    int rc = buf_error(&head);
    if (rc) {
        td_why(why, why_len, "out of memory");
        goto out_free_head;
    }
    for (int attempt = 0;; attempt++) {
        bool reused = h->fd >= 0;
        if (!reused && (rc = open_conn(h, deadline, why, why_len)) != 0)
            goto out_free_head;
        h->got = 0;
        h->rerr = 0;
        buf_reset(&r->body);
        r->status = 0;
        r->retry_after_s = -1;
        struct iovec iov[2] = {{.iov_base = head.p, .iov_len = head.len},
                               {.iov_base = (void *)body, .iov_len = len}};
        int se = send_all(h, iov, len ? 2 : 1, deadline);
        /* an answer may come even when the send failed (a server that refuses
         * a body early and closes) */
        rc = read_answer(h, deadline, r, why, why_len);
        if (rc == 0)
            goto out_free_head;
        bool nothing = h->got == 0;
        bool closed = h->rerr == 0 || h->rerr == ECONNRESET || h->rerr == EPIPE;
        disconnect(h);
        if (reused && nothing && closed && se != -ETIMEDOUT && attempt == 0)
            continue; /* the server had closed the idle connection */
        if (se < 0 && nothing)
            td_why(why, why_len, "send to %s:%s: %s", h->url.host, h->url.port, strerror(-se));
        goto out_free_head;
    }
out_free_head:
    buf_reset(&head);
    return rc;
}
