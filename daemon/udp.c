/* The UDP listener (daemon/udp.h): one thread, poll with a short timeout so
 * that a stop is seen, and every datagram the kernel holds read in turn. */
#include "daemon/udp.h"

#include <arpa/inet.h>
#include <errno.h>
#include <netdb.h>
#include <poll.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include "common/err.h"
#include "common/log.h"
#include "common/thread.h"
#include "daemon/config.h"

#define POLL_MS 100

struct udp {
    int fd;
    rig_t *rig;
    pthread_t thread;
    _Atomic bool stop;
    char *buf; /* UDP_DATAGRAM_MAX + 1 */
    ingest_batch_t batch;
    pthread_mutex_t mu; /* guards st */
    udp_stats_t st;
};

static void addr_text(const struct sockaddr *sa, char *out, size_t len)
{
    char a[INET6_ADDRSTRLEN] = "?";
    int port = 0;
    if (sa->sa_family == AF_INET6) {
        const struct sockaddr_in6 *s6 = (const void *)sa;
        inet_ntop(AF_INET6, &s6->sin6_addr, a, sizeof a);
        port = ntohs(s6->sin6_port);
        snprintf(out, len, "[%s]:%d", a, port);
        return;
    }
    const struct sockaddr_in *s4 = (const void *)sa;
    inet_ntop(AF_INET, &s4->sin_addr, a, sizeof a);
    snprintf(out, len, "%s:%d", a, ntohs(s4->sin_port));
}

int udp_open(const char *addr_port, int *fd, char *bound, size_t bound_len, char *why,
             size_t why_len)
{
    char host[256];
    int port;
    if (config_host_port(addr_port, host, sizeof host, &port) < 0) {
        td_why(why, why_len, "udp_listen: expected ADDR:PORT (PORT 0..65535), got '%s'",
               addr_port);
        return TD_EINVAL;
    }
    char ps[16];
    snprintf(ps, sizeof ps, "%d", port);
    struct addrinfo hints = {.ai_socktype = SOCK_DGRAM, .ai_flags = AI_PASSIVE | AI_NUMERICSERV},
                    *ai = NULL;
    int g = getaddrinfo(host, ps, &hints, &ai);
    if (g) {
        td_why(why, why_len, "udp_listen: cannot resolve %s: %s", host, gai_strerror(g));
        return g == EAI_AGAIN ? TD_EUNAVAIL : TD_EINVAL;
    }
    int s = socket(ai->ai_family, ai->ai_socktype | SOCK_CLOEXEC, 0);
    int e = s < 0 ? errno : bind(s, ai->ai_addr, ai->ai_addrlen) ? errno : 0;
    freeaddrinfo(ai);
    if (e) {
        if (s >= 0)
            close(s);
        td_why(why, why_len, "udp_listen: cannot listen on %s: %s", addr_port, strerror(e));
        return e == EADDRINUSE ? TD_EBUSY : TD_EINVAL;
    }
    int rcv = UDP_RCVBUF;
    (void)setsockopt(s, SOL_SOCKET, SO_RCVBUF, &rcv, sizeof rcv); /* capped by rmem_max */
    struct sockaddr_storage ss;
    socklen_t sl = sizeof ss;
    if (getsockname(s, (struct sockaddr *)&ss, &sl) == 0)
        addr_text((struct sockaddr *)&ss, bound, bound_len);
    else
        snprintf(bound, bound_len, "%s", addr_port);
    *fd = s;
    return 0;
}

static double unix_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

/* One datagram through the hub. */
static void take(udp_t *u, size_t n, bool truncated, const struct sockaddr *from)
{
    char why[200] = "";
    rig_result_t res;
    int rc;
    if (truncated) {
        rc = TD_ETOOBIG;
        td_why(why, sizeof why, "longer than %d bytes", UDP_DATAGRAM_MAX);
        rig_refused(u->rig, rc);
    } else {
        rc = rig_ingest(u->rig, INGEST_LP, u->buf, n, INGEST_NS, unix_now(), false, &u->batch,
                        &res, why, sizeof why);
    }
    rig_refusal_t why_kind = rig_refusal_of(rc);
    bool bad = rc && (truncated || why_kind == RIG_REFUSED_SYNTAX ||
                      why_kind == RIG_REFUSED_VALUE || why_kind == RIG_REFUSED_TOO_LARGE ||
                      rc == TD_ENOMEM);
    pthread_mutex_lock(&u->mu);
    u->st.datagrams++;
    if (!rc) {
        u->st.accepted++;
        u->st.samples += res.accepted;
    } else {
        if (bad)
            u->st.bad++;
        else
            u->st.dropped++;
        snprintf(u->st.last_error, sizeof u->st.last_error, "%s", why);
    }
    pthread_mutex_unlock(&u->mu);
    if (rc) {
        char src[80];
        addr_text(from, src, sizeof src);
        if (bad)
            LOG_RATELIMITED(LOG_WARNING, "udp", "datagram from %s refused: %s", src, why);
        else
            LOG_RATELIMITED(LOG_WARNING, "udp", "datagram from %s dropped: %s", src, why);
    }
}

static void *udp_main(void *arg)
{
    udp_t *u = arg;
    thread_name("td-udp");
    while (!atomic_load(&u->stop)) {
        struct pollfd p = {.fd = u->fd, .events = POLLIN};
        if (poll(&p, 1, POLL_MS) <= 0)
            continue;
        for (int k = 0; k < 1024 && !atomic_load(&u->stop); k++) { /* what the kernel holds */
            struct sockaddr_storage from;
            struct iovec iov = {.iov_base = u->buf, .iov_len = UDP_DATAGRAM_MAX};
            struct msghdr mh = {.msg_name = &from,
                                .msg_namelen = sizeof from,
                                .msg_iov = &iov,
                                .msg_iovlen = 1};
            ssize_t n = recvmsg(u->fd, &mh, MSG_DONTWAIT);
            if (n < 0) {
                if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR)
                    LOG_RATELIMITED(LOG_WARNING, "udp", "receive: %s", strerror(errno));
                break;
            }
            take(u, (size_t)n, (mh.msg_flags & MSG_TRUNC) != 0, (struct sockaddr *)&from);
        }
    }
    return NULL;
}

udp_t *udp_start(int fd, rig_t *rig, char *why, size_t why_len)
{
    udp_t *u = calloc(1, sizeof *u);
    char *buf = malloc(UDP_DATAGRAM_MAX + 1);
    if (!u || !buf) {
        free(u);
        free(buf);
        close(fd);
        td_why(why, why_len, "udp: out of memory");
        return NULL;
    }
    u->fd = fd;
    u->rig = rig;
    u->buf = buf;
    atomic_init(&u->stop, false);
    pthread_mutex_init(&u->mu, NULL);
    if (pthread_create(&u->thread, NULL, udp_main, u) != 0) {
        pthread_mutex_destroy(&u->mu);
        close(fd);
        free(buf);
        free(u);
        td_why(why, why_len, "udp: cannot start the listener thread");
        return NULL;
    }
    return u;
}

void udp_stop(udp_t *u)
{
    if (!u)
        return;
    atomic_store(&u->stop, true);
    pthread_join(u->thread, NULL);
    close(u->fd);
    ingest_batch_free(&u->batch);
    pthread_mutex_destroy(&u->mu);
    free(u->buf);
    free(u);
}

void udp_stats(udp_t *u, udp_stats_t *st)
{
    pthread_mutex_lock(&u->mu);
    *st = u->st;
    pthread_mutex_unlock(&u->mu);
}
