/* Compiled kernels of ngflow's steady solver and quadrature (CPython API and the buffer protocol only).
 *
 * Built by setuptools at install time (setup.py), so that no process pays a JIT's import, cache-load or
 * compilation cost. The Python-level API lives in ngflow/numerics/_kernels.py and quadrature.py, which
 * allocate the outputs with NumPy and pass them here; every array argument must be a C-contiguous float64
 * vector (the wrappers convert anything else). Each loop runs with the GIL released and the module holds
 * no state, so threads may call any kernel concurrently.
 *
 * The floating-point operations follow the former numba kernels in the same order, but for the mesh
 * weights (compact, derivative and quadrature), which multiply by reciprocals formed once a cell where
 * those divided: they differ from the formulas in rounding only. setup.py turns off FMA contraction, so
 * results are bit-for-bit the same on every platform.
 */

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* the material law's loops, generated from ngflow/rheology/laws.py (see ngflow.numerics._lawgen) */
#include "_law_generated.h"

#if defined(_MSC_VER) && !defined(__clang__)
#define restrict __restrict   /* MSVC spells C99's restrict this way */
#endif

/* layout of the boundary-data vector ``bc`` of iterate(); exported to Python as module constants */
enum {
    BC_DIRICHLET_A = 0, BC_DIRICHLET_B = 1,
    BC_VALUE_A = 2, BC_VALUE_B = 3,     /* u at a Dirichlet end */
    BC_DVALUE_A = 4, BC_DVALUE_B = 5,   /* du/dS at a Dirichlet end */
    BC_NEUMANN_A = 6,                   /* 6, 7, 8: compact zero-flux weights at a */
    BC_NEUMANN_B = 9,                   /* 9, 10, 11: at b */
    BC_H_A = 12, BC_H_B = 13,           /* first and last cell */
    BC_BETA_A = 14, BC_BETA_B = 15,     /* J'/(2J) at the ends */
    BC_SIZE = 16
};

/* layout of the steady operator's data, one vector that steady_operator writes and a drive level reads:
 * OP_FULL_ROWS rows of n values, OP_INNER_ROWS rows of n - 2, the two ends' one-sided first-derivative
 * weights (3 each), then the drive iterate's boundary data template (BC_SIZE); exported to Python */
enum { OP_SQRT_J = 0, OP_LIOUVILLE, OP_BETA, OP_PHI, OP_WM, OP_W0, OP_WP, OP_QUAD, OP_FULL_ROWS };
enum { OP_WL = 0, OP_WD, OP_WU, OP_DL0, OP_D0, OP_DU0, OP_HM, OP_HP, OP_INNER_ROWS };
enum { OP_ENDS_SIZE = 6 };
#define OP_SIZE(n) (OP_FULL_ROWS * (n) + OP_INNER_ROWS * ((n) - 2) + OP_ENDS_SIZE + BC_SIZE)
#define OP_FULL(data, n, row) ((data) + (row) * (n))
#define OP_INNER(data, n, row) ((data) + OP_FULL_ROWS * (n) + (row) * ((n) - 2))
#define OP_ENDS(data, n) ((data) + OP_FULL_ROWS * (n) + OP_INNER_ROWS * ((n) - 2))
#define OP_BC(data, n) (OP_ENDS(data, n) + OP_ENDS_SIZE)

/* rows of a drive level's S-independent block, (LEVEL_ROWS x n), that level_arrays writes */
enum { LEVEL_SPEED_WEIGHTS = 0, LEVEL_CU, LEVEL_LOCAL_WEIGHTS, LEVEL_SHAPE_REL, LEVEL_SHAPE_DEV, LEVEL_ROWS };

/* rows of a steady solution's block of fields, (FIELD_ROWS x n), that steady_fields writes */
enum {
    FIELD_MU = 0, FIELD_FLUIDITY, FIELD_LOCAL_FLUIDITY, FIELD_SHEAR_RATE, FIELD_INERTIAL, FIELD_VELOCITY, FIELD_ROWS
};

/* ------------------------------------------------------------------------------------------------------ */
/* argument handling                                                                                      */

#define MAX_BUFFERS 32

/* Buffers acquired by one call, released together whatever the outcome. */
typedef struct {
    Py_buffer views[MAX_BUFFERS];
    int count;
} Buffers;

static void
release_all(Buffers *b)
{
    for (int i = 0; i < b->count; i++) {
        PyBuffer_Release(&b->views[i]);
    }
    b->count = 0;
}

static int
is_float64_format(const char *f)
{
    /* native-order double: NumPy reports "d"; "@d" and "=d" mean the same here */
    if (f == NULL) {
        return 0;
    }
    if (f[0] == '@' || f[0] == '=') {
        f++;
    }
    return f[0] == 'd' && f[1] == '\0';
}

/* The data of a 1-D C-contiguous float64 buffer of length *n (any length if *n < 0, which is then set).
 * A wrong kind of object raises TypeError (the wrappers convert and retry); a wrong length ValueError. */
static double *
vector(Buffers *b, PyObject *obj, Py_ssize_t *n, int writable, const char *name)
{
    if (b->count >= MAX_BUFFERS) {
        PyErr_SetString(PyExc_SystemError, "_ckernels: too many buffers");
        return NULL;
    }
    Py_buffer *v = &b->views[b->count];
    int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
    if (PyObject_GetBuffer(obj, v, flags) < 0) {
        PyErr_Clear();
        PyErr_Format(PyExc_TypeError, "%s must be a %sC-contiguous float64 vector, got %.100s", name,
                     writable ? "writable " : "", Py_TYPE(obj)->tp_name);
        return NULL;
    }
    b->count++;
    if (v->ndim != 1 || v->itemsize != (Py_ssize_t)sizeof(double) || !is_float64_format(v->format)) {
        PyErr_Format(PyExc_TypeError, "%s must be a C-contiguous float64 vector", name);
        return NULL;
    }
    if (*n >= 0 && v->shape[0] != *n) {
        PyErr_Format(PyExc_ValueError, "%s has length %zd, expected %zd", name, v->shape[0], *n);
        return NULL;
    }
    *n = v->shape[0];
    return (double *)v->buf;
}

static const double *
input(Buffers *b, PyObject *obj, Py_ssize_t n, const char *name)
{
    return vector(b, obj, &n, 0, name);
}

static double *
output(Buffers *b, PyObject *obj, Py_ssize_t n, const char *name)
{
    return vector(b, obj, &n, 1, name);
}

/* A C-contiguous float64 block of ``count`` doubles (any shape), read as flat memory; writable or not. */
static double *
any_block(Buffers *b, PyObject *obj, Py_ssize_t count, int writable, const char *what)
{
    if (b->count >= MAX_BUFFERS) {
        PyErr_SetString(PyExc_SystemError, "_ckernels: too many buffers");
        return NULL;
    }
    Py_buffer *v = &b->views[b->count];
    if (PyObject_GetBuffer(obj, v, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0)) < 0) {
        return NULL;
    }
    b->count++;
    if (v->len != count * (Py_ssize_t)sizeof(double) || !is_float64_format(v->format)) {
        PyErr_Format(PyExc_ValueError, "%s must be a %sfloat64 block of %zd values", what,
                     writable ? "writable " : "", count);
        return NULL;
    }
    return v->buf;
}

/* A writable C-contiguous float64 block of ``count`` doubles (any shape), read as flat memory. */
static double *
block(Buffers *b, PyObject *obj, Py_ssize_t count, const char *what)
{
    return any_block(b, obj, count, 1, what);
}

static int
check_nargs(const char *fname, Py_ssize_t nargs, Py_ssize_t expected)
{
    if (nargs != expected) {
        PyErr_Format(PyExc_TypeError, "%s() takes %zd arguments (%zd given)", fname, expected, nargs);
        return -1;
    }
    return 0;
}

static int
check_nodes(Py_ssize_t n)
{
    if (n < 3) {
        PyErr_Format(PyExc_ValueError, "at least 3 nodes are needed, got %zd", n);
        return -1;
    }
    return 0;
}

/* 1 if every entry of a[0..n) is finite: zero times a finite double is a zero, times an infinity or a NaN
 * it is NaN, and NaN times anything stays NaN, so products of zero and the entries are NaN exactly when one
 * of them is not finite. FINITE_LANES independent products, so that the loop vectorises and no product waits
 * on the one before: one multiply a vector of entries (the exponent-field test, integer and, add and or,
 * took three operations, 1.6 x the time; a compare-and-select form ran at one vector per three cycles). */
enum { FINITE_LANES = 16 };

static int
all_finite(const double *restrict a, Py_ssize_t n)
{
    double p[FINITE_LANES];
    for (int j = 0; j < FINITE_LANES; j++) {
        p[j] = 0.0;
    }
    Py_ssize_t i = 0;
    for (; i + FINITE_LANES <= n; i += FINITE_LANES) {
        for (int j = 0; j < FINITE_LANES; j++) {
            p[j] *= a[i + j];
        }
    }
    for (; i < n; i++) {
        p[0] *= a[i];
    }
    double any = 0.0;   /* the lanes are zeros or NaN: their sum is NaN exactly when one is */
    for (int j = 0; j < FINITE_LANES; j++) {
        any += p[j];
    }
    return any == any;
}

/* ------------------------------------------------------------------------------------------------------ */
/* tridiagonal solves                                                                                     */

/* Rows dl[i] u[i-1] + d[i] u[i] + du[i] u[i+1] = r[i], diagonally dominant, so no pivoting is needed.
 *
 * Thomas's algorithm is one sequential chain of divisions, which bounds it at ~30 cycles a row whatever the
 * flop count. Here the elimination runs from both ends at once ("twisted" or burn-at-both-ends
 * factorisation: rows 0..k-1 downward, rows n-1..k+1 upward, row k = (n-1)/2 last), two independent chains
 * the processor overlaps, and the pivots come from the division-free continuant recurrence
 *     theta_i = d_i theta_{i-1} - dl_i du_{i-1} theta_{i-2},   pivot_i = theta_i / theta_{i-1},
 * whose chain is one multiply and one subtract; the divisions leave the chain. theta grows like the product
 * of the pivots, so it is rescaled by exact powers of two whenever it leaves [2**-400, 2**400]; should one
 * step leave [2**-1000, 2**1000] (a pivot beyond 2**+-600) the factorisation is redone with the plain
 * division recurrence (twisted_division), same layout. Together 3x faster than Thomas at N = 2000.
 *
 * Layout on return, which resolve() reads: d[i] = 1/pivot_i for every row; every row but k is divided by
 * its pivot (dl[i], du[i] scaled); row k keeps dl[k], du[k]. Needs n >= 3. */

#define THETA_LO 0x1p-400
#define THETA_HI 0x1p400
#define THETA_MIN 0x1p-1000
#define THETA_MAX 0x1p1000

/* 2**-e for |t| in [2**e, 2**(e+1)), t normal: an exact rescaling factor */
static inline double
pow2_inverse(double t)
{
    uint64_t bits;
    memcpy(&bits, &t, sizeof bits);
    uint64_t e = (bits >> 52) & 0x7ff;
    bits = (2046 - e) << 52;
    double s;
    memcpy(&s, &bits, sizeof s);
    return s;
}

#define RESCALE(t, tm)                                                                                 \
    do {                                                                                               \
        double at_ = fabs(t);                                                                          \
        if (!(at_ > THETA_LO && at_ < THETA_HI)) {                                                     \
            bad |= !(at_ > THETA_MIN && at_ < THETA_MAX);                                              \
            double s_ = pow2_inverse(t);                                                               \
            t *= s_;                                                                                   \
            tm *= s_;                                                                                  \
        }                                                                                              \
    } while (0)

/* Forward sweeps and row k, shared by the two pivot recurrences (``continuant`` is a constant at each call
 * site, so the compiler specialises). y and w are the forward-substituted values from the top and bottom;
 * returns -1 if the continuant left its range (nothing usable then), else 0. */
static inline int
twisted(Py_ssize_t n, double *dl, double *d, double *du, const double *r, double *u, const int continuant)
{
    const Py_ssize_t k = (n - 1) / 2;
    int bad = 0;
    /* top: theta_{-1} = 1, theta_0 = d_0 (continuant), or the normalised super-diagonal cpm (division) */
    double ta_m = 1.0, ta = d[0], inv = 1.0 / d[0];
    double duo = du[0], cpm = du[0] * inv;
    d[0] = inv;
    du[0] = cpm;
    double y = r[0] * inv;
    u[0] = y;
    /* bottom, mirrored */
    double tb_m = 1.0, tb = d[n - 1], invb = 1.0 / d[n - 1];
    double dlo = dl[n - 1], cqm = dl[n - 1] * invb;
    d[n - 1] = invb;
    dl[n - 1] = cqm;
    double w = r[n - 1] * invb;
    u[n - 1] = w;
    if (continuant) {   /* theta_0 itself must lie in range (a subnormal d[0] would lose digits unseen) */
        RESCALE(ta, ta_m);
        RESCALE(tb, tb_m);
    }

#define TOP_STEP(i)                                                                                    \
    do {                                                                                               \
        double dli = dl[i], dui = du[i];                                                               \
        if (continuant) {                                                                              \
            double tn = d[i] * ta - (dli * duo) * ta_m;                                                \
            inv = ta / tn;                                                                             \
            ta_m = ta;                                                                                 \
            ta = tn;                                                                                   \
            RESCALE(ta, ta_m);                                                                         \
            duo = dui;                                                                                 \
        }                                                                                              \
        else {                                                                                         \
            inv = 1.0 / (d[i] - dli * cpm);                                                            \
        }                                                                                              \
        double b = dli * inv;                                                                          \
        cpm = dui * inv;                                                                               \
        d[i] = inv;                                                                                    \
        dl[i] = b;                                                                                     \
        du[i] = cpm;                                                                                   \
        y = r[i] * inv - b * y;                                                                        \
        u[i] = y;                                                                                      \
    } while (0)
#define BOTTOM_STEP(j)                                                                                 \
    do {                                                                                               \
        double dlj = dl[j], duj = du[j];                                                               \
        if (continuant) {                                                                              \
            double tn = d[j] * tb - (duj * dlo) * tb_m;                                                \
            invb = tb / tn;                                                                            \
            tb_m = tb;                                                                                 \
            tb = tn;                                                                                   \
            RESCALE(tb, tb_m);                                                                         \
            dlo = dlj;                                                                                 \
        }                                                                                              \
        else {                                                                                         \
            invb = 1.0 / (d[j] - duj * cqm);                                                           \
        }                                                                                              \
        double b = duj * invb;                                                                         \
        cqm = dlj * invb;                                                                              \
        d[j] = invb;                                                                                   \
        du[j] = b;                                                                                     \
        dl[j] = cqm;                                                                                   \
        w = r[j] * invb - b * w;                                                                       \
        u[j] = w;                                                                                      \
    } while (0)

    /* top rows 1..k-1 and bottom rows n-2..k+1 in lockstep; for even n the bottom has one row more */
    Py_ssize_t i = 1, j = n - 2;
    for (; i < k; i++, j--) {
        TOP_STEP(i);
        BOTTOM_STEP(j);
    }
    for (; j > k; j--) {
        BOTTOM_STEP(j);
    }
#undef TOP_STEP
#undef BOTTOM_STEP
    if (bad) {
        return -1;
    }
    /* row k, with u[k-1] = y - cp u[k] from above and u[k+1] = w - cq u[k] from below */
    double ig = 1.0 / (d[k] - dl[k] * du[k - 1] - du[k] * dl[k + 1]);
    d[k] = ig;
    u[k] = (r[k] - dl[k] * y - du[k] * w) * ig;
    return 0;
}

/* Back substitution outward from row k; returns cu @ u when cu is given (summed along the two sweeps,
 * where the additions overlap the substitution chains). */
static inline double
back_substitute(Py_ssize_t n, const double *dl, const double *du, double *u, const double *cu)
{
    const Py_ssize_t k = (n - 1) / 2;
    double ua = u[k], ub = u[k], sa = 0.0, sb = 0.0;
    Py_ssize_t i = k - 1, j = k + 1;
    for (; i >= 0; i--, j++) {   /* k rows above, n - 1 - k >= k below */
        ua = u[i] - du[i] * ua;
        ub = u[j] - dl[j] * ub;
        u[i] = ua;
        u[j] = ub;
        if (cu != NULL) {
            sa += cu[i] * ua;
            sb += cu[j] * ub;
        }
    }
    for (; j < n; j++) {
        ub = u[j] - dl[j] * ub;
        u[j] = ub;
        if (cu != NULL) {
            sb += cu[j] * ub;
        }
    }
    return cu != NULL ? (sa + cu[k] * u[k]) + sb : 0.0;
}

/* Factor and solve in place (layout above); returns cu @ u if cu is given. ``restore`` is called to
 * rebuild dl, d, du, r before the division fallback, which the continuant's failure needs (rare: pivots
 * beyond 2**+-600). Returns -1 if restore fails (no memory). */
typedef int (*Restore)(void *ctx);

static int
factor_solve(Py_ssize_t n, double *dl, double *d, double *du, double *r, double *u, const double *cu,
             Restore restore, void *ctx, double *dot)
{
    if (twisted(n, dl, d, du, r, u, 1) < 0) {
        if (restore(ctx) < 0) {
            return -1;
        }
        twisted(n, dl, d, du, r, u, 0);
    }
    *dot = back_substitute(n, dl, du, u, cu);
    return 0;
}

/* A further right-hand side with the factors left by factor_solve(); ``u`` may be ``r``. */
static double
resolve(Py_ssize_t n, const double *dl, const double *d, const double *du, const double *r, double *u,
        const double *cu)
{
    const Py_ssize_t k = (n - 1) / 2;
    double y = r[0] * d[0], w = r[n - 1] * d[n - 1];
    u[0] = y;
    u[n - 1] = w;
    Py_ssize_t i = 1, j = n - 2;
    for (; i < k; i++, j--) {
        y = r[i] * d[i] - dl[i] * y;
        w = r[j] * d[j] - du[j] * w;
        u[i] = y;
        u[j] = w;
    }
    for (; j > k; j--) {
        w = r[j] * d[j] - du[j] * w;
        u[j] = w;
    }
    u[k] = (r[k] - dl[k] * y - du[k] * w) * d[k];
    return back_substitute(n, dl, du, u, cu);
}

/* ------------------------------------------------------------------------------------------------------ */
/* one drive iterate                                                                                      */

typedef struct {
    Py_ssize_t n;
    const double *k, *dk, *gl, *dgl, *shape, *sqrt_j, *liouville;
    const double *wl, *wd, *wu, *dl0, *d0, *du0, *bc, *cu;
    double s;
    int derivative;
    double *u;
    double speed, dspeed;
} Iterate;

/* Q = k - c and G = k g_loc sqrt J at node i (locals named as the fields, restrict-qualified) */
#define Q(i) (k[i] - lv[i])
#define G(i) (k[i] * gl[i] * sj[i])
/* the sensitivity source Q_S u - G_S at node i */
#define FS(i) (dk[i] * shape[i] * u[i] - (dk[i] * gl[i] + k[i] * dgl[i]) * shape[i] * sj[i])

/* Rows of the compact scheme for u'' = Q u - G into dl, d, du, r; returns the zero-flux eliminations. */
static void
assemble(const Iterate *a, double *restrict dl, double *restrict d, double *restrict du, double *restrict r,
         double *lam)
{
    /* restrict: the outputs are scratch, so the compiler may keep the loads in registers and vectorise */
    const Py_ssize_t n = a->n, m = n - 1;
    const double *restrict k = a->k, *restrict lv = a->liouville, *restrict gl = a->gl;
    const double *restrict sj = a->sqrt_j, *restrict bc = a->bc;
    const double *restrict wl = a->wl, *restrict wd = a->wd, *restrict wu = a->wu;
    const double *restrict dl0 = a->dl0, *restrict d0 = a->d0, *restrict du0 = a->du0;
    for (Py_ssize_t i = 1; i < m; i++) {
        Py_ssize_t j = i - 1;
        dl[i] = dl0[j] - wl[j] * Q(i - 1);
        d[i] = d0[j] - wd[j] * Q(i);
        du[i] = du0[j] - wu[j] * Q(i + 1);
        r[i] = -(wl[j] * G(i - 1) + wd[j] * G(i) + wu[j] * G(i + 1));
    }
    /* the ends; a zero-flux end's closure couples three nodes, and the third is eliminated with the
     * neighbouring row (lam[0], lam[1]), which the sensitivity right-hand side repeats */
    lam[0] = lam[1] = 0.0;
    dl[0] = 0.0;
    if (bc[BC_DIRICHLET_A] > 0.5) {
        d[0] = 1.0;
        du[0] = 0.0;
        r[0] = bc[BC_VALUE_A];
    }
    else {
        double wa = bc[BC_NEUMANN_A], wb = bc[BC_NEUMANN_A + 1], wc = bc[BC_NEUMANN_A + 2];
        double c0 = -1.0 - bc[BC_H_A] * bc[BC_BETA_A] - wa * Q(0);   /* zero flux: u' = beta u */
        double c1 = 1.0 - wb * Q(1);
        double c2 = -wc * Q(2);
        double r0 = -(wa * G(0) + wb * G(1) + wc * G(2));
        double lam_a = c2 / du[1];
        d[0] = c0 - lam_a * dl[1];
        du[0] = c1 - lam_a * d[1];
        r[0] = r0 - lam_a * r[1];
        lam[0] = lam_a;
    }
    du[m] = 0.0;   /* not part of the matrix */
    if (bc[BC_DIRICHLET_B] > 0.5) {
        d[m] = 1.0;
        dl[m] = 0.0;
        r[m] = bc[BC_VALUE_B];
    }
    else {
        double wa = bc[BC_NEUMANN_B], wb = bc[BC_NEUMANN_B + 1], wc = bc[BC_NEUMANN_B + 2];
        double c0 = -1.0 + bc[BC_H_B] * bc[BC_BETA_B] - wa * Q(m);
        double c1 = 1.0 - wb * Q(m - 1);
        double c2 = -wc * Q(m - 2);
        double r0 = -(wa * G(m) + wb * G(m - 1) + wc * G(m - 2));
        double lam_b = c2 / dl[m - 1];
        d[m] = c0 - lam_b * du[m - 1];
        dl[m] = c1 - lam_b * d[m - 1];
        r[m] = r0 - lam_b * r[m - 1];
        lam[1] = lam_b;
    }
}

typedef struct {
    const Iterate *a;
    double *work, *lam;
} Rows;

static int
reassemble(void *ctx)
{
    Rows *rows = ctx;
    Py_ssize_t n = rows->a->n;
    assemble(rows->a, rows->work, rows->work + n, rows->work + 2 * n, rows->work + 3 * n, rows->lam);
    return 0;
}

/* The sensitivity source fs = Q_S u - G_S at every node, and the interior rows' right-hand sides
 * r[i] = wl fs[i-1] + wd fs[i] + wu fs[i+1] (restrict parameters, so that both loops vectorise) */
static void
sensitivity_rows(Py_ssize_t n, const double *restrict k, const double *restrict dk, const double *restrict gl,
                 const double *restrict dgl, const double *restrict shape, const double *restrict sj,
                 const double *restrict u, const double *restrict wl, const double *restrict wd,
                 const double *restrict wu, double *restrict fs, double *restrict r)
{
    for (Py_ssize_t i = 0; i < n; i++) {
        fs[i] = FS(i);
    }
    for (Py_ssize_t i = 1; i < n - 1; i++) {
        Py_ssize_t j = i - 1;
        r[i] = wl[j] * fs[i - 1] + wd[j] * fs[i] + wu[j] * fs[i + 1];
    }
}

/* Returns 0, or -1 if scratch memory could not be had. Runs without the GIL. */
static int
iterate_core(Iterate *a)
{
    const Py_ssize_t n = a->n, m = n - 1;
    const double *restrict bc = a->bc, *restrict wl = a->wl, *restrict wd = a->wd, *restrict wu = a->wu;
    const double *restrict k = a->k, *restrict dk = a->dk, *restrict gl = a->gl, *restrict dgl = a->dgl;
    const double *restrict shape = a->shape, *restrict sj = a->sqrt_j;
    double *u = a->u;
    double *work = malloc((a->derivative ? 5 : 4) * (size_t)n * sizeof(double));
    if (work == NULL) {
        return -1;
    }
    double *dl = work, *d = work + n, *du = work + 2 * n, *r = work + 3 * n;
    double lam[2], dot;
    Rows rows = {a, work, lam};
    assemble(a, dl, d, du, r, lam);
    factor_solve(n, dl, d, du, r, u, a->cu, reassemble, &rows, &dot);   /* dl, d, du: the factors now */
    double speed = dot * a->s;
    a->speed = speed;
    if (!a->derivative) {
        a->dspeed = NAN;
        free(work);
        return 0;
    }

    /* sensitivity: A u_S = W (Q_S u - G_S), the same weights and eliminations as the rows; the source
     * Q_S u - G_S at every node first (in a fifth scratch block: dl, d, du hold the factors now), then
     * the rows */
    double *fs = work + 4 * n;
    sensitivity_rows(n, k, dk, gl, dgl, shape, sj, u, wl, wd, wu, fs, r);
    if (bc[BC_DIRICHLET_A] > 0.5) {
        r[0] = bc[BC_DVALUE_A];
    }
    else {
        r[0] = (bc[BC_NEUMANN_A] * fs[0] + bc[BC_NEUMANN_A + 1] * fs[1] + bc[BC_NEUMANN_A + 2] * fs[2]
                - lam[0] * r[1]);
    }
    if (bc[BC_DIRICHLET_B] > 0.5) {
        r[m] = bc[BC_DVALUE_B];
    }
    else {
        r[m] = (bc[BC_NEUMANN_B] * fs[m] + bc[BC_NEUMANN_B + 1] * fs[m - 1] + bc[BC_NEUMANN_B + 2] * fs[m - 2]
                - lam[1] * r[m - 1]);
    }
    dot = resolve(n, dl, d, du, r, r, a->cu);
    a->dspeed = speed / a->s + a->s * dot;
    free(work);
    return 0;
}

#undef Q
#undef G
#undef FS

static PyObject *
py_iterate(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *names[] = {"k", "dk", "gl", "dgl", "shape", "sqrt_j", "liouville", "wl", "wd", "wu",
                                  "dl0", "d0", "du0", "bc", "cu"};
    if (check_nargs("iterate", nargs, 18) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    Iterate a;
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    a.k = vector(&b, args[0], &n, 0, names[0]);
    if (a.k == NULL || check_nodes(n) < 0) {
        goto done;
    }
    a.n = n;
    const double **full[] = {&a.dk, &a.gl, &a.dgl, &a.shape, &a.sqrt_j, &a.liouville};
    for (int i = 0; i < 6; i++) {
        if ((*full[i] = input(&b, args[1 + i], n, names[1 + i])) == NULL) {
            goto done;
        }
    }
    const double **inner[] = {&a.wl, &a.wd, &a.wu, &a.dl0, &a.d0, &a.du0};
    for (int i = 0; i < 6; i++) {
        if ((*inner[i] = input(&b, args[7 + i], n - 2, names[7 + i])) == NULL) {
            goto done;
        }
    }
    if ((a.bc = input(&b, args[13], BC_SIZE, names[13])) == NULL ||
        (a.cu = input(&b, args[14], n, names[14])) == NULL) {
        goto done;
    }
    a.s = PyFloat_AsDouble(args[15]);
    if (a.s == -1.0 && PyErr_Occurred()) {
        goto done;
    }
    if ((a.derivative = PyObject_IsTrue(args[16])) < 0) {
        goto done;
    }
    if ((a.u = output(&b, args[17], n, "out")) == NULL) {
        goto done;
    }
    int status;
    Py_BEGIN_ALLOW_THREADS
    status = iterate_core(&a);
    Py_END_ALLOW_THREADS
    if (status < 0) {
        PyErr_NoMemory();
        goto done;
    }
    result = Py_BuildValue("(Odd)", args[17], a.speed, a.dspeed);
done:
    release_all(&b);
    return result;
}

/* the generated law's table entry named by a Python int */
static int
law_index(PyObject *obj, const LawKernel **kernel)
{
    long index = PyLong_AsLong(obj);
    if (index == -1 && PyErr_Occurred()) {
        return -1;
    }
    if (index < 0 || index >= LAW_NKERNELS * LAW_NVARIANTS) {
        PyErr_Format(PyExc_ValueError, "law kernel index must be in [0, %d), got %ld",
                     LAW_NKERNELS * LAW_NVARIANTS, index);
        return -1;
    }
    *kernel = &LAW_TABLE[index];
    return 0;
}

/* ------------------------------------------------------------------------------------------------------ */
/* weights blended toward second order where the mesh under-resolves xi (the operator's M-matrix guard)  */

/* The interior weights for 1/xi^2 = k: the compact ones if k_max * guard <= limit (k >= Q = k - c, so a
 * cheap sufficient test), else blended row by row, theta = min(1, limit / max(load, 1e-300)) with
 * load = max(wl q[i-1] h-, wu q[i+1] h+), toward the second-order scheme: theta wl,
 * theta wd + (1 - theta)(h+ + h-)/2, theta wu. Writes the blend into bl, bd, bu and returns the number of
 * blended rows, or 0 with nothing written (the caller keeps wl, wd, wu). NaN in k blends every row. */
static Py_ssize_t
blend_core(Py_ssize_t n, const double *restrict k, const double *restrict lv, const double *restrict wl,
           const double *restrict wd, const double *restrict wu, const double *restrict hm,
           const double *restrict hp, double guard, double limit, double *restrict bl, double *restrict bd,
           double *restrict bu)
{
    /* max(k) guard <= limit, tested node by node (the same test: multiplying by guard >= 0 is monotone
     * under rounding, and a NaN fails it either way) with a flag as a select, so that the loop vectorises */
    double exceeds = 0.0;
    for (Py_ssize_t i = 0; i < n; i++) {
        exceeds = k[i] * guard <= limit ? exceeds : 1.0;
    }
    if (exceeds == 0.0) {
        return 0;
    }
    Py_ssize_t count = 0;
    for (Py_ssize_t j = 0; j < n - 2; j++) {
        double lo = wl[j] * (k[j] - lv[j]) * hm[j], up = wu[j] * (k[j + 2] - lv[j + 2]) * hp[j];
        double load = law_maximum(lo, up);
        double theta = limit / law_maximum(load, 1e-300);
        theta = ((1.0 < theta) | (theta != theta)) ? (theta != theta ? theta : 1.0) : theta;   /* np.minimum */
        double second = 0.5 * (hp[j] + hm[j]);
        bl[j] = theta * wl[j];
        bd[j] = theta * wd[j] + (1.0 - theta) * second;
        bu[j] = theta * wu[j];
        count += theta < 1.0;
    }
    return count;
}

/* blend_weights(k, liouville, wl, wd, wu, hm, hp, guard, limit, bl, bd, bu) -> blended rows (0: bl, bd,
 * bu untouched; use wl, wd, wu) */
static PyObject *
py_blend_weights(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("blend_weights", nargs, 12) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    const double *k = vector(&b, args[0], &n, 0, "k");
    if (k == NULL || check_nodes(n) < 0) {
        goto done;
    }
    const double *lv = input(&b, args[1], n, "liouville");
    const double *inner[5];
    static const char *names[] = {"wl", "wd", "wu", "hm", "hp"};
    for (int i = 0; lv != NULL && i < 5; i++) {
        if ((inner[i] = input(&b, args[2 + i], n - 2, names[i])) == NULL) {
            goto done;
        }
    }
    double guard = PyFloat_AsDouble(args[7]), limit = PyFloat_AsDouble(args[8]);
    if (lv == NULL || PyErr_Occurred()) {
        goto done;
    }
    double *bl = output(&b, args[9], n - 2, "bl"), *bd = NULL, *bu = NULL;
    if (bl == NULL || (bd = output(&b, args[10], n - 2, "bd")) == NULL ||
        (bu = output(&b, args[11], n - 2, "bu")) == NULL) {
        goto done;
    }
    Py_ssize_t count;
    Py_BEGIN_ALLOW_THREADS
    count = blend_core(n, k, lv, inner[0], inner[1], inner[2], inner[3], inner[4], guard, limit, bl, bd, bu);
    Py_END_ALLOW_THREADS
    result = PyLong_FromSsize_t(count);
done:
    release_all(&b);
    return result;
}

/* ------------------------------------------------------------------------------------------------------ */
/* the friction at a drive stress, and one whole drive iterate in one call                               */

/* mu = s shape and its excess over yield, mu - mu_s, or (with eps = s/S_y - 1 given, use_eps) formed
 * without cancellation as mu_s (shape_dev + eps shape_rel) */
static void
stress_core(Py_ssize_t n, double s, double eps, int use_eps, double mu_s, const double *restrict shape,
            const double *restrict dev, const double *restrict rel, double *restrict mu,
            double *restrict excess)
{
    for (Py_ssize_t i = 0; i < n; i++) {
        mu[i] = s * shape[i];
        excess[i] = use_eps ? mu_s * (dev[i] + eps * rel[i]) : mu[i] - mu_s;
    }
}

/* drive_stress(s, eps or None, mu_s, shape, shape_dev, shape_rel, mu, excess) */
static PyObject *
py_drive_stress(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("drive_stress", nargs, 8) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    double s = PyFloat_AsDouble(args[0]), mu_s = PyFloat_AsDouble(args[2]);
    int use_eps = args[1] != Py_None;
    double eps = use_eps ? PyFloat_AsDouble(args[1]) : 0.0;
    if (PyErr_Occurred()) {
        return NULL;
    }
    const double *shape = vector(&b, args[3], &n, 0, "shape");
    const double *dev = shape == NULL ? NULL : input(&b, args[4], n, "shape_dev");
    const double *rel = dev == NULL ? NULL : input(&b, args[5], n, "shape_rel");
    double *mu = rel == NULL ? NULL : output(&b, args[6], n, "mu");
    double *excess = mu == NULL ? NULL : output(&b, args[7], n, "excess");
    if (excess == NULL) {
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    stress_core(n, s, eps, use_eps, mu_s, shape, dev, rel, mu, excess);
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    release_all(&b);
    return result;
}

/* the static data of one level (mesh) of a drive: DRIVE_* is its layout, a tuple built once per evaluator */
/* (DRIVE_ARRAYS: the level's block in the LEVEL_* layout; DRIVE_OPERATOR: the operator's data, OP_* layout) */
enum {
    DRIVE_LAW_INDEX = 0, DRIVE_LAW_PARAMS, DRIVE_EXPONENT, DRIVE_BASE, DRIVE_MU_S, DRIVE_SHAPE, DRIVE_PRESSURE,
    DRIVE_ARRAYS, DRIVE_OPERATOR, DRIVE_GUARD, DRIVE_LIMIT, DRIVE_ENDS, DRIVE_LOCAL_INDEX,
    DRIVE_SIZE
};
/* kinds of a Dirichlet end in the DRIVE_ENDS vector (kind_a, value_a, kind_b, value_b) */
enum { END_OTHER = 0, END_LOCAL = 1, END_VALUE = 2 };

/* One level read from its DRIVE_* tuple: the buffers stay held (in the caller's Buffers) for the call. */
typedef struct {
    Py_ssize_t n;
    const LawKernel *kernel, *local;
    const double *par, *shape, *dev, *rel, *pressure, *sj, *lv;
    const double *wl, *wd, *wu, *dl0, *d0, *du0, *hm, *hp;
    const double *bc_template, *ends, *cu, *local_weights;
    double mu_s, guard, limit;
    double *base;
    PyObject *base_obj, *exponent;
} Level;

/* What one drive iterate gave. */
typedef struct {
    double speed, dspeed;
    Py_ssize_t blended;
    int finite;
} IterateOut;

static int
level_read(Buffers *b, PyObject *st, Level *L)
{
    if (!PyTuple_Check(st) || PyTuple_GET_SIZE(st) != DRIVE_SIZE) {
        PyErr_SetString(PyExc_TypeError, "the drive's static data must be a tuple in the DRIVE_* layout");
        return -1;
    }
#define ITEM(i) PyTuple_GET_ITEM(st, i)
    if (law_index(ITEM(DRIVE_LAW_INDEX), &L->kernel) < 0 || law_index(ITEM(DRIVE_LOCAL_INDEX), &L->local) < 0) {
        return -1;
    }
    const LawKernel *k = L->kernel, *l = L->local;
    if (k->n_stages != 2 || k->n_powers[0] != 1 || k->n_inputs != 3 || k->n_outputs != 4) {
        PyErr_SetString(PyExc_ValueError, "a drive level needs the law kernel 'nonlocal' (one array power)");
        return -1;
    }
    if (l->n_stages != 1 || l->n_inputs != 3 || l->n_outputs != 3) {
        PyErr_SetString(PyExc_ValueError, "a drive level needs the law kernel 'local' as its local law");
        return -1;
    }
    L->mu_s = PyFloat_AsDouble(ITEM(DRIVE_MU_S));
    L->guard = PyFloat_AsDouble(ITEM(DRIVE_GUARD));
    L->limit = PyFloat_AsDouble(ITEM(DRIVE_LIMIT));
    if (PyErr_Occurred()) {
        return -1;
    }
    L->n = -1;
    if ((L->shape = vector(b, ITEM(DRIVE_SHAPE), &L->n, 0, "shape")) == NULL || check_nodes(L->n) < 0) {
        return -1;
    }
    const Py_ssize_t n = L->n;
    L->base_obj = ITEM(DRIVE_BASE);
    L->exponent = ITEM(DRIVE_EXPONENT);
    if ((L->par = input(b, ITEM(DRIVE_LAW_PARAMS), LAW_NPARAMS, "law params")) == NULL ||
        (L->base = output(b, L->base_obj, n, "base")) == NULL) {
        return -1;
    }
    const double *arrays, *op;
    if ((L->pressure = input(b, ITEM(DRIVE_PRESSURE), n, "pressure")) == NULL ||
        (arrays = any_block(b, ITEM(DRIVE_ARRAYS), LEVEL_ROWS * n, 0, "the level's arrays")) == NULL ||
        (op = any_block(b, ITEM(DRIVE_OPERATOR), OP_SIZE(n), 0, "the operator's data")) == NULL ||
        (L->ends = input(b, ITEM(DRIVE_ENDS), 4, "ends")) == NULL) {
        return -1;
    }
    L->cu = arrays + LEVEL_CU * n;
    L->local_weights = arrays + LEVEL_LOCAL_WEIGHTS * n;
    L->rel = arrays + LEVEL_SHAPE_REL * n;
    L->dev = arrays + LEVEL_SHAPE_DEV * n;
    L->sj = OP_FULL(op, n, OP_SQRT_J);
    L->lv = OP_FULL(op, n, OP_LIOUVILLE);
    L->wl = OP_INNER(op, n, OP_WL);
    L->wd = OP_INNER(op, n, OP_WD);
    L->wu = OP_INNER(op, n, OP_WU);
    L->dl0 = OP_INNER(op, n, OP_DL0);
    L->d0 = OP_INNER(op, n, OP_D0);
    L->du0 = OP_INNER(op, n, OP_DU0);
    L->hm = OP_INNER(op, n, OP_HM);
    L->hp = OP_INNER(op, n, OP_HP);
    L->bc_template = OP_BC(op, n);
#undef ITEM
    return 0;
}

/* One drive iterate at drive stress s: the friction and its excess (stress_core), the law's coefficients
 * (its generated loops, the power |mu - mu_s|^(2 alpha) by NumPy in between: the GIL is held for that one
 * call), the weights (blend_core), the Dirichlet ends' values and their S-derivatives, and iterate_core:
 * u'' = Q u - G and, with derivative, the sensitivity solve. ``fields`` (6 x n) receives k, dk, g_loc,
 * dg_loc/dmu, mu, mu - mu_s; ``weights`` (3 x (n - 2)) the blended weights when rows were blended; ``u``
 * the solution. ``finite`` is false if V or any u is not finite. Returns 0, or -1 with a Python error. */
static int
level_iterate(const Level *L, double s, double eps, int use_eps, int derivative, double *fields,
              double *weights, double *u, IterateOut *out)
{
    const Py_ssize_t n = L->n, m2 = n - 2;
    double *k = fields, *dk = fields + n, *gl = fields + 2 * n, *dgl = fields + 3 * n;
    double *mu = fields + 4 * n, *excess = fields + 5 * n;
    const LawKernel *kk = L->kernel;
    {
        const double *in0[3] = {mu, L->pressure, excess};
        double *out0[1] = {L->base};
        Py_BEGIN_ALLOW_THREADS
        stress_core(n, s, eps, use_eps, L->mu_s, L->shape, L->dev, L->rel, mu, excess);
        kk->stage[0](n, L->par, in0, out0);
        Py_END_ALLOW_THREADS
    }
    /* the law's ``ndarray ** float``, by NumPy (bit for bit the Python law's evaluation) */
    PyObject *powered = PyNumber_Power(L->base_obj, L->exponent, Py_None);
    if (powered == NULL) {
        return -1;
    }
    Py_buffer pw;
    if (PyObject_GetBuffer(powered, &pw, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) {
        Py_DECREF(powered);
        return -1;
    }
    if (pw.len != n * (Py_ssize_t)sizeof(double) || !is_float64_format(pw.format)) {
        PyBuffer_Release(&pw);
        Py_DECREF(powered);
        PyErr_SetString(PyExc_TypeError, "the law's power did not give a float64 vector");
        return -1;
    }
    double bc[BC_SIZE];
    memcpy(bc, L->bc_template, sizeof(bc));
    const double *sj = L->sj;
    Iterate a = {.n = n, .k = k, .dk = dk, .gl = gl, .dgl = dgl, .shape = L->shape, .sqrt_j = sj,
                 .liouville = L->lv, .dl0 = L->dl0, .d0 = L->d0, .du0 = L->du0, .bc = bc, .cu = L->cu,
                 .s = s, .derivative = derivative, .u = u};
    Py_ssize_t blended = 0;
    int status = 0, finite = 1;
    {
        const double *in1[4] = {mu, L->pressure, excess, pw.buf};
        double *out1[4] = {k, dk, gl, dgl};
        Py_BEGIN_ALLOW_THREADS
        kk->stage[1](n, L->par, in1, out1);
        blended = blend_core(n, k, L->lv, L->wl, L->wd, L->wu, L->hm, L->hp, L->guard, L->limit,
                             weights, weights + m2, weights + 2 * m2);
        a.wl = blended ? weights : L->wl;
        a.wd = blended ? weights + m2 : L->wd;
        a.wu = blended ? weights + 2 * m2 : L->wu;
        /* the Dirichlet ends' values u = sqrt(J) g and du/dS: g_loc (local) or a given value */
        for (int e = 0; e < 2; e++) {
            Py_ssize_t i = e == 0 ? 0 : n - 1;
            int kind = (int)L->ends[2 * e];
            double value = 0.0, dvalue = 0.0;
            if (kind == END_LOCAL) {
                value = sj[i] * gl[i];
                dvalue = sj[i] * dgl[i] * L->shape[i];
            }
            else if (kind == END_VALUE) {
                value = sj[i] * L->ends[2 * e + 1];
            }
            bc[e == 0 ? BC_VALUE_A : BC_VALUE_B] = value;
            bc[e == 0 ? BC_DVALUE_A : BC_DVALUE_B] = dvalue;
        }
        status = iterate_core(&a);
        if (status == 0) {
            finite = isfinite(a.speed) && all_finite(u, n);
        }
        Py_END_ALLOW_THREADS
    }
    PyBuffer_Release(&pw);
    Py_DECREF(powered);
    if (status < 0) {
        PyErr_NoMemory();
        return -1;
    }
    out->speed = a.speed;
    out->dspeed = a.dspeed;
    out->blended = blended;
    out->finite = finite;
    return 0;
}

/* level_arrays(shape, pressure, weight, scale, operator, m_max, arrays) -> int
 *
 * A level's S-independent arrays in one pass into the block ``arrays`` (LEVEL_* rows), after checking the
 * case's stress field on the level's nodes: the speed weights sw = scale quad weight (the kinematics'
 * speed_weights: V = sw . gamma_dot, quad the operator's quadrature weights), cu = sw phi shape
 * (V = S cu . u), local_weights = sw shape (V_loc = S local_weights . g_loc), shape_rel = shape / m_max and
 * shape_dev = (shape - m_max) / m_max (mu / mu(S_y) and its distance from 1). Returns 0; 1 if shape or
 * pressure is not finite somewhere, 2 if the pressure is not positive everywhere, 3 if the shape is
 * negative somewhere (the outputs are then not to be used). */
static int
level_arrays_core(Py_ssize_t n, const double *restrict sh, const double *restrict pr, const double *restrict wt,
                  double scale, const double *restrict quad, const double *restrict ph, double m_max,
                  double *restrict sw, double *restrict cu, double *restrict lw, double *restrict rel,
                  double *restrict dev)
{
    double not_positive = 0.0, negative = 0.0;   /* flags as selects, so that the loop vectorises */
    for (Py_ssize_t i = 0; i < n; i++) {
        double w = scale * quad[i] * wt[i];
        sw[i] = w;
        cu[i] = w * ph[i] * sh[i];
        lw[i] = w * sh[i];
        rel[i] = sh[i] / m_max;
        dev[i] = (sh[i] - m_max) / m_max;
        not_positive = pr[i] > 0.0 ? not_positive : 1.0;
        negative = sh[i] < 0.0 ? 1.0 : negative;
    }
    if (!(all_finite(sh, n) && all_finite(pr, n))) {
        return 1;
    }
    return not_positive != 0.0 ? 2 : (negative != 0.0 ? 3 : 0);
}

static PyObject *
py_level_arrays(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("level_arrays", nargs, 7) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    const double *shape = vector(&b, args[0], &n, 0, "shape");
    if (shape == NULL || check_nodes(n) < 0) {
        goto done;
    }
    const double *pressure = input(&b, args[1], n, "pressure");
    const double *weight = pressure == NULL ? NULL : input(&b, args[2], n, "weight");
    const double *op = weight == NULL ? NULL : any_block(&b, args[4], OP_SIZE(n), 0, "the operator's data");
    double *out = op == NULL ? NULL : block(&b, args[6], LEVEL_ROWS * n, "arrays");
    double scale = PyFloat_AsDouble(args[3]), m_max = PyFloat_AsDouble(args[5]);
    if (out == NULL || PyErr_Occurred()) {
        goto done;
    }
    int status;
    Py_BEGIN_ALLOW_THREADS
    status = level_arrays_core(n, shape, pressure, weight, scale, OP_FULL(op, n, OP_QUAD), OP_FULL(op, n, OP_PHI),
                               m_max, out + LEVEL_SPEED_WEIGHTS * n, out + LEVEL_CU * n,
                               out + LEVEL_LOCAL_WEIGHTS * n, out + LEVEL_SHAPE_REL * n, out + LEVEL_SHAPE_DEV * n);
    Py_END_ALLOW_THREADS
    result = PyLong_FromLong(status);
done:
    release_all(&b);
    return result;
}

/* drive_iterate(static, s, eps or None, derivative, fields, weights, u) -> (V, dV/dS, blended rows, finite):
 * one level_iterate */
static PyObject *
py_drive_iterate(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("drive_iterate", nargs, 7) < 0) {
        return NULL;
    }
    double s = PyFloat_AsDouble(args[1]);
    int use_eps = args[2] != Py_None;
    double eps = use_eps ? PyFloat_AsDouble(args[2]) : 0.0;
    int derivative = PyObject_IsTrue(args[3]);
    if (derivative < 0 || PyErr_Occurred()) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Level L;
    double *fields, *weights, *u;
    IterateOut out;
    if (level_read(&b, args[0], &L) < 0 || (fields = block(&b, args[4], 6 * L.n, "fields")) == NULL ||
        (weights = block(&b, args[5], 3 * (L.n - 2), "weights")) == NULL ||
        (u = output(&b, args[6], L.n, "u")) == NULL ||
        level_iterate(&L, s, eps, use_eps, derivative, fields, weights, u, &out) < 0) {
        goto done;
    }
    result = Py_BuildValue("(ddnO)", out.speed, out.dspeed, out.blended, out.finite ? Py_True : Py_False);
done:
    release_all(&b);
    return result;
}

/* drive_newton(static, s_y, log_target, t, rtol, maxiter, fields0, fields1, weights0, weights1, u0, u1)
 *     -> (t, iterations, status, residual, slope, slot, V, s, eps, blended rows)
 *
 * Newton's method on t = log(S/S_y - 1) for log V(S) = log_target, each iterate a level_iterate, kept
 * inside a bracket once one is known; the whole loop in one call. Two sets of blocks, ``fields`` (6 x n),
 * ``weights`` (3 x (n - 2)) and ``u`` (n) each, hold two iterates: the best one so far (the last finite
 * iterate above yield) in set ``slot`` and the current one in the other, so the returned best keeps its own
 * fields (and a result holding views of them holds one iterate's block, not both).
 * Status: 0 converged (residual |V/target - 1| <= rtol), 2 iteration limit, 3 an iterate was not finite,
 * 4 the step stalled; ``slot`` is -1 when no iterate is an answer (then V, s, eps are NaN). Steps: the
 * Newton step in t from dlogV/dt (the sensitivity solve), clipped to 8 and bisected into the bracket; a
 * point numerically below yield (V not positive) moves up by 2 or halfway to the bracket's top. Close to
 * the root (0.5 f^2 < rtol, f = log V - log_target; the next residual is then observed <= 0.2 r^2) the
 * next iterate skips the sensitivity solve and, should it miss, a chord step with the last slope follows. */
static PyObject *
py_drive_newton(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("drive_newton", nargs, 12) < 0) {
        return NULL;
    }
    double s_y = PyFloat_AsDouble(args[1]), log_target = PyFloat_AsDouble(args[2]);
    double t = PyFloat_AsDouble(args[3]), rtol = PyFloat_AsDouble(args[4]);
    long maxiter = PyLong_AsLong(args[5]);
    if (PyErr_Occurred()) {
        return NULL;
    }
    if (maxiter < 1) {
        PyErr_SetString(PyExc_ValueError, "drive_newton: maxiter must be >= 1");
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Level L;
    double *fields[2], *weights[2], *u[2];
    if (level_read(&b, args[0], &L) < 0) {
        goto done;
    }
    for (int j = 0; j < 2; j++) {
        if ((fields[j] = block(&b, args[6 + j], 6 * L.n, "fields")) == NULL ||
            (weights[j] = block(&b, args[8 + j], 3 * (L.n - 2), "weights")) == NULL ||
            (u[j] = block(&b, args[10 + j], L.n, "u")) == NULL) {
            goto done;
        }
    }
    const double target = exp(log_target);
    double lo = -INFINITY, hi = INFINITY, slope = NAN;
    int want_slope = 1, cur = 0, status = 2;
    long it;
    /* the best iterate: t, block, residual, slope, V, s, eps, blended */
    int best = -1;
    double best_t = NAN, best_res = INFINITY, best_slope = NAN, best_v = NAN, best_s = NAN, best_eps = NAN;
    Py_ssize_t best_blended = 0;
    for (it = 1; it <= maxiter; it++) {
        double eps = exp(t), s = s_y * (1.0 + eps);
        IterateOut o;
        if (level_iterate(&L, s, eps, 1, want_slope, fields[cur], weights[cur], u[cur], &o) < 0) {
            goto done;
        }
        if (!o.finite) {
            status = 3;
            best = -1;
            best_t = t;
            best_res = INFINITY;
            best_slope = best_v = best_s = best_eps = NAN;
            break;
        }
        if (!(o.speed > 0.0 && isfinite(o.speed))) {   /* numerically below yield: move up */
            lo = fmax(lo, t);
            t = hi == INFINITY ? t + 2.0 : 0.5 * (t + hi);
            want_slope = 1;
            continue;
        }
        double f = log(o.speed) - log_target;
        if (want_slope) {
            slope = o.dspeed * s_y * eps / o.speed;
        }
        double residual = fabs(o.speed / target - 1.0);
        best = cur;
        best_t = t;
        best_res = residual;
        best_slope = slope;
        best_v = o.speed;
        best_s = s;
        best_eps = eps;
        best_blended = o.blended;
        cur = 1 - cur;
        if (residual <= rtol) {
            status = 0;
            break;
        }
        if (f < 0.0) {
            lo = fmax(lo, t);
        }
        else {
            hi = fmin(hi, t);
        }
        double step = (slope > 0.0 && isfinite(slope)) ? -f / slope : (f < 0.0 ? 2.0 : -2.0);
        int had_slope = want_slope;
        want_slope = !(had_slope && 0.5 * f * f < rtol);
        double t_new = t + fmax(-8.0, fmin(8.0, step));
        if (!(lo < t_new && t_new < hi)) {
            t_new = (isfinite(lo) && isfinite(hi)) ? 0.5 * (lo + hi) : t + (f < 0.0 ? 8.0 : -8.0);
            want_slope = 1;
        }
        if (fabs(t_new - t) < 1e-15 * fmax(1.0, fabs(t))) {
            status = 4;
            break;
        }
        t = t_new;
    }
    if (it > maxiter) {
        it = maxiter;
        if (best < 0) {
            best_t = t;
        }
    }
    result = Py_BuildValue("(dliddidddn)", best_t, it, status, best_res, best_slope, best, best_v, best_s,
                           best_eps, best_blended);
done:
    release_all(&b);
    return result;
}

/* drive_local_guess(static, s_y, log_target) -> t: the starting t = log(S/S_y - 1) from the local law
 * (g = g_loc, V_loc = S sum(local_weights g_loc)), which costs quadratures, not solves: Newton on
 * log V_loc from t = log 0.3 to 1e-2 (the nonlocal speed differs from the local one by the creep anyway),
 * at most 12 steps clipped to 8, moving up by 2 where V_loc is not positive. */
static PyObject *
py_drive_local_guess(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("drive_local_guess", nargs, 3) < 0) {
        return NULL;
    }
    double s_y = PyFloat_AsDouble(args[1]), log_target = PyFloat_AsDouble(args[2]);
    if (PyErr_Occurred()) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Level L;
    if (level_read(&b, args[0], &L) < 0) {
        goto done;
    }
    const Py_ssize_t n = L.n;
    double *work = malloc(5 * (size_t)n * sizeof(double));
    if (work == NULL) {
        PyErr_NoMemory();
        goto done;
    }
    double t = log(0.3);
    Py_BEGIN_ALLOW_THREADS
    double *mu = work, *excess = work + n, *g = work + 2 * n, *dg = work + 3 * n, *dp = work + 4 * n;
    const double *restrict lw = L.local_weights, *restrict shape = L.shape;
    for (int step = 0; step < 12; step++) {
        double eps = exp(t), s = s_y * (1.0 + eps);
        const double *in[3] = {mu, L.pressure, excess};
        double *out[3] = {g, dg, dp};
        stress_core(n, s, eps, 1, L.mu_s, shape, L.dev, L.rel, mu, excess);
        L.local->stage[0](n, L.par, in, out);
        double base = 0.0, dbase = 0.0;
        for (Py_ssize_t i = 0; i < n; i++) {
            base += lw[i] * g[i];
            dbase += lw[i] * (dg[i] * shape[i]);
        }
        double speed = s * base, dspeed = base + s * dbase;
        if (!(speed > 0.0)) {
            t += 2.0;
            continue;
        }
        double f = log(speed) - log_target, slope = dspeed * s_y * eps / speed;
        if (fabs(f) < 1e-2 || !(slope > 0.0)) {
            break;
        }
        t -= fmax(-8.0, fmin(8.0, f / slope));
    }
    Py_END_ALLOW_THREADS
    free(work);
    result = PyFloat_FromDouble(t);
done:
    release_all(&b);
    return result;
}


typedef struct {
    Py_ssize_t n;
    const double *src[4];
    double *work;
} System;

static int
copy_system(void *ctx)
{
    System *sys = ctx;
    for (int i = 0; i < 4; i++) {
        memcpy(sys->work + i * sys->n, sys->src[i], (size_t)sys->n * sizeof(double));
    }
    return 0;
}

/* solve_tridiagonal(dl, d, du, r, out): the tridiagonal solve of iterate(), on its own (tests, benchmarks) */
static PyObject *
py_solve_tridiagonal(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("solve_tridiagonal", nargs, 5) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    const double *dl, *d, *du, *r;
    double *u;
    if ((d = vector(&b, args[1], &n, 0, "d")) == NULL) {
        goto done;
    }
    if (n < 3) {
        PyErr_Format(PyExc_ValueError, "the system must have at least 3 rows, got %zd", n);
        goto done;
    }
    if ((dl = input(&b, args[0], n, "dl")) == NULL || (du = input(&b, args[2], n, "du")) == NULL ||
        (r = input(&b, args[3], n, "r")) == NULL || (u = output(&b, args[4], n, "out")) == NULL) {
        goto done;
    }
    int ok;
    Py_BEGIN_ALLOW_THREADS
    /* the factorisation works in place: on copies */
    double *work = malloc(4 * (size_t)n * sizeof(double));
    ok = work != NULL;
    if (ok) {
        System sys = {n, {dl, d, du, r}, work};
        copy_system(&sys);
        double unused;
        factor_solve(n, work, work + n, work + 2 * n, work + 3 * n, u, NULL, copy_system, &sys, &unused);
        free(work);
    }
    Py_END_ALLOW_THREADS
    if (!ok) {
        PyErr_NoMemory();
        goto done;
    }
    result = Py_NewRef(args[4]);
done:
    release_all(&b);
    return result;
}

/* ------------------------------------------------------------------------------------------------------ */
/* mesh-dependent weights                                                                                 */

/* 1/h of each cell once, its one division, as the compact rows' dl0 and du0 (length n - 2): dl0 of a row
 * is du0 of the row before. The mesh weights multiply by these: divisions were most of their cost. */
static void
cell_reciprocals(Py_ssize_t n, const double *restrict x, double *restrict dl0, double *restrict du0)
{
    dl0[0] = 1.0 / (x[1] - x[0]);
    for (Py_ssize_t j = 0; j < n - 2; j++) {
        du0[j] = 1.0 / (x[j + 2] - x[j + 1]);
    }
    for (Py_ssize_t j = 1; j < n - 2; j++) {
        dl0[j] = du0[j - 1];
    }
}

/* The compact scheme's weights of one interior row from its cells hm, hp and their reciprocals rm, rp (the
 * row's dl0, du0): products, no division */
static inline void
compact_row(double hm, double hp, double rm, double rp, double *wl, double *wd, double *wu, double *d0)
{
    double up = (hp * hp + hp * hm - hm * hm) * (1.0 / 12.0) * rp;
    double low = (hm * hm + hp * hm - hp * hp) * (1.0 / 12.0) * rm;
    *wu = up;
    *wl = low;
    *wd = 0.5 * (hp + hm) - up - low;
    *d0 = -(rm + rp);
}

/* The three-point first-derivative weights at an interior node from its cells hm, hp and their reciprocals
 * rm, rp: one division, 1/(hm + hp), and products */
static inline void
derivative_row(double hm, double hp, double rm, double rp, double *wm, double *w0, double *wp)
{
    double rs = 1.0 / (hm + hp);
    *wm = -(hp * rs) * rm;
    *w0 = (hp - hm) * rm * rp;
    *wp = (hm * rs) * rp;
}

/* The compact scheme's interior weights on nodes x (length n - 2). The arrays are restrict parameters:
 * GCC does not vectorise through restrict pointers loaded from an array of them. */
static void
compact_loop(Py_ssize_t n, const double *restrict x, double *restrict wl, double *restrict wd, double *restrict wu,
             double *restrict dl0, double *restrict d0, double *restrict du0)
{
    cell_reciprocals(n, x, dl0, du0);
    for (Py_ssize_t j = 0; j < n - 2; j++) {   /* no reduction in this loop, so that it vectorises */
        compact_row(x[j + 1] - x[j], x[j + 2] - x[j + 1], dl0[j], du0[j], wl + j, wd + j, wu + j, d0 + j);
    }
}

/* The M-matrix test's scale of the compact weights wl, wu on nodes x: max(wu h+, wl h-) */
static double
compact_guard(Py_ssize_t n, const double *restrict x, const double *restrict wl, const double *restrict wu)
{
    /* the largest of 0 and every wu h+, wl h- (finite: the nodes are increasing), in four independent
     * running maxima: one chain of compare-and-branch ran at ~7 cycles a row, more than the weights */
    double g0 = 0.0, g1 = 0.0, g2 = 0.0, g3 = 0.0;
    Py_ssize_t j = 0;
    for (; j + 1 < n - 2; j += 2) {
        double up0 = wu[j] * (x[j + 2] - x[j + 1]), low0 = wl[j] * (x[j + 1] - x[j]);
        double up1 = wu[j + 1] * (x[j + 3] - x[j + 2]), low1 = wl[j + 1] * (x[j + 2] - x[j + 1]);
        g0 = up0 > g0 ? up0 : g0;
        g1 = low0 > g1 ? low0 : g1;
        g2 = up1 > g2 ? up1 : g2;
        g3 = low1 > g3 ? low1 : g3;
    }
    for (; j < n - 2; j++) {
        double up = wu[j] * (x[j + 2] - x[j + 1]), low = wl[j] * (x[j + 1] - x[j]);
        g0 = up > g0 ? up : g0;
        g1 = low > g1 ? low : g1;
    }
    g0 = g1 > g0 ? g1 : g0;
    g2 = g3 > g2 ? g3 : g2;
    return g2 > g0 ? g2 : g0;
}

/* The compact scheme's interior weights on nodes x into w[0..5] = wl, wd, wu, dl0, d0, du0 (length n - 2);
 * returns the M-matrix test's scale max(wu h+, wl h-). */
static double
compact_core(Py_ssize_t n, const double *restrict x, double *const *w)
{
    compact_loop(n, x, w[0], w[1], w[2], w[3], w[4], w[5]);
    return compact_guard(n, x, w[0], w[2]);
}

/* compact_weights(x, wl, wd, wu, dl0, d0, du0) -> guard; the outputs have length n - 2 */
static PyObject *
py_compact_weights(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *names[] = {"wl", "wd", "wu", "dl0", "d0", "du0"};
    if (check_nargs("compact_weights", nargs, 7) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    const double *x = vector(&b, args[0], &n, 0, "x");
    double *w[6];
    if (x == NULL || check_nodes(n) < 0) {
        goto done;
    }
    for (int i = 0; i < 6; i++) {
        if ((w[i] = output(&b, args[1 + i], n - 2, names[i])) == NULL) {
            goto done;
        }
    }
    double guard;
    Py_BEGIN_ALLOW_THREADS
    guard = compact_core(n, x, w);
    Py_END_ALLOW_THREADS
    result = PyFloat_FromDouble(guard);
done:
    release_all(&b);
    return result;
}

/* Three-point one-sided first-derivative weights at an end (cells h1 then h2 away from it). */
static void
one_sided(double h1, double h2, double sign, double *out)
{
    out[0] = sign * (-(2.0 * h1 + h2) / (h1 * (h1 + h2)));
    out[1] = sign * ((h1 + h2) / (h1 * h2));
    out[2] = sign * (-h1 / (h2 * (h1 + h2)));
}

/* The five vectors of a derivative operator (wm, w0, wp of length n, ends, ends_r of length 3) */
typedef struct {
    const double *wm, *w0, *wp, *ends, *ends_r;
} Derivative;

static int
derivative_args(Buffers *b, PyObject *const *args, Py_ssize_t n, Derivative *D)
{
    return ((D->wm = input(b, args[0], n, "wm")) == NULL || (D->w0 = input(b, args[1], n, "w0")) == NULL ||
            (D->wp = input(b, args[2], n, "wp")) == NULL || (D->ends = input(b, args[3], 3, "ends")) == NULL ||
            (D->ends_r = input(b, args[4], 3, "ends_r")) == NULL) ? -1 : 0;
}

/* The first-derivative weights at the end nodes: none in the diagonals, the one-sided ones in ends, ends_r */
static void
derivative_ends(Py_ssize_t n, const double *x, double *wm, double *w0, double *wp, double *ends, double *ends_r)
{
    wm[0] = w0[0] = wp[0] = 0.0;
    wm[n - 1] = w0[n - 1] = wp[n - 1] = 0.0;
    one_sided(x[1] - x[0], x[2] - x[1], 1.0, ends);
    one_sided(x[n - 1] - x[n - 2], x[n - 2] - x[n - 3], -1.0, ends_r);   /* mirrored: the sign flips */
}

/* The three-point first-derivative weights on nodes x (see derivative_diagonals); the steady operator
 * forms the same rows, bit for bit, from its compact rows' reciprocals (operator_loop) */
static void
diagonals_core(Py_ssize_t n, const double *restrict x, double *restrict wm, double *restrict w0,
               double *restrict wp, double *ends, double *ends_r)
{
    for (Py_ssize_t i = 1; i < n - 1; i++) {
        double hm = x[i] - x[i - 1], hp = x[i + 1] - x[i];
        derivative_row(hm, hp, 1.0 / hm, 1.0 / hp, wm + i, w0 + i, wp + i);
    }
    derivative_ends(n, x, wm, w0, wp, ends, ends_r);
}

/* derivative_diagonals(x, wm, w0, wp, ends, ends_r): fills the outputs */
static PyObject *
py_derivative_diagonals(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("derivative_diagonals", nargs, 6) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    const double *x = vector(&b, args[0], &n, 0, "x");
    double *wm, *w0, *wp, *ends, *ends_r;
    if (x == NULL || check_nodes(n) < 0 || (wm = output(&b, args[1], n, "wm")) == NULL ||
        (w0 = output(&b, args[2], n, "w0")) == NULL || (wp = output(&b, args[3], n, "wp")) == NULL ||
        (ends = output(&b, args[4], 3, "ends")) == NULL || (ends_r = output(&b, args[5], 3, "ends_r")) == NULL) {
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    diagonals_core(n, x, wm, w0, wp, ends, ends_r);
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    release_all(&b);
    return result;
}

/* df at a node from three values of f and their weights (an interior node's wm, w0, wp; an end's one-sided
 * weights, from the end inwards) */
static inline double
derivative_at(double wa, double wb, double wc, double fa, double fb, double fc)
{
    return wa * fa + wb * fb + wc * fc;
}

static void
derivative_core(Py_ssize_t n, const Derivative *D, const double *f, double *df)
{
    for (Py_ssize_t i = 1; i < n - 1; i++) {
        df[i] = derivative_at(D->wm[i], D->w0[i], D->wp[i], f[i - 1], f[i], f[i + 1]);
    }
    df[0] = derivative_at(D->ends[0], D->ends[1], D->ends[2], f[0], f[1], f[2]);
    df[n - 1] = derivative_at(D->ends_r[0], D->ends_r[1], D->ends_r[2], f[n - 1], f[n - 2], f[n - 3]);
}

/* apply_derivative(wm, w0, wp, ends, ends_r, f, out) */
static PyObject *
py_apply_derivative(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("apply_derivative", nargs, 7) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    const double *f = vector(&b, args[5], &n, 0, "f");
    double *df;
    Derivative D;
    if (f == NULL || check_nodes(n) < 0 || derivative_args(&b, args, n, &D) < 0 ||
        (df = output(&b, args[6], n, "out")) == NULL) {
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    derivative_core(n, &D, f, df);
    Py_END_ALLOW_THREADS
    result = Py_NewRef(args[6]);
done:
    release_all(&b);
    return result;
}

/* cumulative_integral(x, f, wm, w0, wp, ends, ends_r, from_end, positive, out) */
/* The fourth-order integral of f over the cell [x0, x1] (trapezoid minus the end correction
 * h^2/12 (f'_1 - f'_0)); with ``positive``, a cell the correction would make negative (only where the
 * mesh under-resolves f) keeps the trapezoid. */
static inline double
cell_integral(double x0, double x1, double f0, double f1, double df0, double df1, int positive)
{
    double h = x1 - x0;
    double trapezoid = 0.5 * h * (f0 + f1);
    double cell = trapezoid - h * h / 12.0 * (df1 - df0);
    return (positive && cell < 0.0) ? trapezoid : cell;
}

/* Every cell's integral: one loop with no carried value, so that it vectorises. */
static void
cell_integrals(Py_ssize_t n, const double *restrict x, const double *restrict f, const double *restrict df,
               int positive, double *restrict cells)
{
    for (Py_ssize_t i = 0; i < n - 1; i++) {
        cells[i] = cell_integral(x[i], x[i + 1], f[i], f[i + 1], df[i], df[i + 1], positive);
    }
}

/* The running sum of the cell integrals from one end (0 there; each partial sum rounded as it is formed) */
static void
running_sum(Py_ssize_t n, const double *cells, int from_end, double *out)
{
    if (from_end) {
        out[n - 1] = 0.0;
        for (Py_ssize_t i = n - 2; i >= 0; i--) {
            out[i] = out[i + 1] + cells[i];
        }
    }
    else {
        out[0] = 0.0;
        for (Py_ssize_t i = 1; i < n; i++) {
            out[i] = out[i - 1] + cells[i - 1];
        }
    }
}

/* F(x_i), the fourth-order integral of f from the end (a, or b ``from_end``) to x_i: f' by the derivative
 * diagonals, the cells' integrals, their running sum; ``work`` holds 2 n doubles */
static void
cumulative_core(Py_ssize_t n, const double *x, const Derivative *D, const double *f, int positive, int from_end,
                double *work, double *out)
{
    derivative_core(n, D, f, work);
    cell_integrals(n, x, f, work, positive, work + n);
    running_sum(n, work + n, from_end, out);
}

/* Cells a block of steady_profile_core's pipeline, whose scratch (f with its halo, df, the cells) stays in L1
 * (no work array is allocated). The running sum is one chain of dependent additions and the law's loop waits
 * on its divisions and square roots; block by block the processor overlaps the two, which passes over the
 * whole arrays ran one after the other (steady_fields at n = 2000: 9.0 -> 7.8 us; 16 or 256 cells a block
 * ran at 9.1, 8.3 us, the law ahead of the sum at 9.0). */
enum { PROFILE_BLOCK = 64 };

/* The steady profiles g = phi u, gdot = mu g and v = factor F, F the cumulative integral (``positive``) of
 * f = weight gdot from the fixed end (``from_end``: end b), and, with a ``law``, its one stage of
 * (gdot, pressure) into ``inertial``: the operations, in their order, of the passes of cumulative_integral
 * and the law over the whole arrays, block by block of PROFILE_BLOCK cells from the fixed end: f (with the
 * halo of nodes its derivative needs, formed again: the same products), df, the cells' integrals, their
 * running sum and factor, the law at the block's nodes. Needs no GIL. */
static void
steady_profile_core(Py_ssize_t n, const double *restrict x, const Derivative *D, const double *restrict u,
                    const double *restrict phi, const double *restrict mu, const double *restrict weight,
                    const double *restrict factor, int from_end, double *restrict g, double *restrict gdot,
                    double *restrict v, const LawKernel *law, const double *params, const double *pressure,
                    double *inertial)
{
    const double *restrict wm = D->wm, *restrict w0 = D->w0, *restrict wp = D->wp;
    const Py_ssize_t m = n - 1, blocks = (m + PROFILE_BLOCK - 1) / PROFILE_BLOCK;   /* cells, blocks */
    double f[PROFILE_BLOCK + 3], df[PROFILE_BLOCK + 1], cells[PROFILE_BLOCK];
    double sum = 0.0;   /* F at the block's side towards the fixed end */
    v[from_end ? m : 0] = factor[from_end ? m : 0] * sum;
    for (Py_ssize_t q = 0; q < blocks; q++) {
        const Py_ssize_t s = (from_end ? blocks - 1 - q : q) * PROFILE_BLOCK;
        const Py_ssize_t e = s + PROFILE_BLOCK < m ? s + PROFILE_BLOCK : m;    /* cells [s, e): nodes s..e */
        const Py_ssize_t lo = s > 0 ? s - 1 : 0, hi = e + 2 < n ? e + 2 : n;  /* f at nodes [lo, hi) */
        for (Py_ssize_t i = lo; i < hi; i++) {
            g[i] = phi[i] * u[i];
            gdot[i] = mu[i] * g[i];
            f[i - lo] = weight[i] * gdot[i];
        }
        const Py_ssize_t a = s > 0 ? s : 1, z = e < m ? e : m - 1;   /* the interior nodes among s..e */
        for (Py_ssize_t i = a; i <= z; i++) {
            df[i - s] = derivative_at(wm[i], w0[i], wp[i], f[i - 1 - lo], f[i - lo], f[i + 1 - lo]);
        }
        if (s == 0) {
            df[0] = derivative_at(D->ends[0], D->ends[1], D->ends[2], f[0], f[1], f[2]);
        }
        if (e == m) {
            df[m - s] = derivative_at(D->ends_r[0], D->ends_r[1], D->ends_r[2], f[m - lo], f[m - 1 - lo],
                                      f[m - 2 - lo]);
        }
        for (Py_ssize_t c = s; c < e; c++) {
            cells[c - s] = cell_integral(x[c], x[c + 1], f[c - lo], f[c + 1 - lo], df[c - s], df[c + 1 - s], 1);
        }
        if (from_end) {   /* F[c] = F[c + 1] + cell c, as running_sum adds */
            for (Py_ssize_t c = e - 1; c >= s; c--) {
                sum = sum + cells[c - s];
                v[c] = factor[c] * sum;
            }
        }
        else {
            for (Py_ssize_t c = s; c < e; c++) {
                sum = sum + cells[c - s];
                v[c + 1] = factor[c + 1] * sum;
            }
        }
        if (law != NULL) {
            const double *in[2] = {gdot + s, pressure + s};
            double *out[1] = {inertial + s};
            law->stage[0]((e == m ? n : e) - s, params, in, out);   /* the block's nodes */
        }
    }
}

/* steady_profile(x, u, phi, mu, weight, factor, wm, w0, wp, ends, ends_r, from_end, g, gdot, v) -> None
 *
 * The steady solution's profiles: g = phi u, gdot = mu g and v = factor F, with F the cumulative integral
 * (cumulative_integral with ``positive``) of weight gdot from the fixed end (``from_end``: end b). */
static PyObject *
py_steady_profile(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("steady_profile", nargs, 15) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    const double *x = vector(&b, args[0], &n, 0, "x");
    if (x == NULL || check_nodes(n) < 0) {
        goto done;
    }
    const double *in[5];
    static const char *names[] = {"u", "phi", "mu", "weight", "factor"};
    for (int j = 0; j < 5; j++) {
        if ((in[j] = input(&b, args[1 + j], n, names[j])) == NULL) {
            goto done;
        }
    }
    Derivative D;
    int from_end;
    double *g, *gdot, *v;
    if (derivative_args(&b, args + 6, n, &D) < 0 || (from_end = PyObject_IsTrue(args[11])) < 0 ||
        (g = output(&b, args[12], n, "g")) == NULL || (gdot = output(&b, args[13], n, "gdot")) == NULL ||
        (v = output(&b, args[14], n, "v")) == NULL) {
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    steady_profile_core(n, x, &D, in[0], in[1], in[2], in[3], in[4], from_end, g, gdot, v, NULL, NULL, NULL, NULL);
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    release_all(&b);
    return result;
}

/* steady_fields(x, operator, u, mu, gl, pressure, weight, factor, from_end, law_index, params, out) -> None
 *
 * A steady solution's fields in one call, into the rows of ``out`` (FIELD_ROWS x n, FIELD_* layout): the
 * friction ``mu`` and the local fluidity ``gl`` (copied), the profiles of steady_profile (g = phi u,
 * gdot = mu g, v = factor F with F the cumulative integral of weight gdot from the fixed end, ``from_end``:
 * end b; phi and the derivative weights read from the operator's data, OP_* layout) and the inertial
 * number of gdot and ``pressure`` by the generated law kernel ``law_index`` (its 'inertial' kernel). */
static PyObject *
py_steady_fields(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("steady_fields", nargs, 12) < 0) {
        return NULL;
    }
    const LawKernel *law;
    if (law_index(args[9], &law) < 0) {
        return NULL;
    }
    if (law->n_stages != 1 || law->n_inputs != 2 || law->n_outputs != 1) {
        PyErr_SetString(PyExc_ValueError, "steady_fields needs the law kernel 'inertial'");
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    const double *x = vector(&b, args[0], &n, 0, "x");
    if (x == NULL || check_nodes(n) < 0) {
        goto done;
    }
    const double *op = any_block(&b, args[1], OP_SIZE(n), 0, "the operator's data");
    if (op == NULL) {
        goto done;
    }
    const double *in[6];
    static const char *names[] = {"u", "mu", "gl", "pressure", "weight", "factor"};
    for (int j = 0; j < 6; j++) {
        if ((in[j] = input(&b, args[2 + j], n, names[j])) == NULL) {
            goto done;
        }
    }
    int from_end = PyObject_IsTrue(args[8]);
    const double *par;
    double *out;
    if (from_end < 0 || (par = input(&b, args[10], LAW_NPARAMS, "params")) == NULL ||
        (out = block(&b, args[11], FIELD_ROWS * n, "out")) == NULL) {
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    const double *u = in[0], *mu = in[1], *gl = in[2], *pressure = in[3], *weight = in[4], *factor = in[5];
    double *g = out + FIELD_FLUIDITY * n, *gdot = out + FIELD_SHEAR_RATE * n, *v = out + FIELD_VELOCITY * n;
    memcpy(out + FIELD_MU * n, mu, (size_t)n * sizeof(double));
    memcpy(out + FIELD_LOCAL_FLUIDITY * n, gl, (size_t)n * sizeof(double));
    const double *ends = OP_ENDS(op, n);
    Derivative D = {OP_FULL(op, n, OP_WM), OP_FULL(op, n, OP_W0), OP_FULL(op, n, OP_WP), ends, ends + 3};
    steady_profile_core(n, x, &D, u, OP_FULL(op, n, OP_PHI), mu, weight, factor, from_end, g, gdot, v, law, par,
                        pressure, out + FIELD_INERTIAL * n);
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    release_all(&b);
    return result;
}

static PyObject *
py_cumulative_integral(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("cumulative_integral", nargs, 10) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    const double *x = vector(&b, args[0], &n, 0, "x"), *f;
    double *out;
    Derivative D;
    int from_end, positive;
    if (x == NULL || check_nodes(n) < 0 || (f = input(&b, args[1], n, "f")) == NULL ||
        derivative_args(&b, args + 2, n, &D) < 0 || (from_end = PyObject_IsTrue(args[7])) < 0 ||
        (positive = PyObject_IsTrue(args[8])) < 0 || (out = output(&b, args[9], n, "out")) == NULL) {
        goto done;
    }
    int ok;
    Py_BEGIN_ALLOW_THREADS
    double *work = malloc(2 * (size_t)n * sizeof(double));
    ok = work != NULL;
    if (ok) {
        cumulative_core(n, x, &D, f, positive, from_end, work, out);
        free(work);
    }
    Py_END_ALLOW_THREADS
    if (!ok) {
        PyErr_NoMemory();
        goto done;
    }
    result = Py_NewRef(args[9]);
done:
    release_all(&b);
    return result;
}

/* h**2/12 of the cell [x_k, x_{k+1}], by a product: a division a cell cost as much as the rest of the
 * weights */
static inline double
cell_q(const double *x, Py_ssize_t k)
{
    double h = x[k + 1] - x[k];
    return h * h * (1.0 / 12.0);
}

/* The trapezoid weight (h_{i-1} + h_i)/2 and the end correction's coefficient e_i = (h_{i-1}**2 - h_i**2)/12
 * of an interior node i, each gathered as a scatter over the cells would add it (left cell, then right
 * cell), so that it rounds the same; the scatter's leading 0 + is exact, the cells being positive */
static inline double
node_trapezoid(const double *x, Py_ssize_t i)
{
    return 0.5 * (x[i] - x[i - 1]) + 0.5 * (x[i + 1] - x[i]);
}

static inline double
node_e(const double *x, Py_ssize_t i)
{
    return cell_q(x, i - 1) - cell_q(x, i);
}

/* The weights w with w @ f = the fourth-order integral of f over x (see integral_weights) */
static void
integral_core(Py_ssize_t n, const double *restrict x, const Derivative *Dp, double *restrict w)
{
    const Derivative D = *Dp;
    const double *restrict wm = D.wm, *restrict w0 = D.w0, *restrict wp = D.wp;
    /* the trapezoid weights and the end correction -sum_j e_j f'_j: the transpose of the derivative
     * operator applied to e, node i receiving -e[i-1] wp[i-1] (from row i - 1), then -e[i] w0[i], then
     * -e[i+1] wm[i+1], for rows 1 .. n - 2. Each node forms the e it reads from the nodes (a few products)
     * rather than reading a scratch vector, so that nothing is allocated; one loop with no carried value,
     * so that it vectorises. */
    double e_first = 0.0 - cell_q(x, 0), e_last = cell_q(x, n - 2);
    double w_first = 0.5 * (x[1] - x[0]) - node_e(x, 1) * wm[1];
    double w_last = 0.5 * (x[n - 1] - x[n - 2]) - node_e(x, n - 2) * wp[n - 2];
    if (n > 3) {
        w[1] = (node_trapezoid(x, 1) - node_e(x, 1) * w0[1]) - node_e(x, 2) * wm[2];
        w[n - 2] = (node_trapezoid(x, n - 2) - node_e(x, n - 3) * wp[n - 3]) - node_e(x, n - 2) * w0[n - 2];
    }
    else {   /* n == 3: the one interior node is both */
        w[1] = node_trapezoid(x, 1) - node_e(x, 1) * w0[1];
    }
    for (Py_ssize_t i = 2; i < n - 2; i++) {
        w[i] = ((node_trapezoid(x, i) - node_e(x, i - 1) * wp[i - 1]) - node_e(x, i) * w0[i]) -
               node_e(x, i + 1) * wm[i + 1];
    }
    w[0] = w_first;
    w[n - 1] = w_last;
    for (int j = 0; j < 3; j++) {
        w[j] -= e_first * D.ends[j];
        w[n - 1 - j] -= e_last * D.ends_r[j];
    }
}

/* integral_weights(x, wm, w0, wp, ends, ends_r, out) */
static PyObject *
py_integral_weights(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("integral_weights", nargs, 7) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    const double *x = vector(&b, args[0], &n, 0, "x");
    double *w;
    Derivative D;
    if (x == NULL || check_nodes(n) < 0 || derivative_args(&b, args + 1, n, &D) < 0 ||
        (w = output(&b, args[6], n, "out")) == NULL) {
        goto done;
    }
    Py_BEGIN_ALLOW_THREADS
    integral_core(n, x, &D, w);
    Py_END_ALLOW_THREADS
    result = Py_NewRef(args[6]);
done:
    release_all(&b);
    return result;
}

/* 1 if x[0..n) is finite and strictly increasing (flags as selects, so that the loop vectorises): every
 * comparison true (none with a NaN) between finite ends leaves every node between them finite */
static int
nodes_increasing(Py_ssize_t n, const double *restrict x)
{
    double bad = isfinite(x[0]) && isfinite(x[n - 1]) ? 0.0 : 1.0;
    for (Py_ssize_t i = 1; i < n; i++) {
        bad = x[i] > x[i - 1] ? bad : 1.0;
    }
    return bad == 0.0;
}

/* sqrt(J), the Liouville term c, beta = J'/(2J) and phi = 1/sqrt(J) at node x of the polar metric J = x.
 * Returned as values: stored through pointer arguments, GCC could no longer tell the rows apart and left
 * operator_loop scalar. */
typedef struct {
    double sj, lv, beta, phi;
} Metric;

static inline Metric
polar_metric(double x)
{
    double s = sqrt(x);
    Metric m = {s, 0.25 / (x * x), 0.5 / x, 1.0 / s};
    return m;
}

/* The steady operator's node-by-node rows, from the cells' reciprocals: the compact weights and the cells
 * h-, h+ (length n - 2), the first-derivative diagonals wm, w0, wp (their ends are derivative_ends') and the
 * metric's sj, lv, beta, phi (length n), J = x (polar) or 1. A polar metric is formed in the loop over the
 * interior nodes, so that its divisions and square root overlap the weights' products rather than follow
 * them; the two metrics in two loops, as one loop branching on ``polar`` is too big for GCC to unswitch
 * (a Cartesian operator then paid the polar divisions). */
static void
operator_loop(Py_ssize_t n, const double *restrict x, int polar, double *restrict wl, double *restrict wd,
              double *restrict wu, double *restrict dl0, double *restrict d0, double *restrict du0,
              double *restrict hm, double *restrict hp, double *restrict wm, double *restrict w0,
              double *restrict wp, double *restrict sj, double *restrict lv, double *restrict beta,
              double *restrict phi)
{
    cell_reciprocals(n, x, dl0, du0);
    if (polar) {
        for (Py_ssize_t j = 0; j < n - 2; j++) {
            double h_minus = x[j + 1] - x[j], h_plus = x[j + 2] - x[j + 1];
            hm[j] = h_minus;
            hp[j] = h_plus;
            compact_row(h_minus, h_plus, dl0[j], du0[j], wl + j, wd + j, wu + j, d0 + j);
            derivative_row(h_minus, h_plus, dl0[j], du0[j], wm + j + 1, w0 + j + 1, wp + j + 1);
            Metric m = polar_metric(x[j + 1]);
            sj[j + 1] = m.sj;
            lv[j + 1] = m.lv;
            beta[j + 1] = m.beta;
            phi[j + 1] = m.phi;
        }
        for (Py_ssize_t i = 0; i < n; i += n - 1) {   /* the end nodes */
            Metric m = polar_metric(x[i]);
            sj[i] = m.sj;
            lv[i] = m.lv;
            beta[i] = m.beta;
            phi[i] = m.phi;
        }
    }
    else {
        for (Py_ssize_t j = 0; j < n - 2; j++) {   /* the polar loop's rows less the metric */
            double h_minus = x[j + 1] - x[j], h_plus = x[j + 2] - x[j + 1];
            hm[j] = h_minus;
            hp[j] = h_plus;
            compact_row(h_minus, h_plus, dl0[j], du0[j], wl + j, wd + j, wu + j, d0 + j);
            derivative_row(h_minus, h_plus, dl0[j], du0[j], wm + j + 1, w0 + j + 1, wp + j + 1);
        }
        for (Py_ssize_t i = 0; i < n; i++) {
            sj[i] = 1.0;
            lv[i] = 0.0;
            beta[i] = 0.0;
            phi[i] = 1.0;
        }
    }
}

/* Weights (A, B, C) with u_1 - u_0 - h1 u'_0 = A u''_0 + B u''_1 + C u''_2 exact to degree 4 (a zero-flux
 * end's compact closure), with cells h1 then h2 inwards; pow as Python's float ** int evaluates it. */
static void
neumann_weights(double h1, double h2, double *w)
{
    double t = h1 + h2;
    double c = -pow(h1, 4.0) / (12.0 * t * h2);
    double b = h1 * h1 / 6.0 + pow(h1, 3.0) / (12.0 * h2);
    w[0] = 0.5 * h1 * h1 - b - c;
    w[1] = b;
    w[2] = c;
}

/* steady_operator(x, polar, dirichlet_a, dirichlet_b, data) -> (guard, increasing)
 *
 * Every mesh array of the steady operator in one call, into ``data`` (OP_SIZE(n) values, the OP_* layout):
 * rows of n, sqrt(J), the Liouville term c, beta = J'/(2J), phi = 1/sqrt(J), the derivative diagonals wm,
 * w0, wp and the quadrature weights; rows of n - 2, the compact weights wl, wd, wu, dl0, d0, du0 and the
 * cells h-, h+; the one-sided derivative weights at each end (3 each); the drive iterate's boundary data
 * template (BC_SIZE: Dirichlet flags, zero-flux closure weights, end cells and beta; values zero). J = x
 * (polar) or 1. ``increasing``: the nodes are finite and strictly increasing (else nothing else is
 * meaningful, and nothing is written). */
static PyObject *
py_steady_operator(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("steady_operator", nargs, 5) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    const double *x = vector(&b, args[0], &n, 0, "x");
    int polar = PyObject_IsTrue(args[1]);
    int dirichlet_a = PyObject_IsTrue(args[2]), dirichlet_b = PyObject_IsTrue(args[3]);
    if (x == NULL || polar < 0 || dirichlet_a < 0 || dirichlet_b < 0 || check_nodes(n) < 0) {
        goto done;
    }
    double *data = block(&b, args[4], OP_SIZE(n), "data");
    if (data == NULL) {
        goto done;
    }
    double guard = 0.0;
    int increasing = 1;
    Py_BEGIN_ALLOW_THREADS
    increasing = nodes_increasing(n, x);
    if (increasing) {
        double *ends = OP_ENDS(data, n);
        double *wl = OP_INNER(data, n, OP_WL), *wu = OP_INNER(data, n, OP_WU);
        double *wm = OP_FULL(data, n, OP_WM), *w0 = OP_FULL(data, n, OP_W0), *wp = OP_FULL(data, n, OP_WP);
        operator_loop(n, x, polar, wl, OP_INNER(data, n, OP_WD), wu, OP_INNER(data, n, OP_DL0),
                      OP_INNER(data, n, OP_D0), OP_INNER(data, n, OP_DU0), OP_INNER(data, n, OP_HM),
                      OP_INNER(data, n, OP_HP), wm, w0, wp, OP_FULL(data, n, OP_SQRT_J),
                      OP_FULL(data, n, OP_LIOUVILLE), OP_FULL(data, n, OP_BETA), OP_FULL(data, n, OP_PHI));
        guard = compact_guard(n, x, wl, wu);
        derivative_ends(n, x, wm, w0, wp, ends, ends + 3);
        Derivative D = {wm, w0, wp, ends, ends + 3};
        integral_core(n, x, &D, OP_FULL(data, n, OP_QUAD));
        /* the boundary data template of the drive iterate (BC_* layout; the values are the iterate's) */
        double *bc = OP_BC(data, n);
        const double *beta = OP_FULL(data, n, OP_BETA);
        double h0 = x[1] - x[0], h1 = x[2] - x[1], hl = x[n - 1] - x[n - 2], hl2 = x[n - 2] - x[n - 3];
        memset(bc, 0, BC_SIZE * sizeof(double));
        bc[BC_DIRICHLET_A] = dirichlet_a;
        bc[BC_DIRICHLET_B] = dirichlet_b;
        neumann_weights(h0, h1, bc + BC_NEUMANN_A);
        neumann_weights(hl, hl2, bc + BC_NEUMANN_B);
        bc[BC_H_A] = h0;
        bc[BC_H_B] = hl;
        bc[BC_BETA_A] = beta[0];          /* beta at the ends */
        bc[BC_BETA_B] = beta[n - 1];
    }
    Py_END_ALLOW_THREADS
    result = Py_BuildValue("(dO)", guard, increasing ? Py_True : Py_False);
done:
    release_all(&b);
    return result;
}

/* ------------------------------------------------------------------------------------------------------ */
/* clustered mesh (its own file)                                                                          */
#include "_mesh.h"

/* ------------------------------------------------------------------------------------------------------ */
/* self-check                                                                                             */

/* Nodes a block of the self-check's passes: their scratch (w, f, fa) stays in L1, and no work array is
 * allocated. A power of two (row_maxima_result halves the rows' maxima). */
enum { CHECK_BLOCK = 256 };

/* The profile test's running flags (see profile_block) */
typedef struct {
    double negative, rises;
} ProfileFlags;

/* 1.0 if the speeds w[0..count) are not non-increasing towards the fixed wall (NaN fails), else ``rises``
 * (flags as selects, so that the loop vectorises) */
static double
speed_rises(const double *restrict w, Py_ssize_t count, int fixed_at_b, double rises)
{
    for (Py_ssize_t l = 0; l + 1 < count; l++) {
        int falls = fixed_at_b ? w[l + 1] <= w[l] : w[l] <= w[l + 1];
        rises = falls ? rises : 1.0;
    }
    return rises;
}

/* The profile's sign and shape tests on nodes [s, e): the fluidity g < 0 somewhere, and w = v / factor (the
 * angular or plain speed) not non-increasing from the driven end to the fixed wall between nodes
 * s - 1 .. e - 1 (NaN fails). */
static void
profile_block(Py_ssize_t s, Py_ssize_t e, const double *restrict g, const double *restrict v,
              const double *restrict factor, int fixed_at_b, ProfileFlags *flags)
{
    double w[CHECK_BLOCK + 1];
    const Py_ssize_t lo = s > 0 ? s - 1 : 0;
    double negative = flags->negative;
    for (Py_ssize_t i = lo; i < e; i++) {
        negative = g[i] < 0.0 ? 1.0 : negative;
        w[i - lo] = v[i] / factor[i];
    }
    flags->negative = negative;
    flags->rises = speed_rises(w, e - lo, fixed_at_b, flags->rises);
}

/* The profile check's code from its flags: 0 valid, 1 g < 0 somewhere, 2 the fixed wall's speed is not zero,
 * 3 the speed is not monotone between its wall values */
static int
profile_code(Py_ssize_t n, const double *v, const double *factor, int fixed_at_b, const ProfileFlags *flags)
{
    const Py_ssize_t wall = fixed_at_b ? n - 1 : 0;
    if (flags->negative != 0.0) {
        return 1;
    }
    if (v[wall] / factor[wall] != 0.0) {
        return 2;
    }
    return flags->rises != 0.0 ? 3 : 0;
}

/* profile_check's code (see profile_code), block by block */
static int
profile_core(Py_ssize_t n, const double *g, const double *v, const double *factor, int fixed_at_b)
{
    ProfileFlags flags = {0.0, 0.0};
    for (Py_ssize_t s = 0; s < n; s += CHECK_BLOCK) {
        profile_block(s, s + CHECK_BLOCK < n ? s + CHECK_BLOCK : n, g, v, factor, fixed_at_b, &flags);
    }
    return profile_code(n, v, factor, fixed_at_b, &flags);
}

/* profile_check(g, v, factor, fixed_at_b) -> 0 valid, 1 g < 0 somewhere, 2 the fixed wall's speed is not
 * zero, 3 the speed is not monotone between its wall values */
static PyObject *
py_profile_check(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("profile_check", nargs, 4) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    const double *g = vector(&b, args[0], &n, 0, "g");
    const double *v = g == NULL || check_nodes(n) < 0 ? NULL : input(&b, args[1], n, "v");
    const double *factor = v == NULL ? NULL : input(&b, args[2], n, "factor");
    int fixed_at_b = PyObject_IsTrue(args[3]);
    if (factor == NULL || fixed_at_b < 0) {
        goto done;
    }
    int status;
    Py_BEGIN_ALLOW_THREADS
    status = profile_core(n, g, v, factor, fixed_at_b);
    Py_END_ALLOW_THREADS
    result = PyLong_FromLong(status);
done:
    release_all(&b);
    return result;
}

/* Largest relative residual of the interior rows of u'' = Q u - G at a given u, each row in difference form
 *     dl0 (u[i-1] - u[i]) + du0 (u[i+1] - u[i]) = wl f[i-1] + wd f[i] + wu f[i+1],  f = Q u - G,
 * with Q = k - c and G = k gl sqrt_j, against its own rounding scale (the sum of its terms' magnitudes,
 * plus floor). The rows are formed here from the coefficients, not taken from the assembled system, so
 * the check sees the equations themselves. NaN anywhere gives NaN. */

/* The rows' equation: the coefficients and u (k, gl, sqrt_j, liouville, u: n nodes; the weights and dl0, du0:
 * the n - 2 interior rows) */
typedef struct {
    const double *k, *gl, *sj, *c, *u, *wl, *wd, *wu, *dl0, *du0;
    double floor_;
} CheckedRows;

/* The largest of m and r, NaN if either is (| rather than ||, so that the loops vectorise) */
static inline double
sticky_max(double r, double m)
{
    return ((r > m) | (r != r)) ? r : m;
}

/* The rows' running maxima, position by position in a block, so that finding them is no reduction and the
 * rows' loop still vectorises (a pass of its own, one chain of compare-and-branch with an isnan test, cost
 * ~0.6 us more at n = 2000) */
typedef struct {
    double worst[CHECK_BLOCK];
} RowMaxima;

static void
row_maxima_init(RowMaxima *m)
{
    for (int j = 0; j < CHECK_BLOCK; j++) {
        m->worst[j] = 0.0;
    }
}

/* The profile that steady_check tests with the rows (see profile_block): g, v, factor, the fixed wall */
typedef struct {
    const double *g, *v, *factor;
    int fixed_at_b;
} CheckedProfile;

/* The relative residuals of rows [a, z) (1 <= a < z <= n - 1) into ``m``: f = Q u - G and its rounding scale
 * at nodes a - 1 .. z, then each row's residual, in loops that vectorise (the same operations, in the same
 * order, as one loop carrying f from row to row). With a profile ``P``, also its tests on nodes a - 1 .. z
 * into ``flags`` (profile_block's): g's sign in the nodes' loop, and the speed w = v / factor in the rows'
 * loop, whose products and sums leave room for a second division (a pass of its own waited on one). */
static void
residual_block(Py_ssize_t a, Py_ssize_t z, const CheckedRows *R, RowMaxima *m, const CheckedProfile *P,
               ProfileFlags *flags)
{
    const double *restrict k = R->k, *restrict gl = R->gl, *restrict sj = R->sj, *restrict c = R->c;
    const double *restrict u = R->u, *restrict wl = R->wl, *restrict wd = R->wd, *restrict wu = R->wu;
    const double *restrict dl0 = R->dl0, *restrict du0 = R->du0;
    const double floor_ = R->floor_;
    const int profile = P != NULL;
    const double *restrict g = profile ? P->g : u, *restrict v = profile ? P->v : u;
    const double *restrict factor = profile ? P->factor : u;
    double f[CHECK_BLOCK + 2], fa[CHECK_BLOCK + 2], w[CHECK_BLOCK + 2], *restrict worst = m->worst;
    double negative = 0.0;
    const Py_ssize_t lo = a - 1;   /* f[l], fa[l], w[l]: node lo + l */
    for (Py_ssize_t i = lo; i <= z; i++) {
        double qu = (k[i] - c[i]) * u[i], big = k[i] * gl[i] * sj[i];
        f[i - lo] = qu - big;
        fa[i - lo] = fabs(qu) + fabs(big);
        if (profile) {
            negative = g[i] < 0.0 ? 1.0 : negative;
        }
    }
    for (Py_ssize_t i = a; i < z; i++) {
        Py_ssize_t j = i - 1, l = i - lo;   /* the row's weights, its node in f */
        double lhs = dl0[j] * (u[i - 1] - u[i]) + du0[j] * (u[i + 1] - u[i]);
        double res = fabs(lhs - (wl[j] * f[l - 1] + wd[j] * f[l] + wu[j] * f[l + 1]));
        double scale = (dl0[j] * fabs(u[i - 1]) + du0[j] * fabs(u[i + 1]) + (dl0[j] + du0[j]) * fabs(u[i])
                        + fabs(wl[j]) * fa[l - 1] + fabs(wd[j]) * fa[l] + fabs(wu[j]) * fa[l + 1]);
        worst[i - a] = sticky_max(res / (scale + floor_), worst[i - a]);
        if (profile) {
            w[l] = v[i] / factor[i];
        }
    }
    if (profile) {
        w[0] = v[lo] / factor[lo];
        w[z - lo] = v[z] / factor[z];
        flags->negative = negative != 0.0 ? 1.0 : flags->negative;
        flags->rises = speed_rises(w, z - lo + 1, P->fixed_at_b, flags->rises);
    }
}

/* The largest relative row residual of ``m`` (at least 0; NaN if any was NaN), halving its positions */
static double
row_maxima_result(RowMaxima *m)
{
    double *restrict worst = m->worst;
    for (int half = CHECK_BLOCK / 2; half > 0; half /= 2) {
        for (int j = 0; j < half; j++) {
            worst[j] = sticky_max(worst[j + half], worst[j]);
        }
    }
    return worst[0] != worst[0] ? NAN : worst[0];
}

/* The rows of block [s, e) of nodes (the interior ones among them), and a profile's tests on their nodes */
static void
residual_rows(Py_ssize_t n, Py_ssize_t s, Py_ssize_t e, const CheckedRows *R, RowMaxima *m,
              const CheckedProfile *P, ProfileFlags *flags)
{
    const Py_ssize_t a = s > 1 ? s : 1, z = e < n - 1 ? e : n - 1;
    if (a < z) {
        residual_block(a, z, R, m, P, flags);
    }
}

/* The largest relative row residual (see py_row_residual; NaN if any is NaN) */
static double
row_residual_core(Py_ssize_t n, const CheckedRows *R)
{
    RowMaxima m;
    row_maxima_init(&m);
    for (Py_ssize_t s = 0; s < n; s += CHECK_BLOCK) {
        residual_rows(n, s, s + CHECK_BLOCK < n ? s + CHECK_BLOCK : n, R, &m, NULL, NULL);
    }
    return row_maxima_result(&m);
}

static PyObject *
py_row_residual(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    static const char *names[] = {"k", "gl", "sqrt_j", "liouville", "u", "wl", "wd", "wu", "dl0", "du0"};
    if (check_nargs("row_residual", nargs, 11) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    Py_ssize_t n = -1;
    const double *k = vector(&b, args[0], &n, 0, names[0]);
    if (k == NULL || check_nodes(n) < 0) {
        goto done;
    }
    const double *full[4], *inner[5];
    for (int i = 0; i < 4; i++) {
        if ((full[i] = input(&b, args[1 + i], n, names[1 + i])) == NULL) {
            goto done;
        }
    }
    for (int i = 0; i < 5; i++) {
        if ((inner[i] = input(&b, args[5 + i], n - 2, names[5 + i])) == NULL) {
            goto done;
        }
    }
    double floor_ = PyFloat_AsDouble(args[10]);
    if (floor_ == -1.0 && PyErr_Occurred()) {
        goto done;
    }
    const CheckedRows R = {k, full[0], full[1], full[2], full[3], inner[0], inner[1], inner[2], inner[3], inner[4],
                           floor_};
    double worst;
    Py_BEGIN_ALLOW_THREADS
    worst = row_residual_core(n, &R);
    Py_END_ALLOW_THREADS
    result = PyFloat_FromDouble(worst);
done:
    release_all(&b);
    return result;
}

/* A Dirichlet end's row |u_end - value| / (|value| + floor), or -1 (none: not a Dirichlet end) */
static double
end_row(PyObject *value, double u_end, double floor_, int *error)
{
    if (value == Py_None) {
        return -1.0;
    }
    double v = PyFloat_AsDouble(value);
    if (v == -1.0 && PyErr_Occurred()) {
        *error = 1;
        return NAN;
    }
    return fabs(u_end - v) / (fabs(v) + floor_);
}

/* steady_check(arrays, u, g, v, factor, fixed_at_b, k, gl, operator, weights, floor, value_a, value_b)
 *     -> (first non-finite array, profile code, largest row residual)
 *
 * The steady self-check's compiled tests in one call, each the kernel it fuses: first_nonfinite over the
 * tuple ``arrays``; profile_check(g, v, factor, fixed_at_b); and the largest relative residual of the
 * discrete equations: row_residual's interior rows (sqrt(J), the Liouville term, dl0 and du0 read from the
 * operator's data, OP_* layout; the weights wl, wd, wu the operator's own if ``weights`` is None, else its
 * rows, a block of 3 (n - 2) as the iterate blended them) and, at an end whose
 * ``value`` (u there, derived by the caller from the boundary condition) is given rather than None,
 * |u_end - value| / (|value| + floor). NaN in any row gives NaN. Every test runs whatever the others find:
 * the caller reports them in its order. */
static PyObject *
py_steady_check(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (check_nargs("steady_check", nargs, 13) < 0) {
        return NULL;
    }
    PyObject *arrays = args[0];
    if (!PyTuple_Check(arrays) || PyTuple_GET_SIZE(arrays) > MAX_BUFFERS - 12) {
        PyErr_Format(PyExc_TypeError, "steady_check: arrays must be a tuple of at most %d arrays", MAX_BUFFERS - 12);
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    const Py_ssize_t count = PyTuple_GET_SIZE(arrays);
    const double *data[MAX_BUFFERS];
    Py_ssize_t sizes[MAX_BUFFERS];
    for (Py_ssize_t j = 0; j < count; j++) {
        sizes[j] = -1;
        if ((data[j] = vector(&b, PyTuple_GET_ITEM(arrays, j), &sizes[j], 0, "an array")) == NULL) {
            goto done;
        }
    }
    Py_ssize_t n = -1;
    const double *u = vector(&b, args[1], &n, 0, "u");
    if (u == NULL || check_nodes(n) < 0) {
        goto done;
    }
    const double *full[5];
    static const int full_at[] = {2, 3, 4, 6, 7};
    static const char *full_names[] = {"g", "v", "factor", "k", "gl"};
    for (int i = 0; i < 5; i++) {
        if ((full[i] = input(&b, args[full_at[i]], n, full_names[i])) == NULL) {
            goto done;
        }
    }
    const double *op = any_block(&b, args[8], OP_SIZE(n), 0, "the operator's data");
    if (op == NULL) {
        goto done;
    }
    const double *inner[3] = {OP_INNER(op, n, OP_WL), OP_INNER(op, n, OP_WD), OP_INNER(op, n, OP_WU)};
    if (args[9] != Py_None) {
        const double *w = any_block(&b, args[9], 3 * (n - 2), 0, "weights");
        if (w == NULL) {
            goto done;
        }
        inner[0] = w;
        inner[1] = w + (n - 2);
        inner[2] = w + 2 * (n - 2);
    }
    int fixed_at_b = PyObject_IsTrue(args[5]);
    double floor_ = PyFloat_AsDouble(args[10]);
    if (fixed_at_b < 0 || (floor_ == -1.0 && PyErr_Occurred())) {
        goto done;
    }
    int error = 0;
    double row_a = end_row(args[11], u[0], floor_, &error), row_b = end_row(args[12], u[n - 1], floor_, &error);
    if (error) {
        goto done;
    }
    const CheckedRows R = {full[3], full[4], OP_FULL(op, n, OP_SQRT_J), OP_FULL(op, n, OP_LIOUVILLE), u, inner[0],
                           inner[1], inner[2], OP_INNER(op, n, OP_DL0), OP_INNER(op, n, OP_DU0), floor_};
    const double *g = full[0], *v = full[1], *factor = full[2];
    long found = -1;
    int shape;
    double worst;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t j = 0; j < count && found < 0; j++) {
        if (!all_finite(data[j], sizes[j])) {
            found = (long)j;
        }
    }
    /* the rows and the profile's tests, block by block (CHECK_BLOCK nodes), each block's data in L1 */
    const CheckedProfile P = {g, v, factor, fixed_at_b};
    ProfileFlags flags = {0.0, 0.0};
    RowMaxima maxima;
    row_maxima_init(&maxima);
    for (Py_ssize_t s = 0; s < n; s += CHECK_BLOCK) {
        residual_rows(n, s, s + CHECK_BLOCK < n ? s + CHECK_BLOCK : n, &R, &maxima, &P, &flags);
    }
    shape = profile_code(n, v, factor, fixed_at_b, &flags);
    worst = row_maxima_result(&maxima);
    /* the ends' rows (NaN anywhere stays NaN) */
    for (int e = 0; e < 2; e++) {
        double row = e == 0 ? row_a : row_b;
        if (isnan(row)) {
            worst = NAN;
        }
        else if (!isnan(worst) && row > worst) {
            worst = row;
        }
    }
    Py_END_ALLOW_THREADS
    result = Py_BuildValue("(lid)", found, shape, worst);
done:
    release_all(&b);
    return result;
}

/* first_nonfinite(*arrays) -> index of the first array holding a NaN or an infinity, or -1 (the
 * self-check's test of every field in one call) */
static PyObject *
py_first_nonfinite(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    if (nargs > MAX_BUFFERS) {
        PyErr_Format(PyExc_TypeError, "first_nonfinite() takes at most %d arrays", MAX_BUFFERS);
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    const double *data[MAX_BUFFERS];
    Py_ssize_t sizes[MAX_BUFFERS];
    for (Py_ssize_t j = 0; j < nargs; j++) {
        sizes[j] = -1;
        if ((data[j] = vector(&b, args[j], &sizes[j], 0, "an array")) == NULL) {
            goto done;
        }
    }
    long found = -1;
    Py_BEGIN_ALLOW_THREADS
    for (Py_ssize_t j = 0; j < nargs && found < 0; j++) {
        if (!all_finite(data[j], sizes[j])) {
            found = (long)j;
        }
    }
    Py_END_ALLOW_THREADS
    result = PyLong_FromLong(found);
done:
    release_all(&b);
    return result;
}

/* ------------------------------------------------------------------------------------------------------ */
/* the material law, generated from ngflow/rheology/laws.py (see ngflow.numerics._lawgen)                 */

/* law_info(index) -> (n_inputs, n_outputs, n_stages, n_powers of each stage) */
static PyObject *
py_law_info(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    const LawKernel *kernel;
    if (check_nargs("law_info", nargs, 1) < 0 || law_index(args[0], &kernel) < 0) {
        return NULL;
    }
    PyObject *powers = PyTuple_New(kernel->n_stages);
    if (powers == NULL) {
        return NULL;
    }
    for (int s = 0; s < kernel->n_stages; s++) {
        PyTuple_SET_ITEM(powers, s, PyLong_FromLong(kernel->n_powers[s]));
    }
    return Py_BuildValue("iiiN", kernel->n_inputs, kernel->n_outputs, kernel->n_stages, powers);
}

/* law_exponents(index, params) -> the exponents of the kernel's array powers, in stage order */
static PyObject *
py_law_exponents(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    const LawKernel *kernel;
    if (check_nargs("law_exponents", nargs, 2) < 0 || law_index(args[0], &kernel) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    const double *par = input(&b, args[1], LAW_NPARAMS, "params");
    if (par != NULL) {
        int count = 0;
        for (int s = 0; s < kernel->n_stages; s++) {
            count += kernel->n_powers[s];
        }
        double exps[LAW_MAX_ARRAYS];
        kernel->exponents(par, exps);
        result = PyTuple_New(count);
        for (int j = 0; result != NULL && j < count; j++) {
            PyTuple_SET_ITEM(result, j, PyFloat_FromDouble(exps[j]));
        }
    }
    release_all(&b);
    return result;
}

/* law_stage(index, stage, params, *inputs, *outputs): one stage's loop. Inputs: the kernel's arrays, then
 * the powers of the earlier stages; outputs: the bases of this stage's powers, or (last stage) the
 * kernel's outputs. All of one length. */
static PyObject *
py_law_stage(PyObject *module, PyObject *const *args, Py_ssize_t nargs)
{
    const LawKernel *kernel;
    if (nargs < 3) {
        PyErr_SetString(PyExc_TypeError, "law_stage() takes at least 3 arguments");
        return NULL;
    }
    if (law_index(args[0], &kernel) < 0) {
        return NULL;
    }
    long stage = PyLong_AsLong(args[1]);
    if (stage == -1 && PyErr_Occurred()) {
        return NULL;
    }
    if (stage < 0 || stage >= kernel->n_stages) {
        PyErr_Format(PyExc_ValueError, "stage must be in [0, %d), got %ld", kernel->n_stages, stage);
        return NULL;
    }
    int n_in = kernel->n_inputs, n_out = stage == kernel->n_stages - 1 ? kernel->n_outputs
                                                                          : kernel->n_powers[stage];
    for (long s = 0; s < stage; s++) {
        n_in += kernel->n_powers[s];
    }
    if (check_nargs("law_stage", nargs, 3 + n_in + n_out) < 0) {
        return NULL;
    }
    Buffers b = {.count = 0};
    PyObject *result = NULL;
    const double *in[LAW_MAX_ARRAYS];
    double *out[LAW_MAX_ARRAYS];
    Py_ssize_t n = -1;
    const double *par = input(&b, args[2], LAW_NPARAMS, "params");
    if (par == NULL) {
        goto done;
    }
    for (int i = 0; i < n_in; i++) {
        if ((in[i] = vector(&b, args[3 + i], &n, 0, "a law input")) == NULL) {
            goto done;
        }
    }
    for (int j = 0; j < n_out; j++) {
        if ((out[j] = vector(&b, args[3 + n_in + j], &n, 1, "a law output")) == NULL) {
            goto done;
        }
    }
    Py_BEGIN_ALLOW_THREADS
    kernel->stage[stage](n, par, in, out);
    Py_END_ALLOW_THREADS
    result = Py_NewRef(Py_None);
done:
    release_all(&b);
    return result;
}

/* ------------------------------------------------------------------------------------------------------ */
/* module                                                                                                 */

static PyMethodDef methods[] = {
    {"iterate", (PyCFunction)(void (*)(void))py_iterate, METH_FASTCALL,
     "iterate(k, dk, gl, dgl, shape, sqrt_j, liouville, wl, wd, wu, dl0, d0, du0, bc, cu, s, derivative, out)"
     " -> (out, V, dV/dS)\n\nOne drive iterate; see ngflow.numerics._kernels.iterate."},
    {"solve_tridiagonal", (PyCFunction)(void (*)(void))py_solve_tridiagonal, METH_FASTCALL,
     "solve_tridiagonal(dl, d, du, r, out) -> out\n\nSolve of the rows dl[i] u[i-1] + d[i] u[i] + du[i] u[i+1]"
     " = r[i] (dl[0], du[-1] unused; at least 3 rows), without pivoting, as iterate() does."},
    {"compact_weights", (PyCFunction)(void (*)(void))py_compact_weights, METH_FASTCALL,
     "compact_weights(x, wl, wd, wu, dl0, d0, du0) -> guard\n\nSee ngflow.numerics._kernels.compact_weights."},
    {"derivative_diagonals", (PyCFunction)(void (*)(void))py_derivative_diagonals, METH_FASTCALL,
     "derivative_diagonals(x, wm, w0, wp, ends, ends_r)\n\nSee ngflow.numerics.quadrature."},
    {"apply_derivative", (PyCFunction)(void (*)(void))py_apply_derivative, METH_FASTCALL,
     "apply_derivative(wm, w0, wp, ends, ends_r, f, out) -> out\n\nSee ngflow.numerics.quadrature."},
    {"cumulative_integral", (PyCFunction)(void (*)(void))py_cumulative_integral, METH_FASTCALL,
     "cumulative_integral(x, f, wm, w0, wp, ends, ends_r, from_end, positive, out) -> out\n\n"
     "See ngflow.numerics.quadrature."},
    {"row_residual", (PyCFunction)(void (*)(void))py_row_residual, METH_FASTCALL,
     "row_residual(k, gl, sqrt_j, liouville, u, wl, wd, wu, dl0, du0, floor) -> float\n\n"
     "Largest relative residual of the interior rows; see ngflow.numerics._kernels.row_residual."},
    {"integral_weights", (PyCFunction)(void (*)(void))py_integral_weights, METH_FASTCALL,
     "integral_weights(x, wm, w0, wp, ends, ends_r, out) -> out\n\nSee ngflow.numerics.quadrature."},
    {"steady_operator", (PyCFunction)(void (*)(void))py_steady_operator, METH_FASTCALL,
     "steady_operator(x, polar, dirichlet_a, dirichlet_b, data) -> (guard, increasing)\n\n"
     "The steady operator's mesh "
     "arrays in one call; see ngflow.numerics.compact.SteadyOperator."},
    {"blend_weights", (PyCFunction)(void (*)(void))py_blend_weights, METH_FASTCALL,
     "blend_weights(k, liouville, wl, wd, wu, hm, hp, guard, limit, bl, bd, bu) -> blended rows\n\n"
     "See ngflow.numerics.compact.SteadyOperator.weights."},
    {"drive_stress", (PyCFunction)(void (*)(void))py_drive_stress, METH_FASTCALL,
     "drive_stress(s, eps, mu_s, shape, shape_dev, shape_rel, mu, excess)\n\nThe friction at a drive stress."},
    {"drive_iterate", (PyCFunction)(void (*)(void))py_drive_iterate, METH_FASTCALL,
     "drive_iterate(static, s, eps, derivative, fields, weights, u) -> (V, dV/dS, blended, finite)\n\n"
     "One whole drive iterate; see ngflow.solvers.steady."},
    {"level_arrays", (PyCFunction)(void (*)(void))py_level_arrays, METH_FASTCALL,
     "level_arrays(shape, pressure, weight, scale, operator, m_max, arrays) -> int\n\n"
     "A drive level's S-independent arrays, after checking the stress field (0: valid)."},
    {"drive_newton", (PyCFunction)(void (*)(void))py_drive_newton, METH_FASTCALL,
     "drive_newton(static, s_y, log_target, t, rtol, maxiter, fields0, fields1, weights0, weights1, u0, u1)\n"
     "    -> (t, iterations, status, residual, slope, slot, V, s, eps, blended)\n\n"
     "Newton's method for the drive stress on one level, every iterate in C; see ngflow.solvers.steady."},
    {"drive_local_guess", (PyCFunction)(void (*)(void))py_drive_local_guess, METH_FASTCALL,
     "drive_local_guess(static, s_y, log_target) -> t\n\nThe local law's starting t = log(S/S_y - 1)."},
    {"mesh_build", (PyCFunction)(void (*)(void))py_mesh_build, METH_FASTCALL,
     "mesh_build(params, centres, uniform_fraction, graded_pieces, tol, a, b, out) -> bisections (-2: no "
     "clustering, the nodes uniform); see _mesh.h"},
    {"steady_profile", (PyCFunction)(void (*)(void))py_steady_profile, METH_FASTCALL,
     "steady_profile(x, u, phi, mu, weight, factor, wm, w0, wp, ends, ends_r, from_end, g, gdot, v) -> None\n\n"
     "The steady solution's fluidity, shear rate and velocity profiles in one call."},
    {"steady_fields", (PyCFunction)(void (*)(void))py_steady_fields, METH_FASTCALL,
     "steady_fields(x, operator, u, mu, gl, pressure, weight, factor, from_end, law_index, params, out) -> None\n\n"
     "A steady solution's fields in one call; see ngflow.numerics._kernels.steady_fields."},
    {"profile_check", (PyCFunction)(void (*)(void))py_profile_check, METH_FASTCALL,
     "profile_check(g, v, factor, fixed_at_b) -> int\n\nThe steady self-check's sign and monotonicity tests."},
    {"steady_check", (PyCFunction)(void (*)(void))py_steady_check, METH_FASTCALL,
     "steady_check(arrays, u, g, v, factor, fixed_at_b, k, gl, operator, weights, floor, value_a, value_b)"
     " -> (first non-finite array, profile code, largest row residual)\n\n"
     "The steady self-check's compiled tests in one call; see ngflow.numerics._kernels.steady_check."},
    {"first_nonfinite", (PyCFunction)(void (*)(void))py_first_nonfinite, METH_FASTCALL,
     "first_nonfinite(*arrays) -> int\n\nIndex of the first array holding a NaN or an infinity, else -1."},
    {"law_info", (PyCFunction)(void (*)(void))py_law_info, METH_FASTCALL,
     "law_info(index) -> (n_inputs, n_outputs, n_stages, n_powers)\n\nShape of a generated law kernel."},
    {"law_exponents", (PyCFunction)(void (*)(void))py_law_exponents, METH_FASTCALL,
     "law_exponents(index, params) -> tuple\n\nExponents of a generated law kernel's array powers."},
    {"law_stage", (PyCFunction)(void (*)(void))py_law_stage, METH_FASTCALL,
     "law_stage(index, stage, params, *inputs, *outputs) -> None\n\nOne stage of a generated law kernel; "
     "see ngflow.numerics._kernels.CompiledLaw."},
    {NULL, NULL, 0, NULL},
};

static int
exec_module(PyObject *m)
{
    static const struct {
        const char *name;
        int value;
    } constants[] = {
        {"BC_DIRICHLET_A", BC_DIRICHLET_A}, {"BC_DIRICHLET_B", BC_DIRICHLET_B},
        {"BC_VALUE_A", BC_VALUE_A}, {"BC_VALUE_B", BC_VALUE_B},
        {"BC_DVALUE_A", BC_DVALUE_A}, {"BC_DVALUE_B", BC_DVALUE_B},
        {"BC_NEUMANN_A", BC_NEUMANN_A}, {"BC_NEUMANN_B", BC_NEUMANN_B},
        {"BC_H_A", BC_H_A}, {"BC_H_B", BC_H_B},
        {"BC_BETA_A", BC_BETA_A}, {"BC_BETA_B", BC_BETA_B},
        {"BC_SIZE", BC_SIZE},
        {"MESH_SLOPE", MESH_SLOPE}, {"MESH_DA", MESH_DA}, {"MESH_DB", MESH_DB}, {"MESH_LB", MESH_LB},
        {"MESH_DI", MESH_DI}, {"MESH_EPS", MESH_EPS}, {"MESH_ROOTS", MESH_ROOTS},
        {"MESH_OFFSET", MESH_OFFSET}, {"MESH_SIZE", MESH_SIZE},
        {"DRIVE_LAW_INDEX", DRIVE_LAW_INDEX}, {"DRIVE_LAW_PARAMS", DRIVE_LAW_PARAMS},
        {"DRIVE_EXPONENT", DRIVE_EXPONENT}, {"DRIVE_BASE", DRIVE_BASE}, {"DRIVE_MU_S", DRIVE_MU_S},
        {"DRIVE_SHAPE", DRIVE_SHAPE}, {"DRIVE_PRESSURE", DRIVE_PRESSURE}, {"DRIVE_ARRAYS", DRIVE_ARRAYS},
        {"DRIVE_OPERATOR", DRIVE_OPERATOR}, {"DRIVE_GUARD", DRIVE_GUARD}, {"DRIVE_LIMIT", DRIVE_LIMIT},
        {"DRIVE_ENDS", DRIVE_ENDS}, {"DRIVE_LOCAL_INDEX", DRIVE_LOCAL_INDEX},
        {"DRIVE_SIZE", DRIVE_SIZE},
        {"END_OTHER", END_OTHER}, {"END_LOCAL", END_LOCAL}, {"END_VALUE", END_VALUE},
        {"OP_SQRT_J", OP_SQRT_J}, {"OP_LIOUVILLE", OP_LIOUVILLE}, {"OP_BETA", OP_BETA}, {"OP_PHI", OP_PHI},
        {"OP_WM", OP_WM}, {"OP_W0", OP_W0}, {"OP_WP", OP_WP}, {"OP_QUAD", OP_QUAD}, {"OP_FULL_ROWS", OP_FULL_ROWS},
        {"OP_WL", OP_WL}, {"OP_WD", OP_WD}, {"OP_WU", OP_WU}, {"OP_DL0", OP_DL0}, {"OP_D0", OP_D0},
        {"OP_DU0", OP_DU0}, {"OP_HM", OP_HM}, {"OP_HP", OP_HP}, {"OP_INNER_ROWS", OP_INNER_ROWS},
        {"OP_ENDS_SIZE", OP_ENDS_SIZE},
        {"LEVEL_SPEED_WEIGHTS", LEVEL_SPEED_WEIGHTS}, {"LEVEL_CU", LEVEL_CU},
        {"LEVEL_LOCAL_WEIGHTS", LEVEL_LOCAL_WEIGHTS}, {"LEVEL_SHAPE_REL", LEVEL_SHAPE_REL},
        {"LEVEL_SHAPE_DEV", LEVEL_SHAPE_DEV}, {"LEVEL_ROWS", LEVEL_ROWS},
        {"FIELD_MU", FIELD_MU}, {"FIELD_FLUIDITY", FIELD_FLUIDITY}, {"FIELD_LOCAL_FLUIDITY", FIELD_LOCAL_FLUIDITY},
        {"FIELD_SHEAR_RATE", FIELD_SHEAR_RATE}, {"FIELD_INERTIAL", FIELD_INERTIAL},
        {"FIELD_VELOCITY", FIELD_VELOCITY}, {"FIELD_ROWS", FIELD_ROWS},
    };
    for (size_t i = 0; i < sizeof(constants) / sizeof(constants[0]); i++) {
        if (PyModule_AddIntConstant(m, constants[i].name, constants[i].value) < 0) {
            return -1;
        }
    }
    /* the generated law's table: kernel names, parameter names, variants (dimension, sub-yield flag) */
    PyObject *kernels = PyTuple_New(LAW_NKERNELS), *params = PyTuple_New(LAW_NPARAMS);
    PyObject *variants = PyTuple_New(LAW_NVARIANTS);
    if (kernels == NULL || params == NULL || variants == NULL) {
        goto fail;
    }
    for (int i = 0; i < LAW_NKERNELS; i++) {
        PyTuple_SET_ITEM(kernels, i, PyUnicode_FromString(LAW_KERNEL_NAMES[i]));
    }
    for (int i = 0; i < LAW_NPARAMS; i++) {
        PyTuple_SET_ITEM(params, i, PyUnicode_FromString(LAW_PARAMETER_NAMES[i]));
    }
    for (int i = 0; i < LAW_NVARIANTS; i++) {
        PyTuple_SET_ITEM(variants, i, Py_BuildValue("(iO)", LAW_VARIANTS[i][0],
                                                    LAW_VARIANTS[i][1] ? Py_True : Py_False));
    }
    if (PyModule_AddObject(m, "LAW_KERNELS", kernels) < 0) {
        goto fail;
    }
    kernels = NULL;
    if (PyModule_AddObject(m, "LAW_PARAMETERS", params) < 0) {
        goto fail;
    }
    params = NULL;
    if (PyModule_AddObject(m, "LAW_VARIANTS", variants) < 0) {
        goto fail;
    }
    return 0;
fail:
    Py_XDECREF(kernels);
    Py_XDECREF(params);
    Py_XDECREF(variants);
    return -1;
}

static PyModuleDef_Slot slots[] = {
    {Py_mod_exec, exec_module},
    {0, NULL},
};

static struct PyModuleDef moduledef = {
    PyModuleDef_HEAD_INIT,
    .m_name = "ngflow.numerics._ckernels",
    .m_doc = "Compiled kernels of ngflow (C, built at install time); use ngflow.numerics._kernels and "
             "ngflow.numerics.quadrature, which wrap them.",
    .m_size = 0,   /* no module state */
    .m_methods = methods,
    .m_slots = slots,
};

PyMODINIT_FUNC
PyInit__ckernels(void)
{
    return PyModuleDef_Init(&moduledef);
}
