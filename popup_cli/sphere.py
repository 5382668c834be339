"""Equirectangular images on the sphere: pixel ↔ lon/lat ↔ ray, solid angles,
wrap-aware neighbourhoods and resampling.

Conventions (DESIGN.md §1): an image has H rows and W = 2H columns; the centre
of pixel (i, j) is at ``lon = ((j + 0.5) / W)·2π − π`` and
``lat = π/2 − ((i + 0.5) / H)·π``; its unit ray is
``b = (cos lat·sin lon, sin lat, −cos lat·cos lon)`` in a right-handed, y-up
frame whose image centre looks along −z. Columns wrap (lon is periodic); rows
do not.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from popup_cli.errors import InputError

__all__ = [
    "check_equirect_shape",
    "pixel2lonlat",
    "lonlat2pixel",
    "lonlat2ray",
    "ray2lonlat",
    "equirect_lonlat",
    "equirect_rays",
    "solid_angle",
    "vector_length",
    "pad_wrap",
    "wrap_neighbours_differ",
    "sample_equirect",
]


def check_equirect_shape(shape, name="image"):
    """Return (H, W) of an equirectangular map, or raise InputError.

    shape : tuple, the array's shape; only its first two entries are checked.
    """
    if len(shape) < 2:
        raise InputError(f"{name} must have shape (H, W[, C]), got {tuple(shape)}")
    h, w = int(shape[0]), int(shape[1])
    if h < 2 or w != 2 * h:
        raise InputError(f"{name} must be equirectangular with W = 2H, got {h}x{w} (HxW)")
    return h, w


def pixel2lonlat(i, j, h, w):
    """Pixel coordinates (row i, column j; fractional allowed, 0 = first pixel's
    centre) → (lon, lat) in radians. lon in [−π, π), lat in (−π/2, π/2)."""
    i = np.asarray(i, dtype=np.float64)
    j = np.asarray(j, dtype=np.float64)
    lon = (j + 0.5) / w * (2 * np.pi) - np.pi
    lat = np.pi / 2 - (i + 0.5) / h * np.pi
    return lon, lat


def lonlat2pixel(lon, lat, h, w):
    """(lon, lat) in radians → fractional pixel coordinates (i, j), the inverse
    of :func:`pixel2lonlat`; j is wrapped into [−0.5, W − 0.5)."""
    lon = np.asarray(lon, dtype=np.float64)
    lat = np.asarray(lat, dtype=np.float64)
    j = (lon + np.pi) / (2 * np.pi) * w - 0.5
    j = np.mod(j + 0.5, w) - 0.5
    i = (np.pi / 2 - lat) / np.pi * h - 0.5
    return i, j


def lonlat2ray(lon, lat):
    """(lon, lat) → unit rays (..., 3) in the camera frame."""
    lon = np.asarray(lon, dtype=np.float64)
    lat = np.asarray(lat, dtype=np.float64)
    c = np.cos(lat)
    return np.stack([c * np.sin(lon), np.sin(lat), -c * np.cos(lon)], axis=-1)


def ray2lonlat(xyz):
    """Rays (..., 3), any non-zero length → (lon, lat) in radians."""
    xyz = np.asarray(xyz, dtype=np.float64)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    lon = np.arctan2(x, -z)
    lat = np.arctan2(y, np.hypot(x, z))
    return lon, lat


@lru_cache(maxsize=8)
def equirect_lonlat(h, w):
    """Per-pixel (lon, lat) maps, each (H, W) float64, read-only and cached."""
    lon, lat = pixel2lonlat(np.arange(h)[:, None], np.arange(w)[None, :], h, w)
    lon, lat = np.broadcast_to(lon, (h, w)).copy(), np.broadcast_to(lat, (h, w)).copy()
    lon.setflags(write=False)
    lat.setflags(write=False)
    return lon, lat


@lru_cache(maxsize=8)
def equirect_rays(h, w, dtype=np.float32):
    """Per-pixel unit rays b, (H, W, 3), read-only and cached."""
    lon, lat = equirect_lonlat(h, w)
    rays = lonlat2ray(lon, lat).astype(dtype)
    rays.setflags(write=False)
    return rays


@lru_cache(maxsize=8)
def solid_angle(h, w):
    """Solid angle of each pixel in steradians, (H, W) float64; sums to 4π.

    A pixel spans Δlon = 2π/W and the latitudes between its row's edges, so its
    solid angle is ``Δlon·(sin lat_top − sin lat_bottom)``.
    """
    edges = np.pi / 2 - np.arange(h + 1) / h * np.pi
    rows = (2 * np.pi / w) * (np.sin(edges[:-1]) - np.sin(edges[1:]))
    out = np.broadcast_to(rows[:, None], (h, w)).copy()
    out.setflags(write=False)
    return out


def vector_length(v):
    """Lengths of 3-vectors along the last axis: ``np.linalg.norm(v, axis=-1)`` to
    the bit (x², y², z² summed in that order), without numpy's slow reduction over a
    length-3 axis (3-5x faster on maps and meshes).

    >>> float(vector_length(np.array([3.0, 4.0, 12.0])))
    13.0
    """
    v = np.asarray(v)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.sqrt(x * x + y * y + z * z)


def face_camera(normals, rays=None):
    """Vectors (H, W, 3) turned to face the camera (``n·b ≤ 0`` for each pixel's ray
    b, DESIGN.md §2); ``rays`` default to :func:`equirect_rays`. Returns (normals,
    bool mask of the flipped pixels)."""
    n = np.asarray(normals)
    if rays is None:
        rays = equirect_rays(*n.shape[:2])
    away = np.einsum("ijk,ijk->ij", n, rays) > 0
    return np.where(away[..., None], -n, n), away


def pad_wrap(image, rows, cols):
    """Pad an (H, W, ...) map by ``cols`` columns that wrap around and ``rows``
    rows that repeat the edge row (rows do not wrap)."""
    pad = [(rows, rows), (0, 0)] + [(0, 0)] * (image.ndim - 2)
    out = np.pad(image, pad, mode="edge") if rows else image
    if cols:
        out = np.concatenate([out[:, -cols:], out, out[:, :cols]], axis=1)
    return out


def wrap_neighbours_differ(labels):
    """(H, W) bool: pixels whose 4-neighbour (columns wrapping) has another value."""
    out = np.zeros(labels.shape, dtype=bool)
    dv = labels[1:] != labels[:-1]
    out[1:] |= dv
    out[:-1] |= dv
    dh = labels != np.roll(labels, -1, axis=1)
    out |= dh
    out |= np.roll(dh, 1, axis=1)
    return out


def sample_equirect(image, lon, lat, *, mode="bilinear", valid=None):
    """Sample an equirectangular map at directions (lon, lat).

    image : (H, W) or (H, W, C) array.
    lon, lat : arrays of one shape S, radians.
    mode : ``"bilinear"`` (columns wrap, rows clamp) or ``"nearest"`` (for labels).
    valid : optional (H, W) bool; bilinear weights of invalid pixels are dropped
        and the rest renormalised, so unknown values never bleed in. Where no
        neighbour is valid the result is 0.

    Returns an array of shape S (+ (C,)), float64 for bilinear, image's dtype for
    nearest.
    """
    if mode not in ("bilinear", "nearest"):
        raise InputError(f"mode must be 'bilinear' or 'nearest', got {mode!r}")
    h, w = image.shape[:2]
    return apply_sampling(image, sampling_plan(lon, lat, h, w), mode=mode, valid=valid)


def sampling_plan(lon, lat, h, w):
    """Where directions (lon, lat) fall on an H×W equirectangular grid: the
    nearest pixels and the bilinear corners and weights (columns wrap, rows
    clamp), computed once so that several maps can be sampled with
    :func:`apply_sampling` without redoing the trigonometry."""
    fi, fj = lonlat2pixel(lon, lat, h, w)
    near_i = np.clip(np.rint(fi).astype(np.int64), 0, h - 1)
    near_j = np.mod(np.rint(fj).astype(np.int64), w)
    fi = np.clip(fi, 0.0, h - 1.0)
    i0 = np.minimum(np.floor(fi).astype(np.int64), h - 2) if h > 1 else np.zeros_like(near_i)
    j0 = np.floor(fj).astype(np.int64)
    wi = fi - i0
    wj = fj - j0
    j0 = np.mod(j0, w)
    return {"shape": (h, w), "near": (near_i, near_j), "i0": i0, "j0": j0,
            "j1": np.mod(j0 + 1, w), "wi": wi, "wj": wj}


def _flat_plan(plan):
    """The plan as flat pixel indices: the nearest pixel's, and the four bilinear
    corners' with their weights (made once per plan, kept in it: one gather per
    corner instead of two-index fancy indexing, the same numbers)."""
    got = plan.get("flat")
    if got is None:
        w = plan["shape"][1]
        i0, j0, j1, wi, wj = plan["i0"], plan["j0"], plan["j1"], plan["wi"], plan["wj"]
        near_i, near_j = plan["near"]
        got = (near_i * w + near_j,
               [(i0 * w + j0, (1 - wi) * (1 - wj)), (i0 * w + j1, (1 - wi) * wj),
                ((i0 + 1) * w + j0, wi * (1 - wj)), ((i0 + 1) * w + j1, wi * wj)])
        plan["flat"] = got
    return got


def apply_sampling(image, plan, *, mode="bilinear", valid=None):
    """Sample ``image`` with a :func:`sampling_plan` (see :func:`sample_equirect`)."""
    if tuple(image.shape[:2]) != tuple(plan["shape"]):
        raise InputError(f"map is {image.shape[0]}x{image.shape[1]} but the sampling plan "
                         f"is for {plan['shape'][0]}x{plan['shape'][1]}")
    near, corners = _flat_plan(plan)
    flat = image.reshape((-1,) + image.shape[2:])  # a view for contiguous maps
    if mode == "nearest":
        return np.take(flat, near, axis=0)
    vflat = None if valid is None else valid.reshape(-1)
    acc = 0.0
    wsum = 0.0
    for idx, wt in corners:
        if vflat is not None:
            wt = wt * vflat[idx]
        val = np.take(flat, idx, axis=0).astype(np.float64)
        acc = acc + (val * wt[..., None] if image.ndim == 3 else val * wt)
        wsum = wsum + wt
    if valid is None:
        return acc
    safe = np.where(wsum > 0, wsum, 1.0)
    return acc / (safe[..., None] if image.ndim == 3 else safe)


def normals_to_local(normals, lon):
    """Camera-frame vectors (..., 3) → each pixel's local frame (DESIGN.md §4): the
    camera frame turned by the pixel's longitude about y, so that a wall facing
    the camera has the same local normal (0, 0, 1) at every longitude.
    ``n_local = Ry(lon) · n`` with ``Ry(a) = [[cos a, 0, sin a], [0, 1, 0],
    [−sin a, 0, cos a]]``; lon broadcasts against ``normals[..., 0]``.

    Examples
    --------
    >>> import numpy as np
    >>> wall = np.array([-1.0, 0.0, 0.0])  # the wall at lon = +90° faces the camera along −x
    >>> normals_to_local(wall, np.pi / 2).round(6) + 0.0
    array([0., 0., 1.])
    """
    n = np.asarray(normals)
    c, s = np.cos(lon), np.sin(lon)
    out = np.empty(n.shape, np.result_type(n.dtype, np.float32))
    out[..., 0] = c * n[..., 0] + s * n[..., 2]
    out[..., 1] = n[..., 1]
    out[..., 2] = -s * n[..., 0] + c * n[..., 2]
    return out


def normals_from_local(normals, lon):
    """The inverse of :func:`normals_to_local`: ``n = Ry(−lon) · n_local``."""
    return normals_to_local(normals, -np.asarray(lon))

