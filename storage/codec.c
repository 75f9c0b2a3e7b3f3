/* Chunk codec of the store (storage/codec.h). */
#include "storage/codec.h"

#include <string.h>

#include "common/err.h"

/* ---- chunk encoding (docs/storage.md, "Encoding") ----
 * Byte 0 is the codec. CODEC_RAW: n float32, little-endian. CODEC_PRED: the
 * first sample's 32-bit key, then blocks of BLOCK samples, each a header byte
 * (bits 0-5: width w in 0..32, bits 6-7: predictor) followed by the zigzagged
 * residuals key - prediction (mod 2^32), w bits each, packed LSB first. The
 * key maps float bits to an unsigned integer in the order of the values, so
 * integer prediction sees the signal's smoothness. Lossless for every bit
 * pattern, NaN payloads included. */
#define BLOCK CODEC_BLOCK

static inline uint32_t bits_of(float f)
{
    uint32_t b;
    memcpy(&b, &f, sizeof b);
    return b;
}

float codec_float_from_bits(uint32_t b)
{
    float f;
    memcpy(&f, &b, sizeof f);
    return f;
}

static inline uint32_t key_of(float f)
{
    uint32_t b = bits_of(f);
    return (b & 0x80000000u) ? ~b : (b | 0x80000000u);
}

static inline float float_of_key(uint32_t k)
{
    return codec_float_from_bits((k & 0x80000000u) ? (k & 0x7fffffffu) : ~k);
}

static inline uint32_t zigzag(uint32_t r)
{
    return (r << 1) ^ (0u - (r >> 31));
}
static inline uint32_t unzigzag(uint32_t z)
{
    return (z >> 1) ^ (0u - (z & 1u));
}
static inline int bit_width(uint32_t v)
{
    return v ? 32 - __builtin_clz(v) : 0;
}

/* Prediction p from the last four keys (h1 the newest), mod 2^32: 0 previous
 * value, 1 linear, 2 quadratic, 3 cubic extrapolation (finite differences). */
static inline uint32_t predict(int p, uint32_t h1, uint32_t h2, uint32_t h3, uint32_t h4)
{
    switch (p) {
    case 0:
        return h1;
    case 1:
        return 2u * h1 - h2;
    case 2:
        return 3u * h1 - 3u * h2 + h3;
    default:
        return 4u * h1 - 6u * h2 + 4u * h3 - h4;
    }
}

static inline void put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

static inline uint32_t get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

size_t codec_bound(int n)
{
    return 5 + (size_t)((n + BLOCK - 1) / BLOCK) * (1 + 4 * BLOCK) + 8;
}

size_t codec_encode_raw(const float *x, int n, uint8_t *out)
{
    out[0] = CODEC_RAW;
    for (int i = 0; i < n; i++)
        put_u32(out + 1 + 4 * (size_t)i, bits_of(x[i]));
    return 1 + 4 * (size_t)n;
}

/* Packs samples [i, n) of x as blocks (i >= 1, i - 1 a multiple of BLOCK);
 * returns the bytes written to out. Sample i's history is x[i-4..i-1], with
 * indices below 0 reading x[0]. */
static size_t pack_blocks(const float *x, int i, int n, uint8_t *out)
{
    uint8_t *p = out;
    for (; i < n; i += BLOCK) {
        int cnt = n - i < BLOCK ? n - i : BLOCK;
        uint32_t k[BLOCK + 4], z[4][BLOCK], o[4] = {0, 0, 0, 0};
        for (int j = -4; j < cnt; j++)
            k[j + 4] = key_of(x[i + j > 0 ? i + j : 0]);
        for (int j = 0; j < cnt; j++) {
            const uint32_t *h = k + j; /* h[4] the sample, h[3] the previous, ... */
            z[0][j] = zigzag(h[4] - h[3]);
            z[1][j] = zigzag(h[4] - 2u * h[3] + h[2]);
            z[2][j] = zigzag(h[4] - 3u * h[3] + 3u * h[2] - h[1]);
            z[3][j] = zigzag(h[4] - 4u * h[3] + 6u * h[2] - 4u * h[1] + h[0]);
            o[0] |= z[0][j];
            o[1] |= z[1][j];
            o[2] |= z[2][j];
            o[3] |= z[3][j];
        }
        int best = 0, w = bit_width(o[0]);
        for (int q = 1; q < 4; q++)
            if (bit_width(o[q]) < w) {
                w = bit_width(o[q]);
                best = q;
            }
        *p++ = (uint8_t)(w | best << 6);
        uint64_t acc = 0;
        int nb = 0;
        for (int j = 0; w > 0 && j < cnt; j++) {
            acc |= (uint64_t)z[best][j] << nb;
            nb += w;
            while (nb >= 8) {
                *p++ = (uint8_t)acc;
                acc >>= 8;
                nb -= 8;
            }
        }
        if (nb > 0)
            *p++ = (uint8_t)acc;
    }
    return (size_t)(p - out);
}

size_t codec_encode(enc_t *e, const float *x, int n, uint8_t *raw_buf, const uint8_t **out)
{
    if (e->done == 0) {
        e->buf[0] = CODEC_PRED;
        put_u32(e->buf + 1, key_of(x[0]));
        e->len = 5;
        e->done = 1;
    }
    int full = 1 + (n - 1) / BLOCK * BLOCK;
    if (full > e->done) {
        e->len += pack_blocks(x, e->done, full, e->buf + e->len);
        e->done = full;
    }
    size_t len = e->len + (n > full ? pack_blocks(x, full, n, e->buf + e->len) : 0);
    if (len > 1 + 4 * (size_t)n) {
        *out = raw_buf;
        return codec_encode_raw(x, n, raw_buf);
    }
    *out = e->buf;
    return len;
}

int codec_decode(const uint8_t *in, size_t len, int n, float *x)
{
    if (n < 1 || len < 1)
        return TD_EPARSE;
    if (in[0] == CODEC_RAW) {
        if (len != 1 + 4 * (size_t)n)
            return TD_EPARSE;
        for (int i = 0; i < n; i++)
            x[i] = codec_float_from_bits(get_u32(in + 1 + 4 * (size_t)i));
        return 0;
    }
    if (in[0] != CODEC_PRED || len < 5)
        return TD_EPARSE;
    uint32_t h1 = get_u32(in + 1), h2 = h1, h3 = h1, h4 = h1;
    x[0] = float_of_key(h1);
    size_t pos = 5;
    for (int i = 1; i < n; i += BLOCK) {
        int cnt = n - i < BLOCK ? n - i : BLOCK;
        if (pos >= len)
            return TD_EPARSE;
        int w = in[pos] & 63, q = in[pos] >> 6;
        pos++;
        size_t need = ((size_t)cnt * (size_t)w + 7) / 8;
        if (w > 32 || need > len - pos)
            return TD_EPARSE;
        const uint8_t *src = in + pos;
        const uint64_t mask = ((uint64_t)1 << w) - 1;
        uint64_t acc = 0;
        int nb = 0;
        for (int j = 0; j < cnt; j++) {
            while (nb < w) {
                acc |= (uint64_t)*src++ << nb;
                nb += 8;
            }
            uint32_t k = predict(q, h1, h2, h3, h4) + unzigzag((uint32_t)(acc & mask));
            acc >>= w;
            nb -= w;
            h4 = h3;
            h3 = h2;
            h2 = h1;
            h1 = k;
            x[i + j] = float_of_key(k);
        }
        pos += need;
    }
    return pos == len ? 0 : TD_EPARSE;
}
