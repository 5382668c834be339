"""Ray-cast a :class:`~popup_cli.synth.layout.Scene` into an equirectangular
bundle: exact depth, normals and plane labels, and a photo-like panorama
(procedural textures, point lights with cast shadows, ambient occlusion, camera
exposure, white balance, noise, blur, JPEG artefacts, a tripod blob)."""

from __future__ import annotations

import cv2
import numpy as np

from popup_cli.sphere import equirect_rays, face_camera

__all__ = ["cast_scene", "cast_directions", "shade"]


class OpenSceneError(RuntimeError):
    """Some rays left the room: the generator made an open scene."""


def _o3d_scene(tris):
    import open3d as o3d

    verts = tris.reshape(-1, 3).astype(np.float32)
    faces = np.arange(len(verts), dtype=np.uint32).reshape(-1, 3)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(verts), o3d.core.Tensor(faces))
    return scene


def _cast(o3d_scene, origins, dirs):
    import open3d as o3d

    rays = np.concatenate([origins, dirs], axis=-1).astype(np.float32)
    return o3d_scene.cast_rays(o3d.core.Tensor(rays))


def cast_scene(scene, h, w, rotation=None):
    """Exact geometry of ``scene`` seen from the origin.

    rotation : optional (3, 3), DESIGN.md §7's R of a tilted camera: the camera's
        pixel with ray b looks along R·b in the scene (level) frame. Points and
        normals are returned in the scene frame.

    Returns dict: depth (H, W) float32 range in metres, normals (H, W, 3)
    float32 facing the camera, surface (H, W) int64 index into
    ``scene.surfaces``, points (H, W, 3) float64, and the Open3D scene.
    """
    rays = equirect_rays(h, w, np.float64)
    if rotation is not None:
        rays = rays @ np.ascontiguousarray(np.asarray(rotation, np.float64).T)
    geo = cast_directions(scene, rays)
    geo["depth"] = geo["depth"].astype(np.float32)
    return geo


def cast_directions(scene, rays):
    """Exact geometry of ``scene`` (a :class:`popup_cli.synth.layout.Scene`) seen
    from the origin along unit directions ``rays`` (..., 3): the room ray caster
    of popup's synthetic scenes and analytic rooms. Open3D finds the triangle hit;
    on planar surfaces the range is then the exact ``−d / (n·b)`` of the surface's
    plane (not Open3D's float32 t), on cylinders and spheres the normal is the
    exact radial one.

    Returns dict: depth (...) float64 range in metres, normals (..., 3) float32
    facing the camera, surface (...) int64 index into ``scene.surfaces``, points
    (..., 3) float64, planar (...) bool, and the Open3D scene.
    """
    tris, owner = scene.arrays()
    o3d_scene = _o3d_scene(tris)
    rays = np.asarray(rays, np.float64)
    hit = _cast(o3d_scene, np.zeros_like(rays), rays)
    t = hit["t_hit"].numpy().astype(np.float64)
    prim = hit["primitive_ids"].numpy().astype(np.int64)
    if not np.isfinite(t).all() or (prim == o3d_scene.INVALID_ID).any():
        raise OpenSceneError("rays escaped the room")
    surf = owner[prim]
    pts = rays * t[..., None]
    normals = np.zeros_like(pts)
    depth = t.copy()
    kinds = np.array([s["kind"] for s in scene.surfaces])
    k = kinds[surf]
    planar = k == "plane"
    if planar.any():
        nd = np.array([np.r_[s["n"], s["d"]] if s["kind"] == "plane" else np.zeros(4)
                       for s in scene.surfaces])
        n = nd[surf[planar], :3]
        d = nd[surf[planar], 3]
        nb = np.einsum("ij,ij->i", n, rays[planar])
        depth[planar] = -d / nb  # exact range on the analytic plane, not float32 t
        normals[planar] = n
    for kind in ("cylinder", "sphere"):
        m = k == kind
        if m.any():
            cen = np.array([s.get("centre", np.zeros(3)) for s in scene.surfaces])[surf[m]]
            radial = pts[m] - cen
            if kind == "cylinder":
                radial[:, 1] = 0
            normals[m] = radial / np.linalg.norm(radial, axis=1, keepdims=True)
    normals = face_camera(normals, rays)[0]
    pts = rays * depth[..., None]
    return {"depth": depth, "normals": normals.astype(np.float32),
            "surface": surf, "points": pts, "scene": o3d_scene, "planar": planar}


def _value_noise(u, v, scale, phase):
    return (np.sin(u / scale + phase[0]) * np.sin(v / (scale * 1.3) + phase[1]) +
            0.5 * np.sin(u / (scale * 0.37) + v / (scale * 0.53) + phase[2]))


def _hash_noise(u, v, cell):
    iu, iv = np.floor(u / cell), np.floor(v / cell)
    return np.modf(np.sin(iu * 12.9898 + iv * 78.233) * 43758.5453)[0] % 1.0


def _albedo(scene, surf, pts, rng):
    """Per-pixel albedo (H, W, 3) from each surface's procedural material, in
    the surface's own coordinates, so texture edges are not plane edges."""
    h, w = surf.shape
    out = np.zeros((h, w, 3))
    for idx in np.unique(surf):
        m = surf == idx
        s = scene.surfaces[idx]
        p = pts[m]
        if s["kind"] == "plane":
            rel = p - s["origin"]
            u, v = rel @ s["u"], rel @ s["v"]
        else:
            rel = p - s["centre"]
            u, v = np.arctan2(rel[:, 2], rel[:, 0]) * s["radius"], rel[:, 1]
        mat = s["material"]
        base, alt, sc, ph = mat["base"], mat["alt"], mat["scale"], mat["phase"]
        kind = mat["kind"]
        if kind == "wood":
            t = 0.5 + 0.5 * np.sin(v / (0.02 + 0.05 * sc) + 2 * np.sin(u * 1.7 + ph[0]))
            col = base + (alt - base) * t[:, None] * 0.6
            plank = (np.floor(v / (0.1 + 0.2 * sc)) % 2)[:, None]
            col = col * (0.9 + 0.1 * plank)
        elif kind == "tile":
            size = 0.2 + 0.4 * sc
            grout = (np.mod(u, size) < 0.01) | (np.mod(v, size) < 0.01)
            col = np.where(grout[:, None], base * 0.45, base * (0.92 + 0.08 *
                                                                 _hash_noise(u, v, size)[:, None]))
        elif kind == "carpet":
            col = base * (0.8 + 0.2 * _hash_noise(u, v, 0.004)[:, None]) * \
                (0.92 + 0.08 * _value_noise(u, v, 0.3, ph)[:, None])
        elif kind == "wallpaper":
            t = (np.sin(u / (0.03 + 0.1 * sc) + ph[0]) > 0.3).astype(float)
            dots = (np.sin(u / 0.04) * np.sin(v / 0.04) > 0.7).astype(float) * (ph[1] > 50)
            col = base + (alt - base) * np.maximum(t, dots)[:, None]
        elif kind == "fabric":
            col = base * (0.85 + 0.15 * _hash_noise(u, v, 0.003)[:, None])
        else:  # paint
            col = base * (0.95 + 0.05 * _value_noise(u, v, 0.8, ph)[:, None])
        out[m] = col
    # posters and windows on walls: colour edges inside planes
    walls = [i for i, s in enumerate(scene.surfaces) if s["role"] == "wall"]
    for _ in range(int(rng.integers(1, 5))):
        idx = int(rng.choice(walls))
        m = surf == idx
        if not m.any():
            continue
        s = scene.surfaces[idx]
        rel = pts[m] - s["origin"]
        u, v = rel @ s["u"], rel @ s["v"]
        cu, cv = rng.uniform(u.min(), u.max()), rng.uniform(-0.3, 0.6)
        hw, hh = rng.uniform(0.2, 0.7), rng.uniform(0.2, 0.6)
        inside = (np.abs(u - cu) < hw) & (np.abs(v - (cv + np.median(v))) < hh)
        if rng.random() < 0.55:  # a window: a white frame round a bright, often blown-out view
            vc = cv + np.median(v)
            frame = inside & ((np.abs(u - cu) > hw - 0.05) | (np.abs(v - vc) > hh - 0.05))
            sky = np.array([0.75, 0.85, 1.0]) * rng.uniform(1.5, 3.0)
            col = np.where(frame[:, None], 0.9, sky)
            glass = np.zeros(m.sum(), bool)
            glass[inside & ~frame] = True
            scene.decals.append({"kind": "window", "surface": idx, "u": (cu, hw - 0.05),
                                 "v": (vc, hh - 0.05), "pixels": np.flatnonzero(m)[glass],
                                 "emission": np.array([0.85, 0.92, 1.0])
                                 * rng.uniform(1.2, 4.0)})
        else:
            col = np.tile(rng.uniform(0, 1, 3), (len(u), 1)) * \
                (0.7 + 0.3 * (np.sin(u * 9 + v * 7) > 0))[:, None]
        cur = out[m]
        cur[inside] = col[inside]
        out[m] = cur
    return out


def _sunlight(scene, geo, start, n, rng):
    """A directional sun through one of the windows (sometimes): every pixel whose
    ray towards the sun leaves the room through that window's glass, unblocked,
    gets it. Returns (H, W, 3) irradiance."""
    h, w = geo["depth"].shape
    windows = [d for d in scene.decals if d["kind"] == "window"]
    if not windows or rng.random() > 0.6:
        return np.zeros((h, w, 3))
    win = windows[int(rng.integers(len(windows)))]
    s = scene.surfaces[win["surface"]]
    wn = s["n"]  # into the room
    el = np.radians(rng.uniform(15, 55))
    tangent = np.cross([0.0, 1.0, 0.0], wn)
    tangent /= max(np.linalg.norm(tangent), 1e-9)
    sun = -wn * np.cos(el) + np.array([0.0, 1.0, 0.0]) * np.sin(el) \
        + tangent * rng.uniform(-0.6, 0.6)
    sun /= np.linalg.norm(sun)
    pts = geo["points"]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -(pts @ wn + s["d"]) / (sun @ wn)
    q = pts + t[..., None] * sun
    rel = q - s["origin"]
    u, v = rel @ s["u"], rel @ s["v"]
    through = (t > 1e-3) & (np.abs(u - win["u"][0]) < win["u"][1]) & \
        (np.abs(v - win["v"][0]) < win["v"][1])
    out = np.zeros((h, w, 3))
    if not through.any():
        return out
    hit = _cast(geo["scene"], start[through], np.broadcast_to(sun, (int(through.sum()), 3)))
    free = hit["t_hit"].numpy() >= t[through] - 1e-2
    lam = np.clip(n[through] @ sun, 0, None)
    power = rng.uniform(2.0, 6.0) * np.array([1.0, 0.95, rng.uniform(0.8, 0.9)])
    out[through] = (lam * free)[:, None] * power
    return out


def _emitters(scene, geo, rng):
    """Window glass and ceiling lamp discs seen directly: (H, W, 3) radiance
    (0 elsewhere), in units of the metered exposure (1 = a well-lit white wall)."""
    h, w = geo["depth"].shape
    out = np.zeros((h * w, 3))
    for d in scene.decals:
        if d["kind"] == "window":
            out[d["pixels"]] = d["emission"]
    pts = geo["points"].reshape(-1, 3)
    roles = np.array([s["role"] for s in scene.surfaces])[geo["surface"].ravel()]
    ceiling = roles == "ceiling"
    for lt in scene.lights:
        r = rng.uniform(0.08, 0.22)
        near = ceiling & (np.hypot(pts[:, 0] - lt["pos"][0], pts[:, 2] - lt["pos"][2]) < r)
        out[near] = lt["colour"] * rng.uniform(2.0, 6.0)
    return out.reshape(h, w, 3)


def shade(scene, geo, rng, *, ao_rays=2, ao_radius=0.4):
    """A photo-like uint8 RGB panorama of the cast scene."""
    h, w = geo["depth"].shape
    pts, n = geo["points"], geo["normals"].astype(np.float64)
    albedo = _albedo(scene, geo["surface"], pts, rng)
    o3d_scene = geo["scene"]
    start = pts + n * 2e-3
    light = np.zeros((h, w, 3))
    for lt in scene.lights:
        to = lt["pos"] - pts
        dist = np.linalg.norm(to, axis=-1)
        dirs = to / dist[..., None]
        hit = _cast(o3d_scene, start, dirs)
        lit = hit["t_hit"].numpy() >= dist - 5e-3
        lam = np.clip(np.einsum("ijk,ijk->ij", n, dirs), 0, None)
        light += (lt["power"] * lam * lit / np.maximum(dist, 0.3) ** 2)[..., None] * lt["colour"]
    # ambient occlusion: short random rays in the hemisphere around the normal
    occl = np.zeros((h, w))
    for _ in range(ao_rays):
        v = rng.standard_normal((h, w, 3))
        v /= np.linalg.norm(v, axis=-1, keepdims=True)
        v = np.where((np.einsum("ijk,ijk->ij", v, n) < 0)[..., None], -v, v)
        hit = _cast(o3d_scene, start, v)
        occl += hit["t_hit"].numpy() < ao_radius
    occl = cv2.GaussianBlur(occl / ao_rays, (0, 0), 1.5)  # few rays: denoise the estimate
    ambient = rng.uniform(0.25, 0.5) * (1 - 0.6 * occl)
    light += _sunlight(scene, geo, start, n, rng)
    radiance = albedo * (ambient[..., None] + light)
    emissive = _emitters(scene, geo, rng)
    glow = emissive.any(-1)
    # camera: exposure (metered on the lit surfaces, so windows and lamps blow out),
    # white balance, tone curve, gamma, blur, sensor noise, tripod, JPEG
    ref = np.percentile(radiance[~glow] if (~glow).any() else radiance, 97)
    radiance *= rng.uniform(0.6, 1.1) / max(ref, 1e-6)
    radiance[glow] = emissive[glow]
    radiance *= rng.uniform(0.85, 1.15, 3)
    if rng.random() < 0.5:  # a filmic shoulder instead of a hard clip
        white = rng.uniform(1.5, 4.0)
        radiance = radiance * (1 + radiance / white ** 2) / (1 + radiance)
    img = np.clip(radiance, 0, 1) ** (1 / 2.2)
    sigma = rng.uniform(0, 1.0)
    if sigma > 0.3:
        img = cv2.GaussianBlur(img, (0, 0), sigma)
    img = img + rng.uniform(0.0, 0.03) * rng.standard_normal(img.shape)
    if rng.random() < 0.5:
        rows = np.arange(h)
        lat = np.pi / 2 - (rows + 0.5) / h * np.pi
        blob = np.clip((np.radians(rng.uniform(65, 78)) + lat) / np.radians(6), 0, 1)
        img *= (1 - (1 - rng.uniform(0.05, 0.25)) * (1 - blob))[:, None, None]
    img = (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)
    q = int(rng.integers(60, 96))
    ok, buf = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, q])
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)[..., ::-1].copy()
