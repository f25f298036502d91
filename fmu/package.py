"""Compile, lay out and zip an FMI 2.0 or 3.0 co-simulation FMU from a `StepModel`.

This module owns the build of the linux64 binary (gcc, hidden symbols except the fmi2* /
fmi3* functions, libm linked) and the deterministic zip: sorted entries, fixed
timestamps and permissions, so that identical input gives an identical ``.fmu``. It does
not generate C (`fmu.codegen`) or validate (`fmu.check`).

FMU layout (FMI 2.0 | FMI 3.0)::

    modelDescription.xml
    binaries/linux64/<model>.so | binaries/x86_64-linux/<model>.so
    sources/fmi2_api.c | sources/fmi3_api.c, sources/fmu_core.c,
    sources/<model>_casadi.c,
    sources/fmu_core.h, sources/model_config.h, the FMI headers of the version,
    FMI 3.0 only: sources/buildDescription.xml
"""

from __future__ import annotations

import logging
import os
import subprocess
import tempfile
import zipfile
from pathlib import Path

from ancf_core.atomic import atomic_path
from ancf_core.compile import build_notice
from fmu.codegen import GeneratedSources, generate_sources
from fmu.model_description import check_fmi_version
from fmu.step_model import StepModel

# Platform directories under binaries/ (FMI 2.0: "linux64"; FMI 3.0: platform tuple).
_PLATFORM_DIR = {2: "linux64", 3: "x86_64-linux"}


def binary_path(model_identifier: str, fmi_version: int) -> str:
    """Return the archive path of the linux binary of an FMU.

    Examples
    --------
    >>> binary_path("osc", 2), binary_path("osc", 3)
    ('binaries/linux64/osc.so', 'binaries/x86_64-linux/osc.so')
    """
    platform = _PLATFORM_DIR[check_fmi_version(fmi_version)]
    return f"binaries/{platform}/{model_identifier}.so"


__all__ = ["build_fmu", "compile_binary", "binary_path", "COMPILE_FLAGS"]

logger = logging.getLogger(__name__)

# -fvisibility=hidden: only the fmi2* / fmi3* functions (FMI2_Export / FMI3_Export in
# the FMI headers) are exported.
# -DCASADI_SYMBOL_EXPORT=: CasADi's entry points stay hidden as well.
# -ffp-contract=off: no fused multiply-add, so results do not depend on -march.
COMPILE_FLAGS = (
    "-O2",
    "-shared",
    "-fPIC",
    "-fvisibility=hidden",
    "-std=c99",
    "-ffp-contract=off",
    "-DCASADI_SYMBOL_EXPORT=",
)
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def compile_binary(
    sources: GeneratedSources, output: Path, *, compiler: str = "gcc"
) -> Path:
    """Compile the generated sources into a shared library.

    Parameters
    ----------
    sources : GeneratedSources
    output : Path
        Path of the shared library to write.
    compiler : str
        C compiler.

    Returns
    -------
    Path
        ``output``.

    Raises
    ------
    RuntimeError
        If compilation fails (first error line in the message).
    """
    cmd = [compiler, *COMPILE_FLAGS, "-I.", *sources.c_files, "-o", str(output), "-lm"]
    # Relative file names, run inside the sources directory: no build path in the
    # binary.
    n_bytes = sum((Path(sources.directory) / f).stat().st_size for f in sources.c_files)
    with build_notice(f"the FMU binary {output.name}", n_bytes, key="fmu_binary"):
        proc = subprocess.run(cmd, cwd=sources.directory, capture_output=True, text=True)
    if proc.returncode != 0:
        first = next(
            (ln for ln in proc.stderr.splitlines() if "error" in ln),
            proc.stderr.strip(),
        )
        raise RuntimeError(f"compiling the FMU binary failed: {first}")
    return output


def _write_zip(path: Path, files: list[tuple[str, bytes, int]]) -> None:
    with zipfile.ZipFile(path, "w") as zf:
        for name, data, mode in sorted(files):
            info = zipfile.ZipInfo(name, date_time=_ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # unix, so that external_attr is read as permissions
            info.external_attr = (0o100000 | mode) << 16
            zf.writestr(info, data, compress_type=zipfile.ZIP_DEFLATED, compresslevel=9)


def build_fmu(
    step_model: StepModel,
    path: str | os.PathLike[str],
    *,
    compiler: str = "gcc",
    fmi_version: int = 2,
) -> Path:
    """Build the FMI 2.0 or 3.0 co-simulation FMU of a step model.

    Parameters
    ----------
    step_model : StepModel
        The scene's step functions and metadata.
    path : path
        The ``.fmu`` file to write (parent directories are created).
    compiler : str
        C compiler (gcc-compatible flags).
    fmi_version : {2, 3}
        FMI version; both carry the same variables and the same C core.

    Returns
    -------
    Path
        The written ``.fmu``.

    Raises
    ------
    ValueError
        If step_model is not a StepModel, path does not end in ``.fmu`` or
        fmi_version is not 2 or 3.
    fmu.codegen.CodegenError
        If the generated C does not compile.
    RuntimeError
        If linking the binary fails.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from fmu.scenes import oscillator_step_model
    >>> with tempfile.TemporaryDirectory() as d:
    ...     build_fmu(oscillator_step_model(), pathlib.Path(d) / "osc.fmu").name
    'osc.fmu'
    """
    if not isinstance(step_model, StepModel):
        raise ValueError(
            f"step_model must be a StepModel, got {type(step_model).__name__}"
        )
    fmi_version = check_fmi_version(fmi_version)
    target = Path(path)
    if target.suffix != ".fmu":
        raise ValueError(f"FMU path {str(path)!r} must end in .fmu")
    target.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="ancf_fmu_") as tmp:
        src_dir = Path(tmp) / "sources"
        sources = generate_sources(
            step_model, src_dir, compiler=compiler, fmi_version=fmi_version
        )
        library = Path(tmp) / f"{step_model.name}.so"
        compile_binary(sources, library, compiler=compiler)
        files: list[tuple[str, bytes, int]] = [
            ("modelDescription.xml", sources.model_description.encode("utf-8"), 0o644),
            (
                binary_path(step_model.name, fmi_version),
                library.read_bytes(),
                0o755,
            ),
        ]
        files += [
            (f"sources/{f}", (src_dir / f).read_bytes(), 0o644)
            for f in sources.all_files
        ]
        with atomic_path(target) as partial:  # no half-written FMU, ever
            _write_zip(partial, files)
    logger.info("wrote %s", target)
    return target
