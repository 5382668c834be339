"""The popped-up mesh (paper §6): an icosahedral grid placed at the planes' depths.

Each vertex of the icosphere at ``level`` looks along its direction v; a vertex
on plane k sits at that plane's exact depth ``−d_k / (n_k·v)`` (not an
interpolated depth), other vertices at the bilinearly interpolated
``plane_depth``. Triangles across an occlusion edge (vertices not all on one
plane, with a large depth jump) are dropped unless asked to keep them, and faces
are wound to face the camera at the centre. Exporters return bytes: binary PLY
(positions, colours, plane label per vertex) and GLB (glTF 2.0, via trimesh).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from popup_cli import __version__
from popup_cli.constants import GRAZING_COS, OCCLUSION_RATIO, VERTEX_SNAP_RATIO
from popup_cli.errors import InputError
from popup_cli.icosphere import icosphere, level_for_width, sample_at_vertices

__all__ = ["Mesh", "build_mesh", "export_ply", "export_glb", "EXPORTERS", "COLORINGS", "to_input_frame",
           "plane_palette"]

COLORINGS = ("rgb", "planes")


@dataclass
class Mesh:
    """A triangle mesh in the camera frame (metres, y up, camera at the origin).

    vertices : (V, 3) float32; vertices with unknown depth sit at the origin
        and are used by no face.
    faces : (F, 3) int32, wound so that each face's normal points to the camera.
    colors : (V, 3) uint8.
    labels : (V,) int32, plane id per vertex (0 = none).
    info : dict (level, counts of dropped faces, ...).
    """

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray
    labels: np.ndarray
    info: dict = field(default_factory=dict)


def plane_palette(k):
    """(k + 1, 3) uint8 colours: grey for label 0, then well-spread hues."""
    hues = (np.arange(k) * 0.61803398875) % 1.0
    sat = 0.55 + 0.35 * ((np.arange(k) * 7) % 3) / 2
    val = 0.95 - 0.25 * ((np.arange(k) * 5) % 2)
    i = np.floor(hues * 6).astype(int) % 6
    f = hues * 6 - np.floor(hues * 6)
    p, q, t = val * (1 - sat), val * (1 - f * sat), val * (1 - (1 - f) * sat)
    table = np.stack([np.choose(i, [val, q, p, p, t, val]), np.choose(i, [t, val, val, q, p, p]),
                      np.choose(i, [p, p, t, val, val, q])], axis=1)
    return np.vstack([[[128, 128, 128]], (table * 255 + 0.5).astype(np.uint8)]).astype(np.uint8)


def _vertex_depths(dirs, labels_v, planes, interp):
    """Exact plane depth along each vertex direction where the vertex has a
    plane, the ray does not graze it and the plane is within VERTEX_SNAP_RATIO
    of the interpolated popped-up depth (a vertex given the wrong side of a
    plane edge by the nearest-label lookup would otherwise jut out along the
    neighbouring plane's extension); ``interp`` elsewhere."""
    r = interp.copy()
    on = np.flatnonzero(labels_v > 0)
    if on.size and len(planes):
        p = planes[labels_v[on] - 1].astype(np.float64)
        nb = np.einsum("ij,ij->i", dirs[on], p[:, :3])
        with np.errstate(divide="ignore", invalid="ignore"):
            exact = np.where(nb < -GRAZING_COS, -p[:, 3] / nb, 0.0)
            ratio = exact / interp[on]
        ok = (exact > 0) & (interp[on] > 0) & (ratio < VERTEX_SNAP_RATIO) & \
            (ratio > 1 / VERTEX_SNAP_RATIO)
        r[on[ok]] = exact[ok]
    return r


def build_mesh(plane_depth, *, labels=None, planes=None, rgb=None, level=None,
               keep_occlusions=False, color="rgb", occlusion_ratio=OCCLUSION_RATIO):
    """Mesh the popped-up scene on the icosphere.

    plane_depth : (H, W) float32, metres (``depth`` for a scene without planes).
    labels : (H, W) int32 or None; planes : (K, 4) float32 or None.
    rgb : (H, W, 3) uint8 or None (then grey, or plane colours).
    level : icosphere level, default :func:`~popup_cli.icosphere.level_for_width`.
    keep_occlusions : keep faces across occlusion edges.
    color : ``"rgb"`` (the panorama) or ``"planes"`` (one colour per plane).
    occlusion_ratio : depth ratio (max/min over a face) above which a face whose
        vertices are not all on one plane is an occlusion edge.

    Returns a :class:`Mesh`.
    """
    h, w = plane_depth.shape
    if color not in COLORINGS:
        raise InputError(f"color must be one of {', '.join(COLORINGS)}, got {color!r}")
    if not occlusion_ratio > 1:
        raise InputError(f"occlusion ratio must be > 1, got {occlusion_ratio}")
    level = level_for_width(w) if level is None else int(level)
    dirs, faces = icosphere(level)
    valid_px = plane_depth > 0
    if not valid_px.any():
        raise InputError("all depth is unknown (0 or non-finite): nothing to mesh")
    interp = sample_at_vertices(plane_depth, dirs, valid=valid_px)
    known = sample_at_vertices(valid_px.astype(np.float32), dirs) > 0
    # bilinear weights across an occlusion edge make a ramp of flying vertices
    # between the near and the far surface: take the nearest pixel there
    near = sample_at_vertices(plane_depth, dirs, mode="nearest").astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        mixed = (near > 0) & (np.abs(interp - near) > (VERTEX_SNAP_RATIO - 1) * near)
    interp = np.where(known, np.where(mixed, near, interp), 0.0)
    if labels is not None and planes is not None:
        labels_v = sample_at_vertices(labels, dirs, mode="nearest").astype(np.int32)
        labels_v[labels_v > len(planes)] = 0
        r = _vertex_depths(dirs, labels_v, planes, interp)
    else:
        labels_v = np.zeros(len(dirs), np.int32)
        r = interp
    good = r > 0
    verts = (dirs * np.where(good, r, 0.0)[:, None]).astype(np.float32)
    tri = faces[:, [0, 2, 1]]  # icosphere faces point outward; face the camera instead
    keep = good[tri].all(axis=1)
    n_unknown = int((~keep).sum())
    n_occ = 0
    if not keep_occlusions:
        rt = r[tri]
        lt = labels_v[tri]
        one_plane = (lt[:, 0] > 0) & (lt[:, 0] == lt[:, 1]) & (lt[:, 1] == lt[:, 2])
        with np.errstate(divide="ignore", invalid="ignore"):
            jump = rt.max(axis=1) > occlusion_ratio * rt.min(axis=1)
        occ = keep & ~one_plane & jump
        n_occ = int(occ.sum())
        keep &= ~occ
    if color == "planes":
        colors = plane_palette(0 if planes is None else len(planes))[labels_v]
    elif rgb is not None:
        colors = np.clip(sample_at_vertices(rgb, dirs) + 0.5, 0, 255).astype(np.uint8)
    else:
        colors = np.full((len(dirs), 3), 200, np.uint8)
    info = {"level": level, "n_vertices": int(len(dirs)), "n_faces": int(keep.sum()),
            "n_faces_unknown_depth": n_unknown, "n_faces_occlusion": n_occ,
            "n_vertices_on_planes": int((labels_v > 0).sum())}
    return Mesh(verts, tri[keep].astype(np.int32), colors, labels_v, info)


def export_ply(mesh):
    """Binary little-endian PLY bytes: x, y, z (float), red, green, blue (uchar)
    and label (int) per vertex; faces as ``vertex_indices`` (uchar count, int)."""
    v = np.empty(len(mesh.vertices), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                                            ("red", "u1"), ("green", "u1"), ("blue", "u1"),
                                            ("label", "<i4")])
    v["x"], v["y"], v["z"] = mesh.vertices.T
    v["red"], v["green"], v["blue"] = mesh.colors.T
    v["label"] = mesh.labels
    f = np.empty(len(mesh.faces), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    f["n"] = 3
    f["i"] = mesh.faces
    header = (f"ply\nformat binary_little_endian 1.0\ncomment popup {__version__}, camera frame "
              f"y-up, metres\nelement vertex {len(v)}\nproperty float x\nproperty float y\n"
              f"property float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
              f"property int label\nelement face {len(f)}\nproperty list uchar int "
              f"vertex_indices\nend_header\n")
    return header.encode("ascii") + v.tobytes() + f.tobytes()


def export_glb(mesh):
    """GLB (binary glTF 2.0) bytes with positions, vertex colours and triangles."""
    import trimesh

    rgba = np.concatenate([mesh.colors, np.full((len(mesh.colors), 1), 255, np.uint8)], axis=1)
    tm = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces, vertex_colors=rgba,
                         process=False, validate=False)
    return tm.export(file_type="glb")


EXPORTERS = {"ply": export_ply, "glb": export_glb}


def to_input_frame(mesh, rotation):
    """The mesh rotated from the aligned frame back into the camera's own frame
    (DESIGN.md §7: input = Rᵀ · aligned); faces keep their orientation."""
    import dataclasses

    from popup_cli.align import check_rotation

    rot = check_rotation(rotation)
    verts = (mesh.vertices.astype(np.float64) @ rot).astype(np.float32)  # rows: Rᵀ v
    return dataclasses.replace(mesh, vertices=verts,
                               info={**mesh.info, "frame": "input"})

