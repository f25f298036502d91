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
    assert "ok (0 problems, no reference)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["fmu", "build", "pendulum"], "scene 'pendulum' has no FMU yet"),
        (["fmu", "build", "oscillator", "--set", "stiffness"], "expected NAME=VALUE"),
        (
            ["fmu", "build", "oscillator", "--set", "newton_iterations=many"],
            "'many' is not a number",
        ),
        (["fmu", "check", "missing.fmu"], "does not exist"),
        (["fmu", "check", "missing.fmu", "--set", "a=1"], "--set needs --scene"),
        (["fmu"], "fmu needs a subcommand"),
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
