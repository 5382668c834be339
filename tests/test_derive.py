"""derive on analytic scenes: normals, curvature and the boundary map."""

import numpy as np
import pytest
from scipy import ndimage

from conftest import run_popup
from popup_cli.analytic import analytic_room
from popup_cli.bundle import bundle_from_bytes, bundle_to_bytes, Bundle, new_meta
from popup_cli.derive import derive, estimate_noise, normals_from_depth
from popup_cli.errors import InputError
from popup_cli.sphere import equirect_lonlat, wrap_neighbours_differ


def roc_auc(pos, neg):
    """Mann-Whitney AUC, written out independently of any library."""
    from scipy.stats import rankdata
    r = rankdata(np.concatenate([pos, neg]))
    return (r[:len(pos)].sum() - len(pos) * (len(pos) + 1) / 2) / (len(pos) * len(neg))


def angles(a, b):
    return np.degrees(np.arccos(np.clip((a * b).sum(-1), -1, 1)))


@pytest.fixture(scope="module")
def scene():
    gt = analytic_room(256, seed=5)
    edges = wrap_neighbours_differ(gt["labels"])
    far = ~ndimage.binary_dilation(edges, iterations=3)
    return gt, edges, far


@pytest.mark.parametrize("method", ["image", "mesh"])
def test_normals_within_one_degree_away_from_edges(scene, method):
    gt, _, far = scene
    n = normals_from_depth(gt["depth"], method=method)
    err = angles(n, gt["normals"])[far]
    assert err.max() < 1.0, err.max()
    np.testing.assert_allclose(np.linalg.norm(n[far], axis=-1), 1, atol=1e-5)


@pytest.mark.parametrize("noise, min_auc", [(0.0, 0.95), (0.01, 0.9)])
def test_boundary_separates_plane_edges_from_interiors(scene, noise, min_auc):
    gt, edges, far = scene
    depth = gt["depth"] * (1 + noise * np.random.default_rng(1).standard_normal(
        gt["depth"].shape))
    res = derive(depth.astype(np.float32))
    assert roc_auc(res.boundary[edges], res.boundary[far]) >= min_auc
    if noise == 0:
        assert np.median(res.boundary[far]) < 1e-3  # ~0 on planes
        assert res.params["smooth"] == 1
    else:
        assert res.params["smooth"] > 1  # the noise was noticed


def test_noise_estimate():
    gt = analytic_room(128, seed=2)
    for sigma in (0.0, 0.005, 0.02):
        d = gt["depth"] * (1 + sigma * np.random.default_rng(0).standard_normal(
            gt["depth"].shape))
        est = estimate_noise(d, d > 0)
        assert abs(est - sigma) < 0.1 * sigma + 5e-4


@pytest.mark.parametrize("shape", ["sphere", "cylinder"])
@pytest.mark.parametrize("method", ["image", "mesh"])
def test_curvature_of_a_sphere_and_a_cylinder(shape, method):
    h, radius = 128, 2.0
    _, lat = equirect_lonlat(h, 2 * h)
    depth = np.full((h, 2 * h), radius) if shape == "sphere" else radius / np.cos(lat)
    res = derive(depth.astype(np.float32), normals=method)
    band = np.abs(lat) < np.radians(50)
    k1, k2 = np.median(np.abs(res.k1[band])), np.median(np.abs(res.k2[band]))
    assert k1 == pytest.approx(1 / radius, rel=0.05)
    if shape == "sphere":
        assert k2 == pytest.approx(1 / radius, rel=0.05)
    else:
        assert k2 < 0.05 / radius


def test_derive_wraps_across_the_seam(scene):
    gt, _, _ = scene
    shifted = np.roll(gt["depth"], 100, axis=1)
    a = derive(gt["depth"]).boundary
    b = derive(shifted).boundary
    np.testing.assert_allclose(np.roll(a, 100, axis=1), b, rtol=1e-2, atol=1e-3)


def test_unknown_depth_is_skipped():
    gt = analytic_room(64, seed=1)
    d = gt["depth"].copy()
    d[20:30, 40:60] = 0
    res = derive(d)
    assert (res.normals[20:30, 40:60] == 0).all() and np.isfinite(res.boundary).all()


@pytest.mark.parametrize("depth, message", [
    (np.zeros((16, 32), np.float32), "all depth is unknown"),
    (np.full((16, 32), np.nan, np.float32), "all depth is unknown"),
    (np.ones((16, 20), np.float32), r"W = 2H, got 16x20"),
])
def test_bad_depth(depth, message):
    with pytest.raises(InputError, match=message):
        derive(depth)


def test_cli_derive_and_errors(tmp_path):
    gt = analytic_room(64, seed=1)
    data = bundle_to_bytes(Bundle({"depth": gt["depth"]}, new_meta("t")))
    proc = run_popup("derive", input=data, check=0)
    out = bundle_from_bytes(proc.stdout)
    assert {"normals", "boundary", "depth"} <= set(out.arrays)
    assert out.meta["stages"][-1]["name"] == "derive"
    from conftest import meta_array, npz_bytes
    cases = [(np.zeros((8, 16), np.float32), "all depth is unknown"),
             (np.full((8, 16), np.nan, np.float32), "all depth is unknown"),
             (np.ones((8, 12), np.float32), "must be equirectangular with W = 2H, got 8x12")]
    for depth, msg in cases:
        bad = npz_bytes(meta=meta_array(), depth=depth)
        proc = run_popup("derive", "-", "-o", tmp_path / "x.npz", input=bad)
        assert proc.returncode == 2 and "popup derive: error: " in proc.stderr
        assert msg in proc.stderr and len(proc.stderr.strip().splitlines()) == 1
        assert not (tmp_path / "x.npz").exists()
