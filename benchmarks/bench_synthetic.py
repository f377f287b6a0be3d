"""Synthetic data: ``render_scene`` time per scene and ``render_sequence`` frame rate.

The issue's budget is 20 ms per 260 x 346 scene on one core (``python -m
benchmarks`` pins numeric libraries to one thread).  The sequence row
compares the luminance-only path that ``render_sequence`` takes for its
high-rate frames with a full RGB-D render (colour, sensor noise, depth,
masks and labels) of the same frames, measured in the same run.
"""

from __future__ import annotations

import numpy as np

from benchmarks._harness import Row, best_time


def _mean_best_ms(fn, seeds, repeat: int) -> float:
    return 1000.0 * float(np.mean([best_time(lambda s=s: fn(s), repeat=repeat) for s in seeds]))


def run(quick: bool) -> list[Row]:
    from course_lib.datasets import synthetic as sy
    from course_lib.datasets.synthetic import arguments, scene

    seeds = range(6 if quick else 40)
    repeat = 2 if quick else 3
    sy.render_scene(0)  # warm-up: imports, the normal table
    rows = []
    for shadows in (False, True):
        ms = _mean_best_ms(lambda s: sy.render_scene(s, shadows=shadows), seeds, repeat)
        rows.append(Row(f"synthetic render_scene 260x346{' shadows' if shadows else ''}", ms, "ms",
                        "target 20 ms", 20.0, higher_is_better=False, target=1.0,
                        note=f"mean over {len(seeds)} seeds of the best of {repeat}"))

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
