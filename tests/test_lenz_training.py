"""Tests for course_lib.lenz.training's stages that need no full training run (train_lenz itself: test_lenz_detector)."""

import numpy as np
import pytest

from course_lib.lenz.training import LenzRecipe, build_patch_sets, train_lenz

pytestmark = pytest.mark.usefixtures("one_torch_thread")

CHEAP = dict(size=12, small_sizes=(4, 4), large_sizes=(4, 4), pretrain_epochs=1, finetune_epochs=1, n_random=6,
             n_unlabelled=2, progress=False)


def _scene(shape, f):
    h, w = shape
    rgb = np.full((h, w, 3), 120, np.uint8)
    depth = np.full((h, w), 0.7, np.float32)
    depth[h // 2 - 8:h // 2 + 8, w // 2 - 10:w // 2 + 10] = 0.65
    mask = depth < 0.69
    K = np.array([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1.0]])
    g = np.array([[w / 2, h / 2, 30.0, 10.0, 0.0]])
    return {"rgb": rgb, "depth": depth, "K": K, "grasps": g, "neg_grasps": np.zeros((0, 5)),
            "objects": [{"id": 1, "class": "box", "mask": mask}], "meta": {"seed": f}}


def test_patch_sets_record_the_training_geometry():
    """Three scenes, two of 60 x 80 (f = 100 and 200) and one of 50 x 90 (f = 300): the most common size
    [60, 80], and K the mean of the three: fx = fy = (100 + 200 + 300) / 3 = 200,
    cx = (40 + 40 + 45) / 3 = 41.667, cy = (30 + 30 + 25) / 3 = 28.333."""
    scenes = [_scene((60, 80), 100.0), _scene((50, 90), 300.0), _scene((60, 80), 200.0)]
    ps = build_patch_sets(scenes, LenzRecipe(**{k: CHEAP[k] for k in ("size", "n_random", "n_unlabelled",
                                                                       "progress")}), [30.0], [10.0])
    assert ps.input_shape == [60, 80]
    np.testing.assert_allclose(ps.K, [[200, 0, 125 / 3], [0, 200, 85 / 3], [0, 0, 1]])
    # a tie goes to the size seen first
    ps = build_patch_sets(scenes[:2], LenzRecipe(**{k: CHEAP[k] for k in ("size", "n_random", "n_unlabelled",
                                                                           "progress")}), [30.0], [10.0])
    assert ps.input_shape == [60, 80]


def test_train_lenz_puts_the_geometry_in_info():
    det = train_lenz([_scene((60, 80), 100.0), _scene((60, 80), 120.0)], **CHEAP)
    assert det.info["input_shape"] == [60, 80]
    np.testing.assert_allclose(det.info["K"], [[110, 0, 40], [0, 110, 30], [0, 0, 1]])
    assert det.info["penalty"] == "lenz" and det.info["share_filters"] is False
