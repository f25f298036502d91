"""The scenes report draws shapes through the element shape functions (issue 14): the
plate as its surface, the strip with its cross-sections (the twist), from the full
coordinates ``simulate_scene(keep_coordinates=True)`` records.

Expected values by hand: the bicubic Hermite plate and the cubic Hermite beam reproduce
a flat / straight reference exactly (a linear field), so the drawn points of the
undeformed meshes are the corners plus the parameter times the element size; a beam3d
node's section director is n0 turned about the tangent by its twist angle.
"""

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from ancf_core.scene_simulation import simulate_scene
from ancf_core.scenes import get_scene

REPORTS = Path(__file__).resolve().parents[1] / "reports"


@pytest.fixture(scope="module")
def report():
    """reports/scenes_report.py, loaded from its file (it imports reports/_common)."""
    sys.path.insert(0, str(REPORTS))
    try:
        spec = importlib.util.spec_from_file_location("_scenes_report",
                                                      REPORTS / "scenes_report.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(REPORTS))
    return module


def test_flat_plate_is_drawn_through_its_shape_functions(report):
    mesh = get_scene("plate_weight").make({"n_elements_length": 2,
                                           "n_elements_width": 1},
                                          compiled=False).model.mesh
    lines = report.shape_lines(mesh, mesh.reference_coordinates())
    k = report.SAMPLES
    assert len(lines) == mesh.n_elements * 2 * k  # k lines each way per element
    u = np.linspace(0.0, 1.0, k)
    for e, (conn, prm) in enumerate(zip(mesh.connectivity, mesh.params, strict=True)):
        corner = mesh.nodes[conn[0], :3]  # node 0 of the element: (x1, x2) = (0, 0)
        a, b = prm[0], prm[1]
        for i, line in enumerate(lines[e * 2 * k:e * 2 * k + k]):  # x1 = u[i] fixed
            expected = corner + np.column_stack([np.full(k, u[i] * a), u * b,
                                                 np.zeros(k)])
            np.testing.assert_allclose(line, expected, atol=1e-14)


def test_strip_sections_show_the_twist(report):
    spec = get_scene("rotating_strip")
    mesh = spec.make({"n_elements": 4}, compiled=False).model.mesh
    width = float(spec.parameter("width").default)
    q = mesh.reference_coordinates()
    k = mesh.element.n_node_dof
    lines = report.shape_lines(mesh, q, width=width)
    sections = lines[mesh.n_elements:]
    assert len(sections) == mesh.n_nodes
    for i, bar in enumerate(sections):  # edgewise: the width vertical (n0 = z)
        r = mesh.nodes[i, :3]
        np.testing.assert_allclose(bar, [r - [0, 0, width / 2], r + [0, 0, width / 2]],
                                   atol=1e-15)
    q[mesh.n_nodes * k - 1] = np.pi / 2  # the tip node's twist: a quarter turn about x
    tip = report.shape_lines(mesh, q, width=width)[-1]
    r = mesh.nodes[-1, :3]
    # z turned about the tangent x by +90 deg is -y
    np.testing.assert_allclose(tip, [r + [0, width / 2, 0], r - [0, width / 2, 0]],
                               atol=1e-15)
    flat = report.shape_lines(mesh, mesh.reference_coordinates(), width=width,
                              width_along_d2=False)[-1]  # flatwise: along x x z = -y
    np.testing.assert_allclose(flat, [r + [0, width / 2, 0], r - [0, width / 2, 0]],
                               atol=1e-15)


def test_simulate_scene_keeps_the_coordinates(report):
    ds = simulate_scene("pendulum", {"n_elements": 2}, t_end=0.01, dt=1e-3,
                        keep_coordinates=True)
    q = ds["coordinates"].values
    assert q.shape == (ds.sizes["time"], 3 * 4)  # 3 nodes of (rx, ry, drx, dry)
    # the recorded outputs and nodal positions are the coordinates' position entries
    np.testing.assert_array_equal(q[:, 8], ds.tip_x.values)
    np.testing.assert_array_equal(q[:, 9], ds.tip_y.values)
    np.testing.assert_array_equal(q[:, [0, 1, 4, 5, 8, 9]].reshape(-1, 3, 2),
                                  ds.position.values)
    kept = report.keep_snapshots(ds)
    assert "coordinates" not in kept
    idx = report.snapshot_records(ds)
    np.testing.assert_array_equal(kept.snapshot_coordinates.values, q[idx])
    assert idx[0] == 0 and idx[-1] == ds.sizes["time"] - 1
    assert "coordinates" not in simulate_scene("pendulum", {"n_elements": 2},
                                               t_end=0.002, dt=1e-3)
