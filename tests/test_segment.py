import numpy as np
import pytest

from popup_cli.errors import InputError
from popup_cli.segment import SegmentWarning, label_wrapped, segment_planes
from popup_cli.sphere import solid_angle


def overlap_table(gt, pred):
    """For each GT label, the predicted label covering most of it, and the share."""
    out = {}
    for k in np.unique(gt[gt > 0]):
        p = pred[gt == k]
        best = np.bincount(p[p > 0]).argmax() if (p > 0).any() else 0
        out[int(k)] = (int(best), float((p == best).mean()))
    return out


def test_analytic_room_segments_match_true_planes(room):
    labels, info = segment_planes(room["boundary"], valid=room["depth"] > 0)
    sa = solid_angle(*labels.shape) / (4 * np.pi)
    table = overlap_table(room["labels"], labels)
    big = [k for k in table if sa[room["labels"] == k].sum() >= 0.005]
    assert big
    for k in big:
        assert table[k][1] > 0.97, (k, table[k])
    assert len({table[k][0] for k in big}) == len(big)  # no two planes share a segment
    assert (labels > 0).all()  # filled: no fat edges
    assert info["n_segments"] == labels.max()


def test_no_fill_keeps_fat_edges(room):
    filled, _ = segment_planes(room["boundary"])
    fat, info = segment_planes(room["boundary"], fill=False)
    edge = fat == 0
    assert 0.01 < edge.mean() < 0.3
    assert (room["boundary"][edge] > info["threshold"]).mean() > 0.5
    assert (filled[~edge] == fat[~edge]).all()


def test_segments_merge_across_the_seam():
    b = np.ones((32, 64), np.float32)
    b[10:20, :3] = 0  # one band split by the ±180° seam
    b[10:20, -3:] = 0
    b[25:30, 20:40] = 0
    lab, n = label_wrapped(b == 0)
    assert n == 2
    assert lab[15, 0] == lab[15, -1] != 0


@pytest.mark.parametrize("shape", [(1, 2), (7, 14), (64, 128), (512, 1024)])
def test_labels_are_numbered_like_ndimage_label(shape):
    # label_wrapped uses OpenCV's labelling; its numbering (raster order of each
    # component's first pixel, 4-connected) must be scipy's, seam merges aside
    from scipy import ndimage

    rng = np.random.default_rng(shape[0])
    for density in (0.2, 0.5, 0.8):
        mask = rng.random(shape) < density
        mask[:, 0] = mask[:, -1] = False  # no seam merges: the numbering alone
        lab, n = label_wrapped(mask)
        ref, m = ndimage.label(mask)
        assert n == m and lab.dtype == np.int32
        np.testing.assert_array_equal(lab, ref)


def test_min_area_is_a_solid_angle_not_a_pixel_count():
    h, w = 64, 128
    b = np.ones((h, w), np.float32)
    b[0:4, 10:20] = 0  # 40 pixels at the pole: tiny solid angle
    b[30:34, 60:70] = 0  # 40 pixels at the equator
    sa = solid_angle(h, w) / (4 * np.pi)
    polar, equator = sa[0:4, 10:20].sum(), sa[30:34, 60:70].sum()
    labels, info = segment_planes(b, min_area=(polar + equator) / 2, fill=False, threshold=0.5)
    assert labels[32, 65] > 0 and labels[2, 15] == 0
    assert info["n_dropped"] == 1


def test_unknown_depth_gets_label_zero(room):
    valid = np.ones(room["depth"].shape, bool)
    valid[:, 100:140] = False
    labels, _ = segment_planes(room["boundary"], valid=valid)
    assert (labels[~valid] == 0).all() and (labels[valid] > 0).all()


def test_constant_boundary_warns_and_gives_one_segment():
    with pytest.warns(SegmentWarning, match="Otsu's threshold is undefined"):
        labels, info = segment_planes(np.zeros((16, 32), np.float32))
    assert info["threshold"] is None and (labels == 1).all()


def test_bad_min_area():
    with pytest.raises(InputError, match=r"min_area must be a fraction of the sphere"):
        segment_planes(np.zeros((16, 32), np.float32), min_area=2)


def test_labels_are_numbered_consecutively(room):
    labels, info = segment_planes(room["boundary"], min_area=0.01)
    assert set(np.unique(labels)) == set(range(1, info["n_segments"] + 1))


def test_manhattan_classes_split_walls_at_corners():
    """A rectangular analytic room (walls along x and z) whose boundary map is blank:
    the paper's segmentation sees one segment; by orientation the floor, the ceiling
    and each wall come out as their own segments (the boxes' faces join the class
    of their orientation and are cut from the walls where they touch nothing)."""
    from popup_cli.analytic import analytic_room
    from popup_cli.segment import manhattan_classes
    room = analytic_room(128, seed=1, n_walls=4, n_boxes=0)
    blank = np.zeros_like(room["boundary"])
    valid = room["depth"] > 0
    with pytest.warns(SegmentWarning):  # a constant map: no Otsu threshold
        one, _ = segment_planes(blank, valid=valid)
    assert one.max() == 1
    with pytest.warns(SegmentWarning):
        labels, info = segment_planes(blank, valid=valid, normals=room["normals"])
    assert info["n_segments"] == 6 == len(room["planes"])
    truth = room["labels"]
    for k in range(1, 7):  # each true plane is one segment, all of it
        got = np.unique(labels[truth == k])
        assert len(got) == 1
    cls = manhattan_classes(room["normals"], valid)
    assert set(np.unique(cls)) == {1, 2, 3, 4, 5, 6}


def test_segment_cli_normals_modes(tmp_path):
    from conftest import run_popup
    from popup_cli.analytic import analytic_room
    from popup_cli.bundle import read_bundle, write_bundle
    room = analytic_room(64, seed=1, n_walls=4, n_boxes=0)
    write_bundle(room, tmp_path / "r.npz")
    proc = run_popup("segment", tmp_path / "r.npz", "--normals", "manhattan", "-o",
                     tmp_path / "s.npz")
    assert proc.returncode == 0, proc.stderr
    assert read_bundle(tmp_path / "s.npz").meta["stages"][-1]["params"]["normals"] == "manhattan"
    proc = run_popup("segment", tmp_path / "r.npz", "--normals", "auto", "-o", tmp_path / "a.npz")
    assert proc.returncode == 0  # not aligned: auto leaves the paper's segmentation
    assert read_bundle(tmp_path / "a.npz").meta["stages"][-1]["params"]["normals"] == "off"
    proc = run_popup("segment", tmp_path / "r.npz", "--normals", "sideways")
    assert proc.returncode == 2 and "--normals must be one of off, auto, manhattan" in proc.stderr
