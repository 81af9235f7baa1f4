/* Force model and equations of motion of the small-body truth orbit. See smallbody_core.h. */
#include <math.h>

#include "smallbody_constants.h"
#include "smallbody_core.h"

#define SB_PI 3.14159265358979323846
#define SB_TWO_PI (2.0 * SB_PI)
#define SB_DEG (SB_PI / 180.0)

static double dot3(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static double norm3(const double a[3])
{
    return sqrt(dot3(a, a));
}

const char *smallbody_check_model(const SmallBodyModel *model)
{
    if (model->gravity_model < SB_GRAVITY_POINT_MASS || model->gravity_model > SB_GRAVITY_DEGREE2)
        return "gravity_model must be 0 (point mass), 1 (polyhedron) or 2 (degree-2 harmonics)";
    if (model->shadow_model < SB_SHADOW_NONE || model->shadow_model > SB_SHADOW_CONICAL)
        return "shadow_model must be 0 (none), 1 (cylindrical shadow of the mesh) or 2 (treated as 1)";
    if (!(model->reflectivity_coefficient >= 0.0) || !(model->srp_area >= 0.0) || !isfinite(model->srp_area)
        || !isfinite(model->reflectivity_coefficient))
        return "reflectivity_coefficient and srp_area must be finite and >= 0";
    if (!(model->isp >= 0.0) || !isfinite(model->isp))
        return "isp must be finite and >= 0 (0 disables the mass flow)";
    if (!isfinite(model->epoch))
        return "epoch_jd must be finite";
    if (!isfinite(model->rotation_angle0))
        return "rotation_angle0 must be finite";
    if (!(model->helio_eccentricity >= 0.0 && model->helio_eccentricity < 0.95))
        return "heliocentric_eccentricity must be in [0, 0.95)";
    if (!isfinite(model->helio_mean_anomaly_j2000))
        return "heliocentric_mean_anomaly must be finite";
    if (!model->body)
        return "the mesh is missing";
    return 0;
}

double smallbody_rotation_angle(const SmallBodyModel *model, double t)
{
    const double angle = fmod(model->rotation_angle0 + SMALLBODY_ROTATION_RATE * t, SB_TWO_PI);
    return angle < 0.0 ? angle + SB_TWO_PI : angle;
}

/* Rows of the rotation ICRF -> N: x = node of the body's equator on the ICRF equator, z = pole. */
static void icrf_to_inertial(const double icrf[3], double n[3])
{
    const double ra = SMALLBODY_POLE_RA_DEG * SB_DEG, dec = SMALLBODY_POLE_DEC_DEG * SB_DEG;
    const double z[3] = {cos(dec) * cos(ra), cos(dec) * sin(ra), sin(dec)};
    const double x[3] = {-sin(ra), cos(ra), 0.0};
    const double y[3] = {z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]};
    n[0] = dot3(x, icrf);
    n[1] = dot3(y, icrf);
    n[2] = dot3(z, icrf);
}

void smallbody_sun_position(const SmallBodyModel *model, double t, double r_sun[3])
{
    /* Keplerian heliocentric orbit of the body in the ecliptic J2000 frame. */
    const double a = SMALLBODY_HELIO_A_AU * SMALLBODY_AU, e = model->helio_eccentricity;
    const double n = sqrt(SMALLBODY_GM_SUN / (a * a * a));
    const double M = fmod(model->helio_mean_anomaly_j2000 + n * (model->epoch + t), SB_TWO_PI);
    double E = e < 0.8 ? M : SB_PI;
    int k;
    for (k = 0; k < 30; k++) { /* Newton on Kepler's equation */
        const double dE = (E - e * sin(E) - M) / (1.0 - e * cos(E));
        E -= dE;
        if (fabs(dE) < 1e-15)
            break;
    }
    const double xp = a * (cos(E) - e), yp = a * sqrt(1.0 - e * e) * sin(E);
    const double W = SMALLBODY_HELIO_NODE_DEG * SB_DEG, w = SMALLBODY_HELIO_PERIAPSIS_DEG * SB_DEG;
    const double inc = SMALLBODY_HELIO_INCLINATION_DEG * SB_DEG;
    const double cW = cos(W), sW = sin(W), cw = cos(w), sw = sin(w), ci = cos(inc), si = sin(inc);
    const double ecl[3] = {
        (cW * cw - sW * sw * ci) * xp + (-cW * sw - sW * cw * ci) * yp,
        (sW * cw + cW * sw * ci) * xp + (-sW * sw + cW * cw * ci) * yp,
        (sw * si) * xp + (cw * si) * yp,
    };
    const double eps = SMALLBODY_OBLIQUITY_DEG * SB_DEG;
    /* ecliptic -> ICRF equatorial; the Sun is at minus the body's heliocentric position */
    const double icrf[3] = {-ecl[0], -(cos(eps) * ecl[1] - sin(eps) * ecl[2]), -(sin(eps) * ecl[1] + cos(eps) * ecl[2])};
    icrf_to_inertial(icrf, r_sun);
}

static void degree2_gravity(const double r[3], double a[3], double *potential)
{
    /* U = GM/r + GM R^2 [C20 (3 z^2 - r^2) / (2 r^5) + 3 C22 (x^2 - y^2) / r^5] (unnormalised C20, C22). */
    const double x = r[0], y = r[1], z = r[2];
    const double r2 = x * x + y * y + z * z, rn = sqrt(r2);
    const double r3 = r2 * rn, r5 = r3 * r2, r7 = r5 * r2;
    const double R2 = SMALLBODY_REFERENCE_RADIUS * SMALLBODY_REFERENCE_RADIUS;
    const double k = 0.5 * SMALLBODY_GM * R2 * SMALLBODY_C20; /* U20 = k (3 z^2 / r^5 - 1 / r^3) */
    const double q = 3.0 * SMALLBODY_GM * R2 * SMALLBODY_C22; /* U22 = q (x^2 - y^2) / r^5 */
    const double xy = x * x - y * y;
    *potential = SMALLBODY_GM / rn + k * (3.0 * z * z / r5 - 1.0 / r3) + q * xy / r5;
    const double c = -SMALLBODY_GM / r3;
    const double g20 = k * (3.0 / r5 - 15.0 * z * z / r7);
    a[0] = c * x + g20 * x + q * (2.0 * x / r5 - 5.0 * x * xy / r7);
    a[1] = c * y + g20 * y + q * (-2.0 * y / r5 - 5.0 * y * xy / r7);
    a[2] = c * z + k * (9.0 * z / r5 - 15.0 * z * z * z / r7) + q * (-5.0 * z * xy / r7);
}

void smallbody_gravity_body_fixed(const SmallBodyModel *model, const double r_bf[3], double a_bf[3],
                                  double *potential)
{
    if (model->gravity_model == SB_GRAVITY_POLYHEDRON) {
        polyhedron_gravity(model->body, r_bf, a_bf, potential, 0);
        if (model->region) { /* superposition: the region's density excess over the base density */
            double a_region[3], u_region;
            polyhedron_gravity(model->region, r_bf, a_region, &u_region, 0);
            a_bf[0] += a_region[0];
            a_bf[1] += a_region[1];
            a_bf[2] += a_region[2];
            *potential += u_region;
        }
    } else if (model->gravity_model == SB_GRAVITY_DEGREE2) {
        degree2_gravity(r_bf, a_bf, potential);
    } else {
        const double rn = norm3(r_bf);
        const double k = -SMALLBODY_GM / (rn * rn * rn);
        a_bf[0] = k * r_bf[0];
        a_bf[1] = k * r_bf[1];
        a_bf[2] = k * r_bf[2];
        *potential = SMALLBODY_GM / rn;
    }
}

void smallbody_to_body_fixed(const SmallBodyModel *model, double t, const double r[3], const double v[3],
                             double r_bf[3], double v_bf[3])
{
    const double theta = smallbody_rotation_angle(model, t);
    const double c = cos(theta), s = sin(theta), w = SMALLBODY_ROTATION_RATE;
    r_bf[0] = c * r[0] + s * r[1];
    r_bf[1] = -s * r[0] + c * r[1];
    r_bf[2] = r[2];
    if (v_bf) { /* v relative to the rotating frame: Rz(-theta) (v - w z x r) */
        const double vr[3] = {v[0] + w * r[1], v[1] - w * r[0], v[2]};
        v_bf[0] = c * vr[0] + s * vr[1];
        v_bf[1] = -s * vr[0] + c * vr[1];
        v_bf[2] = vr[2];
    }
}

/* Battin's f(q) = q (3 + 3 q + q^2) / (1 + (1 + q)^(3/2)) = (1 + q)^(3/2) - 1 without cancellation. */
static double battin_f(double q)
{
    return q * (3.0 + 3.0 * q + q * q) / (1.0 + pow(1.0 + q, 1.5));
}

void smallbody_accelerations(const SmallBodyModel *model, double t, const double *y, SmallBodyAccelerations *out)
{
    const double *r = y;
    const double mass = y[6];
    double r_bf[3], r_sun[3];
    int i;
    const double theta = smallbody_rotation_angle(model, t);
    const double c = cos(theta), s = sin(theta);
    r_bf[0] = c * r[0] + s * r[1];
    r_bf[1] = -s * r[0] + c * r[1];
    r_bf[2] = r[2];
    smallbody_gravity_body_fixed(model, r_bf, out->a_gravity_bf, &out->gravity_potential);
    out->a_gravity[0] = c * out->a_gravity_bf[0] - s * out->a_gravity_bf[1];
    out->a_gravity[1] = s * out->a_gravity_bf[0] + c * out->a_gravity_bf[1];
    out->a_gravity[2] = out->a_gravity_bf[2];
    out->rotation_angle = theta;

    smallbody_sun_position(model, t, r_sun);
    out->sun_distance = norm3(r_sun);
    for (i = 0; i < 3; i++) {
        out->sun_direction[i] = r_sun[i] / out->sun_distance;
        out->a_srp[i] = 0.0;
        out->a_tide[i] = 0.0;
    }
    out->shadow = 1.0;

    if (model->enable_srp) {
        const double d[3] = {r_sun[0] - r[0], r_sun[1] - r[1], r_sun[2] - r[2]}; /* spacecraft -> Sun */
        if (model->shadow_model != SB_SHADOW_NONE && dot3(r, d) < 0.0) {
            /* Parallel solar rays (a point Sun at infinity): the shadow cylinder of the mesh itself. */
            const double d_bf[3] = {c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]};
            if (polyhedron_ray_hits(model->body, r_bf, d_bf))
                out->shadow = 0.0;
        }
        if (out->shadow > 0.0) {
            const double dn = norm3(d);
            /* a = -P(1 AU) (AU/d)^2 Cr A/m * (unit vector to the Sun) */
            const double k = -out->shadow * SMALLBODY_SOLAR_PRESSURE_1AU * model->reflectivity_coefficient
                             * model->srp_area / mass * SMALLBODY_AU * SMALLBODY_AU / (dn * dn * dn);
            for (i = 0; i < 3; i++)
                out->a_srp[i] = k * d[i];
        }
    }

    if (model->enable_tide) {
        /* a = GM_sun ((s - r)/|s - r|^3 - s/|s|^3) = -GM_sun/|s - r|^3 (r + f(q) s),
         * q = r.(r - 2 s)/|s|^2 (Battin 1999, Sec. 8.4): no cancellation for |r| << |s|. */
        const double ss = dot3(r_sun, r_sun);
        const double q = (dot3(r, r) - 2.0 * dot3(r, r_sun)) / ss;
        const double d[3] = {r_sun[0] - r[0], r_sun[1] - r[1], r_sun[2] - r[2]};
        const double dn = norm3(d);
        const double k = -SMALLBODY_GM_SUN / (dn * dn * dn), f = battin_f(q);
        for (i = 0; i < 3; i++)
            out->a_tide[i] = k * (r[i] + f * r_sun[i]);
    }

    for (i = 0; i < 3; i++)
        out->a_natural[i] = out->a_gravity[i] + out->a_srp[i] + out->a_tide[i];
}

void smallbody_derivative(const SmallBodyModel *model, const SmallBodyControls *controls, double t, const double *y,
                          double *dydt)
{
    SmallBodyAccelerations acc;
    const double u_norm = norm3(controls->u);
    int i;
    smallbody_accelerations(model, t, y, &acc);
    for (i = 0; i < 3; i++) {
        dydt[i] = y[3 + i];
        dydt[3 + i] = acc.a_natural[i] + controls->u[i];
    }
    /* u is an acceleration, so the thrust is m |u| and the mass flow m |u| / (isp g0). */
    dydt[6] = model->isp > 0.0 ? -y[6] * u_norm / (model->isp * SMALLBODY_STANDARD_GRAVITY) : 0.0;
    dydt[7] = u_norm;
}
