/* The rig's loop over UDP as a rig sees it (bench/latency.sh): a sample of
 * the controller's channels at 1 kHz to torsiond's udp_listen, each stamped
 * with its own 1 ms slot and sent at a random point of it, and the command datagrams (command_udp)
 * received meanwhile; the latency of a sample is from just before its send to the arrival of the
 * first command whose sample_t is its time stamp, both on CLOCK_REALTIME of this machine. Samples
 * no period used (a newer one was there first) are counted apart.
 *
 * Usage: udp_latency RX_PORT_FILE TARGET_PORT_FILE SECONDS
 *   binds the receiver on a free loopback port and writes it to
 *   RX_PORT_FILE (for torsiond --command-udp), waits (10 s at most) for
 *   TARGET_PORT_FILE to hold torsiond's UDP port, sends for SECONDS, waits
 *   0.2 s for the last commands, and prints one JSON line:
 *   {"sent", "used", "unused", "p50_ms", "p90_ms", "p99_ms", "max_ms", "late_sends"}.
 * Exit 0, 1 on a socket error or timeout, 2 on bad usage. */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <errno.h>
#include <math.h>
#include <netinet/in.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

typedef struct {
    int fd;
    long n;                   /* samples planned */
    int64_t first_ms;         /* the first sample's time stamp, Unix ms */
    _Atomic int64_t *sent_ns; /* per sample: CLOCK_REALTIME just before its send, 0: not yet */
    _Atomic int64_t *got_ns;  /* per sample: the first command naming it, 0: none */
    atomic_bool stop;
} shared_t;

static int64_t now_ns(clockid_t c)
{
    struct timespec ts;
    clock_gettime(c, &ts);
    return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

static void *receiver(void *arg)
{
    shared_t *s = arg;
    char buf[2048];
    while (!atomic_load(&s->stop)) {
        ssize_t k = recv(s->fd, buf, sizeof buf - 1, 0);
        int64_t at = now_ns(CLOCK_REALTIME);
        if (k <= 0)
            continue; /* the 50 ms timeout: look at stop */
        buf[k] = '\0';
        const char *p = strstr(buf, "sample_t=");
        if (!p)
            continue;
        double st = strtod(p + 9, NULL);
        long i = (long)llround(st * 1000.0) - (long)s->first_ms;
        if (i >= 0 && i < s->n && s->sent_ns[i] && !s->got_ns[i])
            s->got_ns[i] = at;
    }
    return NULL;
}

static int cmp64(const void *a, const void *b)
{
    int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv)
{
    if (argc != 4 || atof(argv[3]) <= 0 || atof(argv[3]) > 600) {
        fprintf(stderr,
                "usage: udp_latency RX_PORT_FILE TARGET_PORT_FILE SECONDS (0 < S <= 600)\n");
        return 2;
    }
    shared_t s = {0};
    s.n = (long)(atof(argv[3]) * 1000);
    s.sent_ns = calloc((size_t)s.n, sizeof *s.sent_ns);
    s.got_ns = calloc((size_t)s.n, sizeof *s.got_ns);
    int rx = socket(AF_INET, SOCK_DGRAM, 0), tx = socket(AF_INET, SOCK_DGRAM, 0);
    if (!s.sent_ns || !s.got_ns || rx < 0 || tx < 0) {
        fprintf(stderr, "udp_latency: %s\n", strerror(errno));
        return 1;
    }
    struct sockaddr_in a = {.sin_family = AF_INET, .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
    socklen_t al = sizeof a;
    struct timeval tv = {0, 50000};
    setsockopt(rx, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
    if (bind(rx, (struct sockaddr *)&a, sizeof a) || getsockname(rx, (struct sockaddr *)&a, &al)) {
        fprintf(stderr, "udp_latency: bind: %s\n", strerror(errno));
        return 1;
    }
    char tmpname[4096];
    snprintf(tmpname, sizeof tmpname, "%s.tmp", argv[1]);
    FILE *f = fopen(tmpname, "w");
    if (!f || fprintf(f, "%d\n", ntohs(a.sin_port)) < 0 || fclose(f) || rename(tmpname, argv[1])) {
        fprintf(stderr, "udp_latency: %s: %s\n", argv[1], strerror(errno));
        return 1;
    }
    int port = 0;
    for (int i = 0; i < 200 && port <= 0; i++) {
        FILE *g = fopen(argv[2], "r");
        if (g) {
            if (fscanf(g, "%d", &port) != 1)
                port = 0;
            fclose(g);
        }
        if (port <= 0)
            usleep(50000);
    }
    if (port <= 0 || port > 65535) {
        fprintf(stderr, "udp_latency: no port in %s after 10 s\n", argv[2]);
        return 1;
    }
    struct sockaddr_in d = {.sin_family = AF_INET,
                            .sin_port = htons((uint16_t)port),
                            .sin_addr.s_addr = htonl(INADDR_LOOPBACK)};
    if (connect(tx, (struct sockaddr *)&d, sizeof d)) {
        fprintf(stderr, "udp_latency: connect: %s\n", strerror(errno));
        return 1;
    }
    s.fd = rx;
    pthread_t th;
    if (pthread_create(&th, NULL, receiver, &s)) {
        fprintf(stderr, "udp_latency: thread\n");
        return 1;
    }
    /* sample i is stamped with its own ms of the wall clock and sent at a
     * random point of that ms (a rig's clock has no phase in common with the
     * engine's periods; sent on the ms, every sample would arrive just after
     * a period read and wait a whole one), on a monotonic deadline */
    unsigned seed = 12345;
    int64_t real0 = now_ns(CLOCK_REALTIME), mono0 = now_ns(CLOCK_MONOTONIC);
    s.first_ms = real0 / 1000000 + 20;
    long late = 0;
    for (long i = 0; i < s.n; i++) {
        seed = seed * 1103515245u + 12345u;
        int64_t due =
            mono0 + (s.first_ms + i) * 1000000 - real0 + (int64_t)((seed >> 8) % 1000000u);
        struct timespec ts = {(time_t)(due / 1000000000), (long)(due % 1000000000)};
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR)
            ;
        if (now_ns(CLOCK_MONOTONIC) - due > 1000000)
            late++; /* more than a period late: this machine took the CPU away */
        char line[512];
        double angle = 1e-3 * sin(2 * M_PI * 12.0 * (double)i * 1e-3);
        int len =
            snprintf(line, sizeof line,
                     "torsion housing_torque_Nm=%.3f,housing_angle_rad=%.9f,motor_speed_rpm=1465,"
                     "tool_speed_rpm=344.7,shaft_in_torque_Nm=143,shaft_out_torque_Nm=608,"
                     "damping_Nspm=1125 %lld\n",
                     120.0 + 50.0 * sin(2 * M_PI * 12.0 * (double)i * 1e-3), angle,
                     (long long)(s.first_ms + i) * 1000000);
        s.sent_ns[i] = now_ns(CLOCK_REALTIME);
        if (send(tx, line, (size_t)len, 0) < 0)
            s.sent_ns[i] = 0;
    }
    usleep(200000);
    atomic_store(&s.stop, true);
    pthread_join(th, NULL);
    int64_t *lat = malloc(sizeof *lat * (size_t)s.n);
    long used = 0, sent = 0;
    for (long i = 0; lat && i < s.n; i++) {
        sent += s.sent_ns[i] != 0;
        if (s.sent_ns[i] && s.got_ns[i])
            lat[used++] = s.got_ns[i] - s.sent_ns[i];
    }
    if (!lat || used == 0) {
        fprintf(stderr, "udp_latency: no command named a sample sent (%ld sent)\n", sent);
        return 1;
    }
    qsort(lat, (size_t)used, sizeof *lat, cmp64);
#define Q(q) (1e-6 * (double)lat[(long)((q) * (double)(used - 1))])
    printf("{\"sent\":%ld,\"used\":%ld,\"unused\":%ld,\"p50_ms\":%.3f,\"p90_ms\":%.3f,"
           "\"p99_ms\":%.3f,\"max_ms\":%.3f,\"late_sends\":%ld}\n",
           sent, used, sent - used, Q(0.5), Q(0.9), Q(0.99), Q(1.0), late);
    free(lat);
    free(s.sent_ns);
    free(s.got_ns);
    close(rx);
    close(tx);
    return 0;
}
