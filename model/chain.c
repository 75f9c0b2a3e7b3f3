/* Drive-chain topology: nodes, members, and the reduced coordinates that
 * eliminate the sun gears (Willis, eq. 2a) and rigid housings. */
#include "chain.h"

#include <stdlib.h>
#include <string.h>

static int count_nodes(const plant_t *p, const int *subdiv)
{
    int n = 0;
    for (int j = 0; j <= p->n_elements; j++) {
        n += plant_gear_at(p, j) >= 0 ? 3 : 1;
        if (j < p->n_elements && p->elements[j].kind == PLANT_SHAFT)
            n += (subdiv ? subdiv[j] : 1) - 1;
    }
    return n;
}

static chain_node_t shaft_node(double x, int elem)
{
    chain_node_t n = {.kind = NODE_SHAFT, .x = x, .red = {-1, -1}, .elem = elem, .gear = -1};
    return n;
}

chain_t *chain_create(const plant_t *p, chain_housing_t housing, const int *subdiv,
                      const char **why)
{
    chain_t *c = calloc(1, sizeof *c);
    if (!c)
        return NULL;
    c->plant = *p;
    plant_t *pl = &c->plant;
    for (int g = 0; g < pl->n_gears; g++) {
        if (housing != CHAIN_HOUSING_PLANT)
            pl->gears[g].support = (plant_housing_t)housing;
        if (pl->gears[g].support == HOUSING_ELASTIC && !(pl->gears[g].K0 > 0)) {
            if (why)
                *why = "elastic housing needs gears[].housing.K0 > 0";
            free(c);
            return NULL;
        }
        c->housing_red[g] = c->housing_full[g] = -1;
    }
    int nmax = count_nodes(pl, subdiv);
    c->nodes = calloc((size_t)nmax, sizeof *c->nodes);
    c->members = calloc((size_t)nmax, sizeof *c->members);
    if (!c->nodes || !c->members) {
        chain_destroy(c);
        return NULL;
    }

    int left_of[PLANT_MAX_ELEMENTS + 1], right_of[PLANT_MAX_ELEMENTS + 1];
    int n = 0;
    for (int j = 0; j <= pl->n_elements; j++) {
        double x = plant_junction_x(pl, j);
        int g = plant_gear_at(pl, j);
        if (g >= 0) {
            const plant_gear_t *gr = &pl->gears[g];
            c->nodes[n] = shaft_node(x, j - 1);
            c->nodes[n].inertia = gr->sun_inertia;
            c->nodes[n].gear = g;
            c->sun_full[g] = left_of[j] = n++;
            c->nodes[n] = shaft_node(x, -1);
            c->nodes[n].kind = NODE_HOUSING;
            c->nodes[n].inertia = gr->housing_inertia;
            c->nodes[n].stiffness = gr->support == HOUSING_ELASTIC ? gr->K0 : 0.0;
            c->nodes[n].gear = g;
            c->housing_full[g] = n++;
            c->nodes[n] = shaft_node(x, j);
            c->nodes[n].inertia = gr->carrier_inertia;
            c->nodes[n].gear = g;
            c->carrier_full[g] = right_of[j] = n++;
        } else {
            c->nodes[n] = shaft_node(x, j > 0 ? j - 1 : 0);
            left_of[j] = right_of[j] = n++;
        }
        if (j == pl->n_elements)
            break;
        const plant_element_t *e = &pl->elements[j];
        int s = (e->kind == PLANT_SHAFT && subdiv) ? subdiv[j] : 1;
        c->elem_first_member[j] = c->n_members;
        c->elem_members[j] = s;
        int prev = right_of[j];
        for (int k = 0; k < s; k++) {
            chain_member_t *m = &c->members[c->n_members++];
            m->elem = j;
            m->a = prev;
            m->tau = e->tau;
            if (e->kind == PLANT_COUPLING) {
                m->spring = true;
                m->k = e->stiffness;
            } else {
                m->len = e->length / s;
                m->gj = e->G * e->J_E;
                m->rhoj = plant_elem_rho_j(e);
            }
            if (k < s - 1) {
                c->nodes[n] = shaft_node(x + e->length * (k + 1) / s, j);
                prev = n++;
            } else {
                prev = -1; /* the next junction's left node, set below */
            }
            m->b = prev;
        }
    }
    c->n_full = n;
    memcpy(c->junction_left, left_of, (size_t)(pl->n_elements + 1) * sizeof left_of[0]);
    memcpy(c->junction_right, right_of, (size_t)(pl->n_elements + 1) * sizeof right_of[0]);
    /* close each element's last member on the following junction's left node */
    for (int j = 0; j < pl->n_elements; j++) {
        chain_member_t *last = &c->members[c->elem_first_member[j] + c->elem_members[j] - 1];
        last->b = left_of[j + 1];
    }
    /* lumped inertias: coupling hubs and bodies */
    for (int j = 0; j < pl->n_elements; j++) {
        const plant_element_t *e = &pl->elements[j];
        if (e->kind == PLANT_COUPLING) {
            c->nodes[right_of[j]].inertia += e->hub_inertia[0];
            c->nodes[left_of[j + 1]].inertia += e->hub_inertia[1];
        }
    }
    for (int b = 0; b < pl->n_bodies; b++)
        c->nodes[left_of[pl->bodies[b].at]].inertia += pl->bodies[b].inertia;

    /* reduced coordinates: every full node but suns and rigid housings */
    int r = 0;
    for (int i = 0; i < n; i++) {
        chain_node_t *nd = &c->nodes[i];
        bool sun = nd->gear >= 0 && c->sun_full[nd->gear] == i;
        bool rigid = nd->kind == NODE_HOUSING && pl->gears[nd->gear].support == HOUSING_RIGID;
        if (sun || rigid)
            continue;
        nd->red[0] = r;
        nd->coef[0] = 1.0;
        if (nd->kind == NODE_HOUSING)
            c->housing_red[nd->gear] = r;
        r++;
    }
    c->n_red = r;
    for (int g = 0; g < pl->n_gears; g++) {
        chain_node_t *sun = &c->nodes[c->sun_full[g]];
        sun->red[0] = c->nodes[c->carrier_full[g]].red[0];
        sun->coef[0] = 1.0 + pl->gears[g].r_rs;              /* kappa */
        sun->red[1] = c->housing_red[g];
        sun->coef[1] = c->housing_red[g] >= 0 ? -pl->gears[g].r_rs : 0.0;
    }
    return c;
}

void chain_destroy(chain_t *c)
{
    if (!c)
        return;
    free(c->nodes);
    free(c->members);
    free(c);
}

void chain_scatter2(const chain_t *c, int a, int b, const double ke[4], double *m)
{
    const int nodes[2] = {a, b};
    const int n = c->n_red;
    for (int i = 0; i < 2; i++) {
        const chain_node_t *ni = &c->nodes[nodes[i]];
        for (int j = 0; j < 2; j++) {
            const chain_node_t *nj = &c->nodes[nodes[j]];
            double v = ke[2 * i + j];
            if (v == 0.0)
                continue;
            for (int p = 0; p < 2; p++) {
                if (ni->red[p] < 0)
                    continue;
                for (int q = 0; q < 2; q++) {
                    if (nj->red[q] < 0)
                        continue;
                    m[ni->red[p] * n + nj->red[q]] += ni->coef[p] * v * nj->coef[q];
                }
            }
        }
    }
}

void chain_scatter1(const chain_t *c, int a, double v, double *m)
{
    const chain_node_t *nd = &c->nodes[a];
    for (int p = 0; p < 2; p++) {
        if (nd->red[p] < 0)
            continue;
        for (int q = 0; q < 2; q++) {
            if (nd->red[q] < 0)
                continue;
            m[nd->red[p] * c->n_red + nd->red[q]] += nd->coef[p] * v * nd->coef[q];
        }
    }
}

void chain_expand(const chain_t *c, const double *u_red, double *u_full)
{
    for (int i = 0; i < c->n_full; i++) {
        const chain_node_t *nd = &c->nodes[i];
        double u = 0.0;
        for (int p = 0; p < 2; p++)
            if (nd->red[p] >= 0)
                u += nd->coef[p] * u_red[nd->red[p]];
        u_full[i] = u;
    }
}

void chain_add_lumped(const chain_t *c, double *m, double *k)
{
    for (int i = 0; i < c->n_full; i++) {
        if (m && c->nodes[i].inertia != 0.0)
            chain_scatter1(c, i, c->nodes[i].inertia, m);
        if (k && c->nodes[i].stiffness != 0.0)
            chain_scatter1(c, i, c->nodes[i].stiffness, k);
    }
}
