/* Small plants built in code for the model tests (no plant file needed). */
#ifndef TORSION_TEST_FIXTURES_H
#define TORSION_TEST_FIXTURES_H

#include <stdio.h>
#include <string.h>

#include "model/plant.h"

static inline plant_element_t fx_shaft(const char *name, double len, double G, double rho,
                                       double je)
{
    plant_element_t e;
    memset(&e, 0, sizeof e);
    snprintf(e.name, sizeof e.name, "%s", name);
    e.kind = PLANT_SHAFT;
    e.length = len;
    e.G = G;
    e.density = rho;
    e.J_E = je;
    return e;
}

static inline plant_element_t fx_coupling(const char *name, double k, double hub_a, double hub_b)
{
    plant_element_t e;
    memset(&e, 0, sizeof e);
    snprintf(e.name, sizeof e.name, "%s", name);
    e.kind = PLANT_COUPLING;
    e.stiffness = k;
    e.hub_inertia[0] = hub_a;
    e.hub_inertia[1] = hub_b;
    e.length = 0.1;
    return e;
}

static inline void fx_init(plant_t *p)
{
    memset(p, 0, sizeof *p);
    snprintf(p->name, sizeof p->name, "fixture");
    p->mesh_size = 0.01;
}

static inline void fx_add(plant_t *p, plant_element_t e) { p->elements[p->n_elements++] = e; }

static inline void fx_body(plant_t *p, const char *name, int at, double inertia)
{
    plant_body_t *b = &p->bodies[p->n_bodies++];
    snprintf(b->name, sizeof b->name, "%s", name);
    b->at = at;
    b->inertia = inertia;
}

static inline plant_gear_t *fx_gear(plant_t *p, int at, double r_rs, double is, double ic,
                                    double ir, double k0)
{
    plant_gear_t *g = &p->gears[p->n_gears++];
    memset(g, 0, sizeof *g);
    g->at = at;
    g->r_rs = r_rs;
    g->sun_inertia = is;
    g->carrier_inertia = ic;
    g->housing_inertia = ir;
    g->support = k0 > 0 ? HOUSING_ELASTIC : HOUSING_RIGID;
    g->K0 = k0;
    g->actuators = 2;
    g->arm_radius = 0.25;
    g->c_max = 5000;
    g->lag = 0.015;
    return g;
}

#endif
