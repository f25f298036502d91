"""``fmu build`` / ``fmu check`` through argparse, as the ``ancf`` parser calls them."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import fmpy.validation
import pytest

from fmu.cli import add_fmu_parser, main


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="ancf")
    add_fmu_parser(parser.add_subparsers(dest="command"))
    args = parser.parse_args(argv)
    return int(args.func(args))


def test_build_and_check_round_trip(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "osc.fmu"
    assert (
        _run(
            [
                "fmu",
                "build",
                "oscillator",
                "--set",
                "newton_iterations=8",
                "-o",
                str(out),
            ]
        )
        == 0
    )
    assert fmpy.validation.validate_fmu(str(out)) == []
    capsys.readouterr()
    code = _run(
        [
            "fmu",
            "check",
            str(out),
            "--json",
            "--scene",
            "oscillator",
            "--set",
            "newton_iterations=8",
            "--stop-time",
            "0.5",
        ]
    )
    report = json.loads(capsys.readouterr().out)
    assert code == 0
    assert report["problems"] == [] and report["verdict"] == "ok"
    assert (
        report["max_relative_difference"] <= 1e-8
    )  # generated C vs CasADi VM: round-off


def test_check_without_reference_prints_a_verdict(
    oscillator_fmu: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["check", str(oscillator_fmu), "--stop-time", "0.2"]) == 0
    assert "ok (FMI 2.0, 0 problems, no reference)" in capsys.readouterr().out


def test_build_fmi3_and_check_reports_the_version(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "osc3.fmu"
    assert (
        _run(["fmu", "build", "oscillator", "--fmi-version", "3", "-o", str(out)]) == 0
    )
    assert fmpy.read_model_description(str(out)).fmiVersion == "3.0"
    capsys.readouterr()
    code = _run(
        [
            "fmu",
            "check",
            str(out),
            "--json",
            "--scene",
            "oscillator",
            "--stop-time",
            "0.2",
        ]
    )
    report = json.loads(capsys.readouterr().out)
    assert code == 0 and report["fmi_version"] == "3.0" and report["problems"] == []
    assert (
        _run(["fmu", "check", str(out), "--fmi-version", "3", "--stop-time", "0.1"])
        == 0
    )
    assert "ok (FMI 3.0," in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["fmu", "build", "nope"], "unknown scene 'nope'"),
        (["fmu", "build", "oscillator", "--set", "stiffness"], "expected NAME=VALUE"),
        (
            ["fmu", "build", "oscillator", "--set", "newton_iterations=many"],
            "'many' is not a number",
        ),
        (["fmu", "check", "missing.fmu"], "does not exist"),
        (["fmu", "check", "missing.fmu", "--set", "a=1"], "--set needs --scene"),
        (["fmu"], "fmu needs a subcommand"),
        (
            ["fmu", "build", "oscillator", "--fmi-version", "4"],
            "--fmi-version '4' is not supported (choose 2 or 3)",
        ),
        (
            ["fmu", "build", "oscillator", "--fmi-version", "2.1"],
            "--fmi-version '2.1' is not supported",
        ),
    ],
)
def test_errors_are_one_line_on_stderr_with_exit_code_2(
    argv: list[str],
    fragment: str,
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.chdir(tmp_path)
    assert _run(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and fragment in err


def test_check_refuses_an_fmu_of_another_version_in_one_line(
    oscillator_fmu: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _run(["fmu", "check", str(oscillator_fmu), "--fmi-version", "3"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "is an FMI 2.0 FMU, not 3.0" in err
