"""Event streams: time windows, the encodings a network reads, and tonic's layout.

Events are a 1-D structured array of ``course_lib.eventtypes.EVENT_DTYPE``
(``t`` int64 microseconds, ``x``/``y`` uint16 column/row, ``p`` int8 +1/-1),
sorted by ``t``.  ``sensor_size`` is ``(H, W)`` (rows, columns), e.g.
(260, 346) for a DAVIS346, each side at most 4096
(``course_lib.checks.check_sensor_size``).

One idea per file:

* :mod:`course_lib.events.slicing`: ``slice_time`` and ``windows``, the
  half-open windows ``t0 <= t < t1`` used everywhere (``None`` means "from
  the first event" / "to the end, last event included"), with exact time
  arithmetic and at most ``MAX_WINDOWS`` windows a call;
* :mod:`course_lib.events.encodings`: ``count_frame``,
  ``frequency_encoding`` (NeuroGrasp's eq. (4), with
  ``frequency_encoding_reference`` beside it, the formula written plainly),
  ``time_surface`` and ``voxel_grid``, each a pure numpy function;
* :mod:`course_lib.events.tonic_layout`: conversions to and from tonic's
  layout, for the benchmarks (course_lib never imports tonic: it is GPL).

Every public function checks its input once, with ``course_lib.checks``
(``check_events``, ``check_sensor_size``), and raises ValueError naming the
argument and the first offending event.

>>> from course_lib.eventtypes import EVENT_DTYPE
>>> ev = np.array([(0, 1, 0, 1), (10, 1, 0, -1), (20, 2, 1, 1)], dtype=EVENT_DTYPE)
>>> count_frame(ev, (2, 3), polarity="sum")
array([[0, 2, 0],
       [0, 0, 1]])
"""

from __future__ import annotations

import numpy as np

from course_lib import checks
from course_lib.events.encodings import (
    count_frame,
    frequency_encoding,
    frequency_encoding_reference,
    neurograsp_sigmoid,
    time_surface,
    to_uint8,
    voxel_grid,
)
from course_lib.events.slicing import MAX_WINDOWS, Window, slice_time, windows
from course_lib.events.tonic_layout import (
    TONIC_DTYPE,
    from_tonic,
    from_tonic_sensor_size,
    to_tonic,
    to_tonic_sensor_size,
)

__all__ = [
    "check_events",
    "slice_time",
    "Window",
    "windows",
    "MAX_WINDOWS",
    "frequency_encoding",
    "frequency_encoding_reference",
    "neurograsp_sigmoid",
    "to_uint8",
    "count_frame",
    "time_surface",
    "voxel_grid",
    "TONIC_DTYPE",
    "to_tonic",
    "from_tonic",
    "to_tonic_sensor_size",
    "from_tonic_sensor_size",
]


def check_events(ev, sensor_size=None, name: str = "ev") -> np.ndarray:
    """The old name and argument order of :func:`course_lib.checks.check_events` (sensor_size second).

    >>> from course_lib.eventtypes import EVENT_DTYPE
    >>> ev = np.array([(0, 1, 2, 1), (5, 3, 0, -1)], dtype=EVENT_DTYPE)
    >>> check_events(ev, (4, 4)) is ev
    True
    """
    return checks.check_events(ev, name, sensor_size=sensor_size)
