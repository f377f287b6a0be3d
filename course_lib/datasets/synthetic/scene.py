"""The synthetic scene: a table, 1-5 objects and a camera, drawn from a seed; ``render_scene`` renders one view.

``make_scene`` draws everything that does not depend on where the camera is
(objects and poses, textures, lighting, the light condition, depth loss,
the grasps in the table frame) into a ``Scene``; ``sample_at`` renders the
course sample dict from one camera centre (``render.cast`` the rays, shade,
add sensor noise, project the grasps).  ``render_scene`` is the two with the
camera at its start; ``motion`` and ``events`` move the camera.
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass

import cv2
import numpy as np

from course_lib.datasets.synthetic import render, sensor, shapes
from course_lib.datasets.synthetic.arguments import FRAMINGS, SHAPES, check_seed, scene_args
from course_lib.datasets.synthetic.labels import Grasps3D, grasps_3d, project_grasps
from course_lib.datasets.synthetic.layout import check_layout, layout_place, layout_spec, place, visible_region
from course_lib.datasets.synthetic.seeds import CONDITIONS, GRASPS, LAYOUT, SENSOR, TEXTURE, stream
from course_lib.datasets.synthetic.shapes import FAMILIES

__all__ = ["render_scene", "Scene", "make_scene", "sample_at", "render_view", "luminance_dn", "object_dicts",
           "scene_meta", "GENERATOR", "VERSION", "F_DAVIS_PX", "DARK_ALBEDO"]

GENERATOR, VERSION = "course_lib.datasets.synthetic", 1  # written into every sample's meta and a build's manifest
F_DAVIS_PX = 300.0  # focal length at 260 rows; other sizes scale it with the row count
DARK_ALBEDO = 0.15  # objects with a darker mean albedo lose depth readings
TABLE_TEXELS = 250_000  # the most texels of a table texture (an oblique view sees a lot of table)


@dataclass
class Scene:
    """Everything about one scene that does not depend on where the camera is (``make_scene`` draws it).

    K, R (table to camera rotation), C0 (the camera centre at the start, table
    frame) and ``rays`` fix the camera; ``objects`` are ``render.Placed``;
    ``positives`` / ``negatives`` the grasps in the table frame; ``options``
    the arguments that go into every sample's meta.
    """

    seed: int
    shape: tuple[int, int]
    K: np.ndarray
    R: np.ndarray
    C0: np.ndarray
    rays: render.Rays
    tilt_deg: float
    tilt_axis_deg: float
    lighting: render.Lighting
    light: str
    gain: float
    read_noise_dn: float
    exposure: np.ndarray  # (H, W) float32: 255 * gain * vignetting, radiance to digital numbers
    table: render.Texture
    table_pattern: str
    objects: list
    depth_loss: dict  # object id -> fraction of its pixels with no depth reading
    touching: bool
    positives: Grasps3D
    negatives: Grasps3D
    jaw_m: float
    options: dict
    framing: str = "table"


def _framing(seed, mix: dict, camera_height_m, tilt_deg, n_objects) -> tuple[str, dict]:
    """The framing drawn for ``seed`` from ``mix`` and its ranges, the caller's fixed ranges replacing the framing's.

    Drawn from its own stream (``stream(seed, LAYOUT, 1)``), so the layout stream is the one of before there
    were framings: with framing='table' a scene is drawn exactly as it was.
    """
    draw = stream(seed, LAYOUT, 1)
    names = list(mix)
    u_mix, u_cov, u_dist, u_axis = draw.random(4)
    p = np.cumsum([mix[k] for k in names])
    name = names[min(int(np.searchsorted(p / p[-1], u_mix, side="right")), len(names) - 1)]
    spec = dict(FRAMINGS[name])
    out = dict(n_objects=n_objects or spec["n_objects"], tilt_deg=tilt_deg or spec["tilt_deg"],
               camera_height_m=camera_height_m or spec.get("camera_height_m"))
    if "coverage" in spec and camera_height_m is None:
        lo, hi = spec["coverage"]
        out["coverage"] = lo + (hi - lo) * u_cov
    if "distance_m" in spec and camera_height_m is None:
        lo, hi = spec["distance_m"]
        out["distance_m"] = lo + (hi - lo) * u_dist
    if "axis_deg" in spec:
        lo, hi = spec["axis_deg"]
        out["axis_deg"] = lo + (hi - lo) * u_axis
        out["centred"] = True
    return name, out


def make_scene(seed, shape, *, families, n_objects, camera_height_m, tilt_deg, touching, light, shadows,
               max_opening_m, jaw_m, margin_m, travel_m=0.0, layout=None, framing_mix=None,
               table_pattern=None) -> Scene:
    """Everything about one scene that does not depend on where the camera is (see render_scene).

    travel_m: how far a sequence's camera will move, so that the table
    texture covers it.  layout: None, or render_scene's ``layout`` as
    checked by ``layout.check_layout`` (the objects and their poses are given).
    framing_mix: {framing name: probability} (``arguments.check_framing``;
    default 'table'); n_objects, camera_height_m, tilt_deg: None for the
    framing's ranges.  table_pattern: None (drawn) or one of ``render.TABLE_PATTERNS``.
    """
    framing, fr = _framing(seed, framing_mix or {"table": 1.0}, camera_height_m, tilt_deg, n_objects)
    n_objects = fr["n_objects"]
    rng = stream(seed, LAYOUT)
    height = rng.uniform(*(fr["camera_height_m"] or (0.4, 0.8)))
    tilt, axis = rng.uniform(*fr["tilt_deg"]), rng.uniform(0.0, 360.0)
    axis = fr.get("axis_deg", axis)
    elevation, azimuth = np.radians(rng.uniform(50, 80)), rng.uniform(0, 2 * np.pi)
    ambient = rng.uniform(0.3, 0.5)
    touching_drawn = rng.random() < 0.3
    touching = touching_drawn if touching is None else bool(touching)
    n = int(rng.integers(n_objects[0], n_objects[1] + 1))
    names = [str(f) for f in rng.choice(families, size=n)]
    if layout is not None:  # a designed scene: these objects (drawn as usual, then resized) at these poses
        n, names = len(layout), [e["family"] for e in layout]
    specs = [shapes.make_object(f, rng) for f in names]
    if layout is not None:
        specs = [layout_spec(s, e) for s, e in zip(specs, layout)]
    f_px = F_DAVIS_PX * shape[0] / SHAPES["davis"][0]
    if "distance_m" in fr:  # 'far': the camera this far from the table along its axis
        height = fr["distance_m"] * np.cos(np.radians(tilt))
    if "coverage" in fr:  # 'close': the height at which the objects fill about this fraction of the image
        area = sum(shapes.footprint_polygon(sp.prims).area for sp in specs)
        top = max(sp.height_m for sp in specs)
        z = f_px * np.sqrt(area / (fr["coverage"] * shape[0] * shape[1]))
        height = float(np.clip(top + z, max(0.2, top + 0.06), 2.0))
    loss_draws = rng.uniform([0.1, 0.05], [0.3, 0.2], size=(n, 2))  # depth lost on shiny, on dark objects

    K = render.intrinsics(shape, f_px)
    Rot = render.tilt_rotation(tilt, axis)
    C0 = np.array([0.0, 0.0, height])
    rays = render.pixel_rays(K, Rot, height, shape)
    if layout is None:
        placed = place(specs, rays, C0, touching, rng, centred=fr.get("centred", False))
    else:
        placed = layout_place(specs, layout, rays, C0)

    cond = stream(seed, CONDITIONS)
    u_light, u_shadow, vig, g_light, g_dark = cond.random(5)
    if light == "random":
        light = "dark" if u_light < 1 / 3 else "light"
    if shadows == "random":
        shadows = bool(u_shadow < 0.5)
    gain = 0.85 + 0.25 * g_light if light == "light" else 0.15 + 0.15 * g_dark
    read_noise = 0.8 if light == "light" else 2.5

    tex_rng = stream(seed, TEXTURE)
    region = visible_region(rays, C0, 0.0, inset_px=0).buffer(max(0.02, travel_m + 0.01))
    # texel: the table's pixel size below the camera; an oblique view's far table is seen coarser, so its texture
    # is capped at TABLE_TEXELS texels (a little blur on the near table of a very oblique view, for the speed)
    x0, y0, x1, y1 = region.bounds
    texel = max(height / f_px, float(np.sqrt((x1 - x0) * (y1 - y0) / TABLE_TEXELS)))
    table, table_pattern = render.table_texture(region.bounds, texel, tex_rng, table_pattern)
    objects, depth_loss = [], {}
    for i, (k, pose, _) in enumerate(placed):
        spec = specs[k]
        ob = render.Placed(i + 1, spec, shapes.transform_prims(spec.prims, *pose), pose,
                           pieces=None if spec.surface is None else shapes.transform_pieces(spec.surface, *pose))
        ob.texture = render.object_texture(spec, (height - spec.height_m) / f_px, tex_rng)
        objects.append(ob)
        dark = float(np.mean(spec.colors[0])) < DARK_ALBEDO
        depth_loss[ob.id] = loss_draws[k, 0] * spec.shiny + loss_draws[k, 1] * dark
    actual_touch = any(a[2].distance(b[2]) < 1e-4 for i, a in enumerate(placed) for b in placed[i + 1:])

    positives, negatives = grasps_3d(objects, stream(seed, GRASPS), max_opening_m, jaw_m, margin_m)
    direction = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    return Scene(
        seed=seed, shape=shape, K=K, R=Rot, C0=C0, rays=rays, tilt_deg=float(tilt), tilt_axis_deg=float(axis),
        lighting=render.Lighting(direction, float(ambient), bool(shadows)), light=light, gain=float(gain),
        read_noise_dn=read_noise, exposure=np.float32(255.0 * gain) * sensor.vignette(shape, 0.3 * vig),
        table=table, table_pattern=table_pattern,
        objects=objects, depth_loss=depth_loss, touching=bool(actual_touch), positives=positives,
        negatives=negatives, jaw_m=float(jaw_m),
        framing=framing,
        options=dict(max_opening_m=float(max_opening_m), jaw_m=float(jaw_m), margin_m=float(margin_m),
                     touching_mode=bool(touching), families=list(families),
                     **({} if layout is None else {"layout": [dict(e) for e in layout]})),
    )


def luminance_dn(scene: Scene, view: render.View) -> np.ndarray:
    """(H, W) float32 linear luminance in digital numbers 0..255, noise-free, through the lens blur.

    What the event camera sees: linear, with neither the colour camera's
    exposure offset and white balance nor its sRGB encoding (``render_view``).
    """
    dn = render.shade(scene.objects, view, scene.K, scene.R, scene.table, scene.lighting, "lum", scene.exposure)
    dn = sensor.lens_blur(dn)
    return np.minimum(dn, 255.0, out=dn)


def depth_dropout(scene: Scene, owner, rng) -> np.ndarray:
    """(H, W) bool: pixels of shiny or dark objects with no depth reading, in blobs.

    Object k loses about ``scene.depth_loss[k]`` of its pixels (drawn in
    make_scene from its shiny flag and dark albedo): a smooth random field,
    thresholded at that quantile, so the holes are blobs as on a Kinect's
    glossy or black surfaces.  The weak-return, steepness and shadow holes of
    the depth camera are ``sensor.sense_depth``'s.
    """
    out = np.zeros(owner.shape, bool)
    lossy = {k: v for k, v in scene.depth_loss.items() if v > 0}
    if not lossy:
        return out
    h, w = owner.shape
    blobs = cv2.resize(rng.standard_normal((max(h // 10, 2), max(w // 10, 2))).astype(np.float32), (w, h),
                       interpolation=cv2.INTER_CUBIC)
    blobs /= max(float(blobs.std()), 1e-6)
    for k, frac in lossy.items():
        out |= (owner == k) & (blobs < statistics.NormalDist().inv_cdf(min(frac, 0.95)))
    return out


def render_view(scene: Scene, C, rng, view: render.View | None = None) -> dict:
    """The full render of the scene from camera centre C: rgb, depth, masks and labels.

    rgb: the linear colour (``render.shade`` x gain x vignetting, lens
    blur) developed by the colour camera, ``sensor.develop``: the scene's
    exposure offset and white balance (``sensor.camera_response(seed)``),
    shot and read noise, sRGB encoding, 8 bits.  depth: ``depth_true`` read
    by the structured-light camera, ``sensor.sense_depth``, with each
    surface's albedo (the mean luminance of its texture) for the weak-return
    holes and ``depth_dropout``'s blobs.  The noise comes from ``rng`` in a
    fixed order (colour, then depth).
    """
    if view is None:
        view = render.cast(scene.objects, scene.K, scene.R, C, scene.rays)
    dn = render.shade(scene.objects, view, scene.K, scene.R, scene.table, scene.lighting, "rgb", scene.exposure)
    rgb = sensor.develop(sensor.lens_blur(dn), sensor.camera_response(scene.seed), scene.read_noise_dn, rng)
    depth_true = view.depth
    albedo = np.zeros(max([ob.id for ob in scene.objects], default=0) + 1, np.float32)
    albedo[0] = float(np.mean(scene.table.lum))
    for ob in scene.objects:
        albedo[ob.id] = float(np.mean(ob.texture.lum))
    depth = sensor.sense_depth(depth_true, scene.K, rng, albedo=albedo[view.owner],
                               dropout=depth_dropout(scene, view.owner, rng))
    grasps, keep = project_grasps(scene.positives, scene.K, scene.R, C, scene.jaw_m, view.owner)
    negs, nkeep = project_grasps(scene.negatives, scene.K, scene.R, C, scene.jaw_m, view.owner)
    return dict(rgb=rgb, depth=depth, depth_true=depth_true, grasps=grasps, grasp_index=keep, neg_grasps=negs,
                neg_index=nkeep, instances=view.owner)


def object_dicts(scene: Scene, owner) -> list[dict]:
    """One dict per object (render_scene's ``objects``), masks from the (H, W) object-id image ``owner``."""
    out = []
    for ob in scene.objects:
        spec = ob.spec
        out.append({
            "id": ob.id,
            "class": spec.family,
            "class_id": FAMILIES.index(spec.family),
            "mask": owner == ob.id,
            "height_m": float(spec.height_m),
            "pose": [float(v) for v in ob.pose],
            "color": [int(v) for v in np.rint(255 * np.clip(spec.colors[0], 0, 1))],
            "pattern": spec.pattern,
            "shiny": bool(spec.shiny),
            "depth_loss": float(scene.depth_loss[ob.id]),
        })
    return out


def scene_meta(scene: Scene, C) -> dict:
    """render_scene's ``meta`` for the camera at C (3,) (see render_scene)."""
    n_c = scene.R @ np.array([0.0, 0.0, 1.0])
    return {
        "source": "synthetic",
        "seed": scene.seed,
        "light": scene.light,
        "shadows": scene.lighting.shadows,
        "gain": scene.gain,
        "camera_height_m": float(C[2]),
        "tilt_deg": scene.tilt_deg,
        "tilt_axis_deg": scene.tilt_axis_deg,
        "framing": scene.framing,
        "camera_R": scene.R.tolist(),
        "camera_C": [float(v) for v in C],
        "table_plane": [float(n_c[0]), float(n_c[1]), float(n_c[2]), float(C[2])],
        "light_dir": [float(v) for v in scene.lighting.direction],
        "ambient": scene.lighting.ambient,
        "table_pattern": scene.table_pattern,
        "touching": scene.touching,
        "size": list(scene.shape),
        "generator": GENERATOR,
        "version": VERSION,
        **sensor.camera_meta(scene.seed),
        **scene.options,
    }


def render_scene(seed: int, *, size="davis", shape=None, preset=None, framing=None, light: str = "light",
                 shadows=False, families=None, n_objects=None, camera_height_m=None, tilt_deg=None, touching=None,
                 max_opening_m: float = 0.08, jaw_m: float = 0.018, margin_m: float = 0.005,
                 layout=None, table_pattern=None) -> dict:
    """One synthetic RGB-D grasp sample, drawn from ``seed``.

    seed: non-negative int; the same seed (and arguments) give a
    byte-identical sample.  size: 'davis' (260, 346), fx = fy = 300 px, or
    'cornell' (480, 640), fx = fy = 553.8 px (Cornell's field of view), or
    an (H, W) pair (fx scales with H); ``shape`` (H, W) overrides size.  The
    principal point is the image centre.

    preset: None or 'cornell' (``PRESETS``).  'cornell' renders 480 x 640
    (unless size or shape says otherwise), on a plain table (the 'plain'
    pattern: white-ish, faint smooth shading), with the framing drawn per
    seed half 'far' and half 'close' (GraspLab's choice: Cornell's images
    are oblique views of one object from about a metre, and close-ups).
    framing: None (the preset's mix) or one of ``FRAMINGS``:

    * 'table' -- the camera 0.4-0.8 m above the table, tilted 0-4 deg from
      straight down, 1-5 objects anywhere in view (the generator before
      framings; with the ten prism families it draws byte for byte the old
      scenes' geometry);
    * 'oblique' -- the same heights, tilted 15-45 deg about a random axis;
    * 'close' -- 1-2 objects filling about U(10, 40) % of the image: the
      camera height is solved from the objects' footprint area, tilt 0-30;
    * 'far' -- Cornell's view: the camera U(0.95, 1.1) m from the table
      along its optical axis, tilted 30-45 deg with the image top the far
      side (tilt axis 180 +- 15 deg), 1-2 objects in the middle 40 % of the
      image; at Cornell's field of view the table's range runs from about
      0.8 m at the bottom to about 1.45 m at the top, an object a few
      per cent of the frame or less.

    The default (preset None, framing None) is the build's mix: 'table'
    with probability 0.6, 'oblique' 0.25, 'close' 0.15, drawn from the seed
    (its own stream, so the rest of the scene draws as in 'table'); most
    scenes stay near top-down, which keeps the build teachable.

    light: 'light', 'dark' (gain 0.15-0.3, noisier) or 'random' (dark one
    time in three, from the seed).  shadows: cast shadows (True, False or
    'random').  families: the object families to draw from (default all of
    ``FAMILIES``: ten prisms and the curved ``CURVED`` ones: 'bottle' and
    'marker' lying on their side, 'bowl', 'mug' with a handle).  n_objects:
    an int or an inclusive (low, high) range (None: the framing's); objects
    that do not fit in the view are left out.  camera_height_m, tilt_deg:
    ranges (or fixed values) of the camera's height above the table (m,
    0.2-2) and tilt from straight down (deg, 0-50); None takes the
    framing's.  touching: None draws (three scenes in ten), True pushes
    objects against each other, False keeps them 6 mm apart.
    max_opening_m: the gripper's largest opening; a part wider than that
    gets only 'too_wide' negatives.  jaw_m: the jaw (plate) size.
    margin_m: the opening beyond each side of the part.  table_pattern:
    None (drawn; the preset's) or one of ``render.TABLE_PATTERNS``.

    Every object lies wholly in view: its footprint is inside the image at
    the table and at its height (under an oblique view the two differ).

    layout: None (the objects are drawn), or a designed scene for tests and
    teaching: a list of dicts, one per object, ``{"family": one of FAMILIES,
    "pose": (x_m, y_m, yaw_rad)}`` on the table (origin below the camera;
    looking straight down, x is image right and y image up; yaw turns the
    object's length axis from x), optionally ``"height_m"`` and, for 'box'
    and 'book' (one rectangle) and 'pen' (a capsule), ``"size_m"``: (length,
    width), for a pen (length, diameter), its diameter also its height
    unless height_m is given.  Everything else about each object (colours,
    texture, depth loss, grasps) is drawn from the seed as usual; families,
    n_objects and touching are then not used (objects touch where their
    footprints do), and an object not wholly in view raises ValueError.

    Raises ValueError naming the argument (an unknown preset or framing, a
    tilt beyond 50 deg or one whose rays miss the table, ...).

    Returns a dict:

    * ``rgb`` (H, W, 3) uint8, sRGB-encoded (IEC 61966-2-1) after the
      scene's exposure offset and white balance; ``depth`` (H, W) float32
      metres, a structured-light camera's reading (error growing with Z^2,
      spatially correlated), 0.0 where it has none (shiny or dark parts,
      steep surfaces, the projector's shadow beside depth edges: the
      image-left side of a nearer surface); ``depth_true`` (H, W) float32
      noise-free camera Z (curved surfaces included);
    * ``K`` 3x3 float64;
    * ``grasps`` (M, 5) float64 positives ``[x, y, w, h, theta]`` (pixels,
      radians), projected through the tilted camera from each grasp's
      top-surface height (a curved object's highest point: the ridge of a
      lying cylinder, a rim); only grasps whose centre pixel shows their
      object; ``grasp_ids`` (M,) int64 the object id of each;
    * ``neg_grasps`` (M', 5), ``neg_grasp_ids`` (M',) (0 for off-object)
      and ``neg_kinds``: list of 'too_wide' / 'wrong_angle' / 'off_object';
    * ``objects``: one dict per object: ``id`` (1..), ``class`` (family),
      ``class_id``, ``mask`` (H, W) bool visible pixels, ``height_m`` (the
      highest point), ``pose`` [x_m, y_m, yaw_rad] on the table, ``color``
      [r, g, b] 0..255, ``pattern``, ``shiny``, ``depth_loss`` (fraction
      of pixels unread);
    * ``instances`` (H, W) uint16 object id per pixel (0 the table);
    * ``meta``: ``source`` 'synthetic', ``seed``, ``light``, ``shadows``,
      ``gain``, ``camera_height_m``, ``tilt_deg``, ``tilt_axis_deg``,
      ``framing`` (the framing drawn: 'table', 'oblique', 'close' or
      'far'), ``camera_R`` (table to camera rotation), ``camera_C``
      (camera centre, table frame), ``table_plane`` [a, b, c, d] in camera
      coordinates (unit normal towards the camera, a X + b Y + c Z + d =
      0), ``light_dir``, ``ambient``, ``table_pattern``, ``touching`` (do
      two footprints touch), ``size``, ``generator``, ``version``,
      ``rgb_encoding`` 'srgb', ``exposure_ev`` and ``white_balance`` (the
      camera's exposure offset in stops and its per-channel gains on the
      linear signal, drawn from the seed), ``depth_sensor`` (the
      structured-light model's constants, see ``sensor.sense_depth``) and
      the arguments (max_opening_m, jaw_m, margin_m, touching_mode,
      families, layout).

    >>> s = render_scene(3)
    >>> s["rgb"].shape, s["depth"].dtype, s["grasps"].shape[1]
    ((260, 346, 3), dtype('float32'), 5)
    >>> bool(np.all(s["depth_true"] > 0)), s["meta"]["source"]
    (True, 'synthetic')
    >>> c = render_scene(3, preset="cornell")
    >>> c["rgb"].shape, c["meta"]["table_pattern"], c["meta"]["framing"] in ("far", "close")
    ((480, 640, 3), 'plain', True)
    """
    seed = check_seed(seed)
    shape, kw = scene_args(size, shape, light, shadows, families=families, n_objects=n_objects,
                           camera_height_m=camera_height_m, tilt_deg=tilt_deg, touching=touching,
                           max_opening_m=max_opening_m, jaw_m=jaw_m, margin_m=margin_m, framing=framing,
                           preset=preset, table_pattern=table_pattern)
    scene = make_scene(seed, shape, layout=check_layout(layout), **kw)
    return sample_at(scene, scene.C0, stream(seed, SENSOR, 0))


def sample_at(scene: Scene, C, rng, view=None) -> dict:
    """render_scene's sample dict of ``scene`` seen from camera centre C (3,), sensor noise from ``rng``.

    view: the ``render.cast`` of C if the caller has it already (it is cast otherwise).
    """
    out = render_view(scene, C, rng, view)
    return {
        "rgb": out["rgb"],
        "depth": out["depth"],
        "depth_true": out["depth_true"],
        "K": scene.K.copy(),
        "grasps": out["grasps"],
        "grasp_ids": scene.positives.obj[out["grasp_index"]].astype(np.int64),
        "neg_grasps": out["neg_grasps"],
        "neg_grasp_ids": scene.negatives.obj[out["neg_index"]].astype(np.int64),
        "neg_kinds": [str(k) for k in scene.negatives.kind[out["neg_index"]]],
        "objects": object_dicts(scene, out["instances"]),
        "instances": out["instances"],
        "meta": scene_meta(scene, C),
    }
