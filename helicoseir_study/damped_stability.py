"""3D stability of the rotating chain's quasi-equilibria with its damping models.

The undamped 3D stability (:func:`helicoseir_study.chain.gyroscopic_stability`) can be
*gyroscopic*: K_eff = K - omega^2 M P has negative eigenvalues (the straight chain
above omega_1, the higher branches), yet the Coriolis coupling keeps every eigenvalue
on the imaginary axis.  Whether an experiment holds such a shape depends on where its
damping acts (Kelvin-Tait-Chetaev; Zajac; Ziegler's destabilization paradox for the
limit of vanishing damping):

* damping in the rotating frame, on velocities relative to the chain's own rotation --
  the scene's strain-rate (Kelvin-Voigt) damping, internal friction -- destroys
  gyroscopic stabilization however small it is: with it, every negative eigenvalue of
  K_eff that is not cancelled in pairs by the gyroscopic coupling gives a growing mode
  (the straight chain whirls off above omega_1, the Jeffcott rotor's internal-damping
  instability above its critical speed);
* damping in the inertial frame, on absolute velocities -- air drag -- keeps it: in the
  rotating frame it adds c M v and the circulatory force c omega M J q, and with it
  alone the straight chain stays stable; with both, the straight chain is stable up to
  omega_1 (1 + c_e / c_i) (modal external over internal damping; Kimball, Jeffcott).

Linearized about the undamped shape (Kelvin-Voigt damping vanishes at rest in the
rotating frame; drag shifts a bent shape by O(c), which changes K only conservatively,
so growth rates are exact to first order in the damping):

    M x'' + (G + D_kv(q) + c M) x' + (K_eff + c omega M J) x = 0.

This module owns the damping models of that analysis and the verdict per point; it does
not run the continuation (:mod:`helicoseir_study.study`).

References
----------
Meirovitch, Methods of Analytical Dynamics (1970), sec. 6.12 (Kelvin-Tait-Chetaev);
Kirillov, Nonconservative Stability Problems of Modern Physics (2013), ch. 1 and 4
(destabilization paradox, rotating shafts with internal and external damping).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import xarray as xr

from ancf_core.model.kelvin_voigt import KelvinVoigtDamping
from helicoseir_study.chain import ChainModel


@dataclass(frozen=True)
class DampingModels:
    """The chain's damping: where it acts decides which 3D stability applies.

    Parameters
    ----------
    eta : float -- Kelvin-Voigt retardation time [s] (strain-rate damping; acts in the
        rotating frame), >= 0; the helicoseir scene's default is 0.02 s
    drag : float -- linear air drag per unit mass c / mu [s-1] on the absolute velocity
        (acts in the inertial frame), >= 0; the helicoseir scene has none
    """

    eta: float = 0.0
    drag: float = 0.0

    def __post_init__(self) -> None:
        for name in ("eta", "drag"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.number):
                raise ValueError(f"DampingModels: {name} must be a number, got {v!r}")
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(
                    f"DampingModels: {name} must be finite and >= 0, got {v!r}"
                )

    @property
    def verdict(self) -> str:
        """Which 3D stability applies to a chain with these damping models, and why."""
        if self.eta > 0 and self.drag > 0:
            return (
                "damped 3D stability (strain-rate and air-drag damping): damping in "
                "the rotating frame destroys gyroscopic stabilization unless the "
                "inertial-frame damping outweighs it"
            )
        if self.eta > 0:
            return (
                "damped 3D stability (strain-rate damping acts in the rotating "
                "frame: gyroscopic stabilization is destroyed, Kelvin-Tait-Chetaev)"
            )
        if self.drag > 0:
            return (
                "damped 3D stability (air drag acts in the inertial frame: "
                "gyroscopic stabilization is kept)"
            )
        return "undamped 3D stability (gyroscopic; no damping model)"


class DampedChainStability:
    """Damped 3D stability of quasi-equilibria of one 3D chain model.

    Parameters
    ----------
    chain : ChainModel -- the unrestricted 3D cable model
    models : DampingModels
    """

    def __init__(self, chain: ChainModel, models: DampingModels) -> None:
        if chain.dim != 3 or chain.planar:
            raise ValueError(
                "DampedChainStability: needs the unrestricted 3D chain model"
            )
        if not isinstance(models, DampingModels):
            raise TypeError(f"models must be DampingModels, got {models!r}")
        self.chain = chain
        self.models = models
        self._kv = (
            KelvinVoigtDamping(chain.model.mesh, models.eta) if models.eta > 0 else None
        )

    def matrices(self, q: np.ndarray, omega: float):
        """Return sparse (M, C, K) of the damped linearization about q at omega."""
        chain = self.chain
        K, C = chain.jacobians(q, np.zeros(chain.n_dof), omega)
        free = chain.model.elim.free
        if self._kv is not None:
            C = C + self._kv.matrix(chain.model.expand(q))[free][:, free]
        if self.models.drag > 0:
            c = self.models.drag
            C = C + c * chain.M
            K = K + (0.5 * c * omega) * chain.G  # chain.G = 2 M J at 1 rad/s
        return chain.M.tocsc(), sp.csc_matrix(C), sp.csc_matrix(K)

    def eigenvalues(
        self, q: np.ndarray, omega: float, count: int | None = 40
    ) -> np.ndarray:
        """Return eigenvalues s [rad s-1] of the damped linearization.

        ``count=None``: all 2 n (dense); otherwise the ``count`` of smallest modulus
        by shift-invert Arnoldi (the soft modes, where damping destabilizes; as
        :func:`helicoseir_study.chain.gyroscopic_eigenvalues`), dense if it fails.
        """
        M, C, K = self.matrices(q, omega)
        n = M.shape[0]
        if count is None or count >= 2 * n - 2:
            lu = sla.cho_factor(M.toarray())
            A = np.zeros((2 * n, 2 * n))
            A[:n, n:] = np.eye(n)
            A[n:, :n] = -sla.cho_solve(lu, K.toarray())
            A[n:, n:] = -sla.cho_solve(lu, C.toarray())
            return np.linalg.eigvals(A)
        A = sp.bmat([[None, sp.identity(n)], [-K, -C]], format="csc")
        B = sp.block_diag([sp.identity(n), M], format="csc")
        # A real shift just off 0: the rotation's double zero makes A singular.
        sigma = 1e-3 * self.chain.params.omega_scale
        try:
            return spla.eigs(
                A,
                k=count,
                M=B,
                sigma=sigma,
                which="LM",
                return_eigenvectors=False,
                v0=np.ones(2 * n),
            )
        except spla.ArpackNoConvergence:
            return self.eigenvalues(q, omega, None)

    def stability(
        self, q: np.ndarray, omega: float, count: int | None = None
    ) -> dict[str, Any]:
        """Return n_unstable_damped, max_growth_rate_damped [s-1] and stable_damped.

        ``count``: eigenvalues of smallest modulus examined (see :meth:`eigenvalues`);
        default all (dense): on branch 2 of the 20-element chain the 40 of smallest
        modulus missed growing modes at 21 of 40 points.

        The two eigenvalues nearest 0 of an off-axis shape (its rotated copy is an
        equilibrium too, also with these damping models) are removed first.  Growth
        rates above round-off count: Re s > 1e-9 |s| + 1e-10 sqrt(g / L) (the
        undamped straight chain's Re s measure < 1e-10 s-1 on its soft modes).  No
        larger floor is applied: strain-rate damping of a nearly inextensible,
        flexible chain is weak (modal 4e-5 s-1 for mode 1 at eta = 0.02 s), so its
        growth rates are tiny but real; ``max_growth_rate_damped`` says how slow.
        """
        s = self.eigenvalues(q, omega, count)
        pos = self.chain.node_positions(q)
        radius = float(np.max(np.hypot(pos[:, 0], pos[:, 1])))
        keep = np.ones(s.size, dtype=bool)
        if radius > 1e-9 * self.chain.params.length:
            keep[np.argsort(np.abs(s), kind="stable")[:2]] = False
        s = s[keep]
        tol = 1e-9 * np.abs(s) + 1e-10 * self.chain.params.omega_scale
        growing = s.real > tol
        # a complex pair counts once
        n_unstable = int(np.sum(growing & (s.imag >= 0)))
        return {
            "n_unstable_damped": n_unstable,
            "max_growth_rate_damped": float(np.max(s.real)),
            "stable_damped": int(n_unstable == 0),
        }


def add_damped_stability(
    ds: xr.Dataset, rows: dict[int, list[dict[str, Any]]], models: DampingModels
) -> xr.Dataset:
    """Return the study Dataset with the damped 3D stability and the verdict added.

    ``rows`` maps a branch index to the :meth:`DampedChainStability.stability` dicts of
    its points (branches without them stay -1 / NaN).  Adds ``stable_damped``,
    ``n_unstable_damped`` [1], ``max_growth_rate_damped`` [s-1] over (branch, point),
    and attrs ``stability_verdict`` (which 3D stability applies to the chain with
    ``models``, and why), ``damping_eta`` [s], ``damping_drag`` [s-1].
    """
    shape = (ds.sizes["branch"], ds.sizes["point"])
    stable = np.full(shape, -1, dtype=np.int8)
    n_unstable = np.full(shape, -1, dtype=np.int32)
    growth = np.full(shape, np.nan)
    for b, entries in rows.items():
        for i, entry in enumerate(entries):
            stable[b, i] = entry["stable_damped"]
            n_unstable[b, i] = entry["n_unstable_damped"]
            growth[b, i] = entry["max_growth_rate_damped"]
    dims = ("branch", "point")
    out = ds.assign(
        stable_damped=(
            dims,
            stable,
            {
                "units": "1",
                "long_name": "1: stable against 3D motion with the damping models "
                "(-1: not computed)",
            },
        ),
        n_unstable_damped=(
            dims,
            n_unstable,
            {"units": "1", "long_name": "growing 3D modes with the damping models"},
        ),
        max_growth_rate_damped=(
            dims,
            growth,
            {"units": "s-1", "long_name": "largest Re s with the damping models"},
        ),
    )
    out.attrs.update(
        stability_verdict=models.verdict,
        damping_eta=float(models.eta),
        damping_eta_units="s",
        damping_drag=float(models.drag),
        damping_drag_units="s-1",
    )
    return out
