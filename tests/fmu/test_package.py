"""Packaging: deterministic bytes, layout, hidden symbols, loud #error failures."""

from __future__ import annotations

import re
import shutil
import subprocess
import zipfile
from pathlib import Path

import casadi as ca
import fmpy
import numpy as np
import pytest

from fmu.codegen import CodegenError, generate_sources
from fmu.package import build_fmu
from fmu.step_model import Quantity, StepModel

# Every function of fmi2FunctionTypes.h that a co-simulation FMU exports ("common" and
# "co-simulation" sections of the FMI 2.0 standard, 2.1.7 and 4.2).
FMI2_CS_FUNCTIONS = {
    "fmi2GetTypesPlatform",
    "fmi2GetVersion",
    "fmi2SetDebugLogging",
    "fmi2Instantiate",
    "fmi2FreeInstance",
    "fmi2SetupExperiment",
    "fmi2EnterInitializationMode",
    "fmi2ExitInitializationMode",
    "fmi2Terminate",
    "fmi2Reset",
    "fmi2GetReal",
    "fmi2GetInteger",
    "fmi2GetBoolean",
    "fmi2GetString",
    "fmi2SetReal",
    "fmi2SetInteger",
    "fmi2SetBoolean",
    "fmi2SetString",
    "fmi2GetFMUstate",
    "fmi2SetFMUstate",
    "fmi2FreeFMUstate",
    "fmi2SerializedFMUstateSize",
    "fmi2SerializeFMUstate",
    "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    "fmi2SetRealInputDerivatives",
    "fmi2GetRealOutputDerivatives",
    "fmi2DoStep",
    "fmi2CancelStep",
    "fmi2GetStatus",
    "fmi2GetRealStatus",
    "fmi2GetIntegerStatus",
    "fmi2GetBooleanStatus",
    "fmi2GetStringStatus",
}


def test_identical_input_gives_identical_bytes(
    oscillator_model: StepModel, oscillator_fmu: Path, tmp_path: Path
) -> None:
    again = build_fmu(oscillator_model, tmp_path / "elsewhere" / "oscillator.fmu")
    assert again.read_bytes() == oscillator_fmu.read_bytes()


def test_zip_is_sorted_with_fixed_dates_and_permissions(oscillator_fmu: Path) -> None:
    with zipfile.ZipFile(oscillator_fmu) as zf:
        infos = zf.infolist()
    names = [i.filename for i in infos]
    assert names == sorted(names)
    assert "modelDescription.xml" in names and "binaries/linux64/oscillator.so" in names
    for info in infos:
        assert info.date_time == (1980, 1, 1, 0, 0, 0)
        mode = (info.external_attr >> 16) & 0o777
        assert mode == (0o755 if info.filename.endswith(".so") else 0o644)


def test_only_fmi2_functions_are_exported(oscillator_fmu: Path, tmp_path: Path) -> None:
    with zipfile.ZipFile(oscillator_fmu) as zf:
        so = tmp_path / "oscillator.so"
        so.write_bytes(zf.read("binaries/linux64/oscillator.so"))
    out = subprocess.run(
        ["nm", "-D", "--defined-only", str(so)],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    exported = {
        ln.split()[-1] for ln in out.splitlines() if re.search(r" [TDBRW] ", ln)
    }
    assert exported == FMI2_CS_FUNCTIONS


def test_casadi_error_lines_fail_loudly(tmp_path: Path) -> None:
    # csparse has no code generation: CasADi writes "#error" into the C file instead of
    # raising.
    x, u, p, t, h = (ca.MX.sym(n) for n in ("x", "u", "p", "t", "h"))
    A = ca.vertcat(ca.horzcat(1 + p, 0.1), ca.horzcat(0.1, 2.0))
    z = ca.solve(A, ca.vertcat(x, u), "csparse")[0]
    sm = StepModel(
        name="broken",
        init_fn=ca.Function("init", [u, p, t], [u]),
        step_fn=ca.Function("step", [x, u, p, t, h], [z, z, 0 * h]),
        output_fn=ca.Function("output", [x, u, p, t], [x]),
        inputs=(Quantity("u"),),
        parameters=(Quantity("p"),),
        outputs=(Quantity("y"),),
        max_step=0.1,
        newton_tolerance=1e-9,
    )
    with pytest.raises(CodegenError, match="#error"):
        generate_sources(sm, tmp_path)


def test_build_rejects_bad_arguments(
    oscillator_model: StepModel, tmp_path: Path
) -> None:
    with pytest.raises(ValueError, match="must end in .fmu"):
        build_fmu(oscillator_model, tmp_path / "x.zip")
    with pytest.raises(ValueError, match="step_model must be a StepModel"):
        build_fmu("oscillator", tmp_path / "x.fmu")  # type: ignore[arg-type]


@pytest.mark.parametrize("fmi_version", [2, 3])
def test_fmpy_compile_rebuilds_from_sources(
    oscillator_fmu: Path, oscillator_fmu3: Path, tmp_path: Path, fmi_version: int
) -> None:
    # The source FMU promise: an importer rebuilds the binary from the FMU's own
    # sources/ alone (FMI 2.0 <SourceFiles>, FMI 3.0 sources/buildDescription.xml),
    # here with fmpy's CMake build.
    from fmpy.build import build_platform_binary

    from fmu.check import simulate_fmu_driven
    from fmu.package import binary_path

    fmu = oscillator_fmu if fmi_version == 2 else oscillator_fmu3
    unzipped = Path(fmpy.extract(str(fmu), unzipdir=str(tmp_path / "unzipped")))
    shutil.rmtree(unzipped / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(unzipped, build_dir=tmp_path / "build")
    assert (unzipped / binary_path("oscillator", fmi_version)).is_file()
    times = np.arange(101) * 0.01
    force = (0.5 * np.sin(2 * np.pi * 1.3 * times) + 0.2)[:, None]
    a, md = simulate_fmu_driven(fmu, times, force)
    b, _ = simulate_fmu_driven(unzipped, times, force)
    # Same C, other optimization flags than ours (CMake Release: -O3): round-off.
    for v in md.modelVariables:
        if v.causality == "output":
            np.testing.assert_allclose(b[v.name], a[v.name], rtol=1e-12, atol=1e-15)


def test_platform_and_version_strings(oscillator_fmu: Path, tmp_path: Path) -> None:
    import ctypes

    with zipfile.ZipFile(oscillator_fmu) as zf:
        so = tmp_path / "oscillator.so"
        so.write_bytes(zf.read("binaries/linux64/oscillator.so"))
    lib = ctypes.CDLL(
        str(so)
    )  # also proves every undefined symbol resolves (libm linked)
    lib.fmi2GetTypesPlatform.restype = ctypes.c_char_p
    lib.fmi2GetVersion.restype = ctypes.c_char_p
    assert lib.fmi2GetTypesPlatform() == b"default" and lib.fmi2GetVersion() == b"2.0"
