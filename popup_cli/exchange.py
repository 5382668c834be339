"""Bundles from and to separate map files (``popup import`` / ``popup export``)."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from popup_cli import maps
from popup_cli.bundle import Bundle, new_meta
from popup_cli.errors import InputError

__all__ = ["import_maps", "export_files", "planes_document"]

FLIP_WARN_FRACTION = 0.05


def import_maps(*, rgb=None, depth=None, normals=None, boundary=None, size=None,
                depth_scale=None):
    """Build a bundle from map files (paths; each optional, at least one needed).

    size : (H, W) working size; default the depth map's size (else the first
        map's). Depth and labels are resized by nearest neighbour, colour and
        boundary linearly, normals linearly and renormalised; columns wrap.
    depth_scale : metres per stored depth unit (see :func:`maps.read_depth`).

    Normals that face away from the camera are flipped to face it; when more
    than 5 % needed it, a warning says the file may use another frame. The colour
    panorama's line segments are found at its own resolution (up to 1024 columns,
    :func:`popup_cli.align.line_normals`) and kept in ``meta["segments"]``, as
    predict does, for popup layout's edges, where that is no fewer columns than the
    bundle's.
    """
    if not any((rgb, depth, normals, boundary)):
        raise InputError("nothing to import: give at least one of --rgb, --depth, "
                         "--normals, --boundary")
    loaded = {}
    if depth:
        loaded["depth"] = maps.read_depth(depth, scale=depth_scale)
    if rgb:
        loaded["rgb"] = maps.read_image_rgb(rgb)
    if normals:
        n, flipped = maps.read_normals(normals)
        if flipped > FLIP_WARN_FRACTION:
            warnings.warn(f"{flipped:.0%} of the normals in {normals} faced away from the "
                          f"camera and were flipped: is the file in popup's frame (y up, "
                          f"image centre along -z)?", stacklevel=2)
        loaded["normals"] = n
    if boundary:
        loaded["boundary"] = maps.read_boundary(boundary)
    if size is None:
        size = next(iter(loaded.values())).shape[:2]
    kinds = {"depth": "nearest", "rgb": "linear", "normals": "normals", "boundary": "linear"}
    arrays = {k: maps.resize_map(v, size, kind=kinds[k]) for k, v in loaded.items()}
    if "boundary" in arrays:
        arrays["boundary"] = np.maximum(arrays["boundary"], 0)
    source = next(str(Path(p).name) for p in (rgb, depth, normals, boundary) if p)
    meta = new_meta(source)
    meta["imported"] = {k: str(v) for k, v in
                        (("rgb", rgb), ("depth", depth), ("normals", normals),
                         ("boundary", boundary)) if v}
    if rgb:
        from popup_cli.align import photo_segments
        segments = photo_segments(loaded["rgb"], size[1])
        if segments is not None:
            meta["segments"] = segments
    return Bundle(arrays, meta).validated()


def _labels_png(labels):
    if labels.max() > 65535:
        raise InputError("more than 65535 labels cannot be stored in a 16-bit PNG")
    return maps.encode_png(labels.astype(np.uint16))


def _depth_png(depth):
    mm = np.rint(np.clip(depth, 0, 65.535) * 1000).astype(np.uint16)
    return maps.encode_png(mm)


def _boundary_png(boundary):
    top = float(np.percentile(boundary, 99.5)) or float(boundary.max()) or 1.0
    return maps.encode_png((np.clip(boundary / top, 0, 1) * 255 + 0.5).astype(np.uint8))


def export_files(bundle):
    """The files ``popup export`` writes, as a dict file name → bytes.

    depth.exr (float metres), depth.png (uint16 millimetres, 0 = unknown,
    clipped at 65.535 m); the same for plane_depth; normals.exr (x, y, z in R, G,
    B) and normals.png (8-bit ``(n + 1) / 2``, black = unknown); boundary.exr
    (1/m) and boundary.png (8-bit, scaled by its 99.5th percentile); labels.png
    (uint16 ids); rgb.png; planes.json (planes and per-plane statistics).
    """
    out = {}
    a = bundle.arrays
    if "rgb" in a:
        out["rgb.png"] = maps.encode_png(a["rgb"])
    for key in ("depth", "plane_depth"):
        if key in a:
            out[f"{key}.exr"] = maps.encode_exr(a[key])
            out[f"{key}.png"] = _depth_png(a[key])
    if "normals" in a:
        n = a["normals"]
        out["normals.exr"] = maps.encode_exr(n)
        col = np.where((n == 0).all(-1, keepdims=True), 0, (n + 1) / 2 * 255 + 0.5)
        out["normals.png"] = maps.encode_png(np.clip(col, 0, 255).astype(np.uint8))
    if "boundary" in a:
        out["boundary.exr"] = maps.encode_exr(a["boundary"])
        out["boundary.png"] = _boundary_png(a["boundary"])
    if "labels" in a:
        out["labels.png"] = _labels_png(a["labels"])
    if "planes" in a:
        out["planes.json"] = (json.dumps(planes_document(bundle), indent=1) + "\n").encode()
    if not out:
        raise InputError("bundle holds no maps to export")
    return out


def planes_document(bundle):
    """The one ``planes.json`` schema (``popup export`` and ``popup run``): the
    bundle's source, model, frame, scale and alignment, and per plane ``label``,
    ``normal`` (unit, facing the camera), ``d_m`` (distance, in metres when the
    scale is metric, else the bundle's units), ``area_sr`` (solid angle),
    ``n_pixels``, ``n_inliers``, ``rms_m`` (fit residual) and ``segment``."""
    planes = bundle.get("planes")
    stats = {s["label"]: s for s in bundle.meta.get("planes", [])}
    rows = []
    for k, p in enumerate(planes if planes is not None else []):
        st = stats.get(k + 1, {})
        rows.append({"label": k + 1, "normal": [round(float(v), 7) for v in p[:3]],
                     "d_m": round(float(p[3]), 7), "area_sr": st.get("area"),
                     "n_pixels": st.get("n_pixels"), "n_inliers": st.get("n_inliers"),
                     "rms_m": st.get("rms_m"), "segment": st.get("segment")})
    return {"source": bundle.meta.get("source"), "model": bundle.meta.get("model"),
            "frame": bundle.meta.get("frame"), "equation": "n·X + d = 0",
            "scale": bundle.meta.get("scale"), "align": bundle.meta.get("align"),
            "planes": rows}

