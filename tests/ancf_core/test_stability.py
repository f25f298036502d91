"""The measured explicit stability limit of RK4 against the linear estimate.

Reference: classical RK4 applied to y' = i omega y is stable for |h omega| <= 2 sqrt(2)
(its stability polynomial on the imaginary axis, e.g. Hairer and Wanner, Solving ODEs II,
section IV.2), so an undamped structure with largest angular frequency omega_max (the
modal solver, an independent generalized eigenproblem of (K, M)) has h_max =
2.83 / omega_max.  The limit is measured here by bisection on whether a small random
perturbation's energy grows; within 10% because the bisection stops at a ~2% bracket
and a finite run cannot see growth that is slower than its length resolves.
"""

from __future__ import annotations

import numpy as np
import pytest

from ancf_core.scenes import get_scene
from ancf_core.solvers.integrators import ExplicitRungeKutta
from ancf_core.solvers.modal import solve_modes
from ancf_core.solvers.simulate import simulate


def _grows(model, h: float, n_steps: int, seed: int = 0) -> bool:
    """Return True if a 1e-7 random perturbation's energy grows > 10x in n_steps."""
    rng = np.random.default_rng(seed)
    q0, _ = model.initial_state()
    dq0, dv0 = 1e-7 * rng.standard_normal(q0.size), 1e-7 * rng.standard_normal(q0.size)
    K, M = model.stiffness(model.q_ref), model.mass_matrix()

    def energy(dq, dv):
        return 0.5 * float(dv @ (M @ dv) + dq @ (K @ dq))

    tr = simulate(model, ExplicitRungeKutta(method="rk4"), n_steps * h, dt=h,
                  initial_state=(q0 + dq0, dv0))
    if tr.status != "completed":
        return True
    return not energy(tr.q[-1] - q0, tr.v[-1]) < 10.0 * energy(dq0, dv0)


@pytest.mark.parametrize("n_elements, EA", [(2, 1e7), (3, 1e5)])
def test_rk4_limit_matches_estimate(n_elements, EA):
    sm = get_scene("cantilever").make({"n_elements": n_elements, "EA": EA},
                                      compiled=False)
    omega_max = solve_modes(sm.model, count=sm.model.n_dof).omega[-1]
    h_est = 2.0 * np.sqrt(2.0) / omega_max
    lo, hi = 0.7 * h_est, 1.4 * h_est
    assert not _grows(sm.model, lo, 400)
    assert _grows(sm.model, hi, 400)
    for _ in range(5):  # bracket 2^(-5) of 0.7 in log: ~2 %
        mid = np.sqrt(lo * hi)
        lo, hi = (lo, mid) if _grows(sm.model, mid, 400) else (mid, hi)
    h_measured = np.sqrt(lo * hi)
    np.testing.assert_allclose(h_measured, h_est, rtol=0.10)
