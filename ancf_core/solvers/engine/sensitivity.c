/* ancfkit compiled engine: flow steps and their exact discrete sensitivities.
 *
 * Appended after engine.c (same translation unit: it uses the Engine struct, its
 * residual and tangent evaluations, its banded LU and convergence rule) when flow.py
 * builds a flow map. eng_sens_run takes N steps (flow_step: a Newton of its own, see
 * flow_newton, then eng_finish) and propagates derivatives after each (eng_sens_step).
 * It needs the generated Functions of flow.py besides engine.c's five:
 *   eng_jpredict: [x (4n), h]             -> [d(q1, v1, a1)/dx (3n x 4n), .../dh (3n)]
 *   eng_dcoef   : [h]                     -> [dc_a/dh, dc_v/dh]
 *   eng_jfinish : [x, q1, v1, a1, h]      -> [dx_next/d(x, q1, v1, a1) (4n x 7n),
 *                                             dx_next/dh (4n)]
 *   eng_dres    : [q1, v1, t1, p, dt1, dp] -> [dr = -df]  (only with ENG_HAVE_DRES)
 * (Jacobians of eng_predict and eng_finish, sparse; the forward derivative of eng_res
 * in t1 and p).
 *
 * The step solves R(d; x, h, t1, p) = M a1 - f(q1, v1, t1, p) = 0 for the increment d
 * from the predictor, q1 = qp(x, h) + d, v1 = vp(x, h) + c_v(h) d, a1 = ap(x, h) +
 * c_a(h) d, then x_next = finish(x, q1, v1, a1, h). Differentiating R = 0 at the
 * converged iterate in a direction (dx, dh, dt, dp):
 *   S dd = -[M (dap + dc_a d) + K dqp + C (dvp + dc_v d) + R_t dt1 + R_p dp],
 * with S = c_a M + c_v C + K the exact iteration matrix (K = -df/dq, C = -df/dv) of a
 * FRESH tangent at the converged iterate and dt1 = dt + dh; then dq1 = dqp + dd,
 * dv1 = dvp + dc_v d + c_v dd, da1 = dap + dc_a d + c_a dd, and dx_next by the chain
 * rule through finish. These are the derivatives of the discrete map (to the Newton
 * tolerance of the step), so Newton on a fixed point of the map converges
 * quadratically.
 *
 * The m directions are propagated together as a dense block stored row-major
 * (4n rows of m entries: every operation is an axpy over a row of m, which the
 * compiler vectorizes), through the banded LU of S with m right-hand sides.
 *
 * The fresh factorization replaces the engine's kept one (K, C at the converged state,
 * S at this h): the next step's Newton may start from it, as after a refresh.
 * Counters: one tangent evaluation and one factorization more per step.
 */

typedef struct {
    Engine* e;
    const casadi_int* colind; /* pattern of S (CCS), n + 1 */
    const casadi_int* row;    /* nnz */
    casadi_int* pinv;         /* old -> new index of the engine's ordering, n */
    double *qp, *vp, *ap, *d, *dr, *dpcol, *xn, *err, *qb, *vb, *ab0, *aprev;
    double *jp, *jph, *jf, *jfh; /* Jacobian values of predict and finish */
    const casadi_real** arg;
    casadi_real** res;
    casadi_int* iw;
    casadi_real* w;
} EngineSens;

static long long sp_nnz(const casadi_int* sp) {
    return sp[2] == 1 ? sp[0] * sp[1] : sp[2 + sp[1]];
}

/* out (nrow x m rows) += J in, J given by CasADi's compressed sparsity sp and values;
 * input row c is in1 + c m for c < split, else in2 + (c - split) m. */
static void sp_block_acc(const casadi_int* sp, const double* val, const double* in1,
                         const double* in2, long long split, double* out, long long m) {
    long long nrow = sp[0], ncol = sp[1], c, k, j;
    int dense = sp[2] == 1;
    const casadi_int* colind = sp + 2;
    const casadi_int* row = sp + 3 + ncol;
    for (c = 0; c < ncol; ++c) {
        const double* x = c < split ? in1 + c * m : in2 + (c - split) * m;
        long long k0 = dense ? c * nrow : colind[c], k1 = dense ? (c + 1) * nrow : colind[c + 1];
        for (k = k0; k < k1; ++k) {
            double a = val[k];
            double* y;
            if (a == 0.0) continue;
            y = out + (dense ? k - k0 : row[k]) * m;
            for (j = 0; j < m; ++j) y[j] += a * x[j];
        }
    }
}

static void eng_sens_work_size(casadi_int* sz_arg, casadi_int* sz_res, casadi_int* sz_iw,
                               casadi_int* sz_w) {
    casadi_int a, r, i, w;
    *sz_arg = *sz_res = *sz_iw = *sz_w = 0;
    /* ENG_MAXW: engine.c's, this file follows it in the same translation unit */
    ENG_MAXW(eng_jpredict)
    ENG_MAXW(eng_dcoef)
    ENG_MAXW(eng_jfinish)
#ifdef ENG_HAVE_DRES
    ENG_MAXW(eng_dres)
#endif
}

/* Bytes needed for the sensitivity workspace of an engine with n states, np params. */
long long eng_sens_size(long long n, long long np) {
    casadi_int sa, sr, si, sw;
    long long vals = sp_nnz(eng_jpredict_sparsity_out(0)) +
                     sp_nnz(eng_jpredict_sparsity_out(1)) +
                     sp_nnz(eng_jfinish_sparsity_out(0)) + sp_nnz(eng_jfinish_sparsity_out(1));
    eng_sens_work_size(&sa, &sr, &si, &sw);
    return (long long)sizeof(EngineSens) + 8 * (11 * n + np + 1 + 4 * n + vals + 32) +
           (long long)sizeof(casadi_int) * (n + 1) + (long long)sizeof(void*) * (sa + sr + 2) +
           (long long)sizeof(casadi_int) * (si + 1) + 8 * (sw + 1);
}

/* Lay out the workspace in mem (eng_sens_size bytes, 8-byte aligned) for engine e;
 * colind, row (the pattern of S) must outlive it. */
EngineSens* eng_sens_init(void* mem, Engine* e, const casadi_int* colind,
                          const casadi_int* row) {
    EngineSens* s = (EngineSens*)mem;
    char* cur = (char*)mem + sizeof(EngineSens);
    long long n = e->info.n, np = e->info.np, i;
    casadi_int sa, sr, si, sw;
    memset(s, 0, sizeof(EngineSens));
    eng_sens_work_size(&sa, &sr, &si, &sw);
    s->e = e;
    s->colind = colind;
    s->row = row;
#define ENG_TAKE(ptr, type, count)        \
    ptr = (type*)cur;                     \
    cur += 8 * ((sizeof(type) * (count) + 7) / 8);
    ENG_TAKE(s->pinv, casadi_int, n)
    ENG_TAKE(s->qp, double, n)
    ENG_TAKE(s->vp, double, n)
    ENG_TAKE(s->ap, double, n)
    ENG_TAKE(s->d, double, n)
    ENG_TAKE(s->dr, double, n)
    ENG_TAKE(s->err, double, n)
    ENG_TAKE(s->qb, double, n)
    ENG_TAKE(s->vb, double, n)
    ENG_TAKE(s->ab0, double, n)
    ENG_TAKE(s->aprev, double, n)
    ENG_TAKE(s->dpcol, double, np + 1)
    ENG_TAKE(s->xn, double, 4 * n)
    ENG_TAKE(s->jp, double, sp_nnz(eng_jpredict_sparsity_out(0)))
    ENG_TAKE(s->jph, double, sp_nnz(eng_jpredict_sparsity_out(1)))
    ENG_TAKE(s->jf, double, sp_nnz(eng_jfinish_sparsity_out(0)))
    ENG_TAKE(s->jfh, double, sp_nnz(eng_jfinish_sparsity_out(1)))
    ENG_TAKE(s->arg, const casadi_real*, sa + 1)
    ENG_TAKE(s->res, casadi_real*, sr + 1)
    ENG_TAKE(s->iw, casadi_int, si + 1)
    ENG_TAKE(s->w, casadi_real, sw + 1)
#undef ENG_TAKE
    for (i = 0; i < n; ++i) s->pinv[e->perm[i]] = i;
    return s;
}

/* Doubles of block workspace eng_sens_step needs for m directions. */
long long eng_sens_block_size(long long n, long long m) { return 11 * n * m; }

/* Banded LU solve (engine.c's band_solve) of m right-hand sides stored row-major. */
static void band_solve_block(const double* ab, const casadi_int* piv, long long n,
                             long long kl, long long ku, long long ldab, double* B,
                             long long m) {
    long long kv = kl + ku, j, r, i, c;
    for (j = 0; j < n; ++j) {
        long long km = kl < n - 1 - j ? kl : n - 1 - j;
        long long p = piv[j];
        const double* col = ab + kv + j * ldab;
        double* bj = B + j * m;
        if (p != j) {
            double* bp = B + p * m;
            for (c = 0; c < m; ++c) {
                double t = bj[c];
                bj[c] = bp[c];
                bp[c] = t;
            }
        }
        for (r = 1; r <= km; ++r) {
            double l = col[r];
            double* br = B + (j + r) * m;
            if (l != 0.0)
                for (c = 0; c < m; ++c) br[c] -= l * bj[c];
        }
    }
    for (j = n - 1; j >= 0; --j) {
        long long i0 = j - kv > 0 ? j - kv : 0;
        const double* colj = ab + kv - j + j * ldab; /* colj[i] = U(i, j) */
        double* bj = B + j * m;
        double inv = 1.0 / colj[j];
        for (c = 0; c < m; ++c) bj[c] *= inv;
        for (i = i0; i < j; ++i) {
            double u = colj[i];
            double* bi = B + i * m;
            if (u != 0.0)
                for (c = 0; c < m; ++c) bi[c] -= u * bj[c];
        }
    }
}

/* Propagate the m directions X (4n x m, row-major: X[i m + j] = d x_i / d dir_j)
 * through the step that flow_step just took from x (4n) at t with h (e->q1, v1, a1:
 * its converged iterate) into Xn (4n x m). Direction j moves the step size by dh[j]
 * (dh NULL: by none), the time by dt[j] (updated in place to dt[j] + dh[j], the
 * derivative of the next step's time; dt NULL: the force does not depend on time) and
 * the parameters by dp[np j ...] (dp NULL: not at all). work: eng_sens_block_size
 * doubles. Returns ENG_OK or an error code. */
int eng_sens_step(EngineSens* s, const double* x, double t, double h, const double* X,
                  double* Xn, long long m, const double* dh, double* dt, const double* dp,
                  double* work) {
    Engine* e = s->e;
    EngineInfo* I = &e->info;
    long long n = I->n, np = I->np, i, j, c, k;
    double coef[2], dcoef[2], t1 = t + h, c_a, c_v;
    double *P = work, *B = work + 3 * n * m, *D3 = work + 4 * n * m;
    int rc, any_c = 0, any_h = 0;
    /* coefficients and their derivatives in h */
    e->arg[0] = &h;
    e->res[0] = coef;
    e->res[1] = coef + 1;
    if (eng_coef(e->arg, e->res, e->iw, e->w, 0) != 0) return ENG_EVAL_FAILED;
    c_a = coef[0];
    c_v = coef[1];
    s->arg[0] = &h;
    s->res[0] = dcoef;
    s->res[1] = dcoef + 1;
    if (eng_dcoef(s->arg, s->res, s->iw, s->w, 0) != 0) return ENG_EVAL_FAILED;
    /* the fresh tangent at the converged iterate and its factorization */
    rc = evaluate_tangent(e, t1);
    if (rc != ENG_OK) return rc;
    rc = factorize(e, h, c_a, c_v);
    if (rc != ENG_OK) return rc;
    for (k = 0; k < I->nnz; ++k)
        if (e->cval[k] != 0.0) any_c = 1;
    if (dh)
        for (j = 0; j < m; ++j)
            if (dh[j] != 0.0) any_h = 1;
    /* the increment from the predictor, d = q1 - qp, and the Jacobians */
    e->arg[0] = x;
    e->arg[1] = &h;
    e->res[0] = s->qp;
    e->res[1] = s->vp;
    e->res[2] = s->ap;
    if (eng_predict(e->arg, e->res, e->iw, e->w, 0) != 0) return ENG_EVAL_FAILED;
    for (i = 0; i < n; ++i) s->d[i] = e->q1[i] - s->qp[i];
    s->arg[0] = x;
    s->arg[1] = &h;
    s->res[0] = s->jp;
    s->res[1] = s->jph;
    if (eng_jpredict(s->arg, s->res, s->iw, s->w, 0) != 0) return ENG_EVAL_FAILED;
    s->arg[0] = x;
    s->arg[1] = e->q1;
    s->arg[2] = e->v1;
    s->arg[3] = e->a1;
    s->arg[4] = &h;
    s->res[0] = s->jf;
    s->res[1] = s->jfh;
    if (eng_jfinish(s->arg, s->res, s->iw, s->w, 0) != 0) return ENG_EVAL_FAILED;
    /* P = (dqp; dvp; dap) = J_x X + j_h dh^T, plus the coefficients' change */
    memset(P, 0, sizeof(double) * 3 * n * m);
    sp_block_acc(eng_jpredict_sparsity_out(0), s->jp, X, X, 4 * n, P, m);
    if (any_h) {
        sp_block_acc(eng_jpredict_sparsity_out(1), s->jph, dh, dh, 1, P, m);
        for (i = 0; i < n; ++i) {
            double* pv = P + (n + i) * m;
            double* pa = P + (2 * n + i) * m;
            double gv = dcoef[1] * s->d[i], ga = dcoef[0] * s->d[i];
            for (j = 0; j < m; ++j) {
                pv[j] += gv * dh[j];
                pa[j] += ga * dh[j];
            }
        }
    }
    /* B = M dap + K dqp + C dvp on the pattern of S, rows in the engine's ordering */
    memset(B, 0, sizeof(double) * n * m);
    for (c = 0; c < n; ++c) {
        const double* pq = P + c * m;
        const double* pv = P + (n + c) * m;
        const double* pa = P + (2 * n + c) * m;
        for (k = s->colind[c]; k < s->colind[c + 1]; ++k) {
            double* b = B + s->pinv[s->row[k]] * m;
            double mk = e->mval[k], kk = e->kval[k], ck = e->cval[k];
            if (any_c)
                for (j = 0; j < m; ++j) b[j] += mk * pa[j] + kk * pq[j] + ck * pv[j];
            else
                for (j = 0; j < m; ++j) b[j] += mk * pa[j] + kk * pq[j];
        }
    }
    /* the force's own dependence on time and parameters (few directions) */
    for (j = 0; j < m; ++j) {
        double dt1 = dt ? dt[j] + (dh ? dh[j] : 0.0) : 0.0;
        int with_tp = dt1 != 0.0;
        if (dp)
            for (k = 0; k < np; ++k) {
                s->dpcol[k] = dp[np * j + k];
                if (s->dpcol[k] != 0.0) with_tp = 1;
            }
        if (dt) dt[j] = dt1;
        if (!with_tp) continue;
#ifdef ENG_HAVE_DRES
        if (!dp)
            for (k = 0; k < np; ++k) s->dpcol[k] = 0.0;
        s->arg[0] = e->q1;
        s->arg[1] = e->v1;
        s->arg[2] = &t1;
        s->arg[3] = e->p;
        s->arg[4] = &dt1;
        s->arg[5] = s->dpcol;
        s->res[0] = s->dr;
        if (eng_dres(s->arg, s->res, s->iw, s->w, 0) != 0) return ENG_EVAL_FAILED;
        for (i = 0; i < n; ++i) B[s->pinv[i] * m + j] += s->dr[i];
#else
        return ENG_EVAL_FAILED; /* built without the time/parameter derivative */
#endif
    }
    /* dd = -S^-1 B; (dq1; dv1; da1) */
    band_solve_block(e->ab, e->piv, n, I->kl, I->ku, I->ldab, B, m);
    for (i = 0; i < n; ++i) {
        long long o = e->perm[i];
        const double* b = B + i * m;
        const double *pq = P + o * m, *pv = P + (n + o) * m, *pa = P + (2 * n + o) * m;
        double *dq = D3 + o * m, *dv = D3 + (n + o) * m, *da = D3 + (2 * n + o) * m;
        for (j = 0; j < m; ++j) {
            dq[j] = pq[j] - b[j];
            dv[j] = pv[j] - c_v * b[j];
            da[j] = pa[j] - c_a * b[j];
        }
    }
    /* Xn = J_(x, q1, v1, a1) (X; D3) + j_h dh^T */
    memset(Xn, 0, sizeof(double) * 4 * n * m);
    sp_block_acc(eng_jfinish_sparsity_out(0), s->jf, X, D3, 4 * n, Xn, m);
    if (any_h) sp_block_acc(eng_jfinish_sparsity_out(1), s->jfh, dh, dh, 1, Xn, m);
    for (k = 0; k < 4 * n * m; ++k)
        if (!isfinite(Xn[k])) return ENG_NONFINITE;
    return ENG_OK;
}

/* Newton for one flow step from x (4n) at t, the engine's Newton made robust for
 * the large rotations of a shooting flow: the start is the engine's predictor moved to
 * the trial acceleration a_guess (n; NULL: the predictor itself, a1 = a), every
 * iteration uses a fresh tangent (modified Newton on a tangent from an earlier,
 * rotated state diverges for a stiff chain: its stiff axial directions turn with the
 * chain), and a backtracking line search on max|r| (Armijo, at most 6 halvings) keeps
 * a full step from compressing the nearly inextensible chain into states of an
 * indefinite tangent. The convergence test is engine.c's (NewtonOptions). On return
 * e->q1, v1, a1 hold the converged iterate. Returns ENG_OK or an error code. */
static int flow_newton(EngineSens* s, const double* x, double t, double h,
                       const double* a_guess) {
    Engine* e = s->e;
    EngineInfo* I = &e->info;
    long long n = I->n, i, k, halving;
    double c[2], t1 = t + h, c_a, c_v, inc = INFINITY, inc_prev = INFINITY, res, r_scale;
    const double eps = 2.220446049250313e-16;
    int inc_ok = 0, rc;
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
    /* force scale at the predictor, as engine.c: max(|f(predictor)|, |M a_n|) */
    if (eval_res(e, t1) != 0) return ENG_EVAL_FAILED;
    r_scale = 0.0;
    for (i = 0; i < n; ++i) {
        double f = fabs(e->ma[i] - e->r[i]), m = fabs(e->ma[i]);
        if (f > r_scale) r_scale = f;
        if (m > r_scale) r_scale = m;
    }
    I->last_scale = r_scale;
    if (a_guess) {
        for (i = 0; i < n; ++i) {
            double d0 = (a_guess[i] - e->a1[i]) / c_a;
            e->q1[i] += d0;
            e->v1[i] += c_v * d0;
            e->a1[i] = a_guess[i];
        }
        if (eval_res(e, t1) != 0) return ENG_EVAL_FAILED;
    }
    res = norm_inf(e->r, n);
    I->last_iterations = 0;
    for (k = 0; k <= I->max_iterations; ++k) {
        double q_norm = norm_inf(e->q1, n), inc_tol, theta, err_est, lam = 1.0, size;
        I->last_res = res;
        if (!isfinite(res)) return ENG_NONFINITE;
        inc_tol = I->increment_atol + I->increment_rtol * q_norm;
        if (inc_ok && (res <= I->residual_rtol * r_scale ||
                       res <= 1e3 * eps * I->s_max * q_norm || inc <= 10.0 * eps * q_norm ||
                       inc <= 1e-3 * inc_tol))
            return ENG_OK;
        if (k == I->max_iterations) break;
        rc = evaluate_tangent(e, t1);
        if (rc != ENG_OK) return rc;
        rc = factorize(e, h, c_a, c_v);
        if (rc != ENG_OK) return rc;
        solve_increment(e);
        I->newton_iterations++;
        I->last_iterations++;
        size = norm_inf(e->dq, n);
        if (!isfinite(size)) return ENG_NONFINITE;
        for (i = 0; i < n; ++i) {
            s->qb[i] = e->q1[i];
            s->vb[i] = e->v1[i];
            s->ab0[i] = e->a1[i];
        }
        for (halving = 0; halving <= 6; ++halving) {
            double rn;
            for (i = 0; i < n; ++i) {
                double d = lam * e->dq[i];
                e->q1[i] = s->qb[i] + d;
                e->v1[i] = s->vb[i] + c_v * d;
                e->a1[i] = s->ab0[i] + c_a * d;
            }
            if (eval_res(e, t1) != 0) return ENG_EVAL_FAILED;
            rn = norm_inf(e->r, n);
            /* near convergence the residual sits at its round-off floor: take the
             * step once it is small in position units */
            if (rn <= (1.0 - 1e-4 * lam) * res || size <= 1e-8 * (1.0 + q_norm) ||
                halving == 6) {
                res = rn;
                break;
            }
            lam *= 0.5;
        }
        inc_prev = inc;
        inc = lam * size;
        I->last_inc = inc;
        theta = (isfinite(inc_prev) && inc_prev > 0.0) ? inc / inc_prev : 0.0;
        err_est = (theta > 0.0 && theta < 1.0) ? inc * theta / (1.0 - theta) : inc;
        inc_ok = lam == 1.0 && err_est <= inc_tol;
    }
    return ENG_NEWTON_FAILED;
}

/* One flow step from x (4n) at t into s->xn: flow_newton from the extrapolated
 * acceleration 2 a_n - a_(n-1) when a_prev is given (a rotating state's acceleration
 * turns by omega h per step: a1 = a_n leaves an O(omega h) error that the stiff axial
 * terms amplify), retried from the predictor itself if that fails; then eng_finish. */
static int flow_step(EngineSens* s, const double* x, double t, double h,
                     const double* a_prev) {
    Engine* e = s->e;
    long long n = e->info.n, i;
    int rc = ENG_NEWTON_FAILED;
    if (a_prev) {
        double* guess = s->d; /* free until eng_sens_step */
        for (i = 0; i < n; ++i) guess[i] = 2.0 * x[2 * n + i] - a_prev[i];
        rc = flow_newton(s, x, t, h, guess);
    }
    if (rc != ENG_OK) rc = flow_newton(s, x, t, h, 0);
    if (rc != ENG_OK) {
        e->info.failed_steps++;
        return rc;
    }
    e->arg[0] = x;
    e->arg[1] = e->q1;
    e->arg[2] = e->v1;
    e->arg[3] = e->a1;
    e->arg[4] = &h;
    e->res[0] = s->xn;
    e->res[1] = s->err;
    if (eng_finish(e->arg, e->res, e->iw, e->w, 0) != 0) return ENG_EVAL_FAILED;
    e->info.steps++;
    return ENG_OK;
}

/* n_steps fixed steps of size h from (x, t) (flow_step), propagating X (4n x m,
 * row-major; see eng_sens_step) after each when m > 0; x and X are overwritten with
 * the last accepted state and its derivatives. work: eng_sens_block_size doubles.
 * Returns the number of steps taken; *status gets ENG_OK or the failure code. */
long long eng_sens_run(EngineSens* s, double* x, double t, double h, long long n_steps,
                       double* X, long long m, const double* dh, double* dt,
                       const double* dp, double* work, int* status) {
    Engine* e = s->e;
    long long k, i, n = e->info.n, n4 = 4 * n;
    double* Xcur = X;
    double* Xalt = work + 7 * n * m; /* 4n x m */
    *status = ENG_OK;
    for (k = 0; k < n_steps; ++k) {
        double tk = t + (double)k * h;
        double* tmp;
        int rc = flow_step(s, x, tk, h, k > 0 ? s->aprev : 0);
        if (rc == ENG_OK && m > 0)
            rc = eng_sens_step(s, x, tk, h, Xcur, Xalt, m, dh, dt, dp, work);
        if (rc != ENG_OK) {
            *status = rc;
            if (Xcur != X) memcpy(X, Xcur, sizeof(double) * n4 * m);
            return k;
        }
        for (i = 0; i < n; ++i) s->aprev[i] = x[2 * n + i];
        for (i = 0; i < n4; ++i) x[i] = s->xn[i];
        tmp = Xcur;
        Xcur = Xalt;
        Xalt = tmp;
    }
    if (Xcur != X) memcpy(X, Xcur, sizeof(double) * n4 * m);
    return n_steps;
}
