"""Compiled C kernels and CasADi's evaluator agree; the cache is keyed by content."""

import numpy as np

from ancf_core.compile import compile_function
from ancf_core.elements.beam2d import Beam2D
from ancf_core.model.assembly import Assembler
from ancf_core.model.mesh import Segment, line_mesh


def test_compiled_and_interpreted_agree(tmp_path):
    mesh = line_mesh(Beam2D(), [Segment(1.0, 6, {"EA": 1e5, "EI": 2.0}, 1.0)])
    rng = np.random.default_rng(11)
    q = mesh.reference_coordinates() + 0.02 * rng.normal(size=mesh.n_coordinates)
    P = mesh.params.T
    a_c = Assembler(mesh, compiled=True, cache_dir=tmp_path)
    a_i = Assembler(mesh, compiled=False)
    assert any(p.suffix == ".so" for p in tmp_path.iterdir()), "nothing was compiled"
    # same arithmetic in C (-O2) and in the VM: agreement to a few ulps of the largest term
    np.testing.assert_allclose(a_c.force(q, P), a_i.force(q, P), rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(a_c.element_tangents(q, P), a_i.element_tangents(q, P),
                               rtol=1e-12, atol=1e-7)
    np.testing.assert_allclose(a_c.energy(q, P), a_i.energy(q, P), rtol=1e-12)


def test_cache_reuses_library(tmp_path):
    fn = Beam2D().kernels.force
    compile_function(fn, cache_dir=tmp_path)
    libs = sorted(tmp_path.glob("*.so"))
    mtime = libs[0].stat().st_mtime_ns
    compile_function(fn, cache_dir=tmp_path)
    assert sorted(tmp_path.glob("*.so")) == libs and libs[0].stat().st_mtime_ns == mtime


def test_no_compiler_falls_back_to_evaluator(tmp_path):
    fn = Beam2D().kernels.force
    assert compile_function(fn, cache_dir=tmp_path, compiler=None) is fn
    assert compile_function(fn, cache_dir=tmp_path, compiler="/nonexistent/cc") is fn
