"""popup eval: metric values against hand computation and independent code,
invariances, and the CLI's errors."""

import itertools
import json
import math

import numpy as np
import pytest

from conftest import run_popup
from popup_cli import metrics as M
from popup_cli.bundle import Bundle, bundle_to_bytes, new_meta
from popup_cli.evaluate import evaluate


def test_depth_metrics_by_hand():
    gt = np.array([[1.0, 2.0, 4.0, 0.0]])
    pred = np.array([[2.0, 2.0, 3.0, 5.0]])
    s = M.finish_depth(M.depth_sums(pred, gt, gt > 0))
    # pixels: (2,1), (2,2), (3,4)
    assert s["n_pixels"] == 3
    assert s["abs_rel"] == pytest.approx((1 / 1 + 0 + 1 / 4) / 3, abs=1e-12)
    assert s["sq_rel"] == pytest.approx((1 / 1 + 0 + 1 / 4) / 3, abs=1e-12)
    assert s["rms_lin"] == pytest.approx(math.sqrt((1 + 0 + 1) / 3), abs=1e-12)
    assert s["rms_log"] == pytest.approx(math.sqrt((math.log(2) ** 2 + math.log(3 / 4) ** 2) / 3),
                                         abs=1e-12)
    # max ratios: 2, 1, 4/3 → δ1 (<1.25): 1/3; δ2 (<1.5625): 2/3; δ3 (<1.953125): 2/3
    assert (s["delta1"], s["delta2"], s["delta3"]) == pytest.approx((1 / 3, 2 / 3, 2 / 3))


def test_normal_metrics_by_hand():
    gt = np.zeros((1, 4, 3))
    gt[..., 2] = 1
    ang = np.radians([0.0, 10.0, 20.0, 50.0])
    pred = np.stack([np.sin(ang), np.zeros(4), np.cos(ang)], -1)[None]
    a = M.normal_angles(pred, gt, np.ones((1, 4), bool))
    np.testing.assert_allclose(a, [0, 10, 20, 50], atol=1e-6)
    f = M.finish_normals(a)
    assert f["mean_deg"] == pytest.approx(20.0, abs=1e-6)
    assert f["median_deg"] == pytest.approx(15.0, abs=1e-6)
    assert (f["within_7_5"], f["within_15"], f["within_30"], f["within_45"]) == (0.25, 0.5, 0.75, 0.75)


def brute_force_segmentation(gt, pred):
    """RI by counting pixel pairs; VOI from conditional entropies; SC by its
    definition — independent of popup's contingency-table code."""
    valid = gt > 0
    g = gt[valid]
    p = np.where(pred[valid] > 0, pred[valid], -1)  # -1: the "rest" segment
    n = len(g)
    agree = sum((g[i] == g[j]) == (p[i] == p[j]) for i, j in itertools.combinations(range(n), 2))
    ri = agree / (n * (n - 1) / 2)

    def entropy_cond(x, y):
        h = 0.0
        for yv in set(y):
            sel = x[y == yv]
            py = len(sel) / n
            for xv in set(sel):
                pxy = np.sum(sel == xv) / n
                h -= pxy * math.log2(pxy / py)
        return h
    voi = entropy_cond(g, p) + entropy_cond(p, g)

    def covering(a, b):
        total = 0.0
        for av in set(a):
            ra = a == av
            total += ra.sum() * max(np.sum(ra & (b == bv)) / np.sum(ra | (b == bv))
                                    for bv in set(b))
        return total / n
    return ri, voi, 0.5 * (covering(g, p) + covering(p, g))


@pytest.mark.parametrize("seed", range(5))
def test_segmentation_metrics_match_brute_force(seed):
    rng = np.random.default_rng(seed)
    gt = rng.integers(0, 4, (5, 10))
    pred = rng.integers(0, 5, (5, 10))
    got = M.segmentation_metrics(gt, pred)
    ri, voi, sc = brute_force_segmentation(gt, pred)
    assert got["ri"] == pytest.approx(ri, abs=1e-9)
    assert got["voi"] == pytest.approx(voi, abs=1e-9)
    assert got["sc"] == pytest.approx(sc, abs=1e-9)


def test_perfect_segmentation():
    lab = np.repeat(np.arange(1, 5), 6).reshape(4, 6)
    m = M.segmentation_metrics(lab, lab)
    assert (m["ri"], m["voi"], m["sc"]) == pytest.approx((1.0, 0.0, 1.0))
    rpix, rpl = M.plane_recall(lab, lab, np.ones((4, 6)), np.ones((4, 6)))
    assert set(rpix.values()) == {1.0} and set(rpl.values()) == {1.0}
    assert list(rpl) == [f"{0.05 * k:.2f}" for k in range(1, 13)]


def test_plane_recall_by_hand():
    gt = np.array([[1, 1, 1, 1, 2, 2, 2, 2]])
    pred = np.array([[1, 1, 1, 0, 3, 3, 3, 3]])  # plane 1: IoU 3/4; plane 2: IoU 1
    gd = np.ones((1, 8))
    pd = np.array([[1.1, 1.1, 1.1, 1.0, 1.3, 1.3, 1.3, 1.3]])  # mean diff 0.1 and 0.3
    rpix, rpl = M.plane_recall(gt, pred, gd, pd)
    assert rpl["0.05"] == 0.0 and rpl["0.15"] == 0.5 and rpl["0.35"] == 1.0
    assert rpix["0.15"] == 0.5 and rpix["0.60"] == 1.0
    assert rpl["0.10"] == 0.0  # mean diff 0.1 is not < 0.1 (floating 0.1000000001)


def scene(depth, normals=None, labels=None):
    arrays = {"depth": np.asarray(depth, np.float32)}
    if normals is not None:
        arrays["normals"] = np.asarray(normals, np.float32)
    if labels is not None:
        arrays["labels"] = np.asarray(labels, np.int32)
    return Bundle(arrays, new_meta("t")).validated()


def test_invariances(room):
    gt = scene(room["depth"], room["normals"], room["labels"])
    perfect = evaluate([("a", gt, gt)])
    assert perfect["depth"]["abs_rel"] == 0 and perfect["depth"]["delta1"] == 1
    assert perfect["normals"]["mean_deg"] == pytest.approx(0, abs=1e-3)
    assert perfect["planes"]["ri"] == 1 and perfect["planes"]["voi"] == pytest.approx(0) \
        and perfect["planes"]["sc"] == 1
    noisy = room["depth"] * (1 + 0.05 * np.random.default_rng(0).standard_normal(
        room["depth"].shape))
    a = evaluate([("a", scene(noisy), gt)])["depth"]
    b = evaluate([("a", scene(3.7 * noisy), gt)])["depth"]
    for k in M.DEPTH_KEYS:
        assert a[k] == pytest.approx(b[k], rel=1e-5)  # median scaling: scale-free
    c = evaluate([("a", scene(3.7 * noisy), gt)], median_scaling=False)["depth"]
    assert c["abs_rel"] > 2


def test_pooling_weights_images_by_pixel_count():
    g1, g2 = scene(np.full((2, 4), 2.0)), scene(np.full((4, 8), 2.0))
    p1, p2 = scene(np.full((2, 4), 3.0)), scene(np.full((4, 8), 2.0))
    r = evaluate([("1", p1, g1), ("2", p2, g2)], median_scaling=False, max_depth=10)
    assert r["depth"]["abs_rel"] == pytest.approx(8 * 0.5 / 40, abs=1e-12)
    assert r["depth"]["n_pixels"] == 40


def test_max_depth_rule():
    d = np.array([[1.0, 2.0, 3.0, 0.0]])
    assert M.max_depth_rule([d]) == pytest.approx(2.0 + 4.375 * np.std([1, 2, 3]))


def test_eval_on_synthetic_scenes_through_the_chain(tmp_path, room):
    gt = tmp_path / "gt"
    gt.mkdir()
    (gt / "room.npz").write_bytes(bundle_to_bytes(room))
    from popup_cli.analytic import add_noise
    noisy = add_noise(room, seed=3)
    noisy.arrays.pop("labels")
    noisy.arrays.pop("planes")
    seg = run_popup("segment", input=bundle_to_bytes(noisy), check=0)
    pred = tmp_path / "pred"
    pred.mkdir()
    run_popup("fit", "-", "-o", pred / "room.npz", input=seg.stdout, check=0)
    out = tmp_path / "scores.json"
    proc = run_popup("eval", pred, "--gt", gt, "--json", out, "--use", "plane_depth",
                     "--csv", tmp_path / "s.csv", check=0)
    res = json.loads(out.read_text())
    assert set(res["depth"]) == set(M.DEPTH_KEYS)
    assert set(res["normals"]) == set(M.NORMAL_KEYS)
    assert set(res["planes"]) == set(M.PLANE_KEYS)
    assert res["depth"]["abs_rel"] < 0.01  # popped-up depth: far below the 2 % noise
    run_popup("eval", pred, "--gt", gt, "--json", tmp_path / "raw.json", check=0)
    assert json.loads((tmp_path / "raw.json").read_text())["depth"]["abs_rel"] > 0.012
    assert "abs_rel" in proc.stderr and (tmp_path / "s.csv").read_text().startswith("name,")


def test_eval_errors(tmp_path, room):
    a, b = tmp_path / "a", tmp_path / "b"
    a.mkdir(), b.mkdir()
    (a / "x.npz").write_bytes(bundle_to_bytes(scene(room["depth"])))
    (b / "y.npz").write_bytes(bundle_to_bytes(scene(room["depth"])))
    proc = run_popup("eval", a, "--gt", b)
    assert proc.returncode == 2 and "no bundle names in common" in proc.stderr
    (b / "x.npz").write_bytes(bundle_to_bytes(scene(room["depth"][:128, :256])))
    proc = run_popup("eval", a, "--gt", b)
    assert proc.returncode == 2 and "unmatched bundles: only in ground truth: y.npz" in proc.stderr
    (b / "y.npz").unlink()
    proc = run_popup("eval", a, "--gt", b)
    assert proc.returncode == 2 and "prediction is 256x512 but ground truth is 128x256" in proc.stderr
    (b / "x.npz").write_bytes(bundle_to_bytes(Bundle({"boundary": room["boundary"]},
                                                     new_meta("t"))))
    proc = run_popup("eval", a, "--gt", b)
    assert proc.returncode == 2 and "the ground truth has no 'depth'" in proc.stderr
    for p in (proc,):
        assert len(p.stderr.strip().splitlines()) == 1
