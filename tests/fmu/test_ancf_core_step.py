"""The step functions ancf_core generates go through the FMU pipeline unchanged.

Integration check of the contract in docs/CONTRACTS.md between
``ancf_core.solvers.integrators.step_codegen.build_step_functions`` and `fmu`: the
pinned
flexible pendulum scene with 2 elements, as a StepModel without inputs, built, validated
and
compared with the in-process run of the same Functions. Slow (about 5 s of C
compilation)
and dependent on another package's evolving API, hence outside the default suite.
"""

from __future__ import annotations

from pathlib import Path

import fmpy.validation
import pytest

from fmu.check import check_fmu
from fmu.package import build_fmu
from fmu.step_model import Quantity, StepModel


@pytest.mark.slow
def test_pendulum_step_functions_become_a_valid_matching_fmu(tmp_path: Path) -> None:
    from ancf_core.scenes import get_scene
    from ancf_core.solvers.integrators.step_codegen import build_step_functions

    model = get_scene("pendulum").make({"n_elements": 2}).model
    q0, v0 = model.initial_state()
    fns = build_step_functions(
        model.force_function(),
        model.mass_matrix(),
        0,
        q0=q0,
        v0=v0,
        rho_inf=0.9,
        newton_iterations=4,
        solver="newton",
    )
    p = model.parameter_vector()
    step_model = StepModel(
        name="pendulum",
        init_fn=fns.init,
        step_fn=fns.step,
        output_fn=fns.output,
        reinit_fn=fns.reinit,
        inputs=(),
        parameters=tuple(Quantity(f"p[{i}]", start=float(v)) for i, v in enumerate(p)),
        outputs=tuple(Quantity(f"q[{i}]") for i in range(fns.n_y)),
        max_step=1e-3,
        newton_tolerance=1e-8,  # [N]: forces O(1..100) N, 4 Newton iterations converge
    )
    path = build_fmu(step_model, tmp_path / "pendulum.fmu")
    assert fmpy.validation.validate_fmu(str(path)) == []
    report = check_fmu(path, step_model, stop_time=0.1, step=1e-2)
    assert report["problems"] == []
    assert report["max_relative_difference"] <= 1e-8  # generated C vs CasADi VM
