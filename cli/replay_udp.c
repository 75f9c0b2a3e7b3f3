/* torsion replay: line protocol in UDP datagrams (cli/replay.h). No
 * acknowledgement exists: what the kernel took is counted as sent. */
#include "replay.h"

#include <errno.h>
#include <netdb.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "common/err.h"

struct rp_udp {
    int fd;
    char where[300]; /* host:port, for messages */
};

int rp_hostport(const char *text, char *host, char *port, char *why, size_t why_len)
{
    const char *colon;
    size_t hn;
    if (text[0] == '[') {
        const char *rb = strchr(text, ']');
        if (!rb || rb[1] != ':') {
            td_why(why, why_len, "expected [IPv6]:PORT, got '%s'", text);
            return TD_EINVAL;
        }
        hn = (size_t)(rb - text - 1);
        text++;
        colon = rb + 1;
    } else {
        colon = strrchr(text, ':');
        if (!colon) {
            td_why(why, why_len, "expected HOST:PORT, got '%s'", text);
            return TD_EINVAL;
        }
        hn = (size_t)(colon - text);
    }
    if (hn == 0 || hn > 255) {
        td_why(why, why_len, "expected HOST:PORT with a host, got '%s'", text);
        return TD_EINVAL;
    }
    memcpy(host, text, hn);
    host[hn] = '\0';
    const char *p = colon + 1;
    long v = 0;
    size_t pn = strlen(p);
    for (size_t i = 0; i < pn; i++)
        v = (p[i] >= '0' && p[i] <= '9' && v < 100000) ? v * 10 + (p[i] - '0') : -1;
    if (pn == 0 || v < 1 || v > 65535) {
        td_why(why, why_len, "bad port '%s' (1..65535)", p);
        return TD_EINVAL;
    }
    snprintf(port, 8, "%ld", v);
    return 0;
}

rp_udp_t *rp_udp_open(const char *host, const char *port, char *why, size_t why_len)
{
    struct addrinfo hints = {.ai_family = AF_UNSPEC, .ai_socktype = SOCK_DGRAM}, *ai;
    int g = getaddrinfo(host, port, &hints, &ai);
    if (g != 0) {
        td_why(why, why_len, "--udp: %s: %s", host, gai_strerror(g));
        return NULL;
    }
    rp_udp_t *u = calloc(1, sizeof *u);
    if (!u) {
        freeaddrinfo(ai);
        td_why(why, why_len, "out of memory");
        return NULL;
    }
    snprintf(u->where, sizeof u->where, "%s:%s", host, port);
    u->fd = -1;
    int err = 0;
    for (struct addrinfo *a = ai; a && u->fd < 0; a = a->ai_next) {
        int fd = socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);
        if (fd >= 0 && connect(fd, a->ai_addr, a->ai_addrlen) == 0)
            u->fd = fd;
        else {
            err = errno;
            if (fd >= 0)
                close(fd);
        }
    }
    freeaddrinfo(ai);
    if (u->fd < 0) {
        td_why(why, why_len, "udp %s: %s", u->where, strerror(err));
        free(u);
        return NULL;
    }
    /* a bigger send buffer: a burst of datagrams then waits less on the kernel */
    int sz = 4 << 20;
    setsockopt(u->fd, SOL_SOCKET, SO_SNDBUF, &sz, sizeof sz);
    return u;
}

void rp_udp_close(rp_udp_t *u)
{
    if (!u)
        return;
    close(u->fd);
    free(u);
}

int rp_udp_send(rp_udp_t *u, const char *p, size_t n, char *why, size_t why_len)
{
    for (;;) {
        ssize_t k = send(u->fd, p, n, MSG_NOSIGNAL);
        if (k == (ssize_t)n)
            return 0;
        if (k < 0 && errno == EINTR)
            continue;
        td_why(why, why_len, "udp %s: %s%s", u->where, k < 0 ? strerror(errno) : "short send",
               k < 0 && errno == ECONNREFUSED ? " (nobody listens there)" : "");
        return TD_EIO;
    }
}
