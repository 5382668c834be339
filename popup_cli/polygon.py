"""Floor-plan polygons: (N, 2) arrays of (x, z) corners in metres, in popup's frame
seen from above (DESIGN.md §1, §8). The one place for point-in-polygon, areas,
orientation and distances, used by the layout, the synthetic scenes and the
analytic rooms.
"""

from __future__ import annotations

import numpy as np

__all__ = ["signed_area", "polygon_area", "ccw", "point_in_polygon", "edge_distance",
           "triangulate", "is_simple", "ray_distance"]


def signed_area(poly):
    """Shoelace area, > 0 for corners counter-clockwise in (x, z)."""
    p = np.asarray(poly, np.float64)
    x, z = p[:, 0], p[:, 1]
    return 0.5 * float(np.dot(x, np.roll(z, -1)) - np.dot(z, np.roll(x, -1)))


def polygon_area(poly):
    """Area in square metres (either orientation)."""
    return abs(signed_area(poly))


def ccw(poly):
    """The polygon with its corners counter-clockwise in (x, z)."""
    p = np.asarray(poly, np.float64)
    return p if signed_area(p) > 0 else p[::-1]


def point_in_polygon(poly, x, z):
    """Whether (x, z) lies inside the polygon (even-odd rule; any simple polygon,
    either orientation). ``x``, ``z`` scalars or arrays of one shape.

    >>> point_in_polygon([(0, 0), (2, 0), (2, 1), (0, 1)], [1.0, 3.0], [0.5, 0.5]).tolist()
    [True, False]
    """
    p = np.asarray(poly, np.float64)
    x, z = np.asarray(x, np.float64), np.asarray(z, np.float64)
    x0, z0 = p[:, 0], p[:, 1]
    x1, z1 = np.roll(x0, -1), np.roll(z0, -1)
    xs, zs = x[..., None], z[..., None]
    crosses = (z0 > zs) != (z1 > zs)
    with np.errstate(divide="ignore", invalid="ignore"):
        xc = x0 + (zs - z0) * (x1 - x0) / (z1 - z0)
    inside = np.count_nonzero(crosses & (xs < xc), axis=-1) % 2 == 1
    return bool(inside) if inside.ndim == 0 else inside


def edge_distance(poly, x, z):
    """Distance from (x, z) to the polygon's nearest edge, metres: a float for a
    point, an array for arrays ``x``, ``z`` of one shape. Zero-length edges count as
    their corner.

    >>> edge_distance([(0, 0), (2, 0), (2, 1), (0, 1)], 1.0, 0.25)
    0.25
    """
    a = np.asarray(poly, np.float64)
    b = np.roll(a, -1, axis=0)
    x, z = np.asarray(x, np.float64), np.asarray(z, np.float64)
    best = np.full(np.broadcast(x, z).shape, np.inf)
    for p, e in zip(a, b - a):  # a loop over edges, vectorised over the points
        ll = float(e @ e)
        u = np.clip(((x - p[0]) * e[0] + (z - p[1]) * e[1]) / ll, 0, 1) if ll > 0 else 0.0
        best = np.minimum(best, np.hypot(x - (p[0] + u * e[0]), z - (p[1] + u * e[1])))
    return float(best) if best.ndim == 0 else best


def ray_distance(poly, u, *, margin=-1e-9):
    """Distance from the origin along each unit direction ``u`` (M, 2) to the first
    edge of the polygon it crosses (inf where none): an edge counts where the ray
    meets it between ``margin`` and ``1 − margin`` of its length (a small negative
    margin includes the corners, a positive one ignores rays grazing them).

    >>> ray_distance([(-1, -1), (1, -1), (1, 1), (-1, 1)], [[1.0, 0.0], [0.0, -1.0]]).tolist()
    [1.0, 1.0]
    """
    u = np.asarray(u, np.float64)
    a = np.asarray(poly, np.float64)
    e = np.roll(a, -1, axis=0) - a
    best = np.full(len(u), np.inf)
    for k in range(len(a)):  # a loop over edges, vectorised over the rays
        cross = u[:, 0] * e[k, 1] - u[:, 1] * e[k, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (a[k, 0] * e[k, 1] - a[k, 1] * e[k, 0]) / cross
            s = (a[k, 0] * u[:, 1] - a[k, 1] * u[:, 0]) / cross
        ok = (t > 0) & (s >= margin) & (s <= 1 - margin) & np.isfinite(t)
        best = np.where(ok, np.minimum(best, t), best)
    return best


def triangulate(poly):
    """Triangles (N − 2, 3) of corner indices covering a simple polygon (ear
    clipping; any orientation, convex or not), each counter-clockwise in (x, z)
    when the polygon is. Unlike a fan from an inner point, it adds no vertex (a
    fan from the camera's foot point puts a vertex in the camera's own plane, which
    some renderers interpolate badly).

    >>> triangulate([(0, 0), (2, 0), (2, 2), (1, 1), (0, 2)]).tolist()
    [[1, 2, 3], [0, 1, 3], [0, 3, 4]]
    """
    p = np.asarray(poly, np.float64)
    n = len(p)
    if n < 3:
        return np.zeros((0, 3), np.int64)
    sign = 1.0 if signed_area(p) >= 0 else -1.0
    idx = list(range(n))
    tris = []

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    guard = 0
    while len(idx) > 3 and guard < 10 * n * n:
        guard += 1
        m = len(idx)
        for k in range(m):
            i0, i1, i2 = idx[k - 1], idx[k], idx[(k + 1) % m]
            a, b, c = p[i0], p[i1], p[i2]
            if sign * cross(a, b, c) <= 1e-12:  # reflex or degenerate corner: no ear
                continue
            others = [j for j in idx if j not in (i0, i1, i2)]
            inside = False
            for j in others:
                q = p[j]
                if sign * cross(a, b, q) >= 0 and sign * cross(b, c, q) >= 0 and \
                        sign * cross(c, a, q) >= 0:
                    inside = True
                    break
            if inside:
                continue
            tris.append([i0, i1, i2])
            del idx[k]
            break
        else:  # no ear found (self-touching input): close with a fan of what is left
            break
    for k in range(1, len(idx) - 1):
        tris.append([idx[0], idx[k], idx[k + 1]])
    return np.asarray(tris, np.int64)


def is_simple(poly, eps=1e-9):
    """Whether the polygon's edges meet only at their shared corners (no edge crosses
    or touches a non-adjacent one) and no edge has zero length.

    >>> is_simple([(0, 0), (2, 0), (2, 2), (0, 2)]), is_simple([(0, 0), (2, 2), (2, 0), (0, 2)])
    (True, False)
    """
    p = np.asarray(poly, np.float64)
    n = len(p)
    if n < 3:
        return False
    a, b = p, np.roll(p, -1, axis=0)
    if (np.linalg.norm(b - a, axis=1) <= eps).any():
        return False

    def orient(o, q, r):
        return (q[0] - o[0]) * (r[1] - o[1]) - (q[1] - o[1]) * (r[0] - o[0])

    for i in range(n):
        for j in range(i + 1, n):
            if j == i + 1 or (i == 0 and j == n - 1):
                continue  # neighbours share a corner
            d1, d2 = orient(a[i], b[i], a[j]), orient(a[i], b[i], b[j])
            d3, d4 = orient(a[j], b[j], a[i]), orient(a[j], b[j], b[i])
            if (d1 * d2 <= eps) and (d3 * d4 <= eps):
                # the segments' boxes must overlap too (collinear, apart: no contact)
                if min(a[i][0], b[i][0]) <= max(a[j][0], b[j][0]) + eps and \
                        min(a[j][0], b[j][0]) <= max(a[i][0], b[i][0]) + eps and \
                        min(a[i][1], b[i][1]) <= max(a[j][1], b[j][1]) + eps and \
                        min(a[j][1], b[j][1]) <= max(a[i][1], b[i][1]) + eps:
                    return False
    return True
