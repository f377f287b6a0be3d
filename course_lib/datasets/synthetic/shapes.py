"""Object shapes for the synthetic scenes (part of ``datasets.synthetic``).

An object is a vertical prism: a footprint in the table plane, extruded from
the table (z = 0) up to ``height_m``.  The footprint is a union of
primitives, all in metres:

* ``rect``: centre (cx, cy), unit axis (ux, uy), half-length ``a`` along the
  axis and half-width ``b`` across it;
* ``disc``: centre and radius ``a``;
* ``annulus``: centre, outer radius ``a`` and inner radius ``b``.

A capsule (pen, handle) is a rect plus two discs.  Every question the
renderer and the grasp labeller ask is the same one, "where does the line
``o + s * d`` run inside this primitive?", answered analytically and
vectorised over many lines by :func:`line_intervals`.  The camera ray cast,
the cast shadows and the grasp widths (chords) all use it.

Curved objects (bottle, marker, bowl, mug) are height fields: their top
surface is ``z = f(x, y)`` over the footprint, solid below it.  ``f`` is the
upper envelope of a few :class:`Piece` s, each a height profile over one
primitive: a ``cylinder`` lying along a rect (z = axis + sqrt(r^2 - v^2), v
across the rect), a ``bowl`` (a spherical inside and a rounded rim over a
disc), a ``cup`` (an open cylinder: flat inside bottom, flat rim) and an
``arch`` (a mug handle: an elliptic arch along a rect, round across it).
``surface_height`` evaluates f; ``render.cast`` ray-marches it.  Their
``prims`` are what the labeller and the placement see (a bowl's or mug's
rim is an annulus), and ``height_m`` is their highest point.

Each family builder draws one object in its own frame (origin near the
middle, metres) and proposes candidate grasps ``(x, y, angle)``; the labeller
in ``synthetic.labels`` measures the real chord of each and keeps or rejects it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

__all__ = [
    "Prim",
    "ObjectSpec",
    "FAMILIES",
    "make_object",
    "transform_prims",
    "line_intervals",
    "first_entry",
    "any_hit",
    "chord",
    "inside",
    "prims_bounds",
    "footprint_polygon",
    "rect",
    "disc",
    "annulus",
    "capsule",
    "part_index",
    "hsv",
    "Piece",
    "surface_height",
    "transform_pieces",
    "CURVED",
]

_TINY = 1e-12


class Prim(NamedTuple):
    """One footprint primitive (see the module docstring); ``part`` picks its colour."""

    kind: str
    cx: float
    cy: float
    ux: float = 1.0
    uy: float = 0.0
    a: float = 0.0
    b: float = 0.0
    part: int = 0


def rect(cx, cy, length, width, angle=0.0, part=0) -> Prim:
    """A rectangle of ``length`` along direction ``angle`` (radians) and ``width`` across it."""
    return Prim("rect", float(cx), float(cy), float(np.cos(angle)), float(np.sin(angle)), length / 2, width / 2, part)


def disc(cx, cy, radius, part=0) -> Prim:
    return Prim("disc", float(cx), float(cy), 1.0, 0.0, float(radius), 0.0, part)


def annulus(cx, cy, outer, inner, part=0) -> Prim:
    if not 0 < inner < outer:
        raise ValueError(f"annulus: need 0 < inner < outer, got inner={inner}, outer={outer}")
    return Prim("annulus", float(cx), float(cy), 1.0, 0.0, float(outer), float(inner), part)


def capsule(p, q, radius, part=0) -> list[Prim]:
    """A stadium from point p to point q (the segment) with ``radius``: one rect and two discs."""
    p, q = np.asarray(p, float), np.asarray(q, float)
    m, v = (p + q) / 2, q - p
    return [
        rect(m[0], m[1], np.hypot(*v), 2 * radius, np.arctan2(v[1], v[0]), part),
        disc(p[0], p[1], radius, part),
        disc(q[0], q[1], radius, part),
    ]


def transform_prims(prims: list[Prim], x: float, y: float, yaw: float) -> list[Prim]:
    """Primitives moved from the object frame to the table by the pose (x, y, yaw)."""
    c, s = np.cos(yaw), np.sin(yaw)
    out = []
    for p in prims:
        cx, cy = x + c * p.cx - s * p.cy, y + s * p.cx + c * p.cy
        ux, uy = c * p.ux - s * p.uy, s * p.ux + c * p.uy
        out.append(p._replace(cx=float(cx), cy=float(cy), ux=float(ux), uy=float(uy)))
    return out


class Piece(NamedTuple):
    """One height profile of a curved object's top surface over the primitive ``prim`` (see the module docstring).

    cylinder: z0 the axis height, the radius is prim.b; bowl: z0 the inside
    bottom, r the inner (rim) radius, h the rim height (rim width prim.a - r,
    rounded); cup: the same with a flat bottom and a flat rim; arch: z0 the
    height at the far end (u = +prim.a), h at the near end (u = -prim.a),
    rounded across with radius prim.b.
    """

    kind: str
    prim: Prim
    z0: float = 0.0
    r: float = 0.0
    h: float = 0.0


def transform_pieces(pieces, x: float, y: float, yaw: float) -> list[Piece]:
    """Pieces moved from the object frame to the table by the pose (x, y, yaw)."""
    return [pc._replace(prim=transform_prims([pc.prim], x, y, yaw)[0]) for pc in pieces]


def surface_height(pieces, x, y) -> np.ndarray:
    """The top surface z = f(x, y) of a curved object (float64, broadcast of x and y); -inf off its footprint."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    out = np.full(np.broadcast(x, y).shape, -np.inf)
    with np.errstate(invalid="ignore"):
        for pc in pieces:
            p = pc.prim
            rx, ry = x - p.cx, y - p.cy
            if pc.kind in ("cylinder", "arch"):
                u, v = rx * p.ux + ry * p.uy, -rx * p.uy + ry * p.ux
                ok = (np.abs(u) <= p.a) & (np.abs(v) <= p.b)
                across = np.sqrt(np.maximum(p.b * p.b - v * v, 0.0))
                if pc.kind == "cylinder":
                    z = pc.z0 + across
                else:  # an elliptic arch from h at u = -a down to z0 at u = +a, round across
                    t = np.clip((u + p.a) / (2 * p.a), 0.0, 1.0)
                    z = pc.z0 + (pc.h - pc.z0) * np.sqrt(1.0 - t * t) - p.b + across
            else:  # bowl, cup: over a disc of radius prim.a, inner radius r
                rr = np.sqrt(rx * rx + ry * ry)
                ok = rr <= p.a
                inner = rr <= pc.r
                if pc.kind == "bowl":
                    hw = (p.a - pc.r) / 2  # the rim: a half-round of the rim's half-width, top at h
                    z_rim = pc.h - hw + np.sqrt(np.maximum(hw * hw - (rr - pc.r - hw) ** 2, 0.0))
                    depth = pc.h - hw - pc.z0  # a spherical inside from the bottom (0, z0) to the rim's foot
                    rho = (pc.r * pc.r + depth * depth) / (2 * depth)
                    z_in = pc.z0 + rho - np.sqrt(np.maximum(rho * rho - rr * rr, 0.0))
                else:
                    z_in, z_rim = np.full(rr.shape, pc.z0), np.full(rr.shape, pc.h)
                z = np.where(inner, z_in, z_rim)
            out = np.where(ok, np.maximum(out, z), out)
    return out


def prims_bounds(prims: list[Prim]) -> tuple[float, float, float, float]:
    """Axis-aligned bounds (xmin, ymin, xmax, ymax) of the union of primitives."""
    lo, hi = [], []
    for p in prims:
        if p.kind == "rect":
            ex = abs(p.ux) * p.a + abs(p.uy) * p.b
            ey = abs(p.uy) * p.a + abs(p.ux) * p.b
        else:
            ex = ey = p.a
        lo.append((p.cx - ex, p.cy - ey))
        hi.append((p.cx + ex, p.cy + ey))
    lo, hi = np.min(lo, axis=0), np.max(hi, axis=0)
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def inside(prims: list[Prim], x, y) -> np.ndarray:
    """Boolean array: is the point (x, y) inside the union of ``prims``?  Broadcasts x and y."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    out = np.zeros(np.broadcast(x, y).shape, bool)
    for p in prims:
        rx, ry = x - p.cx, y - p.cy
        if p.kind == "rect":
            out |= (np.abs(rx * p.ux + ry * p.uy) <= p.a) & (np.abs(-rx * p.uy + ry * p.ux) <= p.b)
        else:
            r2 = rx * rx + ry * ry
            hit = r2 <= p.a * p.a
            if p.kind == "annulus":
                hit &= r2 >= p.b * p.b
            out |= hit
    return out


def part_index(prims: list[Prim], x, y) -> np.ndarray:
    """The ``part`` of the last primitive containing (x, y), or -1 outside (int array)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    out = np.full(np.broadcast(x, y).shape, -1, np.int64)
    for p in prims:
        out[inside([p], x, y)] = p.part
    return out


# --------------------------------------------------------------------------
# lines against primitives


def _disc_interval(cx, cy, radius, ox, oy, dx, dy):
    rx, ry = ox - cx, oy - cy
    a = np.maximum(dx * dx + dy * dy, _TINY * _TINY)
    b = rx * dx + ry * dy
    c = rx * rx + ry * ry - radius * radius
    disc = b * b - a * c
    ok = disc >= 0
    sq = np.sqrt(np.where(ok, disc, 0.0))
    lo = np.where(ok, (-b - sq) / a, np.inf)
    hi = np.where(ok, (-b + sq) / a, -np.inf)
    return lo, hi, rx, ry


def line_intervals(p: Prim, ox, oy, dx, dy) -> list[tuple]:
    """Where the lines ``(ox, oy) + s * (dx, dy)`` run inside primitive ``p``.

    ox, oy, dx, dy: arrays (or scalars) that broadcast to one shape (N,),
    in metres.  Returns a list of 1 or 2 intervals ``(lo, hi, nx, ny)``, each
    an array of that shape: the parameter range ``lo <= s <= hi`` inside the
    primitive (empty where lo > hi) and the outward unit normal of the
    boundary at ``s = lo`` (the wall a ray meets when it enters there).

    >>> lo, hi, nx, ny = line_intervals(disc(0, 0, 1), -2.0, 0.0, 1.0, 0.0)[0]
    >>> float(lo), float(hi), float(nx)
    (1.0, 3.0, -1.0)
    """
    with np.errstate(all="ignore"):
        if p.kind == "rect":
            rx, ry = ox - p.cx, oy - p.cy
            o1, d1 = rx * p.ux + ry * p.uy, dx * p.ux + dy * p.uy
            o2, d2 = -rx * p.uy + ry * p.ux, -dx * p.uy + dy * p.ux
            d1 = np.where(np.abs(d1) < _TINY, _TINY, d1)
            d2 = np.where(np.abs(d2) < _TINY, _TINY, d2)
            ta, tb = (-p.a - o1) / d1, (p.a - o1) / d1
            tc, td = (-p.b - o2) / d2, (p.b - o2) / d2
            lo1, hi1 = np.minimum(ta, tb), np.maximum(ta, tb)
            lo2, hi2 = np.minimum(tc, td), np.maximum(tc, td)
            lo, hi = np.maximum(lo1, lo2), np.minimum(hi1, hi2)
            first = lo1 >= lo2  # entered through a face across the axis
            s1, s2 = -np.sign(d1), -np.sign(d2)
            nx = np.where(first, s1 * p.ux, -s2 * p.uy)
            ny = np.where(first, s1 * p.uy, s2 * p.ux)
            return [(lo, hi, nx, ny)]
        lo, hi, rx, ry = _disc_interval(p.cx, p.cy, p.a, ox, oy, dx, dy)
        nx, ny = (rx + lo * dx) / p.a, (ry + lo * dy) / p.a
        if p.kind == "disc":
            return [(lo, hi, nx, ny)]
        # annulus: the outer disc minus the hole, i.e. [lo, blo] and [bhi, hi]
        blo, bhi, _, _ = _disc_interval(p.cx, p.cy, p.b, ox, oy, dx, dy)
        hole = blo <= bhi
        first = (lo, np.where(hole, np.minimum(blo, hi), hi), nx, ny)
        inx, iny = -(rx + bhi * dx) / p.b, -(ry + bhi * dy) / p.b  # the hole's wall faces its centre
        second = (np.where(hole, bhi, np.inf), np.where(hole, hi, -np.inf), inx, iny)
        return [first, second]


def first_entry(prims: list[Prim], ox, oy, dx, dy, s_min, s_max):
    """First parameter in [s_min, s_max] at which the lines are inside the union.

    Returns ``(s, top, nx, ny)``: s is inf where the segment misses every
    primitive; top is True where the segment starts inside (s == s_min), and
    (nx, ny) is the outward wall normal where it enters through a wall.
    s_min and s_max broadcast with the lines.
    """
    shape = np.broadcast(ox, oy, dx, dy).shape
    best = np.full(shape, np.inf)
    top = np.zeros(shape, bool)
    bx, by = np.zeros(shape), np.zeros(shape)
    for p in prims:
        for lo, hi, nx, ny in line_intervals(p, ox, oy, dx, dy):
            s = np.maximum(lo, s_min)
            s = np.where(s <= np.minimum(hi, s_max), s, np.inf)
            better = s < best
            best = np.where(better, s, best)
            top = np.where(better, lo <= s_min, top)
            bx, by = np.where(better, nx, bx), np.where(better, ny, by)
    return best, top, bx, by


def any_hit(prims: list[Prim], ox, oy, dx, dy, s_min, s_max) -> np.ndarray:
    """Boolean array: does the segment s in [s_min, s_max] touch the union?"""
    shape = np.broadcast(ox, oy, dx, dy, s_min, s_max).shape
    out = np.zeros(shape, bool)
    for p in prims:
        for lo, hi, _, _ in line_intervals(p, ox, oy, dx, dy):
            out |= np.maximum(lo, s_min) <= np.minimum(hi, s_max)
    return out


def chord(prims: list[Prim], ox, oy, dx, dy, tol: float = 1e-9):
    """The stretch of each line through the union that contains s = 0.

    The lines are ``(ox, oy) + s * (dx, dy)`` with unit (dx, dy).  Returns
    ``(lo, hi)`` arrays: the union's connected run of s around 0 (lo <= 0 <=
    hi), or NaN where the point s = 0 is outside every primitive.
    """
    ivs = [iv[:2] for p in prims for iv in line_intervals(p, ox, oy, dx, dy)]
    los = np.array([np.broadcast_to(lo, np.broadcast(ox, oy, dx, dy).shape) for lo, _ in ivs])
    his = np.array([np.broadcast_to(hi, los.shape[1:]) for _, hi in ivs])
    valid = los <= his
    seed = valid & (los <= 0) & (his >= 0)
    cur_lo = np.where(seed, los, np.inf).min(axis=0)
    cur_hi = np.where(seed, his, -np.inf).max(axis=0)
    for _ in range(len(ivs)):  # grow through overlapping intervals until stable
        touch = valid & (los <= cur_hi + tol) & (his >= cur_lo - tol)
        new_lo = np.minimum(cur_lo, np.where(touch, los, np.inf).min(axis=0))
        new_hi = np.maximum(cur_hi, np.where(touch, his, -np.inf).max(axis=0))
        if np.array_equal(new_lo, cur_lo) and np.array_equal(new_hi, cur_hi):
            break
        cur_lo, cur_hi = new_lo, new_hi
    found = seed.any(axis=0)
    return np.where(found, cur_lo, np.nan), np.where(found, cur_hi, np.nan)


def footprint_polygon(prims: list[Prim], segments: int = 24):
    """The footprint as a shapely geometry (discs as ``segments``-gons), for placing objects."""
    import shapely

    t = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    parts = []
    for p in prims:
        if p.kind == "rect":
            u, v = np.array([p.ux, p.uy]), np.array([-p.uy, p.ux])
            corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [p.a, p.b]
            xy = np.array([p.cx, p.cy]) + corners[:, :1] * u + corners[:, 1:] * v
        else:  # the hole of an annulus does not matter for placement
            xy = np.c_[p.cx + p.a * np.cos(t), p.cy + p.a * np.sin(t)]
        parts.append(shapely.Polygon(xy))
    return parts[0] if len(parts) == 1 else shapely.union_all(parts)


# --------------------------------------------------------------------------
# families


@dataclass
class ObjectSpec:
    """One object in its own frame, before it is placed.

    prims: footprint primitives (metres); height_m: extrusion height;
    proposals: (P, 3) candidate grasps ``[x, y, angle]`` in the object frame
    (angle of the opening direction, radians); colors: (n_parts, 3) albedo in
    [0, 1], linear (colour 1, where there is one, also decorates: a pen's
    cap, a book's title band, a plate's rim); wall_color: (3,) albedo of the
    side walls or None (then the walls take the top's texture, a little
    darker); pattern: the texture recipe, one of ``render.PATTERNS``;
    shiny: a specular surface that loses depth readings; surface: None (a
    prism) or the :class:`Piece` s of a curved object's top surface (then
    height_m is its highest point).
    """

    family: str
    prims: list[Prim]
    height_m: float
    proposals: np.ndarray
    colors: np.ndarray
    pattern: str = "plain"
    wall_color: np.ndarray | None = None
    shiny: bool = False
    surface: tuple | None = None


def hsv(h, s, v) -> np.ndarray:
    """RGB in [0, 1] from hue (turns), saturation and value."""
    k = (np.array([5.0, 3.0, 1.0]) + h * 6.0) % 6.0
    return v - v * s * np.clip(np.minimum(k, 4.0 - k), 0.0, 1.0)


def _color(rng, kind: str) -> np.ndarray:
    """A family-typical albedo."""
    if kind == "bright":
        return hsv(rng.random(), rng.uniform(0.5, 0.95), rng.uniform(0.45, 0.95))
    if kind == "any":
        if rng.random() < 0.15:
            return np.full(3, rng.uniform(0.04, 0.12))  # black: loses depth readings
        return hsv(rng.random(), rng.uniform(0.1, 0.9), rng.uniform(0.25, 0.95))
    if kind == "cardboard":
        return hsv(rng.uniform(0.06, 0.11), rng.uniform(0.35, 0.6), rng.uniform(0.45, 0.75))
    if kind == "metal":
        return np.full(3, rng.uniform(0.45, 0.75)) * np.array([1.0, 1.0, rng.uniform(1.0, 1.08)])
    if kind == "pale":
        return hsv(rng.random(), rng.uniform(0.0, 0.25), rng.uniform(0.8, 0.97))
    if kind == "dark":
        return hsv(rng.random(), rng.uniform(0.0, 0.6), rng.uniform(0.05, 0.25))
    raise ValueError(f"kind: unknown colour kind {kind!r}")


def _along(length, n, start=None, stop=None) -> np.ndarray:
    """n positions spread evenly over [start, stop] (default the middle 70 % of length)."""
    start = -0.35 * length if start is None else start
    stop = 0.35 * length if stop is None else stop
    return np.linspace(start, stop, n)


def _props(x, y, angle) -> np.ndarray:
    x, y, angle = np.broadcast_arrays(np.asarray(x, float), np.asarray(y, float), np.asarray(angle, float))
    return np.stack([x.ravel(), y.ravel(), angle.ravel()], axis=1)


def _box(rng) -> ObjectSpec:
    length, width = rng.uniform(0.07, 0.20), rng.uniform(0.035, 0.10)
    length, width = max(length, width), min(length, width)
    n = int(np.clip(round(length / 0.03), 2, 6))
    across = _props(_along(length, n), 0.0, np.pi / 2)
    lengthwise = _props(0.0, _along(width, 2, -0.2 * width, 0.2 * width), 0.0)
    return ObjectSpec("box", [rect(0, 0, length, width)], rng.uniform(0.03, 0.08),
                      np.concatenate([across, lengthwise]),
                      _color(rng, "cardboard" if rng.random() < 0.6 else "any")[None],
                      pattern="cardboard")


def _book(rng) -> ObjectSpec:
    length, width = rng.uniform(0.11, 0.19), rng.uniform(0.055, 0.11)
    n = int(np.clip(round(length / 0.03), 2, 5))
    across = _props(_along(length, n), 0.0, np.pi / 2)
    lengthwise = _props(0.0, 0.0, 0.0)
    pages = hsv(rng.uniform(0.1, 0.15), rng.uniform(0.05, 0.2), rng.uniform(0.8, 0.95))
    return ObjectSpec("book", [rect(0, 0, length, width)], rng.uniform(0.012, 0.04),
                      np.concatenate([across, lengthwise]), np.stack([_color(rng, "any"), _color(rng, "pale")]),
                      pattern="cover", wall_color=pages)


def _pen(rng) -> ObjectSpec:
    length, radius = rng.uniform(0.10, 0.16), rng.uniform(0.005, 0.009)
    n = int(np.clip(round(length / 0.025), 3, 6))
    body = _color(rng, "bright" if rng.random() < 0.7 else "dark")
    across = _props(_along(length, n, -0.4 * length, 0.25 * length), 0.0, np.pi / 2)
    lengthwise = _props(0.0, 0.0, 0.0)
    return ObjectSpec("pen", capsule((-length / 2 + radius, 0), (length / 2 - radius, 0), radius), 2 * radius,
                      np.concatenate([across, lengthwise]), np.stack([body, _color(rng, "bright")]),
                      pattern="cap", shiny=rng.random() < 0.4)


def _plate(rng) -> ObjectSpec:
    radius = rng.uniform(0.025, 0.07)
    angles = np.linspace(0, np.pi, 6, endpoint=False) + rng.uniform(0, np.pi / 6)
    return ObjectSpec("plate", [disc(0, 0, radius)], rng.uniform(0.01, 0.02), _props(0.0, 0.0, angles),
                      np.stack([_color(rng, "pale"), _color(rng, "bright")]), pattern="rim")


def _tape(rng) -> ObjectSpec:
    outer = rng.uniform(0.028, 0.05)
    inner = outer - rng.uniform(0.008, min(0.02, outer - 0.015))
    mid = (outer + inner) / 2
    angles = np.linspace(0, 2 * np.pi, 8, endpoint=False) + rng.uniform(0, np.pi / 4)
    rim = _props(mid * np.cos(angles), mid * np.sin(angles), angles)  # radial, across the rim
    kind = rng.choice(["cardboard", "dark", "bright", "pale"])
    return ObjectSpec("tape", [annulus(0, 0, outer, inner)], rng.uniform(0.02, 0.05), rim,
                      np.stack([_color(rng, str(kind)), _color(rng, "cardboard")]), pattern="spiral",
                      shiny=rng.random() < 0.3)


def _bracket(rng) -> ObjectSpec:
    la, lb = rng.uniform(0.06, 0.14), rng.uniform(0.05, 0.12)
    wa, wb = rng.uniform(0.015, 0.035), rng.uniform(0.015, 0.035)
    # corner at the origin; arm A along +x, arm B along +y
    prims = [rect(la / 2, wa / 2, la, wa), rect(wb / 2, lb / 2, lb, wb, np.pi / 2)]
    na, nb = int(np.clip(round(la / 0.025), 2, 5)), int(np.clip(round(lb / 0.025), 2, 5))
    arm_a = _props(_along(la, na, 0.3 * la, 0.9 * la), wa / 2, np.pi / 2)
    arm_b = _props(wb / 2, _along(lb, nb, 0.3 * lb, 0.9 * lb), 0.0)
    wide = _props(la / 2, wa / 2, 0.0)
    metal = rng.random() < 0.6
    return ObjectSpec("bracket", prims, rng.uniform(0.01, 0.03), np.concatenate([arm_a, arm_b, wide]),
                      _color(rng, "metal" if metal else "bright")[None], pattern="brushed" if metal else "plain",
                      shiny=metal and rng.random() < 0.7)


def _t_tool(rng) -> ObjectSpec:
    lh, wh = rng.uniform(0.08, 0.15), rng.uniform(0.015, 0.03)  # handle along x
    lt, wt = rng.uniform(0.05, 0.10), rng.uniform(0.015, 0.03)  # head along y at x = lh
    prims = [rect(lh / 2, 0, lh, wh, 0.0, part=0), rect(lh + wt / 2, 0, lt, wt, np.pi / 2, part=1)]
    nh = int(np.clip(round(lh / 0.025), 2, 5))
    handle = _props(_along(lh, nh, 0.1 * lh, 0.75 * lh), 0.0, np.pi / 2)
    head = _props(lh + wt / 2, [-0.35 * lt, 0.35 * lt], 0.0)
    wide = _props(lh / 2, 0.0, 0.0)
    return ObjectSpec("t_tool", prims, rng.uniform(0.015, 0.03), np.concatenate([handle, head, wide]),
                      np.stack([_color(rng, "any"), _color(rng, "metal")]), pattern="plain",
                      shiny=rng.random() < 0.3)


def _scissors(rng) -> ObjectSpec:
    blade = rng.uniform(0.06, 0.09)
    ro = rng.uniform(0.012, 0.018)
    ri = ro - rng.uniform(0.004, 0.006)
    sep = ro + rng.uniform(0.001, 0.004)  # loop centres at y = +-sep
    back = rng.uniform(0.03, 0.045)  # loop centres at x = -back
    rb = rng.uniform(0.003, 0.005)
    prims = (capsule((0, 0.002), (blade, -0.0005), rb, part=1) + capsule((0, -0.002), (blade, 0.0005), rb, part=1)
             + capsule((0, 0), (-back + ro * 0.7, sep), 0.003, part=0)
             + capsule((0, 0), (-back + ro * 0.7, -sep), 0.003, part=0)
             + [annulus(-back, sep, ro, ri, part=0), annulus(-back, -sep, ro, ri, part=0)])
    blades = _props(_along(blade, 3, 0.25 * blade, 0.75 * blade), 0.0, np.pi / 2)
    mid = (ro + ri) / 2
    a = np.array([0.55, 0.75, 0.95]) * np.pi  # radial, on the outer side of the +y loop; mirrored for -y
    loops = np.concatenate([_props(-back + mid * np.cos(a), sep + mid * np.sin(a), a),
                            _props(-back + mid * np.cos(a), -sep - mid * np.sin(a), -a)])
    wide = _props(-back, 0.0, np.pi / 2)
    return ObjectSpec("scissors", prims, rng.uniform(0.01, 0.015), np.concatenate([blades, loops, wide]),
                      np.stack([_color(rng, "bright"), _color(rng, "metal")]), pattern="plain",
                      shiny=rng.random() < 0.5)


def _can(rng) -> ObjectSpec:
    radius = rng.uniform(0.025, 0.042)
    angles = np.linspace(0, np.pi, 5, endpoint=False) + rng.uniform(0, np.pi / 5)
    return ObjectSpec("can", [disc(0, 0, radius)], rng.uniform(0.05, 0.08), _props(0.0, 0.0, angles),
                      np.stack([_color(rng, "metal"), _color(rng, "bright")]), pattern="lid",
                      wall_color=_color(rng, "any"), shiny=rng.random() < 0.6)


def _wrench(rng) -> ObjectSpec:
    length, rh = rng.uniform(0.10, 0.17), rng.uniform(0.006, 0.01)
    ro = rng.uniform(0.014, 0.02)
    ri = ro - rng.uniform(0.005, 0.008)
    prims = capsule((ro * 0.8, 0), (length, 0), rh) + [annulus(0, 0, ro, ri)]
    n = int(np.clip(round(length / 0.03), 2, 5))
    handle = _props(_along(length, n, 0.35 * length, 0.9 * length), 0.0, np.pi / 2)
    mid = (ro + ri) / 2
    a = np.linspace(0.5, 1.5, 4) * np.pi  # the side of the ring away from the handle
    ring = _props(mid * np.cos(a), mid * np.sin(a), a)
    metal = rng.random() < 0.75
    wide = _props(length / 2, 0, 0.0)
    return ObjectSpec("wrench", prims, rng.uniform(0.01, 0.016), np.concatenate([handle, ring, wide]),
                      _color(rng, "metal" if metal else "dark")[None], pattern="brushed", shiny=metal)


def _bottle(rng) -> ObjectSpec:
    """A bottle lying on its side: a body cylinder and a thinner neck on the same axis (along x)."""
    radius, body = rng.uniform(0.022, 0.038), rng.uniform(0.11, 0.18)
    neck_r, neck = radius * rng.uniform(0.35, 0.5), rng.uniform(0.03, 0.05)
    x0 = -(body + neck) / 2
    body_p = rect(x0 + body / 2, 0, body, 2 * radius, part=0)
    neck_p = rect(x0 + body + neck / 2, 0, neck, 2 * neck_r, part=1)
    n = int(np.clip(round(body / 0.035), 2, 5))
    across = _props(_along(body, n, x0 + 0.15 * body, x0 + 0.85 * body), 0.0, np.pi / 2)
    at_neck = _props(x0 + body + neck / 2, 0.0, np.pi / 2)
    lengthwise = _props(x0 + body / 2, 0.0, 0.0)
    glass = rng.random() < 0.5
    return ObjectSpec("bottle", [body_p, neck_p], 2 * radius, np.concatenate([across, at_neck, lengthwise]),
                      np.stack([_color(rng, "pale" if glass else "bright"), _color(rng, "bright")]), pattern="plain",
                      shiny=glass, surface=(Piece("cylinder", body_p, radius), Piece("cylinder", neck_p, radius)))


def _marker(rng) -> ObjectSpec:
    """A marker lying on its side: one cylinder along x, the cap coloured."""
    length, radius = rng.uniform(0.11, 0.15), rng.uniform(0.007, 0.011)
    body = rect(0, 0, length, 2 * radius)
    n = int(np.clip(round(length / 0.025), 3, 6))
    across = _props(_along(length, n, -0.4 * length, 0.3 * length), 0.0, np.pi / 2)
    lengthwise = _props(0.0, 0.0, 0.0)
    return ObjectSpec("marker", [body], 2 * radius, np.concatenate([across, lengthwise]),
                      np.stack([_color(rng, "bright" if rng.random() < 0.7 else "pale"), _color(rng, "bright")]),
                      pattern="cap", shiny=rng.random() < 0.3, surface=(Piece("cylinder", body, radius),))


def _bowl(rng) -> ObjectSpec:
    """A bowl: a concave spherical inside and a rounded rim; grasped radially across the rim."""
    outer, rim = rng.uniform(0.05, 0.075), rng.uniform(0.004, 0.007)
    height, bottom = rng.uniform(0.04, 0.065), rng.uniform(0.005, 0.01)
    inner = outer - rim
    angles = np.linspace(0, 2 * np.pi, 8, endpoint=False) + rng.uniform(0, np.pi / 4)
    mid = (outer + inner) / 2
    rim_props = _props(mid * np.cos(angles), mid * np.sin(angles), angles)
    return ObjectSpec("bowl", [annulus(0, 0, outer, inner)], height, rim_props,
                      np.stack([_color(rng, "pale" if rng.random() < 0.5 else "any"), _color(rng, "bright")]),
                      pattern="plain", shiny=rng.random() < 0.3,
                      surface=(Piece("bowl", disc(0, 0, outer), bottom, inner, height),))


def _mug(rng) -> ObjectSpec:
    """A mug standing up: an open cylinder (flat inside bottom, flat rim) and a handle arch along +x."""
    outer, wall = rng.uniform(0.032, 0.042), rng.uniform(0.004, 0.006)
    height, bottom = rng.uniform(0.075, 0.1), rng.uniform(0.006, 0.01)
    reach, hw = rng.uniform(0.02, 0.03), rng.uniform(0.004, 0.006)
    inner = outer - wall
    handle = rect(outer - 0.002 + reach / 2, 0, reach + 0.002, 2 * hw, part=1)
    mid = (outer + inner) / 2
    a = np.linspace(0.6, 1.4, 4) * np.pi  # radial across the rim, on the side away from the handle
    rim_props = _props(mid * np.cos(a), mid * np.sin(a), a)
    at_handle = _props(outer + reach / 2, 0.0, np.pi / 2)
    body = _color(rng, "any")
    return ObjectSpec("mug", [annulus(0, 0, outer, inner), handle], height, np.concatenate([rim_props, at_handle]),
                      np.stack([body, body * 0.9]), pattern="plain", shiny=rng.random() < 0.3,
                      surface=(Piece("cup", disc(0, 0, outer), bottom, inner, height),
                               Piece("arch", handle, 0.45 * height, 0.0, 0.85 * height)))


FAMILY_BUILDERS: dict[str, Callable[[np.random.Generator], ObjectSpec]] = {
    "box": _box,
    "book": _book,
    "pen": _pen,
    "plate": _plate,
    "tape": _tape,
    "bracket": _bracket,
    "t_tool": _t_tool,
    "scissors": _scissors,
    "can": _can,
    "wrench": _wrench,
    "bottle": _bottle,  # the curved families (height fields) come last, so the older class ids stay
    "marker": _marker,
    "bowl": _bowl,
    "mug": _mug,
}
FAMILIES: tuple[str, ...] = tuple(FAMILY_BUILDERS)
CURVED: tuple[str, ...] = ("bottle", "marker", "bowl", "mug")


def make_object(family: str, rng: np.random.Generator) -> ObjectSpec:
    """Draw one object of ``family`` (one of ``FAMILIES``) in its own frame."""
    try:
        builder = FAMILY_BUILDERS[family]
    except KeyError:
        raise ValueError(f"families: unknown family {family!r}; choose from {list(FAMILIES)}") from None
    return builder(rng)
