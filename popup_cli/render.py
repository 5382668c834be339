"""Render meshes to images without a GPU or a display (Open3D ray casting).

Used to look at results: a perspective view from any eye point, shaded by the
mesh's vertex colours and a head light.
"""

from __future__ import annotations

import numpy as np

from popup_cli.sphere import vector_length

__all__ = ["look_at_rays", "project_points", "raycast_scene", "render_mesh"]


def _basis(eye, target, up):
    """The eye and the unit forward, right and up axes of a camera looking at target."""
    eye, target, up = (np.asarray(a, np.float64) for a in (eye, target, up))
    fwd = target - eye
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, up)
    if np.linalg.norm(right) < 1e-6:
        right = np.cross(fwd, (0.0, 0.0, -1.0))
    right /= np.linalg.norm(right)
    return eye, fwd, right, np.cross(right, fwd)


def project_points(points, eye, target, *, width=640, height=480, fov_deg=90.0,
                   up=(0.0, 1.0, 0.0)):
    """(N, 2) pixel positions (column, row; pixel centres at .5) of 3-D points in the
    image of :func:`look_at_rays`' camera (its inverse); NaN for points behind it."""
    eye, fwd, right, true_up = _basis(eye, target, up)
    v = np.asarray(points, np.float64).reshape(-1, 3) - eye
    z = v @ fwd
    f = 0.5 * width / np.tan(np.radians(fov_deg) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        col = width / 2 + f * (v @ right) / z
        row = height / 2 - f * (v @ true_up) / z
    out = np.stack([col, row], 1)
    out[z <= 1e-9] = np.nan
    return out


def look_at_rays(eye, target, *, width=640, height=480, fov_deg=90.0, up=(0.0, 1.0, 0.0)):
    """Rays (height, width, 6) of a pinhole camera at ``eye`` looking at ``target``
    (origin xyz then unit direction, as Open3D's ``RaycastingScene`` wants)."""
    eye, fwd, right, true_up = _basis(eye, target, up)
    f = 0.5 * width / np.tan(np.radians(fov_deg) / 2)
    xs = (np.arange(width) + 0.5 - width / 2) / f
    ys = (height / 2 - np.arange(height) - 0.5) / f
    d = fwd + xs[None, :, None] * right + ys[:, None, None] * true_up
    d /= vector_length(d)[..., None]
    out = np.empty((height, width, 6), np.float32)  # cast on assignment, as astype does
    out[..., :3] = eye
    out[..., 3:] = d
    return out


def raycast_scene(mesh, *, threads=0):
    """An Open3D ``RaycastingScene`` of ``mesh``'s triangles (build once, render
    several views of the same geometry). threads : 0 = all cores."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene(nthreads=int(threads))
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                        o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    return scene


def render_mesh(mesh, eye, target, *, width=640, height=480, fov_deg=90.0,
                background=(30, 30, 30), scene=None, threads=0, below=None):
    """(height, width, 3) uint8 image of ``mesh`` (a :class:`popup_cli.mesh.Mesh`).

    scene : a :func:`raycast_scene` of this mesh's vertices and faces, to reuse
        (building one is most of the cost of a render).
    threads : ray-casting threads (0 = all cores; 1 in a batch worker).
    below : a height y, for an eye above it: show only what lies below y, an exact
        section of the mesh there (each ray starts where it crosses y; rays that stay
        above see nothing). Used for views from above that cut the room open, without
        a second scene of the cut mesh. (From an eye below y nothing is cut.)
    """
    import open3d as o3d

    if scene is None:
        scene = raycast_scene(mesh, threads=threads)
    rays = look_at_rays(eye, target, width=width, height=height, fov_deg=fov_deg)
    if below is not None:
        o, d = rays[..., 1].astype(np.float64), rays[..., 4].astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(o > below, (below - o) / d, 0.0)  # to the section plane
        never = (o > below) & ~(d < 0)  # above it, looking up or level: nothing
        t = np.where(never | ~np.isfinite(t), 0.0, np.maximum(t, 0.0))
        rays = rays.copy()
        rays[..., :3] += (t[..., None] * rays[..., 3:]).astype(np.float32)
    else:
        never = None
    hit = scene.cast_rays(o3d.core.Tensor(rays), nthreads=int(threads))
    prim = hit["primitive_ids"].numpy().astype(np.int64)
    uv = hit["primitive_uvs"].numpy()
    ok = prim != scene.INVALID_ID
    if never is not None:
        ok &= ~never
    img = np.empty((height, width, 3), np.float64)
    img[:] = background
    if ok.any():
        hits = np.flatnonzero(ok)  # take() with indices: boolean masks are ~5x slower
        tri = mesh.faces.take(prim.ravel().take(hits), axis=0)
        uvs = uv.reshape(-1, 2).take(hits, axis=0)
        u, v = uvs[:, 0], uvs[:, 1]
        col = mesh.colors.astype(np.float64)
        c = (1 - u - v)[:, None] * col.take(tri[:, 0], axis=0) + \
            u[:, None] * col.take(tri[:, 1], axis=0) + v[:, None] * col.take(tri[:, 2], axis=0)
        n = hit["primitive_normals"].numpy().reshape(-1, 3).take(hits, axis=0)
        shade = 0.35 + 0.65 * np.abs(np.einsum("ij,ij->i", n,
                                               rays.reshape(-1, 6)[:, 3:].take(hits, axis=0)))
        img.reshape(-1, 3)[hits] = c * shade[:, None]
    return np.clip(img, 0, 255).astype(np.uint8)
