"""The generated generalized-alpha step on stiff, lightly loaded (steel) models.

On a steel structure the residual ||M a - f||_inf of a converged Newton iterate sits at
its round-off floor eps |K| |q| (EA / l ~ 1e6 N/m, loads ~ mN), above 1e-8 of the force
scale: the generated step must accept it as the Python integrator does
(``GeneralizedAlpha._newton``: floor 1e3 eps max|S| |q| once the increment is within
tolerance). Reference: the Python generalized-alpha, the same scheme at the same step,
whose Newton stops at an estimated error <= 1e-12 + 1e-10 ||q||_inf per step
(``NewtonOptions`` defaults); the generated step runs 4 full Newton iterations to
round-off, so the two differ by about that Newton tolerance.
"""

from __future__ import annotations

import numpy as np
import pytest

from ancf_core.scene_simulation import simulate_scene
from ancf_core.scenes import get_scene
from ancf_core.solvers.integrators import GeneralizedAlpha, GeneratedGeneralizedAlpha
from ancf_core.solvers.integrators.step_codegen import build_step_functions
from ancf_core.solvers.simulate import simulate

# steel wire, diameter 1 mm: EA = 2.06e11 * 7.85e-7 m2 = 1.6e5 N, EI = E pi d^4 / 64
# = 1.0e-2 N m2, mu = 7850 * 7.85e-7 = 6.2e-3 kg/m; 8 elements of 0.125 m: EA / l =
# 1.3e6 N/m against a weight of 7.6e-3 N per element
STEEL_WIRE = {"EA": 1.6e5, "EI": 1.0e-2, "mu": 6.2e-3, "gravity": 9.81, "n_elements": 8}
# the rotating strip in steel: E = 2.1e11 Pa, 7850 kg/m3 (EA = 3.2e5 N, l = 0.175 m)
STEEL_STRIP = {"E": 2.1e11, "density": 7850.0, "n_elements": 4, "spin_up_time": 0.1}


def test_steel_residual_sits_above_the_old_relative_tolerance_but_at_its_floor():
    # the case the round-off floor is for: the first step's residual after 4 Newton
    # iterations exceeds 1e-8 * max|f0| (the generated step's relative tolerance), and
    # res_floor reports that it is at round-off
    model = get_scene("cantilever").make(STEEL_WIRE).model
    q0, v0 = model.initial_state()
    fns = build_step_functions(
        model.force_function(),
        model.mass_matrix(),
        0,
        q0=q0,
        v0=v0,
        rho_inf=0.8,
        newton_iterations=4,
        tangent_fn=model.tangent_function(),
    )
    p = model.parameter_vector()
    x0 = fns.init([], p, 0.0)
    _, _, res, floor = fns.step(x0, [], p, 0.0, 1e-3)
    scale = float(np.max(np.abs(model.force(q0, v0, 0.0))))
    assert float(res) > 1e-8 * scale
    assert float(res) <= float(floor)


def test_steel_cantilever_runs_with_generated_alpha_and_matches_python():
    # `ancf simulate cantilever --integrator generated_alpha` (compiled step);
    # before the floor it failed at the first step (residual 3.2e-10 N > 7.6e-11 N)
    common = dict(t_end=0.2, dt=1e-3, n_output=10, rho_inf=0.8)
    gen = simulate_scene(
        "cantilever", STEEL_WIRE, integrator="generated_alpha", **common
    )
    ref = simulate_scene(
        "cantilever", STEEL_WIRE, integrator="generalized_alpha", **common
    )
    assert gen.attrs["status"] == "completed", gen.attrs.get("message")
    assert gen.sizes["time"] == 11
    # Newton tolerance 1e-10 m per step (|q| ~ 1 m) carried over 200 steps of a
    # lightly damped beam: 1e-9 m; measured ~1e-13 m
    for name in ("tip_u", "tip_w"):
        np.testing.assert_allclose(gen[name], ref[name], rtol=0, atol=1e-9)
    # the tip moves by millimetres, so the comparison is not between two rest states
    assert float(np.max(np.abs(ref["tip_w"]))) > 1e-4


def test_steel_rotating_strip_generated_step_matches_python():
    # the thin 3D beam in the spinning hub frame (CasADi's evaluator: compiling this
    # step takes minutes: 233 s wall measured at 7b1f1f9, `bench_simulate.py --strip`)
    sm = get_scene("rotating_strip").make(STEEL_STRIP)
    times = np.linspace(0.0, 0.2, 11)
    runs = [
        simulate(
            sm.model,
            integ,
            0.2,
            dt=2e-3,
            initial_state=sm.initial_state,
            output_times=times,
        )
        for integ in (
            GeneralizedAlpha(rho_inf=0.8),
            GeneratedGeneralizedAlpha(rho_inf=0.8, compile=False, steps_per_call=5),
            # modified Newton: 2 iteration matrices per step, 6 iterations (one matrix
            # is not enough here: residual 1.9e-9 N after 8 iterations at the 1st step)
            GeneratedGeneralizedAlpha(
                rho_inf=0.8, compile=False, newton_iterations=6, jacobian_updates=2
            ),
        )
    ]
    ref, gen, modified = runs
    for run in (gen, modified):
        assert run.status == "completed", run.message
        # as above: 1e-10 m per step, 100 steps; measured 4e-12 m (|q| = 1)
        np.testing.assert_allclose(run.q, ref.q, rtol=0, atol=1e-9)
    assert float(np.max(np.abs(ref.q[-1] - ref.q[0]))) > 1e-2  # the strip has moved


def test_jacobian_updates_is_validated():
    with pytest.raises(ValueError, match="jacobian_updates"):
        GeneratedGeneralizedAlpha(jacobian_updates=0)
    model = get_scene("cantilever").make({"n_elements": 2}).model
    q0, v0 = model.initial_state()
    with pytest.raises(ValueError, match="jacobian_updates"):
        build_step_functions(
            model.force_function(),
            model.mass_matrix(),
            0,
            q0=q0,
            v0=v0,
            solver="fast_newton",
            jacobian_updates=1,
        )
