"""Planes from segments, and the popped-up depth (paper §6).

For each segment: the median normal n, then a 1-parameter RANSAC on the plane
distance d (each pixel proposes ``d = −n·X``; inliers are within a threshold
that scales with the distance), then a least-squares refinement of d over the
inliers. A segment whose plane explains too few of its pixels has leaked across
a gap in the boundary map: it is split by fitting again to what is left, with
the dominant normal of the rest. Every labelled pixel is then projected onto its
plane, ``plane_depth = −d / (n·b)``, except at grazing rays and implausible
jumps, where the measured depth is kept (and counted).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from popup_cli.constants import (FLOOR_MAX_TILT_DEG, GRAZING_COS, MAX_DEPTH_RATIO, MIN_AREA,
                                 MIN_INLIER_FRACTION, RANSAC_THRESHOLD)
from popup_cli.errors import InputError, ProcessingError
from popup_cli.sphere import check_equirect_shape, equirect_rays, solid_angle

__all__ = ["fit_planes", "fit_bundle", "project_to_planes", "camera_height_scale", "FitResult",
           "METHODS", "FIT_METHODS", "FIT_DEFAULTS", "PlaneEstimate", "Open3DPlanes",
           "PaperPlanes"]

NORMAL_AGREEMENT_DEG = 30.0  # a pixel whose normal is further off is no inlier
COS_AGREEMENT = float(np.cos(np.radians(NORMAL_AGREEMENT_DEG)))
MIN_AGREEMENT_DEG = 5.0  # the tightest normal tolerance (noise-free normals)
MAX_PLANES_PER_SEGMENT = 32
MIN_PIXELS = 16
MAX_SAMPLES = 1024  # pixels a segment's robust estimate looks at; the normal then comes
# from all inliers (normal_from="inliers"): more accurate and faster than the
SAMPLE_NORMAL_SAMPLES = 4096  # pixels whose median normal was the plane's before
NORMAL_FROM = ("inliers", "sample")
CLAIM_FACTOR = 3.0  # a split-off plane takes pixels within this many thresholds
FEW_LABELS = 8  # _pixels_by_label: up to this many labels, one pass each; more: a sort


@dataclass
class FitResult:
    """What :func:`fit_planes` returns.

    planes : (K, 4) float32, row k−1 = plane k ``[nx, ny, nz, d]``, n facing the camera.
    labels : (H, W) int32, plane id per pixel (segments may be split or dropped).
    plane_depth : (H, W) float32, metres; measured depth where no plane applies.
    stats : list of K dicts (``label``, ``segment``, ``n_pixels``, ``n_inliers``,
        ``rms_m``, ``area``).
    info : dict of counts (grazing and jump pixels kept, splits, ...).
    """

    planes: np.ndarray
    labels: np.ndarray
    plane_depth: np.ndarray
    stats: list = field(default_factory=list)
    info: dict = field(default_factory=dict)


def _median_normal(nrm):
    """Component-wise median of normals (N, 3), renormalised (None if degenerate)."""
    if len(nrm) == 0:
        return None
    k = len(nrm) // 2
    n = np.partition(np.ascontiguousarray(nrm.T), k, axis=1)[:, k].astype(np.float64)
    norm = np.linalg.norm(n)
    return n / norm if norm > 1e-9 else None


def _dominant_normal(nrm, rng, samples=64, cos_tol=np.cos(np.radians(15))):
    """The median of the largest cluster of normals (for a segment holding
    several planes, where the plain median is a mixture)."""
    pick = nrm[rng.choice(len(nrm), size=min(samples, len(nrm)), replace=False)]
    # a contiguous right operand: float32 matmul with a transposed one is ~30x slower
    # (counted by a matrix product: count_nonzero along axis 0 is ~4x slower)
    support = np.ones(len(nrm), np.float32) @ (nrm @ np.ascontiguousarray(pick.T) > cos_tol
                                               ).astype(np.float32)
    best = pick[int(np.argmax(support))]
    return _median_normal(nrm[nrm @ best > cos_tol])


def _ransac_distance(dvals, threshold, iterations, rng):
    """1-parameter RANSAC: the d (proposed by a sampled pixel) with the most
    values within ``threshold·|d|``, then its least-squares refinement (the
    inliers' mean). Returns (d, inlier mask)."""
    srt = np.sort(dvals)
    cand = dvals[rng.integers(0, len(dvals), min(iterations, len(dvals)))]
    cand = cand[cand > 0]
    if cand.size == 0:
        return None, np.zeros(len(dvals), bool)
    tol = threshold * cand
    count = np.searchsorted(srt, cand + tol, "right") - np.searchsorted(srt, cand - tol, "left")
    d = float(cand[int(np.argmax(count))])
    for _ in range(2):  # refine d on the inliers, then re-select them
        inl = np.abs(dvals - d) <= threshold * d
        d = float(dvals[inl].mean())
    return d, np.abs(dvals - d) <= threshold * d


def _estimate_ransac(pts, nrm, normal, *, threshold, iterations, rng):
    """Plane (n, d) from a starting normal: 1-parameter RANSAC on d among the
    pixels whose normals agree, then the median normal of its inliers, twice."""
    d = None
    for _ in range(2):
        if normal is None:
            return None
        cos = nrm @ normal
        agree = np.flatnonzero(cos > COS_AGREEMENT)
        if len(agree) < MIN_PIXELS:
            return None
        signed = pts.take(agree, axis=0) @ normal
        if 2 * np.count_nonzero(signed > 0) > len(agree):  # face the camera: n·X < 0 on it
            normal = -normal  # (negation is exact: nrm @ -n == -(nrm @ n))
            agree = np.flatnonzero(-cos > COS_AGREEMENT)
            if len(agree) < MIN_PIXELS:
                return None
            signed = pts.take(agree, axis=0) @ normal
        d, inl = _ransac_distance(-signed, threshold, iterations, rng)
        if d is None:
            return None
        normal = _median_normal(nrm.take(agree[inl], axis=0))
    return (normal, d) if normal is not None else None


def _fit_open3d(pts, *, threshold, iterations, seed):
    """Open3D's 3-point RANSAC plane (``segment_plane``) as (n, d), or None."""
    try:
        import open3d as o3d
    except ImportError as exc:  # pragma: no cover - open3d is a dependency
        from popup_cli.errors import MissingDependencyError
        raise MissingDependencyError(f"--method open3d needs Open3D: {exc}") from None
    o3d.utility.random.seed(int(seed))
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts.astype(np.float64)))
    dist = threshold * float(np.median(np.linalg.norm(pts, axis=1)))
    model, idx = pcd.segment_plane(distance_threshold=dist, ransac_n=3,
                                   num_iterations=int(iterations))
    n, d = np.asarray(model[:3], float), float(model[3])
    norm = np.linalg.norm(n)
    if norm < 1e-9 or not idx:
        return None
    n, d = n / norm, d / norm
    if d < 0:
        n, d = -n, -d
    return n, d


def _score(pts, nrm, n, d, cos_tol):
    """Relative residuals |n·X + d| / d and the mask of normals within the
    tolerance (all True when ``cos_tol`` is None)."""
    res = np.abs(pts @ n + d) / d
    agree = np.ones(len(pts), bool) if cos_tol is None else nrm @ n > cos_tol
    return res, agree


def _normal_tolerance(pts, nrm, n, d, threshold):
    """Cosine of the angle within which a pixel's normal agrees with plane (n, d):
    three times the median angle of the plane's inlier normals (their noise),
    clamped to [MIN_AGREEMENT_DEG, NORMAL_AGREEMENT_DEG]."""
    cos = nrm @ n
    inl = (np.abs(pts @ n + d) <= threshold * d) & (cos > np.cos(np.radians(NORMAL_AGREEMENT_DEG)))
    spread = np.degrees(np.median(np.arccos(np.clip(cos[inl], -1, 1)))) if inl.any() else 0.0
    return float(np.cos(np.radians(np.clip(3 * spread, MIN_AGREEMENT_DEG,
                                           NORMAL_AGREEMENT_DEG))))


def _total_least_squares(pts, n, max_turn_deg=10.0):
    """The plane through points (N, 3) minimising orthogonal distances, as (n, d)
    oriented like ``n``; None if it turns more than ``max_turn_deg`` from n."""
    c = pts.mean(axis=0, dtype=np.float64)
    x = pts - c.astype(np.float32)
    cov = (x.T @ x).astype(np.float64)
    _, vec = np.linalg.eigh(cov)
    m = vec[:, 0]
    if m @ n < 0:
        m = -m
    if m @ n < np.cos(np.radians(max_turn_deg)):
        return None
    d = float(-m @ c)
    return (m, d) if d > 0 else None


@dataclass(frozen=True)
class PlaneEstimate:
    """What a fit method proposes for (the rest of) a segment: the plane
    ``n·X + d = 0`` (n unit, facing the camera, d > 0 in metres) and the cosine
    within which a pixel's normal must agree with n to count as an inlier (None:
    normals are not used)."""

    n: np.ndarray
    d: float
    cos_tol: float | None

    def __iter__(self):
        return iter((self.n, self.d, self.cos_tol))


class PaperPlanes:
    """The paper's fit (§6): the segment's median normal, then a 1-parameter RANSAC
    on d with a least-squares refinement, the normal re-taken from the inliers.
    After the first plane (a leaked segment being split) the start is the
    dominant normal of what is left; a first plane that explains less than
    ``min_fraction`` is retried from the dominant normal."""

    name = "ransac"
    all_points = False  # looks at MAX_SAMPLES random pixels of a large segment
    uses_normals = True  # so refine_normal applies

    def estimate(self, pts, nrm, weights, *, attempt, threshold, iterations, rng, seed,
                 split, min_fraction):
        kw = dict(threshold=threshold, iterations=iterations, rng=rng)
        start = _median_normal(nrm) if attempt == 0 else _dominant_normal(nrm, rng)
        est = _estimate_ransac(pts, nrm, start, **kw)
        if est is None and not (attempt == 0 and split):
            return None
        tol = None if est is None else _normal_tolerance(pts, nrm, *est, threshold)
        if attempt == 0 and split:
            frac = 0.0 if est is None else _inlier_fraction(pts, nrm, weights, *est, tol,
                                                            threshold)
            if frac < min_fraction:  # the median normal is a mixture: try the dominant one
                alt = _estimate_ransac(pts, nrm, _dominant_normal(nrm, rng), **kw)
                if alt is not None:
                    alt_tol = _normal_tolerance(pts, nrm, *alt, threshold)
                    if est is None or _inlier_fraction(pts, nrm, weights, *alt, alt_tol,
                                                       threshold) > frac:
                        est, tol = alt, alt_tol
        if est is None:
            return None
        return PlaneEstimate(est[0], est[1], tol)


class Open3DPlanes:
    """Open3D's 3-point RANSAC (``PointCloud.segment_plane``) on all of the
    segment's points, its distance threshold ``threshold`` × their median range;
    normals are not used."""

    name = "open3d"
    all_points = True
    uses_normals = False

    def estimate(self, pts, nrm, weights, *, attempt, threshold, iterations, rng, seed,
                 split, min_fraction):
        est = _fit_open3d(pts, threshold=threshold, iterations=iterations, seed=seed)
        return None if est is None else PlaneEstimate(est[0], est[1], None)


#: The fit methods by name (``--method``). A new method is a class with ``name``,
#: ``all_points``, ``uses_normals`` and ``estimate(pts, nrm, weights, *, attempt, threshold,
#: iterations, rng, seed, split, min_fraction) -> PlaneEstimate | None`` (pts,
#: nrm: (N, 3) float32 points in metres and unit normals of the pixels of the
#: segment not yet claimed; weights: (N,) their solid angles as fractions of the
#: sphere), added here; :func:`fit_planes` does the rest (least squares on d,
#: inliers, splitting, statistics).
FIT_METHODS = {m.name: m for m in (PaperPlanes(), Open3DPlanes())}
METHODS = tuple(FIT_METHODS)

#: The one set of fit defaults: :func:`fit_planes`, :func:`fit_bundle`, ``popup fit``
#: and ``popup run`` all take theirs from here.
FIT_DEFAULTS = {"method": "ransac", "threshold": RANSAC_THRESHOLD, "iterations": 200,
                "min_inlier_fraction": MIN_INLIER_FRACTION, "split": True,
                "min_area": MIN_AREA, "refine_normal": False, "normal_from": "inliers"}


def _fit_segment(pts, nrm, weights, *, method, threshold, iterations, min_fraction, split,
                 min_area, rng, seed, refine_normal=False, normal_from="inliers"):
    """Planes of one segment: list of (n, d, members, inlier count, RMS residual), the
    members the ascending indices (into the segment) of the plane's pixels, or None for
    all of them.

    pts, nrm : (3, N) float32, the segment's points (metres) and normals a row per axis;
    weights : (N,) their solid angles. method : one of :data:`FIT_METHODS`' values
    (whose ``estimate`` gets (N, 3) arrays).
    Robust estimates run on at most MAX_SAMPLES random pixels (unless the method
    wants them all); the least-squares refinement of d and the inlier
    and member sets use every pixel. The first plane starts from the median
    normal; if it explains less than ``min_fraction`` of the segment (a leak),
    planes are split off one by one from the dominant normal of what is left,
    each claiming the pixels it explains, until the rest covers less than
    ``min_area``; leftovers join the plane that explains them best, if any.
    """
    out = []
    size = pts.shape[1]
    cur = np.arange(size)  # indices (into the segment) of the pixels left
    P, Q, W = pts, nrm, weights  # (3, N): a row per axis, see fit_planes
    buf_signed, buf_res = np.empty(size, np.float32), np.empty(size, np.float32)
    buf_agree, buf_inl = np.empty(size, bool), np.empty(size, bool)
    for attempt in range(MAX_PLANES_PER_SEGMENT):
        if len(cur) < MIN_PIXELS:
            break
        max_samples = MAX_SAMPLES if normal_from == "inliers" else SAMPLE_NORMAL_SAMPLES
        if len(cur) <= max_samples or method.all_points:
            ps, qs, ws = P.T, Q.T, W
        else:
            sample = rng.integers(0, len(cur), max_samples)
            ps, qs, ws = P.take(sample, axis=1).T, Q.take(sample, axis=1).T, W.take(sample)
        found = method.estimate(np.ascontiguousarray(ps), np.ascontiguousarray(qs), ws,
                                attempt=attempt, threshold=threshold, iterations=iterations,
                                rng=rng, seed=seed + attempt, split=split,
                                min_fraction=min_fraction)
        if found is None:
            break
        n, d, cos_tol = found
        m = len(cur)
        # n·X (the plane has n·X + d = 0), |n·X + d| and the masks in buffers allocated
        # once per segment: fresh temporaries of this size cost ~3x as much (page faults)
        signed = np.matmul(n.astype(np.float32), P, out=buf_signed[:m])
        res = buf_res[:m]
        agree = None if cos_tol is None else np.greater(
            np.matmul(n.astype(np.float32), Q, out=res), cos_tol, out=buf_agree[:m])

        def inliers(d):  # |n·X + d| ≤ threshold·d (into res) and the normal agrees
            np.abs(np.add(signed, d, out=res), out=res)
            inl = np.less_equal(res, threshold * d, out=buf_inl[:m])
            return inl if agree is None else np.logical_and(inl, agree, out=inl)

        # (index arrays and take(): boolean indexing of large arrays is ~5x slower)
        idx = np.flatnonzero(inliers(d))
        if not len(idx):
            break
        d = float(-signed.take(idx).mean(dtype=np.float64))  # least squares
        inl = inliers(d)
        if normal_from == "inliers" and cos_tol is not None and not refine_normal:
            # the estimate saw a sample of at most MAX_SAMPLES pixels: the normal again
            # as the mean normal of every inlier (their normals agree with the plane's
            # within cos_tol; a BLAS pass), d by least squares on them
            s = (Q @ inl.astype(np.float32)).astype(np.float64)
            norm = float(np.linalg.norm(s))
            idx = np.flatnonzero(inl)
            if len(idx) >= MIN_PIXELS and norm > 1e-9:
                n = s / norm
                signed = np.matmul(n.astype(np.float32), P, out=signed)
                d = float(-signed.take(idx).mean(dtype=np.float64))
                inl = inliers(d)
        if refine_normal and inl.sum() >= MIN_PIXELS:
            refined = _total_least_squares(np.ascontiguousarray(P.T[inl]), n)
            if refined is not None:
                n, d = refined
                signed = np.matmul(n.astype(np.float32), P, out=signed)
                inl = inliers(d)
        idx = np.flatnonzero(inl)
        n_inl = len(idx)
        rms = float(np.sqrt(np.mean(np.square(res.take(idx), dtype=np.float64)))) \
            if n_inl else 0.0
        if not split or (attempt == 0 and _share(W, idx) >= min_fraction):
            out.append((n, d, None, n_inl, rms))
            cur = cur[:0]
            break
        claim = np.less_equal(res, CLAIM_FACTOR * threshold * d, out=buf_inl[:m])
        if agree is not None:
            claim &= agree
        ic = np.flatnonzero(claim)
        if W.take(ic).sum() < min_area:  # what is left is no plane (or curved)
            break
        out.append((n, d, cur.take(ic), n_inl, rms))
        ik = np.flatnonzero(np.logical_not(claim, out=claim))
        cur, P, Q, W = cur.take(ik), P.take(ik, axis=1), Q.take(ik, axis=1), W.take(ik)
    if out and len(cur):
        # leftovers join the segment's plane that explains them best, if any does
        res = np.stack([np.abs(o[0] @ P + o[1]) / o[1] for o in out], axis=1)
        best = np.argmin(res, axis=1)
        ok = res[np.arange(len(cur)), best] <= CLAIM_FACTOR * threshold
        for k, (n, d, members, n_inl, rms) in enumerate(out):
            extra = cur[ok & (best == k)]
            if len(extra):
                mask = np.zeros(size, bool)
                mask[members] = True
                mask[extra] = True
                out[k] = (n, d, np.flatnonzero(mask), n_inl, rms)
    return out


@lru_cache(maxsize=4)
def _rays_by_axis(h, w):
    """The rays of :func:`~popup_cli.sphere.equirect_rays` a row per axis: (3, H·W)
    float32, read-only and cached."""
    out = np.ascontiguousarray(equirect_rays(h, w).reshape(-1, 3).T)
    out.setflags(write=False)
    return out


def _pixels_by_label(flat, count=0):
    """The pixels of labels 1.. grouped by label, each group in pixel order (a pass per
    label for a few labels, else a stable radix sort), and where the groups start: label k's pixels are
    ``order[bounds[k - 1]:bounds[k]]``; ``counts`` per label, 0 included, at least
    ``count + 1`` of them."""
    counts = np.bincount(flat, minlength=count + 1)
    present = np.flatnonzero(counts[1:]) + 1
    if len(present) <= FEW_LABELS:  # a pass per label beats the sort (~0.45 ms per label
        order = np.concatenate([np.flatnonzero(flat == k) for k in present]  # at 512x1024)
                               or [np.zeros(0, np.intp)])
    else:
        keys = flat.astype(np.uint16) if flat.max(initial=0) < 2 ** 16 else flat
        order = np.argsort(keys, kind="stable")[counts[0]:]  # label 0 dropped
    return order, np.r_[0, np.cumsum(counts[1:])], counts


def _share(weights, idx):
    """The share of the solid angle (not of the pixels) that the pixels ``idx`` cover."""
    return float(weights.take(idx).sum() / max(weights.sum(), 1e-300))


def _inlier_fraction(pts, nrm, weights, n, d, cos_tol, threshold):
    res, agree = _score(pts, nrm, n, d, cos_tol)
    return _share(weights, np.flatnonzero((res <= threshold) & agree))


def fit_planes(depth, normals, labels, *, method=FIT_DEFAULTS["method"],
               threshold=FIT_DEFAULTS["threshold"], iterations=FIT_DEFAULTS["iterations"],
               min_inlier_fraction=FIT_DEFAULTS["min_inlier_fraction"],
               split=FIT_DEFAULTS["split"], min_area=FIT_DEFAULTS["min_area"],
               max_ratio=MAX_DEPTH_RATIO, refine_normal=FIT_DEFAULTS["refine_normal"],
               normal_from=FIT_DEFAULTS["normal_from"], rng=0):
    """Fit one plane per segment (splitting leaked segments) and pop pixels onto them.

    Parameters
    ----------
    depth : (H, W) float32
        Metres, range along the ray; 0 or non-finite = unknown. W = 2H.
    normals : (H, W, 3) float32
        Unit, in the camera frame, facing the camera.
    labels : (H, W) int32
        Segments from :func:`popup_cli.segment.segment_planes`: 0 = no segment
        (not fitted), 1..S = segment s.
    method : str, optional
        A name in :data:`FIT_METHODS`: ``"ransac"`` (median normal +
        1-parameter RANSAC on d, the paper's) or ``"open3d"`` (Open3D's 3-point
        RANSAC on each segment's points).
    threshold : float, optional
        Inlier tolerance on the plane distance, relative to the distance
        (0.03 = 3 %): residual ``|n·X + d| ≤ threshold·d``; in (0, 1).
    iterations : int, optional
        RANSAC hypotheses per plane.
    min_inlier_fraction : float, optional
        A segment whose inliers cover less than this share of
        its solid angle is split.
    split : bool, optional
        False fits exactly one plane per segment, as the paper does.
    min_area : float, optional
        Fraction of the sphere a split-off plane must cover; in [0, 1).
    max_ratio : float, optional
        Popped-up / measured depth beyond this (or its inverse) is a jump: the
        pixel keeps its measured depth (see :func:`project_to_planes`).
    refine_normal : bool, optional
        After the RANSAC on d, refine n and d together by total least
        squares over the inliers' points. Off by default (the paper's median
        normal, refining d alone): on the analytic benchmark it lowers the RMS
        of the popped-up depth but makes the worst small plane worse. Ignored by
        methods that do not use normals (``"open3d"``).
    normal_from : {"inliers", "sample"}, optional
        ``"inliers"`` (default): after the RANSAC, the plane's normal is the mean
        normal of all its inlier pixels and d is refitted by least squares;
        ``"sample"``: the median normal of the robust estimate's sample of at most
        ``MAX_SAMPLES`` pixels (the paper's median normal, as popup did before). On
        the analytic benchmark (512×1024, 2 % depth and 5° normal noise, 12 boundary
        gaps, 6 rooms) the worst plane goes from 0.49° to 0.24° and the mean from
        0.12° to 0.04°, and the fit is faster (the sample shrank from 4,096 to 1,024).
    rng : int or numpy.random.Generator, optional
        Seed (default 0) or Generator for every random choice: the
        RANSAC sampling, and with ``method="open3d"`` the seed of each segment's
        Open3D RANSAC (the int, or one drawn from the Generator).

    Returns
    -------
    FitResult
        ``planes`` (K, 4) float32, row k−1 = plane k ``[nx, ny, nz, d]`` (unit n
        facing the camera, d the distance in metres); ``labels`` (H, W) int32, 0 = no
        plane, 1..K = plane k (segments may be split, pixels of no plane 0);
        ``plane_depth`` (H, W) float32, metres, ``−d / (n·b)`` on planes, the
        measured depth elsewhere; ``stats``, one dict per plane (``label``,
        ``segment``, ``n_pixels``, ``n_inliers``, ``rms_m`` in metres, ``area``
        as a fraction of the sphere); ``info`` (``method``, ``n_segments``,
        ``n_planes``, ``n_split``, ``n_projected``, ``n_grazing``, ``n_jump``).

    Raises
    ------
    InputError
        When the shapes do not match, a parameter is out of range, ``rng`` is
        neither an int nor a Generator, or all depth is unknown.

    Examples
    --------
    >>> import numpy as np
    >>> from popup_cli.analytic import analytic_room
    >>> from popup_cli.segment import segment_planes
    >>> room = analytic_room(64, seed=0)
    >>> labels, _ = segment_planes(room["boundary"], valid=room["depth"] > 0)
    >>> res = fit_planes(room["depth"], room["normals"], labels, rng=0)
    >>> res.planes.shape[1], float(np.median(np.abs(res.plane_depth / room["depth"] - 1))) < 1e-5
    (4, True)
    """
    h, w = check_equirect_shape(depth.shape, "depth")
    if normals.shape != (h, w, 3) or labels.shape != (h, w):
        raise InputError(f"depth, normals and labels must be (H, W), (H, W, 3), (H, W); got "
                         f"{depth.shape}, {normals.shape}, {labels.shape}")
    if method not in FIT_METHODS:
        raise InputError(f"method must be one of {', '.join(FIT_METHODS)}, got {method!r}")
    if not 0 <= min_area < 1:
        raise InputError(f"min_area must be a fraction of the sphere in [0, 1), got {min_area}")
    if not 0 < threshold < 1:
        raise InputError(f"threshold must be in (0, 1), got {threshold}")
    if normal_from not in NORMAL_FROM:
        raise InputError(f"normal_from must be one of {', '.join(NORMAL_FROM)}, got "
                         f"{normal_from!r}")
    if isinstance(rng, (int, np.integer)):
        seed = int(rng)
        rng = np.random.default_rng(seed)
    elif isinstance(rng, np.random.Generator):
        seed = int(rng.integers(2 ** 31 - 1))
    else:
        raise InputError(f"rng must be an int seed or a numpy Generator, got {type(rng).__name__}")
    valid = np.isfinite(depth) & (depth > 0)
    if not valid.any():
        raise InputError("all depth is unknown (0 or non-finite): nothing to fit")
    flat = np.where(valid, labels, 0).ravel()
    order, bounds, counts = _pixels_by_label(flat)
    seg_ids = np.flatnonzero(counts[1:]) + 1
    # take() rather than fancy indexing: the same values, 2-4x faster gathers
    # points and normals a row per axis, (3, N): n·X over a segment is then a BLAS pass over
    # contiguous rows, ~4x faster than over (N, 3) rows of three
    pts_all = depth.ravel().take(order).astype(np.float32) * _rays_by_axis(h, w).take(order, axis=1)
    nrm_all = np.ascontiguousarray(
        normals.reshape(-1, 3).take(order, axis=0).astype(np.float32, copy=False).T)
    wts_all = solid_angle(h, w).ravel().take(order) / (4 * np.pi)
    planes, stats = [], []
    new_labels = np.zeros(h * w, dtype=np.int32)
    n_split = 0
    for seg in seg_ids:
        a, b = bounds[seg - 1], bounds[seg]
        found = _fit_segment(pts_all[:, a:b], nrm_all[:, a:b], wts_all[a:b],
                             method=FIT_METHODS[method],
                             threshold=threshold, iterations=iterations,
                             min_fraction=min_inlier_fraction, split=split,
                             min_area=min_area, rng=rng, seed=seed + int(seg),
                             refine_normal=refine_normal and FIT_METHODS[method].uses_normals,
                             normal_from=normal_from)
        n_split += max(0, len(found) - 1)
        for n, d, members, n_inliers, rms in found:
            k = len(planes) + 1
            pixels = order[a:b] if members is None else order[a:b].take(members)
            new_labels[pixels] = k
            planes.append(np.r_[n, d])
            stats.append({"label": k, "segment": int(seg),
                          "n_pixels": len(pixels),
                          "n_inliers": n_inliers, "rms_m": rms,
                          "area": float(wts_all[a:b].sum() if members is None
                                        else wts_all[a:b].take(members).sum())})
    planes = np.array(planes, dtype=np.float32).reshape(-1, 4)
    new_labels = new_labels.reshape(h, w)
    plane_depth, proj = project_to_planes(depth, new_labels, planes, max_ratio=max_ratio)
    info = {"method": method, "n_segments": int(len(seg_ids)), "n_planes": int(len(planes)),
            "n_split": int(n_split), **proj}
    return FitResult(planes, new_labels, plane_depth, stats, info)


def project_to_planes(depth, labels, planes, *, max_ratio=MAX_DEPTH_RATIO):
    """Pop pixels onto their planes: ``−d / (n·b)`` for labelled pixels.

    The measured depth is kept where the ray grazes the plane (``|n·b|`` below
    :data:`~popup_cli.constants.GRAZING_COS`) or where the popped-up depth is
    more than ``max_ratio`` times off the measured one.

    Returns (plane_depth (H, W) float32, counts dict ``n_projected``,
    ``n_grazing``, ``n_jump``).
    """
    h, w = depth.shape
    out = depth.astype(np.float32, copy=True)
    counts = {"n_projected": 0, "n_grazing": 0, "n_jump": 0}
    if len(planes) == 0:
        return out, counts
    table = np.vstack([np.zeros((1, 4), np.float32), planes.astype(np.float32)])
    lab = np.where(depth > 0, labels, 0).ravel()
    rays = _rays_by_axis(h, w)  # (3, H·W): the planes' columns gathered per pixel, one by one
    cols = np.ascontiguousarray(table.T)
    nb = rays[0] * cols[0].take(lab)
    nb += rays[1] * cols[1].take(lab)
    nb += rays[2] * cols[2].take(lab)
    nb = nb.reshape(h, w)
    labelled = (lab > 0).reshape(h, w)
    grazing = labelled & (nb > -GRAZING_COS)
    with np.errstate(divide="ignore", invalid="ignore"):
        pd = np.negative(cols[3].take(lab).reshape(h, w))
        pd /= nb
        ratio = pd / depth
    jump = labelled & ~grazing & ((ratio > max_ratio) | (ratio < 1 / max_ratio))
    ok = labelled & ~grazing & ~jump
    out = np.where(ok, pd, out)  # one pass (a masked get and set are two slower ones)
    counts.update(n_projected=int(np.count_nonzero(ok)), n_grazing=int(np.count_nonzero(grazing)),
                  n_jump=int(np.count_nonzero(jump)))
    return out, counts


def camera_height_scale(planes, stats, height):
    """Scale factor that puts the floor ``height`` metres below the camera.

    The floor is the largest plane (by area) below the camera facing up: normal
    within :data:`~popup_cli.constants.FLOOR_MAX_TILT_DEG` of +y. Its distance d
    is the camera height in the scene's units.

    Returns (scale, floor label).
    """
    if not height > 0:
        raise InputError(f"camera height must be > 0 metres, got {height}")
    up = np.cos(np.radians(FLOOR_MAX_TILT_DEG))
    floors = [(s["area"], k) for k, s in enumerate(stats) if planes[k, 1] >= up]
    if not floors:
        raise ProcessingError("no floor plane found (no plane below the camera facing up): "
                              "cannot rescale to the camera height")
    _, k = max(floors)
    return float(height / planes[k, 3]), k + 1


PRIORS = ("none", "gravity", "atlanta", "manhattan")
# Snap tolerances: a network's normals are often 10° off, a sloped ceiling or a
# skewed wall is usually more than 15° from level or from the room's axes.
PRIOR_TOLERANCE_DEG = 15.0  # level / vertical snaps
DIRECTION_TOLERANCE_DEG = {"atlanta": 10.0, "manhattan": 15.0}  # wall-direction snaps
DEFAULT_PRIOR = "gravity"  # measured best (benchmarks/bench_priors.py, README)


def snap_planes(planes, labels, depth, prior, *, tol_deg=PRIOR_TOLERANCE_DEG, areas=None):
    """Plane priors in the aligned frame (DESIGN.md §7): normals within ``tol_deg``
    of ±y become exactly horizontal planes, within ``tol_deg`` of horizontal exactly
    vertical ones; ``atlanta`` then snaps the vertical planes to a few shared
    horizontal directions clustered from the scene (area-weighted, modulo 180°),
    ``manhattan`` to the x and z axes. A plane far from every allowed direction
    keeps its own normal. Each snapped plane's d is re-fitted by least squares on
    its pixels (``d = −mean(n·X)`` over those within 5 % of the plane); it keeps
    its old d when it has fewer than 3 pixels of known depth or the new d is not
    positive.

    Parameters
    ----------
    planes : (K, 4) float
        Row k−1 = plane k ``[nx, ny, nz, d]``, unit n facing the camera, d in
        metres, in the aligned frame. Not modified.
    labels : (H, W) int
        0 = no plane, 1..K = plane k.
    depth : (H, W) float
        Metres, range along the ray; the pixels with depth > 0 re-fit d.
    prior : {"none", "gravity", "atlanta", "manhattan"}
        ``"none"`` returns the planes unchanged; ``"gravity"`` snaps to level and
        vertical only.
    tol_deg : float, optional
        Degrees within which a normal snaps to ±y or to horizontal.
    areas : (K,) float or None, optional
        Weights of the planes when clustering wall directions (``atlanta``), e.g.
        :func:`fit_planes`' ``stats`` areas; None: equal weights.

    Returns
    -------
    planes : (K, 4) float32
        The planes after the priors, in the same ``[nx, ny, nz, d]`` convention.
    n_snapped : int
        How many planes were snapped to level or vertical.

    Raises
    ------
    InputError
        When ``prior`` is not one of the four.

    Examples
    --------
    >>> import numpy as np
    >>> tilted = np.array([[0.0523, 0.9986, 0.0, 1.5]], np.float32)  # a floor 3° off level
    >>> snap_planes(tilted, np.zeros((4, 8), np.int32), np.ones((4, 8)), "gravity")[0].round(4)
    array([[0. , 1. , 0. , 1.5]], dtype=float32)
    """
    if prior not in PRIORS:
        raise InputError(f"prior must be one of {', '.join(PRIORS)}, got {prior!r}")
    planes = np.asarray(planes, np.float64).copy()
    if prior == "none" or len(planes) == 0:
        return planes.astype(np.float32), 0
    sin_tol = np.sin(np.radians(tol_deg))
    n = planes[:, :3]
    snapped = np.zeros(len(planes), bool)
    horiz = np.abs(n[:, 1]) >= np.cos(np.radians(tol_deg))
    vert = np.abs(n[:, 1]) <= sin_tol
    n[horiz] = np.c_[np.zeros(horiz.sum()), np.sign(n[horiz, 1]), np.zeros(horiz.sum())]
    n[vert, 1] = 0
    n[vert] /= np.linalg.norm(n[vert], axis=1, keepdims=True)
    snapped |= horiz | vert
    if prior in ("atlanta", "manhattan") and vert.any():
        ang = np.degrees(np.arctan2(n[vert, 2], n[vert, 0])) % 180  # wall directions
        wts = np.ones(vert.sum()) if areas is None else np.asarray(areas, float)[vert]
        if prior == "manhattan":
            centres = np.array([0.0, 90.0])
            period = 90.0
        else:
            centres = _cluster_angles(ang, wts, DIRECTION_TOLERANCE_DEG[prior])
            period = 180.0
        for i, a in zip(np.flatnonzero(vert), ang):
            diff = (a - centres + period / 2) % period - period / 2
            j = int(np.argmin(np.abs(diff)))
            if abs(diff[j]) <= min(tol_deg, DIRECTION_TOLERANCE_DEG[prior]):
                t = np.radians(a - diff[j])
                cand = np.array([np.cos(t), 0.0, np.sin(t)])
                n[i] = cand if cand @ n[i] >= 0 else -cand
    h, w = depth.shape
    rays = equirect_rays(h, w).reshape(-1, 3)
    order, bounds, _ = _pixels_by_label(np.where(depth > 0, labels, 0).ravel(), len(planes))
    for k in np.flatnonzero(snapped):  # plane k is label k + 1
        idx = order[bounds[k]:bounds[k + 1]]
        if len(idx) < 3:
            continue
        pts = depth.ravel().take(idx)[:, None] * rays.take(idx, axis=0)
        proj = pts @ n[k]
        d = -np.median(proj)
        inl = np.abs(proj + d) <= 0.05 * max(d, 1e-9)
        if inl.sum() >= 3:
            d = -proj[inl].mean()
        if d > 0:
            planes[k, :3], planes[k, 3] = n[k], d
    return planes.astype(np.float32), int(snapped.sum())


def _cluster_angles(ang, wts, tol_deg):
    """Area-weighted modes of wall directions (degrees modulo 180)."""
    centres = []
    left = np.ones(len(ang), bool)
    while left.any():
        grid = np.arange(0, 180, 0.5)
        diff = np.abs((ang[left, None] - grid + 90) % 180 - 90)
        score = (wts[left, None] * (diff <= tol_deg)).sum(0)
        c = grid[int(np.argmax(score))]
        near = np.abs((ang - c + 90) % 180 - 90) <= tol_deg
        member = left & near
        if not member.any():
            break
        # the weighted circular mean of the members (period 180)
        t = np.radians(2 * ang[member])
        c = np.degrees(np.arctan2((wts[member] * np.sin(t)).sum(),
                                  (wts[member] * np.cos(t)).sum())) / 2 % 180
        centres.append(c)
        left &= ~near
    return np.array(centres)


def fit_bundle(bundle, *, camera_height=None, prior=DEFAULT_PRIOR, rng=0, **kwargs):
    """``popup fit`` on a :class:`popup_cli.bundle.Bundle`, in place.

    Needs 'depth', 'normals' and 'labels'; writes 'planes', 'plane_depth' and the
    updated 'labels', per-plane statistics in ``meta['planes']``, and, with
    ``camera_height`` (metres), rescales depth, plane depth and the planes' d so
    the floor lies that far below the camera (``meta['scale']``).

    Parameters
    ----------
    bundle : popup_cli.bundle.Bundle
        Needs ``depth`` ((H, W) float32, metres), ``normals`` ((H, W, 3) float32)
        and ``labels`` ((H, W) int32, from ``popup segment``). Gets ``planes``
        ((K, 4) float32), ``plane_depth`` ((H, W) float32, metres) and the new
        ``labels``.
    camera_height : float or None, optional
        Metres from the camera down to the floor (the largest plane facing up,
        :func:`camera_height_scale`); None leaves the scale as it is.
    prior : {"gravity", "none", "atlanta", "manhattan"}, optional
        Snap the fitted planes with :func:`snap_planes` (priors in the aligned
        frame, DESIGN.md §7), then project the pixels onto them again.
    rng : int or numpy.random.Generator, optional
        As in :func:`fit_planes`; an int is also recorded in the stage.
    **kwargs
        Go to :func:`fit_planes` (``method``, ``threshold``, ``iterations``, ...).

    Returns
    -------
    FitResult
        As :func:`fit_planes` gives it, with the planes snapped and ``plane_depth``
        projected again when ``prior`` is not ``"none"`` (``info`` then has
        ``prior`` and ``n_snapped``); unscaled: before ``camera_height``.

    Raises
    ------
    InputError
        When the bundle lacks a map, a parameter is out of range or
        ``camera_height`` is not > 0.
    ProcessingError
        With ``camera_height``, when no floor plane was found.
    """
    depth, normals, labels = bundle.require("depth", "normals", "labels", stage="fit")
    res = fit_planes(depth, normals, labels, rng=rng, **kwargs)
    if prior != "none":
        areas = [st["area"] for st in res.stats]
        planes, n_snapped = snap_planes(res.planes, res.labels, depth, prior, areas=areas)
        plane_depth, proj = project_to_planes(depth, res.labels, planes)
        res = FitResult(planes, res.labels, plane_depth, res.stats,
                        {**res.info, **proj, "prior": prior, "n_snapped": n_snapped})
    bundle["planes"], bundle["labels"], bundle["plane_depth"] = \
        res.planes.copy(), res.labels, res.plane_depth
    stats = [dict(st) for st in res.stats]
    if camera_height is not None:
        scale, floor = camera_height_scale(res.planes, res.stats, camera_height)
        bundle["depth"] = depth * scale
        bundle["plane_depth"] = res.plane_depth * scale
        bundle["planes"][:, 3] *= scale
        for st in stats:
            st["rms_m"] *= scale
        bundle.meta["scale"] = {"factor": scale, "camera_height_m": camera_height,
                                "floor_label": floor}
    bundle.meta["planes"] = stats
    params = {k: kwargs.get(k, v) for k, v in FIT_DEFAULTS.items()}
    bundle.add_stage("fit", {**params, "camera_height": camera_height, "prior": prior,
                             "seed": int(rng) if isinstance(rng, (int, np.integer)) else None,
                             **res.info})
    return res
