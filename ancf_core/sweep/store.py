"""A sweep's store directory: its lock, its manifest, one verified file per point.

Layout (see also :mod:`ancf_core.sweep`, which runs the sweep):

- ``manifest.json`` -- the sweep's arguments and their content key;
- ``sweep.lock`` -- held (``fcntl.flock``, exclusive) by the one sweep that uses the
  store, for that sweep's whole life; a second sweep is refused with
  :class:`StoreInUse`.  The operating system releases the lock when the holder's
  process ends, however it ends, so a crashed sweep leaves no stale lock; the file's
  text (pid, host, start) only names the holder in the refusal;
- ``tasks/task_NNNNNN.npz`` -- one file per finished point, written once by whoever
  computed it (a worker or the client), through a temporary file and a rename.  A zip
  archive (stored, not compressed; ``numpy.load`` reads it) of ``header.json`` (the
  point's status, message, times, the Dataset's attrs and its table of variables) and
  one ``.npy`` array per variable, plus ``sha256``: the SHA-256 of the header and array
  entries, computed at write time.  A file whose hash, zip structure or header does not
  match is a *damaged* point: recomputed by the next run and reported;
- ``tasks/task_NNNNNN.nc`` -- points of stores written before the hash existed (format
  1, netCDF): still read, unverified.

Why not netCDF per point: an h5netcdf write of one helicoseir point (27 variables)
costs about 0.3 s on an idle core (0.9 s under load), nearly all of it HDF5 object and
dimension-scale bookkeeping per variable, not data; the same point as ``.npz`` costs
milliseconds.  The combined result stays one xarray Dataset (``sweep.nc``).

This module owns the files; it runs nothing and combines nothing.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import math
import os
import socket
import time
import zipfile
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import xarray as xr

from ancf_core.atomic import atomic_path, write_text

# The name its warnings have always carried on stderr ("WARNING ancf_core.sweep_store:").
logger = logging.getLogger("ancf_core.sweep_store")

STORE_FORMAT = "ancfkit-sweep"
#: 2: one ``.npz`` file per point with its content hash (1: netCDF, unverified).
STORE_FORMAT_VERSION = 2
LOCK_NAME = "sweep.lock"
MANIFEST_NAME = "manifest.json"
POINT_FORMAT = "ancfkit-sweep-point"
POINT_FORMAT_VERSION = 1
_HEADER = "header.json"
_DIGEST = "sha256"


class StoreInUse(ValueError):
    """Another sweep holds the store's lock."""


class DamagedPoint(ValueError):
    """A point's file fails its content hash or cannot be decoded."""


class _HasManifest(Protocol):
    def manifest(self) -> dict[str, Any]: ...


@dataclass
class TaskRecord:
    """The outcome of one grid point.

    Attributes
    ----------
    index : int -- flat point index
    status : {"completed", "partial", "failed", "damaged"} -- "damaged": the point's
        file fails its content hash (only ever read, never written)
    message : str -- the error (failed), the study's status (partial), the damage
    wall_time : float -- [s] spent in the study
    dataset : xarray.Dataset or None -- the study's result (None when failed or stored)
    stored : bool -- the worker has written the point's file
    cpu_time : float -- [s] CPU time of the process spent in the study (with
        ``wall_time``, it tells the study's work from waiting for a shared core)
    """

    index: int
    status: str
    message: str
    wall_time: float
    dataset: xr.Dataset | None = None
    stored: bool = False
    cpu_time: float = float("nan")


# --- one point's file ----------------------------------------------------------------


def _encode_value(value: Any) -> Any:
    """Return an attribute value as strict JSON: strings as such, numbers tagged.

    Numbers and arrays keep their dtype and shape; non-finite floats are the strings
    "nan", "inf", "-inf" (JSON has none).
    """
    if value is None or isinstance(value, str):
        return value
    arr = np.asarray(value)
    if arr.dtype.kind not in "biufU":
        raise ValueError(f"attribute value {value!r} cannot be stored in a sweep point")
    flat = arr.ravel().tolist()
    if arr.dtype.kind == "f":
        flat = [x if math.isfinite(x) else repr(x) for x in flat]
    return {"dtype": arr.dtype.str, "shape": list(arr.shape), "data": flat}


def _decode_value(value: Any) -> Any:
    if not isinstance(value, dict):
        return value
    dtype = np.dtype(value["dtype"])
    data = [float(x) for x in value["data"]] if dtype.kind == "f" else value["data"]
    arr = np.array(data, dtype=dtype).reshape(value["shape"])
    return arr[()] if arr.ndim == 0 else arr


def _encode_attrs(attrs: Mapping[Any, Any]) -> dict[str, Any]:
    return {str(k): _encode_value(v) for k, v in attrs.items()}


def _decode_attrs(attrs: Mapping[str, Any]) -> dict[str, Any]:
    return {k: _decode_value(v) for k, v in attrs.items()}


def _npy_bytes(values: np.ndarray, name: str) -> tuple[bytes, bool]:
    """Return the ``.npy`` bytes of a variable (no pickle) and whether it was object."""
    is_object = values.dtype.kind == "O"
    if is_object:
        flat = values.ravel().tolist()
        if not all(isinstance(x, str) for x in flat):
            raise ValueError(
                f"variable {name!r} holds Python objects other than strings: "
                "cannot be stored in a sweep point"
            )
        values = np.array(flat, dtype=str).reshape(values.shape)
    buf = io.BytesIO()
    np.lib.format.write_array(buf, values, allow_pickle=False)
    return buf.getvalue(), is_object


def encode_point(header: Mapping[str, Any], ds: xr.Dataset | None) -> bytes:
    """Return the bytes of a point's file: ``header`` plus ``ds`` and their hash.

    Parameters
    ----------
    header : mapping -- JSON-ready fields (status, message, times, key, index)
    ds : xarray.Dataset or None -- the study's result (None: a failed point)
    """
    entries: dict[str, bytes] = {}
    table = []
    if ds is not None:
        names = [*ds.coords, *ds.data_vars]
        for i, name in enumerate(names):
            var = ds.variables[name]
            data, is_object = _npy_bytes(var.values, str(name))
            entry = f"var_{i:04d}.npy"
            entries[entry] = data
            table.append(
                {
                    "name": str(name),
                    "dims": [str(d) for d in var.dims],
                    "coord": name in ds.coords,
                    "object": is_object,
                    "attrs": _encode_attrs(var.attrs),
                    "entry": entry,
                }
            )
    body = {
        "format": POINT_FORMAT,
        "format_version": POINT_FORMAT_VERSION,
        **header,
        "has_data": ds is not None,
        "attrs": _encode_attrs(ds.attrs) if ds is not None else {},
        "variables": table,
    }
    head = json.dumps(body, indent=1, allow_nan=False).encode()
    digest = hashlib.sha256(head)
    for data in entries.values():
        digest.update(data)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_STORED) as zf:
        zf.writestr(_HEADER, head)
        for entry, data in entries.items():
            zf.writestr(entry, data)
        zf.writestr(_DIGEST, digest.hexdigest() + "\n")
    return buf.getvalue()


def decode_point(data: bytes) -> tuple[dict[str, Any], xr.Dataset | None]:
    """Return (header, Dataset or None) of a point's file; DamagedPoint if not one.

    The SHA-256 recorded at write time is checked before anything is decoded.
    """
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            recorded = zf.read(_DIGEST).decode().strip()
            head = zf.read(_HEADER)
            body = json.loads(head)
            digest = hashlib.sha256(head)
            arrays = {}
            for spec in body["variables"]:
                raw = zf.read(spec["entry"])
                digest.update(raw)
                arrays[spec["name"]] = raw
    except zipfile.BadZipFile as exc:  # the zip's own CRC-32 sees a change first
        what = "content hash mismatch" if "CRC" in str(exc) else "not a point file"
        raise DamagedPoint(f"{what} ({exc})") from None
    except (KeyError, ValueError, TypeError, EOFError) as exc:
        kind = type(exc).__name__
        raise DamagedPoint(f"not a readable point file ({kind})") from None
    if digest.hexdigest() != recorded:
        raise DamagedPoint("content hash mismatch")
    if body.get("format") != POINT_FORMAT:
        raise DamagedPoint(f"unknown format {body.get('format')!r}")
    if not body["has_data"]:
        return body, None
    coords, data_vars = {}, {}
    for spec in body["variables"]:
        values = np.lib.format.read_array(
            io.BytesIO(arrays[spec["name"]]), allow_pickle=False
        )
        if spec["object"]:
            values = values.astype(object)
        var = xr.Variable(spec["dims"], values, _decode_attrs(spec["attrs"]))
        (coords if spec["coord"] else data_vars)[spec["name"]] = var
    ds = xr.Dataset(data_vars, coords=coords, attrs=_decode_attrs(body["attrs"]))
    return body, ds


# --- the lock ------------------------------------------------------------------------


def _holder(lock: Path) -> str:
    """Return who holds ``lock``, as its holder wrote it (best effort)."""
    try:
        info = json.loads(lock.read_text())
        return f"pid {info['pid']} on {info['host']} since {info['started']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "another process"


@contextlib.contextmanager
def hold_lock(directory: Path) -> Iterator[None]:
    """Hold the exclusive lock of the store ``directory`` for the ``with`` body.

    Raises
    ------
    StoreInUse -- another process (or another sweep in this one) holds it.
    """
    import fcntl

    lock = directory / LOCK_NAME
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o666)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise StoreInUse(
                f"store {str(directory)!r} is in use by another sweep "
                f"({_holder(lock)}): wait for it to finish or use another -o"
            ) from None
        started = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())
        text = json.dumps(
            {"pid": os.getpid(), "host": socket.gethostname(), "started": started}
        )
        os.ftruncate(fd, 0)
        os.pwrite(fd, (text + "\n").encode(), 0)
        yield
    finally:
        os.close(fd)  # releases the lock


# --- the store -----------------------------------------------------------------------


class DamagedManifest(ValueError):
    """A store's manifest is unreadable or does not match its own key."""


def manifest_key(body: Mapping[str, Any]) -> str:
    """Return a sweep's content key: SHA-256 of its study, grid and fixed values."""
    core = {k: body[k] for k in ("study", "grid", "fixed")}
    return hashlib.sha256(json.dumps(core, sort_keys=True).encode()).hexdigest()


def read_manifest(directory: Path) -> dict[str, Any]:
    """Return the manifest of the store ``directory``, checked against its own key.

    Raises
    ------
    FileNotFoundError -- no manifest
    DamagedManifest -- not JSON, fields missing, or a key that its content does not
        give (an edited or damaged file)
    """
    mpath = directory / MANIFEST_NAME
    try:
        manifest = json.loads(mpath.read_bytes())
        key = manifest_key(manifest)
        n_points = math.prod(len(g["values"]) for g in manifest["grid"])
        ok = manifest["key"] == key and manifest["n_points"] == n_points
    except FileNotFoundError:
        raise
    except OSError as exc:
        raise DamagedManifest(f"unreadable ({exc.strerror})") from None
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise DamagedManifest(f"not a sweep manifest ({type(exc).__name__})") from None
    if not ok:
        raise DamagedManifest("its content does not match its key")
    return manifest


def _point_keys(directory: Path) -> set[str | None]:
    """Return the sweep keys in the point files (None: unreadable or netCDF)."""
    keys: set[str | None] = set()
    for path in (directory / "tasks").glob("task_*"):
        if path.suffix != ".npz":
            keys.add(None if path.suffix == ".nc" else "")
            continue
        try:
            with zipfile.ZipFile(path) as zf:
                keys.add(json.loads(zf.read(_HEADER)).get("sweep_key"))
        except (OSError, zipfile.BadZipFile, KeyError, ValueError, AttributeError):
            keys.add(None)
    keys.discard("")
    return keys



def _check_store_directory(path: Path, locked: bool = False) -> None:
    """Refuse a path that is a file or a non-empty directory of something else.

    Before the lock is taken, a directory holding a lock file is a store (perhaps
    being created by another sweep: the lock will say); under the lock, only the lock
    file and a manifest's temporary file (a creation killed halfway) may precede the
    manifest.
    """
    if path.exists() and not path.is_dir():
        raise ValueError(f"store {str(path)!r} is a file, expected a directory")
    if not path.is_dir() or (path / MANIFEST_NAME).is_file():
        return
    names = {p.name for p in path.iterdir()}
    if locked:
        temporary = f".{MANIFEST_NAME}."
        names = {n for n in names if n != LOCK_NAME and not n.startswith(temporary)}
    elif LOCK_NAME in names:
        return
    if names:
        raise ValueError(
            f"store {str(path)!r} is a non-empty directory without "
            f"{MANIFEST_NAME}: not a sweep store"
        )


class SweepStore:
    """The store directory of one sweep (see the module docstring)."""

    def __init__(self, path: str | Path, manifest: Mapping[str, Any]):
        self.path = Path(path)
        self.manifest = dict(manifest)
        self.key = str(manifest["key"])

    @classmethod
    @contextlib.contextmanager
    def locked(cls, path: str | Path, spec: _HasManifest) -> Iterator[SweepStore]:
        """Hold the store at ``path`` for ``spec`` (created or resumed) while in use.

        Nothing is created in a directory that is not a store; then the lock is taken
        and the manifest checked under it.

        Raises
        ------
        StoreInUse -- another sweep uses the store
        ValueError -- the store holds another sweep, or is not a store
        """
        path = Path(path)
        _check_store_directory(path)
        path.mkdir(parents=True, exist_ok=True)
        with hold_lock(path):
            yield cls.create_or_resume(path, spec)

    @classmethod
    def create_or_resume(cls, path: str | Path, spec: _HasManifest) -> SweepStore:
        """Return the store at ``path`` for ``spec``; refuse one of another sweep.

        Call it holding the lock (:meth:`locked`).
        """
        path = Path(path)
        manifest = spec.manifest()
        mpath = path / MANIFEST_NAME
        _check_store_directory(path, locked=True)
        if mpath.is_file():
            try:
                old = read_manifest(path)
            except DamagedManifest as exc:
                # The points carry the sweep's key: when all of them are of this
                # sweep, the manifest is rewritten from its arguments; else refused.
                keys = _point_keys(path)
                if keys - {manifest["key"]}:
                    raise ValueError(
                        f"store {str(path)!r}: {MANIFEST_NAME} is damaged ({exc}) and "
                        "the store holds points of another sweep: use another -o"
                    ) from None
                logger.warning(
                    "store %s: %s is damaged (%s); rewritten from this sweep's "
                    "arguments (its %d points are of this sweep)",
                    path,
                    MANIFEST_NAME,
                    exc,
                    len(list((path / "tasks").glob("task_*.npz"))),
                )
                write_text(mpath, json.dumps(manifest, indent=1) + "\n")
            else:
                if old["key"] != manifest["key"]:
                    raise ValueError(
                        f"store {str(path)!r} holds another sweep "
                        f"(study {old.get('study')}, "
                        f"grid {[g['name'] for g in old.get('grid', [])]}, set "
                        f"{old.get('fixed')}): use another -o or remove it"
                    )
                manifest = old  # an older store keeps its format version
        else:
            # The manifest first: a store interrupted here is still recognised as one.
            write_text(mpath, json.dumps(manifest, indent=1) + "\n")
        (path / "tasks").mkdir(exist_ok=True)
        return cls(path, manifest)

    @classmethod
    def open(cls, path: str | Path) -> SweepStore:
        """Return an existing store (for reading, or for a worker of its sweep)."""
        mpath = Path(path) / MANIFEST_NAME
        if not mpath.is_file():
            raise FileNotFoundError(
                f"{str(path)!r} is not a sweep store (no {MANIFEST_NAME})"
            )
        try:
            return cls(path, read_manifest(Path(path)))
        except DamagedManifest as exc:
            raise ValueError(
                f"store {str(path)!r}: {MANIFEST_NAME} is damaged ({exc}); rerunning "
                "the sweep with its arguments repairs it"
            ) from None

    def task_path(self, index: int) -> Path:
        """Return the file of flat point ``index``."""
        return self.path / "tasks" / f"task_{index:06d}.npz"

    def legacy_task_path(self, index: int) -> Path:
        """Return the netCDF file of point ``index`` in a store of format 1."""
        return self.path / "tasks" / f"task_{index:06d}.nc"

    def write(self, record: TaskRecord) -> Path:
        """Write one point's file (atomically, with its content hash)."""
        header = {
            "sweep_key": self.key,
            "index": int(record.index),
            "status": record.status,
            "message": record.message,
            "wall_time": _encode_value(float(record.wall_time)),
            "cpu_time": _encode_value(float(record.cpu_time)),
        }
        try:
            data = encode_point(header, record.dataset)
        except ValueError as exc:  # a value no point file can hold: a failed point
            header.update(status="failed", message=f"cannot store the result: {exc}")
            data = encode_point(header, None)
        path = self.task_path(record.index)
        with atomic_path(path) as tmp:
            tmp.write_bytes(data)
        return path

    def read(self, index: int) -> TaskRecord | None:
        """Return the record of point ``index``; None without a file.

        A file that fails its hash, or belongs to another sweep or point, gives a
        record of status "damaged" whose message says why.
        """
        path = self.task_path(index)
        if not path.is_file():
            legacy = self.legacy_task_path(index)
            return self._read_legacy(index, legacy) if legacy.is_file() else None
        try:
            body, ds = decode_point(path.read_bytes())
            if body.get("sweep_key") != self.key or body.get("index") != index:
                raise DamagedPoint("belongs to another sweep or point")
        except DamagedPoint as exc:
            return TaskRecord(index, "damaged", f"{path.name}: {exc}", float("nan"))
        except OSError as exc:
            reason = exc.strerror or type(exc).__name__
            return TaskRecord(index, "damaged", f"{path.name}: {reason}", float("nan"))
        status = str(body["status"])
        return TaskRecord(
            index,
            status,
            str(body["message"]),
            float(_decode_value(body["wall_time"])),
            ds if status != "failed" else None,
            cpu_time=float(_decode_value(body["cpu_time"])),
        )

    def _read_legacy(self, index: int, path: Path) -> TaskRecord:
        """Read a netCDF point of a format-1 store (written before the hash)."""
        try:
            with xr.open_dataset(path, engine="h5netcdf") as f:
                ds = f.load()
        except (OSError, ValueError) as exc:  # e.g. a file truncated by a full disk
            return TaskRecord(
                index, "damaged", f"{path.name}: unreadable ({exc})", float("nan")
            )
        attrs = ds.attrs
        if attrs.get("sweep_key") != self.key or int(attrs["sweep_index"]) != index:
            return TaskRecord(
                index,
                "damaged",
                f"{path.name}: belongs to another sweep or point",
                float("nan"),
            )
        status = str(attrs["sweep_status"])
        record = TaskRecord(
            index,
            status,
            str(attrs["sweep_message"]),
            float(attrs["sweep_wall_time"]),
            cpu_time=float(attrs.get("sweep_cpu_time", np.nan)),
        )
        if status != "failed":
            for k in (
                "sweep_key",
                "sweep_index",
                "sweep_status",
                "sweep_message",
                "sweep_wall_time",
                "sweep_cpu_time",
            ):
                ds.attrs.pop(k, None)
            record.dataset = ds
        return record

    def set_aside(self, index: int) -> Path | None:
        """Rename a damaged point's file to ``*.damaged`` (kept for inspection)."""
        for path in (self.task_path(index), self.legacy_task_path(index)):
            if path.is_file():
                aside = path.with_name(path.name + ".damaged")
                os.replace(path, aside)
                return aside
        return None

    def records(self) -> list[TaskRecord | None]:
        """Return the record (or None) of every point, in flat order."""
        return [self.read(i) for i in range(int(self.manifest["n_points"]))]
