/* Constant-density polyhedron gravity (Werner & Scheeres 1997). See polyhedron.h. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "polyhedron.h"

#define PH_PI 3.14159265358979323846

typedef struct {
    int lo, hi;  /* vertex indices, lo < hi */
    int face;    /* the face this directed edge belongs to */
    int forward; /* 1 if the face traverses lo -> hi */
} DirectedEdge;

static double dot3(const double a[3], const double b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

static void cross3(const double a[3], const double b[3], double c[3])
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

static void sub3(const double a[3], const double b[3], double c[3])
{
    c[0] = a[0] - b[0];
    c[1] = a[1] - b[1];
    c[2] = a[2] - b[2];
}

static int compare_edges(const void *pa, const void *pb)
{
    const DirectedEdge *a = (const DirectedEdge *)pa, *b = (const DirectedEdge *)pb;
    if (a->lo != b->lo)
        return a->lo < b->lo ? -1 : 1;
    if (a->hi != b->hi)
        return a->hi < b->hi ? -1 : 1;
    return a->forward - b->forward;
}

const char *polyhedron_error_text(int error)
{
    switch (error) {
    case POLYHEDRON_OK:
        return "ok";
    case POLYHEDRON_BAD_INPUT:
        return "bad counts, vertex indices or G*rho";
    case POLYHEDRON_OPEN_MESH:
        return "the mesh is not closed and consistently oriented (an edge lacks exactly one opposite edge)";
    case POLYHEDRON_DEGENERATE:
        return "a face has zero area";
    case POLYHEDRON_NO_MEMORY:
        return "out of memory";
    default:
        return "unknown error";
    }
}

void polyhedron_free(Polyhedron *p)
{
    if (!p)
        return;
    free(p->vertices);
    free(p->faces);
    free(p->face_normals);
    free(p->edges);
    free(p->edge_dyads);
    free(p->edge_lengths);
    free(p->scratch);
    free(p);
}

static Polyhedron *fail(Polyhedron *p, DirectedEdge *list, int code, int *error)
{
    free(list);
    polyhedron_free(p);
    if (error)
        *error = code;
    return NULL;
}

/* n_out = (v_j - v_i) x n / |v_j - v_i|: the outward normal of edge i -> j in the plane of its face. */
static void edge_normal(const double *vi, const double *vj, const double n[3], double out[3])
{
    double e[3];
    sub3(vj, vi, e);
    cross3(e, n, out);
    const double len = sqrt(dot3(out, out));
    out[0] /= len;
    out[1] /= len;
    out[2] /= len;
}

Polyhedron *polyhedron_new(int n_vertices, const double *vertices, int n_faces, const int *faces, double g_rho,
                           int *error)
{
    int i, f;
    if (error)
        *error = POLYHEDRON_OK;
    if (n_vertices < 4 || n_faces < 4 || !vertices || !faces || !(g_rho >= 0.0) || !isfinite(g_rho))
        return fail(NULL, NULL, POLYHEDRON_BAD_INPUT, error);
    for (i = 0; i < 3 * n_faces; i++)
        if (faces[i] < 0 || faces[i] >= n_vertices)
            return fail(NULL, NULL, POLYHEDRON_BAD_INPUT, error);

    Polyhedron *p = (Polyhedron *)calloc(1, sizeof(Polyhedron));
    if (!p)
        return fail(NULL, NULL, POLYHEDRON_NO_MEMORY, error);
    p->n_vertices = n_vertices;
    p->n_faces = n_faces;
    p->g_rho = g_rho;
    p->vertices = (double *)malloc(sizeof(double) * 3 * (size_t)n_vertices);
    p->faces = (int *)malloc(sizeof(int) * 3 * (size_t)n_faces);
    p->face_normals = (double *)malloc(sizeof(double) * 3 * (size_t)n_faces);
    p->scratch = (double *)malloc(sizeof(double) * 4 * (size_t)n_vertices);
    DirectedEdge *list = (DirectedEdge *)malloc(sizeof(DirectedEdge) * 3 * (size_t)n_faces);
    if (!p->vertices || !p->faces || !p->face_normals || !p->scratch || !list)
        return fail(p, list, POLYHEDRON_NO_MEMORY, error);
    memcpy(p->vertices, vertices, sizeof(double) * 3 * (size_t)n_vertices);
    memcpy(p->faces, faces, sizeof(int) * 3 * (size_t)n_faces);

    p->bounding_radius = 0.0;
    for (i = 0; i < n_vertices; i++) {
        const double r = sqrt(dot3(p->vertices + 3 * i, p->vertices + 3 * i));
        if (r > p->bounding_radius)
            p->bounding_radius = r;
    }

    for (f = 0; f < n_faces; f++) {
        const int *fv = p->faces + 3 * f;
        double e1[3], e2[3], n[3];
        sub3(p->vertices + 3 * fv[1], p->vertices + 3 * fv[0], e1);
        sub3(p->vertices + 3 * fv[2], p->vertices + 3 * fv[0], e2);
        cross3(e1, e2, n);
        const double len = sqrt(dot3(n, n));
        if (!(len > 0.0))
            return fail(p, list, POLYHEDRON_DEGENERATE, error);
        for (i = 0; i < 3; i++)
            p->face_normals[3 * f + i] = n[i] / len;
        for (i = 0; i < 3; i++) {
            const int a = fv[i], b = fv[(i + 1) % 3];
            DirectedEdge *d = &list[3 * f + i];
            d->lo = a < b ? a : b;
            d->hi = a < b ? b : a;
            d->face = f;
            d->forward = a < b;
        }
    }

    /* Closed and consistently oriented: every undirected edge appears exactly twice, once each way. */
    const int n_directed = 3 * n_faces;
    qsort(list, (size_t)n_directed, sizeof(DirectedEdge), compare_edges);
    if (n_directed % 2)
        return fail(p, list, POLYHEDRON_OPEN_MESH, error);
    for (i = 0; i < n_directed; i += 2) {
        const DirectedEdge *a = &list[i], *b = &list[i + 1];
        if (a->lo != b->lo || a->hi != b->hi || a->forward == b->forward)
            return fail(p, list, POLYHEDRON_OPEN_MESH, error);
        if (i + 2 < n_directed && list[i + 2].lo == a->lo && list[i + 2].hi == a->hi)
            return fail(p, list, POLYHEDRON_OPEN_MESH, error);
    }
    p->n_edges = n_directed / 2;
    p->edges = (int *)malloc(sizeof(int) * 2 * (size_t)p->n_edges);
    p->edge_dyads = (double *)malloc(sizeof(double) * 6 * (size_t)p->n_edges);
    p->edge_lengths = (double *)malloc(sizeof(double) * (size_t)p->n_edges);
    if (!p->edges || !p->edge_dyads || !p->edge_lengths)
        return fail(p, list, POLYHEDRON_NO_MEMORY, error);

    for (i = 0; i < p->n_edges; i++) {
        /* list[2i] has forward = 0 (face B runs hi -> lo), list[2i+1] forward = 1 (face A runs lo -> hi). */
        const DirectedEdge *b = &list[2 * i], *a = &list[2 * i + 1];
        const double *vlo = p->vertices + 3 * a->lo, *vhi = p->vertices + 3 * a->hi;
        const double *na = p->face_normals + 3 * a->face, *nb = p->face_normals + 3 * b->face;
        double na12[3], nb21[3], d[3];
        edge_normal(vlo, vhi, na, na12);
        edge_normal(vhi, vlo, nb, nb21);
        sub3(vhi, vlo, d);
        p->edges[2 * i] = a->lo;
        p->edges[2 * i + 1] = a->hi;
        p->edge_lengths[i] = sqrt(dot3(d, d));
        double *E = p->edge_dyads + 6 * i;
        /* E = na na12^T + nb nb21^T is symmetric (Werner & Scheeres 1997, eq. 29); the off-diagonal
         * entries are averaged over both triangles to keep the rounding symmetric as well. */
        E[0] = na[0] * na12[0] + nb[0] * nb21[0];
        E[1] = na[1] * na12[1] + nb[1] * nb21[1];
        E[2] = na[2] * na12[2] + nb[2] * nb21[2];
        E[3] = 0.5 * (na[0] * na12[1] + nb[0] * nb21[1] + na[1] * na12[0] + nb[1] * nb21[0]);
        E[4] = 0.5 * (na[0] * na12[2] + nb[0] * nb21[2] + na[2] * na12[0] + nb[2] * nb21[0]);
        E[5] = 0.5 * (na[1] * na12[2] + nb[1] * nb21[2] + na[2] * na12[1] + nb[2] * nb21[1]);
    }
    free(list);
    return p;
}

/* r_i = v_i - x and |r_i| for every vertex, into the scratch space. */
static void vertex_offsets(Polyhedron *p, const double x[3])
{
    int i;
    for (i = 0; i < p->n_vertices; i++) {
        const double *v = p->vertices + 3 * i;
        double *s = p->scratch + 4 * i;
        s[0] = v[0] - x[0];
        s[1] = v[1] - x[1];
        s[2] = v[2] - x[2];
        s[3] = sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2]);
    }
}

/* Signed solid angle of face f seen from the field point (van Oosterom & Strackee; W&S eq. 27). */
static double face_solid_angle(const Polyhedron *p, int f)
{
    const int *fv = p->faces + 3 * f;
    const double *r1 = p->scratch + 4 * fv[0], *r2 = p->scratch + 4 * fv[1], *r3 = p->scratch + 4 * fv[2];
    double c23[3];
    cross3(r2, r3, c23);
    const double numerator = dot3(r1, c23);
    const double denominator = r1[3] * r2[3] * r3[3] + r1[3] * dot3(r2, r3) + r2[3] * dot3(r3, r1)
                               + r3[3] * dot3(r1, r2);
    return 2.0 * atan2(numerator, denominator);
}

double polyhedron_gravity(Polyhedron *p, const double x[3], double a[3], double *potential, double *laplacian)
{
    double ue = 0.0, uf = 0.0, ae[3] = {0.0, 0.0, 0.0}, af[3] = {0.0, 0.0, 0.0}, omega_sum = 0.0;
    int e, f;
    vertex_offsets(p, x);
    for (e = 0; e < p->n_edges; e++) {
        const double *r1 = p->scratch + 4 * p->edges[2 * e], *r2 = p->scratch + 4 * p->edges[2 * e + 1];
        const double *E = p->edge_dyads + 6 * e;
        const double sum = r1[3] + r2[3], len = p->edge_lengths[e];
        const double L = log((sum + len) / (sum - len));
        const double er0 = E[0] * r1[0] + E[3] * r1[1] + E[4] * r1[2];
        const double er1 = E[3] * r1[0] + E[1] * r1[1] + E[5] * r1[2];
        const double er2 = E[4] * r1[0] + E[5] * r1[1] + E[2] * r1[2];
        ue += (r1[0] * er0 + r1[1] * er1 + r1[2] * er2) * L;
        ae[0] += er0 * L;
        ae[1] += er1 * L;
        ae[2] += er2 * L;
    }
    for (f = 0; f < p->n_faces; f++) {
        const double omega = face_solid_angle(p, f);
        const double *n = p->face_normals + 3 * f;
        const double *r1 = p->scratch + 4 * p->faces[3 * f];
        const double nr = dot3(n, r1);
        omega_sum += omega;
        uf += nr * nr * omega;
        af[0] += n[0] * nr * omega;
        af[1] += n[1] * nr * omega;
        af[2] += n[2] * nr * omega;
    }
    /* U = G rho/2 (sum_e r.E.r L - sum_f r.F.r omega); a = G rho (-sum_e E r L + sum_f F r omega) (W&S eqs 30, 31). */
    if (potential)
        *potential = 0.5 * p->g_rho * (ue - uf);
    if (a) {
        a[0] = p->g_rho * (af[0] - ae[0]);
        a[1] = p->g_rho * (af[1] - ae[1]);
        a[2] = p->g_rho * (af[2] - ae[2]);
    }
    if (laplacian)
        *laplacian = -p->g_rho * omega_sum;
    return omega_sum;
}

double polyhedron_solid_angle(Polyhedron *p, const double x[3])
{
    double sum = 0.0;
    int f;
    vertex_offsets(p, x);
    for (f = 0; f < p->n_faces; f++)
        sum += face_solid_angle(p, f);
    return sum;
}

int polyhedron_contains(Polyhedron *p, const double x[3])
{
    if (dot3(x, x) > p->bounding_radius * p->bounding_radius)
        return 0;
    return polyhedron_solid_angle(p, x) > 2.0 * PH_PI;
}

int polyhedron_ray_hits(const Polyhedron *p, const double origin[3], const double dir[3])
{
    /* Moller & Trumbore (1997), both face orientations. */
    int f;
    const double dn = sqrt(dot3(dir, dir));
    if (!(dn > 0.0))
        return 0;
    const double d[3] = {dir[0] / dn, dir[1] / dn, dir[2] / dn};
    /* Quick reject: the ray's closest approach to the origin is beyond the bounding sphere. */
    const double along = -dot3(origin, d);
    const double closest[3] = {origin[0] + along * d[0], origin[1] + along * d[1], origin[2] + along * d[2]};
    const double r2 = p->bounding_radius * p->bounding_radius;
    if (dot3(closest, closest) > r2 || (along < 0.0 && dot3(origin, origin) > r2))
        return 0;
    for (f = 0; f < p->n_faces; f++) {
        const int *fv = p->faces + 3 * f;
        const double *v0 = p->vertices + 3 * fv[0], *v1 = p->vertices + 3 * fv[1], *v2 = p->vertices + 3 * fv[2];
        double e1[3], e2[3], h[3], s[3], q[3];
        sub3(v1, v0, e1);
        sub3(v2, v0, e2);
        cross3(d, e2, h);
        const double det = dot3(e1, h);
        if (fabs(det) < 1e-300)
            continue;
        const double inv = 1.0 / det;
        sub3(origin, v0, s);
        const double u = inv * dot3(s, h);
        if (u < 0.0 || u > 1.0)
            continue;
        cross3(s, e1, q);
        const double v = inv * dot3(d, q);
        if (v < 0.0 || u + v > 1.0)
            continue;
        if (inv * dot3(e2, q) > 0.0)
            return 1;
    }
    return 0;
}

/* Squared distance from x to triangle (a, b, c): closest point by Voronoi regions (Ericson 2005, 5.1.5). */
static double triangle_distance2(const double x[3], const double a[3], const double b[3], const double c[3])
{
    double ab[3], ac[3], ax[3], bx[3], cx[3], closest[3], d[3];
    int i;
    sub3(b, a, ab);
    sub3(c, a, ac);
    sub3(x, a, ax);
    const double d1 = dot3(ab, ax), d2 = dot3(ac, ax);
    if (d1 <= 0.0 && d2 <= 0.0) {
        return dot3(ax, ax);
    }
    sub3(x, b, bx);
    const double d3 = dot3(ab, bx), d4 = dot3(ac, bx);
    if (d3 >= 0.0 && d4 <= d3) {
        return dot3(bx, bx);
    }
    const double vc = d1 * d4 - d3 * d2;
    if (vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0) {
        const double t = d1 / (d1 - d3);
        for (i = 0; i < 3; i++)
            closest[i] = a[i] + t * ab[i];
        sub3(x, closest, d);
        return dot3(d, d);
    }
    sub3(x, c, cx);
    const double d5 = dot3(ab, cx), d6 = dot3(ac, cx);
    if (d6 >= 0.0 && d5 <= d6) {
        return dot3(cx, cx);
    }
    const double vb = d5 * d2 - d1 * d6;
    if (vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0) {
        const double t = d2 / (d2 - d6);
        for (i = 0; i < 3; i++)
            closest[i] = a[i] + t * ac[i];
        sub3(x, closest, d);
        return dot3(d, d);
    }
    const double va = d3 * d6 - d5 * d4;
    if (va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0) {
        const double t = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        for (i = 0; i < 3; i++)
            closest[i] = b[i] + t * (c[i] - b[i]);
        sub3(x, closest, d);
        return dot3(d, d);
    }
    const double denom = 1.0 / (va + vb + vc);
    const double v = vb * denom, w = vc * denom;
    for (i = 0; i < 3; i++)
        closest[i] = a[i] + ab[i] * v + ac[i] * w;
    sub3(x, closest, d);
    return dot3(d, d);
}

double polyhedron_surface_distance(const Polyhedron *p, const double x[3])
{
    double best = INFINITY;
    int f;
    for (f = 0; f < p->n_faces; f++) {
        const int *fv = p->faces + 3 * f;
        const double d2 = triangle_distance2(x, p->vertices + 3 * fv[0], p->vertices + 3 * fv[1],
                                             p->vertices + 3 * fv[2]);
        if (d2 < best)
            best = d2;
    }
    return sqrt(best);
}

double polyhedron_volume(const Polyhedron *p)
{
    double sum = 0.0, c[3];
    int f;
    for (f = 0; f < p->n_faces; f++) {
        const int *fv = p->faces + 3 * f;
        cross3(p->vertices + 3 * fv[1], p->vertices + 3 * fv[2], c);
        sum += dot3(p->vertices + 3 * fv[0], c);
    }
    return sum / 6.0;
}
