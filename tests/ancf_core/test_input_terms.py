"""Input-driven terms of ancf_core.model.inputs against the scenes' own forces.

References: the scene Model built at the input values with its own force classes
(RotatingFrameForces at a constant rate, RayleighDamping from rayleigh_coefficients,
KelvinVoigtDamping, the stepped beam's ServoSpring, element parameters and density set
at build): the input-driven system at the same values must give the same force f and
tangent (K, C), up to round-off of the different summation order. In process (CasADi
VM), no C build.
"""

from __future__ import annotations

import numpy as np
import pytest

from fmu.drive_scenes import build_drive_scene


def _state(system, seed: int):
    rng = np.random.default_rng(seed)
    q0, _ = system.initial_state()
    q = q0 + 1e-3 * rng.standard_normal(q0.size)
    v = 1e-2 * rng.standard_normal(q0.size)
    return q, v


def _compare(system, model, q, v, t=0.0):
    """Return the largest relative differences of f, K, C (system vs model)."""
    pc = system.parameter_vector()
    f1 = np.asarray(system.force_function()(q, v, t, pc)).ravel()
    f0 = np.asarray(model.force_function()(q, v, t, model.parameter_vector())).ravel()
    K1, C1 = (np.asarray(m) for m in system.tangent_function()(q, v, t, pc))
    K0, C0 = (np.asarray(m) for m in model.tangent_function()(
        q, v, t, model.parameter_vector()))
    M1 = system.mass_matrix().toarray()
    M0 = model.mass_matrix().toarray()
    s = np.abs(M0).max() / np.abs(M1).max()  # mass factor: M0 = s M1
    rel = lambda a, b: np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)  # noqa: E731
    # M1 a = f1 and M0 a = f0 = s f1: compare s f1 with f0, s K1 with K0
    return rel(s * f1, f0), rel(s * K1, K0), rel(s * C1, C0), rel(s * M1, M0)


@pytest.mark.parametrize(
    ("scene", "values", "native"),
    [
        # frame rate, tuned stiffness, mass, Kelvin-Voigt, gravity (load column)
        ("helicoseir", {"shaft_speed": 3.0, "EA": 2e4, "EI": 3e-3, "mu": 1.5,
                        "eta": 0.05, "gravity": 9.0},
         {"omega": 3.0, "EA": 2e4, "EI": 3e-3, "mu": 1.5, "eta": 0.05, "gravity": 9.0}),
        # servo command and gains, Rayleigh with a tuned E
        ("stepped_beam", {"base_displacement": 2e-3, "E": 2.5e11, "zeta1": 0.02,
                          "zeta2": 0.01, "gravity": 5.0},
         {"base_command": 2e-3, "E": 2.5e11, "zeta1": 0.02, "zeta2": 0.01,
          "gravity": 5.0}),
    ],
)
def test_input_driven_system_equals_the_scene_built_at_the_values(
    scene, values, native
) -> None:
    from ancf_core.scenes import get_scene
    from fmu.native import native_parameters

    opts = {"n_elements": 2} if scene == "helicoseir" else {}
    ds, _, _ = build_drive_scene(scene, opts)
    system = ds.system
    names = [v.name for v in ds.variables]
    for k, x in values.items():
        system.c[names.index(k)] = x
    recorded = {k: x for k, x in ds.options.items() if not isinstance(x, str)}
    params = native_parameters(scene, {**recorded, "max_step": 1e-3, "rho_inf": 0.8},
                               {**ds.starts, **values})
    for k, x in native.items():
        assert params[k] == x
    model = get_scene(scene).make(params, compiled=False).model
    q, v = _state(system, 3)
    df, dK, dC, dM = _compare(system, model, q, v)
    # one summation order against another of the same terms: round-off only
    # (measured <= 2e-16 for f and K, 9e-15 for the beam's C: Rayleigh's alpha, beta
    # from the basis of unit ratios instead of eq. 4 at the values)
    assert dM < 1e-14
    assert df < 1e-12 and dK < 1e-12 and dC < 1e-12, (df, dK, dC)


def test_rotating_strip_terms_equal_its_scene_at_the_values() -> None:
    # Beam3D: E scales four rows, the density M and rhoIp; Rayleigh with the modal
    # frequencies scaled by sqrt(E / density) (exact: unstressed reference modes)
    from ancf_core.scenes import get_scene
    from fmu.native import native_parameters

    values = {"hub_speed": 0.4, "E": 2e7, "density": 900.0, "zeta1": 0.03,
              "zeta2": 0.01, "gravity": 9.0}
    opts = {"n_elements": 2}
    ds, _, _ = build_drive_scene("rotating_strip", opts)
    names = [v.name for v in ds.variables]
    for k, x in values.items():
        ds.system.c[names.index(k)] = x
    params = native_parameters("rotating_strip",
                               {**opts, "max_step": 1e-3, "rho_inf": 0.8},
                               {**ds.starts, **values})
    assert params["omega"] == 0.4 and params["spin_up_time"] == 0.0
    model = get_scene("rotating_strip").make(params, compiled=False).model
    q, v = _state(ds.system, 5)
    df, dK, dC, dM = _compare(ds.system, model, q, v)
    assert dM < 1e-14  # as above (measured <= 2e-16)
    assert df < 1e-12 and dK < 1e-12 and dC < 1e-12, (df, dK, dC)
