/* Force model and equations of motion of the truth orbit (ECI, SI units). */
#include <math.h>

#include "atmosphere.h"
#include "ephemeris.h"
#include "gravity_table.h"
#include "orbit_core.h"

#define PI 3.14159265358979323846
#define TWO_PI (2.0 * PI)
#define SECONDS_PER_DAY 86400.0
#define SOLAR_PRESSURE_1AU 4.56e-6 /* N/m^2, solar flux / c at 1 AU */
#define GEODETIC_TOLERANCE 1e-6  /* m, convergence of the geodetic iteration */

/* Cunningham recursion needs V, W up to degree + 1. */
#define V_SIZE (GRAVITY_MAX_DEGREE + 2)

static double dot3(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static double norm3(const double a[3])
{
    return sqrt(dot3(a, a));
}

const char *orbit_check_force_model(const OrbitForceModel *model)
{
    if (model->gravity_degree < 0 || model->gravity_degree > GRAVITY_MAX_DEGREE)
        return "gravity_degree must be in 0 ... 20 (the embedded EIGEN-6S table)";
    if (model->gravity_order < 0 || model->gravity_order > model->gravity_degree)
        return "gravity_order must be in 0 ... gravity_degree";
    if (model->density_model != DENSITY_EXPONENTIAL && model->density_model != DENSITY_HARRIS_PRIESTER)
        return "density_model must be 1 (exponential) or 2 (Harris-Priester)";
    if (model->shadow_model < SHADOW_NONE || model->shadow_model > SHADOW_CONICAL)
        return "shadow_model must be 0 (none), 1 (cylindrical) or 2 (conical)";
    if (!(model->drag_coefficient >= 0.0) || !(model->drag_area >= 0.0))
        return "drag_coefficient and drag_area must be finite and >= 0";
    if (!(model->reflectivity_coefficient >= 0.0) || !(model->srp_area >= 0.0))
        return "reflectivity_coefficient and srp_area must be finite and >= 0";
    if (!(model->isp >= 0.0))
        return "isp must be >= 0 (0 disables the mass flow)";
    if (!isfinite(model->epoch))
        return "epoch_jd must be finite";
    if (!(model->harris_priester_exponent >= 0.0))
        return "harris_priester_exponent must be >= 0";
    return 0;
}

double orbit_earth_rotation_angle(double epoch, double t)
{
    /* IAU 2000 Earth rotation angle at the epoch (UT1 taken equal to the epoch's time scale), then the
     * model's constant rate, so that the angle and ORBIT_ROTATION_RATE stay consistent. */
    const double days = epoch / SECONDS_PER_DAY;
    const double turns = 0.7790572732640 + 0.00273781191135448 * days + fmod(days, 1.0);
    const double angle0 = TWO_PI * fmod(turns, 1.0);
    return fmod(angle0 + ORBIT_ROTATION_RATE * t, TWO_PI);
}

void orbit_gravity_body_fixed(int degree, int order, const double r_bf[3], double a_bf[3], double *potential)
{
    /* Montenbruck & Gill (2000), Sec. 3.2.4: V_nm + i W_nm = (R/r)^(n+1) P_nm(sin phi) e^(i m lambda),
     * computed by a recursion in Cartesian coordinates that has no singularity at the poles. */
    double V[V_SIZE][V_SIZE], W[V_SIZE][V_SIZE];
    const double R = GRAVITY_RADIUS;
    const double r_sqr = dot3(r_bf, r_bf);
    const double rho = R * R / r_sqr;
    const double x0 = R * r_bf[0] / r_sqr, y0 = R * r_bf[1] / r_sqr, z0 = R * r_bf[2] / r_sqr;
    const int n_max = degree + 1, m_max = order + 1;
    int n, m;

    V[0][0] = R / sqrt(r_sqr);
    W[0][0] = 0.0;
    V[1][0] = z0 * V[0][0];
    W[1][0] = 0.0;
    for (n = 2; n <= n_max; n++) {
        V[n][0] = ((2 * n - 1) * z0 * V[n - 1][0] - (n - 1) * rho * V[n - 2][0]) / n;
        W[n][0] = 0.0;
    }
    for (m = 1; m <= m_max; m++) {
        V[m][m] = (2 * m - 1) * (x0 * V[m - 1][m - 1] - y0 * W[m - 1][m - 1]);
        W[m][m] = (2 * m - 1) * (x0 * W[m - 1][m - 1] + y0 * V[m - 1][m - 1]);
        if (m < n_max) {
            V[m + 1][m] = (2 * m + 1) * z0 * V[m][m];
            W[m + 1][m] = (2 * m + 1) * z0 * W[m][m];
        }
        for (n = m + 2; n <= n_max; n++) {
            V[n][m] = ((2 * n - 1) * z0 * V[n - 1][m] - (n + m - 1) * rho * V[n - 2][m]) / (n - m);
            W[n][m] = ((2 * n - 1) * z0 * W[n - 1][m] - (n + m - 1) * rho * W[n - 2][m]) / (n - m);
        }
    }

    double ax = 0.0, ay = 0.0, az = 0.0, u = 0.0;
    for (m = 0; m <= order; m++) {
        for (n = (m > 2 ? m : 2) ; n <= degree; n++) {
            /* degree 0 is added below; degree 1 is zero in a centre-of-mass frame */
            const int k = GRAVITY_INDEX(n, m);
            const double C = GRAVITY_C[k] * GRAVITY_NORMALISATION[k];
            const double S = GRAVITY_S[k] * GRAVITY_NORMALISATION[k];
            u += C * V[n][m] + S * W[n][m];
            if (m == 0) {
                ax -= C * V[n + 1][1];
                ay -= C * W[n + 1][1];
                az -= (n + 1) * C * V[n + 1][0];
            } else {
                const double fac = 0.5 * (n - m + 1) * (n - m + 2);
                ax += 0.5 * (-C * V[n + 1][m + 1] - S * W[n + 1][m + 1]) + fac * (C * V[n + 1][m - 1] + S * W[n + 1][m - 1]);
                ay += 0.5 * (-C * W[n + 1][m + 1] + S * V[n + 1][m + 1]) + fac * (-C * W[n + 1][m - 1] + S * V[n + 1][m - 1]);
                az += (n - m + 1) * (-C * V[n + 1][m] - S * W[n + 1][m]);
            }
        }
    }
    /* Central term separately, so the (small) harmonic sum is not swamped by it before adding. */
    const double gm_r2 = GRAVITY_MU / (R * R);
    const double r_norm = sqrt(r_sqr);
    const double central = -GRAVITY_MU / (r_sqr * r_norm);
    a_bf[0] = central * r_bf[0] + gm_r2 * ax;
    a_bf[1] = central * r_bf[1] + gm_r2 * ay;
    a_bf[2] = central * r_bf[2] + gm_r2 * az;
    *potential = GRAVITY_MU / r_norm + GRAVITY_MU / R * u;
}

double orbit_geodetic_altitude(const double r[3])
{
    /* Fixed-point iteration on the ellipsoid normal (Montenbruck & Gill, Sec. 5.5); converges to
     * sub-millimetre in 3-4 passes for any orbital radius. */
    const double a = WGS84_SEMI_MAJOR_AXIS;
    const double e2 = WGS84_FLATTENING * (2.0 - WGS84_FLATTENING);
    const double rho2 = r[0] * r[0] + r[1] * r[1];
    double dz = e2 * r[2], dz_new, n_radius = a, nh = 0.0;
    int i;
    for (i = 0; i < 20; i++) {
        const double zdz = r[2] + dz;
        nh = sqrt(rho2 + zdz * zdz);
        const double sin_phi = zdz / nh;
        n_radius = a / sqrt(1.0 - e2 * sin_phi * sin_phi);
        dz_new = n_radius * e2 * sin_phi;
        if (fabs(dz - dz_new) < GEODETIC_TOLERANCE) {
            dz = dz_new;
            break;
        }
        dz = dz_new;
    }
    return nh - n_radius;
}

static void gravity_eci(const OrbitForceModel *model, double t, const double r[3], double a[3], double *potential)
{
    if (model->gravity_degree < 2) {
        const double rn = norm3(r);
        const double k = -GRAVITY_MU / (rn * rn * rn);
        a[0] = k * r[0];
        a[1] = k * r[1];
        a[2] = k * r[2];
        *potential = GRAVITY_MU / rn;
        return;
    }
    /* ECI -> Earth-fixed: rotation by theta about z; back with the transpose. */
    const double theta = orbit_earth_rotation_angle(model->epoch, t);
    const double c = cos(theta), s = sin(theta);
    const double r_bf[3] = {c * r[0] + s * r[1], -s * r[0] + c * r[1], r[2]};
    double a_bf[3];
    orbit_gravity_body_fixed(model->gravity_degree, model->gravity_order, r_bf, a_bf, potential);
    a[0] = c * a_bf[0] - s * a_bf[1];
    a[1] = s * a_bf[0] + c * a_bf[1];
    a[2] = a_bf[2];
}

static double shadow_cylindrical(const double r[3], const double r_sun[3])
{
    const double s = norm3(r_sun);
    const double along = dot3(r, r_sun) / s;
    if (along >= 0.0)
        return 1.0;
    const double perp[3] = {r[0] - along * r_sun[0] / s, r[1] - along * r_sun[1] / s, r[2] - along * r_sun[2] / s};
    return norm3(perp) < WGS84_SEMI_MAJOR_AXIS ? 0.0 : 1.0;
}

static double shadow_conical(const double r[3], const double r_sun[3])
{
    /* Fraction of the solar disc visible: overlap of two discs of apparent radii a (Sun), b (Earth)
     * whose centres are c apart (Montenbruck & Gill, Sec. 3.4.2). */
    const double d[3] = {r_sun[0] - r[0], r_sun[1] - r[1], r_sun[2] - r[2]};
    const double dn = norm3(d), rn = norm3(r);
    const double a = asin(SUN_RADIUS / dn);
    const double b = asin(WGS84_SEMI_MAJOR_AXIS / rn);
    double cos_c = -dot3(r, d) / (rn * dn);
    cos_c = cos_c > 1.0 ? 1.0 : (cos_c < -1.0 ? -1.0 : cos_c);
    const double c = acos(cos_c);
    if (c >= a + b)
        return 1.0;
    if (c <= b - a)
        return 0.0;
    if (c <= a - b)
        return 1.0 - (b * b) / (a * a); /* annular: never in LEO, kept for completeness */
    const double x = (c * c + a * a - b * b) / (2.0 * c);
    const double y = sqrt(fmax(a * a - x * x, 0.0));
    const double area = a * a * acos(x / a) + b * b * acos((c - x) / b) - c * y;
    return 1.0 - area / (PI * a * a);
}

static void third_body(double gm, const double r[3], const double s[3], double a[3])
{
    /* Tidal acceleration GM (d/|d|^3 - s/|s|^3), d = s - r: the Earth is accelerated too. */
    const double d[3] = {s[0] - r[0], s[1] - r[1], s[2] - r[2]};
    const double dn = norm3(d), sn = norm3(s);
    const double kd = gm / (dn * dn * dn), ks = gm / (sn * sn * sn);
    a[0] += kd * d[0] - ks * s[0];
    a[1] += kd * d[1] - ks * s[1];
    a[2] += kd * d[2] - ks * s[2];
}

void orbit_accelerations(const OrbitForceModel *model, double density_scale, double t, const double *y,
                         OrbitAccelerations *out)
{
    const double *r = y, *v = y + 3;
    const double mass = y[6];
    const double t_j2000 = model->epoch + t;
    double r_sun[3] = {0.0, 0.0, 0.0};
    int i;
    const int need_sun = model->enable_srp || model->enable_third_body
                         || (model->enable_drag && model->density_model == DENSITY_HARRIS_PRIESTER);
    if (need_sun)
        sun_position(t_j2000, r_sun);

    gravity_eci(model, t, r, out->a_gravity, &out->gravity_potential);

    out->altitude = orbit_geodetic_altitude(r);
    for (i = 0; i < 3; i++) {
        out->a_drag[i] = 0.0;
        out->a_srp[i] = 0.0;
        out->a_third_body[i] = 0.0;
    }
    out->density = 0.0;

    if (model->enable_drag) {
        if (model->density_model == DENSITY_HARRIS_PRIESTER) {
            const double sn = norm3(r_sun);
            const double sun_unit[3] = {r_sun[0] / sn, r_sun[1] / sn, r_sun[2] / sn};
            out->density = density_harris_priester(out->altitude, r, sun_unit, model->harris_priester_exponent);
        } else {
            out->density = density_exponential(out->altitude);
        }
        out->density *= density_scale;
        /* Atmosphere co-rotates with the Earth: v_rel = v - w x r. */
        const double v_rel[3] = {v[0] + ORBIT_ROTATION_RATE * r[1], v[1] - ORBIT_ROTATION_RATE * r[0], v[2]};
        const double k = -0.5 * out->density * model->drag_coefficient * model->drag_area / mass * norm3(v_rel);
        for (i = 0; i < 3; i++)
            out->a_drag[i] = k * v_rel[i];
    }

    if (model->enable_srp) {
        double nu = 1.0;
        if (model->shadow_model == SHADOW_CYLINDRICAL)
            nu = shadow_cylindrical(r, r_sun);
        else if (model->shadow_model == SHADOW_CONICAL)
            nu = shadow_conical(r, r_sun);
        if (nu > 0.0) {
            const double d[3] = {r[0] - r_sun[0], r[1] - r_sun[1], r[2] - r_sun[2]};
            const double dn = norm3(d);
            const double k = nu * SOLAR_PRESSURE_1AU * model->reflectivity_coefficient * model->srp_area / mass
                             * ASTRONOMICAL_UNIT * ASTRONOMICAL_UNIT / (dn * dn * dn);
            for (i = 0; i < 3; i++)
                out->a_srp[i] = k * d[i];
        }
    }

    if (model->enable_third_body) {
        double r_moon[3];
        moon_position(t_j2000, r_moon);
        third_body(GM_SUN, r, r_sun, out->a_third_body);
        third_body(GM_MOON, r, r_moon, out->a_third_body);
    }

    for (i = 0; i < 3; i++)
        out->a_natural[i] = out->a_gravity[i] + out->a_drag[i] + out->a_srp[i] + out->a_third_body[i];
}

void orbit_derivative(const OrbitForceModel *model, const OrbitControls *controls, double t, const double *y,
                      double *dydt)
{
    OrbitAccelerations acc;
    const double u_norm = norm3(controls->u);
    int i;
    orbit_accelerations(model, controls->density_scale, t, y, &acc);
    for (i = 0; i < 3; i++) {
        dydt[i] = y[3 + i];
        dydt[3 + i] = acc.a_natural[i] + controls->u[i];
    }
    /* u is an acceleration, so the thrust is m |u| and the mass flow m |u| / (isp g0). */
    dydt[6] = model->isp > 0.0 ? -y[6] * u_norm / (model->isp * ORBIT_STANDARD_GRAVITY) : 0.0;
    dydt[7] = u_norm;
}
