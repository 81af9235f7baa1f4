/* Exterior and interior gravitation of a constant-density polyhedron.
 *
 * Werner, R. A. & Scheeres, D. J. (1997), "Exterior gravitation of a polyhedron derived and compared
 * with harmonic and mascon gravitation representations of asteroid 4769 Castalia", Celestial Mechanics
 * and Dynamical Astronomy 65, 313-344: potential, acceleration and Laplacian as sums over the edges
 * and faces of the closed polyhedron (edge dyads E_e, face dyads F_f, edge factors L_e, face solid
 * angles omega_f). Plain C, no FMI: the FMU and the tests (through ctypes) call the same functions.
 *
 * Conventions: SI units, positions in the body frame of the mesh; U > 0 (U = G rho \int dV / |r - r'|)
 * and a = grad U. Faces are counter-clockwise seen from outside. A Polyhedron holds per-vertex scratch
 * space: use one per thread.
 */
#ifndef POLYHEDRON_H
#define POLYHEDRON_H

typedef struct {
    int n_vertices;
    int n_faces;
    int n_edges;
    double g_rho;           /* G times the density [1/s^2] */
    double bounding_radius; /* max |vertex| [m]: outside this sphere a point is outside the body */
    double *vertices;       /* 3 n_vertices */
    int *faces;             /* 3 n_faces */
    double *face_normals;   /* 3 per face, unit, outward: the face dyad is F_f = n n^T */
    int *edges;             /* 2 per edge: vertex indices */
    double *edge_dyads;     /* 6 per edge: E_e = n_A n_A,12^T + n_B n_B,21^T (symmetric; xx, yy, zz, xy, xz, yz) */
    double *edge_lengths;   /* 1 per edge [m] */
    double *scratch;        /* 4 per vertex: r_i = v_i - x and |r_i| */
} Polyhedron;

/* Error codes of polyhedron_new (through *error). */
enum {
    POLYHEDRON_OK = 0,
    POLYHEDRON_BAD_INPUT = 1,     /* counts, indices or g_rho out of range */
    POLYHEDRON_OPEN_MESH = 2,     /* an edge without exactly one opposite neighbour */
    POLYHEDRON_DEGENERATE = 3,    /* a face of zero area */
    POLYHEDRON_NO_MEMORY = 4
};

/* Builds the edge/face dyads. vertices: 3 n_vertices doubles; faces: 3 n_faces vertex indices.
 * Returns NULL (and a code in *error if error is not NULL) for a bad or open mesh. */
Polyhedron *polyhedron_new(int n_vertices, const double *vertices, int n_faces, const int *faces, double g_rho,
                           int *error);
void polyhedron_free(Polyhedron *p);

/* A short text for an error code of polyhedron_new. */
const char *polyhedron_error_text(int error);

/* Potential U [m^2/s^2], acceleration a = grad U [m/s^2] and Laplacian -G rho sum omega_f [1/s^2] at x.
 * Any output pointer may be NULL. Returns sum_f omega_f (4 pi inside, 2 pi on a face, 0 outside). */
double polyhedron_gravity(Polyhedron *p, const double x[3], double a[3], double *potential, double *laplacian);

/* Sum of the faces' signed solid angles seen from x: 4 pi inside, 0 outside (the winding number test). */
double polyhedron_solid_angle(Polyhedron *p, const double x[3]);

/* 1 if x is inside (solid angle > 2 pi), else 0. Points beyond bounding_radius cost nothing. */
int polyhedron_contains(Polyhedron *p, const double x[3]);

/* 1 if the ray origin + t dir, t > 0, hits a face (Moller-Trumbore), else 0. dir need not be unit. */
int polyhedron_ray_hits(const Polyhedron *p, const double origin[3], const double dir[3]);

/* Distance from x to the closest point of the surface [m] (always >= 0). */
double polyhedron_surface_distance(const Polyhedron *p, const double x[3]);

/* Volume by the divergence theorem [m^3]. */
double polyhedron_volume(const Polyhedron *p);

#endif
