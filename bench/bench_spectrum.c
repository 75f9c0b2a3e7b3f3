/* Benchmark: cost of the Welch PSD (monitor/spectrum.h) on 1 kHz data for
 * every frame channel (common/frame.h), fed in 10-sample batches (a 10 ms
 * period), at a few segment lengths: ns per sample, and the share of one
 * core that a second of data for all channels takes. Also the one-off costs
 * off the real-time path: creation (FFTW_ESTIMATE planning) and a read. */
#include <stdio.h>
#include <stdlib.h>

#include "bench/bench.h"
#include "common/frame.h"
#include "monitor/spectrum.h"

#define RUNS    5
#define SECONDS 60
#define RATE    1000
#define BATCH   10

int main(void)
{
    enum { LEN = SECONDS * RATE };
    double *x = malloc(LEN * sizeof *x);
    if (!x)
        return 1;
    unsigned long long st = 88172645463325252ULL;
    for (int i = 0; i < LEN; i++) { /* xorshift noise: FFT cost does not depend on the data */
        st ^= st << 13;
        st ^= st >> 7;
        st ^= st << 17;
        x[i] = (double)(st >> 11) * 0x1.0p-53 - 0.5;
    }
    const int segments[] = {1024, 4096, 16384};
    printf("Welch PSD, %d channels at %d Hz, %d s of data fed %d samples at a time, median of %d "
           "runs\n",
           FRAME_N_CHANNELS, RATE, SECONDS, BATCH, RUNS);
    printf("%8s %12s %18s %14s %12s\n", "segment", "ns/sample", "core share (all)", "create_us",
           "read_us");
    for (size_t si = 0; si < sizeof segments / sizeof segments[0]; si++) {
        spec_config_t cfg = {.fs_hz = RATE, .segment = segments[si]};
        double t_feed[RUNS], t_create[RUNS], t_read[RUNS];
        double *psd = malloc(((size_t)segments[si] / 2 + 1) * sizeof *psd);
        if (!psd)
            return 1;
        for (int r = 0; r < RUNS; r++) {
            spec_t *s[FRAME_N_CHANNELS];
            double t0 = now();
            for (int c = 0; c < FRAME_N_CHANNELS; c++)
                if (!(s[c] = spec_create(&cfg, NULL, 0)))
                    return 1;
            t_create[r] = (now() - t0) / FRAME_N_CHANNELS;
            t0 = now();
            for (int i = 0; i < LEN; i += BATCH)
                for (int c = 0; c < FRAME_N_CHANNELS; c++)
                    if (spec_feed(s[c], x + i, BATCH))
                        return 1;
            t_feed[r] = now() - t0;
            t0 = now();
            for (int c = 0; c < FRAME_N_CHANNELS; c++)
                if (spec_psd(s[c], psd, (size_t)segments[si] / 2 + 1) <= 0)
                    return 1;
            t_read[r] = (now() - t0) / FRAME_N_CHANNELS;
            for (int c = 0; c < FRAME_N_CHANNELS; c++)
                spec_destroy(s[c]);
        }
        qsort(t_feed, RUNS, sizeof *t_feed, cmp);
        qsort(t_create, RUNS, sizeof *t_create, cmp);
        qsort(t_read, RUNS, sizeof *t_read, cmp);
        double feed = t_feed[RUNS / 2];
        printf("%8d %12.2f %17.4f%% %14.1f %12.1f\n", segments[si],
               1e9 * feed / ((double)LEN * FRAME_N_CHANNELS), 100.0 * feed / SECONDS,
               1e6 * t_create[RUNS / 2], 1e6 * t_read[RUNS / 2]);
        free(psd);
    }
    free(x);
    return 0;
}
