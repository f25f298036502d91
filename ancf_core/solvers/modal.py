"""Linear modal analysis about a configuration: K_t phi = omega^2 M phi.

Uses the generated tangent stiffness (including the geometric stiffness of a prestressed
state) and the constant mass matrix, both restricted to the free coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as la
import scipy.sparse.linalg as spla
from numpy.typing import NDArray


@dataclass(frozen=True)
class ModalResult:
    """Natural frequencies and mass-normalized mode shapes.

    Attributes
    ----------
    frequency : (k,) ndarray -- natural frequencies [Hz], ascending
    omega : (k,) ndarray -- angular frequencies [rad s-1]
    shapes : (n, k) ndarray -- mode shapes on the free coordinates, phi^T M phi = 1
    """

    frequency: NDArray[np.float64]
    omega: NDArray[np.float64]
    shapes: NDArray[np.float64]


def solve_modes(model, q_full=None, count: int = 6, dense_limit: int = 1500) -> ModalResult:
    """Compute the ``count`` lowest natural frequencies about ``q_full``.

    Parameters
    ----------
    model : Model
    q_full : (n_full,) ndarray, optional -- configuration (default: reference)
    count : int -- number of modes, >= 1
    dense_limit : int -- dense symmetric eigensolver up to this many coordinates, sparse
        shift-invert Lanczos above

    Returns
    -------
    ModalResult

    Raises
    ------
    ValueError -- bad count; the tangent is not positive semidefinite enough to give
        real frequencies (a negative eigenvalue is reported, not hidden).
    """
    if isinstance(count, bool) or not isinstance(count, int | np.integer) or count < 1:
        raise ValueError(f"solve_modes: count must be a positive integer, got {count!r}")
    n = model.n_dof
    if count > n:
        raise ValueError(f"solve_modes: count {count} exceeds the {n} free coordinates")
    qf = model.q_ref if q_full is None else np.asarray(q_full, dtype=float)
    K = model.stiffness(qf)
    M = model.mass_matrix()
    # The lowest eigenvalues are computed from the inverse problem M phi = (1/lambda) K phi:
    # with EA >> EI the stiffness is ill-conditioned (cond ~ EA L^2 n^2 / EI) and the
    # direct problem loses the low frequencies to round-off (about 1e-5 relative at 64
    # elements, EA / EI = 1e7); the inverse one keeps them to ~1e-12.
    # K is shifted by s M (s > 0, relative 1e-8 of the diagonals' ratio): a model with a
    # rigid-body mode (a pinned pendulum) has a singular K, whose Cholesky factorization
    # can succeed on round-off and then give wrong frequencies (3 % at 32 elements,
    # tests/ancf_core/test_modal_rigid.py); K + s M is positive definite there, and the
    # shift leaves the eigenvectors unchanged and moves every eigenvalue by s exactly.
    if n <= dense_limit or count >= n - 1:
        Kd, Md = K.toarray(), M.toarray()
        shift = 1e-8 * float(np.max(np.abs(np.diag(Kd)))) / float(
            max(np.max(np.abs(np.diag(Md))), 1e-300)
        )
        try:
            mu, phi = la.eigh(Md, Kd + shift * Md, subset_by_index=[n - count, n - 1])
            lam, phi = 1.0 / mu[::-1] - shift, phi[:, ::-1]
        except la.LinAlgError:  # K + s M not positive definite: an unstable state
            lam, phi = la.eigh(Kd, Md, subset_by_index=[0, count - 1])
    else:
        lam, phi = spla.eigsh(K, k=count, M=M, sigma=0.0, which="LM")
        order = np.argsort(lam)
        lam, phi = lam[order], phi[:, order]
    # mass-normalize (eigh(M, K) normalizes against K)
    phi = phi / np.sqrt(np.einsum("ik,ik->k", phi, M @ phi))
    scale = max(abs(lam).max(), 1e-300)
    if np.any(lam < -1e-9 * scale):
        raise ValueError(
            f"solve_modes: tangent stiffness has a negative eigenvalue {lam.min():.6g} "
            "(unstable configuration): no real natural frequency"
        )
    omega = np.sqrt(np.clip(lam, 0.0, None))
    return ModalResult(omega / (2 * np.pi), omega, phi)
