/* Priority-prefixed stderr logging with per-site rate limits. */
#include "common/log.h"

#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <time.h>

static int g_level = LOG_INFO;
static pthread_mutex_t g_mu = PTHREAD_MUTEX_INITIALIZER;

void log_set_level(int level)
{
    g_level = level;
}
bool log_enabled(int level)
{
    return level <= g_level;
}

static void vlog(int level, const char *module, const char *fmt, va_list ap)
{
    char buf[512];
    vsnprintf(buf, sizeof buf, fmt, ap);
    pthread_mutex_lock(&g_mu);
    fprintf(stderr, "<%d>%s: %s\n", level, module, buf);
    fflush(stderr);
    pthread_mutex_unlock(&g_mu);
}

void log_msg(int level, const char *module, const char *fmt, ...)
{
    if (!log_enabled(level))
        return;
    va_list ap;
    va_start(ap, fmt);
    vlog(level, module, fmt, ap);
    va_end(ap);
}

void log_limited(log_limit_t *lim, int level, const char *module, const char *fmt, ...)
{
    if (!log_enabled(level))
        return;
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    double now = ts.tv_sec + 1e-9 * ts.tv_nsec;
    pthread_mutex_lock(&g_mu);
    bool print = lim->last == 0 || now - lim->last >= 10.0;
    unsigned long dropped = lim->dropped;
    if (print) {
        lim->last = now;
        lim->dropped = 0;
    } else {
        lim->dropped++;
    }
    pthread_mutex_unlock(&g_mu);
    if (!print)
        return;
    va_list ap;
    va_start(ap, fmt);
    vlog(level, module, fmt, ap);
    va_end(ap);
    if (dropped)
        log_msg(level, module, "(%lu similar messages suppressed)", dropped);
}
