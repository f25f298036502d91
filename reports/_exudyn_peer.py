"""Exudyn's side of the pendulum benchmark: the Berzeri-Shabana pendulum in Exudyn.

Used only by benchmark scripts under ``reports/`` (Exudyn is the optional ``bench``
extra: ``pip install -e ".[bench]"``); no ancfkit code depends on it.  This module owns
the Exudyn model of ``ancf_core/scenes/pendulum.py`` (same data, same mesh) and one
timed run of Exudyn's generalized-alpha on it; it does not compare anything with ancfkit
(the benchmark scripts and ``tests/test_exudyn_peer.py`` do).

The model: ``n_elements`` ObjectANCFCable2D on NodePoint2DSlope1 nodes (cubic Hermite,
the same 8 coordinates per element as ancfkit's Beam2D), axial strain |r'| - 1 and the
curvature of Gerstmayr and Irschik, e3 . (r' x r'') / |r'|^2 (ancfkit's
``curvature='gerstmayr'``); gravity as one LoadMassProportional per element; the pin as
two CoordinateConstraints on node 0's position coordinates (slope free); initially
straight along +x at rest.

One difference is left in on purpose, because it is Exudyn's element as it is: Exudyn
integrates the bending work with a 3-point Gauss rule (order 5) and the axial work with
5 points (order 9); ancfkit's scene uses 5 points for both.  On 8 elements this changes
the tip history over 0.5 s by 3.3e-4 m (more than the time error at h = 1e-3 s: 1.4e-4 m
between h and h/2); with ``Beam2D(n_gauss_bending=3)`` ancfkit and this model agree to
2.4e-9 m (the Newton tolerances), see ``tests/test_exudyn_peer.py``.  The effect fades
under refinement: at h = 5e-4 s the scene and this model differ by 2.2e-5, 1.1e-5 and
1.3e-7 m on 16, 32 and 64 elements.

Exudyn's generalized-alpha (its ``GeneralizedAlpha`` solver, default index-3 form:
position-level constraints with Lagrange multipliers, ``useIndex2Constraints`` and
``useNewmark`` off) is Chung and Hulbert's method in the form of Arnold and Bruls: the
equations of motion hold at the end of the step and an algorithmic acceleration follows
the recurrence (1 - alpha_m) abar_1 + alpha_m abar_0 = (1 - alpha_f) a_1 + alpha_f a_0,
with alpha_m = (2 rho - 1)/(rho + 1), alpha_f = rho/(rho + 1), gamma = 1/2 - alpha_m +
alpha_f, beta = (1 - alpha_m + alpha_f)^2 / 4 and consistent initial accelerations
(Exudyn documentation, "Implicit trapezoidal rule-based, Newmark and Generalized-alpha
solver").  That is the scheme of ``ancf_core.solvers.integrators.GeneralizedAlpha``;
with the pinned coordinates fixed exactly by the index-3 constraints the two integrate
the same discrete equations.

Solver settings are Exudyn's defaults except: spectral radius ``rho_inf``, fixed step
``h`` (``adaptiveStep`` off, so a failed step raises instead of being halved), no
solution file, verbose off, and the sparse linear solver (``EigenSparse``; the default
dense LU costs 3x more per step at 64 elements and 12x at 256).  Newton: Exudyn's
default modified Newton (``useModifiedNewton``: one Jacobian kept across iterations and
steps, refreshed when the contraction is worse than 0.5), relative tolerance 1e-8,
absolute 1e-10; ``newton='full'`` refreshes the Jacobian in every iteration.

References
----------
A. Berzeri, A. A. Shabana, Development of simple models for the elastic forces in the
absolute nodal co-ordinate formulation, J. Sound Vib. 235 (2000) 539-565.
J. Gerstmayr, H. Irschik, On the correct representation of bending and axial
deformation in the absolute nodal coordinate formulation with an elastic line
approach, J. Sound Vib. 318 (2008) 461-487.
M. Arnold, O. Bruls, Convergence of the generalized-alpha scheme for constrained
mechanical systems, Multibody Syst. Dyn. 18 (2007) 185-202.
"""

from __future__ import annotations

import math
import time
from typing import Any, Literal

import numpy as np
import scipy.linalg as la
from numpy.typing import NDArray

try:
    import exudyn as exu
    from exudyn.itemInterface import (
        CoordinateConstraint,
        LoadMassProportional,
        MarkerBodyMass,
        MarkerNodeCoordinate,
        NodePoint2DSlope1,
        NodePointGround,
        ObjectANCFCable2D,
        SensorNode,
    )
except ImportError as exc:  # pragma: no cover - the caller sees one clear line
    raise ImportError(
        "reports/_exudyn_peer.py needs Exudyn, the optional 'bench' extra: "
        "pip install -e '.[bench]'"
    ) from exc

__all__ = ["PENDULUM", "build_pendulum", "pendulum_frequencies", "run_pendulum"]

#: The scene's data, as in ``ancf_core/scenes/pendulum.py`` (SI): length [m], E [Pa],
#: area [m2], inertia [m4], density [kg m-3], gravity [m s-2] (along -y).
PENDULUM: dict[str, float] = {
    "length": 1.2,
    "E": 0.7e6,
    "area": 0.0018,
    "inertia": 1.215e-8,
    "density": 5540.0,
    "gravity": 9.81,
}

# Coordinates per NodePoint2DSlope1: (x, y, x', y').
_NODE_DOF = 4


def _check_n_elements(n_elements: Any) -> int:
    if (isinstance(n_elements, bool) or not isinstance(n_elements, int | np.integer)
            or n_elements < 1):
        raise ValueError(f"n_elements={n_elements!r} must be a positive integer")
    return int(n_elements)


def _check_positive(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
        raise TypeError(f"{name}={value!r} must be a positive number")
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"{name}={value!r} must be positive and finite")
    return float(value)


def _step_count(name: str, span: float, h: float) -> int:
    """Return span / h as an integer; refuse a span that is no multiple of h."""
    count = round(span / h)
    if count < 1 or abs(count * h - span) > 1e-9 * span:
        raise ValueError(
            f"{name}={span!r} must be a positive whole multiple of h={h!r}")
    return int(count)


def build_pendulum(n_elements: int) -> tuple[Any, Any, int]:
    """Build the pinned pendulum in a new Exudyn system (not assembled).

    Parameters
    ----------
    n_elements : int -- number of ANCFCable2D elements, >= 1 [1]

    Returns
    -------
    (SystemContainer, MainSystem, tip node index) : the container must outlive the
        system; node 0 is at the pin, node ``n_elements`` at the free tip.

    Raises
    ------
    ValueError -- n_elements not a positive integer
    """
    n = _check_n_elements(n_elements)
    p = PENDULUM
    l_e = p["length"] / n
    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    nodes = [
        mbs.AddNode(NodePoint2DSlope1(referenceCoordinates=[k * l_e, 0.0, 1.0, 0.0]))
        for k in range(n + 1)
    ]
    for k in range(n):
        body = mbs.AddObject(ObjectANCFCable2D(
            length=l_e,
            massPerLength=p["density"] * p["area"],
            bendingStiffness=p["E"] * p["inertia"],
            axialStiffness=p["E"] * p["area"],
            nodeNumbers=[nodes[k], nodes[k + 1]],
        ))
        marker = mbs.AddMarker(MarkerBodyMass(bodyNumber=body))
        mbs.AddLoad(LoadMassProportional(markerNumber=marker,
                                         loadVector=[0.0, -p["gravity"], 0.0]))
    ground = mbs.AddNode(NodePointGround(referenceCoordinates=[0.0, 0.0, 0.0]))
    m_ground = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=ground, coordinate=0))
    for coordinate in (0, 1):  # x0, y0 fixed; the slope (x0', y0') stays free
        m_pin = mbs.AddMarker(MarkerNodeCoordinate(nodeNumber=nodes[0],
                                                   coordinate=coordinate))
        mbs.AddObject(CoordinateConstraint(markerNumbers=[m_ground, m_pin]))
    return sc, mbs, int(nodes[-1])


def pendulum_frequencies(n_elements: int, count: int = 6) -> NDArray[np.float64]:
    """Return the lowest natural frequencies [Hz] of Exudyn's pendulum, straight.

    Exudyn's linearized M and K (``ComputeLinearizedSystem``, constraints ignored) with
    the pinned coordinates (node 0's x, y) struck out, solved densely; the first
    frequency is the rigid rotation about the pin (0 up to round-off).

    Parameters
    ----------
    n_elements : int -- number of elements, >= 1 [1]
    count : int -- number of frequencies, 1 .. 4 n_elements + 2 [1]

    Returns
    -------
    (count,) ndarray -- natural frequencies [Hz], ascending

    Raises
    ------
    ValueError -- bad n_elements or count
    """
    n = _check_n_elements(n_elements)
    n_free = _NODE_DOF * (n + 1) - 2
    if (isinstance(count, bool) or not isinstance(count, int | np.integer)
            or not 1 <= count <= n_free):
        raise ValueError(f"count={count!r} must be an integer in 1..{n_free}")
    _sc, mbs, _tip = build_pendulum(n)
    mbs.Assemble()
    M, K, _D = mbs.ComputeLinearizedSystem()
    # ODE2 coordinates are numbered node by node in the order the nodes were added
    free = np.arange(2, _NODE_DOF * (n + 1))
    Mf, Kf = np.asarray(M)[np.ix_(free, free)], np.asarray(K)[np.ix_(free, free)]
    Kf = 0.5 * (Kf + Kf.T)
    lam = la.eigh(Kf, Mf, eigvals_only=True, subset_by_index=[0, int(count) - 1])
    return np.sqrt(np.abs(lam)) / (2.0 * math.pi)


def run_pendulum(
    n_elements: int,
    h: float,
    t_end: float,
    rho_inf: float = 0.8,
    *,
    newton: Literal["modified", "full"] = "modified",
    output_interval: float | None = None,
    linear_solver: Literal["sparse", "dense"] = "sparse",
) -> dict[str, Any]:
    """Integrate the pendulum with Exudyn's generalized-alpha at a fixed step.

    Parameters
    ----------
    n_elements : int -- number of elements, >= 1 [1]
    h : float -- time step [s]
    t_end : float -- end time [s], a whole multiple of h
    rho_inf : float -- spectral radius at infinity, in [0, 1] [1]
    newton : {'modified', 'full'} -- Exudyn's default modified Newton, or a Jacobian in
        every iteration
    output_interval : float | None -- tip output every this many seconds (a whole
        multiple of h); None: every step.  Recorded by a SensorNode stored in memory
        (recording every step against only the end, medians of 5 interleaved runs:
        +5 % CPU at 16 elements, 3 us per step; no difference above the +-15 % noise
        at 64)
    linear_solver : {'sparse', 'dense'} -- Exudyn's EigenSparse or EXUdense LU

    Returns
    -------
    dict with
        cpu_time : float -- process CPU time of ``SolveDynamic`` only [s] (model
            building and ``Assemble`` excluded)
        wall_time : float -- wall time of the same call [s]
        t : (n_out,) ndarray -- output times [s], 0 first
        tip : (n_out, 2) ndarray -- tip position (x, y) at ``t`` [m]
        steps : int -- time steps taken (all of size h)
        newton_iterations : int -- Newton iterations of all steps (solver ``it``
            counter ``newtonStepsCount``)
        jacobian_evaluations : int -- Jacobians computed and factorized
            (``newtonJacobiCount``; 1-2 for a whole modified-Newton run on 8-64
            elements)
        n_dof : int -- ODE2 coordinates (the two pinned ones included) [1]
        exudyn_version : str

    Raises
    ------
    ValueError, TypeError -- bad argument (the message names it)
    RuntimeError -- Exudyn's solver did not reach t_end

    Examples
    --------
    >>> run = run_pendulum(4, 1e-3, 0.01)
    >>> run["tip"].shape, run["steps"]
    ((11, 2), 10)
    """
    n = _check_n_elements(n_elements)
    h = _check_positive("h", h)
    t_end = _check_positive("t_end", t_end)
    n_steps = _step_count("t_end", t_end, h)
    rho = float(rho_inf) if isinstance(rho_inf, int | float | np.floating) else None
    if isinstance(rho_inf, bool) or rho is None or not 0.0 <= rho <= 1.0:
        raise ValueError(f"rho_inf={rho_inf!r} must be a number in [0, 1]")
    if newton not in ("modified", "full"):
        raise ValueError(f"newton={newton!r} must be 'modified' or 'full'")
    if linear_solver not in ("sparse", "dense"):
        raise ValueError(f"linear_solver={linear_solver!r} must be 'sparse' or 'dense'")
    period = h if output_interval is None else _check_positive("output_interval",
                                                               output_interval)
    _step_count("output_interval", period, h)
    if period > t_end * (1.0 + 1e-12):
        raise ValueError(f"output_interval={output_interval!r} exceeds t_end={t_end!r}")

    _sc, mbs, tip = build_pendulum(n)
    sensor = mbs.AddSensor(SensorNode(
        nodeNumber=tip, outputVariableType=exu.OutputVariableType.Position,
        storeInternal=True, writeToFile=False,
    ))
    mbs.Assemble()

    settings = exu.SimulationSettings()
    ti = settings.timeIntegration
    ti.numberOfSteps = n_steps
    ti.endTime = t_end
    ti.verboseMode = 0
    ti.adaptiveStep = False
    ti.generalizedAlpha.spectralRadius = rho
    ti.newton.useModifiedNewton = newton == "modified"
    settings.solution.file.write = False
    # a period just under the nominal one: outputs land on the steps despite round-off
    settings.solution.sensors.writePeriod = period * (1.0 - 1e-9)
    settings.show.computationTime = False
    settings.show.statistics = False
    settings.linearSolver.solverType = (exu.LinearSolverType.EigenSparse
                                        if linear_solver == "sparse"
                                        else exu.LinearSolverType.EXUdense)

    wall0, cpu0 = time.perf_counter(), time.process_time()
    success = mbs.SolveDynamic(settings,
                               solverType=exu.DynamicSolverType.GeneralizedAlpha)
    cpu_time, wall_time = time.process_time() - cpu0, time.perf_counter() - wall0

    it = mbs.sys["dynamicSolver"].it
    if not success or abs(float(it.currentTime) - t_end) > 1e-9 * t_end:
        raise RuntimeError(
            f"Exudyn's generalized-alpha stopped at t = {float(it.currentTime):.6g} s "
            f"of {t_end:g} s (n_elements={n}, h={h:g}, newton={newton})")
    data = np.asarray(mbs.GetSensorStoredData(sensor))
    return {
        "cpu_time": cpu_time,
        "wall_time": wall_time,
        "t": data[:, 0].copy(),
        "tip": data[:, 1:3].copy(),
        "steps": n_steps,
        "newton_iterations": int(it.newtonStepsCount),
        "jacobian_evaluations": int(it.newtonJacobiCount),
        "n_dof": _NODE_DOF * (n + 1),
        "exudyn_version": str(exu.__version__),
    }
