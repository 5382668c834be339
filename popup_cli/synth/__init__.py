"""Synthetic indoor panoramas with exact ground truth (``popup synth``).

:func:`synth_scene` makes one scene bundle from a seed: a random room
(:mod:`popup_cli.synth.layout`), ray-cast with Open3D and shaded
(:mod:`popup_cli.synth.render`), with the boundary map derived from the exact
depth by :func:`popup_cli.derive.derive`, as for any real dataset.
:func:`synth_many` writes scenes to a folder, in parallel, reproducibly.
"""

from __future__ import annotations

import numpy as np

from popup_cli.bundle import Bundle, new_meta

__all__ = ["synth_scene", "synth_many", "scene_preview"]

MAX_TRIES = 20


def synth_scene(seed, index=0, *, size=(256, 512), rotation=None, rooms="home",
                furnish="sparse"):
    """Scene ``index`` of the set made with ``seed``: a validated Bundle with
    rgb, depth, normals, boundary, labels (plane ids; 0 on curved surfaces) and
    planes (K, 4). The same (seed, index, size) always gives the same arrays.

    rotation : optional (3, 3) R of DESIGN.md §7: the scene as a tilted camera
        sees it (rendered so, not resampled); normals and planes in that camera's
        frame, ``meta["synth"]["rotation"]`` records R (aligned = R · camera).
    rooms : ``"home"`` (sizes of real homes' rooms, the default) or ``"large"`` (popup
        synth's earlier default, on which popup-small v2 was trained); see
        :data:`popup_cli.synth.layout.ROOM_SIZES`.
    furnish : ``"sparse"`` (the default: 2-8 pieces of furniture) or ``"full"`` (6-14,
        pictures and a TV on the walls, a rug, fewer random colours;
        :func:`popup_cli.synth.layout.random_scene`); recorded in ``meta["synth"]``
        when full."""
    from popup_cli.derive import derive
    from popup_cli.synth.layout import check_furnish, check_rooms, random_scene
    from popup_cli.synth.render import OpenSceneError, cast_scene, shade

    check_rooms(rooms)
    check_furnish(furnish)
    h, w = size
    for attempt in range(MAX_TRIES):
        rng = np.random.default_rng([int(seed), int(index), attempt])
        scene = random_scene(rng, rooms, furnish)
        try:
            geo = cast_scene(scene, h, w, rotation)
        except OpenSceneError:
            continue
        break
    else:  # pragma: no cover - the generator closes its rooms
        raise RuntimeError(f"could not make a closed room for seed {seed}, index {index}")
    rgb = shade(scene, geo, rng)
    surf, planar = geo["surface"], geo["planar"]
    ids = np.unique(surf[planar])
    table = np.zeros(len(scene.surfaces), np.int32)
    table[ids] = np.arange(1, len(ids) + 1)
    labels = np.where(planar, table[surf], 0).astype(np.int32)
    planes = []
    for i in ids:
        n, d = scene.surfaces[i]["n"], scene.surfaces[i]["d"]
        if d < 0:  # face the camera
            n, d = -n, -d
        planes.append(np.r_[n, d])
    planes = np.array(planes, np.float32).reshape(-1, 4)
    normals = geo["normals"]
    if rotation is not None:  # scene frame -> the tilted camera's frame: Rᵀ n
        rot = np.asarray(rotation, np.float64)
        normals = (normals.astype(np.float64) @ rot).astype(np.float32)
        planes[:, :3] = (planes[:, :3].astype(np.float64) @ rot).astype(np.float32)
    der = derive(geo["depth"])
    meta = new_meta(f"synth(seed={seed}, index={index})")
    meta["synth"] = {"seed": int(seed), "index": int(index), "attempt": attempt,
                     "derive": der.params, **scene.meta}
    if furnish != "sparse":
        meta["synth"]["furnish"] = furnish
    if rotation is not None:
        meta["synth"]["rotation"] = np.asarray(rotation, float).round(10).tolist()
    return Bundle({"rgb": rgb, "depth": geo["depth"], "normals": normals,
                   "boundary": der.boundary, "labels": labels, "planes": planes},
                  meta).validated()


def scene_preview(bundle, width=512):
    """A small uint8 RGB sheet: rgb | depth | normals over labels | boundary."""
    import cv2

    from popup_cli.mesh import plane_palette

    rgb = bundle["rgb"]
    h, w = rgb.shape[:2]
    d = bundle["depth"]
    dcol = cv2.applyColorMap((np.clip(d / np.percentile(d, 99), 0, 1) * 255).astype(np.uint8),
                             cv2.COLORMAP_VIRIDIS)[..., ::-1]
    ncol = ((bundle["normals"] + 1) / 2 * 255).astype(np.uint8)
    lab = plane_palette(int(bundle["labels"].max()))[bundle["labels"]]
    b = bundle["boundary"]
    bcol = cv2.applyColorMap((np.clip(b / max(np.percentile(b, 99), 1e-6), 0, 1) * 255)
                             .astype(np.uint8), cv2.COLORMAP_MAGMA)[..., ::-1]
    tiles = [rgb, dcol, (0.5 * ncol + 0.5 * lab).astype(np.uint8), bcol]
    sheet = np.vstack([np.hstack(tiles[:2]), np.hstack(tiles[2:])])
    scale = width * 2 / sheet.shape[1]
    return cv2.resize(sheet, (int(sheet.shape[1] * scale), int(sheet.shape[0] * scale)),
                      interpolation=cv2.INTER_AREA)


def _one(args):
    from pathlib import Path

    from popup_cli.bundle import bundle_to_bytes
    from popup_cli.fileio import atomic_write
    from popup_cli.maps import encode_png

    out_dir, seed, index, size, rooms, furnish = args
    name = f"scene_{index:06d}"
    target = Path(out_dir) / f"{name}.npz"
    if target.exists():
        return name, False
    b = synth_scene(seed, index, size=size, rooms=rooms, furnish=furnish)
    atomic_write(Path(out_dir) / f"{name}.png", encode_png(scene_preview(b)))
    atomic_write(target, bundle_to_bytes(b, compress=True))
    return name, True


def synth_many(out_dir, count, *, seed=0, size=(256, 512), jobs=1, start=0, progress=None,
               rooms="home", furnish="sparse"):
    """Write scenes ``start .. start+count−1`` of ``seed`` to ``out_dir`` as
    ``scene_NNNNNN.npz`` (+ ``.png`` preview), skipping those already there.
    Returns the number written."""
    from pathlib import Path

    Path(out_dir).mkdir(parents=True, exist_ok=True)
    tasks = [(str(out_dir), seed, i, tuple(size), rooms, furnish)
             for i in range(start, start + count)]
    written = 0
    if jobs <= 1:
        results = map(_one, tasks)
        for _, made in results:
            written += made
            if progress:
                progress()
        return written
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    with ctx.Pool(jobs, initializer=_init_worker) as pool:
        for _, made in pool.imap_unordered(_one, tasks):
            written += made
            if progress:
                progress()
    return written


def _init_worker():
    import os
    os.environ.setdefault("OMP_NUM_THREADS", "1")
