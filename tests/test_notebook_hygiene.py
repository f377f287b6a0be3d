"""Notebook hygiene (tools/check_notebooks_clean.py): nbstripout's git filter, the check and the fix.

A notebook saved in JupyterLab after Run All carries outputs, execution counts, the kernel's
language_info and UI state.  With the filter installed (``make setup``) git sees no change, the
local check (staged copies) passes, and the CI check (the files themselves) fails until
``make clean-notebooks``.
"""

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TOOL = ROOT / "tools" / "check_notebooks_clean.py"
NOTEBOOK = "02_dvs_emulator.ipynb"  # nbformat 4.5, with stable cell ids

pytestmark = pytest.mark.skipif(shutil.which("git") is None, reason="needs git")


def _git(repo: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@example.org", *args], cwd=repo,
                          capture_output=True, text=True, check=True)


def _tool(repo: Path, *args: str, ci: str = "") -> subprocess.CompletedProcess:
    import os

    return subprocess.run([sys.executable, str(TOOL), *args], cwd=repo, capture_output=True, text=True,
                          env={**os.environ, "CI": ci})


def _save_in_the_lab(path: Path) -> None:
    """What JupyterLab 4 writes on Ctrl+S after Run All (kernelspec as the 'python3' kernel `make setup` names)."""
    nb = json.loads(path.read_text())
    nb["metadata"]["kernelspec"] = {"display_name": "Python 3", "language": "python", "name": "python3"}
    nb["metadata"]["language_info"] = {
        "codemirror_mode": {"name": "ipython", "version": 3}, "file_extension": ".py", "mimetype": "text/x-python",
        "name": "python", "nbconvert_exporter": "python", "pygments_lexer": "ipython3", "version": "3.11.7"}
    nb["metadata"]["widgets"] = {"application/vnd.jupyter.widget-state+json": {"state": {}}}
    for n, cell in enumerate(c for c in nb["cells"] if c["cell_type"] == "code"):
        cell["execution_count"] = n + 1
        cell["outputs"] = [{"name": "stdout", "output_type": "stream", "text": [f"out {n}\n"]}]
        cell["metadata"].update(scrolled=True, execution={"iopub.execute_input": "2026-12-17T09:00:00.000Z"})
    path.write_text(json.dumps(nb, indent=1, ensure_ascii=False) + "\n")


@pytest.fixture
def repo(tmp_path):
    """A git repository holding one committed notebook, with the filter installed."""
    _git(tmp_path, "init", "-q")
    (tmp_path / "notebooks").mkdir()
    shutil.copy(ROOT / "notebooks" / NOTEBOOK, tmp_path / "notebooks" / NOTEBOOK)
    res = _tool(tmp_path, "--install")
    assert res.returncode == 0, res.stderr
    _git(tmp_path, "add", "notebooks")
    _git(tmp_path, "commit", "-q", "-m", "notebook")
    return tmp_path


def _nbstripout_args() -> list[str]:
    sys.path.insert(0, str(TOOL.parent))
    try:
        import check_notebooks_clean

        return check_notebooks_clean.NBSTRIPOUT_ARGS
    finally:
        sys.path.remove(str(TOOL.parent))


def test_the_committed_notebooks_are_what_the_filter_commits(tmp_path):
    """Stripping today's committed notebooks with the project's options changes nothing, so
    installing the filter leaves a clean checkout clean (and the cell ids stay)."""
    names = subprocess.run(["git", "ls-files", "notebooks/*.ipynb"], cwd=ROOT, capture_output=True, text=True)
    if names.returncode or not names.stdout.split():
        pytest.skip("not a git checkout with notebooks")
    copies = []
    for i, name in enumerate(names.stdout.split()):
        blob = subprocess.run(["git", "show", f"HEAD:{name}"], cwd=ROOT, capture_output=True).stdout
        if blob:  # (empty: added but not committed yet)
            copies.append(tmp_path / f"{i}.ipynb")
            copies[-1].write_bytes(blob)
    check = subprocess.run([sys.executable, "-m", "nbstripout", *_nbstripout_args(), "--verify", *map(str, copies)],
                           capture_output=True, text=True)
    assert check.returncode == 0, f"not what the filter commits: {check.stdout}"


def test_a_lab_save_leaves_git_clean_and_the_local_check_passing(repo):
    """One repository, one story (each nbstripout run costs seconds of start-up, so the steps share it)."""
    path = repo / "notebooks" / NOTEBOOK
    committed = path.read_bytes()
    _save_in_the_lab(path)
    assert b'"output_type"' in path.read_bytes()
    assert _git(repo, "diff", "--stat").stdout == ""  # the filter strips what the save added
    # (git status lists the file until it is added: git trusts the changed size without running the filter)
    _git(repo, "add", "notebooks")
    assert _git(repo, "status", "--porcelain").stdout == ""
    local = _tool(repo, "notebooks")
    assert local.returncode == 0 and "0 not clean" in local.stdout, local.stdout + local.stderr
    # CI verifies the files themselves: it fails on the outputs, until make clean-notebooks strips them
    ci = _tool(repo, "notebooks", ci="true")
    assert ci.returncode == 1 and f"{NOTEBOOK}: the committed notebook carries outputs" in ci.stdout
    assert _tool(repo, "--fix", "notebooks").returncode == 0
    assert path.read_bytes() == committed
    # without the filter, a notebook staged with its outputs fails the local check
    _git(repo, "config", "--unset", "filter.nbstripout.clean")
    _git(repo, "config", "--unset", "filter.nbstripout.required")
    _save_in_the_lab(path)
    _git(repo, "add", "notebooks")
    res = _tool(repo, "notebooks")
    assert res.returncode == 1 and f"{NOTEBOOK}: the staged notebook carries outputs" in res.stdout
