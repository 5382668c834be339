"""Gravity and the Manhattan frame from vanishing points (DESIGN.md §7).

:func:`align_panorama` finds the rotation ``R`` that levels a panorama (+y up,
against gravity) and turns its dominant wall direction onto x or z with the
smallest yaw change, and resamples the image with it. The steps:

1. Line segments: OpenCV's LSD on the six 90° cube faces of the panorama (lines
   are straight there), each segment turned into the unit normal of its great
   circle in the camera frame, weighted by its angular length.
2. The vertical vanishing direction: votes of every great circle over candidate
   directions within 50° of +y (a camera is held roughly upright), then the
   directions orthogonal to it for the horizontal ones, scored in pairs 90°
   apart (Manhattan) and alone (Atlanta world: walls at other angles).
3. Refinement: Gauss-Newton on the rotation, least squares on the great circles
   that vote for each direction (``n · v = 0``), with shrinking inlier bands.

When the evidence is too thin (few lines, no consistent vertical) the input is
left as it is and :class:`AlignInfo` says why: never a confident wrong rotation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from popup_cli.errors import InputError
from popup_cli.sphere import check_equirect_shape, equirect_rays, pad_wrap

__all__ = ["AlignInfo", "find_alignment", "align_panorama", "align_bundle", "rotate_equirect",
           "line_normals", "ALIGN_WIDTH"]

ALIGN_WIDTH = 1024  # the panorama is searched at this width (any input size)
MIN_HEIGHT = 128  # smaller panoramas are not aligned (too few lines to trust)
LSD_OFFSET = 0.625  # pixels to add to LSD's coordinates (see line_normals)
MIN_LINES = 20  # fewer segments than this: no alignment
MIN_VERTICAL_SUPPORT = 8
# Evidence against chance (see _chance_ratio): measured on real rooms 5.5-11 for the
# vertical, on popup synth rooms 3.6-13.5 (with a horizontal direction at 4.7-17);
# on white and blurred noise at 256x512 and up at most 4.4, horizontals at most 2.5.
MIN_VERTICAL_RATIO = 7.0  # the vertical alone
MIN_PAIRED_RATIO = 3.5  # the vertical and the strongest horizontal direction both. (4.0 while
# CLAHE made a false edge at the seam: a featureless synthetic room came through 6° off at
# 3.65. Without it every one of 24 tilted synth rooms aligns within 0.51° even at 3.0, and
# images of drawn noise, lines, ellipses and textures are refused or left within 0.4°.)
MIN_HORIZONTAL_SUPPORT = 6
VERTICAL_CAP_DEG = 50.0  # the vertical is looked for this close to +y
MANHATTAN_PARTNER = 0.2  # the 90° partner needs this share of the strongest's support


@dataclass
class AlignInfo:
    """What :func:`find_alignment` found.

    rotation : (3, 3) float64, aligned = rotation · input (identity if not aligned).
    vanishing_points : list of unit (x, y, z) in the input frame, the vertical first.
    manhattan : whether two orthogonal horizontal directions were found.
    lines : number of line segments used.
    aligned : False when the input was left as it is (``reason`` says why).
    wall_directions : horizontal directions of the aligned frame that the image's
        lines vanish at (degrees in [0, 180) in the floor plan, from +x towards +z;
        0 and 90 are the Manhattan axes): the directions walls may take
        (``popup layout``).
    segments : the line segments found (their end rays, (N, 2, 3), input frame), or
        None for an image too small to search.
    """

    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    vanishing_points: list = field(default_factory=list)
    manhattan: bool = False
    lines: int = 0
    aligned: bool = False
    reason: str = ""
    residual_deg: float = 0.0
    wall_directions: list = field(default_factory=list)
    segments: np.ndarray | None = None  # the segments' end rays (N, 2, 3), input frame

    def meta(self):
        """The ``meta["align"]`` object of DESIGN.md §7."""
        return {"rotation": [[round(float(v), 8) for v in row] for row in self.rotation],
                "vanishing_points": [[round(float(v), 8) for v in p]
                                     for p in self.vanishing_points],
                "manhattan": bool(self.manhattan), "lines": int(self.lines),
                "aligned": bool(self.aligned), "reason": self.reason,
                "residual_deg": round(float(self.residual_deg), 4),
                "wall_directions_deg": [round(float(a), 2) for a in self.wall_directions]}


# -- line segments on cube faces -------------------------------------------------------

def _face_rotations():
    """Camera-frame axes (right, up, forward) of the six cube faces, as rows."""
    faces = []
    for fwd, up in (((0, 0, -1), (0, 1, 0)), ((1, 0, 0), (0, 1, 0)), ((0, 0, 1), (0, 1, 0)),
                    ((-1, 0, 0), (0, 1, 0)), ((0, 1, 0), (0, 0, 1)), ((0, -1, 0), (0, 0, -1))):
        f, u = np.array(fwd, float), np.array(up, float)
        r = np.cross(f, u)
        faces.append(np.stack([r, u, f]))
    return faces


def _gray(image):
    import cv2

    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img[..., :3].astype(np.uint8), cv2.COLOR_RGB2GRAY)
    return img.astype(np.uint8)


def line_normals(image, *, width=ALIGN_WIDTH, min_length_deg=1.5):
    """Great-circle normals of the image's line segments.

    image : (H, W[, 3]) uint8 equirectangular panorama, any size.
    Returns (normals (N, 3) unit, camera frame; weights (N,) angular lengths in
    radians; ends (N, 2, 3) the segments' end rays).
    """
    import cv2

    h, w = check_equirect_shape(np.shape(image), "image")
    gray = _gray(image)
    if w > width:
        gray = cv2.resize(gray, (width, width // 2), interpolation=cv2.INTER_AREA)
    h, w = gray.shape
    # local contrast: dim rooms and flat paint still give their edges. CLAHE on the
    # panorama padded by one tile of its own columns each side: its tiles then repeat
    # with the period of the panorama, so no edge is made at the ±180° seam (equalised
    # alone, the first and last tile columns differ and LSD found long false segments
    # along the seam: a vertical 1.6° off in a featureless synthetic room)
    tile = w // 8
    gray = cv2.createCLAHE(clipLimit=3.0, tileGridSize=(4, 10)).apply(
        pad_wrap(gray, 0, tile))[:, tile:tile + w]
    face = max(64, w // 4)
    f = face / 2.0  # focal length of a 90° face
    u = (np.arange(face) + 0.5 - face / 2) / f
    uu, vv = np.meshgrid(u, -u)
    local = np.stack([uu, vv, np.ones_like(uu)], -1)
    local /= np.linalg.norm(local, axis=-1, keepdims=True)
    padded = pad_wrap(gray, 0, 2)
    lsd = cv2.createLineSegmentDetector(cv2.LSD_REFINE_STD)
    normals, weights, ends = [], [], []
    for axes in _face_rotations():
        rays = local @ axes  # camera frame
        lon = np.arctan2(rays[..., 0], -rays[..., 2])
        lat = np.arcsin(np.clip(rays[..., 1], -1, 1))
        mx = ((lon + np.pi) / (2 * np.pi) * w - 0.5 + 2).astype(np.float32)
        my = ((np.pi / 2 - lat) / np.pi * h - 0.5).astype(np.float32)
        view = cv2.remap(padded, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        segs = lsd.detect(view)[0]
        if segs is None:
            continue
        segs = segs.reshape(-1, 4).astype(np.float64)
        # (N, 2, 2) x, y in face pixels, pixel i spanning [i, i + 1) as the rays above:
        # LSD's coordinates are 0.625 px less (pixel centres at integers, less its
        # default 0.8 scale's 0.125; measured on step edges: 0.58-0.67)
        p = np.stack([segs[:, :2], segs[:, 2:]], 1) + LSD_OFFSET
        xyz = np.concatenate([(p[..., :1] - face / 2) / f, -(p[..., 1:] - face / 2) / f,
                              np.ones(p.shape[:2] + (1,))], -1)
        xyz = xyz @ axes
        xyz /= np.linalg.norm(xyz, axis=-1, keepdims=True)
        n, length = segment_normals(xyz)
        keep = length >= np.radians(min_length_deg)
        normals.append(n[keep])
        weights.append(length[keep])
        ends.append(xyz[keep])
    if not normals:
        return np.zeros((0, 3)), np.zeros(0), np.zeros((0, 2, 3))
    return np.concatenate(normals), np.concatenate(weights), np.concatenate(ends)


def segment_normals(ends):
    """The great-circle normals ((N, 3) unit) and angular lengths ((N,) radians) of
    line segments given by their end rays ``ends`` ((N, 2, 3) unit)."""
    n = np.cross(ends[:, 0], ends[:, 1])
    norm = np.linalg.norm(n, axis=1)
    return n / np.maximum(norm, 1e-300)[:, None], np.arcsin(np.clip(norm, 0, 1))


SEGMENTS_MAX = 50000  # a bundle's meta["segments"] holds at most this many


def segments_meta(ends):
    """The ``meta["segments"]`` object of line segments' end rays ``ends`` ((N, 2, 3),
    the bundle's frame): ``{"ends": [[x0, y0, z0, x1, y1, z1], ...]}``, 6 decimals."""
    ends = np.asarray(ends, np.float64).reshape(-1, 6)
    return {"ends": [[round(float(v), 6) for v in row] for row in ends]}


def photo_segments(photo, width, ends=None):
    """The ``meta["segments"]`` object of a photo for a bundle ``width`` columns wide,
    or None: its line segments (``ends`` when already found, e.g. by the alignment and
    turned into the bundle's frame; else :func:`line_normals`) where they are found at
    no fewer columns than the bundle's RGB gives (both up to ALIGN_WIDTH): more, or as
    many without the alignment's resampling (and the layout need not run LSD). From a
    photo narrower than the bundle, LSD on the bundle's RGB, upsampled, does better
    (v5's 128×256 held-out photos: layout 2D IoU median 0.829 against 0.826)."""
    h, w = np.shape(photo)[:2]
    if w != 2 * h or h < MIN_HEIGHT or min(w, ALIGN_WIDTH) < min(width, ALIGN_WIDTH):
        return None
    return segments_meta(line_normals(photo)[2] if ends is None else ends)


def bundle_segments(meta):
    """The line segments of ``meta["segments"]`` as (N, 2, 3) unit end rays, or None
    when the bundle has none. Raises InputError when they are not N rows of six finite
    numbers (N up to SEGMENTS_MAX)."""
    from popup_cli.bundle import is_number

    seg = meta.get("segments")
    if seg is None:
        return None
    ends = seg.get("ends") if isinstance(seg, dict) else None
    if not isinstance(ends, list) or len(ends) > SEGMENTS_MAX or \
            not all(isinstance(r, list) and len(r) == 6 and all(is_number(v) for v in r)
                    for r in ends):
        raise InputError(f'the bundle\'s meta "segments" is not {{"ends": [[x0, y0, z0, '
                         f'x1, y1, z1], ...]}} with at most {SEGMENTS_MAX} rows')
    a = np.array(ends, np.float64).reshape(-1, 2, 3)
    norm = np.linalg.norm(a, axis=-1, keepdims=True)
    if not np.isfinite(a).all() or (np.abs(norm - 1) > 1e-3).any():
        raise InputError('the bundle\'s meta "segments" holds ends that are not unit rays')
    return a / norm


# -- vanishing directions --------------------------------------------------------------

@lru_cache(maxsize=8)
def _fibonacci_cap(n, cap_deg):
    """n near-uniform unit directions within cap_deg of +y (a Fibonacci lattice
    on the whole sphere, cut to the cap: only its first n points are made)."""
    total = n / ((1 - np.cos(np.radians(cap_deg))) / 2)
    k = np.arange(n) + 0.5
    y = 1 - 2 * k / total
    r = np.sqrt(np.maximum(0, 1 - y ** 2))
    phi = k * np.pi * (3 - np.sqrt(5))
    out = np.stack([r * np.cos(phi), y, r * np.sin(phi)], 1)
    out.setflags(write=False)
    return out


def _votes(normals, weights, dirs, sigma):
    """Σ w·K(n·v) for each candidate direction v (rows of dirs)."""
    # a compact kernel (1 − t²)² on |t| < 1 with t = n·v / 2σ: as sharp as a
    # Gaussian of width σ, without exp, and as a matrix product
    # in float32 (half the memory traffic of the (dirs × lines) matrix), contiguous
    # operands (a transposed one takes numpy's slow matmul path)
    nt = np.ascontiguousarray(normals.T, np.float32)
    t = np.asarray(dirs, np.float32) @ nt
    t *= np.float32(0.5 / sigma)
    np.multiply(t, t, out=t)
    np.subtract(np.float32(1.0), t, out=t)
    np.maximum(t, np.float32(0.0), out=t)
    np.multiply(t, t, out=t)
    return (t @ np.asarray(weights, np.float32)).astype(np.float64)


def _peaks(dirs, votes, *, count, sep_deg):
    """The strongest ``count`` directions at least ``sep_deg`` apart."""
    order = np.argsort(-votes)
    picked = []
    cos_sep = np.cos(np.radians(sep_deg))
    for i in order[:2000]:
        if all(abs(dirs[i] @ p) < cos_sep for p in picked):
            picked.append(dirs[i])
            if len(picked) == count:
                break
    return picked


def _fine_peak(normals, weights, v, sigma):
    """The best of ~2000 directions within 2.5° of v."""
    local = _fibonacci_cap(600, 2.5)
    e1 = np.cross(v, [1.0, 0, 0]) if abs(v[0]) < 0.9 else np.cross(v, [0, 0, 1.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(e1, v)
    fine = local @ np.stack([e1, v, e2])
    return fine[int(np.argmax(_votes(normals, weights, fine, sigma)))]


def _refine_direction(normals, weights, v, bands_deg=(3.0, 1.5, 0.75)):
    """Least squares on the circles through v: the unit v minimising Σ w (n·v)²."""
    for band in bands_deg:
        inl = np.abs(normals @ v) < np.sin(np.radians(band))
        if inl.sum() < 3:
            break
        m = (normals[inl] * weights[inl, None]).T @ normals[inl]
        vals, vecs = np.linalg.eigh(m)
        nv = vecs[:, 0]
        v = nv if nv @ v >= 0 else -nv
    return v


def _horizontal_scores(normals, weights, up, sigma, step_deg=0.1):
    """Votes for the horizontal directions h(θ) ⊥ up, θ in [0°, 180°)."""
    e1 = np.cross(up, [0.0, 0.0, 1.0])
    if np.linalg.norm(e1) < 0.1:
        e1 = np.cross(up, [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    theta = np.radians(np.arange(0, 180, step_deg))
    dirs = np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2
    return theta, dirs, _votes(normals, weights, dirs, sigma), (e1, e2)


def _support(normals, v, band_deg=1.5):
    return np.abs(normals @ v) < np.sin(np.radians(band_deg))


def _chance_ratio(normals, weights, v, band_deg=1.5):
    """The share of line length on great circles through v, over the share a
    random direction gets (sin band): real vanishing points 5-11, noise ≤ 3.5."""
    s = _support(normals, v, band_deg)
    return float(weights[s].sum() / (weights.sum() * np.sin(np.radians(band_deg))))


def _skew(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def _rodrigues(w):
    th = np.linalg.norm(w)
    if th < 1e-15:
        return np.eye(3) + _skew(w)
    k = _skew(w / th)
    return np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * k @ k


def _refine_rotation(normals, weights, rot, axes, bands_deg=(2.0, 1.0, 0.6, 0.6)):
    """Gauss-Newton on R: rows ``axes`` of R are vanishing directions; each great
    circle votes for the nearest one within the band (n · R[k] = 0)."""
    res_deg = 0.0
    for band in bands_deg:
        dots = normals @ rot[axes].T  # (N, len(axes))
        k = np.argmin(np.abs(dots), axis=1)
        r = dots[np.arange(len(k)), k]
        inl = np.abs(r) < np.sin(np.radians(band))
        if inl.sum() < 6:
            break
        vk = rot[np.asarray(axes)[k[inl]]]
        jac = np.cross(vk, normals[inl])  # d(n·(v + δ×v))/dδ = v × n
        wt = weights[inl]
        a = (jac * wt[:, None]).T @ jac + 1e-9 * np.eye(3)
        b = -(jac * wt[:, None]).T @ r[inl]
        delta = np.linalg.solve(a, b)
        rot = rot @ _rodrigues(delta).T  # each row v -> Rot(δ) v
        res_deg = float(np.degrees(np.sqrt(np.average(r[inl] ** 2, weights=wt))))
    u, _, vt = np.linalg.svd(rot)
    return u @ vt, res_deg


WALL_DIRECTION_SEP_DEG = 15.0  # wall directions are distinct peaks this far apart (the
# main peaks have shoulders ~8° out: on the six real photos at 1.2-2.6× the chance share)


def wall_directions(normals, weights, rot, step_deg=0.25):
    """The horizontal vanishing directions of the lines in the aligned frame ``rot``
    (lines through the vertical left out): peaks of the votes at least
    WALL_DIRECTION_SEP_DEG apart whose lines stand MIN_PAIRED_RATIO above the chance
    share, with MIN_HORIZONTAL_SUPPORT segments; in degrees in the floor plan (x, z)
    from +x towards +z, [0, 180), strongest first. Real rooms: the two axes
    (chance ratios 6.6-13 on the six real photos, the next peak at most 2.6)."""
    sigma = np.sin(np.radians(1.0))
    rest = ~_support(normals, rot[1])
    theta = np.radians(np.arange(0.0, 180.0, step_deg))
    aligned = np.stack([np.cos(theta), np.zeros_like(theta), np.sin(theta)], 1)
    dirs = aligned @ rot  # the same directions in the input frame (Rᵀ·d)
    votes = _votes(normals[rest], weights[rest], dirs, sigma)
    out = []
    for v in _peaks(dirs, votes, count=6, sep_deg=WALL_DIRECTION_SEP_DEG):
        if _chance_ratio(normals[rest], weights[rest], v) >= MIN_PAIRED_RATIO and \
                _support(normals[rest], v).sum() >= MIN_HORIZONTAL_SUPPORT:
            a = rot @ v
            deg = float(np.degrees(np.arctan2(a[2], a[0]))) % 180.0
            for axis in (0.0, 90.0, 180.0):  # the frame's own axes within the grid's reach
                if abs(deg - axis) <= 1.0:
                    deg = axis % 180.0
            out.append(deg)
    return out


def _frame(up, h1):
    """The rotation whose rows are (x, y, z) = a horizontal axis from {±h1, ±h2},
    up, and x × up, chosen for the smallest yaw change (|yaw| ≤ 45°)."""
    h1 = h1 - (h1 @ up) * up
    h1 /= np.linalg.norm(h1)
    h2 = np.cross(h1, up)
    best = None
    for x in (h1, -h1, h2, -h2):
        z = np.cross(x, up)
        rot = np.stack([x, up, z])
        score = np.trace(rot) - rot[1, 1]  # x·ex + z·ez: largest for the smallest yaw
        if best is None or score > best[0]:
            best = (score, rot)
    return best[1]


def find_alignment(image, *, width=ALIGN_WIDTH):
    """The levelling rotation of an equirectangular panorama (no resampling).

    image : (H, W[, 3]) uint8, any size with W = 2H.
    Returns :class:`AlignInfo`; ``info.aligned`` is False (and the rotation the
    identity) when the lines do not give a consistent vertical.
    """
    if np.shape(image)[0] < MIN_HEIGHT:
        return AlignInfo(reason=f"image too small to align ({np.shape(image)[0]} rows, need "
                                f"{MIN_HEIGHT})")
    normals, weights, ends = line_normals(image, width=width)
    info = _alignment_from_lines(normals, weights)
    info.segments = ends
    return info


def _alignment_from_lines(normals, weights):
    """:func:`find_alignment` from the image's line segments' great-circle normals
    and angular lengths (:func:`line_normals`)."""
    n = len(normals)
    if n < MIN_LINES:
        return AlignInfo(lines=n, reason=f"too few line segments ({n}, need {MIN_LINES})")
    sigma = np.sin(np.radians(1.0))
    cand = _fibonacci_cap(6000, VERTICAL_CAP_DEG)
    votes = _votes(normals, weights, cand, sigma)
    # a spurious crossing of a few lines can out-vote the true vertical: of the
    # strongest few peaks, keep the one whose orthogonal circle holds the best
    # pair of horizontal directions 90° apart (or the best single one)
    best = None
    candidates = [_refine_direction(normals, weights, _fine_peak(normals, weights, v, sigma))
                  for v in _peaks(cand, votes, count=5, sep_deg=5.0)]
    # and the cross products of orthogonal pairs of strong directions anywhere (two
    # horizontal vanishing points, e.g. of floor tiles, fix the vertical even when
    # few vertical edges are seen)
    sphere = _fibonacci_cap(12000, 180.0)
    strong = [_refine_direction(normals, weights, _fine_peak(normals, weights, v, sigma))
              for v in _peaks(sphere, _votes(normals, weights, sphere, sigma), count=8,
                              sep_deg=5.0)]
    for i in range(len(strong)):
        for j in range(i + 1, len(strong)):
            if abs(strong[i] @ strong[j]) < np.sin(np.radians(3.0)):
                c = np.cross(strong[i], strong[j])
                c /= np.linalg.norm(c)
                c = c if c[1] >= 0 else -c
                if c[1] >= np.cos(np.radians(VERTICAL_CAP_DEG)):
                    candidates.append(_refine_direction(normals, weights, c))
    for v in candidates:
        rest = ~_support(normals, v)
        _, _, hv, _ = _horizontal_scores(normals[rest], weights[rest], v, sigma, step_deg=0.5)
        k = len(hv) // 2
        total = _votes(normals, weights, v[None], sigma)[0] + max((hv[:k] + hv[k:]).max(),
                                                                  hv.max())
        if best is None or total > best[0]:
            best = (total, v)
    up = best[1]
    if up[1] < 0:
        up = -up
    vsup = _support(normals, up)
    # a great circle of random direction passes within 1.5° of a given point with
    # probability sin 1.5°: the vertical's share of the line length must stand
    # well above that chance level (real rooms: 5.5-11×; noise and texture: ≤ 3.5×)
    ratio = _chance_ratio(normals, weights, up)
    if ratio < MIN_PAIRED_RATIO:
        return AlignInfo(lines=n, reason=f"no consistent vertical (its lines are {ratio:.1f}× "
                                         f"the chance share, need {MIN_PAIRED_RATIO})")
    if vsup.sum() < MIN_VERTICAL_SUPPORT:
        return AlignInfo(lines=n, reason=f"no consistent vertical ({int(vsup.sum())} "
                                         f"segments vote for the best, need "
                                         f"{MIN_VERTICAL_SUPPORT})")
    rest = ~vsup
    theta, dirs, hv, _ = _horizontal_scores(normals[rest], weights[rest], up, sigma)
    k = len(theta) // 2  # 90° in steps
    pair = hv[:k] + hv[k:]
    i1 = int(np.argmax(hv))
    h1 = dirs[i1]
    hsup = _support(normals[rest], h1).sum()
    manhattan = False
    axes = [1]
    if hsup >= MIN_HORIZONTAL_SUPPORT:
        ip = int(np.argmax(pair))
        a, b = hv[ip], hv[ip + k]
        partner = min(a, b) >= MANHATTAN_PARTNER * max(a, b)
        strong_pair = pair[ip] >= 0.8 * (hv[i1] + hv[(i1 + k) % len(hv)]) and partner
        if strong_pair and _support(normals[rest], dirs[ip + k]).sum() >= MIN_HORIZONTAL_SUPPORT:
            manhattan = True
            h1 = dirs[ip] if a >= b else dirs[ip + k]
        rot = _frame(up, h1)
        # which rows of rot carry evidence: y always; x and z when Manhattan, else
        # the one along h1
        if manhattan:
            axes = [0, 1, 2]
        else:
            axes = [1, 0 if abs(rot[0] @ h1) > abs(rot[2] @ h1) else 2]
    else:
        rot = _frame(up, np.array([1.0, 0, 0]) - up[0] * up)
    rot, res = _refine_rotation(normals, weights, rot, axes)
    if len(axes) > 1:  # re-choose the yaw (refinement may move it over 45°)
        rot = _frame(rot[1], rot[[a for a in axes if a != 1][0]])
    if len(axes) == 1:  # gravity only: the smallest rotation taking up to +y
        rot = _min_rotation(rot[1])
    rv = _chance_ratio(normals, weights, rot[1])
    rh = max([_chance_ratio(normals, weights, rot[a]) for a in axes if a != 1], default=0.0)
    if rv < MIN_VERTICAL_RATIO and not (rv >= MIN_PAIRED_RATIO and rh >= MIN_PAIRED_RATIO):
        return AlignInfo(lines=n, reason=f"no consistent vertical (its lines are "
                                         f"{rv:.1f}× the chance share, need "
                                         f"{MIN_VERTICAL_RATIO}, or {MIN_PAIRED_RATIO} with a "
                                         f"horizontal direction as strong)")
    vps = [rot[1]] + [rot[a] for a in axes[1:]]
    if manhattan:
        vps = [rot[1], rot[0], rot[2]]
    reason = "" if len(axes) > 1 else "no horizontal direction: gravity only, yaw unchanged"
    return AlignInfo(rotation=rot, vanishing_points=[list(v) for v in vps],
                     manhattan=manhattan, lines=n, aligned=True, reason=reason,
                     residual_deg=res, wall_directions=wall_directions(normals, weights, rot))


def _min_rotation(up):
    """The smallest rotation taking the unit vector ``up`` to +y."""
    y = np.array([0.0, 1.0, 0.0])
    axis = np.cross(up, y)
    s, c = np.linalg.norm(axis), float(up @ y)
    if s < 1e-12:
        return np.eye(3)
    return _rodrigues(axis / s * np.arctan2(s, c))


# -- resampling ------------------------------------------------------------------------

def rotate_equirect(image, rotation, *, mode="linear"):
    """Resample an equirectangular map so that pixel ray b shows the input along
    ``rotationᵀ · b`` (DESIGN.md §7). Columns wrap; ``mode`` linear or nearest.

    Examples
    --------
    >>> import numpy as np
    >>> img = np.random.default_rng(0).integers(0, 255, (32, 64, 3)).astype(np.uint8)
    >>> bool((rotate_equirect(img, np.eye(3)) == img).all())
    True
    """
    import cv2

    img = np.asarray(image)
    h, w = check_equirect_shape(img.shape, "map")
    rot = np.asarray(rotation, np.float64)
    rays = equirect_rays(h, w, np.float64).reshape(-1, 3) @ rot  # rows: Rᵀ b
    lon = np.arctan2(rays[:, 0], -rays[:, 2])
    lat = np.arcsin(np.clip(rays[:, 1], -1, 1))
    pad = 2
    mx = ((lon + np.pi) / (2 * np.pi) * w - 0.5 + pad).astype(np.float32).reshape(h, w)
    my = ((np.pi / 2 - lat) / np.pi * h - 0.5).astype(np.float32).reshape(h, w)
    padded = pad_wrap(img, 0, pad)
    interp = cv2.INTER_NEAREST if mode == "nearest" else cv2.INTER_LINEAR
    if padded.dtype in (np.int32, np.int64, np.bool_):
        return _remap_nearest(padded, mx, my).astype(img.dtype)
    chans = padded.shape[2] if padded.ndim == 3 else 1
    if chans > 4:
        return np.stack([cv2.remap(padded[..., c], mx, my, interp,
                                   borderMode=cv2.BORDER_REPLICATE) for c in range(chans)], -1)
    return cv2.remap(padded, mx, my, interp, borderMode=cv2.BORDER_REPLICATE)


def _remap_nearest(img, mx, my):
    i = np.clip(np.rint(my).astype(np.int64), 0, img.shape[0] - 1)
    j = np.clip(np.rint(mx).astype(np.int64), 0, img.shape[1] - 1)
    return img[i, j]


def align_panorama(image, *, width=ALIGN_WIDTH):
    """Level a panorama: ``(aligned image, R (3, 3), AlignInfo)``.

    The image is resampled at its full resolution; when no alignment is found it
    is returned unchanged with ``R`` the identity.

    >>> import numpy as np
    >>> aligned, R, info = align_panorama(np.zeros((64, 128, 3), np.uint8))
    >>> info.aligned, R.tolist() == np.eye(3).tolist()
    (False, True)
    """
    info = find_alignment(image, width=width)
    if not info.aligned:
        return np.asarray(image), info.rotation, info
    return rotate_equirect(image, info.rotation), info.rotation, info


def turn_columns(boundary, yaw_deg, w):
    """The network's per-column room boundaries (``meta["layout_boundary"]``: its
    ``floor_lat`` and ``ceiling_lat`` lists) after a turn of ``yaw_deg`` about the
    vertical (the rotation ``[[c, 0, s], [0, 1, 0], [-s, 0, c]]``, θ = yaw: longitude
    λ becomes λ − θ), at ``w`` columns (linear, wrapping). Other keys are kept."""
    from popup_cli.predict import resample_columns

    keys = [k for k in ("floor_lat", "ceiling_lat") if boundary.get(k) is not None]
    if not keys:
        return dict(boundary)
    cols = resample_columns(np.stack([np.asarray(boundary[k], float) for k in keys]), w)
    shift = (np.arange(w) + yaw_deg / 360.0 * w) % w  # the old column of each new one
    return {**boundary, **{k: np.interp(shift, np.arange(w), r, period=w).tolist()
                           for k, r in zip(keys, cols)}}


def rotate_bundle(bundle, rotation):
    """Resample every map of a bundle by ``rotation`` (in place): labels by nearest,
    the rest linearly with wrap (depth only from known pixels), normals and planes
    rotated, plane depth recomputed on the rotated planes. The network's per-column
    room boundaries (``meta["layout_boundary"]``) follow a turn about the vertical
    (their columns shift, :func:`turn_columns`) and are dropped for any other
    rotation; a room layout (``layout_depth``, ``meta["layout"]``) is dropped: run
    popup layout again."""
    from popup_cli.sphere import sample_equirect

    rot = np.asarray(rotation, np.float64)
    h, w = bundle.shape
    rays = equirect_rays(h, w, np.float64) @ rot
    lon = np.arctan2(rays[..., 0], -rays[..., 2])
    lat = np.arcsin(np.clip(rays[..., 1], -1, 1))
    a = bundle.arrays
    if bundle.meta.get("segments") is not None:  # the image's line segments turn with it
        bundle.meta["segments"] = segments_meta(bundle_segments(bundle.meta) @ rot.T)
    from popup_cli.predict import layout_boundary
    boundary = layout_boundary(bundle.meta)
    bundle.meta.pop("layout_boundary", None)
    bundle.meta.pop("layout", None)
    a.pop("layout_depth", None)
    if boundary and np.allclose(rot[1], [0.0, 1.0, 0.0], atol=1e-9) and \
            np.allclose(rot[:, 1], [0.0, 1.0, 0.0], atol=1e-9):
        bundle.meta["layout_boundary"] = turn_columns(
            boundary, math.degrees(math.atan2(rot[0, 2], rot[0, 0])), w)
    if "rgb" in a:
        a["rgb"] = np.clip(rotate_equirect(a["rgb"], rot) + 0.0, 0, 255).astype(np.uint8)
    for key in ("depth", "plane_depth"):
        if key in a:
            valid = a[key] > 0
            a[key] = sample_equirect(a[key], lon, lat, valid=valid).astype(np.float32)
    if "boundary" in a:
        a["boundary"] = np.maximum(rotate_equirect(a["boundary"], rot), 0).astype(np.float32)
    if "normals" in a:
        nrm = rotate_equirect(a["normals"], rot).astype(np.float64) @ np.ascontiguousarray(rot.T)
        norm = np.linalg.norm(nrm, axis=-1, keepdims=True)
        nrm = np.where(norm > 0.5, nrm / np.maximum(norm, 1e-12), 0.0)
        a["normals"] = nrm.astype(np.float32)
    if "labels" in a:
        a["labels"] = sample_equirect(a["labels"], lon, lat, mode="nearest").astype(np.int32)
    if "planes" in a and len(a["planes"]):
        p = a["planes"].astype(np.float64).copy()
        p[:, :3] = p[:, :3] @ rot.T
        p[:, :3] /= np.linalg.norm(p[:, :3], axis=1, keepdims=True)
        a["planes"] = p.astype(np.float32)
        if "labels" in a and "depth" in a:
            from popup_cli.fit import project_to_planes
            a["plane_depth"] = project_to_planes(a["depth"], a["labels"], a["planes"])[0]


def align_bundle(bundle, *, rotation=None, width=ALIGN_WIDTH):
    """``popup align`` on a bundle, in place: the rotation from its RGB (or the one
    given), every map resampled, ``meta["align"]`` recorded. Returns AlignInfo."""
    if rotation is None:
        (rgb,) = bundle.require("rgb", stage="align")
        info = find_alignment(rgb, width=width)
    else:
        info = AlignInfo(rotation=np.asarray(rotation, float), aligned=True)
    if info.aligned:
        previous = bundle.meta.get("align")
        rotate_bundle(bundle, info.rotation)
        if previous:  # aligning twice: the rotations compose
            total = info.rotation @ np.asarray(previous["rotation"])
            info.rotation = total
        bundle.meta["align"] = info.meta()
    bundle.add_stage("align", {"width": width})
    return info


def check_rotation(rot):
    """A 3×3 rotation (orthonormal, det +1), or InputError."""
    rot = np.asarray(rot, np.float64)
    if rot.shape != (3, 3) or not np.allclose(rot @ rot.T, np.eye(3), atol=1e-4) \
            or np.linalg.det(rot) < 0:
        raise InputError("rotation must be a 3×3 orthonormal matrix with det +1")
    return rot
