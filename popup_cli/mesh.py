"""The popped-up mesh (paper §6): an icosahedral grid placed at the planes' depths.

Each vertex of the icosphere at ``level`` looks along its direction v; a vertex
on plane k sits at that plane's exact depth ``−d_k / (n_k·v)`` (not an
interpolated depth), other vertices at the bilinearly interpolated
``plane_depth``. Triangles across an occlusion edge (vertices not all on one
plane, with a large depth jump) are dropped unless asked to keep them, and faces
are wound to face the camera at the centre. Exporters return bytes: binary PLY
(positions, colours, plane label per vertex), GLB (glTF 2.0, popup's own writer) and OBJ.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from popup_cli import __version__
from popup_cli.constants import GRAZING_COS, OCCLUSION_RATIO, VERTEX_SNAP_RATIO
from popup_cli.errors import InputError
from popup_cli.icosphere import icosphere, level_for_width, sample_at_vertices
from popup_cli.sphere import vector_length

__all__ = ["Mesh", "build_mesh", "mesh_bundle", "export_ply", "export_glb", "export_obj", "EXPORTERS",
           "COLORINGS", "to_input_frame", "with_texture_coords", "texture_jpeg",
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
    uv : optional (V, 2) float32 texture coordinates into an equirectangular
        texture (u = (lon + π)/2π, may exceed 1 across the ±180° seam, where the
        texture repeats; v = (π/2 − lat)/π), set by :func:`with_texture_coords`.
    """

    vertices: np.ndarray
    faces: np.ndarray
    colors: np.ndarray
    labels: np.ndarray
    info: dict = field(default_factory=dict)
    uv: np.ndarray | None = None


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


@lru_cache(maxsize=4)
def _camera_faces(level):
    """The icosphere's faces of ``level`` wound towards the camera (its own face
    outwards), int32, read-only: made once per level."""
    tri = icosphere(level)[1][:, [0, 2, 1]].astype(np.int32)
    tri.setflags(write=False)
    return tri


def _vertex_depths(dirs, labels_v, planes, interp):
    """Exact plane depth along each vertex direction where the vertex has a
    plane, the ray does not graze it and the plane is within VERTEX_SNAP_RATIO
    of the interpolated popped-up depth (a vertex given the wrong side of a
    plane edge by the nearest-label lookup would otherwise jut out along the
    neighbouring plane's extension); ``interp`` elsewhere."""
    r = interp.copy()
    on = np.flatnonzero(labels_v > 0)
    if on.size and len(planes):
        p = planes.take(labels_v.take(on) - 1, axis=0).astype(np.float64)
        nb = np.einsum("ij,ij->i", dirs.take(on, axis=0), p[:, :3])
        with np.errstate(divide="ignore", invalid="ignore"):
            exact = np.where(nb < -GRAZING_COS, -p[:, 3] / nb, 0.0)
            ratio = exact / interp[on]
        ok = (exact > 0) & (interp[on] > 0) & (ratio < VERTEX_SNAP_RATIO) & \
            (ratio > 1 / VERTEX_SNAP_RATIO)
        r[on[ok]] = exact[ok]
    return r


def build_mesh(plane_depth, *, labels=None, planes=None, rgb=None, level=None,
               keep_occlusions=False, color="rgb", occlusion_ratio=OCCLUSION_RATIO,
               fill_cracks=True):
    """Mesh the popped-up scene on the icosphere.

    Parameters
    ----------
    plane_depth : (H, W) float32
        Metres, range along the ray (``depth`` for a scene without planes);
        0 = unknown. W = 2H.
    labels : (H, W) int32 or None, optional
        Plane ids (0 = no plane, 1..K), sampled at the vertices by nearest
        pixel; used only with ``planes``: a vertex on plane k sits at that
        plane's exact depth unless its ray grazes the plane or the plane is off
        the interpolated depth (then it keeps the interpolated one).
    planes : (K, 4) float32 or None, optional
        Row k−1 = plane k ``[nx, ny, nz, d]``, unit n facing the camera, d in
        metres.
    rgb : (H, W, 3) uint8 or None, optional
        The panorama, sampled bilinearly at the vertices (None: grey, or plane
        colours).
    level : int or None, optional
        Icosphere level, default :func:`~popup_cli.icosphere.level_for_width`.
    keep_occlusions : bool, optional
        Keep faces across occlusion edges.
    color : {"rgb", "planes"}, optional
        ``"rgb"`` (the panorama) or ``"planes"`` (one colour per plane,
        :func:`plane_palette`, grey off planes).
    occlusion_ratio : float, optional
        Depth ratio (max/min over a face, > 1) above which a face whose
        vertices are not all on one plane is an occlusion edge.
    fill_cracks : bool, optional
        Put a copy of every cut face at its farthest vertex's depth
        (along the same rays, same colours), so that from the camera's position
        the background shows through no crack along an object's outline; seen
        from elsewhere it is a small patch of the surface behind. Only when
        occlusion faces are dropped.

    Returns
    -------
    Mesh
        In the camera frame, metres: ``vertices`` (V, 3) float32 (unknown ones at
        the origin, in no face), ``faces`` (F, 3) int32 wound towards the
        camera, ``colors`` (V, 3) uint8, ``labels`` (V,) int32 (0 = no plane),
        ``info`` (``level``, ``n_vertices``, ``n_faces``,
        ``n_faces_unknown_depth``, ``n_faces_occlusion``, ``n_faces_crack_fill``,
        ``n_vertices_on_planes``); no ``uv``.

    Raises
    ------
    InputError
        When ``color`` is unknown, ``occlusion_ratio`` is not > 1 or all depth is
        unknown.

    Examples
    --------
    >>> from popup_cli.analytic import analytic_room
    >>> m = build_mesh(analytic_room(64, seed=0)["depth"], level=4)
    >>> m.info["level"], m.vertices.shape[1], export_glb(m)[:4]
    (4, 3, b'glTF')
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
    tri = _camera_faces(level)  # icosphere faces point outward; face the camera instead
    g3 = good.take(tri)  # (take(): fancy indexing is 2-4x slower, the same values)
    keep = g3[:, 0] & g3[:, 1] & g3[:, 2]  # (column-wise: reductions along rows of 3 are slow)
    n_unknown = int((~keep).sum())
    n_occ = 0
    if not keep_occlusions:
        rt = r.take(tri)
        lt = labels_v.take(tri)
        one_plane = (lt[:, 0] > 0) & (lt[:, 0] == lt[:, 1]) & (lt[:, 1] == lt[:, 2])
        with np.errstate(divide="ignore", invalid="ignore"):
            hi = np.maximum(np.maximum(rt[:, 0], rt[:, 1]), rt[:, 2])
            lo = np.minimum(np.minimum(rt[:, 0], rt[:, 1]), rt[:, 2])
            jump = hi > occlusion_ratio * lo
        occ = keep & ~one_plane & jump
        n_occ = int(occ.sum())
        keep &= ~occ
    if color == "planes":
        colors = plane_palette(0 if planes is None else len(planes))[labels_v]
    elif rgb is not None:
        colors = np.clip(sample_at_vertices(rgb, dirs) + 0.5, 0, 255).astype(np.uint8)
    else:
        colors = np.full((len(dirs), 3), 200, np.uint8)
    out_faces = tri.take(np.flatnonzero(keep), axis=0)
    n_fill = 0
    if fill_cracks and not keep_occlusions and n_occ:
        cut = tri[occ]
        far = r[cut].max(axis=1)  # each cut face again, at its far vertex's depth
        flat = cut.ravel()
        extra = (dirs[flat] * np.repeat(far, 3)[:, None]).astype(np.float32)
        out_faces = np.vstack([out_faces, len(verts) + np.arange(len(flat)).reshape(-1, 3)])
        verts = np.vstack([verts, extra])
        colors = np.vstack([colors, colors[flat]])
        labels_v = np.concatenate([labels_v, labels_v[flat]])
        n_fill = int(len(cut))
    info = {"level": level, "n_vertices": int(len(verts)), "n_faces": int(len(out_faces)),
            "n_faces_unknown_depth": n_unknown, "n_faces_occlusion": n_occ,
            "n_faces_crack_fill": n_fill, "n_vertices_on_planes": int((labels_v > 0).sum())}
    return Mesh(verts, out_faces.astype(np.int32, copy=False), colors, labels_v, info)


def mesh_bundle(bundle, *, record=True, onto_shell=None, **kwargs):
    """``popup mesh`` on a :class:`popup_cli.bundle.Bundle`: :func:`build_mesh` of its
    popped-up depth (or its depth before ``fit``), labels, planes and colours.

    Parameters
    ----------
    bundle : popup_cli.bundle.Bundle
        Needs ``plane_depth`` or ``depth`` ((H, W) float32, metres); uses
        ``labels``, ``planes`` and ``rgb`` when present.
    record : bool, optional
        Record the stage in ``meta`` (level, vertex and face counts); False for
        a preview, which is not a stage.
    onto_shell : float or None, optional
        After ``popup layout``: pixels within this relative distance of the room
        shell sit on it (its floor, ceiling and walls as planes; furniture and views
        through openings keep their own depth): :func:`popup_cli.layout.onto_shell`.
    **kwargs
        Go to :func:`build_mesh` (``level``, ``color``, ``keep_occlusions``, ...).

    Returns
    -------
    Mesh
        As :func:`build_mesh` gives it, in the bundle's frame, metres.

    Raises
    ------
    InputError
        When the bundle has neither ``plane_depth`` nor ``depth``, or
        :func:`build_mesh` refuses its input.
    """
    if "plane_depth" in bundle:
        pd = bundle["plane_depth"]
    else:
        (pd,) = bundle.require("depth", stage="mesh")
    labels, planes = bundle.get("labels"), bundle.get("planes")
    if onto_shell is not None:
        from popup_cli.layout import onto_shell as snap
        pd, labels, planes = snap(bundle, onto_shell)
    mesh = build_mesh(pd, labels=labels, planes=planes, rgb=bundle.get("rgb"), **kwargs)
    if record:
        params = {"level": mesh.info["level"], "n_vertices": mesh.info["n_vertices"],
                  "n_faces": mesh.info["n_faces"]}
        if onto_shell is not None:
            params["onto_shell"] = float(onto_shell)
        bundle.add_stage("mesh", params)
    return mesh


def export_ply(mesh):
    """Binary little-endian PLY bytes: x, y, z (float), red, green, blue (uchar)
    and label (int) per vertex; faces as ``vertex_indices`` (uchar count, int).

    Parameters
    ----------
    mesh : Mesh
        ``vertices`` (V, 3) (metres, camera frame), ``colors`` (V, 3) uint8,
        ``labels`` (V,) int32 and ``faces`` (F, 3) are written; ``uv`` is not.

    Returns
    -------
    bytes
        The PLY file (a header naming popup, the frame and the units, then the
        binary vertex and face data).
    """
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


def with_texture_coords(mesh):
    """The mesh with equirectangular UVs from each vertex's direction (in the frame
    of the panorama: call before :func:`to_input_frame`). Faces across the ±180°
    seam get copies of their vertices at u + 1 (the texture repeats in u), and a
    vertex at a pole takes, per face, the mean u of the face's other corners, so no
    face stretches across the image.

    Parameters
    ----------
    mesh : Mesh
        A mesh around the camera at the origin; not modified.

    Returns
    -------
    Mesh
        A new mesh with ``uv`` (V', 2) float32: u = (lon + π)/2π in [0, 2)
        (above 1 only for seam copies), v = (π/2 − lat)/π in [0, 1], from the
        top row. It has one vertex per vertex and u its faces use: vertices in
        no face are dropped, those needing more than one u copied (with their
        colours and labels; V' is ``info["n_vertices_textured"]``); faces
        (F, 3) int32 renumbered, same winding.

    Examples
    --------
    >>> from popup_cli.analytic import analytic_room
    >>> m = with_texture_coords(build_mesh(analytic_room(64, seed=0)["depth"], level=3))
    >>> bool((m.uv[:, 0] >= 0).all() and (m.uv[:, 0] < 2).all() and (m.uv[:, 1] <= 1).all())
    True
    """
    import dataclasses

    # (take() with index arrays instead of boolean masks and fancy indexing, and
    # vector_length: the same numbers, several times faster)
    v = mesh.vertices.astype(np.float64)
    r = vector_length(v)
    d = v / np.where(r > 0, r, 1.0)[:, None]
    lon = np.arctan2(d[:, 0], -d[:, 2])
    lat = np.arcsin(np.clip(d[:, 1], -1, 1))
    u0 = (lon + np.pi) / (2 * np.pi)
    v0 = (np.pi / 2 - lat) / np.pi
    f = mesh.faces.astype(np.int64)
    cu = u0.take(f)
    seam = np.flatnonzero(np.maximum(np.maximum(cu[:, 0], cu[:, 1]), cu[:, 2]) -
                          np.minimum(np.minimum(cu[:, 0], cu[:, 1]), cu[:, 2]) > 0.5)
    cs = cu.take(seam, axis=0)
    cu[seam] = np.where(cs < 0.5, cs + 1.0, cs)
    pole = (np.cos(lat) < 1e-6).take(f)
    at_pole = np.flatnonzero(pole[:, 0] | pole[:, 1] | pole[:, 2])  # a handful of faces
    if at_pole.size:
        pp, pc = pole[at_pole], cu[at_pole]
        others = np.where(pp, np.nan, pc)
        mean = np.nanmean(np.where(np.isnan(others).all(1, keepdims=True), 0.5, others),
                          axis=1)
        cu[at_pole] = np.where(pp, mean[:, None], pc)
    # one output vertex per distinct (vertex, u), ordered by vertex then u, as one
    # int64 key (vertex · 2^22 + u · 2^20; u < 2 after the seam copies). Almost every
    # corner keeps its vertex's own u: only the few others (seam, poles) are sorted
    flat = f.ravel()
    code = np.round(cu.ravel() * 2 ** 20).astype(np.int64)
    base = np.round(u0 * 2 ** 20).astype(np.int64)
    special = code != base.take(flat)
    plain = np.flatnonzero(~special)
    flat_plain = flat.take(plain)
    has_base = np.zeros(len(v), bool)
    has_base[flat_plain] = True
    base_keys = np.flatnonzero(has_base) * (1 << 22) + base[has_base]
    uniq = _sorted_unique(np.concatenate([base_keys, flat[special] * (1 << 22) +
                                          code[special]]))
    inverse = np.empty(len(flat), np.int64)
    slot = np.zeros(len(v), np.int64)
    slot[has_base] = np.searchsorted(uniq, base_keys)
    inverse[plain] = slot.take(flat_plain)
    inverse[special] = np.searchsorted(uniq, flat[special] * (1 << 22) + code[special])
    src = uniq >> 22
    uv = np.stack([(uniq & ((1 << 22) - 1)) / 2 ** 20, v0.take(src)], 1).astype(np.float32)
    return dataclasses.replace(mesh, vertices=mesh.vertices.take(src, axis=0),
                               colors=mesh.colors.take(src, axis=0),
                               labels=mesh.labels.take(src, axis=0),
                               faces=inverse.reshape(-1, 3).astype(np.int32), uv=uv,
                               info={**mesh.info, "n_vertices_textured": int(len(src))})


def _sorted_unique(a):
    """np.unique of an int64 array by sorting (numpy ≥ 2's hash-based unique is
    several times slower here)."""
    a = np.sort(a)
    return a[np.r_[True, a[1:] != a[:-1]]] if len(a) else a


def texture_jpeg(image, *, max_width=None, quality=92):
    """JPEG bytes of an (H, W, 3) uint8 RGB texture, at most ``max_width`` wide.

    Parameters
    ----------
    image : (H, W, 3) uint8
        RGB order; channels past the third are ignored.
    max_width : int or None, optional
        Wider images are shrunk (area interpolation) to this width, the height
        in proportion; None: full size.
    quality : int, optional
        JPEG quality, 0–100.

    Returns
    -------
    bytes
        The JPEG file.
    """
    import cv2

    img = np.ascontiguousarray(image[..., :3])
    if max_width and img.shape[1] > max_width:
        img = cv2.resize(img, (int(max_width), int(max_width) * img.shape[0] // img.shape[1]),
                         interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", img[..., ::-1], [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    return buf.tobytes()


def srgb_to_linear(c):
    """sRGB-encoded values in [0, 1] → linear (glTF's COLOR_0 is linear)."""
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


# each 8-bit sRGB value's linear float32, as srgb_to_linear gives it
_LINEAR_LUT = srgb_to_linear(np.arange(256) / 255.0).astype(np.float32)


def export_glb(mesh, texture=None):
    """GLB (binary glTF 2.0) bytes written from preallocated buffers: positions,
    triangles, and either vertex colours (converted to linear, as glTF defines
    COLOR_0) or, with ``texture`` (JPEG bytes) and ``mesh.uv``, the photograph as
    an sRGB base-colour texture. The material is unlit (``KHR_materials_unlit``;
    metallic 0 and rough for viewers without it) and double-sided, so viewers show
    the photo's own colours from inside the room and from outside.

    Parameters
    ----------
    mesh : Mesh
        ``vertices`` (V, 3) float32 (metres), ``faces`` (F, 3) int32, ``colors``
        (V, 3) uint8 sRGB, and ``uv`` (V, 2) float32 when ``texture`` is given.
    texture : bytes or None, optional
        A JPEG (e.g. :func:`texture_jpeg`) embedded as the base-colour texture,
        repeating in u and clamped in v; None: vertex colours.

    Returns
    -------
    bytes
        The GLB file: one node and one triangle mesh named ``room``, positions
        and (linear float) colours or texture coordinates, uint32 indices.

    Raises
    ------
    ValueError
        When ``texture`` is given and the mesh has no ``uv``.
    """
    import json
    import struct

    pos = np.ascontiguousarray(mesh.vertices, np.float32)
    faces = np.ascontiguousarray(mesh.faces)
    # int32 indices (never negative) are their uint32 bytes: a view, not a copy
    idx = (faces.view(np.uint32) if faces.dtype == np.int32 else faces.astype(np.uint32)).ravel()
    textured = texture is not None
    if textured and mesh.uv is None:
        raise ValueError("a textured GLB needs texture coordinates: with_texture_coords()")
    parts, views, accessors = [], [], []  # parts: (offset, bytes-like) of the BIN chunk
    end = [0]

    def add(data, target=None):
        if isinstance(data, np.ndarray):  # no copy: arrays are written once, at the end
            data = memoryview(np.ascontiguousarray(data).reshape(-1).view(np.uint8))
        else:
            data = memoryview(data).cast("B")
        offset = end[0]
        parts.append((offset, data))
        end[0] = offset + len(data) + (-len(data) % 4)
        view = {"buffer": 0, "byteOffset": offset, "byteLength": len(data)}
        if target:
            view["target"] = target
        views.append(view)
        return len(views) - 1

    def accessor(view, ctype, count, kind, **extra):
        accessors.append({"bufferView": view, "componentType": ctype, "count": count,
                          "type": kind, **extra})
        return len(accessors) - 1

    # per column (numpy's axis-0 reduction over (N, 3) is ~15x slower)
    vmin = [float(pos[:, k].min()) for k in range(3)] if len(pos) else [0, 0, 0]
    vmax = [float(pos[:, k].max()) for k in range(3)] if len(pos) else [0, 0, 0]
    attrs = {"POSITION": accessor(add(pos, 34962), 5126, len(pos), "VEC3",
                                  min=vmin, max=vmax)}
    if textured:
        attrs["TEXCOORD_0"] = accessor(add(np.ascontiguousarray(mesh.uv, np.float32), 34962),
                                       5126, len(pos), "VEC2")
    else:
        lin = np.ascontiguousarray(_LINEAR_LUT[mesh.colors])
        attrs["COLOR_0"] = accessor(add(lin, 34962), 5126, len(pos), "VEC3")
    ind = accessor(add(idx, 34963), 5125, len(idx), "SCALAR")
    material = {"name": "photo" if textured else "vertex colours", "doubleSided": True,
                "pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1], "metallicFactor": 0.0,
                                         "roughnessFactor": 1.0},
                "extensions": {"KHR_materials_unlit": {}}}
    gltf = {"asset": {"version": "2.0", "generator": f"popup {__version__}"},
            "extensionsUsed": ["KHR_materials_unlit"],
            "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "name": "room"}],
            "meshes": [{"name": "room", "primitives": [{"attributes": attrs, "indices": ind,
                                                        "material": 0, "mode": 4}]}],
            "materials": [material]}
    if textured:
        img_view = add(texture)
        material["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
        gltf["images"] = [{"bufferView": img_view, "mimeType": "image/jpeg"}]
        gltf["samplers"] = [{"magFilter": 9729, "minFilter": 9987, "wrapS": 10497,
                             "wrapT": 33071}]
        gltf["textures"] = [{"source": 0, "sampler": 0}]
    n_bin = end[0]
    gltf["buffers"] = [{"byteLength": n_bin}]
    gltf["bufferViews"], gltf["accessors"] = views, accessors
    js = json.dumps(gltf, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    total = 12 + 8 + len(js) + 8 + n_bin
    out = bytearray(total)  # one buffer, each part copied into it once (padding stays 0)
    head = struct.pack("<4sII", b"glTF", 2, total) + struct.pack("<I4s", len(js), b"JSON") + \
        js + struct.pack("<I4s", n_bin, b"BIN\0")
    out[:len(head)] = head
    for offset, data in parts:
        out[len(head) + offset:len(head) + offset + len(data)] = data
    return bytes(out)


def export_obj(mesh, name, texture=None):
    """Wavefront OBJ of the mesh as a dict of files: ``NAME.obj`` and ``NAME.mtl``,
    plus ``NAME.jpg`` with ``texture`` (JPEG bytes; the mesh needs ``uv``). Without
    a texture the vertex colours go in the OBJ's ``v x y z r g b`` lines (read by
    MeshLab, Blender and trimesh). Faces keep popup's winding (towards the camera).

    The material asks to be shown unlit, as the photo: ``illum 0`` (colour without
    lighting) and, with a texture, the photo also as the emission (``Ke``,
    ``map_Ke``), which Blender's importer turns into an emission shader, so a render
    of the OBJ shows the photo like the GLB's ``KHR_materials_unlit`` material does.

    Parameters
    ----------
    mesh : Mesh
        ``vertices`` (V, 3) (metres), ``faces`` (F, 3), ``colors`` (V, 3) uint8,
        and ``uv`` (V, 2) when ``texture`` is given.
    name : str
        The base name of the files, the object and the material.
    texture : bytes or None, optional
        A JPEG (e.g. :func:`texture_jpeg`), written as ``NAME.jpg``; None:
        vertex colours.

    Returns
    -------
    dict of str to bytes
        File name → contents: ``NAME.obj`` and ``NAME.mtl``, plus ``NAME.jpg``
        with a texture.

    Raises
    ------
    ValueError
        When ``texture`` is given and the mesh has no ``uv``.
    """
    lines = [f"# popup {__version__}: camera frame y-up, metres", f"mtllib {name}.mtl",
             f"o {name}"]
    v = mesh.vertices.astype(np.float64)
    if texture is None:
        c = mesh.colors.astype(np.float64) / 255.0
        body = "\n".join(f"v {x:.6f} {y:.6f} {z:.6f} {r:.4f} {g:.4f} {b:.4f}"
                         for (x, y, z), (r, g, b) in zip(v, c))
    else:
        if mesh.uv is None:
            raise ValueError("a textured OBJ needs texture coordinates: with_texture_coords()")
        body = "\n".join(f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in v)
        # OBJ's v runs upwards from the image's bottom row
        body += "\n" + "\n".join(f"vt {s:.6f} {1 - t:.6f}" for s, t in mesh.uv)
    lines.append(body)
    lines.append(f"usemtl {name}")
    f = mesh.faces.astype(np.int64) + 1
    fmt = "f {0}/{0} {1}/{1} {2}/{2}" if texture is not None else "f {0} {1} {2}"
    lines.append("\n".join(fmt.format(*tri) for tri in f))
    mtl = [f"newmtl {name}", "Ka 1 1 1", "Kd 1 1 1", "Ks 0 0 0", "d 1", "illum 0"]
    files = {}
    if texture is not None:
        mtl += ["Ke 1 1 1", f"map_Kd {name}.jpg", f"map_Ke {name}.jpg"]
        files[f"{name}.jpg"] = texture
    files[f"{name}.mtl"] = ("\n".join(mtl) + "\n").encode()
    files[f"{name}.obj"] = ("\n".join(lines) + "\n").encode()
    return files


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

