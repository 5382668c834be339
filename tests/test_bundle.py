import io
import json

import numpy as np
import pytest

from conftest import meta_array, npz_bytes
from popup_cli.bundle import (Bundle, bundle_from_bytes, bundle_to_bytes, new_meta,
                              read_bundle, write_bundle)
from popup_cli.errors import InputError
from popup_cli.fileio import atomic_write


def small(**over):
    arrays = {"depth": np.ones((4, 8), np.float32), "boundary": np.zeros((4, 8), np.float32)}
    arrays.update(over)
    return arrays


def test_round_trip_keeps_arrays_and_meta(room):
    data = bundle_to_bytes(room)
    back = bundle_from_bytes(data)
    assert set(back.arrays) == set(room.arrays)
    for k, v in room.arrays.items():
        np.testing.assert_array_equal(back[k], v)
        assert back[k].dtype == v.dtype
    assert back.meta == json.loads(json.dumps(room.meta))


def test_read_and_write_files(tmp_path, room):
    path = tmp_path / "a.npz"
    write_bundle(room, path)
    assert read_bundle(path).shape == (256, 512)
    assert [p.name for p in tmp_path.iterdir()] == ["a.npz"]  # no temporary left


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    path = tmp_path / "x.bin"
    path.write_bytes(b"old")

    with pytest.raises(TypeError):
        atomic_write(path, object())  # cannot be written
    assert path.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.bin"]


@pytest.mark.parametrize("arrays, message", [
    (dict(meta=meta_array(), depth=np.ones((4, 8), np.float32),
          boundary=np.zeros((4, 6), np.float32)), r"'boundary' is 4x6 but other maps are 4x8"),
    (dict(meta=meta_array(), depth=np.ones((4, 6), np.float32)),
     r"'depth' must be equirectangular with W = 2H, got 4x6"),
    (dict(meta=meta_array(), normals=np.ones((4, 8), np.float32)),
     r"'normals' must have shape \(H, W, 3\), got \(4, 8\)"),
    (dict(meta=meta_array(), labels=np.ones((4, 8), np.float32)),
     r"'labels' must have dtype int32, got float32"),
    (dict(meta=meta_array(), boundary=np.full((4, 8), np.nan, np.float32)),
     r"'boundary' has NaN or Inf values"),
    (dict(meta=meta_array(), normals=np.ones((4, 8, 3), np.float32)),
     r"'normals' must be unit vectors"),
    (dict(meta=meta_array(), planes=np.ones((2, 3), np.float32)),
     r"'planes' must have shape \(K, 4\)"),
    (dict(meta=meta_array(), colour=np.ones((4, 8), np.float32)),
     r"unknown key 'colour'"),
    (dict(depth=np.ones((4, 8), np.float32)), r"has no 'meta'"),
    (dict(meta=meta_array(frame="cubemap"), depth=np.ones((4, 8), np.float32)),
     r"meta\['frame'\] must be 'equirect-yup-v1'"),
    (dict(meta=meta_array(), labels=np.full((4, 8), 3, np.int32),
          planes=np.array([[0, 1, 0, 1]], np.float32)),
     r"'labels' go up to 3 but 'planes' has only 1 rows"),
])
def test_invalid_bundles_have_precise_messages(arrays, message):
    with pytest.raises(InputError, match=message):
        bundle_from_bytes(npz_bytes(**arrays))


def test_non_finite_depth_means_unknown():
    d = np.ones((4, 8), np.float32)
    d[0, 0], d[1, 1] = np.nan, np.inf
    b = bundle_from_bytes(npz_bytes(meta=meta_array(), depth=d))
    assert b["depth"][0, 0] == 0 and b["depth"][1, 1] == 0 and b["depth"][2, 2] == 1


def test_pickled_object_is_refused_without_unpickling():
    evil = np.array([{"a": 1}], dtype=object)
    buf = io.BytesIO()
    np.savez(buf, meta=meta_array(), depth=evil)
    with pytest.raises(InputError, match="'depth' holds a pickled object; popup never unpickles"):
        bundle_from_bytes(buf.getvalue())


def test_truncated_and_foreign_files():
    data = npz_bytes(meta=meta_array(), **small())
    with pytest.raises(InputError, match="not a readable bundle|truncated or corrupt"):
        bundle_from_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="does not start like a zip archive"):
        bundle_from_bytes(b"\x89PNG\r\n\x1a\nnot a bundle")


def test_float64_maps_are_cast_to_float32():
    b = bundle_from_bytes(npz_bytes(meta=meta_array(), depth=np.ones((4, 8))))
    assert b["depth"].dtype == np.float32


def test_require_names_missing_keys():
    b = Bundle(small(), new_meta())
    with pytest.raises(InputError, match=r"bundle has no 'normals' \(needed by fit\); "
                                         r"it holds: boundary, depth"):
        b.require("depth", "normals", stage="fit")


@pytest.mark.parametrize("header", [
    "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2",  # unclosed: tokenize's error
    "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 2)}}",  # ast's SyntaxError
    "[1, 2, 3]",  # not a dict
])
def test_npy_member_with_a_broken_header_is_one_clear_error(header):
    """Found by the fuzzer in CI: a header numpy's parser rejects with an error of
    tokenize's own, which reached the user as a traceback."""
    import io
    import struct
    import zipfile

    from popup_cli.bundle import bundle_from_bytes
    from popup_cli.errors import InputError
    text = header.encode("latin1")
    text += b" " * (-(10 + len(text) + 1) % 64) + b"\n"
    npy = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(text)) + text + b"\0" * 16
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        zf.writestr("depth.npy", npy)
    with pytest.raises(InputError, match="'depth' is not a readable .npy member"):
        bundle_from_bytes(buf.getvalue())
