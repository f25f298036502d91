"""The reports: ``ancf report --quick`` produces every figure it lists, from one run, and
every number a caption states is the value its data file holds (issues 7 and 14).

Each sidecar entry lists ``checks``: a number its paragraph prints, the data file and the
quantity it comes from (a netCDF variable reduced over time, a netCDF attribute or a JSON
key).  The reductions are recomputed here from the data files, independently of the report
scripts, so a caption that was typed by hand, edited after the run or computed from other
data than the file it names fails.  The committed sidecars under ``reports/`` are checked the
same way against the committed data files, and must carry their provenance.
"""

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from ancf_core.cli.report import REPORT_SCRIPTS, load_sidecars

REPORTS = Path(__file__).resolve().parent.parent / "reports"

#: Provenance every sidecar records (reports/_common.py: provenance()).
PROVENANCE = {"run_id", "commit", "command", "cpu_count", "load_average_start",
              "load_average_end", "date"}


def _json_value(obj, path: str):
    for key, index in re.findall(r"([^.\[\]]+)|\[(\d+)\]", path):
        obj = obj[key] if key else obj[int(index)]
    return float(obj)


def _series(ds: xr.Dataset, c: dict) -> np.ndarray:
    da = ds[c["quantity"]]
    if "where" in c:  # rows of a table Dataset
        dim = da.dims[0]
        keep = np.ones(ds.sizes[dim], bool)
        for name, value in c["where"].items():
            keep &= ds[name].values.astype(str) == str(value)
        da = da.isel({dim: np.flatnonzero(keep)})
    if "t_from" in c:
        da = da.where(ds.time >= c["t_from"] - 1e-12, drop=True)
    return np.asarray(da.values)


def data_value(root: Path, c: dict) -> float:
    """Recompute the quantity of check ``c`` from its data file under ``root``."""
    if "per" in c:  # a ratio of two quantities of the same file
        base = {k: v for k, v in c.items() if k != "per"}
        return _data_value(root, base) / _data_value(root, {**base, "quantity": c["per"],
                                                             "reduce": None})
    return _data_value(root, c)


def _data_value(root: Path, c: dict) -> float:
    path = root / c["data"]
    if path.suffix == ".json":
        return _json_value(json.loads(path.read_text()), c["quantity"])
    with xr.open_dataset(path) as ds:
        q = c["quantity"]
        if q.startswith("attrs."):
            return _json_value(ds.attrs, q[len("attrs."):])
        if ".attrs." in q:
            var, name = q.split(".attrs.")
            return float(ds[var].attrs[name])
        reduce = c.get("reduce")
        if reduce is None:
            return float(ds[q].values)
        x = _series(ds, c)
        if reduce == "pin_to_tip_max":
            return float(np.max(np.linalg.norm(x[:, -1] - x[:, 0], axis=-1)))
        if reduce == "rel_diff_pct":
            with xr.open_dataset(root / c["other"]) as other:
                y = _series(other, c)
            return float(100 * np.max(np.abs(x - y)) / np.ptp(y))
        if reduce == "at":
            return float(x[c["index"]])
        if "where" in c:
            x = x[np.isfinite(x)]
        return float({"min": np.min, "max": np.max, "mean": np.mean,
                      "last": lambda a: a[-1], "absmax": lambda a: np.max(np.abs(a)),
                      "count": lambda a: np.count_nonzero(a)}[reduce](x))


def printed_half_unit(text: str) -> float:
    """Half a unit of the last printed digit of ``text`` (e.g. '0.142' -> 5e-4)."""
    m = re.fullmatch(r"[-+]?\d*\.?(\d*)(?:e([-+]?\d+))?%?", text.strip())
    assert m, f"check text {text!r} is not a plain number"
    return 0.5 * 10.0 ** (int(m.group(2) or 0) - len(m.group(1)))


def caption_mismatches(root: Path, cars: list[dict]) -> list[str]:
    """Return, for every check of every sidecar entry, a message where it fails."""
    bad = []
    for car in cars:
        for e in car["entries"]:
            for c in e.get("checks", []):
                where = f"{car['name']}: {e['file']}: {c['quantity']} in {c['data']}"
                try:
                    got = data_value(root, c)
                except (OSError, KeyError, ValueError, IndexError) as exc:
                    bad.append(f"{where}: cannot read ({exc})")
                    continue
                # the script's value and the data file's agree to float rounding of the
                # netCDF/JSON round trip (both are float64)
                if not np.isclose(got, c["value"], rtol=1e-9, atol=1e-300):
                    bad.append(f"{where}: data {got!r}, sidecar {c['value']!r}")
                if "text" in c:
                    if c["text"] not in e["paragraph"]:
                        bad.append(f"{where}: {c['text']!r} not in the paragraph")
                    printed = float(c["text"].rstrip("%"))
                    tol = c.get("rtol", 0.0) * abs(got) + printed_half_unit(c["text"])
                    if abs(printed - got) > tol * (1 + 1e-9):
                        bad.append(f"{where}: paragraph says {c['text']}, data {got:.6g}")
    return bad


@pytest.mark.parametrize("text,half", [("0.142", 5e-4), ("13.3818", 5e-5), ("2", 0.5),
                                       ("1.1e-05", 5e-7), ("0.14%", 5e-3)])
def test_printed_half_unit(text, half):
    # by hand: the last printed digit of each text
    assert np.isclose(printed_half_unit(text), half, rtol=1e-12)


def test_caption_check_catches_a_wrong_number(tmp_path):
    # a sidecar whose paragraph says 0.15 of a series whose maximum is 0.142: must fail;
    # the right number passes (so the check can fail and can pass)
    xr.Dataset({"r": ("time", [0.1, 0.142, 0.12])},
               coords={"time": [0.0, 1.0, 2.0]}).to_netcdf(tmp_path / "d.nc")
    entry = {"file": "f.png", "paragraph": "peak 0.15 m",
             "checks": [{"data": "d.nc", "quantity": "r", "reduce": "max", "value": 0.142,
                         "text": "0.15"}]}
    assert caption_mismatches(tmp_path, [{"name": "x", "entries": [entry]}])
    entry["paragraph"] = "peak 0.142 m"
    entry["checks"][0]["text"] = "0.142"
    assert caption_mismatches(tmp_path, [{"name": "x", "entries": [entry]}]) == []


def test_report_quick_produces_every_listed_figure(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "ancf_core.cli", "report", "--quick", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=3000)
    assert proc.returncode == 0, proc.stderr[-3000:]
    readme = (tmp_path / "README.md").read_text()
    cars = load_sidecars(tmp_path)
    quick = {name for name, _, in_quick in REPORT_SCRIPTS if in_quick}
    assert {c["name"] + ".py" for c in cars} >= quick - {"bench_static.py"}
    # one run: every sidecar has the full provenance and the same run id
    assert all(PROVENANCE <= set(c["provenance"]) for c in cars)
    assert len({c["provenance"]["run_id"] for c in cars}) == 1
    n = 0
    for car in cars:
        for e in car["entries"]:
            path = tmp_path / e["file"]
            assert path.exists() and path.stat().st_size > 0, e["file"]
            if path.suffix == ".png":
                assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
                assert f"]({e['file']})" in readme
            n += 1
    assert n >= len(quick)
    assert caption_mismatches(tmp_path, cars) == []
    # the quick helicoseir report runs the direct method (seconds; the default inertial
    # shooting takes minutes) and its caption says so
    with xr.open_dataset(tmp_path / "helicoseir" / "branches.nc") as ds:
        assert ds.attrs["study_method"] == "direct"
    heli = next(c for c in cars if c["name"] == "helicoseir_report")
    assert all("`--method direct`" in e["paragraph"] for e in heli["entries"])
    # the assembled README refuses to mix: a sidecar of another run is left out
    foreign = dict(cars[0], name="foreign", provenance={**cars[0]["provenance"],
                                                        "run_id": "another-run"})
    (tmp_path / "foreign.figures.json").write_text(json.dumps(foreign))
    proc = subprocess.run(
        [sys.executable, "-m", "ancf_core.cli", "report", "--assemble", "--out",
         str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert proc.returncode != 0 and "more than one run" in proc.stderr


def test_committed_sidecars_match_their_data():
    cars = load_sidecars(REPORTS)
    assert cars
    assert caption_mismatches(REPORTS, cars) == []
    for car in cars:
        for e in car["entries"]:
            assert (REPORTS / e["file"]).exists(), e["file"]


def test_committed_sidecars_record_their_provenance():
    cars = load_sidecars(REPORTS)
    missing = [c["name"] for c in cars if not PROVENANCE <= set(c.get("provenance", {}))]
    assert missing == [], f"sidecars without provenance (regenerate them): {missing}"


def test_every_report_script_is_listed():
    # a script that `ancf report` does not run makes outputs no report run reproduces
    # (helpers are named with a leading underscore: _common.py, _exudyn_peer.py)
    scripts = {p.name for p in REPORTS.glob("[a-z]*.py")}
    assert scripts - {name for name, _, _ in REPORT_SCRIPTS} == set()
