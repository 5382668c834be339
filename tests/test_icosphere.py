import numpy as np
import pytest

from popup_cli.errors import InputError
from popup_cli.icosphere import (icosphere, level_for_width, mean_edge_angle, n_faces,
                                 n_vertices, sample_at_vertices)
from popup_cli.sphere import ray2lonlat


@pytest.mark.parametrize("level", range(6))
def test_counts_and_unit_vertices(level):
    v, f = icosphere(level)
    assert len(v) == n_vertices(level) == 10 * 4 ** level + 2
    assert len(f) == n_faces(level) == 20 * 4 ** level
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1, atol=1e-12)
    assert len(np.unique(np.round(v, 9), axis=0)) == len(v)  # no duplicated vertices
    assert set(np.unique(f)) == set(range(len(v)))  # every vertex in some face


@pytest.mark.parametrize("level", [0, 3, 5])
def test_faces_are_wound_outward_and_form_a_closed_surface(level):
    v, f = icosphere(level)
    t = v[f]
    normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    assert (np.einsum("ij,ij->i", normal, t.mean(1)) > 0).all()
    edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    _, count = np.unique(edges, axis=0, return_counts=True)
    assert (count == 2).all()  # closed 2-manifold
    # the flat faces' area approaches the sphere's 4π from below, the gap
    # shrinking 4× per level (it is 0.238·4π for the icosahedron itself)
    gap = 1 - 0.5 * np.linalg.norm(normal, axis=1).sum() / (4 * np.pi)
    assert 0.2 < gap * 4 ** level < 0.32


def test_grid_is_cached_and_read_only():
    v, f = icosphere(2)
    assert icosphere(2)[0] is v
    with pytest.raises(ValueError):
        v[0, 0] = 1


def test_bad_level():
    with pytest.raises(InputError, match="level must be in 0..10"):
        icosphere(11)


def test_default_level_matches_pixel_pitch():
    assert [level_for_width(w) for w in (512, 1024, 2048)] == [7, 8, 9]
    for w in (512, 1024, 2048):
        ratio = mean_edge_angle(level_for_width(w)) / (2 * np.pi / w)
        assert 2 ** -0.5 <= ratio <= 2 ** 0.5


def test_sampling_at_vertices_follows_the_map():
    h, w = 128, 256
    jj = np.arange(w)[None, :].repeat(h, 0)
    lon_map = ((jj + 0.5) / w * 2 * np.pi - np.pi)
    v, _ = icosphere(3)
    lon, _ = ray2lonlat(v)
    got = sample_at_vertices(np.cos(lon_map), v)
    np.testing.assert_allclose(got, np.cos(lon), atol=1e-3)
    labels = (jj // 32).astype(np.int32)
    lab = sample_at_vertices(labels, v, mode="nearest")
    assert lab.dtype == np.int32
    expect = np.floor((lon + np.pi) / (2 * np.pi) * w / 32).astype(int) % 8
    assert (lab == expect).mean() > 0.97  # all but vertices on a column border
