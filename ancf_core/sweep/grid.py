"""A sweep's grid: the swept axes, the fixed values and the manifest that names them.

The points are the Cartesian product of the axes (C order, the last axis fastest).
:func:`make_spec` checks a grid and the fixed values against the study's parameter
table and converts them; :class:`SweepSpec` is the result, whose manifest (with its
content key) identifies the sweep in its store.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ancf_core.sweep.store import STORE_FORMAT, STORE_FORMAT_VERSION, manifest_key
from ancf_core.sweep.study import SweepParameter, SweepStudy

__all__ = ["GridAxis", "SweepSpec", "make_spec", "parse_grid"]


@dataclass(frozen=True)
class GridAxis:
    """One swept parameter: its values (in order), unit and long name."""

    name: str
    values: tuple[float | int, ...]
    unit: str = "1"
    long_name: str = ""


@dataclass(frozen=True)
class SweepSpec:
    """What a sweep computes: study, grid axes and fixed values (all converted)."""

    study: str
    axes: tuple[GridAxis, ...]
    fixed: dict[str, Any] = field(default_factory=dict)

    @property
    def shape(self) -> tuple[int, ...]:
        """Number of values per axis."""
        return tuple(len(a.values) for a in self.axes)

    @property
    def n_points(self) -> int:
        """Number of grid points (tasks)."""
        return math.prod(self.shape)

    def point(self, index: int) -> dict[str, Any]:
        """Return the swept values of flat point ``index`` (C order)."""
        multi = np.unravel_index(index, self.shape)
        return {a.name: a.values[int(i)] for a, i in zip(self.axes, multi, strict=True)}

    def manifest(self) -> dict[str, Any]:
        """Return the JSON-ready description whose ``key`` identifies the sweep."""
        body = {
            "study": self.study,
            "grid": [
                {
                    "name": a.name,
                    "values": list(a.values),
                    "units": a.unit,
                    "long_name": a.long_name,
                }
                for a in self.axes
            ],
            "fixed": dict(sorted(self.fixed.items())),
        }
        key = manifest_key(body)
        return {
            "format": STORE_FORMAT,
            "format_version": STORE_FORMAT_VERSION,
            **body,
            "key": key,
            "n_points": self.n_points,
        }

    @classmethod
    def from_manifest(cls, manifest: Mapping[str, Any]) -> SweepSpec:
        """Return the spec a manifest describes."""
        axes = tuple(
            GridAxis(g["name"], tuple(g["values"]), g["units"], g["long_name"])
            for g in manifest["grid"]
        )
        return cls(manifest["study"], axes, dict(manifest["fixed"]))


# --- grid specifications -------------------------------------------------------------


def _number(name: str, text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise ValueError(f"grid {name}: {text!r} is not a number") from None
    if not math.isfinite(x):
        raise ValueError(f"grid {name}: {text!r} is not finite")
    return x


def parse_grid(text: str) -> tuple[str, tuple[float, ...]]:
    """Parse ``NAME=V1,V2,...`` or ``NAME=START:STOP:COUNT[:log]`` into (name, values).

    ``START:STOP:COUNT`` are COUNT values evenly spaced from START to STOP inclusive
    (``:log`` geometrically, START and STOP > 0); COUNT = 1 gives START.

    Examples
    --------
    >>> parse_grid("EI=1e-3:1e-1:3:log")
    ('EI', (0.001, 0.01, 0.1))
    >>> parse_grid("n_elements=2,4")
    ('n_elements', (2.0, 4.0))
    """
    name, sep, rhs = str(text).partition("=")
    name, rhs = name.strip(), rhs.strip()
    if not sep or not name:
        raise ValueError(
            f"grid {text!r}: expected NAME=V1,V2,... or NAME=START:STOP:COUNT"
        )
    if not rhs:
        raise ValueError(f"grid {name}: empty list of values")
    if ":" in rhs:
        parts = [p.strip() for p in rhs.split(":")]
        log = len(parts) == 4 and parts[3] == "log"
        if len(parts) != 3 and not log:
            raise ValueError(f"grid {name}: {rhs!r} is not START:STOP:COUNT[:log]")
        start, stop = _number(name, parts[0]), _number(name, parts[1])
        try:
            count = int(parts[2])
        except ValueError:
            raise ValueError(
                f"grid {name}: COUNT {parts[2]!r} is not an integer"
            ) from None
        if count < 1:
            raise ValueError(f"grid {name}: COUNT={count} must be >= 1")
        if log and not (start > 0 and stop > 0):
            raise ValueError(f"grid {name}: a log range needs START and STOP > 0")
        values = (np.geomspace if log else np.linspace)(start, stop, count)
        # Round-trip through repr: a value is stored and compared as its shortest text.
        return name, tuple(float(repr(float(v))) for v in values)
    items = [p.strip() for p in rhs.split(",")]
    if any(not p for p in items):
        raise ValueError(f"grid {name}: empty value in {rhs!r}")
    return name, tuple(_number(name, p) for p in items)


def make_spec(
    study: SweepStudy,
    grid: Sequence[str] | Mapping[str, Sequence[float]],
    fixed: Mapping[str, Any] | None = None,
) -> SweepSpec:
    """Return the validated sweep: known names, numeric axes, no duplicates.

    Parameters
    ----------
    study : SweepStudy -- the study run at every point (the ``ancf sweep`` table:
        ``STUDIES`` of the CLI layer)
    grid : sequence of ``NAME=...`` strings (see :func:`parse_grid`) or mapping
        name -> values, in axis order
    fixed : mapping name -> value, optional -- the ``--set`` values

    Raises
    ------
    ValueError -- one line naming the bad grid or parameter.
    """
    if not isinstance(study, SweepStudy):
        raise ValueError(
            f"study {study!r}: expected a SweepStudy, not a name (the ancf sweep "
            "command's studies are the STUDIES table of its CLI layer)"
        )
    raw_fixed = dict(fixed or {})
    if isinstance(grid, Mapping):
        pairs = [(str(k), tuple(v)) for k, v in grid.items()]
    else:
        pairs = [parse_grid(g) for g in grid]
    if not pairs:
        raise ValueError("grid: give at least one --grid NAME=VALUES")
    table = study.parameter_table(raw_fixed)
    known = ", ".join(table)
    axes: list[GridAxis] = []
    for name, values in pairs:
        if name not in table:
            raise ValueError(
                f"grid: unknown parameter {name!r} of study {study.name} "
                f"(known: {known})"
            )
        if any(a.name == name for a in axes):
            raise ValueError(f"grid: parameter {name!r} given twice")
        if name in raw_fixed:
            raise ValueError(f"grid: parameter {name!r} is also fixed by --set")
        axes.append(_axis(table[name], values))
    converted_fixed = {}
    for name, value in raw_fixed.items():
        if name not in table:
            raise ValueError(
                f"--set: unknown parameter {name!r} of study {study.name} "
                f"(known: {known})"
            )
        converted_fixed[name] = table[name].convert(value)
    return SweepSpec(study.name, tuple(axes), converted_fixed)


def _axis(par: SweepParameter, values: Sequence[Any]) -> GridAxis:
    """Return the axis of ``par`` over ``values``: numeric, converted, no duplicate."""
    name = par.name
    if not par.numeric:
        raise ValueError(f"grid: parameter {name!r} is not numeric; fix it with --set")
    if not values:
        raise ValueError(f"grid {name}: empty list of values")
    converted = tuple(par.convert(v) for v in values)
    if len(set(converted)) != len(converted):
        raise ValueError(f"grid {name}: a value is given twice in {list(converted)}")
    return GridAxis(name, converted, par.unit or "1", par.long_name)
