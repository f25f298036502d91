"""Compilation of generated CasADi Functions to C, cached by content hash.

A Function is written to C with CasADi's code generator, hashed, and compiled once into a
shared library kept in a cache directory; later calls with the same C source load the
library directly.  Where no C compiler is present (or compilation fails), the Function is
returned unchanged and runs in CasADi's own virtual machine, with a logged warning.

This module owns the cache and the compiler call; it does not know what the Functions
compute.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

log = logging.getLogger(__name__)

#: Compiler flags: -O2 for speed; kernels are small SX functions mapped in MX, so compile
#: time stays about flat in the number of elements (DESIGN.md, Performance).
CFLAGS = ("-O2", "-shared", "-fPIC", "-fvisibility=default")


def default_cache_dir() -> Path:
    """Return the user cache directory for compiled kernels (``$XDG_CACHE_HOME/ancfkit``)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "ancfkit" / f"casadi-{ca.__version__}"


def find_compiler() -> str | None:
    """Return the C compiler command, or None when there is none on PATH."""
    for cc in (os.environ.get("CC"), "gcc", "cc", "clang"):
        if cc and shutil.which(cc):
            return cc
    return None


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
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    cache.mkdir(parents=True, exist_ok=True)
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
    digest = hashlib.sha256(source + " ".join(CFLAGS).encode()).hexdigest()[:20]
    lib = cache / f"{name}_{digest}.so"
    if not lib.exists():
        src = cache / f"{name}_{digest}.c"
        src.write_bytes(source)
        tmp_lib = lib.with_suffix(f".{os.getpid()}.tmp")
        try:
            proc = subprocess.run(
                [cc, *CFLAGS, str(src), "-o", str(tmp_lib), "-lm"],
                capture_output=True,
                text=True,
            )
        except OSError as exc:
            log.warning("%s: cannot run C compiler %s (%s); using CasADi's evaluator",
                        name, cc, exc)
            return fn
        if proc.returncode != 0:
            log.warning("%s: C compilation failed (%s); using CasADi's evaluator",
                        name, proc.stderr.strip()[:300])
            return fn
        os.replace(tmp_lib, lib)  # atomic: concurrent processes never see half a file
    return ca.external(name, str(lib))
