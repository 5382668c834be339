"""popup preview: the contact sheet's layout, panels, renders and CLI."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from popup_cli.analytic import analytic_room
from popup_cli.bundle import Bundle, bundle_to_bytes, new_meta
from popup_cli.fit import fit_bundle
from popup_cli.preview import BG, TITLE_H, _colorize, _nice_max, preview_sheet

from conftest import run_popup


@pytest.fixture(scope="module")
def fitted():
    room = analytic_room(128, seed=5)
    b = Bundle({k: room[k] for k in ("rgb", "depth", "normals", "boundary", "labels")},
               new_meta("analytic"))
    fit_bundle(b, camera_height=1.5)
    return b


def panel(sheet, row, col, w=512):
    h = w // 2
    return sheet[TITLE_H + row * h:TITLE_H + (row + 1) * h, col * w:(col + 1) * w]


def test_layout_and_map_panels(fitted):
    sheet = preview_sheet(fitted)
    assert sheet.shape == (TITLE_H + 3 * 256, 3 * 512, 3) and sheet.dtype == np.uint8
    rgb = cv2.resize(fitted["rgb"], (512, 256), interpolation=cv2.INTER_LINEAR)
    got = panel(sheet, 0, 0)
    assert np.abs(got[40:].astype(int) - rgb[40:]).max() <= 1  # below the caption
    # the depth panel carries a colour bar from 0 to a round number of metres
    hi = _nice_max(float(np.percentile(fitted["plane_depth"], 99)))
    bar = panel(sheet, 0, 1)[256 - 34:256 - 24, 40:512 - 40]
    ramp = _colorize(np.linspace(0, hi, 432)[None].repeat(10, 0), 0, hi)
    assert np.abs(bar.astype(int) - ramp).max() <= 1
    n = fitted["normals"]
    want = cv2.resize(((n * 0.5 + 0.5) * 255).clip(0, 255).astype(np.uint8), (512, 256))
    assert np.median(np.abs(panel(sheet, 0, 2)[40:].astype(int) - want[40:])) <= 1
    # segments: one colour per plane, edges drawn in black
    seg = panel(sheet, 1, 1)
    assert (seg == 0).all(axis=2).mean() > 0.005


def test_renders_see_the_room(fitted):
    sheet = preview_sheet(fitted)
    inside, top, doll = (panel(sheet, 2, c) for c in range(3))
    for img in (inside, top, doll):
        assert (img != BG).any(axis=2).mean() > 0.2
    assert (inside[40:] != BG).any(axis=2).mean() > 0.95  # inside a closed room
    assert (top[128] != BG).any()  # the floor under the camera, seen from above
    h, w = top.shape[:2]
    assert (top[h // 2 - 3:h // 2 + 3, w // 2 - 3:w // 2 + 3] != BG).any(axis=2).all()


def test_no_photo_leaves_the_picture_out(fitted):
    sheet = preview_sheet(fitted, photo=False, width=256)
    assert sheet.shape == (TITLE_H + 3 * 128, 3 * 256, 3)
    rgb_panel = panel(sheet, 0, 0, 256)
    assert (rgb_panel[30:] == 96).all()
    colours = {tuple(c) for c in fitted["rgb"].reshape(-1, 3)[::97]}
    inside = panel(sheet, 2, 0, 256)
    hit = inside[(inside != BG).any(axis=2)]
    assert (np.ptp(hit.astype(int), axis=1) == 0).all()  # grey shading only
    assert not colours & {tuple(c) for c in hit[::13]} - {tuple([v] * 3) for v in range(256)}


def test_partial_bundles_say_what_is_missing():
    room = analytic_room(64, seed=2)
    only_depth = Bundle({"depth": room["depth"]}, new_meta("depth only"))
    sheet = preview_sheet(only_depth, width=128)
    assert sheet.shape == (TITLE_H + 3 * 64, 3 * 128, 3)
    assert (panel(sheet, 0, 2, 128) == BG).mean() > 0.75  # "no normals"
    assert (panel(sheet, 2, 0, 128) != BG).any(axis=2).mean() > 0.5  # meshed from depth


def test_the_narrowest_width_has_no_scale_bar(fitted):
    """--width 64, the option's least: panels too small for the depth's scale bar leave
    it out (its ramp had a negative length: an internal error for every bundle)."""
    sheet = preview_sheet(fitted, width=64)
    assert sheet.shape[1] == 3 * 64 and sheet.shape[0] > TITLE_H


@pytest.mark.parametrize("v, want", [(4.3, 5), (0.7, 1), (12, 20), (2.1, 2.5), (5, 5),
                                     (0, 1)])
def test_scale_bar_ends_on_a_round_number(v, want):
    assert _nice_max(v) == pytest.approx(want)


def test_cli_writes_png(fitted, tmp_path):
    src = tmp_path / "fitted.npz"
    src.write_bytes(bundle_to_bytes(fitted))
    out = tmp_path / "p.png"
    proc = run_popup("preview", src, "-o", out, "--width", "256", check=0)
    img = cv2.imread(str(out))
    assert img.shape == (TITLE_H + 3 * 128, 768, 3)
    assert "popup preview: analytic → " in proc.stderr
    piped = run_popup("preview", "--width", "256", input=src.read_bytes(), check=0)
    assert piped.stdout == out.read_bytes()


def test_cli_bad_input(tmp_path):
    proc = run_popup("preview", tmp_path / "missing.npz", "-o", tmp_path / "p.png")
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"popup preview: error: no such file: {tmp_path / 'missing.npz'}"
    assert not (tmp_path / "p.png").exists()


def test_the_networks_room_boundary_is_drawn_on_the_photo(fitted):
    b = Bundle(dict(fitted.arrays), {**fitted.meta})
    w = 512
    floor, ceiling = np.full(w, -np.radians(30.0)), np.full(w, np.radians(45.0))
    b.meta["layout_boundary"] = {"floor_lat": floor.tolist(), "ceiling_lat": ceiling.tolist()}
    got = panel(preview_sheet(b), 0, 0).astype(int)
    plain = panel(preview_sheet(fitted), 0, 0).astype(int)
    row_f, row_c = round((0.5 + 30 / 180) * 256 - 0.5), round((0.5 - 45 / 180) * 256 - 0.5)
    red = (got[..., 0] > 200) & (got[..., 1] < 80)
    green = (got[..., 1] > 200) & (got[..., 0] < 80)
    assert red[row_f, 20:490].mean() > 0.95 and green[row_c, 20:490].mean() > 0.95
    changed = np.abs(got - plain).sum(-1) > 0
    assert changed[40:].sum() < 3 * w  # the two lines and nothing else


def test_project_points_inverts_look_at_rays():
    from popup_cli.render import look_at_rays, project_points
    for eye, target in (((0, 5.0, 1e-3), (0, -1.5, 0)), ((0.3, 0.2, -0.1), (2.0, -0.5, -3.0))):
        rays = look_at_rays(eye, target, width=64, height=48, fov_deg=90)
        rows, cols = np.array([0, 7, 23, 47]), np.array([0, 31, 40, 63])
        r = rays[rows, cols].astype(np.float64)
        pts = r[:, :3] + np.array([0.5, 1.0, 2.0, 7.0])[:, None] * r[:, 3:]
        got = project_points(pts, eye, target, width=64, height=48, fov_deg=90)
        np.testing.assert_allclose(got, np.c_[cols + 0.5, rows + 0.5], atol=1e-4)
    behind = project_points([[0, 9.0, 0]], (0, 5.0, 1e-3), (0, -1.5, 0))
    assert np.isnan(behind).all()


def test_the_room_layout_is_drawn_over_the_view_from_above(fitted):
    from popup_cli.layout import layout_bundle
    from popup_cli.preview import LAYOUT_COLOUR
    b = Bundle(dict(fitted.arrays), dict(fitted.meta))
    plain = panel(preview_sheet(b, photo=False), 2, 1).astype(int)
    layout_bundle(b)
    top = panel(preview_sheet(b, photo=False), 2, 1).astype(int)
    near = np.abs(top - LAYOUT_COLOUR).sum(axis=2) < 60  # the mesh is grey: only the walls
    assert not (np.abs(plain - LAYOUT_COLOUR).sum(axis=2) < 60)[40:].any()
    assert near[40:].sum() > 300
    # drawn along the mesh's walls cut at eye level: most of the line lies on or next
    # to the room's cut edge (rendered pixels beside the background)
    rendered = (plain != BG).any(axis=2)
    edge = rendered & ~cv2.erode(rendered.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    close = cv2.dilate(edge.astype(np.uint8), np.ones((7, 7), np.uint8)).astype(bool)
    assert close[near].mean() > 0.8


def _hand_layout(poly, floor_y, ceiling_y):
    """A layout dict (DESIGN.md §8) for a polygon around the camera, by hand."""
    poly = np.asarray(poly, float)
    walls = []
    for a, b in zip(poly, np.roll(poly, -1, axis=0)):
        m = np.array([b[1] - a[1], a[0] - b[0]]) / np.hypot(*(b - a))
        c = float(m @ a)
        m, c = (m, c) if c > 0 else (-m, -c)  # m away from the camera, c its distance
        walls.append({"normal": [-m[0], 0.0, -m[1]], "d": c, "from": a.tolist(),
                      "to": b.tolist(), "length": float(np.hypot(*(b - a)))})
    return {"frame": "equirect-yup-v1", "metric": False, "camera_height": -floor_y,
            "floor_y": floor_y, "ceiling_y": ceiling_y, "polygon": poly.tolist(),
            "walls": walls}


def test_the_room_layout_is_drawn_on_the_photo(fitted):
    from popup_cli.preview import LAYOUT_COLOUR
    from popup_cli.sphere import lonlat2pixel
    # an L around the camera: the corner (-1, 3) lies behind the wall x = -1
    poly = [(-3, -1), (1, -1), (1, 1), (-1, 1), (-1, 3), (-3, 3)]
    b = Bundle(dict(fitted.arrays), {**fitted.meta, "layout": _hand_layout(poly, -1.0, 1.5)})
    got = panel(preview_sheet(b, photo=False), 0, 0).astype(int)
    plain = panel(preview_sheet(fitted, photo=False), 0, 0).astype(int)
    drawn = np.abs(got - LAYOUT_COLOUR).sum(-1) < 30
    assert not (np.abs(plain - LAYOUT_COLOUR).sum(-1) < 30).any()

    def pixel(lon, lat):
        i, j = lonlat2pixel(lon, lat, 256, 512)
        return int(round(float(i))), int(round(float(j)))

    # along +x (lon 90°) the wall x = 1 is 1 away: floor edge 45° down, ceiling 56.3° up
    for lat in (-45.0, np.degrees(np.arctan(1.5))):
        i, j = pixel(np.pi / 2, np.radians(lat))
        assert drawn[i - 1:i + 2, j].any()
    # a seen corner's vertical edge runs from the ceiling to the floor: (1, -1) at 135°
    i_top, j = pixel(np.radians(135), np.arctan2(1.5, np.sqrt(2)))
    i_bottom, _ = pixel(np.radians(135), np.arctan2(-1.0, np.sqrt(2)))
    assert drawn[i_top + 3:i_bottom - 3, j - 1:j + 2].any(axis=1).all()
    # the hidden corner's is not: at (-1, 3)'s longitude only the two edges cross
    _, j = pixel(np.arctan2(-1, -3), 0.0)
    assert drawn[40:, j].sum() <= 4
    assert drawn[40:].sum() < 6 * 512  # the floor and ceiling lines, the corners: no more


def test_a_wall_the_photo_does_not_confirm_is_drawn_dashed_on_the_photo(fitted):
    """The L of the test above with ``photo_edges`` on every wall: all drawn solid; with
    the wall x = 1 (seen from 45° to 135°) unconfirmed (both shares under
    EDGE_SUPPORT_MIN) its floor and ceiling edges are drawn in dashes of LAYOUT_DASH
    columns, the other walls as before."""
    import copy

    from popup_cli.preview import LAYOUT_COLOUR, LAYOUT_DASH
    poly = [(-3, -1), (1, -1), (1, 1), (-1, 1), (-1, 3), (-3, 3)]
    lay = _hand_layout(poly, -1.0, 1.5)
    for wall in lay["walls"]:
        wall["photo_edges"] = {"floor": 0.5, "ceiling": 0.0}

    def drawn(layout):
        b = Bundle(dict(fitted.arrays), {**fitted.meta, "layout": copy.deepcopy(layout)})
        img = panel(preview_sheet(b, photo=False), 0, 0).astype(int)
        return np.abs(img - LAYOUT_COLOUR).sum(-1) < 30

    solid = drawn(lay)
    lay["walls"][1]["photo_edges"] = {"floor": 0.0, "ceiling": 0.1}
    dashed = drawn(lay)
    cols = np.arange(330, 440)  # inside the wall's view, away from its corners
    below = slice(140, 256)  # its floor edge: 45° down at 90°, under the horizon
    share_solid = solid[below, cols].any(0).mean()
    share_dashed = dashed[below, cols].any(0).mean()
    assert share_solid > 0.95 and 0.35 < share_dashed < 0.65, (share_solid, share_dashed)
    gaps = ~dashed[below, cols].any(0)
    assert np.diff(np.flatnonzero(np.diff(gaps.astype(int)))).min() >= LAYOUT_DASH - 1
    assert (solid[:, :300] == dashed[:, :300]).all()  # the other walls as they were
