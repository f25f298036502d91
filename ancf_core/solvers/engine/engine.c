/* ancfkit compiled engine: one implicit time step, Newton with a kept banded factorization.
 *
 * This file is appended to the CasADi-generated C of five Functions (engine.py builds
 * them from the one generalized-alpha scheme of alpha_scheme.py and the model's
 * force_function / tangent_function):
 *   eng_predict: [x (4n), h]                         -> [q1, v1, a1]
 *   eng_coef   : [h]                                 -> [c_a, c_v]
 *   eng_res    : [q1, v1, t1, p]                     -> [f(q1, v1, t1)]
 *   eng_mat    : [q1, v1, t1, p]                     -> [K, C] on the pattern of S
 * (K = -df/dq, C = -df/dv; the mass matrix's values on that pattern are data given to
 * eng_init), so that S = c_a M + c_v C + K is refactorized for a new step size without
 * evaluating the tangent again.
 *   eng_finish : [x (4n), q1, v1, a1, h]             -> [x_next (4n), e (n)]
 * It knows nothing of the scheme beyond the increment directions dv1 = c_v dq1,
 * da1 = c_a dq1, and nothing of the model. Pure C99 with <math.h> only, so that the
 * FMU can compile the same file.
 *
 * Newton (the policy of ancf_core NewtonOptions, as the Python GeneralizedAlpha):
 * converged when the error left after the last increment, theta/(1-theta) ||dq||_inf
 * (theta the contraction rate; ||dq|| itself at the first iteration), is within
 * atol + rtol ||q||_inf and the residual ||M a - f||_inf is within residual_rtol times
 * the force scale (or at its round-off floor 1e3 eps max|S| ||q||, or the increment is at
 * round-off / 1e-3 of its tolerance). Modified Newton keeps the tangent K, C and the
 * factorization of S across iterations and steps: a new step size only refactorizes
 * (the banded LU is cheap next to a tangent evaluation); the tangent is evaluated again
 * when the contraction rate exceeds contraction_limit, or when a step failed on a stale
 * tangent (then the step is retried once with a fresh one).
 *
 * Linear algebra: S is scattered into LAPACK-style band storage in a bandwidth-reducing
 * ordering chosen in Python (reverse Cuthill-McKee) and factorized by banded LU with
 * partial pivoting (the algorithm of LAPACK dgbtf2 / dgbtrs).
 */

#include <math.h>
#include <string.h>

#define ENG_OK 0
#define ENG_NEWTON_FAILED 1
#define ENG_NONFINITE 2
#define ENG_SINGULAR 3
#define ENG_EVAL_FAILED 4

typedef struct {
    /* sizes */
    long long n, np, nnz, kl, ku, ldab;
    /* options */
    long long max_iterations, modified;
    double increment_rtol, increment_atol, residual_rtol, contraction_limit;
    /* counters (cumulative) */
    long long steps, newton_iterations, rhs_evaluations, jacobian_evaluations,
        factorizations, failed_steps;
    /* last step */
    double last_res, last_inc, last_scale;
    long long last_iterations;
    /* factorization state */
    long long have_lu;
    double lu_h, s_max;
} EngineInfo;

typedef struct {
    EngineInfo info;
    const casadi_int* perm;    /* new -> old index, n */
    const casadi_int* bandpos; /* position in band storage of each nonzero of S, nnz */
    const casadi_int* colind;  /* CCS pattern of S: n + 1 column starts, nnz rows */
    const casadi_int* row;
    double* p;                 /* parameters, np (+1) */
    double* ab;                /* band storage ldab * n */
    casadi_int* piv;           /* n */
    double *q1, *v1, *a1, *r, *ma, *dq, *b;
    double *mval, *kval, *cval; /* M, K, C on the pattern of S, nnz each */
    long long have_kc;          /* kval, cval hold a tangent */
    /* CasADi work arrays, sized for the largest Function */
    const casadi_real** arg;
    casadi_real** res;
    casadi_int* iw;
    casadi_real* w;
} Engine;

static void eng_work_size(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw,
                          casadi_int* sz_w) {
    casadi_int a, r, i, w;
    *sz_arg = *sz_res = *sz_iw = *sz_w = 0;
/* raise *sz_* to fn's work sizes (locals a, r, i, w); also used by sensitivity.c */
#define ENG_MAXW(fn)                                  \
    fn##_work(&a, &r, &i, &w);                        \
    if (a > *sz_arg) *sz_arg = a;                     \
    if (r > *sz_res) *sz_res = r;                     \
    if (i > *sz_iw) *sz_iw = i;                       \
    if (w > *sz_w) *sz_w = w;
    ENG_MAXW(eng_predict)
    ENG_MAXW(eng_coef)
    ENG_MAXW(eng_res)
    ENG_MAXW(eng_mat)
    ENG_MAXW(eng_finish)
}

/* Bytes needed for an engine of these sizes (the caller owns the memory). */
long long eng_size(long long n, long long np, long long nnz, long long kl, long long ku) {
    casadi_int sa, sr, si, sw;
    long long ldab = 2 * kl + ku + 1;
    eng_work_size(&sa, &sr, &si, &sw);
    return (long long)sizeof(Engine) + 8 * (np + 1 + ldab * n + n + 7 * n + 3 * nnz + 16) +
           (long long)sizeof(void*) * (sa + sr + 2) + (long long)sizeof(casadi_int) * (si + 1) +
           8 * (sw + 1);
}

/* Lay out an engine in mem (eng_size bytes, 8-byte aligned). perm, bandpos, colind and
 * row (S's CCS pattern) must outlive it; p and mval (M's values on that pattern) are
 * copied. Returns the engine. */
Engine* eng_init(void* mem, long long n, long long np, long long nnz, long long kl,
                 long long ku, const casadi_int* perm, const casadi_int* bandpos,
                 const casadi_int* colind, const casadi_int* row, const double* p,
                 const double* mval) {
    Engine* e = (Engine*)mem;
    char* cur = (char*)mem + sizeof(Engine);
    casadi_int sa, sr, si, sw;
    long long i;
    memset(e, 0, sizeof(Engine));
    eng_work_size(&sa, &sr, &si, &sw);
    e->info.n = n;
    e->info.np = np;
    e->info.nnz = nnz;
    e->info.kl = kl;
    e->info.ku = ku;
    e->info.ldab = 2 * kl + ku + 1;
    e->info.max_iterations = 15;
    e->info.modified = 1;
    e->info.increment_rtol = 1e-10;
    e->info.increment_atol = 1e-12;
    e->info.residual_rtol = 1e-8;
    e->info.contraction_limit = 0.5;
    e->perm = perm;
    e->bandpos = bandpos;
    e->colind = colind;
    e->row = row;
#define ENG_TAKE(ptr, type, count)        \
    ptr = (type*)cur;                     \
    cur += 8 * ((sizeof(type) * (count) + 7) / 8);
    ENG_TAKE(e->p, double, np + 1)
    ENG_TAKE(e->ab, double, e->info.ldab * n)
    ENG_TAKE(e->piv, casadi_int, n)
    ENG_TAKE(e->q1, double, n)
    ENG_TAKE(e->v1, double, n)
    ENG_TAKE(e->a1, double, n)
    ENG_TAKE(e->r, double, n)
    ENG_TAKE(e->ma, double, n)
    ENG_TAKE(e->dq, double, n)
    ENG_TAKE(e->b, double, n)
    ENG_TAKE(e->mval, double, nnz + 1)
    ENG_TAKE(e->kval, double, nnz + 1)
    ENG_TAKE(e->cval, double, nnz + 1)
    ENG_TAKE(e->arg, const casadi_real*, sa + 1)
    ENG_TAKE(e->res, casadi_real*, sr + 1)
    ENG_TAKE(e->iw, casadi_int, si + 1)
    ENG_TAKE(e->w, casadi_real, sw + 1)
#undef ENG_TAKE
    for (i = 0; i < np; ++i) e->p[i] = p[i];
    for (i = 0; i < nnz; ++i) e->mval[i] = mval[i];
    return e;
}

EngineInfo* eng_info(Engine* e) { return &e->info; }

void eng_set_parameters(Engine* e, const double* p) {
    long long i;
    for (i = 0; i < e->info.np; ++i) e->p[i] = p[i];
    e->info.have_lu = 0;
    e->have_kc = 0;
}

void eng_invalidate(Engine* e) {
    e->info.have_lu = 0;
    e->have_kc = 0;
}

static double norm_inf(const double* v, long long n) {
    double m = 0.0;
    long long i;
    for (i = 0; i < n; ++i) {
        double a = fabs(v[i]);
        if (!(a <= m)) m = a; /* NaN propagates */
    }
    return m;
}

/* Banded LU with partial pivoting (LAPACK dgbtf2, 0-based). A(i,j) lives at
 * ab[kv + i - j + j*ldab]; returns 0 or 1 + the first zero pivot. */
static long long band_factor(double* ab, casadi_int* piv, long long n, long long kl,
                             long long ku, long long ldab) {
    long long kv = kl + ku, j, r, c, ju = 0;
    for (j = 0; j < n; ++j) {
        long long km = kl < n - 1 - j ? kl : n - 1 - j, p = 0, last;
        double big = fabs(ab[kv + j * ldab]), pivot;
        double* col = ab + kv + j * ldab;
        for (r = 1; r <= km; ++r)
            if (fabs(col[r]) > big) {
                big = fabs(col[r]);
                p = r;
            }
        piv[j] = j + p;
        if (!(big > 0.0)) return j + 1;
        last = j + ku + p < n - 1 ? j + ku + p : n - 1;
        if (last > ju) ju = last;
        if (p != 0)
            for (c = j; c <= ju; ++c) {
                double* x = ab + kv + j - c + c * ldab;
                double t = x[0];
                x[0] = x[p];
                x[p] = t;
            }
        pivot = col[0];
        for (r = 1; r <= km; ++r) col[r] /= pivot;
        for (c = j + 1; c <= ju; ++c) {
            double* x = ab + kv + j - c + c * ldab;
            double ajc = x[0];
            if (ajc != 0.0)
                for (r = 1; r <= km; ++r) x[r] -= col[r] * ajc;
        }
    }
    return 0;
}

static void band_solve(const double* ab, const casadi_int* piv, long long n, long long kl,
                       long long ku, long long ldab, double* b) {
    long long kv = kl + ku, j, r, i;
    for (j = 0; j < n; ++j) {
        long long km = kl < n - 1 - j ? kl : n - 1 - j;
        long long p = piv[j];
        const double* col = ab + kv + j * ldab;
        double bj;
        if (p != j) {
            double t = b[j];
            b[j] = b[p];
            b[p] = t;
        }
        bj = b[j];
        if (bj != 0.0)
            for (r = 1; r <= km; ++r) b[j + r] -= col[r] * bj;
    }
    for (j = n - 1; j >= 0; --j) {
        long long i0 = j - kv > 0 ? j - kv : 0;
        const double* colj = ab + kv - j + j * ldab; /* colj[i] = U(i, j) */
        double bj;
        b[j] /= colj[j];
        bj = b[j];
        if (bj != 0.0)
            for (i = i0; i < j; ++i) b[i] -= colj[i] * bj;
    }
}

/* r = M a1 - f(q1, v1, t1) and ma = M a1 (M a sparse product here: the generated
 * code's general sparse-sparse product cost half the element kernels, measured) */
static int eval_res(Engine* e, double t1) {
    long long j, k, n = e->info.n;
    e->arg[0] = e->q1;
    e->arg[1] = e->v1;
    e->arg[2] = &t1;
    e->arg[3] = e->p;
    e->res[0] = e->r;
    e->info.rhs_evaluations++;
    if (eng_res(e->arg, e->res, e->iw, e->w, 0) != 0) return 1;
    memset(e->ma, 0, sizeof(double) * n);
    for (j = 0; j < n; ++j) {
        double aj = e->a1[j];
        for (k = e->colind[j]; k < e->colind[j + 1]; ++k) e->ma[e->row[k]] += e->mval[k] * aj;
    }
    for (j = 0; j < n; ++j) e->r[j] = e->ma[j] - e->r[j];
    return 0;
}

/* Evaluate K, C at (q1, v1, t1); returns ENG_OK or an error code. */
static int evaluate_tangent(Engine* e, double t1) {
    long long k, nnz = e->info.nnz;
    e->arg[0] = e->q1;
    e->arg[1] = e->v1;
    e->arg[2] = &t1;
    e->arg[3] = e->p;
    e->res[0] = e->kval;
    e->res[1] = e->cval;
    e->info.jacobian_evaluations++;
    e->have_kc = 0;
    if (eng_mat(e->arg, e->res, e->iw, e->w, 0) != 0) return ENG_EVAL_FAILED;
    for (k = 0; k < nnz; ++k)
        if (!isfinite(e->kval[k]) || !isfinite(e->cval[k])) return ENG_NONFINITE;
    e->have_kc = 1;
    return ENG_OK;
}

/* Assemble S = c_a M + c_v C + K from the kept K, C and factorize it. */
static int factorize(Engine* e, double h, double c_a, double c_v) {
    long long k, nnz = e->info.nnz, n = e->info.n, ldab = e->info.ldab;
    double smax = 0.0;
    memset(e->ab, 0, sizeof(double) * ldab * n);
    for (k = 0; k < nnz; ++k) {
        double s = c_a * e->mval[k] + c_v * e->cval[k] + e->kval[k];
        e->ab[e->bandpos[k]] += s;
        if (fabs(s) > smax) smax = fabs(s);
    }
    e->info.factorizations++;
    if (band_factor(e->ab, e->piv, n, e->info.kl, e->info.ku, ldab) != 0) {
        e->info.have_lu = 0;
        return ENG_SINGULAR;
    }
    e->info.have_lu = 1;
    e->info.lu_h = h;
    e->info.s_max = smax;
    return ENG_OK;
}

/* dq = -S^-1 r in the original ordering */
static void solve_increment(Engine* e) {
    long long i, n = e->info.n;
    for (i = 0; i < n; ++i) e->b[i] = e->r[e->perm[i]];
    band_solve(e->ab, e->piv, n, e->info.kl, e->info.ku, e->info.ldab, e->b);
    for (i = 0; i < n; ++i) e->dq[e->perm[i]] = -e->b[i];
}

static int newton(Engine* e, const double* x, double t, double h, int full,
                  int* fresh_out) {
    EngineInfo* I = &e->info;
    long long n = I->n, i, k;
    double c[2], t1 = t + h, c_a, c_v;
    double inc = INFINITY, inc_prev = INFINITY, res = INFINITY, r_scale = 0.0;
    int inc_ok = 0, fresh = 0, rc;
    const double eps = 2.220446049250313e-16;
    /* predictor and coefficients */
    e->arg[0] = &h;
    e->res[0] = c;
    e->res[1] = c + 1;
    if (eng_coef(e->arg, e->res, e->iw, e->w, 0) != 0) return ENG_EVAL_FAILED;
    c_a = c[0];
    c_v = c[1];
    e->arg[0] = x;
    e->arg[1] = &h;
    e->res[0] = e->q1;
    e->res[1] = e->v1;
    e->res[2] = e->a1;
    if (eng_predict(e->arg, e->res, e->iw, e->w, 0) != 0) return ENG_EVAL_FAILED;
    /* a new step size changes S's coefficients only: refactorize the kept K, C (no
     * tangent evaluation) */
    if (full) e->have_kc = 0;
    /* (a step shortened by round-off to land on an output time is the same h) */
    if (I->have_lu && fabs(h - I->lu_h) > 1e-10 * h) I->have_lu = 0;
    I->last_iterations = 0;
    for (k = 0; k <= I->max_iterations; ++k) {
        double q_norm, inc_tol, theta, err_est;
        if (eval_res(e, t1) != 0) return ENG_EVAL_FAILED;
        res = norm_inf(e->r, n);
        I->last_res = res;
        if (!isfinite(res)) return ENG_NONFINITE;
        if (k == 0) {
            /* force scale: max(|f(predictor)|, |M a_n|); a1 = a_n at the predictor */
            double fmax = 0.0, mmax = 0.0;
            for (i = 0; i < n; ++i) {
                double f = fabs(e->ma[i] - e->r[i]), m = fabs(e->ma[i]);
                if (f > fmax) fmax = f;
                if (m > mmax) mmax = m;
            }
            r_scale = fmax > mmax ? fmax : mmax;
            I->last_scale = r_scale;
        }
        q_norm = norm_inf(e->q1, n);
        inc_tol = I->increment_atol + I->increment_rtol * q_norm;
        if (inc_ok && (res <= I->residual_rtol * r_scale ||
                       res <= 1e3 * eps * I->s_max * q_norm || inc <= 10.0 * eps * q_norm ||
                       inc <= 1e-3 * inc_tol)) {
            *fresh_out = fresh;
            return ENG_OK;
        }
        if (k == I->max_iterations) break;
        if (!e->have_kc) {
            rc = evaluate_tangent(e, t1);
            if (rc != ENG_OK) return rc;
            I->have_lu = 0;
            fresh = 1;
        }
        if (!I->have_lu) {
            rc = factorize(e, h, c_a, c_v);
            if (rc != ENG_OK) return rc;
        }
        solve_increment(e);
        I->newton_iterations++;
        I->last_iterations++;
        for (i = 0; i < n; ++i) {
            double d = e->dq[i];
            e->q1[i] += d;
            e->v1[i] += c_v * d;
            e->a1[i] += c_a * d;
        }
        inc_prev = inc;
        inc = norm_inf(e->dq, n);
        I->last_inc = inc;
        if (!isfinite(inc)) return ENG_NONFINITE;
        theta = (isfinite(inc_prev) && inc_prev > 0.0) ? inc / inc_prev : 0.0;
        err_est = (theta > 0.0 && theta < 1.0) ? inc * theta / (1.0 - theta) : inc;
        inc_ok = err_est <= inc_tol;
        if (!full) {
            /* slow: a stale tangent, or one taken too far from the solution (then
             * full Newton for the rest of the step) */
            if (theta > I->contraction_limit) e->have_kc = 0;
        } else if (!inc_ok) {
            e->have_kc = 0;
        }
        if (fresh && k >= 3 && theta > 2.0 && inc > 1e3 * I->increment_atol) break;
    }
    *fresh_out = fresh;
    return ENG_NEWTON_FAILED;
}

/* One step of size h from state x (4n) at time t into x_next (4n) and the local error
 * vector err (n). Returns ENG_OK or an error code; x is never modified. */
int eng_step(Engine* e, const double* x, double t, double h, double* x_next, double* err) {
    int fresh = 0, rc, modified = (int)e->info.modified;
    int stale = modified && e->have_kc;
    rc = newton(e, x, t, h, !modified, &fresh);
    if (rc != ENG_OK && stale) {
        /* started on a tangent from an earlier state (and any refresh was taken at
         * iterates it had led astray): retry once from the predictor, fresh */
        e->have_kc = 0;
        rc = newton(e, x, t, h, 0, &fresh);
    }
    if (rc != ENG_OK && modified) {
        /* last resort, as robust as the full Newton of the Python reference: a fresh
         * tangent at every iteration (stiff transients whose first correction moves
         * far from where the tangent was taken) */
        e->have_kc = 0;
        rc = newton(e, x, t, h, 1, &fresh);
    }
    if (rc != ENG_OK) {
        e->have_kc = 0;
        e->info.failed_steps++;
        return rc;
    }
    e->arg[0] = x;
    e->arg[1] = e->q1;
    e->arg[2] = e->v1;
    e->arg[3] = e->a1;
    e->arg[4] = &h;
    e->res[0] = x_next;
    e->res[1] = err;
    if (eng_finish(e->arg, e->res, e->iw, e->w, 0) != 0) return ENG_EVAL_FAILED;
    e->info.steps++;
    return ENG_OK;
}

/* n_steps fixed steps of size h from (x, t); the state after step i goes to
 * hist + 4n i when hist is not NULL. x is overwritten with the last accepted state.
 * Returns the number of accepted steps; *status gets ENG_OK or the failure code. */
long long eng_run(Engine* e, double* x, double t, double h, long long n_steps,
                  double* hist, double* scratch, int* status) {
    long long s, n4 = 4 * e->info.n, i;
    double* err = scratch;         /* n */
    double* xn = scratch + e->info.n; /* 4n */
    *status = ENG_OK;
    for (s = 0; s < n_steps; ++s) {
        int rc = eng_step(e, x, t + (double)s * h, h, xn, err);
        if (rc != ENG_OK) {
            *status = rc;
            return s;
        }
        for (i = 0; i < n4; ++i) x[i] = xn[i];
        if (hist) memcpy(hist + n4 * s, x, sizeof(double) * n4);
    }
    return n_steps;
}
