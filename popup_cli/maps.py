"""Maps from and to other tools: images, depth, normals and boundary maps as
PNG (8/16-bit), JPEG, EXR and ``.npy``.

Readers return arrays in popup's conventions (DESIGN.md §2); writers return
bytes (the caller writes them atomically). EXR goes through OpenCV's OpenEXR
codec, which OpenCV only enables when ``OPENCV_IO_ENABLE_OPENEXR`` is set
before it is imported: this module sets it.
"""

from __future__ import annotations

import io
import os
import threading
from pathlib import Path

from popup_cli.limits import check_pixels, image_header_size, max_pixels  # noqa: E402


def opencv_environment():
    """Set OpenCV's switches (unless the user set them): the OpenEXR codec on, and
    OpenCV's own decoder limit, for the formats whose header popup does not parse,
    at popup's pixel limit. OpenCV reads them once, at import or first use."""
    os.environ.setdefault("OPENCV_IO_ENABLE_OPENEXR", "1")
    os.environ.setdefault("OPENCV_IO_MAX_IMAGE_PIXELS", str(max_pixels()))


opencv_environment()

import cv2  # noqa: E402
import numpy as np  # noqa: E402

try:  # a corrupt file is reported once, by popup, not also by libpng's warnings
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
except AttributeError:  # pragma: no cover - older OpenCV builds
    pass

from popup_cli.errors import InputError  # noqa: E402
from popup_cli.sphere import (check_equirect_shape, equirect_rays, pad_wrap,  # noqa: E402
                              vector_length)

__all__ = ["read_image_rgb", "read_array", "read_depth", "read_normals", "read_boundary",
           "resize_map", "encode_png", "encode_exr", "orient_normals", "parse_size"]

_DECODE_LOCK = threading.Lock()
IMAGE_EXTS = (".png", ".jpg", ".jpeg", ".exr", ".npy", ".tif", ".tiff")


def parse_size(text):
    """``"HxW"`` (W = 2H) → (H, W)."""
    try:
        h, w = (int(v) for v in str(text).lower().split("x"))
    except ValueError:
        raise InputError(f"size must be HxW, e.g. 512x1024, got {text!r}") from None
    check_equirect_shape((h, w), "size")
    check_pixels(h, w, "size")
    return h, w


def read_array(path):
    """Read a map file as a NumPy array, unchanged in dtype and channels.

    PNG/JPEG/TIFF/EXR through OpenCV (colour channels returned in RGB order),
    ``.npy`` through NumPy without unpickling.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"no such file: {path}")
    if path.is_dir():
        raise InputError(f"expected a file, got a folder: {path}")
    ext = path.suffix.lower()
    if ext not in IMAGE_EXTS:
        raise InputError(f"{path}: unsupported file type {ext!r}; use one of "
                         f"{', '.join(IMAGE_EXTS)}")
    if ext == ".npy":
        return _read_npy(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror}") from None
    try:
        hw = image_header_size(raw)
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    if hw is not None:
        if hw[0] == 0 or hw[1] == 0:
            raise InputError(f"{path}: not a readable image (its header says {hw[0]}x{hw[1]})")
        check_pixels(hw[0], hw[1], str(path))
    data = np.frombuffer(raw, np.uint8)
    arr = _decode_quietly(data) if data.size else None
    if arr is None:
        raise InputError(f"{path}: not a readable image (corrupt or truncated?)")
    check_pixels(arr.shape[0], arr.shape[1], str(path))
    if arr.ndim == 3:
        arr = arr[..., [2, 1, 0] + list(range(3, arr.shape[2]))] if arr.shape[2] >= 3 else arr
    return arr


def _read_npy(path):
    """A numeric .npy, its header checked (dtype, shape, limit, file size) first."""
    try:
        with open(path, "rb") as fh:
            version = np.lib.format.read_magic(fh)
            read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                           else np.lib.format.read_array_header_2_0)
            shape, fortran, dtype = read_header(fh)
            offset = fh.tell()
    except (ValueError, OSError, EOFError) as exc:
        raise InputError(f"{path}: cannot read .npy "
                         f"({str(exc).splitlines()[0] if str(exc) else 'bad header'})") from None
    if dtype.hasobject:
        raise InputError(f"{path}: the .npy holds pickled objects; popup never unpickles")
    if dtype.kind not in "uif" or len(shape) not in (2, 3):
        raise InputError(f"{path}: expected a numeric (H, W[, C]) array, got "
                         f"{dtype.name} {shape}")
    check_pixels(shape[0], shape[1], str(path))
    if len(shape) == 3 and shape[2] > 4:
        raise InputError(f"{path}: expected at most 4 channels, got {shape[2]}")
    need = int(np.prod(shape)) * dtype.itemsize
    if path.stat().st_size - offset < need:
        raise InputError(f"{path}: truncated .npy (its header declares {shape} {dtype.name})")
    return np.load(path, allow_pickle=False)


def _decode_quietly(data):
    """cv2.imdecode with libpng/libjpeg's own complaints kept off stderr (popup
    reports a bad file in its one line)."""
    with _DECODE_LOCK:
        try:
            saved = os.dup(2)
        except OSError:
            saved = None
        try:
            if saved is not None:
                devnull = os.open(os.devnull, os.O_WRONLY)
                os.dup2(devnull, 2)
                os.close(devnull)
            return cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
        except cv2.error:
            return None
        finally:
            if saved is not None:
                os.dup2(saved, 2)
                os.close(saved)


def read_image_rgb(path):
    """An RGB panorama: (H, W, 3) uint8 from 8/16-bit, grey, RGB or RGBA files.

    Grey (and grey + alpha) images are repeated into three channels, alpha is
    dropped, 16-bit values are divided by 257 and float values clipped to [0, 1]
    and scaled to 0..255 (both rounded).

    Parameters
    ----------
    path : str or os.PathLike
        A PNG, JPEG, TIFF, EXR or ``.npy`` file (see :func:`read_array`); its
        size is checked against popup's pixel limit before it is decoded.

    Returns
    -------
    (H, W, 3) uint8
        The colours in RGB order, C-contiguous, equirectangular (W = 2H).

    Raises
    ------
    InputError
        When the file is missing, unreadable, over the pixel limit, not 2:1, of
        an unsupported dtype, or a float image holds NaN or Inf.
    """
    arr = read_array(path)
    if arr.ndim == 2:
        arr = np.repeat(arr[..., None], 3, axis=2)
    elif arr.shape[2] == 1:
        arr = np.repeat(arr, 3, axis=2)
    elif arr.shape[2] == 2:
        arr = np.repeat(arr[..., :1], 3, axis=2)
    else:
        arr = arr[..., :3]
    if arr.dtype == np.uint16:
        arr = (arr.astype(np.float32) / 257.0 + 0.5).astype(np.uint8)
    elif arr.dtype.kind == "f":
        if not np.isfinite(arr).all():
            raise InputError(f"{path}: colour image has NaN or Inf values")
        arr = (np.clip(arr, 0, 1) * 255 + 0.5).astype(np.uint8)
    elif arr.dtype != np.uint8:
        raise InputError(f"{path}: unsupported colour image dtype {arr.dtype.name}")
    check_equirect_shape(arr.shape, str(path))
    return np.ascontiguousarray(arr)


def _single_channel(arr, path, what):
    if arr.ndim == 3:
        if arr.shape[2] not in (1, 3, 4):
            raise InputError(f"{path}: {what} must have one channel, got {arr.shape[2]}")
        arr = arr[..., 0]
    return arr


def read_depth(path, *, scale=None):
    """A depth map in metres (range along the ray), 0 = unknown.

    scale : metres per stored unit; default 1 for float files (EXR, float npy)
        and 0.001 for integer files (16-bit PNG in millimetres, as ``popup
        export`` writes them).
    """
    arr = _single_channel(read_array(path), path, "depth")
    check_equirect_shape(arr.shape, f"{path} (depth)")
    if scale is None:
        scale = 1.0 if arr.dtype.kind == "f" else 0.001
    if not scale > 0:
        raise InputError(f"depth scale must be > 0, got {scale}")
    depth = arr.astype(np.float64) * scale
    if (depth[np.isfinite(depth)] < 0).any():
        raise InputError(f"{path}: depth has negative values")
    depth[~np.isfinite(depth)] = 0.0
    if not (depth > 0).any():
        raise InputError(f"{path}: all depth is unknown (0 or non-finite)")
    return depth.astype(np.float32)


def orient_normals(normals):
    """Unit normals facing the camera (n·b ≤ 0); zero vectors stay zero.

    Returns (normals (H, W, 3) float32, fraction of non-zero normals flipped).
    """
    h, w = normals.shape[:2]
    n = normals.astype(np.float32)
    norm = vector_length(n)[..., None]
    known = norm[..., 0] > 1e-6
    n = np.where(known[..., None], n / np.where(norm > 1e-6, norm, 1.0), 0.0)
    from popup_cli.sphere import face_camera
    n, away = face_camera(n, equirect_rays(h, w))
    away &= known
    return n.astype(np.float32), float(away.sum() / max(known.sum(), 1))


def read_normals(path):
    """Surface normals (H, W, 3) float32 in the camera frame, unit, facing the
    camera. Float files (EXR, npy) hold n directly; 8/16-bit PNGs hold the usual
    colouring ``(n + 1) / 2``. Black (all-zero) PNG pixels are unknown.

    Returns (normals, fraction flipped to face the camera).
    """
    arr = read_array(path)
    if arr.ndim != 3 or arr.shape[2] < 3:
        raise InputError(f"{path}: normals must have 3 channels, got shape {arr.shape}")
    arr = arr[..., :3]
    check_equirect_shape(arr.shape, f"{path} (normals)")
    n = _as_float(arr, path, "normals")
    if arr.dtype.kind != "f":  # the (n + 1) / 2 colouring; black = unknown
        n = n * 2 - 1
        n[(arr == 0).all(axis=-1)] = 0
    return orient_normals(n)


def _as_float(arr, path, what):
    """float32 values: float files as stored (and finite), integer images scaled
    to [0, 1] by their dtype's maximum."""
    if arr.dtype.kind == "f":
        if not np.isfinite(arr).all():
            raise InputError(f"{path}: NaN or Inf values in the {what}")
        return arr.astype(np.float32)
    return arr.astype(np.float32) / float(np.iinfo(arr.dtype).max)


def read_boundary(path):
    """A plane-boundary map (H, W) float32 ≥ 0. Float files keep their values
    (1/m); 8/16-bit images are scaled to [0, 1]."""
    arr = _single_channel(read_array(path), path, "boundary")
    check_equirect_shape(arr.shape, f"{path} (boundary)")
    out = _as_float(arr, path, "boundary map")
    if (out < 0).any():
        raise InputError(f"{path}: boundary map has negative values")
    return out


def resize_map(arr, size, *, kind):
    """Resize an equirectangular map to ``size`` = (H, W), columns wrapping.

    kind : ``"nearest"`` (depth, labels: never mixes values across an edge),
        ``"linear"`` (colour, boundary) or ``"normals"`` (linear, renormalised).
    """
    h, w = arr.shape[:2]
    if (h, w) == tuple(size):
        return arr
    th, tw = size
    if kind == "nearest":
        i = np.minimum(((np.arange(th) + 0.5) * h / th).astype(np.int64), h - 1)
        j = np.minimum(((np.arange(tw) + 0.5) * w / tw).astype(np.int64), w - 1)
        return arr[i[:, None], j[None, :]]
    pad = 2
    src = pad_wrap(arr, 0, pad).astype(np.float32)
    scale = tw / w
    inter = cv2.INTER_AREA if th < h else cv2.INTER_LINEAR
    out = cv2.resize(src, (tw + int(round(2 * pad * scale)), th), interpolation=inter)
    off = int(round(pad * scale))
    out = out[:, off:off + tw]
    if arr.ndim == 3 and out.ndim == 2:
        out = out[..., None]
    if kind == "normals":
        return orient_normals(out)[0]
    if arr.dtype == np.uint8:
        return np.clip(out + 0.5, 0, 255).astype(np.uint8)
    return out.astype(arr.dtype)


def encode_png(arr):
    """PNG bytes of an (H, W) or (H, W, 3) uint8/uint16 array (RGB order)."""
    if arr.ndim == 3:
        arr = arr[..., ::-1]
    ok, buf = cv2.imencode(".png", np.ascontiguousarray(arr))
    if not ok:  # pragma: no cover - OpenCV failure
        raise InputError("could not encode PNG")
    return buf.tobytes()


def encode_exr(arr):
    """EXR bytes (32-bit float) of an (H, W) or (H, W, 3) array; three channels
    are stored as R, G, B = x, y, z."""
    arr = np.ascontiguousarray(arr.astype(np.float32))
    if arr.ndim == 3:
        arr = np.ascontiguousarray(arr[..., ::-1])
    ok, buf = cv2.imencode(".exr", arr, [cv2.IMWRITE_EXR_TYPE, cv2.IMWRITE_EXR_TYPE_FLOAT])
    if not ok:
        raise InputError("could not encode EXR: this OpenCV build has no OpenEXR codec "
                         "(install opencv-python-headless<5)")
    return buf.tobytes()


def encode_npy(arr):
    """``.npy`` bytes of an array."""
    buf = io.BytesIO()
    np.save(buf, arr, allow_pickle=False)
    return buf.getvalue()
