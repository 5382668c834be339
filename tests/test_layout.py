"""popup layout (DESIGN.md §8): the room shell, the floor plan, the shell mesh."""

from __future__ import annotations

import copy
import json
import math
import re

import cv2
import numpy as np
import pytest

from conftest import run_popup
from popup_cli.analytic import add_noise, analytic_room
from popup_cli.bundle import Bundle, bundle_to_bytes
from popup_cli.fit import fit_bundle
from popup_cli.layout import layout_bundle, plan_png, plan_svg, polygon_iou, shell_mesh
from popup_cli.segment import segment_bundle


def _iou3d(lay, truth):
    a = truth.meta["analytic"]
    inter2 = polygon_iou(lay["polygon"], a["floor_plan"])
    area_t = _area(np.array(a["floor_plan"]))
    area_l = lay["area"]
    i_area = inter2 * (area_t + area_l) / (1 + inter2)  # from IoU = I / (A + B − I)
    ht = a["ceiling_y"] + a["camera_height"]
    hl = lay["ceiling_y"] - lay["floor_y"]
    hi = min(a["ceiling_y"], lay["ceiling_y"]) - max(-a["camera_height"], lay["floor_y"])
    inter = i_area * hi
    return inter / (area_t * ht + area_l * hl - inter)


def _area(p):
    x, z = p[:, 0], p[:, 1]
    return abs(0.5 * (np.dot(x, np.roll(z, -1)) - np.dot(z, np.roll(x, -1))))


def _through_the_chain(b, truth):
    """segment | fit | layout (metric) of a degraded copy of ``truth``."""
    for key in ("labels", "planes"):
        b.arrays.pop(key)
    segment_bundle(b)
    fit_bundle(b, rng=0)
    return layout_bundle(b, camera_height=truth.meta["analytic"]["camera_height"])


def _corner_error(lay, truth):
    """Largest distance from a true corner to the nearest layout corner (m); lay and
    truth: a layout dict and an analytic room, or two polygons."""
    t = np.array(truth.meta["analytic"]["floor_plan"] if hasattr(truth, "meta") else truth)
    p = np.array(lay["polygon"] if isinstance(lay, dict) else lay)
    return float(np.linalg.norm(t[:, None] - p[None], axis=-1).min(1).max())


@pytest.mark.parametrize("seed", range(6))
def test_exact_maps(seed):
    truth = analytic_room(256, seed=seed)
    lay = layout_bundle(analytic_room(256, seed=seed),
                        camera_height=truth.meta["analytic"]["camera_height"])
    assert polygon_iou(lay["polygon"], truth.meta["analytic"]["floor_plan"]) >= 0.97
    assert _iou3d(lay, truth) >= 0.95
    assert _corner_error(lay, truth) <= 0.05
    true_area = _area(np.array(truth.meta["analytic"]["floor_plan"]))
    assert abs(lay["area"] / true_area - 1) <= 0.03
    assert lay["metric"] and len(lay["walls"]) == len(truth.meta["analytic"]["floor_plan"])
    assert abs(lay["ceiling_y"] - truth.meta["analytic"]["ceiling_y"]) < 1e-3


@pytest.mark.parametrize("seed", range(6))
def test_noisy_maps_through_segment_and_fit(seed):
    truth = analytic_room(256, seed=seed)
    lay = _through_the_chain(add_noise(analytic_room(256, seed=seed), seed=seed, gaps=12),
                             truth)
    assert polygon_iou(lay["polygon"], truth.meta["analytic"]["floor_plan"]) >= 0.97
    assert _corner_error(lay, truth) <= 0.05
    true_area = _area(np.array(truth.meta["analytic"]["floor_plan"]))
    assert abs(lay["area"] / true_area - 1) <= 0.03


def test_units_of_camera_height_without_scale():
    truth = analytic_room(128, seed=2)
    lay = layout_bundle(analytic_room(128, seed=2))
    h = truth.meta["analytic"]["camera_height"]
    assert not lay["metric"] and lay["camera_height"] == 1.0 and lay["floor_y"] == -1.0
    np.testing.assert_allclose(lay["area"] * h * h,
                               _area(np.array(truth.meta["analytic"]["floor_plan"])),
                               rtol=0.01)


def test_layout_depth_matches_the_room():
    """Where the exact depth sees the room's own shell (walls, floor, ceiling, no
    furniture), layout_depth equals it."""
    truth = analytic_room(128, seed=1, n_boxes=0)
    b = analytic_room(128, seed=1, n_boxes=0)
    layout_bundle(b)
    rel = np.abs(b["layout_depth"] / truth["depth"] - 1)
    assert np.median(rel) < 1e-3 and (rel < 0.01).mean() > 0.97


def test_onto_shell_puts_the_rooms_own_pixels_on_its_shell(tmp_path):
    """mesh --onto-shell: pixels near the shell take its depth and one plane per
    surface (floor, ceiling, each wall); furniture keeps its own depth and planes."""
    from popup_cli.layout import onto_shell, shell_planes
    from popup_cli.mesh import mesh_bundle
    bare = analytic_room(128, seed=1, n_boxes=0)
    lay = layout_bundle(bare)
    d, lab, planes = onto_shell(bare, 0.05)
    k = len(bare["planes"])
    assert (lab > k).mean() > 0.97 and planes.shape == (k + 2 + len(lay["walls"]), 4)
    np.testing.assert_allclose(planes[k:, :3], shell_planes(lay)[:, :3], atol=1e-6)
    snapped = lab > k
    np.testing.assert_array_equal(d[snapped], bare["layout_depth"][snapped])
    # each snapped pixel's point lies on its own shell plane
    from popup_cli.sphere import equirect_rays
    pts = equirect_rays(*d.shape)[snapped] * d[snapped][:, None]
    pl = planes[lab[snapped] - 1]
    assert np.abs((pts * pl[:, :3]).sum(1) + pl[:, 3]).max() < 1e-3 * d.max()
    floor = planes[k]
    assert floor[1] == 1 and floor[3] == pytest.approx(-lay["floor_y"] / lay["unit_scale"])
    # furniture (the boxes, well in front of the walls) keeps its own depth
    room = analytic_room(128, seed=1)
    layout_bundle(room)
    d2, lab2, _ = onto_shell(room, 0.05)
    box = room["depth"] < 0.8 * room["layout_depth"]
    assert box.mean() > 0.01 and (lab2[box] <= len(room["planes"])).all()
    np.testing.assert_array_equal(d2[box], room["depth"][box])  # (not fitted: its depth)
    assert len(mesh_bundle(room, onto_shell=0.05).faces) > 0
    # from the command line; a bundle without a layout is refused with one line
    src, out = tmp_path / "b.npz", tmp_path / "m.ply"
    src.write_bytes(bundle_to_bytes(analytic_room(64, seed=1)))
    r = run_popup("mesh", src, "--onto-shell", "0.1", "-o", out)
    assert r.returncode == 2 and not out.exists()
    assert r.stderr.strip() == ("popup mesh: error: bundle has no layout (needed to snap "
                                "onto the shell): run popup layout first")
    assert run_popup("layout", src, "-o", tmp_path / "l.npz").returncode == 0
    assert run_popup("mesh", tmp_path / "l.npz", "--onto-shell", "0.1", "-o", out
                     ).returncode == 0 and out.stat().st_size > 0
    r = run_popup("mesh", tmp_path / "l.npz", "--onto-shell", "1.5", "-o", out)
    assert r.returncode == 2 and "between 0 and 1" in r.stderr


def test_shell_mesh_is_closed():
    b = analytic_room(128, seed=3)
    lay = layout_bundle(b)
    m = shell_mesh(lay, b["rgb"])
    import trimesh
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    assert tm.is_watertight and tm.is_winding_consistent
    assert 10 <= len(m.faces) <= 500
    # every face looks towards the camera (inside the room)
    tri = m.vertices[m.faces]
    nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    assert (np.einsum("ij,ij->i", nrm, -tri.mean(1)) > 0).all()
    np.testing.assert_allclose(abs(tm.volume),
                               lay["area"] * (lay["ceiling_y"] - lay["floor_y"]), rtol=1e-4)


def test_manhattan_forces_right_angles():
    b = analytic_room(128, seed=0)  # chamfered corners
    lay = layout_bundle(b, mode="manhattan")
    n = np.array([w["normal"] for w in lay["walls"]])
    assert np.all(np.isclose(np.abs(n[:, [0, 2]]).max(1), 1, atol=1e-6))
    assert lay["manhattan"]


def test_plans_render(tmp_path):
    lay = layout_bundle(analytic_room(64, seed=1))
    svg = plan_svg(lay, "room & co")
    assert svg.startswith("<svg") and "room &amp; co" in svg
    assert svg.count("<text") >= len(lay["walls"]) + 3
    img = cv2.imdecode(np.frombuffer(plan_png(lay), np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (920, 800, 3) and (img < 100).any()


def test_png_plans_scale_bar_is_labelled_at_both_ends():
    # as in the SVG: "0" under the bar's start, its length centred under its end (the
    # PNG once wrote both next to the start)
    from popup_cli.layout import PLAN_SIZE, _nice_step, _plan_geometry
    lay = layout_bundle(analytic_room(64, seed=1))
    img = cv2.imdecode(np.frombuffer(plan_png(lay), np.uint8), cv2.IMREAD_GRAYSCALE)
    _, _, k, span = _plan_geometry(lay)
    bar = int(round(_nice_step(span) * k))
    y0 = PLAN_SIZE + 20
    assert bar > 120
    assert (img[y0:y0 + 8, 42:40 + bar - 2] < 60).all()  # the bar
    ink = (img[y0 + 14:y0 + 30] < 128).any(0)  # the labels' row
    assert ink[34:50].any() and ink[40 + bar - 12:40 + bar + 12].any()
    assert not ink[52:40 + bar - 30].any()


def test_cli_chain(tmp_path):
    truth = analytic_room(128, seed=4)
    src = bundle_to_bytes(add_noise(truth, seed=4))
    seg = run_popup("segment", input=src, check=0)
    fit = run_popup("fit", input=seg.stdout, check=0)
    proc = run_popup("layout", "--camera-height", "1.5", "--json", tmp_path / "l.json",
                     "--plan", tmp_path / "p.svg", "-o", tmp_path / "l.npz", input=fit.stdout)
    assert proc.returncode == 0, proc.stderr
    assert re.search(r"popup layout: \d+ walls, area [\d.]+ m², ceiling [\d.]+ m high, ",
                     proc.stderr), proc.stderr
    lay = json.loads((tmp_path / "l.json").read_text())
    # a wall along an axis has a normal of 0.0 across it, never -0.0 (as in JSON files)
    from popup_cli.layout import _result
    text = json.dumps(_result(np.array(RECT), 1.0, 1.5, 1.0, True, "auto", True, True))
    assert '"normal": [0.0, 0.0, 1.0]' in text and not re.search(r"-0\.0\b(?!\d)", text)
    from popup_cli.bundle import read_bundle
    b = read_bundle(tmp_path / "l.npz")
    assert b.meta["layout"] == lay and lay["camera_height"] == 1.5 and lay["floor_y"] == -1.5
    assert b["layout_depth"].shape == (128, 256)
    assert (tmp_path / "p.svg").read_text().startswith("<svg")
    proc = run_popup("mesh", tmp_path / "l.npz", "--shell", "-o", tmp_path / "s.ply")
    assert proc.returncode == 0, proc.stderr
    import trimesh
    assert trimesh.load(tmp_path / "s.ply", process=False).is_watertight
    # in a pipe the bundle flows on even with --plan/--json
    piped = run_popup("layout", "--plan", tmp_path / "p2.png", input=fit.stdout)
    assert piped.returncode == 0 and piped.stdout[:2] == b"PK", piped.stderr
    assert (tmp_path / "p2.png").read_bytes()[:4] == b"\x89PNG"
    # no layout yet: one line
    proc = run_popup("mesh", "-", "--shell", "-o", tmp_path / "x.ply", input=fit.stdout)
    assert proc.returncode == 2 and "run popup layout first" in proc.stderr
    proc = run_popup("layout", "--manhattan", "--atlanta", input=fit.stdout)
    assert proc.returncode == 2 and "exclude each other" in proc.stderr
    proc = run_popup("layout", "--plan", tmp_path / "p.pdf", input=fit.stdout)
    assert proc.returncode == 2 and "--plan must end in .svg or .png" in proc.stderr
    proc = run_popup("layout", input=seg.stdout)
    assert proc.returncode == 2 and "bundle has no 'planes' (needed by layout)" in proc.stderr


@pytest.mark.parametrize("seed", range(4))
def test_network_like_maps(seed):
    """Blurred maps, 6 % low-frequency depth error, 7-8° mean normal error (mostly a
    smooth bias), boundary gaps: measured 2D IoU 0.886-0.950 over 8 seeds (mean 0.924;
    the aim is 0.90, seeds 0 and 7 give 0.894 and 0.886), pinned at 0.89."""
    from popup_cli.analytic import add_network_errors
    truth = analytic_room(256, seed=seed)
    lay = _through_the_chain(add_network_errors(analytic_room(256, seed=seed), seed=seed),
                             truth)
    assert polygon_iou(lay["polygon"], truth.meta["analytic"]["floor_plan"]) >= 0.89


def test_popup_synth_rooms_with_exact_maps():
    """popup synth rooms (furniture against the walls, doorways, sloped and stepped
    ceilings) through segment | fit | layout from their exact maps, against their true
    floor plans: over 16 rooms of the "large" sizes (benchmarks/bench_layout_synth.py
    --rooms large) 13 at 2D IoU ≥ 0.97, median 0.992, worst 0.950; pinned on the first
    six. (Home-sized rooms hide more of themselves behind their corners and furniture:
    a T-shaped room seen from its foot shows a third of its bar; see docs/LAYOUT.md.)"""
    from popup_cli.layout import polygon_iou
    from popup_cli.polygon import polygon_area
    from popup_cli.segment import segment_bundle
    from popup_cli.synth import synth_scene
    ious = []
    for i in range(6):
        b = synth_scene(31, i, size=(256, 512), rooms="large")
        s = b.meta["synth"]
        true = np.array(s["floor_plan"])
        b.arrays.pop("planes")
        segment_bundle(b)
        fit_bundle(b, rng=0)
        lay = layout_bundle(b, camera_height=s["camera_height"])
        assert lay["metric"] and lay["floor_y"] == pytest.approx(-s["camera_height"])
        ious.append(polygon_iou(np.array(lay["polygon"]), true))
        assert lay["area"] == pytest.approx(polygon_area(true), rel=0.05)
    assert np.median(ious) >= 0.97 and min(ious) >= 0.95, ious


def test_snapped_outline_never_folds_over_itself():
    """A short edge snapped to an axis can push a corner past the next line; the
    auto mode's snap then keeps the traced outline (it returned a self-intersecting
    polygon, whose floor triangulated to more than its area)."""
    from popup_cli.layout import _snap_near_axes
    from popup_cli.polygon import is_simple, polygon_area, triangulate
    p = np.array([[-0.76, -1.38], [1.47, -1.48], [1.55, 0.16], [0.3, 0.92], [-0.98, 1.36],
                  [-0.84, 1.29], [-0.83, 1.24]])
    assert is_simple(p)
    out = _snap_near_axes(p, 15.0, min_free=1.0)
    assert is_simple(out)
    assert sum(polygon_area(out[t]) for t in triangulate(out)) == pytest.approx(
        polygon_area(out))


def _column_distances(poly, w=512):
    """The horizontal distance from the camera to ``poly`` along each of w columns."""
    from popup_cli.layout import _reach
    return _reach(np.asarray(poly, float), w)


RECT = [[-2.0, -3.0], [2.5, -3.0], [2.5, 1.5], [-2.0, 1.5]]


def test_outline_lines_find_the_walls_of_exact_distances():
    from popup_cli.layout import _line_polygon
    poly = _line_polygon(_column_distances(RECT))
    assert len(poly) == 4 and _corner_error(poly, RECT) < 0.01


def test_outline_lines_bridge_a_doorway():
    from popup_cli.layout import _line_polygon, _trace_polygon
    w = 512
    dist = _column_distances(RECT, w)
    lon = (np.arange(w) + 0.5) / w * 2 * np.pi - np.pi
    door = np.abs(np.degrees(lon) - 20) < 6  # a doorway in the wall at z = -3, 6 m deep
    dist[door] = 6.0 / np.cos(lon[door])
    poly = _line_polygon(dist)
    assert len(poly) == 4 and _corner_error(poly, RECT) < 0.02, poly
    assert len(_trace_polygon(dist)) > 4  # the earlier outline went through the door


def test_outline_lines_continue_a_wall_behind_a_wardrobe():
    from popup_cli.layout import _line_polygon
    w = 512
    dist = _column_distances(RECT, w)
    lon = (np.arange(w) + 0.5) / w * 2 * np.pi - np.pi
    tall = np.abs(np.degrees(lon) - 100) < 7  # in front of the x = 2.5 wall, 1.5 m out
    dist[tall] = 1.0 / np.sin(lon[tall])
    poly = _line_polygon(dist)
    assert len(poly) == 4 and _corner_error(poly, RECT) < 0.02, poly


def _corner_cabinet(w=512):
    """RECT's column distances with a cabinet standing in its (-2, 1.5) corner, its
    top hiding the corner: 0.55 of the true distance over 40° around it."""
    dist = _column_distances(RECT, w)
    lon = (np.arange(w) + 0.5) / w * 2 * np.pi - np.pi
    hid = np.abs(np.degrees(lon) - np.degrees(np.arctan2(-2.0, -1.5))) < 20
    dist[hid] *= 0.55
    return dist, hid


def test_outline_lines_continue_walls_into_a_corner_hidden_behind_a_cabinet():
    from popup_cli.layout import HIDDEN_WEIGHT, _line_polygon
    dist, hid = _corner_cabinet()
    axes = {"directions": [0.0, 90.0], "free_penalty": 5.0}
    poly = _line_polygon(dist, weights=np.where(hid, HIDDEN_WEIGHT, 1.0), **axes)
    assert len(poly) == 4 and _corner_error(poly, RECT) < 0.02, poly
    # every column counted as a wall: the outline follows the cabinet (a notch)
    assert len(_line_polygon(dist, **axes)) > 4


def test_hidden_columns_are_lower_bounds_where_no_wall_meets_the_ceiling():
    from popup_cli.layout import HIDDEN_RUN, _hidden_columns
    w = 64
    measured = np.full(w, 3.0)
    walls = np.full(w, 3.0)
    walls[10:20] = 1.0  # a tall cabinet's face, the ceiling seen beyond its top
    reach = np.full(w, 3.0)
    met = np.ones(w, bool)
    met[10:20] = False
    walls[40:40 + HIDDEN_RUN - 1] = 1.0  # too short a run
    met[40:40 + HIDDEN_RUN - 1] = False
    hidden = _hidden_columns(measured, walls, reach, met)
    half = (max(3, w // 64) | 1) // 2  # widened by the smoothing's half-width
    assert np.flatnonzero(hidden).tolist() == list(range(10 - half, 20 + half))
    met[10:20] = True  # a wall seen meeting the ceiling: its distance, not a bound
    assert not _hidden_columns(measured, walls, reach, met).any()


def _column_ids(segments, w=512):
    """Per column the id of the nearest of ``segments`` ((id, (x0, z0), (x1, z1)) in
    the plan) along its ray: the fitted walls' columns of a plan seen from the origin."""
    lon = (np.arange(w) + 0.5) / w * 2 * np.pi - np.pi
    ids = np.full(w, -1)
    for c, t in enumerate(lon):
        u = np.array([np.sin(t), -np.cos(t)])
        best = np.inf
        for k, p, q in segments:
            p, q = np.array(p, float), np.array(q, float)
            m = np.array([u, p - q]).T
            if abs(np.linalg.det(m)) < 1e-12:
                continue
            s, r = np.linalg.solve(m, p)  # s·u = p + r·(q − p)
            if s > 0 and -1e-9 <= r <= 1 + 1e-9 and s < best:
                best, ids[c] = s, k
    return ids


def test_pillar_in_front_of_a_corner_is_not_the_rooms():
    """A pillar standing in front of RECT's (2.5, -3) corner shows two narrow faces
    (11° together) that hide the corner: the fitted walls' runs drop them and the two
    walls meet at the corner behind (_drop_pillars); a single narrow wall (a chamfer)
    stays, and so does the pillar with PILLAR_SHARE = 0. A box's two faces beside the
    corner go as well (PILLAR_BESIDE), a wider pillar near the camera (PILLAR_NEAR), and
    one face alone well in front of the corner (PILLAR_ALONE)."""
    from popup_cli import layout as L
    walls = [(0, (-2, -3), (2.5, -3)), (1, (2.5, -3), (2.5, 1.5)), (2, (2.5, 1.5), (-2, 1.5)),
             (3, (-2, 1.5), (-2, -3))]
    lines = {0: (np.array([0.0, 1.0]), 3.0), 1: (np.array([-1.0, 0.0]), 2.5),
             2: (np.array([0.0, -1.0]), 1.5), 3: (np.array([1.0, 0.0]), 2.0),
             4: (np.array([-1.0, 0.0]), 2.0), 5: (np.array([0.0, 1.0]), 2.5)}
    pillar = [(4, (2.0, -3.0), (2.0, -2.5)), (5, (2.0, -2.5), (2.5, -2.5))]
    runs = L._runs(_column_ids(walls + pillar))
    assert sorted(r[0] for r in runs) == [0, 1, 2, 3, 4, 5]
    got = L._drop_pillars([list(r) for r in runs], lines, 512)
    assert sorted(r[0] for r in got) == [0, 1, 2, 3]
    assert sum(r[2] for r in got) == 512
    # wall 1 (x = 2.5) starts at the corner's ray, atan2(2.5, 3) = 39.8°
    start = next(r[1] for r in got if r[0] == 1)
    assert abs((start + 0.5) / 512 * 360 - 180 - np.degrees(np.arctan2(2.5, 3.0))) < 0.71
    chamfer = [(0, (-2, -3), (2.0, -3)), (6, (2.0, -3), (2.5, -2.5)), (1, (2.5, -2.5), (2.5, 1.5)),
               walls[2], walls[3]]
    lines[6] = (np.array([-1.0, 1.0]) / np.sqrt(2), 5.0 / np.sqrt(2))
    one = [list(r) for r in L._runs(_column_ids(chamfer))]
    assert L._drop_pillars([list(r) for r in one], lines, 512) == one
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "PILLAR_SHARE", 0.0)
        assert len(L._drop_pillars([list(r) for r in runs], lines, 512)) == 6
    # a box against the x = 2.5 wall beside the corner, which stays in sight (the wall's
    # sliver between them is narrower than a run): the wall takes the faces' columns
    # (PILLAR_BESIDE)
    box = [(4, (2.1, -2.3), (2.1, -1.7)), (7, (2.1, -1.7), (2.5, -1.7))]
    lines[4], lines[7] = (np.array([-1.0, 0.0]), 2.1), (np.array([0.0, 1.0]), 1.7)

    def same(l1, l2):
        return l1[0] @ l2[0] > 0.99 and abs(l1[1] - l2[1]) < 0.05 * max(l1[1], l2[1])
    beside = L._clean_runs([list(r) for r in L._runs(_column_ids(walls + box))], 512, lines,
                           same)
    assert sorted(r[0] for r in beside) == [0, 1, 2, 3, 4, 7]
    got = L._drop_pillars([list(r) for r in beside], lines, 512)
    assert sorted(r[0] for r in got) == [0, 1, 2, 3] and sum(r[2] for r in got) == 512
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "PILLAR_BESIDE", False)
        assert len(L._drop_pillars([list(r) for r in beside], lines, 512)) == 6
    # a 0.4 m pillar 1.4 m away on the corner's ray (3.9 m): 17° of the view, wider than
    # PILLAR_SHARE but near the camera: it goes when the camera height (1.5) is given,
    # and its columns are marked hidden
    near = [(4, (1.0, -1.6), (1.0, -1.2)), (7, (1.0, -1.2), (1.4, -1.2))]
    lines[4], lines[7] = (np.array([-1.0, 0.0]), 1.0), (np.array([0.0, 1.0]), 1.2)
    runs = [list(r) for r in L._runs(_column_ids(walls + near))]
    width = sum(r[2] for r in runs if r[0] in (4, 7))
    assert 0.04 * 512 < width < 0.16 * 512 and len(runs) == 6
    hidden = np.zeros(512, bool)
    got = L._drop_pillars([list(r) for r in runs], lines, 512, 1.5, hidden)
    assert sorted(r[0] for r in got) == [0, 1, 2, 3] and hidden.sum() == width
    assert len(L._drop_pillars([list(r) for r in runs], lines, 512)) == 6  # (no height)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "PILLAR_NEAR", 1.0)
        assert len(L._drop_pillars([list(r) for r in runs], lines, 512, 1.5)) == 6
    # one face alone (the pillar's side unseen) on the corner's ray: at 0.48 of the
    # corner's distance it goes (PILLAR_ALONE); at 0.8 (nearer a chamfer's place) it stays
    for x, z0, z1, goes in ((1.2, -1.8, -1.2, True), (2.0, -2.6, -2.0, False)):
        lines[4] = (np.array([-1.0, 0.0]), x)
        runs = [list(r) for r in L._runs(_column_ids(walls + [(4, (x, z0), (x, z1))]))]
        assert sorted(r[0] for r in runs) == [0, 1, 2, 3, 4]
        got = L._drop_pillars([list(r) for r in runs], lines, 512, 1.5)
        assert sorted(r[0] for r in got) == ([0, 1, 2, 3] if goes else [0, 1, 2, 3, 4])
        assert sum(r[2] for r in got) == 512
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(L, "PILLAR_ALONE", 0.0)
            assert len(L._drop_pillars([list(r) for r in runs], lines, 512, 1.5)) == 5


def test_runs_on_one_line_keep_the_wall_behind_a_door_leaf():
    """A door leaf 5 cm proud of RECT's x = 2.5 wall, wider in view than the wall
    beside it: the two runs merge into one wall on the farther plane, the wall's own
    (MERGE_FARTHER); the longer run's, the leaf's, with MERGE_FARTHER = False."""
    from popup_cli import layout as L
    walls = [(0, (-2, -3), (2.5, -3)), (1, (2.5, -3), (2.5, -1.0)), (2, (2.5, 1.5), (-2, 1.5)),
             (3, (-2, 1.5), (-2, -3))]
    leaf = [(4, (2.45, -1.0), (2.45, 1.5))]
    lines = {0: (np.array([0.0, 1.0]), 3.0), 1: (np.array([-1.0, 0.0]), 2.5),
             2: (np.array([0.0, -1.0]), 1.5), 3: (np.array([1.0, 0.0]), 2.0),
             4: (np.array([-1.0, 0.0]), 2.45)}
    runs = L._runs(_column_ids(walls + leaf))
    wall, door = (next(r[2] for r in runs if r[0] == k) for k in (1, 4))
    assert door > wall > 0

    def same(l1, l2):
        return l1[0] @ l2[0] > 0.99 and abs(l1[1] - l2[1]) < 0.05 * max(l1[1], l2[1])
    got = L._clean_runs([list(r) for r in runs], 512, lines, same)
    assert sorted(r[0] for r in got) == [0, 1, 2, 3] and sum(r[2] for r in got) == 512
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "MERGE_FARTHER", False)
        got = L._clean_runs([list(r) for r in runs], 512, lines, same)
        assert sorted(r[0] for r in got) == [0, 2, 3, 4]


def test_a_one_pixel_strip_along_the_ceiling_edge_is_not_the_wall_meeting_it(monkeypatch):
    """A plane one pixel thick along a wall's ceiling edge (a segment left between two
    boundary lines, as exact maps give) tops the columns it runs along: the wall two
    pixels below it meets the ceiling there (EDGE_LABEL_SLIVER), not the strip; a wall
    in front that is thick stays the columns'."""
    from popup_cli import layout as L
    from popup_cli.sphere import equirect_lonlat
    h, w = 64, 128
    labels = np.full((h, w), 2, np.int32)  # plane 1, a wall; 1 the ceiling, 3 the floor
    labels[:20], labels[44:] = 1, 3
    for c in range(30, 61):  # the strip (plane 3) steps down along the edge
        r = 20 + (c - 30) // 8
        labels[20:r, c] = 1
        labels[r, c] = 4
    labels[20:40, 90:101] = 5  # a tall cabinet's face (plane 4) under the ceiling
    is_c, is_f = np.array([1, 0, 0, 0, 0], bool), np.array([0, 0, 1, 0, 0], bool)
    is_w = np.array([0, 1, 0, 1, 1], bool)
    lat = equirect_lonlat(h, w)[1]
    got = L._column_walls(labels, is_c, is_f, is_w, np.ones((h, w)), lat)
    assert (got[:90] == 1).all() and (got[90:101] == 4).all() and (got[101:] == 1).all()
    monkeypatch.setattr(L, "EDGE_LABEL_SLIVER", False)
    got = L._column_walls(labels, is_c, is_f, is_w, np.ones((h, w)), lat)
    assert (got[30:61] == 3).all() and (got[90:101] == 4).all()


def test_a_pillar_in_front_of_a_wall_is_not_the_rooms():
    """A pillar's face 0.4 m wide 0.5 m in front of RECT's x = 2.5 wall, seen on both
    sides of it: the three runs become the wall's one (_drop_fronts); a protrusion
    wider than PILLAR_SHARE of the view, and any with PILLAR_FRONT = False, stays."""
    from popup_cli import layout as L
    walls = [(0, (-2, -3), (2.5, -3)), (1, (2.5, -3), (2.5, -0.2)), (1, (2.5, 0.2), (2.5, 1.5)),
             (2, (2.5, 1.5), (-2, 1.5)), (3, (-2, 1.5), (-2, -3))]
    lines = {0: (np.array([0.0, 1.0]), 3.0), 1: (np.array([-1.0, 0.0]), 2.5),
             2: (np.array([0.0, -1.0]), 1.5), 3: (np.array([1.0, 0.0]), 2.0),
             4: (np.array([-1.0, 0.0]), 2.0)}

    def same(l1, l2):
        return l1[0] @ l2[0] > 0.99 and abs(l1[1] - l2[1]) < 0.05 * max(l1[1], l2[1])

    def runs(half):
        face = [(4, (2.0, -half), (2.0, half))]
        return [list(r) for r in L._runs(_column_ids(walls[:2] + face + walls[2:]))]
    pillar = runs(0.2)
    assert [r[0] for r in pillar].count(1) == 2 and len(pillar) == 6
    got = L._drop_fronts([list(r) for r in pillar], lines, 512, same)
    assert sorted(r[0] for r in got) == [0, 1, 2, 3] and sum(r[2] for r in got) == 512
    wide = runs(1.0)  # 2 m wide at 2 m: 53° of the view
    assert len(L._drop_fronts([list(r) for r in wide], lines, 512, same)) == 6
    # a door leaf standing out of the wall, seen nearly edge-on: the same
    lines[5] = (np.array([0.0, -1.0]), 0.5)
    leaf = [list(r) for r in L._runs(_column_ids(walls[:1] + [(1, (2.5, -3), (2.5, 1.5))]
                                                 + [(5, (2.1, 0.5), (2.5, 0.5))] + walls[3:]))]
    ids = [r[0] for r in leaf]
    assert ids.count(5) == 1 and ids.count(1) == 2 and len(ids) == 6
    got = L._drop_fronts([list(r) for r in leaf], lines, 512, same)
    assert sorted(r[0] for r in got) == [0, 1, 2, 3]
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "PILLAR_FRONT", False)
        assert len(L._drop_fronts([list(r) for r in pillar], lines, 512, same)) == 6


def test_a_sliver_across_a_corner_goes_and_a_chamfer_stays():
    from popup_cli.layout import _drop_slivers
    cut = np.array([[-2.0, -3.0], [2.45, -3.0], [2.5, -2.95], [2.5, 1.5], [-2.0, 1.5]])
    assert np.allclose(_drop_slivers(cut, 0.1), RECT)
    chamfer = np.array([[-2.0, -3.0], [2.0, -3.0], [2.5, -2.5], [2.5, 1.5], [-2.0, 1.5]])
    assert np.array_equal(_drop_slivers(chamfer, 0.1), chamfer)
    assert np.array_equal(_drop_slivers(cut, 0.0), cut)
    # a 6° bend whose fitted walls leave a 4 cm step: one corner in the step's middle
    # (their lines cross 0.38 away); a step between parallel walls (a jog) stays
    t = np.tan(np.radians(6.0))
    bend = np.array([[-2.0, -3.0], [0.0, -3.0], [0.0, -3.04], [2.5, -3.04 + 2.5 * t],
                     [2.5, 1.5], [-2.0, 1.5]])
    got = _drop_slivers(bend, 0.1)
    assert len(got) == 5 and np.allclose(got[1], [0.0, -3.02])
    jog = np.array([[-2.0, -3.0], [0.0, -3.0], [0.0, -3.04], [2.5, -3.04], [2.5, 1.5],
                    [-2.0, 1.5]])
    assert np.array_equal(_drop_slivers(jog, 0.1), jog)
    from popup_cli import layout as L
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "SLIVER_BEND_DEG", 90.0)
        assert np.array_equal(_drop_slivers(bend, 0.1), bend)


def test_fitted_walls_in_front_of_the_seen_walls_do_not_agree():
    """The fitted walls' polygon agrees with the columns' distances where it is the
    room; one wall 0.6 of the way to the seen one over a third of the columns (a
    stepped ceiling's face taken for a wall) does not, unless AGREE_NEAR_SHARE = 1;
    nor do walls all 3 % off."""
    from popup_cli import layout as L
    measured = _column_distances(RECT)
    assert L._agrees(np.array(RECT, float), measured)
    near = np.array([[-1.2, -3.0], [2.5, -3.0], [2.5, 1.5], [-1.2, 1.5]])
    share = np.mean(_column_distances(near) < measured / 1.25)
    assert 0.15 < share < 0.5
    assert not L._agrees(near, measured)
    # (columns left out, as those of furniture dropped in front of the walls, count not)
    assert L._agrees(near, measured, skip=_column_distances(near) < measured / 1.01)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "AGREE_NEAR_SHARE", 1.0)
        assert L._agrees(near, measured)
    # walls 1 % off agree (an exact map's planes), 3 % off (a network's) do not, unless
    # AGREE_MEDIAN = 0.15 (as before)
    rect = np.array(RECT, float)
    assert L._agrees(rect * 1.01, measured) and not L._agrees(rect * 1.03, measured)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "AGREE_MEDIAN", 0.15)
        assert L._agrees(rect * 1.03, measured)


def _aligned_synth_layout(index, rooms, network=False, **flags):
    """popup synth's room (seed 31) at 256x512 aligned, segmented, fitted and laid out
    (exact maps, or network-like ones: analytic.add_network_errors, seed ``index``; its
    camera height) with layout's module constants ``flags`` set: the layout and the
    true plan in the aligned frame."""
    from popup_cli import layout as L
    from popup_cli.align import align_bundle
    from popup_cli.analytic import add_network_errors
    from popup_cli.synth import synth_scene
    b = synth_scene(31, index, size=(256, 512), rooms=rooms)
    if network:
        b = add_network_errors(b, seed=index)
    s = b.meta["synth"]
    plan = np.array(s["floor_plan"])
    if align_bundle(b).aligned:
        r = np.asarray(b.meta["align"]["rotation"])
        plan = (np.c_[plan[:, 0], np.zeros(len(plan)), plan[:, 1]] @ r.T)[:, [0, 2]]
    segment_bundle(b)
    fit_bundle(b, rng=0)
    with pytest.MonkeyPatch.context() as mp:
        for k, v in flags.items():
            mp.setattr(L, k, v)
        return layout_bundle(b, camera_height=s["camera_height"]), plan


def test_an_aligned_frame_turns_onto_the_fitted_walls_own_axes():
    """Large room 4, a 7 x 7 m rectangle: the alignment's yaw is 0.85° off its walls,
    7-10 cm at its far corners; the exact fitted walls agree on their own axes, and the
    layout is made in those (FRAME_TILT_DEG), the result turned back. Rough planes
    (1° scatter), or walls mostly off the axes, leave the alignment's frame as it is."""
    from popup_cli import layout as L
    lay, plan = _aligned_synth_layout(4, "large")
    assert polygon_iou(lay["polygon"], plan) > 0.995 and _corner_error(lay["polygon"], plan) < 0.03
    e = np.diff(np.r_[lay["polygon"], lay["polygon"][:1]], axis=0)
    turn = np.degrees(np.arctan2(e[:, 1], e[:, 0])) % 90
    assert np.allclose(np.minimum(turn, 90 - turn), 0.85, atol=0.05)  # still a rectangle
    lay, _ = _aligned_synth_layout(4, "large", FRAME_TILT_DEG=0.0)
    assert polygon_iou(lay["polygon"], plan) < 0.985 and _corner_error(lay["polygon"], plan) > 0.08

    def planes(degs):
        t = np.radians(degs)
        return np.c_[np.cos(t), np.zeros(len(t)), np.sin(t), np.full(len(t), 2.0)]
    walls, areas = np.arange(4), np.array([4.0, 3.0, 4.0, 3.0])
    assert L._frame_tilt(planes([0.6, 90.6, 180.6, 270.6]), walls, areas) == pytest.approx(0.6)
    assert L._frame_tilt(planes([0.6, 91.8, 179.2, 270.4]), walls, areas) == 0.0
    # (the two walls on the axes hold under half the walls' area)
    assert L._frame_tilt(planes([0.6, 95.0, 194.5, 270.6]), walls, np.array([3.0, 5, 5, 3])) == 0.0


def test_a_ceiling_edge_alone_moves_a_network_wall_up_to_a_fifth():
    """Home room 15 from network-like maps (a rectangle with a doorway): the x = -3.17
    wall, which the smooth depth error puts 9 % too far (3.44), has furniture along its
    foot and its ceiling edge alone across its view; within EDGE_CEILING_ALONE_WINDOW
    (20 %) it moves onto it (3.17): 0.986; within 8 % (as before) it stays, 0.948."""
    lay, plan = _aligned_synth_layout(15, "home", network=True)
    assert lay["evidence"] == "columns" and polygon_iou(lay["polygon"], plan) > 0.98
    lay, _ = _aligned_synth_layout(15, "home", network=True, EDGE_CEILING_ALONE_WINDOW=1.08)
    assert polygon_iou(lay["polygon"], plan) < 0.95


def test_walls_meet_a_sloped_ceiling():
    """Large room 5: five walls under a ceiling sloped 15°, a low cabinet in a corner.
    Its columns take the walls that meet the sloped ceiling above the cabinet
    (CEILING_SLOPED), not the cabinet's faces that meet the floor: the fitted walls
    give the five corners. With only level ceilings counted the cabinet's two faces
    stand in for the corner (8 corners, 0.947)."""
    lay, plan = _aligned_synth_layout(5, "large")
    assert lay.get("evidence", "planes") == "planes" and len(lay["polygon"]) == 5
    assert polygon_iou(lay["polygon"], plan) > 0.99 and _corner_error(lay["polygon"], plan) < 0.05
    lay, _ = _aligned_synth_layout(5, "large", CEILING_SLOPED=False)
    assert len(lay["polygon"]) == 8 and polygon_iou(lay["polygon"], plan) < 0.96


def test_fitted_walls_off_the_axes_stay_so_and_snapped_neighbours_merge():
    """Home room 13, a free 9-wall room in a Manhattan frame: two of its walls run 5°
    and 14.5° off the axes, which the fitted walls' pixels say (SNAP_FIT_TOL: snapped,
    IoU 0.977, corners 36 cm off), and two near-parallel walls meet in two corners
    5 mm apart (CORNER_MERGE: one; so does the shallow bend's rule, SLIVER_BEND_DEG;
    without either, the outline folds and the columns' route gives 0.92). Large room
    15, a rectangle: a wall's two planes snapped onto one line are one wall
    (SNAPPED_MERGE: else 6 corners; since EDGE_LABEL_SLIVER its columns no longer hold
    the second plane, a strip along the ceiling edge, so both are switched off)."""
    lay, plan = _aligned_synth_layout(13, "home")
    assert lay.get("evidence", "planes") == "planes" and len(lay["polygon"]) == 9
    assert polygon_iou(lay["polygon"], plan) > 0.99 and _corner_error(lay["polygon"], plan) < 0.05
    for flags in ({"SNAP_FIT_TOL": math.inf}, {"CORNER_MERGE": 1e-6, "SLIVER_BEND_DEG": 90.0}):
        lay, _ = _aligned_synth_layout(13, "home", **flags)
        assert polygon_iou(lay["polygon"], plan) < 0.98, flags
    for flags in ({"CORNER_MERGE": 1e-6}, {"SLIVER_BEND_DEG": 90.0}):
        lay, _ = _aligned_synth_layout(13, "home", **flags)
        assert polygon_iou(lay["polygon"], plan) > 0.99, flags
    lay, plan = _aligned_synth_layout(15, "large")
    assert len(lay["polygon"]) == 4 and polygon_iou(lay["polygon"], plan) > 0.99
    lay, _ = _aligned_synth_layout(15, "large", SNAPPED_MERGE=False, EDGE_LABEL_SLIVER=False)
    assert len(lay["polygon"]) == 6
    lay, _ = _aligned_synth_layout(15, "large", EDGE_LABEL_SLIVER=False)
    assert len(lay["polygon"]) == 4


def test_outline_lines_smooth_a_wavy_network_depth():
    # (distances in LINE_UNIT = 1.5 units per camera height: RECT seen from 1.5 m)
    from popup_cli.layout import _line_polygon, _trace_polygon
    w = 512
    lon = (np.arange(w) + 0.5) / w * 2 * np.pi - np.pi
    for amp, most in ((0.02, 4), (0.03, 6)):  # the 4 walls back from a 2 % wave
        wavy = _column_distances(RECT, w) * (1 + amp * np.sin(3 * lon + 1)
                                             + amp / 2 * np.sin(7 * lon))
        lines, trace = _line_polygon(wavy), _trace_polygon(wavy)
        assert len(lines) <= most < len(trace), (amp, len(lines), len(trace))
        assert polygon_iou(lines, RECT) > 0.96
    # a 4 % + 2 % wave: 10 corners, as many as Douglas-Peucker's, still the room
    wavy = _column_distances(RECT, w) * (1 + 0.04 * np.sin(3 * lon + 1) + 0.02 * np.sin(7 * lon))
    lines = _line_polygon(wavy)
    assert len(lines) <= len(_trace_polygon(wavy)) and polygon_iou(lines, RECT) > 0.94


def test_the_walls_do_not_depend_on_the_depth_unit():
    """The same maps in metres (fit --camera-height) and in the network's own units (fit,
    then layout --camera-height) give the same room: the per-column outline is taken at a
    fixed number of units per camera height (a bug until session 9: 0001_rgb came out
    with 6 corners and 38 m² one way and 8 and 44 m² the other)."""
    from popup_cli.analytic import add_network_errors
    truth = analytic_room(256, seed=0)
    h = truth.meta["analytic"]["camera_height"]
    b = add_network_errors(analytic_room(256, seed=0), seed=0)
    for key in ("labels", "planes"):
        b.arrays.pop(key)
    segment_bundle(b)
    fit_bundle(b, rng=0)
    lays = []
    for k in (1.0, 0.62, 1.9):
        c = type(b)(arrays={key: v.copy() for key, v in b.arrays.items()},
                    meta=json.loads(json.dumps(b.meta)))
        for key in ("depth", "plane_depth"):
            c.arrays[key] = (c.arrays[key] * k).astype(np.float32)
        c.arrays["boundary"] = (c.arrays["boundary"] / k).astype(np.float32)  # 1/m
        c.arrays["planes"] = c.arrays["planes"] * np.array([1, 1, 1, k], np.float32)
        lays.append(layout_bundle(c, camera_height=h))
    assert lays[0]["evidence"] == "columns"  # the outline this is about
    for lay in lays[1:]:
        assert lay["evidence"] == lays[0]["evidence"]
        np.testing.assert_allclose(lay["polygon"], lays[0]["polygon"], atol=1e-4)
        assert lay["area"] == pytest.approx(lays[0]["area"], rel=1e-4)


def _shell_boundary(truth, w, noise_deg=0.0, seed=0):
    """The exact room shell per column of an analytic room (as a layout network would
    give it: where the walls meet the floor and the ceiling), optionally with a smooth
    random latitude error of about ``noise_deg``."""
    from popup_cli.polygon import ray_distance
    a = truth.meta["analytic"]
    lon = (np.arange(w) + 0.5) / w * 2 * np.pi - np.pi
    r = ray_distance(np.array(a["floor_plan"]), np.stack([np.sin(lon), -np.cos(lon)], 1))
    floor, ceiling = -np.arctan2(a["camera_height"], r), np.arctan2(a["ceiling_y"], r)
    if noise_deg:
        rng = np.random.default_rng(seed)
        k = np.arange(1, 9)[:, None]
        wave = (rng.normal(size=(8, 1)) * np.cos(k * lon + rng.uniform(0, 6.3, (8, 1)))).sum(0)
        wave *= np.radians(noise_deg) / wave.std()
        floor, ceiling = floor + wave, ceiling - wave
    return {"floor_lat": floor.tolist(), "ceiling_lat": ceiling.tolist(), "model": "test"}


@pytest.mark.parametrize("seed", range(4))
def test_the_networks_room_boundary_gives_the_room(seed):
    # the walls from the per-column boundary alone: the noisy depth and planes do not
    # matter, the floor plane's distance scales it, the ceiling edge gives the height
    truth = analytic_room(256, seed=seed)
    b = add_noise(analytic_room(256, seed=seed), seed=seed, gaps=12)
    for key in ("labels", "planes"):
        b.arrays.pop(key)
    segment_bundle(b)
    fit_bundle(b, rng=0)
    b.meta["layout_boundary"] = _shell_boundary(truth, 512)
    h = truth.meta["analytic"]["camera_height"]
    lay = layout_bundle(b, camera_height=h, columns="boundary")
    assert lay["evidence"] == "boundary"
    assert b.meta["stages"][-1]["params"]["columns"] == "boundary"
    assert polygon_iou(lay["polygon"], truth.meta["analytic"]["floor_plan"]) >= 0.97
    assert _corner_error(lay, truth) <= 0.08
    true_area = _area(np.array(truth.meta["analytic"]["floor_plan"]))
    assert abs(lay["area"] / true_area - 1) <= 0.03
    assert abs(lay["ceiling_y"] / truth.meta["analytic"]["ceiling_y"] - 1) <= 0.02
    # a network's error: about 1° of smooth latitude error on both edges
    b.meta["layout_boundary"] = _shell_boundary(truth, 128, noise_deg=1.0, seed=seed)
    rough = layout_bundle(b, camera_height=h, columns="boundary")  # (narrower: resampled)
    assert polygon_iou(rough["polygon"], truth.meta["analytic"]["floor_plan"]) >= 0.90
    # both estimates fused (the default for such bundles): as good as the better one
    from popup_cli.layout import AUTO_COLUMNS
    both = layout_bundle(b, camera_height=h)
    assert b.meta["stages"][-1]["params"]["columns"] == AUTO_COLUMNS == "both"
    assert both.get("evidence", "planes") in ("planes", "columns+boundary")
    assert polygon_iou(both["polygon"], truth.meta["analytic"]["floor_plan"]) >= 0.97


def test_columns_switch_back_to_the_depth_and_say_when_there_is_no_boundary(tmp_path):
    truth = analytic_room(128, seed=1)
    b = analytic_room(128, seed=1)
    plain = layout_bundle(analytic_room(128, seed=1))
    b.meta["layout_boundary"] = _shell_boundary(truth, 256, noise_deg=3.0)
    assert layout_bundle(b, columns="boundary")["evidence"] == "boundary"
    depth = layout_bundle(b, columns="depth")
    assert depth["polygon"] == plain["polygon"]
    assert depth.get("evidence") == plain.get("evidence") != "boundary"
    with pytest.raises(Exception, match="no per-column room boundary"):
        layout_bundle(analytic_room(128, seed=1), columns="boundary")
    path = tmp_path / "room.npz"
    path.write_bytes(bundle_to_bytes(analytic_room(64, seed=0)))
    bad = run_popup("layout", path, "--columns", "all", "-o", tmp_path / "o.npz")
    assert bad.returncode == 2 and bad.stderr.strip() == (
        "popup layout: error: --columns must be one of auto, boundary, depth, both, got "
        "'all'")
    none = run_popup("layout", path, "--columns", "boundary", "-o", tmp_path / "o.npz")
    assert none.returncode == 2 and "no per-column room boundary" in none.stderr
    assert not (tmp_path / "o.npz").exists()


BAD_BOUNDARY = ('the bundle\'s meta "layout_boundary" is not {"floor_lat": [...], '
                '"ceiling_lat": [...]}: per column a latitude in radians, within ±π/2, 2 to '
                '65536 columns, both of one length')


@pytest.mark.parametrize("bad", [[1, 2], {"floor_lat": "abc"}, {"ceiling_lat": [0.1, 0.2]},
                                 {"floor_lat": [-0.3, None]}, {"floor_lat": [-0.3, 2.0]},
                                 {"floor_lat": [-0.3, -0.2], "ceiling_lat": [0.3]},
                                 {"floor_lat": [-0.3, -0.2], "ceiling_lat": [True, 0.3]}])
def test_a_malformed_room_boundary_is_one_line_in_layout_preview_and_align(tmp_path, bad):
    """The network's room boundary of a bundle from a file is data: anything but
    per-column latitudes (lists of numbers within ±π/2, of one length) is one line and
    exit 2 in popup layout and preview (they raised ValueError, TypeError or
    AttributeError: internal errors, exit 1), and writes nothing; turning the bundle
    (popup align, an unaligned room's walls frame) says the same."""
    from popup_cli.align import rotate_bundle
    from popup_cli.errors import InputError
    b = analytic_room(64, seed=0)
    b.meta["layout_boundary"] = bad
    path = tmp_path / "room.npz"
    path.write_bytes(bundle_to_bytes(b))
    for args in (["layout", path, "-o", tmp_path / "o.npz"],
                 ["preview", path, "-o", tmp_path / "o.png"]):
        proc = run_popup(*args)
        assert proc.returncode == 2, (args, proc.stderr)
        assert proc.stderr.strip() == f"popup {args[0]}: error: {BAD_BOUNDARY}", proc.stderr
    assert not (tmp_path / "o.npz").exists() and not (tmp_path / "o.png").exists()
    turn = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])
    with pytest.raises(InputError) as err:
        rotate_bundle(b, turn)
    assert str(err.value) == BAD_BOUNDARY


def test_rotating_a_bundle_drops_what_held_in_its_old_frame_or_turns_it():
    from popup_cli.align import rotate_bundle
    b = analytic_room(64, seed=0)
    layout_bundle(b)
    b.meta["layout_boundary"] = _shell_boundary(analytic_room(64, seed=0), 128)
    c, s = np.cos(0.1), np.sin(0.1)
    rotate_bundle(b, [[1, 0, 0], [0, c, -s], [0, s, c]])
    assert "layout_boundary" not in b.meta and "layout" not in b.meta
    assert "layout_depth" not in b
    # a turn about the vertical keeps the network's boundaries, their columns shifted:
    # the room from them alone is the true room turned (aligned = R · input)
    truth = analytic_room(128, seed=1)
    plan, h = np.array(truth.meta["analytic"]["floor_plan"]), \
        truth.meta["analytic"]["camera_height"]
    for deg in (90.0, -30.0):
        b = analytic_room(128, seed=1)
        b.meta["layout_boundary"] = _shell_boundary(truth, 256)
        c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
        rotate_bundle(b, [[c, 0, s], [0, 1, 0], [-s, 0, c]])
        assert len(b.meta["layout_boundary"]["floor_lat"]) == 256
        turned = plan @ np.array([[c, s], [-s, c]]).T
        lay = layout_bundle(b, camera_height=h, columns="boundary")
        assert polygon_iou(lay["polygon"], turned) >= 0.97, deg
        assert polygon_iou(lay["polygon"], plan) < 0.9


def test_auto_snaps_outline_edges_seen_end_on_and_keeps_a_chamfer_seen_face_on():
    from popup_cli.layout import GRAZING_EDGE_DEG, _snap_near_axes
    # a near wall (z = -2) and a far one (z = -4) joined by an edge 10° from the ray to
    # its middle: where a traced outline jumps between depths, snapped into a step
    jump = np.array([[-2, -2], [0.3, -2], [1.2, -4], [2, -4], [2, 2], [-2, 2]], float)
    out = _snap_near_axes(jump, 15.0, min_free=0.5, grazing_deg=GRAZING_EDGE_DEG)
    edges = np.roll(out, -1, axis=0) - out
    assert np.all(np.min(np.abs(edges), axis=1) < 1e-9)  # every edge along x or z
    assert np.allclose(out[:2], [[0.75, -2], [0.75, -4]])  # the step at the edge's middle

    def same_corners(a, b):
        return len(a) == len(b) and np.allclose(np.sort(a, axis=0), np.sort(b, axis=0))
    kept = _snap_near_axes(jump, 15.0, min_free=0.5, grazing_deg=0.0)
    assert same_corners(kept, jump)  # the switch off
    # a chamfered corner faces the camera: kept
    chamfer = np.array([[-2, -2], [1, -2], [2, -1], [2, 2], [-2, 2]], float)
    got = _snap_near_axes(chamfer, 15.0, min_free=0.5, grazing_deg=GRAZING_EDGE_DEG)
    assert same_corners(got, chamfer)


L_ROOM = [[-2.0, -3.0], [2.5, -3.0], [2.5, 0.0], [1.0, 0.0], [1.0, 1.5], [-2.0, 1.5]]


def _wavy(poly, w=512, seed=0, amp=0.06):
    """Column distances to ``poly`` with a smooth relative error of about ``amp``
    (a network's depth) and the corners rounded (its blur)."""
    lon = (np.arange(w) + 0.5) / w * 2 * np.pi - np.pi
    rng = np.random.default_rng(seed)
    k = np.arange(2, 8)[:, None]
    wave = (rng.normal(size=(6, 1)) * np.cos(k * lon + rng.uniform(0, 6.3, (6, 1)))).sum(0)
    d = _column_distances(poly, w) * (1 + amp * wave / wave.std())
    kernel = np.hanning(15)
    return np.convolve(np.r_[d[-7:], d, d[:7]], kernel / kernel.sum(), "valid")


def _is_rectilinear(poly):
    e = np.roll(np.asarray(poly), -1, axis=0) - np.asarray(poly)
    return bool(np.all(np.min(np.abs(e), axis=1) < 1e-9))


@pytest.mark.parametrize("seed", range(3))
def test_manhattan_frame_outline_has_right_angles_and_few_walls(seed):
    """In a Manhattan frame whose lines vanish along x and z only, the outline's walls
    run along the axes (a DP over axis lines), without the jogs a wavy, blurred
    depth leaves; free lines (FREE_WALL_PENALTY = 0, the switch back) keep slanted
    walls and more corners."""
    from popup_cli import layout as L
    for room, corners in ((RECT, 4), (L_ROOM, 6)):
        dist = _wavy(room, seed=seed)
        out = L._column_polygon(dist, 1.5, 1.2, 1.0, True, "auto", True, True,
                                wall_directions=[0.0, 90.0])
        poly = np.array(out["polygon"])
        assert _is_rectilinear(poly) and len(poly) == corners, poly
        assert polygon_iou(poly, room) > 0.90  # the issue's bar for network-like maps
        free = L._line_polygon(dist)
        assert not _is_rectilinear(free)
    # one axis confirmed by the lines brings the frame's other one (FRAME_AXES)
    wavy = _wavy(RECT, seed=seed)

    def outline(dirs):
        return L._column_polygon(wavy, 1.5, 1.2, 1.0, True, "auto", True, True,
                                 wall_directions=dirs)["polygon"]
    assert outline([0.0]) == outline([0.0, 90.0])
    # without the image's evidence for either axis: free walls, as without directions
    b = L._column_polygon(wavy, 1.5, 1.2, 1.0, True, "auto", True, True)["polygon"]
    assert outline([]) == b
    with pytest.MonkeyPatch.context() as mp:  # the switch back: both axes listed
        mp.setattr(L, "FRAME_AXES", False)
        assert outline([0.0]) == b


def test_a_slanted_wall_with_its_own_vanishing_direction_stays_slanted():
    from popup_cli import layout as L
    room = [[-2.0, -3.0], [1.0, -3.0], [2.5, -1.5], [2.5, 1.5], [-2.0, 1.5]]  # a 45° wall
    dist = _column_distances(room)
    out = L._column_polygon(dist, 1.5, 1.2, 1.0, True, "auto", True, True,
                            wall_directions=[0.0, 90.0, 45.0])
    assert len(out["polygon"]) == 5 and _corner_error(np.array(out["polygon"]), room) < 0.02
    # without a vanishing direction of its own a short slanted wall (1.4 camera heights)
    # does not pay FREE_WALL_PENALTY: a step (in a room with Manhattan lines, the likelier
    # room); with the penalty off (the switch back) it is free again
    step = np.array(L._column_polygon(dist, 1.5, 1.2, 1.0, True, "auto", True, True,
                                      wall_directions=[0.0, 90.0])["polygon"])
    assert _is_rectilinear(step) and len(step) == 6 and polygon_iou(step, room) > 0.95
    old = L.FREE_WALL_PENALTY
    try:
        L.FREE_WALL_PENALTY = 0.0
        free = L._column_polygon(dist, 1.5, 1.2, 1.0, True, "auto", True, True,
                                 wall_directions=[0.0, 90.0])
    finally:
        L.FREE_WALL_PENALTY = old
    assert len(free["polygon"]) == 5 and _corner_error(np.array(free["polygon"]), room) < 0.02


def test_bridge_openings_closes_a_doorway_view_but_keeps_the_room():
    from popup_cli.layout import _bridge_openings, _drop_short_walls
    # a rectangle whose wall at x = 2.5 shows a corridor through a 1 m door, 2 m deep
    door = np.array([[-2, -3], [2.5, -3], [2.5, -0.5], [4.5, -0.5], [4.5, 0.5], [2.5, 0.5],
                     [2.5, 1.5], [-2, 1.5]], float)
    assert _corner_error(_bridge_openings(door, 1.2 * 1.5), RECT) < 1e-9
    assert len(_bridge_openings(door, 0.5)) == 8  # wider than asked: kept
    # an L-room's arm is no bump (its two outer walls are farther apart than its depth)
    assert len(_bridge_openings(np.array(L_ROOM, float), 1.8)) == 6
    # a shallow bump out is part of the room, and so is one seen across most of the view
    bay = door.copy()
    bay[3:5, 0] = 2.9  # 0.4 deep, 1 wide
    assert len(_bridge_openings(bay, 1.8)) == 8
    near = np.array([[-2, -3], [2, -3], [2, 0.3], [1, 0.3], [1, 2.3], [-1, 2.3], [-1, 0.3],
                     [-2, 0.3]], float)
    assert len(_bridge_openings(near, 2.5)) == 8
    # a furniture notch (in) is bridged; a short jog merges its walls at their mean
    notch = door.copy()
    notch[3:5, 0] = 2.0
    assert _corner_error(_bridge_openings(notch, 1.8), RECT) < 1e-9
    jog = np.array([[-2, -3], [2.5, -3], [2.5, 0], [2.6, 0], [2.6, 1.5], [-2, 1.5]], float)
    got = _drop_short_walls(jog, 0.6)
    assert len(got) == 4 and _is_rectilinear(got)
    # x = 2.5 along 3 m and x = 2.6 along 1.5 m: their length-weighted mean
    assert np.allclose(sorted(set(np.round(got[:, 0], 9))), [-2.0, (2.5 * 3 + 2.6 * 1.5) / 4.5])


def _edges(lines):
    """image_edges' dict from (plan normal, distance, floor?, longitude, span°) rows,
    floor lines at height 1 and ceiling lines at height 1.5."""
    n = np.array([r[0] for r in lines], float)
    return {"normal": n / np.linalg.norm(n, axis=1, keepdims=True),
            "k": np.array([r[1] / (1.0 if r[2] else 1.5) for r in lines]),
            "floor": np.array([r[2] for r in lines]),
            "lon": np.radians([r[3] for r in lines]),
            "span": np.radians([r[4] for r in lines]),
            "ends": np.radians([[r[3] - r[4] / 2, r[3] + r[4] / 2] for r in lines])}


def test_a_ceiling_edge_is_confirmed_by_the_nearest_floor_side_lines_first():
    """A wall's ceiling edge needs floor-side lines at its distance or beyond: up to
    EDGE_FLOOR_RISE (1.12, a foot and a low baseboard), and only where no ceiling edge
    has those, up to EDGE_FLOOR_RISE_FAR (1.2: EVL camera B's whiteboard wall, whose
    foot LSD does not find and whose cable duct's top lies 14-17 % beyond the ceiling
    edge at 1024 columns)."""
    from popup_cli import layout as L
    u = (0.0, 1.0)
    duct = _edges([(u, 2.0, False, 0, 40), (u, 2.3, True, 0, 30)])  # 1.15: a tall duct
    idx = np.arange(2)
    assert L._edge_offset(duct, idx, 1.0, 1.5, math.radians(90)) == pytest.approx(2.0)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(L, "EDGE_FLOOR_RISE_FAR", 0.0)
        assert L._edge_offset(duct, idx, 1.0, 1.5, math.radians(90)) is None
    # a longer ceiling line that only the far rise confirms (a soffit's edge 17 % in
    # front of the wall) loses to the one that the wall's own foot confirms, and the
    # wall goes onto that foot (EDGE_PAIR_FOOT), or with the switch off onto the edge
    both = _edges([(u, 2.0, False, 0, 50), (u, 2.3, True, 0, 40),
                   (u, 2.4, False, 10, 30), (u, 2.46, True, 10, 30)])
    assert L._edge_offset(both, np.arange(4), 1.0, 1.5, math.radians(90)) == \
        pytest.approx(2.46)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(L, "EDGE_PAIR_FOOT", 1.0)
        assert L._edge_offset(both, np.arange(4), 1.0, 1.5, math.radians(90)) == \
            pytest.approx(2.4)


def test_a_foot_that_confirms_a_ceiling_edge_places_the_wall():
    """A network's ceiling plane 3 % low puts the ceiling edge, taken at it, 3 % in
    front of the wall; the wall's foot, taken at the floor (the camera's height), does
    not depend on it. The nearest long floor line that confirms the edge, up to
    EDGE_PAIR_FOOT (4 %) beyond it, is the foot and places the wall (its lines within
    EDGE_TOL of it, span-weighted); a baseboard's top beyond it is not the foot; a
    floor line 6 % beyond (a baseboard's top alone), or one under EDGE_PAIR_FOOT_SHARE
    of the view, leaves the wall on the ceiling edge, and so does the switch off."""
    from popup_cli import layout as L
    u, view = (0.0, 1.0), math.radians(90)
    lines = [(u, 2.0, False, 0, 50), (u, 2.06, True, -20, 20), (u, 2.07, True, 20, 20),
             (u, 2.2, True, 0, 60)]  # the ceiling edge, the foot in two pieces, the top
    foot = math.exp((math.log(2.06) + math.log(2.07)) / 2)
    edges, idx = _edges(lines), np.arange(4)
    assert L._edge_offset(edges, idx, 1.0, 1.5, view) == pytest.approx(foot)
    assert L._edge_offset(edges, idx, 1.0, 1.5, view, True) == pytest.approx((foot, 2.06))
    with pytest.MonkeyPatch.context() as m:
        m.setattr(L, "EDGE_PAIR_FOOT", 1.0)
        assert L._edge_offset(edges, idx, 1.0, 1.5, view) == pytest.approx(2.0)
    for rows in ([lines[0], lines[3], (u, 2.12, True, 0, 40)],  # 6 % beyond
                 [lines[0], lines[3], (u, 2.06, True, 0, 15)]):  # a short foot
        assert L._edge_offset(_edges(rows), np.arange(3), 1.0, 1.5, view) == \
            pytest.approx(2.0)
    # of two long floor lines in the window the nearer is the foot (the farther one, 3 %
    # beyond it, a low baseboard's top); the window runs from the edge's distance, its
    # lines' span-weighted one, whichever of its lines comes first
    two = [(u, 2.01, True, -20, 30), (u, 2.07, True, 20, 30)]
    assert L._edge_offset(_edges([lines[0]] + two), np.arange(3), 1.0, 1.5, view) == \
        pytest.approx(2.01)
    for ceiling in ([(u, 2.0, False, -10, 50), (u, 2.035, False, 10, 50)],
                    [(u, 2.035, False, 10, 50), (u, 2.0, False, -10, 50)]):
        # (the edge at 2.0175: 2.09 lies 3.6 % beyond it, 4.5 % beyond its nearer line)
        assert L._edge_offset(_edges(ceiling + [(u, 2.09, True, 0, 30)]), np.arange(3), 1.0,
                              1.5, view) == pytest.approx(2.09)


def test_the_feet_that_confirm_ceiling_edges_give_the_ceilings_factor():
    """Each foot that confirms its wall's ceiling edge (EDGE_PAIR_FOOT's window) and
    spans EDGE_PAIR_CEILING_SHARE of the view gives its distance over the edge's: the
    factor the ceiling's height is off by (:func:`_column_polygon` scales it by their
    median where EDGE_PAIR_CEILING of them do); marked False (a foot in front of its
    ceiling edge, EDGE_FOOT_FRONT, is True). A shorter foot gives none, and still
    confirms the edge."""
    from popup_cli import layout as L
    u, view = (0.0, 1.0), math.radians(100)
    ratios = []
    edges = _edges([(u, 2.0, False, 0, 50), (u, 2.05, True, 0, 12)])  # 12 % of the view
    assert L._edge_offset(edges, np.arange(2), 1.0, 1.5, view, ratios=ratios) == \
        pytest.approx(2.0)  # (under EDGE_PAIR_FOOT_SHARE: the wall stays on the edge)
    assert ratios == [(pytest.approx(1.025), False)]
    short = _edges([(u, 2.0, False, 0, 50), (u, 2.05, True, 0, 8)])
    ratios.clear()
    assert L._edge_offset(short, np.arange(2), 1.0, 1.5, view, ratios=ratios) == \
        pytest.approx(2.0)
    assert ratios == []


def test_a_floor_line_puts_its_wall_a_baseboards_depth_behind_it_where_lines_are_sharp(
        monkeypatch):
    """A floor line is a baseboard's foot: the layout takes its wall EDGE_FOOT_DEPTH
    camera heights behind it (its k, the distance per unit of height, that much more)
    where the lines are a photo's segments or LSD's on an RGB EDGE_FOOT_DEPTH_COLUMNS
    wide or more; on a narrower RGB (here 512 columns) a far wall's baseboard is a pixel
    or two tall and LSD's line already lies up to a pixel beyond its foot: no shift.
    Ceiling lines never move."""
    import popup_cli.layout as L
    from popup_cli.align import line_normals, segments_meta
    found, used = [], []
    real_edges, real_support = L.image_edges, L.edge_support
    monkeypatch.setattr(L, "image_edges", lambda *a: found.append(real_edges(*a)) or
                        {k: v.copy() for k, v in found[-1].items()})
    monkeypatch.setattr(L, "edge_support", lambda p, e, *a: used.append(e) or
                        real_support(p, e, *a))

    def shift(bundle):
        found.clear(), used.clear()
        layout_bundle(bundle)
        before, after = found[-1], used[-1]
        fl = before["floor"]
        assert fl.any() and (~fl).any()
        np.testing.assert_array_equal(after["k"][~fl], before["k"][~fl])
        return np.unique(np.round(after["k"][fl] - before["k"][fl], 9))
    b = analytic_room(256, seed=0)
    assert b["rgb"].shape[1] == 512
    assert shift(copy.deepcopy(b)).tolist() == [0.0]
    with_segments = copy.deepcopy(b)
    with_segments.meta["segments"] = segments_meta(line_normals(b["rgb"])[2])
    assert shift(with_segments).tolist() == [L.EDGE_FOOT_DEPTH] == [0.01]
    monkeypatch.setattr(L, "EDGE_FOOT_DEPTH_COLUMNS", 512)
    assert shift(copy.deepcopy(b)).tolist() == [0.01]


def test_the_feet_that_place_walls_set_the_ceilings_height_on_a_synth_room(monkeypatch):
    """popup synth home room 12 (a rectangle) from network-like maps, as predict makes
    them (:func:`_network_like_chain`): the fitted ceiling plane is 2.2 % low, and two
    walls whose feet furniture hides (12-13 % of their view seen) came out on their
    ceiling edges, 2 % too near; the walls on their feet stood a baseboard's depth in
    front (2 cm: 2.4 % of the near wall's 0.89 m). A wall lies EDGE_FOOT_DEPTH camera
    heights behind its foot's line, and the feet with their ceiling edges set the
    ceiling's height (EDGE_PAIR_CEILING): 2D IoU 0.965 -> 0.988, area within 1 %, the
    ceiling's height too. Either alone does less (without the baseboard's depth the
    feet say the ceiling is still 1.8 % low)."""
    import popup_cli.layout as L
    chain = _network_like_chain(12)
    iou, ceiling, area = chain()[:3]
    assert iou >= 0.985 and abs(ceiling - 1) < 0.015 and abs(area - 1) < 0.015, \
        (iou, ceiling, area)
    monkeypatch.setattr(L, "EDGE_PAIR_CEILING", 0)
    iou_plane, ceiling_plane, area_plane = chain()[:3]
    assert iou_plane < iou - 0.01 and ceiling_plane < 0.98 and area_plane < 0.98, \
        (iou_plane, ceiling_plane, area_plane)
    monkeypatch.setattr(L, "EDGE_PAIR_CEILING", 3)
    monkeypatch.setattr(L, "EDGE_FOOT_DEPTH", 0.0)
    iou_line, ceiling_line, area_line = chain()[:3]
    assert iou_line < iou - 0.015 and ceiling_line < 0.985 and area_line < 0.975, \
        (iou_line, ceiling_line, area_line)


def test_a_foot_that_confirms_a_low_ceiling_edge_places_the_wall_on_a_synth_room(monkeypatch):
    """popup synth home room 3 (an L room) from network-like maps, as predict makes
    them (:func:`_network_like_chain`): the fitted ceiling plane is 2.8 % low, so the
    walls on their ceiling edges came out 2-3 % too near (2D IoU 0.954, area 4.6 %
    small). On their feet, which their ceiling edges' floor-side lines confirm
    (EDGE_PAIR_FOOT), the area is within 3 % and the IoU 0.98; those feet also set the
    ceiling's height (EDGE_PAIR_CEILING), within 1 %."""
    import popup_cli.layout as L
    chain = _network_like_chain(3)
    iou, ceiling, area = chain()[:3]
    assert iou >= 0.975 and abs(area - 1) < 0.03 and abs(ceiling - 1) < 0.01, \
        (iou, ceiling, area)
    monkeypatch.setattr(L, "EDGE_PAIR_FOOT", 1.0)
    iou_edge, _, area_edge = chain()[:3]
    assert iou_edge < iou - 0.015 and area_edge < 0.96, (iou_edge, area_edge)


def test_a_long_foot_in_front_of_a_ceiling_edge_places_the_wall():
    """A network's ceiling plane 6 % too high puts a far wall's ceiling edge, taken at
    it, 6 % beyond the wall, where no floor line confirms it (within EDGE_TOL, 2 %):
    popup synth home room 7's far wall, 4.09 away in the depth's units (4.24 m), its
    foot at 4.12 and its ceiling line at 4.37. The long foot in front is the wall's
    (EDGE_FOOT_FRONT), and its distance over the ceiling edge's is the factor the
    ceiling is off by; a foot under half the view, one over 8 % in front, one in front
    of a short ceiling line, one within 5 % of a camera height of it (a near wall's
    baseboard, LSD's scatter), or one along a wall seen over less than 30° (a piece of
    furniture's foot) is not."""
    from popup_cli import layout as L
    u, view, idx = (0.0, 1.0), math.radians(53), np.arange(2)
    far = _edges([(u, 4.37, False, 0, 50), (u, 4.12, True, 0, 37)])
    assert L._edge_offset(far, idx, 1.0, 1.5, view) == pytest.approx(4.12)
    assert L._edge_offset(far, idx, 1.0, 1.5, view, True) == pytest.approx((4.12, 4.12))
    ratios = []
    assert L._edge_offset(far, idx, 1.0, 1.5, view, ratios=ratios) == pytest.approx(4.12)
    assert ratios == [(pytest.approx(4.12 / 4.37), True)]
    assert L._edge_offset(far, idx, 1.0, 1.5, math.radians(25)) is None
    with pytest.MonkeyPatch.context() as m:
        m.setattr(L, "EDGE_FOOT_FRONT", 1.0)
        assert L._edge_offset(far, idx, 1.0, 1.5, view) is None
    for lines in ([(u, 4.37, False, 0, 50), (u, 4.12, True, 0, 20)],  # a short foot
                  [(u, 4.37, False, 0, 50), (u, 3.95, True, 0, 37)],  # 10 % in front
                  [(u, 4.37, False, 0, 10), (u, 4.12, True, 0, 37)],  # a short ceiling line
                  [(u, 0.85, False, 0, 50), (u, 0.81, True, 0, 37)]):  # 0.04 in front
        assert L._edge_offset(_edges(lines), idx, 1.0, 1.5, view) is None


def _network_like_chain(room, rooms="home"):
    """popup synth home (or ``rooms``) room ``room`` of seed 31 from network-like maps,
    aligned and with the line segments of the room seen at 1024 columns, as predict does
    on a photo (benchmarks/bench_layout_synth.py --align --segments). Returns a function
    that runs segment, fit and layout (metric) and returns the 2D IoU against the true
    room, the ceiling's height over the true one, the area over the true area and the
    number of corners."""
    from popup_cli.align import align_bundle, find_alignment, segments_meta
    from popup_cli.analytic import add_network_errors
    from popup_cli.polygon import polygon_area
    from popup_cli.synth import synth_scene
    photo = find_alignment(synth_scene(31, room, size=(512, 1024), rooms=rooms)["rgb"])
    assert photo.aligned

    def chain():
        b = add_network_errors(synth_scene(31, room, size=(256, 512), rooms=rooms), seed=room)
        s = b.meta["synth"]
        b.arrays.pop("planes")
        b.meta["segments"] = segments_meta(photo.segments)
        align_bundle(b, rotation=photo.rotation)  # (turns the segments too)
        b.meta["align"] = photo.meta()
        true = np.array(s["floor_plan"])
        true = (np.c_[true[:, 0], np.zeros(len(true)), true[:, 1]] @ photo.rotation.T)[:, [0, 2]]
        segment_bundle(b)
        fit_bundle(b, rng=0)
        lay = layout_bundle(b, camera_height=s["camera_height"])
        return (polygon_iou(np.array(lay["polygon"]), true), lay["ceiling_y"] / s["ceiling_y"],
                lay["area"] / polygon_area(true), len(lay["polygon"]))
    return chain


@pytest.mark.parametrize("room, rooms, switch, off, on, was", [
    # large room 4, a rectangle under a sloped ceiling (no ceiling edges): the depth put
    # its right wall 12 % far, and its foot spans a quarter of its view, too little
    # alone; the corner that foot makes with the near wall lies on the photo's vertical
    # edge there, so the foot places the wall (_corner_feet): 2D IoU 0.898 -> 0.990,
    # area 1.102 -> 0.999
    (4, "large", "CORNER_FOOT_DEG", 0.0, (0.985, 0.015), (0.91, 1.08)),
    # home room 11, an L under a sloped ceiling: the depth put its right wall on its
    # baseboard's top, 6 % beyond its foot, whose line spans 73 % of its view; with
    # sharp lines the foot's line lies at the wall (EDGE_FOOT_DEPTH), so a wall more
    # than EDGE_FOOT_KEEP_SHARP (2 %) off goes onto it: 0.951 -> 0.984, area 1.021 ->
    # 0.985 (at EDGE_FOOT_KEEP, 6 %, it stayed)
    (11, "home", "EDGE_FOOT_KEEP_SHARP", "EDGE_FOOT_KEEP", (0.98, 0.02), (0.96, 1.015)),
    # large room 23, a rectangle with three chamfered corners: a side wall with no
    # ceiling edge stood 4 % beyond its foot, whose lines, with a baseboard's top above
    # them, span 35-38 % of its view; with sharp lines such a foot places it
    # (EDGE_FOOT_SHARE_SHARP): 0.895 -> 0.910, area 1.031 -> 1.014 (with half the view
    # needed, EDGE_FOOT_SHARE, it stayed)
    (23, "large", "EDGE_FOOT_SHARE_SHARP", "EDGE_FOOT_SHARE", (0.905, 0.02), (0.9, 1.025)),
])
def test_a_foot_places_a_wall_that_the_depth_put_too_far_on_a_synth_room(
        monkeypatch, room, rooms, switch, off, on, was):
    """popup synth rooms from network-like maps, as predict makes them
    (:func:`_network_like_chain`), whose walls the photo's sharp lines now place on
    their feet (each case above): the 2D IoU and the area come out near the truth, and
    with the rule's switch set back (``off``: a value, or the name of the old constant)
    as they were, below ``was``'s IoU with the area over its bound."""
    import popup_cli.layout as L
    chain = _network_like_chain(room, rooms)
    iou, _, area = chain()[:3]
    assert iou >= on[0] and abs(area - 1) < on[1], (iou, area)
    monkeypatch.setattr(L, switch, getattr(L, off) if isinstance(off, str) else off)
    iou_off, _, area_off = chain()[:3]
    assert iou_off < was[0] and area_off > was[1], (iou_off, area_off)


def test_a_chamfer_that_the_ceilings_line_shows_is_cut_on_a_synth_room(monkeypatch):
    """popup synth large room 16, a rectangle with one chamfered corner (1.3 m at 3.6 m,
    34° off one wall), from network-like maps with the photo's segments
    (:func:`_network_like_chain`): on the Manhattan frame's axes the columns' outline
    makes it a corner; the chamfer's ceiling line, over all of its view, cuts it
    (:func:`_cut_corners`): 5 corners, 2D IoU 0.977 -> 0.989, area 1.024 -> 1.012.
    Large room 21's two chamfers, which the outline made staircases of jogs: the one
    whose line explains the columns' distances is cut (0.968 -> 0.974, 8 -> 7 corners).
    With the switch off (CUT_DEG = 0) each is as it was."""
    import popup_cli.layout as L
    for room, on, corners, was, was_corners in ((16, 0.985, 5, 0.98, 4),
                                                (21, 0.972, 7, 0.97, 8)):
        chain = _network_like_chain(room, "large")
        iou, _, area, n = chain()
        assert iou >= on and n == corners and abs(area - 1) < 0.02, (room, iou, area, n)
        with monkeypatch.context() as mp:
            mp.setattr(L, "CUT_DEG", 0.0)
            iou_off, _, _, n_off = chain()
        assert iou_off < was and n_off == was_corners, (room, iou_off, n_off)


def test_a_far_walls_foot_in_front_of_its_ceiling_edge_sets_the_ceilings_height(monkeypatch):
    """popup synth home room 7 of seed 31 from network-like maps, aligned and with the
    line segments of the room seen at 1024 columns, as predict does on a photo
    (benchmarks/bench_layout_synth.py --align --segments): the fitted ceiling plane is
    6.6 % high, so the far wall's ceiling edge, taken at it, lies 6 % beyond its foot,
    where no floor line confirms it, and the wall was put on that edge (2D IoU 0.875).
    Its foot places it (EDGE_FOOT_FRONT: 0.920) and sets the ceiling's height
    (EDGE_FOOT_CEILING), within 1 %, which moves the other walls' ceiling edges too
    (0.974; 0.972 since walls go onto the feet that confirm their ceiling edges,
    EDGE_PAIR_FOOT)."""
    import popup_cli.layout as L
    chain = _network_like_chain(7)
    iou, ceiling = chain()[:2]
    assert iou >= 0.96 and abs(ceiling - 1) < 0.01, (iou, ceiling)
    monkeypatch.setattr(L, "EDGE_FOOT_CEILING", False)
    iou_foot, ceiling = chain()[:2]
    assert iou_foot < iou - 0.03 and ceiling > 1.05, (iou_foot, ceiling)
    monkeypatch.setattr(L, "EDGE_FOOT_FRONT", 1.0)
    assert chain()[0] < iou_foot - 0.03


def test_an_occluding_corner_moves_onto_the_photos_vertical_edge():
    """An L room seen from its wide arm: the wall x = -1.08 of the narrow arm is hidden
    behind the inner corner (-1.08, 0.78), which the columns put at x = -1.04 (their
    jump a column or two off); the image's vertical edge at the true corner, in three
    segments covering 75 % of the corner's height, moves it there and the hidden
    wall's far end with it (square to the far wall). One short segment, or an edge
    more than CORNER_SNAP_DEG away, or the switch off, leaves it."""
    from popup_cli import layout as L
    poly = np.array([[-5.7, -2.4], [1.7, -2.4], [1.7, 0.78], [-1.04, 0.78], [-1.04, 2.32],
                     [-5.7, 2.32]])
    true = math.atan2(-1.08, -0.78)
    fy, cy = 1.6, 1.8
    r = math.hypot(1.08, 0.78)
    low, high = -math.atan2(fy, r), math.atan2(cy, r)
    cuts = low + (high - low) * np.array([0.0, 0.25, 0.375, 0.625, 0.75, 1.0])

    def edges(lon, parts):  # parts of the three segments, 25 % of the height each
        lat = np.array([[cuts[2 * k], cuts[2 * k + 1]] for k in parts])
        return {"k": np.ones(1), "v_lon": np.full(len(parts), lon), "v_lat": lat}
    got = L._snap_occluding_corners(poly, edges(true, [0, 1, 2]), fy, cy)
    np.testing.assert_allclose(got[3], [-1.08, 0.78], atol=1e-9)
    np.testing.assert_allclose(got[4], [-1.08, 2.32], atol=1e-9)
    np.testing.assert_array_equal(np.delete(got, [3, 4], 0), np.delete(poly, [3, 4], 0))
    for e in (edges(true, [1]), edges(true + math.radians(2.5), [0, 1, 2])):
        np.testing.assert_array_equal(L._snap_occluding_corners(poly, e, fy, cy), poly)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "CORNER_SNAP_DEG", 0.0)
        np.testing.assert_array_equal(
            L._snap_occluding_corners(poly, edges(true, [0, 1, 2]), fy, cy), poly)


def test_a_wall_moves_onto_a_short_foot_that_a_rooms_vertical_corner_confirms():
    """A rectangle whose right wall the depth puts 10 % too far (x = 4.4): no ceiling
    edge, and its foot (x = 4.0) spans 23 % of its view, too little to tell from a
    bench's (EDGE_FOOT_SHARE). The image's vertical edge at the corner that foot makes
    with the near wall, floor to ceiling, confirms it: the wall goes onto the foot
    (:func:`_corner_feet`), also from 10 % too near, or with the edge at the far corner,
    but not from 30 % too far (a foot that far in front is furniture's:
    CORNER_FOOT_NEARER). Without that edge, with it CORNER_FOOT_DEG away, covering a
    third of the corner's height (a bench's end), 70 % of its view from the floor up but
    stopping at 69 % of its height (a door's jamb, under CORNER_FOOT_TOP), or the top 45 %
    (under CORNER_FOOT_COVER), with lines that are not sharp (LSD at 512 columns), with
    a long ceiling edge alone at the wall, or with the switch off, it stays."""
    from popup_cli import layout as L
    poly = np.array([[-1.0, -1.0], [4.4, -1.0], [4.4, 3.7], [-1.0, 3.7]])
    fy, cy = 1.0, 1.5
    foot = [((1.0, 0.0), 4.0, True, 95, 12)]
    true = math.atan2(4.0, 1.0)

    def edges(lon, cover=1.0, start=0.0, r=math.hypot(4, 1), lines=foot):
        low, high = -math.atan2(fy, r), math.atan2(cy, r)
        e = _edges(lines)
        e["sharp"] = True  # (a photo's segments)
        e["v_lon"] = np.array([lon])
        e["v_lat"] = np.array([[low + start * (high - low),
                                low + (start + cover) * (high - low)]])
        return e
    got = L._corner_feet(poly, edges(true), fy, cy)
    np.testing.assert_allclose(got, [[-1, -1], [4, -1], [4, 3.7], [-1, 3.7]], atol=1e-9)
    near = poly * [[1, 1], [3.6 / 4.4, 1], [3.6 / 4.4, 1], [1, 1]]  # the depth 10 % short
    got = L._corner_feet(near, edges(true), fy, cy)
    np.testing.assert_allclose(got, [[-1, -1], [4, -1], [4, 3.7], [-1, 3.7]], atol=1e-9)
    far_corner = edges(math.atan2(4.0, -3.7), r=math.hypot(4.0, 3.7))  # the other end's
    got = L._corner_feet(poly, far_corner, fy, cy)
    np.testing.assert_allclose(got, [[-1, -1], [4, -1], [4, 3.7], [-1, 3.7]], atol=1e-9)
    far = poly * [[1, 1], [5.2 / 4.4, 1], [5.2 / 4.4, 1], [1, 1]]  # 30 % long: a foot that
    # far in front is furniture's (CORNER_FOOT_NEARER)
    np.testing.assert_array_equal(L._corner_feet(far, edges(true), fy, cy), far)
    no_edge, blunt = _edges(foot), edges(true)
    no_edge["v_lon"], no_edge["v_lat"] = np.zeros(0), np.zeros((0, 2))
    blunt["sharp"] = False  # (LSD at under EDGE_FOOT_DEPTH_COLUMNS)
    ceiling_alone = edges(true, lines=foot + [((1.0, 0.0), 4.4, False, 100, 40)])
    for e in (no_edge, edges(true + math.radians(1.0)), edges(true, cover=1 / 3),
              edges(true, cover=0.7), edges(true, cover=0.45, start=0.55), blunt,
              ceiling_alone):  # (a long ceiling edge alone at the wall: _fit_edges's)
        np.testing.assert_array_equal(L._corner_feet(poly, e, fy, cy), poly)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "CORNER_FOOT_DEG", 0.0)
        np.testing.assert_array_equal(L._corner_feet(poly, edges(true), fy, cy), poly)


def test_a_ceiling_line_across_a_corner_cuts_it_into_a_chamfer():
    """A rectangle's corner (2.5, 1.5) cut by a chamfer from (1.5, 1.5) to (2.5, 0.5):
    its ceiling line (plan normal (1, 1), 2.12 away) covers 89 % of its view, so the
    corner of the columns' outline becomes the chamfer (:func:`_cut_corners`), and so
    does a staircase of two 0.5 jogs there (the Manhattan frame's axes). It stays a
    corner with the line covering 40 % of the view, with a floor line there instead (a
    rug's edge), where the columns' distances say the corner, with the line at 8° off a
    wall, or with the switch off; nor is a spike of the outline (a turn of 161°, over
    CUT_TURN_DEG) capped by a line across it. Each guard alone: a 0.42 cut goes with
    the camera 1 high, not 1.2 (MIN_WALL camera heights); a cut seen 24.5° from end-on
    stays (GRAZING_EDGE_DEG); one leaving 0.3 of a wall stays where one leaving 0.5 is
    cut; jogs longer than EDGE_JOG_MAX camera heights stay; two corners' lines cut
    both."""
    from popup_cli import layout as L
    rect = np.array(RECT, float)
    chamfered = np.array([[-2.0, -3.0], [2.5, -3.0], [2.5, 0.5], [1.5, 1.5], [-2.0, 1.5]])
    steps = np.array([[-2.0, -3.0], [2.5, -3.0], [2.5, 1.0], [2.0, 1.0], [2.0, 1.5],
                      [-2.0, 1.5]])
    d = 3.0 / math.sqrt(2.0)  # (lon 101.3° to 135°)
    line = _edges([((1.0, 1.0), d, False, 118, 30)])
    measured = _column_distances(chamfered)
    for poly in (rect, steps):
        got = L._cut_corners(poly, line, 1.0, 1.5, measured)
        assert len(got) == 5 and _corner_error(got, chamfered) < 1e-9, got
        got = L._cut_corners(poly, line, 1.0, 1.5)  # (no columns' distances)
        assert len(got) == 5 and _corner_error(got, chamfered) < 1e-9, got
    tilt = math.radians(8.0)  # a line 8° off the right wall, from (2.5, 0.5) to (2.36, 1.5)
    steep = _edges([((math.cos(tilt), math.sin(tilt)), 2.5 * math.cos(tilt) +
                     0.5 * math.sin(tilt), False, 112, 20)])
    for lines, dist in ((_edges([((1.0, 1.0), d, False, 118, 13)]), measured),
                        (_edges([((1.0, 1.0), d, True, 118, 30)]), measured),
                        (line, _column_distances(rect)), (steep, None)):
        np.testing.assert_array_equal(L._cut_corners(rect, lines, 1.0, 1.5, dist), rect)
    spike = np.array([[-2.0, -3.0], [2.5, -3.0], [2.6, 6.0], [1.0, 1.5], [-2.0, 1.5]])
    across = _edges([((0.0, 1.0), 3.0, False, 146, 12)])  # z = 3, lon 140° to 153°
    np.testing.assert_array_equal(L._cut_corners(spike, across, 1.0, 1.5), spike)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "CUT_TURN_DEG", 180.0)
        assert len(L._cut_corners(spike, across, 1.0, 1.5)) == 6
        mp.setattr(L, "CUT_DEG", 0.0)
        np.testing.assert_array_equal(L._cut_corners(rect, line, 1.0, 1.5, measured), rect)

    def cut(p, q, poly=rect, fy=1.0):  # the ceiling line from p to q over 90 % of its view
        p, q = np.asarray(p, float), np.asarray(q, float)
        u = np.array([q[1] - p[1], p[0] - q[0]])
        u /= np.linalg.norm(u) * (1.0 if u @ p > 0 else -1.0)
        lon_p, lon_q = (math.degrees(math.atan2(e[0], -e[1])) for e in (p, q))
        view = (lon_q - lon_p + 180.0) % 360.0 - 180.0
        return L._cut_corners(poly, _edges([(u, u @ p, False, lon_p + view / 2,
                                              0.9 * abs(view))]), fy, 1.5)
    short = ((2.5, 1.2), (2.2, 1.5))  # 0.42 long
    assert len(cut(*short)) == 5 and len(cut(*short, fy=1.2)) == 4
    assert len(cut((2.5, -2.5), (1.0, 1.5))) == 4  # seen 24.5° from end-on at (2.5, -2.5)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "GRAZING_EDGE_DEG", 0.0)
        assert len(cut((2.5, -2.5), (1.0, 1.5))) == 5
        assert len(cut((2.5, 0.5), (-1.7, 1.5))) == 4  # 0.3 of the wall left
        assert len(cut((2.5, 0.5), (-1.5, 1.5))) == 5  # 0.5
    assert len(cut((2.5, 0.5), (1.5, 1.5), poly=steps, fy=0.45)) == 6  # jogs over 0.45
    assert len(cut((2.5, 0.5), (1.5, 1.5), poly=steps, fy=0.55)) == 5
    two = _edges([((1.0, 1.0), d, False, 118, 30),  # the chamfer and (-1, 1.5)-(-2, 0.5)
                  ((-1.0, 1.0), 2.5 / math.sqrt(2.0), False, -125, 38)])
    got = L._cut_corners(rect, two, 1.0, 1.5)
    assert len(got) == 6 and _corner_error(got, [[-2.0, -3.0], [2.5, -3.0], [2.5, 0.5],
                                                 [1.5, 1.5], [-1.0, 1.5], [-2.0, 0.5]]) < 1e-9


def test_ceiling_lines_meeting_at_a_corner_set_the_ceiling_and_bring_a_far_wall_in():
    """RECT under a ceiling 1.5 above the camera (floor 1 below), its left wall x = -2
    hidden at its foot (beds) and put 1.9x too far by the network (x = -3.8), the ceiling
    plane 25 % low (1.125). The left wall's ceiling line and the front wall's (z = -3)
    end where the two cross, at the room's corner (-2, -3), seen at -33.7° whatever the
    ceiling's height (:func:`_ceiling_corner_pairs`); the front wall's foot at 3 over its
    line's k (2) gives the ceiling's height, 1.5 (:func:`_ceiling_from_corners`), and at
    that height the left wall's line lies at 2: the wall moves there, 1.9x nearer,
    past EDGE_WINDOW (:func:`_onto_ceiling_corners`, EDGE_WINDOW_WIDE where the height
    was found off), though not 2.5x (x = -5), nor where its line covers 40 % of its
    view only; at the plane's own height the window is EDGE_CEILING_ALONE_WINDOW (1.2:
    a wall 15 % far comes in, also through :func:`_column_polygon`, whose columns'
    distances would keep it from a ceiling edge alone). The height stays with a
    front line that stops 14° short of the corner (a door's lintel), with the plane only
    5 % off or 60 % off (past EDGE_WINDOW), with two feet that disagree, with the front wall not on its foot (a
    bench's, 10 % in front), or with the switch off; the wall stays where a
    line places it or its edges keep it (between a ceiling line and a foot, within
    EDGE_BRACKET), or where its neighbour is not on its own ceiling line; the pair's
    other wall (the right one, put at 4.75) comes in as the left one does. Through
    :func:`_column_polygon` the same, and nothing where the new height would not have
    the photo's lines confirm CEILING_CORNER_GAIN more of the walls' view."""
    from popup_cli import layout as L
    wide = L.EDGE_WINDOW_WIDE  # (the window where the height was found off)
    far = np.array([[-3.8, -3.0], [2.5, -3.0], [2.5, 1.5], [-3.8, 1.5]])
    left = ((-1.0, 0.0), 2.0, False, -80.3, 93.2)  # ceiling line, lon -126.9° to -33.7°
    front = ((0.0, -1.0), 3.0, False, 3.05, 73.5)  # lon -33.7° to 39.8°
    foot = ((0.0, -1.0), 3.0, True, 0.0, 30.0)
    edges = _edges([left, front, foot])
    assert L._ceiling_corner_pairs(far, edges) == [(3, 0, 1)]
    cy = L._ceiling_from_corners(far, edges, 1.0, 1.125)
    assert cy == pytest.approx(1.5)
    got = L._onto_ceiling_corners(far, edges, 1.0, cy, wide)
    assert _corner_error(got, RECT) < 1e-9, got
    # with the height the plane's, EDGE_CEILING_ALONE_WINDOW: a wall 15 % far comes in
    near = far.copy()
    near[[0, 3], 0] = -2.3
    np.testing.assert_array_equal(L._onto_ceiling_corners(far, edges, 1.0, 1.5), far)
    assert _corner_error(L._onto_ceiling_corners(near, edges, 1.0, 1.5), RECT) < 1e-9
    lintel = _edges([left, ((0.0, -1.0), 3.0, False, 9.9, 59.7), foot])  # from -20°
    assert L._ceiling_corner_pairs(far, lintel) == []
    assert L._ceiling_from_corners(far, lintel, 1.0, 1.125) == 1.125
    assert L._ceiling_from_corners(far, edges, 1.0, 1.5 / 1.05) == 1.5 / 1.05
    assert L._ceiling_from_corners(far, edges, 1.0, 1.5 / 1.6) == 1.5 / 1.6  # past EDGE_WINDOW
    other = _edges([left, front, foot, ((-1.0, 0.0), 3.8, True, -80.0, 30.0)])  # 2.85
    assert L._ceiling_from_corners(far, other, 1.0, 1.125) == 1.125
    nearer = _edges([left, front, ((0.0, -1.0), 2.7, True, 0.0, 30.0)])  # 10 % in front
    assert L._ceiling_from_corners(far, nearer, 1.0, 1.125) == 1.125  # (not on it)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "CEILING_CORNER_DEG", 0.0)
        assert L._ceiling_from_corners(far, edges, 1.0, 1.125) == 1.125
    farther = far.copy()
    farther[[0, 3], 0] = -5.0
    np.testing.assert_array_equal(L._onto_ceiling_corners(farther, edges, 1.0, 1.5, wide), farther)
    short = _edges([((-1.0, 0.0), 2.0, False, -52.35, 37.3), front, foot])  # to -71°
    assert L._ceiling_corner_pairs(far, short) == [(3, 0, 1)]
    np.testing.assert_array_equal(L._onto_ceiling_corners(far, short, 1.0, 1.5, wide), far)
    placed = _edges([left, front, foot, ((-1.0, 0.0), 3.8, True, -80.0, 20.0)])
    np.testing.assert_array_equal(L._onto_ceiling_corners(far, placed, 1.0, 1.5, wide), far)
    bracket = _edges([left, front, foot, ((-1.0, 0.0), 3.7, False, -80.0, 30.0),
                      ((-1.0, 0.0), 3.9, True, -80.0, 30.0)])  # 2.7 % in front, 2.6 % beyond
    np.testing.assert_array_equal(L._onto_ceiling_corners(far, bracket, 1.0, 1.5, wide), far)
    # the other wall of the pair: the right wall x = 2.5 put at 4.75 comes in the same way
    right = _edges([front, foot, ((1.0, 0.0), 2.5, False, 80.4, 81.2)])  # 39.8° to 121°
    far_right = np.array([[-2.0, -3.0], [4.75, -3.0], [4.75, 1.5], [-2.0, 1.5]])
    assert L._ceiling_corner_pairs(far_right, right) == [(0, 0, 2)]
    assert L._ceiling_from_corners(far_right, right, 1.0, 1.125) == pytest.approx(1.5)
    got = L._onto_ceiling_corners(far_right, right, 1.0, 1.5, wide)
    assert _corner_error(got, RECT) < 1e-9, got
    off = far.copy()
    off[:2, 1] = -3.3  # the front wall 10 % beyond its ceiling line
    np.testing.assert_array_equal(L._onto_ceiling_corners(off, edges, 1.0, 1.5, wide), off)
    # the whole pass (_column_polygon) from the network's distances to the far wall
    edges.update(v_lon=np.zeros(0), v_lat=np.zeros((0, 2)))

    def outline():
        out = L._column_polygon(_column_distances(far), 1.0, 1.125, 1.0, True, "auto", True,
                                True, wall_directions=[0.0, 90.0], edges=edges)
        return np.array(out["polygon"]), out["ceiling_y"]
    poly, ceiling = outline()
    assert _corner_error(poly, RECT) < 1e-3 and ceiling == pytest.approx(1.5), poly
    # the height right, a wall 15 % far that the columns' distances hold (no ceiling edge
    # alone would move it): onto its line at the corner, the height kept
    out = L._column_polygon(_column_distances(near), 1.0, 1.5, 1.0, True, "auto", True, True,
                            wall_directions=[0.0, 90.0], edges=edges)
    assert _corner_error(np.array(out["polygon"]), RECT) < 1e-3, out["polygon"]
    assert out["ceiling_y"] == pytest.approx(1.5)
    for name, value in (("CEILING_CORNER_DEG", 0.0), ("CEILING_CORNER_GAIN", 1.01)):
        with pytest.MonkeyPatch.context() as mp:  # off; or the lines must confirm more
            mp.setattr(L, name, value)
            poly, ceiling = outline()
            assert _corner_error(poly, far) < 1e-3 and ceiling == pytest.approx(1.125), poly


def test_fill_notches_fills_a_corner_behind_furniture_under_the_ceiling_edge():
    """A notch at a corner of the column outline (a wardrobe standing there) goes where
    the ceiling edge of either wall runs on behind it; a room's own inner corner, whose
    walls show only their own ceiling edges, stays."""
    from popup_cli.layout import _fill_notches
    notch = np.array([[-1.4, -0.3], [-1.4, -0.9], [3.5, -0.9], [3.5, 1.5], [-3.2, 1.5],
                      [-3.2, -0.3]], float)
    room = [[-3.2, -0.9], [3.5, -0.9], [3.5, 1.5], [-3.2, 1.5]]
    front, left = (0.0, -1.0), (-1.0, 0.0)
    for lines in ([(front, 0.9, False, 0, 147)],  # the front wall's edge across the notch
                  [(left, 3.2, False, -94, 40)]):  # the left wall's
        got = _fill_notches(notch, _edges(lines), 1.0, 1.5)
        assert len(got) == 4 and _corner_error(got, room) < 1e-9, lines
    own = [(front, 0.3, False, -81, 6), (left, 1.4, False, -67, 20),  # the notch's own
           (front, 0.9, False, 10, 130), (left, 3.2, False, -100, 28)]  # and the walls'
    for lines in (own, [(front, 0.9, True, 0, 147)],  # a floor line (furniture's foot)
                  [((0.0, 1.0), 1.5, False, 180, 60)]):  # the back wall's only
        np.testing.assert_array_equal(_fill_notches(notch, _edges(lines), 1.0, 1.5), notch)


def test_fill_notches_keeps_a_corner_whose_walls_hold_the_ceiling():
    """A line across the notch (a cabinet's top, taken for the front wall's ceiling
    edge) fills it only where no wall of the notch is seen meeting the ceiling: an
    arm of a T room, its walls meeting the ceiling, stays."""
    from popup_cli.layout import _fill_notches
    notch = np.array([[-1.4, -0.3], [-1.4, -0.9], [3.5, -0.9], [3.5, 1.5], [-3.2, 1.5],
                      [-3.2, -0.3]], float)
    lines = _edges([((0.0, -1.0), 0.9, False, 0, 147)])
    met = _column_distances(notch)  # every wall of the outline seen meeting the ceiling
    np.testing.assert_array_equal(_fill_notches(notch, lines, 1.0, 1.5, met), notch)
    lon = (np.arange(512) + 0.5) / 512 * 2 * np.pi - np.pi
    behind = np.degrees(lon) < -60  # the notch's two walls: only the seen extent there
    got = _fill_notches(notch, lines, 1.0, 1.5, np.where(behind, np.nan, met))
    assert len(got) == 4


def test_drop_short_walls_keeps_the_sides_of_a_notch_that_holds_the_ceiling():
    """A short side of a notch is no jog when the notch's face is seen meeting the
    ceiling (a U room's base seen blurred, its notch 0.35 camera heights deep); without
    that evidence, or for a side under half the limit, the side merges as before."""
    from popup_cli.layout import _drop_short_walls
    u = np.array(U_ROOM, float)
    u[4:6, 1] = 0.95  # the notch 0.32 deep: its sides shorter than 0.4 camera heights
    limit = 0.4 * 1.5
    met = _column_distances(u)
    kept = _drop_short_walls(u, limit, met)
    assert len(kept) == 8 and _corner_error(kept, u) < 1e-9
    assert len(_drop_short_walls(u, limit)) < 8  # no ceiling evidence: jogs, merged
    lon = (np.arange(512) + 0.5) / 512 * 2 * np.pi - np.pi
    face = np.abs(np.degrees(lon)) > 150  # the face's columns: ceiling seen beyond it
    assert len(_drop_short_walls(u, limit, np.where(face, 2.0 * met, met))) < 8
    assert len(_drop_short_walls(u, 2.0 * 1.5, met)) < 8  # sides under half the limit


def test_merge_jogs_joins_walls_under_one_straight_ceiling_edge():
    """A jog of the column outline (a bed along part of a wall) under one straight
    ceiling edge is no step of the wall: both walls become one at the edge's distance;
    a real step steps its ceiling edge too and stays, and so does a long jog."""
    from popup_cli.layout import _merge_jogs
    jog = np.array([[-2, -3], [3, -3], [3, -1], [2.4, -1], [2.4, 1.5], [-2, 1.5]], float)
    right = (1.0, 0.0)  # walls facing +x, seen from longitude 45° to 122°
    one = _edges([(right, 2.6, False, 83, 74)])
    got = _merge_jogs(jog, one, 1.0, 1.5)
    room = [[-2, -3], [2.6, -3], [2.6, 1.5], [-2, 1.5]]
    assert len(got) == 4 and _corner_error(got, room) < 1e-9
    # a ceiling line longer than both walls' views is cut to them (the corners stay)
    assert _corner_error(_merge_jogs(jog, _edges([(right, 2.6, False, 90, 120)]), 1.0, 1.5),
                         room) < 1e-9
    for lines in ([(right, 3.0, False, 58, 25), (right, 2.4, False, 95, 50)],  # a real step
                  [(right, 2.6, False, 95, 50)],  # the edge along one wall only
                  [(right, 3.2, False, 83, 74)],  # beyond both walls (a soffit's edge)
                  [(right, 2.6, True, 83, 74)],  # a floor line (furniture's foot)
                  [((1.0, 0.2), 2.6, False, 83, 74)]):  # not along the walls
        np.testing.assert_array_equal(_merge_jogs(jog, _edges(lines), 1.0, 1.5), jog)
    np.testing.assert_array_equal(_merge_jogs(jog, one, 0.5, 1.5), jog)  # 1.2 heights long


def test_fit_edges_moves_a_wall_only_where_its_floor_and_ceiling_edges_agree():
    from popup_cli.layout import _fit_edges
    room = np.array([[-2.0, -1.5], [2.0, -1.5], [2.0, 1.5], [-2.0, 1.5]])
    front = (0.0, -1.0)  # the wall at z = -1.5, seen around longitude 0
    both = _edges([(front, 1.65, True, 5, 20), (front, 1.65, False, -5, 30)])
    moved = _fit_edges(room, both, 1.0, 1.5)
    np.testing.assert_allclose(moved, [[-2, -1.65], [2, -1.65], [2, 1.5], [-2, 1.5]],
                               atol=1e-9)
    # the floor-side line may lie farther (the top of a baseboard taken at the floor)
    duct = _edges([(front, 1.80, True, 5, 20), (front, 1.65, False, -5, 30)])
    np.testing.assert_allclose(_fit_edges(room, duct, 1.0, 1.5)[:2], [[-2, -1.65], [2, -1.65]],
                               atol=1e-9)
    for lines in ([(front, 1.65, True, 5, 20)],  # the floor edge alone (a bench's foot)
                  [(front, 1.65, True, 5, 20), (front, 1.75, False, 0, 20)],  # floor nearer
                  [(front, 1.95, True, 5, 20), (front, 1.65, False, 0, 20)],  # too far above
                  [(front, 1.65, True, 5, 20), (front, 1.65, False, 0, 5)],  # ceiling too short
                  [(front, 3.2, True, 5, 20), (front, 3.2, False, 0, 20)],  # too far off
                  [(front, 1.65, True, 175, 20), (front, 1.65, False, 180, 20)],  # behind
                  [((0.2, -1.0), 1.65, True, 5, 20), ((0.2, -1.0), 1.65, False, 0, 20)],
                  # within the lines' own scatter (EDGE_KEEP, 2 %) the wall stays
                  [(front, 1.52, True, 5, 20), (front, 1.52, False, -5, 30)]):
        np.testing.assert_array_equal(_fit_edges(room, _edges(lines), 1.0, 1.5), room)


def test_fit_edges_looks_farther_where_nothing_is_seen_near_the_depths_wall():
    """A wall with no edge within EDGE_WINDOW (1.35×) of the depth's distance moves up
    to EDGE_WINDOW_WIDE (2×) farther onto a ceiling edge that its foot confirms (0001's
    living-room wall: the network's depth 45 % short, its edges at 3.8 camera heights),
    and there onto that foot, 4 % beyond the edge (EDGE_PAIR_FOOT);
    not where a long floor line lies near the depth's distance (a floor line cannot be
    seen beyond a wall: that is its foot, under a sloped ceiling whose edge is
    elsewhere), not onto a pair only the far floor-side rise confirms, nor with the
    switch off (EDGE_WINDOW_WIDE = EDGE_WINDOW)."""
    from popup_cli import layout as L
    room = np.array([[-2.0, -1.5], [2.0, -1.5], [2.0, 1.5], [-2.0, 1.5]])
    front = (0.0, -1.0)  # the wall at z = -1.5, seen from longitude -53° to 53°
    far = [(front, 2.6, False, 0, 40), (front, 2.7, True, 5, 30)]
    np.testing.assert_allclose(L._fit_edges(room, _edges(far), 1.0, 1.5)[:2],
                               [[-2, -2.7], [2, -2.7]], atol=1e-9)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(L, "EDGE_PAIR_FOOT", 1.0)
        np.testing.assert_allclose(L._fit_edges(room, _edges(far), 1.0, 1.5)[:2],
                                   [[-2, -2.6], [2, -2.6]], atol=1e-9)
    for lines in (far + [(front, 1.5, True, 0, 60)],  # its foot is seen where it is
                  [(front, 2.6, False, 0, 40), (front, 3.05, True, 5, 30)]):  # 1.17 above
        np.testing.assert_array_equal(L._fit_edges(room, _edges(lines), 1.0, 1.5), room)
    with pytest.MonkeyPatch.context() as m:
        m.setattr(L, "EDGE_WINDOW_WIDE", L.EDGE_WINDOW)
        np.testing.assert_array_equal(L._fit_edges(room, _edges(far), 1.0, 1.5), room)


def test_fit_edges_keeps_a_wall_between_its_ceiling_edge_and_its_foot():
    """A ceiling line 4 % nearer than the wall (LSD a row off on a soft ceiling edge at
    256x512) with a floor-side line at the wall's foot or its baseboard's top beyond:
    the wall lies between the two and stays (EDGE_BRACKET); a wall outside them moves
    to the ceiling line as before, and so it does with the switch off."""
    from popup_cli import layout as L
    room = np.array([[-2.0, -1.5], [2.0, -1.5], [2.0, 1.5], [-2.0, 1.5]])
    front = (0.0, -1.0)
    for foot in (1.5, 1.59):
        pair = _edges([(front, foot, True, 5, 20), (front, 1.44, False, -5, 30)])
        np.testing.assert_array_equal(L._fit_edges(room, pair, 1.0, 1.5), room)
    outside = _edges([(front, 1.41, True, 5, 20), (front, 1.38, False, -5, 30)])
    np.testing.assert_allclose(L._fit_edges(room, outside, 1.0, 1.5)[:2],
                               [[-2, -1.38], [2, -1.38]], atol=1e-9)
    with pytest.MonkeyPatch.context() as mp:  # the switch back
        mp.setattr(L, "EDGE_BRACKET", -1.0)
        pair = _edges([(front, 1.5, True, 5, 20), (front, 1.44, False, -5, 30)])
        np.testing.assert_allclose(L._fit_edges(room, pair, 1.0, 1.5)[:2],
                                   [[-2, -1.44], [2, -1.44]], atol=1e-9)


def test_fit_edges_turns_a_free_wall_onto_its_edges_direction():
    """A free wall 2.9° off its image edges (a network's depth tilted it): it turns onto
    their direction and distance (EDGE_TURN_DEG); not where the columns' distances, exact
    along the wall as it is, would fit the turned wall worse by EDGE_TURN_RMS, nor with
    the switch off."""
    from popup_cli import layout as L
    poly = np.array([[-2.0, -1.5], [2.0, -1.7], [2.0, 1.5], [-2.0, 1.5]])
    lines = _edges([((0.0, -1.0), 1.6, True, 5, 20), ((0.0, -1.0), 1.6, False, -5, 30)])
    got = L._fit_edges(poly, lines, 1.0, 1.5)
    np.testing.assert_allclose(got, [[-2, -1.6], [2, -1.6], [2, 1.5], [-2, 1.5]], atol=1e-9)
    wavy = _column_distances(poly) * (1 + 0.04 * np.sin(np.linspace(0, 12 * np.pi, 512)))
    np.testing.assert_allclose(L._fit_edges(poly, lines, 1.0, 1.5, wavy), got, atol=1e-9)
    exact = _column_distances(poly)
    np.testing.assert_array_equal(L._fit_edges(poly, lines, 1.0, 1.5, exact), poly)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "EDGE_TURN_DEG", 0.0)
        np.testing.assert_array_equal(L._fit_edges(poly, lines, 1.0, 1.5), poly)


def test_fit_edges_moves_a_wall_onto_a_long_ceiling_edge_alone_where_the_depth_is_rough():
    """No floor line along the wall (furniture all along its foot): a ceiling edge over
    half its view, within 20 % of it, moves it (EDGE_CEILING_ALONE) where the columns'
    distances scatter that much anyway (a network's: the move must explain them within
    EDGE_TURN_RMS of the wall as it was); exact distances keep it; so does a short edge,
    one too far off, or the switch off."""
    from popup_cli import layout as L
    room = np.array([[-2.0, -1.5], [2.0, -1.5], [2.0, 1.5], [-2.0, 1.5]])
    front = (0.0, -1.0)  # seen over 106°
    edge = _edges([(front, 1.56, False, 0, 60)])
    rough = _column_distances(room) * (1 + 0.08 * np.sin(np.linspace(0, 14 * np.pi, 512)))
    np.testing.assert_allclose(L._fit_edges(room, edge, 1.0, 1.5, rough)[:2],
                               [[-2, -1.56], [2, -1.56]], atol=1e-9)
    np.testing.assert_array_equal(L._fit_edges(room, edge, 1.0, 1.5, _column_distances(room)),
                                  room)
    for lines in ([(front, 1.6, False, 0, 40)], [(front, 1.85, False, 0, 60)]):
        np.testing.assert_array_equal(L._fit_edges(room, _edges(lines), 1.0, 1.5, rough), room)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "EDGE_CEILING_ALONE", np.inf)
        np.testing.assert_array_equal(L._fit_edges(room, edge, 1.0, 1.5, rough), room)


def test_fit_edges_moves_a_wall_onto_its_foot_when_no_ceiling_edge_is_seen():
    """No ceiling edge along a wall (a soffit in front of it, EVL B's TV wall): a long
    floor line with its baseboard's top just beyond is the wall's foot, the nearest such
    (the baseboard's top has its own line above it too); a floor line alone, a short
    one, one with nothing just above it, or one within EDGE_FOOT_KEEP (6 %) of the wall
    leaves it; a ceiling edge that its floor lines confirm wins."""
    from popup_cli.layout import EDGE_FOOT_KEEP, _fit_edges
    room = np.array([[-2.0, -1.5], [2.0, -1.5], [2.0, 1.5], [-2.0, 1.5]])
    front = (0.0, -1.0)  # the wall at z = -1.5, seen from longitude -53° to 53°
    foot = [(front, 1.25, True, 0, 60), (front, 1.35, True, 5, 60), (front, 1.45, True, 0, 30)]
    np.testing.assert_allclose(_fit_edges(room, _edges(foot), 1.0, 1.5)[:2],
                               [[-2, -1.25], [2, -1.25]], atol=1e-9)
    both = foot + [(front, 1.35, False, 0, 40)]  # the ceiling edge over the baseboard's top
    np.testing.assert_allclose(_fit_edges(room, _edges(both), 1.0, 1.5)[:2],
                               [[-2, -1.35], [2, -1.35]], atol=1e-9)
    near = 1.5 * (1 - EDGE_FOOT_KEEP) + 0.01
    for lines in ([(front, 1.25, True, 0, 60)],  # no baseboard's top
                  [(front, 1.25, True, 0, 40), (front, 1.35, True, 0, 40)],  # under half the view
                  [(front, 1.25, True, 0, 60), (front, 1.45, True, 0, 60)],  # top too far above
                  [(front, near, True, 0, 60), (front, near * 1.08, True, 0, 60)]):
        np.testing.assert_array_equal(_fit_edges(room, _edges(lines), 1.0, 1.5), room)


def test_layout_edges_put_the_wall_behind_a_wardrobe_onto_its_image_edges(tmp_path,
                                                                          monkeypatch):
    """popup synth room 12 of seed 31 (home sizes, as benchmarks/bench_layout_synth.py
    --align): a wardrobe fills a corner, and the columns' wall pixels put the wall
    behind it 15 cm too near (2D IoU 0.934); the image's floor and ceiling edges of that
    wall agree on its distance (0.993), and so, from the maps alone, does the ceiling's
    edge on it above the wardrobe (layout.CEILING_REACH, 0.978). (The fitted walls'
    outline, which these maps' exact planes give, is left out with PILLAR_ALONE = 0: the
    wardrobe's face in front of the corner then stays and the outline is refused; with
    it the wardrobe goes and the fitted walls give 0.998.) --no-edges gives the maps'
    outline back, here on network-like maps (columns' outline 0.936, with edges 0.972)."""
    import popup_cli.layout as layout_module
    from popup_cli.align import align_bundle
    from popup_cli.analytic import add_network_errors
    from popup_cli.synth import synth_scene

    def chain(edges, network=False):
        b = synth_scene(31, 12, size=(256, 512), rooms="home")
        if network:
            b = add_network_errors(b, seed=12)
        true = np.array(b.meta["synth"]["floor_plan"])
        b.arrays.pop("planes")
        assert align_bundle(b).aligned and b.meta["align"]["manhattan"]
        r = np.asarray(b.meta["align"]["rotation"])
        true = (np.c_[true[:, 0], np.zeros(len(true)), true[:, 1]] @ r.T)[:, [0, 2]]
        segment_bundle(b)
        fit_bundle(b, rng=0)
        lay = layout_bundle(b, camera_height=b.meta["synth"]["camera_height"], edges=edges)
        assert b.meta["stages"][-1]["params"]["edges"] is edges
        return polygon_iou(np.array(lay["polygon"]), true), lay, b

    walls, lay, _ = chain(True)
    assert walls >= 0.99 and "evidence" not in lay and len(lay["polygon"]) == 4
    with monkeypatch.context() as m:
        m.setattr(layout_module, "PILLAR_ALONE", 0.0)
        with_edges, lay, b = chain(True)
        without, lay_without, _ = chain(False)
        assert with_edges >= 0.98 and without >= 0.97, (with_edges, without)
        assert lay["evidence"] == "columns" and lay["manhattan"] and len(lay["polygon"]) == 4
        m.setattr(layout_module, "CEILING_REACH", False)
        assert chain(False)[0] <= 0.95
    with_edges, lay, b = chain(True, network=True)
    without, lay_without, _ = chain(False, network=True)
    assert with_edges >= without + 0.02 and lay["evidence"] == "columns"
    src = tmp_path / "fit.npz"
    b.arrays.pop("layout_depth")
    b.meta.pop("layout")
    from popup_cli.bundle import write_bundle
    write_bundle(b, src)
    for flag, area in (("--edges", lay["area"]), ("--no-edges", lay_without["area"])):
        proc = run_popup("layout", src, flag, "--camera-height",
                         str(b.meta["synth"]["camera_height"]), "--json", tmp_path / "l.json")
        assert proc.returncode == 0, proc.stderr
        got = json.loads((tmp_path / "l.json").read_text())
        assert got["area"] == pytest.approx(area)


def _wall_frames(plan):
    """Each wall of a floor plan: (its plan normal away from the camera, its distance,
    the longitude it starts at and the angle it spans as seen from the camera)."""
    for a, c in zip(plan, np.roll(plan, -1, 0)):
        t = (c - a) / np.linalg.norm(c - a)
        u = np.array([t[1], -t[0]])
        u = u if u @ a > 0 else -u
        lon_a, lon_c = np.arctan2(a[0], -a[1]), np.arctan2(c[0], -c[1])
        view = (lon_c - lon_a) % (2 * np.pi)
        lo, view = (lon_c, 2 * np.pi - view) if view > np.pi else (lon_a, view)
        yield u, float(u @ a), lo, view


def _ceiling_line_errors(e, plan, cy):
    """Per wall, the relative distance error of its longest ceiling line (image_edges'
    ``e``) within 10 % of the wall."""
    out = []
    for u, d, lo, view in _wall_frames(plan):
        mine = (e["normal"] @ u > np.cos(np.radians(2))) & ((e["lon"] - lo) % (2 * np.pi) < view)
        ceil = np.flatnonzero(mine & ~e["floor"])
        near = ceil[np.abs(e["k"][ceil] * cy / d - 1) < 0.1]
        out.append(e["k"][near[np.argmax(e["span"][near])]] * cy / d - 1)
    return np.array(out)


def test_edge_support_says_which_walls_the_photos_edges_confirm():
    """popup synth home room 12 (a rectangle, flat ceiling; exact heights): on its true
    plan each wall has its ceiling edge in the image's lines along nearly all of its view
    (measured 0.92-0.98: a line covers the longitudes between its ends, more than its
    great circle's angle off the horizon, which gave 0.68-0.84) and one wall, behind
    furniture, little of its foot (0.15); the wall x = 2.17 moved 10 % out has neither
    (its lines lie 9 % in front of it, past EDGE_SUPPORT_TOL; only a short ceiling-side
    line 2 % beyond it gives it 0.08), the others keep theirs; in an L the wall the
    camera sees from behind, past the inner corner, and the one wholly behind a nearer
    wall count no view."""
    from popup_cli.layout import edge_support, image_edges
    from popup_cli.synth import synth_scene
    b = synth_scene(31, 12, size=(256, 512), rooms="home")
    s = b.meta["synth"]
    plan = np.array(s["floor_plan"])
    e = image_edges(b["rgb"])
    got = edge_support(plan, e, s["camera_height"], s["ceiling_y"])
    assert (got[:, 1] > 0.9).all() and got[:, 0].min() < 0.2 < got[:, 0].max(), got
    assert np.all(got[:, 2] >= np.maximum(got[:, 0], got[:, 1]))
    assert np.degrees(got[:, 3]).sum() == pytest.approx(360.0, abs=1.5)
    moved = plan.copy()
    moved[1:3, 0] *= 1.1
    after = edge_support(moved, e, s["camera_height"], s["ceiling_y"])
    assert after[1, 2] < 0.1 and (after[[0, 2, 3], 1] > 0.85).all(), after
    ell = np.array([[-1, -1], [1, -1], [1, 1], [3, 1], [3, 3], [-1, 3]], float)
    lines = {"normal": np.array([[0.0, 1.0]]), "k": np.array([1.0]), "floor": np.array([False]),
             "ends": math.atan2(2.0, -1.0) + np.radians([[-10.0, 10.0]])}
    behind = edge_support(ell, lines, 1.0, 1.0)
    assert behind[2, 3] == 0 and behind[2, 1] == 0 and behind[:, 3].sum() > 0
    # the wall x = 3 faces the camera but lies wholly behind x = 1: it has no view (it
    # had 26.6°, and the walls' views summed to 387°)
    assert behind[3, 3] == 0 and np.degrees(behind[:, 3].sum()) == pytest.approx(360, abs=1)


def test_the_layout_and_its_plan_say_which_walls_the_photo_confirms(tmp_path):
    """Each wall of a layout made with the image's edges carries ``photo_edges``, its
    foot's and ceiling edge's shares of its view (edge_support), and the layout their
    view-weighted share; a wall with both under EDGE_SUPPORT_MIN is drawn dashed on the
    plan (SVG and PNG) and the legend says what dashes mean; a malformed entry (a plan of
    a layout from a file) is drawn solid; ``--no-edges`` adds none."""
    from popup_cli.align import align_bundle
    from popup_cli.synth import synth_scene
    b = synth_scene(31, 12, size=(256, 512), rooms="home")
    align_bundle(b)
    b.arrays.pop("planes", None)
    segment_bundle(b)
    fit_bundle(b, rng=0)
    lay = layout_bundle(copy.deepcopy(b), camera_height=b.meta["synth"]["camera_height"])
    shares = [w["photo_edges"] for w in lay["walls"]]
    assert all(0 <= v <= 1 for s in shares for v in (s["floor"], s["ceiling"]))
    assert 0.5 < lay["photo_edges"] <= 1 and max(s["ceiling"] for s in shares) > 0.5
    assert "stroke-dasharray" not in plan_svg(lay) and "dashed" not in plan_svg(lay)
    doubt = copy.deepcopy(lay)
    doubt["walls"][0]["photo_edges"] = {"floor": 0.0, "ceiling": 0.1}
    svg = plan_svg(doubt)
    assert svg.count("stroke-dasharray") == 1 and "dashed: no floor or ceiling edge" in svg
    solid = cv2.imdecode(np.frombuffer(plan_png(lay), np.uint8), cv2.IMREAD_COLOR)
    dashed = cv2.imdecode(np.frombuffer(plan_png(doubt), np.uint8), cv2.IMREAD_COLOR)
    assert (solid != dashed).any(axis=2).sum() > 200
    doubt["walls"][0]["photo_edges"] = {"floor": "none", "ceiling": None}
    assert "stroke-dasharray" not in plan_svg(doubt)
    plain = layout_bundle(copy.deepcopy(b), edges=False)
    assert "photo_edges" not in plain and all("photo_edges" not in w for w in plain["walls"])


def test_image_edges_lie_on_the_rooms_floor_and_ceiling_edges():
    """The line segments' distances from a rendered popup synth room (256×512, flat
    ceiling, exact camera and ceiling heights): each wall's longest ceiling line within
    0.6 % of the wall (measured 0.08-0.47 %; LSD's coordinates shifted by
    align.LSD_OFFSET: without the shift 1.0-1.5 %), and a floor line within 1.5 %
    (the floor also holds a rug's edge and the baseboard's top). The segments of the
    room seen at 1024 columns (``meta["segments"]``, as predict keeps a photo's) put
    every ceiling line nearer: within 0.25 % (0.06-0.23 %)."""
    from popup_cli.align import line_normals
    from popup_cli.layout import image_edges
    from popup_cli.synth import synth_scene
    b = synth_scene(31, 12, size=(256, 512), rooms="home")
    s = b.meta["synth"]
    fy, cy = s["camera_height"], s["ceiling_y"]
    plan = np.array(s["floor_plan"])
    e = image_edges(b["rgb"])
    errors = _ceiling_line_errors(e, plan, cy)
    assert np.abs(errors).max() < 0.006, errors
    photo = synth_scene(31, 12, size=(512, 1024), rooms="home")
    assert photo.meta["synth"]["floor_plan"] == s["floor_plan"]
    finer = _ceiling_line_errors(image_edges(b["rgb"], line_normals(photo["rgb"])[2]), plan, cy)
    assert np.abs(finer).max() < min(0.0025, np.abs(errors).max()), (finer, errors)
    for u, d, lo, view in _wall_frames(plan):
        mine = (e["normal"] @ u > np.cos(np.radians(2))) & \
            ((e["lon"] - lo) % (2 * np.pi) < view)
        floor = np.flatnonzero(mine & e["floor"])
        assert np.abs(e["k"][floor] * fy / d - 1).min() < 0.015, d


def test_plan_labels_stay_clear_of_each_other_and_of_the_walls():
    """A plan with short walls in a row (the hotel room's jogs: 0.44-0.84 camera
    heights beside 5.2): every wall's length label, in both renderers' sizes, lies
    clear of every other label, of every wall line and of the camera's mark, and
    each stays near its own wall."""
    from popup_cli.layout import _plan_geometry, _result, _wall_labels
    poly = np.array([[-1.28, 1.87], [-1.28, 1.02], [-3.83, 1.02], [-3.83, -1.39],
                     [1.4, -1.39], [1.4, 1.9], [0.74, 1.9], [0.74, 2.34], [-0.69, 2.34],
                     [-0.69, 1.87]])
    lay = _result(poly, 1.0, 0.98, 1.0, False, "auto", True, True)
    _, px, _, _ = _plan_geometry(lay)
    corners = np.array([px(p) for p in poly])
    cu, cv = px(np.zeros(2))
    for rotate, size in ((True, lambda s: (0.56 * 18 * len(s), 18.0)),
                         (False, lambda s: (9.0 * len(s), 16.0))):
        got = _wall_labels(lay, "h", px, size, rotate,
                           keep_out=[(cu - 10, cv - 10, cu + 10, cv + 10)])
        boxes = []
        for (u, v, ang, text), wall in zip(got, lay["walls"]):
            w, h = size(text)
            c, s = abs(np.cos(np.radians(ang))), abs(np.sin(np.radians(ang)))
            ex, ey = c * w / 2 + s * h / 2, s * w / 2 + c * h / 2
            boxes.append((u - ex, v - ey, u + ex, v + ey))
            if rotate:  # upright along its wall
                t = np.subtract(wall["to"], wall["from"])
                assert abs(np.sin(np.radians(ang) - np.arctan2(t[1], t[0]))) < 1e-9
                assert -90 <= ang <= 90
            # near its own wall: the box's centre within 2.5 label heights of it
            a, b = np.array(px(wall["from"])), np.array(px(wall["to"]))
            q = np.clip(np.dot([u, v] - a, b - a) / np.dot(b - a, b - a), 0, 1)
            assert np.linalg.norm(a + q * (b - a) - [u, v]) < 2.5 * h + w / 2, text
        for i, p in enumerate(boxes):
            for q in boxes[i + 1:] + [(cu - 7, cv - 7, cu + 7, cv + 7)]:
                assert p[2] <= q[0] or q[2] <= p[0] or p[3] <= q[1] or q[3] <= p[1]
            for a, b in zip(corners, np.roll(corners, -1, 0)):
                pts = a + (b - a) * np.linspace(0, 1, 400)[:, None]
                inside = (pts[:, 0] > p[0]) & (pts[:, 0] < p[2]) & (pts[:, 1] > p[1]) & \
                    (pts[:, 1] < p[3])
                assert not inside.any()


U_ROOM = [[-2.25, -1.53], [2.07, -1.53], [2.07, 1.27], [0.55, 1.27], [0.55, 0.5], [-0.72, 0.5],
          [-0.72, 1.27], [-2.25, 1.27]]


def test_outline_keeps_the_walls_seen_past_a_nearer_corner(monkeypatch):
    """A U-shaped room seen from its base: each arm's far wall shows past the notch's
    corners as a few far points. Those points are seen free space, so the outline
    gives them walls (a second pass that weighs points beyond the first outline more),
    and each hidden wall runs straight back from the corner that hides it (before:
    the arm cut off diagonally and the jogs midway, in front of the seen walls)."""
    import popup_cli.layout as lay
    dist = _column_distances(U_ROOM)
    poly = lay._line_polygon(dist, directions=[0.0, 90.0], free_penalty=5.0)
    assert len(poly) == 8 and polygon_iou(poly, U_ROOM) > 0.96, poly
    # the hidden walls stand at the notch's corners, x = 0.55 and x = −0.72
    xs = sorted({round(float(v), 1) for v in poly[:, 0]})
    assert xs == [-2.2, -0.7, 0.5, 2.1], xs
    monkeypatch.setattr(lay, "FREE_SPACE_WEIGHT", 1.0)
    monkeypatch.setattr(lay, "OCCLUSION_JOG", False)
    old = lay._line_polygon(dist, directions=[0.0, 90.0], free_penalty=5.0)
    assert polygon_iou(old, U_ROOM) < 0.90


def test_a_stepped_ceilings_face_is_not_a_wall():
    """A popup synth L-shaped room whose ceiling steps down 0.28 m above the camera
    at x = 1.86: the step's vertical face meets the upper ceiling as a wall would, but
    it has ceiling below it, so the wall behind (x = 2.59) bounds the room (before:
    the face did, 2D IoU 0.86). At 512x1024 a few pixels of the wall below carry the
    face's label: it is still above the camera as a whole (SOFFIT_LOW_PCT; with its
    lowest pixel, 0, the face bounds the room again)."""
    from popup_cli import layout as L
    from popup_cli.align import align_bundle
    from popup_cli.synth import synth_scene
    for size in ((256, 512), (512, 1024)):
        b = synth_scene(31, 1, size=size, rooms="home")
        s = b.meta["synth"]
        assert s["ceiling"] == "stepped"
        align_bundle(b)
        r = np.asarray(b.meta["align"]["rotation"])
        true = np.array(s["floor_plan"])
        true = (np.c_[true[:, 0], np.zeros(len(true)), true[:, 1]] @ r.T)[:, [0, 2]]
        b.arrays.pop("planes")
        segment_bundle(b)
        fit_bundle(b, rng=0)
        lay = layout_bundle(Bundle(dict(b.arrays), copy.deepcopy(b.meta)),
                            camera_height=s["camera_height"])
        assert polygon_iou(np.array(lay["polygon"]), true) > 0.98, size
        # (the wall is at 2.59, a door frame on it 5 cm nearer: at 256x512 the farther
        # plane, MERGE_FARTHER; at 512x1024 the frame's plane is the wall's run alone)
        assert max(p[0] for p in lay["polygon"]) == pytest.approx(
            true[:, 0].max(), abs=0.02 if size[0] == 256 else 0.06), size
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(L, "SOFFIT_LOW_PCT", 0.0)
        lay = layout_bundle(b, camera_height=s["camera_height"])
        assert polygon_iou(np.array(lay["polygon"]), true) < 0.9


def test_bridge_views_closes_a_blurred_doorway_view_and_keeps_an_arm():
    """A network's blurred view through a doorway comes out stepped or slanted, not as
    a face and two sides; it is bridged all the same when narrow and deep. A wide
    view (a room's other arm) stays."""
    from popup_cli.layout import _bridge_views
    rect = [[-4.3, -3.2], [0.6, -3.2], [0.6, 1.1], [-4.3, 1.1]]
    stepped = np.array([[-4.3, -3.2], [-1.75, -3.2], [-1.75, -4.7], [-0.95, -4.7],
                        [-0.95, -5.6], [-0.4, -5.6], [-0.4, -3.2], [0.6, -3.2], [0.6, 1.1],
                        [-4.3, 1.1]])
    out = _bridge_views(stepped, 1.44)
    assert len(out) == 4 and polygon_iou(out, rect) > 0.99, out
    slanted = np.array([[-4.3, -3.2], [-1.75, -3.2], [-1.75, -5.0], [-1.0, -5.0],
                        [-0.55, -5.6], [-0.55, -3.2], [0.6, -3.2], [0.6, 1.1], [-4.3, 1.1]])
    out = _bridge_views(slanted, 1.44)
    assert polygon_iou(out, rect) > 0.99, out
    arm = np.array([[-4.3, -3.2], [-2.5, -3.2], [-2.5, -5.6], [-0.5, -5.6], [-0.5, -3.2],
                    [0.6, -3.2], [0.6, 1.1], [-4.3, 1.1]])
    assert len(_bridge_views(arm, 1.44)) == 8


def test_column_distance_reaches_where_the_ceiling_meets_a_wall_behind_a_wardrobe(monkeypatch):
    """A wardrobe (1.5 m out, its top 0.5 m above the camera) hides a wall 3 m out
    from the floor up to 0.3 m under the ceiling: the wall's pixels are few, so their
    upper quartile is the wardrobe's; the ceiling's edge meets the wall at 3 m, and the
    column's wall distance is taken no nearer than that."""
    import popup_cli.layout as lay
    from popup_cli.sphere import equirect_lonlat
    h, w = 128, 256
    lon, lat = equirect_lonlat(h, w)
    wall_r, ceil_y, floor_y, ward_r, ward_top = 3.0, 1.2, -1.5, 1.5, 0.5
    r = np.full((h, w), wall_r)  # horizontal distance of the first surface hit
    labels = np.full((h, w), 2, np.int32)  # 1 ceiling, 2 wall, 3 wardrobe, 4 floor
    ward = (np.abs(np.degrees(lon)) < 30) & (ward_r * np.tan(lat) < ward_top)
    r[ward], labels[ward] = ward_r, 3
    up = np.tan(lat) * r > ceil_y
    r[up], labels[up] = ceil_y / np.tan(lat[up]), 1
    down = np.tan(lat) * r < floor_y
    r[down], labels[down] = floor_y / np.tan(lat[down]), 4
    depth = r / np.cos(lat)
    is_c, is_w, is_f = (np.array(v) for v in ([1, 0, 0, 0], [0, 1, 1, 0], [0, 0, 0, 1]))
    is_c, is_w, is_f = is_c.astype(bool), is_w.astype(bool), is_f.astype(bool)
    behind = np.abs(np.degrees(lon[0])) < 20
    reach, _ = lay._ceiling_reach(depth, labels, is_w, lat, is_c, is_f)
    dist = lay._column_wall_distance(depth, labels, is_w, lat, reach)
    assert np.allclose(dist[behind], wall_r, rtol=0.02)
    monkeypatch.setattr(lay, "CEILING_REACH", False)
    dist = lay._column_wall_distance(depth, labels, is_w, lat, reach)
    assert np.all(dist[behind] < 0.6 * wall_r)


def test_a_narrow_view_whose_ceiling_runs_on_is_part_of_the_room():
    """A narrow deep view out of a wall is bridged as a doorway, unless the ceiling,
    seen from above, runs on into it: then it is an alcove or the stem of a T-shaped
    room (a doorway's lintel stops the room's ceiling at the wall)."""
    from popup_cli.layout import _bridge_openings, _bridge_views, _column_lon, _reach
    rect = np.array([[-3.0, -1.0], [3.0, -1.0], [3.0, 1.5], [-3.0, 1.5]])
    stem = np.array([[-3.0, -1.0], [-0.6, -1.0], [-0.6, -4.0], [0.6, -4.0], [0.6, -1.0],
                     [3.0, -1.0], [3.0, 1.5], [-3.0, 1.5]])
    w = 512
    at_wall = _reach(rect, w)  # a lintel: the ceiling stops at the wall line
    runs_on = _reach(stem, w)  # an alcove: the ceiling runs on to its end
    for bridge in (_bridge_openings, _bridge_views):
        assert len(bridge(stem, 1.44)) == 4
        assert len(bridge(stem, 1.44, at_wall)) == 4
        assert len(bridge(stem, 1.44, runs_on)) == 8
        partly = np.where(np.abs(np.degrees(_column_lon(w))) < 4, runs_on, at_wall)
        assert len(bridge(stem, 1.44, partly)) == 4  # a few columns are not enough


def test_a_wide_view_out_is_an_opening_under_a_lintel():
    """A view out wider than the doorway rule's ``max_width`` (a bump 2 m wide and 2 m
    deep out of the rectangle's x = 2.5 wall) is bridged up to ``wide`` only where the
    ceiling is seen meeting a wall at the bridge (``lintel``: a doorway's lintel); not
    where it runs on into the bump (an alcove, an arm) or is not seen. Home room 15
    from network-like maps: its doorway, 1.45 m behind the camera with a room 2.4 m
    deep beyond, comes out as a view 1.6 m wide (the narrow rule's limit there 1.52 m):
    bridged under its lintel, 0.986; with OPENING_WIDE = 0, a bump, 0.77."""
    from popup_cli.layout import _bridge_openings, _bridge_views, _reach
    bump = np.array([[-2, -3], [2.5, -3], [2.5, -1], [4.5, -1], [4.5, 1], [2.5, 1],
                     [2.5, 1.5], [-2, 1.5]], float)
    w = 512
    lintel, runs_on = _reach(np.array(RECT), w), _reach(bump, w)
    for bridge in (_bridge_openings, _bridge_views):
        assert len(bridge(bump, 1.8)) == 8
        assert _corner_error(bridge(bump, 1.8, wide=3.75, lintel=lintel), RECT) < 1e-9
        assert len(bridge(bump, 1.8, wide=3.75, lintel=runs_on)) == 8
        assert len(bridge(bump, 1.8, wide=3.75)) == 8  # no ceiling seen
        assert len(bridge(bump, 1.8, wide=1.9, lintel=lintel)) == 8  # wider than wide
    lay, plan = _aligned_synth_layout(15, "home", network=True)
    assert len(lay["polygon"]) == 4 and polygon_iou(lay["polygon"], plan) > 0.98
    lay, _ = _aligned_synth_layout(15, "home", network=True, OPENING_WIDE=0.0)
    assert len(lay["polygon"]) == 8 and polygon_iou(lay["polygon"], plan) < 0.8


def test_a_jog_the_columns_do_not_jump_at_is_the_depths_slope():
    """A jog seen end-on hides the step behind it: a real one sits at a jump of the
    columns' distances, and where they pass smoothly from one wall's distance to the
    other's it is a slope of the depth's error, and the two walls merge at their
    length-weighted distance. A jog whose face shows (over 3° in view) stays. Large
    room 23 from network-like maps, a 7.5 x 8 m room whose far wall the depth's error
    turns by 22 % over 50°: 0.843 with the step, 0.877 without."""
    from popup_cli.layout import _drop_ramp_jogs, _reach
    w = 512
    jog = np.array([[-3, -2], [3, -2], [3, 4], [-0.3, 4], [-0.3, 4.7], [-3, 4.7]], float)
    slope = np.array([[-3, -2], [3, -2], [3, 4], [-3, 4.7]], float)
    assert len(_drop_ramp_jogs(jog, _reach(jog, w))) == 6  # the step's own jump
    got = _drop_ramp_jogs(jog, _reach(slope, w))
    assert len(got) == 4 and np.allclose(np.sort(np.unique(got[:, 1])), [-2, 4.315])
    side = jog.copy()
    side[3:5, 0] = -2.0  # the face spans 3.5° in view
    assert len(_drop_ramp_jogs(side, _reach(slope, w))) == 6
    lay, plan = _aligned_synth_layout(23, "large", network=True)
    assert len(lay["polygon"]) == 4 and polygon_iou(lay["polygon"], plan) > 0.87
    lay, _ = _aligned_synth_layout(23, "large", network=True, JOG_JUMP_SHARE=0.0)
    assert len(lay["polygon"]) == 6 and polygon_iou(lay["polygon"], plan) < 0.85


def test_plane_directions_are_the_walls_two_perpendicular_directions():
    from popup_cli.layout import _plane_directions
    walls = np.arange(6)
    t = np.radians([20.0, 110.0, 200.0, 290.0, 20.5, 63.0])  # four walls, a chair, a box
    planes = np.c_[np.cos(t), np.zeros(6), np.sin(t), np.ones(6)]
    areas = np.array([3.0, 2.0, 3.0, 2.0, 0.2, 0.3])
    got = _plane_directions(planes, walls, areas)
    # the wall normals at 20° (mod 90°) and the chair at 20.5°, by area
    np.testing.assert_allclose(got, [20.0 + 0.5 * 0.2 / 10.2, 110.0 + 0.5 * 0.2 / 10.2])
    free = np.radians([0.0, 30.0, 60.0, 100.0, 135.0, 170.0])  # a room of free angles
    planes = np.c_[np.cos(free), np.zeros(6), np.sin(free), np.ones(6)]
    assert _plane_directions(planes, walls, np.ones(6)) is None


def test_an_unaligned_room_gets_its_walls_along_its_planes_directions():
    """A rectangular popup synth room turned 22° about the vertical and not aligned
    (as when popup align refuses a dark room), network-like maps: the layout is made in
    the frame of the fitted walls' two directions, as an aligned one, and turned back:
    every wall along them (free without it: 11 corners, walls up to 25° off)."""
    import math

    import popup_cli.layout as L
    from popup_cli.align import rotate_bundle
    from popup_cli.analytic import add_network_errors
    from popup_cli.synth import synth_scene

    yaw = math.radians(22.0)
    rot = np.array([[math.cos(yaw), 0, math.sin(yaw)], [0, 1, 0],
                    [-math.sin(yaw), 0, math.cos(yaw)]])

    def chain():
        b = synth_scene(31, 4, size=(256, 512), rooms="home")
        rotate_bundle(b, rot)
        b = add_network_errors(b, seed=4)
        segment_bundle(b)
        fit_bundle(b, rng=0)
        lay = layout_bundle(b, camera_height=b.meta["synth"]["camera_height"])
        assert lay["rotation"] == np.eye(3).tolist()  # the bundle's own frame
        p = np.asarray(lay["polygon"])
        e = np.roll(p, -1, 0) - p
        ang = np.degrees(np.arctan2(e[:, 1], e[:, 0])) % 90.0
        return np.abs((ang - ang[np.argmax(np.hypot(*e.T))] + 45.0) % 90.0 - 45.0)

    assert chain().max() < 0.01  # every wall along one of the two directions
    saved = L.PLANE_AXES_SHARE
    try:
        L.PLANE_AXES_SHARE = math.inf
        assert chain().max() > 1.0
    finally:
        L.PLANE_AXES_SHARE = saved


def test_no_wall_of_a_few_centimetres_is_left_by_the_moves_onto_the_edges(monkeypatch):
    """The example through the shipped model, its edges found on the bundle's RGB (the
    photo's own segments left out, as for maps brought in without them): they move its
    front wall 0.79 → 0.65 camera heights, which left the chamfer beside it 0.02 long (a
    3 cm wall on the plan); walls under layout.SLIVER between two that meet go, their
    corner instead (EDGE_SLIVERS = False: it stays)."""
    from pathlib import Path

    import popup_cli.layout as L
    from popup_cli.predict import predict_bundle
    b = predict_bundle(Path(__file__).resolve().parents[1] / "examples" / "room.png")
    b.meta.pop("segments")
    segment_bundle(b)
    fit_bundle(b, rng=0)

    def shortest():
        c = Bundle(dict(b.arrays), json.loads(json.dumps(b.meta)))
        return min(w["length"] for w in layout_bundle(c)["walls"])
    assert shortest() >= L.SLIVER
    monkeypatch.setattr(L, "EDGE_SLIVERS", False)
    assert shortest() < 0.05


def test_layout_takes_the_photos_line_segments_turned_with_the_walls_frame(monkeypatch,
                                                                           tmp_path):
    """The image's edges come from ``meta["segments"]`` when the bundle has them
    (predict's, found on the photo at up to 1024 columns) and from LSD on the bundle's
    RGB otherwise; on the copy a layout turns onto an unaligned room's walls they turn
    with it. Malformed ones are one line and exit 2."""
    import math

    import popup_cli.layout as L
    from popup_cli.align import line_normals, rotate_bundle, segments_meta
    from popup_cli.bundle import write_bundle
    from popup_cli.synth import synth_scene

    seen, real = [], L.image_edges

    def spy(rgb, segments=None):
        seen.append(segments)
        return real(rgb, segments)

    monkeypatch.setattr(L, "image_edges", spy)
    yaw = math.radians(22.0)
    rot = np.array([[math.cos(yaw), 0, math.sin(yaw)], [0, 1, 0],
                    [-math.sin(yaw), 0, math.cos(yaw)]])
    b = synth_scene(31, 4, size=(256, 512), rooms="home")
    rotate_bundle(b, rot)
    segment_bundle(b)
    fit_bundle(b, rng=0)
    ends = line_normals(b["rgb"])[2]
    layout_bundle(b)
    assert seen.pop() is None  # no segments stored: LSD on the RGB
    assert b.meta["stages"][-1]["params"]["segments"] is False
    b.meta["segments"] = segments_meta(ends)
    layout_bundle(b)
    assert b.meta["stages"][-1]["params"]["segments"] is True
    theta = math.radians(b.meta["stages"][-1]["params"]["walls_frame_deg"])
    turn = np.array([[math.cos(theta), 0, math.sin(theta)], [0, 1, 0],
                     [-math.sin(theta), 0, math.cos(theta)]])
    np.testing.assert_allclose(seen.pop(), ends @ turn.T, atol=1e-5)
    b.meta["segments"] = {"ends": [[1, 0, 0]]}
    b.meta.pop("layout")
    b.arrays.pop("layout_depth")
    write_bundle(b, tmp_path / "bad.npz")
    proc = run_popup("layout", tmp_path / "bad.npz", "--json", tmp_path / "l.json")
    assert proc.returncode == 2 and not (tmp_path / "l.json").exists()
    assert proc.stderr.strip() == ('popup layout: error: the bundle\'s meta "segments" is not '
                                   '{"ends": [[x0, y0, z0, x1, y1, z1], ...]} with at most '
                                   '50000 rows'), proc.stderr


def test_a_notch_that_holds_the_ceiling_is_not_bridged_as_furniture():
    """A narrow notch in (a wardrobe, a pillar) is bridged: the wall runs on behind
    it. Where the ceiling's reach stops at the notch's face, it holds the ceiling: the
    room's own notch (a U room seen from just in front of it) stays; the ceiling seen
    beyond the face, or not seen at all, bridges it as before."""
    import popup_cli.layout as L
    from popup_cli.layout import _bridge_openings, _reach
    room = np.array([[-2, -1.5], [2, -1.5], [2, 1.5], [-2, 1.5]], float)
    notch = np.array([[-2, -1.5], [2, -1.5], [2, 1.5], [0.4, 1.5], [0.4, 0.8], [-0.4, 0.8],
                      [-0.4, 1.5], [-2, 1.5]], float)
    w = 512
    stops = _reach(notch, w)  # the ceiling ends on the notch's face
    np.testing.assert_array_equal(_bridge_openings(notch, 1.2, stops), notch)
    for reach in (_reach(room, w), np.full(w, np.nan), None):  # on behind it; unseen
        got = _bridge_openings(notch, 1.2, reach)
        assert len(got) == 4 and _corner_error(got, room) < 1e-9
    saved, L.NOTCH_REACH = L.NOTCH_REACH, math.inf  # switched off: bridged whatever
    try:
        assert len(_bridge_openings(notch, 1.2, stops)) == 4
    finally:
        L.NOTCH_REACH = saved
