/* The instance of the small-body truth orbit (SmallBodyTruth): its value store, model and state.
 *
 * The plant-independent half (modes, access rules, stepping checks, errors) is the shared
 * fmu/sources/fmu_instance.c; this header gives it the struct, and smallbody_instance.c the hooks. The shared
 * FMI wrappers and fmu_instance.c include "orbit_instance.h", which the build writes as a one-line include of
 * this file.
 */
#ifndef SMALLBODY_INSTANCE_H
#define SMALLBODY_INSTANCE_H

#include <stddef.h>

#include "fmu_instance.h"
#include "integrator.h"
#include "smallbody_core.h"
#include "smallbody_variables.h"

struct OrbitInstance {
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
};

#endif
