"""Output files: atomic writes and the checks made before a long computation.

This module is the one home of how ancfkit writes a file (Datasets, figures, JSON,
manifests, FMUs, tables): the bytes go to a temporary file in the target's directory,
are flushed to disk (``fsync``) and renamed over the target with ``os.replace``, which
is atomic on POSIX.  A crash, SIGKILL or full disk therefore leaves either the old file
or the new one, never half of one, and a failed write removes its temporary file.

It also owns :func:`check_output_path`, the check of an output option made *before* the
computation (extension, not empty, not a directory, directory writable, not one of the
command's inputs) so that an hour of work is not lost to a bad path.  It does not decide
which files a command writes; the commands do.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

__all__ = [
    "atomic_path",
    "check_output_directory",
    "check_output_path",
    "json_safe",
    "json_text",
    "partial_path",
    "write_bytes",
    "write_json",
    "write_text",
]


def _umask() -> int:
    # os.umask can only be read by setting it; set it back at once.
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _fsync_directory(directory: Path) -> None:
    """Flush the directory entry of a rename (POSIX; a no-op where unsupported)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``target``; on success rename it onto ``target``.

    The temporary file lives in the target's directory (a rename across file systems
    would not be atomic) and keeps the target's extension (matplotlib and others
    choose the format by it).  When the ``with`` body returns, the file is fsynced and
    ``os.replace``-d onto ``target`` with the permissions a new file would get
    (``0o666 & ~umask``); when it raises (including KeyboardInterrupt), the temporary
    file is removed and ``target`` is untouched.

    Parameters
    ----------
    target : path -- the file to write; missing parent directories are created

    Yields
    ------
    Path -- where to write

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with atomic_path(d / "a.txt") as tmp:
    ...     _ = tmp.write_text("hello")
    >>> (d / "a.txt").read_text(), sorted(p.name for p in d.iterdir())
    ('hello', ['a.txt'])
    """
    target = Path(target)
    if target.is_dir():
        raise IsADirectoryError(21, "is a directory, not a file", str(target))
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(
        dir=target.parent, prefix=f".{target.name}.", suffix=f".part{target.suffix}"
    )
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_directory(target.parent)


def write_bytes(target: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``target`` atomically; return the path."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)
    return Path(target)


def write_text(target: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``target`` atomically; return the path."""
    return write_bytes(target, text.encode("utf-8"))


def json_safe(obj: Any) -> Any:
    """Return ``obj`` with NumPy values as Python ones and non-finite floats as None.

    JSON has no NaN or infinity (RFC 8259); ``json.dumps`` would print the invalid
    tokens ``NaN`` and ``Infinity``.  Mappings, lists, tuples and arrays are converted
    recursively.

    Examples
    --------
    >>> import numpy as np
    >>> json_safe({"a": np.float64(np.nan), "b": [1.0, np.inf], "c": np.int64(3)})
    {'a': None, 'b': [1.0, None], 'c': 3}
    """
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "tolist") and callable(obj.tolist):  # NumPy arrays and scalars
        return json_safe(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def json_text(obj: Any, indent: int | None = None) -> str:
    """Return ``obj`` as strict JSON text (non-finite numbers as null)."""
    return json.dumps(json_safe(obj), indent=indent, allow_nan=False)


def write_json(
    target: str | os.PathLike[str], obj: Any, indent: int | None = 1
) -> Path:
    """Write ``obj`` as strict JSON (:func:`json_safe`) atomically; return the path."""
    return write_text(target, json_text(obj, indent=indent) + "\n")


def partial_path(path: str | os.PathLike[str]) -> Path:
    """Return where an unfinished result goes when ``path`` holds an earlier one.

    A failed or interrupted run never replaces an existing output file: it is written
    beside it, ``RUN.partial.nc`` for ``RUN.nc``.

    Examples
    --------
    >>> partial_path("out/run.nc").as_posix()
    'out/run.partial.nc'
    """
    p = Path(path)
    return p.with_name(f"{p.stem}.partial{p.suffix}")


def _nearest_existing(path: Path) -> Path:
    for parent in (path, *path.parents):
        if parent.exists():
            return parent
    return Path(".")


def _probe_directory(base: Path, option: str, text: str) -> None:
    """Raise ValueError unless a file can be created in the existing directory base."""
    try:
        fd, probe = tempfile.mkstemp(dir=base, prefix=".ancf-write-probe-")
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise ValueError(
            f"{option} {text!r}: cannot create files in {str(base)!r} ({reason})"
        ) from None
    os.close(fd)
    os.unlink(probe)


def check_output_directory(
    path: str | os.PathLike[str], *, option: str = "--out"
) -> Path:
    """Check an output directory before the computation; return it.

    Refuses (ValueError naming the option and the path) an empty name, a path that
    is a file or lies under a file, and a directory where no file can be created.
    The directory need not exist yet (it is created when written to).
    """
    text = os.fspath(path)
    if not text.strip():
        raise ValueError(f"{option} {text!r}: empty directory name")
    out = Path(text)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{option} {text!r}: is a file, expected a directory")
    base = _nearest_existing(out.absolute())
    if not base.is_dir():
        raise ValueError(f"{option} {text!r}: {str(base)!r} is a file, not a directory")
    _probe_directory(base, option, text)
    return out


def check_output_path(
    path: str | os.PathLike[str] | None,
    *,
    option: str = "-o",
    suffixes: Iterable[str] = (),
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> Path | None:
    """Check an output path before the computation; return it (None stays None).

    Refuses, with a ValueError naming the option and the path: an empty path, a
    wrong extension, a path that is a directory, one whose parent is a file, one
    that is one of ``inputs`` (no command overwrites its own input), and a directory
    where no file can be created (probed by creating and removing a temporary file,
    which also catches read-only file systems and works for root, whom permission
    bits do not stop).

    Parameters
    ----------
    path : path or None -- the option's value
    option : str -- the option's name for the message
    suffixes : iterable of str -- allowed extensions (``".nc"``); empty: any
    inputs : iterable of paths -- the command's input files

    Raises
    ------
    ValueError

    Examples
    --------
    >>> check_output_path("", option="-o")
    Traceback (most recent call last):
    ...
    ValueError: -o '': empty output file name
    """
    if path is None:
        return None
    text = os.fspath(path)
    if not text.strip():
        raise ValueError(f"{option} {text!r}: empty output file name")
    out = Path(text)
    resolved = out.resolve()
    for item in inputs:
        if item is not None and Path(item).resolve() == resolved:
            raise ValueError(
                f"{option} {text!r}: is also an input of this command; "
                "write to another file"
            )
    allowed = tuple(suffixes)
    if allowed and out.suffix.lower() not in allowed:
        raise ValueError(
            f"{option} {text!r}: expected a file name ending in {' or '.join(allowed)}"
        )
    if out.is_dir():
        raise ValueError(f"{option} {text!r}: is a directory, expected a file name")
    base = _nearest_existing(out.absolute().parent)
    if not base.is_dir():
        raise ValueError(f"{option} {text!r}: {str(base)!r} is a file, not a directory")
    _probe_directory(base, option, text)
    return out
