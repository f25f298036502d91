"""Model.tangent_function against central differences of Model.force.

Reference: (K, C) = (-df/dq, -df/dv) by central differences of the numeric force at a
seeded random state (independent of CasADi's symbolic assembly), step 1e-6: truncation
error ~1e-12 relative, round-off ~1e-10 relative of the largest entry, hence rtol 1e-7
of the largest entry.
"""

from __future__ import annotations

import numpy as np
import pytest

from ancf_core.scenes import get_scene


def _central_differences(fun, x, eps=1e-6):
    cols = []
    for i in range(x.size):
        dx = np.zeros(x.size)
        dx[i] = eps
        cols.append((fun(x + dx) - fun(x - dx)) / (2 * eps))
    return np.array(cols).T


@pytest.mark.parametrize(
    "scene, params",
    [
        ("pendulum", {"n_elements": 3}),  # pinned, gravity, no extra forces
        ("stepped_beam", {"model": "ancf", "n_elements_thin": 2}),  # two segments
        ("helicoseir", {"n_elements": 3}),  # rotating frame off, Kelvin-Voigt, drive
        ("rotating_strip", {"n_elements": 2}),  # rotating hub, 3D beam, Rayleigh
        ("plate_strip", {"n_elements_length": 2}),  # Kirchhoff plate, clamped edge
    ],
)
@pytest.mark.parametrize("route", ["auto", "kernel", "forward"])
def test_tangent_function_matches_central_differences(scene, params, route):
    m = get_scene(scene).make(params, compiled=False).model
    rng = np.random.default_rng(3)
    q0, _ = m.initial_state()
    q = q0 + 1e-2 * rng.standard_normal(q0.size)
    v = 1e-1 * rng.standard_normal(q0.size)
    t = 0.7
    K, C = m.tangent_function(route)(q, v, t, m.parameter_vector())
    K_fd = -_central_differences(lambda x: m.force(x, v, t), q)
    C_fd = -_central_differences(lambda x: m.force(q, x, t), v)
    np.testing.assert_allclose(K.full(), K_fd, rtol=0, atol=1e-7 * np.abs(K_fd).max())
    np.testing.assert_allclose(C.full(), C_fd, rtol=0,
                               atol=1e-7 * max(np.abs(C_fd).max(), 1.0))


def test_tangent_function_refuses_an_unknown_route():
    m = get_scene("pendulum").make({"n_elements": 2}, compiled=False).model
    with pytest.raises(ValueError, match="element_tangent"):
        m.tangent_function("symbolic")
