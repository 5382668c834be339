"""The icosahedral grid: a subdivided icosahedron on the unit sphere.

Level L has ``10·4^L + 2`` vertices and ``20·4^L`` faces. Faces are wound
counter-clockwise seen from outside (their normal points away from the centre);
:mod:`popup_cli.mesh` reverses them so that they face the camera at the centre.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from popup_cli.errors import InputError
from popup_cli.sphere import ray2lonlat

__all__ = ["icosphere", "n_vertices", "n_faces", "level_for_width", "mean_edge_angle",
           "sample_at_vertices", "MAX_LEVEL"]

MAX_LEVEL = 10


def n_vertices(level):
    """Vertex count of the grid at ``level``: 10·4^L + 2."""
    return 10 * 4 ** level + 2


def n_faces(level):
    """Face count of the grid at ``level``: 20·4^L."""
    return 20 * 4 ** level


def _icosahedron():
    t = (1.0 + 5 ** 0.5) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0],
                  [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=np.float64)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
                  [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
                  [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
                  [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], dtype=np.int64)
    return v / np.linalg.norm(v, axis=1, keepdims=True), f


def _subdivide(v, f):
    """Split every triangle into four; midpoints are shared between faces."""
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    lo, hi = edges.min(axis=1), edges.max(axis=1)
    uniq, inv = np.unique(lo * len(v) + hi, return_inverse=True)  # one int64 key per edge
    inv = inv.reshape(-1)
    mid = v[uniq // len(v)] + v[uniq % len(v)]
    mid /= np.linalg.norm(mid, axis=1, keepdims=True)
    nf = len(f)
    m01 = inv[:nf] + len(v)
    m12 = inv[nf:2 * nf] + len(v)
    m20 = inv[2 * nf:] + len(v)
    a, b, c = f[:, 0], f[:, 1], f[:, 2]
    faces = np.concatenate([np.stack([a, m01, m20], 1), np.stack([b, m12, m01], 1),
                            np.stack([c, m20, m12], 1), np.stack([m01, m12, m20], 1)])
    return np.concatenate([v, mid]), faces


@lru_cache(maxsize=None)
def icosphere(level):
    """Unit vertices (V, 3) float64 and faces (F, 3) int64 of the grid at ``level``.

    Both arrays are read-only and cached. Faces are wound so that their normal
    points outward (away from the centre).
    """
    if not 0 <= int(level) <= MAX_LEVEL:
        raise InputError(f"level must be in 0..{MAX_LEVEL}, got {level}")
    if int(level) == 0:
        v, f = _icosahedron()
    else:
        v, f = _subdivide(*icosphere(int(level) - 1))
    # Make winding outward-consistent (the base icosahedron already is; this
    # guards the invariant rather than trusting the table).
    tri = v[f]
    outward = np.einsum("ij,ij->i", np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]),
                        tri.sum(axis=1)) > 0
    f = np.where(outward[:, None], f, f[:, [0, 2, 1]])
    v.setflags(write=False)
    f.setflags(write=False)
    return v, f


def mean_edge_angle(level):
    """Mean angle (radians) between neighbouring vertices at ``level``, from the
    area per vertex of a triangular lattice: 4π / V = (√3/2)·e²."""
    return float(np.sqrt(8 * np.pi / (np.sqrt(3) * n_vertices(level))))


def level_for_width(width):
    """The level whose vertex spacing best matches (in log scale) the equatorial
    pixel pitch 2π/W of an equirectangular image of width W."""
    pitch = 2 * np.pi / width
    levels = np.arange(MAX_LEVEL + 1)
    gaps = [abs(np.log2(mean_edge_angle(L) / pitch)) for L in levels]
    return int(levels[int(np.argmin(gaps))])


def sample_at_vertices(image, vertices, *, mode="bilinear", valid=None):
    """Sample an equirectangular map at unit vertex directions (V, 3).

    mode : ``"bilinear"`` with horizontal wrap (for colour, depth) or
        ``"nearest"`` (for labels); ``valid`` masks unknown pixels (see
        :func:`popup_cli.sphere.sample_equirect`).
    """
    from popup_cli.sphere import apply_sampling, sampling_plan

    h, w = image.shape[:2]
    key = (id(vertices), vertices.shape, h, w)
    hit = _PLANS.get(key)
    if hit is None or hit[0] is not vertices:
        lon, lat = ray2lonlat(vertices)
        hit = (vertices, sampling_plan(lon, lat, h, w))
        if not vertices.flags.writeable:  # the cached grids: their plans are worth keeping
            if len(_PLANS) >= 8:
                _PLANS.pop(next(iter(_PLANS)))
            _PLANS[key] = hit
    return apply_sampling(image, hit[1], mode=mode, valid=valid)


_PLANS = {}  # (id, shape, H, W) of a read-only vertex array -> (the array, its plan)
