"""Shared parts of the loader fuzz suite (tests/test_fuzz_*.py): mutations of valid files, and the outcome tally.

Every fuzz test takes a valid file, applies one to three mutations drawn by
Hypothesis (byte flips, truncation, dropped / duplicated / swapped lines,
numeric tokens replaced by nan, inf, 1e300, -1, huge ints ..., re-encoding
as UTF-16 and friends, inserted junk), writes it in place, calls the loader,
and puts the original back.  ``run_loader`` then requires one of two
outcomes:

* a value that meets the conventions of docs/conventions.md (the test's ``validate`` checks it
  with ``course_lib.checks``), or
* a ValueError / FileNotFoundError whose message names the mutated file.

Anything else (another exception type, or an error that does not say which
file) fails the test, and Hypothesis shrinks it to a small mutation.

The default profile ('course', derandomized) tries a fixed set of examples;
``HYPOTHESIS_PROFILE=explore`` draws fresh ones, ten times as many.  Each
module keeps a ``Tally`` per loader (tried / clean error / valid) and prints
it at the end of the module (run pytest with ``-s`` to see it).
"""

from __future__ import annotations

import os
import re
import warnings
from collections import Counter
from pathlib import Path

from hypothesis import HealthCheck, settings
from hypothesis import strategies as st

EXPLORE = os.environ.get("HYPOTHESIS_PROFILE") == "explore"

NUMBERS = [
    b"nan", b"NaN", b"inf", b"-inf", b"1e300", b"-1e300", b"-1", b"0", b"-0.0", b"1e30", b"5e29", b"9.3e12",
    b"99999999999999999999", b"9" * 400, b"2.5", b"1e-300", b"65536", b"400", b"-2", b"1_0", b"0x10", b"1e",
    b"", b"abc", "\u0661\u0662".encode(), b"9223372036854775807", b"-9223372036854775808", b"4294967296",
]
ENCODINGS = ["utf-16", "utf-16-le", "utf-32", "latin-1", "cp500"]
_NUMBER = re.compile(rb"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?|nan|NaN|inf")


def fuzz_settings(examples: int):
    """Hypothesis settings for a fuzz test: ``examples`` in the default profile, ten times that with explore."""
    return settings(
        max_examples=examples * (10 if EXPLORE else 1),
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large, HealthCheck.filter_too_much,
                               HealthCheck.function_scoped_fixture],
    )


def _lines(data: bytes) -> list[bytes]:
    return data.split(b"\n")


@st.composite
def one_mutation(draw, data: bytes) -> tuple[bytes, str]:
    """One mutation of ``data``: (new bytes, a short description)."""
    kind = draw(st.sampled_from(["flip", "truncate", "drop_line", "dup_line", "swap_lines", "number", "number",
                                 "number_line", "encoding", "junk", "empty", "junk_line"]))
    n = len(data)
    if kind == "flip" and n:
        out = bytearray(data)
        for _ in range(draw(st.integers(1, 8))):
            i = draw(st.integers(0, n - 1))
            out[i] ^= draw(st.integers(1, 255))
        return bytes(out), kind
    if kind == "truncate" and n:
        return data[: draw(st.integers(0, n - 1))], kind
    lines = _lines(data)
    if kind in ("drop_line", "dup_line", "swap_lines") and len(lines) > 1:
        i = draw(st.integers(0, len(lines) - 1))
        if kind == "drop_line":
            del lines[i]
        elif kind == "dup_line":
            lines.insert(i, lines[i])
        else:
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        return b"\n".join(lines), kind
    if kind in ("number", "number_line"):
        found = list(_NUMBER.finditer(data))
        if found:
            if kind == "number":
                m = found[draw(st.integers(0, len(found) - 1))]
                spans = [m.span()]
            else:  # every number of one line
                i = draw(st.integers(0, len(lines) - 1))
                start = sum(len(x) + 1 for x in lines[:i])
                spans = [m.span() for m in found if start <= m.start() < start + len(lines[i])]
            new = draw(st.sampled_from(NUMBERS))
            out = data
            for a, b in reversed(spans):
                out = out[:a] + new + out[b:]
            return out, f"{kind}={new[:20]!r}"
    if kind == "encoding":
        enc = draw(st.sampled_from(ENCODINGS))
        return data.decode("utf-8", errors="replace").encode(enc, errors="replace"), f"encoding={enc}"
    if kind == "junk":
        i = draw(st.integers(0, n))
        return data[:i] + draw(st.binary(min_size=1, max_size=24)) + data[i:], kind
    if kind == "junk_line":
        i = draw(st.integers(0, len(lines)))
        lines.insert(i, draw(st.sampled_from([b"x", b"1 2 3 4 5 6 7 8 9", b"#", b"\x00\x00", b"1", b";;;;",
                                              b"nan nan", b"[[[[", b'{"a": 1}'])))
        return b"\n".join(lines), kind
    return b"", "empty"


@st.composite
def mutated(draw, data: bytes) -> tuple[bytes, str]:
    """``data`` after one to three mutations, and their descriptions."""
    names = []
    for _ in range(draw(st.integers(1, 3))):
        data, what = draw(one_mutation(data))
        names.append(what)
    return data, "+".join(names)


class Tally:
    """Counts of one loader's fuzz outcomes: tried, clean error (by type), valid."""

    def __init__(self, loader: str):
        self.loader = loader
        self.counts = Counter()

    def line(self) -> str:
        c = self.counts
        return (f"fuzz {self.loader}: tried {c['tried']}, clean error {c['ValueError'] + c['FileNotFoundError']} "
                f"(ValueError {c['ValueError']}, FileNotFoundError {c['FileNotFoundError']}), valid {c['valid']}")


def run_loader(tally: Tally, path: Path, load, validate):
    """Call ``load()``; require a valid result (``validate(result)``) or a clean error naming ``path``."""
    tally.counts["tried"] += 1
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # the counted skips (NaN or zero-size rectangles) warn
            result = load()
    except (ValueError, FileNotFoundError) as exc:
        msg = str(exc)
        assert path.name in msg, f"{type(exc).__name__} does not name {path.name}: {msg[:300]}"
        tally.counts[type(exc).__name__ if isinstance(exc, FileNotFoundError) else "ValueError"] += 1
        return None
    validate(result)
    tally.counts["valid"] += 1
    return result


class Restore:
    """Context manager: write ``data`` to ``path``, and put the original bytes back afterwards."""

    def __init__(self, path: Path, data: bytes):
        self.path, self.data = Path(path), data
        self.original = self.path.read_bytes()

    def __enter__(self):
        self.path.write_bytes(self.data)
        return self.path

    def __exit__(self, *exc):
        self.path.write_bytes(self.original)
        return False


# --------------------------------------------------------------------------- what a valid result is


def valid_grasps(g):
    """(N, 5) grasps meeting the conventions: ``checks.check_grasps`` and theta in [-pi/2, pi/2)."""
    import numpy as np

    from course_lib import checks

    out = checks.check_grasps(g)
    assert out.shape == np.shape(g) and np.all((out[:, 4] >= -np.pi / 2) & (out[:, 4] < np.pi / 2)), out
    return out


def valid_sample(s, keys=("rgb", "depth", "K", "grasps", "objects", "meta")):
    """A sample dict meeting the conventions: ``checks.check_sample`` with ``keys`` required, and a counted depth_missing."""
    from course_lib import checks

    checks.check_sample(s, keys=keys)
    for k in ("grasps", "neg_grasps"):
        if k in s:
            valid_grasps(s[k])
    missing = s["meta"].get("depth_missing", 0)
    assert isinstance(missing, int) and 0 <= missing <= s["depth"].size, missing
    return s


def quiet_opencv():
    """Silence OpenCV's own log lines about the broken images the fuzz tests feed it (libpng still prints)."""
    import cv2

    try:
        cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)
    except AttributeError:  # pragma: no cover - an OpenCV build without the logging module
        pass


def tally_report(*tallies: Tally):
    """A module-scoped autouse fixture that quiets OpenCV and prints each tally when the module ends.

    Use as ``report = tally_report(TALLY_A, TALLY_B)`` at the top of a fuzz module.
    """
    import pytest

    @pytest.fixture(scope="module", autouse=True)
    def report():
        quiet_opencv()
        yield
        for t in tallies:
            print("\n" + t.line())

    return report


DEPTH_VALUES = [float("nan"), float("inf"), float("-inf"), -1.0, -1e-3, 0.0, 1e30, 5e29, 10.0001, 11.0, 0.7, 3.0]


def depth_value_mutation(data, path: Path) -> bytes:
    """The bytes of the float TIFF ``path`` with one to five pixels set to a drawn value of ``DEPTH_VALUES``."""
    from course_lib.datasets import _fileio

    depth = _fileio.read_float_tiff(path).copy()
    for _ in range(data.draw(st.integers(1, 5), label="n pixels")):
        r, c = data.draw(st.integers(0, depth.shape[0] - 1)), data.draw(st.integers(0, depth.shape[1] - 1))
        depth[r, c] = data.draw(st.sampled_from(DEPTH_VALUES), label="depth value")
    out = path.with_name("_tmp.tiff")
    _fileio.write_float_tiff(out, depth, overwrite=True)
    new = out.read_bytes()
    out.unlink()
    return new
