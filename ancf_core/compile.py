"""Compilation of generated CasADi Functions (and plain C) to shared libraries, cached.

A Function is written to C with CasADi's code generator and compiled once into a shared
library kept in a cache directory, named by a hash of its C source and compiler flags;
later calls with the same source load the library directly.  Where no C compiler is
present (or compilation fails), the Function is returned unchanged and runs in CasADi's
own virtual machine, with a logged warning.

A cached library is trusted only as far as its recorded hash: when a library is built,
the SHA-256 of its bytes is written to a sidecar file ``LIB.so.sha256`` (atomically,
before the library itself is renamed into place), and every later load first hashes the
library and compares.  A library without a sidecar, with a different hash (truncated,
zeroed, bit-flipped, replaced) or one that fails to load is rebuilt; damaged code is
never mapped into the process, so a damaged cache can neither crash it (SIGBUS, SIGSEGV)
nor give wrong numbers.  A cache directory that cannot be created or written is replaced
by a temporary one for the rest of the process (one warning); when that fails too,
CasADi's evaluator is used.

A build that takes more than a second says so on stderr: what is compiled, how much C,
and roughly how long it will take (from this machine's measured compile rates, kept in
the cache as ``compile_rates.json``; before any, ``DEFAULT_COMPILE_RATE``), then how long
it took.

This module owns the cache and the compiler call; it does not know what the Functions
compute.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import functools
import hashlib
import json
import logging
import math
import os
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TypeVar

import casadi as ca

from ancf_core.atomic import atomic_path, write_bytes

log = logging.getLogger(__name__)

#: Compiler flags: -O2 for speed; kernels are small SX functions mapped in MX, so
#: compile time stays about flat in the number of elements (DESIGN.md, Performance).
CFLAGS = ("-O2", "-shared", "-fPIC", "-fvisibility=default")
#: Suffix of the file holding a library's SHA-256 (hex), written when it is built.
HASH_SUFFIX = ".sha256"
#: A build running longer than this says on stderr what it compiles [s].
NOTICE_AFTER = 1.0
#: Bytes of C that gcc -O2 compiles per second of wall time on CasADi's generated code,
#: for the first estimate on a machine [B s-1]: measured 2026-12-22 on the project's
#: 2-core machine: 1.2e5-2.4e5 for the engines of pendulum, helicoseir and
#: plate_weight and the plate's tangent kernel (0.16-2.9 MB of C, 1.4-12 s).
DEFAULT_COMPILE_RATE = 2e5
#: File in the cache directory holding this machine's measured rates [B s-1] (JSON:
#: library name -> rate of its last build, "_last" -> the latest build's).
RATE_FILE = "compile_rates.json"

T = TypeVar("T")


def default_cache_dir() -> Path:
    """Return the cache directory of compiled kernels (``$XDG_CACHE_HOME/ancfkit``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ancfkit" / f"casadi-{ca.__version__}"


def find_compiler() -> str | None:
    """Return the C compiler command, or None when there is none on PATH."""
    for cc in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if cc and shutil.which(cc):
            return cc
    return None


def file_sha256(path: Path) -> str:
    """Return the SHA-256 (hex) of the bytes of ``path``."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def verified(lib: Path) -> bool:
    """Return whether ``lib`` exists and matches the hash recorded when it was built.

    A missing or unreadable sidecar counts as a mismatch: an unverifiable library is
    never loaded.
    """
    try:
        recorded = lib.with_name(lib.name + HASH_SUFFIX).read_text().strip()
        return recorded == file_sha256(lib)
    except (OSError, UnicodeDecodeError):
        return False


@functools.lru_cache(maxsize=None)
def _fallback_cache_dir(unusable: Path, reason: str, fallback: str) -> Path | None:
    """Return this process's temporary cache for ``unusable`` (warned about once).

    Cached per unusable directory: one warning and one temporary directory per process,
    removed at exit; None when no temporary directory can be made either.
    """
    try:
        tmp = Path(tempfile.mkdtemp(prefix="ancfkit-kernels-"))
    except OSError as exc:
        log.warning(
            "kernel cache %s is unusable (%s) and no temporary directory can be made "
            "(%s): %s",
            unusable,
            reason,
            exc,
            fallback,
        )
        return None
    atexit.register(shutil.rmtree, tmp, ignore_errors=True)
    log.warning(
        "kernel cache %s is unusable (%s): compiling into %s for this run",
        unusable,
        reason,
        tmp,
    )
    return tmp


def _usable_dir(cache: Path, fallback: str) -> Path | None:
    """Return ``cache`` when it can be created and written, else the fallback."""
    try:
        cache.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=cache, prefix=".probe-")
        os.close(fd)
        os.unlink(probe)
        return cache
    except OSError as exc:
        return _fallback_cache_dir(cache, exc.strerror or type(exc).__name__, fallback)


def _compile_rates(cache: Path) -> dict[str, float]:
    """Return the compile rates measured in ``cache`` [B s-1], by library name
    (``"_last"``: the latest build of any); {} when none or unreadable."""
    try:
        rates = json.loads((cache / RATE_FILE).read_text())
    except (OSError, ValueError):
        return {}
    if not isinstance(rates, dict):
        return {}
    return {str(k): float(v) for k, v in rates.items()
            if isinstance(v, int | float) and math.isfinite(v) and v > 0}


@contextlib.contextmanager
def build_notice(what: str, n_bytes: int, rate_dir: Path | None = None,
                 where: str = "", key: str | None = None):
    """Say on stderr what is being compiled when it takes more than NOTICE_AFTER s.

    Parameters
    ----------
    what : str -- what is compiled, as the user should read it
    n_bytes : int -- size of its C [B]
    rate_dir : Path, optional -- where the machine's compile rates are read and recorded
        (default :func:`default_cache_dir`)
    where : str -- appended to the first line (e.g. where the result goes)
    key : str, optional -- the library's name: its own measured rate gives the estimate
        ("about N s"); without one the latest build's rate does ("perhaps N s": gcc's
        time grows faster than the size of one large generated function, so a first
        build can take several times that)

    A build that took over NOTICE_AFTER records its rate under ``key`` and ``"_last"``.
    """
    rate_dir = default_cache_dir() if rate_dir is None else rate_dir
    rates = _compile_rates(rate_dir)
    known = key is not None and key in rates
    rate = rates[key] if known else rates.get("_last", DEFAULT_COMPILE_RATE)
    estimate = f"{'about' if known else 'perhaps'} {max(n_bytes / rate, 1.0):.0f} s"
    said = threading.Event()

    def say() -> None:
        said.set()
        sys.stderr.write(f"ancf: compiling {what} ({n_bytes / 1e3:.0f} kB of C, "
                         f"{estimate}){where} ...\n")
        sys.stderr.flush()

    timer = threading.Timer(NOTICE_AFTER, say)
    timer.daemon = True
    t0 = time.perf_counter()
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
        took = time.perf_counter() - t0
        if said.is_set():
            sys.stderr.write(f"ancf: compiled {what} in {took:.1f} s\n")
            sys.stderr.flush()
        if took > NOTICE_AFTER:
            measured = n_bytes / took
            rates = {**_compile_rates(rate_dir), "_last": measured,
                     **({key: measured} if key is not None else {})}
            with contextlib.suppress(OSError):
                write_bytes(rate_dir / RATE_FILE, json.dumps(rates, indent=0).encode())


def _build(
    cc: str,
    lib: Path,
    sources: Mapping[str, bytes],
    flags: tuple[str, ...],
    link: tuple[str, ...],
) -> str | None:
    """Compile ``sources`` into ``lib`` (sidecar first, then the library, both atomic).

    Returns None on success, else a one-line reason.
    """
    try:
        with atomic_path(lib) as tmp_lib:
            with tempfile.TemporaryDirectory(prefix="ancfkit-src-") as src_dir:
                c_files = []
                for fname, content in sources.items():
                    (Path(src_dir) / fname).write_bytes(content)
                    if fname.endswith(".c"):
                        c_files.append(str(Path(src_dir) / fname))
                proc = subprocess.run(
                    [cc, *flags, *c_files, "-o", str(tmp_lib), *link],
                    capture_output=True,
                    text=True,
                )
            if proc.returncode != 0:
                lines = proc.stderr.strip().splitlines() or ["no message"]
                first = next((ln for ln in lines if "error" in ln), lines[0])
                raise _BuildFailed(f"C compilation failed ({first.strip()[:300]})")
            # The sidecar goes first: whoever sees the library also sees its hash.
            write_bytes(
                lib.with_name(lib.name + HASH_SUFFIX),
                (file_sha256(tmp_lib) + "\n").encode(),
            )
        return None
    except _BuildFailed as exc:
        return str(exc)
    except OSError as exc:  # no compiler binary, a full disk, an unwritable file
        return f"cannot build the library with {cc} ({exc})"


class _BuildFailed(Exception):
    """The compiler ran and refused the sources (the message says why)."""


def _load(lib: Path, loader: Callable[[Path], T], when: str) -> tuple[bool, T | None]:
    """Return (True, loader(lib)), or (False, None) with a warning if it raises."""
    try:
        return True, loader(lib)
    # Any refusal of a library (dlopen, a missing symbol, CasADi's checks) is damage.
    except Exception as exc:
        reason = " ".join(str(exc).split())[:200] or type(exc).__name__
        log.warning("%s failed to load%s (%s)", lib, when, reason)
        return False, None


def _discard(lib: Path) -> None:
    """Remove a damaged library and its sidecar (either may be gone already)."""
    for path in (lib, lib.with_name(lib.name + HASH_SUFFIX)):
        with contextlib.suppress(OSError):
            path.unlink()


def compile_c_sources(
    name: str,
    sources: Mapping[str, str | bytes],
    loader: Callable[[Path], T] = ctypes.CDLL,  # type: ignore[assignment]
    *,
    cache_dir: Path | None = None,
    compiler: str | None = "auto",
    flags: tuple[str, ...] = CFLAGS,
    link: tuple[str, ...] = ("-lm",),
    fallback: str = "not compiled",
) -> T | None:
    """Build (once, cached and verified) a shared library from C sources and load it.

    Parameters
    ----------
    name : str -- prefix of the library's file name
    sources : mapping file name -> content -- ``*.c`` files are compiled together into
        one library; other files (headers) are only placed beside them
    loader : callable (Path) -> T -- loads the verified library (default
        ``ctypes.CDLL``); an exception from it counts as a damaged library
    cache_dir : Path, optional -- default :func:`default_cache_dir`
    compiler : str or None -- C compiler command; ``"auto"`` looks one up, ``None``
        disables compilation
    flags, link : tuple of str -- compiler flags (part of the cache key) and link
        libraries
    fallback : str -- what the caller does without the library, for the warnings

    Returns
    -------
    T or None -- the loader's result, or None when there is no compiler or the
    library cannot be built or loaded (a warning says why)
    """
    if not name or os.sep in name:
        raise ValueError(f"compile_c_sources: library name {name!r} is not a file name")
    encoded = {
        str(k): v.encode() if isinstance(v, str) else bytes(v)
        for k, v in sources.items()
    }
    if not any(k.endswith(".c") for k in encoded):
        raise ValueError(
            f"compile_c_sources: no .c file among {sorted(encoded)} for {name}"
        )
    cc = find_compiler() if compiler == "auto" else compiler
    if cc is None:
        return None
    key = hashlib.sha256()
    if len(encoded) == 1:  # one file: the key of the source alone (file names free)
        key.update(next(iter(encoded.values())))
    else:
        for fname in sorted(encoded):
            key.update(fname.encode() + b"\0" + encoded[fname] + b"\0")
    key.update(" ".join(flags).encode())
    file_name = f"{name}_{key.hexdigest()[:20]}.so"
    requested = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    lib = requested / file_name
    if verified(lib):
        ok, result = _load(lib, loader, ": rebuilding it")
        if ok:
            return result
    elif lib.with_name(lib.name + HASH_SUFFIX).exists():
        log.warning(
            "%s does not match the hash recorded when it was built: rebuilding it", lib
        )
    elif lib.exists():  # a cache of an older ancfkit: no hash to verify, not damage
        log.info("%s has no recorded hash: rebuilding it", lib)
    cache = _usable_dir(requested, fallback)
    if cache is None:
        return None
    if cache != requested:
        lib = cache / file_name
        if verified(lib):  # built into the fallback earlier in this process
            ok, result = _load(lib, loader, ": rebuilding it")
            if ok:
                return result
    n_bytes = sum(len(v) for k, v in encoded.items() if k.endswith(".c"))
    what = "the integration engine" if name == "engine" else name
    with build_notice(what, n_bytes, lib.parent, where=f", into {lib.parent}", key=name):
        failure = _build(cc, lib, encoded, flags, link)
    if failure is not None:
        log.warning("%s: %s; %s", name, failure, fallback)
        return None
    ok, result = _load(lib, loader, f" after a rebuild: {fallback}")
    if not ok:
        _discard(lib)
    return result


def compile_function(
    fn: ca.Function, cache_dir: Path | None = None, compiler: str | None = "auto"
) -> ca.Function:
    """Return a compiled equivalent of ``fn`` (or ``fn`` itself without a compiler).

    Parameters
    ----------
    fn : casadi.Function -- a code-generable Function
    cache_dir : Path, optional -- where compiled libraries live; default
        :func:`default_cache_dir`
    compiler : str or None -- C compiler command; ``"auto"`` looks one up, ``None``
        disables compilation (CasADi's evaluator is used)

    Returns
    -------
    casadi.Function -- same name, inputs and outputs
    """
    if not isinstance(fn, ca.Function):
        raise TypeError(f"compile_function: expected a casadi.Function, got {type(fn)}")
    cc = find_compiler() if compiler == "auto" else compiler
    if cc is None:
        return fn
    name = fn.name()
    with tempfile.TemporaryDirectory() as tmp:
        c_file = f"{name}.c"
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            fn.generate(c_file, {"with_header": False})
        finally:
            os.chdir(cwd)
        source = (Path(tmp) / c_file).read_bytes()
    if b"#error" in source:
        log.warning("%s: generated C contains #error; using CasADi's evaluator", name)
        return fn
    compiled = compile_c_sources(
        name,
        {f"{name}.c": source},
        lambda lib: ca.external(name, str(lib)),
        cache_dir=cache_dir,
        compiler=cc,
        fallback="using CasADi's evaluator",
    )
    return fn if compiled is None else compiled
