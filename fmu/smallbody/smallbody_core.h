/* Physics of the small-body truth orbit (433 Eros-like): force model and equations of motion.
 *
 * Frames (all SI):
 *  - N, the inertial frame: origin at the body's centre of mass, z along the spin pole (ICRF right
 *    ascension SMALLBODY_POLE_RA_DEG, declination SMALLBODY_POLE_DEC_DEG), x along the ascending node
 *    of the body's equator on the ICRF equator (z_ICRF x pole, the IAU/WGCCRE convention), y = z x x.
 *  - B, the body-fixed frame: the mesh's principal axes (x minimum, z maximum inertia), rotating about
 *    z_N = z_B at SMALLBODY_ROTATION_RATE: r_B = Rz(-theta) r_N with theta = rotation_angle0 + w t.
 * The state vector is y = [r_N (3), v_N (3), mass, delta_v]; t is seconds since the epoch.
 */
#ifndef SMALLBODY_CORE_H
#define SMALLBODY_CORE_H

#include "polyhedron.h"

#define SMALLBODY_STATE_SIZE 8
#define SMALLBODY_STANDARD_GRAVITY 9.80665 /* m/s^2, converts isp [s] to exhaust velocity */
#define SMALLBODY_J2000_JD 2451545.0
#define SMALLBODY_SECONDS_PER_DAY 86400.0
#define SMALLBODY_GM_SUN 1.32712440018e20    /* m^3/s^2 */
#define SMALLBODY_AU 1.495978707e11          /* m */
#define SMALLBODY_SOLAR_PRESSURE_1AU 4.56e-6 /* N/m^2, solar flux / c at 1 AU (as in the Earth FMU) */
#define SMALLBODY_OBLIQUITY_DEG 23.4392911   /* J2000 mean obliquity: ecliptic -> ICRF */
/* Heliocentric orbit, ecliptic J2000 (Eros-like: a from NEAR, angles rounded from JPL's SBDB; the
 * eccentricity and the mean anomaly at J2000 are parameters, 0 and 0 by default = circular). */
#define SMALLBODY_HELIO_A_AU 1.458
#define SMALLBODY_HELIO_INCLINATION_DEG 10.83
#define SMALLBODY_HELIO_NODE_DEG 304.3
#define SMALLBODY_HELIO_PERIAPSIS_DEG 178.8

enum { SB_GRAVITY_POINT_MASS = 0, SB_GRAVITY_POLYHEDRON = 1, SB_GRAVITY_DEGREE2 = 2 };
enum { SB_SHADOW_NONE = 0, SB_SHADOW_CYLINDRICAL = 1, SB_SHADOW_CONICAL = 2 };

typedef struct {
    int gravity_model;
    int enable_srp;
    int enable_tide;
    int shadow_model;
    double reflectivity_coefficient; /* Cr [-] */
    double srp_area;                 /* [m^2] */
    double isp;                      /* [s]; 0 = no mass flow */
    double epoch;                    /* seconds since J2000.0 at t = 0 (from epoch_jd) */
    double rotation_angle0;          /* [rad] at t = 0 */
    double helio_eccentricity;       /* [-] */
    double helio_mean_anomaly_j2000; /* [rad] */
    Polyhedron *body;                /* the mesh (gravity, inside test, shadow); holds scratch space */
    Polyhedron *region;              /* a density region inside it (its density excess; gravity only), or NULL */
} SmallBodyModel;

typedef struct {
    double u[3]; /* thrust acceleration, inertial N [m/s^2] */
} SmallBodyControls;

typedef struct {
    double a_gravity[3];    /* N */
    double a_gravity_bf[3]; /* B */
    double a_srp[3];        /* N */
    double a_tide[3];       /* N, solar tide (third-body perturbation of the Sun) */
    double a_natural[3];    /* N */
    double gravity_potential;
    double sun_direction[3]; /* N, unit vector from the body centre to the Sun */
    double sun_distance;     /* [m] */
    double rotation_angle;   /* [rad], in [0, 2 pi) */
    double shadow;           /* 1 = sunlit, 0 = in the body's shadow */
} SmallBodyAccelerations;

/* NULL if fine, else a static message naming the bad field. */
const char *smallbody_check_model(const SmallBodyModel *model);

/* Position of the Sun relative to the body centre in N [m], at t seconds after the epoch. */
void smallbody_sun_position(const SmallBodyModel *model, double t, double r_sun[3]);

/* Rotation angle theta(t) [rad] in [0, 2 pi). */
double smallbody_rotation_angle(const SmallBodyModel *model, double t);

/* Gravity of the selected model in the body frame B: acceleration and potential (a = grad U). */
void smallbody_gravity_body_fixed(const SmallBodyModel *model, const double r_bf[3], double a_bf[3],
                                  double *potential);

void smallbody_accelerations(const SmallBodyModel *model, double t, const double *y, SmallBodyAccelerations *out);
void smallbody_derivative(const SmallBodyModel *model, const SmallBodyControls *controls, double t, const double *y,
                          double *dydt);

/* N -> B and the velocity relative to the rotating frame. */
void smallbody_to_body_fixed(const SmallBodyModel *model, double t, const double r[3], const double v[3],
                             double r_bf[3], double v_bf[3]);

#endif
