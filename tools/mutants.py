"""Mutation testing of the core modules with mutmut (``make mutants``; not part of CI).

Each module is mutated on its own, against its own test file only, in a scratch copy of the
repository under ``mutants/<name>/`` (git-ignored): mutmut writes the mutated code into
``mutants/<name>/mutants/`` and never touches the working tree.  The score is the share of
mutants that a test kills (a timeout counts as killed: the mutant hung the code).

Usage:
    python tools/mutants.py                 # every module, one worker
    python tools/mutants.py dvs whitening   # some of them
    python tools/mutants.py --jobs 2 grasp  # two mutmut workers
    python tools/mutants.py --rev HEAD dvs  # what is committed, not the working tree
    python tools/mutants.py --list          # the modules and their test files

Afterwards ``cd mutants/<name> && mutmut show <mutant>`` prints one mutant's diff.
Needs mutmut (requirements-bench.txt).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
WORK = ROOT / "mutants"

# name: (files to mutate, the test files that hold them)
MODULES = {
    "grasp": (["course_lib/grasp.py"], ["tests/test_grasp.py"]),
    "metrics": (["course_lib/metrics.py"], ["tests/test_metrics.py"]),
    "events": (["course_lib/events.py", "course_lib/events/*.py"], ["tests/test_events.py"]),
    "dvs": (["course_lib/dvs/*.py"], ["tests/test_dvs.py"]),
    "ransac": (["course_lib/segmentation/ransac.py"], ["tests/test_ransac.py"]),
    "whitening": (["course_lib/lenz/whitening.py"], ["tests/test_lenz_whitening.py"]),
}
KILLED = {"killed", "timeout", "caught by type check"}


COPIED = ("course_lib", "tests", "data", "pyproject.toml")


def prepare(name: str, rev: str | None = None) -> Path:
    """A fresh scratch copy for module ``name``: the library, the tests, the data and a mutmut config.

    rev: a git revision to copy (e.g. HEAD: what is committed) instead of the working tree.
    """
    files, tests = MODULES[name]
    work = WORK / name
    if work.exists():
        shutil.rmtree(work)
    work.mkdir(parents=True)
    if rev:
        archive = subprocess.run(["git", "archive", rev, *COPIED], cwd=ROOT, capture_output=True, check=True)
        subprocess.run(["tar", "-x", "-C", str(work)], input=archive.stdout, check=True)
        shutil.rmtree(work / "data" / "generated", ignore_errors=True)
    else:
        skip = shutil.ignore_patterns("__pycache__", "*.pyc", ".hypothesis", "generated")
        for folder in COPIED[:-1]:
            shutil.copytree(ROOT / folder, work / folder, ignore=skip)
        shutil.copy(ROOT / "pyproject.toml", work / "pyproject.toml")
    lines = "\n    ".join
    (work / "setup.cfg").write_text(
        "[mutmut]\n"
        "source_paths = course_lib\n"
        f"only_mutate =\n    {lines(files)}\n"
        "also_copy = data\n"
        f"pytest_add_cli_args_test_selection =\n    {lines(tests)}\n"
        "pytest_add_cli_args =\n    -p\n    no:cacheprovider\n    -p\n    no:xdist\n    -q\n"
        # the stats run needs every test's coverage; -x after the first failure is mutmut's own choice
        "timeout_multiplier = 5.0\n"
    )
    return work


def run(name: str, jobs: int, rev: str | None = None) -> tuple[int, int, list[str]]:
    """Run mutmut on module ``name``; return (killed, total, the survivors' lines)."""
    work = prepare(name, rev)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
    mutmut = [sys.executable, "-m", "mutmut"]
    print(f"== {name}: mutating {', '.join(MODULES[name][0])} against {', '.join(MODULES[name][1])}", flush=True)
    subprocess.run(mutmut + ["run", "--max-children", str(jobs)], cwd=work, env=env, check=False)
    res = subprocess.run(mutmut + ["results", "--all", "true"], cwd=work, env=env, capture_output=True, text=True)
    statuses = [line.strip().rsplit(": ", 1) for line in res.stdout.splitlines() if ": " in line]
    killed = sum(status in KILLED for _, status in statuses)
    survivors = [f"{key}: {status}" for key, status in statuses if status not in KILLED]
    return killed, len(statuses), survivors


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("modules", nargs="*", metavar="module",
                        help=f"which modules (default: all of {', '.join(MODULES)})")
    parser.add_argument("--jobs", type=int, default=1, help="mutmut workers (default: 1)")
    parser.add_argument("--rev", default=None,
                        help="mutate a git revision (e.g. HEAD) instead of the working tree")
    parser.add_argument("--list", action="store_true", help="list the modules and their tests, then stop")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs: expected an integer >= 1, got {args.jobs}")
    unknown = sorted(set(args.modules) - set(MODULES))
    if unknown:
        parser.error(f"unknown module(s) {', '.join(unknown)}; choose from {', '.join(MODULES)}")
    if args.list:
        for name, (files, tests) in MODULES.items():
            print(f"{name:10s} {' '.join(files)}  <-  {' '.join(tests)}")
        return 0
    scores = []
    for name in args.modules or list(MODULES):
        killed, total, survivors = run(name, args.jobs, args.rev)
        scores.append((name, killed, total))
        for line in survivors:
            print(f"   survived  {line}")
    print("\nmodule      killed / total   score")
    low = False
    for name, killed, total in scores:
        share = killed / total if total else 0.0
        low |= share < 0.85
        print(f"{name:10s} {killed:6d} / {total:<6d}  {share:6.1%}")
    print("(target: at least 85 % killed in each module; `cd mutants/NAME && mutmut show MUTANT` shows one)")
    return 1 if low else 0


if __name__ == "__main__":
    sys.exit(main())
