"""The photo-textured room shell (`popup mesh --shell --texture`): a rectified chart of
the panorama per wall, floor and ceiling in one atlas."""

from __future__ import annotations

import numpy as np
import pytest

from popup_cli.analytic import analytic_room
from popup_cli.atlas import _hidden, textured_shell
from popup_cli.layout import layout_bundle
from popup_cli.polygon import polygon_area, triangulate

from conftest import run_popup


@pytest.fixture(scope="module")
def room_layout():
    room = analytic_room(256, seed=2)
    return room, layout_bundle(room)


def _views(mesh, atlas, size=96):
    """Ray-cast the textured mesh from the camera along the six axes (what a viewer
    shows there): list of (direction, seen colours (N, 3), primitive ids)."""
    import open3d as o3d

    from popup_cli.render import look_at_rays
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(mesh.vertices.astype(np.float32)),
                        o3d.core.Tensor(mesh.faces.astype(np.uint32)))
    h, w = atlas.shape[:2]
    out = []
    for target in ([0, 0, -1], [1, 0, 0], [0, 0, 1], [-1, 0, 0], [0, 1, 1e-3], [0, -1, 1e-3]):
        rays = look_at_rays(np.zeros(3), np.array(target, float), width=size, height=size)
        hit = scene.cast_rays(o3d.core.Tensor(rays))
        prim = hit["primitive_ids"].numpy().astype(np.int64).ravel()
        bu = hit["primitive_uvs"].numpy().reshape(-1, 2)
        f = mesh.faces[np.where(prim == scene.INVALID_ID, 0, prim)].astype(np.int64)
        uv = mesh.uv.astype(np.float64)
        t = (1 - bu.sum(1))[:, None] * uv[f[:, 0]] + bu[:, :1] * uv[f[:, 1]] + \
            bu[:, 1:] * uv[f[:, 2]]
        seen = atlas[np.clip((t[:, 1] * h).astype(int), 0, h - 1),
                     np.clip((t[:, 0] * w).astype(int), 0, w - 1)].astype(np.float64)
        out.append((rays[..., 3:].reshape(-1, 3), seen, prim, scene.INVALID_ID))
    return out


def test_from_the_camera_the_shell_shows_the_photo(room_layout):
    """From the camera's position a projective texture reproduces the panorama
    whatever the geometry: every view along the six axes is the panorama's crop."""
    from popup_cli.sphere import ray2lonlat, sample_equirect
    room, lay = room_layout
    mesh, atlas = textured_shell(lay, room["rgb"])
    assert mesh.uv.shape == (len(mesh.vertices), 2)
    assert (mesh.uv >= 0).all() and (mesh.uv <= 1).all()
    for dirs, seen, prim, invalid in _views(mesh, atlas):
        assert (prim != invalid).all()  # closed: no background from the camera
        lon, lat = ray2lonlat(dirs.astype(np.float64))
        want = sample_equirect(room["rgb"], lon, lat)
        assert np.abs(seen.mean(0) - want.mean(0)).max() < 4
        assert np.median(np.abs(seen - want)) < 10


def test_texels_follow_the_photo_resolution(room_layout):
    room, lay = room_layout
    _, small = textured_shell(lay, room["rgb"][::2, ::2].copy())
    _, large = textured_shell(lay, room["rgb"])
    assert large.shape[0] * large.shape[1] > 3 * small.shape[0] * small.shape[1]
    _, capped = textured_shell(lay, room["rgb"], max_side=256)
    assert max(capped.shape[:2]) <= 256


def test_what_the_camera_cannot_see_is_hidden():
    """An L-shaped room seen from inside one arm: the far end of the other arm is
    behind the corner."""
    poly = np.array([[-1, -1], [3, -1], [3, 3], [1, 3], [1, 1], [-1, 1]], float)
    floor = -1.5
    pts = np.array([[0.0, floor, 0.0], [2.0, floor, 0.0], [2.0, floor, 2.5],
                    [0.5, floor, 0.5], [1.5, floor, 2.9]])
    # (2, 2.5) in the far arm is hidden by the corner (1, 1) from the origin? the ray
    # from (0, 0) to (2, 2.5) crosses x = 1 at z = 1.25 > 1: through the wall x = 1
    np.testing.assert_array_equal(_hidden(poly, pts), [False, False, True, False, True])


def test_triangulate_covers_any_simple_polygon():
    rng = np.random.default_rng(0)
    for _ in range(20):  # star-shaped random polygons, convex or not
        ang = np.sort(rng.uniform(0, 2 * np.pi, rng.integers(4, 12)))
        r = rng.uniform(0.5, 2.0, len(ang))
        poly = np.c_[r * np.cos(ang), r * np.sin(ang)]
        tris = triangulate(poly)
        assert len(tris) == len(poly) - 2
        assert sum(polygon_area(poly[t]) for t in tris) == pytest.approx(polygon_area(poly))


def test_cli_textured_shell(tmp_path):
    import cv2
    import trimesh

    from popup_cli.bundle import read_bundle, write_bundle
    room = analytic_room(128, seed=4)
    write_bundle(room, tmp_path / "room.npz")
    cv2.imwrite(str(tmp_path / "pano.png"), room["rgb"][..., ::-1])
    run_popup("layout", tmp_path / "room.npz", "-o", tmp_path / "l.npz", check=0)
    proc = run_popup("mesh", tmp_path / "l.npz", "--shell", "--texture", tmp_path / "pano.png",
                     "-o", tmp_path / "shell.glb")
    assert proc.returncode == 0, proc.stderr
    g = next(iter(trimesh.load(tmp_path / "shell.glb").geometry.values()))
    assert g.visual.uv.shape == (len(g.vertices), 2)
    tex = np.asarray(g.visual.material.baseColorTexture)
    lay = read_bundle(tmp_path / "l.npz").meta["layout"]
    assert len(g.faces) == 2 * len(lay["polygon"]) + 2 * (len(lay["polygon"]) - 2)
    assert tex.shape[0] > 64 and tex.shape[1] > 64
    proc = run_popup("mesh", tmp_path / "l.npz", "--shell", "--texture", tmp_path / "pano.png",
                     "-o", tmp_path / "shell.obj")
    assert proc.returncode == 0, proc.stderr
    assert {"shell.obj", "shell.mtl", "shell.jpg"} <= {p.name for p in tmp_path.iterdir()}


def _direction_photo(h=128):
    """A panorama whose colour is its pixel's direction: any texel that shows the
    wrong place shows the wrong colour."""
    from popup_cli.sphere import equirect_rays
    return np.clip((equirect_rays(h, 2 * h) * 0.5 + 0.5) * 255, 0, 255).astype(np.uint8)


@pytest.mark.parametrize("poly", [
    [[-2, -1.5], [2, -1.5], [2, -1.5], [2, 1.5], [-2, 1.5]],  # a repeated corner
    [[-3, -2], [3, -2], [3, 3], [1.5, 3], [1.5, -0.5], [-1.5, -0.5], [-1.5, 3], [-3, 3]],  # U
], ids=["repeated corner", "U room"])
def test_face_edges_show_the_photo_in_rooms_with_hidden_parts(poly):
    """Texels the camera cannot see take the nearest visible texel's colour, and the
    padding around each face stays the plane's own extension, so bilinear filtering
    along the faces' edges does not blend in another colour (it did: a face's mean
    colour bled 85-115 grey levels into the edges of non-star-shaped rooms)."""
    from popup_cli.atlas import _hidden
    from popup_cli.polygon import ccw
    from popup_cli.sphere import ray2lonlat, sample_equirect
    photo = _direction_photo()
    m, atlas = textured_shell({"polygon": poly, "floor_y": -1.4, "ceiling_y": 1.1}, photo)
    h, w = atlas.shape[:2]
    V, F, UV = m.vertices.astype(float), m.faces, m.uv.astype(float)
    t = np.linspace(0.05, 0.95, 19)[:, None]
    errs = []
    for f in F:
        for a, b in ((0, 1), (1, 2), (2, 0)):
            p = V[f[a]] * (1 - t) + V[f[b]] * t
            uv = UV[f[a]] * (1 - t) + UV[f[b]] * t
            seen = ~_hidden(ccw(np.asarray(poly, float)), p)
            x, y = uv[:, 0] * w - 0.5, uv[:, 1] * h - 0.5
            x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
            fx, fy = (x - x0)[:, None], (y - y0)[:, None]

            def at(yy, xx):
                return atlas[np.clip(yy, 0, h - 1), np.clip(xx, 0, w - 1)].astype(float)
            got = at(y0, x0) * (1 - fx) * (1 - fy) + at(y0, x0 + 1) * fx * (1 - fy) + \
                at(y0 + 1, x0) * (1 - fx) * fy + at(y0 + 1, x0 + 1) * fx * fy
            want = sample_equirect(photo, *ray2lonlat(p / np.linalg.norm(p, axis=1,
                                                                          keepdims=True)))
            errs.append(np.abs(got - want).max(1)[seen])
    e = np.concatenate(errs)
    assert np.median(e) < 2 and np.percentile(e, 90) < 5, (np.median(e), np.percentile(e, 90))
