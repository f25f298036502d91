"""The helicoseir scene: a heavy chain hanging from a shaft on the vertical axis, spun up.

``model="3d"``: spatial ANCF cables in the inertial frame.  The shaft transmits torque
through the attachment: the top node is pinned to a point at radius ``attachment_radius``
from the axis that turns with the shaft angle theta(t) (a crank).  A chain pinned *on* the
axis, or driven only through its top slope, receives torque only through its tiny bending
stiffness and lags the shaft indefinitely; at radius a the horizontal pull of the
attachment gives a torque a x F, of order a mu g L, enough to bring the chain to the whirl
after a slow spin-up.  ``drive="free"`` pins the top on the axis with no drive (the free
helicoseir: angular momentum about the axis is conserved).

``model="3d_rotating"``: the same spatial cables written in the frame turning with the
shaft (angle theta(t), rate omega(t) of the smooth spin-up): the top is pinned at the fixed
point (attachment_radius, 0, 0) of that frame and the frame's centrifugal, Coriolis and
Euler forces act on the chain (:mod:`ancf_core.model.rotating_frame`); Kelvin-Voigt damping
acts on the rates of the axial strain and of the curvature magnitude, which a rigid rotation
leaves unchanged, so it is the same force in both frames wherever the chain bends by more
than ``strains.STRAIGHT_ANGLE`` per element (a rigidly whirling bent chain dissipates
nothing; the rate at which its bending plane turns about the tangent is not damped; see
:mod:`ancf_core.elements.strains`).  Mathematically the 3d model, it is the formulation the
helicoseir FMU generates (its shaft speed is an input there), so that the FMU can be
compared with this native run like with like.  ``free_end_x/y/z`` are then shaft-frame
coordinates; the dynamic outputs add the inertial ``free_end_x_inertial``,
``free_end_y_inertial`` and ``shaft_angle``.

``drag`` (model 3d) adds linear air drag D = c M on the absolute velocity, damping in the
inertial frame: unlike the strain-rate damping, which acts in the shaft frame and destroys
the gyroscopic stabilization of the shapes with more half-waves (Kelvin-Tait-Chetaev, see
:mod:`helicoseir_study.damped_stability`, whose ``DampingModels.drag`` is this c), it
keeps it, and it removes angular momentum about the axis at the rate c L_z.
``initial_mode`` / ``initial_amplitude`` start the chain in the straight chain's mode-n
shape (:func:`mode_shape_state`), the perturbation that leads it to the n-th whirl.

``model="2d"``: the planar chain in the rotating vertical plane (rotating frame, centrifugal
force only), for planar shapes; the top is pinned at (attachment_radius, 0).

Outputs: free-end position ``free_end_x``, ``free_end_y``, ``free_end_z`` [m] and radius;
dynamic outputs: the force of the attachment on the chain ``top_force_x/y/z`` [N] and the
shaft torque about the axis ``shaft_torque`` [N m] (3d).

The chain itself has one builder, :func:`chain_model` (mesh, top joint, gravity, frame
forces, damping): this scene, the continuation study (``helicoseir_study.chain``, the
chain with a pinned or clamped top and omega as its parameter) and the helicoseir FMU
(built from this scene) all take their chain from it.  `CHAIN_PARAMETERS` is the study's
parameter table (its defaults differ from this scene's in EA, EI and n_elements).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from scipy.special import j0, j1, jn_zeros

from ancf_core.elements.beam2d import Beam2D
from ancf_core.elements.cable3d import Cable3D
from ancf_core.model.constraints import NodeConstraint
from ancf_core.model.kelvin_voigt import KelvinVoigtDamping
from ancf_core.model.loads import assemble_mass
from ancf_core.model.mesh import Segment, line_mesh
from ancf_core.model.model import Model, RayleighDamping
from ancf_core.model.rotating_frame import RotatingFrameForces, smooth_spin_up
from ancf_core.parameters import Bounds
from ancf_core.scenes.spec import Output, Parameter, SceneModel

#: The chain's length and mass per length: the same entries in the scene's table and in
#: the study's (`CHAIN_PARAMETERS`).
LENGTH = Parameter("length", 1.0, "m", "chain length", bound="positive")
MU = Parameter("mu", 1.0, "kg m-1", "mass per length", bound="positive")

#: The study's stiffness ratios (``ancf helicoseir``): EA = 1e4 mu g (1 m),
#: top strain 1e-4 of a 1 m chain (nearly inextensible), and EI = 1e-4 mu g L^2 (1 m),
#: the bending boundary layer sqrt(EI / (mu g L)) = 0.01 L of a 1 m chain a fifth of an
#: element of the default 20-element mesh (it shifts omega_3 up by about 3 % from
#: Kolodner's value); see :func:`study_stiffness`.
STUDY_EA_RATIO = 1e4
STUDY_EI_RATIO = 1e-4


def study_stiffness(length: float, mu: float, gravity: float) -> tuple[float, float]:
    """Return the study's default (EA [N], EI [N m2]) of a chain (length, mu, g).

    EA = 1e4 mu g x (1 m) and EI = 1e-4 mu g L^2 x (1 m): the stated regime
    EA / (mu g L) = 1e4, EI / (mu g L^3) = 1e-4 for the default L = 1 m (the study's
    defaults have always been these products; for L != 1 m they are not the ratios).

    Examples
    --------
    >>> study_stiffness(1.0, 1.0, 9.81)
    (98100.0, 0.000981)
    """
    weight = mu * gravity
    return STUDY_EA_RATIO * weight * 1.0, STUDY_EI_RATIO * weight * length**2


#: The chain of the continuation study (``ancf helicoseir``,
#: ``helicoseir_study.chain.ChainParameters``): the one table of its names, units,
#: defaults, bounds and descriptions.  EA and EI default to :func:`study_stiffness` of
#: the chain (default None: derived); EA, EI and n_elements differ from the scene's
#: defaults (`PARAMETERS`, whose descriptions say so).
CHAIN_PARAMETERS = (
    LENGTH,
    MU,
    Parameter("EA", None, "N", "axial stiffness (default 1e4 mu g x 1 m: nearly "
              "inextensible)", bound="positive"),
    Parameter("EI", None, "N m2", "bending stiffness (default 1e-4 mu g L^2 x 1 m: "
              "nearly flexible)", bound="positive"),
    Parameter("n_elements", 20, "1", "ANCF elements along the chain", kind="int",
              bound=Bounds(1)),
    Parameter("gravity", 9.81, "m s-2", "gravitational acceleration (along -vertical)",
              bound="positive"),
    Parameter("model", "2d", "", "2d: planar beam in the rotating plane; 3d: spatial "
              "cable", kind="str", choices=("2d", "3d")),
    Parameter("top", "pinned", "", "the top joint holds the position (pinned) or also "
              "the tangent along the axis (clamped)", kind="str",
              choices=("pinned", "clamped")),
)
_STUDY = {p.name: p for p in CHAIN_PARAMETERS}
_STUDY_EA = study_stiffness(LENGTH.default, MU.default, _STUDY["gravity"].default)[0]

PARAMETERS = (
    LENGTH,
    MU,
    Parameter("EA", 1e4, "N", "axial stiffness (differs from the study, `ancf "
              f"helicoseir`: EA = 1e4 mu g L = {_STUDY_EA:g} N)", bound="positive"),
    Parameter("EI", 1e-3, "N m2", "bending stiffness", bound="positive"),
    Parameter("n_elements", 12, "1", "number of elements (the study, `ancf helicoseir`: "
              f"{_STUDY['n_elements'].default})", kind="int", bound="positive"),
    Parameter("gravity", 9.81, "m s-2", "gravitational acceleration (along -z)",
              bound="nonnegative"),
    Parameter("omega", 4.7, "rad s-1", "final shaft speed (1.5 sqrt(g/L) for defaults)"),
    Parameter("spin_up_time", 30.0, "s", "duration of the smooth spin-up from rest",
              bound="nonnegative"),
    Parameter("spin_up_start", 0.0, "rad s-1", "shaft speed at t = 0, from which the "
              "spin-up goes to omega (0: from rest)"),
    Parameter("attachment_radius", 0.01, "m", "radius of the crank the chain hangs from",
              bound="nonnegative"),
    Parameter("eta", 0.02, "s", "Kelvin-Voigt retardation time (strain-rate damping)",
              bound="nonnegative"),
    Parameter("model", "3d", "", "3d: inertial frame; 3d_rotating: shaft frame; 2d: planar, "
              "rotating frame", kind="str", choices=("3d", "3d_rotating", "2d")),
    Parameter("drive", "attachment", "", "attachment: driven crank; free: pinned on the "
              "axis, undriven", kind="str", choices=("attachment", "free")),
    Parameter("initial_angle", 0.0, "rad", "initial inclination of the straight chain"),
    Parameter("initial_spin", 0.0, "rad s-1", "initial rigid spin about the axis"),
    Parameter("initial_mode", 0, "1", "initial shape: mode n of the straight hanging chain "
              "(Bessel J0, n - 1 axis crossings below the top); 0: straight",
              kind="int", bound="nonnegative"),
    Parameter("initial_amplitude", 0.0, "m", "initial_mode's free-end offset from the "
              "straight line (+: toward +x)"),
    Parameter("drag", 0.0, "s-1", "linear air drag per unit mass c / mu on the absolute "
              "velocity (inertial frame; model 3d only)", bound="nonnegative"),
    Parameter("t_end", 50.0, "s", "default simulated time", bound="positive"),
)

OUTPUTS = (
    Output("free_end_x", "m", "free end position x"),
    Output("free_end_y", "m", "free end position y"),
    Output("free_end_z", "m", "free end position z (vertical, up)"),
    Output("free_end_radius", "m", "distance of the free end from the axis"),
)
DYNAMIC_OUTPUTS_3D = (
    Output("top_force_x", "N", "force of the attachment on the chain, x"),
    Output("top_force_y", "N", "force of the attachment on the chain, y"),
    Output("top_force_z", "N", "force of the attachment on the chain, z"),
    Output("shaft_torque", "N m", "torque the shaft delivers to the chain about the axis"),
    Output("angular_momentum_z", "kg m2 s-1", "angular momentum of the chain about the axis"),
)
DYNAMIC_OUTPUTS_3D_ROTATING = (
    *DYNAMIC_OUTPUTS_3D,
    Output("free_end_x_inertial", "m", "free end position x in the inertial frame"),
    Output("free_end_y_inertial", "m", "free end position y in the inertial frame"),
    Output("shaft_angle", "rad", "shaft rotation angle theta"),
)


def mode_shape_state(mesh, element, q_ref: np.ndarray, mode: int, amplitude: float,
                     length: float, angle: float) -> np.ndarray:
    """Return full coordinates of the chain bent into the straight chain's mode ``mode``.

    ``q_ref``: the straight chain's full coordinates (the top node's position is kept).

    The linear modes of the heavy chain hanging from a point are u(h) = J0(j0_n
    sqrt(h / L)), h = L - s the height above the free end (Kolodner 1955; the same
    Bessel zeros j0_n give omega_n = (j0_n / 2) sqrt(g / L)): zero at the top, 1 at the
    free end, n - 1 sign changes between.  The offset ``amplitude`` u(h) [m] is taken
    normal to the line of inclination ``angle`` in the x-vertical plane, and the
    coordinate along the line is the integral of sqrt(1 - u'^2), so the slopes are unit
    vectors (the chain starts unstretched to the interpolation's accuracy).
    """
    k = float(jn_zeros(0, mode)[-1])

    def du_ds(s):  # d/ds J0(k sqrt(h / L)) with dh/ds = -1; k^2 / (4 L) at the free end
        h = np.maximum(length - s, 0.0)
        x = k * np.sqrt(h / length)
        ratio = np.where(x > 1e-8, j1(x) / np.where(x > 1e-8, x, 1.0), 0.5)
        return amplitude * ratio * k**2 / (2.0 * length)

    fine = np.linspace(0.0, length, 64 * mesh.n_nodes + 1)
    slope_n = du_ds(fine)
    if np.max(np.abs(slope_n)) >= 1.0:
        raise ValueError(f"helicoseir: initial_amplitude={amplitude!r} is too large for "
                         f"initial_mode={mode}: the shape would be longer than the chain "
                         f"(largest slope {np.max(np.abs(slope_n)):.3g} >= 1)")
    tang = np.sqrt(1.0 - slope_n**2)
    along = np.concatenate([[0.0], np.cumsum(0.5 * (tang[1:] + tang[:-1]) * np.diff(fine))])
    c, sn = np.cos(angle), np.sin(angle)
    if element.dim == 3:
        e_t, e_n = np.array([sn, 0.0, -c]), np.array([c, 0.0, sn])
    else:
        e_t, e_n = np.array([sn, -c]), np.array([c, sn])
    full = np.array(q_ref, dtype=float)
    top = full[mesh.node_dofs(0)[element.position_dofs()]]
    for i, s in enumerate(np.linspace(0.0, length, mesh.n_nodes)):
        u = amplitude * j0(k * np.sqrt(max(length - s, 0.0) / length))
        un = float(du_ds(s))
        dofs = mesh.node_dofs(i)
        full[dofs[element.position_dofs()]] = top + u * e_n + np.interp(s, fine, along) * e_t
        full[dofs[element.slope_dofs()]] = un * e_n + np.sqrt(1.0 - un**2) * e_t
    return full


def chain_model(
    *,
    length: float,
    mu: float,
    EA: float,
    EI: float,
    n_elements: int,
    gravity: float,
    dim: int,
    top: str = "pinned",
    attachment_radius: float = 0.0,
    initial_angle: float = 0.0,
    top_motion=None,
    frame_rate=None,
    eta: float = 0.0,
    drag: float = 0.0,
    planar: bool = False,
    compiled: bool = True,
) -> Model:
    """Return the chain's Model: the one builder of the helicoseir's chain.

    The scene (:func:`helicoseir`, all its models), the continuation study
    (``helicoseir_study.chain.ChainModel``) and the helicoseir FMU (built from the
    scene) take their chain from here.  ``n_elements`` ANCF elements of one segment
    (``length`` [m], ``mu`` [kg m-1], ``EA`` [N], ``EI`` [N m2]) hang from the top node
    at (attachment_radius, 0[, 0]) [m], inclined by ``initial_angle`` [rad] from the
    downward vertical in the x-vertical plane, under ``gravity`` [m s-2] downward.

    Parameters
    ----------
    dim : {2, 3} -- 2: Beam2D in the vertical plane (x radial, y up); 3: Cable3D
        (x, y horizontal, z up)
    top : {"pinned", "clamped"} -- the top node holds its position, or also its slope
    top_motion : callable t -> displacement of the held top coordinates, optional
        (CasADi-safe; :class:`~ancf_core.model.constraints.NodeConstraint`)
    frame_rate : float or callable t -> omega [rad s-1], optional -- the chain in the
        frame turning at that rate about the vertical axis, its centrifugal (3D also
        Coriolis and Euler) forces part of the Model (:func:`frame_forces`); None: no
        frame forces (the inertial frame, or a caller that adds them with omega as its
        own parameter, as the study does)
    eta : float -- Kelvin-Voigt retardation time [s] (0: none)
    drag : float -- Rayleigh mass damping D = c M on the absolute velocity [s-1]
        (needs ``frame_rate=None``: the velocity must be the inertial one)
    planar : bool -- 3D only: also hold y and y' of every node (the invariant plane
        y = 0, the planar problem with the spatial element)
    compiled : bool -- compile the element kernels to C (cached)
    """
    if dim not in (2, 3):
        raise ValueError(f"chain_model: dim={dim!r} must be 2 or 3")
    if planar and dim != 3:
        raise ValueError("chain_model: planar=True needs dim=3 (2D is planar)")
    if drag > 0 and frame_rate is not None:
        raise ValueError(f"chain_model: drag={drag!r} needs frame_rate=None (air drag "
                         "acts on the absolute velocity)")
    segment = [Segment(length, n_elements, {"EA": EA, "EI": EI}, mu)]
    c, s = np.cos(initial_angle), np.sin(initial_angle)
    a = attachment_radius
    if dim == 3:
        mesh = line_mesh(Cable3D(), segment, origin=(a, 0.0, 0.0),
                         direction=(s, 0.0, -c))
        g = (0.0, 0.0, -gravity)
    else:
        mesh = line_mesh(Beam2D(), segment, origin=(a, 0.0), direction=(s, -c))
        g = (0.0, -gravity)
    constraints = [NodeConstraint(0, top, motion=top_motion)]
    if planar:
        constraints += _held_in_plane(mesh, constraints[0])
    extra = []
    if frame_rate is not None:
        extra.append(frame_forces(mesh, assemble_mass(mesh, []), frame_rate))
    if eta > 0:
        extra.append(KelvinVoigtDamping(mesh, eta, compiled))
    m = Model(mesh, constraints, gravity=g, extra_forces=extra, compiled=compiled)
    if drag > 0:
        m.set_damping(RayleighDamping(drag, 0.0))
    return m


def frame_forces(mesh, M_full, omega) -> RotatingFrameForces:
    """Return the forces of the frame turning about the chain's vertical axis.

    ``omega``: a float [rad s-1] or a callable t -> omega (CasADi-safe); ``M_full``:
    the chain's mass matrix on all mesh coordinates.  The vertical axis is the last
    component (2D: y, 3D: z).
    """
    return RotatingFrameForces(mesh, M_full, omega, axis=mesh.element.dim - 1)


def _held_in_plane(mesh, top: NodeConstraint) -> list[NodeConstraint]:
    """Return the constraints holding the y coordinates (position and slope) of every
    node, less those the top constraint already holds."""
    y = tuple(int(i) for i in np.flatnonzero(mesh.element.vector_components() == 1))
    held = set(top.local_dofs(mesh).tolist())
    out = []
    for node in range(mesh.n_nodes):
        dofs = tuple(d for d in y if node > 0 or d not in held)
        if dofs:
            out.append(NodeConstraint(node, "dofs", dofs=dofs))
    return out


def helicoseir(
    *,
    length: float,
    mu: float,
    EA: float,
    EI: float,
    n_elements: int,
    gravity: float,
    omega: float,
    spin_up_time: float,
    attachment_radius: float,
    eta: float,
    model: str,
    drive: str,
    initial_angle: float,
    initial_spin: float,
    t_end: float,
    initial_mode: int = 0,
    initial_amplitude: float = 0.0,
    drag: float = 0.0,
    spin_up_start: float = 0.0,
    compiled: bool = True,
) -> SceneModel:
    """Build the helicoseir scene (see module docstring)."""
    params = dict(length=length, mu=mu, EA=EA, EI=EI, n_elements=n_elements,
                  gravity=gravity, omega=omega, spin_up_time=spin_up_time,
                  attachment_radius=attachment_radius, eta=eta, model=model, drive=drive,
                  initial_angle=initial_angle, initial_spin=initial_spin, t_end=t_end,
                  initial_mode=initial_mode, initial_amplitude=initial_amplitude, drag=drag,
                  spin_up_start=spin_up_start)
    _check_choices(model, drive, drag)
    omega_fn, theta_fn = _shaft_rate(omega, spin_up_time, spin_up_start)
    a = 0.0 if drive == "free" else attachment_radius
    chain = dict(length=length, mu=mu, EA=EA, EI=EI, n_elements=n_elements,
                 gravity=gravity, attachment_radius=a, initial_angle=initial_angle,
                 eta=eta, compiled=compiled)
    if model == "3d":
        crank = None if drive == "free" else _crank(a, theta_fn)
        m = chain_model(**chain, dim=3, top_motion=crank, drag=drag)
        dyn_table = DYNAMIC_OUTPUTS_3D
    elif model == "3d_rotating":
        m = chain_model(**chain, dim=3, frame_rate=omega_fn)
        dyn_table = DYNAMIC_OUTPUTS_3D_ROTATING
    else:
        m = chain_model(**chain, dim=2, frame_rate=omega_fn)
        dyn_table = ()
    mesh = m.mesh
    element = mesh.element
    end = mesh.node_dofs(n_elements)
    dim = element.dim
    t_sym = ca.SX.sym("t")
    rate_fn = ca.Function("rate", [t_sym], [omega_fn(t_sym), theta_fn(t_sym)])
    cross_z = _cross_z(mesh)
    initial_state = None
    if initial_spin != 0.0 or initial_mode > 0:
        q0, v0 = m.initial_state()
        full = m.q_ref.copy()
        if initial_mode > 0:
            full = mode_shape_state(mesh, element, m.q_ref, initial_mode, initial_amplitude,
                                    length, initial_angle)
            q0 = full[m.elim.free]
        vf = np.zeros_like(full)
        if dim == 3:  # shaft frame: the spin relative to the frame's initial rate
            spin = initial_spin - (float(rate_fn(0.0)[0]) if model == "3d_rotating" else 0.0)
            vf = spin * cross_z(full)
        initial_state = (q0, vf[m.elim.free])

    return SceneModel(
        m, _free_end_outputs(end, dim), OUTPUTS, params=params,
        info={"n_dof": m.n_dof, "element": element.name,
              "drive_note": _drive_note(model, drive, dim)},
        dynamic_outputs=(_dynamic_outputs(m, model, end, rate_fn, cross_z)
                         if dim == 3 else None),
        dynamic_output_table=dyn_table, t_end=t_end, dt=5e-3,
        initial_state=initial_state,
    )


def _check_choices(model: str, drive: str, drag: float) -> None:
    """Refuse a drive or drag the formulation cannot carry (ValueError naming it)."""
    if model == "3d_rotating" and drive == "free":
        raise ValueError("helicoseir: drive='free' needs model='3d' (an undriven top has no "
                         "shaft frame)")
    if drag > 0 and model != "3d":
        raise ValueError(f"helicoseir: drag={drag!r} needs model='3d' (air drag acts on the "
                         f"absolute velocity; model={model!r} moves with the shaft)")


def _shaft_rate(omega: float, spin_up_time: float, spin_up_start: float):
    """Return (omega(t) [rad s-1], theta(t) [rad]) of the smooth spin-up (CasADi-safe).

    From rest, or with spin_up_start != 0 the smooth step from that speed to omega.
    """
    omega_fn, theta_fn = smooth_spin_up(omega, spin_up_time)
    if spin_up_start != 0.0:  # the smooth step from spin_up_start to omega
        if not np.isfinite(spin_up_start):
            raise ValueError(f"helicoseir: spin_up_start={spin_up_start!r} must be finite")
        step_fn, step_theta = smooth_spin_up(omega - spin_up_start, spin_up_time)
        w0 = float(spin_up_start)

        def omega_fn(t, step_fn=step_fn):
            return w0 + step_fn(t)

        def theta_fn(t, step_theta=step_theta):
            return w0 * t + step_theta(t)
    return omega_fn, theta_fn


def _crank(a: float, theta_fn):
    """Return t -> the displacement of the top pinned to a crank of radius ``a`` turning
    with the shaft angle theta(t) [m] (CasADi-safe)."""
    return lambda t: (a * ca.cos(theta_fn(t)) - a, a * ca.sin(theta_fn(t)), 0 * t)


def _free_end_outputs(end: np.ndarray, dim: int):
    """Return q_full -> the free end's position and radius [m] (``OUTPUTS``)."""

    def outputs(q_full: np.ndarray) -> dict[str, float]:
        r = q_full[end[:dim]]
        if dim == 2:  # rotating plane: x radial, y vertical
            return {"free_end_x": float(r[0]), "free_end_y": 0.0, "free_end_z": float(r[1]),
                    "free_end_radius": float(abs(r[0]))}
        return {"free_end_x": float(r[0]), "free_end_y": float(r[1]),
                "free_end_z": float(r[2]), "free_end_radius": float(np.hypot(r[0], r[1]))}

    return outputs


def _cross_z(mesh):
    """Return e_z x (.) applied to every nodal vector of full coordinates."""
    comp = np.tile(mesh.element.vector_components(), mesh.n_nodes)

    def cross_z(vec: np.ndarray) -> np.ndarray:
        out = np.zeros_like(vec)
        out[comp == 0] = -vec[comp == 1]
        out[comp == 1] = vec[comp == 0]
        return out

    return cross_z


def _dynamic_outputs(m: Model, model: str, end: np.ndarray, rate_fn: ca.Function,
                     cross_z):
    """Return the 3d chain's dynamic outputs (q, v, acc, t) -> dict (top force, torque,
    angular momentum; shaft frame: also the inertial free end and the shaft angle)."""

    def dynamic_outputs(q, v, acc, t) -> dict[str, float]:
        F = m.constraint_forces(q, v, acc, t)  # on the pinned position (x, y, z)
        qf, vf = m.expand(q, t), m.expand_velocity(v, t)
        r_top = qf[:3]
        if model == "3d_rotating":
            w, th = (float(val) for val in rate_fn(t))
            vf = vf + w * cross_z(qf)  # inertial rate, shaft-frame components
        L = m.angular_momentum(qf, vf)
        out = {"top_force_x": float(F[0]), "top_force_y": float(F[1]),
               "top_force_z": float(F[2]),
               "shaft_torque": float(r_top[0] * F[1] - r_top[1] * F[0]),
               "angular_momentum_z": float(L[2])}
        if model == "3d_rotating":  # the force rotated to inertial components
            ct, st = np.cos(th), np.sin(th)
            r_end = qf[end[:3]]
            out.update(top_force_x=float(ct * F[0] - st * F[1]),
                       top_force_y=float(st * F[0] + ct * F[1]),
                       free_end_x_inertial=float(ct * r_end[0] - st * r_end[1]),
                       free_end_y_inertial=float(st * r_end[0] + ct * r_end[1]),
                       shaft_angle=th)
        return out

    return dynamic_outputs


def _drive_note(model: str, drive: str, dim: int) -> str:
    """Return the scene's info note on how the shaft drives the chain."""
    if model == "3d_rotating":
        return ("shaft frame: top pinned at (attachment_radius, 0, 0), centrifugal, "
                "Coriolis and Euler forces")
    if drive == "attachment" and dim == 3:
        return ("top pinned to a crank of radius attachment_radius turning "
                "with the shaft")
    if dim == 3:
        return "top pinned, undriven"
    return "planar chain in the rotating frame"
