"""The command line as a user meets it: pipes, files, exit codes, one-line errors."""

import io
import os
import pty
import subprocess
import sys

import numpy as np
import pytest

from conftest import ROOT, meta_array, npz_bytes, run_popup
from popup_cli.bundle import bundle_from_bytes


def one_line_error(proc, stage, pattern, code=2):
    import re
    assert proc.returncode == code, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith(f"popup {stage}: error: "), lines[0]
    assert re.search(pattern, lines[0]), lines[0]
    assert "Traceback" not in proc.stderr


def test_help_and_version():
    proc = run_popup("--help", check=0)
    for name in ("predict", "import", "export", "segment", "fit", "mesh", "derive", "synth",
                 "eval", "train", "export-onnx", "preview", "run"):
        assert f"  {name} ".encode() in proc.stdout, name
    assert run_popup("--version", check=0).stdout.decode().startswith("popup 0.")


def test_help_does_not_import_heavy_libraries():
    code = ("import sys; from popup_cli.cli import app; "
            "heavy = [m for m in ('open3d', 'onnxruntime', 'torch', 'cv2', 'skimage', "
            "'trimesh', 'scipy', 'numpy', 'distributed') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_chain_through_pipes(room_bytes, tmp_path):
    seg = run_popup("segment", input=room_bytes, check=0)
    assert "segments" in seg.stderr
    fit = run_popup("fit", "--seed", "1", input=seg.stdout, check=0)
    b = bundle_from_bytes(fit.stdout)
    assert {"labels", "planes", "plane_depth", "rgb"} <= set(b.arrays)
    assert [s["name"] for s in b.meta["stages"]] == ["segment", "fit"]
    assert len(b.meta["planes"]) == len(b["planes"])
    out = tmp_path / "room.glb"
    run_popup("mesh", "-", "-o", out, "--level", "5", input=fit.stdout, check=0)
    assert out.read_bytes()[:4] == b"glTF"
    ply = run_popup("mesh", "--format", "ply", "--level", "4", input=fit.stdout, check=0)
    assert ply.stdout.startswith(b"ply\nformat binary_little_endian 1.0\n")


def test_files_in_and_out(room_bytes, tmp_path):
    src = tmp_path / "in.npz"
    src.write_bytes(room_bytes)
    run_popup("segment", src, "-o", tmp_path / "seg.npz", check=0)
    run_popup("fit", tmp_path / "seg.npz", "-o", tmp_path / "fit.npz", "--camera-height",
              "1.6", check=0)
    b = bundle_from_bytes((tmp_path / "fit.npz").read_bytes())
    floor = b.meta["scale"]["floor_label"]
    assert b["planes"][floor - 1, 3] == pytest.approx(1.6, rel=1e-5)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fit.npz", "in.npz", "seg.npz"]


def test_open3d_method_from_the_cli(room_bytes):
    seg = run_popup("segment", input=room_bytes, check=0)
    fit = run_popup("fit", "--method", "open3d", input=seg.stdout, check=0)
    assert bundle_from_bytes(fit.stdout).meta["stages"][-1]["params"]["method"] == "open3d"


BAD_INPUTS = {
    "missing key": (npz_bytes(meta=meta_array(), depth=np.ones((4, 8), np.float32)),
                    r"bundle has no 'boundary' \(needed by segment\)"),
    "mismatched shapes": (npz_bytes(meta=meta_array(), depth=np.ones((4, 8), np.float32),
                                    boundary=np.ones((8, 16), np.float32)),
                          r"'boundary' is 8x16 but other maps are 4x8"),
    "not 2:1": (npz_bytes(meta=meta_array(), boundary=np.ones((4, 6), np.float32)),
                r"W = 2H, got 4x6"),
    "not an npz": (b"hello, I am text\n", r"not a bundle \(.npz\)"),
    "truncated": (npz_bytes(meta=meta_array(), boundary=np.ones((64, 128), np.float32))[:3000],
                  r"not a readable bundle|truncated or corrupt"),
    "pickled": (None, r"holds a pickled object; popup never unpickles"),
    "empty stdin": (b"", r"empty input on stdin"),
    "all depth unknown": (npz_bytes(meta=meta_array(), depth=np.zeros((4, 8), np.float32),
                                    boundary=np.ones((4, 8), np.float32)),
                          r"all depth is unknown"),
    "NaN": (npz_bytes(meta=meta_array(), boundary=np.full((4, 8), np.nan, np.float32)),
            r"'boundary' has NaN or Inf values"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_gets_one_line_and_exit_2(case, tmp_path):
    data, pattern = BAD_INPUTS[case]
    if data is None:
        buf = io.BytesIO()
        np.savez(buf, meta=meta_array(), boundary=np.array([object()], dtype=object))
        data = buf.getvalue()
    out = tmp_path / "out.npz"
    proc = run_popup("segment", "-", "-o", out, input=data)
    one_line_error(proc, "segment", pattern)
    assert not out.exists() and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("stage, args", [("fit", []), ("mesh", ["-o", "x.glb"])])
def test_each_stage_checks_its_keys(stage, args, tmp_path):
    data = npz_bytes(meta=meta_array(), boundary=np.ones((4, 8), np.float32))
    proc = run_popup(stage, "-", *[a if a != "x.glb" else tmp_path / a for a in args],
                     input=data)
    one_line_error(proc, stage, r"bundle has no 'depth")
    assert list(tmp_path.iterdir()) == []


def test_missing_file_and_unknown_format(tmp_path, room_bytes):
    one_line_error(run_popup("fit", tmp_path / "nope.npz"), "fit", r"no such file")
    one_line_error(run_popup("mesh", "-", "-o", tmp_path / "room.stl", input=room_bytes),
                   "mesh", r"cannot tell the mesh format")


def test_bad_option_values(room_bytes):
    one_line_error(run_popup("fit", "--method", "magic", input=room_bytes), "fit",
                   r"bundle has no 'labels'|method must be one of")
    seg = run_popup("segment", input=room_bytes, check=0).stdout
    one_line_error(run_popup("fit", "--method", "magic", input=seg), "fit",
                   r"method must be one of ransac, open3d")
    one_line_error(run_popup("segment", "--min-area", "3", input=room_bytes), "segment",
                   r"min_area must be a fraction")
    assert run_popup("fit", "--iterations", "0", input=seg).returncode == 2  # typer's check


def _run_on_terminal(args, data):
    """Run popup with stdout on a pseudo-terminal; return (exit code, stderr)."""
    master, slave = pty.openpty()
    proc = subprocess.run([sys.executable, "-m", "popup_cli", *args], input=data,
                          stdout=slave, stderr=subprocess.PIPE, cwd=ROOT)
    os.close(slave)
    os.close(master)
    return proc.returncode, proc.stderr.decode()


@pytest.mark.parametrize("args", [["segment"], ["mesh", "--format", "ply"]])
def test_no_binary_on_a_terminal(args, room_bytes):
    code, err = _run_on_terminal(args, room_bytes)
    assert code == 2
    assert "refusing to write a binary" in err and "-o FILE" in err
    assert len(err.strip().splitlines()) == 1


def test_constant_boundary_is_a_warning_not_a_crash(tmp_path):
    data = npz_bytes(meta=meta_array(), depth=np.ones((8, 16), np.float32),
                     boundary=np.zeros((8, 16), np.float32))
    proc = run_popup("segment", input=data, check=0)
    assert "popup segment: warning: the boundary map is constant" in proc.stderr
    assert (bundle_from_bytes(proc.stdout)["labels"] == 1).all()


def test_camera_height_without_floor_fails_with_exit_1(tmp_path):
    h, w = 32, 64
    from popup_cli.sphere import equirect_rays
    rays = equirect_rays(h, w)
    up = rays[..., 1] > 0.3  # only a ceiling 2 m above the camera is seen: no floor
    depth = np.where(up, 2.0 / np.maximum(rays[..., 1], 1e-6), 0).astype(np.float32)
    normals = np.where(up[..., None], np.float32([0, -1, 0]), 0).astype(np.float32)
    labels = up.astype(np.int32)
    data = npz_bytes(meta=meta_array(), depth=depth, normals=normals, labels=labels)
    one_line_error(run_popup("fit", "--camera-height", "1.5", input=data), "fit",
                   r"no floor plane found", code=1)
