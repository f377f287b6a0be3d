"""Synthetic RGB-D grasp scenes, motion sequences for the event camera, and dataset builds.

Real grasp datasets cannot be downloaded in the course, so it runs on this
generator.  A scene is a table seen by a pinhole camera, framed one of four
ways (``FRAMINGS``): 'table' (0.4-0.8 m above it, nearly straight down,
1-5 objects), 'oblique' (the same, tilted 15-45 deg), 'close' (1-2 objects
filling 10-40 % of the image) and 'far' (Cornell's oblique view from about
a metre); the default draws a mix, ``preset='cornell'`` another
(``PRESETS``).  The objects come from fourteen families (``FAMILIES``):
ten prisms (box, book, pen, plate, tape, bracket, t_tool, scissors, can,
wrench: unions of rectangles, discs and rings extruded to 1-8 cm) and four
curved ones (``CURVED``: bottle and marker lying on their side, bowl, mug
with a handle), height fields that are ray-marched.
Depth is exact from the geometry (tops, visible side walls and the table),
then made sensor-like; the RGB image is shaded (Lambertian plus highlights,
optional cast shadows) and textured, in a 'light' or 'dark' condition.
Grasp rectangles are computed from the shapes: the opening runs across a
graspable part (the chord of the footprint there, no wider than
``max_opening_m``), with a fixed jaw size.

Public functions
----------------
* :func:`render_scene` -- one sample dict (the course sample, plus extras);
* :func:`render_sequence` -- a camera sliding over one scene, frames at
  1 kHz or more, with RGB frames, depth and labels at a lower rate;
* :func:`render_event_sample` -- one sample with the DVS events of the
  window before its RGB frame: the moving camera's luminance frames (in the
  scene's light condition) fed to ``dvs.DVSEmulator``;
* :func:`render_event_sequence` -- a NeuroGrasp-style sequence, RGB frames
  at 30 Hz and every event between them;
* :func:`build` -- write a named set (tiny / small / full): scenes in the
  Cornell layout through ``cornell.save_sample``, event sequences in the
  NeuroGrasp layout through ``neurograsp.save_sequence``.

Conventions
-----------
Table frame: metres, table plane z = 0, z up; the camera is above the
origin at the start.  Camera frame: OpenCV (X right, Y down, Z forward).
Looking straight down, table x is image right and table y is image up.
Pixel centres are at integer coordinates (pixel ``[r, c]`` is at
x = c, y = r).  Grasps follow docs/conventions.md: ``[x, y, w, h, theta]`` with w the
opening along the closing direction, h the jaw size and theta the opening
direction counter-clockwise on screen in [-pi/2, pi/2).  See ``render``
for the ray-casting method and ``shapes`` for the geometry.

Modules (one idea each)
-----------------------
* ``scene`` -- the scene model (``Scene``, ``make_scene``) and ``render_scene``;
* ``shapes`` -- the object families' footprints and their line geometry;
* ``layout`` -- where the objects lie (drawn, or a designed ``layout``);
* ``labels`` -- grasp labels: measured on the shapes, projected to pixels;
* ``render`` -- camera, ray cast, textures and shading;
* ``sensor`` -- lens blur, image noise and the depth camera;
* ``motion`` -- the sliding camera and ``render_sequence``;
* ``events`` -- the DVS emulator on the moving camera:
  ``render_event_sample``, ``render_event_sequence``;
* ``builder`` and ``manifest`` -- ``build`` and the set's manifest.json
  (``manifest.is_complete``: ``"status": "complete"``);
* ``seeds`` and ``arguments`` -- the random streams and the argument checks.

Randomness: everything is drawn from ``numpy.random.SeedSequence(seed)``
streams, one per concern (layout, textures, grasps, sensor noise, light
condition, motion, the event emulator's seed), so the same seed gives
byte-identical output, and the 'light' and 'dark' renders of one seed show
the same scene.

Event windows: a sample's events are those with t0 <= t < t1, t1 the RGB
frame's time: half-open, as everywhere in course_lib (``events.slice_time``,
the encodings' t0/t1, ``neurograsp.load_sequence``).
"""

from course_lib.datasets.synthetic.arguments import FRAMINGS, PRESETS, SCENE_DEFAULTS, SHAPES
from course_lib.datasets.synthetic.builder import (BUILD_SIZES, MAX_SCENES, MAX_SEQUENCES, SEQUENCE_COUNTS,
                                                   SEQUENCE_EMULATOR, SEQUENCE_FRAMES, SEQUENCE_SEED_OFFSET, build,
                                                   check_build, sequence_folder)
from course_lib.datasets.synthetic.events import (EVENT_RATE_HZ, EVENT_SPEED_MM_S, EVENT_WARMUP_MS, EVENT_WINDOW_MS,
                                                  SEQUENCE_RGB_RATE_HZ, render_event_sample, render_event_sequence)
from course_lib.datasets.synthetic.labels import ANGLE_JITTER_RAD, FINGER_M
from course_lib.datasets.synthetic.layout import LAYOUT_SIZED
from course_lib.datasets.synthetic.motion import render_sequence
from course_lib.datasets.synthetic.scene import DARK_ALBEDO, F_DAVIS_PX, GENERATOR, VERSION, render_scene
from course_lib.datasets.synthetic.seeds import SEED_STRIDE, scene_seed
from course_lib.datasets.synthetic.shapes import CURVED, FAMILIES

__all__ = ["render_scene", "render_sequence", "render_event_sample", "render_event_sequence", "build", "FAMILIES",
           "CURVED", "FRAMINGS", "PRESETS", "SHAPES", "BUILD_SIZES", "SEQUENCE_COUNTS", "scene_seed"]

# also importable from here, as before the split into modules: sequence_folder, SCENE_DEFAULTS and the constants
_ALSO = (check_build, sequence_folder, SCENE_DEFAULTS, MAX_SCENES, MAX_SEQUENCES, SEQUENCE_EMULATOR, SEQUENCE_FRAMES,
         SEQUENCE_SEED_OFFSET, EVENT_RATE_HZ, EVENT_SPEED_MM_S, EVENT_WARMUP_MS, EVENT_WINDOW_MS, SEQUENCE_RGB_RATE_HZ,
         ANGLE_JITTER_RAD, FINGER_M, LAYOUT_SIZED, DARK_ALBEDO, F_DAVIS_PX, GENERATOR, VERSION, SEED_STRIDE)
