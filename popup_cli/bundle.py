"""The scene bundle (DESIGN.md §3): one panorama's state as an ``.npz`` archive.

A :class:`Bundle` holds named arrays (``rgb``, ``depth``, ``normals``,
``boundary``, ``labels``, ``planes``, ``plane_depth``) and a ``meta`` dict.
:func:`read_bundle` and :func:`write_bundle` are the only reader and writer every
stage uses: files or standard streams, validation with precise messages, atomic
writes, and never any unpickling.
"""

from __future__ import annotations

import io
import json
import math
import struct
import tokenize
import zipfile
import zlib
from dataclasses import dataclass, field

import numpy as np

from popup_cli import __version__
from popup_cli.errors import InputError
from popup_cli.fileio import read_input, write_output
from popup_cli.sphere import vector_length

__all__ = ["Bundle", "read_bundle", "write_bundle", "bundle_to_bytes", "bundle_from_bytes",
           "npz_bytes",
           "validate_arrays", "new_meta", "FORMAT", "FRAME"]

FORMAT = "popup-bundle"
VERSION = 1
FRAME = "equirect-yup-v1"
DEPTH_KIND = "range_m"

# key -> (dtype kind accepted, stored dtype, trailing shape after (H, W))
_MAPS = {
    "rgb": ("u", np.uint8, (3,)),
    "depth": ("f", np.float32, ()),
    "normals": ("f", np.float32, (3,)),
    "boundary": ("f", np.float32, ()),
    "labels": ("iu", np.int32, ()),
    "plane_depth": ("f", np.float32, ()),
    "layout_depth": ("f", np.float32, ()),
}
KNOWN_KEYS = tuple(_MAPS) + ("planes", "meta")


def new_meta(source=None):
    """The minimal ``meta`` of a new bundle."""
    return {"format": FORMAT, "version": VERSION, "frame": FRAME, "depth": DEPTH_KIND,
            "source": source, "stages": []}


@dataclass
class Bundle:
    """Arrays of one panorama at one working size, plus ``meta``.

    Parameters
    ----------
    arrays : dict of str to ndarray
        The maps under their DESIGN.md §2 keys, all H×W with W = 2H (``rgb``
        (H, W, 3) uint8, ``depth`` (H, W) float32 in metres, ``normals`` (H, W, 3)
        float32, ``boundary`` (H, W) float32 in 1/m, ``labels`` (H, W) int32,
        ``plane_depth`` and ``layout_depth`` (H, W) float32 in metres) and
        ``planes`` (K, 4) float32. Not checked on construction: :meth:`validated`
        checks them with :func:`validate_arrays`.
    meta : dict, optional
        JSON-serialisable; see DESIGN.md §3. Default: :func:`new_meta` (no source,
        no stages).
    """

    arrays: dict
    meta: dict = field(default_factory=new_meta)

    def __contains__(self, key):
        return key in self.arrays

    def __getitem__(self, key):
        return self.require(key)[0]

    def __setitem__(self, key, value):
        self.arrays[key] = value

    @property
    def shape(self):
        """(H, W) of the bundle's maps."""
        for key in _MAPS:
            if key in self.arrays:
                return self.arrays[key].shape[:2]
        raise InputError("bundle holds no maps")

    def get(self, key, default=None):
        return self.arrays.get(key, default)

    def require(self, *keys, stage=None):
        """The arrays under ``keys``, or an InputError naming what is missing."""
        missing = [k for k in keys if k not in self.arrays]
        if missing:
            have = ", ".join(sorted(self.arrays)) or "nothing"
            hint = f" (needed by {stage})" if stage else ""
            raise InputError(f"bundle has no {', '.join(repr(m) for m in missing)}{hint}; "
                             f"it holds: {have}")
        return [self.arrays[k] for k in keys]

    def add_stage(self, name, params):
        """Record a stage in ``meta["stages"]``."""
        self.meta.setdefault("stages", []).append(
            {"name": name, "version": __version__, "params": params})

    def validated(self):
        """This bundle after :func:`validate_arrays` (arrays cast to their dtypes)."""
        self.arrays = validate_arrays(self.arrays)
        _check_meta(self.meta)
        return self


def _check_meta(meta):
    if not isinstance(meta, dict):
        raise InputError("bundle 'meta' must hold a JSON object")
    for key, want in (("format", FORMAT), ("version", VERSION), ("frame", FRAME),
                      ("depth", DEPTH_KIND)):
        if meta.get(key) != want:
            raise InputError(f"bundle meta[{key!r}] must be {want!r}, got {meta.get(key)!r}")
    if not isinstance(meta.get("stages", []), list):
        raise InputError("bundle meta['stages'] must be a list")
    if "align" in meta:  # DESIGN.md §7: every later stage trusts its rotation
        from popup_cli.align import check_rotation
        al = meta["align"]
        try:
            if not isinstance(al, dict):
                raise ValueError
            check_rotation(np.asarray(al["rotation"], np.float64))
            dirs = np.asarray(al.get("wall_directions_deg", []), np.float64)
            if dirs.ndim != 1 or not np.isfinite(dirs).all():
                raise ValueError
        except (KeyError, TypeError, ValueError, OverflowError, InputError):
            raise InputError("bundle meta['align'] must be an object with a 3×3 rotation "
                             "(DESIGN.md §7)") from None
    _check_meta_records(meta)


def is_number(v, low=-math.inf):
    """Whether v is a finite number (not a bool) of at least ``low`` (a JSON integer too
    large for a float is not): the test of a number read from a bundle's meta.

    >>> [is_number(v) for v in (1, 2.5, True, float("nan"), 10 ** 400, "3", None)]
    [True, True, False, False, False, False, False]
    """
    if not isinstance(v, (int, float)) or isinstance(v, bool):
        return False
    try:
        return math.isfinite(float(v)) and v >= low
    except OverflowError:
        return False


def _check_meta_records(meta):
    """The records later stages read from a bundle's meta, when present: fit's plane
    statistics (``planes``), its scale (``scale``), the model (``model``) and the
    source's name (``source``) — data from a file, checked before any stage uses them."""
    if "planes" in meta:
        stats = meta["planes"]
        if not isinstance(stats, list) or not all(
                isinstance(s, dict) and isinstance(s.get("label"), int) and
                not isinstance(s.get("label"), bool) and s["label"] >= 1 and
                ("area" not in s or is_number(s["area"], 0.0)) and
                all(s.get(k) is None or is_number(s[k], 0.0) for k in
                    ("n_pixels", "n_inliers", "rms_m", "segment")) for s in stats):
            raise InputError("bundle meta['planes'] must be a list of plane records: each an "
                             "object with an integer 'label' ≥ 1, an 'area' number ≥ 0 and "
                             "'n_pixels', 'n_inliers', 'rms_m', 'segment' numbers ≥ 0 or null")
    if "scale" in meta and meta["scale"] is not None:
        sc = meta["scale"]
        if not isinstance(sc, dict) or not is_number(sc.get("factor"), 1e-12) or \
                not is_number(sc.get("camera_height_m"), 1e-12):
            raise InputError("bundle meta['scale'] must be an object with a positive "
                             "'factor' and 'camera_height_m' (popup fit --camera-height)")
    if "model" in meta and not (isinstance(meta["model"], dict) and
                                isinstance(meta["model"].get("name", ""), str)):
        raise InputError("bundle meta['model'] must be an object with a string 'name'")
    if "source" in meta and not isinstance(meta["source"], (str, type(None))):
        raise InputError("bundle meta['source'] must be a string (the input's file name)")
    if "synth" in meta:  # popup synth's truth, which train's layout targets read
        s = meta["synth"]
        plan = s.get("floor_plan") if isinstance(s, dict) else None
        if not isinstance(s, dict) or plan is not None and not (
                isinstance(plan, list) and 3 <= len(plan) <= 10_000 and
                all(isinstance(p, list) and len(p) == 2 and all(is_number(v)
                                                                for v in p) for p in plan)) \
                or not all(s.get(k) is None or is_number(s[k])
                           for k in ("camera_height", "ceiling_y")) \
                or not all(s.get(k) is None or isinstance(s[k], str) for k in ("rooms", "ceiling")):
            raise InputError("bundle meta['synth'] must be an object: 'floor_plan' a list of "
                             "at least 3 [x, z] numbers, 'camera_height' and 'ceiling_y' "
                             "numbers, 'rooms' and 'ceiling' strings (popup synth)")


def validate_arrays(arrays):
    """Check keys, dtypes, shapes and values; return arrays cast to stored dtypes.

    Depth that is 0 or non-finite means unknown and is stored as 0; every other
    map must be finite. All maps must share one H×W with W = 2H.
    """
    out = {}
    hw = None
    for key, arr in arrays.items():
        if key not in KNOWN_KEYS:
            raise InputError(f"bundle has an unknown key {key!r}; known keys: "
                             f"{', '.join(KNOWN_KEYS)}")
        if key == "meta":
            continue
        arr = np.asarray(arr)
        if key == "planes":
            out[key] = _check_planes(arr)
            continue
        kinds, dtype, trailing = _MAPS[key]
        if arr.dtype.kind not in kinds:
            raise InputError(f"bundle {key!r} must have dtype {np.dtype(dtype).name}, "
                             f"got {arr.dtype.name}")
        if arr.ndim != 2 + len(trailing) or tuple(arr.shape[2:]) != trailing:
            want = "(H, W" + "".join(f", {t}" for t in trailing) + ")"
            raise InputError(f"bundle {key!r} must have shape {want}, got {arr.shape}")
        if hw is None:
            hw = arr.shape[:2]
            if hw[1] != 2 * hw[0] or hw[0] < 2:
                raise InputError(f"bundle {key!r} must be equirectangular with W = 2H, "
                                 f"got {hw[0]}x{hw[1]} (HxW)")
        elif arr.shape[:2] != hw:
            raise InputError(f"bundle {key!r} is {arr.shape[0]}x{arr.shape[1]} but other "
                             f"maps are {hw[0]}x{hw[1]}")
        out[key] = _check_values(key, arr, dtype)
    if "labels" in out and "planes" in out and out["labels"].size:
        if int(out["labels"].max()) > len(out["planes"]):
            raise InputError(f"bundle 'labels' go up to {int(out['labels'].max())} but "
                             f"'planes' has only {len(out['planes'])} rows")
    return out


def _check_values(key, arr, dtype):
    if key == "depth":
        arr = arr.astype(np.float32, copy=True)
        bad = ~np.isfinite(arr) | (arr < 0)
        if (arr < 0).any():
            raise InputError("bundle 'depth' has negative values; unknown depth is 0")
        arr[bad] = 0.0
        return arr
    if key == "rgb":
        if arr.dtype != np.uint8:
            raise InputError(f"bundle 'rgb' must have dtype uint8, got {arr.dtype.name}")
        return arr
    if arr.dtype.kind == "f" and not np.isfinite(arr).all():
        raise InputError(f"bundle {key!r} has NaN or Inf values")
    if key == "labels":
        # at most one segment per pixel: anything larger would make per-label
        # tables (bincount) as large as the label, not as the image
        if arr.size and (arr.min() < 0 or arr.max() > arr.size):
            raise InputError(f"bundle 'labels' must be between 0 (no plane) and the number "
                             f"of pixels ({arr.size:,}), got {int(arr.min())}..{int(arr.max())}")
        return arr.astype(np.int32, copy=False)
    arr = arr.astype(dtype, copy=False)
    if key == "boundary" and (arr < 0).any():
        raise InputError("bundle 'boundary' must be ≥ 0")
    if key == "normals":
        norm = vector_length(arr)
        if (np.abs(norm[norm > 0] - 1) > 1e-3).any():
            raise InputError("bundle 'normals' must be unit vectors (all zero where unknown)")
    if key == "plane_depth" and (arr < 0).any():
        raise InputError("bundle 'plane_depth' has negative values")
    return arr


def _check_planes(arr):
    if arr.dtype.kind != "f":
        raise InputError(f"bundle 'planes' must have dtype float32, got {arr.dtype.name}")
    if arr.ndim != 2 or arr.shape[1] != 4:
        raise InputError(f"bundle 'planes' must have shape (K, 4), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise InputError("bundle 'planes' has NaN or Inf values")
    arr = arr.astype(np.float32, copy=False)
    if len(arr) and (np.abs(np.linalg.norm(arr[:, :3], axis=1) - 1) > 1e-3).any():
        raise InputError("bundle 'planes' rows must be [nx, ny, nz, d] with unit n")
    if len(arr) and (arr[:, 3] <= 0).any():
        k = int(np.flatnonzero(arr[:, 3] <= 0)[0]) + 1
        raise InputError(f"bundle 'planes' row {k} has d = {float(arr[k - 1, 3]):g}; d is the "
                         f"plane's distance from the camera and must be > 0")
    return arr


# what the zip and zlib modules raise for damaged archives (InputError is re-raised first)
_CORRUPT = (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, OSError, NotImplementedError,
            RuntimeError, ValueError, struct.error, zlib.error, OverflowError, KeyError,
            UnicodeDecodeError, IndexError)
_MAX_MEMBERS = 32
_MAX_META_CHARS = 1 << 22


def _member_limit(key, shape, limit):
    """Whether a member's declared shape fits a panorama of ``limit`` pixels."""
    n = int(np.prod(shape, dtype=np.float64)) if shape else 1
    if key == "meta":
        return shape == ()
    if key == "planes":
        return len(shape) == 2 and n <= 4 * limit
    channels = _MAPS[key][2][0] if key in _MAPS and _MAPS[key][2] else 1
    return len(shape) >= 2 and shape[0] * shape[1] <= limit and n <= channels * limit


def _read_members(data, name):
    """The arrays of an ``.npz``, each member's ``.npy`` header checked (shape,
    dtype, declared size) before anything is decompressed or allocated."""
    from popup_cli.limits import max_pixels

    limit = max_pixels()
    try:
        zf = zipfile.ZipFile(io.BytesIO(data))
        infos = zf.infolist()
    except _CORRUPT as exc:
        raise InputError(f"{name} is not a readable bundle (.npz): {exc}") from None
    if len(infos) > _MAX_MEMBERS:
        raise InputError(f"{name} has {len(infos)} members; a bundle has at most {_MAX_MEMBERS}")
    arrays = {}
    with zf:
        for info in infos:
            key = info.filename[:-4] if info.filename.endswith(".npy") else info.filename
            if key in arrays:
                raise InputError(f"{name}: {key!r} appears twice in the archive")
            if key not in KNOWN_KEYS:
                raise InputError(f"bundle has an unknown key {key!r}; known keys: "
                                 f"{', '.join(KNOWN_KEYS)}")
            try:
                arrays[key] = _read_member(zf, info, key, limit, name)
            except InputError:
                raise
            except _CORRUPT as exc:
                raise InputError(f"{name} is truncated or corrupt (reading {key!r}: {exc})") \
                    from None
    return arrays


def _read_member(zf, info, key, limit, name):
    from popup_cli.limits import check_pixels

    with zf.open(info) as fh:
        try:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
            elif version in ((2, 0), (3, 0)):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
            else:
                raise ValueError(f"unsupported .npy version {version}")
        except (ValueError, SyntaxError, TypeError, tokenize.TokenError) as exc:
            # (numpy parses the header with ast, and on a syntax error retokenises it:
            # an unclosed bracket then raises tokenize's own error)
            msg = str(exc).splitlines()[0] if str(exc) else ""
            raise InputError(f"{name}: {key!r} is not a readable .npy member "
                             f"({msg[:120] or 'bad header'})") from None
        if dtype.hasobject or dtype.fields is not None or dtype.subdtype is not None:
            raise InputError(f"{name}: {key!r} holds a pickled object; popup never unpickles "
                             f"and reads plain numeric arrays only")
        if key == "meta" and (dtype.kind != "U" or dtype.itemsize > 4 * _MAX_META_CHARS):
            raise InputError(f"{name}: 'meta' must be a 0-d unicode array of at most "
                             f"{_MAX_META_CHARS:,} characters holding JSON")
        if key != "meta" and (dtype.kind not in "biuf" or dtype.itemsize > 8):
            raise InputError(f"{name}: {key!r} has unsupported dtype {dtype.name}")
        if not _member_limit(key, shape, limit):
            if key in _MAPS and len(shape) >= 2:
                check_pixels(shape[0], shape[1], f"{name}: {key!r}")
            raise InputError(f"{name}: {key!r} has the wrong shape for a bundle: {shape}")
        count = int(np.prod(shape, dtype=np.int64)) if shape else 1
        nbytes = count * dtype.itemsize
        if nbytes > info.file_size:
            raise InputError(f"{name}: {key!r} declares {shape} {dtype.name} "
                             f"({nbytes:,} bytes) but its member holds only "
                             f"{info.file_size:,} bytes: truncated or corrupt")
        if info.compress_type == zipfile.ZIP_STORED and nbytes > info.compress_size:
            raise InputError(f"{name}: {key!r} declares {nbytes:,} bytes in a member of "
                             f"{info.compress_size:,}: truncated or corrupt")
        # grown as the data really arrives: memory follows what the member holds,
        # not what its header claims
        buf = bytearray()
        while len(buf) < nbytes:
            chunk = fh.read(min(1 << 24, nbytes - len(buf)))
            if not chunk:
                break
            buf += chunk
        got = len(buf)
        if got != nbytes:
            raise InputError(f"{name}: {key!r} is truncated ({got:,} of {nbytes:,} bytes)")
    arr = np.frombuffer(buf, dtype=dtype, count=count)
    return arr.reshape(shape, order="F" if fortran else "C")


def bundle_from_bytes(data, name="input"):
    """Parse and validate a bundle from the bytes of an ``.npz`` archive.

    Every member's ``.npy`` header (dtype, shape, declared size) is checked against
    the pixel limit before it is read; nothing is ever unpickled.

    Parameters
    ----------
    data : bytes
        The whole ``.npz`` archive.
    name : str, optional
        What to call the input in error messages (a file name, ``"stdin"``).

    Returns
    -------
    Bundle
        The validated bundle: arrays cast to their stored dtypes (DESIGN.md §2),
        unknown depth (0 or non-finite) stored as 0, ``meta`` parsed from JSON.

    Raises
    ------
    InputError
        When the bytes are not a zip archive, a member is unknown, pickled,
        too large, truncated or corrupt, ``meta`` is missing or not JSON, or an
        array does not fit DESIGN.md §2–§3; the message says which and why.

    Examples
    --------
    >>> from popup_cli.analytic import analytic_room
    >>> room = analytic_room(32, seed=0)
    >>> sorted(bundle_from_bytes(bundle_to_bytes(room)).arrays) == sorted(room.arrays)
    True
    """
    if not data.startswith(b"PK"):
        raise InputError(f"{name} is not a bundle (.npz): it does not start like a zip archive")
    arrays = _read_members(data, name)
    if "meta" not in arrays:
        raise InputError(f"{name} has no 'meta': not a popup bundle (make one with popup import)")
    meta_arr = arrays.pop("meta")
    if meta_arr.ndim != 0 or meta_arr.dtype.kind != "U":
        raise InputError(f"{name}: 'meta' must be a 0-d unicode array holding JSON")
    try:
        meta = json.loads(str(meta_arr))
    except json.JSONDecodeError as exc:
        raise InputError(f"{name}: 'meta' is not valid JSON ({exc})") from None
    return Bundle(arrays, meta).validated()


def bundle_to_bytes(bundle, *, compress=False):
    """Serialise a bundle to the bytes of an ``.npz`` archive (uncompressed by
    default: stages in a pipe should not spend their time in zlib).

    Parameters
    ----------
    bundle : Bundle
        The bundle to write; its arrays and ``meta`` are validated first (the
        bundle itself is not changed).
    compress : bool, optional
        Deflate the members (zlib level 1) instead of storing them.

    Returns
    -------
    bytes
        The ``.npz`` archive: ``meta`` as a 0-d unicode array holding its JSON, then
        one ``.npy`` member per array, in their stored dtypes. Member timestamps are
        fixed, so the same bundle always gives the same bytes.

    Raises
    ------
    InputError
        When an array or ``meta`` does not fit DESIGN.md §2–§3.
    """
    arrays = validate_arrays(bundle.arrays)
    _check_meta(bundle.meta)
    return npz_bytes({"meta": np.array(json.dumps(bundle.meta)), **arrays}, compress=compress)


# with compress=True these members are still stored: float maps of a network's noise that
# zlib shrinks little (normals and boundary < 15 %, depth ~20 %) for most of the time it
# takes to write a bundle (popup run at 256x512: 45 + 15 + 14 ms of 60)
STORED_WHEN_COMPRESSED = frozenset({"normals", "boundary", "depth"})


def npz_bytes(arrays, *, compress=False):
    """The bytes of an ``.npz`` archive of ``arrays`` that depend on nothing else:
    fixed member timestamps, so the same arrays always give the same bytes."""
    buf = io.BytesIO()
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    # level 1: nearly the ratio of the default level at a third of its time
    with zipfile.ZipFile(buf, "w", compression=method, allowZip64=True,
                         compresslevel=1 if compress else None) as zf:
        for key, arr in arrays.items():
            info = zipfile.ZipInfo(f"{key}.npy", date_time=(1980, 1, 1, 0, 0, 0))
            deflate = compress and key not in STORED_WHEN_COMPRESSED
            info.compress_type = zipfile.ZIP_DEFLATED if deflate else zipfile.ZIP_STORED
            if deflate:  # open(ZipInfo) ignores the archive's level (zlib's 6 otherwise)
                if hasattr(info, "compress_level"):  # Python ≥ 3.13
                    info.compress_level = 1
                else:
                    info._compresslevel = 1
            with zf.open(info, "w", force_zip64=True) as fh:
                np.lib.format.write_array(fh, np.asanyarray(arr), allow_pickle=False)
    return buf.getvalue()


def read_bundle(source=None):
    """Read a bundle from a path, or from stdin when ``source`` is None or ``"-"``.

    Parameters
    ----------
    source : str or os.PathLike or None, optional
        The ``.npz`` file; None or ``"-"`` reads standard input.

    Returns
    -------
    Bundle
        The validated bundle, as :func:`bundle_from_bytes` gives it.

    Raises
    ------
    InputError
        When the file is missing, a folder or empty, stdin is a terminal or empty,
        or the bytes are not a valid bundle.
    """
    name = "stdin" if source in (None, "-") else str(source)
    return bundle_from_bytes(read_input(source, "bundle (.npz)"), name)


def write_bundle(bundle, target=None):
    """Write a bundle to a path (atomically) or to stdout (None or ``"-"``).

    The bytes are those of :func:`bundle_to_bytes` (uncompressed). A file is written
    through a temporary file beside it and renamed into place; a character device
    or FIFO is written directly and a symlink's target is replaced (DESIGN.md §5).

    Parameters
    ----------
    bundle : Bundle
        The bundle to write; validated first.
    target : str or os.PathLike or None, optional
        The output file; None or ``"-"`` writes standard output, which is refused
        when it is a terminal.

    Returns
    -------
    None
        The bytes go to ``target``.

    Raises
    ------
    InputError
        When the bundle is not valid, stdout is a terminal, the target is a folder
        or its folder does not exist.
    ProcessingError
        When writing itself fails.
    """
    write_output(bundle_to_bytes(bundle), target, "bundle")
