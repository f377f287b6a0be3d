"""Object segmentation: ``segmentation.segment_objects`` time per image, one core.

Synthetic scenes (``render_scene``, 1-5 objects) at 260 x 346 (DAVIS346) and
480 x 640 (``size='cornell'``).  Rows per size:

* the whole pipeline, the table plane fitted by our numpy RANSAC
  (``fit_plane_ransac``), beside the same pipeline with Open3D's
  ``segment_plane`` as the plane step (``fit_plane_ransac(...,
  backend='open3d')`` on the same subsample of points, then
  ``segment_objects(plane=...)``), measured in the same run; if Open3D
  cannot be imported, beside our own budget of 100 ms per image;
* the pipeline without the plane step (the plane given), beside our own
  budget of 50 ms per image (a stated budget, not a measured peer).

Each figure is the mean over the scenes of the best of ``repeat`` runs.

Two quality rows beside the issue's targets (issue 10):

* normals coverage: the share of object pixels more than 3 px from a depth
  edge (``segmentation.geometry.away_from_depth_edges`` on the noise-free
  depth) that get a finite ``surface_normals`` on the noisy depth, pooled
  over the scenes, for the default scenes and for the 'cornell' preset's
  far, oblique framing; beside the target 90 %;
* graspable scenes: of the scenes with a positive grasp label, the share
  with at least one graspable segment; beside the target 100 %.
"""

from __future__ import annotations

import numpy as np

from benchmarks._harness import Row, best_time

BUDGET_FULL_MS = 100.0  # our own budget for one image, plane fit included
BUDGET_NO_PLANE_MS = 50.0  # our own budget for one image, plane given


def _mean_best_ms(fn, samples, repeat: int) -> float:
    return 1000.0 * float(np.mean([best_time(lambda s=s: fn(s), repeat=repeat) for s in samples]))


def run(quick: bool) -> list[Row]:
    from course_lib.datasets import synthetic as sy
    from course_lib.optional import open3d_problem
    from course_lib.segmentation import fit_plane_ransac, segment_objects
    from course_lib.segmentation.heights import plane_sample

    n_scenes = 3 if quick else 10
    repeat = 2 if quick else 3
    o3d_missing = open3d_problem()
    rows = []
    for size in ("davis", "cornell"):
        samples = [sy.render_scene(seed, size=size) for seed in range(n_scenes)]
        h, w = samples[0]["depth"].shape
        n_obj = sum(len(s["objects"]) for s in samples) / len(samples)
        segment_objects(samples[0]["rgb"], samples[0]["depth"], samples[0]["K"])  # warm-up

        def ours(s):
            return segment_objects(s["rgb"], s["depth"], s["K"], seed=0)

        def with_open3d(s):
            plane, _ = fit_plane_ransac(plane_sample(s["depth"], s["K"]), seed=0, backend="open3d")
            return segment_objects(s["rgb"], s["depth"], s["K"], plane=plane)

        def plane_given(s):
            return segment_objects(s["rgb"], s["depth"], s["K"], plane=s["meta"]["table_plane"])

        full_ms = _mean_best_ms(ours, samples, repeat)
        note = f"mean over {n_scenes} scenes ({n_obj:.1f} objects each) of the best of {repeat}"
        if o3d_missing is None:
            peer_ms = _mean_best_ms(with_open3d, samples, repeat)
            rows.append(Row(f"segment_objects {h}x{w}, plane fitted", full_ms, "ms",
                            "same, Open3D segment_plane", peer_ms, higher_is_better=False, note=note))
        else:
            rows.append(Row(f"segment_objects {h}x{w}, plane fitted", full_ms, "ms",
                            f"budget {BUDGET_FULL_MS:g} ms (ours)", BUDGET_FULL_MS, higher_is_better=False,
                            target=1.0, note=f"{note}; Open3D not importable: {o3d_missing}"))
        given_ms = _mean_best_ms(plane_given, samples, repeat)
        rows.append(Row(f"segment_objects {h}x{w}, plane given", given_ms, "ms",
                        f"budget {BUDGET_NO_PLANE_MS:g} ms (ours)", BUDGET_NO_PLANE_MS, higher_is_better=False,
                        target=1.0, note=note))
        rows.append(_normals_row(f"{h}x{w}", samples))
    far = [sy.render_scene(seed, preset="cornell", framing="far") for seed in range(n_scenes)]
    rows.append(_normals_row("cornell far oblique", far))
    rows.append(_graspable_row([sy.render_scene(seed) for seed in range(20 if quick else 100)]))
    return rows


def normals_coverage(samples) -> float:
    """Pooled share (%) of the objects' interior pixels (more than 3 px from a depth edge) with a normal."""
    from course_lib.segmentation import surface_normals
    from course_lib.segmentation.geometry import away_from_depth_edges

    hit = total = 0
    for s in samples:
        ok = np.isfinite(surface_normals(s["depth"], s["K"])[..., 0])
        for o in s["objects"]:
            inner = away_from_depth_edges(o["mask"], s["depth_true"])
            hit, total = hit + int(ok[inner].sum()), total + int(inner.sum())
    return 100.0 * hit / max(total, 1)


def _normals_row(what: str, samples) -> Row:
    return Row(f"surface_normals coverage of object interiors, {what}", normals_coverage(samples), "%",
               "target 90 % (issue 10)", 90.0, higher_is_better=True, target=1.0,
               note=f"{len(samples)} scenes, noisy depth, pixels > 3 px from a depth edge")


def _graspable_row(samples) -> Row:
    from course_lib.segmentation import segment_objects

    with_pos = [s for s in samples if len(s["grasps"])]
    ok = sum(any(g.graspable for g in segment_objects(s["rgb"], s["depth"], s["K"])) for s in with_pos)
    return Row("scenes with a positive label that have a graspable segment", 100.0 * ok / max(len(with_pos), 1), "%",
               "target 100 %", 100.0, higher_is_better=True,
               note=f"{ok} of {len(with_pos)} default scenes (seeds 0..{len(samples) - 1})")
