"""Synthetic data: ``render_scene`` time per scene and ``render_sequence`` frame rate.

The issue's budget: ``render_scene`` at 260 x 346 within 2x of the
generator before curved objects and oblique framings (commit a4f6c33),
measured side by side in one run.  Two peers, each timed interleaved with
ours seed by seed (so a busy machine slows both alike):

* in-process, always: the flat-prism scenes of today,
  ``render_scene(seed, framing='table', families=PRISM_FAMILIES)``, which
  draws and casts byte for byte the geometry the old generator drew
  (tests/test_synthetic.py holds that), beside the new default mix
  (framings, curved objects), and beside scenes of curved objects only;
* the old commit itself, when ``BENCH_SYNTHETIC_OLD`` names a checkout of
  it (``git worktree add /tmp/old a4f6c33``): a worker process in that
  tree and one in this tree render the same seeds with default arguments,
  taking turns.  Without the variable that row is left out.

The sequence row compares the luminance-only path that ``render_sequence``
takes for its high-rate frames with a full RGB-D render (colour, sensor
noise, depth, masks and labels) of the same frames, measured in the same run.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np

from benchmarks._harness import Row, best_time

PRISM_FAMILIES = ("box", "book", "pen", "plate", "tape", "bracket", "t_tool", "scissors", "can", "wrench")
_WORKER = """
import sys, time
sys.path.insert(0, '.')
from course_lib.datasets import synthetic as sy
sy.render_scene(0)
for line in sys.stdin:
    seed, repeat = (int(v) for v in line.split())
    best = float('inf')
    for _ in range(repeat):
        t0 = time.perf_counter(); sy.render_scene(seed); best = min(best, time.perf_counter() - t0)
    print(best, flush=True)
"""


def _interleaved_ms(fns: list, seeds, repeat: int) -> list[float]:
    """Mean over seeds of the best of ``repeat`` wall times (ms) of each fn(seed), the fns taking turns."""
    best = np.full((len(fns), len(seeds)), np.inf)
    for j, s in enumerate(seeds):
        for _ in range(repeat):
            for i, fn in enumerate(fns):
                t0 = time.perf_counter()
                fn(s)
                best[i, j] = min(best[i, j], time.perf_counter() - t0)
    return list(1000.0 * best.mean(axis=1))


def _old_commit_row(seeds, repeat: int) -> Row | None:
    """Today's (this tree's) default render_scene against the old checkout's, in two worker processes taking turns."""
    old = os.environ.get("BENCH_SYNTHETIC_OLD")
    if not old:
        return None
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    procs = [subprocess.Popen([sys.executable, "-c", _WORKER], cwd=d, env=env, stdin=subprocess.PIPE,
                              stdout=subprocess.PIPE, text=True) for d in (here, old)]
    ms = np.zeros((2, len(seeds)))
    try:
        for j, s in enumerate(seeds):
            for i, p in enumerate(procs):
                p.stdin.write(f"{s} {repeat}\n")
                p.stdin.flush()
                ms[i, j] = 1000.0 * float(p.stdout.readline())
    finally:
        for p in procs:
            p.stdin.close()
            p.wait()
    new_ms, old_ms = ms.mean(axis=1)
    return Row("synthetic render_scene 260x346 vs a4f6c33", new_ms, "ms", f"old commit ({os.path.basename(old)})",
               old_ms, higher_is_better=False, target=0.5,
               note=f"default arguments, mean over {len(seeds)} seeds of the best of {repeat}, "
                    "two worker processes taking turns; target: within 2x")


def run(quick: bool) -> list[Row]:
    from course_lib.datasets import synthetic as sy
    from course_lib.datasets.synthetic import arguments, scene

    seeds = range(6 if quick else 40)
    repeat = 2 if quick else 3
    sy.render_scene(0)  # warm-up: imports, the normal table
    rows = []
    for shadows in (False, True):
        def prism(s):
            return sy.render_scene(s, shadows=shadows, framing="table", families=PRISM_FAMILIES)

        def new(s):
            return sy.render_scene(s, shadows=shadows)

        def curved(s):
            return sy.render_scene(s, shadows=shadows, families=sy.CURVED)

        prism_ms, new_ms, curved_ms = _interleaved_ms([prism, new, curved], seeds, repeat)
        tag = " shadows" if shadows else ""
        note = f"mean over {len(seeds)} seeds of the best of {repeat}, interleaved; target: within 2x"
        rows.append(Row(f"synthetic render_scene 260x346{tag}", new_ms, "ms", "flat prisms, 'table' view",
                        prism_ms, higher_is_better=False, target=0.5, note="default mix; " + note))
        rows.append(Row(f"synthetic render_scene 260x346{tag} curved", curved_ms, "ms", "flat prisms, 'table' view",
                        prism_ms, higher_is_better=False, note="curved families only; " + note))
    old_row = _old_commit_row(seeds, repeat)
    if old_row is not None:
        rows.append(old_row)

    cornell_seeds = range(3 if quick else 10)
    cornell_ms, davis_ms = _interleaved_ms([lambda s: sy.render_scene(s, preset="cornell"),
                                            lambda s: sy.render_scene(s)], cornell_seeds, repeat)
    rows.append(Row("synthetic render_scene preset='cornell' 480x640", cornell_ms, "ms", "default 260x346",
                    davis_ms, higher_is_better=False, note="3.4x the pixels; interleaved"))

    duration = 0.02 if quick else 0.1
    seq_seeds = range(2 if quick else 5)
    n_frames = int(round(duration * 1000)) + 1
    seq_s = np.mean([best_time(lambda s=s: sy.render_sequence(s, duration_s=duration), repeat=repeat)
                     for s in seq_seeds])

    def full_frames(seed):  # the peer: a full render of every frame of the same motion
        shape, kw = arguments.scene_args("davis", None, "light", False, **arguments.SCENE_DEFAULTS)
        model = scene.make_scene(seed, shape, **kw)
        rng = np.random.default_rng(seed)
        v = np.array([0.03, 0.0, 0.0])
        for k in range(n_frames):
            scene.sample_at(model, model.C0 + v * k / 1000.0, rng)

    full_s = np.mean([best_time(lambda s=s: full_frames(s), repeat=repeat) for s in seq_seeds])
    rows.append(Row(f"synthetic render_sequence 1 kHz, {n_frames} frames", n_frames / seq_s, "fps",
                    "full RGB-D render per frame", n_frames / full_s, higher_is_better=True, target=1.0,
                    note="frames + RGB/depth/labels at 30 Hz, vs all frames rendered in full"))
    return rows
