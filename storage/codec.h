/* The chunk codec of the store: one second of a channel's float32 samples,
 * packed losslessly by predictive bit packing (docs/storage.md,
 * "Encoding"). Pure computation on bytes, no SQLite: the reader decodes what
 * it reads from disk with it, so it is also a fuzz target. */
#ifndef TORSION_CODEC_H
#define TORSION_CODEC_H

#include <stddef.h>
#include <stdint.h>

#define CODEC_RAW   0 /* n float32, little-endian */
#define CODEC_PRED  1 /* predictive packing */
#define CODEC_BLOCK 16

/* The bit pattern of the NaN that pads empty slots. */
#define CODEC_NAN_BITS 0x7fc00000u

/* Incremental encoder of one channel's chunk: complete blocks are packed
 * once and kept; the last, incomplete block is packed on every write. */
typedef struct {
    uint8_t *buf; /* codec_bound(cap) bytes, owned by the caller */
    size_t len;   /* bytes of the header and the complete blocks */
    int done;     /* samples they cover; 0 = nothing packed yet */
} enc_t;

/* Bytes the packed form of n samples may take (it can exceed the raw form
 * before the encoder falls back to it). */
size_t codec_bound(int n);

/* The CODEC_RAW form of x[n] into out (1 + 4 n bytes); returns its length. */
size_t codec_encode_raw(const float *x, int n, uint8_t *out);

/* Encodes x[n] (n >= 1, x[0..e->done) unchanged since the last call); *out is
 * e->buf or raw_buf (the CODEC_RAW form when packing does not pay). Returns
 * the length of *out. */
size_t codec_encode(enc_t *e, const float *x, int n, uint8_t *raw_buf, const uint8_t **out);

/* Decodes a chunk of n samples into x[n]. 0, or TD_EPARSE when the blob is
 * malformed (x then undefined). Reads no byte outside in[0..len). */
int codec_decode(const uint8_t *in, size_t len, int n, float *x);

/* float <-> its bits */
float codec_float_from_bits(uint32_t b);

#endif
