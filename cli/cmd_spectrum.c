/* torsion spectrum: the Welch PSD of one channel of a recorded run (a CSV as
 * torsion simulate writes it) and, with --plant, the tracked frequency and
 * damping ratio of the modes the linearised model says should show, beside
 * the model's. Method and limits: docs/spectrum.md. */
#include <cjson/cJSON.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "args.h"
#include "cmds.h"
#include "common/err.h"
#include "ingest/ingest.h"
#include "model/linear.h"
#include "monitor/modes_track.h"
#include "monitor/spectrum.h"
#include "replay.h"

#define SPECTRUM_MAX_MODES  8
#define SPECTRUM_MODEL_FMAX 200.0 /* Hz: the linearisation's modes, as torsion eigen's default */

static const char *spectrum_help =
    "usage: torsion spectrum FILE.csv --channel NAME [--segment N] [--skip S] [--fmax HZ]\n"
    "                        [--plant FILE] [--damping-c C] [--modes N] [--band REL] [--json]\n"
    "  FILE.csv         a run as torsion simulate writes it: header t,<channel>,..., rows\n"
    "                   evenly spaced in t\n"
    "  --channel NAME   the column to analyse (e.g. shaft_out_torque_Nm)\n"
    "  --segment N      Welch segment length in samples (default 4096; bin width rate / N)\n"
    "  --skip S         leave out the first S seconds (the start-up), default 0\n"
    "  --fmax HZ        highest frequency printed (default: half the rate)\n"
    "  --plant FILE     track the modes of this plant's linearisation at the nominal\n"
    "                   operating point (what torsion eigen prints there): the N lowest\n"
    "                   mechanical, lightly damped ones (damping ratio <= 0.1) below 200 Hz\n"
    "  --damping-c C    per-actuator damping for the linearisation, N s/m (default c_min)\n"
    "  --modes N        how many modes to track, 1..8 (default 2)\n"
    "  --band REL       search band f_model (1 +- REL), 0 < REL < 1 (default 0.1)\n"
    "  --json           one JSON object instead of the tables\n";

typedef struct {
    lin_mode_t model;
    double band_lo, band_hi;
    int rc; /* mtrack_peak's */
    mtrack_peak_t pk;
    char why[200];
} tracked_t;

static int positive_int(const char *name, const char *text, int lo, int hi, int *out)
{
    char *end;
    long v = strtol(text, &end, 10);
    if (end == text || *end || v < lo || v > hi) {
        fprintf(stderr, "torsion spectrum: --%s: expected a whole number in [%d, %d], got '%s'\n",
                name, lo, hi, text);
        return 2;
    }
    *out = (int)v;
    return 0;
}

/* The linearised modes of the plant to track, and their search bands. */
static int model_targets(const arg_opt_t *opts, int n_modes, double band, double fmax_hz,
                         tracked_t *tr, int *n_tr)
{
    plant_t p;
    if (cli_load_plant("spectrum", args_get(opts, "plant"), &p))
        return 2;
    double c = p.n_gears > 0 ? p.gears[0].c_min : 0.0;
    if (args_get(opts, "damping-c")) {
        if (args_double("spectrum", "damping-c", args_get(opts, "damping-c"), &c))
            return 2;
        if (p.n_gears == 0 || c < p.gears[0].c_min || c > p.gears[0].c_max) {
            fprintf(stderr,
                    "torsion spectrum: --damping-c: must be in [c_min, c_max] = [%g, %g], got %g\n",
                    p.n_gears ? p.gears[0].c_min : 0.0, p.n_gears ? p.gears[0].c_max : 0.0, c);
            return 2;
        }
    }
    sim_config_t cfg;
    sim_config_default(&cfg);
    static lin_result_t r; /* about 20 kB: not on the stack */
    char why[640] = "";
    /* the modes below 200 Hz, as torsion eigen --operating nominal gives them by default */
    double lin_fmax = fmax_hz < SPECTRUM_MODEL_FMAX ? fmax_hz : SPECTRUM_MODEL_FMAX;
    int rc = lin_operating_modes(&p, &cfg, c, lin_fmax, &r, why, sizeof why);
    if (rc) {
        fprintf(stderr, "torsion spectrum: %s: %s\n", args_get(opts, "plant"), why);
        return rc == TD_EINVAL || rc == TD_ERANGE ? 2 : 1;
    }
    lin_mode_t m[SPECTRUM_MAX_MODES];
    /* the band must fit below the Nyquist frequency */
    int n = mtrack_targets(&r, 0.0, fmax_hz / (1 + band), m, n_modes);
    for (int k = 0; k < n; k++) {
        tr[k].model = m[k];
        tr[k].band_lo = m[k].freq_hz * (1 - band);
        tr[k].band_hi = m[k].freq_hz * (1 + band);
    }
    *n_tr = n;
    return 0;
}

static void print_json(const char *channel, const rp_table_t *tab, int segment, double skip,
                       const spec_t *s, int segs, const double *psd, size_t n_out,
                       const tracked_t *tr, int n_tr, bool tracking)
{
    cJSON *o = cJSON_CreateObject();
    cJSON_AddStringToObject(o, "channel", channel);
    cJSON_AddNumberToObject(o, "rate_hz", tab->rate_hz);
    cJSON_AddNumberToObject(o, "segment", segment);
    cJSON_AddNumberToObject(o, "df_hz", spec_df(s));
    cJSON_AddNumberToObject(o, "segments", segs);
    cJSON_AddNumberToObject(o, "skip_s", skip);
    cJSON_AddStringToObject(o, "window", "hann, 50 % overlap, mean removed per segment");
    cJSON_AddStringToObject(o, "density", "one-sided, unit^2/Hz");
    cJSON *f = cJSON_AddArrayToObject(o, "frequency_hz");
    cJSON *d = cJSON_AddArrayToObject(o, "psd");
    for (size_t k = 0; k < n_out; k++) {
        cJSON_AddItemToArray(f, cJSON_CreateNumber(k * spec_df(s)));
        cJSON_AddItemToArray(d, cJSON_CreateNumber(psd[k]));
    }
    if (tracking) {
        cJSON *arr = cJSON_AddArrayToObject(o, "modes");
        for (int k = 0; k < n_tr; k++) {
            cJSON *m = cJSON_CreateObject();
            cJSON_AddNumberToObject(m, "model_hz", tr[k].model.freq_hz);
            cJSON_AddNumberToObject(m, "model_damping_ratio", tr[k].model.damping_ratio);
            cJSON *b = cJSON_AddArrayToObject(m, "band_hz");
            cJSON_AddItemToArray(b, cJSON_CreateNumber(tr[k].band_lo));
            cJSON_AddItemToArray(b, cJSON_CreateNumber(tr[k].band_hi));
            cJSON_AddBoolToObject(m, "found", tr[k].rc == 0);
            if (tr[k].rc == 0) {
                cJSON_AddNumberToObject(m, "frequency_hz", tr[k].pk.freq_hz);
                cJSON_AddNumberToObject(m, "damping_ratio", tr[k].pk.damping_ratio);
                cJSON_AddNumberToObject(m, "peak_hz", tr[k].pk.peak_hz);
                cJSON_AddNumberToObject(m, "half_power_hz_lo", tr[k].pk.f_lo_hz);
                cJSON_AddNumberToObject(m, "half_power_hz_hi", tr[k].pk.f_hi_hz);
                cJSON_AddNumberToObject(m, "bandwidth_bins", tr[k].pk.bandwidth_bins);
                cJSON_AddNumberToObject(m, "shift_rel", tr[k].pk.freq_hz / tr[k].model.freq_hz - 1);
            } else {
                cJSON_AddStringToObject(m, "why", tr[k].why);
            }
            cJSON_AddItemToArray(arr, m);
        }
    }
    char *js = cJSON_Print(o);
    if (js)
        puts(js);
    free(js);
    cJSON_Delete(o);
}

static void print_table(const char *channel, const rp_table_t *tab, int segment, double skip,
                        const spec_t *s, int segs, const double *psd, size_t n_out,
                        const tracked_t *tr, int n_tr, bool tracking)
{
    printf("%s: %g Hz, %d-sample Hann segments (df %.4f Hz), 50 %% overlap, %d segments "
           "from t = %g s\n",
           channel, tab->rate_hz, segment, spec_df(s), segs, skip);
    printf("%12s %16s\n", "frequency_Hz", "psd_unit2_per_Hz");
    for (size_t k = 0; k < n_out; k++)
        printf("%12.4f %16.6e\n", k * spec_df(s), psd[k]);
    if (!tracking)
        return;
    printf("\n%4s %10s %11s %17s %12s %10s %9s %8s\n", "mode", "model_Hz", "model_zeta", "band_Hz",
           "tracked_Hz", "zeta", "shift_%", "bw_bins");
    for (int k = 0; k < n_tr; k++) {
        printf("%4d %10.3f %11.4f %8.2f..%-7.2f", k + 1, tr[k].model.freq_hz,
               tr[k].model.damping_ratio, tr[k].band_lo, tr[k].band_hi);
        if (tr[k].rc == 0)
            printf(" %12.3f %10.4f %9.2f %8.1f\n", tr[k].pk.freq_hz, tr[k].pk.damping_ratio,
                   100 * (tr[k].pk.freq_hz / tr[k].model.freq_hz - 1), tr[k].pk.bandwidth_bins);
        else
            printf(" not found: %s\n", tr[k].why);
    }
}

int cmd_spectrum(int argc, char **argv)
{
    arg_opt_t opts[] = {{"channel", true, NULL}, {"segment", true, NULL}, {"skip", true, NULL},
                        {"fmax", true, NULL},    {"plant", true, NULL},   {"damping-c", true, NULL},
                        {"modes", true, NULL},   {"band", true, NULL},    {"json", false, NULL},
                        {"help", false, NULL},   {NULL, false, NULL}};
    if (argc > 0 && (strcmp(argv[0], "--help") == 0 || strcmp(argv[0], "-h") == 0)) {
        fputs(spectrum_help, stdout);
        return 0;
    }
    if (argc < 1 || argv[0][0] == '-') {
        fprintf(stderr, "torsion spectrum: expected FILE.csv first\n%s", spectrum_help);
        return 2;
    }
    const char *file = argv[0];
    if (args_parse("spectrum", argc - 1, argv + 1, opts))
        return 2;
    if (args_get(opts, "help")) {
        fputs(spectrum_help, stdout);
        return 0;
    }
    const char *channel = args_get(opts, "channel");
    if (!channel || !channel[0] || strchr(channel, ',') || strcmp(channel, "t") == 0) {
        fprintf(stderr, "torsion spectrum: --channel NAME: one column of the CSV other than t\n");
        return 2;
    }
    int segment = 4096, n_modes = 2;
    double skip = 0, band = MTRACK_BAND_REL, fmax = INFINITY;
    if (args_get(opts, "segment") && positive_int("segment", args_get(opts, "segment"),
                                                  SPEC_MIN_SEGMENT, SPEC_MAX_SEGMENT, &segment))
        return 2;
    if (args_get(opts, "modes") &&
        positive_int("modes", args_get(opts, "modes"), 1, SPECTRUM_MAX_MODES, &n_modes))
        return 2;
    if (args_get(opts, "skip") && args_double("spectrum", "skip", args_get(opts, "skip"), &skip))
        return 2;
    if (!(skip >= 0)) {
        fprintf(stderr, "torsion spectrum: --skip: must be >= 0 s, got %g\n", skip);
        return 2;
    }
    if (args_get(opts, "band") && args_double("spectrum", "band", args_get(opts, "band"), &band))
        return 2;
    if (!(band > 0 && band < 1)) {
        fprintf(stderr, "torsion spectrum: --band: must be in (0, 1), got %g\n", band);
        return 2;
    }
    if (args_get(opts, "fmax") && args_double("spectrum", "fmax", args_get(opts, "fmax"), &fmax))
        return 2;
    if (!(fmax > 0)) {
        fprintf(stderr, "torsion spectrum: --fmax: must be > 0 Hz, got %g\n", fmax);
        return 2;
    }
    bool tracking = args_get(opts, "plant") != NULL;
    if (!tracking &&
        (args_get(opts, "damping-c") || args_get(opts, "modes") || args_get(opts, "band"))) {
        fprintf(stderr, "torsion spectrum: --damping-c, --modes and --band need --plant\n");
        return 2;
    }

    rp_table_t tab;
    char why[512] = "";
    int rc = rp_table_load(file, channel, NULL, NULL, 0, &tab, why, sizeof why);
    if (rc) {
        /* the loader's option is --channels (torsion replay's) */
        if (strncmp(why, "--channels", 10) == 0)
            fprintf(stderr, "torsion spectrum: --channel%s\n", why + 10);
        else
            fprintf(stderr, "torsion spectrum: %s\n", why);
        return rc == TD_ENOMEM ? 1 : 2;
    }
    int status = 2;
    double *x = NULL, *psd = NULL;
    spec_t *s = NULL;
    if (!tab.even || !(tab.rate_hz > 0)) {
        if (tab.n_rows < 2)
            fprintf(stderr, "torsion spectrum: %s: fewer than 2 rows\n", file);
        else
            fprintf(stderr,
                    "torsion spectrum: %s: rows not evenly spaced in t (data row %zu is off "
                    "the grid): a spectrum needs a constant rate\n",
                    file, tab.uneven_row + 1);
        goto out_free_table;
    }
    size_t first = (size_t)ceil(skip * tab.rate_hz - 1e-9);
    if (first >= tab.n_rows || tab.n_rows - first < (size_t)segment) {
        fprintf(stderr,
                "torsion spectrum: %s: %zu rows after --skip %g s, a %d-sample segment needs "
                "at least %d (lower --segment or --skip)\n",
                file, first < tab.n_rows ? tab.n_rows - first : 0, skip, segment, segment);
        goto out_free_table;
    }
    size_t n = tab.n_rows - first;
    x = malloc(n * sizeof *x);
    if (!x) {
        status = 1;
        goto out_free_table;
    }
    for (size_t i = 0; i < n; i++) {
        const rp_cell_t *c = &tab.cells[first + i];
        if (c->len == 0 || ingest_number(tab.text + c->off, c->len, &x[i]) != 0) {
            fprintf(stderr, "torsion spectrum: %s: data row %zu: no sample of %s\n", file,
                    first + i + 1, channel);
            goto out_free_x;
        }
    }
    spec_config_t cfg = {.fs_hz = tab.rate_hz, .segment = segment, .average = 0};
    s = spec_create(&cfg, why, sizeof why);
    if (!s) {
        fprintf(stderr, "torsion spectrum: %s\n", why);
        status = 1;
        goto out_free_x;
    }
    psd = malloc(spec_bins(s) * sizeof *psd);
    if (!psd || spec_feed(s, x, n) != 0) {
        status = 1;
        goto out_free_spec;
    }
    int segs = spec_psd(s, psd, spec_bins(s));
    if (segs <= 0) {
        status = 1;
        goto out_free_spec;
    }
    double nyquist = (spec_bins(s) - 1) * spec_df(s);
    tracked_t tr[SPECTRUM_MAX_MODES];
    int n_tr = 0;
    if (tracking) {
        int trc = model_targets(opts, n_modes, band, nyquist, tr, &n_tr);
        if (trc) {
            status = trc;
            goto out_free_spec;
        }
        for (int k = 0; k < n_tr; k++) {
            tr[k].why[0] = 0;
            tr[k].rc = mtrack_peak(psd, spec_bins(s), spec_df(s), tr[k].band_lo, tr[k].band_hi,
                                   &tr[k].pk, tr[k].why, sizeof tr[k].why);
        }
    }
    size_t n_out = spec_bins(s);
    if (fmax < nyquist)
        n_out = (size_t)floor(fmax / spec_df(s)) + 1;
    if (args_get(opts, "json"))
        print_json(channel, &tab, segment, first / tab.rate_hz, s, segs, psd, n_out, tr, n_tr,
                   tracking);
    else
        print_table(channel, &tab, segment, first / tab.rate_hz, s, segs, psd, n_out, tr, n_tr,
                    tracking);
    status = fflush(stdout) == 0 && !ferror(stdout) ? 0 : 1;

out_free_spec:
    free(psd);
    spec_destroy(s);
out_free_x:
    free(x);
out_free_table:
    rp_table_free(&tab);
    return status;
}
