"""The continuation uses the package's one NewtonOptions and NewtonDidNotConverge.

Issue 12, item 1: helicoseir_study.continuation re-exports ancf_core.solvers.newton's
NewtonOptions (the same class); its NewtonDidNotConverge is the solver's failure made
a ContinuationError as well (a branch whose start fails ends as ``newton_failed``).
"""

from __future__ import annotations

import numpy as np
import pytest

import ancf_core.solvers.errors as solver_errors
import helicoseir_study.continuation as cont
import helicoseir_study.continuation.corrector as corrector
import helicoseir_study.continuation.options as options
import helicoseir_study.continuation.protocol as protocol
import helicoseir_study.study as study
import helicoseir_study.two_parameter as two_parameter
from ancf_core.solvers.newton import NewtonOptions


@pytest.mark.parametrize(
    "module", [cont, options, corrector, study, two_parameter], ids=lambda m: m.__name__
)
def test_continuation_modules_bind_the_one_newton_options(module):
    assert module.NewtonOptions is NewtonOptions


def test_continuation_defaults_are_the_continuation_preset():
    # former continuation/options.py defaults: tol 1e-10, max_iter 10, factor 1e6
    assert cont.ContinuationOptions().newton == NewtonOptions.continuation()
    assert NewtonOptions.continuation().max_iterations == 10


def test_continuation_refuses_options_without_an_absolute_tolerance():
    # The corrector's test is ||F||_inf <= residual_atol; the time integrators'
    # defaults have residual_atol = 0, which no residual meets.
    with pytest.raises(ValueError, match="newton.residual_atol=0.0"):
        cont.ContinuationOptions(newton=NewtonOptions())


def test_the_continuation_failure_is_the_solver_failure():
    assert cont.NewtonDidNotConverge is protocol.NewtonDidNotConverge
    assert issubclass(cont.NewtonDidNotConverge, solver_errors.NewtonDidNotConverge)
    assert issubclass(cont.NewtonDidNotConverge, cont.ContinuationError)
    # u^2 + 1 = 0 has no real root (analytic): Newton cannot converge.
    no_root = cont.CallableProblem(
        lambda u, p: u**2 + 1.0, lambda u, p: np.diag(2.0 * u), lambda u, p: 0.0 * u
    )
    with pytest.raises(solver_errors.NewtonDidNotConverge) as info:
        cont.solve_at(no_root, np.array([0.5]), 0.0)
    assert isinstance(info.value, cont.ContinuationError) and info.value.t is None
    branch = cont.continuation(
        no_root, "natural", cont.ContinuationOptions(max_steps=2), u0=[0.5], param0=0.0
    )
    assert branch.status == "newton_failed" and len(branch) == 0
