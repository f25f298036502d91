"""One chain builder and one parameter table for the scene and the study (issue 15).

The study's ChainModel takes its Model from the helicoseir scene's builder
(``ancf_core.scenes.helicoseir.chain_model``) and its parameters from the scene module's
``CHAIN_PARAMETERS``.  References:

* The rotating-frame force on a chain turning at a constant rate omega, from the
  kinetic energy T = 1/2 int mu |r' + Omega x r|^2 (ancf_core.model.rotating_frame):
  F = omega^2 M P q - 2 omega M J v, with no Euler term once d omega / dt = 0.  The
  scene carries it inside its Model with the rate as a function of time (after the
  smooth spin-up, omega(t) = omega); the study applies it outside the Model as omega^2
  and omega times matrices taken at 1 rad/s.  The two implementations agree to
  round-off on the same chain.
* The study's stated defaults (ChainParameters docstring, the scene's descriptions):
  L = 1 m, mu = 1 kg/m, g = 9.81 m/s^2, EA = 1e4 mu g L = 98100 N,
  EI = 1e-4 mu g L^3 = 9.81e-4 N m^2, 20 elements.
"""

import dataclasses

import numpy as np
import pytest

from ancf_core.parameters import Parameter
from ancf_core.scenes.helicoseir import (
    CHAIN_PARAMETERS,
    PARAMETERS,
    chain_model,
    helicoseir,
)
from helicoseir_study.chain import ChainModel, ChainParameters

G = 9.81


def _scene(model: str, omega: float, spin_up_time: float, p: ChainParameters):
    kw = {par.name: par.default for par in PARAMETERS}
    kw.update(
        length=p.length,
        mu=p.mu,
        EA=p.EA,
        EI=p.EI,
        n_elements=p.n_elements,
        gravity=p.gravity,
        model=model,
        omega=omega,
        spin_up_time=spin_up_time,
        attachment_radius=0.0,
        eta=0.0,
    )
    return helicoseir(**kw)


@pytest.mark.parametrize(
    "scene_model, chain_model_kind", [("2d", "2d"), ("3d_rotating", "3d")]
)
def test_the_study_chain_is_the_scene_chain(scene_model, chain_model_kind):
    """Same mesh, mass matrix and constraints; the scene's frame forces at t after the
    spin-up (omega(t) = omega, no Euler force) equal the study's at omega."""
    p = ChainParameters(n_elements=4, model=chain_model_kind)
    omega, spin_up_time, t = 3.0, 1.0, 2.0
    scene = _scene(scene_model, omega, spin_up_time, p).model
    chain = ChainModel(p)
    np.testing.assert_array_equal(scene.q_ref, chain.model.q_ref)
    np.testing.assert_array_equal(scene.elim.free, chain.model.elim.free)
    np.testing.assert_array_equal(scene.M_full.toarray(), chain.model.M_full.toarray())
    rng = np.random.default_rng(3)
    q = chain.straight_state() + 0.05 * rng.standard_normal(chain.n_dof)
    v = rng.standard_normal(chain.n_dof)
    f_scene = scene.force(q, v, t)
    f_chain = chain.force(q, v, omega)
    # Round-off of the elastic forces: eps EA / l ~ 1e-10 N per coordinate (l = L / 4).
    scale = np.max(np.abs(f_chain))
    np.testing.assert_allclose(f_scene, f_chain, rtol=0, atol=1e-13 * scale)
    K_scene, C_scene = scene.force_jacobians(q, v, t)
    K_chain, C_chain = chain.jacobians(q, v, omega)
    kscale = np.max(np.abs(K_chain.toarray()))
    np.testing.assert_allclose(
        K_scene.toarray(), K_chain.toarray(), rtol=0, atol=1e-13 * kscale
    )
    # C = 2 omega M J: zero in the plane (2D), gyroscopic (skew) in 3D.
    np.testing.assert_allclose(
        C_scene.toarray(),
        C_chain.toarray(),
        rtol=0,
        atol=1e-13 * omega * np.max(np.abs(chain.M.toarray())),
    )


def test_clamped_and_planar_tops_from_the_builder():
    """The builder's top joint: pinned holds the 3 (2) top positions, clamped also the
    3 (2) slope components; planar (3D) holds y and y' of every other node, leaving the
    2D chain's coordinate count: 4 per node, less the top's (Beam2D: x, y, x', y')."""
    kw = dict(
        length=1.0, mu=1.0, EA=1e3, EI=1e-3, n_elements=5, gravity=G, compiled=False
    )
    n_nodes = 6
    assert chain_model(dim=2, top="pinned", **kw).n_dof == 4 * n_nodes - 2
    assert chain_model(dim=2, top="clamped", **kw).n_dof == 4 * n_nodes - 4
    assert chain_model(dim=3, top="pinned", **kw).n_dof == 6 * n_nodes - 3
    assert chain_model(dim=3, top="clamped", **kw).n_dof == 6 * n_nodes - 6
    for top, held in (("pinned", 2), ("clamped", 4)):
        planar = chain_model(dim=3, top=top, planar=True, **kw)
        assert planar.n_dof == 4 * n_nodes - held
        # the held y, y' stay zero in the reference configuration
        free_y = np.tile(planar.mesh.element.vector_components() == 1, n_nodes)
        assert not np.any(free_y[planar.elim.free])


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"dim": 4}, "dim=4 must be 2 or 3"),
        ({"dim": 2, "planar": True}, "planar=True needs dim=3"),
        ({"dim": 3, "drag": 0.1, "frame_rate": 1.0}, "drag=0.1 needs frame_rate=None"),
    ],
)
def test_builder_refuses_what_it_cannot_build(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        chain_model(
            length=1.0,
            mu=1.0,
            EA=1e3,
            EI=1e-3,
            n_elements=2,
            gravity=G,
            compiled=False,
            **kwargs,
        )


def test_chain_parameters_are_the_one_table():
    """Fields, order and defaults of ChainParameters are CHAIN_PARAMETERS' entries;
    the defaults are the stated ones (module docstring)."""
    names = tuple(par.name for par in CHAIN_PARAMETERS)
    assert all(isinstance(par, Parameter) for par in CHAIN_PARAMETERS)
    assert tuple(f.name for f in dataclasses.fields(ChainParameters)) == names
    assert ChainParameters.names() == names
    p = ChainParameters()
    for par in CHAIN_PARAMETERS:
        if par.default is not None:  # EA, EI: derived from the chain
            assert getattr(p, par.name) == par.default
    np.testing.assert_allclose(p.EA, 1e4 * 1.0 * G * 1.0, rtol=1e-15)
    np.testing.assert_allclose(p.EI, 1e-4 * 1.0 * G * 1.0**3, rtol=1e-15)
    assert (p.length, p.mu, p.gravity, p.n_elements) == (1.0, 1.0, G, 20)
    # the scene's table names the study's different defaults
    scene = {par.name: par for par in PARAMETERS}
    assert "98100 N" in scene["EA"].description
    assert "`ancf helicoseir`: 20" in scene["n_elements"].description
    assert scene["length"] is CHAIN_PARAMETERS[0] and scene["mu"] is CHAIN_PARAMETERS[1]
    units = {par.name: par.unit for par in CHAIN_PARAMETERS}
    assert units == {
        "length": "m",
        "mu": "kg m-1",
        "EA": "N",
        "EI": "N m2",
        "n_elements": "1",
        "gravity": "m s-2",
        "model": "",
        "top": "",
    }


@pytest.mark.parametrize(
    "values, message",
    [
        ({"EI": "-1"}, "chain parameter EI must be finite and > 0, got '-1'"),
        ({"mu": "abc"}, "chain parameter mu must be finite and > 0, got 'abc'"),
        ({"EA": "nan"}, "chain parameter EA must be finite and > 0, got 'nan'"),
        (
            {"n_elements": "2.5"},
            "chain parameter n_elements must be an integer >= 1, got '2.5'",
        ),
        ({"model": "4d"}, "chain parameter model must be '2d' or '3d', got '4d'"),
        (
            {"top": "free"},
            "chain parameter top must be 'pinned' or 'clamped', got 'free'",
        ),
    ],
)
def test_set_values_are_refused_by_the_schema_in_one_line(values, message):
    with pytest.raises(ValueError) as info:
        ChainParameters.from_mapping(values)
    assert str(info.value) == message


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"EI": -1.0}, "ChainParameters: EI must be finite and > 0, got -1.0"),
        ({"length": "1"}, "ChainParameters: length must be a number, got '1'"),
        ({"gravity": 0.0}, "ChainParameters: gravity must be finite and > 0, got 0.0"),
        (
            {"n_elements": 2.0},
            "ChainParameters: n_elements must be an integer >= 1, got 2.0",
        ),
        (
            {"n_elements": True},
            "ChainParameters: n_elements must be an integer >= 1, got True",
        ),
        ({"model": "4d"}, "ChainParameters: model must be '2d' or '3d', got '4d'"),
    ],
)
def test_fields_are_checked_by_the_schema(kwargs, message):
    with pytest.raises(ValueError) as info:
        ChainParameters(**kwargs)
    assert str(info.value) == message
