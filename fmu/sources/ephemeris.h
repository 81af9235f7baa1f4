/* Low-precision analytic Sun and Moon positions (Montenbruck & Gill, Sec. 3.3.2), ECI (J2000 axes). */
#ifndef EPHEMERIS_H
#define EPHEMERIS_H

#define GM_SUN 1.32712440018e20     /* m^3/s^2 */
#define GM_MOON 4.9028000661e12     /* m^3/s^2 */
#define ASTRONOMICAL_UNIT 1.495978707e11 /* m */
#define SUN_RADIUS 6.957e8          /* m */

/* Position of the Sun [m] at t_j2000 seconds since J2000.0 (about 0.1 % in distance, 0.01 deg). */
void sun_position(double t_j2000, double r_sun[3]);

/* Position of the Moon [m] at t_j2000 seconds since J2000.0 (a few arcmin, about 500 km). */
void moon_position(double t_j2000, double r_moon[3]);

#endif
