"""``ancf report --quick`` runs and produces every figure file it lists (issue 7).

The figures' content is checked by the tests of the functions that compute them; here the
contract is the report itself: every script of the quick set succeeds, every figure named
in a sidecar exists and is a non-empty PNG, and README.md shows each of them.
"""

import subprocess
import sys

from ancf_core.report_cli import REPORT_SCRIPTS, load_sidecars


def test_report_quick_produces_every_listed_figure(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "ancf_core.cli", "report", "--quick", "--out", str(tmp_path)],
        capture_output=True, text=True, timeout=3000)
    assert proc.returncode == 0, proc.stderr[-3000:]
    readme = (tmp_path / "README.md").read_text()
    cars = load_sidecars(tmp_path)
    quick = {name for name, _, in_quick in REPORT_SCRIPTS if in_quick}
    assert {c["name"] + ".py" for c in cars} >= quick - {"bench_static.py"}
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
