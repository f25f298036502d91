"""The reports' provenance: ``git_commit`` of reports/_common.py says a checkout is
dirty exactly when the code that makes the figures differs from the commit (issue 14).

Checked on a throw-away git repository in ``tmp_path`` laid out like the project (code
outside ``reports/``, report scripts, shipped data and report outputs inside it), never
on the real checkout (other sessions share its working tree).  The expected flags follow
from the rule in ``git_commit``'s docstring, case by case: tracked code anywhere and the
report scripts and data count, report outputs and new files outside ``reports/`` do not.
"""

import importlib.util
import shutil
import subprocess
from pathlib import Path

import pytest

_COMMON = Path(__file__).resolve().parents[1] / "reports" / "_common.py"

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


@pytest.fixture(scope="module")
def common():
    """reports/_common.py, loaded from its file (reports/ is not a package)."""
    spec = importlib.util.spec_from_file_location("_report_common", _COMMON)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _git(root: Path, *args: str) -> str:
    proc = subprocess.run(
        ["git", "-C", str(root), "-c", "user.name=test", "-c",
         "user.email=t@example.org", "-c", "commit.gpgsign=false", *args],
        capture_output=True, text=True, check=True)
    return proc.stdout.strip()


#: the project's layout in miniature: code, a report script, its data, its outputs
FILES = {
    "pkg/model.py": "K = 1.0\n",
    "reports/_common.py": "# helpers\n",
    "reports/scene_report.py": "# a report script\n",
    "reports/data/record.csv": "t,x\n0,1\n",
    "reports/scene_report.figures.json": "{}\n",
    "reports/scene/run.nc": "netcdf bytes\n",
    "reports/README.md": "# reports\n",
}


@pytest.fixture
def repo(tmp_path):
    root = tmp_path / "checkout"
    for rel, text in FILES.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    _git(root, "init", "-q")
    _git(root, "add", ".")
    _git(root, "commit", "-q", "-m", "initial")
    return root


def test_clean_checkout(common, repo):
    got = common.git_commit(repo / "reports")
    assert got == {"commit": _git(repo, "rev-parse", "HEAD"), "dirty": False,
                   "dirty_paths": []}


def test_report_outputs_leave_it_clean(common, repo):
    # a report run rewrites its sidecar, data and README and adds new outputs
    (repo / "reports/scene_report.figures.json").write_text('{"run": 2}\n')
    (repo / "reports/scene/run.nc").write_text("other bytes\n")
    (repo / "reports/README.md").unlink()
    (repo / "reports/scene/new.png").write_text("png\n")
    (repo / "reports/other.figures.json").write_text("{}\n")
    assert common.git_commit(repo / "reports")["dirty"] is False


@pytest.mark.parametrize("rel", ["pkg/model.py", "reports/scene_report.py",
                                 "reports/_common.py", "reports/data/record.csv"])
def test_changed_code_scripts_or_data_make_it_dirty(common, repo, rel):
    # tracked code outside reports/ (what the old flag missed: it looked only inside
    # reports/), a report script and the shipped data all made the figures
    (repo / rel).write_text("changed\n")
    (repo / "reports/scene/run.nc").write_text("other bytes\n")  # an output: not listed
    got = common.git_commit(repo / "reports")
    assert got["dirty"] is True and got["dirty_paths"] == [rel]


def test_staged_deleted_and_renamed_code_make_it_dirty(common, repo):
    (repo / "pkg/model.py").write_text("K = 2.0\n")
    _git(repo, "add", "pkg/model.py")  # staged, working tree = index
    got = common.git_commit(repo / "reports")
    assert got["dirty_paths"] == ["pkg/model.py"]
    _git(repo, "reset", "-q", "--hard")
    (repo / "reports/_common.py").unlink()
    assert common.git_commit(repo / "reports")["dirty_paths"] == ["reports/_common.py"]
    _git(repo, "reset", "-q", "--hard")
    _git(repo, "mv", "pkg/model.py", "pkg/renamed.py")
    got = common.git_commit(repo / "reports")
    assert got["dirty"] is True
    assert set(got["dirty_paths"]) == {"pkg/model.py", "pkg/renamed.py"}


def test_untracked_files(common, repo):
    # a new file outside reports/ is no code that ran (it is imported by nothing
    # committed); a new report script or data file under reports/ is
    (repo / "pkg/scratch.py").write_text("x = 1\n")
    assert common.git_commit(repo / "reports")["dirty"] is False
    (repo / "reports/new_report.py").write_text("# new\n")
    got = common.git_commit(repo / "reports")
    assert got["dirty_paths"] == ["reports/new_report.py"]


def test_path_with_spaces_and_a_subdirectory_call(common, tmp_path):
    # paths are read from `git status -z` (no quoting); the flag is the same whichever
    # directory of the checkout the scripts live in
    root = tmp_path / "a checkout"
    for rel, text in FILES.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text(text)
    (root / "pkg/my module.py").write_text("x = 1\n")
    _git(root, "init", "-q")
    _git(root, "add", ".")
    _git(root, "commit", "-q", "-m", "initial")
    (root / "pkg/my module.py").write_text("x = 2\n")
    got = common.git_commit(root / "reports")
    assert got["dirty_paths"] == ["pkg/my module.py"]


def test_not_a_checkout(common, tmp_path):
    assert common.git_commit(tmp_path) == {"commit": "unknown", "dirty": False,
                                           "dirty_paths": []}
