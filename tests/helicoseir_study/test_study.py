"""The helicoseir study: Dataset schema, stability, branch structure, methods, CLI.

References: Kolodner (1955), REFERENCES.md: between omega_n and omega_(n+1) the straight
chain has n unstable planar modes and there are n nontrivial planar shapes, the k-th
with k - 1 crossings of the axis; the axisymmetric straight chain is neutrally stable in
3D for every omega (it is the hanging chain seen from a rotating frame), while with
rotating damping each negative eigenvalue of K - omega^2 M P destabilizes it
(Kelvin-Tait-Chetaev; two per omega_n passed: the x and y directions).  Shooting and
direct solves share no code beyond the model's forces: their fixed points coincide
exactly, so they must agree to the solvers' tolerances.
"""

import json

import numpy as np
import pytest
import xarray as xr

from ancf_core.cli import main
from helicoseir_study.chain import ChainParameters
from helicoseir_study.study import (
    StudyOptions,
    quasi_equilibria_at,
    run_study,
    study_summary,
)

G = 9.81
SMALL = ChainParameters(n_elements=6)
SCALE = SMALL.omega_scale


@pytest.fixture(scope="module")
def study():
    """Modes 1 and 2 of a 6-element chain up to 3.2 sqrt(g/L), with 3D stability."""
    return run_study(SMALL, StudyOptions(modes=(1, 2), omega_max=3.2 * SCALE))


def test_dataset_schema_and_round_trip(study, tmp_path):
    ds = study
    assert dict(ds.sizes) == {
        "branch": 3,
        "point": ds.sizes["point"],
        "node": 7,
        "component": 2,
        "eigen": 8,
    }
    np.testing.assert_array_equal(ds["mode"].values, [0, 1, 2])
    for name, var in {**ds.data_vars, **ds.coords}.items():
        assert "long_name" in var.attrs, name
        if var.dtype.kind in "fiu":
            assert "units" in var.attrs, name
    for key in (
        "chain_EA",
        "chain_EI",
        "chain_n_elements",
        "chain_top",
        "study_method",
        "bifurcation_omega",
        "kolodner_omega",
        "wall_time",
        "status",
    ):
        assert key in ds.attrs, key
    assert ds.attrs["status"] == "completed"
    path = tmp_path / "branches.nc"
    ds.to_netcdf(path, engine="h5netcdf")
    back = xr.load_dataset(path, engine="h5netcdf")
    xr.testing.assert_allclose(
        back[["omega", "free_end_radius", "position"]],
        ds[["omega", "free_end_radius", "position"]],
        rtol=0,
        atol=0,
    )
    summary = study_summary(ds)
    np.testing.assert_allclose(
        summary["bifurcation_omega"], ds.attrs["bifurcation_omega"], rtol=0, atol=0
    )


def test_straight_chain_loses_in_plane_stability_at_each_omega_n(study):
    """n_unstable = number of omega_n below omega (Kolodner); stable below omega_1."""
    straight = study.isel(branch=0)
    n = int(straight["n_points"])
    omega = straight["omega"].values[:n]
    kinds = straight["point_type"].values[:n]
    bif = study.attrs["bifurcation_omega"]
    assert bif.size == 2
    regular = kinds != 2  # at a located branch point the count is ambiguous
    expected = np.searchsorted(bif, omega)
    np.testing.assert_array_equal(
        straight["n_unstable"].values[:n][regular], expected[regular]
    )
    assert np.all(straight["stable"].values[:n][omega < bif[0] * (1 - 1e-6)] == 1)
    assert np.all(straight["stable"].values[:n][omega > bif[0] * (1 + 1e-6)] == 0)
    # 3D: neutrally stable (gyroscopic), and 2 negative stiffness directions per omega_n
    assert np.all(straight["n_unstable_3d"].values[:n] == 0)
    np.testing.assert_array_equal(
        straight["n_negative_3d"].values[:n][regular], 2 * expected[regular]
    )


def test_nontrivial_branches_have_kolodner_structure(study):
    """Branch k: born at omega_k, k - 1 axis crossings, k - 1 unstable planar modes;
    branch 1 is stable in 3D (also with rotating damping: no negative stiffness)."""
    for k in (1, 2):
        b = study.isel(branch=k)
        n = int(b["n_points"])
        assert b["status"].values == "completed"
        omega = b["omega"].values[:n]
        np.testing.assert_allclose(
            omega[0], study.attrs["bifurcation_omega"][k - 1], rtol=1e-3
        )  # switched 0.02 (metric) off the point
        np.testing.assert_allclose(omega[-1], 3.2 * SCALE, rtol=1e-12)
        assert np.all(b["n_axis_crossings"].values[1:n] == k - 1)
        assert np.all(b["n_unstable"].values[:n] == k - 1)
        assert np.all(np.diff(b["free_end_radius"].values[:n]) > 0)
    b1 = study.isel(branch=1)
    n = int(b1["n_points"])
    assert np.all(b1["stable_3d"].values[:n] == 1)
    assert np.all(b1["n_negative_3d"].values[:n] == 0)


def test_shooting_and_direct_give_the_same_branches():
    """Branch points and shapes at fixed omegas agree to the Newton tolerances
    (1e-9 mu g L for the direct residual, 1e-10 L for the shooting residual, i.e.
    ~1e-9 in the radius); Floquet counts agree with the in-plane eigen counts."""
    options = StudyOptions(modes=(1,), omega_max=2.0 * SCALE, stability_3d=False)
    direct = run_study(SMALL, options)
    shooting = run_study(
        SMALL,
        StudyOptions(
            modes=(1,), omega_max=2.0 * SCALE, stability_3d=False, method="shooting"
        ),
    )
    np.testing.assert_allclose(
        shooting.attrs["bifurcation_omega"],
        direct.attrs["bifurcation_omega"],
        rtol=1e-9,
    )
    targets = np.array([1.3, 1.45, 1.6]) * SCALE
    r_direct = [p["free_end_radius"] for p in quasi_equilibria_at(SMALL, 1, targets)]
    r_shoot = [
        p["free_end_radius"]
        for p in quasi_equilibria_at(SMALL, 1, targets, StudyOptions(method="shooting"))
    ]
    np.testing.assert_allclose(r_shoot, r_direct, rtol=0, atol=1e-8)
    for ds in (direct, shooting):
        b = ds.isel(branch=0)
        n = int(b["n_points"])
        regular = b["point_type"].values[:n] != 2
        omega = b["omega"].values[:n]
        np.testing.assert_array_equal(
            b["n_unstable"].values[:n][regular],
            np.searchsorted(direct.attrs["bifurcation_omega"], omega)[regular],
        )
    # Floquet multipliers of the straight chain below omega_1 lie inside the unit
    # circle (backward Euler damps neutral modes), the largest above it outside.
    b = shooting.isel(branch=0)
    mod = np.hypot(b["eigenvalue_real"], b["eigenvalue_imag"]).values[:, 0]
    omega = b["omega"].values
    below = omega < direct.attrs["bifurcation_omega"][0] * (1 - 1e-6)
    above = omega > direct.attrs["bifurcation_omega"][0] * (1 + 1e-6)
    assert np.all(mod[below] < 1.0) and np.all(mod[above] > 1.0)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"modes": (0,)}, "modes"),
        ({"method": "newton"}, "method"),
        ({"omega_max": -1.0}, "omega_max"),
        ({"ds_max": 0.0}, "ds_max"),
    ],
)
def test_study_options_are_validated(kwargs, match):
    with pytest.raises(ValueError, match=match):
        StudyOptions(**kwargs)


def test_cli_json_output(tmp_path, capsys):
    out = tmp_path / "b.nc"
    code = main(
        [
            "helicoseir",
            "--modes",
            "1",
            "--set",
            "n_elements=6",
            "--omega-max",
            str(1.5 * SCALE),
            "--no-stability-3d",
            "--quiet",
            "--json",
            "-o",
            str(out),
        ]
    )
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    assert len(summary["bifurcation_omega"]) == 1
    # 6 elements, default EI: omega_1 within 1e-3 of Kolodner (test_chain has the
    # converged comparisons).
    np.testing.assert_allclose(
        summary["bifurcation_omega"][0], summary["kolodner_omega"][0], rtol=1e-3
    )
    assert xr.load_dataset(out, engine="h5netcdf").sizes["branch"] == 2


def test_cli_rejects_unknown_parameter(capsys):
    code = main(["helicoseir", "--set", "stiffness=3", "--quiet"])
    assert code == 2
    assert "unknown chain parameter" in capsys.readouterr().err


@pytest.mark.slow
def test_spin_up_simulation_settles_on_the_mode1_branch():
    """Study and simulation agree (issue 5): the ``helicoseir`` scene in the rotating
    plane (2D, Kelvin-Voigt eta = 0.02 s, top on the axis), tilted by 0.1 rad at rest
    and spun up smoothly over 30 s to omega = 4.7 rad/s = 1.5 sqrt(g/L), settles by
    t = 60 s within 2 % of the continuation's free-end radius (measured 0.05 %; the
    remaining transient decays with eta)."""
    from ancf_core.scene_simulation import simulate_scene

    settings = {
        "model": "2d",
        "attachment_radius": "0",
        "initial_angle": "0.1",
        "n_elements": "10",
        "t_end": "60",
        "spin_up_time": "30",
        "omega": "4.7",
        "EA": "1e4",
        "EI": "1e-3",
    }
    ds = simulate_scene("helicoseir", settings)
    assert ds.attrs["status"] == "completed"
    simulated = float(ds["free_end_radius"].values[-1])
    params = ChainParameters(n_elements=10, EA=1e4, EI=1e-3)
    continued = quasi_equilibria_at(params, 1, [4.7])[0]["free_end_radius"]
    np.testing.assert_allclose(simulated, continued, rtol=2e-2)


def test_an_interrupted_study_keeps_its_points(tmp_path):
    """Ctrl-C (KeyboardInterrupt) while following branch 1: the straight chain and the
    points of branch 1 so far are returned; branch 2 is marked not run."""
    from helicoseir_study.study import StudyOptions, run_study

    seen = []

    def progress(label, point):
        seen.append(label)
        if label == "branch 1" and seen.count("branch 1") == 4:
            raise KeyboardInterrupt

    ds = run_study(
        ChainParameters(n_elements=4),
        StudyOptions(modes=(1, 2), stability_3d=False, omega_max=9.0),
        progress=progress,
    )
    assert list(ds["status"].values) == ["completed", "interrupted", "not_run"]
    assert int(ds["n_points"][1]) == 4
    assert "interrupted" in ds.attrs["status"]
    assert np.all(np.isfinite(ds["free_end_radius"].values[1, :4]))
    ds.to_netcdf(tmp_path / "partial.nc", engine="h5netcdf")
