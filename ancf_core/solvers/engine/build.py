"""Build the compiled engine of a ``MechanicalSystem``: generated Functions, ordering, C.

This module owns the translation of a model plus the one generalized-alpha scheme
(``alpha_scheme.AlphaScheme``) into the five CasADi Functions that ``engine.c`` drives,
the bandwidth-reducing ordering of the iteration matrix and the C source of one shared
library (generated code followed by ``engine.c``). It does not run steps
(``runtime.py``) and does not know FMI (``fmu`` reuses the same source).
"""

from __future__ import annotations

import os
import resource
import tempfile
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.sparse.csgraph import reverse_cuthill_mckee

from ancf_core.solvers.integrators.alpha_scheme import AlphaScheme

__all__ = ["EngineFunctions", "EngineLibrary", "build_engine_functions",
           "band_layout", "engine_source", "compile_engine"]

def _cpu_tag() -> str:
    """Return a short hash of this machine's CPU model and flags (the cache key of
    -march=native code: a library built for one CPU is never loaded on another)."""
    import hashlib
    import platform

    text = platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            text += "".join(ln for ln in f if ln.startswith(("model name", "flags")))
    except OSError:
        pass
    return hashlib.sha256(text.encode()).hexdigest()[:12]


#: The engine is compiled for the machine it runs on (its cache is the user's):
#: -O3 -march=native measured 8 % faster per step than -O2 on the 64-element pendulum
#: (interleaved runs, one session); the CPU tag keys the cache. The FMU, which must run
#: elsewhere, compiles the same source with portable flags.
ENGINE_CFLAGS = ("-O3", "-march=native", f"-DANCF_CPU_{_cpu_tag()}", "-shared", "-fPIC",
                 "-fvisibility=default")

#: Sources above LARGE_SOURCE bytes compile at -O1: the 12-element helicoseir engine
#: (2.9 MB of C) took 17.7 s of gcc CPU at -O1 against 29.8 s at -O3 and runs 47
#: instead of 38 us per step (measured, one session): the cold start stays under 30 s.
LARGE_SOURCE = 2_000_000
ENGINE_CFLAGS_LARGE = ("-O1", *ENGINE_CFLAGS[1:])


@dataclass(frozen=True)
class EngineFunctions:
    """The generated Functions of one system and scheme (see engine.c's header)."""

    predict: ca.Function
    coef: ca.Function
    res: ca.Function
    mat: ca.Function
    finish: ca.Function
    n: int
    n_p: int
    pattern: ca.Sparsity  # of S = c_a M + c_v C + K
    mass_values: NDArray[np.float64]  # M on that pattern (CCS order)

    def all(self) -> list[ca.Function]:
        return [self.predict, self.coef, self.res, self.mat, self.finish]


def _to_dm(A: sp.spmatrix) -> ca.DM:
    A = sp.csc_matrix(A, dtype=float)
    A.sort_indices()
    sparsity = ca.Sparsity(A.shape[0], A.shape[1], A.indptr.tolist(), A.indices.tolist())
    return ca.DM(sparsity, A.data.tolist())


def build_engine_functions(
    system, scheme: AlphaScheme, element_tangent: str = "auto"
) -> EngineFunctions:
    """Return the engine Functions of ``system`` (a MechanicalSystem) for ``scheme``.

    The iteration matrix comes from ``system.tangent_function(element_tangent)`` where
    the system has one (``Model``), else from AD of ``force_function``.
    """
    f_fn = system.force_function()
    n = int(system.n_dof)
    n_p = int(f_fn.sparsity_in(3).numel())
    M = _to_dm(system.mass_matrix())
    q1, v1, a1 = (ca.MX.sym(s, n) for s in ("q1", "v1", "a1"))
    t1 = ca.MX.sym("t1")
    p = ca.MX.sym("p", n_p)
    # the residual M a1 - f is formed in engine.c (M's values are data there)
    res = ca.Function("eng_res", [q1, v1, t1, p], [f_fn(q1, v1, t1, p)],
                      ["q1", "v1", "t1", "p"], ["f"])
    tangent = getattr(system, "tangent_function", None)
    if callable(tangent):
        K, C = tangent(element_tangent)(q1, v1, t1, p)
    else:
        f = f_fn(q1, v1, t1, p)
        K, C = -ca.jacobian(f, q1), -ca.jacobian(f, v1)
    c_a, c_v = ca.MX.sym("c_a"), ca.MX.sym("c_v")
    # the structural pattern of S; K and C are output on it, M's values are data
    pattern = (c_a * M + c_v * C + K).sparsity()
    mass_values = np.asarray(ca.DM(ca.project(M, pattern)).nonzeros(), dtype=float)
    mat = ca.Function("eng_mat", [q1, v1, t1, p],
                      [ca.project(K, pattern), ca.project(C, pattern)],
                      ["q1", "v1", "t1", "p"], ["K", "C"])
    x = ca.MX.sym("x", 4 * n)
    h = ca.MX.sym("h")
    q, v, a, abar = (x[i * n:(i + 1) * n] for i in range(4))
    qp, vp, _ = scheme.predict(q, v, a, abar, h, a)
    predict = ca.Function("eng_predict", [x, h], [qp, vp, a], ["x", "h"],
                          ["q1", "v1", "a1"])
    ca_h, cv_h = scheme.iteration_coefficients(h)
    coef = ca.Function("eng_coef", [h], [ca_h, cv_h], ["h"], ["c_a", "c_v"])
    x_next = ca.vertcat(q1, v1, a1, scheme.abar_next(a, abar, a1))
    finish = ca.Function("eng_finish", [x, q1, v1, a1, h],
                         [x_next, scheme.local_error(h, a, a1)],
                         ["x", "q1", "v1", "a1", "h"], ["x_next", "e"])
    return EngineFunctions(predict, coef, res, mat, finish, n, n_p, pattern, mass_values)


@dataclass(frozen=True)
class BandLayout:
    """Ordering and band storage of the iteration matrix.

    perm : (n,) int64 -- new -> old index (reverse Cuthill-McKee)
    bandpos : (nnz,) int64 -- index of each structural nonzero of S (CCS order) in the
        LAPACK band storage of the permuted matrix
    kl, ku : int -- lower and upper bandwidth of the permuted matrix
    nnz : int -- structural nonzeros of S
    colind, row : (n + 1,), (nnz,) int64 -- the CCS pattern of S (original order)
    """

    perm: NDArray[np.int64]
    bandpos: NDArray[np.int64]
    kl: int
    ku: int
    nnz: int
    colind: NDArray[np.int64]
    row: NDArray[np.int64]


def band_layout(sparsity: ca.Sparsity) -> BandLayout:
    """Return the bandwidth-reducing ordering and band positions of a sparsity."""
    n = sparsity.size1()
    rows = np.asarray(sparsity.row(), dtype=np.int64)
    colind = np.asarray(sparsity.colind(), dtype=np.int64)
    cols = np.repeat(np.arange(n, dtype=np.int64), np.diff(colind))
    A = sp.csr_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
    sym = (A + A.T + sp.eye(n)).tocsr()
    perm = np.asarray(reverse_cuthill_mckee(sym, symmetric_mode=True), dtype=np.int64)
    pinv = np.empty(n, dtype=np.int64)
    pinv[perm] = np.arange(n)
    i, j = pinv[rows], pinv[cols]
    kl = int(max(0, (i - j).max(initial=0)))
    ku = int(max(0, (j - i).max(initial=0)))
    ldab = 2 * kl + ku + 1
    bandpos = (kl + ku + i - j + j * ldab).astype(np.int64)
    return BandLayout(perm, bandpos, kl, ku, int(rows.size), colind, rows)


def engine_source(fns: EngineFunctions, extra_functions: tuple[ca.Function, ...] = (),
                  extra_c: bytes = b"") -> bytes:
    """Return the C of one library: the generated Functions followed by engine.c.

    ``extra_functions`` are generated with the engine's own (e.g. the sensitivity
    Functions of ``flow.py``) and ``extra_c`` is appended after engine.c, so that it
    can use the Engine struct and its factorization.
    """
    gen = ca.CodeGenerator("eng_gen.c", {"with_header": False, "casadi_int": "long long"})
    for fn in (*fns.all(), *extra_functions):
        gen.add(fn)
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            gen.generate()
        finally:
            os.chdir(cwd)
        generated = (Path(tmp) / "eng_gen.c").read_bytes()
    if b"#error" in generated:
        raise RuntimeError("engine: generated C contains #error (not code-generable)")
    engine = resources.files("ancf_core.solvers.engine").joinpath("engine.c").read_bytes()
    return generated + b"\n/* ---- engine.c ---- */\n" + engine + extra_c


@dataclass(frozen=True)
class EngineLibrary:
    """A compiled engine library on disk and what it cost to get it.

    path : Path -- the shared library
    cached : bool -- taken from the cache (no compiler run)
    compile_wall, compile_cpu : float -- wall and CPU time of the C compiler [s]
        (CPU of the child process, 0 when cached)
    c_bytes : int -- size of the C source [B]
    """

    path: Path
    cached: bool
    compile_wall: float
    compile_cpu: float
    c_bytes: int


def compile_engine(source: bytes, cache_dir: Path | None = None) -> EngineLibrary | None:
    """Compile ``source`` to a cached, verified shared library; None without a compiler.

    The cache, its verification and the compiler call are ``ancf_core.compile``'s
    (``compile_c_sources``); this adds the cost record: the compiler's wall and CPU
    time, the CPU of the child process included (RUSAGE_CHILDREN), 0 when cached.
    """
    from ancf_core.compile import compile_c_sources

    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    flags = ENGINE_CFLAGS if len(source) <= LARGE_SOURCE else ENGINE_CFLAGS_LARGE
    path = compile_c_sources("engine", {"engine.c": source}, lambda lib: lib,
                             cache_dir=cache_dir, flags=flags)
    wall = time.perf_counter() - w0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    if path is None:
        return None
    cached = cpu == 0.0
    return EngineLibrary(Path(path), cached, 0.0 if cached else wall, cpu, len(source))
