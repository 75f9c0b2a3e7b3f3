/* Benchmark: time of one eigen analysis of the reference drive (elastic
 * housing, modes below 200 Hz) for the hybrid root search and the FEM model
 * at its default mesh. Prints the median and spread of repeated runs. */
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "bench/bench.h"
#include "model/fem.h"
#include "model/hybrid.h"

#define RUNS 31

static void report(const char *what, double *t)
{
    qsort(t, RUNS, sizeof *t, cmp);
    printf("%-34s median %9.3f ms   min %9.3f   max %9.3f   (%d runs)\n", what, 1e3 * t[RUNS / 2],
           1e3 * t[0], 1e3 * t[RUNS - 1], RUNS);
}

int main(void)
{
    plant_t p;
    if (plant_reference(&p)) {
        fprintf(stderr, "bench_eigen: reference plant does not load\n");
        return 1;
    }
    double t[RUNS];
    int nmodes = 0, rods = 0;
    for (int r = 0; r < RUNS; r++) {
        double t0 = now();
        hybrid_t *h = hybrid_create(&p, CHAIN_HOUSING_ELASTIC, NULL);
        modes_t m;
        if (!h || hybrid_eigen(h, 200, &m))
            return 1;
        nmodes = m.n_modes;
        modes_free(&m);
        hybrid_destroy(h);
        t[r] = now() - t0;
    }
    char label[64];
    snprintf(label, sizeof label, "hybrid eigen (%d modes <= 200 Hz)", nmodes);
    report(label, t);
    for (int r = 0; r < RUNS; r++) {
        double t0 = now();
        fem_t *f = fem_create(&p, CHAIN_HOUSING_ELASTIC, 0, NULL);
        modes_t m;
        if (!f || fem_eigen(f, 200, &m, NULL, 0))
            return 1;
        rods = fem_n_rod_elements(f);
        modes_free(&m);
        fem_destroy(f);
        t[r] = now() - t0;
    }
    snprintf(label, sizeof label, "FEM eigen (%d rod elements)", rods);
    report(label, t);
    return 0;
}
