"""Input-driven models: a model whose force depends on external inputs c through p.

This module owns the one generic hook by which co-simulation inputs (and tunable
parameters) drive a model. The model's force ``f(q, v, t, p)`` becomes

    s(c) M a = f_c = B^T [F(q_full, v_full, t, p * r(c)) + sum_k T_k(q_full, v_full, t, c)]
                     + s(c) L c ,

all of it entering the parameter vector [p; c] that the compiled engine
(``ancf_core.solvers.engine``) passes to every generated Function, so the same engine
runs a scene with inputs and without, its tangent handling every term:

* load columns L (n_free, k): constant load vectors scaled by an input (a tip force,
  gravity); ``load_columns_of`` finds those of a scene parameter that enters the model's
  constant load linearly, ``L[:, j] = F(param_j = 1) - F(param_j = 0)``;
* input terms T_k: forces on the mesh coordinates that depend on the inputs in any way
  (a rotating frame's centrifugal and Coriolis forces at the input rate,
  ``frame_rate_term``; Rayleigh damping with tunable ratios, ``rayleigh_term``;
  Kelvin-Voigt damping with a tunable retardation time, ``kelvin_voigt_term``; a servo
  spring towards a commanded displacement, the scene's own force);
* element parameter factors r(c) (n_params,): tunable stiffnesses scale the rows of the
  model's element parameter matrix (its p);
* a mass factor s(c): a tunable density with M = s M_ref (M stays the constant
  build-time matrix, the force is divided by s); the load columns are then mass
  proportional (gravity) and the terms give true forces (a mass-proportional term
  multiplies by s itself).

It does not know FMI (``fmu`` declares which scene parameter becomes which input) and
does not touch the model (the wrapper composes it).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

__all__ = [
    "InputDrivenSystem",
    "load_columns_of",
    "frame_rate_term",
    "rayleigh_term",
    "kelvin_voigt_term",
    "axis_cross_matrix",
]

#: an input term: (q_full, v_full, t, c) -> applied force on the mesh coordinates (MX)
Term = Callable[[ca.MX, ca.MX, ca.MX, ca.MX], ca.MX]


class InputDrivenSystem:
    """A MechanicalSystem driven by inputs c (see the module docstring).

    Parameters
    ----------
    model : Model -- the underlying model (its force_function / tangent_function)
    loads : (n_free, k) array -- load vector per input on the free coordinates
        [N per unit of the input, or the generalized force's unit]
    c : (k,) array -- input values of the numeric ``force`` [input units]
    terms : sequence of Term -- input-dependent forces on the mesh coordinates [N]
    element_factors : callable c -> (n_params,) MX, optional -- factors of the rows of
        the element parameter matrix [1]
    mass_factor : callable c -> MX, optional -- s with M = s M_ref [1]
    loads_full : (n, k) array, optional -- the load columns on all mesh coordinates
        (for the support reactions; default: zero on the held rows)

    Raises
    ------
    ValueError -- loads of the wrong shape or not finite, c of the wrong size
    """

    def __init__(
        self,
        model,
        loads: NDArray[np.float64],
        c: Sequence[float] | None = None,
        *,
        terms: Sequence[Term] = (),
        element_factors: Callable[[ca.MX], ca.MX] | None = None,
        mass_factor: Callable[[ca.MX], ca.MX] | None = None,
        loads_full: NDArray[np.float64] | None = None,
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
        self.terms = tuple(terms)
        self.element_factors = element_factors
        self.mass_factor = mass_factor
        n = model.elim.n
        if loads_full is None:
            loads_full = np.zeros((n, self.n_inputs))
            loads_full[model.elim.free] = B
        self.loads_full = np.asarray(loads_full, dtype=float)
        if self.loads_full.shape != (n, self.n_inputs):
            raise ValueError(
                f"InputDrivenSystem: loads_full must be ({n}, {self.n_inputs}), got "
                f"{self.loads_full.shape}"
            )

    @property
    def n_dof(self) -> int:
        """Number of free coordinates."""
        return int(self.model.n_dof)

    def mass_matrix(self) -> sp.csc_matrix:
        """Return the model's constant (build-time) mass matrix of the free coordinates."""
        return self.model.mass_matrix()

    def initial_state(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Return the model's reference state at rest."""
        return self.model.initial_state()

    def parameter_vector(self) -> NDArray[np.float64]:
        """Return [model parameters; c]."""
        return np.concatenate([self.model.parameter_vector(), self.c])

    def _split(self, pc: ca.MX) -> tuple[ca.MX, ca.MX]:
        p, c = pc[: self.n_model_params], pc[self.n_model_params :]
        if self.element_factors is not None:
            rows = int(self.model.params.shape[0])
            n_el = self.n_model_params // rows
            p = p * ca.repmat(self.element_factors(c), n_el, 1)
        return p, c

    def _mass(self, c: ca.MX) -> ca.MX | float:
        return 1.0 if self.mass_factor is None else self.mass_factor(c)

    def full_state(self, q: ca.MX, v: ca.MX) -> tuple[ca.MX, ca.MX]:
        """Return (q_full, v_full) of free q, v (MX; held rows at their reference)."""
        return self._full(q, v, None)

    def _full(self, q: ca.MX, v: ca.MX, t: ca.MX) -> tuple[ca.MX, ca.MX]:
        """Return (q_full, v_full) of free q, v (held rows at their reference)."""
        elim = self.model.elim
        if elim.has_motion and self.terms:
            raise ValueError(
                "InputDrivenSystem: input terms on a model with prescribed motion"
            )
        Bf = _selection(elim.n, elim.free)
        qf = ca.mtimes(Bf, q) + ca.DM(self._held_reference())
        return qf, ca.mtimes(Bf, v)

    def _held_reference(self) -> NDArray[np.float64]:
        elim = self.model.elim
        ref = np.zeros(elim.n)
        ref[elim.fixed] = elim.fixed_reference
        return ref

    def full_force_function(self) -> ca.Function:
        """Return 'F'(q, v, t, [p; c]): the true applied force on all mesh coordinates
        [N] (s M_full a_full - F is the support reaction on the held rows)."""
        f_fn = self.model.force_function(full=True)
        q, v, t = (f_fn.mx_in(i) for i in range(3))
        pc = ca.MX.sym("p", self.n_model_params + self.n_inputs)
        p, c = self._split(pc)
        F = f_fn(q, v, t, p) + self._mass(c) * ca.mtimes(ca.DM(self.loads_full), c)
        if self.terms:
            qf, vf = self._full(q, v, t)
            for term in self.terms:
                F = F + term(qf, vf, t, c)
        return ca.Function("F", [q, v, t, pc], [F], ["q", "v", "t", "p"], ["F"])

    def force(
        self, q: NDArray[np.float64], v: NDArray[np.float64], t: float
    ) -> NDArray[np.float64]:
        """Return f(q, v, t) at c (per unit mass factor, M_ref a = f) [N]."""
        if not (self.terms or self.element_factors or self.mass_factor):
            return self.model.force(q, v, t) + self.loads @ self.c
        return np.asarray(
            self.force_function()(q, v, t, self.parameter_vector()), dtype=float
        ).ravel()

    def force_function(self) -> ca.Function:
        """Return 'f'(q, v, t, [p; c]) with M_ref a = f (MX; module docstring)."""
        f_fn = self.model.force_function()
        q, v, t = (f_fn.mx_in(i) for i in range(3))
        pc = ca.MX.sym("p", self.n_model_params + self.n_inputs)
        p, c = self._split(pc)
        s = self._mass(c)
        f = f_fn(q, v, t, p)
        if self.terms:
            f = f + self._terms_free(q, v, t, c)
        if self.mass_factor is not None:
            f = f / s
        f = f + ca.mtimes(ca.DM(self.loads), c)
        return ca.Function("f", [q, v, t, pc], [f], ["q", "v", "t", "p"], ["f"])

    def _terms_free(self, q: ca.MX, v: ca.MX, t: ca.MX, c: ca.MX) -> ca.MX:
        qf, vf = self._full(q, v, t)
        F = 0
        for term in self.terms:
            F = F + term(qf, vf, t, c)
        return F[self.model.elim.free.tolist()]

    def tangent_function(self, element_tangent: str = "auto") -> ca.Function:
        """Return (K, C) = (-df/dq, -df/dv): the model's (element tangents) plus AD of
        the input terms' own small graph, divided by the mass factor."""
        k_fn = self.model.tangent_function(element_tangent)
        q, v, t = (k_fn.mx_in(i) for i in range(3))
        pc = ca.MX.sym("p", self.n_model_params + self.n_inputs)
        p, c = self._split(pc)
        K, C = k_fn(q, v, t, p)
        if self.terms:
            fx = self._terms_free(q, v, t, c)
            K = K - ca.jacobian(fx, q)
            C = C - ca.jacobian(fx, v)
        if self.mass_factor is not None:
            s = self._mass(c)
            K, C = K / s, C / s
        return ca.Function(
            "tangent", [q, v, t, pc], [K, C], ["q", "v", "t", "p"], ["K", "C"]
        )


def _selection(n: int, rows: NDArray[np.int64]) -> ca.DM:
    """Return the (n, rows.size) 0/1 matrix placing a vector on ``rows``."""
    A = sp.csc_matrix((np.ones(rows.size), (rows, np.arange(rows.size))), (n, rows.size))
    return ca.DM(A)


def axis_cross_matrix(mesh, axis: int = 2) -> sp.csr_matrix:
    """Return J = e_axis x (.) on every nodal vector of the mesh coordinates (sparse;
    the J of ``ancf_core.model.rotating_frame.RotatingFrameForces``: its Coriolis
    tangent at unit rate and unit mass is 2 J)."""
    from ancf_core.model.rotating_frame import RotatingFrameForces

    n = mesh.n_coordinates
    unit = RotatingFrameForces(mesh, sp.identity(n, format="csc"), 1.0, axis=axis)
    zero = np.zeros(n)
    return (0.5 * unit.jacobians(zero, zero, 0.0)[1]).tocsr()


def frame_rate_term(
    mesh, M_full, axis: int, index: int, mass_factor: Callable | None = None
) -> Term:
    """Return the centrifugal and Coriolis forces of a frame turning at the input rate.

    With omega = c[index] held constant (no Euler force): omega^2 M P q - 2 omega M J v,
    the forces of ``ancf_core.model.rotating_frame.RotatingFrameForces`` (built once at
    unit rate: its q part is M P q, its v part -2 M J v) [N]; times the mass factor
    s = mass_factor(c) when the density is an input (M = s M_ref).
    """
    from ancf_core.model.rotating_frame import RotatingFrameForces

    unit = RotatingFrameForces(mesh, M_full, 1.0, axis=axis)

    def term(qf: ca.MX, vf: ca.MX, t: ca.MX, c: ca.MX) -> ca.MX:
        w = c[index]
        zero = ca.DM.zeros(qf.shape[0])
        F = w * w * unit.symbolic(qf, zero, t) + w * unit.symbolic(zero, vf, t)
        return F if mass_factor is None else mass_factor(c) * F

    return term


def rayleigh_term(
    model,
    omega12: tuple[float, float],
    zeta: tuple[int, int],
    stiffness_factor: Callable | None = None,
    mass_factor: Callable | None = None,
) -> Term:
    """Return -(alpha M_full + beta K0) v_full with the damping ratios as inputs.

    alpha, beta are linear in (zeta1, zeta2) = c[zeta]: ``ancf_core.model.damping.
    rayleigh_coefficients`` at unit ratios gives the basis. A tunable stiffness
    (sE = stiffness_factor(c), K0 = sE K0_ref) and density (s = mass_factor(c))
    scale the modal frequencies by r = sqrt(sE / s), so alpha -> r alpha, beta -> beta / r
    keeps the ratios (exact: the modes are those of the unstressed reference state).

    Parameters
    ----------
    model : Model -- its M_full and K0 = tangent_full(q_ref) at the build values
    omega12 : (2,) -- its first two undamped angular frequencies [rad s-1]
    """
    from ancf_core.model.damping import rayleigh_coefficients

    a1, b1 = rayleigh_coefficients(omega12[0], omega12[1], 1.0, 0.0)
    a2, b2 = rayleigh_coefficients(omega12[0], omega12[1], 0.0, 1.0)
    M = ca.DM(sp.csc_matrix(model.M_full))
    K0 = ca.DM(sp.csc_matrix(model.tangent_full(model.q_ref)))

    def term(qf: ca.MX, vf: ca.MX, t: ca.MX, c: ca.MX) -> ca.MX:
        z1, z2 = c[zeta[0]], c[zeta[1]]
        sE = 1.0 if stiffness_factor is None else stiffness_factor(c)
        s = 1.0 if mass_factor is None else mass_factor(c)
        r = ca.sqrt(sE / s)
        alpha = r * (a1 * z1 + a2 * z2)
        beta = (b1 * z1 + b2 * z2) / r
        return -(alpha * s * ca.mtimes(M, vf) + beta * sE * ca.mtimes(K0, vf))

    return term


def kelvin_voigt_term(
    mesh, eta: int, element_factors: Callable[[ca.MX], ca.MX] | None = None
) -> Term:
    """Return Kelvin-Voigt strain-rate damping with the retardation time c[eta] [s].

    The element's viscous force kernel (as ``ancf_core.model.kelvin_voigt.
    KelvinVoigtDamping``) on the element parameters scaled by ``element_factors`` (the
    damping stress is eta times the tuned stiffness times the strain rate).
    """
    dofs = mesh.element_dofs
    n_el, n_dof = dofs.shape
    P0 = np.ascontiguousarray(mesh.params.T)
    rows = dofs.ravel()
    A = _selection(mesh.n_coordinates, rows)
    fe = mesh.element.viscous_kernels.force

    def term(qf: ca.MX, vf: ca.MX, t: ca.MX, c: ca.MX) -> ca.MX:
        P = ca.DM(P0)
        if element_factors is not None:
            P = P * ca.repmat(element_factors(c), 1, n_el)
        E = ca.reshape(qf[rows.tolist()], n_dof, n_el)
        Ve = ca.reshape(vf[rows.tolist()], n_dof, n_el)
        Fe = fe.map(n_el, "serial")(E, Ve, P)
        return c[eta] * ca.mtimes(A, ca.vec(Fe))

    return term


def load_columns_of(
    build: Callable[[dict[str, float]], object],
    names: Sequence[str],
    full: bool = False,
) -> tuple[object, NDArray[np.float64]]:
    """Return the model with ``names`` at zero and the load column of each name.

    ``build(values)`` returns a Model for scene parameters overriding its defaults
    (``values`` maps the names to numbers). Column j is the change of the model's
    constant load (``F_const`` on the free coordinates; ``full``: on all) when ``names[j]`` goes from 0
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
        free = slice(None) if full else base.elim.free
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
    n = base.elim.n if full else base.n_dof
    return base, np.column_stack(cols) if cols else np.zeros((n, 0))
