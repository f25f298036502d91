"""Compiled C kernels and CasADi's evaluator agree; the cache is keyed by content and
verified against the hash recorded when each library was built.

The damaged-cache tests reproduce issue 13 item 5: each damage (a half-truncated
library, zeroed code, one changed constant, an empty file, random bytes, a file that
passes the hash but does not load, a library without a recorded hash, an unusable cache
directory) must give the evaluator's numbers and a rebuilt library, never a crash or a
wrong result.  The reference is CasADi's own virtual machine on the same Function.
"""

import hashlib
import json
import logging
import os
import shutil
import struct
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

from ancf_core.compile import (
    HASH_SUFFIX,
    compile_c_sources,
    compile_function,
    file_sha256,
    find_compiler,
    verified,
)
from ancf_core.elements.beam2d import Beam2D
from ancf_core.model.assembly import Assembler
from ancf_core.model.mesh import Segment, line_mesh

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler")
#: A constant of the probe Function, found and changed in its compiled code.
CONSTANT = 1234.56789
X_PROBE = [0.3, -1.7]


def test_compiled_and_interpreted_agree(tmp_path):
    mesh = line_mesh(Beam2D(), [Segment(1.0, 6, {"EA": 1e5, "EI": 2.0}, 1.0)])
    rng = np.random.default_rng(11)
    q = mesh.reference_coordinates() + 0.02 * rng.normal(size=mesh.n_coordinates)
    P = mesh.params.T
    a_c = Assembler(mesh, compiled=True, cache_dir=tmp_path)
    a_i = Assembler(mesh, compiled=False)
    # same arithmetic in C (-O2) and in the VM: a few ulps of the largest term
    np.testing.assert_allclose(a_c.force(q, P), a_i.force(q, P), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(a_c.element_tangents(q, P), a_i.element_tangents(q, P),
                               rtol=1e-12, atol=1e-7)
    np.testing.assert_allclose(a_c.energy(q, P), a_i.energy(q, P), rtol=1e-12)
    # kernels compile on first use: after the calls, their libraries are in the cache
    assert any(p.suffix == ".so" for p in tmp_path.iterdir()), "nothing was compiled"


def test_cache_reuses_library(tmp_path):
    fn = Beam2D().kernels.force
    compile_function(fn, cache_dir=tmp_path)
    libs = sorted(tmp_path.glob("*.so"))
    mtime = libs[0].stat().st_mtime_ns
    compile_function(fn, cache_dir=tmp_path)
    assert sorted(tmp_path.glob("*.so")) == libs and libs[0].stat().st_mtime_ns == mtime
    assert verified(libs[0])  # the sidecar holds the library's SHA-256


def test_no_compiler_falls_back_to_evaluator(tmp_path):
    fn = Beam2D().kernels.force
    assert compile_function(fn, cache_dir=tmp_path, compiler=None) is fn
    assert compile_function(fn, cache_dir=tmp_path, compiler="/nonexistent/cc") is fn


# --- damaged caches ------------------------------------------------------------------


def _probe(tag: str = "probe") -> ca.Function:
    """A small Function with one distinctive constant in its code."""
    x = ca.SX.sym("x", 2)
    y = CONSTANT * ca.sin(x[0]) + x[1] ** 3 / (1 + x[0] ** 2)
    return ca.Function(tag, [x], [y])


def _value(fn: ca.Function) -> float:
    return float(fn(X_PROBE))


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A cache holding the probe's library, built once (copied by each test)."""
    cache = tmp_path_factory.mktemp("built")
    compile_function(_probe(), cache_dir=cache)
    (lib,) = cache.glob("*.so")
    return cache, lib.name


def _half(data: bytes) -> bytes:
    return data[: len(data) // 2]


def _zeroed(data: bytes) -> bytes:
    # Zero the second quarter of the file: ELF code and data, past the headers.
    n = len(data) // 4
    return data[:n] + bytes(n) + data[2 * n :]


def _changed_constant(data: bytes) -> bytes:
    old = struct.pack("<d", CONSTANT)
    assert old in data, "the probe's constant is not in its compiled code"
    return data.replace(old, struct.pack("<d", 2 * CONSTANT))


def _empty(data: bytes) -> bytes:
    return b""


def _random(data: bytes) -> bytes:
    return np.random.default_rng(5).bytes(len(data))


DAMAGES = [_half, _zeroed, _changed_constant, _empty, _random]


@needs_cc
@pytest.mark.parametrize("damage", DAMAGES, ids=lambda f: f.__name__.strip("_"))
def test_damaged_library_is_rebuilt(tmp_path, built, damage, caplog):
    cache = tmp_path / "cache"
    shutil.copytree(built[0], cache)
    lib = cache / built[1]
    bad = damage(lib.read_bytes())
    lib.write_bytes(bad)
    fn = _probe()
    with caplog.at_level(logging.WARNING, logger="ancf_core.compile"):
        compiled = compile_function(fn, cache_dir=cache)
    assert compiled is not fn  # compiled again, not the evaluator
    # Reference: CasADi's VM; the same libm sin in C, so round-off only.
    np.testing.assert_allclose(_value(compiled), _value(fn), rtol=1e-14, atol=0)
    assert verified(lib) and file_sha256(lib) != hashlib.sha256(bad).hexdigest()
    assert any("does not match" in r.getMessage() for r in caplog.records)


@needs_cc
def test_changed_constant_would_lie_without_the_hash(tmp_path, built):
    # The damage of the test above is real: the damaged library, loaded directly
    # (bypassing the hash), runs and gives a wrong number -- the exit-0 lie.
    damaged = tmp_path / "damaged.so"
    damaged.write_bytes(_changed_constant((built[0] / built[1]).read_bytes()))
    direct = ca.external("probe", str(damaged))
    fn = _probe()
    expected = _value(fn) + CONSTANT * np.sin(X_PROBE[0])  # the constant doubled
    np.testing.assert_allclose(_value(direct), expected, rtol=1e-14, atol=0)


@needs_cc
def test_library_that_does_not_load_is_rebuilt(tmp_path, built, caplog):
    # Random bytes whose hash was recorded: passes verification, refused by dlopen.
    cache = tmp_path / "cache"
    shutil.copytree(built[0], cache)
    lib = cache / built[1]
    lib.write_bytes(_random(lib.read_bytes()))
    lib.with_name(lib.name + HASH_SUFFIX).write_text(file_sha256(lib) + "\n")
    fn = _probe()
    with caplog.at_level(logging.WARNING, logger="ancf_core.compile"):
        compiled = compile_function(fn, cache_dir=cache)
    np.testing.assert_allclose(_value(compiled), _value(fn), rtol=1e-14, atol=0)
    assert verified(lib)
    assert any("failed to load" in r.getMessage() for r in caplog.records)
    assert all(len(r.getMessage().splitlines()) == 1 for r in caplog.records)


@needs_cc
def test_library_without_recorded_hash_is_rebuilt(tmp_path, built):
    # A library of an older cache (no sidecar) cannot be verified: rebuilt, not loaded.
    cache = tmp_path / "cache"
    shutil.copytree(built[0], cache)
    lib = cache / built[1]
    lib.with_name(lib.name + HASH_SUFFIX).unlink()
    old = lib.stat().st_ino
    fn = _probe()
    np.testing.assert_allclose(
        _value(compile_function(fn, cache_dir=cache)), _value(fn), rtol=1e-14, atol=0
    )
    assert verified(lib) and lib.stat().st_ino != old


@needs_cc
def test_unusable_cache_dir_falls_back_with_one_warning(tmp_path, caplog):
    # As root, permissions do not stop writes: a cache "directory" under a regular
    # file cannot be created by anyone.
    blocker = tmp_path / "regular_file"
    blocker.write_text("not a directory")
    cache = blocker / "cache"
    fns = [_probe("probe_a"), _probe("probe_b")]
    with caplog.at_level(logging.WARNING, logger="ancf_core.compile"):
        compiled = [compile_function(fn, cache_dir=cache) for fn in fns]
    for c, fn in zip(compiled, fns, strict=True):
        assert c is not fn
        np.testing.assert_allclose(_value(c), _value(fn), rtol=1e-14, atol=0)
    warnings = [r for r in caplog.records if r.levelno >= logging.WARNING]
    assert len(warnings) == 1 and "unusable" in warnings[0].getMessage(), warnings
    assert blocker.read_text() == "not a directory"


@needs_cc
def test_command_with_unusable_cache_warns_without_traceback(tmp_path):
    # The PermissionError traceback: the whole command with XDG_CACHE_HOME
    # under a regular file runs, warns once, and gives the right frequency.
    # Reference: first clamped-free frequency f1 = (beta1 L)^2 / (2 pi L^2)
    # sqrt(EI / mu), beta1 L = 1.875104 (Euler-Bernoulli); the scene's defaults
    # (`ancf scenes`): L = 1 m, EI = 1 N m2, mu = 1 kg m-1.
    blocker = tmp_path / "regular_file"
    blocker.write_text("")
    env = {**os.environ, "XDG_CACHE_HOME": str(blocker / "cache")}
    proc = subprocess.run(
        [sys.executable, "-m", "ancf_core.cli", "modes", "cantilever", "--json",
         "--count", "1", "--set", "n_elements=4"],
        capture_output=True, text=True, timeout=300, env=env,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    # the build notices (a compile over a second says so) are not warnings
    said = [ln for ln in proc.stderr.splitlines() if not ln.startswith("ancf: compil")]
    lines = [ln for ln in said if "unusable" in ln]
    assert len(lines) == 1 and len(said) == 1, proc.stderr
    f1 = json.loads(proc.stdout)["frequency"][0]
    # 4 cubic elements: the first frequency is converged to about 1e-5 relative.
    np.testing.assert_allclose(f1, 1.875104**2 / (2 * np.pi), rtol=1e-4, atol=0)


@needs_cc
def test_compile_c_sources_builds_several_files(tmp_path):
    # A plain C file and a second one calling it, built into one verified library.
    import ctypes

    sources = {
        "twice.h": "double twice(double x);\n",
        "twice.c": '#include "twice.h"\ndouble twice(double x) { return 2.0 * x; }\n',
        "main.c": (
            '#include "twice.h"\n'
            "double quad(double x) { return twice(twice(x)); }\n"
        ),
    }
    lib = compile_c_sources("pair", sources, cache_dir=tmp_path)
    lib.quad.restype, lib.quad.argtypes = ctypes.c_double, [ctypes.c_double]
    assert lib.quad(1.25) == 5.0  # exact in binary floating point
    (so,) = tmp_path.glob("pair_*.so")
    assert verified(so)
    with pytest.raises(ValueError, match="no .c file"):
        compile_c_sources("pair", {"twice.h": "x"}, cache_dir=tmp_path)


@needs_cc
def test_a_build_over_the_notice_time_says_what_it_compiles(tmp_path, monkeypatch, capsys):
    # A build longer than NOTICE_AFTER names the library, its size of C and an estimate
    # from the rate in the cache, then how long it took, and records its own rate; a
    # quicker build (or a cached load) says nothing.
    import ancf_core.compile as comp

    src = {"slow.c": "double one(void) { return 1.0; }\n"}
    n_bytes = len(src["slow.c"])
    # 7 s for this file by the rate of its own last build, 70 s by the latest build's
    (tmp_path / comp.RATE_FILE).write_text(json.dumps({"slow": n_bytes / 7.0,
                                                        "_last": n_bytes / 70.0}))
    monkeypatch.setattr(comp, "NOTICE_AFTER", 0.0)
    real_build = comp._build

    def slow_build(*args):
        import time

        time.sleep(0.3)  # a build that outlasts the (zero) notice time
        return real_build(*args)

    monkeypatch.setattr(comp, "_build", slow_build)
    assert comp.compile_c_sources("slow", src, lambda lib: lib, cache_dir=tmp_path)
    err = capsys.readouterr().err.splitlines()
    assert err[0] == f"ancf: compiling slow (0 kB of C, about 7 s), into {tmp_path} ..."
    assert err[1].startswith("ancf: compiled slow in ") and len(err) == 2
    rates = json.loads((tmp_path / comp.RATE_FILE).read_text())
    # bytes over a build time above the 0.3 s slept, as its own and the latest rate
    assert 0 < rates["slow"] == rates["_last"] < n_bytes / 0.3
    # cached: no build, no notice
    assert comp.compile_c_sources("slow", src, lambda lib: lib, cache_dir=tmp_path)
    assert capsys.readouterr().err == ""
    # a library never built here: the latest build's rate, said as a guess
    assert comp.compile_c_sources("other", {"other.c": src["slow.c"] + "\n"},
                                  lambda lib: lib, cache_dir=tmp_path)
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("ancf: compiling other (0 kB of C, perhaps 1 s)"), err
    # a build under the notice time: silent
    monkeypatch.setattr(comp, "NOTICE_AFTER", 60.0)
    monkeypatch.setattr(comp, "_build", real_build)
    assert comp.compile_c_sources("quick", {"quick.c": src["slow.c"] + "\n\n"},
                                  lambda lib: lib, cache_dir=tmp_path)
    assert capsys.readouterr().err == ""
