"""import/export: maps from and to other tools, round trips."""

import json

import numpy as np
import pytest

from conftest import run_popup
from popup_cli import maps
from popup_cli.bundle import bundle_from_bytes
from popup_cli.errors import InputError
from popup_cli.exchange import export_files, import_maps


@pytest.fixture(scope="module")
def exported(room, tmp_path_factory):
    folder = tmp_path_factory.mktemp("maps")
    for name, data in export_files(room).items():
        (folder / name).write_bytes(data)
    return folder


def test_export_writes_standard_files(exported, room):
    names = {p.name for p in exported.iterdir()}
    assert {"rgb.png", "depth.exr", "depth.png", "normals.exr", "normals.png", "boundary.exr",
            "boundary.png", "labels.png", "planes.json"} <= names
    d16 = maps.read_array(exported / "depth.png")
    assert d16.dtype == np.uint16
    np.testing.assert_allclose(d16 / 1000.0, room["depth"], atol=0.0006)
    np.testing.assert_array_equal(maps.read_array(exported / "labels.png"), room["labels"])
    doc = json.loads((exported / "planes.json").read_text())
    assert len(doc["planes"]) == len(room["planes"])
    np.testing.assert_allclose([p["d_m"] for p in doc["planes"]], room["planes"][:, 3],
                               rtol=1e-6)
    assert set(doc["planes"][0]) == {"label", "normal", "d_m", "area_sr", "n_pixels",
                                     "n_inliers", "rms_m", "segment"}
    n = maps.read_array(exported / "normals.exr")
    np.testing.assert_allclose(n, room["normals"], atol=1e-6)  # R, G, B = x, y, z


def test_import_round_trip_exact_from_exr(exported, room):
    b = import_maps(rgb=exported / "rgb.png", depth=exported / "depth.exr",
                    normals=exported / "normals.exr", boundary=exported / "boundary.exr")
    np.testing.assert_array_equal(b["rgb"], room["rgb"])
    np.testing.assert_array_equal(b["depth"], room["depth"])
    np.testing.assert_allclose(b["normals"], room["normals"], atol=1e-6)
    np.testing.assert_allclose(b["boundary"], room["boundary"], atol=1e-6)


def test_import_from_png_within_quantisation(exported, room):
    b = import_maps(depth=exported / "depth.png", normals=exported / "normals.png")
    np.testing.assert_allclose(b["depth"], room["depth"], atol=0.0006)  # millimetres
    ang = np.degrees(np.arccos(np.clip((b["normals"] * room["normals"]).sum(-1), -1, 1)))
    assert ang.max() < 0.8  # 8-bit (n+1)/2 colouring


def test_depth_scale_and_npy(tmp_path, room):
    np.save(tmp_path / "d.npy", (room["depth"] * 100).astype(np.float32))  # centimetres
    b = import_maps(depth=tmp_path / "d.npy", depth_scale=0.01)
    np.testing.assert_allclose(b["depth"], room["depth"], rtol=1e-6)


def test_resize_to_working_size(exported, room):
    b = import_maps(rgb=exported / "rgb.png", depth=exported / "depth.exr",
                    normals=exported / "normals.exr", size=(128, 256))
    assert b.shape == (128, 256)
    np.testing.assert_allclose(np.linalg.norm(b["normals"], axis=-1), 1, atol=1e-5)
    # nearest-neighbour depth: every value is one of the original values
    assert np.isin(b["depth"], room["depth"]).all()


def test_import_keeps_the_colour_panoramas_line_segments(tmp_path):
    """As predict does, import finds the colour panorama's line segments at its own
    resolution (a 512×1024 render with 256×512 depth: 1024 columns), for popup
    layout's edges, in ``meta["segments"]``; a panorama too small to search, or no
    narrower than the bundle, has none."""
    import cv2

    from popup_cli.align import bundle_segments, line_normals
    from popup_cli.synth import synth_scene
    photo = synth_scene(31, 12, size=(512, 1024), rooms="home")["rgb"]
    cv2.imwrite(str(tmp_path / "rgb.png"), cv2.cvtColor(photo, cv2.COLOR_RGB2BGR))
    small = synth_scene(31, 12, size=(256, 512), rooms="home")
    np.save(tmp_path / "d.npy", small["depth"])
    b = import_maps(rgb=tmp_path / "rgb.png", depth=tmp_path / "d.npy")
    assert b.shape == (256, 512)
    np.testing.assert_allclose(bundle_segments(b.meta), line_normals(photo)[2], atol=1e-6)
    cv2.imwrite(str(tmp_path / "tiny.png"), cv2.resize(photo, (128, 64)))
    assert "segments" not in import_maps(rgb=tmp_path / "tiny.png").meta
    # narrower than the bundle: LSD on the bundle's upsampled RGB does better
    cv2.imwrite(str(tmp_path / "half.png"), cv2.resize(photo[..., ::-1], (512, 256)))
    assert "segments" not in import_maps(rgb=tmp_path / "half.png", size=(512, 1024)).meta
    # as wide as the bundle: kept (no resampling; the layout need not run LSD)
    assert "segments" in import_maps(rgb=tmp_path / "rgb.png", size=(512, 1024)).meta


def test_flipped_normals_warn(tmp_path, room):
    np.save(tmp_path / "n.npy", -room["normals"])
    with pytest.warns(UserWarning, match="faced away from the camera and were flipped"):
        b = import_maps(normals=tmp_path / "n.npy")
    np.testing.assert_allclose(b["normals"], room["normals"], atol=1e-6)


def test_import_errors(tmp_path, room):
    import cv2
    cv2.imwrite(str(tmp_path / "square.png"), np.zeros((64, 64, 3), np.uint8))
    with pytest.raises(InputError, match=r"W = 2H, got 64x64"):
        import_maps(rgb=tmp_path / "square.png")
    (tmp_path / "broken.jpg").write_bytes(b"\xff\xd8\xff\xe0 not really a jpeg")
    with pytest.raises(InputError, match="not a readable image"):
        import_maps(rgb=tmp_path / "broken.jpg")
    np.save(tmp_path / "zero.npy", np.zeros((16, 32), np.float32))
    with pytest.raises(InputError, match="all depth is unknown"):
        import_maps(depth=tmp_path / "zero.npy")
    with pytest.raises(InputError, match="nothing to import"):
        import_maps()


def test_cli_import_then_export(tmp_path, exported):
    out = tmp_path / "scene.npz"
    run_popup("import", "--rgb", exported / "rgb.png", "--depth", exported / "depth.png",
              "--normals", exported / "normals.png", "--boundary", exported / "boundary.png",
              "--size", "128x256", "-o", out, check=0)
    b = bundle_from_bytes(out.read_bytes())
    assert b.shape == (128, 256) and b.meta["stages"][0]["name"] == "import"
    run_popup("export", out, "-o", tmp_path / "maps", check=0)
    assert (tmp_path / "maps" / "depth.exr").exists()
    proc = run_popup("import", "--rgb", tmp_path / "missing.jpg", "-o", tmp_path / "x.npz")
    assert proc.returncode == 2 and "no such file" in proc.stderr
    assert not (tmp_path / "x.npz").exists()
