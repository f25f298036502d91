"""The driven 3D chain settles on the continuation's mode-2 whirl (issue 17, item 4).

The simulation (helicoseir scene, 3D inertial frame, crank drive, compiled
generalized-alpha) and the reference (helicoseir_study's continuation of branch 2 at the
final speed, moved to the crank by the exact centrifugal load of a rigid shift, with the
crank's lag from the drag-torque balance; reports/helicoseir_spinup.py) share only the
chain's discretization: the comparison tests the time integration, the crank drive and
the air drag against the study's equilibrium equations.  Tolerances derived in
reports/helicoseir_spinup.py (TOLERANCE, LAG_TOLERANCE_DEG).
"""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

REPORTS = Path(__file__).resolve().parents[2] / "reports"


@pytest.fixture(scope="module")
def spinup():
    """The report script, loaded from its file (reports/ is not a package)."""
    sys.path.insert(0, str(REPORTS))  # its own imports (_common, scenes_report)
    try:
        spec = importlib.util.spec_from_file_location(
            "helicoseir_spinup", REPORTS / "helicoseir_spinup.py"
        )
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(REPORTS))
    return module


def test_crank_shift_of_zero_is_the_branch_point(spinup):
    """a = 0: the shifted problem is the study's own, so Newton stays at the branch
    point (residual at the study's Newton tolerance); a = 1 cm moves the free end by
    O(a) (the imperfection the report states)."""
    from helicoseir_study.chain import ChainModel
    from helicoseir_study.study import quasi_equilibria_at

    _, params = spinup.scene_chain(6)
    chain = ChainModel(params, planar=True)
    branch = quasi_equilibria_at(params, 2, [11.0])[0]
    ok, pos, _ = spinup.crank_equilibrium(chain, branch["q"], 11.0, 0.0)
    assert ok
    np.testing.assert_allclose(pos, branch["positions"], atol=1e-9)
    ok, pos, _ = spinup.crank_equilibrium(chain, branch["q"], 11.0, -0.01)
    assert ok
    shift = np.hypot(*pos[-1, :2]) - branch["free_end_radius"]
    assert 0.1 * 0.01 < abs(shift) < 3 * 0.01


@pytest.mark.slow
def test_spin_up_settles_on_the_mode2_branch(spinup, tmp_path):
    """6 elements, spun from 9 to 11 rad/s (1.27 omega_2) in mode 2's shape: settles
    (free-end radius spread < 5 % over the last fifth) with branch 2's one axis
    crossing, at the radius of branch 2 moved to the crank within TOLERANCE (0.3 %,
    second order in the drag), and the crank leads the chain's plane by the lag of the
    drag-torque balance within 2 deg (~1 min CPU)."""
    from helicoseir_study.chain import ChainModel

    drive = spinup.QUICK_DRIVES[2]
    chain_values, params = spinup.scene_chain(6)
    chain = ChainModel(params, planar=True)
    entry, ds, rho, ref = spinup.run_mode(
        tmp_path, 2, drive, chain_values, params, chain
    )
    assert entry["status"] == "completed"
    assert entry["settled_spread"] < spinup.SETTLE_RTOL
    assert entry["settled_crossings"] == entry["branch_crossings"] == 1
    np.testing.assert_allclose(
        entry["settled_radius"], entry["lag_branch_radius"], rtol=spinup.TOLERANCE
    )
    assert abs(entry["settled_lag_deg"] - entry["predicted_lag_deg"]) < (
        spinup.LAG_TOLERANCE_DEG
    )
    # the crank's imperfection is real: the bare branch is further off than the bound
    assert abs(entry["rel_diff_branch_pct"]) > 100 * spinup.TOLERANCE
