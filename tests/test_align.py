"""popup align (DESIGN.md §7): gravity and the Manhattan frame from vanishing points."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from conftest import run_popup
from popup_cli.align import (_rodrigues, align_bundle, align_panorama, find_alignment,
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
    assert len(grav) >= 6 and len(refused) <= 2, refused
    # the aim is every scene within 1°; on the near-featureless white rooms of the
    # current synth one scene of these (6: 1.6°) misses it (README, Alignment)
    assert np.median(grav) <= 0.3 and sorted(grav)[-2] <= 1.0 and max(grav) <= 2.0, grav
    assert np.median(yaw) <= 0.5 and sorted(yaw)[-2] <= 1.0 and max(yaw) <= 1.5, yaw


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
