"""fit --prior (DESIGN.md §7): level floors, vertical walls, shared wall directions."""

from __future__ import annotations

import numpy as np
import pytest

from conftest import run_popup
from popup_cli.analytic import add_network_errors, add_noise, analytic_room
from popup_cli.bundle import bundle_to_bytes, bundle_from_bytes
from popup_cli.errors import InputError
from popup_cli.fit import fit_bundle, snap_planes
from popup_cli.segment import segment_bundle


def _fitted(bundle, prior):
    for key in ("labels", "planes"):
        bundle.arrays.pop(key, None)
    segment_bundle(bundle)
    fit_bundle(bundle, prior=prior, rng=0)
    return bundle


def _errors(truth, fitted, min_share=0.005):
    """(true plane normal, fitted normal, angle °) of every large fitted plane."""
    out = []
    tl, fl = truth["labels"], fitted["labels"]
    for k in range(1, len(fitted["planes"]) + 1):
        m = fl == k
        if m.sum() < min_share * m.size:
            continue
        t = np.bincount(tl[m]).argmax()
        if t == 0:
            continue
        nt, nf = truth["planes"][t - 1, :3], fitted["planes"][k - 1, :3]
        out.append((nt, nf, float(np.degrees(np.arccos(np.clip(nt @ nf, -1, 1))))))
    return out


def _network_like(bundle, seed):
    return add_network_errors(bundle, seed=seed)


@pytest.mark.parametrize("seed", range(3))
def test_network_like_errors_are_smooth_across_the_seam(seed):
    """add_network_errors' smooth depth error wraps at ±180°, as a network's whose
    convolutions wrap: the last column's error runs on into the first's as between any
    two neighbours (until session 16 the field was not periodic, a jump of 6-13 % of
    the depth at the seam that the layout took for a wall's jog)."""
    truth = analytic_room(256, seed=seed, n_walls=4, n_boxes=0)
    ratio = add_network_errors(truth, seed=seed)["depth"] / truth["depth"]
    seam = np.abs(ratio[:, 0] - ratio[:, -1])
    step = np.abs(ratio[:, 1] - ratio[:, 0])
    assert np.median(seam) < 2 * np.median(step) + 1e-3 and seam.max() < 0.01


@pytest.mark.parametrize("seed", range(4))
def test_manhattan_prior_on_noisy_manhattan_rooms(seed):
    truth = analytic_room(256, seed=seed, n_walls=4, n_boxes=0)
    errs = _errors(truth, _fitted(add_noise(truth, seed=seed, gaps=12), "manhattan"))
    assert len(errs) >= 6
    assert max(e for *_, e in errs) <= 0.2


@pytest.mark.parametrize("seed", range(3))
def test_manhattan_prior_on_network_like_maps(seed):
    truth = analytic_room(256, seed=seed, n_walls=4, n_boxes=0)
    fitted = _fitted(_network_like(truth, seed), "manhattan")
    errs = _errors(truth, fitted, min_share=0.02)
    assert len(errs) >= 4
    assert max(e for *_, e in errs) <= 0.5, [round(e, 2) for *_, e in errs]
    free = _errors(truth, _fitted(_network_like(truth, seed), "none"), min_share=0.02)
    assert max(e for *_, e in free) > 1.0  # what the prior fixes


def test_gravity_prior_levels_floors_keeps_sloped_planes():
    # a floor 3° off level and a ceiling sloped 30°: the first snaps, the second stays
    planes = np.array([[np.sin(np.radians(3)), np.cos(np.radians(3)), 0, 1.5],
                       [0, -np.cos(np.radians(30)), np.sin(np.radians(30)), 1.2],
                       [0.999, 0.0436, 0, 2.0]], np.float32)
    planes[:, :3] /= np.linalg.norm(planes[:, :3], axis=1, keepdims=True)
    labels = np.zeros((16, 32), np.int32)
    depth = np.ones((16, 32), np.float32)
    out, n = snap_planes(planes, labels, depth, "gravity")
    assert n == 2
    np.testing.assert_allclose(out[0, :3], [0, 1, 0], atol=1e-7)
    np.testing.assert_allclose(out[1], planes[1])  # far from level and vertical: kept
    assert out[2, 1] == 0 and abs(np.linalg.norm(out[2, :3]) - 1) < 1e-6


def test_atlanta_prior_shares_directions():
    # three walls near 30° and one near 120° (another angle than the axes)
    ang = np.radians([30.0, 31.5, 28.8, 121.0])
    planes = np.c_[np.cos(ang), np.zeros(4), np.sin(ang), np.full(4, 2.0)].astype(np.float32)
    labels = np.zeros((16, 32), np.int32)
    out, _ = snap_planes(planes, labels, np.ones((16, 32), np.float32), "atlanta")
    got = np.degrees(np.arctan2(out[:, 2], out[:, 0]))
    assert np.ptp(got[:3]) < 1e-4 and abs(got[0] - 30.1) < 0.2
    assert abs(got[3] - 121.0) < 1e-4
    man, _ = snap_planes(planes, labels, np.ones((16, 32), np.float32), "manhattan")
    np.testing.assert_allclose(man[:, :3], planes[:, :3], atol=1e-6)  # 30° is far from x/z


def test_bad_prior():
    with pytest.raises(InputError, match="prior must be one of none, gravity, atlanta, "
                                         "manhattan"):
        snap_planes(np.zeros((0, 4)), np.zeros((4, 8), np.int32), np.ones((4, 8)), "cube")


def test_cli_prior_recorded(tmp_path):
    truth = analytic_room(128, seed=2, n_walls=4, n_boxes=0)
    b = add_noise(truth, seed=2)
    seg = run_popup("segment", input=bundle_to_bytes(b), check=0)
    out = run_popup("fit", "--prior", "manhattan", input=seg.stdout, check=0)
    fitted = bundle_from_bytes(out.stdout)
    assert fitted.meta["stages"][-1]["params"]["prior"] == "manhattan"
    n = fitted["planes"][:, :3]
    assert (np.isclose(np.abs(n), 1, atol=1e-6).sum(1) >= 1).mean() > 0.5
