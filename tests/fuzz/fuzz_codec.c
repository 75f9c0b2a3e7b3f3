/* Fuzz target: the chunk decoder (storage/codec.h) on arbitrary bytes, as a
 * damaged database would hand it. The first two bytes choose the sample
 * count. A blob either decodes or is refused; when it decodes, encoding the
 * samples again and decoding that gives the same bits. */
#include <assert.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
#include "storage/codec.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (size < 2)
        return 0;
    int n = 1 + ((data[0] << 8 | data[1]) % 4096);
    float *x = malloc((size_t)n * sizeof *x);
    int rc = codec_decode(data + 2, size - 2, n, x);
    assert(rc == 0 || rc == TD_EPARSE);
    if (rc == 0) {
        enc_t e = {.buf = malloc(codec_bound(n))};
        uint8_t *raw = malloc(1 + 4 * (size_t)n);
        const uint8_t *out;
        size_t len = codec_encode(&e, x, n, raw, &out);
        float *y = malloc((size_t)n * sizeof *y);
        assert(codec_decode(out, len, n, y) == 0);
        assert(memcmp(x, y, (size_t)n * sizeof *y) == 0);
        free(y);
        free(raw);
        free(e.buf);
    }
    free(x);
    return 0;
}
