"""The paper's metrics (depth: its Table 1; normals: its Table 2) and the plane
metrics of planar reconstruction work (RI, VOI, SC and plane recall, as the
PlaneNet/PlaneAE evaluation code computes them).

Depth and normal figures pool pixels across images (each image weighted by its
pixel count, as OmniDepth's evaluation does): per-image functions return sums
(:class:`DepthSums`, angle arrays) that :func:`finish_depth` and
:func:`finish_normals` turn into figures. Plane figures are per image and
averaged by the caller.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from popup_cli.errors import InputError

__all__ = ["DEPTH_KEYS", "NORMAL_KEYS", "PLANE_KEYS", "RECALL_THRESHOLDS", "T_DEPTH_SIGMAS",
           "depth_sums", "finish_depth", "median_scale", "max_depth_rule", "normal_angles",
           "finish_normals", "segmentation_metrics", "plane_recall", "DepthSums"]

DEPTH_KEYS = ("abs_rel", "sq_rel", "rms_lin", "rms_log", "delta1", "delta2", "delta3",
              "n_pixels")
NORMAL_KEYS = ("mean_deg", "median_deg", "within_7_5", "within_15", "within_30", "within_45")
PLANE_KEYS = ("ri", "voi", "sc", "recall_pixel", "recall_plane", "n_planes_gt", "n_planes_pred")
RECALL_THRESHOLDS = tuple(round(0.05 * k, 2) for k in range(1, 13))  # 0.05 … 0.60 m
T_DEPTH_SIGMAS = 4.375  # the paper's evaluation range: mean + 4.375·std of GT depth


@dataclass
class DepthSums:
    """Running sums of one or more images' depth errors (pooled by pixel)."""

    n: int = 0
    abs_rel: float = 0.0
    sq_rel: float = 0.0
    sq: float = 0.0
    sq_log: float = 0.0
    within: list = field(default_factory=lambda: [0, 0, 0])

    def __iadd__(self, other):
        self.n += other.n
        self.abs_rel += other.abs_rel
        self.sq_rel += other.sq_rel
        self.sq += other.sq
        self.sq_log += other.sq_log
        self.within = [a + b for a, b in zip(self.within, other.within)]
        return self


def max_depth_rule(gt_depths):
    """The paper's T_depth: mean + 4.375·std of all known GT depths given."""
    vals = np.concatenate([g[np.isfinite(g) & (g > 0)].ravel() for g in gt_depths])
    if vals.size == 0:
        raise InputError("ground truth has no known depth")
    return float(vals.mean() + T_DEPTH_SIGMAS * vals.std())


def median_scale(pred, gt, mask):
    """Factor median(gt) / median(pred) over ``mask`` (OmniDepth's median scaling)."""
    p, g = pred[mask], gt[mask]
    mp = float(np.median(p)) if p.size else 0.0
    return float(np.median(g)) / mp if mp > 0 else 1.0


def depth_sums(pred, gt, mask):
    """Depth error sums over ``mask`` pixels with pred > 0 (pred already scaled)."""
    m = mask & (pred > 0)
    p, g = pred[m].astype(np.float64), gt[m].astype(np.float64)
    ratio = np.maximum(p / g, g / p)
    return DepthSums(n=int(m.sum()), abs_rel=float(np.sum(np.abs(p - g) / g)),
                     sq_rel=float(np.sum((p - g) ** 2 / g)), sq=float(np.sum((p - g) ** 2)),
                     sq_log=float(np.sum((np.log(p) - np.log(g)) ** 2)),
                     within=[int(np.sum(ratio < 1.25 ** k)) for k in (1, 2, 3)])


def finish_depth(s):
    """The depth figures (DEPTH_KEYS) from pooled sums."""
    n = max(s.n, 1)
    return {"abs_rel": s.abs_rel / n, "sq_rel": s.sq_rel / n, "rms_lin": float(np.sqrt(s.sq / n)),
            "rms_log": float(np.sqrt(s.sq_log / n)), "delta1": s.within[0] / n,
            "delta2": s.within[1] / n, "delta3": s.within[2] / n, "n_pixels": int(s.n)}


def normal_angles(pred, gt, mask):
    """Angles (degrees, float64) between normals at ``mask`` pixels; pixels where
    the prediction is zero (unknown) count as 90° off."""
    p, g = pred[mask].astype(np.float64), gt[mask].astype(np.float64)
    pn = np.linalg.norm(p, axis=1)
    gn = np.linalg.norm(g, axis=1)
    cos = np.einsum("ij,ij->i", p, g) / np.maximum(pn * gn, 1e-12)
    cos = np.where(pn > 0, cos, 0.0)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def finish_normals(angles):
    """The normal figures (NORMAL_KEYS) from pooled angles (degrees)."""
    a = np.asarray(angles, np.float64)
    if a.size == 0:
        return {k: float("nan") for k in NORMAL_KEYS}
    return {"mean_deg": float(a.mean()), "median_deg": float(np.median(a)),
            "within_7_5": float(np.mean(a < 7.5)), "within_15": float(np.mean(a < 15)),
            "within_30": float(np.mean(a < 30)), "within_45": float(np.mean(a < 45))}


def _contingency(gt, pred, valid):
    """Intersection counts (M+1, N+1) of GT and predicted segments on ``valid``
    pixels, the last row/column being each side's "rest" (no plane)."""
    g, p = gt[valid], pred[valid]
    gid, gi = np.unique(g[g > 0], return_inverse=True)
    pid, pi = np.unique(p[p > 0], return_inverse=True)
    gidx = np.full(len(g), len(gid), np.int64)
    gidx[g > 0] = gi
    pidx = np.full(len(p), len(pid), np.int64)
    pidx[p > 0] = pi
    table = np.zeros((len(gid) + 1, len(pid) + 1), np.float64)
    np.add.at(table, (gidx, pidx), 1.0)
    return table


def segmentation_metrics(gt_labels, pred_labels):
    """Rand index, variation of information (bits) and segmentation covering of
    a predicted plane segmentation against the GT one, over GT plane pixels
    (``gt_labels > 0``), each side with an extra "rest" segment for its pixels
    in no plane — as PlaneNet's and PlaneAE's ``evaluateMasks``.

    Returns dict with ``ri``, ``voi``, ``sc``.
    """
    valid = gt_labels > 0
    if not valid.any():
        raise InputError("ground truth has no plane pixels")
    n_ij = _contingency(gt_labels, pred_labels, valid)
    n = n_ij.sum()
    a, b = n_ij.sum(1), n_ij.sum(0)
    ri = 1 - (0.5 * (np.sum(a ** 2) + np.sum(b ** 2)) - np.sum(n_ij ** 2)) / (n * (n - 1) / 2)
    joint = n_ij / n
    p1, p2 = joint.sum(1), joint.sum(0)
    h1 = -np.sum(p1[p1 > 0] * np.log2(p1[p1 > 0]))
    h2 = -np.sum(p2[p2 > 0] * np.log2(p2[p2 > 0]))
    outer = p1[:, None] * p2[None, :]
    nz = joint > 0
    mi = np.sum(joint[nz] * np.log2(joint[nz] / outer[nz]))
    voi = h1 + h2 - 2 * mi
    # IoU within the valid pixels; union = |G| + |P| − |G ∩ P|
    union = a[:, None] + b[None, :] - n_ij
    iou = n_ij / np.maximum(union, 1)
    sc = 0.5 * (np.sum(iou.max(axis=1) * a) / n + np.sum(iou.max(axis=0) * b) / n)
    return {"ri": float(ri), "voi": float(voi), "sc": float(sc)}


def plane_recall(gt_labels, pred_labels, gt_depth, pred_depth, *, iou_threshold=0.5,
                 thresholds=RECALL_THRESHOLDS):
    """Plane and pixel recall at depth thresholds (metres), PlaneNet-style: a GT
    plane is recalled at threshold t if a predicted plane overlaps it with IoU >
    ``iou_threshold`` and their mean |depth difference| on the overlap is < t.
    Pixel recall weights recalled planes by their pixel counts.

    Returns (recall_pixel, recall_plane): dicts threshold (str, 2 decimals) → value.
    """
    gid = np.unique(gt_labels[gt_labels > 0])
    pid = np.unique(pred_labels[pred_labels > 0])
    if gid.size == 0:
        raise InputError("ground truth has no plane pixels")
    g_flat, p_flat = gt_labels.ravel(), pred_labels.ravel()
    diff = np.abs(gt_depth.astype(np.float64) - pred_depth.astype(np.float64)).ravel()
    gmap = np.zeros(int(g_flat.max()) + 1, np.int64)
    gmap[gid] = np.arange(len(gid))
    pmap = np.zeros(int(max(p_flat.max(), 0)) + 1, np.int64)
    pmap[pid] = np.arange(len(pid))
    both = (g_flat > 0) & (p_flat > 0)
    inter = np.zeros((len(gid), max(len(pid), 1)))
    dsum = np.zeros_like(inter)
    gi, pi = gmap[g_flat[both]], pmap[p_flat[both]]
    np.add.at(inter, (gi, pi), 1.0)
    np.add.at(dsum, (gi, pi), diff[both])
    area_g = np.bincount(gmap[g_flat[g_flat > 0]], minlength=len(gid)).astype(np.float64)
    area_p = np.bincount(pmap[p_flat[p_flat > 0]], minlength=max(len(pid), 1)).astype(np.float64)
    iou = inter / np.maximum(area_g[:, None] + area_p[None, :] - inter, 1)
    mean_diff = np.where(inter > 0, dsum / np.maximum(inter, 1), np.inf)
    rpix, rpl = {}, {}
    for t in thresholds:
        ok = ((iou > iou_threshold) & (mean_diff < t)).any(axis=1) if len(pid) else \
            np.zeros(len(gid), bool)
        rpl[f"{t:.2f}"] = float(ok.mean())
        rpix[f"{t:.2f}"] = float(area_g[ok].sum() / area_g.sum())
    return rpix, rpl
