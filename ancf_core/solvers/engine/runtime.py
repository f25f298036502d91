"""Run the compiled engine from Python: ctypes binding with preallocated buffers.

This module owns the loaded engine library of one system (``Engine``): its memory, the
Newton options written into it, single steps and runs of many fixed steps, and the
work counters it reports. It does not build the library (``build.py``) nor decide step
sizes (the integrator ``integrator.py`` does).
"""

from __future__ import annotations

import ctypes
import time
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ancf_core.solvers.engine.build import (
    BandLayout,
    EngineLibrary,
    band_layout,
    build_engine_functions,
    compile_engine,
    engine_source,
)
from ancf_core.solvers.integrators.alpha_scheme import AlphaScheme
from ancf_core.solvers.newton import NewtonOptions

__all__ = ["Engine", "EngineInfo", "ENGINE_STATUS", "build_engine"]

#: Return codes of eng_step (engine.c).
ENGINE_STATUS = {
    0: "ok",
    1: "Newton did not converge",
    2: "non-finite residual, increment or matrix",
    3: "singular iteration matrix",
    4: "evaluation of a generated Function failed",
}

_LL, _D = ctypes.c_longlong, ctypes.c_double


class EngineInfo(ctypes.Structure):
    """Mirror of engine.c's EngineInfo (all members 8 bytes: no padding)."""

    _fields_ = [
        *((name, _LL) for name in ("n", "np", "nnz", "kl", "ku", "ldab",
                                     "max_iterations", "modified")),
        *((name, _D) for name in ("increment_rtol", "increment_atol", "residual_rtol",
                                    "contraction_limit")),
        *((name, _LL) for name in ("steps", "newton_iterations", "rhs_evaluations",
                                     "jacobian_evaluations", "factorizations",
                                     "failed_steps")),
        *((name, _D) for name in ("last_res", "last_inc", "last_scale")),
        ("last_iterations", _LL),
        ("have_lu", _LL),
        ("lu_h", _D),
        ("s_max", _D),
    ]


def _ptr(a: np.ndarray) -> int:
    return a.ctypes.data


class Engine:
    """The compiled engine of one system: x = [q, v, a, abar] (4n) steps in C.

    Build with :func:`build_engine`. ``step`` and ``run`` never modify their input
    state on failure.
    """

    def __init__(self, library: EngineLibrary, layout: BandLayout, n: int,
                 params: NDArray[np.float64], mass_values: NDArray[np.float64],
                 setup_time: float) -> None:
        self.library = library
        self.layout = layout
        self.n = n
        self.setup_time = setup_time
        self.tangent_cost_ratio = float("nan")
        lib = ctypes.CDLL(str(library.path))
        self._lib = lib
        vp = ctypes.c_void_p
        lib.eng_size.restype = _LL
        lib.eng_size.argtypes = [_LL] * 5
        lib.eng_init.restype = vp
        lib.eng_init.argtypes = [vp, _LL, _LL, _LL, _LL, _LL, vp, vp, vp, vp, vp, vp]
        lib.eng_info.restype = ctypes.POINTER(EngineInfo)
        lib.eng_info.argtypes = [vp]
        lib.eng_step.restype = ctypes.c_int
        lib.eng_step.argtypes = [vp, vp, _D, _D, vp, vp]
        lib.eng_run.restype = _LL
        lib.eng_run.argtypes = [vp, vp, _D, _D, _LL, vp, vp, ctypes.POINTER(ctypes.c_int)]
        lib.eng_set_parameters.argtypes = [vp, vp]
        lib.eng_invalidate.argtypes = [vp]
        self._perm = np.ascontiguousarray(layout.perm, dtype=np.int64)
        self._bandpos = np.ascontiguousarray(layout.bandpos, dtype=np.int64)
        self._colind = np.ascontiguousarray(layout.colind, dtype=np.int64)
        self._row = np.ascontiguousarray(layout.row, dtype=np.int64)
        p = np.ascontiguousarray(params, dtype=float)
        self.n_p = p.size
        self._mval = np.ascontiguousarray(mass_values, dtype=float)
        if self._mval.shape != (layout.nnz,):
            raise ValueError(f"mass values of shape {self._mval.shape}, expected "
                             f"({layout.nnz},)")
        size = lib.eng_size(n, p.size, layout.nnz, layout.kl, layout.ku)
        self._mem = np.zeros(size // 8 + 2, dtype=np.float64)
        self._handle = lib.eng_init(_ptr(self._mem), n, p.size, layout.nnz, layout.kl,
                                    layout.ku, _ptr(self._perm), _ptr(self._bandpos),
                                    _ptr(self._colind), _ptr(self._row),
                                    _ptr(p) if p.size else None, _ptr(self._mval))
        self.info = lib.eng_info(self._handle).contents
        self._err = np.zeros(n)
        self._xn = np.zeros(4 * n)
        self._scratch = np.zeros(5 * n)
        self._status = ctypes.c_int(0)
        self._step = lib.eng_step
        self._run = lib.eng_run

    @property
    def handle(self) -> int:
        """Return the address of the C Engine (for C code of the same library)."""
        return int(self._handle)

    @property
    def cdll(self) -> ctypes.CDLL:
        """Return the loaded library (its other symbols, e.g. sensitivity.c's)."""
        return self._lib

    def configure(self, newton: NewtonOptions) -> None:
        """Write the Newton options the engine reads into it.

        The engine's residual test is relative only (residual_rtol times the forces at
        the predictor), so ``newton.residual_atol`` must be 0; ``divergence_factor``
        (the continuation corrector's) is not read.
        """
        if not isinstance(newton, NewtonOptions):
            raise TypeError(f"newton={newton!r} must be a NewtonOptions")
        if newton.residual_atol != 0:
            raise ValueError(
                f"newton.residual_atol={newton.residual_atol!r}: the compiled engine "
                "has no absolute residual tolerance (must be 0)"
            )
        info = self.info
        info.max_iterations = int(newton.max_iterations)
        info.increment_rtol = float(newton.increment_rtol)
        info.increment_atol = float(newton.increment_atol)
        info.residual_rtol = float(newton.residual_rtol)
        info.modified = int(bool(newton.modified))
        info.contraction_limit = float(newton.contraction_limit)

    def set_parameters(self, params: NDArray[np.float64]) -> None:
        """Replace the parameter vector p (invalidates the factorization)."""
        p = np.ascontiguousarray(params, dtype=float)
        if p.shape != (self.n_p,):
            raise ValueError(f"parameters of shape {p.shape}, expected ({self.n_p},)")
        self._lib.eng_set_parameters(self._handle, _ptr(p))

    def invalidate(self) -> None:
        """Drop the kept factorization (the next step refreshes it)."""
        self._lib.eng_invalidate(self._handle)

    def step(self, x: NDArray[np.float64], t: float, h: float
             ) -> tuple[int, NDArray[np.float64], NDArray[np.float64]]:
        """Take one step; return (code, x_next, local error e) (views, copy to keep)."""
        code = self._step(self._handle, x.ctypes.data, t, h, self._xn.ctypes.data,
                          self._err.ctypes.data)
        return code, self._xn, self._err

    def run(self, x: NDArray[np.float64], t: float, h: float, n_steps: int,
            hist: NDArray[np.float64] | None = None) -> tuple[int, int]:
        """Take up to n_steps fixed steps in C, in place on x; return (taken, code).

        ``hist`` (n_steps, 4n) receives the state after every step.
        """
        taken = self._run(self._handle, x.ctypes.data, t, h, n_steps,
                          None if hist is None else hist.ctypes.data,
                          self._scratch.ctypes.data, ctypes.byref(self._status))
        return int(taken), int(self._status.value)

    def counters(self) -> dict[str, int]:
        """Return the cumulative work counters."""
        i = self.info
        return {"steps": i.steps, "newton_iterations": i.newton_iterations,
                "rhs_evaluations": i.rhs_evaluations,
                "jacobian_evaluations": i.jacobian_evaluations,
                "factorizations": i.factorizations, "failed_steps": i.failed_steps}

    def describe_failure(self, code: int, t: float, h: float) -> str:
        """Return a one-line message for a failed step at t [s] of size h [s]."""
        i = self.info
        return (f"Newton did not converge at t = {t + h:.10g} s (h = {h:.3g} s): "
                f"{ENGINE_STATUS.get(code, f'code {code}')}; residual {i.last_res:.3g} "
                f"(scale {i.last_scale:.3g}), last increment {i.last_inc:.3g}")




def build_engine(system, scheme: AlphaScheme, *, element_tangent: str = "auto",
                 cache_dir: Path | None = None) -> Engine | None:
    """Return the compiled engine of ``system`` for ``scheme``; None without a compiler.

    The generated C is keyed by its content hash on disk, so a second process with the
    same model loads the library without compiling.
    """
    t0 = time.perf_counter()
    fns = build_engine_functions(system, scheme, element_tangent)
    layout = band_layout(fns.pattern)
    source = engine_source(fns)
    setup = time.perf_counter() - t0
    lib = compile_engine(source, cache_dir)
    if lib is None:
        return None
    engine = Engine(lib, layout, fns.n, system.parameter_vector(), fns.mass_values, setup)
    engine.tangent_cost_ratio = _tangent_cost_ratio(lib.path, fns, system)
    return engine


def _tangent_cost_ratio(path: Path, fns, system) -> float:
    """Return CPU(tangent evaluation) / CPU(residual evaluation) of the compiled library.

    Measured on the reference state through CasADi's external interface (best of
    several calls each; the call overhead of ~10 us counts on both sides, so the ratio
    is a lower bound for small models). Used to choose how slow a contraction is
    tolerated before the tangent is evaluated again.
    """
    import casadi as ca

    res = ca.external("eng_res", str(path))
    mat = ca.external("eng_mat", str(path))
    q, v = system.initial_state()
    p = system.parameter_vector()

    def best(call, reps: int) -> float:
        out = np.inf
        for _ in range(reps):
            t0 = time.process_time()
            call()
            out = min(out, time.process_time() - t0)
        return out

    t_res = best(lambda: res(q, v, 0.0, p), 7)
    t_mat = best(lambda: mat(q, v, 0.0, p), 3)
    return float(t_mat / max(t_res, 1e-7))
