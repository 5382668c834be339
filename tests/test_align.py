"""popup align (DESIGN.md §7): gravity and the Manhattan frame from vanishing points."""

from __future__ import annotations

import json
import re

import cv2
import numpy as np
import pytest

from conftest import run_popup
from popup_cli.align import (_rodrigues, align_bundle, align_panorama, bundle_segments,
                             find_alignment, segment_normals, segments_meta,
                             rotate_equirect)
from popup_cli.analytic import analytic_room
from popup_cli.sphere import equirect_rays


def _angle(a, b):
    return float(np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b)), abs(a @ b))))


def _tilted(rng):
    tilt = np.radians(rng.uniform(0, 20))
    az = rng.uniform(0, 2 * np.pi)
    yaw = rng.uniform(-np.pi, np.pi)
    axis = np.array([np.cos(az), 0, np.sin(az)])
    return _rodrigues(axis * tilt) @ _rodrigues(np.array([0, yaw, 0]))


@pytest.fixture(scope="module")
def tilted_scenes():
    """popup synth scenes with Manhattan plans rendered by a camera tilted up to
    20° at any yaw (ray-cast so, not resampled), with the true R."""
    from popup_cli.synth import synth_scene
    rng = np.random.default_rng(0)
    out = []
    for i in range(9):
        rot = _tilted(rng)
        b = synth_scene(5, i, size=(512, 1024), rotation=rot)
        if b.meta["synth"]["plan"] != "polygon":
            out.append((rot, b))
    return out


def test_gravity_and_yaw_on_tilted_synthetic_rooms(tilted_scenes):
    grav, yaw, refused = [], [], []
    for rot, b in tilted_scenes:
        info = find_alignment(b["rgb"])
        if not info.aligned:  # weak evidence: left as it is (the safe failure), one line
            assert info.reason.startswith("no consistent vertical"), info.reason
            refused.append(info.reason)
            continue
        est = info.rotation
        grav.append(_angle(est[1], rot[1]))
        d = est @ rot.T  # a yaw of a multiple of 90° when exact
        assert abs(d[1, 1] - 1) < 1e-3
        yaw.append(abs((np.degrees(np.arctan2(d[0, 2], d[0, 0])) + 45) % 90 - 45))
        assert abs(np.degrees(np.arctan2(est[0, 2], est[0, 0]))) <= 45.01  # smallest yaw
    assert len(grav) >= 6 and len(refused) <= 1, refused
    # the aims: gravity median ≤ 0.3°, worst ≤ 1°; yaw median ≤ 0.5°, worst ≤ 1°
    # (scene 6, a near-featureless white room, was 1.6° off while CLAHE made a false
    # edge along the ±180° seam)
    assert np.median(grav) <= 0.3 and max(grav) <= 1.0, grav
    assert np.median(yaw) <= 0.5 and max(yaw) <= 1.0, yaw


def test_rotation_is_proper_and_recorded(tilted_scenes):
    rot, b = tilted_scenes[0]
    info = align_bundle(b)
    r = np.array(b.meta["align"]["rotation"])
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-6) and np.linalg.det(r) > 0
    assert b.meta["align"]["lines"] == info.lines > 20
    assert b.meta["stages"][-1]["name"] == "align"
    # the aligned planes: floors and flat ceilings level, walls vertical (within 1°;
    # a sloped ceiling, far from both, is what it is)
    ny = np.abs(b["planes"][:, 1].astype(np.float64))
    near = (ny > np.cos(np.radians(3))) | (ny < np.sin(np.radians(3)))
    tilt = np.degrees(np.minimum(np.arcsin(np.minimum(ny, 1)), np.arccos(np.minimum(ny, 1))))
    assert near.sum() >= 4 and (tilt[near] < 1.0).all(), tilt[near]


def test_bundle_maps_follow_the_rotation():
    room = analytic_room(128, seed=4)
    rot = _rodrigues(np.array([0.1, 0.3, -0.05]))
    b = room
    before = b["planes"].copy()
    align_bundle(b, rotation=rot)
    assert np.allclose(b["planes"][:, :3], before[:, :3] @ rot.T, atol=1e-5)
    assert np.allclose(b["planes"][:, 3], before[:, 3])
    # depth is a range: unchanged along the rotated ray; plane depth exact
    rays = equirect_rays(128, 256)
    lab = b["labels"]
    n = b["planes"][np.maximum(lab, 1) - 1]
    exact = -n[..., 3] / np.einsum("ijk,ijk->ij", n[..., :3], rays)
    ok = (lab > 0) & (b["plane_depth"] > 0)
    assert np.median(np.abs(b["plane_depth"][ok] / exact[ok] - 1)) < 1e-4
    nb = np.einsum("ijk,ijk->ij", b["normals"], rays)
    assert (nb[np.linalg.norm(b["normals"], axis=-1) > 0] <= 1e-3).mean() > 0.99


def test_line_segments_turn_with_the_bundle_and_are_checked():
    """``meta["segments"]`` (the photo's line segments, for popup layout) turns with
    the bundle's maps; anything but rows of six numbers making two unit rays is one
    clear error."""
    from popup_cli.errors import InputError
    room = analytic_room(64, seed=4)
    ends = np.random.default_rng(3).normal(size=(5, 2, 3))
    ends /= np.linalg.norm(ends, axis=-1, keepdims=True)
    room.meta["segments"] = segments_meta(ends)
    rot = _rodrigues(np.array([0.1, 0.3, -0.05]))
    align_bundle(room, rotation=rot)
    np.testing.assert_allclose(bundle_segments(room.meta), ends @ rot.T, atol=2e-6)
    assert bundle_segments({}) is None
    shape = ('the bundle\'s meta "segments" is not {"ends": [[x0, y0, z0, x1, y1, z1], '
             '...]} with at most 50000 rows')
    unit = 'the bundle\'s meta "segments" holds ends that are not unit rays'
    for bad, why in (({"ends": [[1, 0, 0, 0, 1]]}, shape), ([[1, 0, 0, 0, 1, 0]], shape),
                     ({"ends": [[1, 0, 0, "0", 1, 0]]}, shape),
                     ({"ends": [[1, 0, 0, 0, True, 0]]}, shape),
                     ({"ends": [[2, 0, 0, 0, 1, 0]]}, unit),
                     ({"ends": [[float("nan"), 0, 0, 0, 1, 0]]}, shape),
                     ({"ends": [[10 ** 400, 0, 0, 0, 1, 0]]}, shape)):  # (was OverflowError)
        with pytest.raises(InputError, match=f"^{re.escape(why)}$"):
            bundle_segments({"segments": bad})


def test_predict_keeps_the_photos_line_segments_in_the_aligned_frame(tmp_path):
    """predict stores the line segments align found on the photo (at up to 1024
    columns, more than the bundle's 512), turned into the aligned frame: there the
    room's vertical edges are vertical, which in the tilted photo they are not."""
    from popup_cli.predict import predict_bundle
    from popup_cli.synth import synth_scene
    scene = synth_scene(5, 0, size=(512, 1024), rotation=_tilted(np.random.default_rng(0)))
    cv2.imwrite(str(tmp_path / "tilted.png"), cv2.cvtColor(scene["rgb"], cv2.COLOR_RGB2BGR))
    b = predict_bundle(tmp_path / "tilted.png")
    seg = bundle_segments(b.meta)
    assert len(seg) == b.meta["align"]["lines"] > 100
    normals, length = segment_normals(seg)

    def vertical_share(n):  # of the segments' length, on great circles through the vertical
        return float(length[np.abs(n[:, 1]) < np.sin(np.radians(0.5))].sum() / length.sum())

    r = np.asarray(b.meta["align"]["rotation"])
    # (measured 0.12 aligned, 0.045 in the input frame)
    assert vertical_share(normals) > max(0.1, 2.5 * vertical_share(normals @ r))
    unaligned = predict_bundle(tmp_path / "tilted.png", align=False)
    np.testing.assert_allclose(bundle_segments(unaligned.meta), seg @ r, atol=1e-5)
    # a bundle wider than the photo: LSD on its upsampled RGB does better, none are kept
    cv2.imwrite(str(tmp_path / "small.png"),
                cv2.resize(cv2.imread(str(tmp_path / "tilted.png")), (512, 256),
                           interpolation=cv2.INTER_AREA))
    assert "segments" not in predict_bundle(tmp_path / "small.png", size=(512, 1024)).meta


def test_resampling_round_trip():
    rng = np.random.default_rng(1)
    img = cv2.GaussianBlur(rng.integers(0, 255, (128, 256, 3)).astype(np.uint8), (0, 0), 4)
    rot = _rodrigues(np.array([0.2, -0.4, 0.1]))
    back = rotate_equirect(rotate_equirect(img, rot), rot.T)
    rows = slice(16, 112)  # away from the poles, where resampling blurs most
    err = np.abs(back[rows].astype(float) - img[rows]).mean()
    assert err < 1.5


def test_blank_image_is_left_alone(tmp_path):
    blank = np.full((256, 512, 3), 128, np.uint8)
    aligned, rot, info = align_panorama(blank)
    assert not info.aligned and "too few line segments" in info.reason
    assert np.array_equal(rot, np.eye(3)) and aligned is blank or np.array_equal(aligned, blank)
    cv2.imwrite(str(tmp_path / "blank.png"), blank)
    proc = run_popup("align", tmp_path / "blank.png", "-o", tmp_path / "out.png", "--json",
                     tmp_path / "a.json")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "popup align: warning: not aligned (too few line segments (0, need 20)); left as it is"]
    assert np.array_equal(cv2.imread(str(tmp_path / "out.png")), blank)
    assert json.loads((tmp_path / "a.json").read_text())["aligned"] is False


def test_cli_bundle_and_json_agree(tilted_scenes, tmp_path):
    from popup_cli.bundle import read_bundle, write_bundle
    rot, b = tilted_scenes[1]
    src = tmp_path / "t.npz"
    b2 = read_bundle(write_bundle(b, src) or src)
    proc = run_popup("align", src, "-o", tmp_path / "a.npz", "--json", tmp_path / "a.json")
    assert proc.returncode == 0, proc.stderr
    meta = read_bundle(tmp_path / "a.npz").meta["align"]
    assert meta == json.loads((tmp_path / "a.json").read_text())
    assert _angle(np.array(meta["rotation"])[1], rot[1]) < 1.0
    assert b2.shape == (512, 1024)


def test_cli_image_needs_an_image_output(tmp_path):
    cv2.imwrite(str(tmp_path / "p.png"), np.zeros((64, 128, 3), np.uint8))
    proc = run_popup("align", tmp_path / "p.png", "-o", tmp_path / "p.npz")
    assert proc.returncode == 2
    assert "cannot tell the image format" in proc.stderr


def test_mesh_back_in_the_input_frame(tmp_path):
    """mesh --frame input: the aligned mesh rotated by Rᵀ, vertex for vertex."""
    import trimesh

    from popup_cli.bundle import write_bundle
    room = analytic_room(64, seed=5)
    rot = _rodrigues(np.array([0.15, 0.5, 0.0]))
    align_bundle(room, rotation=rot)
    write_bundle(room, tmp_path / "a.npz")
    run_popup("mesh", tmp_path / "a.npz", "-o", tmp_path / "aligned.ply", "--level", "4",
              check=0)
    run_popup("mesh", tmp_path / "a.npz", "-o", tmp_path / "input.ply", "--level", "4",
              "--frame", "input", check=0)
    a = trimesh.load(tmp_path / "aligned.ply", process=False)
    b = trimesh.load(tmp_path / "input.ply", process=False)
    np.testing.assert_allclose(b.vertices, a.vertices @ rot, atol=1e-5)
    assert np.array_equal(a.faces, b.faces)
    proc = run_popup("mesh", tmp_path / "a.npz", "-o", tmp_path / "x.ply", "--frame", "cam")
    assert proc.returncode == 2 and "--frame must be aligned or input" in proc.stderr


def _drawn(kind, rng, h=512, w=1024):
    """A panorama with no 3D structure: blurred noise, straight lines, ellipses drawn in
    the image. Whatever lines it has were not made by a tilted camera, so an alignment
    may leave it (refused) or level it within 1°, never tilt it further."""
    if kind == "noise":
        img = cv2.GaussianBlur(rng.normal(128, 60, (h, w)).astype(np.float32), (0, 0),
                               float(rng.choice([1, 3, 8])))
    else:
        img = np.full((h, w), 128, np.float32)
        for _ in range(int(rng.integers(20, 150))):
            p = tuple(int(v) for v in rng.integers(0, [w, h]))
            if kind == "lines":
                q = tuple(int(a + b) for a, b in zip(p, rng.integers(-200, 200, 2)))
                cv2.line(img, p, q, float(rng.uniform(0, 255)), int(rng.integers(1, 4)))
            else:
                axes = tuple(int(v) for v in rng.integers(5, 120, 2))
                cv2.ellipse(img, p, axes, float(rng.uniform(0, 180)), 0, 360,
                            float(rng.uniform(0, 255)), int(rng.integers(1, 5)))
    return np.repeat(np.clip(img, 0, 255).astype(np.uint8)[..., None], 3, 2)


@pytest.mark.parametrize("kind", ["noise", "lines", "ellipses"])
def test_no_confident_wrong_rotation_from_drawn_images(kind):
    rng = np.random.default_rng(7)
    for _ in range(6):
        info = find_alignment(_drawn(kind, rng))
        if info.aligned:
            assert np.degrees(np.arccos(np.clip(info.rotation[1, 1], -1, 1))) <= 1.0
        else:
            assert info.reason.startswith(("no consistent vertical", "too few line")), info.reason


def test_wall_directions_are_where_the_lines_vanish():
    """Segments on great circles through the vertical, x, z and a 30° wall direction
    (in the aligned frame), seen by a tilted camera, among random ones: the wall
    directions are 0°, 90° (exactly: the frame's own axes) and 30°; a direction with
    three segments is not one."""
    from popup_cli.align import wall_directions
    rng = np.random.default_rng(3)
    rot = _tilted(rng)

    def through(v, k):  # k great-circle normals through direction v
        n = np.cross(np.asarray(v, float), rng.normal(size=(k, 3)))
        return n / np.linalg.norm(n, axis=1, keepdims=True)

    def horizontal(deg):
        t = np.radians(deg)
        return [np.cos(t), 0.0, np.sin(t)]

    noise = rng.normal(size=(100, 3))
    aligned = np.concatenate([through([0, 1, 0], 60), through(horizontal(0), 60),
                              through(horizontal(90), 50), through(horizontal(30), 40),
                              through(horizontal(60), 3),
                              noise / np.linalg.norm(noise, axis=1, keepdims=True)])
    weights = rng.uniform(0.02, 0.1, len(aligned))
    got = wall_directions(aligned @ rot, weights, rot)  # input-frame normals: Rᵀ·n
    assert sorted(got)[0] == 0.0 and 90.0 in got and len(got) == 3, got
    assert abs(sorted(got)[1] - 30.0) < 0.3, got


def test_real_rooms_lines_vanish_along_the_manhattan_axes_only():
    from pathlib import Path
    real = Path(__file__).resolve().parents[2] / "shared" / "real-panos"
    if not (real / "EVL_360_B.jpg").exists():
        pytest.skip("the real photos are not here")
    for name in ("EVL_360_B.jpg", "0001_rgb.jpg", "demo_aligned_rgb.png"):
        info = find_alignment(cv2.imread(str(real / name))[..., ::-1])
        assert info.manhattan and sorted(info.wall_directions) == [0.0, 90.0], name
        assert sorted(info.meta()["wall_directions_deg"]) == [0.0, 90.0]
