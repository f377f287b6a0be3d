"""The DVS pixel model: :class:`DVSEmulator`, its presets and the lin-log response.

One idea: a pixel array that remembers a log-intensity level per pixel and fires
events as the signal crosses contrast thresholds (the package docstring,
``course_lib.dvs``, walks through the model).  Frames in, ``EVENT_DTYPE`` events
out.  The interpolation of low-rate video is in ``course_lib.dvs.upsample``.

The file is about 500 lines because the model's stages (log response, low-pass,
thresholds, crossings, leak, shot noise, refractory period) share one state and
the work buffers that keep the per-frame path fast; each stage is its own short
method, and most of the lines are docstrings.
"""


from __future__ import annotations

import math
from numbers import Integral, Real

import numpy as np

from course_lib.eventtypes import EVENT_DTYPE, empty_events

__all__ = ["DVSEmulator", "PRESETS", "lin_log", "FULL_SCALE_DN"]

# Named parameter sets for DVSEmulator.from_preset.  Sources:
# * 'clean' and 'noisy' are v2e's `--dvs_params` model presets
#   (EventEmulator.set_dvs_params in SensorsINI/v2e; Hu, Liu, Delbruck 2021).
#   v2e's 'noisy' spreads the leak rate log-normally over 0.1 decade; here
#   leak_jitter_frac=0.1 is a normal spread of about the same width.
# * 'davis346' is typical of a DAVIS346 at default biases, and APPROXIMATE:
#   ON/OFF thresholds 0.25/0.35 log_e are v2e's README estimates from a DDD
#   DAVIS346 recording (its 'Default Thresholds'); sigma 0.03 is v2e's
#   default; cutoff 300 Hz is the photoreceptor bandwidth v2e's DDD example
#   uses; leak ~0.1 Hz and shot noise of a few Hz are the rates the v2e paper
#   reports for DAVIS pixels indoors; refractory 1 ms stands for the
#   bias-dependent dead time (tens of us to ms).  Real values depend on the
#   biases, the temperature and the light: fit them to your own camera.
PRESETS: dict[str, dict] = {
    "clean": dict(pos_thres=0.2, neg_thres=0.2, sigma_thres=0.02, cutoff_hz=0.0, leak_rate_hz=0.0,
                  shot_noise_rate_hz=0.0, refractory_us=0, leak_jitter_frac=0.0),
    "noisy": dict(pos_thres=0.2, neg_thres=0.2, sigma_thres=0.05, cutoff_hz=30.0, leak_rate_hz=0.1,
                  shot_noise_rate_hz=5.0, refractory_us=0, leak_jitter_frac=0.1),
    "davis346": dict(pos_thres=0.25, neg_thres=0.35, sigma_thres=0.03, cutoff_hz=300.0, leak_rate_hz=0.1,
                     shot_noise_rate_hz=2.0, refractory_us=1000, leak_jitter_frac=0.1),
}

FULL_SCALE_DN = 255.0  # the 8-bit scale of the luminance frames
LOWPASS_DARK_DN = 20.0  # cutoff law: f = cutoff_hz * (I + 20) / (255 + 20), v2e's normalised intensity
SHOT_NOISE_BRIGHT_FACTOR = 0.25  # shot-noise rate at 255 DN relative to a black pixel (v2e's factor)
MIN_THRESHOLD = 0.01  # per-pixel thresholds are clamped here (as v2e does)
# SeedSequence spawn keys: one stream per concern, so switching one on never changes another.
_THRESHOLDS, _LEAK, _SHOT = 0, 1, 2
_PARAMS = ("pos_thres", "neg_thres", "sigma_thres", "cutoff_hz", "leak_rate_hz", "shot_noise_rate_hz",
           "refractory_us", "seed", "leak_jitter_frac", "lin_log_dn")


def lin_log(intensity, lin_log_dn: float = 20.0) -> np.ndarray:
    """The pixel's log response: ``ln I`` above ``lin_log_dn``, its tangent line below.

    intensity: array of linear luminance in DN (8-bit scale, >= 0; any shape).
    Returns float64 of the same shape: ``ln(I)`` for ``I >= lin_log_dn``, else
    ``ln(L) + (I - L) / L`` with ``L = lin_log_dn``: continuous with a
    continuous slope (1/L) at the joint, and finite at 0 (``ln L - 1``).
    v2e uses the ray ``I * ln(L) / L`` instead, continuous in value only.

    >>> lin_log(np.array([0.0, 20.0, np.e * 20])).round(4).tolist()
    [1.9957, 2.9957, 3.9957]
    """
    lin_log_dn = _check_positive(lin_log_dn, "lin_log_dn")
    x = np.asarray(intensity, dtype=np.float64)
    if x.ndim == 0:
        return np.log(np.maximum(x, lin_log_dn)) + (np.minimum(x, lin_log_dn) / lin_log_dn - 1.0)
    y = np.maximum(x, lin_log_dn)
    np.log(y, out=y)
    below = np.flatnonzero(x.ravel() < lin_log_dn)  # the tangent's term, (I - L) / L; exactly 0 above the joint
    if below.size:
        y.ravel()[below] += x.ravel()[below] / lin_log_dn - 1.0
    return y


class DVSEmulator:
    """An event-camera pixel array that turns luminance frames into events.

    Parameters (thresholds in log_e units, rates per pixel):

    * ``pos_thres``, ``neg_thres``: nominal ON / OFF contrast thresholds C.
    * ``sigma_thres``: std of the per-pixel threshold mismatch; each pixel's
      thresholds are drawn once from N(C, sigma_thres) and clamped at 0.01.
    * ``cutoff_hz``: photoreceptor bandwidth of a pixel at 255 DN; 0 = off
      (infinitely fast).  A pixel of intensity I (the new frame's) has
      ``f = cutoff_hz * (I + 20) / (255 + 20)`` (v2e's law), and over a frame
      interval dt its filtered log signal moves by the fraction
      ``1 - exp(-2 pi f dt)`` of the way to the new log intensity (the exact
      first-order response to an input held at the new frame's value, so it
      is stable for any dt).  Dark pixels are slower and lose events.
    * ``leak_rate_hz``: the memorised level of each pixel drifts down by
      ``leak * C_on`` per second, so a static pixel fires ON events at its
      leak rate.  Per-pixel rates are ``leak_rate_hz * max(0, 1 +
      leak_jitter_frac * N(0, 1))`` (a fixed pattern); with leak on, each
      pixel starts a uniform random fraction of C_on along its leak cycle,
      so leak events are not synchronised.
    * ``shot_noise_rate_hz``: ON and OFF noise events (half each), Poisson in
      time, at ``shot_noise_rate_hz * (1 - 0.75 * I / 255)`` per pixel for a
      pixel of intensity I (I clipped to 0..255): the full rate in a black
      pixel, a quarter of it at 255 (v2e's intensity factor).  The mean over
      the sensor is therefore ``shot_noise_rate_hz * (1 - 0.75 * mean(I)/255)``,
      e.g. 0.63x the setting in a mid-grey scene.  Noise events do not move
      the memorised level.
    * ``refractory_us``: after any event (signal, leak or noise) a pixel
      cannot fire for this many microseconds: no two events of one pixel are
      closer.  A signal crossing that falls inside the period is lost: the
      memorised level still advances past it (the pixel is held in reset,
      as a real one is), so it does not fire late.  A suppressed noise event
      is dropped.
    * ``seed``: the fixed patterns (thresholds, leak rates and phases) and
      the noise of every frame interval are drawn from
      ``numpy.random.SeedSequence(seed)`` streams; interval k's noise comes
      from its own stream (spawn key (2, k)), so it does not depend on how
      the stream is cut into calls.
    * ``leak_jitter_frac`` (keyword, default 0.1, v2e's): relative spread of
      the per-pixel leak rate.
    * ``lin_log_dn`` (keyword, default 20): the joint of :func:`lin_log`.

    ``emulate(frames, t_us)`` takes (T, H, W) frames of linear luminance in
    DN (uint8 or float, >= 0, the 8-bit scale) and strictly increasing int64
    microseconds.  The first frame ever seen (after construction or
    :meth:`reset`) sets the state and gives no events; every later frame
    continues from the previous one, across calls.  Events come out as
    ``EVENT_DTYPE`` sorted by t, then by the frame interval that made them,
    then y, then x; within one pixel and microsecond, signal events in
    firing order before noise events.  Timestamps are the exact crossing
    times rounded half up to the microsecond, in (t0, t1] of their interval
    (t0 itself only when a crossing lies within 0.5 us of it).

    >>> emu = DVSEmulator.from_preset("clean", seed=1)
    >>> frames = np.full((3, 4, 5), 50, dtype=np.uint8)
    >>> frames[2, :, 2:] = 80                       # a brighter patch in frame 2
    >>> ev = emu.emulate(frames, np.array([0, 1000, 2000]))
    >>> emu.sensor_size, bool(np.all(ev["p"] == 1)), int(ev["t"].min()) > 1000
    ((4, 5), True, True)
    """

    def __init__(self, pos_thres: float = 0.2, neg_thres: float = 0.2, sigma_thres: float = 0.03,
                 cutoff_hz: float = 0, leak_rate_hz: float = 0, shot_noise_rate_hz: float = 0,
                 refractory_us: int = 0, seed: int = 0, *, leak_jitter_frac: float = 0.1,
                 lin_log_dn: float = 20.0):
        self.pos_thres = _check_positive(pos_thres, "pos_thres")
        self.neg_thres = _check_positive(neg_thres, "neg_thres")
        self.sigma_thres = _check_nonneg(sigma_thres, "sigma_thres")
        self.cutoff_hz = _check_nonneg(cutoff_hz, "cutoff_hz")
        self.leak_rate_hz = _check_nonneg(leak_rate_hz, "leak_rate_hz")
        self.shot_noise_rate_hz = _check_nonneg(shot_noise_rate_hz, "shot_noise_rate_hz")
        self.refractory_us = _check_int(refractory_us, "refractory_us")
        self.seed = _check_int(seed, "seed")
        self.leak_jitter_frac = _check_nonneg(leak_jitter_frac, "leak_jitter_frac")
        self.lin_log_dn = _check_positive(lin_log_dn, "lin_log_dn")
        self._lut = lin_log(np.arange(256, dtype=np.float64), self.lin_log_dn)  # uint8 frames
        self._frozen = True
        self.reset()

    def __setattr__(self, name, value):
        # The fixed patterns are drawn from the parameters, so changing one later would be silently wrong.
        if name in _PARAMS and getattr(self, "_frozen", False):
            raise AttributeError(f"{name}: DVSEmulator parameters are fixed at construction; make a new "
                                 f"emulator, e.g. DVSEmulator(**{{**emu.params, {name!r}: value}})")
        object.__setattr__(self, name, value)

    @property
    def params(self) -> dict:
        """The constructor arguments, as a dict: ``DVSEmulator(**emu.params)`` builds a twin."""
        return {name: getattr(self, name) for name in _PARAMS}

    @classmethod
    def from_preset(cls, name: str, seed: int = 0, **overrides) -> "DVSEmulator":
        """An emulator with the parameters of ``PRESETS[name]``, updated by ``overrides``.

        name: 'clean', 'noisy' or 'davis346' (see ``PRESETS`` for values and sources).

        >>> DVSEmulator.from_preset("noisy", refractory_us=100).refractory_us
        100
        """
        if name not in PRESETS:
            raise ValueError(f"name: unknown preset {name!r}; choose from {sorted(PRESETS)}")
        return cls(**{**PRESETS[name], **overrides}, seed=seed)

    def reset(self) -> None:
        """Forget the state: the next frame initialises the sensor again (same seed, same patterns)."""
        self._shape: tuple[int, int] | None = None
        self._t_last_frame: int | None = None
        self._n_intervals = 0  # frame intervals emulated since initialisation (indexes the noise streams)

    @property
    def sensor_size(self) -> tuple[int, int] | None:
        """(H, W) once the first frame has been seen, else None."""
        return self._shape

    @property
    def thresholds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The per-pixel (ON, OFF) thresholds, two (H, W) float64 copies, once initialised, else None."""
        if self._shape is None:
            return None
        return self._pos_c.reshape(self._shape).copy(), self._neg_c.reshape(self._shape).copy()

    def __repr__(self) -> str:
        return "DVSEmulator(" + ", ".join(f"{k}={v!r}" for k, v in self.params.items()) + ")"

    # ------------------------------------------------------------------ public
    def emulate(self, frames, t_us) -> np.ndarray:
        """Events of ``frames`` (T, H, W) at ``t_us`` (T,), continuing from earlier calls.

        frames: uint8 or float linear luminance in DN (0..255 scale, >= 0,
        finite).  t_us: (T,) integer microseconds, strictly increasing, and
        after the last frame of the previous call.  Returns a 1-D
        ``EVENT_DTYPE`` array sorted as the class docstring says.  Raises
        ValueError naming ``frames`` or ``t_us`` for bad input, before any
        state changes.
        """
        frames, t = self._check_input(frames, t_us)
        if frames.shape[0] == 0:
            return empty_events(0)
        start = 0
        if self._shape is None:
            self._initialise(frames[0], int(t[0]))
            start = 1
        pieces = []
        for i in range(start, frames.shape[0]):
            piece = self._interval(frames[i], int(t[i]))
            if piece[0].size:
                pieces.append(piece)
        return self._pack(pieces)

    # ---------------------------------------------------------------- internal
    def _check_input(self, frames, t_us) -> tuple[np.ndarray, np.ndarray]:
        frames = np.asarray(frames)
        if frames.ndim != 3:
            raise ValueError(f"frames: expected a (T, H, W) array of luminance, got shape {frames.shape}")
        if frames.dtype == bool or not (np.issubdtype(frames.dtype, np.integer)
                                        or np.issubdtype(frames.dtype, np.floating)):
            raise ValueError(f"frames: expected uint8 or float luminance, got dtype {frames.dtype}")
        if frames.shape[1] == 0 or frames.shape[2] == 0 or max(frames.shape[1:]) > 65535:
            raise ValueError(f"frames: frame size {frames.shape[1:]} must be 1..65535 pixels each way")
        if self._shape is not None and frames.shape[1:] != self._shape:
            raise ValueError(f"frames: frame size {frames.shape[1:]} differs from the sensor size {self._shape} "
                             "of earlier calls (call reset() to start a new sensor)")
        t = np.asarray(t_us)
        if t.ndim != 1 or t.shape[0] != frames.shape[0]:
            raise ValueError(f"t_us: expected shape ({frames.shape[0]},) to match frames, got {t.shape}")
        if t.size:
            if np.issubdtype(t.dtype, np.floating):
                if not np.all(np.isfinite(t)) or np.any(t != np.round(t)):
                    raise ValueError("t_us: expected integer microseconds")
                t = t.astype(np.int64)
            elif not np.issubdtype(t.dtype, np.integer) or t.dtype == bool:
                raise ValueError(f"t_us: expected integer microseconds, got dtype {t.dtype}")
            t = t.astype(np.int64)
            if t.size > 1 and np.any(np.diff(t) <= 0):
                k = int(np.flatnonzero(np.diff(t) <= 0)[0])
                raise ValueError(f"t_us: must be strictly increasing (t_us[{k + 1}] = {t[k + 1]} "
                                 f"<= t_us[{k}] = {t[k]})")
            if self._t_last_frame is not None and t[0] <= self._t_last_frame:
                raise ValueError(f"t_us: t_us[0] = {t[0]} is not after the last frame of the previous call "
                                 f"({self._t_last_frame} us)")
            lo, hi = frames.min(), frames.max()
            if not (np.isfinite(lo) and np.isfinite(hi)):
                raise ValueError("frames: contain NaN or infinite values")
            if lo < 0:
                raise ValueError(f"frames: luminance must be >= 0 (minimum {lo})")
        return frames, t.astype(np.int64)

    def _log_frame(self, frame: np.ndarray, out: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(lin_log response as a float64 (H*W,) array, written to ``out`` if given; the flat intensity in DN).

        The same values as ``lin_log(frame)`` (a table for uint8 frames), with
        fewer full-frame passes: the tangent's term is added only below the joint.
        """
        inten = frame.ravel()
        if out is None:
            out = np.empty(inten.size)
        if frame.dtype == np.uint8:
            return np.take(self._lut, inten, out=out), inten
        joint = self.lin_log_dn
        out[...] = inten  # float64, as lin_log
        below = np.flatnonzero(out <= joint)  # the tangent's term (exactly 0 at I = L)
        np.maximum(out, joint, out=out)
        np.log(out, out=out)
        if below.size:
            out[below] += inten[below].astype(np.float64) / joint - 1.0  # (I - L) / L
        return out, inten

    def _initialise(self, frame: np.ndarray, t0: int) -> None:
        h, w = frame.shape
        n = h * w
        self._shape = (h, w)
        rng = _stream(self.seed, _THRESHOLDS)
        self._pos_c = np.maximum(rng.normal(self.pos_thres, self.sigma_thres, n), MIN_THRESHOLD)
        self._neg_c = np.maximum(rng.normal(self.neg_thres, self.sigma_thres, n), MIN_THRESHOLD)
        self._y = self._log_frame(frame)[0]  # the (filtered) log signal at the last frame
        self._d = np.zeros(n)  # log signal minus the memorised level, in (-C_off, C_on)
        self._leak_per_us = None
        if self.leak_rate_hz > 0:
            rng = _stream(self.seed, _LEAK)
            rate = self.leak_rate_hz * np.maximum(0.0, 1.0 + self.leak_jitter_frac * rng.standard_normal(n))
            self._leak_per_us = rate * self._pos_c * 1e-6  # downward drift of the memorised level
            self._d = rng.random(n) * self._pos_c  # a random start along each pixel's leak cycle
        self._last_event_t = None  # the refractory period's memory, only where there is one
        if self.refractory_us > 0:
            self._last_event_t = np.full(n, np.iinfo(np.int64).min // 2, dtype=np.int64)
        self._neg_c_negated = -self._neg_c
        self._npix = n
        self._delta, self._y_spare = np.empty(n), np.empty(n)  # work buffers of _interval
        self._leak_of_dt, self._leak_dt = np.empty(n), None
        self._fire_mask, self._fire_mask2 = np.empty(n, bool), np.empty(n, bool)
        self._alpha_lut_dt = None  # the low-pass table of uint8 frames is for this dt
        self._t_last_frame = t0
        self._n_intervals = 0

    def _interval(self, frame: np.ndarray, t1: int):
        """Advance the state to ``frame`` at ``t1``; return (t, pixel, p) of the interval's events.

        Written for speed with the arithmetic of the plain model (the same
        operations in the same order, so the same bits): the full-frame
        steps work in place on the state and on two reused buffers, and only
        the pixels that fire are touched pixel by pixel.
        """
        t0 = self._t_last_frame
        dt = t1 - t0
        y = self._y
        y1, inten = self._log_frame(frame, out=self._y_spare)  # becomes the state self._y
        delta = self._delta  # reused buffer: (log signal - memorised level) change over the interval
        if self.cutoff_hz > 0:  # exact first-order step, bandwidth proportional to (I + 20)
            alpha = self._lowpass_alpha(inten, dt)
            np.subtract(y1, y, out=delta)
            delta *= alpha
            np.add(y, delta, out=y1)  # y1 = y + alpha * (y_in - y)
        np.subtract(y1, y, out=delta)
        if self._leak_per_us is not None:
            if self._leak_dt != dt:  # the leak of an interval of dt us (kept while dt repeats)
                np.multiply(self._leak_per_us, dt, out=self._leak_of_dt)
                self._leak_dt = dt
            delta += self._leak_of_dt
        d1 = self._d
        d1 += delta  # in place: d1 = d + delta
        fire = self._fire_mask
        np.greater_equal(d1, self._pos_c, out=fire)
        fire |= np.less_equal(d1, self._neg_c_negated, out=self._fire_mask2)
        fire = np.flatnonzero(fire)

        t_sig, pix_sig, p_sig = self._crossings(fire, d1, delta, t0, dt)
        interval = self._n_intervals
        self._y, self._y_spare = y1, y  # the two log-signal buffers swap roles
        self._t_last_frame = t1
        self._n_intervals += 1

        if self.shot_noise_rate_hz > 0:
            t_sn, pix_sn, p_sn = self._shot_noise(inten, t0, dt, interval)
            t_all = np.concatenate([t_sig, t_sn])
            pix_all = np.concatenate([pix_sig, pix_sn])
            p_all = np.concatenate([p_sig, p_sn])
        else:
            t_all, pix_all, p_all = t_sig, pix_sig, p_sig
        if t_all.size == 0:
            return t_all, pix_all, p_all
        if self.refractory_us > 0:
            keep = self._refractory(t_all, pix_all, t0, dt)
            t_all, pix_all, p_all = t_all[keep], pix_all[keep], p_all[keep]
        order = _stable_order(t_all - t0, dt, pix_all, self._npix)  # by t, then pixel (y, x), then firing order
        return t_all[order], pix_all[order], p_all[order]

    def _lowpass_alpha(self, inten: np.ndarray, dt: int) -> np.ndarray:
        """``1 - exp(-2 pi f dt)`` per pixel, ``f = cutoff_hz * (I + 20) / (255 + 20)``, in ``inten``'s precision.

        uint8 frames take it from a 256-entry table per dt (the same values).
        """
        scale = self.cutoff_hz / (FULL_SCALE_DN + LOWPASS_DARK_DN)
        if inten.dtype == np.uint8:
            if self._alpha_lut_dt != dt:
                f = scale * (np.arange(256, dtype=np.float64) + LOWPASS_DARK_DN)
                self._alpha_lut, self._alpha_lut_dt = -np.expm1(f * (-2e-6 * math.pi * dt)), dt
            return self._alpha_lut[inten]
        f = np.maximum(inten, 0.0)  # the dtype numpy gives max(I, 0.0) (float32 stays float32)
        f += LOWPASS_DARK_DN
        f *= scale
        f *= -2e-6 * math.pi * dt
        np.expm1(f, out=f)
        return np.negative(f, out=f)

    def _crossings(self, fire: np.ndarray, d1: np.ndarray, delta: np.ndarray, t0: int, dt: int):
        """Every threshold crossing of the pixels ``fire``, each at its own time; updates ``d1``."""
        if fire.size == 0:
            return np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0, np.int8)
        d_end = d1[fire]
        on = d_end > 0
        c = np.where(on, self._pos_c[fire], self._neg_c[fire])
        n = np.floor(np.abs(d_end) / c).astype(np.int64)
        n = np.maximum(n, 1)  # |d_end| >= c, so n >= 1 (guards rounding of d_end / c)
        sign = np.where(on, 1.0, -1.0)
        d1[fire] = d_end - sign * n * c  # the memorised level moves by n thresholds
        # the k-th crossing, k = 1..n, where d0 + delta * s = sign * k * c, s in (0, 1] of the interval
        delta_f = delta[fire]
        d0 = d_end - delta_f
        rate = np.maximum(np.abs(delta_f), 1e-200)
        total = int(n.sum())
        pol = np.where(on, 1, -1).astype(np.int8)
        if total == fire.size:  # one crossing per pixel (k = 1): no repeat needed
            frac = (c - sign * d0) / rate
        else:  # pixel i's crossings k = 1..n_i, side by side
            owner = np.repeat(np.arange(fire.size), n)
            k = np.arange(1, total + 1) - np.repeat(np.cumsum(n) - n, n)
            frac = (k * c[owner] - (sign * d0)[owner]) / rate[owner]
            fire, pol = fire[owner], pol[owner]
        tau = frac * dt
        np.minimum(np.maximum(tau, 0.0, out=tau), dt, out=tau)  # clip to [0, dt] (np.clip's own steps, less overhead)
        tau += 0.5
        t = t0 + np.floor(tau, out=tau).astype(np.int64)  # rounded half up
        return t, fire, pol

    def _shot_noise(self, inten: np.ndarray, t0: int, dt: int, interval: int):
        """Poisson ON/OFF noise of one interval, by thinning a uniform process at the dark rate."""
        rng = _stream(self.seed, _SHOT, interval)
        npix = inten.size
        m = int(rng.poisson(self.shot_noise_rate_hz * dt * 1e-6 * npix))
        pix = rng.integers(0, npix, m)
        u_keep, u_time, u_pol = rng.random(m), rng.random(m), rng.random(m)
        factor = 1.0 - (1.0 - SHOT_NOISE_BRIGHT_FACTOR) * np.clip(inten[pix], 0.0, FULL_SCALE_DN) / FULL_SCALE_DN
        keep = u_keep < factor
        tau = (1.0 - u_time[keep]) * dt  # in (0, dt]
        t = t0 + np.floor(tau + 0.5).astype(np.int64)
        return t, pix[keep], np.where(u_pol[keep] < 0.5, 1, -1).astype(np.int8)

    def _refractory(self, t: np.ndarray, pix: np.ndarray, t0: int, dt: int) -> np.ndarray:
        """Which candidate events fire: in time order per pixel, each at least refractory_us after the last.

        Vectorised over pixels: each round fires the first eligible candidate
        of every pixel that still has one (so the rounds are as many as the
        most events one pixel fires in the interval).  Updates the pixels'
        last event times.
        """
        r = self.refractory_us
        last = self._last_event_t
        order = _stable_order(pix, self._npix - 1, t - t0, dt + 1)  # by pixel, then time (stable: signal first)
        ts, ps = t[order], pix[order]
        keep_sorted = np.zeros(order.size, bool)
        act = np.arange(order.size)
        while act.size:
            act = act[ts[act] >= last[ps[act]] + r]  # per pixel, the eligible ones are a suffix
            if act.size == 0:
                break
            ga = ps[act]
            first = np.ones(act.size, bool)
            first[1:] = ga[1:] != ga[:-1]
            fired = act[first]
            keep_sorted[fired] = True
            last[ps[fired]] = ts[fired]
            act = act[~first]
        keep = np.empty(order.size, bool)
        keep[order] = keep_sorted
        return keep

    def _pack(self, pieces) -> np.ndarray:
        n = sum(p[0].size for p in pieces)
        ev = empty_events(n)
        if n:
            w = self._shape[1]
            pix = np.concatenate([p[1] for p in pieces])
            ev["t"] = np.concatenate([p[0] for p in pieces])
            ev["x"] = pix % w
            ev["y"] = pix // w
            ev["p"] = np.concatenate([p[2] for p in pieces])
        return ev


# ----------------------------------------------------------------------- helpers
def _stable_order(major: np.ndarray, major_max: int, minor: np.ndarray, minor_size: int) -> np.ndarray:
    """The stable sort order by (major, minor), both non-negative ints, minor < minor_size.

    One argsort of the key major * minor_size + minor where it fits in int64
    (it always does for frame intervals under ~35 min on the largest
    sensor); else np.lexsort, which gives the same order.
    """
    if (major_max + 1) * minor_size < 2 ** 62:
        return np.argsort(major * minor_size + minor, kind="stable")
    return np.lexsort((minor, major))


def _stream(seed: int, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))


def _check_positive(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name}: expected a finite number > 0, got {value!r}")
    return float(value)


def _check_nonneg(value, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value) or value < 0:
        raise ValueError(f"{name}: expected a finite number >= 0, got {value!r}")
    return float(value)


def _check_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral) or value < 0:
        raise ValueError(f"{name}: expected an integer >= 0, got {value!r}")
    return int(value)
