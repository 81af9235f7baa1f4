/* The small-body truth orbit's half of the instance (the hooks of fmu/sources/fmu_instance.h):
 * its polyhedron, parameters -> model, outputs, inputs, and integration with the inside-the-body stop. */
#include <math.h>

#include "smallbody_instance.h"
#include "smallbody_mesh.h"

#define SB_DEG (3.14159265358979323846 / 180.0)

int plant_init(OrbitInstance *inst)
{
    int error = 0;
    /* Each instance owns its polyhedron: the gravity sums use per-vertex scratch space. */
    inst->model.body = polyhedron_new(SMALLBODY_N_VERTICES, SMALLBODY_VERTICES, SMALLBODY_N_FACES, SMALLBODY_FACES,
                                      SMALLBODY_G_RHO, &error);
    if (!inst->model.body) {
        orbit_fail(inst, ORBIT_FATAL, "the embedded mesh is unusable: %s", polyhedron_error_text(error));
        return 1;
    }
    inst->model.region = 0;
#if SMALLBODY_N_REGION_FACES > 0
    /* The heterogeneous variant: a second polyhedron inside the first, of G times its density excess. */
    inst->model.region = polyhedron_new(SMALLBODY_N_REGION_VERTICES, SMALLBODY_REGION_VERTICES,
                                        SMALLBODY_N_REGION_FACES, SMALLBODY_REGION_FACES, SMALLBODY_G_RHO_REGION,
                                        &error);
    if (!inst->model.region) {
        orbit_fail(inst, ORBIT_FATAL, "the embedded density region is unusable: %s", polyhedron_error_text(error));
        return 1;
    }
#endif
    return 0;
}

void plant_release(OrbitInstance *inst)
{
    polyhedron_free(inst->model.body); /* NULL after a failed plant_init: polyhedron_free accepts it */
    polyhedron_free(inst->model.region);
    inst->model.body = 0;
    inst->model.region = 0;
}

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
    return smallbody_check_model(&inst->model);
}

void plant_write_outputs(OrbitInstance *inst)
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

void plant_apply_parameters(OrbitInstance *inst)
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

static int inside_body(OrbitInstance *inst, double t, const double *y)
{
    double r_bf[3];
    smallbody_to_body_fixed(&inst->model, t, y, 0, r_bf, 0);
    return polyhedron_contains(inst->model.body, r_bf);
}

OrbitStatus plant_check_initial_state(OrbitInstance *inst)
{
    if (inside_body(inst, inst->time, inst->state))
        return orbit_fail(inst, ORBIT_ERROR,
                          "the initial position r0 is inside the body (%.3f km below the surface of the mesh)",
                          -inst->reals[OFF_ALTITUDE] * 1e-3);
    return ORBIT_OK;
}

OrbitStatus plant_read_inputs(OrbitInstance *inst)
{
    read_controls(inst);
    return ORBIT_OK;
}

static void derivative_callback(void *context, double t, const double *y, double *dydt)
{
    OrbitInstance *inst = (OrbitInstance *)context;
    smallbody_derivative(&inst->model, &inst->controls, t, y, dydt);
}

static int inside_check(void *context, double t, const double *y)
{
    return inside_body((OrbitInstance *)context, t, y);
}

OrbitStatus plant_integrate(OrbitInstance *inst, double t_end)
{
    double t = inst->time;
    const Dop853Status status = dop853_integrate(&inst->integrator, derivative_callback, inside_check, inst,
                                                 SMALLBODY_STATE_SIZE, &t, inst->state, t_end);
    inst->time = status == DOP853_OK ? t_end : t;
    plant_write_outputs(inst);
    if (status == DOP853_STOPPED)
        return orbit_fail(inst, ORBIT_ERROR,
                          "impact: the spacecraft is inside the body (%.3f km below the mesh surface, "
                          "r_bf = [%.3f, %.3f, %.3f] km) at t = %.3f s",
                          -inst->reals[OFF_ALTITUDE] * 1e-3, inst->reals[OFF_R_BF] * 1e-3,
                          inst->reals[OFF_R_BF + 1] * 1e-3, inst->reals[OFF_R_BF + 2] * 1e-3, t);
    if (status != DOP853_OK)
        return orbit_fail(inst, ORBIT_ERROR, "integration failed at t = %.3f s (altitude %.3f km): %s", t,
                          inst->reals[OFF_ALTITUDE] * 1e-3, orbit_integrator_problem(status));
    return ORBIT_OK;
}
