/* Error codes shared by every module of torsiond. Actions return 0 or a
 * negative td_err code; one X-macro table gives each code its name, the HTTP
 * status the API answers it with, and its message (libuv's pattern). Only
 * api/ reads the status column: lower layers return a code and a "why". */
#ifndef TORSION_ERR_H
#define TORSION_ERR_H

#include <stddef.h>

/* XX(code, HTTP status, JSON error code, message) */
#define TD_ERRNO_MAP(XX)                                                                           \
    XX(ENOMEM, 500, "internal", "out of memory")                                                   \
    XX(EINVAL, 400, "bad_request", "invalid argument")                                             \
    XX(EIO, 500, "internal", "input/output error")                                                 \
    XX(EPARSE, 400, "bad_request", "malformed input")                                              \
    XX(ELAPACK, 500, "internal", "linear algebra routine failed")                                  \
    XX(ENOCONV, 500, "internal", "iteration did not converge")                                     \
    XX(ERANGE, 400, "bad_request", "value out of range")                                           \
    XX(ENOTSUP, 501, "not_implemented", "not supported")                                           \
    XX(ETOOBIG, 413, "payload_too_large", "too large")                                             \
    XX(EBUSY, 503, "busy", "busy, retry later")                                                    \
    XX(ECONFLICT, 409, "conflict", "conflicts with the current state")                             \
    XX(ESTALE, 412, "precondition_failed", "precondition failed")                                  \
    XX(ENOTFOUND, 404, "not_found", "not found")                                                   \
    XX(EUNAVAIL, 503, "unavailable", "unavailable")                                                \
    XX(EFULL, 507, "insufficient_storage", "no space left on the device")                          \
    XX(ECORRUPT, 500, "corrupt", "data corrupted")                                                 \
    XX(ESTORAGE, 503, "storage_failed", "storage cannot record it now")                            \
    XX(ESTALLED, 503, "engine_stalled", "the engine did not take it in time")                      \
    XX(EMEDIA, 415, "unsupported_media_type", "unsupported media type")

typedef enum {
    TD_OK = 0,
#define XX(code, status, name, msg) TD_##code,
    TD_ERR_FIRST_ = -100,
    TD_ERRNO_MAP(XX)
#undef XX
} td_err_t;

/* Name ("EINVAL") and message of a code; "EUNKNOWN" / "unknown error" for
 * unknown codes. */
const char *td_err_name(int code);
const char *td_strerror(int code);

/* The HTTP status of a code (500 for unknown codes, 200 for 0), and the
 * code of the JSON error body ("bad_request", "busy", ...; "internal" for
 * unknown codes). Only api/ uses them. */
int td_http_status(int code);
const char *td_http_code(int code);

/* Writes a printf-style reason into why[len] (nothing if why is NULL or len
 * is 0): the "why" out-parameter of constructors that can refuse input. */
void td_why(char *why, size_t len, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    ;

#endif
