"""The drive-scene FMUs (helicoseir, rotating_strip, stepped_beam): valid, native-equal.

The FMUs are the engine route (fmu.engine_scenes: the scene's own Model, the drive as
an input term of ancf_core.model.inputs, the compiled engine). References: fmpy's
validator; the native run of the same scene (`fmu.native`): the scene's own forces
(RotatingFrameForces at the constant rate, Kelvin-Voigt and Rayleigh damping, the
ServoSpring), outputs from `Model.constraint_forces`, integrated by the Python
generalized-alpha, a code path independent of the generated C and the input terms;
libcosimpy as a second importer; for the reinit after a jump of the shaft speed, the
physical fact that the chain hanging at rest stays at rest in the inertial frame while
only its top is moved; the weight the shaker carries.

The FMUs are built once per module through the CLI (``ancf fmu build``); the strip
(the thin 3D beam's kernels) stays slow.
"""

from __future__ import annotations

import json
from pathlib import Path

import fmpy
import fmpy.validation
import numpy as np
import pytest

from fmu.check import simulate_fmu_driven
from fmu.cli import main as fmu_main
from fmu.native import NATIVE_RTOL, check_against_native, native_reference

# the scenes whose FMU builds within the default suite's budget run there
SCENE_PARAMS = [
    "helicoseir",
    pytest.param("rotating_strip", marks=pytest.mark.slow),
    "stepped_beam",
]

SCENES = {
    "helicoseir": ("shaft_speed", 4.7),
    "rotating_strip": ("hub_speed", 5 * 2 * np.pi / 60),
    "stepped_beam": ("base_displacement", 1e-3),
}


class _LazyFMUs(dict):  # type: ignore[type-arg]
    """Build each scene FMU through the CLI on first use (one build per module)."""

    def __init__(self, directory: Path) -> None:
        super().__init__()
        self.directory = directory

    def __missing__(self, scene: str) -> Path:
        path = self.directory / f"{scene}.fmu"
        mesh = [] if scene == "stepped_beam" else ["--set", "n_elements=4"]
        assert fmu_main(["build", scene, *mesh, "-o", str(path)]) == 0
        self[scene] = path
        return path


@pytest.fixture(scope="module")
def scene_fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    return _LazyFMUs(tmp_path_factory.mktemp("scene_fmus"))


@pytest.mark.parametrize("scene", SCENE_PARAMS)
def test_scene_fmu_validates(scene_fmus: dict[str, Path], scene: str) -> None:
    assert fmpy.validation.validate_fmu(str(scene_fmus[scene])) == []


# the outputs that are positions (the others: reactions and torques, whose algorithmic
# accelerations carry a Newton stop over beta h^2: fmu.native.NATIVE_RTOL)
POSITIONS = {
    "helicoseir": ("free_end_x", "free_end_y", "free_end_z", "free_end_radius"),
    "rotating_strip": ("tip_x", "tip_y", "tip_z", "tip_x_inertial", "tip_y_inertial"),
    "stepped_beam": ("tip_x", "tip_y", "base_y"),
}


@pytest.mark.parametrize("scene", SCENE_PARAMS)
def test_scene_fmu_matches_the_native_run(
    scene_fmus: dict[str, Path], scene: str
) -> None:
    report = check_against_native(scene_fmus[scene], stop_time=0.3, step=1e-2)
    assert report["problems"] == []
    assert report["max_relative_difference"] < NATIVE_RTOL
    # positions: the two Newtons' stops (1e-12 of |q| per step) accumulated over 300
    # steps, measured 2e-8 (chain), 1.5e-7 (the strip's small tangential lag tip_y),
    # 4e-9 (shaker beam) of their scales
    path = scene_fmus[scene]
    md = fmpy.read_model_description(str(path))
    from fmu.build_options import parse_build_options

    options = parse_build_options(md.description)
    times = np.arange(31) * 1e-2
    name, speed = SCENES[scene]
    values = {
        v.name: float(v.start) for v in md.modelVariables
        if v.causality == "parameter" and v.start is not None
    }
    values[name] = speed
    ref = native_reference(scene, options, times, values, 1e-3)
    result = fmpy.simulate_fmu(
        str(path), stop_time=0.3, output_interval=1e-2,
        start_values={name: speed, "newton_tolerance": 1e-12},
    )
    for out in POSITIONS[scene]:
        scale = float(np.max(np.abs(ref[out])))
        assert np.max(np.abs(result[out] - ref[out])) < 1e-6 * scale, out


# tunable parameters away from their build values: the FMU scales element rows, mass,
# damping in its input terms; the native scene is rebuilt at those values
TUNED = {
    "helicoseir": {"EA": 2e4, "EI": 2e-3, "mu": 1.5, "eta": 0.05, "gravity": 9.0},
    "rotating_strip": {
        "E": 2e7, "density": 900.0, "zeta1": 0.03, "zeta2": 0.01, "gravity": 9.0
    },
    "stepped_beam": {"E": 2.5e11, "zeta1": 0.02, "zeta2": 0.01, "gravity": 5.0},
}


@pytest.mark.parametrize("scene", SCENE_PARAMS)
def test_tuned_parameters_match_the_native_scene_built_with_them(
    scene_fmus: dict[str, Path], scene: str
) -> None:
    report = check_against_native(
        scene_fmus[scene], stop_time=0.2, step=1e-2, parameters=TUNED[scene]
    )
    assert report["problems"] == []
    # as above (measured 4e-6 chain, 7e-8 strip, 8e-9 beam)
    assert report["max_relative_difference"] < NATIVE_RTOL


def test_cli_check_compares_with_the_native_run(
    scene_fmus: dict[str, Path], capsys: pytest.CaptureFixture[str]
) -> None:
    path = scene_fmus["helicoseir"]  # built on first use: its build prints the path
    capsys.readouterr()
    code = fmu_main(["check", str(path), "--json", "--stop-time", "0.1"])
    report = json.loads(capsys.readouterr().out)
    assert code == 0, report
    assert report["problems"] == []
    assert report["max_relative_difference"] < NATIVE_RTOL  # as above


@pytest.mark.parametrize("scene", SCENE_PARAMS)
def test_libcosimpy_gives_the_fmpy_results(
    scene_fmus: dict[str, Path], scene: str
) -> None:
    pytest.importorskip("libcosimpy")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    path = scene_fmus[scene]
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    name, speed = SCENES[scene]
    n, h = 20, 1e-2
    times = np.arange(n + 1) * h
    # a ramp of the drive: every communication step changes the input (reinit path)
    inputs = (speed * np.minimum(1.0, times / 0.1))[:, None]
    ref, _ = simulate_fmu_driven(path, times, inputs)

    execution = CosimExecution.from_step_size(10_000_000)  # integer ns: 0.01 s
    index = execution.add_local_slave(
        CosimLocalSlave(fmu_path=str(path), instance_name=scene)
    )
    manipulator = CosimManipulator.create_override()
    observer = CosimObserver.create_last_value()
    execution.add_manipulator(manipulator)
    execution.add_observer(observer)
    assert execution.real_initial_value(index, vr[name], float(inputs[0, 0]))
    rows = []
    for j in range(n):
        manipulator.slave_real_values(index, [vr[name]], [float(inputs[j, 0])])
        assert execution.step()
        rows.append(observer.last_real_values(index, [vr[o] for o in outputs]))
    for i, o in enumerate(outputs):
        y = np.array([r[i] for r in rows])
        y_ref = np.asarray(ref[o][1:])
        # libcosim's clock is integer ns (1e7 ns * 1e-9 = 0.01 s up to round-off of
        # the time, which enters only the substep times): round-off only.
        assert np.max(np.abs(y - y_ref)) <= 1e-10 * max(
            np.max(np.abs(y_ref)), 1e-300
        ), o


def test_speed_jump_keeps_the_chain_at_rest_in_the_inertial_frame(
    scene_fmus: dict[str, Path],
) -> None:
    # The chain hangs at rest with the shaft still; the shaft jumps to 5 rad/s. The
    # reinit keeps the inertial velocity continuous (v_rel -= dw e_z x e), so over a
    # short time tau only the top (crank radius a = 0.01 m) moves and the free end
    # stays put: its inertial displacement is far below a w tau, the displacement the
    # free end would have if the chain were set co-rotating (v_rel = 0) instead.
    path = scene_fmus["helicoseir"]
    n, h = 5, 1e-2
    times = np.arange(n + 1) * h
    inputs = np.full((n + 1, 1), 5.0)
    inputs[0, 0] = 0.0
    result, _ = simulate_fmu_driven(path, times, inputs)
    x, y = result["free_end_x"], result["free_end_y"]
    moved = np.hypot(x[-1] - x[1], y[-1] - y[1])
    co_rotating = 0.01 * 5.0 * (times[-1] - times[1])  # a w tau = 2e-3 m
    assert moved < 1e-2 * co_rotating
    # the shaft angle integrates the held speed exactly: theta = w (t - h)
    np.testing.assert_allclose(
        result["shaft_angle"][1:], 5.0 * (times[1:] - h), rtol=1e-12, atol=1e-15
    )


@pytest.mark.slow
def test_torque_driven_shaft_accelerates_as_its_inertia_says(tmp_path: Path) -> None:
    # `--set torque_input=1` (build about 45 s of CPU, 2 elements). The chain hanging
    # straight has an inertia about the axis of order mu L a^2 = 1e-4 kg m2 and its
    # torque (~1e-7 N m here) is negligible against 0.01 N m, so omega = T t / J_s
    # (shaft inertia 0.05 kg m2) up to that ratio.
    path = tmp_path / "helicoseir_torque.fmu"
    assert fmu_main(["build", "helicoseir", "--set", "torque_input=1",
                     "--set", "n_elements=2", "-o", str(path)]) == 0
    md = fmpy.read_model_description(str(path))
    assert md.coSimulation.modelIdentifier == "helicoseir_torque"
    assert [v.name for v in md.modelVariables if v.causality == "input"] == [
        "drive_torque"
    ]
    assert fmpy.validation.validate_fmu(str(path)) == []
    result = fmpy.simulate_fmu(
        str(path), stop_time=0.05, output_interval=1e-2,
        start_values={"drive_torque": 0.01},
    )
    times = result["time"]
    np.testing.assert_allclose(
        result["shaft_speed"], 0.01 * times / 0.05, rtol=1e-3, atol=1e-12
    )
    assert np.all(result["shaft_torque"][1:] > 0)  # the crank pulls the chain along
    # the shaft angle integrates the speed of each substep: between the rectangle
    # sums of omega = T t / J_s over the substeps
    h = 1e-3
    upper = 0.01 / 0.05 * h * h * np.cumsum(np.arange(1, 51))[9::10]
    assert np.all(result["shaft_angle"][1:] <= upper * (1 + 1e-9))
    assert np.all(result["shaft_angle"][1:] >= 0.99 * upper)


def test_the_servo_carries_the_table_and_the_beam(
    scene_fmus: dict[str, Path],
) -> None:
    # At a held command the servo holds the table + beam weight: (0.1 kg + beam mass) g,
    # beam mass from the geometry rho pi/4 (d1^2 L1 + d2^2 L2); a few percent of
    # dynamic swing after 0.3 s; the table sits below the command by the weight over
    # the servo stiffness k = m_b (2 pi 50 Hz)^2 (static servo error).
    result = fmpy.simulate_fmu(
        str(scene_fmus["stepped_beam"]), stop_time=0.3, output_interval=1e-2,
        start_values={"base_displacement": 1e-3},
    )
    beam = 7850 * np.pi / 4 * (1.4e-3**2 * 0.2 + 0.6e-3**2 * 0.4)
    weight = (0.1 + beam) * 9.81
    np.testing.assert_allclose(result["base_force"][-1], weight, rtol=0.05)
    k = 0.1 * (2 * np.pi * 50) ** 2
    np.testing.assert_allclose(result["base_y"][-1], 1e-3 - weight / k, rtol=0.05)


def test_stepped_beam_fmi3_fmu_equals_the_fmi2_fmu_and_the_native_run(
    scene_fmus: dict[str, Path], tmp_path: Path
) -> None:
    path3 = tmp_path / "stepped_beam3.fmu"
    assert (
        fmu_main(["build", "stepped_beam", "--fmi-version", "3", "-o", str(path3)]) == 0
    )
    assert fmpy.validation.validate_fmu(str(path3)) == []
    times = np.arange(31) * 1e-2
    inputs = (1e-3 * np.minimum(1.0, times / 0.1))[:, None]  # a ramp: reinit each step
    r2, md = simulate_fmu_driven(scene_fmus["stepped_beam"], times, inputs)
    r3, _ = simulate_fmu_driven(path3, times, inputs)
    for v in md.modelVariables:
        if v.causality == "output":
            # the same C core and CasADi code behind another API: round-off at most
            scale = max(float(np.max(np.abs(r2[v.name]))), 1e-300)
            assert np.max(np.abs(r3[v.name] - r2[v.name])) <= 1e-14 * scale, v.name
    report = check_against_native(path3, stop_time=0.3, step=1e-2)
    assert report["problems"] == [] and report["fmi_version"] == "3.0"
    assert report["max_relative_difference"] < NATIVE_RTOL  # as for FMI 2.0 above


def test_stepped_beam_directional_derivatives_match_finite_differences(
    scene_fmus: dict[str, Path], tmp_path: Path
) -> None:
    # Outputs w.r.t. the input (the servo force feeds the commanded displacement
    # through: d base_force / d u = the servo stiffness) and w.r.t. every state,
    # CasADi forward mode in the FMU against central differences through fmpy (the
    # state perturbed in a serialized FMU state). Truncation ~ h^2 |y'''| and round-off
    # eps |y| / h at h = 1e-7 m: 1e-6 of the derivative's scale covers both.
    import struct

    from fmpy.fmi2 import FMU2Slave

    path = scene_fmus["stepped_beam"]
    md = fmpy.read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    outs = [vr[v.name] for v in md.modelVariables if v.causality == "output"]
    states = [v.name for v in md.modelVariables if v.name.startswith("state[")]
    u_vr = vr["base_displacement"]
    fmu = FMU2Slave(
        guid=md.guid,
        unzipDirectory=fmpy.extract(str(path), unzipdir=str(tmp_path / "u")),
        modelIdentifier=md.coSimulation.modelIdentifier,
        instanceName="derivatives",
    )
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        for k in range(20):  # a ramp of the base: a deformed, moving beam
            fmu.setReal([u_vr], [1e-3 * min(1.0, k / 10)])
            fmu.doStep(currentCommunicationPoint=k * 1e-2, communicationStepSize=1e-2)
        (u0,) = fmu.getReal([u_vr])
        h = 1e-7
        d = np.array(fmu.getDirectionalDerivative(outs, [u_vr], [1.0]))
        fd = []
        for sign in (1, -1):
            fmu.setReal([u_vr], [u0 + sign * h])
            fd.append(np.array(fmu.getReal(outs)))
        fmu.setReal([u_vr], [u0])
        assert d[-1] > 0  # the servo's stiffness: a nonzero feedthrough
        np.testing.assert_allclose(
            d, (fd[0] - fd[1]) / (2 * h), atol=1e-6 * max(abs(d))
        )
        x = np.array(fmu.getReal([vr[s] for s in states]))
        blob = bytes(fmu.serializeFMUstate(fmu.getFMUstate()))
        packed = struct.pack(f"<{x.size}d", *x)
        assert blob.count(packed) == 1  # the state array, found by its values
        jac = np.array(
            [fmu.getDirectionalDerivative(outs, [vr[s]], [1.0]) for s in states]
        ).T
        checked = [i for i in range(x.size) if np.any(jac[:, i] != 0.0)]
        assert len(checked) >= 3  # base, tip position (at least)
        for i in checked:
            fd = []
            for sign in (1, -1):
                xi = x.copy()
                xi[i] += sign * h
                state = fmu.deSerializeFMUstate(
                    blob.replace(packed, struct.pack(f"<{x.size}d", *xi))
                )
                fmu.setFMUstate(state)
                fmu.setReal([u_vr], [u0])  # outputs from the perturbed state
                fd.append(np.array(fmu.getReal(outs)))
            np.testing.assert_allclose(
                jac[:, i],
                (fd[0] - fd[1]) / (2 * h),
                atol=1e-6 * max(np.max(np.abs(jac[:, i])), 1.0),
                err_msg=states[i],
            )
    finally:
        fmu.freeInstance()
