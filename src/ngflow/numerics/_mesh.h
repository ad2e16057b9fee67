/* The clustered mesh of ngflow.numerics.mesh, compiled: the map phi, its derivatives and bounds, and the
 * inversion that places the nodes. Included by _ckernels.c (one translation unit: it uses that file's
 * buffer helpers), kept apart so that the mesh can be worked on by itself. */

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
    double slope, da, db, lb, di, eps, roots, offset, inv_roots;
    int has_a, has_b, graded;
    const double *centres;
    Py_ssize_t m;
} MeshMap;

static void
mesh_map_init(MeshMap *map, const double *p, const double *centres, Py_ssize_t m)
{
    map->slope = p[MESH_SLOPE]; map->da = p[MESH_DA]; map->db = p[MESH_DB]; map->lb = p[MESH_LB];
    map->di = p[MESH_DI]; map->eps = p[MESH_EPS]; map->roots = p[MESH_ROOTS]; map->offset = p[MESH_OFFSET];
    map->inv_roots = 1.0 / map->roots;
    map->has_a = map->da > 0.0; map->has_b = map->db > 0.0; map->graded = map->eps >= 0.0;
    map->centres = centres; map->m = m;
}

/* phi(z), with phi'(z) and phi''(z) in *d1 and *d2, in one pass that shares each term's roots and
 * reciprocals among the three. The interior points' terms at s = z - z_k: graded, density
 * 1/sqrt((|s| + e)(|s| + di)) = 1/(A B) (A = sqrt(|s| + e), B = sqrt(|s| + di)), integral
 * 2 sign(s) log((A + B) / (sqrt e + sqrt di)); smooth, density 1/sqrt(di^2 + s^2), integral asinh(s / di).
 * The logarithms are taken together, as the log of one quotient (walls' ratio (1 + z/da) / (1 + (1-z)/db) =
 * (da + z) db / ((db + 1 - z) da), the graded points' squared ratios): one log per evaluation instead of one
 * per term, with an absolute error of a few ulp of the quotient's log, far below the inversion's level
 * (16 eps phi(1)). At s = 0 (a graded point, always the end of a piece) phi'' is one-sided: the left-hand
 * one if ``left`` (the end of the piece before the point), else the right-hand one. */
static inline double
mesh_eval(const MeshMap *map, double z, int left, double *d1, double *d2)
{
    double out = map->slope * z + map->offset, num = 1.0, den = 1.0, d = map->slope, dd = 0.0;
    int logged = 0;
    if (map->has_a) {
        double p = map->da + z, ip = 1.0 / p;
        num = p;
        den = map->da;
        d += ip;
        dd -= ip * ip;
        logged = 1;
    }
    if (map->has_b) {
        double q = map->db + (1.0 - z), iq = 1.0 / q;
        num *= map->db;
        den *= q;
        d += iq;
        dd += iq * iq;
        out += map->lb;
        logged = 1;
    }
    for (Py_ssize_t k = 0; k < map->m; k++) {
        double s = z - map->centres[k];
        if (map->graded) {
            double a = fabs(s), u = a + map->eps, w = a + map->di, A = sqrt(u), B = sqrt(w);
            double r = (A + B) * map->inv_roots, r2 = r * r, ib = 1.0 / (A * B);
            double v = 0.5 * (u + w) * (ib * ib * ib);
            if (s > 0.0) {
                num *= r2;
            }
            else if (s < 0.0) {
                den *= r2;
            }
            d += ib;
            dd += (s < 0.0 || (s == 0.0 && left)) ? v : -v;
            logged = 1;
        }
        else {
            double q = map->di * map->di + s * s, ib = 1.0 / sqrt(q);
            out += asinh(s / map->di);
            d += ib;
            dd -= s * (ib * ib * ib);
        }
    }
    *d1 = d;
    *d2 = dd;
    return logged ? out + log(num / den) : out;
}

/* phi and phi' at n points at once (n <= MESH_BATCH), the same operations as mesh_eval in the same order (so
 * the same values), arranged as loops over the points with nothing carried between them: each term's
 * roots and reciprocals for all points, then the logs, so that the evaluations overlap (and the loops
 * without a call vectorise). */
#define MESH_BATCH 64
/* pieces of a mesh: one more than its interior points, of which mesh_build takes at most MESH_BATCH */
#define MESH_MAX_PIECES (MESH_BATCH + 1)
static void
mesh_eval_many(const MeshMap *map, const double *restrict z, Py_ssize_t n, double *restrict phi,
               double *restrict d1)
{
    double num[MESH_BATCH], den[MESH_BATCH];
    const double slope = map->slope, offset = map->offset, da = map->da, db = map->db, lb = map->lb;
    const int logged = map->has_a || map->has_b || (map->graded && map->m > 0);
    for (Py_ssize_t i = 0; i < n; i++) {
        phi[i] = slope * z[i] + offset;
        d1[i] = slope;
        num[i] = 1.0;
        den[i] = 1.0;
    }
    if (map->has_a) {
        for (Py_ssize_t i = 0; i < n; i++) {
            double p = da + z[i];
            num[i] = p;
            den[i] = da;
            d1[i] += 1.0 / p;
        }
    }
    if (map->has_b) {
        for (Py_ssize_t i = 0; i < n; i++) {
            double q = db + (1.0 - z[i]);
            num[i] *= db;
            den[i] *= q;
            d1[i] += 1.0 / q;
            phi[i] += lb;
        }
    }
    for (Py_ssize_t k = 0; k < map->m; k++) {
        const double zk = map->centres[k], di = map->di, e = map->eps, inv_roots = map->inv_roots;
        if (map->graded) {
            for (Py_ssize_t i = 0; i < n; i++) {
                double s = z[i] - zk, a = fabs(s), A = sqrt(a + e), B = sqrt(a + di);
                double r = (A + B) * inv_roots, r2 = r * r;
                double up = s > 0.0 ? r2 : 1.0, down = s < 0.0 ? r2 : 1.0;
                num[i] *= up;
                den[i] *= down;
                d1[i] += 1.0 / (A * B);
            }
        }
        else {
            for (Py_ssize_t i = 0; i < n; i++) {
                double s = z[i] - zk;
                phi[i] += asinh(s / di);
                d1[i] += 1.0 / sqrt(di * di + s * s);
            }
        }
    }
    if (logged) {
        for (Py_ssize_t i = 0; i < n; i++) {
            num[i] /= den[i];
        }
        for (Py_ssize_t i = 0; i < n; i++) {
            phi[i] += log(num[i]);
        }
    }
}

/* An upper bound of |phi''| on [z0, z1] (either order): the sum over phi's terms of each term's largest
 * |second derivative| there. Each wall term's is monotone in z; a graded point's falls with |z - z_k| on
 * either side; a smooth point's, |s| / (di^2 + s^2)^(3/2), peaks at |s| = di / sqrt(2). */
static inline double
mesh_d2bound(const MeshMap *map, double z0, double z1)
{
    double lo = z0 < z1 ? z0 : z1, hi = z0 < z1 ? z1 : z0, bound = 0.0;
    if (map->has_a) {
        double q = map->da + lo;
        bound += 1.0 / (q * q);
    }
    if (map->has_b) {
        double q = map->db + 1.0 - hi;
        bound += 1.0 / (q * q);
    }
    for (Py_ssize_t k = 0; k < map->m; k++) {
        double s0 = fabs(lo - map->centres[k]), s1 = fabs(hi - map->centres[k]);
        double near = (lo <= map->centres[k] && hi >= map->centres[k]) ? 0.0 : (s0 < s1 ? s0 : s1);
        double far = s0 < s1 ? s1 : s0;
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

#define MESH_MAXITER 200
/* The anchors (every S-th node of a piece, solved first, in order) are about MESH_SPAN apart in t, S at most
 * MESH_STRIDE_MAX cells: the map's terms vary on a scale of 1 in t (z ~ exp(t) off a wall), over which the
 * quintic Hermite interpolant of z(t) between anchors is then good to ~1e-7 of that scale (~1e-5 of a cell
 * at N = 2000), which one evaluation in the middle of each interval corrects to ~1e-6 of a cell. */
#define MESH_SPAN 0.42
#define MESH_STRIDE_MAX 64   /* <= MESH_BATCH + 1 */
/* The nodes between two anchors are the interpolant's (corrected, below) when the node nearest the middle
 * of their interval maps to within this fraction of a cell (in t) of its target; else each is solved. The
 * interpolant's error, tau^3 (1 - tau)^3 times z's sixth derivative, is largest there; the correction then
 * leaves ~1e-6 of a cell (at worst 3e-6 over tests/test_mesh.py's meshes, 7.6e-6 over 2,000 random ones,
 * each in its piece's cell), against 1e-13 for a solved node: a change in where the nodes sit, not in the
 * mesh's smoothness (the interpolant and its correction are C^2 across the anchors, as phi^-1 is), which
 * moved the solved stresses only at their rounding: S - S_y by <= 1e-10 of itself on figure 2's cases at
 * N = 250 ... 32000, its error against N = 32000 the same as with every node solved at every N (2e-11 at
 * N = 2000, 1e-7 at N = 250). */
#define MESH_INTERP_TOL 1e-4
/* Below this many nodes between two anchors (one, S = 2) the probe would be that node itself, costing what
 * solving it does. With two (S = 3, coarse meshes: 0.11 of t a cell at n = 250) the one evaluation places
 * both, where solving them took two and a bound of |phi''|: within 1.6e-8 of a cell over the tests' S = 3
 * pieces, 6.6e-6 over 3,000 random meshes; the solved stresses moved by <= 1e-12 of themselves. */
#define MESH_INTERP_MIN 2

/* Is phi(z) - t = f resolved: below the level, or a Newton correction below two ulp of z? */
static inline int
mesh_resolved(double f, double z, double d, double level)
{
    return fabs(f) <= level || fabs(f) <= 2.0 * DBL_EPSILON * fabs(z) * d;
}

/* phi(z) = t by Newton's method kept inside [lo, hi] (phi(lo) <= t <= phi(hi)), bisecting whenever a step
 * would leave it; from z. A step whose residual the bound of |phi''| between its ends puts below a quarter
 * of the level ends it without another evaluation (checked before the ulp and bracket exits). Returns z,
 * or NAN if MESH_MAXITER steps did not resolve it; *zp, *d2 get z' = 1/phi' and phi'' of the last evaluation
 * (within that step of the root; z' carried to the returned z if a step was taken after it). The step
 * multiplies by 1/phi', formed while the log of the evaluation is still being taken, and z' is carried
 * from it, so that no division lies on the chain from one anchor to the next (mesh_piece). */
static double
mesh_solve_node(const MeshMap *map, double t, double lo, double hi, double level, double z, long *bisections,
                double *zp, double *d2)
{
    if (!(z > lo && z < hi)) {
        z = 0.5 * (lo + hi);
    }
    for (int it = 0; it < MESH_MAXITER; it++) {
        double d, dd, f = mesh_eval(map, z, 0, &d, &dd) - t, r = 1.0 / d;
        *zp = r;
        *d2 = dd;
        if (fabs(f) <= level) {
            return z;
        }
        if (f < 0.0) {
            lo = z;
        }
        else {
            hi = z;
        }
        double step_z = f * r, next = z - step_z;
        /* phi(next) - t = phi''(xi) step^2 / 2 for some xi between z and next */
        if (next > lo && next < hi && 0.5 * mesh_d2bound(map, z, next) * step_z * step_z <= 0.25 * level) {
            *zp = 1.0 / (d - dd * step_z);   /* z' at next, phi' carried to it to first order (the anchors'
                                              * slopes feed the extrapolation to the next anchor, which
                                              * amplifies them) */
            return next;
        }
        /* the exits, after the certified step (which, even below an ulp, lands nearer): */
        if (mesh_resolved(f, z, d, level)) {
            return z;   /* the Newton correction is below two ulp of z */
        }
        if (hi - lo <= 2.0 * DBL_EPSILON * fmax(fabs(hi), 1e-300)) {
            return z;   /* the bracket has closed to adjacent doubles */
        }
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

/* The quintic Hermite interpolant of z(t) on [t0, t0 + h] through z0, z1 with slopes r = 1/phi' and second
 * derivatives -phi'' r^3 (z(t) the inverse of phi), as z0 + (z1 - z0) h5(tau) + the weights below times the
 * other basis functions at tau = (t - t0)/h; tau > 1 extrapolates. */
typedef struct {
    double z0, dz, s0, s1, c0, c1;
} MeshHermite;

static inline MeshHermite
mesh_hermite_init(double z0, double r0, double d20, double z1, double r1, double d21, double h)
{
    MeshHermite q;
    q.z0 = z0;
    q.dz = z1 - z0;
    q.s0 = h * r0;                           /* h z'(t0) */
    q.s1 = h * r1;
    q.c0 = -d20 * q.s0 * q.s0 * r0;          /* h^2 z''(t0) */
    q.c1 = -d21 * q.s1 * q.s1 * r1;
    return q;
}

/* the quintic Hermite basis at tau: the weights of z1 - z0, h z'(t0), h z'(t1), h^2 z''(t0), h^2 z''(t1) */
static inline void
mesh_hermite_basis(double tau, double *w5, double *w1, double *w4, double *w2, double *w3)
{
    double t2 = tau * tau, t3 = t2 * tau;
    *w5 = t3 * (10.0 + tau * (-15.0 + 6.0 * tau));                   /* value at 1 (at 0: 1 - w5) */
    *w1 = tau + t3 * (-6.0 + tau * (8.0 - 3.0 * tau));               /* slope at 0 */
    *w4 = t3 * (-4.0 + tau * (7.0 - 3.0 * tau));                     /* slope at 1 */
    *w2 = 0.5 * t2 * (1.0 + tau * (-3.0 + tau * (3.0 - tau)));       /* second derivative at 0 */
    *w3 = 0.5 * t3 * (1.0 + tau * (-2.0 + tau));                     /* second derivative at 1 */
}

static inline double
mesh_hermite_sum(const MeshHermite *q, double w5, double w1, double w4, double w2, double w3)
{
    return q->z0 + q->dz * w5 + (q->s0 * w1 + q->s1 * w4) + (q->c0 * w2 + q->c1 * w3);
}

static inline double
mesh_hermite(const MeshHermite *q, double tau)
{
    double w5, w1, w4, w2, w3;
    mesh_hermite_basis(tau, &w5, &w1, &w4, &w2, &w3);
    return mesh_hermite_sum(q, w5, w1, w4, w2, w3);
}

/* The k nodes strictly between anchors z[0] and z[k + 1] (targets t1 + step i, i = 0 .. k - 1) from their
 * interpolant's values zs, written to z[1..k] if accepted (returns 1; else 0, z[1..k] undefined): the node
 * nearest the middle (tau_p) is evaluated, and if it is within MESH_INTERP_TOL of a cell of its target, every
 * node moves by its Newton correction times bump(tau) / bump(tau_p), bump = tau^3 (1 - tau)^3, the shape
 * of the interpolant's leading error (which, vanishing with its first two derivatives at both anchors,
 * keeps the interpolant C^2); accepted if the nodes then increase strictly between the anchors. ``ratio``
 * holds bump(tau_i) / bump(tau_p) of a full interval, or is NULL (tau_i = (i + 1) / (k + 1), a piece's last
 * interval). The correction multiplies by 1/phi' and 1/bump(tau_p), formed beside the evaluation's log,
 * so that no division follows it on the way to the nodes. */
static int
mesh_interpolated(const MeshMap *map, double *z, const double *zs, Py_ssize_t k, const double *ratio,
                  double t1, double step)
{
    const Py_ssize_t p = k / 2;
    const double inv = 1.0 / (double)(k + 1), zp = zs[p];
    if (!(zp > z[0] && zp < z[k + 1])) {
        return 0;
    }
    double dp, ddp, fp = mesh_eval(map, zp, 0, &dp, &ddp) - (t1 + step * (double)p), rp = 1.0 / dp;
    if (!(fabs(fp) <= MESH_INTERP_TOL * step)) {
        return 0;
    }
    const double shift = -fp * rp;   /* the Newton correction at tau_p */
    if (ratio != NULL) {
        for (Py_ssize_t i = 0; i < k; i++) {
            z[1 + i] = zs[i] + shift * ratio[i];
        }
    }
    else {
        double tp = (double)(p + 1) * inv, bp = tp * (1.0 - tp), scale = shift * (1.0 / (bp * bp * bp));
        for (Py_ssize_t i = 0; i < k; i++) {
            double tau = (double)(i + 1) * inv, b = tau * (1.0 - tau);
            z[1 + i] = zs[i] + scale * (b * b * b);
        }
    }
    double ordered = 1.0;   /* a double flag (an int one does not vectorise), no early exit */
    for (Py_ssize_t i = 0; i <= k; i++) {
        ordered = z[i + 1] > z[i] ? ordered : 0.0;
    }
    return ordered != 0.0;
}

/* The nodes strictly between anchors z[a] and z[bnd] of a piece (their z' = 1/phi' in zp[0], zp[1], phi''
 * in d2[0], d2[1]): from the quintic Hermite interpolant of z(t) through the anchors,
 * corrected by one evaluation in the middle (mesh_interpolated); where that is not accepted, or next to a
 * graded point, or in intervals too short for it to pay, each node by one evaluation and one Newton step
 * certified by the bound of |phi''| over the anchors' interval, and the rare node that this does not place,
 * by the bracketed Newton. ``tau``, ``w5`` .. ``w3`` and ``ratio`` hold the interpolant's basis and
 * mesh_interpolated's bump ratios at the nodes of a full interval (stride cells). Returns 0, or -1 if a
 * node did not converge. */
static inline int
mesh_between(const MeshMap *map, double *z, Py_ssize_t a, Py_ssize_t bnd, Py_ssize_t count, Py_ssize_t stride,
             const double *zp, const double *d2, double t0, double step, int graded, double level,
             const double *tau, const double *w5, const double *w1, const double *w4, const double *w2,
             const double *w3, const double *ratio, long *bisections)
{
    if (bnd - a < 2) {
        return 0;
    }
    double z0 = z[a], z1 = z[bnd], h = step * (double)(bnd - a), inv = 1.0 / (double)(bnd - a);
    Py_ssize_t k = bnd - a - 1;
    double zs[MESH_BATCH], f[MESH_BATCH], d[MESH_BATCH];
    MeshHermite q = mesh_hermite_init(z0, zp[0], d2[0], z1, zp[1], d2[1], h);
    const int full = bnd - a == stride;
    if (full) {
        for (int i = 0; i < (int)k; i++) {
            zs[i] = mesh_hermite_sum(&q, w5[i], w1[i], w4[i], w2[i], w3[i]);
        }
    }
    else {   /* the last interval of the piece, shorter */
        for (int i = 0; i < (int)k; i++) {
            zs[i] = mesh_hermite(&q, (double)(i + 1) * inv);
        }
    }
    const int at_point = (a == 0 && (graded & 1)) || (bnd == count && (graded & 2));
    if (k >= MESH_INTERP_MIN && !at_point &&
        mesh_interpolated(map, z + a, zs, k, full ? ratio : NULL, t0 + step * (double)(a + 1), step)) {
        return 0;
    }
    for (int i = 0; i < (int)k; i++) {   /* the linear interpolant where zs leaves the interval */
        double zl = z0 + (z1 - z0) * (full ? tau[i] : (double)(i + 1) * inv), above = zs[i] > z0 ? zs[i] : zl;
        zs[i] = zs[i] < z1 ? above : zl;
    }
    double quarter = 0.25 * level / (0.5 * mesh_d2bound(map, z0, z1));
    mesh_eval_many(map, zs, k, f, d);
    for (Py_ssize_t i = 0; i < k; i++) {
        Py_ssize_t c = a + 1 + i;
        double t = t0 + step * (double)c, fc = f[i] - t;
        if (fabs(fc) <= level) {
            z[c] = zs[i];
            continue;
        }
        double step_z = fc / d[i], next = zs[i] - step_z;
        if (next > z0 && next < z1 && step_z * step_z <= quarter) {
            z[c] = next;   /* phi(next) - t = phi''(xi) step^2 / 2, xi in [z0, z1] */
            continue;
        }
        /* not even the ulp exit here: a start within ~3 ulp of z of its root would stop there, where an
         * evaluation at the step usually lands within the level */
        double dc, ddc, zc = mesh_solve_node(map, t, z0, z1, level, next, bisections, &dc, &ddc);
        if (zc != zc) {
            return -1;
        }
        z[c] = zc;
    }
    return 0;
}

/* The nodes of one piece: z[0] (its start) and z[count] = z_end (its end: a graded point, or 1) are known,
 * the targets between are t0 + step c; ``graded`` says which ends are graded points (bit 0 the start, bit 1
 * the end), where z(t) is not smooth on the anchors' scale: the intervals there are never interpolated.
 * ``work`` holds 2 (count / 2 + 2) doubles: the anchors' z' = 1/phi' and phi''. Returns 0, or -1 if a node
 * did not converge. */
static int
mesh_piece(const MeshMap *map, double *z, Py_ssize_t count, double t0, double step, double z_end, int graded,
           double tol, double floor_, long *bisections, double *work)
{
    const double level = fmax(tol * step, floor_);
    Py_ssize_t stride = (Py_ssize_t)(MESH_SPAN / step);
    stride = stride < 2 ? 2 : (stride > MESH_STRIDE_MAX ? MESH_STRIDE_MAX : stride);
    const Py_ssize_t n_anchor = (count + stride - 1) / stride + 1;   /* anchor j at min(j stride, count) */
    double *zp = work, *d2 = work + n_anchor, d1;
    /* the Hermite basis at the nodes of a full interval between anchors (the same tau for every one) */
    double tau_[MESH_STRIDE_MAX], w5_[MESH_STRIDE_MAX], w1_[MESH_STRIDE_MAX], w4_[MESH_STRIDE_MAX],
        w2_[MESH_STRIDE_MAX], w3_[MESH_STRIDE_MAX], ratio_[MESH_STRIDE_MAX];
    const double tp = (double)((stride - 1) / 2 + 1) / (double)stride, bp = tp * (1.0 - tp);
    const double inv_bump = 1.0 / (bp * bp * bp);   /* 1/bump(tau_p), tau_p mesh_interpolated's middle node */
    for (int i = 0; i + 1 < (int)stride; i++) {
        tau_[i] = (double)(i + 1) / (double)stride;
        mesh_hermite_basis(tau_[i], w5_ + i, w1_ + i, w4_ + i, w2_ + i, w3_ + i);
        double b = tau_[i] * (1.0 - tau_[i]);
        ratio_[i] = (b * b * b) * inv_bump;
    }
    /* The anchors, in order: each from the polynomial through z, z', z'' at the three before it,
     * extrapolated (or the quintic Hermite through two, or the second-order inverse Taylor step); after
     * anchor j, the nodes between anchors j - 2 and j - 1 (mesh_between), the last interval's after the
     * loop. Those do not feed the anchors and their inputs are ready (those between j - 1 and j would wait
     * on j), so the processor places them while anchor j's chain of dependent steps (its start needs
     * j - 1, each Newton step the evaluation before) waits on its latency, which placing all the anchors
     * first left bare. */
    mesh_eval(map, z[0], 0, &d1, d2);
    zp[0] = 1.0 / d1;
    for (Py_ssize_t j = 1; j < n_anchor; j++) {
        Py_ssize_t c = j * stride < count ? j * stride : count, prev = (j - 1) * stride;
        if (c == count) {   /* (the last anchor) */
            z[c] = z_end;
            mesh_eval(map, z_end, 1, &d1, d2 + j);
            zp[j] = 1.0 / d1;
        }
        else {
            double t = t0 + step * (double)c, start = NAN;
            if (j >= 3) {
                /* the degree-8 polynomial through z, h z', h^2 z'' at the three anchors before (h = their
                 * spacing in t, that of this one too), at the next: weights exact (z2 + sums of differences,
                 * so that they do not amplify the rounding of z); error ~1e-7 h of z' off a wall, where the
                 * quintic through two anchors leaves ~1e-4 h and a second evaluation */
                double h = step * (double)stride, z0 = z[c - 3 * stride], z1 = z[c - 2 * stride], z2 = z[prev];
                double r0 = zp[j - 3], r1 = zp[j - 2], r2 = zp[j - 1];
                double s0 = h * r0, s1 = h * r1, s2 = h * r2;
                double c0 = -d2[j - 3] * s0 * s0 * r0, c1 = -d2[j - 2] * s1 * s1 * r1;
                double c2 = -d2[j - 1] * s2 * s2 * r2;
                start = z2 + (122.5 * (z0 - z2) - 351.0 * (z1 - z2)) + (43.5 * s0 - 54.0 * s1 - 94.5 * s2)
                        + (4.5 * c0 - 54.0 * c1 + 13.5 * c2);
            }
            if (j == 1) {
                double dt = t - t0, r = zp[0];
                start = z[0] + dt * r - 0.5 * d2[0] * dt * dt * (r * r * r);
            }
            else if (!(start > z[prev] && start < z_end)) {   /* (near a graded point, where z(t) is not
                                                              * smooth on the anchors' scale) */
                Py_ssize_t pp = (j - 2) * stride;
                MeshHermite q = mesh_hermite_init(z[pp], zp[j - 2], d2[j - 2], z[prev], zp[j - 1], d2[j - 1],
                                                  step * (double)(prev - pp));
                start = mesh_hermite(&q, (double)(c - pp) / (double)(prev - pp));
            }
            double zc = mesh_solve_node(map, t, z[prev], z_end, level, start, bisections, zp + j, d2 + j);
            if (zc != zc) {
                return -1;
            }
            z[c] = zc;
        }
        if (j >= 2 && mesh_between(map, z, prev - stride, prev, count, stride, zp + j - 2, d2 + j - 2, t0, step,
                                   graded, level, tau_, w5_, w1_, w4_, w2_, w3_, ratio_, bisections) < 0) {
            return -1;
        }
    }
    const Py_ssize_t last = n_anchor - 1;   /* the last interval, after its anchors */
    if (mesh_between(map, z, (last - 1) * stride, count, count, stride, zp + last - 1, d2 + last - 1, t0, step,
                     graded, level, tau_, w5_, w1_, w4_, w2_, w3_, ratio_, bisections) < 0) {
        return -1;
    }
    return 0;
}

/* mesh_place: the nodes x = a + (b - a) z written to x[0..n) (x[0] = a, x[-1] = b); cells[j] >= 1, summing
 * to n - 1 (the caller's). Returns the number of bisection steps taken, -1 if a node did not converge, -3
 * if the nodes are not strictly increasing (their rounding, ulp(x), reaches the smallest cell), -4 out of
 * memory. Needs no GIL.
 *
 * The nodes z_i = phi^-1(t_i) for targets t uniform in pieces: piece j runs from marks[j] to marks[j+1] in
 * cells[j] cells (marks[0] = 0, marks[-1] = phi(1)); with a graded map each inner mark is phi(z_k) and its
 * node is z_k itself. A solved node is accepted when |phi(z) - t| is below tol times its cell in t (or the
 * rounding level 16 eps phi(1)), by its evaluation or by the bound |phi''| step^2 / 2 (below a quarter of
 * that) of the residual after a Newton step from an evaluated point; or when the Newton correction is below
 * two ulp of z (phi so steep that z cannot resolve that level), or when its bracket has closed to adjacent
 * doubles. The anchors of a piece (every S-th node, about MESH_SPAN apart in t) are solved in order, by
 * Newton's method inside [previous anchor, end of the piece] from the extrapolated interpolant through the
 * anchors before, bisecting when a step would leave the bracket. The nodes between (each interval's once
 * the anchor after the next is solved, so that they overlap that anchor's solve) are the quintic
 * Hermite interpolant of z(t) through the anchors (slopes 1/phi', second derivatives -phi''/phi'^3),
 * corrected by one evaluation in the middle of their interval when that is within MESH_INTERP_TOL of a cell
 * (mesh_interpolated); else they start from it, are evaluated together, and take one Newton step inside
 * their anchors' interval, certified by the bound of |phi''| over it; the few it leaves get the bracketed
 * Newton of the anchors. */
static long
mesh_place(const MeshMap *map, const double *marks, const Py_ssize_t *cells, Py_ssize_t n_marks, double tol,
           double xa, double xb, double *x, Py_ssize_t n)
{
    long bisections = 0;
    int failed = 0;
    double *work = malloc(sizeof(double) * (size_t)(n + 4));   /* every piece's anchors' phi', phi'' */
    if (work == NULL) {
        return -4;
    }
    double *z = x;   /* z in place, then mapped to x */
    const double floor_ = 16.0 * DBL_EPSILON * marks[n_marks - 1];
    Py_ssize_t i = 0;
    z[0] = 0.0;
    for (Py_ssize_t j = 0; j + 1 < n_marks && !failed; j++) {
        Py_ssize_t count = cells[j];
        int last = j + 2 == n_marks;
        double z_end = last ? 1.0 : map->centres[j];   /* inner marks exist only for a graded map */
        double step = (marks[j + 1] - marks[j]) / (double)count;
        int graded = (j > 0) | (last ? 0 : 2);   /* the inner marks are graded points */
        int status = mesh_piece(map, z + i, count, marks[j], step, z_end, graded, tol, floor_, &bisections,
                                work);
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
        double ordered = 1.0;   /* as in mesh_interpolated: a double flag, no early exit, so that it vectorises */
        for (Py_ssize_t k = 1; k < n; k++) {
            ordered = x[k] > x[k - 1] ? ordered : 0.0;
        }
        failed = ordered != 0.0 ? 0 : -3;
    }
    free(work);
    return failed ? (failed == -3 ? -3 : -1) : bisections;
}

/* The floats of a list (of ``low`` to ``high`` of them) into dst: their count, or -1 with a Python error. */
static Py_ssize_t
float_list(PyObject *obj, double *dst, Py_ssize_t low, Py_ssize_t high, const char *name)
{
    if (!PyList_Check(obj)) {
        PyErr_Format(PyExc_TypeError, "%s must be a list of floats", name);
        return -1;
    }
    Py_ssize_t count = PyList_GET_SIZE(obj);
    if (count < low || count > high) {
        PyErr_Format(PyExc_ValueError, "%s must hold %zd to %zd floats, got %zd", name, low, high, count);
        return -1;
    }
    for (Py_ssize_t i = 0; i < count; i++) {
        dst[i] = PyFloat_AsDouble(PyList_GET_ITEM(obj, i));
        if (dst[i] == -1.0 && PyErr_Occurred()) {
            return -1;
        }
    }
    return count;
}

/* mesh_build(params, centres, uniform_fraction, graded_pieces, tol, a, b, out) -> as mesh_place (-1, -3),
 * or -2 when the map has no clustering (the nodes are then uniform: the caller's linspace).
 *
 * ``params`` (MESH_SIZE) and ``centres`` (at most MESH_BATCH) are lists of floats.
 * The steps numerics.mesh.clustered_mesh documents, after its checks: with ``params`` holding every
 * MESH_* entry but the slope and the offset (zero there), phi(0) and phi(1) of the map without its uniform
 * part give the offset (phi(0) = 0) and the sum of the logs; the uniform part's slope is
 * uniform_fraction / (1 - uniform_fraction) times that sum; the targets are uniform in t = phi(z), in one
 * piece, or (graded_pieces, with centres) in pieces between the graded points phi(z_k), each given
 * floor(share) cells (at least one) and the cells left over by largest remainder (ties to the first
 * piece), any excess taken from the first largest piece; then mesh_place. */
static PyObject *
py_mesh_build(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("mesh_build", nargs, 8) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t m = -1, n = -1;
    double given[MESH_SIZE], centres[MESH_BATCH];
    if (float_list(args[0], given, MESH_SIZE, MESH_SIZE, "params") < 0 ||
        (m = float_list(args[1], centres, 0, MESH_BATCH, "centres")) < 0) {
        goto done;
    }
    double uf = PyFloat_AsDouble(args[2]);
    int pieces = PyObject_IsTrue(args[3]);
    double tol = PyFloat_AsDouble(args[4]), xa = PyFloat_AsDouble(args[5]), xb = PyFloat_AsDouble(args[6]);
    if (pieces < 0 || PyErr_Occurred()) {
        goto done;
    }
    double *x = vector(&b, args[7], &n, 1, "out");
    if (x == NULL) {
        goto done;
    }
    if (n < 2 || m + 1 > MESH_MAX_PIECES || m > MESH_BATCH) {
        PyErr_SetString(PyExc_ValueError, "mesh_build: at least 2 nodes and at most 64 interior points are needed");
        goto done;
    }
    double p[MESH_SIZE];
    memcpy(p, given, sizeof p);
    p[MESH_SLOPE] = 0.0;
    p[MESH_OFFSET] = 0.0;
    MeshMap map;
    mesh_map_init(&map, p, centres, m);
    const double ends[2] = {0.0, 1.0};
    double phi_ends[2], d_ends[2];
    mesh_eval_many(&map, ends, 2, phi_ends, d_ends);
    p[MESH_OFFSET] = -phi_ends[0];   /* phi(0) = 0: the points' terms at z = 0 cancel */
    const double logs = phi_ends[1] - phi_ends[0];
    if (logs == 0.0 || uf == 1.0) {
        result = PyLong_FromLong(-2);
        goto done;
    }
    const double slope = uf / (1.0 - uf) * logs;   /* = 1/ell in units of the length */
    p[MESH_SLOPE] = slope;
    const double total = logs + slope;
    mesh_map_init(&map, p, centres, m);
    double marks[MESH_MAX_PIECES + 1];
    Py_ssize_t cells[MESH_MAX_PIECES], n_marks;
    if (pieces && m > 0) {
        double d_marks[MESH_BATCH];
        marks[0] = 0.0;
        mesh_eval_many(&map, centres, m, marks + 1, d_marks);
        marks[m + 1] = total;
        n_marks = m + 2;
        double share[MESH_MAX_PIECES], gap[MESH_MAX_PIECES];
        Py_ssize_t sum = 0;
        for (Py_ssize_t j = 0; j + 1 < n_marks; j++) {
            share[j] = (marks[j + 1] - marks[j]) / total * (double)(n - 1);
            double f = floor(share[j]);
            cells[j] = f > 1.0 ? (Py_ssize_t)f : 1;
            gap[j] = (double)cells[j] - share[j];
            sum += cells[j];
        }
        /* the pieces in order of cells - share, ties in index order (a stable sort); the first n - 1 - sum
         * get one cell more */
        Py_ssize_t order[MESH_MAX_PIECES];
        for (Py_ssize_t j = 0; j + 1 < n_marks; j++) {
            Py_ssize_t k = j;
            while (k > 0 && gap[order[k - 1]] > gap[j]) {
                order[k] = order[k - 1];
                k--;
            }
            order[k] = j;
        }
        for (Py_ssize_t r = 0; r < n - 1 - sum && r < n_marks - 1; r++) {
            cells[order[r]] += 1;
        }
        sum = 0;
        for (Py_ssize_t j = 0; j + 1 < n_marks; j++) {
            sum += cells[j];
        }
        while (sum > n - 1) {   /* only when some piece needed its one cell more than its share */
            Py_ssize_t big = 0;
            for (Py_ssize_t j = 1; j + 1 < n_marks; j++) {
                big = cells[j] > cells[big] ? j : big;
            }
            cells[big] -= 1;
            sum -= 1;
        }
        for (Py_ssize_t j = 0; j + 1 < n_marks; j++) {
            if (cells[j] < 1) {   /* more pieces than cells */
                PyErr_SetString(PyExc_ValueError, "every piece of the mesh needs at least one cell");
                goto done;
            }
        }
    }
    else {
        marks[0] = 0.0;
        marks[1] = total;
        cells[0] = n - 1;
        n_marks = 2;
    }
    long placed;
    Py_BEGIN_ALLOW_THREADS
    placed = mesh_place(&map, marks, cells, n_marks, tol, xa, xb, x, n);
    Py_END_ALLOW_THREADS
    if (placed == -4) {
        PyErr_NoMemory();
        goto done;
    }
    result = PyLong_FromLong(placed);
done:
    release_all(&b);
    return result;
}
