"""Generic assembly of element kernels over a mesh: one mapped call, sparse scatter.

The element Functions (energy, force, tangent) are mapped over all elements at once with
``Function.map`` and optionally compiled to C (:mod:`ancf_core.compile`); the results are
scattered into global vectors and a sparse matrix with index arrays computed once.  No
Python loop over elements runs in the hot path.  This module names no element family.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ancf_core.compile import compile_function
from ancf_core.model.mesh import Mesh


#: Element SX tangent kernels larger than this (instructions) are replaced by forward
#: derivatives of the force kernel in ``Model.tangent_function(element_tangent="auto")``:
#: Beam2D 4.2k, Cable3D 10.8k (kept: fast), Beam3D 130k (C compile of minutes).
TANGENT_KERNEL_MAX_INSTRUCTIONS = 50_000


def to_dm(matrix) -> ca.DM:
    """Return a CasADi DM of a SciPy sparse matrix in canonical form.

    CasADi aborts the whole process (not a Python exception) on a CSC matrix with
    unsorted row indices, as products of sparse matrices produce; sort them first.
    """
    m = sp.csc_matrix(matrix, copy=True)
    m.sum_duplicates()
    m.sort_indices()
    return ca.DM(m)


@dataclass(frozen=True)
class SparsePattern:
    """Scatter plan of element matrices into a CSC matrix of a given index subset.

    ``rows``/``cols`` select global indices (``index_map`` maps global -> local or -1).
    """

    n: int
    indptr: NDArray[np.int64]
    indices: NDArray[np.int64]
    keep: NDArray[np.bool_]  # which element-matrix entries land in this matrix
    slot: NDArray[np.int64]  # their position in the CSC data array

    @classmethod
    def build(
        cls, elem_dofs: NDArray[np.int64], index_map: NDArray[np.int64], n: int
    ) -> SparsePattern:
        n_el, n_dof = elem_dofs.shape
        rows = np.repeat(elem_dofs, n_dof, axis=1).ravel()  # entry (e, i, j) -> dof i
        cols = np.tile(elem_dofs, (1, n_dof)).ravel()
        r, c = index_map[rows], index_map[cols]
        keep = (r >= 0) & (c >= 0)
        key = c[keep].astype(np.int64) * n + r[keep]  # CSC order: column-major
        uniq, slot = np.unique(key, return_inverse=True)
        indices = (uniq % n).astype(np.int64)
        counts = np.bincount((uniq // n).astype(np.int64), minlength=n)
        indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        return cls(n, indptr, indices, keep, slot.astype(np.int64))

    def assemble(self, element_matrices: NDArray[np.float64]) -> sp.csc_matrix:
        """Return the CSC matrix from element matrices laid out (n_el, n_dof, n_dof)."""
        data = np.bincount(
            self.slot,
            weights=element_matrices.reshape(-1)[self.keep],
            minlength=self.indices.size,
        )
        return sp.csc_matrix((data, self.indices, self.indptr), shape=(self.n, self.n))


def jacobian_by_forward(fn: ca.Function, wrt: int | tuple[int, ...] = 0) -> ca.Function:
    """Return the Jacobian of fn's output 0 w.r.t. its input ``wrt``, column by column.

    One directional derivative ``fn.forward(1)`` per column, called with unit seeds, in
    an MX Function of fn's inputs: generated C holds that derivative once (about 3x fn)
    and calls it n times, where fn's SX Jacobian is one function of about n x fn lines
    (130k for the 14-DOF Beam3D force, which gcc -O2 takes minutes over).  The same
    numbers as ``ca.jacobian`` (forward mode either way); the FMU builder uses it too.

    Parameters
    ----------
    fn : casadi.Function -- output 0 is differentiated
    wrt : int or tuple of int -- the input(s) to differentiate with respect to; a
        tuple gives one output per input, in that order

    Returns
    -------
    casadi.Function -- 'jac_<name>'(fn's inputs) -> (size1_out(0), size1_in(wrt)) each

    Examples
    --------
    >>> x = ca.SX.sym("x", 2)
    >>> f = ca.Function("f", [x], [ca.vertcat(x[0] * x[1], x[1] ** 2)])
    >>> jacobian_by_forward(f)([2.0, 3.0]).full().tolist()
    [[3.0, 2.0], [0.0, 6.0]]
    """
    inputs = (wrt,) if isinstance(wrt, int) else tuple(wrt)
    ins = [ca.MX.sym(fn.name_in(i), fn.sparsity_in(i)) for i in range(fn.n_in())]
    outs = fn.call(ins)
    d1 = fn.forward(1)
    jacs = []
    for k in inputs:
        cols = []
        for j in range(fn.size1_in(k)):
            seeds = [ca.DM.zeros(fn.sparsity_in(i)) for i in range(fn.n_in())]
            seeds[k][j] = 1.0
            cols.append(d1.call([*ins, *outs, *seeds])[0])
        jacs.append(ca.horzcat(*cols))
    names = [fn.name_in(i) for i in range(fn.n_in())]
    out_names = [f"d{fn.name_out(0)}_d{fn.name_in(k)}" for k in inputs]
    return ca.Function(f"jac_{fn.name()}", ins, jacs, names, out_names)


class Assembler:
    """Evaluate mapped element kernels and scatter them into global arrays.

    Parameters
    ----------
    mesh : Mesh
    compiled : bool -- compile the element kernels to C (cached); False uses CasADi's VM
    cache_dir : path, optional -- compiled-library cache (see :mod:`ancf_core.compile`)
    """

    def __init__(self, mesh: Mesh, compiled: bool = True, cache_dir=None) -> None:
        self.mesh = mesh
        self.compiled = bool(compiled)
        el = mesh.element
        n_el = mesh.n_elements
        self.elem_dofs = mesh.element_dofs
        self._flat_dofs = self.elem_dofs.T.ravel(order="F")  # (n_dof, n_el) column-major
        self._cache_dir = cache_dir
        self._tag = f"{el.cache_tag()}_x{n_el}"
        self._maps: dict[str, ca.Function] = {}
        self.n = mesh.n_coordinates

    def _mapped(self, key: str) -> ca.Function:
        """Return the mapped element kernel ``key``, compiled on first use.

        Compiling lazily keeps a model that only runs the compiled engine (which
        generates its own C) from compiling kernels it never calls. A tangent kernel of
        more than ``TANGENT_KERNEL_MAX_INSTRUCTIONS`` SX instructions (Beam3D: 130k, 6-7
        min of gcc) is replaced by forward derivatives of the force kernel
        (:func:`jacobian_by_forward`): the same numbers from a fraction of the C.
        """
        fn = self._maps.get(key)
        if fn is not None:
            return fn
        k = self.mesh.element.kernels
        kernel = {"energy": k.energy, "force": k.force, "tangent": k.tangent}[key]
        if (key == "tangent" and kernel.is_a("SXFunction")
                and kernel.n_instructions() > TANGENT_KERNEL_MAX_INSTRUCTIONS):
            kernel = jacobian_by_forward(k.force, 0)
        if self.compiled:
            # compiled once per element type; the map loop runs in CasADi, so no
            # recompilation per mesh size
            kernel = compile_function(kernel, cache_dir=self._cache_dir)
        n_el = self.mesh.n_elements
        name = {"energy": "U", "force": "Q", "tangent": "K"}[key]
        reduce = [0] if key == "energy" else []
        fn = kernel.map(f"{name}_map_{self._tag}", "serial", n_el, [], reduce)
        self._maps[key] = fn
        return fn

    @property
    def _energy_fn(self) -> ca.Function:
        return self._mapped("energy")

    @property
    def _force_fn(self) -> ca.Function:
        return self._mapped("force")

    @property
    def _tangent_fn(self) -> ca.Function:
        return self._mapped("tangent")

    # --------------------------------------------------------------- evaluation
    def element_coordinates(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return element coordinates as a (n_dof, n_el) array."""
        return q[self.elem_dofs].T

    def energy(self, q: NDArray[np.float64], params: NDArray[np.float64]) -> float:
        """Return the total strain energy [J]; params is (n_params, n_el)."""
        return float(np.sum(np.asarray(self._energy_fn(self.element_coordinates(q), params))))

    def element_energies(
        self, q: NDArray[np.float64], params: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Return the strain energy of each element [J]."""
        fn = self.mesh.element.kernels.energy.map(self.mesh.n_elements, "serial")
        return np.asarray(fn(self.element_coordinates(q), params)).ravel()

    def force(self, q: NDArray[np.float64], params: NDArray[np.float64]) -> NDArray[np.float64]:
        """Return the global elastic force Q(q) = dU/dq, (n,)."""
        Qe = np.asarray(self._force_fn(self.element_coordinates(q), params))
        return np.bincount(self.elem_dofs.ravel(), weights=Qe.T.ravel(), minlength=self.n)

    def element_tangents(
        self, q: NDArray[np.float64], params: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Return element tangents dQ_e/de as a (n_el, n_dof, n_dof) array."""
        Ke = np.asarray(self._tangent_fn(self.element_coordinates(q), params))
        n_dof = self.elem_dofs.shape[1]
        # Ke is (n_dof, n_dof * n_el): blocks side by side; K_e symmetric.
        return Ke.reshape(n_dof, -1, n_dof).transpose(1, 0, 2)

    def pattern(self, index_map: NDArray[np.int64], n: int) -> SparsePattern:
        """Return the scatter plan of tangents onto the coordinates selected by index_map."""
        return SparsePattern.build(self.elem_dofs, index_map, n)

    # ---------------------------------------------------------------- symbolic
    def symbolic_force(self, q: ca.MX, params: ca.MX) -> ca.MX:
        """Return the global elastic force as an MX expression of q (n,) and params.

        The element kernel stays an SX Function mapped in MX, so that generated C code
        contains the kernel once and compiles in about constant time (DESIGN.md).
        """
        n_el = self.mesh.n_elements
        n_dof = self.elem_dofs.shape[1]
        E = ca.reshape(q[self.elem_dofs.ravel().tolist()], n_dof, n_el)
        Qe = self.mesh.element.kernels.force.map(n_el, "serial")(E, params)
        rows = self.elem_dofs.ravel()
        cols = np.arange(rows.size)
        A = to_dm(sp.csc_matrix((np.ones(rows.size), (rows, cols)), shape=(self.n, rows.size)))
        return ca.mtimes(A, ca.vec(Qe))

    def symbolic_tangents(self, q: ca.MX, params: ca.MX) -> ca.MX:
        """Return the element tangents dQ_e/de as an MX expression of q (n,) and params.

        (n_dof, n_dof * n_el), blocks side by side as ``element_tangents`` maps them;
        from the force kernel's forward derivative, one unit seed per DOF
        (:func:`jacobian_by_forward`), not the SX tangent kernel: equal numbers, and
        generated C a fraction of the size (the 16-element rotating strip's
        generalized-alpha step: 39k instead of 146k lines, gcc 9.5 s instead of 236 s).
        The price is run time: each derivative call recomputes the force, so that step
        took 0.71 s instead of 0.42 s CPU per 100 steps (4 full Newton iterations).
        """
        n_el = self.mesh.n_elements
        n_dof = self.elem_dofs.shape[1]
        E = ca.reshape(q[self.elem_dofs.ravel().tolist()], n_dof, n_el)
        tangent = jacobian_by_forward(self.mesh.element.kernels.force, 0)
        return tangent.map(n_el, "serial")(E, params)
