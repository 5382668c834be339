"""Run a plane-aware network (ONNX, DESIGN §4) on a panorama with ONNX Runtime.

The model's ``metadata_props`` hold its contract (``popup_contract``): input
channels and their normalisation, stride, training size, output names. Any
model exported by ``popup export-onnx`` — or a user's own with that metadata —
runs with no code change.
"""

from __future__ import annotations

import hashlib
import json
import os
from functools import lru_cache
from pathlib import Path

import numpy as np

from popup_cli import constants
from popup_cli.errors import InputError, MissingDependencyError

__all__ = ["Model", "load_model", "predict_maps", "default_sizes", "normals_source",
           "default_model_path",
           "predict_bundle"]

DEFAULT_MODEL = "popup-small.onnx"


def default_model_path():
    """The model ``predict`` runs by default: ``$POPUP_MODEL``, else the one shipped
    inside the package (``popup_cli/models/popup-small.onnx``, package data)."""
    env = os.environ.get("POPUP_MODEL")
    if env:
        return Path(env)
    from importlib.resources import files

    return Path(str(files("popup_cli") / "models" / DEFAULT_MODEL))


class Model:
    """An ONNX Runtime session and the contract read from its metadata."""

    def __init__(self, path, threads=None):
        try:
            import onnxruntime as ort
        except ImportError:
            raise MissingDependencyError("popup predict needs onnxruntime: "
                                         "pip install onnxruntime") from None
        path = Path(path)
        if not path.exists():
            raise InputError(f"no such model: {path}")
        data = path.read_bytes()
        self.sha256 = hashlib.sha256(data).hexdigest()
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads or (os.cpu_count() or 1)
        opts.inter_op_num_threads = 1
        opts.log_severity_level = 4  # popup reports failures itself, in one line
        ort.set_default_logger_severity(4)
        try:
            self.session = ort.InferenceSession(data, opts, providers=["CPUExecutionProvider"])
        except Exception as exc:  # onnxruntime raises its own exception types
            msg = str(exc).splitlines()[0][:160]
            raise InputError(f"{path}: not a loadable ONNX model ({msg})") from None
        from popup_cli.contract import CONTRACT_KEY
        meta = self.session.get_modelmeta().custom_metadata_map
        if CONTRACT_KEY not in meta:
            raise InputError(f"{path}: the model states no popup contract in its metadata "
                             f"(metadata_props 'popup_contract'; see DESIGN.md §4)")
        try:
            self.contract = json.loads(meta[CONTRACT_KEY])
        except json.JSONDecodeError:
            raise InputError(f"{path}: its 'popup_contract' metadata is not JSON") from None
        if not isinstance(self.contract, dict):
            raise InputError(f"{path}: its 'popup_contract' metadata is not a JSON object "
                             f"(DESIGN.md §4)")
        from popup_cli.bundle import is_number

        def count(v, top=65536):  # a positive integer (not a bool) up to top
            return isinstance(v, int) and is_number(v, 1) and v <= top

        def strings(v):
            return isinstance(v, list) and all(isinstance(s, str) for s in v)
        for key, ok, what in (
                ("name", lambda v: isinstance(v, str), "a string"),
                ("input", lambda v: isinstance(v, str), "a string"),
                ("n_channels", lambda v: count(v, 64), "an integer from 1 to 64"),
                ("channels", strings, "a list of strings"),
                ("outputs", strings, "a list of strings"),
                ("normals_frame", lambda v: isinstance(v, str), "a string"),
                ("stride", lambda v: count(v, 4096), "an integer from 1 to 4096"),
                ("train_size", lambda v: isinstance(v, list) and len(v) == 2 and
                 all(count(x, 16384) for x in v), "[H, W], two integers from 1 to 16384")):
            if key in self.contract and not ok(self.contract[key]):  # (null too)
                raise InputError(f"{path}: its popup_contract's {key!r} must be {what} "
                                 f"(DESIGN.md §4)")
        self.path = path
        self.name = self.contract.get("name", path.stem)
        self._check()

    def _check(self):
        c = self.contract
        inputs = self.session.get_inputs()
        if len(inputs) != 1 or inputs[0].name != c.get("input", "image"):
            raise InputError(f"{self.path}: expected one input named "
                             f"{c.get('input', 'image')!r}, the model has "
                             f"{[i.name for i in inputs]}")
        shape = inputs[0].shape
        if len(shape) != 4 or (isinstance(shape[1], int) and shape[1] != c.get("n_channels")):
            raise InputError(f"{self.path}: input shape {shape} does not fit the contract's "
                             f"{c.get('n_channels')} channels (N, C, H, W)")
        outs = [o.name for o in self.session.get_outputs()]
        # a further output popup knows (DESIGN §4): the room shell per column
        self.has_layout = "layout" in outs and "layout" in c.get("outputs", [])
        missing = [o for o in ("depth", "normals", "boundary") if o not in outs]
        if missing:
            raise InputError(f"{self.path}: the model has no output(s) {missing}; it has {outs}")
        unknown = set(c.get("channels", [])) - {"R", "G", "B", "lat", "lon"}
        if unknown or c.get("channels", [])[:3] != ["R", "G", "B"]:
            raise InputError(f"{self.path}: unsupported input channels {c.get('channels')}")

    def run(self, rgb):
        """Raw outputs (depth, normals, boundary) for an (H, W, 3) uint8 image at the
        model's run size."""
        out = self.run_all(rgb)
        return out["depth"], out["normals"], out["boundary"]

    def run_all(self, rgb):
        """Every output popup knows, as a dict: ``depth``, ``normals`` (camera frame),
        ``boundary`` and, when the model has it, ``layout`` ((2, W) latitudes in radians:
        per column where the walls meet the floor, row 0, and the ceiling, row 1)."""
        from popup_cli.contract import encode_input, normals_to_camera
        from popup_cli.sphere import equirect_lonlat
        h, w = rgb.shape[:2]
        x = encode_input(rgb, self.contract["channels"])
        names = ["depth", "normals", "boundary"] + (["layout"] if self.has_layout else [])
        try:
            got = self.session.run(names, {self.contract.get("input", "image"): x})
        except Exception as exc:  # onnxruntime's own error types (e.g. too small an input)
            msg = str(exc).splitlines()[0].split("Status Message:")[-1].strip()[:160]
            raise InputError(f"the model cannot run at {h}x{w} ({msg}); try a larger "
                             f"--run-size") from None
        out = dict(zip(names, got))
        out["normals"] = normals_to_camera(out["normals"][0].transpose(1, 2, 0), self.contract,
                                           equirect_lonlat(h, w)[0])
        out["depth"], out["boundary"] = out["depth"][0, 0], out["boundary"][0, 0]
        if "layout" in out:
            out["layout"] = out["layout"][0].astype(np.float64)
        return out


@lru_cache(maxsize=2)
def load_model(path=None, threads=None):
    """A cached :class:`Model` (the shipped one by default).

    Parameters
    ----------
    path : str or os.PathLike or None, optional
        The ONNX model; None: :func:`default_model_path` (``$POPUP_MODEL``, else
        the model shipped in the package).
    threads : int or None, optional
        ONNX Runtime's intra-op threads; None: one per CPU.

    Returns
    -------
    Model
        The session and its contract. The last two (path, threads) asked for are
        cached: the same arguments give the same object.

    Raises
    ------
    MissingDependencyError
        When onnxruntime is not installed.
    InputError
        When the file is missing, is not a loadable ONNX model, or states no
        valid popup contract (DESIGN.md §4).
    """
    return Model(path or default_model_path(), threads)


MIN_WORKING_H = 256  # the geometry stages and meshes work at ≥ 256×512 by default


def default_sizes(model):
    """(working size, run size) when none is given: the network runs at its
    training size (a network run at another scale is much worse: held-out AbsRel
    0.40 at 2× against 0.11 at its own size, MODEL_CARD.md), and its maps are
    resampled to a working size of at least 256×512."""
    th, tw = model.contract.get("train_size", (MIN_WORKING_H, 2 * MIN_WORKING_H))
    h = max(int(th), MIN_WORKING_H)
    return (h, 2 * h), (int(th), int(tw))


NORMAL_SOURCES = ("auto", "network", "depth")


def normals_source(model, normals="auto"):
    """``"network"`` or ``"depth"``: where a bundle's normals come from.

    ``auto`` takes the network's own normals when the model sees longitude or
    gives its normals in each pixel's local frame (contract ``normals_frame``
    ``local``), and normals derived from its depth otherwise: a network without a
    longitude input and with camera-frame normals
    is equivariant to yaw, so it cannot put a wall's normal in the camera frame
    (held-out: walls wrong, mean 28.7° against 22.8° derived; plane pixel recall
    at 0.3 m 0.60 against 0.74 with derived normals, MODEL_CARD.md).
    """
    if normals not in NORMAL_SOURCES:
        raise InputError(f"normals must be one of {', '.join(NORMAL_SOURCES)}, got {normals!r}")
    if normals == "auto":
        local = model.contract.get("normals_frame", "camera") == "local"
        return "network" if local or "lon" in model.contract.get("channels", []) else "depth"
    return normals


def check_sizes(model, size=None, run_size=None):
    """The working and network sizes ((H, W), (H, W)) for ``model``, defaults
    filled in; InputError when the network cannot run at ``run_size``."""
    stride = int(model.contract.get("stride", 1))
    work0, run0 = default_sizes(model)
    size = tuple(size or work0)
    run_size = tuple(run_size or run0)
    if run_size[0] % stride or run_size[1] != 2 * run_size[0]:
        raise InputError(f"the network runs at HxW with W = 2H and H divisible by {stride}, "
                         f"got {run_size[0]}x{run_size[1]}")
    return size, run_size


def predict_maps(model, rgb, *, size=None, run_size=None, normals="network", views=None):
    """depth, normals, boundary at ``size`` (H, W) from an (H, W, 3) uint8
    panorama of any 2:1 size. The network runs at ``run_size`` (H divisible by
    the model's stride, W = 2H) and its maps are resampled to ``size``; the
    defaults are :func:`default_sizes` (run at the model's training size).
    normals : ``"network"`` (the network's), ``"depth"`` (derived from its depth
    at ``run_size`` by :func:`popup_cli.derive.derive`, then resampled) or ``"auto"``
    (:func:`normals_source`). views : the network's views averaged
    (:func:`run_views`; default :data:`VIEWS`)."""
    out = _predict(model, rgb, size=size, run_size=run_size, normals=normals, views=views)
    return out["depth"], out["normals"], out["boundary"]


VIEWS = constants.VIEWS  # the network sees the panorama this many ways (see run_views)


def check_views(views, name="views"):
    """``views`` (None: :data:`VIEWS`) if it is 1, 2 or 4, else an InputError naming
    the option (``name``)."""
    views = VIEWS if views is None else views
    if views not in (1, 2, 4):
        raise InputError(f"{name} must be 1, 2 or 4, got {views}")
    return views


def run_views(model, img, views=None):
    """The network's raw outputs (:meth:`Model.run_all`) averaged over ``views`` ways of
    seeing one panorama that show the same room exactly: 1, as it is; 2, and mirrored
    (the columns reversed: longitude −lon; normals' x negated back); 4, and both turned
    half round (the columns rolled by W/2: longitude + 180°; normals' x and z negated
    back). Depth, boundary and the layout's latitudes are averaged, normals averaged
    and renormalised. A network trained with mirrors and yaw shifts (popup train's
    augmentation) errs differently on each: the mean is a cheap ensemble."""
    views = check_views(views)
    w = img.shape[1]
    acc = None
    # one view per run: batching them is no faster on a CPU and holds the network's
    # activations for every view at once (a 1024x2048 run: 2.4 GB per view)
    for k in range(views):
        flip, turn = k % 2 == 1, k >= 2
        x = img[:, ::-1] if flip else img
        x = np.roll(x, w // 2, axis=1) if turn else x
        out = model.run_all(np.ascontiguousarray(x))
        sign = np.array([-1.0 if flip != turn else 1.0, 1.0, -1.0 if turn else 1.0])

        def back(a):  # the view's columns back to the panorama's
            a = np.roll(a, -(w // 2), axis=-1) if turn else a
            return a[..., ::-1] if flip else a
        nrm = np.moveaxis(back(np.moveaxis(out["normals"].astype(np.float64), -1, 0)), 0, -1)
        got = {"depth": back(out["depth"]).astype(np.float64),
               "boundary": back(out["boundary"]).astype(np.float64), "normals": nrm * sign}
        if "layout" in out:
            got["layout"] = back(out["layout"])
        acc = got if acc is None else {key: acc[key] + got[key] for key in acc}
    acc = {key: v / views for key, v in acc.items()}
    n = acc["normals"]
    acc["normals"] = (n / np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-9)
                      ).astype(np.float32)
    acc["depth"] = acc["depth"].astype(np.float32)
    acc["boundary"] = acc["boundary"].astype(np.float32)
    return acc


def _predict(model, rgb, *, size=None, run_size=None, normals="network", views=None):
    """:func:`predict_maps` as a dict, with the model's ``layout`` (per column, at the
    working width) when it has one."""
    from popup_cli.maps import orient_normals, resize_map
    source = normals_source(model, normals)
    size, run_size = check_sizes(model, size, run_size)
    img = resize_map(rgb, run_size, kind="linear")
    raw = run_views(model, img, views)
    depth, normals, boundary = raw["depth"], raw["normals"], raw["boundary"]
    depth = np.maximum(depth, 1e-3).astype(np.float32)
    if source == "depth":  # derived at the network's own size, then resampled: smoother
        from popup_cli.derive import derive  # than deriving from the upsampled depth
        normals = derive(depth).normals
    depth = resize_map(depth, size, kind="linear")
    normals = resize_map(normals.astype(np.float32), size, kind="normals")
    normals, _ = orient_normals(normals)
    boundary = np.maximum(resize_map(boundary.astype(np.float32), size, kind="linear"), 0)
    out = {"depth": depth, "normals": normals, "boundary": boundary}
    if "layout" in raw:
        out["layout"] = resample_columns(raw["layout"], size[1])
    return out


BOUNDARY_MAX_COLUMNS = 65536  # a bundle's per-column room boundary holds at most this many


def layout_boundary(meta):
    """The network's per-column room boundary of a bundle's ``meta``
    (``meta["layout_boundary"]``: ``floor_lat`` and, optionally, ``ceiling_lat``, lists of
    latitudes in radians, one per column; NaN where a column has none), checked: the same
    dict with both as lists of floats (``ceiling_lat`` None when absent), or None when
    the bundle has none. Raises
    InputError when it is anything else (a bundle is data, not trusted).

    >>> layout_boundary({"layout_boundary": {"floor_lat": [-0.5, -0.4], "model": "m"}})
    {'floor_lat': [-0.5, -0.4], 'model': 'm', 'ceiling_lat': None}
    """
    shell = meta.get("layout_boundary")
    if shell is None:
        return None

    from popup_cli.bundle import is_number

    def lat(x):  # a latitude within ±π/2, or NaN (a column without one)
        return is_number(x, -np.pi / 2) and x <= np.pi / 2 or isinstance(x, float) and x != x

    def lats(v):
        return isinstance(v, list) and 2 <= len(v) <= BOUNDARY_MAX_COLUMNS and \
            all(lat(x) for x in v)
    floor = shell.get("floor_lat") if isinstance(shell, dict) else None
    ceiling = shell.get("ceiling_lat") if isinstance(shell, dict) else None
    if not lats(floor) or not (ceiling is None or lats(ceiling) and len(ceiling) == len(floor)):
        raise InputError('the bundle\'s meta "layout_boundary" is not {"floor_lat": [...], '
                         '"ceiling_lat": [...]}: per column a latitude in radians, within '
                         f'±π/2, 2 to {BOUNDARY_MAX_COLUMNS} columns, both of one length')
    return {**shell, "floor_lat": [float(x) for x in floor],
            "ceiling_lat": None if ceiling is None else [float(x) for x in ceiling]}


def resample_columns(values, w):
    """(K, w0) per-column values (column centres) at ``w`` columns: linear, wrapping."""
    values = np.asarray(values, np.float64)
    w0 = values.shape[-1]
    x0, x = (np.arange(w0) + 0.5) / w0, (np.arange(w) + 0.5) / w
    return np.stack([np.interp(x, x0, v, period=1.0) for v in values])


def predict_bundle(image_path, *, model=None, size=None, run_size=None, normals="auto",
                   align=True, warn=None, return_photo=False, views=None):
    """A scene bundle (rgb, depth, normals, boundary) predicted from an image file.

    Parameters
    ----------
    image_path : str or os.PathLike
        An equirectangular (W = 2H) colour panorama, read by
        :func:`popup_cli.maps.read_image_rgb`.
    model : Model or None, optional
        The network; None: :func:`load_model` (the shipped model).
    size : (H, W) tuple of int or None, optional
        The bundle's working size (W = 2H); None: :func:`default_sizes` (the
        model's training height, at least 256).
    run_size : (H, W) tuple of int or None, optional
        The size the network runs at (H divisible by the model's stride, W = 2H);
        None: the model's training size.
    normals : {"auto", "network", "depth"}, optional
        Where the normals come from: the network's, derived from its depth
        (:func:`popup_cli.derive.derive` at ``run_size``), or ``"auto"``
        (:func:`normals_source`).
    align : bool, optional
        Level the panorama first (:func:`popup_cli.align.align_panorama`, at
        the image's full resolution) so the network sees it upright; the bundle
        is then in the aligned frame with ``meta["align"]`` (DESIGN.md §7).
    warn : callable or None, optional
        Taking one line (str), told when the alignment was not possible.
    views : {1, 2, 4} or None, optional
        Ways the network sees the panorama, averaged (:func:`run_views`); None:
        :data:`VIEWS` (2: as it is and mirrored).
    return_photo : bool, optional
        Also return the photo at its full resolution, in the bundle's
        frame (aligned when the bundle is), e.g. to texture the mesh without
        reading and rotating it again: ``(bundle, photo)``.

    Returns
    -------
    bundle : popup_cli.bundle.Bundle
        Validated, at ``size``: ``rgb`` (H, W, 3) uint8, ``depth`` (H, W) float32
        (metres, range along the ray, at least 1 mm), ``normals`` (H, W, 3)
        float32 (unit, facing the camera), ``boundary`` (H, W) float32 (≥ 0,
        1/m); ``meta["model"]`` (name, sha256, file, run size, normals source)
        and the ``predict`` stage.
    photo : (H0, W0, 3) uint8
        Only with ``return_photo``: the image at its own resolution, in the
        bundle's frame.

    Raises
    ------
    InputError
        When the image, the model or the sizes are not usable.
    MissingDependencyError
        When onnxruntime is not installed (loading the default model).
    """
    from popup_cli.bundle import Bundle, new_meta
    from popup_cli.maps import read_image_rgb, resize_map

    model = model or load_model()
    check_sizes(model, size, run_size)  # bad usage is said before any work
    views = check_views(views)
    from popup_cli.align import MIN_HEIGHT, align_panorama, photo_segments

    rgb = read_image_rgb(image_path)
    info = None
    if align:
        rgb, _, info = align_panorama(rgb)
        # a thumbnail too small to align is not worth a warning; a real photo is
        if not info.aligned and warn is not None and rgb.shape[0] >= MIN_HEIGHT:
            warn(f"{Path(image_path).name}: not aligned ({info.reason}); left as it is")
    source = normals_source(model, normals)
    maps = _predict(model, rgb, size=size, run_size=run_size, normals=source, views=views)
    depth, nrm, boundary = maps["depth"], maps["normals"], maps["boundary"]
    work = depth.shape
    meta = new_meta(Path(image_path).name)
    run = tuple(run_size or default_sizes(model)[1])
    meta["model"] = {"name": model.name, "sha256": model.sha256, "file": model.path.name,
                     "run_size": list(run), "normals": source, "views": views}
    if info is not None and info.aligned:
        meta["align"] = info.meta()
    # the photo's line segments in the bundle's frame, for popup layout's edges (the
    # alignment's, turned, when it searched the photo)
    segments = photo_segments(rgb, work[1], None if info is None or info.segments is None
                              else info.segments @ info.rotation.T)
    if segments is not None:
        meta["segments"] = segments
    if "layout" in maps:  # the network's room shell per column, in the bundle's frame
        meta["layout_boundary"] = {
            "floor_lat": [round(float(v), 5) for v in maps["layout"][0]],
            "ceiling_lat": [round(float(v), 5) for v in maps["layout"][1]],
            "model": model.name}
    bundle = Bundle({"rgb": resize_map(rgb, work, kind="linear"), "depth": depth,
                   "normals": nrm, "boundary": boundary}, meta).validated()
    bundle.add_stage("predict", {"model": model.name, "sha256": model.sha256,
                                 "size": list(bundle.shape), "run_size": list(run),
                                 "normals": source, "align": bool(align), "views": views})
    return (bundle, rgb) if return_photo else bundle
