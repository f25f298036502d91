"""The FMU's variable table and modelDescription.xml (FMI 2.0 and 3.0 Co-Simulation).

This module owns the single source of value references: `variable_table` lays out
every scalar variable of an FMU built from a `StepModel`, and the XML
(`model_description_xml`, `build_description_xml`) and the C wrapper's configuration
(`fmu.codegen`) are written from that one table. It does not generate C or package
files.

Layout of the value references (Real and Integer share one numbering, no reuse)::

    Real    0 .. nu-1              inputs u              input, continuous
    Real    nu .. nu+np-1          parameters p          parameter, tunable|fixed, exact
    Real    nu+np                  max_step              parameter, tunable, exact [s]
    Real    nu+np+1                newton_tolerance      parameter, tunable, exact
    Real    nu+np+2 .. nu+np+ny+1  outputs y             output, continuous, calculated
    Integer nu+np+ny+2             max_substep_halvings  parameter, tunable, exact
    Integer nu+np+ny+3             max_substeps          parameter, tunable, exact
    Real    nu+np+ny+4 .. +nx      state[1] .. state[nx] local, continuous, calculated
    Real    nu+np+ny+nx+4          time                  independent (FMI 3.0) [s]

FMI 3.0 writes the same rows with its types (Real -> Float64, Integer -> Int32) plus the
independent variable ``time`` that FMI 3.0 requires; its source files are listed in
sources/buildDescription.xml (`build_description_xml`) instead of <SourceFiles>.

References
----------
FMI 2.0.4 standard, sections 2.2.1 (fmiModelDescription), 2.2.7 (ScalarVariable, table
of causality/variability/initial combinations), 2.2.8 (ModelStructure), 4.3.1
(CoSimulation). FMI 3.0.1 standard, sections 2.4.1 (fmiModelDescription), 2.4.7
(ModelVariables, causality independent), 2.4.8 (ModelStructure), 2.5 (build
description), 4.2 (Co-Simulation capabilities).
"""

from __future__ import annotations

import hashlib
import uuid
from dataclasses import dataclass
from typing import Literal
from xml.sax.saxutils import quoteattr

from fmu.step_model import MAX_SUBSTEPS_LIMIT, Quantity, StepModel

__all__ = [
    "ScalarVariable",
    "variable_table",
    "check_fmi_version",
    "model_description_xml",
    "build_description_xml",
    "guid_from_content",
    "LOG_CATEGORIES",
    "FMI_VERSIONS",
]

GENERATION_TOOL = "ancfkit fmu 0.1.0"

# Log categories the wrapper uses (declared in LogCategories, accepted by
# fmi2SetDebugLogging).
LOG_CATEGORIES = (
    ("logStatusWarning", "Warnings"),
    ("logStatusDiscard", "doStep gave up: Discard"),
    ("logStatusError", "Bad calls and values: Error"),
    ("logSubsteps", "Failed substeps that were retried with half the step"),
)

Role = Literal[
    "input",
    "parameter",
    "max_step",
    "newton_tolerance",
    "output",
    "max_substep_halvings",
    "max_substeps",
    "state",
    "time",
]
# Name of the exposed integrator state: state[1] .. state[nx] (locals, read-only, the
# knowns of the directional derivatives besides the inputs).
STATE_NAME = "state"
# The FMI versions an FMU can be built for.
FMI_VERSIONS = (2, 3)
# Smallest legal max_step [s]: 1 ns, the resolution of libcosim's clock.
MIN_MAX_STEP = 1e-9
# Smallest legal newton_tolerance: positive and above the double underflow range.
MIN_NEWTON_TOLERANCE = 1e-300


@dataclass(frozen=True)
class ScalarVariable:
    """One row of the variable table (one fmi2 ScalarVariable)."""

    name: str
    value_reference: int
    type: Literal["Real", "Integer"]
    causality: Literal["input", "parameter", "output", "local", "independent"]
    variability: Literal["continuous", "tunable", "fixed"]
    initial: Literal["exact", "calculated"] | None
    start: float | int | None
    unit: str
    description: str
    min: float | int | None
    max: float | int | None
    role: Role
    index: int  # position within its role (u index, p index, y index; 0 otherwise)


def _unit(u: str) -> str:
    return "" if u in ("", "1") else u


def check_fmi_version(fmi_version: object) -> int:
    """Return fmi_version as int if it is 2 or 3, else raise ValueError naming it."""
    if isinstance(fmi_version, bool) or fmi_version not in FMI_VERSIONS:
        raise ValueError(
            f"fmi_version={fmi_version!r} is not one of {list(FMI_VERSIONS)}"
        )
    return int(fmi_version)  # type: ignore[call-overload]


def variable_table(
    step_model: StepModel, fmi_version: int = 2
) -> tuple[ScalarVariable, ...]:
    """Lay out every scalar variable of the FMU of a step model.

    Parameters
    ----------
    step_model : StepModel
    fmi_version : {2, 3}
        3 adds the independent variable ``time`` after all others.

    Returns
    -------
    tuple of ScalarVariable
        In value-reference order (see the module docstring).

    Raises
    ------
    ValueError
        If step_model is not a StepModel.

    Examples
    --------
    >>> from fmu.scenes import oscillator_step_model
    >>> [v.name for v in variable_table(oscillator_step_model())][:2]
    ['force', 'mass']
    """
    if not isinstance(step_model, StepModel):
        raise ValueError(
            f"step_model must be a StepModel, got {type(step_model).__name__}"
        )
    fmi_version = check_fmi_version(fmi_version)
    rows = [
        *(
            _quantity_row(q, "input", i, "input", "continuous", None, q.start)
            for i, q in enumerate(step_model.inputs)
        ),
        *(
            _quantity_row(
                q,
                "parameter",
                i,
                "parameter",
                "tunable" if q.tunable else "fixed",
                "exact",
                q.start,
            )
            for i, q in enumerate(step_model.parameters)
        ),
        *_real_wrapper_rows(step_model),
        *(
            _quantity_row(q, "output", i, "output", "continuous", "calculated", None)
            for i, q in enumerate(step_model.outputs)
        ),
        *_integer_wrapper_rows(step_model),
        *_state_rows(step_model.nx),
    ]
    if fmi_version == 3:
        rows.append(_TIME_ROW)
    return tuple(
        ScalarVariable(value_reference=k, **row)  # type: ignore[arg-type]
        for k, row in enumerate(rows)
    )


def _quantity_row(
    q: Quantity,
    role: Role,
    index: int,
    causality: str,
    variability: str,
    initial: str | None,
    start: float | None,
) -> dict[str, object]:
    """Return the row (less its value reference) of an input, parameter or output."""
    return {
        "name": q.name,
        "type": "Real",
        "causality": causality,
        "variability": variability,
        "initial": initial,
        "start": start,
        "unit": _unit(q.unit),
        "description": q.description,
        "min": q.min,
        "max": q.max,
        "role": role,
        "index": index,
    }


def _wrapper_row(
    name: Role,
    type_: str,
    start: float | int,
    unit: str,
    description: str,
    min_: float | int,
    max_: float | int | None,
) -> dict[str, object]:
    """Return the row of one of the wrapper's own tunable parameters."""
    return {
        "name": name,
        "type": type_,
        "causality": "parameter",
        "variability": "tunable",
        "initial": "exact",
        "start": start,
        "unit": unit,
        "description": description,
        "min": min_,
        "max": max_,
        "role": name,
        "index": 0,
    }


def _real_wrapper_rows(step_model: StepModel) -> list[dict[str, object]]:
    """Return the rows of the wrapper's Real parameters max_step, newton_tolerance."""
    # an engine-backed model (fmu.engine_scenes) says what its tolerance bounds
    tolerance = getattr(step_model, "newton_tolerance_description",
                        "largest accepted Newton residual norm of a substep")
    return [
        _wrapper_row("max_step", "Real", step_model.max_step, "s",
                     "largest internal substep of one doStep", MIN_MAX_STEP, None),
        _wrapper_row("newton_tolerance", "Real", step_model.newton_tolerance, "",
                     tolerance, MIN_NEWTON_TOLERANCE, None),
    ]


def _integer_wrapper_rows(step_model: StepModel) -> list[dict[str, object]]:
    """Return the rows of the wrapper's Integer parameters (the substep budgets)."""
    return [
        _wrapper_row(
            "max_substep_halvings", "Integer", step_model.max_substep_halvings, "",
            "how often a failed substep may be halved before doStep discards", 0, 30,
        ),
        _wrapper_row(
            "max_substeps", "Integer", step_model.max_substeps, "",
            "most step evaluations of one doStep before it discards",
            1, MAX_SUBSTEPS_LIMIT,
        ),
    ]


# The fields a row has unless it says otherwise.
_ROW_DEFAULTS: dict[str, object] = {
    "type": "Real", "initial": None, "start": None, "unit": "", "description": "",
    "min": None, "max": None, "index": 0,
}


def _state_rows(nx: int) -> list[dict[str, object]]:
    """Return the rows state[1] .. state[nx] of the exposed integrator state."""
    return [
        {
            **_ROW_DEFAULTS,
            "name": f"{STATE_NAME}[{i + 1}]",
            "causality": "local",
            "variability": "continuous",
            "initial": "calculated",
            "description": f"opaque integrator state x[{i}] (docs/CONTRACTS.md)",
            "role": "state",
            "index": i,
        }
        for i in range(nx)
    ]


# The independent variable FMI 3.0 requires (after all other rows).
_TIME_ROW: dict[str, object] = {
    **_ROW_DEFAULTS,
    "name": "time",
    "causality": "independent",
    "variability": "continuous",
    "unit": "s",
    "description": "simulation time",
    "role": "time",
}


def guid_from_content(content: bytes) -> str:
    """Return a GUID derived from a content hash (identical content, identical GUID).

    Examples
    --------
    >>> guid_from_content(b"x") == guid_from_content(b"x")
    True
    """
    if not isinstance(content, bytes | bytearray):
        raise ValueError(f"content must be bytes, got {type(content).__name__}")
    digest = hashlib.sha256(content).digest()
    return "{" + str(uuid.UUID(bytes=digest[:16], version=5)) + "}"


def _num(value: float | int) -> str:
    # repr gives the shortest string that round-trips; valid xs:double / xs:int
    # lexically.
    return repr(int(value)) if isinstance(value, int) else repr(float(value))


def _check_source_files(source_files: tuple[str, ...]) -> None:
    for f in source_files:
        if (
            not isinstance(f, str)
            or not f
            or "\\" in f
            or f.startswith("/")
            or ".." in f
            or any(ch in f for ch in '<>&"')
        ):
            raise ValueError(
                f"source file name {f!r} is not a relative name under sources/"
            )


def model_description_xml(
    step_model: StepModel,
    guid: str,
    source_files: tuple[str, ...] = (),
    fmi_version: int = 2,
) -> str:
    """Write the modelDescription.xml of the FMU of a step model.

    Parameters
    ----------
    step_model : StepModel
    guid : str
        The FMU's GUID / FMI 3.0 instantiationToken (see `guid_from_content`); must
        match the compiled wrapper.
    source_files : tuple of str
        C files under sources/ that an importer compiles to rebuild the binary (FMI 2.0:
        <SourceFiles>; FMI 3.0 lists them in `build_description_xml` instead).
    fmi_version : {2, 3}

    Returns
    -------
    str
        The XML text, deterministic (no generation date).

    Raises
    ------
    ValueError
        If guid is empty, a source file name is not a plain relative name or
        fmi_version is not 2 or 3.
    """
    if not isinstance(guid, str) or not guid or any(ch in guid for ch in '<>&"'):
        raise ValueError(f"guid {guid!r} is not a plain non-empty string")
    _check_source_files(source_files)
    fmi_version = check_fmi_version(fmi_version)
    table = variable_table(step_model, fmi_version)
    step = step_model.communication_step or step_model.max_step
    lines = [
        *_header_lines(step_model, guid, fmi_version),
        *_cosimulation_lines(step_model.name, source_files, fmi_version),
        *_unit_lines(table),
        *_log_category_lines(),
        f'  <DefaultExperiment startTime="0.0" stopTime="{_num(step_model.stop_time)}"'
        f' stepSize="{_num(step)}"/>',
        *_variable_lines(table, fmi_version),
        *_structure_lines(table, fmi_version),
        "</fmiModelDescription>",
    ]
    return "\n".join(lines) + "\n"


def _header_lines(step_model: StepModel, guid: str, fmi_version: int) -> list[str]:
    """Return the XML declaration and the fmiModelDescription start tag."""
    ident = step_model.name
    return [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<fmiModelDescription",
        f'  fmiVersion="{fmi_version}.0"',
        f"  modelName={quoteattr(ident)}",
        f"  {'guid' if fmi_version == 2 else 'instantiationToken'}={quoteattr(guid)}",
        f"  description={quoteattr(step_model.description)}",
        f"  generationTool={quoteattr(GENERATION_TOOL)}",
        '  variableNamingConvention="structured"'
        + ('\n  numberOfEventIndicators="0">' if fmi_version == 2 else ">"),
    ]


def _cosimulation_lines(
    ident: str, source_files: tuple[str, ...], fmi_version: int
) -> list[str]:
    """Return the CoSimulation element (FMI 2.0 with its SourceFiles)."""
    if fmi_version != 2:
        return [
            "  <CoSimulation",
            f"    modelIdentifier={quoteattr(ident)}",
            '    needsExecutionTool="false"',
            '    canBeInstantiatedOnlyOncePerProcess="false"',
            '    canGetAndSetFMUState="true"',
            '    canSerializeFMUState="true"',
            '    providesDirectionalDerivatives="true"',
            '    providesAdjointDerivatives="false"',
            '    providesPerElementDependencies="false"',
            '    canHandleVariableCommunicationStepSize="true"',
            '    maxOutputDerivativeOrder="0"',
            '    providesIntermediateUpdate="false"',
            '    mightReturnEarlyFromDoStep="false"',
            '    canReturnEarlyAfterIntermediateUpdate="false"',
            '    hasEventMode="false"',
            '    providesEvaluateDiscreteStates="false"/>',
        ]
    lines = [
        "  <CoSimulation",
        f"    modelIdentifier={quoteattr(ident)}",
        '    needsExecutionTool="false"',
        '    canHandleVariableCommunicationStepSize="true"',
        '    canInterpolateInputs="false"',
        '    maxOutputDerivativeOrder="0"',
        '    canRunAsynchronuously="false"',
        '    canBeInstantiatedOnlyOncePerProcess="false"',
        '    canNotUseMemoryManagementFunctions="false"',
        '    canGetAndSetFMUstate="true"',
        '    canSerializeFMUstate="true"',
        '    providesDirectionalDerivative="true">',
    ]
    if source_files:
        lines.append("    <SourceFiles>")
        lines += [f"      <File name={quoteattr(f)}/>" for f in source_files]
        lines.append("    </SourceFiles>")
    lines.append("  </CoSimulation>")
    return lines


def _unit_lines(table: tuple[ScalarVariable, ...]) -> list[str]:
    """Return the UnitDefinitions of the units in the table (none if there are none)."""
    units = sorted({v.unit for v in table if v.unit})
    if not units:
        return []
    return [
        "  <UnitDefinitions>",
        *(f"    <Unit name={quoteattr(u)}/>" for u in units),
        "  </UnitDefinitions>",
    ]


def _log_category_lines() -> list[str]:
    """Return the LogCategories element (`LOG_CATEGORIES`)."""
    return [
        "  <LogCategories>",
        *(
            f"    <Category name={quoteattr(n)} description={quoteattr(d)}/>"
            for n, d in LOG_CATEGORIES
        ),
        "  </LogCategories>",
    ]


def _variable_lines(table: tuple[ScalarVariable, ...], fmi_version: int) -> list[str]:
    """Return the ModelVariables element, one variable per row of the table."""
    lines = ["  <ModelVariables>"]
    for v in table:
        attrs = [
            f"name={quoteattr(v.name)}",
            f'valueReference="{v.value_reference}"',
        ]
        if v.description:
            attrs.append(f"description={quoteattr(v.description)}")
        attrs.append(f'causality="{v.causality}"')
        attrs.append(f'variability="{v.variability}"')
        if v.initial is not None:
            attrs.append(f'initial="{v.initial}"')
        type_attrs = []
        if v.start is not None:
            type_attrs.append(f'start="{_num(v.start)}"')
        if v.type == "Real" and v.unit:
            type_attrs.append(f"unit={quoteattr(v.unit)}")
        if v.min is not None:
            type_attrs.append(f'min="{_num(v.min)}"')
        if v.max is not None:
            type_attrs.append(f'max="{_num(v.max)}"')
        if fmi_version == 2:
            lines.append(f"    <ScalarVariable {' '.join(attrs)}>")
            lines.append(f"      <{v.type} {' '.join(type_attrs)}/>")
            lines.append("    </ScalarVariable>")
        else:
            fmi3_type = {"Real": "Float64", "Integer": "Int32"}[v.type]
            lines.append(f"    <{fmi3_type} {' '.join(attrs + type_attrs)}/>")
    lines.append("  </ModelVariables>")
    return lines


def _structure_lines(table: tuple[ScalarVariable, ...], fmi_version: int) -> list[str]:
    """Return the ModelStructure element: the outputs and the initial unknowns."""
    lines = ["  <ModelStructure>"]
    outputs = [v for v in table if v.causality == "output"]
    initial_unknowns = [v for v in outputs if v.initial in ("calculated", "approx")]
    if fmi_version == 2:
        # index: 1-based position in ModelVariables, which is value-reference order.
        lines.append("    <Outputs>")
        lines += [f'      <Unknown index="{v.value_reference + 1}"/>' for v in outputs]
        lines.append("    </Outputs>")
        lines.append("    <InitialUnknowns>")
        lines += [
            f'      <Unknown index="{v.value_reference + 1}"/>'
            for v in initial_unknowns
        ]
        lines.append("    </InitialUnknowns>")
    else:
        lines += [
            f'    <Output valueReference="{v.value_reference}"/>' for v in outputs
        ]
        lines += [
            f'    <InitialUnknown valueReference="{v.value_reference}"/>'
            for v in initial_unknowns
        ]
    lines.append("  </ModelStructure>")
    return lines


def build_description_xml(step_model: StepModel, source_files: tuple[str, ...]) -> str:
    """Write the FMI 3.0 sources/buildDescription.xml: how to compile sources/.

    Parameters
    ----------
    step_model : StepModel
        Gives the modelIdentifier.
    source_files : tuple of str
        C files under sources/ (headers are found there: the include directory is
        sources/ itself).

    Returns
    -------
    str
        The XML text, deterministic.

    Raises
    ------
    ValueError
        If source_files is empty or holds a name that is not plain and relative.

    Examples
    --------
    >>> from fmu.scenes import oscillator_step_model
    >>> xml = build_description_xml(oscillator_step_model(), ("a.c",))
    >>> '<SourceFile name="a.c"/>' in xml
    True
    """
    if not isinstance(step_model, StepModel):
        raise ValueError(
            f"step_model must be a StepModel, got {type(step_model).__name__}"
        )
    if not source_files:
        raise ValueError("source_files must not be empty")
    _check_source_files(source_files)
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<fmiBuildDescription fmiVersion="3.0">',
        f"  <BuildConfiguration modelIdentifier={quoteattr(step_model.name)}>",
        '    <SourceFileSet language="C99">',
    ]
    lines += [f"      <SourceFile name={quoteattr(f)}/>" for f in source_files]
    lines += [
        "    </SourceFileSet>",
        "  </BuildConfiguration>",
        "</fmiBuildDescription>",
    ]
    return "\n".join(lines) + "\n"
