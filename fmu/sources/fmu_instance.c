/* The plant-independent half of a truth FMU's instance (see fmu_instance.h). */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "orbit_instance.h"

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

const char *orbit_integrator_problem(Dop853Status status)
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

static void load_start_values(OrbitInstance *inst)
{
    memcpy(inst->reals, ORBIT_FLOAT64_START, sizeof inst->reals);
    memcpy(inst->ints, ORBIT_INT32_START, sizeof inst->ints);
    memcpy(inst->bools, ORBIT_BOOLEAN_START, sizeof inst->bools);
}

OrbitInstance *orbit_instance_new(const char *name, OrbitLogFunction log, void *wrapper_data)
{
    OrbitInstance *inst = (OrbitInstance *)calloc(1, sizeof(OrbitInstance));
    if (!inst)
        return NULL;
    snprintf(inst->instance_name, sizeof inst->instance_name, "%s", name ? name : ORBIT_MODEL_IDENTIFIER);
    inst->log = log;
    inst->wrapper_data = wrapper_data;
    if (plant_init(inst) != 0) {
        plant_release(inst);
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
    plant_release(inst);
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

OrbitStatus orbit_exit_initialization(OrbitInstance *inst)
{
    if (inst->mode != ORBIT_MODE_INITIALIZATION)
        return orbit_fail(inst, ORBIT_ERROR, "exitInitializationMode called in %s mode", MODE_NAMES[inst->mode]);
    plant_apply_parameters(inst);
    const char *problem = plant_check_parameters(inst);
    if (problem)
        return orbit_fail(inst, ORBIT_ERROR, "invalid parameter: %s", problem);
    dop853_reset(&inst->integrator, inst->reals[OFF_RTOL], inst->reals[OFF_ATOL]);
    plant_write_outputs(inst);
    const OrbitStatus status = plant_check_initial_state(inst);
    if (status != ORBIT_OK)
        return status;
    inst->mode = ORBIT_MODE_STEP;
    return ORBIT_OK;
}

OrbitStatus orbit_terminate(OrbitInstance *inst)
{
    inst->mode = ORBIT_MODE_TERMINATED;
    return ORBIT_OK;
}

/* --- stepping ------------------------------------------------------------------------------------- */

OrbitStatus orbit_do_step(OrbitInstance *inst, double current_time, double step_size)
{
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
    int i;
    for (i = 0; i < 3; i++) { /* the thrust input u, which every plant has */
        if (!isfinite(inst->reals[OFF_U + i]))
            return orbit_fail(inst, ORBIT_ERROR, "t = %.3f s: input u[%d] is not finite (%g)", inst->time, i + 1,
                              inst->reals[OFF_U + i]);
    }
    const OrbitStatus status = plant_read_inputs(inst);
    if (status != ORBIT_OK)
        return status;
    return plant_integrate(inst, current_time + step_size);
}

/* --- value access --------------------------------------------------------------------------------- */

static OrbitStatus check_access(OrbitInstance *inst, unsigned int id, int element, int type, int writing)
{
    if (id >= ORBIT_N_VARIABLES || element < 0 || element >= ORBIT_VARIABLES[id].size)
        return orbit_fail(inst, ORBIT_ERROR, "unknown value reference %u (element %d)", id, element);
    const OrbitVariable *var = &ORBIT_VARIABLES[id];
    if ((int)var->type != type)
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
        plant_apply_parameters(inst);
        if (!plant_check_parameters(inst))
            plant_write_outputs(inst);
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

OrbitStatus orbit_get_int(OrbitInstance *inst, unsigned int id, int element, int type, int *value)
{
    const OrbitStatus status = check_access(inst, id, element, type, 0);
    if (status != ORBIT_OK)
        return status;
    const int offset = ORBIT_VARIABLES[id].offset + element;
    *value = type == ORBIT_INT32 ? inst->ints[offset] : inst->bools[offset];
    return ORBIT_OK;
}

OrbitStatus orbit_set_int(OrbitInstance *inst, unsigned int id, int element, int type, int value)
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
