"""Ground truth from a depth map alone (paper §4.1): surface normals and the
principal curvatures, whose L2 norm is the plane-boundary map.

Normals
    ``"mesh"`` (the paper's method): the depth is resampled at the vertices of
    an icosahedral grid, the vertices are scaled by their depth, and each
    pixel takes the normal of the mesh face its ray passes through.
    ``"image"`` (faster): the cross product of wrap-aware central differences of
    the back-projected points.

Curvature
    The shape operator S (the second fundamental form in an orthonormal tangent
    basis: the symmetric 2×2 matrix [[A, B], [B, C]]) is fitted per pixel by
    least squares over a window: the normal changes ΔN ≈ −S·ΔX for the
    position changes ΔX of the window's pixels, both expressed in the tangent
    basis. Its eigenvalues are κ1, κ2 and ``boundary = ‖(κ1, κ2)‖₂`` (1/m).
    Windows wrap across the ±180° seam and skip unknown depth.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from popup_cli.errors import InputError
from popup_cli.sphere import check_equirect_shape, equirect_rays

__all__ = ["derive", "derive_bundle", "normals_from_depth", "shape_operator",
           "default_window", "estimate_noise", "DeriveResult", "NORMAL_METHODS"]

NORMAL_METHODS = ("mesh", "image")


@dataclass
class DeriveResult:
    """normals (H, W, 3) float32, unit, facing the camera (0 where unknown);
    boundary (H, W) float32, ‖(κ1, κ2)‖ in 1/m; k1, k2 (H, W) float32 principal
    curvatures (|k1| ≥ |k2|; positive where the surface bends towards the camera);
    params : the method, smoothing and window used."""

    normals: np.ndarray
    boundary: np.ndarray
    k1: np.ndarray
    k2: np.ndarray
    params: dict


def check_depth(depth):
    """Validate a depth map for deriving; returns (depth float64, valid mask)."""
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise InputError(f"depth must have shape (H, W), got {depth.shape}")
    check_equirect_shape(depth.shape, "depth")
    if depth.dtype.kind != "f":
        raise InputError(f"depth must be a float map in metres, got {depth.dtype.name}")
    valid = np.isfinite(depth) & (depth > 0)
    if not valid.any():
        raise InputError("all depth is unknown (0 or non-finite): nothing to derive")
    return np.where(valid, depth, 0).astype(np.float32), valid


NOISY = 2e-3  # relative depth noise above which derive smooths before differentiating


def estimate_noise(depth, valid):
    """Relative depth noise σ (0.01 = 1 %) from the median absolute second
    difference of log-depth along rows near the equator (planes contribute
    ~(2π/W)², far below any real noise)."""
    h, w = depth.shape
    band = slice(h // 4, h - h // 4)
    logd = np.log(np.where(valid[band], depth[band], 1.0))
    ok = valid[band] & np.roll(valid[band], 1, 1) & np.roll(valid[band], -1, 1)
    d2 = np.roll(logd, 1, 1) - 2 * logd + np.roll(logd, -1, 1)
    vals = np.abs(d2[ok])
    return float(np.median(vals) / 0.6745 / np.sqrt(6)) if vals.size else 0.0


def default_window(width, noise=0.0):
    """(smooth, window) in pixels for a width and relative depth noise: (1, 3)
    for clean depth, (5, 5) for noisy depth at 512 columns, both growing with
    the width so they span the same angle at any resolution."""
    scale = max(1.0, width / 512)
    if noise <= NOISY:
        return 1, int(2 * max(1, round(scale)) + 1)
    side = int(2 * round(2 * scale) + 1)
    return side, side


def _orient(n, rays):
    from popup_cli.sphere import face_camera
    return face_camera(n, rays)[0]


def _unit(v, eps=1e-12):
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(norm > eps, v / np.maximum(norm, eps), 0.0)


@lru_cache(maxsize=4)
def _pixel_faces(h, w, level):
    """Index of the icosphere face each pixel's ray passes through (cached).

    The grid's triangles are acute, so the face holding a direction is one of
    the faces around its nearest vertex: a k-d tree finds that vertex and a
    sign test on the (at most six) faces around it picks the face.
    """
    from scipy.spatial import cKDTree

    from popup_cli.icosphere import icosphere

    verts, faces = icosphere(level)
    around = np.full((len(verts), 6), -1, np.int64)
    order = np.argsort(faces.ravel(), kind="stable")
    owner = faces.ravel()[order]
    start = np.searchsorted(owner, np.arange(len(verts)))
    slot = np.arange(len(order)) - start[owner]
    around[owner, slot] = order // 3
    rays = equirect_rays(h, w, np.float64).reshape(-1, 3)
    _, nearest = cKDTree(verts).query(rays)
    cand = around[nearest]  # (N, 6), -1 for the 5-valent vertices' missing slot
    tri = verts[faces[np.maximum(cand, 0)]]  # (N, 6, 3, 3)
    b = rays[:, None, :]
    score = np.minimum.reduce([
        np.einsum("nkj,nkj->nk", np.cross(tri[:, :, 0], tri[:, :, 1]), b),
        np.einsum("nkj,nkj->nk", np.cross(tri[:, :, 1], tri[:, :, 2]), b),
        np.einsum("nkj,nkj->nk", np.cross(tri[:, :, 2], tri[:, :, 0]), b)])
    score[cand < 0] = -np.inf
    idx = cand[np.arange(len(cand)), np.argmax(score, axis=1)].reshape(h, w)
    idx.setflags(write=False)
    return idx


def normals_from_depth(depth, *, method="mesh", level=None, smooth=1):
    """Unit normals (H, W, 3) float32 facing the camera from depth alone.

    depth : (H, W) float, metres (range); 0 or non-finite = unknown.
    method : ``"mesh"`` (paper: icosahedral mesh at ``level``, default one level
        finer than the pixel pitch) or ``"image"`` (central differences of the
        back-projected points, box-smoothed over ``smooth`` pixels first, which
        keeps planes exact and tames depth noise).
    Pixels whose normal cannot be computed (unknown depth nearby) get 0.
    """
    d, valid = check_depth(depth)
    h, w = d.shape
    rays = equirect_rays(h, w)
    if method == "image":
        r = max(1, int(smooth) // 2)
        x = d[..., None].astype(np.float32) * equirect_rays(h, w)
        if smooth > 1:  # box-smoothed points: their differences stay in the plane
            x, _ = _box_mean(x, valid, r)
        der = [_derivatives(c, r) for c in _split(x)]
        nrm = _normalise(_cross([g[0] for g in der], [g[1] for g in der]))
        flip = _dot(nrm, _split(rays)) > 0
        n = np.stack([np.where(flip, -c, c) for c in nrm], axis=-1)
        ok = valid & np.roll(valid, r, 1) & np.roll(valid, -r, 1)
        ok[r:] &= valid[:-r]
        ok[:-r] &= valid[r:]
        return np.where(ok[..., None], n, 0.0).astype(np.float32)
    elif method == "mesh":
        from popup_cli.icosphere import icosphere, level_for_width, sample_at_vertices

        level = min(level_for_width(w) + 1, 10) if level is None else int(level)
        verts, faces = icosphere(level)
        # interpolate inverse depth: on a plane 1/r = −(n·b)/d is linear in the
        # ray b, so planes stay far flatter than with interpolated range
        inv = np.where(valid, 1.0 / np.where(valid, d, 1.0), 0.0)
        r = 1.0 / np.maximum(sample_at_vertices(inv, verts, valid=valid), 1e-12)
        known = sample_at_vertices(valid.astype(np.float64), verts) > 0.999
        p = verts * r[:, None]
        t = p[faces]
        fn = _unit(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]))
        fok = known[faces].all(axis=1)
        idx = _pixel_faces(h, w, level)
        n = fn[idx]
        ok = fok[idx] & valid
    else:
        raise InputError(f"normals method must be one of {', '.join(NORMAL_METHODS)}, "
                         f"got {method!r}")
    n = _orient(n, rays)
    return np.where(ok[..., None], n, 0.0).astype(np.float32)


def _row_radii(h, w, r):
    """Horizontal radius per row so a window spans about the same angle on the
    sphere as vertically: r / cos(lat), at most W/8 columns."""
    lat = np.pi / 2 - (np.arange(h) + 0.5) / h * np.pi
    return np.minimum(np.round(r / np.maximum(np.cos(lat), 1e-6)), max(r, w // 8)).astype(int)


def _box_mean(stack, valid, r):
    """Wrap-aware mean over a window of (H, W, C) maps, skipping invalid pixels:
    2r+1 rows by 2·r_row+1 columns, r_row = :func:`_row_radii` (the window
    widens towards the poles, where equirectangular pixels are narrow).

    Returns (means (H, W, C) float32, count of valid pixels (H, W)).
    """
    import cv2

    h, w, c = stack.shape
    wgt = valid.astype(np.float32)
    src = np.empty((h, w, c + 1), np.float32)
    src[..., :c] = stack * wgt[..., None]
    src[..., c] = wgt
    vert = np.empty_like(src)
    for c0 in range(0, c + 1, 4):  # OpenCV filters up to 4 channels at once
        part = np.ascontiguousarray(src[..., c0:c0 + 4])
        res = cv2.boxFilter(part, -1, (1, 2 * r + 1), normalize=False,
                            borderType=cv2.BORDER_REPLICATE)
        vert[..., c0:c0 + 4] = res.reshape(part.shape)
    radii = _row_radii(h, w, r)
    out = np.empty_like(vert)
    for rad in np.unique(radii):
        rows = np.flatnonzero(radii == rad)
        block = vert[rows]
        pad = np.concatenate([block[:, -rad - 1:], block, block[:, :rad]], axis=1)
        cs = np.cumsum(pad, axis=1, dtype=np.float64)
        out[rows] = (cs[:, 2 * rad + 1:] - cs[:, :w]).astype(np.float32)
    cnt = out[..., c]
    return out[..., :c] / np.maximum(cnt, 1)[..., None], cnt


def _split(v):
    """(H, W, 3) → three contiguous (H, W) float32 components."""
    return [np.ascontiguousarray(v[..., i], dtype=np.float32) for i in range(3)]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _normalise(v):
    norm = np.sqrt(_dot(v, v))
    inv = np.where(norm > 1e-12, 1.0 / np.maximum(norm, 1e-30), 0.0).astype(np.float32)
    return [c * inv for c in v]


def _derivatives(x, r):
    """Central differences of an (H, W) map per pixel step: d/du over ±r_row
    columns (:func:`_row_radii`, wrapping) and d/dv over ±r rows (one-sided at
    the top and bottom)."""
    h, w = x.shape
    du = np.empty_like(x)
    radii = _row_radii(h, w, r)
    for rad in np.unique(radii):
        rows = np.flatnonzero(radii == rad)
        block = x[rows]
        du[rows] = (np.roll(block, -rad, axis=1) - np.roll(block, rad, axis=1)) * \
            np.float32(0.5 / rad)
    dv = np.empty_like(x)
    dv[r:h - r] = (x[2 * r:] - x[:h - 2 * r]) * np.float32(0.5 / r)
    for i in list(range(r)) + list(range(h - r, h)):
        lo, hi = max(i - r, 0), min(i + r, h - 1)
        dv[i] = (x[hi] - x[lo]) / max(hi - lo, 1)
    return du, dv


def shape_operator(points, normals, valid, *, window=3):
    """Principal curvatures from the derivatives of the normal field in a
    tangent basis.

    points : (H, W, 3) back-projected points X (metres); normals : (H, W, 3) unit.
    valid : (H, W) bool, pixels that take part. window : odd side in pixels.

    X and N are averaged over the window (wrap-aware, skipping invalid pixels)
    and differentiated over ±window/2 pixels; with the tangent basis (t1, t2) of
    each pixel's normal, A = Tᵀ[X_u X_v] and B = Tᵀ[N_u N_v] give the shape
    operator S = −B·A⁻¹, symmetrised (the second fundamental form [[A, B], [B,
    C]]), whose eigenvalues are κ1, κ2.

    Returns (k1, k2) (H, W) float32 in 1/m, |k1| ≥ |k2|, 0 where undefined.
    """
    if window < 3 or window % 2 == 0:
        raise InputError(f"window must be an odd number ≥ 3, got {window}")
    r = window // 2
    means, cnt = _box_mean(np.concatenate([points, normals], axis=-1), valid, r)
    ok = valid & (cnt >= 0.5 * window * window)
    ok &= np.roll(ok, r, axis=1) & np.roll(ok, -r, axis=1)
    ok[r:] &= ok[:-r].copy()
    ok[:-r] &= ok[r:].copy()
    xs, ns = _split(means[..., :3]), _split(means[..., 3:])
    xd = [_derivatives(c, r) for c in xs]
    nd = [_derivatives(c, r) for c in ns]
    xu, xv = [d[0] for d in xd], [d[1] for d in xd]
    nu, nv = [d[0] for d in nd], [d[1] for d in nd]
    n = _normalise(_split(normals))
    use_y = np.abs(n[1]) < 0.9  # reference axis for the tangent basis
    zero = np.zeros_like(n[0])
    ref = [np.where(use_y, zero, 1.0).astype(np.float32), use_y.astype(np.float32), zero]
    t1 = _normalise(_cross(ref, n))
    t2 = _cross(n, t1)
    a11, a12, a21, a22 = _dot(t1, xu), _dot(t1, xv), _dot(t2, xu), _dot(t2, xv)
    b11, b12, b21, b22 = _dot(t1, nu), _dot(t1, nv), _dot(t2, nu), _dot(t2, nv)
    det = a11 * a22 - a12 * a21
    scale = a11 ** 2 + a12 ** 2 + a21 ** 2 + a22 ** 2
    good = ok & (np.abs(det) > 1e-6 * scale)
    inv = np.where(good, 1.0 / np.where(good, det, 1.0), 0.0).astype(np.float32)
    # S = -B A^-1 with A^-1 = [[a22, -a12], [-a21, a11]] / det
    s11 = (b12 * a21 - b11 * a22) * inv
    s12 = (b11 * a12 - b12 * a11) * inv
    s21 = (b22 * a21 - b21 * a22) * inv
    s22 = (b21 * a12 - b22 * a11) * inv
    off = 0.5 * (s12 + s21)
    mean = 0.5 * (s11 + s22)
    disc = np.sqrt(0.25 * (s11 - s22) ** 2 + off ** 2)
    ka, kb = mean + disc, mean - disc
    first = np.abs(ka) >= np.abs(kb)
    k1 = np.where(first, ka, kb)
    k2 = np.where(first, kb, ka)
    return np.where(good, k1, 0.0), np.where(good, k2, 0.0)


def derive(depth, *, normals="image", window=None, level=None, smooth=None):
    """Normals and the plane-boundary map from a depth map.

    depth : (H, W) float, metres (range along the ray); 0 or non-finite = unknown.
    normals : ``"image"`` (default) or ``"mesh"`` (the paper's); see
        :func:`normals_from_depth`.
    window : odd side (pixels) of the curvature fit; smooth : side of the box
        that smooths the points before image normals. Both default to
        :func:`default_window` for the depth's width and its noise, estimated
        by :func:`estimate_noise`.

    Returns a :class:`DeriveResult` (``smooth`` and ``window`` used are in its
    ``params``). The curvature is fitted with the normals
    derived here, never with given ones, so a dataset's ground truth is made the
    same way whatever else it holds.

    Examples
    --------
    >>> from popup_cli.analytic import analytic_room
    >>> res = derive(analytic_room(64, seed=0)["depth"])
    >>> res.normals.shape, res.boundary.shape
    ((64, 128, 3), (64, 128))
    """
    d, valid = check_depth(depth)
    h, w = d.shape
    if window is None or smooth is None:
        auto_smooth, auto_window = default_window(w, estimate_noise(d, valid))
        smooth = auto_smooth if smooth is None else smooth
        window = auto_window if window is None else window
    n = normals_from_depth(d, method=normals, level=level, smooth=int(smooth))
    known = valid & (np.abs(n).sum(-1) > 0)
    x = d[..., None] * equirect_rays(h, w)
    k1, k2 = shape_operator(x, n, known, window=window)
    boundary = np.hypot(k1, k2)
    return DeriveResult(n, boundary.astype(np.float32), k1.astype(np.float32),
                        k2.astype(np.float32),
                        {"normals": normals, "smooth": int(smooth), "window": int(window)})


def derive_bundle(bundle, *, normals="image", window=None, smooth=None, keep_normals=False):
    """``popup derive`` on a :class:`popup_cli.bundle.Bundle`, in place: normals
    (unless ``keep_normals`` and the bundle has some) and the boundary map from its
    depth (:func:`derive`); records the stage.

    Parameters
    ----------
    bundle : popup_cli.bundle.Bundle
        Needs ``depth`` ((H, W) float, metres, range along the ray; 0 or
        non-finite = unknown). Gets ``boundary`` ((H, W) float32, ≥ 0, 1/m) and,
        unless kept, ``normals`` ((H, W, 3) float32, unit, facing the camera, 0
        where unknown).
    normals : {"image", "mesh"}, optional
        How :func:`derive` computes the normals (see :func:`normals_from_depth`).
    window : int or None, optional
        Odd side (pixels) of the curvature fit; None: :func:`default_window`.
    smooth : int or None, optional
        Side (pixels) of the box that smooths the points before image normals;
        None: :func:`default_window`.
    keep_normals : bool, optional
        Keep the bundle's own normals when it has some (the boundary map is still
        fitted with the normals derived here).

    Returns
    -------
    DeriveResult
        What :func:`derive` gave: ``normals``, ``boundary``, ``k1``, ``k2`` and
        the ``params`` used (recorded in the stage with ``keep_normals``).

    Raises
    ------
    InputError
        When the bundle has no ``depth``, it is not a 2:1 float map, or all of it
        is unknown.

    Examples
    --------
    >>> from popup_cli.analytic import analytic_room
    >>> b = analytic_room(64, seed=0)
    >>> res = derive_bundle(b, keep_normals=True)
    >>> b.meta["stages"][-1]["name"], b["boundary"].shape
    ('derive', (64, 128))
    """
    (depth,) = bundle.require("depth", stage="derive")
    res = derive(depth, normals=normals, window=window, smooth=smooth)
    if not keep_normals or "normals" not in bundle:
        bundle["normals"] = res.normals
    bundle["boundary"] = res.boundary
    bundle.add_stage("derive", dict(res.params, keep_normals=keep_normals))
    return res

