/* Growable text buffer with a sticky error (common/buf.h). */
#include "common/buf.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

void buf_init(buf_t *b, size_t limit)
{
    b->p = NULL;
    b->len = b->cap = 0;
    b->limit = limit ? limit : BUF_LIMIT_DEFAULT;
    b->err = 0;
}

/* Makes room for `more` bytes of text plus the NUL; false (error set) if not. */
static bool grow(buf_t *b, size_t more)
{
    if (b->err)
        return false;
    if (more > b->limit - b->len || b->len > b->limit) {
        b->err = TD_ETOOBIG;
        return false;
    }
    size_t need = b->len + more + 1;
    if (need <= b->cap)
        return true;
    size_t nc = b->cap ? b->cap : 256;
    while (nc < need)
        nc = nc > SIZE_MAX / 2 ? need : 2 * nc;
    if (nc > b->limit + 1)
        nc = b->limit + 1;
    char *np = realloc(b->p, nc);
    if (!np) {
        b->err = TD_ENOMEM;
        return false;
    }
    b->p = np;
    b->cap = nc;
    return true;
}

void buf_append(buf_t *b, const char *s, size_t n)
{
    if (n == 0 || !grow(b, n))
        return;
    memcpy(b->p + b->len, s, n);
    b->len += n;
    b->p[b->len] = '\0';
}

void buf_puts(buf_t *b, const char *s)
{
    buf_append(b, s, strlen(s));
}

void buf_putc(buf_t *b, char c)
{
    buf_append(b, &c, 1);
}

void buf_vprintf(buf_t *b, const char *fmt, va_list ap)
{
    if (b->err)
        return;
    /* spare room to format into: 64 bytes, or what the limit leaves (a text
     * that fits must not be refused for the reserve) */
    if (b->cap - b->len < 64) {
        size_t room = b->len < b->limit ? b->limit - b->len : 0;
        if (!grow(b, room < 64 ? room : 64))
            return;
    }
    va_list cp;
    va_copy(cp, ap);
    size_t spare = b->cap - b->len;
    int n = vsnprintf(b->p + b->len, spare, fmt, cp);
    va_end(cp);
    if (n < 0) {
        b->p[b->len] = '\0';
        b->err = TD_EINVAL; /* an encoding error of the format */
        return;
    }
    if ((size_t)n >= spare) { /* too small: grow once and format again */
        b->p[b->len] = '\0';
        if (!grow(b, (size_t)n))
            return;
        va_copy(cp, ap);
        vsnprintf(b->p + b->len, b->cap - b->len, fmt, cp);
        va_end(cp);
    }
    b->len += (size_t)n;
}

void buf_printf(buf_t *b, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    buf_vprintf(b, fmt, ap);
    va_end(ap);
}

/* Length of the valid UTF-8 sequence at s (n bytes left), 0 if invalid
 * (RFC 3629: no overlongs, no surrogates, nothing above U+10FFFF). */
static size_t utf8_seq(const unsigned char *s, size_t n)
{
    unsigned c = s[0];
    if (c < 0x80)
        return 1;
    size_t len;
    unsigned lo = 0x80, hi = 0xbf;
    if (c >= 0xc2 && c <= 0xdf)
        len = 2;
    else if (c >= 0xe0 && c <= 0xef) {
        len = 3;
        if (c == 0xe0)
            lo = 0xa0;
        else if (c == 0xed)
            hi = 0x9f;
    } else if (c >= 0xf0 && c <= 0xf4) {
        len = 4;
        if (c == 0xf0)
            lo = 0x90;
        else if (c == 0xf4)
            hi = 0x8f;
    } else
        return 0;
    if (n < len || s[1] < lo || s[1] > hi)
        return 0;
    for (size_t i = 2; i < len; i++)
        if (s[i] < 0x80 || s[i] > 0xbf)
            return 0;
    return len;
}

bool buf_utf8_valid(const char *s, size_t n)
{
    const unsigned char *u = (const unsigned char *)s;
    for (size_t i = 0; i < n;) {
        size_t k = utf8_seq(u + i, n - i);
        if (!k)
            return false;
        i += k;
    }
    return true;
}

void buf_json_strn(buf_t *b, const char *s, size_t n)
{
    static const char hex[] = "0123456789abcdef";
    const unsigned char *u = (const unsigned char *)s;
    buf_putc(b, '"');
    size_t run = 0; /* start of the bytes copied as they are */
    for (size_t i = 0; i < n && !b->err;) {
        unsigned c = u[i];
        size_t k = c < 0x80 ? 1 : utf8_seq(u + i, n - i);
        const char *esc = NULL;
        char tmp[8];
        if (k == 0)
            esc = "\xef\xbf\xbd"; /* U+FFFD for an invalid byte */
        else if (c == '"')
            esc = "\\\"";
        else if (c == '\\')
            esc = "\\\\";
        else if (c == '\n')
            esc = "\\n";
        else if (c == '\r')
            esc = "\\r";
        else if (c == '\t')
            esc = "\\t";
        else if (c < 0x20 || c == 0x7f) {
            snprintf(tmp, sizeof tmp, "\\u00%c%c", hex[c >> 4], hex[c & 15]);
            esc = tmp;
        }
        if (!esc) {
            i += k;
            continue;
        }
        buf_append(b, s + run, i - run);
        buf_puts(b, esc);
        i += k ? k : 1;
        run = i;
    }
    buf_append(b, s + run, n - run);
    buf_putc(b, '"');
}

void buf_json_str(buf_t *b, const char *s)
{
    if (!s)
        buf_puts(b, "null");
    else
        buf_json_strn(b, s, strlen(s));
}

void buf_json_num(buf_t *b, double v, int digits)
{
    if (!isfinite(v)) {
        buf_puts(b, "null");
        return;
    }
    if (v == 0 || fpclassify(v) == FP_SUBNORMAL) {
        buf_putc(b, '0');
        return;
    }
    buf_printf(b, "%.*g", digits < 1 ? 1 : (digits > 17 ? 17 : digits), v);
}

int buf_error(const buf_t *b)
{
    return b->err;
}

const char *buf_str(const buf_t *b)
{
    return b->p ? b->p : "";
}

char *buf_finish(buf_t *b, int *err)
{
    char *out = NULL;
    int e = b->err;
    if (!e) {
        out = b->p ? b->p : strdup("");
        if (!out)
            e = TD_ENOMEM;
        b->p = NULL;
    }
    if (err)
        *err = e;
    buf_reset(b);
    return out;
}

void buf_reset(buf_t *b)
{
    free(b->p);
    b->p = NULL;
    b->len = b->cap = 0;
    b->err = 0;
}
