"""Lenz grasp patches: course_lib.lenz.patches.extract_patches, patches per second on one core.

A 260 x 346 sample of data/tiny gives Lenz's 7 channels (depth, YUV, normals);
random rectangles (centres anywhere in the image, w 10-80 px, h 5-40 px, any
angle, so most are shrunk to 24 x 24 with anti-aliasing) are cut out as 24 x 24
x 7 patches with their masks, normals turned into the gripper frame and depth
outliers removed (two 4-sigma passes, as in Lenz's code).  Rows:

* patches/s beside the 20k patches/s the Lenz issue asks for;
* patches/s beside a naive peer measured in the same run: one cv2.warpAffine
  per rectangle, of the values and of the validity, on the full image held
  channel-first (a non-contiguous (H, W, 7) view, so cv2 copies the whole image
  on every call), then the same re-binarising; no anti-aliasing, no cleaning;
* the cost of Lenz's second outlier pass: patches/s with two passes beside one
  (GraspLab's single pass before issue 10), same rectangles, same run;
* a search's pattern, 8 calls of 128 rectangles on one image: with the image
  prepared once (``prepare_patch_source``) beside the plain arrays on every call.

The channels are computed once per image and not timed (the note gives their time).
"""

from __future__ import annotations

import numpy as np

from benchmarks._harness import Row, best_time, one_core


def _random_grasps(rng: np.random.Generator, n: int, shape: tuple[int, int]) -> np.ndarray:
    h, w = shape
    return np.column_stack(
        [
            rng.uniform(0, w, n),
            rng.uniform(0, h, n),
            rng.uniform(10, 80, n),
            rng.uniform(5, 40, n),
            rng.uniform(-np.pi / 2, np.pi / 2, n),
        ]
    )


def _naive_patches(ch_first: np.ndarray, ok_first: np.ndarray, grasps: np.ndarray, size: int):
    """The slow way: per rectangle, cv2.warpAffine of the full channel-first image (copied on each call)."""
    import cv2

    img = ch_first.transpose(1, 2, 0)   # (H, W, C) view with non-unit channel stride
    val = ok_first.transpose(1, 2, 0)
    n, c = grasps.shape[0], ch_first.shape[0]
    patches = np.zeros((n, c, size, size), np.float32)
    masks = np.zeros((n, c, size, size), bool)
    o = size / 2 - 0.5
    for i, (x, y, w, h, t) in enumerate(grasps):
        f = max(w, h) / size
        co, si = np.cos(t), np.sin(t)
        A = np.array([[f * co, f * si, x - f * co * o - f * si * o], [-f * si, f * co, y + f * si * o - f * co * o]])
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        p = cv2.warpAffine(img, A, (size, size), flags=flags)
        m = cv2.warpAffine(val.astype(np.float32), A, (size, size), flags=flags)
        patches[i] = p.transpose(2, 0, 1)
        masks[i] = m.transpose(2, 0, 1) >= 0.75
    return patches, masks


def run(quick: bool = False, seed: int = 0) -> list[Row]:
    """Time ours on 10,000 rectangles (quick: 2,000) and the naive peer on 2,000 (quick: 500), one core."""
    import time

    from course_lib.datasets import load
    from course_lib.lenz.patches import extract_patches, lenz_channels, prepare_patch_source

    one_core()
    sample = load("tiny")[0]
    t0 = time.perf_counter()
    ch, ok = lenz_channels(sample["rgb"], sample["depth"], sample["K"])
    t_channels = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    n, n_peer = (2000, 500) if quick else (10_000, 2000)
    g = _random_grasps(rng, n, ch.shape[:2])
    P, M = extract_patches(ch, g, 24, valid=ok)
    t_ours = best_time(lambda: extract_patches(ch, g, 24, valid=ok), repeat=3 if quick else 5)
    ours = n / t_ours
    t_one = best_time(lambda: extract_patches(ch, g, 24, valid=ok, outlier_passes=1), repeat=3 if quick else 5)

    rounds = [g[i * 128:(i + 1) * 128] for i in range(8)]

    def plain_rounds():
        for r in rounds:
            extract_patches(ch, r, 24, valid=ok)

    def prepared_rounds():
        src = prepare_patch_source(ch, ok)
        for r in rounds:
            extract_patches(src, r, 24)

    t_plain, t_prep = (best_time(f, repeat=3 if quick else 5) for f in (plain_rounds, prepared_rounds))

    ch_first = np.ascontiguousarray(ch.transpose(2, 0, 1))
    ok_first = np.ascontiguousarray(ok.transpose(2, 0, 1))
    t_peer = best_time(lambda: _naive_patches(ch_first, ok_first, g[:n_peer], 24), repeat=2 if quick else 3)
    peer = n_peer / t_peer

    shape = f"{ch.shape[0]}x{ch.shape[1]}"
    note = (f"{n} rectangles on a {shape} tiny sample, 24x24x7, {100 * M.mean():.0f}% of entries valid; "
            f"lenz_channels {1e3 * t_channels:.0f} ms per image (not timed)")
    return [
        Row("lenz patches/s 24x24x7, 1 core", ours, "/s", "target 20k patches/s", 20_000.0, True, 1.0, note),
        Row("lenz patches/s vs naive warpAffine", ours, "/s", "per-patch warpAffine, full img", peer, True, 1.0,
            f"peer on {n_peer} rectangles, no anti-aliasing or cleaning"),
        Row("lenz patches/s, 2 outlier passes (Lenz)", ours, "/s", "1 pass (GraspLab before issue 10)", n / t_one,
            True, None, "the second 4-sigma pass recomputes mean and std without the first pass's outliers"),
        Row("lenz patches: 8 calls x 128, prepared source", 1e3 * t_prep, "ms", "plain arrays on every call",
            1e3 * t_plain, False, None, "per image; prepare_patch_source does the stack and blur levels once"),
    ]
