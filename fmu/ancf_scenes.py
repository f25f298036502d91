"""The ancf_core drive scenes as `StepModel`s: their drive is the FMU input.

This module owns the input-driven formulations of the FMU scenes and their variable
tables; it does not own the generalized-alpha step (``ancf_core.solvers.integrators.
step_codegen.build_step_functions``, used unchanged), the FMU machinery (`fmu.package`)
or the native runs (`fmu.native`).

Design choices
--------------
*Shaft frame.* ``helicoseir`` and ``rotating_strip`` are written in the frame turning
with the shaft (hub) at the input rate omega = u: the drive point is fixed there (the
crank point (attachment_radius, 0, 0), the hub clamp), so the constraint is constant and
the mass matrix too; the frame adds the centrifugal and Coriolis forces
omega^2 M P q - 2 omega M J v (`ancf_core.model.rotating_frame`). The input is held
constant over a communication step (fmpy's zero-order hold), so the Euler force
-(d omega/dt) M J q vanishes inside steps; at an input change the shaft speed jumps and
``reinit`` keeps the *inertial* velocity of the free coordinates continuous,
v_rel -= (delta omega) e_z x e for every nodal vector e (positions and slopes), then
makes the accelerations consistent (a = abar = M^-1 f). The shaft angle theta
(theta' = omega, exact under the hold) and the rate the relative velocities refer to
are two extra state entries after the generalized-alpha state [q, v, a, abar].

*Tunable parameters* enter the same symbolic force: stiffnesses scale the element
parameter rows, a density (mass per length) scale s multiplies M, gravity and the frame
forces; the step solves M_ref a = f / s, so M stays the constant build-time matrix.
Damping: Kelvin-Voigt retardation time ``eta`` (helicoseir), modal damping ratios of a
Rayleigh damping whose two reference frequencies scale as sqrt(E / density)
(rotating_strip; exact: the modes are those of the unstressed reference state, K ∝ E,
M ∝ density). Mesh size, crank radius and lengths are build options.

*Drive reaction.* The support force on the chain is R = s M a - F on the held
coordinates (``Model.constraint_forces``), in shaft-frame components; the torque the
shaft delivers about the axis is the virtual work of a rotation of the held nodal
vectors, sum (e_z x e) . R (for the chain's pin: (r_top x R)_z = a R_y).

References
----------
M. Arnold, O. Bruls, Multibody Syst. Dyn. 18 (2007) 185 (generalized-alpha, a / abar
form); H. Goldstein, Classical Mechanics, sec. 4.10 (forces in a rotating frame).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp

from ancf_core.model.assembly import jacobian_by_forward
from fmu.step_model import Quantity, StepModel

__all__ = [
    "helicoseir_step_model",
    "rotating_strip_step_model",
    "BUILD_TAG",
    "parse_build_options",
]

# The build options travel in the modelDescription description after this tag, so that
# ``ancf fmu check`` can rebuild the native run of the same scene (fmu.native).
BUILD_TAG = "build options:"


def describe(text: str, options: Mapping[str, float]) -> str:
    """Return a description line that records the build options (see BUILD_TAG)."""
    opts = " ".join(f"{k}={float(v)!r}" for k, v in sorted(options.items()))
    return f"{text}; {BUILD_TAG} {opts}"


def parse_build_options(description: str) -> dict[str, float]:
    """Return the build options recorded by `describe` ({} if there are none).

    Examples
    --------
    >>> parse_build_options(describe("chain", {"n_elements": 4}))
    {'n_elements': 4.0}
    """
    _, sep, rest = (description or "").partition(BUILD_TAG)
    if not sep:
        return {}
    out: dict[str, float] = {}
    for item in rest.split():
        name, _, value = item.partition("=")
        out[name] = float(value)
    return out


def _dm(A: Any) -> ca.DM:
    """Return a sparse matrix as a CasADi DM in canonical CSC (sorted rows)."""
    A = sp.csc_matrix(A, dtype=float, copy=True)
    A.sum_duplicates()
    A.sort_indices()
    return ca.DM(A)


def cross_z_matrix(components: np.ndarray) -> sp.csc_matrix:
    """Return J: e_z x (.) applied to every nodal vector of full coordinates.

    Parameters
    ----------
    components : (n,) int ndarray -- Cartesian component of each coordinate, -1 for
        scalars (``np.tile(element.vector_components(), n_nodes)``)
    """
    n = components.size
    ix, iy = np.flatnonzero(components == 0), np.flatnonzero(components == 1)
    rows = np.r_[ix, iy]
    cols = np.r_[iy, ix]
    vals = np.r_[-np.ones(ix.size), np.ones(iy.size)]
    return sp.csc_matrix((vals, (rows, cols)), shape=(n, n))


@dataclass(frozen=True)
class _Pieces:
    """Symbolic pieces a scene's output table is written in (all MX)."""

    qf: ca.MX  # full coordinates, shaft frame [m, 1]
    vf: ca.MX  # full relative rates
    af: ca.MX  # full accelerations
    R: ca.MX  # support force on the held coordinates (full vector, zero elsewhere)
    torque: ca.MX  # torque the shaft delivers about the axis [N m]
    theta: ca.MX  # shaft angle [rad]
    omega: ca.MX  # shaft speed [rad/s]
    p: ca.MX  # parameter vector


def _frame_driven_step_model(
    *,
    model: Any,
    kernel_force: Callable[[ca.MX, ca.MX, ca.MX], tuple[ca.MX, ca.MX, ca.MX]],
    rest_force: Callable[[ca.MX, ca.MX, ca.MX, ca.MX], ca.MX],
    mass_scale: Callable[[ca.MX], ca.MX],
    outputs: Callable[[_Pieces], list[ca.MX]],
    name: str,
    description: str,
    inputs: tuple[Quantity, ...],
    parameters: tuple[Quantity, ...],
    output_table: tuple[Quantity, ...],
    rho_inf: float,
    newton_iterations: int,
    max_step: float,
    newton_tolerance: float,
    build_options: Mapping[str, float],
    stop_time: float = 2.0,
) -> StepModel:
    """Build the StepModel of an ancf_core Model written in a frame spinning at u.

    The applied force on the full coordinates at the true mass is
    ``kernel_force(qf, vf, p)[0] + rest_force(qf, vf, p, omega)``: the element-kernel
    part (elastic, strain-rate damping) comes with its tangent on the free coordinates
    (-dF/dq, -dF/dv) from the mapped element tangent kernels, the rest (gravity, frame
    forces, Rayleigh damping: linear) is differentiated by AD of its small graph; with
    build option ``kernel_tangent=0`` Newton differentiates the whole force graph
    instead (the old route, kept for reports/bench_fmu.py). ``mass_scale(p)`` is the
    factor s with M = s M_ref.
    """
    elim = model.elim
    if elim.has_motion:
        raise ValueError("a frame-driven model must hold its supports still")
    n, nf = elim.n, model.n_dof
    free, fixed = elim.free, elim.fixed
    Bf = _dm(sp.csc_matrix((np.ones(nf), (free, np.arange(nf))), shape=(n, nf)))
    Bp = _dm(
        sp.csc_matrix(
            (np.ones(fixed.size), (fixed, np.arange(fixed.size))), (n, fixed.size)
        )
    )
    q_held = ca.mtimes(Bp, ca.DM(elim.fixed_reference))
    comp = np.tile(model.element.vector_components(), model.mesh.n_nodes)
    J = _dm(cross_z_matrix(comp))
    M_full = _dm(model.M_full)
    n_p = len(parameters)

    q, v, a = ca.MX.sym("q", nf), ca.MX.sym("v", nf), ca.MX.sym("a", nf)
    t, p, u = ca.MX.sym("t"), ca.MX.sym("p", n_p), ca.MX.sym("u", 1)
    qf = ca.mtimes(Bf, q) + q_held
    vf = ca.mtimes(Bf, v)
    F_k, K_k, C_k = kernel_force(qf, vf, p)
    F_r = rest_force(qf, vf, p, u[0])
    F = F_k + F_r
    f5 = ca.Function(
        "f",
        [q, v, t, p, u],
        [ca.mtimes(Bf.T, F) / mass_scale(p)],
        ["q", "v", "t", "p", "u"],
        ["f"],
    )
    tangent = None
    if build_options.get("kernel_tangent", 1.0):
        fr = ca.mtimes(Bf.T, F_r)
        K = (K_k - ca.jacobian(fr, q)) / mass_scale(p)
        C = (C_k - ca.jacobian(fr, v)) / mass_scale(p)
        tangent = ca.Function("tangent", [q, v, t, p, u], [K, C])
    q0 = np.asarray(model.q_ref, dtype=float)[free]
    fns = build_step_functions_checked(
        f5,
        model.M,
        q0=q0,
        rho_inf=rho_inf,
        newton_iterations=newton_iterations,
        tangent_fn=tangent,
    )

    # outputs as a function of (q, v, a, theta, p, u)
    theta = ca.MX.sym("theta")
    af = ca.mtimes(Bf, a)
    R_all = mass_scale(p) * ca.mtimes(M_full, af) - F
    held = np.zeros(n)
    held[fixed] = 1.0
    R = R_all * ca.DM(held)
    torque = ca.dot(ca.mtimes(J, qf), R)
    ys = outputs(_Pieces(qf, vf, af, R, torque, theta, u[0], p))
    if len(ys) != len(output_table):
        raise ValueError(
            f"{len(ys)} output expressions for {len(output_table)} outputs"
        )
    y_fn = ca.Function("y_of", [q, v, a, theta, p, u], [ca.vertcat(*ys)])

    nx = 4 * nf + 2
    x = ca.MX.sym("x", nx)
    h = ca.MX.sym("h")
    xg, th, w_ref = x[: 4 * nf], x[4 * nf], x[4 * nf + 1]
    qs, vs, as_ = xg[:nf], xg[nf : 2 * nf], xg[2 * nf : 3 * nf]

    init_fn = ca.Function(
        "init",
        [u, p, t],
        [ca.vertcat(fns.init(u, p, t), 0.0, u)],
        ["u", "p", "t"],
        ["x0"],
    )
    xg1, _, res, floor = fns.step(xg, u, p, t, h)
    th1 = th + h * u[0]  # exact under the zero-order hold
    q1, v1, a1 = xg1[:nf], xg1[nf : 2 * nf], xg1[2 * nf : 3 * nf]
    step_fn = ca.Function(
        "step",
        [x, u, p, t, h],
        [ca.vertcat(xg1, th1, w_ref), y_fn(q1, v1, a1, th1, p, u), res, floor],
        ["x", "u", "p", "t", "h"],
        ["x_next", "y", "res_norm", "res_floor"],
    )
    output_fn = ca.Function(
        "output",
        [x, u, p, t],
        [y_fn(qs, vs, as_, th, p, u)],
        ["x", "u", "p", "t"],
        ["y"],
    )
    # inertial velocity continuous across a jump of the frame rate: v_rel -= dw J e
    dw = u[0] - w_ref
    qf_s = ca.mtimes(Bf, qs) + q_held
    v_new = vs - dw * ca.mtimes(Bf.T, ca.mtimes(J, qf_s))
    xg_new = fns.reinit(ca.vertcat(qs, v_new, xg[2 * nf :]), u, p, t)
    reinit_fn = ca.Function(
        "reinit",
        [x, u, p, t],
        [ca.vertcat(xg_new, th, u)],
        ["x", "u", "p", "t"],
        ["x_reinit"],
    )
    return StepModel(
        name=name,
        init_fn=init_fn,
        step_fn=step_fn,
        output_fn=output_fn,
        reinit_fn=reinit_fn,
        inputs=inputs,
        parameters=parameters,
        outputs=output_table,
        max_step=max_step,
        newton_tolerance=newton_tolerance,
        description=describe(description, build_options),
        stop_time=stop_time,
        communication_step=1e-2,
        build_options=tuple(sorted((k, float(v)) for k, v in build_options.items())),
    )


def build_step_functions_checked(
    f5: ca.Function,
    M: Any,
    *,
    q0: np.ndarray,
    rho_inf: float,
    newton_iterations: int,
    tangent_fn: ca.Function | None = None,
) -> Any:
    """Call ancf_core's generalized-alpha step builder (unrolled Newton, QR solves)."""
    from ancf_core.solvers.integrators.step_codegen import build_step_functions

    return build_step_functions(
        f5,
        M,
        1,
        q0=q0,
        v0=np.zeros_like(q0),
        rho_inf=rho_inf,
        newton_iterations=newton_iterations,
        solver="newton",
        tangent_fn=tangent_fn,
    )


def _param_rows(mesh: Any, scales: Mapping[str, ca.MX]) -> ca.MX:
    """Return the element parameter matrix (n_params, n_el) with rows scaled."""
    ref = np.asarray(mesh.params, dtype=float).T
    rows = []
    for k, pname in enumerate(mesh.element.param_names):
        row = ca.DM(ref[k : k + 1, :])
        rows.append(row * scales[pname] if pname in scales else ca.MX(row))
    return ca.vertcat(*rows)


def _scatter(mesh: Any) -> ca.DM:
    rows = mesh.element_dofs.ravel()
    return _dm(
        sp.csc_matrix(
            (np.ones(rows.size), (rows, np.arange(rows.size))),
            shape=(mesh.n_coordinates, rows.size),
        )
    )


def _gather(mesh: Any, vec: ca.MX) -> ca.MX:
    n_el, n_dof = mesh.element_dofs.shape
    return ca.reshape(vec[mesh.element_dofs.ravel().tolist()], n_dof, n_el)


def _elastic_force(mesh: Any, assembler: Any, qf: ca.MX, P: ca.MX) -> ca.MX:
    """Return -Q(q; P) on the full coordinates (the model's mapped element kernel)."""
    return -assembler.symbolic_force(qf, P)


def _viscous_force(mesh: Any, qf: ca.MX, vf: ca.MX, P: ca.MX) -> ca.MX:
    """Return -D_v(q; P) v, Kelvin-Voigt with eta = 1 s (as KelvinVoigtDamping).

    Evaluated here because KelvinVoigtDamping bakes in its numeric element parameters
    (the FMU tunes EA, EI), and as -sum c J^T (J v) by directional derivatives instead
    of the dense D_v = sum c J^T J of ``viscous_kernel``: the same force, but Newton's
    tangent (18 forward directions of the kernel) is 63k instead of 330k lines of C.
    """
    n_el, n_dof = mesh.element_dofs.shape
    el = mesh.element
    e, ve, pe = (
        ca.SX.sym("e", n_dof),
        ca.SX.sym("ve", n_dof),
        ca.SX.sym("p", el.n_params),
    )
    fv = ca.SX.zeros(n_dof)
    for strain, c in el.strain_terms(e, pe):
        rate = ca.jtimes(strain, e, ve)
        fv -= c * ca.jtimes(strain, e, rate, True)
    fe = ca.Function("Fv", [e, ve, pe], [fv])
    Fe = fe.map(n_el, "serial")(_gather(mesh, qf), _gather(mesh, vf), P)
    return ca.mtimes(_scatter(mesh), ca.vec(Fe))


def _element_matrix_sum(mesh: Any, free: np.ndarray, Ke: ca.MX) -> ca.MX:
    """Return sum_e B_e^T K_e B_e on the free coordinates (sparse MX, nf x nf).

    ``Ke`` (n_dof, n_dof * n_el) holds the element matrices side by side, as a mapped
    SX kernel returns them; the scatter is one constant sparse matrix on vec(Ke) (as
    ``Model.tangent_function``), so the generated C holds the kernel once.
    """
    dofs = mesh.element_dofs
    n_el, n_dof = dofs.shape
    n, nf = mesh.n_coordinates, free.size
    k = np.arange(n_dof * n_dof * n_el)
    i, j, e = k % n_dof, (k // n_dof) % n_dof, k // (n_dof * n_dof)
    local = np.full(n, -1)
    local[free] = np.arange(nf)
    r, c = local[dofs[e, i]], local[dofs[e, j]]
    keep = (r >= 0) & (c >= 0)
    key = c[keep].astype(np.int64) * nf + r[keep]  # CSC (column-major) order
    uniq, slot = np.unique(key, return_inverse=True)
    S = _dm(sp.csc_matrix((np.ones(slot.size), (slot, k[keep])), (uniq.size, k.size)))
    pattern = ca.Sparsity.triplet(nf, nf, (uniq % nf).tolist(), (uniq // nf).tolist())
    return ca.MX(pattern, ca.mtimes(S, ca.vec(Ke)))


def _elastic_tangent(mesh: Any, free: np.ndarray, qf: ca.MX, P: ca.MX) -> ca.MX:
    """Return dQ/dq on the free coordinates from the mapped element tangents."""
    n_el = mesh.element_dofs.shape[0]
    tangent = jacobian_by_forward(mesh.element.kernels.force, (0,))
    Ke = tangent.map(n_el, "serial")(_gather(mesh, qf), P)
    return _element_matrix_sum(mesh, free, Ke)


def _viscous_tangent(
    mesh: Any, free: np.ndarray, qf: ca.MX, vf: ca.MX, P: ca.MX
) -> tuple[ca.MX, ca.MX]:
    """Return (-dF_v/dq, -dF_v/dv) of `_viscous_force` on the free coordinates.

    Element-level AD of the same SX expression, mapped: the generated C holds the
    element force's directional derivative instead of the derivative of the mapped
    force graph.
    """
    n_el, n_dof = mesh.element_dofs.shape
    el = mesh.element
    e, ve = ca.SX.sym("e", n_dof), ca.SX.sym("ve", n_dof)
    pe = ca.SX.sym("p", el.n_params)
    fv = ca.SX.zeros(n_dof)
    for strain, c in el.strain_terms(e, pe):
        rate = ca.jtimes(strain, e, ve)
        fv -= c * ca.jtimes(strain, e, rate, True)
    tangent = jacobian_by_forward(ca.Function("Fv", [e, ve, pe], [fv]), (0, 1))
    dfv_de, dfv_dve = tangent.map(n_el, "serial")(
        _gather(mesh, qf), _gather(mesh, vf), P
    )
    return (
        -_element_matrix_sum(mesh, free, dfv_de),
        -_element_matrix_sum(mesh, free, dfv_dve),
    )


def _frame_matrices(model: Any) -> tuple[ca.DM, ca.DM]:
    """Return (M P, M J) of the rotating frame about z (as RotatingFrameForces)."""
    from ancf_core.model.rotating_frame import RotatingFrameForces

    frame = RotatingFrameForces(model.mesh, model.M_full, 1.0, axis=2)
    zero = np.zeros(model.elim.n)
    K, C = frame.jacobians(zero, zero, 0.0)  # (-MP, 2 MJ) at omega = 1, omega' = 0
    return _dm(-K), _dm(0.5 * C)


def _check_int(name: str, value: float, lo: int, hi: int) -> int:
    if not (float(value).is_integer() and lo <= value <= hi):
        raise ValueError(f"{name}={value!r} must be an integer in [{lo}, {hi}]")
    return int(value)


def _check_range(name: str, value: float, lo: float, hi: float) -> float:
    value = float(value)
    if not (np.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{name}={value!r} must lie in [{lo}, {hi}]")
    return value


def _split_options(
    scene: str, options: Mapping[str, float], allowed: Mapping[str, float]
) -> dict[str, float]:
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise ValueError(
            f"scene {scene!r} has no build option {unknown[0]!r} "
            f"(allowed: {', '.join(sorted(allowed))})"
        )
    return {**allowed, **{k: float(v) for k, v in options.items()}}


# --------------------------------------------------------------------- helicoseir
HELICOSEIR_OPTIONS: dict[str, float] = {
    "n_elements": 4.0,  # [1] small: builds and compiles in seconds
    "length": 1.0,  # [m]
    "attachment_radius": 0.01,  # [m] crank radius
    "EA": 1e4,  # [N] start values of the tunable parameters ...
    "EI": 1e-3,  # [N m2]
    "mu": 1.0,  # [kg/m]
    "gravity": 9.81,  # [m/s2]
    "eta": 0.02,  # [s]
    "omega": 4.7,  # [rad/s] shaft speed of the native comparison (ancf fmu check)
    "rho_inf": 0.8,  # [1] as `ancf simulate`
    "newton_iterations": 4.0,
    "max_step": 1e-3,  # [s]
    "kernel_tangent": 1.0,  # 1: Newton on the element tangent kernels, 0: AD of f
    "torque_input": 0.0,  # 1: input drive_torque, the shaft's speed a state
    "shaft_inertia": 0.05,  # [kg m2] start value (torque_input=1 only)
}


def helicoseir_step_model(options: Mapping[str, float] | None = None) -> StepModel:
    """Build the helicoseir chain FMU scene: shaft speed in, free end and torque out.

    The chain of ``n_elements`` Cable3D elements in the shaft frame (module docstring),
    the native twin being ``ancf simulate helicoseir --set model=3d_rotating``. Input
    ``shaft_speed`` [rad/s]; outputs the free end in the inertial frame, its distance
    from the axis, the shaft angle, the support force (inertial components) and the
    torque the shaft delivers, ``shaft_torque`` [N m].

    Parameters
    ----------
    options : mapping, optional
        Build options (`HELICOSEIR_OPTIONS`): mesh, geometry, start values of the
        tunable EA, EI, mu, gravity, eta, the integrator's rho_inf and Newton
        iterations, the default max_step; ``torque_input=1`` builds the variant driven
        by a torque (see `torque_driven`).

    Returns
    -------
    StepModel

    Raises
    ------
    ValueError
        On an unknown or out-of-range option.
    """
    from ancf_core.elements.cable3d import Cable3D
    from ancf_core.model.constraints import NodeConstraint
    from ancf_core.model.loads import gravity_vector
    from ancf_core.model.mesh import Segment, line_mesh
    from ancf_core.model.model import Model

    o = _split_options("helicoseir", options or {}, HELICOSEIR_OPTIONS)
    torque_input = _check_int("torque_input", o["torque_input"], 0, 1)
    shaft_inertia = _check_range("shaft_inertia", o["shaft_inertia"], 1e-300, np.inf)
    n_el = _check_int("n_elements", o["n_elements"], 1, 64)
    _check_int("kernel_tangent", o["kernel_tangent"], 0, 1)
    newton = _check_int("newton_iterations", o["newton_iterations"], 1, 50)
    rho_inf = _check_range("rho_inf", o["rho_inf"], 0.0, 1.0)
    for k in ("length", "EA", "EI", "mu", "max_step"):
        _check_range(k, o[k], 1e-300, np.inf)
    for k in ("attachment_radius", "gravity", "eta"):
        _check_range(k, o[k], 0.0, np.inf)
    a = o["attachment_radius"]
    EA0, EI0, mu0, g0, eta0 = (o[k] for k in ("EA", "EI", "mu", "gravity", "eta"))
    element = Cable3D()
    mesh = line_mesh(
        element,
        [Segment(o["length"], n_el, {"EA": EA0, "EI": EI0}, mu0)],
        origin=(a, 0.0, 0.0),
        direction=(0.0, 0.0, -1.0),
    )
    model = Model(mesh, [NodeConstraint(0, "pinned")], compiled=False)
    MP, MJ = _frame_matrices(model)
    Fg_unit = ca.DM(gravity_vector(mesh, np.array([0.0, 0.0, -1.0]), []))

    def mass_scale(p: ca.MX) -> ca.MX:
        return p[2] / mu0

    free = model.elim.free

    def kernel_force(qf: ca.MX, vf: ca.MX, p: ca.MX) -> tuple[ca.MX, ca.MX, ca.MX]:
        eta = p[4]
        P = _param_rows(mesh, {"EA": p[0] / EA0, "EI": p[1] / EI0})
        F = _elastic_force(mesh, model.assembler, qf, P) + eta * _viscous_force(
            mesh, qf, vf, P
        )
        Kv, Cv = _viscous_tangent(mesh, free, qf, vf, P)
        return F, _elastic_tangent(mesh, free, qf, P) + eta * Kv, eta * Cv

    def rest_force(qf: ca.MX, vf: ca.MX, p: ca.MX, w: ca.MX) -> ca.MX:
        s, g = p[2] / mu0, p[3]
        frame = w * w * ca.mtimes(MP, qf) - 2 * w * ca.mtimes(MJ, vf)
        return s * g * Fg_unit + s * frame

    end = mesh.node_dofs(n_el)[:3]

    def outputs(pc: _Pieces) -> list[ca.MX]:
        c, s_ = ca.cos(pc.theta), ca.sin(pc.theta)
        x, y, z = (pc.qf[int(i)] for i in end)
        top = mesh.node_dofs(0)[:3]
        Fx, Fy, Fz = (pc.R[int(i)] for i in top)
        return [
            c * x - s_ * y,
            s_ * x + c * y,
            z,
            ca.sqrt(x * x + y * y),
            pc.torque,
            pc.theta,
            c * Fx - s_ * Fy,
            s_ * Fx + c * Fy,
            Fz,
        ]

    inputs = (
        Quantity(
            "shaft_speed",
            "rad/s",
            "angular speed of the shaft about z",
            0.0,
            min=-1e3,
            max=1e3,
        ),
    )
    parameters = (
        Quantity("EA", "N", "axial stiffness", EA0, min=1e-12),
        Quantity("EI", "N.m2", "bending stiffness", EI0, min=1e-15),
        Quantity("mu", "kg/m", "mass per length", mu0, min=1e-12),
        Quantity("gravity", "m/s2", "gravitational acceleration along -z", g0, min=0.0),
        Quantity("eta", "s", "Kelvin-Voigt retardation time", eta0, min=0.0),
    )
    out_table = (
        Quantity("free_end_x", "m", "free end x, inertial frame"),
        Quantity("free_end_y", "m", "free end y, inertial frame"),
        Quantity("free_end_z", "m", "free end z (vertical, up)"),
        Quantity("free_end_radius", "m", "distance of the free end from the axis"),
        Quantity(
            "shaft_torque", "N.m", "torque the shaft delivers to the chain about z"
        ),
        Quantity("shaft_angle", "rad", "shaft angle (integral of shaft_speed)"),
        Quantity(
            "top_force_x", "N", "force of the attachment on the chain, inertial x"
        ),
        Quantity(
            "top_force_y", "N", "force of the attachment on the chain, inertial y"
        ),
        Quantity("top_force_z", "N", "force of the attachment on the chain, z"),
    )
    sm = _frame_driven_step_model(
        model=model,
        kernel_force=kernel_force,
        rest_force=rest_force,
        mass_scale=mass_scale,
        outputs=outputs,
        name="helicoseir",
        description=f"Helicoseir chain, {n_el} Cable3D elements in the shaft frame, "
        "generalized-alpha",
        inputs=inputs,
        parameters=parameters,
        output_table=out_table,
        rho_inf=rho_inf,
        newton_iterations=newton,
        max_step=o["max_step"],
        # residual ||M a - f / s||_inf [N]: forces O(mu g L) ~ 10 N with axial forces
        # EA strain, round-off ~1e-12 N; 1e-7 N is far below what the outputs resolve.
        newton_tolerance=1e-7,
        build_options=o,
    )
    return torque_driven(sm, shaft_inertia) if torque_input else sm


def torque_driven(sm: StepModel, shaft_inertia: float) -> StepModel:
    """Return the variant of a speed-driven frame scene driven by a torque on the shaft.

    The shaft (inertia J_s, tunable parameter ``shaft_inertia``) becomes a state: its
    speed is the last state entry (the frame rate), J_s omega' = T_in - T_chain with
    T_chain the chain's ``shaft_torque`` at the start of each substep. Staggered, first
    order in the coupling: per substep omega_{n+1} = omega_n + h (T_in - T_chain) / J_s
    (explicit), the speed model's reinit at omega_{n+1} (inertial velocities kept,
    accelerations consistent), then the speed model's step at omega_{n+1}. Stable while
    J_s exceeds the tiny inertia the crank point itself carries (its share of the
    consistent mass times a^2). Input ``drive_torque`` [N m]; the shaft speed and the
    parameter are added to the outputs and parameters; starts at rest.
    """
    nx, n_p = sm.nx, sm.np
    i_torque = [q.name for q in sm.outputs].index("shaft_torque")
    x, u, t, h = ca.MX.sym("x", nx), ca.MX.sym("u", 1), ca.MX.sym("t"), ca.MX.sym("h")
    p = ca.MX.sym("p", n_p + 1)
    ps, Js = p[:n_p], p[n_p]
    w = x[nx - 1]
    init_fn = ca.Function(
        "init", [u, p, t], [sm.init_fn(0.0, ps, t)], ["u", "p", "t"], ["x0"]
    )
    tau = sm.output_fn(x, w, ps, t)[i_torque]
    w1 = w + h * (u[0] - tau) / Js
    x_mid = sm.reinit_fn(x, w1, ps, t)
    x1, y1, res, floor = sm.step_fn(x_mid, w1, ps, t, h)
    step_fn = ca.Function(
        "step",
        [x, u, p, t, h],
        [x1, ca.vertcat(y1, w1), res, floor],
        ["x", "u", "p", "t", "h"],
        ["x_next", "y", "res_norm", "res_floor"],
    )
    output_fn = ca.Function(
        "output",
        [x, u, p, t],
        [ca.vertcat(sm.output_fn(x, w, ps, t), w)],
        ["x", "u", "p", "t"],
        ["y"],
    )
    reinit_fn = ca.Function(
        "reinit",
        [x, u, p, t],
        [sm.reinit_fn(x, w, ps, t)],
        ["x", "u", "p", "t"],
        ["x_reinit"],
    )
    return StepModel(
        name=f"{sm.name}_torque",
        init_fn=init_fn,
        step_fn=step_fn,
        output_fn=output_fn,
        reinit_fn=reinit_fn,
        inputs=(
            Quantity("drive_torque", "N.m", "torque applied to the shaft about z", 0.0),
        ),
        parameters=(
            *sm.parameters,
            Quantity(
                "shaft_inertia",
                "kg.m2",
                "shaft inertia about z",
                shaft_inertia,
                min=1e-12,
            ),
        ),
        outputs=(
            *sm.outputs,
            Quantity("shaft_speed", "rad/s", "angular speed of the shaft"),
        ),
        max_step=sm.max_step,
        newton_tolerance=sm.newton_tolerance,
        description=sm.description.replace("shaft frame", "shaft frame, torque input"),
        stop_time=sm.stop_time,
        communication_step=sm.communication_step,
        build_options=sm.build_options,
    )


# ----------------------------------------------------------------- rotating strip
ROTATING_STRIP_OPTIONS: dict[str, float] = {
    "n_elements": 4.0,
    "length": 0.7,  # [m]
    "width": 0.015,  # [m]
    "thickness": 1e-4,  # [m]
    "nu": 0.3,  # [1]
    "hub_radius": 0.02,  # [m]
    "edgewise": 1.0,  # 1: width vertical (scene's 'edgewise'), 0: 'flatwise'
    "E": 1e7,  # [Pa] start values of the tunable parameters ...
    "density": 750.0,  # [kg/m3]
    "gravity": 9.81,  # [m/s2]
    "zeta1": 0.02,  # [1]
    "zeta2": 0.02,  # [1]
    "omega": 5 * 2 * np.pi / 60,  # [rad/s] hub speed of the native comparison
    "rho_inf": 0.8,
    "newton_iterations": 4.0,
    "max_step": 1e-3,
    "kernel_tangent": 1.0,  # 1: Newton on the element tangent kernels, 0: AD of f
}


def rotating_strip_step_model(options: Mapping[str, float] | None = None) -> StepModel:
    """Build the rotating paper strip FMU scene: hub speed in, tip and hub torque out.

    The native scene (``ancf_core.scenes.rotating_strip``) is already written in the hub
    frame; here its rate is the input ``hub_speed`` [rad/s] (module docstring). Tunable
    E, density, gravity and the Rayleigh damping ratios zeta1, zeta2 of the first two
    modes (alpha, beta from eq. 4 of the paper with the build-time frequencies scaled by
    sqrt(E / E_ref * density_ref / density)).

    Returns
    -------
    StepModel

    Raises
    ------
    ValueError
        On an unknown or out-of-range option.
    """
    from ancf_core.elements.beam3d import Beam3D
    from ancf_core.model.constraints import NodeConstraint
    from ancf_core.model.loads import gravity_vector
    from ancf_core.model.mesh import Segment, line_mesh
    from ancf_core.model.model import Model
    from ancf_core.scenes.rotating_strip import section_properties
    from ancf_core.solvers.modal import solve_modes

    o = _split_options("rotating_strip", options or {}, ROTATING_STRIP_OPTIONS)
    n_el = _check_int("n_elements", o["n_elements"], 1, 64)
    _check_int("kernel_tangent", o["kernel_tangent"], 0, 1)
    newton = _check_int("newton_iterations", o["newton_iterations"], 1, 50)
    edgewise = _check_int("edgewise", o["edgewise"], 0, 1)
    rho_inf = _check_range("rho_inf", o["rho_inf"], 0.0, 1.0)
    for k in ("length", "width", "thickness", "E", "density", "max_step"):
        _check_range(k, o[k], 1e-300, np.inf)
    for k in ("hub_radius", "gravity", "zeta1", "zeta2", "nu"):
        _check_range(k, o[k], 0.0, np.inf)
    E0, rho0, g0 = o["E"], o["density"], o["gravity"]
    EA, EI_weak, EI_strong, GJ, rho_ip = section_properties(
        o["width"], o["thickness"], E0, o["nu"], rho0
    )
    EI2, EI3 = (EI_weak, EI_strong) if edgewise else (EI_strong, EI_weak)
    element = Beam3D(t0=(1.0, 0.0, 0.0), n0=(0.0, 0.0, 1.0))
    props = {"EA": EA, "EI2": EI2, "EI3": EI3, "GJ": GJ, "rhoIp": rho_ip}
    mesh = line_mesh(
        element,
        [Segment(o["length"], n_el, props, rho0 * o["width"] * o["thickness"])],
        origin=(o["hub_radius"], 0.0, 0.0),
        direction=(1.0, 0.0, 0.0),
    )
    model = Model(mesh, [NodeConstraint(0, "clamped")], compiled=False)
    w1, w2 = solve_modes(model, count=2).omega  # unstressed reference: scale exactly
    MP, MJ = _frame_matrices(model)
    M_full = _dm(model.M_full)
    K0 = _dm(model.tangent_full(model.q_ref))
    Fg_unit = ca.DM(gravity_vector(mesh, np.array([0.0, 0.0, -1.0]), []))

    def mass_scale(p: ca.MX) -> ca.MX:
        return p[1] / rho0

    free = model.elim.free

    def kernel_force(qf: ca.MX, vf: ca.MX, p: ca.MX) -> tuple[ca.MX, ca.MX, ca.MX]:
        sE, s = p[0] / E0, p[1] / rho0
        P = _param_rows(mesh, {"EA": sE, "EI2": sE, "EI3": sE, "GJ": sE, "rhoIp": s})
        K = _elastic_tangent(mesh, free, qf, P)
        return _elastic_force(mesh, model.assembler, qf, P), K, ca.MX(*K.shape)

    def rest_force(qf: ca.MX, vf: ca.MX, p: ca.MX, w: ca.MX) -> ca.MX:
        E, rho, g, z1, z2 = (p[i] for i in range(5))
        sE, s = E / E0, rho / rho0
        r = ca.sqrt(sE / s)
        W1, W2 = w1 * r, w2 * r  # as ancf_core.model.damping.rayleigh_coefficients
        den = W2**2 - W1**2
        alpha = 2.0 * W1 * W2 * (z1 * W2 - z2 * W1) / den
        beta = 2.0 * (z2 * W2 - z1 * W1) / den
        D_v = alpha * s * ca.mtimes(M_full, vf) + beta * sE * ca.mtimes(K0, vf)
        frame = w * w * ca.mtimes(MP, qf) - 2 * w * ca.mtimes(MJ, vf)
        return s * g * Fg_unit + s * frame - D_v

    tip = mesh.node_dofs(n_el)

    def outputs(pc: _Pieces) -> list[ca.MX]:
        c, s_ = ca.cos(pc.theta), ca.sin(pc.theta)
        x, y, z = (pc.qf[int(i)] for i in tip[:3])
        return [
            x,
            y,
            z,
            pc.qf[int(tip[6])],
            c * x - s_ * y,
            s_ * x + c * y,
            pc.theta,
            pc.torque,
        ]

    inputs = (
        Quantity(
            "hub_speed",
            "rad/s",
            "angular speed of the hub about z",
            0.0,
            min=-1e3,
            max=1e3,
        ),
    )
    parameters = (
        Quantity("E", "Pa", "Young's modulus", E0, min=1e-12),
        Quantity("density", "kg/m3", "mass density", rho0, min=1e-12),
        Quantity("gravity", "m/s2", "gravitational acceleration along -z", g0, min=0.0),
        Quantity(
            "zeta1", "1", "damping ratio of mode 1 (Rayleigh)", o["zeta1"], min=0.0
        ),
        Quantity(
            "zeta2", "1", "damping ratio of mode 2 (Rayleigh)", o["zeta2"], min=0.0
        ),
    )
    out_table = (
        Quantity("tip_x", "m", "tip x in the hub frame (radial)"),
        Quantity("tip_y", "m", "tip y in the hub frame (tangential)"),
        Quantity("tip_z", "m", "tip z (vertical, up)"),
        Quantity("tip_twist", "rad", "twist angle of the tip section"),
        Quantity("tip_x_inertial", "m", "tip x in the inertial frame"),
        Quantity("tip_y_inertial", "m", "tip y in the inertial frame"),
        Quantity("hub_angle", "rad", "hub angle (integral of hub_speed)"),
        Quantity("hub_torque", "N.m", "torque the hub delivers to the strip about z"),
    )
    return _frame_driven_step_model(
        model=model,
        kernel_force=kernel_force,
        rest_force=rest_force,
        mass_scale=mass_scale,
        outputs=outputs,
        name="rotating_strip",
        description=f"Rotating paper strip, {n_el} thin Beam3D elements in the hub "
        "frame, generalized-alpha",
        inputs=inputs,
        parameters=parameters,
        output_table=out_table,
        rho_inf=rho_inf,
        newton_iterations=newton,
        max_step=o["max_step"],
        # residual [N]: the strip's forces are O(mu L g) ~ 1e-3 N (mu ~ 1e-3 kg/m);
        # round-off ~1e-15 N, 1e-9 N is far below what the outputs resolve.
        newton_tolerance=1e-9,
        build_options=o,
        # DefaultExperiment (and so the default `ancf fmu check` run): 0.5 s, because
        # the native Python Newton fails on this start at t = 0.73 s (4 elements)
        stop_time=0.5,
    )
