"""Camera, ray cast, textures and shading of the synthetic scenes (part of ``datasets.synthetic``).

Frames
------
*Table frame* (metres): the table is the plane z = 0, z up, x and y on the
table.  *Camera frame*: X right, Y down, Z forward (the optical axis), as in
OpenCV; ``X_cam = R @ (X_table - C)`` with C the camera centre.  Looking
straight down, R = diag(1, -1, -1): table x runs to the right of the image and
table y up it.

Method
------
Prisms.  Most objects are vertical prisms (footprint extruded from z = 0 to
their height), so a pixel's ray, followed down from the camera, is a straight
segment *in the table plane* parametrised by lambda in [0, 1] (0 at the camera,
1 where the ray meets the table) with height ``H * (1 - lambda)``.  The ray
enters object k's prism at the first lambda >= 1 - h_k / H at which that 2-D
segment is inside the footprint: at exactly 1 - h_k / H it hits the top face,
later it hits a side wall.  ``shapes.first_entry`` answers this analytically
for all pixels of the object's bounding box at once; the nearest hit over all
objects wins (a z-buffer on lambda), so occlusion and "the taller surface wins
where footprints overlap" come out exactly.  Camera depth is ``lambda * Z_table``
because depth is linear along the ray.  Cast shadows use the same test along
the ray towards the light.

Curved objects (``shapes.Piece`` height fields: a lying cylinder, a bowl, a
mug) are ray-marched, only for the pixels of their bounding box whose ray
enters their column (``first_entry`` on the pieces' primitives): from that
entry to where the ray leaves the column or meets the table, even steps
(MARCH_STEP_M apart along the table, at least 3 and at most MARCH_STEPS;
a ray straight down needs no more, f being constant along it) find the
first sample at or below the surface z = f(x, y), then BISECT_STEPS
bisections and a linear interpolation in the last bracket refine it.  A ray that is already below the surface
where it enters the column hits a vertical wall there (the solid below the
height field).  The normal is (-df/dx, -df/dy, 1), normalised, from central
differences of f; where f jumps (a mug's inner wall) it comes out nearly
horizontal, a wall.  A sample step can jump a feature thinner than about
MARCH_STEP_M along the table (or hmax / MARCH_STEPS), the price of the speed.
Their cast shadows march the light ray the same way.  Textures are looked up (bilinear, ``cv2.remap``)
at each pixel's table or object coordinates, so they are made once per scene.
The sensor (lens blur, noise, depth camera) is in ``sensor``.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from course_lib.datasets.synthetic import shapes

__all__ = [
    "tilt_rotation",
    "intrinsics",
    "project",
    "Rays",
    "pixel_rays",
    "Placed",
    "View",
    "cast",
    "Texture",
    "smooth_noise",
    "table_texture",
    "object_texture",
    "Lighting",
    "shade",
    "PATTERNS",
    "TABLE_PATTERNS",
]

PATTERNS = ("plain", "cardboard", "cover", "cap", "rim", "spiral", "lid", "brushed")
TABLE_PATTERNS = ("wood", "speckle", "mat", "plain")
MARCH_STEP_M, MARCH_STEPS, BISECT_STEPS = 0.003, 24, 7  # ray-marching of curved objects (module docstring)
FD_STEP_M = 3e-4  # central-difference step of the curved surfaces' normals
WALL_DARKENING = 0.92  # a wall with no colour of its own: the top's texture, a little darker
SPECULAR, SHININESS = 0.5, 40  # Blinn-Phong highlight of shiny objects


# --------------------------------------------------------------------------
# camera


def tilt_rotation(tilt_deg: float, axis_deg: float) -> np.ndarray:
    """World-to-camera rotation of a camera looking down, tilted by ``tilt_deg``.

    The tilt turns the camera about the axis at ``axis_deg`` in its own image
    plane.  Returns a 3x3 float64 rotation.

    >>> tilt_rotation(0.0, 0.0)
    array([[ 1.,  0.,  0.],
           [ 0., -1.,  0.],
           [ 0.,  0., -1.]])
    """
    down = np.diag([1.0, -1.0, -1.0])
    t, a = np.radians(tilt_deg), np.radians(axis_deg)
    k = np.array([np.cos(a), np.sin(a), 0.0])
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    rot = np.eye(3) + np.sin(t) * kx + (1 - np.cos(t)) * kx @ kx  # Rodrigues
    return rot @ down


def intrinsics(shape: tuple[int, int], f_px: float) -> np.ndarray:
    """3x3 float64 K with fx = fy = f_px and the principal point at the image centre.

    Pixel centres are at integer coordinates, so the centre is ((W-1)/2, (H-1)/2).
    """
    h, w = shape
    return np.array([[f_px, 0.0, (w - 1) / 2], [0.0, f_px, (h - 1) / 2], [0.0, 0.0, 1.0]])


def project(K: np.ndarray, R: np.ndarray, C: np.ndarray, points) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) and camera depths (N,) of table-frame points (N, 3)."""
    pc = (np.asarray(points, float) - C) @ R.T
    z = pc[:, 2]
    uv = np.stack([K[0, 0] * pc[:, 0] / z + K[0, 2], K[1, 1] * pc[:, 1] / z + K[1, 2]], axis=1)
    return uv, z


@dataclass
class Rays:
    """Per-pixel rays of a camera at height ``height`` with rotation R.

    z_table: (H, W) camera depth where each ray meets the table; off: (H, W, 2)
    table-plane offset from the camera's foot to that point.  They do not
    change while the camera translates parallel to the table.
    """

    z_table: np.ndarray
    off: np.ndarray
    height: float

    @property
    def off32(self) -> tuple[np.ndarray, np.ndarray]:
        """The two components of ``off`` as float32 (cached), for texture look-ups."""
        if getattr(self, "_off32", None) is None:
            self._off32 = (self.off[..., 0].astype(np.float32), self.off[..., 1].astype(np.float32))
        return self._off32


def pixel_rays(K: np.ndarray, R: np.ndarray, height: float, shape: tuple[int, int]) -> Rays:
    """The rays of every pixel of an (H, W) camera with intrinsics K, rotation R, at ``height`` m."""
    h, w = shape
    a = (np.arange(w, dtype=float) - K[0, 2]) / K[0, 0]  # camera-frame ray (a, b, 1) per pixel
    b = (np.arange(h, dtype=float) - K[1, 2]) / K[1, 1]
    # the ray in the table frame, R.T @ (a, b, 1), one component at a time
    rw = [R[0, i] * a[None, :] + R[1, i] * b[:, None] + R[2, i] for i in range(3)]
    if np.any(rw[2] >= 0):
        raise ValueError("tilt_deg: the camera is tilted so far that some rays miss the table")
    z_table = -height / rw[2]
    return Rays(z_table, np.stack([rw[0] * z_table, rw[1] * z_table], axis=-1), float(height))


# --------------------------------------------------------------------------
# ray cast


@dataclass
class Placed:
    """An object on the table: id, height, footprint in the table frame, pose, texture.

    pieces: a curved object's surface pieces in the table frame
    (``shapes.transform_pieces`` of ``spec.surface``), None for a prism.
    """

    id: int
    spec: shapes.ObjectSpec
    prims: list
    pose: tuple[float, float, float]
    texture: "Texture | None" = None
    pieces: list | None = None


def _pixel_box(K, R, C, shape, points) -> tuple[int, int, int, int] | None:
    """Clipped pixel bounds (y0, y1, x0, x1) around the projections of table-frame points."""
    uv, z = project(K, R, C, points)
    if np.any(z <= 0):
        return 0, shape[0], 0, shape[1]
    x0, y0 = np.floor(uv.min(axis=0)).astype(int) - 1
    x1, y1 = np.ceil(uv.max(axis=0)).astype(int) + 2
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, shape[1]), min(y1, shape[0])
    if x0 >= x1 or y0 >= y1:
        return None
    return y0, y1, x0, x1


def _box_corners(prims, z_top, shift=(0.0, 0.0)) -> np.ndarray:
    x0, y0, x1, y1 = shapes.prims_bounds(prims)
    xy = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    top = np.c_[xy, np.full(4, z_top)]
    bottom = np.c_[xy + np.asarray(shift), np.zeros(4)]
    return np.concatenate([top, bottom])


@dataclass
class View:
    """What each pixel sees: owner id (0 table), ray parameter, wall flag and normal.

    On prisms (nx, ny) is the wall's normal where ``wall`` (the tops and the
    table face straight up); where ``curved`` (a curved object's pixels) the
    unit normal is (nx, ny, nz) (``normal`` gives all three everywhere).
    """

    owner: np.ndarray  # (H, W) uint16
    lam: np.ndarray  # (H, W) float64, 1.0 on the table
    wall: np.ndarray  # (H, W) bool
    nx: np.ndarray  # (H, W) float64
    ny: np.ndarray
    C: np.ndarray  # (3,) camera centre
    rays: Rays
    boxes: dict  # object id -> pixel bounds (y0, y1, x0, x1) its ray cast covered
    curved: np.ndarray | None = None  # (H, W) bool
    nz: np.ndarray | None = None  # (H, W) float64, used where curved

    def normal(self) -> np.ndarray:
        """(H, W, 3) float64 unit surface normal, table frame (z up)."""
        up = ~self.wall
        nx, ny = np.where(up, 0.0, self.nx), np.where(up, 0.0, self.ny)
        nz = up.astype(float)
        if self.curved is not None:
            nx, ny, nz = (np.where(self.curved, a, b) for a, b in ((self.nx, nx), (self.ny, ny), (self.nz, nz)))
        return np.stack([nx, ny, nz], axis=-1)

    @property
    def depth(self) -> np.ndarray:
        """(H, W) float32 noise-free camera depth, metres."""
        return (self.lam * self.rays.z_table).astype(np.float32)

    def points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Table-frame (x, y, z) float32 of the surface each pixel sees (cached)."""
        if getattr(self, "_points", None) is None:
            lam = self.lam.astype(np.float32)
            ox, oy = self.rays.off32
            self._points = (np.float32(self.C[0]) + lam * ox, np.float32(self.C[1]) + lam * oy,
                            np.float32(self.rays.height) * (1.0 - lam))
        return self._points


def _column_exit(prims, ox, oy, dx, dy) -> np.ndarray:
    """The last parameter at which the lines are inside any of ``prims`` (a bound on leaving their column)."""
    out = np.full(np.broadcast(ox, oy, dx, dy).shape, -np.inf)
    for p in prims:
        for lo, hi, _, _ in shapes.line_intervals(p, ox, oy, dx, dy):
            out = np.where(lo <= hi, np.maximum(out, hi), out)
    return out


def march_surface(pieces, C, height: float, dx, dy, s_in, s_out):
    """First hit of the rays ``C + s * (dx, dy, -height)`` with a height field, s in [s_in, s_out] (P,) each.

    Returns (s, hit, at_entry): s (P,) the hit parameter (inf where none),
    at_entry where the ray is already under the surface at s_in (a wall).
    Even samples about MARCH_STEP_M apart along the table (3..MARCH_STEPS),
    then BISECT_STEPS bisections.
    """
    span = float(np.max(np.hypot(dx, dy) * (s_out - s_in), initial=0.0))
    t = np.linspace(0.0, 1.0, int(np.clip(np.ceil(span / MARCH_STEP_M), 2, MARCH_STEPS - 1)) + 1)
    s = s_in[:, None] + (s_out - s_in)[:, None] * t[None, :]
    s[:, 0] = s_in + 1e-9  # just inside the column
    below = height * (1.0 - s) <= shapes.surface_height(pieces, C[0] + s * dx[:, None], C[1] + s * dy[:, None])
    hit = below.any(axis=1)
    k = np.argmax(below, axis=1)
    rows = np.arange(len(k))
    at_entry = hit & (k == 0)
    lo, hi = s[rows, np.maximum(k - 1, 0)], s[rows, k]

    def gap(t):  # ray height above the surface (> 0 above; -inf off the footprint reads as +inf)
        return height * (1.0 - t) - shapes.surface_height(pieces, C[0] + t * dx, C[1] + t * dy)

    g_lo, g_hi = gap(lo), gap(hi)
    for _ in range(BISECT_STEPS):
        mid = 0.5 * (lo + hi)
        g = gap(mid)
        under = g <= 0
        hi, lo = np.where(under, mid, hi), np.where(under, lo, mid)
        g_hi, g_lo = np.where(under, g, g_hi), np.where(under, g_lo, g)
    # the crossing by linear interpolation inside the last bracket (exact on a smooth surface to second order;
    # at a wall, where the gap jumps, a point inside the bracket)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(np.isfinite(g_lo) & (g_lo - g_hi > 0), g_lo / (g_lo - g_hi), 1.0)
    out = np.where(at_entry, s_in, lo + np.clip(w, 0.0, 1.0) * (hi - lo))
    return np.where(hit, out, np.inf), hit, at_entry


def surface_normal(pieces, x, y) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit normal (nx, ny, nz) of the height field at (x, y): (-f_x, -f_y, 1) by central differences."""
    e = FD_STEP_M

    def f(u, v):
        return np.maximum(shapes.surface_height(pieces, u, v), 0.0)  # the table beyond the footprint

    gx = (f(x + e, y) - f(x - e, y)) / (2 * e)
    gy = (f(x, y + e) - f(x, y - e)) / (2 * e)
    n = np.sqrt(gx * gx + gy * gy + 1.0)
    return -gx / n, -gy / n, 1.0 / n


def _cast_curved(ob: Placed, C, rays: Rays, box, lam, owner, wall, nx, ny, nz, curved) -> None:
    """Ray-march one curved object over its pixel box, writing the pixels it wins into the view arrays."""
    y0, y1, x0, x1 = box
    cols = [pc.prim for pc in ob.pieces]
    d = rays.off[y0:y1, x0:x1]
    s_in, top, enx, eny = shapes.first_entry(cols, C[0], C[1], d[..., 0], d[..., 1],
                                             1.0 - ob.spec.height_m / rays.height, 1.0)
    cur = lam[y0:y1, x0:x1]
    cand = np.flatnonzero(s_in < cur)
    if not len(cand):
        return
    dx, dy = d[..., 0].ravel()[cand], d[..., 1].ravel()[cand]
    si = s_in.ravel()[cand]
    so = np.clip(_column_exit(cols, C[0], C[1], dx, dy), si, 1.0)
    s, hit, at_entry = march_surface(ob.pieces, C, rays.height, dx, dy, si, so)
    win = hit & (s < cur.ravel()[cand])
    idx, s, at_entry = cand[win], s[win], at_entry[win]
    px, py = C[0] + s * dx[win], C[1] + s * dy[win]
    gx, gy, gz = surface_normal(ob.pieces, px, py)
    side = at_entry & ~top.ravel()[idx]  # entered through the column's side below the surface: a vertical wall
    gx = np.where(side, enx.ravel()[idx], gx)
    gy = np.where(side, eny.ravel()[idx], gy)
    gz = np.where(side, 0.0, gz)
    w = x1 - x0
    r, c = idx // w + y0, idx % w + x0
    lam[r, c], owner[r, c], curved[r, c] = s, ob.id, True
    wall[r, c] = gz < 0.25
    nx[r, c], ny[r, c], nz[r, c] = gx, gy, gz


def cast(objects: list[Placed], K, R, C, rays: Rays) -> View:
    """Ray-cast the prisms and ray-march the curved objects (see the module docstring) from camera centre C."""
    shape = rays.z_table.shape
    owner = np.zeros(shape, np.uint16)
    lam = np.ones(shape)
    wall = np.zeros(shape, bool)
    nx, ny = np.zeros(shape), np.zeros(shape)
    nz, curved = np.zeros(shape), np.zeros(shape, bool)
    boxes = {}
    for ob in objects:
        h = ob.spec.height_m
        box = _pixel_box(K, R, C, shape, _box_corners(ob.prims, h))
        if box is None:
            continue
        boxes[ob.id] = box
        y0, y1, x0, x1 = box
        if ob.pieces is not None:
            _cast_curved(ob, C, rays, box, lam, owner, wall, nx, ny, nz, curved)
            continue
        d = rays.off[y0:y1, x0:x1]
        s, top, enx, eny = shapes.first_entry(ob.prims, C[0], C[1], d[..., 0], d[..., 1], 1.0 - h / rays.height, 1.0)
        win = s < lam[y0:y1, x0:x1]
        lam[y0:y1, x0:x1][win] = s[win]
        owner[y0:y1, x0:x1][win] = ob.id
        wall[y0:y1, x0:x1][win] = ~top[win]
        nx[y0:y1, x0:x1][win] = enx[win]
        ny[y0:y1, x0:x1][win] = eny[win]
        curved[y0:y1, x0:x1][win] = False
    return View(owner, lam, wall, nx, ny, np.asarray(C, float), rays, boxes, curved, nz)


# --------------------------------------------------------------------------
# textures


@dataclass
class Texture:
    """A texture in a planar frame: texel (i, j) is at (x0 + j * texel, y0 + i * texel) metres."""

    rgb: np.ndarray  # (th, tw, 3) float32 albedo
    lum: np.ndarray  # (th, tw) float32 luminance of rgb
    x0: float
    y0: float
    texel: float

    def lookup(self, x, y, which: str = "rgb") -> np.ndarray:
        """Bilinear samples at frame coordinates x, y (arrays of one shape)."""
        mx = ((x - self.x0) / self.texel).astype(np.float32)
        my = ((y - self.y0) / self.texel).astype(np.float32)
        src = self.rgb if which == "rgb" else self.lum
        return cv2.remap(src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


LUMA = np.array([0.2126, 0.7152, 0.0722], np.float32)


def _texture(rgb: np.ndarray, x0, y0, texel) -> Texture:
    rgb = np.clip(rgb.astype(np.float32, copy=False), 0.0, 1.0)
    return Texture(rgb, rgb @ LUMA, float(x0), float(y0), float(texel))


def smooth_noise(shape: tuple[int, int], cells: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """(h, w) float32 smooth noise in about [0, 1]: a (cells) grid of uniforms, upsampled bicubically."""
    grid = rng.random((max(cells[0], 2), max(cells[1], 2)), dtype=np.float32)
    if shape[0] > 16 * grid.shape[0] and shape[1] > 16 * grid.shape[1]:  # a large zoom: bicubic to 8x, then linear
        grid = cv2.resize(grid, (8 * grid.shape[1], 8 * grid.shape[0]), interpolation=cv2.INTER_CUBIC)
        return cv2.resize(grid, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)
    return cv2.resize(grid, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)


def _grid(x0, y0, x1, y1, texel):
    nx = int(np.ceil((x1 - x0) / texel)) + 1
    ny = int(np.ceil((y1 - y0) / texel)) + 1
    xs = (x0 + texel * np.arange(nx)).astype(np.float32)
    ys = (y0 + texel * np.arange(ny)).astype(np.float32)
    return xs, ys


def table_texture(bounds, texel: float, rng: np.random.Generator, pattern: str | None = None) -> tuple[Texture, str]:
    """A procedural table top covering ``bounds`` (xmin, ymin, xmax, ymax) metres.

    pattern: None (drawn) or one of ``TABLE_PATTERNS`` (drawn all the same, so
    the other draws do not move).  Returns the texture and the pattern's name.
    """
    x0, y0, x1, y1 = bounds
    xs, ys = _grid(x0, y0, x1, y1, texel)
    shape = (len(ys), len(xs))
    drawn = str(rng.choice(TABLE_PATTERNS, p=[0.3, 0.25, 0.2, 0.25]))
    pattern = drawn if pattern is None else pattern
    fine = smooth_noise(shape, (max(shape[0] // 6, 2), max(shape[1] // 6, 2)), rng)
    coarse = smooth_noise(shape, (5, 6), rng)
    if pattern == "wood":
        base = shapes.hsv(rng.uniform(0.05, 0.1), rng.uniform(0.3, 0.6), rng.uniform(0.45, 0.8))
        phi = float(rng.uniform(0, np.pi))
        period = float(rng.uniform(0.004, 0.012))
        q = (np.float32(-np.sin(phi)) * xs[None, :] + np.float32(np.cos(phi)) * ys[:, None]) + 0.01 * coarse
        grain = 0.5 + 0.5 * np.sin(np.float32(2 * np.pi / period) * q)
        lum = 0.82 + 0.12 * grain + 0.1 * (fine - 0.5) + 0.1 * (coarse - 0.5)
    elif pattern == "mat":
        base = shapes.hsv(rng.choice([0.33, 0.55, 0.0]) + rng.uniform(-0.03, 0.03), rng.uniform(0.0, 0.5),
                          rng.uniform(0.25, 0.6))
        period = float(rng.choice([0.01, 0.02]))
        # distance to the nearest grid line, metres: period / 2 - (distance from the cell's centre)
        gx = np.abs(((xs - rng.uniform(0, period)) / period) % 1.0 - 0.5) * period
        gy = np.abs(((ys - rng.uniform(0, period)) / period) % 1.0 - 0.5) * period
        dist = period / 2 - np.maximum(gx[None, :], gy[:, None])
        lines = np.clip(1.0 - dist / max(texel, 0.0008), 0.0, 1.0)  # anti-aliased, about 1 mm wide
        lum = 1.0 + 0.6 * lines + 0.06 * (fine - 0.5)
    elif pattern == "speckle":
        base = shapes.hsv(rng.random(), rng.uniform(0.0, 0.35), rng.uniform(0.4, 0.85))
        lum = 0.9 + 0.35 * (fine - 0.5) + 0.15 * (coarse - 0.5)
    else:  # plain, like the white table of the Cornell set
        base = shapes.hsv(rng.random(), rng.uniform(0.0, 0.1), rng.uniform(0.75, 0.95))
        lum = 1.0 + 0.04 * (fine - 0.5) + 0.08 * (coarse - 0.5)
    base = np.clip(base, 0.0, 1.0).astype(np.float32)
    lum = np.clip(lum, 0.0, 1.0 / max(float(base.max()), 1e-3)).astype(np.float32)
    rgb = cv2.merge([lum * base[0], lum * base[1], lum * base[2]])  # faster than lum[..., None] * base
    return Texture(rgb, lum * np.float32(base @ LUMA), float(x0), float(y0), float(texel)), pattern


def object_texture(spec: shapes.ObjectSpec, texel: float, rng: np.random.Generator) -> Texture:
    """The object's top texture in its own frame, from its parts' colours and ``spec.pattern``."""
    x0, y0, x1, y1 = shapes.prims_bounds(spec.prims)
    x0, y0, x1, y1 = x0 - 2 * texel, y0 - 2 * texel, x1 + 2 * texel, y1 + 2 * texel
    xs, ys = _grid(x0, y0, x1, y1, texel)
    X, Y = xs[None, :], ys[:, None]
    shape = (len(ys), len(xs))
    colors = np.asarray(spec.colors, np.float32)
    part = np.maximum(shapes.part_index(spec.prims, X, Y), 0)
    rgb = colors[np.minimum(part, len(colors) - 1)]
    alt = colors[1] if len(colors) > 1 else colors[0] * 0.6
    noise = smooth_noise(shape, (max(shape[0] // 4, 2), max(shape[1] // 4, 2)), rng)
    amp = 0.06
    p = spec.pattern
    r = np.hypot(X, Y)
    if p == "cardboard":
        amp = 0.14
        if rng.random() < 0.5:  # a strip of parcel tape along the box
            w = rng.uniform(0.015, 0.03)
            rgb = np.where((np.abs(Y) < w / 2)[..., None], np.minimum(rgb * 1.25, 1.0), rgb)
    elif p == "cover":
        u = rng.uniform(-0.2, 0.2) * (x1 - x0)
        band = np.abs(X - u) < rng.uniform(0.08, 0.15) * (x1 - x0)
        rgb = np.where(band[..., None], alt, rgb)
    elif p == "cap":
        cap = X > x1 - rng.uniform(0.25, 0.35) * (x1 - x0)
        rgb = np.where(cap[..., None], alt, rgb)
    elif p == "rim":
        radius = max(x1, y1) - 2 * texel
        ring = (r > 0.78 * radius) & (r < 0.86 * radius)
        rgb = np.where(ring[..., None], alt, rgb)
    elif p == "spiral":
        rgb = rgb * (1.0 + 0.08 * np.sin(2 * np.pi * r / rng.uniform(0.0015, 0.003)))[..., None]
    elif p == "lid":
        radius = max(x1, y1) - 2 * texel
        rgb = np.where((r > 0.88 * radius)[..., None], rgb * 0.7, rgb)
        rgb = np.where((np.hypot(X - 0.45 * radius, Y) < 0.12 * radius)[..., None], rgb * 0.55, rgb)  # the tab
    elif p == "brushed":
        amp = 0.22
        noise = smooth_noise(shape, (3, max(shape[1] // 2, 2)), rng)
    elif p != "plain":
        raise ValueError(f"pattern: unknown object pattern {p!r}; choose from {PATTERNS}")
    rgb = rgb * (1.0 + amp * (noise - 0.5))[..., None]
    return _texture(rgb, x0, y0, texel)


# --------------------------------------------------------------------------
# shading


@dataclass
class Lighting:
    """A directional light plus ambient.  direction: unit (3,) towards the light, table frame."""

    direction: np.ndarray
    ambient: float
    shadows: bool


def _light_blocked(pieces, x, y, z, light, s_max) -> np.ndarray:
    """(P,) bool: does the ray (x, y, z) + s * light, s in (0, s_max], pass under a curved surface?

    Samples about MARCH_STEP_M apart (3..MARCH_STEPS) from 1.5 mm along it (so a lit surface does not shadow itself).
    """
    lx, ly, lz = (float(v) for v in light)
    span = float(np.max(s_max, initial=0.0)) * np.hypot(lx, ly)
    t = np.linspace(0.0, 1.0, int(np.clip(np.ceil(span / MARCH_STEP_M), 2, MARCH_STEPS - 1)) + 1)[None, :]
    s0 = np.minimum(1.5e-3, s_max)
    s = s0[:, None] + (s_max - s0)[:, None] * t
    f = shapes.surface_height(pieces, x[:, None] + s * lx, y[:, None] + s * ly)
    return np.any(z[:, None] + s * lz < f - 1e-4, axis=1)


def _shadow(objects: list[Placed], view: View, K, R, light: np.ndarray) -> np.ndarray:
    """(H, W) float32: 1 where the light is blocked, softened by a 3x3 blur."""
    x, y, z = view.points()
    shape = x.shape
    out = np.zeros(shape, np.float32)
    lx, ly, lz = light
    for ob in objects:
        h = ob.spec.height_m
        reach = (-lx * h / lz, -ly * h / lz)
        corners = np.concatenate([_box_corners(ob.prims, h), _box_corners(ob.prims, 0.0, reach)])
        box = _pixel_box(K, R, view.C, shape, corners)
        if box is None:
            continue
        y0, y1, x0, x1 = box
        zb = z[y0:y1, x0:x1]
        s_max = (h - zb) / lz
        prims = ob.prims if ob.pieces is None else [pc.prim for pc in ob.pieces]
        hit = shapes.any_hit(prims, x[y0:y1, x0:x1], y[y0:y1, x0:x1], lx, ly, 1e-6, s_max)
        hit &= s_max > 1e-6
        if ob.pieces is not None and hit.any():  # the column is hit: march the light ray against the surface
            hit[hit] = _light_blocked(ob.pieces, x[y0:y1, x0:x1][hit], y[y0:y1, x0:x1][hit], zb[hit], light,
                                      s_max[hit])
        out[y0:y1, x0:x1] = np.maximum(out[y0:y1, x0:x1], hit)
    return cv2.blur(out, (3, 3))


def shade(objects: list[Placed], view: View, K, R, table: Texture, lighting: Lighting, which: str = "rgb",
          exposure=1.0) -> np.ndarray:
    """Radiance times ``exposure``: (H, W, 3) float32 for which='rgb', (H, W) for 'lum'.

    Lambertian: albedo * (ambient + (1 - ambient) * max(n . L, 0) * lit), plus
    a Blinn-Phong highlight on shiny objects; ``lit`` is 0 in cast shadow
    when ``lighting.shadows``.  The radiance is in [0, ~1.3]; ``exposure``
    (a scalar or an (H, W) map, e.g. gain times vignetting) scales it.
    """
    L = lighting.direction
    x, y, z = view.points()
    lit = np.full(x.shape, max(L[2], 0.0), np.float32)  # tops and the table face up
    lit[view.wall] = np.maximum(view.nx[view.wall] * L[0] + view.ny[view.wall] * L[1], 0.0)
    cv = view.curved
    if cv is not None and cv.any():  # curved surfaces: the full normal
        lit[cv] = np.maximum(view.nx[cv] * L[0] + view.ny[cv] * L[1] + view.nz[cv] * L[2], 0.0)
    if lighting.shadows:
        lit *= 1.0 - _shadow(objects, view, K, R, L)
    light_term = lighting.ambient + (1.0 - lighting.ambient) * lit
    albedo = table.lookup(x, y, which)
    spec = np.zeros(x.shape, np.float32)
    any_spec = False
    for ob in objects:
        if ob.id not in view.boxes:
            continue
        y0, y1, x0, x1 = view.boxes[ob.id]
        sel = view.owner[y0:y1, x0:x1] == ob.id
        if not sel.any():
            continue
        bx, by, bz = x[y0:y1, x0:x1], y[y0:y1, x0:x1], z[y0:y1, x0:x1]
        px, py, yaw = ob.pose
        c, s = np.cos(yaw), np.sin(yaw)
        tex = ob.texture.lookup(c * (bx - px) + s * (by - py), -s * (bx - px) + c * (by - py), which)[sel]
        walls = view.wall[y0:y1, x0:x1][sel]
        if ob.spec.wall_color is None:
            tex[walls] *= WALL_DARKENING
        else:
            wc = np.asarray(ob.spec.wall_color, np.float32)
            tex[walls] = wc if which == "rgb" else wc @ LUMA
        albedo[y0:y1, x0:x1][sel] = tex
        if ob.spec.shiny:
            # Blinn-Phong: (n . half)^p with the half vector of the light and the view direction
            vx, vy, vz = view.C[0] - bx[sel], view.C[1] - by[sel], view.C[2] - bz[sel]
            vn = np.sqrt(vx * vx + vy * vy + vz * vz)
            hx, hy, hz = L[0] + vx / vn, L[1] + vy / vn, L[2] + vz / vn
            hn = np.sqrt(hx * hx + hy * hy + hz * hz)
            nx, ny = view.nx[y0:y1, x0:x1][sel], view.ny[y0:y1, x0:x1][sel]
            if ob.pieces is None:
                ndh = np.where(walls, (nx * hx + ny * hy) / hn, hz / hn)
            else:
                ndh = (nx * hx + ny * hy + view.nz[y0:y1, x0:x1][sel] * hz) / hn
            spec[y0:y1, x0:x1][sel] = SPECULAR * np.maximum(ndh, 0.0) ** SHININESS * (lit[y0:y1, x0:x1][sel] > 0)
            any_spec = True
    light_term *= exposure
    if which == "lum":
        out = albedo * light_term
        return out + spec * exposure if any_spec else out
    out = albedo * cv2.merge([light_term, light_term, light_term])  # faster than broadcasting [..., None]
    if any_spec:
        spec *= exposure
        out += cv2.merge([spec, spec, spec])
    return out
