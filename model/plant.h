/* Plant description: the drive train as plain data (macro-elements along the
 * axis, rigid bodies at junctions, planetary gear stages, torque-meters and,
 * optionally, the induction motor's parameters), loaded from a JSON plant file
 * and validated completely.
 * Junction j lies between elements[j-1] and elements[j]; junction 0 is the
 * left (motor) free end and junction n_elements the right free end. */
#ifndef TORSION_PLANT_H
#define TORSION_PLANT_H

#include <stdbool.h>
#include <stddef.h>

#include "motor.h"

#define PLANT_MAX_ELEMENTS 64
#define PLANT_MAX_BODIES 64
#define PLANT_MAX_GEARS 4
#define PLANT_NAME_MAX 48
#define PLANT_MAX_MATERIALS 8
#define PLANT_MAX_SECTIONS 16

typedef enum {
    PLANT_SHAFT = 0,    /* continuous visco-elastic macro-element */
    PLANT_COUPLING = 1, /* massless torsional spring with two hub inertias */
} plant_elem_kind_t;

typedef struct {
    char name[PLANT_NAME_MAX];
    plant_elem_kind_t kind;
    double length;         /* axial length, m (a coupling's is for plots only) */
    /* shaft */
    double G;              /* shear (Kirchhoff) modulus, Pa */
    double density;        /* kg/m^3 */
    double J_E;            /* polar moment of the elastic section, m^4 */
    double J_I;            /* inertia-only layer (shrink-fit parts), m^4 */
    int fem_elements;      /* FEM mesh of this element; 0 = from plant mesh_size */
    /* coupling */
    double stiffness;      /* torsional stiffness, N m/rad */
    double hub_inertia[2]; /* left and right hub, kg m^2 */
    /* both */
    double tau;            /* Voigt retardation time, s */
    bool motor;            /* carries the motor rotor (shaft only) */
} plant_element_t;

typedef struct {
    char name[PLANT_NAME_MAX];
    int at;                /* junction index */
    double inertia;        /* mass moment of inertia, kg m^2 */
} plant_body_t;

typedef enum { HOUSING_RIGID = 0, HOUSING_ELASTIC = 1 } plant_housing_t;

typedef struct {
    int at;                /* interior junction: sun on elements[at-1], carrier on elements[at] */
    double r_rs;           /* rR/rS; kappa = 1 + r_rs (Willis, eq. 2a) */
    double sun_inertia;    /* I_0S, kg m^2 */
    double carrier_inertia;/* I_0C (with planets), kg m^2 */
    double housing_inertia;/* I_0R (housing, ring wheel, reaction arm), kg m^2 */
    plant_housing_t support;
    double K0;             /* housing support stiffness, N m/rad */
    int actuators;         /* number n of linear MR dampers */
    double arm_radius;     /* reaction-arm radius R, m */
    double damping;        /* per-actuator damping c, N s/m: C0 = n c R^2 */
    double c_min, c_max;   /* actuator limits, N s/m */
    double lag;            /* first-order lag of the MR fluid, s */
} plant_gear_t;

/* What a cycle whose equivalent amplitude is below the endurance limit does
 * (docs/fatigue.md): Haibach's continuation of the S-N line at slope 2k - 1
 * (k = -1/b), no damage at all, or the Basquin line continued (elementary Miner). */
typedef enum {
    PLANT_BELOW_HAIBACH = 0,
    PLANT_BELOW_CUTOFF = 1,
    PLANT_BELOW_BASQUIN = 2,
} plant_below_t;

/* A shaft material's fatigue properties, for the equivalent (von Mises)
 * stress of a fully reversed cycle: sigma_a = sigma_f (2N)^b (Basquin),
 * Goodman's mean-stress correction against S_u. */
typedef struct {
    char name[PLANT_NAME_MAX];
    double S_u;          /* ultimate tensile strength, Pa */
    double sigma_f;      /* fatigue strength coefficient sigma_f', Pa */
    double b;            /* fatigue strength exponent, in (-1, 0) */
    double S_e;          /* endurance limit of the part (Marin factors applied), Pa;
                          * < sigma_f and < S_u; the knee N_e = (S_e/sigma_f)^(1/b) / 2 */
    plant_below_t below; /* below S_e */
} plant_material_t;

/* The torque-meter channel whose torque a section sees. */
typedef enum { PLANT_TORQUE_IN = 0, PLANT_TORQUE_OUT = 1 } plant_torque_t;

/* A shaft section watched for fatigue: nominal shear stress
 * tau = 16 T d_o / (pi (d_o^4 - d_i^4)) times Kt. */
typedef struct {
    char name[PLANT_NAME_MAX];
    int element;           /* shaft element it lies on */
    plant_torque_t torque; /* shaft_in before the first gear, shaft_out after the last */
    double d_o, d_i;       /* outer and inner diameter, m (0 <= d_i < d_o) */
    double Kt;             /* stress concentration factor in torsion, >= 1 */
    int material;          /* index in plant_t.materials */
} plant_section_t;

typedef struct plant {
    char name[PLANT_NAME_MAX];
    plant_element_t elements[PLANT_MAX_ELEMENTS];
    int n_elements;
    plant_body_t bodies[PLANT_MAX_BODIES];
    int n_bodies;
    plant_gear_t gears[PLANT_MAX_GEARS];
    int n_gears;
    int tm_input;          /* element index of the input torque-meter section */
    int tm_output;         /* element index of the output torque-meter section */
    int tool;              /* body index of the working tool */
    bool has_motor;        /* the file has a "motor" object */
    motor_params_t motor;  /* valid when has_motor: U peak phase voltage, V; f0, Hz;
                            * p pole pairs; R1, R2, ohm; L1, L2, M, H (motor.h) */
    double mesh_size;      /* default FEM element length, m */
    plant_material_t materials[PLANT_MAX_MATERIALS];
    int n_materials;       /* >= 1: without "materials", the built-in 42CrMo4+QT */
    plant_section_t sections[PLANT_MAX_SECTIONS];
    int n_sections;        /* without "sections", one at each torque-meter */
} plant_t;

/* Error report of the loader: the JSON path and the rule broken. */
typedef struct {
    char message[256];     /* e.g. "elements[3].length: must be > 0, got -0.2" */
} plant_error_t;

/* Parses and validates a plant from JSON text (NUL-terminated).
 * Fills *out; on failure returns TD_EPARSE or TD_EINVAL and writes the reason
 * to *err (if not NULL). The text is not retained. */
int plant_parse(const char *json, plant_t *out, plant_error_t *err);

/* Reads and parses a plant file; TD_EIO if it cannot be read. */
int plant_load(const char *path, plant_t *out, plant_error_t *err);

/* The built-in reference drive (plants/pulverizer.json compiled in). */
int plant_reference(plant_t *out);

/* Checks the invariants of a plant built in code (the loader calls it too).
 * Returns 0 or TD_EINVAL with the reason in *err. */
int plant_validate(const plant_t *p, plant_error_t *err);

/* Serialises a plant to JSON text that plant_parse reads back to the same
 * plant. Returns a malloc'd string the caller frees, or NULL. */
char *plant_to_json(const plant_t *p);

/* Abscissa of junction j, m (sum of the lengths of elements before it). */
double plant_junction_x(const plant_t *p, int j);

/* Per-unit-length inertia rho (J_E + J_I) of a shaft element, kg m. */
double plant_elem_rho_j(const plant_element_t *e);

/* Total mass moment of inertia reduced to the motor shaft (the speed of
 * junction 0) with rigid housings, kg m^2. */
double plant_reduced_inertia(const plant_t *p);

/* Index of the gear at junction j, or -1. */
int plant_gear_at(const plant_t *p, int j);

/* Speed ratio of junction j's carrier-side (or plain) coordinate to junction 0
 * in rigid-body motion: 1 before the first gear, 1/kappa after it, ... */
double plant_speed_ratio(const plant_t *p, int j);

#endif
