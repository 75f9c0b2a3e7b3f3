/* Fuzz target: the growable buffer (common/buf.h) driven by a byte program
 * of appends, formatted appends of chosen lengths, JSON strings and numbers,
 * under a size limit. Invariants: the length matches the text, the text is
 * NUL-terminated, the limit is never passed, and what buf_json_strn wrote
 * is valid UTF-8. */
#include <assert.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "common/buf.h"
#include "common/err.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 2)
        return 0;
    buf_t b;
    size_t limit = 1 + ((size_t)data[0] << 4 | data[1]) * 8; /* 1 .. 32 KiB */
    buf_init(&b, limit);
    size_t i = 2;
    while (i < size) {
        uint8_t op = data[i++];
        size_t n = i < size ? data[i++] : 0;
        if (n > size - i)
            n = size - i;
        const char *p = (const char *)data + i;
        size_t before = b.len;
        bool was_ok = buf_error(&b) == 0;
        switch (op % 6) {
        case 0:
            buf_append(&b, p, n);
            break;
        case 1:
            buf_printf(&b, "%.*s|%zu|%d", (int)n, p, n, (int)op);
            break;
        case 2: {
            size_t start = b.len;
            buf_json_strn(&b, p, n);
            if (buf_error(&b) == 0)
                assert(buf_utf8_valid(buf_str(&b) + start, b.len - start));
            break;
        }
        case 3: {
            double v;
            uint64_t bits = 0;
            memcpy(&bits, p, n < 8 ? n : 8);
            memcpy(&v, &bits, sizeof v);
            buf_json_num(&b, v, 1 + op % 17);
            break;
        }
        case 4:
            buf_printf(&b, "%*d%-*.3f", (int)(n % 300), (int)op, (int)(n % 200), (double)n);
            break;
        default:
            buf_putc(&b, (char)op);
        }
        i += n;
        assert(b.len <= limit);
        assert(b.len >= before);
        if (!was_ok)
            assert(b.len == before); /* sticky: nothing appended after an error */
        if (b.len)
            assert(b.p[b.len] == '\0');
    }
    int err = 0;
    size_t len = b.len;
    char *s = buf_finish(&b, &err);
    assert((s == NULL) == (err != 0));
    if (s)
        assert(len == 0 || s[len] == '\0');
    free(s);
    return 0;
}
