"""The paper's rotating strip: a thin paper strip clamped to a hub, spun up to 5 rpm.

Length 0.7 m, width 15 mm, thickness 0.1 mm, density 750 kg/m^3, E = 1e7 Pa, 16 thin
spatial beam elements (paper, section 5).  The strip leaves the hub radially along x with
its width vertical (``orientation="edgewise"``, stiff against gravity) or horizontal
(``"flatwise"``); the two bending stiffnesses differ by (width / thickness)^2 = 22500.

The model is written in the hub's frame, which turns about the vertical axis z at the
prescribed rate omega(t) (smooth spin-up to ``omega`` in ``spin_up_time``): the clamp is
fixed there and the frame's centrifugal, Coriolis and Euler forces act on the strip
(:mod:`ancf_core.model.rotating_frame`).  In that frame Rayleigh damping alpha M + beta K0
acts on velocities relative to the hub and so does not resist the rotation; alpha, beta
follow from the damping ratios of the first two modes (paper, eq. 4).

Outputs (hub frame): ``tip_x``, ``tip_y``, ``tip_z`` [m] and ``tip_twist`` [rad] (the
tip section's twist angle about the tangent, relative to the twist-free base frame);
dynamic outputs the tip position in the inertial frame and the torque the hub delivers to
the strip about z: the virtual work of a rotation of the clamped nodal vectors e,
sum (e_z x e) . R, R the clamp reaction (``Model.constraint_forces``).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ancf_core.elements.beam3d import Beam3D
from ancf_core.model.constraints import NodeConstraint
from ancf_core.model.damping import rayleigh_coefficients
from ancf_core.model.mesh import Segment, line_mesh
from ancf_core.model.model import Model, RayleighDamping
from ancf_core.model.rotating_frame import RotatingFrameForces, smooth_spin_up
from ancf_core.scenes.spec import Output, Parameter, SceneModel
from ancf_core.solvers.modal import solve_modes

PARAMETERS = (
    Parameter("length", 0.7, "m", "strip length", bound="positive"),
    Parameter("width", 0.015, "m", "strip width", bound="positive"),
    Parameter("thickness", 1e-4, "m", "strip thickness", bound="positive"),
    Parameter("density", 750.0, "kg m-3", "mass density (paper)", bound="positive"),
    Parameter("E", 1e7, "Pa", "Young's modulus (paper)", bound="positive"),
    Parameter("nu", 0.3, "1", "Poisson's ratio (for G = E / (2 (1 + nu)))",
              bound="nonnegative"),
    Parameter("n_elements", 16, "1", "number of elements", kind="int", bound="positive"),
    Parameter("omega", 5 * 2 * np.pi / 60, "rad s-1", "final hub speed (5 rpm)"),
    Parameter("spin_up_time", 2.0, "s", "duration of the smooth spin-up",
              bound="nonnegative"),
    Parameter("hub_radius", 0.02, "m", "radius of the clamp on the hub", bound="nonnegative"),
    Parameter("gravity", 9.81, "m s-2", "gravitational acceleration (along -z)",
              bound="nonnegative"),
    Parameter("orientation", "edgewise", "", "edgewise: width vertical; flatwise: width "
              "horizontal", kind="str", choices=("edgewise", "flatwise")),
    Parameter("zeta1", 0.02, "1", "damping ratio of mode 1 (Rayleigh)", bound="nonnegative"),
    Parameter("zeta2", 0.02, "1", "damping ratio of mode 2 (Rayleigh)", bound="nonnegative"),
    Parameter("t_end", 10.0, "s", "default simulated time", bound="positive"),
)

OUTPUTS = (
    Output("tip_x", "m", "tip position x in the hub frame (radial)"),
    Output("tip_y", "m", "tip position y in the hub frame (tangential)"),
    Output("tip_z", "m", "tip position z (vertical, up)"),
    Output("tip_twist", "rad", "twist angle of the tip section"),
)
DYNAMIC_OUTPUTS = (
    Output("tip_x_inertial", "m", "tip position x in the inertial frame"),
    Output("tip_y_inertial", "m", "tip position y in the inertial frame"),
    Output("hub_angle", "rad", "hub rotation angle"),
    Output("hub_torque", "N m", "torque the hub delivers to the strip about z"),
)


def section_properties(width, thickness, E, nu, density):
    """Return EA, EI about the thickness direction (weak) and width direction (strong),
    GJ = G b t^3 / 3 (thin strip) and rhoIp = rho (b t^3 + t b^3) / 12."""
    A = width * thickness
    I_weak = width * thickness**3 / 12
    I_strong = thickness * width**3 / 12
    G = E / (2 * (1 + nu))
    J = width * thickness**3 / 3
    return E * A, E * I_weak, E * I_strong, G * J, density * (I_weak + I_strong)


def rotating_strip(
    *, length, width, thickness, density, E, nu, n_elements, omega, spin_up_time,
    hub_radius, gravity, orientation, zeta1, zeta2, t_end, compiled: bool = True,
) -> SceneModel:
    """Build the rotating strip in the hub frame (see module docstring)."""
    params = dict(length=length, width=width, thickness=thickness, density=density, E=E,
                  nu=nu, n_elements=n_elements, omega=omega, spin_up_time=spin_up_time,
                  hub_radius=hub_radius, gravity=gravity, orientation=orientation,
                  zeta1=zeta1, zeta2=zeta2, t_end=t_end)
    EA, EI_weak, EI_strong, GJ, rho_ip = section_properties(width, thickness, E, nu,
                                                             density)
    # d2 = n0 = z (vertical), d3 = t0 x d2 = -y.  EI2 is about d2 (deflection along d3,
    # horizontal); EI3 about d3 (deflection along d2, vertical).
    if orientation == "edgewise":  # width vertical: stiff against gravity
        EI2, EI3 = EI_weak, EI_strong
    else:
        EI2, EI3 = EI_strong, EI_weak
    element = Beam3D(t0=(1.0, 0.0, 0.0), n0=(0.0, 0.0, 1.0))
    mesh = line_mesh(element, [Segment(length, n_elements,
                                       {"EA": EA, "EI2": EI2, "EI3": EI3, "GJ": GJ,
                                        "rhoIp": rho_ip}, density * width * thickness)],
                     origin=(hub_radius, 0.0, 0.0), direction=(1.0, 0.0, 0.0))
    clamp = [NodeConstraint(0, "clamped")]
    g = (0.0, 0.0, -gravity)
    undamped = Model(mesh, clamp, gravity=g, compiled=compiled)
    w12 = solve_modes(undamped, count=2).omega
    alpha, beta = rayleigh_coefficients(w12[0], w12[1], zeta1, zeta2)
    omega_fn, theta_fn = smooth_spin_up(omega, spin_up_time)
    frame = RotatingFrameForces(mesh, undamped.M_full, omega_fn, axis=2)
    model = Model(mesh, clamp, gravity=g, damping=RayleighDamping(alpha, beta),
                  extra_forces=[frame], compiled=compiled)
    tip = mesh.node_dofs(n_elements)
    t_sym = ca.SX.sym("t")
    theta_f = ca.Function("theta", [t_sym], [theta_fn(t_sym)])

    def outputs(q_full: np.ndarray) -> dict[str, float]:
        x, y, z = q_full[tip[:3]]
        return {"tip_x": float(x), "tip_y": float(y), "tip_z": float(z),
                "tip_twist": float(q_full[tip[6]])}

    comp = np.tile(element.vector_components(), mesh.n_nodes)[model.elim.fixed]
    held = model.elim.fixed

    def dynamic_outputs(q, v, a, t) -> dict[str, float]:
        qf = model.expand(q, t)
        x, y = qf[tip[0]], qf[tip[1]]
        th = float(theta_f(t))
        R = model.constraint_forces(q, v, a, t)
        e = qf[held]
        ez_x_e = np.where(comp == 0, -np.roll(e, -1), np.where(comp == 1, np.roll(e, 1), 0.0))
        return {"tip_x_inertial": float(np.cos(th) * x - np.sin(th) * y),
                "tip_y_inertial": float(np.sin(th) * x + np.cos(th) * y),
                "hub_angle": th, "hub_torque": float(ez_x_e @ R)}

    return SceneModel(
        model, outputs, OUTPUTS, params=params,
        info={"n_dof": model.n_dof, "element": element.name, "rayleigh_alpha": alpha,
              "rayleigh_beta": beta, "mode_frequencies_hz": w12 / (2 * np.pi),
              "frame": "hub frame rotating about z"},
        dynamic_outputs=dynamic_outputs, dynamic_output_table=DYNAMIC_OUTPUTS,
        # error-controlled steps by default: the edgewise strip's sag-and-buckle start
        # needs ~3 ms steps, its steady spin 0.1 s (reports/bench_simulate.md measures
        # cost and error of this default against a dt = 2e-4 s run)
        t_end=t_end, dt=2e-3, rtol=1e-4,
    )
