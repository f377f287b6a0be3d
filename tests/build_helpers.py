"""Helpers of the synthetic-build tests (test_synthetic.py, test_event_datasets.py): a simulated kill, and
the check that two build folders hold the same files, byte for byte."""

from __future__ import annotations

from pathlib import Path


def kill_on_call(monkeypatch, module, name: str, n: int) -> None:
    """Make ``module.name`` raise KeyboardInterrupt (as a Ctrl-C would) on its ``n``-th call."""
    real, calls = getattr(module, name), []

    def dies(*args, **kwargs):
        calls.append(args)
        if len(calls) == n:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(module, name, dies)


def assert_same_files(a: Path, b: Path) -> None:
    """``a`` and ``b`` hold the same relative file paths with the same bytes."""
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    differ = [f for f in files if (a / f).read_bytes() != (b / f).read_bytes()]
    assert not differ, differ
