"""Directional derivatives of the outputs w.r.t. inputs and states (FMI 2.0 and 3.0).

The FMU answers from CasADi's forward mode of its output function at the current state
(`fmu.codegen.output_forward_function`). References: closed-form derivatives of a toy
with direct feedthrough, y = (q f + sin v, f^2 + k q^2), and of the oscillator's spring
force k q + k3 q^3; central finite differences through fmpy (inputs perturbed with
setReal, states through a perturbed serialized FMU state), agreeing to the truncation
error delta^2 |y'''| / 6 ~ 1e-12 plus round-off eps |y| / delta ~ 1e-10.
"""

from __future__ import annotations

import struct
from pathlib import Path

import casadi as ca
import fmpy
import numpy as np
import pytest

from fmu.package import build_fmu
from fmu.step_model import Quantity, StepModel

H = 0.01
DELTA = 1e-6  # finite-difference step [N or m, m/s]: the values are O(0.1 .. 1)
FD_TOL = 1e-8  # see the module docstring: well above 1e-10, well below any O(1) error


def feedthrough_model() -> StepModel:
    """q'' = f - k q by symplectic Euler, outputs with direct feedthrough of f."""
    x, u, p = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("p", 1)
    t, h = ca.SX.sym("t"), ca.SX.sym("h")
    q, v, f, k = x[0], x[1], u[0], p[0]

    def outputs(q: ca.SX, v: ca.SX) -> ca.SX:
        return ca.vertcat(q * f + ca.sin(v), f**2 + k * q**2)

    v1 = v + h * (f - k * q)
    q1 = q + h * v1
    return StepModel(
        name="feedthrough",
        init_fn=ca.Function("init", [u, p, t], [ca.DM([0.3, 0.2])]),
        step_fn=ca.Function(
            "step", [x, u, p, t, h], [ca.vertcat(q1, v1), outputs(q1, v1), 0 * h]
        ),
        output_fn=ca.Function("output", [x, u, p, t], [outputs(q, v)]),
        inputs=(Quantity("force", "N", start=0.5),),
        parameters=(Quantity("k", "N/m", start=4.0),),
        outputs=(Quantity("y1"), Quantity("y2")),
        max_step=1e-3,
        newton_tolerance=1.0,  # explicit: res_norm is 0
        stop_time=1.0,
    )


@pytest.fixture(scope="module", params=[2, 3], ids=["fmi2", "fmi3"])
def slave(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory):
    """An initialized instance of the feedthrough FMU, advanced by 10 steps."""
    version = request.param
    d = tmp_path_factory.mktemp(f"ft{version}")
    path = build_fmu(feedthrough_model(), d / "feedthrough.fmu", fmi_version=version)
    yield _Slave(path, d, version)


class _Slave:
    """The calls of this test for either FMI version."""

    def __init__(self, path: Path, tmp: Path, version: int) -> None:
        md = fmpy.read_model_description(str(path))
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.version = version
        unzipped = fmpy.extract(str(path), unzipdir=str(tmp / "u"))
        kw = dict(
            guid=md.guid,
            unzipDirectory=unzipped,
            modelIdentifier="feedthrough",
            instanceName="d",
        )
        if version == 2:
            from fmpy.fmi2 import FMU2Slave

            self.fmu = FMU2Slave(**kw)
            self.fmu.instantiate()
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        else:
            from fmpy.fmi3 import FMU3Slave

            self.fmu = FMU3Slave(**kw)
            self.fmu.instantiate()
            self.fmu.enterInitializationMode(startTime=0.0)
        self.fmu.exitInitializationMode()
        for k in range(10):
            self.fmu.doStep(currentCommunicationPoint=k * H, communicationStepSize=H)

    def get(self, names: list[str]) -> np.ndarray:
        vrs = [self.vr[n] for n in names]
        get = self.fmu.getReal if self.version == 2 else self.fmu.getFloat64
        return np.array(get(vrs))

    def set(self, name: str, value: float) -> None:
        put = self.fmu.setReal if self.version == 2 else self.fmu.setFloat64
        put([self.vr[name]], [value])

    def derivative(self, unknowns: list[str], knowns: list[str], seed) -> np.ndarray:
        u = [self.vr[n] for n in unknowns]
        k = [self.vr[n] for n in knowns]
        return np.array(self.fmu.getDirectionalDerivative(u, k, list(seed)))

    def outputs_with_state(self, i: int, delta: float) -> np.ndarray:
        """The outputs at state x + delta e_i: through a perturbed serialized state."""
        fmu = self.fmu
        if self.version == 2:
            get_state, set_state = fmu.getFMUstate, fmu.setFMUstate
            ser, deser = fmu.serializeFMUstate, fmu.deSerializeFMUstate
        else:
            get_state, set_state = fmu.getFMUState, fmu.setFMUState
            ser, deser = fmu.serializeFMUState, fmu.deserializeFMUState
        x = self.get(["state[1]", "state[2]"])
        blob = bytes(ser(get_state()))
        packed = struct.pack("<2d", *x)
        assert blob.count(packed) == 1  # the state array, found by its values
        x_new = x.copy()
        x_new[i] += delta
        set_state(deser(blob.replace(packed, struct.pack("<2d", *x_new))))
        self.set("force", float(self.get(["force"])[0]))  # outputs from the new x
        y = self.get(["y1", "y2"])
        set_state(deser(blob))
        self.set("force", float(self.get(["force"])[0]))
        return y


def test_derivatives_wrt_the_input_are_the_closed_form_and_finite_differences(
    slave: _Slave,
) -> None:
    q, v = slave.get(["state[1]", "state[2]"])
    f, k = slave.get(["force", "k"])
    d = slave.derivative(["y1", "y2"], ["force"], [1.0])
    np.testing.assert_allclose(d, [q, 2 * f], rtol=1e-14, atol=1e-15)  # d/df of y
    y_plus, y_minus = [], []
    for sign, store in ((1, y_plus), (-1, y_minus)):
        slave.set("force", f + sign * DELTA)
        store.extend(slave.get(["y1", "y2"]))
    slave.set("force", f)
    fd = (np.array(y_plus) - np.array(y_minus)) / (2 * DELTA)
    np.testing.assert_allclose(d, fd, rtol=0, atol=FD_TOL)


def test_derivatives_wrt_the_states_are_the_closed_form_and_finite_differences(
    slave: _Slave,
) -> None:
    q, v = slave.get(["state[1]", "state[2]"])
    f, k = slave.get(["force", "k"])
    closed_form = np.array([[f, np.cos(v)], [2 * k * q, 0.0]])  # d(y1, y2)/d(q, v)
    for i, name in enumerate(["state[1]", "state[2]"]):
        d = slave.derivative(["y1", "y2"], [name], [1.0])
        np.testing.assert_allclose(d, closed_form[:, i], rtol=1e-14, atol=1e-15)
        fd = (
            slave.outputs_with_state(i, DELTA) - slave.outputs_with_state(i, -DELTA)
        ) / (2 * DELTA)
        np.testing.assert_allclose(d, fd, rtol=0, atol=FD_TOL)
    # a seed over several knowns is the linear combination (directional derivative)
    seed = [0.5, -2.0, 3.0]
    d = slave.derivative(["y2", "y1"], ["force", "state[1]", "state[2]"], seed)
    dy_df = np.array([q, 2 * f])
    expected = seed[0] * dy_df + closed_form @ np.array(seed[1:])
    np.testing.assert_allclose(d, expected[::-1], rtol=1e-14, atol=1e-15)


def test_the_oscillator_spring_force_derivative_is_k_plus_3_k3_q2(
    oscillator_fmu3: Path, tmp_path: Path
) -> None:
    from fmpy.fmi3 import FMU3Slave

    md = fmpy.read_model_description(str(oscillator_fmu3))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu = FMU3Slave(
        guid=md.guid,
        unzipDirectory=fmpy.extract(str(oscillator_fmu3), unzipdir=str(tmp_path / "o")),
        modelIdentifier="oscillator",
        instanceName="osc",
    )
    fmu.instantiate()
    try:
        fmu.enterInitializationMode(startTime=0.0)
        fmu.setFloat64([vr["cubic_stiffness"]], [50.0])
        # in initialization mode the state is init's: q = q0 = 0.1 m
        k, k3 = fmu.getFloat64([vr["stiffness"], vr["cubic_stiffness"]])
        d0 = fmu.getDirectionalDerivative([vr["spring_force"]], [vr["state[1]"]], [1.0])
        assert d0[0] == pytest.approx(k + 3 * k3 * 0.1**2, rel=1e-14)
        fmu.exitInitializationMode()
        for j in range(30):
            fmu.doStep(currentCommunicationPoint=j * H, communicationStepSize=H)
        (q,) = fmu.getFloat64([vr["state[1]"]])
        d = fmu.getDirectionalDerivative(
            [vr["spring_force"], vr["position"]],
            [vr["state[1]"], vr["force"]],
            [1.0, 1.0],
        )
        # spring force k q + k3 q^3; position is q itself; no feedthrough of the force
        np.testing.assert_allclose(d, [k + 3 * k3 * q**2, 1.0], rtol=1e-14)
    finally:
        fmu.freeInstance()
