"""The one parameter schema (ancf_core.parameters): its checks, and that scenes and
sweeps refuse a value through it (issue 15; the FMU build options:
tests/fmu/test_build_options.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ancf_core.parameters import Bounds, Parameter


def _message(par, value) -> str:
    with pytest.raises(ValueError) as info:
        par.convert(value)
    return str(info.value)


# --- the schema's own checks ---------------------------------------------------------


def test_bounds_ends_inclusive_and_exclusive():
    # the ends themselves decide: [0, 1] holds both, (0, 1) neither, half-open one
    closed = Bounds(0.0, 1.0)
    opened = Bounds(0.0, 1.0, lower_inclusive=False, upper_inclusive=False)
    half = Bounds(0.0, 1.0, upper_inclusive=False)
    assert (0.0 in closed, 1.0 in closed) == (True, True)
    assert (0.0 in opened, 1.0 in opened, 0.5 in opened) == (False, False, True)
    assert (0.0 in half, 1.0 in half) == (True, False)
    assert math.nextafter(1.0, 0.0) in half  # the largest double below the open end
    assert -1e-300 not in closed
    assert (closed.text(), opened.text(), half.text()) == (
        "in [0, 1]",
        "in (0, 1)",
        "in [0, 1)",
    )
    assert Bounds(1.0).text() == ">= 1" and Bounds(upper=0.0).text() == "<= 0"
    with pytest.raises(ValueError, match="lower=2.0 > upper=1.0"):
        Bounds(2.0, 1.0)


def test_convert_kinds_and_one_line_refusals_naming_the_value():
    x = Parameter("E", 1.0, "Pa", "Young's modulus", bound="positive")
    assert x.convert("2e11") == 2e11 and isinstance(x.convert(3), float)
    n = Parameter("n", 4, "1", "elements", kind="int", bound=Bounds(1, 10))
    assert n.convert("8") == 8 and isinstance(n.convert(8.0), int)
    choice = Parameter("model", "2d", "", "model", kind="str", choices=("2d", "3d"))
    flag = Parameter("stability_3d", True, "1", "3D stability", kind="bool")
    assert [flag.convert(v) for v in ("yes", "0", True, np.bool_(False))] == [
        True,
        False,
        True,
        False,
    ]
    refusals = [
        (x, "-1", "parameter E='-1': must be positive"),
        (x, 0.0, "parameter E=0.0: must be positive"),
        (x, "soft", "parameter E='soft': expected a number"),
        (x, True, "parameter E=True: expected a number"),  # a bool is not a number
        (x, "nan", "parameter E='nan': must be finite (not NaN/inf)"),
        (n, 2.5, "parameter n=2.5: expected an integer"),
        (n, 11, "parameter n=11: must be in [1, 10]"),
        (choice, "4d", "parameter model='4d': must be one of 2d, 3d"),
        (flag, "maybe", "parameter stability_3d='maybe': expected true or false"),
        (
            Parameter("scene", None, "", "scene", kind="str"),
            "  ",
            "parameter scene: empty value",
        ),
    ]
    for par, value, message in refusals:
        text = _message(par, value)
        assert text == message and "\n" not in text


def test_requirement_spells_the_domain():
    assert Parameter("h", 1e-3, "s", "step", bound="positive").requirement == (
        "finite and > 0"
    )
    assert Parameter("c", 0.0, "1", "c", bound="nonnegative").requirement == (
        "finite and >= 0"
    )
    assert Parameter("r", 0.8, "1", "r", bound=Bounds(0, 1)).requirement == "in [0, 1]"
    assert Parameter("w", 0.0, "rad s-1", "w").requirement == "finite"
    assert Parameter("n", 1, "1", "n", kind="int", bound=Bounds(1)).requirement == (
        "an integer >= 1"
    )
    flag = Parameter("t", 0, "1", "t", kind="int", bound=Bounds(0, 1))
    assert flag.requirement == "0 or 1"
    top = Parameter(
        "top", "pinned", "", "top", kind="str", choices=("pinned", "clamped")
    )
    assert top.requirement == "'pinned' or 'clamped'"


def test_schema_refuses_a_bad_table_entry():
    with pytest.raises(ValueError, match="unknown kind 'complex'"):
        Parameter("z", 0, "1", "z", kind="complex")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown bound 'odd'"):
        Parameter("z", 0, "1", "z", bound="odd")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="choices need kind 'str'"):
        Parameter("z", 0, "1", "z", choices=("a",))


# --- one conversion path --------------------------------------------------------------


@pytest.mark.parametrize("bad", ["1.5", "abc", "nan", True])
def test_sweep_and_scene_refuse_the_same_value_with_the_same_message(bad):
    from ancf_core.cli.sweep_studies import get_study
    from ancf_core.scenes import get_scene
    from ancf_core.sweep import SweepParameter

    scene = get_scene("pendulum").parameter("n_elements")
    table = get_study("simulate").parameter_table({"scene": "pendulum"})
    swept = table["n_elements"]
    assert isinstance(swept, SweepParameter) and isinstance(swept, Parameter)
    assert _message(swept, bad) == _message(scene, bad)
    # the sweep keeps no range (a negative E is a failed grid point, in the task), the
    # scene does: the same schema with and without its bounds
    assert table["E"].convert("-1") == -1.0
    assert _message(get_scene("pendulum").parameter("E"), "-1") == (
        "parameter E='-1': must be positive"
    )
