/* The clustered mesh of ngflow.numerics.mesh, compiled: the map phi, its derivatives and bounds, and the
 * inversion that places the nodes. Included by _ckernels.c (one translation unit: it uses that file's
 * buffer helpers), kept apart so that the mesh can be worked on by itself. */

/* clustered mesh: the map phi and its inversion (ngflow.numerics.mesh holds the definition and checks)   */

/* layout of the map's parameter vector (MESH_* below, exported to Python) */
enum {
    MESH_SLOPE = 0,     /* uniform part's slope */
    MESH_DA = 1,        /* clustering length at z = 0 (relative), <= 0: none */
    MESH_DB = 2,        /* at z = 1 */
    MESH_LB = 3,        /* log1p(1 / db) */
    MESH_DI = 4,        /* interior clustering length */
    MESH_EPS = 5,       /* graded points' floor e; < 0: smooth (arcsinh) clustering */
    MESH_ROOTS = 6,     /* sqrt(e) + sqrt(di) (graded) */
    MESH_OFFSET = 7,    /* sum over the points of bump(z_k), so that phi(0) = 0 */
    MESH_SIZE = 8
};

typedef struct {
    double slope, da, db, lb, di, eps, roots, offset;
    int has_a, has_b, graded;
    const double *centres;
    Py_ssize_t m;
} MeshMap;

static void
mesh_map_init(MeshMap *map, const double *p, const double *centres, Py_ssize_t m)
{
    map->slope = p[MESH_SLOPE]; map->da = p[MESH_DA]; map->db = p[MESH_DB]; map->lb = p[MESH_LB];
    map->di = p[MESH_DI]; map->eps = p[MESH_EPS]; map->roots = p[MESH_ROOTS]; map->offset = p[MESH_OFFSET];
    map->has_a = map->da > 0.0; map->has_b = map->db > 0.0; map->graded = map->eps >= 0.0;
    map->centres = centres; map->m = m;
}

/* the interior points' term of phi and its first two derivatives at s = z - z_k. Graded: density
 * 1/sqrt((|s| + e)(|s| + di)), integral 2 sign(s) log((sqrt(|s| + e) + sqrt(|s| + di)) / (sqrt e + sqrt di));
 * smooth: density 1/sqrt(di^2 + s^2), integral asinh(s / di) (the integrals are in mesh_phi). The second
 * derivative at s = 0 is the right-hand one (the inversion predicts rightwards). */
static inline double
mesh_dbump(const MeshMap *map, double s)
{
    if (map->graded) {
        double a = fabs(s);
        return 1.0 / sqrt((a + map->eps) * (a + map->di));
    }
    return 1.0 / sqrt(map->di * map->di + s * s);
}

static inline double
mesh_d2bump(const MeshMap *map, double s)
{
    if (map->graded) {
        double a = fabs(s), u = a + map->eps, w = a + map->di, q = u * w;
        double v = 0.5 * (u + w) / (q * sqrt(q));
        return s < 0.0 ? v : -v;
    }
    double q = map->di * map->di + s * s;
    return -s / (q * sqrt(q));
}

/* phi(z). Its logarithms are taken together, as the log of one product (walls' ratio, the graded points'
 * squared ratios): one log per evaluation instead of one per term, with an absolute error of a few ulp of
 * the product's log, far below the inversion's level (16 eps phi(1)). */
static double
mesh_phi(const MeshMap *map, double z)
{
    double out = map->slope * z + map->offset, ratio = 1.0;
    int logged = 0;
    if (map->has_a && map->has_b) {
        ratio = (1.0 + z / map->da) / (1.0 + (1.0 - z) / map->db);   /* log1p(z/da) - log1p((1-z)/db) */
        out += map->lb;
        logged = 1;
    }
    else if (map->has_a) {
        out += log1p(z / map->da);
    }
    else if (map->has_b) {
        out += map->lb - log1p((1.0 - z) / map->db);
    }
    for (Py_ssize_t k = 0; k < map->m; k++) {
        double s = z - map->centres[k];
        if (map->graded) {
            double a = fabs(s), r = (sqrt(a + map->eps) + sqrt(a + map->di)) / map->roots, r2 = r * r;
            ratio = s > 0.0 ? ratio * r2 : (s < 0.0 ? ratio / r2 : ratio);   /* 2 sign(s) log r */
            logged = 1;
        }
        else {
            out += asinh(s / map->di);
        }
    }
    return logged ? out + log(ratio) : out;
}

static double
mesh_dphi(const MeshMap *map, double z)
{
    double out = map->slope;
    if (map->has_a) {
        out += 1.0 / (map->da + z);
    }
    if (map->has_b) {
        out += 1.0 / (map->db + 1.0 - z);
    }
    for (Py_ssize_t k = 0; k < map->m; k++) {
        out += mesh_dbump(map, z - map->centres[k]);
    }
    return out;
}

static double
mesh_d2phi(const MeshMap *map, double z)
{
    double out = 0.0;
    if (map->has_a) {
        double q = map->da + z;
        out -= 1.0 / (q * q);
    }
    if (map->has_b) {
        double q = map->db + 1.0 - z;
        out += 1.0 / (q * q);
    }
    for (Py_ssize_t k = 0; k < map->m; k++) {
        out += mesh_d2bump(map, z - map->centres[k]);
    }
    return out;
}

/* An upper bound of |phi''| on [z0, z1] (either order): the sum over phi's terms of each term's largest
 * |second derivative| there. Each wall term's is monotone in z; a graded point's falls with |z - z_k| on
 * either side; a smooth point's, |s| / (di^2 + s^2)^(3/2), peaks at |s| = di / sqrt(2). */
static double
mesh_d2bound(const MeshMap *map, double z0, double z1)
{
    double lo = fmin(z0, z1), hi = fmax(z0, z1), bound = 0.0;
    if (map->has_a) {
        double q = map->da + lo;
        bound += 1.0 / (q * q);
    }
    if (map->has_b) {
        double q = map->db + 1.0 - hi;
        bound += 1.0 / (q * q);
    }
    for (Py_ssize_t k = 0; k < map->m; k++) {
        double s0 = lo - map->centres[k], s1 = hi - map->centres[k];
        double near = (s0 <= 0.0 && s1 >= 0.0) ? 0.0 : fmin(fabs(s0), fabs(s1));
        double far = fmax(fabs(s0), fabs(s1));
        if (map->graded) {
            double u = near + map->eps, w = near + map->di, q = u * w;
            bound += 0.5 * (u + w) / (q * sqrt(q));
        }
        else {
            double peak = map->di / sqrt(2.0);
            double a = (peak >= near && peak <= far) ? peak : (fabs(near - peak) < fabs(far - peak) ? near : far);
            double q = map->di * map->di + a * a;
            bound += a / (q * sqrt(q));
        }
    }
    return bound;
}

static int
mesh_arguments(Buffers *b, PyObject *const *args, MeshMap *map)
{
    Py_ssize_t m = -1;
    const double *p = input(b, args[0], MESH_SIZE, "params");
    if (p == NULL) {
        return -1;
    }
    const double *centres = vector(b, args[1], &m, 0, "centres");
    if (centres == NULL) {
        return -1;
    }
    mesh_map_init(map, p, centres, m);
    return 0;
}

/* mesh_phi(params, centres, z, phi_out, dphi_out): the map and its slope at given points */
static PyObject *
py_mesh_phi(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("mesh_phi", nargs, 5) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    MeshMap map;
    Py_ssize_t n = -1;
    if (mesh_arguments(&b, args, &map) < 0) {
        goto done;
    }
    const double *z = vector(&b, args[2], &n, 0, "z");
    double *f = z == NULL ? NULL : output(&b, args[3], n, "phi");
    double *d = f == NULL ? NULL : output(&b, args[4], n, "dphi");
    if (d == NULL) {
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t i = 0; i < n; i++) {
        f[i] = mesh_phi(&map, z[i]);
        d[i] = mesh_dphi(&map, z[i]);
    }
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    release_all(&b);
    return result;
}

#define MESH_MAXITER 200
/* every MESH_STRIDE-th node of a piece is solved first, in order; the nodes between start from the cubic
 * Hermite interpolant of z(t) through them and are refined independently of each other (which the
 * processor overlaps: a map evaluation's latency no longer chains from node to node) */
#define MESH_STRIDE 8
#define MESH_PASSES 3

/* Is phi(z) - t = f resolved: below the level, or a Newton correction below two ulp of z? */
static inline int
mesh_resolved(double f, double z, double d, double level)
{
    return fabs(f) <= level || fabs(f) <= 2.0 * DBL_EPSILON * fabs(z) * d;
}

/* phi(z) = t by Newton's method kept inside [lo, hi] (phi(lo) <= t <= phi(hi)), bisecting whenever a step
 * would leave it; from z. Returns z, or NAN if MESH_MAXITER steps did not resolve it. */
static double
mesh_solve_node(const MeshMap *map, double t, double lo, double hi, double level, double z, long *bisections)
{
    if (!(z > lo && z < hi)) {
        z = 0.5 * (lo + hi);
    }
    for (int it = 0; it < MESH_MAXITER; it++) {
        double f = mesh_phi(map, z) - t, d = mesh_dphi(map, z);
        if (mesh_resolved(f, z, d, level)) {
            return z;
        }
        if (f < 0.0) {
            lo = z;
        }
        else {
            hi = z;
        }
        if (hi - lo <= 2.0 * DBL_EPSILON * fmax(fabs(hi), 1e-300)) {
            return z;   /* the bracket has closed to adjacent doubles */
        }
        double next = z - f / d;
        if (next > lo && next < hi) {
            z = next;
        }
        else {
            z = 0.5 * (lo + hi);
            (*bisections)++;
        }
    }
    return NAN;
}

/* The nodes of one piece: z[0] (its start) and z[count] = z_end (its end: a graded point, or 1) are known,
 * the targets between are t0 + step c. Returns 0, -1 if a node did not converge, -2 without memory. */
static int
mesh_piece(const MeshMap *map, double *z, Py_ssize_t count, double t0, double step, double z_end,
           double tol, double floor_, long *bisections)
{
    const double level = fmax(tol * step, floor_);
    /* 1. the anchors c = 0, S, 2S, ..., count, in order, each from the second-order inverse Taylor step of
     *    the one before */
    double za = z[0], ta = t0, d1 = mesh_dphi(map, za), d2 = mesh_d2phi(map, za);
    for (Py_ssize_t c = MESH_STRIDE < count ? MESH_STRIDE : count;; c += MESH_STRIDE) {
        if (c > count) {
            c = count;
        }
        double t = t0 + step * (double)c;
        if (c == count) {
            z[c] = z_end;
        }
        else {
            double dt = t - ta;
            double start = za + dt / d1 - 0.5 * d2 * dt * dt / (d1 * d1 * d1);
            double zc = mesh_solve_node(map, t, za, z_end, level, start, bisections);
            if (zc != zc) {
                return -1;
            }
            z[c] = zc;
        }
        za = z[c];
        ta = t;
        d1 = mesh_dphi(map, za);
        d2 = mesh_d2phi(map, za);
        if (c == count) {
            break;
        }
    }
    /* 2. the nodes between anchors: Hermite start, then Newton passes over all of them (independent) */
    for (Py_ssize_t a = 0; a < count; a += MESH_STRIDE) {
        Py_ssize_t bnd = a + MESH_STRIDE < count ? a + MESH_STRIDE : count;
        double z0 = z[a], z1 = z[bnd], span = step * (double)(bnd - a);
        double s0 = span / mesh_dphi(map, z0), s1 = span / mesh_dphi(map, z1);
        for (Py_ssize_t c = a + 1; c < bnd; c++) {
            double tau = (double)(c - a) / (double)(bnd - a), u = 1.0 - tau;
            double h = z0 * (1.0 + 2.0 * tau) * u * u + s0 * tau * u * u + z1 * tau * tau * (3.0 - 2.0 * tau)
                       - s1 * tau * tau * u;
            z[c] = (h > z0 && h < z1) ? h : z0 + (z1 - z0) * tau;
        }
    }
    unsigned char *open_ = malloc((size_t)count + 1);   /* 1: the node still needs a step */
    if (open_ == NULL) {
        return -2;
    }
    memset(open_, 1, (size_t)count + 1);
    int pending = 1;
    for (int pass = 0; pass < MESH_PASSES && pending; pass++) {
        pending = 0;
        for (Py_ssize_t c = 1; c < count; c++) {
            if (c % MESH_STRIDE == 0 || !open_[c]) {
                continue;
            }
            double zc = z[c], t = t0 + step * (double)c;
            double f = mesh_phi(map, zc) - t, d = mesh_dphi(map, zc);
            if (mesh_resolved(f, zc, d, level)) {
                open_[c] = 0;
                continue;
            }
            Py_ssize_t a = c - c % MESH_STRIDE, bnd = a + MESH_STRIDE < count ? a + MESH_STRIDE : count;
            double step_z = f / d, next = zc - step_z;
            if (next > z[a] && next < z[bnd]) {
                z[c] = next;
                /* after the step phi(next) - t = phi''(xi) step^2 / 2 for some xi between: below a quarter of
                 * the level by the bound of |phi''| there, it is resolved without another evaluation */
                if (0.5 * mesh_d2bound(map, zc, next) * step_z * step_z <= 0.25 * level) {
                    open_[c] = 0;
                    continue;
                }
            }
            else {
                z[c] = 0.5 * (z[a] + z[bnd]);
            }
            pending = 1;
        }
    }
    /* 3. what the passes left: the bracketed Newton from where they got, inside the anchors */
    int status = 0;
    for (Py_ssize_t c = 1; pending && c < count && status == 0; c++) {
        if (c % MESH_STRIDE == 0 || !open_[c]) {
            continue;
        }
        Py_ssize_t a = c - c % MESH_STRIDE, bnd = a + MESH_STRIDE < count ? a + MESH_STRIDE : count;
        double zc = mesh_solve_node(map, t0 + step * (double)c, z[a], z[bnd], level, z[c], bisections);
        if (zc != zc) {
            status = -1;
        }
        z[c] = zc;
    }
    free(open_);
    return status;
}

/* mesh_nodes(params, centres, marks, cells, tol, a, b, out) -> number of bisection steps taken; -1 if a
 * node did not converge, -3 if the nodes x = a + (b - a) z written to ``out`` (x[0] = a, x[-1] = b) are
 * not strictly increasing (their rounding, ulp(x), reaches the smallest cell).
 *
 * The nodes z_i = phi^-1(t_i) for targets t uniform in pieces: piece j runs from marks[j] to marks[j+1] in
 * cells[j] cells (marks[0] = 0, marks[-1] = phi(1)); with a graded map each inner mark is phi(z_k) and its
 * node is z_k itself. Every node is accepted when |phi(z) - t| is below tol times its cell in t (or the
 * rounding level 16 eps phi(1)), or when the Newton correction is below two ulp of z (phi so steep that z
 * cannot resolve that level), or when its bracket has closed to adjacent doubles. Every MESH_STRIDE-th
 * node of a piece (an anchor) is found first, in order, by Newton's method inside [previous anchor, end
 * of the piece] from the second-order inverse Taylor step, bisecting when a step would leave the bracket;
 * the nodes between start from the cubic Hermite interpolant of z(t) through the anchors (slopes
 * 1/phi') and take Newton steps inside their anchors' interval, independently of each other; any left
 * after MESH_PASSES passes get the bracketed Newton of the anchors. */
static PyObject *
py_mesh_nodes(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("mesh_nodes", nargs, 8) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    MeshMap map;
    Py_ssize_t n_marks = -1, n = -1;
    if (mesh_arguments(&b, args, &map) < 0) {
        goto done;
    }
    const double *marks = vector(&b, args[2], &n_marks, 0, "marks");
    if (marks == NULL) {
        goto done;
    }
    const double *cells = input(&b, args[3], n_marks - 1, "cells");
    double tol = PyFloat_AsDouble(args[4]);
    if (cells == NULL || (tol == -1.0 && PyErr_Occurred())) {
        goto done;
    }
    double xa = PyFloat_AsDouble(args[5]), xb = PyFloat_AsDouble(args[6]);
    if (PyErr_Occurred()) {
        goto done;
    }
    double *x = vector(&b, args[7], &n, 1, "out");
    if (x == NULL) {
        goto done;
    }
    double *z = x;   /* z in place, then mapped to x */
    Py_ssize_t total_cells = 0;
    for (Py_ssize_t j = 0; j + 1 < n_marks; j++) {
        if (!(cells[j] >= 1.0)) {
            PyErr_SetString(PyExc_ValueError, "every piece of the mesh needs at least one cell");
            goto done;
        }
        total_cells += (Py_ssize_t)cells[j];
    }
    if (n_marks < 2 || total_cells != n - 1 || (map.graded && n_marks - 2 != map.m && n_marks != 2)) {
        PyErr_SetString(PyExc_ValueError, "mesh_nodes: the pieces do not match the nodes and points");
        goto done;
    }
    long bisections = 0;
    int failed = 0;
    Py_BEGIN_ALLOW_THREADS
    const double floor_ = 16.0 * DBL_EPSILON * marks[n_marks - 1];
    Py_ssize_t i = 0;
    z[0] = 0.0;
    for (Py_ssize_t j = 0; j + 1 < n_marks && !failed; j++) {
        Py_ssize_t count = (Py_ssize_t)cells[j];
        int last = j + 2 == n_marks;
        double z_end = last ? 1.0 : map.centres[j];   /* inner marks exist only for a graded map */
        double step = (marks[j + 1] - marks[j]) / (double)count;
        int status = mesh_piece(&map, z + i, count, marks[j], step, z_end, tol, floor_, &bisections);
        if (status < 0) {
            failed = status;
        }
        i += count;
    }
    if (!failed) {
        const double length = xb - xa;
        for (Py_ssize_t k = 0; k < n; k++) {
            x[k] = xa + length * z[k];
        }
        x[0] = xa;
        x[n - 1] = xb;
        for (Py_ssize_t k = 1; k < n && !failed; k++) {
            if (!(x[k] > x[k - 1])) {
                failed = -3;
            }
        }
    }
    Py_END_ALLOW_THREADS
    if (failed == -2) {
        PyErr_NoMemory();
        goto done;
    }
    result = PyLong_FromLong(failed ? (failed == -3 ? -3 : -1) : bisections);
done:
    release_all(&b);
    return result;
}

