"""The Exudyn peer of the pendulum benchmark (reports/_exudyn_peer.py) is ancfkit's.

A second implementation as reference: Exudyn 1.13 (the optional ``bench`` extra; the
module is skipped without it).  Checks:

1. Linear model: Exudyn's linearized mass and stiffness matrices about the straight
   reference equal ancfkit's (``Model.mass_matrix``, ``Model.stiffness``) entry by
   entry, and their frequencies bound the Euler-Bernoulli pinned-free frequencies from
   above (beta_n L = 3.926602, 7.068583, 10.210176: roots of tan(bL) = tanh(bL); a
   conforming Rayleigh-Ritz model with consistent mass is an upper bound) within the
   mesh error.
2. Nonlinear dynamics: the tip history over 0.5 s (8 elements, h = 1e-3 s, rho_inf 0.8)
   equals ancfkit's Python generalized-alpha on the same discrete model.  Exudyn
   integrates the bending work with 3 Gauss points (order 5), the scene with 5: with
   ``Beam2D(n_gauss_bending=3)`` the two agree to the Newton tolerances (measured 2.4e-9
   m); the scene itself differs by the quadrature (measured 3.3e-4 m).

All runs are small (8 elements, 500 steps); the file runs in a few seconds.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("exudyn")

from ancf_core.elements.beam2d import Beam2D  # noqa: E402
from ancf_core.model.constraints import NodeConstraint  # noqa: E402
from ancf_core.model.mesh import Segment, line_mesh  # noqa: E402
from ancf_core.model.model import Model  # noqa: E402
from ancf_core.scenes import get_scene  # noqa: E402
from ancf_core.solvers.integrators import GeneralizedAlpha  # noqa: E402
from ancf_core.solvers.simulate import simulate  # noqa: E402

_PEER_PATH = Path(__file__).resolve().parents[1] / "reports" / "_exudyn_peer.py"


@pytest.fixture(scope="module")
def peer():
    """The peer module, loaded from its file (reports/ is not a package)."""
    spec = importlib.util.spec_from_file_location("_exudyn_peer", _PEER_PATH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _ancf_pendulum(n_elements, n_gauss_bending):
    """The pendulum scene's model, with a chosen bending quadrature; tip coordinates."""
    p = get_scene("pendulum").make({"n_elements": n_elements}).params
    element = Beam2D(curvature="gerstmayr", n_gauss_bending=n_gauss_bending)
    mesh = line_mesh(element, [Segment(p["length"], n_elements,
                                       {"EA": p["E"] * p["area"],
                                        "EI": p["E"] * p["inertia"]},
                                       p["density"] * p["area"])])
    model = Model(mesh, [NodeConstraint(0, "pinned")], gravity=(0.0, -p["gravity"]))
    return model, mesh.node_dofs(n_elements)[:2]


def test_scene_data_are_the_peer_data(peer):
    """The peer copies the scene's numbers; a change of the scene must show here."""
    params = get_scene("pendulum").make({"n_elements": 8}).params
    for name, value in peer.PENDULUM.items():
        np.testing.assert_allclose(params[name], value, rtol=1e-15, err_msg=name)
    assert params["curvature"] == "gerstmayr"


def test_linear_model_equals_ancf_and_bounds_euler_bernoulli(peer):
    n = 8
    sc, mbs, _tip = peer.build_pendulum(n)
    mbs.Assemble()
    M_exu, K_exu, _D = mbs.ComputeLinearizedSystem()
    # node 0's x, y are pinned (ancfkit eliminates them)
    free = np.arange(2, 4 * (n + 1))
    M_exu = np.asarray(M_exu)[np.ix_(free, free)]
    K_exu = np.asarray(K_exu)[np.ix_(free, free)]
    sm = get_scene("pendulum").make({"n_elements": n})
    M = sm.model.mass_matrix().toarray()
    K = sm.model.stiffness(sm.model.q_ref).toarray()
    # round-off of assembled element matrices (largest entries EA / l = 8.4e3 N m-1)
    np.testing.assert_allclose(M_exu, M, rtol=0, atol=1e-12 * np.abs(M).max())
    np.testing.assert_allclose(K_exu, K, rtol=0, atol=1e-12 * np.abs(K).max())

    f = peer.pendulum_frequencies(n, 4)
    p = peer.PENDULUM
    c = np.sqrt(p["E"] * p["inertia"] / (p["density"] * p["area"])) / (2 * np.pi)
    beta_L = np.array([3.926602312, 7.068582745, 10.21017612])
    f_eb = beta_L**2 / p["length"] ** 2 * c
    assert abs(f[0]) < 1e-5 * f[1]  # rigid rotation about the pin
    # upper bounds, within the 8-element mesh error (observed 4e-5, 4e-4, 1.7e-3)
    assert np.all(f[1:] >= f_eb * (1 - 1e-9)), (f[1:], f_eb)
    np.testing.assert_allclose(f[1:], f_eb, rtol=3e-3)


def test_tip_history_equals_ancf_generalized_alpha(peer):
    n, h, t_end = 8, 1e-3, 0.5
    run = peer.run_pendulum(n, h, t_end, rho_inf=0.8)
    assert run["steps"] == 500 and run["t"].shape == (501,)
    assert 0 < run["jacobian_evaluations"] <= run["newton_iterations"]

    model, tip = _ancf_pendulum(n, n_gauss_bending=3)
    tr = simulate(model, GeneralizedAlpha(rho_inf=0.8), t_end, dt=h)
    assert tr.status == "completed", tr.message
    np.testing.assert_allclose(run["t"], tr.t, rtol=0, atol=1e-12)
    ancf_tip = np.array([model.expand(q)[tip] for q in tr.q])
    # same discrete equations: only the two Newton tolerances separate them (Exudyn:
    # residual 1e-8 relative; ancfkit: increment 1e-10 relative); observed 2.4e-9 m
    np.testing.assert_allclose(run["tip"], ancf_tip, rtol=0, atol=1e-7)
    # the tip has fallen by about its length: the comparison covers large motion
    assert run["tip"][:, 1].min() < -1.0


def test_scene_quadrature_changes_the_tip_less_than_a_millimetre(peer):
    """The scene's 5-point bending rule vs Exudyn's 3 points (8 elements, 0.5 s).

    Observed 3.3e-4 m, more than the time error at h = 1e-3 s (the h / h/2 difference
    is 1.4e-4 m); both rules converge to the same beam under mesh refinement.
    """
    n, h, t_end = 8, 1e-3, 0.5
    run = peer.run_pendulum(n, h, t_end, rho_inf=0.8)
    sm = get_scene("pendulum").make({"n_elements": n})
    tr = simulate(sm.model, GeneralizedAlpha(rho_inf=0.8), t_end, dt=h)
    assert tr.status == "completed", tr.message
    outputs = [sm.outputs(sm.model.expand(q)) for q in tr.q]
    scene_tip = np.array([[out["tip_x"], out["tip_y"]] for out in outputs])
    diff = np.abs(run["tip"] - scene_tip).max()
    assert diff < 1e-3, diff


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n_elements": 0}, "n_elements=0"),
        ({"n_elements": 2.5}, "n_elements=2.5"),
        ({"h": -1e-3}, "h=-0.001"),
        ({"t_end": 0.0105}, "t_end=0.0105"),
        ({"rho_inf": 1.5}, "rho_inf=1.5"),
        ({"newton": "quasi"}, "newton='quasi'"),
        ({"output_interval": 1.5e-3}, "output_interval=0.0015"),
        ({"linear_solver": "lu"}, "linear_solver='lu'"),
    ],
)
def test_run_pendulum_refuses_bad_input(peer, kwargs, match):
    args = {"n_elements": 2, "h": 1e-3, "t_end": 0.01, **kwargs}
    with pytest.raises(ValueError, match=match):
        peer.run_pendulum(**args)
