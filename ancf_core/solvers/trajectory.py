"""What a run of the time driver returns: ``StepRecord``, ``RunStats``, ``Trajectory``.

This module owns the records of a run (one per recorded point), its statistics and the
collected result with its status. It does not run anything (``ancf_core.solvers.
simulate`` does) nor build xarray Datasets (the scene layer does, from
``Trajectory.attrs()``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ancf_core.solvers.integrators.base import WorkCounters

__all__ = ["RunStats", "Status", "StepRecord", "Trajectory"]

Status = Literal["completed", "failed", "interrupted"]


@dataclass(frozen=True)
class StepRecord:
    """One recorded point of a run.

    Attributes
    ----------
    t : float -- time [s]
    q, v, a : (n,) ndarray -- coordinates, rates, accelerations (copies)
    counters : WorkCounters -- cumulative work up to this point
    """

    t: float
    q: NDArray[np.float64]
    v: NDArray[np.float64]
    a: NDArray[np.float64]
    counters: WorkCounters


@dataclass(frozen=True)
class RunStats:
    """Statistics of a run: work counters plus wall and CPU time [s].

    ``wall_time`` and ``cpu_time`` are those of the solve (the steps) alone;
    ``setup_time`` / ``setup_cpu_time`` those of the integrator's ``init`` (building
    Functions, loading or compiling code), of which ``compile_time`` is the C
    compiler's wall time and ``compile_cpu_time`` its CPU (a child process, so not in
    ``setup_cpu_time``); 0 when the library came from the cache or nothing compiles.
    """

    steps: int
    rejected_steps: int
    newton_iterations: int
    rhs_evaluations: int
    jacobian_evaluations: int
    factorizations: int
    wall_time: float
    cpu_time: float
    setup_time: float = 0.0
    setup_cpu_time: float = 0.0
    compile_time: float = 0.0
    compile_cpu_time: float = 0.0


@dataclass(frozen=True)
class Trajectory:
    """Result of ``simulate``: recorded states, statistics and status.

    Attributes
    ----------
    t : (N,) ndarray -- recorded times [s], first the initial time
    q, v, a : (N, n) ndarray -- coordinates, rates and accelerations at ``t``
    stats : RunStats
    status : {'completed', 'failed', 'interrupted'}
    message : str -- empty when completed; the failure (naming its time) otherwise
    integrator : dict -- integrator name and options (``AbstractIntegrator.describe``)
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    v: NDArray[np.float64]
    a: NDArray[np.float64]
    stats: RunStats
    status: Status
    message: str
    integrator: dict[str, Any]

    def attrs(self) -> dict[str, Any]:
        """Return status, message, statistics and integrator options as flat attrs."""
        out: dict[str, Any] = {"status": self.status, "message": self.message}
        out.update(asdict(self.stats))
        out.update(self.integrator)
        return out
