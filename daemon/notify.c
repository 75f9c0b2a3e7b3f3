/* sd_notify(3)'s datagram protocol over $NOTIFY_SOCKET, written out
 * (docs/operations.md, "systemd"): the address rules are sd_notify's own
 * (a leading '@' means the abstract namespace, the name's length is the
 * address length, no terminating NUL). */
#include "daemon/notify.h"

#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/un.h>
#include <unistd.h>

#include "common/err.h"

int notify_send(const char *msg, char *why, size_t why_len)
{
    const char *path = getenv("NOTIFY_SOCKET");
    if (!path || !*path)
        return NOTIFY_UNSET;
    struct sockaddr_un sa = {.sun_family = AF_UNIX};
    size_t n = strlen(path);
    if ((path[0] != '/' && path[0] != '@') || n >= sizeof sa.sun_path || n < 2) {
        td_why(why, why_len, "notify: NOTIFY_SOCKET '%.108s': expected /path or @name of at most %zu "
               "characters", path, sizeof sa.sun_path - 1);
        return TD_EINVAL;
    }
    memcpy(sa.sun_path, path, n);
    if (sa.sun_path[0] == '@')
        sa.sun_path[0] = '\0'; /* abstract: the name is the bytes after the NUL */
    socklen_t alen = (socklen_t)(offsetof(struct sockaddr_un, sun_path) + n);
    int fd = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    if (fd < 0) {
        td_why(why, why_len, "notify: socket: %s", strerror(errno));
        return TD_EIO;
    }
    int rc = 0;
    ssize_t sent;
    do
        sent = sendto(fd, msg, strlen(msg), MSG_NOSIGNAL, (struct sockaddr *)&sa, alen);
    while (sent < 0 && errno == EINTR);
    if (sent < 0) {
        td_why(why, why_len, "notify: %s: %s", path, strerror(errno));
        rc = TD_EIO;
    }
    close(fd);
    return rc;
}

/* a positive whole number in decimal digits, or 0 */
static unsigned long long whole(const char *s)
{
    if (!s || !*s || strspn(s, "0123456789") != strlen(s) || strlen(s) > 19)
        return 0;
    return strtoull(s, NULL, 10);
}

double notify_watchdog_s(void)
{
    unsigned long long usec = whole(getenv("WATCHDOG_USEC"));
    const char *pid = getenv("WATCHDOG_PID");
    if (usec == 0 || (pid && *pid && whole(pid) != (unsigned long long)getpid()))
        return 0;
    return 1e-6 * (double)usec;
}
