/* Benchmark of fatigue counting (monitor/rainflow.h, monitor/fatigue.h): the
 * cost per sample and per second of 1 kHz data of the rainflow counter alone
 * and of the whole chain (rainflow, Goodman, S-N, Miner) on the reference
 * drive's sections, for a resonant drive-train signal and for white noise
 * (every sample a turning point: the worst case), fed one sample at a time
 * (as a monitor thread gets frames) and in 1000-sample batches; and what an
 * account with the residue costs. Prints figures; never fails on them. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "bench/bench.h"
#include "monitor/fatigue.h"
#include "monitor/rainflow.h"

#define RATE     1000          /* samples per second of data */
#define SECONDS  600           /* data per run */
#define N        (RATE * SECONDS)
#define N_TORQUE 5             /* torque channels of a frame: motor, load, shaft in/out, housing */
#define RUNS     5

static uint64_t seed = 88172645463325252ULL;

static double uniform(void) /* xorshift64, [-1, 1) */
{
    seed ^= seed << 13;
    seed ^= seed >> 7;
    seed ^= seed << 17;
    return (double)(seed >> 11) / 4503599627370496.0 - 1.0;
}

/* The output shaft at resonance: 608 N m mean, the k = 0.425 load's 2.4 Hz
 * swing of 1.6 kN m, the 51.42 Hz mode, the 100 Hz supply ripple, noise. */
static void resonant(double *x)
{
    for (int i = 0; i < N; i++) {
        double t = (double)i / RATE;
        x[i] = 608 + 1600 * sin(2 * M_PI * 2.4 * t) + 60 * sin(2 * M_PI * 51.42 * t) +
               20 * sin(2 * M_PI * 100 * t) + 5 * uniform();
    }
}

static void noise(double *x)
{
    for (int i = 0; i < N; i++)
        x[i] = 600 + 800 * uniform();
}

static double median(double *x, int n)
{
    qsort(x, (size_t)n, sizeof *x, cmp);
    return x[n / 2];
}

static long cycles_seen;
static void count_sink(void *ctx, const rf_cycle_t *c)
{
    (void)ctx;
    (void)c;
    cycles_seen++;
}

/* ns per sample of rf_feed in batches of `batch` samples (gate in N m). */
static double bench_rf(const double *x, size_t batch, double gate, long *cycles)
{
    double t[RUNS];
    for (int r = 0; r < RUNS; r++) {
        rf_t *rf = rf_create(gate, 0);
        cycles_seen = 0;
        double t0 = now();
        for (size_t i = 0; i < N; i += batch)
            rf_feed(rf, x + i, batch < N - i ? batch : N - i, count_sink, NULL);
        t[r] = (now() - t0) / N * 1e9;
        *cycles = cycles_seen;
        rf_destroy(rf);
    }
    return median(t, RUNS);
}

/* ns per sample of one channel through fatigue_feed (all of the plant's
 * sections on that channel), in batches of `batch` samples. */
static double bench_chain(const plant_t *p, const double *x, size_t batch, double *damage)
{
    double t[RUNS];
    for (int r = 0; r < RUNS; r++) {
        fatigue_t *f = fatigue_create(p, NULL, NULL, 0);
        fatigue_account_t a;
        double t0 = now();
        for (size_t i = 0; i < N; i += batch)
            fatigue_feed(f, PLANT_TORQUE_OUT, x + i, batch < N - i ? batch : N - i);
        t[r] = (now() - t0) / N * 1e9;
        fatigue_account(f, fatigue_n_sections(f) - 1, &a);
        *damage = a.damage;
        fatigue_destroy(f);
    }
    return median(t, RUNS);
}

int main(void)
{
    double *res = malloc(N * sizeof *res), *wn = malloc(N * sizeof *wn);
    plant_t *ref = malloc(sizeof *ref), *many = malloc(sizeof *many);
    long cyc;
    double d, ns;

    if (!res || !wn || !ref || !many || plant_reference(ref) || plant_reference(many)) {
        fprintf(stderr, "bench_fatigue: setup failed\n");
        return 1;
    }
    resonant(res);
    noise(wn);
    /* 16 sections, all on the output channel: the plant file's maximum */
    for (int i = 0; i < PLANT_MAX_SECTIONS; i++) {
        many->sections[i] = ref->sections[1];
        snprintf(many->sections[i].name, sizeof many->sections[i].name, "s%d", i);
        many->sections[i].Kt = 1 + 0.1 * i;
    }
    many->n_sections = PLANT_MAX_SECTIONS;

    printf("fatigue counting, %d s of %d Hz data per run, median of %d runs\n", SECONDS, RATE,
           RUNS);
    printf("%-44s %8s %10s %14s\n", "", "ns/sample", "cycles/s", "us per s of data");
    static const struct {
        const char *name;
        size_t batch;
        double gate;
    } rf_cases[] = {
        {"rainflow, resonant signal, batch 1", 1, 38.9},
        {"rainflow, resonant signal, batch 1000", 1000, 38.9},
        {"rainflow, white noise, batch 1", 1, 0},
        {"rainflow, white noise, batch 1000", 1000, 0},
    };
    /* 38.9 N m: the default 1 MPa gate on the 70 mm output section */
    for (size_t k = 0; k < sizeof rf_cases / sizeof rf_cases[0]; k++) {
        const double *x = k < 2 ? res : wn;
        ns = bench_rf(x, rf_cases[k].batch, rf_cases[k].gate, &cyc);
        printf("%-44s %8.1f %10.0f %14.1f\n", rf_cases[k].name, ns, (double)cyc / SECONDS,
               ns * RATE / 1e3);
    }
    static const char *const chain_names[] = {
        "chain, 1 section, resonant, batch 1",      "chain, 1 section, resonant, batch 1000",
        "chain, 1 section, white noise, batch 1",   "chain, 1 section, white noise, batch 1000",
        "chain, 16 sections, resonant, batch 1",    "chain, 16 sections, white noise, batch 1",
    };
    for (int k = 0; k < 6; k++) {
        const plant_t *p = k < 4 ? ref : many;
        const double *x = (k < 4 ? (k < 2) : (k == 4)) ? res : wn;
        size_t batch = k < 4 && (k % 2) ? 1000 : 1;
        ns = bench_chain(p, x, batch, &d);
        printf("%-44s %8.1f %10s %14.1f   (D = %.3g)\n", chain_names[k], ns, "", ns * RATE / 1e3,
               d);
    }
    /* every torque channel of a frame through a section each, batch 1: 5 x one section */
    ns = bench_chain(ref, res, 1, &d);
    printf("all %d torque channels, one section each, resonant: %.1f us per s of 1 kHz data "
           "(%.4f %% of a core)\n",
           N_TORQUE, N_TORQUE * ns * RATE / 1e3, N_TORQUE * ns * RATE / 1e9 * 100);
    ns = bench_chain(ref, wn, 1, &d);
    printf("all %d torque channels, one section each, white noise: %.1f us per s of 1 kHz data "
           "(%.4f %% of a core)\n",
           N_TORQUE, N_TORQUE * ns * RATE / 1e3, N_TORQUE * ns * RATE / 1e9 * 100);

    /* an account: the residue copied and counted (a status or /metrics read) */
    {
        fatigue_t *f = fatigue_create(ref, NULL, NULL, 0);
        fatigue_account_t a;
        double t[RUNS];
        rf_stats_t st;
        fatigue_feed(f, PLANT_TORQUE_OUT, wn, N);
        for (int r = 0; r < RUNS; r++) {
            double t0 = now();
            for (int i = 0; i < 10000; i++)
                fatigue_account(f, 1, &a);
            t[r] = (now() - t0) / 10000 * 1e9;
        }
        rf_t *rf = rf_create(0, 0);
        rf_feed(rf, wn, N, NULL, NULL);
        rf_stats(rf, &st);
        printf("fatigue_account (residue counted, white noise after %d s): %.0f ns; residue "
               "%zu points (rainflow on the same data)\n",
               SECONDS, median(t, RUNS), st.residue);
        rf_destroy(rf);
        fatigue_destroy(f);
    }
    free(res);
    free(wn);
    free(ref);
    free(many);
    return 0;
}
