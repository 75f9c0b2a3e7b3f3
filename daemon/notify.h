/* The service manager's notification protocol (sd_notify(3)) without
 * libsystemd: one datagram of "KEY=VALUE" lines to the AF_UNIX socket named
 * by $NOTIFY_SOCKET (a path, or "@name" for the abstract namespace), and
 * the watchdog interval systemd passes in $WATCHDOG_USEC / $WATCHDOG_PID.
 * No state, no thread: any thread may call these; each send opens and
 * closes its own socket. */
#ifndef TORSION_NOTIFY_H
#define TORSION_NOTIFY_H

#include <stddef.h>

#define NOTIFY_UNSET 1 /* notify_send's outcome when no manager listens */

/* Sends msg ("READY=1", "WATCHDOG=1", "STOPPING=1", "RELOADING=1",
 * "STATUS=...", several joined by '\n') as one datagram to $NOTIFY_SOCKET.
 * Returns 0 when sent, NOTIFY_UNSET when the variable is unset or empty
 * (not under a service manager: nothing to do), or with why TD_EINVAL (an
 * address that is neither "/path" nor "@name", or longer than sun_path
 * holds) / TD_EIO (socket or sendto failed: "notify: /run/...: Connection
 * refused"). msg is not kept. */
int notify_send(const char *msg, char *why, size_t why_len);

/* The watchdog interval the manager asks for, in seconds: $WATCHDOG_USEC
 * when it is a positive whole number and $WATCHDOG_PID is unset or this
 * process's pid; 0 otherwise (no watchdog, or one meant for another
 * process). A service pings at half of it. */
double notify_watchdog_s(void);

#endif
