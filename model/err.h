/* Error codes shared by the model, control and daemon modules.
 * Actions return 0 or a negative td_err code; one X-macro table gives each
 * code its name and message (libuv's pattern). */
#ifndef TORSION_ERR_H
#define TORSION_ERR_H

#define TD_ERRNO_MAP(XX)                                                  \
    XX(ENOMEM, "out of memory")                                           \
    XX(EINVAL, "invalid argument")                                        \
    XX(EIO, "input/output error")                                         \
    XX(EPARSE, "malformed input")                                         \
    XX(ELAPACK, "linear algebra routine failed")                          \
    XX(ENOCONV, "iteration did not converge")                             \
    XX(ERANGE, "value out of range")                                      \
    XX(ENOTSUP, "not supported")

typedef enum {
    TD_OK = 0,
#define XX(code, _) TD_##code,
    TD_ERR_FIRST_ = -100,
    TD_ERRNO_MAP(XX)
#undef XX
} td_err_t;

/* Name ("EINVAL") and message of a code; "unknown error" for unknown codes. */
const char *td_err_name(int code);
const char *td_strerror(int code);

/* Writes a printf-style reason into why[len] (nothing if why is NULL or len
 * is 0): the "why" out-parameter of constructors that can refuse input. */
#include <stddef.h>
void td_why(char *why, size_t len, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

#endif
