"""The camera's sensors in the synthetic scenes: lens blur, vignetting, image noise and the depth camera.

The renderer gives noise-free linear radiance in digital numbers (0..255)
and exact depth; these functions make them sensor-like.  ``expose`` adds
shot noise (variance DN / ``ELECTRONS_PER_DN``) and read noise and rounds to
uint8; ``sense_depth`` is a structured-light depth camera (like the Kinect of
the Cornell set): noise growing with Z**2, disparity quantisation, and
missing readings (0.0) at depth edges, on shiny or dark objects and at random.
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["lens_blur", "vignette", "standard_normal", "expose", "sense_depth"]

# depth sensor (a structured-light camera like the Kinect the Cornell set used)
DEPTH_SIGMA_M = (0.0008, 0.0025)  # sigma = a + b * Z**2, metres: 1.2 mm at 0.4 m, 2.4 mm at 0.8 m
DEPTH_FB_PX_M = 43.5  # focal length (px) times baseline (m) of the disparity quantiser
DEPTH_DISPARITY_STEP_PX = 1 / 8
DEPTH_UNIT_M = 2.0**-12  # readings are whole multiples of this (a 16-bit format, ~0.24 mm); it also compresses well
DEPTH_EDGE_JUMP_M = 0.01  # a 3x3 neighbourhood spanning more than this is a depth edge
DEPTH_EDGE_DROP = 0.5  # fraction of edge pixels with no reading
DEPTH_RANDOM_DROP = 0.001
ELECTRONS_PER_DN = 20.0  # shot noise: variance = DN / ELECTRONS_PER_DN
LENS_BLUR_SIGMA_PX = 0.6  # the optics' blur; it also anti-aliases the one-ray-per-pixel render


def lens_blur(img: np.ndarray) -> np.ndarray:
    """A Gaussian blur of LENS_BLUR_SIGMA_PX (3 x 3 kernel) over an (H, W) or (H, W, 3) float32 image."""
    return cv2.GaussianBlur(img, (3, 3), LENS_BLUR_SIGMA_PX, borderType=cv2.BORDER_REPLICATE)


def vignette(shape: tuple[int, int], strength: float) -> np.ndarray:
    """(H, W) float32 gain falling off as 1 - strength * r**2 (r = 1 at the corners)."""
    h, w = shape
    yy = (np.arange(h, dtype=np.float32) - (h - 1) / 2) / ((h - 1) / 2 or 1)
    xx = (np.arange(w, dtype=np.float32) - (w - 1) / 2) / ((w - 1) / 2 or 1)
    return 1.0 - strength * (xx[None, :] ** 2 + yy[:, None] ** 2) / 2


_NORMAL_TABLE: np.ndarray | None = None


def standard_normal(rng: np.random.Generator, shape) -> np.ndarray:
    """float32 standard normal samples, fast: random 16-bit indices into a table of quantiles.

    The table holds the normal's quantiles at (k + 0.5) / 65536, so the
    samples are normal up to a 1/65536 step in probability (tails cut at
    4.3 sigma) -- plenty for sensor noise, and about three times faster than
    ``rng.standard_normal``.
    """
    global _NORMAL_TABLE
    if _NORMAL_TABLE is None:
        from scipy.special import ndtri

        _NORMAL_TABLE = ndtri((np.arange(65536) + 0.5) / 65536).astype(np.float32)
    n = int(np.prod(shape))
    idx = np.frombuffer(rng.bytes(2 * n), dtype="<u2")
    return np.take(_NORMAL_TABLE, idx).reshape(shape)


def expose(dn: np.ndarray, read_noise_dn: float, rng: np.random.Generator) -> np.ndarray:
    """8-bit image from a noise-free linear signal ``dn`` (digital numbers, 0..255).

    Adds shot noise (variance dn / ELECTRONS_PER_DN) and Gaussian read noise,
    then rounds and clips to uint8.
    """
    dn = dn.astype(np.float32, copy=False)
    var = np.maximum(dn, 0.0)
    var *= np.float32(1.0 / ELECTRONS_PER_DN)
    var += np.float32(read_noise_dn**2)
    noisy = standard_normal(rng, dn.shape)
    noisy *= np.sqrt(var, out=var)
    noisy += dn
    np.clip(noisy, 0, 255, out=noisy)
    return np.rint(noisy, out=noisy).astype(np.uint8)


def sense_depth(depth_true: np.ndarray, dropout: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A depth camera's reading of ``depth_true`` ((H, W) float32 metres).

    Gaussian noise with sigma = a + b Z**2 (``DEPTH_SIGMA_M``), quantised in
    disparity (steps of 1/8 px for f * baseline = ``DEPTH_FB_PX_M``, about 1 mm
    at 0.6 m) and reported in units of ``DEPTH_UNIT_M``; 0.0 (missing) where
    ``dropout`` (H, W) bool is set, at about half the pixels of each depth
    edge, and at a few random pixels.
    """
    z = depth_true.astype(np.float32)
    sigma = DEPTH_SIGMA_M[0] + DEPTH_SIGMA_M[1] * z * z
    noisy = z + sigma * standard_normal(rng, z.shape)
    disparity = DEPTH_FB_PX_M / np.maximum(noisy, 0.05)
    step = DEPTH_DISPARITY_STEP_PX
    out = DEPTH_FB_PX_M / (np.rint(disparity / step) * step)
    out = (np.rint(out / DEPTH_UNIT_M) * DEPTH_UNIT_M).astype(np.float32)
    kernel = np.ones((3, 3), np.uint8)
    jump = (cv2.dilate(z, kernel) - cv2.erode(z, kernel)) > DEPTH_EDGE_JUMP_M
    u = rng.random(z.shape, dtype=np.float32)
    missing = dropout | (jump & (u < DEPTH_EDGE_DROP)) | (u > 1.0 - DEPTH_RANDOM_DROP)
    out[missing] = 0.0
    return out
