"""Where the objects of a synthetic scene lie on the table: drawn at random, or given as a layout.

``place`` draws the poses by rejection sampling so that every object is
wholly in view, apart or touching; ``check_layout``, ``layout_spec`` and
``layout_place`` serve render_scene's ``layout`` argument, a designed scene
for tests and teaching (given objects, sizes and poses).  Table frame:
metres, z up, the camera above the origin at the start.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from course_lib.datasets.synthetic import render, shapes
from course_lib.datasets.synthetic.arguments import check_number
from course_lib.datasets.synthetic.shapes import FAMILIES

__all__ = ["visible_region", "place", "LAYOUT_SIZED", "check_layout", "layout_spec", "layout_place"]


def visible_region(rays: render.Rays, C, z: float, inset_px: int):
    """Shapely polygon of the plane at height z seen within ``inset_px`` of the image border."""
    import shapely

    h, w = rays.z_table.shape
    i = min(inset_px, h // 4, w // 4)
    corners = rays.off[[i, i, h - 1 - i, h - 1 - i], [i, w - 1 - i, w - 1 - i, i]]
    return shapely.Polygon(np.asarray(C[:2]) + (1.0 - z / rays.height) * corners)


def place(specs, rays, C, touching: bool, rng, centred: bool = False) -> list[tuple[int, tuple[float, float, float],
                                                                                 object]]:
    """Poses on the table for the objects (largest first), by rejection sampling.

    Objects lie wholly inside the view: their footprint is inside the
    visible region both at the table (z = 0) and at their height (under an
    oblique view the two differ, and neither contains the other).  Positions
    are drawn over the bounds of the region at their height, or with
    ``centred`` over the middle of the image (the central 40 % of each side,
    Cornell-like framing).  Apart (``touching`` False) they keep
    6 mm from each other; touching, each new object is pushed against one
    already placed until the footprints meet or overlap by up to 4 mm (at
    most 10 % of the smaller footprint).  Objects that do not fit are left out.
    Returns (index into specs, pose (x, y, yaw), shapely footprint) per object.
    """
    from shapely import affinity, ops

    local = [shapes.footprint_polygon(s.prims) for s in specs]
    order = np.argsort([-g.area for g in local], kind="stable")
    placed = []
    for k in order:
        spec, geom0 = specs[k], local[k]
        region = visible_region(rays, C, spec.height_m, inset_px=6)
        floor = visible_region(rays, C, 0.0, inset_px=6)
        x0, y0, x1, y1 = region.bounds
        if centred:
            x0, y0, x1, y1 = _middle(rays, C, spec.height_m).bounds
        for attempt in range(40):
            x, y, yaw = rng.uniform(x0, x1), rng.uniform(y0, y1), rng.uniform(0, 2 * np.pi)
            c, s = np.cos(yaw), np.sin(yaw)
            geom = affinity.affine_transform(geom0, [c, -s, s, c, x, y])
            if touching and placed and attempt < 30:
                other = placed[rng.integers(len(placed))][2]
                p, q = ops.nearest_points(geom, other)
                gap = p.distance(q)
                if gap > 0:
                    push = (gap + rng.uniform(0.0, 0.004)) / gap
                    dx, dy = (q.x - p.x) * push, (q.y - p.y) * push
                    geom, x, y = affinity.translate(geom, dx, dy), x + dx, y + dy
            if not (region.contains(geom) and floor.contains(geom)):
                continue
            if touching:
                ok = all(geom.intersection(g).area <= 0.1 * min(geom.area, g.area) for _, _, g in placed)
            else:
                ok = all(geom.distance(g) >= 0.006 for _, _, g in placed)
            if ok:
                placed.append((int(k), (float(x), float(y), float(yaw)), geom))
                break
    if not placed:  # nothing fitted: the largest object, in the middle of the view
        placed.append((int(order[0]), (float(C[0]), float(C[1]), 0.0), affinity.translate(local[order[0]], C[0], C[1])))
    return placed


def _middle(rays: render.Rays, C, z: float):
    """The plane at height z seen in the central 40 % of each image side (a shapely polygon)."""
    import shapely

    h, w = rays.z_table.shape
    r0, r1, c0, c1 = int(0.3 * h), int(0.7 * h), int(0.3 * w), int(0.7 * w)
    corners = rays.off[[r0, r0, r1, r1], [c0, c1, c1, c0]]
    return shapely.Polygon(np.asarray(C[:2]) + (1.0 - z / rays.height) * corners)


LAYOUT_SIZED = ("box", "book", "pen")  # the families whose footprint a layout entry may size


def check_layout(layout) -> tuple[dict, ...] | None:
    """render_scene's ``layout`` as a tuple of plain dicts, or ValueError naming the bad entry."""
    if layout is None:
        return None
    if isinstance(layout, (dict, str)) or not hasattr(layout, "__iter__"):
        raise ValueError(f"layout: expected None or a list of dicts with 'family' and 'pose', got {layout!r}")
    out = []
    for i, entry in enumerate(layout):
        name = f"layout[{i}]"
        if not isinstance(entry, dict):
            raise ValueError(f"{name}: expected a dict with 'family' and 'pose', got {entry!r}")
        unknown = sorted(set(entry) - {"family", "pose", "height_m", "size_m"})
        if unknown:
            raise ValueError(f"{name}: unknown keys {unknown}; expected family, pose, height_m, size_m")
        family = entry.get("family")
        if family not in FAMILIES:
            raise ValueError(f"{name}['family']: expected one of {list(FAMILIES)}, got {family!r}")
        try:
            pose = np.asarray(entry.get("pose"), dtype=float)
        except (TypeError, ValueError):
            pose = np.zeros(0)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise ValueError(f"{name}['pose']: expected (x_m, y_m, yaw_rad), got {entry.get('pose')!r}")
        e = {"family": str(family), "pose": [float(v) for v in pose]}
        if entry.get("height_m") is not None:
            e["height_m"] = check_number(entry["height_m"], f"{name}['height_m']")
        if entry.get("size_m") is not None:
            if family not in LAYOUT_SIZED:
                raise ValueError(f"{name}['size_m']: only {list(LAYOUT_SIZED)} can be sized, not {family!r}")
            try:
                size = np.asarray(entry["size_m"], dtype=float)
            except (TypeError, ValueError):
                size = np.zeros(0)
            if size.shape != (2,) or not np.all(np.isfinite(size)) or np.any(size <= 0) or size[1] > size[0]:
                raise ValueError(f"{name}['size_m']: expected positive (length, width) metres with length >= width, "
                                 f"got {entry['size_m']!r}")
            e["size_m"] = [float(size[0]), float(size[1])]
        out.append(e)
    if not out:
        raise ValueError("layout: expected at least one object")
    return tuple(out)


def layout_spec(spec: shapes.ObjectSpec, entry: dict) -> shapes.ObjectSpec:
    """``spec`` with a layout entry's size and height; grasp proposals scale with the footprint."""
    prims, proposals, height = spec.prims, spec.proposals, spec.height_m
    if "size_m" in entry:
        length, width = entry["size_m"]
        if spec.family == "pen":
            p = spec.prims[0]  # the body's rect: 2a between the cap centres, 2b the diameter
            prims = shapes.capsule((-length / 2 + width / 2, 0), (length / 2 - width / 2, 0), width / 2)
            proposals = proposals * [length / (2 * p.a + 2 * p.b), 1.0, 1.0]
            height = width
        else:  # box and book: one rectangle, length along the object's x
            p = spec.prims[0]
            prims = [shapes.rect(0, 0, length, width)]
            proposals = proposals * [length / (2 * p.a), width / (2 * p.b), 1.0]
    height = entry.get("height_m", height)
    return dataclasses.replace(spec, prims=prims, proposals=proposals, height_m=float(height))


def layout_place(specs, layout, rays, C) -> list[tuple[int, tuple[float, float, float], object]]:
    """place's answer for a layout: each object at its given pose; ValueError if one is not wholly in view."""
    from shapely import affinity

    placed = []
    for i, (spec, entry) in enumerate(zip(specs, layout)):
        x, y, yaw = entry["pose"]
        c, s = np.cos(yaw), np.sin(yaw)
        geom = affinity.affine_transform(shapes.footprint_polygon(spec.prims), [c, -s, s, c, x, y])
        if not (visible_region(rays, C, spec.height_m, inset_px=0).contains(geom)
                and visible_region(rays, C, 0.0, inset_px=0).contains(geom)):
            raise ValueError(f"layout[{i}]['pose']: the {spec.family} at {entry['pose']} is not wholly in view")
        placed.append((i, (float(x), float(y), float(yaw)), geom))
    return placed
