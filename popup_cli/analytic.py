"""Analytic rooms with exactly known planes, for tests, examples and benchmarks.

A room is a rectangle with some corners cut at random angles (5–8 walls, not all
at right angles), a floor, a ceiling and boxes standing on the floor, seen by a
camera anywhere inside. Every surface is a planar polygon, cast by popup's one room
ray caster (:func:`popup_cli.synth.render.cast_directions`: the hit triangle, then
the exact range on its plane): depth, normals and plane labels are exact, and the
boundary map is the true plane edges, blurred. :func:`add_noise` degrades a scene the way
a network's outputs are degraded (depth noise, normal noise, a noisy boundary
map with gaps).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from popup_cli.bundle import Bundle, new_meta
from popup_cli.polygon import point_in_polygon
from popup_cli.sphere import equirect_rays, face_camera, pad_wrap, wrap_neighbours_differ

__all__ = ["analytic_room", "add_noise", "add_network_errors", "room_surfaces", "room_depth"]


def _chamfered_rectangle(rng, n_walls):
    """Floor-plan polygon (counter-clockwise, x-z) of a rectangle with
    ``n_walls − 4`` corners cut at random angles."""
    a, b = rng.uniform(2.0, 3.5), rng.uniform(1.8, 3.0)
    corners = [(-a, -b), (a, -b), (a, b), (-a, b)]
    cut = set(rng.choice(4, size=n_walls - 4, replace=False).tolist())
    poly = []
    for k, (x, z) in enumerate(corners):
        if k not in cut:
            poly.append((x, z))
            continue
        px, pz = corners[k - 1]
        nx, nz = corners[(k + 1) % 4]
        s, t = rng.uniform(0.5, 1.4), rng.uniform(0.5, 1.4)  # unequal legs: not 45°
        la = np.hypot(px - x, pz - z)
        lb = np.hypot(nx - x, nz - z)
        poly.append((x + (px - x) * s / la, z + (pz - z) * s / la))
        poly.append((x + (nx - x) * t / lb, z + (nz - z) * t / lb))
    return np.array(poly)


def _surface(corners, outward):
    """A planar convex polygon: corners (N, 3), its normal ``outward`` pointing to
    the side it is seen from."""
    n = np.asarray(outward, float)
    n /= np.linalg.norm(n)
    corners = np.asarray(corners, float)
    if np.cross(corners[1] - corners[0], corners[2] - corners[0]) @ n < 0:
        corners = corners[::-1]  # counter-clockwise seen from the front
    return {"n": n, "d": -float(n @ corners[0]), "corners": corners}


def room_surfaces(rng, *, n_walls=None, n_boxes=2):
    """The surfaces of a random room around a camera at the origin.

    Returns a list of dicts with ``n`` (unit normal towards the camera side),
    ``d`` (n·X + d = 0) and ``corners`` (polygon, or None for the unbounded
    floor and ceiling, which are closed off by the walls).
    """
    n_walls = int(rng.integers(5, 9)) if n_walls is None else n_walls
    poly = _chamfered_rectangle(rng, n_walls)
    cam = np.array([rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)])
    poly = poly - cam  # camera at the origin of the floor plan
    cam_h = rng.uniform(1.0, 1.8)
    ceil_h = rng.uniform(2.2, 3.5)
    y0, y1 = -cam_h, ceil_h - cam_h
    surfaces = []
    for k in range(len(poly)):
        (x0, z0), (x1, z1) = poly[k], poly[(k + 1) % len(poly)]
        corners = [(x0, y0, z0), (x1, y0, z1), (x1, y1, z1), (x0, y1, z0)]
        inward = (-(z1 - z0), 0.0, x1 - x0)  # CCW polygon: left of the edge is inside
        surfaces.append(_surface(np.array(corners), inward))
    surfaces.append({"n": np.array([0.0, 1.0, 0.0]), "d": cam_h, "corners": None})
    surfaces.append({"n": np.array([0.0, -1.0, 0.0]), "d": y1, "corners": None})
    placed = 0
    for _ in range(200):
        if placed == n_boxes:
            break
        sx, sz, sy = rng.uniform(0.5, 1.3), rng.uniform(0.4, 1.0), rng.uniform(0.4, 0.9)
        yaw = rng.uniform(0, np.pi)
        cx, cz = rng.uniform(poly[:, 0].min(), poly[:, 0].max()), \
            rng.uniform(poly[:, 1].min(), poly[:, 1].max())
        c, s = np.cos(yaw), np.sin(yaw)
        foot = np.array([[-sx, -sz], [sx, -sz], [sx, sz], [-sx, sz]]) / 2 @ \
            np.array([[c, s], [-s, c]]) + (cx, cz)
        grown = np.array([[-sx - 0.6, -sz - 0.6], [sx + 0.6, -sz - 0.6], [sx + 0.6, sz + 0.6],
                          [-sx - 0.6, sz + 0.6]]) / 2 @ np.array([[c, s], [-s, c]]) + (cx, cz)
        if not all(point_in_polygon(poly, x, z) for x, z in grown):
            continue
        if point_in_polygon(grown, 0.0, 0.0) or \
                np.hypot(cx, cz) < 0.6 + max(sx, sz) / 2:
            continue
        if any(np.hypot(cx - bx, cz - bz) < 0.8 + max(sx, sz) for bx, bz in
               [b["centre"] for b in surfaces if "centre" in b]):
            continue
        top = y0 + sy
        faces = [_surface(np.c_[foot[:, 0], np.full(4, top), foot[:, 1]], (0, 1, 0))]
        for k in range(4):
            (x0, z0), (x1, z1) = foot[k], foot[(k + 1) % 4]
            corners = np.array([(x0, y0, z0), (x1, y0, z1), (x1, top, z1), (x0, top, z0)])
            faces.append(_surface(corners, ((z1 - z0), 0.0, -(x1 - x0))))  # outward
        faces[0]["centre"] = (cx, cz)
        surfaces.extend(faces)
        placed += 1
    return surfaces


def _scene(surfaces):
    """The room's surfaces as a :class:`popup_cli.synth.layout.Scene` (each convex
    polygon a fan of triangles; the floor and ceiling the walls' footprint at their
    height), with each surface's exact plane, for the one room ray caster."""
    from popup_cli.synth.layout import Scene

    n_walls = next(i for i, s in enumerate(surfaces) if s["corners"] is None)
    foot = np.array([s["corners"][0][[0, 2]] for s in surfaces[:n_walls]])
    scene = Scene()
    for srf in surfaces:
        c = srf["corners"]
        if c is None:  # floor (n up) or ceiling (n down) at y = −n_y·d
            y = -srf["n"][1] * srf["d"]
            c = np.c_[foot[:, 0], np.full(len(foot), y), foot[:, 1]]
        tris = [[c[0], c[k], c[k + 1]] for k in range(1, len(c) - 1)]
        scene.add_surface(tris, {"kind": "plane", "n": srf["n"], "d": srf["d"],
                                 "role": "analytic", "material": None})
    return scene


def _cast(surfaces, rays):
    """Nearest hit along each ray (..., 3): (depth (...), index of surface (...)),
    by the ray caster of the synthetic scenes
    (:func:`popup_cli.synth.render.cast_directions`)."""
    from popup_cli.synth.render import OpenSceneError, cast_directions
    try:
        geo = cast_directions(_scene(surfaces), rays)
    except OpenSceneError:
        raise RuntimeError("analytic room is not closed") from None  # a generator bug
    return geo["depth"], geo["surface"]


def _texture(h, w, labels, normals, rng):
    """Plausible colours whose edges are not all plane edges: a base colour per
    plane, Lambertian shading, stripes and posters inside planes."""
    rays = equirect_rays(h, w)
    k = labels.max() + 1
    base = rng.uniform(0.35, 0.85, size=(k, 3))
    light = np.array([0.3, 0.8, -0.5])
    light /= np.linalg.norm(light)
    shade = 0.55 + 0.45 * np.clip(normals @ light, -1, 1) ** 2
    col = base[labels] * shade[..., None]
    yy, xx = np.mgrid[0:h, 0:w]
    stripes = 0.08 * np.sin(xx / rng.uniform(6, 14) + rays[..., 1] * 5)
    col += stripes[..., None]
    for _ in range(3):  # posters: colour edges inside planes
        i0, j0 = rng.integers(h // 4, h // 2), rng.integers(0, w)
        hh, ww = rng.integers(h // 16, h // 8), rng.integers(w // 32, w // 16)
        jj = np.arange(j0, j0 + ww) % w
        col[i0:i0 + hh, jj] = rng.uniform(0, 1, 3)
    return (np.clip(col, 0, 1) * 255 + 0.5).astype(np.uint8)


def room_depth(dirs, *, seed=0, n_walls=None, n_boxes=2):
    """Exact depth (range, metres) of the room ``analytic_room(seed=seed, ...)``
    along unit directions ``dirs`` (..., 3): ground truth at any direction, such
    as a mesh's vertices."""
    surfaces = room_surfaces(np.random.default_rng(seed), n_walls=n_walls, n_boxes=n_boxes)
    dirs = np.asarray(dirs, np.float64)
    depth, _ = _cast(surfaces, dirs.reshape(-1, 1, 3))
    return depth.reshape(dirs.shape[:-1])


def analytic_room(h=256, *, seed=0, n_walls=None, n_boxes=2, blur_px=1.5):
    """A random analytic room as a bundle with exact ground truth.

    Parameters
    ----------
    h : int, optional
        Working height (W = 2h).
    seed : int, optional
        Every random choice follows it.
    n_walls : int or None, optional
        Number of walls, 5..8, or None (random).
    n_boxes : int, optional
        Boxes on the floor (fewer when they do not fit).
    blur_px : float, optional
        Gaussian σ in pixels applied to the true plane edges.

    Returns
    -------
    popup_cli.bundle.Bundle
        With ``rgb`` (h, 2h, 3) uint8, ``depth`` (h, 2h) float32 (metres, range
        along the ray, known everywhere), ``normals`` (h, 2h, 3) float32 (unit,
        facing the camera), ``boundary`` (h, 2h) float32 (1/m-like, ≥ 0, peak
        ≈ 5), ``labels`` (h, 2h) int32 (1..K, every pixel on a plane) and
        ``planes`` (K, 4) float32 (``[nx, ny, nz, d]``, d in metres), and
        ``meta["analytic"]`` (seed, counts, floor plan, camera height, ceiling
        y).
    """
    rng = np.random.default_rng(seed)
    w = 2 * h
    surfaces = room_surfaces(rng, n_walls=n_walls, n_boxes=n_boxes)
    rays = equirect_rays(h, w, np.float64)
    depth, which = _cast(surfaces, rays)
    if not np.isfinite(depth).all():
        raise RuntimeError("analytic room is not closed")  # a generator bug, not input
    visible = np.unique(which)
    remap = np.zeros(len(surfaces), dtype=np.int32)
    remap[visible] = np.arange(1, len(visible) + 1)
    labels = remap[which]
    planes = np.array([np.r_[surfaces[i]["n"], surfaces[i]["d"]] for i in visible])
    normals = planes[labels - 1, :3]
    edges = wrap_neighbours_differ(labels).astype(np.float64)
    pad = int(4 * blur_px) + 1
    boundary = ndimage.gaussian_filter(pad_wrap(edges, pad, pad), blur_px)[pad:-pad, pad:-pad]
    boundary *= 5.0 / max(boundary.max(), 1e-12)
    meta = new_meta(f"analytic_room(h={h}, seed={seed})")
    n_walls = next(i for i, s in enumerate(surfaces) if s.get("corners") is None)
    plan = [[float(s["corners"][0][0]), float(s["corners"][0][2])] for s in surfaces[:n_walls]]
    meta["analytic"] = {"seed": seed, "n_surfaces": len(surfaces), "n_planes": len(planes),
                        "floor_plan": plan, "camera_height": float(surfaces[n_walls]["d"]),
                        "ceiling_y": float(surfaces[n_walls + 1]["d"])}
    return Bundle({"rgb": _texture(h, w, labels, normals, rng),
                   "depth": depth.astype(np.float32),
                   "normals": normals.astype(np.float32),
                   "boundary": boundary.astype(np.float32),
                   "labels": labels.astype(np.int32),
                   "planes": planes.astype(np.float32)}, meta)


def add_noise(bundle, *, seed=0, depth_rel=0.02, normal_deg=5.0, boundary_rel=0.1,
              gaps=0, gap_radius=4):
    """A copy of ``bundle`` with network-like errors.

    Parameters
    ----------
    bundle : popup_cli.bundle.Bundle
        Needs ``depth``, ``normals`` and ``boundary`` (and ``labels`` with
        ``gaps``); not modified.
    seed : int, optional
        Every random choice follows it.
    depth_rel : float, optional
        Relative Gaussian depth noise (0.02 = 2 %).
    normal_deg : float, optional
        RMS angular normal noise in degrees.
    boundary_rel : float, optional
        Gaussian noise on the boundary map, relative to its maximum.
    gaps : int, optional
        Number of discs (radius ``gap_radius`` px) zeroed on true plane edges
        of the boundary map (left with noise only), each a place where two
        segments can leak together; the edges are found from ``labels``.
    gap_radius : int, optional
        Radius of each disc in pixels.

    Returns
    -------
    popup_cli.bundle.Bundle
        The noisy ``depth`` (H, W) float32 (metres), ``normals`` (H, W, 3)
        float32 (unit, turned to face the camera) and ``boundary`` (H, W)
        float32 (≥ 0); the other arrays (``labels``, ``planes``, ...) are the
        input's, and ``meta["noise"]`` records the parameters.
    """
    rng = np.random.default_rng(seed)
    depth = bundle["depth"] * (1 + depth_rel * rng.standard_normal(bundle["depth"].shape))
    n = bundle["normals"].astype(np.float64)
    n = n + np.tan(np.radians(normal_deg)) / np.sqrt(2) * rng.standard_normal(n.shape)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    h, w = depth.shape
    n = face_camera(n, equirect_rays(h, w, np.float64))[0]
    b = bundle["boundary"].astype(np.float64)
    peak = b.max()
    b = np.abs(b + boundary_rel * peak * rng.standard_normal(b.shape))
    if gaps:
        edge_px = np.flatnonzero(wrap_neighbours_differ(bundle["labels"]))
        yy, xx = np.mgrid[-gap_radius:gap_radius + 1, -gap_radius:gap_radius + 1]
        disc = yy ** 2 + xx ** 2 <= gap_radius ** 2
        for p in rng.choice(edge_px, size=gaps, replace=False):
            i, j = divmod(int(p), w)
            ii = np.clip(i + yy[disc], 0, h - 1)
            jj = (j + xx[disc]) % w
            b[ii, jj] = boundary_rel * peak * np.abs(rng.standard_normal(len(ii)))
    arrays = dict(bundle.arrays)
    arrays.update(depth=depth.astype(np.float32), normals=n.astype(np.float32),
                  boundary=b.astype(np.float32))
    meta = dict(bundle.meta)
    meta["noise"] = {"seed": seed, "depth_rel": depth_rel, "normal_deg": normal_deg,
                     "boundary_rel": boundary_rel, "gaps": gaps}
    return Bundle(arrays, meta)


def add_network_errors(bundle, *, seed=0, depth_lowfreq=0.06, normal_deg=11.0,
                       normal_bias_deg=5.0, blur_px=1.5, gaps=6):
    """A copy of ``bundle`` with errors like a network's, not like a sensor's:
    :func:`add_noise` (1 % depth, ``normal_deg`` pixel noise, boundary gaps), then
    a smooth relative depth error of RMS ``depth_lowfreq``, a smooth small rotation
    of the normals of RMS ``normal_bias_deg`` per axis, and every map blurred by
    ``blur_px`` (edges are soft). The blur averages most of the pixel noise away:
    on the analytic rooms the result is 7-8° of mean normal error, mostly the
    smooth bias, and 5 % mean relative depth error.

    Parameters
    ----------
    bundle : popup_cli.bundle.Bundle
        Needs ``depth``, ``normals`` and ``boundary`` (and ``labels`` unless
        ``gaps`` is 0); not modified.
    seed : int, optional
        Every random choice follows it.
    depth_lowfreq : float, optional
        RMS of the smooth relative depth error (0.06 = 6 %).
    normal_deg : float, optional
        RMS angular pixel noise of the normals in degrees (:func:`add_noise`).
    normal_bias_deg : float, optional
        RMS of the smooth rotation of the normals per axis, in degrees.
    blur_px : float, optional
        Gaussian σ in pixels of the blur applied to every map.
    gaps : int, optional
        Boundary gaps, as in :func:`add_noise`.

    Returns
    -------
    popup_cli.bundle.Bundle
        The degraded ``depth`` (H, W) float32 (metres), ``normals`` (H, W, 3)
        float32 (unit) and ``boundary`` (H, W) float32; the other arrays are the
        input's, and ``meta["noise"]`` records :func:`add_noise`'s parameters.
    """
    import cv2

    rng = np.random.default_rng([seed, 1])
    h, w = bundle["depth"].shape

    def smooth(shape=(4, 8)):
        # a random grid, interpolated bicubically with the columns wrapping (the grid
        # three periods wide, the middle one kept): the error is smooth across the ±180°
        # seam too, as a network's whose convolutions wrap (an unwrapped one jumped
        # there, a cliff in the depth that the layout took for a jog)
        g = np.tile(rng.standard_normal(shape), 3)
        f = cv2.resize(g, (3 * w, h), interpolation=cv2.INTER_CUBIC)[:, w:2 * w]
        return f / max(f.std(), 1e-12)

    def blur(a):  # Gaussian, the columns wrapping
        pad = int(math.ceil(4 * blur_px))
        return cv2.GaussianBlur(pad_wrap(a, 0, pad), (0, 0), blur_px)[:, pad:pad + w]

    b = add_noise(bundle, seed=seed, depth_rel=0.01, normal_deg=normal_deg, gaps=gaps)
    tilt = np.stack([smooth((3, 6)) for _ in range(3)], -1) * np.radians(normal_bias_deg)
    n = b["normals"].astype(np.float64)
    n = n + np.cross(tilt, n)
    n = blur(n)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
    b["normals"] = n.astype(np.float32)
    b["depth"] = (blur(b["depth"])
                  * (1 + depth_lowfreq * smooth())).astype(np.float32)
    b["boundary"] = blur(b["boundary"]).astype(np.float32)
    return b

