"""Shared helpers of the report scripts: deterministic figures and the figure sidecar.

Every report script writes its figures and a sidecar ``<name>.figures.json`` listing them
with a title and one paragraph saying what each shows; ``ancf report`` runs the scripts
and assembles ``reports/README.md`` from the sidecars.  No physics here.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

os.environ.setdefault("MPLBACKEND", "Agg")

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

HERE = Path(__file__).resolve().parent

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
    fig.savefig(path, metadata=meta, bbox_inches="tight")
    plt.close(fig)
    return path


def write_sidecar(out: Path, name: str, entries: list[dict], order: int = 50) -> Path:
    """Write ``<name>.figures.json``: entries of {file, title, paragraph} (files relative
    to ``out``); ``order`` sorts sections in the README."""
    for e in entries:
        missing = {"file", "title", "paragraph"} - set(e)
        if missing:
            raise ValueError(f"sidecar entry {e!r} lacks {sorted(missing)}")
    path = Path(out) / f"{name}.figures.json"
    path.write_text(json.dumps({"name": name, "order": order, "entries": entries},
                               indent=1, sort_keys=True) + "\n")
    return path
