/* daemon/notify.h against a real AF_UNIX datagram socket standing in for
 * the service manager: a path socket and an abstract one ('@') receive the
 * exact message, an unset variable is "no manager", bad addresses and a
 * socket nobody listens on are refused with their reason; the watchdog
 * interval follows $WATCHDOG_USEC and $WATCHDOG_PID. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/time.h>
#include <sys/un.h>
#include <unistd.h>

#include <cmocka.h>

#include "common/err.h"
#include "daemon/notify.h"

/* binds a datagram socket at name (a path, or '@' + abstract name); fd */
static int manager(const char *name)
{
    int fd = socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
    assert_true(fd >= 0);
    struct sockaddr_un sa = {.sun_family = AF_UNIX};
    size_t n = strlen(name);
    memcpy(sa.sun_path, name, n);
    if (name[0] == '@')
        sa.sun_path[0] = '\0';
    assert_int_equal(bind(fd, (struct sockaddr *)&sa,
                          (socklen_t)(offsetof(struct sockaddr_un, sun_path) + n)),
                     0);
    struct timeval tv = {2, 0}; /* a lost datagram fails the test, never hangs it */
    setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    return fd;
}

static void expect_datagram(int fd, const char *want)
{
    char got[256];
    ssize_t n = recv(fd, got, sizeof got - 1, 0);
    assert_true(n >= 0);
    got[n] = '\0';
    assert_string_equal(got, want);
}

static void test_path_socket(void **state)
{
    (void)state;
    char dir[] = "/tmp/test_notify.XXXXXX", path[64], why[256] = "";
    assert_non_null(mkdtemp(dir));
    snprintf(path, sizeof path, "%s/notify", dir);
    int fd = manager(path);
    setenv("NOTIFY_SOCKET", path, 1);
    assert_int_equal(notify_send("READY=1", why, sizeof why), 0);
    expect_datagram(fd, "READY=1");
    assert_int_equal(notify_send("WATCHDOG=1", why, sizeof why), 0);
    expect_datagram(fd, "WATCHDOG=1");
    assert_int_equal(notify_send("STOPPING=1\nSTATUS=stopping", why, sizeof why), 0);
    expect_datagram(fd, "STOPPING=1\nSTATUS=stopping");
    close(fd);
    /* the manager went away: refused, naming the socket */
    unlink(path);
    assert_int_equal(notify_send("READY=1", why, sizeof why), TD_EIO);
    assert_non_null(strstr(why, path));
    rmdir(dir);
    unsetenv("NOTIFY_SOCKET");
}

static void test_abstract_socket(void **state)
{
    (void)state;
    char name[64], why[256] = "";
    snprintf(name, sizeof name, "@torsiond-test-notify-%ld", (long)getpid());
    int fd = manager(name);
    setenv("NOTIFY_SOCKET", name, 1);
    assert_int_equal(notify_send("READY=1", why, sizeof why), 0);
    expect_datagram(fd, "READY=1");
    close(fd);
    unsetenv("NOTIFY_SOCKET");
}

static void test_unset_and_bad(void **state)
{
    (void)state;
    char why[256] = "";
    unsetenv("NOTIFY_SOCKET");
    assert_int_equal(notify_send("READY=1", why, sizeof why), NOTIFY_UNSET);
    setenv("NOTIFY_SOCKET", "", 1);
    assert_int_equal(notify_send("READY=1", why, sizeof why), NOTIFY_UNSET);
    setenv("NOTIFY_SOCKET", "relative/sock", 1);
    assert_int_equal(notify_send("READY=1", why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "relative/sock"));
    char longp[200];
    memset(longp, 'a', sizeof longp - 1);
    longp[0] = '/';
    longp[sizeof longp - 1] = '\0';
    setenv("NOTIFY_SOCKET", longp, 1);
    why[0] = '\0';
    assert_int_equal(notify_send("READY=1", why, sizeof why), TD_EINVAL);
    assert_non_null(strstr(why, "at most"));
    unsetenv("NOTIFY_SOCKET");
}

static void test_watchdog_interval(void **state)
{
    (void)state;
    unsetenv("WATCHDOG_USEC");
    unsetenv("WATCHDOG_PID");
    assert_true(notify_watchdog_s() == 0);
    setenv("WATCHDOG_USEC", "10000000", 1);
    assert_true(notify_watchdog_s() == 10.0);
    char pid[32];
    snprintf(pid, sizeof pid, "%ld", (long)getpid());
    setenv("WATCHDOG_PID", pid, 1);
    assert_true(notify_watchdog_s() == 10.0);
    snprintf(pid, sizeof pid, "%ld", (long)getpid() + 1);
    setenv("WATCHDOG_PID", pid, 1); /* meant for another process */
    assert_true(notify_watchdog_s() == 0);
    unsetenv("WATCHDOG_PID");
    setenv("WATCHDOG_USEC", "10s", 1);
    assert_true(notify_watchdog_s() == 0);
    setenv("WATCHDOG_USEC", "0", 1);
    assert_true(notify_watchdog_s() == 0);
    unsetenv("WATCHDOG_USEC");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_path_socket),
        cmocka_unit_test(test_abstract_socket),
        cmocka_unit_test(test_unset_and_bad),
        cmocka_unit_test(test_watchdog_interval),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
