/* Drive-chain topology shared by the FEM and hybrid models: nodes (shaft
 * cross-sections and gear housings), members (shaft pieces and coupling
 * springs) and the transformation T from reduced to full coordinates that
 * eliminates each sun coordinate by Willis' constraint (2a),
 *   theta_sun = kappa * theta_carrier - r_RS * phi_R,
 * and each rigidly supported housing (phi_R = 0). */
#ifndef TORSION_CHAIN_H
#define TORSION_CHAIN_H

#include "plant.h"

typedef enum { NODE_SHAFT = 0, NODE_HOUSING = 1 } chain_node_kind_t;

typedef struct {
    chain_node_kind_t kind;
    double x;            /* abscissa, m (housing: the gear's) */
    double inertia;      /* lumped mass moment of inertia, kg m^2 */
    double stiffness;    /* to ground (housing K0), N m/rad */
    int red[2];          /* reduced coordinates this full one depends on, -1 = none */
    double coef[2];      /* u_full = coef[0] u_red[red[0]] + coef[1] u_red[red[1]] */
    int elem;            /* element the node belongs to (junction nodes: the left one), -1 housing */
    int gear;            /* gear index for housing, sun and carrier nodes, else -1 */
} chain_node_t;

typedef struct {
    int a, b;            /* full node indices, left and right */
    int elem;            /* plant element index */
    bool spring;         /* coupling spring (massless) instead of a shaft piece */
    double len;          /* length, m (0 for springs) */
    double gj;           /* G J_E, N m^2 (shaft) */
    double rhoj;         /* rho (J_E + J_I), kg m (shaft) */
    double k;            /* spring stiffness, N m/rad (coupling) */
    double tau;          /* Voigt retardation time, s */
} chain_member_t;

typedef struct {
    plant_t plant;       /* copy, with the housing support override applied */
    chain_node_t *nodes;
    int n_full;
    int n_red;
    chain_member_t *members;
    int n_members;
    int housing_red[PLANT_MAX_GEARS]; /* reduced index of phi_R, -1 if rigid */
    int housing_full[PLANT_MAX_GEARS];
    int sun_full[PLANT_MAX_GEARS];
    int carrier_full[PLANT_MAX_GEARS];
    int junction_left[PLANT_MAX_ELEMENTS + 1];  /* full node ending elements[j-1] (sun side) */
    int junction_right[PLANT_MAX_ELEMENTS + 1]; /* full node starting elements[j] (carrier side) */
    int elem_first_member[PLANT_MAX_ELEMENTS];
    int elem_members[PLANT_MAX_ELEMENTS];
} chain_t;

/* Housing support override for chain_create. */
typedef enum { CHAIN_HOUSING_PLANT = -1, CHAIN_HOUSING_RIGID = 0, CHAIN_HOUSING_ELASTIC = 1 } chain_housing_t;

/* Builds the chain of plant p (copied). Shaft element i is cut into subdiv[i]
 * members (NULL: one member per element, the hybrid model's macro-elements).
 * Returns NULL on allocation failure or if elastic housing is asked for a gear
 * without K0 (then *why, if not NULL, says which). */
chain_t *chain_create(const plant_t *p, chain_housing_t housing, const int *subdiv,
                      const char **why);
void chain_destroy(chain_t *c);

/* Adds the 2x2 full-coordinate matrix ke acting on full nodes (a, b) to the
 * dense row-major n_red x n_red matrix m through T: m += T^T ke T. */
void chain_scatter2(const chain_t *c, int a, int b, const double ke[4], double *m);
/* Adds v at full node a's diagonal: m += v T_a^T T_a. */
void chain_scatter1(const chain_t *c, int a, double v, double *m);

/* Full coordinates u_full (n_full) from reduced u_red (n_red). */
void chain_expand(const chain_t *c, const double *u_red, double *u_full);

/* Lumped inertia and ground stiffness of every node into m and k
 * (dense n_red x n_red, added). */
void chain_add_lumped(const chain_t *c, double *m, double *k);

#endif
