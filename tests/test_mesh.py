import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from popup_cli.analytic import room_depth
from popup_cli.fit import fit_planes
from popup_cli.icosphere import icosphere, n_vertices
from popup_cli.mesh import build_mesh, export_glb, export_ply
from popup_cli.segment import segment_planes

VALIDATOR = Path(__file__).parent / "tools" / "validate_gltf.js"


@pytest.fixture(scope="module")
def fitted(room):
    labels, _ = segment_planes(room["boundary"], valid=room["depth"] > 0)
    return fit_planes(room["depth"], room["normals"], labels)


@pytest.fixture(scope="module")
def mesh(room, fitted):
    return build_mesh(fitted.plane_depth, labels=fitted.labels, planes=fitted.planes,
                      rgb=room["rgb"], level=6)


def test_vertices_sit_at_the_true_depth(mesh):
    dirs, _ = icosphere(6)
    true = room_depth(dirs, seed=3)
    r = np.linalg.norm(mesh.vertices[:len(dirs)], axis=1)  # the grid (then crack fills)
    rel = np.abs(r - true) / true
    assert np.median(rel) < 1e-5  # exact plane depth, not an interpolation
    assert np.mean(rel < 1e-3) > 0.97  # all but vertices on a plane edge
    assert mesh.info["n_faces_unknown_depth"] == 0


def test_faces_face_the_camera(mesh):
    t = mesh.vertices[mesh.faces].astype(np.float64)
    normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    assert (np.einsum("ij,ij->i", normal, t.mean(1)) < 0).all()


def test_occlusion_edges_are_cut_unless_kept(room, fitted):
    kw = dict(labels=fitted.labels, planes=fitted.planes, level=6)
    cut = build_mesh(fitted.plane_depth, **kw)
    kept = build_mesh(fitted.plane_depth, keep_occlusions=True, **kw)
    assert cut.info["n_faces_occlusion"] > 0  # the boxes occlude the walls
    assert len(kept.faces) == len(icosphere(6)[1])
    fill = cut.info["n_faces_crack_fill"]
    assert fill == cut.info["n_faces_occlusion"]
    assert len(cut.faces) == len(kept.faces) - cut.info["n_faces_occlusion"] + fill
    bare = build_mesh(fitted.plane_depth, fill_cracks=False, **kw)
    assert len(bare.faces) == len(kept.faces) - cut.info["n_faces_occlusion"]
    # each fill is a cut face again, along the same rays, at its far vertex's depth
    dirs, _ = icosphere(6)
    extra = cut.faces[len(bare.faces):]
    r = np.linalg.norm(cut.vertices[extra].astype(np.float64), axis=2)
    assert np.allclose(r, r[:, :1], rtol=1e-5)  # all three at one depth
    grid_r = np.linalg.norm(cut.vertices[:len(dirs)].astype(np.float64), axis=1)
    assert (r[:, 0] >= grid_r.min()).all()


def test_ply_reloads_in_open3d_and_trimesh(tmp_path, mesh):
    import open3d as o3d
    import trimesh

    path = tmp_path / "room.ply"
    path.write_bytes(export_ply(mesh))
    o = o3d.io.read_triangle_mesh(str(path))
    n_v = n_vertices(6) + 3 * mesh.info["n_faces_crack_fill"]
    assert len(o.vertices) == n_v and len(o.triangles) == len(mesh.faces)
    np.testing.assert_allclose(np.asarray(o.vertices), mesh.vertices, atol=1e-6)
    np.testing.assert_allclose(np.asarray(o.vertex_colors) * 255, mesh.colors, atol=0.51)
    t = trimesh.load(path, process=False)
    assert t.vertices.shape == (n_v, 3)
    np.testing.assert_array_equal(t.faces, mesh.faces)
    labels = t.metadata["_ply_raw"]["vertex"]["data"]["label"]
    np.testing.assert_array_equal(labels, mesh.labels)


def test_glb_round_trip(tmp_path, mesh):
    import trimesh

    path = tmp_path / "room.glb"
    path.write_bytes(export_glb(mesh))
    scene = trimesh.load(path, process=False)
    geom = next(iter(scene.geometry.values()))
    np.testing.assert_allclose(geom.vertices, mesh.vertices, atol=1e-6)
    assert len(geom.faces) == len(mesh.faces)


def _validator_available():
    return shutil.which("node") and subprocess.run(
        ["node", "-e", "require('gltf-validator')"], capture_output=True).returncode == 0


@pytest.mark.skipif(not os.environ.get("POPUP_REQUIRE_GLTF_VALIDATOR") and
                    not _validator_available(),
                    reason="Khronos glTF Validator (npm gltf-validator) not installed; "
                           ".ci/run installs it and sets POPUP_REQUIRE_GLTF_VALIDATOR=1")
@pytest.mark.parametrize("kind", ["vertex colours", "texture", "textured shell"])
def test_glb_passes_the_khronos_validator(tmp_path, mesh, room, kind):
    from popup_cli.mesh import texture_jpeg, with_texture_coords
    path = tmp_path / "room.glb"
    if kind == "texture":
        data = export_glb(with_texture_coords(mesh), texture_jpeg(room["rgb"]))
    elif kind == "textured shell":
        from popup_cli.atlas import textured_shell
        from popup_cli.layout import layout_bundle
        import copy
        own = type(room)(dict(room.arrays), copy.deepcopy(room.meta))  # the fixture is shared
        shell, atlas = textured_shell(layout_bundle(own), room["rgb"])
        data = export_glb(shell, texture_jpeg(atlas))
    else:
        data = export_glb(mesh)
    path.write_bytes(data)
    out = subprocess.run(["node", str(VALIDATOR), str(path)], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["numErrors"] == 0, report["messages"]
    assert report["numWarnings"] == 0, report["messages"]


def test_plane_colouring(room, fitted):
    m = build_mesh(fitted.plane_depth, labels=fitted.labels, planes=fitted.planes,
                   rgb=room["rgb"], level=4, color="planes")
    for k in np.unique(m.labels):
        cols = np.unique(m.colors[m.labels == k], axis=0)
        assert len(cols) == 1
    assert len(np.unique(m.colors, axis=0)) == len(np.unique(m.labels))


def test_depth_only_mesh(room):
    m = build_mesh(room["depth"], level=5)
    r = np.linalg.norm(m.vertices[:len(icosphere(5)[0])], axis=1)
    true = room_depth(icosphere(5)[0], seed=3)
    assert np.median(np.abs(r - true) / true) < 0.01


def test_textured_glb_from_the_camera(tmp_path, room, fitted):
    """The textured GLB, ray-cast from the camera's position along the six axes:
    no background shows through (crack fills), and the texture seen there is the
    panorama's own perspective view (mean colour within 5 grey levels; the seam
    and the poles included)."""
    import open3d as o3d
    import trimesh

    from popup_cli.mesh import texture_jpeg, with_texture_coords
    from popup_cli.render import look_at_rays
    from popup_cli.sphere import ray2lonlat, sample_equirect

    m = with_texture_coords(build_mesh(fitted.plane_depth, labels=fitted.labels,
                                       planes=fitted.planes, rgb=room["rgb"], level=7))
    path = tmp_path / "t.glb"
    path.write_bytes(export_glb(m, texture_jpeg(room["rgb"], quality=95)))
    g = next(iter(trimesh.load(path).geometry.values()))
    tex = np.asarray(g.visual.material.baseColorTexture)[..., :3].astype(np.float64)
    uv = np.asarray(g.visual.uv, np.float64)
    faces = np.asarray(g.faces, np.uint32)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.asarray(g.vertices, np.float32)),
                        o3d.core.Tensor(faces))
    h, w = tex.shape[:2]
    for target in ([0, 0, -1], [1, 0, 0], [0, 0, 1], [-1, 0, 0], [0, 1, 1e-3], [0, -1, 1e-3]):
        rays = look_at_rays(np.zeros(3), np.array(target, float), width=160, height=120)
        hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
        prim = hit["primitive_ids"].numpy().astype(np.int64).ravel()
        assert (prim != scene.INVALID_ID).all(), target  # no crack, no hole
        bu = hit["primitive_uvs"].numpy().reshape(-1, 2)
        f = faces[prim].astype(np.int64)
        t = (1 - bu.sum(1))[:, None] * uv[f[:, 0]] + bu[:, :1] * uv[f[:, 1]] + \
            bu[:, 1:] * uv[f[:, 2]]
        seen = tex[np.clip(((1 - t[:, 1]) * h).astype(int), 0, h - 1),
                   np.mod((t[:, 0] * w).astype(int), w)]
        lon, lat = ray2lonlat(rays[..., 3:].reshape(-1, 3))
        want = sample_equirect(room["rgb"], lon, lat)
        assert np.abs(seen.mean(0) - want.mean(0)).max() < 5, target
        assert np.median(np.abs(seen - want)) < 12, target


def test_obj_with_texture_round_trip(tmp_path, room, fitted):
    import trimesh

    from conftest import run_popup
    from popup_cli.bundle import Bundle, write_bundle
    b = Bundle({"rgb": room["rgb"], "depth": room["depth"], "plane_depth": fitted.plane_depth,
                "labels": fitted.labels, "planes": fitted.planes}, dict(room.meta))
    write_bundle(b, tmp_path / "f.npz")
    import cv2
    cv2.imwrite(str(tmp_path / "pano.png"), room["rgb"][..., ::-1])
    proc = run_popup("mesh", tmp_path / "f.npz", "--texture", tmp_path / "pano.png",
                     "--level", "5", "-o", tmp_path / "out" / "room.obj")
    assert proc.returncode == 2 and "output folder does not exist" in proc.stderr
    proc = run_popup("mesh", tmp_path / "f.npz", "--texture", tmp_path / "pano.png",
                     "--level", "5", "-o", tmp_path / "room.obj")
    assert proc.returncode == 0, proc.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.npz", "pano.png", "room.jpg",
                                                          "room.mtl", "room.obj"]
    assert "map_Kd room.jpg" in (tmp_path / "room.mtl").read_text()
    m = trimesh.load(tmp_path / "room.obj", process=False)
    ref = build_mesh(fitted.plane_depth, labels=fitted.labels, planes=fitted.planes, level=5)
    assert len(m.faces) == len(ref.faces)
    assert m.visual.uv.shape == (len(m.vertices), 2)
    assert (m.visual.uv[:, 1] >= 0).all() and (m.visual.uv[:, 1] <= 1).all()
    proc = run_popup("mesh", tmp_path / "f.npz", "--format", "obj")
    assert proc.returncode == 2 and "OBJ is several files" in proc.stderr


def test_no_fill_cracks_is_the_papers_cut(tmp_path, room_bytes):
    from conftest import run_popup
    seg = run_popup("segment", input=room_bytes, check=0)
    fit = run_popup("fit", input=seg.stdout, check=0)
    a = run_popup("mesh", "-", "-o", tmp_path / "a.ply", "--level", "5", input=fit.stdout,
                  check=0)
    b = run_popup("mesh", "-", "-o", tmp_path / "b.ply", "--level", "5", "--no-fill-cracks",
                  input=fit.stdout, check=0)
    import trimesh
    fa = len(trimesh.load(tmp_path / "a.ply", process=False).faces)
    fb = len(trimesh.load(tmp_path / "b.ply", process=False).faces)
    cut = int(b.stderr.split("level 5, ")[1].split(" occlusion")[0])
    assert cut > 0 and fa == fb + cut, (a.stderr, b.stderr)


def test_empty_mesh_exports():
    """A mesh without vertices (nothing known) still gives a valid, empty GLB."""
    from popup_cli.mesh import Mesh, with_texture_coords
    empty = Mesh(np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int32),
                 np.zeros((0, 3), np.uint8), np.zeros(0, np.int32))
    for data in (export_glb(empty), export_glb(with_texture_coords(empty), b"\xff\xd8\xff")):
        assert data[:4] == b"glTF" and int.from_bytes(data[8:12], "little") == len(data)
