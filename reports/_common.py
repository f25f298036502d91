"""Shared helpers of the report scripts: deterministic figures and the figure sidecar.

Every report script writes its figures and a sidecar ``<name>.figures.json`` listing them
with a title and one paragraph saying what each shows, and the provenance of the run that
made them (:func:`provenance`: commit, command, cores, load, date, run id); ``ancf report``
runs the scripts and assembles ``reports/README.md`` from the sidecars of its own run.  An
entry may list ``checks``: the numbers its paragraph states, each with the data file and the
quantity it comes from, so that ``tests/test_report.py`` can compare caption and data.
No physics here.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from ancf_core.atomic import atomic_path, write_text  # noqa: E402

HERE = Path(__file__).resolve().parent

#: Environment variable by which ``ancf report`` hands its run id to the scripts it runs;
#: a script run by hand makes its own (one run = one script then).
RUN_ID_ENV = "ANCF_REPORT_RUN"

#: Load average when this script started (the end value is taken at write time).
_LOAD_AT_START = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
_STARTED = time.time()


#: Where a report script's inputs live inside the reports directory: the scripts
#: themselves (``*.py``) and the shipped data they read (``data/``).  Every other file
#: under the reports directory is a report output and leaves the checkout clean.
REPORT_INPUT_DIRS = ("data/",)


def _inside(rel: str, prefix: str | None) -> bool:
    """True if ``rel`` (relative to the checkout) lies in its directory ``prefix``."""
    return prefix is not None and (not prefix or rel.startswith(prefix + "/"))


def _is_report_output(rel: str, prefix: str | None) -> bool:
    """True if ``rel`` (a path relative to the checkout) is an output of the report
    scripts in the checkout's directory ``prefix`` (None: the scripts lie outside)."""
    if not _inside(rel, prefix):
        return False
    inner = rel[len(prefix) + 1:] if prefix else rel
    return not (inner.endswith(".py") or inner.startswith(REPORT_INPUT_DIRS))


def _status_paths(porcelain_z: str) -> list[tuple[str, str]]:
    """Return (XY, path) of ``git status --porcelain=v1 -z`` output; a rename or copy
    gives two entries, its new and its original path."""
    out, tokens = [], porcelain_z.split("\0")
    i = 0
    while i < len(tokens):
        tok = tokens[i]
        i += 1
        if len(tok) < 4:
            continue
        xy, rel = tok[:2], tok[3:]
        out.append((xy, rel))
        if xy[0] in "RC" and i < len(tokens):  # the original path follows
            out.append((xy, tokens[i]))
            i += 1
    return out


def git_commit(path: Path = HERE) -> dict:
    """Return ``{"commit": sha or "unknown", "dirty": bool, "dirty_paths": list}``
    of the checkout holding the report scripts' directory ``path``.

    ``dirty`` is true when the code that made the figures is not exactly the
    committed code: a tracked file anywhere in the checkout differs from the commit
    (modified, staged, deleted, renamed), or an untracked report script (``*.py``)
    or data file (``data/``) lies in ``path``.  Report outputs (the other files
    under ``path``) do not count, so a report run does not make its checkout dirty.
    ``dirty_paths``: the paths that make it dirty (relative to the checkout, at
    most 20).
    """
    path = Path(path).resolve()

    def git(*a, cwd=path):
        return subprocess.run(["git", "-C", str(cwd), *a], capture_output=True,
                              text=True, timeout=30)
    unknown = {"commit": "unknown", "dirty": False, "dirty_paths": []}
    try:
        head = git("rev-parse", "HEAD")
        top = git("rev-parse", "--show-toplevel")
        if head.returncode != 0 or top.returncode != 0:
            return unknown
        root = Path(top.stdout.strip()).resolve()
        try:
            prefix = path.relative_to(root).as_posix()
            prefix = "" if prefix == "." else prefix
        except ValueError:  # the scripts are not in this checkout
            prefix = None
        status = git("status", "--porcelain=v1", "-z", "--untracked-files=all",
                     "--ignored=no", cwd=root)
        if status.returncode != 0:
            return unknown
        dirty = []
        for xy, rel in _status_paths(status.stdout):
            if _is_report_output(rel, prefix):
                continue
            if xy == "??" and not _inside(rel, prefix):  # not code that ran
                continue
            if rel not in dirty:
                dirty.append(rel)
        return {"commit": head.stdout.strip(), "dirty": bool(dirty),
                "dirty_paths": dirty[:20]}
    except (OSError, subprocess.SubprocessError):
        return unknown


def run_id() -> str:
    """Return this run's id: ``ancf report``'s (``ANCF_REPORT_RUN``, shared by every script
    of one report run), else one of this script process (``script-DATE-PID``)."""
    date = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(_STARTED))
    return os.environ.get(RUN_ID_ENV) or f"script-{date}-{os.getpid()}"


def provenance() -> dict:
    """Return the provenance of this script run: run id, commit, command, cores, load, date.

    The run id comes from ``ancf report`` (environment ``ANCF_REPORT_RUN``) so that all
    sidecars of one report run share it; a script run by hand gets its own id.
    """
    date = time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(_STARTED))
    load_end = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    argv = [Path(sys.argv[0]).name, *sys.argv[1:]] if sys.argv and sys.argv[0] else []
    return {
        "run_id": run_id(),
        **git_commit(),
        "command": os.environ.get("ANCF_REPORT_COMMAND") or " ".join(["python", *argv]),
        "script_command": " ".join(["python", *argv]),
        "cpu_count": os.cpu_count(),
        "load_average_start": round(_LOAD_AT_START, 2),
        "load_average_end": round(load_end, 2),
        "date": date,
        "wall_time": round(time.time() - _STARTED, 1),
    }

#: Fixed style and metadata so that the same data give byte-identical files.
STYLE = {"figure.dpi": 110, "savefig.dpi": 110, "font.size": 9, "axes.grid": True,
         "grid.alpha": 0.3, "svg.hashsalt": "ancfkit", "path.simplify": False}
plt.rcParams.update(STYLE)


def parse_args(description: str) -> argparse.Namespace:
    """Return the standard ``--out DIR`` / ``--quick`` arguments of a report script."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--out", type=Path, default=HERE, help="output directory")
    ap.add_argument("--quick", action="store_true", help="reduced set for CI")
    args = ap.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    return args


def save_figure(fig, path: Path) -> Path:
    """Save ``fig`` deterministically (no timestamps in the metadata) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"Software": None} if path.suffix == ".png" else {"Date": None}
    with atomic_path(path) as tmp:  # no half-written figure (ancf_core.atomic)
        fig.savefig(tmp, metadata=meta, bbox_inches="tight")
    plt.close(fig)
    return path


def provenance_line() -> str:
    """Return one Markdown line of :func:`provenance` for the head of a table file."""
    p = provenance()
    dirty = (" with uncommitted code changes (" + ", ".join(p["dirty_paths"]) + ")"
             if p["dirty"] else "")
    return (f"Made by `{p['script_command']}` (run `{p['run_id']}`) at commit "
            f"`{p['commit'][:10]}`{dirty}, {p['date']}, {p['cpu_count']} cores, load "
            f"average {p['load_average_start']} at the start, {p['load_average_end']} at "
            "the end.")


def check(data: str, quantity: str, value: float, text: str | None = None,
          rtol: float | None = None, reduce: str | None = None, t_from: float | None = None,
          other: str | None = None, per: str | None = None, where: dict | None = None,
          index: int | None = None) -> dict:
    """Return one sidecar check: the paragraph states ``value`` of ``quantity`` in ``data``.

    Parameters
    ----------
    data : str -- data file relative to the output directory (``.nc`` or ``.json``)
    quantity : str -- ``attrs.NAME`` (netCDF global attribute) or a JSON key path
        ``a.b[0]``; for netCDF also ``VAR.attrs.NAME``
    value : float -- the value the script computed and formatted into the paragraph
    text : str, optional -- the value as printed in the paragraph (checked to occur there)
    rtol : float, optional -- relative tolerance of the comparison; default from the
        printed digits (half a unit of the last printed significant digit)
    reduce : str, optional -- for a time series: ``min``, ``max``, ``mean``, ``last``,
        ``absmax``; ``pin_to_tip_max`` (largest distance between the first and the last
        node of ``position``); ``rel_diff_pct`` (largest difference from the same variable
        in ``other``, in percent of its range there)
    t_from : float, optional -- reduce only over time >= t_from [s]
    other : str, optional -- the second data file of ``rel_diff_pct``
    per : str, optional -- a quantity of the same data file the value is divided by
        (e.g. ``attrs.omega_scale`` for omega / sqrt(g/L))
    where : dict, optional -- for a table Dataset (one dim): keep the rows whose
        variables equal these values (e.g. ``{"scene": "pendulum", "kind": "ok"}``)
        before ``reduce`` (which may then also be ``at``, with ``index`` into those rows)
    index : int, optional -- the row of ``reduce="at"``
    """
    c = {"data": data, "quantity": quantity, "value": float(value)}
    for k, v in (("reduce", reduce), ("t_from", t_from), ("other", other), ("per", per),
                 ("where", where), ("index", index)):
        if v is not None:
            c[k] = v
    if text is not None:
        c["text"] = text
    if rtol is not None:
        c["rtol"] = float(rtol)
    return c


def write_json(path: Path, obj) -> Path:
    """Write ``obj`` as JSON atomically (temp file in the target's directory, os.replace)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, json.dumps(obj, indent=1, sort_keys=True) + "\n")  # fsync, rename
    return path


def write_sidecar(out: Path, name: str, entries: list[dict], order: int = 50) -> Path:
    """Write ``<name>.figures.json``: entries of {file, title, paragraph[, checks]} (files
    relative to ``out``), the run's :func:`provenance`; ``order`` sorts sections in the
    README."""
    for e in entries:
        missing = {"file", "title", "paragraph"} - set(e)
        if missing:
            raise ValueError(f"sidecar entry {e!r} lacks {sorted(missing)}")
        for c in e.get("checks", []):
            if "text" in c and c["text"] not in e["paragraph"]:
                raise ValueError(f"sidecar {name}: check text {c['text']!r} is not in the "
                                 f"paragraph of {e['file']}")
    return write_json(Path(out) / f"{name}.figures.json",
                      {"name": name, "order": order, "entries": entries,
                       "provenance": provenance()})
