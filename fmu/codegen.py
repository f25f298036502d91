"""C sources of an FMU: CasADi-generated step functions plus the FMI 2.0 / 3.0 wrapper.

This module owns turning a `StepModel` into the C files under an FMU's ``sources/``: one
CasADi `CodeGenerator` file with ``<model>_init``, ``<model>_step``, ``<model>_output``,
``<model>_output_fwd`` (forward-mode derivative of the outputs, for the directional
derivatives) and ``<model>_reinit``; the configuration header written from the variable
table of `fmu.model_description`; the wrapper: the version-independent core
(``fmu/templates/fmu_core.c``, ``fmu_core.h``: instance, doStep, FMU state) plus one
thin API file (``fmi2_api.c`` or ``fmi3_api.c``); the FMI headers of that version
shipped with fmpy; for FMI 3.0 ``buildDescription.xml``. It checks the generated code by
compiling it right away, because CasADi writes unsupported parts as ``#error`` lines
instead of raising. It does not link or package (see `fmu.package`).

A future time-step engine plugs in at the step function: the core calls ``MODEL_STEP``
(the model's ``<model>_step``) in one place (``eval_step`` in fmu_core.c), and extra C
files are listed in `GeneratedSources.c_files`.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path
from string import Template

import casadi as ca

from fmu.model_description import (
    LOG_CATEGORIES,
    ScalarVariable,
    build_description_xml,
    check_fmi_version,
    guid_from_content,
    model_description_xml,
    variable_table,
)
from fmu.step_model import StepModel

__all__ = [
    "CodegenError",
    "GeneratedSources",
    "generate_sources",
    "fmi_header_directory",
    "API_FILES",
    "CORE_FILES",
    "CONFIG_FILE",
    "BUILD_DESCRIPTION_FILE",
]

logger = logging.getLogger(__name__)

TEMPLATE_DIR = Path(__file__).resolve().parent / "templates"
# The core: the same two files in every FMU, whatever the FMI version.
CORE_C = "fmu_core.c"
CORE_FILES = (CORE_C, "fmu_core.h")
API_FILES = {2: "fmi2_api.c", 3: "fmi3_api.c"}
CONFIG_FILE = "model_config.h"
BUILD_DESCRIPTION_FILE = "buildDescription.xml"
FMI_HEADERS = {
    2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
    3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
}
ROLES = ("init", "step", "output", "output_fwd", "reinit")


class CodegenError(RuntimeError):
    """The generated C code does not compile (e.g. CasADi wrote an ``#error`` line)."""


@dataclass(frozen=True)
class GeneratedSources:
    """The C sources of one FMU, written into ``directory``.

    Attributes
    ----------
    directory : Path
        Where the files are.
    c_files : tuple of str
        Files to compile, relative to directory (FMI 2.0 <SourceFiles>, FMI 3.0
        buildDescription.xml).
    all_files : tuple of str
        Every file written (C files, headers, FMI 3.0's buildDescription.xml).
    guid : str
        GUID (FMI 3.0: instantiationToken) derived from the content of everything
        generated.
    model_description : str
        The modelDescription.xml text with that GUID.
    fmi_version : int
        2 or 3.
    """

    directory: Path
    c_files: tuple[str, ...]
    all_files: tuple[str, ...]
    guid: str
    model_description: str
    fmi_version: int = 2


def fmi_header_directory(fmi_version: int = 2) -> Path:
    """Return the directory of the FMI headers shipped with fmpy.

    Parameters
    ----------
    fmi_version : {2, 3}

    Raises
    ------
    FileNotFoundError
        If fmpy's c-code directory lacks a header.
    """
    import fmpy

    version = check_fmi_version(fmi_version)
    directory = Path(fmpy.__file__).resolve().parent / "c-code"
    for h in FMI_HEADERS[version]:
        if not (directory / h).is_file():
            raise FileNotFoundError(
                f"FMI {version}.0 header {h} not found in {directory}"
            )
    return directory


def _renamed(fn: ca.Function, name: str) -> ca.Function:
    # The generated C symbol is the Function's name: prefix it with the model identifier
    # so that several FMUs in one process (and fmpy compile, which hides no symbols)
    # never clash.
    ins = fn.sx_in() if fn.is_a("SXFunction") else fn.mx_in()
    return ca.Function(name, ins, fn.call(ins), fn.name_in(), fn.name_out())


def output_forward_function(step_model: StepModel) -> ca.Function:
    """Return the forward-mode derivative of the output function.

    ``output_fwd: [x (nx), u (nu), p (np), t (1), dx (nx), du (nu)] -> [dy (ny)]`` with
    dy = d(output)/dx dx + d(output)/du du, from CasADi's forward mode (`jtimes`), the
    FMU's directional derivatives of the outputs with respect to inputs (and states).

    Examples
    --------
    >>> from fmu.scenes import oscillator_step_model
    >>> fwd = output_forward_function(oscillator_step_model())
    >>> dq = [1.0, 0.0, 0.0, 0.0]  # seed on the position q: d(k q + k3 q^3)/dq = k
    >>> float(fwd([0.1, 0, 0, 0], [0.0], [1, 0, 2, 0, 0, 0, 1], 0, dq, [0.0])[3])
    2.0
    """
    fn = step_model.output_fn
    x, u, p, t = fn.mx_in()
    dx = ca.MX.sym("dx", step_model.nx)
    du = ca.MX.sym("du", step_model.nu)
    y = fn(x, u, p, t)
    dy = ca.jtimes(y, ca.vertcat(x, u), ca.vertcat(dx, du))
    return ca.Function(
        "output_fwd",
        [x, u, p, t, dx, du],
        [dy],
        ["x", "u", "p", "t", "dx", "du"],
        ["dy"],
    )


def _c_double(value: float | None, default: str) -> str:
    if value is None:
        return default
    if value == float("inf"):
        return "HUGE_VAL"
    if value == float("-inf"):
        return "-HUGE_VAL"
    return repr(float(value))


def _c_string(s: str) -> str:
    if any(ch in s for ch in '"\\\n') or not s.isascii():
        raise ValueError(f"name {s!r} cannot be written as a plain C string")
    return f'"{s}"'


def _functions(step_model: StepModel) -> dict[str, ca.Function]:
    fns = dict(step_model.functions())
    fns["output_fwd"] = output_forward_function(step_model)
    return {role: fns[role] for role in ROLES if role in fns}


def _config_header(
    step_model: StepModel, guid: str, casadi_file: str, fmi_version: int
) -> str:
    """Return model_config.h: the variable table and step functions for the wrapper."""
    table = variable_table(step_model, fmi_version)
    values = {
        "model": step_model.name,
        "guid": guid,
        "fmi_version": fmi_version,
        "nx": step_model.nx,
        "nu": step_model.nu,
        "np": step_model.np,
        "ny": step_model.ny,
        **_value_references(step_model, table),
        **_integer_arrays(table),
        **_real_arrays(table),
        "n_categories": len(LOG_CATEGORIES),
        "category_names": ", ".join(_c_string(n) for n, _ in LOG_CATEGORIES),
        "casadi_file": casadi_file,
        "has_reinit": 1 if step_model.reinit_fn is not None else 0,
        "prototypes": "\n".join(_prototypes(step_model)),
    }
    template = Template((TEMPLATE_DIR / "model_config.h.tmpl").read_text())
    return template.substitute(values)


def _value_references(
    step_model: StepModel, table: tuple[ScalarVariable, ...]
) -> dict[str, int]:
    """Return the first value reference of each role block (and of time, if any)."""

    def vr_of(role: str) -> int:
        rows = [v for v in table if v.role == role]
        # A role without rows (nu == 0) starts where the next one would: any index works
        # because the wrapper reads 0 values from it.
        return (
            rows[0].value_reference
            if rows
            else next(
                v.value_reference
                for v in table
                if v.role == "parameter" or v.role == "max_step"
            )
        )

    time_rows = [v for v in table if v.role == "time"]
    return {
        "vr_u": vr_of("input"),
        "vr_p": vr_of("parameter") if step_model.np else vr_of("max_step"),
        "vr_max_step": vr_of("max_step"),
        "vr_newton_tolerance": vr_of("newton_tolerance"),
        "vr_y": vr_of("output"),
        "vr_x0": next(v.value_reference for v in table if v.role == "state"),
        "has_time": 1 if time_rows else 0,
        "vr_time": time_rows[0].value_reference if time_rows else len(table),
    }


def _integer_arrays(table: tuple[ScalarVariable, ...]) -> dict[str, object]:
    """Return the Integer variables' count, positions and C arrays."""
    integers = [v for v in table if v.type == "Integer"]
    int_index = {v.role: i for i, v in enumerate(integers)}
    return {
        "n_int": len(integers),
        "vr_int0": integers[0].value_reference,
        "int_max_halvings": int_index["max_substep_halvings"],
        "int_max_substeps": int_index["max_substeps"],
        "int_start": ", ".join(f"{int(v.start)}LL" for v in integers),  # type: ignore[arg-type]
        "int_min": ", ".join(f"{int(v.min)}LL" for v in integers),  # type: ignore[arg-type]
        "int_max": ", ".join(f"{int(v.max)}LL" for v in integers),  # type: ignore[arg-type]
        "int_name": ", ".join(_c_string(v.name) for v in integers),
    }


def _real_arrays(table: tuple[ScalarVariable, ...]) -> dict[str, object]:
    """Return the Real variables' (less time) count and C arrays."""
    reals = [v for v in table if v.type == "Real" and v.role != "time"]
    kinds = {"input": "KIND_INPUT", "output": "KIND_OUTPUT"}

    def kind(v: ScalarVariable) -> str:
        if v.causality in kinds:
            return kinds[v.causality]
        return "KIND_TUNABLE" if v.variability == "tunable" else "KIND_FIXED"

    return {
        "n_real": len(reals),
        "real_start": ", ".join(_c_double(v.start, "0.0") for v in reals),  # type: ignore[arg-type]
        "real_min": ", ".join(_c_double(v.min, "-HUGE_VAL") for v in reals),  # type: ignore[arg-type]
        "real_max": ", ".join(_c_double(v.max, "HUGE_VAL") for v in reals),  # type: ignore[arg-type]
        "real_kind": ", ".join(kind(v) for v in reals),
        "real_name": ", ".join(_c_string(v.name) for v in reals),
    }


def _prototypes(step_model: StepModel) -> list[str]:
    """Return the C prototypes and MODEL_* macros of the generated step functions."""
    prefix = step_model.name
    protos = [
        "#ifndef casadi_real",
        "#define casadi_real double",
        "#endif",
        "#ifndef casadi_int",
        "#define casadi_int long long int",
        "#endif",
    ]
    for role in _functions(step_model):
        sym = f"{prefix}_{role}"
        protos.append(
            f"MODEL_HIDDEN int {sym}(const casadi_real** arg, casadi_real** res, "
            "casadi_int* iw, casadi_real* w, int mem);"
        )
        protos.append(
            f"MODEL_HIDDEN int {sym}_work(casadi_int* sz_arg, casadi_int* sz_res, "
            "casadi_int* sz_iw, casadi_int* sz_w);"
        )
        protos.append(f"#define MODEL_{role.upper()} {sym}")
        protos.append(f"#define MODEL_{role.upper()}_WORK {sym}_work")
    # an engine-backed model (fmu.engine_scenes) adds HAS_ENGINE and its prototypes
    protos += list(getattr(step_model, "config_lines", ()))
    return protos


def _compile_check(directory: Path, c_file: str, compiler: str) -> None:
    cmd = [compiler, "-fsyntax-only", "-std=c99", "-Wall", "-I.", c_file]
    proc = subprocess.run(cmd, cwd=directory, capture_output=True, text=True)
    if proc.returncode != 0:
        first = next(
            (ln for ln in proc.stderr.splitlines() if "error" in ln),
            proc.stderr.strip(),
        )
        raise CodegenError(f"generated C {c_file} does not compile: {first}")


# Prepended to the CasADi file: a unique prefix for CasADi's internal (non-static)
# helpers and hidden entry points, so that two FMUs in one process never clash, also in
# an importer's build from sources/ (fmpy's CMake build hides no symbols).
_CASADI_PREAMBLE = """/* ancfkit: prefix CasADi's internal symbols with {prefix}_cg_ */
#define CASADI_CODEGEN_PREFIX
#define CODEGEN_PREFIX {prefix}_cg_
#ifndef CASADI_SYMBOL_EXPORT
#if defined(__GNUC__) && !defined(_WIN32) && !defined(__CYGWIN__)
#define CASADI_SYMBOL_EXPORT __attribute__((visibility("hidden")))
#else
#define CASADI_SYMBOL_EXPORT
#endif
#endif
"""


def _write_casadi_source(
    step_model: StepModel, out: Path, compiler: str
) -> tuple[str, str]:
    """Write and syntax-check the CasADi C of the step functions.

    Returns the file name (under ``out``) and its text.
    """
    prefix = step_model.name
    casadi_file = f"{prefix}_casadi.c"
    # CasADi writes into the current directory (the name is a file name, not a path).
    cg = ca.CodeGenerator(
        casadi_file,
        {"with_header": False, "casadi_int": "long long int", "casadi_real": "double"},
    )
    for role, fn in _functions(step_model).items():
        cg.add(_renamed(fn, f"{prefix}_{role}"))
    code = cg.dump()
    error_lines = [
        ln.strip() for ln in code.splitlines() if ln.lstrip().startswith("#error")
    ]
    if error_lines:
        raise CodegenError(
            f"CasADi could not generate C for {prefix!r}: {error_lines[0]}"
        )
    code = _CASADI_PREAMBLE.format(prefix=prefix) + code
    (out / casadi_file).write_text(code)
    _compile_check(out, casadi_file, compiler)
    return casadi_file, code


def _write_wrapper(
    step_model: StepModel,
    out: Path,
    guid: str,
    casadi_file: str,
    templates: dict[str, str],
    headers: Path,
    c_files: tuple[str, ...],
    fmi_version: int,
) -> tuple[str, ...]:
    """Write the configuration header, the wrapper and the FMI headers.

    FMI 3.0 also gets its build description; returns the files written beyond the C
    files and headers (``(BUILD_DESCRIPTION_FILE,)`` or ``()``).
    """
    (out / CONFIG_FILE).write_text(
        _config_header(step_model, guid, casadi_file, fmi_version)
    )
    for name, text in templates.items():
        (out / name).write_text(text)
    for h in FMI_HEADERS[fmi_version]:
        (out / h).write_bytes((headers / h).read_bytes())
    if fmi_version == 3:
        (out / BUILD_DESCRIPTION_FILE).write_text(
            build_description_xml(step_model, c_files)
        )
        return (BUILD_DESCRIPTION_FILE,)
    return ()


def generate_sources(
    step_model: StepModel,
    directory: str | os.PathLike[str],
    *,
    compiler: str = "gcc",
    fmi_version: int = 2,
) -> GeneratedSources:
    """Write the C sources of the FMU of a step model and check that they compile.

    Parameters
    ----------
    step_model : StepModel
    directory : path
        Destination (created; existing files of the same names are overwritten).
    compiler : str
        C compiler used for the immediate syntax check.
    fmi_version : {2, 3}
        FMI version of the API file, headers and model description.

    Returns
    -------
    GeneratedSources

    Raises
    ------
    ValueError
        If step_model is not a StepModel or fmi_version is not 2 or 3.
    CodegenError
        If CasADi wrote an ``#error`` line or the generated code does not compile.
    FileNotFoundError
        If the compiler or fmpy's FMI headers are missing.
    """
    if not isinstance(step_model, StepModel):
        raise ValueError(
            f"step_model must be a StepModel, got {type(step_model).__name__}"
        )
    fmi_version = check_fmi_version(fmi_version)
    if shutil.which(compiler) is None:
        raise FileNotFoundError(f"C compiler {compiler!r} not found on PATH")
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    prefix = step_model.name
    casadi_file, code = _write_casadi_source(step_model, out, compiler)

    api_file = API_FILES[fmi_version]
    templates = {
        name: (TEMPLATE_DIR / name).read_text() for name in (*CORE_FILES, api_file)
    }
    headers = fmi_header_directory(fmi_version)
    header_names = FMI_HEADERS[fmi_version]
    header_text = b"".join((headers / h).read_bytes() for h in header_names)
    # extra C of the step model (fmu.engine_scenes: the compiled engine and its layout)
    extra_sources = tuple(getattr(step_model, "extra_sources", ()))
    for name, text in extra_sources:
        (out / name).write_text(text)
    c_files = (api_file, CORE_C, casadi_file, *(name for name, _ in extra_sources))
    # GUID: hash of everything that defines the binary's behaviour and the XML without
    # GUID.
    content = b"\0".join(
        [
            code.encode(),
            *(text.encode() for _, text in extra_sources),
            *(templates[name].encode() for name in sorted(templates)),
            _config_header(step_model, "{}", casadi_file, fmi_version).encode(),
            model_description_xml(step_model, "{}", c_files, fmi_version).encode(),
            header_text,
        ]
    )
    guid = guid_from_content(content)
    extra = _write_wrapper(
        step_model, out, guid, casadi_file, templates, headers, c_files, fmi_version
    )
    _compile_check(out, CORE_C, compiler)
    _compile_check(out, api_file, compiler)
    for name, _ in extra_sources:
        _compile_check(out, name, compiler)
    xml = model_description_xml(step_model, guid, c_files, fmi_version)
    logger.info(
        "generated %s FMI %d.0 sources in %s (guid %s, sha256 %s)",
        prefix,
        fmi_version,
        out,
        guid,
        hashlib.sha256(content).hexdigest()[:12],
    )
    return GeneratedSources(
        directory=out,
        c_files=c_files,
        all_files=(*c_files, CORE_FILES[1], CONFIG_FILE, *header_names, *extra),
        guid=guid,
        model_description=xml,
        fmi_version=fmi_version,
    )
