/* Physics of the truth orbit: force model and equations of motion (ECI, SI units).
 *
 * Shared by the FMI 3.0 and FMI 2.0 wrappers; knows nothing about FMI. The state vector is
 * y = [r (3), v (3), mass, delta_v]. Time t is in seconds since the epoch; the epoch itself
 * (seconds since J2000.0) sets the Earth rotation angle and the Sun/Moon positions.
 */
#ifndef ORBIT_CORE_H
#define ORBIT_CORE_H

#include <stddef.h>

#define ORBIT_STATE_SIZE 8
#define ORBIT_STANDARD_GRAVITY 9.80665 /* m/s^2, converts isp [s] to exhaust velocity */
#define ORBIT_ROTATION_RATE 7.292115e-5 /* rad/s, IERS nominal mean rate */
#define ORBIT_J2000_JD 2451545.0
#define ORBIT_SECONDS_PER_DAY 86400.0

/* WGS-84 ellipsoid for geodetic altitude. */
#define WGS84_SEMI_MAJOR_AXIS 6378137.0
#define WGS84_FLATTENING (1.0 / 298.257223563)

enum { DENSITY_EXPONENTIAL = 1, DENSITY_HARRIS_PRIESTER = 2 };
enum { SHADOW_NONE = 0, SHADOW_CYLINDRICAL = 1, SHADOW_CONICAL = 2 };

typedef struct {
    int gravity_degree;
    int gravity_order;
    int enable_drag;
    int enable_srp;
    int enable_third_body;
    int density_model;
    int shadow_model;
    double drag_coefficient;        /* Cd [-] */
    double drag_area;               /* [m^2] */
    double reflectivity_coefficient;/* Cr [-] */
    double srp_area;                /* [m^2] */
    double isp;                     /* [s]; 0 = no mass flow */
    double epoch;                   /* seconds since J2000.0 at t = 0 (from the parameter epoch_jd) */
    double harris_priester_exponent;
} OrbitForceModel;

/* Inputs, held constant over one communication step. */
typedef struct {
    double u[3];          /* thrust acceleration, ECI [m/s^2] */
    double density_scale; /* multiplies the density [-] */
} OrbitControls;

/* Everything the force model knows at one state. */
typedef struct {
    double a_gravity[3];
    double a_drag[3];
    double a_srp[3];
    double a_third_body[3];
    double a_natural[3];
    double gravity_potential; /* U with a_gravity = grad U [m^2/s^2] */
    double altitude;          /* geodetic [m] */
    double density;           /* [kg/m^3], after density_scale */
} OrbitAccelerations;

/* Checks a force model; returns NULL if fine, else a static message naming the bad field. */
const char *orbit_check_force_model(const OrbitForceModel *model);

/* Natural accelerations and diagnostics at time t (since epoch) and state y. */
void orbit_accelerations(const OrbitForceModel *model, double density_scale, double t, const double *y,
                         OrbitAccelerations *out);

/* dy/dt for the integrator. */
void orbit_derivative(const OrbitForceModel *model, const OrbitControls *controls, double t, const double *y,
                      double *dydt);

/* Gravity of the embedded field in the Earth-fixed frame: acceleration and potential. */
void orbit_gravity_body_fixed(int degree, int order, const double r_bf[3], double a_bf[3], double *potential);

/* Geodetic altitude over WGS-84 of an Earth-fixed (or ECI: only rho and z matter) position. */
double orbit_geodetic_altitude(const double r[3]);

/* Greenwich rotation angle [rad] at t seconds after an epoch given in seconds since J2000.0. */
double orbit_earth_rotation_angle(double epoch, double t);

#endif
