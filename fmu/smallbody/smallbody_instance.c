/* FMI-independent instance logic of the small-body truth orbit (see smallbody_instance.h). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "smallbody_instance.h"
#include "smallbody_mesh.h"

#define SB_DEG (3.14159265358979323846 / 180.0)

static const char *MODE_NAMES[] = {"instantiated", "initialization", "step", "terminated", "error"};

OrbitStatus orbit_fail(OrbitInstance *inst, OrbitStatus status, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    vsnprintf(inst->message, sizeof inst->message, format, args);
    va_end(args);
    if (status >= ORBIT_ERROR)
        inst->mode = ORBIT_MODE_ERROR;
    if (inst->log)
        inst->log(inst->wrapper_data, status, "logStatusError", inst->message);
    return status;
}

static void load_start_values(OrbitInstance *inst)
{
    memcpy(inst->reals, ORBIT_FLOAT64_START, sizeof inst->reals);
    memcpy(inst->ints, ORBIT_INT32_START, sizeof inst->ints);
    memcpy(inst->bools, ORBIT_BOOLEAN_START, sizeof inst->bools);
}

OrbitInstance *orbit_instance_new(const char *name, OrbitLogFunction log, void *wrapper_data)
{
    int error = 0;
    OrbitInstance *inst = (OrbitInstance *)calloc(1, sizeof(OrbitInstance));
    if (!inst)
        return NULL;
    snprintf(inst->instance_name, sizeof inst->instance_name, "%s", name ? name : ORBIT_MODEL_IDENTIFIER);
    inst->log = log;
    inst->wrapper_data = wrapper_data;
    /* Each instance owns its polyhedron: the gravity sums use per-vertex scratch space. */
    inst->model.body = polyhedron_new(SMALLBODY_N_VERTICES, SMALLBODY_VERTICES, SMALLBODY_N_FACES, SMALLBODY_FACES,
                                      SMALLBODY_G_RHO, &error);
    if (!inst->model.body) {
        orbit_fail(inst, ORBIT_FATAL, "the embedded mesh is unusable: %s", polyhedron_error_text(error));
        free(inst);
        return NULL;
    }
    orbit_instance_reset(inst);
    return inst;
}

void orbit_instance_free(OrbitInstance *inst)
{
    if (!inst)
        return;
    polyhedron_free(inst->model.body);
    free(inst);
}

void orbit_instance_reset(OrbitInstance *inst)
{
    load_start_values(inst);
    inst->mode = ORBIT_MODE_INSTANTIATED;
    inst->time = 0.0;
    inst->message[0] = '\0';
    memset(inst->state, 0, sizeof inst->state);
    dop853_reset(&inst->integrator, 1e-10, 1e-6);
}

int orbit_variable_size(unsigned int id)
{
    return id < ORBIT_N_VARIABLES ? ORBIT_VARIABLES[id].size : 0;
}

/* --- parameters -> core structures ---------------------------------------------------------------- */

static void read_model(OrbitInstance *inst)
{
    SmallBodyModel *m = &inst->model;
    const double *p = inst->reals;
    m->gravity_model = inst->ints[OFF_GRAVITY_MODEL];
    m->shadow_model = inst->ints[OFF_SHADOW_MODEL];
    m->enable_srp = inst->bools[OFF_ENABLE_SRP];
    m->enable_tide = inst->bools[OFF_ENABLE_THIRD_BODY];
    m->reflectivity_coefficient = p[OFF_REFLECTIVITY_COEFFICIENT];
    m->srp_area = p[OFF_SRP_AREA];
    m->isp = p[OFF_ISP];
    m->epoch = (p[OFF_EPOCH_JD] - SMALLBODY_J2000_JD) * SMALLBODY_SECONDS_PER_DAY;
    m->rotation_angle0 = p[OFF_ROTATION_ANGLE0];
    m->helio_eccentricity = p[OFF_HELIOCENTRIC_ECCENTRICITY];
    m->helio_mean_anomaly_j2000 = p[OFF_HELIOCENTRIC_MEAN_ANOMALY] * SB_DEG;
}

static const char *check_parameters(const OrbitInstance *inst)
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
    return smallbody_check_model(&inst->model);
}

static void write_outputs(OrbitInstance *inst)
{
    SmallBodyAccelerations acc;
    double *o = inst->reals;
    double r_bf[3], v_bf[3];
    int i;
    smallbody_accelerations(&inst->model, inst->time, inst->state, &acc);
    smallbody_to_body_fixed(&inst->model, inst->time, inst->state, inst->state + 3, r_bf, v_bf);
    for (i = 0; i < 3; i++) {
        o[OFF_R + i] = inst->state[i];
        o[OFF_V + i] = inst->state[3 + i];
        o[OFF_A_NATURAL + i] = acc.a_natural[i];
        o[OFF_A_GRAVITY + i] = acc.a_gravity[i];
        o[OFF_A_DRAG + i] = 0.0;
        o[OFF_A_SRP + i] = acc.a_srp[i];
        o[OFF_A_THIRD_BODY + i] = acc.a_tide[i];
        o[OFF_R_BF + i] = r_bf[i];
        o[OFF_V_BF + i] = v_bf[i];
        o[OFF_A_GRAVITY_BF + i] = acc.a_gravity_bf[i];
        o[OFF_SUN_DIRECTION + i] = acc.sun_direction[i];
    }
    o[OFF_TIME] = inst->time;
    /* altitude: distance to the mesh surface, negative inside */
    const double distance = polyhedron_surface_distance(inst->model.body, r_bf);
    o[OFF_ALTITUDE] = polyhedron_contains(inst->model.body, r_bf) ? -distance : distance;
    o[OFF_DENSITY] = 0.0;
    o[OFF_MASS] = inst->state[6];
    o[OFF_DELTA_V] = inst->state[7];
    o[OFF_GRAVITY_POTENTIAL] = acc.gravity_potential;
    o[OFF_ROTATION_ANGLE] = acc.rotation_angle;
    o[OFF_SUN_DISTANCE] = acc.sun_distance;
    o[OFF_SUNLIT] = acc.shadow;
}

static void read_controls(OrbitInstance *inst)
{
    int i;
    for (i = 0; i < 3; i++)
        inst->controls.u[i] = inst->reals[OFF_U + i];
}

static void apply_parameters(OrbitInstance *inst)
{
    int i;
    read_model(inst);
    read_controls(inst);
    for (i = 0; i < 3; i++) {
        inst->state[i] = inst->reals[OFF_R0 + i];
        inst->state[3 + i] = inst->reals[OFF_V0 + i];
    }
    inst->state[6] = inst->reals[OFF_MASS0];
    inst->state[7] = 0.0;
}

/* --- mode transitions ----------------------------------------------------------------------------- */

OrbitStatus orbit_enter_initialization(OrbitInstance *inst, double start_time)
{
    if (inst->mode != ORBIT_MODE_INSTANTIATED)
        return orbit_fail(inst, ORBIT_ERROR, "enterInitializationMode called in %s mode", MODE_NAMES[inst->mode]);
    if (!isfinite(start_time))
        return orbit_fail(inst, ORBIT_ERROR, "start time must be finite");
    inst->time = start_time;
    inst->mode = ORBIT_MODE_INITIALIZATION;
    return ORBIT_OK;
}

static int inside_body(OrbitInstance *inst, double t, const double *y)
{
    double r_bf[3];
    smallbody_to_body_fixed(&inst->model, t, y, 0, r_bf, 0);
    return polyhedron_contains(inst->model.body, r_bf);
}

OrbitStatus orbit_exit_initialization(OrbitInstance *inst)
{
    if (inst->mode != ORBIT_MODE_INITIALIZATION)
        return orbit_fail(inst, ORBIT_ERROR, "exitInitializationMode called in %s mode", MODE_NAMES[inst->mode]);
    apply_parameters(inst);
    const char *problem = check_parameters(inst);
    if (problem)
        return orbit_fail(inst, ORBIT_ERROR, "invalid parameter: %s", problem);
    dop853_reset(&inst->integrator, inst->reals[OFF_RTOL], inst->reals[OFF_ATOL]);
    write_outputs(inst);
    if (inside_body(inst, inst->time, inst->state))
        return orbit_fail(inst, ORBIT_ERROR,
                          "the initial position r0 is inside the body (%.3f km below the surface of the mesh)",
                          -inst->reals[OFF_ALTITUDE] * 1e-3);
    inst->mode = ORBIT_MODE_STEP;
    return ORBIT_OK;
}

OrbitStatus orbit_terminate(OrbitInstance *inst)
{
    inst->mode = ORBIT_MODE_TERMINATED;
    return ORBIT_OK;
}

/* --- stepping ------------------------------------------------------------------------------------- */

static void derivative_callback(void *context, double t, const double *y, double *dydt)
{
    OrbitInstance *inst = (OrbitInstance *)context;
    smallbody_derivative(&inst->model, &inst->controls, t, y, dydt);
}

static int inside_check(void *context, double t, const double *y)
{
    return inside_body((OrbitInstance *)context, t, y);
}

static const char *integrator_problem(Dop853Status status)
{
    switch (status) {
    case DOP853_STEP_TOO_SMALL:
        return "step size underflow";
    case DOP853_TOO_MANY_STEPS:
        return "too many internal steps";
    case DOP853_NOT_FINITE:
        return "state or derivative became non-finite";
    default:
        return "unknown failure";
    }
}

OrbitStatus orbit_do_step(OrbitInstance *inst, double current_time, double step_size)
{
    int i;
    if (inst->mode != ORBIT_MODE_STEP)
        return orbit_fail(inst, ORBIT_ERROR, "doStep called in %s mode%s%s", MODE_NAMES[inst->mode],
                          inst->mode == ORBIT_MODE_ERROR ? "; previous error: " : "",
                          inst->mode == ORBIT_MODE_ERROR ? inst->message : "");
    if (!(step_size > 0.0) || !isfinite(step_size))
        return orbit_fail(inst, ORBIT_ERROR, "t = %.3f s: communication step size %g must be positive", inst->time,
                          step_size);
    if (fabs(current_time - inst->time) > 1e-9 * fmax(1.0, fabs(inst->time)))
        return orbit_fail(inst, ORBIT_ERROR, "t = %.3f s: currentCommunicationPoint %.9g differs from FMU time",
                          inst->time, current_time);
    read_controls(inst);
    for (i = 0; i < 3; i++) {
        if (!isfinite(inst->controls.u[i]))
            return orbit_fail(inst, ORBIT_ERROR, "t = %.3f s: input u[%d] is not finite (%g)", inst->time, i + 1,
                              inst->controls.u[i]);
    }

    const double t_end = current_time + step_size;
    double t = inst->time;
    const Dop853Status status = dop853_integrate(&inst->integrator, derivative_callback, inside_check, inst,
                                                 SMALLBODY_STATE_SIZE, &t, inst->state, t_end);
    inst->time = status == DOP853_OK ? t_end : t;
    write_outputs(inst);
    if (status == DOP853_STOPPED)
        return orbit_fail(inst, ORBIT_ERROR,
                          "impact: the spacecraft is inside the body (%.3f km below the mesh surface, "
                          "r_bf = [%.3f, %.3f, %.3f] km) at t = %.3f s",
                          -inst->reals[OFF_ALTITUDE] * 1e-3, inst->reals[OFF_R_BF] * 1e-3,
                          inst->reals[OFF_R_BF + 1] * 1e-3, inst->reals[OFF_R_BF + 2] * 1e-3, t);
    if (status != DOP853_OK)
        return orbit_fail(inst, ORBIT_ERROR, "integration failed at t = %.3f s (altitude %.3f km): %s", t,
                          inst->reals[OFF_ALTITUDE] * 1e-3, integrator_problem(status));
    return ORBIT_OK;
}

/* --- value access --------------------------------------------------------------------------------- */

static OrbitStatus check_access(OrbitInstance *inst, unsigned int id, int element, OrbitVariableType type,
                                int writing)
{
    if (id >= ORBIT_N_VARIABLES || element < 0 || element >= ORBIT_VARIABLES[id].size)
        return orbit_fail(inst, ORBIT_ERROR, "unknown value reference %u (element %d)", id, element);
    const OrbitVariable *var = &ORBIT_VARIABLES[id];
    if (var->type != type)
        return orbit_fail(inst, ORBIT_ERROR, "value reference %u has another type", id);
    if (!writing)
        return ORBIT_OK;
    if (var->access == ORBIT_READ_ONLY)
        return orbit_fail(inst, ORBIT_ERROR, "value reference %u is not settable", id);
    if (var->access == ORBIT_PARAMETER && inst->mode != ORBIT_MODE_INSTANTIATED
        && inst->mode != ORBIT_MODE_INITIALIZATION)
        return orbit_fail(inst, ORBIT_ERROR, "parameter %u can only be set before exitInitializationMode", id);
    if (inst->mode == ORBIT_MODE_ERROR || inst->mode == ORBIT_MODE_TERMINATED)
        return orbit_fail(inst, ORBIT_ERROR, "cannot set values in %s mode", MODE_NAMES[inst->mode]);
    return ORBIT_OK;
}

OrbitStatus orbit_get_real(OrbitInstance *inst, unsigned int id, int element, double *value)
{
    const OrbitStatus status = check_access(inst, id, element, ORBIT_FLOAT64, 0);
    if (status != ORBIT_OK)
        return status;
    if ((inst->mode == ORBIT_MODE_INITIALIZATION || inst->mode == ORBIT_MODE_INSTANTIATED)
        && ORBIT_VARIABLES[id].access == ORBIT_READ_ONLY) {
        /* Outputs are valid in initialization mode: evaluate them from the current parameters. */
        apply_parameters(inst);
        if (!check_parameters(inst))
            write_outputs(inst);
    }
    *value = inst->reals[ORBIT_VARIABLES[id].offset + element];
    return ORBIT_OK;
}

OrbitStatus orbit_set_real(OrbitInstance *inst, unsigned int id, int element, double value)
{
    const OrbitStatus status = check_access(inst, id, element, ORBIT_FLOAT64, 1);
    if (status != ORBIT_OK)
        return status;
    inst->reals[ORBIT_VARIABLES[id].offset + element] = value;
    return ORBIT_OK;
}

OrbitStatus orbit_get_int(OrbitInstance *inst, unsigned int id, int element, OrbitVariableType type, int *value)
{
    const OrbitStatus status = check_access(inst, id, element, type, 0);
    if (status != ORBIT_OK)
        return status;
    const int offset = ORBIT_VARIABLES[id].offset + element;
    *value = type == ORBIT_INT32 ? inst->ints[offset] : inst->bools[offset];
    return ORBIT_OK;
}

OrbitStatus orbit_set_int(OrbitInstance *inst, unsigned int id, int element, OrbitVariableType type, int value)
{
    const OrbitStatus status = check_access(inst, id, element, type, 1);
    if (status != ORBIT_OK)
        return status;
    const int offset = ORBIT_VARIABLES[id].offset + element;
    if (type == ORBIT_INT32)
        inst->ints[offset] = value;
    else
        inst->bools[offset] = value != 0;
    return ORBIT_OK;
}
