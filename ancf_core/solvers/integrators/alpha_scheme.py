"""The generalized-alpha scheme, written once: coefficients, predictor, update, error.

This module owns the formulas of the generalized-alpha method (Chung-Hulbert) in the
Arnold-Bruls form. Every function is plain arithmetic on its arguments, so the same code
runs on NumPy arrays (the Python integrator ``generalized_alpha.py``, the shooting flow)
and on CasADi symbols (the compiled engine ``engine.py`` and the FMU generate C from
it). It owns no Newton iteration, no linear algebra and no step-size control.

Scheme, for M a = f(q, v, t) with the unknown q1 (or a1)::

    q1 = q + h v + h^2 (1/2 - beta) abar + h^2 beta abar1
    v1 = v + h (1 - gamma) abar + h gamma abar1
    (1 - alpha_m) abar1 + alpha_m abar = (1 - alpha_f) a1 + alpha_f a
    M a1 = f(q1, v1, t + h)

so that dq1 = c_q da1, dv1 = c_v dq1 and da1 = c_a dq1 with
c_a = (1 - alpha_m) / (beta h^2 (1 - alpha_f)), c_v = gamma / (beta h): the iteration
matrix on dq1 is S = c_a M + c_v C + K (K = -df/dq, C = -df/dv).

References
----------
.. [CH93] J. Chung, G. M. Hulbert, J. Appl. Mech. 60 (1993) 371-375, eqs. (17), (25).
.. [AB07] M. Arnold, O. Bruls, Multibody Syst. Dyn. 18 (2007) 185-202, eqs. (8)-(10).
.. [ZX91] O. C. Zienkiewicz, Y. M. Xie, Earthq. Eng. Struct. Dyn. 20 (1991) 871-887.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["AlphaScheme"]


def _is_symbolic(value: Any) -> bool:
    """True for a CasADi symbol or expression (checked without importing CasADi)."""
    return type(value).__module__.startswith("casadi")


@dataclass(frozen=True)
class AlphaScheme:
    """Generalized-alpha parameters from the spectral radius at infinity.

    Parameters
    ----------
    rho_inf : float -- spectral radius at omega h -> infinity, in [0, 1] [1]; a CasADi
        symbol is accepted too (generated code with a tunable rho_inf), unchecked

    Examples
    --------
    >>> s = AlphaScheme(0.5)
    >>> round(s.alpha_m, 6), round(s.alpha_f, 6), round(s.gamma, 6)
    (0.0, 0.333333, 0.833333)
    """

    rho_inf: float = 1.0

    def __post_init__(self) -> None:
        if _is_symbolic(self.rho_inf):
            return  # a tunable rho_inf of generated code (an FMU parameter)
        ok = isinstance(self.rho_inf, (int, float)) and not isinstance(
            self.rho_inf, bool
        )
        if not (ok and 0.0 <= self.rho_inf <= 1.0):
            raise ValueError(f"rho_inf={self.rho_inf!r} must lie in [0, 1]")

    # [CH93] eqs. (17), (25)
    @property
    def alpha_m(self) -> float:
        return (2.0 * self.rho_inf - 1.0) / (self.rho_inf + 1.0)

    @property
    def alpha_f(self) -> float:
        return self.rho_inf / (self.rho_inf + 1.0)

    @property
    def gamma(self) -> float:
        return 0.5 - self.alpha_m + self.alpha_f

    @property
    def beta(self) -> float:
        return 0.25 * (1.0 - self.alpha_m + self.alpha_f) ** 2

    @property
    def error_constant(self) -> float:
        """Return c of the local displacement error c h^2 (a1 - a) [1].

        The leading local error term (Taylor expansion with abar_n ~ a(t_n + (alpha_m -
        alpha_f) h)); for rho_inf = 1 the estimate (beta - 1/6) h^2 (a1 - a) of [ZX91].
        """
        return 1.0 / 12.0 + 0.25 * (self.alpha_f - self.alpha_m) ** 2

    def iteration_coefficients(self, h: Any) -> tuple[Any, Any]:
        """Return (c_a, c_v) = (da1/dq1, dv1/dq1) at step h [s-2, s-1]."""
        c_a = (1.0 - self.alpha_m) / (self.beta * h * h * (1.0 - self.alpha_f))
        c_v = self.gamma / (self.beta * h)
        return c_a, c_v

    def abar_next(self, a: Any, abar: Any, a1: Any) -> Any:
        """Return abar1 from the alpha recursion [AB07] eq. (9) [m s-2]."""
        am, af = self.alpha_m, self.alpha_f
        return ((1.0 - af) * a1 + af * a - am * abar) / (1.0 - am)

    def predict(
        self, q: Any, v: Any, a: Any, abar: Any, h: Any, a1: Any
    ) -> tuple[Any, Any, Any]:
        """Return (q1, v1, abar1) of the scheme for the trial acceleration a1."""
        abar1 = self.abar_next(a, abar, a1)
        hh = h * h
        q1 = q + h * v + hh * ((0.5 - self.beta) * abar + self.beta * abar1)
        v1 = v + h * ((1.0 - self.gamma) * abar + self.gamma * abar1)
        return q1, v1, abar1

    def local_error(self, h: Any, a: Any, a1: Any) -> Any:
        """Return the local displacement error estimate c h^2 (a1 - a) [m]."""
        return self.error_constant * h * h * (a1 - a)
