"""Meshes: nodes, connectivity, per-element parameters and the DOF map.

A mesh is immutable data: reference nodal coordinates, element connectivity, each element's
kernel parameters (the element family's ``param_names``: reference length or sizes first,
then stiffnesses) and its mass density.  Builders make straight line meshes of one or more
segments with their own properties (the stepped beam has two).  This module does not
assemble anything.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ancf_core.elements.base import AbstractElement


@dataclass(frozen=True, eq=False)
class Mesh:
    """Nodes, connectivity and element data of one element family.

    Parameters
    ----------
    element : AbstractElement
    nodes : (n_nodes, n_node_dof) ndarray -- reference nodal coordinates [m, 1]
    connectivity : (n_elements, element.n_nodes) int ndarray
    params : (n_elements, element.n_params) ndarray -- kernel parameters (SI)
    density : (n_elements,) ndarray -- mass per reference length [kg m-1] (or area)
    """

    element: AbstractElement
    nodes: NDArray[np.float64]
    connectivity: NDArray[np.int64]
    params: NDArray[np.float64]
    density: NDArray[np.float64]
    segment_of_element: NDArray[np.int64] = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        el = self.element
        nodes = np.asarray(self.nodes, dtype=float)
        conn = np.asarray(self.connectivity, dtype=np.int64)
        params = np.asarray(self.params, dtype=float)
        dens = np.asarray(self.density, dtype=float)
        if nodes.ndim != 2 or nodes.shape[1] != el.n_node_dof:
            raise ValueError(f"Mesh: nodes must be (n, {el.n_node_dof}), got {nodes.shape}")
        if conn.ndim != 2 or conn.shape[1] != el.n_nodes or conn.shape[0] < 1:
            raise ValueError(f"Mesh: connectivity must be (n_el>=1, {el.n_nodes}), got {conn.shape}")
        if conn.min() < 0 or conn.max() >= nodes.shape[0]:
            raise ValueError("Mesh: connectivity refers to a node that does not exist")
        if params.shape != (conn.shape[0], el.n_params):
            raise ValueError(f"Mesh: params must be {(conn.shape[0], el.n_params)}, got {params.shape}")
        if dens.shape != (conn.shape[0],):
            raise ValueError(f"Mesh: density must be ({conn.shape[0]},), got {dens.shape}")
        for arr, what in ((nodes, "nodes"), (params, "params"), (dens, "density")):
            if not np.all(np.isfinite(arr)):
                raise ValueError(f"Mesh: {what} contain NaN or inf")
        seg = (
            np.zeros(conn.shape[0], dtype=np.int64)
            if self.segment_of_element is None
            else np.asarray(self.segment_of_element, dtype=np.int64)
        )
        for name, val in (("nodes", nodes), ("connectivity", conn), ("params", params),
                          ("density", dens), ("segment_of_element", seg)):
            val.setflags(write=False)
            object.__setattr__(self, name, val)

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return self.nodes.shape[0]

    @property
    def n_elements(self) -> int:
        """Number of elements."""
        return self.connectivity.shape[0]

    @property
    def n_coordinates(self) -> int:
        """Number of nodal coordinates of the whole mesh."""
        return self.nodes.size

    def node_dofs(self, node: int) -> NDArray[np.int64]:
        """Return the global coordinate indices of one node."""
        if not 0 <= node < self.n_nodes:
            raise ValueError(f"node {node} out of range 0..{self.n_nodes - 1}")
        k = self.element.n_node_dof
        return np.arange(node * k, (node + 1) * k)

    @property
    def element_dofs(self) -> NDArray[np.int64]:
        """Return the (n_elements, n_dof) global coordinate indices of each element."""
        k = self.element.n_node_dof
        return (self.connectivity[:, :, None] * k + np.arange(k)).reshape(self.n_elements, -1)

    def reference_coordinates(self) -> NDArray[np.float64]:
        """Return the reference configuration as one coordinate vector."""
        return self.nodes.ravel().copy()


@dataclass(frozen=True)
class Segment:
    """A straight piece of a line mesh with its own cross-section properties.

    Parameters
    ----------
    length : float -- [m], > 0
    n_elements : int -- >= 1
    properties : mapping -- the element's stiffness parameters by name (e.g. EA [N],
        EI [N m2]); all of ``element.param_names[1:]`` must be given
    density : float -- mass per length [kg m-1], >= 0
    """

    length: float
    n_elements: int
    properties: Mapping[str, float]
    density: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.length) and self.length > 0):
            raise ValueError(f"Segment: length must be positive, got {self.length!r}")
        if (
            isinstance(self.n_elements, bool)
            or not isinstance(self.n_elements, int | np.integer)
            or self.n_elements < 1
        ):
            raise ValueError(
                f"Segment: n_elements must be a positive integer, got {self.n_elements!r}"
            )
        if not (np.isfinite(self.density) and self.density >= 0):
            raise ValueError(f"Segment: density must be >= 0, got {self.density!r}")
        for k, v in self.properties.items():
            if not np.isfinite(v):
                raise ValueError(f"Segment: property {k} must be finite, got {v!r}")


def line_mesh(
    element: AbstractElement,
    segments: Sequence[Segment],
    origin: Sequence[float] | None = None,
    direction: Sequence[float] | None = None,
) -> Mesh:
    """Build a straight line mesh from ``origin`` along ``direction`` out of segments.

    Parameters
    ----------
    element : AbstractElement -- a line element (first parameter the length l)
    segments : sequence of Segment -- laid end to end
    origin : (dim,) -- first node position [m], default 0
    direction : (dim,) -- unit direction of the line, default the first axis

    Returns
    -------
    Mesh

    Examples
    --------
    >>> from ancf_core.elements.beam2d import Beam2D
    >>> m = line_mesh(Beam2D(), [Segment(1.0, 4, {"EA": 1e7, "EI": 1.0}, 1.0)])
    >>> m.n_elements, m.n_nodes
    (4, 5)
    """
    if len(segments) == 0:
        raise ValueError("line_mesh: at least one segment is needed")
    dim = element.dim
    o = np.zeros(dim) if origin is None else np.asarray(origin, dtype=float)
    d = np.eye(dim)[0] if direction is None else np.asarray(direction, dtype=float)
    if o.shape != (dim,) or d.shape != (dim,):
        raise ValueError(f"line_mesh: origin and direction must have {dim} components")
    nd = np.linalg.norm(d)
    if not nd > 0:
        raise ValueError("line_mesh: direction must be non-zero")
    d = d / nd
    stiff = element.param_names[1:]
    s_nodes = [0.0]
    params, dens, seg_id = [], [], []
    for i, seg in enumerate(segments):
        missing = [n for n in stiff if n not in seg.properties]
        unknown = [n for n in seg.properties if n not in stiff]
        if missing or unknown:
            raise ValueError(
                f"line_mesh: segment {i} of {element.name}: "
                f"missing {missing}, unknown {unknown}"
            )
        l = seg.length / seg.n_elements
        start = s_nodes[-1]
        s_nodes.extend(start + l * np.arange(1, seg.n_elements))
        s_nodes.append(start + seg.length)  # exact segment end, no round-off drift
        params += [[l, *(seg.properties[n] for n in stiff)]] * seg.n_elements
        dens += [seg.density] * seg.n_elements
        seg_id += [i] * seg.n_elements
    nodes = np.array([element.node_on_line(o + s * d, d) for s in s_nodes])
    n_el = len(params)
    conn = np.column_stack([np.arange(n_el), np.arange(1, n_el + 1)])
    return Mesh(element, nodes, conn, np.array(params), np.array(dens), np.array(seg_id))
