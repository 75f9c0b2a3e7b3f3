/* A growable text buffer with a sticky error (SQLite's sqlite3_str, Redis's
 * sds): appends return nothing; the first failure (out of memory, or the
 * size limit passed) is remembered, later appends are ignored, and the error
 * is reported once, when the buffer is finished. Every response body, event
 * stream and request body of torsiond is built in one of these, so an output
 * can never overrun an estimated capacity: there is no estimate. */
#ifndef TORSION_BUF_H
#define TORSION_BUF_H

#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>

#define BUF_LIMIT_DEFAULT ((size_t)256 << 20) /* bytes: 256 MiB unless buf_init says */

typedef struct {
    char *p;      /* the text, NUL-terminated while len > 0 (NULL before the first append) */
    size_t len;   /* bytes of text */
    size_t cap;   /* bytes allocated */
    size_t limit; /* the text may not exceed this many bytes */
    int err;      /* 0, TD_ENOMEM or TD_ETOOBIG: sticky */
} buf_t;

#define BUF_INIT                                                                                   \
    {                                                                                              \
        NULL, 0, 0, BUF_LIMIT_DEFAULT, 0                                                           \
    }

/* Starts an empty buffer whose text may grow to limit bytes (0: the
 * default limit). Allocates nothing. */
void buf_init(buf_t *b, size_t limit);

/* Appends n bytes of s / a NUL-terminated string / one character. */
void buf_append(buf_t *b, const char *s, size_t n);
void buf_puts(buf_t *b, const char *s);
void buf_putc(buf_t *b, char c);

/* Appends printf-style text. It is formatted straight into the spare space
 * and, when that is too small, formatted again once after growing. */
void buf_printf(buf_t *b, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void buf_vprintf(buf_t *b, const char *fmt, va_list ap) __attribute__((format(printf, 2, 0)));

/* Appends s (n bytes) as a quoted JSON string: '"', '\\' and control
 * characters escaped, valid UTF-8 kept, every invalid byte replaced by
 * U+FFFD, so the result is valid JSON whatever the input. */
void buf_json_strn(buf_t *b, const char *s, size_t n);
void buf_json_str(buf_t *b, const char *s); /* NULL appends null */

/* Appends a JSON number with at most `digits` significant digits (%.*g):
 * non-finite values become null, -0 and subnormals become 0. */
void buf_json_num(buf_t *b, double v, int digits);

/* The first error (0 when none) and the text so far ("" when empty). The
 * text is owned by the buffer. */
int buf_error(const buf_t *b);
const char *buf_str(const buf_t *b);

/* Ends the buffer: returns its text (malloc'd, the caller frees; "" when
 * empty) and leaves b empty; on an error returns NULL, frees the text and
 * stores the error in *err (if err is not NULL; 0 on success). */
char *buf_finish(buf_t *b, int *err);

/* Frees the text and empties the buffer (the limit is kept). */
void buf_reset(buf_t *b);

/* Whether s (n bytes) is valid UTF-8 (RFC 3629: no overlong forms, no
 * surrogates, nothing above U+10FFFF). */
bool buf_utf8_valid(const char *s, size_t n);

#endif
