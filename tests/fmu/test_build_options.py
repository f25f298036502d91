"""The FMU build options refuse a value through the one parameter schema
(ancf_core.parameters, fmu.build_options; issue 15)."""

from __future__ import annotations

import pytest

import fmu.build_options as build_options
from ancf_core.scenes import get_scene
from fmu.scenes import step_model_for_scene


@pytest.mark.parametrize(
    ("scene", "options", "schema"),
    [
        ("cantilever", {"max_step": -1.0}, "MAX_STEP"),
        ("cantilever", {"rho_inf": 1.5}, "RHO_INF"),
        ("helicoseir", {"rho_inf": float("nan")}, "RHO_INF"),
        ("helicoseir", {"torque_input": 2.0}, "TORQUE_INPUT"),
        ("oscillator", {"newton_iterations": 2.5}, "NEWTON_ITERATIONS"),
        ("dc_motor", {"max_step": 0.0}, "MAX_STEP"),
    ],
)
def test_fmu_build_options_refuse_through_the_schema(scene, options, schema):
    # the FMU's spelling NAME=VALUE must be REQUIREMENT, both parts from the schema
    par = getattr(build_options, schema)
    ((name, value),) = options.items()
    with pytest.raises(ValueError) as info:
        step_model_for_scene(scene, options)
    assert str(info.value) == f"{name}={value!r} must be {par.requirement}"
    with pytest.raises(ValueError):
        par.convert(value)  # the schema itself refuses the value


def test_fmu_scene_option_refused_as_the_scene_refuses_it():
    # a scene parameter given as an FMU build option: the scene's own message
    scene = get_scene("cantilever").parameter("n_elements")
    with pytest.raises(ValueError) as by_scene:
        scene.convert(2.5)
    with pytest.raises(ValueError) as by_fmu:
        step_model_for_scene("cantilever", {"n_elements": 2.5})
    assert str(by_fmu.value) == str(by_scene.value)
