/* Atmospheric density models. */
#include <math.h>

#include "atmosphere.h"

typedef struct {
    double base_altitude; /* km */
    double base_density;  /* kg/m^3 */
    double scale_height;  /* km */
} ExponentialBand;

/* Vallado, "Fundamentals of Astrodynamics and Applications", Table 8-4. */
static const ExponentialBand EXPONENTIAL_BANDS[] = {
    {0.0, 1.225, 7.249},        {25.0, 3.899e-2, 6.349},    {30.0, 1.774e-2, 6.682},
    {40.0, 3.972e-3, 7.554},    {50.0, 1.057e-3, 8.382},    {60.0, 3.206e-4, 7.714},
    {70.0, 8.770e-5, 6.549},    {80.0, 1.905e-5, 5.799},    {90.0, 3.396e-6, 5.382},
    {100.0, 5.297e-7, 5.877},   {110.0, 9.661e-8, 7.263},   {120.0, 2.438e-8, 9.473},
    {130.0, 8.484e-9, 12.636},  {140.0, 3.845e-9, 16.149},  {150.0, 2.070e-9, 22.523},
    {180.0, 5.464e-10, 29.740}, {200.0, 2.789e-10, 37.105}, {250.0, 7.248e-11, 45.546},
    {300.0, 2.418e-11, 53.628}, {350.0, 9.518e-12, 53.298}, {400.0, 3.725e-12, 58.515},
    {450.0, 1.585e-12, 60.828}, {500.0, 6.967e-13, 63.822}, {600.0, 1.454e-13, 71.835},
    {700.0, 3.614e-14, 88.667}, {800.0, 1.170e-14, 124.64}, {900.0, 5.245e-15, 181.05},
    {1000.0, 3.019e-15, 268.00},
};
#define N_EXPONENTIAL_BANDS ((int)(sizeof EXPONENTIAL_BANDS / sizeof EXPONENTIAL_BANDS[0]))

double density_exponential(double altitude)
{
    const double h_km = altitude * 1e-3;
    int i = N_EXPONENTIAL_BANDS - 1;
    while (i > 0 && h_km < EXPONENTIAL_BANDS[i].base_altitude) {
        i--;
    }
    /* Below sea level the lowest band is extrapolated; the re-entry floor stops runs long before. */
    return EXPONENTIAL_BANDS[i].base_density
           * exp(-(h_km - EXPONENTIAL_BANDS[i].base_altitude) / EXPONENTIAL_BANDS[i].scale_height);
}

typedef struct {
    double altitude;    /* km */
    double density_min; /* g/km^3 = 1e-12 kg/m^3, antapex of the bulge */
    double density_max; /* g/km^3, apex */
} HarrisPriesterRow;

/* Montenbruck & Gill, "Satellite Orbits", Table 3.8 (mean solar activity). */
static const HarrisPriesterRow HARRIS_PRIESTER[] = {
    {100.0, 497400.0, 497400.0}, {120.0, 24900.0, 24900.0}, {130.0, 8377.0, 8710.0},
    {140.0, 3899.0, 4059.0},     {150.0, 2122.0, 2215.0},   {160.0, 1263.0, 1344.0},
    {170.0, 800.8, 875.8},       {180.0, 528.3, 601.0},     {190.0, 361.7, 429.7},
    {200.0, 255.7, 316.2},       {210.0, 183.9, 239.6},     {220.0, 134.1, 185.3},
    {230.0, 99.49, 145.5},       {240.0, 74.88, 115.7},     {250.0, 57.09, 93.08},
    {260.0, 44.03, 75.55},       {270.0, 34.30, 61.82},     {280.0, 26.97, 50.95},
    {290.0, 21.39, 42.26},       {300.0, 17.08, 35.26},     {320.0, 10.99, 25.11},
    {340.0, 7.214, 18.19},       {360.0, 4.824, 13.37},     {380.0, 3.274, 9.955},
    {400.0, 2.249, 7.492},       {420.0, 1.558, 5.684},     {440.0, 1.091, 4.355},
    {460.0, 0.7701, 3.362},      {480.0, 0.5474, 2.612},    {500.0, 0.3915, 2.042},
    {520.0, 0.2813, 1.605},      {540.0, 0.2034, 1.267},    {560.0, 0.1478, 1.005},
    {580.0, 0.1079, 0.7997},     {600.0, 0.07898, 0.6390},  {620.0, 0.05805, 0.5123},
    {640.0, 0.04279, 0.4121},    {660.0, 0.03172, 0.3325},  {680.0, 0.02357, 0.2691},
    {700.0, 0.01761, 0.2185},    {720.0, 0.01323, 0.1779},  {740.0, 0.009975, 0.1452},
    {760.0, 0.007556, 0.1190},   {780.0, 0.005758, 0.09776},{800.0, 0.004479, 0.08059},
    {840.0, 0.002732, 0.05741},  {880.0, 0.001720, 0.04210},{920.0, 0.001118, 0.03130},
    {960.0, 0.0007498, 0.02360}, {1000.0, 0.0005194, 0.01810},
};
#define N_HARRIS_PRIESTER ((int)(sizeof HARRIS_PRIESTER / sizeof HARRIS_PRIESTER[0]))
#define BULGE_LAG (30.0 * 3.14159265358979323846 / 180.0) /* apex lags the sub-solar point */

static double log_interpolate(double h, double h0, double h1, double rho0, double rho1)
{
    /* exponential between the table heights: rho0 exp((h0 - h) / H), H = (h0 - h1) / ln(rho1 / rho0) */
    const double scale_height = (h0 - h1) / log(rho1 / rho0);
    return rho0 * exp((h0 - h) / scale_height);
}

double density_harris_priester(double altitude, const double r_eci[3], const double sun_unit[3],
                               double exponent)
{
    const double h_km = altitude * 1e-3;
    int i = 0;
    while (i < N_HARRIS_PRIESTER - 2 && h_km >= HARRIS_PRIESTER[i + 1].altitude) {
        i++;
    }
    const HarrisPriesterRow *lo = &HARRIS_PRIESTER[i], *hi = &HARRIS_PRIESTER[i + 1];
    const double rho_min = log_interpolate(h_km, lo->altitude, hi->altitude, lo->density_min, hi->density_min);
    const double rho_max = log_interpolate(h_km, lo->altitude, hi->altitude, lo->density_max, hi->density_max);

    /* Bulge apex: Sun right ascension + 30 deg, Sun declination. */
    const double sun_ra = atan2(sun_unit[1], sun_unit[0]);
    const double sun_dec = asin(sun_unit[2]);
    const double apex[3] = {cos(sun_dec) * cos(sun_ra + BULGE_LAG), cos(sun_dec) * sin(sun_ra + BULGE_LAG),
                            sin(sun_dec)};
    const double r = sqrt(r_eci[0] * r_eci[0] + r_eci[1] * r_eci[1] + r_eci[2] * r_eci[2]);
    const double cos_psi = (apex[0] * r_eci[0] + apex[1] * r_eci[1] + apex[2] * r_eci[2]) / r;
    /* cos^n(psi / 2) = ((1 + cos psi) / 2)^(n / 2) */
    const double half = 0.5 * (1.0 + cos_psi);
    const double weight = pow(half > 0.0 ? half : 0.0, 0.5 * exponent);
    return (rho_min + (rho_max - rho_min) * weight) * 1e-12;
}
