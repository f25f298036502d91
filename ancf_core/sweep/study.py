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

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import xarray as xr

from ancf_core.parameters import Bound, Bounds, Kind, Parameter

__all__ = ["Kind", "SweepParameter", "SweepStudy"]


class SweepParameter(Parameter):
    """One parameter of a sweepable study: the library's :class:`Parameter` schema.

    Only the argument order differs (the sweep's tables read name, unit, long name,
    kind, default) and the bounds default to none: ranges are the study's business, in
    the task; :meth:`Parameter.convert` checks the kind (and bounds or choices given).

    Parameters
    ----------
    name : str
    unit : str -- UDUNITS ("m", "N m2", "1"; "" for strings)
    long_name : str -- the schema's description
    kind : {"float", "int", "str", "bool", "path"} -- "float" and "int" can be swept
    default : any -- what the study uses when the parameter is not given (informative)
    bound, choices : see :class:`ancf_core.parameters.Parameter`

    Examples
    --------
    >>> SweepParameter("n_elements", "1", "elements", "int", 20).convert("8")
    8
    """

    def __init__(
        self,
        name: str,
        unit: str,
        long_name: str,
        kind: Kind = "float",
        default: Any = None,
        *,
        bound: Bound | Bounds = "any",
        choices: tuple[str, ...] = (),
    ) -> None:
        super().__init__(name, default, unit, long_name, kind, bound, choices)

    @property
    def long_name(self) -> str:
        """The description (the sweep's and the Dataset's name for it)."""
        return self.description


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
