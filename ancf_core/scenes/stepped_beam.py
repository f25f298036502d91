"""The paper's stepped cantilever: a stiff steel rod carrying a thin steel wire.

Paper, section 2 and figure 2: the stiff part is 200 mm long with 1.4 mm diameter, the
thin part 400 mm with 0.6 mm diameter, spring steel.  The clamp is at the origin, the beam
along +x, gravity along -y.  Two models (parameter ``model``):

* ``"ancf"``: both parts planar ANCF beams (two segments of one line mesh);
* ``"hybrid"``: the stiff part in ``n_modes`` clamped-free modal coordinates (plus, with
  ``modal_basis="augmented"``, the default, the two static shapes of a joint force and
  moment), the thin part ANCF, tied at the joint
  (:class:`~ancf_core.model.hybrid.HybridBeam`), as in the paper.

With ``base="servo"`` (model=ancf) the clamp sits on a shaker table instead: the table
(mass ``base_mass`` at node 0, the clamp's x and slopes held, its y free) is pulled by a
servo spring-damper (:class:`ServoSpring`, an AbstractForce of the Model) towards the
commanded displacement ``base_command``, F = k (u - y_b) - c y_b' with k = m_b (2 pi
f_s)^2, c = 2 m_b 2 pi f_s (bandwidth ``servo_frequency``, critically damped): a
commanded displacement that jumps (a co-simulation input held over a step) enters
smoothly, and the servo force (dynamic output ``base_force``) is what a shaker delivers.
Rayleigh damping then uses the modes of the clamped beam.

The clamp can carry a prescribed translation ``base_motion`` (keyword option, not a scene
parameter): a callable t -> (b_x, b_y) [m] written with CasADi-compatible operations, e.g.
``lambda t: (0, 0.01 * casadi.sin(2 * pi * 2 * t))``.  In the ANCF model it becomes the
clamped node's ``NodeConstraint.motion`` (slopes held), in the hybrid the base of the
modal frame.  Outputs: ``tip_x``, ``tip_y``, the tip position [m].
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ancf_core.elements.beam2d import Beam2D
from ancf_core.model.constraints import NodeConstraint
from ancf_core.model.hybrid import HybridBeam, ModalSegment
from ancf_core.model.loads import NodalForce
from ancf_core.model.mesh import Mesh, Segment, line_mesh
from ancf_core.model.model import Model, RayleighDamping
from ancf_core.scenes.spec import Output, Parameter, SceneModel

PARAMETERS = (
    Parameter(
        "model",
        "hybrid",
        "",
        "stiff part in modal coordinates or ANCF",
        kind="str",
        choices=("ancf", "hybrid"),
    ),
    Parameter("E", 2.06e11, "Pa", "Young's modulus (spring steel)", bound="positive"),
    Parameter("density", 7850.0, "kg m-3", "mass density", bound="positive"),
    Parameter("length_stiff", 0.2, "m", "stiff part length", bound="positive"),
    Parameter("diameter_stiff", 1.4e-3, "m", "stiff part diameter", bound="positive"),
    Parameter("length_thin", 0.4, "m", "thin part length", bound="positive"),
    Parameter("diameter_thin", 0.6e-3, "m", "thin part diameter", bound="positive"),
    Parameter(
        "n_elements_stiff",
        2,
        "1",
        "ANCF elements on the stiff part (model=ancf)",
        kind="int",
        bound="positive",
    ),
    Parameter(
        "n_elements_thin",
        6,
        "1",
        "ANCF elements on the thin part (the FMU, `ancf fmu build stepped_beam`: 3)",
        kind="int",
        bound="positive",
    ),
    Parameter(
        "n_modes",
        2,
        "1",
        "clamped-free modes of the stiff part (model=hybrid)",
        kind="int",
        bound="positive",
    ),
    Parameter(
        "modal_basis",
        "augmented",
        "",
        "hybrid stiff-part basis: clamped_free "
        "modes only, or augmented with the 2 static joint force/moment shapes",
        kind="str",
        choices=("clamped_free", "augmented"),
    ),
    Parameter(
        "gravity",
        9.81,
        "m s-2",
        "gravitational acceleration, along -y",
        bound="nonnegative",
    ),
    Parameter("tip_force", 0.0, "N", "tip force along -y"),
    Parameter("base_excitation", "sine", "", "simulate: prescribed vertical base motion: "
              "sine (ramped in over one period), step (smooth over 20 ms) or none",
              kind="str", choices=("sine", "step", "none")),
    Parameter("base_amplitude", 0.02, "m", "simulate: base motion amplitude (along y)"),
    Parameter("base_frequency", 2.0, "Hz", "simulate: frequency of the sine base motion",
              bound="positive"),
    Parameter("zeta1", 0.012, "1", "damping ratio of mode 1 (default: identified from "
              "the decay record reports/data/stepped_beam_decay.csv)", bound="nonnegative"),
    Parameter("zeta2", 0.0045, "1", "damping ratio of mode 2 (identified)",
              bound="nonnegative"),
    Parameter("t_end", 4.0, "s", "simulate: default simulated time", bound="positive"),
    Parameter("base", "clamp", "", "clamp: the clamp is fixed (or moves as base_excitation "
              "prescribes); servo: on a servo-driven shaker table (model=ancf)",
              kind="str", choices=("clamp", "servo")),
    Parameter("base_mass", 0.1, "kg", "servo: shaker table mass", bound="positive"),
    Parameter("servo_frequency", 50.0, "Hz", "servo: bandwidth of the shaker servo",
              bound="positive"),
    Parameter("base_command", 0.0, "m", "servo: commanded table displacement (y)"),
)

#: Duration of the smooth base step [s] (C2 ramp; a true jump has infinite acceleration).
STEP_RAMP = 0.02


def base_excitation_motion(kind: str, amplitude: float, frequency: float):
    """Return t -> (b_x, b_y) of the base excitation (CasADi-compatible), or None."""
    import casadi as ca

    if kind == "none" or amplitude == 0.0:
        return None
    if kind == "step":
        def motion(t):
            x = ca.fmin(ca.fmax(t / STEP_RAMP, 0), 1)
            return (0 * t, amplitude * x**3 * (10 - 15 * x + 6 * x**2))
        return motion
    w = 2 * np.pi * frequency
    T = 1.0 / frequency

    def motion(t):  # sine ramped in over one period, so it starts at rest
        x = ca.fmin(t / T, 1)
        return (0 * t, amplitude * x**3 * (10 - 15 * x + 6 * x**2) * ca.sin(w * t))
    return motion

OUTPUTS = (
    Output("tip_x", "m", "tip position, x"),
    Output("tip_y", "m", "tip position, y (gravity along -y)"),
)
SERVO_OUTPUTS = (Output("base_y", "m", "shaker table (clamp) position y"),)
SERVO_DYNAMIC_OUTPUTS = (
    Output("base_force", "N", "force the shaker servo delivers (y)"),
)


class ServoSpring:
    """Servo spring-damper on one mesh coordinate towards a commanded value (an
    AbstractForce): F_i = k (u - q_i) - c v_i [N].

    Parameters
    ----------
    index : int -- the mesh coordinate; n : int -- number of mesh coordinates
    command : float -- u [m]; stiffness : float -- k [N m-1]; damping : c [N s m-1]
    """

    def __init__(self, index: int, n: int, command: float, stiffness: float,
                 damping: float) -> None:
        self.index, self.n = int(index), int(n)
        self.command, self.stiffness, self.damping = (
            float(command), float(stiffness), float(damping))

    def value(self, q, v, command, stiffness, damping):
        """Return the servo force on its coordinate (numbers or CasADi)."""
        return stiffness * (command - q[self.index]) - damping * v[self.index]

    def force(self, q, v, t):
        F = np.zeros(self.n)
        F[self.index] = self.value(q, v, self.command, self.stiffness, self.damping)
        return F

    def jacobians(self, q, v, t):
        import scipy.sparse as sp

        e = sp.csc_matrix(([1.0], ([self.index], [self.index])), shape=(self.n, self.n))
        return (self.stiffness * e).tocsc(), (self.damping * e).tocsc()

    def symbolic_with(self, q, v, command, stiffness, damping):
        """Return the force vector (MX) for symbolic command, stiffness, damping."""
        import casadi as ca

        e = np.zeros(self.n)
        e[self.index] = 1.0
        return ca.DM(e) * self.value(q, v, command, stiffness, damping)

    def symbolic(self, q, v, t):
        return self.symbolic_with(q, v, self.command, self.stiffness, self.damping)


def _round_section(E: float, rho: float, d: float) -> dict[str, float]:
    A = np.pi * d**2 / 4
    return {"EA": E * A, "EI": E * np.pi * d**4 / 64, "mu": rho * A}


def stepped_beam(
    *,
    model: str,
    E: float,
    density: float,
    length_stiff: float,
    diameter_stiff: float,
    length_thin: float,
    diameter_thin: float,
    n_elements_stiff: int,
    n_elements_thin: int,
    n_modes: int,
    gravity: float,
    tip_force: float,
    modal_basis: str = "augmented",
    base_excitation: str = "none",
    base_amplitude: float = 0.0,
    base_frequency: float = 2.0,
    zeta1: float = 0.0,
    zeta2: float = 0.0,
    t_end: float = 4.0,
    base: str = "clamp",
    base_mass: float = 0.1,
    servo_frequency: float = 50.0,
    base_command: float = 0.0,
    servo_scale: float = 1.0,
    base_motion: Callable[[object], Sequence[object]] | None = None,
    compiled: bool = True,
) -> SceneModel:
    """Build the stepped cantilever (parameters in SI, see ``PARAMETERS``).

    Raises
    ------
    ValueError -- unknown model; n_modes outside 1..8 (hybrid)

    Examples
    --------
    >>> from ancf_core.scenes import get_scene
    >>> sm = get_scene("stepped_beam").make({"model": "hybrid"}, compiled=False)
    >>> sm.info["n_dof"]  # 2 modes + 2 static shapes, 7 nodes x 4 - 3 tied at the joint
    29
    """
    _check_choices(base, model, modal_basis, base_motion, base_excitation)
    if base_motion is None:
        base_motion = base_excitation_motion(
            base_excitation, base_amplitude, base_frequency
        )
    element = Beam2D()
    stiff_seg = _round_segment(E, density, diameter_stiff, length_stiff,
                               n_elements_stiff)
    thin_seg = _round_segment(E, density, diameter_thin, length_thin, n_elements_thin)
    loads = _Loads((0.0, -gravity), tip_force, base_motion, compiled)
    if model == "ancf":
        beam = _ancf_beam(element, [stiff_seg, thin_seg], loads)
        if base == "servo":
            beam = _servo_table(beam, loads, base_mass, base_command,
                                servo_frequency, servo_scale)
    elif model == "hybrid":
        mesh = line_mesh(element, [thin_seg], origin=(length_stiff, 0.0))
        modal = ModalSegment(length_stiff, stiff_seg.properties["EI"],
                             stiff_seg.density, n_modes,
                             static_modes=modal_basis == "augmented")
        beam = _hybrid_beam(modal, mesh, loads)
    else:
        raise ValueError(
            f"stepped_beam: model must be 'ancf' or 'hybrid', got {model!r}"
        )
    beam, alpha, beta, w12 = _with_rayleigh(beam, loads, zeta1, zeta2)
    params = dict(
        model=model, E=E, density=density, length_stiff=length_stiff,
        diameter_stiff=diameter_stiff, length_thin=length_thin,
        diameter_thin=diameter_thin, n_elements_stiff=n_elements_stiff,
        n_elements_thin=n_elements_thin, n_modes=n_modes, modal_basis=modal_basis,
        gravity=gravity, tip_force=tip_force, base_excitation=base_excitation,
        base_amplitude=base_amplitude, base_frequency=base_frequency, zeta1=zeta1,
        zeta2=zeta2, t_end=t_end, base=base, base_mass=base_mass,
        servo_frequency=servo_frequency, base_command=base_command,
    )  # fmt: skip
    info = {
        "n_dof": beam.system.n_dof,
        "element": element.name,
        "model": model,
        "base_motion": int(base_motion is not None),
        "rayleigh_alpha": alpha,
        "rayleigh_beta": beta,
    }
    if beam.servo_gains is not None:
        k_servo, c_servo = beam.servo_gains
        info.update(servo_stiffness=k_servo, servo_damping=c_servo,
                    mode_frequencies_hz=np.asarray(w12) / (2 * np.pi))
    return _scene_model(beam, params, info, t_end)


def _round_segment(E: float, rho: float, d: float, length: float,
                   n_elements: int) -> Segment:
    """Return a segment of round section d [m]: EA, EI and mass per length."""
    section = _round_section(E, rho, d)
    return Segment(length, n_elements, {"EA": section["EA"], "EI": section["EI"]},
                   section["mu"])


def _check_choices(base: str, model: str, modal_basis: str, base_motion: object,
                   base_excitation: str) -> None:
    """Refuse a base or modal basis the model cannot carry (ValueError naming it)."""
    if base not in ("clamp", "servo"):
        raise ValueError(f"stepped_beam: base must be 'clamp' or 'servo', got {base!r}")
    if base == "servo" and model != "ancf":
        raise ValueError("stepped_beam: base='servo' needs model='ancf'")
    if base == "servo" and (base_motion is not None or base_excitation != "none"):
        raise ValueError(
            "stepped_beam: base='servo' moves the table by base_command, not by "
            "base_excitation / base_motion (use base_excitation=none)"
        )
    if model == "hybrid" and modal_basis not in ("clamped_free", "augmented"):
        raise ValueError(
            f"stepped_beam: modal_basis must be 'clamped_free' or "
            f"'augmented', got {modal_basis!r}"
        )


@dataclass(frozen=True)
class _Loads:
    """What every variant of the beam carries: gravity, tip load, base motion."""

    g: tuple[float, float]  # gravitational acceleration [m s-2]
    tip_force: float  # along -y [N]
    base_motion: Callable[[object], Sequence[object]] | None
    compiled: bool


@dataclass(frozen=True)
class _Beam:
    """One built variant: the system, its mesh, the tip and (servo) the table."""

    system: Model | HybridBeam
    mesh: Mesh
    tip_node: int
    tip: np.ndarray  # the tip's x, y coordinates in the full coordinates
    clamped: Model | None = None  # servo: the beam clamped (its modes: Rayleigh)
    servo: ServoSpring | None = None
    servo_gains: tuple[float, float] | None = None  # servo: k [N m-1], c [N s m-1]


def _ancf_beam(element: Beam2D, segments: list[Segment], loads: _Loads) -> _Beam:
    """Return both parts as one ANCF line mesh, clamped at node 0 (which may move)."""
    mesh = line_mesh(element, segments)
    tip_node = mesh.n_nodes - 1
    motion = None
    base_motion = loads.base_motion
    if base_motion is not None:

        def motion(t):
            bx, by = base_motion(t)
            return (bx, by, 0.0, 0.0)

    system = Model(
        mesh,
        constraints=[NodeConstraint(0, "clamped", motion=motion)],
        forces=[NodalForce(tip_node, (0.0, -loads.tip_force))],
        gravity=loads.g,
        compiled=loads.compiled,
    )
    return _Beam(system, mesh, tip_node, mesh.node_dofs(tip_node)[:2])


def _servo_table(beam: _Beam, loads: _Loads, base_mass: float, base_command: float,
                 servo_frequency: float, servo_scale: float) -> _Beam:
    """Return the ANCF beam on a shaker table (node 0's y free, pulled by a servo).

    The servo is critically damped at bandwidth servo_frequency [Hz] on the table
    mass: k = m_b (2 pi f_s)^2, c = 2 m_b 2 pi f_s.
    """
    from ancf_core.model.loads import PointMass

    mesh = beam.mesh
    ws = 2 * np.pi * servo_frequency
    iy = int(mesh.node_dofs(0)[1])
    k_servo, c_servo = base_mass * ws**2, 2.0 * base_mass * ws
    # servo_scale (keyword, not a parameter): 0 builds the table without the
    # servo's force (an FMU adds it with its command and gains as inputs)
    servo = ServoSpring(iy, mesh.n_coordinates, base_command,
                        servo_scale * k_servo, servo_scale * c_servo)
    # Beam2D node coordinates (rx, ry, drx, dry): hold rx and the slope
    table = dict(constraints=[NodeConstraint(0, "dofs", dofs=(0, 2, 3))],
                 forces=[NodalForce(beam.tip_node, (0.0, -loads.tip_force))],
                 point_masses=[PointMass(0, base_mass)],
                 gravity=loads.g, compiled=loads.compiled)
    system = Model(mesh, extra_forces=[servo], **table)
    return _Beam(system, mesh, beam.tip_node, beam.tip, clamped=beam.system,
                 servo=servo, servo_gains=(k_servo, c_servo))


def _hybrid_beam(modal: ModalSegment, mesh: Mesh, loads: _Loads,
                 damping: RayleighDamping | None = None) -> _Beam:
    """Return the stiff part in modal coordinates tied to the ANCF thin part."""
    tip_node = mesh.n_nodes - 1
    system = HybridBeam(
        modal,
        mesh,
        forces=[NodalForce(tip_node, (0.0, -loads.tip_force))],
        gravity=loads.g,
        base_motion=loads.base_motion,
        damping=damping,
        compiled=loads.compiled,
    )
    tip = 2 + system.n_modes + mesh.node_dofs(tip_node)[:2]
    return _Beam(system, mesh, tip_node, tip)


def _with_rayleigh(
    beam: _Beam, loads: _Loads, zeta1: float, zeta2: float
) -> tuple[_Beam, float, float, np.ndarray | None]:
    """Return (beam, alpha, beta, w12) with Rayleigh damping of modes 1, 2 at zeta1, 2.

    w12 [rad/s]: the first two modes' angular frequencies (None when not needed); a
    servo table's are those of the clamped beam (the table follows).
    """
    alpha = beta = 0.0
    w12 = None
    if beam.servo is not None:
        from ancf_core.solvers.modal import solve_modes

        w12 = solve_modes(beam.clamped, count=2).omega
    if zeta1 > 0 or zeta2 > 0:
        from ancf_core.model.damping import rayleigh_coefficients
        from ancf_core.solvers.modal import solve_modes

        if w12 is None:
            w12 = solve_modes(beam.system, count=2).omega
        alpha, beta = rayleigh_coefficients(w12[0], w12[1], zeta1, zeta2)
        if isinstance(beam.system, Model):
            beam.system.set_damping(RayleighDamping(alpha, beta))
        else:
            beam = _hybrid_beam(beam.system.modal, beam.mesh, loads,
                                damping=RayleighDamping(alpha, beta))
    return beam, alpha, beta, w12


def _scene_model(beam: _Beam, params: dict, info: dict, t_end: float) -> SceneModel:
    """Return the SceneModel: tip outputs (servo: the table's position and force)."""
    system, servo, tip = beam.system, beam.servo, beam.tip

    def outputs(q_full: np.ndarray) -> dict[str, float]:
        out = {"tip_x": float(q_full[tip[0]]), "tip_y": float(q_full[tip[1]])}
        if servo is not None:
            out["base_y"] = float(q_full[servo.index])
        return out

    dynamic_outputs = None
    if servo is not None:
        def dynamic_outputs(q, v, a, t) -> dict[str, float]:
            qf, vf = system.expand(q, t), system.expand_velocity(v, t)
            return {"base_force": float(servo.force(qf, vf, t)[servo.index])}

    return SceneModel(
        system,
        outputs,
        OUTPUTS + (SERVO_OUTPUTS if servo is not None else ()),
        params=params,
        dynamic_outputs=dynamic_outputs,
        dynamic_output_table=SERVO_DYNAMIC_OUTPUTS if servo is not None else (),
        t_end=t_end,
        dt=1e-3,
        info=info,
    )
