"""The one parameter schema: name, SI unit, kind, default, bounds, description.

A :class:`Parameter` describes one named input of a scene (``--set NAME=VALUE``), a
sweep study (:class:`ancf_core.sweep.SweepParameter` is one, with the sweep's argument
order), an FMU build option (``fmu.build_options``) or the rotating chain
(``helicoseir_study.chain``), and owns the one conversion of a raw value (a string of
the command line, a number of a grid, a value read back from an FMU) to a checked value:
:meth:`Parameter.convert`.  A refusal is a one-line ValueError naming the parameter and
the bad value, ``parameter NAME=VALUE: REASON``; :attr:`Parameter.requirement` spells
the whole domain (``finite and > 0``, ``an integer >= 1``) for the callers whose
messages read ``NAME=VALUE must be REQUIREMENT``.

Bounds are an interval whose ends are each inclusive or exclusive (:class:`Bounds`);
``bound="positive"`` and ``bound="nonnegative"`` are the two shorthands the scenes use.

Examples
--------
>>> n = Parameter("n_elements", 4, "1", "ANCF elements", kind="int", bound=Bounds(1))
>>> n.convert("8")
8
>>> n.convert("0")
Traceback (most recent call last):
...
ValueError: parameter n_elements='0': must be >= 1
>>> n.requirement
'an integer >= 1'
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

__all__ = ["Bound", "Bounds", "Kind", "Parameter"]

#: float / int: numbers (finite); str: text, a choice when ``choices`` are given;
#: bool: true/false (1/0, yes/no, on/off); path: a file name, made absolute.
Kind = Literal["float", "int", "str", "bool", "path"]
#: The shorthands of :class:`Bounds` the scene tables use ("any": unbounded).
Bound = Literal["any", "positive", "nonnegative"]

_TRUE = ("1", "true", "yes", "on")
_FALSE = ("0", "false", "no", "off")


@dataclass(frozen=True)
class Bounds:
    """An interval of allowed numbers, each end inclusive or exclusive.

    Parameters
    ----------
    lower, upper : float -- the ends (-inf / inf: unbounded on that side)
    lower_inclusive, upper_inclusive : bool -- whether an end itself is allowed

    Examples
    --------
    >>> b = Bounds(0.0, 1.0, lower_inclusive=False)
    >>> (0.0 in b, 0.5 in b, 1.0 in b, b.text())
    (False, True, True, 'in (0, 1]')
    """

    lower: float = -math.inf
    upper: float = math.inf
    lower_inclusive: bool = True
    upper_inclusive: bool = True

    def __post_init__(self) -> None:
        lo, hi = float(self.lower), float(self.upper)
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise ValueError(f"Bounds: lower={self.lower!r} > upper={self.upper!r}")
        object.__setattr__(self, "lower", lo)
        object.__setattr__(self, "upper", hi)

    def __contains__(self, x: float) -> bool:
        above = x >= self.lower if self.lower_inclusive else x > self.lower
        below = x <= self.upper if self.upper_inclusive else x < self.upper
        return bool(above and below)

    @property
    def two_sided(self) -> bool:
        """Whether both ends are finite."""
        return math.isfinite(self.lower) and math.isfinite(self.upper)

    def text(self) -> str:
        """Return the interval as words: ``> 0``, ``<= 1``, ``in [0, 1)``."""
        if self.two_sided:
            left = "[" if self.lower_inclusive else "("
            right = "]" if self.upper_inclusive else ")"
            return f"in {left}{self.lower:g}, {self.upper:g}{right}"
        if math.isfinite(self.lower):
            return f"{'>=' if self.lower_inclusive else '>'} {self.lower:g}"
        if math.isfinite(self.upper):
            return f"{'<=' if self.upper_inclusive else '<'} {self.upper:g}"
        return "any number"


_NAMED_BOUNDS: dict[str, Bounds | None] = {
    "any": None,
    "positive": Bounds(0.0, lower_inclusive=False),
    "nonnegative": Bounds(0.0),
}


@dataclass(frozen=True)
class Parameter:
    """One named parameter and its conversion (see the module docstring).

    Parameters
    ----------
    name : str
    default : any -- the value used when the parameter is not given (None: the owner
        derives it, e.g. the chain's EA from its weight)
    unit : str -- UDUNITS string, SI ("m", "N m2", "1"; "" for text and choices)
    description : str -- one line (the sweep calls it ``long_name``)
    kind : {"float", "int", "str", "bool", "path"}
    bound : {"any", "positive", "nonnegative"} or Bounds -- allowed numbers
    choices : tuple of str -- allowed values of a "str" parameter (a choice)
    """

    name: str
    default: Any
    unit: str
    description: str
    kind: Kind = "float"
    bound: Bound | Bounds = "any"
    choices: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in ("float", "int", "str", "bool", "path"):
            raise ValueError(f"Parameter {self.name}: unknown kind {self.kind!r}")
        if not isinstance(self.bound, Bounds) and self.bound not in _NAMED_BOUNDS:
            raise ValueError(f"Parameter {self.name}: unknown bound {self.bound!r}")
        if self.choices and self.kind != "str":
            raise ValueError(f"Parameter {self.name}: choices need kind 'str'")

    @property
    def numeric(self) -> bool:
        """Whether the values are numbers (a sweep's grid axis can only be one)."""
        return self.kind in ("float", "int")

    @property
    def bounds(self) -> Bounds | None:
        """The allowed interval of a number (None: any finite number)."""
        if isinstance(self.bound, Bounds):
            return self.bound
        return _NAMED_BOUNDS[self.bound]

    @property
    def requirement(self) -> str:
        """The allowed values in words: ``finite and > 0``, ``an integer >= 1``."""
        if self.kind == "str":
            if not self.choices:
                return "a non-empty text"
            quoted = [repr(c) for c in self.choices]
            if len(quoted) == 2:
                return " or ".join(quoted)
            return f"one of {', '.join(quoted)}"
        if self.kind == "bool":
            return "true or false"
        if self.kind == "path":
            return "a file name"
        b = self.bounds
        if self.kind == "int":
            if (
                b is not None
                and b.two_sided
                and b.lower_inclusive
                and b.upper_inclusive
            ):
                if b.upper - b.lower == 1 and b.lower == int(b.lower):
                    return f"{b.lower:g} or {b.upper:g}"
            return "an integer" + ("" if b is None else f" {b.text()}")
        if b is None:
            return "finite"
        return b.text() if b.two_sided else f"finite and {b.text()}"

    def _refuse(self, value: Any, reason: str) -> ValueError:
        return ValueError(f"parameter {self.name}={value!r}: {reason}")

    def convert(self, value: Any) -> Any:
        """Return ``value`` converted to the kind and checked, or raise ValueError.

        The message is one line, ``parameter NAME=VALUE: REASON``.
        """
        if self.kind == "str" and self.choices:
            text = str(value)
            if text not in self.choices:
                raise self._refuse(text, f"must be one of {', '.join(self.choices)}")
            return text
        if self.kind in ("str", "path"):
            text = str(value).strip()
            if not text:
                raise ValueError(f"parameter {self.name}: empty value")
            return str(Path(text).resolve()) if self.kind == "path" else text
        if self.kind == "bool":
            return self._boolean(value)
        return self._number(value)

    def _boolean(self, value: Any) -> bool:
        if isinstance(value, bool | np.bool_):
            return bool(value)
        text = str(value).strip().lower()
        if text in _TRUE:
            return True
        if text in _FALSE:
            return False
        raise self._refuse(value, "expected true or false")

    def _number(self, value: Any) -> float | int:
        if isinstance(value, bool | np.bool_):
            raise self._refuse(value, "expected a number")
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise self._refuse(value, "expected a number") from None
        if not math.isfinite(x):
            raise self._refuse(value, "must be finite (not NaN/inf)")
        if self.kind == "int":
            if x != int(x):
                raise self._refuse(value, "expected an integer")
            x = int(x)
        b = self.bounds
        if b is not None and x not in b:
            words = "positive" if self.bound == "positive" else b.text()
            raise self._refuse(value, f"must be {words}")
        return x
