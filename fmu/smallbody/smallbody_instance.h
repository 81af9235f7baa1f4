/* FMI-independent instance of the small-body truth orbit: value store, modes, stepping, errors.
 *
 * It implements the instance interface of fmu/sources/orbit_instance.h (the same type and function
 * names), so the shared FMI wrappers fmu/sources/fmi3_wrapper.c and fmi2_wrapper.c drive it unchanged:
 * they include "orbit_instance.h", which the build writes as a one-line include of this file.
 */
#ifndef SMALLBODY_INSTANCE_H
#define SMALLBODY_INSTANCE_H

#include <stddef.h>

#include "integrator.h"
#include "smallbody_core.h"
#include "smallbody_variables.h"

/* Same numbering as fmi2Status and fmi3Status. */
typedef enum { ORBIT_OK = 0, ORBIT_WARNING = 1, ORBIT_DISCARD = 2, ORBIT_ERROR = 3, ORBIT_FATAL = 4 } OrbitStatus;

typedef enum {
    ORBIT_MODE_INSTANTIATED,
    ORBIT_MODE_INITIALIZATION,
    ORBIT_MODE_STEP,
    ORBIT_MODE_TERMINATED,
    ORBIT_MODE_ERROR
} OrbitMode;

typedef void (*OrbitLogFunction)(void *wrapper_data, OrbitStatus status, const char *category,
                                 const char *message);

typedef struct {
    char instance_name[128];
    OrbitLogFunction log;
    void *wrapper_data;
    OrbitMode mode;
    double reals[ORBIT_N_FLOAT64];
    int ints[ORBIT_N_INT32];
    int bools[ORBIT_N_BOOLEAN];
    SmallBodyModel model;
    SmallBodyControls controls;
    double time;
    double state[SMALLBODY_STATE_SIZE];
    Dop853 integrator;
    char message[512]; /* the last error, also sent to the logger */
} OrbitInstance;

OrbitInstance *orbit_instance_new(const char *name, OrbitLogFunction log, void *wrapper_data);
void orbit_instance_free(OrbitInstance *inst);
void orbit_instance_reset(OrbitInstance *inst);
OrbitStatus orbit_enter_initialization(OrbitInstance *inst, double start_time);
OrbitStatus orbit_exit_initialization(OrbitInstance *inst);
OrbitStatus orbit_do_step(OrbitInstance *inst, double current_time, double step_size);
OrbitStatus orbit_terminate(OrbitInstance *inst);
OrbitStatus orbit_get_real(OrbitInstance *inst, unsigned int id, int element, double *value);
OrbitStatus orbit_set_real(OrbitInstance *inst, unsigned int id, int element, double value);
OrbitStatus orbit_get_int(OrbitInstance *inst, unsigned int id, int element, OrbitVariableType type, int *value);
OrbitStatus orbit_set_int(OrbitInstance *inst, unsigned int id, int element, OrbitVariableType type, int value);
int orbit_variable_size(unsigned int id);
OrbitStatus orbit_fail(OrbitInstance *inst, OrbitStatus status, const char *format, ...);

#endif
