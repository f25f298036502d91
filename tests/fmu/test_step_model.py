"""StepModel / Quantity validation and the scene table (errors name the bad value)."""

from __future__ import annotations

import dataclasses

import casadi as ca
import pytest

from fmu.scenes import oscillator_step_model, scene_names, step_model_for_scene
from fmu.step_model import Quantity, StepModel


def _toy_functions(
    nx: int = 2, nu: int = 1, np_: int = 1, ny: int = 1
) -> dict[str, ca.Function]:
    x, u, p = ca.SX.sym("x", nx), ca.SX.sym("u", nu), ca.SX.sym("p", np_)
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    y = ca.vertcat(*[x[0]] * ny)
    return {
        "init_fn": ca.Function("init", [u, p, t], [ca.DM.zeros(nx) + 0 * t]),
        "step_fn": ca.Function("step", [x, u, p, t, h], [x + h, y, 0 * h]),
        "output_fn": ca.Function("output", [x, u, p, t], [y]),
    }


def _model(**overrides: object) -> StepModel:
    kwargs: dict[str, object] = dict(
        name="toy",
        inputs=(Quantity("u", "N"),),
        parameters=(Quantity("k", "N/m", start=1.0),),
        outputs=(Quantity("y", "m"),),
        max_step=1e-3,
        newton_tolerance=1e-9,
        **_toy_functions(),
    )
    kwargs.update(overrides)
    return StepModel(**kwargs)  # type: ignore[arg-type]


def test_valid_toy_model_has_the_declared_sizes() -> None:
    sm = _model()
    assert (sm.nx, sm.nu, sm.np, sm.ny) == (2, 1, 1, 1)
    assert set(sm.functions()) == {"init", "step", "output"}


@pytest.mark.parametrize(
    ("overrides", "fragment"),
    [
        ({"name": "bad-name"}, "bad-name"),
        ({"max_step": 0.0}, "max_step=0.0"),
        ({"newton_tolerance": float("nan")}, "newton_tolerance=nan"),
        ({"max_substep_halvings": 31}, "max_substep_halvings=31"),
        (
            {"outputs": (Quantity("y", "m"), Quantity("y2", "m"))},
            "output 1 (y) has size 1, expected 2",
        ),
        ({"inputs": ()}, "input 0 (u) has size 1, expected 0"),
        ({"parameters": (Quantity("u", "N"),)}, "'u' is used twice"),
        ({"parameters": (Quantity("max_step", "s"),)}, "'max_step' is reserved"),
        ({"step_fn": _toy_functions()["output_fn"]}, "step_fn has 4 inputs"),
        ({"init_fn": "not a function"}, "init_fn must be a casadi.Function"),
        ({"parameters": (Quantity("k", start=5.0, max=1.0),)}, "start=5.0 > max=1.0"),
    ],
)
def test_invalid_step_models_raise_naming_the_value(
    overrides: dict[str, object], fragment: str
) -> None:
    with pytest.raises(
        ValueError,
        match=fragment.replace("(", r"\(").replace(")", r"\)").replace(".", r"\."),
    ):
        _model(**overrides)


@pytest.mark.parametrize(
    ("kwargs", "fragment"),
    [
        ({"name": "der(x)"}, "der"),
        ({"name": "1abc"}, "1abc"),
        ({"name": "ok", "start": float("inf")}, "start=inf"),
        ({"name": "ok", "min": 2.0, "max": 1.0}, "min=2.0 > max=1.0"),
        ({"name": "ok", "unit": "m\u00b2"}, "unit"),
    ],
)
def test_invalid_quantities_raise(kwargs: dict[str, object], fragment: str) -> None:
    with pytest.raises(
        ValueError,
        match=fragment.replace("(", r"\(").replace(")", r"\)").replace(".", r"\."),
    ):
        Quantity(**kwargs)  # type: ignore[arg-type]


def test_structured_names_with_dots_and_indices_are_accepted() -> None:
    assert Quantity("tip.r[1]", "m").name == "tip.r[1]"


def test_step_model_is_frozen() -> None:
    with pytest.raises(dataclasses.FrozenInstanceError):
        _model().max_step = 1.0  # type: ignore[misc]


def test_scene_table_knows_the_oscillator_and_explains_the_others() -> None:
    # every ancf_core scene has an FMU (issue 12; the toy scenes besides)
    from ancf_core.scenes import SCENES

    assert set(scene_names()) == set(SCENES) | {"dc_motor", "oscillator"}
    assert step_model_for_scene(
        "oscillator", {"newton_iterations": 3}
    ).build_options == (("newton_iterations", 3.0),)
    with pytest.raises(ValueError, match="unknown scene 'nope'"):
        step_model_for_scene("nope")
    with pytest.raises(ValueError, match="no build option 'stiffness'"):
        step_model_for_scene("oscillator", {"stiffness": 1.0})
    with pytest.raises(ValueError, match="newton_iterations=2.5"):
        step_model_for_scene("oscillator", {"newton_iterations": 2.5})


def test_oscillator_step_output_is_the_output_function_at_the_new_state() -> None:
    # The contract: y of step equals output(x_next, u, p, t + h).
    sm = oscillator_step_model()
    p = sm.start_parameters()
    x = sm.init_fn(0.3, p, 0.0)
    x1, y1, res, floor = sm.step_fn(x, 0.3, p, 0.0, 1e-3)
    y_ref = sm.output_fn(x1, 0.3, p, 1e-3)
    assert float(ca.norm_inf(y1 - y_ref)) <= 1e-15 * float(ca.norm_inf(y_ref))
    assert float(res) <= sm.newton_tolerance


def test_a_three_output_step_gets_a_zero_round_off_floor() -> None:
    # [x_next, y, res_norm] is still accepted: res_floor = 0 keeps the pure absolute
    # test res_norm <= newton_tolerance
    sm = _model()
    assert sm.step_fn.n_out() == 4 and sm.step_fn.name_out(3) == "res_floor"
    x1, y1, res, floor = sm.step_fn([1.0, 2.0], 0.0, 1.0, 0.0, 1e-3)
    assert float(floor) == 0.0 and float(res) == 0.0  # constructed zeros, not rounded
