/*
 * Single-state velocity query of a lieskill StableVectorField, fused.
 *
 * Computes exactly what lieskill.skill.fast.CompiledField computes for one
 * chart point (DESIGN "The method" 2-4; thesis eq. 3.9, 3.14, 4.5-4.9):
 *
 *   u = y / scale;  X = [u | I]               (value row, m tangent rows)
 *   K times:  for every psi point p (the state, and with poly one copy per pinned
 *             block with that block's columns zeroed) propagate [value | tangents]
 *             through psi (one GEMM per layer for all points), bound the bounded
 *             outputs B tanh(o/B), D = psi(X) - anchors (- psi(0) for lieflows),
 *             D_b = alpha_b D_b with the product rule on the tangent rows, X += h D
 *   z = X value row, J_ij = dz_i/du_j;  zdot = g(z) (linear | tanh [+ turn] | limit cycle)
 *   ydot = scale * J^{-1} zdot                (partial-pivot LU in double)
 *
 * The large products go through the BLAS ?gemm_ pointer the caller passes (the
 * one PyTorch itself uses), or through the plain loops below when it is NULL.
 * Everything else is a handful of tight loops: the per-operation overhead of a
 * tensor library, which dominates a single-state query, is gone.
 *
 * Build (lieskill.skill.native does this): cc -O3 -shared -fPIC -DLS_REAL=float.
 * Parameters and configuration come as two flat arrays written by
 * lieskill.skill.native.pack (same order as the readers below); the ABI version
 * is LS_ABI.
 */
#include <math.h>
#include <stddef.h>
#include <string.h>

#ifndef LS_REAL
#define LS_REAL float
#endif
typedef LS_REAL real;

#define LS_ABI 3
#define LS_MAX_LAYERS 16
#define LS_MAX_DIM 32
#define LS_MAX_BLOCKS 16
#define LS_MAX_NETS 2
#define LS_MAX_WIDTH 65536

typedef void (*gemm_fn)(const char *transa, const char *transb, const int *m, const int *n,
                        const int *k, const real *alpha, const real *a, const int *lda,
                        const real *b, const int *ldb, const real *beta, real *c, const int *ldc);

enum { ACT_RELU = 0, ACT_TANH = 1, ACT_ELU = 2, ACT_SOFTPLUS = 3 };
enum { BLK_POS = 0, BLK_ROT = 1, BLK_LIN = 2 };
enum { PRIM_LINEAR = 0, PRIM_TANH = 1, PRIM_CYCLE = 2 };

/* MKL's MKL_SET_NUM_THREADS_LOCAL (Fortran interface: the count by pointer; 0 = back to the
   global setting) when the caller provides it: the kernel's products are small (at most 32
   states per call), where extra BLAS threads only add contention. */
typedef int (*threads_fn)(const int *);
static threads_fn blas_threads = NULL;
void lieskill_set_blas_threads_fn(threads_fn fn) { blas_threads = fn; }

int lieskill_abi(void) { return LS_ABI; }
int lieskill_real_size(void) { return (int)sizeof(real); }

/* ---- readers of the flat configuration ------------------------------------------------ */
typedef struct {
    const int *c;
    const real *p;
} cursor;

static int ci(cursor *cu) { return *cu->c++; }
static const real *cp(cursor *cu, int n) {
    const real *r = cu->p;
    cu->p += n;
    return r;
}

typedef struct {
    int n_layers, act;
    int dims[LS_MAX_LAYERS + 1];
    const real *w[LS_MAX_LAYERS]; /* nn.Linear weights, row-major (out x in) */
    const real *b[LS_MAX_LAYERS];
    real bound;
} small_mlp;

/* ---- activations ------------------------------------------------------------------------ */
static inline real act_val(int act, real z) {
    switch (act) {
    case ACT_RELU: return z <= 0 ? (real)0 : z; /* NaN stays NaN (torch.relu) */
    case ACT_TANH: return tanh(z);
    case ACT_ELU: return z > 0 ? z : (real)expm1(z);
    default: return z > 20 ? z : (real)log1p(exp(z)); /* torch softplus, threshold 20 */
    }
}

static inline real act_der(int act, real z, real a) {
    switch (act) {
    case ACT_RELU: return z > 0 ? (real)1 : (real)0;
    case ACT_TANH: return (real)1 - a * a;
    case ACT_ELU: return z > 0 ? (real)1 : a + (real)1;
    default: return (real)(1.0 / (1.0 + exp(-(double)z)));
    }
}

/* v <- act(v) and d <- act'(v) elementwise (one loop per activation: vectorisable) */
static void activate(int act, real *restrict v, real *restrict d, int n) {
    switch (act) {
    case ACT_RELU:
        for (int j = 0; j < n; ++j) {
            const real z = v[j];
            d[j] = z > 0 ? (real)1 : (real)0;
            v[j] = z <= 0 ? (real)0 : z; /* NaN stays NaN (torch.relu) */
        }
        break;
    default:
        for (int j = 0; j < n; ++j) {
            const real z = v[j];
            const real a = act_val(act, z);
            d[j] = act_der(act, z, a);
            v[j] = a;
        }
    }
}

/* out (rows x n_out) = in (rows x n_in) @ wt (n_in x n_out), all row-major */
static void matmul(gemm_fn gemm, int rows, int n_in, int n_out, const real *in, const real *wt,
                   real *out) {
    if (gemm) { /* column-major view: out^T = wt^T in^T */
        const char nt = 'N';
        const real one = 1, zero = 0;
        gemm(&nt, &nt, &n_out, &rows, &n_in, &one, wt, &n_out, in, &n_in, &zero, out, &n_out);
        return;
    }
    for (int r = 0; r < rows; ++r) {
        real *o = out + (size_t)r * n_out;
        const real *x = in + (size_t)r * n_in;
        for (int j = 0; j < n_out; ++j) o[j] = 0;
        for (int i = 0; i < n_in; ++i) {
            const real xi = x[i];
            const real *w = wt + (size_t)i * n_out;
            for (int j = 0; j < n_out; ++j) o[j] += xi * w[j];
        }
    }
}

/* value-only MLP of the primitive: bound * tanh(mlp(x) / bound) */
static void mlp_eval(const small_mlp *n, const real *x, real *out, real *buf_a, real *buf_b) {
    const real *h = x;
    for (int l = 0; l < n->n_layers; ++l) {
        const int di = n->dims[l], dout = n->dims[l + 1];
        real *o = (l == n->n_layers - 1) ? out : ((l & 1) ? buf_b : buf_a);
        for (int j = 0; j < dout; ++j) {
            const real *w = n->w[l] + (size_t)j * di;
            real s = n->b[l][j];
            for (int i = 0; i < di; ++i) s += w[i] * h[i];
            o[j] = (l < n->n_layers - 1) ? act_val(n->act, s) : n->bound * (real)tanh(s / n->bound);
        }
        h = o;
    }
}

/* ---- constraint factor alpha_b and its gradient (lieskill.skill.constraints) ----------- */
static real ipow(real x, int n) {
    real r = 1;
    for (int i = 0; i < n; ++i) r *= x;
    return r;
}

static real block_alpha(int kind, int pinned, int delta, int has_box, const real *box, const real *y,
                        int n, real *g) {
    const double pi = 3.14159265358979323846;
    real a = 1;
    for (int i = 0; i < n; ++i) g[i] = 0;
    if (pinned) {
        if (kind == BLK_ROT) {
            double r2 = 0;
            for (int i = 0; i < n; ++i) r2 += (double)y[i] * y[i];
            const real r = (real)sqrt(r2);
            real t = (real)1 - (real)(2.0 / pi) * r;
            if (t < 0) t = 0;
            a = (real)1 - ipow(t, 2 * delta);
            const real dp = (real)(4.0 * delta / pi) * ipow(t, 2 * delta - 1);
            if (r > 0)
                for (int i = 0; i < n; ++i) g[i] = dp * (y[i] / r);
        } else {
            real s = 0;
            for (int i = 0; i < n; ++i) s += (real)fabs(y[i]);
            real t = (real)1 - s;
            if (t < 0) t = 0;
            a = (real)1 - ipow(t, 2 * delta + 1);
            const real dp = (real)(2 * delta + 1) * ipow(t, 2 * delta);
            for (int i = 0; i < n; ++i) g[i] = dp * (real)((y[i] > 0) - (y[i] < 0));
        }
    }
    if (kind == BLK_ROT) { /* first-cover boundary: max(0, 1 - |w|^2/pi^2) */
        real r2 = 0;
        for (int i = 0; i < n; ++i) r2 += y[i] * y[i];
        const int inside = r2 < (real)(pi * pi);
        const real b = inside ? (real)1 - r2 / (real)(pi * pi) : (real)0;
        for (int i = 0; i < n; ++i) {
            const real gb = inside ? (real)(-2.0 / (pi * pi)) * y[i] : (real)0;
            g[i] = g[i] * b + a * gb;
        }
        a *= b;
    }
    if (kind == BLK_POS && has_box && n == 3) { /* workspace box prod_i max(0, 1 - u_i^2) */
        real od[3], dd[3];
        for (int i = 0; i < 3; ++i) {
            const real u = (y[i] - box[i]) / box[3 + i];
            const real v = (real)1 - u * u;
            od[i] = v > 0 ? v : (real)0;
            dd[i] = od[i] > 0 ? (real)(-2) * u / box[3 + i] : (real)0;
        }
        const real b = od[0] * od[1] * od[2];
        const real gb[3] = {dd[0] * od[1] * od[2], dd[1] * od[0] * od[2], dd[2] * od[0] * od[1]};
        for (int i = 0; i < 3; ++i) g[i] = g[i] * b + a * gb[i];
        a *= b;
    }
    return a;
}

/* ---- the parsed model ----------------------------------------------------------------- */
typedef struct {
    int m, L, wmax, act, steps, n_bound, has_origin, n_blocks, n_pinned, delta, has_box, prim, n_nets;
    int dims[LS_MAX_LAYERS + 1];
    const int *bound_idx;
    int bs[LS_MAX_BLOCKS], bn[LS_MAX_BLOCKS], bk[LS_MAX_BLOCKS], bp[LS_MAX_BLOCKS], bi[LS_MAX_BLOCKS];
    int pinned_blocks[LS_MAX_BLOCKS];
    small_mlp nets[LS_MAX_NETS];
    real h, eps, direction;
    const real *wt[LS_MAX_LAYERS], *bias[LS_MAX_LAYERS];
    const real *bound_B, *origin, *box, *scale, *inv_scale, *A, *A_inv;
} model;

/* Parse cfg (and par when not NULL); 0 or a negative code. */
static int parse(const int *cfg, const real *par, model *md) {
    cursor cu = {cfg, par};
    if (ci(&cu) != LS_ABI) return -1;
    md->m = ci(&cu);
    md->L = ci(&cu);
    if (md->m < 1 || md->m > LS_MAX_DIM || md->L < 1 || md->L > LS_MAX_LAYERS) return -2;
    md->wmax = md->m;
    for (int l = 0; l <= md->L; ++l) {
        md->dims[l] = ci(&cu);
        if (md->dims[l] < 1 || md->dims[l] > LS_MAX_WIDTH) return -2;
        if (md->dims[l] > md->wmax) md->wmax = md->dims[l];
    }
    if (md->dims[0] != md->m || md->dims[md->L] != md->m) return -2;
    md->act = ci(&cu);
    md->steps = ci(&cu);
    md->n_bound = ci(&cu);
    if (md->n_bound < 0 || md->n_bound > md->m) return -2;
    md->bound_idx = cu.c;
    for (int b = 0; b < md->n_bound; ++b)
        if (md->bound_idx[b] < 0 || md->bound_idx[b] >= md->m) return -2;
    cu.c += md->n_bound;
    md->has_origin = ci(&cu);
    md->n_blocks = ci(&cu);
    if (md->n_blocks < 1 || md->n_blocks > LS_MAX_BLOCKS) return -3;
    md->n_pinned = 0;
    for (int k = 0; k < md->n_blocks; ++k) {
        md->bs[k] = ci(&cu);
        md->bn[k] = ci(&cu);
        md->bk[k] = ci(&cu);
        md->bp[k] = ci(&cu);
        md->bi[k] = ci(&cu);
        if (md->bs[k] < 0 || md->bn[k] < 1 || md->bs[k] + md->bn[k] > md->m) return -3;
        if (md->bk[k] < BLK_POS || md->bk[k] > BLK_LIN) return -3;
        if (md->bp[k]) md->pinned_blocks[md->n_pinned++] = k;
    }
    md->delta = ci(&cu);
    md->has_box = ci(&cu);
    if (md->has_box) /* the box is 3-D: a position block of another size has no box factor */
        for (int k = 0; k < md->n_blocks; ++k)
            if (md->bk[k] == BLK_POS && md->bn[k] != 3) return -3;
    md->prim = ci(&cu);
    if (md->prim < PRIM_LINEAR || md->prim > PRIM_CYCLE || (md->prim == PRIM_CYCLE && md->m < 2)) return -4;
    md->n_nets = ci(&cu);
    if (md->n_nets < 0 || md->n_nets > LS_MAX_NETS) return -4;
    /* tanh: the beta net, and the skew (turn) net when the primitive rotates */
    if (md->prim == PRIM_TANH ? (md->n_nets != 1 && md->n_nets != 2)
                              : md->n_nets != (md->prim == PRIM_LINEAR ? 0 : 2))
        return -4;
    for (int t = 0; t < md->n_nets; ++t) {
        small_mlp *n = &md->nets[t];
        n->n_layers = ci(&cu);
        if (n->n_layers < 1 || n->n_layers > LS_MAX_LAYERS) return -5;
        for (int l = 0; l <= n->n_layers; ++l) {
            n->dims[l] = ci(&cu);
            if (n->dims[l] < 1 || n->dims[l] > 1024) return -5;
        }
        n->act = ci(&cu);
        /* inputs z (m); outputs: beta m and the turn's skew entries, n(n-1)/2 per chart
           block of n dims (tanh), beta+gamma m-1 and omega 1 (cycle) */
        int pairs = 0;
        for (int k = 0; k < md->n_blocks; ++k) pairs += md->bn[k] * (md->bn[k] - 1) / 2;
        const int want = md->prim == PRIM_TANH ? (t == 0 ? md->m : pairs) : t == 0 ? md->m - 1 : 1;
        if (n->dims[0] != md->m || n->dims[n->n_layers] != want || want > LS_MAX_DIM) return -5;
    }
    if (ci(&cu) != -LS_ABI) return -6; /* end marker */
    if (!par) return 0;
    md->h = *cp(&cu, 1);
    for (int l = 0; l < md->L; ++l) {
        md->wt[l] = cp(&cu, md->dims[l] * md->dims[l + 1]);
        md->bias[l] = cp(&cu, md->dims[l + 1]);
    }
    md->bound_B = cp(&cu, md->n_bound);
    md->origin = md->has_origin ? cp(&cu, md->m) : NULL;
    md->box = md->has_box ? cp(&cu, 6) : NULL;
    md->scale = cp(&cu, md->m);
    md->inv_scale = cp(&cu, md->m);
    md->eps = *cp(&cu, 1);
    md->direction = *cp(&cu, 1);
    for (int t = 0; t < md->n_nets; ++t) {
        small_mlp *n = &md->nets[t];
        n->bound = *cp(&cu, 1);
        for (int l = 0; l < n->n_layers; ++l) {
            n->w[l] = cp(&cu, n->dims[l] * n->dims[l + 1]);
            n->b[l] = cp(&cu, n->dims[l + 1]);
        }
    }
    md->A = md->prim == PRIM_CYCLE ? cp(&cu, md->m * md->m) : NULL;
    md->A_inv = md->prim == PRIM_CYCLE ? cp(&cu, md->m * md->m) : NULL;
    return 0;
}

/* The number of reals parse reads from par (the caller checks its array against it). */
static size_t param_count(const model *md) {
    size_t n = 1; /* h */
    for (int l = 0; l < md->L; ++l) n += (size_t)md->dims[l] * md->dims[l + 1] + md->dims[l + 1];
    n += md->n_bound + (md->has_origin ? md->m : 0) + (md->has_box ? 6 : 0) + 2 * (size_t)md->m + 2;
    for (int t = 0; t < md->n_nets; ++t) {
        const small_mlp *net = &md->nets[t];
        n += 1;
        for (int l = 0; l < net->n_layers; ++l)
            n += (size_t)net->dims[l] * net->dims[l + 1] + net->dims[l + 1];
    }
    if (md->prim == PRIM_CYCLE) n += 2 * (size_t)md->m * md->m;
    return n;
}

/* Reals the parameter array must hold for cfg, or a negative code. */
long long lieskill_param_count(const int *cfg) {
    model md;
    const int code = parse(cfg, NULL, &md);
    return code < 0 ? code : (long long)param_count(&md);
}

/* States evaluated together (one GEMM per layer for all of them). */
#define LS_CHUNK 32

static size_t work_reals(const model *md, int nb) {
    const size_t c = (size_t)md->m + 1, P = 1 + (size_t)md->n_pinned;
    return 2 * nb * P * c * md->wmax + 2 * nb * c * md->m + md->wmax + 8 * LS_MAX_DIM + 2048 + 64;
}

/*
 * cfg / par: see lieskill.skill.native.pack.  work: at least lieskill_work_size(cfg) reals.
 */
int lieskill_work_size(const int *cfg) {
    model md;
    const int code = parse(cfg, NULL, &md);
    if (code < 0) return code;
    const size_t size = work_reals(&md, LS_CHUNK);
    return size > (size_t)0x7fffffff ? -7 : (int)size;
}

/* The primitive g and the solve for one state: X (c x m) -> ydot (m). */
static int finish_state(const model *md, const real *X, real *tmp, real *ydot) {
    const int m = md->m;
    const real *z = X;
    real *zdot = tmp, *nout = tmp + LS_MAX_DIM, *na = nout + LS_MAX_DIM, *nb = na + 1024;
    if (md->prim == PRIM_LINEAR) {
        for (int j = 0; j < m; ++j) zdot[j] = -z[j];
    } else if (md->prim == PRIM_TANH) {
        mlp_eval(&md->nets[0], z, nout, na, nb);
        for (int j = 0; j < m; ++j) zdot[j] = -((real)exp(nout[j]) + md->eps) * (real)tanh(z[j]);
        if (md->n_nets == 2) { /* the turn sigma(|z|) Omega(z) z; Omega block-diagonal over the
                                  chart blocks, each block's upper triangle row-major */
            real sk[LS_MAX_DIM], r2 = 0;
            mlp_eval(&md->nets[1], z, sk, na, nb);
            for (int j = 0; j < m; ++j) r2 += z[j] * z[j];
            const real r = (real)sqrt(r2);
            const real sigma = r < (real)1e-4 ? (real)1 - r2 / (real)3 : (real)tanh(r) / r;
            int k = 0;
            for (int blk = 0; blk < md->n_blocks; ++blk)
                for (int i = md->bs[blk]; i < md->bs[blk] + md->bn[blk]; ++i)
                    for (int j = i + 1; j < md->bs[blk] + md->bn[blk]; ++j, ++k) {
                        zdot[i] += sigma * sk[k] * z[j];
                        zdot[j] -= sigma * sk[k] * z[i];
                    }
        }
    } else {
        if (m < 2) return -8;
        real w[LS_MAX_DIM], gw[LS_MAX_DIM], om;
        for (int i = 0; i < m; ++i) {
            real s = 0;
            for (int j = 0; j < m; ++j) s += md->A[i * m + j] * z[j];
            w[i] = s;
        }
        mlp_eval(&md->nets[0], z, nout, na, nb); /* beta, gamma */
        mlp_eval(&md->nets[1], z, &om, na, nb);  /* omega */
        const real u = w[0], v = w[1];
        const real d = (real)sqrt(u * u + v * v);
        const real beta = (real)exp(nout[0]), omega = (real)exp(om);
        const real radial = -beta * (real)tanh(d - (real)1);
        gw[0] = radial * u - md->direction * omega * v;
        gw[1] = radial * v + md->direction * omega * u;
        for (int i = 2; i < m; ++i) gw[i] = -(real)exp(nout[i - 1]) * (real)tanh(w[i]);
        for (int i = 0; i < m; ++i) {
            real s = 0;
            for (int j = 0; j < m; ++j) s += md->A_inv[i * m + j] * gw[j];
            zdot[i] = s;
        }
    }
    /* solve J udot = zdot with J_ij = dz_i/du_j = X[1 + j][i], partial pivoting, in double */
    double M[LS_MAX_DIM][LS_MAX_DIM + 1];
    for (int i = 0; i < m; ++i) {
        for (int j = 0; j < m; ++j) M[i][j] = X[(1 + j) * m + i];
        M[i][m] = zdot[i];
    }
    for (int col = 0; col < m; ++col) {
        int piv = col;
        for (int r = col + 1; r < m; ++r)
            if (fabs(M[r][col]) > fabs(M[piv][col])) piv = r;
        if (!(M[piv][col] != 0.0)) return -10;
        if (piv != col)
            for (int j = col; j <= m; ++j) {
                const double t = M[col][j];
                M[col][j] = M[piv][j];
                M[piv][j] = t;
            }
        for (int r = col + 1; r < m; ++r) {
            const double f = M[r][col] / M[col][col];
            for (int j = col; j <= m; ++j) M[r][j] -= f * M[col][j];
        }
    }
    for (int i = m - 1; i >= 0; --i) {
        double s = M[i][m];
        for (int j = i + 1; j < m; ++j) s -= M[i][j] * M[j][m];
        M[i][m] = s / M[i][i];
    }
    for (int i = 0; i < m; ++i) ydot[i] = (real)M[i][m] * md->scale[i];
    return 0;
}

/* nb <= LS_CHUNK states y (nb x m) -> ydot (nb x m). */
static int eval_chunk(const model *md, gemm_fn gemm, int nb, const real *y, real *ydot, real *work) {
    const int m = md->m, c = m + 1, P = 1 + md->n_pinned, L = md->L;
    const size_t pts = (size_t)nb * P, rows = pts * c, cm = (size_t)c * m;
    real *H0 = work, *H1 = work + rows * md->wmax;
    real *X = H1 + rows * md->wmax; /* nb x c x m */
    real *D = X + nb * cm;          /* nb x c x m */
    real *dslope = D + nb * cm;     /* wmax */
    real *grad = dslope + md->wmax; /* m */
    real *tmp = grad + LS_MAX_DIM;  /* primitive buffers */

    for (int n = 0; n < nb; ++n) {
        real *Xn = X + n * cm;
        for (int j = 0; j < m; ++j) Xn[j] = y[(size_t)n * m + j] * md->inv_scale[j];
        for (int r = 1; r < c; ++r)
            for (int j = 0; j < m; ++j) Xn[r * m + j] = (real)(r - 1 == j);
    }
    for (int step = 0; step < md->steps; ++step) {
        /* psi points: point (n, p) is rows [(n P + p) c, (n P + p + 1) c) of H0 */
        for (int n = 0; n < nb; ++n)
            for (int p = 0; p < P; ++p) {
                real *dst = H0 + ((size_t)n * P + p) * cm;
                memcpy(dst, X + n * cm, sizeof(real) * cm);
                if (p > 0) {
                    const int k = md->pinned_blocks[p - 1];
                    for (int r = 0; r < c; ++r) memset(dst + r * m + md->bs[k], 0, sizeof(real) * md->bn[k]);
                }
            }
        real *in = H0, *out = H1;
        for (int l = 0; l < L; ++l) {
            const int dout = md->dims[l + 1];
            matmul(gemm, (int)rows, md->dims[l], dout, in, md->wt[l], out);
            for (size_t q = 0; q < pts; ++q) {
                real *v = out + q * c * dout;
                for (int j = 0; j < dout; ++j) v[j] += md->bias[l][j];
                if (l < L - 1) {
                    activate(md->act, v, dslope, dout);
                    for (int r = 1; r < c; ++r) {
                        real *row = v + (size_t)r * dout;
                        for (int j = 0; j < dout; ++j) row[j] *= dslope[j];
                    }
                }
            }
            real *t = in;
            in = out;
            out = t;
        }
        real *O = in; /* rows x m */
        for (size_t q = 0; q < pts; ++q) {
            real *v = O + q * cm;
            for (int b = 0; b < md->n_bound; ++b) {
                const int j = md->bound_idx[b];
                const real B = md->bound_B[b];
                const real t = (real)tanh(v[j] / B);
                for (int r = 1; r < c; ++r) v[(size_t)r * m + j] *= (real)1 - t * t;
                v[j] = B * t;
            }
        }
        for (int n = 0; n < nb; ++n) {
            real *Dn = D + n * cm, *Xn = X + n * cm;
            const real *On = O + (size_t)n * P * cm;
            memcpy(Dn, On, sizeof(real) * cm);
            for (int p = 1; p < P; ++p) {
                const int k = md->pinned_blocks[p - 1];
                const real *v = On + p * cm;
                for (int r = 0; r < c; ++r)
                    for (int j = md->bs[k]; j < md->bs[k] + md->bn[k]; ++j) Dn[r * m + j] -= v[r * m + j];
            }
            if (md->origin)
                for (int j = 0; j < m; ++j) Dn[j] -= md->origin[j];
            for (int k = 0; k < md->n_blocks; ++k) {
                if (md->bi[k]) continue;
                const int s0 = md->bs[k], w = md->bn[k];
                const real a =
                    block_alpha(md->bk[k], md->bp[k], md->delta, md->has_box, md->box, Xn + s0, w, grad);
                for (int r = 1; r < c; ++r) {
                    real da = 0;
                    for (int i = 0; i < w; ++i) da += Xn[r * m + s0 + i] * grad[i];
                    for (int i = 0; i < w; ++i) Dn[r * m + s0 + i] = a * Dn[r * m + s0 + i] + da * Dn[s0 + i];
                }
                for (int i = 0; i < w; ++i) Dn[s0 + i] *= a;
            }
            for (size_t i = 0; i < cm; ++i) Xn[i] += md->h * Dn[i];
        }
    }
    for (int n = 0; n < nb; ++n) {
        const int code = finish_state(md, X + n * cm, tmp, ydot + (size_t)n * m);
        if (code) return code;
    }
    return 0;
}

/*
 * The chart velocities ydot (n x m) at the chart points y (n x m), row-major.
 * Returns 0, a negative code for a configuration this build does not understand,
 * or -10 for a singular Jacobian (not reachable for a certified flow; checked anyway).
 */
int lieskill_velocity_batch(const int *cfg, const real *par, real *work, gemm_fn gemm, int n,
                            const real *y, real *ydot) {
    model md;
    const int code = parse(cfg, par, &md);
    if (code) return code;
    const int one = 1;
    int prev = 0;
    if (gemm && blas_threads) prev = blas_threads(&one);
    int e = 0;
    for (int s = 0; s < n && !e; s += LS_CHUNK) {
        const int nb = n - s < LS_CHUNK ? n - s : LS_CHUNK;
        e = eval_chunk(&md, gemm, nb, y + (size_t)s * md.m, ydot + (size_t)s * md.m, work);
    }
    if (gemm && blas_threads) blas_threads(&prev);
    return e;
}

/* One state: lieskill_velocity_batch with n = 1. */
int lieskill_velocity(const int *cfg, const real *par, real *work, gemm_fn gemm, const real *y,
                      real *ydot) {
    return lieskill_velocity_batch(cfg, par, work, gemm, 1, y, ydot);
}
