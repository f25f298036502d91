"""Sweeps on Dask (ancf_core.sweep): grids, the store, reproducibility, resumption.

The study of most tests is the cheapest real one: ``simulate`` of the flexible pendulum
with one or two elements over 10 steps of 1 ms (about 0.1 s a point).  References are
independent of the sweep engine: the same points run directly with ``simulate_scene``,
numpy's own ``linspace``/``geomspace``, Kolodner's string values, and a sweep run
without interruption.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import xarray as xr

from ancf_core.cli import main
from ancf_core.cli.sweep_studies import STUDIES
from ancf_core.scene_simulation import simulate_scene
from ancf_core.sweep import (
    IN_PROCESS,
    SweepStore,
    make_spec,
    open_sweep,
    parse_grid,
    run_sweep,
)

SIMULATE, HELICOSEIR, FMU = STUDIES["simulate"], STUDIES["helicoseir"], STUDIES["fmu"]

FIXED = {"scene": "pendulum", "t_end": 0.01, "dt": 1e-3}
# E = -1 Pa: an impossible material (negative bending stiffness EI = E I) at one point.
GRID = {"n_elements": [1, 2], "E": [-1.0, 0.7e6, 1.4e6]}


class StopSweep(Exception):
    """Raised from the progress callback to cancel a sweep halfway."""


@pytest.fixture(scope="module")
def in_process(tmp_path_factory):
    """The grid run one point after the other in this process (no Dask)."""
    return run_sweep(
        SIMULATE,
        GRID,
        tmp_path_factory.mktemp("ref") / "store",
        FIXED,
        scheduler=IN_PROCESS,
    )


@pytest.fixture(scope="module")
def on_cluster(tmp_path_factory):
    """The same grid on a new LocalCluster of 2 worker processes (the default path)."""
    return run_sweep(
        SIMULATE, GRID, tmp_path_factory.mktemp("dask") / "store", FIXED, workers=2
    )


def test_parse_grid_ranges_and_lists():
    # References: numpy's linspace / geomspace with the same end points and counts.
    name, values = parse_grid("E = 1e6:2e6:5")
    assert name == "E"
    np.testing.assert_allclose(values, np.linspace(1e6, 2e6, 5), rtol=1e-15, atol=0)
    np.testing.assert_allclose(
        parse_grid("EI=1e-4:1e-2:3:log")[1], [1e-4, 1e-3, 1e-2], rtol=1e-14, atol=0
    )
    assert parse_grid("x=3:7:1")[1] == (3.0,)
    assert parse_grid("n=1, 2,4")[1] == (1.0, 2.0, 4.0)


BAD_GRIDS = [
    (["nope=1,2"], "unknown parameter 'nope'"),
    (["n_elements=1:4:0"], "COUNT=0 must be >= 1"),
    (["E=soft,hard"], "'soft' is not a number"),
    (["E=1e6", "E=2e6"], "'E' given twice"),
    (["E="], "empty list"),
    (["E=1e6,,2e6"], "empty value"),
    (["n_elements=1.5"], "expected an integer"),
]


def _sweep_argv(specs, store):
    return [
        "sweep",
        "simulate",
        "pendulum",
        *[a for g in specs for a in ("--grid", g)],
        "-o",
        str(store),
    ]


def test_bad_grid_spec_refused_by_the_command(tmp_path):
    store = tmp_path / "store"
    specs, words = BAD_GRIDS[0]
    proc = subprocess.run(
        [sys.executable, "-m", "ancf_core.cli", *_sweep_argv(specs, store)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], proc.stderr
    assert not store.exists()  # refused before anything is created or started


@pytest.mark.parametrize("specs, words", BAD_GRIDS[1:])
def test_bad_grid_specs_refused_in_one_line(tmp_path, capsys, specs, words):
    # The same entry point as the command above, in process (a subprocess costs ~4 s).
    store = tmp_path / "store"
    assert main(_sweep_argv(specs, store)) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and words in lines[0], lines
    assert not store.exists()


def test_cluster_equals_in_process(on_cluster, in_process):
    # Exactly equal numbers: the same code on other processes, the same float ops.
    xr.testing.assert_equal(on_cluster, in_process)
    assert on_cluster.attrs["n_computed"] == 6


def test_points_equal_direct_runs(in_process):
    # Independent reference: each completed point run directly, without the sweep.
    for n in GRID["n_elements"]:
        for E in GRID["E"][1:]:
            direct = simulate_scene(
                "pendulum",
                {"n_elements": n, "E": E},
                t_end=FIXED["t_end"],
                dt=FIXED["dt"],
            )
            point = in_process.sel(n_elements=n, E=E).dropna("node", how="all")
            assert str(point.status.values) == "completed"
            for name, var in direct.data_vars.items():
                np.testing.assert_array_equal(point[name].values, var.values)
            assert point.sizes["node"] == n + 1  # n elements in a line: n + 1 nodes


def test_failed_point_keeps_message_others_finish(in_process):
    status = in_process.status.sel(E=-1.0).values
    assert list(status) == ["failed", "failed"]
    assert all(
        "E=-1.0: must be positive" in str(m)
        for m in in_process.message.sel(E=-1.0).values
    )
    assert np.all(in_process.status.sel(E=[0.7e6, 1.4e6]).values == "completed")
    assert np.all(np.isnan(in_process.tip_y.sel(E=-1.0).values))
    assert in_process.attrs["n_failed"] == 2 and in_process.attrs["n_completed"] == 4


def test_dataset_schema(in_process):
    ds = in_process
    assert ds.tip_y.dims == ("n_elements", "E", "time")
    assert ds.position.dims == ("n_elements", "E", "time", "node", "component")
    assert ds.E.attrs["units"] == "Pa" and ds.n_elements.attrs["units"] == "1"
    for name, var in {**ds.data_vars, **ds.coords}.items():
        assert "long_name" in var.attrs, name
        if name not in ("status", "message", "component"):
            assert "units" in var.attrs, name
    # One element has 2 nodes: node 2 is padding (NaN) there.
    assert np.all(np.isnan(ds.position.sel(n_elements=1, node=2).values))


def test_interrupted_sweep_resumes_missing_points_only(tmp_path, on_cluster):
    store = tmp_path / "store"

    def stop_after_two(event):
        if event.computed == 2:
            raise StopSweep

    with pytest.raises(StopSweep):
        run_sweep(SIMULATE, GRID, store, FIXED, workers=2, progress=stop_after_two)
    files = sorted((store / "tasks").glob("task_*.npz"))
    # Two points were stored when the sweep was cancelled; a task already running on
    # the other worker may still have finished and stored its point (never half a file).
    assert 2 <= len(files) < 6
    stamps = {f.name: f.stat().st_mtime_ns for f in files}
    partial = open_sweep(store)
    assert int((partial.status == "missing").sum()) == 6 - len(files)

    # The rerun is in process (the scheduler is no part of a sweep's identity): the
    # cluster-versus-in-process equality is the test above; this saves a cluster start.
    computed = []
    ds = run_sweep(
        SIMULATE,
        GRID,
        store,
        FIXED,
        scheduler=IN_PROCESS,
        progress=lambda e: e.last is not None and computed.append(e.last.index),
    )
    assert ds.attrs["n_computed"] == 6 - len(files) == len(computed)
    assert {f"task_{i:06d}.npz" for i in computed}.isdisjoint(stamps)
    assert {f.name: f.stat().st_mtime_ns for f in files} == stamps  # not rewritten
    xr.testing.assert_equal(ds, on_cluster)
    # A third run has nothing left to compute (no cluster is started).
    again = run_sweep(SIMULATE, GRID, store, FIXED, scheduler="tcp://0.0.0.0:1")
    assert again.attrs["n_computed"] == 0
    xr.testing.assert_equal(again, on_cluster)


def test_store_refuses_another_sweep(tmp_path, in_process):
    store = tmp_path / "store"
    run_sweep(SIMULATE, {"n_elements": [1]}, store, FIXED, scheduler=IN_PROCESS)
    with pytest.raises(ValueError, match="holds another sweep"):
        run_sweep(SIMULATE, {"n_elements": [2]}, store, FIXED, scheduler=IN_PROCESS)
    with pytest.raises(ValueError, match="holds another sweep"):
        run_sweep(
            SIMULATE,
            {"n_elements": [1]},
            store,
            {**FIXED, "t_end": 0.02},
            scheduler=IN_PROCESS,
        )
    spec = make_spec(SIMULATE, {"n_elements": [1]}, FIXED)
    assert SweepStore.open(store).key == spec.manifest()["key"]


def test_helicoseir_branch_points_and_negative_EI(tmp_path):
    # Branch points only (branches=0) of a nearly flexible chain, EI/(mu g L^3) = 1e-4,
    # and an impossible EI < 0.  Reference: Kolodner's omega_n = (j0_n / 2) sqrt(g / L)
    # with j0_1 = 2.404826, j0_2 = 5.520078 (zeros of J0, Abramowitz-Stegun 9.5).
    g = 9.81
    ds = run_sweep(
        HELICOSEIR,
        {"EI": [-1e-3, 1e-4 * g]},
        tmp_path / "h",
        {"branches": 0, "n_elements": 6},
        scheduler=IN_PROCESS,
    )
    assert str(ds.status.sel(EI=-1e-3).values) == "failed"
    assert "EI must be finite and > 0" in str(ds.message.sel(EI=-1e-3).values)
    omega = ds.bifurcation_omega.sel(EI=1e-4 * g).values[:2]
    kolodner = np.array([2.404826, 5.520078]) / 2 * np.sqrt(g)
    # 6 cubic elements and EI > 0: omega_2 within 1 % (6 elements: 0.56 %).
    np.testing.assert_allclose(omega, kolodner, rtol=1e-2, atol=0)
    assert ds.bifurcation_omega.attrs["units"] == "rad s-1"
    # A rerun recomputes nothing; with retry_failed only the failed point (and it fails
    # again: EI < 0 stays impossible).
    args = (HELICOSEIR, {"EI": [-1e-3, 1e-4 * g]}, tmp_path / "h")
    fixed = {"branches": 0, "n_elements": 6}
    assert run_sweep(*args, fixed, scheduler=IN_PROCESS).attrs["n_computed"] == 0
    again = run_sweep(*args, fixed, scheduler=IN_PROCESS, retry_failed=True)
    assert again.attrs["n_computed"] == 1 and again.attrs["n_failed"] == 1
    xr.testing.assert_equal(again, ds)


def test_helicoseir_branches_equal_the_study_run_directly(tmp_path):
    # Branch 1 of a 4-element chain up to 2 sqrt(g/L), no 3D stability (about 1 s).
    # Reference: the study's own public function, run without the sweep; its
    # per-branch status and message are renamed (the sweep's are per grid point).
    from helicoseir_study.chain import ChainParameters
    from helicoseir_study.study import StudyOptions, run_study

    g = 9.81
    fixed = {"branches": 1, "n_elements": 4, "stability_3d": False,
             "omega_max": 2 * np.sqrt(g)}
    ds = run_sweep(HELICOSEIR, {"EI": [1e-3 * g]}, tmp_path / "h", fixed,
                   scheduler=IN_PROCESS)
    assert str(ds.status.values[0]) == "completed", ds.message.values
    direct = run_study(
        ChainParameters.from_mapping({"EI": 1e-3 * g, "n_elements": 4}),
        StudyOptions(modes=(1,), omega_max=2 * np.sqrt(g), stability_3d=False),
    )
    point = ds.isel(EI=0)
    np.testing.assert_array_equal(point.free_end_radius.values,
                                  direct.free_end_radius.values)
    assert list(point.branch_status.values) == list(direct.status.values)
    assert list(point.branch_message.values) == list(direct.message.values)


@pytest.mark.slow
def test_fmu_ensemble_matches_in_process_reference(tmp_path):
    # Slow: builds (compiles) an FMU, about 10 s on the shared machine.
    # Reference: fmu.reference.simulate_in_process, the Python twin of the FMU's doStep
    # (CasADi VM), on the same grid and driving input.  The FMU (generated C) matches it
    # to round-off (fmu/README.md: bit for bit on the toy scenes); rtol 1e-12 allows
    # for -O2 code versus the VM.
    from fmu.check import default_input
    from fmu.package import build_fmu
    from fmu.reference import simulate_in_process
    from fmu.scenes import oscillator_step_model

    sm = oscillator_step_model()
    path = build_fmu(sm, tmp_path / "oscillator.fmu")
    k = [4.0 * np.pi**2, 16.0 * np.pi**2]
    ds = run_sweep(
        FMU,
        {"stiffness": k, "mass": [-1.0, 1.0]},
        tmp_path / "s",
        {"fmu": str(path), "stop_time": 0.5, "step": 0.01},
        scheduler=IN_PROCESS,
    )
    # mass = -1 kg is below the FMU's min = 1e-12 kg: fmi2SetReal refuses it.
    assert list(ds.status.sel(mass=-1.0).values) == ["failed", "failed"]
    assert all(m for m in ds.message.sel(mass=-1.0).values)
    times = ds.time.values
    np.testing.assert_allclose(times, np.arange(51) * 0.01, rtol=0, atol=1e-12)
    u = default_input(times, [0.0], [None], [None])
    for stiffness in k:
        ref = simulate_in_process(
            sm, times, u, parameters={"stiffness": stiffness, "mass": 1.0}
        )
        point = ds.sel(stiffness=stiffness, mass=1.0)
        assert str(point.status.values) == "completed"
        for o in sm.outputs:
            np.testing.assert_allclose(
                point[o.name].values, ref[o.name].values, rtol=1e-12, atol=1e-14
            )


@pytest.mark.slow
def test_command_interrupted_then_rerun(tmp_path):
    # The real command, stopped with SIGINT once two points are stored, then rerun.
    import json
    import signal
    import time

    store = tmp_path / "store"
    argv = [
        sys.executable,
        "-m",
        "ancf_core.cli",
        "sweep",
        "simulate",
        "pendulum",
        "--grid",
        "n_elements=1:8:8",
        "--set",
        "t_end=0.05",
        "--workers",
        "2",
        "-o",
        str(store),
        "--quiet",
    ]
    proc = subprocess.Popen(
        argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    deadline = time.monotonic() + 300
    while len(list((store / "tasks").glob("task_*.npz"))) < 2:
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.1)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    n_stored = len(list((store / "tasks").glob("task_*.npz")))
    assert 2 <= n_stored < 8
    rerun = subprocess.run(
        argv + ["--json"], capture_output=True, text=True, timeout=300
    )
    assert rerun.returncode == 0, rerun.stderr
    summary = json.loads(rerun.stdout)
    assert summary["computed"] == 8 - n_stored and summary["completed"] == 8
    fresh = run_sweep(
        SIMULATE,
        {"n_elements": list(range(1, 9))},
        tmp_path / "ref",
        {"scene": "pendulum", "t_end": 0.05},
        scheduler=IN_PROCESS,
    )
    xr.testing.assert_equal(open_sweep(store), fresh)


def test_existing_scheduler_by_address(tmp_path, in_process):
    # --scheduler ADDRESS: an already running cluster (here threads in this process).
    from dask.distributed import LocalCluster

    grid = {"n_elements": [2], "E": GRID["E"]}
    with LocalCluster(
        n_workers=1, threads_per_worker=1, processes=False, dashboard_address=":0"
    ) as cluster:
        ds = run_sweep(
            SIMULATE, grid, tmp_path / "s", FIXED, scheduler=cluster.scheduler_address
        )
    xr.testing.assert_equal(
        ds.drop_vars(["n_elements"]).squeeze(drop=True),
        in_process.sel(n_elements=2).drop_vars("n_elements").dropna("node", how="all"),
    )


def test_library_is_given_the_study_not_its_name(tmp_path):
    with pytest.raises(ValueError, match="'simulate': expected a SweepStudy"):
        run_sweep("simulate", GRID, tmp_path / "s", FIXED, scheduler=IN_PROCESS)
    assert not (tmp_path / "s").exists()


def test_piped_sweep_progress_is_plain_lines(tmp_path):
    # issue 14: progress on a pipe is plain lines (no tqdm carriage returns), the first
    # at 0 of N and the last at N of N
    store = tmp_path / "store"
    proc = subprocess.run(
        [sys.executable, "-m", "ancf_core.cli", "sweep", "simulate", "pendulum",
         "--grid", "n_elements=1:3:3", "--set", "t_end=0.01",
         "--scheduler", "in-process", "-o", str(store)],
        capture_output=True, text=True, timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert "\r" not in proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("sweep: ")]
    assert lines[0] == "sweep: 0/3 points (0 failed)", proc.stderr
    assert lines[-1] == "sweep: 3/3 points (0 failed)", proc.stderr
