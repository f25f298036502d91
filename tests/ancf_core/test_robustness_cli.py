"""Robustness of the ``ancf`` commands (issue 13): interrupts, kills, bad paths, sizes.

Each test reproduces one reported failure class in a subprocess or through ``main`` and
checks the fix: Ctrl-C keeps the points computed so far (exit 130), SIGKILL during a
write leaves the previous file intact, an unwritable or wrong output path is refused
before the computation, runaway sizes are refused naming the limit, ``--json`` is strict
JSON, conflicting options are refused in one line, no command overwrites its input, a
failed run does not replace an earlier ``-o`` file.

We run as root in CI, and root ignores permission bits, so "read-only" targets are a
path under a regular file and ``/proc`` (where nobody can create files); the
chmod-based case runs only for other users and is skipped for root, saying so.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from ancf_core.cli import main

PY = sys.executable


def _ancf_process(*args: str, timeout: float = 60.0):
    """Run ``ancf ARGS`` in a subprocess; return (exit code, stdout, stderr, time)."""
    t0 = time.perf_counter()
    proc = subprocess.run(
        [PY, "-m", "ancf_core.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    return proc.returncode, proc.stdout, proc.stderr, time.perf_counter() - t0


@pytest.fixture
def ancf(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch):
    """Run ``ancf ARGS`` in process (the entry point's ``main``) from ``cwd``; return
    (exit code, stdout, stderr, seconds).  In process: a subprocess costs seconds of
    imports each."""

    def run(*args: str, cwd: Path | None = None):
        if cwd is not None:
            monkeypatch.chdir(cwd)
        capsys.readouterr()
        t0 = time.perf_counter()
        try:
            rc = main(list(args))
        except SystemExit as exc:  # argparse usage errors
            rc = int(exc.code or 0)
        seconds = time.perf_counter() - t0
        cap = capsys.readouterr()
        return rc, cap.out, cap.err, seconds

    return run


def _one_error_line(err: str) -> str:
    """Return the error line (argparse's usage lines before it are allowed)."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    lines = [ln for ln in lines if "error:" in ln] or lines
    assert len(lines) == 1, err
    assert "Traceback" not in err
    return lines[0]


# --- item 1: Ctrl-C on ancf simulate ------------------------------------------------


@pytest.mark.parametrize("integrator", [None, "generalized_alpha", "generated_alpha"])
def test_sigint_during_simulate_keeps_consistent_points_and_exits_130(
    tmp_path: Path, integrator: str | None
) -> None:
    """None: the scene's default (a compiled step running many steps per C call)."""
    out = tmp_path / "run.nc"
    chosen = [] if integrator is None else ["--integrator", integrator]
    cmd = [
        PY,
        "-m",
        "ancf_core.cli",
        "-v",
        "simulate",
        "pendulum",
        "--set",
        "n_elements=2",
        *chosen,
        "--dt",
        "1e-3",
        "--t-end",
        "1000",
        "--quiet",
        "-o",
        str(out),
    ]
    proc = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert proc.stderr is not None
    started = False
    deadline = time.monotonic() + 60
    lines = []
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        lines.append(line)
        if "integrating from" in line:  # the driver's first log line: steps begin
            started = True
            break
        if not line and proc.poll() is not None:
            break
    assert started, "".join(lines)
    # inside the stepping: the Python step takes ~1 ms, the compiled ones ~10 us (few
    # points to post-process keep the test short; 1 s for the Python one: on a loaded
    # machine (pytest -n 2 beside other jobs) 0.3 s gave only the first step)
    time.sleep(1.0 if integrator == "generalized_alpha" else 0.05)
    proc.send_signal(signal.SIGINT)
    stdout, rest = proc.communicate(timeout=60)
    err = "".join(lines) + rest
    assert proc.returncode == 130, err
    # the failures of the report: CasADi's SystemError / garbled-argument messages
    assert "SystemError" not in err and "Function_call" not in err
    assert "Traceback" not in err
    with xr.open_dataset(out) as ds:
        assert ds.attrs["status"] == "interrupted"
        assert "interrupted by user" in ds.attrs["message"]
        t = ds.time.values
        tip_y = ds.tip_y.values
    assert t.size >= 2  # the start and at least one completed step
    assert np.all(np.diff(t) > 0)
    # Reference: the same run, uninterrupted, to the last recorded time; a point
    # recorded from a state in flight (mid-Newton) would differ from it.
    from ancf_core.scene_simulation import simulate_scene

    n = min(t.size, 200)
    ref = simulate_scene(
        "pendulum",
        {"n_elements": 2},
        integrator=integrator,
        dt=1e-3,
        t_end=float(t[n - 1]),
    )
    np.testing.assert_allclose(ref.time.values, t[:n], rtol=1e-12, atol=1e-12)
    # same steps, same arithmetic: equal to round-off (Newton tolerance 1e-10 relative)
    np.testing.assert_allclose(ref.tip_y.values, tip_y[:n], rtol=1e-9, atol=1e-12)


def _sigint() -> None:
    os.kill(os.getpid(), signal.SIGINT)
    time.sleep(0.01)  # the handler runs between bytecodes of the main thread


def test_a_second_sigint_aborts_a_run_but_not_the_saving() -> None:
    from ancf_core.solvers.simulate import DeferredInterrupt

    with DeferredInterrupt() as flag:  # the driver's own: first flags, second aborts
        _sigint()
        assert flag.requested
        with pytest.raises(KeyboardInterrupt):
            _sigint()
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with DeferredInterrupt(shield=True) as outer:  # the CLI's around a driver run
        with DeferredInterrupt() as run:
            _sigint()
            assert run.requested and outer.requested
            with pytest.raises(KeyboardInterrupt):  # a step that does not return
                _sigint()
        _sigint()  # building and writing the result: not cut short
        _sigint()
        assert outer.requested
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


# --- item 2: SIGKILL during a write -------------------------------------------------

_KILL_DURING_WRITE = textwrap.dedent(
    """
    import os, signal, sys
    import numpy as np, xarray as xr
    real_replace = os.replace
    def kill_instead(src, dst):  # the moment between the data written and the rename
        assert os.path.getsize(src) > 0
        os.kill(os.getpid(), signal.SIGKILL)
    os.replace = kill_instead
    x = ("n", np.full(100000, 2.0), {"units": "m", "long_name": "x"})
    ds = xr.Dataset({"x": x})
    if sys.argv[2] == "helicoseir":
        from helicoseir_study.results import write_dataset as write
    else:
        from ancf_core.results import write_netcdf as write
    write(ds, sys.argv[1])
    """
)


@pytest.mark.parametrize("writer", ["ancf_core", "helicoseir"])
def test_sigkill_during_a_dataset_write_leaves_the_previous_file(
    tmp_path: Path, writer: str
) -> None:
    target = tmp_path / "branches.nc"
    old = xr.Dataset({"x": ("n", np.ones(3), {"units": "m", "long_name": "x"})})
    old.to_netcdf(target, engine="h5netcdf")
    before = target.read_bytes()
    proc = subprocess.run(
        [PY, "-c", _KILL_DURING_WRITE, str(target), writer],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == -signal.SIGKILL, proc.stderr
    assert target.read_bytes() == before  # in-place writing left 0 bytes here
    with xr.open_dataset(target, engine="h5netcdf") as ds:
        np.testing.assert_allclose(ds.x.values, 1.0, rtol=0, atol=0)


def test_atomic_write_failure_removes_its_temporary_file(tmp_path: Path) -> None:
    from ancf_core.atomic import atomic_path

    target = tmp_path / "a.json"
    target.write_text("old")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("disk full")
    assert target.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.json"]


# --- item 8: unwritable outputs refused before the computation ----------------------


def _unwritable_paths(tmp_path: Path) -> list[tuple[str, str]]:
    """(path, fragment of the error) that nobody, root included, can write."""
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    return [
        (str(a_file / "out.nc"), "is a file, not a directory"),
        ("/proc/ancf_out.nc", "cannot create files in '/proc'"),
    ]


@pytest.mark.parametrize(
    "command",
    [
        ["static", "cantilever", "--set", "n_elements=2", "-o"],
        ["simulate", "pendulum", "--set", "n_elements=2", "--t-end", "1e-3", "-o"],
        ["helicoseir", "--modes", "1", "--set", "n_elements=4", "-o"],
        ["helicoseir", "--modes", "1", "--set", "n_elements=4", "--plot"],
    ],
)
def test_unwritable_outputs_are_refused_before_the_computation(
    ancf, tmp_path: Path, command: list[str]
) -> None:
    for path, fragment in _unwritable_paths(tmp_path):
        if command[-1] == "--plot":
            path = path.replace(".nc", ".png")
        rc, out, err, seconds = ancf(*command, path)
        line = _one_error_line(err)
        assert rc == 2 and fragment in line and out == ""
        assert command[-1] in line  # names the option


def test_a_directory_as_output_file_is_refused(ancf, tmp_path: Path) -> None:
    d = tmp_path / "run.nc"
    d.mkdir()
    rc, _, err, _ = ancf("static", "cantilever", "--set", "n_elements=2", "-o", str(d))
    assert rc == 2 and "is a directory" in _one_error_line(err)


@pytest.mark.skipif(
    os.geteuid() == 0,
    reason="root ignores permission bits; the "
    "/proc and under-a-file cases above cover unwritable targets",
)
def test_read_only_directory_by_permissions(ancf, tmp_path: Path) -> None:
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        rc, _, err, _ = ancf(
            "static", "cantilever", "--set", "n_elements=2", "-o", str(ro / "x.nc")
        )
        assert rc == 2 and "cannot create files" in _one_error_line(err)
    finally:
        ro.chmod(0o700)


def test_sweep_and_report_refuse_unwritable_directories(ancf, tmp_path: Path) -> None:
    rc, _, err, _ = ancf(
        "sweep", "simulate", "pendulum", "--grid", "E=1e6,2e6", "-o", "/proc/ancf_store"
    )
    assert rc == 2 and "cannot create files in '/proc'" in _one_error_line(err)
    rc, _, err, _ = ancf("report", "--only", "stability.py", "--out", "/proc/ancf_rep")
    assert rc == 2 and "--out" in _one_error_line(err)


def test_unreachable_scheduler_is_one_line(ancf, tmp_path: Path) -> None:
    rc, _, err, seconds = ancf(
        "sweep",
        "simulate",
        "pendulum",
        "--grid",
        "E=1e6",
        "--scheduler",
        "tcp://127.0.0.1:1",
        "-o",
        str(tmp_path / "s"),
    )
    assert rc == 2 and "cannot reach a Dask scheduler" in _one_error_line(err)
    assert not (tmp_path / "s").exists()


# --- item 9: ancf -v SUBCOMMAND ------------------------------------------------------


@pytest.mark.parametrize(
    ("command", "own_option"),
    [
        ("simulate", "--integrator"),
        ("identify", "--drift-degree"),
        ("helicoseir", "--plot-shapes"),
        ("fmu", "build"),
        ("report", "--quick"),
        ("sweep", "--grid"),
    ],
)
def test_verbose_before_every_subcommand(
    command: str, own_option: str, capsys: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["-v", command, "--help"])
    assert exc.value.code == 0
    assert own_option in capsys.readouterr().out


def test_verbose_modes_matches_the_cantilever_frequency(
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``-v`` before and after the subcommand; the answer is the textbook one."""
    from ancf_core.scenes import SCENES

    p = {q.name: q.default for q in SCENES["cantilever"].parameters}
    # Euler-Bernoulli clamped-free: f1 = (1.8751^2 / (2 pi L^2)) sqrt(EI / mu)
    f1 = 1.87510407**2 / (2 * math.pi * p["length"] ** 2) * math.sqrt(p["EI"] / p["mu"])
    for argv in (["-v", "modes", "cantilever"], ["modes", "-v", "cantilever"]):
        assert main([*argv, "--set", "n_elements=8", "--count", "1", "--json"]) == 0
        got = json.loads(capsys.readouterr().out)["frequency"][0]
        # 8 cubic elements: discretization error ~1e-6 of f1 (h^4 convergence)
        assert got == pytest.approx(f1, rel=1e-5)


# --- item 10: sizes ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("command", "limit"),
    [
        (["static", "cantilever", "--set", "n_elements=10000000"], "max_elements"),
        (
            [
                "simulate",
                "pendulum",
                "--set",
                "n_elements=2",
                "--integrator",
                "generalized_alpha",
                "--dt",
                "1e-9",
            ],
            "max_steps",
        ),
        (
            [
                "simulate",
                "pendulum",
                "--set",
                "n_elements=2",
                "--integrator",
                "generalized_alpha",
                "--dt",
                "1e-12",
            ],
            "max_steps",
        ),
        (
            [
                "simulate",
                "pendulum",
                "--set",
                "n_elements=2",
                "--n-output",
                "100000000",
            ],
            "max_memory",
        ),
        (
            ["sweep", "simulate", "pendulum", "--grid", "E=1:2:1000000000", "-o", "S"],
            "max_points",
        ),
    ],
)
def test_runaway_sizes_are_refused_up_front(
    ancf, tmp_path: Path, command: list[str], limit: str
) -> None:
    rc, _, err, seconds = ancf(*command, cwd=tmp_path)
    line = _one_error_line(err)
    assert rc == 2 and limit in line and "--allow-large" in line
    assert seconds < 20  # before any work: was 2.2 GB after 90 s, or a hang
    assert not (tmp_path / "S").exists()


def test_a_step_below_the_time_resolution_is_refused_even_with_allow_large(
    ancf, tmp_path: Path
) -> None:
    # 1 + 1e-300 == 1 in IEEE double: the run could never advance (was
    # ZeroDivisionError); 2.2e-16 is the machine epsilon at t = 1 s
    rc, _, err, seconds = ancf(
        "simulate",
        "pendulum",
        "--set",
        "n_elements=2",
        "--integrator",
        "generalized_alpha",
        "--dt",
        "1e-300",
        "--allow-large",
    )
    assert rc == 2 and "would not advance" in _one_error_line(err)


def test_warnings_are_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    import warnings

    from ancf_core.cli.dispatch import _show_warning

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = _show_warning
        np.log(np.zeros(1))  # RuntimeWarning: divide by zero encountered in log
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("ancf: warning: RuntimeWarning: ")


def test_limits_refuse_past_them_and_allow_below(tmp_path: Path) -> None:
    from ancf_core.limits import SizeLimits
    from ancf_core.scene_simulation import simulate_scene

    tight = SizeLimits(max_steps=50)
    with pytest.raises(ValueError, match="max_steps=50"):
        simulate_scene(
            "pendulum",
            {"n_elements": 2},
            integrator="generalized_alpha",
            dt=1e-3,
            t_end=0.1,
            limits=tight,
        )
    ds = simulate_scene(
        "pendulum",
        {"n_elements": 2},
        integrator="generalized_alpha",
        dt=1e-3,
        t_end=0.04,
        limits=tight,
    )
    assert ds.attrs["status"] == "completed" and ds.time.size == 41
    # error-controlled steps are counted during the run: DOPRI5 at rtol 1e-6 needs
    # several hundred steps for 1 s of the pendulum (772 measured), so 50 stop it
    ds = simulate_scene(
        "pendulum",
        {"n_elements": 2},
        integrator="dopri5",
        rtol=1e-6,
        t_end=1.0,
        limits=tight,
    )
    assert ds.attrs["status"] == "failed" and "max_steps=50" in ds.attrs["message"]
    assert ds.attrs["steps"] <= 50 and float(ds.time[-1]) < 1.0
    # --allow-large passes SizeLimits.unlimited(): no limit refuses anything
    SizeLimits.unlimited().check("max_steps", 1e30, "anything")


# --- item 13: strict JSON ------------------------------------------------------------


def test_json_emits_null_for_non_finite_values(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from ancf_core.cli.common import emit_json

    emit_json(
        {
            "a": float("nan"),
            "b": [np.inf, 1.5],
            "c": np.float64(-np.inf),
            "d": np.array([np.nan, 2.0]),
        }
    )
    text = capsys.readouterr().out

    def refuse(token: str) -> None:
        raise AssertionError(f"non-JSON token {token}")

    assert json.loads(text, parse_constant=refuse) == {
        "a": None,
        "b": [None, 1.5],
        "c": None,
        "d": [None, 2.0],
    }


def test_simulate_json_is_strict(capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(
            [
                "simulate",
                "pendulum",
                "--set",
                "n_elements=2",
                "--t-end",
                "0.01",
                "--integrator",
                "generalized_alpha",
                "--json",
            ]
        )
        == 0
    )
    out = json.loads(
        capsys.readouterr().out,
        parse_constant=lambda c: pytest.fail(f"non-JSON token {c}"),
    )
    assert out["status"] == "completed" and out["time"] == pytest.approx(
        0.01, rel=1e-12
    )


# --- items 6, 12, 14: inputs, failed runs, conflicting options ----------------------


def test_identify_refuses_to_overwrite_its_record(ancf, tmp_path: Path) -> None:
    rec = tmp_path / "rec.nc"
    rec.write_bytes(b"time,y\n0,1\n")
    before = rec.read_bytes()
    rc, _, err, _ = ancf("identify", str(rec), "-o", str(rec))
    assert rc == 2 and "is also an input" in _one_error_line(err)
    assert rec.read_bytes() == before


def test_a_failed_simulate_keeps_the_previous_output(ancf, tmp_path: Path) -> None:
    out = tmp_path / "run.nc"
    good = [
        "simulate",
        "pendulum",
        "--set",
        "n_elements=2",
        "--integrator",
        "generalized_alpha",
        "--t-end",
        "0.01",
        "--quiet",
        "-o",
        str(out),
    ]
    rc, _, err, _ = ancf(*good)
    assert rc == 0, err
    before = out.read_bytes()
    # h = 0.2 s: Newton diverges at t = 1.2 s (measured), after a few recorded steps
    rc, _, err, _ = ancf(
        "simulate",
        "pendulum",
        "--set",
        "n_elements=2",
        "--integrator",
        "generalized_alpha",
        "--dt",
        "0.2",
        "--t-end",
        "3",
        "--quiet",
        "-o",
        str(out),
    )
    assert rc == 3
    assert out.read_bytes() == before
    aside = tmp_path / "run.partial.nc"
    assert str(aside) in err and "previous" in err
    with xr.open_dataset(aside) as ds:
        assert ds.attrs["status"] == "failed" and ds.time.size >= 2


@pytest.mark.parametrize(
    ("command", "fragment"),
    [
        (["simulate", "pendulum", "--set", "t_end=1", "--t-end", "2"], "conflict"),
        (
            ["simulate", "pendulum", "--integrator", "idas", "--dt", "0.01"],
            "chooses its own steps",
        ),
        (
            ["simulate", "pendulum", "--integrator", "rk4", "--rho-inf", "0.5"],
            "no spectral radius",
        ),
        (["helicoseir", "--set", "model=3d", "--model", "2d"], "conflict"),
        (["helicoseir", "-o", "b.txt"], "expected a file name ending in .nc"),
        (
            ["helicoseir", "--method", "direct", "--inertial-steps", "32"],
            "only with --frame inertial",
        ),
        (["helicoseir", "-o", "h.nc", "--plot-shapes", "h.nc"], "ending in .png"),
        (["helicoseir", "--plot", "f.png", "--plot-shapes", "f.png"], "same file"),
        (["static", "cantilever", "-o", ""], "empty output file name"),
        (["identify", "rec.csv", "--scene", "nosuch"], "unknown scene 'nosuch'"),
        (
            ["sweep", "simulate", "pendulum", "--grid", "E=-1,2e6", "-o", "S"],
            "must be positive",
        ),
        (
            ["static", "cantilever", "--set", "n_elements=2", "--set", "n_elements=3"],
            "given twice",
        ),
        (
            ["sweep", "fmu", "garbage.fmu", "--grid", "stiffness=1,2", "-o", "S"],
            "not an FMU (not a zip archive)",
        ),
        (
            [
                "sweep",
                "simulate",
                "pendulum",
                "--grid",
                "E=1e6",
                "--workers",
                "100000",
                "-o",
                "S",
            ],
            "more than 4 per core",
        ),
    ],
)
def test_conflicting_or_bad_options_are_one_line(
    ancf, tmp_path: Path, command: list[str], fragment: str
) -> None:
    (tmp_path / "rec.csv").write_text(
        "time,y\n"
        + "".join(
            f"{k * 1e-3},{math.exp(-k * 1e-3) * math.sin(60 * k * 1e-3)}\n"
            for k in range(2000)
        )
    )
    (tmp_path / "garbage.fmu").write_bytes(bytes(range(256)))
    rc, out, err, seconds = ancf(*command, cwd=tmp_path)
    assert rc == 2 and fragment in _one_error_line(err), err
    assert seconds < 20 and not (tmp_path / "S").exists()


def test_identify_reads_a_byte_order_mark_and_names_bad_bytes(
    ancf, tmp_path: Path
) -> None:
    t = np.arange(4000) * 1e-3
    # two modes of known frequency (3 Hz, 11 Hz) and damping ratio (1 %, 2 %)
    y = sum(
        a
        * np.exp(-z * 2 * np.pi * f * t)
        * np.cos(2 * np.pi * f * np.sqrt(1 - z**2) * t)
        for a, f, z in ((1e-2, 3.0, 0.01), (4e-3, 11.0, 0.02))
    )
    body = "time,y\n" + "".join(
        f"{a:.17g},{b:.17g}\n" for a, b in zip(t, y, strict=True)
    )
    bom = tmp_path / "bom.csv"
    bom.write_bytes(b"\xef\xbb\xbf" + body.encode())
    rc, out, err, _ = ancf("identify", str(bom), "--json")
    assert rc == 0, err
    fit = json.loads(out)
    np.testing.assert_allclose(fit["frequency"], [3.0, 11.0], rtol=1e-6)
    np.testing.assert_allclose(fit["damping_ratio"], [0.01, 0.02], rtol=1e-4)
    bad = tmp_path / "bad.csv"
    bad.write_bytes(b"time,y\n\xff\xfe,1\n")
    rc, _, err, _ = ancf("identify", str(bad))
    assert rc == 2 and "bad.csv" in _one_error_line(err) and "UTF-8" in err
    rc, _, err, _ = ancf("identify", str(tmp_path))
    assert rc == 2 and "is a directory" in _one_error_line(err)


def test_errors_in_a_real_process_are_one_line() -> None:
    rc, out, err, seconds = _ancf_process(
        "static", "cantilever", "--set", "n_elements=10000000"
    )
    assert rc == 2 and out == "" and "max_elements" in _one_error_line(err)


def test_messages_show_plain_numbers() -> None:
    from ancf_core.cli.dispatch import _one_line

    msg = _one_line(ValueError("dt=np.float64(0.0) at step np.int64(3)\nsecond line"))
    assert msg == "dt=0.0 at step 3"


def _main_running(monkeypatch: pytest.MonkeyPatch, func) -> int:
    """Run ``main`` with a parser whose command is ``func`` (raising a chosen error)."""
    import argparse

    import ancf_core.cli.dispatch as cli

    def build_parser(argv):
        p = argparse.ArgumentParser()
        p.add_argument("-v", dest="verbose", action="store_true")
        p.set_defaults(func=func)
        return p

    monkeypatch.setattr(cli, "build_parser", build_parser)
    return cli.main([])


def test_an_interrupt_inside_a_c_extension_is_an_interrupt(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """CasADi turned a Ctrl-C into SystemError ('... returned a result with an
    exception set'), whose context is the KeyboardInterrupt: exit 130, one line."""

    def command(args):
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise SystemError(
                "<function DM.__array__> returned a result with an exception set"
            ) from None

    # ``from None`` hides the cause from the traceback but keeps __context__
    assert _main_running(monkeypatch, command) == 130
    assert capsys.readouterr().err == "ancf: interrupted\n"


def test_os_errors_name_the_file_in_one_line(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    def command(args):
        raise OSError(28, "No space left on device", "/data/run.nc")

    assert _main_running(monkeypatch, command) == 2
    assert (
        capsys.readouterr().err
        == "ancf: error: /data/run.nc: No space left on device\n"
    )


def test_sigint_during_helicoseir_keeps_the_branches_so_far(tmp_path: Path) -> None:
    """Ctrl-C in the study: flagged, raised between points; exit 130, points kept
    beside the earlier -o file, which stays as it was."""
    out = tmp_path / "branches.nc"
    out.write_bytes(b"an earlier result")
    log = tmp_path / "stderr.txt"
    with open(log, "w") as err_file:
        proc = subprocess.Popen(
            [
                PY,
                "-m",
                "ancf_core.cli",
                "helicoseir",
                "--set",
                "n_elements=8",
                "-o",
                str(out),
            ],
            stdout=subprocess.DEVNULL,
            stderr=err_file,
            text=True,
        )
        deadline = time.monotonic() + 60
        # tqdm's counter on stderr: wait until the first nontrivial branch runs
        while "branch 1" not in log.read_text():
            assert proc.poll() is None and time.monotonic() < deadline, log.read_text()
            time.sleep(0.05)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=60) == 130, log.read_text()
    assert "Traceback" not in log.read_text()
    assert out.read_bytes() == b"an earlier result"
    with xr.open_dataset(tmp_path / "branches.partial.nc") as ds:
        status = [str(s) for s in ds["status"].values]
        omega_1 = float(np.atleast_1d(ds.attrs["bifurcation_omega"])[0])
        kolodner_1 = float(np.atleast_1d(ds.attrs["kolodner_omega"])[0])
    assert status[0] == "completed" and status[1] == "interrupted"
    assert set(status[2:]) <= {"not_run", "interrupted"}
    # the points computed before the interrupt are right: Kolodner's first branch
    # point (j0_1 / 2) sqrt(g / L) of the inextensible string, the chain's bending
    # stiffness EI = 1e-4 mu g L^3 shifts it by about 5e-5 (measured 3.76626/3.76607)
    assert omega_1 == pytest.approx(kolodner_1, rel=1e-3)


def test_sigint_stops_an_in_process_sweep(tmp_path: Path) -> None:
    """In process the points' runs are in the main thread: Ctrl-C used to stop only
    the current point (the driver swallowed it) and the sweep went on."""
    store = tmp_path / "store"
    argv = [PY, "-m", "ancf_core.cli", "sweep", "simulate", "pendulum",
            "--grid", "n_elements=1:6:6", "--set", "t_end=0.1",
            "--set", "integrator=generalized_alpha", "--scheduler", "in-process",
            "-o", str(store), "--quiet"]  # fmt: skip
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip
    deadline = time.monotonic() + 120
    while len(list((store / "tasks").glob("task_*"))) < 2:
        assert proc.poll() is None and time.monotonic() < deadline
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    n_stored = len(list((store / "tasks").glob("task_*")))
    assert 2 <= n_stored < 6
    # no point was stored cut short: the rerun computes the rest, all complete
    rerun = subprocess.run([*argv, "--json"], capture_output=True, text=True,
                           timeout=120)  # fmt: skip
    assert rerun.returncode == 0, rerun.stderr
    summary = json.loads(rerun.stdout)
    assert summary["completed"] == 6 and summary["computed"] == 6 - n_stored
