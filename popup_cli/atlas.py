"""A photo-textured room shell: each wall, the floor and the ceiling of
``popup layout``'s room get their own rectified patch of the panorama in one texture
atlas, so the few large faces of the shell look like the photo.

An equirectangular texture cannot be used on large faces (texture coordinates are
interpolated linearly across a triangle, the panorama is not linear in them); a
planar face's own (s, t) coordinates are, so each face is resampled from the
panorama into a chart on its plane (texels about one photo pixel in size at the
room's typical distance), and the charts are packed into one image. Texels of a face
that the camera cannot see (behind a corner of a non-convex room) take the colour of
the nearest texel it does see; the padding around each chart is the plane's own
extension.
"""

from __future__ import annotations

import numpy as np

from popup_cli.errors import InputError
from popup_cli.polygon import (edge_distance, point_in_polygon, ray_distance, signed_area,
                               triangulate)

__all__ = ["textured_shell"]

PAD = 2  # texels of the plane's extension around each chart (no bleeding at edges)


def _charts(poly, fy, cy):
    """The shell's planar faces: list of (origin (3,), e1 (3,), e2 (3,), corners
    (N, 2) in (s, t) on the plane, triangles (T, 3) of corner indices)."""
    n = len(poly)
    up = np.array([0.0, 1.0, 0.0])
    charts = []
    for i in range(n):
        a, b = poly[i], poly[(i + 1) % n]
        o = np.array([a[0], fy, a[1]])
        e1 = np.array([b[0] - a[0], 0.0, b[1] - a[1]])
        length = float(np.linalg.norm(e1))
        if length < 1e-9:
            continue
        e1 /= length
        charts.append((o, e1, up, np.array([[0, 0], [length, 0], [length, cy - fy],
                                            [0, cy - fy]], float),
                       np.array([[0, 1, 2], [0, 2, 3]])))
    tris = triangulate(poly)  # no fan from the camera's foot: see triangulate()
    for y in (fy, cy):  # floor, ceiling: s along x, t along -z (north up in the chart)
        o = np.array([0.0, y, 0.0])
        charts.append((o, np.array([1.0, 0, 0]), np.array([0.0, 0, -1.0]),
                       np.c_[poly[:, 0], -poly[:, 1]], tris))
    return charts


def _pack(sizes, max_side):
    """Shelf packing of (w, h) rectangles: (positions (x, y), atlas width, height)."""
    order = sorted(range(len(sizes)), key=lambda k: -sizes[k][1])
    area = sum(w * h for w, h in sizes)
    width = int(min(max_side, max(max(w for w, _ in sizes), np.ceil(np.sqrt(area) * 1.15))))
    pos = [None] * len(sizes)
    x = y = shelf = 0
    for k in order:
        w, h = sizes[k]
        if x + w > width:
            x, y, shelf = 0, y + shelf, 0
        pos[k] = (x, y)
        x += w
        shelf = max(shelf, h)
    return pos, width, y + shelf


def _star_shaped(poly):
    """Whether every point of the polygon is visible from the origin (the polar angle
    turns monotonically, once round): then no texel can be hidden."""
    keep = np.r_[True, np.linalg.norm(np.diff(poly, axis=0), axis=1) > 1e-9]
    poly = poly[keep]  # repeated corners: zero turns
    if len(poly) > 1 and np.linalg.norm(poly[-1] - poly[0]) <= 1e-9:
        poly = poly[:-1]
    if len(poly) < 3:
        return False
    a = np.unwrap(np.arctan2(poly[:, 1], poly[:, 0]))
    turn = np.diff(np.r_[a, a[0] + 2 * np.pi * np.sign(a[-1] - a[0] or 1)])
    return bool((turn > 0).all() or (turn < 0).all()) and \
        abs(abs(a[-1] - a[0]) + abs(turn[-1]) - 2 * np.pi) < 1e-6


def _hidden(poly, pts, tol=1e-3):
    """Whether the camera's view of each 3-D point (M, 3) on the shell is blocked by
    a wall: a wall crossed (in the plan) before the point's horizontal distance
    (rays grazing a corner do not count)."""
    d2 = pts[:, [0, 2]]
    r = np.linalg.norm(d2, axis=1)
    u = d2 / np.maximum(r, 1e-12)[:, None]
    return ray_distance(poly, u, margin=1e-6) < r * (1 - tol) - tol


def textured_shell(layout, photo, *, max_side=4096, texel_m=None):
    """The room shell of ``layout`` with a texture atlas resampled from ``photo``.

    Parameters
    ----------
    layout : dict
        ``popup layout``'s result (``bundle.meta["layout"]``): ``polygon`` (N, 2) of
        (x, z), ``floor_y`` and ``ceiling_y``, in the layout's units, in the frame of
        the bundle (aligned).
    photo : (H, W, 3) uint8
        The panorama in the same frame (rotated by the bundle's alignment), at any
        resolution (its full resolution gives the sharpest walls).
    max_side : int
        The atlas's largest side in pixels; texels grow when the charts would not fit.
    texel_m : float or None
        Texel size in the layout's units; default: one photo pixel at the median
        distance of the room's corners (``2π r / W``).

    Returns
    -------
    mesh : popup_cli.mesh.Mesh
        Walls (two triangles each), floor and ceiling (the polygon triangulated),
        faces towards the camera, one set of vertices per face (with ``uv`` into the atlas, v from
        its top row), vertex colours from the photo.
    atlas : (A_h, A_w, 3) uint8
        The texture.

    Examples
    --------
    >>> import numpy as np
    >>> lay = {"polygon": [[-2, -1.5], [2, -1.5], [2, 1.5], [-2, 1.5]], "floor_y": -1.5,
    ...        "ceiling_y": 1.0}
    >>> m, atlas = textured_shell(lay, np.full((64, 128, 3), 90, np.uint8))
    >>> len(m.faces), m.uv.shape == (len(m.vertices), 2)
    (12, True)
    >>> bool((atlas[atlas.any(-1)] == 90).all())  # every texel of the charts: the grey photo
    True
    """
    from popup_cli.layout import _face_inwards
    from popup_cli.mesh import Mesh
    from popup_cli.sphere import ray2lonlat, sample_equirect

    photo = np.asarray(photo)
    if photo.ndim != 3 or photo.shape[2] < 3 or photo.shape[1] != 2 * photo.shape[0]:
        raise InputError(f"the texture must be an equirectangular RGB image (H, 2H, 3), got "
                         f"{photo.shape}")
    poly = np.asarray(layout["polygon"], np.float64)
    if signed_area(poly) < 0:
        poly = poly[::-1]
    fy, cy = float(layout["floor_y"]), float(layout["ceiling_y"])
    charts = _charts(poly, fy, cy)
    star = _star_shaped(poly)
    if texel_m is None:
        r = float(np.median(np.linalg.norm(poly, axis=1)))
        texel_m = 2 * np.pi * r / photo.shape[1]
    texel_m = float(texel_m)
    if not texel_m > 0:
        raise InputError(f"texel size must be > 0, got {texel_m}")
    for _ in range(32):  # grow the texels until the atlas fits
        sizes = []
        for _, _, _, c, _ in charts:
            ext = c.max(0) - c.min(0)
            sizes.append((int(np.ceil(ext[0] / texel_m)) + 2 * PAD,
                          int(np.ceil(ext[1] / texel_m)) + 2 * PAD))
        pos, aw, ah = _pack(sizes, max_side)
        if aw <= max_side and ah <= max_side and max(w for w, _ in sizes) <= max_side:
            break
        texel_m *= 1.25
    atlas = np.zeros((ah, aw, 3), np.uint8)
    verts, uvs, faces = [], [], []
    for (o, e1, e2, c, tri), (w, h), (x0, y0) in zip(charts, sizes, pos):
        lo = c.min(0)
        hi_t = lo[1] + (h - 2 * PAD) * texel_m  # the chart's top edge, in t
        # texel centres → points on the plane → directions → the photo
        jj, ii = np.meshgrid(np.arange(w), np.arange(h))
        s = lo[0] + (jj - PAD + 0.5) * texel_m
        t = hi_t - (ii - PAD + 0.5) * texel_m
        pts = o + s[..., None] * e1 + t[..., None] * e2
        dirs = pts / np.linalg.norm(pts, axis=-1, keepdims=True)
        lon, lat = ray2lonlat(dirs.reshape(-1, 3))
        col = sample_equirect(photo[..., :3], lon, lat).reshape(h, w, 3)
        hidden = np.zeros((h, w), bool)
        if not star:  # only texels on the face itself: the padding is the plane's extension
            on = point_in_polygon(c, s, t) | (edge_distance(c, s, t) <= texel_m)
            hidden[on] = _hidden(poly, pts[on])
        if hidden.any() and not hidden.all():  # the nearest texel the camera does see
            from scipy import ndimage
            _, (ii, jj) = ndimage.distance_transform_edt(hidden, return_indices=True)
            col = col[ii, jj]
        atlas[y0:y0 + h, x0:x0 + w] = np.clip(col + 0.5, 0, 255).astype(np.uint8)
        base = len(verts)
        p3 = o + c[:, :1] * e1 + c[:, 1:] * e2
        verts.extend(p3)
        uvs.extend(np.c_[(x0 + PAD + (c[:, 0] - lo[0]) / texel_m) / aw,
                         (y0 + PAD + (hi_t - c[:, 1]) / texel_m) / ah])
        faces += (base + tri).tolist()
    verts = np.asarray(verts, np.float64)
    faces = _face_inwards(verts, np.asarray(faces, np.int64))
    # vertex colours, for viewers that show no texture
    lon, lat = ray2lonlat(verts / np.linalg.norm(verts, axis=1, keepdims=True))
    colors = np.clip(sample_equirect(photo[..., :3], lon, lat) + 0.5, 0, 255).astype(np.uint8)
    mesh = Mesh(verts.astype(np.float32), faces.astype(np.int32), colors,
                np.zeros(len(verts), np.int32),
                {"kind": "shell", "n_vertices": int(len(verts)), "n_faces": int(len(faces)),
                 "level": None, "texel_m": texel_m, "atlas": [int(ah), int(aw)]},
                uv=np.asarray(uvs, np.float32))
    return mesh, atlas
