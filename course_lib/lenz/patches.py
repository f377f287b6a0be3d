"""Lenz-style grasp patches: the input channels and the rectangle-to-patch warp.

Lenz, Lee & Saxena (IJRR 2015) score a grasp rectangle by what lies
inside it.  Each rectangle is cut out of a stack of per-pixel channels,
turned so that the gripper's opening runs left to right, and resized to a
small fixed patch (24 x 24) that a stacked sparse autoencoder reads.

Channels (``channel_layout``):

* Lenz (``kind='lenz'``, 7): depth (metres); Y, U, V (BT.601 from RGB on a
  0..1 scale); Nx, Ny, Nz (unit surface normals, camera frame).
  Modalities: depth -> 0, YUV -> 1, normals -> 2.
* Wang et al. 2016 (``kind='wang'``, 9): R, G, B (0..1); X, Y, Z (the
  back-projected points, metres); Nx, Ny, Nz.
  Modalities: RGB -> 0, XYZ -> 1, normals -> 2.

Every channel comes with a validity mask: missing depth (0.0) invalidates
every depth-derived channel; a normal is invalid where
``course_lib.segmentation.surface_normals`` gives NaN.  Invalid entries of a
channel stack are 0.0, never NaN.

Patch geometry (``extract_patches``), for a rectangle ``[x, y, w, h, theta]``
in the ``course_lib.grasp`` convention (theta counter-clockwise on screen,
p0 -> p1 the opening edge, of length w):

* patch column axis (left to right) = the opening direction
  ``d = (cos theta, -sin theta)`` on screen, spanning w; the gripper plates
  are the left and right edges;
* patch row axis (top to bottom) = the jaw direction
  ``n = (sin theta, cos theta)``, spanning h;
* the longer side is scaled to ``size``, the aspect ratio is kept, and the
  rectangle is centred with zero padding; padding is masked (False).
  At theta = 0 the patch is the upright crop, p0 at its top-left corner.
  ``theta + pi`` gives the same patch turned by 180 degrees.

Resampling is bilinear (``cv2.remap``, which quantises sample positions to
1/32 pixel) on a Gaussian-pre-blurred copy of the channels when the
rectangle is shrunk (anti-aliasing; see ``extract_patches``).  Values are
interpolated by normalised convolution (the blurred and interpolated
``value * valid`` divided by the blurred and interpolated ``valid``), so a
hole never drags its neighbours' values toward 0; the interpolated validity
is the patch's mask, re-binarised at 0.75.  Per patch, depth entries more
than 4 standard deviations from the patch's mean depth are masked, in two
passes as in Lenz's released code (the second pass recomputes the mean and
deviation without the first pass's outliers, which had inflated them); masked
entries inside the rectangle are filled with their channel's mean valid
value (for figures and a neutral feature), while the mask keeps marking them
invalid for the whitening.  Lenz's normals are turned into the gripper frame.

(Over 500 lines: the channels and the warp share one table of channel
roles -- which are depth, which are normals, which are derived from the
depth -- and the warp's steps are small named helpers below it.)

>>> rgb = np.zeros((40, 50, 3), np.uint8); rgb[:, 25:] = 255     # dark left, white right
>>> depth = np.full((40, 50), 0.7, np.float32)
>>> K = np.array([[300.0, 0, 25], [0, 300.0, 20], [0, 0, 1]])
>>> ch, ok = lenz_channels(rgb, depth, K)
>>> ch.shape, ok.shape
((40, 50, 7), (40, 50, 7))
>>> P, M = extract_patches(ch, np.array([[25.0, 20.0, 24.0, 12.0, 0.0]]), size=24, valid=ok)
>>> P.shape, M.dtype
((1, 7, 24, 24), dtype('bool'))
>>> float(P[0, 1, 12, 2]), float(P[0, 1, 12, 21])    # Y: dark at the left plate, white at the right
(0.0, 1.0)
>>> bool(M[0, 1, :6].any()), bool(M[0, 1, 6:18].all())  # 24 x 12 rectangle: rows 6..17 hold it
(False, True)
"""

from __future__ import annotations

import numbers

import cv2
import numpy as np

from course_lib.checks import check_depth, check_float, check_int, check_K, check_rgb
from course_lib.grasp import as_grasps

__all__ = [
    "LENZ_CHANNELS",
    "WANG_CHANNELS",
    "channel_layout",
    "modality_names",
    "lenz_channels",
    "wang_channels",
    "sample_channels",
    "extract_patches",
    "PatchSource",
    "prepare_patch_source",
    "RGB_TO_YUV",
    "default_normal_channels",
    "default_depth_channel",
]

LENZ_CHANNELS = ("depth", "Y", "U", "V", "Nx", "Ny", "Nz")
WANG_CHANNELS = ("R", "G", "B", "X", "Y", "Z", "Nx", "Ny", "Nz")
_GROUPS = {"lenz": (0, 1, 1, 1, 2, 2, 2), "wang": (0, 0, 0, 1, 1, 1, 2, 2, 2)}
_MODALITIES = {"lenz": ("depth", "colour YUV", "normals"), "wang": ("RGB", "depth XYZ", "normals")}
_NAMES = {"lenz": LENZ_CHANNELS, "wang": WANG_CHANNELS}
# channels computed from the depth: masked together where the depth is missing or an outlier
_DEPTH_DERIVED = {"lenz": (0, 4, 5, 6), "wang": (3, 4, 5, 6, 7, 8)}
_NORMALS = {"lenz": (4, 5, 6), "wang": None}  # Wang keeps camera-frame normals
_DEPTH = {"lenz": 0, "wang": 5}

# BT.601 RGB -> YUV (analogue form, inputs on 0..1): Y = 0.299 R + 0.587 G + 0.114 B,
# U = 0.436 (B - Y) / (1 - 0.114), V = 0.615 (R - Y) / (1 - 0.299), so Y in [0, 1], U in [-0.436, 0.436],
# V in [-0.615, 0.615], and grey (R = G = B) has U = V = 0
_WY = np.array([0.299, 0.587, 0.114])
_RGB_TO_YUV = np.stack(
    [_WY, 0.436 / (1 - 0.114) * (np.array([0.0, 0.0, 1.0]) - _WY), 0.615 / (1 - 0.299) * (np.array([1.0, 0, 0]) - _WY)]
).astype(np.float32)
#: The (3, 3) BT.601 RGB -> YUV matrix the Lenz channels use (rows Y, U, V; RGB on 0..1).
RGB_TO_YUV = _RGB_TO_YUV

# a patch pixel is inside the rectangle, and valid, when at least this fraction of it is
MASK_THRESHOLD = 0.75


# --------------------------------------------------------------------------
# channel layouts
# --------------------------------------------------------------------------


def _check_kind(kind, name: str = "kind") -> str:
    if kind not in _NAMES:
        raise ValueError(f"{name}: expected 'lenz' or 'wang', got {kind!r}")
    return kind


def channel_layout(kind: str = "lenz") -> tuple[tuple[str, ...], np.ndarray]:
    """Each channel's name and modality group for a channel stack of ``kind``.

    kind: 'lenz' (7 channels) or 'wang' (9).  Returns ``(names, groups)``:
    a tuple of C channel names and a (C,) int64 array of modality groups
    (Lenz: depth 0, Y U V 1, normals 2; Wang: R G B 0, X Y Z 1, normals 2).
    ``modality_names(kind)[g]`` names group g.

    >>> names, groups = channel_layout('lenz')
    >>> names
    ('depth', 'Y', 'U', 'V', 'Nx', 'Ny', 'Nz')
    >>> groups.tolist()
    [0, 1, 1, 1, 2, 2, 2]
    """
    kind = _check_kind(kind)
    return _NAMES[kind], np.array(_GROUPS[kind], dtype=np.int64)


def modality_names(kind: str = "lenz") -> tuple[str, ...]:
    """Names of the modality groups of ``channel_layout(kind)``, indexed by group.

    >>> modality_names('wang')
    ('RGB', 'depth XYZ', 'normals')
    """
    return _MODALITIES[_check_kind(kind)]


def default_normal_channels(kind: str):
    """The channels ``extract_patches`` rotates into the gripper frame for ``kind``
    ('lenz': (4, 5, 6); 'wang': None, Wang et al. keep camera-frame normals)."""
    return _NORMALS[_check_kind(kind)]


def default_depth_channel(kind: str) -> int:
    """The channel ``extract_patches`` cleans of depth outliers ('lenz': 0, depth; 'wang': 5, Z)."""
    return _DEPTH[_check_kind(kind)]


# --------------------------------------------------------------------------
# channels
# --------------------------------------------------------------------------


def _check_images(rgb, depth, K, normals):
    """Validated (rgb as float32 0..1, depth float32 with 0 missing, normals (H,W,3) or None)."""
    rgb_arr = np.asarray(rgb)
    if rgb_arr.dtype == np.uint8:
        rgb01 = check_rgb(rgb_arr).astype(np.float32) / np.float32(255.0)
    elif np.issubdtype(rgb_arr.dtype, np.floating) and rgb_arr.ndim == 3 and rgb_arr.shape[2] == 3:
        rgb01 = rgb_arr.astype(np.float32)
        if not np.all(np.isfinite(rgb01)) or rgb01.min(initial=0.0) < 0 or rgb01.max(initial=0.0) > 1:
            raise ValueError("rgb: a float image must hold finite values in [0, 1] (or pass uint8 0..255)")
    else:
        raise ValueError(f"rgb: expected an (H, W, 3) uint8 (0..255) or float (0..1) image, "
                         f"got shape {rgb_arr.shape} dtype {rgb_arr.dtype}")
    z = check_depth(depth, shape=rgb_arr.shape[:2])
    check_K(K)
    if normals is not None:
        normals = np.asarray(normals, dtype=np.float32)
        if normals.shape != rgb_arr.shape[:2] + (3,):
            raise ValueError(f"normals: expected shape {rgb_arr.shape[:2] + (3,)}, got {normals.shape}")
    return rgb01, z, normals


def _normals_or_compute(normals, depth, K, z):
    if normals is None:
        from course_lib.segmentation.geometry import surface_normals

        normals = surface_normals(depth, K)
    ok = np.all(np.isfinite(normals), axis=-1) & (z > 0)
    return np.where(ok[..., None], normals, np.float32(0.0)).astype(np.float32), ok


def lenz_channels(rgb, depth, K, normals=None) -> tuple[np.ndarray, np.ndarray]:
    """Lenz's 7 input channels of an RGB-D image, with their validity.

    rgb: (H, W, 3) uint8 (or float on 0..1).  depth: (H, W) metres, 0.0
    missing (``course_lib.checks.check_depth``: NaN, inf, negative or
    beyond 10 m raise ValueError).  K: 3x3 intrinsics.  normals: (H, W, 3)
    unit normals, NaN unknown; None computes ``surface_normals(depth, K)``.

    Returns ``(channels, valid)``: (H, W, 7) float32 ``[depth, Y, U, V, Nx,
    Ny, Nz]`` (depth in metres; YUV by BT.601 on a 0..1 scale: Y in [0, 1],
    U in [-0.436, 0.436], V in [-0.615, 0.615]; normals in the camera frame,
    X right, Y down, Z forward) and (H, W, 7) bool.  Depth is invalid where
    missing; a normal where it is NaN or the depth is missing; YUV never.
    Invalid entries are 0.0.

    >>> rgb = np.full((4, 4, 3), 255, np.uint8)
    >>> depth = np.full((4, 4), 0.5, np.float32); depth[0, 0] = 0
    >>> K = np.array([[100.0, 0, 2], [0, 100.0, 2], [0, 0, 1]])
    >>> ch, ok = lenz_channels(rgb, depth, K, normals=np.zeros((4, 4, 3)) + [0, 0, -1])
    >>> [round(float(v), 4) for v in ch[1, 1]]
    [0.5, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0]
    >>> ok[0, 0].tolist()
    [False, True, True, True, False, False, False]
    """
    rgb01, z, normals = _check_images(rgb, depth, K, normals)
    n, n_ok = _normals_or_compute(normals, depth, K, z)
    yuv = rgb01 @ _RGB_TO_YUV.T
    channels = np.concatenate([z[..., None], yuv, n], axis=-1).astype(np.float32)
    d_ok = z > 0
    valid = np.concatenate(
        [d_ok[..., None], np.ones(z.shape + (3,), bool), np.repeat(n_ok[..., None], 3, axis=-1)], axis=-1
    )
    return np.ascontiguousarray(channels), valid


def wang_channels(rgb, depth, K, normals=None) -> tuple[np.ndarray, np.ndarray]:
    """Wang et al. (2016)'s 9 input channels: colour, the point cloud and its normals.

    Arguments as ``lenz_channels``.  Returns ``(channels, valid)``: (H, W, 9)
    float32 ``[R, G, B, X, Y, Z, Nx, Ny, Nz]`` (RGB on 0..1; X, Y, Z the
    ``backproject``-ed points in metres, camera frame; unit normals) and
    (H, W, 9) bool.  XYZ and the normals are invalid where the depth is
    missing (normals also where NaN); RGB never.  Invalid entries are 0.0.

    >>> rgb = np.zeros((4, 4, 3), np.uint8); rgb[..., 0] = 255
    >>> depth = np.full((4, 4), 0.5, np.float32)
    >>> K = np.array([[100.0, 0, 2], [0, 100.0, 2], [0, 0, 1]])
    >>> ch, ok = wang_channels(rgb, depth, K, normals=np.zeros((4, 4, 3)) + [0, 0, -1])
    >>> [round(float(v), 4) for v in ch[2, 3]]    # u = cx + 1: X = 1 * 0.5 / 100
    [1.0, 0.0, 0.0, 0.005, 0.0, 0.5, 0.0, 0.0, -1.0]
    """
    from course_lib.segmentation.geometry import backproject

    rgb01, z, normals = _check_images(rgb, depth, K, normals)
    n, n_ok = _normals_or_compute(normals, depth, K, z)
    d_ok = z > 0
    P = np.where(d_ok[..., None], np.nan_to_num(backproject(depth, K), nan=0.0), np.float32(0.0))
    channels = np.concatenate([rgb01, P, n], axis=-1).astype(np.float32)
    valid = np.concatenate(
        [np.ones(z.shape + (3,), bool), np.repeat(d_ok[..., None], 3, axis=-1), np.repeat(n_ok[..., None], 3, axis=-1)],
        axis=-1,
    )
    return np.ascontiguousarray(channels), valid


def sample_channels(sample: dict, kind: str = "lenz") -> tuple[np.ndarray, np.ndarray]:
    """The channel stack of a sample dict: ``lenz_channels`` or ``wang_channels`` of its rgb, depth and K.

    sample: a dict with ``rgb``, ``depth`` and ``K`` (ValueError naming the
    missing key).  kind: 'lenz' or 'wang'.  Returns ``(channels, valid)``.
    """
    fn = lenz_channels if _check_kind(kind) == "lenz" else wang_channels
    if not isinstance(sample, dict):
        raise ValueError(f"sample: expected a sample dict with rgb, depth and K, got {type(sample).__name__}")
    for key in ("rgb", "depth", "K"):
        if key not in sample:
            raise ValueError(f"sample: has no {key!r} (the channels need rgb, depth and K)")
    return fn(sample["rgb"], sample["depth"], sample["K"])


# --------------------------------------------------------------------------
# patches
# --------------------------------------------------------------------------


def _check_size(size) -> int:
    if isinstance(size, bool) or not isinstance(size, numbers.Integral) or size < 4:
        raise ValueError(f"size: expected an integer patch side of at least 4 pixels, got {size!r}")
    return int(size)


def _channel_indices(value, n_channels: int, name: str, count: int | None) -> tuple[int, ...] | None:
    if value is None:
        return None
    try:
        idx = tuple(int(i) for i in np.atleast_1d(value))
    except (TypeError, ValueError):
        raise ValueError(f"{name}: expected channel indices, got {value!r}") from None
    if count is not None and len(idx) != count:
        raise ValueError(f"{name}: expected {count} channel indices, got {value!r}")
    if any(i < 0 or i >= n_channels for i in idx) or len(set(idx)) != len(idx):
        raise ValueError(f"{name}: indices {idx} must be distinct and in [0, {n_channels})")
    return idx


def _resolve_kind(kind, n_channels: int):
    """'lenz', 'wang' or None (a generic stack: no normals turned, no depth cleaned by default)."""
    if kind == "auto":
        return {7: "lenz", 9: "wang"}.get(n_channels)
    if kind is None or kind == "generic":
        return None
    kind = _check_kind(kind, "kind")
    if len(_NAMES[kind]) != n_channels:
        raise ValueError(f"kind: {kind!r} stacks have {len(_NAMES[kind])} channels, channels has {n_channels}")
    return kind


def _antialias_level(scale: np.ndarray) -> np.ndarray:
    """Pyramid level of each rectangle: the nearest l with 2**(l/2) ~ scale (image px per patch px), 0 if <= 1."""
    with np.errstate(divide="ignore"):
        lev = np.rint(2.0 * np.log2(np.maximum(scale, 1.0)))
    return lev.astype(np.int64)


def _level_sigma(level: int) -> float:
    """Gaussian pre-blur (image pixels) for pyramid level ``level``: 0.5 sqrt(f^2 - 1) with f = 2**(level/2)."""
    return 0.5 * float(np.sqrt(2.0**level - 1.0))


def _coverage(extent_patch_px: np.ndarray, size: int) -> np.ndarray:
    """(N, size) fraction of each patch pixel [j, j+1] within the centred interval of the given lengths."""
    lo = (size - extent_patch_px)[:, None] / 2.0
    hi = (size + extent_patch_px)[:, None] / 2.0
    j = np.arange(size, dtype=np.float64)[None, :]
    return np.clip(np.minimum(j + 1, hi) - np.maximum(j, lo), 0.0, 1.0)


def _sample_maps(g: np.ndarray, scale: np.ndarray, size: int) -> tuple[np.ndarray, np.ndarray]:
    """(N, size, size) float32 image x and y of each patch pixel centre (pixel centres at integers)."""
    off = np.arange(size, dtype=np.float64) + 0.5 - size / 2.0  # patch px from the centre
    c, s = np.cos(g[:, 4]), np.sin(g[:, 4])
    a = scale[:, None] * off[None, :]  # image px from the centre: along the opening d = (c, -s) per column,
    b = a                              # along the jaw n = (s, c) per row
    X = g[:, 0, None, None] + (a * c[:, None])[:, None, :] + (b * s[:, None])[:, :, None]
    Y = g[:, 1, None, None] - (a * s[:, None])[:, None, :] + (b * c[:, None])[:, :, None]
    return X.astype(np.float32), Y.astype(np.float32)


def _remap_into(dst: np.ndarray, src: np.ndarray, X: np.ndarray, Y: np.ndarray) -> None:
    """Bilinear samples of src (H, W, K) at (N, S, S) positions into dst (N, S, S, K); 0 outside the image."""
    n, s, _ = X.shape
    # one row of S*S samples per patch: cv2.remap wants maps under 32767 on a side
    out = dst.reshape(n, s * s, src.shape[2])  # a view: dst is contiguous
    got = cv2.remap(src, X.reshape(n, s * s), Y.reshape(n, s * s), cv2.INTER_LINEAR,
                    dst=out, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    if got is not out:  # cv2 allocates anew when dst does not fit; never the case here, but be sure
        out[...] = got.reshape(out.shape)


class PatchSource:
    """A channel stack prepared once for many :func:`extract_patches` calls on the same image.

    Build it with :func:`prepare_patch_source`.  It holds the checked
    channels (``channels``, (H, W, C) float32) and validity (``valid``,
    (H, W, C) bool), the stack that the warp samples (value * valid and the
    distinct validity planes) and, filled lazily on first use, one
    Gaussian-blurred copy of that stack per anti-aliasing level.  Passing it
    to ``extract_patches`` in place of ``channels`` gives byte-identical
    results to passing the arrays, without redoing that per-image work on
    every call (a search scores an image in several calls).  The arrays are
    not copied: do not change them while the source is in use.
    """

    def __init__(self, channels, valid=None):
        self.channels = _check_channels(channels)
        self.valid = _validity(self.channels, valid)
        self._src, self.plane_of = _source_stack(self.channels, self.valid)
        self._levels: dict[int, np.ndarray] = {}

    @property
    def shape(self) -> tuple[int, int, int]:
        """(H, W, C) of the channel stack."""
        return self.channels.shape

    def pyramid(self, level: np.ndarray) -> dict:
        """{level: the stack pre-blurred for that level}, for each level in ``level`` (cached)."""
        for lev in np.unique(level):
            lev = int(lev)
            if lev not in self._levels:
                self._levels[lev] = _pyramid(self._src, np.array([lev]))[lev]
        return {int(lev): self._levels[int(lev)] for lev in np.unique(level)}

    def __repr__(self) -> str:
        return f"PatchSource(shape={self.shape}, levels cached={sorted(self._levels)})"


def prepare_patch_source(channels, valid=None) -> PatchSource:
    """The per-image part of :func:`extract_patches`, done once: a :class:`PatchSource`.

    channels: (H, W, C) channel stack; valid: (H, W, C) bool or None (every
    finite entry), as ``extract_patches`` takes them (ValueError likewise).

    >>> ch = np.random.default_rng(0).random((30, 40, 2)).astype(np.float32)
    >>> src = prepare_patch_source(ch)
    >>> g = [[20.0, 15.0, 16.0, 8.0, 0.3]]
    >>> a, b = extract_patches(src, g, size=8, kind='generic'), extract_patches(ch, g, size=8, kind='generic')
    >>> all(np.array_equal(x, y) for x, y in zip(a, b))
    True
    """
    return PatchSource(channels, valid)


def extract_patches(
    channels,
    grasps,
    size: int = 24,
    valid=None,
    *,
    kind="auto",
    normal_channels="auto",
    depth_channel="auto",
    outlier_sigma: float | None = 4.0,
    outlier_passes: int = 2,
    antialias: bool = True,
    batch: int = 64,
) -> tuple[np.ndarray, np.ndarray]:
    """Cut grasp rectangles out of a channel stack as upright, fixed-size patches.

    channels: (H, W, C) float channel stack (``lenz_channels``/``wang_channels``),
    or a :class:`PatchSource` of one (``prepare_patch_source``: the same
    results, with the per-image work done once for many calls; ``valid``
    must then be None).
    grasps: (N, 5) ``[x, y, w, h, theta]`` (pixels, radians; extra columns
    such as a score are ignored; w, h > 0).  size: the patch side (>= 4).
    valid: (H, W, C) bool validity; None: every finite entry is valid.
    kind: 'lenz', 'wang', 'generic' (None) or 'auto' ('lenz' for 7
    channels, 'wang' for 9, else generic); it sets the defaults below.
    normal_channels: 3 channel indices (Nx, Ny, Nz) of camera-frame normals
    to turn into the gripper frame; 'auto': (4, 5, 6) for Lenz, none for
    Wang and generic stacks; None: none.
    depth_channel: the channel (metres) cleaned of outliers; 'auto': 0 for
    Lenz, 5 (Z) for Wang, none for generic; None: no cleaning.
    outlier_sigma: the outlier threshold in standard deviations (None: no cleaning).
    outlier_passes: how many times the cleaning is applied (Lenz's code: 2;
    1 is GraspLab's single pass before issue 10; >= 1).
    antialias: pre-blur when shrinking (False: plain bilinear sampling).
    batch: rectangles processed at a time (speed and memory only; the
    results do not depend on it).

    Returns ``(patches, masks)``: (N, C, size, size) float32 and (N, C, size,
    size) bool (True = a valid input), channel-major.

    Geometry: see the module docstring.  The patch column axis is the
    opening direction (the plates are the left and right edges), the row
    axis the jaw direction; the longer side spans ``size`` pixels, so one
    patch pixel is ``f = max(w, h) / size`` image pixels.  ``theta + pi``
    gives the patch turned by 180 degrees (and, for Lenz, the in-plane
    normal components negated).

    Resampling: bilinear, by normalised convolution (value * valid and valid
    are interpolated, then divided).  When shrinking (f > 1) and
    ``antialias``, the stack is first blurred with a Gaussian of sigma
    ``0.5 sqrt(f_l^2 - 1)`` image pixels, where ``f_l = 2**(l/2)`` is the
    nearest pyramid step to f, within a factor 2**(1/4) (so sigma is about
    f/2 image pixels, half a patch pixel, for large f, and 0 when not
    shrinking); one blurred copy of the stack per level used.

    Masks: a patch pixel is *inside* when at least 75 % of its area lies in
    the rectangle; the rest is padding: mask False, value 0.  An inside
    entry is valid when its interpolated validity is >= 0.75 (the mask is
    resized with the values and re-binarised at 0.75).

    Depth cleaning (per patch, when a depth channel is set): the valid depth
    entries more than ``outlier_sigma`` standard deviations from the
    patch's mean valid depth are masked, in every depth-derived channel
    (Lenz: depth and normals; Wang: XYZ and normals; generic: the depth
    channel only).  This is repeated ``outlier_passes`` times, each pass
    with the mean and (population) standard deviation of the entries still
    valid: one far reading inflates the first pass's deviation enough to
    hide a nearer outlier, which the second pass then finds (Lenz's code
    makes two passes).

    Filling: inside entries that are masked (missing, outliers) get the
    mean of their channel's valid entries in the patch (0 if none), so a
    patch looks sensible in a figure and feeds the features a neutral
    value; the mask still marks them invalid, and the whitening zeroes them
    and uses the mask for Lenz's visible-fraction scaling.

    Normals (Lenz): ``(Nx, Ny)`` in the camera frame (X right, Y down, as on
    screen) become ``(N_u, N_v) = (Nx cos t - Ny sin t, Nx sin t + Ny cos t)``,
    the components along the patch columns (opening) and rows (jaw); Nz is
    kept.

    >>> ch = np.zeros((30, 30, 1), np.float32); ch[:, 15:] = 1.0     # a step at x = 14.5
    >>> P, M = extract_patches(ch, [[14.5, 14.5, 8, 8, 0.0]], size=8, kind='generic')
    >>> P[0, 0, 0].tolist()      # opening left to right: the step in the middle
    [0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]
    >>> P, M = extract_patches(ch, [[14.5, 14.5, 8, 8, np.pi / 2]], size=8, kind='generic')
    >>> P[0, 0, :, 0].tolist()   # opening upward: the step now runs top (x < 14.5) to bottom
    [0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0]
    """
    if isinstance(channels, PatchSource):
        if valid is not None:
            raise ValueError("valid: a PatchSource carries its own validity; pass valid to prepare_patch_source")
        source = channels
    else:
        source = None
        ch = _check_channels(channels)
    g = as_grasps(grasps, "grasps")[:, :5]
    if np.any(g[:, 2] <= 0) or np.any(g[:, 3] <= 0):
        raise ValueError("grasps: every rectangle needs w > 0 and h > 0")
    size = _check_size(size)
    check_int(batch, "batch", low=1)
    check_int(outlier_passes, "outlier_passes", low=1)
    if source is None:
        ok = _validity(ch, valid)
    else:
        ch = source.channels
    if outlier_sigma is not None:
        outlier_sigma = check_float(outlier_sigma, "outlier_sigma")
        if outlier_sigma <= 0:
            raise ValueError(f"outlier_sigma: expected a positive number or None, got {outlier_sigma!r}")
    normals, dch, derived = _channel_roles(kind, ch.shape[2], normal_channels, depth_channel, outlier_sigma)

    n, n_ch = g.shape[0], ch.shape[2]
    patches = np.zeros((n, n_ch, size, size), np.float32)
    masks = np.zeros((n, n_ch, size, size), bool)
    if n == 0:
        return patches, masks
    scale = np.maximum(g[:, 2], g[:, 3]) / size  # image px per patch px
    level = _antialias_level(scale) if antialias else np.zeros(n, np.int64)
    if source is None:
        src, plane_of = _source_stack(ch, ok)
        pyramid = _pyramid(src, level)
    else:
        plane_of, pyramid = source.plane_of, source.pyramid(level)
    # one pyramid level after the other (its copy stays in cache), in small batches (so does each
    # step's work: about 2x faster than 1024 at a time)
    order = np.argsort(level, kind="stable")
    for start in range(0, n, batch):
        sl = order[start:start + batch]
        vals, m = _patch_batch(pyramid, g[sl], scale[sl], level[sl], size, plane_of, normals, dch, derived,
                               outlier_sigma, int(outlier_passes))
        patches[sl] = vals
        masks[sl] = m
    return patches, masks


def _check_channels(channels) -> np.ndarray:
    """An (H, W, C) numeric channel stack as float32 (no copy when it is already)."""
    ch = np.asarray(channels)
    if ch.ndim != 3 or ch.shape[0] < 1 or ch.shape[1] < 1 or ch.shape[2] < 1:
        raise ValueError(f"channels: expected an (H, W, C) channel stack, got shape {ch.shape}")
    if not (np.issubdtype(ch.dtype, np.floating) or np.issubdtype(ch.dtype, np.integer)):
        raise ValueError(f"channels: expected a numeric array, got dtype {ch.dtype}")
    return ch.astype(np.float32, copy=False)


def _validity(ch: np.ndarray, valid) -> np.ndarray:
    """(H, W, C) bool: ``valid`` (every entry when None) and finite."""
    finite = np.isfinite(ch)
    if valid is None:
        return finite
    ok = np.asarray(valid)
    if ok.shape != ch.shape or ok.dtype != bool:
        raise ValueError(f"valid: expected an {ch.shape} bool array, got {ok.dtype} {ok.shape}")
    return ok & finite


def _channel_roles(kind, n_ch: int, normal_channels, depth_channel, outlier_sigma):
    """The normal channels to turn, the depth channel to clean and the channels derived from it
    (each None when not used), from ``extract_patches``'s arguments."""
    kind_r = _resolve_kind(kind, n_ch)
    if isinstance(normal_channels, str):
        if normal_channels != "auto":
            raise ValueError(f"normal_channels: expected 3 indices, None or 'auto', got {normal_channels!r}")
        normal_channels = _NORMALS[kind_r] if kind_r else None
    normals = _channel_indices(normal_channels, n_ch, "normal_channels", 3)
    if isinstance(depth_channel, str):
        if depth_channel != "auto":
            raise ValueError(f"depth_channel: expected an index, None or 'auto', got {depth_channel!r}")
        depth_channel = _DEPTH[kind_r] if kind_r else None
    dch = _channel_indices(depth_channel, n_ch, "depth_channel", 1)
    derived = None
    if dch is not None and outlier_sigma is not None:
        derived = _DEPTH_DERIVED[kind_r] if kind_r else dch
        if dch[0] not in derived:
            derived = dch
        derived = np.array(derived, dtype=np.intp)
    return normals, dch, derived


def _pyramid(src: np.ndarray, level: np.ndarray) -> dict:
    """{level: the source stack pre-blurred for that anti-aliasing level}, for each level used."""
    return {int(lev): src if lev == 0 else cv2.GaussianBlur(
        src, (0, 0), _level_sigma(int(lev)), borderType=cv2.BORDER_CONSTANT) for lev in np.unique(level)}


def _source_stack(ch: np.ndarray, ok: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(H, W, C + P) float32: value * valid per channel, then each of the P distinct validity planes once;
    and (C,) the plane of each channel (Lenz: 3 planes, colour, depth and normals)."""
    n_ch = ch.shape[2]
    planes: list[int] = []  # the channel whose validity is stored, per plane
    plane_of = np.empty(n_ch, np.intp)
    for c in range(n_ch):
        for k, p in enumerate(planes):
            if np.array_equal(ok[..., c], ok[..., p]):
                plane_of[c] = k
                break
        else:
            plane_of[c] = len(planes)
            planes.append(c)
    src = np.empty(ch.shape[:2] + (n_ch + len(planes),), np.float32)
    src[..., :n_ch] = np.where(ok, ch, np.float32(0.0))
    src[..., n_ch:] = ok[..., planes]
    return src, plane_of


def _patch_batch(pyramid, g, scale, level, size, plane_of, normals, dch, derived, outlier_sigma, passes):
    """(B, C, S, S) values and masks of a batch of rectangles sorted by pyramid level."""
    b, n_ch = g.shape[0], plane_of.size
    k = next(iter(pyramid.values())).shape[2]
    samp = np.empty((b, size, size, k), np.float32)
    cuts = np.flatnonzero(np.diff(level)) + 1  # level is sorted: one run per level
    for i0, i1 in zip(np.r_[0, cuts], np.r_[cuts, b]):
        X, Y = _sample_maps(g[i0:i1], scale[i0:i1], size)
        _remap_into(samp[i0:i1], pyramid[int(level[i0])], X, Y)
    samp = np.ascontiguousarray(samp.transpose(0, 3, 1, 2))  # (B, C + P, S, S); contiguous is faster below
    inside = (_coverage(g[:, 3] / scale, size)[:, :, None] * _coverage(g[:, 2] / scale, size)[:, None, :]
              >= MASK_THRESHOLD)[:, None]  # (B, 1, S, S): rows span h, columns span w
    weight = samp[:, n_ch:]  # (B, P, S, S): the interpolated validity planes
    plane_ok = inside & (weight >= MASK_THRESHOLD)
    # normalised convolution: value = sample(value * valid) / sample(valid); 0 where masked
    inv = np.reciprocal(np.maximum(weight, np.float32(MASK_THRESHOLD))) * plane_ok
    vals = np.empty((b, n_ch, size, size), np.float32)
    for c in range(n_ch):
        np.multiply(samp[:, c], inv[:, plane_of[c]], out=vals[:, c])
    m = plane_ok[:, plane_of]
    if normals is not None:
        _rotate_normals(vals, m, g[:, 4], normals)
    if derived is not None:
        for _ in range(passes):  # Lenz's code: two passes, each on what the last one left
            _mask_depth_outliers(vals, m, dch[0], derived, outlier_sigma)
    _fill_masked(vals, m, inside)
    return vals, m


def _fill_masked(vals: np.ndarray, m: np.ndarray, inside: np.ndarray) -> None:
    """In place: masked entries inside the rectangle -> their channel's valid mean in the patch; padding -> 0.

    vals must be 0 wherever m is False (``_patch_batch`` keeps that invariant at every step)."""
    b, c = vals.shape[:2]
    count = np.count_nonzero(m.reshape(b, c, -1), axis=2).astype(np.float32)
    total = vals.reshape(b, c, -1).sum(axis=2)
    mean = np.divide(total, count, out=np.zeros(count.shape, np.float32), where=count > 0)
    np.copyto(vals, mean[:, :, None, None], where=inside & ~m)


def _rotate_normals(vals: np.ndarray, m: np.ndarray, theta: np.ndarray, idx: tuple[int, int, int]) -> None:
    """In place: camera-frame (Nx, Ny) -> components along the patch columns and rows."""
    ix, iy, _ = idx  # Nz is kept
    c = np.cos(theta).astype(np.float32)[:, None, None]
    s = np.sin(theta).astype(np.float32)[:, None, None]
    n_u = vals[:, ix] * c - vals[:, iy] * s
    n_v = vals[:, ix] * s + vals[:, iy] * c
    vals[:, ix] = n_u
    vals[:, iy] = n_v
    if not np.array_equal(m[:, ix], m[:, iy]):  # a turned normal needs both components
        both = m[:, ix] & m[:, iy]
        m[:, ix] = both
        m[:, iy] = both
        vals[:, ix] *= both
        vals[:, iy] *= both


def _mask_depth_outliers(vals, m, depth: int, derived: np.ndarray, sigma: float) -> None:
    """In place: mask (in every derived channel) the depth entries > sigma std from the patch's valid mean."""
    b = vals.shape[0]
    z = vals[:, depth].reshape(b, -1)  # 0 where masked
    zm = m[:, depth].reshape(b, -1)
    count = np.count_nonzero(zm, axis=1).astype(np.float32)[:, None]
    mean = np.divide(z.sum(axis=1, keepdims=True), count, out=np.zeros(count.shape, np.float32), where=count > 0)
    dev = (z - mean) * zm
    var = np.divide((dev * dev).sum(axis=1, keepdims=True), count, out=np.zeros(count.shape, np.float32),
                    where=count > 0)
    outlier = np.abs(dev) > np.float32(sigma) * np.sqrt(var)  # False where masked (dev = 0)
    if outlier.any():
        keep = ~outlier.reshape(b, 1, *vals.shape[2:])
        m[:, derived] &= keep
        vals[:, derived] *= keep
