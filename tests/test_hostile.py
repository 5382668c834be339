"""Hostile and careless input across every subcommand (DESIGN.md §5).

Each case runs the real ``popup`` command line (``popup_cli.cli.main`` in a process
of its own, forked from the suite's server: see ``conftest.ForkServer``) under a
2 GiB address-space limit and a 30 s timeout, stdin from /dev/null, and asserts: the exit code, exactly one line on stderr starting with
``popup STAGE: error:`` and matching the case's pattern, no traceback, no
temporary file left behind, and a pre-existing output file untouched.
"""

from __future__ import annotations

import io
import json
import os
import pickle
import re
import resource
import shutil
import stat
import struct
import subprocess
import sys
import zipfile
import zlib

import numpy as np
import pytest

from conftest import ROOT, fork_server, meta_array

MEMORY_LIMIT = 2 << 30
PRECIOUS = b"precious bytes that must survive\n"


def _limit():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def popup(*args, cwd=None, env=None):
    if os.environ.get("POPUP_TEST_REAL_PROCESSES") == "1":
        return subprocess.run([sys.executable, "-m", "popup_cli", *map(str, args)],
                              stdin=subprocess.DEVNULL, capture_output=True, timeout=30,
                              preexec_fn=_limit, cwd=cwd or ROOT,
                              env={**os.environ, **(env or {})})
    return fork_server().run(args, env={**os.environ, **(env or {})}, cwd=cwd or ROOT,
                             rlimit_as=MEMORY_LIMIT, timeout=30)


class Evil:
    """A pickle payload: unpickling it runs `touch PWNED`."""

    def __init__(self, target):
        self.target = target

    def __reduce__(self):
        return (os.system, (f"touch {self.target}",))


def _npz(path, members, compress=False):
    """An .npz of raw members: name -> ndarray, or name -> (header dict, payload bytes)."""
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, "w", method) as zf:
        for name, value in members.items():
            if isinstance(value, tuple):
                header, payload = value
                buf = io.BytesIO()
                np.lib.format.write_array_header_1_0(buf, header)
                zf.writestr(name + ".npy", buf.getvalue() + payload)
            else:
                buf = io.BytesIO()
                np.lib.format.write_array(buf, np.asanyarray(value), allow_pickle=True)
                zf.writestr(name + ".npy", buf.getvalue())


def _png_header(h, w):
    ihdr = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    chunk = b"IHDR" + ihdr
    return (b"\x89PNG\r\n\x1a\n" + struct.pack(">I", 13) + chunk
            + struct.pack(">I", zlib.crc32(chunk)))


def _jpeg_header(h, w):
    sof = b"\xff\xc0" + struct.pack(">HBHHB", 17, 8, h, w, 3) + b"\x01\x22\x00" * 3
    return b"\xff\xd8\xff\xe0\x00\x10JFIF\x00\x01\x01\x00\x00\x01\x00\x01\x00\x00" + sof


def _bomb(path, hw=(8200, 16400)):
    """A small deflated .npz whose depth inflates to H·W float32 (over the limit)."""
    header = {"descr": "<f4", "fortran_order": False, "shape": hw}
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        zf.writestr("meta.npy", _member_bytes(meta_array()))
        with zf.open("depth.npy", "w", force_zip64=True) as fh:
            buf = io.BytesIO()
            np.lib.format.write_array_header_1_0(buf, header)
            fh.write(buf.getvalue())
            zero = bytes(1 << 24)
            left = hw[0] * hw[1] * 4
            while left:
                fh.write(zero[:min(left, len(zero))])
                left -= min(left, len(zero))


def _member_bytes(arr):
    buf = io.BytesIO()
    np.lib.format.write_array(buf, np.asanyarray(arr), allow_pickle=False)
    return buf.getvalue()


@pytest.fixture(scope="module")
def d(tmp_path_factory):
    """A folder of crafted inputs, made once."""
    d = tmp_path_factory.mktemp("hostile")
    room = np.load(ROOT / "examples" / "room.npz", allow_pickle=False)
    base = {k: room[k] for k in room.files}
    shutil.copy(ROOT / "examples" / "room.npz", d / "room.npz")
    fit = popup("fit", ROOT / "examples" / "room.npz", "-o", d / "fitted.npz")
    if fit.returncode:  # the example has labels from the generator; segment first
        popup("segment", ROOT / "examples" / "room.npz", "-o", d / "seg.npz")
        fit = popup("fit", d / "seg.npz", "-o", d / "fitted.npz")
    assert fit.returncode == 0, fit.stderr
    fitted = {k: v for k, v in np.load(d / "fitted.npz", allow_pickle=False).items()}

    labels = fitted["labels"].copy()
    labels[0, 0] = 2**31 - 1
    _npz(d / "labels_big.npz", {**fitted, "labels": labels})
    labels64 = fitted["labels"].astype(np.int64)
    labels64[0, 0] = 2**40
    _npz(d / "labels_2e40.npz", {**fitted, "labels": labels64})
    planes = fitted["planes"].copy()
    planes[0, 3] = -1.0
    _npz(d / "planes_neg_d.npz", {**fitted, "planes": planes})
    # a layout that is not one (meta comes from a file: data, not trusted)
    shell = fitted["depth"].copy()
    for name, lay in (("layout_strings", {"polygon": "x", "floor_y": "a", "ceiling_y": 1}),
                      ("layout_no_polygon", {"floor_y": -1.0, "ceiling_y": 1.0}),
                      ("layout_upside_down", {"polygon": [[-1, -1], [1, -1], [1, 1]],
                                              "floor_y": 1.0, "ceiling_y": -1.0,
                                              "walls": []}),
                      ("layout_flat_normals", {"polygon": [[-2, -2], [2, -2], [2, 2], [-2, 2]],
                                               "floor_y": -1, "ceiling_y": 1.5,
                                               "walls": [{"normal": [1, 0], "d": 2}] * 4}),
                      ("layout_string_floor", {"polygon": [[-2, -2], [2, -2], [2, 2]],
                                               "floor_y": "-1", "ceiling_y": 1.5,
                                               "walls": [{"normal": [0, 0, 1], "d": 2}] * 3}),
                      ("layout_huge_corner", {"polygon": [[10 ** 400, -2], [2, -2], [2, 2]],
                                              "floor_y": -1, "ceiling_y": 1.5,
                                              "walls": [{"normal": [0, 0, 1], "d": 2}] * 3})):
        _npz(d / f"{name}.npz", {**fitted, "layout_depth": shell,
                                 "meta": meta_array(layout=lay)})
    for name, al in (("align_string", "up"), ("align_not_rotation",
                                             {"rotation": [[2, 0, 0], [0, 1, 0], [0, 0, 1]]}),
                     ("align_huge", {"rotation": [[10 ** 400, 0, 0], [0, 1, 0], [0, 0, 1]]})):
        _npz(d / f"{name}.npz", {**fitted, "meta": meta_array(align=al)})
    _npz(d / "huge_header.npz", {"meta": meta_array(),
                                 "depth": ({"descr": "<f4", "fortran_order": False,
                                            "shape": (100000, 200000)}, b"\0" * 1800)})
    _npz(d / "lying_header.npz", {"meta": meta_array(),
                                  "depth": ({"descr": "<f4", "fortran_order": False,
                                             "shape": (256, 512)}, b"\0" * 1800)})
    _npz(d / "meta_claim.npz", {"meta": ({"descr": "<U100000000", "fortran_order": False,
                                          "shape": ()}, b"\0" * 100)})
    _npz(d / "object_labels.npz", {"meta": meta_array(),
                                   "labels": np.array([[{"a": 1}] * 4] * 2, dtype=object)})
    _npz(d / "complex_depth.npz", {"meta": meta_array(),
                                   "depth": np.zeros((4, 8), np.complex64)})
    _npz(d / "many_members.npz", {"meta": meta_array(),
                                  **{f"m{i}": np.zeros(1) for i in range(40)}})
    _npz(d / "unknown_key.npz", {"meta": meta_array(), "depth": base["depth"],
                                 "weights": np.zeros(3)})
    _npz(d / "no_meta.npz", {"depth": base["depth"]})
    _npz(d / "no_rgb.npz", {"meta": meta_array(), "depth": base["depth"]})
    _npz(d / "meta_not_json.npz", {"meta": np.array("{nope"), "depth": base["depth"]})
    fitted_meta = {k: v for k, v in fitted.items() if k != "meta"}
    for name, extra in (("planes_stats_text", {"planes": "abc"}),
                        ("planes_stats_area_text", {"planes": [{"label": 1, "area": "x"}]}),
                        ("planes_stats_no_label", {"planes": [{"area": 0.1}]}),
                        ("planes_stats_area_null", {"planes": [{"label": 1, "area": None}]}),
                        ("scale_huge", {"scale": {"factor": 10 ** 400,
                                                  "camera_height_m": 1.6}}),
                        ("segments_huge", {"segments": {"ends": [[10 ** 400, 0, 0, 0, 0, 1]]}}),
                        ("boundary_huge", {"layout_boundary": {
                            "floor_lat": [10 ** 400, -0.5], "ceiling_lat": None}}),
                        ("scale_text", {"scale": "big"}),
                        ("scale_negative", {"scale": {"factor": -1, "camera_height_m": 1.6}}),
                        ("model_text", {"model": "popup-small"}),
                        ("source_number", {"source": 7})):
        _npz(d / f"{name}.npz", {**fitted_meta, "meta": meta_array(**extra)})
    (d / "data_badsynth").mkdir()
    _npz(d / "data_badsynth" / "scene.npz", {**base, "meta": meta_array(
        synth={"floor_plan": "abc", "camera_height": 1.5})})
    _npz(d / "shape_mismatch.npz", {"meta": meta_array(), "depth": base["depth"],
                                    "boundary": np.zeros((8, 16), np.float32)})
    _npz(d / "not_2to1.npz", {"meta": meta_array(), "depth": np.ones((8, 8), np.float32)})
    nan = base["depth"].copy()
    nan[3, 3] = -1
    _npz(d / "neg_depth.npz", {"meta": meta_array(), "depth": nan})
    _npz(d / "bad_normals.npz", {"meta": meta_array(), "depth": base["depth"],
                                 "normals": base["normals"] * 2})
    _bomb(d / "bomb.npz")
    (d / "empty.npz").write_bytes(b"")
    (d / "random.npz").write_bytes(os.urandom(4096))
    (d / "pk_random.npz").write_bytes(b"PK" + os.urandom(4096))
    (d / "truncated.npz").write_bytes((ROOT / "examples" / "room.npz").read_bytes()[:50000])

    (d / "huge.png").write_bytes(_png_header(16384, 32768))
    (d / "wide.png").write_bytes(_png_header(100000, 200000))
    (d / "zero.png").write_bytes(_png_header(0, 0))
    (d / "huge.jpg").write_bytes(_jpeg_header(40000, 60000))
    png = (ROOT / "examples" / "room.png").read_bytes()
    (d / "truncated.png").write_bytes(png[:len(png) // 3])
    (d / "garbage.jpg").write_bytes(b"\xff\xd8" + os.urandom(2000))
    (d / "text.png").write_bytes(b"hello, not an image\n")
    square = np.zeros((64, 64, 3), np.uint8)
    import cv2
    cv2.imwrite(str(d / "square.png"), square)
    (d / "dir.png").mkdir()
    (d / "folder").mkdir()
    np.save(d / "huge.npy", np.zeros(1, np.float32))  # rewritten with a lying header below
    with open(d / "huge.npy", "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": "<f4", "fortran_order": False,
                                                  "shape": (50000, 100000)})
        fh.write(b"\0" * 64)
    np.save(d / "objects.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    (d / "depth.txt").write_text("1 2 3\n")

    with open(d / "evil.pt", "wb") as fh:
        pickle.dump({"format": "popup-checkpoint-v1", "x": Evil(d / "PWNED")}, fh)
    (d / "run_evil").mkdir()
    shutil.copy(d / "evil.pt", d / "run_evil" / "last.pt")
    (d / "junk.pt").write_bytes(os.urandom(1000))
    (d / "junk.onnx").write_bytes(os.urandom(1000))
    (d / "data_empty").mkdir()
    (d / "export_out").mkdir()
    (d / "export_out" / "planes.json").mkdir()
    (d / "target.npz").write_bytes(PRECIOUS)
    os.symlink(d / "target.npz", d / "link.npz")
    return d


# id, argv (strings; {d} = the crafted folder, {out} = a pre-existing output file),
# exit code, pattern of the one line
CASES = [
    # checkpoints: nothing runs from data
    ("export-onnx pickle payload", ["export-onnx", "{d}/evil.pt", "-o", "{out}"], 2,
     r"not a readable popup checkpoint"),
    ("train --resume pickle payload", ["train", "--data", "{d}/data_empty", "--out",
                                       "{d}/run_evil", "--resume"], 2,
     r"not a readable popup checkpoint"),
    ("export-onnx random bytes", ["export-onnx", "{d}/junk.pt", "-o", "{out}"], 2,
     r"not a readable popup checkpoint"),
    ("export-onnx missing", ["export-onnx", "{d}/nope.pt", "-o", "{out}"], 2,
     r"not a readable popup checkpoint"),
    # outputs
    ("-o folder", ["segment", "{d}/room.npz", "-o", "{d}/folder"], 2, r"output is a folder"),
    ("-o in missing folder", ["segment", "{d}/room.npz", "-o", "{d}/nope/x.npz"], 2,
     r"output folder does not exist"),
    ("mesh -o folder", ["mesh", "{d}/fitted.npz", "-o", "{d}/folder"], 2,
     r"output is a folder|format"),
    ("preview -o folder", ["preview", "{d}/fitted.npz", "-o", "{d}/folder"], 2,
     r"output is a folder"),
    ("eval --json folder", ["eval", "{d}/fitted.npz", "--gt", "{d}/fitted.npz", "--json",
                            "{d}/folder"], 2, r"output is a folder"),
    ("export planes.json is a folder", ["export", "{d}/fitted.npz", "-o", "{d}/export_out"],
     2, r"planes.json is a folder"),
    ("export -o a file", ["export", "{d}/fitted.npz", "-o", "{out}"], 2,
     r"output must be a folder"),
    ("synth into a file", ["synth", "{out}", "--count", "1", "--size", "16x32"], 2,
     r"output must be a folder"),
    # memory bombs
    ("fit labels 2^31-1", ["fit", "{d}/labels_big.npz", "-o", "{out}"], 2,
     r"'labels' must be between 0 .* and the number of pixels"),
    ("preview labels 2^31-1", ["preview", "{d}/labels_big.npz", "-o", "{out}"], 2,
     r"'labels' must be between"),
    ("eval labels 2^31-1", ["eval", "{d}/labels_big.npz", "--gt", "{d}/fitted.npz"], 2,
     r"'labels' must be between"),
    ("mesh labels 2^31-1", ["mesh", "{d}/labels_big.npz", "-o", "{out}"], 2,
     r"'labels' must be between"),
    ("fit label 2^40", ["fit", "{d}/labels_2e40.npz", "-o", "{out}"], 2,
     r"between 0 .* got 0\.\.1099511627776"),
    ("segment zip bomb", ["segment", "{d}/bomb.npz", "-o", "{out}"], 2, r"over the limit"),
    ("preview zip bomb", ["preview", "{d}/bomb.npz", "-o", "{out}"], 2, r"over the limit"),
    ("mesh zip bomb", ["mesh", "{d}/bomb.npz", "-o", "{out}"], 2, r"over the limit"),
    ("npy header claims 80 GB", ["segment", "{d}/huge_header.npz", "-o", "{out}"], 2,
     r"over the limit"),
    ("npy header larger than member", ["segment", "{d}/lying_header.npz", "-o", "{out}"], 2,
     r"declares .* holds only"),
    ("meta claims 400 MB", ["segment", "{d}/meta_claim.npz", "-o", "{out}"], 2,
     r"'meta' must be a 0-d unicode array of at most"),
    ("predict PNG 16384x32768", ["predict", "{d}/huge.png", "-o", "{out}"], 2,
     r"16384x32768 = 536,870,912 pixels, over the limit"),
    ("predict PNG 200000x100000", ["predict", "{d}/wide.png", "-o", "{out}"], 2,
     r"over the limit"),
    ("predict PNG 0x0", ["predict", "{d}/zero.png", "-o", "{out}"], 2,
     r"not a readable image"),
    ("predict JPEG 40000x60000", ["predict", "{d}/huge.jpg", "-o", "{out}"], 2,
     r"over the limit"),
    ("import --rgb huge PNG", ["import", "--rgb", "{d}/huge.png", "-o", "{out}"], 2,
     r"over the limit"),
    ("import --depth huge npy", ["import", "--depth", "{d}/huge.npy", "-o", "{out}"], 2,
     r"over the limit"),
    ("import --depth pickled npy", ["import", "--depth", "{d}/objects.npy", "-o", "{out}"],
     2, r"never unpickles"),
    ("preview --width 100000", ["preview", "{d}/fitted.npz", "--width", "100000", "-o",
                                "{out}"], 2, r"--width must be ≤ 4096"),
    ("predict --size 100000x200000", ["predict", "{d}/square.png", "--size", "100000x200000",
                                      "-o", "{out}"], 2, r"size is 100000x200000"),
    ("run --size 100000x200000", ["run", "{d}/square.png", "--size", "100000x200000",
                                  "-o", "{d}/run_out"], 2, r"size is 100000x200000"),
    ("--max-pixels below the bundle", ["--max-pixels", "1000", "segment", "{d}/room.npz",
                                       "-o", "{out}"], 2, r"over the limit of 1,000"),
    ("--max-pixels 0", ["--max-pixels", "0", "segment", "{d}/room.npz"], 2,
     r"--max-pixels"),
    # inputs that are simply wrong
    ("predict folder named x.png", ["predict", "{d}/dir.png", "-o", "{out}"], 2,
     r"got a folder"),
    ("segment input folder", ["segment", "{d}/folder", "-o", "{out}"], 2, r"got a folder"),
    ("import --boundary folder", ["import", "--depth", "{d}/room.npz", "--boundary",
                                  "{d}/folder", "-o", "{out}"], 2, r"folder|unsupported"),
    ("derive --smooth 100001", ["derive", "{d}/room.npz", "--smooth", "100001", "-o",
                                "{out}"], 2, r"--smooth must be ≤ 255"),
    ("derive --smooth even", ["derive", "{d}/room.npz", "--smooth", "4", "-o", "{out}"], 2,
     r"--smooth must be odd"),
    ("predict truncated PNG", ["predict", "{d}/truncated.png", "-o", "{out}"], 2,
     r"not a readable image"),
    ("predict garbage JPEG", ["predict", "{d}/garbage.jpg", "-o", "{out}"], 2,
     r"not a readable image"),
    ("predict text as PNG", ["predict", "{d}/text.png", "-o", "{out}"], 2,
     r"not a readable image"),
    ("predict square image", ["predict", "{d}/square.png", "-o", "{out}"], 2,
     r"W = 2H"),
    ("segment random bytes starting PK", ["segment", "{d}/pk_random.npz", "-o", "{out}"], 2,
     r"not a readable bundle"),
    ("segment random bytes", ["segment", "{d}/random.npz", "-o", "{out}"], 2,
     r"not a bundle"),
    ("segment empty file", ["segment", "{d}/empty.npz", "-o", "{out}"], 2, r"empty file"),
    ("segment truncated bundle", ["segment", "{d}/truncated.npz", "-o", "{out}"], 2,
     r"not a readable bundle|truncated or corrupt"),
    ("segment missing file", ["segment", "{d}/nope.npz", "-o", "{out}"], 2, r"no such file"),
    ("pickled labels", ["fit", "{d}/object_labels.npz", "-o", "{out}"], 2,
     r"pickled object; popup never unpickles"),
    ("complex depth", ["segment", "{d}/complex_depth.npz", "-o", "{out}"], 2,
     r"unsupported dtype complex64"),
    ("40 members", ["segment", "{d}/many_members.npz", "-o", "{out}"], 2, r"at most 32"),
    ("unknown key", ["segment", "{d}/unknown_key.npz", "-o", "{out}"], 2,
     r"unknown key 'weights'"),
    ("no meta", ["segment", "{d}/no_meta.npz", "-o", "{out}"], 2, r"has no 'meta'"),
    ("meta not JSON", ["segment", "{d}/meta_not_json.npz", "-o", "{out}"], 2,
     r"not valid JSON"),
    # meta records later stages read (were internal errors: TypeError, ValueError,
    # AttributeError, KeyError)
    ("plane stats a string", ["layout", "{d}/planes_stats_text.npz", "-o", "{out}"], 2,
     r"meta\['planes'\] must be a list of plane records"),
    ("plane area a string", ["export", "{d}/planes_stats_area_text.npz", "-o", "{out}"], 2,
     r"meta\['planes'\] must be a list of plane records"),
    ("plane record without label", ["export", "{d}/planes_stats_no_label.npz", "-o",
                                    "{out}"], 2,
     r"integer 'label' ≥ 1"),
    ("plane area null", ["layout", "{d}/planes_stats_area_null.npz", "-o", "{out}"], 2,
     r"an 'area' number ≥ 0"),  # (was: NaN weights, a wrong layout)
    ("scale a huge integer", ["layout", "{d}/scale_huge.npz", "-o", "{out}"], 2,
     r"meta\['scale'\] must be an object with a positive 'factor'"),  # (was: OverflowError)
    ("boundary a huge integer", ["layout", "{d}/boundary_huge.npz", "-o", "{out}"], 2,
     r'meta "layout_boundary" is not'),  # (was: OverflowError)
    ("scale a string", ["preview", "{d}/scale_text.npz", "-o", "{out}"], 2,
     r"meta\['scale'\] must be an object with a positive 'factor'"),
    ("scale negative", ["layout", "{d}/scale_negative.npz", "-o", "{out}"], 2,
     r"meta\['scale'\] must be an object with a positive 'factor'"),
    ("model a string", ["preview", "{d}/model_text.npz", "-o", "{out}"], 2,
     r"meta\['model'\] must be an object with a string 'name'"),
    ("source a number", ["preview", "{d}/source_number.npz", "-o", "{out}"], 2,
     r"meta\['source'\] must be a string"),
    ("maps of two sizes", ["segment", "{d}/shape_mismatch.npz", "-o", "{out}"], 2,
     r"other maps are"),
    ("bundle not 2:1", ["segment", "{d}/not_2to1.npz", "-o", "{out}"], 2, r"W = 2H"),
    ("negative depth", ["segment", "{d}/neg_depth.npz", "-o", "{out}"], 2,
     r"negative values"),
    ("normals not unit", ["segment", "{d}/bad_normals.npz", "-o", "{out}"], 2,
     r"unit vectors"),
    ("planes with d < 0", ["mesh", "{d}/planes_neg_d.npz", "-o", "{out}"], 2,
     r"row 1 has d = -1; .* must be > 0"),
    ("train --data missing", ["train", "--data", "{d}/nope", "--out", "{d}/run_new"], 2,
     r"no such folder of training bundles"),
    ("train synth meta malformed", ["train", "--data", "{d}/data_badsynth", "--out",
                                    "{d}/run_new", "--val-count", "0"], 2,
     r"meta\['synth'\] must be an object: 'floor_plan' a list"),
    ("train --data empty", ["train", "--data", "{d}/data_empty", "--out", "{d}/run_new"], 2,
     r"no bundles"),
    ("predict --model missing", ["predict", "{d}/square.png", "--model", "{d}/nope.onnx",
                                 "-o", "{out}"], 2, r"no such model"),
    ("predict --model junk", ["predict", "{d}/square.png", "--model", "{d}/junk.onnx",
                              "-o", "{out}"], 2, r"not a loadable ONNX model"),
    ("eval --gt missing", ["eval", "{d}/fitted.npz", "--gt", "{d}/nope.npz"], 2,
     r"no such"),
    ("import --depth .txt", ["import", "--depth", "{d}/depth.txt", "-o", "{out}"], 2,
     r"unsupported file type '.txt'"),
    ("mesh unknown extension", ["mesh", "{d}/fitted.npz", "-o", "{d}/room.xyz"], 2,
     r"xyz|format"),
    ("run missing input", ["run", "{d}/nope.jpg", "-o", "{d}/run_out"], 2, r"no such"),
    # bad option values
    ("segment --threshold -1", ["segment", "{d}/room.npz", "--threshold", "-1", "-o",
                                "{out}"], 2, r"--threshold must be > 0"),
    ("segment --threshold nan", ["segment", "{d}/room.npz", "--threshold", "nan", "-o",
                                 "{out}"], 2, r"--threshold must be a finite number"),
    ("segment --min-area -1", ["segment", "{d}/room.npz", "--min-area", "-1", "-o",
                               "{out}"], 2, r"min_area must be a fraction"),
    ("fit --min-area -1", ["fit", "{d}/fitted.npz", "--min-area", "-1", "-o", "{out}"], 2,
     r"min_area must be a fraction"),
    ("fit --threshold 2", ["fit", "{d}/fitted.npz", "--threshold", "2", "-o", "{out}"], 2,
     r"--threshold must be < 1"),
    ("fit --camera-height 0", ["fit", "{d}/fitted.npz", "--camera-height", "0", "-o",
                               "{out}"], 2, r"--camera-height must be > 0"),
    ("fit --camera-height nan", ["fit", "{d}/fitted.npz", "--camera-height", "nan", "-o",
                                 "{out}"], 2, r"--camera-height must be a finite number"),
    ("predict --threads 0", ["predict", "{d}/square.png", "--threads", "0", "-o", "{out}"], 2,
     r"--threads must be ≥ 1"),
    ("predict --threads -5", ["predict", "{d}/square.png", "--threads", "-5", "-o", "{out}"],
     2, r"--threads must be ≥ 1"),
    ("eval --max-depth -1", ["eval", "{d}/fitted.npz", "--gt", "{d}/fitted.npz",
                             "--max-depth", "-1"], 2, r"--max-depth must be > 0"),
    ("fit --iterations 10^8", ["fit", "{d}/fitted.npz", "--iterations", "100000000", "-o",
                               "{out}"], 2, r"--iterations must be ≤ 100000"),
    ("import --depth-scale nan", ["import", "--depth", "{d}/room.npz", "--depth-scale", "nan",
                                  "-o", "{out}"], 2, r"--depth-scale must be a finite number"),
    ("train --lr nan", ["train", "--data", "{d}/data_empty", "--out", "{d}/run_new", "--lr",
                        "nan"], 2, r"--lr must be a finite number"),
    ("train --width 0", ["train", "--data", "{d}/data_empty", "--out", "{d}/run_new",
                         "--width", "0"], 2, r"--width must be > 0"),
    ("mesh --level 15", ["mesh", "{d}/fitted.npz", "--level", "15", "-o", "{out}"], 2,
     r"level must be in 0..10"),
    ("fit --prior cube", ["fit", "{d}/fitted.npz", "--prior", "cube", "-o", "{out}"], 2,
     r"prior must be one of"),
    ("align image to .npz", ["align", "{d}/square.png", "-o", "{out}"], 2,
     r"cannot tell the image format"),
    ("align huge PNG", ["align", "{d}/huge.png", "-o", "{d}/x.png"], 2, r"over the limit"),
    ("align bundle without rgb", ["align", "{d}/no_rgb.npz", "-o", "{out}"], 2,
     r"bundle has no 'rgb' \(needed by align\)"),
    # Typer's own usage errors, one line too
    ("mesh --level abc", ["mesh", "{d}/fitted.npz", "--level", "abc", "-o", "{out}"], 2,
     r"Invalid value for '--level'"),
    ("preview --width 0", ["preview", "{d}/fitted.npz", "--width", "0", "-o", "{out}"], 2,
     r"--width"),
    ("run --onto-shell 2", ["run", "{d}/square.png", "--onto-shell", "2", "-o",
                            "{d}/run_out"], 2, r"--onto-shell must lie between 0 and 1"),
    ("run --jobs 0", ["run", "{d}/square.png", "--jobs", "0", "-o", "{d}/run_out"], 2,
     r"--jobs"),
    ("synth --count 0", ["synth", "{d}/synth_out", "--count", "0"], 2, r"--count"),
    ("unknown option", ["fit", "{d}/fitted.npz", "--bogus"], 2, r"No such option: --bogus"),
    ("unknown command", ["frobnicate"], 2, r"No such command"),
    ("mesh --onto-shell layout of strings", ["mesh", "{d}/layout_strings.npz", "--onto-shell",
                                             "0.1", "-o", "{out}"], 2,
     r"^popup mesh: error: bundle's layout is not a popup layout: its polygon, floor_y"),
    ("mesh --shell layout without polygon", ["mesh", "{d}/layout_no_polygon.npz", "--shell",
                                             "-o", "{out}"], 2,
     r"bundle's layout is not a popup layout: it has no 'polygon' \(run popup layout again\)$"),
    ("preview layout upside down", ["preview", "{d}/layout_upside_down.npz", "-o", "{out}"],
     2, r"'floor_y' must be below the camera and 'ceiling_y' above it"),
    ("mesh --texture align not an object", ["mesh", "{d}/align_string.npz", "--texture",
                                            str(ROOT / "examples" / "room.png"), "-o", "{out}"],
     2, r"^popup mesh: error: bundle meta\['align'\] must be an object with a 3×3 rotation"),
    ("layout align a huge integer", ["layout", "{d}/align_huge.npz", "-o", "{out}"],
     2, r"meta\['align'\] must be an object with a 3×3 rotation"),  # (was: OverflowError)
    ("layout align not a rotation", ["layout", "{d}/align_not_rotation.npz", "-o", "{out}"],
     2, r"meta\['align'\] must be an object with a 3×3 rotation \(DESIGN.md §7\)$"),
    ("mesh --onto-shell walls of 2-d normals", ["mesh", "{d}/layout_flat_normals.npz",
                                                "--onto-shell", "0.1", "-o", "{out}"], 2,
     r"'walls' must hold one vertical wall per corner, each a unit normal"),
    ("mesh --shell a corner a huge integer", ["mesh", "{d}/layout_huge_corner.npz", "--shell",
                                              "-o", "{out}"], 2,
     r"are not the numbers DESIGN.md §8 gives them"),  # (was: OverflowError)
    ("layout segments a huge integer", ["layout", "{d}/segments_huge.npz", "-o", "{out}"], 2,
     r'meta "segments" is not'),  # (was: OverflowError)
    ("mesh --shell floor_y a string", ["mesh", "{d}/layout_string_floor.npz", "--shell",
                                       "-o", "{out}"], 2,
     r"are not the numbers DESIGN.md §8 gives them"),
    ("mesh --onto-shell 0", ["mesh", "{d}/layout_upside_down.npz", "--onto-shell", "0",
                             "-o", "{out}"], 2, r"shell tolerance must lie between 0 and 1"),
]


@pytest.fixture(scope="module")
def outcomes(d, tmp_path_factory):
    """Every case run once, as many at a time as there are cores (each in its own
    folder, each process under the memory limit); the crafted folder's listing
    before and after all of them."""
    import importlib.util
    from concurrent.futures import ThreadPoolExecutor

    have_torch = importlib.util.find_spec("torch") is not None
    root = tmp_path_factory.mktemp("cases")
    before = set(os.listdir(d))

    def run(item):
        i, (name, argv, code, pattern) = item
        if not have_torch and ("train" in argv or "export-onnx" in argv):
            return name, None
        work = root / f"case{i:03d}"
        work.mkdir()
        out = work / {"mesh": "out.glb", "preview": "out.png",
                      "export-onnx": "out.onnx"}.get(argv[0], "out.npz")
        out.write_bytes(PRECIOUS)
        proc = popup(*[a.format(d=d, out=out) for a in argv])
        return name, (proc, out, work)

    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as pool:
        results = dict(pool.map(run, enumerate(CASES)))
    return results, before, set(os.listdir(d))


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_hostile(case, d, outcomes):
    name, argv, code, pattern = case
    results, before, after = outcomes
    if results[name] is None:
        pytest.skip("needs torch (the train extra)")
    proc, out, work = results[name]
    err = proc.stderr.decode("utf-8", "replace")
    lines = [ln for ln in err.splitlines()  # (train's progress line before it reads the data
             if ln.strip() and not ln.startswith("popup train: loading ")]  # is not an error)
    assert proc.returncode == code, err
    assert len(lines) == 1, err
    assert re.match(r"popup( [a-z-]+)?: error: ", lines[0]), lines[0]
    assert re.search(pattern, lines[0]), lines[0]
    assert "Traceback" not in err and "allow_pickle" not in err
    assert out.read_bytes() == PRECIOUS  # a pre-existing output is untouched
    assert set(os.listdir(work)) == {out.name}
    assert after - before == set()  # no case left anything (temp files, PWNED) behind
    assert not (d / "PWNED").exists()
    assert proc.stdout == b""


def test_export_writes_nothing_when_a_file_fails(d):
    """export builds its files aside and renames them in: no partial folder."""
    assert sorted(os.listdir(d / "export_out")) == ["planes.json"]


def test_symlink_target_replaced_link_kept(d):
    link = d / "link.npz"
    proc = popup("segment", d / "room.npz", "-o", link)
    assert proc.returncode == 0, proc.stderr
    assert link.is_symlink() and os.readlink(link) == str(d / "target.npz")
    assert (d / "target.npz").read_bytes()[:2] == b"PK"


def test_dev_stdout_writes_down_the_pipe(d):
    proc = popup("segment", d / "room.npz", "-o", "/dev/stdout")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout[:2] == b"PK" and len(proc.stdout) > 100000


@pytest.mark.skipif(not os.access("/dev/full", os.W_OK), reason="no writable /dev/full")
def test_dev_full_is_one_line_and_stays_a_device(d):
    proc = popup("segment", d / "room.npz", "-o", "/dev/full")
    err = proc.stderr.decode()
    assert proc.returncode == 1, err
    assert err.strip().splitlines()[-1] == "popup segment: error: writing /dev/full failed: " \
                                           "No space left on device", err
    assert stat.S_ISCHR(os.stat("/dev/full").st_mode)


@pytest.mark.skipif(os.geteuid() != 0, reason="mknod needs root")
def test_character_device_written_directly(tmp_path, d):
    node = tmp_path / "n"
    os.mknod(node, 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # /dev/null's numbers
    proc = popup("segment", d / "room.npz", "-o", node)
    assert proc.returncode == 0, proc.stderr
    assert stat.S_ISCHR(os.lstat(node).st_mode)
    assert os.listdir(tmp_path) == ["n"]


def test_fifo_written_directly(tmp_path, d):
    fifo = tmp_path / "p"
    os.mkfifo(fifo)
    sink = tmp_path / "received"
    with open(sink, "wb") as fh:  # a file, not a pipe: cat must never block on its output
        reader = subprocess.Popen(["cat", str(fifo)], stdout=fh)
        proc = popup("segment", d / "room.npz", "-o", fifo)
        reader.wait(timeout=60)
    data = sink.read_bytes()
    assert proc.returncode == 0, proc.stderr
    assert data[:2] == b"PK" and stat.S_ISFIFO(os.lstat(fifo).st_mode)
    assert sorted(os.listdir(tmp_path)) == ["p", "received"]
    json.loads(str(np.load(io.BytesIO(data), allow_pickle=False)["meta"]))


def test_at_least_sixty_cases():
    assert len(CASES) >= 60
