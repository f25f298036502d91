"""The stepped cantilever as a `StepModel` driven by a base displacement (shaker).

This module owns the input-driven formulation of ``stepped_beam`` (the ANCF model of
``ancf_core.scenes.stepped_beam``: a stiff and a thin planar Beam2D segment) and its
native twin. It does not own the generalized-alpha step (``step_codegen``) or the FMU
machinery.

Design: how a zero-order-held displacement enters
-------------------------------------------------
A held displacement jumps at every communication point; prescribing it on the clamp
would give infinite base velocity and acceleration. Instead the clamp sits on a shaker
table (mass ``base_mass`` at node 0, the clamp's x and slopes held, its y free) driven
by a stiff servo spring-damper towards the commanded displacement u:

    F_servo = k (u - y_b) - c y_b',   k = m_b (2 pi f_s)^2,  c = 2 zeta_s m_b 2 pi f_s,

with the servo bandwidth f_s (build option ``servo_frequency``, default 50 Hz, far above
the beam's first modes of a few Hz) and zeta_s = 1: the table follows steps of u
smoothly within a few ms, and ``base_force`` = F_servo [N] is what the shaker delivers
(the reaction a shaker model needs). The static servo error is the weight over k.
Rayleigh damping alpha M + beta K0 as the scene (zeta1, zeta2 of the clamped beam's
first two modes; alpha, beta follow sqrt(E) when E is tuned). Tunable: E, gravity,
zeta1, zeta2, servo_stiffness, servo_damping; the density is a build option (the table
mass does not scale with it, so M is not one scaled matrix).

The native twin (`native_stepped_beam_run`) is the same Model assembled by ancf_core
with the servo as an ``AbstractForce``, integrated by the Python generalized-alpha.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from fmu.ancf_scenes import (
    _check_int,
    _check_range,
    _dm,
    _elastic_tangent,
    _param_rows,
    _split_options,
    describe,
)
from fmu.step_model import Quantity, StepModel

__all__ = ["STEPPED_BEAM_OPTIONS", "stepped_beam_step_model", "native_stepped_beam_run"]

STEPPED_BEAM_OPTIONS: dict[str, float] = {
    "n_elements_stiff": 2.0,
    "n_elements_thin": 3.0,
    "length_stiff": 0.2,  # [m]
    "diameter_stiff": 1.4e-3,  # [m]
    "length_thin": 0.4,  # [m]
    "diameter_thin": 0.6e-3,  # [m]
    "density": 7850.0,  # [kg/m3]
    "base_mass": 0.1,  # [kg] shaker table
    "servo_frequency": 50.0,  # [Hz]
    "E": 2.06e11,  # [Pa] start values of the tunable parameters ...
    "gravity": 9.81,  # [m/s2]
    "zeta1": 0.012,  # [1]
    "zeta2": 0.0045,  # [1]
    "displacement": 1e-3,  # [m] constant command of the native comparison
    "rho_inf": 0.8,
    "newton_iterations": 3.0,
    "max_step": 1e-3,  # [s]
    "kernel_tangent": 1.0,  # 1: Newton on the element tangent kernels, 0: AD of f
}


@dataclass(frozen=True, eq=False)
class _Servo:
    """Servo spring-damper on one coordinate towards a constant command."""

    index: int
    n: int
    command: float
    stiffness: float
    damping: float

    def force(self, q: NDArray[np.float64], v: NDArray[np.float64], t: float):
        F = np.zeros(self.n)
        F[self.index] = (
            self.stiffness * (self.command - q[self.index])
            - self.damping * v[self.index]
        )
        return F

    def jacobians(self, q, v, t):
        e = sp.csc_matrix(([1.0], ([self.index], [self.index])), shape=(self.n, self.n))
        return (self.stiffness * e).tocsc(), (self.damping * e).tocsc()

    def symbolic(self, q: ca.MX, v: ca.MX, t: ca.MX) -> ca.MX:
        e = np.zeros(self.n)
        e[self.index] = 1.0
        return ca.DM(e) * (
            self.stiffness * (self.command - q[self.index])
            - self.damping * v[self.index]
        )


def _build(o: Mapping[str, float]) -> dict[str, Any]:
    """Return mesh, servo model pieces and the clamped beam's two lowest frequencies."""
    from ancf_core.elements.beam2d import Beam2D
    from ancf_core.model.constraints import NodeConstraint
    from ancf_core.model.loads import PointMass
    from ancf_core.model.mesh import Segment, line_mesh
    from ancf_core.model.model import Model
    from ancf_core.scenes.stepped_beam import _round_section
    from ancf_core.solvers.modal import solve_modes

    E0, rho = o["E"], o["density"]
    stiff = _round_section(E0, rho, o["diameter_stiff"])
    thin = _round_section(E0, rho, o["diameter_thin"])
    mesh = line_mesh(
        Beam2D(),
        [
            Segment(
                o["length_stiff"],
                int(o["n_elements_stiff"]),
                {"EA": stiff["EA"], "EI": stiff["EI"]},
                stiff["mu"],
            ),
            Segment(
                o["length_thin"],
                int(o["n_elements_thin"]),
                {"EA": thin["EA"], "EI": thin["EI"]},
                thin["mu"],
            ),
        ],
    )
    clamped = Model(mesh, [NodeConstraint(0, "clamped")], compiled=False)
    w1, w2 = solve_modes(clamped, count=2).omega
    # Beam2D node coordinates (rx, ry, drx, dry): hold rx and the slope, free ry
    table = [NodeConstraint(0, "dofs", dofs=(0, 2, 3))]
    masses = [PointMass(0, o["base_mass"])]
    ws = 2 * np.pi * o["servo_frequency"]
    return {
        "mesh": mesh,
        "constraints": table,
        "point_masses": masses,
        "w12": (w1, w2),
        "k": o["base_mass"] * ws**2,
        "c": 2.0 * o["base_mass"] * ws,
        "iy": int(mesh.node_dofs(0)[1]),
        "tip": mesh.node_dofs(mesh.n_nodes - 1)[:2],
    }


def stepped_beam_step_model(options: Mapping[str, float] | None = None) -> StepModel:
    """Build the stepped cantilever FMU scene: base displacement in, base force out.

    Returns
    -------
    StepModel

    Raises
    ------
    ValueError
        On an unknown or out-of-range option.
    """
    from ancf_core.model.loads import gravity_vector
    from ancf_core.model.model import Model

    o = _split_options("stepped_beam", options or {}, STEPPED_BEAM_OPTIONS)
    for k in ("n_elements_stiff", "n_elements_thin"):
        _check_int(k, o[k], 1, 32)
    newton = _check_int("newton_iterations", o["newton_iterations"], 1, 50)
    _check_int("kernel_tangent", o["kernel_tangent"], 0, 1)
    rho_inf = _check_range("rho_inf", o["rho_inf"], 0.0, 1.0)
    for k in (
        "length_stiff",
        "diameter_stiff",
        "length_thin",
        "diameter_thin",
        "density",
        "base_mass",
        "servo_frequency",
        "E",
        "max_step",
    ):
        _check_range(k, o[k], 1e-300, np.inf)
    for k in ("gravity", "zeta1", "zeta2"):
        _check_range(k, o[k], 0.0, np.inf)
    b = _build(o)
    mesh = b["mesh"]
    model = Model(
        mesh, b["constraints"], point_masses=b["point_masses"], compiled=False
    )
    elim = model.elim
    n, nf = elim.n, model.n_dof
    free, fixed = elim.free, elim.fixed
    Bf = _dm(sp.csc_matrix((np.ones(nf), (free, np.arange(nf))), shape=(n, nf)))
    Bp = _dm(
        sp.csc_matrix(
            (np.ones(fixed.size), (fixed, np.arange(fixed.size))), (n, fixed.size)
        )
    )
    q_held = ca.mtimes(Bp, ca.DM(elim.fixed_reference))
    M_full = _dm(model.M_full)
    K0 = _dm(model.tangent_full(model.q_ref))
    Fg_unit = ca.DM(gravity_vector(mesh, np.array([0.0, -1.0]), b["point_masses"]))
    w1, w2 = b["w12"]
    E0 = o["E"]
    iy = b["iy"]

    q, v, a = ca.MX.sym("q", nf), ca.MX.sym("v", nf), ca.MX.sym("a", nf)
    t, p, u = ca.MX.sym("t"), ca.MX.sym("p", 6), ca.MX.sym("u", 1)

    def pieces(
        q_: ca.MX, v_: ca.MX, p_: ca.MX, u_: ca.MX
    ) -> tuple[ca.MX, ca.MX, ca.MX, ca.MX]:
        """Return (elastic force, its tangent on the free coordinates, the other
        forces, the servo force)."""
        E, g, z1, z2, k, c = (p_[i] for i in range(6))
        sE = E / E0
        qf = ca.mtimes(Bf, q_) + q_held
        vf = ca.mtimes(Bf, v_)
        P = _param_rows(mesh, {"EA": sE, "EI": sE})
        r = ca.sqrt(sE)
        W1, W2 = w1 * r, w2 * r  # as ancf_core.model.damping.rayleigh_coefficients
        den = W2**2 - W1**2
        alpha = 2.0 * W1 * W2 * (z1 * W2 - z2 * W1) / den
        beta = 2.0 * (z2 * W2 - z1 * W1) / den
        servo = k * (u_ - qf[iy]) - c * vf[iy]
        e = np.zeros(n)
        e[iy] = 1.0
        F_el = -model.assembler.symbolic_force(qf, P)
        F_rest = (
            g * Fg_unit
            - alpha * ca.mtimes(M_full, vf)
            - beta * sE * ca.mtimes(K0, vf)
            + ca.DM(e) * servo
        )
        return F_el, _elastic_tangent(mesh, free, qf, P), F_rest, servo

    F_el, K_el, F_rest, servo = pieces(q, v, p, u[0])
    f5 = ca.Function(
        "f",
        [q, v, t, p, u],
        [ca.mtimes(Bf.T, F_el + F_rest)],
        ["q", "v", "t", "p", "u"],
        ["f"],
    )
    # Newton's matrix from the mapped element tangent kernel plus AD of the linear rest
    # (see fmu.ancf_scenes._frame_driven_step_model); kernel_tangent=0: AD of f
    tangent = None
    if o["kernel_tangent"]:
        fr = ca.mtimes(Bf.T, F_rest)
        tangent = ca.Function(
            "tangent",
            [q, v, t, p, u],
            [K_el - ca.jacobian(fr, q), -ca.jacobian(fr, v)],
        )
    q0 = np.asarray(model.q_ref, dtype=float)[free]
    qf = ca.mtimes(Bf, q) + q_held
    tip = b["tip"]
    y_fn = ca.Function(
        "y",
        [q, v, a, t, p, u],
        [ca.vertcat(qf[int(tip[0])], qf[int(tip[1])], qf[iy], servo)],
    )
    from ancf_core.solvers.integrators.step_codegen import build_step_functions

    fns = build_step_functions(
        f5,
        model.M,
        1,
        q0=q0,
        v0=np.zeros_like(q0),
        output_fn=y_fn,
        rho_inf=rho_inf,
        newton_iterations=newton,
        solver="newton",
        tangent_fn=tangent,
    )
    parameters = (
        Quantity("E", "Pa", "Young's modulus", E0, min=1e-12),
        Quantity(
            "gravity",
            "m/s2",
            "gravitational acceleration along -y",
            o["gravity"],
            min=0.0,
        ),
        Quantity(
            "zeta1", "1", "damping ratio of mode 1 (Rayleigh)", o["zeta1"], min=0.0
        ),
        Quantity(
            "zeta2", "1", "damping ratio of mode 2 (Rayleigh)", o["zeta2"], min=0.0
        ),
        Quantity("servo_stiffness", "N/m", "shaker servo stiffness", b["k"], min=0.0),
        Quantity("servo_damping", "N.s/m", "shaker servo damping", b["c"], min=0.0),
    )
    return StepModel(
        name="stepped_beam",
        init_fn=fns.init,
        step_fn=fns.step,
        output_fn=fns.output,
        reinit_fn=fns.reinit,
        inputs=(
            Quantity(
                "base_displacement",
                "m",
                "commanded shaker displacement (y)",
                0.0,
                min=-1.0,
                max=1.0,
            ),
        ),
        parameters=parameters,
        outputs=(
            Quantity("tip_x", "m", "tip position x"),
            Quantity("tip_y", "m", "tip position y (gravity along -y)"),
            Quantity("base_y", "m", "shaker table (clamp) position y"),
            Quantity("base_force", "N", "force the shaker servo delivers (y)"),
        ),
        max_step=o["max_step"],
        # residual [N]: the beam's forces are O(m g) ~ 1 N with stiff axial terms;
        # round-off ~1e-12 N
        newton_tolerance=1e-7,
        description=describe(
            "Stepped cantilever (ANCF) on a servo shaker table, generalized-alpha", o
        ),
        stop_time=1.0,
        communication_step=1e-2,
        build_options=tuple(sorted((k, float(v)) for k, v in o.items())),
    )


def native_stepped_beam_run(
    options: Mapping[str, float],
    times: NDArray[np.float64],
    parameters: Mapping[str, float] | None = None,
) -> dict[str, NDArray[np.float64]]:
    """Run the servo-table model natively (ancf_core Model, Python generalized-alpha).

    Constant command ``displacement`` from t = 0; substeps of max_step.
    """
    from ancf_core.model.damping import rayleigh_coefficients
    from ancf_core.model.model import Model, RayleighDamping
    from ancf_core.solvers.integrators import GeneralizedAlpha
    from ancf_core.solvers.simulate import simulate
    from fmu.reference import substep_count

    o = _split_options("stepped_beam", options, STEPPED_BEAM_OPTIONS)
    pv = dict(parameters or {})
    E = pv.get("E", o["E"])
    o_e = {**o, "E": E}
    b = _build(o_e)
    z1, z2 = pv.get("zeta1", o["zeta1"]), pv.get("zeta2", o["zeta2"])
    alpha, beta = rayleigh_coefficients(*b["w12"], z1, z2)
    n = b["mesh"].n_coordinates
    servo = _Servo(
        b["iy"],
        n,
        o["displacement"],
        pv.get("servo_stiffness", b["k"]),
        pv.get("servo_damping", b["c"]),
    )
    model = Model(
        b["mesh"],
        b["constraints"],
        point_masses=b["point_masses"],
        gravity=(0.0, -pv.get("gravity", o["gravity"])),
        damping=RayleighDamping(alpha, beta),
        extra_forces=[servo],
    )
    t = np.asarray(times, dtype=float)
    H = float(t[1] - t[0])
    n_sub = substep_count(H, float(pv.get("max_step", o["max_step"])))
    traj = simulate(
        model, GeneralizedAlpha(rho_inf=float(o["rho_inf"])), float(t[-1]), dt=H / n_sub
    )
    rows = np.arange(t.size) * n_sub
    if traj.t.size != n_sub * (t.size - 1) + 1:
        raise ValueError(f"native run ({traj.status}) has {traj.t.size} points")
    out: dict[str, list[float]] = {
        k: [] for k in ("tip_x", "tip_y", "base_y", "base_force")
    }
    for i in rows:
        qf = model.expand(traj.q[i], float(traj.t[i]))
        vf = model.expand_velocity(traj.v[i], float(traj.t[i]))
        out["tip_x"].append(qf[b["tip"][0]])
        out["tip_y"].append(qf[b["tip"][1]])
        out["base_y"].append(qf[b["iy"]])
        out["base_force"].append(float(servo.force(qf, vf, 0.0)[b["iy"]]))
    return {k: np.asarray(v) for k, v in out.items()}
