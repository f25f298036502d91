"""One NewtonOptions and one NewtonDidNotConverge for every solver (issue 12, item 1).

The class lives in ancf_core.solvers.newton; the modules that used to define their own
re-export it. These tests fail if a copy comes back (a second class definition in the
sources, or a module binding a different object) or if bad options are accepted.
"""

from __future__ import annotations

import ast
import importlib
import math
from pathlib import Path

import numpy as np
import pytest

from ancf_core.solvers.errors import IntegratorError, NewtonDidNotConverge
from ancf_core.solvers.newton import NewtonOptions, solve_newton

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("ancf_core", "helicoseir_study", "fmu")

#: every module of ancf_core that names NewtonOptions: each must bind the one class
USERS = (
    "ancf_core.solvers.integrators",
    "ancf_core.solvers.integrators.generalized_alpha",
    "ancf_core.solvers.integrators.step_codegen",
    "ancf_core.solvers.engine.integrator",
    "ancf_core.solvers.engine.flow",
    "ancf_core.solvers.engine.runtime",
    "ancf_core.solvers.static",
)


def _class_definitions(name: str) -> list[str]:
    found = []
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            tree = ast.parse(path.read_text(encoding="utf-8"))
            found += [
                str(path.relative_to(ROOT))
                for node in ast.walk(tree)
                if isinstance(node, ast.ClassDef) and node.name == name
            ]
    return found


def test_newton_options_is_defined_once():
    assert _class_definitions("NewtonOptions") == ["ancf_core/solvers/newton.py"]


def test_newton_did_not_converge_is_defined_once_plus_the_continuation_subclass():
    # The continuation's is a subclass (also a ContinuationError, for the branch
    # status); tests/helicoseir_study/test_one_newton.py checks it derives from this.
    assert _class_definitions("NewtonDidNotConverge") == [
        "ancf_core/solvers/errors.py",
        "helicoseir_study/continuation/protocol.py",
    ]


@pytest.mark.parametrize("module", USERS)
def test_every_user_binds_the_one_class(module):
    assert importlib.import_module(module).NewtonOptions is NewtonOptions


def test_solver_defaults_are_instances_of_the_one_class():
    from ancf_core.solvers.engine.flow import FLOW_NEWTON
    from ancf_core.solvers.engine.integrator import ENGINE_NEWTON
    from ancf_core.solvers.integrators import GeneralizedAlpha
    from ancf_core.solvers.static import StaticOptions

    for options in (
        FLOW_NEWTON,
        ENGINE_NEWTON,
        GeneralizedAlpha().newton,
        StaticOptions().newton,
    ):
        assert type(options) is NewtonOptions


def test_presets_keep_the_former_classes_defaults():
    # Defaults of the three classes before unification (commit 4d9c4fc):
    # integrators/generalized_alpha.py, solvers/newton.py, continuation/options.py.
    assert NewtonOptions() == NewtonOptions(
        max_iterations=15,
        increment_rtol=1e-10,
        increment_atol=1e-12,
        residual_rtol=1e-8,
        modified=False,
        contraction_limit=0.5,
    )
    static = NewtonOptions.static()
    assert (static.residual_rtol, static.residual_atol) == (1e-10, 1e-12)
    assert (static.increment_rtol, static.increment_atol) == (1e-11, 1e-11)
    assert static.max_iterations == 30
    cont = NewtonOptions.continuation()
    assert (cont.tol, cont.max_iter, cont.divergence_factor) == (1e-10, 10, 1e6)
    assert cont.residual_rtol == 0.0
    from ancf_core.solvers.static import StaticOptions

    assert StaticOptions().newton.max_iterations == 25  # static.py's own default


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(max_iterations=0), "max_iterations=0"),
        (dict(max_iterations=2.0), "max_iterations=2.0"),
        (dict(max_iterations=True), "max_iterations=True"),
        (dict(increment_rtol=-1e-10), "increment_rtol=-1e-10"),
        (dict(increment_atol=math.inf), "increment_atol=inf"),
        (dict(residual_rtol=math.nan), "residual_rtol=nan"),
        (dict(residual_atol=-1.0), "residual_atol=-1.0"),
        (dict(increment_rtol=0.0, increment_atol=0.0), "increment_atol=0.0"),
        (dict(residual_rtol=0.0), "residual_atol=0.0 and residual_rtol=0.0"),
        (dict(divergence_factor=1.0), "divergence_factor=1.0"),
        (dict(divergence_factor=math.nan), "divergence_factor=nan"),
        (dict(modified="yes"), "modified='yes'"),
        (dict(contraction_limit=0.0), "contraction_limit=0.0"),
        (dict(contraction_limit=1.0), "contraction_limit=1.0"),
    ],
)
def test_bad_options_are_refused_naming_the_value(kwargs, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")) as info:
        NewtonOptions(**kwargs)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: NewtonOptions.continuation(tol=0.0), "tol=0.0"),
        (lambda: NewtonOptions.continuation(max_iter=0), "max_iterations=0"),
        (lambda: NewtonOptions.continuation(divergence_factor=0.5), "divergence"),
        (lambda: NewtonOptions.static(step_tol=-1.0), "increment_rtol=-1.0"),
    ],
)
def test_presets_refuse_bad_values(build, message):
    with pytest.raises(ValueError, match=message):
        build()


def test_compiled_engine_refuses_an_absolute_residual_tolerance():
    # The C engine's residual test is relative only (engine.c); an absolute term
    # would be silently ignored.
    from ancf_core.solvers.engine.integrator import CompiledAlpha

    with pytest.raises(ValueError, match="residual_atol=0.001"):
        CompiledAlpha(newton=NewtonOptions(residual_atol=1e-3))


def test_static_preset_solves_to_its_tolerance():
    # u^2 = 2: the root sqrt(2) (analytic); Newton from 1 converges quadratically, so
    # the residual test 2-norm <= atol + rtol * scale decides at 1e-12 + 1e-10 * 2.
    res = solve_newton(
        lambda u: u**2 - 2.0,
        lambda u: np.diag(2.0 * u),
        np.array([1.0]),
        NewtonOptions.static(),
        scale=2.0,
    )
    assert res.converged
    assert abs(res.u[0] - math.sqrt(2.0)) < 1e-10
    stopped = solve_newton(
        lambda u: u**2 - 2.0,
        lambda u: np.diag(2.0 * u),
        np.array([1.0]),
        NewtonOptions.static(max_iter=1),
    )
    # one step from 1 gives 1.5 (residual 0.25): not converged, and says so
    assert not stopped.converged and stopped.u[0] == 1.5
    assert "1 iterations" in stopped.message


def test_newton_failure_outside_time_stepping_has_no_time():
    exc = NewtonDidNotConverge("no root")
    assert isinstance(exc, IntegratorError) and exc.t is None
    assert NewtonDidNotConverge("diverged", t=0.25).t == 0.25
