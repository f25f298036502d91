"""Parameter sweeps on Dask: a grid of study runs, one task per point, resumable.

A sweep is a study (a :class:`SweepStudy`, passed in by the caller: the ``ancf sweep``
command's table is the CLI layer's ``STUDIES``), fixed parameters (``--set``)
and a grid: one axis per swept parameter, the points their Cartesian product (C order,
the last axis fastest).  Each point is one task on a ``dask.distributed`` cluster, or,
with ``scheduler="in-process"``, run one by one in this process (the reference a
cluster run must equal bit for bit).

The store is a directory (:mod:`ancf_core.sweep.store` owns its files):

- ``manifest.json`` -- the sweep's arguments (study, grid with units, fixed values)
  and their content key; a rerun with the same arguments resumes, others are refused;
- ``sweep.lock`` -- locked by the sweep using the store for its whole run; a second
  sweep on the same store is refused (:class:`StoreInUse`), and a crashed one leaves
  no stale lock (the operating system drops it with the process);
- ``tasks/task_NNNNNN.npz`` -- one file per finished point (flat index NNNNNN),
  written the moment the task finishes (temporary file, then atomic rename) by the
  worker when it sees the store, else by the client when the result arrives; it holds
  the study's Dataset, the point's status ("completed", "partial", "failed"), message,
  wall and CPU times [s], and a SHA-256 of its content recorded at write time; a failed
  point is a file without data;
- ``sweep.nc`` -- the combined Dataset, rewritten at the end of every run.

An interrupted sweep keeps every written point; a rerun computes only the points without
a file, the *damaged* ones (whose content does not match its hash: recomputed, each
reported by a warning, the damaged file kept as ``*.damaged``) and, with
``retry_failed``, the failed ones.  The combined Dataset is always built from the files,
so a resumed sweep and an uninterrupted one give the same Dataset.

The package computes no physics and knows no study beyond the one it is given:

- :mod:`~ancf_core.sweep.study` -- what a study offers: :class:`SweepParameter`,
  :class:`SweepStudy`;
- :mod:`~ancf_core.sweep.grid` -- axes, the checked spec and its manifest;
- :mod:`~ancf_core.sweep.store` -- the store's files, lock and content hashes;
- :mod:`~ancf_core.sweep.combine` -- one Dataset from the points;
- :mod:`~ancf_core.sweep.schedule` -- the tasks, on Dask or in process.
"""

from ancf_core.sweep.combine import STATUSES, combine, open_sweep
from ancf_core.sweep.grid import GridAxis, SweepSpec, make_spec, parse_grid
from ancf_core.sweep.schedule import IN_PROCESS, SweepProgress, run_sweep, run_task
from ancf_core.sweep.store import (
    STORE_FORMAT,
    STORE_FORMAT_VERSION,
    StoreInUse,
    SweepStore,
    TaskRecord,
)
from ancf_core.sweep.study import SweepParameter, SweepStudy

__all__ = [
    "IN_PROCESS",
    "STATUSES",
    "STORE_FORMAT",
    "STORE_FORMAT_VERSION",
    "GridAxis",
    "StoreInUse",
    "SweepParameter",
    "SweepProgress",
    "SweepSpec",
    "SweepStore",
    "SweepStudy",
    "TaskRecord",
    "combine",
    "make_spec",
    "open_sweep",
    "parse_grid",
    "run_sweep",
    "run_task",
]
