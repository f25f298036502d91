"""Modal identification of free-decay records: frequencies, damping ratios, stiffness.

This package owns reading a measured free-decay record (CSV), estimating the lowest
modes' natural frequencies and damping ratios with standard uncertainties, turning the
two lowest into Rayleigh coefficients (paper eq. 4), and scaling a model's Young's
modulus so that its first frequency matches. It does not compute model frequencies
(``ancf_core.solvers.modal`` and the scenes do), does not assemble damping matrices
(``ancf_core.model``), and does not parse the command line (``ancf_core.cli.identify``).

Method: a matrix pencil (Hua and Sarkar 1990, total-least-squares form) on the record
minus a least-squares cubic gives candidate poles; strongly growing, over-damped,
Nyquist-band and sub-half-cycle poles are discarded and the rest are kept only if their
amplitudes are statistically significant (Wald test) in a joint linear least-squares fit
with the offset and drift. The kept modes, offset and polynomial drift are then refined
jointly by nonlinear least squares (``scipy.optimize.least_squares``) over damped
sinusoids; the drift degree is raised while an F-test finds a significant higher-degree
polynomial in the residual. Standard uncertainties come from the Jacobian at the
optimum, covariance = s^2 (J^T J)^-1 with s^2 the residual variance; they assume white,
uncorrelated measurement noise.

Modules: ``record`` (CSV layout, uniform sampling, normalization), ``options``
(:class:`IdentificationOptions`), ``pencil`` (candidate poles and their screening),
``fit`` (:class:`ModalFit`, :func:`identify_modes`), ``rayleigh`` (alpha and beta from a
fit), ``stiffness`` (Young's modulus from a frequency).
"""

from ancf_core.identification.fit import METHOD, ModalFit, identify_modes
from ancf_core.identification.options import IdentificationOptions
from ancf_core.identification.rayleigh import rayleigh_from_fit, rayleigh_std_from_fit
from ancf_core.identification.record import MIN_SAMPLES, read_decay_record
from ancf_core.identification.stiffness import fit_youngs_modulus, match_youngs_modulus

__all__ = [
    "METHOD",
    "MIN_SAMPLES",
    "IdentificationOptions",
    "ModalFit",
    "fit_youngs_modulus",
    "identify_modes",
    "match_youngs_modulus",
    "rayleigh_from_fit",
    "rayleigh_std_from_fit",
    "read_decay_record",
]
