/* Names, messages and HTTP statuses of the td_err codes (common/err.h). */
#include "common/err.h"

#include <stdarg.h>
#include <stdio.h>

const char *td_err_name(int code)
{
    switch (code) {
    case TD_OK:
        return "OK";
#define XX(c, st, name, msg)                                                                       \
    case TD_##c:                                                                                   \
        return #c;
        TD_ERRNO_MAP(XX)
#undef XX
    default:
        return "EUNKNOWN";
    }
}

const char *td_strerror(int code)
{
    switch (code) {
    case TD_OK:
        return "success";
#define XX(c, st, name, msg)                                                                       \
    case TD_##c:                                                                                   \
        return msg;
        TD_ERRNO_MAP(XX)
#undef XX
    default:
        return "unknown error";
    }
}

int td_http_status(int code)
{
    switch (code) {
    case TD_OK:
        return 200;
#define XX(c, st, name, msg)                                                                       \
    case TD_##c:                                                                                   \
        return st;
        TD_ERRNO_MAP(XX)
#undef XX
    default:
        return 500;
    }
}

const char *td_http_code(int code)
{
    switch (code) {
    case TD_OK:
        return "ok";
#define XX(c, st, name, msg)                                                                       \
    case TD_##c:                                                                                   \
        return name;
        TD_ERRNO_MAP(XX)
#undef XX
    default:
        return "internal";
    }
}

void td_why(char *why, size_t len, const char *fmt, ...)
{
    if (!why || len == 0)
        return;
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(why, len, fmt, ap);
    va_end(ap);
}
