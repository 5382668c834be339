"""Score predicted bundles against ground-truth bundles (``popup eval``).

:func:`pair_bundles` matches files; :func:`evaluate` computes the figures of
:mod:`popup_cli.metrics` with the paper's protocol: pixels with GT depth in
(0, T_depth], T_depth = mean + 4.375·std of the GT depths given (or fixed),
median scaling per image (optional), pixels pooled across images.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from popup_cli import metrics as M
from popup_cli.errors import InputError

__all__ = ["pair_bundles", "evaluate", "flatten"]


def _bundles(path):
    p = Path(path)
    if p.is_dir():
        files = sorted(p.rglob("*.npz"))
        if not files:
            raise InputError(f"no bundles (*.npz) in {p}")
        return {str(f.relative_to(p)): f for f in files}
    if not p.exists():
        raise InputError(f"no such file or folder: {p}")
    return {p.name: p}


def pair_bundles(pred, gt):
    """[(name, pred path, gt path)] matched by file name (relative path in
    folders). A single file on both sides is one pair whatever the names.
    Names on one side only are an error that lists them."""
    ps, gs = _bundles(pred), _bundles(gt)
    if len(ps) == 1 and len(gs) == 1 and not Path(pred).is_dir() and not Path(gt).is_dir():
        (pn, pp), (_, gp) = next(iter(ps.items())), next(iter(gs.items()))
        return [(pn, pp, gp)]
    only_p, only_g = sorted(set(ps) - set(gs)), sorted(set(gs) - set(ps))
    if not set(ps) & set(gs):
        raise InputError(f"no bundle names in common between {pred} and {gt}")
    if only_p or only_g:
        parts = []
        if only_p:
            parts.append(f"only in predictions: {', '.join(only_p[:10])}"
                         + (" …" if len(only_p) > 10 else ""))
        if only_g:
            parts.append(f"only in ground truth: {', '.join(only_g[:10])}"
                         + (" …" if len(only_g) > 10 else ""))
        raise InputError("unmatched bundles: " + "; ".join(parts))
    return [(n, ps[n], gs[n]) for n in sorted(ps)]


def evaluate(pairs, *, max_depth=None, median_scaling=True, use="depth", derived=False,
             load=None):
    """Figures for ``pairs`` of (name, pred bundle, gt bundle) — bundles or
    paths (``load`` reads a path; default :func:`popup_cli.bundle.read_bundle`).

    max_depth : T_depth in metres, or None for the paper's rule over the GT.
    median_scaling : scale each prediction by median(gt)/median(pred).
    use : ``"depth"`` or ``"plane_depth"`` (the popped-up depth) for the depth table.
    derived : also score normals derived from the predicted depth (``normals_derived``).

    Returns dict with ``depth``, ``normals``, (``normals_derived``), (``planes``),
    ``per_image`` and ``protocol``.
    """
    from popup_cli.bundle import read_bundle

    load = load or read_bundle
    if use not in ("depth", "plane_depth"):
        raise InputError(f"use must be 'depth' or 'plane_depth', got {use!r}")
    items = []
    for name, p, g in pairs:
        pb = load(p) if not hasattr(p, "arrays") else p
        gb = load(g) if not hasattr(g, "arrays") else g
        if "depth" not in gb:
            raise InputError(f"{name}: the ground truth has no 'depth'")
        if use not in pb:
            raise InputError(f"{name}: the prediction has no {use!r}")
        if pb.shape != gb.shape:
            raise InputError(f"{name}: prediction is {pb.shape[0]}x{pb.shape[1]} but ground "
                             f"truth is {gb.shape[0]}x{gb.shape[1]}")
        items.append((name, pb, gb))
    if not items:
        raise InputError("nothing to evaluate")
    t_depth = M.max_depth_rule([g["depth"] for _, _, g in items]) if max_depth is None \
        else float(max_depth)
    total, angles, angles_d = M.DepthSums(), [], []
    plane_rows, per_image = [], []
    for name, pb, gb in items:
        gt = gb["depth"]
        mask = (gt > 0) & (gt <= t_depth)
        pred = pb[use].astype(np.float64)
        scale = M.median_scale(pred, gt, mask & (pred > 0)) if median_scaling else 1.0
        pred = pred * scale
        sums = M.depth_sums(pred, gt, mask)
        total += sums
        row = {"name": name, "scale": scale, "depth": M.finish_depth(sums)}
        if "normals" in pb and "normals" in gb:
            a = M.normal_angles(pb["normals"], gb["normals"], mask)
            angles.append(a)
            row["normals"] = M.finish_normals(a)
        if derived and "normals" in gb:
            from popup_cli.derive import normals_from_depth
            nd = normals_from_depth(pb["depth"], method="image")
            a = M.normal_angles(nd, gb["normals"], mask)
            angles_d.append(a)
            row["normals_derived"] = M.finish_normals(a)
        if "labels" in pb and "labels" in gb and (gb["labels"] > 0).any():
            seg = M.segmentation_metrics(gb["labels"], pb["labels"])
            pd = pb["plane_depth"] if "plane_depth" in pb else pb["depth"]
            rpix, rpl = M.plane_recall(gb["labels"], pb["labels"], gt, pd * scale)
            planes = {**seg, "recall_pixel": rpix, "recall_plane": rpl,
                      "n_planes_gt": int(len(np.unique(gb["labels"][gb["labels"] > 0]))),
                      "n_planes_pred": int(len(np.unique(pb["labels"][pb["labels"] > 0])))}
            plane_rows.append(planes)
            row["planes"] = planes
        per_image.append(row)
    out = {"depth": M.finish_depth(total)}
    if angles:
        out["normals"] = M.finish_normals(np.concatenate(angles))
    if derived and angles_d:
        out["normals_derived"] = M.finish_normals(np.concatenate(angles_d))
    if plane_rows:
        out["planes"] = _mean_planes(plane_rows)
    out["per_image"] = per_image
    out["protocol"] = {"max_depth_m": t_depth, "median_scaling": median_scaling, "use": use,
                       "n_images": len(items)}
    return out


def _mean_planes(rows):
    out = {}
    for key in M.PLANE_KEYS:
        vals = [r[key] for r in rows]
        if isinstance(vals[0], dict):
            out[key] = {t: float(np.mean([v[t] for v in vals])) for t in vals[0]}
        else:
            out[key] = float(np.mean(vals))
    return out


def flatten(row, prefix=""):
    """A nested dict as flat ``a.b.c`` keys (for CSV)."""
    flat = {}
    for k, v in row.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            flat.update(flatten(v, key + "."))
        else:
            flat[key] = v
    return flat
