"""Static large deflection of the 2D ANCF cantilever against independent references.

References: small-deflection tip deflection P L^3 / (3 EI) (cubic Hermite interpolates the
linear solution exactly); the inextensible elastica (Mattiasson 1981) recomputed from
elliptic-type integrals in tests/reference_solutions.py; Exudyn's ANCFcantileverTest
converged values (REFERENCES.md).
"""

import numpy as np
import pytest
from reference_solutions import elastica_tip

from ancf_core.elements.beam2d import Beam2D
from ancf_core.model.constraints import NodeConstraint
from ancf_core.model.loads import NodalForce
from ancf_core.model.mesh import Segment, line_mesh
from ancf_core.model.model import Model
from ancf_core.scene_analysis import static_analysis
from ancf_core.solvers.static import StaticOptions, StaticSolveFailed, solve_static


def test_small_load_tip_deflection_is_PL3_over_3EI():
    """w = P L^3 / (3 EI); the geometric nonlinearity is O(k^2) = 1e-8 relative here."""
    P, L, EI = 1e-4, 1.3, 2.0
    for n in (1, 3):
        ds = static_analysis("cantilever", {"tip_force": P, "length": L, "EI": EI,
                                            "n_elements": n, "EA": 1e9})
        np.testing.assert_allclose(float(ds.tip_w), P * L**3 / (3 * EI), rtol=1e-7)
        np.testing.assert_allclose(float(ds.tip_angle), P * L**2 / (2 * EI), rtol=1e-7)


@pytest.mark.parametrize("k", [1.0, 2.0, 3.0, 5.0, 10.0])
def test_large_deflection_matches_elastica(k):
    """32 elements (default reduced axial rule) within 3e-5 of the inextensible elastica.

    EA L^2 / EI = 1e7 makes the extensibility correction ~ k / 1e7, below the tolerance.
    Observed at k = 10: 16 elements 1.3e-5, 32 elements 1e-6 (reduced axial rule); the
    fully integrated element locks: 6.1e-4 and 6.6e-5.
    """
    u, w, _ = elastica_tip(k)
    ds = static_analysis("cantilever", {"tip_force": k, "n_elements": 32})
    np.testing.assert_allclose(float(ds.tip_u), u, rtol=3e-5)
    np.testing.assert_allclose(float(ds.tip_w), w, rtol=3e-5)


def test_published_elastica_table():
    """Mattiasson's tabulated values (REFERENCES.md) confirm the reference itself."""
    np.testing.assert_allclose(elastica_tip(1.0)[:2], [0.05643, 0.30172], atol=6e-6)
    np.testing.assert_allclose(elastica_tip(10.0)[:2], [0.55500, 0.81061], atol=6e-6)


def test_convergence_order_against_elastica():
    """Tip-deflection error against the elastica converges at an observed order >= 3.

    k = 5, reduced axial rule, 2..16 elements: observed slope about 3.9 (h^4 expected for
    cubic Hermite displacements) before the extensibility floor k/EA ~ 5e-7.
    """
    u, w, _ = elastica_tip(5.0)
    ns = np.array([2, 4, 8, 16])
    err = [abs(float(static_analysis("cantilever", {"tip_force": 5.0, "n_elements": int(n)}
                                     ).tip_w) / w - 1) for n in ns]
    slope = -np.polyfit(np.log(ns), np.log(err), 1)[0]
    assert slope > 3.0, (slope, err)


def test_exudyn_ancf_cantilever_reference():
    """Exudyn's ANCFcantileverTest: L = 2, E = 2.07e11, b = h = 0.1, P = 3 EI / L^2;
    converged tip (x, y) = (-0.508537304326, -1.207239854550) m (extensible).  With the
    same strain measures (Gerstmayr curvature, |r'| - 1) and the full 5-point rule, 64
    elements agree to 1e-8 (observed 6e-9).
    """
    E, b, h, L = 2.07e11, 0.1, 0.1, 2.0
    EA, EI = E * b * h, E * b * h**3 / 12
    ds = static_analysis("cantilever", {"length": L, "EA": EA, "EI": EI,
                                        "tip_force": 3 * EI / L**2, "n_elements": 64,
                                        "axial_quadrature": "full"})
    np.testing.assert_allclose(-float(ds.tip_u), -0.508537304326, rtol=2e-8)
    np.testing.assert_allclose(-float(ds.tip_w), -1.207239854550, rtol=2e-8)


def test_distributed_load_and_gravity_small_deflection():
    """Uniform load q: w_tip = q L^4 / (8 EI); gravity is the same load with q = mu g."""
    q, L, EI = 1e-4, 1.0, 1.0
    ds = static_analysis("cantilever", {"distributed_load": q, "n_elements": 2})
    np.testing.assert_allclose(float(ds.tip_w), q * L**4 / (8 * EI), rtol=1e-7)
    ds = static_analysis("cantilever", {"gravity": q / 2.0, "mu": 2.0, "n_elements": 2})
    np.testing.assert_allclose(float(ds.tip_w), q * L**4 / (8 * EI), rtol=1e-7)


def test_dataset_has_units_and_stats(tmp_path):
    from ancf_core.results import check_units, write_netcdf
    import xarray as xr

    ds = static_analysis("cantilever", {"tip_force": 1.0})
    assert check_units(ds) == []
    for key in ("load_steps", "newton_iterations", "wall_time", "param_EI", "status"):
        assert key in ds.attrs
    path = write_netcdf(ds, tmp_path / "out.nc")
    back = xr.load_dataset(path, engine="h5netcdf")
    xr.testing.assert_allclose(back, ds, rtol=0, atol=0)


def test_failed_static_solve_names_the_load_factor():
    """A buckling-prone compressive load with a one-iteration Newton cannot converge."""
    mesh = line_mesh(Beam2D(), [Segment(1.0, 4, {"EA": 1e7, "EI": 1.0}, 1.0)])
    model = Model(mesh, [NodeConstraint(0, "clamped")], [NodalForce(4, (0.0, -50.0))])
    from ancf_core.solvers.newton import NewtonOptions

    opts = StaticOptions(initial_increment=0.5, min_increment=0.1,
                         newton=NewtonOptions.static(max_iter=2))
    with pytest.raises(StaticSolveFailed, match="load factor"):
        solve_static(model, opts)


@pytest.mark.parametrize("bad", [{"length": -1}, {"n_elements": 0}, {"n_elements": 2.5},
                                 {"EI": float("nan")}, {"nope": 1}, {"curvature": "x"}])
def test_bad_parameters_raise_value_error(bad):
    name = next(iter(bad))
    with pytest.raises(ValueError, match=name if name != "nope" else "unknown parameter"):
        static_analysis("cantilever", bad)


def test_unknown_scene():
    with pytest.raises(ValueError, match="unknown scene 'nope'"):
        static_analysis("nope")
