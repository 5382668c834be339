"""synth: exact, reproducible scenes that look like rooms."""

import numpy as np
import pytest

from conftest import run_popup
from popup_cli.bundle import bundle_from_bytes
from popup_cli.sphere import equirect_rays
from popup_cli.synth import synth_scene


@pytest.fixture(scope="module")
def scenes():
    # sparse (the default) and full furnishing: both exact
    return [synth_scene(7, i, size=(128, 256)) for i in range(6)] + \
        [synth_scene(7, i, size=(128, 256), furnish="full") for i in range(4)]


def test_planes_are_exact(scenes):
    for b in scenes:
        lab, planes = b["labels"], b["planes"]
        x = b["depth"][..., None] * equirect_rays(*lab.shape)
        m = lab > 0
        p = planes[lab[m] - 1]
        res = np.abs(np.einsum("ij,ij->i", x[m], p[:, :3]) + p[:, 3])
        assert res.max() < 1e-3  # < 1 mm
        assert set(np.unique(lab[m])) == set(range(1, len(planes) + 1))
        assert (planes[:, 3] > 0).all()


def test_normals_unit_facing_and_depth_everywhere(scenes):
    for b in scenes:
        n = b["normals"]
        np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1, atol=1e-5)
        assert (np.einsum("ijk,ijk->ij", n, equirect_rays(*n.shape[:2])) <= 1e-6).all()
        assert (b["depth"] > 0).all()  # a closed room
        lab = b["labels"]
        np.testing.assert_allclose(n[lab > 0], b["planes"][lab[lab > 0] - 1, :3], atol=1e-5)


def test_boundary_is_derived_from_the_exact_depth(scenes):
    from popup_cli.derive import derive
    b = scenes[0]
    np.testing.assert_array_equal(b["boundary"], derive(b["depth"]).boundary)


def test_variety(scenes):
    metas = [b.meta["synth"] for b in scenes]
    assert len({m["plan"] for m in metas}) >= 2
    assert all(1.0 <= m["camera_height"] <= 1.8 for m in metas)
    assert all(b["rgb"].std() > 10 for b in scenes)  # not flat colour


def test_same_seed_same_bytes(tmp_path):
    for d in ("a", "b"):
        run_popup("synth", tmp_path / d, "--count", "2", "--seed", "4", "--size", "64x128",
                  check=0)
    for name in ("scene_000000.npz", "scene_000001.npz", "scene_000001.png"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()
    b = bundle_from_bytes((tmp_path / "a" / "scene_000000.npz").read_bytes())
    assert {"rgb", "depth", "normals", "boundary", "labels", "planes"} <= set(b.arrays)
    other = run_popup("synth", tmp_path / "c", "--count", "1", "--seed", "5", "--size",
                      "64x128", check=0)
    assert other.returncode == 0
    assert (tmp_path / "c" / "scene_000000.npz").read_bytes() != \
        (tmp_path / "a" / "scene_000000.npz").read_bytes()


def test_synth_bad_size(tmp_path):
    proc = run_popup("synth", tmp_path / "x", "--size", "100x150")
    assert proc.returncode == 2 and "W = 2H" in proc.stderr


def test_room_sizes_home_and_large():
    """--rooms home (the default) makes rooms of real homes' sizes; large, popup synth's
    until v3 (popup-small v2's data): the same plan kind for the same scene, other sizes."""
    from popup_cli.polygon import polygon_area
    areas = {"home": [], "large": []}
    for i in range(8):
        home, large = (synth_scene(11, i, size=(32, 64), rooms=r) for r in ("home", "large"))
        mh, ml = home.meta["synth"], large.meta["synth"]
        assert mh["rooms"] == "home" and ml["rooms"] == "large"
        assert mh["plan"] == ml["plan"]
        areas["home"].append(polygon_area(np.array(mh["floor_plan"])))
        areas["large"].append(polygon_area(np.array(ml["floor_plan"])))
        assert 2.3 - 1.7 <= mh["ceiling_y"] <= 3.1 - 1.2
    assert 8 <= np.median(areas["home"]) <= 25 < 30 <= np.median(areas["large"]), areas
    assert synth_scene(11, 0, size=(32, 64)).meta["synth"]["rooms"] == "home"


def test_synth_bad_rooms(tmp_path):
    proc = run_popup("synth", tmp_path / "x", "--rooms", "castle", "--size", "32x64")
    assert proc.returncode == 2
    assert proc.stderr.strip() == "popup synth: error: --rooms must be one of home, large, " \
                                  "got 'castle'"


def test_full_furnishing_fills_the_room_and_sparse_is_unchanged(tmp_path):
    """furnish "full": more pieces and planes (pictures, a TV, a rug) in the same kind of
    room (the camera stands elsewhere: it keeps clear of the furniture); "sparse" draws exactly as before (its meta says
    nothing of furnishing)."""
    sparse = [synth_scene(7, i, size=(64, 128)) for i in range(6)]
    full = [synth_scene(7, i, size=(64, 128), furnish="full") for i in range(6)]
    for s, f in zip(sparse, full):
        assert "furnish" not in s.meta["synth"] and f.meta["synth"]["furnish"] == "full"
        for key in ("plan", "walls", "camera_height"):
            assert f.meta["synth"][key] == s.meta["synth"][key], key
    pieces = [sum(len(b.meta["synth"]["furniture"]) for b in bs) for bs in (sparse, full)]
    assert pieces[1] > 1.5 * pieces[0], pieces
    assert sum(len(f["planes"]) for f in full) > 1.1 * sum(len(s["planes"]) for s in sparse)
    bad = run_popup("synth", tmp_path / "x", "--furnish", "dense")
    assert bad.returncode == 2 and bad.stderr.strip() == \
        "popup synth: error: --furnish must be one of sparse, full, got 'dense'"
