"""``ancf fmu check`` / ``build`` refuse bad arguments before any simulation (issue 13).

Reported: ``--param nosuch=1``, ``--param tip_y=1`` (an output), ``--step 0`` and
``--stop-time -1`` all reported ``ok``; ``--step -0.01`` named the wrong option;
``--stop-time inf`` and a garbage file gave tracebacks; ``build -o DIR.fmu`` wrote into
the directory; a duplicate ``--set`` was silently resolved.  Each case must now exit 2
with one line naming the bad value.  The oscillator FMU's variables (conftest) are the
reference: ``stiffness`` is a parameter, ``position`` an output.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ancf_core.cli import main


def _run(argv: list[str]) -> int:
    """Return the exit code of ``ancf ARGV`` (argparse usage errors: SystemExit)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def _error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if "error:" in ln]
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize(
    ("extra", "fragment"),
    [
        (["--param", "nosuch=1"], "has no variable 'nosuch'"),
        (["--param", "position=1"], "'position' is an output"),
        (["--param", "stiffness=1", "--param", "stiffness=2"], "given twice"),
        (["--step", "0"], "argument --step: expected a positive number, got '0'"),
        (["--step", "-0.01"], "argument --step: expected a positive number"),
        (["--stop-time", "-1"], "argument --stop-time: expected a positive number"),
        (["--stop-time", "inf"], "argument --stop-time: expected a positive number"),
        (["--stop-time", "0.1", "--step", "0.5"], "longer than --stop-time"),
        (["--stop-time", "1e6", "--step", "1e-6"], "max_steps"),
    ],
)
def test_check_refuses_bad_arguments(
    oscillator_fmu: Path,
    extra: list[str],
    fragment: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert _run(["fmu", "check", str(oscillator_fmu), *extra]) == 2
    assert fragment in _error_line(capsys)


def test_check_of_a_valid_parameter_still_runs(
    oscillator_fmu: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        main(
            [
                "fmu",
                "check",
                str(oscillator_fmu),
                "--param",
                "stiffness=2000",
                "--stop-time",
                "0.05",
            ]
        )
        == 0
    )
    assert ": ok (" in capsys.readouterr().out


def test_check_refuses_files_that_are_no_fmu(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    garbage = tmp_path / "garbage.fmu"
    garbage.write_bytes(bytes(range(256)) * 4)
    assert main(["fmu", "check", str(garbage)]) == 2
    assert "not an FMU (not a zip archive)" in _error_line(capsys)
    folder = tmp_path / "folder.fmu"
    folder.mkdir()
    assert main(["fmu", "check", str(folder)]) == 2
    assert "is a directory" in _error_line(capsys)


def test_build_checks_its_output_before_building(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    folder = tmp_path / "DIR.fmu"
    folder.mkdir()
    assert main(["fmu", "build", "oscillator", "-o", str(folder)]) == 2
    assert "is a directory" in _error_line(capsys)
    assert list(folder.iterdir()) == []  # nothing written inside it
    assert main(["fmu", "build", "oscillator", "-o", str(tmp_path / "x.zip")]) == 2
    assert "ending in .fmu" in _error_line(capsys)
    assert (
        main(
            [
                "fmu",
                "build",
                "oscillator",
                "--set",
                "stiffness=1",
                "--set",
                "stiffness=2",
                "-o",
                str(tmp_path / "o.fmu"),
            ]
        )
        == 2
    )
    assert "given twice" in _error_line(capsys)


def test_a_failed_fmu_write_keeps_the_previous_file(
    oscillator_model, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The zip is written to a temporary file and renamed: a crash mid-write (here a
    raised error after half the bytes) leaves the earlier FMU and no stray file."""
    import fmu.package as package

    target = tmp_path / "osc.fmu"
    target.write_bytes(b"previous build")

    def half_then_fail(path, files):
        Path(path).write_bytes(b"PK half a zip")
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(package, "_write_zip", half_then_fail)
    with pytest.raises(OSError, match="No space left"):
        package.build_fmu(oscillator_model, target)
    assert target.read_bytes() == b"previous build"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["osc.fmu"]
