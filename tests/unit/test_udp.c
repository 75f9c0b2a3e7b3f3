/* The UDP listener (daemon/udp.h) on a free loopback port feeding a real
 * hub (daemon/rig.h) with a fake store: datagrams of one or more lines reach
 * the rig source, a bad datagram is counted bad and nothing of it taken, one
 * storage refuses is counted dropped, a burst is read whole; bind errors are
 * refused with their reason. Also under ThreadSanitizer. */
#include <arpa/inet.h>
#include <math.h>
#include <netinet/in.h>
#include <pthread.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include <cmocka.h>

#include "common/err.h"
#include "common/log.h"
#include "daemon/config.h"
#include "daemon/udp.h"

static atomic_int store_rc, store_calls;

static int fake_store(void *ctx, const ingest_sample_t *s, size_t n, bool wait,
                      rig_store_counts_t *out, char *why, size_t why_len)
{
    (void)ctx;
    (void)s;
    assert_false(wait); /* UDP never waits */
    atomic_fetch_add(&store_calls, 1);
    int rc = atomic_load(&store_rc);
    if (rc) {
        td_why(why, why_len, "storage: the queue is full");
        return rc;
    }
    *out = (rig_store_counts_t){.stored = n};
    return 0;
}

static double unix_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

static void nap_ms(int ms)
{
    struct timespec ts = {0, (long)ms * 1000000L};
    nanosleep(&ts, NULL);
}

static void test_open_errors(void **state)
{
    (void)state;
    char why[200], bound[64];
    int fd;
    assert_int_equal(udp_open("nonsense", &fd, bound, sizeof bound, why, sizeof why), TD_EINVAL);
    assert_string_equal(why, "udp_listen: expected ADDR:PORT (PORT 0..65535), got 'nonsense'");
    assert_int_equal(udp_open("127.0.0.1:0", &fd, bound, sizeof bound, why, sizeof why), 0);
    int port = atoi(strrchr(bound, ':') + 1);
    assert_true(port > 0 && !strncmp(bound, "127.0.0.1:", 10));
    char again[32];
    snprintf(again, sizeof again, "127.0.0.1:%d", port);
    int fd2;
    assert_int_equal(udp_open(again, &fd2, bound, sizeof bound, why, sizeof why), TD_EBUSY);
    char want[96];
    snprintf(want, sizeof want, "udp_listen: cannot listen on %s: Address already in use", again);
    assert_string_equal(why, want);
    close(fd);
    /* an address that is not this host's */
    assert_int_equal(udp_open("192.0.2.1:0", &fd, bound, sizeof bound, why, sizeof why),
                     TD_EINVAL);
    assert_non_null(strstr(why, "Cannot assign requested address"));
    udp_stop(NULL);
}

typedef struct {
    chanmap_t *map;
    source_t *src;
    rig_t *rig;
    udp_t *udp;
    int port, tx;
} fixture_t;

static void open_all(fixture_t *f)
{
    memset(f, 0, sizeof *f);
    config_t c;
    config_default(&c);
    char why[200], bound[64];
    assert_int_equal(config_channel_map(&c, &f->map, why, sizeof why), 0);
    f->src = source_rig_create(why, sizeof why);
    rig_config_t rc = {.source = f->src, .map = f->map, .store = fake_store,
                       .max_future_s = 60, .max_past_s = 86400};
    f->rig = rig_create(&rc, why, sizeof why);
    assert_non_null(f->rig);
    int fd;
    assert_int_equal(udp_open("127.0.0.1:0", &fd, bound, sizeof bound, why, sizeof why), 0);
    f->port = atoi(strrchr(bound, ':') + 1);
    f->udp = udp_start(fd, f->rig, why, sizeof why);
    assert_non_null(f->udp);
    f->tx = socket(AF_INET, SOCK_DGRAM, 0);
    struct sockaddr_in sa = {.sin_family = AF_INET,
                             .sin_port = htons((uint16_t)f->port),
                             .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
    assert_int_equal(connect(f->tx, (struct sockaddr *)&sa, sizeof sa), 0);
    atomic_store(&store_rc, 0);
    atomic_store(&store_calls, 0);
}

static void close_all(fixture_t *f)
{
    udp_stop(f->udp);
    close(f->tx);
    rig_destroy(f->rig);
    source_destroy(f->src);
    chanmap_destroy(f->map);
}

static void send_text(fixture_t *f, const char *text)
{
    assert_int_equal(send(f->tx, text, strlen(text), 0), (ssize_t)strlen(text));
}

/* waits (at most 2 s) until the listener has seen n datagrams */
static void wait_datagrams(fixture_t *f, unsigned long n, udp_stats_t *st)
{
    for (int i = 0; i < 400; i++) {
        udp_stats(f->udp, st);
        if (st->datagrams >= n)
            return;
        nap_ms(5);
    }
    fail_msg("the listener saw %lu datagrams of %lu", st->datagrams, n);
}

static void test_datagrams(void **state)
{
    (void)state;
    fixture_t f;
    open_all(&f);
    double t = unix_now();
    char text[256];
    snprintf(text, sizeof text,
             "torsion housing_torque_Nm=410.5 %lld\ntorsion housing_angle_rad=0.01 %lld\n",
             (long long)(t * 1e9), (long long)(t * 1e9));
    send_text(&f, text);
    udp_stats_t st;
    wait_datagrams(&f, 1, &st);
    assert_int_equal(st.accepted, 1);
    assert_int_equal(st.samples, 2);
    source_meas_t m;
    assert_int_equal(f.src->ops->read(f.src, &m), 0);
    assert_true(m.v[FRAME_CH_housing_torque_Nm] == 410.5);
    assert_true(m.v[FRAME_CH_housing_angle_rad] == 0.01);
    /* bad: nothing of it is taken (its first line is fine) */
    snprintf(text, sizeof text,
             "torsion housing_torque_Nm=1 %lld\ntorsion housing_torque_Nm=\"x\" %lld\n",
             (long long)(t * 1e9) + 1000, (long long)(t * 1e9) + 2000);
    send_text(&f, text);
    wait_datagrams(&f, 2, &st);
    assert_int_equal(st.bad, 1);
    assert_non_null(strstr(st.last_error, "line 2"));
    assert_int_equal(f.src->ops->read(f.src, &m), 0);
    assert_true(m.v[FRAME_CH_housing_torque_Nm] == 410.5);
    /* storage cannot take it: dropped, the newest value taken all the same */
    atomic_store(&store_rc, TD_EBUSY);
    snprintf(text, sizeof text, "torsion housing_torque_Nm=7 %lld\n", (long long)(t * 1e9) + 3000);
    send_text(&f, text);
    wait_datagrams(&f, 3, &st);
    assert_int_equal(st.dropped, 1);
    assert_string_equal(st.last_error, "storage: the queue is full");
    assert_int_equal(f.src->ops->read(f.src, &m), 0);
    assert_true(m.v[FRAME_CH_housing_torque_Nm] == 7);
    rig_stats_t rs;
    rig_stats(f.rig, &rs);
    assert_int_equal(rs.dropped, 1);
    assert_int_equal(rs.refused[RIG_REFUSED_VALUE], 1);
    close_all(&f);
}

static void test_burst(void **state)
{
    (void)state;
    fixture_t f;
    open_all(&f);
    long long t0 = (long long)(unix_now() * 1e9);
    const int n = 200; /* within the default socket buffer, whatever the listener is doing */
    for (int i = 0; i < n; i++) {
        char text[128];
        snprintf(text, sizeof text, "torsion housing_torque_Nm=%d %lld\n", i, t0 + 1000000LL * i);
        send_text(&f, text);
    }
    udp_stats_t st;
    wait_datagrams(&f, n, &st);
    assert_int_equal(st.accepted, n);
    assert_int_equal(atomic_load(&store_calls), n);
    source_meas_t m;
    assert_int_equal(f.src->ops->read(f.src, &m), 0);
    assert_true(m.v[FRAME_CH_housing_torque_Nm] == n - 1);
    close_all(&f);
}

int main(void)
{
    log_set_level(LOG_ERR);
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_open_errors),
        cmocka_unit_test(test_datagrams),
        cmocka_unit_test(test_burst),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
