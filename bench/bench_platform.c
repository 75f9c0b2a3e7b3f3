/* What this machine gives any 1 kHz real-time loop, with no torsiond code in
 * it: the floor under the engine's jitter and overrun figures (bench/daemon.sh).
 *   sleep loop: SCHED_FIFO when allowed, absolute 1 ms deadlines on
 *               CLOCK_MONOTONIC (what cyclictest measures): how late it wakes;
 *   busy loop:  an ordinary thread reading the clock as fast as it can: every
 *               gap is time the CPU was taken away (an interrupt, another task,
 *               or the hypervisor stopping the vCPU).
 * A wake-up more than 1 ms late, or a gap over 1 ms, costs a 1 ms loop a period
 * whatever the loop does. Prints figures; never fails on them.
 * Usage: bench_platform [seconds per part, default 10] */
#define _GNU_SOURCE /* pthread_setschedparam on SCHED_FIFO */
#include <errno.h>
#include <pthread.h>
#include <sched.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench/bench.h"

#define HIST_US 20000

static unsigned hist[HIST_US + 1];

static void add(double us)
{
    hist[us < 0 ? 0 : (us > HIST_US ? HIST_US : (int)us)]++;
}

static int pct(unsigned long n, double q)
{
    unsigned long want = (unsigned long)(q * (double)n + 0.5), acc = 0;
    for (int b = 0; b <= HIST_US; b++)
        if ((acc += hist[b]) >= want && acc > 0)
            return b;
    return HIST_US;
}

static void sleep_loop(double seconds)
{
    struct sched_param prio = {.sched_priority = 20};
    bool fifo = pthread_setschedparam(pthread_self(), SCHED_FIFO, &prio) == 0;
    memset(hist, 0, sizeof hist);
    struct timespec next;
    clock_gettime(CLOCK_MONOTONIC, &next);
    unsigned long n = 0, late = 0;
    double max = 0, end = now() + seconds;
    while (now() < end) {
        next.tv_nsec += 1000000L;
        if (next.tv_nsec >= 1000000000L) {
            next.tv_nsec -= 1000000000L;
            next.tv_sec++;
        }
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL) == EINTR)
            ;
        double us = (now() - (next.tv_sec + 1e-9 * next.tv_nsec)) * 1e6;
        add(us);
        n++;
        late += us > 1000;
        max = us > max ? us : max;
    }
    prio.sched_priority = 0;
    pthread_setschedparam(pthread_self(), SCHED_OTHER, &prio);
    printf("sleep loop, 1 ms absolute deadlines, %s, %.0f s: lateness p50 %d us, p99 %d us, "
           "max %.0f us; %lu wake-ups over 1 ms late\n",
           fifo ? "SCHED_FIFO 20" : "SCHED_OTHER (no permission for SCHED_FIFO)", seconds,
           pct(n, 0.5), pct(n, 0.99), max, late);
}

static void busy_loop(double seconds)
{
    unsigned long over_100us = 0, over_1ms = 0;
    double t0 = now(), last = t0, max = 0;
    for (double t = t0; t - t0 < seconds; last = t) {
        t = now();
        double g = t - last;
        over_100us += g > 1e-4;
        over_1ms += g > 1e-3;
        max = g > max ? g : max;
    }
    printf("busy loop, SCHED_OTHER, %.0f s: %lu gaps over 100 us, %lu over 1 ms, longest %.0f us\n",
           seconds, over_100us, over_1ms, 1e6 * max);
}

int main(int argc, char **argv)
{
    double s = argc > 1 ? atof(argv[1]) : 10;
    if (!(s > 0 && s <= 3600)) {
        fprintf(stderr, "bench_platform: seconds must be in (0, 3600], got '%s'\n", argv[1]);
        return 2;
    }
    printf("platform floor for a 1 kHz loop (no torsiond code; targets for the engine: p99 < 100 us, "
           "no overruns):\n");
    sleep_loop(s);
    busy_loop(s);
    return 0;
}
