"""Branch points of the straight rotating chain as curves in (omega, a chain parameter).

The straight hanging chain q0 lies on the rotation axis, so it is a relative equilibrium
at every omega; branch n of nontrivial shapes is born where the rotating-frame tangent
K_eff = K(q0) - omega^2 M P becomes singular (the n-th zero of the study's bordered
determinant).  This module continues that *defining system* of the branch point

    (K(q0(s); s) - omega^2 M P) phi = 0,      l . phi - 1 = 0,

in the unknowns (phi, omega) against a second parameter s (EI, EA, length or mu) with
the generic pseudo-arclength engine of :mod:`helicoseir_study.continuation`: one curve
per mode, not a sweep of separate studies.  q0(s) is the straight chain's static
equilibrium (it does not depend on omega: M P q0 = 0 on the axis), solved by Newton at
each s.

Scaling.  The chain's discrete equations depend on (L, mu, g, EA, EI) only through
a = EA / (mu g L), b = EI / (mu g L^3) and omega / sqrt(g / L) (positions scale with L,
slopes do not; the uniform mesh and Gauss rule scale with it exactly).  The curve is
therefore computed on the unit chain (L = mu = g = 1) with the element stiffnesses a, b
as runtime kernel parameters, and t = ln(s / s_start) as the continuation parameter:
EI moves b, EA moves a, length moves a ~ 1/L, b ~ 1/L^3 and sqrt(g / L), mu moves a and
b ~ 1/mu.  The logarithm makes equal steps per decade and is why a range must not
contain 0.  The elastic force is linear in (a, b), so dK/dt is exact up to the
directional derivative of K along dq0/dt (central difference, only when a changes).

Folds (turning points in s: the tangent's t component changes sign) are located by the
engine; turning points in omega (d omega / d arclength = 0) by Brent on the same
corrected points (:func:`locate_omega_turnings`).

This module owns the two-parameter problem and its driver; the Dataset layout lives in
:mod:`helicoseir_study.curve_results`, the chain model in :mod:`helicoseir_study.chain`,
the engine in :mod:`helicoseir_study.continuation`.

References
----------
Kolodner, Comm. Pure Appl. Math. 8 (1955) 395-408 (the limit omega_n = (j0_n / 2)
sqrt(g / L)).  Govaerts, Numerical Methods for Bifurcations of Dynamical Equilibria
(SIAM 2000), ch. 4 (defining systems of singular points, bordered with a null vector).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.optimize as so
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import xarray as xr
from numpy.typing import NDArray

from ancf_core.solvers.newton import NewtonOptions
from helicoseir_study.chain import PARAMETERS, ChainModel, ChainParameters
from helicoseir_study.continuation import (
    Branch,
    BranchPoint,
    ContinuationError,
    ContinuationOptions,
    PseudoArclength,
    collect,
    iter_branch,
)
from helicoseir_study.continuation.corrector import Correction, make_state
from helicoseir_study.curve_results import ModeCurve, build_curve_dataset

FloatArray = NDArray[np.float64]

#: Parameters a branch-point curve can follow: unit (from the chain's parameter table,
#: ``helicoseir_study.chain.PARAMETERS``), and the exponents (alpha_a, alpha_b, alpha_g)
#: with which a = EA/(mu g L), b = EI/(mu g L^3) and sqrt(g/L) vary as s^alpha.
CURVE_PARAMETERS: dict[str, tuple[str, tuple[float, float, float]]] = {
    name: (PARAMETERS[name].unit, alphas)
    for name, alphas in (("EI", (0.0, 1.0, 0.0)), ("EA", (1.0, 0.0, 0.0)),
                         ("length", (-1.0, -3.0, -0.5)), ("mu", (-1.0, -1.0, 0.0)))
}


@dataclass(frozen=True)
class TwoParameterOptions:
    """What to follow: the branch points of ``modes`` with ``name`` from start to stop.

    Parameters
    ----------
    name : {"EI", "EA", "length", "mu"} -- the second parameter s
    start, stop : float -- its range [unit of ``name``], finite, > 0, start != stop
    modes : tuple of int -- branch points omega_n, n >= 1
    omega_max : float, optional -- a mode whose omega_n at ``start`` exceeds it has no
        branch point in range [rad s-1]; a curve ends where omega exceeds it
    ds_max : float -- largest step in the metric (omega / sqrt(g/L))^2 + (ln s)^2
        (+ 1e-2 of the null vector's change) [1]
    newton_tol : float -- residual tolerance relative to omega^2 |M P phi| [1]
    """

    name: str
    start: float
    stop: float
    modes: tuple[int, ...] = (1, 2, 3)
    omega_max: float | None = None
    ds_max: float = 0.25
    newton_tol: float = 1e-10

    def __post_init__(self) -> None:
        if self.name not in CURVE_PARAMETERS:
            raise ValueError(
                f"two-parameter: {self.name!r} is not a chain parameter that a "
                f"branch-point curve can follow; choose {', '.join(CURVE_PARAMETERS)}"
            )
        for key in ("start", "stop"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float | np.number):
                raise ValueError(f"two-parameter: {key} must be a number, got {v!r}")
            if not math.isfinite(v):
                raise ValueError(
                    f"two-parameter: {self.name} {key}={v!r} is not finite"
                )
        if self.start * self.stop <= 0 or self.start < 0:
            raise ValueError(
                f"two-parameter: the range {self.name}={self.start!r}:{self.stop!r} "
                "must lie in (0, inf) (it is followed in ln "
                f"{self.name}; a physical {self.name} is > 0)"
            )
        if self.start == self.stop:
            raise ValueError(
                f"two-parameter: the range {self.name}={self.start!r}:{self.stop!r} "
                "is empty (start == stop)"
            )
        modes = tuple(self.modes)
        if not modes or any(
            isinstance(m, bool) or not isinstance(m, int | np.integer) or m < 1
            for m in modes
        ):
            raise ValueError(
                f"two-parameter: modes must be integers >= 1, got {self.modes!r}"
            )
        object.__setattr__(self, "modes", tuple(sorted({int(m) for m in modes})))
        if self.omega_max is not None and not (
            math.isfinite(self.omega_max) and self.omega_max > 0
        ):
            raise ValueError(
                f"two-parameter: omega_max must be > 0, got {self.omega_max!r}"
            )
        for key in ("ds_max", "newton_tol"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"two-parameter: {key} must be > 0, got {v!r}")

    @property
    def unit(self) -> str:
        """UDUNITS unit of the second parameter."""
        return CURVE_PARAMETERS[self.name][0]

    @classmethod
    def parse(cls, text: str, **kwargs: Any) -> TwoParameterOptions:
        """Return options from ``NAME=START:STOP`` (the ``--two-parameter`` value).

        Examples
        --------
        >>> TwoParameterOptions.parse("EI=1e-4:1e-2").stop
        0.01
        """
        name, sep, rng = str(text).partition("=")
        start, sep2, stop = rng.partition(":")
        if not sep or not sep2 or not name:
            raise ValueError(f"two-parameter: expected NAME=START:STOP, got {text!r}")
        values = []
        for key, raw in (("START", start), ("STOP", stop)):
            try:
                values.append(float(raw))
            except ValueError:
                raise ValueError(
                    f"two-parameter: {key} of {text!r} is not a number: {raw!r}"
                ) from None
        return cls(name=name.strip(), start=values[0], stop=values[1], **kwargs)


class StraightChainPencil:
    """The straight chain's rotating-frame tangent on the unit chain, as a function of
    the dimensionless stiffnesses a = EA / (mu g L) and b = EI / (mu g L^3).

    Parameters
    ----------
    params : ChainParameters -- n_elements, top and model are used; the unit chain has
        L = mu = g = 1 (the 3D model is restricted to its plane y = 0: the straight
        chain's x and y branch points coincide)
    """

    def __init__(self, params: ChainParameters) -> None:
        a, b = _ratios(params)
        unit = replace(params, length=1.0, mu=1.0, gravity=1.0, EA=a, EI=b)
        self.chain = ChainModel(unit, planar=unit.model == "3d")
        model = self.chain.model
        self._model = model
        names = model.element.param_names
        self._rows = (names.index("EA"), names.index("EI"))
        self._pattern = model.assembler.pattern(model.elim.free_index, model.n_dof)
        self.Mc = self.chain.Mc
        self._q_guess = self.chain.straight_state()
        self._cache: dict[tuple[float, float], FloatArray] = {}

    @property
    def n_dof(self) -> int:
        return self.chain.n_dof

    def _params(self, a: float, b: float) -> FloatArray:
        p = self._model.params.copy()
        p[self._rows[0]] = a
        p[self._rows[1]] = b
        return p

    def tangent(self, q: FloatArray, a: float, b: float) -> sp.csc_matrix:
        """Return the elastic tangent dQ/dq at free coordinates q (unit chain)."""
        qf = self._model.expand(q)
        tangents = self._model.assembler.element_tangents(qf, self._params(a, b))
        return self._pattern.assemble(tangents).tocsc()

    def elastic_force(self, q: FloatArray, a: float, b: float) -> FloatArray:
        qf = self._model.expand(q)
        Q = self._model.assembler.force(qf, self._params(a, b))
        return Q[self._model.elim.free]

    def straight_state(self, a: float, b: float) -> FloatArray:
        """Return the straight chain's equilibrium (unit chain, free coordinates).

        Newton from the last solution; tolerance 1e-13 of the weight (the unit chain's
        weight is 1 N) plus the elastic round-off 100 eps a.
        """
        key = (a, b)
        if key in self._cache:
            return self._cache[key]
        q = self._q_guess.copy()
        F = self._model.F_const[self._model.elim.free]
        tol = 1e-13 + 100 * np.finfo(float).eps * a
        for _ in range(30):
            r = self.elastic_force(q, a, b) - F
            if np.max(np.abs(r)) <= tol:
                break
            q = q - spla.spsolve(self.tangent(q, a, b), r)
        else:
            raise ContinuationError(
                f"straight chain: static Newton failed at EA/(mu g L)={a:.6g}"
            )
        if len(self._cache) > 8:
            self._cache.clear()
        self._cache[key] = q
        self._q_guess = q
        return q

    def dtangent_dt(
        self, q: FloatArray, a: float, b: float, alpha_a: float, alpha_b: float
    ) -> sp.csc_matrix:
        """Return dK/dt at the straight state for a = a0 e^(alpha_a t), b = b0 e^(...).

        K is linear in (a, b): dK/dt = alpha_a a K_a + alpha_b b K_b + D_q K[dq0/dt],
        with dq0/dt = -K^-1 alpha_a a Q_a(q0) (the straight chain has no bending force,
        so b does not move it); the directional derivative of K by a central difference
        of step 1e-6 L / |dq0/dt| (truncation ~1e-12, round-off ~eps / 1e-6 relative).
        """
        dK = sp.csc_matrix((self.n_dof, self.n_dof))
        if alpha_b:
            dK = dK + alpha_b * b * self.tangent(q, 0.0, 1.0)
        if alpha_a:
            K_a = self.tangent(q, 1.0, 0.0)
            dK = dK + alpha_a * a * K_a
            dq = -spla.spsolve(
                self.tangent(q, a, b), alpha_a * a * self.elastic_force(q, 1.0, 0.0)
            )
            size = float(np.max(np.abs(dq)))
            if size > 0:
                h = 1e-6 / size
                dK = dK + (
                    self.tangent(q + h * dq, a, b) - self.tangent(q - h * dq, a, b)
                ) / (2 * h)
        return dK.tocsc()

    def branch_points(
        self, a: float, b: float, count: int
    ) -> tuple[FloatArray, FloatArray]:
        """Return the lowest ``count`` w_n (omega_n / sqrt(g/L)) and null vectors.

        The zeros of det(K - w^2 M P): the generalized symmetric eigenproblem
        M P phi = (1 / w^2) K phi (K positive definite for the hanging chain, M P
        semidefinite: its null space gives infinite w, left out).
        """
        q = self.straight_state(a, b)
        K = self.tangent(q, a, b).toarray()
        Mc = self.Mc.toarray()
        lam, vec = sla.eigh(Mc, K)
        keep = lam > 1e-12 * np.max(np.abs(lam))
        lam, vec = lam[keep][::-1], vec[:, keep][:, ::-1]
        count = min(count, lam.size)
        return 1.0 / np.sqrt(lam[:count]), vec[:, :count]


def _ratios(params: ChainParameters) -> tuple[float, float]:
    """Return a = EA / (mu g L) and b = EI / (mu g L^3) [1]."""
    weight = params.mu * params.gravity * params.length
    return params.EA / weight, params.EI / (weight * params.length**2)


class BranchPointCurve:
    """The defining system of branch point n as a ``ContinuationProblem``.

    Unknowns u = (phi, w) with w = omega / sqrt(g / L) at the current s [1]; param
    t = ln(s / s_start) [1].
    Residual [(K(q0(t); t) - w^2 M P) phi; l . phi - 1], with l = M P phi_0 /
    (phi_0 . M P phi_0) fixed from the start's null vector phi_0.
    """

    def __init__(
        self,
        pencil: StraightChainPencil,
        a0: float,
        b0: float,
        exponents: tuple[float, float, float],
        phi0: FloatArray,
    ) -> None:
        self.pencil = pencil
        self.a0, self.b0 = float(a0), float(b0)
        self.alpha = exponents
        Mphi = pencil.Mc @ phi0
        self.norm0 = float(phi0 @ Mphi)
        self.l = Mphi / self.norm0
        self.n = pencil.n_dof

    def ratios(self, t: float) -> tuple[float, float]:
        return (
            self.a0 * math.exp(self.alpha[0] * t),
            self.b0 * math.exp(self.alpha[1] * t),
        )

    def _split(self, u: FloatArray) -> tuple[FloatArray, float]:
        return u[: self.n], float(u[self.n])

    def residual(self, u: FloatArray, param: float) -> FloatArray:
        phi, w = self._split(u)
        a, b = self.ratios(param)
        q = self.pencil.straight_state(a, b)
        K = self.pencil.tangent(q, a, b)
        return np.append(K @ phi - w * w * (self.pencil.Mc @ phi), self.l @ phi - 1.0)

    def jacobian(self, u: FloatArray, param: float) -> sp.csc_matrix:
        phi, w = self._split(u)
        a, b = self.ratios(param)
        q = self.pencil.straight_state(a, b)
        K = self.pencil.tangent(q, a, b) - w * w * self.pencil.Mc
        col = -2.0 * w * (self.pencil.Mc @ phi)
        return sp.bmat(
            [[K, sp.csc_matrix(col[:, None])], [sp.csr_matrix(self.l[None, :]), None]],
            format="csc",
        )

    def dresidual_dparam(self, u: FloatArray, param: float) -> FloatArray:
        phi, _ = self._split(u)
        a, b = self.ratios(param)
        q = self.pencil.straight_state(a, b)
        dK = self.pencil.dtangent_dt(q, a, b, self.alpha[0], self.alpha[1])
        return np.append(dK @ phi, 0.0)

    def inner(self, x: FloatArray, y: FloatArray) -> float:
        # Arclength mostly in (w, t): the null vector's change counts at 1e-2 of its
        # M P norm, enough to shorten steps where the mode shape changes fast.
        phi_part = float(x[: self.n] @ (self.pencil.Mc @ y[: self.n])) / self.norm0
        return 1e-2 * phi_part + float(x[self.n] * y[self.n])


def _omega_slope(problem: BranchPointCurve, tangent: FloatArray, w: float) -> float:
    """Return d(omega)/d(arclength) / sqrt(g/L) from a tangent (u part, then t)."""
    return float(tangent[problem.n] + problem.alpha[2] * w * tangent[-1])


def locate_omega_turnings(
    problem: BranchPointCurve,
    algo: PseudoArclength,
    cont: ContinuationOptions,
    branch: Branch,
) -> list[tuple[int, BranchPoint]]:
    """Locate the points with d omega / d arclength = 0 between consecutive points.

    ``problem`` is a ``BranchPointCurve`` or any problem with the same ``n`` (index of
    w in u) and ``alpha`` (its third entry: d ln sqrt(g/L) / dt) attributes.
    Returns (index to insert before, point) pairs.  Each trial is a corrected point at
    pseudo-arclength s from the earlier point (as the engine's fold locator does).
    """
    found = []
    pts = branch.points
    for i in range(len(pts) - 1):
        p0, p1 = pts[i], pts[i + 1]
        v0 = _omega_slope(problem, p0.tangent, float(p0.u[problem.n]))
        v1 = _omega_slope(problem, p1.tangent, float(p1.u[problem.n]))
        if v0 * v1 >= 0 or p1.ds <= 0:
            continue
        corr = Correction(
            p0.u,
            p0.param,
            0,
            problem.jacobian(p0.u, p0.param),
            problem.dresidual_dparam(p0.u, p0.param),
        )
        state = make_state(problem, corr, p0.tangent, algo.param_weight)

        def slope(s: float, state=state) -> float:
            st = algo.correct_at(problem, state, s, cont)
            return _omega_slope(problem, st.tangent, float(st.u[problem.n]))

        try:
            s = so.brentq(slope, 0.0, p1.ds, xtol=cont.locate_tol)
            st = algo.correct_at(problem, state, s, cont)
        except (ContinuationError, ValueError, RuntimeError):
            continue
        found.append(
            (
                i + 1,
                BranchPoint(
                    st.u,
                    st.param,
                    st.tangent,
                    s,
                    st.iterations,
                    {},
                    None,
                    None,
                    "omega_turning",  # type: ignore[arg-type]
                ),
            )
        )
    return found


def follow_branch_point_curves(
    params: ChainParameters | None, options: TwoParameterOptions, progress=None
) -> xr.Dataset:
    """Continue the straight chain's branch points omega_n in (omega, options.name).

    Parameters
    ----------
    params : ChainParameters -- the chain at the start (the value of ``options.name``
        is replaced by ``options.start``)
    options : TwoParameterOptions
    progress : callable (label, BranchPoint) -> None, optional

    Returns
    -------
    xarray.Dataset over (mode, point): ``omega`` [rad s-1], ``<name>`` [its unit],
    ``omega_scaled`` = omega / sqrt(g/L) [1], ``EI_ratio`` = EI / (mu g L^3) [1],
    ``EA_ratio`` = EA / (mu g L) [1], ``point_type``; ``n_points``, ``status``,
    ``message``, ``kolodner_omega_scaled`` per mode.

    Raises
    ------
    ValueError -- bad options, or a mode without a branch point in range.

    Examples
    --------
    >>> ds = follow_branch_point_curves(ChainParameters(n_elements=4),
    ...     TwoParameterOptions("EI", 1e-3, 2e-3, modes=(1,)))
    >>> str(ds.status.values[0]), ds.EI.attrs["units"]
    ('completed', 'N m2')
    """
    params = ChainParameters() if params is None else params
    if not isinstance(params, ChainParameters):
        raise TypeError(
            f"two-parameter: params must be ChainParameters, got {params!r}"
        )
    if not isinstance(options, TwoParameterOptions):
        raise TypeError(
            f"two-parameter: options must be TwoParameterOptions, got {options!r}"
        )
    t0 = time.perf_counter()
    name = options.name
    base = replace(params, **{name: float(options.start)})
    a0, b0 = _ratios(base)
    pencil = StraightChainPencil(base)
    w_start, phis = pencil.branch_points(a0, b0, max(options.modes))
    _check_branch_points(options, base, w_start)
    cont = _curve_continuation_options(options)
    algo = PseudoArclength(param_weight=1.0)
    curves = [
        _follow_mode(
            mode, pencil, (a0, b0), phis[:, mode - 1], float(w_start[mode - 1]),
            base.omega_scale, options, cont, algo, progress,
        )
        for mode in options.modes
    ]
    return build_curve_dataset(curves, base, options, time.perf_counter() - t0)


def _check_branch_points(
    options: TwoParameterOptions, base: ChainParameters, w_start: FloatArray
) -> None:
    """Refuse a mode the chain does not resolve or whose omega_n exceeds omega_max."""
    scale0 = base.omega_scale
    for mode in options.modes:
        if mode > w_start.size:
            raise ValueError(
                f"two-parameter: mode {mode} has no branch point: the "
                f"{base.n_elements}-element chain resolves only {w_start.size}"
            )
        if (
            options.omega_max is not None
            and w_start[mode - 1] * scale0 > options.omega_max
        ):
            raise ValueError(
                f"two-parameter: mode {mode} has no branch point in range: omega_{mode}"
                f" = {w_start[mode - 1] * scale0:.6g} rad/s at "
                f"{options.name}={options.start:g}"
                f" exceeds omega_max={options.omega_max:g} rad/s"
            )


def _curve_continuation_options(options: TwoParameterOptions) -> ContinuationOptions:
    """Return the continuation in t = ln(s / start) from 0 to ln(stop / start)."""
    t_end = math.log(options.stop / options.start)
    return ContinuationOptions(
        ds=min(0.05, options.ds_max),
        ds_min=1e-7,
        ds_max=options.ds_max,
        max_steps=4000,
        param_min=min(0.0, t_end),
        param_max=max(0.0, t_end),
        direction=1 if t_end > 0 else -1,
        # The curve's own branch points (crossings of two modes' curves) are not
        # sought: for this Sturm-Liouville-like pencil the omega_n stay simple.
        detect_branch_points=False,
        detect_stability_changes=False,
        locate_tol=1e-9,
        # tol replaced per mode (_follow_mode)
        newton=NewtonOptions.continuation(tol=1.0, max_iter=12),
    )


def _follow_mode(
    mode: int,
    pencil: StraightChainPencil,
    ratios: tuple[float, float],
    phi0: FloatArray,
    w0: float,
    scale0: float,
    options: TwoParameterOptions,
    cont: ContinuationOptions,
    algo: PseudoArclength,
    progress,
) -> ModeCurve:
    """Continue one branch point (null vector phi0 at omega / sqrt(g/L) = w0)."""
    a0, b0 = ratios
    exponents = CURVE_PARAMETERS[options.name][1]
    problem = BranchPointCurve(pencil, a0, b0, exponents, phi0)
    # Residual scale: the centrifugal term w^2 |M P phi| of the null vector; the
    # elastic round-off eps |K| |phi| is added (a = EA/(mu g L) up to 1e8).
    Mphi = float(np.max(np.abs(pencil.Mc @ phi0)))
    K0 = pencil.tangent(pencil.straight_state(a0, b0), a0, b0)
    roundoff = 10 * np.finfo(float).eps * abs(K0).max() * np.max(np.abs(phi0))
    tol = options.newton_tol * w0 * w0 * Mphi + roundoff
    mode_cont = replace(
        cont, newton=NewtonOptions.continuation(tol=tol, max_iter=12)
    )
    u0 = np.append(phi0, w0)
    label = f"mode {mode}"
    report = None if progress is None else (lambda p, lb=label: progress(lb, p))
    branch = collect(
        iter_branch(problem, algo, mode_cont, u0=u0, param0=0.0), report, label
    )
    points = list(branch.points)
    for index, point in reversed(
        locate_omega_turnings(problem, algo, mode_cont, branch)
    ):
        points.insert(index, point)
    t = np.array([p.param for p in points])
    w = np.array([p.u[problem.n] for p in points])
    a = a0 * np.exp(exponents[0] * t)
    b = b0 * np.exp(exponents[1] * t)
    s = options.start * np.exp(t)
    omega = w * scale0 * np.exp(exponents[2] * t)
    status, message = branch.status, branch.message
    if options.omega_max is not None and np.any(omega > options.omega_max):
        # The curve is cut at the first point past omega_max (kept as its end).
        last = int(np.argmax(omega > options.omega_max))
        omega, s, w, a, b = (x[: last + 1] for x in (omega, s, w, a, b))
        points = points[: last + 1]
        status, message = (
            "omega_bound",
            (
                f"omega_{mode} exceeded omega_max={options.omega_max:g} rad/s at "
                f"{options.name}={s[-1]:.6g}"
            ),
        )
    return ModeCurve(
        mode, omega, s, w, a, b, [p.point_type for p in points], status, message,
        int(sum(p.newton_iterations for p in points)),
    )
