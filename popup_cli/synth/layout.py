"""Room layouts for ``popup synth``: floor plans, ceilings, doorways, furniture.

Everything is built from surfaces: a planar surface is a set of triangles with
one plane (n, d) and an in-plane texture basis; a curved surface (cylinder,
sphere) has no plane and carries its own analytic normal. The camera is at
the origin; y is up, the floor at y = −camera height.
"""

from __future__ import annotations

import numpy as np

from popup_cli.polygon import ccw, edge_distance, point_in_polygon

__all__ = ["Scene", "random_scene"]


class Scene:
    """Triangles (T, 3, 3) float64, the surface of each triangle, and surfaces.

    surfaces : list of dicts, ``kind`` "plane" (``n``, ``d``, ``origin``, ``u``,
        ``v``) or "cylinder"/"sphere" (``centre``, ``radius``; cylinders ``axis``
        is y), plus ``material`` and ``role`` (wall, floor, ceiling, furniture).
    """

    def __init__(self):
        self.tris, self.owner, self.surfaces = [], [], []
        self.lights, self.decals = [], []
        self.plain = False  # materials: 3 % random colours instead of 15 % (furnish "full")

    def add_surface(self, tris, surface):
        self.surfaces.append(surface)
        self.tris.append(np.asarray(tris, np.float64).reshape(-1, 3, 3))
        self.owner.append(np.full(len(self.tris[-1]), len(self.surfaces) - 1))
        return len(self.surfaces) - 1

    def quad(self, corners, role, material):
        """A planar quad (4, 3), counter-clockwise seen from its front."""
        c = np.asarray(corners, np.float64)
        n = np.cross(c[1] - c[0], c[2] - c[0])
        n /= np.linalg.norm(n)
        u = (c[1] - c[0]) / np.linalg.norm(c[1] - c[0])
        return self.add_surface([c[[0, 1, 2]], c[[0, 2, 3]]],
                                {"kind": "plane", "n": n, "d": -float(n @ c[0]), "origin": c[0],
                                 "u": u, "v": np.cross(n, u), "role": role,
                                 "material": material})

    def box(self, centre, size, yaw, role, material, skip_bottom=True):
        """An axis-aligned-in-yaw box: centre of its bottom face (x, y, z), size
        (sx, sy, sz)."""
        sx, sy, sz = size
        c, s = np.cos(yaw), np.sin(yaw)
        rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        pts = np.array([[x, y, z] for y in (0, sy) for z in (-sz / 2, sz / 2)
                        for x in (-sx / 2, sx / 2)]) @ rot.T + centre
        # index: y-level*4 + z*2 + x
        faces = {"top": [4, 6, 7, 5], "bottom": [0, 1, 3, 2], "front": [2, 3, 7, 6],
                 "back": [1, 0, 4, 5], "left": [0, 2, 6, 4], "right": [3, 1, 5, 7]}
        ids = []
        for name, q in faces.items():
            if name == "bottom" and skip_bottom:
                continue
            ids.append(self.quad(pts[q], role, material))
        return ids

    def cylinder(self, base, radius, height, role, material, segments=48):
        ang = np.linspace(0, 2 * np.pi, segments + 1)
        ring = np.stack([np.cos(ang), np.zeros_like(ang), np.sin(ang)], 1) * radius
        lo, hi = base + ring, base + ring + [0, height, 0]
        tris = []
        for k in range(segments):
            tris += [[lo[k], hi[k], hi[k + 1]], [lo[k], hi[k + 1], lo[k + 1]]]
        self.add_surface(tris, {"kind": "cylinder", "centre": np.asarray(base, float),
                                "radius": radius, "role": role, "material": material})
        top = [[base + [0, height, 0], hi[k + 1], hi[k]] for k in range(segments)]
        n = np.array([0.0, 1.0, 0.0])
        self.add_surface(top, {"kind": "plane", "n": n, "d": -float(base[1] + height),
                               "origin": base + [0, height, 0], "u": np.array([1.0, 0, 0]),
                               "v": np.array([0, 0, -1.0]), "role": role,
                               "material": material})

    def sphere(self, centre, radius, role, material, rings=24, segments=48):
        th = np.linspace(0, np.pi, rings + 1)[:, None]
        ph = np.linspace(0, 2 * np.pi, segments + 1)[None, :]
        p = np.stack([np.sin(th) * np.cos(ph), np.cos(th) * np.ones_like(ph),
                      np.sin(th) * np.sin(ph)], -1) * radius + centre
        tris = []
        for i in range(rings):
            for j in range(segments):
                tris += [[p[i, j], p[i + 1, j], p[i + 1, j + 1]],
                         [p[i, j], p[i + 1, j + 1], p[i, j + 1]]]
        self.add_surface(tris, {"kind": "sphere", "centre": np.asarray(centre, float),
                                "radius": radius, "role": role, "material": material})

    def arrays(self):
        return np.concatenate(self.tris), np.concatenate(self.owner)


#: Room size distributions (``popup synth --rooms``), each a uniform range: the half-extents
#: of the room's bounding rectangle (x, z), the radius of free polygons' corners and the
#: ceiling height, in metres. "home": the sizes of real homes' rooms (bathrooms of 2.4 ×
#: 2.2 m to living rooms of 6.8 × 6 m, 17 m² median; ceilings 2.3-3.1 m); "large": popup
#: synth's earlier default (4.4-9 × 4-7.6 m across, 39 m² median; ceilings 2.2-3.5 m), which made
#: the v2 network see real rooms too large. Scene i of a seed has the same plan kind in
#: both (drawn first); what follows depends on the sizes (furniture fits the walls).
ROOM_SIZES = {
    "home": {"a": (1.2, 3.4), "b": (1.1, 3.0), "radius": (1.3, 3.3), "ceiling": (2.3, 3.1)},
    "large": {"a": (2.2, 4.5), "b": (2.0, 3.8), "radius": (2.0, 4.5), "ceiling": (2.2, 3.5)},
}
ROOMS = tuple(ROOM_SIZES)


def check_rooms(rooms, name="rooms"):
    """``rooms`` if it names a size distribution of :data:`ROOM_SIZES`, else an
    InputError naming the option (``name``)."""
    if rooms not in ROOMS:
        from popup_cli.errors import InputError
        raise InputError(f"{name} must be one of {', '.join(ROOMS)}, got {rooms!r}")
    return rooms


def floor_plan(rng, rooms="home"):
    """A floor polygon (N, 2), counter-clockwise in x-z, metres, and its kind."""
    size = ROOM_SIZES[rooms]
    kind = rng.choice(["rect", "rect", "L", "T", "U", "chamfer", "polygon"])
    a, b = rng.uniform(*size["a"]), rng.uniform(*size["b"])
    cut = 1.0 if rooms == "large" else min(1.0, min(a, b) / 2.5)  # chamfers fit the room
    if kind == "rect":
        poly = [(-a, -b), (a, -b), (a, b), (-a, b)]
    elif kind == "L":
        cx, cz = rng.uniform(0.2, 0.6) * a, rng.uniform(0.2, 0.6) * b
        poly = [(-a, -b), (a, -b), (a, cz), (cx, cz), (cx, b), (-a, b)]
    elif kind == "T":
        w = rng.uniform(0.3, 0.6) * a
        cz = rng.uniform(0.0, 0.5) * b
        poly = [(-w, -b), (w, -b), (w, cz), (a, cz), (a, b), (-a, b), (-a, cz), (-w, cz)]
    elif kind == "U":
        w, dz = rng.uniform(0.25, 0.45) * a, rng.uniform(0.3, 0.6) * b
        poly = [(-a, -b), (a, -b), (a, b), (w, b), (w, b - dz), (-w, b - dz), (-w, b), (-a, b)]
    elif kind == "chamfer":
        poly = []
        for k, (x, z) in enumerate([(-a, -b), (a, -b), (a, b), (-a, b)]):
            if rng.random() < 0.6:
                s, t = rng.uniform(0.4, 1.2) * cut, rng.uniform(0.4, 1.2) * cut
                nx, nz = [(-a, -b), (a, -b), (a, b), (-a, b)][(k + 1) % 4]
                px, pz = [(-a, -b), (a, -b), (a, b), (-a, b)][k - 1]
                poly.append((x + np.sign(px - x) * s if px != x else x,
                             z + np.sign(pz - z) * s if pz != z else z))
                poly.append((x + np.sign(nx - x) * t if nx != x else x,
                             z + np.sign(nz - z) * t if nz != z else z))
            else:
                poly.append((x, z))
    else:  # a star-shaped polygon with 5..12 walls at arbitrary angles
        n = int(rng.integers(5, 13))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        while np.min(np.diff(np.r_[ang, ang[0] + 2 * np.pi])) < 0.25:
            ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        rad = rng.uniform(*size["radius"], n)
        poly = np.stack([rad * np.cos(ang), rad * np.sin(ang)], 1)
    return ccw(poly), str(kind)


def _camera_spot(rng, poly, blocked, clearance=0.5):
    lo, hi = poly.min(0), poly.max(0)
    for _ in range(500):
        x, z = rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1])
        if point_in_polygon(poly, x, z) and edge_distance(poly, x, z) > clearance and \
                all(np.hypot(x - bx, z - bz) > br + 0.35 for bx, bz, br in blocked):
            return x, z
    return float(np.mean(poly[:, 0])), float(np.mean(poly[:, 1]))


MATERIALS = {"wall": ["paint", "paint", "wallpaper"], "floor": ["wood", "tile", "carpet"],
             "ceiling": ["paint"], "furniture": ["wood", "paint", "fabric"]}


PALETTES = {  # linear RGB of common interior finishes, jittered per scene
    "wall": [(0.85, 0.83, 0.78), (0.92, 0.9, 0.86), (0.75, 0.76, 0.74), (0.8, 0.72, 0.6),
             (0.62, 0.7, 0.72), (0.72, 0.78, 0.66), (0.88, 0.78, 0.7), (0.55, 0.58, 0.62)],
    "floor": [(0.45, 0.3, 0.18), (0.6, 0.45, 0.3), (0.3, 0.2, 0.12), (0.7, 0.68, 0.62),
              (0.4, 0.4, 0.42), (0.55, 0.5, 0.42), (0.35, 0.32, 0.4), (0.78, 0.74, 0.66)],
    "ceiling": [(0.9, 0.9, 0.88)],
    "furniture": [(0.4, 0.26, 0.15), (0.6, 0.45, 0.28), (0.2, 0.2, 0.22), (0.85, 0.85, 0.82),
                  (0.3, 0.35, 0.5), (0.55, 0.2, 0.18), (0.45, 0.5, 0.35), (0.7, 0.6, 0.45)],
}


WHITES = [(0.92, 0.91, 0.88), (0.9, 0.88, 0.83), (0.88, 0.85, 0.78), (0.86, 0.82, 0.74),
          (0.93, 0.93, 0.92), (0.84, 0.84, 0.82), (0.87, 0.83, 0.77)]
MATERIALS["trim"] = ["paint"]
PALETTES["trim"] = [(0.9, 0.9, 0.88)]


FURNISH = ("sparse", "full")


def check_furnish(furnish, name="furnish"):
    """``furnish`` if it is one of :data:`FURNISH`, else an InputError naming the
    option (``name``)."""
    if furnish not in FURNISH:
        from popup_cli.errors import InputError
        raise InputError(f"{name} must be one of {', '.join(FURNISH)}, got {furnish!r}")
    return furnish


def _material(rng, role, plain=False):
    """A material of ``role``: a palette colour, jittered; 15 % a random colour, 3 %
    when ``plain`` (furnish "full": homes rarely have a purple carpet)."""
    kind = str(rng.choice(MATERIALS[role]))
    pal = PALETTES[role]
    base = np.clip(np.array(pal[int(rng.integers(len(pal)))]) * rng.uniform(0.85, 1.15, 3),
                   0, 1) if rng.random() < (0.97 if plain else 0.85) else \
        rng.uniform(0.25, 0.9, 3)
    if role == "ceiling":
        base = np.full(3, rng.uniform(0.75, 0.95)) * rng.uniform(0.95, 1.0, 3)
    if role == "wall" and rng.random() < 0.7:  # most homes: white, off-white, beige paint
        kind = "paint"
        base = np.clip(np.array(WHITES[int(rng.integers(len(WHITES)))])
                       * rng.uniform(0.93, 1.05), 0, 1)
    if role == "trim":
        kind, base = "paint", np.full(3, rng.uniform(0.85, 0.95)) * rng.uniform(0.97, 1.0, 3)
    return {"kind": kind, "base": base, "alt": np.clip(base * rng.uniform(0.5, 1.3, 3), 0, 1),
            "scale": rng.uniform(0.08, 0.6), "phase": rng.uniform(0, 100, 4)}


#: furnish "full": what real homes hold most, drawn more often
FULL_KINDS = ["cabinet", "cabinet", "bed", "table", "table", "sofa", "sofa", "shelf", "shelf",
              "wallbox", "column", "stairs", "door", "doorframe", "doorframe", "lamp", "vase",
              "globe"]


def random_scene(rng, rooms="home", furnish="sparse"):
    """A random room around a camera at the origin, as a :class:`Scene`; ``rooms``
    names its size distribution in :data:`ROOM_SIZES`; ``furnish`` "sparse" (2-8
    pieces, popup synth's scenes before) or "full" (6-14 pieces, mostly of what homes
    hold, pictures, frames and a TV on the walls, a rug, 3 % random colours instead of
    15 %: real rooms are full)."""
    full = check_furnish(furnish) == "full"
    scene = Scene()
    scene.plain = full
    poly, plan = floor_plan(rng, rooms)
    cam_h = rng.uniform(1.2, 1.7)  # a tripod or a hand-held 360° camera
    ceil = rng.uniform(*ROOM_SIZES[rooms]["ceiling"])
    # furniture footprints first (in floor-plan coordinates), then the camera
    pieces, blocked = [], []
    want = int(rng.integers(6, 15) if full else rng.integers(2, 9))
    # full: up to four tries per piece (small rooms turn many away), until ``want`` stand
    for _ in range(4 * want if full else want):
        if full and len(pieces) == want:
            break
        k = int(rng.integers(len(poly)))
        p0, p1 = poly[k], poly[(k + 1) % len(poly)]
        length = np.linalg.norm(p1 - p0)
        if length < 1.0:
            continue
        along = (p1 - p0) / length
        inward = np.array([-along[1], along[0]])
        kind = str(rng.choice(FULL_KINDS if full else
                              ["cabinet", "bed", "table", "sofa", "shelf", "wallbox",
                               "column", "stairs", "door", "doorframe", "lamp", "vase",
                               "globe"]))
        w = min(rng.uniform(0.5, 1.8), length - 0.3)
        dep = rng.uniform(0.35, 0.9) if kind not in ("bed",) else rng.uniform(1.5, 2.1)
        t = rng.uniform(w / 2 + 0.1, length - w / 2 - 0.1) if length > w + 0.2 else length / 2
        off = 0.02 if kind not in ("table", "lamp", "vase", "globe") else rng.uniform(0.3, 1.5)
        centre = p0 + along * t + inward * (off + dep / 2)
        yaw = -np.arctan2(along[1], along[0])
        if not point_in_polygon(poly, *centre) or edge_distance(poly, *centre) < dep / 2 - 0.01 or \
                any(np.hypot(*(centre - [bx, bz])) < br + max(w, dep) / 2 for bx, bz, br in
                    blocked):
            continue
        blocked.append((centre[0], centre[1], max(w, dep) / 2))
        pieces.append((kind, centre, w, dep, yaw, along, inward))
    cx, cz = _camera_spot(rng, poly, blocked)
    poly = poly - [cx, cz]
    y0, y1 = -cam_h, ceil - cam_h
    lo, hi = poly.min(0) - 0.5, poly.max(0) + 0.5
    top = y1 + 8.0  # walls reach above any ceiling; what is above is never seen
    fmat = _material(rng, "floor", full)
    # a doorway into a second room, sometimes (rectangular plans only)
    door_wall = int(rng.integers(4)) if plan == "rect" and rng.random() < 0.35 else -1
    wmat = _material(rng, "wall", full)
    for k in range(len(poly)):
        (x0, z0), (x1, z1) = poly[k], poly[(k + 1) % len(poly)]
        length = np.hypot(x1 - x0, z1 - z0)
        if k == door_wall and length > 2.0:
            dw, dh = rng.uniform(0.8, 1.2), rng.uniform(2.0, 2.15)
            s0 = rng.uniform(0.3, length - dw - 0.3) / length
            s1 = s0 + dw / length
            pa = (x0 + (x1 - x0) * s0, z0 + (z1 - z0) * s0)
            pb = (x0 + (x1 - x0) * s1, z0 + (z1 - z0) * s1)
            for (ax, az), (bx, bz) in (((x0, z0), pa), (pb, (x1, z1))):
                scene.quad([(ax, y0, az), (bx, y0, bz), (bx, top, bz), (ax, top, az)], "wall", wmat)
            scene.quad([(pa[0], y0 + dh, pa[1]), (pb[0], y0 + dh, pb[1]), (pb[0], top, pb[1]),
                        (pa[0], top, pa[1])], "wall", wmat)
            # the second room behind the opening
            out = np.array([z1 - z0, -(x1 - x0)]) / length  # outward (CCW plan)
            depth2 = rng.uniform(2.0, 4.0)
            q0, q1 = np.array([x0, z0]), np.array([x1, z1])
            r0, r1 = q0 + out * depth2, q1 + out * depth2
            wmat2 = _material(rng, "wall", full)
            for (ax, az), (bx, bz) in ((q1, r1), (r1, r0), (r0, q0)):
                scene.quad([(ax, y0, az), (bx, y0, bz), (bx, top, bz), (ax, top, az)][::-1],
                           "wall", wmat2)
            lo = np.minimum(lo, np.minimum(r0, r1) - 0.5)
            hi = np.maximum(hi, np.maximum(r0, r1) + 0.5)
        else:
            scene.quad([(x0, y0, z0), (x1, y0, z1), (x1, top, z1), (x0, top, z0)], "wall", wmat)
    scene.quad([(lo[0], y0, lo[1]), (hi[0], y0, lo[1]), (hi[0], y0, hi[1]), (lo[0], y0, hi[1])],
               "floor", fmat)
    if rng.random() < 0.8:  # baseboards: a thin white slab along each wall at the floor
        tmat = _material(rng, "trim", full)
        bh, bd = rng.uniform(0.07, 0.15), rng.uniform(0.012, 0.022)
        for k in range(len(poly)):
            if k == door_wall:
                continue
            p0, p1 = poly[k], poly[(k + 1) % len(poly)]
            length = float(np.linalg.norm(p1 - p0))
            along = (p1 - p0) / length
            inward = np.array([-along[1], along[0]])
            mid = (p0 + p1) / 2 + inward * bd / 2
            scene.box(np.array([mid[0], y0, mid[1]]), (length, bh, bd),
                      -np.arctan2(along[1], along[0]), "trim", tmat)
    style = _ceiling(scene, rng, lo, hi, y0, y1)
    for kind, centre, w, dep, yaw, along, inward in pieces:
        _furniture(scene, rng, kind, np.array([centre[0] - cx, y0, centre[1] - cz]), w, dep,
                   yaw, ceil, along, inward)
    if full:
        _decor(scene, rng, poly, y0, y1, door_wall)
    for _ in range(int(rng.integers(1, 4))):  # ceiling lights
        x, z = rng.uniform(poly[:, 0].min(), poly[:, 0].max()), \
            rng.uniform(poly[:, 1].min(), poly[:, 1].max())
        if point_in_polygon(poly, x, z):
            scene.lights.append({"pos": np.array([x, y1 - 0.15, z]),
                                 "power": rng.uniform(4, 14),
                                 "colour": np.array([1.0, rng.uniform(0.85, 1.0),
                                                     rng.uniform(0.65, 1.0)])})
    if not scene.lights:
        scene.lights.append({"pos": np.array([0.0, y1 - 0.15, 0.0]), "power": 8.0,
                             "colour": np.ones(3)})
    scene.meta = {"plan": plan, "rooms": rooms, "walls": len(poly), "camera_height": float(cam_h),
                  "ceiling": style, "doorway": door_wall >= 0,
                  "furniture": [p[0] for p in pieces],
                  # the true room: its walls' footprint (x, z) around the camera, CCW, m
                  "floor_plan": [[round(float(x), 6), round(float(z), 6)] for x, z in poly],
                  "ceiling_y": round(float(y1), 6)}
    return scene


def _decor(scene, rng, poly, y0, y1, door_wall):
    """Furnish "full": pictures and frames (and now and then a TV) hung on the walls,
    and a rug on the floor."""
    for k in range(len(poly)):
        p0, p1 = poly[k], poly[(k + 1) % len(poly)]
        length = float(np.linalg.norm(p1 - p0))
        if k == door_wall or length < 1.2:
            continue
        along = (p1 - p0) / length
        inward = np.array([-along[1], along[0]])
        yaw = -np.arctan2(along[1], along[0])
        for _ in range(int(rng.integers(0, 3))):
            tv = rng.random() < 0.15
            w = rng.uniform(0.9, 1.4) if tv else rng.uniform(0.3, 1.1)
            h = w * 0.56 if tv else rng.uniform(0.25, 0.9)
            if w > length - 0.4:
                continue
            t = rng.uniform(w / 2 + 0.2, length - w / 2 - 0.2)
            dep = rng.uniform(0.04, 0.07) if tv else rng.uniform(0.015, 0.04)
            bottom = y0 + (rng.uniform(0.9, 1.3) if tv else rng.uniform(1.1, 1.7))
            if bottom + h > y1 - 0.1:
                continue
            mid = p0 + along * t + inward * (dep / 2 + 0.005)
            mat = _material(rng, "furniture", True)
            if tv:
                mat = {**mat, "kind": "paint", "base": np.full(3, rng.uniform(0.02, 0.05))}
            else:
                mat = {**mat, "kind": "wallpaper", "alt": rng.uniform(0.05, 0.95, 3),
                       "scale": rng.uniform(0.0, 0.2)}  # busy: a picture
            scene.box(np.array([mid[0], bottom, mid[1]]), (w, h, dep), yaw, "furniture", mat,
                      skip_bottom=False)
    if rng.random() < 0.6:  # a rug, along the room's longest wall
        edges = np.roll(poly, -1, axis=0) - poly
        k = int(np.argmax(np.hypot(edges[:, 0], edges[:, 1])))
        yaw = -np.arctan2(edges[k, 1], edges[k, 0])
        for _ in range(20):
            c = rng.uniform(poly.min(0), poly.max(0))
            size = (rng.uniform(1.0, 3.0), 0.012, rng.uniform(0.7, 2.0))
            if point_in_polygon(poly, *c) and edge_distance(poly, *c) > max(size) / 2:
                scene.box(np.array([c[0], y0, c[1]]), size, yaw, "furniture",
                          _material(rng, "floor", True))
                break


def _ceiling(scene, rng, lo, hi, y0, y1):
    """A flat, sloped or stepped ceiling over the box lo..hi (x-z); its style."""
    style = rng.choice(["flat", "flat", "sloped", "stepped"])
    cmat = _material(rng, "ceiling", scene.plain)
    if style == "sloped":
        tilt = np.radians(rng.uniform(6, 18))
        axis = rng.uniform(0, np.pi)
        grad = np.tan(tilt) * np.array([np.cos(axis), np.sin(axis)])

        def cy(x, z):
            return y1 + grad[0] * x + grad[1] * z

        corners = [(lo[0], lo[1]), (lo[0], hi[1]), (hi[0], hi[1]), (hi[0], lo[1])]
        lift = max(0.0, y0 + 2.1 - min(cy(*c) for c in corners))
        scene.quad([(x, cy(x, z) + lift, z) for x, z in corners], "ceiling", cmat)
    elif style == "stepped":
        xs = rng.uniform(lo[0] + 1.0, hi[0] - 1.0)
        y2 = y1 + rng.choice([-1, 1]) * rng.uniform(0.25, 0.6)
        y2 = max(y2, y0 + 2.1)
        scene.quad([(lo[0], y1, lo[1]), (lo[0], y1, hi[1]), (xs, y1, hi[1]), (xs, y1, lo[1])],
                   "ceiling", cmat)
        scene.quad([(xs, y2, lo[1]), (xs, y2, hi[1]), (hi[0], y2, hi[1]), (hi[0], y2, lo[1])],
                   "ceiling", cmat)
        a, b = sorted((y1, y2))
        step = [(xs, a, lo[1]), (xs, a, hi[1]), (xs, b, hi[1]), (xs, b, lo[1])]
        scene.quad(step if y2 > y1 else step[::-1], "ceiling", cmat)
    else:
        scene.quad([(lo[0], y1, lo[1]), (lo[0], y1, hi[1]), (hi[0], y1, hi[1]), (hi[0], y1, lo[1])],
                   "ceiling", cmat)
    return str(style)


def _furniture(scene, rng, kind, base, w, dep, yaw, ceil, along, inward):
    """Add one piece of furniture standing at ``base`` (centre of its footprint)."""
    plain = scene.plain
    mat = _material(rng, "furniture", plain)
    r = "furniture"
    if kind == "cabinet":
        scene.box(base, (w, rng.uniform(0.5, 2.0), dep), yaw, r, mat)
    elif kind == "bed":
        h = rng.uniform(0.4, 0.6)
        scene.box(base, (w, h, dep), yaw, r, mat)
        head = base - np.array([inward[0], 0, inward[1]]) * (dep / 2 - 0.03)
        scene.box(head, (w, h + rng.uniform(0.4, 0.7), 0.06), yaw, r, _material(rng, r, plain))
    elif kind == "table":
        h = rng.uniform(0.68, 0.78)
        scene.box(base + [0, h - 0.04, 0], (w, 0.04, dep), yaw, r, mat, skip_bottom=False)
        c, s = np.cos(yaw), np.sin(yaw)
        for ex in (-1, 1):
            for ez in (-1, 1):
                off = np.array([ex * (w / 2 - 0.06), 0, ez * (dep / 2 - 0.06)])
                off = np.array([c * off[0] + s * off[2], 0, -s * off[0] + c * off[2]])
                scene.box(base + off, (0.05, h - 0.04, 0.05), yaw, r, mat)
    elif kind == "sofa":
        scene.box(base, (w, 0.42, dep), yaw, r, mat)
        back = base - np.array([inward[0], 0, inward[1]]) * (dep / 2 - 0.08)
        scene.box(back, (w, 0.85, 0.16), yaw, r, mat)
    elif kind == "shelf":
        h = rng.uniform(1.2, 2.0)
        c, s = np.cos(yaw), np.sin(yaw)
        for ex in (-1, 1):
            off = np.array([c * ex * (w / 2 - 0.01), 0, -s * ex * (w / 2 - 0.01)])
            scene.box(base + off, (0.02, h, dep), yaw, r, mat)
        for k in range(int(rng.integers(3, 6))):
            scene.box(base + [0, k * h / 4, 0], (w - 0.04, 0.02, dep), yaw, r, mat,
                      skip_bottom=False)
    elif kind == "wallbox":
        scene.box(base + [0, rng.uniform(1.2, 1.8), 0], (w * 0.6, rng.uniform(0.3, 0.7),
                                                           min(dep, 0.35)), yaw, r, mat,
                  skip_bottom=False)
    elif kind == "column":
        scene.box(base, (0.4, ceil + 1.5, 0.4), yaw, r, _material(rng, "wall", plain))
    elif kind == "stairs":
        n = int(rng.integers(4, 8))
        for k in range(n):
            back = base + np.array([inward[0], 0, inward[1]]) * (-dep / 2 + (k + 0.5) * dep / n)
            scene.box(back, (w, 0.18 * (n - k), dep / n), yaw, r, mat)
    elif kind == "door":
        hinge = base - np.array([inward[0], 0, inward[1]]) * (dep / 2)
        ajar = yaw + rng.uniform(0.3, 1.2) * rng.choice([-1, 1])
        c, s = np.cos(ajar), np.sin(ajar)
        centre = hinge + np.array([c, 0, -s]) * 0.45
        scene.box(centre, (0.9, 2.0, 0.04), ajar, r, mat)
    elif kind == "doorframe":  # a closed door set in a frame proud of the wall
        wall = base - np.array([inward[0], 0, inward[1]]) * (dep / 2)
        c, s = np.cos(yaw), np.sin(yaw)
        for ex in (-1, 1):
            off = np.array([c * ex * 0.5, 0, -s * ex * 0.5])
            scene.box(wall + off + np.array([inward[0], 0, inward[1]]) * 0.04,
                      (0.08, 2.1, 0.08), yaw, r, mat)
        scene.box(wall + np.array([inward[0], 0, inward[1]]) * 0.04 + [0, 2.05, 0],
                  (1.08, 0.08, 0.08), yaw, r, mat)
        scene.box(wall + np.array([inward[0], 0, inward[1]]) * 0.015, (0.92, 2.02, 0.03), yaw,
                  r, _material(rng, r, plain))
    elif kind == "lamp":
        scene.cylinder(base, rng.uniform(0.1, 0.25), rng.uniform(0.8, 1.6), r, mat)
    elif kind == "vase":
        scene.cylinder(base, rng.uniform(0.12, 0.3), rng.uniform(0.3, 0.7), r, mat)
    else:  # globe
        rad = rng.uniform(0.15, 0.35)
        scene.sphere(base + [0, rad + rng.uniform(0.0, 0.6), 0], rad, r, mat)
