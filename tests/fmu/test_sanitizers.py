"""The wrapper under AddressSanitizer and UBSan: no memory error on good and bad calls.

tests/fmu/sanitizer_driver.c (FMI 2.0) and sanitizer_driver3.c (FMI 3.0) exercise two
instances, a refused GUID / instantiationToken, gets and sets with unknown value
references, initialization, 50 steps, state serialization into the second instance
(also with short buffers and sizes), bad communication points, directional derivatives,
unsupported calls, reset and free.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from fmu.codegen import generate_sources
from fmu.step_model import StepModel

DRIVERS = {
    2: Path(__file__).with_name("sanitizer_driver.c"),
    3: Path(__file__).with_name("sanitizer_driver3.c"),
}


@pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc")
@pytest.mark.parametrize("fmi_version", [2, 3])
def test_wrapper_is_clean_under_asan_and_ubsan(
    oscillator_model: StepModel, tmp_path: Path, fmi_version: int
) -> None:
    driver = DRIVERS[fmi_version]
    sources = generate_sources(oscillator_model, tmp_path, fmi_version=fmi_version)
    shutil.copy(driver, tmp_path / driver.name)
    flags = [
        "-std=c99",
        "-g",
        "-O1",
        "-fsanitize=address,undefined",
        "-fno-sanitize-recover=all",
    ]
    build = subprocess.run(
        ["gcc", *flags, "-I.", driver.name, *sources.c_files, "-o", "driver", "-lm"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
    )
    assert build.returncode == 0, build.stderr[-2000:]
    run = subprocess.run(
        ["./driver"], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert run.returncode == 0 and "bad=0" in run.stdout, (
        run.stdout,
        run.stderr[-2000:],
    )
    assert "runtime error" not in run.stderr and "AddressSanitizer" not in run.stderr
