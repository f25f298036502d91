"""Symbolic, code-generable generalized-alpha step functions (docs/CONTRACTS.md).

This module owns the CasADi version of one generalized-alpha step (the same scheme as
``generalized_alpha.py``, Arnold-Bruls form) built from a symbolic force
'f'(q, v, t, p, u), packaged as the three Functions of the step-function contract::

    init  : [u (nu), p (np), t (1)]               -> [x0 (nx)]
    step  : [x (nx), u (nu), p (np), t (1), h (1)]
            -> [x_next (nx), y (ny), res_norm (1), res_floor (1)]
    output: [x (nx), u (nu), p (np), t (1)]        -> [y (ny)]
    reinit: [x (nx), u (nu), p (np), t (1)]        -> [x (nx)]

(``reinit``, optional in the contract, makes x consistent after u or p changed: the
accelerations a = abar = M^-1 f(q, v, t, p, u) at unchanged q, v, a restart of the alpha
recursion) with x = [q, v, a, abar] (nx = 4 n). The Newton iteration inside ``step``
runs a fixed number of iterations, either unrolled full Newton with ``casadi.solve(J, r,
'qr')`` or CasADi's ``rootfinder`` plugin 'fast_newton'; both generate plain C. Neither
reports failure, so ``res_norm`` = ||M a_{n+1} - f||_inf at the returned iterate [N] is
an output the caller must check. ``res_floor`` [N] is the round-off floor of that norm,
1e3 eps max|S| ||q_{n+1}||_inf with S = c_a J the iteration matrix in q-units (J = dr/da
the Newton matrix of the last iteration, c_a = da/dq = (1 - alpha_m) / (beta h^2 (1 -
alpha_f))), the same estimate the Python integrator accepts a residual at
(``GeneralizedAlpha._newton``): on stiff, light structures (a steel strip, EA / l ~ 1e6
N/m, loads ~ mN) no iteration gets the residual below it. The floor is reported only
when the last Newton increment, in q-units, is within ``NewtonOptions``' default
increment tolerance (1e-12 + 1e-10 ||q||_inf), the Python integrator's other condition;
otherwise res_floor = 0. A step is converged when res_norm <= max(tolerance,
res_floor). Inputs u (drive signals) enter only through the user's
force function (u -> prescribed motion -> coupling forces), so this module stays
generic.

It does not own C compilation, FMI wrapping or metadata tables (``fmu``), nor the
Python integrator.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ancf_core.solvers.integrators.alpha_scheme import AlphaScheme
from ancf_core.solvers.integrators.generalized_alpha import GeneralizedAlpha
from ancf_core.solvers.newton import NewtonOptions

__all__ = ["StepFunctions", "build_multistep_function", "build_step_functions"]


@dataclass(frozen=True)
class StepFunctions:
    """The generated step Functions and their dimensions.

    Attributes
    ----------
    init, step, output, reinit : casadi.Function -- see the module docstring
    n_dof, n_u, n_p, n_y : int -- sizes of q, u, p, y
    rho_inf : float -- generalized-alpha spectral radius [1]
    solver : {'newton', 'fast_newton'} -- Newton variant inside ``step``
    newton_iterations : int -- fixed iteration count inside ``step``
    """

    init: ca.Function
    step: ca.Function
    output: ca.Function
    reinit: ca.Function
    n_dof: int
    n_u: int
    n_p: int
    n_y: int
    rho_inf: float
    solver: str
    newton_iterations: int

    @property
    def n_x(self) -> int:
        return 4 * self.n_dof

    def split_state(self, x: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """Return {'q', 'v', 'a', 'abar'} views of a numeric state x (4 n,)."""
        x = np.asarray(x, dtype=float).ravel()
        if x.size != self.n_x:
            raise ValueError(f"x has size {x.size}, expected n_x = {self.n_x}")
        n = self.n_dof
        return {
            k: x[i * n : (i + 1) * n] for i, k in enumerate(("q", "v", "a", "abar"))
        }


def _with_inputs(force_fn: ca.Function, n_u: int) -> ca.Function:
    """Return force_fn as 'f'(q, v, t, p, u); a 4-input force gets an empty u."""
    if force_fn.n_in() == 5:
        if force_fn.size1_in(4) * force_fn.size2_in(4) != n_u:
            raise ValueError(
                f"n_u={n_u} does not match force_fn input 4 of size "
                f"{force_fn.size_in(4)}"
            )
        return force_fn
    if force_fn.n_in() == 4:
        if n_u != 0:
            raise ValueError(
                f"n_u={n_u}: a 4-input force_fn (q, v, t, p) takes no inputs u"
            )
        q = ca.MX.sym("q", force_fn.sparsity_in(0))
        v = ca.MX.sym("v", force_fn.sparsity_in(1))
        t = ca.MX.sym("t")
        p = ca.MX.sym("p", force_fn.sparsity_in(3))
        u = ca.MX.sym("u", 0)
        return ca.Function(
            "f",
            [q, v, t, p, u],
            [force_fn(q, v, t, p)],
            ["q", "v", "t", "p", "u"],
            ["f"],
        )
    raise ValueError(
        f"force_fn has {force_fn.n_in()} inputs; "
        "expected (q, v, t, p) or (q, v, t, p, u)"
    )


def _tangent_with_inputs(tangent_fn: ca.Function, n_u: int, n: int) -> ca.Function:
    """Return tangent_fn as 'tangent'(q, v, t, p, u) -> (K, C), validating shapes."""
    if tangent_fn.n_out() != 2:
        raise ValueError(
            f"tangent_fn has {tangent_fn.n_out()} outputs; expected (K, C)"
        )
    for i in range(2):
        if tangent_fn.size_out(i) != (n, n):
            raise ValueError(
                f"tangent_fn output {i} has shape {tangent_fn.size_out(i)}, "
                f"expected ({n}, {n})"
            )
    if tangent_fn.n_in() == 5:
        return tangent_fn
    if tangent_fn.n_in() == 4 and n_u == 0:
        q = ca.MX.sym("q", n)
        v = ca.MX.sym("v", n)
        t = ca.MX.sym("t")
        p = ca.MX.sym("p", tangent_fn.sparsity_in(3))
        u = ca.MX.sym("u", 0)
        return ca.Function("tangent", [q, v, t, p, u], list(tangent_fn(q, v, t, p)))
    raise ValueError(
        f"tangent_fn has {tangent_fn.n_in()} inputs; expected (q, v, t, p, u), or "
        "(q, v, t, p) when n_u == 0"
    )


def build_step_functions(
    force_fn: ca.Function,
    M: sp.spmatrix | NDArray[np.float64],
    n_u: int,
    *,
    q0: NDArray[np.float64] | None = None,
    v0: NDArray[np.float64] | None = None,
    initial_state_fn: ca.Function | None = None,
    output_fn: ca.Function | None = None,
    rho_inf: float = 1.0,
    newton_iterations: int = 6,
    solver: Literal["newton", "fast_newton"] = "newton",
    tangent_fn: ca.Function | None = None,
    jacobian_updates: int | None = None,
) -> StepFunctions:
    """Build the generalized-alpha step Functions of the step-function contract.

    Parameters
    ----------
    force_fn : casadi.Function -- 'f'(q (n), v (n), t (1), p (n_p), u (n_u)) -> f (n);
        a system's 4-input ``force_function`` is accepted when n_u == 0
    M : (n, n) sparse or ndarray -- constant mass matrix
    n_u : int -- number of drive inputs u
    q0, v0 : (n,) ndarray | None -- constant initial state (when no initial_state_fn)
    initial_state_fn : casadi.Function | None -- [u, p, t] -> [q0, v0]
    output_fn : casadi.Function | None -- [q, v, a, t, p, u] -> [y]; None: y = q
    rho_inf : float -- spectral radius at infinity in [0, 1] [1]
    newton_iterations : int -- fixed Newton iterations per step (>= 1); the predictor is
        a_{n+1} = a_n, so a linear system needs 1 and a mildly nonlinear one 3-6
    solver : {'newton', 'fast_newton'} -- unrolled full Newton with
        ``casadi.solve(J, r, 'qr')``, or ``casadi.rootfinder(..., 'fast_newton', ...)``
    tangent_fn : casadi.Function | None -- 'tangent'(q, v, t, p, u) -> (K, C) with
        K = -df/dq, C = -df/dv (n, n); the step then forms the iteration matrix
        J = M + s (h^2 beta K + h gamma C), s = (1 - alpha_f) / (1 - alpha_m), instead
        of differentiating force_fn's graph. Worth it when that graph is costly to
        differentiate (measured: 51 ms for the helicoseir model's force graph in
        CasADi's VM, 2.4 ms for its element tangents). A 4-input (q, v, t, p) Function
        is accepted when n_u == 0
    jacobian_updates : int | None -- solver='newton' only: the iteration matrix is
        evaluated at the first ``jacobian_updates`` iterations and reused by the rest
        (modified Newton: fewer tangent evaluations, linear convergence); None: at
        every iteration (full Newton)

    Returns
    -------
    StepFunctions

    Raises
    ------
    ValueError
        On inconsistent sizes or invalid options.

    Examples
    --------
    >>> import casadi as ca
    >>> q, v, t, p = ca.SX.sym("q"), ca.SX.sym("v"), ca.SX.sym("t"), ca.SX.sym("p", 0)
    >>> f = ca.Function("f", [q, v, t, p], [-q])
    >>> fns = build_step_functions(f, [[1.0]], 0, q0=[1.0], v0=[0.0])
    >>> x0 = fns.init([], [], 0.0)
    >>> x1, y, res, floor = fns.step(x0, [], [], 0.0, 0.1)
    >>> float(res) <= max(1e-12, float(floor))
    True
    """
    method = GeneralizedAlpha(rho_inf=rho_inf)  # validates rho_inf
    _check_options(n_u, newton_iterations, solver, jacobian_updates)
    f5 = _with_inputs(force_fn, int(n_u))
    n = int(f5.size1_in(0))
    sym = _StepSymbols.make(n, int(n_u), int(f5.size1_in(3) * f5.size2_in(3)))
    M_dm = _mass_matrix_dm(M, n)
    newton = _NewtonSetup(
        iterations=int(newton_iterations),
        solver=solver,
        jacobian_updates=jacobian_updates,
        tangent_fn=tangent_fn,
    )
    init_fn = _init_function(sym, f5, M_dm, q0, v0, initial_state_fn)
    reinit_fn = _reinit_function(sym, f5, M_dm)
    output_fn = _output_symbols_fn(sym, output_fn)
    out_fn = ca.Function(
        "output",
        [sym.x, sym.u, sym.p, sym.t],
        [output_fn(sym.q, sym.v, sym.a, sym.t, sym.p, sym.u)],
        ["x", "u", "p", "t"],
        ["y"],
    )
    step_fn = _step_function(sym, f5, M_dm, method.scheme, newton, output_fn)
    return StepFunctions(
        init=init_fn,
        step=step_fn,
        output=out_fn,
        reinit=reinit_fn,
        n_dof=n,
        n_u=int(n_u),
        n_p=sym.n_p,
        n_y=int(output_fn.size1_out(0) * output_fn.size2_out(0)),
        rho_inf=float(rho_inf),
        solver=solver,
        newton_iterations=int(newton_iterations),
    )


def _check_options(
    n_u: int, newton_iterations: int, solver: str, jacobian_updates: int | None
) -> None:
    """Refuse a bad n_u, iteration count, solver or jacobian_updates (ValueError)."""
    if not isinstance(n_u, (int, np.integer)) or n_u < 0:
        raise ValueError(f"n_u={n_u!r} must be an int >= 0")
    if not isinstance(newton_iterations, (int, np.integer)) or newton_iterations < 1:
        raise ValueError(f"newton_iterations={newton_iterations!r} must be an int >= 1")
    if solver not in ("newton", "fast_newton"):
        raise ValueError(f"solver={solver!r} must be 'newton' or 'fast_newton'")
    if jacobian_updates is not None and (
        not isinstance(jacobian_updates, (int, np.integer))
        or isinstance(jacobian_updates, bool)
        or jacobian_updates < 1
        or solver != "newton"
    ):
        raise ValueError(
            f"jacobian_updates={jacobian_updates!r} must be None or an int >= 1 "
            f"(solver='newton' only, got solver={solver!r})"
        )


@dataclass(frozen=True)
class _StepSymbols:
    """The step Functions' symbolic inputs and the parts of x = [q, v, a, abar]."""

    n: int
    n_u: int
    n_p: int
    u: ca.MX
    p: ca.MX
    t: ca.MX
    h: ca.MX
    x: ca.MX
    q: ca.MX
    v: ca.MX
    a: ca.MX
    abar: ca.MX

    @classmethod
    def make(cls, n: int, n_u: int, n_p: int) -> _StepSymbols:
        u = ca.MX.sym("u", n_u)
        p = ca.MX.sym("p", n_p)
        t = ca.MX.sym("t")
        h = ca.MX.sym("h")
        x = ca.MX.sym("x", 4 * n)
        q, v, a, abar = ca.vertsplit(x, [0, n, 2 * n, 3 * n, 4 * n])
        return cls(n, n_u, n_p, u, p, t, h, x, q, v, a, abar)


@dataclass(frozen=True)
class _NewtonSetup:
    """The Newton iteration inside ``step`` (validated by ``_check_options``)."""

    iterations: int
    solver: str
    jacobian_updates: int | None
    tangent_fn: ca.Function | None


def _mass_matrix_dm(M: sp.spmatrix | NDArray[np.float64], n: int) -> ca.DM:
    """Return M as a CasADi DM, refusing a shape other than (n, n)."""
    if sp.issparse(M):
        M_csc = sp.csc_matrix(M, dtype=float, copy=True)
        M_csc.sum_duplicates()  # canonical CSC: CasADi aborts on unsorted indices
        M_csc.sort_indices()
        M_dm = ca.DM(M_csc)
    else:
        M_dm = ca.DM(np.asarray(M, dtype=float))
    if M_dm.shape != (n, n):
        raise ValueError(f"M has shape {M_dm.shape}, expected ({n}, {n}) from force_fn")
    return M_dm


def _init_function(
    sym: _StepSymbols,
    f5: ca.Function,
    M_dm: ca.DM,
    q0: NDArray[np.float64] | None,
    v0: NDArray[np.float64] | None,
    initial_state_fn: ca.Function | None,
) -> ca.Function:
    """Return 'init': [u, p, t] -> [x0], a0 = abar0 = M^-1 f(q0, v0, t, p, u)."""
    n, u, p, t = sym.n, sym.u, sym.p, sym.t
    if initial_state_fn is not None:
        q_init, v_init = initial_state_fn(u, p, t)
    else:
        if q0 is None or v0 is None:
            raise ValueError("give q0 and v0, or initial_state_fn")
        q0 = np.asarray(q0, dtype=float).ravel()
        v0 = np.asarray(v0, dtype=float).ravel()
        if q0.shape != (n,) or v0.shape != (n,):
            raise ValueError(f"q0, v0 shapes {q0.shape}, {v0.shape} must be ({n},)")
        q_init, v_init = ca.MX(ca.DM(q0)), ca.MX(ca.DM(v0))
    a_init = ca.solve(M_dm, f5(q_init, v_init, t, p, u), "qr")
    return ca.Function(
        "init",
        [u, p, t],
        [ca.vertcat(q_init, v_init, a_init, a_init)],
        ["u", "p", "t"],
        ["x0"],
    )


def _reinit_function(sym: _StepSymbols, f5: ca.Function, M_dm: ca.DM) -> ca.Function:
    """Return 'reinit': [x, u, p, t] -> [x], a = abar = M^-1 f at unchanged q, v."""
    q, v, u, p, t = sym.q, sym.v, sym.u, sym.p, sym.t
    a_re = ca.solve(M_dm, f5(q, v, t, p, u), "qr")
    return ca.Function(
        "reinit",
        [sym.x, u, p, t],
        [ca.vertcat(q, v, a_re, a_re)],
        ["x", "u", "p", "t"],
        ["x_reinit"],
    )


def _output_symbols_fn(sym: _StepSymbols, output_fn: ca.Function | None) -> ca.Function:
    """Return the user's [q, v, a, t, p, u] -> [y] (y = q when None), checked."""
    if output_fn is None:
        n = sym.n
        qs, vs, as_ = ca.MX.sym("q", n), ca.MX.sym("v", n), ca.MX.sym("a", n)
        ts, ps, us = ca.MX.sym("t"), ca.MX.sym("p", sym.n_p), ca.MX.sym("u", sym.n_u)
        output_fn = ca.Function("y", [qs, vs, as_, ts, ps, us], [qs])
    if output_fn.n_in() != 6:
        raise ValueError(
            f"output_fn has {output_fn.n_in()} inputs; expected (q, v, a, t, p, u)"
        )
    return output_fn


def _step_function(
    sym: _StepSymbols,
    f5: ca.Function,
    M_dm: ca.DM,
    scheme: AlphaScheme,
    newton: _NewtonSetup,
    output_fn: ca.Function,
) -> ca.Function:
    """Return 'step': [x, u, p, t, h] -> [x_next, y, res_norm, res_floor].

    One step, [AB07] eqs. (8)-(10), equation of motion at t + h: the one scheme
    (``alpha_scheme.AlphaScheme``), here on symbols.
    """
    x, u, p, t, h = sym.x, sym.u, sym.p, sym.t, sym.h
    a1 = ca.MX.sym("a1", sym.n)
    q1, v1, abar1 = scheme.predict(sym.q, sym.v, sym.a, sym.abar, h, a1)
    update = ca.Function("ga_update", [a1, x, h], [q1, v1, abar1])
    r = ca.mtimes(M_dm, a1) - f5(q1, v1, t + h, p, u)
    residual = ca.Function("ga_residual", [a1, x, u, p, t, h], [r])
    if newton.tangent_fn is None:
        J = ca.jacobian(r, a1)
    else:
        tangent = _tangent_with_inputs(newton.tangent_fn, sym.n_u, sym.n)
        K, C = tangent(q1, v1, t + h, p, u)
        # on da1: dq1 = da1 / c_a, dv1 = c_v / c_a da1
        c_a, c_v = scheme.iteration_coefficients(h)
        J = M_dm + K / c_a + (c_v / c_a) * C
    res_jac = ca.Function("ga_residual_jac", [a1, x, u, p, t, h], [r, J])
    ak, Jk, dak = _newton_iterate(sym, residual, res_jac, newton)
    res_norm = ca.norm_inf(residual(ak, x, u, p, t, h))
    q_next, v_next, abar_next = update(ak, x, h)
    res_floor = _residual_floor(scheme, h, Jk, dak, q_next)
    x_next = ca.vertcat(q_next, v_next, ak, abar_next)
    y_next = output_fn(q_next, v_next, ak, t + h, p, u)
    return ca.Function(
        "step",
        [x, u, p, t, h],
        [x_next, y_next, res_norm, res_floor],
        ["x", "u", "p", "t", "h"],
        ["x_next", "y", "res_norm", "res_floor"],
    )


def _newton_iterate(
    sym: _StepSymbols,
    residual: ca.Function,
    res_jac: ca.Function,
    newton: _NewtonSetup,
) -> tuple[ca.MX, ca.MX, ca.MX]:
    """Return (a_{n+1}, the last Newton matrix J, the increment Newton would take).

    A fixed number of iterations from the predictor a_{n+1} = a_n, as in the Python
    integrator: unrolled (modified) Newton or CasADi's 'fast_newton' rootfinder.
    """
    args = (sym.x, sym.u, sym.p, sym.t, sym.h)
    if newton.solver == "newton":
        ak = sym.a
        for k in range(newton.iterations):
            if newton.jacobian_updates is None or k < newton.jacobian_updates:
                rk, Jk = res_jac(ak, *args)
            else:  # modified Newton: the last evaluated matrix
                rk = residual(ak, *args)
            dak = ca.solve(Jk, rk, "qr")
            ak = ak - dak
        return ak, Jk, dak
    root = ca.rootfinder(
        "ga_newton",
        "fast_newton",
        residual,
        # abstol 0: always run max_iter iterations (a fixed, failure-free count)
        {
            "max_iter": newton.iterations,
            "abstol": 0.0,
            "abstolStep": 0.0,
            "error_on_fail": False,
        },
    )
    ak = root(sym.a, *args)
    rk, Jk = res_jac(ak, *args)  # only for the floor estimate
    dak = ca.solve(Jk, rk, "qr")  # the increment Newton would take next
    return ak, Jk, dak


def _residual_floor(
    scheme: AlphaScheme, h: ca.MX, Jk: ca.MX, dak: ca.MX, q_next: ca.MX
) -> ca.MX:
    """Return the round-off floor of res_norm (module docstring) [N].

    max|J| over the stored entries. As in the Python integrator it counts only once
    the last increment (in q units, dq = da / c_a) is within the Newton increment
    tolerance; otherwise it is 0.
    """
    c_a, _ = scheme.iteration_coefficients(h)
    q_norm = ca.norm_inf(q_next)
    floor = 1e3 * np.finfo(float).eps * c_a * ca.mmax(ca.fabs(Jk)) * q_norm
    newton_defaults = NewtonOptions()
    inc_tol = newton_defaults.increment_atol + newton_defaults.increment_rtol * q_norm
    return ca.if_else(ca.norm_inf(dak) / c_a <= inc_tol, floor, 0.0)


def build_multistep_function(fns: StepFunctions, n_steps: int) -> ca.Function:
    """Return 'multistep': [x, u, p, t, h] -> [x_N, Y, res_max, res_above_floor].

    ``n_steps`` equal steps of size h from t with constant u (``Function.mapaccum``), so
    a caller crosses the Python/C boundary once per N steps; x_N (nx) is the final
    state, Y (ny, N) holds y after each step, res_max (1) the largest Newton residual
    norm among them and res_above_floor (1) the largest of those residual norms that
    exceed their step's round-off floor (0 if none does): every step is converged in the
    sense of the module docstring iff res_above_floor <= tolerance.

    Raises
    ------
    ValueError
        If n_steps < 1.
    """
    if not isinstance(n_steps, (int, np.integer)) or n_steps < 1:
        raise ValueError(f"n_steps={n_steps!r} must be an int >= 1")
    nx = fns.n_x
    xt = ca.MX.sym("xt", nx + 1)
    u = ca.MX.sym("u", fns.n_u)
    p = ca.MX.sym("p", fns.n_p)
    h = ca.MX.sym("h")
    x_next, y, res, floor = fns.step(xt[:nx], u, p, xt[nx], h)
    above = ca.if_else(res > floor, res, 0.0)
    one = ca.Function(
        "one_step",
        [xt, u, p, h],
        [ca.vertcat(x_next, xt[nx] + h), y, ca.vertcat(res, above)],
    )
    acc = one.mapaccum("steps", int(n_steps))
    x = ca.MX.sym("x", nx)
    t = ca.MX.sym("t")
    XT, Y, R = acc(
        ca.vertcat(x, t),
        ca.repmat(u, 1, n_steps),
        ca.repmat(p, 1, n_steps),
        ca.repmat(h, 1, n_steps),
    )
    return ca.Function(
        "multistep",
        [x, u, p, t, h],
        [XT[:nx, -1], Y, ca.mmax(R[0, :]), ca.mmax(R[1, :])],
        ["x", "u", "p", "t", "h"],
        ["x_N", "Y", "res_max", "res_above_floor"],
    )
