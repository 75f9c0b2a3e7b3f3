/* Condition monitoring's cost on the monitor thread (monitor/cm.h): cm_feed of
 * 600 s of 1 kHz frames (both shaft torques to the reference drive's two
 * sections, the three densities over a 60 s window with N = 4096, the two
 * tracked modes and the evaluation every second), in batches of 1000 as the
 * watch thread hands them, on a resonant and on a white-noise signal; median
 * of 5 runs, microseconds per second of data. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bench/bench.h"
#include "monitor/cm.h"

#define FS   1000.0
#define SECS 600
#define RUNS 5

static void fill(frame_t *fr, long n, int noise)
{
    uint64_t s = 42;
    for (long k = 0; k < n; k++) {
        memset(&fr[k], 0, sizeof fr[k]);
        fr[k].t = 1e9 + k / FS;
        fr[k].plant_t = k / FS;
        double x;
        if (noise) {
            s = s * 6364136223846793005ULL + 1442695040888963407ULL;
            x = (double)(s >> 11) / 9007199254740992.0 - 0.5;
        } else {
            x = sin(2 * M_PI * 41.1 * k / FS);
        }
        fr[k].v[FRAME_CH_shaft_in_torque_Nm] = 143 + 300 * x;
        fr[k].v[FRAME_CH_shaft_out_torque_Nm] = 608 + 1300 * x;
        fr[k].v[FRAME_CH_housing_angle_rad] = 0.05 * x;
    }
}

int main(void)
{
    plant_t p;
    if (plant_reference(&p))
        return 1;
    lin_mode_t m[2] = {{.freq_hz = 41.12, .damping_ratio = 0.0118},
                       {.freq_hz = 50.69, .damping_ratio = 0.0158}};
    cm_config_t c = {.plant = &p,
                     .fs_hz = FS,
                     .spectrum_window_s = 60,
                     .spectrum_segment = 4096,
                     .eval_s = 1,
                     .rate_window_s = 60,
                     .modes = m,
                     .n_modes = 2};
    const long n = (long)(SECS * FS);
    frame_t *fr = malloc((size_t)n * sizeof *fr);
    if (!fr)
        return 1;
    printf("%-44s %12s\n", "cm_feed, 3 channels, 2 sections, batch 1000", "us per s of data");
    for (int noise = 0; noise < 2; noise++) {
        fill(fr, n, noise);
        double t[RUNS];
        for (int r = 0; r < RUNS; r++) {
            char why[200];
            cm_t *cm = cm_create(&c, why, sizeof why);
            if (!cm) {
                fprintf(stderr, "bench_cm: %s\n", why);
                return 1;
            }
            double t0 = now();
            for (long k = 0; k < n; k += 1000)
                cm_feed(cm, fr + k, 1000, NULL);
            t[r] = (now() - t0) / SECS * 1e6;
            cm_destroy(cm);
        }
        qsort(t, RUNS, sizeof t[0], cmp);
        printf("%-44s %12.1f   (%.3f %% of a core)\n",
               noise ? "white noise" : "resonant (41.1 Hz sine)", t[RUNS / 2], t[RUNS / 2] / 1e4);
    }
    free(fr);
    return 0;
}
