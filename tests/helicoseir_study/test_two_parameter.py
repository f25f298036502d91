"""Branch points as curves in (omega, chain parameter) against independent references.

References (each computed here or by another code path, never the curve's own output):

* The linearized heavy rod with bending stiffness, written in this file:
  (EI w'')'' - (T w')' - mu omega^2 w = 0 with T = mu g (L - s) (s from the top), top
  pinned w = EI w'' = 0 (clamped: w = w' = 0), free end w'' = w''' = 0 (no moment, no
  shear, T = 0), solved by Chebyshev collocation (Trefethen, Spectral Methods in
  MATLAB, 2000, ch. 6-7: boundary rows replace interior rows).  It is inextensible and
  continuous: it differs from the ANCF chain by O(mu g L / EA) and the mesh error.
* The Dask sweep of separate studies in reports/sweep_bifurcation/sweep.nc (13 EI
  values, 14 elements; each branch point a zero of the study's bordered determinant,
  located by Brent along the straight chain's continuation in omega).
* The same study (``located_bifurcations``) on the dimensional chain with the end value
  of length, mu or EA: checks the unit-chain scaling of the curve.
* A closed-form curve for the omega-turning locator: w^2 + t^2 = 1.
"""

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
import xarray as xr
from scipy.interpolate import CubicSpline
from scipy.special import jn_zeros

from ancf_core.cli import main
from helicoseir_study.chain import ChainParameters
from helicoseir_study.continuation import (
    ContinuationOptions,
    NewtonOptions,
    PseudoArclength,
    continuation,
)
from helicoseir_study.study import located_bifurcations
from helicoseir_study.two_parameter import (
    TwoParameterOptions,
    follow_branch_point_curves,
    locate_omega_turnings,
)

G = 9.81
SWEEP = (
    Path(__file__).resolve().parents[2] / "reports" / "sweep_bifurcation" / "sweep.nc"
)


# ----------------------------------------------------------------- reference
def cheb(N):
    """Chebyshev points x_j = cos(pi j / N) and differentiation matrix (Trefethen)."""
    x = np.cos(np.pi * np.arange(N + 1) / N)
    c = np.hstack([2.0, np.ones(N - 1), 2.0]) * (-1.0) ** np.arange(N + 1)
    X = np.tile(x, (N + 1, 1)).T
    D = np.outer(c, 1.0 / c) / (X - X.T + np.eye(N + 1))
    return D - np.diag(D.sum(axis=1)), x


def heavy_rod_omegas(EI, mu=1.0, g=G, L=1.0, top="pinned", N=40, count=3):
    """Lowest omegas [rad/s] of the linearized heavy rod (module docstring).

    N = 40 collocation points: converged to ~1e-9 for EI / (mu g L^3) in [1e-4, 1e-2]
    (checked in test_heavy_rod_reference_is_converged); above N ~ 50 the round-off of
    the fourth-derivative matrix (~N^8 eps) grows.
    """
    D, x = cheb(N)
    s = (1.0 - x) * L / 2.0  # index 0: s = 0 (top); index N: s = L (free end)
    D1 = -D * 2.0 / L
    D2 = D1 @ D1
    D3 = D2 @ D1
    # (EI w'')'' - (T w')' = EI w'''' - T w'' - T' w' with T' = -mu g
    A = EI * (D3 @ D1) - np.diag(mu * g * (L - s)) @ D2 + mu * g * D1
    B = mu * np.eye(N + 1)
    eye = np.eye(N + 1)
    boundary = {
        0: eye[0],
        1: D2[0] if top == "pinned" else D1[0],
        N - 1: D2[N],
        N: D3[N],
    }
    for row, values in boundary.items():
        A[row], B[row] = values, 0.0
    lam = sla.eigvals(A, B)
    lam = lam[np.isfinite(lam)]
    lam = np.sort(lam.real[(abs(lam.imag) < 1e-8 * abs(lam.real)) & (lam.real > 0)])
    return np.sqrt(lam[:count])


def test_heavy_rod_reference_is_converged():
    """N = 40 and 50 agree to 1e-7 (spectral convergence); small EI gives Kolodner."""
    for ratio in (1e-4, 1e-2):
        np.testing.assert_allclose(
            heavy_rod_omegas(ratio * G, N=40),
            heavy_rod_omegas(ratio * G, N=50),
            rtol=1e-7,
        )
    # EI / (mu g L^3) = 1e-4: mode 1 within 1e-3 of the string (boundary layer 0.01 L)
    kolodner = 0.5 * jn_zeros(0, 1)[0] * math.sqrt(G)
    assert abs(heavy_rod_omegas(1e-4 * G)[0] / kolodner - 1) < 1e-3


# ---------------------------------------------------------------- the curves
def test_pinned_curves_match_the_heavy_rod_over_two_decades():
    """Pinned top, EA = 1e6 mu g L, 24 elements: the curves of modes 1-3 agree with the
    rod at every 4th point within 2e-5 (measured max 1.6e-5 at 16 elements, 7e-6 at 32;
    the EA difference alone is ~3e-7)."""
    p = ChainParameters(n_elements=24, EA=1e6 * G)
    ds = follow_branch_point_curves(
        p, TwoParameterOptions("EI", 1e-4 * G, 1e-2 * G, ds_max=0.5)
    )
    assert list(ds.status.values) == ["completed"] * 3
    for mode in (1, 2, 3):
        sub = ds.sel(mode=mode)
        n = int(sub.n_points)
        EI, omega = sub.EI.values[:n], sub.omega.values[:n]
        np.testing.assert_allclose(EI[[0, -1]], [1e-4 * G, 1e-2 * G], rtol=1e-12)
        for j in range(0, n, 4):
            ref = heavy_rod_omegas(EI[j])[mode - 1]
            np.testing.assert_allclose(omega[j], ref, rtol=2e-5)
        assert np.all(np.diff(omega) > 0)  # bending stiffness raises every omega_n


def test_clamped_curves_converge_to_the_heavy_rod():
    """Clamped top: the bending boundary layer needs the mesh; 16 -> 32 elements cuts
    the largest error by more than 3 (cubic elements: measured 4.3) to below 6e-4."""
    errors = []
    for n_el in (16, 32):
        p = ChainParameters(n_elements=n_el, EA=1e6 * G, top="clamped")
        ds = follow_branch_point_curves(
            p, TwoParameterOptions("EI", 1e-4 * G, 1e-2 * G, modes=(1, 3), ds_max=0.5)
        )
        worst = 0.0
        for mode in (1, 3):
            sub = ds.sel(mode=mode)
            n = int(sub.n_points)
            for j in np.linspace(0, n - 1, 4).astype(int):
                EI = float(sub.EI.values[j])
                ref = heavy_rod_omegas(EI, top="clamped")[mode - 1]
                worst = max(worst, abs(float(sub.omega.values[j]) / ref - 1))
        errors.append(worst)
    assert errors[1] < errors[0] / 3
    assert errors[1] < 6e-4


def test_curves_pass_through_the_dask_sweep_points():
    """The sweep's 13 separate studies (EI / (mu g L^3) = 1e-5 .. 1e-2, 14 elements)
    lie on the curves: cubic interpolation in ln EI of the curve at the sweep's EI
    agrees within 1e-6 (measured 2.3e-7: the interpolation error of steps <= 0.25 in
    ln EI; at the range ends, where no interpolation is needed, 1e-11)."""
    assert SWEEP.exists(), f"{SWEEP} is part of the repository (reports/)"
    with xr.open_dataset(SWEEP, engine="h5netcdf") as f:
        sweep = f.load()
    fixed = json.loads(sweep.attrs["sweep_set"])
    EI = sweep.EI.values
    p = ChainParameters(
        n_elements=int(fixed["n_elements"]),
        length=fixed["length"],
        mu=fixed["mu"],
        gravity=fixed["gravity"],
        EA=1e4 * fixed["mu"] * fixed["gravity"] * fixed["length"],
    )
    ds = follow_branch_point_curves(
        p, TwoParameterOptions("EI", float(EI[0]), float(EI[-1]))
    )
    for mode in (1, 2, 3):
        sub = ds.sel(mode=mode)
        n = int(sub.n_points)
        spline = CubicSpline(np.log(sub.EI.values[:n]), sub.omega.values[:n])
        ref = sweep.bifurcation_omega.sel(bifurcation=mode).values
        np.testing.assert_allclose(spline(np.log(EI)), ref, rtol=1e-6)
        np.testing.assert_allclose(
            sub.omega.values[[0, n - 1]], ref[[0, -1]], rtol=1e-9
        )


@pytest.mark.parametrize(
    "name, start, stop",
    [
        ("length", 0.5, 2.0),
        ("mu", 0.5, 3.0),
        ("EA", 50.0, 1e4),
    ],
)
def test_curve_ends_match_a_study_of_the_dimensional_chain(name, start, stop):
    """The curve is computed on the unit chain in (EA/(mu g L), EI/(mu g L^3)); its end
    point must be the branch point of the chain built with NAME = STOP (the study's
    bordered determinant on the dimensional model): 1e-7 (measured <= 5e-8, the
    study's location tolerance)."""
    base = ChainParameters(n_elements=10)
    ds = follow_branch_point_curves(base, TwoParameterOptions(name, start, stop))
    assert ds[name].attrs["units"] == {"length": "m", "mu": "kg m-1", "EA": "N"}[name]
    end = replace(base, **{name: stop})
    ref = located_bifurcations(end, omega_max=6 * end.omega_scale)[:3]
    for mode in (1, 2, 3):
        sub = ds.sel(mode=mode)
        n = int(sub.n_points)
        np.testing.assert_allclose(float(sub[name].values[n - 1]), stop, rtol=1e-12)
        np.testing.assert_allclose(
            float(sub.omega.values[n - 1]), ref[mode - 1], rtol=1e-7
        )


def test_descending_range_and_dataset_schema():
    """STOP < START follows the curve downwards; every variable has units."""
    ds = follow_branch_point_curves(
        ChainParameters(n_elements=6), TwoParameterOptions("EI", 1e-2, 1e-3, modes=(2,))
    )
    sub = ds.sel(mode=2)
    n = int(sub.n_points)
    assert sub.EI.values[0] == pytest.approx(1e-2, rel=1e-12)
    assert sub.EI.values[n - 1] == pytest.approx(1e-3, rel=1e-12)
    assert np.all(np.diff(sub.EI.values[:n]) < 0)
    for var in (
        "omega",
        "EI",
        "omega_scaled",
        "EI_ratio",
        "EA_ratio",
        "n_points",
        "kolodner_omega_scaled",
    ):
        assert "units" in ds[var].attrs, var
    assert ds.omega.attrs["units"] == "rad s-1" and ds.EI.attrs["units"] == "N m2"
    assert ds.sizes["mode"] == 1 and str(ds.status.values[0]) == "completed"


class _Circle:
    """w^2 + t^2 = 1 in u = (w,): omega turnings at t = 0 (w = -1 and +1), fold at
    t = 1."""

    n = 0
    alpha = (0.0, 0.0, 0.0)

    def residual(self, u, t):
        return np.array([u[0] ** 2 + t**2 - 1.0])

    def jacobian(self, u, t):
        return np.array([[2.0 * u[0]]])

    def dresidual_dparam(self, u, t):
        return np.array([2.0 * t])

    def inner(self, a, b):
        return float(np.dot(a, b))


def test_turning_points_of_a_closed_form_curve():
    """From (t, w) = (-0.5, -0.87) to t = -0.9 over the top: the engine finds the fold
    in t (t = 1, w = 0), the locator both omega turnings (t = 0, w = -1 then +1), to
    1e-8 (locate_tol 1e-10 in arclength)."""
    algo = PseudoArclength()
    cont = ContinuationOptions(
        ds=0.1,
        ds_max=0.1,
        param_min=-0.9,
        param_max=2.0,
        max_steps=40,
        locate_tol=1e-10,
        newton=NewtonOptions.continuation(tol=1e-13),
    )
    problem = _Circle()
    branch = continuation(problem, algo, cont, u0=[-math.sqrt(0.75)], param0=-0.5)
    folds = branch.special_points("fold")
    assert folds and abs(folds[0].param - 1.0) < 1e-8 and abs(folds[0].u[0]) < 1e-4
    turnings = locate_omega_turnings(problem, algo, cont, branch)
    assert [round(float(p.u[0]), 8) for _, p in turnings] == [-1.0, 1.0]
    assert all(abs(p.param) < 1e-8 for _, p in turnings)
    assert [i for i, _ in turnings] == sorted({i for i, _ in turnings})


# ----------------------------------------------------------------- bad input
def run(capsys, *args):
    """Run ``ancf`` in-process: (exit code, stdout, stderr)."""
    code = main(list(args))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_cli_json_and_netcdf(tmp_path, capsys):
    out = tmp_path / "curves.nc"
    code, stdout, err = run(
        capsys,
        "helicoseir",
        "--two-parameter",
        "EI=1e-3:1e-2",
        "--modes",
        "1",
        "3",
        "--set",
        "n_elements=8",
        "-o",
        str(out),
        "--json",
    )
    assert code == 0, err
    summary = json.loads(stdout)
    assert summary["parameter"] == "EI" and summary["parameter_units"] == "N m2"
    assert [c["mode"] for c in summary["curves"]] == [1, 3]
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        np.testing.assert_allclose(
            ds.omega.sel(mode=3).values[: len(summary["curves"][1]["omega"])],
            summary["curves"][1]["omega"],
            rtol=1e-15,
        )
        assert ds.EI.attrs["units"] == "N m2"


@pytest.mark.parametrize(
    "args, needle",
    [
        (["--two-parameter", "gravity=1:2"], "'gravity' is not a chain parameter"),
        (["--two-parameter", "stiffness=1:2"], "'stiffness' is not a chain parameter"),
        (["--two-parameter", "EI=-1e-3:1e-2"], "EI=-0.001:0.01 must lie in (0, inf)"),
        (["--two-parameter", "EI=0:1e-2"], "must lie in (0, inf)"),
        (["--two-parameter", "EI=1e-3:inf"], "stop=inf is not finite"),
        (["--two-parameter", "EI=nan:1"], "start=nan is not finite"),
        (["--two-parameter", "EI=1e-3"], "expected NAME=START:STOP"),
        (
            ["--two-parameter", "EI=1e-3:1e-2", "--omega-max", "5"],
            "mode 2 has no branch point",
        ),
        (
            [
                "--two-parameter",
                "EI=1e-3:1e-2",
                "--modes",
                "30",
                "--set",
                "n_elements=2",
            ],
            "mode 30 has no branch point",
        ),
        (["--two-parameter", "EI=1e-3:1e-2", "--set", "EI=1"], "conflict"),
    ],
)
def test_bad_input_one_line_error(args, needle, capsys):
    code, out, err = run(capsys, "helicoseir", *args)
    assert code == 2
    assert needle in err, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
