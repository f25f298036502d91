"""Fixtures of the FMU tests: the toy step models, their FMUs, a low-level slave.

The FMUs are built once per session (about 1 s each) into a pytest temporary directory.
"""

from __future__ import annotations

import ctypes
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import fmpy
import pytest
from fmpy import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from fmu.package import build_fmu
from fmu.scenes import oscillator_step_model
from fmu.step_model import StepModel

# Newton iterations of the "weak Newton" toy: with 2 iterations, cubic_stiffness 1e7
# N/m3 and
# q0 = 0.5 m a substep of 1 ms misses the tolerance but halved substeps succeed, and
# cubic_stiffness 1e9 N/m3 fails persistently (found by the in-process reference, which
# the
# tests compare the FMU with).
WEAK_NEWTON_ITERATIONS = 2


@pytest.fixture(scope="session")
def oscillator_model() -> StepModel:
    return oscillator_step_model()


@pytest.fixture(scope="session")
def weak_newton_model() -> StepModel:
    return oscillator_step_model(newton_iterations=WEAK_NEWTON_ITERATIONS)


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="session")
def oscillator_fmu(oscillator_model: StepModel, fmu_dir: Path) -> Path:
    return build_fmu(oscillator_model, fmu_dir / "oscillator.fmu")


@pytest.fixture(scope="session")
def weak_newton_fmu(weak_newton_model: StepModel, fmu_dir: Path) -> Path:
    return build_fmu(weak_newton_model, fmu_dir / "oscillator_weak.fmu")


@pytest.fixture(scope="session")
def oscillator_fmu3(oscillator_model: StepModel, fmu_dir: Path) -> Path:
    return build_fmu(oscillator_model, fmu_dir / "oscillator3.fmu", fmi_version=3)


@pytest.fixture(scope="session")
def weak_newton_fmu3(weak_newton_model: StepModel, fmu_dir: Path) -> Path:
    return build_fmu(weak_newton_model, fmu_dir / "oscillator_weak3.fmu", fmi_version=3)


@dataclass
class SlaveFactory:
    """Instantiate FMU2Slaves of one extracted FMU; a logger records messages."""

    unzip_dir: str
    model_description: object
    messages: list[tuple[str, int, str, str]] = field(default_factory=list)
    slaves: list[FMU2Slave] = field(default_factory=list)

    def __post_init__(self) -> None:
        def log(
            env: object, name: bytes, status: int, category: bytes, message: bytes
        ) -> None:
            self.messages.append(
                (name.decode(), status, category.decode(), message.decode())
            )

        self._logger = fmi2CallbackLoggerTYPE(log)  # keep the ctypes callback alive
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = self._logger
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.vr = {
            v.name: v.valueReference for v in self.model_description.modelVariables
        }

    def new(
        self,
        name: str = "instance",
        *,
        initialize: bool = True,
        start_values: dict[str, float] | None = None,
    ) -> FMU2Slave:
        md = self.model_description
        slave = FMU2Slave(
            guid=md.guid,
            unzipDirectory=self.unzip_dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        slave.instantiate(callbacks=self.callbacks, loggingOn=True)
        self.slaves.append(slave)
        if initialize:
            slave.setupExperiment(startTime=0.0, stopTime=10.0)
            slave.enterInitializationMode()
            for key, value in (start_values or {}).items():
                slave.setReal([self.vr[key]], [value])
            slave.exitInitializationMode()
        return slave

    def get(self, slave: FMU2Slave, names: list[str]) -> list[float]:
        return slave.getReal([self.vr[n] for n in names])

    def errors(self) -> list[str]:
        return [m for _, status, _, m in self.messages if status >= 3]

    def close(self) -> None:
        for slave in self.slaves:
            try:
                slave.fmi2FreeInstance(slave.component)
            except Exception:  # noqa: BLE001 - best effort cleanup
                pass
        self.slaves.clear()


def _factory(path: Path, tmp_path: Path) -> SlaveFactory:
    unzip_dir = fmpy.extract(str(path), unzipdir=str(tmp_path / path.stem))
    return SlaveFactory(unzip_dir, fmpy.read_model_description(str(path)))


@pytest.fixture
def slaves(oscillator_fmu: Path, tmp_path: Path) -> Iterator[SlaveFactory]:
    factory = _factory(oscillator_fmu, tmp_path)
    yield factory
    factory.close()


@pytest.fixture
def weak_slaves(weak_newton_fmu: Path, tmp_path: Path) -> Iterator[SlaveFactory]:
    factory = _factory(weak_newton_fmu, tmp_path)
    yield factory
    factory.close()


@pytest.fixture
def status_of() -> Callable[..., int]:
    """Call a low-level fmi2 function and return its status instead of raising."""
    from fmpy.fmi1 import FMICallException

    def call(fn: Callable[..., int], *args: object) -> int:
        try:
            return int(fn(*args))
        except FMICallException as exc:
            return int(exc.status)

    return call


__all__ = ["SlaveFactory", "ctypes"]
