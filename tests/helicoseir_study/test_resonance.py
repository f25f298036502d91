"""Resonances of the inertial-frame shooting: resonance_distance and near_resonance.

Independent reference: the rotating-frame (gyroscopic) eigenvalues s of the same chain
about the direct (rotating-frame) equilibrium at the same omega
(``chain.gyroscopic_eigenvalues``, dense, all 2 n): the coordinate change between the
frames is the rotation R(omega t), the identity after one revolution, so the exact
Floquet multipliers over T = 2 pi / omega are exp(s T) and a resonance is a
rotating-frame frequency at an integer multiple k of omega.  The inertial shooting's
multipliers are those of the discrete (generalized-alpha) map: their phase error for
a mode at k omega is ~2 pi k (2 pi k / N)^2 / 12 over N steps per revolution (the
trapezoidal rule's period error (omega h)^2 / 12, generalized-alpha being second
order: Chung & Hulbert 1993), so the prediction is compared on the modes the scheme
places within the threshold, and agreement is the ratio 4 of O(h^2) per doubling of
N.
"""

import math

import numpy as np
import pytest

from helicoseir_study.chain import ChainModel, ChainParameters, gyroscopic_eigenvalues
from helicoseir_study.continuation import (
    BranchPoint,
    NewtonDidNotConverge,
    NewtonOptions,
    collect,
    solve_at,
)
from helicoseir_study.inertial import (
    RESONANCE_THRESHOLD,
    InertialChainShooting,
    gyroscopic_resonance_distance,
    iter_past_resonances,
    revolution_multipliers,
)
from helicoseir_study.shooting import nontrivial_multipliers, resonance_distance
from helicoseir_study.study import StudyOptions, quasi_equilibria_at, run_study


# ------------------------------------------------------------- definitions
def test_resonance_distance_leaves_out_the_trivial_pair():
    # Two multipliers at 1 (the symmetry's), a pair 0.05 rad from 1 on the unit
    # circle, a damped one and a NaN (an absent value): |exp(0.05 i) - 1| =
    # 2 sin(0.025).
    pair = np.exp(0.05j), np.exp(-0.05j)
    mult = np.array([1.0 + 1e-4, 1.0 - 1e-4, *pair, 0.3, np.nan])
    assert resonance_distance(mult, 2) == pytest.approx(2 * math.sin(0.025), rel=1e-12)
    assert resonance_distance(mult, 0) == pytest.approx(1e-4, rel=1e-9)
    np.testing.assert_allclose(
        np.sort_complex(nontrivial_multipliers(mult[:5], 2)),
        np.sort_complex(np.array([*pair, 0.3])),
    )
    assert math.isnan(resonance_distance(np.array([1.0, 1.0]), 2))
    with pytest.raises(ValueError, match="n_trivial=3"):
        nontrivial_multipliers(np.ones(2), 3)


def test_gyroscopic_resonance_distance_of_a_known_spectrum():
    # s = +-i (2 omega + delta): mu = exp(+-2 pi i delta / omega), distance
    # 2 sin(pi delta / omega); the symmetry's zeros are removed by |s|, not by
    # |mu - 1| (where the resonant pair would be taken for them).
    omega, delta = 3.0, 0.01
    s = np.array([1e-9, -1e-9, 1j * (2 * omega + delta), -1j * (2 * omega + delta)])
    expected = 2 * math.sin(math.pi * delta / omega)
    assert gyroscopic_resonance_distance(s, omega, 2) == pytest.approx(expected)
    np.testing.assert_allclose(
        revolution_multipliers(s[2:], omega), np.exp(s[2:] * 2 * math.pi / omega)
    )
    with pytest.raises(ValueError, match="omega must be > 0"):
        revolution_multipliers(s, -1.0)


# ------------------------------------------------- against the gyroscopic s
def _shapes(p, mode, omegas_scaled):
    c2, c3 = ChainModel(p), ChainModel(p.with_model("3d"))
    omegas = [w * p.omega_scale for w in omegas_scaled]
    shapes = quasi_equilibria_at(p, mode, omegas, StudyOptions(stability_3d=False))
    free = c3.model.elim.free
    return c3, [c2.embed_3d(c2.model.expand(sh["q"]))[free] for sh in shapes], omegas


def _resolved(c3, q3, omega, n_steps):
    """Non-trivial gyroscopic eigenvalues whose multiplier the N-step scheme places
    within RESONANCE_THRESHOLD: phase error 2 pi k (2 pi k / N)^2 / 12 at k = |s| /
    omega (at 128 steps: k <= 2; a faster mode's discrete multiplier is not exp(s T)
    to that accuracy)."""
    s = gyroscopic_eigenvalues(c3, q3, omega, None)
    s = np.delete(s, np.argsort(np.abs(s))[:2])  # the rotation's zeros
    k = np.abs(s) / omega
    phase_error = 2 * math.pi * k * (2 * math.pi * k / n_steps) ** 2 / 12
    return s[phase_error <= RESONANCE_THRESHOLD]


def _inertial_distance(c3, q3, omega, n_steps):
    shooting = InertialChainShooting(c3, q3, omega, n_steps=n_steps)
    u, _ = solve_at(
        shooting,
        shooting.initial_unknowns(q3, omega),
        omega,
        NewtonOptions.continuation(tol=1e-10, max_iter=30),
    )
    return shooting.record(u, omega)["resonance_distance"]


def test_resonance_distance_converges_to_exp_sT_at_second_order():
    """4-element chain, mode 1 at 4.1 and 4.4 sqrt(g/L): its whirl mode's frequency
    tends to omega from above (k = 1, |mu - 1| ~ 0.06-0.07), the nearest resolved
    multiplier to 1.  The inertial shooting's distance approaches exp(s T)'s with
    the error ratio 4 of O(h^2) between 64 and 128 steps (measured 3.9 and 3.94; the
    band 3-5 leaves room for the O(h^3) numerical damping), and at 128 steps is within
    the scheme's k = 1 phase error (2 pi)^3 / (12 N^2) = 1.3e-3."""
    p = ChainParameters(n_elements=4)
    c3, q3s, omegas = _shapes(p, 1, [4.1, 4.4])
    for q3, omega in zip(q3s, omegas, strict=True):
        s = _resolved(c3, q3, omega, 128)
        d = np.abs(revolution_multipliers(s, omega) - 1.0)
        nearest = s[np.argmin(d)]
        assert abs(abs(nearest.imag) / omega - 1.0) < 0.02  # the k = 1 whirl mode
        predicted = float(np.min(d))
        assert predicted == pytest.approx(
            gyroscopic_resonance_distance(np.r_[0.0, 0.0, s], omega, 2)
        )
        err = [
            abs(_inertial_distance(c3, q3, omega, n) - predicted) for n in (64, 128)
        ]
        assert 3.0 < err[0] / err[1] < 5.0, err
        assert err[1] < (2 * math.pi) ** 3 / (12 * 128**2)


def test_near_resonance_at_a_predicted_k1_resonance():
    """6-element chain, mode 2: a rotating-frame frequency crosses omega near 3.58
    sqrt(g/L) (gyroscopic eigenvalues of the direct branch; the crossing located by
    a quadratic through three speeds).  At the predicted speed the inertial shooting
    (128 steps) has a multiplier within RESONANCE_THRESHOLD of 1, so the point is
    near_resonance; 0.03 sqrt(g/L) to either side, where exp(s T) is ~0.1 from 1
    (2 pi 0.56 0.03: the frequency moves by 0.56 omega per sqrt(g/L)), it is not (the
    discrete map's nearest multiplier there may be a faster mode's, which the
    scheme does not place at exp(s T): 0.038 at 3.549, measured; above 0.01 is what
    is asserted)."""
    p = ChainParameters(n_elements=6)
    bracket = [3.55, 3.575, 3.60]
    c3, q3s, omegas = _shapes(p, 2, bracket)
    ratios = []
    for q3, omega in zip(q3s, omegas, strict=True):
        s = _resolved(c3, q3, omega, 128)
        k1 = s[(s.imag > 0) & (np.abs(s.imag / omega - 1.0) < 0.05)]
        assert k1.size == 1  # one mode near k = 1 throughout the bracket
        ratios.append(float(k1[0].imag) / omega)
    a, b, c = np.polyfit(bracket, np.array(ratios) - 1.0, 2)
    roots = np.roots([a, b, c]).real
    w_res = float(roots[np.argmin(np.abs(roots - 3.575))])
    assert bracket[0] < w_res < bracket[-1]
    c3, q3s, omegas = _shapes(p, 2, [w_res - 0.03, w_res, w_res + 0.03])
    distance = [
        _inertial_distance(c3, q, w, 128) for q, w in zip(q3s, omegas, strict=True)
    ]
    predicted = [
        gyroscopic_resonance_distance(
            np.r_[0.0, 0.0, _resolved(c3, q, w, 128)], w, 2
        )
        for q, w in zip(q3s, omegas, strict=True)
    ]
    assert predicted[1] < 0.1 * RESONANCE_THRESHOLD  # the prediction: at resonance
    assert min(predicted[0], predicted[2]) > 5 * RESONANCE_THRESHOLD
    assert distance[1] < RESONANCE_THRESHOLD  # near_resonance
    assert min(distance[0], distance[2]) > RESONANCE_THRESHOLD  # not
    # at the resonance the distance converges to the prediction at O(h^2)
    # (measured 0.0193, 0.0058, 0.0024 at 64, 128, 256 steps against 0.0012)
    coarse = _inertial_distance(c3, q3s[1], omegas[1], 64)
    ratio = (coarse - predicted[1]) / (distance[1] - predicted[1])
    assert 3.0 < ratio < 5.0, ratio


# ------------------------------------------------------- the study's Dataset
def test_dataset_marks_the_out_of_plane_bifurcation_where_mode_2_stops():
    """4-element chain, mode 2, 64 steps per revolution: the direct branch's lowest
    rotating-frame frequency falls to 0 between 3.2325 and 3.2350 sqrt(g/L)
    (gyroscopic eigenvalues, computed here: a real pair appears, the planar shape's
    out-of-plane bifurcation, k = 0).  There the inertial fixed-point problem is
    singular; the scheme's dissipation makes the pitchfork imperfect and the inertial
    branch turns back at its fold, the point nearest the bifurcation, marked
    near_resonance, within 2 % below it (the imperfect fold's distance, measured
    1.5 % at 64 steps; at 128 the branch passes onto the out-of-plane branch)."""
    p = ChainParameters(n_elements=4, model="3d")
    c3, q3s, omegas = _shapes(ChainParameters(n_elements=4), 2, [3.2325, 3.235])
    smallest = []
    for q3, omega in zip(q3s, omegas, strict=True):
        s = gyroscopic_eigenvalues(c3, q3, omega, None)
        s = np.delete(s, np.argsort(np.abs(s))[:2])
        smallest.append(s[np.argmin(np.abs(s))])
    assert abs(smallest[0].real) < 1e-6 * abs(smallest[0])  # still a frequency
    assert abs(smallest[1].imag) < 1e-6 * abs(smallest[1])  # now real
    w_b = 0.5 * sum(omegas)
    ds = run_study(
        p,
        StudyOptions(
            modes=(2,),
            method="shooting",
            frame="inertial",
            omega_max=3.3 * p.omega_scale,
            stability_3d=False,
        ),
    )
    b = ds.isel(branch=1)
    n = int(b["n_points"])
    w, res = b["omega"].values[:n], b["resonance_distance"].values[:n]
    near = b["near_resonance"].values[:n]
    threshold = ds["near_resonance"].attrs["threshold"]
    assert threshold == RESONANCE_THRESHOLD
    np.testing.assert_array_equal(near, (res < threshold).astype(np.int8))
    top = int(np.argmax(w))
    assert near[top] == 1
    assert 0.98 * w_b < w[top] < w_b
    # the branch ends there (no retrace of itself from the fold down; the direct
    # shapes beyond, on the now strongly unstable planar branch, |mu| ~ 500, do not
    # start a shooting Newton), and says so
    assert top == n - 1
    assert str(b["status"].values) == "resonance"
    assert "stopped at a resonance: omega" in str(b["message"].values)
    assert ds["resonance_distance"].attrs["units"] == "1"
    assert "integer multiple" in ds["resonance_distance"].attrs["description"]
    # the straight chain's distances from exp(s T) of its gyroscopic eigenvalues
    assert np.all(np.isfinite(ds.isel(branch=0)["resonance_distance"].values[:5]))


# ---------------------------------------------------- stepping over a resonance
def _point(omega, point_type="regular", distance=1.0):
    return BranchPoint(
        u=np.array([omega]),
        param=omega,
        tangent=np.array([0.0, 1.0]),
        ds=0.1,
        newton_iterations=1,
        record={"resonance_distance": distance},
        n_unstable=0,
        eigenvalues=None,
        point_type=point_type,
    )


class _Shooting:
    def initial_unknowns(self, q, omega):
        return np.asarray(q, dtype=float)


def _segments(plan):
    """A fake continuation: segment i yields plan[i]'s points, then returns."""
    calls = []

    def segment(u0, omega0):
        calls.append(float(omega0))
        spec = plan[len(calls) - 1]
        if spec == "fail":
            raise NewtonDidNotConverge(f"no start at {omega0}")
        yield from spec
        return "completed", "param left [0, 10] at 10"

    return segment, calls


def test_a_fold_at_a_resonance_resumes_beyond_it():
    restarts = [(w, np.array([w])) for w in (1.0, 2.0, 3.0, 3.05, 3.2, 4.0)]
    first = [_point(1.0, "endpoint"), _point(2.0), _point(3.0, "fold", 1e-3)]
    resumed = [_point(4.0, "endpoint"), _point(5.0)]
    segment, calls = _segments([first, "fail", resumed])
    branch = collect(iter_past_resonances(segment, _Shooting(), restarts, margin=0.02))
    # restarts at omega >= 1.02 * 3.0 = 3.06: 3.05 is too close; the start at 3.2
    # fails, the next one (4.0) is taken
    assert calls == [1.0, 3.2, 4.0]
    assert [p.param for p in branch] == [1.0, 2.0, 3.0, 4.0, 5.0]
    assert branch.status == "completed"
    assert branch.message.endswith(
        "passed resonances (resumed from the direct shape): omega 3 rad/s "
        "(fold at |mu - 1| = 0.001) -> 4 rad/s"
    )


def test_a_fold_off_resonance_or_no_restart_ends_the_branch():
    restarts = [(w, np.array([w])) for w in (1.0, 2.0, 3.0)]
    far = [_point(1.0, "endpoint"), _point(3.0, "fold", 0.5), _point(2.0)]
    segment, _ = _segments([far])
    branch = collect(iter_past_resonances(segment, _Shooting(), restarts, margin=0.02))
    assert [p.param for p in branch] == [1.0, 3.0, 2.0]  # a fold like any other
    assert branch.status == "completed" and "passed" not in branch.message
    stuck = [_point(1.0, "endpoint"), _point(3.0, "fold", 1e-3)]
    segment, _ = _segments([stuck])
    branch = collect(iter_past_resonances(segment, _Shooting(), restarts, margin=0.02))
    assert branch.status == "resonance"
    assert "no direct point from 3.06 rad/s on" in branch.message
    with pytest.raises(ValueError, match="margin must be > 0"):
        collect(iter_past_resonances(segment, _Shooting(), restarts, margin=0.0))


def test_json_summary_marks_the_straight_chain_at_its_branch_points(capsys):
    """At a branch point of the straight chain a rotating-frame frequency passes
    through zero (the planar mode's k = 0 resonance: the linearization is singular
    there, Kolodner's pitchfork), so --json lists each located bifurcation omega among
    the straight chain's near-resonance omegas (the study puts a point on each branch
    point: 1e-6 relative), with the smallest distance below the threshold."""
    import json

    from ancf_core.cli import main

    assert main(["helicoseir", "--method", "direct", "--modes", "1", "--set",
                 "n_elements=6", "--quiet", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    straight = next(b for b in summary["branches"] if b["mode"] == 0)
    marked = np.array(straight["near_resonance_omega"])
    assert straight["resonance_distance_min"] < RESONANCE_THRESHOLD
    for w in summary["bifurcation_omega"]:
        assert np.min(np.abs(marked - w)) < 1e-6 * w
