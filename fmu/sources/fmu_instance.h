/* The plant-independent half of a truth FMU's instance: status and modes, the value store and its access
 * rules, the mode transitions, the communication-step checks and the error reporting.
 *
 * A plant (fmu/sources/orbit_instance.c, fmu/smallbody/smallbody_instance.c) defines `struct OrbitInstance`
 * in its own header with at least the members used here (instance_name, log, wrapper_data, mode, reals, ints,
 * bools, time, state, integrator, message), and implements the hooks at the end of this file. Its generated
 * variables header (included by that header) names the model: ORBIT_MODEL_IDENTIFIER ("OrbitTruth",
 * "SmallBodyTruth") and ORBIT_INSTANTIATION_TOKEN, which the wrappers use in their checks and messages. The FMI
 * 3.0 and 2.0 wrappers call only the functions declared here, through "orbit_instance.h", so one pair of
 * wrappers and one copy of this logic serve every plant. fmu_instance.c is compiled against the plant's header.
 */
#ifndef FMU_INSTANCE_H
#define FMU_INSTANCE_H

#include "integrator.h"

/* Same numbering as fmi2Status and fmi3Status. */
typedef enum { ORBIT_OK = 0, ORBIT_WARNING = 1, ORBIT_DISCARD = 2, ORBIT_ERROR = 3, ORBIT_FATAL = 4 } OrbitStatus;

typedef enum {
    ORBIT_MODE_INSTANTIATED,
    ORBIT_MODE_INITIALIZATION,
    ORBIT_MODE_STEP,
    ORBIT_MODE_TERMINATED,
    ORBIT_MODE_ERROR
} OrbitMode;

/* Receives every message; the wrapper forwards it to the importer's logger. */
typedef void (*OrbitLogFunction)(void *wrapper_data, OrbitStatus status, const char *category,
                                 const char *message);

typedef struct OrbitInstance OrbitInstance;

/* --- what the wrappers call ------------------------------------------------------------------------ */
OrbitInstance *orbit_instance_new(const char *name, OrbitLogFunction log, void *wrapper_data);
void orbit_instance_free(OrbitInstance *inst);
void orbit_instance_reset(OrbitInstance *inst);

OrbitStatus orbit_enter_initialization(OrbitInstance *inst, double start_time);
OrbitStatus orbit_exit_initialization(OrbitInstance *inst);
OrbitStatus orbit_do_step(OrbitInstance *inst, double current_time, double step_size);
OrbitStatus orbit_terminate(OrbitInstance *inst);

/* Element-wise access: variable `id`, element `element` (0-based). The value is passed as double for
 * Float64, or as an int for Int32/Boolean (the variable type enum comes from the plant's variables header). */
OrbitStatus orbit_get_real(OrbitInstance *inst, unsigned int id, int element, double *value);
OrbitStatus orbit_set_real(OrbitInstance *inst, unsigned int id, int element, double value);
OrbitStatus orbit_get_int(OrbitInstance *inst, unsigned int id, int element, int type, int *value);
OrbitStatus orbit_set_int(OrbitInstance *inst, unsigned int id, int element, int type, int value);

/* Size of a variable (1 or 3), or 0 for an unknown id. */
int orbit_variable_size(unsigned int id);

/* Stores the message, reports it to the logger, and enters the error mode for ORBIT_ERROR and above. */
OrbitStatus orbit_fail(OrbitInstance *inst, OrbitStatus status, const char *format, ...);

/* Why the integrator stopped, in words (for the plants' error messages). */
const char *orbit_integrator_problem(Dop853Status status);

/* --- what each plant implements -------------------------------------------------------------------- */
/* Acquire what the plant owns beyond the struct (e.g. a polyhedron); on failure report with orbit_fail and
 * return nonzero. Called once by orbit_instance_new; plant_release frees it (and is safe after a failure). */
int plant_init(OrbitInstance *inst);
void plant_release(OrbitInstance *inst);
/* Parameters and inputs -> the plant's structures and the initial state (no checks). */
void plant_apply_parameters(OrbitInstance *inst);
/* A description of the first invalid parameter, or NULL. */
const char *plant_check_parameters(const OrbitInstance *inst);
/* The state -> every output in the value store. */
void plant_write_outputs(OrbitInstance *inst);
/* After the initial outputs are written: refuse an initial state the plant cannot start from. */
OrbitStatus plant_check_initial_state(OrbitInstance *inst);
/* Read the inputs for the coming step (the thrust u is already checked finite) and refuse invalid ones of the
 * plant's own (naming them, with the time). */
OrbitStatus plant_read_inputs(OrbitInstance *inst);
/* Integrate from inst->time to t_end, update time and outputs, and report a failure with orbit_fail. */
OrbitStatus plant_integrate(OrbitInstance *inst, double t_end);

#endif
