"""Bundles as training samples: resized to the training size, held in memory,
augmented in ways that respect the sphere (a random yaw is a circular shift of
the columns with the normals rotated about y; a mirror flips the columns and
the normals' x; colour jitter, blur and noise touch only the colours)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from popup_cli.errors import InputError

__all__ = ["load_folder", "input_tensor", "augment", "split_names", "layout_targets"]


def split_names(names, val_count):
    """Deterministic split: the last ``val_count`` names (sorted) are held out."""
    names = sorted(names)
    if val_count >= len(names):
        raise InputError(f"need more than {val_count} bundles to hold {val_count} out, "
                         f"found {len(names)}")
    return names[:-val_count] if val_count else names, names[-val_count:] if val_count else []


def load_folder(folder, size, names=None, layout_rooms=""):
    """Arrays (uint8 rgb, float32 depth, normals, boundary; the per-column layout
    targets, :func:`layout_targets`), stacked, at ``size``. layout_rooms : "" (every
    scene with a floor plan gives layout targets) or comma-separated ``popup synth
    --rooms`` kinds: only scenes made with one of them do (the others' targets NaN)."""
    from popup_cli.bundle import read_bundle
    from popup_cli.maps import resize_map

    folder = Path(folder)
    files = [folder / n for n in names] if names is not None else sorted(folder.glob("*.npz"))
    if not files:
        raise InputError(f"no bundles (*.npz) in {folder}")
    out = {"rgb": [], "depth": [], "normals": [], "boundary": [], "layout": []}
    for f in files:
        b = read_bundle(f)
        b.require("rgb", "depth", "normals", "boundary", stage="train")
        out["rgb"].append(resize_map(b["rgb"], size, kind="linear"))
        out["depth"].append(resize_map(b["depth"], size, kind="nearest"))
        out["normals"].append(resize_map(b["normals"], size, kind="normals"))
        out["boundary"].append(resize_map(b["boundary"], size, kind="linear"))
        kinds = [k for k in layout_rooms.split(",") if k]
        rooms = (b.meta.get("synth") or {}).get("rooms")
        out["layout"].append(layout_targets(b.meta, size[1]) if not kinds or rooms in kinds
                             else np.full((2, size[1]), np.nan, np.float32))
    return {k: np.stack(v) for k, v in out.items()}


def layout_targets(meta, w):
    """(2, W) float32: per column, the latitude (radians) at which the room shell's
    walls meet its floor (row 0, below the horizon) and its ceiling (row 1), walls
    continued behind furniture and across doorways: the network's ``layout`` output
    (DESIGN §4). From a ``popup synth`` bundle's meta (its floor plan around the
    camera, the camera's height, a flat ceiling's height); NaN where not known (no
    synth meta, a tilted camera, a ceiling that is not flat: its row only)."""
    out = np.full((2, w), np.nan, np.float32)
    s = meta.get("synth") or {}
    plan, cam = s.get("floor_plan"), s.get("camera_height")
    if plan is None or not cam or s.get("rotation") is not None:
        return out
    from popup_cli.layout import _reach
    r = _reach(np.asarray(plan, float), w)  # to the walls along each column's centre
    ok = np.isfinite(r) & (r > 0)
    out[0, ok] = -np.arctan2(float(cam), r[ok])
    if s.get("ceiling") == "flat" and s.get("ceiling_y"):
        out[1, ok] = np.arctan2(float(s["ceiling_y"]), r[ok])
    return out


def input_tensor(rgb, mode="latlon"):
    """(N, H, W, 3) uint8 → (N, C, H, W) float32 for a ``--channels`` mode
    (:func:`popup_cli.contract.encode_input`, the encoding ``predict`` uses)."""
    from popup_cli.contract import channels_for, encode_input
    return encode_input(rgb, channels_for(mode))


def augment(batch, rng):
    """A randomly augmented copy of a batch dict (rgb, depth, normals, boundary and
    the per-column layout targets, whose columns turn and flip with the image's)."""
    import cv2
    out = {k: v.copy() for k, v in batch.items()}
    n, h, w = out["depth"].shape
    for i in range(n):
        k = int(rng.integers(w))
        if k:
            delta = 2 * np.pi * k / w
            for key in out:
                out[key][i] = np.roll(out[key][i], k, axis=1)
            nx, nz = out["normals"][i][..., 0].copy(), out["normals"][i][..., 2].copy()
            c, s = np.cos(delta), np.sin(delta)
            out["normals"][i][..., 0] = nx * c - nz * s
            out["normals"][i][..., 2] = nx * s + nz * c
        if rng.random() < 0.5:
            for key in out:
                out[key][i] = out[key][i][:, ::-1]
            out["normals"][i][..., 0] *= -1
        img = out["rgb"][i].astype(np.float32) / 255
        img = (img - 0.5) * rng.uniform(0.8, 1.2) + 0.5 + rng.uniform(-0.08, 0.08)
        img = img * rng.uniform(0.9, 1.1, 3)
        if rng.random() < 0.3:
            img = cv2.GaussianBlur(img, (0, 0), rng.uniform(0.3, 1.0))
        img = img + rng.uniform(0, 0.03) * rng.standard_normal(img.shape)
        out["rgb"][i] = (np.clip(img, 0, 1) * 255 + 0.5).astype(np.uint8)
    return out
