/* The drag-aware objective on an affine subspace c = c0 + N z, with its exact gradient and Hessian,
 * as three functions in CasADi's external-function convention, for IPOPT (see network_objective.py beside it).
 *
 *   f(z) = (s0 + gs' z + z' Hs z / 2 + weight * g(c0 + N z)) / J0
 *
 * g is the learned penalty: an MLP on standardised coefficients, exp of its output. The caller folds
 * the standardisation and N into the first layer (a1 = a1_0 + A1 z) and sets every pointer with
 * NAME_set before a solve; the arrays stay the caller's. The Hessian of an MLP is exact in
 * one forward pass of tangents and one backward pass of adjoints: the affine layers have no
 * curvature, so with T_k = da_k/dz and abar_k the adjoint of layer k's output,
 *   d2 y / dz2 = sum_k T_k' diag(abar_k * act''(a_k)) T_k.
 * #defines from the caller: K (the subspace's dimension), NAME (the functions' base name).
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>
#if defined(__SSE2__)
#include <xmmintrin.h>
/* Far from a kink the smoothed ReLU's terms underflow (exp(-beta |a|)), and arithmetic on subnormal
 * numbers is ten to a hundred times slower on x86: each call runs with subnormals flushed to zero (a
 * change below 1e-307 in any term), and restores the caller's mode. */
#define FLUSH_BEGIN unsigned int csr_ = _mm_getcsr(); _mm_setcsr(csr_ | 0x8040);
#define FLUSH_END _mm_setcsr(csr_);
#else
#define FLUSH_BEGIN
#define FLUSH_END
#endif

/* GCC vector extensions: four doubles a vector, unaligned loads allowed. The tangents' rows are
 * padded to KP (a multiple of 4) so that the hot loop is whole vectors. */
typedef double vd __attribute__((vector_size(32), aligned(8)));
#define KP (((K) + 3) / 4 * 4)
#define KV (KP / 4)

/* sum_j a[j] b[j], in four interleaved partial sums */
static double dot(const double* a, const double* b, int n) {
    vd acc = {0, 0, 0, 0};
    int j = 0;
    for (; j + 4 <= n; j += 4) acc += *(const vd*)(a + j) * *(const vd*)(b + j);
    double sum = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for (; j < n; j++) sum += a[j] * b[j];
    return sum;
}

typedef long long int casadi_int; /* as CasADi's mem.h */
#define MAX_LAYERS 16

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
#define F NAME
#define JF CAT(jac_, NAME)
#define HF CAT(jac_jac_, NAME)

enum { RELU = 0, RELU_SMOOTHED = 1, SOFTPLUS = 2, TANH = 3 };

static struct {
    int layers;                 /* affine layers after the first; the last one has one output */
    int width[MAX_LAYERS + 1];  /* width[0]: the first layer's outputs; width[k]: layer k's */
    const double *W[MAX_LAYERS], *b[MAX_LAYERS];  /* row-major (width[k], width[k-1]), layers 1.. */
    const double *a1_0, *A1;    /* first layer at z = 0 (width[0]) and its tangent (width[0], K) */
    const double *Hs, *gs;      /* (K, K), (K) */
    double s0, weight, J0, out_std, out_mean, beta, softplus_threshold;
    int activation;
    double *work;               /* at least dragaware_net_work_size(...) doubles */
} ctx;

int CAT(NAME, _set)(int layers, const int* width, const double** W, const double** b, const double* a1_0,
                    const double* A1, const double* Hs, const double* gs, double s0, double weight, double J0,
                    double out_std, double out_mean, int activation, double beta, double softplus_threshold,
                    double* work) {
    if (layers < 1 || layers > MAX_LAYERS || width[layers] != 1) return 1;
    ctx.layers = layers;
    for (int k = 0; k <= layers; k++) ctx.width[k] = width[k];
    for (int k = 1; k <= layers; k++) { ctx.W[k - 1] = W[k - 1]; ctx.b[k - 1] = b[k - 1]; }
    ctx.a1_0 = a1_0; ctx.A1 = A1; ctx.Hs = Hs; ctx.gs = gs;
    ctx.s0 = s0; ctx.weight = weight; ctx.J0 = J0; ctx.out_std = out_std; ctx.out_mean = out_mean;
    ctx.activation = activation; ctx.beta = beta; ctx.softplus_threshold = softplus_threshold;
    ctx.work = work;
    return 0;
}

/* act, act' and act'' at a, as the CasADi graph of dragaware/learned/activations.py computes them */
static void activation(double a, double* f, double* d1, double* d2) {
    double s;
    switch (ctx.activation) {
    case RELU:
        *f = a > 0 ? a : 0; *d1 = a > 0 ? 1 : 0; *d2 = 0; return;
    case RELU_SMOOTHED:
        *f = (a > 0 ? a : 0) + log1p(exp(-ctx.beta * fabs(a))) / ctx.beta;
        s = 1.0 / (1.0 + exp(-ctx.beta * a));
        *d1 = s; *d2 = ctx.beta * s * (1.0 - s); return;
    case SOFTPLUS:
        if (a > ctx.softplus_threshold) { *f = a; *d1 = 1; *d2 = 0; return; }
        *f = log1p(exp(a));
        s = 1.0 / (1.0 + exp(-a));
        *d1 = s; *d2 = s * (1.0 - s); return;
    default: /* TANH */
        s = tanh(a);
        *f = s; *d1 = 1.0 - s * s; *d2 = -2.0 * s * (1.0 - s * s); return;
    }
}

/* Forward pass at z: every hidden layer's pre-activation in pre, act' in d1, act'' in d2 (each laid out
 * layer after layer); returns log g. work: scratch of at least the widest layer. */
static double forward(const double* z, double* pre, double* d1, double* d2, double* work) {
    int off = 0, n = ctx.width[0];
    double* h = work;  /* the current layer's outputs */
    for (int i = 0; i < n; i++) pre[i] = ctx.a1_0[i] + dot(ctx.A1 + (size_t)i * K, z, K);
    for (int k = 1; k <= ctx.layers; k++) {
        for (int i = 0; i < n; i++) activation(pre[off + i], h + i, d1 + off + i, d2 + off + i);
        int n_out = ctx.width[k];
        double* next = pre + off + n;
        const double* W = ctx.W[k - 1];
        for (int i = 0; i < n_out; i++) next[i] = ctx.b[k - 1][i] + dot(W + (size_t)i * n, h, n);
        off += n;
        n = n_out;
    }
    return pre[off] * ctx.out_std + ctx.out_mean;
}

static int total_hidden(void) {
    int t = 0;
    for (int k = 0; k < ctx.layers; k++) t += ctx.width[k];
    return t;
}

/* Backward pass: the adjoint of every hidden layer's output (d log g / d h_k) into hbar, laid out as
 * pre; the gradient of log g with respect to z into grad. work: scratch of at least the hidden
 * units plus the widest layer. */
static void backward(const double* d1, double* hbar, double* grad, double* work) {
    int offs[MAX_LAYERS + 1], off = 0;
    for (int k = 0; k < ctx.layers; k++) { offs[k] = off; off += ctx.width[k]; }
    double* abar = work;  /* adjoint of the pre-activations of the layer above */
    double* tmp = work + total_hidden();
    abar[0] = ctx.out_std;
    for (int k = ctx.layers; k >= 1; k--) {  /* from layer k's pre-activations to layer k-1's outputs */
        int n_in = ctx.width[k - 1], n_out = ctx.width[k];
        const double* W = ctx.W[k - 1];
        double* hb = hbar + offs[k - 1];
        for (int j = 0; j < n_in; j++) hb[j] = 0;
        for (int i = 0; i < n_out; i++)
            for (int j = 0; j < n_in; j++) hb[j] += W[i * n_in + j] * abar[i];
        for (int j = 0; j < n_in; j++) tmp[j] = hb[j] * d1[offs[k - 1] + j];
        memcpy(abar, tmp, n_in * sizeof(double));
    }
    for (int j = 0; j < K; j++) grad[j] = 0;
    for (int i = 0; i < ctx.width[0]; i++)
        for (int j = 0; j < K; j++) grad[j] += ctx.A1[i * K + j] * abar[i];
}

static double snap_part(const double* z, double* grad, double* hess) {
    double v = ctx.s0;
    for (int i = 0; i < K; i++) {
        double Hz = 0;
        for (int j = 0; j < K; j++) Hz += ctx.Hs[i * K + j] * z[j];
        v += ctx.gs[i] * z[i] + 0.5 * z[i] * Hz;
        if (grad) grad[i] = ctx.gs[i] + Hz;
    }
    if (hess) memcpy(hess, ctx.Hs, K * K * sizeof(double));
    return v;
}

#define MAX_HIDDEN 8192
static double s_pre[MAX_HIDDEN + 1], s_d1[MAX_HIDDEN], s_d2[MAX_HIDDEN], s_hbar[MAX_HIDDEN];

static int value(const double* z, double* f) {
    if (total_hidden() > MAX_HIDDEN) return 1;
    double logg = forward(z, s_pre, s_d1, s_d2, ctx.work);
    *f = (snap_part(z, 0, 0) + ctx.weight * exp(logg)) / ctx.J0;
    return 0;
}

static int gradient(const double* z, double* out) {
    double glog[K], gs[K];
    if (total_hidden() > MAX_HIDDEN) return 1;
    double g = exp(forward(z, s_pre, s_d1, s_d2, ctx.work));
    backward(s_d1, s_hbar, glog, ctx.work);
    snap_part(z, gs, 0);
    for (int j = 0; j < K; j++) out[j] = (gs[j] + ctx.weight * g * glog[j]) / ctx.J0;
    return 0;
}

static int hessian(const double* z, double* out) {
    double glog[K];
    if (total_hidden() > MAX_HIDDEN) return 1;
    double g = exp(forward(z, s_pre, s_d1, s_d2, ctx.work));
    backward(s_d1, s_hbar, glog, ctx.work);
    static vd Hacc[K * KV];  /* d2 log g / dz2, rows padded to KP */
    for (int i = 0; i < K * KV; i++) Hacc[i] = (vd){0, 0, 0, 0};
    /* tangents: T (width, KP) of the current layer's pre-activations, U = act' * T; padding zero */
    int maxw = 0;
    for (int k = 0; k < ctx.layers; k++) if (ctx.width[k] > maxw) maxw = ctx.width[k];
    double* T = ctx.work;
    double* U = ctx.work + (size_t)maxw * KP;
    for (int i = 0; i < ctx.width[0]; i++) {
        memcpy(T + (size_t)i * KP, ctx.A1 + (size_t)i * K, K * sizeof(double));
        for (int a = K; a < KP; a++) T[(size_t)i * KP + a] = 0;
    }
    int off = 0;
    for (int k = 1; k <= ctx.layers; k++) {
        int n = ctx.width[k - 1];
        for (int i = 0; i < n; i++) {
            double c = s_hbar[off + i] * s_d2[off + i], s = s_d1[off + i];
            const double* t = T + (size_t)i * KP;
            const vd* tv = (const vd*)t;
            if (c != 0)
                for (int a = 0; a < K; a++) {
                    double ca = c * t[a];
                    for (int v = 0; v < KV; v++) Hacc[a * KV + v] += ca * tv[v];
                }
            vd* uv = (vd*)(U + (size_t)i * KP);
            for (int v = 0; v < KV; v++) uv[v] = s * tv[v];
        }
        if (k == ctx.layers) break;
        int n_out = ctx.width[k];
        const double* W = ctx.W[k - 1];
        int i = 0;
        for (; i + 2 <= n_out; i += 2) {  /* two rows of W at a time: each row of U loaded once for both */
            vd r0[KV], r1[KV];
            for (int a = 0; a < KV; a++) r0[a] = r1[a] = (vd){0, 0, 0, 0};
            const double *w0 = W + (size_t)i * n, *w1 = w0 + n;
            for (int j = 0; j < n; j++) {
                const vd* u = (const vd*)(U + (size_t)j * KP);
                for (int a = 0; a < KV; a++) { r0[a] += w0[j] * u[a]; r1[a] += w1[j] * u[a]; }
            }
            memcpy(T + (size_t)i * KP, r0, KP * sizeof(double));
            memcpy(T + (size_t)(i + 1) * KP, r1, KP * sizeof(double));
        }
        for (; i < n_out; i++) {
            vd r0[KV];
            for (int a = 0; a < KV; a++) r0[a] = (vd){0, 0, 0, 0};
            const double* w0 = W + (size_t)i * n;
            for (int j = 0; j < n; j++) {
                const vd* u = (const vd*)(U + (size_t)j * KP);
                for (int a = 0; a < KV; a++) r0[a] += w0[j] * u[a];
            }
            memcpy(T + (size_t)i * KP, r0, KP * sizeof(double));
        }
        off += n;
    }
    double hs[K * K];
    snap_part(z, 0, hs);
    double s = ctx.weight * g / ctx.J0;
    const double* Hl = (const double*)Hacc;
    for (int a = 0; a < K; a++)  /* column-major = row-major: the Hessian is symmetric */
        for (int bb = 0; bb < K; bb++)
            out[a * K + bb] = hs[a * K + bb] / ctx.J0 + s * (Hl[a * KP + bb] + glog[a] * glog[bb]);
    return 0;
}

/* ---- CasADi's external-function convention: f(z); jac_f(z, f); jac_jac_f(z, f, jac_f) ---- */
static const casadi_int sp_z[3] = {K, 1, 1}, sp_scalar[3] = {1, 1, 1}, sp_row[3] = {1, K, 1}, sp_hess[3] = {K, K, 1};
static casadi_int sp_zero_col[4] = {K, 1, 0, 0};

static int work(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw, casadi_int* sz_w) {
    *sz_arg = 3; *sz_res = 2; *sz_iw = 0; *sz_w = 0;
    return 0;
}

casadi_int CAT(F, _n_in)(void) { return 1; }
casadi_int CAT(F, _n_out)(void) { return 1; }
const casadi_int* CAT(F, _sparsity_in)(casadi_int i) { return i == 0 ? sp_z : 0; }
const casadi_int* CAT(F, _sparsity_out)(casadi_int i) { return i == 0 ? sp_scalar : 0; }
int CAT(F, _work)(casadi_int* a, casadi_int* r, casadi_int* iw, casadi_int* w) { return work(a, r, iw, w); }
int F(const double** arg, double** res, casadi_int* iw, double* w, int mem) {
    if (!res[0]) return 0;
    FLUSH_BEGIN
    int status = value(arg[0], res[0]);
    FLUSH_END
    return status;
}

casadi_int CAT(JF, _n_in)(void) { return 2; }
casadi_int CAT(JF, _n_out)(void) { return 1; }
const casadi_int* CAT(JF, _sparsity_in)(casadi_int i) { return i == 0 ? sp_z : i == 1 ? sp_scalar : 0; }
const casadi_int* CAT(JF, _sparsity_out)(casadi_int i) { return i == 0 ? sp_row : 0; }
int CAT(JF, _work)(casadi_int* a, casadi_int* r, casadi_int* iw, casadi_int* w) { return work(a, r, iw, w); }
int JF(const double** arg, double** res, casadi_int* iw, double* w, int mem) {
    if (!res[0]) return 0;
    FLUSH_BEGIN
    int status = gradient(arg[0], res[0]);
    FLUSH_END
    return status;
}

casadi_int CAT(HF, _n_in)(void) { return 3; }
casadi_int CAT(HF, _n_out)(void) { return 2; }
const casadi_int* CAT(HF, _sparsity_in)(casadi_int i) { return i == 0 ? sp_z : i == 1 ? sp_scalar : i == 2 ? sp_row : 0; }
const casadi_int* CAT(HF, _sparsity_out)(casadi_int i) { return i == 0 ? sp_hess : i == 1 ? sp_zero_col : 0; }
int CAT(HF, _work)(casadi_int* a, casadi_int* r, casadi_int* iw, casadi_int* w) { return work(a, r, iw, w); }
int HF(const double** arg, double** res, casadi_int* iw, double* w, int mem) {
    if (!res[0]) return 0;
    FLUSH_BEGIN
    int status = hessian(arg[0], res[0]);
    FLUSH_END
    return status;
}

/* ---- the paper's PGD (dragaware/planners/pgd.py) on this network, for K = n_c (z = c) ----
 * B keyframe sets, each from c0 with its snap matrix H (K, K), projector P (K, K) and first step;
 * the same rule as the NumPy loop: grad = 2 H c + w grad g, direction -P grad, Armijo backtracking
 * (factor 0.5, at most 15 halvings, decrease 1e-4 t |d|^2) from twice the last accepted step; a set
 * whose trials all fail keeps its iterate and gradient. Writes path ((iterations + 1), B, K), the
 * final objective J (B) and the step (B, updated). The sets are shared out over ``threads`` OpenMP
 * threads. The network must be bound with c0 = 0, N = I. */
static double snap_full(const double* H, const double* c, double* Hc) {
    double v = 0;
    for (int i = 0; i < K; i++) {
        double s = dot(H + (size_t)i * K, c, K);
        if (Hc) Hc[i] = s;
        v += c[i] * s;
    }
    return v;
}

int CAT(NAME, _pgd)(int B, int iterations, const double* c0, const double* H, const double* P, double* step,
                    double weight, double* path, double* J_out, int threads) {
    if (total_hidden() > MAX_HIDDEN) return 1;
    int hidden = total_hidden(), widest = 0, failed = 0;
    for (int k = 0; k <= ctx.layers; k++) if (ctx.width[k] > widest) widest = ctx.width[k];
    /* each thread its own scratch; a set is one thread's work from start to end, so the result does
     * not depend on the number of threads */
    #pragma omp parallel num_threads(threads) reduction(|: failed)
    {
    FLUSH_BEGIN
    size_t n_scratch = 4 * (size_t)hidden + 1 + (size_t)hidden + widest;
    double* scratch = malloc(n_scratch * sizeof(double));
    if (!scratch) failed = 1;
    double *pre = scratch, *d1 = pre + hidden + 1, *d2 = d1 + hidden, *hbar = d2 + hidden, *work = hbar + hidden;
    double C[K], trial[K], gg[K], grad[K], dir[K], Hc[K], glog[K];
    #pragma omp for schedule(dynamic, 1)
    for (int b = 0; b < B; b++) {
        if (!scratch) continue;
        const double* Hb = H + (size_t)b * K * K;
        const double* Pb = P + (size_t)b * K * K;
        memcpy(C, c0 + (size_t)b * K, K * sizeof(double));
        double gv = exp(forward(C, pre, d1, d2, work));
        backward(d1, hbar, glog, work);
        for (int j = 0; j < K; j++) gg[j] = gv * glog[j];
        double J = snap_full(Hb, C, 0) + weight * gv;
        memcpy(path + (size_t)b * K, C, K * sizeof(double));
        for (int it = 0; it < iterations; it++) {
            snap_full(Hb, C, Hc);
            for (int j = 0; j < K; j++) grad[j] = 2.0 * Hc[j] + weight * gg[j];
            double dd = 0;
            for (int j = 0; j < K; j++) { dir[j] = -dot(Pb + (size_t)j * K, grad, K); }
            for (int j = 0; j < K; j++) dd += dir[j] * dir[j];
            double t = 2.0 * step[b];
            int accepted = 0;
            double g_acc = 0;
            for (int ls = 0; ls < 15; ls++) {
                for (int j = 0; j < K; j++) trial[j] = C[j] + t * dir[j];
                double gt = exp(forward(trial, pre, d1, d2, work));
                double Jt = snap_full(Hb, trial, 0) + weight * gt;
                if (isfinite(Jt) && Jt <= J - 1e-4 * t * dd) {
                    memcpy(C, trial, K * sizeof(double));
                    J = Jt; step[b] = t; accepted = 1; g_acc = gt;
                    break;
                }
                t *= 0.5;
            }
            memcpy(path + ((size_t)(it + 1) * B + b) * K, C, K * sizeof(double));
            if (it + 1 == iterations) break;  /* the last iterate's gradient is not used */
            if (accepted) {  /* d1 holds the accepted trial's forward pass */
                backward(d1, hbar, glog, work);
                for (int j = 0; j < K; j++) gg[j] = g_acc * glog[j];
            }
        }
        J_out[b] = J;
    }
    free(scratch);
    FLUSH_END
    }
    return failed ? 2 : 0;
}
