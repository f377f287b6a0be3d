"""The classical front end (Wang et al. 2016): table plane, objects, 3-D grasp pose.

From one RGB-D image, in three steps:

1. :func:`fit_plane_ransac` finds the table plane in the :func:`backproject`-ed points;
2. :func:`segment_objects` keeps what stands on the table and says which objects a
   gripper can take, and why not where it cannot;
3. :func:`grasp_pose_3d` turns a grasp rectangle into a gripper pose from the
   :func:`surface_normals`.

Everything here is numpy (and cv2); ``backend='open3d'`` in :func:`fit_plane_ransac`
is the optional peer, imported lazily.

One idea per file: ``geometry`` (back-projection, normals), ``ransac`` (the plane
fit, fast and step by step), ``heights`` (heights above the table, filled, and the
foreground), ``touching`` (touching objects told apart), ``objects`` (the pipeline
and graspability), ``pose`` (the 3-D grasp pose).  Depth follows one rule
everywhere (``course_lib.checks.check_depth``): finite, 0 <= d <= 10 m, 0.0 missing.
"""

from course_lib.segmentation.geometry import backproject, surface_normals
from course_lib.segmentation.ransac import fit_plane_ransac, ransac_iterations
from course_lib.segmentation.pose import GraspPose, grasp_pose_3d
from course_lib.segmentation.objects import Segment, segment_objects

__all__ = [
    "backproject",
    "surface_normals",
    "fit_plane_ransac",
    "ransac_iterations",
    "GraspPose",
    "grasp_pose_3d",
    "Segment",
    "segment_objects",
]
