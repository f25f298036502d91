"""Engine-backed scene FMUs (fmu.engine_scenes): every new scene against its native run.

Each FMU is generated from the scene's own Model plus the declared inputs of
fmu/scene_io.py and runs the compiled engine inside; the references are the native run
of the same scene with the same step (``ancf simulate``'s engine on the scene's Model,
with the input value as the scene's parameter, assembled and driven by ancf_core in
Python: `fmu.engine_scenes.native_run`), scipy's sparse LU of M for the consistent
accelerations, and the FMU's own replay (bit-identical). Small meshes and short runs;
the plate scenes (about 2 min of C compile each) are marked slow.
"""

from __future__ import annotations

from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from fmu.engine_scenes import (
    NATIVE_RTOL,
    check_against_native_engine,
    engine_step_model,
)
from fmu.package import build_fmu


class _Slaves:
    """FMU2Slaves of one extracted FMU (fmpy's default callbacks)."""

    def __init__(self, path: Path, tmp_path: Path) -> None:
        from fmpy.fmi2 import FMU2Slave

        self._cls = FMU2Slave
        self.unzip_dir = fmpy.extract(str(path), unzipdir=str(tmp_path / path.stem))
        self.model_description = fmpy.read_model_description(str(path))
        self.vr = {
            v.name: v.valueReference for v in self.model_description.modelVariables
        }
        self.slaves: list = []

    def new(self, name: str = "instance", *, initialize: bool = True):
        md = self.model_description
        slave = self._cls(
            guid=md.guid,
            unzipDirectory=self.unzip_dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        slave.instantiate()
        self.slaves.append(slave)
        if initialize:
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
        return slave

    def get(self, slave, names: list[str]) -> list[float]:
        return slave.getReal([self.vr[n] for n in names])

    def close(self) -> None:
        for slave in self.slaves:
            slave.freeInstance()
        self.slaves.clear()


def _factory(path: Path, tmp_path: Path) -> _Slaves:
    return _Slaves(path, tmp_path)


@pytest.fixture(scope="module")
def cantilever_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    sm = engine_step_model("cantilever", {"n_elements": 2})
    return build_fmu(sm, tmp_path_factory.mktemp("eng") / "cantilever.fmu")


def _check(path: Path, stop_time: float) -> dict:
    report = check_against_native_engine(str(path), stop_time=stop_time)
    assert report["problems"] == [], report["problems"]
    assert report["verdict"] == "ok"
    assert report["max_relative_difference"] <= NATIVE_RTOL
    return report


def test_cantilever_fmu_validates_and_equals_the_native_run(
    cantilever_fmu: Path,
) -> None:
    assert validate_fmu(str(cantilever_fmu)) == []
    md = fmpy.read_model_description(str(cantilever_fmu))
    names = {v.name: v.causality for v in md.modelVariables}
    assert names["tip_force"] == "input" and names["gravity"] == "parameter"
    # tip_angle (arctan2 of the slope) is not affine in q: left out, said so
    assert names["tip_w"] == "output" and "tip_angle" not in names
    assert "tip_angle" in md.description
    report = _check(cantilever_fmu, 0.2)
    # the native run moved: a 1 N tip step on EI = 1 N m2, L = 1 m
    assert report["inputs"] == {"tip_force": 1.0, "gravity": 0.0}


def test_initial_accelerations_are_m_inverse_f(
    cantilever_fmu: Path, tmp_path: Path
) -> None:
    """state[] in initialization mode: a0 = M^-1 f(q0, 0, 0) by scipy's sparse LU of
    the Model built natively with the same tip force and gravity (the C uses the
    engine's banded LU of M and the input-scaled load column)."""
    from ancf_core.scenes import get_scene
    from ancf_core.solvers.integrators.base import MassSolver

    factory = _factory(cantilever_fmu, tmp_path)
    try:
        fmu = factory.new(initialize=False)
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([factory.vr["tip_force"], factory.vr["gravity"]], [2.0, 3.0])
        n4 = sum(
            1
            for v in factory.model_description.modelVariables
            if v.name.startswith("state[")
        )
        x = np.array(factory.get(fmu, [f"state[{i + 1}]" for i in range(n4)]))
    finally:
        factory.close()
    model = (
        get_scene("cantilever")
        .make({"n_elements": 2, "tip_force": 2.0, "gravity": 3.0})
        .model
    )
    q, v = model.initial_state()
    a = MassSolver(model.mass_matrix()).solve(model.force(q, v, 0.0))
    n = q.size
    np.testing.assert_allclose(x[:n], q, rtol=0, atol=0)
    # two LU solves of the same M: round-off of its conditioning (mu l^3 scaled slopes)
    np.testing.assert_allclose(
        x[2 * n : 3 * n], a, rtol=1e-9, atol=1e-9 * np.abs(a).max()
    )
    np.testing.assert_array_equal(x[3 * n :], x[2 * n : 3 * n])


def test_replay_and_input_changes_are_bit_identical(
    cantilever_fmu: Path, tmp_path: Path
) -> None:
    """The kept factorization is dropped on getFMUstate / setFMUstate and on an input
    change, so a replay from a saved state (also in a fresh instance) repeats the bits,
    and an input change takes effect (the tip moves the other way)."""
    factory = _factory(cantilever_fmu, tmp_path)
    H = 1e-2

    def run(fmu, t0: float, forces: list[float]) -> np.ndarray:
        rows = []
        for j, f in enumerate(forces):
            fmu.setReal([factory.vr["tip_force"]], [f])
            fmu.doStep(currentCommunicationPoint=t0 + j * H, communicationStepSize=H)
            rows.append(factory.get(fmu, ["tip_u", "tip_w"]))
        return np.array(rows)

    try:
        fmu = factory.new()
        run(fmu, 0.0, [1.0] * 5)
        state = fmu.getFMUstate()
        forces = [1.0] * 3 + [-1.0] * 4
        after = run(fmu, 5 * H, forces)
        fmu.setFMUstate(state)
        np.testing.assert_array_equal(run(fmu, 5 * H, forces), after)
        blob = fmu.serializeFMUstate(state)
        fresh = factory.new("fresh", initialize=False)
        restored = fresh.deSerializeFMUstate(blob)
        fresh.setFMUstate(restored)
        np.testing.assert_array_equal(run(fresh, 5 * H, forces), after)
        # tip_w is downward positive: pushing up (-1 N) slows the fall, then reverses it
        w = after[:, 1]
        assert np.diff(w)[-1] < np.diff(w)[2]
    finally:
        factory.close()


def test_pendulum_fmu_equals_the_native_run(tmp_path: Path) -> None:
    sm = engine_step_model("pendulum", {"n_elements": 2})
    assert [q.name for q in sm.inputs] == ["tip_force_x", "tip_force_y"]
    path = build_fmu(sm, tmp_path / "pendulum.fmu")
    assert validate_fmu(str(path)) == []
    report = _check(path, 0.2)
    assert report["inputs"] == {"gravity": 9.81}


def test_fmi3_variant_gives_the_fmi2_outputs(
    cantilever_fmu: Path, tmp_path: Path
) -> None:
    """Same C core and engine: the FMI 3.0 FMU's outputs equal the FMI 2.0 FMU's."""
    sm = engine_step_model("cantilever", {"n_elements": 2})
    path3 = build_fmu(sm, tmp_path / "cantilever3.fmu", fmi_version=3)
    assert validate_fmu(str(path3)) == []
    kw = dict(stop_time=0.1, output_interval=1e-2, start_values={"tip_force": 1.0})
    r2 = fmpy.simulate_fmu(str(cantilever_fmu), **kw)
    r3 = fmpy.simulate_fmu(str(path3), **kw)
    np.testing.assert_array_equal(r3["tip_w"], r2["tip_w"])
    assert np.abs(r2["tip_w"]).max() > 1e-3  # it moved


def test_cli_builds_and_checks_an_engine_fmu(tmp_path: Path, capsys) -> None:
    from fmu.cli import main

    out = tmp_path / "c.fmu"
    assert main(["build", "cantilever", "--set", "n_elements=2", "-o", str(out)]) == 0
    assert main(["check", str(out), "--stop-time", "0.05", "--json"]) == 0
    import json

    report = json.loads(capsys.readouterr().out.splitlines()[-1])
    # a difference is only reported against a reference: here the native run
    assert report["problems"] == [] and report["max_relative_difference"] <= NATIVE_RTOL


@pytest.mark.parametrize(
    ("options", "fragment"),
    [
        ({"tip_force": 1.0}, "no build option 'tip_force' (an FMU input"),
        ({"n_elements": 2.5}, "expected an integer"),
        ({"max_step": -1.0}, "max_step=-1.0 must be finite and > 0"),
        ({"bogus": 1.0}, "no build option 'bogus'"),
    ],
)
def test_bad_build_options_are_refused_in_one_line(options, fragment) -> None:
    with pytest.raises(ValueError, match=fragment.replace("(", r"\(")):
        engine_step_model("cantilever", options)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("scene", "options", "stop_time"),
    [
        ("cantilever3d", {"n_elements": 2}, 0.2),
        ("plate_strip", {}, 0.2),
        ("plate", {}, 0.1),
        ("plate_weight", {}, 0.1),
    ],
)
def test_slow_scene_fmus_equal_their_native_runs(
    scene, options, stop_time, tmp_path: Path
) -> None:
    from fmu.scenes import step_model_for_scene

    sm = step_model_for_scene(scene, options)
    path = build_fmu(sm, tmp_path / f"{scene}.fmu")
    assert validate_fmu(str(path)) == []
    _check(path, stop_time)


def test_load_columns_are_the_scene_loads_and_nonloads_are_refused() -> None:
    """tip_force: a unit downward force on the tip's y coordinate (the scene's
    NodalForce); gravity: the consistent load of mu g on the free coordinates, whose
    y-position entries plus the clamp's share sum to -mu L (the weight per unit g)."""
    from ancf_core.model.inputs import InputDrivenSystem, load_columns_of
    from ancf_core.scenes import get_scene

    spec = get_scene("cantilever")

    def build(values):
        return spec.make({"n_elements": 2, **values}).model

    model, B = load_columns_of(build, ["tip_force", "gravity"])
    full = np.zeros((model.elim.n, 2))
    full[model.elim.free] = B
    tip_y = model.mesh.node_dofs(2)[1]
    expected = np.zeros(model.elim.n)
    expected[tip_y] = -1.0
    np.testing.assert_array_equal(full[:, 0], expected)
    y_rows = [model.mesh.node_dofs(k)[1] for k in (1, 2)]
    # mu = 1 kg/m, L = 1 m; each element's clamp-side y load is mu l / 2 = 0.25 N/(m/s2)
    np.testing.assert_allclose(full[y_rows, 1].sum(), -(1.0 - 0.25), rtol=1e-12)
    system = InputDrivenSystem(model, B, c=[2.0, 3.0])
    q, v = model.initial_state()
    native = build({"tip_force": 2.0, "gravity": 3.0})
    np.testing.assert_allclose(
        system.force(q, v, 0.0), native.force(q, v, 0.0), rtol=0, atol=1e-12
    )
    # initial_amplitude (without initial_mode) changes nothing of the model
    with pytest.raises(ValueError, match="'initial_amplitude' does not change the"):
        load_columns_of(build, ["initial_amplitude"])


@pytest.mark.slow
def test_engine_fmu_is_clean_under_asan_and_ubsan(tmp_path: Path) -> None:
    """The engine adapter and the core's engine path under AddressSanitizer and UBSan
    (tests/fmu/sanitizer_driver.c: two instances, 50 steps, state serialization into
    the second, bad calls, reset, free)."""
    import shutil
    import subprocess

    from fmu.codegen import generate_sources

    driver = Path(__file__).with_name("sanitizer_driver.c")
    sources = generate_sources(
        engine_step_model("cantilever", {"n_elements": 2}), tmp_path
    )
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
        ["./driver"], cwd=tmp_path, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 0 and "bad=0" in run.stdout, (
        run.stdout,
        run.stderr[-2000:],
    )
    assert "runtime error" not in run.stderr and "AddressSanitizer" not in run.stderr
