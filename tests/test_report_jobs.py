"""``ancf report --jobs N``: the order rules of ``run_scripts`` (issue 14).

Checked on stand-in scripts (``python -c`` commands that record when they start and end),
so the rules are tested, not the report scripts: up to N ordinary scripts overlap, a
benchmark (``bench_*.py``) never overlaps anything and starts only after every ordinary
script has ended, a script in ``AFTER`` starts only after the scripts it reads have ended,
a failure keeps the script's last stderr line, and a script over its time limit is stopped.
"""

import sys
import time

from ancf_core.cli import report


def _task(name: str, log, seconds: float = 1.5, code: int = 0):
    """A stand-in report script: logs 'start'/'end' with times, sleeps, exits with code."""
    src = (f"import time,sys; f=open({str(log)!r},'a'); f.write('{name} start %r\\n' % "
           f"time.time()); f.flush(); time.sleep({seconds}); f.write('{name} end %r\\n' "
           f"% time.time()); f.close(); sys.stderr.write('first\\nlast words\\n'); "
           f"sys.exit({code})")
    return (name, name, [sys.executable, "-c", src])


def _spans(log) -> dict[str, tuple[float, float]]:
    times: dict[str, dict[str, float]] = {}
    for line in log.read_text().splitlines():
        name, what, t = line.split()
        times.setdefault(name, {})[what] = float(t)
    return {n: (t["start"], t["end"]) for n, t in times.items()}


def _overlap(a, b) -> bool:
    return a[0] < b[1] and b[0] < a[1]


def test_jobs_overlap_benchmarks_alone_and_dependencies_wait(tmp_path, monkeypatch):
    log = tmp_path / "log"
    monkeypatch.setattr(report, "AFTER", {"c.py": ("a.py",)})
    tasks = [_task("a.py", log), _task("bench_x.py", log), _task("b.py", log),
             _task("c.py", log), _task("bench_y.py", log)]
    results = report.run_scripts(tasks, jobs=2, timeout=60, cwd=tmp_path, env=None)
    assert sorted(r[0] for r in results) == sorted(t[0] for t in tasks)
    assert all(r[2] == "ok" for r in results), results
    s = _spans(log)
    assert _overlap(s["a.py"], s["b.py"])  # two at once with --jobs 2
    assert s["c.py"][0] >= s["a.py"][1]  # c reads a's outputs
    ordinary_end = max(s[n][1] for n in ("a.py", "b.py", "c.py"))
    assert s["bench_x.py"][0] >= ordinary_end and s["bench_y.py"][0] >= ordinary_end
    assert not _overlap(s["bench_x.py"], s["bench_y.py"])


def test_one_job_runs_in_order(tmp_path):
    log = tmp_path / "log"
    tasks = [_task("a.py", log, 0.2), _task("b.py", log, 0.2)]
    report.run_scripts(tasks, jobs=1, timeout=60, cwd=tmp_path, env=None)
    s = _spans(log)
    assert s["b.py"][0] >= s["a.py"][1]


def test_failure_and_timeout_are_reported(tmp_path):
    log = tmp_path / "log"
    tasks = [_task("bad.py", log, 0.1, code=3), _task("slow.py", log, 30.0)]
    t0 = time.perf_counter()
    results = {r[0]: r for r in report.run_scripts(tasks, jobs=2, timeout=2.0,
                                                   cwd=tmp_path, env=None)}
    assert time.perf_counter() - t0 < 20  # the slow one was stopped, not waited for
    assert results["bad.py"][2] == "failed (exit 3)"
    assert results["bad.py"][4] == "last words"
    assert results["slow.py"][2] == "timed out after 2 s"
