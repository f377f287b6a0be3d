"""Frame interpolation for the DVS emulator: :func:`upsample` low-rate video with optical flow.

One idea: between two frames of 25-30 Hz video an edge can jump many pixels, so
an emulator fed those frames alone would put the events of one edge at one
instant.  ``upsample`` inserts warped, blended frames so no pixel moves more than
about one pixel per step, before ``DVSEmulator.emulate``.
"""

from __future__ import annotations

import math
from numbers import Real

import numpy as np

from course_lib.dvs.emulator import FULL_SCALE_DN, lin_log

__all__ = ["upsample"]


def _inverse_lin_log(y: np.ndarray, lin_log_dn: float = 20.0) -> np.ndarray:
    """The intensity whose :func:`lin_log` is ``y`` (float64)."""
    y = np.asarray(y, dtype=np.float64)
    log_l = math.log(lin_log_dn)
    return np.where(y >= log_l, np.exp(np.minimum(y, 700.0)), lin_log_dn * (1.0 + y - log_l))


def upsample(frames, t_us, max_px_per_step: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Interpolate low-rate video so no pixel moves more than ~``max_px_per_step`` per frame.

    frames: (T, H, W) uint8 or float luminance (DN, 0..255 scale); t_us:
    (T,) strictly increasing integer microseconds.  For each pair of frames
    the dense optical flow both ways (OpenCV's Farneback, on 8-bit versions
    of the log frames) sets the number of sub-steps,
    ``n = ceil(max |flow| / max_px_per_step)`` (at most the interval in us).
    An intermediate frame at fraction s of the interval warps both frames to
    s with the flow (``cv2.remap``; the intermediate flows are Super SloMo's
    linear estimates, Jiang et al. 2018, eq. 4) and blends them with
    weights (1 - s, s); where the flow is below ``max_px_per_step`` it
    fades into log-linear blending, ``lin_log^-1((1 - s) lin_log(a) + s
    lin_log(b))``, which puts a pure brightness change exactly where
    :class:`DVSEmulator`'s interpolation would.  Returns ``(frames, t_us)``:
    float32 (T', H, W) and int64 (T',), with every input frame kept at its
    own time and the new ones at ``t0 + floor(j * dt / n)``.  Memory grows
    with T': feed long videos in chunks (overlapping by one frame).

    Flow needs texture: along a straight untextured edge the flow is
    ambiguous (the aperture problem) and Farneback reports about 0 there, so
    such content is blended rather than warped.

    >>> y, x = np.mgrid[0:48, 0:64].astype(float)   # a texture moving 4 px right in 1/30 s
    >>> f = np.stack([120 + 40 * np.sin((x - s) / 5) + 40 * np.sin(y / 4 + (x - s) / 9) for s in (0, 4)])
    >>> up, t = upsample(f, np.array([0, 33333]))
    >>> t.tolist(), up.dtype
    ([0, 8333, 16666, 24999, 33333], dtype('float32'))
    """
    import cv2

    frames = np.asarray(frames)
    if frames.ndim != 3:
        raise ValueError(f"frames: expected a (T, H, W) array of luminance, got shape {frames.shape}")
    if frames.dtype == bool or not (np.issubdtype(frames.dtype, np.integer) or np.issubdtype(frames.dtype, np.floating)):
        raise ValueError(f"frames: expected uint8 or float luminance, got dtype {frames.dtype}")
    if frames.size and not np.all(np.isfinite(frames)):
        raise ValueError("frames: contain NaN or infinite values")
    if frames.size and frames.min() < 0:
        raise ValueError("frames: luminance must be >= 0")
    t = np.asarray(t_us)
    if t.ndim != 1 or t.shape[0] != frames.shape[0] or (t.size and not np.issubdtype(t.dtype, np.integer)):
        raise ValueError(f"t_us: expected ({frames.shape[0]},) integer microseconds, got {t.dtype} {t.shape}")
    t = t.astype(np.int64)
    if np.any(np.diff(t) <= 0):
        raise ValueError("t_us: must be strictly increasing")
    if (isinstance(max_px_per_step, bool) or not isinstance(max_px_per_step, Real)
            or not math.isfinite(max_px_per_step) or max_px_per_step <= 0):
        raise ValueError(f"max_px_per_step: expected a finite number > 0, got {max_px_per_step!r}")
    max_px_per_step = float(max_px_per_step)
    if frames.shape[0] < 2:
        return frames.astype(np.float32), t.copy()

    h, w = frames.shape[1:]
    gx, gy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    out_f, out_t = [frames[0].astype(np.float32)], [t[:1]]
    for i in range(frames.shape[0] - 1):
        a = frames[i].astype(np.float32)
        b = frames[i + 1].astype(np.float32)
        dt = int(t[i + 1] - t[i])
        la, lb = lin_log(a), lin_log(b)
        lo, hi = lin_log(0.0), max(lin_log(FULL_SCALE_DN), float(la.max()), float(lb.max()))
        a8, b8 = (np.clip((v - lo) * (255.0 / (hi - lo)), 0, 255).round().astype(np.uint8) for v in (la, lb))
        f_ab = cv2.calcOpticalFlowFarneback(a8, b8, None, 0.5, 4, 15, 3, 5, 1.2, 0)
        f_ba = cv2.calcOpticalFlowFarneback(b8, a8, None, 0.5, 4, 15, 3, 5, 1.2, 0)
        mag = 0.5 * (np.hypot(f_ab[..., 0], f_ab[..., 1]) + np.hypot(f_ba[..., 0], f_ba[..., 1]))
        n = int(min(max(1, math.ceil(float(mag.max()) / max_px_per_step)), dt))
        weight = np.clip(mag / max_px_per_step, 0.0, 1.0).astype(np.float32)
        for j in range(1, n):
            s = j / n
            f_t0 = -(1 - s) * s * f_ab + s * s * f_ba  # flow from time s back to frame a
            f_t1 = (1 - s) * (1 - s) * f_ab - s * (1 - s) * f_ba  # and on to frame b
            wa = cv2.remap(a, gx + f_t0[..., 0], gy + f_t0[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            wb = cv2.remap(b, gx + f_t1[..., 0], gy + f_t1[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            warped = (1 - s) * wa + s * wb
            blended = _inverse_lin_log((1 - s) * la + s * lb).astype(np.float32)
            out_f.append(np.maximum(weight * warped + (1 - weight) * blended, 0.0).astype(np.float32))
        out_t.append(t[i] + (np.arange(1, n, dtype=np.int64) * dt) // n)
        out_f.append(b)
        out_t.append(t[i + 1:i + 2])
    return np.stack(out_f), np.concatenate(out_t)
