/* The API's listening socket: the bind address resolved, a TCP socket bound
 * and listening, made by api_open before the daemon touches its database
 * and handed to libmicrohttpd by api_serve (MHD_OPTION_LISTEN_SOCKET). */
#include "api/internal.h"

#include <errno.h>
#include <netdb.h>
#include <netinet/in.h>
#include <stdio.h>
#include <string.h>
#include <sys/socket.h>
#include <unistd.h>

#include "common/err.h"

/* The td_err code of a failed bind or listen: another process holds the
 * port (busy, may pass later), or the configuration cannot work here. */
static int bind_error(int e)
{
    return e == EADDRINUSE ? TD_EBUSY : e == ENOMEM || e == ENOBUFS ? TD_ENOMEM : TD_EINVAL;
}

int api_listen(const char *host, int port, int *fd_out, int *port_out, char *why, size_t why_len)
{
    *fd_out = -1;
    struct addrinfo hints, *ai = NULL;
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_UNSPEC;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
    char port_s[8];
    snprintf(port_s, sizeof port_s, "%d", port);
    int gai = getaddrinfo(host, port_s, &hints, &ai);
    if (gai != 0 || !ai) {
        td_why(why, why_len, "api: bind address %s: %s", host,
               gai == EAI_SYSTEM ? strerror(errno) : gai_strerror(gai));
        /* a resolver that cannot answer now may answer later */
        return gai == EAI_AGAIN ? TD_EUNAVAIL : TD_EINVAL;
    }
    bool v6 = ai->ai_family == AF_INET6;
    const char *lb = v6 ? "[" : "", *rb = v6 ? "]" : "";
    int rc = 0;
    int fd = socket(ai->ai_family, SOCK_STREAM | SOCK_CLOEXEC | SOCK_NONBLOCK, ai->ai_protocol);
    if (fd < 0) {
        td_why(why, why_len, "api: cannot listen on %s%s%s:%d: %s", lb, host, rb, port,
               strerror(errno));
        rc = errno == EAFNOSUPPORT ? TD_EINVAL : TD_ENOMEM;
        goto out_free_ai;
    }
    /* a restart must not wait for the previous run's TIME_WAIT connections */
    int on = 1;
    (void)setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &on, sizeof on);
    if (v6) {
        /* "::" takes IPv4 too; a specific IPv6 address only itself */
        const struct sockaddr_in6 *in6 = (const void *)ai->ai_addr;
        int only = !IN6_IS_ADDR_UNSPECIFIED(&in6->sin6_addr);
        (void)setsockopt(fd, IPPROTO_IPV6, IPV6_V6ONLY, &only, sizeof only);
    }
    if (bind(fd, ai->ai_addr, ai->ai_addrlen) != 0 || listen(fd, 128) != 0) {
        int e = errno;
        td_why(why, why_len, "api: cannot listen on %s%s%s:%d: %s%s", lb, host, rb, port,
               strerror(e),
               e == EACCES && port < 1024 ? " (ports below 1024 need CAP_NET_BIND_SERVICE)"
               : e == EADDRNOTAVAIL       ? " (not an address of this host)"
                                          : "");
        rc = bind_error(e);
        goto out_close;
    }
    struct sockaddr_storage ss;
    socklen_t sl = sizeof ss;
    if (getsockname(fd, (struct sockaddr *)&ss, &sl) != 0) {
        td_why(why, why_len, "api: cannot listen on %s%s%s:%d: %s", lb, host, rb, port,
               strerror(errno));
        rc = TD_EIO;
        goto out_close;
    }
    *port_out =
        ntohs(ss.ss_family == AF_INET6 ? ((const struct sockaddr_in6 *)(void *)&ss)->sin6_port
                                       : ((const struct sockaddr_in *)(void *)&ss)->sin_port);
    *fd_out = fd;
    freeaddrinfo(ai);
    return 0;

out_close:
    close(fd);
out_free_ai:
    freeaddrinfo(ai);
    return rc;
}
