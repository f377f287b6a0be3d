"""Metric scale: bring a scene to the pixels-per-metre a Lenz detector was trained at (GraspLab's own addition).

Lenz et al. (2015) search fixed window sizes in pixels, which suits Cornell,
whose camera stays at about the same distance from the table.  GraspLab's
synthetic scenes (and real folders) vary the camera distance from about
0.2 m ('close' framings) to over 1 m ('far'), so the same gripper opening
spans three to five times as many pixels in one scene as in another.  The
detector therefore records the scale it was trained at, in pixels per
metre at the scene's median depth (``fx / median(depth)``), and resamples a
scene whose scale lies outside a band around it before searching; the
predicted rectangles are mapped back to the scene's own pixels.  Training
scenes are resampled the same way, so the size grid and the patches are
learnt at one scale.  Neither paper does this: it is ours.

>>> import numpy as np
>>> s = {"rgb": np.zeros((100, 100, 3), np.uint8), "depth": np.full((100, 100), 0.25, np.float32),
...      "K": np.array([[300.0, 0, 50], [0, 300.0, 50], [0, 0, 1]])}
>>> round(px_per_m(s), 1), round(rescale_factor(s, 500.0, 1.5), 2)
(1200.0, 0.42)
"""

from __future__ import annotations

import numpy as np

from course_lib import checks

__all__ = ["px_per_m", "rescale_factor", "to_scale", "grasps_to_original"]


def px_per_m(sample: dict) -> float:
    """The scene's scale: ``fx / median(depth)`` over the valid depth readings (pixels per metre).

    sample: a dict with ``depth`` (H, W) metres (0 = missing) and ``K``.
    ValueError when the depth has no reading.
    """
    depth = checks.check_depth(sample["depth"], "sample['depth']")
    fx = checks.check_K(sample["K"], "sample['K']")[0]
    valid = depth[depth > 0]
    if valid.size == 0:
        raise ValueError("sample['depth']: no valid reading, so the scene's scale is unknown")
    return float(fx / np.median(valid))


def rescale_factor(sample: dict, reference_px_per_m: float | None, band: float = 1.5) -> float:
    """The factor to resample ``sample`` by: reference / scene scale, or 1.0 inside the band.

    reference_px_per_m: the detector's training scale (None: never resample).
    band: scenes within a factor ``band`` of the reference are left as they are
    (the training set covers that much itself).  Returns 1.0 or a factor
    outside [1 / band, band].
    """
    if reference_px_per_m is None:
        return 1.0
    ref = checks.check_float(reference_px_per_m, "reference_px_per_m", low=1e-9)
    band = checks.check_float(band, "band", low=1.0)
    f = ref / px_per_m(sample)
    return 1.0 if 1.0 / band <= f <= band else float(f)


def to_scale(sample: dict, factor: float) -> dict:
    """``sample`` resampled by ``factor`` (rgb, depth without blending missing readings, masks, grasps, K).

    Uses ``course_lib.datasets.crop_resize.crop_resize_sample`` on the whole
    image; factor 1.0 returns the sample unchanged.  The output size is
    ``round(H * factor) x round(W * factor)`` (at least 16 x 16).
    """
    factor = checks.check_float(factor, "factor", low=1e-3)
    if factor == 1.0:
        return sample
    from course_lib.datasets.crop_resize import crop_resize_sample

    H, W = np.asarray(sample["depth"]).shape[:2]
    out = (max(16, int(round(H * factor))), max(16, int(round(W * factor))))
    return crop_resize_sample(sample, (0, 0, W, H), out)


def grasps_to_original(pred: np.ndarray, original_shape, scaled_shape) -> np.ndarray:
    """Scored rectangles (N, 6) found on a resampled image, in the original image's pixels.

    The inverse of ``to_scale``'s pixel map (``crop_resize.pixel_map``, pixel
    centres at integer coordinates): x = (x' + 0.5) * sx - 0.5 with sx the
    width ratio, y likewise with the height ratio; w follows sx and h sy
    (the two differ only by the rounding of the output size; theta and the
    score are unchanged).
    """
    p = np.array(pred, dtype=np.float64, copy=True)
    if len(p) == 0:
        return p
    sx = original_shape[1] / scaled_shape[1]
    sy = original_shape[0] / scaled_shape[0]
    p[:, 0] = (p[:, 0] + 0.5) * sx - 0.5
    p[:, 1] = (p[:, 1] + 0.5) * sy - 0.5
    p[:, 2] *= sx
    p[:, 3] *= sy
    return p
