"""Training-time augmentation of a sample: flips, rotations, colour jitter and camera effects.

Jiang et al. (2021) expand their training set eight-fold with flips and
rotations; here the flips and the angle are drawn at random (ours).  The
colour jitter and the camera effects, drawn in the spirit of the generator's
cameras (``datasets/synthetic/sensor.py``), are GraspLab's additions, so that
detectors trained on synthetic scenes also work on real images.

The module is a functional core with one drawing wrapper (``augment``):

* ``geometry_matrix``, ``transform_grasps``, ``transform_sample``: the
  deterministic geometric map, given flips and an angle;
* ``colour_jitter``: brightness, contrast, saturation and hue as one colour
  matrix, given the four factors;
* ``camera_rgb``, ``camera_depth``: a second camera's response, noise, blur
  and vignetting on the colour image; disparity noise, quantisation and holes
  on the depth image;
* ``augment(sample, rng)`` draws all of these from ``rng``; ``expand`` is the
  paper's offline expansion, for notebooks and inspection.

Geometry (pixel centres at integer coordinates, as OpenCV samples them; the
image centre is ((W - 1) / 2, (H - 1) / 2)):

* a horizontal flip maps x -> W - 1 - x and theta -> -theta; a vertical
  flip y -> H - 1 - y and theta -> -theta (both: a half turn, theta kept);
* a rotation by phi counter-clockwise *on screen* (y down) about the centre
  maps an offset (dx, dy) to (c dx + s dy, -s dx + c dy) (c = cos phi,
  s = sin phi; ``cv2.getRotationMatrix2D``'s matrix) and theta -> theta + phi;
  flips come first, then the rotation; w and h never change;
* the image keeps its H x W; what comes from outside the source is the
  fill: rgb 0 (black; ours: reflected borders would show copies of objects
  that carry no labels), depth 0.0 (missing), masks False;
* rgb is resampled bilinearly; depth, ``depth_true``, masks and
  ``instances`` with the nearest neighbour (no depth blends across an edge or
  with a missing 0.0; masks stay masks);
* a grasp (positive or negative) is dropped when its centre leaves the image
  (x outside [-0.5, W - 0.5) or y outside [-0.5, H - 0.5)), when its centre
  pixel comes from the fill, or when its centre pixel no longer shows the
  object(s) it showed before (the synthetic labels' own rule: a grasp's
  centre pixel shows its object; nearest-neighbour resampling moves a mask's
  edge by up to a pixel, so a centre on an edge pixel may fall off).  The
  per-grasp lists (``grasp_ids``, ``neg_grasp_ids``, ``neg_kinds``, at the
  top level or in ``meta``) are kept in step;
* K is left as it is: after a flip or rotation it is only approximate (the
  principal point is near the image centre, and a mirror image has no
  pinhole K with fx, fy > 0), so a 3-D use of an augmented sample is
  approximate.  The depth's projector shadows, on the left of nearer
  surfaces for the real sensor, move with the flip or rotation.
* ``events`` are not remapped: a sample with events is refused when a
  flip or rotation is on (ValueError).

>>> s = {"rgb": np.zeros((5, 5, 3), np.uint8), "depth": np.ones((5, 5), np.float32), "K": np.eye(3),
...      "grasps": np.array([[4.0, 2.0, 2.0, 1.0, 0.0]])}
>>> transform_sample(s, rotation_deg=90)["grasps"].round(4)  # right of the centre -> above it, theta 0 -> pi/2
array([[ 2.    ,  0.    ,  2.    ,  1.    , -1.5708]])
"""

from __future__ import annotations

import copy
import statistics

import cv2
import numpy as np

from course_lib import checks
from course_lib.datasets.synthetic import sensor
from course_lib.grasp import normalize_angle

__all__ = [
    "BRIGHTNESS", "CONTRAST", "SATURATION", "HUE_DEG", "READ_NOISE_DN", "BLUR_PROBABILITY", "VIGNETTE",
    "DEPTH_NOISE_DISPARITY_PX", "DEPTH_HOLE_FRACTION", "DEPTH_HOLE_SIZE_PX",
    "geometry_matrix", "transform_grasps", "transform_sample", "colour_jitter", "camera_rgb", "camera_depth",
    "augment", "expand",
]

# colour jitter ranges (ours): factors uniform in 1 +- range
BRIGHTNESS = 0.3  # all channels x U(0.7, 1.3)
CONTRAST = 0.3  # blend with the image's mean luminance, U(0.7, 1.3)
SATURATION = 0.3  # blend with each pixel's luminance, U(0.7, 1.3)
HUE_DEG = 10.0  # a turn of the colours about the grey axis, U(-10, 10) degrees
# the colour camera (the exposure and white balance are sensor.draw_colour_response's, the generator's own ranges)
READ_NOISE_DN = (0.0, 2.5)  # extra read noise, linear DN, uniform (ours: 0 up to the generator's dark scenes' 2.5)
BLUR_PROBABILITY = 0.5  # sensor.lens_blur once more, with this probability (ours)
VIGNETTE = (0.0, 0.3)  # extra vignetting strength, uniform (the generator's range)
# the depth camera (ours; the generator's constants are sensor.DEPTH_*)
DEPTH_NOISE_DISPARITY_PX = (0.0, 0.12)  # extra correlated disparity noise std, uniform (up to 2x the generator's)
DEPTH_HOLE_FRACTION = (0.0, 0.02)  # extra missing readings, in blobs, uniform fraction of the image
DEPTH_HOLE_SIZE_PX = 10  # the blobs' scale: a random field on a grid this coarse, resized

_PER_GRASP = {"grasps": ("grasp_ids",), "neg_grasps": ("neg_grasp_ids", "neg_kinds")}
_IMAGE_KEYS = {"rgb", "depth", "depth_true", "instances", "objects"}  # resampled; every other key is copied
_SRGB_TO_DN = (255.0 * sensor.srgb_decode(np.arange(256) / 255.0)).astype(np.float32)  # 8-bit code -> linear DN


def _switch(v, name: str) -> bool:
    """A bool argument (True or False; 1, None and numpy bools are refused), or ValueError naming it."""
    return checks.check_choice(v, name, (True, False))


# --------------------------------------------------------------------------
# geometry


def geometry_matrix(shape, flip_h: bool = False, flip_v: bool = False, rotation_deg: float = 0.0) -> np.ndarray:
    """(2, 3) float64 affine map of pixel coordinates: flips about the image centre, then a rotation.

    shape: (H, W).  rotation_deg: counter-clockwise on screen (y down), about
    ((W - 1) / 2, (H - 1) / 2).  ``[x', y'] = A @ [x, y, 1]``; this is the
    matrix ``cv2.warpAffine`` takes.

    >>> geometry_matrix((3, 5), flip_h=True)
    array([[-1.,  0.,  4.],
           [ 0.,  1.,  0.]])
    """
    h, w = checks.check_sensor_size(shape, "shape")
    flip_h, flip_v = _switch(flip_h, "flip_h"), _switch(flip_v, "flip_v")
    rotation_deg = checks.check_float(rotation_deg, "rotation_deg")
    F = np.eye(3)
    if flip_h:
        F[0] = (-1.0, 0.0, w - 1.0)
    if flip_v:
        F[1] = (0.0, -1.0, h - 1.0)
    R = np.eye(3)
    if rotation_deg:
        R[:2] = cv2.getRotationMatrix2D(((w - 1) / 2.0, (h - 1) / 2.0), float(rotation_deg), 1.0)
    return (R @ F)[:2]


def transform_grasps(g, shape, flip_h: bool = False, flip_v: bool = False, rotation_deg: float = 0.0) -> np.ndarray:
    """Grasps under ``geometry_matrix``: centres mapped, theta mirrored by one flip, plus the rotation.

    g: (N, 5) ``[x, y, w, h, theta]`` (a 6th score column is kept).  Returns
    (N, 5 or 6) float64, theta normalised to [-pi/2, pi/2); nothing is
    dropped here (``transform_sample`` drops).  Exact: the corners of the
    result are the mapped corners (``grasp.to_corners``).

    >>> transform_grasps([[1.0, 1.0, 4.0, 2.0, 0.5]], (3, 5), flip_h=True)
    array([[ 3. ,  1. ,  4. ,  2. , -0.5]])
    """
    g = np.asarray(g, dtype=np.float64)
    if g.ndim == 1:
        g = g[None]
    if g.ndim != 2 or g.shape[1] not in (5, 6):
        raise ValueError(f"g: expected (N, 5) grasps or (N, 6) scored grasps, got shape {g.shape}")
    checks.check_grasps(g[:, :5], "g")
    A = geometry_matrix(shape, flip_h, flip_v, rotation_deg)
    out = g.copy()
    out[:, :2] = g[:, :2] @ A[:, :2].T + A[:, 2]
    sign = -1.0 if bool(flip_h) != bool(flip_v) else 1.0  # a mirror reverses angles; two mirrors are a half turn
    out[:, 4] = normalize_angle(sign * g[:, 4] + np.deg2rad(rotation_deg))
    return out


def _warp(img: np.ndarray, A: np.ndarray, nearest: bool, flip_code) -> np.ndarray:
    """``img`` under A, same shape: cv2.flip when A is a flip (exact), else cv2.warpAffine with fill 0."""
    if flip_code is not None:
        return cv2.flip(img, flip_code) if flip_code != "none" else img.copy()
    h, w = img.shape[:2]
    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    return cv2.warpAffine(img, A, (w, h), flags=interp, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def _flip_code(flip_h: bool, flip_v: bool, rotation_deg: float):
    if rotation_deg:
        return None
    return {(False, False): "none", (True, False): 1, (False, True): 0, (True, True): -1}[(bool(flip_h), bool(flip_v))]


def _pack_masks(masks: list[np.ndarray], shape) -> np.ndarray:
    """(H, W, P) uint16 bit planes: bit j of plane p is mask 16 p + j (P >= 1, at most 4 planes a warp call)."""
    planes = np.zeros((shape[0], shape[1], max(1, -(-len(masks) // 16))), np.uint16)
    for i, m in enumerate(masks):
        planes[..., i // 16] |= np.asarray(m, bool).astype(np.uint16) << np.uint16(i % 16)
    return planes


def _unpack_masks(planes: np.ndarray, n: int) -> list[np.ndarray]:
    return [(planes[..., i // 16] >> np.uint16(i % 16)) & np.uint16(1) > 0 for i in range(n)]


def _warp_planes(planes: np.ndarray, A: np.ndarray, flip_code) -> np.ndarray:
    """The bit planes under A, nearest neighbour, up to four planes (64 masks) a cv2 call."""
    h, w, n = planes.shape
    chunks = [_warp(np.ascontiguousarray(planes[..., p:p + 4]), A, True, flip_code) for p in range(0, n, 4)]
    chunks = [c.reshape(h, w, -1) for c in chunks]
    return np.concatenate(chunks, axis=2)


def _pixel_of(xy: np.ndarray, shape) -> tuple[np.ndarray, np.ndarray]:
    """The nearest pixel (row, col) of (N, 2) points, clipped into the image."""
    h, w = shape
    col = np.clip(np.floor(xy[:, 0] + 0.5), 0, w - 1).astype(np.intp)
    row = np.clip(np.floor(xy[:, 1] + 0.5), 0, h - 1).astype(np.intp)
    return row, col


def _keep(before: np.ndarray, after: np.ndarray, A: np.ndarray, shape, planes, warped) -> np.ndarray:
    """Which grasps to keep: centre inside, its pixel not from the fill, and showing the same objects."""
    h, w = shape
    x, y = after[:, 0], after[:, 1]
    keep = (x >= -0.5) & (x < w - 0.5) & (y >= -0.5) & (y < h - 0.5)
    row, col = _pixel_of(after[:, :2], shape)
    Ainv = cv2.invertAffineTransform(A)
    src = np.stack([col, row], axis=1).astype(np.float64) @ Ainv[:, :2].T + Ainv[:, 2]  # where the pixel came from
    keep &= (src[:, 0] >= -0.5) & (src[:, 0] < w - 0.5) & (src[:, 1] >= -0.5) & (src[:, 1] < h - 0.5)
    if planes is not None:
        r0, c0 = _pixel_of(before[:, :2], shape)
        keep &= np.all(planes[r0, c0] == warped[row, col], axis=1)
    return keep


def _check_geometry_sample(sample, name: str = "sample") -> dict:
    sample = checks.check_sample(sample, name)
    if "instances" in sample:
        inst = sample["instances"]
        if not isinstance(inst, np.ndarray) or inst.ndim != 2 or inst.shape != sample["rgb"].shape[:2] \
                or inst.dtype.kind not in "iu":
            raise ValueError(f"{name}['instances']: expected an (H, W) integer label image of the rgb's shape")
    return sample


def transform_sample(sample: dict, flip_h: bool = False, flip_v: bool = False, rotation_deg: float = 0.0) -> dict:
    """A new sample under the geometric map of ``geometry_matrix`` (see the module docstring for the rules).

    sample: a sample dict (rgb, depth, K; grasps, neg_grasps, objects,
    depth_true, instances, per-grasp lists and meta where present).
    flip_h, flip_v: bools; rotation_deg: degrees, counter-clockwise on
    screen.  Returns a new dict (the input is not changed) whose
    ``meta['augment']`` records the map (as ``augment``'s, with 'jitter' and
    'camera' None).  ValueError naming the argument for a bad sample or
    argument, or a sample with events under a flip or rotation.
    """
    sample = _check_geometry_sample(sample)
    flip_h, flip_v = _switch(flip_h, "flip_h"), _switch(flip_v, "flip_v")
    rotation_deg = checks.check_float(rotation_deg, "rotation_deg")
    out, record = _transform(sample, flip_h, flip_v, rotation_deg)
    return _record(out, {**record, "jitter": None, "camera": None})


def _record(out: dict, record: dict) -> dict:
    meta = out.setdefault("meta", {})
    if "augment" in meta:
        record["previous"] = meta["augment"]
    meta["augment"] = record
    return out


def _copy(x):
    """A deep copy of plain data (dicts, lists, tuples, arrays, scalars), faster than ``copy.deepcopy``."""
    if isinstance(x, dict):
        return {k: _copy(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_copy(v) for v in x]
    if isinstance(x, np.ndarray):
        return x.copy()
    if isinstance(x, (str, int, float, bool, type(None), np.generic)):
        return x
    if isinstance(x, tuple):
        return tuple(_copy(v) for v in x)
    return copy.deepcopy(x)


def _take(values, idx: np.ndarray, n: int):
    """A per-grasp list or array cut to the kept rows ``idx``; left whole when its length is not ``n``."""
    if len(values) != n:
        return _copy(values)
    if isinstance(values, np.ndarray):
        return values[idx]
    return [_copy(values[i]) for i in idx]


def _transform(sample: dict, flip_h: bool, flip_v: bool, rotation_deg: float) -> tuple[dict, dict]:
    """The geometric map; returns (new sample, record of what it did)."""
    shape = sample["rgb"].shape[:2]
    A = geometry_matrix(shape, flip_h, flip_v, rotation_deg)
    code = _flip_code(flip_h, flip_v, rotation_deg)
    if "events" in sample and code != "none":
        raise ValueError("sample['events']: augment does not remap events; drop them or turn flip and rotate off")
    out = {k: _copy(v) for k, v in sample.items() if k not in _IMAGE_KEYS}
    out["rgb"] = _warp(sample["rgb"], A, False, code)
    for key in ("depth", "depth_true"):
        if key in sample:
            out[key] = _warp(np.asarray(sample[key], np.float32), A, True, code)
    if "instances" in sample:
        inst = sample["instances"]
        out["instances"] = _warp(inst.astype(np.int32) if inst.dtype.itemsize > 2 else inst, A, True, code
                                 ).astype(inst.dtype)
    planes = warped = None
    objects = sample.get("objects")
    if objects:
        planes = _pack_masks([o["mask"] for o in objects], shape)
        warped = _warp_planes(planes, A, code)
        out["objects"] = [{**_copy({k: v for k, v in o.items() if k != "mask"}), "mask": m}
                          for o, m in zip(objects, _unpack_masks(warped, len(objects)))]
    record = {"flip_h": flip_h, "flip_v": flip_v, "rotation_deg": rotation_deg, "matrix": A.tolist()}
    meta = out.get("meta", {})
    for key, names in _PER_GRASP.items():
        if key not in sample:
            continue
        g = checks.check_grasps(sample[key], f"sample[{key!r}]")
        mapped = transform_grasps(g, shape, flip_h, flip_v, rotation_deg) if len(g) else g.copy()
        keep = _keep(g, mapped, A, shape, planes, warped) if len(g) else np.zeros(0, bool)
        idx = np.flatnonzero(keep)
        out[key] = mapped[idx]
        record[f"{key}_kept"] = idx.tolist()
        record[f"{key}_dropped"] = int(len(g) - len(idx))
        for name in names:  # the per-grasp lists, at the top level (a render) or in meta (a loaded scene)
            for holder, target in ((sample, out), (sample.get("meta", {}), meta)):
                if name in holder:
                    target[name] = _take(holder[name], idx, len(g))
    return out, record


# --------------------------------------------------------------------------
# colour jitter


def _jitter_matrix(mean_luma: float, brightness: float, contrast: float, saturation: float, hue_deg: float):
    """(3, 4) colour matrix: brightness b, contrast c about the mean, saturation s, hue turn (in that order).

    x' = b c (H S) x + b (1 - c) m 1: S = s I + (1 - s) 1 LUMA^T keeps
    luminance, H turns about the grey axis a = (1, 1, 1) / sqrt(3)
    (Rodrigues: cos I + sin [a]x + (1 - cos) a a^T), and both keep grey
    grey, so the contrast's grey offset passes them unchanged.
    """
    S = saturation * np.eye(3) + (1.0 - saturation) * np.outer(np.ones(3), sensor.LUMA)
    t = np.deg2rad(hue_deg)
    a = np.ones(3) / np.sqrt(3.0)
    ax = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    H = np.cos(t) * np.eye(3) + np.sin(t) * ax + (1.0 - np.cos(t)) * np.outer(a, a)
    M = np.zeros((3, 4))
    M[:, :3] = brightness * contrast * (H @ S)
    M[:, 3] = brightness * (1.0 - contrast) * mean_luma
    return M


def colour_jitter(rgb: np.ndarray, brightness: float = 1.0, contrast: float = 1.0, saturation: float = 1.0,
                  hue_deg: float = 0.0) -> np.ndarray:
    """(H, W, 3) uint8: rgb with its brightness, contrast, saturation and hue changed, as one colour matrix.

    Factors: brightness multiplies every channel; contrast blends with the
    image's mean luminance (Rec. 709 weights, ``sensor.LUMA``; 0 = flat
    grey, 1 = unchanged); saturation blends each pixel with its own
    luminance (0 = grey); hue_deg turns the colours about the grey axis of
    the RGB cube (+120 takes red to green; ours: a rotation rather than HSV's
    piecewise hue, so the whole jitter is one 3 x 4 matrix, applied by
    ``cv2.transform`` with rounding and clipping to 0..255).  Applied to the
    8-bit sRGB codes, in that order.  All ones and 0 degrees: a copy.

    >>> red = np.zeros((1, 1, 3), np.uint8); red[..., 0] = 255
    >>> colour_jitter(red, hue_deg=120.0)[0, 0].tolist()
    [0, 255, 0]
    """
    rgb = checks.check_rgb(rgb)
    b = checks.check_float(brightness, "brightness", low=0.0)
    c = checks.check_float(contrast, "contrast", low=0.0)
    s = checks.check_float(saturation, "saturation", low=0.0)
    hue = checks.check_float(hue_deg, "hue_deg")
    if (b, c, s, hue) == (1.0, 1.0, 1.0, 0.0):
        return rgb.copy()
    mean = cv2.mean(rgb)[:3]
    M = _jitter_matrix(float(np.dot(sensor.LUMA, mean)), b, c, s, hue)
    return cv2.transform(np.ascontiguousarray(rgb), M)


# --------------------------------------------------------------------------
# camera effects


def camera_rgb(rgb: np.ndarray, rng, *, response: sensor.ColourResponse | None = None, read_noise_dn: float = 0.0,
               blur: bool = False, vignette: float = 0.0) -> np.ndarray:
    """(H, W, 3) uint8: rgb seen once more by a colour camera like the generator's (``sensor.develop``).

    The sRGB codes are decoded to linear DN (``sensor.srgb_decode``), darkened
    towards the corners by ``sensor.vignette(shape, vignette)``, blurred by
    ``sensor.lens_blur`` when ``blur``, then developed: exposure and white
    balance of ``response`` (None: 0 EV, neutral), shot noise
    (``sensor.ELECTRONS_PER_DN``) and read noise ``read_noise_dn`` from
    ``rng``, sRGB, 8 bits.  The image's own noise stays; this adds to it.

    >>> grey = np.full((50, 50, 3), 118, np.uint8)
    >>> out = camera_rgb(grey, np.random.default_rng(0), response=sensor.ColourResponse(1.0, (1.0, 1.0, 1.0)))
    >>> out.dtype, bool(158 < out.mean() < 165)  # +1 EV: linear 0.18 -> 0.36, code 162
    (dtype('uint8'), True)
    """
    rgb = checks.check_rgb(rgb)
    rng = checks.as_rng(rng, "rng")
    read_noise_dn = checks.check_float(read_noise_dn, "read_noise_dn", low=0.0)
    vignette = checks.check_float(vignette, "vignette", low=0.0, high=1.0)
    if response is None:
        response = sensor.ColourResponse(0.0, (1.0, 1.0, 1.0))
    if not isinstance(response, sensor.ColourResponse):
        raise ValueError(f"response: expected a sensor.ColourResponse or None, got {type(response).__name__}")
    dn = cv2.LUT(np.ascontiguousarray(rgb), _SRGB_TO_DN)  # float32 linear DN
    if vignette > 0:
        v = sensor.vignette(rgb.shape[:2], vignette)
        cv2.multiply(dn, cv2.merge([v, v, v]), dst=dn)  # (cv2: a few times numpy's broadcast over 3 channels)
    if checks.check_choice(blur, "blur", (True, False)):
        dn = sensor.lens_blur(dn)
    return sensor.develop(dn, response, read_noise_dn, rng)


def camera_depth(depth: np.ndarray, rng, *, noise_disparity_px: float = 0.0, hole_fraction: float = 0.0,
                 quantise: bool = True) -> np.ndarray:
    """(H, W) float32 metres: depth read once more by a structured-light camera like the generator's.

    At the pixels with a reading (> 0): disparity ``sensor.DEPTH_FB_PX_M /
    Z`` plus correlated noise (``sensor.smooth_gaussian``, correlation
    ``sensor.DEPTH_NOISE_CORR_PX``, std ``noise_disparity_px`` pixels), so
    the error grows with Z**2; with ``quantise``, disparity in steps of
    ``sensor.DEPTH_DISPARITY_STEP_PX`` and depth in ``sensor.DEPTH_UNIT_M``
    (the generator's depth is already on these steps: quantising it again
    without noise changes it by at most one unit); clipped to
    ``checks.MAX_DEPTH_M``.  Then holes: about ``hole_fraction`` of the
    image becomes 0.0 in blobs (a random field on a DEPTH_HOLE_SIZE_PX grid,
    resized and thresholded, as the generator's shiny-object dropout), and
    ``sensor.DEPTH_RANDOM_DROP`` of the pixels at random.  Missing readings
    stay missing.

    >>> z = np.full((40, 60), 0.6, np.float32); z[0, 0] = 0.0
    >>> d = camera_depth(z, np.random.default_rng(0), noise_disparity_px=0.06)
    >>> float(d[0, 0]), d.dtype, bool(np.all(np.abs(d[d > 0] - 0.6) < 0.01))
    (0.0, dtype('float32'), True)
    """
    z = checks.check_depth(depth)
    rng = checks.as_rng(rng, "rng")
    sigma = checks.check_float(noise_disparity_px, "noise_disparity_px", low=0.0)
    frac = checks.check_float(hole_fraction, "hole_fraction", low=0.0, high=0.95)
    quantise = checks.check_choice(quantise, "quantise", (True, False))
    h, w = z.shape
    valid = z > 0
    out = z.copy()
    if sigma > 0 or quantise:
        step = sensor.DEPTH_DISPARITY_STEP_PX
        steps = np.float32(sensor.DEPTH_FB_PX_M / step) / np.where(valid, z, np.float32(1.0))  # disparity, in steps
        if sigma > 0:
            steps += sensor.smooth_gaussian(rng, (h, w), sensor.DEPTH_NOISE_CORR_PX) * np.float32(sigma / step)
        if quantise:
            np.rint(steps, out=steps)
        np.maximum(steps, np.float32(0.5), out=steps)
        out = np.float32(sensor.DEPTH_FB_PX_M / step) / steps
        if quantise:
            out = np.rint(out / np.float32(sensor.DEPTH_UNIT_M)) * np.float32(sensor.DEPTH_UNIT_M)
        np.minimum(out, np.float32(checks.MAX_DEPTH_M), out=out)
        out[~valid] = 0.0
    missing = np.zeros((h, w), bool)
    if frac > 0:
        field = rng.standard_normal((max(h // DEPTH_HOLE_SIZE_PX, 2), max(w // DEPTH_HOLE_SIZE_PX, 2)))
        field = cv2.resize(field.astype(np.float32), (w, h), interpolation=cv2.INTER_CUBIC)
        field /= max(float(field.std()), 1e-6)
        missing |= field < np.float32(statistics.NormalDist().inv_cdf(frac))
    n_random = int(rng.binomial(h * w, sensor.DEPTH_RANDOM_DROP))
    missing.flat[rng.integers(0, h * w, n_random)] = True
    out[missing] = 0.0
    return out.astype(np.float32, copy=False)


# --------------------------------------------------------------------------
# the drawing wrapper


def augment(sample: dict, rng, *, flip: bool = True, rotate: bool = True, jitter: bool = True, camera: bool = True,
            max_rotation_deg: float = 180.0) -> dict:
    """A new, randomly augmented sample (the input is never changed).

    sample: a sample dict (DESIGN's; rgb, depth and K required).  rng: a
    ``numpy.random.Generator`` (or an int seed).  Each part draws from its
    own sub-stream (four seeds drawn from ``rng`` first, always), so turning
    one part off leaves the others' draws unchanged.

    * flip: a horizontal flip with probability 1/2, a vertical one with 1/2
      (both: a half turn);
    * rotate: an angle uniform in [-max_rotation_deg, max_rotation_deg]
      degrees, counter-clockwise on screen (``transform_sample``'s rules:
      fill 0, grasps leaving the image or their object dropped, K kept);
    * jitter: ``colour_jitter`` with brightness, contrast and saturation
      uniform in 1 +- BRIGHTNESS, CONTRAST, SATURATION and hue in +-HUE_DEG;
    * camera: ``camera_rgb`` with ``sensor.draw_colour_response`` (the
      generator's exposure and white-balance ranges), read noise uniform in
      READ_NOISE_DN, ``sensor.lens_blur`` with BLUR_PROBABILITY and
      vignetting uniform in VIGNETTE; and ``camera_depth`` with disparity
      noise uniform in DEPTH_NOISE_DISPARITY_PX and holes uniform in
      DEPTH_HOLE_FRACTION (``depth_true`` stays noise-free).

    Order: jitter (per pixel, so it may come first: the contrast's mean is
    the image's own and the fill stays 0), geometry, then the camera last,
    as in a real one (its noise is not resampled, and it sees the fill as a
    black region: read noise shows there, lifted by the sRGB curve).

    ``meta['augment']`` records every draw (plain JSON types): flip_h,
    flip_v, rotation_deg, matrix (2 x 3), grasps_kept / neg_grasps_kept
    (indices into the input's rows) and the dropped counts, 'jitter' and
    'camera' (None where off); a sample augmented twice keeps the earlier
    record under 'previous'.

    Raises ValueError naming the argument for a bad sample, rng, switch or
    max_rotation_deg (a number in [0, 180]).

    >>> from course_lib import datasets
    >>> s = datasets.load("tiny")[0]
    >>> a = augment(s, np.random.default_rng(0))
    >>> a["rgb"].shape, a["rgb"].dtype, sorted(a["meta"]["augment"])[:3]
    ((260, 346, 3), dtype('uint8'), ['camera', 'flip_h', 'flip_v'])
    """
    sample = _check_geometry_sample(sample)
    rng = checks.as_rng(rng, "rng")
    flip, rotate, jitter, camera = (_switch(v, n) for v, n in ((flip, "flip"), (rotate, "rotate"),
                                                                (jitter, "jitter"), (camera, "camera")))
    max_rot = checks.check_float(max_rotation_deg, "max_rotation_deg", low=0.0, high=180.0)
    if "events" in sample and (flip or rotate):
        raise ValueError("sample['events']: augment does not remap events; drop them or turn flip and rotate off")
    geo_rng, jit_rng, cam_rng, depth_rng = (np.random.default_rng(int(v)) for v in rng.integers(0, 2**63, size=4))

    jitter_record = None
    if jitter:  # per pixel, so before the geometry: the image's mean is its own, and the fill stays 0
        b, c, s = 1.0 + np.array([BRIGHTNESS, CONTRAST, SATURATION]) * jit_rng.uniform(-1.0, 1.0, 3)
        hue = float(HUE_DEG * jit_rng.uniform(-1.0, 1.0))
        sample = {**sample, "rgb": colour_jitter(sample["rgb"], float(b), float(c), float(s), hue)}
        jitter_record = {"brightness": float(b), "contrast": float(c), "saturation": float(s), "hue_deg": hue}

    u = geo_rng.random(3)  # always three draws, so the rotation does not depend on the flip switch
    flip_h, flip_v = (bool(u[0] < 0.5), bool(u[1] < 0.5)) if flip else (False, False)
    angle = float(max_rot * (2.0 * u[2] - 1.0)) if rotate else 0.0
    out, record = _transform(sample, flip_h, flip_v, angle)
    record["jitter"] = jitter_record

    record["camera"] = None
    if camera:
        response = sensor.draw_colour_response(cam_rng)
        read_noise = float(cam_rng.uniform(*READ_NOISE_DN))
        blur = bool(cam_rng.random() < BLUR_PROBABILITY)
        vig = float(cam_rng.uniform(*VIGNETTE))
        out["rgb"] = camera_rgb(out["rgb"], cam_rng, response=response, read_noise_dn=read_noise, blur=blur,
                                vignette=vig)
        sigma = float(depth_rng.uniform(*DEPTH_NOISE_DISPARITY_PX))
        holes = float(depth_rng.uniform(*DEPTH_HOLE_FRACTION))
        out["depth"] = camera_depth(out["depth"], depth_rng, noise_disparity_px=sigma, hole_fraction=holes)
        record["camera"] = {"exposure_ev": response.exposure_ev, "white_balance": list(response.white_balance),
                            "read_noise_dn": read_noise, "blur": blur, "vignette": vig,
                            "depth_noise_disparity_px": sigma, "depth_hole_fraction": holes}

    return _record(out, record)


def expand(samples, factor: int = 8, seed: int = 0, **options) -> list[dict]:
    """The paper's offline expansion: each sample, then ``factor - 1`` augmented versions of it.

    samples: a sequence of sample dicts (a list, or a dataset with len and
    indexing).  factor: copies per sample (1: copies of the originals).
    seed: version k of sample i uses ``numpy.random.default_rng([seed, i,
    k])``, so a sample's versions do not depend on the others.  options:
    passed to ``augment`` (flip, rotate, jitter, camera, max_rotation_deg).
    Jiang et al. (2021) expand eight-fold by flips and rotations; which
    eight versions is not reproduced here (ours: the original and random
    draws of ``augment``).  Returns a list of
    ``factor * len(samples)`` new dicts (the originals are deep copies).

    >>> from course_lib import datasets
    >>> len(expand([datasets.load("tiny")[0]], factor=3))
    3
    """
    factor = checks.check_int(factor, "factor", low=1)
    seed = checks.check_seed(seed)
    try:
        n = len(samples)
    except TypeError:
        raise ValueError(f"samples: expected a sequence of sample dicts, got {type(samples).__name__}") from None
    out = []
    for i in range(n):
        s = _check_geometry_sample(samples[i], f"samples[{i}]")
        out.append(_copy(s))
        out.extend(augment(s, np.random.default_rng([seed, i, k]), **options) for k in range(1, factor))
    return out
