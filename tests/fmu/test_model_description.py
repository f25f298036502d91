"""modelDescription.xml: fmpy's validator, FMI_NOTES rules, the value references."""

from __future__ import annotations

import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import fmpy
import fmpy.validation
import pytest

from fmu.model_description import (
    guid_from_content,
    model_description_xml,
    variable_table,
)
from fmu.step_model import StepModel


def _xml(path: Path) -> ET.Element:
    with zipfile.ZipFile(path) as zf:
        return ET.fromstring(zf.read("modelDescription.xml"))


def test_fmpy_validator_finds_no_problem(oscillator_fmu: Path) -> None:
    assert fmpy.validation.validate_fmu(str(oscillator_fmu)) == []


def test_variables_follow_the_step_model(
    oscillator_fmu: Path, oscillator_model: StepModel
) -> None:
    md = fmpy.read_model_description(str(oscillator_fmu))
    by_causality: dict[str, list[str]] = {}
    for v in md.modelVariables:
        by_causality.setdefault(v.causality, []).append(v.name)
    assert by_causality["input"] == [q.name for q in oscillator_model.inputs]
    assert by_causality["output"] == [q.name for q in oscillator_model.outputs]
    assert by_causality["parameter"] == [
        q.name for q in oscillator_model.parameters
    ] + ["max_step", "newton_tolerance", "max_substep_halvings", "max_substeps"]
    variability = {v.name: v.variability for v in md.modelVariables}
    for q in oscillator_model.parameters:
        assert variability[q.name] == ("tunable" if q.tunable else "fixed")
    # Value references unique across types (no reuse between Real and Integer).
    vrs = [v.valueReference for v in md.modelVariables]
    assert len(set(vrs)) == len(vrs)
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert md.coSimulation.canHandleVariableCommunicationStepSize
    assert md.coSimulation.providesDirectionalDerivative  # CasADi forward mode
    assert md.variableNamingConvention == "structured"


def test_fmi_notes_rules_hold(oscillator_fmu: Path) -> None:
    root = _xml(oscillator_fmu)
    variables = root.findall("ModelVariables/ScalarVariable")
    units = {u.get("name") for u in root.findall("UnitDefinitions/Unit")}
    outputs = []
    for i, sv in enumerate(variables, start=1):
        typ = sv[0]
        causality, initial = sv.get("causality"), sv.get("initial")
        if causality == "input" or initial in ("exact", "approx"):
            assert typ.get("start") is not None, sv.get("name")
        if causality == "output":
            assert typ.get("start") is None and initial in (None, "calculated")
            outputs.append(i)
        if causality == "input":
            assert initial is None  # initial is not allowed on inputs
        if typ.get("unit") is not None:
            assert typ.get("unit") in units
    listed = [
        int(u.get("index")) for u in root.findall("ModelStructure/Outputs/Unknown")
    ]
    initial_unknowns = [
        int(u.get("index"))
        for u in root.findall("ModelStructure/InitialUnknowns/Unknown")
    ]
    assert listed == outputs and initial_unknowns == outputs
    assert root.get("generationDateAndTime") is None  # deterministic


def test_source_files_are_listed_and_present(oscillator_fmu: Path) -> None:
    root = _xml(oscillator_fmu)
    listed = [f.get("name") for f in root.findall("CoSimulation/SourceFiles/File")]
    with zipfile.ZipFile(oscillator_fmu) as zf:
        names = set(zf.namelist())
    assert listed == ["fmi2_api.c", "fmu_core.c", "oscillator_casadi.c"]
    for f in [
        *listed,
        "fmu_core.h",
        "model_config.h",
        "fmi2Functions.h",
        "fmi2FunctionTypes.h",
        "fmi2TypesPlatform.h",
    ]:
        assert f"sources/{f}" in names


def test_value_reference_layout_is_documented_order(
    oscillator_model: StepModel,
) -> None:
    table = variable_table(oscillator_model)
    nu, np_, ny = oscillator_model.nu, oscillator_model.np, oscillator_model.ny
    nx = oscillator_model.nx
    assert [v.value_reference for v in table] == list(range(nu + np_ + 2 + ny + 2 + nx))
    assert (
        table[nu + np_].name == "max_step"
        and table[nu + np_ + 1].name == "newton_tolerance"
    )
    assert [v.name for v in table[nu + np_ + 2 : nu + np_ + 2 + ny]] == [
        q.name for q in oscillator_model.outputs
    ]
    ints = table[nu + np_ + 2 + ny : nu + np_ + 4 + ny]
    assert [v.name for v in ints] == ["max_substep_halvings", "max_substeps"]
    assert ints[0].type == ints[1].type == "Integer"
    # the opaque state, read-only
    states = table[nu + np_ + 4 + ny :]
    assert [v.name for v in states] == [f"state[{i + 1}]" for i in range(nx)]
    assert {(v.causality, v.variability, v.initial) for v in states} == {
        ("local", "continuous", "calculated")
    }
    # FMI 3.0: the same rows, then the independent variable time
    table3 = variable_table(oscillator_model, 3)
    assert table3[:-1] == table
    assert (table3[-1].name, table3[-1].causality) == ("time", "independent")


def test_guid_is_a_content_hash() -> None:
    assert guid_from_content(b"a") == guid_from_content(b"a")
    assert guid_from_content(b"a") != guid_from_content(b"b")
    with pytest.raises(ValueError, match="content must be bytes"):
        guid_from_content("a")  # type: ignore[arg-type]


def test_model_description_rejects_bad_arguments(oscillator_model: StepModel) -> None:
    with pytest.raises(ValueError, match="guid ''"):
        model_description_xml(oscillator_model, "")
    with pytest.raises(ValueError, match=r"source file name '\.\./x\.c'"):
        model_description_xml(oscillator_model, "{x}", ("../x.c",))
    with pytest.raises(ValueError, match="step_model must be a StepModel"):
        variable_table("oscillator")  # type: ignore[arg-type]
