"""Damping models on a rigidly spinning free beam: what resists rigid rotation and what not.

References (exact properties of the continuous and the discrete equations):
- internal forces (elastic, Kelvin-Voigt) exert no torque, so the angular momentum L of a
  free body is conserved;
- mass-proportional damping F = -alpha M v gives dL/dt = -alpha L exactly, L = L0 e^(-alpha t);
- stiffness-proportional damping about the reference, beta K0 v, is not objective: the
  linear stiffness resists rigid rotation and a spinning body slows down.
"""

import numpy as np
import pytest

from ancf_core.elements.beam2d import Beam2D
from ancf_core.model.kelvin_voigt import KelvinVoigtDamping
from ancf_core.model.mesh import Segment, line_mesh
from ancf_core.model.model import Model, RayleighDamping
from ancf_core.solvers.integrators import GeneralizedAlpha
from ancf_core.solvers.simulate import simulate

OMEGA0 = 2.0  # initial spin [rad/s]


def spinning_beam(damping=None, kelvin_voigt=None):
    mesh = line_mesh(Beam2D(), [Segment(1.0, 4, {"EA": 1e4, "EI": 1.0}, 1.0)],
                     origin=(-0.5, 0.0))
    extra = [KelvinVoigtDamping(mesh, kelvin_voigt)] if kelvin_voigt else []
    model = Model(mesh, damping=damping, extra_forces=extra)
    q0 = model.q_ref.copy()
    # rigid rotation rate: every nodal vector (position and slope) turns at OMEGA0
    v0 = OMEGA0 * np.column_stack([-q0[1::2], q0[0::2]]).ravel()
    return model, q0, v0


def spin(model, q0, v0, t_end=1.0, dt=2e-3):
    traj = simulate(model, GeneralizedAlpha(rho_inf=1.0), t_end, dt=dt,
                    initial_state=(q0, v0))
    assert traj.status == "completed", traj.message
    L = np.array([model.angular_momentum(q, v)[0] for q, v in zip(traj.q, traj.v,
                                                                  strict=True)])
    return traj.t, L


def test_angular_momentum_of_rigid_spin_is_I_omega():
    model, q0, v0 = spinning_beam()
    # slender rod about its centre: I = mu L^3 / 12
    np.testing.assert_allclose(model.angular_momentum(q0, v0)[0], OMEGA0 / 12, rtol=1e-12)


def test_kelvin_voigt_keeps_the_spin():
    model, q0, v0 = spinning_beam(kelvin_voigt=0.01)
    t, L = spin(model, q0, v0)
    # trapezoidal generalized-alpha conserves L up to O(h^2) of the axial transient
    np.testing.assert_allclose(L, L[0], rtol=1e-5)


def test_mass_proportional_damping_decays_at_alpha():
    alpha = 0.5
    model, q0, v0 = spinning_beam(RayleighDamping(alpha=alpha))
    t, L = spin(model, q0, v0)
    # L0 exp(-alpha t); trapezoidal discretization error (alpha h)^2 / 12 per unit time
    np.testing.assert_allclose(L, L[0] * np.exp(-alpha * t), rtol=1e-5)


def test_stiffness_proportional_rayleigh_resists_rigid_rotation():
    """beta K0 with the same beta as the Kelvin-Voigt eta: the spin decays measurably."""
    model, q0, v0 = spinning_beam(RayleighDamping(beta=0.01))
    t, L = spin(model, q0, v0)
    assert L[-1] < 0.99 * L[0]


def test_kelvin_voigt_damps_vibration_at_eta_omega_over_2():
    """Clamped beam, first mode: decay rate zeta omega with zeta = eta omega / 2.

    The logarithmic decrement over 4 periods is compared with zeta = eta omega1 / 2
    (the Kelvin-Voigt analogue of Rayleigh's beta term, paper eq. 4).
    """
    from ancf_core.model.constraints import NodeConstraint
    from ancf_core.solvers.modal import solve_modes

    mesh = line_mesh(Beam2D(), [Segment(1.0, 6, {"EA": 1e6, "EI": 1.0}, 1.0)])
    eta = 2e-3
    model = Model(mesh, [NodeConstraint(0, "clamped")],
                  extra_forces=[KelvinVoigtDamping(mesh, eta)])
    modes = solve_modes(model, count=1)
    w1 = modes.omega[0]
    q0 = model.initial_state()[0] + 1e-4 * modes.shapes[:, 0]
    T = 2 * np.pi / w1
    traj = simulate(model, GeneralizedAlpha(rho_inf=1.0), 4 * T, dt=T / 200,
                    initial_state=(q0, np.zeros(model.n_dof)))
    tip = traj.q[:, -3]  # y of the tip node
    peaks = [abs(tip[i]) for i in range(1, len(tip) - 1)
             if abs(tip[i]) >= abs(tip[i - 1]) and abs(tip[i]) >= abs(tip[i + 1])]
    decay = np.log(peaks[0] / peaks[-1]) / ((len(peaks) - 1) * T / 2)
    np.testing.assert_allclose(decay, eta * w1**2 / 2, rtol=0.02)


def test_kelvin_voigt_rejects_negative_eta():
    mesh = line_mesh(Beam2D(), [Segment(1.0, 2, {"EA": 1e4, "EI": 1.0}, 1.0)])
    with pytest.raises(ValueError, match="eta"):
        KelvinVoigtDamping(mesh, -1.0)
