"""Input-driven loads: a model whose force depends on external inputs c through p.

This module owns the one generic hook by which a co-simulation input (or a tunable
parameter) drives a model: a load vector that the input scales. The model's force
``f(q, v, t, p)`` becomes

    f_c(q, v, t, [p; c]) = f(q, v, t, p) + B c ,

with ``B`` (n_free, k) constant load vectors on the free coordinates, one column per
input. Inputs thus enter the parameter vector that the compiled engine
(``ancf_core.solvers.engine``) already passes to every generated Function, so the same
engine runs a scene with inputs and without. ``load_columns_of`` finds the columns of a
scene parameter that enters the model's constant load linearly (a tip force, gravity):
``B[:, j] = F(param_j = 1) - F(param_j = 0)`` on the free coordinates, checked for
linearity. It does not know FMI (``fmu`` declares which scene parameter becomes which
input) and does not touch the model (the wrapper composes it).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

__all__ = ["InputDrivenSystem", "load_columns_of"]


class InputDrivenSystem:
    """A MechanicalSystem with input-scaled loads: f + B c (see the module docstring).

    Parameters
    ----------
    model : Model -- the underlying model (its force_function / tangent_function)
    loads : (n_free, k) array -- load vector per input on the free coordinates
        [N per unit of the input, or the generalized force's unit]
    c : (k,) array -- input values of the numeric ``force`` [input units]

    Raises
    ------
    ValueError -- loads of the wrong shape or not finite, c of the wrong size
    """

    def __init__(
        self, model, loads: NDArray[np.float64], c: Sequence[float] | None = None
    ) -> None:
        B = np.asarray(loads, dtype=float)
        if B.ndim != 2 or B.shape[0] != model.n_dof or not np.all(np.isfinite(B)):
            raise ValueError(
                f"InputDrivenSystem: loads must be a finite ({model.n_dof}, "
                f"k) array, got shape {B.shape}"
            )
        self.model = model
        self.loads = B
        self.n_inputs = B.shape[1]
        c = np.zeros(self.n_inputs) if c is None else np.asarray(c, dtype=float)
        if c.shape != (self.n_inputs,) or not np.all(np.isfinite(c)):
            raise ValueError(
                f"InputDrivenSystem: c must be {self.n_inputs} finite "
                f"numbers, got {c!r}"
            )
        self.c = c
        self.n_model_params = int(np.asarray(model.parameter_vector()).size)

    @property
    def n_dof(self) -> int:
        """Number of free coordinates."""
        return int(self.model.n_dof)

    def mass_matrix(self) -> sp.csc_matrix:
        """Return the model's constant mass matrix of the free coordinates."""
        return self.model.mass_matrix()

    def initial_state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return the model's reference state at rest."""
        return self.model.initial_state()

    def parameter_vector(self) -> NDArray[np.float64]:
        """Return [model parameters; c]."""
        return np.concatenate([self.model.parameter_vector(), self.c])

    def force(
        self, q: NDArray[np.float64], v: NDArray[np.float64], t: float
    ) -> NDArray[np.float64]:
        """Return f(q, v, t) + B c [N]."""
        return self.model.force(q, v, t) + self.loads @ self.c

    def force_function(self) -> ca.Function:
        """Return 'f'(q, v, t, [p; c]) = f(q, v, t, p) + B c (MX)."""
        f_fn = self.model.force_function()
        q, v, t = (f_fn.mx_in(i) for i in range(3))
        pc = ca.MX.sym("p", self.n_model_params + self.n_inputs)
        p, c = pc[: self.n_model_params], pc[self.n_model_params :]
        f = f_fn(q, v, t, p) + ca.mtimes(ca.DM(self.loads), c)
        return ca.Function("f", [q, v, t, pc], [f], ["q", "v", "t", "p"], ["f"])

    def tangent_function(self, element_tangent: str = "auto") -> ca.Function:
        """Return the model's (K, C) with the extended p (B c is constant)."""
        k_fn = self.model.tangent_function(element_tangent)
        q, v, t = (k_fn.mx_in(i) for i in range(3))
        pc = ca.MX.sym("p", self.n_model_params + self.n_inputs)
        K, C = k_fn(q, v, t, pc[: self.n_model_params])
        return ca.Function(
            "tangent", [q, v, t, pc], [K, C], ["q", "v", "t", "p"], ["K", "C"]
        )


def load_columns_of(
    build: Callable[[dict[str, float]], object], names: Sequence[str]
) -> tuple[object, NDArray[np.float64]]:
    """Return the model with ``names`` at zero and the load column of each name.

    ``build(values)`` returns a Model for scene parameters overriding its defaults
    (``values`` maps the names to numbers). Column j is the change of the model's
    constant load (``F_const`` on the free coordinates) when ``names[j]`` goes from 0
    to 1; it must be linear (checked at 2, relative 1e-12 of the largest load entry:
    the loads are sums of a few products, so round-off is all that may differ) and
    change nothing else (mass matrix, element parameters).

    Raises
    ------
    ValueError -- a name that does not enter the load linearly, or changes the mass
    """
    zero = {n: 0.0 for n in names}
    base = build(zero)
    cols = []
    for name in names:
        one, two = build({**zero, name: 1.0}), build({**zero, name: 2.0})
        free = base.elim.free
        F0, F1, F2 = (m.F_const[free] for m in (base, one, two))
        col = F1 - F0
        scale = max(np.abs(col).max(initial=0.0), np.abs(F2 - F0).max(initial=0.0))
        if scale == 0.0:
            raise ValueError(f"parameter {name!r} does not change the model's load")
        if np.abs((F2 - F0) - 2.0 * col).max() > 1e-12 * scale:
            raise ValueError(f"parameter {name!r} does not enter the load linearly")
        for m in (one, two):
            if (
                abs(m.mass_matrix() - base.mass_matrix()).max() > 0.0
                or not np.array_equal(m.parameter_vector(), base.parameter_vector())
                or m.n_dof != base.n_dof
            ):
                raise ValueError(
                    f"parameter {name!r} changes more than the load "
                    "(mass, stiffness or constraints)"
                )
        cols.append(col)
    return base, np.column_stack(cols) if cols else np.zeros((base.n_dof, 0))
