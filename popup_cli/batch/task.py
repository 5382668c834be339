"""One panorama → one complete output folder, or nothing.

The folder is built under a temporary name beside its final place and renamed
into place when every file is written, so OUT_DIR never holds a half-finished
result: after Ctrl-C, a kill or a crash a rerun finds either the finished
folder (and skips it) or no folder (and makes it). ``result.json`` inside
records what was made, from which input (size and modification time), and how
long it took; it is what resume checks.

Files of a finished folder:

    bundle.npz    the scene bundle after predict | segment | fit
    room.glb      the popped-up mesh (room.ply too with ``ply=True``)
    planes.json   the planes: normal, distance, area, pixels, fit residual
    layout.json   the room shell of popup layout (DESIGN.md §8), plan.svg its floor
                  plan (both absent, with ``layout_error`` in result.json, when the
                  walls do not close a room; its ``photo_edges``, the share of the
                  walls' view that the photo's lines confirm, goes in result.json and
                  the summary)
    preview.png   the contact sheet of :mod:`popup_cli.preview`
    result.json   status, input, seconds, number of planes, popup version
"""

from __future__ import annotations

import glob
import json
import os
import shutil
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from popup_cli.constants import MIN_AREA, VIEWS

__all__ = ["RunOptions", "process_item", "is_done", "skipped_record", "RESULT_NAME"]

RESULT_NAME = "result.json"
_IN_PROGRESS = set()  # temporary folders this process is filling (for abort_cleanup)
BUNDLE_NAME = "bundle.npz"


@dataclass(frozen=True)
class RunOptions:
    """What ``popup run`` passes to every stage (and records in result.json).

    model : ONNX model path or None (the shipped one); size : (H, W) working
    size or None (the model's); run_size : (H, W) the network runs at or None
    (the model's training size); normals : auto, network or depth
    (:func:`popup_cli.predict.normals_source`); threads : ONNX Runtime threads per worker or
    None (cores / workers); level : icosphere level or None; camera_height :
    metres or None; min_area : fraction of the sphere; ply : also write
    room.ply; preview : write preview.png; photo : put the photograph in the
    preview; seed : RANSAC seed; overwrite : redo finished folders.
    """

    model: str | None = None
    size: tuple | None = None
    run_size: tuple | None = None
    normals: str = "auto"
    views: int = VIEWS  # the network's views averaged (popup_cli.predict.run_views)
    threads: int | None = None
    level: int | None = None
    camera_height: float | None = None
    min_area: float = MIN_AREA
    ply: bool = False
    preview: bool = True
    photo: bool = True
    seed: int = 0
    overwrite: bool = False
    align: bool = True  # level the panorama before the network (DESIGN.md §7)
    texture: bool = True  # room.glb textured with the input photo (else vertex colours)
    onto_shell: float | None = None  # room.glb's pixels this near the layout's shell on it


def _input_stamp(path):
    st = os.stat(path)
    return {"input_bytes": st.st_size, "input_mtime_ns": st.st_mtime_ns}


def is_done(path, folder):
    """The previous result when ``folder`` holds a finished output of ``path``
    (the same input size and modification time), else None."""
    try:
        res = json.loads((Path(folder) / RESULT_NAME).read_text())
        stamp = _input_stamp(path)
    except (OSError, ValueError):
        return None
    if not isinstance(res, dict) or res.get("status") != "ok" or \
            any(res.get(k) != v for k, v in stamp.items()):
        return None  # (a result.json that is not an object is not a finished output)
    return res


def finished_numbers(prev):
    """A finished output's numbers from its result.json (``prev``, a dict), for the
    summary, each of the type the summary gives it or left out (a result.json is data):
    ``n_planes`` an integer ≥ 0 or None, ``seconds`` a number ≥ 0 or 0.0,
    ``photo_edges`` a share in [0, 1] or None."""
    from popup_cli.bundle import is_number
    n, sec, seen = (prev.get(k) for k in ("n_planes", "seconds", "photo_edges"))
    return {"n_planes": n if isinstance(n, int) and is_number(n, 0) else None,
            "seconds": float(sec) if is_number(sec, 0) else 0.0,
            "photo_edges": seen if isinstance(seen, float) and 0 <= seen <= 1 else None}


def skipped_record(path, folder):
    """The record of a panorama whose output is finished already, else None."""
    prev = is_done(path, folder)
    if prev is None:
        return None
    return {"input": str(path), "output": str(folder), "status": "skipped", "error": None,
            **finished_numbers(prev), "seconds": 0.0}


_DASK_THREADS = {}  # Dask worker address -> its thread budget (asked once per process)


def _worker_threads():
    """ONNX Runtime threads for this worker: cores / workers on this machine."""
    env = os.environ.get("POPUP_WORKER_THREADS")
    if env:
        return int(env)
    try:
        from distributed import get_worker
        worker = get_worker()
    except (ImportError, ValueError, AttributeError):
        return os.cpu_count() or 1
    if worker.address not in _DASK_THREADS:
        _DASK_THREADS[worker.address] = _dask_threads(worker)
    return _DASK_THREADS[worker.address]


def _dask_threads(worker):
    """On a Dask worker: this machine's cores shared by the task threads of every
    worker on it (a LocalCluster's or a node's workers share its cores; before, each
    worker took cores / its own threads, and two single-thread workers on two cores
    ran four compute threads: 0.68x of one local job), OpenCV held to the same."""
    cores = os.cpu_count() or 1
    try:
        from distributed import get_client
        from distributed.comm import get_address_host
        host = get_address_host(worker.address)
        slots = sum(v["nthreads"] for v in get_client().scheduler_info()["workers"].values()
                    if v.get("host") == host)
    except (OSError, KeyError, ValueError, RuntimeError, TimeoutError):
        slots = worker.state.nthreads  # the scheduler out of reach: this worker alone
    threads = max(1, cores // max(1, slots))
    import cv2
    cv2.setNumThreads(threads)
    return threads


def abort_cleanup():
    """Remove the temporary folders of unfinished panoramas (a worker being stopped)."""
    for tmp in list(_IN_PROGRESS):
        shutil.rmtree(tmp, ignore_errors=True)
    _IN_PROGRESS.clear()


def _peak_rss_mb():
    import resource
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)


def _write(folder, name, data):
    with open(folder / name, "wb") as fh:
        fh.write(data)


def _build(path, tmp, opts):
    """Run the chain on ``path`` and write every file into ``tmp``. Returns planes."""
    from popup_cli.bundle import bundle_to_bytes
    from popup_cli.fit import fit_bundle
    from popup_cli.mesh import export_glb, export_ply, mesh_bundle
    from popup_cli.predict import load_model, predict_bundle
    from popup_cli.segment import segment_bundle

    threads = opts.threads or _worker_threads()
    model = load_model(opts.model, threads)
    bundle, photo = predict_bundle(path, model=model, size=opts.size, run_size=opts.run_size,
                                   normals=opts.normals, align=opts.align, views=opts.views,
                                   return_photo=True)
    bundle.meta["source"] = Path(path).name
    segment_bundle(bundle, min_area=opts.min_area)
    fit_bundle(bundle, min_area=opts.min_area, camera_height=opts.camera_height,
               rng=opts.seed)
    from popup_cli.errors import PopupError
    from popup_cli.layout import layout_bundle, plan_svg
    try:
        lay = layout_bundle(bundle, camera_height=None)
        bundle.meta.pop("layout_error", None)
    except PopupError as exc:  # no room shell is not a failed panorama
        lay = None
        bundle.meta["layout_error"] = str(exc)
    mesh = mesh_bundle(bundle, level=opts.level,
                       onto_shell=opts.onto_shell if lay is not None else None)
    _write(tmp, BUNDLE_NAME, bundle_to_bytes(bundle, compress=True))
    if opts.texture:
        from popup_cli.mesh import texture_jpeg, with_texture_coords
        _write(tmp, "room.glb", export_glb(with_texture_coords(mesh), texture_jpeg(photo)))
    else:
        _write(tmp, "room.glb", export_glb(mesh))
    if opts.ply:
        _write(tmp, "room.ply", export_ply(mesh))
    from popup_cli.exchange import planes_document
    _write(tmp, "planes.json", (json.dumps(planes_document(bundle), indent=1) + "\n").encode())
    if lay is not None:
        _write(tmp, "layout.json", (json.dumps(lay, indent=1) + "\n").encode())
        _write(tmp, "plan.svg", plan_svg(lay, bundle.meta.get("source") or "").encode())
        # the closed room: walls, floor and ceiling, textured from the photo
        if opts.texture:
            from popup_cli.atlas import textured_shell
            from popup_cli.mesh import texture_jpeg
            shell, atlas = textured_shell(lay, photo, max_side=2048)
            _write(tmp, "shell.glb", export_glb(shell, texture_jpeg(atlas)))
        else:
            from popup_cli.layout import shell_mesh
            _write(tmp, "shell.glb", export_glb(shell_mesh(lay, bundle["rgb"])))
    if opts.preview:
        from popup_cli.preview import preview_png
        _write(tmp, "preview.png", preview_png(bundle, photo=opts.photo, threads=threads))
    return len(bundle["planes"]), model, bundle.meta.get("layout_error"), \
        None if lay is None else lay.get("photo_edges")


def _swap_in(tmp, final):
    """Rename the finished ``tmp`` folder to ``final`` (replacing an old one)."""
    old = None
    if final.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{final.name}.old-", dir=final.parent))
        os.replace(final, old / final.name)
    os.replace(tmp, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def _clear_stale(final):
    """Remove temporary folders that an interrupted run left beside ``final``."""
    for kind in ("tmp", "old"):
        for p in final.parent.glob(f".{glob.escape(final.name)}.{kind}-*"):
            if p.is_dir():
                shutil.rmtree(p, ignore_errors=True)


def process_item(path, folder, opts):
    """Make ``folder`` (absolute or relative to the working directory) from the
    panorama ``path``; never raises for a bad input.

    Returns a record: input, output, status (``ok``, ``skipped`` or
    ``failed``), error (one line or None), seconds, n_planes, peak_rss_mb.
    """
    from popup_cli import __version__
    from popup_cli.errors import PopupError

    t0 = time.perf_counter()
    final = Path(folder)
    if not opts.overwrite:
        rec = skipped_record(path, final)
        if rec is not None:
            return rec
    rec = {"input": str(path), "output": str(final), "status": "failed", "error": None,
           "seconds": 0.0, "n_planes": None, "photo_edges": None}
    tmp = None
    try:
        final.parent.mkdir(parents=True, exist_ok=True)
        _clear_stale(final)
        stamp = _input_stamp(path)
        from popup_cli.fileio import make_temp_folder
        tmp = make_temp_folder(final.parent, f".{final.name}.tmp-")
        _IN_PROGRESS.add(tmp)
        n_planes, model, layout_error, photo_edges = _build(path, tmp, opts)
        seconds = round(time.perf_counter() - t0, 3)
        result = {"status": "ok", "input": str(path), **stamp, "n_planes": n_planes,
                  "layout_error": layout_error, "photo_edges": photo_edges,
                  "seconds": seconds, "model": model.name, "model_sha256": model.sha256,
                  "popup_version": __version__, "options": asdict(opts)}
        _write(tmp, RESULT_NAME, (json.dumps(result, indent=1) + "\n").encode())
        _swap_in(tmp, final)
        _IN_PROGRESS.discard(tmp)
        tmp = None
        rec.update(status="ok", n_planes=n_planes, seconds=seconds, photo_edges=photo_edges)
    except PopupError as exc:
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        if msg.startswith(str(path)):  # the record names the input already
            msg = msg[len(str(path)):].lstrip(": ")
        rec["error"] = msg
    except MemoryError:
        rec["error"] = "out of memory"
    except OSError as exc:
        rec["error"] = f"{exc.strerror or exc}: {exc.filename}" if exc.filename else str(exc)
    except Exception as exc:  # one bad panorama must not stop the others
        rec["error"] = f"internal error: {type(exc).__name__}: {exc}".splitlines()[0]
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
            _IN_PROGRESS.discard(tmp)
    if rec["status"] == "failed":
        rec["seconds"] = round(time.perf_counter() - t0, 3)
    rec["peak_rss_mb"] = _peak_rss_mb()
    return rec
