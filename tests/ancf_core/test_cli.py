"""The ``ancf`` CLI contract: scenes, static, modes, JSON output, one-line errors."""

import json
import subprocess
import sys

import numpy as np
import pytest
from reference_solutions import BETA_L_CLAMPED_FREE

from ancf_core.cli import main


def run(*args):
    proc = subprocess.run([sys.executable, "-m", "ancf_core.cli", *args],
                          capture_output=True, text=True, timeout=300)
    return proc.returncode, proc.stdout, proc.stderr


def test_scenes_lists_parameters_with_units(capsys):
    assert main(["scenes", "--json"]) == 0
    table = json.loads(capsys.readouterr().out)
    p = table["cantilever"]["parameters"]
    assert p["length"] == {"default": 1.0, "unit": "m", "description": "beam length"}
    assert p["EI"]["unit"] == "N m2" and p["n_elements"]["default"] == 8


def test_static_json_and_netcdf(tmp_path, capsys):
    out = tmp_path / "s.nc"
    assert main(["static", "cantilever", "--set", "tip_force=1e-4", "-o", str(out),
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    # P L^3 / (3 EI) with default L = EI = 1
    np.testing.assert_allclose(res["tip_w"], 1e-4 / 3, rtol=1e-7)
    assert {"tip_u", "tip_angle", "newton_iterations", "load_steps"} <= set(res)
    assert out.exists()


def test_modes_json(capsys):
    assert main(["modes", "cantilever", "--set", "n_elements=32", "--count", "2",
                 "--json"]) == 0
    freq = json.loads(capsys.readouterr().out)["frequency"]
    np.testing.assert_allclose(freq, BETA_L_CLAMPED_FREE[:2] ** 2 / (2 * np.pi), rtol=2e-5)


@pytest.mark.parametrize("args, needle", [
    (["static", "cantilever", "--set", "length=-1"], "length"),
    (["static", "cantilever", "--set", "n_elements=0"], "n_elements"),
    (["static", "cantilever", "--set", "n_elements=1.5"], "n_elements"),
    (["static", "cantilever", "--set", "EI=nan"], "EI"),
    (["static", "nosuchscene"], "nosuchscene"),
    (["static", "cantilever", "--set", "bogus=1"], "bogus"),
    (["static", "cantilever", "--set", "novalue"], "novalue"),
    (["modes", "cantilever", "--count", "-2"], "count"),
    (["static", "cantilever", "-o", "out.txt"], "out.txt"),
])
def test_bad_input_one_line_error(args, needle, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(*args)
    assert code != 0
    assert needle in err
    assert "Traceback" not in err
    lines = [ln for ln in err.strip().splitlines() if ln.startswith("ancf")]
    assert lines, err
