"""Flow maps on the compiled engine: N generalized-alpha steps and their sensitivities.

This module owns ``EngineFlow``: the map x_0 -> x_N of N fixed steps of the one scheme
of ``alpha_scheme.py`` over a duration T(param), computed in C with the compiled
engine's generated Functions (``eng_predict``, ``eng_res``, ``eng_mat``,
``eng_finish``), its tangent and its banded LU, and the exact derivatives of that
discrete map with respect to the whole state x_0 = (q, v, a, abar) (4 n) and a scalar
parameter that sets T and may enter the force through the model's parameter vector
p(param). ``sensitivity.c`` (appended to the engine's library) solves each step by a
Newton of its own (a fresh tangent per iteration, an extrapolated start and a line
search: the engine's modified Newton, ``eng_step``, diverges on the large rotations of
a stiff chain over a revolution) with engine.c's convergence test, then propagates the
derivatives through the banded factorization of a tangent at the converged iterate;
the derivatives of the predictor, the update and of the force in t and p are CasADi
Jacobians of the engine's own generated Functions (:func:`build_flow_functions`).

It does not know shooting or periodic orbits (``helicoseir_study.shooting`` turns a
flow map into a fixed-point problem) and does not own the engine (``runtime.py``).

References
----------
.. [AB07] M. Arnold, O. Bruls, Multibody Syst. Dyn. 18 (2007) 185-202 (the scheme).
.. [S10] R. Seydel, Practical Bifurcation and Stability Analysis (2010), sec. 7.3
   (monodromy matrix of a discrete flow map).
"""

from __future__ import annotations

import ctypes
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import NamedTuple

import casadi as ca
import numpy as np
import scipy.sparse.linalg as spla
from numpy.typing import NDArray

from ancf_core.solvers.engine.build import (
    EngineFunctions,
    band_layout,
    build_engine_functions,
    compile_engine,
    engine_source,
)
from ancf_core.solvers.engine.runtime import ENGINE_STATUS, Engine
from ancf_core.solvers.errors import NewtonDidNotConverge
from ancf_core.solvers.integrators.alpha_scheme import AlphaScheme
from ancf_core.solvers.newton import NewtonOptions

__all__ = ["EngineFlow", "EngineFlowResult", "FLOW_NEWTON", "build_flow_functions"]

FloatArray = NDArray[np.float64]

#: Newton options of a flow step (sensitivity.c's flow_newton: a fresh tangent at
#: every iteration, so ``modified`` and ``contraction_limit`` play no part): increments
#: to 1e-13 of |q| and the residual to 1e-12 of the force scale, so that the map and
#: its derivatives are smooth to ~1e-12 (a shooting Newton on the map converges to
#: 1e-10; central differences with a 1e-6 step agree with the derivatives to 1e-8 on
#: tests/ancf_core/test_engine_flow.py's systems).
FLOW_NEWTON = NewtonOptions(
    max_iterations=30, increment_rtol=1e-13, increment_atol=1e-16, residual_rtol=1e-12
)

Period = float | Callable[[float], tuple[float, float]]
ParameterMap = Callable[[float], tuple[FloatArray, FloatArray]]


def _check_options(
    scheme: AlphaScheme,
    n_steps: int,
    period: Period,
    parameters: ParameterMap | None,
    t0: float,
    acceleration_scale: float,
    newton: NewtonOptions,
    element_tangent: str,
) -> float:
    """Refuse a bad ``EngineFlow`` argument, naming it; return acceleration_scale."""
    owner = "EngineFlow"
    if not isinstance(scheme, AlphaScheme):
        raise TypeError(f"{owner}: scheme must be an AlphaScheme, got {scheme!r}")
    if isinstance(n_steps, bool) or not isinstance(n_steps, int) or n_steps < 1:
        raise ValueError(f"{owner}: n_steps must be an integer >= 1, got {n_steps!r}")
    if not callable(period):
        _check_positive(owner, "period", period)
    if parameters is not None and not callable(parameters):
        raise TypeError(
            f"{owner}: parameters must be callable or None, got {parameters!r}"
        )
    if not (isinstance(t0, int | float) and math.isfinite(t0)):
        raise ValueError(f"{owner}: t0 must be a finite number, got {t0!r}")
    scale = _check_positive(owner, "acceleration_scale", acceleration_scale)
    if not isinstance(newton, NewtonOptions):
        raise TypeError(f"{owner}: newton must be a NewtonOptions, got {newton!r}")
    if element_tangent not in ("auto", "kernel", "forward"):
        raise ValueError(
            f"{owner}: element_tangent={element_tangent!r}; allowed: "
            "'auto', 'kernel', 'forward'"
        )
    return scale


def _declare_sensitivity_api(lib: ctypes.CDLL) -> None:
    """Declare the ctypes signatures of the engine's eng_sens_* functions."""
    vp, ll, d = ctypes.c_void_p, ctypes.c_longlong, ctypes.c_double
    lib.eng_sens_size.restype = ll
    lib.eng_sens_size.argtypes = [ll, ll]
    lib.eng_sens_init.restype = vp
    lib.eng_sens_init.argtypes = [vp, vp, vp, vp]
    lib.eng_sens_run.restype = ll
    lib.eng_sens_run.argtypes = [
        vp,
        vp,
        d,
        d,
        ll,
        vp,
        ll,
        vp,
        vp,
        vp,
        vp,
        ctypes.POINTER(ctypes.c_int),
    ]
    lib.eng_sens_block_size.restype = ll
    lib.eng_sens_block_size.argtypes = [ll, ll]


class EngineFlowResult(NamedTuple):
    """Flow map value and derivatives at (x0, param).

    state : (4 n,) ndarray -- x_N
    monodromy : (4 n, 4 n) ndarray -- dx_N / dx_0
    dparam : (4 n,) ndarray -- dx_N / dparam, through T(param) and p(param)
    """

    state: FloatArray
    monodromy: FloatArray
    dparam: FloatArray


def build_flow_functions(fns: EngineFunctions, with_dres: bool) -> list[ca.Function]:
    """Return the derivative Functions that sensitivity.c needs (see its header).

    Sparse Jacobians of the engine's own ``eng_predict`` and ``eng_finish`` (in the
    state and the step size), the derivatives of ``eng_coef`` and, when
    ``with_dres``, the forward derivative of ``eng_res`` in (t1, p).
    """
    n, n_p = fns.n, fns.n_p
    x, h = ca.MX.sym("x", 4 * n), ca.MX.sym("h")
    pred = ca.vertcat(*fns.predict.call([x, h]))
    out = [
        ca.Function(
            "eng_jpredict",
            [x, h],
            [ca.jacobian(pred, x), ca.jacobian(pred, h)],
            ["x", "h"],
            ["J_x", "J_h"],
        )
    ]
    hs = ca.SX.sym("h")
    c_a, c_v = fns.coef.call([hs])
    out.append(
        ca.Function(
            "eng_dcoef",
            [hs],
            [ca.jacobian(c_a, hs), ca.jacobian(c_v, hs)],
            ["h"],
            ["dc_a", "dc_v"],
        )
    )
    q1, v1, a1 = (ca.MX.sym(s, n) for s in ("q1", "v1", "a1"))
    x_next = fns.finish.call([x, q1, v1, a1, h])[0]
    out.append(
        ca.Function(
            "eng_jfinish",
            [x, q1, v1, a1, h],
            [ca.jacobian(x_next, ca.vertcat(x, q1, v1, a1)), ca.jacobian(x_next, h)],
            ["x", "q1", "v1", "a1", "h"],
            ["J", "J_h"],
        )
    )
    if with_dres:
        t1, dt1 = ca.MX.sym("t1"), ca.MX.sym("dt1")
        p, dp = ca.MX.sym("p", n_p), ca.MX.sym("dp", n_p)
        # the residual is M a1 - f: its derivative in (t1, p) is -df
        f = fns.res.call([q1, v1, t1, p])[0]
        dr = -ca.jtimes(f, ca.vertcat(t1, p), ca.vertcat(dt1, dp))
        out.append(
            ca.Function(
                "eng_dres",
                [q1, v1, t1, p, dt1, dp],
                [dr],
                ["q1", "v1", "t1", "p", "dt1", "dp"],
                ["dr"],
            )
        )
    return out


def _depends_on_time(fns: EngineFunctions) -> bool:
    n = fns.n
    q1, v1 = (ca.MX.sym(s, n) for s in ("q1", "v1"))
    t1, p = ca.MX.sym("t1"), ca.MX.sym("p", fns.n_p)
    return bool(ca.depends_on(fns.res.call([q1, v1, t1, p])[0], t1))


@dataclass(frozen=True)
class _Library:
    """What a built flow needs from its compiled library (shared by copies)."""

    engine: Engine
    fns: EngineFunctions
    colind: NDArray[np.int64]
    row: NDArray[np.int64]
    time_dependent: bool
    with_dres: bool


def _check_positive(owner: str, name: str, value: object) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not (ok and math.isfinite(value) and value > 0):  # type: ignore[arg-type]
        raise ValueError(f"{owner}: {name} must be a finite number > 0, got {value!r}")
    return float(value)  # type: ignore[arg-type]


class EngineFlow:
    """N steps of the compiled engine over T(param), with exact discrete derivatives.

    Parameters
    ----------
    system : MechanicalSystem with ``force_function`` (a ``Model``): M a = f(q, v, t,
        p)
    scheme : AlphaScheme -- the generalized-alpha scheme
    n_steps : int -- steps per call, >= 1
    period : float [s], or callable param -> (T [s], dT/dparam [s / param-unit])
    parameters : callable param -> (p, dp/dparam), or None -- the model's parameter
        vector (``system.parameter_vector()`` layout) as a function of param; None: p
        is ``system.parameter_vector()`` and param acts only through T
    t0 : float -- time of x_0 [s]; step k ends at t0 + (k + 1) T / N (the force's
        time dependence is differentiated with T)
    acceleration_scale : float -- c [s2]: the map's state is (q, v, c a, c abar), so
        that all four blocks are in position-like units (as ``AlphaFlow``'s "full"
        state; c ~ h^2)
    newton : NewtonOptions -- the engine's Newton (default ``FLOW_NEWTON``)
    element_tangent : {"auto", "kernel", "forward"} -- see ``Model.tangent_function``
    cache_dir : Path or None -- compiled libraries (None: the user cache)

    Raises
    ------
    RuntimeError -- no C compiler (the engine cannot be built)

    Notes
    -----
    A step whose Newton fails raises ``ancf_core.solvers.errors.NewtonDidNotConverge``
    naming the time. The monodromy's columns are the 4 n state directions; the map
    has n zero multipliers (a follows from q, v after one step) and n spurious ones of
    the scheme (modulus < 1), besides those of the motion.

    Examples
    --------
    >>> import scipy.sparse as sp
    >>> class Spring:  # M a = -k q, k = p[0] = (2 pi)^2: period 1 s
    ...     n_dof = 1
    ...     def mass_matrix(self): return sp.identity(1, format="csc")
    ...     def parameter_vector(self): return np.array([4 * np.pi ** 2])
    ...     def force_function(self):
    ...         q, v, t, p = (ca.SX.sym(s) for s in "qvtp")
    ...         return ca.Function("f", [q, v, t, p], [-p * q])
    >>> flow = EngineFlow(Spring(), AlphaScheme(0.8), 200, period=1.0)
    >>> x = flow(flow.consistent_state(np.array([1.0]), np.array([0.0]), 0.0), 0.0)
    >>> bool(abs(x.state[0] - 1.0) < 1e-3)
    True
    """

    def __init__(
        self,
        system,
        scheme: AlphaScheme,
        n_steps: int,
        *,
        period: Period,
        parameters: ParameterMap | None = None,
        t0: float = 0.0,
        acceleration_scale: float = 1.0,
        newton: NewtonOptions = FLOW_NEWTON,
        element_tangent: str = "auto",
        cache_dir: Path | None = None,
    ) -> None:
        self.acceleration_scale = _check_options(
            scheme,
            n_steps,
            period,
            parameters,
            t0,
            acceleration_scale,
            newton,
            element_tangent,
        )
        self.scheme = scheme
        self.n_steps = n_steps
        self.period = period
        self.parameters = parameters
        self.t0 = float(t0)
        self.newton = newton
        self._lib = _build_library(
            system, scheme, parameters is not None, element_tangent, cache_dir
        )
        engine = self._lib.engine
        engine.configure(newton)
        self.n = engine.n
        self._p0 = np.ascontiguousarray(system.parameter_vector(), dtype=float)
        self._p_set = self._p0.copy()
        self._mass_lu = spla.splu(system.mass_matrix().tocsc())
        lib = engine.cdll
        _declare_sensitivity_api(lib)
        self._work = np.zeros(lib.eng_sens_block_size(self.n, 4 * self.n + 1))
        size = lib.eng_sens_size(self.n, engine.n_p)
        self._sens_mem = np.zeros(size // 8 + 2)
        self._sens = lib.eng_sens_init(
            self._sens_mem.ctypes.data,
            engine.handle,
            self._lib.colind.ctypes.data,
            self._lib.row.ctypes.data,
        )
        self._sens_run = lib.eng_sens_run
        self._status = ctypes.c_int(0)
        self.wall_time = 0.0
        self.calls = 0

    # ----------------------------------------------------------------- the map
    @property
    def engine(self) -> Engine:
        """The compiled engine (its ``counters()`` count the flow's work)."""
        return self._lib.engine

    def duration(self, param: float) -> tuple[float, float]:
        """Return (T, dT/dparam) [s, s / param-unit]."""
        if callable(self.period):
            T, dT = (float(v) for v in self.period(param))
        else:
            T, dT = float(self.period), 0.0
        if not (math.isfinite(T) and T > 0 and math.isfinite(dT)):
            raise ValueError(
                f"EngineFlow: period({param!r}) gave T={T!r}, dT={dT!r}; "
                "T must be finite and > 0"
            )
        return T, dT

    def _parameters(self, param: float) -> tuple[FloatArray, FloatArray | None]:
        if self.parameters is None:
            return self._p0, None
        p, dp = self.parameters(param)
        p = np.ascontiguousarray(p, dtype=float).ravel()
        dp = np.ascontiguousarray(dp, dtype=float).ravel()
        if p.shape != self._p0.shape or dp.shape != self._p0.shape:
            raise ValueError(
                f"EngineFlow: parameters({param!r}) gave shapes {p.shape}, "
                f"{dp.shape}, expected {self._p0.shape}"
            )
        if not (np.all(np.isfinite(p)) and np.all(np.isfinite(dp))):
            raise ValueError(f"EngineFlow: parameters({param!r}) are not finite")
        return p, dp

    def _scales(self) -> FloatArray:
        n, c = self.n, self.acceleration_scale
        return np.concatenate([np.ones(2 * n), np.full(2 * n, c)])

    def _prepare(self, x0: FloatArray, param: float):
        n, N = self.n, self.n_steps
        x0 = np.asarray(x0, dtype=float).ravel()
        if x0.shape != (4 * n,):
            raise ValueError(
                f"EngineFlow: x0 has shape {x0.shape}, expected ({4 * n},)"
            )
        if not np.all(np.isfinite(x0)):
            raise ValueError("EngineFlow: x0 contains NaN or inf")
        if not (isinstance(param, int | float | np.floating) and math.isfinite(param)):
            raise ValueError(
                f"EngineFlow: param must be a finite number, got {param!r}"
            )
        param = float(param)
        T, dT = self.duration(param)
        p, dp = self._parameters(param)
        if not np.array_equal(p, self._p_set):
            self._lib.engine.set_parameters(p)
            self._p_set = p.copy()
        D = self._scales()
        return param, T / N, dT / N, dp, D, np.ascontiguousarray(x0 / D)

    def _run(self, x, h, X, m, seeds_h, seeds_t, seeds_p, param):
        def ptr(a: np.ndarray | None) -> int | None:
            return None if a is None else a.ctypes.data

        w0 = time.perf_counter()
        taken = self._sens_run(
            self._sens,
            x.ctypes.data,
            self.t0,
            h,
            self.n_steps,
            ptr(X),
            m,
            ptr(seeds_h),
            ptr(seeds_t),
            ptr(seeds_p),
            self._work.ctypes.data,
            ctypes.byref(self._status),
        )
        self.wall_time += time.perf_counter() - w0
        self.calls += 1
        if taken < self.n_steps:
            code = int(self._status.value)
            t_fail = self.t0 + taken * h
            raise NewtonDidNotConverge(
                f"flow map (param = {param:.10g}, step {taken + 1} of "
                f"{self.n_steps}): "
                + (
                    self.engine.describe_failure(code, t_fail, h)
                    if code == 1
                    else f"{ENGINE_STATUS.get(code, f'code {code}')} at t = "
                    f"{t_fail + h:.10g} s (h = {h:.3g} s)"
                ),
                t=t_fail + h,
            )

    def propagate(self, x0: FloatArray, param: float) -> FloatArray:
        """Return x_N from x_0 (scaled state, 4 n) without derivatives."""
        param, h, _, _, D, x = self._prepare(x0, param)
        self._run(x, h, None, 0, None, None, None, param)
        return D * x

    def __call__(self, x0: FloatArray, param: float) -> EngineFlowResult:
        """Return x_N, dx_N/dx_0 and dx_N/dparam from x_0 (scaled state, 4 n)."""
        n = self.n
        param, h, dh, dp, D, x = self._prepare(x0, param)
        m = 4 * n + 1  # the state directions, then the parameter
        # X[i, j] = d x_i / d direction j (row-major: C works on rows of m)
        X = np.zeros((4 * n, m))
        X[np.arange(4 * n), np.arange(4 * n)] = 1.0 / D
        seeds_h = np.zeros(m)
        seeds_h[-1] = dh
        seeds_t = np.zeros(m) if self._lib.time_dependent else None
        seeds_p = None
        if dp is not None and np.any(dp):
            seeds_p = np.zeros((m, dp.size))
            seeds_p[-1] = dp
        self._run(x, h, X, m, seeds_h, seeds_t, seeds_p, param)
        return EngineFlowResult(D * x, D[:, None] * X[:, :-1], D * X[:, -1])

    def consistent_state(
        self, q: FloatArray, v: FloatArray, param: float
    ) -> FloatArray:
        """Return (q, v, c a, c a), a = M^-1 f(q, v, t0, p(param)) [m, m s-1, m, m]."""
        q = np.asarray(q, dtype=float).ravel()
        v = np.asarray(v, dtype=float).ravel()
        if q.shape != (self.n,) or v.shape != (self.n,):
            raise ValueError(
                f"EngineFlow: q and v must have shape ({self.n},), got "
                f"{q.shape}, {v.shape}"
            )
        p, _ = self._parameters(float(param))
        f = self._lib.fns.res.call([q, v, self.t0, p])[0]  # eng_res: f(q, v, t, p)
        a = self._mass_lu.solve(np.asarray(f, dtype=float).ravel())
        c = self.acceleration_scale
        return np.concatenate([q, v, c * a, c * a])


def _build_library(
    system,
    scheme: AlphaScheme,
    varying_p: bool,
    element_tangent: str,
    cache_dir: Path | None,
) -> _Library:
    t0 = time.perf_counter()
    fns = build_engine_functions(system, scheme, element_tangent)
    time_dependent = _depends_on_time(fns)
    with_dres = time_dependent or varying_p
    extra = build_flow_functions(fns, with_dres)
    sens_c = (
        resources.files("ancf_core.solvers.engine")
        .joinpath("sensitivity.c")
        .read_bytes()
    )
    header = b"\n#define ENG_HAVE_DRES 1\n" if with_dres else b"\n"
    source = engine_source(fns, tuple(extra), header + sens_c)
    layout = band_layout(fns.pattern)
    setup = time.perf_counter() - t0
    lib = compile_engine(source, cache_dir)
    if lib is None:
        raise RuntimeError("EngineFlow: no C compiler found to build the engine")
    engine = Engine(
        lib, layout, fns.n, system.parameter_vector(), fns.mass_values, setup
    )
    colind = np.ascontiguousarray(fns.pattern.colind(), dtype=np.int64)
    row = np.ascontiguousarray(fns.pattern.row(), dtype=np.int64)
    return _Library(engine, fns, colind, row, time_dependent, with_dres)
