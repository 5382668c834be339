"""fit on analytic rooms: the issue's acceptance figures, measured per seed."""

import numpy as np
import pytest
from scipy import ndimage

from popup_cli.analytic import add_noise, analytic_room
from popup_cli.errors import InputError, ProcessingError
from popup_cli.fit import camera_height_scale, fit_planes, project_to_planes
from popup_cli.segment import segment_planes
from popup_cli.sphere import equirect_rays, solid_angle, wrap_neighbours_differ

SEEDS = [0, 1, 2, 3, 4, 5]


def run_chain(scene, **kw):
    labels, _ = segment_planes(scene["boundary"], valid=scene["depth"] > 0)
    return fit_planes(scene["depth"], scene["normals"], labels, **kw)


def plane_errors(gt, res, min_area=0.005):
    """Worst normal angle (deg) and |Δd| (m) over GT planes covering ≥ min_area."""
    sa = solid_angle(*gt["labels"].shape) / (4 * np.pi)
    worst_deg, worst_d = 0.0, 0.0
    for k in range(1, len(gt["planes"]) + 1):
        m = gt["labels"] == k
        if sa[m].sum() < min_area:
            continue
        got = res.labels[m]
        assert (got > 0).mean() > 0.5, f"plane {k} not recovered"
        p = res.planes[np.bincount(got[got > 0]).argmax() - 1]
        t = gt["planes"][k - 1]
        worst_deg = max(worst_deg, np.degrees(np.arccos(np.clip(p[:3] @ t[:3], -1, 1))))
        worst_d = max(worst_d, abs(p[3] - t[3]))
    return worst_deg, worst_d


def interior(gt, px=3):
    return ~ndimage.binary_dilation(wrap_neighbours_differ(gt["labels"]), iterations=px)


def rms(a):
    return float(np.sqrt(np.mean(a ** 2)))


@pytest.fixture(scope="module", params=SEEDS)
def gt(request):
    return analytic_room(256, seed=request.param)


def test_noise_free_rooms_are_recovered_exactly(gt):
    res = run_chain(gt)
    deg, dd = plane_errors(gt, res)
    assert deg < 1.0 and dd < 0.01
    far = interior(gt)
    assert rms((res.plane_depth - gt["depth"])[far]) < 0.01


def test_noisy_rooms_within_3_degrees_and_3_cm(gt):
    noisy = add_noise(gt, seed=100)  # 2 % depth, 5° normals, noisy boundary map
    res = run_chain(noisy)
    deg, dd = plane_errors(gt, res)
    assert deg < 3.0 and dd < 0.03
    far = interior(gt)
    err_popped = rms((res.plane_depth - gt["depth"])[far])
    err_input = rms((noisy["depth"] - gt["depth"])[far])
    assert err_popped < 0.5 * err_input


def test_gaps_in_the_boundary_map_do_not_tilt_planes(gt):
    leaky = add_noise(gt, seed=200, gaps=12)
    segs, _ = segment_planes(leaky["boundary"], valid=leaky["depth"] > 0)
    assert segs.max() < len(gt["planes"])  # the gaps really merged segments
    res = fit_planes(leaky["depth"], leaky["normals"], segs)
    assert res.info["n_split"] > 0
    deg, _ = plane_errors(gt, res)
    assert deg < 3.0


def test_paper_mode_without_split_fits_a_wrong_plane_to_a_leak():
    gt = analytic_room(256, seed=0)
    leaky = add_noise(gt, seed=200, gaps=12)
    segs, _ = segment_planes(leaky["boundary"], valid=leaky["depth"] > 0)
    res = fit_planes(leaky["depth"], leaky["normals"], segs, split=False)
    assert res.info["n_split"] == 0 and len(res.planes) == segs.max()
    # with one plane per leaked segment some big plane comes out badly off
    sa = solid_angle(256, 512) / (4 * np.pi)
    offs = []
    for k in range(1, len(gt["planes"]) + 1):
        m = gt["labels"] == k
        if sa[m].sum() >= 0.005:
            got = res.labels[m]
            p = res.planes[np.bincount(got[got > 0]).argmax() - 1]
            offs.append(np.degrees(np.arccos(np.clip(p[:3] @ gt["planes"][k - 1, :3], -1, 1))))
    assert max(offs) > 10


def test_seeded_and_reproducible(noisy_room):
    a = run_chain(noisy_room, rng=5)
    b = run_chain(noisy_room, rng=5)
    g = run_chain(noisy_room, rng=np.random.default_rng(5))  # a Generator works too
    assert len(g.planes) > 0
    np.testing.assert_array_equal(a.planes, b.planes)
    np.testing.assert_array_equal(a.plane_depth, b.plane_depth)


def test_open3d_method_recovers_planes_too(room):
    res = run_chain(room, method="open3d")
    deg, dd = plane_errors(room, res)
    assert res.info["method"] == "open3d"
    assert deg < 1.0 and dd < 0.01


def test_stats_per_plane(room):
    res = run_chain(room)
    assert len(res.stats) == len(res.planes)
    for k, st in enumerate(res.stats, 1):
        assert st["label"] == k and st["n_inliers"] <= st["n_pixels"] == (res.labels == k).sum()
        assert st["rms_m"] < 1e-3 and 0 < st["area"] < 1
    np.testing.assert_allclose(np.linalg.norm(res.planes[:, :3], axis=1), 1, atol=1e-5)
    assert (res.planes[:, 3] > 0).all()


def test_projection_guards_grazing_rays_and_jumps():
    h, w = 32, 64
    rays = equirect_rays(h, w)
    depth = np.full((h, w), 2.0, np.float32)
    labels = np.ones((h, w), np.int32)
    planes = np.array([[0, 0, 1, 2.0]], np.float32)  # the wall z = -2 in front
    pd, counts = project_to_planes(depth, labels, planes)
    popped = 2 / np.maximum(-rays[..., 2], 1e-9)
    ok = (rays[..., 2] < -0.087) & (popped <= 3.0)  # facing, within 1.5× the measured
    np.testing.assert_allclose(pd[ok], popped[ok], rtol=1e-5)
    front = rays[..., 2] < -0.087
    assert counts["n_grazing"] == int((rays[..., 2] > -0.087).sum())  # behind and edge-on
    jump = front & (popped > 3.0)  # popped-up depth over 1.5× the measured
    assert jump.any() and (pd[jump] == 2.0).all() and counts["n_jump"] == jump.sum()
    assert counts["n_projected"] + counts["n_grazing"] + counts["n_jump"] == h * w


def test_camera_height_rescales_to_metres(room):
    res = run_chain(room)
    scale, floor = camera_height_scale(res.planes, res.stats, 1.0)
    true_floor = [p for p in room["planes"] if p[1] > 0.99]
    assert np.isclose(res.planes[floor - 1, 3] * scale, 1.0)
    assert scale == pytest.approx(1.0 / max(true_floor, key=lambda p: p[3])[3], rel=1e-3)


def test_no_floor_is_a_processing_error():
    planes = np.array([[0, -1, 0, 1.0]], np.float32)
    with pytest.raises(ProcessingError, match="no floor plane found"):
        camera_height_scale(planes, [{"area": 0.3}], 1.5)


def test_all_depth_unknown():
    z = np.zeros((16, 32), np.float32)
    with pytest.raises(InputError, match="all depth is unknown"):
        fit_planes(z, np.zeros((16, 32, 3), np.float32), np.ones((16, 32), np.int32))


def test_one_set_of_defaults_for_python_cli_and_bundle():
    import inspect

    from popup_cli.commands.fit import DEFAULTS, fit as fit_command
    from popup_cli.fit import FIT_DEFAULTS
    assert DEFAULTS == FIT_DEFAULTS
    sig = inspect.signature(fit_planes).parameters
    assert {k: sig[k].default for k in FIT_DEFAULTS} == FIT_DEFAULTS
    cli = inspect.signature(fit_command).parameters
    assert cli["method"].default == FIT_DEFAULTS["method"]
    assert cli["no_split"].default is (not FIT_DEFAULTS["split"])


def test_a_new_fit_method_plugs_in(room, monkeypatch):
    """A fit method is one small class in FIT_METHODS; fit_planes does the rest."""
    from popup_cli import fit as fitmod

    calls = []

    class MedianPlanes:
        name, all_points, uses_normals = "median", True, True

        def estimate(self, pts, nrm, weights, *, attempt, **kw):
            calls.append(len(pts))
            n = np.median(nrm, axis=0)
            n /= np.linalg.norm(n)
            return fitmod.PlaneEstimate(n, float(np.median(-(pts @ n))), None)

    monkeypatch.setitem(fitmod.FIT_METHODS, "median", MedianPlanes())
    labels, _ = segment_planes(room["boundary"], valid=room["depth"] > 0)
    res = fit_planes(room["depth"], room["normals"], labels, method="median", split=False)
    ref = fit_planes(room["depth"], room["normals"], labels, split=False)
    assert len(calls) == len(res.planes) == len(ref.planes) == labels.max()
    np.testing.assert_allclose(res.planes, ref.planes, atol=2e-3)  # median vs RANSAC d
    with pytest.raises(InputError, match="method must be one of ransac, open3d, median"):
        fit_planes(room["depth"], room["normals"], labels, method="nope")


@pytest.mark.parametrize("n_labels", [0, 1, 5, 40])
def test_pixels_grouped_by_label_the_same_either_way(n_labels, monkeypatch):
    # _pixels_by_label takes one pass per label for a few labels and a stable sort
    # for many: both must give every label's pixels in pixel order
    import popup_cli.fit as fit

    flat = np.random.default_rng(n_labels).integers(0, n_labels + 1, 5000).astype(np.int32)
    got = [fit._pixels_by_label(flat, 3)]
    monkeypatch.setattr(fit, "FEW_LABELS", -1)
    got.append(fit._pixels_by_label(flat, 3))
    for order, bounds, counts in got:
        assert len(counts) >= 4 and counts.sum() == len(flat)
        for k in range(1, n_labels + 1):
            np.testing.assert_array_equal(order[bounds[k - 1]:bounds[k]], np.flatnonzero(flat == k))
    np.testing.assert_array_equal(got[0][0], got[1][0])
    np.testing.assert_array_equal(got[0][1], got[1][1])
