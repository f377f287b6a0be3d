"""Helpers the command-line tests share (tests/test_cli.py, tests/test_cli_rpn.py)."""

from __future__ import annotations


def table_row(out: str, where: str, model: str) -> list[float]:
    """The accuracies of evaluate's summary table row for (set, model); AssertionError when it is missing."""
    for line in out.splitlines():
        parts = line.split()
        if line.strip().startswith(where) and model in parts:
            return [float(v) for v in parts[parts.index(model) + 2:]]
    raise AssertionError(f"no row {where!r} / {model!r} in:\n{out}")
