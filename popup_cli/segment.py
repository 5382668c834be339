"""Plane segmentation from a plane-boundary map (paper §6).

Otsu's threshold separates boundary pixels from plane interiors; the connected
components of the interiors (4-connected, merged across the ±180° seam) are the
plane segments. Segments smaller than a fraction of the sphere are dropped, and
by default the boundary pixels and dropped segments are given back to their
neighbouring segments by a wrap-aware watershed on the boundary map, so the
model has no unlabelled "fat edges" (``fill=False`` keeps the paper's output).
"""

from __future__ import annotations

import warnings

import numpy as np

from popup_cli.constants import MIN_AREA
from popup_cli.errors import InputError
from popup_cli.sphere import check_equirect_shape, pad_wrap, solid_angle

__all__ = ["segment_planes", "segment_bundle", "otsu_threshold", "label_wrapped", "SegmentWarning"]


class SegmentWarning(UserWarning):
    """The boundary map gave no usable threshold."""


def otsu_threshold(boundary, valid=None):
    """Otsu's threshold (scikit-image) of the boundary values at ``valid`` pixels,
    or None (with a :class:`SegmentWarning`) when the values are constant."""
    from skimage.filters import threshold_otsu

    values = boundary[valid] if valid is not None else boundary.ravel()
    if values.size == 0 or values.min() == values.max():
        warnings.warn("the boundary map is constant: Otsu's threshold is undefined, so "
                      "every pixel is treated as plane interior", SegmentWarning, stacklevel=2)
        return None
    return float(threshold_otsu(values))


def label_wrapped(mask):
    """4-connected components of an (H, W) bool mask with columns wrapping.

    Returns (labels (H, W) int32 numbered 1..n, n), numbered like
    ``scipy.ndimage.label`` (in raster order of each component's first pixel).
    """
    import cv2  # OpenCV's labelling: the same labels as ndimage.label, ~2x faster

    mask = np.ascontiguousarray(mask, dtype=bool)
    n, lab = cv2.connectedComponents(mask.view(np.uint8), connectivity=4, ltype=cv2.CV_32S)
    n -= 1  # the background
    if n == 0:
        return lab.astype(np.int32), 0
    a, b = lab[:, 0], lab[:, -1]
    pairs = np.stack([a, b], 1)[(a > 0) & (b > 0) & (a != b)]
    if len(pairs):
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import connected_components

        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                           shape=(n + 1, n + 1))
        _, comp = connected_components(graph, directed=False)
        # number the merged components 1..m in the order of their smallest label
        _, first, inverse = np.unique(comp[1:], return_index=True, return_inverse=True)
        rank = np.empty(len(first), np.int32)
        rank[np.argsort(first)] = np.arange(1, len(first) + 1, dtype=np.int32)
        table = np.concatenate([[0], rank[inverse.reshape(-1)]]).astype(np.int32)
        lab, n = table.take(lab), len(first)
    return lab.astype(np.int32), int(n)


def _renumber(labels):
    """Relabel the positive ids present to 1..m, keeping their order."""
    counts = np.bincount(labels.ravel()) if labels.size else np.zeros(1, np.int64)
    present = np.flatnonzero(counts[1:]) + 1
    table = np.zeros(len(counts), dtype=np.int32)
    table[present] = np.arange(1, len(present) + 1, dtype=np.int32)
    return table.take(labels), len(present)  # take(): fancy indexing is ~3x slower


def _watershed_wrapped(boundary, markers, fill_mask):
    """Flood ``fill_mask`` pixels from ``markers`` on ``boundary`` with columns
    wrapping: the map is padded with a quarter of its width on each side. (A pad
    of 64 columns was 1.4× faster with the same labels on the benchmark rooms, but a
    region to fill that crosses the seam wider than the pad is then flooded from one
    side only: kept at a quarter.)"""
    from skimage.segmentation import watershed

    h, w = markers.shape
    pad = max(1, w // 4)

    def wrap(a):
        return pad_wrap(a, 0, pad)

    work = wrap(fill_mask)
    grown = work.copy()  # 4-connected dilation by one pixel
    grown[1:] |= work[:-1]
    grown[:-1] |= work[1:]
    grown[:, 1:] |= work[:, :-1]
    grown[:, :-1] |= work[:, 1:]
    mask = grown & wrap((markers > 0) | fill_mask)
    flooded = watershed(wrap(boundary), wrap(markers), mask=mask, connectivity=1)
    return np.where(fill_mask, flooded[:, pad:pad + w], markers).astype(np.int32)


NORMAL_MODES = ("off", "auto", "manhattan")
NORMAL_CLASS_DEG = 20.0  # floor/ceiling within this of ±y, walls within this of level
WALL_AXIS_DEG = 30.0  # a wall's normal within this of ±x or ±z joins that axis' class


def manhattan_classes(normals, valid=None, *, tol_deg=NORMAL_CLASS_DEG,
                      axis_deg=WALL_AXIS_DEG):
    """Each pixel's orientation class in a Manhattan frame (an aligned bundle whose
    alignment found two horizontal vanishing directions, DESIGN.md §7).

    Parameters
    ----------
    normals : (H, W, 3) float
        Unit normals in the aligned frame (+y up), zero where unknown.
    valid : (H, W) bool or None
        Pixels to classify (default: all with a normal).
    tol_deg : float
        Floor: normal within this of +y; ceiling: of −y; walls: within this of level.
    axis_deg : float
        A wall joins the class of the axis (+x, −x, +z, −z) its normal is within
        this of.

    Returns
    -------
    (H, W) int32
        0 = none (sloped, or a wall between the axes), 1 floor, 2 ceiling, 3..6 the
        walls facing +z, +x, −z, −x.
    """
    n = np.asarray(normals, np.float64)
    ok = np.linalg.norm(n, axis=-1) > 0.5
    if valid is not None:
        ok &= np.asarray(valid, bool)
    y = n[..., 1]
    cls = np.zeros(n.shape[:2], np.int32)
    cls[ok & (y > np.cos(np.radians(tol_deg)))] = 1
    cls[ok & (y < -np.cos(np.radians(tol_deg)))] = 2
    az = np.degrees(np.arctan2(n[..., 0], n[..., 2]))  # 0: facing +z, 90: facing +x
    q = np.round(az / 90.0)
    wall = ok & (np.abs(y) < np.sin(np.radians(tol_deg))) & (np.abs(az - 90.0 * q) < axis_deg)
    cls[wall] = 3 + np.mod(q[wall], 4).astype(np.int32)
    return cls


def segment_planes(boundary, *, valid=None, min_area=MIN_AREA, fill=True, threshold=None,
                   normals=None):
    """Segment a plane-boundary map into plane segments.

    Pixels at or below the threshold are plane interior; their 4-connected
    components, merged across the ±180° seam, are the segments.

    Parameters
    ----------
    boundary : (H, W) float
        ≥ 0, 1/m; larger = more likely a plane boundary. Equirectangular (W = 2H).
    valid : (H, W) bool or None, optional
        Pixels with known depth; None: all. Invalid pixels get 0 and are left
        out of Otsu's threshold.
    min_area : float, optional
        Segments covering less than this fraction of the sphere's solid angle
        (4π sr) are dropped; in [0, 1).
    fill : bool, optional
        Give boundary pixels and dropped segments to neighbouring
        segments by a wrap-aware watershed on ``boundary`` (False: leave them 0).
    threshold : float or None, optional
        A fixed boundary threshold (1/m) instead of Otsu's.

    Returns
    -------
    labels : (H, W) int32
        0 = no plane, 1..K = segment k.
    info : dict
        ``threshold`` (float, the one used; None when the boundary map is
        constant, with a :class:`SegmentWarning`, and every valid pixel is
        interior), ``n_components`` (components before dropping), ``n_dropped``
        (components under ``min_area``) and ``n_segments`` (K).

    Raises
    ------
    InputError
        When ``boundary`` is not (H, W) with W = 2H or ``min_area`` is not in
        [0, 1).

    Examples
    --------
    >>> from popup_cli.analytic import analytic_room
    >>> room = analytic_room(64, seed=0)
    >>> labels, info = segment_planes(room["boundary"], valid=room["depth"] > 0)
    >>> labels.shape, info["n_segments"]
    ((64, 128), 11)
    """
    h, w = check_equirect_shape(boundary.shape, "boundary")
    if not 0 <= min_area < 1:
        raise InputError(f"min_area must be a fraction of the sphere in [0, 1), got {min_area}")
    boundary = np.asarray(boundary, dtype=np.float32)
    valid = np.ones((h, w), bool) if valid is None else np.asarray(valid, bool)
    if threshold is None:
        threshold = otsu_threshold(boundary, valid)
    interior = valid.copy() if threshold is None else valid & (boundary <= threshold)
    if normals is None:
        labels, n = label_wrapped(interior)
    else:  # components of one orientation each: walls split at their corners
        classes = manhattan_classes(normals, valid)
        labels = np.zeros((h, w), np.int32)
        n = 0
        for c in range(1, 7):
            lab, k = label_wrapped(interior & (classes == c))
            labels = np.where(lab > 0, lab + n, labels)
            n += k
    area = np.bincount(labels.ravel(), weights=solid_angle(h, w).ravel(),
                       minlength=n + 1) / (4 * np.pi)
    small = area < min_area
    small[0] = False
    n_dropped = int(small[1:].sum())
    if n_dropped:
        labels = np.where(small.take(labels), 0, labels).astype(np.int32)
    if fill:
        todo = valid & (labels == 0)
        if todo.any() and labels.max() > 0:
            labels = _watershed_wrapped(boundary, labels, todo)
    labels[~valid] = 0
    labels, k = _renumber(labels)
    info = {"threshold": threshold, "n_components": int(n), "n_dropped": n_dropped,
            "n_segments": int(k)}
    return labels.astype(np.int32), info


def segment_bundle(bundle, *, min_area=MIN_AREA, fill=True, threshold=None, normals="off"):
    """``popup segment`` on a :class:`popup_cli.bundle.Bundle`, in place.

    Needs 'boundary' ('depth', when present, marks the valid pixels); writes
    'labels', drops the stale 'planes' and 'plane_depth' and records the stage.

    Parameters
    ----------
    bundle : popup_cli.bundle.Bundle
        Needs ``boundary`` ((H, W) float32, ≥ 0, 1/m); ``depth`` > 0 (metres),
        when present, marks the valid pixels. Gets ``labels`` ((H, W) int32,
        0 = no plane, 1..K).
    min_area : float, optional
        As in :func:`segment_planes`: the smallest segment, as a fraction of the
        sphere.
    fill : bool, optional
        As in :func:`segment_planes`: give boundary pixels to their neighbours.
    threshold : float or None, optional
        As in :func:`segment_planes`: a fixed threshold (1/m) instead of Otsu's.

    Returns
    -------
    dict
        The info dict of :func:`segment_planes` (``threshold``, ``n_components``,
        ``n_dropped``, ``n_segments``), also recorded in the stage.

    Raises
    ------
    InputError
        When the bundle has no ``boundary``, all of its depth is unknown, or a
        parameter is out of range.

    Examples
    --------
    >>> from popup_cli.analytic import analytic_room
    >>> b = analytic_room(64, seed=0)
    >>> segment_bundle(b)["n_segments"], b.meta["stages"][-1]["name"]
    (11, 'segment')
    """
    (boundary,) = bundle.require("boundary", stage="segment")
    valid = None
    if "depth" in bundle:
        valid = bundle["depth"] > 0
        if not valid.any():
            raise InputError("all depth is unknown (0 or non-finite)")
    if normals not in NORMAL_MODES:
        raise InputError(f"--normals must be one of {', '.join(NORMAL_MODES)}, got {normals!r}")
    use = None
    if normals != "off":
        al = bundle.meta.get("align") or {}
        manhattan = bool(al.get("aligned") and al.get("manhattan"))
        if "normals" in bundle and (manhattan or normals == "manhattan"):
            use = bundle["normals"]
        elif normals == "manhattan":
            raise InputError("--normals manhattan needs the bundle's normals in an aligned "
                             "Manhattan frame (popup align found none): use --normals auto")
    labels, info = segment_planes(boundary, valid=valid, min_area=min_area, fill=fill,
                                  threshold=threshold, normals=use)
    info["normals"] = "manhattan" if use is not None else "off"
    bundle["labels"] = labels
    for key in ("planes", "plane_depth"):  # stale once the segments change
        bundle.arrays.pop(key, None)
    bundle.add_stage("segment", {"min_area": min_area, "fill": fill, "threshold": threshold,
                                 "normals_mode": normals, **info})
    return info
