/* Low-precision Sun and Moon ephemerides, after Montenbruck & Gill, "Satellite Orbits", Sec. 3.3.2.
 * Mean ecliptic and equinox of J2000; the time scale difference TT - UTC (about a minute) is ignored. */
#include <math.h>

#include "ephemeris.h"

#define PI 3.14159265358979323846
#define DEG (PI / 180.0)
#define ARCSEC (DEG / 3600.0)
#define OBLIQUITY_J2000 (23.43929111 * DEG)
#define SECONDS_PER_CENTURY (36525.0 * 86400.0)

static void ecliptic_to_equatorial(double lon, double lat, double distance, double r[3])
{
    const double ce = cos(OBLIQUITY_J2000), se = sin(OBLIQUITY_J2000);
    const double x = distance * cos(lon) * cos(lat);
    const double y = distance * sin(lon) * cos(lat);
    const double z = distance * sin(lat);
    r[0] = x;
    r[1] = ce * y - se * z;
    r[2] = se * y + ce * z;
}

void sun_position(double t_j2000, double r_sun[3])
{
    const double T = t_j2000 / SECONDS_PER_CENTURY;
    const double M = (357.5256 + 35999.049 * T) * DEG; /* mean anomaly */
    /* Longitude of perihelion 282.9400 deg at J2000, advancing 0.3225 deg per century against the fixed J2000
     * equinox (Simon et al. 1994: 1.7195 deg/cy of date, less 1.3970 of general precession). Held fixed, the
     * error grew 0.19 arcmin a year (4.9 arcmin by 2025); with it, < 0.6 arcmin over 1990-2089 (test). */
    const double lon = (282.9400 + 0.3225 * T) * DEG + M + 6892.0 * ARCSEC * sin(M) + 72.0 * ARCSEC * sin(2.0 * M);
    const double distance = (149.619 - 2.499 * cos(M) - 0.021 * cos(2.0 * M)) * 1e9;
    ecliptic_to_equatorial(lon, 0.0, distance, r_sun);
}

void moon_position(double t_j2000, double r_moon[3])
{
    const double T = t_j2000 / SECONDS_PER_CENTURY;
    /* Mean arguments; the -1.3972 T term refers the longitude to the J2000 equinox. */
    const double L0 = (218.31617 + 481267.88088 * T - 1.3972 * T) * DEG;
    const double l = (134.96292 + 477198.86753 * T) * DEG;  /* Moon mean anomaly */
    const double lp = (357.52543 + 35999.04944 * T) * DEG;  /* Sun mean anomaly */
    const double F = (93.27283 + 483202.01873 * T) * DEG;   /* argument of latitude */
    const double D = (297.85027 + 445267.11135 * T) * DEG;  /* elongation */

    const double dlon = 22640.0 * sin(l) + 769.0 * sin(2 * l) - 4586.0 * sin(l - 2 * D) + 2370.0 * sin(2 * D)
                        - 668.0 * sin(lp) - 412.0 * sin(2 * F) - 212.0 * sin(2 * l - 2 * D)
                        - 206.0 * sin(l + lp - 2 * D) + 192.0 * sin(l + 2 * D) - 165.0 * sin(lp - 2 * D)
                        + 148.0 * sin(l - lp) - 125.0 * sin(D) - 110.0 * sin(l + lp) - 55.0 * sin(2 * F - 2 * D);
    const double lon = L0 + dlon * ARCSEC;
    const double lat = (18520.0 * sin(F + lon - L0 + (412.0 * sin(2 * F) + 541.0 * sin(lp)) * ARCSEC)
                        - 526.0 * sin(F - 2 * D) + 44.0 * sin(l + F - 2 * D) - 31.0 * sin(-l + F - 2 * D)
                        - 25.0 * sin(-2 * l + F) - 23.0 * sin(lp + F - 2 * D) + 21.0 * sin(-l + F)
                        + 11.0 * sin(-lp + F - 2 * D)) * ARCSEC;
    const double distance = (385000.0 - 20905.0 * cos(l) - 3699.0 * cos(2 * D - l) - 2956.0 * cos(2 * D)
                             - 570.0 * cos(2 * l) + 246.0 * cos(2 * l - 2 * D) - 205.0 * cos(lp - 2 * D)
                             - 171.0 * cos(l + 2 * D) - 152.0 * cos(l + lp - 2 * D)) * 1e3;
    ecliptic_to_equatorial(lon, lat, distance, r_moon);
}
