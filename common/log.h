/* Logging to stderr with syslog priority prefixes ("<3>storage: ..."), which
 * journald reads as the message's priority. LOG_RATELIMITED drops repeats of
 * the same call site within 10 s and reports how many were dropped. */
#ifndef TORSION_LOG_H
#define TORSION_LOG_H

#include <stdbool.h>

enum { LOG_ERR = 3, LOG_WARNING = 4, LOG_NOTICE = 5, LOG_INFO = 6, LOG_DEBUG = 7 };

/* Messages above this priority number are not formatted (default LOG_INFO).
 * log_msg writes one line "<level>module: text", the text cut at 511 bytes;
 * the lines of concurrent callers never interleave (one lock around each). */
void log_set_level(int level);
bool log_enabled(int level);
void log_msg(int level, const char *module, const char *fmt, ...)
    __attribute__((format(printf, 3, 4)));

typedef struct {
    double last;           /* monotonic s of the last message printed */
    unsigned long dropped; /* repeats suppressed since */
} log_limit_t;

/* As log_msg, at most once per 10 s per limiter. Thread-safe. */
void log_limited(log_limit_t *lim, int level, const char *module, const char *fmt, ...)
    __attribute__((format(printf, 4, 5)));

#define LOG_RATELIMITED(level, module, ...)                                                        \
    do {                                                                                           \
        static log_limit_t lim_;                                                                   \
        log_limited(&lim_, level, module, __VA_ARGS__);                                            \
    } while (0)

#endif
