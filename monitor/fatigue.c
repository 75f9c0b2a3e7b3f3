/* Fatigue consumed per shaft section: shear stress from torque, rainflow
 * cycles, Goodman, Basquin with an endurance limit (Haibach, cutoff or the
 * line continued), Palmgren-Miner. Conventions and sources: fatigue.h and
 * docs/fatigue.md. */
#include "fatigue.h"

#include <math.h>
#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"
#include "rainflow.h"

#define PI      3.14159265358979323846
#define SQRT3   1.73205080756887729353
#define N_FLOOR 0.5 /* one reversal: Basquin at S_ar = sigma_f */

double fatigue_shear_stress(double torque_Nm, double d_o, double d_i)
{
    return 16 * torque_Nm * d_o / (PI * (d_o * d_o * d_o * d_o - d_i * d_i * d_i * d_i));
}

double fatigue_section_stress(const plant_section_t *s, double torque_Nm)
{
    return SQRT3 * s->Kt * fatigue_shear_stress(torque_Nm, s->d_o, s->d_i);
}

double fatigue_goodman(const plant_material_t *m, double S_a, double S_m)
{
    double r = fabs(S_m) / m->S_u;

    if (!(r < 1))
        return INFINITY;
    return S_a / (1 - r);
}

/* Basquin, sigma_a = sigma_f (2N)^b, solved for N. */
static double basquin(const plant_material_t *m, double S)
{
    return 0.5 * pow(S / m->sigma_f, 1 / m->b);
}

double fatigue_life_cycles(const plant_material_t *m, double S_ar)
{
    double N;

    if (!(S_ar > 0))
        return INFINITY;
    if (S_ar >= m->S_e || m->below == PLANT_BELOW_BASQUIN)
        N = basquin(m, S_ar);
    else if (m->below == PLANT_BELOW_CUTOFF)
        return INFINITY;
    else /* Haibach: slope 2k - 1 below the knee, k = -1/b */
        N = basquin(m, m->S_e) * pow(m->S_e / S_ar, 2 * (-1 / m->b) - 1);
    return N > N_FLOOR ? N : N_FLOOR;
}

double fatigue_cycle_damage(const plant_material_t *m, double range, double mean, double count)
{
    return count / fatigue_life_cycles(m, fatigue_goodman(m, 0.5 * range, mean));
}

void fatigue_config_default(fatigue_config_t *c)
{
    c->gate_Pa = 1e6;
    c->residue_cap = 0;
}

/* A section's sink: the rainflow counts torque, scale turns it into stress. */
typedef struct {
    const plant_material_t *mat;
    double scale; /* equivalent stress per torque, Pa / (N m) */
    fatigue_account_t acc;
} tally_t;

typedef struct {
    plant_section_t sec;
    rf_t *rf;
    tally_t tally;
} section_t;

struct fatigue {
    int n;
    section_t sections[PLANT_MAX_SECTIONS];
    plant_material_t materials[PLANT_MAX_MATERIALS];
    int n_materials;
};

static void tally_cycle(void *ctx, const rf_cycle_t *c)
{
    tally_t *t = ctx;
    double range = t->scale * c->range, mean = t->scale * c->mean;
    double S_ar = fatigue_goodman(t->mat, 0.5 * range, mean);

    t->acc.cycles += c->count;
    t->acc.damage += c->count / fatigue_life_cycles(t->mat, S_ar);
    if (S_ar >= t->mat->S_e)
        t->acc.cycles_damaging += c->count;
    if (range > t->acc.max_range_Pa)
        t->acc.max_range_Pa = range;
    if (S_ar > t->acc.max_amplitude_Pa)
        t->acc.max_amplitude_Pa = S_ar;
}

fatigue_t *fatigue_create(const plant_t *p, const fatigue_config_t *cfg, char *why,
                          size_t why_len)
{
    fatigue_config_t def;
    plant_error_t perr;
    fatigue_t *f;

    if (!cfg) {
        fatigue_config_default(&def);
        cfg = &def;
    }
    if (!p) {
        td_why(why, why_len, "fatigue: no plant");
        return NULL;
    }
    if (plant_validate(p, &perr)) {
        td_why(why, why_len, "fatigue: %s", perr.message);
        return NULL;
    }
    if (!isfinite(cfg->gate_Pa) || cfg->gate_Pa < 0) {
        td_why(why, why_len, "fatigue: gate must be finite and >= 0 Pa, got %g", cfg->gate_Pa);
        return NULL;
    }
    if (cfg->residue_cap != 0 && cfg->residue_cap < 3) {
        td_why(why, why_len, "fatigue: residue capacity must be 0 (default) or >= 3, got %zu",
               cfg->residue_cap);
        return NULL;
    }
    if (!(f = calloc(1, sizeof *f))) {
        td_why(why, why_len, "fatigue: out of memory");
        return NULL;
    }
    memcpy(f->materials, p->materials, sizeof f->materials);
    f->n_materials = p->n_materials;
    for (int i = 0; i < p->n_sections; i++) {
        section_t *s = &f->sections[i];
        s->sec = p->sections[i];
        s->tally.mat = &f->materials[s->sec.material];
        s->tally.scale = fatigue_section_stress(&s->sec, 1.0);
        /* the gate in torque: the counter runs on the channel's own samples */
        if (!(s->rf = rf_create(cfg->gate_Pa / s->tally.scale, cfg->residue_cap))) {
            fatigue_destroy(f);
            td_why(why, why_len, "fatigue: out of memory");
            return NULL;
        }
        f->n = i + 1;
    }
    return f;
}

void fatigue_destroy(fatigue_t *f)
{
    if (!f)
        return;
    for (int i = 0; i < f->n; i++)
        rf_destroy(f->sections[i].rf);
    free(f);
}

int fatigue_n_sections(const fatigue_t *f)
{
    return f->n;
}

const plant_section_t *fatigue_section(const fatigue_t *f, int i)
{
    return i >= 0 && i < f->n ? &f->sections[i].sec : NULL;
}

const plant_material_t *fatigue_material(const fatigue_t *f, int i)
{
    return i >= 0 && i < f->n_materials ? &f->materials[i] : NULL;
}

void fatigue_feed(fatigue_t *f, plant_torque_t channel, const double *torque_Nm, size_t n)
{
    for (int i = 0; i < f->n; i++) {
        section_t *s = &f->sections[i];
        if (s->sec.torque == channel)
            rf_feed(s->rf, torque_Nm, n, tally_cycle, &s->tally);
    }
}

int fatigue_account_closed(const fatigue_t *f, int i, fatigue_account_t *out)
{
    rf_stats_t st;

    if (i < 0 || i >= f->n)
        return TD_EINVAL;
    *out = f->sections[i].tally.acc;
    rf_stats(f->sections[i].rf, &st);
    out->samples = st.samples;
    return 0;
}

int fatigue_account(fatigue_t *f, int i, fatigue_account_t *out)
{
    tally_t t;
    int rc;

    if ((rc = fatigue_account_closed(f, i, out)))
        return rc;
    t = f->sections[i].tally;
    rf_residue(f->sections[i].rf, tally_cycle, &t);
    t.acc.samples = out->samples;
    *out = t.acc;
    return 0;
}

void fatigue_reset(fatigue_t *f)
{
    for (int i = 0; i < f->n; i++) {
        rf_reset(f->sections[i].rf);
        memset(&f->sections[i].tally.acc, 0, sizeof f->sections[i].tally.acc);
    }
}
