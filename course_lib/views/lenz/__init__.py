"""Seeing the Lenz detector work: the pictures and reports of notebook 05 (imports torch).

Every function here is pure: numpy arrays (and a detector or score
function) in, a uint8 RGB image, numbers or ``(png_bytes, html)`` out, the
inputs left alone.  The widgets in :mod:`course_lib.widgets` make one call
into one of them per change.  Three files, one idea each:

* :mod:`~course_lib.views.lenz.inputs`: what the network reads and
  learned: :func:`patch_channels_view`, :func:`whitening_view` (with
  :func:`visible_fractions`, :func:`mask_scale_factors`,
  :func:`grasp_scale_factors`), :func:`filters_view`;
* :mod:`~course_lib.views.lenz.search`: how it searches:
  :func:`score_heatmap`, :func:`heatmap_view`, :func:`heatmap_strip`,
  :func:`segment_classes`, :func:`cascade_view`, :func:`closed_loop_views`,
  :func:`evaluations_html`, and the answer, :func:`final_view`;
* :mod:`~course_lib.views.lenz.drawing`: the colours and text strips both use.

Every public name of the two is importable from here
(``from course_lib.views import lenz as views; views.final_view(...)``).
"""

from course_lib.views.lenz.drawing import CAPTION_SCALE, ELITE_COLOR, MASKED_COLORS, MEAN_COLOR, diverging_rgb, score_rgb
from course_lib.views.lenz.inputs import *  # noqa: F401,F403
from course_lib.views.lenz.inputs import __all__ as _inputs
from course_lib.views.lenz.search import *  # noqa: F401,F403
from course_lib.views.lenz.search import __all__ as _search

__all__ = ["MASKED_COLORS", "ELITE_COLOR", "MEAN_COLOR", "CAPTION_SCALE", "diverging_rgb", "score_rgb",
           *_inputs, *_search]
