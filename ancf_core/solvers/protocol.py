"""The ``MechanicalSystem`` protocol that every integrator and solver takes.

This module owns only the interface (see docs/CONTRACTS.md); it implements no system.
The semi-discrete equations of motion have a constant mass matrix,

    M a = f(q, v, t),

q the free coordinates (fixed and prescribed coordinates already eliminated), v = dq/dt,
a = dv/dt; f holds every generalized force except the inertia of the free coordinates
(applied loads, gravity, minus elastic and damping forces, minus the coupling M_fp
a_p(t) to prescribed coordinates).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

__all__ = ["MechanicalSystem", "check_system"]


@runtime_checkable
class MechanicalSystem(Protocol):
    """Semi-discrete equations of motion M a = f(q, v, t) with constant M.

    Attributes
    ----------
    n_dof : int -- number of free coordinates n

    Notes
    -----
    ``force(q, v, t)`` must equal ``force_function()(q, v, t, parameter_vector())``
    numerically. ``energies`` is optional; integrators never call it.
    """

    n_dof: int

    def mass_matrix(self) -> sp.csc_matrix:
        """Return the constant, symmetric positive definite mass matrix (n, n)."""
        ...

    def force(
        self, q: NDArray[np.float64], v: NDArray[np.float64], t: float
    ) -> NDArray[np.float64]:
        """Return f(q, v, t), shape (n,)."""
        ...

    def force_jacobians(
        self, q: NDArray[np.float64], v: NDArray[np.float64], t: float
    ) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """Return (K, C) with K = -df/dq and C = -df/dv, each (n, n) sparse."""
        ...

    def initial_state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return (q0, v0), each shape (n,)."""
        ...

    def force_function(self) -> ca.Function:
        """Return the symbolic force 'f': [q (n), v (n), t (1), p (n_p)] -> [f (n)]."""
        ...

    def parameter_vector(self) -> NDArray[np.float64]:
        """Return the numeric parameter vector p (n_p,) for ``force_function``."""
        ...


def check_system(system: object) -> MechanicalSystem:
    """Validate that ``system`` implements the protocol with consistent shapes.

    Parameters
    ----------
    system : object -- candidate MechanicalSystem

    Returns
    -------
    MechanicalSystem
        The same object, for chaining.

    Raises
    ------
    TypeError
        If a protocol member is missing.
    ValueError
        If n_dof, the mass matrix or the initial state have inconsistent shapes or
        non-finite values.
    """
    if not isinstance(system, MechanicalSystem):
        missing = [
            name
            for name in (
                "n_dof",
                "mass_matrix",
                "force",
                "force_jacobians",
                "initial_state",
                "force_function",
                "parameter_vector",
            )
            if not hasattr(system, name)
        ]
        raise TypeError(
            f"system={type(system).__name__} does not implement MechanicalSystem; "
            f"missing {missing}"
        )
    n = system.n_dof
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"system.n_dof={n!r} must be a positive integer")
    M = system.mass_matrix()
    if M.shape != (n, n):
        raise ValueError(
            f"system.mass_matrix() has shape {M.shape}, expected ({n}, {n})"
        )
    q0, v0 = system.initial_state()
    for name, x in (("q0", q0), ("v0", v0)):
        x = np.asarray(x)
        if x.shape != (n,):
            raise ValueError(
                f"initial state {name} has shape {x.shape}, expected ({n},)"
            )
        if not np.all(np.isfinite(x)):
            raise ValueError(f"initial state {name} contains non-finite values")
    return system
