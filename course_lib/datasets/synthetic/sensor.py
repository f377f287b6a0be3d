"""The cameras of the synthetic scenes: optics, a colour camera that writes sRGB, and a structured-light depth camera.

The renderer gives noise-free *linear* radiance in digital numbers (0..255)
and exact depth; these functions make them camera-like.

Colour (``develop``).  The scene's exposure offset (``exposure_ev`` stops)
scales the light reaching the sensor; shot noise (variance DN /
``ELECTRONS_PER_DN``) and read noise are added in the linear raw signal;
white-balance gains (the camera's estimate of the illuminant is a little off,
per channel) multiply the raw signal; then it is clipped, encoded with the
sRGB transfer curve of IEC 61966-2-1 and quantised to 8 bits, as a camera's
JPEG is.  ``camera_response(seed)`` draws the exposure and white balance of a
scene; ``camera_meta(seed)`` is what goes into the sample's meta.  The event
camera does *not* see any of this: it gets the linear luminance
(``scene.luminance_dn``).

Depth (``sense_depth``).  A structured-light camera like the Kinect v1 (and
PrimeSense Carmine) that recorded the Cornell set.  Its infrared projector sits
``DEPTH_BASELINE_M`` to the right (+x, image right) of the infrared camera;
depth comes from the disparity d = f b / Z of the projected pattern.

* Disparity is measured in steps of ``DEPTH_DISPARITY_STEP_PX`` (1/8 px), so
  the depth step is Z**2 * step / (f b): it grows with Z**2 (Khoshelham &
  Elberink 2012, eq. 8-10; about 1.8 mm at 0.8 m, 7 cm at 5 m).
* The disparity noise (``DEPTH_NOISE_DISPARITY_PX``) is spatially correlated:
  the Kinect matches the pattern over a window of several pixels, so
  neighbours share their error.  Here: white noise blurred by a Gaussian of
  ``DEPTH_NOISE_CORR_PX``, scaled to the wanted std.  Its depth error also
  grows with Z**2 (K&E 2012: random error ~ Z**2, about 4 cm at 5 m).
* The projector's shadow: a surface the projector cannot see (it is hidden
  behind a nearer one, seen from the projector) gets no pattern and so no
  reading.  With the projector to the right, holes fall on the *left* side
  of each nearer surface, a band f b (1/Z_near - 1/Z_far) pixels wide
  (``projector_shadow``).
* Weak returns: the pattern's brightness on a surface is about its
  near-infrared reflectance x cos(incidence); below ``DEPTH_MIN_SIGNAL``
  (with a smooth random spread) the pattern is not found, so steep surfaces
  lose readings, dark ones at gentler angles.  The IR reflectance is
  ``DEPTH_IR_FLOOR + (1 - DEPTH_IR_FLOOR) * albedo``: many visibly black
  materials are grey in the near infrared.  Shiny and dark objects also lose
  blobs of readings (``dropout``, from the scene).

Which numbers are the literature's and which are ours: f = 580 px at 640 x 480
and b = 7.5 cm are the Kinect v1's (K&E 2012, also Smisek et al. 2011); 1/8 px
disparity steps are K&E's; the disparity noise, 0.06 px, is chosen so that
noise plus quantisation give K&E's 4 cm random error at 5 m.  The
correlation length (1.5 px), the IR reflectance floor, the weak-return
threshold, its spread and the random dropout are GraspLab's own choices (the papers give
no numbers for them), as are the exposure (-0.5 .. +0.3 EV) and white-balance
(R and B gains within about +-8 %) ranges.  The quantisation and noise use the
depth camera's own f b (``DEPTH_FB_PX_M``, the depth image registered to the
colour image); the shadow's width is geometry, so it uses the colour image's
focal length with the same baseline.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from course_lib.checks import check_depth, check_K

__all__ = ["lens_blur", "vignette", "standard_normal", "srgb_encode", "srgb_decode", "srgb8", "ColourResponse",
           "draw_colour_response", "camera_response", "camera_meta", "develop", "smooth_gaussian",
           "incidence_cosine", "projector_shadow", "projector_shadow_loop", "sense_depth"]

# colour camera
ELECTRONS_PER_DN = 20.0  # shot noise: variance = DN / ELECTRONS_PER_DN (linear DN, 0..255)
LENS_BLUR_SIGMA_PX = 0.6  # the optics' blur; it also anti-aliases the one-ray-per-pixel render
EXPOSURE_EV = (-0.5, 0.3)  # the scene's exposure offset, stops (ours: auto-exposure error, less over than under)
WHITE_BALANCE_LOG = 0.08  # R and B gains are exp(U(-0.08, 0.08)) before normalising (ours: a few hundred K off)
LUMA = np.array([0.2126, 0.7152, 0.0722])  # Rec. 709 / sRGB luminance weights

# depth camera (a Kinect v1-like structured-light sensor, Khoshelham & Elberink 2012)
DEPTH_F_PX = 580.0  # the Kinect's infrared camera, 640 x 480 (K&E 2012; Smisek et al. 2011)
DEPTH_BASELINE_M = 0.075  # projector to infrared camera (K&E 2012), projector on the +x side
DEPTH_FB_PX_M = DEPTH_F_PX * DEPTH_BASELINE_M  # 43.5 px m: disparity d = DEPTH_FB_PX_M / Z
DEPTH_DISPARITY_STEP_PX = 1 / 8  # the Kinect reports disparity in 1/8 px (K&E 2012)
DEPTH_NOISE_DISPARITY_PX = 0.06  # with the 1/8 px steps, 4 cm random error at 5 m (K&E 2012)
DEPTH_NOISE_CORR_PX = 1.5  # Gaussian sigma of the noise's correlation, image px (ours: the matching window)
DEPTH_IR_FLOOR = 0.25  # near-infrared reflectance = 0.25 + 0.75 * visible albedo (ours: black plastics are greyer in IR)
DEPTH_MIN_SIGNAL = 0.06  # IR reflectance * cos(incidence) below this: no reading (ours)
DEPTH_SIGNAL_SPREAD = 0.5  # the threshold varies by exp(0.5 g), g a smooth standard normal field (ours)
DEPTH_RANDOM_DROP = 0.001  # isolated missing pixels (ours)
DEPTH_UNIT_M = 2.0**-12  # readings are whole multiples of this (a 16-bit format, ~0.24 mm); it also compresses well
DEPTH_MIN_M = 0.05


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


# --------------------------------------------------------------------------
# colour: exposure, white balance, sRGB


def srgb_encode(linear) -> np.ndarray:
    """The sRGB transfer curve of IEC 61966-2-1: linear [0, 1] -> encoded [0, 1] (float64).

    12.92 x for x <= 0.0031308, else 1.055 x**(1/2.4) - 0.055; values are
    clipped to [0, 1] first.  Mid-grey, linear 0.18, encodes to 0.461
    (8-bit code 118).

    >>> round(float(srgb_encode(0.18)) * 255)
    118
    """
    x = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def srgb_decode(encoded) -> np.ndarray:
    """The inverse of ``srgb_encode``: encoded [0, 1] -> linear [0, 1] (float64).

    v / 12.92 for v <= 0.04045, else ((v + 0.055) / 1.055)**2.4.  For an 8-bit
    image: ``srgb_decode(rgb / 255.0)``.

    >>> round(float(srgb_decode(118 / 255)), 3)
    0.181
    """
    v = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    return np.where(v <= 0.04045, v / 12.92, np.power((v + 0.055) / 1.055, 2.4))


_SRGB_LUT_SIZE = 1 << 16
_SRGB_LUT: np.ndarray | None = None


def srgb8(linear: np.ndarray) -> np.ndarray:
    """8-bit sRGB codes of a linear float32 image in [0, 1] (clipped): the fast path of ``srgb_encode``.

    A table of rint(255 * srgb_encode(k / 65535)) for k = 0..65535, indexed by
    rint(65535 x): equal to ``rint(255 * srgb_encode(x))`` except for x within
    1/65535 of a code boundary, where it may be one code off.

    >>> int(srgb8(np.float32([0.18]))[0])
    118
    """
    global _SRGB_LUT
    if _SRGB_LUT is None:
        _SRGB_LUT = np.rint(255.0 * srgb_encode(np.arange(_SRGB_LUT_SIZE) / (_SRGB_LUT_SIZE - 1))).astype(np.uint8)
    x = np.asarray(linear, dtype=np.float32) * np.float32(_SRGB_LUT_SIZE - 1)
    np.clip(x, 0, _SRGB_LUT_SIZE - 1, out=x)
    return np.take(_SRGB_LUT, np.rint(x, out=x).astype(np.uint16))


@dataclass(frozen=True)
class ColourResponse:
    """A scene's colour camera settings: exposure offset (stops) and white-balance gains (R, G, B)."""

    exposure_ev: float
    white_balance: tuple[float, float, float]

    def gains(self) -> np.ndarray:
        """(3,) float32 linear gains on R, G, B: 2**exposure_ev times the white balance."""
        return np.float32(2.0**self.exposure_ev) * np.asarray(self.white_balance, np.float32)


def draw_colour_response(rng: np.random.Generator) -> ColourResponse:
    """Exposure uniform in ``EXPOSURE_EV`` stops; R and B gains exp(U(+-WHITE_BALANCE_LOG)), G = 1, then all three
    divided by their luminance-weighted mean, so white balance changes the colour and not the brightness.

    >>> r = draw_colour_response(np.random.default_rng(0))
    >>> -0.5 <= r.exposure_ev <= 0.3, round(float(np.dot(LUMA, r.white_balance)), 6)
    (True, 1.0)
    """
    ev = float(rng.uniform(*EXPOSURE_EV))
    log_r, log_b = rng.uniform(-WHITE_BALANCE_LOG, WHITE_BALANCE_LOG, size=2)
    wb = np.array([np.exp(log_r), 1.0, np.exp(log_b)])
    wb /= float(LUMA @ wb)
    return ColourResponse(ev, tuple(float(g) for g in wb))


def camera_response(seed: int) -> ColourResponse:
    """The colour response of scene ``seed``, from its own stream (a sub-stream of the conditions stream,
    ``stream(seed, CONDITIONS, 1)``, so no other draw of the scene shifts).  The 'light' and 'dark' renders of
    one seed share it.
    """
    from course_lib.datasets.synthetic.seeds import CONDITIONS, stream

    return draw_colour_response(stream(seed, CONDITIONS, 1))


def camera_meta(seed: int) -> dict:
    """What the cameras add to a sample's meta (plain JSON types).

    ``rgb_encoding`` 'srgb'; ``exposure_ev`` and ``white_balance`` [r, g, b]
    (``camera_response(seed)``); ``depth_sensor``: the structured-light
    model's constants (model, f_px and baseline_m of the depth camera,
    disparity_step_px, noise_disparity_px, noise_corr_px, projector_side).

    >>> sorted(camera_meta(0))
    ['depth_sensor', 'exposure_ev', 'rgb_encoding', 'white_balance']
    """
    r = camera_response(seed)
    return {
        "rgb_encoding": "srgb",
        "exposure_ev": r.exposure_ev,
        "white_balance": list(r.white_balance),
        "depth_sensor": {"model": "structured_light", "f_px": DEPTH_F_PX, "baseline_m": DEPTH_BASELINE_M,
                         "disparity_step_px": DEPTH_DISPARITY_STEP_PX, "noise_disparity_px": DEPTH_NOISE_DISPARITY_PX,
                         "noise_corr_px": DEPTH_NOISE_CORR_PX, "projector_side": "+x"},
    }


def develop(dn: np.ndarray, response: ColourResponse, read_noise_dn: float, rng: np.random.Generator) -> np.ndarray:
    """8-bit sRGB image from a noise-free linear colour signal ``dn`` ((H, W, 3) float32, DN 0..255).

    In order: exposure (x 2**exposure_ev, before the sensor), shot noise
    (variance DN / ELECTRONS_PER_DN) and Gaussian read noise ``read_noise_dn``
    (DN), white-balance gains per channel, clip to [0, 255], sRGB encoding
    (``srgb8``) to uint8.

    >>> flat = np.full((2, 2, 3), 0.18 * 255, np.float32)
    >>> int(develop(flat, ColourResponse(0.0, (1.0, 1.0, 1.0)), 0.0, np.random.default_rng(0)).mean() + 0.5)
    118
    """
    signal = dn.astype(np.float32) * np.float32(2.0**response.exposure_ev)
    var = np.maximum(signal, 0.0)
    var *= np.float32(1.0 / ELECTRONS_PER_DN)
    var += np.float32(read_noise_dn**2)
    noisy = standard_normal(rng, signal.shape)
    noisy *= np.sqrt(var, out=var)
    noisy += signal
    r, g, b = (float(v) / 255.0 for v in response.white_balance)
    if noisy.ndim == 3 and noisy.shape[2] == 3:
        noisy = cv2.multiply(noisy, (r, g, b, 0.0))  # per-channel gains (cv2: about 10x numpy's broadcast)
    else:
        noisy *= np.array([r, g, b], np.float32)
    return srgb8(noisy)


# --------------------------------------------------------------------------
# depth: a structured-light camera


def smooth_gaussian(rng: np.random.Generator, shape: tuple[int, int], corr_px: float) -> np.ndarray:
    """(H, W) float32 zero-mean, unit-std Gaussian noise correlated over ``corr_px`` pixels.

    White noise blurred by a Gaussian of sigma ``corr_px`` and rescaled by the
    kernel's norm, so each pixel is N(0, 1) (a little less within a kernel of
    the border); neighbours one pixel apart correlate by about
    exp(-1 / (4 corr_px**2)) (0.89 at 1.5 px).
    """
    ksize = 2 * int(np.ceil(3 * corr_px)) + 1
    k = cv2.getGaussianKernel(ksize, corr_px, cv2.CV_32F)
    field = cv2.sepFilter2D(standard_normal(rng, shape), -1, k, k, borderType=cv2.BORDER_REFLECT)
    field *= np.float32(1.0 / float(np.sum(k.astype(np.float64) ** 2)))  # std of the blur: sum(k^2) per axis
    return field


def _one_sided(z: np.ndarray, axis: int) -> np.ndarray:
    """The derivative of z along ``axis`` from the neighbour on the smoother side (the smaller step)."""
    d = np.diff(z, axis=axis)
    if axis == 1:
        back, fwd = np.concatenate([d[:, :1], d], axis=1), np.concatenate([d, d[:, -1:]], axis=1)
    else:
        back, fwd = np.concatenate([d[:1], d], axis=0), np.concatenate([d, d[-1:]], axis=0)
    return np.where(np.abs(back) < np.abs(fwd), back, fwd)


def incidence_cosine(depth_true: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(H, W) float32 cos of the angle between each pixel's viewing ray and its surface normal.

    The normal is that of the back-projected depth, P(u, v) = Z r with
    r = ((u - cx) / fx, (v - cy) / fy, 1): n = dP/du x dP/dv, proportional to
    (-fx Z_u, -fy Z_v, fx Z_u r_x + fy Z_v r_y + Z), and n . r = Z, so
    cos = Z / (|n| |r|).  Z_u, Z_v are one-sided differences towards the
    smoother neighbour, so a depth edge does not make its sides look steep.
    1 for a surface facing the camera, 0 at grazing view.

    >>> K = np.array([[300.0, 0, 9.5], [0, 300.0, 9.5], [0, 0, 1]])
    >>> round(float(incidence_cosine(np.full((20, 20), 0.5, np.float32), K)[10, 10]), 3)
    1.0
    """
    fx, fy, cx, cy = check_K(K)
    return _incidence_cosine(check_depth(depth_true, "depth_true"), fx, fy, cx, cy)


def _incidence_cosine(z: np.ndarray, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    h, w = z.shape
    rx = ((np.arange(w, dtype=np.float32) - np.float32(cx)) / np.float32(fx))[None, :]
    ry = ((np.arange(h, dtype=np.float32) - np.float32(cy)) / np.float32(fy))[:, None]
    zu, zv = _one_sided(z, 1) * np.float32(fx), _one_sided(z, 0) * np.float32(fy)
    nz = zu * rx + zv * ry + z
    n2 = zu * zu + zv * zv + nz * nz
    n2 *= rx * rx + ry * ry + 1.0
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = z / np.sqrt(n2, out=n2)
    return np.nan_to_num(cos, nan=0.0, copy=False)


def projector_shadow(depth_true: np.ndarray, fb_px_m: float) -> np.ndarray:
    """(H, W) bool: pixels the projector cannot see, the projector ``fb_px_m / f`` metres to the camera's right.

    In a rectified pair the projector sees the point of pixel (u, v) at
    column u_p = u - fb / Z (fb = focal length x baseline, px m).  Sweeping
    each row from the projector's side (right to left), the visible points'
    u_p keep falling; a pixel whose u_p is above the running minimum of the
    pixels to its right is behind a nearer surface as the projector sees it:
    in its shadow.  Holes fall on the left of nearer surfaces, about
    fb (1/Z_near - 1/Z_far) px wide.  Vectorised with
    ``np.minimum.accumulate``; ``projector_shadow_loop`` is the plain loop.

    By hand: a table at 1 m, columns 6-8 at 0.5 m, fb = 3 px m.  The near
    part's u_p = u - 6 runs down to 0 at column 6; table columns 4 and 5 have
    u_p = 1 and 2 > 0: hidden.  Column 3 (u_p = 0) just grazes the edge.

    >>> z = np.full((1, 12), 1.0, np.float32); z[0, 6:9] = 0.5
    >>> projector_shadow(z, 3.0).astype(int)[0].tolist()
    [0, 0, 0, 0, 1, 1, 0, 0, 0, 0, 0, 0]
    """
    z = np.maximum(np.asarray(depth_true, np.float32), np.float32(DEPTH_MIN_M))
    u = np.arange(z.shape[1], dtype=np.float32)
    up = (u[None, :] - np.float32(fb_px_m) / z)[:, ::-1]  # projector columns, from the projector's side
    run_min = np.minimum.accumulate(up, axis=1)
    return (up > run_min + np.float32(1e-3))[:, ::-1]


def projector_shadow_loop(depth_true: np.ndarray, fb_px_m: float) -> np.ndarray:
    """The plain version of ``projector_shadow``: one row at a time, one pixel at a time (slow; for reading)."""
    z = np.maximum(np.asarray(depth_true, np.float64), DEPTH_MIN_M)
    h, w = z.shape
    out = np.zeros((h, w), bool)
    for v in range(h):
        lowest = np.inf  # the smallest projector column seen so far, coming from the right
        for u in range(w - 1, -1, -1):
            u_p = u - fb_px_m / z[v, u]
            if u_p > lowest + 1e-3:
                out[v, u] = True  # a nearer point to the right hides it from the projector
            lowest = min(lowest, u_p)
    return out


def sense_depth(depth_true: np.ndarray, K: np.ndarray, rng: np.random.Generator, *, albedo=None,
                dropout=None) -> np.ndarray:
    """A structured-light camera's reading of ``depth_true`` ((H, W) float32 metres, 0.0 = missing).

    K: the image's 3x3 intrinsics (its fx sets the shadow's width).
    albedo: None (0.5 everywhere) or (H, W) float in [0, 1], the surface's
    reflectance.  dropout: None or (H, W) bool, pixels known to have no
    reading (shiny or dark objects' blobs, from the scene).  rng: the noise.

    1. disparity d = DEPTH_FB_PX_M / Z plus correlated noise
       (``smooth_gaussian``, std DEPTH_NOISE_DISPARITY_PX), quantised to
       DEPTH_DISPARITY_STEP_PX, back to Z = fb / d, in DEPTH_UNIT_M units;
    2. 0.0 in the projector's shadow (``projector_shadow``, fb = fx x
       DEPTH_BASELINE_M), where the IR reflectance (DEPTH_IR_FLOOR +
       (1 - DEPTH_IR_FLOOR) albedo) x ``incidence_cosine`` is below
       DEPTH_MIN_SIGNAL x exp(DEPTH_SIGNAL_SPREAD g) (g a smooth random
       field), where ``dropout`` is set and at a few random pixels.

    Returns (H, W) float32.  Raises ValueError for a bad depth_true or K.

    >>> z = np.full((40, 60), 0.6, np.float32)
    >>> K = np.array([[300.0, 0, 29.5], [0, 300.0, 19.5], [0, 0, 1]])
    >>> d = sense_depth(z, K, np.random.default_rng(0))
    >>> d.dtype, bool(np.all(np.abs(d[d > 0] - 0.6) < 0.01))
    (dtype('float32'), True)
    """
    z = check_depth(depth_true, "depth_true")
    fx, fy, cx, cy = check_K(K)
    h, w = z.shape
    zc = np.maximum(z, np.float32(DEPTH_MIN_M))
    # 1. disparity, its correlated noise and its 1/8 px steps (K&E 2012), back to depth
    disparity = np.float32(DEPTH_FB_PX_M / DEPTH_DISPARITY_STEP_PX) / zc  # in steps
    disparity += smooth_gaussian(rng, (h, w), DEPTH_NOISE_CORR_PX) * np.float32(DEPTH_NOISE_DISPARITY_PX
                                                                                  / DEPTH_DISPARITY_STEP_PX)
    steps = np.maximum(np.rint(disparity, out=disparity), 1.0, out=disparity)
    out = np.float32(DEPTH_FB_PX_M / DEPTH_DISPARITY_STEP_PX / DEPTH_UNIT_M) / steps  # depth in DEPTH_UNIT_M
    out = np.rint(out, out=out) * np.float32(DEPTH_UNIT_M)
    # 2. no reading: the projector's shadow, weak returns (dark x steep), the scene's blobs, random pixels
    missing = projector_shadow(zc, fx * DEPTH_BASELINE_M)
    signal = _incidence_cosine(zc, fx, fy, cx, cy)
    a = np.float32(0.5) if albedo is None else np.asarray(albedo, np.float32)
    signal *= np.float32(DEPTH_IR_FLOOR) + np.float32(1 - DEPTH_IR_FLOOR) * a
    g = rng.standard_normal((max(h // 8, 2), max(w // 8, 2)))
    g = (DEPTH_MIN_SIGNAL * np.exp(DEPTH_SIGNAL_SPREAD * g / max(float(g.std()), 1e-6))).astype(np.float32)
    missing |= signal < cv2.resize(g, (w, h), interpolation=cv2.INTER_LINEAR)  # a smoothly varying threshold
    if dropout is not None:
        missing |= np.asarray(dropout, bool)
    n_random = int(rng.binomial(h * w, DEPTH_RANDOM_DROP))
    missing.flat[rng.integers(0, h * w, n_random)] = True
    missing |= z <= 0
    out[missing] = 0.0
    return out
