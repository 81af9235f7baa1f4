/* Atmospheric density models (SI units). */
#ifndef ATMOSPHERE_H
#define ATMOSPHERE_H

/* Piecewise exponential model of Vallado, Table 8-4 (0 ... 1000 km, extrapolated above). */
double density_exponential(double altitude);

/* Harris-Priester model (Montenbruck & Gill, Table 3.8, mean solar activity) with the diurnal bulge.
 * r_eci: position [m], sun_unit: unit vector to the Sun, exponent n of cos^n(psi/2).
 * Outside 100 ... 1000 km the nearest band is extrapolated with its scale heights. */
double density_harris_priester(double altitude, const double r_eci[3], const double sun_unit[3],
                               double exponent);

#endif
