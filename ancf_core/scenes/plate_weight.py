"""The paper's swinging plate: a clamped steel plate with a 260 g weight at a corner.

Paper, section 3 and figure 5: a 40 cm x 20.4 cm x 0.4 mm plate clamped along one short
edge (x = 0), a 260 g weight attached at a corner of the free edge (x = L, y = W), released
from flat under gravity (along -z).  Kirchhoff ANCF plate elements (48 DOF); the weight is
a point mass at the corner node (its rotary inertia neglected).  Material: spring steel,
E = 2.06e11 Pa, nu = 0.3, density 7850 kg/m^3 (defaults, as the stepped beam).

Damping (parameter ``damping``): ``"mass"`` (default), D = alpha M with alpha = 2 zeta1
omega1, or ``"rayleigh"``, alpha M + beta K0 from zeta1, zeta2 (paper, eq. 3-4).  The
stiffness-proportional part is taken about the flat reference: once the plate's free end
has rotated, K0 sees the rigid part of its velocity as membrane strain rate (the membrane
stiffness is (L / h)^2 ~ 1e6 times the bending one) and over-damps the swing into a slow
creep, so it is not the default for this large-rotation scene.  ``"kelvin_voigt"``:
strain-rate damping with retardation time eta = 2 zeta1 / omega1
(:class:`~ancf_core.model.kelvin_voigt.KelvinVoigtDamping`), the objective counterpart
of beta K0: the same zeta1 at mode 1 of the linearized plate (zeta_k = eta omega_k / 2),
but no force on the rigid part of the motion, whatever the rotation (zeta2 unused).

Outputs: ``tip_x``, ``tip_y``, ``tip_z``, the position of the weight [m] (paper, Fig. 5).
"""

from __future__ import annotations

import numpy as np

from ancf_core.model.damping import rayleigh_coefficients
from ancf_core.model.kelvin_voigt import KelvinVoigtDamping
from ancf_core.model.model import RayleighDamping
from ancf_core.model.plate_mesh import edge_nodes
from ancf_core.scenes.plate_strip import cantilever_plate
from ancf_core.scenes.spec import Output, Parameter, SceneModel
from ancf_core.solvers.modal import solve_modes

PARAMETERS = (
    Parameter("length", 0.4, "m", "plate length (clamped at x = 0)", bound="positive"),
    Parameter("width", 0.204, "m", "plate width", bound="positive"),
    Parameter("thickness", 4e-4, "m", "plate thickness", bound="positive"),
    Parameter("E", 2.06e11, "Pa", "Young's modulus (spring steel)", bound="positive"),
    Parameter("nu", 0.3, "1", "Poisson's ratio", bound="nonnegative"),
    Parameter("density", 7850.0, "kg m-3", "mass density", bound="positive"),
    Parameter("weight_mass", 0.26, "kg", "mass of the weight at the corner",
              bound="nonnegative"),
    Parameter("gravity", 9.81, "m s-2", "gravitational acceleration (along -z)",
              bound="nonnegative"),
    Parameter("n_elements_length", 4, "1", "elements along the length", kind="int",
              bound="positive"),
    Parameter("n_elements_width", 2, "1", "elements across the width", kind="int",
              bound="positive"),
    Parameter("damping", "mass", "", "mass: alpha M from zeta1 at mode 1; rayleigh: "
              "alpha M + beta K0 from zeta1, zeta2; kelvin_voigt: strain-rate damping "
              "with eta = 2 zeta1 / omega1", kind="str",
              choices=("mass", "rayleigh", "kelvin_voigt")),
    Parameter("zeta1", 0.01, "1", "damping ratio of mode 1", bound="nonnegative"),
    Parameter("zeta2", 0.01, "1", "damping ratio of mode 2", bound="nonnegative"),
    Parameter("t_end", 2.0, "s", "default simulated time", bound="positive"),
)

OUTPUTS = (
    Output("tip_x", "m", "position of the weight, x (along the plate)"),
    Output("tip_y", "m", "position of the weight, y (across the plate)"),
    Output("tip_z", "m", "position of the weight, z (vertical, up)"),
)


def plate_weight(*, length, width, thickness, E, nu, density, weight_mass, gravity,
                 n_elements_length, n_elements_width, damping, zeta1, zeta2, t_end,
                 compiled: bool = True) -> SceneModel:
    """Build the clamped plate with a corner weight, released from flat."""
    params = dict(length=length, width=width, thickness=thickness, E=E, nu=nu,
                  density=density, weight_mass=weight_mass, gravity=gravity,
                  n_elements_length=n_elements_length, n_elements_width=n_elements_width,
                  damping=damping, zeta1=zeta1, zeta2=zeta2, t_end=t_end)
    masses = ((width, weight_mass),) if weight_mass > 0 else ()
    model, _, info = cantilever_plate(
        length=length, width=width, thickness=thickness, E=E, nu=nu, tip_force=0.0,
        n_elements_length=n_elements_length, n_elements_width=n_elements_width,
        density=density, point_masses=masses, gravity=gravity, compiled=compiled)
    w12 = solve_modes(model, count=2).omega
    eta = 0.0
    if damping == "rayleigh":
        alpha, beta = rayleigh_coefficients(w12[0], w12[1], zeta1, zeta2)
    elif damping == "kelvin_voigt":
        alpha, beta, eta = 0.0, 0.0, 2.0 * zeta1 / w12[0]
        if eta > 0:
            model.extra_forces.append(KelvinVoigtDamping(model.mesh, eta, compiled))
    else:
        alpha, beta = 2.0 * zeta1 * w12[0], 0.0
    model.set_damping(RayleighDamping(alpha, beta))
    tip_nodes = edge_nodes(model.mesh, "x1")
    corner = int(tip_nodes[np.argmax(model.mesh.nodes[tip_nodes, 1])])
    dofs = model.mesh.node_dofs(corner)[:3]

    def outputs(q_full: np.ndarray) -> dict[str, float]:
        x, y, z = q_full[dofs]
        return {"tip_x": float(x), "tip_y": float(y), "tip_z": float(z)}

    return SceneModel(model, outputs, OUTPUTS, params=params,
                      info={**info, "rayleigh_alpha": alpha, "rayleigh_beta": beta,
                            "kelvin_voigt_eta": eta,
                            "mode_frequencies_hz": w12 / (2 * np.pi)},
                      t_end=t_end, dt=2e-3)
