"""Shared detection parts: oriented anchors, box coding, matching, sampling, rotated NMS, rotated ROI align, losses.

The two learned detectors (:mod:`course_lib.rpn` and :mod:`course_lib.retina`) are assembled from these
modules; import the parts from their submodules (``course_lib.detection.anchors`` and so on).
"""
