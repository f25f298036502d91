"""Build the compiled engine of a ``MechanicalSystem``: generated Functions, ordering, C.

This module owns the translation of a model plus the one generalized-alpha scheme
(``alpha_scheme.AlphaScheme``) into the five CasADi Functions that ``engine.c`` drives,
the bandwidth-reducing ordering of the iteration matrix and the C source of one shared
library (generated code followed by ``engine.c``). It does not run steps
(``runtime.py``) and does not know FMI (``fmu`` reuses the same source).
"""

from __future__ import annotations

import hashlib
import logging
import os
import resource
import shutil
import subprocess
import sys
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

log = logging.getLogger(__name__)

ENGINE_CFLAGS = ("-O2", "-shared", "-fPIC", "-fvisibility=default")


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
    Ma = ca.mtimes(M, a1)
    res = ca.Function("eng_res", [q1, v1, a1, t1, p], [Ma - f_fn(q1, v1, t1, p), Ma],
                      ["q1", "v1", "a1", "t1", "p"], ["r", "Ma"])
    tangent = getattr(system, "tangent_function", None)
    if callable(tangent):
        K, C = tangent(element_tangent)(q1, v1, t1, p)
    else:
        f = f_fn(q1, v1, t1, p)
        K, C = -ca.jacobian(f, q1), -ca.jacobian(f, v1)
    c_a, c_v, c_k = ca.MX.sym("c_a"), ca.MX.sym("c_v"), ca.MX.sym("c_k")
    S = c_a * M + c_v * C + c_k * K
    mat = ca.Function("eng_mat", [q1, v1, t1, p, c_a, c_v, c_k], [S],
                      ["q1", "v1", "t1", "p", "c_a", "c_v", "c_k"], ["S"])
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
    return EngineFunctions(predict, coef, res, mat, finish, n, n_p)


@dataclass(frozen=True)
class BandLayout:
    """Ordering and band storage of the iteration matrix.

    perm : (n,) int64 -- new -> old index (reverse Cuthill-McKee)
    bandpos : (nnz,) int64 -- index of each structural nonzero of S (CCS order) in the
        LAPACK band storage of the permuted matrix
    kl, ku : int -- lower and upper bandwidth of the permuted matrix
    nnz : int -- structural nonzeros of S
    """

    perm: NDArray[np.int64]
    bandpos: NDArray[np.int64]
    kl: int
    ku: int
    nnz: int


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
    return BandLayout(perm, bandpos, kl, ku, int(rows.size))


def engine_source(fns: EngineFunctions) -> bytes:
    """Return the C of one library: the generated Functions followed by engine.c."""
    gen = ca.CodeGenerator("eng_gen.c", {"with_header": False, "casadi_int": "long long"})
    for fn in fns.all():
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
    return generated + b"\n/* ---- engine.c ---- */\n" + engine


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


def _find_compiler() -> str | None:
    for cc in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if cc and shutil.which(cc):
            return cc
    return None


def compile_engine(source: bytes, cache_dir: Path | None = None,
                   announce: bool = True) -> EngineLibrary | None:
    """Compile ``source`` to a cached shared library; None without a C compiler.

    The library is keyed by the SHA-256 of source and flags; a cached library is used
    only if its recorded hash (``.sha256`` beside it) matches its bytes, else rebuilt.
    Compiling takes more than a second for large models: it is announced on stderr with
    the size of the C.
    """
    from ancf_core.compile import default_cache_dir

    cc = _find_compiler()
    if cc is None:
        return None
    digest = hashlib.sha256(source + " ".join(ENGINE_CFLAGS).encode()).hexdigest()[:24]
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    try:
        cache.mkdir(parents=True, exist_ok=True)
        probe = cache / f".probe.{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        log.warning("kernel cache %s unusable (%s); compiling into a temporary directory",
                    cache, exc)
        cache = Path(tempfile.mkdtemp(prefix="ancfkit-engine-"))
    lib = cache / f"engine_{digest}.so"
    stamp = lib.with_suffix(".sha256")
    if lib.exists() and stamp.exists():
        try:
            ok = hashlib.sha256(lib.read_bytes()).hexdigest() == stamp.read_text().strip()
        except OSError:
            ok = False
        if ok:
            return EngineLibrary(lib, True, 0.0, 0.0, len(source))
        log.warning("engine library %s does not match its recorded hash: rebuilding", lib)
    src = cache / f"engine_{digest}.{os.getpid()}.c"
    src.write_bytes(source)
    tmp_lib = cache / f"engine_{digest}.{os.getpid()}.so.tmp"
    if announce:
        print(f"ancf: compiling the engine ({len(source) / 1e6:.1f} MB of C) ...",
              file=sys.stderr, flush=True)
    ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    proc = subprocess.run([cc, *ENGINE_CFLAGS, str(src), "-o", str(tmp_lib), "-lm"],
                          capture_output=True, text=True)
    wall = time.perf_counter() - w0
    ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (ru1.ru_utime - ru0.ru_utime) + (ru1.ru_stime - ru0.ru_stime)
    src.unlink(missing_ok=True)
    if proc.returncode != 0:
        tmp_lib.unlink(missing_ok=True)
        raise RuntimeError(f"engine: C compilation failed: {proc.stderr.strip()[:400]}")
    if announce:
        print(f"ancf: compiled in {wall:.1f} s", file=sys.stderr, flush=True)
    stamp_tmp = stamp.with_suffix(f".{os.getpid()}.tmp")
    stamp_tmp.write_text(hashlib.sha256(tmp_lib.read_bytes()).hexdigest())
    os.replace(tmp_lib, lib)
    os.replace(stamp_tmp, stamp)
    return EngineLibrary(lib, False, wall, cpu, len(source))
