"""What a sweep needs of a study: its table of parameters and a run of one point.

A study is a public function returning an xarray Dataset, seen by the sweep engine
(:mod:`ancf_core.sweep`) through a :class:`SweepStudy`: the table of its parameters
(name, unit, long name, kind) and a ``run(values) -> Dataset`` that receives only the
values the user gave (``--set`` plus one grid point), so each study keeps its own
defaults.  Values are converted to their kind at sweep entry but checked for range only
by the study itself, inside the task: an impossible value (a negative EI) is a failed
grid point, not a refused sweep.

The engine knows no study: the caller passes one in (the ``ancf sweep`` command's table
is the CLI layer's ``STUDIES``).  On a Dask cluster the study travels to the
workers by pickle, its functions by reference: they must be module-level functions of
a module the workers can import.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
import xarray as xr

__all__ = ["Kind", "SweepParameter", "SweepStudy"]

Kind = Literal["float", "int", "str", "bool", "path"]

_TRUE = ("1", "true", "yes", "on")
_FALSE = ("0", "false", "no", "off")


@dataclass(frozen=True)
class SweepParameter:
    """One parameter of a sweepable study.

    Parameters
    ----------
    name : str
    unit : str -- UDUNITS ("m", "N m2", "1"; "" for strings)
    long_name : str
    kind : {"float", "int", "str", "bool", "path"} -- "float" and "int" can be swept
    default : any -- what the study uses when the parameter is not given (informative)
    """

    name: str
    unit: str
    long_name: str
    kind: Kind = "float"
    default: Any = None

    @property
    def numeric(self) -> bool:
        """Whether the parameter can be a grid axis."""
        return self.kind in ("float", "int")

    def convert(self, value: Any) -> Any:
        """Return ``value`` as this parameter's kind; ValueError names the parameter.

        Only the type is checked here; ranges are the study's business (in the task).
        """
        if self.kind in ("str", "path"):
            text = str(value).strip()
            if not text:
                raise ValueError(f"parameter {self.name}: empty value")
            return str(Path(text).resolve()) if self.kind == "path" else text
        if self.kind == "bool":
            if isinstance(value, bool | np.bool_):
                return bool(value)
            text = str(value).strip().lower()
            if text in _TRUE:
                return True
            if text in _FALSE:
                return False
            raise ValueError(f"parameter {self.name}={value!r}: expected true or false")
        if isinstance(value, bool | np.bool_):
            raise ValueError(f"parameter {self.name}={value!r}: expected a number")
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise ValueError(
                f"parameter {self.name}={value!r}: expected a number"
            ) from None
        if not math.isfinite(x):
            raise ValueError(f"parameter {self.name}={value!r}: must be finite")
        if self.kind == "int":
            if x != int(x):
                raise ValueError(
                    f"parameter {self.name}={value!r}: expected an integer"
                )
            return int(x)
        return x


@dataclass(frozen=True)
class SweepStudy:
    """A study the sweep engine can run at each grid point.

    Parameters
    ----------
    name : str
    description : str
    parameters : callable (given values) -> tuple of SweepParameter -- the table may
        depend on a given value (the scene of ``simulate``, the file of ``fmu``)
    run : callable (values) -> xarray.Dataset -- one grid point; ``values`` holds only
        the given parameters, converted; attrs["status"] other than "completed" marks
        a partial result
    positional : str, optional -- the parameter a positional CLI argument sets
    """

    name: str
    description: str
    parameters: Callable[[Mapping[str, Any]], tuple[SweepParameter, ...]]
    run: Callable[[Mapping[str, Any]], xr.Dataset]
    positional: str | None = None

    def parameter_table(self, given: Mapping[str, Any]) -> dict[str, SweepParameter]:
        """Return name -> parameter for the values ``given`` (raw or converted)."""
        return {p.name: p for p in self.parameters(given)}
