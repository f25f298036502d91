"""The `StepModel`: the code-generable time step of a scene plus its variable metadata.

This module owns the data handed from a scene author to the FMU machinery: the CasADi
step functions of docs/CONTRACTS.md ("Step function") and the names, units, start values
and
ranges of their inputs ``u``, parameters ``p`` and outputs ``y``. It validates them
once, so
that `model_description`, `codegen` and `package` can trust them. It does not build
models,
generate code or know anything about FMI beyond which names are legal there.

Contract (all CasADi Functions dense column vectors, doubles)::

    init  : [u (nu), p (np), t (1)]               -> [x0 (nx)]
    step  : [x (nx), u (nu), p (np), t (1), h (1)] -> [x_next (nx), y (ny), res_norm
    (1), res_floor (1)]
    output: [x (nx), u (nu), p (np), t (1)]        -> [y (ny)]
    reinit: [x (nx), u (nu), p (np), t (1)]        -> [x (nx)]     (optional)

``step`` advances the opaque state ``x`` from ``t`` to ``t + h`` with ``u`` and ``p``
held
constant, returns the outputs at the new state (``y == output(x_next, u, p, t + h)``)
and
the final Newton residual norm and its round-off floor (``step_codegen``: 1e3 eps
max|S| ||q||_inf, S the iteration matrix); a substep is converged when res_norm <=
max(newton_tolerance, res_floor), the Python integrator's criterion, so that stiff,
lightly loaded models (steel) whose residual cannot go below its round-off floor are not
rejected. A step_fn with the three outputs [x_next, y, res_norm] is accepted and given
res_floor = 0 (a pure absolute tolerance).
``reinit`` makes a state consistent again after ``u`` or ``p`` changed (for
generalized-alpha: new accelerations from the equations of motion at the unchanged q,
v);
the FMU applies it at the start of a communication step whenever an input or a tunable
parameter differs (bitwise) from the value used in the previous communication step.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import casadi as ca

__all__ = ["Quantity", "StepModel", "RESERVED_NAMES", "MAX_SUBSTEPS_LIMIT"]

# Names the FMU adds itself (real parameters of the wrapper; see model_description.py).
# "time" is the independent variable of the FMI 3.0 FMU, "state[i]" the exposed state x.
RESERVED_NAMES = frozenset(
    {
        "max_step",
        "newton_tolerance",
        "max_substep_halvings",
        "max_substeps",
        "state",
        "time",
    }
)
# Largest max_substeps: an FMI Integer / Int32.
MAX_SUBSTEPS_LIMIT = 2**31 - 1

# A conservative subset of the FMI 2.0 "structured" naming convention: dotted
# identifiers,
# optionally with array indices. Quoted names are legal in FMI but awkward in C and
# CLIs.
_NAME_RE = re.compile(
    r"^[A-Za-z_][A-Za-z0-9_]*(\[[0-9]+\])?(\.[A-Za-z_][A-Za-z0-9_]*(\[[0-9]+\])?)*$"
)
_IDENT_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
# Unit strings as written in UnitDefinitions: UDUNITS-like ASCII ("m", "N.m", "rad/s",
# "m s-2").
_UNIT_RE = re.compile(r"^[A-Za-z0-9_.\-/ ^*]*$")


@dataclass(frozen=True)
class Quantity:
    """Describe one scalar input, parameter or output of a step model.

    Parameters
    ----------
    name : str
        FMI "structured" variable name (``shaft_speed``, ``tip.x``).
    unit : str
        Unit string, SI (``"m"``, ``"rad/s"``, ``"N.m"``); ``"1"`` or ``""`` for
        dimensionless (written without a unit attribute).
    description : str
        One line for the modelDescription.xml.
    start : float
        Start value (inputs and parameters); ignored for outputs.
    min, max : float or None
        Inclusive range enforced by the FMU's fmi2SetReal; None for unbounded.
    tunable : bool
        Parameters only: True if it may change during the simulation (FMI variability
        "tunable"), False if fixed after initialization (variability "fixed").

    Raises
    ------
    ValueError
        On an illegal name or unit, a non-finite start, or min > max, or start outside
        [min, max].
    """

    name: str
    unit: str = "1"
    description: str = ""
    start: float = 0.0
    min: float | None = None
    max: float | None = None
    tunable: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME_RE.match(self.name):
            raise ValueError(
                f"Quantity name {self.name!r} is not a structured FMI name "
                "(letters, digits, '_', dotted, optional [index])"
            )
        if not isinstance(self.unit, str) or not _UNIT_RE.match(self.unit):
            raise ValueError(
                f"Quantity {self.name!r}: unit {self.unit!r} is not a plain ASCII unit"
            )
        if (
            '"' in self.description
            or "<" in self.description
            or "&" in self.description
        ):
            # Escaped correctly by the XML writer, but they would also land in C
            # strings.
            raise ValueError(
                f"Quantity {self.name!r}: description must not contain '\"', '<', '&'"
            )
        start = float(self.start)
        if not math.isfinite(start):
            raise ValueError(
                f"Quantity {self.name!r}: start={self.start!r} is not finite"
            )
        object.__setattr__(self, "start", start)
        for bound in ("min", "max"):
            value = getattr(self, bound)
            if value is not None:
                value = float(value)
                if math.isnan(value):
                    raise ValueError(f"Quantity {self.name!r}: {bound}=nan")
                object.__setattr__(self, bound, value)
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"Quantity {self.name!r}: min={self.min} > max={self.max}")

    def check_start_in_range(self) -> None:
        """Raise ValueError if the start value lies outside [min, max]."""
        if self.min is not None and self.start < self.min:
            raise ValueError(
                f"Quantity {self.name!r}: start={self.start} < min={self.min}"
            )
        if self.max is not None and self.start > self.max:
            raise ValueError(
                f"Quantity {self.name!r}: start={self.start} > max={self.max}"
            )


def _check_function(
    fn: object,
    label: str,
    in_sizes: list[tuple[str, int]],
    out_sizes: list[tuple[str, int]],
) -> None:
    if not isinstance(fn, ca.Function):
        raise ValueError(f"{label} must be a casadi.Function, got {type(fn).__name__}")
    if fn.n_in() != len(in_sizes) or fn.n_out() != len(out_sizes):
        raise ValueError(
            f"{label} has {fn.n_in()} inputs and {fn.n_out()} outputs, "
            f"expected {len(in_sizes)} and {len(out_sizes)} "
            f"([{', '.join(n for n, _ in in_sizes)}] -> "
            f"[{', '.join(n for n, _ in out_sizes)}])"
        )
    for kind, sizes in (("input", in_sizes), ("output", out_sizes)):
        for i, (name, n) in enumerate(sizes):
            sp = fn.sparsity_in(i) if kind == "input" else fn.sparsity_out(i)
            if sp.size2() != 1 and not (n == 0 and sp.numel() == 0):
                raise ValueError(
                    f"{label} {kind} {i} ({name}) must be a column, "
                    f"got {sp.size1()}x{sp.size2()}"
                )
            if sp.size1() != n:
                raise ValueError(
                    f"{label} {kind} {i} ({name}) has size {sp.size1()}, expected {n}"
                )


def _with_zero_floor(step_fn: ca.Function) -> ca.Function:
    """Return a 3-output step [x_next, y, res_norm] with res_floor = 0 appended."""
    ins = step_fn.mx_in()
    outs = step_fn.call(ins)
    return ca.Function(
        step_fn.name(),
        ins,
        [*outs, ca.MX(0.0)],  # dense 1x1: the generated C writes the zero
        step_fn.name_in(),
        [*step_fn.name_out(), "res_floor"],
    )


@dataclass(frozen=True)
class StepModel:
    """Bundle a scene's code-generable step functions with their variable metadata.

    Parameters
    ----------
    name : str
        Model identifier: a C identifier, used for the FMU's modelIdentifier, the shared
        library name and as a prefix of every generated C symbol.
    init_fn, step_fn, output_fn : casadi.Function
        See the module docstring for the signatures.
    inputs : tuple of Quantity
        Metadata of u, in order (``len(inputs) == nu``).
    parameters : tuple of Quantity
        Metadata of p, in order; ``tunable`` selects FMI variability tunable / fixed.
    outputs : tuple of Quantity
        Metadata of y, in order.
    max_step : float
        Default largest internal substep of one doStep [s] (an FMU parameter).
    newton_tolerance : float
        Default bound on step's res_norm for an accepted substep [units of the residual]
        (an FMU parameter); a res_norm at or below the step's res_floor is accepted too.
    reinit_fn : casadi.Function or None
        Optional consistency map applied after an input or tunable-parameter change.
    description : str
        One line for the modelDescription.xml.
    stop_time, communication_step : float
        DefaultExperiment of the FMU [s].
    max_substep_halvings : int
        Default number of times a failed substep may be halved before doStep gives up
        with fmi2Discard (an FMU integer parameter).
    max_substeps : int
        Default bound on the step-function evaluations of one doStep (accepted and
        rejected substeps; an FMU integer parameter): past it doStep stops with
        fmi2Discard instead of running for days (``max_step=1e-9`` then a step of 0.9 s
        would take 9e8 substeps). 100000 substeps are 0.1-10 s of work for the scenes
        here (1-100 us per substep) and a communication step of 100 s at the default
        max_step of 1 ms.
    build_options : tuple of (str, float)
        The build-time options the scene was made with (mesh size, Newton iterations):
        metadata only, recorded so that a reference can be rebuilt the same way.

    Raises
    ------
    ValueError
        If a signature disagrees with the metadata, a name is illegal, duplicated or
        reserved, or a default is out of range.
    """

    name: str
    init_fn: ca.Function
    step_fn: ca.Function
    output_fn: ca.Function
    inputs: tuple[Quantity, ...]
    parameters: tuple[Quantity, ...]
    outputs: tuple[Quantity, ...]
    max_step: float
    newton_tolerance: float
    reinit_fn: ca.Function | None = None
    description: str = ""
    stop_time: float = 1.0
    communication_step: float | None = None
    max_substep_halvings: int = 10
    max_substeps: int = 100_000
    build_options: tuple[tuple[str, float], ...] = field(default=())

    def __post_init__(self) -> None:
        self._check_variables()
        self._check_functions()
        self._check_defaults()

    def _check_variables(self) -> None:
        """Check the name and the variables (Quantity tuples, unique, not reserved)."""
        if (
            not isinstance(self.name, str)
            or not _IDENT_RE.match(self.name)
            or len(self.name) > 64
        ):
            raise ValueError(
                f"StepModel name {self.name!r} is not a C identifier (<= 64 chars)"
            )
        for label in ("inputs", "parameters", "outputs"):
            value = tuple(getattr(self, label))
            for q in value:
                if not isinstance(q, Quantity):
                    raise ValueError(
                        f"StepModel {label} must hold Quantity objects, got {q!r}"
                    )
            object.__setattr__(self, label, value)
        if len(self.outputs) == 0:
            raise ValueError("StepModel outputs must not be empty")
        names = [q.name for q in self.inputs + self.parameters + self.outputs]
        seen: set[str] = set()
        for n in names:
            if n in RESERVED_NAMES or n.split("[")[0].split(".")[0] == "state":
                raise ValueError(f"variable name {n!r} is reserved for the FMU wrapper")
            if n in seen:
                raise ValueError(f"variable name {n!r} is used twice")
            seen.add(n)
        for q in self.inputs + self.parameters:
            q.check_start_in_range()

    def _check_functions(self) -> None:
        """Check the step functions' signatures against the variables.

        A 3-output step_fn gets res_floor = 0; no Function may have free variables.
        """
        if not isinstance(self.init_fn, ca.Function):
            raise ValueError(
                f"init_fn must be a casadi.Function, got {type(self.init_fn).__name__}"
            )
        if self.init_fn.n_out() != 1:
            raise ValueError(
                f"init_fn has {self.init_fn.n_out()} outputs, expected 1 (x0)"
            )
        nx = self.init_fn.sparsity_out(0).size1()
        if nx < 1:
            raise ValueError(f"init_fn returns a state of size {nx}, expected >= 1")
        nu, np_, ny = len(self.inputs), len(self.parameters), len(self.outputs)
        u, p, x, y = ("u", nu), ("p", np_), ("x", nx), ("y", ny)
        t, h = ("t", 1), ("h", 1)
        _check_function(self.init_fn, "init_fn", [u, p, t], [x])
        if isinstance(self.step_fn, ca.Function) and self.step_fn.n_out() == 3:
            object.__setattr__(self, "step_fn", _with_zero_floor(self.step_fn))
        _check_function(
            self.step_fn,
            "step_fn",
            [x, u, p, t, h],
            [x, y, ("res_norm", 1), ("res_floor", 1)],
        )
        _check_function(self.output_fn, "output_fn", [x, u, p, t], [y])
        if self.reinit_fn is not None:
            _check_function(self.reinit_fn, "reinit_fn", [x, u, p, t], [x])
        for fn in self.functions().values():
            if fn.has_free():
                raise ValueError(
                    f"Function {fn.name()!r} has free variables {fn.get_free()}"
                )

    def _check_defaults(self) -> None:
        """Check and convert the wrapper defaults, the experiment and build options."""
        for label in ("max_step", "newton_tolerance", "stop_time"):
            value = float(getattr(self, label))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(
                    f"StepModel {label}={getattr(self, label)!r} must be finite and > 0"
                )
            object.__setattr__(self, label, value)
        if self.communication_step is not None:
            value = float(self.communication_step)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(
                    f"StepModel communication_step={self.communication_step!r} "
                    "must be > 0"
                )
            object.__setattr__(self, "communication_step", value)
        if (
            isinstance(self.max_substep_halvings, bool)
            or not isinstance(self.max_substep_halvings, int)
            or not 0 <= self.max_substep_halvings <= 30
        ):
            raise ValueError(
                f"StepModel max_substep_halvings={self.max_substep_halvings!r} "
                "must be an int in [0, 30]"
            )
        if (
            isinstance(self.max_substeps, bool)
            or not isinstance(self.max_substeps, int)
            or not 1 <= self.max_substeps <= MAX_SUBSTEPS_LIMIT
        ):
            raise ValueError(
                f"StepModel max_substeps={self.max_substeps!r} "
                f"must be an int in [1, {MAX_SUBSTEPS_LIMIT}]"
            )
        object.__setattr__(
            self,
            "build_options",
            tuple((str(k), float(v)) for k, v in self.build_options),
        )

    @property
    def nx(self) -> int:
        """Size of the opaque state x."""
        return int(self.init_fn.sparsity_out(0).size1())

    @property
    def nu(self) -> int:
        """Number of inputs."""
        return len(self.inputs)

    @property
    def np(self) -> int:
        """Number of parameters."""
        return len(self.parameters)

    @property
    def ny(self) -> int:
        """Number of outputs."""
        return len(self.outputs)

    def functions(self) -> dict[str, ca.Function]:
        """Return the step functions by role: init, step, output, optional reinit."""
        fns = {"init": self.init_fn, "step": self.step_fn, "output": self.output_fn}
        if self.reinit_fn is not None:
            fns["reinit"] = self.reinit_fn
        return fns

    def start_inputs(self) -> list[float]:
        """Return the start values of u."""
        return [q.start for q in self.inputs]

    def start_parameters(self) -> list[float]:
        """Return the start values of p."""
        return [q.start for q in self.parameters]
