"""Notebooks are committed without outputs: nbstripout strips them, this script checks and sets it up.

nbstripout (PyPI) does the stripping; the options live here, once (NBSTRIPOUT_ARGS), and serve
the git filter, the check and the fix alike:

* ``--install`` (run by ``make setup``): installs nbstripout's git filter in .git/config, so that
  ``git add`` stores a notebook without outputs, execution counts and the volatile metadata
  JupyterLab writes on save (language_info details, cell collapse state, ...), whatever the
  working copy holds.  Cell ids are kept (``--keep-id``): the notebooks give them stable names.
  It also registers the venv's kernel as 'python3' named "Python 3", the kernelspec the
  committed notebooks carry, so a save in the lab writes the same kernelspec back.
* the check (``make unit``): ``nbstripout --verify`` on what git would commit, the staged copy
  of each notebook (a notebook git does not track yet: the file).  A notebook saved in the lab,
  outputs and all, therefore does not fail the local test; one staged with outputs does.
  With ``--worktree``, or when the environment variable CI is set, it verifies the files
  themselves: in CI's fresh clone they are the committed notebooks.
* ``--fix`` (``make clean-notebooks``): strips the working copies in place.

Usage: python tools/check_notebooks_clean.py [--install | --fix | --worktree] DIR_OR_NOTEBOOK ...
"""

from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import sys
import tempfile
from pathlib import Path

# Metadata a save in JupyterLab changes without the author meaning to (nbstripout strips outputs,
# execution counts, metadata.widgets, cell.metadata.collapsed/scrolled/execution/... by itself).
EXTRA_KEYS = " ".join([
    "metadata.language_info.codemirror_mode", "metadata.language_info.file_extension",
    "metadata.language_info.mimetype", "metadata.language_info.nbconvert_exporter",
    "metadata.language_info.pygments_lexer", "metadata.language_info.version",
    "metadata.vscode", "cell.metadata.jp-MarkdownHeadingCollapsed", "cell.metadata.trusted",
])
NBSTRIPOUT_ARGS = ["--keep-id", "--extra-keys", EXTRA_KEYS]
KERNEL_NAME, KERNEL_DISPLAY_NAME = "python3", "Python 3"  # as the committed notebooks' kernelspec


def nbstripout(*args: str, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "nbstripout", *NBSTRIPOUT_ARGS, *args], **kwargs)


def in_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() not in ("", "0", "false", "no")


def notebooks(paths: list[str]) -> list[Path]:
    files: list[Path] = []
    for p in map(Path, paths):
        files.extend(sorted(p.rglob("*.ipynb")) if p.is_dir() else [p])
    return [f for f in files if ".ipynb_checkpoints" not in f.parts]


def staged(path: Path) -> bytes | None:
    """The staged (index) content of ``path``, or None where git does not track it."""
    res = subprocess.run(["git", "show", f":./{path.as_posix()}"], cwd=Path.cwd(), capture_output=True)
    return res.stdout if res.returncode == 0 else None


def verify(files: list[Path], names: list[str]) -> list[str]:
    """The names of the notebooks that ``nbstripout --verify`` would change (one nbstripout run for all)."""
    res = nbstripout("--verify", *map(str, files), capture_output=True, text=True)
    changed = {line.removeprefix("Dry run: would have stripped ").strip() for line in res.stdout.splitlines()
               if line.startswith("Dry run:")}
    if res.returncode and not changed:
        raise SystemExit(f"nbstripout --verify failed: {res.stderr.strip() or res.stdout.strip()}")
    return [name for f, name in zip(files, names) if str(f) in changed]


def check(files: list[Path], worktree: bool) -> int:
    """Number of notebooks that nbstripout would change: the staged copies, or the files."""
    names = [str(f) for f in files]
    if worktree:
        bad, where = verify(files, names), "committed"
    else:
        with tempfile.TemporaryDirectory() as tmp:
            copies = []
            for i, f in enumerate(files):
                content = staged(f)
                if content is None:  # not tracked yet: what `git add` would start from is the file
                    copies.append(f)
                    continue
                copies.append(Path(tmp) / f"{i}.ipynb")
                copies[-1].write_bytes(content)
            bad, where = verify(copies, names), "staged"
    for name in bad:
        print(f"{name}: the {where} notebook carries outputs or volatile metadata; run `make clean-notebooks` "
              "and `git add` it again (`make setup` installs the git filter that strips it on commit)")
    print(f"{len(files)} notebooks checked ({where} copies, nbstripout --verify), {len(bad)} not clean")
    return len(bad)


def install_kernel() -> None:
    """Register this Python as the lab's 'python3' kernel, named as the committed notebooks name it."""
    subprocess.run([sys.executable, "-m", "ipykernel", "install", "--sys-prefix", "--name", KERNEL_NAME,
                    "--display-name", KERNEL_DISPLAY_NAME], check=True, capture_output=True)


def install_filter() -> None:
    """Install nbstripout's git filter, with NBSTRIPOUT_ARGS, in the git checkout around the working directory."""
    if subprocess.run(["git", "rev-parse", "--git-dir"], capture_output=True).returncode:
        print("not a git checkout: no nbstripout filter installed (clean notebooks with `make clean-notebooks`)")
        return
    subprocess.run([sys.executable, "-m", "nbstripout", "--install"], check=True)
    command = f"{shlex.quote(sys.executable)} -m nbstripout {' '.join(map(shlex.quote, NBSTRIPOUT_ARGS))}"
    for key, value in (("filter.nbstripout.clean", command), ("diff.ipynb.textconv", command + " -t")):
        subprocess.run(["git", "config", key, value], check=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("paths", nargs="*")
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--install", action="store_true",
                      help="install the git filter (in the checkout around the working directory) and the lab's kernelspec")
    mode.add_argument("--fix", action="store_true", help="strip the working copies in place")
    mode.add_argument("--worktree", action="store_true", help="verify the files, not the staged copies")
    args = parser.parse_args(argv)
    if args.install:
        install_kernel()
        install_filter()
        return 0
    files = notebooks(args.paths)
    if not files:
        print("no notebooks found", file=sys.stderr)
        return 1
    if args.fix:
        nbstripout(*map(str, files), check=True)
        print(f"stripped {len(files)} notebooks (outputs, execution counts, volatile metadata)")
        return 0
    return 1 if check(files, worktree=args.worktree or in_ci()) else 0


if __name__ == "__main__":
    sys.exit(main())
