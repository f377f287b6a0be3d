"""Grasp labels of a synthetic scene: measured on the shapes in the table frame, then projected to pixels.

Each object family proposes candidate grasps (a point and an opening
direction, ``shapes.make_object``); ``grasps_3d`` measures the chord of the
footprint through each, sizes the opening from it, drops grasps whose
fingers would land on an object, and sorts the rest into positives and
negatives ('too_wide', 'wrong_angle', 'off_object').  ``project_grasps``
turns them into the course's pixel rectangles ``[x, y, w, h, theta]`` for one
camera pose, keeping those whose centre pixel shows their object.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from course_lib.datasets.synthetic import render, shapes
from course_lib.grasp import normalize_angle

__all__ = ["Grasps3D", "grasps_3d", "project_grasps", "finger_collision", "FINGER_M", "ANGLE_JITTER_RAD"]

FINGER_M = 0.01  # finger thickness: the space beside the opening that must be free of objects
ANGLE_JITTER_RAD = np.radians(8.0)  # positives are not all exactly square to their part


@dataclass
class Grasps3D:
    """Grasps in the table frame: centre (N, 3) with z the surface height, angle (N,) of the
    opening direction, opening width_m (N,), object id (N,) and kind (N,) str."""

    centre: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    angle: np.ndarray = field(default_factory=lambda: np.zeros(0))
    width_m: np.ndarray = field(default_factory=lambda: np.zeros(0))
    obj: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    kind: np.ndarray = field(default_factory=lambda: np.zeros(0, "<U12"))

    @staticmethod
    def concat(parts: list["Grasps3D"]) -> "Grasps3D":
        if not parts:
            return Grasps3D()
        return Grasps3D(*(np.concatenate([getattr(p, f) for p in parts]) for f in
                          ("centre", "angle", "width_m", "obj", "kind")))


def finger_collision(objects, cx, cy, dx, dy, half_open, jaw_m) -> np.ndarray:
    """True where a finger (FINGER_M thick, jaw_m wide) beside the opening would sit on an object.

    The fingers' inner faces are ``half_open`` from the centre (cx, cy) along
    the opening direction (dx, dy); each finger is tested along three lines
    across the jaw (its middle and both edges).  Arguments broadcast to (N,).
    """
    cx, cy, dx, dy, ho = np.broadcast_arrays(*(np.atleast_1d(np.asarray(v, float))
                                               for v in (cx, cy, dx, dy, half_open)))
    n = cx.shape[0]
    off = np.repeat([-jaw_m / 2, 0.0, jaw_m / 2], n)  # the three lines of every grasp, stacked
    ox, oy = np.tile(cx, 3) - off * np.tile(dy, 3), np.tile(cy, 3) + off * np.tile(dx, 3)
    ldx, ldy, lho = np.tile(dx, 3), np.tile(dy, 3), np.tile(ho, 3)
    reach = lho + FINGER_M
    hit = np.zeros(3 * n, bool)
    for ob in objects:
        x0, y0, x1, y1 = shapes.prims_bounds(ob.prims)
        near = (ox + reach > x0) & (ox - reach < x1) & (oy + reach > y0) & (oy - reach < y1)
        if not near.any():
            continue
        sho = lho[near]
        out = np.zeros(sho.shape, bool)
        for p in ob.prims:
            for lo, hi, _, _ in shapes.line_intervals(p, ox[near], oy[near], ldx[near], ldy[near]):
                # the two finger zones [ho, ho + F] and [-ho - F, -ho]
                out |= np.maximum(lo, sho) <= np.minimum(hi, sho + FINGER_M)
                out |= np.maximum(lo, -sho - FINGER_M) <= np.minimum(hi, -sho)
        hit[near] |= out
    return hit.reshape(3, n).any(axis=0)


def grasps_3d(objects, rng, max_opening_m, jaw_m, margin_m) -> tuple[Grasps3D, Grasps3D]:
    """Positive and negative grasps in the table frame.

    For each proposal of each object (a point and an opening direction, with
    a little angle jitter) the chord of the footprint through the point is
    measured; the grasp is centred on it and opens ``margin_m`` beyond each
    side.  It is dropped if a finger would land on any object; otherwise it
    is positive if its opening, the chord plus ``2 margin_m``, is at most
    ``max_opening_m`` (so no positive opens wider than the gripper can),
    and a 'too_wide' negative if not.  Then each object gets up to two 'wrong_angle'
    negatives (a positive turned by 45-90 deg, kept only where the part no
    longer fits the opening), an 'off_object' one on the table beside it,
    and a 'too_wide' one if it has none yet.  All random draws are made
    first, object by object, so they do not depend on which grasps survive.
    """
    draws = [_draw(ob, rng) for ob in objects]
    cand = [_chords(ob, dr) for ob, dr in zip(objects, draws)]
    off = [_off_object(ob, dr) for ob, dr in zip(objects, draws)]
    per_object, off_collides = _collisions(objects, cand, off, margin_m, jaw_m)
    all_prims = [p for ob in objects for p in ob.prims]
    pos, neg = [], []
    for k, (ob, dr) in enumerate(zip(objects, draws)):
        ob_pos, ob_neg = _label_object(ob, dr, cand[k], per_object[k], max_opening_m, margin_m)
        pos.append(ob_pos)
        neg.extend(ob_neg)
        # off the object: on the table beside it, clear of every object
        ox, oy, a, w = off[k]
        if not shapes.inside(all_prims, ox, oy) and not off_collides[k]:
            neg.append(Grasps3D(np.array([[ox, oy, 0.0]]), np.array([a]), np.array([w]), np.array([0]),
                                np.array(["off_object"])))
    return Grasps3D.concat(pos), Grasps3D.concat(neg)


def _draw(ob, rng) -> dict:
    """Every random draw of one object's labels (made before any test, so they do not depend on the outcome)."""
    n = len(ob.spec.proposals)
    return dict(
        jitter=rng.uniform(-ANGLE_JITTER_RAD, ANGLE_JITTER_RAD, n),
        order=rng.random(n),  # which positives get turned
        turn=rng.uniform(np.pi / 4, np.pi / 2, n) * rng.choice([-1.0, 1.0], n),
        wide=rng.uniform(1.2, 1.6), wide_pick=rng.random(),
        off=rng.uniform([0.0, 0.01, -np.pi, 0.03], [2 * np.pi, 0.04, np.pi, 0.07]),  # phi, gap, angle, width
    )


def _chords(ob, dr):
    """The chord of each proposal of ``ob`` through its own footprint: (cx, cy, angle, width, ok) arrays,
    (cx, cy) the chord's middle (table frame), ok False where the line misses the footprint."""
    (px, py, yaw), prop = ob.pose, ob.spec.proposals
    c, s = np.cos(yaw), np.sin(yaw)
    angle = prop[:, 2] + yaw + dr["jitter"]
    cx, cy = px + c * prop[:, 0] - s * prop[:, 1], py + s * prop[:, 0] + c * prop[:, 1]
    dx, dy = np.cos(angle), np.sin(angle)
    lo, hi = shapes.chord(ob.prims, cx, cy, dx, dy)
    ok = np.isfinite(lo)
    lo, hi = np.where(ok, lo, 0.0), np.where(ok, hi, 0.0)
    return cx + (lo + hi) / 2 * dx, cy + (lo + hi) / 2 * dy, angle, hi - lo, ok


def _off_object(ob, dr) -> tuple:
    """The off-object candidate of ``ob``: (x, y, angle, width) on the table just beyond its bounding circle."""
    x0, y0, x1, y1 = shapes.prims_bounds(ob.prims)
    phi, gap, a, w = dr["off"]
    dist = np.hypot(x1 - x0, y1 - y0) / 2 + gap
    return (x0 + x1) / 2 + dist * np.cos(phi), (y0 + y1) / 2 + dist * np.sin(phi), a, w


def _collisions(objects, cand, off, margin_m, jaw_m):
    """One finger-collision test for every candidate: (a bool array per object, one bool per off-object one)."""
    mx = np.concatenate([c[0] for c in cand] + [[o[0] for o in off]])
    my = np.concatenate([c[1] for c in cand] + [[o[1] for o in off]])
    ang = np.concatenate([c[2] for c in cand] + [[o[2] for o in off]])
    half = np.concatenate([c[3] / 2 + margin_m for c in cand] + [[o[3] / 2 for o in off]])
    collides = finger_collision(objects, mx, my, np.cos(ang), np.sin(ang), half, jaw_m)
    splits = np.cumsum([len(c[0]) for c in cand])
    return np.split(collides[:splits[-1]], splits[:-1]), collides[splits[-1]:]


def _label_object(ob, dr, cand, collides, max_opening_m, margin_m) -> tuple[Grasps3D, list[Grasps3D]]:
    """One object's positives, and its 'too_wide' and 'wrong_angle' negatives in that order."""
    h = ob.spec.height_m
    cx, cy, angle, width, ok = cand
    # the surface height at each proposal: the family's own (a bottle's neck is below its body), else the top's
    grasp_z = getattr(ob.spec, "grasp_z", None)
    z = np.full(len(cx), h) if grasp_z is None else np.broadcast_to(np.asarray(grasp_z, float), (len(cx),))
    ok = ok & ~collides
    # the gripper opens to the chord plus the margin on each side; that whole opening must fit (issue 10:
    # testing the chord alone let 7 % of positives open up to 9 cm on an 8 cm gripper)
    fits = ok & (width + 2 * margin_m <= max_opening_m)
    wide = ok & ~fits
    pos, neg = [], []
    for sel, kind, bucket in ((fits, "positive", pos), (wide, "too_wide", neg)):
        n = int(sel.sum())
        bucket.append(Grasps3D(np.c_[cx[sel], cy[sel], z[sel]], angle[sel], width[sel] + 2 * margin_m,
                               np.full(n, ob.id), np.full(n, kind)))
    ob_pos = pos[-1]

    # wrong angle: turn a positive; keep it only if the part no longer fits between the fingers
    picks = np.flatnonzero(fits)[np.argsort(dr["order"][fits], kind="stable")][:2]
    if len(picks):
        a2 = angle[picks] + dr["turn"][picks]
        l2, h2 = shapes.chord(ob.prims, cx[picks], cy[picks], np.cos(a2), np.sin(a2))
        w2 = width[picks] + 2 * margin_m
        bad = np.isfinite(l2) & (np.maximum(-l2, h2) > w2 / 2 - margin_m / 2)
        n = int(bad.sum())
        neg.append(Grasps3D(np.c_[cx[picks][bad], cy[picks][bad], z[picks][bad]], a2[bad], w2[bad],
                            np.full(n, ob.id), np.full(n, "wrong_angle")))

    # too wide: if the shape gave none, an opening wider than the gripper can open, on the object
    if not wide.any():
        if len(ob_pos.angle):
            j = int(dr["wide_pick"] * len(ob_pos.angle))
            centre, a = ob_pos.centre[j], ob_pos.angle[j]
        else:
            centre, a = np.array([ob.pose[0], ob.pose[1], h]), ob.pose[2]
        if shapes.inside(ob.prims, centre[0], centre[1]):
            neg.append(Grasps3D(centre[None], np.array([a]), np.array([max_opening_m * dr["wide"]]),
                                np.array([ob.id]), np.array(["too_wide"])))
    return ob_pos, neg


def project_grasps(g: Grasps3D, K, Rot, C, jaw_m, owner) -> tuple[np.ndarray, np.ndarray]:
    """Pixel rectangles (M, 5) of the 3-D grasps whose centre pixel shows their object.

    The opening's two ends and the jaw's two ends are projected from the
    grasp's surface height; w and h are the projected lengths and theta the
    projected opening direction.  Returns the rectangles and the indices of
    the kept grasps.  An off-object grasp (obj 0) is kept where its centre
    shows the table.
    """
    n = len(g.angle)
    if n == 0:
        return np.zeros((0, 5)), np.zeros(0, np.int64)
    d = np.c_[np.cos(g.angle), np.sin(g.angle), np.zeros(n)]
    p = np.c_[-np.sin(g.angle), np.cos(g.angle), np.zeros(n)]
    hw, hj = (g.width_m / 2)[:, None], jaw_m / 2
    pts = np.concatenate([g.centre, g.centre - hw * d, g.centre + hw * d, g.centre - hj * p, g.centre + hj * p])
    uv, _ = render.project(K, Rot, C, pts)
    c, p0, p1, j0, j1 = uv.reshape(5, n, 2)
    e = p1 - p0
    rects = np.c_[c, np.hypot(*e.T), np.hypot(*(j1 - j0).T), normalize_angle(np.arctan2(-e[:, 1], e[:, 0]))]
    h, w = owner.shape
    ix, iy = np.rint(c[:, 0]).astype(np.int64), np.rint(c[:, 1]).astype(np.int64)
    inside = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h)
    shows = np.zeros(n, bool)
    shows[inside] = owner[iy[inside], ix[inside]] == g.obj[inside]
    keep = np.flatnonzero(shows)
    return rects[keep], keep
