"""Dataset file readers: vectorised parsing against the per-line Python loop it replaces.

* ``neurograsp.load_events`` on an events.txt of 1M events (both forms), peer:
  a plain ``for line in file: split()`` reader building the same array.
* ``cornell.depth_from_pcd`` on a Cornell-sized point cloud (253674 points,
  640 x 480, no inpainting), peer: the same per-line loop writing each
  point's Z pixel by pixel (the way GG-CNN's loader reads the file; GG-CNN
  writes the range sqrt(x^2 + y^2 + z^2) there, GraspLab reads camera Z).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from benchmarks._harness import Row, best_time
from course_lib.datasets import cornell, neurograsp
from course_lib.eventtypes import EVENT_DTYPE


def _loop_events(path: Path, seconds: bool) -> np.ndarray:
    rows = []
    with open(path) as fh:
        for line in fh:
            t, x, y, p = line.split()
            tu = int(round(float(t) * 1e6)) if seconds else int(t)
            rows.append((tu, int(x), int(y), 1 if int(p) > 0 else -1))
    return np.array(rows, dtype=EVENT_DTYPE)


def _loop_pcd(path: Path, shape) -> np.ndarray:
    img = np.zeros(shape, np.float32)
    with open(path) as fh:
        for line in fh:
            parts = line.split()
            if len(parts) != 5:
                continue
            try:
                x, y, z = float(parts[0]), float(parts[1]), float(parts[2])
            except ValueError:
                continue
            i = int(parts[4])
            img[i // shape[1], i % shape[1]] = max(z, 0.0) / 1000.0  # camera Z, as depth_from_pcd reads it
    return img


def _events(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    ev = np.empty(n, EVENT_DTYPE)
    ev["t"] = np.sort(rng.integers(0, 10_000_000, n))
    ev["x"] = rng.integers(0, 346, n)
    ev["y"] = rng.integers(0, 260, n)
    ev["p"] = rng.choice([-1, 1], n)
    return ev


def _pcd(path: Path, n: int, shape, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    idx = np.sort(rng.choice(shape[0] * shape[1], n, replace=False))
    xyz = rng.uniform(-700, 1900, (n, 3)).round(3)
    header = (
        "# .PCD v.7 - Point Cloud Data file format\nFIELDS x y z rgb index\nSIZE 4 4 4 4 4\nTYPE F F F F U\n"
        f"COUNT 1 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n"
    )
    body = ("%.3f %.3f %.3f 0 %d\n" * n) % tuple(np.column_stack([xyz, idx]).ravel().tolist())
    path.write_text(header + body)


def run(quick: bool) -> list[Row]:
    n_ev = 100_000 if quick else 1_000_000
    n_pts = 50_000 if quick else 253_674
    repeat = 2 if quick else 3
    rows = []
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        ev = _events(n_ev)
        for fmt in ("microseconds", "seconds"):
            path = neurograsp.save_events(d / f"{fmt}.txt", ev, format=fmt)
            assert np.array_equal(neurograsp.load_events(path), _loop_events(path, fmt == "seconds"))
            ours = best_time(lambda: neurograsp.load_events(path), repeat=repeat)
            peer = best_time(lambda: _loop_events(path, fmt == "seconds"), repeat=repeat)
            rows.append(Row(f"load_events {n_ev // 1000}k events ({fmt})", ours, "s", "per-line Python loop", peer,
                            higher_is_better=False, target=5.0))
        shape = (480, 640)
        pcd = d / "pcd0100.txt"
        _pcd(pcd, n_pts, shape)
        assert np.allclose(cornell.depth_from_pcd(pcd, shape, inpaint=False), _loop_pcd(pcd, shape), rtol=1e-6)
        ours = best_time(lambda: cornell.depth_from_pcd(pcd, shape, inpaint=False), repeat=repeat)
        peer = best_time(lambda: _loop_pcd(pcd, shape), repeat=repeat)
        rows.append(Row(f"depth_from_pcd {n_pts // 1000}k points", ours, "s", "per-line Python loop", peer,
                        higher_is_better=False, target=3.0, note="without inpainting"))
    return rows
