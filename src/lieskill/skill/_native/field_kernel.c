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
 *   z = X value row, J_ij = dz_i/du_j;  zdot = g(z) (linear | tanh | limit cycle)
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

#define LS_ABI 1
#define LS_MAX_LAYERS 16
#define LS_MAX_DIM 32
#define LS_MAX_BLOCKS 16
#define LS_MAX_NETS 2

typedef void (*gemm_fn)(const char *transa, const char *transb, const int *m, const int *n,
                        const int *k, const real *alpha, const real *a, const int *lda,
                        const real *b, const int *ldb, const real *beta, real *c, const int *ldc);

enum { ACT_RELU = 0, ACT_TANH = 1, ACT_ELU = 2, ACT_SOFTPLUS = 3 };
enum { BLK_POS = 0, BLK_ROT = 1, BLK_LIN = 2 };
enum { PRIM_LINEAR = 0, PRIM_TANH = 1, PRIM_CYCLE = 2 };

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
    case ACT_RELU: return z > 0 ? z : (real)0;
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
            v[j] = z > 0 ? z : (real)0;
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

/* ---- the query ---------------------------------------------------------------------------- */
/*
 * cfg / par: see lieskill.skill.native.pack.  work: at least lieskill_work_size(cfg) reals.
 * y: the chart point (m), ydot: the chart velocity (m).  Returns 0, or a negative code for a
 * configuration this build does not understand, -10 for a singular Jacobian.
 */
int lieskill_work_size(const int *cfg) {
    cursor cu = {cfg, NULL};
    if (ci(&cu) != LS_ABI) return -1;
    const int m = ci(&cu), L = ci(&cu);
    int wmax = m;
    for (int l = 0; l <= L; ++l) {
        const int d = ci(&cu);
        if (d > wmax) wmax = d;
    }
    (void)ci(&cu); /* act */
    (void)ci(&cu); /* steps */
    const int n_bound = ci(&cu);
    cu.c += n_bound;
    (void)ci(&cu); /* origin */
    const int n_blocks = ci(&cu);
    int P = 1;
    for (int k = 0; k < n_blocks; ++k) {
        cu.c += 3;
        P += ci(&cu);
        cu.c += 1;
    }
    return 2 * P * (m + 1) * wmax + 4 * (m + 1) * m + wmax + 4096;
}

int lieskill_velocity(const int *cfg, const real *par, real *work, gemm_fn gemm, const real *y,
                      real *ydot) {
    cursor cu = {cfg, par};
    if (ci(&cu) != LS_ABI) return -1;
    const int m = ci(&cu), L = ci(&cu);
    if (m < 1 || m > LS_MAX_DIM || L < 1 || L > LS_MAX_LAYERS) return -2;
    int dims[LS_MAX_LAYERS + 1];
    int wmax = m;
    for (int l = 0; l <= L; ++l) {
        dims[l] = ci(&cu);
        if (dims[l] > wmax) wmax = dims[l];
    }
    const int act = ci(&cu), steps = ci(&cu);
    const int n_bound = ci(&cu);
    const int *bound_idx = cu.c;
    cu.c += n_bound;
    const int has_origin = ci(&cu);
    const int n_blocks = ci(&cu);
    if (n_blocks > LS_MAX_BLOCKS) return -3;
    int bs[LS_MAX_BLOCKS], bn[LS_MAX_BLOCKS], bk[LS_MAX_BLOCKS], bp[LS_MAX_BLOCKS], bi[LS_MAX_BLOCKS];
    int pinned_blocks[LS_MAX_BLOCKS], n_pinned = 0;
    for (int k = 0; k < n_blocks; ++k) {
        bs[k] = ci(&cu);
        bn[k] = ci(&cu);
        bk[k] = ci(&cu);
        bp[k] = ci(&cu);
        bi[k] = ci(&cu);
        if (bp[k]) pinned_blocks[n_pinned++] = k;
    }
    const int delta = ci(&cu), has_box = ci(&cu), prim = ci(&cu), n_nets = ci(&cu);
    if (n_nets > LS_MAX_NETS) return -4;
    small_mlp nets[LS_MAX_NETS];
    for (int t = 0; t < n_nets; ++t) {
        nets[t].n_layers = ci(&cu);
        if (nets[t].n_layers < 1 || nets[t].n_layers > LS_MAX_LAYERS) return -5;
        for (int l = 0; l <= nets[t].n_layers; ++l) nets[t].dims[l] = ci(&cu);
        nets[t].act = ci(&cu);
    }
    if (ci(&cu) != -LS_ABI) return -6; /* end marker */

    /* parameters */
    const real h = *cp(&cu, 1);
    const real *wt[LS_MAX_LAYERS], *bias[LS_MAX_LAYERS];
    for (int l = 0; l < L; ++l) {
        wt[l] = cp(&cu, dims[l] * dims[l + 1]);
        bias[l] = cp(&cu, dims[l + 1]);
    }
    const real *bound_B = cp(&cu, n_bound);
    const real *origin = has_origin ? cp(&cu, m) : NULL;
    const real *box = has_box ? cp(&cu, 6) : NULL;
    const real *scale = cp(&cu, m), *inv_scale = cp(&cu, m);
    const real eps = *cp(&cu, 1), direction = *cp(&cu, 1);
    for (int t = 0; t < n_nets; ++t) {
        nets[t].bound = *cp(&cu, 1);
        for (int l = 0; l < nets[t].n_layers; ++l) {
            nets[t].w[l] = cp(&cu, nets[t].dims[l] * nets[t].dims[l + 1]);
            nets[t].b[l] = cp(&cu, nets[t].dims[l + 1]);
        }
    }
    const real *A = prim == PRIM_CYCLE ? cp(&cu, m * m) : NULL;
    const real *A_inv = prim == PRIM_CYCLE ? cp(&cu, m * m) : NULL;

    /* workspace */
    const int c = m + 1, P = 1 + n_pinned, rows = P * c;
    real *H0 = work, *H1 = work + (size_t)rows * wmax;
    real *X = H1 + (size_t)rows * wmax; /* c x m */
    real *D = X + c * m;                /* c x m */
    real *grad = D + c * m;             /* m */
    real *dslope = grad + m;            /* wmax: activation slopes */
    real *tmp = dslope + wmax;          /* small buffers */

    for (int j = 0; j < m; ++j) X[j] = y[j] * inv_scale[j];
    for (int r = 1; r < c; ++r)
        for (int j = 0; j < m; ++j) X[r * m + j] = (real)(r - 1 == j);

    for (int step = 0; step < steps; ++step) {
        /* psi points: rows [p*c, (p+1)*c) of H0 */
        for (int p = 0; p < P; ++p) {
            memcpy(H0 + (size_t)p * c * m, X, sizeof(real) * c * m);
            if (p > 0) {
                const int k = pinned_blocks[p - 1];
                for (int r = 0; r < c; ++r)
                    memset(H0 + (size_t)(p * c + r) * m + bs[k], 0, sizeof(real) * bn[k]);
            }
        }
        real *in = H0, *out = H1;
        for (int l = 0; l < L; ++l) {
            const int dout = dims[l + 1];
            matmul(gemm, rows, dims[l], dout, in, wt[l], out);
            for (int p = 0; p < P; ++p) {
                real *v = out + (size_t)p * c * dout;
                for (int j = 0; j < dout; ++j) v[j] += bias[l][j];
                if (l < L - 1) {
                    activate(act, v, dslope, dout);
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
        for (int p = 0; p < P; ++p) {
            real *v = O + (size_t)p * c * m;
            for (int q = 0; q < n_bound; ++q) {
                const int j = bound_idx[q];
                const real B = bound_B[q];
                const real t = (real)tanh(v[j] / B);
                for (int r = 1; r < c; ++r) v[(size_t)r * m + j] *= (real)1 - t * t;
                v[j] = B * t;
            }
        }
        memcpy(D, O, sizeof(real) * c * m);
        for (int p = 1; p < P; ++p) {
            const int k = pinned_blocks[p - 1];
            const real *v = O + (size_t)p * c * m;
            for (int r = 0; r < c; ++r)
                for (int j = bs[k]; j < bs[k] + bn[k]; ++j) D[r * m + j] -= v[r * m + j];
        }
        if (origin)
            for (int j = 0; j < m; ++j) D[j] -= origin[j];
        for (int k = 0; k < n_blocks; ++k) {
            if (bi[k]) continue;
            const int s0 = bs[k], n = bn[k];
            const real a = block_alpha(bk[k], bp[k], delta, has_box, box, X + s0, n, grad);
            for (int r = 1; r < c; ++r) {
                real da = 0;
                for (int i = 0; i < n; ++i) da += X[r * m + s0 + i] * grad[i];
                for (int i = 0; i < n; ++i) D[r * m + s0 + i] = a * D[r * m + s0 + i] + da * D[s0 + i];
            }
            for (int i = 0; i < n; ++i) D[s0 + i] *= a;
        }
        for (int i = 0; i < c * m; ++i) X[i] += h * D[i];
    }

    /* the latent primitive zdot = g(z), z = X[0:m] */
    const real *z = X;
    real *zdot = tmp;              /* m */
    real *nout = tmp + LS_MAX_DIM; /* net outputs */
    real *na = nout + LS_MAX_DIM, *nb = na + 1024; /* hidden buffers (<= 1024 wide) */
    for (int t = 0; t < n_nets; ++t)
        for (int l = 1; l < nets[t].n_layers; ++l)
            if (nets[t].dims[l] > 1024) return -7;
    if (prim == PRIM_LINEAR) {
        for (int j = 0; j < m; ++j) zdot[j] = -z[j];
    } else if (prim == PRIM_TANH) {
        if (n_nets != 1) return -8;
        mlp_eval(&nets[0], z, nout, na, nb);
        for (int j = 0; j < m; ++j) zdot[j] = -((real)exp(nout[j]) + eps) * (real)tanh(z[j]);
    } else {
        if (n_nets != 2 || m < 2) return -8;
        real w[LS_MAX_DIM], gw[LS_MAX_DIM], om;
        for (int i = 0; i < m; ++i) {
            real s = 0;
            for (int j = 0; j < m; ++j) s += A[i * m + j] * z[j];
            w[i] = s;
        }
        mlp_eval(&nets[0], z, nout, na, nb); /* beta, gamma */
        mlp_eval(&nets[1], z, &om, na, nb);  /* omega */
        const real u = w[0], v = w[1];
        const real d = (real)sqrt(u * u + v * v);
        const real beta = (real)exp(nout[0]), omega = (real)exp(om);
        const real radial = -beta * (real)tanh(d - (real)1);
        gw[0] = radial * u - direction * omega * v;
        gw[1] = radial * v + direction * omega * u;
        for (int i = 2; i < m; ++i) gw[i] = -(real)exp(nout[i - 1]) * (real)tanh(w[i]);
        for (int i = 0; i < m; ++i) {
            real s = 0;
            for (int j = 0; j < m; ++j) s += A_inv[i * m + j] * gw[j];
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
        if (M[piv][col] == 0.0) return -10;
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
    for (int i = 0; i < m; ++i) ydot[i] = (real)M[i][m] * scale[i];
    return 0;
}
