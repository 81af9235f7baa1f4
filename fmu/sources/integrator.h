/* Adaptive Dormand-Prince 8(5,3) integrator (Hairer's DOP853 step and error control, as in SciPy). */
#ifndef INTEGRATOR_H
#define INTEGRATOR_H

#define DOP853_MAX_DIMENSION 8

typedef void (*OdeFunction)(void *context, double t, const double *y, double *dydt);
/* Called after each accepted step; a non-zero return stops the integration (DOP853_STOPPED). */
typedef int (*StepCheck)(void *context, double t, const double *y);

typedef enum {
    DOP853_OK = 0,
    DOP853_STEP_TOO_SMALL,
    DOP853_TOO_MANY_STEPS,
    DOP853_NOT_FINITE,
    DOP853_STOPPED
} Dop853Status;

typedef struct {
    double rtol;
    double atol;
    long max_steps;      /* per call */
    double step_guess;   /* carried between calls; 0 = choose automatically */
    long accepted_steps; /* counters since the last reset */
    long rejected_steps;
    long evaluations;
} Dop853;

void dop853_reset(Dop853 *solver, double rtol, double atol);

/* Integrates y from *t to t_end (> *t). Internal steps never cross t_end: the last one is clipped,
 * and the unclipped step-size guess is kept for the next call. On failure *t, y hold the last
 * accepted state. */
Dop853Status dop853_integrate(Dop853 *solver, OdeFunction f, StepCheck check, void *context, int n, double *t,
                              double *y, double t_end);

#endif
