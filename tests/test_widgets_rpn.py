"""Tests for the anchor explorer of notebook 06 (course_lib.widgets.AnchorExplorer).

The widget is driven the way a student drives it, by setting a control's
``.value``; the test reads ``.image.value`` (PNG bytes), ``.report.value``
(HTML) and ``.anchors`` (the library's numbers), never an Output widget.
"""

from __future__ import annotations

import io
import re

import ipywidgets as W
import numpy as np
import pytest
from PIL import Image

from course_lib.detection.anchors import ANGLES, SCALES
from course_lib.views import rpn as V
from course_lib.widgets import AnchorExplorer, anchor_explorer

GT = np.array([[100.0, 60.0, 14.0, 9.0, 0.4]])  # in cell (12, 7) of the stride-8 map


def _sample():
    rgb = np.zeros((120, 160, 3), np.uint8)
    rgb[:, :, 2] = np.linspace(0, 120, 160, dtype=np.uint8)[None, :]
    return {"rgb": rgb, "grasps": GT.copy()}


def _png(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


def _per_location(app) -> int:
    return int(re.search(r'class="per-location">(\d+)<', app.report.value).group(1))


def test_structure_and_initial_state():
    app = anchor_explorer(_sample())
    assert isinstance(app, AnchorExplorer) and isinstance(app, W.VBox)
    assert isinstance(app.scales, W.Dropdown) and isinstance(app.angles, W.Dropdown)
    assert isinstance(app.x, W.IntSlider) and isinstance(app.y, W.IntSlider)
    assert isinstance(app.image, W.Image) and isinstance(app.report, W.HTML)
    assert [v for _, v in app.scales.options] == list(V.SCALE_SETS.values())
    assert [v for _, v in app.angles.options] == list(V.ANGLE_SETS.values())
    assert app.scales.value == SCALES and app.angles.value == tuple(ANGLES)
    # 120 x 160 at stride 8: a 15 x 20 map; it starts on the cell under the grasp
    assert (app.x.max, app.y.max) == (19, 14) and app.position == (12, 7)
    assert len(app.anchors) == 24 == _per_location(app)
    np.testing.assert_allclose(app.anchors[:, :2], [[100.0, 60.0]] * 24)
    assert _png(app.image.value).shape[2] == 3


def test_scale_set_changes_the_image_report_and_anchors():
    app = anchor_explorer(_sample())
    before = app.image.value
    app.scales.value = (8, 16, 32)
    assert app.image.value != before and _per_location(app) == 18 and len(app.anchors) == 18
    assert sorted({round(float(np.sqrt(w * h)), 3) for w, h in app.anchors[:, 2:4]}) == [12.0, 24.0, 48.0]
    app.scales.value = (4, 8, 16)
    assert sorted({round(float(np.sqrt(w * h)), 3) for w, h in app.anchors[:, 2:4]}) == [6.0, 12.0, 24.0]


def test_angle_set_changes_the_image_and_anchors():
    app = anchor_explorer(_sample())
    before = app.image.value
    app.angles.value = V.ANGLE_SETS[list(V.ANGLE_SETS)[-1]]  # one angle: 0 deg
    assert app.image.value != before and _per_location(app) == 4
    assert np.allclose(app.anchors[:, 4], 0.0)


def test_position_sliders_move_the_anchors():
    app = anchor_explorer(_sample())
    before = app.image.value
    app.x.value = 0
    assert app.image.value != before
    np.testing.assert_allclose(app.anchors[:, :2], [[4.0, 60.0]] * 24)
    before = app.image.value
    app.y.value = 14
    assert app.image.value != before and 'class="centre">(4, 116)<' in app.report.value


def test_factory_arguments():
    app = anchor_explorer(_sample()["rgb"], scales="(4, 8, 16)", angles=V.ANGLE_SETS[list(V.ANGLE_SETS)[1]],
                          position=(1, 2))
    assert app.scales.value == (4, 8, 16) and len(app.angles.value) == 3 and app.position == (1, 2)
    assert _per_location(app) == 9


@pytest.mark.parametrize("kwargs, word", [({"scales": (2, 4)}, "scales"), ({"angles": (0.3,)}, "angles"),
                                          ({"position": (20, 0)}, "position")])
def test_factory_bad_input(kwargs, word):
    with pytest.raises(ValueError, match=word):
        anchor_explorer(_sample(), **kwargs)
