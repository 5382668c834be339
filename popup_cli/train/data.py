"""Bundles as training samples: resized to the training size, held in memory,
augmented in ways that respect the sphere (a random yaw is a circular shift of
the columns with the normals rotated about y; a mirror flips the columns and
the normals' x; colour jitter, blur and noise touch only the colours)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from popup_cli.errors import InputError

__all__ = ["load_folder", "input_tensor", "augment", "split_names"]


def split_names(names, val_count):
    """Deterministic split: the last ``val_count`` names (sorted) are held out."""
    names = sorted(names)
    if val_count >= len(names):
        raise InputError(f"need more than {val_count} bundles to hold {val_count} out, "
                         f"found {len(names)}")
    return names[:-val_count] if val_count else names, names[-val_count:] if val_count else []


def load_folder(folder, size, names=None):
    """Arrays (uint8 rgb, float32 depth, normals, boundary), stacked, at ``size``."""
    from popup_cli.bundle import read_bundle
    from popup_cli.maps import resize_map

    folder = Path(folder)
    files = [folder / n for n in names] if names is not None else sorted(folder.glob("*.npz"))
    if not files:
        raise InputError(f"no bundles (*.npz) in {folder}")
    out = {"rgb": [], "depth": [], "normals": [], "boundary": []}
    for f in files:
        b = read_bundle(f)
        b.require("rgb", "depth", "normals", "boundary", stage="train")
        out["rgb"].append(resize_map(b["rgb"], size, kind="linear"))
        out["depth"].append(resize_map(b["depth"], size, kind="nearest"))
        out["normals"].append(resize_map(b["normals"], size, kind="normals"))
        out["boundary"].append(resize_map(b["boundary"], size, kind="linear"))
    return {k: np.stack(v) for k, v in out.items()}


def input_tensor(rgb, mode="latlon"):
    """(N, H, W, 3) uint8 → (N, C, H, W) float32 for a ``--channels`` mode
    (:func:`popup_cli.contract.encode_input`, the encoding ``predict`` uses)."""
    from popup_cli.contract import channels_for, encode_input
    return encode_input(rgb, channels_for(mode))


def augment(batch, rng):
    """A randomly augmented copy of a batch dict (rgb, depth, normals, boundary)."""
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
