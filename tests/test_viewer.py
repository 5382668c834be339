"""The GLB in a real viewer: three.js in headless Chromium renders popup's mesh from the
camera's position along the six axes, and each view must be the panorama's own
perspective crop (colours as glTF viewers decode them, the material shown as the
photo, no background through cracks). `.ci/run` installs the browser and the npm
packages and sets POPUP_REQUIRE_VIEWER=1, so there the test never skips."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from popup_cli.fit import fit_planes
from popup_cli.mesh import build_mesh, export_glb, texture_jpeg, with_texture_coords
from popup_cli.render import look_at_rays
from popup_cli.segment import segment_planes
from popup_cli.sphere import ray2lonlat, sample_equirect

RENDER = Path(__file__).parent / "tools" / "render_glb_three.mjs"
SIZE = 128


def _viewer_available():
    browser = any(shutil.which(n) for n in ("chromium-headless-shell", "chromium",
                                            "chromium-browser")) or os.environ.get("CHROMIUM")
    return bool(browser and shutil.which("node")) and subprocess.run(
        ["node", "-e", "require('three'); require('puppeteer-core')"],
        capture_output=True, cwd=RENDER.parent).returncode == 0


pytestmark = pytest.mark.skipif(
    not os.environ.get("POPUP_REQUIRE_VIEWER") and not _viewer_available(),
    reason="three.js viewer check needs node, npm's three + puppeteer-core and Chromium "
           "(apt chromium-headless-shell); .ci/run installs them, sets POPUP_REQUIRE_VIEWER=1")


@pytest.fixture(scope="module")
def room_mesh(room):
    labels, _ = segment_planes(room["boundary"], valid=room["depth"] > 0)
    f = fit_planes(room["depth"], room["normals"], labels)
    return build_mesh(f.plane_depth, labels=f.labels, planes=f.planes, rgb=room["rgb"],
                      level=7)


def _render(glb_bytes, tmp_path):
    import cv2
    path = tmp_path / "room.glb"
    path.write_bytes(glb_bytes)
    out = subprocess.run(["node", str(RENDER), str(path), str(tmp_path / "views"), str(SIZE)],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    views = json.loads(out.stdout)
    assert [v["name"] for v in views] == ["pz", "nz", "px", "nx", "py", "ny"]
    for v in views:
        v["image"] = cv2.imread(v["file"], cv2.IMREAD_COLOR)[..., ::-1].astype(np.float64)
    return views


def _crop(rgb, view):
    rays = look_at_rays(np.zeros(3), np.array(view["dir"], float), width=SIZE, height=SIZE,
                        up=view["up"])
    lon, lat = ray2lonlat(rays[..., 3:].reshape(-1, 3).astype(np.float64))
    return sample_equirect(rgb, lon, lat).reshape(SIZE, SIZE, 3)


@pytest.mark.parametrize("kind", ["vertex colours", "texture", "textured shell"])
def test_three_js_shows_the_panorama_from_the_camera(room, room_mesh, tmp_path, kind):
    if kind == "texture":
        glb = export_glb(with_texture_coords(room_mesh), texture_jpeg(room["rgb"], quality=95))
    elif kind == "textured shell":  # a few large faces, an atlas of rectified charts
        from popup_cli.atlas import textured_shell
        from popup_cli.layout import layout_bundle
        import copy
        own = type(room)(dict(room.arrays), copy.deepcopy(room.meta))  # the fixture is shared
        shell, atlas = textured_shell(layout_bundle(own), room["rgb"])
        glb = export_glb(shell, texture_jpeg(atlas, quality=95))
    else:
        glb = export_glb(room_mesh)
    for view in _render(glb, tmp_path):
        img, want = view["image"], _crop(room["rgb"], view)
        background = (img == (255, 0, 255)).all(-1)
        assert background.sum() == 0, (view["name"], int(background.sum()))
        diff = img.reshape(-1, 3).mean(0) - want.reshape(-1, 3).mean(0)
        assert np.abs(diff).max() < 5, (view["name"], diff)  # linear COLOR_0, sRGB texture
        assert np.median(np.abs(img - want)) < 12, view["name"]  # the same picture
        far = (np.abs(img - want).max(-1) > 40).mean()  # no wrong patch anywhere
        assert far < 0.01, (view["name"], far)


def test_the_check_sees_washed_out_colours(room, room_mesh, tmp_path):
    """The check can fail: sRGB bytes written into COLOR_0 as if they were linear (the
    bug of issue 14) come out far too bright in three.js."""
    import dataclasses

    raw = dataclasses.replace(room_mesh, colors=_linear_to_srgb_bytes(room_mesh.colors))
    views = _render(export_glb(raw), tmp_path)
    diffs = [np.abs(v["image"].mean((0, 1)) - _crop(room["rgb"], v).mean((0, 1))).max()
             for v in views]
    assert min(diffs) > 20, diffs


def _linear_to_srgb_bytes(colors):
    """The inverse of glTF's decoding: bytes that export_glb's sRGB → linear step turns
    back into the input bytes, so COLOR_0 holds the photo's sRGB values."""
    c = np.asarray(colors, np.float64) / 255.0
    s = np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)
    return np.clip(np.round(s * 255), 0, 255).astype(np.uint8)
