/* The instance of the Earth truth orbit (OrbitTruth): its value store, force model and state. The
 * plant-independent half (modes, access rules, stepping checks, errors) is fmu_instance.h; this file adds
 * the struct it works on and the Earth model's hooks (orbit_instance.c). */
#ifndef ORBIT_INSTANCE_H
#define ORBIT_INSTANCE_H

#include <stddef.h>

#include "fmu_instance.h"
#include "integrator.h"
#include "orbit_core.h"
#include "orbit_variables.h"

struct OrbitInstance {
    char instance_name[128];
    OrbitLogFunction log;
    void *wrapper_data;
    OrbitMode mode;
    double reals[ORBIT_N_FLOAT64];
    int ints[ORBIT_N_INT32];
    int bools[ORBIT_N_BOOLEAN];
    OrbitForceModel model;
    OrbitControls controls;
    double min_altitude;
    double time;
    double state[ORBIT_STATE_SIZE];
    Dop853 integrator;
    char message[512]; /* the last error, also sent to the logger */
};

#endif
