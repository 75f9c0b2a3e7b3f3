/* The command out (daemon/cmdout.h): the line's exact form, datagrams to a
 * receiver on a free loopback port with the posted commands in order, the
 * newest one always sent when the sender falls behind (the rest counted as
 * skipped), send errors counted, the hook, bad targets refused. Also under
 * ThreadSanitizer (the slot between the posting thread and the sender). */
#include <arpa/inet.h>
#include <errno.h>
#include <math.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "common/err.h"
#include "daemon/cmdout.h"

static void nap_ms(int ms)
{
    struct timespec ts = {ms / 1000, (long)(ms % 1000) * 1000000L};
    nanosleep(&ts, NULL);
}

static engine_command_t cmd(uint64_t seq)
{
    return (engine_command_t){.seq = seq,
                              .t = 1734000000.0 + 1e-3 * (double)seq,
                              .damping_Nspm = 1125.5 + (double)seq,
                              .mode = CTL_SEMI_ACTIVE,
                              .fallback = seq % 2,
                              .sample_t = 1734000000.0012345 + 1e-3 * (double)seq,
                              .ctl_t = 12.25};
}

static void test_format(void **state)
{
    (void)state;
    buf_t b = BUF_INIT;
    engine_command_t c = cmd(7);
    cmdout_format(&c, &b);
    char want[256];
    snprintf(want, sizeof want,
             "torsion_command damping_Nspm=1132.5,fallback=1i,sample_t=%.17g,ctl_t=12.25,seq=7i ",
             c.sample_t);
    assert_true(strncmp(buf_str(&b), want, strlen(want)) == 0);
    /* the time stamp in ns, as exact as the double (0.24 us apart at this epoch) */
    long long ns = strtoll(buf_str(&b) + strlen(want), NULL, 10);
    assert_true(llabs(ns - 1734000000007000000LL) < 250);
    /* the numbers read back as the same doubles */
    const char *p = strstr(buf_str(&b), "sample_t=") + 9;
    assert_true(strtod(p, NULL) == c.sample_t);
    buf_reset(&b);
    c.sample_t = NAN; /* no sample yet: the field is left out */
    c.fallback = false;
    c.ctl_t = NAN;
    cmdout_format(&c, &b);
    assert_true(strncmp(buf_str(&b), "torsion_command damping_Nspm=1132.5,fallback=0i,seq=7i 17",
                        56) == 0);
    c.t = 1.5; /* an exact one */
    buf_reset(&b);
    cmdout_format(&c, &b);
    assert_string_equal(buf_str(&b),
                        "torsion_command damping_Nspm=1132.5,fallback=0i,seq=7i 1500000000");
    buf_reset(&b);
}

/* a receiver on 127.0.0.1, port in *port */
static int receiver(int *port)
{
    int fd = socket(AF_INET, SOCK_DGRAM, 0);
    assert_true(fd >= 0);
    struct sockaddr_in sa = {.sin_family = AF_INET, .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
    assert_int_equal(bind(fd, (struct sockaddr *)&sa, sizeof sa), 0);
    socklen_t sl = sizeof sa;
    assert_int_equal(getsockname(fd, (struct sockaddr *)&sa, &sl), 0);
    *port = ntohs(sa.sin_port);
    return fd;
}

/* one datagram within ms, NUL-terminated in buf; its length or -1 */
static int recv_one(int fd, char *buf, size_t len, int ms)
{
    struct pollfd p = {.fd = fd, .events = POLLIN};
    if (poll(&p, 1, ms) != 1)
        return -1;
    ssize_t n = recv(fd, buf, len - 1, 0);
    if (n < 0)
        return -1;
    buf[n] = '\0';
    return (int)n;
}

static struct {
    pthread_mutex_t mu;
    int delay_ms; /* the first call sleeps this long: a sender falling behind */
    int calls;
    uint64_t last_seq;
    char last_line[256];
} H = {.mu = PTHREAD_MUTEX_INITIALIZER};

static void hook(void *ctx, const engine_command_t *c, const char *line, size_t len)
{
    assert_ptr_equal(ctx, &H);
    pthread_mutex_lock(&H.mu);
    int delay = H.calls++ == 0 ? H.delay_ms : 0;
    H.last_seq = c->seq;
    snprintf(H.last_line, sizeof H.last_line, "%.*s", (int)len, line);
    pthread_mutex_unlock(&H.mu);
    if (delay)
        nap_ms(delay);
}

static int hook_calls(void)
{
    pthread_mutex_lock(&H.mu);
    int n = H.calls;
    pthread_mutex_unlock(&H.mu);
    return n;
}

static cmdout_t *start_to(int port, bool with_hook)
{
    char target[64], why[200] = "";
    snprintf(target, sizeof target, "127.0.0.1:%d", port);
    cmdout_config_t cfg = {.target = target, .hook = with_hook ? hook : NULL, .hook_ctx = &H};
    int rc = 1;
    cmdout_t *c = cmdout_start(&cfg, &rc, why, sizeof why);
    if (!c)
        fail_msg("cmdout_start: %s", why);
    assert_int_equal(rc, 0);
    return c;
}

static void test_datagrams_in_order(void **state)
{
    (void)state;
    int port;
    int fd = receiver(&port);
    pthread_mutex_lock(&H.mu);
    H.calls = 0;
    pthread_mutex_unlock(&H.mu);
    cmdout_t *c = start_to(port, true);
    cmdout_stats_t st;
    cmdout_stats(c, &st);
    char want_target[32];
    snprintf(want_target, sizeof want_target, "127.0.0.1:%d", port);
    assert_string_equal(st.target, want_target);
    char got[512];
    for (uint64_t s = 1; s <= 50; s++) {
        engine_command_t e = cmd(s);
        cmdout_post(c, &e);
        assert_true(recv_one(fd, got, sizeof got, 2000) > 0);
        buf_t b = BUF_INIT;
        cmdout_format(&e, &b);
        assert_string_equal(got, buf_str(&b));
        buf_reset(&b);
    }
    /* the same command posted again is not sent again */
    engine_command_t e = cmd(50);
    cmdout_post(c, &e);
    assert_int_equal(recv_one(fd, got, sizeof got, 50), -1);
    for (int i = 0; i < 200 && hook_calls() < 50; i++) /* the hook runs after the send */
        nap_ms(5);
    cmdout_stats(c, &st);
    assert_int_equal(st.sent, 50);
    assert_int_equal(st.errors, 0);
    assert_int_equal(st.skipped, 0);
    assert_int_equal(st.hooked, 50);
    pthread_mutex_lock(&H.mu);
    assert_int_equal(H.calls, 50);
    assert_int_equal(H.last_seq, 50);
    assert_non_null(strstr(H.last_line, ",seq=50i "));
    pthread_mutex_unlock(&H.mu);
    cmdout_stop(c);
    close(fd);
}

/* Posting far faster than one datagram per post: the newest command always
 * goes out, and every command is sent or counted as skipped. */
static void test_burst_sends_the_newest(void **state)
{
    (void)state;
    int port;
    int fd = receiver(&port);
    int big = 1 << 20;
    setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
    pthread_mutex_lock(&H.mu);
    H.calls = 0;
    H.delay_ms = 20; /* behind from the first command on */
    pthread_mutex_unlock(&H.mu);
    cmdout_t *c = start_to(port, true);
    const uint64_t n = 20000;
    for (uint64_t s = 1; s <= n; s++) {
        engine_command_t e = cmd(s);
        cmdout_post(c, &e);
    }
    char got[512], last[512] = "";
    uint64_t first = 0, prev = 0;
    int received = 0;
    while (recv_one(fd, got, sizeof got, 500) > 0) {
        const char *p = strstr(got, ",seq=");
        assert_non_null(p);
        uint64_t s = strtoull(p + 5, NULL, 10);
        assert_true(s > prev); /* in order */
        prev = s;
        if (!first)
            first = s;
        received++;
        snprintf(last, sizeof last, "%s", got);
        if (s == n)
            break;
    }
    assert_int_equal(prev, n);
    cmdout_stats_t st;
    for (int i = 0; i < 200; i++) { /* counted just after the send */
        cmdout_stats(c, &st);
        if (st.sent == (unsigned long)received)
            break;
        nap_ms(5);
    }
    assert_int_equal(st.sent, (unsigned long)received);
    assert_int_equal(st.sent + st.skipped, n);
    assert_true(first >= 1);
    assert_true(st.skipped > 0); /* it slept 20 ms in its first hook */
    cmdout_stop(c);
    pthread_mutex_lock(&H.mu);
    H.delay_ms = 0;
    pthread_mutex_unlock(&H.mu);
    close(fd);
}

static void test_send_errors(void **state)
{
    (void)state;
    int port;
    int fd = receiver(&port);
    close(fd); /* nobody listens there now: loopback answers ICMP port unreachable */
    cmdout_t *c = start_to(port, false);
    cmdout_stats_t st = {0};
    for (uint64_t s = 1; s <= 200 && st.errors == 0; s++) {
        engine_command_t e = cmd(s);
        cmdout_post(c, &e);
        nap_ms(2);
        cmdout_stats(c, &st);
    }
    assert_true(st.errors > 0);
    assert_string_equal(st.last_error, strerror(ECONNREFUSED));
    cmdout_stop(c);
}

static void test_no_target_and_bad_ones(void **state)
{
    (void)state;
    char why[200];
    int rc;
    cmdout_config_t cfg = {.target = "", .hook = hook, .hook_ctx = &H};
    pthread_mutex_lock(&H.mu);
    H.calls = 0;
    pthread_mutex_unlock(&H.mu);
    cmdout_t *c = cmdout_start(&cfg, &rc, why, sizeof why);
    assert_non_null(c);
    engine_command_t e = cmd(1);
    cmdout_post(c, &e);
    for (int i = 0; i < 200 && hook_calls() == 0; i++)
        nap_ms(5);
    cmdout_stats_t st;
    cmdout_stats(c, &st);
    assert_int_equal(st.sent, 0);
    assert_int_equal(st.hooked, 1);
    assert_string_equal(st.target, "");
    cmdout_stop(c);
    cmdout_stop(NULL);

    cfg.target = "127.0.0.1";
    assert_null(cmdout_start(&cfg, &rc, why, sizeof why));
    assert_int_equal(rc, TD_EINVAL);
    assert_string_equal(why, "command_udp: expected HOST:PORT (PORT 1..65535), got '127.0.0.1'");
    cfg.target = "127.0.0.1:0";
    assert_null(cmdout_start(&cfg, &rc, why, sizeof why));
    assert_int_equal(rc, TD_EINVAL);
    cfg.target = "no.such.host.invalid:9000";
    assert_null(cmdout_start(&cfg, &rc, why, sizeof why));
    assert_true(rc == TD_EINVAL || rc == TD_EUNAVAIL);
    assert_non_null(strstr(why, "command_udp: cannot resolve no.such.host.invalid: "));
}

/* the seq of a received line (0 if none) */
static uint64_t seq_of(const char *line)
{
    const char *p = strstr(line, ",seq=");
    return p ? strtoull(p + 5, NULL, 10) : 0;
}

/* cmdout_on_command: cmdout_post through a void * context, in the shape of
 * engine_config_t.on_command. Each command is delivered to the receiver as
 * cmdout_format writes it; after a burst the newest one arrives. */
static void test_on_command(void **state)
{
    (void)state;
    int port;
    int fd = receiver(&port);
    int big = 1 << 20;
    setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
    cmdout_t *c = start_to(port, false);
    void (*on_command)(void *, const engine_command_t *) = cmdout_on_command;
    void *ctx = c;
    char got[512];
    for (uint64_t s = 1; s <= 10; s++) {
        engine_command_t e = cmd(s);
        on_command(ctx, &e);
        assert_true(recv_one(fd, got, sizeof got, 2000) > 0);
        buf_t b = BUF_INIT;
        cmdout_format(&e, &b);
        assert_string_equal(got, buf_str(&b));
        buf_reset(&b);
    }
    /* a burst: whatever is skipped, the newest arrives, last */
    for (uint64_t s = 11; s <= 5000; s++) {
        engine_command_t e = cmd(s);
        on_command(ctx, &e);
    }
    uint64_t prev = 10;
    for (int i = 0; i < 6000 && prev != 5000; i++) {
        if (recv_one(fd, got, sizeof got, 2000) < 0)
            break;
        uint64_t s = seq_of(got);
        assert_true(s > prev);
        prev = s;
    }
    assert_int_equal(prev, 5000);
    assert_int_equal(recv_one(fd, got, sizeof got, 50), -1); /* nothing after the newest */
    cmdout_stats_t st;
    for (int i = 0; i < 2000; i++) { /* at most 10 s: a loaded machine */
        cmdout_stats(c, &st);
        if (st.sent + st.skipped == 5000)
            break;
        nap_ms(5);
    }
    assert_int_equal(st.sent + st.skipped, 5000);
    assert_int_equal(st.errors, 0);
    cmdout_stop(c);
    close(fd);
}

static engine_command_t g_last; /* the engine's latest command: read after engine_stop joins */

static void on_command_rec(void *ctx, const engine_command_t *cmd_)
{
    g_last = *cmd_;
    cmdout_on_command(ctx, cmd_);
}

/* Wired as the daemon wires it (engine_config_t.on_command, command_ctx the
 * cmdout_t): a running engine's commands reach the receiver in order, and the
 * last command of the run is the last datagram, as cmdout_format writes it. */
static void test_on_command_engine(void **state)
{
    (void)state;
    int port;
    int fd = receiver(&port);
    int big = 1 << 20;
    setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &big, sizeof big);
    cmdout_t *c = start_to(port, false);
    plant_t p;
    assert_int_equal(plant_reference(&p), 0);
    engine_config_t ec = {.plant = &p,
                          .period_s = 1e-3,
                          .ring_frames = 1 << 10,
                          .on_command = on_command_rec,
                          .command_ctx = c};
    sim_config_default(&ec.sim);
    ec.initial = (setpoints_t){.mode = CTL_SEMI_ACTIVE,
                               .damping_Nspm = 1125,
                               .epsilon = 1,
                               .c_base_Nspm = 1125,
                               .smoothing_s = 5e-3,
                               .k = 1,
                               .a = 1,
                               .load_kind = LOAD_SQUARE,
                               .seed = 1,
                               .speed_factor = 1};
    char why[256] = "";
    memset(&g_last, 0, sizeof g_last);
    engine_t *e = engine_create(&ec, why, sizeof why);
    if (!e)
        fail_msg("engine_create: %s", why);
    assert_int_equal(engine_start(e), 0);
    char got[512], last_line[512] = "";
    uint64_t prev = 0;
    int received = 0;
    for (int i = 0; i < 100; i++) { /* about 0.1 s of periods */
        if (recv_one(fd, got, sizeof got, 2000) < 0)
            break;
        assert_true(strncmp(got, "torsion_command damping_Nspm=", 29) == 0);
        uint64_t s = seq_of(got);
        assert_true(s > prev);
        prev = s;
        received++;
    }
    engine_stop(e); /* joined: g_last is the run's last command */
    assert_int_equal(received, 100);
    assert_true(g_last.seq >= prev);
    for (int i = 0; i < 20000 && prev != g_last.seq; i++) {
        if (recv_one(fd, got, sizeof got, 2000) < 0)
            break;
        uint64_t s = seq_of(got);
        assert_true(s > prev);
        prev = s;
        snprintf(last_line, sizeof last_line, "%s", got);
    }
    assert_int_equal(prev, g_last.seq);
    if (last_line[0]) { /* the newest as formatted */
        buf_t b = BUF_INIT;
        cmdout_format(&g_last, &b);
        assert_string_equal(last_line, buf_str(&b));
        buf_reset(&b);
    }
    assert_int_equal(recv_one(fd, got, sizeof got, 50), -1);
    cmdout_stats_t st;
    for (int i = 0; i < 2000; i++) { /* at most 10 s: a loaded machine */
        cmdout_stats(c, &st);
        if (st.sent + st.skipped == g_last.seq)
            break;
        nap_ms(5);
    }
    assert_int_equal(st.sent + st.skipped, g_last.seq);
    assert_int_equal(st.errors, 0);
    engine_destroy(e);
    cmdout_stop(c);
    close(fd);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_format),
        cmocka_unit_test(test_datagrams_in_order),
        cmocka_unit_test(test_burst_sends_the_newest),
        cmocka_unit_test(test_send_errors),
        cmocka_unit_test(test_no_target_and_bad_ones),
        cmocka_unit_test(test_on_command),
        cmocka_unit_test(test_on_command_engine),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
