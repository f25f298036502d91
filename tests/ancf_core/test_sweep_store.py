"""The sweep store (ancf_core.sweep.store): one lock per store, verified point files.

Reproduces issue 13 items 3 and 4: two sweeps on one store (the second is refused, a
killed one leaves no stale lock), and a changed float in a point's file (a damaged
point: recomputed and reported, never used).  References: the Datasets written (a
point file must give back exactly what was written), direct runs of the scene
(``simulate_scene``), and the pid of the process that holds the lock.
"""

from __future__ import annotations

import json
import logging
import signal
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
import xarray as xr

from ancf_core.cli import main
from ancf_core.cli.sweep_studies import STUDIES
from ancf_core.scene_simulation import simulate_scene
from ancf_core.sweep import IN_PROCESS, StoreInUse, open_sweep, run_sweep
from ancf_core.sweep.store import (
    LOCK_NAME,
    DamagedPoint,
    SweepStore,
    TaskRecord,
    decode_point,
    encode_point,
    hold_lock,
)

SIMULATE = STUDIES["simulate"]

FIXED = {"scene": "pendulum", "t_end": 0.01, "dt": 1e-3}
GRID = {"n_elements": [1, 2, 3]}


def _sample() -> xr.Dataset:
    """A Dataset with every kind of value a study returns."""
    rng = np.random.default_rng(3)
    pos = rng.normal(size=(4, 3, 2))
    pos[1, 2, 0] = np.nan
    return xr.Dataset(
        {
            "position": (("time", "node", "component"), pos, {"units": "m"}),
            "steps": ("time", np.arange(4, dtype=np.int64), {"units": "1"}),
            "stable": ("time", np.array([True, False, True, True])),
            "branch_status": ("node", np.array(["completed", "error", ""], object)),
            "label": ("node", np.array(["a", "bb", "ccc"])),
            "energy": ((), np.float64(-np.inf), {"long_name": "E"}),
        },
        coords={
            "time": ("time", np.linspace(0, 0.3, 4), {"units": "s"}),
            "node": ("node", np.arange(3)),
            "component": ("component", np.array(["x", "y"])),
            "arclength": ("node", np.array([0.0, 0.5, 1.0]), {"units": "m"}),
        },
        attrs={
            "scene": "pendulum",
            "EI": 0.1,
            "n_elements": np.int64(2),
            "omega": np.array([1.5, np.nan, 3.0]),
            "status": "completed",
        },
    )


def test_point_file_gives_back_what_was_written():
    ds = _sample()
    header, back = decode_point(encode_point({"index": 7, "status": "completed"}, ds))
    assert header["index"] == 7 and header["status"] == "completed"
    xr.testing.assert_identical(back, ds)
    for name in ds.variables:
        assert back[name].dtype == ds[name].dtype, name
    np.testing.assert_array_equal(back.attrs["omega"], ds.attrs["omega"])


@pytest.mark.parametrize(
    "damage",
    [
        "one float",
        "half",
        "empty",
        "random",
        "header",
    ],
)
def test_damaged_point_file_is_refused(damage):
    ds = _sample()
    data = encode_point({"index": 0, "status": "completed"}, ds)
    if damage == "one float":  # the case: one stored value changed
        old = struct.pack("<d", ds.time.values[2])
        assert data.count(old) == 1
        data = data.replace(old, struct.pack("<d", 0.25))
    elif damage == "half":
        data = data[: len(data) // 2]
    elif damage == "empty":
        data = b""
    elif damage == "random":
        data = np.random.default_rng(1).bytes(len(data))
    else:  # the point's status edited in the header, same length
        data = data.replace(b'"completed"', b'"failed!!!"', 1)
    with pytest.raises(DamagedPoint):
        decode_point(data)


def test_changed_float_is_a_damaged_point_recomputed_and_reported(tmp_path, caplog):
    store = tmp_path / "store"
    first = run_sweep(SIMULATE, GRID, store, FIXED, scheduler=IN_PROCESS)
    path = store / "tasks" / "task_000002.npz"
    data = path.read_bytes()
    tip = first.tip_y.sel(n_elements=3).values
    old = struct.pack("<d", tip[-1])
    assert old in data  # in tip_y and in position: the first one is changed
    path.write_bytes(data.replace(old, struct.pack("<d", tip[-1] + 1e-3), 1))
    # Reading the store (no run) shows the point as damaged, without its data.
    seen = open_sweep(store)
    assert list(seen.status.values) == ["completed", "completed", "damaged"]
    assert "content hash mismatch" in str(seen.message.values[2])
    assert np.all(np.isnan(seen.tip_y.sel(n_elements=3).values))
    with caplog.at_level(logging.WARNING, logger="ancf_core.sweep"):
        again = run_sweep(SIMULATE, GRID, store, FIXED, scheduler=IN_PROCESS)
    assert again.attrs["n_computed"] == 1 and again.attrs["n_damaged_recomputed"] == 1
    (warning,) = [r.getMessage() for r in caplog.records if "damaged" in r.getMessage()]
    assert "point 2 (n_elements=3)" in warning
    assert (store / "tasks" / "task_000002.npz.damaged").is_file()
    # Reference: the point run directly, without the sweep.
    direct = simulate_scene("pendulum", {"n_elements": 3}, t_end=0.01, dt=1e-3)
    np.testing.assert_array_equal(again.tip_y.sel(n_elements=3).values, direct.tip_y)
    assert list(again.status.values) == ["completed"] * 3


def test_command_reports_damaged_points(tmp_path, capsys):
    # The same through `ancf sweep --json` (in process: a subprocess costs seconds).
    store = tmp_path / "store"
    argv = ["sweep", "simulate", "pendulum", "--grid", "n_elements=1:3:3",
            "--set", "t_end=0.01", "--set", "dt=0.001", "-o", str(store),
            "--scheduler", "in-process", "--quiet", "--json"]
    assert main(argv) == 0
    capsys.readouterr()
    path = store / "tasks" / "task_000001.npz"
    path.write_bytes(path.read_bytes()[:-100])  # a truncated file (full disk)
    assert main(argv) == 0
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    assert summary["damaged_recomputed"] == 1 and summary["computed"] == 1
    assert summary["completed"] == 3


def test_file_of_another_point_is_damaged(tmp_path):
    store = tmp_path / "store"
    run_sweep(SIMULATE, GRID, store, FIXED, scheduler=IN_PROCESS)
    tasks = store / "tasks"
    (tasks / "task_000001.npz").write_bytes((tasks / "task_000000.npz").read_bytes())
    record = SweepStore.open(store).read(1)
    assert record.status == "damaged" and "another sweep or point" in record.message


def test_locked_store_refused_in_process(tmp_path):
    # flock locks belong to open files: a second open in the same process conflicts,
    # as another process's would.
    store = tmp_path / "store"
    store.mkdir()
    with hold_lock(store):
        with pytest.raises(StoreInUse, match="in use by another sweep"):
            run_sweep(SIMULATE, GRID, store, FIXED, scheduler=IN_PROCESS)
    # Released: the sweep runs.
    ds = run_sweep(SIMULATE, GRID, store, FIXED, scheduler=IN_PROCESS)
    assert ds.attrs["n_completed"] == 3


def test_store_of_something_else_gets_no_lock_file(tmp_path):
    other = tmp_path / "photos"
    other.mkdir()
    (other / "a.jpg").write_bytes(b"\xff\xd8")
    with pytest.raises(ValueError, match="not a sweep store"):
        run_sweep(SIMULATE, GRID, other, FIXED, scheduler=IN_PROCESS)
    assert sorted(p.name for p in other.iterdir()) == ["a.jpg"]


def _argv(store, extra=(), grid="n_elements=1:3:3", t_end="0.05"):
    return [
        sys.executable,
        "-m",
        "ancf_core.cli",
        "sweep",
        "simulate",
        "pendulum",
        "--grid",
        grid,
        "--set",
        f"t_end={t_end}",
        "-o",
        str(store),
        "--quiet",
        "--json",
        *extra,
    ]


def _wait_for_holder(proc, store, timeout=120.0):
    """Wait until ``proc`` holds the store's lock (its pid in the lock file)."""
    deadline = time.monotonic() + timeout
    while True:
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the first sweep never took the lock"
        try:
            if json.loads((store / LOCK_NAME).read_text())["pid"] == proc.pid:
                return
        except (OSError, ValueError, KeyError):
            pass
        time.sleep(0.02)


def _refused(store, holder, extra=()):
    """Run a second sweep command on ``store``; check its one-line refusal."""
    second = subprocess.run(
        _argv(store, extra), capture_output=True, text=True, timeout=120
    )
    assert second.returncode == 2, second.stderr
    lines = second.stderr.strip().splitlines()
    assert len(lines) == 1 and "in use by another sweep" in lines[0], lines
    assert f"pid {holder.pid}" in lines[0]


def test_second_sweep_command_refused_and_killed_one_leaves_no_lock(tmp_path):
    # Two `ancf sweep` commands on one store.  The first is stopped (SIGSTOP) the
    # moment it holds the lock, so the second certainly meets it: refused in one
    # line.  Then the first is killed (SIGKILL, no cleanup of its own): the operating
    # system drops its lock, and a third command completes the sweep.
    store = tmp_path / "store"
    first = subprocess.Popen(
        _argv(store, ["--scheduler", "in-process"]),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        _wait_for_holder(first, store)
        first.send_signal(signal.SIGSTOP)
        _refused(store, first, ["--scheduler", "in-process"])
    finally:
        first.kill()
        first.communicate(timeout=60)
    third = subprocess.run(
        _argv(store, ["--scheduler", "in-process"]),
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert third.returncode == 0, third.stderr
    summary = json.loads(third.stdout)
    assert summary["completed"] == 3 and summary["damaged_recomputed"] == 0
    # Reference: one point run directly.
    direct = simulate_scene("pendulum", {"n_elements": 2}, t_end=0.05)
    np.testing.assert_array_equal(
        open_sweep(store).tip_y.sel(n_elements=2).values, direct.tip_y
    )


@pytest.mark.slow
def test_second_sweep_command_refused_while_first_runs_on_cluster(tmp_path):
    # Slow (two commands, a LocalCluster: about 40 s on the shared machine).  The
    # issue's case: the first sweep on the default LocalCluster, running; the second
    # is refused before it computes anything; the first completes every point.
    store = tmp_path / "store"
    args = ["--workers", "1"]
    first = subprocess.Popen(
        _argv(store, args, grid="n_elements=1:6:6", t_end="0.5"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    _wait_for_holder(first, store)
    second = subprocess.run(
        _argv(store, args, grid="n_elements=1:6:6", t_end="0.5"),
        capture_output=True,
        text=True,
        timeout=120,
    )
    out, err = first.communicate(timeout=600)
    assert second.returncode == 2, second.stderr
    lines = second.stderr.strip().splitlines()
    assert len(lines) == 1 and f"in use by another sweep (pid {first.pid}" in lines[0]
    assert first.returncode == 0, err
    assert json.loads(out)["completed"] == 6
    ds = open_sweep(store)
    direct = simulate_scene("pendulum", {"n_elements": 4}, t_end=0.5)
    np.testing.assert_array_equal(ds.tip_y.sel(n_elements=4).values, direct.tip_y)


def test_record_round_trip_through_store(tmp_path):
    # A failed point is stored without data; its message and times come back.
    store = tmp_path / "store"
    run_sweep(SIMULATE, {"n_elements": [1]}, store, FIXED, scheduler=IN_PROCESS)
    st = SweepStore.open(store)
    st.write(TaskRecord(0, "failed", "ValueError: E=-1.0: must be positive", 0.5))
    back = st.read(0)
    assert (back.status, back.message, back.dataset) == (
        "failed",
        "ValueError: E=-1.0: must be positive",
        None,
    )
    assert back.wall_time == 0.5 and np.isnan(back.cpu_time)
    # A result no point file can hold (Python objects) is stored as a failed point.
    odd = xr.Dataset({"a": ("x", np.array([None, 1.0], dtype=object))})
    st.write(TaskRecord(0, "completed", "", 0.5, odd))
    back = st.read(0)
    assert back.status == "failed" and "'a' holds Python objects" in back.message


def test_store_of_format_1_resumes_with_its_netcdf_points(tmp_path):
    # A store written before the hash (netCDF points with sweep_* attrs, as
    # reports/sweep_bifurcation/ holds): its points are used, not recomputed.
    from ancf_core.results import write_netcdf

    store = tmp_path / "store"
    run_sweep(SIMULATE, GRID, store, FIXED, scheduler=IN_PROCESS)
    st = SweepStore.open(store)
    rec = st.read(0)
    legacy = rec.dataset.copy()
    legacy.attrs.update(
        sweep_key=st.key,
        sweep_index=0,
        sweep_status=rec.status,
        sweep_message=rec.message,
        sweep_wall_time=rec.wall_time,
        sweep_cpu_time=rec.cpu_time,
    )
    write_netcdf(legacy, st.legacy_task_path(0))
    st.task_path(0).unlink()
    ds = run_sweep(SIMULATE, GRID, store, FIXED, scheduler=IN_PROCESS)
    assert ds.attrs["n_computed"] == 0 and ds.attrs["n_completed"] == 3
    direct = simulate_scene("pendulum", {"n_elements": 1}, t_end=0.01, dt=1e-3)
    np.testing.assert_array_equal(
        ds.tip_y.sel(n_elements=1).values, direct.tip_y.values
    )


def test_damaged_manifest_repaired_from_the_arguments(tmp_path, caplog):
    # The manifest is checked against its own key.  Garbage in it: reading the store
    # is refused in one line; a rerun with the sweep's arguments rewrites it (every
    # point file carries the sweep's key) and recomputes nothing.
    store = tmp_path / "store"
    first = run_sweep(SIMULATE, GRID, store, FIXED, scheduler=IN_PROCESS)
    mpath = store / "manifest.json"
    good = mpath.read_text()
    mpath.write_bytes(b"\x00" * 40)
    with pytest.raises(ValueError, match="manifest.json is damaged"):
        open_sweep(store)
    with caplog.at_level(logging.WARNING, logger="ancf_core.sweep_store"):
        again = run_sweep(SIMULATE, GRID, store, FIXED, scheduler=IN_PROCESS)
    assert again.attrs["n_computed"] == 0
    assert any("rewritten" in r.getMessage() for r in caplog.records)
    assert json.loads(mpath.read_text()) == json.loads(good)
    xr.testing.assert_equal(again.drop_attrs(), first.drop_attrs())


def test_edited_manifest_refused(tmp_path):
    # One grid value changed by hand: the coordinates of open_sweep would lie.
    store = tmp_path / "store"
    run_sweep(SIMULATE, GRID, store, FIXED, scheduler=IN_PROCESS)
    mpath = store / "manifest.json"
    manifest = json.loads(mpath.read_text())
    manifest["grid"][0]["values"][2] = 4
    mpath.write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="does not match its key"):
        open_sweep(store)
    # A rerun of another sweep cannot adopt the points of this one.
    with pytest.raises(ValueError, match="points of another sweep"):
        run_sweep(SIMULATE, {"n_elements": [1, 2, 4]}, store, FIXED,
                  scheduler=IN_PROCESS)
