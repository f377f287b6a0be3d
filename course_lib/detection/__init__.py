"""Shared detection parts: oriented anchors, box coding, matching, sampling, rotated NMS, rotated ROI align, losses.

The two learned detectors (:mod:`course_lib.rpn` and :mod:`course_lib.retina`) are assembled from these
modules; import the parts from their submodules (``course_lib.detection.anchors`` and so on).

One training step of an anchor-based detector, in the order the modules come:

==============  ==============================================================================
``anchors``     ``oriented_anchors(feature_hw, stride)``: (Hf * Wf * A, 5) rectangles, the paper's six
                angles x four scales per cell (``feature_size`` gives Hf, Wf)
``matching``    ``assign_targets(anchors, gts)``: label 1 / 0 / -1 per anchor by rotated IoU and an angle
                gate, and the matched gt
``sampling``    ``sample_labels(labels, rng=...)``: a balanced minibatch; the rest -1
``coding``      ``encode(gts[matched], anchors)``: the regression targets, eq. (4)-(5);
                ``decode(deltas, anchors)`` turns predictions back into rectangles
``losses``      ``detection_loss(logits, deltas, labels, targets)``: eq. (1)
``nms``         ``rotated_nms(boxes, scores)``: keep the best of overlapping rectangles
``roi_align``   ``rotated_roi_align(features, rois)``: features under rotated proposals (second stage)
==============  ==============================================================================

All rectangles are ``[x, y, w, h, theta]`` in image pixels and radians, the convention of
:mod:`course_lib.grasp`.  Where the paper leaves a number open, the module that uses it says what
GraspLab chose.
"""
