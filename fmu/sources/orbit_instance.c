/* The Earth truth orbit's half of the instance: parameters -> force model, outputs, inputs and
 * integration (the hooks of fmu_instance.h). */
#include <math.h>

#include "orbit_instance.h"

int plant_init(OrbitInstance *inst)
{
    (void)inst;
    return 0;
}

void plant_release(OrbitInstance *inst)
{
    (void)inst;
}

static void read_force_model(OrbitInstance *inst)
{
    OrbitForceModel *m = &inst->model;
    const double *p = inst->reals;
    m->gravity_degree = inst->ints[OFF_GRAVITY_DEGREE];
    m->gravity_order = inst->ints[OFF_GRAVITY_ORDER];
    m->density_model = inst->ints[OFF_DENSITY_MODEL];
    m->shadow_model = inst->ints[OFF_SHADOW_MODEL];
    m->enable_drag = inst->bools[OFF_ENABLE_DRAG];
    m->enable_srp = inst->bools[OFF_ENABLE_SRP];
    m->enable_third_body = inst->bools[OFF_ENABLE_THIRD_BODY];
    m->drag_coefficient = p[OFF_DRAG_COEFFICIENT];
    m->drag_area = p[OFF_DRAG_AREA];
    m->reflectivity_coefficient = p[OFF_REFLECTIVITY_COEFFICIENT];
    m->srp_area = p[OFF_SRP_AREA];
    m->isp = p[OFF_ISP];
    m->epoch = (p[OFF_EPOCH_JD] - ORBIT_J2000_JD) * ORBIT_SECONDS_PER_DAY;
    m->harris_priester_exponent = p[OFF_HARRIS_PRIESTER_EXPONENT];
    inst->min_altitude = p[OFF_MIN_ALTITUDE];
}

const char *plant_check_parameters(const OrbitInstance *inst)
{
    const double *p = inst->reals;
    int i;
    for (i = 0; i < 3; i++) {
        if (!isfinite(p[OFF_R0 + i]) || !isfinite(p[OFF_V0 + i]))
            return "r0 and v0 must be finite";
    }
    if (p[OFF_R0] == 0.0 && p[OFF_R0 + 1] == 0.0 && p[OFF_R0 + 2] == 0.0)
        return "r0 must not be the origin";
    if (!(p[OFF_MASS0] > 0.0) || !isfinite(p[OFF_MASS0]))
        return "mass0 must be positive and finite";
    if (!(p[OFF_RTOL] > 0.0 && p[OFF_RTOL] < 1.0))
        return "rtol must be in (0, 1)";
    if (!(p[OFF_ATOL] > 0.0) || !isfinite(p[OFF_ATOL]))
        return "atol must be positive and finite";
    if (!isfinite(p[OFF_MIN_ALTITUDE]))
        return "min_altitude must be finite";
    return orbit_check_force_model(&inst->model);
}

void plant_write_outputs(OrbitInstance *inst)
{
    OrbitAccelerations acc;
    double *o = inst->reals;
    int i;
    orbit_accelerations(&inst->model, inst->controls.density_scale, inst->time, inst->state, &acc);
    for (i = 0; i < 3; i++) {
        o[OFF_R + i] = inst->state[i];
        o[OFF_V + i] = inst->state[3 + i];
        o[OFF_A_NATURAL + i] = acc.a_natural[i];
        o[OFF_A_GRAVITY + i] = acc.a_gravity[i];
        o[OFF_A_DRAG + i] = acc.a_drag[i];
        o[OFF_A_SRP + i] = acc.a_srp[i];
        o[OFF_A_THIRD_BODY + i] = acc.a_third_body[i];
    }
    o[OFF_TIME] = inst->time;
    o[OFF_ALTITUDE] = acc.altitude;
    o[OFF_DENSITY] = acc.density;
    o[OFF_MASS] = inst->state[6];
    o[OFF_DELTA_V] = inst->state[7];
    o[OFF_GRAVITY_POTENTIAL] = acc.gravity_potential;
}

static void read_controls(OrbitInstance *inst)
{
    int i;
    for (i = 0; i < 3; i++)
        inst->controls.u[i] = inst->reals[OFF_U + i];
    inst->controls.density_scale = inst->reals[OFF_DENSITY_SCALE];
}

void plant_apply_parameters(OrbitInstance *inst)
{
    int i;
    read_force_model(inst);
    read_controls(inst);
    for (i = 0; i < 3; i++) {
        inst->state[i] = inst->reals[OFF_R0 + i];
        inst->state[3 + i] = inst->reals[OFF_V0 + i];
    }
    inst->state[6] = inst->reals[OFF_MASS0];
    inst->state[7] = 0.0;
}

OrbitStatus plant_check_initial_state(OrbitInstance *inst)
{
    if (inst->reals[OFF_ALTITUDE] < inst->min_altitude)
        return orbit_fail(inst, ORBIT_ERROR, "initial altitude %.3f km is below min_altitude %.3f km",
                          inst->reals[OFF_ALTITUDE] * 1e-3, inst->min_altitude * 1e-3);
    return ORBIT_OK;
}

OrbitStatus plant_read_inputs(OrbitInstance *inst)
{
    read_controls(inst);
    if (!isfinite(inst->controls.density_scale) || inst->controls.density_scale < 0.0)
        return orbit_fail(inst, ORBIT_ERROR, "t = %.3f s: input density_scale must be finite and >= 0 (got %g)",
                          inst->time, inst->controls.density_scale);
    return ORBIT_OK;
}

static void derivative_callback(void *context, double t, const double *y, double *dydt)
{
    const OrbitInstance *inst = (const OrbitInstance *)context;
    orbit_derivative(&inst->model, &inst->controls, t, y, dydt);
}

static int below_floor(void *context, double t, const double *y)
{
    const OrbitInstance *inst = (const OrbitInstance *)context;
    (void)t;
    return orbit_geodetic_altitude(y) < inst->min_altitude;
}

OrbitStatus plant_integrate(OrbitInstance *inst, double t_end)
{
    double t = inst->time;
    const Dop853Status status = dop853_integrate(&inst->integrator, derivative_callback, below_floor, inst,
                                                 ORBIT_STATE_SIZE, &t, inst->state, t_end);
    inst->time = status == DOP853_OK ? t_end : t;
    plant_write_outputs(inst);
    if (status == DOP853_STOPPED)
        return orbit_fail(inst, ORBIT_ERROR,
                          "re-entry: geodetic altitude %.3f km fell below min_altitude %.3f km at t = %.3f s",
                          inst->reals[OFF_ALTITUDE] * 1e-3, inst->min_altitude * 1e-3, t);
    if (status != DOP853_OK)
        return orbit_fail(inst, ORBIT_ERROR, "integration failed at t = %.3f s (altitude %.3f km): %s", t,
                          inst->reals[OFF_ALTITUDE] * 1e-3, orbit_integrator_problem(status));
    return ORBIT_OK;
}
