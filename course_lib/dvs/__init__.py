"""A DVS (event camera) emulator: luminance frames in, events out.

Each pixel of a dynamic vision sensor remembers the log intensity it had at
its last event and fires an ON (+1) or OFF (-1) event whenever the present
log intensity has moved a contrast threshold C away from that memorised
level; the level then moves by C.  :class:`DVSEmulator` models, in order:

1. **Log response** (:func:`lin_log`): ``ln I`` above ``lin_log_dn`` (20 DN
   on the 8-bit scale) and the tangent line to it below, so a black pixel
   has a finite value and sensor noise in the dark does not explode.
2. **Photoreceptor low-pass** (``cutoff_hz``): a first-order filter on the
   log signal whose bandwidth falls with intensity, so dark pixels lag and
   lose events, as in a real sensor.
3. **Thresholds with mismatch**: per-pixel ON and OFF thresholds drawn once
   from N(C, sigma_thres), clamped at 0.01 (a fixed pattern).
4. **Events with exact timestamps**: every threshold crossing between two
   frames gets its own time, interpolated linearly in log intensity (ESIM's
   approach, Rebecq, Gehrig, Scaramuzza, CoRL 2018).  v2e (Hu, Liu,
   Delbruck, CVPRW 2021) gives the k-th event of every pixel one shared
   instant; ``benchmarks/bench_dvs.py`` measures the difference.
5. **Refractory period** (``refractory_us``), **leak events**
   (``leak_rate_hz``) and **shot noise** (``shot_noise_rate_hz``).

:func:`upsample` interpolates low-rate video (25-30 Hz) with dense optical
flow before emulation, so no edge jumps more than about a pixel per step.

The emulator is deterministic: the same ``seed`` and frames give the same
events, however the stream is cut into calls.

>>> import numpy as np
>>> emu = DVSEmulator(sigma_thres=0.0)
>>> frames = np.array([[[100.0]], [[100.0 * np.exp(0.5)]]])  # one pixel, +0.5 in log
>>> ev = emu.emulate(frames, np.array([0, 1000]))
>>> ev["t"].tolist(), ev["p"].tolist()   # floor(0.5 / 0.2) = 2 ON events at 400 and 800 us
([400, 800], [1, 1])

The package has three modules, one idea each: ``emulator`` (the pixel model,
:class:`DVSEmulator`, ``PRESETS`` and :func:`lin_log`), ``upsample`` (frame
interpolation) and ``timing`` (the re-timing models notebook 02 compares the
emulator with: frame-time and v2e-style stamps, a long exposure; also
importable as ``course_lib.event_timing``).  Import from ``course_lib.dvs``
(``dvs.timing.restamp_like_v2e``).
"""

from course_lib.dvs.emulator import FULL_SCALE_DN, PRESETS, DVSEmulator, lin_log
from course_lib.dvs.upsample import upsample
from course_lib.dvs import timing  # noqa: E402  (the submodule, as dvs.timing)

__all__ = ["DVSEmulator", "PRESETS", "from_preset", "lin_log", "upsample"]

#: ``from_preset(name, seed=0, **overrides)``: an emulator with ``PRESETS[name]``'s parameters.
from_preset = DVSEmulator.from_preset
