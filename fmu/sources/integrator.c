/* DOP853 with the step-size control of Hairer, Norsett & Wanner, "Solving ODEs I", Sec. II.10. */
#include <float.h>
#include <math.h>

#include "dop853_coefficients.h"
#include "integrator.h"

#define SAFETY 0.9
#define MIN_FACTOR 0.2
#define MAX_FACTOR 10.0
#define ERROR_EXPONENT (-1.0 / 8.0) /* error estimator order 7 */

void dop853_reset(Dop853 *solver, double rtol, double atol)
{
    solver->rtol = rtol;
    solver->atol = atol;
    solver->max_steps = 100000;
    solver->step_guess = 0.0;
    solver->accepted_steps = 0;
    solver->rejected_steps = 0;
    solver->evaluations = 0;
}

static double rms_scaled(int n, const double *a, const double *scale)
{
    double sum = 0.0;
    int i;
    for (i = 0; i < n; i++) {
        const double e = a[i] / scale[i];
        sum += e * e;
    }
    return sqrt(sum / n);
}

/* Hairer's starting step (as SciPy's select_initial_step). */
static double initial_step(const Dop853 *s, OdeFunction f, void *ctx, int n, double t, const double *y,
                           const double *f0, double interval)
{
    double scale[DOP853_MAX_DIMENSION], y1[DOP853_MAX_DIMENSION], f1[DOP853_MAX_DIMENSION],
        df[DOP853_MAX_DIMENSION];
    int i;
    for (i = 0; i < n; i++)
        scale[i] = s->atol + fabs(y[i]) * s->rtol;
    const double d0 = rms_scaled(n, y, scale), d1 = rms_scaled(n, f0, scale);
    double h0 = (d0 < 1e-5 || d1 < 1e-5) ? 1e-6 : 0.01 * d0 / d1;
    if (h0 > interval)
        h0 = interval;
    for (i = 0; i < n; i++)
        y1[i] = y[i] + h0 * f0[i];
    f(ctx, t + h0, y1, f1);
    for (i = 0; i < n; i++)
        df[i] = f1[i] - f0[i];
    const double d2 = rms_scaled(n, df, scale) / h0;
    const double dmax = d1 > d2 ? d1 : d2;
    const double h1 = dmax <= 1e-15 ? fmax(1e-6, h0 * 1e-3) : pow(0.01 / dmax, 1.0 / 8.0);
    return fmin(fmin(100.0 * h0, h1), interval);
}

/* One DOP853 step of size h; returns the scaled error norm (<= 1 means acceptable). */
static double try_step(const Dop853 *s, OdeFunction f, void *ctx, int n, double t, const double *y,
                       const double *f0, double h, double *y_new, double *f_new)
{
    double K[DOP853_STAGES + 1][DOP853_MAX_DIMENSION];
    double stage[DOP853_MAX_DIMENSION];
    int i, j, k;
    for (i = 0; i < n; i++)
        K[0][i] = f0[i];
    for (j = 1; j < DOP853_STAGES; j++) {
        for (i = 0; i < n; i++) {
            double sum = 0.0;
            for (k = 0; k < j; k++)
                sum += DOP853_A[j][k] * K[k][i];
            stage[i] = y[i] + h * sum;
        }
        f(ctx, t + DOP853_C[j] * h, stage, K[j]);
    }
    for (i = 0; i < n; i++) {
        double sum = 0.0;
        for (k = 0; k < DOP853_STAGES; k++)
            sum += DOP853_B[k] * K[k][i];
        y_new[i] = y[i] + h * sum;
    }
    f(ctx, t + h, y_new, f_new);
    for (i = 0; i < n; i++)
        K[DOP853_STAGES][i] = f_new[i];

    /* Combined 5th/3rd-order estimate: |h| e5^2 / sqrt((e5^2 + 0.01 e3^2) n). */
    double e5 = 0.0, e3 = 0.0;
    for (i = 0; i < n; i++) {
        const double scale = s->atol + fmax(fabs(y[i]), fabs(y_new[i])) * s->rtol;
        double err5 = 0.0, err3 = 0.0;
        for (k = 0; k <= DOP853_STAGES; k++) {
            err5 += DOP853_E5[k] * K[k][i];
            err3 += DOP853_E3[k] * K[k][i];
        }
        err5 /= scale;
        err3 /= scale;
        e5 += err5 * err5;
        e3 += err3 * err3;
    }
    if (e5 == 0.0 && e3 == 0.0)
        return 0.0;
    return fabs(h) * e5 / sqrt((e5 + 0.01 * e3) * n);
}

Dop853Status dop853_integrate(Dop853 *s, OdeFunction f, StepCheck check, void *ctx, int n, double *t,
                              double *y, double t_end)
{
    double f0[DOP853_MAX_DIMENSION], y_new[DOP853_MAX_DIMENSION], f_new[DOP853_MAX_DIMENSION];
    long steps = 0;
    int i;

    f(ctx, *t, y, f0); /* inputs may have changed since the last call: no FSAL across calls */
    s->evaluations++;
    if (!(s->step_guess > 0.0))
        s->step_guess = initial_step(s, f, ctx, n, *t, y, f0, t_end - *t);

    while (*t < t_end) {
        const double remaining = t_end - *t;
        /* Clip to the communication point; also absorb a sliver so no tiny last step remains. */
        const int clipped = s->step_guess >= remaining * (1.0 - 1e-12);
        double h = clipped ? remaining : s->step_guess;
        int rejected = 0;
        for (;;) {
            if (h < 1e2 * DBL_EPSILON * fmax(fabs(*t), 1.0))
                return DOP853_STEP_TOO_SMALL;
            if (++steps > s->max_steps)
                return DOP853_TOO_MANY_STEPS;
            const double err = try_step(s, f, ctx, n, *t, y, f0, h, y_new, f_new);
            s->evaluations += DOP853_STAGES;
            if (!isfinite(err)) {
                /* NaN/Inf in a stage: shrink hard; a state that stays non-finite ends the run. */
                s->rejected_steps++;
                rejected = 1;
                h *= MIN_FACTOR;
                if (h < 1e-6)
                    return DOP853_NOT_FINITE;
                continue;
            }
            if (err <= 1.0) {
                double factor = err == 0.0 ? MAX_FACTOR : fmin(MAX_FACTOR, SAFETY * pow(err, ERROR_EXPONENT));
                if (rejected && factor > 1.0)
                    factor = 1.0;
                const double proposal = h * factor;
                /* A clipped step says little about the natural step size: keep the larger guess. */
                s->step_guess = (clipped && !rejected) ? fmax(s->step_guess, proposal) : proposal;
                break;
            }
            s->rejected_steps++;
            rejected = 1;
            h *= fmax(MIN_FACTOR, SAFETY * pow(err, ERROR_EXPONENT));
        }
        s->accepted_steps++;
        *t = (clipped && h == remaining) ? t_end : *t + h;
        for (i = 0; i < n; i++) {
            y[i] = y_new[i];
            f0[i] = f_new[i];
        }
        if (check && check(ctx, *t, y))
            return DOP853_STOPPED;
    }
    return DOP853_OK;
}
