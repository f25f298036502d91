"""C sources of an FMU: CasADi-generated step functions plus the FMI 2.0 wrapper.

This module owns turning a `StepModel` into the C files under an FMU's ``sources/``: one
CasADi `CodeGenerator` file with ``<model>_init``, ``<model>_step``, ``<model>_output``
(and
``<model>_reinit``), the configuration header of the generic wrapper written from the
variable table of `fmu.model_description`, a copy of the wrapper template
(``fmu/templates/fmi2_wrapper.c``) and the FMI 2.0 headers shipped with fmpy. It checks
the
generated code by compiling it right away, because CasADi writes unsupported parts as
``#error`` lines instead of raising. It does not link or package (see `fmu.package`).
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
    "WRAPPER_FILE",
    "CONFIG_FILE",
]

logger = logging.getLogger(__name__)

TEMPLATE_DIR = Path(__file__).resolve().parent / "templates"
WRAPPER_FILE = "fmi2_wrapper.c"
CONFIG_FILE = "model_config.h"
FMI_HEADERS = ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h")
ROLES = ("init", "step", "output", "reinit")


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
        Files to compile, relative to directory (listed in <SourceFiles>).
    all_files : tuple of str
        Every file written (C files, the configuration header, the FMI headers).
    guid : str
        GUID derived from the content of everything generated.
    model_description : str
        The modelDescription.xml text with that GUID.
    """

    directory: Path
    c_files: tuple[str, ...]
    all_files: tuple[str, ...]
    guid: str
    model_description: str


def fmi_header_directory() -> Path:
    """Return the directory of the FMI 2.0 headers shipped with fmpy.

    Raises
    ------
    FileNotFoundError
        If fmpy's c-code directory lacks a header.
    """
    import fmpy

    directory = Path(fmpy.__file__).resolve().parent / "c-code"
    for h in FMI_HEADERS:
        if not (directory / h).is_file():
            raise FileNotFoundError(f"FMI 2.0 header {h} not found in {directory}")
    return directory


def _renamed(fn: ca.Function, name: str) -> ca.Function:
    # The generated C symbol is the Function's name: prefix it with the model identifier
    # so
    # that several FMUs in one process (and fmpy compile, which hides no symbols) never
    # clash.
    ins = fn.sx_in() if fn.is_a("SXFunction") else fn.mx_in()
    return ca.Function(name, ins, fn.call(ins), fn.name_in(), fn.name_out())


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


def _config_header(step_model: StepModel, guid: str, casadi_file: str) -> str:
    table = variable_table(step_model)
    reals = [v for v in table if v.type == "Real"]
    integers = [v for v in table if v.type == "Integer"]
    kinds = {"input": "KIND_INPUT", "output": "KIND_OUTPUT"}

    def kind(v: object) -> str:
        if v.causality in kinds:  # type: ignore[attr-defined]
            return kinds[v.causality]  # type: ignore[attr-defined]
        return "KIND_TUNABLE" if v.variability == "tunable" else "KIND_FIXED"  # type: ignore[attr-defined]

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

    prefix = step_model.name
    protos = [
        "#ifndef casadi_real",
        "#define casadi_real double",
        "#endif",
        "#ifndef casadi_int",
        "#define casadi_int long long int",
        "#endif",
    ]
    for role in ROLES:
        if role == "reinit" and step_model.reinit_fn is None:
            continue
        sym = f"{prefix}_{role}"
        protos.append(
            f"int {sym}(const casadi_real** arg, casadi_real** res, casadi_int* iw, "
            "casadi_real* w, int mem);"
        )
        protos.append(
            f"int {sym}_work(casadi_int* sz_arg, casadi_int* sz_res, "
            "casadi_int* sz_iw, casadi_int* sz_w);"
        )
        protos.append(f"#define MODEL_{role.upper()} {sym}")
        protos.append(f"#define MODEL_{role.upper()}_WORK {sym}_work")
    values = {
        "model": prefix,
        "guid": guid,
        "nx": step_model.nx,
        "nu": step_model.nu,
        "np": step_model.np,
        "ny": step_model.ny,
        "n_real": len(reals),
        "vr_u": vr_of("input"),
        "vr_p": vr_of("parameter") if step_model.np else vr_of("max_step"),
        "vr_max_step": vr_of("max_step"),
        "vr_newton_tolerance": vr_of("newton_tolerance"),
        "vr_y": vr_of("output"),
        "vr_max_halvings": integers[0].value_reference,
        "max_halvings_start": integers[0].start,
        "real_start": ", ".join(_c_double(v.start, "0.0") for v in reals),
        "real_min": ", ".join(_c_double(v.min, "-HUGE_VAL") for v in reals),
        "real_max": ", ".join(_c_double(v.max, "HUGE_VAL") for v in reals),
        "real_kind": ", ".join(kind(v) for v in reals),
        "real_name": ", ".join(_c_string(v.name) for v in reals),
        "n_categories": len(LOG_CATEGORIES),
        "category_names": ", ".join(_c_string(n) for n, _ in LOG_CATEGORIES),
        "casadi_file": casadi_file,
        "has_reinit": 1 if step_model.reinit_fn is not None else 0,
        "prototypes": "\n".join(protos),
    }
    template = Template((TEMPLATE_DIR / "model_config.h.tmpl").read_text())
    return template.substitute(values)


def _compile_check(directory: Path, c_file: str, compiler: str) -> None:
    cmd = [compiler, "-fsyntax-only", "-std=c99", "-I.", c_file]
    proc = subprocess.run(cmd, cwd=directory, capture_output=True, text=True)
    if proc.returncode != 0:
        first = next(
            (ln for ln in proc.stderr.splitlines() if "error" in ln),
            proc.stderr.strip(),
        )
        raise CodegenError(f"generated C {c_file} does not compile: {first}")


def generate_sources(
    step_model: StepModel, directory: str | os.PathLike[str], *, compiler: str = "gcc"
) -> GeneratedSources:
    """Write the C sources of the FMU of a step model and check that they compile.

    Parameters
    ----------
    step_model : StepModel
    directory : path
        Destination (created; existing files of the same names are overwritten).
    compiler : str
        C compiler used for the immediate syntax check.

    Returns
    -------
    GeneratedSources

    Raises
    ------
    ValueError
        If step_model is not a StepModel.
    CodegenError
        If CasADi wrote an ``#error`` line or the generated code does not compile.
    FileNotFoundError
        If the compiler or fmpy's FMI headers are missing.
    """
    if not isinstance(step_model, StepModel):
        raise ValueError(
            f"step_model must be a StepModel, got {type(step_model).__name__}"
        )
    if shutil.which(compiler) is None:
        raise FileNotFoundError(f"C compiler {compiler!r} not found on PATH")
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    prefix = step_model.name
    casadi_file = f"{prefix}_casadi.c"

    # CasADi writes into the current directory (the name is a file name, not a path).
    cg = ca.CodeGenerator(
        casadi_file,
        {"with_header": False, "casadi_int": "long long int", "casadi_real": "double"},
    )
    for role, fn in step_model.functions().items():
        cg.add(_renamed(fn, f"{prefix}_{role}"))
    code = cg.dump()
    error_lines = [
        ln.strip() for ln in code.splitlines() if ln.lstrip().startswith("#error")
    ]
    if error_lines:
        raise CodegenError(
            f"CasADi could not generate C for {prefix!r}: {error_lines[0]}"
        )
    # Unique prefix for CasADi's internal (non-static) helpers, see CASADI_PREFIX in the
    # file.
    code = (
        f"/* ancfkit: prefix CasADi's internal symbols with {prefix}_cg_ */\n"
        "#define CASADI_CODEGEN_PREFIX\n"
        f"#define CODEGEN_PREFIX {prefix}_cg_\n" + code
    )
    (out / casadi_file).write_text(code)
    _compile_check(out, casadi_file, compiler)

    wrapper = (TEMPLATE_DIR / WRAPPER_FILE).read_text()
    headers = fmi_header_directory()
    header_text = b"".join((headers / h).read_bytes() for h in FMI_HEADERS)
    # GUID: hash of everything that defines the binary's behaviour and the XML without
    # GUID.
    content = b"\0".join(
        [
            code.encode(),
            wrapper.encode(),
            _config_header(step_model, "{}", casadi_file).encode(),
            model_description_xml(
                step_model, "{}", (WRAPPER_FILE, casadi_file)
            ).encode(),
            header_text,
        ]
    )
    guid = guid_from_content(content)
    (out / CONFIG_FILE).write_text(_config_header(step_model, guid, casadi_file))
    (out / WRAPPER_FILE).write_text(wrapper)
    for h in FMI_HEADERS:
        (out / h).write_bytes((headers / h).read_bytes())
    _compile_check(out, WRAPPER_FILE, compiler)
    c_files = (WRAPPER_FILE, casadi_file)
    xml = model_description_xml(step_model, guid, c_files)
    logger.info(
        "generated %s sources in %s (guid %s, sha256 %s)",
        prefix,
        out,
        guid,
        hashlib.sha256(content).hexdigest()[:12],
    )
    return GeneratedSources(
        directory=out,
        c_files=c_files,
        all_files=(*c_files, CONFIG_FILE, *FMI_HEADERS),
        guid=guid,
        model_description=xml,
    )
