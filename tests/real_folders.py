"""Tiny fake Jacquard and Cornell folders with the real file layouts (test helpers, no tests here).

Jacquard: ``<root>/<model_id>/<n>_<model_id>_{RGB.png, perfect_depth.tiff, stereo_depth.tiff, mask.png,
grasps.txt}``, grasps ``x;y;theta_deg;opening;jaw`` (theta clockwise on screen).  Cornell: ``<root>/01/pcdXXXX
{r.png, .txt (PCD v.7 ascii, x y z mm, rgb, index), cpos.txt, cneg.txt, d.tiff (GG-CNN's range)}`` and
``<root>/z.txt`` (``<image> <object> <description>``), no meta.json or mask, as a real copy has.
Each scene is a bar on a flat table seen from straight above, with ground-truth grasps across the bar.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import tifffile

PCD_HEADER = ("# .PCD v.7 - Point Cloud Data file format\nFIELDS x y z rgb index\nSIZE 4 4 4 4 4\nTYPE F F F F U\n"
              "COUNT 1 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA ascii\n")


def bar_scene(shape, angle_deg: float, length: float, width: float, table_m=0.8, top_m=0.75):
    """(rgb, Z depth, mask, grasps (N, 5) across the bar) for a bar at the image centre, its long axis at
    ``angle_deg`` (counter-clockwise on screen)."""
    H, W = shape
    cx, cy = (W - 1) / 2, (H - 1) / 2
    v, u = np.mgrid[0:H, 0:W]
    a = np.radians(angle_deg)
    along = (u - cx) * np.cos(a) - (v - cy) * np.sin(a)
    across = (u - cx) * np.sin(a) + (v - cy) * np.cos(a)
    mask = (np.abs(along) <= length / 2) & (np.abs(across) <= width / 2)
    rgb = np.full((H, W, 3), 200, np.uint8)
    rgb[mask] = (180, 30, 30)
    depth = np.where(mask, top_m, table_m).astype(np.float64)
    theta = a + np.pi / 2  # the opening closes across the bar
    grasps = np.array([[cx + t * np.cos(a), cy - t * np.sin(a), width * 1.3, width * 0.6, theta]
                       for t in np.linspace(-length / 4, length / 4, 5)])
    grasps[:, 4] = (grasps[:, 4] + np.pi / 2) % np.pi - np.pi / 2
    return rgb, depth, mask, grasps


def write_jacquard(root: Path, n_models: int = 2, per_model: int = 2, shape=(256, 256)) -> list[Path]:
    """A Jacquard folder; returns the scene prefixes."""
    prefixes = []
    for m in range(n_models):
        model = f"{m:02d}a1b2c3d4"
        for n in range(per_model):
            prefix = root / model / f"{n}_{model}"
            prefix.parent.mkdir(parents=True, exist_ok=True)
            rgb, depth, mask, g = bar_scene(shape, 30.0 * (m + n), 0.4 * shape[1], 0.1 * shape[1])
            cv2.imwrite(f"{prefix}_RGB.png", rgb[..., ::-1])
            tifffile.imwrite(f"{prefix}_perfect_depth.tiff", depth.astype(np.float32))
            stereo = depth.astype(np.float32)
            stereo[:3, :3] = -1
            tifffile.imwrite(f"{prefix}_stereo_depth.tiff", stereo)
            cv2.imwrite(f"{prefix}_mask.png", mask.astype(np.uint8) * 255)
            lines = [f"{x:.3f};{y:.3f};{-np.degrees(t):.3f};{w:.3f};{h:.3f}\n" for x, y, w, h, t in g]
            Path(f"{prefix}_grasps.txt").write_text("".join(lines))
            prefixes.append(prefix)
    return prefixes


def cornell_corners(g) -> str:
    from course_lib.grasp import to_corners

    return "".join(f"{x:.3f} {y:.3f}\n" for c in to_corners(g) for x, y in c)


def write_cornell(root: Path, n: int = 6, shape=(48, 64), K=None, objects=(1, 1, 2, 2, 3, 3)) -> np.ndarray:
    """A real-layout Cornell folder of ``n`` images (index 100 ...), point clouds made through ``K``; returns K."""
    H, W = shape
    if K is None:
        K = np.array([[70.0, 0, 31.5], [0, 70.0, 23.5], [0, 0, 1]])
    folder = root / "01"
    folder.mkdir(parents=True, exist_ok=True)
    v, u = np.mgrid[0:H, 0:W]
    zlines = []
    for i in range(n):
        idx = 100 + i
        rgb, Z, mask, g = bar_scene(shape, 20.0 * i, 0.45 * W, 0.12 * W)
        x = (u - K[0, 2]) / K[0, 0] * Z
        y = (v - K[1, 2]) / K[1, 1] * Z
        stem = folder / f"pcd{idx:04d}"
        cv2.imwrite(f"{stem}r.png", rgb[..., ::-1])
        pts = np.stack([x, y, Z], -1).reshape(-1, 3) * 1000.0
        body = "".join(f"{p[0]!r} {p[1]!r} {p[2]!r} 4.2e+06 {k}\n" for k, p in enumerate(pts.tolist()))
        Path(f"{stem}.txt").write_text(PCD_HEADER.format(n=len(pts)) + body)
        tifffile.imwrite(f"{stem}d.tiff", np.sqrt(x**2 + y**2 + Z**2).astype(np.float32))
        Path(f"{stem}cpos.txt").write_text(cornell_corners(g))
        Path(f"{stem}cneg.txt").write_text(cornell_corners(g[:1] + [0, 0, 0, 0, 0.8]))
        zlines.append(f"{idx} {objects[i % len(objects)]} bar number {objects[i % len(objects)]}\n")
    (root / "z.txt").write_text("".join(zlines))
    return K
